"""Picture follows sound: which frame to show now, read from the output stream's own clock.

:class:`FrameFollower` is polled by the view (a precise Qt timer, every few ms): it asks the
:class:`~app.audio.player.Player` which clip time the output device is playing at this moment
(the stream's clock, never a free-running timer) and answers the frame of that time when it
differs from the frame on screen. After the view has drawn it, :meth:`FrameFollower.shown`
measures the A/V drift of ``../shared/METRICS.md``: the frame shown minus the frame whose 40 ms
of audio the device plays at that moment.

No Qt here: tests drive it with a fake clock.
"""

from __future__ import annotations

import time
from collections import deque

from hierface_core.synthesis.clip import frame_at

#: Drift samples kept (the last minutes of playback at 25 fps).
DRIFT_HISTORY = 1 << 14


class FrameFollower:
    """Chooses the frame to show from a player's clock, and measures the drift of what was shown.

    Parameters
    ----------
    player : Player
        Anything with ``position_s() -> float``.
    fps : float
    n_frames : int
    """

    def __init__(self, player, fps: float, n_frames: int):
        self.player = player
        self.fps = float(fps)
        self.n_frames = int(n_frames)
        self.current: int | None = None
        #: (frame shown, frame playing when it was on screen, clip time, wall seconds from the poll that chose it
        #: to its being on screen) per shown frame, newest last.
        self.log: deque[tuple[int, int, float, float]] = deque(maxlen=DRIFT_HISTORY)
        #: Frames shown during playback, and the largest drift among them in absolute value (kept as they are
        #: shown: the view prints them once a frame, and the log holds minutes)
        self.n_shown = 0
        self.worst_drift = 0
        self._polled = time.perf_counter()

    def frame_now(self) -> int:
        """The frame whose audio the output device is playing now."""
        return frame_at(self.player.position_s(), self.fps, self.n_frames)

    def poll(self) -> int | None:
        """The frame to show now, when it is not the one on screen (else None)."""
        self._polled = time.perf_counter()
        f = self.frame_now()
        return None if f == self.current else f

    def shown(self, frame: int) -> int:
        """Record that ``frame`` is now on screen; returns its drift in frames (shown minus playing)."""
        self.current = int(frame)
        t = self.player.position_s()
        playing = frame_at(t, self.fps, self.n_frames)
        self.log.append((self.current, playing, t, time.perf_counter() - self._polled))
        drift = self.current - playing
        self.n_shown += 1
        if abs(drift) > abs(self.worst_drift):
            self.worst_drift = drift
        return drift

    def moved_to(self, frame: int) -> None:
        """Record that ``frame`` is on screen while paused (a seek, a step): not a frame of playback, so it
        is not in the drift log."""
        self.current = int(frame)

    def forget(self) -> None:
        """Forget what is on screen (after a seek or a new clip: the next poll answers a frame)."""
        self.current = None

    def drifts(self) -> list[int]:
        """Drift of every frame shown (oldest first), in frames."""
        return [s - p for s, p, *_ in self.log]


def drift_summary(log, n_frames: int | None = None) -> dict:
    """Figures of a playback's drift log: frames shown, worst drift, share within +-1 frame, histogram.

    Parameters
    ----------
    log : sequence of (shown, playing, ...) tuples
        :attr:`FrameFollower.log`.
    n_frames : int, optional
        The clip's length: then ``skipped`` counts frames never shown.
    """
    d = [e[0] - e[1] for e in log]
    hist: dict[int, int] = {}
    for v in d:
        hist[v] = hist.get(v, 0) + 1
    out = {"shown": len(d), "worst": max(d, key=abs) if d else 0,
           "within_1": (sum(abs(v) <= 1 for v in d) / len(d)) if d else float("nan"),
           "histogram": dict(sorted(hist.items()))}
    if n_frames is not None:
        out["skipped"] = int(n_frames - len({e[0] for e in log}))
    return out
