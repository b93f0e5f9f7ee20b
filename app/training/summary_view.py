"""The model summary: everything ``hierface info MODEL`` prints, as a two-column table, with a Copy button.

The rows come from :func:`hierface_core.speech_appearance.summary.summary_rows` (the CLI's own
function) over the model folder's manifest, so the two never disagree: a label column and a text column
whose long lines wrap at the view's width; Copy puts the CLI's text on the clipboard. The folder is the open
project's model (``session.project.model``) or one given with :meth:`SummaryView.set_model_path`.
A model not saved anywhere yet is summarised from the record it carries, without a size on disk.
"""

from __future__ import annotations

import os
from pathlib import Path

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QAbstractItemView,
    QApplication,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QPushButton,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from hierface_core.errors import HierfaceError
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.speech_appearance.summary import format_rows, summary_rows, summary_title


def model_manifest(model) -> dict:
    """The manifest fields :func:`summary_rows` reads, from a model in memory."""
    return {"info": model.info, "image_size": list(model.image_size), "fps": model.fps,
            "mfcc": model.mfcc.to_dict(), "smoothing": model.smoothing, "method": model.method,
            "interpolation": model.interpolation, "speaker_norm": model.speaker_norm, "temporal": model.temporal}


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
        self.lines: list[str] = []                  # what `hierface info` prints (and Copy copies)
        self.rows: list[tuple[str, str]] = []        # the table's (label, text) rows

        top = QHBoxLayout()
        self.title = QLabel("")
        self.title.setStyleSheet("color: #bdc1c6;")
        top.addWidget(self.title, 1)
        self.copy_button = QPushButton("Copy")
        self.copy_button.setToolTip("Copy the summary to the clipboard")
        self.copy_button.clicked.connect(self.copy)
        top.addWidget(self.copy_button)
        self.table = QTableWidget(0, 2)
        self.table.setHorizontalHeaderLabels(["", ""])
        self.table.horizontalHeader().hide()
        self.table.verticalHeader().hide()
        self.table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.setSelectionMode(QAbstractItemView.SelectionMode.ContiguousSelection)
        self.table.setWordWrap(True)                 # long text wraps in its cell, under its own start
        self.table.setShowGrid(False)
        self.table.setAlternatingRowColors(True)
        self.table.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        header = self.table.horizontalHeader()
        header.setSectionResizeMode(0, QHeaderView.ResizeMode.ResizeToContents)
        header.setSectionResizeMode(1, QHeaderView.ResizeMode.Stretch)
        self.table.verticalHeader().setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(8, 8, 8, 8)
        lay.addLayout(top)
        lay.addWidget(self.table, 1)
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
            self._show("No trained model yet.", [], [])
            return
        try:
            if self.path is not None:
                manifest = HierfaceModel.read_info(self.path)
                rows = summary_rows(manifest, HierfaceModel.size_on_disk(self.path))
                self._show(f"hierface info {self.path}", rows, [summary_title(self.path)] + format_rows(rows))
            else:
                rows = [r for r in summary_rows(model_manifest(model), 0) if r[0] != "size on disk"]
                self._show("The model has not been saved yet: its record as trained", rows,
                           [summary_title("(not saved yet)")] + format_rows(rows))
        except (HierfaceError, OSError) as exc:
            message = f"cannot read the model folder {self.path}: {exc}"
            self._show("hierface info", [("error", message)], [message])

    def _show(self, title: str, rows: list[tuple[str, str]], lines: list[str]) -> None:
        self.title.setText(title)
        self.rows, self.lines = rows, lines
        self.table.setRowCount(len(rows))
        for i, (label, text) in enumerate(rows):
            for j, value in enumerate((label, text)):
                item = QTableWidgetItem(value)
                item.setTextAlignment(Qt.AlignmentFlag.AlignLeft | Qt.AlignmentFlag.AlignTop)
                if j == 0:
                    item.setForeground(Qt.GlobalColor.gray)
                self.table.setItem(i, j, item)
        self.table.resizeRowsToContents()
        self.copy_button.setEnabled(bool(lines))

    def copy(self) -> None:
        QApplication.clipboard().setText("\n".join(self.lines))
        self.status.emit("the model summary is on the clipboard")
