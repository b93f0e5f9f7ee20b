"""Training: from a landmarked video to a :class:`~hierface_core.speech_appearance.model.HierfaceModel`.

A sequence of named stages, each yielding :class:`~hierface_core.progress.Progress`:

1. ``read``: probe the video, read and check the landmarks, decode the audio, compute
   MFCCs per video frame (12, or 13 with c0; 40 ms Hamming windows centred on each frame, at the video's
   own frame rate).
2. ``align``: per node, Procrustes with translation and rotation only (section 4.1).
3. ``textures``: one pass over the video; per node, the shape-free luminance (piecewise-
   affine warp to the node's mean shape); for the root also I and Q at half resolution.
4. ``appearance``: per node, photometric normalisation and the appearance model (eqs 1-3).
5. ``speech``: speech PCA (eqs 4-5).
6. ``clusters``: per node, k-means with k and start chosen by held-out error, and the
   per-cluster joint PCAs (eqs 6-7).

Frames are held as uint8 and only as long as their textures are sampled; memory is
dominated by the root's texture matrix (n_frames x n_pixels float32).
"""

from __future__ import annotations

import dataclasses
import platform
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from hierface_core import __version__
from hierface_core.appearance.colour import bgr_to_yiq
from hierface_core.appearance.combined import AppearanceModel, normalise_textures
from hierface_core.appearance.detail import FADE_PIXELS as DETAIL_FADE
from hierface_core.appearance.detail import MARGIN_PIXELS as DETAIL_MARGIN
from hierface_core.appearance.detail import detail_region
from hierface_core.appearance.placement import outline_indices, place_child, with_ring
from hierface_core.appearance.procrustes import align_shapes
from hierface_core.appearance.warp import INTERPOLATIONS, ReferenceFrame, triangulate
from hierface_core.checks import check_fps
from hierface_core.errors import HierfaceError, LandmarkError, TrainingError, VideoError
from hierface_core.files.audio import load_audio
from hierface_core.files.landmarks import GROUPS, LandmarkSequence, mouth_opening
from hierface_core.files.pts import read_landmarks
from hierface_core.files.store import file_sha256
from hierface_core.files.video import VideoInfo, iter_frames, probe_video
from hierface_core.progress import Progress, Work
from hierface_core.speech.context import segments_from_index
from hierface_core.speech.distance import self_distance
from hierface_core.speech.mfcc import MfccConfig, frame_log_energy, wideband_analysis
from hierface_core.speech.normalisation import normalise
from hierface_core.speech.silence import fit_silence
from hierface_core.speech.speech_pca import fit_speech_pca
from hierface_core.speech_appearance.clusters import iter_fit_clustered_model
from hierface_core.speech_appearance.config import TrainConfig, appearance_settings
from hierface_core.speech_appearance.kernel import fit_kernel_models
from hierface_core.speech_appearance.model import HierfaceModel, NodeModel

MIN_FRAMES_WARNING = 400
#: Below this share of landmarked frames in the range, training is refused unless asked for (``--partial``).
MIN_COVERAGE = 0.5


@dataclass(frozen=True)
class TrainingInput:
    """What to train on.

    Attributes
    ----------
    video : Path
    landmarks : LandmarkSequence or Path
    frames : (start, end) or None
        A range of the video (end exclusive).
    partial : bool
        Train even when landmarks cover less than :data:`MIN_COVERAGE` of the range (the
        file and the video disagree, or the annotation is unfinished): the user asked for it.
    """

    video: Path
    landmarks: LandmarkSequence | Path
    frames: tuple[int, int] | None = None
    partial: bool = False


