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
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import numpy as np

from .errors import LandmarkError
from .store import atomic_write_text

N_POINTS = 82
SCHEME_NAME = "landmarks82.json"
FORMAT_VERSION = 1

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


def interocular_distance(shape: np.ndarray) -> float:
    """Distance between the eye centroids of a ``(82, 2)`` shape (METRICS.md IOD)."""
    return float(np.linalg.norm(shape[EYE_LEFT].mean(0) - shape[EYE_RIGHT].mean(0)))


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
        pts.setflags(write=False)
        object.__setattr__(self, "points", pts)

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
                f"the landmark file has {self.n_frames} frames but the video has {n_frames}; "
                "use the landmark file made for this video (or --frames to pick a range)"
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


def _parse_points(raw, frame_no: int, n_points: int = N_POINTS) -> np.ndarray:
    try:
        arr = np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise LandmarkError(f"frame {frame_no}: points are not numbers ({exc})") from None
    if arr.shape != (n_points, 2):
        raise LandmarkError(
            f"frame {frame_no} has {arr.shape[0] if arr.ndim else 0} points; the template has {n_points}. "
            "This file was made for another landmark scheme (for 68-point iBUG files use the import "
            "with its correspondence)"
        )
    if not np.isfinite(arr).all():
        raise LandmarkError(
            f"frame {frame_no} has NaN or infinite coordinates; mark a frame without a face with "
            '"points": null instead'
        )
    return arr


def read_landmarks_json(path: str | os.PathLike) -> LandmarkSequence:
    """Read a landmark JSON file (version 1).

    Raises
    ------
    InputFileError, LandmarkError
    """
    path = Path(path)
    if not path.exists():
        raise LandmarkError(f"landmark file not found: {path}")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise LandmarkError(f"{path} is not a readable landmark JSON file ({exc})") from None
    if not isinstance(doc, dict) or "frames" not in doc:
        raise LandmarkError(f"{path} has no 'frames' list; it is not a hierface landmark file")
    version = doc.get("version", 1)
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise LandmarkError(
            f"{path} is landmark format version {version}; this hierface reads up to "
            f"{FORMAT_VERSION}. Update hierface to read it"
        )
    frames = doc["frames"]
    n = int(doc.get("n_frames", len(frames)))
    if frames and isinstance(frames[0], dict) and "frame" in frames[0]:
        n = max(n, max(int(f["frame"]) for f in frames) + 1)
    pts = np.full((n, N_POINTS, 2), np.nan)
    states = ["empty"] * n
    for i, fr in enumerate(frames):
        k = int(fr.get("frame", i)) if isinstance(fr, dict) else i
        raw = fr.get("points") if isinstance(fr, dict) else fr
        if raw is None:
            continue
        pts[k] = _parse_points(raw, k)
        state = fr.get("state", "confirmed") if isinstance(fr, dict) else "confirmed"
        if state not in ("automatic", "confirmed"):
            raise LandmarkError(f"frame {k}: unknown state {state!r}")
        states[k] = state
    size = doc.get("image_size")
    return LandmarkSequence(
        pts, tuple(states),
        image_size=tuple(int(v) for v in size) if size else None,
        fps=float(doc["fps"]) if doc.get("fps") else None,
        video=doc.get("video"),
        provenance=str(doc.get("provenance", "")),
    )


def landmarks_to_json(seq: LandmarkSequence) -> str:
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
        "video": seq.video,
        "fps": seq.fps,
        "image_size": list(seq.image_size) if seq.image_size else None,
        "n_frames": seq.n_frames,
        "missing_frames": seq.n_missing,
        "provenance": seq.provenance,
        "frames": frames,
    }
    return json.dumps(doc, separators=(",", ":"))


def write_landmarks_json(path: str | os.PathLike, seq: LandmarkSequence) -> None:
    """Write ``seq`` as landmark JSON, atomically."""
    atomic_write_text(path, landmarks_to_json(seq))


def read_pts(path: str | os.PathLike) -> np.ndarray:
    """Read one ``.pts`` file (``version``, ``n_points``, ``{ x y ... }``) as ``(n, 2)``."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except (OSError, UnicodeDecodeError) as exc:
        raise LandmarkError(f"cannot read {path}: {exc}") from None
    try:
        body = text[text.index("{") + 1: text.index("}")]
        header = text[: text.index("{")]
        n = None
        for line in header.splitlines():
            if line.strip().lower().startswith("n_points"):
                n = int(line.split(":")[1])
        arr = np.array([float(v) for v in body.split()], dtype=np.float64).reshape(-1, 2)
    except (ValueError, IndexError) as exc:
        raise LandmarkError(f"{path} is not a .pts file ({exc})") from None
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
    """Read a folder of ``.pts`` files, one per frame, in name order."""
    folder = Path(folder)
    files = sorted(folder.glob("*.pts"))
    if not files:
        raise LandmarkError(f"no .pts files in {folder}")
    pts = np.stack([_parse_points(read_pts(f), i) for i, f in enumerate(files)])
    return LandmarkSequence(pts, ("confirmed",) * len(files), provenance=f".pts folder {folder.name}")


def read_landmarks(path: str | os.PathLike) -> LandmarkSequence:
    """Read landmarks from a JSON file or a folder of ``.pts`` files."""
    path = Path(path)
    if path.is_dir():
        return read_pts_folder(path)
    if not path.exists():
        raise LandmarkError(f"landmark file not found: {path}")
    return read_landmarks_json(path)
