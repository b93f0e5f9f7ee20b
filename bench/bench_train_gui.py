"""The same project trained from the GUI's Train and from ``hierface train``: equal arrays, times within 10%.

The GUI path is a real MainWindow (offscreen): the Training tab's form at its defaults, Train, and the
worker on the pool, timed from the click to the worker's end. The command line is ``hierface train
PROJECT.hfproj -o DIR`` run in this process (``cli.main``, so that neither side pays Python's start-up and
imports). One untimed run of each comes first (the imports training makes on its first use), then the two
alternate, run after run. Wall and CPU seconds are reported (``time.process_time``: every thread of the
process, so the GUI thread's own work counts against the GUI): a GUI worker runs at a lower priority than the
GUI (``app.workers.BACKGROUND_NICENESS``), so when other programs load the machine its wall time grows where
its CPU time does not; the load average is printed for that reason, and ``--worker-niceness 0`` runs the
worker at the GUI's priority to show how much of a difference is that. One more ``hierface train``, in a process
of its own, checks that the command as a user types it writes the same arrays too. Every array of
``arrays.npz`` is compared with ``np.array_equal``; the script exits non-zero when one differs.

    .venv/bin/python bench/bench_train_gui.py [--runs 3] [--cnn2] [--worker-niceness N]

``--cnn2`` trains on the shared clip (750 frames of 512x512) instead of the embedded sample speaker.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import Row, require_data  # (importing _common puts the repository on sys.path)
from threadpoolctl import threadpool_limits

BENCH = Path(__file__).stem
TARGET_RATIO = 0.10


def make_project(folder: Path, cnn2: bool) -> tuple[Path, str]:
    """A saved project with every frame labelled; returns its file and a description of the corpus."""
    from hierface_core.files.landmarks import read_landmarks_json
    from hierface_core.files.project import new_project, save_project

    if cnn2:
        data = require_data() / "cnn2"
        video, landmarks = data / "cnn2_train.mp4", data / "cnn2_train.landmarks.json"
        what = "the shared clip cnn2_train"
    else:
        from hierface_core.sample.speaker import make_sample_speaker

        speaker = make_sample_speaker(folder / "sample")
        video, landmarks = speaker.video_path, speaker.landmarks_path
        what = "the embedded sample speaker"
    project = new_project(video)
    project = project.with_landmarks(read_landmarks_json(landmarks))
    path = folder / "talk.hfproj"
    save_project(path, project)
    return path, f"{what} ({project.n_frames} frames of {project.image_size[0]}x{project.image_size[1]})"


def arrays_equal(a: Path, b: Path) -> tuple[int, list[str]]:
    """Number of arrays in model folder ``a`` and the names of those that differ in ``b`` (or are missing)."""
    with np.load(a / "arrays.npz", allow_pickle=False) as x, np.load(b / "arrays.npz", allow_pickle=False) as y:
        names = sorted(set(x.files) | set(y.files))
        bad = [k for k in names if k not in x.files or k not in y.files or not np.array_equal(x[k], y[k])]
        return len(x.files), bad


def gui_run(app, win) -> tuple[float, float, float]:
    """One Train in the GUI at the form's settings, from the click to the worker's end.

    Returns wall seconds, CPU seconds of the process, and CPU seconds of the GUI thread alone (showing the
    progress, then the new model in the views).
    """
    from PySide6.QtCore import QEventLoop, QTimer

    panel = win.training.train_panel
    loop = QEventLoop()
    panel.pool.running_changed.connect(lambda running: None if running else loop.quit())
    t, c, g = time.perf_counter(), time.process_time(), time.thread_time()
    if not panel.train():
        raise SystemExit(f"Train did not start: {panel.train_button.toolTip()}")
    QTimer.singleShot(600_000, loop.quit)
    loop.exec()
    dt, dc, dg = time.perf_counter() - t, time.process_time() - c, time.thread_time() - g
    app.processEvents()
    if win.last_error or panel.running:
        raise SystemExit(f"the GUI's training failed: {win.last_error or 'still running after 600 s'}")
    return dt, dc, dg


def cli_run(project: Path, out: Path) -> tuple[float, float, float]:
    """``hierface train PROJECT -o OUT`` in this process (its progress lines dropped); wall and CPU seconds."""
    from hierface_core import cli

    stderr = sys.stderr
    sys.stderr = open(os.devnull, "w")
    t, c = time.perf_counter(), time.process_time()
    try:
        code = cli.main(["train", str(project), "-o", str(out)])
    finally:
        dt, dc = time.perf_counter() - t, time.process_time() - c
        sys.stderr.close()
        sys.stderr = stderr
    if code != 0:
        raise SystemExit(f"hierface train exited with {code}")
    return dt, dc, 0.0


def stage_times(model: Path) -> dict[str, float]:
    import json

    return json.loads((model / "manifest.json").read_text())["info"]["timings_s"]


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--cnn2", action="store_true", help="train on the shared clip instead of the sample speaker")
    ap.add_argument("--worker-niceness", type=int, default=None,
                    help="niceness added to the GUI's worker threads (default: the app's, BACKGROUND_NICENESS)")
    return ap


def measure(args: argparse.Namespace) -> list[Row]:
    """The GUI's Train and ``cli.main`` train alternately, then one ``hierface train`` process; prints the
    script's report. The worker niceness is set for the run and put back after it (the suite runs on)."""
    import functools

    from app import workers

    niceness = workers.BACKGROUND_NICENESS if args.worker_niceness is None else args.worker_niceness
    original = workers.lower_thread_priority
    workers.lower_thread_priority = functools.partial(original, niceness)
    try:
        return _measure(args, niceness)
    finally:
        workers.lower_thread_priority = original


