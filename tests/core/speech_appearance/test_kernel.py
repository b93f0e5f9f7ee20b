"""The kernel method: kernel ridge regression from speech windows to appearance, its choice of width and penalty."""

from __future__ import annotations

import numpy as np
import pytest

from hierface_core.errors import ConfigError, TrainingError
from hierface_core.progress import run
from hierface_core.speech.context import stack_context
from hierface_core.speech_appearance.kernel import (
    KernelConfig,
    KernelModel,
    fit_kernel_model,
    fit_kernel_models,
    rbf_kernel,
)


def smooth_speech(n, d=3, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n + 20, d))
    k = np.ones(5) / 5
    return np.stack([np.convolve(x[:, j], k, "same") for j in range(d)], 1)[10:-10]


def test_recovers_a_smooth_function_of_the_window():
    s = smooth_speech(400)
    w = stack_context(s, 1)
    c = np.c_[np.sin(w[:, 1] * 2) + 0.5 * w[:, 4], np.tanh(w[:, 7] - w[:, 2])]      # uses t-1, t and t+1
    train, test = slice(0, 300), slice(300, 400)
    model, table = run(fit_kernel_model(c[train], s[train], config=KernelConfig(context=1)))
    assert len(table) == 15 and all(np.isfinite(r["error"]) for r in table)
    assert min(table, key=lambda r: r["error"])["alpha"] == model.alpha
    pred = model.predict(stack_context(s[test], 1))[1:-1]          # the ends see padded windows
    truth = c[test][1:-1]
    r2 = 1 - ((pred - truth) ** 2).sum() / ((truth - truth.mean(0)) ** 2).sum()
    assert r2 > 0.8
    # the same function of the frame alone is worse: the context is what it needs
    alone, _ = run(fit_kernel_model(c[train], s[train], config=KernelConfig(context=0)))
    p0 = alone.predict(s[test])[1:-1]
    assert ((p0 - truth) ** 2).sum() > 1.5 * ((pred - truth) ** 2).sum()


def test_nodes_fitted_together_get_the_models_they_get_alone():
    """Training fits every node's kernel model on the same speech at once (one eigendecomposition per width and
    fold for all): each node still chooses its own width and penalty, and its model is the one it gets alone."""
    s = smooth_speech(200)
    w = stack_context(s, 2)
    nodes = {"face": np.c_[np.sin(3 * w[:, 4]), 0.1 * w[:, 7]],            # a sharp function: a narrow kernel
             "mouth": np.c_[w[:, 3] + 0.2 * w[:, 9], w[:, 5], -w[:, 6]]}     # a smooth one: a wide kernel
    config = KernelConfig(gain=True)
    together = run(fit_kernel_models(nodes, s, config=config, smoothing=3))
    assert list(together) == ["face", "mouth"]
    for name, c in nodes.items():
        alone, table = run(fit_kernel_model(c, s, config=config, smoothing=3))
        model, joint_table = together[name]
        assert joint_table == table
        for field in ("x_mean", "x_sd", "support", "dual", "c_mean", "gain"):
            np.testing.assert_array_equal(getattr(model, field), getattr(alone, field))
        assert (model.gamma, model.alpha) == (alone.gamma, alone.alpha)
    assert together["face"][0].gamma != together["mouth"][0].gamma       # the choice is each node's own
    with pytest.raises(TrainingError, match="every frame"):
        run(fit_kernel_models({"face": nodes["face"][:-1]}, s))


def test_exact_at_the_training_frames_as_the_penalty_vanishes():
    s = smooth_speech(60)
    c = np.c_[s[:, 0] ** 2, s[:, 1]]
    model, _ = run(fit_kernel_model(c, s, config=KernelConfig(context=0, gammas=(1.0,), alphas=(1e-8,))))
    np.testing.assert_allclose(model.predict(s), c, atol=1e-4)
    # the kernel itself
    a = np.array([[0.0, 0.0], [1.0, 0.0]])
    np.testing.assert_allclose(rbf_kernel(a, a, 0.5), [[1, np.exp(-0.5)], [np.exp(-0.5), 1]])


def test_round_trip_and_checks():
    s = smooth_speech(50)
    c = s[:, :2] * 3
    model, _ = run(fit_kernel_model(c, s, config=KernelConfig(context=2)))
    back = KernelModel.from_arrays(model.to_arrays("k"), "k")
    w = stack_context(s, 2)
    np.testing.assert_array_equal(back.predict(w), model.predict(w))
    with pytest.raises(ValueError, match="windows of"):
        model.predict(s)
    with pytest.raises(TrainingError):
        run(fit_kernel_model(c[:5], s[:5]))
    with pytest.raises(ConfigError, match="context"):
        KernelConfig(context=-1)
    with pytest.raises(ConfigError):
        KernelConfig(alphas=(0.0,))
    assert KernelConfig.from_dict(KernelConfig(context=1).to_dict()) == KernelConfig(context=1)
    with pytest.raises(ConfigError, match="--gain-mode"):
        KernelConfig(gain_mode="some")
    with pytest.raises(ConfigError, match="taper"):
        KernelConfig(taper=-1)
    with pytest.raises(ConfigError, match="taper"):
        KernelConfig(taper="wide")
    with pytest.raises(ConfigError, match="unknown kernel settings: wide"):
        KernelConfig.from_dict({"wide": 1})


