"""Report figures drawn with OpenCV: line, scatter and bar plots, contact sheets, PNG files.

Every figure is a BGR ``uint8`` image of shape ``(H, W, 3)`` for ``size = (W, H)``,
drawn on white in the manner of a plain matplotlib figure: a title, a framed plot area
with light grey grid lines at 1-2-5 tick values, outward ticks with tidy labels, axis
labels and a legend. The plot functions need only numpy and OpenCV (no matplotlib, no
Pillow, no Qt), and the same input always gives the same pixels.

* :func:`line_plot`: trajectories (``NaN`` leaves a gap), solid, dashed or as points.
* :func:`scatter_plot`: point clouds with their 2-s.d. covariance ellipses.
* :func:`bar_plot`: grouped bars (one group per category, one bar per method).
* :func:`image_grid`: a contact sheet of images with row and column labels.
* :func:`stack`: several figures in one image.
* :func:`encode_png`, :func:`write_png`: PNG bytes, and a PNG file written atomically.

Conventions chosen here:

* **Legend.** Inside the plot area, in the first corner of top right, top left, bottom
  right, bottom left that covers no data; when every corner would, it goes in a row above
  the plot area instead. A series with an empty label is left out of the legend.
* **Ranges.** The y range is the data's, padded by 5 % on each side (a constant series is
  padded to a visible range); a line plot's x range is the data's without padding (2 %
  when a series is drawn as points). Bars always include zero.
* **Colours.** A series without a colour takes the next one of :data:`PALETTE` (the
  Okabe-Ito colours), counting only the series without a colour.
* **Text** is drawn with OpenCV's Hershey fonts, which have only ASCII: other characters
  become ``?`` (a few, such as an en dash or a minus sign, are spelt in ASCII).
"""

from __future__ import annotations

import math
import os
import struct
import zlib
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import cv2
import numpy as np

from hierface_core.files.outputs import PNG_SIGNATURE, WRITTEN_BY
from hierface_core.files.store import atomic_write_bytes

__all__ = [
    "PALETTE",
    "STYLES",
    "Series",
    "line_plot",
    "scatter_plot",
    "bar_plot",
    "image_grid",
    "stack",
    "encode_png",
    "write_png",
]

#: Colour-blind-safe series colours (Okabe & Ito 2008) as BGR: blue, orange, bluish green,
#: vermillion, reddish purple, sky blue, black, yellow.
PALETTE: tuple[tuple[int, int, int], ...] = (
    (178, 114, 0),
    (0, 159, 230),
    (115, 158, 0),
    (0, 94, 213),
    (167, 121, 204),
    (233, 180, 86),
    (0, 0, 0),
    (66, 228, 240),
)

#: The line styles of a :class:`Series`.
STYLES = ("solid", "dashed", "points")

WHITE = (255, 255, 255)
TEXT_COLOR = (38, 38, 38)
TICK_TEXT_COLOR = (68, 68, 68)
AXIS_COLOR = (64, 64, 64)
GRID_COLOR = (228, 228, 228)
NOTE_COLOR = (120, 120, 120)
LEGEND_EDGE_COLOR = (204, 204, 204)
TARGET_COLOR = (40, 40, 40)
#: Fill of an empty (``None``) cell of :func:`image_grid`.
EMPTY_CELL_COLOR = (208, 208, 208)
CELL_EDGE_COLOR = (200, 200, 200)

#: Gap between the cells of :func:`image_grid`, and its margin around them, in pixels.
GRID_GAP = 4
GRID_MARGIN = 8

FONT = cv2.FONT_HERSHEY_SIMPLEX
TITLE_FONT = cv2.FONT_HERSHEY_DUPLEX

#: Opacity of scatter points and of the legend's white box.
POINT_ALPHA = 0.6
LEGEND_ALPHA = 0.85

_SHIFT = 4                  # fixed-point bits of the coordinates given to cv2
_ONE = 1 << _SHIFT
_MIN_PLOT_PX = 16           # smallest plot area (either side) a figure may leave
_ASCII = str.maketrans({"\u2013": "-", "\u2014": "-", "\u2212": "-", "\u00b5": "u", "\u03bc": "u",
                        "\u00d7": "x", "\u00b0": " deg", "\u00b2": "^2", "\u03c3": "sd", "\u2026": "..."})


# ----------------------------------------------------------------------------- inputs

