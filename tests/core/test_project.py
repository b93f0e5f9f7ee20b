"""The project file: round trips, relative paths, versions, recovery copies, iBUG 68 -> 82."""

import json
import shutil

import cv2
import numpy as np
import pytest

from hierface_core.errors import (
    InputFileError,
    LandmarkError,
    ModelFileError,
    VideoError,
)
from hierface_core.hierarchy import DEFAULT_HIERARCHY, Hierarchy, NodeSpec
from hierface_core.landmarks import (
    GROUPS,
    N_POINTS,
    LandmarkSequence,
    read_landmarks_json,
    write_pts,
)
from hierface_core.project import (
    IBUG68_TO_82,
    PROJECT_FORMAT_VERSION,
    ProjectFileError,
    ViewState,
    find_recovery,
    ibug68_to_82,
    landmarks_path_for,
    load_project,
    new_project,
    read_pts_per_frame,
    read_recovery,
    read_shape_pts,
    recovery_paths,
    remove_recovery,
    save_project,
    train_config,
    training_input,
    write_pts_per_frame,
    write_recovery,
)
from hierface_core.sample.face import neutral_shape

N = 6


@pytest.fixture
def frames_dir(tmp_path):
    d = tmp_path / "clip"
    d.mkdir()
    for k in range(N):
        img = np.full((48, 64, 3), 20 * k, np.uint8)
        cv2.imwrite(str(d / f"f{k:03d}.png"), img)
    return d


def _shape(k=0):
    return neutral_shape((64, 48)) + 0.25 * k


def test_new_project_is_empty_and_knows_its_video(frames_dir):
    p = new_project(frames_dir)
    assert p.n_frames == N and p.image_size == (64, 48) and p.fps == 25.0
    assert p.landmarks.states == ("empty",) * N
    assert p.fixed.shape == (N, N_POINTS) and not p.fixed.any()
    assert p.hierarchy == DEFAULT_HIERARCHY and p.model is None


def test_save_and_load_round_trip_everything(frames_dir, tmp_path):
    p = new_project(frames_dir)
    fixed = np.zeros(N_POINTS, bool)
    fixed[[62, 68]] = True
    p = p.with_frames({0: (_shape(0), "confirmed", fixed), 2: (_shape(2), "automatic", None)})
    hier = Hierarchy((NodeSpec("face", tuple(GROUPS), None, 0.1), NodeSpec("mouth", ("lip_outer", "lip_inner"),
                                                                           "face", 0.3)))
    model = tmp_path / "models" / "m1"
    p = p.with_view(ViewState(2, (5.0, 6.0, 30.0, 20.0))).with_settings(asm_next=40)
    p = type(p)(p.video, p.landmarks, p.fixed, p.fps, p.image_size, hier, model, p.view, p.settings)
    path = tmp_path / "proj" / "talk.hfproj"
    save_project(path, p)
    assert landmarks_path_for(path).name == "talk.landmarks.json"
    doc = json.loads(path.read_text())
    assert doc["format_version"] == PROJECT_FORMAT_VERSION
    assert doc["video"] == "../clip" and doc["model"] == "../models/m1" and doc["landmarks"] == "talk.landmarks.json"
    assert doc["fixed"] == {"0": [62, 68]}
    q = load_project(path)
    np.testing.assert_allclose(q.landmarks.points[[0, 2]], p.landmarks.points[[0, 2]], atol=5e-4)  # 1/1000 px
    assert q.landmarks.states == ("confirmed", "empty", "automatic", "empty", "empty", "empty")
    np.testing.assert_array_equal(q.fixed, p.fixed)
    assert q.view == ViewState(2, (5.0, 6.0, 30.0, 20.0))
    assert q.hierarchy == hier and q.model == model.resolve() and q.settings == {"asm_next": 40}
    # the sidecar is an ordinary landmark file
    seq = read_landmarks_json(landmarks_path_for(path))
    assert seq.states[2] == "automatic" and seq.video == "clip"


