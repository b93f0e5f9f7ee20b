"""The project file: one training video, its landmarks, the hierarchy, the model, where the user left off.

A project is two files side by side (see ``docs/project-file.md``)::

    NAME.hfproj            JSON: {"format": "hierface-project", "format_version": 1, "video": ..., ...}
    NAME.landmarks.json    the landmark JSON of :mod:`hierface_core.files.landmarks` (version 1)

The landmarks live in a sidecar in the ordinary landmark format so that every
hierface command (and any other tool) reads them as they are, e.g.
``hierface train VIDEO --landmarks NAME.landmarks.json``. Paths inside the project
file are relative to the project file's folder (POSIX separators), so a project
folder can be moved or copied whole.

Both files are written atomically (:mod:`hierface_core.files.store`), the sidecar first:
a crash between the two leaves the previous project file next to landmarks that are
newer, never a project pointing at a half-written file.

A *recovery copy* (written by the GUI's autosave) is the same project document plus
an ``.npz`` of the landmark arrays (fast to write, exact), hidden beside the project
file: ``.NAME.recovery.hfproj`` and the arrays file it names,
``.NAME.recovery.TOKEN.npz`` (a new one per write, so that the two always agree).

Format versions: :data:`MIGRATIONS` ``[v]`` upgrades a version-``v`` document to
``v + 1``; a document of a newer version than :data:`PROJECT_FORMAT_VERSION` is
refused with :class:`ProjectFileError`.

Reading is bounded and strict: a project document is read through
:func:`~hierface_core.files.store.read_bytes_bounded` (devices, pipes and folders refused
without being opened) and every field is checked for its type and range
(``n_frames`` 1 to :data:`~hierface_core.files.landmarks.MAX_FRAMES`, ``fps`` a finite number
above 0, paths strings without control characters, ``view.frame`` a frame of the video, ...). A
recovery copy's ``.npz`` is checked member by member (stored, not compressed; declared
sizes within the file's size; ``.npy`` headers of the expected shape and dtype) before
any array is read. Every failure is a one-line :class:`ProjectFileError` naming the file.
"""

from __future__ import annotations

import json
import math
import os
import re
import stat
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from hierface_core import __version__
from hierface_core.checks import (
    as_float,
    check_fps,
    check_whole,
    describe_items,
    describe_value,
    is_real_number,
    is_whole_number,
)
from hierface_core.errors import HierfaceError, InputFileError, LandmarkError, ModelFileError
from hierface_core.files.hierarchy import DEFAULT_HIERARCHY, Hierarchy
from hierface_core.files.landmarks import (
    MAX_FRAMES,
    N_POINTS,
    STATES,
    LandmarkSequence,
    check_image_size,
    read_landmarks_json,
    write_landmarks_json,
)
from hierface_core.files.outputs import PROJECT_FORMAT
from hierface_core.files.store import (
    MAX_JSON_BYTES,
    atomic_write_text,
    parse_json_bounded,
    read_bytes_bounded,
)
from hierface_core.files.video import probe_video

__all__ = [
    "MIGRATIONS",
    "PROJECT_FORMAT",
    "PROJECT_FORMAT_VERSION",
    "PROJECT_SUFFIX",
    "Project",
    "ProjectFileError",
    "ProjectVideoMissing",
    "ViewState",
    "landmarks_path_for",
    "load_project",
    "model_path_for",
    "new_project",
    "project_landmarks_path",
    "project_model_path",
    "record_model",
    "save_project",
]

PROJECT_FORMAT_VERSION = 1
PROJECT_SUFFIX = ".hfproj"
LANDMARKS_SUFFIX = ".landmarks.json"
#: The model folder beside a project file: ``NAME.hfproj`` -> ``NAME.model/`` (:func:`model_path_for`).
MODEL_SUFFIX = ".model"

#: ``MIGRATIONS[v]`` upgrades a project document from version ``v`` to ``v + 1``.
MIGRATIONS: dict[int, Callable[[dict], dict]] = {}

STATE_CODES = {s: i for i, s in enumerate(STATES)}

#: Largest recovery ``.npz``: the arrays of :data:`MAX_FRAMES` frames (points float64,
#: fixed flags, state codes) and room for the zip and ``.npy`` headers.
MAX_RECOVERY_BYTES = MAX_FRAMES * (N_POINTS * 2 * 8 + N_POINTS + 8) + (1 << 20)

