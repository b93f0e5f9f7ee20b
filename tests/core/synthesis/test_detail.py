"""The detail layer: stored with the model, added from the nearest training frame, fading at the node's edge."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from hierface_core.appearance.colour import bgr_to_yiq
from hierface_core.appearance.detail import detail_region, fit_detail
from hierface_core.appearance.placement import with_ring
from hierface_core.errors import ModelFileError
from hierface_core.evaluation import metrics
from hierface_core.files.model_file import load_model_files
from hierface_core.files.video import iter_frames
from hierface_core.progress import run
from hierface_core.speech_appearance.config import TrainConfig
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.speech_appearance.train import TrainingInput, sample_luminance
from hierface_core.synthesis.detail import DetailLayer
from hierface_core.synthesis.render import FrameRenderer
from hierface_core.workflows.training import train

from _numeric import assert_close


@pytest.fixture(scope="module")
def detail_model_path(default_sample):
    """hierface's defaults keep a detail layer: the session's model of them (tests/conftest.py)."""
    return default_sample


@pytest.fixture(scope="module")
def detail_model(detail_model_path):
    return HierfaceModel.load(detail_model_path)


def test_the_region_covers_the_paste_pixels_and_fades_outside():
    from hierface_core.appearance.warp import ReferenceFrame

    square = np.array([[0, 0], [40, 0], [40, 40], [0, 40]], float)
    frame = ReferenceFrame.build(square, np.array([[0, 1, 2], [0, 2, 3]]))
    w, h = frame.size
    ys, xs = np.divmod(frame.pixels, w)
    paste = np.flatnonzero((abs(xs - w / 2) < 5) & (abs(ys - h / 2) < 5))
    pixels, weights = detail_region(frame, paste, margin=8, fade=4)
    assert set(paste.tolist()) <= set(pixels.tolist())
    wmap = dict(zip(pixels.tolist(), weights.tolist()))
    assert all(wmap[p] == 1.0 for p in paste.tolist())
    d = np.maximum(abs(xs - w / 2) - 5, abs(ys - h / 2) - 5)   # about the distance outside the square
    far = np.flatnonzero(d > 9)
    assert not set(far.tolist()) & set(pixels.tolist())
    side = np.minimum(abs(xs - w / 2), abs(ys - h / 2)) < 4       # beside a side, not a corner
    mid = [p for p in pixels.tolist() if 5.5 < d[p] < 6.5 and side[p]]
    assert mid and all(0.2 < wmap[p] < 0.8 for p in mid)


def test_fit_detail_keeps_the_difference():
    rng = np.random.default_rng(0)
    frames, rendered = rng.uniform(0, 255, (5, 7)), rng.uniform(0, 255, (5, 7))
    d = fit_detail(np.arange(7), np.ones(7), frames, rendered)
    assert d.residuals.dtype == np.float16
    np.testing.assert_allclose(d.residuals, frames - rendered, atol=0.15)
    with pytest.raises(ValueError):
        fit_detail(np.arange(6), np.ones(6), frames, rendered)


def test_only_children_keep_a_detail_layer_and_it_round_trips(detail_model, model):
    root = detail_model.hierarchy.root.name
    for name, node in detail_model.nodes.items():
        if name == root:
            assert node.detail is None
        else:
            d = node.detail
            assert d.residuals.dtype == np.float16 and d.residuals.shape == (detail_model.n_train, len(d.pixels))
            assert set(node.placement.paste_pixels.tolist()) <= set(d.pixels.tolist())
    assert all(n.detail is None for n in model.nodes.values())  # the default trains none
    assert detail_model.info["config"]["detail"] is True


def test_a_damaged_detail_layer_is_refused(detail_model_path, tmp_path):
    model = tmp_path / "m"
    shutil.copytree(detail_model_path, model)
    manifest, arrays = load_model_files(model)
    for name, bad in (("residuals", arrays["node.mouth.detail.residuals"][:, :-1]),
                      ("weights", arrays["node.mouth.detail.weights"] * 2),
                      ("pixels", arrays["node.mouth.detail.pixels"] + 10**6)):
        key = f"node.mouth.detail.{name}"
        with open(model / "arrays.npz", "wb") as fh:
            np.savez(fh, **{**arrays, key: bad})
        m = {**manifest, "arrays": {**manifest["arrays"], key: {"dtype": bad.dtype.str, "shape": list(bad.shape)}}}
        (model / "manifest.json").write_text(json.dumps(m))
        with pytest.raises(ModelFileError, match=key):
            HierfaceModel.load(model)


def _training_frames(model, video, n):
    """The first ``n`` training frames ``(n, H, W, 3)`` uint8."""
    wanted = set(model.train_frames[:n].tolist())
    return np.array([img for f, img in enumerate(iter_frames(video, 0, int(model.train_frames[n - 1]) + 1))
                     if f in wanted])


def test_detail_brings_the_training_frames_mouth_back(detail_model, sample_speaker):
    """Rendered from their own parameters, training frames come out nearer the video and as sharp with the layer."""
    m = detail_model
    n = 40
    params = {k: node.train_params[:n] for k, node in m.nodes.items()}
    video = _training_frames(m, sample_speaker.video_path, n)
    truth = bgr_to_yiq(video.astype(np.float32))[..., 0]
    out = {}
    for on in (False, True):
        # each frame over its own video frame at its own pose: the output should be that frame
        r = FrameRenderer(m, detail=on, hysteresis=1.0, photometric_alpha=1.0,
                          background_frames=list(zip(video, m.train_poses[:n])))
        if r._detail:
            r._detail.alpha = 1.0
        frames = r.render(params)
        lum = bgr_to_yiq(frames.frames.astype(np.float32))[..., 0]
        err = np.mean([np.abs(lum[t, y0:y1, x0:x1] - truth[t, y0:y1, x0:x1]).mean()
                       for t, (x0, y0, x1, y1) in enumerate(metrics.lip_box(s, m.image_size)
                                                           for s in frames.shapes)])
        sharp = metrics.mouth_sharpness(lum, frames.shapes) / metrics.mouth_sharpness(truth, frames.shapes)
        out[on] = (err, sharp)
    assert out[True][0] < out[False][0]
    assert out[True][1] > out[False][1] + 0.1


def test_with_its_own_detail_a_training_frame_is_rebuilt_in_the_roots_frame(detail_model, sample_speaker):
    """Where the layer has full weight, a training frame's own parameters and detail give its sampled texture."""
    m = detail_model
    root, nd = m.root, m.nodes["mouth"]
    n = 12
    video = _training_frames(m, sample_speaker.video_path, n)
    pts = root.spec.points
    meshes = with_ring(np.asarray(m.train_shapes[:n], np.float64)[:, pts], root.outline, root.spec.margin)
    truth = np.array([sample_luminance(root.appearance.frame, video[i], meshes[i], m.interpolation)
                      for i in range(n)])
    full = nd.detail.pixels[nd.detail.weights == 1.0]
    params = {k: node.train_params[:n] for k, node in m.nodes.items()}
    errors = {}
    for on in (False, True):
        r = FrameRenderer(m, detail=on, hysteresis=1.0, photometric_alpha=1.0)
        _, grey, _, _ = r.merged(params)
        errors[on] = np.abs(grey[:, full] - truth[:, full]).mean()
    assert errors[False] > 1.0          # the texture model alone misses a grey level or more on average
    assert errors[True] < 0.1           # float16 rounding


