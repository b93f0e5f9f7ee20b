"""The ASM section of the side panel: fit this frame, label the next N, progress and cancel."""

from __future__ import annotations

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QProgressBar,
    QPushButton,
    QSpinBox,
    QVBoxLayout,
)

from hierface_core.progress import Progress

from .side_panel import sync_button

DEFAULT_NEXT = 25


class AsmPanel(QGroupBox):
    """Controls of the ASM.

    Signals
    -------
    next_count_changed(int)
    """

    next_count_changed = Signal(int)

    def __init__(self, actions: dict, parent=None):
        super().__init__("Active shape model", parent)
        self._actions = actions
        self._running = False
        v = QVBoxLayout(self)
        self.fit_button = QPushButton("Fit this frame")
        self.fit_button.clicked.connect(actions["asm_frame"].trigger)
        self.fit_button.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        v.addWidget(self.fit_button)
        row = QHBoxLayout()
        self.next_button = QPushButton("Label next")
        self.next_button.clicked.connect(actions["asm_next"].trigger)
        self.next_button.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        self._tips = {"asm_frame": actions["asm_frame"].toolTip(), "asm_next": actions["asm_next"].toolTip()}
        for name in self._tips:
            actions[name].changed.connect(self._sync_buttons)
        self.next_count = QSpinBox()
        self.next_count.setRange(1, 100000)
        self.next_count.setValue(DEFAULT_NEXT)
        self.next_count.setSuffix(" frames")
        self.next_count.setFocusPolicy(Qt.FocusPolicy.ClickFocus)
        self.next_count.setToolTip("How many frames after this one 'Label next' (Shift+R) labels")
        self.next_count.valueChanged.connect(self.next_count_changed)
        self.next_count.editingFinished.connect(self.next_count.clearFocus)
        row.addWidget(self.next_button, 1)
        row.addWidget(self.next_count)
        v.addLayout(row)
        self.progress = QProgressBar()
        self.progress.setTextVisible(True)
        self.progress.setRange(0, 1)
        self.progress.setValue(0)
        self.progress.hide()
        self.cancel_button = QPushButton("Cancel (Esc)")
        self.cancel_button.clicked.connect(actions["cancel_job"].trigger)
        self.cancel_button.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        self.cancel_button.hide()
        prow = QHBoxLayout()
        prow.addWidget(self.progress, 1)
        prow.addWidget(self.cancel_button)
        v.addLayout(prow)
        self.status = QLabel("learns from the confirmed frames")
        self.status.setWordWrap(True)
        self.status.setStyleSheet("color: palette(mid);")
        v.addWidget(self.status)
        self._sync_buttons()

    def _sync_buttons(self) -> None:
        """The buttons follow their actions (off without a project) and are off while the ASM runs."""
        for name, button in (("asm_frame", self.fit_button), ("asm_next", self.next_button)):
            sync_button(button, self._actions[name], self._tips[name], also=not self._running)

    def set_running(self, running: bool) -> None:
        self._running = running
        self.progress.setVisible(running)
        self.cancel_button.setVisible(running)
        self._sync_buttons()
        if running:
            self.progress.setRange(0, 0)     # busy until the first report
            self.status.setText("starting…")

    def show_progress(self, p: Progress) -> None:
        self.progress.setRange(0, max(p.total, 1))
        self.progress.setValue(min(p.done, max(p.total, 1)))
        self.progress.setFormat("%v / %m")           # short: the bar is narrow beside Cancel
        self.status.setText(f"{p.stage}: {p.message}" if p.message else p.stage)   # the words wrap below it

    def show_status(self, text: str) -> None:
        self.status.setText(text)
