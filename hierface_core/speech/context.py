"""Speech with context: each frame's speech vector beside those of its neighbours (coarticulation).

The paper's speech vector is one 40 ms frame; a mouth shape depends on the sounds either side
of it as well (section 7). :func:`stack_context` stacks frames ``t - k .. t + k`` of a whole
sequence; :class:`ContextWindow` does the same frame by frame for a stream, with a look-ahead
that may be shorter than ``k`` (live: the frames not heard yet are the newest one repeated).
Both repeat the first and last frames at the ends (edge padding), so that a file and a stream
with full look-ahead give equal windows.
"""

from __future__ import annotations

from collections import deque

import numpy as np

__all__ = ["runs", "segments_from_index", "stack_context", "ContextWindow", "smoothing_weights", "FrameSmoother",
           "smooth_frames"]


def _as_features(x, name: str = "features") -> np.ndarray:
    f = np.asarray(x, dtype=np.float64)
    if f.ndim == 1:
        f = f[:, None]
    if f.ndim != 2:
        raise ValueError(f"{name} must be (n_frames, n_features), got array of shape {f.shape}")
    if not np.isfinite(f).all():
        raise ValueError(f"{name} contain NaN or infinite values; compute features on finite audio")
    return f


def _segments(segments, n: int) -> np.ndarray:
    if segments is None:
        return np.zeros(n, dtype=np.int64)
    seg = np.asarray(segments).ravel()
    if seg.shape != (n,):
        raise ValueError(f"segments must give one label per frame ({n}), got {seg.shape[0]}")
    return seg


def runs(seg: np.ndarray) -> list[slice]:
    """Slices of the runs of equal consecutive labels."""
    seg = np.asarray(seg).ravel()
    if seg.size == 0:
        return []
    cuts = np.flatnonzero(seg[1:] != seg[:-1]) + 1
    bounds = np.concatenate([[0], cuts, [seg.size]])
    return [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]


def segments_from_index(frame_index) -> np.ndarray:
    """Segment labels from original frame numbers: a new segment wherever numbers jump.

    Parameters
    ----------
    frame_index : array_like of int, shape (n,)
        E.g. a model's training frames, or the ``train_idx`` of a blocked fold.

    Returns
    -------
    ndarray of int64, shape (n,)
        ``[0, 1, 2, 5, 6]`` gives ``[0, 0, 0, 1, 1]``.
    """
    idx = np.asarray(frame_index, dtype=np.int64).ravel()
    if idx.size == 0:
        return idx
    return np.concatenate([[0], np.cumsum(np.diff(idx) != 1)]).astype(np.int64)


def stack_context(features, context: int = 2, segments=None) -> np.ndarray:
    """Stack each frame's features with those of its ``context`` neighbours either side.

    Parameters
    ----------
    features : array_like, shape (n, d)
    context : int
        Frames t-context .. t+context are stacked, earliest first.
    segments : array_like, shape (n,), optional
        Segment label per frame; windows are edge-padded at every change of label (and
        at both ends), so no window reaches into another segment.

    Returns
    -------
    ndarray, shape (n, (2 * context + 1) * d)
    """
    f = _as_features(features)
    n, d = f.shape
    context = int(context)
    if context < 0:
        raise ValueError(f"context must be >= 0 frames, got {context}")
    seg = _segments(segments, n)
    out = np.empty((n, (2 * context + 1) * d))
    for sl in runs(seg):
        block = f[sl]
        m = block.shape[0]
        padded = np.concatenate([np.repeat(block[:1], context, 0), block, np.repeat(block[-1:], context, 0)])
        out[sl] = np.concatenate([padded[k: k + m] for k in range(2 * context + 1)], axis=1)
    return out


