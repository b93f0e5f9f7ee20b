"""Shared helpers of the benchmark scripts: data paths, thread limits, interleaved timing."""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
DATA = ROOT.parent / "shared" / "data"


def require_data() -> Path:
    if not (DATA / "cnn2" / "cnn2_train.mp4").exists():
        raise SystemExit(f"shared data not found at {DATA}; this benchmark needs the real recordings")
    return DATA


def interleaved(fns: dict[str, Callable[[], object]], repeats: int) -> dict[str, list[float]]:
    """Time each function ``repeats`` times, alternating between them (fair on a noisy machine)."""
    times = {k: [] for k in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            t = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t)
    return times


def median_ms(ts: list[float]) -> float:
    return 1e3 * statistics.median(ts)


def trained_model(folder: Path, data: Path) -> Path:
    """Train a model on the whole shared clip into ``folder / "model"`` (quietly) and return its path."""
    import subprocess

    path = Path(folder) / "model"
    subprocess.run([str(Path(sys.executable).with_name("hierface")), "train", str(data / "cnn2" / "cnn2_train.mp4"),
                    "--landmarks", str(data / "cnn2" / "cnn2_train.landmarks.json"), "-o", str(path)],
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return path
