"""Known-answer tests of :mod:`hierface_core.appearance.combined` (paper eqs 1-3, NOTES.md 1-2).

Two data sets:

* a hand-built one (4 frames) whose shape and texture deviations lie along known orthonormal
  directions with known amounts, so every variance, r, the combined variances and the effect of
  each combined mode are written down before the fit;
* a realistic tiny one (8 frames) made as training does it: images sampled through a
  :class:`ReferenceFrame`, luminance Y, photometric normalisation, then ``AppearanceModel.fit``.
"""

from __future__ import annotations

import io

import numpy as np
import pytest
from numpy.testing import assert_allclose

from hierface_core.appearance.colour import bgr_to_yiq
from hierface_core.appearance.combined import AppearanceModel, normalise_textures
from hierface_core.appearance.warp import ReferenceFrame, triangulate

from _numeric import assert_close

SQUARE = np.array([[-6.0, -6.0], [6.0, -6.0], [6.0, 6.0], [-6.0, 6.0]])  # aligned mean shape, 4 points


def _frame(mean_shape=SQUARE) -> ReferenceFrame:
    return ReferenceFrame.build(mean_shape, triangulate(mean_shape))


def _hand_data(a=3.0, b=1.0, p=6.0, q=2.0):
    """Four frames: shape ``xbar +- a u`` / ``xbar +- b v``, texture ``gbar +- p w`` / ``gbar +- q z``.

    Frames 0, 1 move the shape along u and the texture along w together; frames 2, 3 along v and z.
    With n - 1 = 3: shape variances 2a^2/3, 2b^2/3; texture variances 2p^2/3, 2q^2/3.
    Defaults: shape 6, 2/3 (total 20/3), texture 24, 8/3 (total 80/3), so r^2 = 4, r = 2.
    """
    frame = _frame()
    rng = np.random.default_rng(11)
    uv, _ = np.linalg.qr(rng.normal(size=(8, 2)))
    wz, _ = np.linalg.qr(rng.normal(size=(frame.n_pixels, 2)))
    u, v = uv.T
    w, z = wz.T
    xbar = SQUARE.ravel()
    gbar = rng.normal(size=frame.n_pixels)
    coef = [(a, 0, p, 0), (-a, 0, -p, 0), (0, b, 0, q), (0, -b, 0, -q)]
    x = np.array([xbar + ca * u + cb * v for ca, cb, _, _ in coef])
    g = np.array([gbar + cp * w + cq * z for _, _, cp, cq in coef], dtype=np.float32)
    dirs = dict(u=u, v=v, w=w, z=z, xbar=xbar, gbar=gbar.astype(np.float32))
    return x.reshape(4, 4, 2), g, frame, dirs


# All variance kept: the texture PCA runs in float32, whose rounding noise in the null directions of
# these rank-2 textures must not come back as a mode (test_pca.py::test_float32_rank_deficient_...).
HAND_KEPT = 1.0


@pytest.fixture(scope="module")
def hand():
    x, g, frame, dirs = _hand_data()
    model, c = AppearanceModel.fit(x, g, frame, variance_kept=HAND_KEPT)
    return model, c, x, g, dirs


def _realistic(n=8, seed=4):
    """Eight frames of a 5-point face-ish shape: jittered landmarks on random smooth BGR images,
    sampled through the mean shape's frame, luminance Y, normalised (as ``train`` does)."""
    rng = np.random.default_rng(seed)
    ang = np.linspace(0, 2 * np.pi, 5, endpoint=False)
    mean = np.stack([10 * np.cos(ang), 9 * np.sin(ang)], 1)
    frame = _frame(mean)
    aligned = mean + rng.normal(scale=0.8, size=(n, 5, 2))
    yy, xx = np.mgrid[0:40, 0:40]
    textures = np.empty((n, frame.n_pixels), np.float32)
    for i in range(n):
        f = rng.uniform(0.1, 0.4, size=(3, 2))
        img = np.stack([120 + 60 * np.sin(f[c, 0] * xx + f[c, 1] * yy + i) for c in range(3)], -1)
        img = np.clip(img + rng.normal(scale=5, size=img.shape), 0, 255).astype(np.uint8)
        textures[i] = bgr_to_yiq(frame.sample(img, aligned[i] + 20.0))[:, 0]
    g, scale, offset = normalise_textures(textures)
    return aligned, g, frame, (textures, scale, offset)


