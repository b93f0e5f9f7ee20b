"""Point distribution model: the shape PCA of aligned shapes (Cootes et al.).

Two kinds of pose are supported:

* ``scaling=False`` (the default, the paper's section 4.1): shapes are aligned by
  rotation and translation only, so head size is shape information;
* ``scaling=True`` (Cootes' ASM, used by landmark tracking): shapes are aligned by a
  similarity (scale, rotation, translation), which a camera zoom or a head moving
  towards the camera needs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hierface_core.appearance.pca import PCAModel, fit_pca
from hierface_core.appearance.procrustes import GeneralizedProcrustes, RigidTransform, align_shapes, weighted_centred
from hierface_core.errors import TrainingError


@dataclass(frozen=True)
class SimilarityTransform:
    """``x -> scale * R(rotation) @ x + translation`` in 2-D (scikit-image style).

    The same interface as :class:`~.procrustes.RigidTransform` plus ``scale``.

    Attributes
    ----------
    scale : float
    rotation : float
        Radians.
    translation : ndarray, shape (2,)
    """

    scale: float = 1.0
    rotation: float = 0.0
    translation: np.ndarray = field(default_factory=lambda: np.zeros(2))

    def _linear(self) -> np.ndarray:
        c, s = np.cos(self.rotation), np.sin(self.rotation)
        return self.scale * np.array([[c, -s], [s, c]])

    @property
    def matrix(self) -> np.ndarray:
        """``(3, 3)`` homogeneous matrix."""
        m = np.eye(3)
        m[:2, :2] = self._linear()
        m[:2, 2] = self.translation
        return m

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Apply to ``(..., n, 2)`` points."""
        return np.asarray(points) @ self._linear().T + self.translation

    @property
    def inverse(self) -> SimilarityTransform:
        inv = np.linalg.inv(self._linear())
        return SimilarityTransform(1.0 / self.scale, -self.rotation, -(inv @ np.asarray(self.translation)))

    def compose(self, other: SimilarityTransform | RigidTransform) -> SimilarityTransform:
        """``self(other(x))``."""
        o_scale = getattr(other, "scale", 1.0)
        return SimilarityTransform(self.scale * o_scale, self.rotation + other.rotation,
                                   self._linear() @ np.asarray(other.translation) + self.translation)

    @classmethod
    def from_estimate(cls, src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None
                      ) -> SimilarityTransform:
        """Least-squares similarity taking ``src`` (n, 2) onto ``dst`` (n, 2)."""
        w, ms, md, a, b = weighted_centred(src, dst, weights)
        norm = float((w * (a * a).sum(1)).sum())
        if norm <= 1e-300:
            return cls(1.0, 0.0, md - ms)
        p = float((w * (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1])).sum()) / norm
        q = float((w * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])).sum()) / norm
        scale = float(np.hypot(p, q))
        if scale <= 1e-300:
            return cls(1.0, 0.0, md - ms)
        R = np.array([[p, -q], [q, p]])
        return cls(scale, float(np.arctan2(q, p)), md - R @ ms)

    def to_array(self) -> np.ndarray:
        """``(4,)``: scale, rotation, tx, ty."""
        return np.array([self.scale, self.rotation, *self.translation], dtype=np.float64)

    @classmethod
    def from_array(cls, a: np.ndarray) -> SimilarityTransform:
        return cls(float(a[0]), float(a[1]), np.array(a[2:4], dtype=np.float64))


def align_shapes_similarity(shapes: np.ndarray, *, n_iter: int = 20, tol: float = 1e-8) -> GeneralizedProcrustes:
    """Generalized Procrustes analysis with similarity transforms.

    The mean keeps the first shape's orientation and its centroid size (RMS distance of
    the points from their centroid), so the aligned frame is in that shape's pixel units.

    Parameters
    ----------
    shapes : ndarray, shape (n_shapes, n_points, 2)

    Returns
    -------
    GeneralizedProcrustes
        ``poses`` are ``(n_shapes, 4)`` arrays of :class:`SimilarityTransform` (scale,
        rotation, tx, ty) with ``image = pose(aligned)``.
    """
    return align_shapes(shapes, n_iter=n_iter, tol=tol, transform=SimilarityTransform, keep_size=True)


