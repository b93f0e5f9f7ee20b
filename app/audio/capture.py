"""The microphone: an input stream whose callback only queues blocks, and a recorder that writes them to a WAV.

:class:`Capture`'s callback copies each block (mixed down to mono) into a queue with its times and
returns: anything slow (analysis, rendering, writing a file) runs on the thread that drains the queue
(:meth:`Capture.read` from a GUI timer, :meth:`Capture.read_blocking` from a worker).

:class:`Recorder` writes a capture's blocks into a hidden temporary WAV (``.hierface-tmp-PID-*.wav``,
:func:`hierface_core.files.store.new_temp_file`) each time it is polled, so memory does not grow with the
recording; :meth:`Recorder.keep` moves the file into place atomically (never over a file hierface did
not write), :meth:`Recorder.discard` deletes it.
"""

from __future__ import annotations

import contextlib
import math
import os
import queue
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hierface_core.errors import OutputError
from hierface_core.files.outputs import WRITTEN_BY, check_outputs
from hierface_core.files.store import atomic_path, fsync_path, new_temp_file

from .backend import AudioBackend, Stream

#: The level :meth:`Recorder.poll` reports is the peak of this much of the newest audio (s).
LEVEL_WINDOW_S = 0.05


@dataclass(frozen=True)
class CapturedBlock:
    """One block from the microphone.

    Attributes
    ----------
    samples : (n,) float32 array
        Mono (the mean of the device's channels), a copy owned by the block.
    adc_time : float
        When the first sample was captured (``time.inputBufferAdcTime``, the stream's clock, s).
    arrival_time : float
        When the callback delivered it (``time.currentTime``: the backend's :meth:`~AudioBackend.now`
        at that moment, s).
    index : int
        Sample index of the first sample since :meth:`Capture.start`.
    """

    samples: np.ndarray
    adc_time: float
    arrival_time: float
    index: int


def _same_filesystem(path: Path, folder: Path) -> bool:
    """Whether ``path`` can be renamed into ``folder`` (one file system: the rename is atomic)."""
    return os.stat(path).st_dev == os.stat(folder).st_dev


def _dbfs(peak: float) -> float:
    return 20.0 * math.log10(peak) if peak > 0 else float("-inf")


