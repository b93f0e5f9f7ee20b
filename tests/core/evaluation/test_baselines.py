"""Tests of hierface_core.evaluation.baselines: small exact cases, then a sanity check on the shared clip."""

from __future__ import annotations

import numpy as np
import pytest
from _shared import shared_file
from numpy.testing import assert_allclose

from hierface_core.errors import TrainingError
from hierface_core.evaluation import baselines as B
from hierface_core.evaluation import metrics as M
from hierface_core.files.landmarks import N_POINTS, read_landmarks_json


def random_shapes(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(0, 512, size=(n, N_POINTS, 2))


# ------------------------------------------------------------------ helpers

def test_segments_from_index():
    assert_allclose(B.segments_from_index([0, 1, 2, 5, 6]), [0, 0, 0, 1, 1])
    train, _ = M.blocked_folds()[2]                 # 0-299 and 450-749
    seg = B.segments_from_index(train)
    assert (seg[:300] == 0).all() and (seg[300:] == 1).all()


def test_stack_context_edge_padded_within_segments():
    f = np.arange(6, dtype=float)[:, None]          # frame t has feature t
    x = B.stack_context(f, 1)
    assert_allclose(x, [[0, 0, 1], [0, 1, 2], [1, 2, 3], [2, 3, 4], [3, 4, 5], [4, 5, 5]])
    x = B.stack_context(f, 1, segments=[0, 0, 0, 1, 1, 1])
    assert_allclose(x, [[0, 0, 1], [0, 1, 2], [1, 2, 2], [3, 3, 4], [3, 4, 5], [4, 5, 5]])
    x = B.stack_context(np.c_[f, 10 * f], 2)
    assert x.shape == (6, 10)
    assert_allclose(x[0], [0, 0, 0, 0, 0, 0, 1, 10, 2, 20])   # t-2, t-1, t, t+1, t+2 each (c1, c2)


def test_cmvn():
    rng = np.random.default_rng(0)
    f = rng.normal(3, 2, (40, 3))
    g = B.cmvn(f)
    assert_allclose(g.mean(0), 0, atol=1e-12)
    assert_allclose(g.std(0), 1)
    seg = np.r_[np.zeros(10, int), np.ones(30, int)]
    g = B.cmvn(f, seg)
    assert_allclose(g[:10].mean(0), 0, atol=1e-12)
    assert_allclose(g[10:].std(0), 1)
    assert_allclose(B.cmvn(np.full((4, 1), 5.0)), 0.0)


# ------------------------------------------------------------------ mean shape

def test_mean_shape_is_the_mean():
    s = random_shapes(7)
    s[3] = np.nan                                    # a frame without landmarks is left out
    b = B.MeanShapeBaseline().fit(s)
    ok = [0, 1, 2, 4, 5, 6]
    assert_allclose(b.mean_shape_, s[ok].mean(0))
    pred = b.predict(4)
    assert pred.shape == (4, N_POINTS, 2)
    assert_allclose(pred, np.repeat(s[ok].mean(0)[None], 4, 0))
    assert np.isnan(M.r_open(pred, s[:4]))           # constant opening: undefined, not an error
    with pytest.raises(TrainingError):
        B.MeanShapeBaseline().fit(np.full((2, N_POINTS, 2), np.nan))


# ------------------------------------------------------------------ nearest frame

def test_nearest_frame_returns_training_shape_for_training_input():
    rng = np.random.default_rng(1)
    f = rng.normal(size=(30, 12)) * rng.uniform(0.1, 10, 12) + rng.normal(size=12)
    s = random_shapes(30, 1)
    b = B.NearestFrameBaseline().fit(f, s)
    assert_allclose(b.predict(f), s)
    assert_allclose(b.predict_index(f), np.arange(30))
    # a small perturbation still finds the same frame
    assert_allclose(b.predict_index(f + 1e-6), np.arange(30))


def test_nearest_frame_z_scores():
    # feature 2 has a huge scale; without z-scoring it alone would decide
    f = np.array([[0.0, 0.0], [1.0, 1000.0], [0.0, 2000.0]])
    s = random_shapes(3, 2)
    b = B.NearestFrameBaseline().fit(f, s)
    # z: means (1/3, 1000), s.d. (0.471, 816.5); the query is nearest row 1 in z-space
    # (raw Euclidean would pick row 0)
    q = np.array([[0.9, 300.0]])
    assert b.predict_index(q)[0] == 1
    assert np.argmin(((f - q) ** 2).sum(1)) == 0


def test_nearest_frame_cmvn_removes_a_speaker_offset():
    rng = np.random.default_rng(3)
    f = rng.normal(size=(50, 12))
    s = random_shapes(50, 3)
    shifted = f[10:30] * 1.7 + 4.0                   # another "speaker": gain and offset per coefficient
    plain = B.NearestFrameBaseline().fit(f, s)
    norm = B.NearestFrameBaseline(cmvn=True).fit(f[10:30], s[10:30])
    assert_allclose(norm.predict_index(shifted), np.arange(20))      # rows of the arrays given to fit
    assert not np.array_equal(plain.predict_index(shifted), np.arange(10, 30))


def test_nearest_frame_skips_missing_training_shapes():
    f = np.arange(4, dtype=float)[:, None]
    s = random_shapes(4, 4)
    s[1] = np.nan
    b = B.NearestFrameBaseline().fit(f, s)
    assert b.predict_index([[1.1]])[0] in (0, 2)
    assert np.isfinite(b.predict([[1.1]])).all()


# ------------------------------------------------------------------ ridge

def test_ridge_recovers_a_linear_map():
    rng = np.random.default_rng(5)
    n, d = 400, 12
    f = rng.normal(size=(n, d)) * 3 + 1
    z = (f - f.mean(0)) / f.std(0)
    x = B.stack_context(z, 2)
    w = rng.normal(size=(x.shape[1], 2 * N_POINTS))
    b0 = rng.normal(size=2 * N_POINTS) * 100
    y = (x @ w + b0).reshape(n, N_POINTS, 2)
    model = B.RidgeBaseline(lam=1e-8).fit(f, y)
    assert_allclose(model.coef_, w, atol=1e-6)
    assert_allclose(model.predict(f), y, atol=1e-6)
    f2 = rng.normal(size=(20, d)) * 3 + 1
    y2 = (B.stack_context((f2 - f.mean(0)) / f.std(0), 2) @ w + b0).reshape(20, N_POINTS, 2)
    assert_allclose(model.predict(f2), y2, atol=1e-6)


def test_ridge_closed_form_and_defaults():
    rng = np.random.default_rng(6)
    f = rng.normal(size=(50, 3))
    y = random_shapes(50, 6)
    m = B.RidgeBaseline().fit(f, y)
    assert m.lam == 10.0 and m.context == 2
    x = B.stack_context((f - f.mean(0)) / f.std(0), 2)
    xc = x - x.mean(0)
    yc = y.reshape(50, -1) - y.reshape(50, -1).mean(0)
    w = np.linalg.solve(xc.T @ xc + 10 * np.eye(15), xc.T @ yc)
    assert_allclose(m.coef_, w, rtol=1e-10, atol=1e-12)
    assert_allclose(m.predict(f).reshape(50, -1).mean(0), y.reshape(50, -1).mean(0), atol=1e-9)
    # a huge penalty gives the mean shape
    big = B.RidgeBaseline(lam=1e12).fit(f, y)
    assert_allclose(big.predict(f[:3]), np.repeat(y.mean(0)[None], 3, 0), atol=1e-4)


def test_ridge_context_does_not_leak_across_a_held_out_block():
    # target at t depends on the feature at t+1; across a fold gap that neighbour belongs elsewhere
    f = np.arange(10, dtype=float)[:, None]
    seg = [0] * 5 + [1] * 5
    x_seg = B.stack_context(f, 2, seg)
    x_all = B.stack_context(f, 2)
    assert_allclose(x_seg[4], [2, 3, 4, 4, 4])
    assert_allclose(x_all[4], [2, 3, 4, 5, 6])
    y = random_shapes(10, 7)
    a = B.RidgeBaseline(lam=1.0).fit(f, y, segments=seg)
    b = B.RidgeBaseline(lam=1.0).fit(f, y)
    assert not np.allclose(a.coef_, b.coef_)


def test_loudness_opening():
    e = [1.0, 2.0, 3.0]
    out = B.loudness_opening(e)
    assert out.dtype == np.float64 and out.shape == (3,)
    assert_allclose(out, e)


def test_shape_mismatch_is_reported():
    with pytest.raises(ValueError, match="frames"):
        B.RidgeBaseline().fit(np.zeros((5, 12)), random_shapes(4))
    m = B.RidgeBaseline().fit(np.random.default_rng(0).normal(size=(10, 12)), random_shapes(10))
    with pytest.raises(ValueError, match="12 features"):
        m.predict(np.zeros((3, 13)))


# ------------------------------------------------------------------ the shared clip

@pytest.fixture(scope="module")
def cnn2_shapes(shared_data):
    return read_landmarks_json(shared_file(shared_data, "cnn2/cnn2_train.landmarks.json")).points


def test_shared_clip_reference_against_itself(cnn2_shapes):
    P = cnn2_shapes
    assert P.shape == (750, N_POINTS, 2)
    assert_allclose(M.r_open(P, P), 1.0)
    assert M.lip_error(P, P) == 0.0
    assert M.point_error(P, P) == 0.0
    assert M.point_error_report(P, P) == {"overall": 0.0, "lips": 0.0}


def test_shared_clip_mean_shape_baseline(cnn2_shapes):
    P = cnn2_shapes
    per_fold_lip, per_fold_r = [], []
    for train, test in M.blocked_folds(len(P), 5):
        pred = B.MeanShapeBaseline().fit(P[train]).predict(len(test))
        per_fold_r.append(M.r_open(pred, P[test]))
        per_fold_lip.append(M.lip_error(pred, P[test]))
    assert all(np.isnan(r) for r in per_fold_r)       # constant opening: undefined
    lip = M.summarise_folds(per_fold_lip, higher_is_better=False)
    # an average mouth is close, centroid removed: a few percent of the IOD, far from 0
    assert 0.005 < lip["mean"] < 0.3
    assert lip["worst"] >= lip["mean"]
    assert np.isnan(M.summarise_folds(per_fold_r)["mean"])