def _measure(args: argparse.Namespace, niceness: int) -> list[Row]:
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from PySide6.QtCore import QSettings, qInstallMessageHandler
    from PySide6.QtWidgets import QApplication

    from app.main_window import MainWindow
    from hierface_core.files.project import model_path_for

    qInstallMessageHandler(lambda _mode, _ctx, msg: None if "propagateSizeHints" in msg else print(msg))
    app = QApplication.instance() or QApplication([])
    with tempfile.TemporaryDirectory() as tmp, threadpool_limits(1):
        tmp = Path(tmp)
        project, what = make_project(tmp, args.cnn2)
        win = MainWindow(settings=QSettings(str(tmp / "settings.ini"), QSettings.Format.IniFormat),
                         recovery_dir=tmp / "recovery")
        win.confirm_discard = lambda: True
        win.show()
        if not win.open_project(project):
            raise SystemExit(f"cannot open the project: {win.last_error}")
        win.tabs.setCurrentWidget(win.training)
        gui_model, cli_model = model_path_for(project), tmp / "cli-model"
        load = os.getloadavg()
        with contextlib.redirect_stdout(io.StringIO()):
            gui_run(app, win)                          # untimed: the first use's imports
            cli_run(project, cli_model)
            times: dict[str, list[tuple[float, float, float]]] = {"GUI": [], "CLI": []}
            stages: dict[str, list[dict]] = {"GUI": [], "CLI": []}
            for _ in range(args.runs):
                times["GUI"].append(gui_run(app, win))
                stages["GUI"].append(stage_times(gui_model))
                times["CLI"].append(cli_run(project, cli_model))
                stages["CLI"].append(stage_times(cli_model))
        load = (load, os.getloadavg())
        n, bad = arrays_equal(gui_model, cli_model)
        sub_model = tmp / "subprocess-model"
        exe = str(Path(sys.executable).with_name("hierface"))
        t = time.perf_counter()
        subprocess.run([exe, "train", str(project), "-o", str(sub_model)], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        sub_dt = time.perf_counter() - t
        _, bad_sub = arrays_equal(gui_model, sub_model)
        bg_same = (gui_model / "background.mp4").read_bytes() == (cli_model / "background.mp4").read_bytes()
        win.pool.shutdown(20000)
        win.close()
        win.editor.shutdown()

    wall = {k: statistics.median(t for t, _, _ in v) for k, v in times.items()}
    cpu = {k: statistics.median(c for _, c, _ in v) for k, v in times.items()}
    work = {k: statistics.median(c - g for _, c, g in v) for k, v in times.items()}
    gui_thread = statistics.median(g for _, _, g in times["GUI"])
    print(f"Train from the GUI (MainWindow offscreen, the form's defaults, seed 0) and `hierface train PROJECT "
          f"-o DIR` on {what}; {args.runs} runs each after one untimed, alternating; BLAS threads pinned to 1; "
          f"{os.cpu_count()} CPUs, load average {load[0][0]:.2f} before, {load[1][0]:.2f} after; GUI worker "
          f"niceness +{niceness}")
    verdict = "every one equal" if not (bad or bad_sub) else f"DIFFERENT: {', '.join((bad or bad_sub)[:8])}"
    print(f"  arrays.npz    {n} arrays, GUI vs cli.main and GUI vs a `hierface train` process: {verdict} "
          f"(np.array_equal); background.mp4 {'byte-identical' if bg_same else 'differs'}")
    for k, v in times.items():
        per_stage = ", ".join(f"{name} {statistics.median(d[name] for d in stages[k]):.2f}"
                              for name in stages[k][0])
        extra = f" (GUI thread {gui_thread:.2f} s of it)" if k == "GUI" else ""
        print(f"  {k:<13} wall median {wall[k]:6.2f} s (runs: {', '.join(f'{t:.2f}' for t, _, _ in v)}); "
              f"CPU median {cpu[k]:6.2f} s{extra}; stages {per_stage}")
    for name, d in (("wall", wall), ("CPU", cpu), ("CPU without the GUI thread", work)):
        ratio = d["GUI"] / d["CLI"]
        target = f"target within {TARGET_RATIO:.0%}: {'met' if abs(ratio - 1) <= TARGET_RATIO else 'MISSED'}"
        print(f"  ratio GUI/CLI {ratio:.3f} {name}" + (f" ({target})" if name == "wall" else ""))
    print(f"  `hierface train` in its own process: {sub_dt:.2f} s wall, Python start-up and imports included")
    return [Row.of(BENCH, "arrays differing (GUI vs cli.main, GUI vs process)", len(set(bad) | set(bad_sub)),
                   "arrays", "== 0"),
            Row.of(BENCH, "background.mp4 byte-identical (1 = yes)", int(bg_same), "bool"),
            Row.of(BENCH, "GUI wall median", wall["GUI"], "s"),
            Row.of(BENCH, "CLI wall median", wall["CLI"], "s"),
            Row.of(BENCH, "ratio GUI/CLI wall", wall["GUI"] / wall["CLI"], "x",
                   f"{1 - TARGET_RATIO:g}-{1 + TARGET_RATIO:g}"),
            Row.of(BENCH, "ratio GUI/CLI CPU", cpu["GUI"] / cpu["CLI"], "x"),
            Row.of(BENCH, "ratio GUI/CLI CPU without the GUI thread", work["GUI"] / work["CLI"], "x")]


def main() -> None:
    rows = measure(parser().parse_args())
    if any(r.met is False for r in rows if r.figure.startswith("arrays differing")):
        raise SystemExit(1)


if __name__ == "__main__":
    main()
