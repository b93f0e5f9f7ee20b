import numpy as np
from numpy.testing import assert_allclose

from hierface_core.appearance.warp import ReferenceFrame, triangulate, warp_image, warp_to_shape

from _numeric import assert_close


def _grid_shape():
    xs, ys = np.meshgrid(np.linspace(20, 100, 5), np.linspace(30, 110, 5))
    return np.stack([xs.ravel(), ys.ravel()], 1)


def _image(h=140, w=130):
    rng = np.random.default_rng(0)
    img = rng.integers(0, 255, size=(h, w, 3)).astype(np.uint8)
    return img


def test_warp_to_same_shape_is_identity():
    shape = _grid_shape() + np.random.default_rng(2).normal(scale=2, size=(25, 2))
    tri = triangulate(shape)
    img = _image()
    res = warp_to_shape(img, shape, shape, tri, (img.shape[1], img.shape[0]))
    x0, y0 = res.origin
    h, w = res.mask.shape
    assert res.mask.sum() > 0.9 * (80 * 80)
    np.testing.assert_array_equal(res.patch[res.mask], img[y0:y0 + h, x0:x0 + w][res.mask])


def test_translation_warp_moves_pixels():
    shape = _grid_shape()
    tri = triangulate(shape)
    img = _image()
    out = warp_image(img, shape, shape + [5, 3], tri, (130, 140))
    # Interior pixel (50, 60) comes from (45, 57).
    np.testing.assert_array_equal(out[60, 50], img[57, 45])


def test_reference_frame_sample_and_scatter_roundtrip():
    shape = _grid_shape()
    tri = triangulate(shape)
    frame = ReferenceFrame.build(shape, tri)
    # The frame's mean shape is ``shape`` shifted to the frame's origin; sampling an image whose
    # landmarks are the frame's own shape returns the frame pixels themselves.
    ref = frame.to_image(np.arange(frame.n_pixels, dtype=np.float32))
    tex = frame.sample(ref, frame.shape)
    assert_close(tex, np.arange(frame.n_pixels))
    assert frame.mask.sum() == frame.n_pixels


def test_an_affine_move_of_image_and_landmarks_is_undone_by_sampling():
    """Move the image and its landmarks by one affine map (rotation, scale, shear, shift): the shape-free
    texture is the same as before, up to bilinear interpolation of a smooth image."""
    import cv2

    shape = _grid_shape()
    tri = triangulate(shape)
    frame = ReferenceFrame.build(shape, tri)
    yy, xx = np.mgrid[0:140, 0:130].astype(np.float32)
    img = (128 + 60 * np.sin(xx / 9.0) * np.cos(yy / 13.0) + 0.4 * xx).astype(np.float32)
    a = np.deg2rad(12)
    M = np.array([[1.1 * np.cos(a), -np.sin(a) + 0.1, 14.0], [np.sin(a), 0.95 * np.cos(a), -6.0]])
    moved = cv2.warpAffine(img, M, (180, 180), flags=cv2.INTER_CUBIC)
    shape_moved = shape @ M[:, :2].T + M[:, 2]
    before = frame.sample(img, shape)
    after = frame.sample(moved, shape_moved)
    assert before.shape == after.shape == (frame.n_pixels,)
    err = np.abs(after - before)
    assert np.median(err) < 0.5 and err.max() < 4, (np.median(err), err.max())
    # ... and a different move of the landmarks alone is not undone (the test can tell)
    wrong = frame.sample(moved, shape + M[:, 2])
    assert np.median(np.abs(wrong - before)) > 5


def test_triangulation_is_ccw_and_covers_hull():
    shape = _grid_shape()
    tri = triangulate(shape)
    a, b, c = shape[tri[:, 0]], shape[tri[:, 1]], shape[tri[:, 2]]
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    assert (cross > 0).all()
    assert_allclose(np.abs(cross).sum() / 2, 80 * 80)


