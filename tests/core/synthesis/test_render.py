"""Known-answer tests of :mod:`hierface_core.synthesis.render` (FrameRenderer, RenderedFrames).

On the model trained on the embedded synthetic sample speaker (``trained_sample``, exact landmarks).
Expected values are written from the model's own arrays and the definitions (the root mean shape
posed by a rigid transform typed out here, scaled to the output; the still background; eq 2 and
the photometric scale and offset), not from the renderer's results.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.spatial import ConvexHull

from hierface_core.files.pts import read_landmarks
from hierface_core.files.video import iter_frames
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.synthesis.parent_approximation import sample_frame_columns
from hierface_core.synthesis.render import FrameRenderer, RenderedFrames


@pytest.fixture(scope="module")
def model(trained_sample):
    return HierfaceModel.load(trained_sample)


def _posed(points: np.ndarray, pose) -> np.ndarray:
    """``R(theta) p + t`` for a pose (theta, tx, ty), typed out."""
    theta, tx, ty = pose
    c, s = np.cos(theta), np.sin(theta)
    return points @ np.array([[c, -s], [s, c]]).T + [tx, ty]


def _zeros(model, T: int) -> dict:
    return {name: np.zeros((T, node.appearance.n_params)) for name, node in model.nodes.items()}


def _mesh(model) -> np.ndarray:
    """The root's mean mesh: its landmarks and the margin ring (outline points pushed out from the centroid)."""
    root = model.root
    shape = root.appearance.mean_shape
    ring = shape[root.outline]
    return np.r_[shape, ring + root.spec.margin * (ring - shape.mean(0))]


def _outside(points: np.ndarray, size, grow: int = 1) -> np.ndarray:
    """``(H, W)`` bool: pixels outside the convex hull of ``points`` grown by ``grow`` pixels."""
    w, h = size
    mask = np.zeros((h, w), np.uint8)
    hull = points[ConvexHull(points).vertices]
    cv2.fillConvexPoly(mask, np.round(hull - 0.5).astype(np.int32), 1)
    mask = cv2.dilate(mask, np.ones((3, 3), np.uint8), iterations=grow)
    return mask == 0


def test_mean_parameters_give_the_root_mean_shape_in_the_background_pose(model):
    W, H = model.image_size
    out = FrameRenderer(model).render(_zeros(model, 2))
    assert isinstance(out, RenderedFrames)
    assert out.frames.shape == (2, H, W, 3) and out.frames.dtype == np.uint8
    assert out.shapes.shape == (2, 82, 2)
    expected = _posed(model.root.appearance.mean_shape, model.background_pose)
    for t in range(2):
        assert_allclose(out.shapes[t], expected, atol=1e-6)
    assert_array_equal(out.frames[0], out.frames[1])


def test_pixels_outside_the_face_mesh_are_the_background_exactly(model):
    """The feathered alpha is 0 outside the mesh: the background there is untouched, to the last bit
    (the background as it is: not fitted to the face, see the tests of ``fit_background`` below)."""
    out = FrameRenderer(model, fit_background=False).render(_zeros(model, 1))
    outside = _outside(_posed(_mesh(model), model.background_pose), model.image_size)
    assert outside.sum() > 0.5 * outside.size
    assert_array_equal(out.frames[0][outside], model.background[outside])
    # ... and the face is painted inside it (the mean face is not the background frame to the bit).
    assert (out.frames[0] != model.background).any(-1)[~outside].sum() > 100


@pytest.mark.parametrize("size", [(128, 128), (128, 64)])
def test_the_output_size_scales_frames_and_landmarks(model, size):
    W, H = model.image_size
    ow, oh = size
    full = FrameRenderer(model, fit_background=False).render(_zeros(model, 1))
    small = FrameRenderer(model, output_size=size, fit_background=False).render(_zeros(model, 1))
    assert small.frames.shape == (1, oh, ow, 3)
    assert_allclose(small.shapes, full.shapes * [ow / W, oh / H], atol=1e-9)
    if size == (128, 128):
        # Half size: the still background is the 2x2 block mean of the training frame (INTER_AREA), outside
        # the face.
        blocks = model.background.astype(np.float64).reshape(oh, 2, ow, 2, 3).mean((1, 3))
        outside = _outside(_posed(_mesh(model), model.background_pose) / 2, size)
        assert np.abs(small.frames[0].astype(np.float64) - blocks)[outside].max() <= 1.0


