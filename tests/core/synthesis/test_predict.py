"""The per-frame pipeline from speech to appearance (synthesis/predict.py): one path for files and live."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from hierface_core.speech.context import smoothing_weights
from hierface_core.synthesis.predict import FramePipeline, FrameSmoother, synthesize

from _streams import one_frame


def smooth(x: np.ndarray, width: int) -> np.ndarray:
    """The reference: the whole track convolved at once with the centred window (what hierface did before
    the per-frame pipeline). Centred smoothing of ``(T, n)`` along time; edges renormalised (no shrink to zero)."""
    w = smoothing_weights(width)
    if len(w) == 1 or len(x) < 2:
        return np.array(x, dtype=np.float64, copy=True)
    h = len(w) // 2
    x = np.asarray(x, dtype=np.float64)
    ones = np.ones(len(x))
    num = np.stack([np.convolve(x[:, j], w, mode="full")[h:h + len(x)] for j in range(x.shape[1])], axis=1)
    den = np.convolve(ones, w, mode="full")[h:h + len(x)]
    return num / den[:, None]


def _run(sm: FrameSmoother, x: np.ndarray) -> tuple[list, list]:
    out, waits = [], []
    for row in x:
        y = sm.push(row)
        waits.append(y is None)
        if y is not None:
            out.append(y)
    return out + sm.flush(), waits


@pytest.mark.parametrize("width", [1, 3, 5, 7, 9])
@pytest.mark.parametrize("T", [1, 2, 3, 8, 21])
def test_the_centred_smoother_is_the_batch_window(width, T):
    x = np.random.default_rng(width * 100 + T).normal(size=(T, 3))
    out, waits = _run(FrameSmoother(width), x)
    assert_allclose(np.array(out), smooth(x, width), rtol=1e-12, atol=1e-12)
    h = width // 2
    assert waits == [True] * min(h, T) + [False] * max(T - h, 0)   # each frame waits for the h after it


def test_the_causal_smoother_weighs_the_newer_half_of_the_window():
    """width 5, lag 0: weights 6:4:1 on the current and the two previous frames (renormalised at the start)."""
    x = np.zeros((6, 1))
    x[2] = 1.0                                     # an impulse at frame 2
    out, waits = _run(FrameSmoother(5, lag=0), x)
    assert not any(waits)                          # nothing waits
    assert_allclose(np.array(out)[:, 0], [0, 0, 6 / 11, 4 / 11, 1 / 11, 0], atol=1e-12)
    first = FrameSmoother(5, lag=0)
    assert_allclose(first.push(np.array([2.0])), [2.0])   # one frame: itself


def test_a_lag_of_one_sees_one_frame_ahead():
    """width 5, lag 1: frame t is the weighted mean of t-2..t+1 (weights 1:4:6:4 of 16), output when t+1 arrives."""
    x = np.zeros((7, 1))
    x[3] = 1.0
    out, waits = _run(FrameSmoother(5, lag=1), x)
    assert waits == [True] + [False] * 6
    w = smoothing_weights(5)[:4]
    # frame 2 sees the impulse as its t+1, frame 3 as t, frame 4 as t-1, frame 5 as t-2
    expect = [0, 0, w[3] / w.sum(), w[2] / w.sum(), w[1] / w.sum(), w[0] / w.sum(), 0]
    assert_allclose(np.array(out)[:, 0], expect, atol=1e-12)


def test_a_lag_beyond_half_the_window_is_refused():
    with pytest.raises(ValueError, match="lag must be 0..2"):
        FrameSmoother(5, lag=3)


def _features(model, T=120, seed=0):
    """Speech-like features: the training speech parameters back through the speech PCA, with noise."""
    rng = np.random.default_rng(seed)
    s = model.train_speech[rng.integers(0, model.n_train, T)].astype(np.float64)
    return model.speech_pca.reconstruct(s) + 0.05 * rng.normal(size=(T, model.speech_pca.n_features))


def test_synthesize_is_per_frame_prediction_then_the_centred_window(model):
    """The pipeline gives what predicting every frame at once and smoothing the whole track gives."""
    feats = _features(model)
    res = synthesize(model, feats)
    s = model.speech_pca.project(feats)
    assert_allclose(res.speech, s)
    for name, node in model.nodes.items():
        c, k = node.clusters.predict(s)
        assert_allclose(res.raw_params[name], c, atol=1e-12)
        assert (res.clusters[name] == k).all()
        assert_allclose(res.params[name], smooth(c, model.smoothing), atol=1e-10)


@pytest.mark.parametrize("block", [1, 3, 50])
def test_pushing_in_blocks_gives_the_same_frames(model, block):
    feats = _features(model, T=77, seed=1)
    whole = synthesize(model, feats)
    pipe = FramePipeline(model)
    parts = [pipe.push(feats[i:i + block]) for i in range(0, len(feats), block)] + [pipe.flush()]
    for name in model.nodes:
        got = np.concatenate([p.params[name] for p in parts])
        assert_allclose(got, whole.params[name], atol=1e-12)
        assert (np.concatenate([p.clusters[name] for p in parts]) == whole.clusters[name]).all()


@pytest.mark.parametrize("lag", [1, 2])
def test_the_streaming_synthesizer_with_a_lag_waits_that_many_frames(model, lag):
    """Frame t comes out when frame t + lag is in, equal to the pipeline with that lag; flush gives the rest."""
    feats = _features(model, T=30, seed=4)
    live = FramePipeline.live(model, lag=lag)
    assert live.lag == lag
    ref = FramePipeline(model, lag=lag, running_normalisation=True).push(feats)
    outs = [one_frame(live, row) for row in feats]
    assert all(o is None for o in outs[:lag]) and all(o is not None for o in outs[lag:])
    for t, fp in enumerate(outs[lag:]):
        for name in model.nodes:
            assert_allclose(fp.params[name], ref.params[name][t], atol=1e-12)
    assert live.flush().n_frames == lag


def test_the_streaming_synthesizer_is_the_causal_pipeline_with_running_normalisation(model):
    feats = _features(model, T=40, seed=2)
    live = FramePipeline.live(model)
    pipe = FramePipeline(model, lag=0, running_normalisation=True)
    ref = pipe.push(feats)
    for t, row in enumerate(feats):
        fp = one_frame(live, row)
        for name in model.nodes:
            assert_allclose(fp.params[name], ref.params[name][t], atol=1e-12)
            assert fp.clusters[name] == ref.clusters[name][t]
    # and causal: frame t does not depend on frames after it
    other = feats.copy()
    other[20:] += 5.0
    changed = FramePipeline(model, lag=0).push(other)
    first = FramePipeline(model, lag=0).push(feats)
    for name in model.nodes:
        assert_allclose(changed.params[name][:20], first.params[name][:20], atol=1e-12)
        assert not np.allclose(changed.params[name][20:], first.params[name][20:])
