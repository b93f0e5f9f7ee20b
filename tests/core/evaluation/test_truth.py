"""Tests of hierface_core.evaluation.truth: ground-truth appearance parameters of an annotated video.

The known answer: projecting a model's own training video and landmarks gives back the parameters
training stored for those frames (``NodeModel.train_params``, row ``i`` being video frame
``model.train_frames[i]``), to float32 rounding. On the embedded sample speaker (the session's trained
model) and on a stretch of the real shared clip ``cnn2/cnn2_train.mp4`` (skipped without ``../shared``,
a failure under CI=true), where the stretch asked for is wider than the one trained on.
"""

from __future__ import annotations

import numpy as np
import pytest
from _shared import shared_file
from numpy.testing import assert_allclose, assert_array_equal

from hierface_core.errors import ConfigError, LandmarkError
from hierface_core.evaluation import metrics
from hierface_core.evaluation.truth import GroundTruth, alignment_mean, ground_truth
from hierface_core.files.landmarks import LandmarkSequence, write_landmarks_json
from hierface_core.files.pts import read_landmarks
from hierface_core.progress import Progress, run
from hierface_core.speech_appearance.clusters import ClusterConfig
from hierface_core.speech_appearance.config import TrainConfig
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.speech_appearance.train import TrainingInput
from hierface_core.workflows.training import train


@pytest.fixture(scope="module")
def model(trained_sample) -> HierfaceModel:
    return HierfaceModel.load(trained_sample)


@pytest.fixture(scope="module")
def landmarks(sample_speaker) -> LandmarkSequence:
    return read_landmarks(sample_speaker.landmarks_path)


@pytest.fixture(scope="module")
def truth(model, sample_speaker) -> GroundTruth:
    return run(ground_truth(model, sample_speaker.video_path, sample_speaker.landmarks_path))


def assert_params_match(model: HierfaceModel, gt: GroundTruth, *, rtol: float = 1e-4) -> None:
    """The ground truth at the model's training frames is the model's stored ``train_params``."""
    rows = gt.rows(model.train_frames)
    assert (rows >= 0).all(), "every training frame has landmarks, hence ground truth"
    for name, node in model.nodes.items():
        got, want = gt.params[name][rows], node.train_params
        assert got.shape == want.shape
        # Per mode, to a small share of that mode's spread over the training set (float32 textures).
        tol = rtol * node.appearance.mode_std() + 1e-9
        err = np.abs(got - want)
        worst = np.unravel_index(np.argmax(err / tol), err.shape)
        assert (err <= tol).all(), (f"node {name}: frame {model.train_frames[worst[0]]} mode {worst[1]}: "
                                    f"{got[worst]} against the stored {want[worst]}")


# -- the known answer ----------------------------------------------------------------------------------

def test_the_training_video_gives_back_the_stored_training_parameters(model, truth):
    assert truth.n_frames == model.n_train           # the sample speaker is trained on every frame
    assert_array_equal(truth.frames, model.train_frames)
    assert_params_match(model, truth)


def test_the_parameters_are_not_the_same_for_every_frame(model, truth):
    """A projection that ignored the frame would pass a loose comparison with the mean: it must not."""
    for name, node in model.nodes.items():
        spread = truth.params[name].std(axis=0)
        assert_allclose(spread[:3], node.appearance.mode_std()[:3], rtol=0.05)


def test_the_alignment_mean_is_the_procrustes_mean(model):
    for node in model.nodes.values():
        mean = alignment_mean(node)
        assert mean.shape == (len(node.spec.points), 2)
        assert_allclose(mean.mean(axis=0), 0.0, atol=1e-9)
        assert_allclose(mean, node.appearance.mean_shape, atol=1e-6 * np.abs(mean).max())


def test_the_work_reports_progress_and_returns_the_truth(model, sample_speaker):
    reports = []
    gt = run(ground_truth(model, sample_speaker.video_path, sample_speaker.landmarks_path, frames=(0, 25)),
             on_progress=reports.append)
    assert all(isinstance(r, Progress) for r in reports)
    assert [r.stage for r in reports][0] == "read"
    last = [r for r in reports if r.stage == "truth"][-1]
    assert (last.done, last.total) == (25, 25)
    assert gt.n_frames == 25


# -- the other arrays ----------------------------------------------------------------------------------

def test_texture_params_are_the_appearance_models_texture_parameters(model, truth):
    for name, node in model.nodes.items():
        bg = truth.texture_params[name]
        assert bg.shape == (truth.n_frames, node.appearance.texture_pca.n_components)
        assert bg.dtype == np.float64
        assert_allclose(bg, node.appearance.texture_params(truth.params[name]), rtol=1e-12, atol=1e-12)
    assert list(truth.params) == list(model.nodes) == list(truth.texture_params)


def test_shapes_opening_and_iod_are_those_of_the_landmarks(truth, landmarks):
    pts = landmarks.points[truth.frames]
    assert truth.shapes.shape == (truth.n_frames, 82, 2)
    assert_array_equal(truth.shapes, pts)
    assert_array_equal(truth.opening, metrics.opening(pts))
    assert_array_equal(truth.iod, metrics.iod(pts))
    assert truth.opening.std() > 0.5             # the sample speaker's mouth moves


