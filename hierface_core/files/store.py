"""Atomic file output and bounded reading: every file hierface writes, and every file it reads, goes through here.

Every file hierface writes is first written to a hidden temporary file in the
same folder (its name never starts with the output's name) and then moved over the
target with :func:`os.replace`: an existing output is either replaced whole or left
untouched, and after a failure nothing named like the output is left behind. What a command may replace is
:mod:`hierface_core.files.outputs`; the model folder's format is :mod:`hierface_core.files.model_file`.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import shutil
import signal
import stat
import sys
import tempfile
import threading
import time
import warnings
import zipfile
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from hierface_core.errors import HierfaceError, OutputError

TMP_PREFIX = ".hierface-tmp-"  # then the writer's pid: see _temp_prefix


#: Largest JSON document hierface reads (a landmark file of 4 hours of video is about 300 MB).
MAX_JSON_BYTES = 512 * 1024 * 1024


def regular_file_stat(path: str | os.PathLike, error: type[HierfaceError] = HierfaceError,
                      what: str = "file") -> os.stat_result:
    """``os.stat`` of ``path``, or ``error`` if it is missing, a folder, or not a regular file.

    ``stat`` never blocks, so a FIFO (which would block an ``open`` until a writer appears)
    or a device such as ``/dev/zero`` (which never ends) is refused before anything reads it.
    """
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise error(f"{what} not found: {path}") from None
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    if stat.S_ISDIR(st.st_mode):
        raise error(f"{path} is a folder; a {what} was expected")
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{path} is not a regular file (a device, pipe or socket); a {what} was expected")
    return st


def read_bytes_bounded(path: str | os.PathLike, limit: int, error: type[HierfaceError] = HierfaceError,
                       what: str = "file") -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes, or ``error`` naming the file.

    Devices (``/dev/zero``), FIFOs, sockets and folders are refused without opening them
    (opening a FIFO blocks until a writer appears), and a file that grows past ``limit``
    while it is read is refused too: a reader never runs without end.

    Raises
    ------
    error
        Missing, not a regular file, larger than ``limit``, or unreadable.
    """
    path = Path(path)
    st = regular_file_stat(path, error, what)
    if st.st_size > limit:
        raise error(f"{path} is {st.st_size / 1e6:.0f} MB; a {what} is at most {limit / 1e6:.0f} MB")
    try:
        with open(path, "rb") as fh:
            data = fh.read(limit + 1)
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    if len(data) > limit:
        raise error(f"{path} grew past {limit / 1e6:.0f} MB while it was read; a {what} is at most that")
    return data


def _no_constant(name: str):
    raise ValueError(f"it holds {name}, which JSON does not allow")


