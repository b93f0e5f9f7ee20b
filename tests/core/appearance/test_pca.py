"""Known-answer tests of :mod:`hierface_core.appearance.pca` (PCAModel, fit_pca).

Every data set here has a covariance known by construction: points at +-s_i along the
columns of a known rotation, so the sample covariance is ``sum_i 2 s_i^2 r_i r_i^T / (n - 1)``
and its eigenvectors and eigenvalues are written down before the fit.
"""

from __future__ import annotations

import io

import numpy as np
import pytest
from numpy.testing import assert_allclose

from hierface_core.appearance.pca import PCAModel, fit_pca
from hierface_core.errors import HierfaceError, TrainingError

# Variances 6, 3, 1: total 10, cumulative fractions 0.6, 0.9, 1.0.
VARIANCES = np.array([6.0, 3.0, 1.0])
OFFSET = np.array([5.0, -2.0, 7.0])


def _rotation(theta=np.radians(30), phi=np.radians(50)) -> np.ndarray:
    """A 3-d rotation ``Rz(theta) @ Rx(phi)``; its columns are the known axes."""
    c, s = np.cos(theta), np.sin(theta)
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    c, s = np.cos(phi), np.sin(phi)
    rx = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    return rz @ rx


def _axes_data(variances=VARIANCES, embed: int | None = None):
    """Points at ``mean +- s_i axis_i`` (n = 2 d samples) with sample variance ``variances[i]`` along axis i.

    Returns ``(data (n, f), axes (f, d), mean (f,))``. With ``embed`` the 3-d set is placed in an
    ``embed``-dimensional space through a fixed orthonormal basis (more features than samples:
    the Gram-matrix path of :func:`fit_pca`).
    """
    variances = np.asarray(variances, dtype=np.float64)
    d = len(variances)
    n = 2 * d
    s = np.sqrt(variances * (n - 1) / 2.0)  # sum of squares 2 s^2 over n - 1 = variance
    axes = _rotation()
    mean = OFFSET.copy()
    if embed is not None:
        basis, _ = np.linalg.qr(np.random.default_rng(7).normal(size=(embed, d)))
        axes = basis @ axes
        mean = basis @ OFFSET + 1.5
    rows = []
    for i in range(d):
        rows += [mean + s[i] * axes[:, i], mean - s[i] * axes[:, i]]
    return np.array(rows), axes, mean


@pytest.fixture(params=[None, 8], ids=["covariance", "gram"])
def embed(request):
    """Run a test on the 3-feature data (covariance path) and on 8 features from 6 samples (Gram path)."""
    return request.param


# -- known axes and eigenvalues --------------------------------------------------------------


def test_components_and_variances_are_the_known_axes_and_eigenvalues(embed):
    """With all variance kept, the components are the construction axes (up to sign), the
    variances the known eigenvalues 6, 3, 1, the mean the known centre, and the total 10."""
    data, axes, mean = _axes_data(embed=embed)
    m = fit_pca(data, variance_kept=1.0)
    assert m.n_components == 3
    assert m.n_features == data.shape[1]
    assert_allclose(m.mean, mean, atol=1e-12)
    assert_allclose(m.variances, VARIANCES, rtol=1e-10)
    assert_allclose(m.total_variance, 10.0, rtol=1e-12)
    assert_allclose(np.abs(m.components.T @ axes), np.eye(3), atol=1e-9)
    assert_allclose(m.std, np.sqrt(VARIANCES), rtol=1e-10)
    assert_allclose(m.variance_kept, 1.0, rtol=1e-12)


