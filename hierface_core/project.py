"""The project file: one training video, its landmarks, the hierarchy, the model, where the user left off.

A project is two files side by side (see ``docs/project-file.md``)::

    NAME.hfproj            JSON: {"format": "hierface-project", "format_version": 1, "video": ..., ...}
    NAME.landmarks.json    the landmark JSON of :mod:`hierface_core.landmarks` (version 1)

The landmarks live in a sidecar in the ordinary landmark format so that every
hierface command (and any other tool) reads them as they are, e.g.
``hierface train VIDEO --landmarks NAME.landmarks.json``. Paths inside the project
file are relative to the project file's folder (POSIX separators), so a project
folder can be moved or copied whole.

Both files are written atomically (:mod:`hierface_core.store`), the sidecar first:
a crash between the two leaves the previous project file next to landmarks that are
newer, never a project pointing at a half-written file.

A *recovery copy* (written by the GUI's autosave) is the same project document plus
an ``.npz`` of the landmark arrays (fast to write, exact), hidden beside the project
file: ``.NAME.recovery.hfproj`` and ``.NAME.recovery.npz``.

Format versions: :data:`MIGRATIONS` ``[v]`` upgrades a version-``v`` document to
``v + 1``; a document of a newer version than :data:`PROJECT_FORMAT_VERSION` is
refused with :class:`ProjectFileError`.

This module also holds the correspondence from the 68-point iBUG (300-W) markup to
the 82-point template (:data:`IBUG68_TO_82`), used to import a 68-point ``.pts``
file as a starting shape.
"""

from __future__ import annotations

import json
import os
import re
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from . import __version__
from .errors import InputFileError, LandmarkError, ModelFileError
from .hierarchy import DEFAULT_HIERARCHY, Hierarchy
from .landmarks import (
    N_POINTS,
    STATES,
    LandmarkSequence,
    read_landmarks_json,
    read_pts,
    read_pts_folder,
    write_landmarks_json,
    write_pts,
)
from .store import atomic_path, atomic_write_text
from .video import probe_video

__all__ = [
    "IBUG68_TO_82",
    "MIGRATIONS",
    "PROJECT_FORMAT",
    "PROJECT_FORMAT_VERSION",
    "PROJECT_SUFFIX",
    "Project",
    "ProjectFileError",
    "ProjectVideoMissing",
    "ViewState",
    "find_recovery",
    "ibug68_to_82",
    "landmarks_path_for",
    "load_project",
    "new_project",
    "read_pts_per_frame",
    "read_recovery",
    "read_shape_pts",
    "recovery_paths",
    "remove_recovery",
    "save_project",
    "train_config",
    "training_input",
    "write_pts_per_frame",
    "write_recovery",
]

PROJECT_FORMAT = "hierface-project"
PROJECT_FORMAT_VERSION = 1
PROJECT_SUFFIX = ".hfproj"
LANDMARKS_SUFFIX = ".landmarks.json"

#: ``MIGRATIONS[v]`` upgrades a project document from version ``v`` to ``v + 1``.
MIGRATIONS: dict[int, Callable[[dict], dict]] = {}

_STATE_CODES = {s: i for i, s in enumerate(STATES)}


class ProjectFileError(ModelFileError):
    """A project file is missing, corrupt, of a newer format version, or does not fit its video."""


class ProjectVideoMissing(InputFileError):
    """The video a project names is not where the project says (``video`` attribute: that path)."""

    def __init__(self, message: str, video: Path):
        super().__init__(message)
        self.video = video


@dataclass(frozen=True)
class ViewState:
    """Where the user left off.

    Attributes
    ----------
    frame : int
        The current frame.
    rect : (x, y, width, height) or None
        The part of the image that was shown, in image pixels; None shows the whole image.
    """

    frame: int = 0
    rect: tuple[float, float, float, float] | None = None

    def to_dict(self) -> dict:
        return {"frame": int(self.frame),
                "rect": None if self.rect is None else [round(float(v), 3) for v in self.rect]}

    @classmethod
    def from_dict(cls, d: dict | None) -> ViewState:
        d = d or {}
        rect = d.get("rect")
        if rect is not None:
            rect = tuple(float(v) for v in rect)
            if len(rect) != 4 or not all(np.isfinite(rect)) or rect[2] <= 0 or rect[3] <= 0:
                rect = None
        return cls(int(d.get("frame", 0)), rect)


