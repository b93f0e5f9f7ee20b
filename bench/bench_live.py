"""Live animation's processing cost: from an audio block to a rendered frame, on the shared clip's model.

Pushes real speech (another speaker's: the GRID clips and codec2 recordings of ../shared/data/speech, never
the training clip) through :class:`hierface_core.synthesis.live.LiveAnimator` in 20 ms blocks, as a microphone
delivers them, and times each push that completes a frame. Sizes 256x256 and 512x512, measured side by side
(the blocks alternate between the two animators). Also: frames out against the audio's length (none may be
missing), and the resident memory growth over ``--minutes`` of streamed audio (the speech looped).

To read the tail on a shared machine, two more figures: the garbage collections that ran inside the timed
pushes, and a fixed reference workload (about 2 ms of single-threaded numpy) timed between the pushes, whose
p99 over its median is the machine's own noise in the same minute.

Targets (live mode): processing p99 <= 10 ms per frame at 512x512; memory growth <= 20 MB over 5 minutes.

    .venv/bin/python bench/bench_live.py [--model MODEL] [--minutes 5] [--lag 0]
"""

from __future__ import annotations

import argparse
import gc
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import Row, require_data, rss_mb, shared_speech, trained_model
from threadpoolctl import threadpool_limits

BENCH = Path(__file__).stem
TARGET_P99_MS = 10.0
TARGET_GROWTH_MB = 20.0


class _GcPauses:
    """A ``gc.callbacks`` hook: (generation, seconds) of every collection that runs while :attr:`active`."""

    def __init__(self):
        self.active = False
        self.pauses: list[tuple[int, float]] = []
        self._start = 0.0

    def __call__(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._start = time.perf_counter()
        elif self.active:
            self.pauses.append((info["generation"], time.perf_counter() - self._start))


def _reference_workload():
    """A fixed job of about 2 ms on one thread (20 products of a 3 MB float32 matrix with a vector)."""
    rng = np.random.default_rng(0)
    m = rng.standard_normal((4000, 188)).astype(np.float32)
    v = rng.standard_normal(188).astype(np.float32)

    def run():
        for _ in range(20):
            m @ v
    return run


def _speech(data: Path, rate: int = 16000) -> np.ndarray:
    return np.concatenate(shared_speech(rate, ("*.mpg", "codec2_*.wav"), data)).astype(np.float32)


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, help="a trained model (default: train one on the shared clip)")
    ap.add_argument("--minutes", type=float, default=5.0, help="audio streamed for the memory figure")
    ap.add_argument("--lag", type=int, default=0, help="frames of smoothing look-ahead")
    return ap