class Capture:
    """An input stream that queues its blocks.

    Parameters
    ----------
    backend : AudioBackend
    device : int, optional
        The input device's index; None: the system's default input.
    rate : int
        Hz.
    blocksize : int
        Samples per block (160 = 10 ms at 16 kHz).
    latency : float or str, optional
        The input buffering asked of PortAudio (s, or "low"/"high"; None: PortAudio's default).

    The stream opens on :meth:`start`, which raises :class:`~app.audio.backend.AudioDeviceError` when
    there is no input device or it cannot open.
    """

    def __init__(self, backend: AudioBackend, *, device: int | None = None, rate: int = 16000,
                 blocksize: int = 160, latency: float | str | None = None):
        if int(rate) < 1 or int(blocksize) < 1:
            raise ValueError("rate and blocksize must be positive")
        self.backend = backend
        self.device = device
        self.rate = int(rate)
        self.blocksize = int(blocksize)
        self.latency = latency
        self._queue: queue.SimpleQueue[CapturedBlock] = queue.SimpleQueue()
        self._stream: Stream | None = None
        self._stopping = False
        self._n = 0
        self._overruns = 0
        self._error: str | None = None
        self._latency: float | None = None

    # ------------------------------------------------------------------ audio thread
    def _callback(self, indata: np.ndarray, frames: int, time, status) -> None:
        if status.input_overflow:
            self._overruns += 1
        if indata.shape[1] == 1:
            mono = indata[:, 0].copy()
        else:
            mono = indata.mean(axis=1, dtype=np.float32)
        arrival = float(time.currentTime)
        if arrival <= 0.0:
            arrival = self.backend.now()
        adc = float(time.inputBufferAdcTime)
        if adc <= 0.0:          # a host API that does not say: the block ended on arrival
            adc = arrival - frames / self.rate
        self._queue.put(CapturedBlock(mono, adc, arrival, self._n))
        self._n += frames

    def _finished(self) -> None:
        if self._stopping:
            return
        self._error = (f"the input device (microphone) stopped (disconnected?) after {self._n / self.rate:.1f} s; "
                       "choose another in Devices and start again")

    # ------------------------------------------------------------------ control
    def start(self) -> None:
        """Open the stream if needed and start capturing (indices and the queue start afresh).

        Raises
        ------
        AudioDeviceError
            No input device, or it cannot be opened or started.
        """
        s = self._stream
        if s is not None and s.active:
            return
        if s is not None and (s.lost or s.closed):
            self._close_stream()
            s = None
        if s is None:
            s = self._open()
            self._stream = s
            self._latency = float(s.latency)
        self._queue = queue.SimpleQueue()
        self._n = 0
        self._error = None
        self._stopping = False
        s.start()

    def _open(self) -> Stream:
        kwargs = dict(device=self.device, rate=self.rate, blocksize=self.blocksize,
                      callback=self._callback, finished_callback=self._finished)
        if self.latency is not None:
            kwargs["latency"] = self.latency
        return self.backend.open_mono("input", **kwargs)

    def stop(self) -> None:
        """Stop capturing (what arrived stays readable); the stream stays open for :meth:`start`."""
        s = self._stream
        if s is None:
            return
        self._stopping = True
        s.stop()

    def _close_stream(self) -> None:
        s, self._stream = self._stream, None
        if s is not None:
            self._stopping = True
            s.stop()
            s.close()

    def close(self) -> None:
        """Stop and release the device."""
        self._close_stream()

    def read(self) -> list[CapturedBlock]:
        """The blocks that have arrived since the last read, oldest first (never waits)."""
        out = []
        q = self._queue
        while True:
            try:
                out.append(q.get_nowait())
            except queue.Empty:
                return out

    def read_blocking(self, timeout: float) -> list[CapturedBlock]:
        """Wait up to ``timeout`` seconds for a block, then return it and every other one arrived ([] on timeout)."""
        q = self._queue
        try:
            first = q.get(timeout=timeout)
        except queue.Empty:
            return []
        return [first] + self.read()

    # ------------------------------------------------------------------ state
    @property
    def running(self) -> bool:
        s = self._stream
        return s is not None and s.active

    @property
    def overruns(self) -> int:
        """Blocks the device reported input lost before (the system was busy) since the capture was made."""
        return self._overruns

    @property
    def error(self) -> str | None:
        """Set when the device stopped by itself (disconnected?): what happened and what to do."""
        return self._error

    @property
    def latency_s(self) -> float | None:
        """The input latency PortAudio reports for the (last) stream, s; None before the first start."""
        return self._latency

    @property
    def n_samples(self) -> int:
        """Samples received since :meth:`start`."""
        return self._n

    @property
    def stream(self) -> Stream | None:
        return self._stream


