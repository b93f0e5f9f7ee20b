"""A background that fits the synthesized face: no second jaw and cheek outline.

The root's synthesized shape is placed with the background frame's pose, which is rigid
(rotation and translation; section 4.1 keeps scale in the shape). So whatever the pose leaves
in the aligned shape (head turn, nod, size, and the jaw that speech moves) differs between the
synthesized face and the background frame's head. On the shared cnn2 clip (512x512, the face
about 230 pixels wide), with ``--background loop``, the background frame's face outline (jaw,
cheeks, brows) lies a mean of 3.1-3.4 pixels from the synthesized one. Per frame the largest gap
is 8-10 pixels (95th percentile); with the still frame the mean is 1.8-2.7. A best-fitting
similarity (scale included) removes only a third of that: the rest is non-rigid.

The root's margin ring then pastes the root texture's reconstruction of the neck and collar over
the gap. That reconstruction is softer and greyer than the real neck, so it shows as a band along
the jaw. The band's inner edge is the synthesized jaw; its outer edge is the feathered end of
the paste, where the real collar and the background's own jaw line take over. That band is the
"second outline", in both background modes.

The renderer uses two things together:

* :class:`OutlineWarp` warps the background frame so that its face outline moves onto the
  synthesized outline. It is a piecewise-affine warp of a mesh made of the outline, a copy of
  it pushed out by ``inner_margin`` that moves with it, and a ring pushed out by
  ``outer_margin`` that stays fixed. Between the two rings the neck, collar and hair deform
  smoothly; outside the fixed ring nothing changes.
* :func:`paste_mask` (with :func:`face_polygon`) limits the pasted face to the synthesized
  landmarks' own outline plus a small margin. The neck around it is then the warped
  background's, sharp and in place, not the texture model's.

Both are numpy and OpenCV, and deterministic. Per frame (CPU time, one thread) :class:`OutlineWarp`
costs about 0.6 ms at 256x256, 1.7 ms at 512x512 and 2.4 ms at 720x576, and :func:`paste_mask`
0.05 ms.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from hierface_core.appearance.warp import WarpResult, signed_areas, warp_maps

__all__ = ["OutlineWarp", "face_polygon", "paste_mask"]


def _ring(points: np.ndarray, centre: np.ndarray, margin: float) -> np.ndarray:
    """``points`` (k, 2) pushed away from ``centre`` (2,) by ``margin`` times their distance."""
    return points + margin * (points - centre)


def _affine_maps(src: np.ndarray, dst: np.ndarray, triangles: np.ndarray, size: tuple[int, int]
                 ) -> tuple[tuple[int, int], np.ndarray, np.ndarray] | None:
    """``cv2.remap`` maps ``(origin, mx, my)`` of the piecewise-affine warp taking mesh ``src`` (n, 2) onto
    ``dst`` (n, 2) over ``dst``'s bounding box clipped to ``size`` (w, h), the identity outside the mesh
    (:func:`~hierface_core.appearance.warp.warp_maps`); None for an empty box."""
    m = warp_maps(src, dst, triangles, size, identity_outside=True)
    if m.mx.size == 0:
        return None
    return m.origin, m.mx, m.my


@dataclass(frozen=True, eq=False)
class OutlineWarp:
    """Moves a frame's face outline onto another outline, the surroundings following smoothly.

    The mesh has ``1 + 3k`` points for an outline of ``k`` points (in order around the face):
    the outline's centroid, the outline, the outline pushed out by ``inner_margin`` (these move
    to the new outline's), and the outline pushed out by ``outer_margin`` (fixed, from the
    frame's own shape). Triangles: a fan from the centroid over the outline, then two bands of
    quads split in two. Inside the outline the displacement runs linearly from the centroid's
    to the outline's; out to the inner ring it is (nearly) the outline's; across the band
    between the rings it falls linearly to 0; outside the fixed ring it is 0. A move that
    would fold a triangle is scaled down (:meth:`meshes`).

    Attributes
    ----------
    outline : ndarray, shape (k,) int
        Indices of the outline points in a shape (the root's convex-hull vertices, in hull order).
    triangles : ndarray, shape (5k, 3) int
        Into the mesh of :meth:`meshes`.
    inner_margin, outer_margin : float
        Ring sizes as fractions of each outline point's distance from the outline's centroid.
    step : int
        Pixels between the samples of the displacement (see :meth:`maps`); 1: exact (the default).
    max_fold : float
        Of the displacement that would fold a triangle, the share allowed is found by halving
        (see :meth:`meshes`); this is the smallest share tried before giving up (identity).
    """

    outline: np.ndarray
    triangles: np.ndarray
    inner_margin: float = 0.12
    outer_margin: float = 0.6
    step: int = 1
    max_fold: float = 1.0 / 64

    @classmethod
    def build(cls, outline: np.ndarray, *, inner_margin: float = 0.12, outer_margin: float = 0.6,
              step: int = 1) -> "OutlineWarp":
        """The warp for outline indices ``outline`` (k,), ordered around the face (either direction).

        Parameters
        ----------
        outline : array_like, shape (k,) int, k >= 3
        inner_margin : float
            The ring that moves with the outline (the root's ``margin``, 0.12 by default, so that
            everything the root's mesh covers moves with it, shifted rather than stretched).
        outer_margin : float
            The fixed ring, larger than ``inner_margin``.
        step : int
            Of the displacement's samples (pixels), >= 1; 1 (default): the exact warp.
        """
        outline = np.asarray(outline, dtype=np.int64).ravel()
        k = len(outline)
        if k < 3:
            raise ValueError(f"an outline needs at least 3 points, got {k}")
        if not 0.0 <= inner_margin < outer_margin:
            raise ValueError(f"need 0 <= inner_margin < outer_margin, got {inner_margin}, {outer_margin}")
        if int(step) != step or step < 1:
            raise ValueError(f"step must be a whole number of pixels >= 1, got {step!r}")
        i = np.arange(k)
        j = (i + 1) % k
        c, o, r, f = 0, 1, 1 + k, 1 + 2 * k  # centroid, outline, inner ring, outer ring
        tris = [np.c_[np.full(k, c), o + i, o + j],
                np.c_[o + i, r + i, r + j], np.c_[o + i, r + j, o + j],
                np.c_[r + i, f + i, f + j], np.c_[r + i, f + j, r + j]]
        return cls(outline, np.concatenate(tris).astype(np.int64), float(inner_margin), float(outer_margin), int(step))

    @classmethod
    def for_model(cls, model, **kwargs) -> "OutlineWarp":
        """The warp of a :class:`~hierface_core.speech_appearance.model.HierfaceModel`'s root outline.

        The root's outline indices are node-local; the root holds every landmark, in template
        order, so they index the 82-point shapes too. ``inner_margin`` defaults to the root's
        margin and ``outer_margin`` to 0.6 (at least the inner one plus 0.3); other keywords as
        :meth:`build`.
        """
        root = model.root
        pts = np.asarray(root.spec.points)
        kwargs.setdefault("inner_margin", float(root.spec.margin))
        kwargs.setdefault("outer_margin", max(0.6, kwargs["inner_margin"] + 0.3))
        return cls.build(pts[np.asarray(root.outline)], **kwargs)

    def meshes(self, from_shape: np.ndarray, to_shape: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Source and destination meshes for moving ``from_shape``'s outline onto ``to_shape``'s.

        Parameters
        ----------
        from_shape, to_shape : ndarray, shape (n, 2)
            The frame's own landmarks and where its outline should go, in the frame's pixels.

        Returns
        -------
        src, dst : ndarray, shape (1 + 3k, 2)
        share : float
            The share of the displacement applied: 1, or less where the full move would fold
            a triangle (a destination outline outside or too near the fixed ring): halved
            until no triangle folds, 0 below :attr:`max_fold` (and for non-finite shapes:
            then ``dst`` is ``src``).
        """
        a = np.asarray(from_shape, dtype=np.float64)[self.outline]
        b = np.asarray(to_shape, dtype=np.float64)[self.outline]
        ca, cb = a.mean(0), b.mean(0)
        src = np.concatenate([ca[None], a, _ring(a, ca, self.inner_margin), _ring(a, ca, self.outer_margin)])
        # The moving part (centroid, outline, inner ring) of the destination; the outer ring is the source's.
        moved = np.concatenate([cb[None], b, _ring(b, cb, self.inner_margin)])
        n_move = len(moved)
        area = signed_areas(src, self.triangles)
        sign = np.sign(area.sum())
        share = 1.0
        while share >= self.max_fold:
            dst = src.copy()
            dst[:n_move] = src[:n_move] + share * (moved - src[:n_move])
            if np.all(sign * signed_areas(dst, self.triangles) > 0):
                return src, dst, share
            share *= 0.5
        return src, src.copy(), 0.0

    def maps(self, from_shape: np.ndarray, to_shape: np.ndarray, size: tuple[int, int]
             ) -> tuple[tuple[int, int], np.ndarray, np.ndarray] | None:
        """``cv2.remap`` maps of the warp over the fixed ring's bounding box (clipped to ``size`` (w, h)).

        The piecewise-affine displacement is evaluated on a grid :attr:`step` pixels apart
        (the maps of :func:`~hierface_core.appearance.warp.warp_maps`, on the mesh scaled by
        ``1 / step``), 0 outside the mesh, and interpolated bilinearly between (``cv2.resize``: its sample
        positions are the grid's). The displacement is continuous and piecewise linear, so the
        interpolation is off only near triangle edges: on the cnn2 clip's loop (displacements of
        3-9 pixels) by at most 0.3 pixel at ``step=2``, 0.7 at 4. It saves little: about 0.2 and
        0.4 ms at 512x512 against ``step=1``, the exact warp and the default.

        Returns
        -------
        origin : (x0, y0)
        mx, my : ndarray, shape (h, w) float32
            Absolute source coordinates (OpenCV pixel centres) of the box's pixels; the identity
            (exactly) wherever the displacement is 0. None if the box is empty or nothing moves.
        """
        src, dst, share = self.meshes(from_shape, to_shape)
        if share == 0.0 or np.abs(dst - src).max() < 1e-3:
            return None
        W, H = size
        st = int(self.step)
        if st <= 1:
            return _affine_maps(src, dst, self.triangles, (W, H))
        # Grid pixel X (OpenCV centre) stands for output pixel st * X + (st - 1) / 2: in landmark
        # coordinates (centres at i + 0.5) that is the mesh divided by st.
        coarse = _affine_maps(src / st, dst / st, self.triangles, (-(-W // st), -(-H // st)))
        if coarse is None:
            return None
        (X0, Y0), cx, cy = coarse
        hc, wc = cx.shape
        # The displacement in output pixels (0 outside the mesh: the coarse maps are the identity there).
        cx -= np.arange(X0, X0 + wc, dtype=np.float32)[None, :]
        cy -= np.arange(Y0, Y0 + hc, dtype=np.float32)[:, None]
        cx *= np.float32(st)
        cy *= np.float32(st)
        # Upsampled, output pixel x of the box reads grid position (x + 0.5) / st - 0.5: the grid's own.
        dx = cv2.resize(cx, (wc * st, hc * st), interpolation=cv2.INTER_LINEAR)
        dy = cv2.resize(cy, (wc * st, hc * st), interpolation=cv2.INTER_LINEAR)
        x0, y0 = X0 * st, Y0 * st
        w, h = min(wc * st, W - x0), min(hc * st, H - y0)
        if w <= 0 or h <= 0:
            return None
        dx = dx[:h, :w]
        dy = dy[:h, :w]
        dx += np.arange(x0, x0 + w, dtype=np.float32)[None, :]
        dy += np.arange(y0, y0 + h, dtype=np.float32)[:, None]
        return (x0, y0), dx, dy

    def __call__(self, frame: np.ndarray, from_shape: np.ndarray, to_shape: np.ndarray, *,
                 out: np.ndarray | None = None, interpolation: int = cv2.INTER_LINEAR) -> np.ndarray:
        """Warp ``frame`` so that its outline (``from_shape``) lies on ``to_shape``'s.

        Parameters
        ----------
        frame : ndarray, shape (H, W, C) or (H, W)
            Not modified (unless it is ``out``).
        from_shape, to_shape : ndarray, shape (n, 2)
            Landmarks in ``frame``'s pixels (x, y; pixel centres at ``i + 0.5``).
        out : ndarray like ``frame``, optional
            Written and returned (may be ``frame`` itself); default a new array.
        interpolation : OpenCV flag

        Returns
        -------
        ndarray like ``frame``
            Equal to ``frame`` (to the bit) outside the fixed ring grown by :attr:`step` pixels,
            and everywhere when the outlines coincide.

        Cost (CPU time, one thread): 1.7 ms at 512x512, where the fixed ring's box is about
        365 x 350 pixels (the maps 1.0 ms, one fixed-point remap 0.6); 2.4 ms at 720x576.
        """
        H, W = frame.shape[:2]
        if out is None:
            out = frame.copy()
        elif out is not frame:
            out[...] = frame
        maps = self.maps(from_shape, to_shape, (W, H))
        if maps is None:
            return out
        (x0, y0), mx, my = maps
        h, w = mx.shape
        # Fixed-point maps: cv2.remap's own rounding of float maps (1/32 pixel), twice as fast to apply.
        m1, m2 = cv2.convertMaps(mx, my, cv2.CV_16SC2)
        source = frame if out is not frame else frame.copy()
        region = out[y0:y0 + h, x0:x0 + w]
        warped = cv2.remap(source, m1, m2, interpolation, dst=region, borderMode=cv2.BORDER_REPLICATE)
        if warped is not region:
            region[...] = warped.reshape(region.shape)
        return out


def face_polygon(shape: np.ndarray, outline: np.ndarray, margin: float = 0.03) -> np.ndarray:
    """The face's outline ``(k, 2)``: ``shape``'s outline points pushed away from their centroid by
    ``margin`` times their distance (as the margin ring, :func:`~hierface_core.files.hierarchy.with_ring`;
    0: the outline itself).

    Parameters
    ----------
    shape : ndarray, shape (n, 2)
    outline : ndarray, shape (k,) int
        In order around the face (:attr:`OutlineWarp.outline`).
    margin : float, >= 0
    """
    pts = np.asarray(shape, dtype=np.float64)[np.asarray(outline)]
    return _ring(pts, pts.mean(0), float(margin))


def paste_mask(warped: WarpResult, polygon: np.ndarray) -> WarpResult:
    """``warped`` with its mask limited to ``polygon`` (``cv2.fillPoly``'s pixels: those whose centre
    lies inside, and the pixels the boundary crosses).

    For the renderer's composite: the face patch is kept where the synthesized face is (its
    outline pushed out by a small margin), not over the whole root mesh, when the background
    has been warped to fit it (:class:`OutlineWarp`).

    Parameters
    ----------
    warped : WarpResult
        The face patch (mask: its mesh's pixels).
    polygon : ndarray, shape (m, 2)
        Closed, in the output image's pixels (landmark coordinates, centres at ``i + 0.5``).

    Returns
    -------
    WarpResult
        Same patch and origin, mask ``warped.mask & filled(polygon)``.
    """
    polygon = np.asarray(polygon, dtype=np.float64)
    if polygon.ndim != 2 or polygon.shape[0] < 3 or polygon.shape[1] != 2:
        raise ValueError(f"a polygon must be (m >= 3, 2) points, got shape {polygon.shape}")
    h, w = warped.mask.shape
    if h == 0 or w == 0:
        return warped
    x0, y0 = warped.origin
    inside = np.zeros((h, w), np.uint8)
    shift = 4
    pts = np.round((polygon - 0.5 - [x0, y0]) * (1 << shift)).astype(np.int32)
    cv2.fillPoly(inside, [pts], 1, cv2.LINE_8, shift)
    return WarpResult(warped.patch, warped.mask & inside.astype(bool), warped.origin)