@dataclass(frozen=True)
class PointDistributionModel:
    """``x = mean + P b`` over aligned shapes, with pose back to the image.

    Attributes
    ----------
    pca : PCAModel
        Over flattened aligned shapes ``(2 * n_points,)``, x0 y0 x1 y1 ...
    mean_shape : ndarray, shape (n_points, 2)
    scaling : bool
        Whether the pose includes a scale (:class:`SimilarityTransform`) or not
        (:class:`~.procrustes.RigidTransform`).
    """

    pca: PCAModel
    mean_shape: np.ndarray
    scaling: bool = False

    @property
    def n_points(self) -> int:
        return int(self.mean_shape.shape[0])

    @property
    def pose_type(self) -> type:
        return SimilarityTransform if self.scaling else RigidTransform

    @classmethod
    def fit(cls, shapes: np.ndarray, *, variance_kept: float = 0.98, max_components: int | None = None,
            scaling: bool = False) -> PointDistributionModel:
        """Align ``shapes`` (n, n_points, 2) and fit the PCA of the aligned shapes.

        A single shape gives a model with one zero-variance mode (the mean only).
        """
        shapes = np.asarray(shapes, dtype=np.float64)
        gpa = align_shapes_similarity(shapes) if scaling else align_shapes(shapes)
        flat = gpa.aligned.reshape(len(shapes), -1)
        if len(shapes) < 2:
            mean = flat.mean(0)
            pca = PCAModel(mean, np.zeros((flat.shape[1], 1)), np.zeros(1), 0.0)
        else:
            try:
                pca = fit_pca(flat, variance_kept=variance_kept, max_components=max_components)
            except TrainingError:  # identical shapes: no variation to model
                pca = PCAModel(flat.mean(0), np.zeros((flat.shape[1], 1)), np.zeros(1), 0.0)
        return cls(pca, gpa.mean_shape, scaling)

    def instance(self, b: np.ndarray, pose: RigidTransform | SimilarityTransform | None = None) -> np.ndarray:
        """Shape ``(n_points, 2)`` of parameters ``b``, optionally posed into the image."""
        x = self.pca.reconstruct(b).reshape(-1, 2)
        return pose(x) if pose is not None else x

    def fit_shape(self, shape: np.ndarray, *, n_std: float = 3.0, weights: np.ndarray | None = None,
                  n_iter: int = 50, tol: float = 1e-10, b0: np.ndarray | None = None
                  ) -> tuple[np.ndarray, RigidTransform | SimilarityTransform]:
        """Closest plausible shape to an image shape: parameters clamped to +-``n_std`` s.d.

        Returns ``(b, pose)`` such that ``instance(b, pose)`` approximates ``shape``.
        ``weights`` (n_points,) down-weight unreliable points (0 ignores one).
        ``b0`` starts the alternation from known parameters (fewer iterations).
        """
        shape = np.asarray(shape, dtype=np.float64)
        b = np.zeros(self.pca.n_components) if b0 is None else np.asarray(b0, dtype=np.float64).copy()
        w = None if weights is None else np.asarray(weights, dtype=np.float64)
        T = self.pose_type
        P = self.pca.components
        if w is not None:
            ww = np.repeat(w, 2)
            A = P * ww[:, None]
            normal = P.T @ A + 1e-9 * np.eye(P.shape[1])
        b_prev = None
        for _ in range(n_iter):
            model = self.instance(b)
            pose = T.from_estimate(model, shape, w)
            aligned = pose.inverse(shape)
            if w is None:
                b = self.pca.project(aligned.ravel())
            else:
                b = np.linalg.solve(normal, A.T @ (aligned.ravel() - self.pca.mean))
            b_new = self.pca.clamp(b, n_std)
            converged = np.abs(b_new - b_prev).max() < tol if b_prev is not None else False
            b, b_prev = b_new, b_new
            if converged:
                break
        model = self.instance(b)
        pose = T.from_estimate(model, shape, w)
        return b, pose
