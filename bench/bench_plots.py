"""How fast the report's figures draw and how fast a command line refuses a bad option (no work done).

The report's trajectories are long (a 2-minute clip is 3,000 frames a series; a cross-validation's pooled
series 10,000): ``line_plot`` of 10,000 points in three styles, against 1,000 points. And ``hierface evaluate``
/ ``hierface train`` refusing an option, against ``hierface --help`` (the interpreter and the imports alone): a
refusal costs no more than starting the program.

    .venv/bin/python bench/bench_plots.py [--repeats 7]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np
from _common import Row, interleaved, median_ms

BENCH = Path(__file__).stem


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    return ap


def measure(args: argparse.Namespace) -> list[Row]:
    from hierface_core.evaluation.plots import Series, line_plot

    rng = np.random.default_rng(0)

    def series(n):
        y = np.cumsum(rng.normal(size=n))
        y[::50] = np.nan
        return [Series("a", y), Series("b", y + 5, style="dashed"), Series("c", y - 5, style="points")]

    big, small = series(10_000), series(1_000)
    line_plot(small)                                   # warm-up (font, palette)
    plots = interleaved({"10k": lambda: line_plot(big), "1k": lambda: line_plot(small)}, args.repeats)
    exe = str(Path(sys.executable).with_name("hierface"))

    def cli(*argv):
        return lambda: subprocess.run([exe, *argv], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    runs = interleaved({"help": cli("--help"),
                        "evaluate": cli("evaluate", "MODEL", "CLIP", "--variance", "0.9", "-o", "/nonexistent/r"),
                        "train": cli("train", "VIDEO", "--landmarks", "L.json", "--starts", "0",
                                     "-o", "/nonexistent/m")}, args.repeats)
    p10, p1 = median_ms(plots["10k"]), median_ms(plots["1k"])
    h, e, t = (median_ms(runs[k]) for k in ("help", "evaluate", "train"))
    print(f"line_plot, three series (line, dashed, points) with gaps, {args.repeats} runs each, interleaved")
    print(f"  10,000 points: median {p10:7.1f} ms    1,000 points: median {p1:7.1f} ms    ratio {p10 / p1:.1f}x")
    print(f"command line, {args.repeats} runs each, interleaved")
    print(f"  hierface --help                 : median {h:7.0f} ms")
    print(f"  hierface evaluate ... --variance: median {e:7.0f} ms   ratio to --help {e / h:.2f}x")
    print(f"  hierface train ... --starts 0   : median {t:7.0f} ms   ratio to --help {t / h:.2f}x")
    return [Row.of(BENCH, "line_plot 10k points median", p10, "ms", "<= 2000"),
            Row.of(BENCH, "line_plot 1k points median", p1, "ms"),
            Row.of(BENCH, "ratio 10k / 1k", p10 / p1, "x"),
            Row.of(BENCH, "hierface --help median", h, "ms"),
            Row.of(BENCH, "evaluate refusal median", e, "ms", "<= 5000"),
            Row.of(BENCH, "train refusal median", t, "ms", "<= 5000"),
            Row.of(BENCH, "ratio evaluate refusal / --help", e / h, "x", "<= 1.5")]


def main() -> None:
    measure(parser().parse_args())


if __name__ == "__main__":
    main()