@pytest.fixture(scope="module")
def real():
    aligned, g, frame, extra = _realistic()
    model, c = AppearanceModel.fit(aligned, g, frame, variance_kept=1.0)
    return model, c, aligned, g, frame


# -- photometric normalisation ---------------------------------------------------------------------


def test_normalise_textures_known_rows():
    """[1..5]: offset 3, scale sqrt 2, normalised (-2..2)/sqrt 2; [10,10,10,10,14]: offset 10.8,
    scale 1.6 (population s.d.), normalised (-0.5 x4, 2); a constant row gets scale eps and zeros."""
    g = np.array([[1, 2, 3, 4, 5], [10, 10, 10, 10, 14], [7, 7, 7, 7, 7]], dtype=np.float64)
    out, scale, offset = normalise_textures(g)
    assert out.dtype == np.float32
    assert_allclose(offset, [3.0, 10.8, 7.0], rtol=1e-12)
    assert_allclose(scale, [np.sqrt(2), 1.6, 1e-6], rtol=1e-6)
    assert_close(out, [np.arange(-2, 3) / np.sqrt(2), [-0.5, -0.5, -0.5, -0.5, 2.0], np.zeros(5)])


def test_normalise_textures_gives_zero_mean_unit_variance_and_inverts():
    """Every row of the result has mean 0 and variance 1, and ``normalised * scale + offset``
    is the input; without ``overwrite`` the input is untouched."""
    rng = np.random.default_rng(0)
    g = (rng.uniform(20, 200, size=(6, 300)) * rng.uniform(0.2, 2, size=(6, 1))).astype(np.float32)
    before = g.copy()
    out, scale, offset = normalise_textures(g)
    assert_allclose(out.mean(axis=1), 0.0, atol=1e-5)
    assert_allclose(out.var(axis=1), 1.0, rtol=1e-5)
    assert_allclose(out * scale[:, None] + offset[:, None], g, rtol=1e-5)
    assert_close(offset, g.mean(axis=1))
    np.testing.assert_array_equal(g, before)
    assert out is not g


def test_normalise_textures_overwrite_works_in_place():
    """``overwrite=True`` on a float32 matrix normalises that same array (no copy)."""
    g = np.random.default_rng(1).uniform(0, 255, size=(3, 50)).astype(np.float32)
    ref, _, _ = normalise_textures(g)
    out, _, _ = normalise_textures(g, overwrite=True)
    assert out is g
    assert_close(g, ref)


# -- shape weight r, b and c ------------------------------------------------------------------------


def test_shape_weight_squared_is_texture_over_shape_total_variance(hand):
    """Shape variances 6, 2/3 and texture variances 24, 8/3 (by construction): r^2 = (80/3) / (20/3) = 4."""
    model, _, _, _, _ = hand
    assert_allclose(model.shape_pca.variances, [6.0, 2.0 / 3.0], rtol=1e-10)
    assert_allclose(model.texture_pca.variances, [24.0, 8.0 / 3.0], rtol=1e-5)
    assert_allclose(model.shape_weight, 2.0, rtol=1e-5)
    assert model.n_shape_modes == 2


@pytest.mark.parametrize("a, b, p, q", [(3.0, 1.0, 1.0, 0.5), (0.5, 0.4, 9.0, 3.0)])
def test_shape_weight_on_other_known_variances(a, b, p, q):
    """r^2 = (p^2 + q^2) / (a^2 + b^2) for other amounts, with texture variance below and above shape."""
    x, g, frame, _ = _hand_data(a, b, p, q)
    model, _ = AppearanceModel.fit(x, g, frame, variance_kept=HAND_KEPT)
    assert_allclose(model.shape_weight ** 2, (p * p + q * q) / (a * a + b * b), rtol=1e-5)


def test_shape_weight_uses_total_variances_when_modes_are_dropped():
    """With variance_kept 0.5 both PCAs keep one mode. Shape: 6 of 20/3 kept; texture (p=6, q=4):
    24 of 104/3 kept. The documented r^2 = total texture / total shape = (104/3)/(20/3) = 5.2; the
    kept-mode ratio would be 24/6 = 4."""
    x, g, frame, _ = _hand_data(3.0, 1.0, 6.0, 4.0)
    model, _ = AppearanceModel.fit(x, g, frame, variance_kept=0.5)
    assert model.n_shape_modes == 1 and model.texture_pca.n_components == 1
    assert_allclose(model.shape_pca.total_variance, 20.0 / 3.0, rtol=1e-10)
    assert_allclose(model.texture_pca.total_variance, 104.0 / 3.0, rtol=1e-5)
    assert_allclose(model.shape_weight ** 2, 5.2, rtol=1e-5)


