"""Tests of hierface_core.evaluation.inspect (the paper's Fig 11): speech parameters of a recording in a model's
speech space, the training speaker's stored ones, and the speech distance between the two."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose

from hierface_core.errors import ModelFileError
from hierface_core.evaluation.inspect import compare_speech, speech_parameters, training_speech
from hierface_core.evaluation.metrics import speech_distance
from hierface_core.files.audio import Audio, load_audio
from hierface_core.speech_appearance.model import HierfaceModel


@pytest.fixture(scope="module")
def model(trained_sample):
    return HierfaceModel.load(trained_sample)


@pytest.fixture(scope="module")
def training_audio(sample_speaker):
    return load_audio(sample_speaker.video_path)


def test_the_training_recording_gives_back_the_stored_training_speech(model, training_audio):
    s = speech_parameters(model, training_audio)
    assert s.shape == (model.n_train, model.speech_pca.n_components)   # trained on every frame
    assert_allclose(s[model.train_frames], training_speech(model), rtol=1e-4, atol=1e-4 * np.abs(s).max())


def test_the_training_recording_against_itself_is_at_distance_zero(model, training_audio):
    c = compare_speech(model, training_audio)
    assert c.training.shape == c.other.shape
    assert c.distance == pytest.approx(0.0, abs=1e-3 * np.abs(c.training).std())
    assert speech_distance(c.training, c.training.copy()) == pytest.approx(0.0, abs=1e-9)


def test_another_sentence_lies_at_a_positive_finite_distance(model, training_audio, sample_test_clip):
    other = compare_speech(model, load_audio(sample_test_clip.audio_path))
    assert np.isfinite(other.distance) and other.distance > 0
    assert other.other.shape[1] == model.speech_pca.n_components
    # moving a recording's speech away from the training speaker's moves it further off
    shifted = compare_speech(model, Audio(np.clip(training_audio.samples * 0.05, -1, 1), training_audio.rate))
    assert shifted.distance > compare_speech(model, training_audio).distance + 1.0


def test_an_old_model_without_training_speech_says_so(model, training_audio):
    old = dataclasses.replace(model, train_speech=None)
    with pytest.raises(ModelFileError, match="train it again"):
        training_speech(old)
    with pytest.raises(ModelFileError, match="training speech"):
        compare_speech(old, training_audio)


def test_a_recording_shorter_than_two_frames_is_refused(model):
    with pytest.raises(ValueError, match="shorter than two video frames"):
        compare_speech(model, Audio(np.zeros(int(0.05 * 16000), np.float32), 16000))   # one 40 ms frame