def parse_json_bounded(data: bytes, path: str | os.PathLike, error: type[HierfaceError] = HierfaceError,
                       what: str = "file", *, strict: bool = False):
    """``json.loads`` of UTF-8 ``data`` with every failure as ``error`` naming ``path``.

    Numbers of more than 4300 digits, nesting deep enough to exhaust the parser's
    recursion and invalid UTF-8 are errors of the file, as a syntax error is; with
    ``strict``, so are ``NaN`` and ``Infinity`` (which Python reads and JSON does not allow).
    """
    try:
        return json.loads(data.decode("utf-8"), parse_constant=_no_constant if strict else None)
    except UnicodeDecodeError as exc:
        raise error(f"{path} is not a readable {what}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise error(f"{path} is not a readable {what}: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
    except RecursionError:
        raise error(f"{path} is not a readable {what}: nested too deeply") from None
    except ValueError as exc:   # e.g. an integer of more than 4300 digits
        raise error(f"{path} is not a readable {what}: {exc}") from None


def finite_json(value):
    """``value`` (parsed JSON) with every NaN or infinite number made None, so that it is strict JSON."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_json(v) for k, v in value.items()}
    if isinstance(value, list):
        return [finite_json(v) for v in value]
    return value


def _default_permissions(path: Path, *, directory: bool = False) -> None:
    """Give a temporary file the permissions a new file gets (mkstemp/mkdtemp make 0600/0700)."""
    umask = os.umask(0)
    os.umask(umask)
    with contextlib.suppress(OSError):
        os.chmod(path, (0o777 if directory else 0o666) & ~umask)


#: Temporaries older than this whose writer cannot be identified are stale (seconds).
STALE_AFTER_S = 24 * 3600


def _temp_prefix() -> str:
    """``.hierface-tmp-PID-``: the writer's process id, so that a later run can tell a dead writer's leftovers."""
    return f"{TMP_PREFIX}{os.getpid()}-"


def _writer_alive(name: str) -> bool | None:
    """Whether the process that made temporary ``name`` is running (None: the name holds no pid)."""
    rest = name[len(TMP_PREFIX):]
    pid_text, sep, _ = rest.partition("-")
    if not sep or not pid_text.isdigit():
        return None
    pid = int(pid_text)
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError:
        return None
    return True


def clear_stale_temporaries(folder: str | os.PathLike) -> list[Path]:
    """Remove the ``.hierface-tmp-*`` files and folders in ``folder`` whose writer is gone.

    A temporary carries its writer's process id; it is stale when that process no longer
    runs (it was killed, by SIGKILL or a power cut, before it could clean up). Names without
    a process id (older hierface versions) are stale after :data:`STALE_AFTER_S`. Returns
    the paths removed; errors (a read-only folder) are ignored.
    """
    folder = Path(folder)
    removed: list[Path] = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    now = time.time()
    for entry in entries:
        if not entry.name.startswith(TMP_PREFIX):
            continue
        alive = _writer_alive(entry.name)
        if alive:
            continue
        if alive is None:
            with contextlib.suppress(OSError):
                if now - entry.stat(follow_symlinks=False).st_mtime < STALE_AFTER_S:
                    continue
        path = Path(entry.path)
        with contextlib.suppress(OSError):
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(path)
            else:
                path.unlink()
            removed.append(path)
    return removed


def _output_folder(target: Path) -> Path:
    """The folder ``target`` goes in, created if needed; OutputError if it cannot be."""
    folder = target.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the folder {folder} for {target.name}: {exc.strerror or exc}") from None
    return folder


class _Steps(threading.local):
    """Steps a stop signal waits for, per thread, and the temporaries this process has made and not yet removed.

    Creating a temporary (and noting it) and putting an output in place (the rename or the
    swap of two folders, the fsync of the folder, the removal of an old folder) each run as
    one step: a stop signal's handler that asks :func:`in_atomic_step` defers the signal with
    :func:`defer_signal`, and it is raised again when the step ends. So an output is replaced
    whole or not at all, a stopped command knows what it had already written
    (:data:`committed`), and :func:`remove_temporaries` finds every temporary it leaves.

    The steps are counted per thread: a signal's handler runs in the main thread and
    interrupts only it, so only the main thread's own steps make it wait. (Counted for
    every thread, a worker's step deferred the main thread's signal to the worker, which
    raised it on itself, and a main thread waiting on that worker never woke: an
    ``evaluate`` hung for good.)
    """

    depth = 0
    deferred: int | None = None


_steps = _Steps()


#: The temporaries made and not yet put in place or removed (every thread's).
_live: set[Path] = set()


#: Outputs put in place by this process, oldest first (cleared by the CLI when a command starts).
committed: list[Path] = []


def in_atomic_step() -> bool:
    """Whether this thread runs a step a stop signal should wait for (see :func:`defer_signal`)."""
    return _steps.depth > 0


def defer_signal(signum: int) -> None:
    """Raise ``signum`` again when this thread's step ends (the first one deferred wins)."""
    if _steps.deferred is None:
        _steps.deferred = signum


@contextlib.contextmanager
def atomic_step() -> Iterator[None]:
    """A step a stop signal waits for (the CLI's handler defers it): the signal is raised when the step ends."""
    _steps.depth += 1
    try:
        yield
    finally:
        _steps.depth -= 1
        if _steps.depth == 0 and _steps.deferred is not None:
            signum, _steps.deferred = _steps.deferred, None
            signal.raise_signal(signum)


@contextlib.contextmanager
def _commit(target: Path, tmp_path: Path) -> Iterator[None]:
    """The step that puts ``tmp_path`` in place as ``target``."""
    with atomic_step():
        yield
        _live.discard(tmp_path)
        committed.append(target)


def remove_temporaries() -> list[Path]:
    """Remove every temporary this process made and has not yet put in place or removed; return them.

    The command line calls it when a stop signal ends a command: a temporary whose removal
    the signal cut short (or that it caught before its writer could note it) goes too.
    """
    removed = []
    for path in sorted(_live):
        _live.discard(path)
        try:
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            else:
                path.unlink()
        except FileNotFoundError:
            continue
        except OSError:
            pass
        removed.append(path)
    return removed


