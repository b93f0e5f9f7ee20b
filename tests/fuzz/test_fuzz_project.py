"""Mutated project files and recovery copies give a valid Project or a one-line HierfaceError.

The seed is a real project on a folder of 4 PNG frames (64x48, which ``probe_video``
reads as a 25 fps video): frames 0 and 3 labelled, a pinned point, a view, a setting,
a hierarchy and a model path, saved with ``save_project``, and its recovery copy
written with ``write_recovery``. The damage:

- the ``.hfproj`` document (and the recovery document): truncated, bytes edited, or a
  value anywhere replaced by one of another type or range, a key deleted or added;
- the recovery ``.npz``: truncated or bytes edited, or one of its arrays replaced by one
  of another shape or dtype (or NaN, or out-of-range state codes), or written compressed,
  or with a member missing.

``load_project`` / ``read_recovery`` must return a project that keeps the promises of
:class:`~hierface_core.files.project.Project` or raise a HierfaceError with a one-line message;
anything else, or an example that runs longer than 10 s, fails.
"""

from __future__ import annotations

import io
import json
import math
import shutil

import cv2
import numpy as np
import pytest
from _reading import read_or_refuse
from hypothesis import given, note
from hypothesis import strategies as st

from hierface_core.errors import HierfaceError
from hierface_core.files.hierarchy import Hierarchy
from hierface_core.files.landmarks import N_POINTS, STATES
from hierface_core.files.project import Project, ViewState, load_project, new_project, save_project
from hierface_core.files.recovery import read_recovery, write_recovery
from hierface_core.sample.face import neutral_shape

N_FRAMES = 4
SIZE = (64, 48)


@pytest.fixture(scope="module")
def seed(tmp_path_factory):
    """``(folder, project document, recovery document, recovery .npz bytes, arrays)`` of a saved project."""
    base = tmp_path_factory.mktemp("fuzz-project")
    clip = base / "clip"
    clip.mkdir()
    for k in range(N_FRAMES):
        cv2.imwrite(str(clip / f"f{k:03d}.png"), np.full((SIZE[1], SIZE[0], 3), 30 * k, np.uint8))
    fixed = np.zeros(N_POINTS, bool)
    fixed[[5, 62]] = True
    shape = neutral_shape(SIZE)
    p = new_project(clip).with_frames({0: (shape, "confirmed", fixed), 3: (shape + 0.5, "automatic", None)})
    p = p.with_view(ViewState(3, (2.0, 3.0, 40.0, 30.0))).with_settings(asm_next=12)
    p = Project(p.video, p.landmarks, p.fixed, p.fps, p.image_size, p.hierarchy, base / "models" / "m", p.view,
                p.settings)
    save_project(base / "seed.hfproj", p)
    write_recovery(base / ".seed.recovery.hfproj", p, original=base / "seed.hfproj")
    doc = json.loads((base / "seed.hfproj").read_text())
    rec_doc = json.loads((base / ".seed.recovery.hfproj").read_text())
    npz = (base / rec_doc["recovery"]["arrays"]).read_bytes()
    with np.load(io.BytesIO(npz)) as z:
        arrays = {k: z[k] for k in z.files}
    assert load_project(base / "seed.hfproj").view == p.view
    assert read_recovery(base / ".seed.recovery.hfproj")[0].landmarks.states == p.landmarks.states
    return base, doc, rec_doc, npz, arrays


def _check_error(exc: HierfaceError) -> None:
    msg = str(exc)
    assert msg and "\n" not in msg, f"not a one-line message: {msg!r}"


def _check_project(project) -> None:
    """The promises of a loaded Project."""
    assert isinstance(project, Project)
    n = project.n_frames
    assert n == N_FRAMES and project.image_size == SIZE
    assert all(type(v) is int for v in project.image_size)
    assert type(project.fps) is float and math.isfinite(project.fps) and project.fps > 0
    seq = project.landmarks
    assert seq.points.shape == (n, N_POINTS, 2) and len(seq.states) == n and set(seq.states) <= set(STATES)
    labelled = np.array([s != "empty" for s in seq.states], bool)
    assert np.isfinite(seq.points[labelled]).all()
    assert project.fixed.shape == (n, N_POINTS) and project.fixed.dtype == bool
    assert not project.fixed[~seq.present].any()
    assert isinstance(project.hierarchy, Hierarchy)
    assert type(project.view.frame) is int and 0 <= project.view.frame < n
    r = project.view.rect
    assert r is None or (len(r) == 4 and all(math.isfinite(v) for v in r) and r[2] > 0 and r[3] > 0)
    assert isinstance(project.settings, dict)
    a = project.settings.get("asm_next", 1)
    assert type(a) is int and 1 <= a <= 100_000
    json.dumps(project.settings)                  # can be saved back
    assert project.model is None or project.model.is_absolute()


def _load(path, data: bytes, example_timeout) -> None:
    path.write_bytes(data)
    read_or_refuse(lambda: load_project(path), _check_error, _check_project, example_timeout)


def _recover(doc_path, example_timeout) -> None:
    def check(result) -> None:
        project, original = result
        _check_project(project)
        assert original is None or original.name

    read_or_refuse(lambda: read_recovery(doc_path), _check_error, check, example_timeout)


def _seed_bytes(doc) -> bytes:
    return json.dumps(doc, indent=1).encode()


# ----------------------------------------------------------------------- project files

