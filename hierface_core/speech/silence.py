"""Silence: frames well below the utterance's own speech level rest on the speaker's closed mouth.

Requirement: "frames below a speech-energy threshold learnt from the training audio rest on the
speaker's own closed mouth, entering and leaving it smoothly". A speech-driven model maps the
room noise of a pause to *some* mouth, which then quivers with the noise and never quite closes.
Here every frame gets a weight ``w`` in [0, 1] (1 = fully at rest) and the appearance parameters
of every node become ``c' = (1 - w) c + w c_closed``.

Method
------
Energy is the natural-log RMS of each 40 ms video frame (:func:`~hierface_core.speech.mfcc.frame_log_energy`).

1. **Relative energy.** ``rel = e - level`` with ``level`` the utterance's own speech level, the
   95th percentile of its frame energies (:data:`LEVEL_PERCENTILE`). So a louder or quieter
   recording (any gain) gives the same weights. A file that is silent for more than ~95% of its
   length, or holds room noise only, has no speech level: its quietest frames then pass for
   speech and it is not clamped (``hierface synth`` handles digital silence on its own). A floor
   guard (level >= 2nd percentile + 3 nats) was tried for such files. It bound on 36-88% of
   pause-free speech windows of cnn2, doubling their false silences, and still left 0-75% of
   real noise-only stretches unclamped, so it was dropped.
2. **Hysteresis.** A silence starts at a frame with ``rel < threshold`` and lasts while
   ``rel <= threshold + hysteresis``; a run shorter than ``min_frames`` is not a silence
   (stop closures and the dips between words are not clamped).
3. **Ramps.** Inside each silence ``[a, b)`` the weight rises over ``ramp`` frames with a raised
   cosine ``rc(k) = 0.5 - 0.5 cos(pi (k + 1) / (ramp + 1))`` and falls the same way so that it
   is back to 0 on the first speech frame ``b``: ``w(t) = min(rc(t - a), rc(b - 1 - t))``
   (``rc(k) = 1`` for ``k >= ramp``). A silence that begins a file (or segment) has no entry
   ramp and one that ends it no exit ramp. Both ramps lie inside the silence: the mouth never
   closes over sound, and it opens by the time the sound starts.

The threshold is learnt (:func:`fit_silence`) from the training audio's relative energies.
The noise floor forms a narrow low mode and speech a broad high one; the threshold is the
middle of the density valley between them (Gaussian kernel density, bandwidth
:data:`KDE_BANDWIDTH`). It falls back to :data:`DEFAULT_THRESHOLD` when there is no such mode
(almost no silence in the training audio); ``threshold_source`` records which happened. The
closed mouth is, per node, the mean parameters of the training frames that are silent and
closed (opening at most the 10th percentile of all training openings). If fewer than
:data:`MIN_CLOSED_FRAMES` are, the most closed frames overall are used instead
(``closed_source``).

Measured (scripts outside the repository, on ``data/cnn2`` and the three GRID clips)
--------------------------------------------------------------------------------
* Threshold. A two-component Gaussian mixture (``-2.09``) and Otsu (``-1.79``) put it inside
  speech on the newsreader: silence is only ~14% of her clip and her speech energy is broad and
  skewed, so both split speech in two. The kernel-density valley gives ``-2.72`` (bandwidth
  0.2; -2.66 at 0.1, -2.72 at 0.15). Her noise floor mode is at ``-3.3`` and her speech mode at
  ``-0.7``. The GRID noise floors lie 3.4-3.9 nats under their own speech levels.
* Detection with the cnn2 threshold, hysteresis 0.3 and ``min_frames`` 4. It marks 13.6% of
  cnn2 as silent: nine pauses of 4-18 frames, every one at the noise floor (mean relative energy
  -3.1 or lower). It rejects 15 dips of 1-3 frames. A hysteresis of 0.5 adds three 4-frame runs
  at -2.6 to -2.8, above the floor: likely dips inside speech. On GRID it finds the leading and
  trailing silence of all three clips (44-57% of their frames). With the cnn2 model, bbaf2n is
  [0, 25) and [54, 60) + [63, 75), lbax4n [0, 11) and [51, 75), pwij3p [0, 12) and [54, 75).
* Gain. The GRID audio scaled by 0.1 and by 3 gives identical weights. The file version is
  exactly gain invariant: every statistic moves with the gain.
* Whose mouth is closed in silence? The newsreader's is *not*: she breathes through it in
  pauses, and her mean opening/IOD is 0.067 in detected silence against 0.057 in speech. The GRID
  speakers' mouths are closed in their trailing silences (opening 0.001-0.008, 88-100% of frames
  under 0.02), but open in the leading ones before they speak (0.038, 0.184, 0.128).
* Value. The opening predicted by the METRICS.md baselines trained on cnn2, blended to the
  closed mouth, compared by r_open. On the GRID clips the ridge baseline rises from 0.27/0.42/0.35
  to 0.37/0.57/0.46 and the nearest-frame baseline from 0.08/-0.21/0.14 to 0.29/0.31/0.50; the
  quiver in silence (mean frame-to-frame change of the opening) goes to 0. On cnn2's own
  held-out folds the ridge mean falls from 0.55 to 0.40, because she is open in her pauses. The
  truth made noisy (+0.3 s.d.) falls from 0.96 to 0.81 on cnn2 and to 0.74-0.80 on GRID: a
  prediction that is already right in silence is made wrong wherever the person is not closed.
* Ramp. r_open on GRID is 0.50 with steps (0), 0.47 with 2 frames and 0.45 with 3; cnn2 is flat
  at 0.40. 2 frames (weights 0.25, 0.75) is the shortest ramp that is still not a jump.

Streaming
---------
:class:`StreamingSilence` gives the weights live, frame by frame, with a fixed look-ahead of
``lag`` frames. What differs from the file version:

* the speech level is a running estimate: :meth:`SilenceModel.speech_level` (the 95th percentile)
  over the last ``window`` frames (default 10 s). For the first second
  (:attr:`StreamingSilence.WARMUP_FRAMES`) it is the training speaker's level, or the level of
  the frames so far when that is higher. Inside a confirmed silence the level is held: frames
  are not fed to it, so a silence of any length stays silent. Measured: a 30 s noise gap stays
  at weight 1 throughout. A stream differs from the file version by a mean |dw| of 0.04 (lag 0)
  and 0.014 (lag 2) over cnn2. On the GRID clips played back to back it differs by 0.08 and 0.05
  after the first clip (a new speaker is judged by the previous one's level until their own is in). A gain of
  0.1 or 3 changes nothing after the first second. In that first second a louder microphone's
  noise can pass for speech (GRID at gain 3: the first clip's leading silence is missed);
* a silence is known only once ``min_frames`` low frames are in, so its entry ramp starts
  ``max(0, min_frames - 1 - lag)`` frames late (a smooth but late close; harmless, the sound has
  already stopped);
* its end is known ``lag`` frames ahead, so the first ``max(0, ramp - lag)`` steps of the exit
  ramp are skipped: with ``lag = 0`` the mouth is released in one step on the first speech frame.
  This keeps the opening on time, because a mouth that opens after its sound is the visible error.

With a fixed level (``level=``) and ``lag >= max(min_frames - 1, ramp)`` the stream gives
exactly the file version's weights (tested).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Mapping

import numpy as np

from hierface_core.checks import check_finite, check_whole
from hierface_core.errors import ConfigError, ModelFileError, TrainingError
from hierface_core.speech.context import runs as _label_runs

__all__ = [
    "DEFAULT_THRESHOLD",
    "DEFAULT_HYSTERESIS",
    "DEFAULT_MIN_FRAMES",
    "DEFAULT_RAMP",
    "SilenceModel",
    "StreamingSilence",
    "fit_silence",
    "learn_threshold",
    "raised_cosine",
]

#: Threshold (nats below the speech level) when the training audio has too little silence to learn
#: one: the value learnt on the cnn2 newsreader (-2.72, about 24 dB under her 95th-percentile level).
DEFAULT_THRESHOLD = -2.7
#: A silence lasts until the relative energy exceeds threshold + hysteresis (nats, ~2.6 dB).
DEFAULT_HYSTERESIS = 0.3
#: The shortest silence, in frames (4 = 160 ms; stop closures last 50-120 ms).
DEFAULT_MIN_FRAMES = 4
#: Frames of each raised-cosine entry and exit ramp (2 = 80 ms: weights 0.25, 0.75, then 1).
DEFAULT_RAMP = 2
#: Percentile of an utterance's frame energies taken as its speech level.
LEVEL_PERCENTILE = 95.0
#: Kernel bandwidth (nats) of the energy density whose valley gives the learnt threshold.
KDE_BANDWIDTH = 0.2
#: A learnt threshold is clipped to this range of relative energy (nats). The measured noise floors
#: lie 3.3-3.9 nats under the speech level, so a lower threshold (the middle of a studio
#: recording's empty valley, say) would miss ordinary microphones' silences. Speech starts near -2
#: (where a Gaussian mixture and Otsu cut the newsreader's speech).
THRESHOLD_RANGE = (-3.0, -2.2)
#: Fewest share of training frames below a learnt threshold (else the default is used).
MIN_SILENT_SHARE = 0.02
#: Closed: an opening at most this percentile of all the training openings.
CLOSED_PERCENTILE = 10.0
#: Fewest silent-and-closed frames for the closed mouth to come from silence alone.
MIN_CLOSED_FRAMES = 3
#: Largest min_frames and ramp accepted (frames; 250 = 10 s at 25 fps).
MAX_FRAMES_SETTING = 250

THRESHOLD_SOURCES = ("learnt", "default", "given")
CLOSED_SOURCES = ("silent", "most-closed")

_ARRAY_FIELDS = ("threshold", "hysteresis", "min_frames", "ramp", "closed_opening", "train_level",
                 "threshold_source", "closed_source", "n_closed", "silent_share")


# ----------------------------------------------------------------------------- helpers


def raised_cosine(k, ramp: int) -> np.ndarray:
    """Ramp value ``rc(k)`` at step ``k`` (0-based) of a ``ramp``-frame raised-cosine ramp.

    Parameters
    ----------
    k : array_like of int
        Steps; ``k >= ramp`` gives 1, ``k < 0`` gives 0.
    ramp : int

    Returns
    -------
    ndarray of float64, same shape as ``k``
        ``0.5 - 0.5 cos(pi (k + 1) / (ramp + 1))``: strictly increasing over ``0..ramp-1``,
        strictly inside (0, 1) there.
    """
    k = np.asarray(k, dtype=np.float64)
    out = 0.5 - 0.5 * np.cos(np.pi * (np.clip(k, -1, ramp) + 1.0) / (ramp + 1.0))
    return np.where(k >= ramp, 1.0, np.where(k < 0, 0.0, out))


def _energy(energy, name: str = "energy") -> np.ndarray:
    e = np.asarray(energy, dtype=np.float64)
    if e.ndim != 1:
        raise ValueError(f"{name} must be one log energy per frame, shape (n_frames,), got shape {e.shape}")
    if not np.isfinite(e).all():
        raise ValueError(f"{name} holds NaN or infinite values; frame_log_energy gives finite ones")
    return e


def _segment_slices(segments, n: int) -> list[slice]:
    if segments is None:
        return [slice(0, n)] if n else []
    seg = np.asarray(segments).ravel()
    if seg.shape != (n,):
        raise ValueError(f"segments must give one label per frame ({n}), got {seg.shape[0]}")
    return _label_runs(seg)


def _hysteresis_runs(rel: np.ndarray, threshold: float, hysteresis: float) -> list[tuple[int, int]]:
    """``[a, b)`` runs of the hysteresis state 'silent' over ``rel`` (state starts 'speech')."""
    out = []
    silent = False
    start = 0
    leave = threshold + hysteresis
    for t, x in enumerate(rel.tolist()):
        if silent:
            if x > leave:
                out.append((start, t))
                silent = False
        elif x < threshold:
            silent, start = True, t
    if silent:
        out.append((start, rel.size))
    return out


def _kde(rel: np.ndarray, bandwidth: float) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian kernel density of ``rel`` on a 0.01-nat grid (binned, then convolved)."""
    step = 0.01
    lo, hi = float(rel.min()) - 4 * bandwidth, float(rel.max()) + 4 * bandwidth
    n_bins = int(np.ceil((hi - lo) / step)) + 1
    hist = np.bincount(np.clip(np.round((rel - lo) / step).astype(np.int64), 0, n_bins - 1), minlength=n_bins)
    half = int(np.ceil(4 * bandwidth / step))
    kernel = np.exp(-0.5 * (np.arange(-half, half + 1) * step / bandwidth) ** 2)
    density = np.convolve(hist.astype(np.float64), kernel / kernel.sum(), mode="same") / rel.size
    return lo + step * np.arange(n_bins), density


