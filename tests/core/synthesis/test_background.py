"""Tests of :mod:`hierface_core.synthesis.background` (OutlineWarp, face_polygon, paste_mask).

Synthetic images with a drawn outline: after the warp the old outline's line is gone and the
new one is where it was asked for; nothing changes when the outlines coincide, nor outside the
fixed outer ring; a move that would fold the mesh is scaled down instead. Then the warp on the
sample model's own background frame and landmarks.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from numpy.testing import assert_array_equal

from hierface_core.appearance.warp import WarpResult
from hierface_core.synthesis.background import OutlineWarp, face_polygon, paste_mask

K = 24
SIZE = (240, 220)  # (w, h)


def _ellipse(centre=(120.0, 105.0), axes=(48.0, 60.0), k=K) -> np.ndarray:
    a = np.linspace(0, 2 * np.pi, k, endpoint=False)
    return np.c_[centre[0] + axes[0] * np.cos(a), centre[1] + axes[1] * np.sin(a)]


def _textured(seed=0) -> np.ndarray:
    """A smooth grey texture (H, W, 3) uint8 around 130, no edges."""
    w, h = SIZE
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.normal(130, 40, (h, w)).astype(np.float32), (0, 0), 6)
    img = (img - img.mean()) * 3 + 130
    return np.repeat(np.clip(img, 0, 255).astype(np.uint8)[..., None], 3, axis=2)


def _draw_outline(img: np.ndarray, poly: np.ndarray, value=20, thickness=2) -> np.ndarray:
    out = img.copy()
    pts = np.round((poly - 0.5) * 16).astype(np.int32)
    cv2.polylines(out, [pts], True, (value, value, value), thickness, cv2.LINE_AA, 4)
    return out


def _sample(img: np.ndarray, pts: np.ndarray) -> np.ndarray:
    g = img[..., 0].astype(np.float32)
    xy = (np.asarray(pts, np.float32) - 0.5)
    return cv2.remap(g, xy[:, :1], xy[:, 1:], cv2.INTER_LINEAR)[:, 0]


def _dense(poly: np.ndarray, step=1.0) -> np.ndarray:
    closed = np.vstack([poly, poly[:1]])
    seg = np.diff(closed, axis=0)
    L = np.r_[0, np.cumsum(np.hypot(*seg.T))]
    s = np.arange(0, L[-1], step)
    return np.c_[np.interp(s, L, closed[:, 0]), np.interp(s, L, closed[:, 1])]


def _outside(poly: np.ndarray, pad: int = 5) -> np.ndarray:
    """(H, W) bool: pixels clear of ``poly`` (filled and dilated by ``pad``)."""
    w, h = SIZE
    m = np.zeros((h, w), np.uint8)
    cv2.fillPoly(m, [np.round((poly - 0.5) * 16).astype(np.int32)], 1, cv2.LINE_8, 4)
    m = cv2.dilate(m, np.ones((2 * pad + 1, 2 * pad + 1), np.uint8))
    return m == 0


@pytest.fixture(scope="module")
def warp():
    return OutlineWarp.build(np.arange(K), inner_margin=0.12, outer_margin=0.6)


# -- OutlineWarp ---------------------------------------------------------------------

def test_build_mesh_is_valid(warp):
    src, dst, share = warp.meshes(_ellipse(), _ellipse())
    assert src.shape == (1 + 3 * K, 2) and warp.triangles.shape == (5 * K, 3)
    assert share == 1.0
    a, b, c = (src[warp.triangles[:, i]] for i in range(3))
    area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    assert np.all(area > 0) or np.all(area < 0)  # one orientation: no fold, no degenerate triangle
    # the triangles tile the outer ring's polygon: their areas sum to its area
    outer = src[1 + 2 * K:]
    x, y = outer.T
    poly_area = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    assert abs(0.5 * np.abs(area).sum() - poly_area) < 1e-6 * poly_area


def test_build_rejects_bad_arguments():
    with pytest.raises(ValueError):
        OutlineWarp.build([0, 1])
    with pytest.raises(ValueError):
        OutlineWarp.build(np.arange(5), inner_margin=0.5, outer_margin=0.4)
    with pytest.raises(ValueError):
        OutlineWarp.build(np.arange(5), step=0)


def test_identity_when_the_outlines_coincide(warp):
    img = _draw_outline(_textured(), _ellipse())
    out = warp(img, _ellipse(), _ellipse())
    assert out is not img
    assert_array_equal(out, img)
    # in place: the same
    buf = img.copy()
    assert warp(buf, _ellipse(), _ellipse(), out=buf) is buf
    assert_array_equal(buf, img)


def test_old_outline_gone_new_outline_where_asked(warp):
    old = _ellipse()
    new = _ellipse(centre=(126.0, 100.0), axes=(43.0, 56.0))  # moved 6, -5 and narrower: like the synthesized jaw
    img = _draw_outline(_textured(), old)
    out = warp(img, old, new)
    plain = _textured()
    # along the old line, where it is more than 3 px from the new one, the dark line is gone
    d_old = _dense(old)
    d_new = _dense(new)
    far = np.min(np.hypot(*(d_old[:, None] - d_new[None]).transpose(2, 0, 1)), axis=1) > 3.0
    assert far.mean() > 0.5
    before_line = _sample(img, d_old[far])
    after_line = _sample(out, d_old[far])
    assert before_line.mean() < 60  # the line is there before (value 20, antialiased)
    assert np.median(after_line) > 90  # and gone after: texture values around 130
    assert np.abs(after_line - _sample(plain, d_old[far])).mean() < 35
    # along the new outline the line is there
    assert _sample(out, d_new).mean() < 60
    # every pixel's edge strength: the strongest edges lie on the new outline
    g = cv2.Sobel(out[..., 0].astype(np.float32), cv2.CV_32F, 1, 0) ** 2 + \
        cv2.Sobel(out[..., 0].astype(np.float32), cv2.CV_32F, 0, 1) ** 2
    ys, xs = np.nonzero(g > np.percentile(g, 99.5))
    near_new = np.min(np.hypot(*(np.c_[xs + 0.5, ys + 0.5][:, None] - d_new[None]).transpose(2, 0, 1)), axis=1)
    assert np.median(near_new) < 2.0


def test_no_change_outside_the_outer_ring(warp):
    old = _ellipse()
    new = _ellipse(centre=(126.0, 100.0), axes=(43.0, 56.0))
    img = _draw_outline(_textured(1), old)
    out = warp(img, old, new)
    src, _, _ = warp.meshes(old, new)
    outer = src[1 + 2 * K:]
    keep = _outside(outer)
    assert keep.sum() > 1000
    assert_array_equal(out[keep], img[keep])
    assert np.any(out != img)


def test_continuous_at_the_outer_ring(warp):
    """The displacement falls to 0 at the fixed ring: just inside it the image hardly changes."""
    old = _ellipse()
    new = _ellipse(centre=(126.0, 100.0), axes=(43.0, 56.0))
    img = _textured(2)
    out = warp(img, old, new)
    src, dst, _ = warp.meshes(old, new)
    c = src[0]
    outer = src[1 + 2 * K:]
    just_inside = _dense(c + 0.97 * (outer - c))
    w, h = SIZE
    ok = (just_inside[:, 0] > 1) & (just_inside[:, 0] < w - 1) & (just_inside[:, 1] > 1) & (just_inside[:, 1] < h - 1)
    diff = np.abs(_sample(out, just_inside[ok]) - _sample(img, just_inside[ok]))
    assert diff.mean() < 2.0


def test_a_folding_move_is_scaled_down(warp):
    old = _ellipse()
    far = _ellipse(axes=(48.0 * 2.2, 60.0 * 2.2))  # beyond the fixed ring (1.6x)
    src, dst, share = warp.meshes(old, far)
    assert 0.0 < share < 1.0
    a, b, c = (dst[warp.triangles[:, i]] for i in range(3))
    area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    assert np.all(area < 0) or np.all(area > 0)
    # the outline moved by that share of the way
    np.testing.assert_allclose(dst[1:1 + K], old + share * (far - old))
    img = _textured(3)
    out = warp(img, old, far)
    keep = _outside(src[1 + 2 * K:])
    assert_array_equal(out[keep], img[keep])


def test_maps_are_warp_maps_inside_the_mesh_and_the_identity_outside(warp):
    from hierface_core.appearance.warp import warp_maps

    old = _ellipse()
    new = _ellipse(centre=(123.0, 103.0), axes=(46.0, 57.0))
    src, dst, _ = warp.meshes(old, new)
    ref = warp_maps(src, dst, warp.triangles, SIZE)
    origin, mx, my = warp.maps(old, new, SIZE)
    assert origin == ref.origin and mx.shape == ref.mask.shape
    assert_array_equal(mx[ref.mask], ref.mx[ref.mask])
    assert_array_equal(my[ref.mask], ref.my[ref.mask])
    h, w = mx.shape
    gx, gy = np.meshgrid(np.arange(origin[0], origin[0] + w), np.arange(origin[1], origin[1] + h))
    assert_array_equal(mx[~ref.mask], gx[~ref.mask])
    assert_array_equal(my[~ref.mask], gy[~ref.mask])
    assert warp.maps(old, old, SIZE) is None


def test_sampled_displacement_is_the_exact_warp(warp):
    """step 4 against step 1 (the exact piecewise-affine warp, the default) for a move of a few pixels."""
    old = _ellipse()
    new = _ellipse(centre=(123.0, 103.0), axes=(46.0, 57.0))
    exact = warp
    coarse = OutlineWarp.build(np.arange(K), step=4)
    (o1, mx1, my1), (o4, mx4, my4) = exact.maps(old, new, SIZE), coarse.maps(old, new, SIZE)
    # on the pixels both boxes hold
    x0, y0 = max(o1[0], o4[0]), max(o1[1], o4[1])
    x1 = min(o1[0] + mx1.shape[1], o4[0] + mx4.shape[1])
    y1 = min(o1[1] + mx1.shape[0], o4[1] + mx4.shape[0])
    def crop(m, o):
        return m[y0 - o[1]:y1 - o[1], x0 - o[0]:x1 - o[0]]
    err = np.hypot(crop(mx1, o1) - crop(mx4, o4), crop(my1, o1) - crop(my4, o4))
    assert err.size > 10000 and err.max() < 0.5 and err.mean() < 0.02
    img = _draw_outline(_textured(6), old)
    diff = np.abs(exact(img, old, new).astype(int) - coarse(img, old, new).astype(int))
    assert diff.mean() < 0.2
    # the exact maps are the identity outside the mesh, and the mesh's affine maps inside
    src, dst, _ = exact.meshes(old, new)
    gx = np.arange(o1[0], o1[0] + mx1.shape[1])[None, :]
    gy = np.arange(o1[1], o1[1] + mx1.shape[0])[:, None]
    moved = np.hypot(mx1 - gx, my1 - gy)
    assert moved.max() > 3.0
    keep = _outside(src[1 + 2 * K:], pad=1)[o1[1]:o1[1] + mx1.shape[0], o1[0]:o1[0] + mx1.shape[1]]
    assert np.all(moved[keep] == 0)


def test_non_finite_shapes_leave_the_frame(warp):
    img = _draw_outline(_textured(7), _ellipse())
    bad = _ellipse()
    bad[3] = np.nan
    assert_array_equal(warp(img, _ellipse(), bad), img)
    assert_array_equal(warp(img, bad, _ellipse()), img)
    assert warp.meshes(_ellipse(), bad)[2] == 0.0


def test_deterministic_and_input_untouched(warp):
    old = _ellipse()
    new = _ellipse(centre=(118.0, 110.0), axes=(50.0, 57.0))
    img = _draw_outline(_textured(4), old)
    copy = img.copy()
    a = warp(img, old, new)
    b = warp(img, old, new)
    assert_array_equal(a, b)
    assert_array_equal(img, copy)
    buf = img.copy()
    warp(buf, old, new, out=buf)  # in place gives the same as out of place
    assert_array_equal(buf, a)


def test_greyscale_and_offscreen_ring(warp):
    """A ring beyond the image's edge is clipped; a 2-D image works too."""
    old = _ellipse(centre=(40.0, 200.0))
    new = _ellipse(centre=(44.0, 196.0))
    img = _textured(5)[..., 0].copy()
    out = warp(img, old, new)
    assert out.shape == img.shape and out.dtype == img.dtype


