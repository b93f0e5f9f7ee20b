"""Triangulation and piecewise-affine warps (shape-free textures and back).

Two directions, both built on :func:`cv2.remap`:

* **image -> reference frame** (training): the destination is a node's mean shape,
  fixed, so every pixel's triangle and barycentric coordinates are computed once in a
  :class:`ReferenceFrame`; per frame only the source coordinates change
  (``bary @ source_points``), and one ``remap`` samples the texture vector.
* **reference frame -> new shape** (synthesis): the destination changes every frame,
  so :func:`warp_to_shape` rasterises the destination triangles' labels with
  ``cv2.fillConvexPoly`` over the shape's bounding box, maps each pixel back through
  its triangle's affine transform (coefficients looked up by label with ``cv2.LUT``)
  and samples with one ``remap``. Nothing is cached between calls; this is what the
  benchmark measures against scikit-image.

Coordinates follow the project's convention (origin at the top-left pixel's corner);
OpenCV's pixel centres sit at integer coordinates, hence the 0.5 shifts below.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

_SHIFT = 4  # sub-pixel bits for rasterisation
_REMAP_COLS = 1024  # cv2.remap needs maps narrower than 32767 columns

#: Interpolation of every warp (training's sampling, rendering): bilinear, the paper's era's choice and the
#: cheapest; bicubic keeps more of the texture's detail through the two warps a frame goes through.
INTERPOLATIONS = {"linear": cv2.INTER_LINEAR, "cubic": cv2.INTER_CUBIC}


def signed_areas(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Twice the signed area of each triangle ``(m,)`` of ``points`` (n, 2): positive when counter-clockwise in
    image coordinates (x right, y down) as :func:`triangulate` orients them."""
    a, b, c = points[triangles[:, 0]], points[triangles[:, 1]], points[triangles[:, 2]]
    return (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])


def _segments_cross(p, q, r, s) -> bool:
    """Whether segments p-q and r-s cross at a point inside both (not at an end)."""
    def orient(a, b, c):
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    d1, d2, d3, d4 = orient(p, q, r), orient(p, q, s), orient(r, s, p), orient(r, s, q)
    return d1 * d2 < 0 and d3 * d4 < 0


def _insert_edge(tri: list[list[int]], pts: np.ndarray, a: int, b: int) -> None:
    """Flip edges of ``tri`` (in place) until ``a``-``b`` is an edge of it (Lawson's flips for one constraint)."""
    for _ in range(4 * len(tri)):
        if any(a in t and b in t for t in tri):
            return
        for i, t in enumerate(tri):
            for c, d in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])):
                if a in (c, d) or b in (c, d) or not _segments_cross(pts[a], pts[b], pts[c], pts[d]):
                    continue
                j = next((j for j, u in enumerate(tri) if j != i and c in u and d in u), None)
                if j is None:
                    continue
                e = next(v for v in t if v not in (c, d))
                f = next(v for v in tri[j] if v not in (c, d))
                if not _segments_cross(pts[e], pts[f], pts[c], pts[d]):
                    continue          # the quad is not convex here: try another crossing edge
                tri[i], tri[j] = [e, f, c], [f, e, d]
                break
            else:
                continue
            break
        else:
            return                    # no flippable crossing edge: leave it


def triangulate(points: np.ndarray, *, min_angle_deg: float = 0.5,
                contours: tuple[tuple[int, ...], ...] = ()) -> np.ndarray:
    """Delaunay triangles of ``points`` (n, 2) as ``(m, 3)`` int indices.

    Near-degenerate slivers on the hull (any angle below ``min_angle_deg``) are dropped;
    triangles are oriented counter-clockwise in image coordinates. Each closed ``contour`` (point
    indices in order) becomes edges of the triangulation (edge flips), so that no triangle crosses
    it: the inner lips' contour, whose lens closes to a line when the mouth shuts, must not share a
    triangle with the lip around it (that triangle, squeezed, samples the lip into the lip line).
    """
    from scipy.spatial import Delaunay  # here: scipy.spatial costs 0.3 s to import, which a project's
                                             # readers (the app, a saver) would pay for no triangle

    pts = np.asarray(points, dtype=np.float64)
    tri = Delaunay(pts).simplices.astype(np.int64)
    if contours:
        lst = tri.tolist()
        for contour in contours:
            for a, b in zip(contour, contour[1:] + contour[:1]):
                _insert_edge(lst, pts, int(a), int(b))
        tri = np.array(lst, dtype=np.int64)
    cross = signed_areas(pts, tri)
    tri[cross < 0] = tri[cross < 0][:, [0, 2, 1]]

    def angles(p, q, r):
        u, v = q - p, r - p
        cosang = (u * v).sum(1) / (np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1) + 1e-12)
        return np.degrees(np.arccos(np.clip(cosang, -1, 1)))

    a, b, c = pts[tri[:, 0]], pts[tri[:, 1]], pts[tri[:, 2]]
    min_ang = np.minimum(np.minimum(angles(a, b, c), angles(b, c, a)), angles(c, a, b))
    return np.ascontiguousarray(tri[min_ang >= min_angle_deg])