def learn_threshold(rel, *, bandwidth: float = KDE_BANDWIDTH, min_share: float = MIN_SILENT_SHARE,
                    default: float = DEFAULT_THRESHOLD) -> tuple[float, str]:
    """Silence threshold from relative frame energies: the valley above the noise floor's mode.

    Parameters
    ----------
    rel : array_like, shape (n_frames,)
        Frame log energies minus the utterance's speech level (nats).
    bandwidth : float
        Kernel density bandwidth (nats).
    min_share : float
        Fewest share of frames below the valley for it to count.
    default : float
        Returned when no noise-floor mode is found.

    Returns
    -------
    threshold : float
        Relative energy (nats, negative), clipped to :data:`THRESHOLD_RANGE` when learnt.
    source : str
        ``"learnt"`` or ``"default"``.

    Notes
    -----
    The speech mode is the density's maximum at ``rel >= -1.5``; the floor mode is the
    highest local maximum at least 1 nat below it and below -2. The threshold is the middle
    of the valley between them: of the stretch around the density minimum ``d_min`` where the
    density stays under ``d_min + 0.1 (d_floor - d_min)`` (the minimum itself in a narrow valley,
    the middle of the gap in a wide, empty one such as a studio's digital silence). A valley
    shallower than 0.7 of the floor mode, or fewer than ``min_share`` of the frames under it, is
    no valley.
    """
    r = _energy(rel, "relative energies")
    if r.size < 2 * DEFAULT_MIN_FRAMES or float(np.ptp(r)) < 1.0:
        return float(default), "default"
    x, d = _kde(r, bandwidth)
    speech_zone = np.flatnonzero(x >= -1.5)
    if speech_zone.size == 0:
        return float(default), "default"
    i_speech = int(speech_zone[np.argmax(d[speech_zone])])
    peaks = np.flatnonzero((d[1:-1] > d[:-2]) & (d[1:-1] >= d[2:])) + 1
    peaks = peaks[(x[peaks] <= min(-2.0, x[i_speech] - 1.0))]
    if peaks.size == 0:
        return float(default), "default"
    i_floor = int(peaks[np.argmax(d[peaks])])
    between = np.arange(i_floor, i_speech + 1)
    i_min = int(between[np.argmin(d[between])])
    d_floor, d_min = float(d[i_floor]), float(d[i_min])
    if d_min > 0.7 * d_floor:
        return float(default), "default"
    tol = d_min + 0.1 * (d_floor - d_min)
    lo = hi = i_min
    while hi + 1 <= i_speech and d[hi + 1] <= tol:
        hi += 1
    while lo - 1 >= i_floor and d[lo - 1] <= tol:
        lo -= 1
    threshold = float(np.clip(0.5 * (x[lo] + x[hi]), *THRESHOLD_RANGE))
    if np.mean(r < threshold) < min_share:
        return float(default), "default"
    return threshold, "learnt"


