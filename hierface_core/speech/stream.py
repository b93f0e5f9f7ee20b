"""The speech analysis of a stream (a live microphone, a file decoded block by block): the MFCCs and the log energy of
each frame as soon as its window has arrived, equal to the whole signal's (:func:`~hierface_core.speech.mfcc.mfcc`,
:func:`~hierface_core.speech.mfcc.frame_log_energy`), the samples framed once for both.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from hierface_core.speech.mfcc import (
    MfccConfig,
    as_mono,
    check_rate,
    frame_features,
    frame_starts,
    n_frames_for,
    pre_emphasise,
)
from hierface_core.speech.resample import polyphase_resample, resample_ratio


class Frames(NamedTuple):
    """What the analysis of a stream gives for the frames just complete: their features and their log energies
    (:func:`frame_log_energy`), framed once."""

    features: np.ndarray   # (m, n_features) float32
    energy: np.ndarray     # (m,) float64


class MfccStream:
    """MFCCs of live audio, frame by frame, equal to :func:`mfcc` of the whole signal, and each frame's log energy
    (:meth:`push_frames`), equal to :func:`frame_log_energy`'s: the samples are framed once for both.

    Parameters
    ----------
    rate : int
        Sample rate of the chunks that will be pushed.
    config : MfccConfig, optional

    Examples
    --------
    >>> stream = MfccStream(44100)
    >>> feats = [stream.push(chunk) for chunk in chunks]   # doctest: +SKIP
    >>> feats.append(stream.flush())                        # doctest: +SKIP
    >>> np.concatenate(feats)                               # == mfcc(signal, 44100)
    """

    def __init__(self, rate: int, config: MfccConfig | None = None) -> None:
        self.config = config or MfccConfig()
        self.rate = check_rate(rate, self.config)
        self._up, self._down = resample_ratio(self.rate, self.config.analysis_rate)
        self._resampling = (self._up, self._down) != (1, 1)
        if self._resampling:
            self._fir = self.config.analysis_filter(self.rate)
            self._half = (self._fir.size - 1) // 2
        self.reset()

    def reset(self) -> None:
        """Forget everything pushed; the next push starts a new signal at time 0."""
        self._x = np.zeros(0, np.float32)   # input kept, starting at global input index _x0
        self._x0 = 0
        self._n_in = 0
        self._y = np.zeros(0, np.float32)   # pre-emphasised analysis samples from index _y0
        self._y0 = 0
        self._n_y = 0                       # analysis samples final so far
        self._prev = np.float32(0.0)        # last raw analysis sample (pre-emphasis state)
        self._k = 0                         # next frame to emit
        self._e = np.zeros(0, np.float64)   # input kept for the energies, from global input index _e0
        self._e0 = 0
        self._finished = False

    @property
    def n_frames_emitted(self) -> int:
        return self._k

    @property
    def n_samples_pushed(self) -> int:
        return self._n_in

    def push(self, chunk: np.ndarray) -> np.ndarray:
        """Add samples; return the features of every frame whose window became complete (:meth:`push_frames`'
        features)."""
        return self.push_frames(chunk).features

    def flush(self) -> np.ndarray:
        """End the signal: the remaining frames' features (:meth:`flush_frames`')."""
        return self.flush_frames().features

    def push_frames(self, chunk: np.ndarray) -> Frames:
        """Add samples; return the features and log energies of every frame whose window became complete.

        Parameters
        ----------
        chunk : ndarray, shape (n,) or (n, n_channels)
            Samples at ``rate``, float in [-1, 1]; any length, including 0.

        Returns
        -------
        Frames
            Of frames ``n_frames_emitted - m .. n_frames_emitted - 1`` (after the call).
        """
        if self._finished:
            raise RuntimeError("this MfccStream was flushed; call reset() to start a new signal")
        x = as_mono(chunk)
        if x.size:
            self._x = np.concatenate([self._x, x]) if self._x.size else x.copy()
            self._e = np.concatenate([self._e, x.astype(np.float64)])
            self._n_in += x.size
        self._advance(final=False)
        return self._emit(final=False)

    def flush_frames(self) -> Frames:
        """End the signal: the remaining frames up to ``floor(duration * fps)``, zeros after the end."""
        if self._finished:
            return Frames(np.zeros((0, self.config.n_features), np.float32), np.zeros(0))
        self._advance(final=True)
        out = self._emit(final=True)
        self._finished = True
        return out

    # -- internals

    def _chunk_start(self, j: int) -> int:
        """An input index, a multiple of ``down``, at or before the first input output ``j`` uses."""
        m = (j * self._down - self._half) // self._up
        return 0 if m <= 0 else (m // self._down) * self._down

    def _advance(self, *, final: bool) -> None:
        n = self._n_in
        if not self._resampling:
            raw, self._x, self._x0 = self._x, np.zeros(0, np.float32), n
        else:
            up, down = self._up, self._down
            j_next = self._n_y
            if final:
                j_end = -(-n * up // down)
            else:
                j_end = ((n - 1) * up - self._half) // down + 1 if n > 0 else 0
            if j_end <= j_next:
                raw = np.zeros(0, np.float32)
            else:
                s = self._chunk_start(j_next)
                r = polyphase_resample(self._x[s - self._x0:n - self._x0], up, down, self._fir)
                j0 = s * up // down
                raw = np.asarray(r[j_next - j0:j_end - j0], dtype=np.float32)
                s_new = self._chunk_start(j_end)
                if s_new > self._x0:
                    self._x = self._x[s_new - self._x0:]
                    self._x0 = s_new
        if raw.size:
            emph = pre_emphasise(raw, self.config.pre_emphasis, self._prev)
            self._prev = np.float32(raw[-1])
            self._y = np.concatenate([self._y, emph]) if self._y.size else np.array(emph, np.float32)
            self._n_y += raw.size

    def _energies(self, k0: int, k1: int) -> np.ndarray:
        """The log energies of frames ``k0..k1-1`` (:func:`frame_log_energy`'s framing, at the input's rate); the
        input kept for them is then cut to the next frame's window."""
        cfg = self.config
        length = max(1, int(round(cfg.window_s * self.rate)))
        starts = frame_starts(k0, k1 + 1, length, self.rate, cfg.fps)
        cum = np.concatenate([[0.0], np.cumsum(self._e * self._e)])
        a = np.clip(starts[:-1], 0, self._n_in) - self._e0
        b = np.clip(starts[:-1] + length, 0, self._n_in) - self._e0
        energy = 0.5 * np.log(np.maximum((cum[b] - cum[a]) / length, cfg.energy_floor))
        keep = int(min(max(starts[-1], self._e0), self._n_in))
        self._e, self._e0 = self._e[keep - self._e0:], keep
        return energy

    def _emit(self, *, final: bool) -> Frames:
        cfg = self.config
        length, arate = cfg.window_length, cfg.analysis_rate
        k0 = self._k
        if final:
            k1 = n_frames_for(self._n_in, self.rate, cfg.fps)
            starts = frame_starts(k0, max(k0, k1), length, arate, cfg.fps)
        else:
            hop = arate / cfg.fps
            k_hi = int(math.floor((self._n_y - 0.5 * length + 0.5) / hop + 0.5)) + 2
            # Never past floor(duration * fps) of what has arrived: the count mfcc() would give.
            k_hi = max(k0, min(k_hi, n_frames_for(self._n_in, self.rate, cfg.fps)))
            starts = frame_starts(k0, k_hi, length, arate, cfg.fps)
            starts = starts[: int(np.searchsorted(starts + length, self._n_y, side="right"))]
        if starts.size == 0:
            return Frames(np.zeros((0, cfg.n_features), np.float32), np.zeros(0))
        out = Frames(frame_features(self._y, self._y0, starts, cfg), self._energies(k0, k0 + starts.size))
        self._k = k0 + starts.size
        # Keep from the next frame's first sample on (windows shorter than the hop leave gaps:
        # never cut past what has been produced, or later samples would land misplaced).
        next_start = min(int(frame_starts(self._k, self._k + 1, length, arate, cfg.fps)[0]), self._n_y)
        if next_start > self._y0:
            self._y = self._y[next_start - self._y0:]
            self._y0 = next_start
        return out
