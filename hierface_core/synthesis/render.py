"""Output frames: hierarchy merge, colour, warp to the synthesized shape, composite.

For a batch of frames' node parameters (from :mod:`hierface_core.synthesis.predict`):

1. every node's shape (eq 1) and texture parameters (eq 2);
2. children merge into parents, deepest first (section 5): the shape by offsets from the
   child's mean, the texture by parent-approximation, both in
   :mod:`hierface_core.synthesis.parent_approximation`;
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
from hierface_core.synthesis.parent_approximation import ParentApproximation, sample_frame_columns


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
        self._merge = ParentApproximation(model, approximate=parent_approximation)
        self._sources = {name: NearestSource(node.train_params, hysteresis) for name, node in model.nodes.items()}
        # Chroma frame -> root frame (both hold the root mean shape, at different scales).
        # The render frame: the root's shape-free frame at the output's scale (fewer pixels to
        # reconstruct when the output is smaller than the training video).
        rf = root.appearance.frame
        s_out = float(min(self.scale.min(), 1.0)) if parent_approximation else 1.0
        tp = root.appearance.texture_pca
        mean_r, P_r = tp.mean.astype(np.float32), tp.components.astype(np.float32)
        if s_out < 0.9:
            self.render_frame = ReferenceFrame.build(rf.shape, rf.triangles, scale=s_out)
            coords = self.render_frame.source_coordinates(rf.shape)
            sigma = 0.5 * (1.0 / s_out - 1.0)
            self._render_basis = (sample_frame_columns(rf, mean_r[:, None], coords, sigma)[:, 0],
                                  sample_frame_columns(rf, P_r, coords, sigma))
        else:
            self.render_frame = rf
            self._render_basis = (mean_r, P_r)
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
        merged = self._merge.merge(shapes, tex_b, scale, offset)
        rname = model.hierarchy.root.name
        mean_r, P_r = self._render_basis
        g = mean_r + merged.texture_params @ P_r.T
        grey = g * scale[rname][:, None] + offset[rname][:, None]
        for pixels, child_grey in merged.pastes:  # only without parent-approximation
            grey[:, pixels] = child_grey
        return merged.shape, grey, root_source, merged.texture_params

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
