"""GUI responsiveness while the ASM runs: how long a 10 ms QTimer heartbeat on the GUI thread waits between
beats during a real "label the next N frames" run in the editor. Target: longest wait <= 100 ms.

The editor (a real MainWindow, offscreen) labels the next N frames of the embedded sample speaker from three
confirmed frames; every run builds the ASM afresh (the cached tracker is dropped between runs), so each run is
the whole job the user starts with Shift+R. tests/app checks only that the ASM runs off the GUI thread; the
milliseconds, which depend on the machine's load, are this script's.

    .venv/bin/python bench/gui_heartbeat.py [--frames 120] [--runs 5] [--interval 10]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import Row  # (importing _common puts the repository on sys.path)
from threadpoolctl import threadpool_limits

BENCH = Path(__file__).stem
TARGET_MS = 100.0


def one_run(app, win, frames: int, interval_ms: int) -> tuple[list[float], float]:
    """Gaps (ms) between heartbeats during one run, and the run's length (s)."""
    from PySide6.QtCore import QElapsedTimer, QTimer

    win.editor.asm._forget_tracker()
    win.session.set_current_frame(0)
    win.editor.asm_panel.next_count.setValue(frames)
    gaps: list[float] = []
    clock = QElapsedTimer()
    last = [0.0]

    def beat():
        now = clock.nsecsElapsed() / 1e6
        gaps.append(now - last[0])
        last[0] = now
    timer = QTimer()
    timer.setInterval(interval_ms)
    timer.timeout.connect(beat)
    clock.start()
    timer.start()
    t0 = time.perf_counter()
    win.actions["asm_next"].trigger()
    last[0] = clock.nsecsElapsed() / 1e6
    gaps.clear()
    while win.session.busy:
        app.processEvents()
        time.sleep(0.002)
        if time.perf_counter() - t0 > 600:
            raise SystemExit("the ASM run did not end within 600 s")
    ran = time.perf_counter() - t0
    timer.stop()
    if win.last_error:
        raise SystemExit(f"the ASM failed: {win.last_error}")
    win.actions["undo"].trigger()          # back to the three confirmed frames for the next run
    return gaps, ran


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=120, help="frames each run labels")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--interval", type=int, default=10, help="heartbeat timer interval (ms)")
    return ap


def measure(args: argparse.Namespace) -> list[Row]:
    """``args.runs`` ASM runs with the heartbeat ticking; prints the script's report."""
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from PySide6.QtCore import QSettings, qInstallMessageHandler
    from PySide6.QtWidgets import QApplication

    from app.main_window import MainWindow
    from hierface_core.files.landmarks import read_landmarks_json
    from hierface_core.files.project import new_project, save_project
    from hierface_core.sample.speaker import make_sample_speaker

    qInstallMessageHandler(lambda _mode, _ctx, msg: None if "propagateSizeHints" in msg else print(msg))
    app = QApplication.instance() or QApplication([])
    with tempfile.TemporaryDirectory() as tmp, threadpool_limits(1):
        tmp = Path(tmp)
        speaker = make_sample_speaker(tmp / "sample")
        truth = read_landmarks_json(speaker.landmarks_path)
        seeded = new_project(speaker.video_path).with_frames(
            {k: (truth.points[k], "confirmed", None) for k in (0, 30, 60)})
        save_project(tmp / "seeded.hfproj", seeded)
        win = MainWindow(settings=QSettings(str(tmp / "settings.ini"), QSettings.Format.IniFormat),
                         recovery_dir=tmp / "recovery")
        win.confirm_discard = lambda: True
        win.resize(1280, 820)
        win.show()
        if not win.open_project(tmp / "seeded.hfproj"):
            raise SystemExit(f"cannot open the seeded project: {win.last_error}")
        t0 = time.perf_counter()
        while win.editor.canvas.shown_frame != 0 and time.perf_counter() - t0 < 30:
            app.processEvents()
            time.sleep(0.005)
        print(f"GUI heartbeat ({args.interval} ms QTimer) during ASM 'label next {args.frames}' runs on the sample "
              f"speaker, BLAS 1 thread, {os.cpu_count()} CPUs, {args.runs} runs")
        print(f"{'run':>5} {'length s':>9} {'beats':>6} {'median ms':>10} {'p99 ms':>8} {'max ms':>8}")
        rows = []
        for r in range(1, args.runs + 1):
            gaps, ran = one_run(app, win, args.frames, args.interval)
            g = np.asarray(gaps)
            row = (ran, len(g), float(np.median(g)), float(np.percentile(g, 99)), float(g.max()))
            rows.append(row)
            print(f"{r:>5} {row[0]:>9.2f} {row[1]:>6d} {row[2]:>10.1f} {row[3]:>8.1f} {row[4]:>8.1f}")
        med = [statistics.median(col) for col in zip(*rows)]
        print(f"{'median':>6} {med[0]:>8.2f} {med[1]:>6.0f} {med[2]:>10.1f} {med[3]:>8.1f} {med[4]:>8.1f}")
        worst = max(row[4] for row in rows)
        verdict = "meets" if med[4] <= TARGET_MS else "MISSES"
        print(f"target: the GUI thread waits <= {TARGET_MS:.0f} ms between beats; median of the runs' longest "
              f"waits {med[4]:.1f} ms ({verdict} it), longest of all runs {worst:.1f} ms")
        win.editor.asm.cancel()
        win.pool.shutdown(20000)
        win.close()
        win.editor.shutdown()
    return [Row.of(BENCH, "longest wait between beats (median of runs)", med[4], "ms", f"<= {TARGET_MS:g}"),
            Row.of(BENCH, "longest wait between beats (all runs)", worst, "ms"),
            Row.of(BENCH, "p99 wait between beats (median of runs)", med[3], "ms"),
            Row.of(BENCH, "median wait between beats (median of runs)", med[2], "ms"),
            Row.of(BENCH, f"run length, label next {args.frames} (median of runs)", med[0], "s")]


def main() -> None:
    measure(parser().parse_args())


if __name__ == "__main__":
    main()