#: Largest ``asm_next`` setting (the GUI's "label the next N frames" count).
MAX_ASM_NEXT = 100_000

#: Deepest nesting of the free-form ``settings`` (deeper cannot be saved back reliably).
MAX_SETTINGS_DEPTH = 16

#: Largest ``view.rect`` coordinate or size, in pixels.
MAX_VIEW_COORD = 1e7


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
    def from_dict(cls, d: dict | None, n_frames: int | None = None, source: str = "the project file"
                  ) -> ViewState:
        """The view a project document records (``None``: the start of the video, whole image).

        Parameters
        ----------
        d : dict or None
            ``{"frame": int, "rect": [x, y, width, height] or null}``; missing keys take their defaults.
        n_frames : int, optional
            The video's frame count; ``frame`` must lie in ``[0, n_frames)``.
        source : str
            The file named in error messages.

        Raises
        ------
        ProjectFileError
            ``frame`` is not a whole number (or outside the video), or ``rect`` is not
            null nor four finite numbers with a positive width and height.
        """
        if d is None:
            d = {}
        if not isinstance(d, dict):
            raise ProjectFileError(f"{source}: view must be an object, got {describe_value(d)}")
        frame = d.get("frame", 0)
        if not is_whole_number(frame):
            raise ProjectFileError(f"{source}: view.frame must be a whole number, got {describe_value(frame)}")
        frame = int(frame)
        if frame < 0 or (n_frames is not None and frame >= n_frames):
            span = f"is outside 0-{n_frames - 1}" if n_frames is not None else "must be 0 or more"
            raise ProjectFileError(f"{source}: view.frame {describe_value(frame)} {span}")
        rect = d.get("rect")
        if rect is not None:
            ok = (isinstance(rect, list) and len(rect) == 4 and all(is_real_number(v) for v in rect))
            if ok:
                try:
                    rect = tuple(float(v) for v in rect)
                except OverflowError:
                    ok = False
            if not ok or not all(math.isfinite(v) and abs(v) <= MAX_VIEW_COORD for v in rect) \
                    or rect[2] <= 0 or rect[3] <= 0:
                raise ProjectFileError(
                    f"{source}: view.rect must be null or [x, y, width, height] (finite, width and height above 0, "
                    f"at most {MAX_VIEW_COORD:g} pixels), got {describe_items(d.get('rect'))}")
        return cls(frame, rect)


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

    def with_model(self, model: str | os.PathLike | None) -> Project:
        """A copy naming another trained model folder (None: none)."""
        return replace(self, model=None if model is None else Path(os.path.abspath(model)))


# --------------------------------------------------------------------------- paths

def landmarks_path_for(path: str | os.PathLike) -> Path:
    """The landmark sidecar of project file ``path`` (``NAME.hfproj`` -> ``NAME.landmarks.json``)."""
    path = Path(path)
    return path.with_name(path.stem + LANDMARKS_SUFFIX)


def model_path_for(path: str | os.PathLike) -> Path:
    """The model folder training writes for project file ``path`` (``NAME.hfproj`` -> ``NAME.model``)."""
    path = Path(path)
    return path.with_name(path.stem + MODEL_SUFFIX)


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

def project_document(project: Project, path: Path, landmarks_ref: str | None) -> dict:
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


def _check_sidecar_replaceable(path: Path, side: Path) -> None:
    """Refuse to save a project whose sidecar name holds a landmark file hierface did not write.

    ``clip.hfproj`` saves its landmarks as ``clip.landmarks.json``; beside a video that
    name may hold the user's reference landmarks. It is replaced only if hierface wrote it
    (it carries ``"written_by"``) or the project file already there names it as its own.

    Raises
    ------
    OutputError
    """
    from hierface_core.errors import OutputError
    from hierface_core.files.outputs import is_hierface_file

    if not (side.exists() or side.is_symlink()):
        return
    if side.is_file() and is_hierface_file(side):
        return
    if path.is_file():
        try:
            ref = read_document(path).get("landmarks")
        except HierfaceError:
            ref = None
        if isinstance(ref, str) and _resolve(ref, path.parent) == Path(os.path.normpath(side)):
            return
    raise OutputError(f"{side} exists and was not written by hierface (reference landmarks?); saving the project "
                      f"as {path.name} would replace it. Choose another project name")


