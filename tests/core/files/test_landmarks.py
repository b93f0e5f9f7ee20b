import json
import os

import numpy as np
import pytest

from hierface_core.errors import LandmarkError
from hierface_core.files.landmarks import (
    GROUPS,
    N_POINTS,
    LandmarkSequence,
    all_edges,
    group_indices,
    interocular_distance,
    landmarks_to_json,
    read_landmarks_json,
    write_landmarks_json,
)
from hierface_core.files.pts import (
    read_landmarks,
    read_pts,
    read_pts_folder,
    read_pts_per_frame,
    read_shape_pts,
    write_pts,
)

from _timeouts import no_hang


def test_template_matches_the_scheme():
    assert sum(g.count for g in GROUPS.values()) == N_POINTS == 82
    assert list(group_indices(["lip_outer", "lip_inner"])) == list(range(62, 82))
    # Closed groups close their contour; open ones don't.
    assert (36, 27) in all_edges() and (16, 0) not in all_edges()
    with pytest.raises(LandmarkError, match="unknown landmark group"):
        group_indices(["ears"])


def test_shared_reference_files_load_as_they_are(shared_data):
    seq = read_landmarks(shared_data / "cnn2" / "cnn2_train.landmarks.json")
    assert seq.n_frames == 750 and seq.n_missing == 0 and seq.image_size == (512, 512)
    assert set(seq.states) == {"confirmed"}
    scheme = json.loads((shared_data / "landmarks82.json").read_text())
    for g in scheme["groups"]:
        ours = GROUPS[g["name"]]
        assert (ours.start, ours.count, ours.closed) == (g["start"], g["count"], g["closed"])
    iod = interocular_distance(seq.points[0])
    assert 60 < iod < 200
    for clip in sorted((shared_data / "speech").glob("*.landmarks.json")):
        assert read_landmarks(clip).n_frames == 75


def test_json_roundtrip_with_states_and_null_frames(tmp_path):
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 100, size=(4, 82, 2))
    pts[2] = np.nan
    seq = LandmarkSequence(pts, ("confirmed", "automatic", "empty", "confirmed"), image_size=(100, 100), fps=25.0,
                           video="v.mp4")
    write_landmarks_json(tmp_path / "l.json", seq)
    back = read_landmarks(tmp_path / "l.json")
    np.testing.assert_allclose(back.points[[0, 1, 3]], pts[[0, 1, 3]], atol=1e-3)
    assert back.states == seq.states and back.n_missing == 1
    doc = json.loads((tmp_path / "l.json").read_text())
    assert doc["frames"][2]["points"] is None and doc["frames"][1]["state"] == "automatic"


def test_newer_landmark_version_is_refused(tmp_path):
    (tmp_path / "l.json").write_text(json.dumps({"version": 99, "frames": []}))
    with pytest.raises(LandmarkError, match="newer|version 99"):
        read_landmarks(tmp_path / "l.json")


def test_pts_files(shared_data, tmp_path):
    ibug = read_pts(shared_data / "faces" / "einstein.pts")
    assert ibug.shape == (68, 2)
    folder = tmp_path / "pts"
    folder.mkdir()
    rng = np.random.default_rng(1)
    for i in range(3):
        write_pts(folder / f"frame{i:03d}.pts", rng.uniform(0, 50, size=(82, 2)))
    seq = read_landmarks(folder)
    assert seq.n_frames == 3
    write_pts(folder / "frame003.pts", ibug)
    with pytest.raises(LandmarkError, match="68 points; the template has 82"):
        read_landmarks(folder)


# ----------------------------------------------------------------------- bounded, strict reading


def _one_line_error(exc_info, path) -> str:
    msg = str(exc_info.value)
    assert "\n" not in msg and str(path) in msg, msg
    return msg


