"""How good a model is: the runs behind ``hierface evaluate`` (paper section 6, ../shared/METRICS.md).

Three runs, each a generator of :class:`~hierface_core.progress.Progress` that returns a
:class:`~hierface_core.evaluation.report.Report`:

* :func:`evaluate_video`: a trained model driven by an annotated video's sound, scored against
  the video's landmarks and frames. With ``speaker="same"`` (the trained person on other
  frames) every figure: the trajectories of Figs 9 and 10, r_open, lip and point error, opening
  amplitude, mouth sharpness, seam step, the A/V offset, the share of parameters within
  +-2 s.d., jitter; with ``speaker="other"`` (another person's clip) only what another face can
  judge: r_open against their own opening, their opening amplitude, speech distance (Fig 11),
  A/V offset, jitter. The baselines of METRICS.md (mean shape, nearest frame, ridge, loudness)
  are fitted on the model's own training frames (stored in the model) and scored in the same run.
* :func:`evaluate_audio`: sound alone (no truth): speech distance, A/V offset, jitter, opening
  amplitude against the training speaker's, sharpness and seam step against the training frames.
* :func:`cross_validate`: METRICS.md's blocked folds of one annotated video, a model per fold,
  seed and option set, each scored by :func:`evaluate_video` on its held-out fold only.

Frames are paired by index: synthesized frame ``t`` is video frame ``start + t``; a frame without
landmarks is left out of every per-frame figure and drawn as a gap.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Mapping, Sequence

import numpy as np

from hierface_core.appearance.colour import bgr_to_luma
from hierface_core.appearance.placement import with_ring
from hierface_core.errors import AudioError, ConfigError, InputWarning, ModelFileError
from hierface_core.evaluation import metrics
from hierface_core.evaluation.baselines import (
    MeanShapeBaseline,
    NearestFrameBaseline,
    RidgeBaseline,
    segments_from_index,
)
from hierface_core.evaluation.report import Report
from hierface_core.evaluation.report_schema import MAX_NAME_CHARS, ROW_NAME, ROW_NAME_PUNCTUATION
from hierface_core.evaluation.speaker_check import check_speaker
from hierface_core.evaluation.truth import ground_truth
from hierface_core.files.audio import Audio, load_audio
from hierface_core.files.landmarks import LandmarkSequence
from hierface_core.files.video import iter_frames
from hierface_core.progress import Progress, Work
from hierface_core.speech.mfcc import MfccConfig, frame_log_energy
from hierface_core.speech_appearance.config import DEFAULT_TRAINING, TrainConfig, appearance_settings
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.speech_appearance.train import (
    TrainingInput,
    iter_landmarked_frames,
    open_annotated_video,
    train_appearance,
)
from hierface_core.synthesis.animate import SynthOptions, synthesize_features
from hierface_core.synthesis.parent_approximation import merged_shapes
from hierface_core.synthesis.predict import SynthesisResult
from hierface_core.synthesis.render import FrameRenderer
from hierface_core.workflows.training import train_from_appearance

__all__ = ["SPEAKERS", "TrainingReference", "training_reference", "Baselines", "evaluate_video",
           "evaluate_audio", "cross_validate", "CV_FIGURES", "node_boundary"]

#: ``speaker`` of :func:`evaluate_video`: the trained person, or someone else (their mouth is the truth for r_open).
SPEAKERS = ("same", "other")
#: The baselines a cross-validation scores beside hierface's option sets (METRICS.md), in the order shown.
CV_BASELINES = ("ridge", "nearest frame", "mean shape", "loudness")
#: Names an option set cannot take: rows and curves of the same report (the baselines' and the person's, the
#: truth the plots draw). The Training tab's cross-validation calls its one set "hierface".
RESERVED_NAMES = frozenset(CV_BASELINES + ("nearest frame (cmvn)", "person"))


def check_option_set_name(name) -> str:
    """``name`` when it may name a cross-validation's option set (a row of its table and a curve of its plots).

    Raises
    ------
    ConfigError
        Not a :data:`~hierface_core.evaluation.report_schema.ROW_NAME` (letters, digits, spaces and a little
        punctuation, at most 80 characters), or one of :data:`RESERVED_NAMES`. The name is shown escaped.
    """
    shown = ascii(name) if len(str(name)) <= 60 else ascii(str(name)[:57]) + "..."
    if not isinstance(name, str) or not ROW_NAME.fullmatch(name):
        raise ConfigError(f"the option set name {shown} is not a plain name: use at most {MAX_NAME_CHARS} letters, "
                          f"digits, spaces and {ROW_NAME_PUNCTUATION}, starting with a letter or digit")
    if name in RESERVED_NAMES:
        raise ConfigError(f"the option set name {shown} is taken by a row or a curve of the report "
                          f"({', '.join(sorted(RESERVED_NAMES))}); choose another")
    return name
#: Synthesized frames rendered per batch (bounded memory: the frames are scored and dropped).
RENDER_BATCH = 25
#: Modes of each node drawn and correlated against the ground truth (Figs 9 and 10 show the first few).
TRAJECTORY_MODES = 3
#: Frames in the contact sheet of the mouth.
CONTACT_FRAMES = 8
#: Training frames read for the reference of sharpness and seam step when the clip has no frames of its own.
REFERENCE_FRAMES = 100


# ----------------------------------------------------------------------------- the baselines

@dataclass(frozen=True, eq=False)
class TrainingReference:
    """What a model was trained on, as the baselines need it.

    Attributes
    ----------
    mfcc : ndarray, shape (n_train, 12)
        METRICS.md's 12 MFCCs (c1-c12) of the training frames, by ``analysis``.
    shapes : ndarray, shape (n_train, 82, 2)
        Their landmarks, video pixels.
    frames : ndarray, shape (n_train,)
        Their video frame numbers (a jump is a segment boundary for the ridge context).
    analysis : MfccConfig
        How they were analysed: the recording's whole band (:func:`~hierface_core.speech.mfcc.wideband_analysis`),
        or, for a model read from format 1, the model's own analysis.
    """

    mfcc: np.ndarray
    shapes: np.ndarray
    frames: np.ndarray
    analysis: MfccConfig

    def clip_features(self, audio: Audio, n_frames: int) -> np.ndarray | None:
        """The same 12 MFCCs of a clip's ``n_frames`` frames ``(n_frames, 12)``, or None when the clip's sample
        rate cannot carry the band the training frames were analysed in."""
        try:
            f = self.analysis.features(audio, n_frames=n_frames).astype(np.float64)
        except AudioError:
            return None
        return f[:, int(self.analysis.c0):]


def training_reference(model: HierfaceModel) -> TrainingReference:
    """The training MFCCs and shapes stored in ``model``.

    Raises
    ------
    ModelFileError
        The model was written before hierface stored them: retrain it.
    """
    if model.train_mfcc is None or model.train_shapes is None:
        raise ModelFileError("this model was written before hierface stored its training MFCCs and shapes, "
                             "which the baselines of an evaluation are fitted on; train it again to evaluate it")
    shapes, frames = np.asarray(model.train_shapes, np.float64), np.asarray(model.train_frames, np.int64)
    if model.train_wideband is not None:
        return TrainingReference(np.asarray(model.train_wideband, np.float64), shapes, frames, model.wideband)
    first = int(model.mfcc.c0)         # METRICS.md's baselines use c1-c12: a model that keeps c0 stores it first
    return TrainingReference(np.asarray(model.train_mfcc, np.float64)[:, first:], shapes, frames, model.mfcc)


class Baselines:
    """METRICS.md's baselines fitted on one model's training frames.

    ``predict(mfcc)`` gives each shape baseline's ``(T, 82, 2)`` shapes for raw MFCCs ``(T, n_mfcc)``
    of one contiguous clip: "mean shape", "nearest frame", "nearest frame (cmvn)" (per-utterance
    normalisation, METRICS.md's anchor for other speakers) and "ridge". Loudness needs no fit.
    """

    NAMES = ("mean shape", "nearest frame", "nearest frame (cmvn)", "ridge")

    def __init__(self, ref: TrainingReference):
        seg = segments_from_index(ref.frames)
        self.mean = MeanShapeBaseline().fit(ref.shapes)
        self.nearest = NearestFrameBaseline().fit(ref.mfcc, ref.shapes)
        self.nearest_cmvn = NearestFrameBaseline(cmvn=True).fit(ref.mfcc, ref.shapes, segments=seg)
        self.ridge = RidgeBaseline().fit(ref.mfcc, ref.shapes, segments=seg)

    def predict(self, mfcc: np.ndarray) -> dict[str, np.ndarray]:
        return {"mean shape": self.mean.predict(len(mfcc)), "nearest frame": self.nearest.predict(mfcc),
                "nearest frame (cmvn)": self.nearest_cmvn.predict(mfcc), "ridge": self.ridge.predict(mfcc)}


# ----------------------------------------------------------------------------- helpers

def _f(x) -> float | None:
    """A JSON number: float, or None for nan/inf (JSON has neither)."""
    x = float(x)
    return x if np.isfinite(x) else None


def _series(x) -> list:
    return [_f(v) for v in np.asarray(x, dtype=np.float64).ravel()]


def _model_summary(model: HierfaceModel, model_path: Path | None) -> dict:
    info = model.info or {}
    return {"path": str(model_path) if model_path else None, "trained_on": info.get("inputs"),
            "frames": info.get("frames"), "config": info.get("config"),
            "hierface_version": info.get("hierface_version"),
            "created": info.get("created"), "method": model.method,
            "nodes": [n.name for n in model.hierarchy.nodes], "image_size": list(model.image_size)}


def _synthesize(model: HierfaceModel, audio: Audio, raw: np.ndarray, energy: np.ndarray,
                options: SynthOptions) -> SynthesisResult:
    """Parameters of every frame from raw MFCCs ``(T, n_features)`` and the same frames' log energies ``(T,)``, as
    ``hierface synth`` makes them (a silent clip: a still face)."""
    rms = float(np.sqrt(np.mean(np.square(audio.samples, dtype=np.float64)))) if audio.samples.size else 0.0
    return synthesize_features(model, raw, rms, options, energy=energy)


def node_boundary(model: HierfaceModel, name: str, shapes: np.ndarray) -> np.ndarray:
    """Node ``name``'s outer boundary polygon ``(T, m, 2)`` on root shapes ``(T, 82, 2)``: its margin ring
    (the mesh edge its texture ends at), or its outline when it has no margin."""
    node = model.nodes[name]
    pts = np.asarray(shapes, dtype=np.float64)[:, node.spec.points]
    if node.spec.margin > 0:
        return with_ring(pts, node.outline, node.spec.margin)[:, len(node.spec.points):]
    return pts[:, node.outline]


class _FrameFigures:
    """Per-frame sharpness, seam rings and inner-mouth luminance (with each frame's row and shape) of a stream of
    frames, and a few mouth crops for the contact sheet."""

    def __init__(self, model: HierfaceModel, contact_rows: Sequence[int] = ()):
        self.model = model
        self.names = [n.name for n in model.hierarchy.nodes]
        self.sharpness: list[float] = []
        self.rings: dict[str, list[float]] = {n: [] for n in self.names}
        self.contact_rows = set(int(r) for r in contact_rows)
        self.crops: dict[int, np.ndarray] = {}
        self.inner: dict[int, tuple[float, np.ndarray]] = {}    # row -> (inner-mouth luminance, shape)

    def add(self, row: int, image: np.ndarray, shape: np.ndarray) -> None:
        luma = bgr_to_luma(image)
        h, w = luma.shape
        self.sharpness.append(float(metrics.mouth_sharpness_frames([luma], shape[None])[0]))
        self.inner[int(row)] = (metrics.inner_mouth_luminance(luma, shape), np.asarray(shape, np.float64))
        for name in self.names:
            poly = node_boundary(self.model, name, shape[None])[0]
            self.rings[name].append(metrics.ring_step([luma], poly))
        if row in self.contact_rows:
            box = metrics.lip_box(shape, (w, h), margin=2 * metrics.SHARPNESS_MARGIN)
            if box is not None:
                x0, y0, x1, y1 = box
                self.crops[row] = image[y0:y1, x0:x1].copy()

    def sharpness_median(self) -> float:
        v = np.asarray(self.sharpness, dtype=np.float64)
        v = v[np.isfinite(v)]
        return float(np.median(v)) if v.size else float("nan")

    def ring(self, name: str) -> float:
        v = np.asarray(self.rings[name], dtype=np.float64)
        v = v[np.isfinite(v)]
        return float(v.mean()) if v.size else float("nan")


def _render_figures(model: HierfaceModel, params: dict, options: SynthOptions, contact_rows: Sequence[int],
                    stage: str) -> Work[_FrameFigures]:
    """Render every frame as ``hierface synth`` does (training size) and score it as it goes."""
    background = None
    if options.background == "loop":
        from hierface_core.synthesis.animate import _loop_background

        background = _loop_background(model)
    renderer = FrameRenderer(model, background_frames=background)
    figs = _FrameFigures(model, contact_rows)
    T = len(next(iter(params.values())))
    yield Progress(stage, 0, T)
    for a in range(0, T, RENDER_BATCH):
        b = min(a + RENDER_BATCH, T)
        out = renderer.render({k: v[a:b] for k, v in params.items()})
        for t in range(b - a):
            figs.add(a + t, out.frames[t], out.shapes[t])
        yield Progress(stage, b, T)
    return figs


def _reference_figures(model: HierfaceModel, frames: Iterator[tuple[int, np.ndarray, np.ndarray]], n: int,
                       contact_rows: Sequence[int], stage: str) -> Work[_FrameFigures]:
    """The same figures on real frames: ``frames`` gives (row, image, landmarks)."""
    figs = _FrameFigures(model, contact_rows)
    yield Progress(stage, 0, n)
    done = 0
    for row, image, shape in frames:
        figs.add(row, image, shape)
        done += 1
        if done % RENDER_BATCH == 0 or done == n:
            yield Progress(stage, done, n)
    return figs


def _training_frames(model: HierfaceModel) -> tuple[Iterator[tuple[int, np.ndarray, np.ndarray]], int, str]:
    """The model's own training frames with their landmarks (its background video, else its still frame)."""
    shapes = np.asarray(model.train_shapes, dtype=np.float64)
    if model.background_video is not None:
        n_video = min(REFERENCE_FRAMES, len(shapes))

        def gen():
            for i, image in enumerate(iter_frames(model.background_video, 0, n_video)):
                yield i, image, shapes[i]
        return gen(), n_video, f"the first {n_video} training frames (the model's background video)"
    k = int(np.argmin(np.abs(model.train_frames - int((model.info or {}).get("background_frame", -1)))))
    return iter([(0, model.background, shapes[k])]), 1, "the model's still background frame (one training frame)"


def _contact_rows(n: int, k: int = CONTACT_FRAMES) -> list[int]:
    if n <= 0:
        return []
    return sorted(set(np.linspace(0, n - 1, min(k, n)).round().astype(int).tolist()))


def _av(opening_series: np.ndarray, energy: np.ndarray) -> dict:
    lags, r = metrics.av_correlations(opening_series, energy)
    try:
        off = metrics.av_offset(opening_series, energy)
    except ValueError:
        off = None
    peak = float(r[lags == off][0]) if off is not None else float("nan")
    return {"offset": off, "peak_r": _f(peak), "lags": [int(v) for v in lags], "r": _series(r)}


def _node_figures(model: HierfaceModel, res: SynthesisResult) -> tuple[dict, dict]:
    within = {name: _f(metrics.share_within(res.params[name], node.appearance.combined_pca.std))
              for name, node in model.nodes.items()}
    jitter = {name: _f(metrics.jitter(res.clusters[name])) for name in model.nodes}
    return within, jitter


def _speech_distance(model: HierfaceModel, res: SynthesisResult) -> tuple[float | None, np.ndarray | None]:
    if model.train_speech is None or len(res.speech) < 2 or not np.any(res.speech):
        return None, None
    train = np.asarray(model.train_speech, dtype=np.float64)
    return _f(metrics.speech_distance(train, res.speech)), train


def _check(speaker: str, options: SynthOptions) -> None:
    if speaker not in SPEAKERS:
        raise ConfigError(f"speaker must be one of {', '.join(SPEAKERS)}, got {speaker!r}")
    if options.size is not None:
        raise ConfigError("an evaluation renders at the training video's size (mouth sharpness is compared at the "
                          "same size); drop the output size")
    if options.frames is not None:
        raise ConfigError("give the frames to evaluate as frames=(start, end), not in the synthesis options")


def evaluate_video(model: HierfaceModel, video: Path, landmarks: Path | LandmarkSequence, *,
                   frames: tuple[int, int] | None = None, speaker: str = "same",
                   options: SynthOptions = SynthOptions(), model_path: Path | None = None,
                   render: bool = True, trajectories: bool = True) -> Work[Report]:
    """Drive ``model`` with the sound of ``video`` and score it against the video's landmarks and frames.

    Parameters
    ----------
    model : HierfaceModel
    video : path-like
        An annotated video at the model's frame rate (its sound drives the model).
    landmarks : path-like or LandmarkSequence
        Its 82-point landmarks (one entry per video frame; ``null`` frames are skipped).
    frames : (start, end), optional
        Only frames ``start`` to ``end - 1`` (end exclusive; default the whole video).
    speaker : "same" or "other"
        Whether the video shows the trained person (every figure) or another (see the module docstring).
    options : SynthOptions
        Synthesis overrides (smoothing, projection, choice, background); never an output size.
    render : bool
        Render the frames and measure sharpness and seam step (the slow part; off for a quick look).
    trajectories : bool
        With ``speaker="same"``, project the real frames onto the model (Figs 9 and 10).

    Returns
    -------
    Report
        (the generator's return value; it yields progress of the stages ``read``, ``truth``,
        ``synthesis``, ``render`` and ``reference``).

    Raises
    ------
    ModelFileError
        The model predates the training data the baselines need (retrain it).
    LandmarkError, VideoError, ConfigError, InputFileError
        As :func:`~hierface_core.evaluation.truth.ground_truth`.
    """
    _check(speaker, options)
    video = Path(video)
    t0 = time.perf_counter()
    ref = training_reference(model)
    yield Progress("read", 0, 2, "probing the video and reading the landmarks")
    info, seq, start, end = open_annotated_video(video, landmarks, frames, model.fps, range_error=ConfigError)
    audio = load_audio(video)
    T = end - start
    raw_all = model.mfcc.features(audio, n_frames=info.n_frames).astype(np.float64)
    raw = raw_all[start:end]
    energy = frame_log_energy(audio.samples, audio.rate, model.mfcc, n_frames=info.n_frames)[start:end]
    P_all = np.array(seq.points[start:end], dtype=np.float64)          # (T, 82, 2), NaN where skipped
    present = np.isfinite(P_all).all((1, 2))
    if present.sum() < metrics.MIN_CORRELATION_FRAMES:
        from hierface_core.errors import LandmarkError

        raise LandmarkError(f"only {int(present.sum())} frames of {video.name} in {start}:{end} have landmarks; "
                            f"an evaluation needs at least {metrics.MIN_CORRELATION_FRAMES}")
    yield Progress("read", 1, 2, f"{T} frames, {int((~present).sum())} without landmarks")

    yield Progress("synthesis", 0, 1)
    res = _synthesize(model, audio, raw, energy, options)
    Q = merged_shapes(model, res.params)                               # (T, 82, 2), the background frame's pose
    base = ref.clip_features(audio, info.n_frames)
    preds = (Baselines(ref).predict(base[start:end]) if base is not None
             else {name: np.full_like(P_all, np.nan) for name in Baselines.NAMES})
    yield Progress("synthesis", 1, 1)

    rows = np.flatnonzero(present)
    same = speaker == "same"
    methods = _method_scores({"hierface": Q, **preds}, P_all, rows, energy, same)

    open_q = metrics.opening(Q) / metrics.iod(Q)
    open_p = metrics.opening(P_all) / metrics.iod(P_all)
    av = _av(open_q, energy)
    av_ref = _av(open_p, energy)
    within, jitter = _node_figures(model, res)
    distance, train_speech = _speech_distance(model, res)
    mouth = model.mouth

    figures = {"av_offset": av["offset"], "av_peak_r": av["peak_r"], "av_offset_person": av_ref["offset"],
               "speaker_mapping": _mapping(res),
               "av_peak_r_person": av_ref["peak_r"], "within_2sd": within,
               "jitter": jitter, "speech_distance": distance, "mouth_node": mouth}
    series = {
        "frames": [start, end],
        "present": [bool(v) for v in present],
        "opening": {"person": _series(open_p), "hierface": _series(open_q),
                    **{k: _series(metrics.opening(S) / metrics.iod(S)) for k, S in preds.items()
                       if k in ("ridge", "nearest frame")}},
        "energy": _series(energy),
        "av_correlation": {"lags": av["lags"], "hierface": av["r"], "person": av_ref["r"]},
        "clusters": {k: [int(v) for v in c] for k, c in res.clusters.items()},
    }
    notes = []
    if base is None:
        notes.append(f"the nearest-frame and ridge baselines are fitted on the training recording's MFCCs up to "
                     f"{ref.analysis.band[1]:.0f} Hz, which this clip's {audio.rate} Hz sound cannot carry: not "
                     "measured")
    images: dict[str, np.ndarray] = {}
    if same and trajectories:
        gt = yield from ground_truth(model, video, seq, frames=(start, end))
        series["texture_modes"], figures["texture_mode_r"] = _texture_trajectories(model, res, gt, start, T)
    if speaker == "other":
        notes.append("another speaker's clip: their own mouth opening is the truth for r_open and the opening "
                     "amplitude; lip and point errors are not meaningful across faces and are not reported")
    else:
        face = check_speaker(model, P_all)
        if face is not None and not face.same_face:
            text = (f"the clip's face does not fit the model's speaker (shape residual {face.residual:.3f} of its "
                    f"size, {face.residual / max(face.expected, 1e-12):.0f} times what the speaker's own frames "
                    f"leave; shape modes {face.modes_sd:.1f} s.d.): if it shows another person, evaluate with "
                    "--other-speaker (lip and point errors across faces mean nothing)")
            notes.append(text)
            warnings.warn(text, InputWarning, stacklevel=2)

    if render:
        rendered, images["contact_sheet"] = yield from _render_and_compare(model, res, video, P_all, start, same,
                                                                           options)
        figures |= rendered
    figures["seconds"] = round(time.perf_counter() - t0, 1)
    data = {
        "kind": "video" if same else "other-speaker",
        "model": _model_summary(model, model_path),
        "input": {"video": video.name, "landmarks": None if isinstance(landmarks, LandmarkSequence)
                  else Path(landmarks).name, "frames": [start, end], "n_frames": T,
                  "frames_with_landmarks": int(present.sum()), "speaker": speaker,
                  "synthesis": _options_dict(options)},
        "methods": methods, "figures": figures, "series": series, "notes": notes,
    }
    if train_speech is not None:
        data["series"]["speech"] = {"training": _points(train_speech), "clip": _points(res.speech)}
    return Report.of(data, images)


def _method_scores(shapes: dict[str, np.ndarray], P_all: np.ndarray, rows: np.ndarray, energy: np.ndarray,
                   same: bool) -> dict[str, dict]:
    """Per method (hierface and the shape baselines: ``(T, 82, 2)`` each) its figures against the landmarks
    ``P_all`` on the frames ``rows`` that have them, and loudness's r_open. Another speaker's clip gets no lip
    or point errors (across faces they mean nothing), and the baselines METRICS.md gives for it."""
    P = P_all[rows]
    methods: dict[str, dict] = {}
    for name, S in shapes.items():
        if name == ("nearest frame (cmvn)" if same else "mean shape"):
            continue
        Sp = S[rows]
        m = {"r_open": _f(metrics.r_open(Sp, P)), "opening_amplitude": _f(metrics.opening_amplitude(Sp, P))}
        if same:
            pe = metrics.point_error_report(Sp, P)
            m |= {"lip_error": _f(metrics.lip_error(Sp, P)), "point_error": _f(pe["overall"]),
                  "lip_point_error": _f(pe["lips"])}
        methods[name] = m
    methods["loudness"] = {"r_open": _f(metrics.lagged_correlation(energy[rows], metrics.opening(P)))}
    return methods


def _texture_trajectories(model: HierfaceModel, res: SynthesisResult, gt, start: int, T: int) -> tuple[dict, dict]:
    """Figs 9 and 10: per node, the first texture modes synthesized and projected from the real frames
    (``gt``, a GroundTruth), with their s.d.s, and the correlation of each pair."""
    traj, mode_r = {}, {}
    for name, node in model.nodes.items():
        k = min(TRAJECTORY_MODES, node.appearance.texture_pca.n_components)
        synth_b = np.asarray(node.appearance.texture_params(res.params[name]), np.float64)[:, :k]
        truth_b = np.full((T, k), np.nan)
        truth_b[gt.frames - start] = gt.texture_params[name][:, :k]
        traj[name] = {"sd": _series(node.appearance.texture_pca.std[:k]),
                      "hierface": [_series(synth_b[:, j]) for j in range(k)],
                      "person": [_series(truth_b[:, j]) for j in range(k)]}
        mode_r[name] = [_f(metrics.lagged_correlation(synth_b[:, j], truth_b[:, j])) for j in range(k)]
    return traj, mode_r


def _render_and_compare(model: HierfaceModel, res: SynthesisResult, video: Path, P_all: np.ndarray, start: int,
                        same: bool, options: SynthOptions) -> Work[tuple[dict, np.ndarray]]:
    """Render the clip, measure sharpness and seam steps against the reference frames, and draw the contact
    sheet. The reference is the person's own frames on their own clip, else the model's training frames."""
    T = len(P_all)
    present = np.isfinite(P_all).all((1, 2))
    rows = np.flatnonzero(present)
    contact = _contact_rows(T)
    out = yield from _render_figures(model, res.params, options, contact, "render")
    if same:
        def real_frames():
            for i, image in iter_landmarked_frames(video, rows + start):   # i: the i-th of those frames
                yield int(rows[i]), image, P_all[rows[i]]
        reference = yield from _reference_figures(model, real_frames(), len(rows), contact, "reference")
        ref_text = "the person's own frames of the clip"
        person = reference
    else:
        gen, n_ref, ref_text = _training_frames(model)
        reference = yield from _reference_figures(model, gen, n_ref, (), "reference")
        # the other speaker's own mouth at the contact sheet's frames (not a reference of any figure)
        person = _FrameFigures(model, contact)
        wanted = [r for r in contact if present[r]]
        for i, image in iter_landmarked_frames(video, np.asarray(wanted, dtype=np.int64) + start):
            person.add(wanted[i], image, P_all[wanted[i]])
    figures = _rendered_figures(model, out, reference, ref_text, options)
    if same:
        figures.update(_inner_mouth(out, reference))
    return figures, _contact_sheet(out, person, contact, start)


def _options_dict(options: SynthOptions) -> dict:
    return {k: v for k, v in (("smoothing", options.smoothing), ("projection", options.projection),
                              ("choice", options.choice), ("method", options.method),
                              ("speaker_norm", options.speaker_norm), ("background", options.background))
            if v is not None}


def _mapping(res: SynthesisResult) -> dict | None:
    m = res.mapping
    return None if m is None else {"mode": m.mode, "used": m.used, "distance": None if m.distance is None else
                                   _f(m.distance), "threshold": None if m.threshold is None else _f(m.threshold)}


def _points(s: np.ndarray, k: int = 2, n_max: int = 2000) -> list:
    """The first ``k`` speech parameters of at most ``n_max`` frames (evenly spaced), for the Fig 11 scatter."""
    s = np.asarray(s, dtype=np.float64)
    if len(s) > n_max:
        s = s[np.linspace(0, len(s) - 1, n_max).astype(int)]
    return [_series(s[:, j]) for j in range(min(k, s.shape[1]))]


def _rendered_figures(model: HierfaceModel, out: _FrameFigures, reference: _FrameFigures, ref_text: str,
                      options: SynthOptions) -> dict:
    so, sr = out.sharpness_median(), reference.sharpness_median()
    seam = {}
    for name in out.names:
        node = model.nodes[name]
        key = "face" if node.spec.parent is None else name
        ro, rr = out.ring(name), reference.ring(name)
        seam[key] = {"step": _f(ro / rr if np.isfinite(ro) and np.isfinite(rr) and rr > 0 else float("nan")),
                     "output_grey_levels": _f(out.ring(name)), "reference_grey_levels": _f(reference.ring(name))}
    return {"mouth_sharpness": _f(metrics.sharpness_ratio(so, sr)), "sharpness_output": _f(so),
            "sharpness_reference": _f(sr), "seam_step": seam, "reference": ref_text,
            "background": options.background}


def _inner_mouth(out: _FrameFigures, person: _FrameFigures) -> dict:
    """The inner-mouth brightness of the rendered frames against the person's own at the same rows (METRICS.md)."""
    rows = sorted(set(out.inner) & set(person.inner))
    if not rows:
        return {}
    median, p10, n = metrics.inner_mouth_brightness([out.inner[r][0] for r in rows], [person.inner[r][0] for r in rows],
                                                    np.stack([out.inner[r][1] for r in rows]),
                                                    np.stack([person.inner[r][1] for r in rows]))
    return {"inner_mouth_brightness": _f(median), "inner_mouth_brightness_p10": _f(p10),
            "inner_mouth_frames": n}


def _contact_sheet(out: _FrameFigures, reference: _FrameFigures | None, rows: Sequence[int], start: int
                   ) -> np.ndarray:
    from hierface_core.evaluation.plots import image_grid

    cells = [[out.crops.get(r) for r in rows]]
    labels = ["hierface"]
    if reference is not None:
        cells.append([reference.crops.get(r) for r in rows])
        labels.append("person")
    size = None
    for row in cells:
        for c in row:
            if c is not None:
                h, w = c.shape[:2]
                size = (int(160 * w / max(h, 1)), 160) if h else None
                break
        if size:
            break
    return image_grid(cells, row_labels=labels, col_labels=[f"frame {start + r}" for r in rows],
                      cell_size=size, title="the mouth: synthesized above, the person below (same sound)"
                      if reference is not None else "the mouth, synthesized")


# ----------------------------------------------------------------------------- sound alone

def evaluate_audio(model: HierfaceModel, audio_path: Path, *, options: SynthOptions = SynthOptions(),
                   model_path: Path | None = None, render: bool = True) -> Work[Report]:
    """Drive ``model`` with a sound that has no truth and report what can be judged without one.

    Speech distance to the training speaker (Fig 11), the A/V offset, jitter, the share within
    +-2 s.d., the opening amplitude against the training speaker's own, and (``render``) mouth
    sharpness and seam step against the model's training frames.
    """
    _check("same", options)
    t0 = time.perf_counter()
    ref = training_reference(model)
    audio_path = Path(audio_path)
    yield Progress("read", 0, 1, "decoding the sound")
    audio = load_audio(audio_path)
    raw = model.mfcc.features(audio).astype(np.float64)
    T = len(raw)
    if T < metrics.MIN_CORRELATION_FRAMES:
        raise ConfigError(f"{audio_path.name} is shorter than {metrics.MIN_CORRELATION_FRAMES} video frames")
    energy = frame_log_energy(audio.samples, audio.rate, model.mfcc, n_frames=T)
    yield Progress("read", 1, 1, f"{T} frames")
    yield Progress("synthesis", 0, 1)
    res = _synthesize(model, audio, raw, energy, options)
    Q = merged_shapes(model, res.params)
    yield Progress("synthesis", 1, 1)
    open_q = metrics.opening(Q) / metrics.iod(Q)
    train_open = metrics.opening(ref.shapes) / metrics.iod(ref.shapes)
    av = _av(open_q, energy)
    within, jitter = _node_figures(model, res)
    distance, train_speech = _speech_distance(model, res)
    figures = {"opening_amplitude_vs_training": _f(metrics.opening_amplitude(Q, ref.shapes)),
               "av_offset": av["offset"], "av_peak_r": av["peak_r"], "speaker_mapping": _mapping(res),
               "within_2sd": within, "jitter": jitter,
               "speech_distance": distance,
               "mouth_node": model.mouth}
    images = {}
    if render:
        contact = _contact_rows(T)
        out = yield from _render_figures(model, res.params, options, contact, "render")
        gen, n_ref, ref_text = _training_frames(model)
        reference = yield from _reference_figures(model, gen, n_ref, (), "reference")
        figures |= _rendered_figures(model, out, reference, ref_text, options)
        images["contact_sheet"] = _contact_sheet(out, None, contact, 0)
    figures["seconds"] = round(time.perf_counter() - t0, 1)
    series = {"frames": [0, T], "opening": {"hierface": _series(open_q)},
              "opening_training": _series(train_open), "energy": _series(energy),
              "av_correlation": {"lags": av["lags"], "hierface": av["r"]},
              "clusters": {k: [int(v) for v in c] for k, c in res.clusters.items()}}
    if train_speech is not None:
        series["speech"] = {"training": _points(train_speech), "clip": _points(res.speech)}
    data = {"kind": "audio", "model": _model_summary(model, model_path),
            "input": {"audio": audio_path.name, "n_frames": T, "duration_s": round(T / model.fps, 2),
                      "synthesis": _options_dict(options)},
            "methods": {}, "figures": figures, "series": series,
            "notes": ["sound alone: no truth, so no r_open or lip error; the opening amplitude is against the "
                      "training speaker's own"]}
    return Report.of(data, images)


# ----------------------------------------------------------------------------- cross-validation

#: Figures of a cross-validation table: (key, higher is better, None) or (key, "one" for closest to 1).
CV_FIGURES = (("r_open", "high"), ("lip_error", "low"), ("point_error", "low"), ("opening_amplitude", "one"),
              ("mouth_sharpness", "high"), ("seam_step_mouth", "low"), ("seam_step_face", "low"),
              ("inner_mouth_brightness", "high"), ("inner_mouth_brightness_p10", "high"),
              ("jitter", "low"), ("av_offset", "zero"), ("within_2sd", "high"))


def _masked(seq: LandmarkSequence, keep: np.ndarray) -> LandmarkSequence:
    """``seq`` with every frame outside ``keep`` emptied (what a fold's model may train on)."""
    pts = seq.points.copy()
    pts[~keep] = np.nan
    states = tuple(s if k else "empty" for s, k in zip(seq.states, keep))
    return LandmarkSequence(pts, states, seq.image_size, seq.fps, seq.video, seq.provenance)


def _fold_figures(rep: Report) -> dict[str, dict[str, float]]:
    """Per method, the CV figures of one fold's report."""
    d = rep.data
    out = {}
    fig = d["figures"]
    mouth = fig.get("mouth_node")
    for name, m in d["methods"].items():
        out[name] = {k: m.get(k) for k in ("r_open", "lip_error", "point_error", "opening_amplitude")}
    h = out["hierface"]
    seam = fig.get("seam_step") or {}
    h["mouth_sharpness"] = fig.get("mouth_sharpness")
    h["inner_mouth_brightness"] = fig.get("inner_mouth_brightness")
    h["inner_mouth_brightness_p10"] = fig.get("inner_mouth_brightness_p10")
    h["seam_step_mouth"] = (seam.get(mouth) or {}).get("step")
    h["seam_step_face"] = (seam.get("face") or {}).get("step")
    h["jitter"] = (fig.get("jitter") or {}).get(mouth)
    h["av_offset"] = fig.get("av_offset")
    w = [v for v in (fig.get("within_2sd") or {}).values() if v is not None]
    h["within_2sd"] = float(np.mean(w)) if w else None
    return out


def _summary(per_fold: list, kind: str) -> dict:
    v = np.array([np.nan if x is None else float(x) for x in per_fold])
    ok = np.isfinite(v)
    if not ok.any():
        return {"mean": None, "worst": None, "per_fold": _series(v)}
    mean = float(v[ok].mean())
    if kind == "high":
        worst = float(v[ok].min())
    elif kind == "low":
        worst = float(v[ok].max())
    elif kind == "one":
        worst = float(v[ok][np.argmax(np.abs(v[ok] - 1.0))])
    else:  # zero
        worst = float(v[ok][np.argmax(np.abs(v[ok]))])
    # An undefined fold is not silently dropped: the mean is of the defined folds and says how many.
    return {"mean": mean, "worst": worst, "per_fold": _series(v), "defined_folds": int(ok.sum())}


def _relabel(work: Work, stage: str, base: int, span: int, total: int, label: str, n_stages: int):
    """Drive ``work``, reporting its progress as ``span`` units from ``base`` of one overall stage.

    ``work``'s own stages each restart at 0, so its position is counted as (stages finished + the
    current one's fraction) over ``n_stages`` expected ones, and never goes back.
    """
    seen: list[str] = []
    at = base
    while True:
        try:
            p = next(work)
        except StopIteration as stop:
            return stop.value
        if p.stage not in seen:
            seen.append(p.stage)
        pos = (len(seen) - 1 + p.fraction) / max(n_stages, len(seen))
        at = max(at, base + min(span - 1, int(span * pos)))
        yield Progress(stage, at, total, f"{label}: {p.stage}")


#: Stages of a training run and of a fold's scoring, for the cross-validation's progress (a guide, not a rule).
_TRAIN_STAGES = 8
_SCORE_STAGES = 5


def cross_validate(video: Path, landmarks: Path | LandmarkSequence, *, n_folds: int = 5,
                   seeds: Sequence[int] = (0, 1, 2), configs: Mapping[str, TrainConfig] | None = None,
                   options: SynthOptions = SynthOptions(), render: bool = True,
                   trainer=None) -> Work[Report]:
    """METRICS.md's blocked cross-validation: a model per fold, seed and option set, each scored on its held-out fold.

    Parameters
    ----------
    video : path-like
        One annotated video (its sound and landmarks).
    landmarks : path-like or LandmarkSequence
    n_folds : int
        Contiguous folds (:func:`~hierface_core.evaluation.metrics.blocked_folds`): 5 gives 0-149, 150-299, ...
        on 750 frames.
    seeds : sequence of int
        The k-means seeds (``TrainConfig.seed``); each fold's figures are averaged over them.
    configs : mapping of name to TrainConfig
        The option sets compared in one table (default ``{"default": DEFAULT_TRAINING}``, hierface's defaults).
    options : SynthOptions
        Synthesis overrides used for every model.
    render : bool
        Render each held-out fold for mouth sharpness and seam step.
    trainer : callable, optional
        ``trainer(TrainingInput, TrainConfig)`` giving a model generator, called for every job (a test spies on
        it with :func:`train`). By default each fold's appearance stage (:func:`train_appearance`: alignment,
        textures, the appearance and speech models) is built once per distinct appearance setting and shared
        by the fold's seeds and option sets, which differ only in the cluster stage (:func:`train_from_appearance`);
        the models are the ones :func:`train` gives.

    Returns
    -------
    Report
        ``kind`` "cross-validation": per option set and baseline, each figure's mean, worst fold and
        per-fold values (hierface's averaged over seeds, with the per-seed r_open).

    The fold's landmarks are emptied before training, so a model never sees the frames it is
    scored on, and the baselines are fitted on the model's own (training) frames.
    """
    configs = dict(configs or {"default": DEFAULT_TRAINING})
    if not configs:
        raise ConfigError("give at least one option set to cross-validate")
    for name in configs:
        check_option_set_name(name)
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ConfigError("give at least one seed")
    _check("same", options)
    video = Path(video)
    t0 = time.perf_counter()
    yield Progress("cross-validation", 0, 1, "probing the video and reading the landmarks")
    info, seq, _, _ = open_annotated_video(video, landmarks, None, range_error=ConfigError)
    folds = metrics.blocked_folds(seq.n_frames, n_folds)
    jobs = [(f, name, seed) for f in range(len(folds)) for name in configs for seed in seeds]
    UNITS = 100
    total = len(jobs) * UNITS
    per: dict[str, dict[str, list]] = {}          # method -> figure -> per fold (list of per-seed values)
    baselines_done = set()
    opening_cv = {name: np.full(seq.n_frames, np.nan) for name in configs}
    person_open = metrics.opening(seq.points) / metrics.iod(seq.points)
    stages: dict = {}                      # (fold, appearance settings) -> AppearanceStage, the current fold's

    def cached(inp: TrainingInput, cfg: TrainConfig, fold: int):
        key = (fold, appearance_settings(cfg))
        if key not in stages:
            for k in [k for k in stages if k[0] != fold]:
                del stages[k]              # one fold's stages in memory at a time (jobs go fold by fold)
            stages[key] = yield from train_appearance(inp, cfg)
        return (yield from train_from_appearance(stages[key], cfg))

    for j, (f, name, seed) in enumerate(jobs):
        train_idx, test_idx = folds[f]
        keep = np.zeros(seq.n_frames, bool)
        keep[train_idx] = True
        fold_seq = _masked(seq, keep)
        cfg = dataclasses.replace(configs[name], seed=seed)
        label = f"fold {f + 1}/{len(folds)}, {name}, seed {seed}"
        inp = TrainingInput(video, fold_seq, partial=True)
        work = trainer(inp, cfg) if trainer is not None else cached(inp, cfg, f)
        model = yield from _relabel(work,
                                    "cross-validation", j * UNITS, UNITS // 2, total, label + ", training",
                                    _TRAIN_STAGES)
        span = (int(test_idx[0]), int(test_idx[-1]) + 1)
        rep = yield from _relabel(evaluate_video(model, video, seq, frames=span, options=options, render=render,
                                                 trajectories=False),
                                  "cross-validation", j * UNITS + UNITS // 2, UNITS // 2, total, label + ", scoring",
                                  _SCORE_STAGES)
        figs = _fold_figures(rep)
        for method, values in figs.items():
            if method != "hierface":
                if (f, method) in baselines_done:
                    continue               # the same for every seed and option set: fitted on the same frames
                baselines_done.add((f, method))
                row = method
            else:
                row = name
            slot = per.setdefault(row, {})
            for k, v in values.items():
                folds_k = slot.setdefault(k, [[] for _ in folds])
                folds_k[f].append(v)
        if seed == seeds[0]:
            op = rep.data["series"]["opening"]["hierface"]
            opening_cv[name][span[0]:span[1]] = [np.nan if v is None else v for v in op]
        yield Progress("cross-validation", (j + 1) * UNITS, total, label)

    table: dict[str, dict] = {}
    kinds = dict(CV_FIGURES)
    for row, figs in per.items():
        out = {}
        for k, per_fold in figs.items():
            means = [None if all(v is None for v in vs) else float(np.mean([v for v in vs if v is not None]))
                     for vs in per_fold]
            out[k] = _summary(means, kinds.get(k, "high"))
            if row in configs and k == "r_open":
                out[k]["per_seed"] = [[_f(v) if v is not None else None for v in vs] for vs in per_fold]
        table[row] = out
    data = {
        "kind": "cross-validation",
        "input": {"video": video.name, "landmarks": None if isinstance(landmarks, LandmarkSequence)
                  else Path(landmarks).name, "n_frames": seq.n_frames,
                  "frames_with_landmarks": int(seq.present.sum()), "synthesis": _options_dict(options)},
        "n_folds": len(folds), "folds": [[int(t[0]), int(t[-1]) + 1] for _, t in folds], "seeds": seeds,
        "configs": {name: c.to_dict() for name, c in configs.items()},
        "option_sets": list(configs), "baselines": [m for m in CV_BASELINES
                                                    if m in table],
        "table": table,
        "series": {"opening": {"person": _series(person_open), **{n: _series(v) for n, v in opening_cv.items()}}},
        "figures": {"seconds": round(time.perf_counter() - t0, 1), "models_trained": len(jobs)},
        "notes": [f"{len(folds)} blocked folds x {len(seeds)} seed{'s' if len(seeds) != 1 else ''}; "
                  "each model trained on the other folds' frames "
                  "only; hierface's per-fold figures are the mean over seeds; baselines are fitted on the same "
                  "training frames"],
    }
    return Report.of(data)