def test_ellipse_axes_and_eigenvalues():
    """Eight points evenly spaced on an ellipse with semi-axes 4 and 1, rotated by 30 degrees and
    shifted: sum cos^2 = sum sin^2 = 4 and sum cos sin = 0, so the variances are 16 * 4/7 and
    1 * 4/7 along (cos 30, sin 30) and (-sin 30, cos 30)."""
    t = np.arange(8) * np.pi / 4
    a = np.radians(30)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    pts = (np.stack([4 * np.cos(t), np.sin(t)], 1) @ rot.T) + [10.0, -3.0]
    m = fit_pca(pts, variance_kept=1.0)
    assert_allclose(m.variances, [16 * 4 / 7, 4 / 7], rtol=1e-12)
    assert_allclose(m.mean, [10.0, -3.0], atol=1e-12)
    assert_allclose(np.abs(m.components[:, 0] @ [np.cos(a), np.sin(a)]), 1.0, atol=1e-12)
    assert_allclose(np.abs(m.components[:, 1] @ [-np.sin(a), np.cos(a)]), 1.0, atol=1e-12)


def test_points_on_a_line_give_one_mode_even_when_all_variance_is_kept():
    """Five points ``p0 + t u`` with t = 0..4: one mode along u with variance var(t, ddof=1) = 2.5;
    the zero-variance directions are not kept although variance_kept = 1."""
    u = np.array([3.0, 4.0, 0.0]) / 5.0
    pts = np.array([1.0, 2.0, 3.0]) + np.arange(5.0)[:, None] * u
    m = fit_pca(pts, variance_kept=1.0)
    assert m.n_components == 1
    assert_allclose(m.variances, [2.5], rtol=1e-12)
    assert_allclose(m.components[:, 0], u, atol=1e-12)  # largest entry (4/5) positive: sign fixed
    assert_allclose(m.mean, [1.0 + 2 * 0.6, 2.0 + 2 * 0.8, 3.0], atol=1e-12)
    assert_allclose(m.project(pts)[:, 0], np.arange(5.0) - 2.0, atol=1e-12)


def test_components_are_orthonormal_with_largest_entry_positive(embed):
    """The columns are orthonormal and each one's largest-magnitude entry is positive (the
    documented deterministic sign), on data whose sign is otherwise arbitrary."""
    data, _, _ = _axes_data(embed=embed)
    for flip in (1.0, -1.0):
        m = fit_pca(data * flip, variance_kept=1.0)
        assert_allclose(m.components.T @ m.components, np.eye(3), atol=1e-10)
        big = m.components[np.abs(m.components).argmax(axis=0), np.arange(3)]
        assert (big > 0).all()


# -- how many modes ----------------------------------------------------------------------------


@pytest.mark.parametrize("kept, expected", [
    (0.5, 1), (0.6 - 1e-6, 1), (0.6, 1), (0.6 + 1e-6, 2),
    (0.9 - 1e-6, 2), (0.9, 2), (0.9 + 1e-6, 3), (1.0, 3),
])
def test_variance_kept_chooses_the_fewest_modes_that_reach_the_fraction(embed, kept, expected):
    """Fractions 0.6 / 0.9 / 1.0 after 1 / 2 / 3 modes: a threshold met exactly needs no more
    modes, one just above it needs the next mode."""
    data, _, _ = _axes_data(embed=embed)
    m = fit_pca(data, variance_kept=kept)
    assert m.n_components == expected
    assert_allclose(m.variances, VARIANCES[:expected], rtol=1e-10)
    assert_allclose(m.variance_kept, VARIANCES[:expected].sum() / 10.0, rtol=1e-10)
    assert_allclose(m.total_variance, 10.0, rtol=1e-10)  # total counts the dropped modes too


def test_max_components_caps_and_min_components_raises_the_count(embed):
    """max_components caps the count below what the fraction asks; min_components raises it; neither
    goes past the data's rank."""
    data, _, _ = _axes_data(embed=embed)
    assert fit_pca(data, variance_kept=1.0, max_components=2).n_components == 2
    assert fit_pca(data, variance_kept=1.0, max_components=1).n_components == 1
    assert fit_pca(data, variance_kept=0.5, min_components=2).n_components == 2
    assert fit_pca(data, variance_kept=0.5, min_components=10).n_components == 3
    capped = fit_pca(data, variance_kept=1.0, max_components=2)
    assert_allclose(capped.variances, [6.0, 3.0], rtol=1e-10)


