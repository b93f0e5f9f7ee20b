"""Slider-to-screen update rate of the Training tab's mode viewer at 512x512. Target: >= 60 updates/s median.

A real MainWindow (offscreen) shows a model in the Training tab's mode viewer. For N steps of the first
mode's slider, one update is timed from ``slider.setValue(v)`` (the instance is drawn on valueChanged and
handed to the ImageItem) until its pixels are on screen: the events are processed (the view's paint runs)
and the view is grabbed (one more paint of the scene into a pixmap, so the figure is, if anything,
pessimistic). Every grabbed picture is checked to differ from the one before (a step that did not reach
the screen would not count). Reported per kind (shape, texture, combined appearance) on the root and mouth
nodes: updates per second at the median and at the 90th percentile of the update times.

Models: the embedded synthetic sample speaker (trained into a temporary folder) and, when
../shared/data/cnn2 exists, a model trained on it with ``hierface train`` (512x512 video; trained into a
temporary folder, or pass ``--cnn2-model`` to reuse one).

    .venv/bin/python bench/bench_mode_slider.py [--steps 120] [--cnn2-model PATH] [--no-cnn2]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import DATA, Row, trained_model  # (importing _common puts the repository on sys.path)
from threadpoolctl import threadpool_limits

BENCH = Path(__file__).stem
TARGET = 60.0
KINDS = ("shape", "texture", "appearance")


def _qimage_array(img) -> np.ndarray:
    from PySide6.QtGui import QImage

    img = img.convertToFormat(QImage.Format.Format_Grayscale8)
    ptr = img.constBits()
    a = np.frombuffer(ptr, np.uint8, img.bytesPerLine() * img.height()).reshape(img.height(), img.bytesPerLine())
    return a[:, :img.width()].copy()


def run_case(app, view, node: str, kind: str, steps: int) -> tuple[float, float, int]:
    """(median updates/s, p90 updates/s, steps whose picture did not change) for one node and kind."""
    view.set_node(node)
    view.set_kind(kind)
    view.reset()
    slider = view.sliders[0]
    # sweep -3..+3 s.d. and back, never repeating a value twice in a row
    lo, hi = slider.minimum(), slider.maximum()
    values = np.round(np.concatenate([np.linspace(lo, hi, steps // 2), np.linspace(hi, lo, steps - steps // 2)[1:]]))
    values = [int(v) for v in values] + [0]
    for _ in range(3):                       # warm up (maps, caches)
        slider.setValue(values[1])
        app.processEvents()
        view.canvas.grab()
        slider.setValue(values[0])
        app.processEvents()
        view.canvas.grab()
    times, unchanged = [], 0
    prev = _qimage_array(view.canvas.grab().toImage())
    for v in values[1:]:
        t0 = time.perf_counter()
        slider.setValue(v)
        app.processEvents()
        pix = view.canvas.grab()
        t1 = time.perf_counter()
        assert np.asarray(view.canvas.image.image) is view.shown or np.array_equal(view.canvas.image.image, view.shown)
        now = _qimage_array(pix.toImage())
        if np.array_equal(now, prev):
            unchanged += 1
        prev = now
        times.append(t1 - t0)
    med = statistics.median(times)
    p90 = float(np.percentile(times, 90))
    return 1.0 / med, 1.0 / p90, unchanged


def parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=120)
    parser.add_argument("--cnn2-model", type=Path, default=None, help="a model already trained on cnn2")
    parser.add_argument("--no-cnn2", action="store_true")
    return parser


def measure(args: argparse.Namespace) -> list[Row]:
    """Every case (model, node, kind) swept ``args.steps`` times; prints the script's report."""
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    threadpool_limits(1)

    from PySide6.QtCore import QSettings
    from PySide6.QtWidgets import QApplication

    from app.main_window import MainWindow
    from app.theme import apply_theme
    from hierface_core import cli
    from hierface_core.sample.speaker import make_sample_speaker
    from hierface_core.speech_appearance.model import HierfaceModel

    app = QApplication.instance() or QApplication(sys.argv[:1])
    apply_theme(app)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        speaker = make_sample_speaker(tmp / "sample")
        sample_model = tmp / "sample-model"
        with open(os.devnull, "w") as quiet, contextlib.redirect_stdout(quiet), contextlib.redirect_stderr(quiet):
            code = cli.main(["train", str(speaker.video_path), "--landmarks", str(speaker.landmarks_path),
                             "-o", str(sample_model)])
        assert code == 0, "training the sample speaker failed"
        models = [("sample 256x256", sample_model)]
        if not args.no_cnn2:
            if args.cnn2_model is not None:
                models.append(("cnn2 512x512", args.cnn2_model))
            elif (DATA / "cnn2" / "cnn2_train.mp4").exists():
                print("training a model on ../shared/data/cnn2 (hierface train) ...", flush=True)
                models.append(("cnn2 512x512", trained_model(tmp, DATA)))
            else:
                print(f"(no {DATA / 'cnn2'}: the cnn2 rows are skipped)")
        settings = QSettings(str(tmp / "settings.ini"), QSettings.Format.IniFormat)
        win = MainWindow(settings=settings, recovery_dir=tmp / "recovery")
        win.confirm_discard = lambda: True
        win.resize(1440, 900)
        win.show()
        win.tabs.setCurrentWidget(win.training)
        view = win.training.mode_view
        win.training.views.setCurrentWidget(view)
        for name, path in models:
            model = HierfaceModel.load(path)
            win.session.set_model(model)
            app.processEvents()
            root = model.hierarchy.root.name
            nodes = [root] + (["mouth"] if "mouth" in model.nodes else [])
            for node in nodes:
                for kind in KINDS:
                    med, p90, unchanged = run_case(app, view, node, kind, args.steps)
                    rows.append((name, node, kind, med, p90, unchanged))
                    print(f"  {name:15s} {node:6s} {kind:10s} median {med:6.1f}/s  p90 {p90:6.1f}/s", flush=True)
        win.session.set_model(None)
        win.close()
    print()
    print(f"Mode viewer, slider step to pixels on screen, 512x512 instance, {args.steps} steps per case "
          f"(target >= {TARGET:.0f} updates/s median)")
    print(f"{'model':16s} {'node':7s} {'kind':11s} {'median /s':>10s} {'p90 /s':>8s}  target")
    figures = []
    for name, node, kind, med, p90, unchanged in rows:
        hit = med >= TARGET
        note = "" if unchanged == 0 else f"  ({unchanged} steps did not change the picture)"
        print(f"{name:16s} {node:7s} {kind:11s} {med:10.1f} {p90:8.1f}  >= {TARGET:.0f} "
              f"{'ok' if hit else 'MISSED'}{note}")
        figures.append(Row.of(BENCH, f"{name} {node} {kind} median", med, "updates/s", f">= {TARGET:g}"))
    figures.append(Row.of(BENCH, "steps that did not change the picture (all cases)",
                          sum(r[5] for r in rows), "steps", "== 0"))
    return figures


def main() -> int:
    rows = measure(parser().parse_args())
    return 0 if all(r.met is not False for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