def _valid_doc(n=5) -> dict:
    """A small valid landmark document: frame 1 automatic, frame 2 without a face."""
    rng = np.random.default_rng(3)
    pts = rng.uniform(1, 99, size=(n, N_POINTS, 2))
    pts[2] = np.nan
    states = ("confirmed", "automatic", "empty") + ("confirmed",) * (n - 3)
    seq = LandmarkSequence(pts, states, image_size=(100, 100), fps=25.0, video="v.mp4", provenance="test")
    return json.loads(landmarks_to_json(seq))


def _write(tmp_path, doc, name="l.json"):
    path = tmp_path / name
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return path


def _fifo(tmp_path, name):
    path = tmp_path / name
    os.mkfifo(path)
    return path


@pytest.mark.parametrize("kind", ["dev_zero", "fifo", "folder", "huge_number", "deep_nesting", "not_utf8",
                                  "missing"])
def test_landmark_json_reading_is_bounded(tmp_path, kind):
    if kind == "dev_zero":
        path = "/dev/zero"
    elif kind == "fifo":
        path = _fifo(tmp_path, "l.json")
    elif kind == "folder":
        path = tmp_path / "dir.json"
        path.mkdir()
    elif kind == "huge_number":
        path = _write(tmp_path, '{"version": 1, "n_frames": ' + "7" * 5000 + ', "frames": []}')
    elif kind == "deep_nesting":
        path = _write(tmp_path, '{"version": 1, "frames": ' + "[" * 5000 + "]" * 5000 + "}")
    elif kind == "not_utf8":
        path = tmp_path / "l.json"
        path.write_bytes(b'{"version": 1, "frames": [], "video": "\xff\xfe"}')
    else:
        path = tmp_path / "absent.json"
    with no_hang(), pytest.raises(LandmarkError) as info:
        read_landmarks_json(path)
    _one_line_error(info, path)


@pytest.mark.parametrize("field, value, expect", [
    ("version", "1", "version must be a whole number, got the string '1'"),
    ("version", True, "version must be a whole number, got true"),
    ("version", 1.0, "version must be a whole number, got 1.0"),
    ("version", 0, "version 0"),
    ("n_frames", 1e9, "n_frames must be a whole number, got 1000000000.0"),
    ("n_frames", 10**9, "at most 360000"),
    ("n_frames", -1, "n_frames must be 0 or more"),
    ("n_frames", "5", "n_frames must be a whole number, got the string '5'"),
    ("n_frames", None, "n_frames must be a whole number, got null"),
    ("n_frames", 3, "5 frame entries but n_frames is 3"),
    ("frames", {"0": []}, "'frames' must be a list"),
    ("fps", -3, "fps must be a number in 1..1000 frames/s, got -3"),
    ("fps", float("nan"), "fps must be a number in 1..1000 frames/s, got nan"),
    ("fps", "25", "fps must be a number in 1..1000 frames/s, got the string '25'"),
    ("fps", True, "fps must be a number in 1..1000 frames/s, got true"),
    ("fps", 0, "fps must be a number in 1..1000 frames/s, got 0"),
    ("image_size", [-5, 0], "image_size must be [width, height] in whole pixels above 0"),
    ("image_size", "512x512", "image_size must be [width, height]"),
    ("image_size", [512], "image_size must be [width, height]"),
    ("image_size", [512, 512, 3], "image_size must be [width, height]"),
    ("image_size", [512.0, 512], "image_size must be [width, height]"),
    ("image_size", [True, 1], "image_size must be [width, height]"),
    ("video", 5, "video must be a file name (a string) or null, got 5"),
    ("provenance", ["x"], "provenance must be a string or null"),
])
def test_landmark_document_fields_are_checked(tmp_path, field, value, expect):
    doc = _valid_doc()
    doc[field] = value
    path = _write(tmp_path, doc)
    with pytest.raises(LandmarkError) as info:
        read_landmarks_json(path)
    assert expect in _one_line_error(info, path)