@dataclass(frozen=True)
class Project:
    """One annotation/training project (immutable; ``with_*`` methods return copies).

    Attributes
    ----------
    video : Path
        Absolute path of the training video (a file or a folder of images).
    landmarks : LandmarkSequence
        One entry per video frame, with its state.
    fixed : ndarray, shape (n_frames, 82), bool
        Points the user pinned (kept where they are by the ASM search).
    fps : float
    image_size : (int, int)
        ``(width, height)``.
    hierarchy : Hierarchy
    model : Path or None
        Absolute path of the trained model folder, when there is one.
    view : ViewState
    settings : dict
        Free-form JSON-serialisable GUI settings (e.g. how many frames "run next" labels).
    """

    video: Path
    landmarks: LandmarkSequence
    fixed: np.ndarray
    fps: float
    image_size: tuple[int, int]
    hierarchy: Hierarchy = DEFAULT_HIERARCHY
    model: Path | None = None
    view: ViewState = ViewState()
    settings: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        fixed = np.asarray(self.fixed, dtype=bool)
        if fixed.shape != (self.landmarks.n_frames, N_POINTS):
            raise ProjectFileError(
                f"the fixed-point flags have shape {fixed.shape}; expected ({self.landmarks.n_frames}, {N_POINTS})")
        fixed = fixed.copy()
        fixed.setflags(write=False)
        object.__setattr__(self, "fixed", fixed)
        object.__setattr__(self, "video", Path(self.video))
        object.__setattr__(self, "image_size", (int(self.image_size[0]), int(self.image_size[1])))

    @property
    def n_frames(self) -> int:
        return self.landmarks.n_frames

    def frame_points(self, index: int) -> np.ndarray | None:
        """``(82, 2)`` points of frame ``index`` (a read-only view), or None when it is empty."""
        if self.landmarks.states[index] == "empty":
            return None
        return self.landmarks.points[index]

    def with_frames(self, changes: dict[int, tuple[np.ndarray | None, str, np.ndarray | None]]) -> Project:
        """A copy with several frames replaced.

        Parameters
        ----------
        changes : dict
            ``frame -> (points (82, 2) or None, state, fixed (82,) bool or None)``; ``points=None``
            empties the frame (and clears its fixed flags); ``fixed=None`` keeps the frame's flags.
        """
        pts = self.landmarks.points.copy()
        states = list(self.landmarks.states)
        fixed = self.fixed.copy()
        for k, (p, state, fx) in changes.items():
            if state not in STATES:
                raise ValueError(f"state must be one of {STATES}")
            if p is None or state == "empty":
                pts[k] = np.nan
                states[k] = "empty"
                fixed[k] = False
                continue
            p = np.asarray(p, dtype=np.float64).reshape(N_POINTS, 2)
            if not np.isfinite(p).all():
                raise LandmarkError(f"frame {k}: landmarks must be finite")
            pts[k] = p
            states[k] = state
            if fx is not None:
                fixed[k] = np.asarray(fx, dtype=bool).reshape(N_POINTS)
        seq = self.landmarks
        seq = LandmarkSequence(pts, tuple(states), seq.image_size, seq.fps, seq.video, seq.provenance,
                               dict(seq.extra))
        return replace(self, landmarks=seq, fixed=fixed)

    def with_landmarks(self, landmarks: LandmarkSequence, fixed: np.ndarray | None = None) -> Project:
        """A copy with every frame's landmarks replaced (checked against the video).

        Raises
        ------
        LandmarkError
            Another frame count, or points outside the image.
        """
        landmarks.validate_for_video(self.n_frames, self.image_size)
        if fixed is None:
            fixed = self.fixed & landmarks.present[:, None]
        seq = LandmarkSequence(landmarks.points, landmarks.states, self.image_size, self.fps,
                               self.video.name, landmarks.provenance, dict(landmarks.extra))
        return replace(self, landmarks=seq, fixed=fixed)

    def with_view(self, view: ViewState) -> Project:
        return replace(self, view=view)

    def with_settings(self, **settings) -> Project:
        return replace(self, settings={**self.settings, **settings})


# --------------------------------------------------------------------------- paths

def landmarks_path_for(path: str | os.PathLike) -> Path:
    """The landmark sidecar of project file ``path`` (``NAME.hfproj`` -> ``NAME.landmarks.json``)."""
    path = Path(path)
    return path.with_name(path.stem + LANDMARKS_SUFFIX)


