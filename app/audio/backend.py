"""Audio devices behind a small interface: PortAudio (sounddevice) in the app, a deterministic fake in the tests.

An :class:`AudioBackend` lists devices and opens streams. A stream calls its ``callback`` once per block,
exactly as sounddevice does::

    output: callback(outdata, frames, time, status)   outdata: (frames, channels) float32, to fill
    input:  callback(indata, frames, time, status)    indata:  (frames, channels) float32, to copy

``time`` carries ``outputBufferDacTime`` (when the block's first sample reaches the speaker),
``inputBufferAdcTime`` (when the block's first sample was captured) and ``currentTime`` (when the
callback ran), all in seconds on the stream's clock, which is also ``stream.time`` and
:meth:`AudioBackend.now`. ``status`` carries ``output_underflow`` and ``input_overflow``.
``finished_callback()`` is called when the stream stops: after ``stop()``, and also when the
device is lost (unplugged, its server gone).

Implementations:

- :class:`SoundDeviceBackend`: sounddevice, imported lazily; without the PortAudio library it lists no
  devices and :meth:`~SoundDeviceBackend.unavailable_reason` says so. PortAudio's errors become
  :class:`AudioDeviceError` naming the device. A stream whose device was lost is never restarted
  (PortAudio's ALSA layer hangs in ``Pa_StartStream`` on one whose PulseAudio server died): it
  refuses ``start()`` and its owner opens a new one.
- :class:`FakeBackend` on a :class:`FakeClock`: no threads. Its streams' callbacks run synchronously,
  block by block, from :meth:`FakeClock.advance`; faults (a lost device, underruns, overruns, no device
  at all) are injected by the test.
"""

from __future__ import annotations

import itertools
import threading
import time as _time
import weakref
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Callable

import numpy as np

from hierface_core.errors import HierfaceError

#: What to do without an output device (the GUI shows it as it is).
NO_OUTPUT_MESSAGE = ("no audio output device: hierface can still synthesize and export; "
                     "connect one and choose it in Playback > Devices")
#: What to do without an input device.
NO_INPUT_MESSAGE = ("no audio input device (microphone): recording and live animation need one; "
                    "hierface can still synthesize and export; connect one and choose it in Playback > Devices")
#: Tolerance of the fake clock when it compares block times (seconds).
_FAKE_EPS = 1e-9

OutputCallback = Callable[[np.ndarray, int, object, object], None]
InputCallback = Callable[[np.ndarray, int, object, object], None]


class AudioDeviceError(HierfaceError):
    """No usable audio device, or one that failed or disappeared; the message says which and what to do."""


@dataclass(frozen=True)
class AudioDevice:
    """One audio device as the backend lists it.

    Attributes
    ----------
    index : int
        What ``device=`` takes when a stream is opened.
    name : str
    hostapi : str
        The sound system it belongs to ("ALSA", "Core Audio", "Windows WASAPI", "Fake").
    max_input_channels, max_output_channels : int
        0 when the device has no input (no output).
    default_samplerate : float
        Hz.
    """

    index: int
    name: str
    hostapi: str
    max_input_channels: int
    max_output_channels: int
    default_samplerate: float

    @property
    def label(self) -> str:
        """What a device combo box shows: ``"pulse (ALSA)"``."""
        return f"{self.name} ({self.hostapi})" if self.hostapi else self.name

    def channels(self, kind: str) -> int:
        """``max_output_channels`` for kind "output", ``max_input_channels`` for "input"."""
        return self.max_output_channels if _kind(kind) == "output" else self.max_input_channels


@dataclass(frozen=True)
class StreamTime:
    """The times a callback is given, in seconds on the stream's clock (sounddevice's CallbackTimeInfo has these).

    Attributes
    ----------
    outputBufferDacTime : float
        When the output block's first sample is played (0 for an input stream).
    inputBufferAdcTime : float
        When the input block's first sample was captured (0 for an output stream).
    currentTime : float
        When the callback was called.
    """

    outputBufferDacTime: float = 0.0
    inputBufferAdcTime: float = 0.0
    currentTime: float = 0.0