# -- ranges and missing frames -------------------------------------------------------------------------

def test_a_range_gives_the_rows_of_the_whole(model, sample_speaker, truth):
    a, b = 137, 262
    part = run(ground_truth(model, sample_speaker.video_path, sample_speaker.landmarks_path, frames=(a, b)))
    assert part.span == (a, b)
    assert_array_equal(part.frames, np.arange(a, b))
    rows = truth.rows(part.frames)
    assert_array_equal(truth.frames[rows], part.frames)
    for name in model.nodes:
        assert_allclose(part.params[name], truth.params[name][rows], rtol=0, atol=1e-9)
        assert_allclose(part.texture_params[name], truth.texture_params[name][rows], rtol=0, atol=1e-9)
    assert_array_equal(part.shapes, truth.shapes[rows])
    assert_array_equal(part.opening, truth.opening[rows])


def test_frames_without_points_are_skipped_and_recorded(model, sample_speaker, landmarks, truth, tmp_path):
    seq = landmarks
    missing = [3, 4, 10, 29]
    for f in missing:
        seq = seq.with_frame(f, None, "empty")
    path = tmp_path / "holes.landmarks.json"
    write_landmarks_json(path, seq)
    gt = run(ground_truth(model, sample_speaker.video_path, path, frames=(0, 30)))
    assert_array_equal(gt.skipped, missing)
    assert gt.n_skipped == 4
    assert_array_equal(gt.frames, [f for f in range(30) if f not in missing])
    assert_array_equal(gt.rows([3, 5, 29, 30]), [-1, 3, -1, -1])
    rows = truth.rows(gt.frames)
    for name in model.nodes:
        assert gt.params[name].shape[0] == 26
        assert_allclose(gt.params[name], truth.params[name][rows], rtol=0, atol=1e-9)


def test_landmarks_in_memory_are_accepted(model, sample_speaker, landmarks, truth):
    gt = run(ground_truth(model, sample_speaker.video_path, landmarks, frames=(40, 50)))
    for name in model.nodes:
        assert_allclose(gt.params[name], truth.params[name][truth.rows(np.arange(40, 50))], rtol=0, atol=1e-9)


# -- errors ----------------------------------------------------------------------------------------------

def test_landmarks_of_another_frame_count_are_refused(model, sample_speaker, landmarks, tmp_path):
    short = LandmarkSequence(landmarks.points[:-7], landmarks.states[:-7], landmarks.image_size, landmarks.fps)
    path = tmp_path / "short.landmarks.json"
    write_landmarks_json(path, short)
    with pytest.raises(LandmarkError, match=rf"has {short.n_frames} frames but the video has {landmarks.n_frames}"):
        run(ground_truth(model, sample_speaker.video_path, path))


def test_landmarks_of_another_image_size_are_refused(model, sample_speaker, landmarks, tmp_path):
    big = LandmarkSequence(landmarks.points * 3.0, landmarks.states, None, landmarks.fps)
    path = tmp_path / "big.landmarks.json"
    write_landmarks_json(path, big)
    with pytest.raises(LandmarkError, match=r"landmarks outside the 256x256 image"):
        run(ground_truth(model, sample_speaker.video_path, path))


def test_a_range_without_landmarks_is_refused(model, sample_speaker, landmarks):
    seq = landmarks
    for f in range(5, 9):
        seq = seq.with_frame(f, None, "empty")
    with pytest.raises(LandmarkError, match=r"no frame of sample\.mp4 in 5:9 has landmarks"):
        run(ground_truth(model, sample_speaker.video_path, seq, frames=(5, 9)))


@pytest.mark.parametrize("frames", [(0, 10**6), (-1, 5), (5, 5), (1.0, 5), "0:5"])
def test_a_range_outside_the_video_or_not_of_frames_is_refused(model, sample_speaker, frames):
    with pytest.raises(ConfigError, match=r"frames"):
        run(ground_truth(model, sample_speaker.video_path, sample_speaker.landmarks_path, frames=frames))


# -- the real shared clip --------------------------------------------------------------------------------

def test_the_known_answer_on_a_stretch_of_the_real_cnn2_clip(shared_data):
    video = shared_file(shared_data, "cnn2/cnn2_train.mp4")
    lm = shared_file(shared_data, "cnn2/cnn2_train.landmarks.json")
    config = TrainConfig(clusters=ClusterConfig(k_min=5, k_max=10, k_step=5, n_starts=1))
    m = run(train(TrainingInput(video, lm, frames=(300, 450)), config))
    gt = run(ground_truth(m, video, lm, frames=(280, 470)))   # wider than the training stretch
    assert_array_equal(gt.frames, np.arange(280, 470))
    assert_params_match(m, gt)
    outside = np.r_[0:20, 170:190]                            # rows of frames the model never saw
    for name, node in m.nodes.items():
        assert np.isfinite(gt.params[name]).all()
        assert np.abs(gt.params[name][outside]).max() > 0.1 * node.appearance.mode_std()[0]