def measure(args: argparse.Namespace) -> list[Row]:
    """The pushes at both sizes side by side, then the memory over ``args.minutes``; prints the script's report."""
    data = require_data()
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from hierface_core.speech_appearance.model import HierfaceModel
    from hierface_core.synthesis.live import LiveAnimator

    with tempfile.TemporaryDirectory() as tmp, threadpool_limits(1):
        path = args.model or trained_model(Path(tmp), data)
        model = HierfaceModel.load(path)
        rate = 16000
        speech = _speech(data, rate)
        block = rate // 50                      # 20 ms, as a microphone callback delivers
        sizes = {256: (256, 256), 512: (512, 512)}
        live = {k: LiveAnimator(model, rate, size=s, lag=args.lag) for k, s in sizes.items()}
        times = {k: [] for k in sizes}
        n_frames = {k: 0 for k in sizes}
        reference, reference_times = _reference_workload(), []
        gc_log = _GcPauses()
        gc.callbacks.append(gc_log)
        for i in range(0, len(speech), block):   # one pass over the speech, both sizes side by side
            for k, anim in live.items():
                gc_log.active = True
                t = time.perf_counter()
                out = anim.push(speech[i:i + block])
                dt = time.perf_counter() - t
                gc_log.active = False
                if out:
                    times[k].append(dt / len(out))
                    n_frames[k] += len(out)
            if i // block % 2:                  # every other block: one frame's worth of audio
                t = time.perf_counter()
                reference()
                reference_times.append(time.perf_counter() - t)
        gc.callbacks.remove(gc_log)
        seconds = len(speech) / rate
        print(f"model {path.name}: {model.image_size[0]}x{model.image_size[1]} training video, "
              f"{seconds:.1f} s of other speakers' speech in 20 ms blocks, lag {args.lag}, BLAS 1 thread")
        print(f"{'size':>8} {'frames':>7} {'expected':>8} {'median ms':>10} {'p99 ms':>8} {'max ms':>8}")
        for k in sizes:
            t = np.array(times[k]) * 1e3
            print(f"{k:>5}x{k:<3} {n_frames[k]:>6} {int(seconds * model.fps):>8} {np.median(t):>10.2f} "
                  f"{np.percentile(t, 99):>8.2f} {t.max():>8.2f}")
        p99 = float(np.percentile(np.array(times[512]) * 1e3, 99))
        ratio = np.median(times[512]) / np.median(times[256])
        print(f"512 / 256 median ratio {ratio:.2f}; target p99 <= {TARGET_P99_MS:.0f} ms at 512x512: "
              f"{'met' if p99 <= TARGET_P99_MS else 'MISSED'} ({p99:.2f} ms)")
        ref = np.array(reference_times) * 1e3
        print(f"machine noise: the fixed reference workload between the pushes, median {np.median(ref):.2f} ms, "
              f"p99 {np.percentile(ref, 99):.2f} ms (p99 / median {np.percentile(ref, 99) / np.median(ref):.2f})")
        pauses = np.array([s for _, s in gc_log.pauses]) * 1e3
        full = sum(1 for g, _ in gc_log.pauses if g == 2)
        print(f"garbage collections inside the timed pushes: {len(pauses)} ({full} full), "
              f"longest {pauses.max() if len(pauses) else 0:.2f} ms, total {pauses.sum():.1f} ms")

        # memory over a long stream (512x512): RSS after warm-up against RSS at the end
        anim = LiveAnimator(model, rate, size=sizes[512], lag=args.lag)
        total = int(args.minutes * 60 * rate)
        warm_up = min(20 * rate, total // 2)     # 20 s, or half a shorter stream
        pushed, rss0, t0 = 0, None, time.perf_counter()
        while pushed < total:
            for i in range(0, len(speech), block):
                anim.push(speech[i:i + block])
                pushed += block
                if rss0 is None and pushed >= warm_up:
                    rss0 = rss_mb()
                if pushed >= total:
                    break
        rss1 = rss_mb()
        growth = rss1 - rss0
        print(f"memory: {args.minutes:g} min of audio streamed in {time.perf_counter() - t0:.0f} s, RSS "
              f"{rss0:.0f} MB after {warm_up / rate:.0f} s -> {rss1:.0f} MB at the end: growth {growth:+.1f} MB "
              f"(target <= {TARGET_GROWTH_MB:.0f} MB: {'met' if growth <= TARGET_GROWTH_MB else 'MISSED'})")
        expected = int(seconds * model.fps)
        rows = []
        for k in sizes:
            t = np.array(times[k]) * 1e3
            rows += [Row.of(BENCH, f"{k}x{k} processing median", np.median(t), "ms/frame"),
                     Row.of(BENCH, f"{k}x{k} processing p99", np.percentile(t, 99), "ms/frame",
                            f"<= {TARGET_P99_MS:g}" if k == 512 else ""),
                     Row.of(BENCH, f"{k}x{k} frames missing (expected - out)", expected - n_frames[k], "frames")]
        return rows + [
            Row.of(BENCH, "ratio 512 / 256 median", ratio, "x"),
            Row.of(BENCH, "machine noise: reference workload p99 / median",
                   np.percentile(ref, 99) / np.median(ref), "x"),
            Row.of(BENCH, "garbage collections inside the timed pushes", len(pauses), "collections"),
            Row.of(BENCH, f"memory growth over {args.minutes:g} min at 512x512", growth, "MB",
                   f"<= {TARGET_GROWTH_MB:g}")]


def main() -> int:
    measure(parser().parse_args())
    return 0


if __name__ == "__main__":
    sys.exit(main())
