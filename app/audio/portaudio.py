"""The audio backend of the app: PortAudio through sounddevice (:class:`SoundDeviceBackend`), behind
:class:`~app.audio.backend.AudioBackend`.
"""

from __future__ import annotations

import itertools
import threading
import time as _time
import weakref
from typing import Callable

from .backend import (
    AudioBackend,
    AudioDevice,
    AudioDeviceError,
    Stream,
    device_kind,
    device_word,
    no_device_message,
)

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
        return AudioDeviceError(f"cannot {action} the {device_word(self.kind)} {self.device_name!r}: {exc}; "
                                "choose another in Playback > Devices")

    def start(self) -> None:
        with self._lock:
            if self._closed:
                raise AudioDeviceError(f"the stream on {self.device_name!r} was closed; open a new one")
            if self._lost:
                raise AudioDeviceError(f"the {device_word(self.kind)} {self.device_name!r} stopped (disconnected?); "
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
        kind = device_kind(kind)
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
                raise AudioDeviceError(no_device_message(kind))
        try:
            info = sd.query_devices(device)
        except (sd.PortAudioError, ValueError):
            raise AudioDeviceError(f"the {device_word(kind)} number {device} is not connected (any more); "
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
            raise AudioDeviceError(f"cannot open the {device_word(kind)} {name!r} at {rate} Hz with {channels} "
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
