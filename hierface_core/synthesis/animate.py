"""From new speech to a video of the trained speaker (the whole of ``hierface synth``).

Audio in, H.264 mp4 out with the audio muxed in, one frame per 40 ms of audio. Frames
are rendered and encoded in batches, so memory does not grow with the length of the
audio beyond its samples and the small per-frame parameter arrays.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import itertools
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from hierface_core.checks import MAX_FPS, MIN_FPS, is_whole_number
from hierface_core.errors import AudioError, ConfigError, ModelFileError
from hierface_core.files.audio import Audio
from hierface_core.files.landmarks import LandmarkSequence, write_landmarks_json
from hierface_core.files.store import atomic_write_text
from hierface_core.files.video import X264_PRESETS, VideoWriter, iter_frames
from hierface_core.progress import Progress, Work
from hierface_core.settings import check_fields, setting
from hierface_core.speech.mfcc import frame_log_energy, n_frames_for
from hierface_core.speech.normalisation import normalise
from hierface_core.speech.stream import MfccStream
from hierface_core.speech_appearance.config import OVERRIDES
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.synthesis.predict import SynthesisResult, map_speaker, synthesize
from hierface_core.synthesis.render import FrameRenderer

BATCH = 25
#: Largest output side in pixels.
MAX_OUTPUT_SIDE = 4096
#: What surrounds the synthesized face (:attr:`SynthOptions.background`).
BACKGROUNDS = ("still", "loop")
SILENCE_RMS = 1e-4


class SilenceWarning(UserWarning):
    """The input audio is silent: the output is a still, closed-mouth face."""


@dataclass(frozen=True)
class SynthOptions:
    """Options of ``hierface synth``.

    Attributes
    ----------
    size : int or None
        Output's larger side in pixels (default: the training video's size).
    frames : (start, end) or None
        Only these output frames (end exclusive).
    background : str
        "still" (training frame nearest the mean shape) or "loop" (the training video
        forwards and backwards).
    smoothing, projection, choice, method : overrides of the model's synthesis settings
    speaker_norm, temporal : overrides of the model's speaker mapping and temporal model
    silence : bool or None
        False: ignore the model's silence model (no rest on the closed mouth); None: the model's.
    fps : float or None
        Output frames a second; None: the model's (:meth:`SynthesisResult.retimed` from the model's).
    crf, preset : H.264 encoder settings
    """

    size: int | None = setting(None, flag="--size", label="Output size", kind="whole", low=16, high=MAX_OUTPUT_SIDE,
                               unit="pixels", stage="Synthesis",
                               help="output's larger side in pixels (default: the training video's)")
    frames: tuple[int, int] | None = None
    background: str = setting("still", flag="--background", label="Background", kind="choice",
                              choices=BACKGROUNDS, stage="Synthesis",
                              help="what surrounds the face: still = the training frame nearest the mean shape, "
                              "loop = the training video forwards and backwards (needs --background-frames at "
                              "training)")
    smoothing: int | None = None
    projection: str | None = None
    choice: str | None = None
    method: str | None = None
    speaker_norm: str | None = None
    silence: bool | None = None
    temporal: str | None = None
    fps: float | None = setting(None, flag="--fps", label="Frame rate", kind="number", low=MIN_FPS, high=MAX_FPS,
                                unit="frames/s", stage="Synthesis",
                                help="output frames a second (default: the model's, its training video's); the "
                                "face is synthesized at the model's rate and its parameters resampled in time")
    crf: int = setting(20, flag="--crf", label="Video quality", kind="whole", low=0, high=51, stage="Synthesis",
                       help="libx264 quality, 0 (lossless) to 51 (worst)")
    preset: str = setting("veryfast", flag="--preset", label="Encoder preset", kind="choice", choices=X264_PRESETS,
                          stage="Synthesis", help="libx264 speed preset, ultrafast..veryslow")

    def __post_init__(self) -> None:
        """Every value range-checked before any work (ConfigError naming the option): the overrides of the
        model's settings through the training settings' own checks (:data:`OVERRIDES`)."""
        check_fields(self)
        if self.frames is not None:
            f = self.frames
            if not (isinstance(f, tuple) and len(f) == 2 and all(is_whole_number(v) for v in f)
                    and 0 <= f[0] < f[1]):
                raise ConfigError(f"--frames must be START:END with 0 <= START < END, got {f!r}")
        for name, s in OVERRIDES.items():
            if getattr(self, name) is not None:
                object.__setattr__(self, name, s.check(getattr(self, name)))

    @property
    def overrides(self) -> dict:
        """The model's settings these options override, by field name (``{"choice": "soft"}``)."""
        return {name: getattr(self, name) for name in OVERRIDES if getattr(self, name) is not None}


