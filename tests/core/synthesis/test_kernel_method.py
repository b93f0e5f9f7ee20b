"""The kernel method end to end on the sample speaker: trained, saved, loaded, synthesized from a file and as a
stream."""

from __future__ import annotations

import dataclasses
import shutil

import numpy as np
import pytest

from hierface_core.errors import ConfigError, ModelFileError
from hierface_core.evaluation import metrics
from hierface_core.files.audio import load_audio
from hierface_core.files.pts import read_landmarks
from hierface_core.progress import run
from hierface_core.speech_appearance.config import TrainConfig
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.speech_appearance.train import TrainingInput
from hierface_core.synthesis.parent_approximation import merged_shapes
from hierface_core.synthesis.predict import FramePipeline, speech_features, synthesize
from hierface_core.workflows.training import train_to_folder

from _streams import one_frame


@pytest.fixture(scope="module")
def kernel_model_path(default_sample):
    """hierface's defaults are the kernel method: the session's model of them (tests/conftest.py)."""
    return default_sample


@pytest.fixture(scope="module")
def kernel_model(kernel_model_path):
    return HierfaceModel.load(kernel_model_path)


def test_trained_saved_and_loaded(kernel_model, kernel_model_path):
    m = kernel_model
    assert m.method == "kernel" and m.context == 2 and m.mfcc.c0 and m.mfcc.n_features == 13
    for name, node in m.nodes.items():
        assert node.kernel is not None and node.kernel.support.shape[0] == m.n_train
        info = m.info["nodes"][name]["kernel"]
        assert info["context"] == 2 and len(info["table"]) == 15
    assert HierfaceModel.read_info(kernel_model_path)["method"] == "kernel"


def test_the_kernel_method_follows_the_sample_speakers_mouth(kernel_model, sample_test_clip):
    seq = read_landmarks(sample_test_clip.landmarks_path)
    feats = speech_features(kernel_model, load_audio(sample_test_clip.audio_path), n_frames=seq.n_frames)
    res = synthesize(kernel_model, feats)
    assert res.n_frames == seq.n_frames
    assert metrics.r_open(merged_shapes(kernel_model, res.params), seq.points) > 0.6
    # its clusters (eq 8) are still reported, and the paper's method can be asked for instead
    assert res.clusters["mouth"].min() >= 0
    paper = synthesize(kernel_model, feats, method="paper")
    assert not np.allclose(paper.params["mouth"], res.params["mouth"])


def test_a_stream_gives_the_files_parameters(kernel_model, sample_test_clip):
    feats = speech_features(kernel_model, load_audio(sample_test_clip.audio_path))
    whole = synthesize(kernel_model, feats)
    pipe = FramePipeline(kernel_model)
    parts = [pipe.push(f[None]) for f in feats] + [pipe.flush()]
    for name in kernel_model.nodes:
        got = np.concatenate([p.params[name] for p in parts])
        np.testing.assert_allclose(got, whole.params[name], atol=1e-9)
    assert pipe.lag == 2 + 1                       # the context's look-ahead, then half the 3-frame window


@pytest.mark.parametrize("lag", [0, 1, 2])
def test_live_lag_goes_to_the_context_first(kernel_model, sample_test_clip, lag):
    feats = kernel_model.mfcc.features(load_audio(sample_test_clip.audio_path))
    live = FramePipeline.live(kernel_model, lag=lag)
    assert live.lag == lag and live.window.lookahead == lag
    out = [one_frame(live, f) for f in feats]
    assert all(o is None for o in out[:lag]) and all(o is not None for o in out[lag:])
    assert live.flush().n_frames == lag


def test_a_paper_model_cannot_be_asked_for_the_kernel_method(trained_sample):
    paper = HierfaceModel.load(trained_sample)
    assert paper.method == "paper" and paper.context == 0
    with pytest.raises(ConfigError, match="--method kernel"):
        FramePipeline(paper, method="kernel")


