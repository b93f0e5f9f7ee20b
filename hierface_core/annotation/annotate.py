"""Landmark annotation: label every frame of a video from a few confirmed ones.

The paper labels its ~700 training frames with a bootstrapped Active Shape Model: a
few frames by hand, a model built from them labels the others, the best of those join
the training set, the model is rebuilt, and so on. Here:

* :class:`LandmarkTracker` holds the models built from some frames and their shapes:
  a similarity-aligned point distribution model, grey-level profile models for an
  Active Shape Model search (:class:`~hierface_core.annotation.asm.ActiveShapeModel`), and
  the project's appearance model fitted AAM-style
  (:class:`~hierface_core.annotation.asm.AppearanceFitter`) over the whole face and then
  over the lips alone, where profile search is weakest. A fit starts from a given
  shape. From a placed template (no neighbouring frame) the Active Shape Model's
  multi-resolution profile search runs first, for its wider capture range; with the
  previous frame given, the motion is instead predicted by pyramidal Lucas-Kanade
  optical flow and the previous texture joins the objective (frame-to-frame tracking).
  Points the user fixed stay exactly where they are.
* :func:`label_frames` labels chosen frames in order, each search starting from the
  nearest frame that already has landmarks (the editor's "run on the next N frames").
* :func:`bootstrap` is the batch form (``hierface annotate``): every gap between two
  confirmed frames is tracked forwards from its first and backwards from its last
  frame, the two blended by distance to each (drift control); then ``rounds - 1``
  times the tracker is rebuilt from the confirmed frames plus the automatic frames of
  best fit quality and every automatic frame is fitted again from its last estimate.

Labelled frames carry the state ``"automatic"``; confirmed frames are never changed.
Both are generators yielding :class:`~hierface_core.progress.Progress`; closing one
(cancel) leaves its input as it was (every object here is immutable).
"""

from __future__ import annotations

import contextlib
import itertools
from collections import OrderedDict
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from hierface_core.annotation.asm import (
    ActiveShapeModel,
    AppearanceFitter,
    default_mouth_points,
    grey_pyramid,
)
from hierface_core.appearance.pdm import PointDistributionModel, SimilarityTransform
from hierface_core.errors import LandmarkError, TrainingError
from hierface_core.files.landmarks import N_POINTS, LandmarkSequence
from hierface_core.files.video import iter_frames, probe_video
from hierface_core.progress import Progress, Work

__all__ = ["AnnotateConfig", "FitResult", "LandmarkTracker", "bootstrap", "label_frames"]


