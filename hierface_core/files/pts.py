""".pts landmark files: one shape per file, a folder of them per video, and iBUG 68-point markup.

The ``.pts`` format (``version: 1``, ``n_points: N``, ``{ x y ... }``) is the one of the
iBUG / 300-W annotations and of Cootes' am_tools. hierface reads:

- one file as an ``(n, 2)`` array (:func:`read_pts`), or as an 82-point shape, 68-point
  iBUG markup mapped onto the template (:func:`read_shape_pts`, :data:`IBUG68_TO_82`);
- a folder of 82-point files in name order as a sequence (:func:`read_pts_folder`), or
  files numbered by frame as the landmarks of a video (:func:`read_pts_per_frame`);

and writes one file per labelled frame (:func:`write_pts_per_frame`). :func:`read_landmarks` reads a
video's landmarks in either of hierface's two forms: this folder of ``.pts`` files or landmark JSON. Every read
is bounded (:data:`MAX_PTS_BYTES`) and a failure is one :class:`~hierface_core.errors.LandmarkError`
line naming the file.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np

from hierface_core.checks import describe_value, is_whole_number
from hierface_core.errors import LandmarkError
from hierface_core.files.landmarks import (
    MAX_FRAMES,
    N_POINTS,
    LandmarkSequence,
    check_points_array,
    read_landmarks_json,
)
from hierface_core.files.store import atomic_write_text, read_bytes_bounded

#: Largest ``.pts`` file read (an 82-point file is about 2 kB).
MAX_PTS_BYTES = 1024 * 1024


# --------------------------------------------------------------------------- one file and a folder

def read_pts(path: str | os.PathLike) -> np.ndarray:
    """Read one ``.pts`` file (``version: 1``, ``n_points: N``, ``{ x y ... }``).

    Returns
    -------
    ndarray, shape (n, 2)
        Finite float64 x, y pairs in the file's order.

    Raises
    ------
    LandmarkError
        One line naming the file: missing, not a regular file (devices and pipes are refused
        without being opened), larger than :data:`MAX_PTS_BYTES`, not UTF-8, no ``{ }`` body,
        an ``n_points`` that is not a whole number or not the count of points, an odd number
        of coordinates, or a coordinate that is not a finite number.
    """
    path = Path(path)
    data = read_bytes_bounded(path, MAX_PTS_BYTES, LandmarkError, ".pts file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise LandmarkError(f"{path} is not a .pts file: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    open_at, close_at = text.find("{"), text.find("}")
    if open_at < 0 or close_at < open_at:
        raise LandmarkError(f"{path} is not a .pts file: it has no {{ ... }} block of coordinates")
    n = None
    for line in text[:open_at].splitlines():
        key, sep, value = line.partition(":")
        if key.strip().lower() == "n_points":
            value = value.strip()
            if not sep or not value.isascii() or not value.isdigit() or len(value) > 9:
                raise LandmarkError(f"{path} is not a .pts file: n_points must be a whole number, got "
                                    f"{describe_value(value)}")
            n = int(value)
    values = text[open_at + 1: close_at].split()
    if len(values) % 2:
        raise LandmarkError(f"{path} holds an odd number of coordinates ({len(values)}); each point is 'x y'")
    coords = []
    for v in values:
        try:
            c = float(v)
        except ValueError:
            raise LandmarkError(f"{path}: coordinate {v[:40]!r} is not a number") from None
        if not math.isfinite(c):
            raise LandmarkError(f"{path}: coordinate {v[:40]!r} is not a finite number")
        coords.append(c)
    arr = np.array(coords, dtype=np.float64).reshape(-1, 2)
    if n is not None and arr.shape[0] != n:
        raise LandmarkError(f"{path} says n_points: {n} but holds {arr.shape[0]} points")
    return arr


def pts_text(points: np.ndarray) -> str:
    lines = ["version: 1", f"n_points:  {len(points)}", "{"]
    lines += [f"{x:.3f} {y:.3f}" for x, y in points]
    lines.append("}")
    return "\n".join(lines) + "\n"


def write_pts(path: str | os.PathLike, points: np.ndarray) -> None:
    atomic_write_text(path, pts_text(np.asarray(points)))


def read_pts_folder(folder: str | os.PathLike) -> LandmarkSequence:
    """Read a folder of 82-point ``.pts`` files, one per frame, in name order.

    Returns
    -------
    LandmarkSequence
        ``points`` of shape ``(n_files, 82, 2)``, every frame ``"confirmed"``.

    Raises
    ------
    LandmarkError
        No ``.pts`` files, an unreadable file, or a file of another number of points (named).
    """
    folder = Path(folder)
    files = pts_files(folder)
    pts = np.stack([check_points_array(read_pts(f), str(f)) for f in files])
    return LandmarkSequence(pts, ("confirmed",) * len(files), provenance=f".pts folder {folder.name}")


def pts_files(folder: str | os.PathLike) -> list[Path]:
    """The ``*.pts`` files of ``folder`` in name order (at most :data:`MAX_FRAMES`).

    Raises
    ------
    LandmarkError
        ``folder`` is not a readable folder, holds no ``.pts`` files, or more than :data:`MAX_FRAMES`.
    """
    folder = Path(folder)
    try:
        files = sorted(folder.glob("*.pts"))
    except OSError as exc:
        raise LandmarkError(f"cannot read the folder {folder}: {exc.strerror or exc}") from None
    if not files:
        raise LandmarkError(f"no .pts files in {folder}")
    if len(files) > MAX_FRAMES:
        raise LandmarkError(f"{folder} has {len(files)} .pts files; hierface reads at most {MAX_FRAMES} frames")
    return files


# --------------------------------------------------------------------------- iBUG 68 -> 82

def _build_ibug_table() -> tuple[tuple[tuple[tuple[int, float], ...], ...], tuple[int, ...]]:
    """Rows of ``(ibug index, weight)`` for each of the 82 points, and the estimated points."""
    rows: list[tuple[tuple[int, float], ...]] = [()] * N_POINTS
    estimated: list[int] = []

    def one(dst, src):
        rows[dst] = ((src, 1.0),)

    for i in range(17):                      # jaw, image left to right, one to one
        one(i, i)
    # brows: the 68 markup has the upper contour only (5 points, left to right)
    for start, src in ((17, 17), (27, 22)):
        for i in range(5):
            one(start + i, src + i)
        estimated.extend(range(start + 5, start + 10))   # lower contour: see _brow_lower
    # eyes: corner, 2 upper lid, corner, 2 lower lid -> corner, 3 upper, corner, 3 lower
    for start, src in ((37, 36), (45, 42)):
        c0, u1, u2, c1, l1, l2 = range(src, src + 6)
        rows[start + 0] = ((c0, 1.0),)
        rows[start + 1] = ((c0, 0.25), (u1, 0.75))
        rows[start + 2] = ((u1, 0.5), (u2, 0.5))
        rows[start + 3] = ((u2, 0.75), (c1, 0.25))
        rows[start + 4] = ((c1, 1.0),)
        rows[start + 5] = ((c1, 0.25), (l1, 0.75))
        rows[start + 6] = ((l1, 0.5), (l2, 0.5))
        rows[start + 7] = ((l2, 0.75), (c0, 0.25))
    for i in range(9):                       # nose: bridge 27-30 to the tip, base 31-35 left to right
        one(53 + i, 27 + i)
    for i in range(12):                      # outer lip, clockwise from the image-left corner
        one(62 + i, 48 + i)
    for i in range(8):                       # inner lip, clockwise from the image-left corner
        one(74 + i, 60 + i)
    return tuple(rows), tuple(estimated)


#: For each of the 82 template points, ``((ibug_index, weight), ...)`` (0-based iBUG indices);
#: the brows' lower contours (22-26, 32-36) have no row: they are estimated (see :func:`ibug68_to_82`).
IBUG68_TO_82, IBUG68_ESTIMATED = _build_ibug_table()

#: Brow thickness as a fraction of the brow's length, and its taper at the two ends.
BROW_THICKNESS = 0.16
_BROW_TAPER = np.array([0.45, 0.85, 1.0, 0.85, 0.45])


def ibug68_to_82(points68: np.ndarray) -> np.ndarray:
    """An 82-point starting shape from a 68-point iBUG (300-W) markup.

    Parameters
    ----------
    points68 : ndarray, shape (68, 2)
        x, y in pixels, in the iBUG order (jaw 0-16, brows 17-26, nose 27-35, eyes 36-47,
        outer lip 48-59, inner lip 60-67).

    Returns
    -------
    ndarray, shape (82, 2)
        Jaw, nose and lips map one to one; the eyelids' extra points are interpolated
        between the iBUG lid points and corners; each brow's upper contour is the iBUG
        brow and its lower contour is estimated: the upper points, in reverse order, moved
        towards the eye by :data:`BROW_THICKNESS` times the brow's length (less at the ends).
        A starting shape to correct, not a measurement.

    Raises
    ------
    LandmarkError
        If ``points68`` is not ``(68, 2)`` finite numbers.
    """
    p = np.asarray(points68, dtype=np.float64)
    if p.shape != (68, 2) or not np.isfinite(p).all():
        raise LandmarkError(
            f"a 68-point iBUG markup has 68 finite (x, y) points; got an array of shape {p.shape}")
    out = np.full((N_POINTS, 2), np.nan)
    for i, row in enumerate(IBUG68_TO_82):
        if row:
            out[i] = sum(w * p[j] for j, w in row)
    eye_centre = 0.5 * (p[36:42].mean(0) + p[42:48].mean(0))
    for start in (17, 27):
        upper = out[start:start + 5]
        along = upper[-1] - upper[0]
        length = float(np.linalg.norm(along))
        normal = np.array([-along[1], along[0]]) / max(length, 1e-9)
        if np.dot(eye_centre - upper.mean(0), normal) < 0:
            normal = -normal                 # towards the eyes (down in an upright face)
        lower = upper[::-1] + (BROW_THICKNESS * length * _BROW_TAPER[::-1])[:, None] * normal
        out[start + 5:start + 10] = lower
    return out


def read_shape_pts(path: str | os.PathLike) -> np.ndarray:
    """One ``.pts`` file as an 82-point shape: 82 points as they are, 68 through :func:`ibug68_to_82`.

    Raises
    ------
    LandmarkError
        Unreadable, or another number of points.
    """
    pts = read_pts(path)
    if pts.shape == (N_POINTS, 2):
        if not np.isfinite(pts).all():
            raise LandmarkError(f"{path} has NaN or infinite coordinates")
        return pts
    if pts.shape == (68, 2):
        return ibug68_to_82(pts)
    raise LandmarkError(
        f"{path} has {len(pts)} points; hierface reads {N_POINTS}-point files and 68-point iBUG files "
        "(converted through the documented correspondence)")


# --------------------------------------------------------------------------- .pts per frame

_FRAME_NUMBER = re.compile(r"([0-9]+)$")


def write_pts_per_frame(folder: str | os.PathLike, landmarks: LandmarkSequence, *, stem: str = "frame") -> int:
    """Write one ``STEM_NNNNNN.pts`` file (82 points) per labelled frame into ``folder``.

    The number in the name is the frame index, so frames without landmarks are simply
    absent. Returns the number of files written.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    digits = max(6, len(str(landmarks.n_frames - 1)))
    n = 0
    for k in np.flatnonzero(landmarks.present):
        write_pts(folder / f"{stem}_{int(k):0{digits}d}.pts", landmarks.points[k])
        n += 1
    return n


