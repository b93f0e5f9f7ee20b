"""The editor's side panel: this frame, the landmark groups, the selection, display options."""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QApplication,
    QCheckBox,
    QGridLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSizePolicy,
    QVBoxLayout,
    QWidget,
)

from hierface_core.files.landmarks import GROUP_COLOURS, GROUPS

from ..numbering import NUMBERING_TIP
from .timeline import STATE_COLOURS

_GROUP_TITLES = {
    "jaw": "Jaw", "brow_left": "Brow (left)", "brow_right": "Brow (right)", "eye_left": "Eye (left)",
    "eye_right": "Eye (right)", "nose": "Nose", "lip_outer": "Outer lip", "lip_inner": "Inner lip",
}
STATE_TITLES = {"empty": "EMPTY", "automatic": "TO REVIEW", "confirmed": "CONFIRMED"}
#: Tooltip of the side panel's buttons while there is nothing to work on.
NO_PROJECT_TIP = "Open a video first (File > New Project from Video…, Ctrl+N) or a project (File > Open Project…)"


def sync_button(button: QPushButton, action, tip: str, *, also: bool = True) -> None:
    """Enable ``button`` with its ``action`` (and ``also``); while the action is off, say why in the tooltip."""
    button.setEnabled(action.isEnabled() and also)
    button.setToolTip(tip if action.isEnabled() else NO_PROJECT_TIP)


def state_pill_style(state: str) -> str:
    c = STATE_COLOURS[state]
    fg = "#111" if state != "empty" else "#e8eaed"
    return (f"background: rgb({c.red()},{c.green()},{c.blue()}); color: {fg}; border-radius: 9px;"
            " padding: 2px 10px; font-weight: 600; font-size: 11px;")


class GroupButton(QPushButton):
    """A flat button with the group's colour swatch; click selects the group (Shift adds)."""

    def __init__(self, name: str, parent=None):
        super().__init__(parent)
        self.name = name
        r, g, b = GROUP_COLOURS[name]
        self.setText(f"  {_GROUP_TITLES[name]}")
        self.setToolTip(f"Select the {_GROUP_TITLES[name].lower()} ({GROUPS[name].count} points); Shift adds")
        self.setCursor(Qt.CursorShape.PointingHandCursor)
        self.setStyleSheet(
            "QPushButton { text-align: left; padding: 3px 6px; border: 1px solid transparent;"
            f" border-left: 10px solid rgb({r},{g},{b}); border-radius: 3px; background: transparent; }}"
            "QPushButton:hover { background: rgba(255,255,255,0.07); }")
        self.setFocusPolicy(Qt.FocusPolicy.NoFocus)


