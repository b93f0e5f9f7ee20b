"""Seam step (METRICS.md) at the mouth node's boundary in synthesized video, with parent-approximation and,
in the same run, with the child pasted without it (section 5's "obvious approach"). Target: <= 1.5.

The boundary is the mouth node's outer mesh edge (its margin ring) placed on each frame's landmarks: the
synthesized ones in the output, the reference ones in the training frames.

    .venv/bin/python bench/seam_step.py [--model MODEL] [--audio AUDIO] [--frames 200]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from _common import require_data, trained_model


def boundary(model, shapes: np.ndarray) -> np.ndarray:
    """The mouth node's outer boundary polygon ``(T, m, 2)`` for root shapes ``(T, 82, 2)``."""
    from hierface_core.appearance.hierarchy import with_ring

    node = model.nodes["mouth"]
    pts = shapes[:, node.spec.points]
    mesh = with_ring(pts, node.outline, node.spec.margin)
    return mesh[:, len(node.spec.points):] if node.spec.margin > 0 else pts[:, node.outline]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", type=Path)
    ap.add_argument("--audio", type=Path)
    ap.add_argument("--frames", type=int, default=200)
    args = ap.parse_args()
    data = require_data()
    from hierface_core.evaluation import metrics
    from hierface_core.files.audio import load_audio
    from hierface_core.appearance.colour import bgr_to_luma
    from hierface_core.files.landmarks import read_landmarks
    from hierface_core.speech_appearance.model import HierfaceModel
    from hierface_core.synthesis.render import FrameRenderer
    from hierface_core.synthesis.predict import speech_features, synthesize
    from hierface_core.files.video import iter_frames

    video, lm = data / "cnn2" / "cnn2_train.mp4", data / "cnn2" / "cnn2_train.landmarks.json"
    audio_path = args.audio or data / "speech" / "codec2_speech_orig_16k.wav"
    with tempfile.TemporaryDirectory() as tmp, threadpool_limits(1):
        path = args.model or trained_model(Path(tmp), data)
        model = HierfaceModel.load(path)
        audio = load_audio(audio_path)
        res = synthesize(model, speech_features(model, audio))
        n = min(args.frames, res.n_frames)
        params = {k: v[:n] for k, v in res.params.items()}
        figures = {}
        for label, pa in (("parent-approximation", True), ("plain paste", False)):
            renderer = FrameRenderer(model, parent_approximation=pa)
            out = renderer.render(params)
            luma = [bgr_to_luma(f) for f in out.frames]
            figures[label] = (metrics.ring_step(luma, boundary(model, out.shapes)), out)
        P = read_landmarks(lm).points
        train_idx = np.linspace(0, len(P) - 1, n).astype(int)
        wanted = set(train_idx.tolist())
        train_luma = [bgr_to_luma(f) for i, f in enumerate(iter_frames(video)) if i in wanted]
        ref = metrics.ring_step(train_luma, boundary(model, P[train_idx]))
    print(f"mouth boundary, {n} synthesized frames from {audio_path.name}, {len(train_luma)} training frames")
    print(f"  training frames: mean |inner - outer ring| = {ref:.2f} grey levels")
    for label, (step, _) in figures.items():
        print(f"  {label:<22}: {step:.2f} grey levels -> seam step {step / ref:.2f} (target <= 1.5)")


if __name__ == "__main__":
    main()