# ----------------------------------------------------------------------------- the model


@dataclass(frozen=True)
class SilenceModel:
    """Where a file is silent, and the closed mouth it rests on there.

    Attributes
    ----------
    threshold : float
        Relative energy (nats below the speech level, negative) under which a silence starts.
    hysteresis : float
        A silence lasts while the relative energy is at most ``threshold + hysteresis``.
    min_frames : int
        Shortest silence in frames; a shorter low run is not clamped.
    ramp : int
        Frames of the raised-cosine entry and exit ramps (0: steps).
    closed : mapping of str to ndarray, shape (n_c,)
        Per node, its appearance parameters of the speaker's closed mouth (read-only arrays).
    closed_opening : float
        Mean mouth opening of the frames ``closed`` was averaged over (the opening's units).
    train_level : float
        The training audio's speech level (absolute log RMS); a stream's starting level.
    threshold_source : str
        ``"learnt"`` (from the training audio), ``"default"`` (too little silence to learn from)
        or ``"given"``.
    closed_source : str
        ``"silent"`` (silent, closed training frames) or ``"most-closed"`` (the most closed
        frames overall, as too few silent frames were closed).
    n_closed : int
        Training frames averaged into ``closed``.
    silent_share : float
        Share of the training frames detected as silent.
    """

    threshold: float = DEFAULT_THRESHOLD
    hysteresis: float = DEFAULT_HYSTERESIS
    min_frames: int = DEFAULT_MIN_FRAMES
    ramp: int = DEFAULT_RAMP
    closed: Mapping[str, np.ndarray] = field(default_factory=dict, compare=False)
    closed_opening: float = 0.0
    train_level: float = 0.0
    threshold_source: str = "given"
    closed_source: str = "silent"
    n_closed: int = 0
    silent_share: float = 0.0

    def __post_init__(self) -> None:
        threshold = check_finite("the silence threshold", self.threshold)
        if not -20.0 <= threshold < 0.0:
            raise ConfigError(f"the silence threshold must be below the speech level (-20..0 nats), got {threshold:g}")
        hysteresis = check_finite("the silence hysteresis", self.hysteresis)
        if not 0.0 <= hysteresis <= 5.0:
            raise ConfigError(f"the silence hysteresis must be 0..5 nats, got {hysteresis:g}")
        if threshold + hysteresis >= 0.0:
            raise ConfigError(f"threshold + hysteresis must stay below the speech level (0), got "
                              f"{threshold:g} + {hysteresis:g}")
        object.__setattr__(self, "threshold", threshold)
        object.__setattr__(self, "hysteresis", hysteresis)
        for name, what, low in (("min_frames", "min_frames", 1), ("ramp", "the silence ramp", 0)):
            object.__setattr__(self, name, check_whole(what, getattr(self, name), low, MAX_FRAMES_SETTING,
                                                       float_ok=True))
        if not isinstance(self.closed, Mapping):
            raise ConfigError(f"closed must map node names to parameter vectors, got {type(self.closed).__name__}")
        closed = {}
        for node, c in self.closed.items():
            if not isinstance(node, str) or not node:
                raise ConfigError(f"closed-mouth node names must be non-empty strings, got {node!r}")
            arr = np.array(c, dtype=np.float64)
            if arr.ndim != 1 or not np.isfinite(arr).all():
                raise ConfigError(f"node {node!r}: the closed mouth must be a finite (n_c,) vector, "
                                  f"got shape {arr.shape}")
            arr.setflags(write=False)
            closed[node] = arr
        object.__setattr__(self, "closed", MappingProxyType(closed))
        opening = check_finite("the closed opening", self.closed_opening)
        if opening < 0:
            raise ConfigError(f"the closed opening must be >= 0, got {opening:g}")
        object.__setattr__(self, "closed_opening", opening)
        object.__setattr__(self, "train_level", check_finite("the training speech level", self.train_level))
        if self.threshold_source not in THRESHOLD_SOURCES:
            raise ConfigError(f"threshold_source must be one of {', '.join(THRESHOLD_SOURCES)}, "
                              f"got {self.threshold_source!r}")
        if self.closed_source not in CLOSED_SOURCES:
            raise ConfigError(f"closed_source must be one of {', '.join(CLOSED_SOURCES)}, got {self.closed_source!r}")
        object.__setattr__(self, "n_closed", check_whole("n_closed", self.n_closed, 0, 2**62, float_ok=True))
        share = check_finite("the silent share", self.silent_share)
        if not 0.0 <= share <= 1.0:
            raise ConfigError(f"the silent share must be in 0..1, got {share:g}")
        object.__setattr__(self, "silent_share", share)

    # -- detection --------------------------------------------------------------------------------

    def speech_level(self, energy) -> float:
        """Speech level of an utterance: its 95th-percentile frame energy.

        Parameters
        ----------
        energy : array_like, shape (n_frames,)
            Natural-log RMS per frame; at least one frame.

        Returns
        -------
        float
        """
        e = _energy(energy)
        if e.size == 0:
            raise ValueError("the speech level of no frames is undefined")
        return float(np.percentile(e, LEVEL_PERCENTILE))

    def silences(self, energy, *, segments=None, level: float | None = None) -> list[tuple[int, int]]:
        """The silences of a file: ``[a, b)`` frame ranges, at least ``min_frames`` long.

        Parameters
        ----------
        energy : array_like, shape (n_frames,)
        segments : array_like, shape (n_frames,), optional
            Segment label per frame; no silence crosses a change of label.
        level : float, optional
            Speech level to use instead of :meth:`speech_level` of ``energy``.

        Returns
        -------
        list of (int, int)
        """
        e = _energy(energy)
        pieces = _segment_slices(segments, e.size)
        if e.size == 0:
            return []
        lvl = self.speech_level(e) if level is None else check_finite("the speech level", level)
        rel = e - lvl
        out = []
        for s in pieces:
            for a, b in _hysteresis_runs(rel[s], self.threshold, self.hysteresis):
                if b - a >= self.min_frames:
                    out.append((s.start + a, s.start + b))
        return out

    def weights(self, energy, *, segments=None, level: float | None = None) -> np.ndarray:
        """How far each frame of a whole file rests on the closed mouth.

        Parameters
        ----------
        energy : array_like, shape (n_frames,)
            Natural-log RMS per video frame (:func:`~hierface_core.speech.mfcc.frame_log_energy`).
        segments : array_like, shape (n_frames,), optional
            Segment label per frame (e.g. training frames around gaps): silences and ramps stop at
            every change of label, and a segment's ends count as the file's ends.
        level : float, optional
            Speech level to use instead of :meth:`speech_level` of ``energy``.

        Returns
        -------
        ndarray of float64, shape (n_frames,)
            In [0, 1]; 1 = fully at rest, 0 = the prediction unchanged.
        """
        e = _energy(energy)
        w = np.zeros(e.size)
        starts = {s.start for s in _segment_slices(segments, e.size)}
        ends = {s.stop for s in _segment_slices(segments, e.size)}
        for a, b in self.silences(e, segments=segments, level=level):
            k = np.arange(b - a)
            up = np.ones(b - a) if a in starts else raised_cosine(k, self.ramp)
            down = np.ones(b - a) if b in ends else raised_cosine(b - a - 1 - k, self.ramp)
            w[a:b] = np.minimum(up, down)
        return w

    def blend(self, params: Mapping[str, np.ndarray], weights) -> dict[str, np.ndarray]:
        """Move each frame's parameters toward the closed mouth: ``c' = (1 - w) c + w c_closed``.

        Parameters
        ----------
        params : mapping of str to ndarray, shape (n_frames, n_c)
            Per node, the predicted appearance parameters.
        weights : array_like, shape (n_frames,)
            From :meth:`weights` or :class:`StreamingSilence`, in [0, 1].

        Returns
        -------
        dict of str to ndarray, shape (n_frames, n_c)
            New arrays, same nodes and order as ``params``.
        """
        w = np.asarray(weights, dtype=np.float64)
        if w.ndim != 1 or not np.isfinite(w).all() or (w.size and (w.min() < 0 or w.max() > 1)):
            raise ValueError(f"silence weights must be (n_frames,) values in [0, 1], got shape {w.shape}")
        out = {}
        for node, c in params.items():
            c = np.asarray(c)
            if node not in self.closed:
                raise ValueError(f"the silence model has no closed mouth for node {node!r} "
                                 f"(it has {', '.join(self.closed) or 'none'})")
            closed = self.closed[node]
            if c.ndim != 2 or c.shape != (w.size, closed.size):
                raise ValueError(f"node {node!r}: parameters must be ({w.size}, {closed.size}), got shape {c.shape}")
            out[node] = (1.0 - w)[:, None] * c + w[:, None] * closed
        return out

    # -- storage -----------------------------------------------------------------------------------

    def to_arrays(self, prefix: str) -> dict[str, np.ndarray]:
        """Every field as numeric arrays (no strings, no objects): ``{prefix}.threshold``, ...,
        ``{prefix}.closed.{node}``; the sources are stored as their index in
        ``THRESHOLD_SOURCES`` / ``CLOSED_SOURCES``."""
        out = {
            f"{prefix}.threshold": np.array(self.threshold),
            f"{prefix}.hysteresis": np.array(self.hysteresis),
            f"{prefix}.min_frames": np.array(self.min_frames, dtype=np.int64),
            f"{prefix}.ramp": np.array(self.ramp, dtype=np.int64),
            f"{prefix}.closed_opening": np.array(self.closed_opening),
            f"{prefix}.train_level": np.array(self.train_level),
            f"{prefix}.threshold_source": np.array(THRESHOLD_SOURCES.index(self.threshold_source), dtype=np.int64),
            f"{prefix}.closed_source": np.array(CLOSED_SOURCES.index(self.closed_source), dtype=np.int64),
            f"{prefix}.n_closed": np.array(self.n_closed, dtype=np.int64),
            f"{prefix}.silent_share": np.array(self.silent_share),
        }
        for node, c in self.closed.items():
            out[f"{prefix}.closed.{node}"] = np.array(c)
        return out

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray], prefix: str) -> "SilenceModel":
        """Inverse of :meth:`to_arrays`.

        Raises
        ------
        ModelFileError
            An array is missing, not a numeric scalar where one is needed, or out of range.
        """
        values = {}
        for name in _ARRAY_FIELDS:
            key = f"{prefix}.{name}"
            if key not in arrays:
                raise ModelFileError(f"the model has no array {key}; it was written by another program "
                                     "or is damaged")
            a = np.asarray(arrays[key])
            if a.shape != () or a.dtype.kind not in "iuf":
                raise ModelFileError(f"array {key} must be a numeric scalar, got dtype {a.dtype} shape {a.shape}")
            values[name] = a.item()
        for name, choices in (("threshold_source", THRESHOLD_SOURCES), ("closed_source", CLOSED_SOURCES)):
            code = values[name]
            if not (isinstance(code, int) and 0 <= code < len(choices)):
                raise ModelFileError(f"array {prefix}.{name} must be a whole number in 0..{len(choices) - 1}, "
                                     f"got {code!r}")
            values[name] = choices[code]
        closed = {}
        head = f"{prefix}.closed."
        for key, a in arrays.items():
            if key.startswith(head):
                a = np.asarray(a)
                if a.dtype.kind not in "iuf":
                    raise ModelFileError(f"array {key} must be numeric, got dtype {a.dtype}")
                closed[key[len(head):]] = a
        try:
            return cls(closed=closed, **values)
        except ConfigError as exc:
            raise ModelFileError(f"invalid silence model in the model file ({exc})") from None

    def summary(self) -> dict:
        """JSON-ready settings and provenance (no arrays), for reports and manifests."""
        return {"threshold": self.threshold, "hysteresis": self.hysteresis, "min_frames": self.min_frames,
                "ramp": self.ramp, "closed_opening": self.closed_opening, "train_level": self.train_level,
                "threshold_source": self.threshold_source, "closed_source": self.closed_source,
                "n_closed": self.n_closed, "silent_share": self.silent_share, "nodes": list(self.closed)}


