"""The speech distance of METRICS.md: how far apart two recordings' speech lies in one speech space (Fig 11).

Used by the evaluation's reports and by ``--speaker-norm auto``, which maps a recording onto the training
speaker when it lies farther from it than the training speaker's own speech does.
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.linalg

__all__ = ["speech_distance", "self_distance"]


def speech_distance(S1, S2) -> float:
    """Frechet distance between Gaussians fitted to two sets of speech parameters.

    ``sqrt(||mu1 - mu2||^2 + Tr(C1 + C2 - 2 (C1 C2)^(1/2)))`` with the sample means and
    the (ddof=1) sample covariances; the square root of the FID-style quantity. The
    matrix root is ``scipy.linalg.sqrtm``'s real part; tiny negative rounding is clamped
    to 0.

    Parameters
    ----------
    S1 : array_like, shape (n1, d)
    S2 : array_like, shape (n2, d)
        At least 2 rows each, the same ``d`` (in the training speaker's speech PCA space).

    Returns
    -------
    float
    """
    a = np.asarray(S1, dtype=np.float64)
    b = np.asarray(S2, dtype=np.float64)
    if a.ndim == 1:
        a = a[:, None]
    if b.ndim == 1:
        b = b[:, None]
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1]:
        raise ValueError(f"speech parameter sets must be (n, d) with the same d, got {a.shape} and {b.shape}")
    if a.shape[0] < 2 or b.shape[0] < 2:
        raise ValueError("a Gaussian needs at least 2 samples in each set")
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise ValueError("speech parameter sets contain NaN or infinite values")
    mu = a.mean(0) - b.mean(0)
    c1 = np.atleast_2d(np.cov(a, rowvar=False))
    c2 = np.atleast_2d(np.cov(b, rowvar=False))
    with warnings.catch_warnings():
        # A rank-deficient covariance (few frames, a constant parameter) makes sqrtm warn
        # that C1 C2 is singular; its root is still the one wanted.
        warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)
        root = scipy.linalg.sqrtm(c1 @ c2)
        if not np.isfinite(root).all():
            # Regularise as pytorch-fid does.
            eps = 1e-10 * np.eye(c1.shape[0])
            root = scipy.linalg.sqrtm((c1 + eps) @ (c2 + eps))
    d2 = float(mu @ mu + np.trace(c1) + np.trace(c2) - 2.0 * np.trace(np.real(root)))
    return float(np.sqrt(max(d2, 0.0)))



def self_distance(s: np.ndarray, n_blocks: int = 5) -> float:
    """A speaker's distance to itself: the mean, over ``n_blocks`` contiguous blocks of ``s`` ``(n, d)``, of
    :func:`speech_distance` between the block and the rest (what a held-out stretch of the same speaker
    measures). ``nan`` when there are too few frames."""
    s = np.asarray(s, dtype=np.float64)
    blocks = [b for b in np.array_split(np.arange(len(s)), n_blocks) if len(b) >= 2]
    if len(blocks) < 2:
        return float("nan")
    out = []
    for b in blocks:
        rest = np.setdiff1d(np.arange(len(s)), b)
        out.append(speech_distance(s[rest], s[b]))
    return float(np.mean(out))
