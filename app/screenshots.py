"""Render the editor's documentation screenshots offscreen: ``python -m app.screenshots [OUT_DIR]``.

Uses only the embedded synthetic sample speaker (generated into a temporary folder):
five frames confirmed from its exact landmarks, the real ASM labelling the frames
after them, a frame under review with its mouth selected and two points fixed.
Writes ``editor.png`` and ``editor-help.png`` (default ``docs/``).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _spin(app, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        app.processEvents()
        time.sleep(0.01)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m app.screenshots")
    parser.add_argument("out", nargs="?", default="docs", help="folder for editor.png and editor-help.png")
    parser.add_argument("--size", default="1440x900", help="window size, WxH")
    args = parser.parse_args(argv)
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    os.environ.setdefault("LANG", "C.UTF-8")
    width, height = (int(v) for v in args.size.lower().split("x"))

    from PySide6.QtCore import QSettings
    from PySide6.QtWidgets import QApplication
    from threadpoolctl import threadpool_limits

    from hierface_core.files.landmarks import GROUPS, read_landmarks_json
    from hierface_core.files.project import new_project, save_project
    from hierface_core.sample import make_sample_speaker

    from .main_window import MainWindow
    from .theme import apply_theme

    threadpool_limits(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    app = QApplication.instance() or QApplication(sys.argv[:1])
    apply_theme(app)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        speaker = make_sample_speaker(tmp / "sample")
        truth = read_landmarks_json(speaker.landmarks_path)
        seeds = (0, 40, 80, 120, 160)
        project = new_project(speaker.video_path).with_frames(
            {k: (truth.points[k], "confirmed", None) for k in seeds})
        path = tmp / "sample" / "sample.hfproj"
        save_project(path, project)

        settings = QSettings(str(tmp / "settings.ini"), QSettings.Format.IniFormat)
        win = MainWindow(settings=settings, recovery_dir=tmp / "recovery")
        win.confirm_discard = lambda: True
        win.resize(width, height)
        win.show()
        win.open_project(path)
        s = win.session
        _spin(app, 0.5)
        # the ASM labels the 60 frames after frame 160; five of them are then reviewed
        s.set_current_frame(160)
        win.editor.asm_panel.next_count.setValue(60)
        win.actions["asm_next"].trigger()
        while s.busy:
            _spin(app, 0.05)
        for k in range(161, 166):
            s.set_state(k, "confirmed")
        s.set_current_frame(178)
        _spin(app, 0.6)
        # under review: the mouth selected, the two mouth corners fixed
        mask = np.zeros(82, bool)
        mask[[62, 68]] = True
        s.set_selection(mask)
        win.actions["toggle_fixed"].trigger()
        lips = np.zeros(82, bool)
        lips[GROUPS["lip_outer"].indices] = True
        lips[GROUPS["lip_inner"].indices] = True
        s.set_selection(lips)
        pts = s.project.landmarks.points[178]
        win.editor.canvas.zoom_to_points(pts, margin=0.42)
        win.statusBar().showMessage("frame 178: labelled by the ASM, to review. Enter confirms, N goes to the "
                                    "next frame to review")
        _spin(app, 0.6)
        # the pointer rests on a lip point
        win.editor._hovered(65)
        win.editor.canvas.shape._set_hover(65, None)
        win.editor.position_label.setText(
            f"x {pts[65, 0]:7.1f}   y {pts[65, 1]:7.1f}   zoom {win.editor.canvas.zoom_percent():.0f}%")
        _spin(app, 0.3)
        win.grab().save(str(out / "editor.png"))
        win.actions["help"].trigger()
        _spin(app, 0.3)
        win.grab().save(str(out / "editor-help.png"))
        win.help_overlay.close_overlay()
        win.session.set_project(None)
        win.close()
        win.editor.shutdown()
    print(f"wrote {out / 'editor.png'} and {out / 'editor-help.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
