import numpy as np
from numpy.testing import assert_allclose

from hierface_core.appearance.pdm import PointDistributionModel
from hierface_core.appearance.procrustes import RigidTransform, align_shapes


def _base(n=12, seed=0):
    return np.random.default_rng(seed).normal(size=(n, 2)) * 10


def test_rigid_transform_roundtrip_and_inverse():
    t = RigidTransform(0.4, np.array([3.0, -7.0]))
    x = _base()
    assert_allclose(t.inverse(t(x)), x, atol=1e-12)
    assert_allclose(t.compose(t.inverse)(x), x, atol=1e-12)
    est = RigidTransform.from_estimate(x, t(x))
    assert_allclose(est.rotation, 0.4, atol=1e-12)
    assert_allclose(est.translation, [3.0, -7.0], atol=1e-12)


def test_procrustes_keeps_scale_and_removes_rotation_and_translation():
    base = _base()
    shapes, truth = [], []
    for i in range(6):
        scaled = base * (1 + 0.1 * i)
        t = RigidTransform(0.25 * i - 0.5, np.array([4.0 * i, -3.0 * i]))
        shapes.append(t(scaled))
        truth.append(scaled - scaled.mean(0))
    gpa = align_shapes(np.array(shapes))
    # Rotation and translation are gone: each aligned shape equals its scaled original (up to one common rotation).
    common = RigidTransform.from_estimate(gpa.aligned[0], truth[0])
    for a, tr in zip(gpa.aligned, truth):
        assert_allclose(common(a), tr, atol=1e-9)
    # Scale is kept: norms grow as 1, 1.1, 1.2, ...
    norms = np.linalg.norm(gpa.aligned.reshape(6, -1), axis=1)
    assert_allclose(norms / norms[0], 1 + 0.1 * np.arange(6), rtol=1e-9)
    # The removed pose puts each aligned shape back in the image.
    for i in range(6):
        assert_allclose(gpa.pose(i)(gpa.aligned[i]), shapes[i], atol=1e-9)


def test_pdm_fit_shape_recovers_pose_and_clamps():
    rng = np.random.default_rng(1)
    base = _base(20)
    mode = rng.normal(size=(20, 2))
    shapes = np.array([RigidTransform(0.1 * rng.normal(), rng.normal(size=2))(base + a * mode)
                       for a in rng.normal(size=50)])
    pdm = PointDistributionModel.fit(shapes, variance_kept=0.999)
    b_true = 1.5 * pdm.pca.std
    pose_true = RigidTransform(0.3, np.array([10.0, 5.0]))
    target = pdm.instance(b_true, pose_true)
    b, pose = pdm.fit_shape(target)
    assert_allclose(b, b_true, atol=1e-6)
    assert_allclose(pose.rotation, 0.3, atol=1e-8)
    assert_allclose(pdm.instance(b, pose), target, atol=1e-6)
    far = RigidTransform(0.0, np.zeros(2))(base + 50.0 * mode)
    b, _ = pdm.fit_shape(far)
    assert np.all(np.abs(b) <= 3 * pdm.pca.std + 1e-9)