def test_a_contour_becomes_edges_of_the_triangulation():
    """A thin lens (an inner lip contour) with points around it: Delaunay alone lets triangles cross its contour;
    with ``contours`` every contour edge is a triangle edge and the lens is triangulated by its own points."""
    from hierface_core.appearance.warp import triangulate

    t = np.linspace(0, np.pi, 5)
    upper = np.c_[50 - 40 * np.cos(t), 50 - 3 * np.sin(t)]          # 74..78: corner, upper lip, corner
    lower = np.c_[50 - 40 * np.cos(t[1:-1][::-1]), 50 + 3 * np.sin(t[1:-1][::-1])]
    lens = np.r_[upper, lower]                                        # 8 points in order around the lens
    around = np.c_[50 - 44 * np.cos(np.linspace(0, 2 * np.pi, 12, endpoint=False)),
                   50 - 8 * np.sin(np.linspace(0, 2 * np.pi, 12, endpoint=False))]
    pts = np.r_[lens, around, [[0, 0], [100, 0], [100, 100], [0, 100]]]
    contour = tuple(range(8))
    tri = triangulate(pts, contours=(contour,))
    edges = {frozenset((int(a), int(b))) for t3 in tri for a, b in ((t3[0], t3[1]), (t3[1], t3[2]), (t3[2], t3[0]))}
    for a, b in zip(contour, contour[1:] + contour[:1]):
        assert frozenset((a, b)) in edges
    inside = [t3 for t3 in tri if all(int(v) < 8 for v in t3)]
    assert len(inside) == 6                                           # an 8-gon: 6 triangles of its own points
    # every triangle counter-clockwise in image coordinates, and the plane covered as before
    a, b, c = pts[tri[:, 0]], pts[tri[:, 1]], pts[tri[:, 2]]
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    assert (cross > 0).all()
    plain = triangulate(pts)
    pa, pb, pc = pts[plain[:, 0]], pts[plain[:, 1]], pts[plain[:, 2]]
    def area(x, y, z):
        return np.abs((y[:, 0] - x[:, 0]) * (z[:, 1] - x[:, 1])
                      - (y[:, 1] - x[:, 1]) * (z[:, 0] - x[:, 0])).sum()
    assert np.isclose(area(a, b, c), area(pa, pb, pc))
    # and without the contour this layout has triangles across it (what the test is about)
    plain_inside = [t3 for t3 in plain if all(int(v) < 8 for v in t3)]
    plain_edges = {frozenset((int(a), int(b))) for t3 in plain
                   for a, b in ((t3[0], t3[1]), (t3[1], t3[2]), (t3[2], t3[0]))}
    assert len(plain_inside) < 6 or not all(frozenset((a, b)) in plain_edges
                                           for a, b in zip(contour, contour[1:] + contour[:1]))


def test_a_sliver_does_not_claim_the_pixels_its_larger_neighbours_hold():
    """A closed mouth's lens: two sliver triangles between the lips. The fill claims every pixel a triangle
    touches, so the lens would own the lip line's pixels and map them far out of its source triangle
    (specks of skin along the line); the larger triangles win the shared pixels instead."""
    from hierface_core.appearance.warp import raster_labels, warp_maps

    L, R, U, D = (2.0, 10.0), (38.0, 10.0), (20.0, 9.9), (20.0, 10.1)          # the lens, 0.2 px high
    TL, TR, BL, BR = (0.0, 0.0), (40.0, 0.0), (0.0, 20.0), (40.0, 20.0)
    pts = np.array([L, R, U, D, TL, TR, BL, BR])
    tri = np.array([[0, 2, 3], [2, 1, 3],                                         # the lens first in index order
                    [4, 5, 2], [4, 2, 0], [5, 1, 2], [6, 7, 3], [6, 0, 3], [7, 3, 1]])
    labels = raster_labels(pts - 0.5, tri, 0, 0, 41, 21)
    assert set(np.unique(labels[8:13])) >= {3, 6} and not np.isin(labels, [1, 2]).any()
    # the warp from an open lens: no pixel of the closed one reads farther than a pixel out of its own lip
    src = pts.copy()
    src[2], src[3] = (20.0, 6.0), (20.0, 14.0)
    maps = warp_maps(src, pts, tri, (41, 21))
    assert np.abs(maps.my[8:13, 5:36] - 10.0).max() < 5.5