@dataclass(frozen=True)
class Corpus:
    """The frame-aligned data of one speaker, before modelling.

    Attributes
    ----------
    frame_indices : ndarray, shape (n,)
        Video frames used (with landmarks, inside the range).
    shapes : ndarray, shape (n, 82, 2)
    features : ndarray, shape (n, n_mfcc)
        MFCCs of those frames, speaker-normalised as the config asks.
    mfcc : ndarray, shape (n, n_mfcc)
        The same MFCCs before speaker normalisation.
    energy : ndarray, shape (n,)
        Log RMS of each frame's 40 ms of sound (:func:`~hierface_core.speech.mfcc.frame_log_energy`).
    wideband : ndarray, shape (n, 12)
        The same frames' MFCCs over the recording's whole band (:func:`~hierface_core.speech.mfcc.wideband_analysis`,
        ``wideband_config``): what the evaluation's baselines are fitted on.
    image_size : (width, height)
    fps : float
    n_skipped : int
        Frames in the range without landmarks.
    """

    frame_indices: np.ndarray
    shapes: np.ndarray
    features: np.ndarray
    image_size: tuple[int, int]
    fps: float
    n_skipped: int
    video: Path
    mfcc: np.ndarray | None = None
    energy: np.ndarray | None = None
    wideband: np.ndarray | None = None
    wideband_config: MfccConfig | None = None


def open_annotated_video(video: Path, landmarks: LandmarkSequence | Path, frames: tuple[int, int] | None,
                         fps: float | None = None, range_error: type[HierfaceError] = TrainingError
                         ) -> tuple[VideoInfo, LandmarkSequence, int, int]:
    """Probe ``video``, read ``landmarks`` and check that they belong together.

    Returns the video's facts, the landmarks and the frame range ``(start, end)`` (end
    exclusive; the whole video when ``frames`` is None).

    Raises
    ------
    VideoError
        The video does not run at ``fps`` frames/s (when given; else at a rate hierface reads,
        :data:`~hierface_core.checks.MIN_FPS`..:data:`~hierface_core.checks.MAX_FPS`), or does not decode.
    LandmarkError
        The landmarks do not fit the video (frame count, points outside the image).
    TrainingError (or ``range_error``)
        ``frames`` is outside the video.
    """
    info = probe_video(video)
    if fps is None:
        check_fps(f"the frame rate of {video}", info.fps, error=VideoError)
    elif abs(info.fps - fps) > 0.05:
        raise VideoError(
            f"{video} runs at {info.fps:.3f} frames/s and the model at {fps:g}; give a clip at the model's rate, "
            f"e.g. ffmpeg -i IN -r {fps:g} OUT.mp4")
    seq = landmarks if isinstance(landmarks, LandmarkSequence) else read_landmarks(landmarks)
    seq.validate_for_video(info.n_frames, info.size)
    start, end = frames if frames is not None else (0, info.n_frames)
    if not (0 <= start < end <= info.n_frames):
        raise range_error(f"--frames {start}:{end} is outside the video's 0:{info.n_frames}")
    return info, seq, start, end


def corpus_mfcc(config: TrainConfig, fps: float) -> MfccConfig:
    """The speech analysis of a training video at ``fps`` frames/s: ``config``'s, one feature vector per video
    frame (the analysis' hop follows the video's frame rate)."""
    return dataclasses.replace(config.mfcc, fps=float(fps))


def read_corpus(inp: TrainingInput, config: TrainConfig) -> Work[Corpus]:
    """Stage ``read``: video facts, landmarks, audio features."""
    yield Progress("read", 0, 3, "probing the video")
    info, seq, start, end = open_annotated_video(inp.video, inp.landmarks, inp.frames)
    yield Progress("read", 1, 3, "decoding the audio")
    audio = load_audio(inp.video)
    analysis = corpus_mfcc(config, info.fps)
    feats_all = analysis.features(audio, n_frames=info.n_frames)
    energy_all = frame_log_energy(audio.samples, audio.rate, analysis, n_frames=info.n_frames)
    wide = wideband_analysis(audio.rate, info.fps)
    wide_all = wide.features(audio, n_frames=info.n_frames)
    yield Progress("read", 2, 3, "checking the landmarks")
    present = seq.present.copy()
    present[:start] = False
    present[end:] = False
    idx = np.flatnonzero(present)
    n_skipped = int((end - start) - len(idx))
    if not inp.partial and len(idx) < MIN_COVERAGE * (end - start):
        covered = f"frames {int(idx[0])}-{int(idx[-1])}" if len(idx) else "no frame"
        raise LandmarkError(
            f"the landmarks cover only {len(idx)} of the {end - start} frames of {inp.video.name} in {start}:{end} "
            f"({covered}): the landmark file and the video disagree, or the annotation is unfinished. "
            "To train on a stretch on purpose give --frames START:END; to train on the labelled frames alone "
            "give --partial")
    if len(idx) < 10:
        raise LandmarkError(f"only {len(idx)} frames of {inp.video} in {start}:{end} have landmarks; "
                            "at least 10 are needed (the paper used about 700)")
    raw = feats_all[idx]
    feats = normalise(raw, config.speaker_norm)
    yield Progress("read", 3, 3, f"{len(idx)} frames, {n_skipped} without landmarks skipped")
    return Corpus(idx, seq.points[idx], feats.astype(np.float64), info.size, info.fps, n_skipped, Path(inp.video),
                  raw.astype(np.float32), energy_all[idx], wide_all[idx].astype(np.float32), wide)