# -- paste_mask ------------------------------------------------------------------------

def test_paste_mask_keeps_only_the_polygon():
    patch = np.full((40, 50, 3), 7, np.uint8)
    mask = np.ones((40, 50), bool)
    mask[:, :5] = False
    wr = WarpResult(patch, mask, (10, 20))
    square = np.array([[12.0, 22.0], [32.0, 22.0], [32.0, 42.0], [12.0, 42.0]])  # output pixels 12..31, 22..41
    out = paste_mask(wr, square)
    assert out.patch is patch and out.origin == (10, 20)
    inner = np.zeros((40, 50), bool)
    inner[2:22, 2:22] = True  # centres inside
    outer = np.zeros((40, 50), bool)
    outer[1:23, 1:23] = True  # and at most the pixels the boundary crosses
    assert np.all(out.mask[inner & mask]) and not np.any(out.mask & ~outer)
    assert not np.any(out.mask & ~mask)
    # the original mask still limits it
    assert not out.mask[:, :5].any()
    empty = WarpResult(np.zeros((0, 0, 3), np.uint8), np.zeros((0, 0), bool), (0, 0))
    assert paste_mask(empty, square) is empty
    with pytest.raises(ValueError):
        paste_mask(wr, square[:2])


def test_face_polygon():
    shape = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0], [5.0, 5.0]])
    outline = np.array([0, 1, 2, 3])
    assert_array_equal(face_polygon(shape, outline, 0.0), shape[:4])
    np.testing.assert_allclose(face_polygon(shape, outline, 0.2), [[-1, -1], [11, -1], [11, 11], [-1, 11]])


