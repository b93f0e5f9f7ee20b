import numpy as np
from numpy.testing import assert_allclose

from hierface_core.clusters import ClusterConfig, build_cluster_model, fit_clustered_model, holdout_mask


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
    c, s, lab = _linear_data()
    w_c = 1.0
    model = build_cluster_model(c, s, lab, 2, w_c=w_c, speech_precision=np.linalg.pinv(np.cov(s, rowvar=False)),
                                config=ClusterConfig(max_cluster_modes=1, cluster_variance_kept=0.99))
    for projection in ("paper", "lstsq"):
        m = model.with_options(projection=projection)
        pred, chosen = m.predict(s)
        np.testing.assert_array_equal(chosen, lab)
        if projection == "lstsq":
            assert_allclose(pred, c, atol=1e-9)
    # The paper's projection R_s^T is exact only for orthonormal speech rows; least squares is exact.
    pred_lstsq, _ = model.with_options(projection="lstsq").predict(s)
    assert_allclose(pred_lstsq, c, atol=1e-9)


def test_paper_projection_exact_when_speech_rows_orthonormal():
    # With W_c chosen so that the eigenvector's speech and appearance parts are equal in size,
    # R_s^T recovers d up to the factor |R_s|^2; exactness needs |R_s| = 1, i.e. all variance in speech.
    rng = np.random.default_rng(3)
    t = rng.uniform(-1, 1, size=200)
    s = np.stack([t, np.zeros(200)], 1)
    c = np.stack([1e-9 * t], 1)  # appearance nearly constant: the eigenvector is (almost) pure speech
    lab = np.zeros(200, int)
    model = build_cluster_model(c, s, lab, 1, w_c=1.0, speech_precision=np.eye(2),
                                config=ClusterConfig(max_cluster_modes=1))
    pred, _ = model.predict(s)
    assert_allclose(pred, c, atol=1e-8)


def test_soft_choice_matches_hard_when_clusters_are_far_apart():
    c, s, lab = _linear_data()
    model = build_cluster_model(c, s, lab, 2, w_c=1.0, speech_precision=np.eye(3) * 100,
                                config=ClusterConfig(max_cluster_modes=1))
    hard, _ = model.with_options(projection="lstsq").predict(s)
    soft, _ = model.with_options(projection="lstsq", choice="soft").predict(s)
    assert_allclose(soft, hard, atol=1e-6)


def test_clamps_limit_d_and_c():
    c, s, lab = _linear_data()
    model = build_cluster_model(c, s, lab, 2, w_c=1.0, speech_precision=np.eye(3),
                                config=ClusterConfig(max_cluster_modes=1))
    far = np.array([[100.0, 0, 0]])
    pred, k = model.with_options(projection="lstsq").predict(far)
    i = int(k[0])
    centre = model.means[i, :4]
    assert np.all(np.abs(pred[0] - centre) <= 3 * model.c_std[i] + 1e-9)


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