@dataclass
class _NodeData:
    spec: object
    points: np.ndarray
    aligned: np.ndarray
    mean: np.ndarray
    outline: np.ndarray
    frame: ReferenceFrame
    image_shapes: np.ndarray  # (n, n_mesh, 2) including ring
    poses: np.ndarray  # (n, 3) rotation, tx, ty
    textures: np.ndarray | None = None


def _prepare_nodes(corpus: Corpus, config: TrainConfig) -> Work[dict[str, _NodeData]]:
    nodes = {}
    specs = config.hierarchy.nodes
    for j, spec in enumerate(specs):
        yield Progress("align", j, len(specs), spec.name)
        pts = spec.points
        gpa = align_shapes(corpus.shapes[:, pts])
        outline = outline_indices(gpa.mean_shape) if spec.margin > 0 else np.zeros(0, np.int64)
        mean_mesh = with_ring(gpa.mean_shape[None], outline, spec.margin)[0]
        tri = triangulate(mean_mesh, contours=lip_contours(pts))
        frame = ReferenceFrame.build(mean_mesh, tri, scale=spec.texture_scale)
        image_shapes = with_ring(corpus.shapes[:, pts], outline, spec.margin)
        nodes[spec.name] = _NodeData(spec, pts, gpa.aligned, gpa.mean_shape, outline, frame, image_shapes,
                                     gpa.poses)
    yield Progress("align", len(specs), len(specs))
    return nodes


def lip_contours(points: np.ndarray) -> tuple[tuple[int, ...], ...]:
    """The inner lips' closed contour as node-local indices of ``points`` (template indices, sorted), if the node
    has all of them: the triangulation keeps it as edges (:func:`~hierface_core.appearance.warp.triangulate`)."""
    local = {int(t): i for i, t in enumerate(np.asarray(points).tolist())}
    inner = GROUPS["lip_inner"].indices.tolist()
    return (tuple(local[t] for t in inner),) if all(t in local for t in inner) else ()


def _sample_textures(corpus: Corpus, nodes: dict[str, _NodeData], chroma_frame: ReferenceFrame,
                     root_name: str, background_index: int, interpolation: str = "linear"
                     ) -> Work[tuple[np.ndarray, np.ndarray]]:
    n = len(corpus.frame_indices)
    for nd in nodes.values():
        nd.textures = np.empty((n, nd.frame.n_pixels), dtype=np.float32)
    chroma = np.empty((n, chroma_frame.n_pixels, 2), dtype=np.int8)
    root = nodes[root_name]
    background = None
    done = 0
    for i, image in iter_landmarked_frames(corpus.video, corpus.frame_indices):
        for nd in nodes.values():
            nd.textures[i] = sample_luminance(nd.frame, image, nd.image_shapes[i], interpolation)
        iq = bgr_to_yiq(chroma_frame.sample(image, root.image_shapes[i], INTERPOLATIONS[interpolation]))[:, 1:]
        chroma[i] = np.clip(np.round(iq), -128, 127).astype(np.int8)
        if i == background_index:
            background = image.copy()
        done += 1
        if done % 10 == 0 or done == n:
            yield Progress("textures", done, n)
    return chroma, background