def test_a_project_folder_moves_whole(frames_dir, tmp_path):
    p = new_project(frames_dir).with_frames({1: (_shape(1), "confirmed", None)})
    save_project(frames_dir.parent / "a.hfproj", p)
    moved = tmp_path / "elsewhere"
    moved.mkdir()
    shutil.move(str(frames_dir), moved / "clip")
    for name in ("a.hfproj", "a.landmarks.json"):
        shutil.move(str(tmp_path / name), moved / name)
    q = load_project(moved / "a.hfproj")
    assert q.video == (moved / "clip").resolve() and q.landmarks.states[1] == "confirmed"


def test_saving_is_atomic_and_keeps_the_old_file_on_failure(frames_dir, tmp_path, monkeypatch):
    path = tmp_path / "a.hfproj"
    save_project(path, new_project(frames_dir))
    before = path.read_bytes()
    import hierface_core.project as mod

    def boom(*a, **k):
        raise OSError("disk full")
    monkeypatch.setattr(mod, "atomic_write_text", boom)
    with pytest.raises(OSError):
        save_project(path, new_project(frames_dir).with_frames({0: (_shape(), "confirmed", None)}))
    assert path.read_bytes() == before
    assert sorted(x.name for x in tmp_path.iterdir() if x.name.startswith(".hierface-tmp")) == []


@pytest.mark.parametrize("damage", ["newer", "not_json", "not_project", "no_version", "missing_sidecar",
                                    "missing_video", "other_video", "missing"])
def test_bad_project_files_raise_typed_errors_and_are_not_changed(frames_dir, tmp_path, damage):
    path = tmp_path / "a.hfproj"
    save_project(path, new_project(frames_dir))
    doc = json.loads(path.read_text())
    expect = ProjectFileError
    if damage == "newer":
        doc["format_version"] = PROJECT_FORMAT_VERSION + 1
        path.write_text(json.dumps(doc))
    elif damage == "not_json":
        path.write_text('{"format": "hierface-pro')
    elif damage == "not_project":
        path.write_text(json.dumps({"format": "something-else", "format_version": 1}))
    elif damage == "no_version":
        del doc["format_version"]
        path.write_text(json.dumps(doc))
    elif damage == "missing_sidecar":
        landmarks_path_for(path).unlink()
    elif damage == "missing_video":
        shutil.rmtree(frames_dir)
        expect = InputFileError
    elif damage == "other_video":
        (frames_dir / "f000.png").unlink()
    elif damage == "missing":
        path = tmp_path / "nothing.hfproj"
    before = path.read_bytes() if path.exists() else None
    with pytest.raises(expect) as info:
        load_project(path)
    assert isinstance(info.value, (ModelFileError, InputFileError))
    if damage == "newer":
        assert "newer hierface" in str(info.value) and "Update hierface" in str(info.value)
    if before is not None:
        assert path.read_bytes() == before


def test_new_project_refuses_bad_videos(tmp_path):
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"\x00not a video at all" * 100)
    with pytest.raises(VideoError):
        new_project(bad)
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    cv2.imwrite(str(mixed / "a.png"), np.zeros((10, 10, 3), np.uint8))
    cv2.imwrite(str(mixed / "b.png"), np.zeros((12, 10, 3), np.uint8))
    with pytest.raises(VideoError, match="same size"):
        new_project(mixed)
    with pytest.raises(InputFileError):
        new_project(tmp_path / "absent.mp4")


def test_with_landmarks_checks_the_video(frames_dir):
    p = new_project(frames_dir)
    with pytest.raises(LandmarkError, match="frames"):
        p.with_landmarks(LandmarkSequence.empty(N + 1))
    far = LandmarkSequence.empty(N).with_frame(0, _shape() + 500, "confirmed")
    with pytest.raises(LandmarkError, match="outside"):
        p.with_landmarks(far)
    ok = p.with_landmarks(LandmarkSequence.empty(N).with_frame(3, _shape(), "confirmed"))
    assert ok.landmarks.states[3] == "confirmed"