@dataclass(frozen=True)
class AnnotateConfig:
    """Every parameter of the landmark search, tracking and bootstrapping.

    Defaults were chosen by measurement on the shared news clip (``bench/annotate_cnn2.py``)
    and checked on the GRID clips.

    Attributes
    ----------
    shape_variance_kept : float
        Shape variance the point distribution models keep (0.9999: every mode that a
        handful of confirmed frames gives).
    n_std : float
        Shape parameters stay within +-``n_std`` standard deviations (Cootes: 3).
    profile_search : {"auto", "on", "off"}
        When to run the Active Shape Model's profile search before the appearance fit:
        ``"auto"`` only when a fit starts from neither a neighbouring frame (tracking) nor
        an earlier estimate of the same frame, i.e. from a placed template, where its
        multi-resolution search widens the capture range (news clip, starts displaced by
        a random similarity with 10 px s.d. per axis: 2 % of fits failed with it, 6 %
        without; 20 px: 6 % and 12 %); the appearance fit then starts from the search's
        result or the start, whichever its texture model prefers. After tracking it
        changed nothing measurable and costs about 8 ms a frame.
    appearance_refinement : bool
        Fit the whole-face appearance model (off: the Active Shape Model alone, plus
        the lip refinement if that is on).
    profile_levels : int
        Gaussian pyramid levels the profile search uses (coarse to fine).
    profile_half_length : int
        ``k``: profiles have ``2k + 1`` samples, one pixel apart at their level.
    profile_search_length : int
        Offsets ``-m..m`` (pixels of each level) tried along each normal.
    profile_iterations : int
        Search-and-constrain rounds per level.
    profile_regularisation : float
        Fraction of the mean variance added to each profile covariance's diagonal.
    face_resolutions : tuple of float
        Shape-free texture pixels per frame pixel of the whole-face appearance fit,
        coarse to fine.
    face_margin : float
        Margin ring of the face mesh beyond the landmarks' hull (fraction of each hull
        point's distance from the centroid).
    mouth_refinement : bool
        Refine the lips with their own appearance model after the face.
    mouth_resolutions : tuple of float
        Texture resolutions of the lip model.
    mouth_margin : float
        Margin ring of the lip mesh (takes in the skin around the lips).
    texture_variance_kept : float
        Texture variance each texture PCA keeps.
    max_texture_modes : int
        At most this many texture modes per model (speed; more frames give more modes).
    algorithm : {"forward", "inverse"}
        Project-out forward compositional (exact Gauss-Newton) or inverse compositional
        (precomputed Jacobian, cheaper, less accurate away from the mean texture).
    max_iterations : int
        Gauss-Newton steps per texture level, at most.
    tolerance : float
        A level stops once no point moves more than this many pixels.
    template_weight : float
        Weight of the previous frame's texture in the objective when tracking (0: none).
    optical_flow : bool
        Predict the motion from the previous frame with pyramidal Lucas-Kanade flow of
        the landmarks (a robust similarity of their flow) before the search.
    flow_window : int
        Lucas-Kanade window (pixels).
    flow_levels : int
        Lucas-Kanade pyramid levels above the frame.
    max_previous_gap : int
        A labelled frame at most this many frames away counts as "the previous frame"
        (its texture and motion are used); farther neighbours only give the start shape.
    both_directions : bool
        Bootstrapping tracks each gap between confirmed frames from both ends and blends.
    keep_fraction : float
        Share of the automatic frames, best fit quality first, that may join the
        training set when the tracker is rebuilt.
    max_training_frames : int
        At most this many automatic frames join (spread evenly over the video).
    frame_cache_mb : int
        Bootstrapping keeps decoded grey frames in memory up to this many megabytes
        (a 30 s 512x512 clip takes about 200 MB), so that its passes decode each frame once.
    """

    shape_variance_kept: float = 0.9999
    n_std: float = 3.0
    profile_search: str = "auto"
    appearance_refinement: bool = True
    profile_levels: int = 3
    profile_half_length: int = 6
    profile_search_length: int = 3
    profile_iterations: int = 4
    profile_regularisation: float = 0.2
    face_resolutions: tuple[float, ...] = (0.25, 0.5)
    face_margin: float = 0.05
    mouth_refinement: bool = True
    mouth_resolutions: tuple[float, ...] = (0.5, 1.0)
    mouth_margin: float = 0.35
    texture_variance_kept: float = 0.98
    max_texture_modes: int = 12
    algorithm: str = "forward"
    max_iterations: int = 10
    tolerance: float = 0.05
    template_weight: float = 0.3
    optical_flow: bool = True
    flow_window: int = 15
    flow_levels: int = 2
    max_previous_gap: int = 1
    both_directions: bool = True
    keep_fraction: float = 0.5
    max_training_frames: int = 80
    frame_cache_mb: int = 1024

    def __post_init__(self) -> None:
        if self.profile_search not in ("auto", "on", "off"):
            raise ValueError(f"profile_search must be 'auto', 'on' or 'off', not {self.profile_search!r}")
        if self.profile_search == "off" and not self.appearance_refinement:
            raise ValueError("with appearance_refinement off the profile search must not be 'off'")
        if self.algorithm not in ("forward", "inverse"):
            raise ValueError(f"algorithm must be 'forward' or 'inverse', not {self.algorithm!r}")
        if not 0 < self.shape_variance_kept <= 1 or not 0 < self.texture_variance_kept <= 1:
            raise ValueError("variance_kept values must be in (0, 1]")
        if not 0 < self.keep_fraction <= 1:
            raise ValueError("keep_fraction must be in (0, 1]")
        if not self.face_resolutions or not self.mouth_resolutions:
            raise ValueError("give at least one texture resolution")
        if min(self.face_resolutions + self.mouth_resolutions) <= 0:
            raise ValueError("texture resolutions must be positive")

    @property
    def n_pyramid_levels(self) -> int:
        """Pyramid levels a frame needs for every stage of the search."""
        res = min(self.face_resolutions + (self.mouth_resolutions if self.mouth_refinement else ()))
        texture = int(np.floor(np.log2(1.0 / res) + 1e-9)) + 1 if res < 1 else 1
        return max(texture, self.profile_levels if self.profile_search != "off" else 1)


@dataclass(frozen=True)
class FitResult:
    """One frame's fitted landmarks and how well the models explain the frame there.

    Attributes
    ----------
    points : ndarray, shape (82, 2)
    quality : float
        Sum over the appearance models (face, lips) of the RMS of the normalised texture
        error each leaves after projecting out its texture modes: lower is better; a
        model adds about 0.2-0.5 where it fits and about 1.4 for an unrelated texture.
        (Without appearance models: the profiles' mean Mahalanobis distance.)
    """

    points: np.ndarray
    quality: float


