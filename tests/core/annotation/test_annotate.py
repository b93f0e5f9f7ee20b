"""Landmark annotation: tracker, label_frames, bootstrap and ``hierface annotate`` on the exact sample speaker."""

import itertools
import json

import cv2
import numpy as np
import pytest
from numpy.testing import assert_allclose

from hierface_core import cli
from hierface_core.annotation.annotate import (
    AnnotateConfig,
    LandmarkTracker,
    bootstrap,
    label_frames,
)
from hierface_core.errors import LandmarkError, TrainingError
from hierface_core.evaluation.metrics import point_error_report, r_open
from hierface_core.files.landmarks import (
    LandmarkSequence,
    read_landmarks_json,
    write_landmarks_json,
)
from hierface_core.files.video import VideoWriter, iter_frames
from hierface_core.progress import Progress, run

FIRST, N = 100, 40  # frames 100-139 of the sample speaker: speech, a blink, head motion


@pytest.fixture(scope="module")
def clip(sample_speaker, tmp_path_factory):
    """40 frames of the sample speaker as an image folder, their exact landmarks and the frames."""
    folder = tmp_path_factory.mktemp("clip_frames")
    frames = list(iter_frames(sample_speaker.video_path, FIRST, FIRST + N))
    for i, f in enumerate(frames):
        cv2.imwrite(str(folder / f"{i:04d}.png"), f)
    ref = read_landmarks_json(sample_speaker.landmarks_path)
    truth = ref.points[FIRST:FIRST + N].copy()
    return folder, truth, frames


def _seed(truth, seeds, n=None):
    n = len(truth) if n is None else n
    pts = np.full((n, 82, 2), np.nan)
    pts[seeds] = truth[seeds]
    states = tuple("confirmed" if i in seeds else "empty" for i in range(n))
    return LandmarkSequence(pts, states, image_size=(256, 256), fps=25.0)


def test_bootstrap_labels_every_frame_close_to_the_truth(clip):
    folder, truth, _ = clip
    seeds = [0, 20, 39]
    seed = _seed(truth, seeds)
    reports = []
    out = run(bootstrap(folder, seed, rounds=2), reports.append)
    assert all(isinstance(p, Progress) for p in reports)
    assert {p.stage for p in reports} == {"round 1/2", "round 2/2"}
    assert out.present.all()
    for i in range(N):
        assert out.states[i] == ("confirmed" if i in seeds else "automatic")
    assert_allclose(out.points[seeds], truth[seeds], atol=0)  # confirmed frames untouched, exactly
    frames = np.setdiff1d(np.arange(N), seeds)
    err = point_error_report(out.points[frames], truth[frames])
    assert err["overall"] < 0.012, err
    assert err["lips"] < 0.025, err
    assert r_open(out.points[frames], truth[frames]) > 0.7
    # The seed object is immutable and was not changed.
    assert seed.states.count("confirmed") == 3 and not seed.present[1]


def test_bootstrap_one_direction_and_frames_outside_the_seeds(clip):
    folder, truth, _ = clip
    seed = _seed(truth, [10, 30])  # frames 0-9 are tracked backwards, 31-39 forwards
    # No frame cache: every pass decodes again (backwards in blocks).
    config = AnnotateConfig(both_directions=False, optical_flow=False, frame_cache_mb=0)
    out = run(bootstrap(folder, seed, rounds=1, config=config))
    frames = np.setdiff1d(np.arange(N), [10, 30])
    assert out.present.all()
    assert point_error_report(out.points[frames], truth[frames])["overall"] < 0.02


def test_bootstrap_with_the_active_shape_model_alone(clip):
    folder, truth, _ = clip
    seeds = [0, 20, 39]
    config = AnnotateConfig(appearance_refinement=False, mouth_refinement=False, profile_search="on")
    out = run(bootstrap(folder, _seed(truth, seeds), rounds=2, config=config))
    frames = np.setdiff1d(np.arange(N), seeds)
    assert point_error_report(out.points[frames], truth[frames])["overall"] < 0.03
    with pytest.raises(ValueError, match="profile search"):
        AnnotateConfig(appearance_refinement=False, profile_search="off")


def test_bootstrap_from_a_single_confirmed_frame(clip):
    folder, truth, _ = clip
    seed = _seed(truth, [0])
    out = run(bootstrap(folder, seed, rounds=1))
    assert out.present.all() and out.states[0] == "confirmed"
    # Only the pose can be tracked from one frame: the first frames stay close.
    assert np.linalg.norm(out.points[1:5] - truth[1:5], axis=2).mean() < 2.0


@pytest.fixture(scope="module")
def tracker(clip):
    _, truth, frames = clip
    seeds = [0, 20, 39]
    return LandmarkTracker.build([frames[i] for i in seeds], truth[seeds])


