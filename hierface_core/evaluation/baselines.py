"""The baselines of METRICS.md, always computed in the same run as the model they judge.

Inputs are per-frame speech features, normally the 12 MFCCs c1-c12 of
:func:`hierface_core.speech.mfcc.mfcc` as an ``(n_frames, 12)`` array; this module takes
the arrays and never computes features itself. Shapes are ``(n_frames, 82, 2)``
float64 pixel coordinates; training frames whose shape is missing (NaN) are left out.

* :class:`MeanShapeBaseline`: the training mean shape on every frame.
* :class:`NearestFrameBaseline`: the reference shape of the training frame whose
  z-scored MFCC vector is Euclidean-nearest (optionally after per-utterance CMVN).
* :class:`RidgeBaseline`: ridge regression (lambda 10 on z-scored inputs) from the
  MFCCs of frames t-2..t+2 to the 164 shape coordinates.
* :func:`loudness_opening`: log RMS energy per frame as the predicted opening (r_open only).

Context windows never cross a segment boundary: pass ``segments`` (one label per
frame, e.g. :func:`segments_from_index` of a blocked fold's training indices) so that
the frames either side of a held-out block are not stacked together.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from hierface_core.errors import TrainingError
from hierface_core.files.landmarks import N_POINTS
from hierface_core.speech.context import _as_features as _features
from hierface_core.speech.context import _segments, segments_from_index, stack_context
from hierface_core.speech.context import runs as _runs
from hierface_core.speech.normalisation import cmvn as _cmvn

__all__ = [
    "MeanShapeBaseline",
    "NearestFrameBaseline",
    "RidgeBaseline",
    "loudness_opening",
    "cmvn",
    "segments_from_index",
    "stack_context",
]


# ----------------------------------------------------------------------------- helpers

def _shapes(x) -> np.ndarray:
    s = np.asarray(x, dtype=np.float64)
    if s.ndim != 3 or s.shape[1:] != (N_POINTS, 2):
        raise ValueError(f"shapes must be (n_frames, {N_POINTS}, 2), got array of shape {s.shape}")
    return s


def cmvn(features, segments=None) -> np.ndarray:
    """Per-utterance cepstral mean and variance normalisation.

    Parameters
    ----------
    features : array_like, shape (n, d)
    segments : array_like, shape (n,), optional
        Utterance label per frame (default: all one utterance). Each run is normalised
        to mean 0 and s.d. 1 per feature (a constant feature is only centred).

    Returns
    -------
    ndarray, shape (n, d)
    """
    f = _features(features)
    out = np.empty_like(f)
    for sl in _runs(_segments(segments, f.shape[0])):
        out[sl] = _cmvn(f[sl])
    return out


def _present(shapes: np.ndarray) -> np.ndarray:
    return np.isfinite(shapes).all(axis=(1, 2))


class _ZScore:
    """Training mean and s.d. of features; a constant feature gets s.d. 1."""

    def __init__(self, f: np.ndarray) -> None:
        self.mean = f.mean(0)
        sd = f.std(0)
        self.sd = np.where(sd > 0, sd, 1.0)

    def __call__(self, f: np.ndarray) -> np.ndarray:
        if f.shape[1] != self.mean.size:
            raise ValueError(f"the model was fitted on {self.mean.size} features per frame, got {f.shape[1]}")
        return (f - self.mean) / self.sd


# ----------------------------------------------------------------------------- baselines

class MeanShapeBaseline:
    """The training mean shape on every frame.

    Attributes
    ----------
    mean_shape_ : ndarray, shape (82, 2)
        Plain mean, in image coordinates, of the training frames that have landmarks.
    """

    def fit(self, train_shapes) -> "MeanShapeBaseline":
        """Fit on ``(n, 82, 2)`` training shapes; returns ``self``.

        Raises
        ------
        TrainingError
            If no training frame has landmarks.
        """
        s = _shapes(train_shapes)
        ok = _present(s)
        if not ok.any():
            raise TrainingError("no training frame has landmarks; the mean shape needs at least one")
        self.mean_shape_ = s[ok].mean(0)
        return self

    def predict(self, n_frames: int) -> np.ndarray:
        """``(n_frames, 82, 2)``: the mean shape repeated."""
        return np.repeat(self.mean_shape_[None], int(n_frames), axis=0)


class NearestFrameBaseline:
    """Nearest training frame in z-scored MFCC space gives its reference shape.

    Parameters
    ----------
    cmvn : bool
        Apply per-utterance cepstral mean and variance normalisation (:func:`cmvn`) to
        the features before z-scoring: to the training features (one utterance per
        ``segments`` run at fit time, default all one) and to each ``predict`` input
        (one utterance per ``segments`` run, default all one). METRICS.md's anchor for
        other speakers, 0.18, is with it; -0.12 without.

    Attributes
    ----------
    train_features_ : ndarray, shape (n_train, d)
        Normalised, z-scored training features of the frames with landmarks.
    train_shapes_ : ndarray, shape (n_train, 82, 2)
    train_index_ : ndarray of int, shape (n_train,)
        Their rows in the arrays given to ``fit``.
    """

    def __init__(self, *, cmvn: bool = False) -> None:
        self.cmvn = cmvn

    def _prepare(self, features, segments) -> np.ndarray:
        f = _features(features)
        return cmvn(f, segments) if self.cmvn else f

    def fit(self, train_features, train_shapes, *, segments=None) -> "NearestFrameBaseline":
        """Fit on ``(n, d)`` features and ``(n, 82, 2)`` shapes of the same frames; returns ``self``."""
        f = self._prepare(train_features, segments)
        s = _shapes(train_shapes)
        if f.shape[0] != s.shape[0]:
            raise ValueError(f"{f.shape[0]} feature frames but {s.shape[0]} shapes; give the same frames")
        ok = _present(s)
        if not ok.any():
            raise TrainingError("no training frame has landmarks; the nearest-frame baseline needs some")
        self._z = _ZScore(f[ok])
        self.train_index_ = np.flatnonzero(ok)
        self.train_features_ = self._z(f[ok])
        self.train_shapes_ = s[ok]
        self._tree = cKDTree(self.train_features_)
        return self

    def predict_index(self, features, *, segments=None) -> np.ndarray:
        """``(n,)`` row (into the arrays given to ``fit``) of the nearest training frame."""
        z = self._z(self._prepare(features, segments))
        _, nearest = self._tree.query(z, k=1)
        return self.train_index_[np.asarray(nearest, dtype=np.int64)]

    def predict(self, features, *, segments=None) -> np.ndarray:
        """``(n, 82, 2)`` shapes for ``(n, d)`` features."""
        z = self._z(self._prepare(features, segments))
        _, nearest = self._tree.query(z, k=1)
        return self.train_shapes_[np.asarray(nearest, dtype=np.int64)].copy()


class RidgeBaseline:
    """Ridge regression from stacked, z-scored MFCCs of frames t-context..t+context to the shape.

    Features are z-scored per coefficient with the training mean and s.d., stacked with
    :func:`stack_context` (edge-padded within each segment), then the 164 shape
    coordinates are regressed on them in closed form,
    ``W = (Xc^T Xc + lam I)^-1 Xc^T Yc`` with ``Xc``, ``Yc`` centred by their training
    means (an unpenalised intercept).

    Parameters
    ----------
    lam : float
        Ridge penalty (METRICS.md: 10).
    context : int
        Frames either side (METRICS.md: 2, i.e. t-2..t+2).

    Attributes
    ----------
    coef_ : ndarray, shape ((2 * context + 1) * d, 164)
    intercept_ : ndarray, shape (164,)
    """

    def __init__(self, lam: float = 10.0, context: int = 2) -> None:
        if lam < 0:
            raise ValueError("the ridge penalty lam must be >= 0")
        if context < 0:
            raise ValueError("context must be >= 0 frames")
        self.lam = float(lam)
        self.context = int(context)

    def fit(self, train_features, train_shapes, *, segments=None) -> "RidgeBaseline":
        """Fit on ``(n, d)`` features and ``(n, 82, 2)`` shapes of the same frames; returns ``self``.

        ``segments`` (one label per frame) keeps context windows inside each contiguous
        run, e.g. ``segments_from_index(train_idx)`` for a blocked fold.
        """
        f = _features(train_features)
        s = _shapes(train_shapes)
        if f.shape[0] != s.shape[0]:
            raise ValueError(f"{f.shape[0]} feature frames but {s.shape[0]} shapes; give the same frames")
        self._z = _ZScore(f)
        x = stack_context(self._z(f), self.context, segments)
        ok = _present(s)
        if ok.sum() < 2:
            raise TrainingError("fewer than 2 training frames have landmarks; the ridge baseline needs more")
        x, y = x[ok], s[ok].reshape(int(ok.sum()), -1)
        x_mean, y_mean = x.mean(0), y.mean(0)
        xc, yc = x - x_mean, y - y_mean
        gram = xc.T @ xc + self.lam * np.eye(xc.shape[1])
        self.coef_ = np.linalg.solve(gram, xc.T @ yc) if self.lam > 0 else np.linalg.lstsq(xc, yc, rcond=None)[0]
        self.intercept_ = y_mean - x_mean @ self.coef_
        return self

    def predict(self, features, *, segments=None) -> np.ndarray:
        """``(n, 82, 2)`` shapes for ``(n, d)`` features (context edge-padded within ``segments``)."""
        f = _features(features)
        x = stack_context(self._z(f), self.context, segments)
        return (x @ self.coef_ + self.intercept_).reshape(f.shape[0], N_POINTS, 2)


def loudness_opening(log_energy) -> np.ndarray:
    """The loudness baseline for r_open: the log RMS energy itself is the predicted opening.

    Parameters
    ----------
    log_energy : array_like, shape (n,)
        E.g. :func:`hierface_core.speech.mfcc.frame_log_energy`.

    Returns
    -------
    ndarray, shape (n,)
        A float64 copy; correlate it with the reference opening using
        :func:`hierface_core.evaluation.metrics.lagged_correlation`.
    """
    return np.array(log_energy, dtype=np.float64).ravel()
