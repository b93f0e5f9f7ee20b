"""Ground-truth appearance parameters of an annotated video, projected onto a trained model.

The paper's Figs 9 and 10 draw synthesized texture-PCA parameter trajectories against the
ground truth: the parameters of the real frames. For a video and its 82-point landmarks
that is, per frame with landmarks and per node of the model's hierarchy, the appearance
parameter ``c`` (eq 3) training would have computed for the frame:

* the node's points, rigidly aligned (rotation and translation, section 4.1) onto the
  node's Procrustes mean, the one training aligned every shape to (read back from the
  node's shape-free frame, where training placed it);
* the node's mesh in the image (its points and margin ring), the piecewise-affine sample
  of the luminance Y into the node's shape-free frame and its photometric normalisation,
  with training's own functions (:func:`~hierface_core.speech_appearance.train.sample_luminance`,
  :func:`~hierface_core.appearance.combined.normalise_textures`);
* ``c = AppearanceModel.params(aligned shape, normalised texture)``.

Projecting a model's own training video and landmarks therefore gives back the model's
``train_params`` (to float32 rounding). For another video the parameters are those of the
model's linear spaces: the model is in pixels (no scale is removed), so a face of another
size is also a face of another shape.

The video is decoded once, one frame at a time: memory grows with the number of frames only
through the small per-frame arrays (landmarks and parameters), never with the image or
texture size.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hierface_core.appearance.combined import normalise_textures
from hierface_core.appearance.placement import with_ring
from hierface_core.appearance.procrustes import RigidTransform
from hierface_core.checks import is_whole_number
from hierface_core.errors import ConfigError, LandmarkError
from hierface_core.evaluation.metrics import iod, opening
from hierface_core.files.landmarks import LandmarkSequence
from hierface_core.progress import Progress, Work
from hierface_core.speech_appearance.model import HierfaceModel, NodeModel
from hierface_core.speech_appearance.train import iter_landmarked_frames, open_annotated_video, sample_luminance

__all__ = ["GroundTruth", "ground_truth", "alignment_mean"]

#: Frames between two progress reports.
REPORT_EVERY = 10


@dataclass(frozen=True, eq=False)
class GroundTruth:
    """The real frames of an annotated video in a model's appearance spaces.

    Attributes
    ----------
    frames : ndarray, shape (T,) int64
        Video frame indices that had landmarks (inside the range asked for), ascending; row
        ``t`` of every other array is frame ``frames[t]``.
    params : dict of str to ndarray, shape (T, n_c) float64
        Per node (the model's hierarchy order), the appearance parameters ``c`` (eq 3).
    texture_params : dict of str to ndarray, shape (T, n_g) float64
        Per node, the texture PCA parameters ``b_g`` of those ``c``
        (:meth:`AppearanceModel.texture_params`): what the paper's Figs 9-10 plot.
    shapes : ndarray, shape (T, 82, 2) float64
        The landmarks, in video pixels.
    opening : ndarray, shape (T,)
        Inner-lip opening in pixels (points 76-80), as :func:`hierface_core.evaluation.metrics.opening`
        gives it (the quantity r_open correlates); divide by :attr:`iod` for the opening over IOD.
    iod : ndarray, shape (T,)
        Inter-ocular distance of each frame in pixels (:func:`hierface_core.evaluation.metrics.iod`).
    skipped : ndarray, shape (n_skipped,) int64
        Frames of the range without landmarks (``null`` in the file), left out of every array above.
    span : (int, int)
        The frame range looked at, ``(start, end)`` with ``end`` exclusive.
    """

    frames: np.ndarray
    params: dict[str, np.ndarray]
    texture_params: dict[str, np.ndarray]
    shapes: np.ndarray
    opening: np.ndarray
    iod: np.ndarray
    skipped: np.ndarray
    span: tuple[int, int]

    @property
    def n_frames(self) -> int:
        return int(len(self.frames))

    @property
    def n_skipped(self) -> int:
        return int(len(self.skipped))

    def rows(self, frames) -> np.ndarray:
        """Row of each of ``frames`` (video frame numbers), -1 for a frame without ground truth."""
        frames = np.asarray(frames, dtype=np.int64)
        if len(self.frames) == 0:
            return np.full(frames.shape, -1, dtype=np.int64)
        pos = np.minimum(np.searchsorted(self.frames, frames), len(self.frames) - 1)
        return np.where(self.frames[pos] == frames, pos, -1)


def alignment_mean(node: NodeModel) -> np.ndarray:
    """The Procrustes mean ``(n_points, 2)`` training aligned this node's shapes to (centred at the origin).

    Training builds the node's shape-free frame from that mean (its landmark rows first,
    scaled by the node's texture scale and shifted), so it is read back from there, to
    rounding. (The shape PCA's mean is the average of the aligned shapes, which differs from
    it by the last Procrustes iteration's change.)
    """
    n = len(node.spec.points)
    mean = np.asarray(node.appearance.frame.shape[:n], dtype=np.float64) / node.spec.texture_scale
    return mean - mean.mean(axis=0)


def _check_frames(frames) -> tuple[int, int] | None:
    if frames is None:
        return None
    if not (isinstance(frames, (tuple, list)) and len(frames) == 2 and all(is_whole_number(v) for v in frames)):
        raise ConfigError(f"frames must be a (start, end) pair of whole frame numbers, got {frames!r}")
    return int(frames[0]), int(frames[1])


def ground_truth(model: HierfaceModel, video: Path, landmarks: Path | LandmarkSequence, *,
                 frames: tuple[int, int] | None = None) -> Work[GroundTruth]:
    """Project the annotated frames of ``video`` onto ``model``: each node's ``c`` as training computes it.

    Parameters
    ----------
    model : HierfaceModel
    video : path-like
        A video (or image folder) at the model's frame rate.
    landmarks : path-like or LandmarkSequence
        Its 82-point landmarks (a landmark JSON or a folder of ``.pts`` files), one entry per video frame.
    frames : (start, end), optional
        Only frames ``start`` to ``end - 1`` (default: the whole video). The rows are those of
        the whole video's ground truth for the same frames.

    Returns
    -------
    GroundTruth
        The ``return`` value of the generator (drive it with :func:`hierface_core.progress.run`);
        it yields :class:`~hierface_core.progress.Progress` of the stages ``read`` and ``truth``.

    Raises
    ------
    LandmarkError
        The landmarks do not fit the video (another frame count, points outside the image), or
        no frame of the range has landmarks.
    VideoError
        The video does not decode, ends early, or does not run at the model's frame rate.
    ConfigError
        ``frames`` is not a range inside the video.
    InputFileError
        A file is missing.
    """
    video = Path(video)
    landmarks = landmarks if isinstance(landmarks, LandmarkSequence) else Path(landmarks)
    span = _check_frames(frames)
    yield Progress("read", 0, 1, "probing the video and reading the landmarks")
    _, seq, start, end = open_annotated_video(video, landmarks, span, model.fps, range_error=ConfigError)
    present = seq.present
    in_range = np.arange(start, end)
    idx = in_range[present[start:end]].astype(np.int64)
    skipped = in_range[~present[start:end]].astype(np.int64)
    if len(idx) == 0:
        raise LandmarkError(f"no frame of {video.name} in {start}:{end} has landmarks "
                            f"({len(skipped)} frames without points): annotate the video first")
    shapes = np.array(seq.points[idx], dtype=np.float64)
    n = len(idx)
    yield Progress("read", 1, 1, f"{n} frames, {len(skipped)} without landmarks skipped")

    nodes = list(model.nodes.items())
    aligned, meshes, params = {}, {}, {}
    for name, node in nodes:
        pts = node.spec.points
        mean = alignment_mean(node)
        aligned[name] = np.stack([RigidTransform.from_estimate(s, mean)(s) for s in shapes[:, pts]])
        meshes[name] = with_ring(shapes[:, pts], node.outline, node.spec.margin)
        params[name] = np.empty((n, node.appearance.n_params), dtype=np.float64)

    done = 0
    yield Progress("truth", 0, n)
    for i, image in iter_landmarked_frames(video, idx):
        for name, node in nodes:
            y = sample_luminance(node.appearance.frame, image, meshes[name][i], model.interpolation)
            g, _, _ = normalise_textures(y[None], overwrite=True)
            params[name][i] = node.appearance.params(aligned[name][i], g[0])
        done += 1
        if done % REPORT_EVERY == 0 or done == n:
            yield Progress("truth", done, n)

    texture_params = {name: np.asarray(node.appearance.texture_params(params[name]), dtype=np.float64)
                      for name, node in nodes}
    return GroundTruth(frames=idx, params=params, texture_params=texture_params, shapes=shapes,
                       opening=opening(shapes), iod=iod(shapes), skipped=skipped, span=(start, end))
