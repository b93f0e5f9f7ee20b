"""Helpers of the GUI tests: real mouse events on the canvas, waiting for frames and jobs."""

from __future__ import annotations

import time

import numpy as np
from PySide6.QtCore import QEvent, QPoint, QPointF, Qt
from PySide6.QtGui import QMouseEvent
from PySide6.QtTest import QTest
from PySide6.QtWidgets import QApplication


def wait_frame(qtbot, win, index: int, timeout: int = 10000) -> None:
    """Wait until the canvas shows frame ``index``."""
    qtbot.waitUntil(lambda: win.session.current_frame == index and win.editor.canvas.shown_frame == index,
                    timeout=timeout)
    QApplication.processEvents()


def widget_pos(canvas, pt) -> QPoint:
    """Viewport pixel of image point ``pt`` (x, y)."""
    scene = canvas.view.mapViewToScene(QPointF(float(pt[0]), float(pt[1])))
    return canvas.mapFromScene(scene)


def image_pos(canvas, widget_point: QPoint) -> np.ndarray:
    p = canvas.view.mapSceneToView(canvas.mapToScene(widget_point))
    return np.array([p.x(), p.y()])


def _move(vp, pos: QPoint, buttons, modifiers) -> None:
    ev = QMouseEvent(QEvent.Type.MouseMove, QPointF(pos), QPointF(vp.mapToGlobal(pos)), Qt.MouseButton.NoButton,
                     buttons, modifiers)
    QApplication.sendEvent(vp, ev)


def mouse_drag(canvas, start, end, *, button=Qt.MouseButton.LeftButton, modifiers=Qt.KeyboardModifier.NoModifier,
               steps: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Drag with real mouse events on the canvas viewport from image point ``start`` to ``end``.

    Returns the image positions the press and the release really had (after rounding to pixels).
    """
    vp = canvas.viewport()
    a, b = widget_pos(canvas, start), widget_pos(canvas, end)
    _move(vp, a, Qt.MouseButton.NoButton, Qt.KeyboardModifier.NoModifier)
    time.sleep(0.012)
    QTest.mousePress(vp, button, modifiers, a)
    for i in range(1, steps + 1):
        time.sleep(0.012)          # pyqtgraph drops mouse moves closer than 10 ms apart
        p = QPoint(round(a.x() + (b.x() - a.x()) * i / steps), round(a.y() + (b.y() - a.y()) * i / steps))
        _move(vp, p, button, modifiers)
    time.sleep(0.012)
    QTest.mouseRelease(vp, button, modifiers, b)
    QApplication.processEvents()
    return image_pos(canvas, a), image_pos(canvas, b)


def mouse_click(canvas, pt, *, button=Qt.MouseButton.LeftButton, modifiers=Qt.KeyboardModifier.NoModifier,
                double: bool = False) -> None:
    vp = canvas.viewport()
    a = widget_pos(canvas, pt)
    _move(vp, a, Qt.MouseButton.NoButton, Qt.KeyboardModifier.NoModifier)
    QTest.mouseClick(vp, button, modifiers, a)
    if double:
        # what a real double-click delivers: press, release, double-click, release
        ev = QMouseEvent(QEvent.Type.MouseButtonDblClick, QPointF(a), QPointF(vp.mapToGlobal(a)), button, button,
                         modifiers)
        QApplication.sendEvent(vp, ev)
        QTest.mouseRelease(vp, button, modifiers, a)
    QApplication.processEvents()


def wait_idle(qtbot, win, timeout: int = 120000) -> None:
    """Wait until no ASM job runs."""
    qtbot.waitUntil(lambda: not win.session.busy and not win.editor.asm.running, timeout=timeout)
    QApplication.processEvents()
