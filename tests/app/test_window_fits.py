"""The main window fits a laptop's screen: every tab at 1280x720, every control whole and reachable.

Offscreen, on the sample speaker's project with its model shown in every workspace. A widget below its minimum
size hint (a squeezed box, a clipped text) or cut by its parent is a failure; what a scroll area scrolls is
reachable and allowed. Screenshots at this size: ``python docs/screenshots.py --laptop`` (docs/laptop-*.png).
"""

from __future__ import annotations

import pytest
from layout_audit import layout_problems
from PySide6.QtWidgets import QApplication

from hierface_core.speech_appearance.model import HierfaceModel

LAPTOP = (1280, 720)


@pytest.fixture
def full_window(make_window, sample_speaker, trained_sample, qtbot):
    win = make_window()
    win.ask_load_landmarks = lambda video, landmarks: True          # every frame labelled, as a trained project
    assert win.open_path(sample_speaker.video_path)
    model = HierfaceModel.load(trained_sample)
    win.session.set_model(model)
    win.playback.set_model(model, trained_sample)
    win.resize(*LAPTOP)
    QApplication.processEvents()
    return win


def _pages(win):
    """(name, select) for every tab and every view of the Training tab."""
    pages = []
    for i in range(win.tabs.count()):
        page = win.tabs.widget(i)
        views = getattr(page, "views", None)
        if views is None:
            pages.append((win.tabs.tabText(i), lambda i=i: win.tabs.setCurrentIndex(i)))
            continue
        for j in range(views.count()):
            pages.append((f"{win.tabs.tabText(i)}/{views.tabText(j)}",
                          lambda i=i, j=j, views=views: (win.tabs.setCurrentIndex(i), views.setCurrentIndex(j))))
    return pages


def test_every_tab_fits_1280x720_with_every_control_whole(full_window, qtbot):
    win = full_window
    pages = _pages(win)
    assert [name for name, _ in pages][:1] == ["Editor"] and len(pages) >= 7
    for name, select in pages:
        select()
        QApplication.processEvents()
        hint = win.minimumSizeHint()
        assert hint.width() <= LAPTOP[0] and hint.height() <= LAPTOP[1], f"{name}: the window needs {hint.toTuple()}"
        win.resize(*LAPTOP)
        qtbot.waitUntil(lambda: win.size().toTuple() == LAPTOP, timeout=2000)
        QApplication.processEvents()
        problems = layout_problems(win)
        assert not problems, f"{name} at 1280x720:\n" + "\n".join(map(str, problems))


def test_the_audit_sees_a_squeezed_and_a_cut_widget(qtbot):
    """The check itself: a button narrower than its text and a label outside its parent are found."""
    from PySide6.QtWidgets import QLabel, QPushButton, QWidget

    root = QWidget()
    qtbot.addWidget(root)
    root.resize(300, 100)
    squeezed = QPushButton("a button with a long text", root)
    squeezed.setGeometry(0, 0, 40, 30)
    cut = QLabel("cut", root)
    cut.setGeometry(280, 0, 60, 20)
    root.show()
    QApplication.processEvents()
    found = "\n".join(map(str, layout_problems(root)))
    assert "QPushButton 'a button with a long text'" in found and "squeezed 40x30" in found
    assert "QLabel 'cut'" in found and "cut by its parent" in found
    squeezed.setGeometry(0, 0, squeezed.minimumSizeHint().width(), 30)
    cut.setGeometry(200, 0, 60, 20)
    assert layout_problems(root) == []
