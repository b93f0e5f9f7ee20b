"""Where a node sits in its parent (paper section 5): margin rings and child placement.

A node's mesh is its landmark points plus an optional *margin ring*: points pushed
outward from the node's outline (convex hull of its mean shape) by ``margin`` times
their distance from the node's centroid. For the root it covers the neck below the jaw
and the forehead above the brows, so that when the synthesized jaw closes higher than
the background frame's, the background's own chin is painted over; for the mouth it
carries the skin around the lips, where the projection through the parent's texture
model hides the boundary.

Merging (NOTES.md 10-11):

* shape: the child's synthesized shape minus the child's mean gives offsets; rotated
  into the parent's aligned frame they are added to the parent's mean shape at the
  child's points, and those replace the parent's own synthesized points;
* texture: the child's texture is warped from its mean shape onto the parent's mean
  shape and pasted over the parent's synthesized texture (both in grey levels), then
  projected through the parent's texture PCA and back.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hierface_core.appearance.procrustes import RigidTransform
from hierface_core.appearance.warp import ReferenceFrame, raster_labels, triangle_affines
from hierface_core.files.hierarchy import NodeSpec


def outline_indices(mean_shape: np.ndarray) -> np.ndarray:
    """Node-local indices of the convex-hull vertices of a mean shape, in hull order."""
    from scipy.spatial import ConvexHull  # here: scipy.spatial costs 0.3 s to import, and opening a project
                                             # (the app, a saver) needs the hierarchy but never a hull

    return ConvexHull(np.asarray(mean_shape)).vertices.astype(np.int64)


def with_ring(shapes: np.ndarray, outline: np.ndarray, margin: float) -> np.ndarray:
    """Append margin-ring points to shapes ``(..., n, 2)``; returns ``(..., n + len(outline), 2)``."""
    shapes = np.asarray(shapes, dtype=np.float64)
    if margin <= 0 or len(outline) == 0:
        return shapes
    centre = shapes.mean(axis=-2, keepdims=True)
    ring = shapes[..., outline, :]
    ring = ring + margin * (ring - centre)
    return np.concatenate([shapes, ring], axis=-2)


# -- parent-approximation maps -------------------------------------------------------

@dataclass(frozen=True, eq=False)
class ChildPlacement:
    """How a child node sits in its parent's aligned frame and shape-free frame.

    Attributes
    ----------
    child_in_parent : ndarray, shape (n_child_points,)
        Index of each child landmark among the parent's landmarks.
    to_parent : RigidTransform
        Child aligned frame -> parent aligned frame (child mean onto the parent mean's
        child points).
    paste_pixels : ndarray, shape (n_paste,)
        Parent texture-vector indices covered by the child's mesh placed on the parent's mean.
    paste_source : ndarray, shape (n_paste, 2) float32
        Where each of those pixels comes from in the child's shape-free frame (OpenCV
        pixel-centre coordinates), for ``cv2.remap``.
    """

    child_in_parent: np.ndarray
    to_parent: RigidTransform
    paste_pixels: np.ndarray
    paste_source: np.ndarray

    def merge_shape(self, parent_shapes: np.ndarray, child_shapes: np.ndarray,
                    parent_mean: np.ndarray, child_mean: np.ndarray) -> np.ndarray:
        """Shape merge: ``(T, n_parent, 2)`` parent shapes with the child's points replaced."""
        offsets = child_shapes - child_mean  # (T, n_child, 2)
        c, s = np.cos(self.to_parent.rotation), np.sin(self.to_parent.rotation)
        R = np.array([[c, -s], [s, c]])
        out = np.array(parent_shapes, dtype=np.float64, copy=True)
        out[:, self.child_in_parent] = parent_mean[self.child_in_parent] + offsets @ R.T
        return out

    def to_arrays(self, prefix: str) -> dict[str, np.ndarray]:
        return {f"{prefix}.child_in_parent": self.child_in_parent,
                f"{prefix}.to_parent": self.to_parent.to_array(),
                f"{prefix}.paste_pixels": self.paste_pixels,
                f"{prefix}.paste_source": self.paste_source}

    @classmethod
    def from_arrays(cls, a: dict, prefix: str) -> "ChildPlacement":
        return cls(a[f"{prefix}.child_in_parent"], RigidTransform.from_array(a[f"{prefix}.to_parent"]),
                   a[f"{prefix}.paste_pixels"], a[f"{prefix}.paste_source"])


def place_child(parent_spec: NodeSpec, child_spec: NodeSpec, parent_frame: ReferenceFrame,
                parent_mean: np.ndarray, child_frame: ReferenceFrame, child_mean: np.ndarray,
                child_outline: np.ndarray) -> ChildPlacement:
    """Build the fixed maps of parent-approximation for one child.

    ``parent_mean``/``child_mean`` are the aligned mean shapes (landmarks only);
    ``parent_frame.shape`` holds the parent's mean (with ring) in frame pixels, its first
    ``len(parent_mean)`` rows being the landmarks.
    """
    ppts = parent_spec.points.tolist()
    child_in_parent = np.array([ppts.index(i) for i in child_spec.points], dtype=np.int64)
    to_parent = RigidTransform.from_estimate(child_mean, parent_mean[child_in_parent])
    # Child mesh (with its ring) positioned on the parent's mean, in parent-frame pixels.
    child_on_parent = with_ring(parent_frame.shape[child_in_parent][None], child_outline,
                                child_spec.margin)[0]
    w, h = parent_frame.size
    labels = raster_labels(child_on_parent - 0.5, child_frame.triangles, 0, 0, w, h).ravel()
    inside = labels[parent_frame.pixels] > 0
    paste_pixels = np.flatnonzero(inside).astype(np.int64)
    flat = parent_frame.pixels[paste_pixels]
    ys, xs = np.divmod(flat, w)
    tri = labels[flat] - 1
    A = triangle_affines(child_frame.shape - 0.5, child_on_parent - 0.5, child_frame.triangles)
    src = np.einsum("pij,pj->pi", A[tri], np.stack([xs, ys, np.ones_like(xs)], axis=1).astype(np.float64))
    return ChildPlacement(child_in_parent, to_parent, paste_pixels, src.astype(np.float32))
