"""Benchmark: hierface's MFCC against python_speech_features on 60 s of real speech.

Both get the same 60 s of audio at its own rate: the codec2 Harvard sentences (16 kHz)
and the cnn2 anchor's voice (44.1 kHz), each looped to 60 s. hierface resamples to
16 kHz and analyses there; psf analyses at the input rate with the same framing
(40 ms Hamming windows every 40 ms, 26 filters over 80-3800 Hz, c1..c12). One BLAS
thread; the two are run alternately, 15 times each, and the medians compared.

Run from the repository root::

    .venv/bin/python bench/bench_mfcc.py

Needs ../shared/data (the shared recordings) and python_speech_features.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from hierface_core.audio import load_audio  # noqa: E402
from hierface_core.speech import MfccConfig, _analysis_signal, mfcc  # noqa: E402

DATA = REPO.parent / "shared" / "data"
SOURCES = {16000: "speech/codec2_speech_orig_16k.wav", 44100: "cnn2/cnn2_train.mp4"}
SECONDS = 60
REPEATS = 15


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


def main() -> int:
    try:
        import python_speech_features as psf
    except ImportError:
        print("python_speech_features is not installed (pip install python_speech_features==0.6)")
        return 2
    missing = [rel for rel in SOURCES.values() if not (DATA / rel).exists()]
    if missing:
        print(f"shared recordings not found under {DATA}: {missing}")
        return 2
    print(f"MFCC of {SECONDS} s of real speech, 1 thread, {REPEATS} alternating runs each (median ms)")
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
            for i in range(REPEATS):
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
    print(f"target: hierface >= 2x faster than psf; worst ratio {worst:.2f}x "
          f"({'met' if worst >= 2 else 'NOT met'})")
    print("(prep) is hierface's resampling to 16 kHz + pre-emphasis alone; min corr is over c1..c12, psf at the "
          "input rate (at 44.1 kHz psf's coarser 2048-point bins lower it; see tests/core/test_speech.py)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
