"""The project file: round trips, relative paths, versions, recovery copies, iBUG 68 -> 82."""

import io
import json
import os
import shutil
import time

import cv2
import numpy as np
import pytest

from hierface_core.errors import (
    HierfaceError,
    InputFileError,
    LandmarkError,
    ModelFileError,
    VideoError,
)
from hierface_core.files.hierarchy import DEFAULT_HIERARCHY, Hierarchy, NodeSpec
from hierface_core.files.landmarks import GROUPS, N_POINTS, LandmarkSequence, read_landmarks_json
from hierface_core.files.project import (
    PROJECT_FORMAT_VERSION,
    ProjectFileError,
    ViewState,
    landmarks_path_for,
    load_project,
    new_project,
    project_landmarks_path,
    save_project,
)
from hierface_core.files.pts import (
    IBUG68_TO_82,
    ibug68_to_82,
    read_pts_per_frame,
    read_shape_pts,
    write_pts,
    write_pts_per_frame,
)
from hierface_core.files.recovery import find_recovery, read_recovery, recovery_paths, remove_recovery, write_recovery
from hierface_core.sample.face import neutral_shape
from hierface_core.workflows.training import train_config, training_input

from _timeouts import no_hang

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
    import hierface_core.files.project as mod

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
    arrays = _named_arrays(doc)
    assert arrays.name.startswith(".a.recovery.") and arrays.suffix == ".npz" and arrays.exists()
    assert find_recovery(path) == doc
    q, original = read_recovery(doc)
    assert original == path.resolve()
    np.testing.assert_array_equal(q.landmarks.points[4], changed.landmarks.points[4])
    assert q.landmarks.states[4] == "automatic" and q.fixed[4, 5] and q.view.frame == 4
    # saving the project again makes the copy stale
    later = time.time() + 5
    os.utime(path, (later, later))
    assert find_recovery(path) is None
    remove_recovery(doc)
    assert not doc.exists() and not arrays.exists()


def _named_arrays(doc):
    """The arrays file a recovery document names."""
    return doc.with_name(json.loads(doc.read_text())["recovery"]["arrays"])


def test_a_recovery_copy_killed_before_its_document_keeps_the_last_whole_copy(frames_dir, tmp_path, monkeypatch):
    """Each copy writes new arrays, then the document naming them; the old arrays go only after that."""
    import hierface_core.files.recovery as mod

    doc = tmp_path / ".a.recovery.hfproj"
    p = new_project(frames_dir)
    write_recovery(doc, p.with_frames({1: (_shape(1), "confirmed", None)}))
    first = _named_arrays(doc)
    write_recovery(doc, p.with_frames({1: (_shape(2), "confirmed", None)}))
    second = _named_arrays(doc)
    assert second != first and not first.exists()
    assert sorted(x.name for x in tmp_path.iterdir() if x.name.startswith(".a.")) == sorted([doc.name, second.name])

    def killed(*a, **k):
        raise KeyboardInterrupt   # stands for SIGKILL after the arrays, before the document
    monkeypatch.setattr(mod, "atomic_write_text", killed)
    with pytest.raises(KeyboardInterrupt):
        write_recovery(doc, p.with_frames({1: (_shape(3), "confirmed", None)}))
    monkeypatch.undo()
    q, _ = read_recovery(doc)
    np.testing.assert_array_equal(q.landmarks.points[1], _shape(2))
    assert _named_arrays(doc) == second
    # a copy of an older hierface (arrays in .NAME.recovery.npz) is still found, read and removed
    project_file = tmp_path / "a.hfproj"
    save_project(project_file, p)
    old_doc = json.loads(doc.read_text())
    old_doc["recovery"]["arrays"] = ".a.recovery.npz"
    second.rename(tmp_path / ".a.recovery.npz")
    doc.write_text(json.dumps(old_doc))
    later = time.time() + 5
    os.utime(doc, (later, later))
    assert find_recovery(project_file) == doc
    np.testing.assert_array_equal(read_recovery(doc)[0].landmarks.points[1], _shape(2))
    remove_recovery(doc)
    assert sorted(x.name for x in tmp_path.iterdir() if x.name.startswith(".a.")) == []


