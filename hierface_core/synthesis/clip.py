"""A synthesized utterance ready to be played: its sound, its parameters, and any frame on demand.

Playback needs random access (seek, loop) and the picture of frame ``t`` must be the one
``hierface synth`` writes for frame ``t``. The parameters come from the same call the CLI makes
(:func:`~hierface_core.synthesis.animate.synthesize_audio`: the per-frame pipeline with the centred
window); the frames are rendered in order by the same :class:`FrameRenderer`, whose colour-source
choice and photometric smoothing carry state from frame to frame. So the clip renders frames in
order into a store as it is synthesized, and the player reads them back by index.

Timing convention (METRICS.md, A/V drift): frame ``i`` shows the audio from ``i / fps`` to
``(i + 1) / fps`` seconds, so the frame of clip time ``t`` is ``floor(t * fps)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hierface_core.files.audio import Audio, load_audio
from hierface_core.files.landmarks import interocular_distance, mouth_opening
from hierface_core.progress import Progress, Work
from hierface_core.speech.mfcc import n_frames_for
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.synthesis.animate import BATCH, SynthOptions, output_size, synthesize_audio
from hierface_core.synthesis.parent_approximation import merged_shapes
from hierface_core.synthesis.predict import SynthesisResult
from hierface_core.synthesis.render import FrameRenderer


def frame_at(t_s: float, fps: float, n_frames: int) -> int:
    """The frame whose audio is at clip time ``t_s`` seconds: ``floor(t_s * fps)`` within ``0 .. n_frames - 1``."""
    if n_frames <= 0:
        return 0
    return int(min(max(math.floor(t_s * fps + 1e-9), 0), n_frames - 1))


def normalised_opening(shapes: np.ndarray) -> np.ndarray:
    """Inner-lip opening divided by the inter-ocular distance, per frame: ``(T, 82, 2)`` -> ``(T,)``."""
    shapes = np.asarray(shapes, dtype=np.float64)
    return mouth_opening(shapes) / np.maximum(interocular_distance(shapes), 1e-9)


@dataclass(frozen=True)
class SynthesizedClip:
    """One utterance synthesized for playback.

    Attributes
    ----------
    audio : Audio
        The sound as decoded (mono float32, the file's own rate).
    result : SynthesisResult
        Per-frame parameters and clusters of every node (``T`` frames).
    shapes : ndarray, shape (T, 82, 2)
        Synthesized landmarks in output pixels (as ``hierface synth --landmarks-out`` writes them).
    opening : ndarray, shape (T,)
        Synthesized inner-lip opening / inter-ocular distance.
    fps : float
    size : (width, height)
        Output frame size.
    mouth : str
        The model's mouth node (:attr:`~hierface_core.speech_appearance.model.HierfaceModel.mouth`).
    source : Path or None
        The file the sound came from.
    options : SynthOptions
        The options it was synthesized with (export uses the same).
    frames : list of ndarray (H, W, 3) uint8 BGR
        The rendered frames, in order (filled as rendering proceeds; see :attr:`n_rendered`).
    """

    audio: Audio
    result: SynthesisResult
    shapes: np.ndarray
    opening: np.ndarray
    fps: float
    size: tuple[int, int]
    mouth: str
    source: Path | None = None
    options: SynthOptions = SynthOptions()
    frames: list = field(default_factory=list, repr=False, compare=False)

    @property
    def n_frames(self) -> int:
        return self.result.n_frames

    @property
    def n_rendered(self) -> int:
        return len(self.frames)

    @property
    def duration_s(self) -> float:
        return self.audio.duration

    def frame_at(self, t_s: float) -> int:
        """Frame index of clip time ``t_s`` (:func:`frame_at`)."""
        return frame_at(t_s, self.fps, self.n_frames)

    def frame(self, index: int) -> np.ndarray | None:
        """Rendered frame ``index`` ``(H, W, 3)`` uint8 BGR, or None while it is not rendered yet."""
        return self.frames[index] if 0 <= index < len(self.frames) else None

    def frame_bytes(self) -> int:
        w, h = self.size
        return self.n_frames * w * h * 3


def synthesize_clip(model: HierfaceModel, audio: Audio | str | Path, options: SynthOptions = SynthOptions(),
                    *, render: bool = True, source: Path | None = None) -> Work[SynthesizedClip]:
    """Decode, synthesize and render an utterance for playback; yields progress.

    Parameters
    ----------
    model : HierfaceModel
    audio : Audio or path
        A sound or video file (its first audio track), or decoded audio.
    options : SynthOptions
        Size, smoothing and cluster options, as ``hierface synth`` takes them (``frames`` is ignored:
        playback holds the whole utterance; the background is the still frame, so any frame can be
        shown after a seek).
    render : bool
        Render every frame (False: parameters and shapes only).
    source : Path, optional
        The file decoded ``audio`` came from (recorded in the clip).

    The returned clip's :attr:`~SynthesizedClip.frames` equal, frame for frame, the video
    ``hierface synth`` writes with the same options (before encoding).
    """
    if not isinstance(audio, Audio):
        source = Path(audio)
        yield Progress("decoding", 0, 1, source.name)
        audio = load_audio(source)
    yield Progress("synthesis", 0, 1)
    fps = float(options.fps or model.fps)
    result = synthesize_audio(model, audio, options).retimed(
        model.fps, fps, n_frames_for(audio.samples.shape[0], audio.rate, fps))
    size = output_size(model, options.size)
    W, H = model.image_size
    shapes = merged_shapes(model, result.params) * np.array([size[0] / W, size[1] / H])
    clip = SynthesizedClip(audio, result, shapes, normalised_opening(shapes), fps, size, model.mouth, source,
                           options)
    T = result.n_frames
    yield Progress("synthesis", 1, 1, f"{T} frames")
    if render:
        renderer = FrameRenderer(model, output_size=size)
        for b0 in range(0, T, BATCH):
            b1 = min(T, b0 + BATCH)
            batch = renderer.render({k: v[b0:b1] for k, v in result.params.items()})
            clip.frames.extend(batch.frames)
            yield Progress("render", b1, T)
    return clip
