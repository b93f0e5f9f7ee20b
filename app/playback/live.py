"""The live microphone: blocks in, frames of the trained speaker out, one per 40 ms, with their latency.

    input callback (queues samples only, :class:`~app.audio.capture.Capture`)
      -> worker thread: LiveAnimator.push (streaming MFCCs -> per-frame pipeline, lag 0..2 -> render)
      -> newest frame handed to the view (an older one not yet shown is dropped, and counted)
      -> the view draws it and calls :meth:`LiveSession.displayed`

The sound-to-picture latency of ``../shared/METRICS.md`` splits into parts, each measured or reported:

- **device input**: PortAudio's reported input latency (sound at the input to the callback);
- **analysis window and look-ahead**: a frame's own 40 ms of audio, then the samples after it the
  analysis needs (the resampling filter's look-ahead and the smoothing lag), from
  :attr:`~hierface_core.synthesis.live.LiveFrame.samples_needed`;
- **hierface's part**: from the arrival of the block holding the last sample the frame needs to the frame
  on screen: queueing, processing and display (target p95 <= 40 ms).

No Qt here: the view passes a callback that posts to the GUI thread; tests use the fake audio backend.
"""

from __future__ import annotations

import gc
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np

from hierface_core.synthesis.live import LiveAnimator, LiveFrame

#: Latency samples kept for the statistics (about 80 s of frames).
HISTORY = 2000
LIVE_RATE = 16000
#: Samples per input block: 10 ms at 16 kHz (a frame waits at most this long for its block).
LIVE_BLOCK = 160
#: The interpreter's thread switch interval while live (s; Python's default is 0.005).
SWITCH_INTERVAL_S = 0.0005


@dataclass(frozen=True)
class LiveOutput:
    """A frame made from the microphone, with the times it carries.

    Attributes
    ----------
    frame : LiveFrame
    arrival_time : float
        When the block holding the last sample the frame needed reached hierface (backend clock, s).
    ready_time : float
        When the frame was rendered (same clock).
    rgb : ndarray, shape (H, W, 3) uint8
        The frame as the display takes it, converted on the live worker's thread (the GUI thread only draws it).
    """

    frame: LiveFrame
    arrival_time: float
    ready_time: float
    rgb: np.ndarray | None = None


@dataclass(frozen=True)
class LiveStats:
    """What the live view shows (times in ms; medians and 95th percentiles over the recent frames).

    Attributes
    ----------
    frames, displayed, dropped : int
        Frames made, shown, and made but never shown (a newer one came first).
    overruns : int
        Input blocks the device lost (the worker fell behind or the system was busy).
    input_ms : float
        PortAudio's reported input latency.
    window_ms, lookahead_ms : float
        The frame's own audio (40 ms) and the analysis' look-ahead after it.
    processing_ms, processing_p95_ms : float
        Push of the completing block to the rendered frame.
    controlled_ms, controlled_p95_ms : float
        Arrival of the last needed sample to the frame on screen (hierface's part).
    total_ms : float
        input + window + look-ahead + hierface's median part: the expected sound-to-picture latency.
    """

    frames: int
    displayed: int
    dropped: int
    overruns: int
    input_ms: float
    window_ms: float
    lookahead_ms: float
    processing_ms: float
    processing_p95_ms: float
    controlled_ms: float
    controlled_p95_ms: float
    total_ms: float

    def text(self) -> str:
        """Three lines, every figure with its unit (the Playback panel keeps room for them wrapped)."""
        return (f"latency ≈ {self.total_ms:.0f} ms = input {self.input_ms:.0f} + window {self.window_ms:.0f} "
                f"+ look-ahead {self.lookahead_ms:.0f} + hierface {self.controlled_ms:.0f} ms\n"
                f"hierface p95 {self.controlled_p95_ms:.0f} ms; processing {self.processing_ms:.1f} ms a frame\n"
                f"{self.frames} frames, {self.dropped} dropped, {self.overruns} input overruns")


def _stat(values, q: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=np.float64), q)) * 1000 if values else float("nan")