def test_damaged_recovery_copy_is_a_typed_error(frames_dir, tmp_path):
    doc = tmp_path / ".x.recovery.hfproj"
    write_recovery(doc, new_project(frames_dir))
    _named_arrays(doc).write_bytes(b"PK\x03\x04 broken")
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


# ----------------------------------------------------------------------- bounded, strict project files


def _names_the_file(exc, path) -> str:
    msg = str(exc)
    assert "\n" not in msg and str(path) in msg, msg
    return msg


@pytest.fixture
def saved(frames_dir, tmp_path):
    """A saved project with two labelled frames, a pinned point and a view."""
    fixed = np.zeros(N_POINTS, bool)
    fixed[3] = True
    p = new_project(frames_dir).with_frames({0: (_shape(0), "confirmed", fixed), 2: (_shape(2), "automatic", None)})
    path = tmp_path / "a.hfproj"
    save_project(path, p.with_view(ViewState(2, (1.0, 2.0, 30.0, 20.0))).with_settings(asm_next=40))
    return path


@pytest.mark.parametrize("kind", ["dev_zero", "fifo", "folder", "huge_number", "deep_nesting", "not_utf8"])
def test_project_file_reading_is_bounded(tmp_path, kind):
    path = tmp_path / "a.hfproj"
    if kind == "dev_zero":
        path = "/dev/zero"
    elif kind == "fifo":
        os.mkfifo(path)
    elif kind == "folder":
        path.mkdir()
    elif kind == "huge_number":
        path.write_text('{"format": "hierface-project", "format_version": ' + "1" * 5000 + "}")
    elif kind == "deep_nesting":
        path.write_text('{"format": "hierface-project", "format_version": 1, "view": ' + "[" * 5000 + "]" * 5000 + "}")
    else:
        path.write_bytes(b'{"format": "hierface-project", "format_version": 1, "video": "\xff"}')
    with no_hang(), pytest.raises(ProjectFileError) as info:
        load_project(path)
    _names_the_file(info.value, path)


