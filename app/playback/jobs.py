"""The Playback tab's long work, as core generators for the worker pool (no Qt here).

- :func:`clip_job`: decode a sound (or a video's sound track), synthesize and render it
  (:func:`hierface_core.synthesis.clip.synthesize_clip`), and, when it comes from an annotated video,
  the person's own trajectories beside it (:class:`ClipTruth`);
- :func:`export_job`: the video (H.264 + AAC), parameters (CSV) and landmarks (JSON), written
  exactly as ``hierface synth -o NAME.mp4 --params-out NAME.params.csv --landmarks-out
  NAME.landmarks.json`` writes them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hierface_core.errors import HierfaceError
from hierface_core.evaluation import metrics
from hierface_core.files.outputs import check_outputs
from hierface_core.progress import Progress, Work
from hierface_core.synthesis.animate import SynthOptions, render_video
from hierface_core.synthesis.clip import SynthesizedClip, normalised_opening, synthesize_clip

#: Largest memory the rendered frames of one clip may take before playback renders it smaller.
FRAME_BUDGET_BYTES = 1 << 30
#: Smallest preview side playback shrinks to.
MIN_PREVIEW_SIDE = 256
#: Ground-truth texture modes further than this (median, in s.d.) are another face than the model's: not drawn.
TRUTH_FAR_SD = 4.0


@dataclass(frozen=True)
class ClipTruth:
    """The person's own trajectories for a clip whose sound comes from an annotated video.

    Attributes
    ----------
    frames : ndarray, shape (F,) int
        Frames with landmarks (within the clip).
    opening : ndarray, shape (F,)
        The person's inner-lip opening / inter-ocular distance.
    texture_params : ndarray, shape (F, n_g) or None
        The mouth node's texture PCA parameters of the video's frames (Figs 9, 10), when computed.
    r_open : float or None
        Pearson correlation of synthesized and real opening over ``frames``.
    landmarks : Path
    same_face : bool or None
        Whether the video shows the model's own speaker: its shapes fit the model's
        (:func:`hierface_core.evaluation.speaker_check.check_speaker`) and its mouth's texture modes lie within
        :data:`TRUTH_FAR_SD` of the model's (None: not measured). ``r_open`` against another face's mouth is
        a figure of another speaker (``hierface evaluate --other-speaker``), not the model's own.
    """

    frames: np.ndarray
    opening: np.ndarray
    texture_params: np.ndarray | None
    r_open: float | None
    landmarks: Path
    same_face: bool | None = None


def truth_text(truth: ClipTruth | None) -> str:
    """The line under a clip's name on its lip-sync against the landmarks beside it ("" without them)."""
    if truth is None or truth.r_open is None:
        return ""
    if truth.same_face is False:
        return (f"\n{truth.landmarks.name} is another face than the model's: r_open {truth.r_open:.2f} against "
                "that face's mouth (another speaker's figure)")
    whose = "the person's" if truth.same_face else "the landmarks'"      # None: not measured
    return f"\nr_open {truth.r_open:.2f} against {whose} mouth"


def landmarks_beside(source: Path) -> Path | None:
    """``NAME.landmarks.json`` beside the file ``NAME.EXT``, when it exists."""
    p = source.with_name(source.stem + ".landmarks.json")
    return p if p.is_file() else None


def preview_size(model, clip_seconds: float, budget: int = FRAME_BUDGET_BYTES) -> int | None:
    """The output size playback renders at: the training video's (None), or smaller when the frames of a long
    clip would not fit in ``budget`` bytes."""
    W, H = model.image_size
    n = max(1.0, clip_seconds * float(model.fps))
    if n * W * H * 3 <= budget:
        return None
    side = int(max(W, H) * np.sqrt(budget / (n * W * H * 3)))
    return max(MIN_PREVIEW_SIDE, side - side % 2)