def test_b_is_weighted_shape_params_over_texture_params_and_c_is_q_transpose_b(hand):
    """For every training frame: reconstructing c through the combined PCA gives
    b = [W_s b_s ; b_g] with W_s = 2 I, b_s, b_g the shape/texture PCA projections; c = Q^T (b - b_mean)
    computed by hand from Q; and params() of the training frame gives the c that fit returned."""
    model, c, x, g, _ = hand
    bs = model.shape_pca.project(x.reshape(4, -1))
    bg = model.texture_pca.project(g)
    b = np.concatenate([2.0 * bs, bg], axis=1)
    assert_allclose(model.combined_pca.reconstruct(c), b, atol=1e-4)
    q = model.combined_pca.components
    assert q.shape == (4, 2)
    assert_allclose((b - model.combined_pca.mean) @ q, c, atol=1e-4)
    assert_allclose(model.combined_pca.mean, 0.0, atol=1e-5)  # b of centred data has zero mean
    assert_allclose(model.params(x, g), c, atol=1e-4)
    assert_allclose(model.params(x[2], g[2]), c[2], atol=1e-4)  # a single frame too


def test_combined_variances_are_known(hand):
    """Frames 0/1 give b = +-(2*3, 0, 6, 0) and frames 2/3 b = +-(0, 2*1, 0, 2) (up to PCA signs):
    combined variances 2 (36 + 36) / 3 = 48 and 2 (4 + 4) / 3 = 16/3; n_params 2."""
    model, c, _, _, _ = hand
    assert model.n_params == 2
    assert_allclose(model.combined_pca.variances, [48.0, 16.0 / 3.0], rtol=1e-5)
    assert_allclose(model.mode_std(), [np.sqrt(48.0), np.sqrt(16.0 / 3.0)], rtol=1e-5)
    assert_allclose(np.abs(c), [[np.sqrt(72), 0], [np.sqrt(72), 0], [0, np.sqrt(8)], [0, np.sqrt(8)]],
                    atol=1e-4)


def test_zero_parameters_give_the_mean_shape_and_mean_texture(hand):
    """c = 0 gives x_mean and g_mean (eqs 1-2 with c = 0), which are the known centres."""
    model, _, _, _, d = hand
    assert_allclose(model.shape(np.zeros(2)), SQUARE, atol=1e-9)
    assert_allclose(model.mean_shape, SQUARE, atol=1e-12)
    tex = model.texture(np.zeros(2))
    assert tex.dtype == np.float32
    assert_allclose(tex, d["gbar"], atol=1e-4)


@pytest.mark.parametrize("k", [1.0, -2.0, 3.0])
def test_a_mode_at_k_sd_moves_shape_and_texture_along_the_known_directions(hand, k):
    """Mode 1 at k s.d. moves the shape k s.d. (sqrt 6) along u and the texture k s.d. (sqrt 24) along w,
    in the same sense (they move together in the data); mode 2 moves sqrt(2/3) along v and
    sqrt(8/3) along z. Nothing else moves."""
    model, _, _, _, d = hand
    sd = model.mode_std()
    for mode, sdir, tdir, s_sd, t_sd in [(0, "u", "w", np.sqrt(6.0), np.sqrt(24.0)),
                                         (1, "v", "z", np.sqrt(2 / 3), np.sqrt(8 / 3))]:
        c = np.zeros(2)
        c[mode] = k * sd[mode]
        dx = model.shape(c).ravel() - d["xbar"]
        dg = model.texture(c).astype(np.float64) - d["gbar"]
        one = np.zeros(2)
        one[mode] = sd[mode]
        sign = np.sign((model.shape(one).ravel() - d["xbar"]) @ d[sdir])  # the PCA's arbitrary sign of Q
        assert_allclose(dx, sign * k * s_sd * d[sdir], atol=1e-5)
        assert_allclose(dg, sign * k * t_sd * d[tdir], atol=1e-4)


# -- eqs 1-2 on realistic data ------------------------------------------------------------------------