def test_with_frames_empties_and_clears_fixed(frames_dir):
    p = new_project(frames_dir).with_frames({0: (_shape(), "automatic", np.ones(N_POINTS, bool))})
    assert p.fixed[0].all()
    q = p.with_frames({0: (None, "empty", None)})
    assert q.landmarks.states[0] == "empty" and not q.fixed[0].any() and not q.landmarks.present[0]
    with pytest.raises(LandmarkError):
        p.with_frames({1: (np.full((N_POINTS, 2), np.nan), "automatic", None)})
    assert not p.fixed.flags.writeable


def test_recovery_copy_round_trip_and_lifecycle(frames_dir, tmp_path):
    path = tmp_path / "a.hfproj"
    p = new_project(frames_dir)
    save_project(path, p)
    assert find_recovery(path) is None
    fixed = np.zeros(N_POINTS, bool)
    fixed[5] = True
    changed = p.with_frames({4: (_shape(4), "automatic", fixed)}).with_view(ViewState(4, None))
    doc, arrays = recovery_paths(path)
    assert doc.name == ".a.recovery.hfproj" and arrays.name == ".a.recovery.npz"
    write_recovery(doc, changed, original=path)
    assert find_recovery(path) == doc
    q, original = read_recovery(doc)
    assert original == path.resolve()
    np.testing.assert_array_equal(q.landmarks.points[4], changed.landmarks.points[4])
    assert q.landmarks.states[4] == "automatic" and q.fixed[4, 5] and q.view.frame == 4
    # saving the project again makes the copy stale
    import os
    import time
    later = time.time() + 5
    os.utime(path, (later, later))
    assert find_recovery(path) is None
    remove_recovery(doc)
    assert not doc.exists() and not arrays.exists()


def test_damaged_recovery_copy_is_a_typed_error(frames_dir, tmp_path):
    doc = tmp_path / ".x.recovery.hfproj"
    write_recovery(doc, new_project(frames_dir))
    doc.with_suffix(".npz").write_bytes(b"PK\x03\x04 broken")
    with pytest.raises(ProjectFileError, match="damaged"):
        read_recovery(doc)


def test_training_input_and_config(frames_dir, tmp_path):
    p = new_project(frames_dir).with_frames({0: (_shape(0), "confirmed", None), 1: (_shape(1), "automatic", None)})
    path = tmp_path / "a.hfproj"
    save_project(path, p)
    inp = training_input(path)
    assert inp.video == frames_dir.resolve() and inp.landmarks == landmarks_path_for(path.resolve())
    only = training_input(path, include_automatic=False)
    assert isinstance(only.landmarks, LandmarkSequence)
    assert only.landmarks.states[:2] == ("confirmed", "empty")
    cfg = train_config(path)
    assert cfg.hierarchy == p.hierarchy


# ----------------------------------------------------------------------- iBUG 68 -> 82

def _ibug_from_82(s82: np.ndarray) -> np.ndarray:
    """A 68-point markup whose one-to-one points are those of an 82-point shape."""
    p = np.zeros((68, 2))
    p[0:17] = s82[0:17]
    p[17:22] = s82[17:22]
    p[22:27] = s82[27:32]
    p[27:36] = s82[53:62]
    for dst, src in ((36, 37), (42, 45)):
        c0, u1, u2, c1, l1, l2 = s82[src], s82[src + 1], s82[src + 3], s82[src + 4], s82[src + 5], s82[src + 7]
        p[dst:dst + 6] = [c0, u1, u2, c1, l1, l2]
    p[48:60] = s82[62:74]
    p[60:68] = s82[74:82]
    return p


def test_ibug_correspondence_table_is_complete():
    assert len(IBUG68_TO_82) == N_POINTS
    empty = [i for i, row in enumerate(IBUG68_TO_82) if not row]
    assert empty == list(range(22, 27)) + list(range(32, 37))
    for row in IBUG68_TO_82:
        if row:
            assert abs(sum(w for _, w in row) - 1.0) < 1e-12
            assert all(0 <= j < 68 for j, _ in row)


