"""Other speakers: a model trained on the whole shared clip driven by the GRID clips of ``../shared/data/speech``
(three other speakers), each scored against that speaker's own mouth (``hierface evaluate --other-speaker``):
r_open for hierface and the baselines of the same run, speech distance and jitter.

    .venv/bin/python bench/eval_speakers.py [--model MODEL] [--choice hard|soft] [-o REPORTS_DIR]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
from _common import Row, require_data, trained_model

BENCH = Path(__file__).stem


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", type=Path, help="a model trained on the whole shared clip (default: train one)")
    ap.add_argument("--choice", choices=["hard", "soft"], help="override the model's cluster choice")
    ap.add_argument("-o", "--output", type=Path, help="write one report folder per clip into this folder")
    return ap


def measure(args: argparse.Namespace) -> list[Row]:
    data = require_data()
    from hierface_core.evaluation.evaluate import evaluate_video
    from hierface_core.evaluation.report import write_report
    from hierface_core.progress import run
    from hierface_core.speech_appearance.model import HierfaceModel
    from hierface_core.synthesis.animate import SynthOptions

    clips = sorted((data / "speech").glob("*.mpg"))
    options = SynthOptions(choice=args.choice) if args.choice else SynthOptions()
    rows, table = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        path = args.model or trained_model(Path(tmp), data)
        model = HierfaceModel.load(path)
        for clip in clips:
            rep = run(evaluate_video(model, clip, clip.with_suffix(".landmarks.json"), speaker="other",
                                     options=options, model_path=path))
            if args.output:
                write_report(rep, args.output / clip.stem)
            m, f = rep.data["methods"], rep.data["figures"]
            table[clip.name] = {"hierface": m["hierface"]["r_open"], "ridge": m["ridge"]["r_open"],
                                "nearest frame (cmvn)": m["nearest frame (cmvn)"]["r_open"],
                                "loudness": m["loudness"]["r_open"], "speech distance": f["speech_distance"],
                                "jitter": f["jitter"][f["mouth_node"]],
                                "amplitude": m["hierface"]["opening_amplitude"]}
    cols = ["hierface", "ridge", "nearest frame (cmvn)", "loudness", "amplitude", "speech distance", "jitter"]
    print(f"{'clip':<14}" + "".join(f"{c:>22}" for c in cols))
    for name, r in table.items():
        print(f"{name:<14}" + "".join(f"{(r[c] if r[c] is not None else float('nan')):>22.3f}" for c in cols))
    mean = {c: float(np.nanmean([np.nan if r[c] is None else r[c] for r in table.values()])) for c in cols}
    print(f"{'mean':<14}" + "".join(f"{mean[c]:>22.3f}" for c in cols))
    for name, r in table.items():
        rows.append(Row.of(BENCH, f"{name}: r_open", r["hierface"], "r"))
        rows.append(Row.of(BENCH, f"{name}: r_open minus loudness's", r["hierface"] - r["loudness"], "r", "> 0"))
    rows += [Row.of(BENCH, "mean r_open", mean["hierface"], "r", ">= 0.55"),
             Row.of(BENCH, "mean r_open, ridge baseline", mean["ridge"], "r"),
             Row.of(BENCH, "mean r_open, loudness baseline", mean["loudness"], "r"),
             Row.of(BENCH, "mean speech distance", mean["speech distance"], ""),
             Row.of(BENCH, "mean jitter (mouth)", mean["jitter"], "share")]
    return rows


def main() -> None:
    measure(parser().parse_args())


if __name__ == "__main__":
    main()