def sample_luminance(frame: ReferenceFrame, image: np.ndarray, image_shape: np.ndarray,
                     interpolation: str = "linear") -> np.ndarray:
    """A node's shape-free luminance Y ``(n_pixels,)`` float32 in one BGR frame, as training samples it.

    ``image_shape`` is the node's mesh in the image: its landmarks and margin ring
    (:func:`~hierface_core.files.hierarchy.with_ring`). Not yet photometrically normalised.
    """
    return bgr_to_yiq(frame.sample(image, image_shape, INTERPOLATIONS[interpolation]))[:, 0]


def iter_landmarked_frames(video: Path, frame_indices: np.ndarray) -> Iterator[tuple[int, np.ndarray]]:
    """``(row, image)`` for each of ``frame_indices`` (ascending video frame numbers), in one decoding pass.

    ``row`` is the position in ``frame_indices``; one frame is decoded at a time.

    Raises
    ------
    VideoError
        The video ends before the last of ``frame_indices`` (or a frame fails to decode).
    """
    n = len(frame_indices)
    wanted = {int(f): i for i, f in enumerate(frame_indices)}
    start, stop = int(frame_indices[0]), int(frame_indices[-1]) + 1
    done = 0
    for f, image in enumerate(iter_frames(video, start, stop), start=start):
        i = wanted.get(f)
        if i is None:
            continue
        done += 1
        yield i, image
    if done != n:
        raise VideoError(f"{video} ended after {done} of the {n} landmarked frames; the file may be truncated")


@dataclass(frozen=True, eq=False)
class AppearanceStage:
    """What training builds before the speech-appearance clusters (sections 4.1 and 4.3, eqs 1-5).

    Attributes
    ----------
    inp : TrainingInput
    settings : TrainConfig
        :func:`appearance_settings` of the configuration it was built with.
    corpus : Corpus
    nodes : dict of str to _NodeData
        Per node: aligned shapes, mean, frame, poses (textures already released).
    chroma_frame, chroma, background, background_index
    appearance : dict of str to AppearanceModel
    c_params : dict of str to ndarray, shape (n, n_c)
    photometric : dict of str to (scale (n,), offset (n,))
    speech_pca : PCAModel
    speech : ndarray, shape (n, n_s)
        The training frames' speech parameters (eq 5).
    details : dict of str to (pixels (m,), weights (m,), grey (n, m) float32)
        Per child of the root, its detail region in the root's frame
        (:func:`~hierface_core.appearance.detail.detail_region`) and the training frames' root luminance
        over it in grey levels: what :func:`with_detail` needs.
    timings : dict of str to float
    warnings : list of str
    """

    inp: TrainingInput
    settings: "TrainConfig"
    corpus: Corpus
    nodes: dict
    chroma_frame: ReferenceFrame
    chroma: np.ndarray
    background: np.ndarray
    background_index: int
    appearance: dict
    c_params: dict
    photometric: dict
    speech_pca: object
    speech: np.ndarray
    timings: dict
    warnings: tuple
    details: dict = dataclasses.field(default_factory=dict)


