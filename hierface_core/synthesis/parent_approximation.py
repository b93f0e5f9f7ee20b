"""Merging the hierarchy into its root (paper section 5): shapes and textures, in one walk.

Each child node is synthesized on its own; before rendering, children merge into their
parents, deepest first (:meth:`~hierface_core.files.hierarchy.Hierarchy.leaves_up`):

- **shape**: the child's points replace the parent's by their offsets from the child's
  mean, placed in the parent's frame
  (:meth:`~hierface_core.files.hierarchy.ChildPlacement.merge_shape`);
- **texture, by parent-approximation**: the child's luminance, resampled onto the
  parent's mean shape, is pasted over the parent's, and the parent's texture is projected
  back through the parent's texture PCA so that the paste and its surroundings come from
  one model (no seam). All of it is linear, so it is done in texture-parameter space: the
  child's texture resampled onto the parent's frame is the fixed map ``S P_child``
  (precomputed), the pasted difference ``delta`` (grey levels over the parent's
  photometric scale) moves the parent's parameters by ``P_parent[paste]^T delta``.

Without parent-approximation (``approximate=False``) the child's grey levels are pasted
over its parent's as they are, and the parent, with its children in it, over its own
parent, up to the root: section 5's "obvious approach", kept to measure the seam it leaves.

With parent-approximation the whole texture merge is linear in the nodes' appearance
parameters once a frame's photometric scales and offsets are known, so it can also be
folded into one fixed matrix (:class:`LinearTextureMerge`): the renderer's per-frame path.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from hierface_core.appearance.warp import ReferenceFrame


def sample_frame_columns(frame: ReferenceFrame, vectors: np.ndarray, coords: np.ndarray,
                         blur_sigma: float = 0.0) -> np.ndarray:
    """Resample texture vectors ``(n_pixels, m)`` of ``frame`` at ``coords`` ``(n, 2)`` -> ``(n, m)`` float32.

    Bilinear, edges replicated. ``blur_sigma`` (pixels of ``frame``) low-passes each image
    first, for downsampling.
    """
    out = np.empty((len(coords), vectors.shape[1]), dtype=np.float32)
    cols = 1024
    n = len(coords)
    rows = -(-n // cols)
    pad = rows * cols - n
    mx = np.pad(coords[:, 0].astype(np.float32), (0, pad)).reshape(rows, cols)
    my = np.pad(coords[:, 1].astype(np.float32), (0, pad)).reshape(rows, cols)
    for j0 in range(0, vectors.shape[1], 4):  # remap takes up to 4 channels at once
        chunk = vectors[:, j0:j0 + 4].astype(np.float32)
        img = frame.to_image(chunk)
        if blur_sigma > 0:
            img = cv2.GaussianBlur(img, (0, 0), blur_sigma)
        if img.ndim == 2:
            img = img[..., None]
        res = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        out[:, j0:j0 + chunk.shape[1]] = res.reshape(rows * cols, -1)[:n]
    return out


@dataclass(frozen=True, eq=False)
class _Paste:
    """One child's paste into its parent, in texture-parameter space.

    pixels : (n_paste,) parent-frame pixels the child covers
    child_mean, child_map : (n_paste,), (n_paste, n_g_child): the child's normalised
        texture resampled there, ``child_mean + b_child @ child_map.T``
    parent_mean, parent_basis : (n_paste,), (n_paste, n_g_parent): the parent's there
    """

    pixels: np.ndarray
    child_mean: np.ndarray
    child_map: np.ndarray
    parent_mean: np.ndarray
    parent_basis: np.ndarray


@dataclass(frozen=True)
class MergedNodes:
    """The root after the merge, for a batch of ``T`` frames.

    Attributes
    ----------
    shape : (T, n_root_points, 2) aligned root shapes
    texture_params : (T, n_g_root) float32 root texture parameters (None when only shapes merged)
    pastes : list of (pixels (n_paste,), grey (T, n_paste)) child grey levels to paste over the
        denormalised root texture: empty with parent-approximation, which folds them into
        ``texture_params``
    """

    shape: np.ndarray
    texture_params: np.ndarray | None
    pastes: list


@dataclass(frozen=True, eq=False)
class LinearTextureMerge:
    """The root's texture parameters after parent-approximation as one linear map of per-frame features.

    :meth:`ParentApproximation.merge` moves a parent's texture parameters by
    ``delta @ B`` with ``delta = (child_grey - parent_grey) / s_parent``: affine in both nodes'
    parameters, with the frame's photometric scales ``s`` and offsets ``o`` as coefficients.
    Scaled by ``rho_n = s_n / s_root`` (so ``rho_root = 1``) and with ``omega_n = o_n / s_root``,
    every node's ``u_n = rho_n b_n`` is linear in the features, per node n,

        z = [rho_n, rho_n c_n (n_c values), omega_n]

    (``b_n = m_n + Q_n c_n``, the texture part of eq 3, gives ``u_n = rho_n m_n + Q_n rho_n c_n``)
    and stays so through each paste of child ``ch`` into parent ``p``::

        u_p += (rho_ch child_mean + u_ch child_map^T + omega_ch
                - rho_p parent_mean - u_p parent_basis^T - omega_p) parent_basis

    Running the merge walk once on matrices gives the root's merged parameters ``b = z @ K``,
    and eq 2's product ``b P^T`` is ``z (K P^T)``: the same sums associated differently (equal
    to float32 rounding, about 1e-4 grey levels), with ``D`` columns instead of the root's
    ``n_g`` and no per-frame paste products.

    Attributes
    ----------
    root : str
    layout : dict of node name to (rho column, slice of the rho * c columns, omega column)
    K : ndarray, shape (D, n_g_root) float64
    """

    root: str
    layout: dict
    K: np.ndarray

    @property
    def n_features(self) -> int:
        return int(self.K.shape[0])

    def features(self, params: dict, scale: dict, offset: dict) -> np.ndarray:
        """``(T, D)`` float32 features of a batch.

        params : node -> (T, n_c) appearance parameters; scale, offset : node -> (T,) the
        photometric scale and offset each frame's texture is denormalised with.
        """
        s_root = np.asarray(scale[self.root], np.float64)
        z = np.empty((len(s_root), self.n_features), np.float32)
        for name, (rho_col, c_cols, omega_col) in self.layout.items():
            rho = np.ones_like(s_root) if name == self.root else np.asarray(scale[name], np.float64) / s_root
            z[:, rho_col] = rho
            z[:, c_cols] = np.atleast_2d(params[name]) * rho[:, None]
            z[:, omega_col] = np.asarray(offset[name], np.float64) / s_root
        return z


class ParentApproximation:
    """Merges every child node into the root, leaves first (the one merge walk of hierface).

    Parameters
    ----------
    model : HierfaceModel
    textures : bool
        Also build the texture pastes (costs one resampling of every child's texture basis);
        False merges shapes only (cheap).
    approximate : bool
        Parent-approximation (True, section 5) or the plain paste (False).
    """

    def __init__(self, model, *, textures: bool = True, approximate: bool = True):
        self.model = model
        self.approximate = bool(approximate)
        self._pastes: dict[str, _Paste] = {}
        if not textures:
            return
        for spec in model.hierarchy.leaves_up():
            child, parent = model.nodes[spec.name], model.nodes[spec.parent]
            placement = child.placement
            tc, tp = child.appearance.texture_pca, parent.appearance.texture_pca
            src = placement.paste_source
            child_mean = sample_frame_columns(child.appearance.frame, tc.mean.astype(np.float32)[:, None], src)[:, 0]
            child_map = sample_frame_columns(child.appearance.frame, tc.components.astype(np.float32), src)
            px = placement.paste_pixels
            self._pastes[spec.name] = _Paste(px, child_mean, child_map, tp.mean.astype(np.float32)[px],
                                             np.ascontiguousarray(tp.components.astype(np.float32)[px]))

    def shapes(self, shapes: dict) -> np.ndarray:
        """The root's aligned shapes ``(T, n_root_points, 2)`` from every node's ``(T, n_points, 2)``."""
        return self.merge(shapes).shape

    def linear_texture_merge(self) -> LinearTextureMerge:
        """The texture side of :meth:`merge` (with parent-approximation) as a :class:`LinearTextureMerge`."""
        if not self.approximate or (len(self.model.nodes) > 1 and not self._pastes):
            raise ValueError("the linear form is of parent-approximation's texture merge")
        model = self.model
        layout, D = {}, 0
        for name, node in model.nodes.items():
            n_c = node.appearance.n_params
            layout[name] = (D, slice(D + 1, D + 1 + n_c), D + 1 + n_c)
            D += n_c + 2
        K = {}  # node -> (D, n_g) with u_n = z @ K[n]
        for name, node in model.nodes.items():
            app = node.appearance
            ns = app.n_shape_modes
            rho_col, c_cols, _ = layout[name]
            k = np.zeros((D, app.texture_pca.n_components))
            k[rho_col] = app.combined_pca.mean[ns:]            # b = m + Q c: the texture rows of eq 3
            k[c_cols] = app.combined_pca.components[ns:].T
            K[name] = k
        for spec in model.hierarchy.leaves_up():
            p = self._pastes[spec.name]
            ch, par = layout[spec.name], layout[spec.parent]
            basis = p.parent_basis.astype(np.float64)
            x = K[spec.name] @ p.child_map.astype(np.float64).T - K[spec.parent] @ basis.T  # (D, n_paste)
            x[ch[0]] += p.child_mean
            x[ch[2]] += 1.0
            x[par[0]] -= p.parent_mean
            x[par[2]] -= 1.0
            K[spec.parent] = K[spec.parent] + x @ basis
        root = model.hierarchy.root.name
        return LinearTextureMerge(root, layout, K[root])

    def merge(self, shapes: dict, texture_params: dict | None = None, scale: dict | None = None,
              offset: dict | None = None) -> MergedNodes:
        """Merge a batch.

        Parameters
        ----------
        shapes : node -> (T, n_points, 2) aligned shapes (eq 1)
        texture_params : node -> (T, n_g) float32 texture parameters (eq 2), optional
        scale, offset : node -> (T,) photometric scale and offset of each frame (needed with
            ``texture_params``)
        """
        model = self.model
        root = model.hierarchy.root.name
        shapes = dict(shapes)
        tex = dict(texture_params) if texture_params is not None else None
        pastes = []
        pasted: dict[str, np.ndarray] = {}  # plain paste: a node's grey levels with its children pasted in
        for spec in model.hierarchy.leaves_up():
            child, parent = model.nodes[spec.name], model.nodes[spec.parent]
            shapes[spec.parent] = child.placement.merge_shape(
                shapes[spec.parent], shapes[spec.name], parent.appearance.mean_shape, child.appearance.mean_shape)
            if tex is None:
                continue
            p = self._pastes[spec.name]
            if spec.name in pasted:  # its own children were pasted into it: resample that image
                child_grey = sample_frame_columns(child.appearance.frame, pasted.pop(spec.name).T,
                                                  child.placement.paste_source).T
            else:
                child_grey = (p.child_mean + tex[spec.name] @ p.child_map.T) * scale[spec.name][:, None] \
                    + offset[spec.name][:, None]
            if not self.approximate:
                if spec.parent == root:
                    pastes.append((p.pixels, child_grey))
                else:  # paste into the parent's own frame; the parent carries it up
                    grey = pasted.get(spec.parent)
                    if grey is None:
                        grey = self._grey(spec.parent, tex, scale, offset)
                    grey[:, p.pixels] = child_grey
                    pasted[spec.parent] = grey
                continue
            parent_grey = (p.parent_mean + tex[spec.parent] @ p.parent_basis.T) * scale[spec.parent][:, None] \
                + offset[spec.parent][:, None]
            delta = (child_grey - parent_grey) / scale[spec.parent][:, None]
            tex[spec.parent] = tex[spec.parent] + delta @ p.parent_basis
        return MergedNodes(shapes[root], None if tex is None else tex[root], pastes)

    def _grey(self, name: str, tex: dict, scale: dict, offset: dict) -> np.ndarray:
        """Node ``name``'s denormalised grey levels in its own frame, ``(T, n_pixels)`` float32."""
        tp = self.model.nodes[name].appearance.texture_pca
        g = tp.mean.astype(np.float32) + tex[name] @ tp.components.astype(np.float32).T
        return (g * scale[name][:, None] + offset[name][:, None]).astype(np.float32)


def merged_shapes(model, params: dict, *, pose: np.ndarray | None = None) -> np.ndarray:
    """The root's landmarks ``(T, n_root_points, 2)`` after the hierarchy's shape merge.

    ``params`` maps node name to appearance parameters ``(T, n_c)``. In the root's aligned
    frame posed into the image with ``pose`` (rotation, tx, ty; default the background
    frame's pose). Cheap: no textures are built.
    """
    from hierface_core.appearance.procrustes import RigidTransform

    shapes = {name: node.appearance.shape(np.atleast_2d(params[name])) for name, node in model.nodes.items()}
    root = ParentApproximation(model, textures=False).shapes(shapes)
    p = model.background_pose if pose is None else pose
    return RigidTransform.from_array(p)(root)
