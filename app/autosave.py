"""Autosave: a recovery copy of the open project, written shortly after every change.

The copy (:func:`hierface_core.files.recovery.write_recovery`: the project document plus an
``.npz`` of the landmark arrays) sits hidden beside the project file, or in the
application's recovery folder for a project never saved. It is written on a
background thread (a snapshot of the immutable project; the write ends with an
fsync, which can take long on a busy disk). It is deleted when the project is saved
or closed without changes; one that is still there when the project is opened again
(after a crash) is offered for recovery.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from PySide6.QtCore import QObject, QTimer, Signal

from hierface_core.files.recovery import recovery_paths, remove_recovery, write_recovery

from .session import Session
from .workers import Worker, WorkerPool

DELAY_MS = 2000


def _write_job(path: Path, project, original):
    path.parent.mkdir(parents=True, exist_ok=True)
    write_recovery(path, project, original=original)
    return path
    yield  # a generator, for Worker


class Autosaver(QObject):
    """Writes the session's recovery copy at most ``delay_ms`` after a change.

    Signals
    -------
    saved(object)
        Path of the recovery document written.
    failed(str)
    """

    saved = Signal(object)
    failed = Signal(str)

    def __init__(self, session: Session, recovery_dir: Path, *, delay_ms: int = DELAY_MS, view_state=None,
                 parent: QObject | None = None):
        super().__init__(parent)
        self.session = session
        self.recovery_dir = Path(recovery_dir)
        self.view_state = view_state
        self.pool = WorkerPool(1, self)
        self._timer = QTimer(self)
        self._timer.setSingleShot(True)
        self._timer.setInterval(int(delay_ms))
        self._timer.timeout.connect(self.write_now)
        self._untitled: Path | None = None
        self._written: Path | None = None
        self._generation = 0
        session.frames_changed.connect(lambda _f: self.schedule())
        session.modified_changed.connect(lambda m: self.schedule() if m else None)

    # ------------------------------------------------------------------ paths
    def path(self) -> Path | None:
        """Where the recovery copy of the current project goes."""
        s = self.session
        if s.project is None:
            return None
        if s.path is not None:
            return recovery_paths(s.path)[0]
        if self._untitled is None:
            name = f"untitled-{os.getpid()}-{int(time.time() * 1000)}.hfproj"
            self._untitled = recovery_paths(self.recovery_dir / name)[0]
        return self._untitled

    def adopt(self, recovery: Path | None) -> None:
        """Keep writing to an existing recovery document (a recovered project)."""
        self._untitled = None if recovery is None or self.session.path is not None else Path(recovery)
        self._written = None if recovery is None else Path(recovery)

    def untitled_recoveries(self) -> list[Path]:
        """Recovery documents of projects never saved, newest first."""
        if not self.recovery_dir.is_dir():
            return []
        found = [p for p in self.recovery_dir.glob(".untitled-*.recovery.hfproj") if p != self._untitled]
        return sorted(found, key=lambda p: p.stat().st_mtime, reverse=True)

    # ------------------------------------------------------------------ writing
    def schedule(self) -> None:
        if self.session.project is not None and not self._timer.isActive():
            self._timer.start()

    @property
    def pending(self) -> bool:
        return self._timer.isActive() or self.pool.running

    def write_now(self, *, wait: bool = False) -> Path | None:
        """Write the recovery copy (on the I/O thread; ``wait`` blocks until it is written)."""
        self._timer.stop()
        s = self.session
        if s.project is None or not s.modified:
            return None
        path = self.path()
        project = s.project if self.view_state is None else s.project.with_view(self.view_state())
        self._generation += 1
        gen = self._generation
        worker = Worker(lambda: _write_job(path, project, s.path), name="autosave")
        worker.signals.finished.connect(lambda p, g=gen: self._written_ok(p, g))
        worker.signals.error.connect(lambda exc: self.failed.emit(f"could not write the recovery copy: {exc}"))
        self.pool.start(worker)
        if wait:
            worker.wait(30)
            from PySide6.QtWidgets import QApplication
            QApplication.processEvents()
        return path

    def _written_ok(self, path: Path, generation: int) -> None:
        if generation != self._generation:
            return       # a discard or a newer write came since
        if self._written is not None and self._written != path:
            remove_recovery(self._written)
        self._written = path
        self.saved.emit(path)

    def discard(self) -> None:
        """Delete the recovery copy (after a save, or a close without changes)."""
        self._timer.stop()
        self._generation += 1
        self.pool.shutdown(30000)       # a write in flight must not recreate the file afterwards
        for p in {self._written, self._untitled, self.path() if self.session.project is not None else None}:
            if p is not None:
                remove_recovery(p)
        self._written = None
        self._untitled = None
