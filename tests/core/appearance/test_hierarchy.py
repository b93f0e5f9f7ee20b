"""Known-answer tests of the hierarchy (paper section 5) and of the one merge walk, parent-approximation.

Modules: :mod:`hierface_core.files.hierarchy` (NodeSpec, Hierarchy, leaves_up, the named presets and
``--hierarchy``'s argument, the margin ring, ChildPlacement, place_child) and
:mod:`hierface_core.synthesis.parent_approximation` (sample_frame_columns, ParentApproximation, merged_shapes;
overlapping siblings).

The merge tests use tiny models built by hand, not trained: every node's mean shape is a subset of
one integer-coordinate "global" shape (:func:`_global_shape`), so every child's shape-free frame
sits in its parent's frame at a whole-pixel shift. A child's texture resampled onto its parent is
then the child's own pixel values, and the expected grey levels can be written down from one
global pixel grid (:func:`_global_pixels`): expectations below come from that grid and from the
definitions in NOTES.md 10-11 (offsets from the child's mean added to the parent's mean; the
rough estimate projected through the parent's texture PCA), never from the module under test.
"""

from __future__ import annotations

import json
import types

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from hierface_core.appearance.combined import AppearanceModel
from hierface_core.appearance.pca import PCAModel
from hierface_core.appearance.placement import ChildPlacement, outline_indices, place_child, with_ring
from hierface_core.appearance.procrustes import RigidTransform
from hierface_core.appearance.warp import ReferenceFrame, triangulate
from hierface_core.errors import ConfigError, TrainingError
from hierface_core.files import hierarchy as hierarchy_module
from hierface_core.files.hierarchy import (
    ALL_GROUPS,
    DEFAULT_HIERARCHY,
    HIERARCHIES,
    HIERARCHY_DESCRIPTIONS,
    Hierarchy,
    NodeSpec,
    hierarchy_from_argument,
    hierarchy_name,
    tree_text,
)
from hierface_core.files.landmarks import N_POINTS
from hierface_core.speech_appearance.model import NodeModel
from hierface_core.synthesis.parent_approximation import ParentApproximation, merged_shapes, sample_frame_columns

from _numeric import assert_close

FRAME_MARGIN = 3  # ReferenceFrame.build's default margin: frame pixel = global pixel - min + 3


def _rot(theta: float) -> np.ndarray:
    """Counter-clockwise rotation matrix (y-up reading), typed out."""
    return np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])


# -- NodeSpec and Hierarchy ------------------------------------------------------------------------


def test_node_points_are_the_sorted_union_of_its_groups():
    # The template: jaw 0-16, brows 17-36, eyes 37-52, nose 53-61, lip_outer 62-73, lip_inner 74-81.
    assert_array_equal(NodeSpec("m", ("lip_inner", "lip_outer")).points, np.arange(62, 82))
    assert_array_equal(NodeSpec("j", ("lip_inner", "jaw")).points, np.r_[np.arange(0, 17), np.arange(74, 82)])
    assert_array_equal(NodeSpec("f", ALL_GROUPS).points, np.arange(N_POINTS))
    assert NodeSpec("e", ("eye_left",)).points.tolist() == list(range(37, 45))


@pytest.mark.parametrize("kwargs", [dict(name="", groups=("jaw",)), dict(name="x", groups=()),
                                    dict(name="x", groups=("jaw",), margin=2.5),
                                    dict(name="x", groups=("jaw",), margin=-0.1),
                                    dict(name="x", groups=("jaw",), texture_scale=0.0),
                                    dict(name="x", groups=("jaw",), texture_scale=5.0),
                                    dict(name="x", groups=("jaw",), parent=3)])
def test_node_spec_refuses_out_of_range_values(kwargs):
    with pytest.raises(ConfigError):
        NodeSpec(**kwargs)


def test_node_spec_and_hierarchy_round_trip_through_dicts():
    spec = NodeSpec("jaw", ("jaw", "lip_outer"), "face", margin=0.25, texture_scale=0.5)
    assert spec.to_dict() == {"name": "jaw", "groups": ["jaw", "lip_outer"], "parent": "face", "margin": 0.25,
                              "texture_scale": 0.5}
    assert NodeSpec.from_dict(spec.to_dict()) == spec
    assert Hierarchy.from_dict(DEFAULT_HIERARCHY.to_dict()) == DEFAULT_HIERARCHY


def test_the_default_hierarchy_is_the_papers_face_and_mouth():
    h = DEFAULT_HIERARCHY
    assert [n.name for n in h.nodes] == ["face", "mouth"]
    assert h.root.name == "face" and h.root.parent is None
    assert_array_equal(h.root.points, np.arange(N_POINTS))
    assert h["mouth"].parent == "face"
    assert_array_equal(h["mouth"].points, np.arange(62, 82))
    assert [n.name for n in h.children("face")] == ["mouth"]
    assert [n.name for n in h.leaves_up()] == ["mouth"]


def _three_levels() -> Hierarchy:
    """The paper's own example: the mouth under a jaw node under the whole face."""
    return Hierarchy((NodeSpec("face", ALL_GROUPS), NodeSpec("jaw", ("jaw", "lip_outer", "lip_inner"), "face"),
                      NodeSpec("mouth", ("lip_outer", "lip_inner"), "jaw")))


def test_leaves_up_visits_a_grandchild_before_its_parent():
    h = _three_levels()
    assert [n.name for n in h.leaves_up()] == ["mouth", "jaw"]
    assert [n.name for n in h.children("face")] == ["jaw"]
    assert [n.name for n in h.children("jaw")] == ["mouth"]
    # A branch of depth 1 listed after the deep one: the depth decides, not the listing order.
    wide = Hierarchy((NodeSpec("face", ALL_GROUPS), NodeSpec("eyes", ("eye_left", "eye_right"), "face"),
                      NodeSpec("jaw", ("jaw", "lip_outer", "lip_inner"), "face"),
                      NodeSpec("mouth", ("lip_outer", "lip_inner"), "jaw"),
                      NodeSpec("inner", ("lip_inner",), "mouth")))
    order = [n.name for n in wide.leaves_up()]
    assert order[:2] == ["inner", "mouth"]
    assert sorted(order[2:]) == ["eyes", "jaw"]
    assert "face" not in order


