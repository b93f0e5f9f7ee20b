"""The model summary: everything ``hierface info MODEL`` prints, read-only, with a Copy button.

The lines come from :func:`hierface_core.speech_appearance.summary.summary_lines` (the CLI's own
function) over the model folder's manifest, so the two never disagree. The folder is the open
project's model (``session.project.model``) or one given with :meth:`SummaryView.set_model_path`.
A model not saved anywhere yet is summarised from the record it carries, without a size on disk.
"""

from __future__ import annotations

import os
from pathlib import Path

from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QFontDatabase
from PySide6.QtWidgets import QApplication, QHBoxLayout, QLabel, QPlainTextEdit, QPushButton, QVBoxLayout, QWidget

from hierface_core.errors import HierfaceError
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.speech_appearance.summary import summary_lines


def model_manifest(model) -> dict:
    """The manifest fields :func:`summary_lines` reads, from a model in memory."""
    return {"info": model.info, "image_size": list(model.image_size), "fps": model.fps,
            "mfcc": model.mfcc.to_dict(), "speaker_normalisation": model.speaker_normalisation,
            "smoothing": model.smoothing}


class SummaryView(QWidget):
    """``hierface info`` in the Training tab.

    Signals
    -------
    error(object)
    status(str)
    """

    error = Signal(object)
    status = Signal(str)

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.model = None
        self.path: Path | None = None
        self._explicit: Path | None = None
        self.lines: list[str] = []

        top = QHBoxLayout()
        self.title = QLabel("")
        self.title.setStyleSheet("color: #bdc1c6;")
        top.addWidget(self.title, 1)
        self.copy_button = QPushButton("Copy")
        self.copy_button.setToolTip("Copy the summary to the clipboard")
        self.copy_button.clicked.connect(self.copy)
        top.addWidget(self.copy_button)
        self.text = QPlainTextEdit()
        self.text.setReadOnly(True)
        self.text.setLineWrapMode(QPlainTextEdit.LineWrapMode.WidgetWidth)   # nothing hidden off the side
        font = QFontDatabase.systemFont(QFontDatabase.SystemFont.FixedFont)
        self.text.setFont(font)
        self.text.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse
                                          | Qt.TextInteractionFlag.TextSelectableByKeyboard)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(8, 8, 8, 8)
        lay.addLayout(top)
        lay.addWidget(self.text, 1)
        self.set_model(None)

    def follow(self, session) -> None:
        """Show ``session``'s model whenever it changes, read from the open project's model folder (the one it
        was trained into or loaded from)."""
        def update():
            p = session.project
            self.set_model(session.model, None if p is None else p.model)
        session.model_changed.connect(update)
        update()

    def set_model_path(self, path: str | os.PathLike | None) -> None:
        """The folder the model was read from (when the open project is not the source)."""
        self._explicit = None if path is None else Path(path)
        self.set_model(self.model, self._explicit)

    def set_model(self, model, path: str | os.PathLike | None = None) -> None:
        """Summarise ``model`` (None: none), read from the folder ``path`` when given."""
        self.model = model
        self.path = Path(path) if path is not None else self._explicit
        if model is None:
            self.lines = []
            self.title.setText("No trained model yet.")
            self.text.setPlainText("")
            self.copy_button.setEnabled(False)
            return
        try:
            if self.path is not None:
                manifest = HierfaceModel.read_info(self.path)
                self.lines = summary_lines(manifest, HierfaceModel.size_on_disk(self.path), self.path)
                self.title.setText(f"hierface info {self.path}")
            else:
                self.lines = [line for line in summary_lines(model_manifest(model), 0, "(not saved yet)")
                              if not line.startswith("  size on disk")]
                self.title.setText("The model has not been saved yet: its record as trained")
        except (HierfaceError, OSError) as exc:
            self.lines = [f"cannot read the model folder {self.path}: {exc}"]
            self.title.setText("hierface info")
        self.text.setPlainText("\n".join(self.lines))
        self.copy_button.setEnabled(True)

    def copy(self) -> None:
        QApplication.clipboard().setText(self.text.toPlainText())
        self.status.emit("the model summary is on the clipboard")
