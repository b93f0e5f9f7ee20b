"""A child node's detail layer: the fine texture of every training frame that the root's texture PCA cannot hold.

Beyond the paper (docs/adr/0014). Parent-approximation (section 5) projects the merged
texture through the root's texture PCA, which keeps ``variance_kept`` of the variance: what it drops
of a training frame ``g`` (centred, photometrically normalised) is ``g - P P^T g``, mostly the
finest texture (teeth edges, lip lines, skin). :func:`fit_detail` keeps it, in grey levels, over
the region of the root's frame a child covers (its paste pixels, grown by :data:`MARGIN_PIXELS` so
that it reaches the skin around the lips), with a weight that fades it in from the region's edge.
At rendering (:mod:`hierface_core.synthesis.detail`) the detail of the training frame nearest in
the child's appearance space is added after the merge.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from hierface_core.appearance.warp import ReferenceFrame

#: How far (root-frame pixels at texture scale 1) the detail region reaches beyond the child's paste region.
MARGIN_PIXELS = 10.0
#: Over how many of those pixels, at the region's outer edge, the detail fades out.
FADE_PIXELS = 6.0


@dataclass(frozen=True, eq=False)
class DetailModel:
    """The detail layer of one child of the root.

    Attributes
    ----------
    pixels : ndarray, shape (m,) int64
        Root texture-vector indices of the region.
    weights : ndarray, shape (m,) float32
        The fade: 1 over the child's paste region and near it, falling to 0 at the region's edge.
    residuals : ndarray, shape (n_train, m) float16
        Per training frame, in grey levels, what the root's texture PCA cannot hold of it.
    """

    pixels: np.ndarray
    weights: np.ndarray
    residuals: np.ndarray

    def to_arrays(self, prefix: str) -> dict[str, np.ndarray]:
        return {f"{prefix}.pixels": np.asarray(self.pixels, np.int64),
                f"{prefix}.weights": np.asarray(self.weights, np.float32),
                f"{prefix}.residuals": np.asarray(self.residuals, np.float16)}

    @classmethod
    def from_arrays(cls, a: dict, prefix: str) -> "DetailModel":
        return cls(a[f"{prefix}.pixels"], a[f"{prefix}.weights"], a[f"{prefix}.residuals"])


def detail_region(root_frame: ReferenceFrame, paste_pixels: np.ndarray, *, margin: float = MARGIN_PIXELS,
                  fade: float = FADE_PIXELS) -> tuple[np.ndarray, np.ndarray]:
    """The root-frame pixels within ``margin`` of a child's paste region, and their fade weights.

    Returns
    -------
    pixels : ndarray, shape (m,) int64
        Root texture-vector indices, ascending.
    weights : ndarray, shape (m,) float32
        ``clip((margin - d) / fade, 0, 1)``, ``d`` the distance to the paste region (0 inside it).
    """
    w, h = root_frame.size
    outside = np.ones(h * w, np.uint8)
    outside[root_frame.pixels[np.asarray(paste_pixels, np.int64)]] = 0
    dist = cv2.distanceTransform(outside.reshape(h, w), cv2.DIST_L2, 5).ravel()
    weight = np.clip((margin - dist[root_frame.pixels]) / max(fade, 1e-6), 0.0, 1.0)
    pixels = np.flatnonzero(weight > 0).astype(np.int64)
    return pixels, weight[pixels].astype(np.float32)


def fit_detail(pixels: np.ndarray, weights: np.ndarray, frames: np.ndarray, rendered: np.ndarray) -> DetailModel:
    """The detail layer of a child of the root: the training frames minus their own rendering.

    Parameters
    ----------
    pixels, weights : ndarray, shape (m,)
        The region (:func:`detail_region`).
    frames : ndarray, shape (n, m)
        The training frames' root luminance over the region, in grey levels.
    rendered : ndarray, shape (n, m)
        The same frames synthesized from their own appearance parameters (merge and eq 2), over the region.

    Returns
    -------
    DetailModel
        Residuals ``frames - rendered`` as float16 (a grey level's eighth at worst).
    """
    frames, rendered = np.asarray(frames, np.float32), np.asarray(rendered, np.float32)
    if frames.shape != rendered.shape or frames.shape[1:] != np.shape(pixels):
        raise ValueError(f"frames {frames.shape} and rendered {rendered.shape} must be (n, {len(pixels)})")
    return DetailModel(np.asarray(pixels, np.int64), np.asarray(weights, np.float32),
                       (frames - rendered).astype(np.float16))
