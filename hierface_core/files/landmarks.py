"""The 82-point landmark template, its groups, and landmark file readers/writers.

The template's order is that of the project's landmark scheme (jaw 17, brow_left 10,
brow_right 10, eye_left 8, eye_right 8, nose 9, lip_outer 12, lip_inner 8), so that
reference files in that scheme load as they are.

Points are ``(n_points, 2)`` float64 arrays, x then y, in pixels, origin at the
top-left pixel's corner, y down. A sequence of shapes is ``(n_frames, n_points, 2)``;
a frame without landmarks is all-NaN.

Landmark JSON (version 1)::

    {"version": 1, "scheme": "landmarks82.json", "video": "clip.mp4", "fps": 25,
     "image_size": [W, H], "n_frames": N, "missing_frames": 0, "provenance": "...",
     "frames": [{"frame": 0, "points": [[x, y], ...], "state": "confirmed"}, ...]}

``"points": null`` marks a frame without a face; ``"state"`` is ``"confirmed"``
(placed or checked by a person, the default) or ``"automatic"`` (placed by a model).

Reading is strict and bounded: a file is at most :data:`~hierface_core.files.store.MAX_JSON_BYTES`,
devices and pipes are refused without being opened, ``version`` and ``n_frames`` are
whole numbers (``n_frames`` at most :data:`MAX_FRAMES`), every entry of ``frames`` is an
object (or, in older files, a bare list of points) whose ``"frame"`` is a whole number in
``[0, n_frames)`` given once, ``points`` is null or 82 ``[x, y]`` pairs of finite
numbers, ``fps`` is null or a finite number above 0 and ``image_size`` is null or two
whole numbers of pixels in ``[1, MAX_IMAGE_SIDE]``. Anything else is a one-line
:class:`~hierface_core.errors.LandmarkError` naming the file and what is wrong.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import numpy as np

from hierface_core import __version__
from hierface_core.checks import check_fps, describe_items, describe_value, is_real_number, is_whole_number
from hierface_core.errors import LandmarkError
from hierface_core.files.outputs import sealed_json
from hierface_core.files.store import MAX_JSON_BYTES, atomic_write_text, parse_json_bounded, read_bytes_bounded

N_POINTS = 82
SCHEME_NAME = "landmarks82.json"
FORMAT_VERSION = 1

#: Most frames a landmark file (or a project) may have: 4 hours at 25 fps. The points of
#: that many frames take 470 MB; a larger ``n_frames`` is refused, not allocated.
MAX_FRAMES = 360_000

#: Largest image width or height, in pixels, a landmark file or project may declare.
MAX_IMAGE_SIDE = 65_536


#: (name, start, count, closed) for each group, in template order.
GROUP_TABLE: tuple[tuple[str, int, int, bool], ...] = (
    ("jaw", 0, 17, False),
    ("brow_left", 17, 10, True),
    ("brow_right", 27, 10, True),
    ("eye_left", 37, 8, True),
    ("eye_right", 45, 8, True),
    ("nose", 53, 9, False),
    ("lip_outer", 62, 12, True),
    ("lip_inner", 74, 8, True),
)

#: RGB colours used to draw each group (GUI and docs figures).
GROUP_COLOURS: dict[str, tuple[int, int, int]] = {
    "jaw": (230, 159, 0),
    "brow_left": (86, 180, 233),
    "brow_right": (86, 180, 233),
    "eye_left": (0, 158, 115),
    "eye_right": (0, 158, 115),
    "nose": (240, 228, 66),
    "lip_outer": (213, 94, 0),
    "lip_inner": (204, 121, 167),
}

STATES = ("empty", "automatic", "confirmed")


@dataclass(frozen=True)
class Group:
    """A named run of consecutive template points."""

    name: str
    start: int
    count: int
    closed: bool

    @property
    def indices(self) -> np.ndarray:
        """``(count,)`` int array of the group's point indices."""
        return np.arange(self.start, self.start + self.count)

    def edges(self) -> list[tuple[int, int]]:
        """Contour line segments between consecutive points (closing the loop if closed)."""
        idx = list(range(self.start, self.start + self.count))
        pairs = list(zip(idx[:-1], idx[1:]))
        if self.closed:
            pairs.append((idx[-1], idx[0]))
        return pairs