def triangle_affines(src: np.ndarray, dst: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Affine maps taking each destination triangle onto its source triangle.

    Parameters
    ----------
    src, dst : ndarray, shape (n, 2)
    triangles : ndarray, shape (m, 3)

    Returns
    -------
    ndarray, shape (m, 2, 3)
        ``A[t] @ [x, y, 1]`` maps a point of destination triangle t into the source.
    """
    d = dst[triangles]  # (m, 3, 2)
    s = src[triangles]
    dh = np.concatenate([d, np.ones(d.shape[:2] + (1,))], axis=2)  # (m, 3, 3)
    det = np.linalg.det(dh)
    ok = np.abs(det) > 1e-12
    # Solve dh @ X = s for X (3, 2): A = X.T (each system on its own: the same result batched or not)
    if ok.all():
        return np.ascontiguousarray(np.linalg.solve(dh, s).transpose(0, 2, 1))
    out = np.zeros((len(triangles), 2, 3))
    out[ok] = np.linalg.solve(dh[ok], s[ok]).transpose(0, 2, 1)
    return out


def raster_labels(points_cv: np.ndarray, triangles: np.ndarray, x0: int, y0: int,
                   w: int, h: int, *, dtype=np.int32) -> np.ndarray:
    """``(h, w)`` image of triangle index + 1 (0 outside), for OpenCV-centred points.

    ``dtype`` int32, or uint8 when there are fewer than 256 triangles (what :func:`warp_maps`
    looks up with ``cv2.LUT``); the labels are the same either way. Where triangles share
    pixels (their common edges) the larger triangle's label wins (the triangles are drawn from the
    smallest up, ties in index order): the fill claims every pixel a triangle touches, and a sliver
    (a closed mouth's lens) would map the pixels it touches but does not hold far out of its source
    triangle, specks of skin along the lip line.
    """
    if np.dtype(dtype) == np.uint8 and len(triangles) > 255:
        raise ValueError(f"{len(triangles)} triangles do not fit uint8 labels")
    labels = np.zeros((h, w), dtype=dtype)
    # Far-off or non-finite points (a damaged model) are held a few image sizes out, inside int32's range
    # once shifted; any point of a sane shape is untouched.
    reach = 4.0 * max(w, h) + 16.0
    rel = np.clip(np.nan_to_num(np.asarray(points_cv, dtype=np.float64) - [x0, y0], nan=0.0), -reach, reach)
    tri = np.asarray(triangles, dtype=np.intp)
    fixed = np.round(rel * (1 << _SHIFT)).astype(np.int32)
    corners = fixed[tri]  # (m, 3, 2)
    fill = cv2.fillConvexPoly
    area = np.abs(signed_areas(fixed.astype(np.float64), tri))
    for t in np.argsort(area, kind="stable").tolist():
        fill(labels, corners[t], t + 1, cv2.LINE_8, _SHIFT)
    return labels


@dataclass(frozen=True, eq=False)
class ReferenceFrame:
    """The shape-free frame of one node: its mean shape placed in a small image.

    Attributes
    ----------
    shape : ndarray, shape (n_points, 2)
        The mean shape in this frame's pixel coordinates.
    triangles : ndarray, shape (m, 3)
    size : (width, height)
    pixels : ndarray, shape (n_pixels,)
        Flat indices (row-major in ``(height, width)``) of the pixels inside the mesh:
        the order of every texture vector of this node.
    pixel_triangle : ndarray, shape (n_pixels,)
    barycentric : ndarray, shape (n_pixels, 3) float32
    pad_pixels, pad_sources : ndarray, shape (n_pad,)
        A 2-pixel ring outside the mesh and, for each, the nearest mesh pixel, so that
        bilinear sampling at the mesh edge never reads undefined pixels.
    """

    shape: np.ndarray
    triangles: np.ndarray
    size: tuple[int, int]
    pixels: np.ndarray
    pixel_triangle: np.ndarray
    barycentric: np.ndarray
    pad_pixels: np.ndarray
    pad_sources: np.ndarray

    #: The arrays a frame is stored as (``PREFIX.NAME`` in a model's ``arrays.npz``).
    ARRAY_NAMES = ("shape", "triangles", "size", "pixels", "pixel_triangle", "barycentric", "pad_pixels",
                   "pad_sources")

    def to_arrays(self, prefix: str) -> dict[str, np.ndarray]:
        """The frame as named arrays ``{prefix}.{name}`` (:attr:`ARRAY_NAMES`) for an ``.npz``."""
        return {f"{prefix}.{name}": (np.array(self.size) if name == "size" else getattr(self, name))
                for name in self.ARRAY_NAMES}

    @classmethod
    def from_arrays(cls, arrays, prefix: str) -> "ReferenceFrame":
        """The frame stored by :meth:`to_arrays` (KeyError when an array is missing)."""
        a = {name: arrays[f"{prefix}.{name}"] for name in cls.ARRAY_NAMES}
        a["size"] = tuple(int(v) for v in a["size"])
        return cls(**a)

    @property
    def n_pixels(self) -> int:
        return int(self.pixels.shape[0])

    @property
    def mask(self) -> np.ndarray:
        """``(height, width)`` bool image of the mesh interior."""
        w, h = self.size
        m = np.zeros(h * w, dtype=bool)
        m[self.pixels] = True
        return m.reshape(h, w)

    @classmethod
    def build(cls, mean_shape: np.ndarray, triangles: np.ndarray, *, scale: float = 1.0,
              margin: int = 3) -> "ReferenceFrame":
        """Place ``mean_shape`` (any coordinates) at ``scale`` with a ``margin`` and rasterise it."""
        pts = np.asarray(mean_shape, dtype=np.float64) * scale
        pts = pts - pts.min(axis=0) + margin
        w, h = (np.ceil(pts.max(axis=0)).astype(int) + margin).tolist()
        labels = raster_labels(pts - 0.5, triangles, 0, 0, w, h).ravel()
        pixels = np.flatnonzero(labels).astype(np.int64)
        tri_of = (labels[pixels] - 1).astype(np.int64)
        ys, xs = np.divmod(pixels, w)
        centres = np.stack([xs + 0.5, ys + 0.5], axis=1)
        bary = _barycentric(centres, pts[triangles[tri_of]])
        # Padding ring: nearest mesh pixel for pixels within 2 px outside the mesh.
        inside = np.zeros(h * w, dtype=np.uint8)
        inside[pixels] = 1
        inside = inside.reshape(h, w)
        ring = (cv2.dilate(inside, np.ones((5, 5), np.uint8)) > 0) & (inside == 0)
        from scipy.ndimage import distance_transform_edt

        _, (iy, ix) = distance_transform_edt(inside == 0, return_indices=True)
        pad = np.flatnonzero(ring.ravel())
        pad_src = (iy.ravel()[pad] * w + ix.ravel()[pad]).astype(np.int64)
        return cls(pts, np.asarray(triangles, np.int64), (int(w), int(h)), pixels, tri_of,
                   bary.astype(np.float32), pad.astype(np.int64), pad_src)

    def source_coordinates(self, image_shape: np.ndarray) -> np.ndarray:
        """Where each reference pixel comes from in an image whose shape is ``image_shape``.

        Returns ``(n_pixels, 2)`` float32 in OpenCV pixel-centre coordinates.
        """
        corners = np.asarray(image_shape, dtype=np.float32)[self.triangles[self.pixel_triangle]]  # (P, 3, 2)
        return np.einsum("pk,pkd->pd", self.barycentric, corners) - np.float32(0.5)

    def sample(self, image: np.ndarray, image_shape: np.ndarray, interpolation: int = cv2.INTER_LINEAR) -> np.ndarray:
        """Shape-free texture of ``image`` whose landmarks are ``image_shape``.

        Parameters
        ----------
        image : ndarray, shape (H, W) or (H, W, C)
        image_shape : ndarray, shape (n_points, 2)
        interpolation : int
            OpenCV interpolation flag (:data:`INTERPOLATIONS`).

        Returns
        -------
        ndarray, shape (n_pixels,) or (n_pixels, C), dtype of ``image`` (float32 for floats)
        """
        xy = self.source_coordinates(image_shape)
        n = self.n_pixels
        rows = -(-n // _REMAP_COLS)
        maps = np.zeros((2, rows * _REMAP_COLS), dtype=np.float32)
        maps[:, :n] = xy.T
        mx = maps[0].reshape(rows, _REMAP_COLS)
        my = maps[1].reshape(rows, _REMAP_COLS)
        out = cv2.remap(image, mx, my, interpolation, borderMode=cv2.BORDER_REPLICATE)
        return out.reshape((rows * _REMAP_COLS,) + image.shape[2:])[:n]

    def to_image(self, texture: np.ndarray, *, fill: float = 0.0) -> np.ndarray:
        """Scatter a texture vector ``(n_pixels[, C])`` into the ``(h, w[, C])`` frame (edge-padded)."""
        w, h = self.size
        tex = np.asarray(texture)
        flat = np.full((h * w,) + tex.shape[1:], fill, dtype=tex.dtype)
        flat[self.pixels] = tex
        flat[self.pad_pixels] = flat[self.pad_sources]
        return flat.reshape((h, w) + tex.shape[1:])


def _barycentric(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Barycentric coordinates ``(n, 3)`` of points ``(n, 2)`` in triangles ``(n, 3, 2)``."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    v0, v1, v2 = b - a, c - a, p - a
    d00 = (v0 * v0).sum(1)
    d01 = (v0 * v1).sum(1)
    d11 = (v1 * v1).sum(1)
    d20 = (v2 * v0).sum(1)
    d21 = (v2 * v1).sum(1)
    den = d00 * d11 - d01 * d01
    den[np.abs(den) < 1e-12] = 1e-12
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    return np.stack([1 - v - w, v, w], axis=1)


@dataclass(frozen=True)
class WarpResult:
    """A warped patch placed in an output image.

    Attributes
    ----------
    patch : ndarray, shape (h, w) or (h, w, C)
    mask : ndarray, shape (h, w) bool
        Pixels covered by the destination mesh.
    origin : (x0, y0)
        Top-left pixel of the patch in the output image.
    """

    patch: np.ndarray
    mask: np.ndarray
    origin: tuple[int, int]


@dataclass(frozen=True, eq=False)
class WarpMaps:
    """Where each output pixel of a piecewise-affine warp reads the source.

    Attributes
    ----------
    mx, my : ndarray, shape (h, w) float32
        Source x and y of each pixel of the destination mesh's bounding box (``cv2.remap`` maps).
    mask : ndarray, shape (h, w) bool
        Pixels covered by the destination mesh.
    origin : (x0, y0)
        Top-left pixel of the box in the output image.
    """

    mx: np.ndarray
    my: np.ndarray
    mask: np.ndarray
    origin: tuple[int, int]

    def apply(self, source: np.ndarray, interpolation: int = cv2.INTER_LINEAR) -> WarpResult:
        """Warp ``source`` (H, W[, C]) with these maps."""
        if self.mask.size == 0:
            empty = np.zeros((0, 0) + source.shape[2:], source.dtype)
            return WarpResult(empty, self.mask, self.origin)
        patch = cv2.remap(source, self.mx, self.my, interpolation, borderMode=cv2.BORDER_REPLICATE)
        return WarpResult(patch, self.mask, self.origin)


def warp_maps(source_shape: np.ndarray, dest_shape: np.ndarray, triangles: np.ndarray,
              output_size: tuple[int, int], *, identity_outside: bool = False) -> WarpMaps:
    """The maps of the piecewise-affine warp from ``source_shape`` onto ``dest_shape`` (see :func:`warp_to_shape`).

    Reuse them while the destination does not change (one ``cv2.remap`` per image then). The maps
    cover ``dest_shape``'s bounding box inside the output; a pixel outside every triangle maps off the
    source, or (``identity_outside``) onto itself, so that a remap leaves it as it was.
    """
    dst = np.asarray(dest_shape, dtype=np.float64) - 0.5
    src = np.asarray(source_shape, dtype=np.float64) - 0.5
    W, H = output_size
    x0 = max(int(np.floor(dst[:, 0].min())), 0)
    y0 = max(int(np.floor(dst[:, 1].min())), 0)
    x1 = min(int(np.ceil(dst[:, 0].max())) + 1, W)
    y1 = min(int(np.ceil(dst[:, 1].max())) + 1, H)
    w, h = max(x1 - x0, 0), max(y1 - y0, 0)
    if w == 0 or h == 0:
        none = np.zeros((0, 0), np.float32)
        return WarpMaps(none, none, np.zeros((0, 0), bool), (x0, y0))
    m = len(triangles)
    A = triangle_affines(src, dst, triangles).astype(np.float32)  # (m, 2, 3)
    # Per-pixel affine coefficients via a lookup table of triangle index (0 = outside).
    lut = np.zeros((max(m + 1, 256), 6), dtype=np.float32)
    lut[1:m + 1] = A.reshape(-1, 6)
    # outside the mesh: the pixel itself, or a point off the source
    lut[0] = (1, 0, 0, 0, 1, 0) if identity_outside else (0, 0, -10, 0, 0, -10)
    xs = np.arange(x0, x0 + w, dtype=np.float32)[None, :]
    ys = np.arange(y0, y0 + h, dtype=np.float32)[:, None]
    if m <= 255:
        # uint8 labels and one cv2.LUT per coefficient: the (h, w, 6) gather below, several times faster.
        # The same float32 operations in the same order, so the same maps to the bit.
        labels = raster_labels(dst, triangles, x0, y0, w, h, dtype=np.uint8)
        table = np.ascontiguousarray(lut[:256].T)  # (6, 256)
        scratch = np.empty((h, w), np.float32)
        maps = []
        for k in (0, 3):  # x, then y: c0 * x + c1 * y + c2
            out = cv2.LUT(labels, table[k])
            out *= xs
            term = cv2.LUT(labels, table[k + 1], dst=scratch)
            term *= ys
            out += term
            out += cv2.LUT(labels, table[k + 2], dst=scratch)
            maps.append(out)
        mx, my = maps
    else:
        labels = raster_labels(dst, triangles, x0, y0, w, h)
        coef = lut[labels]  # (h, w, 6)
        mx = coef[..., 0] * xs + coef[..., 1] * ys + coef[..., 2]
        my = coef[..., 3] * xs + coef[..., 4] * ys + coef[..., 5]
    return WarpMaps(mx, my, labels > 0, (x0, y0))


def warp_to_shape(source: np.ndarray, source_shape: np.ndarray, dest_shape: np.ndarray,
                  triangles: np.ndarray, output_size: tuple[int, int], *,
                  interpolation: int = cv2.INTER_LINEAR) -> WarpResult:
    """Piecewise-affine warp of ``source`` from ``source_shape`` onto ``dest_shape``.

    The map is built afresh on every call (the destination changes every frame); see
    :func:`warp_maps` to keep it.

    Parameters
    ----------
    source : ndarray, shape (Hs, Ws) or (Hs, Ws, C)
    source_shape, dest_shape : ndarray, shape (n, 2)
        Corresponding points in the source image and the output image.
    triangles : ndarray, shape (m, 3)
    output_size : (width, height) of the output image; the patch is clipped to it.

    Returns
    -------
    WarpResult
        Only the destination mesh's bounding box is computed and returned.
    """
    return warp_maps(source_shape, dest_shape, triangles, output_size).apply(source, interpolation)


def warp_image(source: np.ndarray, source_shape: np.ndarray, dest_shape: np.ndarray,
               triangles: np.ndarray, output_size: tuple[int, int], *, fill=0) -> np.ndarray:
    """Full-size piecewise-affine warp: ``(H, W[, C])`` image, ``fill`` outside the mesh."""
    W, H = output_size
    res = warp_to_shape(source, source_shape, dest_shape, triangles, output_size)
    out = np.full((H, W) + source.shape[2:], fill, dtype=source.dtype)
    x0, y0 = res.origin
    h, w = res.mask.shape
    if h and w:
        region = out[y0:y0 + h, x0:x0 + w]
        region[res.mask] = res.patch[res.mask]
    return out