def new_temp_file(folder: str | os.PathLike, suffix: str = "") -> Path:
    """A new empty hidden temporary file in ``folder`` (``.hierface-tmp-PID-*``), with default permissions.

    Raises
    ------
    OutputError
        The folder is not writable (or not a folder).
    """
    folder = Path(folder)
    clear_stale_temporaries(folder)
    with atomic_step():
        try:
            fd, tmp = tempfile.mkstemp(prefix=_temp_prefix(), suffix=suffix, dir=folder)
        except OSError as exc:
            raise OutputError(f"cannot write in {folder}: {exc.strerror or exc}") from None
        path = Path(tmp)
        _live.add(path)
        os.close(fd)
    _default_permissions(path)
    return path


def new_temp_dir(folder: str | os.PathLike) -> Path:
    """A new empty hidden temporary folder in ``folder`` (see :func:`new_temp_file`)."""
    folder = Path(folder)
    clear_stale_temporaries(folder)
    with atomic_step():
        try:
            path = Path(tempfile.mkdtemp(prefix=_temp_prefix(), dir=folder))
        except OSError as exc:
            raise OutputError(f"cannot write in {folder}: {exc.strerror or exc}") from None
        _live.add(path)
    _default_permissions(path, directory=True)
    return path


def fsync_path(path: str | os.PathLike, *, directory: bool = False) -> None:
    """Flush a file's (or a folder's entries') data to disk."""
    flags = os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0)
    try:
        fd = os.open(path, flags)
    except OSError:
        return
    try:
        with contextlib.suppress(OSError):
            os.fsync(fd)
    finally:
        os.close(fd)


def _replace(src: Path, dst: Path) -> None:
    try:
        os.replace(src, dst)
    except IsADirectoryError:
        raise OutputError(f"{dst} is a folder; give a file name for the output") from None
    except OSError as exc:
        raise OutputError(f"cannot write {dst}: {exc.strerror or exc}") from None


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike, *, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary file path beside ``target``; on success flush it to disk and move it over ``target``.

    On any exception (including KeyboardInterrupt) the temporary file is removed and
    ``target`` is untouched. The temporary is fsynced before the rename and the folder
    after it, so that after a crash ``target`` is the old file or the whole new one.

    Raises
    ------
    OutputError
        ``target`` is a folder, or its folder cannot be written.
    """
    target = Path(target)
    if target.is_dir():
        raise OutputError(f"{target} is a folder; give a file name for the output")
    folder = _output_folder(target)
    suffix = target.suffix if suffix is None else suffix
    tmp_path = new_temp_file(folder, suffix)
    try:
        yield tmp_path
        fsync_path(tmp_path)
        with _commit(target, tmp_path):
            _replace(tmp_path, target)
            fsync_path(folder, directory=True)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        _live.discard(tmp_path)
        raise


def _exchange(a: Path, b: Path) -> bool:
    """Swap two existing paths in one atomic step (Linux ``renameat2(RENAME_EXCHANGE)``); False if unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    at_fdcwd, rename_exchange = -100, 2
    rc = fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange)
    return rc == 0


def _swap_folder(tmp_path: Path, target: Path, replaceable: Callable[[Path], bool] | None = None) -> None:
    """Move folder ``tmp_path`` to ``target``, replacing the folder there with no moment without one.

    Where the file system can exchange two names atomically the old and new folders
    swap names in one step; elsewhere the old folder is first renamed to
    ``.hierface-tmp-PID-old-NAME``, which :func:`recover_swapped_folder` puts back if
    the process dies before the new one is in place.
    """
    if not target.exists():
        _replace(tmp_path, target)
        return
    if not target.is_dir():
        raise OutputError(f"{target} exists and is not a folder; choose another output name")
    if replaceable is not None and any(True for _ in target.iterdir()) and not replaceable(target):
        raise OutputError(f"{target} is a folder hierface did not write; it was left as it is. "
                          "Choose a new output name")
    if _exchange(tmp_path, target):
        shutil.rmtree(tmp_path, ignore_errors=True)   # now the old folder
        return
    old = target.parent / f"{_temp_prefix()}old-{target.name}"
    os.replace(target, old)
    try:
        os.replace(tmp_path, target)
    except BaseException:
        os.replace(old, target)
        raise
    shutil.rmtree(old, ignore_errors=True)


def recover_swapped_folder(target: str | os.PathLike) -> bool:
    """Put back a folder left aside by a swap that was killed half-way (see :func:`_swap_folder`)."""
    target = Path(target)
    if target.exists():
        return False
    with contextlib.suppress(OSError):
        for entry in os.scandir(target.parent):
            if entry.name.startswith(TMP_PREFIX) and entry.name.endswith(f"-old-{target.name}") \
                    and entry.is_dir() and not _writer_alive(entry.name):
                os.replace(entry.path, target)
                return True
    return False


