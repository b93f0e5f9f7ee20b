"""Training on all 750 frames of the shared clip: wall time (median of runs) and peak memory.

Each run is a fresh `hierface train` process (so peak RSS is that of one training), run side by side with
the `hierface info` of its model. Targets: <= 60 s and <= 1 GB. For scale (quoted from the issue, not measured
here): menpofit 0.7.1 builds a single holistic AAM of these frames, no speech model, in 17-23 s at 2.1 GB.

    .venv/bin/python bench/bench_train.py [--runs 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import Row, require_data

BENCH = Path(__file__).stem


def _run(cmd: list[str]) -> tuple[float, float]:
    """Wall seconds and peak RSS (MB) of one child process."""
    t = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, ru_status, ru = os.wait4(proc.pid, 0)
    dt = time.perf_counter() - t
    if os.waitstatus_to_exitcode(ru_status) != 0:
        raise SystemExit(f"failed: {' '.join(cmd)}\n{proc.stderr.read().decode()}")
    return dt, ru.ru_maxrss / 1024


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    return ap


def measure(args: argparse.Namespace) -> list[Row]:
    """``args.runs`` fresh ``hierface train`` processes and one ``hierface info``; prints the script's report."""
    data = require_data() / "cnn2"
    exe = str(Path(sys.executable).with_name("hierface"))
    times, peaks, sizes = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        model = Path(tmp) / "model"
        for _ in range(args.runs):
            dt, peak = _run([exe, "train", str(data / "cnn2_train.mp4"), "--landmarks",
                             str(data / "cnn2_train.landmarks.json"), "-o", str(model)])
            times.append(dt)
            peaks.append(peak)
            sizes.append(sum(p.stat().st_size for p in model.rglob("*") if p.is_file()) / 1e6)
        dt_info, _ = _run([exe, "info", str(model)])
    med, peak = statistics.median(times), max(peaks)
    print(f"hierface train, 750 frames of 512x512, {args.runs} runs (one process each, BLAS threads pinned to 1)")
    print(f"  wall time   median {med:6.1f} s  (runs: {', '.join(f'{t:.1f}' for t in times)})  "
          f"target 60 s -> {med / 60:.2f} of the budget")
    print(f"  peak memory max    {peak:6.0f} MB  target 1024 MB -> {peak / 1024:.2f} of the budget")
    print(f"  model size         {statistics.median(sizes):6.1f} MB on disk (menpofit's AAM pickle: 63 MB)")
    print(f"  hierface info      {dt_info:6.2f} s")
    return [Row.of(BENCH, "train wall time (median of runs)", med, "s", "<= 60"),
            Row.of(BENCH, "train peak memory (max of runs)", peak, "MB", "<= 1024"),
            Row.of(BENCH, "model size on disk", statistics.median(sizes), "MB"),
            Row.of(BENCH, "hierface info wall time", dt_info, "s")]


def main() -> None:
    measure(parser().parse_args())


if __name__ == "__main__":
    main()