class Recorder:
    """Records a :class:`Capture` into a temporary WAV, block by block as :meth:`poll` drains it.

    Parameters
    ----------
    capture : Capture
        Started by :meth:`start` (if it is not running already).
    subtype : str
        soundfile's sample format: "PCM_16" (default) or "FLOAT" (exact).
    """

    def __init__(self, capture: Capture, *, subtype: str = "PCM_16"):
        self.capture = capture
        self.subtype = subtype
        self._path: Path | None = None
        self._file = None
        self._frames = 0
        self._peak = 0.0
        self._level = float("-inf")

    @property
    def path(self) -> Path | None:
        """The temporary file (None before start and after keep or discard)."""
        return self._path

    @property
    def recording(self) -> bool:
        return self._file is not None

    def start(self, folder: Path) -> None:
        """Create the temporary WAV in ``folder`` and start the capture.

        Raises
        ------
        OutputError
            ``folder`` is not writable.
        AudioDeviceError
            The input cannot start (the temporary file is removed again).
        """
        import soundfile as sf

        if self._file is not None:
            raise OutputError("a recording is already running; stop it first")
        path = new_temp_file(folder, ".wav")
        try:
            f = sf.SoundFile(str(path), "w", samplerate=self.capture.rate, channels=1, subtype=self.subtype,
                             format="WAV")
            f.software = WRITTEN_BY     # in the header (set before any sample): keep() may replace it later
        except (OSError, RuntimeError) as exc:
            path.unlink(missing_ok=True)
            raise OutputError(f"cannot write a recording in {folder}: {exc}") from None
        self._path, self._file = path, f
        self._frames, self._peak, self._level = 0, 0.0, float("-inf")
        try:
            self.capture.start()
        except BaseException:
            self._file = None
            with contextlib.suppress(Exception):
                f.close()
            path.unlink(missing_ok=True)
            self._path = None
            raise

    def poll(self) -> float:
        """Write the blocks that have arrived; returns the peak level of the newest audio, dBFS (-inf: silence).

        Without new audio it returns the previous answer.

        Raises
        ------
        OutputError
            The file cannot be written (disk full).
        """
        if self._file is None:
            return self._level
        blocks = self.capture.read()
        if not blocks:
            return self._level
        try:
            for b in blocks:
                x = np.clip(b.samples, -1.0, 1.0)
                self._file.write(x)
                self._frames += len(x)
                if len(x):
                    self._peak = max(self._peak, float(np.max(np.abs(x))))
        except (OSError, RuntimeError) as exc:
            raise OutputError(f"cannot write the recording {self._path}: {exc}") from None
        want = max(1, int(LEVEL_WINDOW_S * self.capture.rate))
        peak, got = 0.0, 0
        for b in reversed(blocks):
            x = b.samples[-(want - got):]
            if len(x):
                peak = max(peak, float(np.max(np.abs(x))))
            got += len(x)
            if got >= want:
                break
        self._level = _dbfs(min(peak, 1.0))
        return self._level

    def stop(self) -> Path:
        """Stop the capture, write what is left and close the file; returns the temporary file.

        Raises
        ------
        OutputError
            Nothing was recorded (never started, or already kept or discarded), or the file cannot be written.
        """
        if self._path is None:
            raise OutputError("nothing is being recorded")
        if self._file is not None:
            try:
                self.capture.stop()
                self.poll()
            finally:
                f, self._file = self._file, None
                try:
                    f.close()
                except (OSError, RuntimeError) as exc:
                    raise OutputError(f"cannot write the recording {self._path}: {exc}") from None
        return self._path

    def keep(self, path: Path) -> Path:
        """Move the recording to ``path`` atomically (stopping it first); returns ``path``.

        An existing ``path`` is replaced only if hierface wrote it (a recording kept before); the
        temporary file is renamed when it is on ``path``'s file system, else copied beside ``path``
        and renamed there.

        Raises
        ------
        OutputError
            ``path`` holds a file hierface did not write, is a folder, or cannot be written.
        """
        path = Path(path)
        tmp = self.stop()
        check_outputs({"recording": (path, "recording")}, {})
        folder = path.parent
        try:
            folder.mkdir(parents=True, exist_ok=True)
            same_fs = _same_filesystem(tmp, folder)
        except OSError as exc:
            raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
        if same_fs:
            fsync_path(tmp)
            try:
                os.replace(tmp, path)
            except OSError as exc:
                raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
            fsync_path(folder, directory=True)
        else:
            with atomic_path(path, suffix=".wav") as dst:
                shutil.copyfile(tmp, dst)
            tmp.unlink(missing_ok=True)
        self._path = None
        return path

    def discard(self) -> None:
        """Stop (if recording) and delete the temporary file."""
        if self._file is not None:
            with contextlib.suppress(Exception):
                self.stop()
        if self._path is not None:
            self._path.unlink(missing_ok=True)
            self._path = None

    @property
    def duration_s(self) -> float:
        """Seconds written so far."""
        return self._frames / self.capture.rate

    @property
    def peak_dbfs(self) -> float:
        """The loudest sample written so far, dBFS (-inf: silence only)."""
        return _dbfs(min(self._peak, 1.0))
