"""Mutated landmark files give a valid LandmarkSequence (or points) or a one-line HierfaceError naming the file.

The seeds are small valid files written by hierface itself: a landmark JSON of 4 frames
(confirmed, automatic, without a face, confirmed) and ``.pts`` files of 82 and 68
points. Each is damaged by truncation, by byte edits, or (the JSON) by replacing a value
anywhere in the document with one of another type or range (see ``conftest.py``). Any
other exception, a result that breaks the readers' promises (shape, finiteness, states)
or an example that runs longer than 10 s fails the test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _reading import read_or_refuse
from hypothesis import event, given, note
from hypothesis import strategies as st

from hierface_core.errors import HierfaceError
from hierface_core.files.landmarks import (
    MAX_FRAMES,
    N_POINTS,
    STATES,
    LandmarkSequence,
    landmarks_to_json,
    read_landmarks_json,
)
from hierface_core.files.pts import pts_text, read_pts, read_pts_folder, read_pts_per_frame, read_shape_pts


def _seed_sequence() -> LandmarkSequence:
    rng = np.random.default_rng(7)
    pts = rng.uniform(1, 63, size=(4, N_POINTS, 2))
    pts[2] = np.nan
    return LandmarkSequence(pts, ("confirmed", "automatic", "empty", "confirmed"), image_size=(64, 48), fps=25.0,
                            video="clip.mp4", provenance="fuzz seed")


@pytest.fixture(scope="module")
def seed_doc() -> dict:
    import json

    return json.loads(landmarks_to_json(_seed_sequence()))


@pytest.fixture(scope="module")
def seed_json(tmp_path_factory) -> bytes:
    from hierface_core.files.landmarks import write_landmarks_json

    path = tmp_path_factory.mktemp("fuzz-landmark-seed") / "seed.landmarks.json"
    write_landmarks_json(path, _seed_sequence())
    data = path.read_bytes()
    assert read_landmarks_json(path).states == _seed_sequence().states
    return data


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz-landmarks")


def _check_error(exc: HierfaceError, path) -> None:
    msg = str(exc)
    assert msg and "\n" not in msg, f"not a one-line message: {msg!r}"
    assert str(path) in msg, f"the message does not name the file: {msg!r}"


def _check_sequence(seq) -> None:
    """The promises of read_landmarks_json's result."""
    assert isinstance(seq, LandmarkSequence)
    n = seq.n_frames
    assert 0 <= n <= MAX_FRAMES
    assert seq.points.shape == (n, N_POINTS, 2) and seq.points.dtype == np.float64
    assert len(seq.states) == n and set(seq.states) <= set(STATES)
    labelled = np.array([s != "empty" for s in seq.states], bool)
    np.testing.assert_array_equal(labelled, seq.present)            # labelled frames are finite, the rest NaN
    assert np.isnan(seq.points[~labelled]).all()
    assert seq.fps is None or (type(seq.fps) is float and math.isfinite(seq.fps) and seq.fps > 0)
    assert seq.image_size is None or (len(seq.image_size) == 2
                                      and all(type(v) is int and v > 0 for v in seq.image_size))
    assert seq.video is None or isinstance(seq.video, str)
    assert isinstance(seq.provenance, str)


def _read_json(path, data: bytes, example_timeout) -> None:
    path.write_bytes(data)
    read_or_refuse(lambda: read_landmarks_json(path), lambda exc: _check_error(exc, path), _check_sequence,
                   example_timeout)


@given(data=st.data())
def test_truncated_landmark_json(data, seed_json, work, mutations, example_timeout):
    _read_json(work / "truncated.json", data.draw(mutations.truncated(seed_json)), example_timeout)


@given(data=st.data())
def test_byte_edited_landmark_json(data, seed_json, work, mutations, example_timeout):
    _read_json(work / "edited.json", data.draw(mutations.edited_bytes(seed_json)), example_timeout)


