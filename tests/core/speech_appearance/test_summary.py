"""Tests of hierface_core.speech_appearance.summary: the k-selection table read from a model's record, the
note when the chosen k sits at an end of the grid, and the lines ``hierface info`` prints (damage shows "?")."""

from __future__ import annotations

import copy

import pytest

from hierface_core.speech_appearance.summary import grid_edge_note, k_selection, summary_lines


def _rows(table: dict[int, list[float]]) -> list[dict]:
    return [{"k": k, "start": s, "error": e} for k, errs in table.items() for s, e in enumerate(errs)]


def test_k_selection_groups_the_errors_of_every_start_by_k():
    node = {"k": 10, "k_selection": _rows({10: [1.5, 1.2], 5: [2.0, 2.5], 15: [1.7, 1.1]})}
    ks, errors = k_selection(node)
    assert ks == [5, 10, 15]                                  # sorted, whatever the record's order
    assert errors == [[2.0, 2.5], [1.5, 1.2], [1.7, 1.1]]     # starts in the order they were run


@pytest.mark.parametrize("damage", [
    "not a row", None, 3, {"k": 5}, {"error": 1.0}, {"k": "5", "error": 1.0}, {"k": 5.0, "error": 1.0},
    {"k": 5, "error": "1.0"}, {"k": 5, "error": None}, {"k": None, "error": 2.0},
])
def test_k_selection_skips_damaged_rows(damage):
    rows = _rows({5: [2.0], 10: [1.0]})
    ks, errors = k_selection({"k": 10, "k_selection": rows[:1] + [damage] + rows[1:]})
    assert ks == [5, 10] and errors == [[2.0], [1.0]]


@pytest.mark.parametrize("node", [{}, {"k": 5}, {"k_selection": "damaged"}, {"k_selection": {"k": 5}}, None, 7,
                                  "text", []])
def test_k_selection_of_a_record_without_a_table_is_empty(node):
    assert k_selection(node) == ([], [])


GRID = _rows({5: [1.3, 1.4], 10: [1.1, 1.2], 15: [1.2, 1.25]})


def test_grid_edge_note_at_the_lower_end():
    note = grid_edge_note({"k": 5, "k_selection": GRID})
    assert note is not None and "k=5" in note and "smallest" in note and "--k-min" in note


def test_grid_edge_note_at_the_upper_end():
    note = grid_edge_note({"k": 15, "k_selection": GRID})
    assert note is not None and "k=15" in note and "largest" in note and "--k-max" in note


def test_no_grid_edge_note_in_the_middle():
    assert grid_edge_note({"k": 10, "k_selection": GRID}) is None


@pytest.mark.parametrize("node", [
    {"k_selection": GRID},                              # no chosen k
    {"k": None, "k_selection": GRID},
    {"k": "5", "k_selection": GRID},
    {"k": 20, "k_selection": GRID},                     # a k that is not in the grid
    {"k": 5},                                           # no table
    {"k": 5, "k_selection": _rows({5: [1.0, 1.1]})},    # a grid of one k has no end to warn about
    {}, None, "damaged",
])
def test_no_grid_edge_note_when_the_record_cannot_say(node):
    assert grid_edge_note(node) is None


MANIFEST = {
    "image_size": [256, 256], "fps": 25.0, "smoothing": 5, "speaker_norm": "off",
    "mfcc": {"n_mfcc": 12},
    "info": {
        "created": "2026-01-01T00:00:00Z", "hierface_version": "0.1.0", "python": "3.11",
        "inputs": {"video": "talk.mp4", "video_sha256": "ab" * 32, "landmarks": "talk.json",
                   "landmarks_sha256": "cd" * 32, "frames": None},
        "frames": {"used": 100, "first": 0, "last": 99, "skipped_without_landmarks": 0},
        "speech": {"modes": 10, "variance_kept": 0.98},
        "nodes": {
            "face": {"points": 82, "pixels": 1000, "shape_modes": 4, "shape_variance_kept": 0.99, "texture_modes": 20,
                     "texture_variance_kept": 0.98, "appearance_modes": 10, "appearance_variance_kept": 0.98,
                     "k": 10, "shape_weight": 1.5, "w_c": 3.0, "k_selection": GRID},
            "mouth": {"points": 20, "pixels": 300, "shape_modes": 3, "shape_variance_kept": 0.99, "texture_modes": 9,
                      "texture_variance_kept": 0.98, "appearance_modes": 5, "appearance_variance_kept": 0.98,
                      "k": 5, "shape_weight": 1.8, "w_c": 4.0, "k_selection": GRID},
        },
        "config": {"variance_kept": 0.98, "seed": 0, "clusters": {"k_min": 5}},
        "packages": {"numpy": "2"}, "warnings": [],
    },
}


