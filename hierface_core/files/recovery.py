"""The recovery copies of a project: what the editor autosaves, read back after a crash.

A recovery copy is a project document (``.NAME.recovery.hfproj``) and its arrays in a file of their own
(``.NAME.recovery.TOKEN.npz``), written so that a process killed at any moment leaves the last copy written whole
(:func:`write_recovery`); :func:`read_recovery` checks every part of it before anything is shown.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import secrets
import stat
import time
import zipfile
from pathlib import Path

import numpy as np

from hierface_core.checks import (
    describe_value,
    is_whole_number,
)
from hierface_core.files.landmarks import (
    MAX_FRAMES,
    N_POINTS,
    STATES,
    LandmarkSequence,
)
from hierface_core.files.project import (
    CONTROL_CHARS,
    MAX_RECOVERY_BYTES,
    PROJECT_SUFFIX,
    STATE_CODES,
    Project,
    ProjectFileError,
    project_document,
    project_from_document,
    read_document,
)
from hierface_core.files.store import (
    atomic_path,
    atomic_write_text,
    check_stored_members,
    read_npy_header,
)


def recovery_paths(path: str | os.PathLike) -> tuple[Path, Path]:
    """``(document, arrays)`` of the hidden recovery copy of project file ``path``.

    ``arrays`` is where copies written by earlier versions kept their arrays; a copy now
    names its own arrays file in the document (see :func:`write_recovery`).
    """
    path = Path(path)
    stem = path.stem.lstrip(".")
    return (path.with_name(f".{stem}.recovery{PROJECT_SUFFIX}"), path.with_name(f".{stem}.recovery.npz"))


def _arrays_files(doc: Path) -> list[Path]:
    """The arrays files recovery document ``doc`` may have: ``STEM.npz`` (older copies) and ``STEM.TOKEN.npz``."""
    pattern = re.compile(re.escape(doc.stem) + r"\.[0-9a-f]{16}\.npz")
    found = [doc.with_suffix(".npz")]
    try:
        found += [doc.with_name(e.name) for e in os.scandir(doc.parent) if pattern.fullmatch(e.name)]
    except OSError:
        pass
    return [p for p in found if os.path.lexists(p)]


def write_recovery(path: str | os.PathLike, project: Project, *, original: str | os.PathLike | None = None
                   ) -> None:
    """Write the recovery copy of ``project`` as ``path`` (from :func:`recovery_paths`).

    The arrays go beside the document in a new file each time (``.NAME.recovery.TOKEN.npz``,
    named in the document), written before the document; the previous arrays are deleted
    only once the new document is in place. A process killed at any moment thus leaves a
    document naming arrays of its own version: the last copy written whole.

    Parameters
    ----------
    path : path-like
        The recovery document (``.NAME.recovery.hfproj``).
    original : path-like, optional
        The project file this is a copy of (None for a project never saved).
    """
    path = Path(os.path.abspath(path))
    arrays = path.with_name(f"{path.stem}.{secrets.token_hex(8)}.npz")
    codes = np.array([STATE_CODES[s] for s in project.landmarks.states], dtype=np.int8)
    with atomic_path(arrays) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, points=project.landmarks.points, states=codes, fixed=project.fixed)
    doc = project_document(project, path, None)
    doc["recovery"] = {"arrays": arrays.name, "saved_at": time.time(),
                       "original": None if original is None else str(Path(os.path.abspath(original)))}
    try:
        atomic_write_text(path, json.dumps(doc, indent=1))
    except BaseException:
        with contextlib.suppress(OSError):
            arrays.unlink()
        raise
    for old in _arrays_files(path):
        if old != arrays:
            with contextlib.suppress(OSError):
                old.unlink()


#: The members of a recovery ``.npz``: name -> (dtype kinds accepted, dimensions after n_frames).
_RECOVERY_MEMBERS = {
    "points": ("f", (N_POINTS, 2)),
    "states": ("iu", ()),
    "fixed": ("b", (N_POINTS,)),
}


_KIND_NAMES = {"f": "floating-point numbers", "iu": "integers", "b": "booleans"}


def _open_regular(path: Path, limit: int, what: str):
    """``(file object, size)`` of a regular file of at most ``limit`` bytes, opened without blocking on a pipe."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    except FileNotFoundError:
        raise ProjectFileError(f"{what} not found: {path}") from None
    except OSError as exc:
        raise ProjectFileError(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise ProjectFileError(f"{path} is a folder; a {what} was expected")
        if not stat.S_ISREG(st.st_mode):
            raise ProjectFileError(f"{path} is not a regular file (a device, pipe or socket); a {what} was expected")
        if st.st_size > limit:
            raise ProjectFileError(f"{path} is {st.st_size / 1e6:.0f} MB; a {what} is at most {limit / 1e6:.0f} MB")
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        return os.fdopen(fd, "rb"), st.st_size
    except BaseException:
        os.close(fd)
        raise


def _zip_entry_count(fh, size: int) -> int:
    """Number of members the zip's end-of-central-directory record declares (-1: no record found)."""
    tail = min(size, 22 + 65535)
    fh.seek(size - tail)
    data = fh.read(tail)
    at = data.rfind(b"PK\x05\x06")
    if at < 0 or len(data) - at < 22:
        return -1
    return int.from_bytes(data[at + 10:at + 12], "little")


def _read_npy_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, kinds: str, dims: tuple, arrays: Path
                     ) -> np.ndarray:
    """One ``.npy`` member, its header checked against ``kinds``/``dims`` before its data is read."""
    name = info.filename[:-4]
    with zf.open(info) as fh:
        shape, fortran, dtype = read_npy_header(fh, name)
        if dtype.hasobject or dtype.kind not in kinds or dtype.itemsize > 8 or dtype.fields is not None:
            raise ValueError(f"{name} has dtype {dtype}, expected {_KIND_NAMES[kinds]}")
        if len(shape) != 1 + len(dims) or tuple(shape[1:]) != dims:
            raise ValueError(f"{name} has shape {shape}, expected (n_frames{''.join(f', {d}' for d in dims)})")
        if shape[0] > MAX_FRAMES:
            raise ValueError(f"{name} has {shape[0]} frames; at most {MAX_FRAMES}")
        nbytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
        if nbytes > info.file_size:
            raise ValueError(f"{name} declares {nbytes} bytes of data but its member holds {info.file_size}")
        data = fh.read(nbytes)
        if len(data) != nbytes:
            raise ValueError(f"{name} is truncated")
        fh.read()   # the rest of the member, so that its CRC is checked
    arr = np.frombuffer(data, dtype=dtype).reshape(shape, order="F" if fortran else "C")
    return arr.copy()