GROUPS: dict[str, Group] = {g[0]: Group(*g) for g in GROUP_TABLE}

#: Metric index sets (see METRICS.md).
LIP_POINTS = np.arange(62, 82)
EYE_LEFT = GROUPS["eye_left"].indices
EYE_RIGHT = GROUPS["eye_right"].indices
INNER_LIP_TOP = 76
INNER_LIP_BOTTOM = 80


def group_indices(names: Iterable[str]) -> np.ndarray:
    """Sorted ``(n,)`` point indices of the named groups.

    Raises
    ------
    LandmarkError
        If a name is not a group of the template.
    """
    out: list[int] = []
    for name in names:
        if name not in GROUPS:
            raise LandmarkError(
                f"unknown landmark group {name!r}; the template has: {', '.join(GROUPS)}"
            )
        out.extend(GROUPS[name].indices.tolist())
    return np.array(sorted(set(out)), dtype=np.int64)


def all_edges() -> list[tuple[int, int]]:
    """Every contour segment of the template."""
    return [e for g in GROUPS.values() for e in g.edges()]


def point_group(index: int) -> str:
    """Name of the group that point ``index`` belongs to."""
    for g in GROUPS.values():
        if g.start <= index < g.start + g.count:
            return g.name
    raise IndexError(index)


def interocular_distance(shapes: np.ndarray) -> np.ndarray:
    """Distance between the eye centroids (METRICS.md IOD) of ``(..., 82, 2)`` shapes, shape ``(...)``."""
    shapes = np.asarray(shapes, dtype=np.float64)
    d = shapes[..., EYE_LEFT, :].mean(-2) - shapes[..., EYE_RIGHT, :].mean(-2)
    return np.sqrt((d**2).sum(-1))


def mouth_opening(shapes: np.ndarray) -> np.ndarray:
    """Inner-lip opening (points 76 to 80) of ``(..., 82, 2)`` shapes, shape ``(...)``."""
    d = shapes[..., INNER_LIP_TOP, :] - shapes[..., INNER_LIP_BOTTOM, :]
    return np.sqrt((d**2).sum(-1))


@dataclass(frozen=True)
class LandmarkSequence:
    """Landmarks of every frame of one video.

    Attributes
    ----------
    points : ndarray, shape (n_frames, 82, 2)
        Pixel coordinates; all-NaN rows mark frames without landmarks.
    states : tuple of str, length n_frames
        ``"empty"``, ``"automatic"`` or ``"confirmed"``.
    image_size : (width, height) or None
    fps : float or None
    video : str or None
        Name of the video the landmarks belong to.
    provenance : str
    """

    points: np.ndarray
    states: tuple[str, ...]
    image_size: tuple[int, int] | None = None
    fps: float | None = None
    video: str | None = None
    provenance: str = ""
    extra: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=np.float64)
        if pts.ndim != 3 or pts.shape[1:] != (N_POINTS, 2):
            raise LandmarkError(
                f"landmarks must have {N_POINTS} points of (x, y) per frame, got array of shape {pts.shape}"
            )
        if len(self.states) != pts.shape[0]:
            raise LandmarkError("one state per frame is needed")
        for k, s in enumerate(self.states):
            if not isinstance(s, str) or s not in STATES:
                raise LandmarkError(f"frame {k}: state must be one of {', '.join(STATES)}, got {describe_value(s)}")
        pts.setflags(write=False)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "states", tuple(self.states))
        if self.fps is not None:
            object.__setattr__(self, "fps", check_fps("the landmarks' fps", self.fps, error=LandmarkError))
        if self.image_size is not None:
            object.__setattr__(self, "image_size", check_image_size(self.image_size, "the landmarks' image_size"))

    @property
    def n_frames(self) -> int:
        return int(self.points.shape[0])

    @property
    def present(self) -> np.ndarray:
        """``(n_frames,)`` bool: frames that carry landmarks."""
        return np.isfinite(self.points).all(axis=(1, 2))

    @property
    def n_missing(self) -> int:
        return int((~self.present).sum())

    def with_frame(self, index: int, points: np.ndarray | None, state: str) -> "LandmarkSequence":
        """A copy with frame ``index`` replaced (``points=None`` empties it)."""
        if state not in STATES:
            raise ValueError(f"state must be one of {STATES}")
        new = self.points.copy()
        if points is None:
            new[index] = np.nan
            state = "empty"
        else:
            new[index] = np.asarray(points, dtype=np.float64).reshape(N_POINTS, 2)
        states = list(self.states)
        states[index] = state
        return LandmarkSequence(new, tuple(states), self.image_size, self.fps, self.video,
                                self.provenance, dict(self.extra))

    @classmethod
    def empty(cls, n_frames: int, *, image_size=None, fps=None, video=None) -> "LandmarkSequence":
        return cls(np.full((n_frames, N_POINTS, 2), np.nan), ("empty",) * n_frames,
                   image_size, fps, video)

    def validate_for_video(self, n_frames: int, image_size: tuple[int, int] | None) -> None:
        """Check frame count, finiteness of present frames and that points lie in the image.

        Raises
        ------
        LandmarkError
        """
        if self.n_frames != n_frames:
            raise LandmarkError(
                f"the landmark file has {self.n_frames} frames but the video has {n_frames}: they do not belong "
                "together (another video, a cut of it, or a damaged copy); use the landmark file made for this video"
            )
        if image_size is not None:
            w, h = image_size
            pts = self.points[self.present]
            if pts.size:
                bad = (pts[..., 0] < -0.5) | (pts[..., 0] > w + 0.5) | (pts[..., 1] < -0.5) | (pts[..., 1] > h + 0.5)
                if bad.any():
                    f = int(np.flatnonzero(self.present)[np.flatnonzero(bad.any(1))[0]])
                    raise LandmarkError(
                        f"frame {f} has landmarks outside the {w}x{h} image; "
                        "the landmarks belong to another video or were scaled differently"
                    )