BAD_FIELDS = [
    ("n_frames", "6", "n_frames must be a whole number"),
    ("n_frames", 6.0, "n_frames must be a whole number"),
    ("n_frames", True, "n_frames must be a whole number"),
    ("n_frames", 0, "n_frames must be 1 to 360000"),
    ("n_frames", 10**9, "n_frames must be 1 to 360000"),
    ("fps", "25", "fps must be a number in 1..1000 frames/s"),
    ("fps", -3, "fps must be a number in 1..1000 frames/s"),
    ("fps", float("nan"), "fps must be a number in 1..1000 frames/s"),
    ("fps", True, "fps must be a number in 1..1000 frames/s"),
    ("image_size", [-5, 0], "image_size must be [width, height]"),
    ("image_size", "64x48", "image_size must be [width, height]"),
    ("image_size", [64, 48, 3], "image_size must be [width, height]"),
    ("video", 5, "video must be a path (a string"),
    ("video", None, "video must be a path (a string"),
    ("video", "clip\x00", "video must be a path (a string"),
    ("video", "x" * 300, "cannot read the project's video"),
    ("video", "clip\n", "video must be a path (a string without control characters)"),
    ("landmarks", "y" * 300, "cannot read the project's landmark file"),
    ("landmarks", ["a.landmarks.json"], "landmarks must be a path (a string"),
    ("landmarks", 5, "landmarks must be a path (a string"),
    ("model", 5, "model must be a path (a string"),
    ("model", "", "model must be a path (a string"),
    ("hierarchy", "face", "hierarchy must be a list of nodes"),
    ("hierarchy", [], "hierarchy must be a list of nodes"),
    ("hierarchy", [1], "hierarchy node 0 must be an object"),
    ("hierarchy", [{"name": "face"}], "hierarchy node 0 ('face'): groups must be a list of group names"),
    ("hierarchy", [{"name": "face", "groups": "jaw"}], "groups must be a list of group names"),
    ("hierarchy", [{"name": "face", "groups": ["jaw"], "margin": "x"}], "margin must be a finite number"),
    ("hierarchy", [{"name": "face", "groups": ["jaw"], "margin": float("nan")}], "margin must be a finite number"),
    ("hierarchy", [{"name": "face", "groups": ["jaw"], "texture_scale": 10**400}], "texture_scale must be a finite"),
    ("hierarchy", [{"name": "face", "groups": ["ears"]}], "the hierarchy is not valid"),
    ("hierarchy", [{"name": "face", "groups": ["jaw"], "parent": "none"}], "the hierarchy is not valid"),
    ("fixed", "x", "fixed must be an object"),
    ("fixed", {"x": [1]}, "fixed: 'x' is not a frame number"),
    ("fixed", {"-1": [1]}, "fixed: '-1' is not a frame number"),
    ("fixed", {"99": [1]}, "fixed: frame 99 is outside 0-5"),
    ("fixed", {"0": [82]}, "fixed points of frame 0 must be point numbers 0-81"),
    ("fixed", {"0": [-1]}, "fixed points of frame 0 must be point numbers 0-81"),
    ("fixed", {"0": [True]}, "fixed points of frame 0 must be point numbers 0-81"),
    ("fixed", {"0": "3"}, "fixed points of frame 0 must be a list"),
    ("settings", "x", "settings must be an object"),
    ("settings", [], "settings must be an object"),
    ("settings", {"asm_next": "many"}, "settings.asm_next must be a whole number in 1..100000"),
    ("settings", {"asm_next": 0}, "settings.asm_next must be a whole number in 1..100000"),
    ("settings", {"x": [[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[1]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]},
     "settings are nested too deeply"),
    ("view", "x", "view must be an object"),
    ("view", {"frame": "x"}, "view.frame must be a whole number"),
    ("view", {"frame": True}, "view.frame must be a whole number"),
    ("view", {"frame": 2.5}, "view.frame must be a whole number"),
    ("view", {"frame": -1}, "view.frame -1 is outside 0-5"),
    ("view", {"frame": 6}, "view.frame 6 is outside 0-5"),
    ("view", {"rect": "x"}, "view.rect must be null or [x, y, width, height]"),
    ("view", {"rect": [0, 0, "w", 1]}, "view.rect must be null or [x, y, width, height]"),
    ("view", {"rect": [0, 0, -1, 1]}, "view.rect must be null or [x, y, width, height]"),
    ("view", {"rect": [0, 0, 1]}, "view.rect must be null or [x, y, width, height]"),
    ("view", {"rect": [float("nan"), 0, 1, 1]}, "view.rect must be null or [x, y, width, height]"),
    ("view", {"rect": [0, 0, 1e300, 1]}, "view.rect must be null or [x, y, width, height]"),
]


@pytest.mark.parametrize("field, value, expect", BAD_FIELDS)
def test_bad_project_fields_are_one_line_errors_naming_the_file(saved, field, value, expect):
    doc = json.loads(saved.read_text())
    doc[field] = value
    saved.write_text(json.dumps(doc))
    with pytest.raises(ProjectFileError) as info:
        load_project(saved)
    assert expect in _names_the_file(info.value, saved)


def test_view_state_from_dict_raises_project_file_errors():
    assert ViewState.from_dict(None) == ViewState() and ViewState.from_dict({"frame": 3}).frame == 3
    with pytest.raises(ProjectFileError, match="view.frame must be a whole number"):
        ViewState.from_dict({"frame": "x"})
    with pytest.raises(ProjectFileError, match="view.rect"):
        ViewState.from_dict({"rect": [0, 0, 0, 1]})


def test_a_project_whose_video_is_a_pipe_is_refused_at_once(saved, tmp_path):
    fifo = tmp_path / "clip.mp4"
    os.mkfifo(fifo)
    doc = json.loads(saved.read_text())
    doc["video"] = "clip.mp4"
    saved.write_text(json.dumps(doc))
    with no_hang(), pytest.raises(ProjectFileError, match="not a video file or image folder"):
        load_project(saved)


def test_a_bad_sidecar_is_an_error_naming_the_sidecar(saved):
    side = landmarks_path_for(saved)
    doc = json.loads(side.read_text())
    doc["n_frames"] = N + 1
    side.write_text(json.dumps(doc))
    with pytest.raises(HierfaceError) as info:
        load_project(saved)
    _names_the_file(info.value, side)
    side.unlink()
    os.mkfifo(side)
    with no_hang(), pytest.raises(LandmarkError, match="not a regular file"):
        load_project(saved)


# ----------------------------------------------------------------------- recovery copies

def _recovery(frames_dir, tmp_path):
    fixed = np.zeros(N_POINTS, bool)
    fixed[5] = True
    p = new_project(frames_dir).with_frames({4: (_shape(4), "automatic", fixed)})
    doc = tmp_path / ".a.recovery.hfproj"
    write_recovery(doc, p, original=tmp_path / "a.hfproj")
    return doc, _named_arrays(doc), p


def _arrays(p):
    codes = np.array([{"empty": 0, "automatic": 1, "confirmed": 2}[s] for s in p.landmarks.states], np.int8)
    return {"points": p.landmarks.points.copy(), "states": codes, "fixed": p.fixed.copy()}


RECOVERY_DAMAGE = {
    "points_68": (lambda a: a.update(points=a["points"][:, :68]), "points"),
    "points_int": (lambda a: a.update(points=np.zeros((N, N_POINTS, 2), np.int64)), "points"),
    "points_nan_in_labelled_frame": (lambda a: a["points"].__setitem__((4, 0, 0), np.nan), "frame 4"),
    "states_float": (lambda a: a.update(states=a["states"].astype(np.float64)), "states"),
    "states_out_of_range": (lambda a: a["states"].__setitem__(1, 7), "states"),
    "states_short": (lambda a: a.update(states=a["states"][:-1]), "states"),
    "fixed_shape": (lambda a: a.update(fixed=a["fixed"][:, :80]), "fixed"),
    "fixed_int": (lambda a: a.update(fixed=a["fixed"].astype(np.int64)), "fixed"),
    "missing_member": (lambda a: a.pop("fixed"), "fixed"),
    "object_array": (lambda a: a.update(states=np.array([None] * N, dtype=object)), "states"),
    "other_frame_count": (lambda a: a.update(points=a["points"][:-1], states=a["states"][:-1],
                                             fixed=a["fixed"][:-1]), "frames"),
}


@pytest.mark.parametrize("damage", sorted(RECOVERY_DAMAGE))
def test_damaged_recovery_arrays_are_project_file_errors(frames_dir, tmp_path, damage):
    doc, npz, p = _recovery(frames_dir, tmp_path)
    arrays = _arrays(p)
    change, expect = RECOVERY_DAMAGE[damage]
    change(arrays)
    with open(npz, "wb") as fh:
        np.savez(fh, **arrays)
    with pytest.raises(ProjectFileError) as info:
        read_recovery(doc)
    msg = _names_the_file(info.value, npz)
    assert expect in msg


def _zip_bomb(path, blocks: int) -> None:
    """A .npz whose points.npy is a valid float64 .npy header and ``blocks`` x 16 MiB of zeros, deflated.

    Written by hand (the same full-flushed deflate block repeated) so that it takes no time to make.
    """
    import struct
    import zlib

    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False,
                                                  "shape": (blocks << 21,)})
    zeros = bytes(1 << 24)

    def deflate(data, final=False):
        c = zlib.compressobj(9, zlib.DEFLATED, -15)
        return c.compress(data) + c.flush(zlib.Z_FINISH if final else zlib.Z_FULL_FLUSH)

    body = deflate(header.getvalue()) + deflate(zeros) * blocks + deflate(b"", final=True)
    size = len(header.getvalue()) + blocks * len(zeros)
    name = b"points.npy"
    fields = struct.pack("<HHHHHIII", 20, 0, 8, 0, 33, 0, len(body), size)
    local = b"PK\x03\x04" + fields + struct.pack("<HH", len(name), 0) + name
    central = (b"PK\x01\x02" + struct.pack("<H", 20) + fields + struct.pack("<HHHHHII", len(name), 0, 0, 0, 0, 0, 0)
               + name)
    end = b"PK\x05\x06" + struct.pack("<HHHHIIH", 0, 0, 1, 1, len(central), len(local) + len(body), 0)
    path.write_bytes(local + body + central + end)


