"""Looking inside a trained model's speech: the paper's Fig 11 (two speakers in the speech space).

The training speaker's speech parameters (eq 5, stored with the model) and another recording's,
projected through the same speech PCA after the model's own speaker normalisation, with the
speech distance of METRICS.md between their Gaussians.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hierface_core.errors import ModelFileError
from hierface_core.evaluation.metrics import speech_distance
from hierface_core.files.audio import Audio
from hierface_core.synthesis.predict import speech_features


def speech_parameters(model, audio: Audio) -> np.ndarray:
    """Speech parameters ``(T, n_s)`` of ``audio`` in ``model``'s speech space (one per video frame)."""
    return model.speech_pca.project(speech_features(model, audio))


def training_speech(model) -> np.ndarray:
    """The training frames' speech parameters ``(n_train, n_s)``.

    Raises
    ------
    ModelFileError
        The model was written before hierface stored them (retrain it to see them).
    """
    if model.train_speech is None:
        raise ModelFileError("this model was written before hierface stored its training speech; "
                             "train it again to compare speakers")
    return np.asarray(model.train_speech, dtype=np.float64)


@dataclass(frozen=True)
class SpeechComparison:
    """Two speakers in one model's speech space.

    Attributes
    ----------
    training : ndarray, shape (n_train, n_s)
    other : ndarray, shape (T, n_s)
    distance : float
        METRICS.md's speech distance (Frechet distance of the two Gaussians); 0 for the same
        distribution.
    """

    training: np.ndarray
    other: np.ndarray
    distance: float


def compare_speech(model, audio: Audio) -> SpeechComparison:
    """The training speaker's speech against ``audio``'s in ``model``'s speech space (Fig 11)."""
    train = training_speech(model)
    other = speech_parameters(model, audio)
    if len(other) < 2:
        raise ValueError("the recording is shorter than two video frames")
    return SpeechComparison(train, other, float(speech_distance(train, other)))