def test_tracker_fit_and_fixed_points_stay_exactly(clip, tracker):
    _, truth, frames = clip
    f = 12
    out = tracker.fit(frames[f], truth[f - 1], previous=(frames[f - 1], truth[f - 1]))
    assert out.shape == (82, 2)
    assert np.linalg.norm(out - truth[f], axis=1).mean() < 1.0
    # The user placed two lip points (slightly off the truth, as a hand would): they stay there exactly.
    init = truth[f - 1].copy()
    fixed = np.zeros(82, bool)
    fixed[[62, 80]] = True
    init[62] = truth[f][62] + 0.3
    init[80] = truth[f][80] - 0.2
    held = tracker.fit(frames[f], init, fixed=fixed)
    assert_allclose(held[fixed], init[fixed], atol=0)
    assert np.linalg.norm(held[~fixed] - truth[f][~fixed], axis=1).mean() < 1.5
    res = tracker.fit_result(frames[f], truth[f])
    assert 0 <= res.quality < tracker.quality(frames[f], truth[f] + 4.0)


def test_tracker_input_errors(clip, tracker):
    _, truth, frames = clip
    with pytest.raises(LandmarkError, match="82 points"):
        tracker.fit(frames[0], truth[0][:68])
    with pytest.raises(LandmarkError, match="one flag per point"):
        tracker.fit(frames[0], truth[0], fixed=np.zeros(68, bool))
    with pytest.raises(LandmarkError, match="2 images but 1 shapes"):
        LandmarkTracker.build(frames[:2], truth[:1])
    with pytest.raises(TrainingError, match="at least one frame"):
        LandmarkTracker.build([], np.zeros((0, 82, 2)))
    with pytest.raises(TrainingError, match="differ in size"):
        LandmarkTracker.build([frames[0], frames[1][:200]], truth[:2])
    with pytest.raises(ValueError, match="uint8"):
        tracker.fit(frames[0].astype(np.float32), truth[0])


def test_label_frames_walks_forwards_and_marks_automatic(clip):
    folder, truth, _ = clip
    seq = _seed(truth, [0, 39])
    todo = [1, 2, 3, 4, 5, 39]  # 39 is confirmed: skipped, never changed
    out = run(label_frames(folder, seq, todo))
    for i in range(N):
        expected = "automatic" if 1 <= i <= 5 else ("confirmed" if i in (0, 39) else "empty")
        assert out.states[i] == expected
    assert not out.present[6:39].any()
    assert_allclose(out.points[[0, 39]], truth[[0, 39]], atol=0)
    err = np.linalg.norm(out.points[1:6] - truth[1:6], axis=2).mean()
    assert err < 1.5


def test_label_frames_with_a_tracker_and_fixed_points(clip, tracker):
    folder, truth, _ = clip
    seq = _seed(truth, [0])
    # Frame 8 carries the user's points: two are fixed (the rest of that frame is only a start).
    placed = truth[8].copy()
    placed[[40, 44]] += 0.25
    seq = seq.with_frame(8, placed, "automatic")
    fixed = {8: np.isin(np.arange(82), [40, 44])}
    out = run(label_frames(folder, seq, [8, 9], fixed=fixed, tracker=tracker))
    assert_allclose(out.points[8][[40, 44]], placed[[40, 44]], atol=0)
    assert out.states[8] == out.states[9] == "automatic"
    assert np.linalg.norm(out.points[9] - truth[9], axis=1).mean() < 1.5


def test_label_frames_starts_an_isolated_frame_from_its_own_points(clip, tracker):
    folder, truth, _ = clip
    seq = _seed(truth, [0]).with_frame(25, truth[25] + np.array([2.0, -1.5]), "automatic")  # a placed template
    out = run(label_frames(folder, seq, [25], tracker=tracker))
    assert np.linalg.norm(out.points[25] - truth[25], axis=1).mean() < 1.0
    assert out.states[25] == "automatic"


def test_label_frames_cancel_leaves_the_input_unchanged(clip, tracker):
    folder, truth, _ = clip
    seq = _seed(truth, [0])
    before_points, before_states = seq.points.copy(), seq.states
    work = label_frames(folder, seq, list(range(1, 30)), tracker=tracker)
    steps = [next(work) for _ in range(3)]
    assert steps[-1].done < steps[-1].total
    work.close()
    with pytest.raises(StopIteration):
        next(work)
    assert seq.states == before_states
    assert np.array_equal(seq.points, before_points, equal_nan=True)


