"""Live microphone latency through a real PortAudio loopback (METRICS.md, sound-to-picture latency).

A private PulseAudio server with a null sink (tests/audio_server.py) is the sound card: a Player plays speech
bursts (real speech from ../shared/data/speech, each after a silence) to its output, and the Playback tab's
live mode, offscreen, captures the sink's monitor as its microphone. For every frame shown this records when
the block holding its last needed sample arrived, when it was rendered and when it was on screen; for every
burst it finds the onset in the captured samples and the frame whose 40 ms window holds it.

Printed, as medians and 95th percentiles:
- device input latency, as PortAudio reports it;
- analysis window (40 ms) and look-ahead (samples after the window the analysis needs);
- processing (the push that completed the frame) and display;
- hierface's part, arrival of the last needed sample to the frame on screen (target p95 <= 40 ms);
- end to end, per burst: the onset's capture time (its block's ADC time plus its offset) to the frame that it
  drives on screen, as measured; and from the onset's DAC time at the output, which adds the loopback;
- frames dropped, input overruns, and memory growth over the run (``--minutes``; targets 0 and <= 20 MB over 5).

    .venv/bin/python bench/live_latency.py [--model MODEL] [--minutes 1] [--lag 0]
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
    DATA,
    ROOT,
    Row,
    close_window,
    playback_on_pulse,
    rss_mb,
    scheduler_stalls,
    shared_speech,
    stall_text,
    trained_model,
)
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(ROOT / "tests"))

BENCH = Path(__file__).stem

RATE = 16000
SILENCE_S, BURST_S = 0.8, 1.2
TARGET_P95_MS = 40.0
TARGET_GROWTH_MB = 20.0
WARMUP_S = 10.0


def burst_signal(seconds: float) -> np.ndarray:
    """Speech bursts after silences, ``seconds`` long, at :data:`RATE`."""
    parts = [x / max(1e-3, float(np.abs(x).max())) * 0.7 for x in shared_speech(RATE)]
    if not parts:
        raise SystemExit(f"shared speech not found in {DATA / 'speech'}")
    speech = np.concatenate(parts).astype(np.float32)
    # the bursts start where the speech is loud, so each onset is sharp
    env = np.convolve(np.abs(speech), np.ones(160) / 160, mode="same")
    loud = np.flatnonzero(env > 0.1)
    out, pos, k = [], 0, 0
    n_total = int(seconds * RATE)
    while pos < n_total:
        out.append(np.zeros(int(SILENCE_S * RATE), np.float32))
        pos += len(out[-1])
        s = loud[(k * 7919) % len(loud)]
        burst = speech[s: s + int(BURST_S * RATE)]
        if len(burst) < int(BURST_S * RATE):
            burst = np.pad(burst, (0, int(BURST_S * RATE) - len(burst)))
        ramp = np.minimum(1, np.arange(len(burst)) / 16)          # 1 ms fade-in: no click, a sharp onset
        out.append((burst * ramp).astype(np.float32))
        pos += len(burst)
        k += 1
    return np.concatenate(out)[:n_total]


def pct(x, q) -> float:
    return float(np.percentile(np.asarray(x, dtype=np.float64), q)) if len(x) else float("nan")


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, help="a trained model (default: train one on the shared clip cnn2)")
    ap.add_argument("--minutes", type=float, default=1.0, help="how long to stream")
    ap.add_argument("--lag", type=int, default=0, help="frames of smoothing look-ahead")
    return ap


#: The figures whose targets decide the script's exit status.
EXIT_FIGURES = ("hierface's part p95", "frames dropped")


def measure(args: argparse.Namespace) -> list[Row]:
    """Speech bursts streamed through the loopback for ``args.minutes``; prints the script's report."""
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from audio_server import PulseServer

    threadpool_limits(1)
    server = PulseServer(rate=RATE).start()
    try:
        from app.audio.player import Player
        from hierface_core.speech_appearance.model import HierfaceModel

        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            folder = args.model or trained_model(tmp, DATA)
            model = HierfaceModel.load(folder)
            seconds = args.minutes * 60
            signal = burst_signal(seconds)
            app, win, pb = playback_on_pulse(tmp, model, folder)
            backend = pb.backend
            import gc

            stalls = scheduler_stalls()
            assert pb.start_live(lag=args.lag), pb.device_label.text()
            live = pb.live
            # the microphone needs a moment to deliver (PulseAudio): wait for the first blocks
            t_end = time.monotonic() + 10
            while live.capture.n_samples == 0 and time.monotonic() < t_end:
                app.processEvents()
                time.sleep(0.002)
            player = Player(backend, signal, RATE, device=pb.output_device, blocksize=512)
            player.play()
            t0 = time.monotonic()
            t_end = t0 + seconds + 5
            rss0 = None    # after a warm-up of 10 s (caches, Qt's buffers): what grows after it keeps growing
            logs = {"shown": [], "blocks": [], "levels": []}
            next_drain = 0.0

            def drain():      # the session keeps only its last entries: collect every one, oldest first
                for key, d in (("shown", live.shown_log), ("blocks", live.block_log), ("levels", live.levels)):
                    have = logs[key]
                    last = have[-1][0] if have else float("-inf")
                    have += [e for e in list(d) if e[0] > last]

            while player.playing and time.monotonic() < t_end:
                app.processEvents()
                time.sleep(0.001)
                if time.monotonic() > next_drain:
                    next_drain = time.monotonic() + 1.0
                    drain()
                if rss0 is None and time.monotonic() - t0 > WARMUP_S:
                    gc.collect()
                    rss0 = rss_mb()
            time.sleep(0.3)
            app.processEvents()
            gc.collect()
            rss1 = rss_mb()
            stats = live.stats()
            drain()
            shown, blocks, levels = logs["shown"], logs["blocks"], logs["levels"]
            trace_n = live.frames
            input_latency = live.capture.latency_s or 0.0
            out_latency = player.latency_s or 0.0
            pb.stop_live()
            player.close()
            close_window(win)
    finally:
        server.stop()

    fps = float(model.fps)
    spf = RATE / fps
    proc = [p for *_, p in shown]
    part = [(d - a) * 1000 for _, a, _, d, _ in shown]
    display = [(d - r) * 1000 for _, _, r, d, _ in shown]
    look = list(live._lookahead)
    print(f"model {folder.name}: {model.image_size[0]}x{model.image_size[1]}, lag {args.lag}; streamed "
          f"{seconds:.0f} s through the PulseAudio null sink's monitor (loopback)")
    print(f"frames made {trace_n}, shown {stats.displayed}, dropped {stats.dropped}, input overruns {stats.overruns}")
    print(stall_text(stalls))
    print(f"device input latency (PortAudio): {1000 * input_latency:.1f} ms; "
          f"output latency {1000 * out_latency:.1f} ms")
    print(f"analysis window {1000 / fps:.0f} ms, look-ahead median {1000 * pct(look, 50):.1f} ms")
    print(f"processing       median {1000 * pct(proc, 50):6.2f} ms  p95 {1000 * pct(proc, 95):6.2f}  "
          f"p99 {1000 * pct(proc, 99):6.2f}")
    print(f"display          median {pct(display, 50):6.2f} ms  p95 {pct(display, 95):6.2f}")
    print(f"hierface's part  median {pct(part, 50):6.2f} ms  p95 {pct(part, 95):6.2f}  (target p95 <= "
          f"{TARGET_P95_MS:.0f})")
    # end to end per burst: onset in the captured stream -> the frame holding it on screen
    level_t = np.array([t for t, _ in levels])
    level_v = np.array([v for _, v in levels])
    e2e = []
    blocks_idx = np.array([b for b, _ in blocks])
    blocks_adc = np.array([a for _, a in blocks])
    shown_by_frame = {f: d for f, _, _, d, _ in shown}
    for k in np.flatnonzero((level_v[1:] > 0.02) & (level_v[:-1] <= 0.005)) + 1:
        onset_sample = int(round(level_t[k - 1] * RATE))      # the block after the quiet one
        j = np.searchsorted(blocks_idx, onset_sample, side="right") - 1
        if j < 0:
            continue
        t_in = blocks_adc[j] + (onset_sample - blocks_idx[j]) / RATE
        f = int(onset_sample // spf)
        if f in shown_by_frame:
            e2e.append((shown_by_frame[f] - t_in) * 1000)
    print(f"end to end (onset at the input -> its frame on screen), {len(e2e)} bursts: median {pct(e2e, 50):.1f} ms, "
          f"p95 {pct(e2e, 95):.1f} ms (includes the 40 ms window and the input latency; onsets found at the 10 ms "
          "block resolution)")
    print(f"expected from the parts: input {1000 * input_latency:.0f} + window {1000 / fps:.0f} + look-ahead "
          f"{1000 * pct(look, 50):.0f} + hierface {pct(part, 50):.0f} = "
          f"{1000 * input_latency + 1000 / fps + 1000 * pct(look, 50) + pct(part, 50):.0f} ms")
    growth = rss1 - rss0
    print(f"memory: {rss0:.1f} MB after {WARMUP_S:.0f} s of streaming, {rss1:.1f} MB at the end: growth "
          f"{growth:+.1f} MB over {seconds - WARMUP_S:.0f} s (target <= {TARGET_GROWTH_MB:.0f} MB over 5 min)")
    return [Row.of(BENCH, "hierface's part p95", pct(part, 95), "ms", f"<= {TARGET_P95_MS:g}"),
            Row.of(BENCH, "hierface's part median", pct(part, 50), "ms"),
            Row.of(BENCH, "processing median", 1000 * pct(proc, 50), "ms"),
            Row.of(BENCH, "display median", pct(display, 50), "ms"),
            Row.of(BENCH, "end to end median (onset to its frame on screen)", pct(e2e, 50), "ms"),
            Row.of(BENCH, "end to end p95 (onset to its frame on screen)", pct(e2e, 95), "ms"),
            Row.of(BENCH, "device input latency (PortAudio)", 1000 * input_latency, "ms"),
            Row.of(BENCH, "frames dropped", stats.dropped, "frames", "== 0"),
            Row.of(BENCH, "input overruns", stats.overruns, "blocks"),
            Row.of(BENCH, f"memory growth over {seconds - WARMUP_S:.0f} s", growth, "MB", f"<= {TARGET_GROWTH_MB:g}"),
            Row.of(BENCH, "machine stalls: longest late wake-up", stalls["max_ms"], "ms")]


def main() -> int:
    rows = measure(parser().parse_args())
    return 0 if all(r.met is not False for r in rows if r.figure in EXIT_FIGURES) else 1


if __name__ == "__main__":
    sys.exit(main())
