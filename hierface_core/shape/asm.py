"""Active Shape Model search, refined by fitting a shape-free appearance model.

Two searches over one point distribution model (a similarity-aligned
:class:`~.pdm.PointDistributionModel`), both keeping the shape within +-3 s.d. of the
model and both able to hold some points where a person put them:

* :class:`ActiveShapeModel` (Cootes et al. 1995, 2000): for each point a model of the
  normalised grey-level *derivative* profile along the contour normal (mean and
  covariance over the training images, one per level of a Gaussian pyramid); a search
  moves each point along its normal to the offset of least Mahalanobis distance, then
  projects the moved points onto the shape model; coarse levels first.
* :class:`AppearanceFitter` (Matthews & Baker 2004, "project-out inverse
  compositional"): the project's own appearance model
  (:class:`~hierface_core.appearance.AppearanceModel`, texture PCA of shape-free
  luminance sampled with :class:`~hierface_core.warp.ReferenceFrame`) is fitted by
  Gauss-Newton steps whose Jacobian is precomputed on the mean texture, with the
  texture modes projected out. It can model the whole face or a part (the mouth, where
  profile search alone is weakest), and each level runs at its own texture resolution.

Images enter as float32 grey pyramids (:func:`grey_pyramid`): level ``l`` is
``2**-l`` the size of the frame, and a point ``x`` of the frame (project convention,
origin at the top-left pixel's corner) is ``x / 2**l`` there.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np

from ..appearance import AppearanceModel, normalise_textures
from ..errors import TrainingError
from ..hierarchy import outline_indices, with_ring
from ..landmarks import GROUPS
from ..warp import ReferenceFrame, triangle_affines, triangulate
from .pdm import PointDistributionModel, SimilarityTransform

__all__ = [
    "grey_pyramid",
    "template_neighbours",
    "contour_normals",
    "ProfileModel",
    "ActiveShapeModel",
    "AppearanceFitter",
    "FIXED_WEIGHT",
]

#: Weight of a point the user fixed, relative to 1 for a free point, in every shape projection.
FIXED_WEIGHT = 1e4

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

def project_shape(pdm: PointDistributionModel, shape: np.ndarray, *, weights: np.ndarray | None = None,
                  n_std: float = 3.0, b0: np.ndarray | None = None, n_iter: int = 4
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The closest plausible shape: ``(points (n, 2), b)``, parameters clamped to +-``n_std`` s.d."""
    b, pose = pdm.fit_shape(shape, n_std=n_std, weights=weights, b0=b0, n_iter=n_iter, tol=1e-6)
    return pdm.instance(b, pose), b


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
            tangent_shifts: Sequence[float] = (-1.0, 0.0, 1.0)) -> "ProfileModel":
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
    profiles : ProfileModel
    """

    pdm: PointDistributionModel
    profiles: ProfileModel

    @classmethod
    def build(cls, pyramids: Sequence[Pyramid], shapes: np.ndarray, *, pdm: PointDistributionModel | None = None,
              neighbours: np.ndarray | None = None, half_length: int = 4, n_levels: int = 3,
              regularisation: float = 0.2, variance_kept: float = 0.98) -> "ActiveShapeModel":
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
        return cls(pdm, prof)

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
                x_new, b = project_shape(self.pdm, target, weights=w, n_std=n_std, b0=b)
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


@dataclass(frozen=True, eq=False)
class _FitterLevel:
    """Precomputed project-out inverse compositional data of one texture resolution."""

    resolution: float
    pyramid_level: int
    frame: ReferenceFrame
    mean_texture: np.ndarray  # (n_pixels,) float32, normalised
    appearance: np.ndarray  # (n_pixels, n_modes) float32, orthonormal (with the constant vector)
    descent: np.ndarray  # (n_params, n_pixels) float32: (SD^T SD)^-1 SD^T
    point_basis: np.ndarray  # (n_params, n_points, 2) point displacement per parameter, frame pixels
    incidence: np.ndarray  # (n_points, n_triangles) float64: 1/degree where a point is a triangle's vertex


@dataclass(frozen=True, eq=False)
class AppearanceFitter:
    """Project-out inverse compositional fitting of a shape-free texture model.

    Attributes
    ----------
    points : ndarray, shape (n_points,)
        Indices, in the full shape, of the points this model fits (all, or a part).
    pdm : PointDistributionModel
        Similarity-aligned shape model of those points.
    appearance : AppearanceModel or None
        The project's appearance model at the finest resolution (None when built from
        one frame: the texture is then that frame's and has no modes).
    margin : float
        Margin ring (see :func:`hierface_core.hierarchy.with_ring`) around the points.
    outline : ndarray
        Point indices (local) whose ring copies extend the mesh.
    levels : tuple of _FitterLevel
        Coarse to fine.
    """

    points: np.ndarray
    pdm: PointDistributionModel
    appearance: AppearanceModel | None
    margin: float
    outline: np.ndarray
    mesh_matrix: np.ndarray
    levels: tuple[_FitterLevel, ...]

    @property
    def n_levels(self) -> int:
        return len(self.levels)

    @property
    def max_pyramid_level(self) -> int:
        return max(lv.pyramid_level for lv in self.levels)

    def mesh(self, points: np.ndarray) -> np.ndarray:
        """Mesh vertices ``(n_mesh, 2)`` (points then ring) of this model's points ``(n_points, 2)``."""
        return self.mesh_matrix @ points

    @classmethod
    def build(cls, pyramids: Sequence[Pyramid], shapes: np.ndarray, *, points: np.ndarray | None = None,
              pdm: PointDistributionModel | None = None, margin: float = 0.12,
              resolutions: Sequence[float] = (0.25, 0.5), variance_kept: float = 0.98,
              shape_variance_kept: float = 0.98, max_texture_modes: int | None = None,
              gradient_sigma: float = 0.0) -> "AppearanceFitter":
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
        variance_kept : float
            Texture variance the appearance model's texture PCA keeps.
        max_texture_modes : int, optional
            At most this many texture modes (all that ``variance_kept`` asks otherwise).
        gradient_sigma : float
            Gaussian smoothing (texture pixels) of the mean texture before its gradient.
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
        levels = []
        appearance = None
        for r in resolutions:
            plevel = max(0, int(np.floor(np.log2(1.0 / r) + 1e-9)))
            plevel = min(plevel, min(len(p) for p in pyramids) - 1)
            frame = ReferenceFrame.build(mean_mesh, tri, scale=r)
            tex = np.stack([frame.sample(p[plevel], (L @ s) * 2.0 ** -plevel) for p, s in zip(pyramids, sub)])
            tex, _, _ = normalise_textures(tex)
            if len(tex) >= 2 and np.ptp(tex, axis=0).max() > 1e-6:
                app, _ = AppearanceModel.fit(aligned, tex, frame, variance_kept=variance_kept,
                                             max_modes=max_texture_modes)
                a0 = app.texture_pca.mean.astype(np.float32)
                modes = app.texture_pca.components.astype(np.float32)
                appearance = app
            else:
                a0 = tex.mean(0).astype(np.float32)
                modes = np.zeros((len(a0), 0), np.float32)
            levels.append(cls._precompute(frame, r, plevel, a0, modes, mean, L, pdm, gradient_sigma))
        return cls(idx, pdm, appearance, float(margin), outline, L, tuple(levels))

    @staticmethod
    def _precompute(frame: ReferenceFrame, r: float, plevel: int, a0: np.ndarray, modes: np.ndarray,
                    mean: np.ndarray, L: np.ndarray, pdm: PointDistributionModel, sigma: float) -> _FitterLevel:
        n = len(mean)
        # Point displacement basis in frame pixels: similarity (scale, rotation, x, y) then shape modes.
        c = (mean - mean.mean(0)) * r
        sim = np.stack([c, np.stack([-c[:, 1], c[:, 0]], 1), np.tile([1.0, 0.0], (n, 1)),
                        np.tile([0.0, 1.0], (n, 1))])
        shape_modes = (pdm.pca.components.T.reshape(-1, n, 2) * r)[pdm.pca.std > 0]
        basis = np.concatenate([sim, shape_modes]).reshape(-1, 2 * n)
        q, rr = np.linalg.qr(basis.T)
        keep = np.abs(np.diag(rr)) > 1e-8 * np.abs(np.diag(rr)).max()
        point_basis = q[:, keep].T.reshape(-1, n, 2)
        mesh_basis = np.einsum("mn,pnd->pmd", L, point_basis)  # (n_params, n_mesh, 2)
        # Steepest-descent images on the mean texture.
        img = frame.to_image(a0)
        if sigma > 0:
            img = cv2.GaussianBlur(img, (0, 0), sigma)
        gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3, scale=1 / 8).ravel()[frame.pixels]
        gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3, scale=1 / 8).ravel()[frame.pixels]
        verts = frame.triangles[frame.pixel_triangle]  # (n_pix, 3)
        bary = frame.barycentric.astype(np.float64)
        dw = np.einsum("pk,qpkd->pqd", bary, mesh_basis[:, verts])  # (n_pix, n_params, 2)
        sd = gx[:, None] * dw[..., 0] + gy[:, None] * dw[..., 1]
        const = np.full((len(a0), 1), 1.0 / np.sqrt(len(a0)), np.float32)
        app = np.concatenate([modes, const], axis=1)
        app, _ = np.linalg.qr(app.astype(np.float64))
        sd = sd - app @ (app.T @ sd)
        h = sd.T @ sd
        descent = np.linalg.solve(h + 1e-9 * np.trace(h) * np.eye(len(h)), sd.T).astype(np.float32)
        # Triangles around each point (for the compositional update's local linear maps).
        inc = np.zeros((n, len(frame.triangles)))
        for t, tri in enumerate(frame.triangles):
            for v in tri:
                if v < n:
                    inc[v, t] = 1.0
        deg = inc.sum(1, keepdims=True)
        inc = inc / np.maximum(deg, 1.0)
        return _FitterLevel(float(r), int(plevel), frame, a0, app.astype(np.float32), descent, point_basis, inc)

    def texture_residual(self, pyramid: Pyramid, shape: np.ndarray, level: int = -1) -> float:
        """RMS of the normalised texture error left after projecting out the texture modes.

        ``shape`` is the full shape ``(n_all_points, 2)``; a measure of fit quality (0 is
        a texture the model explains exactly; unrelated textures give about 1).
        """
        lv = self.levels[level]
        pts = np.asarray(shape, dtype=np.float64)[self.points]
        e = self._error(lv, pyramid, pts)
        e = e - lv.appearance @ (lv.appearance.T @ e)
        return float(np.sqrt(np.mean(e.astype(np.float64) ** 2)))

    def _error(self, lv: _FitterLevel, pyramid: Pyramid, pts: np.ndarray) -> np.ndarray:
        mesh = self.mesh_matrix @ pts
        tex = lv.frame.sample(pyramid[lv.pyramid_level], mesh * 2.0 ** -lv.pyramid_level).astype(np.float32)
        tex -= tex.mean()
        tex /= max(float(tex.std()), 1e-6)
        return tex - lv.mean_texture

    def fit(self, pyramid: Pyramid, shape: np.ndarray, *, fixed: np.ndarray | None = None,
            n_iter: int | Sequence[int] = 10, n_std: float = 3.0, levels: Sequence[int] | None = None,
            tol: float = 0.01) -> np.ndarray:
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
            Gauss-Newton steps per level.
        n_std : float
            Shape parameters are clamped to +-``n_std`` s.d. after every step.
        levels : sequence of int, optional
            Which levels to run (default all, coarse first).
        tol : float
            A level stops when no point moves more than this (frame pixels).

        Returns
        -------
        ndarray, shape (n_all_points, 2)
        """
        out = np.asarray(shape, dtype=np.float64).copy()
        pts = out[self.points].copy()
        fx = None if fixed is None else np.asarray(fixed, dtype=bool)[self.points]
        w = _weights(len(pts), fx)
        start = pts.copy()
        levels = range(self.n_levels) if levels is None else levels
        iters = [n_iter] * self.n_levels if np.isscalar(n_iter) else list(n_iter)
        b = None
        n_pts = len(pts)
        for li in levels:
            lv = self.levels[li]
            for _ in range(iters[li]):
                e = self._error(lv, pyramid, pts)
                dp = lv.descent @ e
                d = np.tensordot(dp.astype(np.float64), lv.point_basis, axes=1)  # (n_pts, 2) frame px
                A = triangle_affines(self.mesh_matrix @ pts, lv.frame.shape, lv.frame.triangles)
                lin = np.einsum("nt,tij->nij", lv.incidence, A[:, :, :2])
                target = pts - np.einsum("nij,nj->ni", lin, d)
                if fx is not None:
                    target[fx] = start[fx]
                new, b = project_shape(self.pdm, target, weights=w, n_std=n_std, b0=b)
                moved = float(np.abs(new - pts).max())
                pts = new
                if moved < tol:
                    break
        if fx is not None:
            pts[fx] = start[fx]
        out[self.points] = pts
        return out


def default_mouth_points() -> np.ndarray:
    """Template indices of the lips (outer and inner contours), the default refined part."""
    return np.concatenate([GROUPS["lip_outer"].indices, GROUPS["lip_inner"].indices])