# --------------------------------------------------------------------------- checking JSON values

def check_image_size(value, what: str = "image_size") -> tuple[int, int]:
    """``value`` as ``(width, height)``, or LandmarkError: two whole numbers in ``[1, MAX_IMAGE_SIDE]``."""
    ok = (isinstance(value, (list, tuple)) and len(value) == 2
          and all(is_whole_number(v) and 1 <= v <= MAX_IMAGE_SIDE for v in value))
    if not ok:
        raise LandmarkError(f"{what} must be [width, height] in whole pixels above 0 (at most {MAX_IMAGE_SIDE}), "
                            f"got {describe_items(value)}")
    return int(value[0]), int(value[1])


def _points_message(raw, frame_no: int, n_points: int) -> str | None:
    """What is wrong with ``raw`` as the points of one frame (None: nothing)."""
    if not isinstance(raw, list):
        return f"frame {frame_no}: points must be a list of {n_points} [x, y] pairs or null, got {describe_value(raw)}"
    if len(raw) != n_points:
        return (f"frame {frame_no} has {len(raw)} points; the template has {n_points}. This file was made for "
                "another landmark scheme (for 68-point iBUG files use the import with its correspondence)")
    for j, p in enumerate(raw):
        if not isinstance(p, list):
            return f"frame {frame_no}: point {j} is {describe_value(p)}; each point is [x, y]"
        if len(p) != 2:
            return f"frame {frame_no}: point {j} has {len(p)} coordinates; each point is [x, y]"
        for c in p:
            if not is_real_number(c):
                return f"frame {frame_no}: point {j} has a coordinate that is not a number ({describe_value(c)})"
    return None


_NUMBER_TYPES = (int, float)


def _parse_points(raw, frame_no: int, n_points: int = N_POINTS) -> np.ndarray:
    """``(n_points, 2)`` finite float64 points of one frame from its JSON value.

    Raises
    ------
    LandmarkError
        Not a list of ``n_points`` ``[x, y]`` pairs of numbers (bools and strings are not
        numbers), or a coordinate that is NaN, infinite or too large for a float.
    """
    # the common case checked in one pass; any doubt goes to the exact diagnosis
    if not (type(raw) is list and len(raw) == n_points and all(
            type(p) is list and len(p) == 2 and type(p[0]) in _NUMBER_TYPES and type(p[1]) in _NUMBER_TYPES
            for p in raw)):
        raise LandmarkError(_points_message(raw, frame_no, n_points) or f"frame {frame_no}: points are not valid")
    try:
        arr = np.array(raw, dtype=np.float64)
    except OverflowError:
        arr = np.full((n_points, 2), np.inf)
    if not np.isfinite(arr).all():
        raise LandmarkError(
            f"frame {frame_no} has NaN or infinite coordinates; mark a frame without a face with "
            '"points": null instead'
        )
    return arr


