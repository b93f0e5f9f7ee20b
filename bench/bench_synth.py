"""`hierface synth` as a whole command (model load, audio decode, synthesis, rendering, H.264 encode, mux):
frames per second at 512x512 and 256x256, runs alternating between the two sizes.

Targets: >= 50 frames/s at 512 (twice real time), >= 150 at 256.

    .venv/bin/python bench/bench_synth.py [--runs 3] [--model MODEL]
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
TARGETS = {512: 50, 256: 150}    # frames/s


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--model", type=Path, help="a trained model (default: train one on the shared clip)")
    return ap


def measure(args: argparse.Namespace) -> list[Row]:
    """``hierface synth`` timed at both sizes, alternating, then its peak memory on 30 s and 300 s of audio;
    prints the script's report."""
    data = require_data()
    exe = str(Path(sys.executable).with_name("hierface"))
    audio = data / "cnn2" / "cnn2_train.mp4"  # 30 s: 750 output frames (only its audio is read)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        model = args.model
        if model is None:
            model = tmp / "model"
            subprocess.run([exe, "train", str(data / "cnn2" / "cnn2_train.mp4"), "--landmarks",
                            str(data / "cnn2" / "cnn2_train.landmarks.json"), "-o", str(model)],
                           check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        times = {512: [], 256: []}
        for _ in range(args.runs):
            for size in times:
                out = tmp / f"out{size}.mp4"
                t = time.perf_counter()
                subprocess.run([exe, "synth", str(model), str(audio), "-o", str(out), "--size", str(size)],
                               check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                times[size].append(time.perf_counter() - t)
        n = 750
        # Memory against audio length: the same command on 30 s and on 300 s of audio.
        import numpy as np
        import soundfile as sf

        from hierface_core.files.audio import load_audio

        a = load_audio(audio)
        long_wav = tmp / "long.wav"
        sf.write(str(long_wav), np.tile(a.samples, 10), a.rate)
        peaks = {}
        for secs, src in ((30, audio), (300, long_wav)):
            proc = subprocess.Popen([exe, "synth", str(model), str(src), "-o", str(tmp / "mem.mp4"), "--size", "256"],
                                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            _, status, ru = os.wait4(proc.pid, 0)
            if os.waitstatus_to_exitcode(status) != 0:     # a failed command's peak is no figure
                raise SystemExit(f"hierface synth on {secs} s of audio exited with {os.waitstatus_to_exitcode(status)}")
            peaks[secs] = ru.ru_maxrss / 1024
    print(f"hierface synth, {n} frames (30 s of audio), whole command, {args.runs} runs per size, alternating")
    targets = TARGETS
    rows = []
    for size, ts in times.items():
        med = statistics.median(ts)
        fps = n / med
        print(f"  {size}x{size}: median {med:5.2f} s = {fps:6.1f} frames/s = {fps / 25:.1f}x real time; "
              f"target {targets[size]} -> {fps / targets[size]:.2f} of it")
        rows.append(Row.of(BENCH, f"{size}x{size} speed (median of runs)", fps, "frames/s", f">= {targets[size]}"))
    print(f"  ratio 256/512 speed: {statistics.median(times[512]) / statistics.median(times[256]):.2f}")
    print(f"  peak memory at 256x256: {peaks[30]:.0f} MB for 30 s of audio, {peaks[300]:.0f} MB for 300 s "
          f"(ratio {peaks[300] / peaks[30]:.2f}; bounded memory means close to 1)")
    return rows + [
        Row.of(BENCH, "ratio 256/512 speed", statistics.median(times[512]) / statistics.median(times[256]), "x"),
        Row.of(BENCH, "peak memory 256x256, 30 s of audio", peaks[30], "MB"),
        Row.of(BENCH, "peak memory 256x256, 300 s of audio", peaks[300], "MB"),
        Row.of(BENCH, "ratio peak memory 300 s / 30 s", peaks[300] / peaks[30], "x")]


def main() -> None:
    measure(parser().parse_args())


if __name__ == "__main__":
    main()
