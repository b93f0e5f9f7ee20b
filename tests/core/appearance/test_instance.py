"""Known answers of :mod:`hierface_core.appearance.instance`: a node's model drawn as a 512x512 instance (Fig 4).

On the model trained on the embedded sample speaker: the mean instance is the mean texture warped onto the
mean shape; a texture mode changes pixels inside the node's mesh only; a shape mode moves the mesh outline;
``mode_pair`` is ``render`` at +-2 s.d.; the warp maps are kept while the shape does not change; and the
per-mode texture sums equal the full reconstruction (eq 2), whatever was drawn before.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import hierface_core.appearance.instance as instance_mod
from hierface_core.appearance.instance import BACKGROUND, KINDS, NodeInstance, modes, side_by_side
from hierface_core.appearance.warp import warp_image, warp_maps
from hierface_core.speech_appearance.model import HierfaceModel

SIZE = 512


@pytest.fixture(scope="module")
def model(trained_sample):
    return HierfaceModel.load(trained_sample)


def _mesh_mask(inst: NodeInstance, aligned: np.ndarray) -> np.ndarray:
    """``(512, 512)`` bool: canvas pixels covered by the node's mesh placed at aligned shape ``aligned``."""
    frame = inst.node.appearance.frame
    maps = warp_maps(frame.shape, inst.mesh_in_canvas(aligned), frame.triangles, (SIZE, SIZE))
    out = np.zeros((SIZE, SIZE), bool)
    x0, y0 = maps.origin
    h, w = maps.mask.shape
    out[y0:y0 + h, x0:x0 + w] = maps.mask
    return out


def _params(node, kind: str, mode: int, sd: float) -> np.ndarray:
    m = modes(node, kind)
    p = np.zeros(m.n_modes)
    p[mode] = sd * m.std[mode]
    return p


@pytest.mark.parametrize("name", ["face", "mouth"])
def test_the_mean_is_the_mean_texture_warped_to_the_mean_shape(model, name):
    node = model.nodes[name]
    app = node.appearance
    inst = NodeInstance(node, SIZE)
    grey = (app.texture_pca.mean.astype(np.float32) * np.float32(np.mean(node.train_scale))
            + np.float32(np.mean(node.train_offset)))
    source = app.frame.to_image(grey)
    dest = inst.mesh_in_canvas(app.mean_shape)
    warped = warp_image(source, app.frame.shape, dest, app.frame.triangles, (SIZE, SIZE), fill=BACKGROUND)
    expect = np.clip(warped + 0.5, 0, 255).astype(np.uint8)
    for kind in ("shape", "texture"):
        got = inst.render(kind, None)
        assert got.shape == (SIZE, SIZE) and got.dtype == np.uint8
        assert_array_equal(got, expect)
        assert_array_equal(inst.render(kind, np.zeros(modes(node, kind).n_modes)), expect)
    # the mean mesh fills the canvas but for the padding (6% each side), centred
    lo, hi = dest.min(0), dest.max(0)
    assert max(hi - lo) == pytest.approx(SIZE * (1 - 2 * 0.06), rel=1e-6)
    assert_allclose((lo + hi) / 2, [SIZE / 2] * 2, atol=1e-6)
    assert (lo >= 0).all() and (hi <= SIZE).all()
    # inside the mesh the node's grey levels, outside the canvas background
    inside = _mesh_mask(inst, app.mean_shape)
    assert (expect[~inside] == BACKGROUND).all()
    assert inside.mean() > 0.2


@pytest.mark.parametrize("name", ["face", "mouth"])
def test_a_texture_mode_changes_pixels_inside_the_mesh_only(model, name):
    node = model.nodes[name]
    inst = NodeInstance(node, SIZE)
    inside = _mesh_mask(inst, node.appearance.mean_shape)
    mean = inst.render("texture", None)
    for mode in (0, 1):
        for sd in (-2.5, 2.5):
            img = inst.render("texture", _params(node, "texture", mode, sd))
            assert (img[~inside] == BACKGROUND).all()          # outside the mesh: untouched
            changed = img[inside] != mean[inside]
            assert changed.mean() > 0.05                        # inside: the mode's texture change
    # the region drawn is the mean mesh's (the same pixels are covered)
    assert_array_equal(_mesh_mask(inst, inst.shape_and_texture("texture", _params(node, "texture", 0, 2))[0]),
                       inside)


@pytest.mark.parametrize("name", ["face", "mouth"])
def test_a_shape_mode_moves_the_mesh_outline(model, name):
    node = model.nodes[name]
    inst = NodeInstance(node, SIZE)
    mean_inside = _mesh_mask(inst, node.appearance.mean_shape)
    p = _params(node, "shape", 0, 2.5)
    shape, texture = inst.shape_and_texture("shape", p)
    assert_array_equal(texture, node.appearance.texture_pca.mean.astype(np.float32))   # the mean texture
    assert_allclose(shape.ravel(), node.appearance.shape_pca.reconstruct(p))
    inside = _mesh_mask(inst, shape)
    moved = np.count_nonzero(inside != mean_inside)
    assert moved > 0.01 * np.count_nonzero(mean_inside)
    img = inst.render("shape", p)
    assert (img[~inside] == BACKGROUND).all()
    # pixels the mean mesh covered and the moved one does not are background now
    left = mean_inside & ~inside
    assert left.any() and (img[left] == BACKGROUND).all()