def test_the_colour_source_is_the_training_frame_whose_root_parameters_are_given(model):
    """The root's parameters pick the colour source (NOTES.md 12), not the mouth's."""
    frames, other = [10, 200, 500], [600, 30, 800]
    params = {name: node.train_params[frames] for name, node in model.nodes.items()}
    params["mouth"] = model.nodes["mouth"].train_params[other]
    out = FrameRenderer(model).render(params)
    assert_array_equal(out.colour_source, frames)


def test_rendering_the_same_parameters_again_after_reset_gives_identical_frames(model):
    params = {name: node.train_params[[10, 400, 700]] for name, node in model.nodes.items()}
    r = FrameRenderer(model)
    first = r.render(params)
    r.reset()
    again = r.render(params)
    assert_array_equal(first.frames, again.frames)
    assert_array_equal(first.colour_source, again.colour_source)
    assert_array_equal(first.shapes, again.shapes)


def test_photometric_smoothing_is_exponential_across_batches_and_reset_clears_it(model):
    r = FrameRenderer(model, photometric_alpha=0.5)
    s, o = r._photometric("face", np.array([1.0, 3.0, 3.0]), np.array([10.0, 0.0, 0.0]))
    assert_allclose(s, [1.0, 2.0, 2.5])
    assert_allclose(o, [10.0, 5.0, 2.5])
    s, o = r._photometric("face", np.array([3.0]), np.array([0.0]))   # carried over from the last batch
    assert_allclose(s, [2.75])
    assert_allclose(o, [1.25])
    r.reset()
    s, o = r._photometric("face", np.array([3.0]), np.array([0.0]))
    assert_allclose(s, [3.0])
    assert_allclose(o, [0.0])


def test_a_moving_background_gives_each_frame_its_pose_and_pixels_then_the_still_one(model):
    W, H = model.image_size
    base = np.asarray(model.background_pose, float)
    poses = [base + [0.05, 6.0, -4.0], base + [-0.08, -10.0, 3.0]]
    backgrounds = [np.full((H, W, 3), 77, np.uint8), np.full((H, W, 3), (10, 200, 30), np.uint8)]
    r = FrameRenderer(model, background_frames=list(zip(backgrounds, poses)), fit_background=False)
    out = r.render(_zeros(model, 3))
    mean = model.root.appearance.mean_shape
    for t in range(2):
        assert_allclose(out.shapes[t], _posed(mean, poses[t]), atol=1e-6)
        outside = _outside(_posed(_mesh(model), poses[t]), model.image_size)
        assert_array_equal(out.frames[t][outside], backgrounds[t][outside])
    # The moving background has run out: the still frame in its pose.
    assert_allclose(out.shapes[2], _posed(mean, model.background_pose), atol=1e-6)
    outside = _outside(_posed(_mesh(model), model.background_pose), model.image_size)
    assert_array_equal(out.frames[2][outside], model.background[outside])


def _still_shape(model) -> np.ndarray:
    k = int(np.argmin(np.abs(model.train_frames - int(model.info["background_frame"]))))
    return np.asarray(model.train_shapes[k], dtype=np.float64)


def _fixed_ring(model, bg_shape: np.ndarray) -> np.ndarray:
    """The fitted background's fixed ring: the root outline of the background frame's own landmarks pushed
    out by 0.6 of each point's distance from their centroid."""
    outline = np.asarray(model.root.spec.points)[np.asarray(model.root.outline)]
    pts = bg_shape[outline]
    return pts + 0.6 * (pts - pts.mean(0))