def read_pts_per_frame(folder: str | os.PathLike, n_frames: int) -> LandmarkSequence:
    """Read a folder of 82-point ``.pts`` files as the landmarks of a video of ``n_frames`` frames.

    Files whose names end in a number (``anything_000012.pts``) go to that frame, the other
    frames are empty; otherwise the files are taken one per frame in name order (as
    :func:`read_pts_folder` does). Frames read are ``"confirmed"``.

    Returns
    -------
    LandmarkSequence
        ``points`` of shape ``(n_frames, 82, 2)``.

    Raises
    ------
    LandmarkError
        No files, an unreadable file (see :func:`read_pts`), another
        number of points, numbers beyond the video, or a file count that does not match the video.
    """
    folder = Path(folder)
    if not is_whole_number(n_frames) or not 1 <= n_frames <= MAX_FRAMES:
        raise LandmarkError(f"n_frames must be a whole number from 1 to {MAX_FRAMES}, got {describe_value(n_frames)}")
    files = pts_files(folder)
    numbers = [_FRAME_NUMBER.search(f.stem) for f in files]
    if all(numbers):
        idx = [int(m.group(1)) for m in numbers]
        if len(set(idx)) == len(idx):
            if max(idx) >= n_frames:
                raise LandmarkError(
                    f"{folder} has a .pts file for frame {max(idx)}, but the video has frames 0-{n_frames - 1}")
            pts = np.full((n_frames, N_POINTS, 2), np.nan)
            states = ["empty"] * n_frames
            for k, f in zip(idx, files):
                arr = read_pts(f)
                if arr.shape != (N_POINTS, 2):
                    raise LandmarkError(
                        f"{f} has {len(arr)} points; the template has {N_POINTS} (for a 68-point iBUG "
                        "file use Import Shape onto This Frame, which converts it)")
                pts[k] = check_points_array(arr, str(f))
                states[k] = "confirmed"
            return LandmarkSequence(pts, tuple(states), provenance=f".pts folder {folder.name}")
    seq = read_pts_folder(folder)
    if seq.n_frames != n_frames:
        raise LandmarkError(
            f"{folder} has {seq.n_frames} .pts files but the video has {n_frames} frames; name the files "
            "with their frame numbers (NAME_000012.pts) to label only some frames")
    return seq


def read_landmarks(path: str | os.PathLike) -> LandmarkSequence:
    """Read landmarks from a JSON file or a folder of ``.pts`` files.

    Raises
    ------
    LandmarkError
        See :func:`read_landmarks_json` and :func:`read_pts_folder`.
    """
    path = Path(path)
    if path.is_dir():
        return read_pts_folder(path)
    return read_landmarks_json(path)