# ----------------------------------------------------------------------------- fitting


def fit_silence(energy, opening, params: Mapping[str, np.ndarray], *, segments=None,
                threshold: float | None = None, hysteresis: float = DEFAULT_HYSTERESIS,
                min_frames: int = DEFAULT_MIN_FRAMES, ramp: int = DEFAULT_RAMP) -> SilenceModel:
    """Learn the silence threshold and the speaker's closed mouth from the training frames.

    Parameters
    ----------
    energy : array_like, shape (T,)
        Log RMS of each training frame (:func:`~hierface_core.speech.mfcc.frame_log_energy`).
    opening : array_like, shape (T,)
        The speaker's mouth opening in each training frame (any units: only its order and the
        chosen frames' mean are used); NaN where the frame has no landmarks.
    params : mapping of str to ndarray, shape (T, n_c)
        Per node, the appearance parameters of each training frame (rows with NaN are skipped).
    segments : array_like, shape (T,), optional
        Segment label per frame: runs of contiguous frames; no silence crosses a change of label.
    threshold : float, optional
        Use this relative threshold instead of learning one (``threshold_source = "given"``).
    hysteresis, min_frames, ramp
        See :class:`SilenceModel`.

    Returns
    -------
    SilenceModel

    Raises
    ------
    ConfigError
        A setting out of range.
    TrainingError
        No training frame has both an opening and finite parameters.
    """
    e = _energy(energy)
    o = np.asarray(opening, dtype=np.float64)
    if o.shape != e.shape:
        raise ValueError(f"opening must have one value per frame ({e.size}), got shape {o.shape}")
    if e.size == 0:
        raise TrainingError("the silence model needs training frames, got none")
    rows = {}
    usable = np.isfinite(o)
    for node, c in params.items():
        c = np.asarray(c, dtype=np.float64)
        if c.ndim != 2 or c.shape[0] != e.size:
            raise ValueError(f"node {node!r}: parameters must be ({e.size}, n_c), got shape {c.shape}")
        rows[node] = c
        usable &= np.isfinite(c).all(axis=1)
    if not usable.any():
        raise TrainingError("no training frame has both a mouth opening and finite appearance parameters, "
                            "so the speaker's closed mouth cannot be learnt")
    # Validate the settings before learning anything.
    probe = SilenceModel(DEFAULT_THRESHOLD if threshold is None else threshold, hysteresis, min_frames, ramp)
    if threshold is None:
        rel = e - float(np.percentile(e, LEVEL_PERCENTILE))
        thr, source = learn_threshold(rel)
        probe = replace(probe, threshold=thr)
    else:
        source = "given"
    level = probe.speech_level(e)
    silent = np.zeros(e.size, dtype=bool)
    for a, b in probe.silences(e, segments=segments, level=level):
        silent[a:b] = True
    limit = float(np.percentile(o[usable], CLOSED_PERCENTILE))
    chosen = usable & silent & (o <= limit)
    closed_source = "silent"
    if chosen.sum() < MIN_CLOSED_FRAMES:
        chosen = usable & (o <= limit)
        closed_source = "most-closed"
    closed = {node: c[chosen].mean(axis=0) for node, c in rows.items()}
    return replace(probe, closed=closed, closed_opening=float(max(o[chosen].mean(), 0.0)), train_level=level,
                   threshold_source=source, closed_source=closed_source, n_closed=int(chosen.sum()),
                   silent_share=float(silent.mean()))