def recovery_paths(path: str | os.PathLike) -> tuple[Path, Path]:
    """``(document, arrays)`` of the hidden recovery copy of project file ``path``."""
    path = Path(path)
    stem = path.stem.lstrip(".")
    return (path.with_name(f".{stem}.recovery{PROJECT_SUFFIX}"), path.with_name(f".{stem}.recovery.npz"))


def _relative(target: Path, base_dir: Path) -> str:
    target = Path(os.path.abspath(target))
    try:
        return Path(os.path.relpath(target, os.path.abspath(base_dir))).as_posix()
    except ValueError:  # another drive (Windows): keep it absolute
        return target.as_posix()


def _resolve(stored: str, base_dir: Path) -> Path:
    p = Path(stored)
    return Path(os.path.normpath(p if p.is_absolute() else base_dir / p))


# --------------------------------------------------------------------------- create

def new_project(video: str | os.PathLike, *, hierarchy: Hierarchy = DEFAULT_HIERARCHY) -> Project:
    """A project on ``video`` (a video file or a folder of images) with no landmarks yet.

    Raises
    ------
    InputFileError, VideoError
        The video is missing or cannot be decoded (an image folder of mixed sizes is a VideoError).
    """
    video = Path(os.path.abspath(video))
    info = probe_video(video)
    seq = LandmarkSequence.empty(info.n_frames, image_size=info.size, fps=info.fps, video=video.name)
    return Project(video, seq, np.zeros((info.n_frames, N_POINTS), bool), info.fps, info.size, hierarchy)


# --------------------------------------------------------------------------- write

def _document(project: Project, path: Path, landmarks_ref: str | None) -> dict:
    base = Path(os.path.abspath(path)).parent
    fixed = {str(k): np.flatnonzero(project.fixed[k]).tolist()
             for k in np.flatnonzero(project.fixed.any(axis=1))}
    states = project.landmarks.states
    return {
        "format": PROJECT_FORMAT,
        "format_version": PROJECT_FORMAT_VERSION,
        "written_by": f"hierface {__version__}",
        "video": _relative(project.video, base),
        "n_frames": project.n_frames,
        "fps": project.fps,
        "image_size": list(project.image_size),
        "landmarks": landmarks_ref,
        "counts": {s: int(sum(1 for v in states if v == s)) for s in STATES},
        "fixed": fixed,
        "hierarchy": project.hierarchy.to_dict(),
        "model": None if project.model is None else _relative(project.model, base),
        "view": project.view.to_dict(),
        "settings": project.settings,
    }


def save_project(path: str | os.PathLike, project: Project) -> None:
    """Write ``project`` as ``path`` (``NAME.hfproj``) and its landmark sidecar, atomically.

    The sidecar (``NAME.landmarks.json``) is written first, then the project file.
    """
    path = Path(os.path.abspath(path))
    side = landmarks_path_for(path)
    seq = project.landmarks
    seq = LandmarkSequence(seq.points, seq.states, project.image_size, project.fps, project.video.name,
                           seq.provenance or "hierface project", dict(seq.extra))
    write_landmarks_json(side, seq)
    atomic_write_text(path, json.dumps(_document(project, path, side.name), indent=1))


# --------------------------------------------------------------------------- read

