"""Speaker normalisation of speech features: the one place its choice is applied.

A model records how a recording's speech is brought to the training speaker's (``speaker_norm``, one setting,
:data:`SPEAKER_NORMS`):

- ``"off"``: the MFCCs as they are (the paper);
- ``"on"``: a new recording's cepstral mean replaced by the training speaker's (:func:`map_to_mean`; live, the
  running mean of :class:`RunningMeanMap`);
- ``"auto"``: that mapping when the recording's speech distance says it is another speaker
  (:data:`AUTO_DISTANCE_RATIO`);
- ``"cmvn"``: every utterance, the training speech too, to mean 0 and s.d. 1 per coefficient (per-utterance
  cepstral mean and variance normalisation), which removes a constant offset between speakers or recording
  channels (the paper's section 7 names new speakers' offset speech as a weakness). Live, the mean and variance
  are running estimates (:class:`RunningCmvn`). It changes what the model is trained on, so it is chosen at
  training and a synthesis cannot take it up or drop it.

Training, ``hierface synth``, the evaluation and the streaming synthesizer all call :func:`normalise` /
:class:`RunningCmvn` and the mappings here, so the choice is made in one place.
"""

from __future__ import annotations

import numpy as np

#: The values of the one speaker-normalisation setting (``--speaker-norm``).
SPEAKER_NORMS = ("off", "on", "auto", "cmvn")
#: Those a synthesis may choose on a model trained with another of them: the mappings of a recording onto the
#: training speaker, which leave the training as it was.
SPEAKER_MAPPINGS = ("off", "on", "auto")


def cmvn(features: np.ndarray, *, eps: float = 1e-8) -> np.ndarray:
    """Per-utterance cepstral mean and variance normalisation.

    Parameters
    ----------
    features : ndarray, shape (n_frames, n_features)

    Returns
    -------
    ndarray, shape (n_frames, n_features), same float dtype
        Each column with zero mean and unit standard deviation over the utterance; a
        constant column becomes zeros.
    """
    f = np.asarray(features)
    if f.ndim != 2:
        raise ValueError(f"features must be (n_frames, n_features), got shape {f.shape}")
    dtype = f.dtype if np.issubdtype(f.dtype, np.floating) else np.float64
    if f.shape[0] == 0:
        return f.astype(dtype, copy=True)
    f64 = f.astype(np.float64)
    mean = f64.mean(axis=0)
    std = f64.std(axis=0)
    return ((f64 - mean) / np.maximum(std, eps)).astype(dtype)


def normalise(features: np.ndarray, speaker_norm: str) -> np.ndarray:
    """Features ``(n_frames, n_features)`` as a model with ``speaker_norm`` is trained on them (float64; one
    utterance): per-utterance CMVN for ``"cmvn"``, as they are for the others (which map at synthesis)."""
    if speaker_norm not in SPEAKER_NORMS:
        raise ValueError(f"speaker_norm must be one of {', '.join(SPEAKER_NORMS)}, got {speaker_norm!r}")
    f = np.asarray(features, dtype=np.float64)
    return cmvn(f) if speaker_norm == "cmvn" else f


class RunningCmvn:
    """Causal cepstral mean and variance normalisation, one frame at a time (Welford).

    Frame ``t`` is normalised by the mean and s.d. of frames ``0..t``; the first frame is
    only centred (it becomes zeros). With any ``speaker_norm`` but ``"cmvn"`` frames pass unchanged.
    """

    def __init__(self, speaker_norm: str = "cmvn", *, min_std: float = 1e-6):
        if speaker_norm not in SPEAKER_NORMS:
            raise ValueError(f"speaker_norm must be one of {', '.join(SPEAKER_NORMS)}, got {speaker_norm!r}")
        self.active = speaker_norm == "cmvn"
        self.min_std = float(min_std)
        self.reset()

    def reset(self) -> None:
        self._n = 0
        self._mean: np.ndarray | None = None
        self._m2: np.ndarray | None = None

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        """The normalised frame ``(n_features,)`` float64."""
        a = np.asarray(frame, dtype=np.float64).ravel()
        if not self.active:
            return a
        self._n += 1
        if self._mean is None:
            self._mean = a.copy()
            self._m2 = np.zeros_like(a)
        else:
            delta = a - self._mean
            self._mean += delta / self._n
            self._m2 += delta * (a - self._mean)
        if self._n < 2:
            return a - self._mean
        std = np.sqrt(self._m2 / (self._n - 1))
        return (a - self._mean) / np.maximum(std, self.min_std)


# ----------------------------------------------------------------------------- a new speaker onto the trained one

#: ``auto`` maps when the recording's speech distance to the training speaker exceeds this many times the
#: training speaker's own (the distance of each blocked fifth of the training speech to the rest). On the shared
#: clip the held-out fifths of the same speaker were 0.95-1.06 times it; every other speaker's recording measured
#: (GRID, codec2, alsa, asterisk) 1.8-3.3 times: 1.4 sits between them (docs/adr/0013).
AUTO_DISTANCE_RATIO = 1.4
#: Frames of the training mean a live running mean starts from (it then follows the speaker).
RUNNING_PRIOR_FRAMES = 25


def map_to_mean(features: np.ndarray, train_mean: np.ndarray) -> np.ndarray:
    """Per-utterance cepstral mean mapping: the utterance's own mean replaced by the training speaker's.

    Parameters
    ----------
    features : ndarray, shape (T, d)
    train_mean : ndarray, shape (d,)

    Returns
    -------
    ndarray, shape (T, d)
        ``features - mean(features) + train_mean`` (a channel or a vocal tract's constant offset in the
        cepstrum removed, the training speaker's put in its place).
    """
    f = np.asarray(features, dtype=np.float64)
    if len(f) == 0:
        return f.copy()
    return f - f.mean(0) + np.asarray(train_mean, dtype=np.float64)


class RunningMeanMap:
    """:func:`map_to_mean` for a stream: the mean so far (starting from the training mean, weighted as
    :data:`RUNNING_PRIOR_FRAMES` frames) replaced by the training mean."""

    def __init__(self, train_mean: np.ndarray, prior_frames: int = RUNNING_PRIOR_FRAMES):
        self.train_mean = np.asarray(train_mean, dtype=np.float64)
        self.prior = float(prior_frames)
        self.reset()

    def reset(self) -> None:
        self._sum = self.train_mean * self.prior
        self._n = self.prior

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        f = np.asarray(frame, dtype=np.float64)
        self._sum = self._sum + f
        self._n += 1.0
        return f - self._sum / self._n + self.train_mean