def check_points_array(arr: np.ndarray, where: str) -> np.ndarray:
    """``arr`` if it is ``(82, 2)`` finite points; LandmarkError starting with ``where`` otherwise."""
    if arr.shape != (N_POINTS, 2):
        raise LandmarkError(
            f"{where} has {arr.shape[0] if arr.ndim else 0} points; the template has {N_POINTS}. This file was "
            "made for another landmark scheme (for 68-point iBUG files use the import with its correspondence)")
    if not np.isfinite(arr).all():
        raise LandmarkError(f"{where} has NaN or infinite coordinates")
    return arr


def _optional_string(doc: dict, key: str, what: str) -> str | None:
    value = doc.get(key)
    if value is not None and not isinstance(value, str):
        raise LandmarkError(f"{key} must be {what} or null, got {describe_value(value)}")
    return value


def _whole(value, name: str) -> int:
    if not is_whole_number(value):
        raise LandmarkError(f"{name} must be a whole number, got {describe_value(value)}")
    return int(value)


def _frame_index(entry, position: int) -> int:
    """The frame number an entry of ``frames`` gives (its position when it gives none)."""
    if isinstance(entry, dict) and "frame" in entry:
        return _whole(entry["frame"], f"frames[{position}]: frame")
    return position


_STATE_MESSAGE = 'frame {}: state must be "confirmed" or "automatic", got {}'


def sequence_from_document(doc, *, max_frames: int = MAX_FRAMES) -> LandmarkSequence:
    """The landmarks a parsed landmark JSON document (version 1) holds, checked strictly.

    Parameters
    ----------
    doc : object
        What ``json.loads`` returned for the file.
    max_frames : int
        Most frames accepted (``n_frames`` and the length of ``frames``).

    Returns
    -------
    LandmarkSequence
        ``points`` of shape ``(n_frames, 82, 2)``.

    Raises
    ------
    LandmarkError
        One line saying what is wrong (the caller adds the file's name).
    """
    if not isinstance(doc, dict):
        raise LandmarkError(f"the document is {describe_value(doc)}, not an object with a 'frames' list; "
                            "it is not a hierface landmark file")
    if "frames" not in doc:
        raise LandmarkError("it has no 'frames' list; it is not a hierface landmark file")
    version = _whole(doc.get("version", 1), "version")
    if version < 1:
        raise LandmarkError(f"version {version} is not a landmark format version (1 to {FORMAT_VERSION})")
    if version > FORMAT_VERSION:
        raise LandmarkError(f"it is landmark format version {version}; this hierface reads up to "
                            f"{FORMAT_VERSION}. Update hierface to read it")
    frames = doc["frames"]
    if not isinstance(frames, list):
        raise LandmarkError(f"'frames' must be a list, got {describe_value(frames)}")
    if len(frames) > max_frames:
        raise LandmarkError(f"it has {len(frames)} frame entries; hierface reads at most {max_frames} frames")
    if "n_frames" in doc:
        n = _whole(doc["n_frames"], "n_frames")
        if n < 0:
            raise LandmarkError(f"n_frames must be 0 or more, got {n}")
        if n > max_frames:
            raise LandmarkError(f"n_frames is {describe_value(n)}; hierface reads at most {max_frames} frames "
                                "(4 hours at 25 fps): split the video")
        if len(frames) > n:
            raise LandmarkError(f"it has {len(frames)} frame entries but n_frames is {n}")
    else:
        n = None
    indices = []
    for i, fr in enumerate(frames):
        if not isinstance(fr, (dict, list)):
            raise LandmarkError(f"frames[{i}] is {describe_value(fr)}; each entry is "
                                '{"frame": k, "points": [[x, y], ...] or null}')
        indices.append(_frame_index(fr, i))
    if n is None:   # an older file without n_frames: as long as its highest frame
        n = max([len(frames)] + [k + 1 for k in indices])
        if n > max_frames:
            raise LandmarkError(f"it has a frame {n - 1}; hierface reads at most {max_frames} frames")
    seen: dict[int, int] = {}
    for i, k in enumerate(indices):
        if not 0 <= k < n:
            raise LandmarkError(f"frames[{i}]: frame {describe_value(k)} is outside 0-{n - 1} "
                                f"(n_frames is {n})" if n else f"frames[{i}]: frame {k} given but n_frames is 0")
        if k in seen:
            raise LandmarkError(f"frames[{seen[k]}] and frames[{i}] are both frame {k}; keep one of them")
        seen[k] = i
    pts = np.full((n, N_POINTS, 2), np.nan)
    states = ["empty"] * n
    for fr, k in zip(frames, indices):
        raw = fr.get("points") if isinstance(fr, dict) else fr
        state = fr.get("state", "confirmed") if isinstance(fr, dict) else "confirmed"
        if raw is None:
            if not isinstance(state, str) or state not in ("automatic", "confirmed", "empty"):
                raise LandmarkError(_STATE_MESSAGE.format(k, describe_value(state)))
            continue
        if not isinstance(state, str) or state not in ("automatic", "confirmed"):
            raise LandmarkError(_STATE_MESSAGE.format(k, describe_value(state)))
        pts[k] = _parse_points(raw, k)
        states[k] = state
    size = doc.get("image_size")
    fps = doc.get("fps")
    video = _optional_string(doc, "video", "a file name (a string)")
    provenance = _optional_string(doc, "provenance", "a string")
    return LandmarkSequence(
        pts, tuple(states),
        image_size=None if size is None else check_image_size(size),
        fps=None if fps is None else check_fps("fps", fps, error=LandmarkError),
        video=video,
        provenance=provenance or "",
    )


