"""Render the documentation screenshots offscreen: ``python docs/screenshots.py [OUT_DIR]`` (a tool of the docs,
not part of the app).

Uses only the embedded synthetic sample speaker (generated into a temporary folder):
five frames confirmed from its exact landmarks, the real ASM labelling the frames
after them, a frame under review with its mouth selected and two points fixed.
Writes ``editor.png`` and ``editor-help.png`` (default ``docs/``).

``--training`` renders the Training tab's views instead, on a model trained (with ``hierface
train``) on the same sample speaker, with a second synthetic recording (another eSpeak voice)
in the speech view: ``training-modes.png``, ``training-clusters.png``, ``training-speech.png``,
``training-summary.png``. ``--model``, ``--video`` and ``--audio`` show another model instead
(to look at, e.g. one trained on ``../shared/data``; such pictures stay out of the repository).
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


def _load_and_play(app, pb, backend, sound: Path) -> None:
    """Synthesize ``sound`` in the Playback tab ``pb``, play 1.2 s of it on the fake device ``backend`` and
    pause: the drift line and the playhead are real."""
    pb.load_sound(sound)
    end = time.monotonic() + 300
    while (pb.clip is None or pb._job is not None) and time.monotonic() < end:
        _spin(app, 0.05)
    pb.play()
    pb._timer.stop()
    for _ in range(240):
        backend.clock.advance(0.005)
        pb.tick()
    pb.pause()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python docs/screenshots.py")
    parser.add_argument("out", nargs="?", default="docs", help="folder for editor.png and editor-help.png")
    parser.add_argument("--size", default="1440x900", help="window size, WxH")
    parser.add_argument("--training", action="store_true", help="the Training tab's views instead of the editor")
    parser.add_argument("--model", help="(--training) this model folder instead of one trained on the sample")
    parser.add_argument("--video", help="(--training --model) the model's training video")
    parser.add_argument("--audio", help="(--training) this second recording instead of a synthetic one")
    parser.add_argument("--playback", action="store_true",
                        help="the Playback tab (a sentence the sample model never heard) and its live view")
    parser.add_argument("--laptop", action="store_true",
                        help="every tab and view at a laptop's 1280x720 (or --size) on the demo project: "
                             "laptop-*.png")
    args = parser.parse_args(argv)
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    os.environ.setdefault("LANG", "C.UTF-8")
    if args.laptop and args.size == parser.get_default("size"):
        args.size = "1280x720"
    width, height = (int(v) for v in args.size.lower().split("x"))
    if args.laptop:
        return laptop_screenshots(Path(args.out), (width, height))
    if args.playback:
        return playback_screenshots(Path(args.out), (width, height), model=args.model, sound=args.audio)
    if args.training:
        return training_screenshots(Path(args.out), (width, height), model=args.model, video=args.video,
                                    audio=args.audio)

    from PySide6.QtCore import QSettings
    from PySide6.QtWidgets import QApplication
    from threadpoolctl import threadpool_limits

    from app.main_window import MainWindow
    from app.theme import apply_theme
    from hierface_core.files.landmarks import GROUPS, read_landmarks_json
    from hierface_core.files.project import new_project, save_project
    from hierface_core.sample.speaker import make_sample_speaker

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


def training_screenshots(out: Path, size: tuple[int, int], *, model: str | None = None, video: str | None = None,
                         audio: str | None = None) -> int:
    """The Training tab's four views, each in a window of ``size``, into ``out/training-*.png``."""
    import contextlib

    import soundfile as sf
    from PySide6.QtCore import QSettings
    from PySide6.QtWidgets import QApplication
    from threadpoolctl import threadpool_limits

    from app.main_window import MainWindow
    from app.theme import apply_theme
    from hierface_core import cli
    from hierface_core.files.landmarks import read_landmarks_json
    from hierface_core.files.project import new_project, save_project
    from hierface_core.sample.speaker import TEST_SENTENCE, make_sample_speaker, speak_phrases
    from hierface_core.speech_appearance.model import HierfaceModel

    threadpool_limits(1)
    out.mkdir(parents=True, exist_ok=True)
    app = QApplication.instance() or QApplication(sys.argv[:1])
    apply_theme(app)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if model is None:
            speaker = make_sample_speaker(tmp / "sample")
            folder = tmp / "sample" / "sample.model"
            with open(os.devnull, "w") as quiet, contextlib.redirect_stdout(quiet), contextlib.redirect_stderr(quiet):
                code = cli.main(["train", str(speaker.video_path), "--landmarks", str(speaker.landmarks_path),
                                 "-o", str(folder)])
            if code:
                raise SystemExit("training the sample speaker's model failed")
            video_path = speaker.video_path
            truth = read_landmarks_json(speaker.landmarks_path)
        else:
            folder = Path(model)
            if video is None:
                raise SystemExit("--model needs --video (the model's training video)")
            video_path, truth = Path(video), None
        if audio is None:
            # a second speaker: another eSpeak voice, faster, on a sentence the model never heard
            samples, rate, _ = speak_phrases([TEST_SENTENCE, "she sells sea shells by the sea shore"],
                                             voice="en-us", rate_wpm=185)
            audio = tmp / "second-speaker.wav"
            sf.write(str(audio), samples, rate, subtype="PCM_16")
        project = new_project(video_path)
        if truth is not None:
            project = project.with_landmarks(truth)
        if hasattr(project, "with_model"):
            project = project.with_model(folder)
        path = tmp / "talk.hfproj"
        save_project(path, project)

        settings = QSettings(str(tmp / "settings.ini"), QSettings.Format.IniFormat)
        win = MainWindow(settings=settings, recovery_dir=tmp / "recovery")
        win.confirm_discard = lambda: True
        win.ask_load_landmarks = lambda *_: False
        win.resize(*size)
        win.show()
        win.open_project(path)
        s, ws = win.session, win.training
        end = time.monotonic() + 60
        while s.model is None and time.monotonic() < end:     # the project's model, loaded in a worker
            _spin(app, 0.05)
        if s.model is None:
            s.set_model(HierfaceModel.load(folder))
        if s.project.model is None:
            ws.summary_view.set_model_path(folder)
        win.tabs.setCurrentWidget(ws)
        _spin(app, 0.3)
        names = []

        def shot(view, name: str) -> None:
            ws.views.setCurrentWidget(view)
            _spin(app, 0.5)
            win.grab().save(str(out / f"training-{name}.png"))
            names.append(f"training-{name}.png")

        mv = ws.mode_view
        mv.set_node(s.model.hierarchy.root.name)
        mv.set_kind("appearance")
        mv.set_sds([1.6, -0.8])
        mv.pair_mode.setCurrentIndex(0)
        mv.show_pair()
        mv.sliders[0].setFocus()
        win.statusBar().showMessage("Drag a slider (or focus it and use the arrow keys): the face follows; "
                                    "R resets")
        shot(mv, "modes")
        cv = ws.cluster_view
        node = cv.node
        # a point away from the crowd: the training frame farthest from its cluster's centre
        d = np.linalg.norm(node.train_params[:, :2] - node.clusters.centres[cv.labels, :2], axis=1)
        cv.select(int(np.argmax(d)))
        end = time.monotonic() + 30
        while cv.shown_frame is None and time.monotonic() < end:
            _spin(app, 0.05)
        win.statusBar().showMessage("Click a point: its training frame, its cluster; Show in editor goes there")
        shot(cv, "clusters")
        sv = ws.speech_view
        sv.load_audio(audio)
        end = time.monotonic() + 120
        while sv.loading and time.monotonic() < end:
            _spin(app, 0.05)
        shot(sv, "speech")
        win.statusBar().showMessage("Everything hierface info prints; Copy puts it on the clipboard")
        shot(ws.summary_view, "summary")
        win.session.set_project(None)
        win.close()
        win.pool.shutdown(10000)
        win.editor.shutdown()
    print("wrote " + ", ".join(str(out / n) for n in names))
    return 0


