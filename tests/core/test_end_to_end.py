"""The whole method on the synthetic sample speaker, against its exact ground truth."""


import numpy as np
import pytest

from hierface_core.evaluation import metrics
from hierface_core.files.audio import load_audio
from hierface_core.files.pts import read_landmarks
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.synthesis.parent_approximation import merged_shapes
from hierface_core.synthesis.predict import FramePipeline, speech_features, synthesize

from _streams import one_frame


@pytest.fixture(scope="module")
def model(trained_sample):
    return HierfaceModel.load(trained_sample)


def test_lip_sync_on_a_sentence_never_trained_on(model, sample_test_clip):
    truth = read_landmarks(sample_test_clip.landmarks_path).points
    feats = speech_features(model, load_audio(sample_test_clip.audio_path), n_frames=len(truth))
    result = synthesize(model, feats)
    r = metrics.r_open(merged_shapes(model, result.params), truth)
    assert r >= 0.8, f"r_open {r:.3f} on the unseen sentence"
    # And it is the speech that drives it: the same features shifted by half the sentence do far worse.
    shifted = synthesize(model, np.roll(feats, len(feats) // 2, axis=0))
    assert metrics.r_open(merged_shapes(model, shifted.params), truth) < r - 0.4


def test_streaming_synthesis_matches_batch(model, sample_test_clip):
    feats = speech_features(model, load_audio(sample_test_clip.audio_path))[:60]
    batch = synthesize(model, feats, smoothing=1)
    stream = FramePipeline.live(model, smoothing=1)
    for t, f in enumerate(feats):
        out = one_frame(stream, f)
        for name in model.nodes:
            np.testing.assert_allclose(out.params[name], batch.params[name][t], atol=1e-9)
            assert out.clusters[name] == batch.clusters[name][t]
    # Causal smoothing: a frame's output depends on the past only.
    s1, s2 = FramePipeline.live(model), FramePipeline.live(model)
    a = [one_frame(s1, f).params["mouth"] for f in feats[:30]]
    b = [one_frame(s2, f).params["mouth"] for f in np.concatenate([feats[:20], feats[40:50]])]
    np.testing.assert_allclose(a[:20], b[:20])


def test_training_report_and_model_sizes(model):
    info = model.info
    assert info["frames"]["used"] == model.n_train
    for name in ("face", "mouth"):
        node = info["nodes"][name]
        assert node["appearance_variance_kept"] >= 0.98 - 1e-9
        ks = {r["k"] for r in node["k_selection"]}
        assert node["k"] in ks and max(ks) <= model.n_train // 10
    assert model.chroma.dtype == np.int8


def test_hierfaces_defaults_train_and_follow_an_unseen_sentence(default_sample, model, sample_test_clip):
    """``hierface train`` with no options: DEFAULT_TRAINING, stored in the model; on the unseen sentence it follows
    the mouth at least as well as the paper's settings."""
    from hierface_core.speech_appearance.config import DEFAULT_TRAINING

    default = HierfaceModel.load(default_sample)
    assert default.info["config"] == DEFAULT_TRAINING.to_dict()
    assert (default.method, default.interpolation, default.speaker_norm, default.smoothing) == (
        "kernel", "cubic", "auto", 3)
    assert all(n.detail is not None for n in default.nodes.values() if n.spec.parent is not None)
    truth = read_landmarks(sample_test_clip.landmarks_path).points
    audio = load_audio(sample_test_clip.audio_path)
    r = {}
    for name, m in (("default", default), ("paper", model)):
        feats = speech_features(m, audio, n_frames=len(truth))
        r[name] = metrics.r_open(merged_shapes(m, synthesize(m, feats).params), truth)
    assert r["default"] >= 0.8 and r["default"] > r["paper"] - 0.02, r
