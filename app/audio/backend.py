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
        return self.max_output_channels if device_kind(kind) == "output" else self.max_input_channels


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


def device_kind(kind: str) -> str:
    if kind not in ("input", "output"):
        raise ValueError(f"kind must be 'input' or 'output', not {kind!r}")
    return kind


def no_device_message(kind: str) -> str:
    return NO_OUTPUT_MESSAGE if kind == "output" else NO_INPUT_MESSAGE


def device_word(kind: str) -> str:
    return "audio output device" if kind == "output" else "audio input device (microphone)"


# =============================================================================== sounddevice / PortAudio



# =============================================================================== the fake


