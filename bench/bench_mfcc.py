"""Benchmark: hierface's MFCC against python_speech_features on 60 s of real speech.

Both get the same 60 s of audio at its own rate: the codec2 Harvard sentences (16 kHz)
and the cnn2 anchor's voice (44.1 kHz), each looped to 60 s. hierface resamples to
16 kHz and analyses there; psf analyses at the input rate with the same framing
(40 ms Hamming windows every 40 ms, 26 filters over 80-3800 Hz, c1..c12). One BLAS
thread; the two are run alternately, 15 times each, and the medians compared.

Then the cold start: a fresh Python process imports hierface_core.speech.mfcc and computes
the MFCCs of the cnn2 clip's 30 s of 44.1 kHz audio (samples handed over in a .npy, so
decoding is not timed), against the same process that also imports scipy.signal, which
the speech path needed before it had its own Kaiser design and polyphase resampler.
Five fresh processes each, alternating, after one untimed round that writes the bytecode
caches; BLAS threads pinned with OMP_NUM_THREADS / OPENBLAS_NUM_THREADS=1 in the child
(threadpoolctl would have to import numpy before the clock starts). "in-process" is
imports + mfcc; "process" adds interpreter start-up.

Run from the repository root::

    .venv/bin/python bench/bench_mfcc.py [--repeats 15] [--cold-repeats 5]

Needs ../shared/data (the shared recordings) and python_speech_features.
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

import numpy as np
from threadpoolctl import threadpool_limits

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from _common import Row, Skipped  # noqa: E402

from hierface_core.files.audio import load_audio  # noqa: E402
from hierface_core.speech.mfcc import MfccConfig, _analysis_signal, mfcc  # noqa: E402

BENCH = Path(__file__).stem

DATA = REPO.parent / "shared" / "data"
SOURCES = {16000: "speech/codec2_speech_orig_16k.wav", 44100: "cnn2/cnn2_train.mp4"}
SECONDS = 60
REPEATS = 15
COLD_REPEATS = 5

#: Run in a fresh interpreter with argv (samples.npy, "1" to import scipy.signal too). Prints the
#: seconds of imports + mfcc (np.load not counted) and whether scipy.signal got imported.
COLD_CHILD = """
import sys, time
t0 = time.perf_counter()
if sys.argv[2] == "1":
    import scipy.signal