def test_never_more_modes_than_samples_minus_one():
    """Three samples in general position in 5-d span a 2-d affine subspace: at most 2 modes."""
    data = np.random.default_rng(3).normal(size=(3, 5))
    m = fit_pca(data, variance_kept=1.0, min_components=4)
    assert m.n_components == 2
    assert_allclose(m.reconstruct(m.project(data)), data, atol=1e-12)


# -- project / reconstruct / clamp ----------------------------------------------------------


def test_project_gives_known_parameters_and_reconstruct_inverts_it(embed):
    """The training points ``mean +- s_i axis_i`` project to ``+-s_i`` on mode i only; reconstruct
    of those parameters gives the points back; project(reconstruct(b)) = b for any b."""
    data, axes, mean = _axes_data(embed=embed)
    m = fit_pca(data, variance_kept=1.0)
    signs = np.sign(np.sum(m.components * axes, axis=0))  # +-1 per mode
    s = np.sqrt(VARIANCES * 5 / 2.0)
    expected = np.zeros((6, 3))
    for i in range(3):
        expected[2 * i, i], expected[2 * i + 1, i] = s[i] * signs[i], -s[i] * signs[i]
    b = m.project(data)
    assert_allclose(b, expected, atol=1e-9)
    assert_allclose(m.reconstruct(b), data, atol=1e-9)
    assert_allclose(m.instance(b), data, atol=1e-9)
    assert_allclose(m.reconstruct(np.zeros(3)), mean, atol=1e-12)
    # A point 2 units along axis 0 from the mean has parameters (2 * sign, 0, 0).
    assert_allclose(m.project(mean + 2.0 * axes[:, 0]), [2.0 * signs[0], 0.0, 0.0], atol=1e-9)
    rnd = np.random.default_rng(0).normal(size=(4, 3))
    assert_allclose(m.project(m.reconstruct(rnd)), rnd, atol=1e-9)


def test_reconstruct_with_fewer_modes_is_the_orthogonal_projection():
    """Keeping 2 of 3 modes, reconstruct(project(x)) removes exactly the part of x - mean along the
    dropped axis."""
    data, axes, mean = _axes_data()
    m = fit_pca(data, variance_kept=0.9)
    x = mean + 1.0 * axes[:, 0] - 2.0 * axes[:, 1] + 3.0 * axes[:, 2]
    assert_allclose(m.reconstruct(m.project(x)), mean + 1.0 * axes[:, 0] - 2.0 * axes[:, 1], atol=1e-9)


def test_clamp_limits_to_n_std_standard_deviations_and_leaves_inside_values_alone():
    """std = (sqrt 6, sqrt 3, 1): clamp moves only values beyond +-n_std s.d., to exactly n_std s.d.,
    with the default n_std = 3."""
    data, _, _ = _axes_data()
    m = fit_pca(data, variance_kept=1.0)
    b = np.array([[10.0, -10.0, 0.5],
                  [-7.0, 5.0, -2.9]])
    assert_allclose(m.clamp(b), [[3 * np.sqrt(6), -3 * np.sqrt(3), 0.5],
                                 [-7.0, 5.0, -2.9]], rtol=1e-12)
    assert_allclose(m.clamp(b, n_std=1.0), [[np.sqrt(6), -np.sqrt(3), 0.5],
                                            [-np.sqrt(6), np.sqrt(3), -1.0]], rtol=1e-12)
    inside = np.array([2.0, -1.5, 0.99])
    np.testing.assert_array_equal(m.clamp(inside, n_std=1.0), inside)
    # Just inside / just outside 3 s.d. of mode 2 (s.d. 1).
    assert m.clamp(np.array([0.0, 0.0, 2.999]))[2] == 2.999
    assert_allclose(m.clamp(np.array([0.0, 0.0, 3.001]))[2], 3.0, rtol=1e-12)


# -- storage -------------------------------------------------------------------------------------


