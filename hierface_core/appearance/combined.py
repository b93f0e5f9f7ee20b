"""Per-node appearance model: shape PCA, texture PCA, combined PCA (paper eqs 1-3).

Following Cootes et al. and NOTES.md 1-2::

    b_s = P_s^T (x - x_mean)            shape parameters of an aligned shape x
    b_g = P_g^T (g - g_mean)            texture parameters of a normalised texture g
    b   = [W_s b_s ; b_g]               W_s = r I,  r^2 = total texture var / total shape var
    c   = Q^T b,  b = Q c               combined appearance parameters
    x   = x_mean + P_s W_s^-1 Q_s c     (eq 1)
    g   = g_mean + P_g Q_g c            (eq 2)

Textures are photometrically normalised: each shape-free luminance vector is scaled
and offset to zero mean and unit variance; each training frame's scale and offset are
kept (they are needed to denormalise, and are why section 5's parent-approximation exists).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hierface_core.appearance.pca import PCAModel, fit_pca
from hierface_core.appearance.warp import ReferenceFrame


def normalise_textures(g: np.ndarray, eps: float = 1e-6, *, overwrite: bool = False
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Photometric normalisation of textures ``(n, n_pixels)``.

    Returns ``(normalised float32 (n, n_pixels), scale (n,), offset (n,))`` with
    ``g = normalised * scale + offset``. With ``overwrite`` a float32 ``g`` is normalised
    in place (training's texture matrix is the largest array hierface holds).
    """
    g = np.asarray(g, dtype=np.float32)
    offset = g.mean(axis=1, dtype=np.float64)
    scale = np.maximum(g.std(axis=1, dtype=np.float64), eps)
    out = g if overwrite else g.copy()
    out -= offset[:, None].astype(np.float32)
    out /= scale[:, None].astype(np.float32)
    return out, scale, offset


@dataclass(frozen=True, eq=False)
class AppearanceModel:
    """Combined shape and texture model of one hierarchy node.

    Attributes
    ----------
    shape_pca : PCAModel
        Over flattened aligned shapes ``(2 * n_points,)`` (landmark points only).
    texture_pca : PCAModel
        Over normalised shape-free luminance ``(n_pixels,)``.
    shape_weight : float
        r of ``W_s = r I``.
    combined_pca : PCAModel
        Over ``b = [W_s b_s ; b_g]``; its components are Q.
    frame : ReferenceFrame
        The node's shape-free frame (mean shape, with any margin ring points).
    """

    shape_pca: PCAModel
    texture_pca: PCAModel
    shape_weight: float
    combined_pca: PCAModel
    frame: ReferenceFrame

    # -- sizes ---------------------------------------------------------------
    @property
    def n_params(self) -> int:
        return self.combined_pca.n_components

    @property
    def n_shape_modes(self) -> int:
        return self.shape_pca.n_components

    @property
    def mean_shape(self) -> np.ndarray:
        """``(n_points, 2)`` aligned mean shape (landmarks only)."""
        return self.shape_pca.mean.reshape(-1, 2)

    # -- fitting ---------------------------------------------------------------
    @classmethod
    def fit(cls, aligned_shapes: np.ndarray, textures: np.ndarray, frame: ReferenceFrame, *,
            variance_kept: float = 0.98, max_modes: int | None = None, overwrite: bool = False
            ) -> tuple["AppearanceModel", np.ndarray]:
        """Fit from aligned shapes ``(n, n_points, 2)`` and normalised textures ``(n, n_pixels)``.

        ``overwrite`` lets the texture PCA centre ``textures`` in place (saves one copy).

        Returns the model and the training appearance parameters ``c`` (n, n_params).
        """
        n = len(aligned_shapes)
        x = aligned_shapes.reshape(n, -1)
        shape_pca = fit_pca(x, variance_kept=variance_kept, max_components=max_modes)
        texture_pca = fit_pca(textures, variance_kept=variance_kept, max_components=max_modes,
                              dtype=np.float32, overwrite=overwrite)
        r = float(np.sqrt(texture_pca.total_variance / max(shape_pca.total_variance, 1e-12)))
        bs = shape_pca.project(x)
        # With ``overwrite`` the textures were centred in place: project them without the mean.
        bg = (textures @ texture_pca.components.astype(np.float32) if overwrite
              else texture_pca.project(textures)).astype(np.float64)
        b = np.concatenate([r * bs, bg], axis=1)
        combined = fit_pca(b, variance_kept=variance_kept, max_components=max_modes)
        model = cls(shape_pca, texture_pca, r, combined, frame)
        return model, combined.project(b)

    # -- eqs 1-3 ---------------------------------------------------------------
    def params(self, aligned_shape: np.ndarray, texture: np.ndarray) -> np.ndarray:
        """Appearance parameters ``c`` of aligned shape(s) ``(..., n_points, 2)`` and texture(s)."""
        x = np.asarray(aligned_shape).reshape(np.shape(aligned_shape)[:-2] + (-1,))
        bs = self.shape_pca.project(x)
        bg = self.texture_pca.project(texture)
        return self.combined_pca.project(np.concatenate([self.shape_weight * bs, bg], axis=-1))

    def _split(self, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        b = self.combined_pca.reconstruct(c)
        ns = self.n_shape_modes
        return b[..., :ns] / self.shape_weight, b[..., ns:]

    def shape(self, c: np.ndarray) -> np.ndarray:
        """Aligned shape(s) ``(..., n_points, 2)`` of ``c`` (eq 1)."""
        bs, _ = self._split(np.asarray(c))
        x = self.shape_pca.reconstruct(bs)
        return x.reshape(x.shape[:-1] + (-1, 2))

    def texture_params(self, c: np.ndarray) -> np.ndarray:
        """Texture parameters ``b_g = Q_g c`` (plus the combined mean)."""
        return self._split(np.asarray(c))[1]

    def texture(self, c: np.ndarray) -> np.ndarray:
        """Normalised texture(s) ``(..., n_pixels)`` float32 of ``c`` (eq 2)."""
        bg = self.texture_params(c).astype(np.float32)
        return self.texture_pca.mean.astype(np.float32) + bg @ self.texture_pca.components.T.astype(np.float32)

    def mode_std(self) -> np.ndarray:
        """Standard deviation of each appearance parameter over the training set."""
        return self.combined_pca.std

    # -- storage ---------------------------------------------------------------
    def to_arrays(self, prefix: str) -> dict[str, np.ndarray]:
        out = {}
        out.update(self.shape_pca.to_arrays(f"{prefix}.shape"))
        tp = self.texture_pca
        out.update(PCAModel(tp.mean.astype(np.float32), tp.components.astype(np.float32),
                            tp.variances, tp.total_variance).to_arrays(f"{prefix}.texture"))
        out.update(self.combined_pca.to_arrays(f"{prefix}.combined"))
        out[f"{prefix}.shape_weight"] = np.array(self.shape_weight)
        out.update(self.frame.to_arrays(f"{prefix}.frame"))
        return out

    @classmethod
    def from_arrays(cls, a: dict, prefix: str) -> "AppearanceModel":
        frame = ReferenceFrame.from_arrays(a, f"{prefix}.frame")
        return cls(PCAModel.from_arrays(a, f"{prefix}.shape"), PCAModel.from_arrays(a, f"{prefix}.texture"),
                   float(a[f"{prefix}.shape_weight"]), PCAModel.from_arrays(a, f"{prefix}.combined"), frame)
