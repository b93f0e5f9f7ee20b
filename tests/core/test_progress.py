"""ConsoleProgress: plain lines for files and pipes, a one-line display on a terminal, a safe close()."""

from __future__ import annotations

import io
import re
from types import SimpleNamespace

import pytest

from hierface_core import progress as progress_mod
from hierface_core.progress import ConsoleProgress, Progress


class Recording(io.StringIO):
    """A non-terminal stream that keeps every write() separately."""

    def __init__(self):
        super().__init__()
        self.writes: list[str] = []

    def write(self, text):
        self.writes.append(text)
        return super().write(text)


class FakeTTY(Recording):
    def isatty(self):
        return True


class WriteOnly:
    """A stream with no isatty() at all (some wrappers and loggers are like this)."""

    def __init__(self):
        self.text = ""

    def write(self, text):
        self.text += text

    def flush(self):
        pass


@pytest.fixture
def clock(monkeypatch):
    """A settable monotonic clock, so rate limits are tested without sleeping."""
    now = SimpleNamespace(t=1000.0)
    monkeypatch.setattr(progress_mod, "time", SimpleNamespace(monotonic=lambda: now.t))
    return now


def _counts(lines):
    """The ``done/total`` of each report line."""
    return [re.search(r": (\d+/\d+)", ln).group(1) for ln in lines]


def _feed(p, clock, stage, total, step_s):
    """Report 0..total of ``stage``, ``step_s`` seconds apart."""
    for done in range(total + 1):
        p(Progress(stage, done, total, f"frame {done}"))
        clock.t += step_s


def test_non_tty_stream_gets_plain_newline_terminated_lines(clock):
    out = Recording()
    p = ConsoleProgress(out)
    _feed(p, clock, "train", 20, 0.5)   # 10 s of reports, 2 every second
    _feed(p, clock, "render", 3, 0.5)
    p.close()
    text = out.getvalue()
    assert "\r" not in text and "\x1b" not in text
    assert out.writes and all(w.endswith("\n") and w.count("\n") == 1 for w in out.writes)
    lines = text.splitlines()
    # At most one line per 2 s per stage: train at 0, 2, 4, 6, 8 s and its final line at 10 s;
    # render starts its own limit (first line at once) and ends with its final line.
    assert _counts(lines) == ["0/20", "4/20", "8/20", "12/20", "16/20", "20/20",
                                                  "0/3", "3/3"]
    assert lines[5].endswith("(10.0 s)") and lines[-1].endswith("(1.5 s)")


def test_stream_without_isatty_is_treated_as_plain(clock):
    out = WriteOnly()
    p = ConsoleProgress(out)
    _feed(p, clock, "fit", 2, 3.0)
    p.close()
    assert "\r" not in out.text and "\x1b" not in out.text
    assert out.text.splitlines() == ["fit: 0/2 frame 0", "fit: 1/2, about 3 s left frame 1",
                                     "fit: 2/2 frame 2 (6.0 s)"]
    assert out.text.endswith("\n")


def test_closed_stream_is_not_a_tty():
    s = io.StringIO()
    s.close()  # isatty() now raises ValueError
    assert progress_mod._is_tty(s) is False


def test_tty_keeps_the_one_line_updating_display(clock):
    out = FakeTTY()
    p = ConsoleProgress(out)
    assert p.tty and p.interval == 0.5
    _feed(p, clock, "train", 4, 0.5)
    reports = [w for w in out.writes if w.startswith("\r")]
    assert len(reports) == 5  # every report 0.5 s apart is shown
    assert all(w.endswith("\x1b[K") and "\n" not in w for w in reports)
    assert "\n" not in out.getvalue()  # the stage's line is rewritten in place, never scrolled
    assert reports[-1] == "\rtrain: 4/4 frame 4 (2.0 s)\x1b[K"
    p(Progress("render", 0, 2))
    assert out.getvalue().count("\n") == 1  # a new stage keeps the previous stage's last line
    p.close()
    assert out.getvalue().endswith("\x1b[K\n")


def test_tty_rate_limits_but_always_shows_the_final_report(clock):
    out = FakeTTY()
    p = ConsoleProgress(out)
    _feed(p, clock, "warp", 10, 0.125)  # 8 reports a second, 2 shown (0.5 s apart)
    shown = [w for w in out.writes if w.startswith("\r")]
    assert _counts(shown) == ["0/10", "4/10", "8/10", "10/10"]


def test_close_is_idempotent_and_ends_the_terminal_line_before_an_error(clock):
    out = FakeTTY()
    p = ConsoleProgress(out)
    p(Progress("render", 3, 10))
    p.close()
    p.close()
    assert out.getvalue().count("\n") == 1
    out.write("hierface: error: disk full\n")  # what the CLI prints after its finally: close()
    p.close()
    assert out.getvalue().endswith("\x1b[K\nhierface: error: disk full\n")
    assert out.getvalue().count("\n") == 2


def test_close_writes_nothing_when_nothing_is_open(clock):
    for out in (FakeTTY(), Recording()):
        p = ConsoleProgress(out)
        p.close()
        p.close()
        assert out.getvalue() == ""
    out = Recording()
    p = ConsoleProgress(out)
    _feed(p, clock, "fit", 1, 1.0)
    before = out.getvalue()
    p.close()
    p.close()
    assert out.getvalue() == before  # plain lines already end in "\n": no blank lines added


def test_reports_after_close_start_a_fresh_terminal_line(clock):
    out = FakeTTY()
    p = ConsoleProgress(out)
    p(Progress("render", 1, 4))
    p.close()
    clock.t += 1.0
    p(Progress("render", 2, 4))
    p.close()
    assert out.getvalue().split("\n") == ["\rrender: 1/4\x1b[K", "\rrender: 2/4, about 1 s left\x1b[K", ""]