def playback_screenshots(out: Path, size: tuple[int, int], *, model: str | None = None,
                         sound: str | None = None) -> int:
    """The Playback tab on the demo's project, paused mid-sentence, and its live view fed by the fake
    microphone with the same sentence: ``out/playback.png``, ``out/playback-live.png``."""
    import contextlib

    from PySide6.QtCore import QSettings
    from PySide6.QtWidgets import QApplication
    from threadpoolctl import threadpool_limits

    from app.audio.fake import FakeBackend
    from app.main_window import MainWindow
    from app.theme import apply_theme
    from hierface_core.files.audio import load_audio
    from hierface_core.sample.demo import DEMO_PROJECT, DEMO_SOUND, run_demo
    from hierface_core.speech.resample import resample

    threadpool_limits(1)
    out.mkdir(parents=True, exist_ok=True)
    app = QApplication.instance() or QApplication(sys.argv[:1])
    apply_theme(app)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        demo = tmp / "demo"
        with open(os.devnull, "w") as quiet, contextlib.redirect_stdout(quiet), contextlib.redirect_stderr(quiet):
            run_demo(demo, stream=quiet)           # a new folder: always built
        sound_path = Path(sound) if sound else demo / DEMO_SOUND
        speech = load_audio(sound_path)
        mic = resample(speech.samples, speech.rate, 16000).astype(np.float32)
        backend = FakeBackend(input_signal=np.tile(mic, 3))
        settings = QSettings(str(tmp / "settings.ini"), QSettings.Format.IniFormat)
        win = MainWindow(settings=settings, recovery_dir=tmp / "recovery", audio_backend=backend)
        win.confirm_discard = lambda: True
        win.resize(*size)
        win.show()
        pb = win.playback
        if model is not None:
            from hierface_core.speech_appearance.model import HierfaceModel

            pb.set_model(HierfaceModel.load(model), Path(model))
        else:
            win.open_path(demo / DEMO_PROJECT)
        end = time.monotonic() + 60
        while pb.model is None and time.monotonic() < end:
            _spin(app, 0.05)
        win.tabs.setCurrentWidget(pb)
        _load_and_play(app, pb, backend, sound_path)
        win.statusBar().showMessage("Space plays and pauses; click or drag the timeline to seek")
        _spin(app, 0.5)
        win.grab().save(str(out / "playback.png"))
        pb.start_live()
        for _ in range(300):
            backend.clock.advance(0.01)
            _spin(app, 0.004)
        _spin(app, 0.5)
        pb._update_live_stats()
        win.statusBar().showMessage("Live: the microphone animates the face as it is spoken")
        _spin(app, 0.2)
        win.grab().save(str(out / "playback-live.png"))
        pb.stop_live()
        win.session.set_project(None)
        win.close()
        win.pool.shutdown(10000)
        win.editor.shutdown()
    print(f"wrote {out / 'playback.png'}, {out / 'playback-live.png'}")
    return 0