def output_size(model: HierfaceModel, size: int | None) -> tuple[int, int]:
    """(width, height), even, with the larger side ``size``."""
    W, H = model.image_size
    if not size:
        return W + W % 2, H + H % 2
    f = size / max(W, H)
    return (max(2, int(round(W * f / 2)) * 2), max(2, int(round(H * f / 2)) * 2))


def closed_mouth_params(model: HierfaceModel) -> dict:
    """Node parameters of the training frame with the most closed inner lips."""
    from hierface_core.files.landmarks import mouth_opening
    from hierface_core.synthesis.parent_approximation import merged_shapes

    params = {name: node.train_params for name, node in model.nodes.items()}
    shapes = merged_shapes(model, params)
    i = int(np.argmin(mouth_opening(shapes)))
    return {name: node.train_params[i] for name, node in model.nodes.items()}


def synthesize_audio(model: HierfaceModel, audio: Audio, options: SynthOptions = SynthOptions()
                     ) -> SynthesisResult:
    """Node parameters of every output frame of ``audio`` (silence gives a still, closed face)."""
    rms = float(np.sqrt(np.mean(np.square(audio.samples, dtype=np.float64)))) if audio.samples.size else 0.0
    feats = model.mfcc.features(audio)
    energy = frame_log_energy(audio.samples, audio.rate, model.mfcc, n_frames=len(feats))
    return synthesize_features(model, feats, rms, options, energy=energy)


def stream_features(model: HierfaceModel, path: Path) -> tuple[np.ndarray, float, np.ndarray, tuple[int, int]]:
    """MFCCs ``(T, n_mfcc)``, RMS, frame log energies ``(T,)`` and ``(n_samples, rate)`` of a file's audio,
    decoded block by block (bounded memory) and framed once for both (:meth:`MfccStream.push_frames
    <hierface_core.speech.stream.MfccStream.push_frames>`)."""
    from hierface_core.files.audio import AudioStream

    parts, sq = [], 0.0
    with AudioStream(path) as stream:
        analysis = MfccStream(stream.rate, model.mfcc)
        for block in stream.blocks():
            sq += float(np.dot(block, block))
            parts.append(analysis.push_frames(block))
        stream.check_length()
        parts.append(analysis.flush_frames())
        n = stream.n_samples
    feats, energy = np.concatenate([p.features for p in parts]), np.concatenate([p.energy for p in parts])
    return feats, float(np.sqrt(sq / n)), energy, (n, stream.rate)


def _fit_length(x: np.ndarray, n: int, floor: float) -> np.ndarray:
    """``x`` ``(m,)`` cut or padded with its last value (or the log energy of silence, ``floor``) to ``n``
    frames."""
    if len(x) >= n:
        return x[:n]
    return np.concatenate([x, np.full(n - len(x), x[-1] if len(x) else 0.5 * np.log(floor))])


def synthesize_features(model: HierfaceModel, feats: np.ndarray, rms: float,
                        options: SynthOptions = SynthOptions(), energy: np.ndarray | None = None) -> SynthesisResult:
    """Node parameters from raw MFCCs ``(T, n_mfcc)`` (mapped onto the training speaker if ``speaker_norm`` says
    so, then normalised as the model was trained). With the frames' log energies ``energy`` ``(T,)`` and a model
    with a silence model (unless ``options.silence`` is False), silent frames rest on the closed mouth."""
    feats, mapping = map_speaker(model, feats, options.speaker_norm)
    feats = normalise(feats, model.speaker_norm)
    if rms < SILENCE_RMS:
        warnings.warn("the input audio is silent: the video shows a still face with the mouth closed",
                      SilenceWarning, stacklevel=2)
        closed = closed_mouth_params(model)
        T = len(feats)
        params = {k: np.tile(v, (T, 1)) for k, v in closed.items()}
        clusters = {k: np.full(T, -1) for k in closed}
        return SynthesisResult(params, params, clusters, np.zeros((T, model.speech_pca.n_components)), mapping)
    if options.silence and model.silence is None:
        raise ConfigError("this model has no silence model: train it with --silence (or leave --silence out)")
    rest = None
    if model.silence is not None and options.silence is not False and energy is not None:
        rest = model.silence.weights(_fit_length(np.asarray(energy, np.float64), len(feats), model.mfcc.energy_floor))
    res = synthesize(model, feats, smoothing=options.smoothing, projection=options.projection,
                     method=options.method, choice=options.choice, rest=rest, temporal=options.temporal)
    return dataclasses.replace(res, mapping=mapping)


#: Gaussian smoothing (s.d. in frames) of the background video's poses and landmarks along time, for
#: ``--background loop``: the background is warped to fit the face (the renderer's ``fit_background``), so
#: the landmarks' frame-to-frame noise (about 0.5 pixel on the cnn2 clip) would move its neck and collar.
LOOP_SMOOTHING = 1.5