def test_ibug68_to_82_maps_the_one_to_one_points_exactly():
    s82 = neutral_shape((256, 256))
    out = ibug68_to_82(_ibug_from_82(s82))
    direct = list(range(22)) + list(range(27, 32)) + list(range(53, 82)) + [37, 41, 45, 49]
    np.testing.assert_allclose(out[direct], s82[direct], atol=1e-12)
    # mid-lid points sit between the iBUG lid points
    np.testing.assert_allclose(out[39], 0.5 * (s82[38] + s82[40]))
    # estimated lower brows lie below the upper ones and between the brow ends
    for start in (17, 27):
        upper, lower = out[start:start + 5], out[start + 5:start + 10]
        assert (lower[:, 1] > upper[::-1, 1]).all()
        assert np.isfinite(out).all()


def test_ibug68_to_82_follows_a_rotated_face():
    s82 = neutral_shape((256, 256))
    a = np.deg2rad(30)
    rot = np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])
    c = s82.mean(0)
    up = ibug68_to_82(_ibug_from_82(s82))
    turned = ibug68_to_82((_ibug_from_82(s82) - c) @ rot + c)
    np.testing.assert_allclose(turned, (up - c) @ rot + c, atol=1e-9)


def test_read_shape_pts_accepts_82_and_68_and_refuses_others(tmp_path):
    s82 = neutral_shape((256, 256))
    write_pts(tmp_path / "a.pts", s82)
    np.testing.assert_allclose(read_shape_pts(tmp_path / "a.pts"), s82, atol=1e-3)
    write_pts(tmp_path / "b.pts", _ibug_from_82(s82))
    assert read_shape_pts(tmp_path / "b.pts").shape == (N_POINTS, 2)
    write_pts(tmp_path / "c.pts", np.zeros((70, 2)))
    with pytest.raises(LandmarkError, match="70 points"):
        read_shape_pts(tmp_path / "c.pts")
    with pytest.raises(LandmarkError):
        ibug68_to_82(np.zeros((67, 2)))


def test_ibug_files_of_the_shared_data_convert(shared_data):
    pts = sorted((shared_data / "faces").glob("*.pts"))
    assert pts, "the shared faces folder has no .pts files"
    for f in pts:
        out = read_shape_pts(f)
        assert out.shape == (N_POINTS, 2) and np.isfinite(out).all()
        # the brows' estimated lower contour lies between the brow and the eye
        assert out[22:27, 1].mean() > out[17:22, 1].mean()
        assert out[22:27, 1].mean() < out[37:45, 1].mean()


# ----------------------------------------------------------------------- .pts per frame

def test_pts_per_frame_round_trip(tmp_path):
    seq = LandmarkSequence.empty(N).with_frame(1, _shape(1), "confirmed").with_frame(4, _shape(4), "automatic")
    assert write_pts_per_frame(tmp_path / "pts", seq, stem="clip") == 2
    assert sorted(p.name for p in (tmp_path / "pts").iterdir()) == ["clip_000001.pts", "clip_000004.pts"]
    back = read_pts_per_frame(tmp_path / "pts", N)
    assert back.states == ("empty", "confirmed", "empty", "empty", "confirmed", "empty")
    np.testing.assert_allclose(back.points[4], _shape(4), atol=1e-3)
    with pytest.raises(LandmarkError, match="frame 4"):
        read_pts_per_frame(tmp_path / "pts", 3)


def test_pts_per_frame_without_numbers_needs_one_file_per_frame(tmp_path):
    d = tmp_path / "p"
    d.mkdir()
    for name in ("a", "b"):
        write_pts(d / f"{name}.pts", _shape())
    assert read_pts_per_frame(d, 2).states == ("confirmed", "confirmed")
    with pytest.raises(LandmarkError, match="2 .pts files"):
        read_pts_per_frame(d, 3)
    write_pts(d / "c.pts", np.zeros((68, 2)))
    with pytest.raises(LandmarkError):
        read_pts_per_frame(d, 3)