def laptop_screenshots(out: Path, size: tuple[int, int]) -> int:
    """Every tab, and every view of the Training tab, at ``size`` (a laptop's 1280x720) on the demo project:
    its sentence synthesized in Playback, its model evaluated on that sentence in Report. ``out/laptop-*.png``."""
    import contextlib

    from PySide6.QtCore import QSettings
    from PySide6.QtWidgets import QApplication
    from threadpoolctl import threadpool_limits

    from app.audio.fake import FakeBackend
    from app.main_window import MainWindow
    from app.theme import apply_theme
    from hierface_core.evaluation.evaluate import evaluate_video
    from hierface_core.progress import run
    from hierface_core.sample.demo import DEMO_PROJECT, DEMO_SOUND, run_demo

    threadpool_limits(1)
    out.mkdir(parents=True, exist_ok=True)
    app = QApplication.instance() or QApplication(sys.argv[:1])
    apply_theme(app)
    written = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        demo = tmp / "demo"
        with open(os.devnull, "w") as quiet, contextlib.redirect_stdout(quiet), contextlib.redirect_stderr(quiet):
            run_demo(demo, stream=quiet)
        backend = FakeBackend()
        settings = QSettings(str(tmp / "settings.ini"), QSettings.Format.IniFormat)
        win = MainWindow(settings=settings, recovery_dir=tmp / "recovery", audio_backend=backend)
        win.confirm_discard = lambda: True
        win.show()
        win.resize(*size)
        win.open_path(demo / DEMO_PROJECT)
        end = time.monotonic() + 60
        while win.session.model is None and time.monotonic() < end:
            _spin(app, 0.05)
        pb, tr = win.playback, win.training
        sound = demo / DEMO_SOUND
        _load_and_play(app, pb, backend, sound)
        report = run(evaluate_video(win.session.model, sound, sound.with_name("clip.landmarks.json"), render=True,
                                    model_path=demo / "model"))
        tr.report_view.show_report(report.data, report=report)
        tr.cluster_view.select(120)
        win.session.set_current_frame(120)

        def shot(name: str) -> None:
            _spin(app, 0.6)
            assert win.size().toTuple() == size, (name, win.size().toTuple())
            path = out / f"laptop-{name}.png"
            win.grab().save(str(path))
            written.append(path.name)

        win.tabs.setCurrentWidget(win.editor)
        shot("editor")
        win.tabs.setCurrentWidget(tr)
        for i in range(tr.views.count()):
            tr.views.setCurrentIndex(i)
            shot(f"training-{tr.views.tabText(i).lower()}")
        win.tabs.setCurrentWidget(pb)
        shot("playback")
        win.session.set_project(None)
        win.close()
        win.pool.shutdown(10000)
        win.editor.shutdown()
        win.playback.shutdown()
    print(f"wrote {', '.join(written)} in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
