"""Output frames: hierarchy merge, colour, warp to the synthesized shape, composite.

For a batch of frames' node parameters (from :mod:`hierface_core.synthesis.predict`):

1. every node's shape (eq 1) and texture parameters (eq 2);
2. children merge into parents, deepest first (section 5): the shape by offsets from the
   child's mean, the texture by parent-approximation. All of it is linear, so it is done
   in texture-parameter space: the child's texture resampled onto the parent's mean
   shape is a fixed linear map (precomputed as ``S P_child``), the pasted difference is
   projected through the parent's texture PCA, ``b_parent += P_parent[paste]^T delta``;
3. the root texture is denormalised with the photometric scale and offset of the
   training frame whose root appearance parameter is nearest (with hysteresis), which
   also gives I and Q (NOTES.md 12);
4. Y, I, Q are warped together from the root's mean shape to the synthesized shape in
   the background frame's pose, and blended into the background with a feathered edge.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from hierface_core.appearance.colour import NearestSource, yiq_planes_to_bgr
from hierface_core.appearance.hierarchy import with_ring
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.appearance.procrustes import RigidTransform
from hierface_core.appearance.warp import ReferenceFrame, warp_to_shape


@dataclass(frozen=True)
class RenderedFrames:
    """A batch of output frames.

    Attributes
    ----------
    frames : ndarray, shape (T, H, W, 3) uint8 BGR
    shapes : ndarray, shape (T, 82, 2)
        Synthesized landmarks in output pixels.
    colour_source : ndarray, shape (T,)
        Training frame (index into the model's training frames) that gave I and Q.
    """

    frames: np.ndarray
    shapes: np.ndarray
    colour_source: np.ndarray


def _sample_frame_columns(frame: ReferenceFrame, vectors: np.ndarray, coords: np.ndarray,
                          blur_sigma: float = 0.0) -> np.ndarray:
    """Resample texture vectors ``(n_pixels, m)`` of ``frame`` at ``coords`` (n, 2) -> ``(n, m)``.

    ``blur_sigma`` (pixels of ``frame``) low-passes each image first, for downsampling.
    """
    out = np.empty((len(coords), vectors.shape[1]), dtype=np.float32)
    mx = coords[:, 0].astype(np.float32).reshape(1, -1)
    my = coords[:, 1].astype(np.float32).reshape(1, -1)
    cols = 1024
    n = len(coords)
    rows = -(-n // cols)
    pad = rows * cols - n
    mx = np.pad(mx.ravel(), (0, pad)).reshape(rows, cols)
    my = np.pad(my.ravel(), (0, pad)).reshape(rows, cols)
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


class FrameRenderer:
    """Turns synthesized node parameters into video frames of the trained speaker.

    Parameters
    ----------
    model : HierfaceModel
    output_size : (width, height) or None
        Default: the training video's size.
    feather : float
        Width in training-video pixels of the blend at the face region's edge.
    hysteresis : float
        Of the colour source choice (see :class:`~hierface_core.appearance.colour.NearestSource`).
    photometric_alpha : float
        Weight of the new frame in the exponential smoothing of the photometric scale and
        offset taken from the colour source (1: none); keeps brightness from flickering when
        the nearest training frame changes.
    background_frames : iterable of (frame (H, W, 3) uint8, pose (3,)), optional
        A moving background (``--background loop``); default the model's still frame.
    parent_approximation : bool
        False pastes each child of the root over the root's texture without the projection
        through the root's texture PCA: section 5's "obvious approach", kept to measure what
        parent-approximation removes (the seam step).
    """

    def __init__(self, model: HierfaceModel, *, output_size: tuple[int, int] | None = None,
                 feather: float = 4.0, hysteresis: float = 0.8, photometric_alpha: float = 0.2,
                 background_frames=None, parent_approximation: bool = True):
        self.model = model
        W, H = model.image_size
        self.output_size = tuple(output_size) if output_size else (W, H)
        ow, oh = self.output_size
        self.scale = np.array([ow / W, oh / H])
        self.feather = max(1.0, feather * float(self.scale.mean()))
        root = model.root
        self.root = root
        self._texture_basis = {}
        for name, node in model.nodes.items():
            tp = node.appearance.texture_pca
            self._texture_basis[name] = (tp.mean.astype(np.float32), tp.components.astype(np.float32))
        # Parent-approximation operators per child.
        self._paste = {}
        for spec in model.hierarchy.leaves_up():
            child = model.nodes[spec.name]
            pl = child.placement
            mean_c, P_c = self._texture_basis[spec.name]
            S_mean = _sample_frame_columns(child.appearance.frame, mean_c[:, None], pl.paste_source)[:, 0]
            S_P = _sample_frame_columns(child.appearance.frame, P_c, pl.paste_source)
            mean_p, P_p = self._texture_basis[spec.parent]
            self._paste[spec.name] = (pl.paste_pixels, S_mean, S_P, mean_p[pl.paste_pixels],
                                      np.ascontiguousarray(P_p[pl.paste_pixels]))
        self._sources = {name: NearestSource(node.train_params, hysteresis) for name, node in model.nodes.items()}
        # Chroma frame -> root frame (both hold the root mean shape, at different scales).
        # The render frame: the root's shape-free frame at the output's scale (fewer pixels to
        # reconstruct when the output is smaller than the training video).
        rf = root.appearance.frame
        self.parent_approximation = bool(parent_approximation)
        s_out = float(min(self.scale.min(), 1.0)) if parent_approximation else 1.0
        rname = model.hierarchy.root.name
        if s_out < 0.9:
            self.render_frame = ReferenceFrame.build(rf.shape, rf.triangles, scale=s_out)
            coords = self.render_frame.source_coordinates(rf.shape)
            mean_r, P_r = self._texture_basis[rname]
            sigma = 0.5 * (1.0 / s_out - 1.0)
            self._render_basis = (_sample_frame_columns(rf, mean_r[:, None], coords, sigma)[:, 0],
                                  _sample_frame_columns(rf, P_r, coords, sigma))
        else:
            self.render_frame = rf
            self._render_basis = self._texture_basis[rname]
        cf, rf = model.chroma_frame, self.render_frame
        A = np.c_[rf.shape - 0.5, np.ones(len(rf.shape))]
        sol, *_ = np.linalg.lstsq(A, cf.shape - 0.5, rcond=None)  # (3, 2): root px -> chroma px
        self._chroma_map = sol.T.astype(np.float64)  # (2, 3) for warpAffine with WARP_INVERSE_MAP
        self._chroma_cache: dict[int, np.ndarray] = {}
        self.photometric_alpha = float(photometric_alpha)
        self._photo_state: dict[str, tuple[float, float]] = {}
        self._background_iter = iter(background_frames) if background_frames is not None else None
        self._still = self._scaled_background(model.background)
        self._still_pose = model.background_pose

    def _photometric(self, name: str, scale: np.ndarray, offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exponentially smoothed photometric scale and offset (carried across batches), float32 (T,)."""
        a = self.photometric_alpha
        out_s, out_o = np.empty(len(scale), np.float32), np.empty(len(scale), np.float32)
        state = self._photo_state.get(name)
        for t in range(len(scale)):
            state = (scale[t], offset[t]) if state is None else (
                state[0] + a * (scale[t] - state[0]), state[1] + a * (offset[t] - state[1]))
            out_s[t], out_o[t] = state
        self._photo_state[name] = state
        return out_s, out_o

    def _chroma_image(self, source: int) -> np.ndarray:
        """I and Q of training frame ``source`` in the root's frame, ``(h, w, 2)`` float32 (cached)."""
        img = self._chroma_cache.get(source)
        if img is None:
            rw, rh = self.render_frame.size
            iq = self.model.chroma_frame.to_image(self.model.chroma[source].astype(np.float32))
            img = cv2.warpAffine(iq, self._chroma_map, (rw, rh), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                 borderMode=cv2.BORDER_REPLICATE)
            if len(self._chroma_cache) >= 16:
                self._chroma_cache.pop(next(iter(self._chroma_cache)))
            self._chroma_cache[source] = img
        return img

    def _scaled_background(self, frame: np.ndarray) -> np.ndarray:
        ow, oh = self.output_size
        if frame.shape[1] == ow and frame.shape[0] == oh:
            return frame
        return cv2.resize(frame, (ow, oh), interpolation=cv2.INTER_AREA)

    def reset(self) -> None:
        for src in self._sources.values():
            src.reset()
        self._photo_state.clear()

    def _next_background(self) -> tuple[np.ndarray, np.ndarray]:
        if self._background_iter is not None:
            try:
                frame, pose = next(self._background_iter)
                return self._scaled_background(frame), np.asarray(pose)
            except StopIteration:
                self._background_iter = None
        return self._still, self._still_pose

    def merged(self, params: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Merge the hierarchy for a batch.

        Returns
        -------
        shapes : (T, n_root_points, 2) aligned root shapes after the merge
        texture : (T, n_render_pixels) float32 root luminance (grey levels) in :attr:`render_frame`
        source : (T,) colour source frame per frame
        root_b : (T, n_g) root texture parameters after parent-approximation
        """
        model = self.model
        shapes, tex_b, scale, offset = {}, {}, {}, {}
        for name, node in model.nodes.items():
            c = np.atleast_2d(params[name])
            shapes[name] = node.appearance.shape(c)
            tex_b[name] = node.appearance.texture_params(c).astype(np.float32)
            src = self._sources[name](c)
            scale[name], offset[name] = self._photometric(name, node.train_scale[src], node.train_offset[src])
            if name == model.hierarchy.root.name:
                root_source = src
        pastes = []
        for spec in model.hierarchy.leaves_up():
            child, parent = model.nodes[spec.name], model.nodes[spec.parent]
            shapes[spec.parent] = child.placement.merge_shape(
                shapes[spec.parent], shapes[spec.name], parent.appearance.mean_shape, child.appearance.mean_shape)
            pixels, S_mean, S_P, mean_pp, P_pp = self._paste[spec.name]
            if not self.parent_approximation:
                child_grey = (S_mean + tex_b[spec.name] @ S_P.T) * scale[spec.name][:, None] \
                    + offset[spec.name][:, None]
                pastes.append((pixels, child_grey))
                continue
            child_grey = (S_mean + tex_b[spec.name] @ S_P.T) * scale[spec.name][:, None] + offset[spec.name][:, None]
            parent_grey = (mean_pp + tex_b[spec.parent] @ P_pp.T) * scale[spec.parent][:, None] \
                + offset[spec.parent][:, None]
            delta = (child_grey - parent_grey) / scale[spec.parent][:, None]
            tex_b[spec.parent] = tex_b[spec.parent] + delta @ P_pp
        rname = model.hierarchy.root.name
        mean_r, P_r = self._render_basis
        g = mean_r + tex_b[rname] @ P_r.T
        grey = g * scale[rname][:, None] + offset[rname][:, None]
        for pixels, child_grey in pastes:  # only without parent-approximation
            grey[:, pixels] = child_grey
        return shapes[rname], grey, root_source, tex_b[rname]

    def render(self, params: dict) -> RenderedFrames:
        """Render a batch: ``params`` maps node name to ``(T, n_c)``."""
        root = self.root
        shapes, grey, source, _ = self.merged(params)
        T = len(shapes)
        ow, oh = self.output_size
        rf = self.render_frame
        frames = np.empty((T, oh, ow, 3), dtype=np.uint8)
        out_shapes = np.empty((T,) + shapes.shape[1:])
        for t in range(T):
            background, pose_arr = self._next_background()
            pose = RigidTransform.from_array(pose_arr)
            mesh = with_ring(shapes[t][None], root.outline, root.spec.margin)[0]
            dest = pose(mesh) * self.scale
            out_shapes[t] = dest[: shapes.shape[1]]
            ref_bgr = yiq_planes_to_bgr(rf.to_image(grey[t]), self._chroma_image(int(source[t])))
            warped = warp_to_shape(ref_bgr, rf.shape, dest, rf.triangles, (ow, oh))
            frame = background.copy()
            self._composite(frame, warped)
            frames[t] = frame
        return RenderedFrames(frames, out_shapes, source)

    def _composite(self, frame: np.ndarray, warped) -> None:
        h, w = warped.mask.shape
        if h == 0 or w == 0:
            return
        x0, y0 = warped.origin
        f = self.feather
        k = int(2 * round(f) + 1)
        # Zero padding: the mesh touches its own bounding box, and OpenCV's default borders
        # would keep the edge rows opaque (a hard line along the top of the forehead).
        pad = k + 2
        alpha = np.pad(warped.mask.astype(np.float32), pad)
        # Erode by the blur's radius so the blend band lies wholly inside the mesh (outside it
        # the patch holds nothing).
        alpha = cv2.erode(alpha, np.ones((3, 3), np.uint8), iterations=k // 2 + 1)
        alpha = cv2.GaussianBlur(alpha, (k, k), f / 2)[pad:pad + h, pad:pad + w]
        region = frame[y0:y0 + h, x0:x0 + w]
        a = alpha[..., None]
        region[:] = (region * (1 - a) + warped.patch * a + 0.5).astype(np.uint8)
