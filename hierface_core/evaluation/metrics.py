"""The figures of METRICS.md: lip-sync, annotation and seam measures, and the blocked folds.

One definition for every test, benchmark and report. ``P`` is the reference sequence
and ``Q`` the sequence being scored, both ``(n_frames, 82, 2)`` float64 pixel shapes in
the template order of :mod:`hierface_core.files.landmarks`; a frame without landmarks is
all-NaN and is left out of every per-frame average (frames are paired by index).

Conventions chosen here (METRICS.md leaves them open):

* **Lag sign.** ``r_open(Q, P, lag=k)`` correlates the opening of ``Q`` at frame
  ``t + k`` with that of ``P`` at frame ``t``; a positive ``k`` therefore undoes a ``Q``
  that runs ``k`` frames *late*. :func:`av_offset` uses the same sign: a positive
  offset means the video (the opening) is late relative to the speech energy.
* **Undefined correlations** (fewer than 3 usable frames, or a constant series, as
  for the mean-shape baseline) are ``nan``, silently.
* **Jitter** divides by the ``n - 1`` frame-to-frame transitions.
* **Speech distance** is the Frechet distance itself, i.e. the square *root* of the
  FID-style quantity ``||mu1 - mu2||^2 + Tr(C1 + C2 - 2 (C1 C2)^(1/2))``.
* **Seam step** pairs every pixel of the inner ring with its Euclidean-nearest pixel
  of the outer ring (see :func:`ring_step`).
"""

from __future__ import annotations

from typing import Sequence

import cv2
import numpy as np
from scipy import ndimage

from hierface_core.files.landmarks import LIP_POINTS, N_POINTS, interocular_distance, mouth_opening
from hierface_core.speech.distance import speech_distance

__all__ = [
    "iod",
    "opening",
    "lagged_correlation",
    "r_open",
    "lip_error",
    "point_error",
    "point_error_report",
    "opening_spread",
    "opening_amplitude",
    "lip_box",
    "mouth_sharpness_frames",
    "mouth_sharpness",
    "sharpness_ratio",
    "share_within",
    "ring_step",
    "seam_step",
    "speech_distance",
    "av_correlations",
    "av_offset",
    "jitter",
    "blocked_folds",
    "summarise_folds",
]

#: Fewest paired frames for which a correlation is reported.
MIN_CORRELATION_FRAMES = 3


def _shapes(a, name: str) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[1:] != (N_POINTS, 2):
        raise ValueError(f"{name} must be shapes of ({N_POINTS}, 2) points per frame, got array of shape {arr.shape}")
    return arr


def _pair(Q, P) -> tuple[np.ndarray, np.ndarray]:
    q, p = _shapes(Q, "Q"), _shapes(P, "P")
    if q.shape[0] != p.shape[0]:
        raise ValueError(f"Q has {q.shape[0]} frames but P has {p.shape[0]}; score the same frames")
    return q, p


# ----------------------------------------------------------------------------- geometry

def iod(P) -> np.ndarray:
    """Inter-ocular distance of each reference frame.

    Parameters
    ----------
    P : array_like, shape (n_frames, 82, 2) or (82, 2)

    Returns
    -------
    ndarray, shape (n_frames,)
        Distance between the centroids of points 37-44 (eye_left) and 45-52
        (eye_right); ``nan`` for frames without landmarks.
    """
    return interocular_distance(_shapes(P, "P"))


def opening(shapes) -> np.ndarray:
    """Inner-lip opening (distance between points 76 and 80) of each frame.

    Parameters
    ----------
    shapes : array_like, shape (n_frames, 82, 2) or (82, 2)

    Returns
    -------
    ndarray, shape (n_frames,)
    """
    return mouth_opening(_shapes(shapes, "shapes"))


# ----------------------------------------------------------------------------- correlation