def train_appearance(inp: TrainingInput, config: TrainConfig = TrainConfig()) -> Work[AppearanceStage]:
    """The stages up to the speech model: read, align, textures, appearance, speech."""
    t0 = time.perf_counter()
    timings = {}
    corpus = yield from read_corpus(inp, config)
    timings["read"] = time.perf_counter() - t0
    n = len(corpus.frame_indices)
    warnings = []
    if n < MIN_FRAMES_WARNING:
        warnings.append(f"only {n} training frames: the paper found fewer than about 400 gives an unstable "
                        "model, sensitive to k and the starting centres")

    t = time.perf_counter()
    nodes = yield from _prepare_nodes(corpus, config)
    root_name = config.hierarchy.root.name
    root = nodes[root_name]
    chroma_frame = ReferenceFrame.build(root.frame.shape / root.spec.texture_scale, root.frame.triangles,
                                        scale=config.chroma_scale * root.spec.texture_scale)
    background_index = int(np.argmin(((root.aligned - root.mean) ** 2).sum((1, 2))))
    timings["align"] = time.perf_counter() - t

    t = time.perf_counter()
    chroma, background = yield from _sample_textures(corpus, nodes, chroma_frame, root_name, background_index,
                                                     config.interpolation)
    timings["textures"] = time.perf_counter() - t

    t = time.perf_counter()
    appearance = {}
    c_params = {}
    photometric = {}
    details = {}
    for j, (name, nd) in enumerate(nodes.items()):
        yield Progress("appearance", j, len(nodes), name)
        g, scale, offset = normalise_textures(nd.textures, overwrite=True)
        nd.textures = None
        model, c = AppearanceModel.fit(nd.aligned, g, nd.frame, variance_kept=config.variance_kept,
                                       overwrite=True)
        if nd.spec.parent is None:  # the root: the detail layer of each of its children, in its frame
            for spec in config.hierarchy.children(name):
                ch = nodes[spec.name]
                paste = place_child(nd.spec, spec, nd.frame, nd.mean, ch.frame, ch.mean, ch.outline).paste_pixels
                ts = nd.spec.texture_scale
                pixels, weights = detail_region(nd.frame, paste, margin=DETAIL_MARGIN * ts, fade=DETAIL_FADE * ts)
                grey = (g[:, pixels] + model.texture_pca.mean[pixels].astype(np.float32)) * scale[:, None] \
                    + offset[:, None]
                details[spec.name] = (pixels, weights, grey.astype(np.float32))
        del g
        appearance[name], c_params[name], photometric[name] = model, c, (scale, offset)
    yield Progress("appearance", len(nodes), len(nodes))
    timings["appearance"] = time.perf_counter() - t

    t = time.perf_counter()
    yield Progress("speech", 0, 1)
    speech_pca = fit_speech_pca(corpus.features, variance_kept=config.speech_variance_kept)
    s = speech_pca.project(corpus.features)
    if not np.isfinite(s).all() or speech_pca.total_variance <= 1e-9:
        raise TrainingError("the training audio has no usable speech (silent or constant); "
                            "train on a video with the speaker's voice")
    yield Progress("speech", 1, 1, f"{speech_pca.n_components} speech modes")
    timings["speech"] = time.perf_counter() - t
    return AppearanceStage(inp, appearance_settings(config), corpus, nodes, chroma_frame, chroma, background,
                           background_index, appearance, c_params, photometric, speech_pca, s, timings,
                           tuple(warnings), details)