def test_to_arrays_from_arrays_round_trip_through_npz(embed):
    """A model written with to_arrays (through an .npz file) and read with from_arrays is the same
    model: same arrays, same total variance, same projections."""
    data, _, _ = _axes_data(embed=embed)
    m = fit_pca(data, variance_kept=0.9)
    arrays = m.to_arrays("node.shape")
    assert set(arrays) == {"node.shape.mean", "node.shape.components", "node.shape.variances",
                           "node.shape.total_variance"}
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    buf.seek(0)
    with np.load(buf) as z:
        back = PCAModel.from_arrays(dict(z), "node.shape")
    np.testing.assert_array_equal(back.mean, m.mean)
    np.testing.assert_array_equal(back.components, m.components)
    np.testing.assert_array_equal(back.variances, m.variances)
    assert back.total_variance == m.total_variance == pytest.approx(10.0)
    assert isinstance(back.total_variance, float)
    assert back.n_components == 2
    assert_allclose(back.variance_kept, 0.9, rtol=1e-10)
    np.testing.assert_array_equal(back.project(data), m.project(data))


# -- dtypes and overwrite --------------------------------------------------------------------------


def test_float32_overwrite_centres_in_place_and_gives_the_same_model():
    """overwrite=True with float32 data and dtype float32 centres the caller's array in place
    (documented) and fits the same model as a float64 fit, within float32 precision."""
    data, axes, mean = _axes_data(embed=8)
    ref = fit_pca(data, variance_kept=1.0)
    d32 = data.astype(np.float32)
    m = fit_pca(d32, variance_kept=1.0, dtype=np.float32, overwrite=True)
    assert m.components.dtype == np.float32
    assert_allclose(d32.mean(axis=0), 0.0, atol=1e-5)  # centred in place
    assert_allclose(m.mean, mean, atol=1e-5)
    assert_allclose(m.variances, VARIANCES, rtol=1e-5)
    assert_allclose(m.components, ref.components, atol=1e-5)
    # Without overwrite the input is untouched.
    d32b = data.astype(np.float32)
    fit_pca(d32b, variance_kept=1.0, dtype=np.float32)
    np.testing.assert_array_equal(d32b, data.astype(np.float32))


def test_float32_rank_deficient_data_keeps_only_orthonormal_modes():
    """Rank-3 data (6 samples, 8 features) fitted in float32 with variance_kept = 1 (a user's
    ``--variance 1`` on a corpus with repeated frames) should give the 3 real modes with orthonormal
    columns, as PCAModel documents; a 4th mode of variance ~2e-8 and norm^2 far below 1 comes back."""
    data, _, _ = _axes_data(embed=8)
    m = fit_pca(data.astype(np.float32), variance_kept=1.0, dtype=np.float32)
    c = m.components.astype(np.float64)
    assert_allclose(c.T @ c, np.eye(m.n_components), atol=1e-4)
    assert m.n_components == 3


# -- errors ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("bad", [
    np.zeros((1, 4)),            # one sample
    np.zeros(5),                 # not 2-d
    np.zeros((2, 3, 4)),         # not 2-d
    np.zeros((0, 3)),            # no samples
], ids=["one-sample", "1d", "3d", "empty"])
def test_too_few_samples_or_wrong_rank_is_a_training_error(bad):
    """Fewer than 2 samples, or data that is not (n_samples, n_features), raises TrainingError
    (a HierfaceError, so the CLI prints one line)."""
    with pytest.raises(TrainingError, match="at least 2 samples"):
        fit_pca(bad)
    assert issubclass(TrainingError, HierfaceError)


def test_constant_data_is_a_training_error():
    """Identical samples have no variance: TrainingError, not a division by zero."""
    with pytest.raises(TrainingError, match="no variance"):
        fit_pca(np.tile([1.0, 2.0, 3.0], (5, 1)))


@pytest.mark.parametrize("kept", [0.0, -0.1, 1.0001, 2.0])
def test_variance_kept_outside_zero_one_is_a_value_error(kept):
    """variance_kept must lie in (0, 1]: 0, negatives and anything above 1 raise ValueError."""
    data, _, _ = _axes_data()
    with pytest.raises(ValueError, match="variance_kept"):
        fit_pca(data, variance_kept=kept)