class ContextWindow:
    """:func:`stack_context` for a stream: frames in one at a time, windows out as their look-ahead arrives.

    Frame ``t``'s window is output once frame ``t + lookahead`` has been pushed (or at
    :meth:`flush`). Frames before the first are the first repeated; frames after ``t + lookahead``
    that are not in yet (``lookahead < context``, live) are the newest frame repeated. With
    ``lookahead = context`` a whole sequence pushed and flushed gives :func:`stack_context`'s
    windows exactly.

    Parameters
    ----------
    context : int
        Frames either side in a window.
    lookahead : int, optional
        Frames waited for before a window is output (0..context; default ``context``).
    """

    def __init__(self, context: int, lookahead: int | None = None):
        self.context = int(context)
        self.lookahead = self.context if lookahead is None else int(lookahead)
        if self.context < 0 or not 0 <= self.lookahead <= self.context:
            raise ValueError(f"need context >= 0 and lookahead in 0..context, got {context} and {lookahead}")
        self.reset()

    def reset(self) -> None:
        self._frames: list[np.ndarray] = []   # the frames a future window may still need
        self._first = 0                        # stream index of self._frames[0]
        self._next = 0                         # next frame to output
        self._seen = 0

    def _window(self, t: int, last: int) -> np.ndarray:
        k = self.context
        idx = np.clip(np.arange(t - k, t + k + 1), 0, last) - self._first
        return np.concatenate([self._frames[i] for i in idx])

    def _emit(self, upto: int, last: int) -> np.ndarray:
        rows = [self._window(t, last) for t in range(self._next, upto)]
        self._next = max(self._next, upto)
        keep_from = max(0, self._next - self.context)          # the oldest frame a later window needs
        drop = keep_from - self._first
        if drop > 0:
            del self._frames[:drop]
            self._first = keep_from
        return np.array(rows) if rows else np.zeros((0, 0))

    def push(self, frames) -> np.ndarray:
        """Push ``(B, d)`` frames; returns the ``(m, (2 context + 1) d)`` windows now complete (``m`` may be 0)."""
        f = np.atleast_2d(np.asarray(frames, dtype=np.float64))
        for row in f:
            self._frames.append(row.copy())
            self._seen += 1
        if self._seen == 0:
            return np.zeros((0, 0))
        return self._emit(self._seen - self.lookahead, self._seen - 1)

    def flush(self) -> np.ndarray:
        """The windows of the frames still waiting for their look-ahead (the end of the speech)."""
        if self._seen == 0:
            return np.zeros((0, 0))
        return self._emit(self._seen, self._seen - 1)


def smoothing_weights(width: int) -> np.ndarray:
    """Binomial window of ``width`` frames (odd; 1 means no smoothing), summing to 1."""
    width = max(1, int(width))
    if width % 2 == 0:
        width += 1
    w = np.array([1.0])
    for _ in range(width - 1):
        w = np.convolve(w, [0.5, 0.5])
    return w / w.sum()


class FrameSmoother:
    """The binomial window of ``width`` frames over a stream of vectors, with ``lag`` frames of look-ahead.

    Frame ``t`` is output once frame ``t + lag`` has arrived (or at :meth:`flush`), as the weighted
    mean of frames ``t - h .. t + lag`` (``h = width // 2``) with the window's weights, renormalised
    over the frames that exist. ``lag = h`` is the centred window (a file: each frame
    waits for the ``h`` after it); ``lag = 0`` is causal (live: no wait, the newer half of the window,
    so a width of 5 weighs the current and two previous frames 6:4:1); anything between trades
    latency for smoothness.
    """

    def __init__(self, width: int, lag: int | None = None):
        self.weights = smoothing_weights(width)
        self.half = len(self.weights) // 2
        self.lag = self.half if lag is None else int(lag)
        if not 0 <= self.lag <= self.half:
            raise ValueError(f"lag must be 0..{self.half} frames for a window of {len(self.weights)}, got {lag}")
        self._buf: deque = deque(maxlen=self.half + self.lag + 1)
        self._seen = 0      # frames pushed
        self._done = 0      # frames output

    def reset(self) -> None:
        self._buf.clear()
        self._seen = self._done = 0

    def _output(self) -> np.ndarray:
        t, h = self._done, self.half
        first = self._seen - len(self._buf)           # frame index of the oldest frame held
        lo, hi = max(t - h, first, 0), min(t + self.lag, self._seen - 1)
        w = self.weights[lo - t + h: hi - t + h + 1]
        frames = np.stack([self._buf[j - first] for j in range(lo, hi + 1)])
        self._done += 1
        return (w / w.sum()) @ frames

    def push(self, x: np.ndarray) -> np.ndarray | None:
        """Add frame ``x`` ``(n,)``; returns the frame now complete ``(n,)``, or None while it waits."""
        self._buf.append(np.asarray(x, dtype=np.float64))
        self._seen += 1
        return self._output() if self._seen - 1 - self._done >= self.lag else None

    def flush(self) -> list[np.ndarray]:
        """The frames still waiting for look-ahead, without it (the end of a file)."""
        return [self._output() for _ in range(self._seen - self._done)]


def smooth_frames(x: np.ndarray, width: int, segments: np.ndarray | None = None) -> np.ndarray:
    """What a file's synthesis does to its parameters ``x`` ``(n, d)``: :class:`FrameSmoother` with the centred
    window of ``width`` frames, run over each segment on its own. Returns ``(n, d)`` float64."""
    x = np.asarray(x, dtype=np.float64)
    out = np.empty_like(x)
    for r in runs(np.zeros(len(x), np.int64) if segments is None else segments):
        sm = FrameSmoother(width)
        done = [y for row in x[r] if (y := sm.push(row)) is not None] + sm.flush()
        out[r] = np.array(done).reshape(-1, x.shape[1])
    return out