def _color(value, name: str) -> tuple[int, int, int]:
    try:
        c = tuple(int(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a (B, G, R) tuple of three integers 0-255, got {value!r}") from None
    if len(c) != 3 or not all(0 <= v <= 255 for v in c):
        raise ValueError(f"{name} must be a (B, G, R) tuple of three integers 0-255, got {value!r}")
    return c


def _vector(value, name: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numbers, got {type(value).__name__}") from None
    if arr.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional (n,), got an array of shape {arr.shape}")
    arr.flags.writeable = False
    return arr


def _size(size, name: str = "size") -> tuple[int, int]:
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be (width, height) in pixels, got {size!r}") from None
    if w < 1 or h < 1:
        raise ValueError(f"{name} must be positive (width, height) in pixels, got {size!r}")
    return w, h


def _limits(lim, name: str) -> tuple[float, float] | None:
    if lim is None:
        return None
    try:
        lo, hi = (float(v) for v in lim)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be (low, high) or None, got {lim!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"{name} must be two finite numbers with low < high, got {lim!r}")
    return lo, hi


def _image(img, name: str) -> np.ndarray:
    """``img`` as a BGR uint8 ``(H, W, 3)`` image (grey and BGRA are converted; BGRA over white)."""
    if not isinstance(img, np.ndarray):
        raise ValueError(f"{name} must be a numpy image array, got {type(img).__name__}")
    if img.dtype != np.uint8:
        raise ValueError(f"{name} must be a uint8 image (BGR (H, W, 3) or grey (H, W)), got dtype {img.dtype}; "
                         "convert it, e.g. np.clip(img * 255, 0, 255).astype(np.uint8)")
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim == 2:
        out = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_GRAY2BGR)
    elif img.ndim == 3 and img.shape[2] == 3:
        out = img
    elif img.ndim == 3 and img.shape[2] == 4:
        a = img[:, :, 3:].astype(np.float32) / 255.0
        out = np.round(img[:, :, :3] * a + 255.0 * (1.0 - a)).astype(np.uint8)
    else:
        raise ValueError(f"{name} must be BGR (H, W, 3) or grey (H, W), got an array of shape {img.shape}")
    if out.shape[0] == 0 or out.shape[1] == 0:
        raise ValueError(f"{name} is empty (shape {img.shape})")
    return out


@dataclass(frozen=True, eq=False)
class Series:
    """One line of a :func:`line_plot`, or one point cloud of a :func:`scatter_plot`.

    Parameters
    ----------
    label : str
        Legend text; ``""`` leaves the series out of the legend.
    y : array_like, shape (n,)
        Values; ``NaN`` (or inf) is a gap in a line, a point not drawn.
    x : array_like, shape (n,), optional
        Positions; default ``arange(n)``. A scatter group needs it.
    color : (int, int, int), optional
        BGR; ``None`` takes the next colour of :data:`PALETTE`.
    style : {"solid", "dashed", "points"}
    width : int
        Line width in pixels (a point's radius is ``width + 1``).

    Raises
    ------
    ValueError
        ``x`` and ``y`` differ in length, an unknown style, a bad colour or width.

    Notes
    -----
    ``x`` and ``y`` are stored as read-only float64 copies. Series compare by identity.
    """

    label: str
    y: np.ndarray
    x: np.ndarray | None = None
    color: tuple[int, int, int] | None = None
    style: str = "solid"
    width: int = 2

    def __post_init__(self):
        label = str(self.label)
        object.__setattr__(self, "label", label)
        y = _vector(self.y, f"Series {label!r}: y")
        object.__setattr__(self, "y", y)
        if self.x is not None:
            x = _vector(self.x, f"Series {label!r}: x")
            if len(x) != len(y):
                raise ValueError(f"Series {label!r}: x has {len(x)} values but y has {len(y)}; give one x per y")
            object.__setattr__(self, "x", x)
        if self.color is not None:
            object.__setattr__(self, "color", _color(self.color, f"Series {label!r}: color"))
        if self.style not in STYLES:
            raise ValueError(f"Series {label!r}: unknown style {self.style!r}; use one of {', '.join(STYLES)}")
        if isinstance(self.width, bool) or not isinstance(self.width, (int, np.integer)) or not 1 <= self.width <= 64:
            raise ValueError(f"Series {label!r}: width must be an integer number of pixels 1-64, got {self.width!r}")
        object.__setattr__(self, "width", int(self.width))

    def xs(self) -> np.ndarray:
        """The x positions, shape (n,): ``x`` or ``arange(n)``."""
        return np.arange(len(self.y), dtype=np.float64) if self.x is None else self.x


def _series_colors(series: Sequence[Series]) -> list[tuple[int, int, int]]:
    colors, k = [], 0
    for s in series:
        if s.color is None:
            colors.append(PALETTE[k % len(PALETTE)])
            k += 1
        else:
            colors.append(s.color)
    return colors


def _series_list(series, name: str) -> list[Series]:
    if isinstance(series, Series):
        series = [series]
    out = list(series)
    for i, s in enumerate(out):
        if not isinstance(s, Series):
            raise ValueError(f"{name}[{i}] must be a Series, got {type(s).__name__}")
    return out


# ----------------------------------------------------------------------------- text

@dataclass(frozen=True)
class _Theme:
    """Font scales and spacings for one figure size."""

    tick: float
    label: float
    title: float
    legend: float
    note: float
    thick: int
    pad: int
    gap: int
    tick_len: int
    ytick_px: int    # wanted distance between y ticks
    xtick_px: int    # wanted distance between x ticks


def _theme(width: int, height: int) -> _Theme:
    k = float(np.clip(math.sqrt(width * height / (960.0 * 320.0)), 0.85, 2.5))
    return _Theme(tick=0.42 * k, label=0.48 * k, title=0.58 * k, legend=0.42 * k, note=0.38 * k,
                  thick=1 if k < 1.6 else 2, pad=round(10 * k), gap=max(3, round(5 * k)),
                  tick_len=max(3, round(4 * k)), ytick_px=round(44 * k), xtick_px=round(100 * k))


def _clean(text) -> str:
    text = str(text).translate(_ASCII)
    return "".join(c if " " <= c <= "~" else "?" for c in text)


def _text_box(text: str, scale: float, font: int = FONT, thick: int = 1) -> tuple[int, int, int]:
    """``(width, ascent, descent)`` of ``text`` in pixels."""
    (w, h), base = cv2.getTextSize(text, font, scale, thick)
    return w, h, base


def _put(img: np.ndarray, text: str, x: float, y: float, *, scale: float, color=TEXT_COLOR, font: int = FONT,
         thick: int = 1, ha: str = "left", va: str = "baseline") -> None:
    """Draw ``text`` anchored at ``(x, y)``: ``ha`` left/center/right, ``va`` top/center/baseline/bottom."""
    if not text:
        return
    w, h, base = _text_box(text, scale, font, thick)
    x = {"left": x, "center": x - w / 2, "right": x - w}[ha]
    y = {"baseline": y, "top": y + h, "center": y + h / 2, "bottom": y - base}[va]
    cv2.putText(img, text, (int(round(x)), int(round(y))), font, scale, color, thick, cv2.LINE_AA)


def _put_vertical(img: np.ndarray, text: str, x: int, cy: float, *, scale: float, color=TEXT_COLOR,
                  thick: int = 1) -> None:
    """Draw ``text`` turned 90 degrees anticlockwise, its left edge at ``x``, centred on row ``cy``."""
    if not text:
        return
    w, h, base = _text_box(text, scale, FONT, thick)
    mask = np.zeros((h + base + 4, w + 4), np.uint8)
    cv2.putText(mask, text, (2, h + 2), FONT, scale, 255, thick, cv2.LINE_AA)
    mask = cv2.rotate(mask, cv2.ROTATE_90_COUNTERCLOCKWISE)
    y0 = int(round(cy - mask.shape[0] / 2))
    _blend_mask(img, mask, x, y0, color)


def _blend_mask(img: np.ndarray, mask: np.ndarray, x0: int, y0: int, color) -> None:
    """Paint ``color`` into ``img`` with ``mask`` (uint8 coverage) as opacity, its top left at ``(x0, y0)``."""
    H, W = img.shape[:2]
    mh, mw = mask.shape
    ax, ay, bx, by = max(x0, 0), max(y0, 0), min(x0 + mw, W), min(y0 + mh, H)
    if ax >= bx or ay >= by:
        return
    a = mask[ay - y0:by - y0, ax - x0:bx - x0, None].astype(np.float32) / 255.0
    region = img[ay:by, ax:bx].astype(np.float32)
    img[ay:by, ax:bx] = np.round(region * (1.0 - a) + np.asarray(color, np.float32) * a).astype(np.uint8)


def _blend_rect(img: np.ndarray, x0: int, y0: int, x1: int, y1: int, color, alpha: float) -> None:
    """Fill ``[x0, x1) x [y0, y1)`` with ``color`` at opacity ``alpha``."""
    H, W = img.shape[:2]
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, W), min(y1, H)
    if x0 >= x1 or y0 >= y1:
        return
    region = img[y0:y1, x0:x1].astype(np.float32)
    img[y0:y1, x0:x1] = np.round(region * (1 - alpha) + np.asarray(color, np.float32) * alpha).astype(np.uint8)


def _fit(text: str, max_w: float, scale: float, font: int = FONT, thick: int = 1,
         min_scale: float | None = None) -> tuple[str, float]:
    """``(text, scale)`` no wider than ``max_w``: the scale shrunk (to 70 %) and then the text cut with ``..``."""
    min_scale = scale * 0.7 if min_scale is None else min_scale
    w = _text_box(text, scale, font, thick)[0]
    if w <= max_w or not text:
        return text, scale
    scale = max(min_scale, scale * max_w / w)
    if _text_box(text, scale, font, thick)[0] <= max_w:
        return text, scale
    for n in range(len(text) - 1, 0, -1):
        cut = text[:n].rstrip() + ".."
        if _text_box(cut, scale, font, thick)[0] <= max_w:
            return cut, scale
    return "", scale


# ----------------------------------------------------------------------------- ticks

def _nice(raw: float) -> tuple[int, int]:
    """The 1-2-5 step ``m * 10**e`` nearest ``raw`` (by ratio), as ``(m, e)``."""
    e = math.floor(math.log10(raw))
    steps = [(1, e), (2, e), (5, e), (1, e + 1)]
    return min(steps, key=lambda me: abs(math.log(me[0] * 10.0 ** me[1] / raw)))


def _bigger(m: int, e: int) -> tuple[int, int]:
    return {1: (2, e), 2: (5, e), 5: (1, e + 1)}[m]


def _smaller(m: int, e: int) -> tuple[int, int]:
    return {1: (5, e - 1), 2: (1, e), 5: (2, e)}[m]


def _tick_values(lo: float, hi: float, m: int, e: int) -> np.ndarray:
    step = m * 10.0 ** e
    k0 = math.ceil(lo / step - 1e-9)
    k1 = math.floor(hi / step + 1e-9)
    return np.arange(k0, k1 + 1, dtype=np.float64) * step


def _tick_labels(values: np.ndarray, m: int, e: int) -> list[str]:
    """Labels of ticks ``k * m * 10**e``: as many decimals as the step has, or ``2e6`` style when huge or tiny.

    ``-0.0`` is written ``0.0``; float noise (``0.30000000000000004``) never shows.
    """
    big = float(np.abs(values).max()) if len(values) else 0.0
    if big >= 1e6 or 0 < big < 1e-4:
        sig = int(np.clip(math.floor(math.log10(big)) - e + 1, 1, 15))
        labels = [f"{v:.{sig}g}".replace("e+0", "e").replace("e-0", "e-").replace("e+", "e") for v in values]
    else:
        labels = [f"{v:.{max(0, -e)}f}" for v in values]
    multiples = np.round(values / (m * 10.0 ** e))
    return [lab[1:] if lab.startswith("-") and k == 0 else lab for lab, k in zip(labels, multiples)]


def _choose_ticks(lo: float, hi: float, length_px: int, spacing_px: int,
                  label_room: Callable[[list[str], float], bool] | None = None):
    """``(values, labels)`` of 1-2-5 ticks about ``spacing_px`` apart inside ``[lo, hi]``.

    At least two ticks are shown; ``label_room(labels, step_px)`` may ask for wider steps.
    """
    span = hi - lo
    m, e = _nice(span * spacing_px / max(length_px, 1))
    values = _tick_values(lo, hi, m, e)
    for _ in range(8):
        if len(values) >= 2:
            break
        m, e = _smaller(m, e)
        values = _tick_values(lo, hi, m, e)
    labels = _tick_labels(values, m, e)
    if label_room is not None:
        for _ in range(12):
            step_px = m * 10.0 ** e / span * length_px
            if len(values) <= 2 or label_room(labels, step_px):
                break
            m, e = _bigger(m, e)
            values = _tick_values(lo, hi, m, e)
            if len(values) < 2:
                m, e = _smaller(m, e)
                values = _tick_values(lo, hi, m, e)
                labels = _tick_labels(values, m, e)
                break
            labels = _tick_labels(values, m, e)
    return values, labels


def _span(values: np.ndarray, pad: float, extra: Sequence[float] = ()) -> tuple[float, float] | None:
    """The range of the finite ``values`` and ``extra``, padded by ``pad`` of it (None when there are none)."""
    v = np.concatenate([np.asarray(values, np.float64).ravel(), np.asarray(extra, np.float64).ravel()])
    v = v[np.isfinite(v)]
    if not len(v):
        return None
    lo, hi = float(v.min()), float(v.max())
    if not math.isfinite(hi - lo):
        raise ValueError(f"values from {lo:g} to {hi:g} are too far apart to plot")
    if hi - lo <= 1e-12 * max(abs(lo), abs(hi)) or hi == lo:
        half = abs(lo) * 0.1 if lo != 0 else 1.0
        return lo - half, hi + half
    d = (hi - lo) * pad
    return lo - d, hi + d


# ----------------------------------------------------------------------------- lines

def _fixed(pts: np.ndarray) -> np.ndarray:
    """Float pixel coordinates (..., 2) as int32 fixed point for cv2's ``shift``."""
    return np.round(pts * _ONE).astype(np.int32)


def _clip_polyline(xs: np.ndarray, ys: np.ndarray, w: int, h: int, margin: float):
    """The visible pieces of the polyline through ``(xs, ys)`` in a ``w`` x ``h`` canvas.

    Segments with a non-finite end are gaps; the others are clipped to the canvas grown by
    ``margin`` (Liang-Barsky, vectorised). Returns ``(points (N, 2) float, counts (k,))``:
    the pieces one after the other and each one's number of points.
    """
    empty = (np.zeros((0, 2)), np.zeros(0, np.int64))
    if len(xs) < 2:
        return empty
    x0, y0, x1, y1 = xs[:-1], ys[:-1], xs[1:], ys[1:]
    ok = np.isfinite(x0) & np.isfinite(y0) & np.isfinite(x1) & np.isfinite(y1)
    x0, y0 = np.where(ok, x0, 0.0), np.where(ok, y0, 0.0)
    dx, dy = np.where(ok, x1 - x0, 0.0), np.where(ok, y1 - y0, 0.0)
    t0, t1 = np.zeros(len(dx)), np.ones(len(dx))
    bounds = ((-dx, x0 + margin), (dx, w - 1 + margin - x0), (-dy, y0 + margin), (dy, h - 1 + margin - y0))
    with np.errstate(divide="ignore", invalid="ignore"):
        for p, q in bounds:
            parallel = p == 0
            ok &= ~(parallel & (q < 0))
            r = q / np.where(parallel, 1.0, p)
            t0 = np.where(~parallel & (p < 0), np.maximum(t0, r), t0)
            t1 = np.where(~parallel & (p > 0), np.minimum(t1, r), t1)
    vis = ok & (t0 <= t1)
    idx = np.flatnonzero(vis)
    if not len(idx):
        return empty
    a = np.stack([x0 + t0 * dx, y0 + t0 * dy], axis=1)
    b = np.stack([x0 + t1 * dx, y0 + t1 * dy], axis=1)
    cont = np.zeros(len(dx), bool)
    cont[1:] = vis[:-1] & vis[1:] & (t1[:-1] == 1.0) & (t0[1:] == 0.0)
    start = ~cont[idx]
    per_seg = 1 + start.astype(np.int64)
    pos = np.cumsum(per_seg) - 1
    out = np.empty((int(per_seg.sum()), 2))
    out[pos] = b[idx]
    out[pos[start] - 1] = a[idx[start]]
    first = pos[start] - 1
    counts = np.diff(np.append(first, len(out)))
    return out, counts


def _dash_pattern(width: int) -> tuple[float, float]:
    """``(on, off)`` lengths of a dash and a space along the line (round caps add ``width``)."""
    return 3.5 * width + 2.0, 2.5 * width + 3.0


def _dashes(pts: np.ndarray, counts: np.ndarray, on: float, off: float):
    """Cut polylines into dashes ``on`` long and ``off`` apart, measured along each polyline's length.

    ``pts`` (N, 2) and ``counts`` (k,) as from :func:`_clip_polyline`; returns the dashes in
    the same form. Each polyline starts with a dash; the pattern runs on across its vertices.
    """
    if not len(pts):
        return pts, counts
    k = len(counts)
    pid = np.repeat(np.arange(k), counts)
    same = pid[1:] == pid[:-1]
    seg = np.hypot(*np.diff(pts, axis=0).T)
    keep = np.ones(len(pts), bool)
    keep[1:] = ~same | (seg > 1e-9)       # drop zero-length steps: the arc length must increase
    pts, pid = pts[keep], pid[keep]
    same = pid[1:] == pid[:-1]
    seg = np.where(same, np.hypot(*np.diff(pts, axis=0).T), 0.0)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    first = np.searchsorted(pid, np.arange(k))
    last = np.searchsorted(pid, np.arange(k), side="right") - 1
    length = cum[last] - cum[first]
    period = on + off
    n_dash = np.where(length > 0, np.ceil(length / period), 0).astype(np.int64)
    # Each polyline gets its own stretch of arc length, starting at a whole period, so that
    # the arc length increases throughout and every polyline starts with a dash.
    room = (n_dash + 1) * period
    offset = np.concatenate([[0.0], np.cumsum(room)[:-1]])
    s = cum - cum[first][pid] + offset[pid]
    if not n_dash.sum():
        return np.zeros((0, 2)), np.zeros(0, np.int64)
    dpid = np.repeat(np.arange(k), n_dash)
    j = np.arange(len(dpid)) - np.repeat(np.cumsum(n_dash) - n_dash, n_dash)
    starts = offset[dpid] + j * period
    ends = np.minimum(starts + on, offset[dpid] + length[dpid])
    i0 = np.searchsorted(s, starts, side="right")
    i1 = np.searchsorted(s, ends, side="left")
    dcounts = (i1 - i0) + 2
    d = np.repeat(np.arange(len(starts)), dcounts)
    jj = np.arange(int(dcounts.sum())) - np.repeat(np.cumsum(dcounts) - dcounts, dcounts)
    sv = s[np.clip(i0[d] + jj - 1, 0, len(s) - 1)]
    sv = np.where(jj == 0, starts[d], sv)
    sv = np.where(jj == dcounts[d] - 1, ends[d], sv)
    out = np.stack([np.interp(sv, s, pts[:, 0]), np.interp(sv, s, pts[:, 1])], axis=1)
    return out, dcounts


def _dots(canvas: np.ndarray, xs: np.ndarray, ys: np.ndarray, color, radius: int) -> None:
    h, w = canvas.shape[:2]
    ok = (np.isfinite(xs) & np.isfinite(ys) & (xs > -radius - 1) & (xs < w + radius)
          & (ys > -radius - 1) & (ys < h + radius))
    if not ok.any():
        return
    pts = _fixed(np.stack([xs[ok], ys[ok]], axis=1))
    r = int(radius * _ONE)
    for px, py in pts.tolist():
        cv2.circle(canvas, (px, py), r, color, -1, cv2.LINE_AA, _SHIFT)


def _stroke(canvas: np.ndarray, xs: np.ndarray, ys: np.ndarray, color, width: int, style: str) -> None:
    """Draw a line through pixel positions ``(xs, ys)``, shape (n,) each, in ``style``; NaN is a gap."""
    xs, ys = np.asarray(xs, np.float64), np.asarray(ys, np.float64)
    if style == "points":
        _dots(canvas, xs, ys, color, width + 1)
        return
    h, w = canvas.shape[:2]
    pts, counts = _clip_polyline(xs, ys, w, h, margin=width + 2.0)
    if style == "dashed":
        pts, counts = _dashes(pts, counts, *_dash_pattern(width))
    if len(pts):
        lines = np.split(_fixed(pts), np.cumsum(counts)[:-1])
        cv2.polylines(canvas, lines, False, color, width, cv2.LINE_AA, _SHIFT)
    # A point with no neighbour to join (a lone sample between gaps) is drawn as a dot.
    fin = np.isfinite(xs) & np.isfinite(ys)
    pair = fin[:-1] & fin[1:]
    lone = fin & ~np.concatenate([[False], pair]) & ~np.concatenate([pair, [False]])
    if lone.any():
        _dots(canvas, xs[lone], ys[lone], color, width + 1)


def _points_alpha(canvas: np.ndarray, xs: np.ndarray, ys: np.ndarray, color, radius: int, alpha: float) -> None:
    """Filled circles at ``(xs, ys)``, the whole group at opacity ``alpha`` (overlaps do not darken)."""
    layer = canvas.copy()
    _dots(layer, xs, ys, color, radius)
    changed = np.any(layer != canvas, axis=2)
    if changed.any():
        mixed = np.round(layer[changed].astype(np.float32) * alpha
                         + canvas[changed].astype(np.float32) * (1 - alpha)).astype(np.uint8)
        canvas[changed] = mixed


# ----------------------------------------------------------------------------- axes

@dataclass(frozen=True)
class _Axes:
    """The plot area ``[left, left + width) x [top, top + height)`` of a figure and its data ranges."""

    left: int
    top: int
    width: int
    height: int
    x0: float
    x1: float
    y0: float
    y1: float

    def x_px(self, x) -> np.ndarray:
        """Column (float, in the plot area) of data x."""
        return (np.asarray(x, np.float64) - self.x0) * ((self.width - 1) / (self.x1 - self.x0))

    def y_px(self, y) -> np.ndarray:
        """Row (float, in the plot area) of data y."""
        return (self.y1 - np.asarray(y, np.float64)) * ((self.height - 1) / (self.y1 - self.y0))

    def view(self, img: np.ndarray) -> np.ndarray:
        return img[self.top:self.top + self.height, self.left:self.left + self.width]


@dataclass(frozen=True)
class _Entry:
    """A legend entry: ``kind`` is a line style, ``"marker"`` (a scatter point) or ``"patch"`` (a bar)."""

    label: str
    color: tuple[int, int, int]
    kind: str
    width: int = 2


@dataclass(frozen=True)
class _Spec:
    """What a framed figure shows; ``draw(plot_area_view, axes, theme)`` paints the data."""

    size: tuple[int, int]
    title: str
    xlabel: str
    ylabel: str
    xrange: tuple[float, float]
    yrange: tuple[float, float]
    draw: Callable[[np.ndarray, _Axes, _Theme], None]
    entries: tuple[_Entry, ...]
    categories: tuple[str, ...] | None = None   # x ticks at 0, 1, ... with these labels
    grid_x: bool = True


def _figure(spec: _Spec) -> np.ndarray:
    img, placed = _compose(spec, above=False)
    if spec.entries and not placed:
        try:
            img, _ = _compose(spec, above=True)
        except ValueError:      # no room above: inside after all, over the least data
            img, _ = _compose(spec, above=False, force=True)
    return img


def _legend_layout(entries: Sequence[_Entry], th: _Theme):
    """Sizes of the legend: ``(sample_w, text widths, row height, text ascent)``."""
    sample_w = round(30 * th.legend / 0.42)
    widths = [_text_box(e.label, th.legend)[0] for e in entries]
    _, asc, desc = _text_box("Ag", th.legend)
    row_h = asc + desc + round(th.gap * 1.2)
    return sample_w, widths, row_h, asc


def _above_grid(entries, th: _Theme, avail: int) -> tuple[int, list[int]]:
    """Columns of a legend above the plot: ``(n_columns, column widths)``, as many columns as fit ``avail``."""
    sample_w, widths, _, _ = _legend_layout(entries, th)
    items = [sample_w + th.gap + w for w in widths]
    for n_cols in range(len(items), 1, -1):
        col_w = [max(items[j::n_cols]) for j in range(n_cols)]
        if sum(col_w) + 3 * th.gap * (n_cols - 1) <= avail:
            return n_cols, col_w
    return 1, [max(items)]


def _draw_sample(img: np.ndarray, e: _Entry, x: int, yc: int, sample_w: int, text_h: int) -> None:
    if e.kind in ("solid", "dashed"):
        _stroke(img, np.array([x + 1.0, x + sample_w - 4.0]), np.array([float(yc), float(yc)]), e.color,
                e.width, e.kind)
    elif e.kind == "points":
        _dots(img, np.array([x + sample_w / 2]), np.array([float(yc)]), e.color, e.width + 1)
    elif e.kind == "marker":
        _points_alpha(img, np.array([x + sample_w / 2]), np.array([float(yc)]), e.color, e.width + 1,
                      POINT_ALPHA)
    else:
        half = max(3, round(text_h * 0.6))
        pw = round(sample_w * 0.35)
        cx = x + sample_w // 2
        img[yc - half:yc + half + 1, cx - pw:cx + pw + 1] = e.color


def _legend_inside(img, spec: _Spec, th: _Theme, axes: _Axes, data: np.ndarray, force: bool = False) -> bool:
    """Draw the legend box in the first corner of the plot area free of data; False if none is.

    With ``force``, a legend that fits goes in the corner over the least data.
    """
    entries = spec.entries
    sample_w, widths, row_h, asc = _legend_layout(entries, th)
    inner = th.gap + 2
    box_w = inner + sample_w + th.gap + max(widths) + inner
    box_h = 2 * inner + len(entries) * row_h - round(th.gap * 1.2) + 2
    m = th.gap + 2
    if box_w + 2 * m > axes.width or box_h + 2 * m > axes.height:
        return False
    xs = {"right": axes.width - m - box_w, "left": m}
    ys = {"top": m, "bottom": axes.height - m - box_h}
    grow = 3
    order = (("top", "right"), ("top", "left"), ("bottom", "right"), ("bottom", "left"))
    corners = [(xs[h], ys[v]) for v, h in order]
    covered = [int(data[max(by - grow, 0):by + box_h + grow, max(bx - grow, 0):bx + box_w + grow].sum())
               for bx, by in corners]
    best = int(np.argmin(covered))      # the first of the least covered
    if covered[best] == 0 or force:
        bx, by = corners[best]
        x0, y0 = axes.left + bx, axes.top + by
        _blend_rect(img, x0, y0, x0 + box_w, y0 + box_h, WHITE, LEGEND_ALPHA)
        cv2.rectangle(img, (x0, y0), (x0 + box_w - 1, y0 + box_h - 1), LEGEND_EDGE_COLOR, 1)
        for i, e in enumerate(entries):
            yc = y0 + inner + i * row_h + asc // 2 + 1
            _draw_sample(img, e, x0 + inner, yc, sample_w, asc)
            _put(img, e.label, x0 + inner + sample_w + th.gap, yc, scale=th.legend, color=TEXT_COLOR,
                 va="center")
        return True
    return False


def _legend_above(img, spec: _Spec, th: _Theme, axes: _Axes, y0: int) -> None:
    """Draw the legend in rows above the plot area, right-aligned with it, from row ``y0``."""
    entries = spec.entries
    sample_w, _, row_h, asc = _legend_layout(entries, th)
    n_cols, col_w = _above_grid(entries, th, img.shape[1] - 2 * th.pad)
    total = sum(col_w) + 3 * th.gap * (n_cols - 1)
    x_start = max(th.pad, axes.left + axes.width - total)
    for i, e in enumerate(entries):
        r, c = divmod(i, n_cols)
        x = x_start + sum(col_w[:c]) + 3 * th.gap * c
        yc = y0 + r * row_h + asc // 2 + 1
        _draw_sample(img, e, x, yc, sample_w, asc)
        _put(img, e.label, x + sample_w + th.gap, yc, scale=th.legend, color=TEXT_COLOR, va="center")


def _compose(spec: _Spec, *, above: bool, force: bool = False) -> tuple[np.ndarray, bool]:
    """Lay out and draw a framed figure; the bool says whether a legend went inside (or was not needed)."""
    W, H = spec.size
    th = _theme(W, H)
    img = np.full((H, W, 3), 255, np.uint8)
    pad, gap = th.pad, th.gap
    _, tick_h, tick_d = _text_box("0", th.tick)
    _, lab_h, lab_d = _text_box("Ag", th.label)

    # Vertical layout: title, legend row(s) if above, plot area, tick labels, x label.
    top = pad
    title = _clean(spec.title)
    title_scale = th.title
    title_base = None
    if title:
        title, title_scale = _fit(title, W - 2 * pad, th.title, TITLE_FONT, th.thick)
        _, t_h, t_d = _text_box(title, title_scale, TITLE_FONT, th.thick)
        title_base = top + t_h
        top += t_h + t_d + pad
    legend_y0 = None
    if above and spec.entries:
        _, _, row_h, _ = _legend_layout(spec.entries, th)
        n_cols, _ = _above_grid(spec.entries, th, W - 2 * pad)
        n_rows = -(-len(spec.entries) // n_cols)
        legend_y0 = top - (pad // 2 if title else 0)
        top = legend_y0 + n_rows * row_h + gap
    top = max(top, pad // 2 + tick_h // 2 + 2)
    xlabel, ylabel = _clean(spec.xlabel), _clean(spec.ylabel)
    bottom = th.tick_len + gap + tick_h + tick_d + pad
    if xlabel:
        bottom += lab_h + lab_d + gap
    ph = H - top - bottom - 1
    if ph < _MIN_PLOT_PX:
        raise ValueError(f"size {spec.size} leaves no room for the plot; make the figure taller")

    # y ticks, then the left margin they need.
    y0, y1 = spec.yrange
    yv, ylab = _choose_ticks(y0, y1, ph, th.ytick_px)
    ylab_w = max((_text_box(t, th.tick)[0] for t in ylab), default=0)
    left = pad + ylab_w + gap + th.tick_len + 1
    if ylabel:
        left += lab_h + lab_d + gap

    # x ticks; the right margin makes room for the last tick label.
    x0, x1 = spec.xrange

    def room(labels, step_px):
        return max(_text_box(t, th.tick)[0] for t in labels) + 3 * gap <= step_px

    right = pad
    for _ in range(2):
        pw = W - left - right - 1
        if pw < _MIN_PLOT_PX:
            raise ValueError(f"size {spec.size} leaves no room for the plot; make the figure wider")
        axes = _Axes(left, top, pw, ph, x0, x1, y0, y1)
        if spec.categories is not None:
            xv = np.arange(len(spec.categories), dtype=np.float64)
            slot = pw / max(len(spec.categories), 1)
            fitted = [_fit(_clean(c), slot - 2 * gap, th.tick) for c in spec.categories]
            xlab = [t for t, _ in fitted]
            xscale = [s for _, s in fitted]
            break
        xv, xlab = _choose_ticks(x0, x1, pw, th.xtick_px, room)
        xscale = [th.tick] * len(xlab)
        if not len(xv):
            break
        over = axes.x_px(xv[-1]) + _text_box(xlab[-1], th.tick)[0] / 2 - (pw - 1)
        need = max(pad, int(math.ceil(over)) + 2)
        if need <= right:
            break
        right = need

    view = axes.view(img)
    for v in yv:
        r = int(round(float(axes.y_px(v))))
        if 0 < r < ph - 1:
            view[r, :] = GRID_COLOR
    if spec.grid_x and spec.categories is None:
        for v in xv:
            c = int(round(float(axes.x_px(v))))
            if 0 < c < pw - 1:
                view[:, c] = GRID_COLOR
    before = view.copy()
    spec.draw(view, axes, th)
    data = np.any(view != before, axis=2)

    # Frame, ticks and their labels.
    cv2.rectangle(img, (left - 1, top - 1), (left + pw, top + ph), AXIS_COLOR, 1)
    for v, t in zip(yv, ylab):
        r = top + int(round(float(axes.y_px(v))))
        cv2.line(img, (left - 1 - th.tick_len, r), (left - 1, r), AXIS_COLOR, 1)
        _put(img, t, left - 1 - th.tick_len - gap, r, scale=th.tick, color=TICK_TEXT_COLOR, ha="right",
             va="center")
    for v, t, sc in zip(xv, xlab, xscale):
        c = left + int(round(float(axes.x_px(v))))
        cv2.line(img, (c, top + ph), (c, top + ph + th.tick_len), AXIS_COLOR, 1)
        _put(img, t, c, top + ph + th.tick_len + gap + tick_h, scale=sc, color=TICK_TEXT_COLOR, ha="center")

    # Axis labels and the title, centred on the plot area.
    if xlabel:
        xlabel, sc = _fit(xlabel, W - 2 * pad, th.label)
        _put(img, xlabel, left + pw / 2, H - pad - lab_d, scale=sc, ha="center")
    if ylabel:
        ylabel, sc = _fit(ylabel, H - 2 * pad, th.label)
        _put_vertical(img, ylabel, pad - 2, top + ph / 2, scale=sc)
    if title_base is not None:
        tw = _text_box(title, title_scale, TITLE_FONT, th.thick)[0]
        cx = float(np.clip(left + pw / 2, pad + tw / 2, W - pad - tw / 2))
        _put(img, title, cx, title_base, scale=title_scale, font=TITLE_FONT, thick=th.thick, ha="center")

    if not spec.entries:
        return img, True
    if legend_y0 is not None:
        _legend_above(img, spec, th, axes, legend_y0)
        return img, True
    return img, _legend_inside(img, spec, th, axes, data, force)


def _note(view: np.ndarray, text: str, th: _Theme) -> None:
    h, w = view.shape[:2]
    _put(view, text, w / 2, h / 2, scale=th.label, color=NOTE_COLOR, ha="center", va="center")


# ----------------------------------------------------------------------------- line plot

def line_plot(series: Sequence[Series], *, title: str = "", xlabel: str = "", ylabel: str = "",
              size: tuple[int, int] = (960, 320), ylim: tuple[float, float] | None = None,
              hlines: Sequence[float] = (), legend: bool = True) -> np.ndarray:
    """Lines (trajectories) against x, e.g. the mouth opening of several methods per frame.

    Parameters
    ----------
    series : sequence of Series
        Drawn in order (the last on top); ``NaN`` in ``y`` (or ``x``) is a gap.
    title, xlabel, ylabel : str
    size : (int, int)
        ``(width, height)`` of the figure in pixels.
    ylim : (float, float), optional
        The y range; default the data's (and ``hlines``'), padded by 5 %. Data outside it
        are clipped at the frame.
    hlines : sequence of float
        Reference levels, drawn as thin grey lines behind the data.
    legend : bool
        Draw a legend of the labelled series.

    Returns
    -------
    ndarray, shape (height, width, 3), uint8
        The figure, BGR.

    Raises
    ------
    ValueError
        Not Series, a bad ``size`` or ``ylim``, or a size too small for the plot.
    """
    series = _series_list(series, "series")
    W, H = _size(size)
    ylim = _limits(ylim, "ylim")
    lines = _vector(list(hlines), "hlines")
    lines = lines[np.isfinite(lines)]
    colors = _series_colors(series)
    xy = []
    for s in series:
        x, y = s.xs(), s.y
        ok = np.isfinite(x) & np.isfinite(y)
        xy.append((np.where(ok, x, np.nan), np.where(ok, y, np.nan)))
    all_x = np.concatenate([s.xs() for s in series]) if series else np.zeros(0)
    # Lines run edge to edge; points get a margin so that the first and last are not cut in half.
    xr = _span(all_x, 0.02 if any(s.style == "points" for s in series) else 0.0) or (0.0, 1.0)
    if ylim is not None:
        yr = ylim
    else:
        ys = np.concatenate([y for _, y in xy]) if xy else np.zeros(0)
        yr = _span(ys, 0.05, lines) or (0.0, 1.0)
    has_data = any(np.isfinite(y).any() for _, y in xy)

    def draw(view, axes: _Axes, th: _Theme):
        for v in lines:
            r = float(axes.y_px(v))
            _stroke(view, np.array([0.0, axes.width - 1.0]), np.array([r, r]), NOTE_COLOR, 1, "solid")
        for s, (x, y), c in zip(series, xy, colors):
            _stroke(view, axes.x_px(x), axes.y_px(y), c, s.width, s.style)
        if not has_data:
            _note(view, "no data", th)

    entries = tuple(_Entry(_clean(s.label), c, s.style, s.width)
                    for s, c in zip(series, colors) if s.label) if legend else ()
    return _figure(_Spec((W, H), title, xlabel, ylabel, xr, yr, draw, entries))


# ----------------------------------------------------------------------------- scatter plot

def _ellipse(x: np.ndarray, y: np.ndarray, n_sd: float = 2.0, n: int = 181) -> np.ndarray | None:
    """Points (n, 2) of the ``n_sd``-s.d. covariance ellipse of the cloud ``(x, y)``; None if under 3 points."""
    if len(x) < 3:
        return None
    cov = np.cov(np.stack([x, y]))
    if not np.all(np.isfinite(cov)):
        return None
    vals, vecs = np.linalg.eigh(cov)
    radii = n_sd * np.sqrt(np.clip(vals, 0.0, None))
    t = np.linspace(0.0, 2.0 * np.pi, n)
    circle = np.stack([np.cos(t), np.sin(t)])
    pts = (vecs @ (radii[:, None] * circle)).T
    return pts + np.array([x.mean(), y.mean()])


def scatter_plot(groups: Sequence[Series], *, title: str = "", xlabel: str = "", ylabel: str = "",
                 size: tuple[int, int] = (480, 480), ellipses: bool = True) -> np.ndarray:
    """Point clouds, e.g. two speakers' speech parameters (paper Fig. 11).

    Parameters
    ----------
    groups : sequence of Series
        Each a cloud of points ``(x[i], y[i])``, in any order; ``x`` must be given. Points
        with a non-finite coordinate are left out. Points are drawn semi-transparent with
        radius ``width + 1``; the style is not used.
    title, xlabel, ylabel : str
    size : (int, int)
        ``(width, height)`` of the figure in pixels.
    ellipses : bool
        Draw each group's 2-s.d. covariance ellipse (drawn in data coordinates, so correct
        for unequal axis scales) and mark its mean with a cross, in the group's colour.
        A group of fewer than 3 points has none.

    Returns
    -------
    ndarray, shape (height, width, 3), uint8

    Raises
    ------
    ValueError
        A group without ``x``, not Series, or a bad size.
    """
    groups = _series_list(groups, "groups")
    W, H = _size(size)
    for i, g in enumerate(groups):
        if g.x is None:
            raise ValueError(f"scatter_plot: group {i} ({g.label!r}) has no x; a point cloud needs x and y")
    colors = _series_colors(groups)
    clouds, shapes = [], []
    for g in groups:
        ok = np.isfinite(g.x) & np.isfinite(g.y)
        x, y = g.x[ok], g.y[ok]
        clouds.append((x, y))
        shapes.append(_ellipse(x, y) if ellipses else None)
    ex = [e[:, 0] for e in shapes if e is not None]
    ey = [e[:, 1] for e in shapes if e is not None]
    xr = _span(np.concatenate([c[0] for c in clouds] + ex) if clouds else np.zeros(0), 0.05) or (0.0, 1.0)
    yr = _span(np.concatenate([c[1] for c in clouds] + ey) if clouds else np.zeros(0), 0.05) or (0.0, 1.0)
    has_data = any(len(c[0]) for c in clouds)

    def draw(view, axes: _Axes, th: _Theme):
        for g, (x, y), c in zip(groups, clouds, colors):
            _points_alpha(view, axes.x_px(x), axes.y_px(y), c, g.width + 1, POINT_ALPHA)
        for g, (x, y), e, c in zip(groups, clouds, shapes, colors):
            if e is None:
                continue
            _stroke(view, axes.x_px(e[:, 0]), axes.y_px(e[:, 1]), c, 2, "solid")
            mx, my = float(axes.x_px(x.mean())), float(axes.y_px(y.mean()))
            arm = 3 + g.width
            _stroke(view, np.array([mx - arm, mx + arm]), np.array([my, my]), c, 2, "solid")
            _stroke(view, np.array([mx, mx]), np.array([my - arm, my + arm]), c, 2, "solid")
        if not has_data:
            _note(view, "no data", th)

    entries = tuple(_Entry(_clean(g.label), c, "marker", g.width) for g, c in zip(groups, colors) if g.label)
    return _figure(_Spec((W, H), title, xlabel, ylabel, xr, yr, draw, entries))


# ----------------------------------------------------------------------------- bar plot

def bar_plot(categories: Sequence[str], groups: Mapping[str, Sequence[float]], *, title: str = "",
             ylabel: str = "", size: tuple[int, int] = (960, 320), target: float | None = None,
             ylim: tuple[float, float] | None = None) -> np.ndarray:
    """Grouped bars: one group per category (e.g. fold), one bar per key of ``groups`` (e.g. method).

    Parameters
    ----------
    categories : sequence of str, length n_categories
        Labels under the groups of bars.
    groups : mapping of str to sequence of float, each of length n_categories
        One bar colour per key (the colours of :data:`PALETTE` in order), named in the
        legend. A ``NaN`` (or ``None``) value draws a small "n/a" instead of its bar;
        negative values go below a zero line.
    title, ylabel : str
    size : (int, int)
        ``(width, height)`` of the figure in pixels.
    target : float, optional
        A level drawn as a dashed line labelled "target".
    ylim : (float, float), optional
        The y range; default from zero (or the lowest value) to the highest value or
        target, padded by 5 % away from zero.

    Returns
    -------
    ndarray, shape (height, width, 3), uint8

    Raises
    ------
    ValueError
        A group with a number of values other than ``len(categories)``, a non-finite
        target, a bad size or ylim.
    """
    cats = tuple(_clean(c) for c in categories)
    if not isinstance(groups, Mapping):
        raise ValueError(f"groups must be a mapping of name to values, got {type(groups).__name__}")
    names = [str(k) for k in groups]
    values = []
    for k, v in groups.items():
        arr = _vector([np.nan if e is None else e for e in v], f"groups[{k!r}]")
        if len(arr) != len(cats):
            raise ValueError(f"groups[{k!r}] has {len(arr)} values but there are {len(cats)} categories; "
                             "give one value per category")
        values.append(arr)
    W, H = _size(size)
    ylim = _limits(ylim, "ylim")
    if target is not None:
        target = float(target)
        if not math.isfinite(target):
            raise ValueError(f"target must be a finite number or None, got {target!r}")
    vals = np.array(values, np.float64).reshape(len(names), len(cats))
    if ylim is not None:
        yr = ylim
    else:
        finite = vals[np.isfinite(vals)]
        extra = [] if target is None else [target]
        pts = np.concatenate([finite, extra, [0.0]])
        lo, hi = float(pts.min()), float(pts.max())
        if hi == lo:
            hi = 1.0
        d = 0.05 * (hi - lo)
        yr = (lo - d if lo < 0 else lo, hi + d if hi > 0 else hi)
    n_g = max(len(names), 1)
    colors = [PALETTE[i % len(PALETTE)] for i in range(len(names))]
    has_data = bool(np.isfinite(vals).any())

    def draw(view, axes: _Axes, th: _Theme):
        ph, pw = view.shape[:2]
        zero = float(np.clip(axes.y_px(0.0), -1.0, ph))
        z = int(round(zero))
        bw = 0.8 / n_g
        for gi, color in enumerate(colors):
            for ci in range(len(cats)):
                a = float(axes.x_px(ci - 0.4 + gi * bw))
                b = float(axes.x_px(ci - 0.4 + (gi + 1) * bw))
                inset = 1.0 if b - a > 8 else 0.0
                c0, c1 = int(math.ceil(a + inset)), int(math.floor(b - inset))
                c1 = max(c1, c0)
                v = vals[gi, ci]
                if not math.isfinite(v):
                    cx = (a + b) / 2
                    text, sc = _fit("n/a", max(b - a, 4), th.note, min_scale=0.25)
                    yb = min(z, ph) - 3 if axes.y_px(0.0) > 12 else 14
                    _put(view, text, cx, yb, scale=sc, color=NOTE_COLOR, ha="center")
                    continue
                r = float(axes.y_px(v))
                r0, r1 = sorted((int(round(r)), z))
                view[max(r0, 0):max(min(r1 + 1, ph), 0), max(c0, 0):min(c1 + 1, pw)] = color
        if axes.y0 < 0 < axes.y1:
            view[z, :] = AXIS_COLOR
        if target is not None:
            r = float(axes.y_px(target))
            if -1 <= r <= ph:
                _stroke(view, np.array([0.0, pw - 1.0]), np.array([r, r]), TARGET_COLOR, 2, "dashed")
                tw, t_h, t_d = _text_box("target", th.note)
                yb = r - 5 if r - 5 - t_h > 2 else r + 6 + t_h
                x1 = pw - th.gap
                _blend_rect(view, int(x1 - tw - 3), int(yb - t_h - 3), int(x1 + 3), int(yb + t_d + 2), WHITE, 0.8)
                _put(view, "target", x1, yb, scale=th.note, color=TARGET_COLOR, ha="right")
        if not has_data:
            _note(view, "no data", th)

    entries = tuple(_Entry(_clean(n), c, "patch") for n, c in zip(names, colors) if n)
    xr = (-0.5, len(cats) - 0.5) if cats else (-0.5, 0.5)
    return _figure(_Spec((W, H), title, "", ylabel, xr, yr, draw, entries, categories=cats, grid_x=False))


# ----------------------------------------------------------------------------- images

def _fit_into(img: np.ndarray, cw: int, ch: int) -> np.ndarray:
    """``img`` scaled to fit a ``cw`` x ``ch`` cell (aspect kept), centred on white, shape (ch, cw, 3)."""
    h, w = img.shape[:2]
    s = min(cw / w, ch / h)
    nw, nh = max(1, int(round(w * s))), max(1, int(round(h * s)))
    if (nw, nh) != (w, h):
        interp = cv2.INTER_AREA if s < 1 else cv2.INTER_CUBIC
        img = cv2.resize(img, (nw, nh), interpolation=interp)
    if (nw, nh) == (cw, ch):
        return img
    cell = np.full((ch, cw, 3), 255, np.uint8)
    x0, y0 = (cw - nw) // 2, (ch - nh) // 2
    cell[y0:y0 + nh, x0:x0 + nw] = img
    return cell


def image_grid(cells: Sequence[Sequence[np.ndarray | None]], *, row_labels: Sequence[str] = (),
               col_labels: Sequence[str] = (), cell_size: tuple[int, int] | None = None,
               title: str = "") -> np.ndarray:
    """A contact sheet: rows x columns of images with labels left of the rows and above the columns.

    Parameters
    ----------
    cells : sequence of rows, each a sequence of images or None
        Images are BGR uint8 ``(h, w, 3)``, grey uint8 ``(h, w)`` or BGRA (composited on
        white). Each is scaled to fit its cell with its aspect ratio kept (centred, the
        rest white); ``None`` is an empty grey cell, as is the missing end of a short row.
    row_labels, col_labels : sequence of str
        Labels of the first rows / columns (fewer than the rows / columns is allowed).
    cell_size : (int, int), optional
        ``(width, height)`` of a cell; default the first image's size, or 128 x 128.
    title : str

    Returns
    -------
    ndarray, shape (H, W, 3), uint8
        Without labels or title, ``H = 2 * GRID_MARGIN + rows * ch + (rows - 1) * GRID_GAP``
        and ``W = 2 * GRID_MARGIN + cols * cw + (cols - 1) * GRID_GAP``.

    Raises
    ------
    ValueError
        No cells, an image that is not uint8 BGR or grey, or a bad cell size.
    """
    rows = [list(r) for r in cells]
    n_rows = len(rows)
    n_cols = max((len(r) for r in rows), default=0)
    if n_rows == 0 or n_cols == 0:
        raise ValueError("image_grid needs at least one cell")
    images = [[None if c is None else _image(c, f"cells[{i}][{j}]") for j, c in enumerate(r)]
              for i, r in enumerate(rows)]
    if cell_size is None:
        first = next((c for r in images for c in r if c is not None), None)
        cw, ch = (128, 128) if first is None else (first.shape[1], first.shape[0])
    else:
        cw, ch = _size(cell_size, "cell_size")
    row_labels = [_clean(t) for t in row_labels][:n_rows]
    col_labels = [_clean(t) for t in col_labels][:n_cols]
    k = float(np.clip(math.sqrt(cw * ch) / 128.0, 0.9, 2.0))
    scale, tscale, thick = 0.45 * k, 0.58 * k, 1 if k < 1.6 else 2
    m, g = GRID_MARGIN, GRID_GAP
    gap_lbl = round(6 * k)
    _, a_h, a_d = _text_box("Ag", scale)

    # Row labels: at most twice a cell wide, shrunk or cut to fit.
    max_row_w = max(2 * cw, 120)
    row_fit = [_fit(t, max_row_w, scale) for t in row_labels]
    row_w = max((_text_box(t, s)[0] for t, s in row_fit), default=0)
    left = m + (row_w + gap_lbl if row_w else 0)
    top = m
    title = _clean(title)
    if title:
        grid_w = n_cols * cw + (n_cols - 1) * g
        title, tscale = _fit(title, left + grid_w + m - 2 * m, tscale, TITLE_FONT, thick)
        _, t_h, t_d = _text_box(title, tscale, TITLE_FONT, thick)
        title_base = top + t_h
        top += t_h + t_d + gap_lbl
    col_fit = [_fit(t, cw - 2, scale) for t in col_labels]
    if any(t for t, _ in col_fit):
        top += a_h + a_d + gap_lbl
    W = left + n_cols * cw + (n_cols - 1) * g + m
    H = top + n_rows * ch + (n_rows - 1) * g + m
    out = np.full((H, W, 3), 255, np.uint8)
    for i in range(n_rows):
        y = top + i * (ch + g)
        for j in range(n_cols):
            x = left + j * (cw + g)
            img = images[i][j] if j < len(images[i]) else None
            if img is None:
                out[y:y + ch, x:x + cw] = EMPTY_CELL_COLOR
            else:
                out[y:y + ch, x:x + cw] = _fit_into(img, cw, ch)
                if img.shape[1] * ch != img.shape[0] * cw:   # letterboxed: show the cell's edge
                    cv2.rectangle(out, (x, y), (x + cw - 1, y + ch - 1), CELL_EDGE_COLOR, 1)
        if i < len(row_fit):
            t, s = row_fit[i]
            _put(out, t, left - gap_lbl, y + ch / 2, scale=s, ha="right", va="center")
    for j, (t, s) in enumerate(col_fit):
        x = left + j * (cw + g)
        _put(out, t, x + cw / 2, top - gap_lbl - a_d, scale=s, ha="center")
    if title:
        grid_cx = left + (n_cols * cw + (n_cols - 1) * g) / 2
        tw = _text_box(title, tscale, TITLE_FONT, thick)[0]
        cx = float(np.clip(grid_cx, m + tw / 2, W - m - tw / 2))
        _put(out, title, cx, title_base, scale=tscale, font=TITLE_FONT, thick=thick, ha="center")
    return out


def stack(images: Sequence[np.ndarray], *, columns: int = 1, gap: int = 8) -> np.ndarray:
    """Panels (figures) side by side and one under another, on white.

    Parameters
    ----------
    images : sequence of ndarray
        BGR uint8 ``(h, w, 3)`` or grey uint8 ``(h, w)`` images, placed row by row.
    columns : int
        Panels per row.
    gap : int
        White pixels between panels (none around them).

    Returns
    -------
    ndarray, shape (H, W, 3), uint8
        Each column is as wide as its widest panel and each row as tall as its tallest;
        a smaller panel is centred horizontally at the top of its place.

    Raises
    ------
    ValueError
        No images, an image that is not uint8 BGR or grey, ``columns < 1`` or ``gap < 0``.
    """
    imgs = [_image(im, f"images[{i}]") for i, im in enumerate(images)]
    if not imgs:
        raise ValueError("stack needs at least one image")
    if isinstance(columns, bool) or not isinstance(columns, (int, np.integer)) or columns < 1:
        raise ValueError(f"columns must be an integer of at least 1, got {columns!r}")
    if isinstance(gap, bool) or not isinstance(gap, (int, np.integer)) or gap < 0:
        raise ValueError(f"gap must be a non-negative integer number of pixels, got {gap!r}")
    n_cols = min(int(columns), len(imgs))
    n_rows = -(-len(imgs) // n_cols)
    col_w = [max(im.shape[1] for im in imgs[j::n_cols]) for j in range(n_cols)]
    row_h = [max(im.shape[0] for im in imgs[i * n_cols:(i + 1) * n_cols]) for i in range(n_rows)]
    out = np.full((sum(row_h) + gap * (n_rows - 1), sum(col_w) + gap * (n_cols - 1), 3), 255, np.uint8)
    for k, im in enumerate(imgs):
        i, j = divmod(k, n_cols)
        y = sum(row_h[:i]) + gap * i
        x = sum(col_w[:j]) + gap * j + (col_w[j] - im.shape[1]) // 2
        out[y:y + im.shape[0], x:x + im.shape[1]] = im
    return out


# ----------------------------------------------------------------------------- files

def encode_png(image: np.ndarray) -> bytes:
    """The PNG file bytes of a BGR ``(H, W, 3)``, BGRA ``(H, W, 4)`` or grey ``(H, W)`` uint8 image.

    Raises
    ------
    ValueError
        Not a uint8 image of one of those shapes, or OpenCV cannot encode it.
    """
    if not isinstance(image, np.ndarray):
        raise ValueError(f"image must be a numpy uint8 array, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise ValueError(f"image must be uint8 (BGR (H, W, 3) or grey (H, W)), got dtype {image.dtype}")
    if not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] in (1, 3, 4))):
        raise ValueError(f"image must be BGR (H, W, 3), BGRA (H, W, 4) or grey (H, W), got shape {image.shape}")
    if image.shape[0] == 0 or image.shape[1] == 0:
        raise ValueError(f"image is empty (shape {image.shape})")
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(image))
    if not ok:
        raise ValueError(f"OpenCV could not encode the image of shape {image.shape} as PNG")
    return _marked_png(buf.tobytes())


def _marked_png(png: bytes) -> bytes:
    """``png`` with a ``tEXt`` chunk ``Software: written by hierface`` right after its header.

    The mark tells an image hierface wrote from a user's (docs/adr/0008): only the former is
    replaced by an export. Image viewers show it as the file's software.
    """
    data = b"Software\x00" + WRITTEN_BY.encode("latin-1")
    chunk = struct.pack(">I", len(data)) + b"tEXt" + data + struct.pack(">I", zlib.crc32(b"tEXt" + data))
    end_of_header = len(PNG_SIGNATURE) + 8 + 13 + 4     # the IHDR chunk: length, type, 13 bytes, CRC
    return png[:end_of_header] + chunk + png[end_of_header:]


def write_png(path: str | os.PathLike, image: np.ndarray) -> None:
    """Write ``image`` as a PNG file at ``path``, atomically.

    The bytes go to a hidden temporary file in the same folder, which is flushed to disk
    and then moved over ``path`` (:func:`hierface_core.files.store.atomic_write_bytes`):
    an existing file is replaced whole or left untouched, and on an error no temporary is
    left behind.

    Raises
    ------
    ValueError
        ``image`` is not a uint8 image (see :func:`encode_png`); nothing is written.
    OutputError
        ``path`` is a folder, or its folder cannot be written.
    """
    atomic_write_bytes(path, encode_png(image))