def _frames_case(case: str, frames: list) -> str:
    """Damage the frames list of a valid document as ``case`` says; returns the expected message part."""
    if case == "null_entry":
        frames[3] = None
        return "frames[3] is null"
    if case == "number_entry":
        frames[3] = 7
        return "frames[3] is 7"
    if case == "bool_index":
        frames[1]["frame"] = True
        return "frames[1]: frame must be a whole number, got true"
    if case == "float_index":
        frames[1]["frame"] = 1.0
        return "frames[1]: frame must be a whole number, got 1.0"
    if case == "str_index":
        frames[1]["frame"] = "1"
        return "frames[1]: frame must be a whole number, got the string '1'"
    if case == "negative_index":
        frames[1]["frame"] = -1
        return "frames[1]: frame -1 is outside 0-4"
    if case == "index_past_the_end":
        frames[1]["frame"] = 5
        return "frames[1]: frame 5 is outside 0-4"
    if case == "duplicate_index":
        frames[4]["frame"] = 0
        return "frames[0] and frames[4] are both frame 0"
    if case == "three_coordinates":
        frames[4]["points"][0] = [1.0, 2.0, 3.0]
        return "frame 4: point 0 has 3 coordinates; each point is [x, y]"
    if case == "point_not_a_pair":
        frames[4]["points"][7] = 5
        return "frame 4: point 7 is 5; each point is [x, y]"
    if case == "string_coordinate":
        frames[4]["points"][0] = ["1.5", 2.0]
        return "frame 4: point 0 has a coordinate that is not a number (the string '1.5')"
    if case == "bool_coordinate":
        frames[4]["points"][0] = [True, 2.0]
        return "frame 4: point 0 has a coordinate that is not a number (true)"
    if case == "nan_coordinate":
        frames[4]["points"][0] = [float("nan"), 2.0]
        return "frame 4 has NaN or infinite coordinates"
    if case == "overflowing_coordinate":
        frames[4]["points"][0] = [10**400, 2.0]
        return "frame 4 has NaN or infinite coordinates"
    if case == "points_a_string":
        frames[4]["points"] = "[[1, 2]]"
        return "frame 4: points must be a list of 82 [x, y] pairs or null, got the string"
    if case == "68_points":
        frames[4]["points"] = frames[4]["points"][:68]
        return "frame 4 has 68 points; the template has 82"
    if case == "bad_state":
        frames[4]["state"] = "maybe"
        return 'frame 4: state must be "confirmed" or "automatic", got the string \'maybe\''

    if case == "state_not_a_string":
        frames[4]["state"] = ["confirmed"]
        return 'frame 4: state must be "confirmed" or "automatic", got a list of 1 item'

    raise AssertionError(case)


@pytest.mark.parametrize("case", ["null_entry", "number_entry", "bool_index", "float_index", "str_index",
                                  "negative_index", "index_past_the_end", "duplicate_index", "three_coordinates",
                                  "point_not_a_pair", "string_coordinate", "bool_coordinate", "nan_coordinate",
                                  "overflowing_coordinate", "points_a_string", "68_points", "bad_state",
                                  "state_not_a_string"])
def test_landmark_frames_are_checked(tmp_path, case):
    doc = _valid_doc()
    expect = _frames_case(case, doc["frames"])
    path = _write(tmp_path, doc)
    with pytest.raises(LandmarkError) as info:
        read_landmarks_json(path)
    assert expect in _one_line_error(info, path)


def test_the_older_landmark_forms_still_load(tmp_path):
    """No n_frames, no version, int fps, bare point lists and entries without "frame" read as before."""
    doc = _valid_doc()
    pts = doc["frames"][0]["points"]
    legacy = {"fps": 25, "image_size": [100, 100], "frames": [pts, {"points": pts, "state": "automatic"},
                                                             {"frame": 2, "points": None}]}
    seq = read_landmarks_json(_write(tmp_path, legacy))
    assert seq.n_frames == 3 and seq.states == ("confirmed", "automatic", "empty") and seq.fps == 25.0
    assert seq.image_size == (100, 100) and seq.video is None and seq.provenance == ""
    # a sparse file without n_frames: as long as its highest frame
    sparse = {"frames": [{"frame": 4, "points": pts}]}
    seq = read_landmarks_json(_write(tmp_path, sparse, "s.json"))
    assert seq.n_frames == 5 and seq.states[4] == "confirmed" and seq.n_missing == 4
    # n_frames longer than the frames list: the rest are empty
    doc = _valid_doc()
    doc["n_frames"] = 8
    seq = read_landmarks_json(_write(tmp_path, doc, "long.json"))
    assert seq.n_frames == 8 and seq.states[5:] == ("empty",) * 3


