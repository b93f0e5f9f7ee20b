"""Shape search: similarity pose, PDM with scaling, shape projection, profiles (ASM) and the appearance fit."""

import cv2
import numpy as np
import pytest
from numpy.testing import assert_allclose

from hierface_core.annotation.asm import (
    ActiveShapeModel,
    AppearanceFitter,
    ShapeProjector,
    contour_normals,
    default_mouth_points,
    grey_pyramid,
    template_neighbours,
)
from hierface_core.appearance.pdm import (
    PointDistributionModel,
    SimilarityTransform,
    align_shapes_similarity,
)
from hierface_core.files.landmarks import GROUPS, read_landmarks_json
from hierface_core.files.video import iter_frames


def _base(n=20, seed=0):
    return np.random.default_rng(seed).normal(size=(n, 2)) * 10


# -- similarity pose and the PDM ---------------------------------------------------------------

def test_similarity_transform_estimate_inverse_compose():
    t = SimilarityTransform(1.7, 0.4, np.array([3.0, -7.0]))
    x = _base()
    est = SimilarityTransform.from_estimate(x, t(x))
    assert_allclose(est.to_array(), [1.7, 0.4, 3.0, -7.0], atol=1e-12)
    assert_allclose(t.inverse(t(x)), x, atol=1e-12)
    assert_allclose(t.compose(t.inverse)(x), x, atol=1e-12)
    assert_allclose(t.matrix[:2, :2] @ x[0] + t.matrix[:2, 2], t(x)[0], atol=1e-12)
    assert_allclose(SimilarityTransform.from_array(t.to_array())(x), t(x))


def test_similarity_procrustes_removes_scale():
    base = _base()
    shapes = np.stack([SimilarityTransform(1 + 0.2 * i, 0.3 * i, np.array([5.0 * i, 2.0]))(base) for i in range(5)])
    gpa = align_shapes_similarity(shapes)
    for a in gpa.aligned:
        assert_allclose(a, gpa.aligned[0], atol=1e-9)
    for i in range(5):
        assert_allclose(SimilarityTransform.from_array(gpa.poses[i])(gpa.aligned[i]), shapes[i], atol=1e-9)


def test_pdm_with_scaling_recovers_pose_and_clamps():
    rng = np.random.default_rng(1)
    base = _base()
    shapes = np.stack([SimilarityTransform(1 + 0.1 * rng.normal(), rng.normal() * 0.2, rng.normal(size=2))(
        base + rng.normal(size=base.shape)) for _ in range(15)])
    pdm = PointDistributionModel.fit(shapes, variance_kept=0.999, scaling=True)
    assert pdm.scaling and pdm.pose_type is SimilarityTransform
    b_true = 1.5 * pdm.pca.std
    pose = SimilarityTransform(2.0, -0.3, np.array([100.0, 40.0]))
    target = pdm.instance(b_true, pose)
    b, est = pdm.fit_shape(target)
    assert_allclose(b, b_true, atol=1e-6)
    assert_allclose(est.scale, 2.0, atol=1e-9)
    far = pdm.instance(10 * pdm.pca.std, pose)
    b, _ = pdm.fit_shape(far)
    assert np.all(np.abs(b) <= 3 * pdm.pca.std + 1e-9)


def test_pdm_of_one_shape_is_its_mean():
    base = _base()
    pdm = PointDistributionModel.fit(base[None], scaling=True)
    pose = SimilarityTransform(1.5, 0.2, np.array([1.0, 2.0]))
    b, est = pdm.fit_shape(pose(base))
    assert_allclose(pdm.instance(b, est), pose(base), atol=1e-9)


def test_shape_projector_exact_weighted_and_clamped():
    rng = np.random.default_rng(0)
    base = _base()
    shapes = np.stack([base + rng.normal(size=base.shape) for _ in range(15)])
    pdm = PointDistributionModel.fit(shapes, variance_kept=0.999, scaling=True)
    proj = ShapeProjector.build(pdm)
    pose = SimilarityTransform(1.7, 0.4, np.array([100.0, 50.0]))
    b_true = 0.5 * pdm.pca.std
    target = pdm.instance(b_true, pose)
    x, b = proj(target, n_iter=40)
    assert_allclose(x, target, atol=1e-6)
    assert_allclose(b, b_true, atol=1e-6)
    x, _ = proj(target)  # the default few rounds: close enough for a search step
    assert np.abs(x - target).max() < 0.01
    # A heavily weighted point is held (nearly) exactly, the rest stays near the noisy target.
    noisy = target + rng.normal(size=target.shape) * 0.1
    w = np.ones(len(base))
    w[3] = 1e4
    x, _ = proj(noisy, weights=w)
    assert np.abs(x[3] - noisy[3]).max() < 1e-3
    assert np.abs(x - target).max() < 0.5
    # Parameters never leave +-n_std s.d.
    _, b = proj(pdm.instance(20 * pdm.pca.std, pose), n_std=2.0)
    assert np.all(np.abs(b) <= 2.0 * proj.std + 1e-12)


# -- contours and profiles ----------------------------------------------------------------------

def test_template_neighbours_and_normals():
    nb = template_neighbours()
    assert nb.shape == (82, 2)
    jaw = GROUPS["jaw"]
    assert nb[jaw.start, 0] == jaw.start  # open contour end
    lip = GROUPS["lip_outer"]
    assert nb[lip.start, 0] == lip.start + lip.count - 1  # closed contour wraps
    # On a circle (one closed contour) the normals are radial.
    theta = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    circle = np.stack([np.cos(theta), np.sin(theta)], 1) * 20 + 50
    cnb = np.stack([np.roll(np.arange(16), 1), np.roll(np.arange(16), -1)], 1)
    nrm = contour_normals(circle, cnb)
    radial = (circle - 50) / 20
    assert_allclose(np.abs((nrm * radial).sum(1)), 1.0, atol=1e-9)


