"""Play a mono clip and tell, from the output stream's own clock, which clip time is being heard now.

Every output callback records an *anchor* under a lock: the DAC time of its block's first sample
(``time.outputBufferDacTime``, when it reaches the speaker) and that sample's clip position. The clip
time heard at stream time ``now`` is then::

    position = anchor_pos + (now - anchor_dac)

clamped to what can be true:

- not later than the end of the audio handed to the device (``anchor_pos + the block's clip samples``):
  when the device stalls the picture waits for the sound instead of running ahead;
- not earlier than ``anchor_pos`` minus (one block plus the latency the callback saw, ``dac - currentTime``),
  nor than the position play started from (a seek target, or where it was paused): after a seek the
  device still plays the older buffered blocks, and the picture holds the target until its sound comes;
- not beyond the clip's end; when looping, modulo its duration.

While playing, successive live answers (``position_s()`` without ``now``) never decrease, except across a
seek or a loop's wrap. Paused, the answer is the frozen position; right after a seek, the seek target until
a callback anchors. The stream is opened on the first :meth:`Player.play` and stays open (playing zeros)
while paused, so that resuming is immediate; a stream whose device was lost is closed and a new one opened
on the next play.

The callback only copies samples (or zeros) into the device's buffer, advances the cursor, stores the
anchor and counts underruns: no allocation, no I/O.
"""

from __future__ import annotations

import math
import threading

import numpy as np

from .backend import AudioBackend, AudioDeviceError, Stream

#: A block whose DAC time is off by more than this from where the previous block ended is a clock jump (s).
CLOCK_JUMP_S = 0.005