def test_recovery_arrays_are_bounded_before_loading(frames_dir, tmp_path):
    doc, npz, p = _recovery(frames_dir, tmp_path)
    # a compressed member (np.savez writes stored ones): refused, never inflated
    with open(npz, "wb") as fh:
        np.savez_compressed(fh, **_arrays(p))
    with pytest.raises(ProjectFileError, match="compressed") as info:
        read_recovery(doc)
    _names_the_file(info.value, npz)
    # a zip bomb: a points.npy that inflates to 2 GB from 2 MB
    _zip_bomb(npz, 128)
    assert npz.stat().st_size < 5_000_000
    with pytest.raises(ProjectFileError, match="compressed|larger") as info:
        read_recovery(doc)
    _names_the_file(info.value, npz)
    # a stored member whose declared size is far beyond the file's
    with open(npz, "wb") as fh:
        np.savez(fh, **_arrays(p))
    data = bytearray(npz.read_bytes())
    central = data.rindex(b"PK\x01\x02")          # the last member's central directory entry
    data[central + 24:central + 28] = (2**31).to_bytes(4, "little")
    npz.write_bytes(bytes(data))
    with pytest.raises(ProjectFileError, match="larger|damaged") as info:
        read_recovery(doc)
    _names_the_file(info.value, npz)
    # arrays that are a pipe or a device
    npz.unlink()
    os.mkfifo(npz)
    with no_hang(), pytest.raises(ProjectFileError, match="not a regular file"):
        read_recovery(doc)