def _loop_background(model: HierfaceModel) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray | None]]:
    """Training frames forwards then backwards, forever, with their root poses and their own landmarks
    (training-video pixels; None in a model without them), which the renderer fits the face to. Poses and
    landmarks are smoothed along the video (:data:`LOOP_SMOOTHING`; mirrored at its ends, where the loop
    turns)."""
    from scipy.ndimage import gaussian_filter1d

    if model.background_video is None:
        raise ModelFileError("this model holds no background video; use --background still")
    # one frame per training pose at most: a background.mp4 longer than the poses (replaced by hand) is cut
    frames = list(itertools.islice(iter_frames(model.background_video), len(model.train_poses)))
    n = len(frames)
    if n == 0:
        raise ModelFileError(f"{model.background_video} holds no frames; use --background still")
    poses = np.asarray(model.train_poses[:n], dtype=np.float64)
    shapes = np.asarray(model.train_shapes[:n], dtype=np.float64) if model.train_shapes is not None else None
    if n > 1:
        poses = gaussian_filter1d(poses, LOOP_SMOOTHING, axis=0, mode="mirror")
        if shapes is not None:
            shapes = gaussian_filter1d(shapes, LOOP_SMOOTHING, axis=0, mode="mirror")
    order = list(range(n)) + list(range(n - 2, 0, -1))
    while True:
        for i in order:
            yield frames[i], poses[i], (shapes[i] if shapes is not None else None)


def render_video(model: HierfaceModel, audio: Audio | Path, out: Path, *, options: SynthOptions = SynthOptions(),
                 landmarks_out: Path | None = None, params_out: Path | None = None,
                 source_name: str | None = None) -> Work[dict]:
    """Synthesize, render and write ``out`` (and the optional side files); yields progress.

    ``audio`` is decoded samples, or a file path: then the audio is decoded block by block
    and ffmpeg muxes it straight from the file, so memory does not grow with its length
    (beyond a few hundred bytes of parameters per frame).
    """
    yield Progress("synthesis", 0, 1)
    if isinstance(audio, Audio):
        result = synthesize_audio(model, audio, options)
        length = (audio.samples.shape[0], audio.rate)
    else:
        feats, rms, energy, length = stream_features(model, Path(audio))
        result = synthesize_features(model, feats, rms, options, energy=energy)
    fps = options.fps or model.fps
    result = result.retimed(model.fps, fps, n_frames_for(*length, fps))
    T = result.n_frames
    start, end = options.frames if options.frames else (0, T)
    start, end = max(0, start), min(T, end)
    if end <= start:
        raise AudioError(f"--frames {start}:{end} selects no frames of the {T} the audio gives")
    yield Progress("synthesis", 1, 1, f"{T} frames")
    size = output_size(model, options.size)
    bg = _loop_background(model) if options.background == "loop" else None
    renderer = FrameRenderer(model, output_size=size, background_frames=bg)
    if isinstance(audio, Audio):
        a0, a1 = int(round(start / fps * audio.rate)), int(round(end / fps * audio.rate))
        sound = {"audio": (audio.samples[a0:a1], audio.rate)}
    else:
        sound = {"audio_file": (Path(audio), start / fps, (end - start) / fps)}
    shapes = np.empty((end - start, 82, 2)) if landmarks_out is not None else None
    with VideoWriter(out, fps=fps, size=size, crf=options.crf, preset=options.preset, **sound) as writer:
        for b0 in range(start, end, BATCH):
            b1 = min(end, b0 + BATCH)
            batch = renderer.render({k: v[b0:b1] for k, v in result.params.items()})
            for frame in batch.frames:
                writer.write(frame)
            if shapes is not None:
                shapes[b0 - start:b1 - start] = batch.shapes
            yield Progress("render", b1 - start, end - start)
    if landmarks_out is not None:
        seq = LandmarkSequence(shapes, ("automatic",) * len(shapes), image_size=size, fps=fps,
                               video=Path(out).name,
                               provenance=f"synthesized by hierface from {source_name or 'audio'}")
        write_landmarks_json(landmarks_out, seq, output_of="synth")
    if params_out is not None:
        atomic_write_text(params_out, params_csv(model, result, start, end, fps))
    return {"frames": end - start, "size": size, "duration_s": (end - start) / fps}


def params_csv(model: HierfaceModel, result: SynthesisResult, start: int, end: int, fps: float | None = None) -> str:
    """Per frame (at ``fps``, default the model's): time, chosen cluster of each node, and each node's appearance
    parameters."""
    fps = fps or model.fps
    buf = io.StringIO()
    w = csv.writer(buf)
    names = list(model.nodes)
    header = ["frame", "time_s"] + [f"{n}_cluster" for n in names]
    for n in names:
        header += [f"{n}_c{j}" for j in range(result.params[n].shape[1])]
    w.writerow(header)
    for t in range(start, end):
        row = [t, f"{t / fps:.3f}"] + [int(result.clusters[n][t]) for n in names]
        for n in names:
            row += [f"{v:.6g}" for v in result.params[n][t]]
        w.writerow(row)
    return buf.getvalue()


