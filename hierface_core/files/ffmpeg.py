"""The bundled ffmpeg: find it, start it so that it dies with hierface, summarise what it says.

Every ffmpeg process hierface starts goes through :func:`popen` or :func:`run`. On Linux
the child asks the kernel (``prctl(PR_SET_PDEATHSIG, SIGKILL)``, through util-linux's
``setpriv``) to be killed when its parent goes, so a hierface killed by SIGKILL (or the OOM killer) never leaves an
ffmpeg behind, still encoding or decoding for tens of seconds. The signal is tied
to the *thread* that started the child: start ffmpeg from a thread that outlives it
(the one that reads or writes its pipes), as every caller in hierface does.

ffmpeg's standard error is best sent to a temporary file (``tempfile.TemporaryFile``),
never to a pipe nobody reads while it runs: ffmpeg fills a 64 KB pipe within a second
on a damaged input and then waits for ever, and so does hierface. :func:`read_log`
reads such a file back (bounded), and :func:`summarise` turns the text into the one
line an error message carries plus the whole text for the error's ``details``.
"""

from __future__ import annotations

import contextlib
import functools
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import IO, Sequence

from hierface_core.errors import HierfaceError
from hierface_core.files.store import atomic_step

__all__ = ["DEFAULT_TIMEOUT_S", "MAX_LOG_BYTES", "ffmpeg_exe", "input_url", "popen", "read_log", "run", "summarise"]

#: Timeout of :func:`run`, seconds (a probe of a local file takes well under a second).
DEFAULT_TIMEOUT_S = 120.0
#: At most this many bytes of ffmpeg's output are read back (its first and last halves).
MAX_LOG_BYTES = 256 * 1024
#: Longest one-line summary, characters.
MAX_LINE_CHARS = 240

def input_url(path: str | os.PathLike) -> str:
    """``path`` as ffmpeg's input: absolute and with the file: protocol, so that a name starting with '-' or
    holding ':' is read as a file."""
    return "file:" + os.fspath(Path(path).absolute())


def ffmpeg_exe(error: type[HierfaceError] = HierfaceError) -> str:
    """Path of the ffmpeg executable (imageio-ffmpeg's, or ``$IMAGEIO_FFMPEG_EXE``).

    Parameters
    ----------
    error : type of HierfaceError
        What to raise when there is none (an AudioError for audio input, a VideoError
        for video, so that callers' handlers see their own kind of error).

    Raises
    ------
    error
        imageio-ffmpeg is not installed or has no ffmpeg for this platform.
    """
    try:
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError, OSError) as exc:  # pragma: no cover - depends on the install
        raise error(f"ffmpeg is not available ({exc}); reinstall hierface's dependencies "
                    "(pip install imageio-ffmpeg)") from None


@functools.cache
def _death_signal_prefix() -> tuple[str, ...]:
    """The command words that make the child get SIGKILL when its parent dies (Linux), else ``()``.

    util-linux's ``setpriv --pdeathsig KILL --`` sets ``PR_SET_PDEATHSIG`` and then
    executes the command in the same process (same pid). It is used instead of a
    ``preexec_fn``, because Python code run between ``fork`` and ``exec`` (the
    ``preexec_fn`` and every at-fork hook around it) swallows a Ctrl-C or SIGTERM that
    arrives then: CPython reports it as "Exception ignored" and the command goes on.
    With no ``preexec_fn`` the child is started by C code alone. Looked up once per
    process and tried once (an old setpriv without ``--pdeathsig`` fails the try).
    """
    if not sys.platform.startswith("linux"):
        return ()
    exe = shutil.which("setpriv")
    if exe is None:   # pragma: no cover - util-linux is part of every Debian and Ubuntu
        return ()
    prefix = (exe, "--pdeathsig", "KILL", "--")
    try:
        done = subprocess.run([*prefix, exe, "--version"], stdin=subprocess.DEVNULL,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=10)
    except (OSError, subprocess.SubprocessError):  # pragma: no cover - a broken setpriv
        return ()
    return prefix if done.returncode == 0 else ()


def popen(cmd: Sequence[str], **kw) -> subprocess.Popen:
    """Start ``cmd`` (an ffmpeg command line) as :class:`subprocess.Popen` does, dying with its parent.

    The child runs in its own process group, so a Ctrl-C at the terminal reaches
    hierface alone, which then stops the child itself (every caller kills its
    ffmpeg on the way out); a hierface killed outright takes the child with it
    (:func:`_death_signal_prefix`), once this returns (a hierface killed in the
    millisecond before may leave it running).

    Parameters
    ----------
    cmd : sequence of str
        The command, executable first (see :func:`ffmpeg_exe`).
    **kw
        :class:`subprocess.Popen` arguments; ``stdin`` defaults to ``DEVNULL`` (ffmpeg
        otherwise reads keys from the terminal). ``preexec_fn`` may not be given
        (see :func:`_death_signal_prefix`).

    Raises
    ------
    OSError
        The executable cannot be started (the caller turns this into its own error).
    """
    if "preexec_fn" in kw:
        raise TypeError("popen starts the child without a preexec_fn (a signal arriving in it is lost)")
    kw.setdefault("stdin", subprocess.DEVNULL)
    kw.setdefault("process_group", 0)
    prefix = _death_signal_prefix()
    proc = None
    try:
        with atomic_step():        # a stop waits until the child is started and handed back ...
            proc = subprocess.Popen([*prefix, *cmd], **kw)
            if prefix:
                _wait_for_exec(proc.pid, prefix[0])
    except BaseException:
        if proc is not None:       # ... or takes it with it: it would write on (an output's temporary)
            with contextlib.suppress(OSError):
                proc.kill()
            proc.wait()
        raise
    return proc


