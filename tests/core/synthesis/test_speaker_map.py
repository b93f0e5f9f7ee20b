"""--speaker-norm: a new recording's cepstral mean mapped onto the training speaker's (files whole, live running)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hierface_core.errors import ConfigError
from hierface_core.files.audio import load_audio
from hierface_core.speech.distance import self_distance, speech_distance
from hierface_core.speech.normalisation import AUTO_DISTANCE_RATIO, RunningMeanMap, map_to_mean
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.synthesis.animate import SynthOptions, synthesize_features
from hierface_core.synthesis.predict import FramePipeline, map_speaker

from _numeric import assert_close


def test_map_to_mean_known_answer():
    f = np.array([[1.0, 10.0], [3.0, 14.0]])
    np.testing.assert_allclose(map_to_mean(f, [0.0, 0.0]), [[-1, -2], [1, 2]])
    np.testing.assert_allclose(map_to_mean(f, [5.0, 5.0]), [[4, 3], [6, 7]])
    run = RunningMeanMap(np.array([0.0, 0.0]), prior_frames=1)
    np.testing.assert_allclose(run(np.array([2.0, 4.0])), [1.0, 2.0])      # mean of prior 0 and 2 is 1
    np.testing.assert_allclose(run(np.array([2.0, 4.0])), [2 - 4 / 3, 4 - 8 / 3])
    run.reset()
    np.testing.assert_allclose(run(np.array([2.0, 4.0])), [1.0, 2.0])


def test_self_distance_is_the_held_out_blocks_distance():
    rng = np.random.default_rng(1)
    s = rng.normal(size=(500, 3))
    d = self_distance(s)
    assert 0 < d < 1.0                                    # five samples of one Gaussian: close to each other
    assert speech_distance(s, s + 3.0) > 5 * d
    assert np.isnan(self_distance(s[:3]))


@pytest.fixture(scope="module")
def model(trained_sample):
    return HierfaceModel.load(trained_sample)


def test_modes_on_the_sample_speaker(model, sample_test_clip):
    feats = model.mfcc.features(load_audio(sample_test_clip.audio_path)).astype(np.float64)
    own = model.info["speech"]["self_distance"]
    assert own > 0 and model.speaker_norm == "off"
    same, m = map_speaker(model, feats, "auto")           # the same (synthetic) speaker: left as it is
    assert not m.used and m.distance < m.threshold == pytest.approx(AUTO_DISTANCE_RATIO * own)
    np.testing.assert_array_equal(same, feats)
    shifted = feats + np.r_[8.0, np.zeros(feats.shape[1] - 1)] * 3   # another channel: c1 offset
    mapped, m = map_speaker(model, shifted, "auto")
    assert m.used and m.distance > m.threshold
    assert_close(mapped.mean(0), model.train_mfcc.mean(0))
    np.testing.assert_allclose(mapped - mapped.mean(0), shifted - shifted.mean(0), atol=1e-9)
    on, m = map_speaker(model, feats, "on")
    assert m.used
    off, m = map_speaker(model, shifted, "off")
    assert not m.used and off is not None and np.array_equal(off, shifted)
    # the synthesis reports what it did
    res = synthesize_features(model, shifted, 0.1, SynthOptions(speaker_norm="auto"))
    assert res.mapping.used
    with pytest.raises(ConfigError, match="speaker-norm"):
        SynthOptions(speaker_norm="sometimes")
    with pytest.raises(ConfigError, match="train it again"):
        map_speaker(dataclasses.replace(model, train_mfcc=None), feats, "on")


def test_live_maps_with_the_running_mean(model, sample_test_clip):
    feats = model.mfcc.features(load_audio(sample_test_clip.audio_path)).astype(np.float64)
    shifted = feats + 5.0
    plain = FramePipeline(model, lag=0, running_normalisation=True)
    live = FramePipeline(model, lag=0, running_normalisation=True, speaker_norm="on")
    assert plain._map is None and live._map is not None
    a = np.concatenate([live.push(f[None]).speech for f in shifted])
    b = np.concatenate([plain.push(f[None]).speech for f in feats])
    # after the running mean has caught up, the shifted speech looks like the unshifted one
    assert np.abs(a[-20:] - b[-20:]).mean() < 0.25 * np.abs(b[-20:]).mean()