def test_gain_restores_the_spread_a_regression_loses():
    s = smooth_speech(300, seed=4)
    rng = np.random.default_rng(5)
    c = np.c_[s[:, 0] + 0.8 * rng.normal(size=300), 2 * s[:, 1] + 0.3 * rng.normal(size=300)]
    plain, _ = run(fit_kernel_model(c, s, config=KernelConfig(context=0)))
    lively, _ = run(fit_kernel_model(c, s, config=KernelConfig(context=0, gain=True, gain_mode="full")))
    assert np.all(plain.gain == 1.0)
    assert np.all(lively.gain > 1.0) and lively.gain[0] > lively.gain[1]      # the noisier mode shrinks more
    np.testing.assert_allclose(lively.predict(s) - lively.c_mean, (plain.predict(s) - plain.c_mean) * lively.gain)
    # on new speech, the predictions' spread is about the training frames' (not more than MAX_GAIN times)
    s_new = smooth_speech(300, seed=6)
    spread = lively.predict(s_new).std(0) / c.std(0)
    assert np.all(spread > 0.6) and np.all(spread < 1.6)


def test_the_gain_restores_the_spread_after_the_smoothing_window():
    """With a model's smoothing window the gain is larger: it restores the spread synthesis outputs, after it."""
    from hierface_core.speech.context import smooth_frames

    s = smooth_speech(400, seed=7)
    rng = np.random.default_rng(8)
    c = np.c_[s[:, 0] + 0.5 * rng.normal(size=400), s[:, 2] - s[:, 1] + 0.5 * rng.normal(size=400)]
    full = KernelConfig(context=0, gain=True, gain_mode="full")
    unsmoothed, _ = run(fit_kernel_model(c, s, config=full))
    smoothed, _ = run(fit_kernel_model(c, s, config=full, smoothing=5))
    assert np.all(smoothed.gain > unsmoothed.gain * 1.02)
    # new speech through the model and the window: about the training frames' spread
    s_new = smooth_speech(400, seed=9)
    out = smooth_frames(smoothed.predict(s_new), 5)
    spread = out.std(0) / c.std(0)
    assert np.all(spread > 0.6) and np.all(spread < 1.6)


def test_the_predictable_gain_leaves_a_mode_speech_does_not_predict():
    """gain_mode "predictable": a mode speech predicts gets most of its spread back, one it does not gets none."""
    s = smooth_speech(400, seed=10)
    rng = np.random.default_rng(11)
    noise = np.convolve(rng.normal(size=420), np.ones(5) / 5, "same")[10:-10]
    c = np.c_[s[:, 0] + 0.4 * rng.normal(size=400), noise]            # the second: no relation to speech
    full, _ = run(fit_kernel_model(c, s, config=KernelConfig(context=0, gain=True, gain_mode="full")))
    part, _ = run(fit_kernel_model(c, s, config=KernelConfig(context=0, gain=True, gain_mode="predictable")))
    assert full.gain[1] > 1.5                             # full: the unpredictable mode amplified
    assert part.gain[1] < 1.0 + 0.2 * (full.gain[1] - 1.0)
    assert part.gain[0] > 1.0 + 0.6 * (full.gain[0] - 1.0)
    assert np.all(part.gain >= 1.0) and np.all(part.gain <= full.gain)


def test_unwhitened_distances_let_a_quiet_speech_mode_weigh_less():
    """whiten False keeps the speech PCA's scale: a low-variance noisy parameter does not weigh as much as the
    one carrying the appearance (z-scoring it would)."""
    rng = np.random.default_rng(12)
    s = np.c_[smooth_speech(400, d=1, seed=13)[:, 0], 0.05 * rng.normal(size=(400, 3))]
    c = np.sin(2 * s[:, :1])
    train, test = slice(0, 300), slice(300, 400)
    errors = {}
    for whiten in (True, False):
        m, _ = run(fit_kernel_model(c[train], s[train], config=KernelConfig(context=0, whiten=whiten)))
        errors[whiten] = float(((m.predict(s[test]) - c[test]) ** 2).mean())
        assert m.x_sd.shape == (4,)
        if not whiten:
            np.testing.assert_allclose(m.x_sd, m.x_sd[0])     # one scale for every parameter
    assert errors[False] < 0.5 * errors[True]


def test_the_taper_weighs_the_frames_of_the_window():
    from hierface_core.speech_appearance.kernel import frame_weights

    w = frame_weights(2, 1.5)
    np.testing.assert_allclose((w * w).mean(), 1.0)
    np.testing.assert_allclose(w[0] / w[2], np.exp(-0.5 * (2 / 1.5) ** 2))
    np.testing.assert_array_equal(frame_weights(2, 0.0), np.ones(5))
    s = smooth_speech(100, seed=14)
    c = s[:, :1]
    flat, _ = run(fit_kernel_model(c, s, config=KernelConfig(context=2, taper=0.0)))
    tapered, _ = run(fit_kernel_model(c, s, config=KernelConfig(context=2, taper=1.5)))
    # the weights divide the scale: frame t-2's parameters are scaled w[2] / w[0] times more than frame t's
    np.testing.assert_allclose(tapered.x_sd[:3] / tapered.x_sd[6:9], w[2] / w[0])
    np.testing.assert_allclose(flat.x_sd[:3], flat.x_sd[6:9])