class Player:
    """Plays ``samples`` on an output device and reports the clip time heard now.

    Parameters
    ----------
    backend : AudioBackend
    samples : (n,) float32 array
        The mono clip (n >= 1), in [-1, 1].
    rate : int
        Its sample rate, Hz (the stream is opened at this rate).
    device : int, optional
        The output device's index; None: the system's default output.
    blocksize : int
        Samples per callback (>= 512 on PulseAudio, smaller blocks underrun).
    loop : bool
        Start again at 0 at the end.
    latency : float or str, optional
        The output buffering asked of PortAudio (s, or "low"/"high"; None: PortAudio's default, 128 ms for
        1024-sample blocks on PulseAudio). More costs nothing in sync (the picture follows the sound) but
        delays the sound after play and seek; it makes underruns on a busy machine rarer.

    Errors (no device, a device that cannot open at this rate, one lost) are
    :class:`~app.audio.backend.AudioDeviceError` raised by :meth:`play`; the constructor opens nothing.
    """

    def __init__(self, backend: AudioBackend, samples: np.ndarray, rate: int, *, device: int | None = None,
                 blocksize: int = 1024, loop: bool = False, latency: float | str | None = None):
        x = np.ascontiguousarray(samples, dtype=np.float32)
        if x.ndim != 1 or len(x) == 0:
            raise ValueError(f"a Player plays a non-empty mono clip (n,), not an array of shape {x.shape}")
        if int(rate) < 1 or int(blocksize) < 1:
            raise ValueError("rate and blocksize must be positive")
        self.backend = backend
        self.rate = int(rate)
        self.blocksize = int(blocksize)
        self._samples = x
        self._column = x[:, None]            # (n, 1): broadcasts into a (frames, channels) block
        self._n = len(x)
        self._device = device
        self._stream_latency = latency
        self._lock = threading.Lock()
        self._stream: Stream | None = None
        self._closing = False                # our own stop/close: a finished callback then is no loss
        self._started = False
        # what the callback reads and writes (under the lock)
        self._run = False                    # copy samples (else zeros)
        self._loop = bool(loop)
        self._cursor = 0                     # clip sample to copy next, 0..n
        self._unwrapped = 0                  # the same, counted on across loop wraps (since the segment began)
        self._anchor: tuple[float, float, int, int] | None = None   # (dac, current, unwrapped pos, samples)
        self._end: int | None = None         # unwrapped position where the clip's sound ends (not looping)
        self._underruns = 0
        self._clock_jumps = 0
        self._latency: float | None = None
        # the player's state
        self._playing = False
        self._at_end = False
        self._frozen = 0.0                   # clip position while not playing
        self._floor = 0.0                    # unwrapped position the current segment started from (s)
        self._last = 0.0                     # newest live answer (unwrapped s): answers never go back
        self._error: str | None = None
        self._lost = False                   # the stream stopped by itself; the next query reports it
        self._lost_at: float | None = None

    # ------------------------------------------------------------------ audio thread
    def _callback(self, outdata: np.ndarray, frames: int, time, status) -> None:
        with self._lock:
            if status.output_underflow:
                self._underruns += 1
            if not self._run:
                outdata.fill(0.0)
                return
            written = 0
            c = self._cursor
            n = self._n
            while written < frames:
                if c >= n:
                    if not self._loop:
                        break
                    c = 0
                m = min(frames - written, n - c)
                outdata[written:written + m] = self._column[c:c + m]
                written += m
                c += m
            if written < frames:
                outdata[written:].fill(0.0)
            start = self._unwrapped
            self._cursor = c
            self._unwrapped = start + written
            if c >= n and not self._loop and self._end is None:
                self._end = self._unwrapped
            if written:
                cur = float(time.currentTime)
                dac = float(time.outputBufferDacTime)
                if dac <= 0.0:               # a host API that does not say: the reported latency after now
                    dac = cur + (self._latency or 0.0)
                a = self._anchor
                if a is not None and a[2] + a[3] == start and \
                        abs(dac - (a[0] + a[3] / self.rate)) > CLOCK_JUMP_S:
                    self._clock_jumps += 1
                self._anchor = (dac, cur, start, written)

    def _finished(self) -> None:
        """The stream stopped: ours (close, device change) or by itself (the device is gone).

        Any thread (PortAudio's): it notes the loss and when (the backend's clock, which never reads the
        dying stream); the next query turns it into the state.
        """
        if self._closing:
            return
        try:
            when = float(self.backend.now())
        except Exception:   # noqa: BLE001 - a dying device must not break the report of its death
            when = None
        with self._lock:
            if not self._closing and not self._lost:
                self._lost = True
                self._lost_at = when

    # ------------------------------------------------------------------ position (lock held)
    def _position_unwrapped(self, now: float) -> float:
        a = self._anchor
        if a is None:
            return self._floor
        dac, cur, pos, written = a
        base = pos / self.rate
        p = base + (now - dac)
        lo = max(self._floor, base - max(0.0, dac - cur) - self.blocksize / self.rate)
        hi = (pos + written) / self.rate
        if self._end is not None:
            hi = min(hi, self._end / self.rate)
        return min(max(p, lo), hi)

    def _heard(self, u: float) -> float:
        """Clip time of unwrapped position ``u`` (s)."""
        d = self.duration_s
        if self._end is not None and u >= self._end / self.rate:
            return d
        r = math.fmod(u, d)
        if r == 0.0 and u > 0.0 and not self._loop:
            return d
        return r

    def _update(self, now: float) -> None:
        """Turn a lost stream, or the end of the clip's sound having been heard, into the state (lock held)."""
        if self._lost:
            self._lost = False
            if self._playing:
                at = now if self._lost_at is None else min(now, self._lost_at)
                self._frozen = self._heard(max(self._position_unwrapped(at), self._last))
            self._playing = False
            self._run = False
            self._anchor = None
            self._error = (f"the output device stopped (disconnected?) at {self._frozen:.1f} s; "
                           "choose another in Devices and press play")
            return
        if not self._playing:
            return
        if self._end is not None and self._position_unwrapped(now) >= self._end / self.rate - 1e-12:
            self._playing = False
            self._run = False
            self._at_end = True
            self._frozen = self.duration_s
            self._anchor = None

    def _clock(self) -> float:
        s = self._stream
        if s is not None and not s.closed:
            return s.time
        return self.backend.now()

    def _refresh(self) -> float:
        """Bring the state up to date (a lost stream, the end heard); returns the stream clock's now."""
        s = self._stream
        if self._playing and self._started and s is not None and not self._closing and not self._lost \
                and not s.active:
            self._finished()                 # a stream that died without calling back
        now = self._clock()
        with self._lock:
            self._update(now)
        return now

    # ------------------------------------------------------------------ public
    def position_s(self, now: float | None = None) -> float:
        """The clip time (s) whose sound the output device plays at stream time ``now`` (default: now).

        Paused: the frozen position. Live answers (``now`` None) never decrease while playing, except
        across a seek or a loop's wrap.
        """
        live = now is None
        clock_now = self._refresh()
        if live:
            now = clock_now
        with self._lock:
            if not self._playing:
                return self._frozen
            u = self._position_unwrapped(now)
            if live:
                u = max(u, self._last)
                self._last = u
            return self._heard(u)

    def play(self) -> None:
        """Start or resume playing (at the end of the clip: from the start).

        Raises
        ------
        AudioDeviceError
            No output device, or it cannot be opened or started (the message names it).
        """
        self._refresh()
        with self._lock:
            if self._playing:
                return
            if self._at_end or (self._frozen >= self.duration_s and not self._loop):
                self._frozen = 0.0
            self._at_end = False
        stream = self._ensure_stream()
        with self._lock:
            self._begin_segment(self._frozen)
            self._run = True
            self._playing = True
            self._error = None
        if not stream.active:
            try:
                stream.start()
            except AudioDeviceError:
                with self._lock:
                    self._run = False
                    self._playing = False
                raise
            self._started = True

    def pause(self) -> None:
        """Stop the sound where it is heard now (the stream stays open, playing zeros)."""
        now = self._refresh()
        with self._lock:
            if not self._playing:
                return
            self._frozen = self._heard(max(self._position_unwrapped(now), self._last))
            self._run = False
            self._playing = False
            self._anchor = None

    def toggle(self) -> None:
        """Pause when playing, else play."""
        if self.playing:
            self.pause()
        else:
            self.play()

    def seek(self, seconds: float) -> None:
        """Go to clip time ``seconds`` (clamped to the clip; playing or not)."""
        s = min(max(float(seconds), 0.0), self.duration_s)
        if self._loop and s >= self.duration_s:
            s = 0.0
        with self._lock:
            self._frozen = s
            self._at_end = False
            if self._playing:
                self._begin_segment(s)

    def _begin_segment(self, s: float) -> None:
        """Play from clip time ``s`` (lock held): the cursor moves there, the next callback anchors."""
        self._cursor = min(self._n, int(round(s * self.rate)))
        self._unwrapped = self._cursor
        self._floor = s
        self._last = s
        self._anchor = None
        self._end = None

    @property
    def loop(self) -> bool:
        return self._loop

    @loop.setter
    def loop(self, on: bool) -> None:
        with self._lock:
            self._loop = bool(on)
            if self._loop:
                self._end = None      # an end not yet heard is played through to the start again

    @property
    def device(self) -> int | None:
        """The output device's index (None: the default). Setting it pauses and closes the stream."""
        return self._device

    @device.setter
    def device(self, index: int | None) -> None:
        self.pause()
        self._close_stream()
        self._device = index

    def close(self) -> None:
        """Pause and release the device (a later :meth:`play` opens it again)."""
        try:
            self.pause()
        finally:
            self._close_stream()

    def _ensure_stream(self) -> Stream:
        s = self._stream
        if s is not None and (s.lost or s.closed):
            self._close_stream()
            s = None
        if s is None:
            s = self._open()
            self._stream = s
            self._latency = float(s.latency)
        return s

    def _open(self) -> Stream:
        kwargs = dict(device=self._device, rate=self.rate, blocksize=self.blocksize,
                      callback=self._callback, finished_callback=self._finished)
        if self._stream_latency is not None:
            kwargs["latency"] = self._stream_latency
        self._closing = False
        self._started = False
        return self.backend.open_mono("output", **kwargs)

    def _close_stream(self) -> None:
        s, self._stream = self._stream, None
        if s is None:
            return
        self._closing = True
        try:
            s.stop()
            s.close()
        finally:
            with self._lock:
                self._run = False
                self._anchor = None
            self._started = False

    # ------------------------------------------------------------------ state
    @property
    def playing(self) -> bool:
        """Whether sound is playing (False once the clip's end was heard, when not looping)."""
        self._refresh()
        return self._playing

    @property
    def at_end(self) -> bool:
        """Whether playing reached the clip's end (not looping); :meth:`play` then starts again at 0."""
        self._refresh()
        return self._at_end

    @property
    def duration_s(self) -> float:
        return self._n / self.rate

    @property
    def underruns(self) -> int:
        """Output callbacks that reported an underflow (a gap in the sound) since the player was made."""
        return self._underruns

    @property
    def clock_jumps(self) -> int:
        """Blocks whose DAC time did not follow on from the previous block's (by more than :data:`CLOCK_JUMP_S`).

        A gap (or skip) in the sound that the device did not flag as an underrun, e.g. a sound server
        that ran dry; the position follows the sound across it, so it then departs from the wall clock.
        """
        return self._clock_jumps

    @property
    def error(self) -> str | None:
        """Set when the device stopped by itself (disconnected?): what happened and what to do; play() clears it."""
        self._refresh()
        return self._error

    @property
    def latency_s(self) -> float | None:
        """The output latency PortAudio reports for the (last) stream, s; None before the first play."""
        return self._latency

    @property
    def stream(self) -> Stream | None:
        """The open output stream (None before the first play and after close)."""
        return self._stream
