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
   the background frame's pose, and blended into the background with a feathered edge;
5. the background frame is first warped so that its own face outline (jaw, cheeks, brows)
   lies on the synthesized one, and the face is pasted only within that outline (plus
   :data:`PASTE_MARGIN`), so the neck and collar around it are the background's, not the
   texture model's: no second jaw line (:mod:`hierface_core.synthesis.background`).

Per frame the cost is what a live stream pays (``bench/bench_live.py``). So steps 1-3
run as one product of per-frame features with a fixed matrix when parent-approximation
allows (:class:`~hierface_core.synthesis.parent_approximation.LinearTextureMerge`), the
reference image is built in buffers kept between frames, and the feathered blend is
computed only where it is neither the face nor the background. All of it gives the
straightforward computation's frames to the bit, except the linear merge's float32
rounding: a pixel in about a million one grey level off.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from hierface_core.appearance.colour import NearestSource, yiq_image_to_bgr
from hierface_core.appearance.placement import with_ring
from hierface_core.appearance.procrustes import RigidTransform
from hierface_core.appearance.warp import INTERPOLATIONS, ReferenceFrame, warp_to_shape
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.synthesis.background import OutlineWarp, face_polygon, paste_mask
from hierface_core.synthesis.detail import DetailLayer
from hierface_core.synthesis.parent_approximation import ParentApproximation, sample_frame_columns

#: The pasted face ends at the synthesized outline pushed out by this fraction of each outline point's distance
#: from the centroid (3-4 pixels at the jaw on the 512x512 cnn2 clip), when the background is fitted to it.
PASTE_MARGIN = 0.03

# The feathered alpha counts as opaque at or above this, as clear at or below _CLEAR (see _composite).
_OPAQUE = np.float32(1 - 1e-6)
_CLEAR = np.float32(1e-6)


