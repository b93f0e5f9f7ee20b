"""Point distribution model: the shape PCA of aligned shapes (Cootes et al.)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..pca import PCAModel, fit_pca
from .procrustes import RigidTransform, align_shapes


@dataclass(frozen=True)
class PointDistributionModel:
    """``x = mean + P b`` over aligned shapes, with pose back to the image.

    Attributes
    ----------
    pca : PCAModel
        Over flattened aligned shapes ``(2 * n_points,)``, x0 y0 x1 y1 ...
    mean_shape : ndarray, shape (n_points, 2)
    """

    pca: PCAModel
    mean_shape: np.ndarray

    @property
    def n_points(self) -> int:
        return int(self.mean_shape.shape[0])

    @classmethod
    def fit(cls, shapes: np.ndarray, *, variance_kept: float = 0.98, max_components: int | None = None
            ) -> "PointDistributionModel":
        gpa = align_shapes(shapes)
        pca = fit_pca(gpa.aligned.reshape(len(shapes), -1), variance_kept=variance_kept,
                      max_components=max_components)
        return cls(pca, gpa.mean_shape)

    def instance(self, b: np.ndarray, pose: RigidTransform | None = None) -> np.ndarray:
        """Shape ``(n_points, 2)`` of parameters ``b``, optionally posed into the image."""
        x = self.pca.reconstruct(b).reshape(-1, 2)
        return pose(x) if pose is not None else x

    def fit_shape(self, shape: np.ndarray, *, n_std: float = 3.0, weights: np.ndarray | None = None,
                  n_iter: int = 50, tol: float = 1e-10) -> tuple[np.ndarray, RigidTransform]:
        """Closest plausible shape to an image shape: parameters clamped to +-``n_std`` s.d.

        Returns ``(b, pose)`` such that ``instance(b, pose)`` approximates ``shape``.
        ``weights`` (n_points,) down-weight unreliable points (0 ignores one).
        """
        shape = np.asarray(shape, dtype=np.float64)
        b = np.zeros(self.pca.n_components)
        w = None if weights is None else np.asarray(weights, dtype=np.float64)
        b_prev = None
        for _ in range(n_iter):
            model = self.instance(b)
            pose = RigidTransform.from_estimate(model, shape, w)
            aligned = pose.inverse(shape)
            if w is None:
                b = self.pca.project(aligned.ravel())
            else:
                ww = np.repeat(w, 2)
                P = self.pca.components
                A = P * ww[:, None]
                b = np.linalg.lstsq(P.T @ A + 1e-9 * np.eye(P.shape[1]),
                                    A.T @ (aligned.ravel() - self.pca.mean), rcond=None)[0]
            b_new = self.pca.clamp(b, n_std)
            converged = np.abs(b_new - b_prev).max() < tol if b_prev is not None else False
            b, b_prev = b_new, b_new
            if converged:
                break
        model = self.instance(b)
        pose = RigidTransform.from_estimate(model, shape, w)
        return b, pose
