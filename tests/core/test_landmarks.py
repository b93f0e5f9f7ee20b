import json

import numpy as np
import pytest

from hierface_core.errors import LandmarkError
from hierface_core.landmarks import (GROUPS, N_POINTS, LandmarkSequence, all_edges, group_indices,
                                     interocular_distance, read_landmarks, read_pts, write_landmarks_json, write_pts)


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