def _read_recovery_arrays(arrays: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``points (n, 82, 2) float64, state codes (n,) int64, fixed (n, 82) bool`` of a recovery ``.npz``.

    Every member's declared size is checked against the file's before it is read: a
    compressed member (``np.savez`` writes stored ones), or one declaring more bytes than
    the file has, is refused, so a zip bomb is never inflated.

    Raises
    ------
    ProjectFileError
        Naming ``arrays``: missing, not a regular file, too large, not a zip, or members of the
        wrong kind, dtype or shape.
    """
    fh, size = _open_regular(arrays, MAX_RECOVERY_BYTES, "recovery copy")
    bad = f"the recovery copy {arrays} is damaged"
    with fh:
        try:
            entries = _zip_entry_count(fh, size)
            if entries < 0 or entries > 16:
                raise ProjectFileError(f"{bad} (not a .npz archive of hierface's 3 arrays); it cannot be used")
            fh.seek(0)
            with zipfile.ZipFile(fh) as zf:
                try:
                    infos = check_stored_members(zf, size)
                except ValueError as exc:
                    raise ProjectFileError(f"{bad} ({exc}); it cannot be used") from None
                out = {}
                for name, (kinds, dims) in _RECOVERY_MEMBERS.items():
                    info = infos.get(f"{name}.npy")
                    if info is None:
                        raise ProjectFileError(f"{bad} (it has no {name} array); it cannot be used")
                    out[name] = _read_npy_member(zf, info, kinds, dims, arrays)
        except ProjectFileError:
            raise
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, zipfile.LargeZipFile, KeyError,
                OverflowError, SyntaxError, NotImplementedError) as exc:
            raise ProjectFileError(f"{bad} ({str(exc)[:200]}); it cannot be used".replace("\n", " ")) from None
    points, codes, fixed = out["points"], out["states"], out["fixed"]
    if not (points.shape[0] == codes.shape[0] == fixed.shape[0]):
        raise ProjectFileError(f"{bad} (points, states and fixed have {points.shape[0]}, {codes.shape[0]} and "
                               f"{fixed.shape[0]} frames); it cannot be used")
    if codes.size and (codes.min() < 0 or codes.max() >= len(STATES)):
        raise ProjectFileError(f"{bad} (bad frame states: codes must be 0-{len(STATES) - 1}); it cannot be used")
    points = points.astype(np.float64)
    labelled = codes != STATE_CODES["empty"]
    broken = labelled & ~np.isfinite(points).all(axis=(1, 2))
    if broken.any():
        raise ProjectFileError(f"{bad} (frame {int(np.flatnonzero(broken)[0])} is labelled but has NaN or infinite "
                               "points); it cannot be used")
    return points, codes.astype(np.int64), fixed.astype(bool)


def read_recovery(path: str | os.PathLike) -> tuple[Project, Path | None]:
    """Read a recovery copy; returns ``(project, original project file or None)``.

    Raises
    ------
    ProjectFileError
        The document or its arrays (``recovery.arrays``, a file name beside the document)
        are unreadable or damaged; see :func:`_read_recovery_arrays`.
    InputFileError, VideoError
        The video is missing or undecodable.
    """
    path = Path(os.path.abspath(path))
    doc = read_document(path)
    rec = doc.get("recovery")
    if rec is None:
        rec = {}
    if not isinstance(rec, dict):
        raise ProjectFileError(f"{path}: recovery must be an object, got {describe_value(rec)}")
    name = rec.get("arrays", path.with_suffix(".npz").name)
    if not isinstance(name, str) or not name or name in (".", "..") or len(name) > 255 \
            or any(c in name for c in "/\\\x00"):
        raise ProjectFileError(f"{path}: recovery.arrays must be a file name beside the document, "
                               f"got {describe_value(name)}")
    original = rec.get("original")
    if original is not None and (not isinstance(original, str) or not original or CONTROL_CHARS.search(original)):
        raise ProjectFileError(f"{path}: recovery.original must be a path (a string) or null, "
                               f"got {describe_value(original)}")
    arrays = path.with_name(name)
    points, codes, fixed = _read_recovery_arrays(arrays)
    n_frames = doc.get("n_frames")
    if is_whole_number(n_frames) and points.shape[0] != n_frames:
        raise ProjectFileError(f"the recovery copy {arrays} has {points.shape[0]} frames but its document {path.name} "
                               f"has {n_frames}; it cannot be used")
    seq = LandmarkSequence(points, tuple(STATES[int(c)] for c in codes))
    return project_from_document(doc, path, seq, fixed, None), (Path(original) if original else None)


def find_recovery(path: str | os.PathLike) -> Path | None:
    """The recovery document of project file ``path`` if there is one newer than the project file."""
    doc = recovery_paths(path)[0]
    if not (doc.exists() and _arrays_files(doc)):
        return None
    path = Path(path)
    if path.exists() and path.stat().st_mtime_ns > doc.stat().st_mtime_ns:
        return None
    return doc


def remove_recovery(path: str | os.PathLike) -> None:
    """Delete a recovery document (``.NAME.recovery.hfproj``) and its arrays, if present."""
    path = Path(path)
    for p in [*_arrays_files(path), path]:
        with contextlib.suppress(FileNotFoundError):
            p.unlink()
