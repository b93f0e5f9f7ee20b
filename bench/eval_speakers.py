"""New speakers: a model trained on the whole shared clip driven by other speakers' clips (GRID), each scored
against that speaker's own mouth opening (r_open; METRICS.md), with the baselines in the same run.

    .venv/bin/python bench/eval_speakers.py [--model MODEL] [--choice hard soft] [--normalisation none cmvn]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from _common import require_data, trained_model


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", type=Path)
    ap.add_argument("--choice", nargs="+", default=["hard", "soft"])
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    data = require_data()
    from hierface_core.evaluation.evaluate import evaluate_clips
    from hierface_core.files.landmarks import read_landmarks
    from hierface_core.speech_appearance.model import HierfaceModel
    from hierface_core.files.audio import load_audio

    clips = sorted((p, p.with_suffix(".landmarks.json")) for p in (data / "speech").glob("*.mpg"))
    video, lm = data / "cnn2" / "cnn2_train.mp4", data / "cnn2" / "cnn2_train.landmarks.json"
    with tempfile.TemporaryDirectory() as tmp:
        path = args.model or trained_model(Path(tmp), data)
        model = HierfaceModel.load(path)
        with threadpool_limits(1):
            P = read_landmarks(lm).points
            feats = model.mfcc.features(load_audio(video), n_frames=len(P)).astype(np.float64)
            results = {}
            for choice in args.choice:
                results[choice] = evaluate_clips(model, clips, train_features=feats, train_shapes=P,
                                                 synth_options={"choice": choice})
    names = [p.name for p, _ in clips]
    methods = ["hierface (" + c + ")" for c in args.choice] + ["nearest frame", "nearest frame (cmvn)", "ridge",
                                                                "loudness"]
    table = {}
    for n in names:
        row = {f"hierface ({c})": results[c][n]["hierface"] for c in args.choice}
        first = results[args.choice[0]][n]
        row.update({k: first[k] for k in ("nearest frame", "nearest frame (cmvn)", "ridge", "loudness")})
        table[n] = row
    print(f"{'clip':<12}" + "".join(f"{m:>22}" for m in methods))
    for n in names:
        print(f"{n:<12}" + "".join(f"{table[n][m]:>22.3f}" for m in methods))
    print(f"{'mean':<12}" + "".join(f"{np.mean([table[n][m] for n in names]):>22.3f}" for m in methods))
    if args.json:
        args.json.write_text(json.dumps(table, indent=1))


if __name__ == "__main__":
    main()
