"""Fixtures for the GUI tests: main windows that are always closed, and projects on the sample speaker.

QT_QPA_PLATFORM=offscreen is set by the top-level conftest. Windows are made with a
temporary QSettings file and recovery folder, never the user's.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

# pytest-qt (the qtbot fixture) is a test dependency: tests/conftest.py fails the whole session with the
# install command when it is missing, before this file is even imported. Never a skip.

# The repository root first: an editable install made before app/__init__.py existed maps
# ``app`` as a namespace package (re-running ``pip install -e .`` fixes that too).
_ROOT = str(Path(__file__).resolve().parents[2])
if _ROOT not in sys.path[:1]:
    sys.path.insert(0, _ROOT)

from PySide6.QtCore import QSettings  # noqa: E402 (after the path is set)
from PySide6.QtWidgets import QApplication  # noqa: E402 (after the path is set)

from hierface_core.files.landmarks import read_landmarks_json  # noqa: E402 (after the path is set)
from hierface_core.files.project import new_project, save_project  # noqa: E402 (after the path is set)


@pytest.fixture
def make_window(qtbot, tmp_path):
    """``make_window()`` -> a shown MainWindow; every window made is closed at the end of the test."""
    from app.audio.fake import FakeBackend
    from app.main_window import MainWindow

    made = []

    def make(**kwargs):
        n = len(made)
        settings = QSettings(str(tmp_path / f"settings{n}.ini"), QSettings.Format.IniFormat)
        kwargs.setdefault("recovery_dir", tmp_path / "recovery")
        # the fake audio devices unless a test asks for real ones (tests/app/test_playback.py does)
        kwargs.setdefault("audio_backend", FakeBackend())
        win = MainWindow(settings=settings, **kwargs)
        # no modal questions in tests: unsaved changes may be dropped, a test that wants
        # another answer replaces these
        win.confirm_discard = lambda: True
        win.ask_recovery = lambda project, recovery: "recover"
        win.ask_load_landmarks = lambda video, landmarks: False   # sample.landmarks.json sits beside sample.mp4
        win.resize(1280, 820)
        win.show()
        qtbot.waitExposed(win)
        made.append(win)
        return win

    yield make
    for win in made:          # pytest-qt's own widget cleanup would run before this fixture's
        win.confirm_discard = lambda: True
        win.editor.asm.cancel()
        win.pool.shutdown(20000)
        win.close()
        win.editor.shutdown()
        win.playback.shutdown()
        win.deleteLater()
    QApplication.processEvents()


@pytest.fixture
def window(make_window):
    return make_window()


@pytest.fixture(scope="session")
def sample_truth(sample_speaker):
    """The sample speaker's exact landmarks."""
    return read_landmarks_json(sample_speaker.landmarks_path)


@pytest.fixture
def seeded_project(sample_speaker, sample_truth, tmp_path):
    """A project on the sample speaker with frames 0, 30 and 60 confirmed from the exact landmarks."""
    p = new_project(sample_speaker.video_path)
    seeds = (0, 30, 60)
    p = p.with_frames({k: (sample_truth.points[k], "confirmed", None) for k in seeds})
    path = tmp_path / "seeded.hfproj"
    save_project(path, p)
    return path
