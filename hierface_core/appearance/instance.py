"""One node's model made visible: an instance of its shape, texture or combined appearance model.

The paper shows a mode as the face at -2 and +2 standard deviations from the mean (Fig 4). A
:class:`NodeInstance` draws any parameter vector of one of a node's three models into a square
grey-level canvas, fast enough to follow a slider: a parameter change costs a texture summed over the
few modes away from the mean (each mode's texture column is made once) and a piecewise-affine warp
whose maps are kept while the shape does not change:

- ``"shape"``: shape parameters ``b_s`` (the shape PCA), drawn with the mean texture;
- ``"texture"``: texture parameters ``b_g`` (the texture PCA), drawn on the mean shape;
- ``"appearance"``: combined parameters ``c`` (eqs 1-2: shape and texture move together).

The model is luminance only (section 3: colour is added back at output), so instances are grey;
textures are photometrically normalised, so they are shown with the mean scale and offset of the
training frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hierface_core.appearance.placement import with_ring
from hierface_core.appearance.warp import warp_maps

#: The models of a node a mode can be taken from.
KINDS = ("shape", "texture", "appearance")
#: Grey level of the canvas outside the node's region.
BACKGROUND = 24


@dataclass(frozen=True)
class Modes:
    """The modes of one of a node's models.

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    std : ndarray, shape (n_modes,)
        Standard deviation of each parameter over the training frames.
    explained : ndarray, shape (n_modes,)
        Share of the model's total variance each mode explains (0..1).
    """

    kind: str
    std: np.ndarray
    explained: np.ndarray

    @property
    def n_modes(self) -> int:
        return int(len(self.std))


def _pca(node, kind: str):
    app = node.appearance
    if kind == "shape":
        return app.shape_pca
    if kind == "texture":
        return app.texture_pca
    if kind == "appearance":
        return app.combined_pca
    raise ValueError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")


def modes(node, kind: str) -> Modes:
    """The modes of ``node``'s ``kind`` model (a :class:`~hierface_core.speech_appearance.model.NodeModel`)."""
    pca = _pca(node, kind)
    total = pca.total_variance if pca.total_variance > 0 else 1.0
    return Modes(kind, pca.std.copy(), pca.variances / total)