@contextlib.contextmanager
def atomic_dir(target: str | os.PathLike, *, replaceable: Callable[[Path], bool] | None = None
               ) -> Iterator[Path]:
    """Like :func:`atomic_path` for a folder: yields an empty temporary folder.

    Its files are fsynced (and the folder) before it replaces ``target``. An existing
    non-empty ``target`` is replaced only if ``replaceable(target)`` (default: always);
    otherwise OutputError, and ``target`` is untouched.
    """
    target = Path(target)
    folder = _output_folder(target)
    tmp_path = new_temp_dir(folder)
    try:
        yield tmp_path
        for p in tmp_path.rglob("*"):
            if p.is_file():
                fsync_path(p)
        fsync_path(tmp_path, directory=True)
        with _commit(target, tmp_path):
            _swap_folder(tmp_path, target, replaceable)
            fsync_path(folder, directory=True)
    except BaseException:
        shutil.rmtree(tmp_path, ignore_errors=True)
        _live.discard(tmp_path)
        raise


def json_format(path: Path, limit: int):
    """The ``"format"`` field of the JSON object in ``path``, or None when it is unreadable or not an object."""
    try:
        doc = json.loads(read_bytes_bounded(path, limit).decode("utf-8"))
    except (HierfaceError, ValueError, RecursionError):
        return None
    return doc.get("format") if isinstance(doc, dict) else None


def atomic_write_bytes(target: str | os.PathLike, data: bytes) -> None:
    with atomic_path(target) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())


def atomic_write_text(target: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(target, text.encode("utf-8"))


def file_sha256(path: str | os.PathLike, *, limit: int | None = None) -> str:
    """Hex SHA-256 of a file (of its first ``limit`` bytes if given)."""
    h = hashlib.sha256()
    remaining = limit
    with open(path, "rb") as fh:
        while True:
            n = 1 << 20 if remaining is None else min(1 << 20, remaining)
            if n == 0:
                break
            chunk = fh.read(n)
            if not chunk:
                break
            h.update(chunk)
            if remaining is not None:
                remaining -= len(chunk)
    return h.hexdigest()


def check_stored_members(zf: zipfile.ZipFile, file_size: int) -> dict[str, zipfile.ZipInfo]:
    """The members of an ``.npz`` by name, each checked before any is read.

    Every member must be stored uncompressed (as :func:`numpy.savez` writes them) and the
    members' declared sizes must add up to no more than the file's own: a tampered archive
    (a zip bomb) can then never make a reader inflate or allocate more than the file holds.

    Raises
    ------
    ValueError
        Naming the first bad member (the caller adds the file and its error type).
    """
    infos = zf.infolist()
    if len(infos) > 100_000:
        raise ValueError(f"it holds {len(infos)} members; not a hierface archive")
    total = 0
    for info in infos:
        if info.compress_type != zipfile.ZIP_STORED:
            raise ValueError(f"member {info.filename[:40]!r} is compressed; hierface writes stored arrays, "
                             "so this file was altered")
        total += info.file_size
        if info.file_size != info.compress_size or info.file_size > file_size or total > file_size:
            raise ValueError(f"member {info.filename[:40]!r} declares {info.file_size} bytes, larger than the "
                             f"{file_size}-byte file")
    return {info.filename: info for info in infos}


def read_npy_header(fh, name: str) -> tuple[tuple[int, ...], bool, np.dtype]:
    """``(shape, fortran_order, dtype)`` of the ``.npy`` stream ``fh``, which is left at the data's start.

    Raises
    ------
    ValueError
        A damaged header: numpy's parser raises many kinds (SyntaxError, TokenError, ...), all
        reported as one.
    """
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")      # a damaged header's text may warn as it is parsed
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
            elif version in ((2, 0), (3, 0)):
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
            else:
                raise ValueError(f".npy format version {version} is not one numpy.savez writes")
    except zipfile.BadZipFile:
        raise
    except Exception as exc:   # noqa: BLE001 - see the docstring
        raise ValueError(f"{name}: the .npy header is damaged ({type(exc).__name__}: {exc})") from None
    if any(int(n) < 0 for n in shape):
        raise ValueError(f"{name} has a negative dimension")
    return tuple(int(n) for n in shape), bool(fortran), dtype
