"""The speech PCA of eqs 4-5: a frame's speech vector a = mean + P_a s, its speech parameters s = P_a^T (a - mean).
"""

from __future__ import annotations

import numpy as np

from hierface_core.appearance.pca import PCAModel, fit_pca


def fit_speech_pca(features: np.ndarray, *, variance_kept: float = 0.98,
                   max_components: int | None = None) -> PCAModel:
    """Speech PCA of eqs 4-5: ``a = mean + P_a s`` and ``s = P_a^T (a - mean)``.

    Parameters
    ----------
    features : ndarray, shape (n_frames, n_mfcc)
        Speech vectors, one per training frame.
    variance_kept : float
        Share of the variance the kept modes explain.

    Returns
    -------
    PCAModel
        ``project`` gives ``s`` (n_frames, n_components); ``reconstruct`` gives ``a``.
    """
    f = np.asarray(features, dtype=np.float64)
    if f.ndim != 2:
        raise ValueError(f"speech features must be (n_frames, n_mfcc), got shape {f.shape}")
    return fit_pca(f, variance_kept=variance_kept, max_components=max_components)