def save_project(path: str | os.PathLike, project: Project) -> None:
    """Write ``project`` as ``path`` (``NAME.hfproj``) and its landmark sidecar, atomically.

    The sidecar (``NAME.landmarks.json``) is written first, then the project file.
    """
    path = Path(os.path.abspath(path))
    side = landmarks_path_for(path)
    _check_sidecar_replaceable(path, side)
    seq = project.landmarks
    seq = LandmarkSequence(seq.points, seq.states, project.image_size, project.fps, project.video.name,
                           seq.provenance or "hierface project", dict(seq.extra))
    write_landmarks_json(side, seq)
    atomic_write_text(path, json.dumps(project_document(project, path, side.name), indent=1))


# --------------------------------------------------------------------------- read

def read_document(path: Path) -> dict:
    """The project document of ``path``, migrated to :data:`PROJECT_FORMAT_VERSION`.

    Raises
    ------
    ProjectFileError
        Missing, not a regular file, over :data:`~hierface_core.files.store.MAX_JSON_BYTES`, not UTF-8 JSON
        (nesting too deep, a number too long), not a hierface project, or of a newer format version.
    """
    data = read_bytes_bounded(path, MAX_JSON_BYTES, ProjectFileError, "project file")
    try:
        doc = parse_json_bounded(data, path, ProjectFileError, "project file")
    except ProjectFileError as exc:
        raise ProjectFileError(f"{exc}; open its recovery copy or a backup") from None
    if not isinstance(doc, dict) or doc.get("format") != PROJECT_FORMAT:
        raise ProjectFileError(f"{path} is not a hierface project (its format is not {PROJECT_FORMAT!r})")
    version = doc.get("format_version")
    if not is_whole_number(version) or version < 1:
        raise ProjectFileError(f"{path} has no valid format_version (a whole number from 1), "
                               f"got {describe_value(version)}")
    if version > PROJECT_FORMAT_VERSION:
        raise ProjectFileError(
            f"{path} was written by a newer hierface (project format {version}; this one reads up to "
            f"{PROJECT_FORMAT_VERSION}). Update hierface to open it; the file was not changed")
    while version < PROJECT_FORMAT_VERSION:
        doc = MIGRATIONS[version](doc)
        version += 1
        doc["format_version"] = version
    return doc


#: Characters a path stored in a project may not hold (NUL, newlines, other control characters).
CONTROL_CHARS = re.compile(r"[\x00-\x1f\x7f]")


def _path_field(doc: dict, key: str, path: Path, *, required: bool = False) -> str | None:
    """The path string ``doc[key]`` (None when null and not required); ProjectFileError if it is not one."""
    value = doc.get(key)
    if value is None and not required:
        return None
    if not isinstance(value, str) or not value or len(value) > 4096 or CONTROL_CHARS.search(value):
        raise ProjectFileError(f"{path}: {key} must be a path (a string without control characters)"
                               f"{'' if required else ' or null'}, got {describe_value(value)}")
    return value


def _hierarchy_from(raw, path: Path) -> Hierarchy:
    """The project's hierarchy from its document value (null: the default)."""
    if raw is None:
        return DEFAULT_HIERARCHY
    if not isinstance(raw, list) or not raw or len(raw) > 64:
        raise ProjectFileError(f"{path}: hierarchy must be a list of nodes (1 to 64), got {describe_value(raw)}")
    for i, node in enumerate(raw):
        if not isinstance(node, dict):
            raise ProjectFileError(f"{path}: hierarchy node {i} must be an object, got {describe_value(node)}")
        name = node.get("name")
        if not isinstance(name, str) or not name:
            raise ProjectFileError(f"{path}: hierarchy node {i}: name must be a string, got {describe_value(name)}")
        where = f"{path}: hierarchy node {i} ({name[:40]!r})"
        groups = node.get("groups")
        if not isinstance(groups, list) or not groups or not all(isinstance(g, str) for g in groups):
            raise ProjectFileError(f"{where}: groups must be a list of group names, got {describe_value(groups)}")
        parent = node.get("parent")
        if parent is not None and not isinstance(parent, str):
            raise ProjectFileError(f"{where}: parent must be a node name or null, got {describe_value(parent)}")
        for key, lo_open in (("margin", False), ("texture_scale", True)):
            if key in node:
                v = node[key]
                ok = (is_real_number(v) and math.isfinite(as_float(v)) and (v > 0 if lo_open else v >= 0)
                      and v <= 100)
                if not ok:
                    bound = "above 0" if lo_open else "0 or more"
                    raise ProjectFileError(f"{where}: {key} must be a finite number {bound} (at most 100), "
                                           f"got {describe_value(v)}")
    try:
        return Hierarchy.from_dict(raw)
    except Exception as exc:   # noqa: BLE001 - any failure of the node checks is a damaged file
        raise ProjectFileError(f"{path}: the hierarchy is not valid ({exc}); fix it or delete the "
                               "\"hierarchy\" entry to use the default one") from None