# -- on the sample model ---------------------------------------------------------------

@pytest.fixture(scope="module")
def model(trained_sample):
    from hierface_core.speech_appearance.model import HierfaceModel

    return HierfaceModel.load(trained_sample)


def _still_shape(model) -> np.ndarray:
    k = int(np.argmin(np.abs(model.train_frames - int(model.info["background_frame"]))))
    return np.asarray(model.train_shapes[k], dtype=np.float64)


def test_model_outline_warp(model):
    w = OutlineWarp.for_model(model)
    root = model.root
    assert_array_equal(w.outline, np.asarray(root.spec.points)[np.asarray(root.outline)])
    assert w.inner_margin == root.spec.margin == 0.12
    bg = model.background
    shape = _still_shape(model)
    assert_array_equal(w(bg, shape, shape), bg)
    # the synthesized jaw a few pixels narrower and higher: only the face's surroundings change
    target = shape.copy()
    jaw = np.arange(17)
    c = shape[jaw].mean(0)
    target[jaw] = c + 0.94 * (shape[jaw] - c) + [0.0, -3.0]
    out = w(bg, shape, target)
    src, dst, share = w.meshes(shape, target)
    assert share == 1.0
    keep = np.zeros(bg.shape[:2], np.uint8)
    cv2.fillPoly(keep, [np.round((src[1 + 2 * len(w.outline):] - 0.5) * 16).astype(np.int32)], 1, cv2.LINE_8, 4)
    keep = cv2.dilate(keep, np.ones((11, 11), np.uint8)) == 0
    assert_array_equal(out[keep], bg[keep])
    assert np.any(out != bg)
