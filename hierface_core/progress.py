"""Progress reporting and cooperative cancel for long work.

Long operations are generators that ``yield`` :class:`Progress` and ``return`` their
result; :func:`run` drives one, passing each report to a callback and checking a cancel
flag between steps (the GUI's worker and the CLI both use it).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Generator, TypeVar

from .errors import Cancelled

T = TypeVar("T")


@dataclass(frozen=True)
class Progress:
    """One report: ``done`` of ``total`` steps of a named stage."""

    stage: str
    done: int
    total: int
    message: str = ""

    @property
    def fraction(self) -> float:
        return self.done / self.total if self.total else 1.0


Work = Generator[Progress, None, T]


def run(work: Work[T], on_progress: Callable[[Progress], None] | None = None,
        should_stop: Callable[[], bool] | None = None) -> T:
    """Drive ``work`` to completion; raises :class:`Cancelled` when ``should_stop()`` says so."""
    try:
        while True:
            report = next(work)
            if on_progress is not None:
                on_progress(report)
            if should_stop is not None and should_stop():
                work.close()
                raise Cancelled("stopped by the user; nothing was written")
    except StopIteration as stop:
        return stop.value


class ConsoleProgress:
    """Prints ``stage: done/total (eta)`` lines to a stream, at most ``interval`` seconds apart."""

    def __init__(self, stream, interval: float = 0.5):
        self.stream = stream
        self.interval = interval
        self._stage = None
        self._stage_start = 0.0
        self._last = 0.0

    def __call__(self, p: Progress) -> None:
        now = time.monotonic()
        if p.stage != self._stage:
            if self._stage is not None:
                self.stream.write("\n")
            self._stage, self._stage_start, self._last = p.stage, now, 0.0
        final = p.done >= p.total
        if not final and now - self._last < self.interval:
            return
        self._last = now
        elapsed = now - self._stage_start
        eta = ""
        if 0 < p.done < p.total and elapsed > 0.5:
            eta = f", about {elapsed * (p.total - p.done) / p.done:.0f} s left"
        msg = f" {p.message}" if p.message else ""
        self.stream.write(f"\r{p.stage}: {p.done}/{p.total}{eta}{msg}\033[K")
        if final:
            self.stream.write(f" ({elapsed:.1f} s)")
        self.stream.flush()

    def close(self) -> None:
        if self._stage is not None:
            self.stream.write("\n")
            self.stream.flush()
