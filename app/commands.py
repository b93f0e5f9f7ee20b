"""Undo commands. One command per user action; a whole drag is one command, made when it ends.

Every edit of the editor is a replacement of some frames' :class:`~app.session.FrameData`
(points, state, fixed flags), so one command class serves them all: it keeps the
frames as they were and as they became, and swaps them in on undo and redo.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from PySide6.QtGui import QUndoCommand

if TYPE_CHECKING:  # pragma: no cover
    from .session import FrameData, Session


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