@pytest.mark.parametrize("nodes", [
    # the root must come first
    (NodeSpec("mouth", ("lip_outer",), "face"), NodeSpec("face", ALL_GROUPS)),
    # a parent must precede its child
    (NodeSpec("face", ALL_GROUPS), NodeSpec("mouth", ("lip_outer",), "jaw"), NodeSpec("jaw", ("jaw", "lip_outer"),
                                                                                         "face")),
    # names are unique
    (NodeSpec("face", ALL_GROUPS), NodeSpec("face", ("jaw",), "face")),
    # a child's points are a subset of its parent's
    (NodeSpec("face", ALL_GROUPS), NodeSpec("jaw", ("jaw",), "face"), NodeSpec("mouth", ("lip_outer",), "jaw")),
    # unknown group
    (NodeSpec("face", ("jaw", "chin"),),),
])
def test_hierarchy_refuses_inconsistent_trees(nodes):
    with pytest.raises(TrainingError):
        Hierarchy(tuple(nodes))


# -- the named presets and --hierarchy's argument ----------------------------------------------------


def test_the_presets_are_the_papers_tree_the_jaw_example_and_the_full_face():
    assert list(HIERARCHIES) == ["paper", "jaw", "full"] and set(HIERARCHY_DESCRIPTIONS) == set(HIERARCHIES)
    assert HIERARCHIES["paper"] == DEFAULT_HIERARCHY
    parents = {name: {n.name: n.parent for n in h.nodes} for name, h in HIERARCHIES.items()}
    assert parents["paper"] == {"face": None, "mouth": "face"}
    assert parents["jaw"] == {"face": None, "jaw": "face", "mouth": "jaw"}
    assert parents["full"] == {"face": None, "jaw": "face", "mouth": "jaw", "eyes": "face", "brows": "face"}
    # Points typed out from the template's ranges (jaw 0-16, brows 17-36, eyes 37-52, lips 62-81).
    full = HIERARCHIES["full"]
    assert full["jaw"].points.tolist() == [*range(0, 17), *range(62, 82)]
    assert full["mouth"].points.tolist() == list(range(62, 82))
    assert full["eyes"].points.tolist() == list(range(37, 53))
    assert full["brows"].points.tolist() == list(range(17, 37))
    for name, h in HIERARCHIES.items():
        assert_array_equal(h.root.points, np.arange(N_POINTS))            # every root is the whole template
        assert h.root == DEFAULT_HIERARCHY.root and h["mouth"].margin == DEFAULT_HIERARCHY["mouth"].margin, name
    assert [n.name for n in full.leaves_up()] == ["mouth", "jaw", "eyes", "brows"]
    assert (full["jaw"].margin, full["eyes"].margin, full["brows"].margin) == (0.1, 0.1, 0.1)
    assert HIERARCHIES["jaw"]["jaw"] == full["jaw"] and HIERARCHIES["jaw"]["mouth"] == full["mouth"]
    assert [tree_text(h) for h in HIERARCHIES.values()] == [
        "face > mouth", "face > jaw > mouth", "face > jaw > mouth, face > eyes, face > brows"]


def test_a_preset_is_named_after_a_round_trip_and_an_edited_tree_is_not():
    for name, h in HIERARCHIES.items():
        again = Hierarchy.from_dict(json.loads(json.dumps(h.to_dict())))
        assert again == h and hierarchy_name(again) == name
    # The groups of a node in another order are the same node (its points are their sorted union).
    doc = HIERARCHIES["full"].to_dict()
    doc[3]["groups"] = ["eye_right", "eye_left"]
    assert hierarchy_name(Hierarchy.from_dict(doc)) == "full"
    # Anything else is no preset: a margin, a name, a parent, the root's margin, a node more or less.
    for change in (dict(margin=0.2), dict(name="eyes2"), dict(texture_scale=0.5)):
        doc = HIERARCHIES["full"].to_dict()
        doc[3].update(change)
        assert hierarchy_name(Hierarchy.from_dict(doc)) is None, change
    doc = HIERARCHIES["jaw"].to_dict()
    doc[2]["parent"] = "face"
    assert hierarchy_name(Hierarchy.from_dict(doc)) is None
    assert hierarchy_name(Hierarchy(HIERARCHIES["full"].nodes[:3])) == "jaw"
    assert hierarchy_name(Hierarchy(HIERARCHIES["full"].nodes[:4])) is None
    assert hierarchy_name(Hierarchy((NodeSpec("face", ALL_GROUPS),))) is None


def test_hierarchy_from_argument_takes_a_preset_name_or_a_file_of_nodes(tmp_path, monkeypatch):
    for name, h in HIERARCHIES.items():
        assert hierarchy_from_argument(name) is h
    custom = Hierarchy((NodeSpec("face", ALL_GROUPS, margin=0.2),
                        NodeSpec("lips", ("lip_outer", "lip_inner"), "face", margin=0.3, texture_scale=2.0)))
    path = tmp_path / "tree.json"
    path.write_text(json.dumps(custom.to_dict()))
    assert hierarchy_from_argument(path) == custom and hierarchy_from_argument(str(path)) == custom
    (tmp_path / "full.json").write_text(json.dumps(HIERARCHIES["full"].to_dict(), indent=1))
    assert hierarchy_name(hierarchy_from_argument(tmp_path / "full.json")) == "full"
    # A preset's name wins over a file of that name in the current folder; ./NAME reads the file.
    monkeypatch.chdir(tmp_path)
    (tmp_path / "jaw").write_text(json.dumps(custom.to_dict()))
    assert hierarchy_from_argument("jaw") is HIERARCHIES["jaw"]
    assert hierarchy_from_argument("./jaw") == custom