@dataclass(frozen=True)
class StreamStatus:
    """A callback's status flags (sounddevice's CallbackFlags has these, and a few more).

    Attributes
    ----------
    output_underflow : bool
        The device ran out of samples before this block (a gap was heard).
    input_overflow : bool
        Input samples were lost before this block (the callback came too late).
    """

    output_underflow: bool = False
    input_overflow: bool = False


class Stream(ABC):
    """An open audio stream (what ``open_output`` / ``open_input`` return).

    ``start()`` begins the callbacks, ``stop()`` ends them (waiting for the last block), ``close()``
    releases the device. A stream whose device was lost refuses ``start()`` (AudioDeviceError): open
    a new one.
    """

    kind: str
    device_name: str

    @abstractmethod
    def start(self) -> None: ...

    @abstractmethod
    def stop(self) -> None: ...

    @abstractmethod
    def close(self) -> None: ...

    @property
    @abstractmethod
    def time(self) -> float:
        """The stream's clock now, seconds (the clock of the callbacks' times)."""

    @property
    @abstractmethod
    def latency(self) -> float:
        """The latency PortAudio reports for the stream, seconds."""

    @property
    @abstractmethod
    def active(self) -> bool:
        """Whether callbacks are running."""

    @property
    @abstractmethod
    def samplerate(self) -> float: ...

    @property
    @abstractmethod
    def lost(self) -> bool:
        """Whether the stream stopped by itself (its device disappeared or failed)."""

    @property
    @abstractmethod
    def closed(self) -> bool: ...


class AudioBackend(ABC):
    """Lists audio devices and opens streams on them.

    Every method raises :class:`AudioDeviceError` (never a library's own exception) for a missing,
    busy or failing device.
    """

    @abstractmethod
    def devices(self) -> list[AudioDevice]:
        """Every device (inputs and outputs; [] without PortAudio or without any device)."""

    @abstractmethod
    def default_device(self, kind: str) -> int | None:
        """The index of the system's default device of ``kind`` ("input" or "output"), None when there is none."""

    def unavailable_reason(self) -> str | None:
        """Why no audio is possible at all (the PortAudio library is missing), None when it is."""
        return None

    def open_output(self, *, device: int | None, rate: int, channels: int, blocksize: int,
                    callback: OutputCallback, finished_callback: Callable[[], None] | None = None,
                    latency: float | str | None = None) -> Stream:
        """An output stream (not started) of float32 blocks ``(blocksize, channels)``; ``device`` None: the default.

        ``latency``: the buffering PortAudio is asked for (seconds, or "low"/"high"; None: its default).
        """
        return self._open("output", device, rate, channels, blocksize, callback, finished_callback, latency)

    def open_input(self, *, device: int | None, rate: int, channels: int, blocksize: int,
                   callback: InputCallback, finished_callback: Callable[[], None] | None = None,
                   latency: float | str | None = None) -> Stream:
        """An input stream (not started) of float32 blocks ``(blocksize, channels)``; ``device`` None: the default.

        ``latency`` as for :meth:`open_output`.
        """
        return self._open("input", device, rate, channels, blocksize, callback, finished_callback, latency)

    def open_mono(self, kind: str, **kwargs) -> Stream:
        """A one-channel stream of ``kind`` ("input"/"output"), or two channels on a device without a mono mode
        (the caller mixes or duplicates); ``kwargs`` as for :meth:`open_output`."""
        open_ = self.open_output if kind == "output" else self.open_input
        try:
            return open_(channels=1, **kwargs)
        except AudioDeviceError as mono_error:
            index = kwargs.get("device")
            dev = self.device(index) if index is not None else None
            if dev is None or dev.channels(kind) < 2:
                raise
            try:
                return open_(channels=2, **kwargs)
            except AudioDeviceError:
                raise mono_error from None

    @abstractmethod
    def _open(self, kind: str, device: int | None, rate: int, channels: int, blocksize: int, callback,
              finished_callback, latency) -> Stream:
        """Open a stream of ``kind`` ("input" or "output") as :meth:`open_output` describes."""

    @abstractmethod
    def now(self) -> float:
        """The clock the streams' times are on, seconds."""

    def refresh(self) -> None:
        """List the devices afresh (one plugged in since); only while no stream is open."""

    # ------------------------------------------------------------------ helpers
    def device(self, index: int) -> AudioDevice | None:
        """The device of ``index`` (None when there is none)."""
        for d in self.devices():
            if d.index == index:
                return d
        return None

    def device_named(self, name: str, kind: str | None = None) -> AudioDevice | None:
        """The first device called exactly ``name`` (having channels of ``kind`` if given), None when none is."""
        for d in self.devices():
            if d.name == name and (kind is None or d.channels(kind) > 0):
                return d
        return None


