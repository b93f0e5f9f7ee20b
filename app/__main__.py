"""``python -m app [PROJECT_OR_VIDEO]``: start the hierface editor.

PROJECT_OR_VIDEO is a project file (``.hfproj``), a video, or a folder of images
(a new project on it). Without one, an autosaved project that was never saved is
offered for recovery.
"""

from __future__ import annotations

import argparse
import os
import sys


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m app", description="hierface landmark editor")
    parser.add_argument("path", nargs="?", help="a project file (.hfproj), a video, or a folder of images")
    args = parser.parse_args(argv)
    os.environ.setdefault("LANG", "C.UTF-8")

    from PySide6.QtGui import QIcon
    from PySide6.QtWidgets import QApplication
    from threadpoolctl import threadpool_limits

    from . import APP_NAME, ORGANISATION
    from .main_window import MainWindow
    from .resources import icon_path
    from .theme import apply_theme

    # Leave a core to the GUI thread while the ASM works (2-core machines).
    threadpool_limits(max(1, (os.cpu_count() or 2) - 1))
    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setApplicationName(APP_NAME)
    app.setOrganizationName(ORGANISATION)
    apply_theme(app)
    app.setWindowIcon(QIcon(str(icon_path())))
    win = MainWindow()
    win.show()
    if args.path:
        win.open_path(args.path)
    else:
        win.recover_untitled()
    return app.exec()


if __name__ == "__main__":
    sys.exit(main())
