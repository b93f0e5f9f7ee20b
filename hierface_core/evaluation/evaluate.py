"""Lip-sync evaluation by the definitions of METRICS.md, with its baselines in the same run.

* :func:`evaluate_folds`: blocked k-fold on one landmarked video (train on the other
  folds, score the held-out fold), hierface against mean shape, nearest frame, ridge and
  loudness, with several k-means seeds.
* :func:`evaluate_clips`: a model trained on one speaker driven by other speakers' clips,
  scored against each clip's own mouth opening (r_open only: their lips are not ours).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from hierface_core.evaluation import metrics
from hierface_core.files.audio import load_audio
from hierface_core.evaluation.baselines import MeanShapeBaseline, NearestFrameBaseline, RidgeBaseline, loudness_opening
from hierface_core.files.landmarks import LandmarkSequence, read_landmarks
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.progress import run
from hierface_core.speech.mfcc import frame_log_energy
from hierface_core.speech.normalisation import normalise
from hierface_core.synthesis.parent_approximation import merged_shapes
from hierface_core.synthesis.predict import speech_features, synthesize
from hierface_core.speech_appearance.train import TrainConfig, TrainingInput, train
from hierface_core.files.video import probe_video


@dataclass(frozen=True)
class FoldScores:
    r_open: float
    lip_error: float
    jitter: float = float("nan")


def _score(Q: np.ndarray, P: np.ndarray) -> FoldScores:
    return FoldScores(metrics.r_open(Q, P), metrics.lip_error(Q, P))


def evaluate_folds(video: Path, landmarks: Path, *, n_folds: int = 5, seeds: Sequence[int] = (0, 1, 2),
                   config: TrainConfig = TrainConfig(), synth_options: dict | None = None,
                   log: Callable[[str], None] = print) -> dict:
    """Blocked k-fold evaluation; returns a JSON-ready report.

    Every method sees the same folds; hierface is trained once per fold and seed
    (``config.seed`` replaced), its r_open and lip error averaged over seeds per fold.
    """
    synth_options = synth_options or {}
    seq = read_landmarks(landmarks)
    info = probe_video(video)
    audio = load_audio(video)
    feats = config.mfcc.features(audio, n_frames=info.n_frames).astype(np.float64)
    energy = frame_log_energy(audio.samples, audio.rate, fps=config.fps, n_frames=info.n_frames)
    P = seq.points
    folds = metrics.blocked_folds(seq.n_frames, n_folds)
    methods = ("hierface", "mean shape", "nearest frame", "ridge", "loudness")
    per_fold = {m: {"r_open": [], "lip_error": []} for m in methods}
    per_fold["hierface"]["jitter"] = []
    per_fold["hierface"]["per_seed_r_open"] = []
    for f, (train_idx, test_idx) in enumerate(folds):
        train_idx = train_idx[seq.present[train_idx]]
        Pt = P[test_idx]
        # Baselines.
        ms = MeanShapeBaseline().fit(P[train_idx]).predict(len(test_idx))
        nf = NearestFrameBaseline().fit(feats[train_idx], P[train_idx]).predict(feats[test_idx])
        rg = RidgeBaseline().fit(feats[train_idx], P[train_idx], segments=_segments(train_idx)
                                 ).predict(feats[test_idx])
        for name, Q in (("mean shape", ms), ("nearest frame", nf), ("ridge", rg)):
            s = _score(Q, Pt)
            per_fold[name]["r_open"].append(s.r_open)
            per_fold[name]["lip_error"].append(s.lip_error)
        per_fold["loudness"]["r_open"].append(
            metrics.lagged_correlation(loudness_opening(energy[test_idx]), metrics.opening(Pt)))
        per_fold["loudness"]["lip_error"].append(float("nan"))
        # hierface, one model per seed.
        mask = np.zeros(seq.n_frames, bool)
        mask[train_idx] = True
        fold_seq = _keep_frames(seq, mask)
        r_seeds, l_seeds, j_seeds = [], [], []
        for seed in seeds:
            cfg = dataclasses.replace(config, seed=int(seed))
            model = run(train(TrainingInput(Path(video), fold_seq), cfg))
            res = synthesize(model, _model_features(model, feats[test_idx]), **synth_options)
            Q = merged_shapes(model, res.params)
            s = _score(Q, Pt)
            r_seeds.append(s.r_open)
            l_seeds.append(s.lip_error)
            j_seeds.append(metrics.jitter(res.clusters[model.hierarchy.nodes[-1].name]))
        per_fold["hierface"]["r_open"].append(float(np.mean(r_seeds)))
        per_fold["hierface"]["lip_error"].append(float(np.mean(l_seeds)))
        per_fold["hierface"]["jitter"].append(float(np.mean(j_seeds)))
        per_fold["hierface"]["per_seed_r_open"].append([float(v) for v in r_seeds])
        log(f"fold {f} ({test_idx[0]}-{test_idx[-1]}): " + ", ".join(
            f"{m} {per_fold[m]['r_open'][-1]:.3f}" for m in methods))
    report = {"n_folds": n_folds, "seeds": list(seeds), "methods": {}}
    for m in methods:
        r = metrics.summarise_folds(per_fold[m]["r_open"])
        le = per_fold[m]["lip_error"]
        report["methods"][m] = {
            "r_open_mean": r["mean"], "r_open_worst": r["worst"], "r_open_per_fold": r["per_fold"],
            "lip_error_mean": float(np.mean(le)) if np.isfinite(le).all() else float("nan"),
        }
    h = report["methods"]["hierface"]
    h["jitter_mean"] = float(np.mean(per_fold["hierface"]["jitter"]))
    h["r_open_per_seed"] = per_fold["hierface"]["per_seed_r_open"]
    nf = report["methods"]["nearest frame"]["r_open_per_fold"]
    h["folds_beating_nearest_frame"] = int(sum(a > b for a, b in zip(h["r_open_per_fold"], nf)))
    return report


def _model_features(model: HierfaceModel, feats: np.ndarray) -> np.ndarray:
    return normalise(feats, model.speaker_normalisation)


def _segments(idx: np.ndarray) -> np.ndarray:
    return np.concatenate([[0], np.cumsum(np.diff(idx) != 1)])


def _keep_frames(seq: LandmarkSequence, mask: np.ndarray) -> LandmarkSequence:
    pts = seq.points.copy()
    pts[~mask] = np.nan
    states = tuple(s if k else "empty" for s, k in zip(seq.states, mask))
    return LandmarkSequence(pts, states, seq.image_size, seq.fps, seq.video, seq.provenance)


def evaluate_clips(model: HierfaceModel, clips: Sequence[tuple[Path, Path]], *,
                   train_features: np.ndarray | None = None, train_shapes: np.ndarray | None = None,
                   synth_options: dict | None = None) -> dict:
    """Drive ``model`` with each clip's audio; r_open against the clip's own landmarks.

    With ``train_features``/``train_shapes`` (the model's training data), the nearest-frame
    (with and without CMVN) and ridge baselines are scored in the same run.
    """
    synth_options = synth_options or {}
    out = {}
    baselines = {}
    if train_features is not None:
        baselines = {
            "nearest frame": NearestFrameBaseline().fit(train_features, train_shapes),
            "nearest frame (cmvn)": NearestFrameBaseline(cmvn=True).fit(train_features, train_shapes),
            "ridge": RidgeBaseline().fit(train_features, train_shapes),
        }
    for clip, lm in clips:
        seq = read_landmarks(lm)
        audio = load_audio(clip)
        n = seq.n_frames
        feats_raw = model.mfcc.features(audio, n_frames=n).astype(np.float64)
        res = synthesize(model, speech_features(model, audio, n_frames=n), **synth_options)
        Q = merged_shapes(model, res.params)
        row = {"hierface": metrics.r_open(Q, seq.points)}
        for name, b in baselines.items():
            row[name] = metrics.r_open(b.predict(feats_raw), seq.points)
        energy = frame_log_energy(audio.samples, audio.rate, n_frames=n)
        row["loudness"] = metrics.lagged_correlation(loudness_opening(energy), metrics.opening(seq.points))
        out[Path(clip).name] = row
    return out