def test_a_fitted_background_moves_only_near_the_face_and_the_face_ends_at_its_outline(model):
    """fit_background (the default): the still frame is warped so that its face outline lies on the synthesized
    one, nothing changes outside the fixed ring, and the face is pasted only within its outline pushed out
    by PASTE_MARGIN: between that and the end of the root's mesh the pixels are the warped background's."""
    from hierface_core.synthesis.background import OutlineWarp, face_polygon
    from hierface_core.synthesis.render import PASTE_MARGIN

    out = FrameRenderer(model).render(_zeros(model, 1))
    bg_shape = _still_shape(model)
    synth = out.shapes[0]
    outside = _outside(_fixed_ring(model, bg_shape), model.image_size)
    assert outside.sum() > 0.3 * outside.size
    assert_array_equal(out.frames[0][outside], model.background[outside])
    warped_bg = OutlineWarp.for_model(model)(model.background, bg_shape, synth)
    outline = np.asarray(model.root.spec.points)[np.asarray(model.root.outline)]
    beyond_face = _outside(face_polygon(synth, outline, PASTE_MARGIN), model.image_size, grow=1)
    band = beyond_face & ~outside
    assert band.sum() > 500
    assert_array_equal(out.frames[0][band], warped_bg[band])
    # the mean face is pasted inside its outline
    assert (out.frames[0] != warped_bg).any(-1)[~beyond_face].sum() > 100


def test_a_background_item_may_carry_its_landmarks_and_is_fitted_to_the_face(model):
    """(frame, pose, shape) items are fitted; (frame, pose) items and shape None are not."""
    from hierface_core.synthesis.background import OutlineWarp

    W, H = model.image_size
    rng = np.random.default_rng(0)
    image = cv2.GaussianBlur(rng.integers(0, 255, (H, W, 3)).astype(np.uint8), (0, 0), 3)
    pose = np.asarray(model.background_pose, float)
    own = _still_shape(model) + [4.0, -3.0]  # the frame's face a few pixels off the synthesized one
    items = [(image, pose, own), (image, pose), (image, pose, None)]
    out = FrameRenderer(model, background_frames=items).render(_zeros(model, 3))
    ring = _outside(_fixed_ring(model, own), model.image_size)
    assert_array_equal(out.frames[0][ring], image[ring])
    mesh = _outside(_posed(_mesh(model), pose), model.image_size)
    fitted = OutlineWarp.for_model(model)(image, own, out.shapes[0])
    assert_array_equal(out.frames[0][mesh], fitted[mesh])
    assert (fitted != image)[mesh].any()
    for t in (1, 2):  # not fitted: the whole mesh is pasted over the frame as it is
        assert_array_equal(out.frames[t][mesh], image[mesh])
        assert_array_equal(out.frames[t], out.frames[1])


def test_a_training_frame_rendered_in_its_own_pose_matches_that_frame(model, sample_speaker):
    """Frame i's own parameters, over frame i in frame i's pose: its exact landmarks within a pixel (98 %
    of the shape variance is kept) and its face within 3 grey levels on average."""
    truth = read_landmarks(sample_speaker.landmarks_path).points
    for i in (200, 500):
        f = int(model.train_frames[i])
        image = next(iter(iter_frames(sample_speaker.video_path, f, f + 1)))
        r = FrameRenderer(model, background_frames=[(image, model.train_poses[i])])
        out = r.render({name: node.train_params[i:i + 1] for name, node in model.nodes.items()})
        assert np.abs(out.shapes[0] - truth[f]).max() < 1.0
        inside = ~_outside(out.shapes[0], model.image_size, grow=0)
        inside = cv2.erode(inside.astype(np.uint8), np.ones((3, 3), np.uint8), iterations=3).astype(bool)
        assert np.abs(out.frames[0].astype(np.float64) - image)[inside].mean() < 3.0