def _wait_for_exec(pid: int, wrapper: str, timeout_s: float = 5.0) -> None:
    """Wait until the child runs its command, no longer ``wrapper`` (setpriv sets the death signal, then
    executes the command): from then on the child dies with this process. About a millisecond."""
    link = f"/proc/{pid}/exe"
    wrapper = os.path.realpath(wrapper)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            if os.readlink(link) != wrapper:
                return
        except OSError:          # it has already ended (or /proc is not there): nothing to wait for
            return
        time.sleep(0.0002)


def run(cmd: Sequence[str], *, timeout: float | None = DEFAULT_TIMEOUT_S, **kw) -> subprocess.CompletedProcess:
    """Run ``cmd`` to its end as :func:`subprocess.run` does (never ``check``), dying with its parent.

    Parameters
    ----------
    cmd : sequence of str
    timeout : float or None
        Seconds; when they pass the process is killed and ``subprocess.TimeoutExpired``
        raised. None waits for ever (only for work whose length the caller bounds).
    **kw
        :class:`subprocess.Popen` arguments (see :func:`popen`). Output sent to
        ``PIPE`` is collected by ``communicate``, so a full pipe never stalls it.

    Returns
    -------
    subprocess.CompletedProcess
        ``stdout`` and ``stderr`` are bytes for ``PIPE``, else None.
    """
    with popen(cmd, **kw) as proc:
        try:
            out, err = proc.communicate(timeout=timeout)
        except BaseException:        # TimeoutExpired, KeyboardInterrupt: never leave it running
            proc.kill()
            proc.wait()
            raise
        return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def read_log(fh: IO[bytes], limit: int = MAX_LOG_BYTES) -> str:
    """The text of a (temporary) file ffmpeg wrote its standard error to, at most ``limit`` bytes.

    A longer log (a damaged input makes ffmpeg repeat an error per packet) gives its
    first and last ``limit / 2`` bytes with a line saying how much was left out. The
    file is read from its start whatever its position; errors reading it give "".
    """
    try:
        fh.flush()
        size = fh.seek(0, os.SEEK_END)
        fh.seek(0)
        if size <= limit:
            data = fh.read(limit)
        else:
            half = limit // 2
            head = fh.read(half)
            fh.seek(size - half)
            tail = fh.read(half)
            data = head + f"\n[... {size - 2 * half} bytes of ffmpeg output left out ...]\n".encode() + tail
    except (OSError, ValueError):
        return ""
    return data.decode("utf-8", "replace")


#: ``[aist#0:0/none @ 0x55...]``-style prefixes and ``x264 [error]:``.
_PREFIX_RE = re.compile(r"^(?:\s*\[[^\]]*\]\s*)+|^\s*x264 \[\w+\]:\s*")
#: Lines that say only that something earlier failed.
_GENERIC = (
    "error opening input file", "error opening output file", "error opening input files",
    "error opening output files", "conversion failed", "last message repeated",
    "task finished with error code", "terminating thread with return code",
    "nothing was written into output file", "exiting normally", "error while filtering",
    "error sending frames to consumers", "could not open encoder before eof",
)


def summarise(stderr_text: str) -> tuple[str, str]:
    """One short line for an error message, and the whole text for its ``details``.

    Parameters
    ----------
    stderr_text : str
        What ffmpeg wrote to standard error.

    Returns
    -------
    one_line : str
        The first line that names a cause, with ffmpeg's ``[component @ 0x...]`` prefixes
        removed, at most :data:`MAX_LINE_CHARS` characters; lines that only repeat
        that something failed ("Conversion failed!", "Error opening output files") are
        used only when there is nothing else. ``"no message"`` for empty text.
    details : str
        ``stderr_text`` with surrounding blank space removed.
    """
    details = (stderr_text or "").strip()
    first_generic = ""
    for raw in details.splitlines():
        line = _PREFIX_RE.sub("", raw).strip()
        if not line:
            continue
        low = line.lower()
        if low.startswith(_GENERIC):
            first_generic = first_generic or line
            continue
        return _shorten(line), details
    return _shorten(first_generic) if first_generic else "no message", details


def _shorten(line: str) -> str:
    line = " ".join(line.split())
    return line if len(line) <= MAX_LINE_CHARS else line[:MAX_LINE_CHARS - 3].rstrip() + "..."
