"""Frame-by-frame synthesis of appearance parameters from speech (paper section 4.4).

For every node: the speech parameter of each frame picks a cluster (eq 8), which
estimates the node's appearance parameter (eqs 9-11, clamped); a short window over
frames then smooths the parameters ("local smoothing of the constructed shape and
texture vectors", NOTES.md 9: smoothing ``c`` is smoothing both, they are linear in it).

:func:`synthesize` works on a whole utterance (centred window); :class:`StreamingSynthesizer`
is the same computation one frame in, one frame out, with a causal window (the live
microphone is built on it).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from hierface_core.files.audio import Audio
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.speech.normalisation import RunningCmvn, normalise


def smoothing_weights(width: int) -> np.ndarray:
    """Binomial window of ``width`` frames (odd; 1 means no smoothing), summing to 1."""
    width = max(1, int(width))
    if width % 2 == 0:
        width += 1
    w = np.array([1.0])
    for _ in range(width - 1):
        w = np.convolve(w, [0.5, 0.5])
    return w / w.sum()


def smooth(x: np.ndarray, width: int) -> np.ndarray:
    """Centred smoothing of ``(T, n)`` along time; edges renormalised (no shrink to zero)."""
    w = smoothing_weights(width)
    if len(w) == 1 or len(x) < 2:
        return np.array(x, dtype=np.float64, copy=True)
    h = len(w) // 2
    x = np.asarray(x, dtype=np.float64)
    ones = np.ones(len(x))
    num = np.stack([np.convolve(x[:, j], w, mode="full")[h:h + len(x)] for j in range(x.shape[1])], axis=1)
    den = np.convolve(ones, w, mode="full")[h:h + len(x)]
    return num / den[:, None]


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

    @property
    def n_frames(self) -> int:
        return int(len(self.speech))


def speech_features(model: HierfaceModel, audio: Audio, n_frames: int | None = None) -> np.ndarray:
    """MFCCs ``(T, n_mfcc)`` of ``audio`` as the model was trained on them."""
    return normalise(model.mfcc.features(audio, n_frames=n_frames), model.speaker_normalisation)


def synthesize(model: HierfaceModel, features: np.ndarray, *, smoothing: int | None = None,
               projection: str | None = None, choice: str | None = None) -> SynthesisResult:
    """Appearance parameters of every node from MFCC features ``(T, n_mfcc)``."""
    s = model.speech_pca.project(np.asarray(features, dtype=np.float64))
    width = model.smoothing if smoothing is None else smoothing
    params, raw, clusters = {}, {}, {}
    for name, node in model.nodes.items():
        cm = node.clusters.with_options(projection=projection, choice=choice)
        c, k = cm.predict(s)
        raw[name], clusters[name] = c, k
        params[name] = smooth(c, width)
    return SynthesisResult(params, raw, clusters, s)


@dataclass(frozen=True)
class FrameParams:
    """Synthesized parameters of one frame: node -> ``(n_c,)``, and the chosen clusters."""

    params: dict
    clusters: dict


class StreamingSynthesizer:
    """One frame of features in, one frame of parameters out (causal smoothing).

    The causal window is the newer half of the binomial window of the model's smoothing
    width (so a width of 5 weighs the current and two previous frames 6:4:1).
    With ``speaker_normalisation="cmvn"`` the mean and variance are running estimates.
    """

    def __init__(self, model: HierfaceModel, *, smoothing: int | None = None, projection: str | None = None,
                 choice: str | None = None):
        self.model = model
        width = model.smoothing if smoothing is None else smoothing
        w = smoothing_weights(width)
        half = w[len(w) // 2:][::-1]  # current frame first
        self.weights = half / half.sum()
        self.history = {name: deque(maxlen=len(self.weights)) for name in model.nodes}
        self.clusters = {name: n.clusters.with_options(projection=projection, choice=choice)
                         for name, n in model.nodes.items()}
        self._normalise = RunningCmvn(model.speaker_normalisation)

    def reset(self) -> None:
        for h in self.history.values():
            h.clear()
        self._normalise.reset()

    def push(self, feature: np.ndarray) -> FrameParams:
        """Parameters of the frame whose MFCC vector is ``feature`` (n_mfcc,)."""
        a = self._normalise(feature)
        s = self.model.speech_pca.project(a)[None]
        params, clusters = {}, {}
        for name in self.model.nodes:
            c, k = self.clusters[name].predict(s)
            h = self.history[name]
            h.appendleft(c[0])
            w = self.weights[:len(h)]
            params[name] = (np.stack(list(h)) * (w / w.sum())[:, None]).sum(0)
            clusters[name] = int(k[0])
        return FrameParams(params, clusters)
