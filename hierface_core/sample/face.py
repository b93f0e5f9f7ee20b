"""A synthetic face whose 82 landmarks are known exactly, and its renderer.

The face is built in *face units*: one unit is the inter-ocular distance (IOD),
the origin is the midpoint between the eye centroids, x to the right, y down.
:data:`NEUTRAL_FACE` holds the 82 template points of the rest face (mouth
closed, eyes open, symmetric) in those units; proportions follow a real face in
the project's landmark scheme. :func:`shape_from_params` deforms it (mouth, jaw,
eyelids), then places it in the image with a head pose (in-plane rotation about
the neck and a translation). :func:`render_face` draws a face *from* such a shape:
every contour is drawn at its landmarks, so the landmarks are the exact truth of
the picture.

Only the mouth, the jaw and the eyelids move relative to the head: brows, eye
corners and nose are rigid, which lets :func:`render_face` recover the head pose
from the landmarks alone.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

from hierface_core.files.landmarks import GROUPS, N_POINTS

__all__ = [
    "CAPTION",
    "DIPHTHONGS",
    "FaceLayout",
    "MouthParams",
    "NEUTRAL_FACE",
    "REST",
    "RIGID_POINTS",
    "SKIN_TONE",
    "VISEME_TARGETS",
    "face_layout",
    "head_pose",
    "neutral_shape",
    "render_face",
    "shape_from_params",
    "viseme_target",
]

#: Caption drawn in a corner of every rendered frame.
CAPTION = "synthetic sample speaker"
#: Default skin colour, BGR.
SKIN_TONE = (128, 160, 212)

# ------------------------------------------------------------------ the rest face


def _mirror(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    return [(-x, y) for x, y in points]


def _neutral_face_units() -> np.ndarray:
    jaw_left = [(-1.14, 0.22), (-1.125, 0.48), (-1.085, 0.74), (-1.015, 0.99), (-0.915, 1.22),
                (-0.785, 1.42), (-0.625, 1.585), (-0.33, 1.74)]
    jaw = jaw_left + [(0.0, 1.79)] + _mirror(jaw_left[::-1])
    # brow: upper contour outer -> inner, then lower contour inner -> outer
    brow_left = [(-0.92, -0.22), (-0.81, -0.315), (-0.65, -0.355), (-0.45, -0.345), (-0.22, -0.295),
                 (-0.20, -0.185), (-0.44, -0.235), (-0.63, -0.25), (-0.78, -0.235), (-0.885, -0.185)]
    # right brow in the same clockwise order: upper inner -> outer, lower outer -> inner
    m = _mirror(brow_left)
    brow_right = [m[4], m[3], m[2], m[1], m[0], m[9], m[8], m[7], m[6], m[5]]
    # eye: outer corner, upper lid, inner corner, lower lid (clockwise)
    eye_left = [(-0.72, 0.0), (-0.62, -0.075), (-0.50, -0.092), (-0.38, -0.072), (-0.28, 0.015),
                (-0.38, 0.062), (-0.50, 0.074), (-0.62, 0.056)]
    e = _mirror(eye_left)
    eye_right = [e[4], e[3], e[2], e[1], e[0], e[7], e[6], e[5]]
    nose = [(0.0, -0.02), (0.0, 0.13), (0.0, 0.37), (0.0, 0.60),
            (-0.25, 0.715), (-0.12, 0.77), (0.0, 0.79), (0.12, 0.77), (0.25, 0.715)]
    pts = jaw + brow_left + brow_right + eye_left + eye_right + nose
    arr = np.array(pts, dtype=np.float64)
    # the eye centroids are at x = -0.5 and 0.5: one face unit is the IOD
    return np.vstack([arr, _mouth_points(MouthParams())])


# ------------------------------------------------------------------ mouth parameters


@dataclass(frozen=True)
class MouthParams:
    """Articulation of the mouth, in face units (IOD = 1) where stated.

    Attributes
    ----------
    open : float
        Inner-lip opening (distance of points 76-80), face units; 0 closes the lips.
    width : float
        Spreading (> 0, as in "see") or narrowing (< 0) of the mouth, -1..1.
    rounding : float
        Lip rounding and protrusion (0..1, "moon", "ship"): narrower, rounder, fuller lips.
    jaw : float
        Jaw drop beyond what the opening implies, 0..1 (open vowels).
    tuck : float
        Lower lip raised to the upper teeth ("f", "v"), 0..1.
    press : float
        Lips pressed together ("p", "b", "m"), 0..1.
    tongue : float
        Tongue tip raised to the teeth or gum (0..1); drawn only, no landmark moves.
    """

    open: float = 0.0
    width: float = 0.0
    rounding: float = 0.0
    jaw: float = 0.0
    tuck: float = 0.0
    press: float = 0.0
    tongue: float = 0.0

    def as_array(self) -> np.ndarray:
        """``(7,)`` float64 in field order."""
        return np.array([self.open, self.width, self.rounding, self.jaw, self.tuck,
                         self.press, self.tongue], dtype=np.float64)

    @classmethod
    def from_array(cls, values) -> "MouthParams":
        v = [float(x) for x in values]
        return cls(*v)


#: Mouth at rest: lips lightly closed.
REST = MouthParams()

_MOUTH_Y = 1.10          # lip line at rest
_HW_INNER = 0.33         # inner mouth corner half-width at rest
_UPPER_SHARE = 0.25      # share of the opening taken by the upper lip moving up
_JAW_PER_OPEN = 0.62     # chin drop per unit of the lower lip's drop
_JAW_EXTRA = 0.07        # chin drop at jaw = 1 on top of that
_PIVOT = (0.0, 2.3)      # head-pose rotation centre (the neck), face units


def _lip_profile(u: np.ndarray, rounding: float) -> np.ndarray:
    """Opening profile across the mouth, 1 at the centre, 0 at the corners."""
    u = np.clip(np.abs(u), 0.0, 1.0)
    p = 0.95 - 0.45 * np.clip(rounding, 0.0, 1.0)
    return (1.0 - u**2) ** p


def _mouth_geometry(mp: MouthParams) -> dict:
    o = max(0.0, float(mp.open))
    w = float(np.clip(mp.width, -1.0, 1.0))
    r = float(np.clip(mp.rounding, 0.0, 1.0))
    tuck = float(np.clip(mp.tuck, 0.0, 1.0))
    press = float(np.clip(mp.press, 0.0, 1.0))
    scale_w = (1.0 + 0.16 * w) * (1.0 - 0.30 * r) * (1.0 - 0.06 * min(o / 0.4, 1.0))
    hw_i = _HW_INNER * scale_w
    hw_o = hw_i + 0.04 * (1.0 - 0.3 * r)
    # f, v: the upper lip lifts off the teeth and the lower lip rises to meet them,
    # so that the opening (points 76-80) stays `open`
    upper_raise = _UPPER_SHARE * o + 0.045 * tuck
    lower_drop = (1.0 - _UPPER_SHARE) * o - 0.045 * tuck
    jaw_drop = _JAW_PER_OPEN * max(lower_drop, 0.0) + _JAW_EXTRA * float(np.clip(mp.jaw, 0.0, 1.0))
    corner_y = _MOUTH_Y + 0.18 * max(lower_drop, 0.0) - 0.15 * upper_raise
    stretch = 1.0 - 0.22 * min(o / 0.4, 1.0)
    thick_u = stretch * (1.0 + 0.45 * r) * (1.0 - 0.28 * press) * (1.0 - 0.15 * tuck)
    thick_l = stretch * (1.0 + 0.35 * r) * (1.0 - 0.28 * press) * (1.0 - 0.45 * tuck)
    return dict(o=o, r=r, hw_i=hw_i, hw_o=hw_o, top=_MOUTH_Y - upper_raise,
                bottom=_MOUTH_Y + lower_drop, corner_y=corner_y, jaw_drop=jaw_drop,
                thick_u=thick_u, thick_l=thick_l, tuck=tuck)


def _mouth_points(mp: MouthParams) -> np.ndarray:
    """The 20 lip points (62-81) of the head-fixed mouth, face units."""
    g = _mouth_geometry(mp)
    hw_i, hw_o, r = g["hw_i"], g["hw_o"], g["r"]
    top, bottom, cy = g["top"], g["bottom"], g["corner_y"]

    def inner_upper(x):
        return cy + (top - cy) * _lip_profile(x / hw_i, r) if hw_i > 0 else cy

    def inner_lower(x):
        return cy + (bottom - cy) * _lip_profile(x / hw_i, r) if hw_i > 0 else cy

    # rest-face heights of the upper lip (centre dip, cupid's bow peaks, near corner)
    tu = {0.0: 0.078, 0.30: 0.104, 0.76: 0.058}
    tl = {0.0: 0.128, 0.32: 0.118, 0.76: 0.068}
    ku = g["thick_u"]
    kl = g["thick_l"]
    upper_x = [-0.76, -0.30, 0.0, 0.30, 0.76]
    lower_x = [0.76, 0.32, 0.0, -0.32, -0.76]
    outer = [(-hw_o, cy)]
    for u in upper_x:
        x = u * hw_o
        outer.append((x, inner_upper(min(abs(x), hw_i) * np.sign(x)) - ku * tu[abs(u)]))
    outer.append((hw_o, cy))
    for u in lower_x:
        x = u * hw_o
        outer.append((x, inner_lower(min(abs(x), hw_i) * np.sign(x)) + kl * tl[abs(u)]))
    inner = [(-hw_i, cy), (-0.5 * hw_i, inner_upper(-0.5 * hw_i)), (0.0, top),
             (0.5 * hw_i, inner_upper(0.5 * hw_i)), (hw_i, cy),
             (0.5 * hw_i, inner_lower(0.5 * hw_i)), (0.0, bottom), (-0.5 * hw_i, inner_lower(-0.5 * hw_i))]
    return np.array(outer + inner, dtype=np.float64)


#: Points that move only with the head: brows, eye corners, nose.
RIGID_POINTS = np.array(list(range(17, 37)) + [37, 41, 45, 49] + list(range(53, 62)), dtype=np.int64)


# ------------------------------------------------------------------ visemes

def _mp(open_, width=0.0, rounding=0.0, jaw=0.0, tuck=0.0, press=0.0, tongue=0.0):
    return MouthParams(open_, width, rounding, jaw, tuck, press, tongue)


#: eSpeak NG phoneme mnemonic (stress marks removed) -> mouth target. The postures
#: are those of Table 1 of Cosker et al. 2004 (training vocabulary) and the usual
#: English viseme classes.
VISEME_TARGETS: dict[str, MouthParams] = {
    # lips shut: mock, bin, spark, pin
    "p": _mp(0.0, press=1.0), "b": _mp(0.0, press=0.8), "m": _mp(0.0, press=0.6),
    # lip to teeth: fit, heavy
    "f": _mp(0.07, width=0.05, tuck=1.0), "v": _mp(0.065, width=0.05, tuck=0.9),
    # narrow: we
    "w": _mp(0.06, width=-0.6, rounding=0.9),
    # puckered lips: moon
    "u:": _mp(0.09, width=-0.7, rounding=1.0),
    # small oval: wharf, good
    "U": _mp(0.15, width=-0.35, rounding=0.7), "O@": _mp(0.24, width=-0.3, rounding=0.65),
    # widely open: farm
    "A@": _mp(0.42, width=0.05, jaw=1.0), "A:": _mp(0.42, width=0.05, jaw=1.0),
    "aa": _mp(0.40, width=0.05, jaw=0.9),
    # elliptical: up, upon, fur
    "V": _mp(0.30, width=0.0, jaw=0.4), "@": _mp(0.17), "3:": _mp(0.16, width=-0.1, rounding=0.25),
    "3": _mp(0.15, width=-0.05, rounding=0.15), "@2": _mp(0.15), "@5": _mp(0.15, rounding=0.3),
    "a#": _mp(0.24, jaw=0.2),
    # elliptical puckered: free
    "r": _mp(0.10, width=-0.4, rounding=0.6), "r-": _mp(0.10, width=-0.35, rounding=0.5),
    # relaxed narrow: pit, believe, youth
    "I": _mp(0.15, width=0.15), "I2": _mp(0.12, width=0.15), "I#": _mp(0.13, width=0.1),
    "i": _mp(0.13, width=0.25), "j": _mp(0.09, width=0.2),
    # front tongue: thin, then
    "T": _mp(0.10, width=0.05, tongue=1.0), "D": _mp(0.10, width=0.05, tongue=1.0),
    # tongue to gum: time, dime, nine
    "t": _mp(0.09, width=0.05, tongue=0.8), "d": _mp(0.09, width=0.05, tongue=0.8),
    "n": _mp(0.09, width=0.05, tongue=0.8), "n-": _mp(0.10, tongue=0.8),
    # tip to gum: leaf
    "l": _mp(0.16, tongue=0.9), "@L": _mp(0.14, tongue=0.7), "l/": _mp(0.14, tongue=0.7),
    # spherical triangle: all, form
    "O:": _mp(0.30, width=-0.35, rounding=0.6, jaw=0.3), "O": _mp(0.30, width=-0.3, rounding=0.55),
    # tightened narrow: see, zebra
    "s": _mp(0.04, width=0.25), "z": _mp(0.04, width=0.25), "i:": _mp(0.11, width=0.35),
    # large oval: mat
    "a": _mp(0.36, width=0.15, jaw=0.6),
    # protrusion: ship, measure, chip, jam, gentle
    "S": _mp(0.08, width=-0.35, rounding=0.85), "Z": _mp(0.08, width=-0.35, rounding=0.85),
    "tS": _mp(0.07, width=-0.35, rounding=0.85), "dZ": _mp(0.07, width=-0.35, rounding=0.85),
    # medium oval: let, care
    "E": _mp(0.26, width=0.15, jaw=0.2), "e": _mp(0.24, width=0.15), "e@": _mp(0.28, width=0.05, jaw=0.2),
    # undefined open: keep, go, rank, rang
    "k": _mp(0.14), "g": _mp(0.14), "N": _mp(0.12), "x": _mp(0.14), "h": _mp(0.20),
    # other vowels
    "0": _mp(0.34, width=-0.15, rounding=0.35, jaw=0.5), "aI": _mp(0.34, width=0.1, jaw=0.5),
    "aU": _mp(0.32, rounding=0.3, jaw=0.4), "oU": _mp(0.22, width=-0.3, rounding=0.6),
    "eI": _mp(0.20, width=0.2), "OI": _mp(0.24, rounding=0.5), "i@": _mp(0.16, width=0.1),
    "i@3": _mp(0.16, width=0.1), "U@": _mp(0.16, rounding=0.5), "aI@": _mp(0.30, jaw=0.4),
    "aU@": _mp(0.30, rounding=0.3, jaw=0.3), "o@": _mp(0.24, width=-0.3, rounding=0.6),
    "?": _mp(0.05),
    # pauses: rest
    "_": REST, "_:": REST, "_!": REST, "": REST,
}

#: Diphthongs: their two component targets, reached at 30 % and 75 % of the segment.
DIPHTHONGS: dict[str, tuple[str, str]] = {
    "aI": ("a", "I"), "aU": ("a", "U"), "oU": ("@", "U"), "eI": ("E", "I"), "OI": ("O:", "I"),
    "i@": ("I", "@"), "i@3": ("I", "@"), "e@": ("E", "@"), "U@": ("U", "@"), "aI@": ("a", "@"),
    "aU@": ("a", "@"), "o@": ("O@", "@"),
}

_VOWEL_START = set("aAeEiIoOuUV03@")


def viseme_target(phoneme: str) -> MouthParams:
    """Mouth target of an eSpeak mnemonic (stress marks ignored).

    Unknown mnemonics fall back on their base letters, then on a mid-open vowel
    or a slightly open consonant.
    """
    p = phoneme.lstrip("',%=")
    if p in VISEME_TARGETS:
        return VISEME_TARGETS[p]
    base = p.rstrip("#0123456789/-")
    if base in VISEME_TARGETS:
        return VISEME_TARGETS[base]
    if base[:2] in VISEME_TARGETS:
        return VISEME_TARGETS[base[:2]]
    if base[:1] in VISEME_TARGETS:
        return VISEME_TARGETS[base[:1]]
    return _mp(0.20) if p[:1] in _VOWEL_START else _mp(0.10)


# ------------------------------------------------------------------ placing the face


@dataclass(frozen=True)
class FaceLayout:
    """Where the rest face sits in an image of ``size`` = (width, height).

    Attributes
    ----------
    size : (int, int)
    origin : (float, float)
        Pixel position of the face-unit origin (between the eyes) at rest.
    scale : float
        Pixels per face unit (the IOD in pixels).
    """

    size: tuple[int, int]
    origin: tuple[float, float]
    scale: float

    def matrix(self, angle: float = 0.0, shift: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
        """``(2, 3)`` affine from face units to pixels for a head pose.

        ``angle`` (degrees, positive turns the head clockwise on screen) rotates
        about the neck; ``shift`` (pixels) translates.
        """
        a = np.deg2rad(angle)
        c, s = np.cos(a), np.sin(a)
        rot = self.scale * np.array([[c, -s], [s, c]])
        pivot = np.asarray(_PIVOT)
        origin = np.asarray(self.origin)
        # x_px = origin + scale * pivot + R (p - pivot) + shift
        t = origin + self.scale * pivot - rot @ pivot + np.asarray(shift, dtype=np.float64)
        return np.hstack([rot, t[:, None]])


def face_layout(size: tuple[int, int]) -> FaceLayout:
    """The layout of the sample face in a ``(width, height)`` image."""
    w, h = int(size[0]), int(size[1])
    unit = min(w, h)
    return FaceLayout((w, h), (w / 2.0, 0.40 * h), 0.19 * unit)


def _apply(m: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return pts @ m[:, :2].T + m[:, 2]


def _face_units_shape(mouth: MouthParams, blink: float) -> np.ndarray:
    """The deformed face in face units, ``(82, 2)``."""
    pts = NEUTRAL_FACE.copy()
    g = _mouth_geometry(mouth)
    pts[62:82] = _mouth_points(mouth)
    # jaw: drops with the mouth, most at the chin, a little inward at the sides
    jaw = pts[0:17]
    wgt = np.clip((jaw[:, 1] - 0.25) / (1.79 - 0.25), 0.0, 1.0) ** 1.3
    d = g["jaw_drop"]
    jaw[:, 1] += d * wgt
    jaw[:, 0] -= 0.05 * d * np.sign(jaw[:, 0]) * wgt * (1 - wgt)
    # eyelids: upper and lower lid meet on a line 20 % above the lower lid
    b = float(np.clip(blink, 0.0, 1.0))
    if b > 0:
        for up, low in (((38, 39, 40), (44, 43, 42)), ((46, 47, 48), (52, 51, 50))):
            up, low = list(up), list(low)
            yu, yl = pts[up, 1].copy(), pts[low, 1].copy()
            closed = yl + 0.2 * (yu - yl)
            pts[up, 1] = yu + b * (closed - yu)
            pts[low, 1] = yl + b * (closed - yl)
    return pts


def shape_from_params(mouth: MouthParams | None = None, *, size: tuple[int, int] = (256, 256),
                      blink: float = 0.0, angle: float = 0.0,
                      shift: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """The exact 82 landmarks of the sample face for one articulation and pose.

    Parameters
    ----------
    mouth : MouthParams, optional
        Articulation (default :data:`REST`).
    size : (int, int)
        Image ``(width, height)``.
    blink : float
        Eyelid closure, 0 (open) to 1 (closed).
    angle : float
        In-plane head rotation about the neck, degrees.
    shift : (float, float)
        Head translation, pixels.

    Returns
    -------
    ndarray, shape (82, 2), float64
        Pixel coordinates, x then y.
    """
    pts = _face_units_shape(mouth or REST, blink)
    return _apply(face_layout(size).matrix(angle, shift), pts)


def neutral_shape(size: tuple[int, int] = (256, 256)) -> np.ndarray:
    """The rest face's 82 landmarks in a ``(width, height)`` image, ``(82, 2)`` pixels."""
    return shape_from_params(REST, size=size)