@pytest.mark.parametrize("rec, expect", [
    ("x", "recovery must be an object"),
    ({"arrays": "../elsewhere.npz"}, "recovery.arrays must be a file name"),
    ({"arrays": 5}, "recovery.arrays must be a file name"),
    ({"arrays": ""}, "recovery.arrays must be a file name"),
    ({"arrays": ".a.recovery.npz", "original": 5}, "recovery.original must be a path"),
])
def test_bad_recovery_documents_are_project_file_errors(frames_dir, tmp_path, rec, expect):
    doc, npz, p = _recovery(frames_dir, tmp_path)
    d = json.loads(doc.read_text())
    d["recovery"] = rec
    doc.write_text(json.dumps(d))
    with pytest.raises(ProjectFileError) as info:
        read_recovery(doc)
    assert expect in _names_the_file(info.value, doc)


# ----------------------------------------------------------------------- training on what the project names

def test_training_input_trains_on_the_landmark_file_the_project_names(frames_dir, tmp_path):
    p = new_project(frames_dir).with_frames({0: (_shape(0), "confirmed", None), 1: (_shape(1), "automatic", None)})
    path = tmp_path / "a.hfproj"
    save_project(path, p)
    # the project names another file; a stale NAME.landmarks.json lies beside it
    other = tmp_path / "labels" / "checked.json"
    other.parent.mkdir()
    landmarks_path_for(path).rename(other)
    doc = json.loads(path.read_text())
    doc["landmarks"] = "labels/checked.json"
    path.write_text(json.dumps(doc))
    save_project(tmp_path / "stale.hfproj", new_project(frames_dir))
    (tmp_path / "stale.landmarks.json").rename(landmarks_path_for(path))
    assert project_landmarks_path(path) == other.resolve()
    assert load_project(path).landmarks.states[:2] == ("confirmed", "automatic")
    inp = training_input(path)
    assert inp.landmarks == other.resolve() and inp.video == frames_dir.resolve()
    only = training_input(path, include_automatic=False)
    assert only.landmarks.states[:2] == ("confirmed", "empty")
    # a project without a landmark file trains on its (empty) landmarks, never on a file beside it
    doc["landmarks"] = None
    path.write_text(json.dumps(doc))
    assert project_landmarks_path(path) is None
    inp = training_input(path)
    assert isinstance(inp.landmarks, LandmarkSequence) and inp.landmarks.n_missing == N