def train_clusters(stage: AppearanceStage, config: TrainConfig = TrainConfig()) -> Work[HierfaceModel]:
    """The speech-appearance clusters of every node (eqs 6-7) on ``stage``, and the model.

    Raises
    ------
    ValueError
        ``config``'s appearance settings are not those ``stage`` was built with.
    """
    if appearance_settings(config) != stage.settings:
        raise ValueError("the appearance stage was built with other settings than this configuration's")
    inp, corpus, nodes = stage.inp, stage.corpus, stage.nodes
    chroma_frame, chroma, background = stage.chroma_frame, stage.chroma, stage.background
    background_index, appearance, c_params = stage.background_index, stage.appearance, stage.c_params
    photometric, speech_pca, s = stage.photometric, stage.speech_pca, stage.speech
    timings, warnings = dict(stage.timings), list(stage.warnings)
    n = len(corpus.frame_indices)
    root = nodes[config.hierarchy.root.name]
    t = time.perf_counter()
    node_models = {}
    selection = {}
    for j, (name, nd) in enumerate(nodes.items()):
        cm, labels, table = yield from iter_fit_clustered_model(
            c_params[name], s, config=config.clusters, seed=config.seed + 1000 * j, stage=f"clusters ({name})")
        selection[name] = {"k": cm.k, "table": [r.to_dict() for r in table],
                           "sizes": cm.sizes.tolist()}
        node_models[name] = (cm, labels)
    timings["clusters"] = time.perf_counter() - t
    kernels = {}
    if config.method == "kernel":
        t = time.perf_counter()
        segments = segments_from_index(corpus.frame_indices)
        fitted = yield from fit_kernel_models({name: c_params[name] for name in nodes}, s, segments,
                                              config=config.kernel, smoothing=config.smoothing, stage="kernel")
        for name, (km, table) in fitted.items():
            kernels[name] = km
            selection[name]["kernel"] = {"gamma": km.gamma * km.support.shape[1], "alpha": km.alpha,
                                         "context": km.context, "table": table}
        timings["kernel"] = time.perf_counter() - t

    built = {}
    for name, nd in nodes.items():
        spec = nd.spec
        placement = None
        if spec.parent is not None:
            parent = nodes[spec.parent]
            placement = place_child(parent.spec, spec, parent.frame, parent.mean, nd.frame, nd.mean, nd.outline)
        scale, offset = photometric[name]
        built[name] = NodeModel(spec, appearance[name], node_models[name][0], nd.outline, placement,
                                c_params[name], scale, offset, kernels.get(name))

    info = {
        "hierface_version": __version__,
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "python": platform.python_version(),
        "packages": _package_versions(),
        "config": config.to_dict(),
        "inputs": {
            "video": Path(inp.video).name, "video_sha256": file_sha256(inp.video),
            "landmarks": None if isinstance(inp.landmarks, LandmarkSequence) else Path(inp.landmarks).name,
            "landmarks_sha256": (None if isinstance(inp.landmarks, LandmarkSequence) or Path(inp.landmarks).is_dir()
                                 else file_sha256(inp.landmarks)),
            "frames": list(inp.frames) if inp.frames else None,
        },
        "frames": {"used": n, "skipped_without_landmarks": corpus.n_skipped,
                   "first": int(corpus.frame_indices[0]), "last": int(corpus.frame_indices[-1])},
        "nodes": {name: {
            "points": int(len(nd.points)), "pixels": int(nd.frame.n_pixels),
            "shape_modes": appearance[name].shape_pca.n_components,
            "shape_variance_kept": appearance[name].shape_pca.variance_kept,
            "texture_modes": appearance[name].texture_pca.n_components,
            "texture_variance_kept": appearance[name].texture_pca.variance_kept,
            "appearance_modes": appearance[name].combined_pca.n_components,
            "appearance_variance_kept": appearance[name].combined_pca.variance_kept,
            "shape_weight": appearance[name].shape_weight,
            "w_c": node_models[name][0].w_c,
            "k": selection[name]["k"],
            "k_selection": selection[name]["table"],
            "cluster_sizes": selection[name]["sizes"],
            **({"kernel": selection[name]["kernel"]} if "kernel" in selection[name] else {}),
        } for name, nd in nodes.items()},
        "speech": {"modes": speech_pca.n_components, "variance_kept": speech_pca.variance_kept,
                   "self_distance": self_distance(s)},
        "background_frame": int(corpus.frame_indices[background_index]),
        "timings_s": {k: round(v, 3) for k, v in timings.items()},
        "warnings": warnings,
    }
    model = HierfaceModel(
        hierarchy=config.hierarchy, nodes=built, speech_pca=speech_pca, mfcc=corpus_mfcc(config, corpus.fps),
        chroma_frame=chroma_frame, chroma=chroma,
        background=background, background_pose=root.poses[background_index].copy(),
        train_poses=root.poses.copy(), train_frames=corpus.frame_indices.copy(),
        image_size=tuple(corpus.image_size), smoothing=config.smoothing, info=info,
        train_speech=s.astype(np.float32), train_mfcc=corpus.mfcc, train_wideband=corpus.wideband,
        wideband=corpus.wideband_config,
        train_shapes=np.asarray(corpus.shapes, dtype=np.float32), method=config.method,
        interpolation=config.interpolation, speaker_norm=config.speaker_norm, temporal=config.temporal)
    if config.silence:
        silence = fit_silence(corpus.energy, mouth_opening(corpus.shapes), c_params,
                              segments=segments_from_index(corpus.frame_indices))
        model = dataclasses.replace(model, silence=silence)
        info["silence"] = silence.summary()
    return model


def _package_versions() -> dict:
    from importlib import metadata

    out = {}
    for name in ("numpy", "scipy", "scikit-learn", "opencv-contrib-python-headless", "soundfile", "imageio-ffmpeg"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