import numpy as np
from hierface_core.speech.mfcc import mfcc
t1 = time.perf_counter()
x = np.load(sys.argv[1])
t2 = time.perf_counter()
feats = mfcc(x, 44100)
t3 = time.perf_counter()
assert feats.shape == (750, 12), feats.shape
print(t1 - t0 + t3 - t2, int("scipy.signal" in sys.modules))
"""


def sixty_seconds(rel: str, rate: int) -> np.ndarray:
    audio = load_audio(DATA / rel)
    assert audio.rate == rate, (rel, audio.rate)
    n = SECONDS * rate
    return np.tile(audio.samples, -(-n // audio.n_samples))[:n].copy()


def psf_mfcc(psf, x: np.ndarray, rate: int) -> np.ndarray:
    length = int(round(0.04 * rate))
    nfft = 1 << (length - 1).bit_length()
    return psf.mfcc(x, rate, winlen=0.04, winstep=0.04, numcep=13, nfilt=26, nfft=nfft, lowfreq=80,
                    highfreq=3800, preemph=0.97, ceplifter=22, appendEnergy=False, winfunc=np.hamming)[:, 1:]


def timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def cold_start(cold_repeats: int = COLD_REPEATS) -> list[Row]:
    """Median seconds of fresh processes: imports + mfcc of 30 s at 44.1 kHz, with and without scipy.signal."""
    audio = load_audio(DATA / SOURCES[44100])
    inproc: dict[str, list[float]] = {"0": [], "1": []}
    wall: dict[str, list[float]] = {"0": [], "1": []}
    scipy_imported = 0
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "cnn2_44k.npy"
        np.save(path, audio.samples)
        # Bytecode cached in tmp (as an installed package has it), written by an untimed first round.
        env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        env.update(PYTHONPATH=str(REPO), PYTHONPYCACHEPREFIX=str(Path(tmp) / "pycache"), OMP_NUM_THREADS="1",
                   OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
        for i in range(cold_repeats + 1):
            for flag in ("0", "1"):
                t = time.perf_counter()
                out = subprocess.run([sys.executable, "-c", COLD_CHILD, str(path), flag], cwd=tmp, env=env,
                                     capture_output=True, text=True, check=True).stdout.split()
                if i == 0:
                    continue
                wall[flag].append(time.perf_counter() - t)
                inproc[flag].append(float(out[0]))
                if flag == "0" and out[1] != "0":
                    scipy_imported += 1
                    print("WARNING: the speech path imported scipy.signal")
    ours, theirs = (1e3 * statistics.median(inproc[f]) for f in ("0", "1"))
    ours_w, theirs_w = (1e3 * statistics.median(wall[f]) for f in ("0", "1"))
    print(f"\nCold start: fresh process, import + mfcc of {audio.duration:.0f} s of {audio.rate / 1000:.1f} kHz "
          f"(cnn2), {cold_repeats} alternating processes each (median ms)")
    print(f"{'':>28} {'in-process':>11} {'process':>9}")
    print(f"{'hierface (no scipy.signal)':>28} {ours:>11.0f} {ours_w:>9.0f}")
    print(f"{'+ import scipy.signal':>28} {theirs:>11.0f} {theirs_w:>9.0f}")
    print(f"{'scipy.signal would add':>28} {theirs - ours:>11.0f} {theirs_w - ours_w:>9.0f}   "
          f"({theirs / ours:.2f}x in-process)")
    return [Row.of(BENCH, "cold start hierface in-process median", ours, "ms"),
            Row.of(BENCH, "cold start + import scipy.signal in-process median", theirs, "ms"),
            Row.of(BENCH, "cold start ratio (+ scipy.signal) / hierface in-process", theirs / ours, "x"),
            Row.of(BENCH, "cold start ratio (+ scipy.signal) / hierface process", theirs_w / ours_w, "x"),
            Row.of(BENCH, "cold start processes whose speech path imported scipy.signal", scipy_imported,
                   "processes", "== 0")]


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=REPEATS, help="alternating runs of each MFCC (default 15)")
    ap.add_argument("--cold-repeats", type=int, default=COLD_REPEATS,
                    help="fresh processes of each kind for the cold start (default 5)")
    return ap


def measure(args: argparse.Namespace) -> list[Row]:
    """The 60 s MFCC against psf at both rates, then the cold start; prints the script's report as it goes."""
    try:
        import python_speech_features as psf
    except ImportError:
        raise Skipped("python_speech_features is not installed (pip install python_speech_features==0.6)") from None
    missing = [rel for rel in SOURCES.values() if not (DATA / rel).exists()]
    if missing:
        raise Skipped(f"shared recordings not found under {DATA}: {missing}")
    rows = []
    print(f"MFCC of {SECONDS} s of real speech, 1 thread, {args.repeats} alternating runs each (median ms)")
    print(f"{'input':>10} {'hierface':>9} {'(prep)':>10} {'psf':>8} {'psf/ours':>9} {'min corr':>9}")
    cfg = MfccConfig()
    worst = np.inf
    with threadpool_limits(1):
        for rate, rel in SOURCES.items():
            x = sixty_seconds(rel, rate)
            x64 = x.astype(np.float64)
            ours_out, psf_out = mfcc(x, rate), psf_mfcc(psf, x64, rate)  # warm caches
            n = ours_out.shape[0]
            corr = min(np.corrcoef(ours_out[:, i], psf_out[:n, i])[0, 1] for i in range(12))
            ours_t, psf_t, res_t = [], [], []
            for i in range(args.repeats):
                if i % 2:
                    ours_t.append(timed(lambda: mfcc(x, rate)))
                    psf_t.append(timed(lambda: psf_mfcc(psf, x64, rate)))
                else:
                    psf_t.append(timed(lambda: psf_mfcc(psf, x64, rate)))
                    ours_t.append(timed(lambda: mfcc(x, rate)))
                res_t.append(timed(lambda: _analysis_signal(x, rate, cfg)))
            o, p, r = (1e3 * statistics.median(t) for t in (ours_t, psf_t, res_t))
            worst = min(worst, p / o)
            print(f"{rate / 1000:>7.1f} kHz {o:>9.1f} {r:>10.1f} {p:>8.1f} {p / o:>8.2f}x {corr:>9.4f}")
            khz = f"{rate / 1000:.1f} kHz"
            rows += [Row.of(BENCH, f"{khz} hierface median", o, "ms"),
                     Row.of(BENCH, f"{khz} psf median", p, "ms"),
                     Row.of(BENCH, f"{khz} ratio psf / hierface", p / o, "x", ">= 2"),
                     Row.of(BENCH, f"{khz} min corr c1..c12 with psf", corr, "r")]
    print(f"target: hierface >= 2x faster than psf; worst ratio {worst:.2f}x "
          f"({'met' if worst >= 2 else 'NOT met'})")
    print("(prep) is hierface's resampling to 16 kHz + pre-emphasis alone; min corr is over c1..c12, psf at the "
          "input rate (at 44.1 kHz psf's coarser 2048-point bins lower it; see tests/core/speech/test_speech.py)")
    return rows + cold_start(args.cold_repeats)


def main() -> int:
    args = parser().parse_args()
    try:
        measure(args)
    except Skipped as e:
        print(e.code)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