@pytest.mark.parametrize("content, says", [
    (None, "hierarchy file not found"),
    ("[{", "is not a readable hierarchy file"),
    (b"\xff\xfe", "not UTF-8"),
    ('{"nodes": []}', "is not a valid hierarchy: a hierarchy must be a list of 1 to 32 nodes"),
    ("[]", "a hierarchy must be a list of 1 to 32 nodes"),
    ('[{"name": "face", "groups": ["jaw", "chin"]}]', "unknown landmark group 'chin'"),
    ('[{"name": "face", "groups": ["jaw"], "margin": 9}]', "margin must be a number in 0..2"),
    ('[{"name": "face", "groups": ["jaw", "nose"]}, {"name": "m", "groups": ["lip_outer"], "parent": "face"}]',
     "node 'm' has points its parent 'face' lacks"),
    ('[{"name": "face", "groups": ["jaw", "lip_outer"]}]', "has 29 points, not the template's 82"),
])
def test_hierarchy_from_argument_explains_a_bad_file(tmp_path, content, says):
    path = tmp_path / "tree.json"
    if isinstance(content, str):
        path.write_text(content)
    elif content is not None:
        path.write_bytes(content)
    with pytest.raises(ConfigError, match=says) as refused:
        hierarchy_from_argument(path)
    assert str(path) in str(refused.value) and "\n" not in str(refused.value)


def test_hierarchy_from_argument_refuses_unknown_names_folders_devices_and_large_files(tmp_path, monkeypatch):
    for name in ("Full", "eyes", "paper "):
        with pytest.raises(ConfigError, match=r"unknown hierarchy .*presets paper, jaw, full"):
            hierarchy_from_argument(name)
    for path, says in ((tmp_path, "is a folder"), ("/dev/zero", "not a regular file")):
        with pytest.raises(ConfigError, match=says) as refused:
            hierarchy_from_argument(path)
        assert "presets paper, jaw, full" in str(refused.value)
    big = tmp_path / "big.json"
    big.write_text(json.dumps(DEFAULT_HIERARCHY.to_dict()))
    monkeypatch.setattr(hierarchy_module, "MAX_HIERARCHY_BYTES", big.stat().st_size - 1)
    with pytest.raises(ConfigError, match="a hierarchy file is at most"):
        hierarchy_from_argument(big)


# -- the margin ring -------------------------------------------------------------------------------