def _kind(kind: str) -> str:
    if kind not in ("input", "output"):
        raise ValueError(f"kind must be 'input' or 'output', not {kind!r}")
    return kind


def _no_device_message(kind: str) -> str:
    return NO_OUTPUT_MESSAGE if kind == "output" else NO_INPUT_MESSAGE


def _what(kind: str) -> str:
    return "audio output device" if kind == "output" else "audio input device (microphone)"


# =============================================================================== sounddevice / PortAudio

#: The sounddevice streams open in this process (PortAudio is one per process: refresh() needs none open).
_OPEN_STREAMS: "weakref.WeakSet[_SoundDeviceStream]" = weakref.WeakSet()
_OPEN_LOCK = threading.Lock()       # now() reads the set from audio and worker threads


def _open_streams() -> list["_SoundDeviceStream"]:
    with _OPEN_LOCK:
        return list(_OPEN_STREAMS)
_START_ORDER = itertools.count(1)


class _SoundDeviceStream(Stream):
    """A sounddevice stream with PortAudio's errors as AudioDeviceError and a lost device remembered.

    Its own lock serialises the calls into PortAudio, so that no thread reads a stream another is closing
    (a freed PortAudio stream); :meth:`SoundDeviceBackend.now`, called from any thread, only tries it.
    """

    def __init__(self, sd, kind: str, device_name: str, make):
        self._sd = sd
        self.kind = kind
        self.device_name = device_name
        self._lock = threading.RLock()
        self._stopping = False
        self._lost = False
        self._closed = False
        self._running = False      # started and not stopped, closed or lost (no PortAudio call needed)
        self._started = 0          # order of the last start (the newest running stream gives now())
        self._last_time = 0.0
        self._user_finished: Callable[[], None] | None = None
        self._stream = make(self._finished)
        with _OPEN_LOCK:
            _OPEN_STREAMS.add(self)

    def _finished(self) -> None:
        self._running = False
        if not self._stopping:
            self._lost = True
        cb = self._user_finished
        if cb is not None:
            cb()

    def _error(self, action: str, exc: Exception) -> AudioDeviceError:
        return AudioDeviceError(f"cannot {action} the {_what(self.kind)} {self.device_name!r}: {exc}; "
                                "choose another in Playback > Devices")

    def start(self) -> None:
        with self._lock:
            if self._closed:
                raise AudioDeviceError(f"the stream on {self.device_name!r} was closed; open a new one")
            if self._lost:
                raise AudioDeviceError(f"the {_what(self.kind)} {self.device_name!r} stopped (disconnected?); "
                                       "choose one in Playback > Devices")
            if self._running:
                return
            self._stopping = False
            try:
                self._stream.start()
            except self._sd.PortAudioError as exc:
                raise self._error("start", exc) from None
            self._started = next(_START_ORDER)
            self._running = True

    def stop(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._stopping = True
            self._running = False
            try:
                self._stream.stop()
            except self._sd.PortAudioError:
                pass   # a stream whose device is gone cannot stop cleanly; it is stopped all the same

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._last_time = self._read_time()
            self._stopping = True
            self._running = False
            self._closed = True
            try:
                self._stream.close()
            except self._sd.PortAudioError:
                pass
        with _OPEN_LOCK:
            _OPEN_STREAMS.discard(self)

    def _read_time(self) -> float:
        """The stream's clock (lock held); the last reading when PortAudio cannot tell."""
        if self._closed:
            return self._last_time
        try:
            t = float(self._stream.time)
        except self._sd.PortAudioError:
            return self._last_time
        if t > 0.0:
            self._last_time = t
        return self._last_time

    def _peek_time(self) -> float | None:
        """The stream's clock if no other thread is inside PortAudio with it (None: it is busy or closed)."""
        if not self._lock.acquire(blocking=False):
            return None
        try:
            return None if self._closed else self._read_time()
        finally:
            self._lock.release()

    @property
    def time(self) -> float:
        with self._lock:
            return self._read_time()

    @property
    def latency(self) -> float:
        with self._lock:
            lat = self._stream.latency
        return float(lat[0] if isinstance(lat, tuple) else lat)

    @property
    def active(self) -> bool:
        with self._lock:
            if self._closed:
                return False
            try:
                return bool(self._stream.active)
            except self._sd.PortAudioError:
                return False

    @property
    def samplerate(self) -> float:
        with self._lock:
            return float(self._stream.samplerate)

    @property
    def lost(self) -> bool:
        return self._lost

    @property
    def closed(self) -> bool:
        return self._closed


class SoundDeviceBackend(AudioBackend):
    """The real devices, through sounddevice (PortAudio), imported on first use.

    PortAudio enumerates the devices once, when sounddevice is imported; :meth:`refresh` makes it look
    again. Its stream clock is the one of :meth:`now` (on Linux/ALSA: the system's wall clock).
    """

    def __init__(self):
        self._sd = None
        self._reason: str | None = None
        self._imported = False
        self._lock = threading.Lock()

    def _module(self):
        with self._lock:
            if not self._imported:
                self._imported = True
                try:
                    import sounddevice as sd
                except OSError as exc:   # sounddevice raises OSError when libportaudio is missing
                    self._reason = (f"PortAudio (libportaudio2) is not installed: {exc}. hierface can still "
                                    "synthesize and export; install libportaudio2 (./hf installs it) to play "
                                    "and record sound")
                except ImportError as exc:
                    self._reason = (f"the sounddevice package cannot be imported: {exc}. hierface can still "
                                    "synthesize and export; reinstall hierface (./hf) to play and record sound")
                else:
                    self._sd = sd
        return self._sd

    def unavailable_reason(self) -> str | None:
        self._module()
        return self._reason

    def _require(self):
        sd = self._module()
        if sd is None:
            raise AudioDeviceError(self._reason or "PortAudio is not available")
        return sd

    def devices(self) -> list[AudioDevice]:
        sd = self._module()
        if sd is None:
            return []
        try:
            raw = sd.query_devices()
            apis = sd.query_hostapis()
        except sd.PortAudioError as exc:
            raise AudioDeviceError(f"cannot list the audio devices: {exc}") from None
        out = []
        for i, d in enumerate(raw):
            api = d.get("hostapi", -1)
            api_name = apis[api]["name"] if 0 <= api < len(apis) else ""
            out.append(AudioDevice(int(d.get("index", i)), str(d["name"]), str(api_name),
                                   int(d["max_input_channels"]), int(d["max_output_channels"]),
                                   float(d["default_samplerate"])))
        return out

    def default_device(self, kind: str) -> int | None:
        kind = _kind(kind)
        sd = self._module()
        if sd is None:
            return None
        try:
            info = sd.query_devices(kind=kind)
        except (sd.PortAudioError, ValueError):
            return None
        idx = info.get("index") if isinstance(info, dict) else None
        if idx is None or int(idx) < 0:
            return None
        return int(idx)

    def _resolve(self, device: int | None, kind: str) -> tuple[int, str]:
        sd = self._require()
        if device is None:
            device = self.default_device(kind)
            if device is None:
                raise AudioDeviceError(_no_device_message(kind))
        try:
            info = sd.query_devices(device)
        except (sd.PortAudioError, ValueError):
            raise AudioDeviceError(f"the {_what(kind)} number {device} is not connected (any more); "
                                   "press Rescan and choose one in Playback > Devices") from None
        name = str(info["name"])
        chans = info["max_output_channels"] if kind == "output" else info["max_input_channels"]
        if chans < 1:
            raise AudioDeviceError(f"{name!r} has no {'outputs' if kind == 'output' else 'inputs'}; "
                                   "choose another in Playback > Devices")
        return int(device), name

    def _open(self, kind: str, device, rate, channels, blocksize, callback, finished_callback, latency) -> Stream:
        sd = self._require()
        index, name = self._resolve(device, kind)
        cls = sd.OutputStream if kind == "output" else sd.InputStream
        extra = {} if latency is None else {"latency": latency}

        def make(finished):
            return cls(device=index, samplerate=rate, channels=channels, blocksize=blocksize, dtype="float32",
                       callback=callback, finished_callback=finished, **extra)

        try:
            stream = _SoundDeviceStream(sd, kind, name, make)
        except (sd.PortAudioError, ValueError) as exc:
            raise AudioDeviceError(f"cannot open the {_what(kind)} {name!r} at {rate} Hz with {channels} "
                                   f"channel(s): {exc}; choose another in Playback > Devices (press Rescan "
                                   "if one was plugged in or out)") from None
        stream._user_finished = finished_callback
        return stream

    def now(self) -> float:
        """The newest running stream's clock; without one, the wall clock (PortAudio's ALSA streams use it).

        Safe from any thread: a stream another thread is starting, stopping or closing is passed over.
        """
        running = sorted((s for s in _open_streams() if s._running), key=lambda s: s._started, reverse=True)
        for s in running:
            t = s._peek_time()
            if t is not None and t > 0.0:
                return t
        return _time.time()

    def refresh(self) -> None:
        """Make PortAudio enumerate the devices again (and read the environment again, e.g. PULSE_SERVER).

        Raises
        ------
        AudioDeviceError
            A stream is still open (playing, paused or recording): close it first.
        """
        sd = self._module()
        if sd is None:
            return
        if any(not s.closed for s in _open_streams()):
            raise AudioDeviceError("stop playback, recording and live mode before rescanning the audio devices")
        try:
            sd._terminate()
            sd._initialize()
        except sd.PortAudioError as exc:
            raise AudioDeviceError(f"cannot rescan the audio devices: {exc}") from None


# =============================================================================== the fake

class FakeClock:
    """Test time: it moves only when :meth:`advance` is called, and runs the fake streams' callbacks as it goes.

    Attributes
    ----------
    now : float
        Seconds.
    """

    def __init__(self, start: float = 0.0):
        self.now = float(start)
        self._streams: list[_FakeStream] = []

    def advance(self, seconds: float) -> None:
        """Move time forward by ``seconds``, running every stream callback that falls due on the way, in time order.

        The clock stands at each callback's own time while it runs, so one long advance does what many
        short ones do.
        """
        if seconds < 0:
            raise ValueError("the fake clock cannot go back")
        target = self.now + float(seconds)
        while True:
            due = [(s._due(), n, s) for n, s in enumerate(self._streams) if s.active]
            if not due:
                break
            t, _, stream = min(due, key=lambda d: (d[0], d[1]))
            if t > target + _FAKE_EPS:
                break
            self.now = max(self.now, t)
            stream._fire()
        self.now = max(self.now, target)


class _FakeStream(Stream):
    """A stream on the fake clock (see :class:`FakeBackend` for when its callbacks run)."""

    def __init__(self, backend: "FakeBackend", kind: str, device: AudioDevice, rate: int, channels: int,
                 blocksize: int, callback, finished_callback):
        self._backend = backend
        self.kind = kind
        self.device = device
        self.device_name = device.name
        self.rate = int(rate)
        self.channels = int(channels)
        self.blocksize = int(blocksize)
        self._callback = callback
        self._finished_callback = finished_callback
        self._buffer = np.zeros((self.blocksize, self.channels), dtype=np.float32)
        self._active = False
        self._lost = False
        self._closed = False
        self._start_time = 0.0
        self._blocks = 0          # callbacks run since the last start
        self._fed = 0             # input samples delivered since the last start

    @property
    def period(self) -> float:
        """Seconds per block."""
        return self.blocksize / self.rate

    def _due(self) -> float:
        # output: block k is asked for at start + k*T (when block k-1 begins to play: one block of buffering);
        # input: block k is delivered once it has been captured, at start + (k+1)*T
        k = self._blocks if self.kind == "output" else self._blocks + 1
        return self._start_time + k * self.period

    def _fire(self) -> None:
        b = self._backend
        block_start = self._start_time + self._blocks * self.period
        if self.kind == "output":
            status = StreamStatus(output_underflow=b._take("_underruns"))
            times = StreamTime(outputBufferDacTime=block_start + b.output_latency, currentTime=b.clock.now)
            self._buffer.fill(np.nan)     # PortAudio hands over stale memory: a callback must fill every sample
            self._callback(self._buffer, self.blocksize, times, status)
            b.played.append(self._buffer.copy())
        else:
            status = StreamStatus(input_overflow=b._take("_overruns"))
            times = StreamTime(inputBufferAdcTime=block_start - b.input_latency, currentTime=b.clock.now)
            seg = b.input_signal[self._fed:self._fed + self.blocksize]
            self._buffer.fill(0.0)
            self._buffer[:len(seg)] = seg[:, None]
            self._fed += self.blocksize
            self._callback(self._buffer, self.blocksize, times, status)   # the same buffer every time, as PortAudio
        self._blocks += 1

    def start(self) -> None:
        if self._closed:
            raise AudioDeviceError(f"the stream on {self.device_name!r} was closed; open a new one")
        if self._lost:
            raise AudioDeviceError(f"the {_what(self.kind)} {self.device_name!r} stopped (disconnected?); "
                                   "choose one in Playback > Devices")
        if self._active:
            return
        self._start_time = self._backend.clock.now
        self._blocks = 0
        self._fed = 0
        self._active = True

    def _end(self) -> None:
        self._active = False
        if self._finished_callback is not None:
            self._finished_callback()

    def stop(self) -> None:
        if self._active:
            self._end()

    def close(self) -> None:
        if self._closed:
            return
        self.stop()
        self._closed = True
        if self in self._backend.clock._streams:
            self._backend.clock._streams.remove(self)

    def _lose(self) -> None:
        self._lost = True
        if self._active:
            self._end()

    @property
    def time(self) -> float:
        return self._backend.clock.now

    @property
    def latency(self) -> float:
        return self._backend.output_latency if self.kind == "output" else self._backend.input_latency

    @property
    def active(self) -> bool:
        return self._active

    @property
    def samplerate(self) -> float:
        return float(self.rate)

    @property
    def lost(self) -> bool:
        return self._lost

    @property
    def closed(self) -> bool:
        return self._closed


#: The fake's devices unless the test gives its own: one output, one input.
FAKE_DEVICES = (AudioDevice(0, "Fake speakers", "Fake", 0, 2, 48000.0),
                AudioDevice(1, "Fake microphone", "Fake", 2, 0, 48000.0))


class FakeBackend(AudioBackend):
    """Deterministic audio for the tests: no threads, no device; the test moves the clock.

    Output block ``k`` of a stream started at ``t0`` (block period ``T = blocksize / rate``) is asked
    for when the clock reaches ``t0 + k*T``, with ``outputBufferDacTime = t0 + k*T + output_latency``;
    input block ``k`` (samples ``k*blocksize ...`` of ``input_signal``, then silence) is delivered at
    ``t0 + (k+1)*T`` with ``inputBufferAdcTime = t0 + k*T - input_latency``. In both ``currentTime`` is
    the clock at the callback. Callbacks run inside :meth:`FakeClock.advance`, never elsewhere.

    Parameters
    ----------
    clock : FakeClock, optional
        A new one at 0 by default (``backend.clock``).
    devices : list of AudioDevice, optional
        Default :data:`FAKE_DEVICES`; ``[]`` is a machine without sound: every ``open_*`` raises
        AudioDeviceError.
    input_signal : (n,) float32 array, optional
        What every input stream captures from its start (then silence). Multi-channel streams get it on
        every channel.
    output_latency, input_latency : float
        Seconds.

    Attributes
    ----------
    played : list of (blocksize, channels) float32 arrays
        Every block the output streams were given, in order.
    streams : list of streams
        Every stream opened.
    """

    def __init__(self, clock: FakeClock | None = None, *, devices: list[AudioDevice] | None = None,
                 input_signal: np.ndarray | None = None, output_latency: float = 0.05,
                 input_latency: float = 0.01):
        self.clock = clock if clock is not None else FakeClock()
        self._devices = list(FAKE_DEVICES if devices is None else devices)
        sig = np.zeros(0, np.float32) if input_signal is None else np.asarray(input_signal, dtype=np.float32)
        if sig.ndim != 1:
            raise ValueError(f"input_signal must be mono (n,), not {sig.shape}")
        self.input_signal = sig
        self.output_latency = float(output_latency)
        self.input_latency = float(input_latency)
        self.played: list[np.ndarray] = []
        self.streams: list[_FakeStream] = []
        self._underruns = 0
        self._overruns = 0

    # ------------------------------------------------------------------ faults
    def lose_device(self, index: int | None = None) -> None:
        """Unplug device ``index`` (default: every device): its streams stop (finished_callback), refuse start()."""
        for s in self.streams:
            if index is None or s.device.index == index:
                s._lose()
        self._devices = [d for d in self._devices if index is not None and d.index != index]

    def stall_output(self, seconds: float) -> None:
        """The output devices stop taking samples for ``seconds`` from now, unflagged (a sound server ran dry).

        Every active output stream's next block is asked for, and heard, that much later.
        """
        for s in self.streams:
            if s.kind == "output" and s.active:
                s._start_time += float(seconds)

    def underrun_next(self, n: int = 1) -> None:
        """The next ``n`` output callbacks report ``status.output_underflow``."""
        self._underruns += int(n)

    def overrun_next(self, n: int = 1) -> None:
        """The next ``n`` input callbacks report ``status.input_overflow``."""
        self._overruns += int(n)

    def _take(self, name: str) -> bool:
        left = getattr(self, name)
        if left > 0:
            setattr(self, name, left - 1)
            return True
        return False

    # ------------------------------------------------------------------ AudioBackend
    def devices(self) -> list[AudioDevice]:
        return list(self._devices)

    def default_device(self, kind: str) -> int | None:
        kind = _kind(kind)
        for d in self._devices:
            if d.channels(kind) > 0:
                return d.index
        return None

    def _open(self, kind, device, rate, channels, blocksize, callback, finished_callback, latency) -> Stream:
        # latency: the fake's are its constructor's (output_latency, input_latency)
        if device is None:
            device = self.default_device(kind)
            if device is None:
                raise AudioDeviceError(_no_device_message(kind))
        dev = self.device(device)
        if dev is None:
            raise AudioDeviceError(f"the {_what(kind)} number {device} is not connected (any more); "
                                   "press Rescan and choose one in Playback > Devices")
        if dev.channels(kind) < 1:
            raise AudioDeviceError(f"{dev.name!r} has no {'outputs' if kind == 'output' else 'inputs'}; "
                                   "choose another in Playback > Devices")
        if channels > dev.channels(kind):
            raise AudioDeviceError(f"cannot open the {_what(kind)} {dev.name!r} with {channels} channel(s): "
                                   f"it has {dev.channels(kind)}")
        if int(blocksize) < 1 or int(rate) < 1:
            raise ValueError("the fake backend needs a positive rate and blocksize")
        s = _FakeStream(self, kind, dev, rate, channels, blocksize, callback, finished_callback)
        self.streams.append(s)
        self.clock._streams.append(s)
        return s

    def now(self) -> float:
        return self.clock.now
