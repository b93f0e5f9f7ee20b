"""A/V drift of file playback through a real PortAudio device (METRICS.md): every frame shown, against the
frame whose 40 ms of audio the output device is playing at that moment (from the stream's own clock).

Starts a private PulseAudio server with a null sink (tests/audio_server.py: paced in real time like a sound
card), opens the Playback tab offscreen on it, loads ``--seconds`` of speech, plays it to the end and reads the
follower's log. Prints the drift histogram, the worst drift, frames never shown, underruns, and how the
stream's clock advanced against the wall clock over the run.

Target (playback sync): within +-1 frame on every frame shown over 60 s of audio.

    .venv/bin/python bench/av_drift.py [--model MODEL] [--seconds 60] [--sound FILE]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import (
    ROOT,
    Row,
    close_window,
    playback_on_pulse,
    sample_model,
    scheduler_stalls,
    shared_speech,
    stall_text,
)
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(ROOT / "tests"))

BENCH = Path(__file__).stem


def speech(seconds: float, rate: int = 16000) -> np.ndarray:
    """``seconds`` of real speech (../shared/data/speech, looped) or, without it, the sample speaker's sentences."""
    from hierface_core.speech.resample import resample

    parts = shared_speech(rate)
    if not parts:
        from hierface_core.sample.speaker import TEST_SENTENCE, speak_phrases

        s, r, _ = speak_phrases([TEST_SENTENCE] * 3)
        parts.append(resample(s, r, rate))
    x = np.concatenate(parts).astype(np.float32)
    reps = int(np.ceil(seconds * rate / len(x)))
    return np.tile(x, reps)[: int(seconds * rate)]


def play_and_log(pb, app, timeout_s: float) -> None:
    """Play the loaded clip to its end with the Qt event loop running (the real timer polls the clock)."""
    assert pb.play(), pb.device_label.text()
    end = time.monotonic() + timeout_s
    while pb.playing and time.monotonic() < end:
        app.processEvents()
        time.sleep(0.001)


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, help="a trained model (default: the sample speaker's, trained now)")
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--sound", type=Path, help="play this file instead of the shared speech")
    return ap


def measure(args: argparse.Namespace) -> list[Row]:
    """One clip played to its end on a private PulseAudio null sink; prints the script's report."""
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from hierface_core.speech_appearance.model import HierfaceModel

    from audio_server import PulseServer

    threadpool_limits(1)
    server = PulseServer().start()
    try:
        import soundfile as sf

        from app.playback.follow import drift_summary

        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            folder = args.model or sample_model(tmp)
            sound = args.sound
            if sound is None:
                sound = tmp / "speech.wav"
                sf.write(str(sound), speech(args.seconds), 16000, subtype="PCM_16")
            app, win, pb = playback_on_pulse(tmp, HierfaceModel.load(folder), folder)
            t0 = time.perf_counter()
            pb.load_sound(sound)
            while pb.clip is None or pb._job is not None:
                app.processEvents()
                time.sleep(0.005)
            clip = pb.clip
            print(f"{sound.name}: {clip.duration_s:.1f} s, {clip.n_frames} frames at {clip.size[0]}x{clip.size[1]}, "
                  f"synthesized and rendered in {time.perf_counter() - t0:.1f} s; output device "
                  f"{pb.output_combo.currentText()}")
            stalls = scheduler_stalls()
            w0 = time.perf_counter()
            play_and_log(pb, app, clip.duration_s + 30)
            wall = time.perf_counter() - w0
            log = list(pb.follower.log)
            s = drift_summary(log, clip.n_frames)
            slow = [e for e in log if e[3] > 1 / clip.fps]
            p = pb.player
            print(f"played {wall:.2f} s wall clock for {clip.duration_s:.2f} s of audio "
                  f"(latency {1000 * (p.latency_s or 0):.0f} ms as PortAudio reports it); underruns {p.underruns}")
            print(f"frames shown {s['shown']} of {clip.n_frames}, never shown {s['skipped']}; blocks whose DAC time "
                  f"jumped (the device's own clock not advancing with its samples): {p.clock_jumps}")
            steps = np.diff([e[2] for e in log])
            big = np.sort(steps)[-5:] * 1000
            print(f"clock advance between two frames shown: median {1000 * np.median(steps):.1f} ms, largest "
                  + ", ".join(f"{v:.0f}" for v in big) + " ms")
            print(stall_text(stalls))
            print(f"frames whose drawing took longer than a frame (the process not run meanwhile): {len(slow)}, "
                  f"their drifts {sorted(e[0] - e[1] for e in slow)}")
            print(f"A/V drift (shown - playing, frames): histogram {s['histogram']}")
            print(f"worst drift {s['worst']:+d} frames; within +-1 frame: {100 * s['within_1']:.2f}% of frames shown "
                  f"(target 100%)")
            close_window(win)
    finally:
        server.stop()
    return [Row.of(BENCH, "frames shown within +-1 frame of the audio", 100 * s["within_1"], "%", ">= 100"),
            Row.of(BENCH, "worst drift (shown - playing)", s["worst"], "frames"),
            Row.of(BENCH, "frames never shown", s["skipped"], "frames"),
            Row.of(BENCH, "underruns", p.underruns, "blocks"),
            Row.of(BENCH, "ratio wall clock / audio duration", wall / clip.duration_s, "x"),
            Row.of(BENCH, "machine stalls: longest late wake-up", stalls["max_ms"], "ms")]


def main() -> int:
    rows = measure(parser().parse_args())
    return 0 if all(r.met is not False for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