def test_label_frames_errors(clip, tracker):
    folder, truth, _ = clip
    nothing = LandmarkSequence.empty(N)
    with pytest.raises(LandmarkError, match="no confirmed frames"):
        run(label_frames(folder, nothing, [1]))
    with pytest.raises(LandmarkError, match="outside the video"):
        run(label_frames(folder, _seed(truth, [0]), [N + 3], tracker=tracker))
    with pytest.raises(LandmarkError, match="41 frames but clip_frames.* has 40"):
        run(label_frames(folder, _seed(truth, [0], n=N + 1), [1]))
    with pytest.raises(LandmarkError, match="nothing|no labelled frame"):
        run(label_frames(folder, nothing, [1], tracker=tracker))
    with pytest.raises(LandmarkError, match="no confirmed frames"):
        run(bootstrap(folder, nothing))


# -- the command line ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def short_video(clip, tmp_path_factory):
    """The first 16 frames of the clip as an H.264 mp4, and their truth."""
    _, truth, frames = clip
    path = tmp_path_factory.mktemp("annotate_cli") / "short.mp4"
    with VideoWriter(path, fps=25, size=(256, 256), crf=16) as w:
        for f in frames[:16]:
            w.write(f)
    return path, truth[:16]


def _interpolated(truth, seeds):
    out = np.empty_like(truth)
    for a, b in itertools.pairwise(seeds):
        w = np.linspace(0, 1, b - a + 1)[:, None, None]
        out[a:b + 1] = (1 - w) * truth[a] + w * truth[b]
    return out


def test_cli_annotate(short_video, tmp_path, capsys):
    video, truth = short_video
    seeds = [0, 11, 15]
    seed_path, out_path = tmp_path / "seed.json", tmp_path / "out.json"
    write_landmarks_json(seed_path, _seed(truth, seeds))
    code = cli.main(["annotate", str(video), "--landmarks", str(seed_path), "-o", str(out_path), "--rounds", "1"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "labelled 13 frames from 3 confirmed" in captured.out
    assert "round 1/1" in captured.err
    out = read_landmarks_json(out_path)
    assert out.present.all() and out.n_frames == 16
    assert [i for i, s in enumerate(out.states) if s == "confirmed"] == seeds
    assert_allclose(out.points[seeds], truth[seeds], atol=1e-3)  # JSON keeps 3 decimals
    doc = json.loads(out_path.read_text())
    assert doc["frames"][1]["state"] == "automatic" and "state" not in doc["frames"][0]
    frames = np.setdiff1d(np.arange(16), seeds)
    ours = point_error_report(out.points[frames], truth[frames])
    interpolated = point_error_report(_interpolated(truth, seeds)[frames], truth[frames])
    assert ours["overall"] < 0.7 * interpolated["overall"]
    assert ours["lips"] < 0.7 * interpolated["lips"]


@pytest.mark.parametrize("case, needle", [
    ("68 points", "the template has 82"),
    ("no confirmed", "no confirmed frames"),
    ("frame count", "frames but short.mp4 has 16"),
    ("rounds", "--rounds must be at least 1"),
])
def test_cli_annotate_bad_input(short_video, tmp_path, capsys, case, needle):
    video, truth = short_video
    seed_path, out_path = tmp_path / "seed.json", tmp_path / "out.json"
    write_landmarks_json(seed_path, _seed(truth, [0, 15]))
    argv = ["annotate", str(video), "--landmarks", str(seed_path), "-o", str(out_path)]
    if case == "68 points":
        doc = json.loads(seed_path.read_text())
        doc["frames"][0]["points"] = doc["frames"][0]["points"][:68]
        seed_path.write_text(json.dumps(doc))
    elif case == "no confirmed":
        write_landmarks_json(seed_path, LandmarkSequence.empty(16))
    elif case == "frame count":
        write_landmarks_json(seed_path, _seed(truth, [0], n=12))
    elif case == "rounds":
        argv += ["--rounds", "0"]
    if case == "rounds":
        with pytest.raises(SystemExit) as exc:
            cli.main(argv)
        assert exc.value.code == 2
    else:
        assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err
    assert "Traceback" not in err
    assert not out_path.exists()


def test_cli_annotate_missing_files(short_video, tmp_path, capsys):
    video, truth = short_video
    seed_path = tmp_path / "seed.json"
    write_landmarks_json(seed_path, _seed(truth, [0]))
    assert cli.main(["annotate", str(tmp_path / "nope.mp4"), "--landmarks", str(seed_path), "-o",
                     str(tmp_path / "o.json")]) == 2
    assert "video not found" in capsys.readouterr().err
    assert cli.main(["annotate", str(video), "--landmarks", str(tmp_path / "nope.json"), "-o",
                     str(tmp_path / "o.json")]) == 2
    assert "landmark file not found" in capsys.readouterr().err
