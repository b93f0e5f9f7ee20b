"""Tests of hierface_core.evaluation.metrics: small exact cases of every METRICS.md figure."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from numpy.testing import assert_allclose

from hierface_core.evaluation import metrics as M
from hierface_core.files.landmarks import EYE_LEFT, EYE_RIGHT, LIP_POINTS, N_POINTS


def base_shape(iod: float = 60.0) -> np.ndarray:
    """A (82, 2) shape whose eye centroids are ``iod`` apart, lips around (100, 150)."""
    rng = np.random.default_rng(0)
    s = rng.uniform(50, 150, size=(N_POINTS, 2))
    s[EYE_LEFT] = np.array([100 - iod / 2, 80]) + rng.normal(0, 3, (8, 2))
    s[EYE_LEFT] += np.array([100 - iod / 2, 80]) - s[EYE_LEFT].mean(0)
    s[EYE_RIGHT] = np.array([100 + iod / 2, 80]) + rng.normal(0, 3, (8, 2))
    s[EYE_RIGHT] += np.array([100 + iod / 2, 80]) - s[EYE_RIGHT].mean(0)
    s[LIP_POINTS] = np.array([100, 150]) + rng.normal(0, 8, (20, 2))
    return s


def with_openings(openings, iod: float = 60.0) -> np.ndarray:
    """Shapes with inner-lip opening (76 to 80) set to the given values."""
    s = np.repeat(base_shape(iod)[None], len(openings), 0)
    s[:, 76] = [100, 150]
    s[:, 80, 0] = 100
    s[:, 80, 1] = 150 + np.asarray(openings, float)
    return s


# ------------------------------------------------------------------ geometry

def test_iod_and_opening():
    s = with_openings([3.0, 4.0], iod=60.0)
    assert_allclose(M.iod(s), [60.0, 60.0])
    assert_allclose(M.opening(s), [3.0, 4.0])
    assert M.iod(s[0]).shape == (1,)


def test_wrong_shape_rejected():
    with pytest.raises(ValueError, match="82"):
        M.iod(np.zeros((3, 68, 2)))
    with pytest.raises(ValueError, match="frames"):
        M.r_open(with_openings([1, 2, 3]), with_openings([1, 2]))


# ------------------------------------------------------------------ r_open

def test_r_open_exact():
    o = np.array([1.0, 3.0, 2.0, 5.0, 4.0])
    P = with_openings(o)
    assert_allclose(M.r_open(P, P), 1.0)
    assert_allclose(M.r_open(with_openings(10 - 2 * o), P), -1.0)
    assert_allclose(M.r_open(with_openings(o * 3 + 7), P), 1.0)
    assert_allclose(M.r_open(with_openings([1, 2, 3, 4, 5]), P), np.corrcoef(o, [1, 2, 3, 4, 5])[0, 1])


def test_r_open_lag_sign():
    rng = np.random.default_rng(1)
    o = rng.uniform(0, 10, 60)
    late = np.concatenate([[5.0, 5.0, 5.0], o[:-3]])      # Q runs 3 frames late
    P, Q = with_openings(o), with_openings(late)
    assert M.r_open(Q, P) < 0.9
    assert_allclose(M.r_open(Q, P, lag=3), 1.0)
    assert M.r_open(Q, P, lag=-3) < 0.9
    assert_allclose(M.lagged_correlation(late, o, 3), 1.0)


def test_r_open_nan_safe_and_constant_silent():
    o = np.array([1.0, 3.0, 2.0, 5.0, 4.0, 6.0])
    P = with_openings(o)
    Q = P.copy()
    Q[2] = np.nan
    P2 = P.copy()
    P2[4] = np.nan
    keep = [0, 1, 3, 5]
    assert_allclose(M.r_open(Q, P2), 1.0)
    Qn = with_openings([2.0, 1.0, 0.0, 4.0, 0.0, 3.0])
    Qn[2] = np.nan
    assert_allclose(M.r_open(Qn, P2), np.corrcoef(M.opening(Qn)[keep], o[keep])[0, 1])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert np.isnan(M.r_open(with_openings(np.full(6, 4.2)), P))
        assert np.isnan(M.r_open(P[:2], P[:2]))                # too few frames
        assert np.isnan(M.r_open(np.full_like(P, np.nan), P))
        assert np.isnan(M.lagged_correlation(o, o, 10))


# ------------------------------------------------------------------ point errors

def test_lip_error_exact():
    P = np.repeat(base_shape(iod=50.0)[None], 2, 0)
    Q = P.copy()
    Q[:, LIP_POINTS] += [7.0, -3.0]                          # pure translation: removed
    assert_allclose(M.lip_error(Q, P), 0.0, atol=1e-12)
    Q = P.copy()
    Q[0, LIP_POINTS[:10]] += [2.0, 0.0]                      # half the points 2 px right
    Q[0, LIP_POINTS[10:]] -= [2.0, 0.0]                      # half 2 px left: centroid unchanged
    Q[1, 62:] = P[1, 62:]
    # frame 0: RMS 2 px / IOD 50 = 0.04; frame 1: 0 -> mean 0.02
    assert_allclose(M.lip_error(Q, P), 0.02)
    # a missing frame is left out
    Q[1] = np.nan
    assert_allclose(M.lip_error(Q, P), 0.04)


def test_lip_error_uses_reference_iod():
    P = base_shape(iod=40.0)[None]
    Q = P.copy()
    Q[0, LIP_POINTS[:10]] += [0.0, 4.0]
    Q[0, LIP_POINTS[10:]] -= [0.0, 4.0]
    Q[0, EYE_RIGHT] += [100.0, 0.0]                          # Q's eyes do not matter
    assert_allclose(M.lip_error(Q, P), 4.0 / 40.0)


def test_point_error_exact():
    P = np.repeat(base_shape(iod=50.0)[None], 3, 0)
    Q = P.copy()
    Q[:, :, 0] += 3.0
    Q[:, :, 1] += 4.0                                        # every point 5 px off
    assert_allclose(M.point_error(Q, P), 0.1)
    Q = P.copy()
    Q[:, LIP_POINTS, 1] += 10.0
    rep = M.point_error_report(Q, P)
    assert_allclose(rep["lips"], 0.2)
    assert_allclose(rep["overall"], 0.2 * 20 / 82)
    assert_allclose(M.point_error(Q, P, points=[0, 1]), 0.0)
    assert set(rep) == {"overall", "lips"}


def test_self_scores():
    P = with_openings(np.linspace(1, 9, 9))
    assert_allclose(M.r_open(P, P), 1.0)
    assert M.lip_error(P, P) == 0.0
    assert M.point_error(P, P) == 0.0


# ------------------------------------------------------------------ seam step

SQUARE = np.array([[20.0, 20.0], [44.0, 20.0], [44.0, 44.0], [20.0, 44.0]])


def test_ring_step_on_a_step_edge_is_the_step():
    img = np.full((64, 64), 30, np.uint8)
    img[20:44, 20:44] = 230          # pixels 20..43 lie inside x, y in [20, 44]: the boundary is a step
    assert_allclose(M.ring_step(img[None], SQUARE[None]), 200.0)
    assert_allclose(M.ring_step([img], SQUARE), 200.0)      # list of frames, one polygon for all


def test_polygon_mask_uses_pixel_centres():
    m = M._polygon_mask(SQUARE, (64, 64))
    assert m.sum() == 24 * 24 and m[20:44, 20:44].all()
    tri = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 4.0]])   # centres with x + y < 4 are inside
    yy, xx = np.mgrid[0:6, 0:6]
    assert_allclose(M._polygon_mask(tri, (6, 6)), ((xx + 0.5) + (yy + 0.5) < 4).astype(np.uint8))
    assert M._polygon_mask(SQUARE + 100, (64, 64)).sum() == 0


def test_ring_step_smooth_and_flat():
    flat = np.full((2, 64, 64), 117, np.uint8)
    assert M.ring_step(flat, SQUARE) == 0.0
    yy, xx = np.mgrid[0:64, 0:64]
    ramp = (xx * 0.5 + yy * 0.25).astype(np.float64)         # smooth: 0.5 per px at most
    v = M.ring_step(ramp[None], SQUARE)
    assert 0.0 < v <= 0.75 + 1e-12                            # at most the step over one diagonal pixel


def test_seam_step_ratio():
    rng = np.random.default_rng(2)
    frames = rng.uniform(0, 255, (3, 64, 64))
    polys = np.stack([SQUARE, SQUARE + 1.3, SQUARE - 2.0])
    assert_allclose(M.seam_step(frames, polys, frames, polys), 1.0)
    # doubling the contrast around the boundary doubles the figure
    assert_allclose(M.seam_step(2 * frames, polys, frames, polys), 2.0)
    # a pasted bright square in smooth surroundings: a big step against smooth training frames
    yy, xx = np.mgrid[0:64, 0:64]
    smooth = np.repeat((xx * 0.5).astype(float)[None], 3, 0)
    pasted = smooth.copy()
    pasted[:, 20:44, 20:44] += 80.0
    assert M.seam_step(pasted, SQUARE, smooth, SQUARE) > 50.0
    # a flat training figure: the ratio is infinite (visible seam) or nan (0/0)
    flat = np.zeros((1, 64, 64))
    assert M.seam_step(pasted[:1], SQUARE, flat, SQUARE) == np.inf
    assert np.isnan(M.seam_step(flat, SQUARE, flat, SQUARE))


def test_ring_step_clipped_at_image_border_and_nan_frames():
    img = np.zeros((32, 32))
    img[:, :16] = 100.0
    poly = np.array([[-5.0, -5.0], [16.0, -5.0], [16.0, 37.0], [-5.0, 37.0]])  # left half, beyond the image
    assert_allclose(M.ring_step(img[None], poly), 100.0)     # only the step at x=16 is seen
    frames = np.stack([img, img])
    polys = np.stack([poly, np.full_like(poly, np.nan)])
    assert_allclose(M.ring_step(frames, polys), 100.0)
    assert np.isnan(M.ring_step(img[None], np.full((1, 4, 2), np.nan)))
    with pytest.raises(ValueError, match="polygon"):
        M.ring_step(frames, poly[None])


# ------------------------------------------------------------------ speech distance

def test_speech_distance_exact():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(200, 4))
    assert_allclose(M.speech_distance(a, a), 0.0, atol=1e-6)
    # a shift by a vector moves only the means
    assert_allclose(M.speech_distance(a, a + [3.0, 4.0, 0.0, 0.0]), 5.0, rtol=1e-6)
    # a 2^4 factorial design: mean 0, sample covariance exactly (16/15) I
    f = np.array(np.meshgrid(*[[-1.0, 1.0]] * 4)).reshape(4, -1).T
    g = f * [2.0, 1.0, 1.0, 0.5] + [1.0, 0.0, -2.0, 0.0]
    # d^2 = |mu|^2 + sum (sqrt(c1) - sqrt(c2))^2 = 5 + 16/15 * ((2 - 1)^2 + (0.5 - 1)^2)
    assert_allclose(M.speech_distance(f, g), np.sqrt(5 + 16 / 15 * 1.25))
    assert_allclose(M.speech_distance(g, f), M.speech_distance(f, g))
    # 1-D: |m1 - m2|^2 + (s1 - s2)^2
    x = np.array([0.0, 2.0, 4.0])          # mean 2, var 4
    y = np.array([10.0, 11.0])             # mean 10.5, var 0.5
    assert_allclose(M.speech_distance(x, y), np.sqrt(8.5**2 + (2 - np.sqrt(0.5)) ** 2))


def test_speech_distance_degenerate():
    a = np.zeros((5, 3))
    a[:, 0] = np.arange(5)                   # rank-1 covariance
    assert_allclose(M.speech_distance(a, a), 0.0, atol=1e-5)
    with pytest.raises(ValueError):
        M.speech_distance(a, np.zeros((5, 2)))
    with pytest.raises(ValueError):
        M.speech_distance(a[:1], a)


# ------------------------------------------------------------------ A/V offset

def test_av_offset_sign():
    rng = np.random.default_rng(4)
    energy = np.convolve(rng.normal(size=220), np.ones(3) / 3, "same")[10:210]
    assert M.av_offset(energy * 2 + 1, energy) == 0
    for k in (1, 3, 5):
        late = np.concatenate([np.full(k, energy[0]), energy[:-k]])     # video k frames late
        early = np.concatenate([energy[k:], np.full(k, energy[-1])])    # video k frames early
        assert M.av_offset(late, energy) == k
        assert M.av_offset(early, energy) == -k
    lags, r = M.av_correlations(energy, energy, max_lag=2)
    assert_allclose(lags, [-2, -1, 0, 1, 2])
    assert_allclose(r[2], 1.0)
    with pytest.raises(ValueError, match="constant"):
        M.av_offset(np.full(50, 3.0), energy[:50])


# ------------------------------------------------------------------ jitter and folds

def test_jitter():
    assert_allclose(M.jitter([0, 0, 1, 1, 2]), 0.5)          # 2 changes / 4 transitions
    assert M.jitter([3, 3, 3]) == 0.0
    assert M.jitter([0, 1, 0, 1]) == 1.0
    assert np.isnan(M.jitter([7]))


def test_blocked_folds():
    folds = M.blocked_folds()
    assert len(folds) == 5
    for i, (train, test) in enumerate(folds):
        assert_allclose(test, np.arange(150 * i, 150 * (i + 1)))
        assert train.size == 600
        assert np.intersect1d(train, test).size == 0
        assert_allclose(np.sort(np.concatenate([train, test])), np.arange(750))
    f = M.blocked_folds(11, 3)
    assert [len(t) for _, t in f] == [4, 4, 3]
    with pytest.raises(ValueError):
        M.blocked_folds(3, 5)


def test_summarise_folds():
    s = M.summarise_folds([0.5, 0.2, 0.8])
    assert_allclose(s["mean"], 0.5)
    assert s["worst"] == 0.2
    assert s["per_fold"] == [0.5, 0.2, 0.8]
    assert M.summarise_folds([0.5, 0.2, 0.8], higher_is_better=False)["worst"] == 0.8
    n = M.summarise_folds([0.5, float("nan")])
    assert np.isnan(n["mean"]) and np.isnan(n["worst"])


# ------------------------------------------------------------------ opening amplitude

def test_opening_amplitude_known_answers():
    o = np.array([2.0, 6.0, 3.0, 9.0, 4.0, 7.0])
    P = with_openings(o, iod=60.0)
    assert_allclose(M.opening_spread(P), np.std(o / 60.0))
    assert_allclose(M.opening_amplitude(P, P), 1.0)                         # identical trajectories
    assert_allclose(M.opening_amplitude(with_openings(0.5 * o + 3.0), P), 0.5)   # half as lively
    assert_allclose(M.opening_amplitude(with_openings(np.full(6, 5.0)), P), 0.0)  # a mouth that never moves
    # each shape over its own IOD: the same movement on a face twice the size has the same amplitude
    assert_allclose(M.opening_amplitude(with_openings(2 * o, iod=120.0), P), 1.0)
    # different lengths are compared as wholes (a clip against the training speaker)
    assert_allclose(M.opening_amplitude(with_openings(np.r_[o, o]), P), 1.0)
    # frames missing in either are left out of both when paired
    Q = with_openings(o)
    Q[0] = np.nan
    assert_allclose(M.opening_amplitude(Q, P), np.std(o[1:]) / np.std(o[1:]))
    assert M.opening_amplitude(P, with_openings(np.full(6, 5.0))) == np.inf
    assert np.isnan(M.opening_amplitude(P[:1], P[:1]))


# ------------------------------------------------------------------ mouth sharpness

def lips_at(box_x: float, box_y: float) -> np.ndarray:
    s = base_shape()
    s[LIP_POINTS] = np.array([box_x, box_y]) + np.random.default_rng(5).uniform(0, 20, (20, 2))
    return s


def test_mouth_sharpness_checkerboard_exact():
    # A checkerboard +-a: every pixel's 3x3 Laplacian is -8 v = -+8a, so over a box of N pixels with
    # d more of one sign than the other its variance is 64 a^2 (1 - (d / N)^2).
    yy, xx = np.mgrid[0:120, 0:120]
    a = 10.0
    board = 100.0 + a * (-1.0) ** (xx + yy)
    s = lips_at(40, 40)
    box = M.lip_box(s, (120, 120))
    signs = (-1.0) ** (xx + yy)[box[1]:box[3], box[0]:box[2]]
    assert_allclose(M.mouth_sharpness(board[None], s[None]), 64 * a * a * (1 - (signs.sum() / signs.size) ** 2))
    # at the image border the board is mirrored without repeating the edge: still a checkerboard
    s_edge = lips_at(2, 2)
    box = M.lip_box(s_edge, (120, 120))
    assert box[0] == 0 and box[1] == 0
    signs = (-1.0) ** (xx + yy)[box[1]:box[3], box[0]:box[2]]
    assert_allclose(M.mouth_sharpness(board[None], s_edge[None]), 64 * a * a * (1 - (signs.sum() / signs.size) ** 2))
    # the box is the lips' extent plus 8 px, clipped to the image
    box = M.lip_box(s, (120, 120))
    lips = s[LIP_POINTS]
    assert box[0] == int(np.floor(lips[:, 0].min() - 8)) and box[3] == int(np.ceil(lips[:, 1].max() + 8)) + 1
    assert M.lip_box(lips_at(500, 500), (120, 120)) is None


def test_blurred_copy_is_less_sharp():
    import cv2

    rng = np.random.default_rng(6)
    img = rng.uniform(0, 255, (120, 120)).astype(np.uint8)
    s = lips_at(40, 40)
    sharp = M.mouth_sharpness(img[None], s[None])
    blurred = cv2.GaussianBlur(img, (5, 5), 1.5)
    soft = M.mouth_sharpness(blurred[None], s[None])
    assert soft < 0.5 * sharp
    assert M.sharpness_ratio(soft, sharp) < 0.5 and M.sharpness_ratio(sharp, sharp) == 1.0
    # the median over frames: one odd frame does not move it
    frames = np.stack([img, img, blurred])
    assert_allclose(M.mouth_sharpness(frames, np.repeat(s[None], 3, 0)), sharp)
    per = M.mouth_sharpness_frames(frames, np.stack([s, np.full_like(s, np.nan), s]))
    assert np.isnan(per[1]) and per[0] == sharp
    assert np.isnan(M.sharpness_ratio(sharp, 0.0))


def test_seamless_paste_has_seam_step_one():
    rng = np.random.default_rng(7)
    training = np.stack([np.asarray(np.clip(128 + 20 * rng.normal(size=(64, 64)), 0, 255)) for _ in range(2)])
    out = training.copy()
    out[:, 20:44, 20:44] = training[:, 20:44, 20:44]                   # the child pasted from the frame itself
    assert_allclose(M.seam_step(out, SQUARE, training, SQUARE), 1.0)
    out[:, 20:44, 20:44] += 40.0                                      # a paste 40 grey levels too bright
    assert M.seam_step(out, SQUARE, training, SQUARE) > 1.5


# ------------------------------------------------------------------ share within +-2 s.d.

def test_share_within_known_answer():
    sd = np.array([1.0, 2.0])
    c = np.array([[0.5, 3.9], [2.0, 4.1], [-2.5, -1.0], [1.0, -4.0]])
    # inside: (0.5 yes, 3.9 yes), (2.0 yes, 4.1 no), (-2.5 no, -1 yes), (1 yes, -4 yes) -> 6 of 8
    assert_allclose(M.share_within(c, sd), 6 / 8)
    assert_allclose(M.share_within(c, sd, k=3.0), 1.0)
    assert M.share_within(np.zeros((3, 2)), np.zeros(2)) == 1.0
    with pytest.raises(ValueError, match="s.d."):
        M.share_within(c, sd[:1])


def test_inner_mouth_brightness_is_the_teeth_against_the_persons_on_open_mouths():
    """METRICS.md: the 90th percentile of luminance inside the inner lips, output over reference, on frames where both
    mouths are open at least 0.08 IOD; median and 10th percentile."""
    from hierface_core.files.landmarks import N_POINTS

    shape = np.zeros((N_POINTS, 2))
    shape[37:45] = [100, 100]                                   # eye centroids 100 px apart: IOD 100
    shape[45:53] = [200, 100]
    inner = np.array([[130, 150], [140, 145], [150, 144], [160, 145], [170, 150], [160, 160], [150, 162],
                      [140, 160]], float)
    shape[74:82] = inner                                        # 76 and 80: opening 18 px = 0.18 IOD
    closed = shape.copy()
    closed[74:82, 1] = 150.0                                    # opening 0: not counted
    person = np.full((256, 256), 60.0)
    person[146:160, 132:168] = 230.0                            # white teeth inside the polygon
    grey = person.copy()
    grey[146:160, 132:168] = 115.0                              # the synthesized mouth's grey band
    lum_p = M.inner_mouth_luminance(person, shape)
    assert lum_p == pytest.approx(230.0)
    lum = [M.inner_mouth_luminance(grey, shape), M.inner_mouth_luminance(person, shape), 50.0]
    median, p10, n = M.inner_mouth_brightness(lum, [lum_p, lum_p, lum_p], np.stack([shape, shape, closed]),
                                              np.stack([shape, shape, shape]))
    assert n == 2 and median == pytest.approx(0.75) and p10 == pytest.approx(0.55)
    assert M.inner_mouth_brightness([1.0], [1.0], closed[None], shape[None])[2] == 0