class SidePanel(QWidget):
    """Frame facts, groups, selection and display settings.

    Signals
    -------
    group_clicked(str, bool)
        A group button was clicked (``add`` when Shift was held).
    """

    group_clicked = Signal(str, bool)

    def __init__(self, actions: dict, parent=None):
        super().__init__(parent)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(8, 8, 8, 8)
        lay.setSpacing(10)

        # This frame
        box = QGroupBox("This frame")
        g = QGridLayout(box)
        self.frame_label = QLabel("-")
        self.frame_label.setObjectName("frameNumber")
        self.frame_label.setStyleSheet("#frameNumber { font-size: 17px; font-weight: 600; }")
        self.state_pill = QLabel("EMPTY")
        self.state_pill.setStyleSheet(state_pill_style("empty"))
        self.state_pill.setSizePolicy(QSizePolicy.Policy.Maximum, QSizePolicy.Policy.Maximum)
        g.addWidget(self.frame_label, 0, 0)
        g.addWidget(self.state_pill, 0, 1, Qt.AlignmentFlag.AlignRight)
        self.counts_label = QLabel("")
        self.counts_label.setWordWrap(True)
        self.counts_label.setStyleSheet("color: palette(mid);")
        g.addWidget(self.counts_label, 1, 0, 1, 2)
        # buttons of editor actions: enabled with their action (so not without a project), see _sync_buttons
        self._actions = actions
        self.action_buttons: dict[str, tuple[QPushButton, str]] = {}
        row = QHBoxLayout()
        for name in ("place_template", "copy_previous", "confirm"):
            b = QPushButton({"place_template": "Template", "copy_previous": "Copy prev.",
                             "confirm": "Confirm"}[name])
            self._action_button(b, name)
            row.addWidget(b)
        g.addLayout(row, 2, 0, 1, 2)
        lay.addWidget(box)

        # Groups
        box = QGroupBox("Groups")
        g = QGridLayout(box)
        g.setSpacing(2)
        self.group_buttons = {}
        for i, name in enumerate(GROUPS):
            b = GroupButton(name)
            b.clicked.connect(lambda _=False, n=name: self.group_clicked.emit(
                n, bool(QApplication.keyboardModifiers() & Qt.KeyboardModifier.ShiftModifier)))
            g.addWidget(b, i // 2, i % 2)
            self.group_buttons[name] = b
        lay.addWidget(box)

        # Selection
        box = QGroupBox("Selection")
        v = QVBoxLayout(box)
        self.selection_label = QLabel("nothing selected")
        self.selection_label.setWordWrap(True)
        v.addWidget(self.selection_label)
        row = QHBoxLayout()
        for name, text in (("select_all", "All"), ("select_none", "None"), ("toggle_fixed", "Fix / unfix")):
            b = QPushButton(text)
            self._action_button(b, name)
            row.addWidget(b)
        v.addLayout(row)
        lay.addWidget(box)

        # Display
        box = QGroupBox("Display")
        v = QVBoxLayout(box)
        for name, text in (("show_lines", "Contour lines (L)"), ("show_numbers", "Point numbers (I)")):
            c = QCheckBox(text)
            c.setFocusPolicy(Qt.FocusPolicy.NoFocus)
            act = actions[name]
            c.setChecked(act.isChecked())
            c.toggled.connect(act.setChecked)
            act.toggled.connect(c.setChecked)
            v.addWidget(c)
        lay.addWidget(box)
        self.display_box = box

        self._lay = lay

    def _action_button(self, button: QPushButton, name: str) -> None:
        action = self._actions[name]
        button.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        button.clicked.connect(action.trigger)
        self.action_buttons[name] = (button, action.toolTip())
        action.changed.connect(self._sync_buttons)
        sync_button(button, action, action.toolTip())

    def _sync_buttons(self) -> None:
        for name, (button, tip) in self.action_buttons.items():
            sync_button(button, self._actions[name], tip)

    def button(self, name: str) -> QPushButton:
        """The panel's button of action ``name``."""
        return self.action_buttons[name][0]

    def add_section(self, widget: QWidget) -> None:
        self._lay.addWidget(widget)

    def finish(self) -> None:
        self._lay.addStretch(1)

    # ------------------------------------------------------------------ updates
    def show_frame(self, index: int, n_frames: int, state: str) -> None:
        last = f" / {max(n_frames - 1, 0)}"          # app/numbering.py: from 0, the last index beside it
        self.frame_label.setText(f"Frame {index}<span style='font-weight:400; font-size:12px;'>{last}</span>")
        self.frame_label.setToolTip(NUMBERING_TIP)
        self.frame_label.setTextFormat(Qt.TextFormat.RichText)
        self.state_pill.setText(STATE_TITLES[state])
        self.state_pill.setStyleSheet(state_pill_style(state))

    def show_counts(self, states) -> None:
        n = len(states)
        c = sum(1 for s in states if s == "confirmed")
        a = sum(1 for s in states if s == "automatic")
        self.counts_label.setText(f"{c} confirmed, {a} to review, {n - c - a} empty")

    def show_selection(self, mask: np.ndarray, fixed: np.ndarray | None) -> None:
        n = int(mask.sum())
        if n == 0:
            self.selection_label.setText("nothing selected")
            return
        groups = [_GROUP_TITLES[name].lower() for name, gr in GROUPS.items() if mask[gr.indices].any()]
        where = "every group" if len(groups) == len(GROUPS) else ", ".join(groups)
        nf = int((mask & fixed).sum()) if fixed is not None else 0
        text = f"{n} point{'s' if n != 1 else ''} ({where})"
        if nf:
            text += f", {nf} fixed"
        self.selection_label.setText(text)