def test_without_parent_approximation_the_root_texture_is_eq2_and_the_mouth_is_pasted(model):
    """``merged`` with the plain paste: outside the mouth's paste the root's eq-2 texture in the colour
    source's photometrics; inside it the mouth's own texture resampled onto the root frame, in the
    mouth's source frame's photometrics (first frame of a batch: no smoothing yet)."""
    i, j = 300, 650
    params = {"face": model.nodes["face"].train_params[i:i + 1], "mouth": model.nodes["mouth"].train_params[j:j + 1]}
    r = FrameRenderer(model, parent_approximation=False)
    _, grey, source, root_b = r.merged(params)
    face, mouth = model.nodes["face"], model.nodes["mouth"]
    assert_array_equal(source, [i])
    tp = face.appearance.texture_pca
    b = face.appearance.texture_params(params["face"])
    assert_allclose(root_b, b, atol=1e-4)                     # untouched by the plain paste
    root_grey = (tp.mean + b @ tp.components.T) * face.train_scale[i] + face.train_offset[i]
    paste = mouth.placement.paste_pixels
    assert 0 < len(paste) < face.appearance.frame.n_pixels
    rest = np.setdiff1d(np.arange(face.appearance.frame.n_pixels), paste)
    assert_allclose(grey[0, rest], root_grey[0, rest], atol=1e-2)
    mouth_tex = mouth.appearance.texture(params["mouth"])[0].astype(np.float32)
    resampled = sample_frame_columns(mouth.appearance.frame, mouth_tex[:, None], mouth.placement.paste_source)[:, 0]
    assert_allclose(grey[0, paste], resampled * mouth.train_scale[j] + mouth.train_offset[j], atol=1e-2)


# -- the per-frame fast paths give the straightforward computation's results to the bit ----------------

def _posed_mesh_warp(model, renderer, patch_seed: int):
    """A WarpResult of the root's mean mesh in the background pose at the renderer's output size, holding
    a random patch (every blend weight meets a different foreground and background)."""
    from hierface_core.appearance.warp import WarpResult, warp_maps

    rf = renderer.render_frame
    dest = _posed(_mesh(model), model.background_pose) * renderer.scale
    maps = warp_maps(rf.shape, dest, rf.triangles, renderer.output_size)
    h, w = maps.mask.shape
    patch = np.random.default_rng(patch_seed).integers(0, 256, (h, w, 3), dtype=np.uint8)
    return WarpResult(patch, maps.mask, maps.origin)


