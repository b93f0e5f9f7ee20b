"""The cross-validated evaluation of METRICS.md on the shared clip: ``hierface evaluate --cv`` as a benchmark.

5 blocked folds of 150 frames x 3 seeds, a model per fold and seed trained on the other 600 frames, scored on
its own fold, with the baselines fitted on the same frames (hierface_core.evaluation.evaluate.cross_validate,
the command's own call). Prints the table and returns the headline figures with the lip-sync targets.

    .venv/bin/python bench/eval_cnn2.py [--seeds 0,1,2] [--folds 5] [--no-render]
        [--compare "NAME: TRAIN OPTIONS" ...] [-o REPORT_DIR]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from _common import Row, require_data

BENCH = Path(__file__).stem


def parser() -> argparse.ArgumentParser:
    from hierface_core.cli import _add_train_options, _seeds

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=_seeds, default=[0, 1, 2])
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--no-render", action="store_true", help="skip mouth sharpness and seam step (faster)")
    ap.add_argument("--compare", action="append", default=[], metavar="\"NAME: OPTIONS\"")
    ap.add_argument("-o", "--output", type=Path, help="also write the report folder")
    _add_train_options(ap)
    return ap


def measure(args: argparse.Namespace) -> list[Row]:
    data = require_data()
    import sys

    from hierface_core.cli import _compare_sets
    from hierface_core.evaluation.evaluate import cross_validate
    from hierface_core.evaluation.report import write_report
    from hierface_core.evaluation.report_text import summary_lines
    from hierface_core.evaluation.targets import TARGETS
    from hierface_core.progress import ConsoleProgress, run

    cnn2 = data / "cnn2"
    configs = _compare_sets(args, args.compare)
    t = time.perf_counter()
    report = run(cross_validate(cnn2 / "cnn2_train.mp4", cnn2 / "cnn2_train.landmarks.json", n_folds=args.folds,
                                seeds=args.seeds, configs=configs, render=not args.no_render),
                 ConsoleProgress(sys.stderr, interval=30))
    seconds = time.perf_counter() - t
    if args.output:
        write_report(report, args.output)
    d = report.data
    print(f"{args.folds} blocked folds x seeds {args.seeds} on cnn2_train.mp4, {len(configs)} option set(s), "
          f"{seconds:.0f} s")
    for line in summary_lines(d):
        print("  " + line)
    rows = []
    table = d["table"]
    nan = float("nan")

    def v(row, k, s="mean"):
        x = (table.get(row, {}).get(k) or {}).get(s)
        return nan if x is None else x

    for name in d["option_sets"]:
        rows += [Row.of(BENCH, f"{name}: r_open mean", v(name, "r_open"), "r", TARGETS["r_open"].text),
                 Row.of(BENCH, f"{name}: r_open worst fold", v(name, "r_open", "worst"), "r",
                        TARGETS["r_open_worst"].text),
                 Row.of(BENCH, f"{name}: lip error mean", v(name, "lip_error"), "IOD"),
                 Row.of(BENCH, f"{name}: opening amplitude mean", v(name, "opening_amplitude"), "x",
                        TARGETS["opening_amplitude"].text)]
        if not args.no_render:
            rows += [Row.of(BENCH, f"{name}: mouth sharpness mean", v(name, "mouth_sharpness"), "x",
                            TARGETS["mouth_sharpness"].text),
                     Row.of(BENCH, f"{name}: seam step (mouth) mean", v(name, "seam_step_mouth"), "x",
                            TARGETS["seam_step"].text),
                     Row.of(BENCH, f"{name}: seam step (face) mean", v(name, "seam_step_face"), "x",
                            TARGETS["seam_step"].text)]
        rows.append(Row.of(BENCH, f"{name}: r_open / ridge's", v(name, "r_open") / v("ridge", "r_open"), "x", ">= 1"))
    for b in ("ridge", "nearest frame", "loudness"):
        rows.append(Row.of(BENCH, f"{b} baseline: r_open mean", v(b, "r_open"), "r"))
    rows.append(Row.of(BENCH, "models trained and scored", d["figures"]["models_trained"], "models"))
    return rows


def main() -> None:
    measure(parser().parse_args())


if __name__ == "__main__":
    main()
