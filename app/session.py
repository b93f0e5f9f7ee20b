"""The session: the open project, the current frame, the point selection, the undo stack.

Widgets never change the project themselves: they call the editing methods here,
which push one :class:`EditFramesCommand` per user action on the
:class:`QUndoStack`; the commands call :meth:`Session.apply_frames`, which swaps in a
new immutable :class:`~hierface_core.files.project.Project` and emits ``frames_changed``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PySide6.QtCore import QObject, Signal
from PySide6.QtGui import QUndoCommand, QUndoStack

from hierface_core.files.landmarks import GROUPS, N_POINTS, LandmarkSequence
from hierface_core.files.project import Project, ViewState


@dataclass(frozen=True)
class FrameData:
    """Everything the editor changes about one frame.

    Attributes
    ----------
    points : ndarray, shape (82, 2), or None
        None for an empty frame.
    state : str
        ``"empty"``, ``"automatic"`` or ``"confirmed"``.
    fixed : ndarray, shape (82,), bool
    """

    points: np.ndarray | None
    state: str
    fixed: np.ndarray

    def same_as(self, other: FrameData) -> bool:
        if self.state != other.state or not np.array_equal(self.fixed, other.fixed):
            return False
        if self.points is None or other.points is None:
            return self.points is None and other.points is None
        return bool(np.array_equal(self.points, other.points))


# One undo command per user action; a whole drag is one command, made when it ends. Every edit of the editor is
# a replacement of some frames' FrameData (points, state, fixed flags), so one command class serves them all: it
# keeps the frames as they were and as they became, and swaps them in on undo and redo.
class EditFramesCommand(QUndoCommand):
    """Replace the data of some frames.

    Parameters
    ----------
    session : Session
    before, after : dict of int to FrameData
        The frames' data before and after the action (same keys).
    text : str
        What the Edit menu shows ("Undo <text>").
    already_applied : bool
        The change is already in the session (the ASM applied its results live): the
        first ``redo`` (Qt calls it on push) does nothing.
    """

    def __init__(self, session: Session, before: dict[int, FrameData], after: dict[int, FrameData],
                 text: str, *, already_applied: bool = False):
        super().__init__(text)
        self._session = session
        self._before = before
        self._after = after
        self._skip_redo = already_applied

    @property
    def frames(self) -> list[int]:
        return sorted(self._after)

    def _go(self, data: dict[int, FrameData]) -> None:
        self._session.apply_frames(data)
        if len(data) == 1:
            self._session.set_current_frame(next(iter(data)))

    def redo(self) -> None:
        if self._skip_redo:
            self._skip_redo = False
            return
        self._go(self._after)

    def undo(self) -> None:
        self._go(self._before)


class Session(QObject):
    """The one object that holds the editor's data.

    Signals
    -------
    project_changed()
        Another project was opened (or the project was closed).
    frames_changed(object)
        ``list[int]``: frames whose points, state or fixed flags changed.
    current_frame_changed(int)
    selection_changed()
    modified_changed(bool)
    path_changed(object)
        The project file's ``Path`` (or None for an unsaved project).
    busy_changed(bool)
        Long work (the ASM) started or ended; editing is locked while it runs.
    status_message(str)
        A short note for the status bar.
    model_changed()
        Another trained model is shown (:attr:`model`; None when the project has none yet).
    """

    project_changed = Signal()
    frames_changed = Signal(object)
    current_frame_changed = Signal(int)
    selection_changed = Signal()
    modified_changed = Signal(bool)
    path_changed = Signal(object)
    busy_changed = Signal(bool)
    status_message = Signal(str)
    model_changed = Signal()

    def __init__(self, parent: QObject | None = None):
        super().__init__(parent)
        self.undo_stack = QUndoStack(self)
        self.undo_stack.cleanChanged.connect(self._clean_changed)
        self._project: Project | None = None
        self._path: Path | None = None
        self._frame = 0
        self._selection = np.zeros(N_POINTS, bool)
        self._dirty = False
        self._busy = False
        self._model = None

    def _clean_changed(self, _clean: bool) -> None:
        try:
            self.modified_changed.emit(self.modified)
        except RuntimeError:   # the stack is being destroyed with the window
            pass

    # ------------------------------------------------------------------ state
    @property
    def project(self) -> Project | None:
        return self._project

    @property
    def path(self) -> Path | None:
        return self._path

    @property
    def current_frame(self) -> int:
        return self._frame

    @property
    def n_frames(self) -> int:
        return 0 if self._project is None else self._project.n_frames

    @property
    def selection(self) -> np.ndarray:
        """``(82,)`` bool: selected points (kept when the frame changes)."""
        return self._selection.copy()

    @property
    def modified(self) -> bool:
        return self._project is not None and (self._dirty or not self.undo_stack.isClean())

    @property
    def busy(self) -> bool:
        return self._busy

    @property
    def model(self):
        """The trained model of the project (a :class:`~hierface_core.speech_appearance.model.HierfaceModel`), or
        None."""
        return self._model

    def set_model(self, model) -> None:
        """Show another trained model (None: none); the Training workspace's views follow it."""
        self._model = model
        self.model_changed.emit()

    @property
    def states(self) -> tuple[str, ...]:
        return () if self._project is None else self._project.landmarks.states

    def frame_data(self, index: int) -> FrameData:
        p = self._project
        pts = p.frame_points(index)
        return FrameData(None if pts is None else pts.copy(), p.landmarks.states[index], p.fixed[index].copy())

    # ------------------------------------------------------------------ project
    def set_project(self, project: Project | None, path: Path | None = None, *, dirty: bool = False) -> None:
        """Show another project (clears the undo history)."""
        self.undo_stack.clear()
        self._project = project
        self._path = None if path is None else Path(path)
        self._dirty = dirty
        self._selection = np.zeros(N_POINTS, bool)
        self._frame = 0 if project is None else min(max(project.view.frame, 0), project.n_frames - 1)
        self.undo_stack.setClean()
        self._model = None
        self.project_changed.emit()
        self.model_changed.emit()
        self.path_changed.emit(self._path)
        self.current_frame_changed.emit(self._frame)
        self.selection_changed.emit()
        self.modified_changed.emit(self.modified)

    def mark_saved(self, path: Path) -> None:
        self._path = Path(path)
        self._dirty = False
        self.undo_stack.setClean()
        self.path_changed.emit(self._path)
        self.modified_changed.emit(self.modified)

    def set_view_state(self, view: ViewState) -> None:
        """Record where the user is (saved with the project; does not count as a change)."""
        if self._project is not None:
            self._project = self._project.with_view(view)

    def set_model_folder(self, folder: Path | None) -> None:
        """Record the folder of the project's trained model (saved with the project; like the view, not an edit:
        no undo step, and the project does not count as modified)."""
        if self._project is not None and self._project.model != (None if folder is None else Path(folder)):
            self._project = self._project.with_model(folder)

    def update_settings(self, **settings) -> None:
        if self._project is not None:
            self._project = self._project.with_settings(**settings)

    def set_busy(self, busy: bool) -> None:
        if busy != self._busy:
            self._busy = busy
            self.busy_changed.emit(busy)

    # ------------------------------------------------------------------ navigation
    def set_current_frame(self, index: int) -> None:
        if self._project is None:
            return
        index = int(min(max(index, 0), self._project.n_frames - 1))
        if index != self._frame:
            self._frame = index
            self.current_frame_changed.emit(index)

    def step(self, delta: int) -> None:
        self.set_current_frame(self._frame + delta)

    def find_frame(self, state: str, direction: int = 1) -> int | None:
        """The nearest frame after (``direction=1``) or before the current one in ``state``."""
        states = self.states
        rng = range(self._frame + 1, len(states)) if direction > 0 else range(self._frame - 1, -1, -1)
        for k in rng:
            if states[k] == state:
                return k
        return None

    def nearest_labelled(self, index: int, *, before_first: bool = True) -> int | None:
        """The labelled frame nearest ``index`` (not ``index`` itself); earlier frames win ties."""
        present = np.array([s != "empty" for s in self.states])
        present[index] = False
        idx = np.flatnonzero(present)
        if not len(idx):
            return None
        if before_first and (idx < index).any():
            return int(idx[idx < index][-1])
        return int(idx[np.argmin(np.abs(idx - index))])

    # ------------------------------------------------------------------ undo
    def undo(self) -> None:
        """Undo the last edit. The point selection is cleared: it (and its box) belonged to the shape undone."""
        self.set_selection(np.zeros(N_POINTS, bool))
        self.undo_stack.undo()

    def redo(self) -> None:
        """Redo the edit undone last; the selection is cleared as by :meth:`undo`."""
        self.set_selection(np.zeros(N_POINTS, bool))
        self.undo_stack.redo()

    # ------------------------------------------------------------------ selection
    def set_selection(self, mask: np.ndarray) -> None:
        mask = np.asarray(mask, dtype=bool).reshape(N_POINTS)
        if not np.array_equal(mask, self._selection):
            self._selection = mask.copy()
            self.selection_changed.emit()

    def select_group(self, name: str, *, add: bool = False) -> None:
        mask = self._selection.copy() if add else np.zeros(N_POINTS, bool)
        mask[GROUPS[name].indices] = True
        self.set_selection(mask)

    # ------------------------------------------------------------------ editing
    def _editable(self) -> bool:
        if self._project is None:
            return False
        if self._busy:
            self.status_message.emit("the ASM is running: wait for it or cancel it (Esc) before editing")
            return False
        return True

    def push_frames(self, after: dict[int, FrameData], text: str, *, already_applied: bool = False,
                    before: dict[int, FrameData] | None = None) -> bool:
        """Push one undoable change of several frames. Returns False when nothing changed."""
        if self._project is None:
            return False
        if before is None:
            before = {k: self.frame_data(k) for k in after}
        changed = {k: v for k, v in after.items() if not v.same_as(before[k])}
        if not changed:
            return False
        self.undo_stack.push(EditFramesCommand(self, {k: before[k] for k in changed}, changed, text,
                                               already_applied=already_applied))
        return True

    def apply_frames(self, changes: dict[int, FrameData]) -> None:
        """Swap in the changed frames (called by undo commands and live ASM results)."""
        self._project = self._project.with_frames(
            {k: (d.points, d.state, d.fixed) for k, d in changes.items()})
        self.frames_changed.emit(sorted(changes))

    def edit_points(self, frame: int, points: np.ndarray, text: str, *, state: str | None = None,
                    fixed: np.ndarray | None = None) -> bool:
        """New points for one frame (a drag, a placement, an import). Empty frames become "automatic"."""
        if not self._editable():
            return False
        old = self.frame_data(frame)
        if state is None:
            state = "automatic" if old.state == "empty" else old.state
        fx = old.fixed if fixed is None else np.asarray(fixed, bool)
        return self.push_frames({frame: FrameData(np.asarray(points, float).copy(), state, fx.copy())}, text)

    def set_state(self, frame: int, state: str) -> bool:
        if not self._editable():
            return False
        old = self.frame_data(frame)
        if old.points is None:
            verb = "confirm" if state == "confirmed" else "mark for review"
            self.status_message.emit(f"frame {frame} has no landmarks to {verb}")
            return False
        text = "Confirm frame" if state == "confirmed" else "Mark frame for review"
        return self.push_frames({frame: FrameData(old.points, state, old.fixed)}, f"{text} {frame}")

    def clear_frame(self, frame: int) -> bool:
        if not self._editable():
            return False
        return self.push_frames({frame: FrameData(None, "empty", np.zeros(N_POINTS, bool))},
                                f"Clear frame {frame}")

    def copy_from(self, source: int, frame: int) -> bool:
        """Copy ``source``'s points onto ``frame`` (to be checked: state "automatic")."""
        if not self._editable():
            return False
        src = self.frame_data(source)
        if src.points is None:
            return False
        return self.push_frames({frame: FrameData(src.points, "automatic", np.zeros(N_POINTS, bool))},
                                f"Copy frame {source} to {frame}")

    def toggle_fixed(self, frame: int, mask: np.ndarray) -> bool:
        """Fix the selected points, or unfix them when all of them are fixed already."""
        if not self._editable():
            return False
        old = self.frame_data(frame)
        mask = np.asarray(mask, bool)
        if old.points is None or not mask.any():
            return False
        fixed = old.fixed.copy()
        value = not bool(fixed[mask].all())
        fixed[mask] = value
        return self.push_frames({frame: FrameData(old.points, old.state, fixed)},
                                f"{'Fix' if value else 'Unfix'} {int(mask.sum())} points on frame {frame}")

    def replace_landmarks(self, seq: LandmarkSequence, text: str) -> bool:
        """Replace every frame's landmarks (an import), as one undoable step."""
        if not self._editable():
            return False
        checked = self._project.with_landmarks(seq)    # raises LandmarkError for another video
        after = {}
        for k in range(self.n_frames):
            pts = checked.frame_points(k)
            after[k] = FrameData(None if pts is None else pts.copy(), checked.landmarks.states[k],
                                 checked.fixed[k].copy())
        return self.push_frames(after, text)