def test_fit_on_sampled_normalised_textures_keeps_every_mode(real):
    """Eight frames, 10 shape features, all variance kept: 7 = n - 1 modes in each PCA; the training
    textures are normalised (zero mean, unit variance)."""
    model, c, aligned, g, frame = real
    assert g.shape == (8, frame.n_pixels)
    assert_allclose(g.mean(1), 0, atol=1e-5)
    assert_allclose(g.var(1), 1, rtol=1e-4)
    assert (model.shape_pca.n_components, model.texture_pca.n_components, model.n_params) == (7, 7, 7)
    assert c.shape == (8, 7)
    assert_allclose(model.shape_weight ** 2,
                    model.texture_pca.total_variance / model.shape_pca.total_variance, rtol=1e-6)


def test_eqs_1_and_2_reconstruct_training_shapes_and_textures_exactly(real):
    """With all variance kept, x = x_mean + P_s W_s^-1 Q_s c and g = g_mean + P_g Q_g c give back
    every training shape and normalised texture from its c (also for a batch of c)."""
    model, c, aligned, g, _ = real
    assert_allclose(model.shape(c), aligned, atol=1e-8)
    assert_allclose(model.texture(c), g, atol=2e-4)
    assert_allclose(model.shape(c[3]), aligned[3], atol=1e-8)
    assert model.texture(c).shape == g.shape


def test_eqs_1_and_2_written_out_by_hand(real):
    """For arbitrary c the model's shape and texture equal the paper's formulas computed from the
    stored P_s, P_g, Q (split into its shape rows Q_s and texture rows Q_g) and r."""
    model, _, _, _, _ = real
    c = np.random.default_rng(9).normal(size=(3, model.n_params)) * model.mode_std()
    q = model.combined_pca.components
    ns = model.n_shape_modes
    bmean = model.combined_pca.mean
    q_s, q_g = q[:ns], q[ns:]
    r = model.shape_weight
    x = model.shape_pca.mean + ((c @ q_s.T + bmean[:ns]) / r) @ model.shape_pca.components.T
    g = model.texture_pca.mean + (c @ q_g.T + bmean[ns:]) @ model.texture_pca.components.T
    assert_allclose(model.shape(c), x.reshape(3, -1, 2), atol=1e-9)
    assert_allclose(model.texture(c), g, atol=1e-4)
    assert_allclose(model.texture_params(c), c @ q_g.T + bmean[ns:], atol=1e-9)


def test_overwrite_fit_gives_the_same_model(real):
    """``fit(..., overwrite=True)`` (what training uses: textures centred in place) gives the same
    training parameters as the copying fit."""
    model, c, aligned, g, frame = real
    g2 = g.copy()
    m2, c2 = AppearanceModel.fit(aligned, g2, frame, variance_kept=1.0, overwrite=True)
    assert_allclose(np.abs(c2), np.abs(c), atol=1e-3)
    assert_allclose(m2.shape(c2), aligned, atol=1e-6)
    assert_allclose(m2.shape_weight, model.shape_weight, rtol=1e-6)


# -- storage ----------------------------------------------------------------------------------------


def test_to_arrays_from_arrays_round_trip_through_npz(real):
    """Written with to_arrays into an .npz and read back with from_arrays: same r, same frame arrays,
    same shapes, textures and parameters (texture basis stored float32)."""
    model, c, aligned, g, frame = real
    buf = io.BytesIO()
    np.savez(buf, **model.to_arrays("nodes.mouth.app"))
    buf.seek(0)
    with np.load(buf) as z:
        back = AppearanceModel.from_arrays(dict(z), "nodes.mouth.app")
    assert back.shape_weight == model.shape_weight
    assert back.n_params == model.n_params and back.n_shape_modes == model.n_shape_modes
    f, b = model.frame, back.frame
    assert b.size == f.size
    for name in ("shape", "triangles", "pixels", "pixel_triangle", "barycentric", "pad_pixels", "pad_sources"):
        np.testing.assert_array_equal(getattr(b, name), getattr(f, name))
    assert_allclose(back.shape(c), aligned, atol=1e-8)
    assert_allclose(back.texture(c), g, atol=3e-4)
    assert_allclose(back.params(aligned, g), c, atol=1e-3)
    np.testing.assert_array_equal(back.combined_pca.components, model.combined_pca.components)
