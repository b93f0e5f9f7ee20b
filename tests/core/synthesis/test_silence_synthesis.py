"""Silence in synthesis: a model trained with --silence rests on the speaker's closed mouth where a recording is
silent, in files and live, and leaves speech as it was."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from hierface_core.errors import ConfigError, ModelFileError
from hierface_core.files.audio import Audio, load_audio
from hierface_core.files.model_file import load_model_files
from hierface_core.progress import run
from hierface_core.speech_appearance.config import TrainConfig
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.speech_appearance.train import TrainingInput
from hierface_core.synthesis.animate import SynthOptions, synthesize_audio
from hierface_core.synthesis.live import LiveAnimator
from hierface_core.workflows.training import train_to_folder


@pytest.fixture(scope="module")
def silence_model_path(sample_speaker, tmp_path_factory):
    out = tmp_path_factory.mktemp("silence") / "model"
    run(train_to_folder(TrainingInput(sample_speaker.video_path, sample_speaker.landmarks_path),
                        TrainConfig(silence=True), out, background_frames=0))
    return out


@pytest.fixture(scope="module")
def silence_model(silence_model_path):
    return HierfaceModel.load(silence_model_path)


@pytest.fixture(scope="module")
def padded_clip(sample_test_clip):
    """The test sentence with 1.2 s of faint room noise before and after it."""
    a = load_audio(sample_test_clip.audio_path)
    rng = np.random.default_rng(0)
    pad = (rng.normal(size=int(1.2 * a.rate)) * 3e-4).astype(np.float32)
    return Audio(np.concatenate([pad, a.samples, pad]), a.rate), int(1.2 * 25)


def test_the_silence_model_is_trained_saved_and_reported(silence_model, silence_model_path):
    s = silence_model.silence
    assert s is not None and set(s.closed) == set(silence_model.nodes)
    for name, node in silence_model.nodes.items():
        assert s.closed[name].shape == (node.train_params.shape[1],)
    assert -20 < s.threshold < 0 and s.threshold_source in ("learnt", "default")
    info = silence_model.info
    assert info["config"]["silence"] is True and info["silence"]["threshold"] == s.threshold


def test_a_damaged_closed_mouth_is_refused(silence_model_path, tmp_path):
    model = tmp_path / "m"
    shutil.copytree(silence_model_path, model)
    manifest, arrays = load_model_files(model)
    key = "silence.closed.mouth"
    bad = arrays[key][:-1]
    with open(model / "arrays.npz", "wb") as fh:
        np.savez(fh, **{**arrays, key: bad})
    manifest["arrays"] = {**manifest["arrays"], key: {"dtype": bad.dtype.str, "shape": list(bad.shape)}}
    (model / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ModelFileError, match="closed mouth of node mouth"):
        HierfaceModel.load(model)


def test_silent_stretches_rest_on_the_closed_mouth_and_speech_is_untouched(silence_model, padded_clip):
    audio, n_pad = padded_clip
    on = synthesize_audio(silence_model, audio)
    off = synthesize_audio(silence_model, audio, SynthOptions(silence=False))
    closed = silence_model.silence.closed["mouth"]
    # deep inside the leading and trailing silences: exactly the closed mouth
    for t in list(range(3, n_pad - 4)) + list(range(on.n_frames - n_pad + 4, on.n_frames - 3)):
        np.testing.assert_allclose(on.params["mouth"][t], closed, atol=1e-9)
    assert np.abs(off.params["mouth"][3:n_pad - 4] - closed).max() > 1e-3   # without it, it is not
    # in the middle of the sentence nothing changed
    mid = slice(n_pad + 10, on.n_frames - n_pad - 10)
    changed = np.abs(on.params["mouth"][mid] - off.params["mouth"][mid]).max(1) > 1e-9
    assert changed.mean() < 0.25


def test_insisting_on_silence_with_a_model_without_it_is_refused(model, padded_clip):
    audio, _ = padded_clip
    with pytest.raises(ConfigError, match="train it with --silence"):
        synthesize_audio(model, audio, SynthOptions(silence=True))
    # and a model without one is not changed by the option left unset
    a, b = synthesize_audio(model, audio), synthesize_audio(model, audio, SynthOptions(silence=False))
    np.testing.assert_array_equal(a.params["mouth"], b.params["mouth"])


def _live_shapes(model, audio, **kw):
    live = LiveAnimator(model, audio.rate, size=(96, 96), **kw)
    frames = []
    for i in range(0, audio.samples.size, 441):
        frames += live.push(audio.samples[i:i + 441])
    frames += live.flush()
    return live, np.array([f.shape for f in frames])


def test_live_rests_in_silence_too(silence_model, padded_clip):
    audio, n_pad = padded_clip
    live, on = _live_shapes(silence_model, audio)
    _, off = _live_shapes(silence_model, audio, silence=False)
    assert live.silence is not None and len(on) == len(off)
    # a causal stream enters a silence min_frames - 1 frames late, ramps, then rests: a still mouth
    s = silence_model.silence
    start = s.min_frames + s.ramp + 3
    still = on[start:n_pad - 2]
    assert np.abs(still - still[0]).max() < 1e-6
    assert np.abs(off[start:n_pad - 2] - off[start]).max() > 1e-3     # without it the mouth moves with the noise
