import dataclasses

import numpy as np
from numpy.testing import assert_allclose

from hierface_core.speech_appearance.clusters import (
    ClusterConfig,
    build_cluster_model,
    fit_clustered_model,
    holdout_mask,
)


def _linear_data(n=400, seed=0):
    """Two clusters in which appearance is an exact linear function of one speech direction."""
    rng = np.random.default_rng(seed)
    t = rng.uniform(-1, 1, size=n)
    lab = (np.arange(n) % 2)
    s = np.zeros((n, 3))
    s[:, 0] = t + 5 * lab
    c = np.zeros((n, 4))
    c[:, 0] = 2 * t + 10 * lab
    c[:, 1] = -t
    return c, s, lab


def test_cluster_model_on_exactly_linear_data_predicts_exactly():
    """On data where appearance is an exact linear function of speech in each cluster, both projections
    have a known answer: least squares recovers ``c`` exactly; the paper's ``d = R_s^T (s - s_i)`` (eq 11)
    recovers the deviation from the cluster mean scaled by exactly ``|r_s|^2``, the squared length of the
    eigenvector's speech part (exact only when ``|r_s| = 1``, i.e. when appearance does not vary)."""
    c, s, lab = _linear_data()
    w_c = 2.0
    model = build_cluster_model(c, s, lab, 2, w_c=w_c, speech_precision=np.linalg.pinv(np.cov(s, rowvar=False)),
                                config=ClusterConfig(max_cluster_modes=1, cluster_variance_kept=0.99))
    pred_lstsq, chosen = model.with_options(projection="lstsq").predict(s)
    np.testing.assert_array_equal(chosen, lab)
    assert_allclose(pred_lstsq, c, atol=1e-9)
    # M = [W_c c; s] moves along (2 w_c, -w_c, 0, 0, 1, 0, 0) t: |r_s|^2 = 1 / (5 w_c^2 + 1).
    shrink = 1.0 / (5 * w_c**2 + 1)
    pred_paper, chosen = model.with_options(projection="paper").predict(s)
    np.testing.assert_array_equal(chosen, lab)
    for i in (0, 1):
        rows = lab == i
        centre = model.means[i, :4] / w_c
        assert_allclose(pred_paper[rows] - centre, shrink * (c[rows] - centre), atol=1e-9)


def test_paper_projection_exact_when_speech_rows_orthonormal():
    """``d = R_s^T (s - s_i)`` inverts ``s = s_i + R_s d`` exactly when R_s has orthonormal columns: on a
    cluster whose basis is ``[A; I]`` (speech rows the unit axes, appearance the linear map A), the paper's
    projection gives ``c - c_i = A (s - s_i)`` exactly."""
    rng = np.random.default_rng(3)
    n = 400
    t1, t2, u = rng.normal(size=n), 0.5 * rng.normal(size=n), 0.1 * rng.normal(size=n)
    s = np.stack([t1, t2], 1)
    c = np.stack([3 * t1 - t2, u], 1)   # the means come from real data; the basis is set by hand below
    lab = np.zeros(n, int)
    model = build_cluster_model(c, s, lab, 1, w_c=1.0, speech_precision=np.eye(2),
                                config=ClusterConfig(max_cluster_modes=3, cluster_variance_kept=1.0,
                                                     c_clamp_std=1e9, d_clamp_std=1e9))
    A = np.array([[3.0, -1.0], [0.0, 0.0]])          # c - c_i = A (s - s_i), the speech-driven part
    R = np.vstack([A, np.eye(2)])                     # columns: [A e_j; e_j], speech rows orthonormal
    hand = dataclasses.replace(model, components=R[None], eigenvalues=np.ones((1, 2)), n_modes=np.array([2]))
    pred, _ = hand.with_options(projection="paper").predict(s)
    centre = hand.means[0, :2]
    assert_allclose(pred - centre, (s - hand.means[0, 2:]) @ A.T, atol=1e-9)


def test_soft_choice_matches_hard_when_clusters_are_far_apart():
    c, s, lab = _linear_data()
    model = build_cluster_model(c, s, lab, 2, w_c=1.0, speech_precision=np.eye(3) * 100,
                                config=ClusterConfig(max_cluster_modes=1))
    hard, _ = model.with_options(projection="lstsq").predict(s)
    soft, _ = model.with_options(projection="lstsq", choice="soft").predict(s)
    assert_allclose(soft, hard, atol=1e-6)


def test_clamps_limit_d_and_c():
    """Far-off speech: the +-3 s.d. clamp on d (eq 11's mode weights) alone, then the one on c alone,
    each binding exactly where it should."""
    c, s, lab = _linear_data()
    far = np.array([[100.0, 0, 0]])
    # d's clamp alone (c's out of reach): the prediction sits exactly 3 s.d. of the mode out along r_c.
    m = build_cluster_model(c, s, lab, 2, w_c=1.0, speech_precision=np.eye(3),
                            config=ClusterConfig(max_cluster_modes=1, c_clamp_std=1e9)).with_options(projection="lstsq")
    pred, k = m.predict(far)
    i = int(k[0])
    r, lam = m.components[i, :, 0], m.eigenvalues[i, 0]
    d_free = (far[0, 0] - m.means[i, 4]) / r[4]
    assert abs(d_free) > 3 * np.sqrt(lam)               # the clamp is exercised
    expected = m.means[i, :4] + np.sign(d_free) * 3 * np.sqrt(lam) * r[:4]
    assert_allclose(pred[0], expected, atol=1e-9)
    # c's clamp alone (d's out of reach): components that vary end exactly at 3 s.d. of the cluster.
    m = build_cluster_model(c, s, lab, 2, w_c=1.0, speech_precision=np.eye(3),
                            config=ClusterConfig(max_cluster_modes=1, d_clamp_std=1e9)).with_options(projection="lstsq")
    pred, k = m.predict(far)
    i = int(k[0])
    centre, spread = m.means[i, :4], 3 * m.c_std[i]
    varying = m.c_std[i] > 1e-12
    assert varying.sum() == 2
    assert_allclose(np.abs(pred[0] - centre)[varying], spread[varying], atol=1e-9)
    assert_allclose(pred[0][~varying], centre[~varying], atol=1e-9)


def test_selection_table_and_k_grid():
    rng = np.random.default_rng(0)
    c = rng.normal(size=(300, 5))
    s = c[:, :3] + 0.1 * rng.normal(size=(300, 3))
    cfg = ClusterConfig(k_min=4, k_max=12, k_step=4, n_starts=2)
    model, labels, table = fit_clustered_model(c, s, config=cfg, seed=1)
    assert {r.k for r in table} == {4, 8, 12}
    assert len(table) == 6
    best = min(table, key=lambda r: r.error)
    assert model.k == best.k
    assert labels.shape == (300,)
    # Same seed, same model.
    model2, _, table2 = fit_clustered_model(c, s, config=cfg, seed=1)
    assert_allclose(model2.means, model.means)
    assert [r.error for r in table2] == [r.error for r in table]
    # Never more than a tenth of the frames.
    assert max(ClusterConfig().k_grid(300)) <= 30


def test_holdout_mask_blocks():
    m = holdout_mask(250, 25, 5)
    assert m.sum() == 50
    assert m[100:125].all() and not m[:100].any()