class NodeInstance:
    """Draws instances of one node's models into a ``(size, size)`` uint8 canvas.

    Parameters
    ----------
    node : NodeModel
    size : int
        Side of the canvas in pixels.
    pad : float
        Share of the canvas left empty on each side of the node's mean mesh.
    """

    def __init__(self, node, size: int = 512, *, pad: float = 0.06):
        if not 16 <= int(size) <= 4096:
            raise ValueError(f"size must be 16..4096 pixels, got {size}")
        self.node = node
        self.size = int(size)
        app = node.appearance
        frame = app.frame
        self._frame = frame
        mesh = self._mesh(app.mean_shape)
        # aligned coordinates -> the node's frame pixels: a similarity, fitted once
        A = np.c_[mesh, np.ones(len(mesh))]
        sol, *_ = np.linalg.lstsq(A, frame.shape, rcond=None)
        self._to_frame = sol                               # (3, 2)
        lo, hi = frame.shape.min(0), frame.shape.max(0)
        k = self.size * (1 - 2 * pad) / float(max(hi - lo))
        self._canvas_scale = k
        self._canvas_offset = 0.5 * self.size - k * 0.5 * (lo + hi)
        self._grey_scale = float(np.mean(node.train_scale))
        self._grey_offset = float(np.mean(node.train_offset))
        tp = app.texture_pca
        self._tex_mean = tp.mean.astype(np.float32)
        self._tex_basis = tp.components.astype(np.float32)
        self._maps_key: bytes | None = None
        self._maps = None
        # per-mode texture columns (made on first use): a slider moves a few modes, so a texture is
        # the base plus a few scaled columns instead of a (n_pixels, n_modes) product
        self._columns: dict[tuple[str, int], np.ndarray] = {}
        self._app_base: np.ndarray | None = None

    def _mesh(self, aligned: np.ndarray) -> np.ndarray:
        return with_ring(np.asarray(aligned, dtype=np.float64), self.node.outline, self.node.spec.margin)

    def mesh_in_canvas(self, aligned: np.ndarray) -> np.ndarray:
        """Canvas pixel coordinates ``(n_mesh, 2)`` of an aligned shape ``(n_points, 2)`` with its ring."""
        m = self._mesh(aligned)
        return (np.c_[m, np.ones(len(m))] @ self._to_frame) * self._canvas_scale + self._canvas_offset

    def shape_and_texture(self, kind: str, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Aligned shape ``(n_points, 2)`` and normalised texture ``(n_pixels,)`` float32 of ``params``."""
        app = self.node.appearance
        pca = _pca(self.node, kind)
        p = np.zeros(pca.n_components) if params is None else np.asarray(params, dtype=np.float64).ravel()
        if p.shape != (pca.n_components,):
            raise ValueError(f"{kind} parameters of node {self.node.spec.name} are ({pca.n_components},), "
                             f"got {p.shape}")
        if kind == "shape":
            return app.shape_pca.reconstruct(p).reshape(-1, 2), self._tex_mean
        return (app.mean_shape if kind == "texture" else app.shape(p)), self._texture(kind, p)

    #: Most non-zero parameters summed column by column; beyond, one matrix product is cheaper.
    SPARSE_MODES = 16

    def _column(self, kind: str, j: int) -> np.ndarray:
        """The texture change ``(n_pixels,)`` float32 per unit of parameter ``j`` of ``kind``."""
        key = (kind, j)
        col = self._columns.get(key)
        if col is None:
            if kind == "texture":
                col = np.ascontiguousarray(self._tex_basis[:, j])
            else:                       # eq 2: g = g_mean + P_g (Q_g c + b_mean_g)
                q_g = self.node.appearance.combined_pca.components[self.node.appearance.n_shape_modes:, j]
                col = self._tex_basis @ q_g.astype(np.float32)
            self._columns[key] = col
        return col

    def _texture(self, kind: str, p: np.ndarray) -> np.ndarray:
        """Normalised texture ``(n_pixels,)`` float32 of parameters ``p`` of the texture or combined model."""
        if kind == "texture":
            base = self._tex_mean
        else:
            if self._app_base is None:
                app = self.node.appearance
                mean_g = app.combined_pca.mean[app.n_shape_modes:].astype(np.float32)
                self._app_base = self._tex_mean + self._tex_basis @ mean_g
            base = self._app_base
        nz = np.flatnonzero(p)
        if len(nz) > self.SPARSE_MODES:
            bg = p if kind == "texture" else self.node.appearance.texture_params(p)   # (with b's mean)
            return self._tex_mean + self._tex_basis @ bg.astype(np.float32)
        out = base.copy()
        for j in nz:
            out += np.float32(p[j]) * self._column(kind, int(j))
        return out

    def render(self, kind: str, params: np.ndarray | None = None) -> np.ndarray:
        """The instance of ``params`` (None: the mean) of the ``kind`` model, ``(size, size)`` uint8."""
        shape, texture = self.shape_and_texture(kind, params)
        grey = texture * np.float32(self._grey_scale) + np.float32(self._grey_offset)
        image = self._frame.to_image(grey.astype(np.float32))
        dest = self.mesh_in_canvas(shape)
        key = dest.tobytes()
        if key != self._maps_key:   # the shape moved: new maps (texture modes keep them)
            self._maps = warp_maps(self._frame.shape, dest, self._frame.triangles, (self.size, self.size))
            self._maps_key = key
        warped = self._maps.apply(image)
        out = np.full((self.size, self.size), BACKGROUND, dtype=np.uint8)
        h, w = warped.mask.shape
        if h and w:
            x0, y0 = warped.origin
            region = out[y0:y0 + h, x0:x0 + w]
            patch = np.clip(warped.patch + 0.5, 0, 255).astype(np.uint8)
            region[warped.mask] = patch[warped.mask]
        return out

    def mode_pair(self, kind: str, mode: int, sds: tuple[float, float] = (-2.0, 2.0)) -> tuple[np.ndarray, ...]:
        """The instances of mode ``mode`` at ``sds`` standard deviations, others at 0 (the paper's Fig 4)."""
        m = modes(self.node, kind)
        if not 0 <= mode < m.n_modes:
            raise ValueError(f"mode must be 0..{m.n_modes - 1}, got {mode}")
        out = []
        for sd in sds:
            p = np.zeros(m.n_modes)
            p[mode] = sd * m.std[mode]
            out.append(self.render(kind, p))
        return tuple(out)


def side_by_side(images, gap: int = 8, fill: int = 255) -> np.ndarray:
    """Grey images of one height side by side with ``gap`` pixels of ``fill`` between them, uint8."""
    images = [np.asarray(i, dtype=np.uint8) for i in images]
    h = images[0].shape[0]
    if any(i.shape[0] != h for i in images):
        raise ValueError("images must have the same height")
    parts = []
    for k, img in enumerate(images):
        if k:
            parts.append(np.full((h, gap), fill, np.uint8))
        parts.append(img)
    return np.concatenate(parts, axis=1)