def head_pose(shape: np.ndarray) -> np.ndarray:
    """``(2, 3)`` similarity from face units to pixels, fitted to a shape's rigid points.

    Exact for shapes made by :func:`shape_from_params` (least squares otherwise).
    """
    src = NEUTRAL_FACE[RIGID_POINTS]
    dst = np.asarray(shape, dtype=np.float64)[RIGID_POINTS]
    ms, md = src.mean(0), dst.mean(0)
    a, b = src - ms, dst - md
    # dst ~ s R src + t, R = [[c, -s], [s, c]]
    denom = (a**2).sum()
    c = (a * b).sum() / denom
    s = (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum() / denom
    rot = np.array([[c, -s], [s, c]])
    t = md - rot @ ms
    return np.hstack([rot, t[:, None]])


#: Rest face, ``(82, 2)`` float64 in face units (IOD = 1, origin between the eyes).
NEUTRAL_FACE: np.ndarray = _neutral_face_units()
NEUTRAL_FACE.setflags(write=False)


# ------------------------------------------------------------------ rendering

_SHIFT = 4                     # fixed-point bits for antialiased polygons
_ONE = 1 << _SHIFT


def _fx(pts: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(pts) * _ONE).astype(np.int32).reshape(-1, 1, 2)


def _fill(img, pts, colour):
    cv2.fillPoly(img, [_fx(pts)], colour, cv2.LINE_AA, _SHIFT)


def _polyline(img, pts, colour, thickness, closed=False):
    cv2.polylines(img, [_fx(pts)], closed, colour, max(1, int(round(thickness))), cv2.LINE_AA, _SHIFT)


def _tone(skin: np.ndarray, k) -> tuple[int, int, int]:
    return tuple(int(np.clip(v, 0, 255)) for v in skin * np.asarray(k, dtype=np.float64))


def _ellipse_pts(cx, cy, rx, ry, n=24, a0=0.0, a1=2 * np.pi):
    t = np.linspace(a0, a1, n, endpoint=not np.isclose(a1 - a0, 2 * np.pi))
    return np.stack([cx + rx * np.cos(t), cy + ry * np.sin(t)], 1)


def _gauss(xx, yy, cx, cy, sx, sy):
    return np.exp(-0.5 * (((xx - cx) / sx) ** 2 + ((yy - cy) / sy) ** 2))


_HAIR = np.array([
    (-1.10, 0.16), (-1.22, 0.18), (-1.29, -0.35), (-1.24, -0.95), (-0.98, -1.42), (-0.50, -1.72),
    (0.10, -1.78), (0.66, -1.62), (1.06, -1.26), (1.27, -0.70), (1.29, -0.25), (1.22, 0.18),
    (1.10, 0.16), (1.08, -0.40), (0.93, -0.72), (0.55, -0.90), (0.12, -0.96), (-0.35, -0.94),
    (-0.78, -0.80), (-1.04, -0.48),
])


@functools.lru_cache(maxsize=8)
def _static_layers(size: tuple[int, int], skin_tone: tuple[int, int, int]):
    """Background (H, W, 3) and the rest-pose head layer, BGR + alpha (H, W, 4); uint8."""
    w, h = size
    lay = face_layout(size)
    m0 = lay.matrix()
    s = lay.scale
    skin = np.asarray(skin_tone, dtype=np.float64)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    yy += 0.5
    xx += 0.5

    # background: soft vertical gradient, blue-grey, with a lighter patch behind the head
    top = np.array([150, 132, 118], np.float32)
    bottom = np.array([96, 84, 76], np.float32)
    t = (yy / h)[..., None]
    bg = top * (1 - t) + bottom * t
    glow = _gauss(xx, yy, lay.origin[0] - 0.4 * s, lay.origin[1] - 0.2 * s, 2.2 * s, 2.2 * s)[..., None]
    bg = bg + 28 * glow
    bg = np.clip(bg, 0, 255).astype(np.uint8)
    # shoulders and shirt (static)
    cx = lay.origin[0]
    neck_base_y = lay.origin[1] + 2.45 * s
    shoulders = np.array([
        (cx - 0.62 * s, neck_base_y - 0.1 * s), (cx - 1.55 * s, neck_base_y + 0.35 * s),
        (cx - 2.6 * s, neck_base_y + 0.9 * s), (cx - 3.2 * s, h + 2), (cx + 3.2 * s, h + 2),
        (cx + 2.6 * s, neck_base_y + 0.9 * s), (cx + 1.55 * s, neck_base_y + 0.35 * s),
        (cx + 0.62 * s, neck_base_y - 0.1 * s)])
    shirt = np.zeros((h, w), np.uint8)
    _fill(shirt, shoulders, 255)
    _fill(bg, shoulders, (92, 64, 48))
    collar = np.array([(cx - 0.70 * s, neck_base_y - 0.12 * s), (cx, neck_base_y + 0.75 * s),
                       (cx + 0.70 * s, neck_base_y - 0.12 * s), (cx + 0.45 * s, neck_base_y - 0.2 * s),
                       (cx, neck_base_y + 0.45 * s), (cx - 0.45 * s, neck_base_y - 0.2 * s)])
    shade = 1.0 - 0.3 * np.clip((np.abs(xx - cx) - 1.0 * s) / (2.0 * s), 0, 1)[..., None]
    bg = np.where(shirt[..., None] > 0, (bg * shade).astype(np.uint8), bg)
    _fill(bg, collar, (210, 214, 218))

    # head layer in face units
    inv = cv2.invertAffineTransform(m0)
    fx = inv[0, 0] * xx + inv[0, 1] * yy + inv[0, 2]
    fy = inv[1, 0] * xx + inv[1, 1] * yy + inv[1, 2]
    # ellipsoid normals -> Lambert shading, light from the upper left
    nx = fx / 1.25
    ny = (fy - 0.55) / 1.45
    r2 = np.clip(nx**2 + ny**2, 0, 0.98)
    nz = np.sqrt(1 - r2)
    light = np.array([-0.38, -0.42, 0.82])
    light /= np.linalg.norm(light)
    lam = np.clip(nx * light[0] + ny * light[1] + nz * light[2], 0, 1)
    shading = 0.50 + 0.52 * lam
    # nose: bright bridge and tip, shadowed sides, shadow under it
    shading += 0.10 * _gauss(fx, fy, -0.03, 0.30, 0.05, 0.22) + 0.10 * _gauss(fx, fy, -0.02, 0.57, 0.07, 0.05)
    shading -= 0.10 * _gauss(fx, fy, -0.14, 0.40, 0.05, 0.20) + 0.16 * _gauss(fx, fy, 0.14, 0.42, 0.06, 0.22)
    shading -= 0.12 * _gauss(fx, fy, 0.0, 0.84, 0.22, 0.035)
    # eye sockets, lid crease, cheek bones
    for ex in (-0.5, 0.5):
        shading -= 0.10 * _gauss(fx, fy, ex * 1.02, -0.03, 0.22, 0.11)
        shading += 0.05 * _gauss(fx, fy, ex * 1.2, 0.42, 0.20, 0.12)
    # philtrum
    shading -= 0.04 * _gauss(fx, fy, 0.0, 0.94, 0.04, 0.06)
    shading = np.clip(shading, 0.3, 1.15)
    skin_img = skin[None, None, :] * shading[..., None]
    # a little warmth on the cheeks
    blush = (_gauss(fx, fy, -0.62, 0.58, 0.22, 0.16) + _gauss(fx, fy, 0.62, 0.58, 0.22, 0.16))[..., None]
    skin_img = skin_img * (1 - 0.10 * blush) + np.array([90, 90, 230.0]) * 0.10 * blush
    head = np.clip(skin_img, 0, 255).astype(np.uint8)

    def px(p):
        return _apply(m0, np.asarray(p, dtype=np.float64))

    nf = NEUTRAL_FACE
    # nostrils and nose wings
    dark = _tone(skin, 0.45)
    for sx in (-1, 1):
        _fill(head, px(_ellipse_pts(sx * 0.105, 0.745, 0.062, 0.030)), dark)
        wing = px(_ellipse_pts(sx * 0.185, 0.675, 0.085, 0.075, 12,
                               np.pi * (0.55 if sx < 0 else -0.55), np.pi * (1.45 if sx < 0 else 0.55)))
        _polyline(head, wing, _tone(skin, 0.66), max(1, 0.022 * s))
    # the folds from the nose wings towards the mouth corners
    folds = np.zeros((h, w), np.uint8)
    for sx in (-1, 1):
        fold = np.array([(sx * 0.30, 0.66), (sx * 0.40, 0.82), (sx * 0.46, 1.00), (sx * 0.48, 1.12)])
        _polyline(folds, px(fold), 120, 0.05 * s)
    folds = _soft(folds, 0.03 * s)
    _composite(head, np.full_like(head, _tone(skin, 0.7)), folds)
    # upper-lid creases
    for i0, i1 in ((37, 41), (45, 49)):
        crease = nf[i0:i1 + 1].copy()
        crease[:, 1] -= 0.055
        crease[1:-1, 1] -= 0.02
        _polyline(head, px(crease), _tone(skin, 0.72), max(1, 0.018 * s))

    alpha = np.zeros((h, w), np.uint8)
    # ears (behind the face)
    ear_layer = head.copy()
    for sx in (-1, 1):
        ear = px(_ellipse_pts(sx * 1.16, 0.30, 0.13, 0.28))
        _fill(ear_layer, ear, _tone(skin, 0.86))
        _fill(ear_layer, px(_ellipse_pts(sx * 1.17, 0.30, 0.07, 0.18)), _tone(skin, 0.66))
        _fill(alpha, ear, 255)
    # face skin above the jaw line's ends (the rest is added per frame from the jaw)
    forehead = np.array([nf[16], (1.15, -0.2), (1.10, -0.75), (0.75, -1.2), (0.0, -1.35),
                         (-0.75, -1.2), (-1.10, -0.75), (-1.15, -0.2), nf[0]])
    face_alpha = np.zeros((h, w), np.uint8)
    _fill(face_alpha, px(forehead), 255)
    _fill(face_alpha, px(np.vstack([nf[0:17], [(0.9, -0.1), (-0.9, -0.1)]])), 255)
    fa = face_alpha[..., None].astype(np.float32) / 255.0
    head = (head * fa + ear_layer * (1 - fa)).astype(np.uint8)
    forehead_alpha = np.zeros((h, w), np.uint8)
    _fill(forehead_alpha, px(forehead), 255)
    alpha = np.maximum(alpha, forehead_alpha)

    # hair: dark, with strands, shaded towards its lower edge
    hair_mask = np.zeros((h, w), np.uint8)
    hair_poly = px(_HAIR)
    _fill(hair_mask, hair_poly, 255)
    hair_base = np.array([38, 48, 64], np.float64)
    hair_shade = 0.75 + 0.45 * np.clip(1.0 - (fy + 1.8) / 1.8, 0, 1) * (0.7 + 0.3 * lam)
    hair_img = np.clip(hair_base[None, None] * hair_shade[..., None], 0, 255).astype(np.uint8)
    rng = np.random.default_rng(12345)
    for _ in range(70):
        x0 = rng.uniform(-1.15, 1.15)
        y0 = rng.uniform(-1.7, -1.0)
        bend = rng.uniform(0.15, 0.45) * np.sign(x0 + 1e-9)
        tt = np.linspace(0, 1, 8)
        strand = np.stack([x0 + bend * tt, y0 + (0.25 + 0.9 * abs(x0)) * tt ** 1.2], 1)
        k = rng.uniform(0.7, 1.5)
        _polyline(hair_img, px(strand), tuple(int(v) for v in np.clip(hair_base * k, 0, 255)), 1)
    hm = hair_mask[..., None].astype(np.float32) / 255.0
    head = (hair_img * hm + head * (1 - hm)).astype(np.uint8)
    alpha = np.maximum(alpha, hair_mask)
    return bg, np.dstack([head, alpha])


def _roi(pts: np.ndarray, pad: float, size: tuple[int, int]) -> tuple[int, int, int, int]:
    w, h = size
    x0 = int(max(0, np.floor(pts[:, 0].min() - pad)))
    y0 = int(max(0, np.floor(pts[:, 1].min() - pad)))
    x1 = int(min(w, np.ceil(pts[:, 0].max() + pad)))
    y1 = int(min(h, np.ceil(pts[:, 1].max() + pad)))
    return x0, y0, x1, y1


def _composite(dst: np.ndarray, src: np.ndarray, mask: np.ndarray) -> None:
    """dst = dst * (1 - mask) + src * mask, in place; mask uint8 (H, W) or float32 in [0, 1]."""
    a = mask if mask.dtype == np.float32 else mask.astype(np.float32) * (1.0 / 255.0)
    dst[...] = cv2.blendLinear(src, dst, a, 1.0 - a)


def _soft(mask: np.ndarray, sigma: float) -> np.ndarray:
    """About a Gaussian blur of ``sigma`` pixels: two box blurs (fast on small masks)."""
    k = int(round(np.sqrt(6.0 * sigma * sigma + 1.0)))
    if k < 2:
        return mask
    k |= 1
    return cv2.blur(cv2.blur(mask, (k, k)), (k, k))


def render_face(shape: np.ndarray, size: tuple[int, int] = (256, 256), *,
                skin_tone: tuple[int, int, int] = SKIN_TONE, tongue: float = 0.0,
                caption: str | None = CAPTION) -> np.ndarray:
    """Draw the sample face at the landmarks of ``shape``.

    Parameters
    ----------
    shape : ndarray, shape (82, 2)
        Pixel landmarks, typically from :func:`shape_from_params` (the head pose is
        recovered from the rigid points, the jaw drop from the chin).
    size : (int, int)
        Image ``(width, height)``.
    skin_tone : (int, int, int)
        Skin colour, BGR.
    tongue : float
        Tongue tip height, 0 (resting) to 1 (at the teeth).
    caption : str or None
        Text drawn small in the bottom-left corner, outside the face.

    Returns
    -------
    ndarray, shape (H, W, 3), uint8
        BGR image. Deterministic: the same inputs give the same pixels.
    """
    size = (int(size[0]), int(size[1]))
    w, h = size
    pts = np.asarray(shape, dtype=np.float64).reshape(N_POINTS, 2)
    skin = np.asarray(skin_tone, dtype=np.float64)
    bg, head_rest = _static_layers(size, tuple(int(v) for v in skin_tone))
    lay = face_layout(size)
    m = head_pose(pts)
    s = float(np.hypot(m[0, 0], m[1, 0]))
    # rest pose -> current pose
    m0 = lay.matrix()
    a3 = np.vstack([m, [0, 0, 1]]) @ np.linalg.inv(np.vstack([m0, [0, 0, 1]]))
    a2 = a3[:2]
    img = bg.copy()

    def px(p):
        return _apply(m, np.asarray(p, dtype=np.float64))

    jaw = pts[0:17]
    # neck (behind the head) and the shadow the chin casts on it
    neck_base_y = lay.origin[1] + 2.45 * lay.scale
    cx = lay.origin[0]
    neck_top = px([(-0.66, 1.0), (0.66, 1.0)])
    neck = np.array([neck_top[0], (cx - 0.64 * lay.scale, neck_base_y), (cx, neck_base_y + 0.28 * lay.scale),
                     (cx + 0.64 * lay.scale, neck_base_y), neck_top[1]])
    _fill(img, neck, _tone(skin, 0.80))
    x0, y0, x1, y1 = _roi(np.vstack([jaw[3:14], neck]), 0.3 * s, size)
    patch = img[y0:y1, x0:x1]
    neck_mask = np.zeros(patch.shape[:2], np.uint8)
    _fill(neck_mask, neck - (x0, y0), 255)
    shadow = np.zeros_like(neck_mask)
    _polyline(shadow, jaw[3:14] - (x0, y0) + (0, 0.05 * s), 210, 0.18 * s)
    shadow = cv2.min(_soft(shadow, 0.06 * s), neck_mask)
    _composite(patch, np.full_like(patch, _tone(skin, 0.45)), shadow)

    # the head: rest layer moved to the current pose, cut by the current jaw
    hx0, hy0, hx1, hy1 = _roi(px(np.array([(-1.45, -1.9), (1.45, -1.9), (1.45, 2.4), (-1.45, 2.4)])), 2, size)
    roi_m = a2.copy()
    roi_m[:, 2] -= (hx0, hy0)
    head = cv2.warpAffine(head_rest, roi_m, (hx1 - hx0, hy1 - hy0), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    lower = np.zeros(head.shape[:2], np.uint8)
    _fill(lower, np.vstack([jaw, px([(0.9, -0.1), (-0.9, -0.1)])]) - (hx0, hy0), 255)
    region = img[hy0:hy1, hx0:hx1]
    _composite(region, np.ascontiguousarray(head[..., :3]), cv2.max(head[..., 3], lower))

    _draw_brows(img, pts, skin, s)
    _draw_eyes(img, pts, m, s, size)
    _draw_mouth(img, pts, m, s, size, skin, tongue)

    if caption:
        _draw_caption(img, caption)
    return img


def _draw_caption(img: np.ndarray, caption: str) -> None:
    """Light text on a darkened box in the bottom-left corner."""
    h, w = img.shape[:2]
    unit = min(w, h) / 256.0
    scale = 0.32 * unit
    thick = max(1, int(round(unit)))
    (tw, th), base = cv2.getTextSize(caption, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)
    pad = max(2, int(round(3 * unit)))
    x0, y1 = max(0, int(0.012 * w)), h - max(1, int(0.012 * h))
    x1, y0 = min(w, x0 + tw + 2 * pad), max(0, y1 - th - base - 2 * pad)
    box = img[y0:y1, x0:x1]
    box[...] = (box.astype(np.uint16) * 2 // 5).astype(np.uint8)
    cv2.putText(img, caption, (x0 + pad, y1 - pad - base + 1), cv2.FONT_HERSHEY_SIMPLEX, scale,
                (235, 235, 235), thick, cv2.LINE_AA)


def _draw_brows(img, pts, skin, s):
    colour = (40, 52, 72)
    for g in ("brow_left", "brow_right"):
        p = pts[GROUPS[g].indices]
        _fill(img, p, colour)
        _polyline(img, p, (55, 68, 90), max(1, 0.012 * s), closed=True)


def _draw_eyes(img, pts, m, s, size):
    for g, ex in (("eye_left", -0.5), ("eye_right", 0.5)):
        p = pts[GROUPS[g].indices]
        x0, y0, x1, y1 = _roi(p, 0.08 * s + 2, size)
        if x1 <= x0 or y1 <= y0:
            continue
        patch = img[y0:y1, x0:x1]
        q = p - (x0, y0)
        mask = np.zeros(patch.shape[:2], np.uint8)
        _fill(mask, q, 255)
        layer = patch.copy()
        _fill(layer, q, (222, 228, 234))
        # iris and pupil, centred between the corners
        c = (p[0] + p[4]) / 2 - (x0, y0) - (0.0, 0.012 * s)
        r_iris = 0.118 * s
        cv2.circle(layer, tuple(int(round(v * _ONE)) for v in c), int(round(r_iris * _ONE)),
                   (50, 80, 105), -1, cv2.LINE_AA, _SHIFT)
        cv2.circle(layer, tuple(int(round(v * _ONE)) for v in c), int(round(r_iris * _ONE)),
                   (30, 45, 60), max(1, int(0.02 * s)), cv2.LINE_AA, _SHIFT)
        cv2.circle(layer, tuple(int(round(v * _ONE)) for v in c), int(round(0.05 * s * _ONE)),
                   (12, 12, 14), -1, cv2.LINE_AA, _SHIFT)
        hl = c + (-0.035 * s, -0.035 * s)
        cv2.circle(layer, tuple(int(round(v * _ONE)) for v in hl), int(round(0.022 * s * _ONE)),
                   (245, 248, 250), -1, cv2.LINE_AA, _SHIFT)
        # shadow of the upper lid on the eyeball
        _polyline(layer, q[0:5] + (0, 0.02 * s), (150, 150, 160), 0.05 * s)
        _composite(patch, layer, mask)
        # lash line and lower lid
        _polyline(patch, q[0:5], (28, 28, 36), 0.035 * s)
        _polyline(patch, np.vstack([q[4:8], q[0:1]]), (95, 105, 130), max(1, 0.014 * s))


def _draw_mouth(img, pts, m, s, size, skin, tongue):
    outer = pts[62:74]
    inner = pts[74:82]
    x0, y0, x1, y1 = _roi(outer, 0.12 * s + 2, size)
    if x1 <= x0 or y1 <= y0:
        return
    patch = img[y0:y1, x0:x1]
    off = np.array([x0, y0], np.float64)
    o = outer - off
    i = inner - off
    lip = np.array([88, 84, 168.0]) * 0.5 + skin * 0.5 * np.array([0.62, 0.6, 0.9])
    # soft shadow below the lower lip and a light chin
    soft = np.zeros(patch.shape[:2], np.uint8)
    low_c = (o[9] + o[8] + o[10]) / 3
    cv2.ellipse(soft, (int(low_c[0] * _ONE), int((low_c[1] + 0.06 * s) * _ONE)),
                (int(0.2 * s * _ONE), int(0.04 * s * _ONE)), 0, 0, 360, 90, -1, cv2.LINE_AA, _SHIFT)
    soft = _soft(soft, 0.035 * s + 0.5)
    _composite(patch, np.full_like(patch, _tone(skin, 0.6)), soft)
    # lips: lower lip lighter, upper lip darker
    _fill(patch, o, _tone(lip, 1.0))
    upper = np.vstack([o[0:7], i[4::-1]])
    _fill(patch, upper, _tone(lip, 0.8))
    hl_c = (o[8] + o[9] + o[10]) / 3 * 0.5 + (i[5] + i[6] + i[7]) / 3 * 0.5
    hl = patch.copy()
    cv2.ellipse(hl, (int(hl_c[0] * _ONE), int(hl_c[1] * _ONE)),
                (int(0.11 * s * _ONE), int(0.025 * s * _ONE)), 0, 0, 360, _tone(lip, 1.25), -1,
                cv2.LINE_AA, _SHIFT)
    hl = _soft(hl, 0.02 * s + 0.4)
    lip_mask = np.zeros(patch.shape[:2], np.uint8)
    _fill(lip_mask, o, 255)
    _composite(patch, hl, lip_mask)
    # mouth interior: dark, teeth rigid with the skull (upper) and the jaw (lower), tongue
    inner_mask = np.zeros(patch.shape[:2], np.uint8)
    _fill(inner_mask, i, 255)
    if inner_mask.any():
        layer = np.empty_like(patch)
        layer[...] = (34, 26, 52)
        rest_chin = _apply(m, NEUTRAL_FACE[8:9])[0]
        jaw_drop = float(np.hypot(*(pts[8] - rest_chin))) / s  # face units
        bottom_y = i[6, 1]
        # tongue: a rounded mass on the floor of the mouth, its tip rising with `tongue`
        t_cx = (i[0, 0] + i[4, 0]) / 2
        t_top = bottom_y - (0.03 + 0.10 * tongue) * s
        cv2.ellipse(layer, (int(t_cx * _ONE), int((bottom_y + 0.02 * s) * _ONE)),
                    (int(0.2 * s * _ONE), int(max(1.0, bottom_y + 0.02 * s - t_top) * _ONE)), 0, 180, 360,
                    (88, 78, 160), -1, cv2.LINE_AA, _SHIFT)
        # teeth
        def tpts(poly):
            return _apply(m, np.asarray(poly)) - off
        up = tpts([(-0.26, 0.95), (0.26, 0.95), (0.25, _MOUTH_Y + 0.02), (0.10, _MOUTH_Y + 0.035),
                   (0.0, _MOUTH_Y + 0.037), (-0.10, _MOUTH_Y + 0.035), (-0.25, _MOUTH_Y + 0.02)])
        # teeth sink into shadow as the lips round (less light reaches them)
        width_ratio = float(np.hypot(*(i[4] - i[0]))) / (2 * _HW_INNER * s)
        lit = float(np.clip(0.45 + 0.55 * (width_ratio - 0.6) / 0.4, 0.45, 1.0))
        _fill(layer, up, _tone(np.array([208, 220, 226.0]), lit))
        _polyline(layer, tpts([(0.0, _MOUTH_Y - 0.1), (0.0, _MOUTH_Y + 0.03)]),
                  _tone(np.array([170, 180, 188.0]), lit), 1)
        lt = _MOUTH_Y + 0.03 + jaw_drop
        low = tpts([(-0.22, lt + 0.012), (-0.08, lt), (0.08, lt), (0.22, lt + 0.012), (0.22, lt + 0.3),
                    (-0.22, lt + 0.3)])
        _fill(layer, low, _tone(np.array([188, 200, 208.0]), lit))
        # darker towards the mouth corners
        shade = np.zeros(patch.shape[:2], np.uint8)
        for k in (0, 4):
            cv2.circle(shade, (int(i[k, 0] * _ONE), int(i[k, 1] * _ONE)), int(0.12 * s * _ONE), 150, -1,
                       cv2.LINE_AA, _SHIFT)
        shade = _soft(shade, 0.05 * s)
        dark = np.full_like(layer, (20, 14, 30))
        _composite(layer, dark, shade)
        _composite(patch, layer, inner_mask)
    # the line where the lips meet, and the corners
    _polyline(patch, i, _tone(lip, 0.45), max(1, 0.016 * s), closed=True)
    for k in (0, 6):
        cv2.circle(patch, (int(o[k, 0] * _ONE), int(o[k, 1] * _ONE)), int(0.014 * s * _ONE),
                   _tone(lip, 0.5), -1, cv2.LINE_AA, _SHIFT)