def _fixed_from(raw, n_frames: int, path: Path) -> np.ndarray:
    """``(n_frames, 82)`` bool pinned points from the document's ``fixed`` mapping."""
    fixed = np.zeros((n_frames, N_POINTS), bool)
    if raw is None:
        return fixed
    if not isinstance(raw, dict):
        raise ProjectFileError(f"{path}: fixed must be an object of frame number to point numbers, "
                               f"got {describe_value(raw)}")
    for key, idx in raw.items():
        if not (key.isascii() and key.isdigit() and len(key) <= 9):
            raise ProjectFileError(f"{path}: fixed: {key[:40]!r} is not a frame number")
        k = int(key)
        if k >= n_frames:
            raise ProjectFileError(f"{path}: fixed: frame {k} is outside 0-{n_frames - 1}")
        if not isinstance(idx, list):
            raise ProjectFileError(f"{path}: fixed points of frame {k} must be a list of point numbers, "
                                   f"got {describe_value(idx)}")
        if not all(is_whole_number(j) and 0 <= j < N_POINTS for j in idx):
            bad = next(j for j in idx if not (is_whole_number(j) and 0 <= j < N_POINTS))
            raise ProjectFileError(f"{path}: fixed points of frame {k} must be point numbers 0-{N_POINTS - 1}, "
                                   f"got {describe_value(bad)}")
        fixed[k, np.asarray(idx, dtype=np.int64)] = True
    return fixed


def _json_depth(value, limit: int) -> int:
    """Nesting depth of a JSON value, counted without recursion and up to ``limit + 1``."""
    depth, level = 0, [value]
    while level and depth <= limit:
        nxt = []
        for v in level:
            if isinstance(v, dict):
                nxt.extend(v.values())
            elif isinstance(v, list):
                nxt.extend(v)
        if not nxt:
            break
        depth += 1
        level = nxt
    return depth


def _settings_from(raw, path: Path) -> dict:
    """The free-form GUI settings, with the known ones checked."""
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise ProjectFileError(f"{path}: settings must be an object, got {describe_value(raw)}")
    if _json_depth(raw, MAX_SETTINGS_DEPTH) > MAX_SETTINGS_DEPTH:
        raise ProjectFileError(f"{path}: settings are nested too deeply (more than {MAX_SETTINGS_DEPTH} levels)")
    if "asm_next" in raw:
        check_whole("settings.asm_next", raw["asm_next"], 1, MAX_ASM_NEXT,
                    error=lambda m: ProjectFileError(f"{path}: {m}"))
    return dict(raw)