def test_summary_lines_note_the_node_whose_k_is_at_an_end_only():
    lines = summary_lines(MANIFEST, 2_500_000, "model")
    notes = [i for i, line in enumerate(lines) if "note:" in line]
    assert len(notes) == 1
    mouth = next(i for i, line in enumerate(lines) if line.startswith("  node mouth"))
    assert notes[0] > mouth and "k=5 is the smallest k tried" in lines[notes[0]]
    assert "k=5: 1.300 1.400; k=10: 1.100 1.200; k=15: 1.200 1.250" in "\n".join(lines)
    assert lines[0] == "hierface model model" and lines[-1] == "  size on disk  2.5 MB"


def test_summary_lines_show_damage_as_a_question_mark():
    m = copy.deepcopy(MANIFEST)
    del m["info"]["nodes"]["face"]["k"]
    m["info"]["nodes"]["mouth"]["k_selection"] = "damaged"
    m["info"]["frames"] = "damaged"
    lines = summary_lines(m, 0, "model")
    text = "\n".join(lines)
    assert "k=?, W_s" in text
    assert "note:" not in text                      # neither node can be said to sit at an end now
    assert "frames        ? used (?..?)" in text


def test_summary_lines_name_the_hierarchy_before_the_nodes():
    from hierface_core.files.hierarchy import HIERARCHIES

    lines = summary_lines({**MANIFEST, "hierarchy": HIERARCHIES["full"].to_dict()}, 0, "model")
    at = lines.index("  hierarchy     full: face > jaw > mouth, face > eyes, face > brows")
    assert at < next(i for i, line in enumerate(lines) if line.startswith("  node "))
    # A model in memory has its tree in its configuration only; a record without one shows "?".
    m = copy.deepcopy(MANIFEST)
    m["info"]["config"]["hierarchy"] = HIERARCHIES["jaw"].to_dict()
    assert "  hierarchy     jaw: face > jaw > mouth" in summary_lines(m, 0, "model")
    assert "  hierarchy     ?" in summary_lines(MANIFEST, 0, "model")


def test_summary_lines_name_the_options_beyond_the_paper():
    text = "\n".join(summary_lines(MANIFEST, 0, "model"))
    assert "  detail        off" in text and "  silence       off" in text and "  temporal      none" in text
    m = copy.deepcopy(MANIFEST)
    m["info"]["config"].update(detail=True, temporal="viterbi")
    m["temporal"] = "viterbi"
    m["info"]["silence"] = {"threshold": -2.72, "threshold_source": "learnt", "min_frames": 4, "n_closed": 14}
    text = "\n".join(summary_lines(m, 0, "model"))
    assert "  detail        a layer from the training frames" in text
    assert "  silence       under -2.72 nats below each recording's speech level (learnt), at least 4 frames" in text
    assert "  temporal      viterbi" in text
    m["info"]["silence"] = {"threshold": "damaged"}
    assert "under ? nats" in "\n".join(summary_lines(m, 0, "model"))


def test_summary_lines_describe_the_kernel_method_as_trained():
    from hierface_core.speech_appearance.config import DEFAULT_TRAINING

    m = copy.deepcopy(MANIFEST)
    m["method"] = "kernel"
    m["info"]["config"] = DEFAULT_TRAINING.to_dict()
    line = next(x for x in summary_lines(m, 0, "model") if x.startswith("  method"))
    assert line == ("  method        kernel: appearance from 2 speech frames either side, at the speech PCA's scale, "
                    "weighted by a 1.5-frame taper (kernel ridge regression, spread restored); "
                    "clusters kept for display")
    # a model trained before the taper, whitening and gain mode were settings
    for key in ("taper", "whiten", "gain_mode"):
        del m["info"]["config"]["kernel"][key]
    line = next(x for x in summary_lines(m, 0, "model") if x.startswith("  method"))
    assert "either side, z-scored (kernel ridge regression, spread restored)" in line


def test_the_grid_cap_note_says_why_the_curve_stops_below_k_max():
    from hierface_core.speech_appearance.summary import grid_cap_note

    node = {"k": 30, "k_selection": [{"k": k, "error": 1.0} for k in (5, 30, 60)]}
    note = grid_cap_note(node, {"k_max": 80, "max_k_fraction": 0.1})
    assert "stops at k=60, below the largest k 80" in note and "0.1 of the frames" in note
    assert grid_cap_note(node, {"k_max": 60, "max_k_fraction": 0.1}) is None
    assert grid_cap_note(node, None) is None and grid_cap_note({}, {"k_max": 80}) is None