def _read_document(path: Path) -> dict:
    if not path.exists():
        raise ProjectFileError(f"project file not found: {path}")
    if path.is_dir():
        raise ProjectFileError(f"{path} is a folder, not a hierface project file ({PROJECT_SUFFIX})")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ProjectFileError(f"{path} is not a readable project file ({exc}); "
                               "open its recovery copy or a backup") from None
    except OSError as exc:
        raise ProjectFileError(f"cannot read {path}: {exc}") from None
    if not isinstance(doc, dict) or doc.get("format") != PROJECT_FORMAT:
        raise ProjectFileError(f"{path} is not a hierface project (its format is not {PROJECT_FORMAT!r})")
    version = doc.get("format_version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise ProjectFileError(f"{path} has no valid format_version")
    if version > PROJECT_FORMAT_VERSION:
        raise ProjectFileError(
            f"{path} was written by a newer hierface (project format {version}; this one reads up to "
            f"{PROJECT_FORMAT_VERSION}). Update hierface to open it; the file was not changed")
    while version < PROJECT_FORMAT_VERSION:
        doc = MIGRATIONS[version](doc)
        version += 1
        doc["format_version"] = version
    return doc


def _project_from(doc: dict, path: Path, landmarks: LandmarkSequence | None, fixed: np.ndarray | None,
                  video: Path | None) -> Project:
    base = path.parent
    try:
        video = Path(os.path.abspath(video)) if video is not None else _resolve(str(doc["video"]), base)
        n_frames = int(doc["n_frames"])
        size = tuple(int(v) for v in doc["image_size"])
        fps = float(doc["fps"])
        hierarchy = Hierarchy.from_dict(doc["hierarchy"]) if doc.get("hierarchy") else DEFAULT_HIERARCHY
    except (KeyError, TypeError, ValueError) as exc:
        raise ProjectFileError(f"{path} is incomplete or damaged ({type(exc).__name__}: {exc})") from None
    if not video.exists():
        raise ProjectVideoMissing(
            f"the project's video {video} is missing; put it back there, or open the project and choose the "
            "video's new location (the project file was not changed)", video)
    info = probe_video(video)
    if info.n_frames != n_frames or tuple(info.size) != size:
        raise ProjectFileError(
            f"{video} now has {info.n_frames} frames of {info.size[0]}x{info.size[1]}, but the project was made "
            f"for {n_frames} frames of {size[0]}x{size[1]}; it is not the video this project annotates")
    if landmarks is None:
        landmarks = LandmarkSequence.empty(n_frames, image_size=size, fps=fps, video=video.name)
    landmarks.validate_for_video(n_frames, None)
    if fixed is None:
        fixed = np.zeros((n_frames, N_POINTS), bool)
        for k, idx in (doc.get("fixed") or {}).items():
            try:
                fixed[int(k), np.asarray(idx, dtype=np.int64)] = True
            except (ValueError, IndexError, TypeError):
                raise ProjectFileError(f"{path}: fixed points of frame {k!r} are out of range") from None
    fixed = fixed & landmarks.present[:, None]
    model = doc.get("model")
    settings = doc.get("settings") or {}
    if not isinstance(settings, dict):
        settings = {}
    seq = LandmarkSequence(landmarks.points, landmarks.states, size, fps, video.name, landmarks.provenance)
    view = ViewState.from_dict(doc.get("view"))
    view = replace(view, frame=min(max(view.frame, 0), n_frames - 1))
    return Project(video, seq, fixed, fps, size, hierarchy, _resolve(model, base) if model else None,
                   view, settings)


def load_project(path: str | os.PathLike, *, video: str | os.PathLike | None = None) -> Project:
    """Read a project file and its landmark sidecar.

    Parameters
    ----------
    path : path-like
        The ``.hfproj`` file.
    video : path-like, optional
        Use this video instead of the one the file names (it was moved); it must have the
        same frame count and size.

    Raises
    ------
    ProjectFileError
        Missing, corrupt or newer-version file, or a video that does not fit.
    InputFileError, VideoError, LandmarkError
        The video is missing or undecodable, the sidecar is unreadable or does not fit.
    """
    path = Path(os.path.abspath(path))
    doc = _read_document(path)
    ref = doc.get("landmarks")
    landmarks = None
    if ref:
        side = _resolve(str(ref), path.parent)
        if not side.exists():
            raise ProjectFileError(f"the project's landmark file {side} is missing; restore it from a backup")
        landmarks = read_landmarks_json(side)
    return _project_from(doc, path, landmarks, None, Path(video) if video is not None else None)


# --------------------------------------------------------------------------- recovery

def write_recovery(path: str | os.PathLike, project: Project, *, original: str | os.PathLike | None = None
                   ) -> None:
    """Write the recovery copy of ``project`` as ``path`` (from :func:`recovery_paths`).

    Parameters
    ----------
    path : path-like
        The recovery document (``.NAME.recovery.hfproj``); its arrays go beside it
        (same name, ``.npz``).
    original : path-like, optional
        The project file this is a copy of (None for a project never saved).
    """
    path = Path(os.path.abspath(path))
    arrays = path.with_suffix(".npz")
    codes = np.array([_STATE_CODES[s] for s in project.landmarks.states], dtype=np.int8)
    with atomic_path(arrays) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, points=project.landmarks.points, states=codes, fixed=project.fixed)
    doc = _document(project, path, None)
    doc["recovery"] = {"arrays": arrays.name, "saved_at": time.time(),
                       "original": None if original is None else str(Path(os.path.abspath(original)))}
    atomic_write_text(path, json.dumps(doc, indent=1))