def _pearson(a: np.ndarray, b: np.ndarray) -> float:
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < MIN_CORRELATION_FRAMES:
        return float("nan")
    a, b = a[ok], b[ok]
    # A constant series (to rounding) has no correlation: report nan without a warning.
    for s in (a, b):
        if np.ptp(s) <= 1e-12 * max(float(np.abs(s).max()), 1e-300):
            return float("nan")
    a = a - a.mean()
    b = b - b.mean()
    r = float(a @ b) / np.sqrt(float(a @ a) * float(b @ b))
    return float(np.clip(r, -1.0, 1.0))


def lagged_correlation(a, b, lag: int = 0) -> float:
    """Pearson correlation of ``a[t + lag]`` with ``b[t]`` over the frames both cover.

    Parameters
    ----------
    a, b : array_like, shape (n,)
        Series of the same length; frames where either is NaN are dropped.
    lag : int
        Positive: ``a`` is compared ``lag`` frames later than ``b`` (undoes an ``a``
        that runs late). The ``|lag|`` frames without a partner are dropped.

    Returns
    -------
    float
        In [-1, 1], or ``nan`` when fewer than 3 frames remain or a series is constant.
    """
    a = np.asarray(a, dtype=np.float64).ravel()
    b = np.asarray(b, dtype=np.float64).ravel()
    if a.shape != b.shape:
        raise ValueError(f"series of {a.size} and {b.size} frames cannot be correlated; give equal lengths")
    lag = int(lag)
    n = a.size
    if abs(lag) >= n:
        return float("nan")
    if lag >= 0:
        return _pearson(a[lag:], b[: n - lag])
    return _pearson(a[: n + lag], b[-lag:])


def r_open(Q, P, *, lag: int = 0) -> float:
    """r_open: Pearson correlation over frames of the openings of ``Q`` and ``P``.

    Parameters
    ----------
    Q, P : array_like, shape (n_frames, 82, 2)
        Scored and reference shapes of the same frames.
    lag : int
        Compare ``Q`` at frame ``t + lag`` with ``P`` at frame ``t``; a positive lag
        undoes a ``Q`` that is ``lag`` frames late. METRICS.md's figure is ``lag=0``.

    Returns
    -------
    float
        ``nan`` when undefined (a constant opening, e.g. the mean-shape baseline, or
        fewer than 3 frames where both are present).
    """
    q, p = _pair(Q, P)
    return lagged_correlation(opening(q), opening(p), lag)


# ----------------------------------------------------------------------------- point errors

