"""Running the ASM from the editor: fit this frame, or label the next N frames.

The work runs on a :class:`~app.workers.WorkerPool` thread through the core's
:mod:`hierface_core.annotation.annotate` (``LandmarkTracker``, ``label_frames``). The tracker is
built from the confirmed frames and reused while they do not change. The next N
frames are labelled in small chunks so that each chunk's frames appear in the
timeline as soon as they are done, and a cancel keeps what was finished; the whole
run is one undo step, pushed when it ends.

The ASM learns from at most :data:`TRACKER_MAX_FRAMES` confirmed frames spread evenly over them (a project
whose every frame is confirmed would otherwise read and learn from all of them before each fit: 15-20 s on the
shared clip), and a built one is reused while no more than :data:`TRACKER_STALE_SHARE` of the frames it
learnt from have changed or left the confirmed ones (fitting a confirmed frame makes it automatic; one edit
among a hundred frames changes nothing the models would learn). See docs/adr/0007.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from PySide6.QtCore import QObject, Signal

# Imported here, on the GUI thread at start-up: imported lazily on a worker it held the GIL for about
# 0.3 s and stalled the GUI (bench/gui_heartbeat.py: 286 ms on the first run).
from hierface_core.annotation import annotate
from hierface_core.errors import TrainingError
from hierface_core.files.landmarks import LandmarkSequence
from hierface_core.files.video import iter_frames, read_frame
from hierface_core.progress import Progress

from ..session import FrameData, Session
from ..workers import Partial, Worker, WorkerPool

#: Frames of the first chunk; each next chunk is twice as long, up to MAX_CHUNK. Short first
#: chunks show results at once; long later ones keep the cost of reopening the video
#: (a seek decodes from the previous key frame) small.
FIRST_CHUNK = 4
MAX_CHUNK = 64


def chunks(frames: list[int], first: int = FIRST_CHUNK, largest: int = MAX_CHUNK) -> list[list[int]]:
    """``frames`` cut into runs of ``first``, ``2 * first``, ... frames (at most ``largest``)."""
    out, i, size = [], 0, max(1, first)
    while i < len(frames):
        out.append(frames[i:i + size])
        i += size
        size = min(size * 2, largest)
    return out


def read_frames(video: Path, indices: list[int]) -> Iterator[tuple[int, np.ndarray]]:
    """Decode the given sorted frames, in one pass over runs that are close together."""
    i = 0
    while i < len(indices):
        j = i
        while j + 1 < len(indices) and indices[j + 1] - indices[j] <= 8:
            j += 1
        want = set(indices[i:j + 1])
        for k, img in enumerate(iter_frames(video, indices[i], indices[j] + 1), start=indices[i]):
            if k in want:
                yield k, img
        i = j + 1


#: The most confirmed frames the editor's ASM learns from (evenly spread over them): about a second of reading
#: and building at 256x256; more add little to its shape and profile models.
TRACKER_MAX_FRAMES = 120
#: A built ASM is reused while at most this share of the frames it learnt from have changed (edited, or no
#: longer confirmed) and no more frames have been confirmed than this share of them; past it, it is rebuilt.
TRACKER_STALE_SHARE = 0.1


def training_frames(seq: LandmarkSequence, most: int = TRACKER_MAX_FRAMES) -> list[int]:
    """The confirmed frames the ASM learns from: all of them, or ``most`` spread evenly over them."""
    conf = [k for k, s in enumerate(seq.states) if s == "confirmed"]
    if len(conf) <= most:
        return conf
    picks = np.round(np.linspace(0, len(conf) - 1, most)).astype(int)
    return [conf[i] for i in sorted(set(picks.tolist()))]


def _points_digest(seq: LandmarkSequence, k: int) -> str:
    return hashlib.sha1(np.ascontiguousarray(seq.points[k]).tobytes()).hexdigest()


def tracker_key(seq: LandmarkSequence) -> dict[int, str]:
    """Fingerprint of the frames a tracker would be built from: frame -> digest of its points."""
    return {k: _points_digest(seq, k) for k in training_frames(seq)}


def tracker_still_fits(built: dict[int, str], seq: LandmarkSequence) -> bool:
    """Whether a tracker built from the frames ``built`` (:func:`tracker_key`) may serve ``seq``: at most
    :data:`TRACKER_STALE_SHARE` of them changed or left the confirmed frames, and the confirmed frames have not
    grown by more than that share (a handful of frames: any change rebuilds, which is quick then)."""
    if not built:
        return False
    states, n = seq.states, len(built)
    changed = sum(1 for k, digest in built.items()
                  if k >= len(states) or states[k] != "confirmed" or _points_digest(seq, k) != digest)
    confirmed = sum(1 for s in states if s == "confirmed")
    grown = max(0, min(confirmed, TRACKER_MAX_FRAMES) - (n - changed))
    allowed = int(TRACKER_STALE_SHARE * n)
    return changed <= allowed and grown <= allowed


def _build_tracker(video: Path, seq: LandmarkSequence, config):
    conf = training_frames(seq)
    if not conf:
        raise TrainingError("the ASM learns from confirmed frames: place the template on a frame, "
                            "correct it and confirm it (Enter) first")
    images = []
    for n, (k, img) in enumerate(read_frames(video, conf), start=1):
        images.append(img)
        yield Progress("reading confirmed frames", n, len(conf), f"frame {k}")
    yield Progress("building the ASM", 0, 1, f"from {len(conf)} confirmed frames")
    tracker = annotate.LandmarkTracker.build(images, seq.points[conf], **({} if config is None else {"config": config}))
    yield Progress("building the ASM", 1, 1, f"from {len(conf)} confirmed frames")
    return tracker


def fit_frame_job(video: Path, seq: LandmarkSequence, frame: int, init: np.ndarray, fixed: np.ndarray | None,
                  previous: int | None, tracker, key: dict[int, str], config=None):
    """Generator: fit the ASM to one frame; yields ``Partial(("frames", {frame: points}))``."""
    if tracker is None:
        tracker = yield from _build_tracker(video, seq, config)
        yield Partial(("tracker", key, tracker))
    yield Progress("fitting", 0, 1, f"frame {frame}")
    image = read_frame(video, frame)
    prev = None
    if previous is not None:
        prev = (read_frame(video, previous), np.asarray(seq.points[previous]))
    out = tracker.fit(image, np.asarray(init, float), fixed=fixed, previous=prev)
    yield Partial(("frames", {frame: np.asarray(out, float)}))
    yield Progress("fitting", 1, 1, f"frame {frame}")


def label_next_job(video: Path, seq: LandmarkSequence, frames: list[int], fixed: dict[int, np.ndarray],
                   tracker, key: dict[int, str], config=None):
    """Generator: label ``frames`` in chunks with ``annotate.label_frames``; partial results per chunk."""
    if tracker is None:
        tracker = yield from _build_tracker(video, seq, config)
        yield Partial(("tracker", key, tracker))
    total = len(frames)
    done = 0
    kwargs = {} if config is None else {"config": config}
    for part in chunks(frames):
        fx = {k: fixed[k] for k in part if k in fixed}
        work = annotate.label_frames(video, seq, part, fixed=fx or None, tracker=tracker, **kwargs)
        try:
            while True:
                try:
                    p = next(work)
                except StopIteration as stop:
                    seq = stop.value
                    break
                inner = round(p.fraction * len(part)) if isinstance(p, Progress) else 0
                yield Progress("labelling", min(done + inner, total), total,
                               f"frames {part[0]}-{part[-1]}")
        finally:
            work.close()
        done += len(part)
        result = {k: np.array(seq.points[k]) for k in part if seq.states[k] == "automatic"}
        yield Partial(("frames", result))
        yield Progress("labelling", done, total, f"{done} of {total} frames")
    return seq


class AsmController(QObject):
    """Starts, follows and cancels ASM runs for a :class:`~app.session.Session`.

    Signals
    -------
    running_changed(bool)
    progress(object)
        :class:`~hierface_core.progress.Progress` of the running job.
    failed(object)
        The exception a job raised.
    finished(str)
        A summary of a run that ended (finished or cancelled).
    """

    running_changed = Signal(bool)
    progress = Signal(object)
    failed = Signal(object)
    finished = Signal(str)

    def __init__(self, session: Session, pool: WorkerPool | None = None, parent: QObject | None = None):
        super().__init__(parent)
        self.session = session
        self.pool = pool if pool is not None else WorkerPool(1, self)
        self.config = None
        self._worker: Worker | None = None
        self._tracker: tuple[dict[int, str], object] | None = None
        self._before: dict[int, FrameData] = {}
        self._after: dict[int, FrameData] = {}
        self._text = ""
        self._cancelled = False
        session.project_changed.connect(self._forget_tracker)

    @property
    def running(self) -> bool:
        return self._worker is not None

    @property
    def worker(self) -> Worker | None:
        return self._worker

    def _forget_tracker(self) -> None:
        self._tracker = None

    def _cached_tracker(self, seq: LandmarkSequence):
        """The tracker built before, while it still fits ``seq`` (:func:`tracker_still_fits`), else None."""
        if self._tracker is not None and tracker_still_fits(self._tracker[0], seq):
            return self._tracker[1]
        return None

    def _can_start(self) -> bool:
        s = self.session
        if s.project is None or self.running:
            return False
        if "confirmed" not in s.states:
            self.failed.emit(TrainingError(
                "the ASM learns from confirmed frames: place the template on a frame (T), correct it and "
                "confirm it (Enter) first"))
            return False
        return True

    # ------------------------------------------------------------------ starting
    def run_this_frame(self) -> bool:
        """Fit the ASM to the current frame (from its points, or the nearest labelled frame's)."""
        if not self._can_start():
            return False
        s = self.session
        proj = s.project
        f = s.current_frame
        data = s.frame_data(f)
        if data.points is not None:
            init, fixed = data.points, (data.fixed if data.fixed.any() else None)
        else:
            src = s.nearest_labelled(f)
            if src is None:
                return False
            init, fixed = proj.landmarks.points[src].copy(), None
        # Track from the previous frame when the start is that frame's shape (an empty frame, or a copy
        # of it); a shape the user placed on this frame is already where it belongs.
        previous = None
        if f > 0 and proj.landmarks.states[f - 1] != "empty" and (
                data.points is None or np.array_equal(data.points, proj.landmarks.points[f - 1])):
            previous = f - 1
        seq = proj.landmarks
        key = tracker_key(seq)
        tracker = self._cached_tracker(seq)
        self._start(lambda: fit_frame_job(proj.video, seq, f, init, fixed, previous, tracker, key, self.config),
                    [f], f"ASM fit frame {f}")
        return True

    def run_next(self, n: int) -> bool:
        """Label the ``n`` frames after the current one (confirmed frames are left as they are)."""
        if not self._can_start():
            return False
        s = self.session
        proj = s.project
        f = s.current_frame
        frames = [k for k in range(f + 1, min(f + 1 + int(n), proj.n_frames))
                  if proj.landmarks.states[k] != "confirmed"]
        if not frames:
            s.status_message.emit("no frames to label after this one")
            return False
        seq = proj.landmarks
        fixed = {k: proj.fixed[k].copy() for k in frames if proj.fixed[k].any()}
        key = tracker_key(seq)
        tracker = self._cached_tracker(seq)
        self._start(lambda: label_next_job(proj.video, seq, frames, fixed, tracker, key, self.config),
                    frames, f"ASM label frames {frames[0]}-{frames[-1]}")
        return True

    def cancel(self) -> bool:
        if self._worker is None:
            return False
        self._cancelled = True
        self._worker.cancel()
        return True

    def _start(self, make_work, frames: list[int], text: str) -> None:
        s = self.session
        self._before = {k: s.frame_data(k) for k in frames}
        self._after = {}
        self._text = text
        self._cancelled = False
        w = Worker(make_work, name=text)
        w.signals.progress.connect(self.progress)
        w.signals.partial.connect(self._partial)
        w.signals.error.connect(self.failed)
        w.signals.done.connect(self._done)
        self._worker = w
        s.set_busy(True)
        self.running_changed.emit(True)
        self.pool.start(w)

    # ------------------------------------------------------------------ results
    def _partial(self, value) -> None:
        kind = value[0]
        if kind == "tracker":
            self._tracker = (value[1], value[2])
            return
        s = self.session
        changes = {}
        for k, pts in value[1].items():
            old = self._before.get(k) or s.frame_data(k)
            if old.state == "confirmed" and k not in self._before:
                continue
            changes[k] = FrameData(np.asarray(pts, float), "automatic", old.fixed.copy())
        if changes:
            s.apply_frames(changes)
            self._after.update(changes)

    def _done(self) -> None:
        s = self.session
        self._worker = None
        s.set_busy(False)
        if self._after:
            s.push_frames(dict(self._after), self._text, already_applied=True,
                          before={k: self._before[k] for k in self._after})
        n = len(self._after)
        what = f"{n} frame{'s' if n != 1 else ''} labelled"
        self.running_changed.emit(False)
        self.finished.emit(f"{self._text}: {'cancelled, ' if self._cancelled else ''}{what}")