@given(data=st.data())
def test_truncated_project_file(data, seed, mutations, example_timeout):
    base, doc = seed[0], seed[1]
    _load(base / "fuzz.hfproj", data.draw(mutations.truncated(_seed_bytes(doc))), example_timeout)


@given(data=st.data())
def test_byte_edited_project_file(data, seed, mutations, example_timeout):
    base, doc = seed[0], seed[1]
    _load(base / "fuzz.hfproj", data.draw(mutations.edited_bytes(_seed_bytes(doc))), example_timeout)


@given(data=st.data())
def test_value_mutated_project_file(data, seed, mutations, example_timeout):
    base, doc = seed[0], seed[1]
    text = data.draw(mutations.mutated_json(doc))
    _load(base / "fuzz.hfproj", text.encode("utf-8"), example_timeout)


# ----------------------------------------------------------------------- recovery copies

def _recovery_pair(base, name: str, doc: dict, npz: bytes):
    """Write a recovery document naming ``name``.npz and those arrays; returns the document's path."""
    doc = dict(doc, recovery=dict(doc["recovery"], arrays=f"{name}.npz"))
    path = base / f"{name}.hfproj"
    path.write_text(json.dumps(doc))
    (base / f"{name}.npz").write_bytes(npz)
    return path


@given(data=st.data())
def test_value_mutated_recovery_document(data, seed, mutations, example_timeout):
    base, _, rec_doc, npz, _ = seed
    (base / ".fuzz-doc.recovery.npz").write_bytes(npz)
    doc = dict(rec_doc, recovery=dict(rec_doc["recovery"], arrays=".fuzz-doc.recovery.npz"))
    path = base / ".fuzz-doc.recovery.hfproj"
    path.write_bytes(data.draw(mutations.mutated_json(doc)).encode("utf-8"))
    _recover(path, example_timeout)


@given(data=st.data())
def test_byte_edited_recovery_arrays(data, seed, mutations, example_timeout):
    base, _, rec_doc, npz, _ = seed
    damaged = data.draw(mutations.truncated(npz) | mutations.edited_bytes(npz, max_edits=4))
    _recover(_recovery_pair(base, ".fuzz-bytes.recovery", rec_doc, damaged), example_timeout)


_DTYPES = [np.float64, np.float32, np.float16, np.int8, np.int64, np.uint8, np.bool_, np.complex64, "<U2",
           ">f8", "V8", object]


@st.composite
def _replaced_array(draw, arrays: dict):
    """The seed's arrays with one replaced by one of another shape, dtype or content."""
    arrays = {k: v.copy() for k, v in arrays.items()}
    name = draw(st.sampled_from(sorted(arrays)))
    how = draw(st.sampled_from(["shape", "dtype", "values", "drop", "extra"]))
    if how == "drop":
        del arrays[name]
        return arrays
    if how == "extra":
        arrays["extra"] = np.zeros(draw(st.integers(0, 5)))
        return arrays
    old = arrays[name]
    shape = old.shape
    if how == "shape":
        shape = draw(st.sampled_from([(), (0,), (N_FRAMES,), (N_FRAMES + 1,) + old.shape[1:],
                                      (N_FRAMES - 1,) + old.shape[1:], (0,) + old.shape[1:],
                                      (N_FRAMES, 68, 2), (N_FRAMES, N_POINTS), (N_FRAMES, N_POINTS, 2, 1),
                                      (N_FRAMES, 2, N_POINTS), old.shape]))
    dtype = old.dtype
    if how == "dtype" or draw(st.booleans()):
        dtype = np.dtype(draw(st.sampled_from(_DTYPES)))
    fill = draw(st.sampled_from([0, 1, 2, 3, -1, 7, 255, np.nan, np.inf, 1e300]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    if dtype.kind == "O":
        arr = np.full(shape, None, dtype=object)
    elif dtype.kind in "UV":
        arr = np.zeros(shape, dtype=dtype)
    else:
        base = rng.uniform(0, 60, size=shape) if how != "values" else np.full(shape, 0.0)
        if how == "values" and base.size:
            flat = base.reshape(-1)
            idx = rng.integers(0, flat.size, size=max(1, flat.size // 50))
            flat[idx] = fill
        with np.errstate(all="ignore"):
            arr = base.astype(dtype)
            if how == "values" and name == "states":
                arr = np.full(shape, fill if np.isfinite(fill) else 0).astype(np.int64)
    arrays[name] = arr
    return arrays


@given(data=st.data())
def test_recovery_arrays_of_other_shapes_and_dtypes(data, seed, example_timeout):
    base, _, rec_doc, _, arrays = seed
    changed = data.draw(_replaced_array(arrays))
    compressed = data.draw(st.booleans())
    buf = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buf, **changed)
    note(f"arrays: {({k: (v.shape, str(v.dtype)) for k, v in changed.items()})}, compressed={compressed}")
    _recover(_recovery_pair(base, ".fuzz-arrays.recovery", rec_doc, buf.getvalue()), example_timeout)


def test_the_seed_folder_is_left_as_it_was(seed):
    """The readers never write: the seed project still loads to the same project."""
    base = seed[0]
    assert json.loads((base / "seed.hfproj").read_text()) == seed[1]
    shutil.copy(base / "seed.hfproj", base / "copy.hfproj")
    a, b = load_project(base / "copy.hfproj"), load_project(base / "seed.hfproj")
    assert a.landmarks.states == b.landmarks.states and a.view == b.view and a.settings == b.settings
    np.testing.assert_array_equal(a.fixed, b.fixed)
    np.testing.assert_array_equal(a.landmarks.points, b.landmarks.points)