def clip_job(model, source: Path, options: SynthOptions = SynthOptions(), *, landmarks: Path | None = None,
             truth_params: bool = True) -> Work[tuple[SynthesizedClip, ClipTruth | None]]:
    """Generator: synthesize ``source`` for playback; ``return (clip, truth)`` (truth None without landmarks)."""
    import dataclasses

    from hierface_core.files.audio import load_audio

    source = Path(source)
    yield Progress("decoding", 0, 1, source.name)
    audio = load_audio(source)
    if options.size is None:
        options = dataclasses.replace(options, size=preview_size(model, audio.duration))
    clip = yield from synthesize_clip(model, audio, options, source=source)
    lm = landmarks if landmarks is not None else landmarks_beside(source)
    if lm is None:
        return clip, None
    truth = yield from clip_truth(model, clip, source, lm, with_params=truth_params)
    return clip, truth


def clip_truth(model, clip: SynthesizedClip, video: Path, landmarks: Path, *, with_params: bool = True
               ) -> Work[ClipTruth | None]:
    """The person's opening (and mouth texture parameters) of ``video``'s annotated frames, against ``clip``.

    A landmarks file that does not fit the video gives None (the clip still plays); its error is not
    the user's concern here.
    """
    from hierface_core.evaluation.speaker_check import check_speaker
    from hierface_core.files.pts import read_landmarks

    yield Progress("ground truth", 0, 1, landmarks.name)
    try:
        seq = read_landmarks(landmarks)
    except HierfaceError:
        return None
    pts = seq.points[: clip.n_frames]
    have = np.flatnonzero(np.isfinite(pts).all(axis=(1, 2)))
    if len(have) < 3:
        return None
    opening = normalised_opening(pts[have])
    r = metrics.r_open(clip.shapes[have], pts[have])
    tex, same_face = None, None
    if with_params:
        try:
            from hierface_core.evaluation.truth import ground_truth

            gt = yield from ground_truth(model, video, seq, frames=(0, min(clip.n_frames, seq.n_frames)))
            node = model.mouth
            keep = np.isin(gt.frames, have)
            frames, tex = np.asarray(gt.frames)[keep], np.asarray(gt.texture_params[node])[keep]
            sd = model.nodes[node].appearance.texture_pca.std[: tex.shape[1]]
            if len(tex):
                same_face = bool(np.median(np.abs(tex[:, :3]) / sd[:3]) <= TRUTH_FAR_SD)
            if same_face is False:
                tex = None   # another person's face lies far outside this model: its modes say nothing
            elif len(frames) != len(have):
                have, opening = frames, normalised_opening(pts[frames])
        except (HierfaceError, ImportError):
            tex = None
    check = check_speaker(model, pts[have])
    if check is not None:
        same_face = check.same_face and same_face is not False
    yield Progress("ground truth", 1, 1)
    return ClipTruth(have, opening, tex, None if np.isnan(r) else float(r), landmarks, same_face)


@dataclass(frozen=True)
class ExportPaths:
    """Where an export writes: the video and its side files (``NAME.params.csv``, ``NAME.landmarks.json``)."""

    video: Path
    params: Path
    landmarks: Path

    @classmethod
    def beside(cls, video: Path) -> "ExportPaths":
        video = Path(video)
        if video.suffix.lower() != ".mp4":
            video = video.with_name(video.name + ".mp4")
        return cls(video, video.with_name(video.stem + ".params.csv"), video.with_name(video.stem + ".landmarks.json"))


def check_export(paths: ExportPaths, model_folder: Path | None, source: Path) -> None:
    """Refuse outputs that are inputs or hold files hierface did not write (OutputError), before any work."""
    check_outputs({"video": (paths.video, "video"), "parameters": (paths.params, "params"),
                   "landmarks": (paths.landmarks, "landmarks")},
                  {"model": model_folder, "sound": source})


def export_job(model, source: Path, paths: ExportPaths, options: SynthOptions = SynthOptions()) -> Work[dict]:
    """Generator: write the video, parameters and landmarks of ``source``'s synthesis (the CLI's own path)."""
    return (yield from render_video(model, Path(source), paths.video, options=options, landmarks_out=paths.landmarks,
                                    params_out=paths.params, source_name=Path(source).name))
