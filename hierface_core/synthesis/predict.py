"""Frame-by-frame synthesis of appearance parameters from speech (paper section 4.4).

For every node: the speech parameter of each frame picks a cluster (eq 8), which
estimates the node's appearance parameter (eqs 9-11, clamped); a short window over
frames then smooths the parameters ("local smoothing of the constructed shape and
texture vectors", NOTES.md 9: smoothing ``c`` is smoothing both, they are linear in it).

One path does it all, :class:`FramePipeline`: features in, parameters out, frame by frame, with
``lag`` frames of look-ahead for the smoothing window. :func:`synthesize` (``hierface synth``,
playback) pushes a whole utterance with the centred window; the live microphone
(:class:`~hierface_core.synthesis.live.LiveAnimator`) pushes frames as they are analysed into
:meth:`FramePipeline.live`, with a causal or short-lag window and running speaker normalisation.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from hierface_core.files.audio import Audio
from hierface_core.speech.context import FrameSmoother
from hierface_core.speech.normalisation import RunningCmvn, normalise
from hierface_core.speech_appearance.model import HierfaceModel


@dataclass(frozen=True)
class SynthesisResult:
    """Synthesized parameters of an utterance.

    Attributes
    ----------
    params : dict of str to ndarray, shape (T, n_c)
        Smoothed appearance parameters per node.
    raw_params : dict of str to ndarray, shape (T, n_c)
        Before smoothing.
    clusters : dict of str to ndarray, shape (T,)
        Chosen cluster per frame and node.
    speech : ndarray, shape (T, n_s)
    """

    params: dict
    raw_params: dict
    clusters: dict
    speech: np.ndarray
    mapping: "SpeakerMapping | None" = None

    @property
    def n_frames(self) -> int:
        return int(len(self.speech))

    def retimed(self, fps: float, to_fps: float, n_frames: int) -> "SynthesisResult":
        """These frames (at ``fps`` frames/s) as ``n_frames`` at ``to_fps`` (``synth --fps``; the count of the
        audio's whole frames at that rate): each the frames at its time ``(j + 0.5) / to_fps``, the appearance
        parameters linearly interpolated between the two nearest, the cluster and speech parameters of the
        nearest."""
        T = self.n_frames
        if T == 0 or fps == to_fps:
            return self
        n = max(1, int(n_frames))
        x = np.clip((np.arange(n) + 0.5) * (fps / to_fps) - 0.5, 0.0, T - 1.0)
        lo = np.floor(x).astype(np.int64)
        hi = np.minimum(lo + 1, T - 1)
        w = (x - lo)[:, None]
        near = np.rint(x).astype(np.int64)

        def blend(p: np.ndarray) -> np.ndarray:
            return ((1.0 - w) * p[lo] + w * p[hi]).astype(p.dtype, copy=False)

        return SynthesisResult({k: blend(v) for k, v in self.params.items()},
                               {k: blend(v) for k, v in self.raw_params.items()},
                               {k: v[near] for k, v in self.clusters.items()}, self.speech[near], self.mapping)


@dataclass(frozen=True)
class SpeakerMapping:
    """Whether a recording's speech was mapped onto the training speaker's (``--speaker-norm``), and why.

    Attributes
    ----------
    mode : str
        "off", "on" or "auto".
    used : bool
    distance : float or None
        The recording's speech distance to the training speaker (``auto`` only).
    threshold : float or None
        Above it ``auto`` maps (:data:`~hierface_core.speech.normalisation.AUTO_DISTANCE_RATIO` times the
        training speaker's own distance).
    """

    mode: str
    used: bool
    distance: float | None = None
    threshold: float | None = None


def chosen_speaker_norm(model: HierfaceModel, override: str | None) -> str:
    """The speaker normalisation a synthesis of ``model`` uses: the model's, or ``override``.

    Raises
    ------
    ConfigError
        ``override`` takes up or drops ``"cmvn"``, which is the training's own (its speech was normalised so).
    """
    from hierface_core.errors import ConfigError
    from hierface_core.speech_appearance.config import OVERRIDES

    if override is None:
        return model.speaker_norm
    override = OVERRIDES["speaker_norm"].check(override)
    if (override == "cmvn") != (model.speaker_norm == "cmvn"):
        raise ConfigError(f"--speaker-norm {override}: the model was trained with --speaker-norm "
                          f"{model.speaker_norm}, and cmvn normalises the training speech itself; a synthesis may "
                          "choose off, on or auto on a model trained without it, nothing else on one trained with "
                          "it")
    return override


def map_speaker(model: HierfaceModel, features: np.ndarray, mode: str | None = None
                ) -> tuple[np.ndarray, SpeakerMapping]:
    """A recording's raw MFCCs ``(T, n_features)`` with its cepstral mean replaced by the training speaker's,
    when ``mode`` (default the model's ``speaker_norm``) asks for it.

    Raises
    ------
    ConfigError
        The model predates the training data the mapping needs.
    """
    from hierface_core.errors import ConfigError
    from hierface_core.speech.distance import speech_distance
    from hierface_core.speech.normalisation import AUTO_DISTANCE_RATIO, map_to_mean

    mode = chosen_speaker_norm(model, mode)
    f = np.asarray(features, dtype=np.float64)
    if mode in ("off", "cmvn") or len(f) == 0:
        return f, SpeakerMapping(mode, False)
    if model.train_mfcc is None:
        raise ConfigError("this model was written before hierface stored its training MFCCs; train it again to "
                          "map a new speaker onto it (or give --speaker-norm off)")
    train_mean = np.asarray(model.train_mfcc, dtype=np.float64).mean(0)
    if mode == "on":
        return map_to_mean(f, train_mean), SpeakerMapping(mode, True)
    own = ((model.info or {}).get("speech") or {}).get("self_distance")
    if model.train_speech is None or own is None or len(f) < 2:
        return f, SpeakerMapping(mode, False)
    s = model.speech_pca.project(normalise(f, model.speaker_norm))
    d = float(speech_distance(np.asarray(model.train_speech, dtype=np.float64), s))
    threshold = AUTO_DISTANCE_RATIO * float(own)
    used = d > threshold
    return (map_to_mean(f, train_mean) if used else f), SpeakerMapping(mode, used, d, threshold)


def speech_features(model: HierfaceModel, audio: Audio, n_frames: int | None = None) -> np.ndarray:
    """MFCCs ``(T, n_mfcc)`` of ``audio`` as the model was trained on them."""
    return normalise(model.mfcc.features(audio, n_frames=n_frames), model.speaker_norm)


class _Pending(NamedTuple):
    """A frame predicted and waiting for the smoothing's look-ahead."""

    raw: dict           # node -> appearance parameters (n_c,) before smoothing
    clusters: dict      # node -> the cluster chosen
    speech: np.ndarray  # its speech parameters (n_s,)


class _Undecided(NamedTuple):
    """A frame whose cluster Viterbi has not decided yet."""

    speech: np.ndarray  # (n_s,)
    rest: float         # its silence weight
    window: np.ndarray  # its speech window (context frames either side)


class FramePipeline:
    """Speech features in, smoothed appearance parameters out, frame by frame.

    The one path from speech to appearance: ``hierface synth`` and playback push a whole file's
    features (centred smoothing, ``lag`` = half the window), the live microphone pushes each frame
    as it is analysed (``lag`` 0 to 2). Per frame and node, with the paper's method: the speech
    parameter (eq 5) picks a cluster (eq 8), which estimates the appearance parameter (eqs 9-11,
    clamped). With the kernel method: the speech parameters of frames ``t - k .. t + k``
    (:class:`~hierface_core.speech.context.ContextWindow`) give the node's appearance parameters
    (:class:`~hierface_core.speech_appearance.kernel.KernelModel`), and the cluster of eq 8 is still
    reported for each frame. The estimates are then smoothed over frames (:class:`FrameSmoother`).

    Parameters
    ----------
    model : HierfaceModel
    smoothing : int, optional
        Window width in frames (default the model's).
    lag : int, optional
        Look-ahead in frames (default: all the context the method needs, then half the smoothing
        window: a file). Live, the look-ahead goes first to the kernel's context window, the rest to
        the smoothing window; the context frames not heard yet are the newest one repeated.
    projection, choice : str, optional
        Override the model's cluster options.
    method : str, optional
        Override the model's method ("paper" on a model trained with the kernel method uses its clusters).
    temporal : str, optional
        Override the model's temporal model of the cluster choice: "none" (eq 8 frame by frame) or "viterbi"
        (:mod:`~hierface_core.speech_appearance.temporal`: the whole file decoded at once; live, up to 2 frames
        of the look-ahead go to the decoding's lag, after the context window's).
    running_normalisation : bool
        Normalise each frame with running statistics (live: the utterance is not known yet).
        False: the caller passes features already normalised as the model was trained
        (:func:`speech_features`).
    """

    def __init__(self, model: HierfaceModel, *, smoothing: int | None = None, lag: int | None = None,
                 projection: str | None = None, choice: str | None = None, method: str | None = None,
                 running_normalisation: bool = False, speaker_norm: str | None = None, temporal: str | None = None):
        from hierface_core.errors import ConfigError
        from hierface_core.speech.context import ContextWindow
        from hierface_core.speech_appearance.config import OVERRIDES
        from hierface_core.speech_appearance.temporal import MAX_LAG, LagViterbi, node_hmm

        self.model = model
        self.method = model.method if method is None else OVERRIDES["method"].check(method)
        if self.method == "kernel" and any(n.kernel is None for n in model.nodes.values()):
            raise ConfigError("this model was trained with the paper's method alone; train it with --method kernel "
                              "to synthesize with the kernel method")
        width = model.smoothing if smoothing is None else smoothing
        self.clusters = {name: n.clusters.with_options(projection=projection, choice=choice)
                         for name, n in model.nodes.items()}
        self.context = max(n.kernel.context for n in model.nodes.values()) if self.method == "kernel" else 0
        self.temporal = model.temporal if temporal is None else OVERRIDES["temporal"].check(temporal)
        viterbi = self.temporal == "viterbi"
        if lag is None:   # a file: the whole context, Viterbi over the whole utterance, the centred window
            look, vlag, smooth_lag = self.context, None, None
        else:             # live: the look-ahead to the context window first, then to Viterbi, then smoothing
            look = min(self.context, int(lag))
            vlag = min(MAX_LAG, int(lag) - look) if viterbi else 0
            smooth_lag = int(lag) - look - vlag
        self.window = ContextWindow(self.context, look)
        self.smoothers = {name: FrameSmoother(width, smooth_lag) for name in model.nodes}
        # The HMM of each node's clusters (its training sequence's transitions), decoded with Viterbi.
        self._decoders = ({name: LagViterbi(node_hmm(n.clusters, n.train_params, model.train_frames), vlag)
                           for name, n in model.nodes.items()} if viterbi else None)
        self._undecided: deque[_Undecided] = deque()   # frames whose cluster Viterbi has not decided
        self.lag = look + (vlag or 0) + next(iter(self.smoothers.values())).lag
        self._normalise = RunningCmvn(model.speaker_norm if running_normalisation else "off")
        # Live, "on" and "auto" map with the running mean (a microphone is rarely the training recording;
        # a file is mapped whole by map_speaker before it is pushed).
        norm = chosen_speaker_norm(model, speaker_norm)
        self._map = None
        if running_normalisation and norm in ("on", "auto") and model.train_mfcc is not None:
            from hierface_core.speech.normalisation import RunningMeanMap

            self._map = RunningMeanMap(np.asarray(model.train_mfcc, dtype=np.float64).mean(0))
        self._speech: deque = deque()    # speech parameters waiting for their context window
        self._rest: deque = deque()      # and their silence weights (0: speech, 1: at rest on the closed mouth)
        silence = model.silence
        self._closed = None if silence is None else {k: np.asarray(silence.closed[k], np.float64) for k in model.nodes}
        self._pending: deque[_Pending] = deque()       # frames predicted, waiting for the smoothing's look-ahead

    @classmethod
    def live(cls, model: HierfaceModel, *, lag: int = 0, **overrides) -> "FramePipeline":
        """The pipeline of the live microphone: running speaker normalisation, and ``lag`` frames of look-ahead
        (0, the default, is causal: the newer half of the binomial window of the model's smoothing width, each
        frame out as soon as its features are in; 1 or 2 wait that many frames for a smoother window).
        ``overrides``: the model's synthesis settings (smoothing, projection, choice, method, speaker_norm,
        temporal)."""
        return cls(model, lag=lag, running_normalisation=True, **overrides)

    def reset(self) -> None:
        for sm in self.smoothers.values():
            sm.reset()
        self.window.reset()
        self._normalise.reset()
        if self._map is not None:
            self._map.reset()
        self._speech.clear()
        self._rest.clear()
        self._pending.clear()
        self._undecided.clear()
        for dec in (self._decoders or {}).values():
            dec.reset()

    def _collect(self, smoothed: dict) -> SynthesisResult:
        n = len(next(iter(smoothed.values())))
        done = [self._pending.popleft() for _ in range(n)]
        names = list(self.model.nodes)
        n_s = self.model.speech_pca.n_components
        n_c = {k: self.model.nodes[k].appearance.n_params for k in names}
        return SynthesisResult(
            {k: np.array(smoothed[k]).reshape(n, n_c[k]) for k in names},
            {k: np.array([d.raw[k] for d in done]).reshape(n, n_c[k]) for k in names},
            {k: np.array([d.clusters[k] for d in done], dtype=np.int64) for k in names},
            np.array([d.speech for d in done]).reshape(n, n_s))

    def _predict(self, s: np.ndarray, windows: np.ndarray, clusters: dict | None = None) -> dict:
        """Per node, ``(c (m, n_c), clusters (m,))`` of ``m`` frames: speech parameters and their windows, and the
        clusters Viterbi chose (None: eq 8's)."""
        if self.method == "paper":
            return {name: cm.predict(s, None if clusters is None else clusters[name])
                    for name, cm in self.clusters.items()}
        n_s, K = s.shape[1], self.context
        out = {}
        for name, node in self.model.nodes.items():
            k = node.kernel.context
            w = windows[:, (K - k) * n_s: (K + k + 1) * n_s]      # the node's own context, centred
            out[name] = (node.kernel.predict(w), self.clusters[name].choose(s) if clusters is None
                         else np.asarray(clusters[name]))
        return out

    def _advance(self, windows: np.ndarray, out: dict) -> None:
        """Predict the frames whose windows are complete (and, with Viterbi, whose clusters are decided) and push
        them through the smoothers into ``out``."""
        m = len(windows)
        if m == 0:
            return
        s = np.array([self._speech.popleft() for _ in range(m)])
        rest = np.array([self._rest.popleft() for _ in range(m)])
        if self._decoders is None:
            self._emit(s, rest, windows, None, out)
            return
        self._undecided.extend(_Undecided(*row) for row in zip(s, rest, windows))
        self._decided({name: dec.push(-0.5 * self.clusters[name].distances(s))
                       for name, dec in self._decoders.items()}, out)

    def _decided(self, clusters: dict, out: dict) -> None:
        """Emit the oldest undecided frames, as many as Viterbi decided, with the clusters it chose."""
        d = len(next(iter(clusters.values())))
        if d == 0:
            return
        rows = [self._undecided.popleft() for _ in range(d)]
        self._emit(np.array([r.speech for r in rows]), np.array([r.rest for r in rows]),
                   np.array([r.window for r in rows]), clusters, out)

    def _emit(self, s: np.ndarray, rest: np.ndarray, windows: np.ndarray, clusters: dict | None, out: dict) -> None:
        m = len(s)
        predicted = self._predict(s, windows, clusters)
        if self._closed is not None and rest.any():
            w = rest[:, None]
            predicted = {k: ((1 - w) * c + w * self._closed[k], ch) for k, (c, ch) in predicted.items()}
        for t in range(m):
            self._pending.append(_Pending({k: predicted[k][0][t] for k in out},
                                          {k: int(predicted[k][1][t]) for k in out}, s[t]))
            for name in out:
                y = self.smoothers[name].push(predicted[name][0][t])
                if y is not None:
                    out[name].append(y)

    def push(self, features: np.ndarray, rest: np.ndarray | None = None) -> SynthesisResult:
        """Push MFCC frames ``(B, n_features)``; returns the frames now complete (maybe none).

        ``rest`` ``(B,)`` in [0, 1]: how far each frame rests on the speaker's closed mouth (the model's
        :class:`~hierface_core.speech.silence.SilenceModel` weights; ignored by a model without one).
        """
        f = np.atleast_2d(np.asarray(features, dtype=np.float64))
        self._rest.extend(np.zeros(len(f)) if rest is None else np.clip(np.asarray(rest, np.float64), 0, 1))
        if self._map is not None and len(f):
            f = np.stack([self._map(row) for row in f])
        if self._normalise.active:
            f = np.stack([self._normalise(row) for row in f]) if len(f) else f
        s = self.model.speech_pca.project(f)
        self._speech.extend(s)
        out = {name: [] for name in self.model.nodes}
        self._advance(self.window.push(s) if len(s) else np.zeros((0, 0)), out)
        return self._collect(out)

    def flush(self) -> SynthesisResult:
        """The last frames, without look-ahead (the end of the speech)."""
        out = {name: [] for name in self.model.nodes}
        self._advance(self.window.flush(), out)
        if self._decoders is not None:
            self._decided({name: dec.flush() for name, dec in self._decoders.items()}, out)
        for name, sm in self.smoothers.items():
            out[name].extend(sm.flush())
        return self._collect(out)


def _concatenate(parts: list[SynthesisResult]) -> SynthesisResult:
    names = parts[0].params.keys()
    return SynthesisResult({k: np.concatenate([p.params[k] for p in parts]) for k in names},
                           {k: np.concatenate([p.raw_params[k] for p in parts]) for k in names},
                           {k: np.concatenate([p.clusters[k] for p in parts]) for k in names},
                           np.concatenate([p.speech for p in parts]))


def synthesize(model: HierfaceModel, features: np.ndarray, *, smoothing: int | None = None,
               projection: str | None = None, choice: str | None = None, method: str | None = None,
               rest: np.ndarray | None = None, temporal: str | None = None) -> SynthesisResult:
    """Appearance parameters of every node from MFCC features ``(T, n_features)`` (normalised as the model was
    trained, :func:`speech_features`): the :class:`FramePipeline` with the centred window. ``rest`` ``(T,)``:
    the silence weights (:meth:`FramePipeline.push`)."""
    pipe = FramePipeline(model, smoothing=smoothing, projection=projection, choice=choice, method=method,
                         temporal=temporal)
    return _concatenate([pipe.push(features, rest), pipe.flush()])


