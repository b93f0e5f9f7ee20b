"""Live animation: audio blocks in, rendered frames out, one frame per 40 ms of audio.

The path of a live microphone (and of any stream whose end is not known):

    samples -> MfccStream (the MFCCs of each frame, equal to the whole-file analysis)
            -> FramePipeline.live (cluster choice and estimate per frame,
               causal or short-lag smoothing, running speaker normalisation)
            -> FrameRenderer (parent-approximation, colour, warp, composite)

It is the same computation as ``hierface synth`` (:func:`hierface_core.synthesis.predict.synthesize`
is the :class:`~hierface_core.synthesis.predict.FramePipeline` with the centred window), with two
differences a stream forces: the smoothing window sees at most ``lag`` frames ahead, and the
speaker normalisation uses running statistics.

Latency a frame carries, besides processing: its own 40 ms of audio, the analysis' look-ahead
(the resampling filter needs samples after the window), and ``lag`` frames of smoothing look-ahead.
Each :class:`LiveFrame` says how many samples had to arrive before it could be made.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from hierface_core.speech.silence import StreamingSilence
from hierface_core.speech.stream import MfccStream
from hierface_core.synthesis.clip import normalised_opening
from hierface_core.synthesis.predict import FramePipeline
from hierface_core.synthesis.render import FrameRenderer


@dataclass(frozen=True)
class LiveFrame:
    """One rendered frame of a stream.

    Attributes
    ----------
    index : int
        Frame number since the stream started (frame ``i`` shows audio ``i/fps .. (i+1)/fps`` s).
    image : ndarray, shape (H, W, 3) uint8 BGR
    shape : ndarray, shape (82, 2)
        Synthesized landmarks in output pixels.
    opening : float
        Its inner-lip opening over the inter-ocular distance (the live timeline's curve).
    clusters : dict of str to int
        Chosen cluster of each node.
    samples_needed : int
        Input samples that had to arrive before this frame could be made (its window, the
        analysis' look-ahead and the smoothing lag).
    processing_s : float
        Wall time from the start of the push that completed this frame to the frame rendered.
    """

    index: int
    image: np.ndarray
    shape: np.ndarray
    opening: float
    clusters: dict
    samples_needed: int
    processing_s: float


class LiveAnimator:
    """Turns a stream of audio samples into frames of the trained speaker as they can be made.

    Parameters
    ----------
    model : HierfaceModel
    rate : int
        Sample rate of the pushed audio, Hz.
    size : (width, height), optional
        Output frame size (default the training video's).
    lag : int
        Frames of smoothing look-ahead (0: causal; at most half the smoothing window).
    smoothing, projection, choice : optional
        Override the model's synthesis options.
    clock : callable
        Seconds, monotonic (tests pass a fake one).
    silence : bool, optional
        False: ignore the model's silence model (default: frames of silence rest on the closed mouth when the
        model has one).
    """

    def __init__(self, model, rate: int, *, size: tuple[int, int] | None = None, lag: int = 0,
                 smoothing: int | None = None, projection: str | None = None, choice: str | None = None,
                 clock=time.perf_counter, silence: bool | None = None):
        self.model = model
        self.rate = int(rate)
        self.mfcc = MfccStream(self.rate, model.mfcc)
        self.pipeline = FramePipeline.live(model, lag=lag, smoothing=smoothing, projection=projection, choice=choice)
        self.renderer = FrameRenderer(model, output_size=size)
        # Silence (a model with a silence model): each frame's log energy, then its weight with no look-ahead
        # (the entry into a silence starts min_frames - 1 frames late; the exit is at once).
        use = model.silence is not None and silence is not False
        self.silence = StreamingSilence(model.silence, lag=0) if use else None
        self.clock = clock
        self._next = 0          # index of the next frame to output
        # samples pushed when each analysed frame not yet output became ready (frames _next, _next + 1, ...)
        self._analysed_upto: deque[int] = deque()

    @property
    def fps(self) -> float:
        return float(self.model.mfcc.fps)

    @property
    def lag(self) -> int:
        return self.pipeline.lag

    @property
    def output_size(self) -> tuple[int, int]:
        return self.renderer.output_size

    def reset(self) -> None:
        """Start a new stream (time 0, fresh normalisation and smoothing)."""
        self.mfcc.reset()
        self.pipeline.reset()
        if self.silence is not None:
            self.silence.reset()
        self.renderer.reset()
        self._next = 0
        self._analysed_upto.clear()

    def push(self, samples: np.ndarray) -> list[LiveFrame]:
        """Add audio ``(n,)`` or ``(n, channels)`` at :attr:`rate`; returns the frames now complete."""
        t0 = self.clock()
        frames = self.mfcc.push_frames(samples)
        self._analysed_upto.extend([self.mfcc.n_samples_pushed] * len(frames.features))
        return self._frames(self.pipeline.push(frames.features, self._rest(frames.energy)), t0)

    def _rest(self, energy: np.ndarray) -> np.ndarray | None:
        """Silence weights ``(n,)`` of the frames just analysed, from their log energies ``(n,)`` (the analysis
        frames the samples once for both), with no look-ahead; None without a silence model."""
        if self.silence is None:
            return None
        return self.silence.push(energy) if len(energy) else np.zeros(0)

    def flush(self) -> list[LiveFrame]:
        """End the stream: the frames still waiting for look-ahead."""
        t0 = self.clock()
        frames = self.mfcc.flush_frames()
        self._analysed_upto.extend([self.mfcc.n_samples_pushed] * len(frames.features))
        parts = [self.pipeline.push(frames.features, self._rest(frames.energy)), self.pipeline.flush()]
        return self._frames(parts[0], t0) + self._frames(parts[1], t0)

    def _frames(self, result, t0: float) -> list[LiveFrame]:
        n = result.n_frames
        if n == 0:
            return []
        rendered = self.renderer.render(result.params)
        openings = normalised_opening(np.asarray(rendered.shapes))
        now = self.clock()
        out = []
        for i in range(n):
            # a frame needs the analysis of the frame ``lag`` after it (or the last analysed, at the end)
            needed = self._analysed_upto[min(self.lag, len(self._analysed_upto) - 1)]
            self._analysed_upto.popleft()
            out.append(LiveFrame(self._next + i, rendered.frames[i], rendered.shapes[i], float(openings[i]),
                                 {k: int(v[i]) for k, v in result.clusters.items()}, needed, now - t0))
        self._next += n
        return out