def _disc_images(radii, centres, size=128):
    imgs, shapes = [], []
    theta = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    for r, c in zip(radii, centres):
        img = np.full((size, size), 40, np.uint8)
        cv2.circle(img, (int(c[0] * 16), int(c[1] * 16)), int(r * 16), 200, -1, lineType=cv2.LINE_AA, shift=4)
        imgs.append(cv2.GaussianBlur(img, (0, 0), 1.0))
        # Project convention: pixel centres at +0.5; OpenCV drew the circle centred at pixel coordinates c.
        shapes.append(np.stack([np.cos(theta), np.sin(theta)], 1) * r + np.asarray(c) + 0.5)
    return imgs, np.stack(shapes)


def test_asm_search_finds_a_disc_edge():
    imgs, shapes = _disc_images([30, 34, 38], [(60, 62), (64, 60), (66, 66)])
    nb = np.stack([np.roll(np.arange(24), 1), np.roll(np.arange(24), -1)], 1)
    pyrs = [grey_pyramid(i, 3) for i in imgs]
    asm = ActiveShapeModel.build(pyrs, shapes, neighbours=nb, half_length=4, n_levels=3)
    test_img, truth = _disc_images([33], [(63, 61)])
    init = SimilarityTransform(1.0, 0.0, np.array([-5.0, 4.0]))(
        (truth[0] - truth[0].mean(0)) * 0.85 + truth[0].mean(0))
    found = asm.search(grey_pyramid(test_img[0], 3), init, search_length=3, n_iter=6)
    assert np.abs(init - truth[0]).max() > 5
    assert np.linalg.norm(found - truth[0], axis=1).mean() < 0.6
    # A fixed point stays exactly where it was put.
    fixed = np.zeros(24, bool)
    fixed[0] = True
    held = asm.search(grey_pyramid(test_img[0], 3), init, fixed=fixed, search_length=3, n_iter=6)
    assert_allclose(held[0], init[0], atol=0)


# -- appearance fit -----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def sample_frames(sample_speaker):
    ref = read_landmarks_json(sample_speaker.landmarks_path)
    frames = list(iter_frames(sample_speaker.video_path, 100, 140))
    return frames, ref.points[100:140]


def test_appearance_fit_recovers_a_moved_shape(sample_frames):
    frames, P = sample_frames
    train = [0, 10, 20, 30, 39]
    pyrs = {i: grey_pyramid(frames[i], 2) for i in range(len(frames))}
    face = AppearanceFitter.build([pyrs[i] for i in train], P[train], resolutions=(0.5, 1.0),
                                  shape_variance_kept=0.9999)
    assert face.appearance is not None and face.n_pyramid_levels == 2
    errs = {}
    for algorithm in ("forward", "inverse"):
        before, after = [], []
        for f in (5, 15, 25, 35):
            init = SimilarityTransform(1.03, 0.02, np.array([2.5, -2.0]))(P[f] - P[f].mean(0)) + P[f].mean(0)
            out = face.fit(pyrs[f], init, n_iter=30, algorithm=algorithm)
            before.append(np.linalg.norm(init - P[f], axis=1).mean())
            after.append(np.linalg.norm(out - P[f], axis=1).mean())
        errs[algorithm] = np.mean(after)
        assert np.mean(after) < 0.25 * np.mean(before), algorithm
    assert errs["forward"] < 1.0
    # The residual is a quality measure: lower at the truth than at a moved shape.
    moved = P[5] + 3.0
    assert face.texture_residual(pyrs[5], P[5]) < face.texture_residual(pyrs[5], moved)


def test_appearance_fit_of_a_part_keeps_fixed_and_other_points(sample_frames):
    frames, P = sample_frames
    train = [0, 10, 20, 30, 39]
    pyrs = {i: grey_pyramid(frames[i], 2) for i in range(len(frames))}
    mouth = AppearanceFitter.build([pyrs[i] for i in train], P[train], points=default_mouth_points(),
                                   margin=0.35, resolutions=(0.5, 1.0))
    f = 15
    init = P[f].copy()
    init[mouth.points] += np.array([1.5, -1.0])
    fixed = np.zeros(82, bool)
    fixed[62] = True  # a lip corner the user placed
    out = mouth.fit(pyrs[f], init, fixed=fixed, n_iter=20)
    others = np.setdiff1d(np.arange(82), mouth.points)
    assert_allclose(out[others], init[others], atol=0)
    assert_allclose(out[62], init[62], atol=0)
    free = np.setdiff1d(mouth.points, [62])
    assert np.linalg.norm(out[free] - P[f][free], axis=1).mean() < np.linalg.norm(
        init[free] - P[f][free], axis=1).mean()


def test_appearance_fitter_from_one_frame_tracks_pose(sample_frames):
    frames, P = sample_frames
    pyr = grey_pyramid(frames[0], 2)
    face = AppearanceFitter.build([pyr], P[:1], resolutions=(0.5, 1.0))
    assert face.appearance is None and face.projector.n_modes == 0
    init = P[0] + np.array([2.0, 1.5])
    out = face.fit(pyr, init, n_iter=30)
    assert np.linalg.norm(out - P[0], axis=1).mean() < 0.3