def read_landmarks_json(path: str | os.PathLike) -> LandmarkSequence:
    """Read a landmark JSON file (version 1).

    The file is read through :func:`~hierface_core.files.store.read_bytes_bounded` (at most
    :data:`~hierface_core.files.store.MAX_JSON_BYTES`; devices, pipes and folders are refused
    without being opened) and checked by :func:`sequence_from_document`.

    Returns
    -------
    LandmarkSequence
        ``points`` of shape ``(n_frames, 82, 2)``, all-NaN for frames without landmarks.

    Raises
    ------
    LandmarkError
        One line naming the file: missing, not a regular file, too large, not UTF-8 JSON,
        or a document that is not a valid landmark file (see the module docstring).
    """
    path = Path(path)
    data = read_bytes_bounded(path, MAX_JSON_BYTES, LandmarkError, "landmark file")
    doc = parse_json_bounded(data, path, LandmarkError, "landmark JSON file")
    try:
        return sequence_from_document(doc)
    except LandmarkError as exc:
        raise LandmarkError(f"{path}: {exc}") from None


def landmarks_to_json(seq: LandmarkSequence, *, output_of: str | None = None) -> str:
    """``seq`` as landmark JSON; with ``output_of`` (a command: ``"synth"``, ``"annotate"``) sealed as that
    command's output (:func:`~hierface_core.files.outputs.sealed_json`), which a later run of a command writing
    landmarks may replace while nobody has edited it. Without it (a project's landmarks, the editor's export,
    reference landmarks) the file is the user's: no command replaces it."""
    frames = []
    present = seq.present
    rounded = np.round(seq.points, 3).tolist()  # one vectorised rounding: ~2x faster than per coordinate
    for k in range(seq.n_frames):
        if not present[k]:
            frames.append({"frame": k, "points": None})
            continue
        item = {"frame": k, "points": rounded[k]}
        if seq.states[k] == "automatic":
            item["state"] = "automatic"
        frames.append(item)
    doc = {
        "version": FORMAT_VERSION,
        "scheme": SCHEME_NAME,
        "written_by": f"hierface {__version__}",
        "video": seq.video,
        "fps": seq.fps,
        "image_size": list(seq.image_size) if seq.image_size else None,
        "n_frames": seq.n_frames,
        "missing_frames": seq.n_missing,
        "provenance": seq.provenance,
        "frames": frames,
    }
    return json.dumps(doc, separators=(",", ":")) if output_of is None else sealed_json(doc, output_of)


def write_landmarks_json(path: str | os.PathLike, seq: LandmarkSequence, *, output_of: str | None = None) -> None:
    """Write ``seq`` as landmark JSON, atomically (``output_of``: see :func:`landmarks_to_json`)."""
    atomic_write_text(path, landmarks_to_json(seq, output_of=output_of))