def test_outline_of_a_square_with_an_interior_point_is_its_four_corners_in_hull_order():
    pts = np.array([[0.5, 0.5], [0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)
    out = outline_indices(pts)
    assert out.dtype == np.int64
    assert sorted(out.tolist()) == [1, 2, 3, 4]
    # Hull order: consecutive outline points are neighbours on the square (never its diagonal).
    for a, b in zip(out, np.roll(out, -1)):
        assert np.abs(pts[a] - pts[b]).sum() == 1.0


def test_with_ring_pushes_outline_points_out_from_the_centroid_by_the_margin():
    # Square of half-side 1 around (5, 5) with its centre point: centroid (5, 5).
    shape = np.array([[5, 5], [4, 4], [6, 4], [6, 6], [4, 6]], dtype=float)
    outline = np.array([1, 2, 3, 4])
    ring = with_ring(shape[None], outline, 0.5)[0]
    assert ring.shape == (9, 2)
    assert_array_equal(ring[:5], shape)
    assert_allclose(ring[5:], [[3.5, 3.5], [6.5, 3.5], [6.5, 6.5], [3.5, 6.5]])
    # A batch: each frame's ring about its own centroid (a frame moved by (10, -2) has its ring moved too).
    batch = with_ring(np.stack([shape, shape + [10, -2]]), outline, 0.5)
    assert batch.shape == (2, 9, 2)
    assert_allclose(batch[1], ring + [10, -2])
    # No margin or no outline: the shapes as they are.
    assert_array_equal(with_ring(shape[None], outline, 0.0)[0], shape)
    assert_array_equal(with_ring(shape[None], np.zeros(0, np.int64), 0.5)[0], shape)


# -- ChildPlacement.merge_shape ----------------------------------------------------------------------


def _placement(child_in_parent, rotation: float, translation=(0.0, 0.0)) -> ChildPlacement:
    return ChildPlacement(np.asarray(child_in_parent, np.int64), RigidTransform(rotation, np.array(translation)),
                          np.zeros(0, np.int64), np.zeros((0, 2), np.float32))


@pytest.fixture
def shapes_for_merge():
    rng = np.random.default_rng(3)
    parent_mean = rng.normal(size=(9, 2)) * 10
    child_mean = rng.normal(size=(3, 2)) * 10 + 50  # the child's own aligned frame: anywhere
    return parent_mean, child_mean, np.array([5, 2, 7])


def test_merge_shape_with_everything_at_its_mean_leaves_the_parent_unchanged(shapes_for_merge):
    parent_mean, child_mean, cip = shapes_for_merge
    p = _placement(cip, 0.4, (3.0, -7.0))
    out = p.merge_shape(parent_mean[None], child_mean[None], parent_mean, child_mean)
    assert out.shape == (1, 9, 2)
    assert_allclose(out[0], parent_mean, atol=1e-12)


def test_merge_shape_moves_exactly_the_child_points_by_the_placed_offset(shapes_for_merge):
    parent_mean, child_mean, cip = shapes_for_merge
    rng = np.random.default_rng(4)
    theta = 0.3
    d = rng.normal(size=(2, 3, 2))                      # two frames, an offset per child point
    parent_shapes = parent_mean + rng.normal(size=(2, 9, 2))  # the parent's own synthesized shapes
    p = _placement(cip, theta, (100.0, 100.0))          # translation plays no part in offsets
    out = p.merge_shape(parent_shapes, child_mean + d, parent_mean, child_mean)
    expected = parent_shapes.copy()
    expected[:, cip] = parent_mean[cip] + np.einsum("ij,tnj->tni", _rot(theta), d)
    assert_allclose(out, expected, atol=1e-12)
    others = np.setdiff1d(np.arange(9), cip)
    assert_array_equal(out[:, others], parent_shapes[:, others])


def test_merge_shape_quarter_turn_by_hand():
    """A child a quarter turn from its parent: an offset (1, 0) of the child is (0, 1) in the parent."""
    parent_mean = np.zeros((4, 2))
    child_mean = np.array([[10.0, 10.0], [20.0, 10.0]])
    p = _placement([3, 1], np.pi / 2)
    child = child_mean + [[1.0, 0.0], [0.0, 2.0]]
    out = p.merge_shape(parent_mean[None], child[None], parent_mean, child_mean)[0]
    assert_allclose(out, [[0, 0], [-2, 0], [0, 0], [0, 1]], atol=1e-12)


def test_merge_shape_gives_the_child_precedence_over_the_parent(shapes_for_merge):
    """Section 5: the child's shape replaces the parent's at the child's points (child at its mean:
    those points go back to the parent's mean, whatever the parent synthesized there)."""
    parent_mean, child_mean, cip = shapes_for_merge
    parent_shapes = parent_mean + np.random.default_rng(5).normal(size=(1, 9, 2))
    before = parent_shapes.copy()
    out = _placement(cip, 0.2).merge_shape(parent_shapes, child_mean[None], parent_mean, child_mean)
    assert_allclose(out[0, cip], parent_mean[cip], atol=1e-12)
    others = np.setdiff1d(np.arange(9), cip)
    assert_array_equal(out[0, others], parent_shapes[0, others])
    assert_array_equal(parent_shapes, before)           # the input is not modified


# -- hand-built models -------------------------------------------------------------------------------


def _global_shape() -> np.ndarray:
    """Integer coordinates for the jaw (a U below) and both lip contours (ellipses round (30, 30))."""
    g = np.zeros((N_POINTS, 2))
    a = np.radians(np.arange(180, -180, -30))
    g[62:74] = np.c_[np.round(30 + 12 * np.cos(a)), np.round(30 - 7 * np.sin(a))]
    a = np.radians(np.arange(180, -180, -45))
    g[74:82] = np.c_[np.round(30 + 7 * np.cos(a)), np.round(30 - 3 * np.sin(a))]
    a = np.radians(np.linspace(180, 0, 17))
    g[0:17] = np.c_[np.round(30 + 22 * np.cos(a)), np.round(14 + 36 * np.sin(a))]
    return g


GLOBAL = _global_shape()


def _global_pixels(frame: ReferenceFrame, mean: np.ndarray) -> np.ndarray:
    """``(n_pixels, 2)`` integer global pixel (x, y) of each of a frame's texture pixels."""
    ys, xs = np.divmod(frame.pixels, frame.size[0])
    return np.stack([xs, ys], 1) + mean.min(0).astype(np.int64) - FRAME_MARGIN


def _keys(xy: np.ndarray) -> list[tuple[int, int]]:
    return [(int(x), int(y)) for x, y in xy]


def _appearance(mean_shape, frame, tex_mean, tex_components) -> AppearanceModel:
    """Shape basis: every coordinate (b_s = x - mean); combined: the identity, so c = [x - mean ; b_g]."""
    n2, k = mean_shape.size, tex_components.shape[1]
    shape = PCAModel(mean_shape.ravel().astype(np.float64), np.eye(n2), np.ones(n2), float(n2))
    tex = PCAModel(np.asarray(tex_mean, np.float64), np.asarray(tex_components, np.float64), np.ones(k), float(k))
    combined = PCAModel(np.zeros(n2 + k), np.eye(n2 + k), np.ones(n2 + k), float(n2 + k))
    return AppearanceModel(shape, tex, 1.0, combined, frame)


def _hand_model(hierarchy: Hierarchy, textures, pose=(0.0, 0.0, 0.0)):
    """A model with only what the merge walk reads; ``textures(name, global_xy) -> (mean, components)``."""
    frames, means, nodes = {}, {}, {}
    for spec in hierarchy.nodes:
        assert spec.margin == 0
        mean = GLOBAL[spec.points]
        frames[spec.name], means[spec.name] = ReferenceFrame.build(mean, triangulate(mean)), mean
    for spec in hierarchy.nodes:
        frame, mean = frames[spec.name], means[spec.name]
        placement = None
        if spec.parent is not None:
            placement = place_child(hierarchy[spec.parent], spec, frames[spec.parent], means[spec.parent], frame,
                                    mean, np.zeros(0, np.int64))
        tm, tc = textures(spec.name, _global_pixels(frame, mean))
        app = _appearance(mean, frame, tm, tc)
        nodes[spec.name] = NodeModel(spec, app, None, np.zeros(0, np.int64), placement, np.zeros((1, app.n_params)),
                                     np.ones(1), np.zeros(1))
    return types.SimpleNamespace(hierarchy=hierarchy, nodes=nodes, background_pose=np.array(pose, float))


LIPS = Hierarchy((NodeSpec("lips", ("lip_outer", "lip_inner")), NodeSpec("inner", ("lip_inner",), "lips")))
CHAIN = Hierarchy((NodeSpec("root", ("jaw", "lip_outer", "lip_inner")),
                   NodeSpec("lips", ("lip_outer", "lip_inner"), "root"), NodeSpec("inner", ("lip_inner",), "lips")))


def _grey_image(seed=0) -> np.ndarray:
    """A global grey-level image (y, x) of 60x60 pixels: the face every node sees."""
    return np.random.default_rng(seed).uniform(40, 220, size=(60, 60))


def _at(image: np.ndarray, xy: np.ndarray) -> np.ndarray:
    return image[xy[:, 1], xy[:, 0]]


def _orthonormal(rng, n: int, k: int, support: np.ndarray | None = None) -> np.ndarray:
    """``(n, k)`` orthonormal columns, zero outside the boolean ``support``."""
    support = np.ones(n, bool) if support is None else support
    q, _ = np.linalg.qr(rng.normal(size=(int(support.sum()), k)))
    out = np.zeros((n, k))
    out[support] = q
    return out


def test_place_child_on_whole_pixel_shifts_maps_each_parent_pixel_to_the_same_global_pixel():
    model = _hand_model(CHAIN, lambda name, xy: (np.zeros(len(xy)), np.ones((len(xy), 1)) / np.sqrt(len(xy))))
    for child, parent, local in (("lips", "root", np.arange(17, 37)), ("inner", "lips", np.arange(12, 20))):
        pc, pp = model.nodes[child], model.nodes[parent]
        pl = pc.placement
        assert_array_equal(pl.child_in_parent, local)     # the child's points among the parent's (sorted) points
        # The child's mean is the parent's mean at those points: the placement is the identity.
        assert pl.to_parent.rotation == pytest.approx(0.0, abs=1e-12)
        assert_allclose(pl.to_parent.translation, [0, 0], atol=1e-9)
        child_xy = _global_pixels(pc.appearance.frame, pc.appearance.mean_shape)
        parent_xy = _global_pixels(pp.appearance.frame, pp.appearance.mean_shape)
        where = {k: i for i, k in enumerate(_keys(parent_xy))}
        expected = sorted(where[k] for k in _keys(child_xy))
        assert_array_equal(pl.paste_pixels, expected)     # exactly the child's pixels, placed on the parent
        # The source of each pasted pixel: the same global pixel in the child's frame (pixel-centre coords).
        lo = pc.appearance.mean_shape.min(0) - FRAME_MARGIN
        assert_close(pl.paste_source, parent_xy[pl.paste_pixels] - lo)


def test_place_child_finds_the_rotation_between_child_and_parent_frames():
    h = LIPS
    parent_mean = GLOBAL[h["lips"].points]
    theta, centre, shift = 0.25, parent_mean[12:].mean(0), np.array([4.0, -9.0])
    # The child aligned in a frame turned by -theta about the lip centre and moved: child = R(-theta)(p - c) + u.
    child_mean = (parent_mean[12:] - centre) @ _rot(-theta).T + shift
    pframe = ReferenceFrame.build(parent_mean, triangulate(parent_mean))
    cframe = ReferenceFrame.build(child_mean, triangulate(child_mean))
    pl = place_child(h["lips"], h["inner"], pframe, parent_mean, cframe, child_mean, np.zeros(0, np.int64))
    assert pl.to_parent.rotation == pytest.approx(theta, abs=1e-12)
    assert_allclose(pl.to_parent.translation, centre - _rot(theta) @ shift, atol=1e-9)   # p = R(theta) child + t
    assert_allclose(pl.to_parent(child_mean), parent_mean[12:], atol=1e-9)
    assert_array_equal(pl.child_in_parent, np.arange(12, 20))


# -- sample_frame_columns -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def square_frame():
    """A 40x30 rectangle: over 1200 pixels (more than one 1024-column row of remap maps)."""
    shape = np.array([[0, 0], [40, 0], [40, 30], [0, 30], [20, 15]], dtype=float)
    return ReferenceFrame.build(shape, triangulate(shape))


def _frame_xy(frame: ReferenceFrame) -> np.ndarray:
    ys, xs = np.divmod(frame.pixels, frame.size[0])
    return np.stack([xs, ys], 1)


def test_sample_frame_columns_at_pixel_centres_returns_the_pixels(square_frame):
    f = square_frame
    assert f.n_pixels > 1024
    vectors = np.random.default_rng(0).uniform(-50, 50, size=(f.n_pixels, 6)).astype(np.float32)  # 6: two chunks
    xy = _frame_xy(f)
    order = np.random.default_rng(1).permutation(f.n_pixels)   # any order of coordinates
    out = sample_frame_columns(f, vectors, xy[order].astype(np.float32))
    assert out.shape == (f.n_pixels, 6) and out.dtype == np.float32
    assert_array_equal(out, vectors[order])


def test_sample_frame_columns_half_a_pixel_off_gives_the_mean_of_two_neighbours(square_frame):
    f = square_frame
    vectors = np.random.default_rng(2).uniform(0, 100, size=(f.n_pixels, 5)).astype(np.float32)
    xy = _frame_xy(f)
    index = {k: i for i, k in enumerate(_keys(xy))}
    # Interior pixels with a right-hand and a lower neighbour inside the mesh.
    picks = [(x, y) for (x, y) in _keys(xy) if (x + 1, y) in index and (x, y + 1) in index][::7]
    here = np.array([index[p] for p in picks])
    right = np.array([index[(x + 1, y)] for x, y in picks])
    below = np.array([index[(x, y + 1)] for x, y in picks])
    coords = xy[here].astype(np.float32)
    out_x = sample_frame_columns(f, vectors, coords + np.float32([0.5, 0.0]))
    out_y = sample_frame_columns(f, vectors, coords + np.float32([0.0, 0.5]))
    assert_close(out_x, (vectors[here] + vectors[right]) / 2)
    assert_close(out_y, (vectors[here] + vectors[below]) / 2)


def test_sample_frame_columns_blur_keeps_a_constant_constant_away_from_the_edge(square_frame):
    f = square_frame
    vectors = np.full((f.n_pixels, 1), 7.0, np.float32)
    centre = np.array([[20.0, 15.0]], np.float32)   # 15 px from every edge
    assert_allclose(sample_frame_columns(f, vectors, centre, blur_sigma=1.5), [[7.0]], atol=1e-4)


# -- ParentApproximation: two levels -------------------------------------------------------------------


S_P, O_P, S_C, O_C = 2.0, 10.0, 0.5, 30.0      # photometric scale and offset of parent and child


def _node_xy(hierarchy: Hierarchy, name: str) -> np.ndarray:
    mean = GLOBAL[hierarchy[name].points]
    return _global_pixels(ReferenceFrame.build(mean, triangulate(mean)), mean)


def _lips_grid():
    """Global pixels of the parent ``lips`` and the child ``inner``, the parent index of each child pixel,
    and the parent pixels the child covers."""
    pxy, cxy = _node_xy(LIPS, "lips"), _node_xy(LIPS, "inner")
    where = {k: i for i, k in enumerate(_keys(pxy))}
    child_at = np.array([where[k] for k in _keys(cxy)])
    inside = np.zeros(len(pxy), bool)
    inside[child_at] = True
    return pxy, cxy, child_at, inside


def _lips_model(child_mean, child_components, parent_components):
    """Parent ``lips`` (mean: the global image normalised with S_P, O_P), child ``inner``."""
    image = _grey_image()

    def textures(name, xy):
        if name == "lips":
            return (_at(image, xy) - O_P) / S_P, parent_components
        return child_mean, child_components

    return _hand_model(LIPS, textures)


def _grey(app: AppearanceModel, b: np.ndarray, s: np.ndarray, o: np.ndarray) -> np.ndarray:
    """Denormalised texture (eq 2 then the photometric scale and offset), typed out: (T, n_pixels)."""
    tp = app.texture_pca
    return (tp.mean + b @ tp.components.T) * s[:, None] + o[:, None]


def _merge(model, b_parent, b_child, s_p, o_p, s_c, o_c, *, approximate=True):
    pa = ParentApproximation(model, approximate=approximate)
    shapes = {name: n.appearance.mean_shape[None].repeat(len(b_parent), 0) for name, n in model.nodes.items()}
    tex = {"lips": np.asarray(b_parent, np.float32), "inner": np.asarray(b_child, np.float32)}
    return pa.merge(shapes, tex, {"lips": s_p, "inner": s_c}, {"lips": o_p, "inner": o_c})


def test_child_equal_to_the_parent_over_the_paste_leaves_the_parent_parameters_unchanged():
    rng = np.random.default_rng(10)
    pxy, cxy, child_at, _ = _lips_grid()
    P = _orthonormal(rng, len(pxy), 3)
    C = _orthonormal(rng, len(cxy), 2)
    b_p, b_c = np.array([[1.5, -2.0, 0.7]]), np.array([[0.8, -0.3]])
    # The parent's grey levels at the child's pixels, written in the child's own normalisation (S_C, O_C).
    parent_grey = _at(_grey_image(), cxy) + S_P * (P[child_at] @ b_p[0])
    c_mean = (parent_grey - O_C) / S_C - C @ b_c[0]
    model = _lips_model(c_mean, C, P)
    merged = _merge(model, b_p, b_c, np.array([S_P]), np.array([O_P]), np.array([S_C]), np.array([O_C]))
    assert merged.pastes == []
    assert_allclose(merged.texture_params, b_p, atol=2e-4)
    assert merged.shape.shape == (1, 20, 2)


def test_a_child_differing_by_a_parent_mode_is_reproduced_exactly_inside_the_paste():
    """Parent modes: e1 inside the child's region, e2 and e3 outside it; the child is the parent plus
    alpha * e1 (in the parent's normalisation). The projection keeps all of it."""
    rng = np.random.default_rng(11)
    pxy, cxy, child_at, inside = _lips_grid()
    P = np.concatenate([_orthonormal(rng, len(pxy), 1, inside), _orthonormal(rng, len(pxy), 2, ~inside)], 1)
    b_p, alpha = np.array([[0.9, -1.2, 2.0]]), 3.0
    target = _at(_grey_image(), cxy) + S_P * (P[child_at] @ b_p[0] + alpha * P[child_at, 0])  # child grey levels
    model = _lips_model((target - O_C) / S_C, np.zeros((len(cxy), 1)), P)
    s, o = np.array([S_P]), np.array([O_P])
    merged = _merge(model, b_p, np.zeros((1, 1)), s, o, np.array([S_C]), np.array([O_C]))
    # Known answer: only e1's parameter moves, by alpha (the child's difference over the parent's scale).
    assert_allclose(merged.texture_params, b_p + [[alpha, 0.0, 0.0]], atol=2e-4)
    app = model.nodes["lips"].appearance
    grey = _grey(app, merged.texture_params.astype(np.float64), s, o)
    assert_allclose(grey[0, child_at], target, atol=2e-3)             # the child's grey levels, inside the paste
    before = _grey(app, b_p, s, o)
    assert_allclose(grey[0, ~inside], before[0, ~inside], atol=2e-3)  # and the parent's own everywhere else


def test_parent_approximation_is_the_rough_estimate_projected_through_the_parent_texture_model():
    """NOTES.md 11 written out: paste the child's grey levels over the parent's, normalise with the
    parent's photometrics, project through the parent's texture PCA; any child, per-frame photometrics."""
    rng = np.random.default_rng(12)
    P = _orthonormal(rng, 286, 4)
    C = _orthonormal(rng, 76, 3)
    c_mean = rng.normal(size=76)
    pxy, cxy, child_at, _ = _lips_grid()
    assert len(pxy) == 286 and len(cxy) == 76
    model = _lips_model(c_mean, C, P)
    T = 3
    b_p, b_c = rng.normal(size=(T, 4)), rng.normal(size=(T, 3))
    s_p, o_p = np.array([2.0, 1.5, 3.0]), np.array([10.0, -4.0, 0.0])
    s_c, o_c = np.array([0.5, 4.0, 1.0]), np.array([30.0, 2.0, -7.0])
    merged = _merge(model, b_p, b_c, s_p, o_p, s_c, o_c)
    parent_app = model.nodes["lips"].appearance
    rough = _grey(parent_app, b_p, s_p, o_p)
    rough[:, child_at] = (c_mean + b_c @ C.T) * s_c[:, None] + o_c[:, None]
    expected = ((rough - o_p[:, None]) / s_p[:, None] - parent_app.texture_pca.mean) @ P
    assert merged.texture_params.shape == (T, 4)
    assert_allclose(merged.texture_params, expected, atol=1e-3)


def test_without_parent_approximation_the_child_grey_levels_are_pasted_as_they_are():
    rng = np.random.default_rng(13)
    P = _orthonormal(rng, 286, 2)
    C = _orthonormal(rng, 76, 2)
    c_mean = rng.normal(size=76)
    _, _, child_at, _ = _lips_grid()
    model = _lips_model(c_mean, C, P)
    b_p, b_c = rng.normal(size=(2, 2)).astype(np.float32), rng.normal(size=(2, 2))
    s_c, o_c = np.array([0.5, 2.0]), np.array([30.0, 5.0])
    merged = _merge(model, b_p, b_c, np.array([2.0, 2.0]), np.array([1.0, 1.0]), s_c, o_c, approximate=False)
    assert_array_equal(merged.texture_params, b_p)                       # the parent's, untouched
    assert len(merged.pastes) == 1
    pixels, grey = merged.pastes[0]
    assert_array_equal(np.sort(pixels), np.sort(child_at))
    # The child's grey levels (eq 2 and its own photometrics), each at its parent pixel.
    expected = (c_mean + b_c @ C.T) * s_c[:, None] + o_c[:, None]
    order = {int(p): i for i, p in enumerate(pixels)}
    assert_allclose(grey[:, [order[int(p)] for p in child_at]], expected, atol=1e-3)


# -- ParentApproximation: three levels -----------------------------------------------------------------


SCALES = {"root": 1.5, "lips": 2.5, "inner": 0.5}
OFFSETS = {"root": 5.0, "lips": -20.0, "inner": 40.0}
BETAS = {"root": 0.7, "lips": -1.3, "inner": 2.2}


def _chain_model():
    """Every node: the global image in its own photometrics, plus one mode, a bump on the inner lips."""
    image = _grey_image(1)
    bump = np.zeros_like(image)
    inner_mean = GLOBAL[CHAIN["inner"].points]
    inner_xy = _global_pixels(ReferenceFrame.build(inner_mean, triangulate(inner_mean)), inner_mean)
    bump[inner_xy[:, 1], inner_xy[:, 0]] = np.random.default_rng(14).uniform(0.5, 1.5, len(inner_xy))
    bump /= np.linalg.norm(bump)

    def textures(name, xy):
        return (_at(image, xy) - OFFSETS[name]) / SCALES[name], _at(bump, xy)[:, None]

    return _hand_model(CHAIN, textures), image, bump


def test_the_walk_merges_a_grandchild_into_the_root_through_its_parent():
    model, image, bump = _chain_model()
    names = ("root", "lips", "inner")
    shapes = {n: model.nodes[n].appearance.mean_shape[None].copy() for n in names}
    d_inner = np.random.default_rng(15).normal(size=(8, 2))
    d_outer = np.random.default_rng(16).normal(size=(12, 2))
    shapes["inner"] = shapes["inner"] + d_inner
    shapes["lips"][0, :12] += d_outer            # the lips node's own outer-lip shape ...
    shapes["lips"][0, 12:] += 100.0              # ... and inner-lip points the inner node overrides
    tex = {n: np.array([[BETAS[n]]], np.float32) for n in names}
    scale = {n: np.array([SCALES[n]]) for n in names}
    offset = {n: np.array([OFFSETS[n]]) for n in names}
    merged = ParentApproximation(model).merge(shapes, tex, scale, offset)
    # Shape: root = jaw 0-16, outer lips 17-28, inner lips 29-36 (its points, sorted).
    root_mean = model.nodes["root"].appearance.mean_shape
    expected = root_mean.copy()
    expected[17:29] += d_outer
    expected[29:37] += d_inner
    assert_allclose(merged.shape[0], expected, atol=1e-9)
    # Texture: inner -> lips moves the lips' mode to S_inner*B_inner/S_lips; lips -> root then gives the
    # root S_inner*B_inner/S_root: the root's bump is the inner node's, in grey levels.
    assert_allclose(merged.texture_params, [[SCALES["inner"] * BETAS["inner"] / SCALES["root"]]], rtol=1e-4)
    root = model.nodes["root"]
    xy = _global_pixels(root.appearance.frame, root.appearance.mean_shape)
    grey = _grey(root.appearance, merged.texture_params.astype(np.float64), scale["root"], offset["root"])
    assert_allclose(grey[0], _at(image, xy) + SCALES["inner"] * BETAS["inner"] * _at(bump, xy), atol=2e-3)


def test_without_parent_approximation_every_paste_indexes_the_root_frame():
    model, image, bump = _chain_model()
    names = ("root", "lips", "inner")
    shapes = {n: model.nodes[n].appearance.mean_shape[None] for n in names}
    tex = {n: np.array([[BETAS[n]]], np.float32) for n in names}
    scale = {n: np.array([SCALES[n]]) for n in names}
    offset = {n: np.array([OFFSETS[n]]) for n in names}
    merged = ParentApproximation(model, approximate=False).merge(shapes, tex, scale, offset)
    root = model.nodes["root"]
    xy = _global_pixels(root.appearance.frame, root.appearance.mean_shape)
    grey = _grey(root.appearance, np.array([[BETAS["root"]]]), scale["root"], offset["root"])
    for pixels, child_grey in merged.pastes:     # as FrameRenderer.merged applies them
        grey[:, pixels] = child_grey
    inner = model.nodes["inner"]
    ixy = set(_keys(_global_pixels(inner.appearance.frame, inner.appearance.mean_shape)))
    in_inner = np.array([k in ixy for k in _keys(xy)])
    # Inside the inner lips: the inner node's grey levels (it has precedence over the lips node).
    want = _at(image, xy) + SCALES["inner"] * BETAS["inner"] * _at(bump, xy)
    assert_allclose(grey[0, in_inner], want[in_inner], atol=2e-3)


def test_shapes_only_walk_and_merged_shapes_pose_the_root():
    model, *_ = _chain_model()
    rng = np.random.default_rng(17)
    n_c = {n: node.appearance.n_params for n, node in model.nodes.items()}
    params = {n: np.zeros((2, n_c[n])) for n in model.nodes}
    d = rng.normal(size=(8, 2))
    params["inner"][1, :16] = d.ravel()           # frame 1: the inner lips moved by d (c = [x - mean ; b_g])
    theta, t = 0.2, np.array([100.0, 50.0])
    out = merged_shapes(model, params, pose=np.array([theta, *t]))
    root_mean = model.nodes["root"].appearance.mean_shape
    assert out.shape == (2, 37, 2)
    assert_allclose(out[0], root_mean @ _rot(theta).T + t, atol=1e-9)      # all at their means: the posed mean
    moved = root_mean.copy()
    moved[29:37] += d
    assert_allclose(out[1], moved @ _rot(theta).T + t, atol=1e-9)
    # Default pose: the model's background pose (here the identity).
    assert_allclose(merged_shapes(model, params)[1], moved, atol=1e-9)
    # The shapes-only merge object needs no textures and gives the aligned (unposed) root.
    shapes = {n: node.appearance.shape(params[n]) for n, node in model.nodes.items()}
    assert_allclose(ParentApproximation(model, textures=False).shapes(shapes)[1], moved, atol=1e-9)


# -- overlapping siblings -------------------------------------------------------------------------------


def _siblings(first: str, second: str) -> Hierarchy:
    """Two children of ``lips`` over the same points (the inner lips): siblings that overlap everywhere."""
    return Hierarchy((NodeSpec("lips", ("lip_outer", "lip_inner")), NodeSpec(first, ("lip_inner",), "lips"),
                      NodeSpec(second, ("lip_inner",), "lips")))


@pytest.mark.parametrize("order", [("a", "b"), ("b", "a")])
def test_where_siblings_overlap_the_one_listed_later_wins(order):
    """The module's docstring: siblings merge in their listing order, each against the parent as the earlier
    ones left it, so the later one's points and grey levels are what the overlap gets (nothing is blended).
    Parent modes: e1 inside the inner lips, e2 and e3 outside (so the projection keeps all of a paste); child
    ``n`` is the parent plus ``alpha[n] * e1`` in grey levels over the parent's scale, as in the two-level test."""
    h = _siblings(*order)
    later = order[1]
    assert [n.name for n in h.leaves_up()] == list(order)
    rng = np.random.default_rng(21)
    pxy, cxy, child_at, inside = _lips_grid()
    P = np.concatenate([_orthonormal(rng, len(pxy), 1, inside), _orthonormal(rng, len(pxy), 2, ~inside)], 1)
    b_p, alpha = np.array([[0.9, -1.2, 2.0]]), {"a": 3.0, "b": -2.0}
    base = _at(_grey_image(), cxy) + S_P * (P[child_at] @ b_p[0])
    target = {n: base + S_P * alpha[n] * P[child_at, 0] for n in "ab"}
    image = _grey_image()

    def textures(name, xy):
        if name == "lips":
            return (_at(image, xy) - O_P) / S_P, P
        return (target[name] - O_C) / S_C, np.zeros((len(cxy), 1))

    model = _hand_model(h, textures)
    shapes = {n: node.appearance.mean_shape[None].copy() for n, node in model.nodes.items()}
    d = {"a": np.full((8, 2), 1.5), "b": np.full((8, 2), -0.5)}
    for n in "ab":
        shapes[n] = shapes[n] + d[n]
    tex = {"lips": b_p.astype(np.float32), "a": np.zeros((1, 1), np.float32), "b": np.zeros((1, 1), np.float32)}
    scale = {"lips": np.array([S_P]), "a": np.array([S_C]), "b": np.array([S_C])}
    offset = {"lips": np.array([O_P]), "a": np.array([O_C]), "b": np.array([O_C])}
    merged = ParentApproximation(model).merge(shapes, tex, scale, offset)
    # Shape: the inner-lip points (12-19 of the lips node) carry the later sibling's offsets.
    expected = model.nodes["lips"].appearance.mean_shape.copy()
    expected[12:] += d[later]
    assert_allclose(merged.shape[0], expected, atol=1e-9)
    # Parent-approximation: the parent's e1 moved by the later sibling's alpha alone.
    assert_allclose(merged.texture_params, b_p + [[alpha[later], 0.0, 0.0]], atol=2e-4)
    # The plain paste: both pasted, the later over the earlier, so the overlap shows the later's grey levels.
    plain = ParentApproximation(model, approximate=False).merge(shapes, tex, scale, offset)
    app = model.nodes["lips"].appearance
    grey = _grey(app, b_p, scale["lips"], offset["lips"])
    for pixels, child_grey in plain.pastes:
        grey[:, pixels] = child_grey
    assert_allclose(grey[0, child_at], target[later], atol=2e-3)


@pytest.mark.parametrize("change,needle", [
    (lambda nodes: nodes[1].update(parent=None), "only the first node is the root"),
    (lambda nodes: nodes[1].update(margin=10 ** 400), "margin must be a number"),
    (lambda nodes: nodes[1].update(texture_scale=-10 ** 400), "texture_scale must be a number"),
    (lambda nodes: nodes[1].update(margin=float("nan")), "margin must be a number"),
    (lambda nodes: nodes[1].update(name="../mouth"), "letters, digits"),
    (lambda nodes: nodes[1].update(name="mouth\\n"), "letters, digits"),
    (lambda nodes: nodes[1].update(name="x" * 65), "letters, digits"),
])
def test_a_damaged_hierarchy_file_is_one_config_error(tmp_path, change, needle):
    """A second root, a 400-digit margin, a NaN, a name that is a path: one line, never a KeyError or an
    OverflowError."""
    from hierface_core.errors import ConfigError
    from hierface_core.files.hierarchy import HIERARCHIES, hierarchy_from_argument

    nodes = HIERARCHIES["paper"].to_dict()
    change(nodes)
    path = tmp_path / "tree.json"
    path.write_text(json.dumps(nodes))
    with pytest.raises(ConfigError, match=needle) as info:
        hierarchy_from_argument(path)
    assert "\n" not in str(info.value)


def test_the_mouth_is_the_smallest_node_with_both_lips():
    """One answer to "which node is the mouth", whatever the nodes are called: the timelines, the views and the
    evaluation follow it."""
    assert [HIERARCHIES[name].mouth for name in ("paper", "jaw", "full")] == ["mouth", "mouth", "mouth"]
    lips = Hierarchy((DEFAULT_HIERARCHY.root, NodeSpec("lips", ("lip_outer", "lip_inner"), "face", margin=0.3)))
    assert lips.mouth == "lips"
    jaw_only = Hierarchy((DEFAULT_HIERARCHY.root, NodeSpec("jaw", ("jaw", "lip_outer", "lip_inner"), "face"),
                          NodeSpec("eyes", ("eye_left", "eye_right"), "face")))
    assert jaw_only.mouth == "jaw"
    assert Hierarchy((DEFAULT_HIERARCHY.root,)).mouth == "face"