def test_a_damaged_kernel_array_is_refused(kernel_model_path, tmp_path):
    import zipfile

    copy = tmp_path / "m"
    shutil.copytree(kernel_model_path, copy)
    with zipfile.ZipFile(copy / "arrays.npz") as z:
        arrays = {n[:-4]: np.load(z.open(n)) for n in z.namelist()}
    arrays["node.mouth.kernel.dual"] = arrays["node.mouth.kernel.dual"][:, :3]
    np.savez(copy / "arrays.npz", **arrays)
    with pytest.raises(ModelFileError, match="kernel.dual"):
        HierfaceModel.load(copy)


def test_the_method_is_a_train_and_synth_option(sample_speaker, sample_test_clip, kernel_model_path, tmp_path,
                                                 capsys):
    from hierface_core import cli

    code = cli.main(["synth", str(kernel_model_path), str(sample_test_clip.audio_path), "-o", str(tmp_path / "k.mp4"),
                     "--size", "64", "--method", "paper"])
    assert code == 0, capsys.readouterr().err
    args = cli.build_parser().parse_args(["train", "v.mp4", "--landmarks", "l.json", "-o", "m", "--method", "kernel",
                                          "--context", "1", "--energy"])
    cfg = cli._train_config(args)
    assert cfg.method == "kernel" and cfg.kernel.context == 1 and cfg.mfcc.c0
    # the kernel's distance and spread: hierface's defaults, and each a train option
    assert (cfg.kernel.whiten, cfg.kernel.taper, cfg.kernel.gain_mode) == (False, 1.5, "full")
    args = cli.build_parser().parse_args(["train", "v.mp4", "--landmarks", "l.json", "-o", "m", "--whiten",
                                          "--taper", "0", "--gain-mode", "predictable"])
    k = cli._train_config(args).kernel
    assert (k.whiten, k.taper, k.gain_mode, k.gain) == (True, 0.0, "predictable", True)
    with pytest.raises(ConfigError, match=r"^spread restored \(--gain-mode\) must be one of full, predictable"):
        cli._train_config(cli.build_parser().parse_args(["train", "v.mp4", "-o", "m", "--gain-mode", "most"]))
    assert dataclasses.replace(cfg, method="paper").method == "paper"
    with pytest.raises(ConfigError, match="method"):
        TrainConfig(method="magic")


def test_cubic_interpolation_trains_projects_and_renders_sharper(sample_speaker, trained_sample, tmp_path):
    """--interpolation cubic: stored in the model, used by training's sampling and by the ground truth's (which
    then gives back the training parameters), and the training frames rendered from their own parameters are
    sharper than with bilinear warps."""
    from hierface_core.appearance.colour import bgr_to_luma
    from hierface_core.evaluation.truth import ground_truth
    from hierface_core.synthesis.render import FrameRenderer

    out = tmp_path / "cubic"
    run(train_to_folder(TrainingInput(sample_speaker.video_path, sample_speaker.landmarks_path, (0, 300)),
                        TrainConfig(interpolation="cubic"), out, background_frames=0))
    cubic = HierfaceModel.load(out)
    assert cubic.interpolation == "cubic" and HierfaceModel.read_info(out)["interpolation"] == "cubic"
    gt = run(ground_truth(cubic, sample_speaker.video_path, sample_speaker.landmarks_path, frames=(0, 300)))
    for name, node in cubic.nodes.items():
        np.testing.assert_allclose(gt.params[name], node.train_params, atol=2e-3 * np.abs(node.train_params).max())
    linear = HierfaceModel.load(trained_sample)
    assert linear.interpolation == "linear"

    def sharpness(model):
        rows = np.arange(0, 120, 4)
        params = {k: n.train_params[rows] for k, n in model.nodes.items()}
        r = FrameRenderer(model).render(params)
        return metrics.mouth_sharpness([bgr_to_luma(f) for f in r.frames], r.shapes)

    assert sharpness(cubic) > 1.05 * sharpness(linear)
    with pytest.raises(ConfigError, match="interpolation"):
        TrainConfig(interpolation="nearest")