class LiveSession:
    """Drives a :class:`LiveAnimator` from a microphone :class:`~app.audio.capture.Capture` on a worker thread.

    Parameters
    ----------
    model : HierfaceModel
    capture : Capture
        Not yet started; its ``rate`` is the animator's.
    on_frame : callable, optional
        Called on the worker thread after each new frame (the view posts to the GUI thread).
    size : (width, height), optional
    lag : int
        Frames of smoothing look-ahead (0: causal).
    clock : callable
        The clock of the capture's ``arrival_time`` (the backend's ``now``).
    """

    def __init__(self, model, capture, *, on_frame=None, size: tuple[int, int] | None = None, lag: int = 0,
                 clock=None):
        self.capture = capture
        self.animator = LiveAnimator(model, capture.rate, size=size, lag=lag)
        self.on_frame = on_frame
        self.clock = clock
        self.error: str | None = None
        self._lock = threading.Lock()
        self._latest: LiveOutput | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._switch: float | None = None
        self.frames = self.displayed_count = self.dropped = 0
        self._processing: deque[float] = deque(maxlen=HISTORY)
        self._controlled: deque[float] = deque(maxlen=HISTORY)
        self._lookahead: deque[float] = deque(maxlen=HISTORY)
        #: (time s, opening / eye distance, mouth cluster) of each frame made, for the live timeline
        self.trace: deque[tuple[float, float, int]] = deque(maxlen=HISTORY)
        #: (time s, RMS) of each input block
        self.levels: deque[tuple[float, float]] = deque(maxlen=HISTORY * 4)
        #: (frame index, arrival, ready, on screen, processing s) of each frame shown, for the latency benchmark
        self.shown_log: deque[tuple[int, float, float, float, float]] = deque(maxlen=HISTORY)
        #: (first sample index, ADC time) of each input block, for the latency benchmark
        self.block_log: deque[tuple[int, float]] = deque(maxlen=HISTORY * 4)
        self._mouth = model.mouth

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> None:
        """Start the microphone and the worker (raises AudioDeviceError when the input cannot open)."""
        self.capture.start()
        # Everything alive now (the model, Qt, numpy) is moved out of the collector's sight: a full collection
        # then walks only what the stream itself allocates (15-50 ms stalls become ~0, bench/bench_live.py).
        gc.freeze()
        # The worker and the GUI thread take turns at the interpreter lock; at Python's default 5 ms a frame's
        # many short Python steps each wait for the GUI's paint to let go. 0.5 ms turns cut that wait.
        self._switch = sys.getswitchinterval()
        sys.setswitchinterval(min(self._switch, SWITCH_INTERVAL_S))
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="hierface-live", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
        self._thread = None
        self.capture.stop()
        if self._switch is not None:
            sys.setswitchinterval(self._switch)
            self._switch = None

    def close(self) -> None:
        self.stop()
        self.capture.close()

    # ------------------------------------------------------------------ worker thread
    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                for block in self.capture.read_blocking(0.1):
                    self.process(block)
                if self.capture.error:
                    self.error = self.capture.error
                    return
        except Exception as exc:  # noqa: BLE001 - shown to the user by the view, never lost on the thread
            self.error = f"live animation stopped: {exc}"

    def process(self, block) -> list[LiveOutput]:
        """Push one captured block; returns the frames it completed (the worker calls this; tests may too)."""
        end = block.index + len(block.samples)
        self.block_log.append((block.index, block.adc_time))
        if len(block.samples):
            self.levels.append((end / self.capture.rate, float(np.sqrt(np.mean(np.square(block.samples))))))
        frames = self.animator.push(block.samples)
        ready = self._now()
        out = []
        rate, fps = self.animator.rate, self.animator.fps
        for f in frames:
            # every frame this push completed needed a sample of this block (else an earlier push had completed
            # it): its last needed sample arrived with this block
            o = LiveOutput(f, block.arrival_time, ready, cv2.cvtColor(f.image, cv2.COLOR_BGR2RGB))
            out.append(o)
            self._processing.append(f.processing_s)
            self._lookahead.append(max(0.0, f.samples_needed / rate - (f.index + 1) / fps))
            self.trace.append(((f.index + 0.5) / fps, f.opening, int(f.clusters.get(self._mouth, -1))))
            with self._lock:
                if self._latest is not None:
                    self.dropped += 1
                self._latest = o
                self.frames += 1
        if out and self.on_frame is not None:
            self.on_frame()
        return out

    def _now(self) -> float:
        return self.clock() if self.clock is not None else time.perf_counter()

    # ------------------------------------------------------------------ GUI side
    def take(self) -> LiveOutput | None:
        """The newest frame not yet shown (None when there is none)."""
        with self._lock:
            o, self._latest = self._latest, None
        return o

    def displayed(self, output: LiveOutput, when: float | None = None) -> float:
        """Record that ``output`` is on screen (at ``when``, default now); returns hierface's part in seconds."""
        t = self._now() if when is None else when
        part = t - output.arrival_time
        self._controlled.append(part)
        self.shown_log.append((output.frame.index, output.arrival_time, output.ready_time, t,
                               output.frame.processing_s))
        self.displayed_count += 1
        return part

    def stats(self) -> LiveStats:
        input_ms = float(self.capture.latency_s or 0.0) * 1000
        window_ms = 1000.0 / self.animator.fps
        look = _stat(list(self._lookahead), 50) if self._lookahead else 0.0
        ctrl = _stat(list(self._controlled), 50)
        return LiveStats(self.frames, self.displayed_count, self.dropped, int(self.capture.overruns), input_ms,
                         window_ms, look, _stat(list(self._processing), 50), _stat(list(self._processing), 95),
                         ctrl, _stat(list(self._controlled), 95),
                         input_ms + window_ms + look + (0.0 if np.isnan(ctrl) else ctrl))