def _times_transpose(K: np.ndarray, P: np.ndarray, block: int = 8192) -> np.ndarray:
    """``K @ P.T`` for ``K`` (D, n_g) and a basis ``P`` (n_pixels, n_g): ``(D, n_pixels)`` float32.

    In float64, a block of pixels at a time (no float64 copy of the whole basis).
    """
    out = np.empty((K.shape[0], P.shape[0]), np.float32)
    for i in range(0, P.shape[0], block):
        out[:, i:i + block] = K @ P[i:i + block].astype(np.float64).T
    return out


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
    background_frames : iterable of (frame (H, W, 3) uint8, pose (3,)[, shape (82, 2)]), optional
        A moving background (``--background loop``); default the model's still frame. ``shape``:
        the frame's own landmarks in training-video pixels (None or absent: the frame is not fitted).
    parent_approximation : bool
        False pastes each child of the root over the root's texture without the projection
        through the root's texture PCA: section 5's "obvious approach", kept to measure what
        parent-approximation removes (the seam step).
    fit_background : bool
        Warp each background frame whose landmarks are known (the still frame's are
        ``model.train_shapes``) so that its face outline lies on the synthesized one, and paste
        the face only within it (:class:`~hierface_core.synthesis.background.OutlineWarp`,
        :func:`~hierface_core.synthesis.background.paste_mask`). False: the face's whole mesh,
        margin ring included, over the background as it is.

    A renderer carries state from batch to batch (colour source hysteresis, photometric
    smoothing) and reuses its per-frame buffers: one renderer per stream, one thread at a time.
    """

    def __init__(self, model: HierfaceModel, *, output_size: tuple[int, int] | None = None,
                 feather: float = 4.0, hysteresis: float = 0.8, photometric_alpha: float = 0.2,
                 background_frames=None, parent_approximation: bool = True, detail: bool = True,
                 fit_background: bool = True):
        self.model = model
        self._interpolation = INTERPOLATIONS[model.interpolation]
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
        # With parent-approximation a frame's root texture is mean + z (K P^T), z its merge features
        # (LinearTextureMerge): one product with fewer columns than P's when the nodes have fewer
        # appearance parameters in all than the root has texture modes, and no per-frame paste products.
        self._linear = None
        if parent_approximation:
            linear = self._merge.linear_texture_merge()
            if linear.n_features < tp.n_components:
                mean_r, P_r = self._render_basis
                self._linear = (linear, linear.K.astype(np.float32), _times_transpose(linear.K, P_r))
                self._render_basis = (mean_r, None)
        cf, rf = model.chroma_frame, self.render_frame
        A = np.c_[rf.shape - 0.5, np.ones(len(rf.shape))]
        sol, *_ = np.linalg.lstsq(A, cf.shape - 0.5, rcond=None)  # (3, 2): root px -> chroma px
        self._chroma_map = sol.T.astype(np.float64)  # (2, 3) for warpAffine with WARP_INVERSE_MAP
        # Colour source -> its YIQ image of the render frame (see _yiq_image), least recently used first.
        self._yiq_cache: dict[int, np.ndarray] = {}
        # The reference image's BGR, float32 then uint8, (rh, rw, 3): buffers reused every frame.
        rw, rh = self.render_frame.size
        self._bgr_float = np.empty((rh, rw, 3), np.float32)
        self._bgr = np.empty((rh, rw, 3), np.uint8)
        self.photometric_alpha = float(photometric_alpha)
        self._photo_state: dict[str, tuple[float, float]] = {}
        self._background_iter = iter(background_frames) if background_frames is not None else None
        self._still = self._scaled_background(model.background)
        self._still_pose = model.background_pose
        self._still_shape = None
        self._outline_warp = None
        if fit_background and model.train_shapes is not None:
            self._outline_warp = OutlineWarp.for_model(model)
            # the still frame is the training frame whose root pose it keeps (from the model's arrays, not its info)
            k = int(np.argmin(np.abs(np.asarray(model.train_poses) - model.background_pose).sum(1)))
            self._still_shape = np.asarray(model.train_shapes[k], dtype=np.float64)
        self._detail = DetailLayer(model, self.render_frame) if detail else None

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
        """I and Q of training frame ``source`` in the render frame, ``(rh, rw, 2)`` float32."""
        rw, rh = self.render_frame.size
        iq = self.model.chroma_frame.to_image(self.model.chroma[source].astype(np.float32))
        return cv2.warpAffine(iq, self._chroma_map, (rw, rh), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                              borderMode=cv2.BORDER_REPLICATE)

    def _yiq_image(self, source: int) -> np.ndarray:
        """The render frame's YIQ image for colour source ``source``: ``(rh, rw, 3)`` float32, cached (16 sources).

        Channels 1 and 2 are :meth:`_chroma_image` (the source's I and Q). Channel 0 is 0 where
        :meth:`_reference_bgr` does not write it, and there holds the last frame's Y.
        """
        img = self._yiq_cache.pop(source, None)
        if img is None:
            rw, rh = self.render_frame.size
            img = np.zeros((rh, rw, 3), np.float32)
            # I, Q into channels 1, 2 (OpenCV: a numpy strided copy takes twice as long). Warping
            # (0, I, Q) as one 3-channel image would be quicker still, but OpenCV's 3-channel
            # bilinear sums differ from its 2-channel ones in the last bit.
            cv2.mixChannels([self._chroma_image(source)], [img], [0, 1, 1, 2])
            if len(self._yiq_cache) >= 16:
                self._yiq_cache.pop(next(iter(self._yiq_cache)))
        self._yiq_cache[source] = img  # (re)inserted last: the most recently used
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
        if self._detail is not None:
            self._detail.reset()

    def _next_background(self) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """The next background frame (output size), its pose (3,) and its landmarks (82, 2) in output
        pixels, or None when unknown."""
        if self._background_iter is not None:
            try:
                item = next(self._background_iter)
                shape = item[2] if len(item) > 2 else None
                if shape is not None:
                    shape = np.asarray(shape, dtype=np.float64) * self.scale
                return self._scaled_background(item[0]), np.asarray(item[1]), shape
            except StopIteration:
                self._background_iter = None
        shape = self._still_shape * self.scale if self._still_shape is not None else None
        return self._still, self._still_pose, shape

    def merged(self, params: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Merge the hierarchy for a batch.

        Returns
        -------
        shapes : (T, n_root_points, 2) aligned root shapes after the merge
        texture : (T, n_render_pixels) float32 root luminance (grey levels) in :attr:`render_frame`
        source : (T,) colour source frame per frame
        root_b : (T, n_g) float32 root texture parameters after parent-approximation

        With parent-approximation the texture comes from the linear form of the merge
        (:class:`~hierface_core.synthesis.parent_approximation.LinearTextureMerge`) when that
        has fewer columns, else from :meth:`ParentApproximation.merge` and eq 2; the two agree
        to float32 rounding (about 1e-4 grey levels).
        """
        model = self.model
        rname = model.hierarchy.root.name
        shapes, c_all, tex_b, scale, offset, sources = {}, {}, {}, {}, {}, {}
        for name, node in model.nodes.items():
            c = c_all[name] = np.atleast_2d(params[name])
            shapes[name] = node.appearance.shape(c)
            if self._linear is None:
                tex_b[name] = node.appearance.texture_params(c).astype(np.float32)
            src = sources[name] = self._sources[name](c)
            scale[name], offset[name] = self._photometric(name, node.train_scale[src], node.train_offset[src])
            if name == rname:
                root_source = src
        mean_r, P_r = self._render_basis
        if self._linear is not None:
            linear, K, KP = self._linear
            shape, pastes = self._merge.merge(shapes).shape, []
            z = linear.features(c_all, scale, offset)
            texture_params = z @ K
            grey = z @ KP  # = texture_params @ P_r.T, to float32 rounding
        else:
            merged = self._merge.merge(shapes, tex_b, scale, offset)
            shape, texture_params, pastes = merged.shape, merged.texture_params, merged.pastes
            grey = texture_params @ P_r.T
        # eq 2 and the photometric scale and offset, in place in the one (T, n_render_pixels) array
        grey += mean_r
        grey *= scale[rname][:, None]
        grey += offset[rname][:, None]
        if self._detail:
            self._detail.add(grey, sources)
        for pixels, child_grey in pastes:  # only without parent-approximation
            grey[:, pixels] = child_grey
        return shape, grey, root_source, texture_params

    def render(self, params: dict) -> RenderedFrames:
        """Render a batch: ``params`` maps node name to ``(T, n_c)``."""
        root = self.root
        shapes, grey, source, _ = self.merged(params)
        T = len(shapes)
        ow, oh = self.output_size
        rf = self.render_frame
        frames = np.empty((T, oh, ow, 3), dtype=np.uint8)
        out_shapes = np.empty((T,) + shapes.shape[1:])
        n = shapes.shape[1]
        for t in range(T):
            background, pose_arr, bg_shape = self._next_background()
            pose = RigidTransform.from_array(pose_arr)
            mesh = with_ring(shapes[t][None], root.outline, root.spec.margin)[0]
            dest = pose(mesh) * self.scale
            out_shapes[t] = dest[:n]
            ref_bgr = self._reference_bgr(grey[t], int(source[t]))
            warped = warp_to_shape(ref_bgr, rf.shape, dest, rf.triangles, (ow, oh),
                                   interpolation=self._interpolation)
            if self._outline_warp is not None and bg_shape is not None:
                # The background's face outline onto the synthesized one, then the face within it only.
                self._outline_warp(background, bg_shape, dest[:n], out=frames[t])
                warped = paste_mask(warped, face_polygon(dest[:n], self._outline_warp.outline, PASTE_MARGIN))
            else:
                frames[t] = background
            self._composite(frames[t], warped)
        return RenderedFrames(frames, out_shapes, source)

    def _reference_bgr(self, grey: np.ndarray, source: int) -> np.ndarray:
        """Root luminance ``grey`` (n_render_pixels,) with the I and Q of training frame ``source``.

        Returns the ``(rh, rw, 3)`` uint8 BGR image of :attr:`render_frame`: what
        ``yiq_planes_to_bgr(render_frame.to_image(grey), self._chroma_image(source))`` gives, to
        the bit, made in buffers kept from frame to frame (overwritten by the next call): Y goes
        into channel 0 of the source's cached YIQ image (:meth:`_yiq_image`) at the mesh pixels
        and their padding ring, the pixels ``to_image`` writes (elsewhere it stays 0, its fill).
        """
        rf = self.render_frame
        yiq = self._yiq_image(source)
        flat = yiq.reshape(-1, 3)  # a view: the image is C-contiguous
        flat[rf.pixels, 0] = grey
        flat[rf.pad_pixels, 0] = flat[rf.pad_sources, 0]
        return yiq_image_to_bgr(yiq, out=self._bgr, scratch=self._bgr_float)

    def _feathered_alpha(self, mask: np.ndarray) -> np.ndarray:
        """Blend weight ``(h, w)`` float32 (C-contiguous) in [0, 1] of a patch whose mesh covers ``mask`` (h, w) bool.

        The mask eroded by the blur's radius, so the blend band lies wholly inside the mesh
        (outside it the patch holds nothing), then Gaussian-blurred over :attr:`feather` pixels.
        """
        h, w = mask.shape
        f = self.feather
        k = int(2 * round(f) + 1)
        # Zero padding: the mesh touches its own bounding box, and OpenCV's default borders
        # would keep the edge rows opaque (a hard line along the top of the forehead).
        pad = k + 2
        # The mask is 0/1, so eroding it as uint8 gives the float32 erosion's values (cheaper).
        m = cv2.copyMakeBorder(np.ascontiguousarray(mask).view(np.uint8), pad, pad, pad, pad,
                               cv2.BORDER_CONSTANT, value=0)
        m = cv2.erode(m, np.ones((3, 3), np.uint8), iterations=k // 2 + 1)
        alpha = cv2.GaussianBlur(m.astype(np.float32), (k, k), f / 2)
        return np.ascontiguousarray(alpha[pad:pad + h, pad:pad + w])

    def _composite(self, frame: np.ndarray, warped) -> None:
        """Blend ``warped`` (a :class:`~hierface_core.appearance.warp.WarpResult`, uint8 BGR patch)
        into ``frame`` (H, W, 3) uint8 C-contiguous, in place, through :meth:`_feathered_alpha`.

        Each pixel becomes ``floor(background * (1 - a) + patch * a + 0.5)`` in float32. Where
        ``a`` is within 1e-6 of 1 (most of the face: the blur's float32 sums) that is the patch's
        value and where it is within 1e-6 of 0 the background's, to the bit (the other term
        weighs under 3e-4 of a grey level against the 0.5 of rounding), so those pixels are
        copied or left and only the band between (about a tenth of the box) is computed.
        """
        h, w = warped.mask.shape
        if h == 0 or w == 0:
            return
        x0, y0 = warped.origin
        alpha = self._feathered_alpha(warped.mask)
        opaque = alpha >= _OPAQUE
        region = frame[y0:y0 + h, x0:x0 + w]
        copied = cv2.copyTo(warped.patch, opaque.view(np.uint8), region)  # writes into the view
        if copied is not region:
            region[...] = copied
        band = np.flatnonzero((alpha > _CLEAR) & ~opaque)  # flat indices in the (h, w) box
        a = alpha.ravel()[band][:, None]
        W = frame.shape[1]
        at = band + (band // w) * (W - w) + (y0 * W + x0)  # the same pixels' flat indices in the frame
        pixels = np.reshape(frame, (-1, 3), copy=False)
        background = np.take(pixels, at, axis=0)
        patch = np.take(np.reshape(warped.patch, (-1, 3)), band, axis=0)
        pixels[at] = (background * (1 - a) + patch * a + 0.5).astype(np.uint8)