def test_landmark_sequence_refuses_bad_fps_and_image_size():
    pts = np.zeros((1, N_POINTS, 2))
    for fps in (float("nan"), float("inf"), -25.0, 0, "25", True):
        with pytest.raises(LandmarkError, match="fps"):
            LandmarkSequence(pts, ("confirmed",), fps=fps)
    for size in ((0, 5), (-5, 5), (5,), (5, 5, 5), ("a", 5), (5.5, 5), (True, 5), "55"):
        with pytest.raises(LandmarkError, match="image_size"):
            LandmarkSequence(pts, ("confirmed",), image_size=size)
    with pytest.raises(LandmarkError, match="state"):
        LandmarkSequence(pts, ("sure",))
    seq = LandmarkSequence(pts, ("confirmed",), image_size=(np.int64(64), 48), fps=np.float32(25))
    assert seq.image_size == (64, 48) and type(seq.image_size[0]) is int and seq.fps == 25.0


@pytest.mark.parametrize("kind", ["dev_zero", "fifo", "folder", "not_utf8", "nan", "infinite", "odd_count",
                                  "bad_n_points", "no_braces", "braces_reversed", "huge_n_points",
                                  "not_a_number"])
def test_pts_reading_is_bounded_and_strict(tmp_path, kind):
    good = "version: 1\nn_points: 2\n{\n1 2\n3 4\n}\n"
    path = tmp_path / "a.pts"
    if kind == "dev_zero":
        path = "/dev/zero"
    elif kind == "fifo":
        path = _fifo(tmp_path, "f.pts")
    elif kind == "folder":
        path.mkdir()
    elif kind == "not_utf8":
        path.write_bytes(b"version: 1\n{\n\xff 2\n}\n")
    else:
        text = {"nan": good.replace("3 4", "nan 4"), "infinite": good.replace("3 4", "1e999 4"),
                "odd_count": good.replace("3 4", "3"), "bad_n_points": good.replace("n_points: 2", "n_points: two"),
                "no_braces": "version: 1\n1 2\n", "braces_reversed": "version: 1\n}\n1 2\n{\n",
                "huge_n_points": good.replace("n_points: 2", "n_points: " + "9" * 5000),
                "not_a_number": good.replace("3 4", "3 x")}[kind]
        path.write_text(text)
    for reader in (read_pts, read_shape_pts):
        with no_hang(), pytest.raises(LandmarkError) as info:
            reader(path)
        _one_line_error(info, path)


def test_pts_folders_refuse_non_finite_files(tmp_path):
    d = tmp_path / "pts"
    d.mkdir()
    shape = np.random.default_rng(0).uniform(0, 50, size=(N_POINTS, 2))
    write_pts(d / "clip_000000.pts", shape)
    bad = shape.copy()
    bad[3, 0] = np.nan
    (d / "clip_000001.pts").write_text(
        "\n".join(["version: 1", f"n_points: {N_POINTS}", "{"] + [f"{x} {y}" for x, y in bad] + ["}"]))
    for read in (lambda: read_pts_per_frame(d, 2), lambda: read_pts_folder(d), lambda: read_landmarks(d)):
        with pytest.raises(LandmarkError, match="clip_000001.pts"):
            read()
    (d / "clip_000001.pts").unlink()
    _fifo(d, "clip_000001.pts")
    with no_hang(), pytest.raises(LandmarkError, match="not a regular file"):
        read_pts_per_frame(d, 2)
