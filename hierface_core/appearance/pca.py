"""Principal component analysis as every model of the pipeline uses it.

A :class:`PCAModel` is an immutable mean + orthonormal basis + per-mode variances:

    x = mean + components @ b          (instance / reconstruct)
    b = components.T @ (x - mean)      (project)

``components`` has shape ``(n_features, n_components)``, columns orthonormal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hierface_core.errors import TrainingError


@dataclass(frozen=True)
class PCAModel:
    """A fitted linear model.

    Attributes
    ----------
    mean : ndarray, shape (n_features,)
    components : ndarray, shape (n_features, n_components)
        Orthonormal columns, in order of decreasing variance.
    variances : ndarray, shape (n_components,)
        Variance of the training data along each component.
    total_variance : float
        Total variance of the training data (sum over all features).
    """

    mean: np.ndarray
    components: np.ndarray
    variances: np.ndarray
    total_variance: float

    @property
    def n_components(self) -> int:
        return int(self.components.shape[1])

    @property
    def n_features(self) -> int:
        return int(self.components.shape[0])

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(np.maximum(self.variances, 0.0))

    @property
    def variance_kept(self) -> float:
        return float(self.variances.sum() / self.total_variance) if self.total_variance > 0 else 1.0

    def project(self, x: np.ndarray) -> np.ndarray:
        """Parameters of ``x``: ``(..., n_features)`` to ``(..., n_components)``."""
        return (np.asarray(x) - self.mean) @ self.components

    def reconstruct(self, b: np.ndarray) -> np.ndarray:
        """Instance from parameters: ``(..., n_components)`` to ``(..., n_features)``."""
        return self.mean + np.asarray(b) @ self.components.T

    instance = reconstruct

    def clamp(self, b: np.ndarray, n_std: float = 3.0) -> np.ndarray:
        """Limit each parameter to +-``n_std`` standard deviations."""
        lim = n_std * self.std
        return np.clip(b, -lim, lim)

    def to_arrays(self, prefix: str) -> dict[str, np.ndarray]:
        return {
            f"{prefix}.mean": self.mean,
            f"{prefix}.components": self.components,
            f"{prefix}.variances": self.variances,
            f"{prefix}.total_variance": np.array(self.total_variance),
        }

    @classmethod
    def from_arrays(cls, arrays: dict, prefix: str) -> "PCAModel":
        return cls(
            mean=arrays[f"{prefix}.mean"],
            components=arrays[f"{prefix}.components"],
            variances=arrays[f"{prefix}.variances"],
            total_variance=float(arrays[f"{prefix}.total_variance"]),
        )


def fit_pca(data: np.ndarray, *, variance_kept: float = 0.98, max_components: int | None = None,
            min_components: int = 1, dtype=np.float64, overwrite: bool = False) -> PCAModel:
    """Fit a PCA keeping the fewest modes that explain ``variance_kept`` of the variance.

    Parameters
    ----------
    data : ndarray, shape (n_samples, n_features)
    variance_kept : float in (0, 1]
    max_components, min_components : int
        Bounds on the number of modes (never more than ``n_samples - 1``).

    Uses the Gram matrix when ``n_features > n_samples`` (texture PCA of ~30k pixels
    from a few hundred frames), so memory stays ``O(n_samples * n_features)``.
    ``overwrite=True`` centres ``data`` in place when it already has ``dtype``.
    """
    data = np.asarray(data)
    if data.ndim != 2 or data.shape[0] < 2:
        raise TrainingError(f"PCA needs at least 2 samples, got data of shape {data.shape}")
    if not 0.0 < variance_kept <= 1.0:
        raise ValueError("variance_kept must be in (0, 1]")
    n, f = data.shape
    mean = data.mean(axis=0, dtype=np.float64)
    if overwrite and data.dtype == dtype:
        centred = data
        centred -= mean.astype(dtype)
    else:
        centred = (data - mean.astype(data.dtype)).astype(dtype, copy=False)
    if f > n:
        gram = centred @ centred.T
        evals, evecs = np.linalg.eigh(gram.astype(np.float64))
    else:
        evals, evecs = np.linalg.eigh(centred.T.astype(np.float64) @ centred.astype(np.float64))
    order = np.argsort(evals)[::-1]
    evals = np.maximum(evals[order], 0.0)
    evecs = evecs[:, order]
    variances = evals / (n - 1)
    total = float(variances.sum())
    if total <= 0:
        raise TrainingError("PCA data has no variance: every sample is the same")
    cum = np.cumsum(variances) / total
    k = int(np.searchsorted(cum, variance_kept - 1e-12) + 1)
    # Modes below rounding level are not modes: in float32 (the texture PCA) an exactly
    # rank-deficient corpus leaves eigenvalues of about eps * min(n, f) of the largest.
    rank_tol = max(1e-12, float(np.finfo(dtype).eps) * min(n, f))
    upper = min(int((evals > evals[0] * rank_tol).sum()), n - 1)
    if max_components is not None:
        upper = min(upper, max_components)
    k = max(min(k, upper), min(min_components, upper))
    if f > n:
        # Only the kept modes are lifted to feature space: (n_features, k), in ``dtype``.
        comps = (centred.T @ evecs[:, :k].astype(dtype)) / np.sqrt(evals[:k]).astype(dtype)
    else:
        comps = evecs[:, :k]
    # Deterministic sign: largest-magnitude entry of each component positive.
    signs = np.sign(comps[np.abs(comps).argmax(axis=0), np.arange(k)])
    signs[signs == 0] = 1
    comps = comps * signs
    return PCAModel(mean=mean, components=np.ascontiguousarray(comps), variances=variances[:k].copy(),
                    total_variance=total)