# ----------------------------------------------------------------------------- streaming


class StreamingSilence:
    """The silence weights live: frame energies in one at a time, weights out ``lag`` frames later.

    Frame ``t``'s weight is output once frame ``t + lag`` has been pushed (or at :meth:`flush`,
    the end of the speech). See the module docstring for what differs from
    :meth:`SilenceModel.weights`: a running speech level, an entry ramp that starts
    ``max(0, min_frames - 1 - lag)`` frames late, and an exit ramp cut to the ``lag`` frames known
    in advance. With a fixed ``level`` and ``lag >= max(min_frames - 1, ramp)`` the weights of a
    whole file pushed and flushed equal :meth:`SilenceModel.weights` of it with that level.

    Parameters
    ----------
    model : SilenceModel
    lag : int
        Look-ahead in frames, 0..``MAX_FRAMES_SETTING`` (live use: 0-2).
    level : float, optional
        A fixed speech level (absolute log RMS). By default the level is estimated as the
        stream goes: :meth:`SilenceModel.speech_level` over the last ``window`` frames once
        :attr:`WARMUP_FRAMES` have been pushed; before that, the training speaker's level
        ``model.train_level`` (or the 95th percentile of the frames so far, when higher).
    window : int
        Frames the running level looks back over (default 250 = 10 s of frames fed to it; the
        frames of confirmed silences are not fed to it).

    Notes
    -----
    :meth:`flush` ends the utterance: a silence still open is treated as reaching the end (no exit
    ramp). Call :meth:`reset` before pushing a new one.
    """

    #: Frames fed to the running level before it is trusted (1 s): before, the training level is
    #: its floor; after, confirmed silences hold the level.
    WARMUP_FRAMES = 25

    def __init__(self, model: SilenceModel, lag: int = 0, *, level: float | None = None, window: int = 250):
        if not isinstance(model, SilenceModel):
            raise ConfigError(f"StreamingSilence needs a SilenceModel, got {type(model).__name__}")
        self.model = model
        self.lag = check_whole("the silence look-ahead", lag, 0, MAX_FRAMES_SETTING, float_ok=True)
        self.window = check_whole("the speech-level window", window, 1, 1 << 20, float_ok=True)
        self.fixed_level = None if level is None else check_finite("the speech level", level)
        self.entry_delay = max(0, model.min_frames - 1 - self.lag)
        self.reset()

    def reset(self) -> None:
        """Forget the stream (a new utterance starts from the training level again)."""
        self._recent: deque[float] = deque(maxlen=self.window)
        self._n = 0                     # frames pushed
        self._added = 0                 # frames fed to the running level
        self._next = 0                  # next frame to output
        self._silent = False            # hysteresis state after the newest frame
        self._runs: list[list] = []     # [start, end or None] of runs not wholly output yet
        self.level = self.fixed_level if self.fixed_level is not None else self.model.train_level

    def _running_level(self) -> float:
        buf = np.fromiter(self._recent, dtype=np.float64, count=len(self._recent))
        if self._added < self.WARMUP_FRAMES:
            # Too few frames of its own yet: the training speaker's level, unless this one is louder.
            return max(self.model.train_level, float(np.percentile(buf, LEVEL_PERCENTILE)))
        return float(np.percentile(buf, LEVEL_PERCENTILE))

    def _take(self, x: float) -> None:
        m = self.model
        if self.fixed_level is None:
            # Inside a confirmed silence the level is held (not fed the noise), once it is found.
            # Also in the first second: a stream that starts in silence (a microphone opened before anyone
            # speaks) keeps the training speaker's level instead of taking its own noise for speech.
            held = (self._silent and self._n - self._runs[-1][0] >= m.min_frames
                    and x - self.level <= m.threshold + m.hysteresis)
            if not held:
                self._recent.append(x)
                self._added += 1
                self.level = self._running_level()
        rel = x - self.level
        t = self._n
        if self._silent:
            if rel > m.threshold + m.hysteresis:
                self._silent = False
                self._runs[-1][1] = t
        elif rel < m.threshold:
            self._silent = True
            self._runs.append([t, None])
        self._n += 1

    def _weight(self, t: int) -> float:
        m = self.model
        for a, b in self._runs:
            if a <= t and (b is None or t < b):
                break
        else:
            return 0.0
        known = b if b is not None else self._n          # frames of the run known so far end here
        if known - a < m.min_frames:
            return 0.0
        start = a + self.entry_delay
        if t < start:
            return 0.0
        up = 1.0 if (a == 0 and self.entry_delay == 0) else float(raised_cosine(t - start, m.ramp))
        down = 1.0 if b is None else float(raised_cosine(b - 1 - t, m.ramp))
        return min(up, down)

    def _emit(self, upto: int) -> np.ndarray:
        out = np.array([self._weight(t) for t in range(self._next, upto)], dtype=np.float64)
        self._next = max(self._next, upto)
        self._runs = [r for r in self._runs if r[1] is None or r[1] > self._next]
        return out

    def push(self, energy) -> np.ndarray:
        """Push the log energies of the next frames, shape (n,) or a scalar.

        Returns
        -------
        ndarray of float64, shape (m,)
            The weights of the frames whose look-ahead is now complete (``m`` may be 0).
        """
        e = _energy(np.atleast_1d(np.asarray(energy, dtype=np.float64)).ravel())
        for x in e.tolist():
            self._take(x)
        return self._emit(self._n - self.lag)

    def flush(self) -> np.ndarray:
        """The weights of the frames still waiting for their look-ahead (the end of the speech)."""
        return self._emit(self._n)
