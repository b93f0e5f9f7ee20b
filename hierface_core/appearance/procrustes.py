"""Procrustes alignment with translation and rotation only (paper section 4.1).

Scale is shape information: the subject keeps a constant distance from the camera, so
a wider-open mouth is also a larger mouth. The pose removed from each training shape is
kept (NOTES.md 3) so that a synthesized shape can be put back into image coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def weighted_centred(src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None):
    """Normalised weights ``(n,)``, weighted centroids ``(2,)`` of ``src`` and ``dst`` and both centred ``(n, 2)``."""
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    w = np.ones(len(src)) if weights is None else np.asarray(weights, dtype=np.float64)
    w = w / w.sum()
    ms, md = w @ src, w @ dst
    return w, ms, md, src - ms, dst - md


@dataclass(frozen=True)
class RigidTransform:
    """``x -> R(rotation) @ x + translation`` in 2-D (scikit-image style).

    Attributes
    ----------
    rotation : float
        Radians, counter-clockwise in a y-up frame (clockwise as seen with y down).
    translation : ndarray, shape (2,)
    """

    rotation: float = 0.0
    translation: np.ndarray = field(default_factory=lambda: np.zeros(2))

    @property
    def matrix(self) -> np.ndarray:
        """``(3, 3)`` homogeneous matrix."""
        c, s = np.cos(self.rotation), np.sin(self.rotation)
        return np.array([[c, -s, self.translation[0]], [s, c, self.translation[1]], [0, 0, 1.0]])

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Apply to ``(..., n, 2)`` points."""
        c, s = np.cos(self.rotation), np.sin(self.rotation)
        R = np.array([[c, -s], [s, c]])
        return np.asarray(points) @ R.T + self.translation

    @property
    def inverse(self) -> "RigidTransform":
        c, s = np.cos(-self.rotation), np.sin(-self.rotation)
        R = np.array([[c, -s], [s, c]])
        return RigidTransform(-self.rotation, -(R @ np.asarray(self.translation)))

    def compose(self, other: "RigidTransform") -> "RigidTransform":
        """``self(other(x))``."""
        c, s = np.cos(self.rotation), np.sin(self.rotation)
        R = np.array([[c, -s], [s, c]])
        return RigidTransform(self.rotation + other.rotation, R @ other.translation + self.translation)

    @classmethod
    def from_estimate(cls, src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None) -> "RigidTransform":
        """Least-squares rotation + translation taking ``src`` (n, 2) onto ``dst`` (n, 2)."""
        w, ms, md, a, b = weighted_centred(src, dst, weights)
        num = (w * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])).sum()
        den = (w * (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1])).sum()
        theta = float(np.arctan2(num, den))
        c, s = np.cos(theta), np.sin(theta)
        R = np.array([[c, -s], [s, c]])
        return cls(theta, md - R @ ms)

    def to_array(self) -> np.ndarray:
        """``(3,)``: rotation, tx, ty."""
        return np.array([self.rotation, *self.translation], dtype=np.float64)

    @classmethod
    def from_array(cls, a: np.ndarray) -> "RigidTransform":
        return cls(float(a[0]), np.array(a[1:3], dtype=np.float64))


@dataclass(frozen=True)
class GeneralizedProcrustes:
    """Result of aligning a set of shapes to their mean.

    Attributes
    ----------
    mean_shape : ndarray, shape (n_points, 2)
        Centred at the origin, orientation that of the first shape.
    aligned : ndarray, shape (n_shapes, n_points, 2)
        Each shape with its pose removed.
    poses : ndarray, shape (n_shapes, 3)
        Rotation, tx, ty per shape such that ``image = pose(aligned)``.
    """

    mean_shape: np.ndarray
    aligned: np.ndarray
    poses: np.ndarray

    def pose(self, i: int) -> RigidTransform:
        return RigidTransform.from_array(self.poses[i])


def align_shapes(shapes: np.ndarray, *, n_iter: int = 20, tol: float = 1e-8, transform=None,
                 keep_size: bool = False) -> GeneralizedProcrustes:
    """Generalized Procrustes analysis, by default with translation and rotation only.

    Parameters
    ----------
    shapes : ndarray, shape (n_shapes, n_points, 2)
    transform : class with ``from_estimate(src, dst)``, call and ``.inverse.to_array()``
        The pose family: :class:`RigidTransform` (default, the paper's) or
        :class:`~hierface_core.appearance.pdm.SimilarityTransform`.
    keep_size : bool
        Rescale the mean to the first shape's centroid size every iteration (needed when
        the transform can scale, or the mean would shrink).

    Returns
    -------
    GeneralizedProcrustes
        The mean keeps the first shape's orientation; ``image = pose(aligned)``.
    """
    transform = RigidTransform if transform is None else transform
    shapes = np.asarray(shapes, dtype=np.float64)
    mean = shapes[0] - shapes[0].mean(0)
    size = float(np.sqrt((mean**2).sum(1).mean()))
    if keep_size and size <= 0:
        from hierface_core.errors import TrainingError

        raise TrainingError("cannot align shapes whose points all coincide")
    for _ in range(n_iter):
        aligned = np.stack([transform.from_estimate(s, mean)(s) for s in shapes])
        new_mean = aligned.mean(0)
        # Keep the reference orientation fixed to the first shape's (no drift).
        new_mean = RigidTransform.from_estimate(new_mean, mean)(new_mean)
        new_mean -= new_mean.mean(0)
        if keep_size:
            new_mean *= size / max(float(np.sqrt((new_mean**2).sum(1).mean())), 1e-300)
        delta = np.abs(new_mean - mean).max()
        mean = new_mean
        if delta < tol:
            break
    transforms = [transform.from_estimate(s, mean) for s in shapes]
    aligned = np.stack([t(s) for t, s in zip(transforms, shapes)])
    poses = np.stack([t.inverse.to_array() for t in transforms])
    return GeneralizedProcrustes(mean, aligned, poses)
