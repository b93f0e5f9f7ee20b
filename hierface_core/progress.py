"""Progress reporting and cooperative cancel for long work.

Long operations are generators that ``yield`` :class:`Progress` and ``return`` their
result; :func:`run` drives one, passing each report to a callback and checking a cancel
flag between steps (the GUI's worker and the CLI both use it).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Generator, TypeVar

from hierface_core.errors import Cancelled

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
    """Prints ``stage: done/total (eta)`` reports to a stream.

    On a terminal one line per stage is rewritten in place (``\\r`` ... erase to the end of the
    line), at most ``interval`` seconds apart (0.5 s unless given). Anything else (a log file, a
    pipe, ``io.StringIO``) gets plain lines instead, since carriage returns and ANSI codes there are
    only noise: one line per report, each ending in a newline, at most one every ``interval``
    seconds per stage (2 s unless given) plus the stage's final line.

    Call :meth:`close` before printing anything else to the stream (an error, a warning): it ends
    a half-written terminal line so the message starts on its own line. It is idempotent, and
    reports may follow it (they start a fresh line).
    """

    TTY_INTERVAL = 0.5
    PLAIN_INTERVAL = 2.0

    def __init__(self, stream, interval: float | None = None):
        self.stream = stream
        self.tty = _is_tty(stream)
        if interval is None:
            interval = self.TTY_INTERVAL if self.tty else self.PLAIN_INTERVAL
        self.interval = interval
        self._stage = None
        self._stage_start = 0.0
        self._last = float("-inf")
        self._open = False  # a terminal line is on screen without its newline yet

    def __call__(self, p: Progress) -> None:
        now = time.monotonic()
        if p.stage != self._stage:
            self._end_line()  # each stage keeps its last line on screen
            self._stage, self._stage_start, self._last = p.stage, now, float("-inf")
        final = p.done >= p.total
        if not final and now - self._last < self.interval:
            return
        self._last = now
        elapsed = now - self._stage_start
        eta = ""
        if 0 < p.done < p.total and elapsed > 0.5:
            eta = f", about {elapsed * (p.total - p.done) / p.done:.0f} s left"
        msg = f" {p.message}" if p.message else ""
        took = f" ({elapsed:.1f} s)" if final else ""
        text = f"{p.stage}: {p.done}/{p.total}{eta}{msg}{took}"
        if self.tty:
            # The final line stays open too: the next stage or close() ends it.
            self.stream.write(f"\r{text}\033[K")
            self._open = True
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End the current terminal line, if one is open; safe to call any number of times."""
        self._end_line()

    def _end_line(self) -> None:
        if self._open:
            self._open = False  # first, so a failing write is not retried by a later close()
            self.stream.write("\n")
            self.stream.flush()


def _is_tty(stream) -> bool:
    """Whether ``stream`` is a terminal; streams without ``isatty`` (or closed ones) are not."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False
