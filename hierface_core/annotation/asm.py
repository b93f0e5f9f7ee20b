"""Active Shape Model search, refined by fitting a shape-free appearance model.

Two searches over one point distribution model (a similarity-aligned
:class:`~.pdm.PointDistributionModel`), both keeping the shape within +-3 s.d. of the
model and both able to hold some points where a person put them:

* :class:`ActiveShapeModel` (Cootes et al. 1995, 2000): for each point a model of the
  normalised grey-level *derivative* profile along the contour normal (mean and
  covariance over the training images, one per level of a Gaussian pyramid); a search
  moves each point along its normal to the offset of least Mahalanobis distance, then
  projects the moved points onto the shape model; coarse levels first.
* :class:`AppearanceFitter` (Matthews & Baker 2004, "project-out" compositional
  fitting): the project's own appearance model
  (:class:`~hierface_core.appearance.combined.AppearanceModel`, texture PCA of shape-free
  luminance sampled with :class:`~hierface_core.appearance.warp.ReferenceFrame`) is fitted by
  Gauss-Newton steps on the texture error left after projecting out the texture modes,
  either with the Jacobian of the frame's own warped texture (forward compositional,
  the default: exact Gauss-Newton) or with one precomputed on the mean texture (inverse
  compositional, cheaper, biased far from the mean). A template texture (the previous
  frame's) may join the objective for frame-to-frame tracking. It models the whole face
  or a part (the lips, where profile search alone is weakest), coarse texture
  resolutions first; each level ends on the best shape it visited and a fit never ends
  worse, at the finest level, than where it started.

Images enter as float32 grey pyramids (:func:`grey_pyramid`): level ``l`` is
``2**-l`` the size of the frame, and a point ``x`` of the frame (project convention,
origin at the top-left pixel's corner) is ``x / 2**l`` there.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import sparse

from hierface_core.appearance.combined import AppearanceModel, normalise_textures
from hierface_core.appearance.pdm import PointDistributionModel, SimilarityTransform
from hierface_core.appearance.placement import outline_indices
from hierface_core.appearance.warp import ReferenceFrame, triangulate
from hierface_core.errors import TrainingError
from hierface_core.files.landmarks import GROUPS

__all__ = [
    "FIXED_WEIGHT",
    "ActiveShapeModel",
    "AppearanceFitter",
    "ProfileModel",
    "ShapeProjector",
    "contour_normals",
    "default_mouth_points",
    "grey_pyramid",
    "template_neighbours",
]

#: Weight of a point the user fixed, relative to 1 for a free point, in every shape projection.
FIXED_WEIGHT = 10.0

Pyramid = Sequence[np.ndarray]


# ----------------------------------------------------------------------------- images

def grey_pyramid(image: np.ndarray, n_levels: int) -> tuple[np.ndarray, ...]:
    """Float32 luminance Gaussian pyramid of a frame.

    Parameters
    ----------
    image : ndarray, shape (H, W, 3) uint8 BGR or (H, W) grey
    n_levels : int
        Number of levels (>= 1); level ``l`` has about ``(H / 2**l, W / 2**l)`` pixels.

    Returns
    -------
    tuple of ndarray, each (H_l, W_l) float32
    """
    g = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    levels = [np.ascontiguousarray(g, dtype=np.float32)]
    for _ in range(1, max(int(n_levels), 1)):
        levels.append(cv2.pyrDown(levels[-1]))
    return tuple(levels)


def _remap(image: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Bilinear samples of ``image`` at project-convention points ``xy`` (..., 2)."""
    flat = np.asarray(xy, dtype=np.float32).reshape(-1, 2)
    n = len(flat)
    cols = 1024
    rows = -(-n // cols)
    maps = np.zeros((2, rows * cols), dtype=np.float32)
    maps[:, :n] = flat.T - np.float32(0.5)
    out = cv2.remap(image, maps[0].reshape(rows, cols), maps[1].reshape(rows, cols), cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_REPLICATE)
    return out.reshape(-1)[:n].reshape(np.shape(xy)[:-1])


# ----------------------------------------------------------------------------- contours

def template_neighbours(groups=None) -> np.ndarray:
    """Contour neighbours of each template point: ``(n_points, 2)`` int, previous and next.

    Closed groups wrap around; the ends of open groups use themselves as the missing
    neighbour. ``groups`` defaults to the 82-point template's.
    """
    groups = GROUPS.values() if groups is None else groups
    n = max(g.start + g.count for g in groups)
    out = np.tile(np.arange(n)[:, None], (1, 2))
    for g in groups:
        idx = g.indices
        for j, i in enumerate(idx):
            if j > 0 or g.closed:
                out[i, 0] = idx[j - 1]
            if j < len(idx) - 1 or g.closed:
                out[i, 1] = idx[(j + 1) % len(idx)]
    return out


def contour_normals(shape: np.ndarray, neighbours: np.ndarray) -> np.ndarray:
    """Unit normals ``(n_points, 2)`` of a shape's contours (the tangent turned by +90 degrees)."""
    shape = np.asarray(shape, dtype=np.float64)
    t = shape[neighbours[:, 1]] - shape[neighbours[:, 0]]
    nrm = np.stack([-t[:, 1], t[:, 0]], axis=1)
    length = np.linalg.norm(nrm, axis=1, keepdims=True)
    bad = length[:, 0] < 1e-9
    nrm[bad] = (1.0, 0.0)
    length[bad] = 1.0
    return nrm / length


# ----------------------------------------------------------------------------- shape projection

@dataclass(frozen=True, eq=False)
class ShapeProjector:
    """Fast "closest plausible shape" of a similarity-pose PDM, with optional point weights.

    Cootes' alternation: the similarity that best maps the current model instance onto
    the target brings the target into the model frame, where the shape parameters are
    its projection on the modes (weighted least squares with weights), clamped to
    +-``n_std`` s.d.; the clamped instance is finally posed by the similarity that best
    maps it onto the target.

    Attributes
    ----------
    pdm : PointDistributionModel
    modes : ndarray, shape (2 * n_points, n_modes)
        The PDM's modes of non-zero variance (orthonormal columns).
    std : ndarray, shape (n_modes,)
    """

    pdm: PointDistributionModel
    modes: np.ndarray
    std: np.ndarray

    @classmethod
    def build(cls, pdm: PointDistributionModel) -> ShapeProjector:
        keep = pdm.pca.std > 0
        return cls(pdm, np.ascontiguousarray(pdm.pca.components[:, keep]), pdm.pca.std[keep].copy())

    @property
    def n_modes(self) -> int:
        return self.modes.shape[1]

    def __call__(self, target: np.ndarray, *, weights: np.ndarray | None = None, n_std: float = 3.0,
                 b0: np.ndarray | None = None, n_iter: int = 3) -> tuple[np.ndarray, np.ndarray]:
        """``(points (n_points, 2), b (n_modes,))``: the plausible shape nearest ``target`` (n_points, 2).

        ``n_iter`` rounds of the alternation (one fewer from ``b0``, the parameters of a
        previous call, which starts it nearer its end).
        """
        target = np.asarray(target, dtype=np.float64)
        mean = self.pdm.pca.mean
        P = self.modes
        lim = n_std * self.std
        warm = b0 is not None and len(b0) == self.n_modes
        b = np.asarray(b0, np.float64) if warm else np.zeros(self.n_modes)
        if weights is not None:
            return self._weighted(target, np.asarray(weights, dtype=np.float64), b, lim, max(n_iter, 3))
        for _ in range(max(1, n_iter - 1) if warm else n_iter):
            inst = (mean + P @ b).reshape(-1, 2)
            lin, t = _similarity(inst, target, None)
            # The target in the model frame: lin^-1 (target - t).
            r = _similarity_solve(lin, t, target).ravel() - mean
            b = P.T @ r
            np.clip(b, -lim, lim, out=b)
        inst = (mean + P @ b).reshape(-1, 2)
        lin, t = _similarity(inst, target, None)
        return inst @ lin.T + t, b

    def _weighted(self, target: np.ndarray, weights: np.ndarray, b: np.ndarray, lim: np.ndarray, n_iter: int
                  ) -> tuple[np.ndarray, np.ndarray]:
        """Weighted case: Gauss-Newton on pose and shape together (alternating them converges
        slowly when a few points weigh much more than the rest)."""
        mean, P = self.pdm.pca.mean, self.modes
        n = len(target)
        w = weights / weights.sum()
        ww = np.repeat(w, 2)
        modes = P.T.reshape(-1, n, 2)
        inst = (mean + P @ b).reshape(-1, 2)
        M, t = _similarity(inst, target, w)
        rot90 = np.array([[0.0, -1.0], [1.0, 0.0]])
        for _ in range(n_iter):
            inst = (mean + P @ b).reshape(-1, 2)
            y = inst @ M.T + t
            c = w @ y
            yc = y - c
            J = np.concatenate([
                np.stack([yc.ravel(), (yc @ rot90.T).ravel(), np.tile([1.0, 0.0], n), np.tile([0.0, 1.0], n)], 1),
                (modes @ M.T).reshape(len(modes), -1).T], axis=1)
            r = (target - y).ravel()
            jw = J * ww[:, None]
            h = J.T @ jw
            h[np.diag_indices(len(h))] += 1e-9 * np.trace(h) / len(h)
            delta = np.linalg.solve(h, jw.T @ r)
            S = (1.0 + delta[0]) * np.eye(2) + delta[1] * rot90
            M, t = S @ M, S @ (t - c) + c + delta[2:4]
            b = np.clip(b + delta[4:], -lim, lim)
        inst = (mean + P @ b).reshape(-1, 2)
        M, t = _similarity(inst, target, w)
        return inst @ M.T + t, b


def _similarity(src: np.ndarray, dst: np.ndarray, w: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares similarity ``dst ~ src @ M.T + t``: ``(M (2, 2), t (2,))``; ``w`` sums to 1."""
    if w is None:
        ms, md = src.sum(0) / len(src), dst.sum(0) / len(dst)
        a, b = src - ms, dst - md
        ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
        norm = float(ax @ ax + ay @ ay)
        p = float(ax @ bx + ay @ by)
        q = float(ax @ by - ay @ bx)
    else:
        ms, md = w @ src, w @ dst
        a, b = src - ms, dst - md
        ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
        norm = float(w @ (ax * ax + ay * ay))
        p = float(w @ (ax * bx + ay * by))
        q = float(w @ (ax * by - ay * bx))
    if norm <= 1e-300:
        M = np.eye(2)
    else:
        M = np.array([[p, -q], [q, p]]) / norm
    return M, md - M @ ms


def _similarity_solve(M: np.ndarray, t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``x`` with ``x @ M.T + t = y`` for a similarity matrix ``M`` (2, 2)."""
    p, q = M[0, 0], M[1, 0]
    d = p * p + q * q
    inv = np.array([[p, q], [-q, p]]) / d if d > 1e-300 else np.eye(2)
    return (y - t) @ inv.T


def _weights(n: int, fixed: np.ndarray | None) -> np.ndarray | None:
    if fixed is None or not np.any(fixed):
        return None
    w = np.ones(n)
    w[np.asarray(fixed, dtype=bool)] = FIXED_WEIGHT
    return w


# ----------------------------------------------------------------------------- profiles

def _derivative_profiles(samples: np.ndarray) -> np.ndarray:
    """Normalised derivative profiles: differences along the last axis over their sum of magnitudes."""
    d = np.diff(samples, axis=-1)
    return d / (np.abs(d).sum(-1, keepdims=True) + 1e-6)


@dataclass(frozen=True, eq=False)
class ProfileModel:
    """Grey-level derivative profile model of every point, at every pyramid level.

    Attributes
    ----------
    half_length : int
        ``k``: each profile has ``2k + 1`` samples one pixel apart (of its level) along
        the normal, i.e. ``2k`` derivative values.
    means : tuple of ndarray, each (n_points, 2k)
        Mean normalised derivative profile per level (level 0 = full resolution).
    inverse_covariances : tuple of ndarray, each (n_points, 2k, 2k)
        Regularised inverse covariance per level.
    neighbours : ndarray, shape (n_points, 2)
        Contour neighbours that define each point's normal.
    """

    half_length: int
    means: tuple[np.ndarray, ...]
    inverse_covariances: tuple[np.ndarray, ...]
    neighbours: np.ndarray

    @property
    def n_levels(self) -> int:
        return len(self.means)

    @classmethod
    def fit(cls, pyramids: Sequence[Pyramid], shapes: np.ndarray, neighbours: np.ndarray, *,
            half_length: int = 4, n_levels: int = 3, regularisation: float = 0.2,
            tangent_shifts: Sequence[float] = (-1.0, 0.0, 1.0)) -> ProfileModel:
        """Learn the profiles of ``shapes`` (n, n_points, 2) in their images' pyramids.

        ``regularisation`` adds that fraction of the mean variance to the covariance's
        diagonal (few training images give a singular covariance); ``tangent_shifts``
        also samples each profile that many pixels along the contour, which a person's
        placement along an edge does not fix.
        """
        shapes = np.asarray(shapes, dtype=np.float64)
        k = int(half_length)
        offsets = np.arange(-k, k + 1, dtype=np.float64)
        means, invs = [], []
        for level in range(n_levels):
            f = 2.0 ** -level
            rows = []
            for pyr, shape in zip(pyramids, shapes):
                nrm = contour_normals(shape, neighbours)
                tan = np.stack([nrm[:, 1], -nrm[:, 0]], axis=1)
                for s in tangent_shifts:
                    centre = (shape + s * tan / f) * f
                    xy = centre[:, None, :] + offsets[None, :, None] * nrm[:, None, :]
                    rows.append(_derivative_profiles(_remap(pyr[level], xy).astype(np.float64)))
            prof = np.stack(rows, axis=1)  # (n_points, n_samples, 2k)
            mean = prof.mean(1)
            dev = prof - mean[:, None, :]
            cov = np.einsum("nsi,nsj->nij", dev, dev) / max(prof.shape[1] - 1, 1)
            var = np.trace(cov, axis1=1, axis2=2) / cov.shape[1]
            floor = np.maximum(var, 1e-8)[:, None, None] * np.eye(cov.shape[1])
            invs.append(np.linalg.inv(cov + regularisation * floor + 1e-10 * np.eye(cov.shape[1])))
            means.append(mean)
        return cls(k, tuple(means), tuple(invs), np.asarray(neighbours))

    def cost(self, image: np.ndarray, shape: np.ndarray, level: int = 0) -> float:
        """Mean Mahalanobis distance of the profiles at ``shape`` (n_points, 2) itself (lower: a better fit).

        ``image`` is the pyramid level ``level`` of the frame.
        """
        k = self.half_length
        f = 2.0 ** -level
        nrm = contour_normals(shape, self.neighbours)
        t = np.arange(-k, k + 1, dtype=np.float64)
        xy = shape[:, None, :] * f + t[None, :, None] * nrm[:, None, :]
        dev = _derivative_profiles(_remap(image, xy).astype(np.float64)) - self.means[level]
        return float(np.einsum("ni,nik,nk->n", dev, self.inverse_covariances[level], dev).mean())

    def best_offsets(self, image: np.ndarray, shape: np.ndarray, level: int, search_length: int
                     ) -> tuple[np.ndarray, np.ndarray]:
        """Offsets along the normals where the profiles fit best, at one level.

        Parameters
        ----------
        image : ndarray, shape (H_l, W_l) float32
            The pyramid level ``level`` of the frame.
        shape : ndarray, shape (n_points, 2)
            Current points in frame coordinates.
        search_length : int
            ``m``: offsets ``-m..m`` pixels of that level are tried.

        Returns
        -------
        offsets : ndarray, shape (n_points,)
            Best offsets in pixels *of the frame* (sub-pixel, parabolic), along ``normals``.
        normals : ndarray, shape (n_points, 2)
        """
        k, m = self.half_length, int(search_length)
        f = 2.0 ** -level
        nrm = contour_normals(shape, self.neighbours)
        t = np.arange(-(k + m), k + m + 1, dtype=np.float64)
        xy = shape[:, None, :] * f + t[None, :, None] * nrm[:, None, :]
        d = np.diff(_remap(image, xy).astype(np.float64), axis=-1)  # (n, 2(k+m))
        win = np.lib.stride_tricks.sliding_window_view(d, 2 * k, axis=1)  # (n, 2m+1, 2k)
        win = win / (np.abs(win).sum(-1, keepdims=True) + 1e-6)
        dev = win - self.means[level][:, None, :]
        cost = np.einsum("nji,nik,njk->nj", dev, self.inverse_covariances[level], dev)
        j = cost.argmin(1)
        sub = np.zeros(len(j))
        inner = (j > 0) & (j < 2 * m)
        if inner.any():
            r = np.flatnonzero(inner)
            c0, c1, c2 = cost[r, j[r] - 1], cost[r, j[r]], cost[r, j[r] + 1]
            den = c0 - 2 * c1 + c2
            ok = den > 1e-12
            sub[r[ok]] = np.clip(0.5 * (c0[ok] - c2[ok]) / den[ok], -0.5, 0.5)
        return (j - m + sub) / f, nrm


@dataclass(frozen=True, eq=False)
class ActiveShapeModel:
    """Shape model + profile models; :meth:`search` moves a shape onto a frame's edges.

    Attributes
    ----------
    pdm : PointDistributionModel
        Similarity-aligned shape model of the training shapes.
    projector : ShapeProjector
    profiles : ProfileModel
    """

    pdm: PointDistributionModel
    projector: ShapeProjector
    profiles: ProfileModel

    @classmethod
    def build(cls, pyramids: Sequence[Pyramid], shapes: np.ndarray, *, pdm: PointDistributionModel | None = None,
              neighbours: np.ndarray | None = None, half_length: int = 4, n_levels: int = 3,
              regularisation: float = 0.2, variance_kept: float = 0.98) -> ActiveShapeModel:
        """Models of ``shapes`` (n, n_points, 2) in the frames whose pyramids are given."""
        shapes = np.asarray(shapes, dtype=np.float64)
        if pdm is None:
            pdm = PointDistributionModel.fit(shapes, variance_kept=variance_kept, scaling=True)
        nb = template_neighbours() if neighbours is None else np.asarray(neighbours)
        if len(nb) != shapes.shape[1]:
            raise TrainingError(f"contour neighbours are given for {len(nb)} points but the shapes have "
                                f"{shapes.shape[1]}")
        n_levels = min(n_levels, min(len(p) for p in pyramids))
        prof = ProfileModel.fit(pyramids, shapes, nb, half_length=half_length, n_levels=n_levels,
                                regularisation=regularisation)
        return cls(pdm, ShapeProjector.build(pdm), prof)

    def search(self, pyramid: Pyramid, init: np.ndarray, *, fixed: np.ndarray | None = None,
               search_length: int = 3, n_iter: int = 4, n_std: float = 3.0, levels: Sequence[int] | None = None,
               step: float = 1.0) -> np.ndarray:
        """Profile search from ``init`` (n_points, 2), coarse to fine.

        Parameters
        ----------
        pyramid : sequence of ndarray
            :func:`grey_pyramid` of the frame (at least as many levels as the model uses).
        init : ndarray, shape (n_points, 2)
        fixed : ndarray, shape (n_points,) bool, optional
            Points that stay where ``init`` has them.
        search_length : int
            Offsets tried each side of a point, in pixels of each level.
        n_iter : int
            Search-and-project rounds per level.
        n_std : float
            Shape parameters are clamped to +-``n_std`` standard deviations.
        levels : sequence of int, optional
            Pyramid levels to search, coarse first (default: all of the model's).
        step : float
            Fraction of each suggested move that is taken.

        Returns
        -------
        ndarray, shape (n_points, 2)
        """
        x = np.asarray(init, dtype=np.float64).copy()
        fx = None if fixed is None else np.asarray(fixed, dtype=bool)
        w = _weights(len(x), fx)
        levels = list(range(self.profiles.n_levels - 1, -1, -1)) if levels is None else list(levels)
        b = None
        for level in levels:
            for _ in range(n_iter):
                off, nrm = self.profiles.best_offsets(pyramid[level], x, level, search_length)
                target = x + step * off[:, None] * nrm
                if fx is not None:
                    target[fx] = init[fx]
                x_new, b = self.projector(target, weights=w, n_std=n_std, b0=b)
                moved = np.abs(x_new - x).max()
                x = x_new
                if moved < 0.2 * 2.0 ** level:
                    break
        if fx is not None:
            x[fx] = np.asarray(init)[fx]
        return x


# ----------------------------------------------------------------------------- appearance fitting

def _ring_matrix(n_points: int, outline: np.ndarray, margin: float) -> np.ndarray:
    """``(n_points + n_ring, n_points)`` linear map from points to mesh vertices (see ``with_ring``)."""
    eye = np.eye(n_points)
    if margin <= 0 or len(outline) == 0:
        return eye
    centre = np.full((1, n_points), 1.0 / n_points)
    ring = (1.0 + margin) * eye[outline] - margin * centre
    return np.concatenate([eye, ring], axis=0)


def _normalised(tex: np.ndarray) -> np.ndarray:
    """Zero mean, unit variance (float32)."""
    tex = np.asarray(tex, dtype=np.float32)
    tex = tex - np.float32(tex.sum(dtype=np.float64) / len(tex))
    sd = float(np.sqrt((tex @ tex) / len(tex)))
    tex *= np.float32(1.0 / max(sd, 1e-6))
    return tex


@dataclass(frozen=True, eq=False)
class _FitterLevel:
    """Precomputed data of one texture resolution (all textures float32)."""

    resolution: float  # texture pixels per frame pixel
    pyramid_level: int  # the pyramid level sampled
    frame: ReferenceFrame
    sampling: sparse.csr_matrix  # (n_pixels, n_mesh): texture pixel position = barycentric mix of vertices
    mean_texture: np.ndarray  # (n_pixels,), normalised
    appearance: np.ndarray  # (n_pixels, n_modes + 1) orthonormal: texture modes and the constant
    descent: np.ndarray  # (n_params, n_pixels): (SD^T SD)^-1 SD^T of the inverse algorithm
    point_basis: np.ndarray  # (n_params, n_points, 2) point displacement per parameter, texture pixels
    jacobian_x: np.ndarray  # (n_pixels, n_params): x displacement of each texture pixel per parameter
    jacobian_y: np.ndarray  # (n_pixels, n_params)
    triangle_inverse: np.ndarray  # (n_triangles, 3, 3): inverse of [x y 1] rows of each reference triangle
    incidence: np.ndarray  # (n_points, n_triangles): 1/degree where a point is a triangle's vertex

    @property
    def n_pixels(self) -> int:
        return self.frame.n_pixels


@dataclass(frozen=True, eq=False)
class AppearanceFitter:
    """Project-out compositional fitting of the appearance model's shape-free texture.

    The objective is the part of the normalised shape-free texture that the texture
    modes cannot explain, ``|(I - A A^T)(t(x) - t_mean)|^2`` over the shape ``x`` of the
    model's points (similarity pose + shape modes, clamped to +-``n_std`` s.d. after
    every step); optionally plus ``beta |t(x) - t_prev|^2`` for a template texture
    (the previous frame's). Coarse texture resolutions first.

    Attributes
    ----------
    points : ndarray, shape (n_points,)
        Indices, in the full shape, of the points this model fits (all, or a part).
    pdm : PointDistributionModel
        Similarity-aligned shape model of those points.
    projector : ShapeProjector
    appearance : AppearanceModel or None
        The project's appearance model at the finest resolution (None when built from
        one frame: the texture is then that frame's and has no modes).
    margin : float
        Margin ring (see :func:`hierface_core.files.hierarchy.with_ring`) around the points.
    mesh_matrix : ndarray, shape (n_mesh, n_points)
        Mesh vertices (points, then ring) as a linear map of the points.
    levels : tuple of _FitterLevel
        Coarse to fine.
    """

    points: np.ndarray
    pdm: PointDistributionModel
    projector: ShapeProjector
    appearance: AppearanceModel | None
    margin: float
    mesh_matrix: np.ndarray
    levels: tuple[_FitterLevel, ...]

    @property
    def n_levels(self) -> int:
        return len(self.levels)

    @property
    def n_pyramid_levels(self) -> int:
        """Pyramid levels a frame needs for this model."""
        return max(lv.pyramid_level for lv in self.levels) + 1

    @classmethod
    def build(cls, pyramids: Sequence[Pyramid], shapes: np.ndarray, *, points: np.ndarray | None = None,
              pdm: PointDistributionModel | None = None, margin: float = 0.05,
              resolutions: Sequence[float] = (0.25, 0.5), variance_kept: float = 0.98,
              shape_variance_kept: float = 0.98, max_texture_modes: int | None = None) -> AppearanceFitter:
        """Build from frames' pyramids and their shapes ``(n, n_all_points, 2)``.

        Parameters
        ----------
        pyramids : sequence of pyramids
            :func:`grey_pyramid` of each training frame.
        shapes : ndarray, shape (n, n_all_points, 2)
        points : ndarray of int, optional
            The points to model (default: all).
        pdm : PointDistributionModel, optional
            Shape model of those points (default: fitted here, with scaling).
        margin : float
            Margin ring outside the points' convex hull, as a fraction of each hull
            point's distance from the centroid (0: the mesh is the hull).
        resolutions : sequence of float
            Texture pixels per frame pixel at each level, coarse first.
        variance_kept, max_texture_modes :
            Texture variance the appearance model's texture PCA keeps, and at most this
            many texture modes.
        shape_variance_kept : float
            Shape variance the shape model keeps (when it is fitted here).
        """
        shapes = np.asarray(shapes, dtype=np.float64)
        n_all = shapes.shape[1]
        idx = np.arange(n_all) if points is None else np.asarray(points, dtype=np.int64)
        sub = shapes[:, idx]
        if pdm is None:
            pdm = PointDistributionModel.fit(sub, variance_kept=shape_variance_kept, scaling=True)
        mean = pdm.mean_shape
        outline = outline_indices(mean) if margin > 0 else np.zeros(0, np.int64)
        L = _ring_matrix(len(idx), outline, margin)
        mean_mesh = L @ mean
        tri = triangulate(mean_mesh)
        aligned = np.stack([SimilarityTransform.from_estimate(s, mean)(s) for s in sub])
        n_pyr = min(len(p) for p in pyramids)
        levels, appearance = [], None
        for r in resolutions:
            plevel = min(max(0, int(np.floor(np.log2(1.0 / r) + 1e-9))), n_pyr - 1)
            frame = ReferenceFrame.build(mean_mesh, tri, scale=r)
            sampling = cls._sampling_matrix(frame)
            f = 2.0 ** -plevel
            tex = np.stack([_remap(p[plevel], sampling @ ((L @ s) * f)) for p, s in zip(pyramids, sub)])
            tex, _, _ = normalise_textures(tex)
            modes = np.zeros((tex.shape[1], 0), np.float32)
            a0 = tex.mean(0)
            if len(tex) >= 2 and float(np.ptp(tex, axis=0).max()) > 1e-4:
                app, _ = AppearanceModel.fit(aligned, tex, frame, variance_kept=variance_kept,
                                             max_modes=max_texture_modes)
                a0 = app.texture_pca.mean.astype(np.float32)
                modes = app.texture_pca.components.astype(np.float32)
                appearance = app
            levels.append(cls._precompute(frame, sampling, r, plevel, a0, modes, mean, L, pdm))
        return cls(idx, pdm, ShapeProjector.build(pdm), appearance, float(margin), L, tuple(levels))

    @staticmethod
    def _sampling_matrix(frame: ReferenceFrame) -> sparse.csr_matrix:
        n = frame.n_pixels
        rows = np.repeat(np.arange(n), 3)
        cols = frame.triangles[frame.pixel_triangle].ravel()
        vals = frame.barycentric.astype(np.float64).ravel()
        return sparse.csr_matrix((vals, (rows, cols)), shape=(n, len(frame.shape)))

    @staticmethod
    def _precompute(frame: ReferenceFrame, sampling, r: float, plevel: int, a0: np.ndarray, modes: np.ndarray,
                    mean: np.ndarray, L: np.ndarray, pdm: PointDistributionModel) -> _FitterLevel:
        n = len(mean)
        # Point displacement basis in texture pixels: similarity (scale, rotation, x, y) then shape modes.
        c = (mean - mean.mean(0)) * r
        sim = np.stack([c, np.stack([-c[:, 1], c[:, 0]], 1), np.tile([1.0, 0.0], (n, 1)),
                        np.tile([0.0, 1.0], (n, 1))])
        shape_modes = (pdm.pca.components.T.reshape(-1, n, 2) * r)[pdm.pca.std > 0]
        basis = np.concatenate([sim, shape_modes]).reshape(-1, 2 * n)
        q, rr = np.linalg.qr(basis.T)
        keep = np.abs(np.diag(rr)) > 1e-8 * np.abs(np.diag(rr)).max()
        point_basis = q[:, keep].T.reshape(-1, n, 2)
        mesh_basis = np.einsum("mn,pnd->pmd", L, point_basis)  # (n_params, n_mesh, 2)
        jx = np.asarray(sampling @ mesh_basis[..., 0].T, dtype=np.float32)  # (n_pixels, n_params)
        jy = np.asarray(sampling @ mesh_basis[..., 1].T, dtype=np.float32)
        # Steepest-descent images on the mean texture (the inverse algorithm's fixed Jacobian).
        gx, gy = _texture_gradient(frame, a0)
        sd = gx[:, None] * jx + gy[:, None] * jy
        const = np.full((len(a0), 1), 1.0 / np.sqrt(len(a0)))
        app, _ = np.linalg.qr(np.concatenate([modes.astype(np.float64), const], axis=1))
        sd = sd - app @ (app.T @ sd)
        h = sd.T @ sd
        descent = np.linalg.solve(h + 1e-9 * np.trace(h) * np.eye(len(h)), sd.T).astype(np.float32)
        ref = np.concatenate([frame.shape[frame.triangles], np.ones(frame.triangles.shape + (1,))], axis=2)
        tri_inv = np.linalg.pinv(ref)  # (n_triangles, 3, 3)
        inc = np.zeros((n, len(frame.triangles)))
        for t, corners in enumerate(frame.triangles):
            for v in corners:
                if v < n:
                    inc[v, t] = 1.0
        inc /= np.maximum(inc.sum(1, keepdims=True), 1.0)
        return _FitterLevel(float(r), int(plevel), frame, sampling, a0.astype(np.float32), app.astype(np.float32),
                            descent, point_basis, np.ascontiguousarray(jx), np.ascontiguousarray(jy), tri_inv, inc)

    # -- textures ------------------------------------------------------------------------
    def _texture(self, lv: _FitterLevel, pyramid: Pyramid, pts: np.ndarray) -> np.ndarray:
        mesh = (self.mesh_matrix @ pts) * 2.0 ** -lv.pyramid_level
        return _normalised(_remap(pyramid[lv.pyramid_level], lv.sampling @ mesh))

    def sample_texture(self, pyramid: Pyramid, shape: np.ndarray, level: int) -> np.ndarray:
        """Normalised shape-free texture ``(n_pixels,)`` float32 of a frame at level ``level``.

        ``shape`` is the full shape ``(n_all_points, 2)`` (only this model's points are used).
        """
        return self._texture(self.levels[level], pyramid, np.asarray(shape, dtype=np.float64)[self.points])

    def texture_residual(self, pyramid: Pyramid, shape: np.ndarray, level: int = -1) -> float:
        """RMS of the normalised texture error left after projecting out the texture modes.

        ``shape`` is the full shape ``(n_all_points, 2)``. A measure of fit quality: 0 for a
        texture the model explains exactly, about 1.4 for an unrelated one.
        """
        lv = self.levels[level]
        e = self.sample_texture(pyramid, shape, level) - lv.mean_texture
        e = e - lv.appearance @ (lv.appearance.T @ e)
        return float(np.sqrt(np.mean(e.astype(np.float64) ** 2)))

    # -- fitting -------------------------------------------------------------------------
    @staticmethod
    def _objective(lv: _FitterLevel, tex: np.ndarray, template: np.ndarray | None, beta: float
                   ) -> tuple[np.ndarray, float]:
        """The projected-out error ``e_po`` of a texture and the objective's value there."""
        A = lv.appearance
        e = tex - lv.mean_texture
        e -= A @ (A.T @ e)
        cost = float(e @ e)
        if template is not None and beta > 0:
            d = tex - template
            cost += beta * float(d @ d)
        return e, cost

    def _forward_step(self, lv: _FitterLevel, tex: np.ndarray, e: np.ndarray, template: np.ndarray | None,
                      beta: float) -> np.ndarray:
        """Gauss-Newton step ``dp`` of the objective, with the warped frame's own gradient."""
        gx, gy = _texture_gradient(lv.frame, tex)
        sd = gx[:, None] * lv.jacobian_x
        sd += gy[:, None] * lv.jacobian_y
        A = lv.appearance
        # With A orthonormal: SD_po^T SD_po = SD^T SD - C^T C (C = A^T SD) and SD_po^T e_po = SD^T e_po.
        G = sd.T @ sd
        C = A.T @ sd
        h = G.astype(np.float64) - (C.T @ C).astype(np.float64)
        r = e if template is None or beta <= 0 else e + np.float32(beta) * (tex - template)
        g = (sd.T @ r).astype(np.float64)
        if template is not None and beta > 0:
            h += beta * G.astype(np.float64)
        return -np.linalg.solve(h + 1e-9 * np.trace(h) * np.eye(len(h)), g)

    def fit(self, pyramid: Pyramid, shape: np.ndarray, *, fixed: np.ndarray | None = None,
            n_iter: int | Sequence[int] = 10, n_std: float = 3.0, tol: float = 0.02,
            algorithm: str = "forward", templates: Sequence[np.ndarray] | None = None,
            template_weight: float = 0.0) -> np.ndarray:
        """Refine the model's points of ``shape`` (n_all_points, 2); other points are left as they are.

        Parameters
        ----------
        pyramid : sequence of ndarray
            :func:`grey_pyramid` of the frame.
        shape : ndarray, shape (n_all_points, 2)
            Starting shape (frame coordinates).
        fixed : ndarray, shape (n_all_points,) bool, optional
            Points that stay exactly where ``shape`` has them.
        n_iter : int or sequence of int
            Gauss-Newton steps per level (at most).
        n_std : float
            Shape parameters are clamped to +-``n_std`` s.d. after every step.
        tol : float
            A level stops when no point moves more than this (frame pixels). Each level
            ends on the shape of lowest objective it has visited.
        algorithm : {"forward", "inverse"}
            ``"forward"``: project-out forward compositional, the Jacobian from the frame's
            own warped texture at every step (exact Gauss-Newton on the objective);
            ``"inverse"``: project-out inverse compositional (Jacobian precomputed on the
            mean texture; cheaper, biased where the texture is far from the mean; no
            template term).
        templates : sequence of ndarray, optional
            One texture per level (:meth:`sample_texture` of the previous frame at its
            shape): with ``template_weight > 0`` the objective also asks for that texture.
        template_weight : float
            ``beta``, the weight of the template term relative to the model term.

        Returns
        -------
        ndarray, shape (n_all_points, 2)
        """
        if algorithm not in ("forward", "inverse"):
            raise ValueError(f"algorithm must be 'forward' or 'inverse', not {algorithm!r}")
        out = np.asarray(shape, dtype=np.float64).copy()
        pts = out[self.points].copy()
        fx = None if fixed is None else np.asarray(fixed, dtype=bool)[self.points]
        if fx is not None and not fx.any():
            fx = None
        w = _weights(len(pts), fx)
        start = pts.copy()
        iters = [int(n_iter)] * self.n_levels if np.isscalar(n_iter) else [int(i) for i in n_iter]
        b = None
        for li, lv in enumerate(self.levels):
            template = None if templates is None else templates[li]
            beta = template_weight if template is not None else 0.0
            best: tuple[float, np.ndarray, np.ndarray | None] | None = None
            for it in range(iters[li] + 1):
                tex = self._texture(lv, pyramid, pts)
                e, cost = self._objective(lv, tex, template, beta)
                if best is None or cost < best[0]:
                    best = (cost, pts, b)
                if it == iters[li]:
                    break
                if algorithm == "inverse":
                    dp = -(lv.descent @ (tex - lv.mean_texture))
                else:
                    dp = self._forward_step(lv, tex, e, template, beta)
                d = np.tensordot(dp, lv.point_basis, axes=1)  # (n_points, 2) texture pixels
                # Compose: texture-frame displacements through the current warp's local linear maps.
                mesh = self.mesh_matrix @ pts
                A = np.matmul(lv.triangle_inverse, mesh[lv.frame.triangles])  # (m, 3, 2) texture -> frame
                lin = lv.incidence @ A[:, :2, :].reshape(len(A), 4)  # (n, 4): d/dx (2), d/dy (2)
                target = pts + d[:, :1] * lin[:, :2] + d[:, 1:] * lin[:, 2:]
                if fx is not None:
                    target[fx] = start[fx]
                new, b = self.projector(target, weights=w, n_std=n_std, b0=b, n_iter=2)
                moved = float(np.abs(new - pts).max())
                pts = new
                if moved < tol:
                    # Converged: one more look at the objective decides between this and the best so far.
                    tex = self._texture(lv, pyramid, pts)
                    if self._objective(lv, tex, template, beta)[1] < best[0]:
                        best = (0.0, pts, b)
                    break
            # Never end a level worse than the best shape it has seen (Gauss-Newton can overshoot).
            _, pts, b = best
        if self.n_levels > 1:
            # Nor worse, at the finest level, than where the fit started (a coarse level can mislead).
            lv = self.levels[-1]
            template = None if templates is None else templates[-1]
            beta = template_weight if template is not None else 0.0
            cost = self._objective(lv, self._texture(lv, pyramid, pts), template, beta)[1]
            if self._objective(lv, self._texture(lv, pyramid, start), template, beta)[1] < cost:
                pts = start.copy()
        if fx is not None:
            pts[fx] = start[fx]
        out[self.points] = pts
        return out


def _texture_gradient(frame: ReferenceFrame, texture: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x and y derivatives ``(n_pixels,)`` float32 of a texture in its reference frame."""
    img = frame.to_image(np.asarray(texture, dtype=np.float32))
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3, scale=1 / 8).ravel()[frame.pixels]
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3, scale=1 / 8).ravel()[frame.pixels]
    return gx, gy


def default_mouth_points() -> np.ndarray:
    """Template indices of the lips (outer and inner contours), the default refined part."""
    return np.concatenate([GROUPS["lip_outer"].indices, GROUPS["lip_inner"].indices])