def _lip_rms(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    ql = q[:, LIP_POINTS]
    pl = p[:, LIP_POINTS]
    ql = ql - ql.mean(1, keepdims=True)
    pl = pl - pl.mean(1, keepdims=True)
    return np.sqrt(((ql - pl) ** 2).sum(-1).mean(1))


def lip_error(Q, P) -> float:
    """Lip error: centroid-free RMS lip-point distance over the frame's IOD, mean over frames.

    Per frame, each shape's own centroid of points 62-81 is removed, the RMS over
    those 20 points of the point distance is taken and divided by the IOD of ``P``.

    Parameters
    ----------
    Q, P : array_like, shape (n_frames, 82, 2)

    Returns
    -------
    float
        Mean over the frames where both shapes are present; ``nan`` if there are none.
        Report it beside the mean-shape baseline (an average mouth scores well).
    """
    q, p = _pair(Q, P)
    per_frame = _lip_rms(q, p) / iod(p)
    ok = np.isfinite(per_frame)
    return float(per_frame[ok].mean()) if ok.any() else float("nan")


def point_error(Q, P, points=None) -> float:
    """Point error: distance between ``Q`` and ``P`` over the frame's IOD, mean over points and frames.

    Parameters
    ----------
    Q, P : array_like, shape (n_frames, 82, 2)
    points : array_like of int, optional
        Point indices to average over (default all 82; ``LIP_POINTS`` for the lips).

    Returns
    -------
    float
        ``nan`` if no frame has both shapes.
    """
    q, p = _pair(Q, P)
    idx = np.arange(N_POINTS) if points is None else np.asarray(points, dtype=np.int64)
    d = np.sqrt(((q[:, idx] - p[:, idx]) ** 2).sum(-1)) / iod(p)[:, None]
    ok = np.isfinite(d).all(1)
    return float(d[ok].mean()) if ok.any() else float("nan")


def point_error_report(Q, P) -> dict[str, float]:
    """Point error over all 82 points and over the lips (62-81).

    Returns
    -------
    dict
        ``{"overall": float, "lips": float}``.
    """
    return {"overall": point_error(Q, P), "lips": point_error(Q, P, LIP_POINTS)}


# ----------------------------------------------------------------------------- amplitude and sharpness

def opening_spread(shapes) -> float:
    """S.d. over frames of the opening divided by the frame's own IOD (the liveliness of a mouth).

    Parameters
    ----------
    shapes : array_like, shape (n_frames, 82, 2)

    Returns
    -------
    float
        ``ddof=0`` s.d. over the frames with landmarks; ``nan`` for fewer than 2 such frames.
    """
    s = _shapes(shapes, "shapes")
    v = opening(s) / iod(s)
    v = v[np.isfinite(v)]
    return float(v.std()) if v.size >= 2 else float("nan")


def opening_amplitude(Q, P) -> float:
    """Opening amplitude: :func:`opening_spread` of ``Q`` over that of ``P``.

    1 means the mouth moves as much as the person's; a mouth that barely moves scores
    near 0. Each shape is divided by its own IOD (METRICS.md's "opening divided by IOD"),
    so that ``Q`` and ``P`` may be different faces (another speaker's clip). When both
    are given frame by frame (the same frames), only the frames where both have
    landmarks count; ``Q`` and ``P`` of different lengths are compared as wholes
    (the training speaker's amplitude against a synthesized clip's).

    Returns
    -------
    float
        ``nan`` when either spread is undefined, ``inf`` when ``P`` does not move and ``Q`` does.
    """
    q, p = _shapes(Q, "Q"), _shapes(P, "P")
    if q.shape[0] == p.shape[0]:
        both = np.isfinite(q).all((1, 2)) & np.isfinite(p).all((1, 2))
        q, p = q[both], p[both]
    sq, sp = opening_spread(q), opening_spread(p)
    if not (np.isfinite(sq) and np.isfinite(sp)):
        return float("nan")
    if sp == 0.0:
        return float("inf") if sq > 0.0 else float("nan")
    return sq / sp


#: Margin of the box around the lips in which mouth sharpness is measured (METRICS.md), pixels.
SHARPNESS_MARGIN = 8


def lip_box(shape, image_size: tuple[int, int], margin: int = SHARPNESS_MARGIN) -> tuple[int, int, int, int] | None:
    """The pixel box ``(x0, y0, x1, y1)`` (end exclusive) around points 62-81 plus ``margin``, inside the image.

    Parameters
    ----------
    shape : array_like, shape (82, 2)
    image_size : (width, height)

    Returns
    -------
    tuple or None
        None when the shape has no finite lip points or the box lies outside the image.
    """
    lips = np.asarray(shape, dtype=np.float64)[LIP_POINTS]
    if not np.isfinite(lips).all():
        return None
    w, h = image_size
    x0 = max(int(np.floor(lips[:, 0].min() - margin)), 0)
    y0 = max(int(np.floor(lips[:, 1].min() - margin)), 0)
    x1 = min(int(np.ceil(lips[:, 0].max() + margin)) + 1, w)
    y1 = min(int(np.ceil(lips[:, 1].max() + margin)) + 1, h)
    if x1 - x0 < 3 or y1 - y0 < 3:
        return None
    return x0, y0, x1, y1


def _laplacian_variance(luma: np.ndarray, box: tuple[int, int, int, int]) -> float:
    """Variance of the 3x3 Laplacian ``[[0,1,0],[1,-4,1],[0,1,0]]`` over the box's pixels.

    The box's edge pixels see their real neighbours where the image has them; at the image
    border the image is mirrored without repeating the edge (OpenCV's default border).
    """
    x0, y0, x1, y1 = box
    h, w = luma.shape
    gx0, gy0, gx1, gy1 = max(x0 - 1, 0), max(y0 - 1, 0), min(x1 + 1, w), min(y1 + 1, h)
    c = np.asarray(luma[gy0:gy1, gx0:gx1], dtype=np.float64)
    # Mirror only where the box meets the image border (the crop has a real neighbour elsewhere).
    pad = ((1 if gy0 == y0 else 0, 1 if gy1 == y1 else 0), (1 if gx0 == x0 else 0, 1 if gx1 == x1 else 0))
    if any(any(p) for p in pad):
        c = np.pad(c, pad, mode="reflect")
    lap = c[1:-1, :-2] + c[1:-1, 2:] + c[:-2, 1:-1] + c[2:, 1:-1] - 4.0 * c[1:-1, 1:-1]
    return float(lap.var())


def mouth_sharpness_frames(frames_luma, shapes, margin: int = SHARPNESS_MARGIN) -> np.ndarray:
    """Per frame, the variance of the 3x3 Laplacian of the luminance in the lip box.

    Parameters
    ----------
    frames_luma : ndarray (n, H, W) or sequence of (H, W)
        Luminance frames (uint8 luma is typical).
    shapes : array_like, shape (n, 82, 2)
        The landmarks of those frames, in their pixels (they place the box).

    Returns
    -------
    ndarray, shape (n,)
        ``nan`` for a frame without lip points or whose box leaves the image.
    """
    frames = _as_frames(frames_luma)
    s = _shapes(shapes, "shapes")
    if len(frames) != s.shape[0]:
        raise ValueError(f"{len(frames)} frames but {s.shape[0]} shapes; give one shape per frame")
    out = np.full(len(frames), np.nan)
    for i, (lum, shp) in enumerate(zip(frames, s)):
        box = lip_box(shp, (lum.shape[1], lum.shape[0]), margin)
        if box is not None:
            out[i] = _laplacian_variance(lum, box)
    return out


def mouth_sharpness(frames_luma, shapes, margin: int = SHARPNESS_MARGIN) -> float:
    """Mouth sharpness of a sequence: the median over frames of :func:`mouth_sharpness_frames`.

    Returns
    -------
    float
        ``nan`` when no frame could be measured.
    """
    v = mouth_sharpness_frames(frames_luma, shapes, margin)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if v.size else float("nan")


def sharpness_ratio(output: float, reference: float) -> float:
    """Mouth sharpness as METRICS.md reports it: output over reference (1: as sharp as the person).

    Both medians must be measured at the same image size (a resized image is softer).
    """
    if not (np.isfinite(output) and np.isfinite(reference)) or reference <= 0.0:
        return float("nan")
    return float(output / reference)


def share_within(params, sd, k: float = 2.0) -> float:
    """Share of parameter values within ``k`` s.d. of their mode's mean (0), over frames and modes.

    Parameters
    ----------
    params : array_like, shape (n_frames, n_modes)
        Appearance parameters ``c`` (zero-mean by construction).
    sd : array_like, shape (n_modes,)
        Each mode's s.d. (the square root of its PCA variance).
    k : float

    Returns
    -------
    float
        In [0, 1]; ``nan`` for no values. A mode of s.d. 0 counts a value of 0 as inside.
    """
    c = np.atleast_2d(np.asarray(params, dtype=np.float64))
    sd = np.asarray(sd, dtype=np.float64).ravel()
    if c.shape[1] != sd.size:
        raise ValueError(f"{c.shape[1]} parameters per frame but {sd.size} mode s.d.s")
    if c.size == 0:
        return float("nan")
    inside = np.abs(c) <= k * sd[None, :] + 1e-12
    return float(inside.mean())


# ----------------------------------------------------------------------------- inner-mouth brightness

#: The inner-lip contour (points 74-81): the polygon whose inside is the teeth and the mouth's interior.
INNER_LIP = np.arange(74, 82)
#: Frames count for the inner-mouth brightness when both mouths are open at least this far (opening / IOD).
OPEN_ENOUGH = 0.08
#: The percentile of the luminance inside the inner lips (the teeth, when they show).
BRIGHT_PERCENTILE = 90.0


def inner_mouth_luminance(luma: np.ndarray, shape: np.ndarray) -> float:
    """The 90th percentile of luminance inside the inner-lip polygon (points 74-81) of one frame; nan when the
    polygon holds no pixel.

    Parameters
    ----------
    luma : ndarray, shape (H, W)
    shape : ndarray, shape (82, 2)
        That frame's landmarks, in its pixels.
    """
    mask = _polygon_mask(np.asarray(shape, dtype=np.float64)[INNER_LIP], luma.shape[:2]).astype(bool)
    return float(np.percentile(luma[mask], BRIGHT_PERCENTILE)) if mask.any() else float("nan")


def inner_mouth_brightness(output_luminance, reference_luminance, Q, P) -> tuple[float, float, int]:
    """METRICS.md's inner-mouth brightness: over the frames where both the output's (``Q``) and the reference's
    (``P``) openings are at least :data:`OPEN_ENOUGH` of the reference's IOD, the ratio of the two frames'
    :func:`inner_mouth_luminance`; returns ``(median, 10th percentile, frames counted)`` (nan, nan, 0 when no frame
    counts). 1: the teeth and mouth interior show as brightly as the person's.

    Parameters
    ----------
    output_luminance, reference_luminance : array_like, shape (n,)
        Per frame (nan where unmeasured).
    Q, P : array_like, shape (n, 82, 2)
    """
    q, p = _pair(Q, P)
    lo, lr = np.asarray(output_luminance, np.float64), np.asarray(reference_luminance, np.float64)
    d = iod(p)
    with np.errstate(invalid="ignore", divide="ignore"):
        both_open = (opening(q) >= OPEN_ENOUGH * d) & (opening(p) >= OPEN_ENOUGH * d)
        ratio = lo / lr
    ok = both_open & np.isfinite(ratio) & (lr > 0)
    if not ok.any():
        return float("nan"), float("nan"), 0
    return float(np.median(ratio[ok])), float(np.percentile(ratio[ok], 10.0)), int(ok.sum())


# ----------------------------------------------------------------------------- seam step

def _polygon_mask(polygon: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """``(H, W)`` uint8 mask of the pixels whose centre lies inside ``polygon`` (even-odd rule).

    Pixel ``(row i, column j)`` has its centre at ``(j + 0.5, i + 0.5)`` in landmark
    coordinates (origin at the top-left pixel's corner). This is a scanline fill, not
    ``cv2.fillPoly``: fillPoly also paints the pixels the boundary line passes through,
    so its mask reaches up to half a pixel beyond the polygon on every side (a square
    from x = 20 to 44 fills 25 columns, not 24), and a one-pixel inner ring would then
    sit outside a node whose paste ends at the polygon.
    """
    h, w = shape
    mask = np.zeros((h, w), np.uint8)
    p0 = polygon
    p1 = np.roll(polygon, -1, axis=0)
    lo = max(int(np.floor(polygon[:, 1].min() - 0.5)), 0)
    hi = min(int(np.ceil(polygon[:, 1].max() - 0.5)) + 1, h)
    if hi <= lo:
        return mask
    yc = np.arange(lo, hi, dtype=np.float64)[:, None] + 0.5          # row centres
    y0, y1 = p0[None, :, 1], p1[None, :, 1]
    crosses = (y0 <= yc) != (y1 <= yc)                                  # half-open: each vertex counted once
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (yc - y0) / (y1 - y0)
    x = np.where(crosses, p0[None, :, 0] + t * (p1[None, :, 0] - p0[None, :, 0]), np.inf)
    x = np.sort(x, axis=1)                                              # crossings left to right, inf last
    n_cross = crosses.sum(1)
    # pixel j is inside a span [xa, xb) when xa <= j + 0.5 < xb: j from ceil(xa - 0.5) to ceil(xb - 0.5) - 1
    # Spans are disjoint, so +1 at each span's first pixel and -1 past its last, summed along
    # the row, is 1 exactly inside.
    edges = np.zeros((hi - lo, w + 1), np.int32)
    for k in range(0, int(n_cross.max(initial=0)) - 1, 2):
        rows = np.flatnonzero(n_cross > k + 1)
        a = np.clip(np.ceil(x[rows, k] - 0.5), 0, w).astype(np.int64)
        b = np.clip(np.ceil(x[rows, k + 1] - 0.5), 0, w).astype(np.int64)
        np.add.at(edges, (rows, a), 1)
        np.add.at(edges, (rows, b), -1)
    mask[lo:hi] = np.cumsum(edges[:, :w], axis=1) > 0
    return mask


_KERNEL = np.ones((3, 3), np.uint8)


def _frame_ring_step(luma: np.ndarray, polygon: np.ndarray) -> tuple[float, int]:
    """Sum of |inside - nearest outside| over the inner ring of one frame, and its pixel count."""
    h, w = luma.shape
    # Work in the polygon's bounding box plus a margin (the rings are 1 px either side), clipped to the image.
    # The mask is per pixel centre, so the box's mask is the whole image's mask cut to the box.
    y0 = min(max(int(np.floor(polygon[:, 1].min())) - 3, 0), h)
    y1 = max(min(int(np.ceil(polygon[:, 1].max())) + 4, h), y0)
    x0 = min(max(int(np.floor(polygon[:, 0].min())) - 3, 0), w)
    x1 = max(min(int(np.ceil(polygon[:, 0].max())) + 4, w), x0)
    if y1 <= y0 or x1 <= x0:
        return 0.0, 0
    m = _polygon_mask(polygon - [x0, y0], (y1 - y0, x1 - x0))
    if not m.any():
        return 0.0, 0
    # The margin keeps the crop's edge outside the polygon except at the image border. There,
    # erosion replicates the border (no inner ring along it) and dilation pads with 0 (no outer
    # ring beyond it): only pixel pairs inside the image are compared.
    eroded = cv2.erode(m, _KERNEL, borderType=cv2.BORDER_REPLICATE)
    dilated = cv2.dilate(m, _KERNEL, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    inner = (m == 1) & (eroded == 0)
    outer = (dilated == 1) & (m == 0)
    if not inner.any() or not outer.any():
        return 0.0, 0
    # For every pixel, the index of the nearest outer-ring pixel (zeros of the input).
    _, (iy, ix) = ndimage.distance_transform_edt(~outer, return_indices=True)
    yy, xx = np.nonzero(inner)
    lum = luma[y0:y1, x0:x1].astype(np.float64)
    diff = np.abs(lum[yy, xx] - lum[iy[yy, xx], ix[yy, xx]])
    return float(diff.sum()), int(diff.size)


def _as_frames(frames) -> list[np.ndarray]:
    if isinstance(frames, np.ndarray):
        if frames.ndim == 2:
            return [frames]
        if frames.ndim != 3:
            raise ValueError(f"luminance frames must be (n, H, W) or a list of (H, W), got shape {frames.shape}")
        return list(frames)
    out = [np.asarray(f) for f in frames]
    for f in out:
        if f.ndim != 2:
            raise ValueError(f"each luminance frame must be (H, W), got shape {f.shape}; convert colour to luma first")
    return out


def _as_polygons(polygons, n: int) -> list[np.ndarray]:
    if isinstance(polygons, np.ndarray) and polygons.ndim == 2:
        polys = [polygons] * n                      # one polygon for every frame
    else:
        polys = [np.asarray(p, dtype=np.float64) for p in polygons]
    if len(polys) != n:
        raise ValueError(f"{n} frames but {len(polys)} boundary polygons; give one polygon per frame")
    for p in polys:
        if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 3:
            raise ValueError(f"a boundary polygon must be (m >= 3, 2) points, got shape {p.shape}")
    return [np.asarray(p, dtype=np.float64) for p in polys]


def ring_step(frames_luma, polygons) -> float:
    """Mean absolute luminance step across a node boundary, over frames (the un-normalised seam figure).

    Rings: the pixels whose centres (``x + 0.5, y + 0.5`` in landmark coordinates) lie
    inside the boundary polygon form a mask ``M`` (a scanline fill; ``cv2.fillPoly``
    would add the boundary's own pixels, half a pixel outside); with a 3 x 3 square
    structuring element (``cv2.erode`` / ``cv2.dilate``) the inner ring is ``M - erode(M)`` and the outer ring
    ``dilate(M) - M``. Pairing: each inner-ring pixel is compared with its
    Euclidean-nearest outer-ring pixel (``scipy.ndimage.distance_transform_edt``
    indices; equidistant ties as scipy resolves them). The frame's figure is the mean of
    ``|L_inner - L_outer|`` over its inner-ring pixels; the sequence figure is the mean
    of the frames' figures. Rings are clipped to the image (no outer ring at the border).

    Parameters
    ----------
    frames_luma : ndarray, shape (n, H, W), or sequence of (H, W) arrays
        Luminance frames (any real dtype; uint8 luma is typical).
    polygons : array_like, shape (n, m, 2), sequence of (m_i, 2), or one (m, 2)
        The child node's boundary in each frame (x, y pixels); one ``(m, 2)`` polygon is
        used for every frame. Frames whose polygon has NaN, or whose rings are empty,
        are skipped.

    Returns
    -------
    float
        ``nan`` if no frame could be measured.
    """
    frames = _as_frames(frames_luma)
    polys = _as_polygons(polygons, len(frames))
    per_frame = []
    for lum, poly in zip(frames, polys):
        if not np.isfinite(poly).all():
            continue
        total, count = _frame_ring_step(lum, poly)
        if count:
            per_frame.append(total / count)
    return float(np.mean(per_frame)) if per_frame else float("nan")


def seam_step(output_frames_luma, boundary_polygons, training_luma, training_polygons) -> float:
    """Seam step: the boundary's luminance step in the output over the same step in training.

    Both figures are :func:`ring_step`. 1 means the boundary is no more visible than the
    training frames make it; a pasted child node with a visible seam scores well above 1.

    Parameters
    ----------
    output_frames_luma : ndarray (n, H, W) or sequence of (H, W)
    boundary_polygons : array_like, (n, m, 2) or (m, 2)
    training_luma : ndarray (k, H, W) or sequence of (H, W)
    training_polygons : array_like, (k, m, 2) or (m, 2)

    Returns
    -------
    float
        ``inf`` if the training step is 0 and the output's is not; ``nan`` if either is
        undefined or both are 0.
    """
    out = ring_step(output_frames_luma, boundary_polygons)
    ref = ring_step(training_luma, training_polygons)
    if not (np.isfinite(out) and np.isfinite(ref)):
        return float("nan")
    if ref == 0.0:
        return float("inf") if out > 0.0 else float("nan")
    return out / ref


# ----------------------------------------------------------------------------- speech

def av_correlations(opening_series, log_energy, *, max_lag: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Correlation of the opening with the speech energy at each lag.

    Parameters
    ----------
    opening_series : array_like, shape (n,)
        Synthesized opening per frame.
    log_energy : array_like, shape (n,)
        Log RMS energy per 40 ms frame, aligned with the video frames.
    max_lag : int

    Returns
    -------
    lags : ndarray of int, shape (2 * max_lag + 1,)
        ``-max_lag .. max_lag``.
    r : ndarray, shape (2 * max_lag + 1,)
        ``r[i]`` correlates ``opening[t + lags[i]]`` with ``log_energy[t]`` (``nan`` when undefined).
    """
    lags = np.arange(-int(max_lag), int(max_lag) + 1)
    r = np.array([lagged_correlation(opening_series, log_energy, int(k)) for k in lags])
    return lags, r


def av_offset(opening_series, log_energy, *, max_lag: int = 5) -> int:
    """A/V offset: the lag in ``-max_lag .. max_lag`` maximising opening/energy correlation.

    Sign: a positive offset ``k`` means the video is late, i.e. the opening at frame
    ``t + k`` follows the energy at frame ``t``; 0 means in sync. Ties go to the lag of
    smallest magnitude (then the negative one).

    Parameters
    ----------
    opening_series : array_like, shape (n,)
    log_energy : array_like, shape (n,)
    max_lag : int

    Returns
    -------
    int

    Raises
    ------
    ValueError
        If no lag gives a defined correlation (e.g. a constant opening).
    """
    lags, r = av_correlations(opening_series, log_energy, max_lag=max_lag)
    ok = np.isfinite(r)
    if not ok.any():
        raise ValueError("the A/V offset is undefined: the opening or the energy is constant (or too short)")
    best = np.max(r[ok])
    cands = lags[ok][r[ok] >= best - 1e-12]
    return int(cands[np.lexsort((cands, np.abs(cands)))][0])


# ----------------------------------------------------------------------------- clusters and folds

def jitter(clusters) -> float:
    """Jitter: share of frame-to-frame transitions where the chosen cluster changes.

    The denominator is the ``n - 1`` transitions (frame 0 has no previous frame), so
    ``[0, 0, 1, 1, 2]`` has jitter 2 / 4 = 0.5.

    Parameters
    ----------
    clusters : array_like of int, shape (n,)

    Returns
    -------
    float
        In [0, 1]; ``nan`` for fewer than 2 frames.
    """
    c = np.asarray(clusters).ravel()
    if c.size < 2:
        return float("nan")
    return float(np.count_nonzero(c[1:] != c[:-1]) / (c.size - 1))


def blocked_folds(n_frames: int = 750, n_folds: int = 5) -> list[tuple[np.ndarray, np.ndarray]]:
    """Blocked (contiguous) folds: fold ``i`` scores one block and trains on the rest.

    With 750 frames and 5 folds the test blocks are 0-149, 150-299, ..., 600-749.
    When ``n_frames`` is not a multiple of ``n_folds``, the first ``n_frames % n_folds``
    blocks are one frame longer (``numpy.array_split``).

    Returns
    -------
    list of (train_idx, test_idx)
        ``int64`` index arrays, sorted; train is every frame not in test.
    """
    n_frames, n_folds = int(n_frames), int(n_folds)
    if n_folds < 2 or n_frames < n_folds:
        raise ValueError(f"need at least 2 folds and a frame per fold, got {n_folds} folds of {n_frames} frames")
    all_idx = np.arange(n_frames, dtype=np.int64)
    out = []
    for test in np.array_split(all_idx, n_folds):
        keep = np.ones(n_frames, bool)
        keep[test] = False
        out.append((all_idx[keep], test))
    return out


def summarise_folds(values: Sequence[float], *, higher_is_better: bool = True) -> dict:
    """Mean and worst fold of a per-fold figure.

    Parameters
    ----------
    values : sequence of float, one per fold
    higher_is_better : bool
        ``True`` for r_open-like figures (worst = min), ``False`` for errors (worst = max).

    Returns
    -------
    dict
        ``{"mean": float, "worst": float, "per_fold": list of float}``. A ``nan`` fold
        (undefined figure) makes ``mean`` and ``worst`` ``nan``: an undefined fold is not
        silently dropped; ``per_fold`` shows which.
    """
    v = np.asarray(list(values), dtype=np.float64)
    if v.size == 0:
        return {"mean": float("nan"), "worst": float("nan"), "per_fold": []}
    if np.isnan(v).any():
        mean = worst = float("nan")
    else:
        mean = float(v.mean())
        worst = float(v.min() if higher_is_better else v.max())
    return {"mean": mean, "worst": worst, "per_fold": [float(x) for x in v]}
