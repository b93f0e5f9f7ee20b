"""What a person cannot see or reach in a window: widgets squeezed below their minimum size hint, or cut off by
their parent. Used by the test that opens every tab at a laptop's screen size (and by anyone measuring one).
"""

from __future__ import annotations

from dataclasses import dataclass

from PySide6.QtCore import QRect
from PySide6.QtWidgets import (
    QAbstractScrollArea,
    QAbstractSpinBox,
    QComboBox,
    QScrollArea,
    QScrollBar,
    QSizePolicy,
    QWidget,
)


@dataclass(frozen=True)
class Problem:
    widget: str      # class and object name (and text, if any) of the widget
    what: str        # "squeezed 120x24 < hint 160x24" or "cut by its parent: 0,0 200x30 outside 180x30"

    def __str__(self) -> str:
        return f"{self.widget}: {self.what}"


def describe(w: QWidget) -> str:
    text = ""
    for getter in ("text", "title", "placeholderText"):
        f = getattr(w, getter, None)
        if callable(f):
            try:
                t = f()
            except TypeError:
                continue
            if isinstance(t, str) and t:
                text = f" {t[:40]!r}"
                break
    chain, p = [], w.parentWidget()
    while p is not None and len(chain) < 3:
        chain.append(p.objectName() or type(p).__name__)
        p = p.parentWidget()
    return f"{type(w).__name__}{'#' + w.objectName() if w.objectName() else ''}{text} in {'/'.join(chain)}"


def _scrolled(w: QWidget) -> bool:
    """Inside a scroll area's viewport (reachable by scrolling, so being cut is not lost)."""
    p = w.parentWidget()
    while p is not None:
        if isinstance(p.parentWidget(), QAbstractScrollArea) and p is p.parentWidget().viewport():
            return True
        p = p.parentWidget()
    return False


def _ignores_hint(w: QWidget) -> bool:
    pol = w.sizePolicy()
    return (pol.horizontalPolicy() == QSizePolicy.Policy.Ignored
            and pol.verticalPolicy() == QSizePolicy.Policy.Ignored)


def layout_problems(root: QWidget, slack: int = 1) -> list[Problem]:
    """Every visible widget under ``root`` that is smaller than its minimum size hint (its layout's, or its
    own) or that sticks out of its parent's rectangle, except what a scroll area scrolls."""
    problems: list[Problem] = []
    for w in root.findChildren(QWidget):
        if not w.isVisible() or w.isWindow() or isinstance(w, QScrollBar):
            continue
        parent = w.parentWidget()
        if isinstance(parent, QAbstractScrollArea) and w is not parent.viewport():
            continue                                   # a scroll area's own frame widgets
        if isinstance(parent, (QAbstractSpinBox, QComboBox)):
            continue                                   # a spin box's or combo box's own editor, sized by its style
        hint = w.minimumSizeHint()
        minimum = w.minimumSize()
        need_w = max(hint.width(), minimum.width()) if hint.isValid() else minimum.width()
        need_h = max(hint.height(), minimum.height()) if hint.isValid() else minimum.height()
        if not _ignores_hint(w) and not isinstance(w, QScrollArea) and (
                w.width() + slack < need_w or w.height() + slack < need_h):
            problems.append(Problem(describe(w), f"squeezed {w.width()}x{w.height()} < needs {need_w}x{need_h}"))
        if parent is not None and not _scrolled(w) and w.width() > 0 and w.height() > 0:
            inside = parent.rect().adjusted(-slack, -slack, slack, slack)
            if not inside.contains(w.geometry()):
                g: QRect = w.geometry()
                problems.append(Problem(describe(w), f"cut by its parent: {g.x()},{g.y()} {g.width()}x{g.height()} "
                                                     f"outside {parent.width()}x{parent.height()}"))
    return problems
