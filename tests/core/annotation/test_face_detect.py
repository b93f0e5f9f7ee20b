"""The template goes on the face found in the frame: OpenCV's Haar cascade and the measured box-to-template map."""

from __future__ import annotations

import numpy as np
import pytest

from hierface_core.annotation.face_detect import FaceBox, detect_face, template_on_face
from hierface_core.files.pts import read_landmarks
from hierface_core.files.video import read_frame


def _iod(points: np.ndarray) -> float:
    from hierface_core.files.landmarks import GROUPS

    left, right = points[GROUPS["eye_left"].indices], points[GROUPS["eye_right"].indices]
    return float(np.linalg.norm(left.mean(0) - right.mean(0)))


def _placement_error(video, landmarks, frame: int, template: np.ndarray) -> float:
    """Mean point distance of the placed ``template`` from the reference, over the inter-ocular distance."""
    truth = read_landmarks(landmarks).points[frame]
    face = detect_face(read_frame(video, frame))
    assert face is not None
    placed = template_on_face(template, face)
    return float(np.linalg.norm(placed - truth, axis=1).mean() / _iod(truth))


def test_the_sample_speakers_face_is_found_and_the_template_lands_on_it(sample_speaker):
    drawn = read_landmarks(sample_speaker.landmarks_path).points[0]       # an upright face shape
    err = _placement_error(sample_speaker.video_path, sample_speaker.landmarks_path, 100, drawn)
    assert err < 0.25, err           # a start the ASM and a drag can finish (the centre of the view: ~1)


def test_real_faces_are_found_and_the_template_lands_on_them(shared_data, sample_speaker):
    drawn = read_landmarks(sample_speaker.landmarks_path).points[0]       # another face's shape, upright
    for video, lm in (("cnn2/cnn2_train.mp4", "cnn2/cnn2_train.landmarks.json"),
                      ("macron/macron_train.mp4", "macron/macron_train.landmarks.json"),
                      ("speech/bbaf2n.mpg", "speech/bbaf2n.landmarks.json")):
        assert _placement_error(shared_data / video, shared_data / lm, 40, drawn) < 0.25, video


def test_no_face_is_none():
    rng = np.random.default_rng(0)
    assert detect_face(np.zeros((240, 320, 3), np.uint8)) is None
    assert detect_face(rng.integers(0, 255, (240, 320), dtype=np.uint8)) is None


def test_template_on_face_scales_and_centres_by_the_box():
    t = np.array([[0.0, 0.0], [10.0, 0.0], [5.0, 20.0]])
    out = template_on_face(t, FaceBox(100, 50, 200, 200))
    height = out[:, 1].max() - out[:, 1].min()
    assert height == pytest.approx(0.77 * 200)
    assert 0.5 * (out.min(0) + out.max(0)) == pytest.approx([200.0, 150.0 + 0.156 * 200])