@given(data=st.data())
def test_value_mutated_landmark_json(data, seed_doc, work, mutations, example_timeout):
    text = data.draw(mutations.mutated_json(seed_doc))
    _read_json(work / "mutated.json", text.encode("utf-8"), example_timeout)


# ----------------------------------------------------------------------- .pts

@st.composite
def _token_edits(draw, text: str):
    """``text`` with 1 to 4 whitespace-separated tokens replaced, removed or repeated."""
    tokens = [t for line in text.splitlines() for t in (line.split(" ") + ["\n"])]
    specials = ["nan", "inf", "-inf", "1e999", "", "{", "}", "n_points:", "n_points: 9", "9" * 5000, "0x10",
                "1_000", "--1", "\u0661", "version:", "82", "68", "\x00", "1e-400"]
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(0, len(tokens) - 1))
        op = draw(st.sampled_from(["replace", "replace", "delete", "repeat"]))
        if op == "replace":
            tokens[i] = draw(st.sampled_from(specials) | st.text(max_size=6))
        elif op == "delete":
            del tokens[i]
        else:
            tokens.insert(i, tokens[i])
        if not tokens:
            tokens = [""]
    return " ".join(tokens)


def _pts_seeds() -> dict[str, str]:
    rng = np.random.default_rng(11)
    return {"82": pts_text(rng.uniform(0, 200, size=(N_POINTS, 2))),
            "68": pts_text(rng.uniform(0, 200, size=(68, 2)))}


def _read_pts_both(path, data: bytes, example_timeout) -> None:
    path.write_bytes(data)
    with example_timeout():
        try:
            arr = read_pts(path)
        except HierfaceError as exc:
            note(f"read_pts: {exc}")
            event("read_pts refused")
            _check_error(exc, path)
        else:
            event("read_pts read")
            assert arr.ndim == 2 and arr.shape[1] == 2 and arr.dtype == np.float64 and np.isfinite(arr).all()
        try:
            shape = read_shape_pts(path)
        except HierfaceError as exc:
            note(f"read_shape_pts: {exc}")
            _check_error(exc, path)
        else:
            assert shape.shape == (N_POINTS, 2) and np.isfinite(shape).all()


@pytest.mark.parametrize("seed", ["82", "68"])
@given(data=st.data())
def test_byte_edited_pts(data, seed, work, mutations, example_timeout):
    raw = _pts_seeds()[seed].encode()
    damaged = data.draw(mutations.truncated(raw) | mutations.edited_bytes(raw))
    _read_pts_both(work / f"edited{seed}.pts", damaged, example_timeout)


@pytest.mark.parametrize("seed", ["82", "68"])
@given(data=st.data())
def test_token_edited_pts(data, seed, work, example_timeout):
    text = data.draw(_token_edits(_pts_seeds()[seed]))
    _read_pts_both(work / f"tokens{seed}.pts", text.encode("utf-8", "surrogatepass"), example_timeout)


@given(data=st.data())
def test_a_mutated_file_in_a_pts_folder(data, work, mutations, example_timeout):
    """One damaged file among good ones: read_pts_per_frame and read_pts_folder give 3 frames or an error."""
    folder = work / "pts-folder"
    folder.mkdir(exist_ok=True)
    good = _pts_seeds()["82"]
    for k in (0, 2):
        (folder / f"clip_{k:06d}.pts").write_text(good)
    damaged = data.draw(mutations.edited_bytes(good.encode()) | _token_edits(good).map(str.encode))
    (folder / "clip_000001.pts").write_bytes(damaged)
    with example_timeout():
        for read in (lambda: read_pts_per_frame(folder, 3), lambda: read_pts_folder(folder)):
            try:
                seq = read()
            except HierfaceError as exc:
                note(f"error: {exc}")
                assert str(exc) and "\n" not in str(exc)
                assert str(folder) in str(exc), str(exc)
                continue
            assert seq.n_frames == 3 and seq.present.all() and np.isfinite(seq.points).all()
