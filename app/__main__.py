"""``python -m app [PROJECT_OR_VIDEO]``: start hierface.

PROJECT_OR_VIDEO is a project file (``.hfproj``), a video, or a folder of images
(a new project on it). Without one, an autosaved project that was never saved is
offered for recovery.

``python -m app --demo [-o DIR] [--headless] [--rebuild]`` (what ``./hf demo`` runs): build the sample
project (the synthetic speaker's video, its landmarks, a trained model and a sentence the model never
heard, ``hierface demo``'s files) and open the app on it in Playback, ready to press play. A sample project
already built is opened as it is, with whatever the user changed and saved; ``--rebuild`` builds it afresh (in
a new folder beside it when the user changed it). With no display, or with ``--headless``, it runs the
headless demo alone and says so.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path


def display_available(env=os.environ, platform: str = sys.platform) -> bool:
    """Whether a window can be shown: a display server on Linux (X11 or Wayland), or a Qt platform named."""
    if env.get("QT_QPA_PLATFORM"):
        return True
    if platform.startswith("linux") or platform.startswith("freebsd"):
        return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))
    return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m app", description="hierface: speech-driven facial animation")
    parser.add_argument("path", nargs="?", help="a project file (.hfproj), a video, or a folder of images")
    parser.add_argument("--demo", action="store_true",
                        help="build the sample project and open it in Playback (what ./hf demo runs)")
    parser.add_argument("-o", "--output", default="demo-output",
                        help="(--demo) folder for the demo's files (default demo-output)")
    parser.add_argument("--headless", action="store_true", help="(--demo) run the headless demo only, no window")
    parser.add_argument("--rebuild", action="store_true",
                        help="(--demo) build the sample project afresh (in a new folder beside it when you changed "
                             "it); without it an existing sample project is opened as it is")
    args = parser.parse_args(argv)
    os.environ.setdefault("LANG", "C.UTF-8")

    demo_folder = Path(args.output)
    if args.demo:
        from hierface_core.errors import HierfaceError
        from hierface_core.sample.demo import run_demo

        try:
            done = run_demo(demo_folder, rebuild=args.rebuild)
        except HierfaceError as exc:
            print(f"hierface: {exc}", file=sys.stderr)
            return exc.exit_code
        code, demo_folder = done.code, done.folder
        if args.headless or not display_available():
            why = "--headless" if args.headless else "no display (DISPLAY / WAYLAND_DISPLAY unset)"
            print(f"\n{why}: ran the headless demo only. On a desktop, `./hf demo` (or `./hf app "
                  f"{demo_folder / 'sample.hfproj'}`) opens the app on {demo_folder / 'sample.hfproj'} in Playback.")
            return code
        if code != 0:
            return code

    from PySide6.QtGui import QIcon
    from PySide6.QtWidgets import QApplication
    from threadpoolctl import threadpool_limits

    from .main_window import MainWindow
    from .resources import APP_NAME, ORGANISATION, icon_path
    from .theme import apply_theme

    # Leave a core to the GUI thread while the ASM works (2-core machines).
    threadpool_limits(max(1, (os.cpu_count() or 2) - 1))
    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setApplicationName(APP_NAME)
    app.setOrganizationName(ORGANISATION)
    apply_theme(app)
    app.setWindowIcon(QIcon(str(icon_path())))
    win = MainWindow()
    restore = stop_on_signals(win)
    try:
        win.show()
        if args.demo:
            open_demo(win, demo_folder)
        elif args.path:
            win.open_path(args.path)
        else:
            win.recover_untitled()
        code = app.exec() if win.stopped_by is None else 0   # (stopped by a signal while it opened: not shown)
    finally:
        restore()          # (main run in-process, as by a test: the signals as they were, no wake-up fd left)
    return code if win.stopped_by is None else 128 + win.stopped_by


def stop_on_signals(win):
    """SIGINT, SIGTERM and SIGHUP close ``win`` (:meth:`MainWindow.stop_for_signal`) while Qt's loop runs;
    returns the function that puts the signals' handling back (for tests).

    Python runs a signal's handler only between its own bytecodes, and Qt's event loop is C++: the signal's
    byte on a wake-up socket (``signal.set_wakeup_fd``) makes the loop call back into Python at once. A
    signal hierface was started ignoring (SIGHUP under nohup) stays ignored.
    """
    import signal
    import socket

    from PySide6.QtCore import QSocketNotifier

    reader, writer = socket.socketpair()
    reader.setblocking(False)
    writer.setblocking(False)
    received: list[int] = []

    def handler(signum, _frame):
        received.append(signum)

    installed = [sig for sig in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", None))
                 if sig is not None and signal.getsignal(sig) is not signal.SIG_IGN]
    for sig in installed:
        signal.signal(sig, handler)
    old_fd = signal.set_wakeup_fd(writer.fileno(), warn_on_full_buffer=False)
    notifier = QSocketNotifier(reader.fileno(), QSocketNotifier.Type.Read, win)

    def woke() -> None:
        try:
            reader.recv(64)
        except OSError:
            pass
        if received and win.stopped_by is None:
            win.stop_for_signal(received[0])

    notifier.activated.connect(woke)

    def restore() -> None:
        signal.set_wakeup_fd(old_fd)
        for sig in installed:
            signal.signal(sig, signal.default_int_handler if sig == signal.SIGINT else signal.SIG_DFL)
        notifier.setEnabled(False)
        reader.close()
        writer.close()

    win._signal_wakeup = (reader, writer, notifier)      # kept as long as the window
    return restore


def open_demo(win, out_dir: Path) -> None:
    """Open the demo's project in ``win`` and its unheard sentence in Playback (once the model has loaded)."""
    from hierface_core.sample.demo import DEMO_PROJECT, DEMO_SOUND

    sound = out_dir / DEMO_SOUND
    pb = win.playback

    def model_ready() -> None:
        if win.session.model is not None and pb.source is None:
            win.session.model_changed.disconnect(model_ready)
            win.tabs.setCurrentWidget(pb)
            pb.load_sound(sound)
            win.statusBar().showMessage("The demo: a sentence the model never heard, synthesized from its sound "
                                        "alone. Press Space to play", 15000)

    win.session.model_changed.connect(model_ready)
    if win.open_path(out_dir / DEMO_PROJECT):
        win.tabs.setCurrentWidget(pb)
        model_ready()


if __name__ == "__main__":
    sys.exit(main())
