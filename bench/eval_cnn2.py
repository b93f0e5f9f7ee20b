"""5-fold blocked evaluation on the shared clip (METRICS.md), hierface against its baselines.

    .venv/bin/python bench/eval_cnn2.py [--seeds 0 1 2] [--choice hard|soft] [--projection paper|lstsq]
        [--smoothing 5] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

from threadpoolctl import threadpool_limits

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hierface_core.evaluation.evaluate import evaluate_folds  # noqa: E402
from hierface_core.speech_appearance.train import TrainConfig  # noqa: E402

DATA = ROOT.parent / "shared" / "data" / "cnn2"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--choice", default=None)
    ap.add_argument("--projection", default=None)
    ap.add_argument("--smoothing", type=int, default=None)
    ap.add_argument("--normalisation", default=None, choices=["none", "cmvn"])
    ap.add_argument("--k", type=int, nargs=3, metavar=("MIN", "MAX", "STEP"), help="k grid (default 40 80 10)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    if not DATA.exists():
        print(f"shared data not found at {DATA}", file=sys.stderr)
        return 2
    config = TrainConfig()
    cl = config.clusters
    if args.choice:
        cl = dataclasses.replace(cl, choice=args.choice)
    if args.projection:
        cl = dataclasses.replace(cl, projection=args.projection)
    if args.k:
        cl = dataclasses.replace(cl, k_min=args.k[0], k_max=args.k[1], k_step=args.k[2])
    config = dataclasses.replace(config, clusters=cl)
    if args.smoothing is not None:
        config = dataclasses.replace(config, smoothing=args.smoothing)
    if args.normalisation:
        config = dataclasses.replace(config, speaker_normalisation=args.normalisation)
    t = time.perf_counter()
    with threadpool_limits(1):
        report = evaluate_folds(DATA / "cnn2_train.mp4", DATA / "cnn2_train.landmarks.json",
                                seeds=args.seeds, config=config)
    report["config"] = config.to_dict()
    report["seconds"] = round(time.perf_counter() - t, 1)
    print(f"\n{'method':<15} {'r_open mean':>11} {'worst':>7} {'lip error':>9}   per fold")
    for name, m in report["methods"].items():
        folds = " ".join(f"{v:.3f}" for v in m["r_open_per_fold"])
        print(f"{name:<15} {m['r_open_mean']:>11.3f} {m['r_open_worst']:>7.3f} {m['lip_error_mean']:>9.4f}   {folds}")
    h = report["methods"]["hierface"]
    print(f"hierface beats nearest frame on {h['folds_beating_nearest_frame']} of {report['n_folds']} folds; "
          f"cluster jitter {h['jitter_mean']:.2f}; {report['seconds']} s")
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
