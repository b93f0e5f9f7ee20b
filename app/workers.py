"""Long work off the GUI thread: core generators run on a QThreadPool.

A job is a function returning a core ``Work`` generator: it yields
:class:`~hierface_core.progress.Progress` reports (and :class:`Partial` results the
GUI may show before the end) and returns its result. :class:`Worker` drives it on a
pool thread and reports through :class:`WorkerSignals`; :meth:`Worker.cancel` asks it
to stop, which it does between two yields (the generator is closed, so its
``finally`` blocks run), then emits ``cancelled``.
"""

from __future__ import annotations

import os
import threading
import traceback
from collections.abc import Callable, Generator
from dataclasses import dataclass
from typing import Any

from PySide6.QtCore import QObject, QRunnable, QThreadPool, Signal

from hierface_core.errors import Cancelled
from hierface_core.progress import Progress


@dataclass(frozen=True)
class Partial:
    """A result a job yields before it ends (e.g. the frames labelled so far)."""

    value: Any


class WorkerSignals(QObject):
    """Signals of one :class:`Worker` (they arrive on the GUI thread).

    Signals
    -------
    progress(object)
        A :class:`~hierface_core.progress.Progress`.
    partial(object)
        The value of a :class:`Partial`.
    finished(object)
        The job's return value.
    error(object)
        The exception the job raised (``traceback_text`` attribute added).
    cancelled()
    done()
        Always last, after finished, error or cancelled.
    """

    progress = Signal(object)
    partial = Signal(object)
    finished = Signal(object)
    error = Signal(object)
    cancelled = Signal()
    done = Signal()


#: Niceness added to pool threads (Linux): under CPU contention the GUI thread goes first.
BACKGROUND_NICENESS = 5
_BASE_NICENESS = os.getpriority(os.PRIO_PROCESS, 0) if hasattr(os, "getpriority") else 0


def lower_thread_priority(increment: int = BACKGROUND_NICENESS) -> None:
    """Make the calling thread nicer (Linux threads have their own niceness; elsewhere a no-op)."""
    if increment <= 0 or not hasattr(os, "setpriority") or not hasattr(threading, "get_native_id"):
        return
    tid = threading.get_native_id()
    try:
        target = min(19, _BASE_NICENESS + increment)
        if os.getpriority(os.PRIO_PROCESS, tid) < target:
            os.setpriority(os.PRIO_PROCESS, tid, target)
    except OSError:
        pass


class Worker(QRunnable):
    """Run ``make_work()``'s generator on a pool thread (at a lower priority than the GUI)."""

    def __init__(self, make_work: Callable[[], Generator], name: str = "job"):
        super().__init__()
        self.setAutoDelete(False)
        self.name = name
        self.signals = WorkerSignals()
        self._make_work = make_work
        self._stop = threading.Event()
        self._done = threading.Event()

    def cancel(self) -> None:
        """Ask the job to stop at its next yield."""
        self._stop.set()

    @property
    def cancel_requested(self) -> bool:
        return self._stop.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the job has ended (True) or ``timeout`` seconds passed (False)."""
        return self._done.wait(timeout)

    def run(self) -> None:
        s = self.signals
        work = None
        lower_thread_priority()
        try:
            work = self._make_work()
            while True:
                if self._stop.is_set():
                    work.close()
                    s.cancelled.emit()
                    return
                item = next(work)
                if isinstance(item, Partial):
                    s.partial.emit(item.value)
                elif isinstance(item, Progress):
                    s.progress.emit(item)
        except StopIteration as stop:
            s.finished.emit(stop.value)
        except Cancelled:
            s.cancelled.emit()
        except Exception as exc:  # noqa: BLE001 - reported to the GUI, never lost on the pool thread
            exc.traceback_text = traceback.format_exc()
            s.error.emit(exc)
        finally:
            self._done.set()
            s.done.emit()


class WorkerPool(QObject):
    """A QThreadPool that keeps its running workers alive and can stop them all.

    Signals
    -------
    running_changed(bool)
        Some worker is (or no worker is any longer) running.
    """

    running_changed = Signal(bool)

    def __init__(self, max_threads: int = 1, parent: QObject | None = None):
        super().__init__(parent)
        self._pool = QThreadPool(self)
        self._pool.setMaxThreadCount(max_threads)
        self._workers: set[Worker] = set()

    @property
    def running(self) -> bool:
        return bool(self._workers)

    def start(self, worker: Worker) -> Worker:
        was = self.running
        self._workers.add(worker)
        worker.signals.done.connect(lambda w=worker: self._finished(w))
        self._pool.start(worker)
        if not was:
            self.running_changed.emit(True)
        return worker

    def _finished(self, worker: Worker) -> None:
        self._workers.discard(worker)
        if not self._workers:
            self.running_changed.emit(False)

    def cancel_all(self) -> None:
        for w in list(self._workers):
            w.cancel()

    def shutdown(self, timeout_ms: int = 10000) -> bool:
        """Cancel every worker and wait for the pool to empty."""
        self.cancel_all()
        return self._pool.waitForDone(timeout_ms)