def read_recovery(path: str | os.PathLike) -> tuple[Project, Path | None]:
    """Read a recovery copy; returns ``(project, original project file or None)``.

    Raises
    ------
    ProjectFileError, InputFileError, VideoError
    """
    path = Path(os.path.abspath(path))
    doc = _read_document(path)
    rec = doc.get("recovery") or {}
    arrays = path.with_name(str(rec.get("arrays", path.with_suffix(".npz").name)))
    try:
        with np.load(arrays, allow_pickle=False) as npz:
            points, codes, fixed = npz["points"], npz["states"], npz["fixed"]
    except (OSError, KeyError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise ProjectFileError(f"the recovery copy {arrays} is damaged ({exc}); it cannot be used") from None
    if codes.shape != (points.shape[0],) or codes.min(initial=0) < 0 or codes.max(initial=0) >= len(STATES):
        raise ProjectFileError(f"the recovery copy {arrays} is damaged (bad frame states)")
    states = tuple(STATES[int(c)] for c in codes)
    seq = LandmarkSequence(points, states)
    original = rec.get("original")
    return _project_from(doc, path, seq, fixed.astype(bool), None), (Path(original) if original else None)


def find_recovery(path: str | os.PathLike) -> Path | None:
    """The recovery document of project file ``path`` if there is one newer than the project file."""
    doc, arrays = recovery_paths(path)
    if not (doc.exists() and arrays.exists()):
        return None
    path = Path(path)
    if path.exists() and path.stat().st_mtime_ns > doc.stat().st_mtime_ns:
        return None
    return doc


def remove_recovery(path: str | os.PathLike) -> None:
    """Delete a recovery document (``.NAME.recovery.hfproj``) and its arrays, if present."""
    path = Path(path)
    for p in (path, path.with_suffix(".npz")):
        try:
            p.unlink()
        except FileNotFoundError:
            pass


# --------------------------------------------------------------------------- training

def training_input(path: str | os.PathLike, *, include_automatic: bool = True):
    """What ``hierface train PROJECT`` trains on.

    Parameters
    ----------
    path : path-like
        A project file.
    include_automatic : bool
        Also train on frames the ASM labelled that nobody confirmed (the paper trains on
        every bootstrapped frame). False keeps only confirmed frames.

    Returns
    -------
    hierface_core.train.TrainingInput
        The project's video and landmarks (the sidecar file when every labelled frame is used).
    """
    from .train import TrainingInput

    path = Path(os.path.abspath(path))
    project = load_project(path)
    if include_automatic:
        return TrainingInput(project.video, landmarks_path_for(path))
    seq = project.landmarks
    keep = {k: (None, "empty", None) for k, s in enumerate(seq.states) if s == "automatic"}
    return TrainingInput(project.video, project.with_frames(keep).landmarks)


def train_config(path: str | os.PathLike, base=None):
    """``base`` (a :class:`~hierface_core.train.TrainConfig`, default the defaults) with the project's hierarchy."""
    from .train import TrainConfig, replace_config

    project = load_project(path)
    return replace_config(base if base is not None else TrainConfig(), hierarchy=project.hierarchy)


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

_FRAME_NUMBER = re.compile(r"(\d+)$")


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
    :func:`hierface_core.landmarks.read_pts_folder` does). Frames read are ``"confirmed"``.

    Raises
    ------
    LandmarkError
        No files, another number of points, numbers beyond the video, or a file count that
        does not match the video.
    """
    folder = Path(folder)
    files = sorted(folder.glob("*.pts"))
    if not files:
        raise LandmarkError(f"no .pts files in {folder}")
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
                        f"{f.name} has {len(arr)} points; the template has {N_POINTS} (for a 68-point iBUG "
                        "file use Import Shape onto This Frame, which converts it)")
                pts[k] = arr
                states[k] = "confirmed"
            return LandmarkSequence(pts, tuple(states), provenance=f".pts folder {folder.name}")
    seq = read_pts_folder(folder)
    if seq.n_frames != n_frames:
        raise LandmarkError(
            f"{folder} has {seq.n_frames} .pts files but the video has {n_frames} frames; name the files "
            "with their frame numbers (NAME_000012.pts) to label only some frames")
    return seq
