"""Whose face a clip's landmarks are: the model's own speaker, or another (the figures are then another
speaker's, as ``hierface evaluate --other-speaker`` reports them)."""

from __future__ import annotations

import numpy as np
import pytest

from hierface_core.evaluation.speaker_check import check_speaker
from hierface_core.files.pts import read_landmarks
from hierface_core.speech_appearance.model import HierfaceModel


@pytest.fixture(scope="module")
def model(trained_sample):
    return HierfaceModel.load(trained_sample)


def test_the_speakers_own_unseen_sentence_is_their_face(model, sample_test_clip):
    check = check_speaker(model, read_landmarks(sample_test_clip.landmarks_path).points)
    assert check.same_face and check.modes_sd < 1.5


@pytest.mark.parametrize("factor", [1.3, 0.75])
def test_other_proportions_are_another_face(model, sample_test_clip, factor):
    pts = read_landmarks(sample_test_clip.landmarks_path).points.copy()
    pts[..., 0] *= factor                                  # a wider or a narrower face
    assert not check_speaker(model, pts).same_face


def test_a_similarity_does_not_change_the_answer(model, sample_test_clip):
    pts = read_landmarks(sample_test_clip.landmarks_path).points
    c, s = np.cos(0.2), np.sin(0.2)
    moved = pts @ (1.7 * np.array([[c, -s], [s, c]])).T + [40.0, -12.0]
    a, b = check_speaker(model, pts), check_speaker(model, moved)
    assert b.same_face and np.isclose(a.residual, b.residual, rtol=1e-6) and np.isclose(a.modes_sd, b.modes_sd)


def test_frames_without_landmarks_are_left_out_and_none_at_all_is_no_answer(model, sample_test_clip):
    pts = read_landmarks(sample_test_clip.landmarks_path).points.copy()
    whole = check_speaker(model, pts)
    pts[::2] = np.nan
    assert check_speaker(model, pts).same_face == whole.same_face
    assert check_speaker(model, np.full((3, 82, 2), np.nan)) is None


def test_real_people_are_not_the_sample_speaker(model, shared_data):
    for f in ("cnn2/cnn2_train.landmarks.json", "macron/macron_train.landmarks.json",
              "speech/bbaf2n.landmarks.json"):
        check = check_speaker(model, read_landmarks(shared_data / f).points[:200])
        assert not check.same_face, f
