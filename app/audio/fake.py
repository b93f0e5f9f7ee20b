"""A deterministic audio backend for the tests and the screenshots: a fake clock the caller moves, fake devices and
streams that run their callbacks when it does (:class:`FakeBackend`; no threads).
"""

from __future__ import annotations

import numpy as np

from .backend import (
    AudioBackend,
    AudioDevice,
    AudioDeviceError,
    Stream,
    StreamStatus,
    StreamTime,
    device_kind,
    device_word,
    no_device_message,
)

#: Tolerance of the fake clock when it compares block times (seconds).
_FAKE_EPS = 1e-9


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
            raise AudioDeviceError(f"the {device_word(self.kind)} {self.device_name!r} stopped (disconnected?); "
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
        kind = device_kind(kind)
        for d in self._devices:
            if d.channels(kind) > 0:
                return d.index
        return None

    def _open(self, kind, device, rate, channels, blocksize, callback, finished_callback, latency) -> Stream:
        # latency: the fake's are its constructor's (output_latency, input_latency)
        if device is None:
            device = self.default_device(kind)
            if device is None:
                raise AudioDeviceError(no_device_message(kind))
        dev = self.device(device)
        if dev is None:
            raise AudioDeviceError(f"the {device_word(kind)} number {device} is not connected (any more); "
                                   "press Rescan and choose one in Playback > Devices")
        if dev.channels(kind) < 1:
            raise AudioDeviceError(f"{dev.name!r} has no {'outputs' if kind == 'output' else 'inputs'}; "
                                   "choose another in Playback > Devices")
        if channels > dev.channels(kind):
            raise AudioDeviceError(f"cannot open the {device_word(kind)} {dev.name!r} with {channels} channel(s): "
                                   f"it has {dev.channels(kind)}")
        if int(blocksize) < 1 or int(rate) < 1:
            raise ValueError("the fake backend needs a positive rate and blocksize")
        s = _FakeStream(self, kind, dev, rate, channels, blocksize, callback, finished_callback)
        self.streams.append(s)
        self.clock._streams.append(s)
        return s

    def now(self) -> float:
        return self.clock.now