class _Frame:
    """A frame's grey image and (lazily) its float pyramid."""

    __slots__ = ("_levels", "_pyramid", "grey")

    def __init__(self, image: np.ndarray, levels: int):
        if image.ndim == 3:
            image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        self.grey = np.ascontiguousarray(image, dtype=np.uint8)
        self._levels = levels
        self._pyramid = None

    @property
    def pyramid(self) -> tuple[np.ndarray, ...]:
        if self._pyramid is None:
            self._pyramid = grey_pyramid(self.grey, self._levels)
        return self._pyramid


def _check_image(image: np.ndarray, what: str) -> np.ndarray:
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] != 3):
        raise ValueError(f"{what} must be an (H, W, 3) uint8 BGR or (H, W) uint8 image, got "
                         f"{image.dtype} array of shape {image.shape}")
    return image


def _check_shape(shape: np.ndarray, what: str) -> np.ndarray:
    arr = np.asarray(shape, dtype=np.float64)
    if arr.shape != (N_POINTS, 2):
        raise LandmarkError(f"{what} must have {N_POINTS} points of (x, y), got an array of shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise LandmarkError(f"{what} has NaN or infinite coordinates")
    return arr


class LandmarkTracker:
    """Shape + appearance models built from confirmed frames; fits new frames.

    Build with :meth:`build`. The models are read-only afterwards: fits may run in any thread.

    Attributes
    ----------
    config : AnnotateConfig
    asm : ActiveShapeModel
        Profile models and the similarity-aligned shape model of all 82 points.
    face : AppearanceFitter or None
        Whole-face appearance fit (None with ``appearance_refinement`` off).
    mouth : AppearanceFitter or None
        Lip refinement.
    n_training_frames : int
    image_size : (width, height)
    """

    def __init__(self, config: AnnotateConfig, asm: ActiveShapeModel, face: AppearanceFitter | None,
                 mouth: AppearanceFitter | None, n_training_frames: int, image_size: tuple[int, int]):
        self.config = config
        self.asm = asm
        self.face = face
        self.mouth = mouth
        self.n_training_frames = n_training_frames
        self.image_size = image_size

    # -- building ----------------------------------------------------------------------
    @classmethod
    def build(cls, images: Sequence[np.ndarray], shapes: np.ndarray, *, config: AnnotateConfig = AnnotateConfig()
              ) -> LandmarkTracker:
        """Models of ``shapes`` in ``images``.

        Parameters
        ----------
        images : sequence of ndarray, each (H, W, 3) uint8 BGR
            The frames (all of one size).
        shapes : ndarray, shape (n, 82, 2)
            Their confirmed landmarks (n >= 1).
        config : AnnotateConfig

        Raises
        ------
        LandmarkError
            Shapes of the wrong size, NaN, or a count that differs from the images'.
        TrainingError
            No frames, or frames of different sizes.
        """
        frames = [_Frame(_check_image(im, "each image"), config.n_pyramid_levels) for im in images]
        return cls._from_frames(frames, shapes, config)

    @classmethod
    def _from_frames(cls, frames: Sequence[_Frame], shapes: np.ndarray, config: AnnotateConfig
                     ) -> LandmarkTracker:
        shapes = np.asarray(shapes, dtype=np.float64)
        if len(frames) == 0:
            raise TrainingError("the tracker needs at least one frame with confirmed landmarks")
        if shapes.ndim != 3 or shapes.shape[1:] != (N_POINTS, 2):
            raise LandmarkError(f"shapes must be (n, {N_POINTS}, 2), got an array of shape {shapes.shape}")
        if len(shapes) != len(frames):
            raise LandmarkError(f"{len(frames)} images but {len(shapes)} shapes; give one shape per image")
        if not np.isfinite(shapes).all():
            raise LandmarkError("a training shape has NaN or infinite coordinates")
        sizes = {f.grey.shape for f in frames}
        if len(sizes) > 1:
            raise TrainingError(f"the training frames differ in size ({sorted(sizes)}); use frames of one video")
        h, w = frames[0].grey.shape
        pyramids = [f.pyramid for f in frames]
        c = config
        pdm = PointDistributionModel.fit(shapes, variance_kept=c.shape_variance_kept, scaling=True)
        asm = ActiveShapeModel.build(pyramids, shapes, pdm=pdm, half_length=c.profile_half_length,
                                     n_levels=c.profile_levels if c.profile_search != "off" else 1,
                                     regularisation=c.profile_regularisation)
        face = None
        if c.appearance_refinement:
            face = AppearanceFitter.build(pyramids, shapes, pdm=pdm, margin=c.face_margin,
                                          resolutions=c.face_resolutions, variance_kept=c.texture_variance_kept,
                                          max_texture_modes=c.max_texture_modes)
        mouth = None
        if c.mouth_refinement:
            mouth = AppearanceFitter.build(pyramids, shapes, points=default_mouth_points(), margin=c.mouth_margin,
                                           resolutions=c.mouth_resolutions, variance_kept=c.texture_variance_kept,
                                           shape_variance_kept=c.shape_variance_kept,
                                           max_texture_modes=c.max_texture_modes)
        return cls(config, asm, face, mouth, len(frames), (int(w), int(h)))

    # -- fitting -----------------------------------------------------------------------
    def fit(self, image: np.ndarray, init: np.ndarray, *, fixed: np.ndarray | None = None,
            previous: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Landmarks ``(82, 2)`` of ``image`` starting from ``init`` (82, 2).

        Parameters
        ----------
        image : ndarray, shape (H, W, 3) uint8 BGR
        init : ndarray, shape (82, 2)
            Start shape (e.g. the previous frame's result, or a placed template).
        fixed : ndarray, shape (82,) bool, optional
            Points the user placed: they stay exactly where ``init`` has them, and the
            other points are fitted consistently with them.
        previous : (ndarray, ndarray), optional
            ``(previous_image, previous_shape)`` for frame-to-frame tracking: the motion
            is predicted by optical flow and the previous texture joins the objective.

        Returns
        -------
        ndarray, shape (82, 2)
        """
        return self.fit_result(image, init, fixed=fixed, previous=previous).points

    def fit_result(self, image: np.ndarray, init: np.ndarray, *, fixed: np.ndarray | None = None,
                   previous: tuple[np.ndarray, np.ndarray] | None = None) -> FitResult:
        """As :meth:`fit`, with the fit quality."""
        frame = _Frame(_check_image(image, "image"), self.config.n_pyramid_levels)
        prev = None
        if previous is not None:
            prev = (_Frame(_check_image(previous[0], "previous image"), self.config.n_pyramid_levels),
                    _check_shape(previous[1], "previous shape"))
        return self._fit(frame, _check_shape(init, "init"), self._fixed(fixed), prev)

    def quality(self, image: np.ndarray, shape: np.ndarray) -> float:
        """Fit quality of ``shape`` (82, 2) on ``image`` (see :class:`FitResult`)."""
        frame = _Frame(_check_image(image, "image"), self.config.n_pyramid_levels)
        return self._quality(frame, _check_shape(shape, "shape"))

    @staticmethod
    def _fixed(fixed) -> np.ndarray | None:
        if fixed is None:
            return None
        fx = np.asarray(fixed, dtype=bool)
        if fx.shape != (N_POINTS,):
            raise LandmarkError(f"fixed must be one flag per point ({N_POINTS},), got shape {fx.shape}")
        return fx if fx.any() else None

    def _quality(self, frame: _Frame, shape: np.ndarray) -> float:
        if self.face is None and self.mouth is None:  # the Active Shape Model alone
            return self.asm.profiles.cost(frame.pyramid[0], shape)
        q = 0.0
        for model in (self.face, self.mouth):
            if model is not None:
                q += model.texture_residual(frame.pyramid, shape)
        return q

    def _predict_motion(self, frame: _Frame, prev: tuple[_Frame, np.ndarray], init: np.ndarray) -> np.ndarray:
        """``init`` moved by the similarity that best explains the optical flow of the previous shape."""
        c = self.config
        p0 = prev[1].astype(np.float32)
        p1, status, _ = cv2.calcOpticalFlowPyrLK(
            prev[0].grey, frame.grey, (p0 - 0.5).reshape(-1, 1, 2), None,
            winSize=(c.flow_window, c.flow_window), maxLevel=c.flow_levels,
            criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 0.03))
        if p1 is None:
            return init
        ok = status.ravel() == 1
        if ok.sum() < 6:
            return init
        src, dst = p0[ok].astype(np.float64), p1.reshape(-1, 2)[ok].astype(np.float64) + 0.5
        # Robust similarity: least squares, then again without the worst third of the points.
        t = SimilarityTransform.from_estimate(src, dst)
        err = np.linalg.norm(t(src) - dst, axis=1)
        keep = err <= np.quantile(err, 0.67)
        if keep.sum() >= 6:
            t = SimilarityTransform.from_estimate(src[keep], dst[keep])
        return t(init)

    def _fit(self, frame: _Frame, init: np.ndarray, fixed: np.ndarray | None,
             prev: tuple[_Frame, np.ndarray] | None, refine: bool = False) -> FitResult:
        """One frame; ``refine``: ``init`` is already an estimate of this frame (a later round)."""
        c = self.config
        x = init.copy()
        if prev is not None and c.optical_flow:
            x = self._predict_motion(frame, prev, x)
            if fixed is not None:
                x[fixed] = init[fixed]
        pyr = frame.pyramid
        profiles = c.profile_search == "on" or (c.profile_search == "auto" and prev is None and not refine)
        if profiles or self.face is None:
            searched = self.asm.search(pyr, x, fixed=fixed, search_length=c.profile_search_length,
                                       n_iter=c.profile_iterations, n_std=c.n_std)
            # The appearance fit starts from whichever of the two its texture model prefers.
            if self.face is None or (self.face.texture_residual(pyr, searched)
                                     <= self.face.texture_residual(pyr, x)):
                x = searched
        for model in (self.face, self.mouth):
            if model is None:
                continue
            templates, beta = None, 0.0
            if prev is not None and c.template_weight > 0 and c.algorithm == "forward":
                templates = [model.sample_texture(prev[0].pyramid, prev[1], li) for li in range(model.n_levels)]
                beta = c.template_weight
            x = model.fit(pyr, x, fixed=fixed, n_iter=c.max_iterations, n_std=c.n_std, tol=c.tolerance,
                          algorithm=c.algorithm, templates=templates, template_weight=beta)
        if fixed is not None:
            x[fixed] = init[fixed]
        return FitResult(x, self._quality(frame, x))


@contextlib.contextmanager
def _opencv_single_thread() -> Iterator[None]:
    """OpenCV's own worker threads off for the duration (restored after).

    Every OpenCV call of a fit works on a few thousand pixels, where waking OpenCV's
    thread pool costs more than it saves: on the 2-core test machine a bootstrap ran
    about 1.5 times faster single-threaded (BLAS threads are the caller's business,
    see ``threadpoolctl``).
    """
    before = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(before)


# ----------------------------------------------------------------------------- video access

class _FrameReader:
    """Grey frames of a video by index: sequential decoding, a small cache, reopening to seek back."""

    def __init__(self, video: Path, levels: int, cache: int = 8):
        self.video = video
        self.levels = levels
        self.cache: OrderedDict[int, _Frame] = OrderedDict()
        self.cache_size = cache
        self._it: Iterator[np.ndarray] | None = None
        self._next = 0

    def get(self, index: int) -> _Frame:
        if index in self.cache:
            self.cache.move_to_end(index)
            return self.cache[index]
        if self._it is None or index < self._next or index - self._next > 64:
            self.close()
            self._it = iter_frames(self.video, index)
            self._next = index
        while self._next < index:
            next(self._it)
            self._next += 1
        frame = _Frame(next(self._it), self.levels)
        self._next += 1
        self.cache[index] = frame
        while len(self.cache) > self.cache_size:
            self.cache.popitem(last=False)
        return frame

    def close(self) -> None:
        if self._it is not None:
            self._it.close()
            self._it = None


def _frames_backwards(video: Path, start: int, stop: int, levels: int,
                      block: int = 200) -> Iterator[tuple[int, _Frame]]:
    """``(index, frame)`` for frames ``stop - 1`` down to ``start``, decoded in forward blocks."""
    hi = stop
    while hi > start:
        lo = max(start, hi - block)
        frames = [_Frame(img, levels) for img in iter_frames(video, lo, hi)]
        for k in range(len(frames) - 1, -1, -1):
            yield lo + k, frames[k]
        hi = lo


class _FrameStore:
    """Grey frames of a video, each decoded once and kept while they fit in ``budget`` bytes."""

    def __init__(self, video: Path, levels: int, budget: int):
        self.video = video
        self.levels = levels
        self.budget = budget
        self.used = 0
        self.grey: dict[int, np.ndarray] = {}
        self.reader = _FrameReader(video, levels, cache=2)

    def _keep(self, index: int, frame: _Frame) -> None:
        if index not in self.grey and self.used + frame.grey.nbytes <= self.budget:
            self.grey[index] = frame.grey
            self.used += frame.grey.nbytes

    def get(self, index: int) -> _Frame:
        g = self.grey.get(index)
        if g is not None:
            return _Frame(g, self.levels)
        frame = self.reader.get(index)
        self._keep(index, frame)
        return frame

    def backwards(self, start: int, stop: int) -> Iterator[tuple[int, _Frame]]:
        """``(index, frame)`` from ``stop - 1`` down to ``start``."""
        if all(i in self.grey for i in range(start, stop)):
            for i in range(stop - 1, start - 1, -1):
                yield i, _Frame(self.grey[i], self.levels)
            return
        for i, frame in _frames_backwards(self.video, start, stop, self.levels):
            self._keep(i, frame)
            yield i, frame

    def close(self) -> None:
        self.reader.close()


def _check_sequence(video: Path, landmarks: LandmarkSequence):
    info = probe_video(video)
    if landmarks.n_frames != info.n_frames:
        raise LandmarkError(
            f"the landmark file has {landmarks.n_frames} frames but {Path(video).name} has {info.n_frames}; "
            "use a landmark file made for this video (one entry per frame, \"points\": null where unlabelled)")
    if landmarks.image_size is not None and tuple(landmarks.image_size) != tuple(info.size):
        raise LandmarkError(
            f"the landmark file is for {landmarks.image_size[0]}x{landmarks.image_size[1]} frames but "
            f"{Path(video).name} is {info.size[0]}x{info.size[1]}; use the landmark file made for this video")
    landmarks.validate_for_video(info.n_frames, info.size)
    return info


def _confirmed(landmarks: LandmarkSequence) -> np.ndarray:
    states = np.array(landmarks.states)
    return np.flatnonzero((states == "confirmed") & landmarks.present)


def _no_confirmed_message(what: str) -> str:
    return (f"{what} has no confirmed frames: confirm at least one frame (in the landmark JSON, a frame with "
            "points and no \"state\", or \"state\": \"confirmed\") so that the models have something to learn from")


def _read_frames(source: Path | _FrameStore, indices: Sequence[int], levels: int) -> list[_Frame]:
    """Frames ``indices`` (any order) in one forward pass (of a video, or from a frame store)."""
    want = sorted({int(i) for i in indices})
    got: dict[int, _Frame] = {}
    if isinstance(source, _FrameStore):
        for i in want:
            got[i] = source.get(i)
    elif want:
        reader = _FrameReader(source, levels, cache=1)
        try:
            for i in want:
                got[i] = reader.get(i)
        finally:
            reader.close()
    return [got[int(i)] for i in indices]


def _build_tracker(source: Path | _FrameStore, points: np.ndarray, indices: Sequence[int],
                   config: AnnotateConfig) -> LandmarkTracker:
    frames = _read_frames(source, indices, config.n_pyramid_levels)
    return LandmarkTracker._from_frames(frames, points[np.asarray(indices, dtype=np.int64)], config)


def _with_points(seq: LandmarkSequence, points: np.ndarray, states: Sequence[str], note: str, info=None
                 ) -> LandmarkSequence:
    prov = seq.provenance + ("; " if seq.provenance else "") + note
    size, fps, name = seq.image_size, seq.fps, seq.video
    if info is not None:
        size = size or tuple(info.size)
        fps = fps or info.fps
    return LandmarkSequence(points, tuple(states), size, fps, name, prov, dict(seq.extra))


# ----------------------------------------------------------------------------- labelling

def label_frames(video: Path, landmarks: LandmarkSequence, frames: Sequence[int], *,
                 config: AnnotateConfig = AnnotateConfig(), fixed: dict[int, np.ndarray] | None = None,
                 tracker: LandmarkTracker | None = None) -> Work[LandmarkSequence]:
    """Label ``frames`` of ``video`` in order (a generator; returns the new sequence).

    Builds a tracker from the confirmed frames of ``landmarks`` (unless one is given),
    then fits each frame of ``frames`` in the order given, each search starting from the
    nearest frame that already has landmarks: when that neighbour is at most
    ``max_previous_gap`` frames away (the previous frame when walking forwards) the
    frame is tracked from it (its shape, motion and texture); otherwise a frame that has
    points of its own (a placed template, an earlier fit) starts from them, and one
    without from the nearest labelled frame's shape. Labelled frames get the state
    ``"automatic"``; confirmed frames in ``frames`` are skipped and never changed.

    Parameters
    ----------
    video : path
        The video (or image folder) the landmarks belong to.
    landmarks : LandmarkSequence
    frames : sequence of int
        Frames to label, in order.
    config : AnnotateConfig
    fixed : dict of int to ndarray (82,) bool, optional
        Per frame, the points the user placed: they keep that frame's current positions
        (the frame must have points).
    tracker : LandmarkTracker, optional
        Models to use (default: built here from the confirmed frames).

    Yields
    ------
    Progress
        ``"annotate"`` stage, one step per frame (and one for building the models).

    Returns
    -------
    LandmarkSequence

    Raises
    ------
    LandmarkError
        Landmarks for another video, no confirmed frames (and no tracker), a frame
        outside the video, or a frame with nothing to start from.
    """
    with _opencv_single_thread():
        return (yield from _label_frames(Path(video), landmarks, frames, config, fixed, tracker))


def _label_frames(video: Path, landmarks: LandmarkSequence, frames: Sequence[int], config: AnnotateConfig,
                  fixed: dict[int, np.ndarray] | None, tracker: LandmarkTracker | None) -> Work[LandmarkSequence]:
    video = Path(video)
    info = _check_sequence(video, landmarks)
    order = [int(f) for f in frames]
    n = landmarks.n_frames
    bad = [f for f in order if not 0 <= f < n]
    if bad:
        raise LandmarkError(f"frame {bad[0]} is outside the video, which has frames 0-{n - 1}")
    fixed = {} if fixed is None else {int(k): np.asarray(v, dtype=bool) for k, v in fixed.items()}
    for k, v in fixed.items():
        if v.shape != (N_POINTS,):
            raise LandmarkError(f"fixed points of frame {k} must be {N_POINTS} flags, got shape {v.shape}")
    fixed = {k: v for k, v in fixed.items() if v.any()}
    present = landmarks.present
    for k in fixed:
        if not present[k]:
            raise LandmarkError(f"frame {k} has fixed points but no landmarks to hold them at")
    states = list(landmarks.states)
    todo = [f for f in order if states[f] != "confirmed"]
    total = len(todo) + (1 if tracker is None else 0)
    stage = "annotate"
    if tracker is None:
        conf = _confirmed(landmarks)
        if len(conf) == 0:
            raise LandmarkError(_no_confirmed_message("the landmarks"))
        yield Progress(stage, 0, total, f"building models from {len(conf)} confirmed frames")
        tracker = _build_tracker(video, landmarks.points, conf, config)
        done = 1
    else:
        done = 0
    points = landmarks.points.copy()
    have = landmarks.present.copy()
    levels = tracker.config.n_pyramid_levels
    reader = _FrameReader(video, levels)
    try:
        yield Progress(stage, done, total, f"{len(todo)} frames to label")
        gap = tracker.config.max_previous_gap
        for f in todo:
            labelled = np.flatnonzero(have)
            labelled = labelled[labelled != f]
            fx = fixed.get(f)
            prev = None
            nb = None
            if len(labelled):
                nb = int(labelled[np.argmin(np.abs(labelled - f) * 2 + (labelled > f))])  # ties: the earlier
            if nb is not None and abs(nb - f) <= gap:
                init = points[nb].copy()  # tracking from the neighbour
                prev = (reader.get(nb), points[nb].copy())
            elif have[f]:
                init = points[f].copy()  # the frame's own points (a placed template, an earlier fit)
            elif nb is not None:
                init = points[nb].copy()
            else:
                raise LandmarkError(f"frame {f} has no landmarks and no labelled frame to start from; "
                                    "place the template on a frame first")
            if fx is not None:
                init[fx] = points[f][fx]
            result = tracker._fit(reader.get(f), init, fx, prev)
            points[f] = result.points
            have[f] = True
            states[f] = "automatic"
            done += 1
            yield Progress(stage, done, total, f"frame {f}")
    finally:
        reader.close()
    return _with_points(landmarks, points, states, "automatic frames by hierface label_frames (ASM/AAM)", info)


def _segments(n: int, confirmed: np.ndarray) -> list[tuple[int | None, int | None, int, int]]:
    """``(left seed, right seed, first, last)`` of each run of frames to label."""
    out = []
    c = [int(v) for v in confirmed]
    if c[0] > 0:
        out.append((None, c[0], 0, c[0] - 1))
    for a, b in itertools.pairwise(c):
        if b - a > 1:
            out.append((a, b, a + 1, b - 1))
    if c[-1] < n - 1:
        out.append((c[-1], None, c[-1] + 1, n - 1))
    return out


def bootstrap(video: Path, seed: LandmarkSequence, *, rounds: int = 2, config: AnnotateConfig = AnnotateConfig()
              ) -> Work[LandmarkSequence]:
    """The paper's bootstrapping for batch work (``hierface annotate``); a generator.

    Round 1 builds the tracker from the confirmed frames and labels every other frame:
    each gap between two confirmed frames is tracked forwards from the earlier and
    (``config.both_directions``) backwards from the later, and the two tracks are
    blended with weights proportional to the distance from the other end; frames
    before the first or after the last confirmed frame are tracked from it. Each later
    round rebuilds the tracker from the confirmed frames plus the automatic frames of
    best fit quality (``config.keep_fraction`` of them, at most
    ``config.max_training_frames``, spread over the video) and fits every automatic
    frame again, starting from its estimate of the round before.

    Parameters
    ----------
    video : path
    seed : LandmarkSequence
        Confirmed frames (other frames empty, or automatic: those are relabelled).
    rounds : int
        Labelling passes, >= 1.
    config : AnnotateConfig

    Yields
    ------
    Progress
        Stages ``"round r/R"``.

    Returns
    -------
    LandmarkSequence
        Every frame labelled; the confirmed frames exactly as they were.

    Raises
    ------
    LandmarkError
        Landmarks for another video, or no confirmed frames.
    """
    with _opencv_single_thread():
        return (yield from _bootstrap(Path(video), seed, rounds, config))


def _bootstrap(video: Path, seed: LandmarkSequence, rounds: int, config: AnnotateConfig) -> Work[LandmarkSequence]:
    video = Path(video)
    if int(rounds) < 1:
        raise ValueError("rounds must be at least 1")
    rounds = int(rounds)
    info = _check_sequence(video, seed)
    conf = _confirmed(seed)
    if len(conf) == 0:
        raise LandmarkError(_no_confirmed_message("the seed landmarks"))
    n = seed.n_frames
    is_conf = np.zeros(n, bool)
    is_conf[conf] = True
    todo = np.flatnonzero(~is_conf)
    points = seed.points.copy()
    states = list(seed.states)
    levels = config.n_pyramid_levels
    segs = _segments(n, conf)
    store = _FrameStore(video, levels, int(config.frame_cache_mb) << 20)
    try:
        return (yield from _bootstrap_rounds(store, seed, rounds, config, conf, todo, points, states, segs, info))
    finally:
        store.close()


def _bootstrap_rounds(store: _FrameStore, seed: LandmarkSequence, rounds: int, config: AnnotateConfig,
                      conf: np.ndarray, todo: np.ndarray, points: np.ndarray, states: list[str], segs, info
                      ) -> Work[LandmarkSequence]:
    n = seed.n_frames
    quality = np.full(n, np.inf)

    # Round 1: tracking from the confirmed frames.
    stage = f"round 1/{rounds}"
    n_fits = sum((last - first + 1) * (2 if (a is not None and b is not None and config.both_directions) else 1)
                 for a, b, first, last in segs)
    yield Progress(stage, 0, n_fits + 1, f"building models from {len(conf)} confirmed frames")
    tracker = _build_tracker(store, points, conf, config)
    done = 1
    yield Progress(stage, done, n_fits + 1)
    for a, b, first, last in segs:
        forward: dict[int, FitResult] = {}
        if a is not None:
            x = points[a].copy()
            prev = (store.get(a), points[a].copy())
            for f in range(first, last + 1):
                frame = store.get(f)
                res = tracker._fit(frame, x, None, prev)
                forward[f] = res
                x, prev = res.points, (frame, res.points)
                done += 1
                yield Progress(stage, done, n_fits + 1, f"frame {f}")
        backward: dict[int, FitResult] = {}
        if b is not None and (a is None or config.both_directions):
            x = points[b].copy()
            prev = None
            for f, frame in store.backwards(first, b + 1):
                if f == b:
                    prev = (frame, x)
                    continue
                res = tracker._fit(frame, x, None, prev)
                backward[f] = res
                x, prev = res.points, (frame, res.points)
                done += 1
                yield Progress(stage, done, n_fits + 1, f"frame {f}")
        for f in range(first, last + 1):
            if f in forward and f in backward:
                w = (f - a) / (b - a)
                points[f] = (1 - w) * forward[f].points + w * backward[f].points
                quality[f] = tracker._quality(store.get(f), points[f])
            else:
                res = forward.get(f) or backward[f]
                points[f], quality[f] = res.points, res.quality
            states[f] = "automatic"

    # Later rounds: rebuild from the confirmed and the best automatic frames, fit again.
    for r in range(2, rounds + 1):
        stage = f"round {r}/{rounds}"
        total = len(todo) + 1
        yield Progress(stage, 0, total, "rebuilding the models")
        train = _training_frames(conf, todo, quality[todo], config)
        tracker = _build_tracker(store, points, train, config)
        yield Progress(stage, 1, total, f"models from {len(train)} frames")
        for k, f in enumerate(todo):
            res = tracker._fit(store.get(int(f)), points[f].copy(), None, None, refine=True)
            points[f], quality[f] = res.points, res.quality
            yield Progress(stage, k + 2, total, f"frame {f}")
    note = (f"automatic frames by hierface annotate: bootstrapped ASM/AAM from {len(conf)} confirmed frames, "
            f"{rounds} round{'s' if rounds > 1 else ''}")
    return _with_points(seed, points, states, note, info)


def _training_frames(confirmed: np.ndarray, automatic: np.ndarray, quality: np.ndarray, config: AnnotateConfig
                     ) -> np.ndarray:
    """The confirmed frames plus the best-fitting automatic frames, spread over the video."""
    if len(automatic) == 0:
        return confirmed
    k = max(1, round(config.keep_fraction * len(automatic)))
    best = np.sort(automatic[np.argsort(quality, kind="stable")[:k]])
    if len(best) > config.max_training_frames:
        best = best[np.round(np.linspace(0, len(best) - 1, config.max_training_frames)).astype(np.int64)]
    return np.concatenate([confirmed, best])