@pytest.mark.parametrize("size", [None, (128, 64)])
def test_the_composite_is_the_feathered_float_blend_of_every_pixel(model, size):
    """``floor(background (1 - a) + patch a + 0.5)`` in float32 over the whole box, with a the mesh mask
    zero-padded, eroded by the blur's radius and Gaussian-blurred (typed out here): the same bits."""
    r = FrameRenderer(model, output_size=size)
    warped = _posed_mesh_warp(model, r, 1)
    ow, oh = r.output_size
    frame = np.random.default_rng(2).integers(0, 256, (oh, ow, 3), dtype=np.uint8)
    h, w = warped.mask.shape
    x0, y0 = warped.origin
    f = r.feather
    k = int(2 * round(f) + 1)
    pad = k + 2
    a = np.pad(warped.mask.astype(np.float32), pad)
    a = cv2.erode(a, np.ones((3, 3), np.uint8), iterations=k // 2 + 1)
    a = cv2.GaussianBlur(a, (k, k), f / 2)[pad:pad + h, pad:pad + w][..., None]
    expected = frame.copy()
    region = expected[y0:y0 + h, x0:x0 + w]
    region[:] = (region * (1 - a) + warped.patch * a + 0.5).astype(np.uint8)
    assert 0.02 < ((a > 0) & (a < 1)).mean() < 0.5            # a real band of partial weights
    out = frame.copy()
    r._composite(out, warped)
    assert_array_equal(out, expected)


@pytest.mark.parametrize("size", [None, (128, 128), (200, 150)])
def test_the_reference_image_is_the_yiq_of_the_root_texture_and_the_colour_source(model, size):
    """``_reference_bgr`` (buffers kept between frames) is ``yiq_planes_to_bgr`` of the texture scattered
    into the render frame and the source's I and Q, to the bit, also when the source changes back."""
    from hierface_core.appearance.colour import yiq_planes_to_bgr

    r = FrameRenderer(model, output_size=size)
    rf = r.render_frame
    rng = np.random.default_rng(3)
    for source in (10, 400, 10, 10, 700):
        grey = rng.uniform(-20, 280, rf.n_pixels).astype(np.float32)
        expected = yiq_planes_to_bgr(rf.to_image(grey), r._chroma_image(source))
        assert_array_equal(r._reference_bgr(grey, source), expected)


def test_warp_maps_are_the_affine_of_each_pixels_triangle_with_few_or_many_triangles():
    """``warp_maps``: uint8 labels looked up with cv2.LUT (< 256 triangles) or int32 labels (more), the same
    maps to the bit as each pixel's triangle's affine map evaluated in float32 (typed out here)."""
    from hierface_core.appearance.warp import raster_labels, triangle_affines, triangulate, warp_maps

    rng = np.random.default_rng(4)
    for n in (40, 400):                                       # about 70 and 790 triangles
        src = rng.uniform(5, 195, (n, 2))
        dst = src * 1.1 + rng.normal(0, 1.5, (n, 2)) + [10, 4]
        tri = triangulate(src)
        assert (len(tri) < 256) == (n == 40)
        maps = warp_maps(src, dst, tri, (240, 230))
        x0, y0 = maps.origin
        h, w = maps.mask.shape
        labels = raster_labels(dst - 0.5, tri, x0, y0, w, h)
        A = triangle_affines(src - 0.5, dst - 0.5, tri).astype(np.float32)
        coef = np.concatenate([np.float32([[0, 0, -10, 0, 0, -10]]), A.reshape(-1, 6)])[labels]
        xs = np.arange(x0, x0 + w, dtype=np.float32)[None, :]
        ys = np.arange(y0, y0 + h, dtype=np.float32)[:, None]
        assert_array_equal(maps.mask, labels > 0)
        assert_array_equal(maps.mx, coef[..., 0] * xs + coef[..., 1] * ys + coef[..., 2])
        assert_array_equal(maps.my, coef[..., 3] * xs + coef[..., 4] * ys + coef[..., 5])
        assert_array_equal(raster_labels(dst - 0.5, tri[:255], x0, y0, w, h, dtype=np.uint8),
                           raster_labels(dst - 0.5, tri[:255], x0, y0, w, h))
    with pytest.raises(ValueError):
        raster_labels(dst - 0.5, tri, x0, y0, w, h, dtype=np.uint8)


# -- the linear form of parent-approximation's texture merge ---------------------------------------------

def _mock_hierarchy_model(rng):
    """Four nodes: root ``face`` with children ``mouth`` and ``eyes``, and ``inner`` under ``mouth``;
    random combined models (eq 3's texture rows) and random pastes (a grandchild, two siblings)."""
    from types import SimpleNamespace as NS

    from hierface_core.synthesis.parent_approximation import _Paste

    sizes = {"face": (9, 30), "mouth": (5, 12), "eyes": (4, 7), "inner": (3, 6)}   # n_c, n_g
    nodes = {}
    for name, (n_c, n_g) in sizes.items():
        n_s = 2
        combined = NS(mean=rng.normal(size=n_s + n_g), components=rng.normal(size=(n_s + n_g, n_c)))
        app = NS(n_params=n_c, n_shape_modes=n_s, combined_pca=combined, texture_pca=NS(n_components=n_g),
                 mean_shape=np.zeros((3, 2)))
        nodes[name] = NS(appearance=app, placement=NS(merge_shape=lambda parent, child, pm, cm: parent))
    order = [NS(name="inner", parent="mouth"), NS(name="mouth", parent="face"), NS(name="eyes", parent="face")]
    model = NS(nodes=nodes, hierarchy=NS(root=NS(name="face"), leaves_up=lambda: order))
    pastes = {}
    for spec in order:
        n = int(rng.integers(10, 25))
        f32 = lambda *shape: rng.normal(size=shape).astype(np.float32)  # noqa: E731
        pastes[spec.name] = _Paste(np.arange(n), f32(n), f32(n, sizes[spec.name][1]), f32(n),
                                   f32(n, sizes[spec.parent][1]))
    return model, pastes


def test_the_linear_texture_merge_gives_the_walks_root_parameters_through_two_levels_and_siblings():
    """``features @ K`` against ParentApproximation.merge on eq 3's texture parameters, with every node in
    its own photometric scale and offset (frame by frame)."""
    from hierface_core.synthesis.parent_approximation import ParentApproximation

    rng = np.random.default_rng(5)
    model, pastes = _mock_hierarchy_model(rng)
    pa = ParentApproximation(model, textures=False)
    pa._pastes.update(pastes)
    linear = pa.linear_texture_merge()
    assert linear.n_features == sum(n.appearance.n_params + 2 for n in model.nodes.values())
    T = 4
    c = {name: rng.normal(size=(T, n.appearance.n_params)) for name, n in model.nodes.items()}
    scale = {name: rng.uniform(0.3, 3.0, T) for name in model.nodes}
    offset = {name: rng.uniform(-40, 40, T) for name in model.nodes}
    tex = {}
    for name, node in model.nodes.items():
        a = node.appearance
        tex[name] = (a.combined_pca.mean + c[name] @ a.combined_pca.components.T)[:, a.n_shape_modes:]
    shapes = {name: np.zeros((T, 3, 2)) for name in model.nodes}
    walk = pa.merge(shapes, {k: v.astype(np.float32) for k, v in tex.items()}, scale, offset).texture_params
    assert np.abs(walk - tex["face"]).max() > 1.0                # the pastes move the root
    assert_allclose(linear.features(c, scale, offset) @ linear.K, walk, rtol=1e-4, atol=1e-3)
    with pytest.raises(ValueError):
        ParentApproximation(model, textures=False, approximate=False).linear_texture_merge()


@pytest.mark.parametrize("size", [None, (128, 128)])
def test_the_renderers_root_texture_is_the_merge_walk_then_eq2_within_a_hundredth_of_a_grey_level(model, size):
    """FrameRenderer takes the linear form here (fewer columns than the root's texture modes); its grey
    levels are ParentApproximation.merge's root parameters through eq 2 in the colour source's
    photometrics (no smoothing), the basis resampled to the render frame's scale (typed out)."""
    from hierface_core.synthesis.parent_approximation import ParentApproximation

    frames = [20, 333, 640]
    params = {name: node.train_params[frames] for name, node in model.nodes.items()}
    r = FrameRenderer(model, output_size=size, photometric_alpha=1.0)
    assert r._linear is not None
    _, grey, source, root_b = r.merged(params)
    assert_array_equal(source, frames)
    # Each node's own training frames are their nearest: those frames' photometrics.
    scale = {n: node.train_scale[frames].astype(np.float32) for n, node in model.nodes.items()}
    offset = {n: node.train_offset[frames].astype(np.float32) for n, node in model.nodes.items()}
    tex = {n: node.appearance.texture_params(params[n]).astype(np.float32) for n, node in model.nodes.items()}
    shapes = {n: node.appearance.shape(params[n]) for n, node in model.nodes.items()}
    b = ParentApproximation(model).merge(shapes, tex, scale, offset).texture_params
    assert_allclose(root_b, b, rtol=1e-4, atol=1e-3)
    tp, rf = model.root.appearance.texture_pca, model.root.appearance.frame
    mean, P = tp.mean.astype(np.float32), tp.components.astype(np.float32)
    if size is not None:                                    # half the training size: the render frame's scale
        coords = r.render_frame.source_coordinates(rf.shape)
        mean = sample_frame_columns(rf, mean[:, None], coords, 0.5)[:, 0]
        P = sample_frame_columns(rf, P, coords, 0.5)
    expected = (mean + b @ P.T) * scale["face"][:, None] + offset["face"][:, None]
    assert_allclose(grey, expected, atol=1e-2)