def project_from_document(doc: dict, path: Path, landmarks: LandmarkSequence | None, fixed: np.ndarray | None,
                  video: Path | None, landmarks_file: Path | None = None) -> Project:
    """The project a (migrated) document describes, every field checked; see :func:`load_project`.

    ``landmarks_file`` is where ``landmarks`` came from (named when its frame count is not the project's).
    """
    base = path.parent
    stored_video = _path_field(doc, "video", path, required=True)
    video = Path(os.path.abspath(video)) if video is not None else _resolve(stored_video, base)
    n_frames = doc.get("n_frames")
    if not is_whole_number(n_frames):
        raise ProjectFileError(f"{path}: n_frames must be a whole number, got {describe_value(n_frames)}")
    if not 1 <= n_frames <= MAX_FRAMES:
        raise ProjectFileError(f"{path}: n_frames must be 1 to {MAX_FRAMES} (4 hours at 25 fps), "
                               f"got {describe_value(n_frames)}")
    n_frames = int(n_frames)
    try:
        size = check_image_size(doc.get("image_size"))
        fps = check_fps("fps", doc.get("fps"), error=LandmarkError)
    except LandmarkError as exc:
        raise ProjectFileError(f"{path}: {exc}") from None
    model = _path_field(doc, "model", path)
    _path_field(doc, "landmarks", path)
    hierarchy = _hierarchy_from(doc.get("hierarchy"), path)
    settings = _settings_from(doc.get("settings"), path)
    view = ViewState.from_dict(doc.get("view"), n_frames, str(path))
    if fixed is None:
        fixed = _fixed_from(doc.get("fixed"), n_frames, path)
    if landmarks is not None and landmarks.n_frames != n_frames:
        source = landmarks_file if landmarks_file is not None else "the landmarks"
        raise LandmarkError(f"{source} has {landmarks.n_frames} frames but the project {path} has {n_frames}; "
                            "it is not this project's landmark file (restore it from a backup)")
    try:
        mode = os.stat(video).st_mode
    except (FileNotFoundError, NotADirectoryError):
        raise ProjectVideoMissing(
            f"the project's video {video} is missing; put it back there, or open the project and choose the "
            "video's new location (the project file was not changed)", video) from None
    except OSError as exc:
        raise ProjectFileError(f"{path}: cannot read the project's video {video}: {exc.strerror or exc}") from None
    if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
        raise ProjectFileError(f"{path}: the project's video {video} is not a video file or image folder "
                               "(a device, pipe or socket)")
    info = probe_video(video)
    if info.n_frames != n_frames or tuple(info.size) != size:
        raise ProjectFileError(
            f"{video} now has {info.n_frames} frames of {info.size[0]}x{info.size[1]}, but the project {path} was "
            f"made for {n_frames} frames of {size[0]}x{size[1]}; it is not the video this project annotates")
    if landmarks is None:
        landmarks = LandmarkSequence.empty(n_frames, image_size=size, fps=fps, video=video.name)
    landmarks.validate_for_video(n_frames, None)
    fixed = np.asarray(fixed, dtype=bool) & landmarks.present[:, None]
    seq = LandmarkSequence(landmarks.points, landmarks.states, size, fps, video.name, landmarks.provenance)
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
    doc = read_document(path)
    side = _landmarks_ref(doc, path)
    landmarks = None
    if side is not None:
        try:
            os.stat(side)
        except (FileNotFoundError, NotADirectoryError):
            raise ProjectFileError(f"the project's landmark file {side} is missing; restore it from a backup "
                                   f"(or set \"landmarks\" to null in {path} to start again)") from None
        except OSError as exc:
            raise ProjectFileError(f"{path}: cannot read the project's landmark file {side}: "
                                   f"{exc.strerror or exc}") from None
        landmarks = read_landmarks_json(side)
    return project_from_document(doc, path, landmarks, None, Path(video) if video is not None else None, side)


def _landmarks_ref(doc: dict, path: Path) -> Path | None:
    ref = _path_field(doc, "landmarks", path)
    return None if ref is None else _resolve(ref, path.parent)


def project_landmarks_path(path: str | os.PathLike) -> Path | None:
    """The landmark file project file ``path`` names in its ``"landmarks"`` field (absolute).

    This is the file :func:`load_project` (and so the GUI) reads; it need not be
    ``NAME.landmarks.json`` (:func:`landmarks_path_for` is only where :func:`save_project`
    writes). None when the project names no landmark file (none labelled yet).

    Raises
    ------
    ProjectFileError
        The project file is unreadable, or its ``"landmarks"`` is not a path.
    """
    path = Path(os.path.abspath(path))
    return _landmarks_ref(read_document(path), path)


def project_model_path(path: str | os.PathLike) -> Path | None:
    """The model folder project file ``path`` names in its ``"model"`` field (absolute), or None.

    Raises
    ------
    ProjectFileError
        The project file is unreadable, or its ``"model"`` is not a path.
    """
    path = Path(os.path.abspath(path))
    ref = _path_field(read_document(path), "model", path)
    return None if ref is None else _resolve(ref, path.parent)


def record_model(path: str | os.PathLike, model: str | os.PathLike | None) -> None:
    """Make project file ``path`` name ``model`` as its trained model, changing nothing else.

    The document is read, its ``"model"`` field set (relative to the project file) and the
    document written back atomically; the landmark sidecar is not touched, so changes not
    yet saved stay unsaved. Training calls this once the model folder is in place.

    Raises
    ------
    ProjectFileError
        The project file is unreadable or damaged.
    OutputError
        It cannot be written.
    """
    path = Path(os.path.abspath(path))
    doc = read_document(path)
    doc["model"] = None if model is None else _relative(Path(model), path.parent)
    atomic_write_text(path, json.dumps(doc, indent=1))


# --------------------------------------------------------------------------- recovery


