"""The cross-validated evaluation of METRICS.md on the trained speakers, both in one table: ``hierface evaluate
--cv`` as a benchmark.

For each speaker (``../shared/data/cnn2`` and ``macron``): 5 blocked folds of 150 frames x 3 seeds, a model per
fold and seed trained on the other 600 frames, scored on its own fold, with the baselines fitted on the same frames
(hierface_core.evaluation.evaluate.cross_validate, the command's own call). Prints each speaker's table and returns
the headline figures with the lip-sync targets, a row per speaker and figure.

    .venv/bin/python bench/eval_cv.py [--speakers cnn2,macron] [--seeds 0,1,2] [--folds 5] [--no-render]
        [--compare "NAME: TRAIN OPTIONS" ...] [-o REPORTS_DIR]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from _common import Row, require_data

BENCH = Path(__file__).stem
#: The trained speakers of ../shared/data, each with NAME/NAME_train.mp4 and its landmarks.
SPEAKERS = ("cnn2", "macron")


def parser() -> argparse.ArgumentParser:
    from hierface_core.cli import _add_train_options, _seeds

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=_seeds, default=[0, 1, 2])
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--no-render", action="store_true", help="skip mouth sharpness and seam step (faster)")
    ap.add_argument("--compare", action="append", default=[], metavar="\"NAME: OPTIONS\"")
    ap.add_argument("--speakers", type=lambda t: [w for w in t.split(",") if w], default=list(SPEAKERS),
                    help="the trained speakers to evaluate, comma-separated (default: " + ",".join(SPEAKERS) + ")")
    ap.add_argument("-o", "--output", type=Path, help="also write a report folder per speaker into this folder")
    _add_train_options(ap)
    return ap


def measure(args: argparse.Namespace) -> list[Row]:
    data = require_data()
    import sys

    from hierface_core.cli import _compare_sets
    from hierface_core.evaluation.evaluate import cross_validate
    from hierface_core.evaluation.report import write_report
    from hierface_core.evaluation.report_text import summary_lines
    from hierface_core.progress import ConsoleProgress, run

    configs = _compare_sets(args, args.compare)
    rows = []
    for speaker in args.speakers:
        if speaker not in SPEAKERS:
            raise SystemExit(f"unknown speaker {speaker!r}; the trained speakers are {', '.join(SPEAKERS)}")
        folder = data / speaker
        t = time.perf_counter()
        report = run(cross_validate(folder / f"{speaker}_train.mp4", folder / f"{speaker}_train.landmarks.json",
                                    n_folds=args.folds, seeds=args.seeds, configs=configs,
                                    render=not args.no_render),
                     ConsoleProgress(sys.stderr, interval=30))
        seconds = time.perf_counter() - t
        if args.output:
            write_report(report, args.output / speaker)
        d = report.data
        print(f"{speaker}: {args.folds} blocked folds x seeds {args.seeds}, {len(configs)} option set(s), "
              f"{seconds:.0f} s")
        for line in summary_lines(d):
            print("  " + line)
        rows += _rows(speaker, d, render=not args.no_render)
    return rows


def _rows(speaker: str, d: dict, *, render: bool) -> list[Row]:
    """The headline figures of one speaker's cross-validation, with their targets (evaluation/targets.py)."""
    from hierface_core.evaluation.targets import TARGETS

    table, nan, rows = d["table"], float("nan"), []

    def v(row, k, s="mean"):
        x = (table.get(row, {}).get(k) or {}).get(s)
        return nan if x is None else x

    for name in d["option_sets"]:
        at = f"{speaker} {name}"
        rows += [Row.of(BENCH, f"{at}: r_open mean", v(name, "r_open"), "r", TARGETS["r_open"].text),
                 Row.of(BENCH, f"{at}: r_open worst fold", v(name, "r_open", "worst"), "r",
                        TARGETS["r_open_worst"].text),
                 Row.of(BENCH, f"{at}: lip error mean", v(name, "lip_error"), "IOD"),
                 Row.of(BENCH, f"{at}: opening amplitude mean", v(name, "opening_amplitude"), "x",
                        TARGETS["opening_amplitude"].text)]
        if render:
            rows += [Row.of(BENCH, f"{at}: mouth sharpness mean", v(name, "mouth_sharpness"), "x",
                            TARGETS["mouth_sharpness"].text),
                     Row.of(BENCH, f"{at}: seam step (mouth) mean", v(name, "seam_step_mouth"), "x",
                            TARGETS["seam_step"].text),
                     Row.of(BENCH, f"{at}: seam step (face) mean", v(name, "seam_step_face"), "x",
                            TARGETS["seam_step"].text)]
        rows.append(Row.of(BENCH, f"{at}: r_open / ridge's", v(name, "r_open") / v("ridge", "r_open"), "x", ">= 1"))
    for b in ("ridge", "nearest frame", "loudness"):
        rows.append(Row.of(BENCH, f"{speaker} {b} baseline: r_open mean", v(b, "r_open"), "r"))
    rows.append(Row.of(BENCH, f"{speaker}: models trained and scored", d["figures"]["models_trained"], "models"))
    return rows


def main() -> None:
    measure(parser().parse_args())


if __name__ == "__main__":
    main()