@pytest.mark.parametrize("kind", KINDS)
def test_mode_pair_is_render_at_plus_and_minus_two_sd(model, kind):
    node = model.nodes["mouth"]
    inst = NodeInstance(node, SIZE)
    m = modes(node, kind)
    for mode in range(min(3, m.n_modes)):
        lo, hi = inst.mode_pair(kind, mode)
        assert_array_equal(lo, inst.render(kind, _params(node, kind, mode, -2.0)))
        assert_array_equal(hi, inst.render(kind, _params(node, kind, mode, 2.0)))
        assert not np.array_equal(lo, hi)
    plus, minus = inst.mode_pair(kind, 0, (2.0, -2.0))       # the paper's order, + on the left
    assert_array_equal(plus, inst.render(kind, _params(node, kind, 0, 2.0)))
    pair = side_by_side((plus, minus), gap=8)
    assert pair.shape == (SIZE, 2 * SIZE + 8)
    assert_array_equal(pair[:, :SIZE], plus)
    assert_array_equal(pair[:, SIZE + 8:], minus)
    assert (pair[:, SIZE:SIZE + 8] == 255).all()
    with pytest.raises(ValueError, match="mode must be"):
        inst.mode_pair(kind, m.n_modes)


def test_warp_maps_are_kept_while_the_shape_does_not_change(model, monkeypatch):
    built = []

    def counting(*args, **kwargs):
        built.append(1)
        return warp_maps(*args, **kwargs)

    monkeypatch.setattr(instance_mod, "warp_maps", counting)
    node = model.nodes["face"]
    inst = NodeInstance(node, SIZE)
    inst.render("texture", None)
    assert len(built) == 1
    for sd in np.linspace(-3, 3, 7):                     # texture modes never move the mesh
        inst.render("texture", _params(node, "texture", 0, sd))
        inst.render("texture", _params(node, "texture", 3, sd))
    inst.render("shape", None)                            # the mean shape with the mean texture: same mesh
    assert len(built) == 1
    inst.render("shape", _params(node, "shape", 0, 1.0))
    assert len(built) == 2
    inst.render("shape", _params(node, "shape", 0, 1.0))  # the same shape again
    assert len(built) == 2
    inst.render("appearance", _params(node, "appearance", 0, 1.0))
    assert len(built) == 3


def _with_combined_mean(node, shift: float):
    """The node with its combined model's mean moved by ``shift`` (training's is ~0: b is centred)."""
    app = node.appearance
    pca = dataclasses.replace(app.combined_pca, mean=app.combined_pca.mean + shift)
    return dataclasses.replace(node, appearance=dataclasses.replace(app, combined_pca=pca))


@pytest.mark.parametrize("name, shift", [("face", 0.0), ("mouth", 0.0), ("face", 0.5), ("mouth", 0.5)])
def test_texture_sums_equal_the_full_reconstruction(model, name, shift):
    node = _with_combined_mean(model.nodes[name], shift)
    app = node.appearance
    inst = NodeInstance(node, SIZE)
    rng = np.random.default_rng(3)
    for kind in ("texture", "appearance"):
        m = modes(node, kind)
        sparse = np.zeros(m.n_modes)
        sparse[[0, 2, 5]] = rng.normal(size=3) * m.std[[0, 2, 5]]
        dense = rng.normal(size=m.n_modes) * m.std                  # every mode: the face's has more than
        if name == "face":                                              # the column sum takes (one product)
            assert m.n_modes > NodeInstance.SPARSE_MODES
        for p in (sparse, dense):
            _, tex = inst.shape_and_texture(kind, p)
            want = (app.texture_pca.reconstruct(p) if kind == "texture" else app.texture(p))
            assert tex.dtype == np.float32 and tex.shape == (app.frame.n_pixels,)
            assert_allclose(tex, want, rtol=1e-4, atol=1e-4 * float(np.abs(want).max()))
        if kind == "appearance":                                       # eq 1 moves with it
            assert_allclose(inst.shape_and_texture(kind, sparse)[0], app.shape(sparse))


def test_a_render_does_not_depend_on_what_was_drawn_before(model):
    node = model.nodes["face"]
    a, b = NodeInstance(node, SIZE), NodeInstance(node, SIZE)
    p = _params(node, "appearance", 1, 1.3) + _params(node, "appearance", 0, -0.7)
    for sd in np.linspace(-3, 3, 25):                     # a long drag on another instance
        b.render("appearance", _params(node, "appearance", 0, sd) + _params(node, "appearance", 1, 1.3))
    assert_array_equal(a.render("appearance", p), b.render("appearance", p))


def test_bad_parameters_are_refused(model):
    node = model.nodes["mouth"]
    inst = NodeInstance(node, 64)
    assert inst.render("texture").shape == (64, 64)
    with pytest.raises(ValueError, match="parameters of node mouth"):
        inst.render("shape", np.zeros(modes(node, "shape").n_modes + 1))
    with pytest.raises(ValueError, match="kind must be"):
        inst.render("colour", None)
    with pytest.raises(ValueError, match="size"):
        NodeInstance(node, 8)