def test_the_layer_fades_to_nothing_at_the_nodes_edge(detail_model):
    m = detail_model
    layer = DetailLayer(m, m.root.appearance.frame, alpha=1.0)
    (nd,) = layer.nodes
    assert nd.weights.max() == 1.0 and nd.weights.min() > 0
    # the region's outer edge weighs little
    rf = m.root.appearance.frame
    w, h = rf.size
    mask = np.zeros(h * w, bool)
    mask[rf.pixels[nd.targets]] = True
    mask = np.pad(mask.reshape(h, w), 1)
    ys, xs = np.divmod(rf.pixels[nd.targets], w)
    ys, xs = ys + 1, xs + 1
    edge = ~(mask[ys - 1, xs] & mask[ys + 1, xs] & mask[ys, xs - 1] & mask[ys, xs + 1])
    assert edge.any() and nd.weights[edge].max() < 0.3


def test_a_change_of_source_cross_fades(detail_model):
    m = detail_model
    layer = DetailLayer(m, m.root.appearance.frame, alpha=0.5)
    (nd,) = layer.nodes
    grey = np.zeros((4, m.root.appearance.frame.n_pixels), np.float32)
    layer.add(grey, {"mouth": np.array([3, 3, 9, 9])})
    a, b = nd.values(np.array([3]))[0], nd.values(np.array([9]))[0]
    g = grey[:, nd.targets]
    assert_close(g[1], a)
    assert_close(g[2], a + 0.5 * (b - a))
    np.testing.assert_allclose(g[3], a + 0.75 * (b - a), atol=1e-4)
    # carried into the next batch, and forgotten on reset
    grey2 = np.zeros((1, grey.shape[1]), np.float32)
    layer.add(grey2, {"mouth": np.array([9])})
    np.testing.assert_allclose(grey2[0, nd.targets], a + 0.875 * (b - a), atol=1e-4)
    layer.reset()
    grey3 = np.zeros((1, grey.shape[1]), np.float32)
    layer.add(grey3, {"mouth": np.array([9])})
    assert_close(grey3[0, nd.targets], b)


def test_a_smaller_render_frame_takes_the_layer_too(detail_model):
    m = detail_model
    params = {k: node.train_params[:3] for k, node in m.nodes.items()}
    W, H = m.image_size
    small = FrameRenderer(m, output_size=(W // 2, H // 2))
    plain = FrameRenderer(m, output_size=(W // 2, H // 2), detail=False)
    assert small.render_frame is not m.root.appearance.frame and small._detail
    a, b = small.render(params).frames, plain.render(params).frames
    assert np.abs(a.astype(int) - b).max() > 3


def test_training_without_detail_does_not_store_it(sample_speaker):
    model = run(train(TrainingInput(sample_speaker.video_path, sample_speaker.landmarks_path, frames=(0, 120)),
                      TrainConfig()))
    assert all(n.detail is None for n in model.nodes.values())
