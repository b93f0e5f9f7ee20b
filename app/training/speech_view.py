"""The speech view: the training speaker's speech on its first two modes, another speaker's over it (Fig 11).

The training frames' speech parameters (eq 5) are stored with the model. "Load audio…" reads a
recording (any sound file, or a video's sound) on a worker thread, projects it through the
model's speech PCA after the model's own speaker normalisation
(:func:`~hierface_core.evaluation.inspect.compare_speech`) and draws it over them in another colour,
with the speech distance of METRICS.md (the Frechet distance of the two Gaussians; 0 for the
same distribution). The paper found animations from a new speaker convincing when the two
distributions match and poor when the new one is offset or scaled.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import QFileDialog, QHBoxLayout, QLabel, QPushButton, QVBoxLayout, QWidget

from hierface_core.errors import ModelFileError
from hierface_core.evaluation.inspect import compare_speech, training_speech
from hierface_core.files.audio import load_audio
from hierface_core.progress import Progress

from ..widgets import dark_plot
from ..workers import Worker, WorkerPool

TRAINING_COLOUR = (138, 180, 248)
OTHER_COLOUR = (249, 171, 0)
AUDIO_FILTER = ("Sound or video (*.wav *.flac *.ogg *.mp3 *.m4a *.aac *.mp4 *.m4v *.mov *.mkv *.avi *.mpg "
                "*.mpeg *.webm);;All files (*)")


def _compare(model, path: Path):
    """Worker job: read ``path``'s sound and compare it with the training speech of ``model``."""
    yield Progress("speech", 0, 2, f"reading {path.name}")
    audio = load_audio(path)
    yield Progress("speech", 1, 2, "speech parameters")
    return compare_speech(model, audio)


def _pad2(s: np.ndarray) -> np.ndarray:
    """The first two columns of ``s`` (a zero column added for a one-mode speech model)."""
    s = np.asarray(s, dtype=np.float64)
    return s[:, :2] if s.shape[1] >= 2 else np.c_[s[:, :1], np.zeros(len(s))]


class SpeechView(QWidget):
    """Fig 11: two speakers in the model's speech space.

    Signals
    -------
    error(object)
    status(str)

    Attributes
    ----------
    comparison : SpeechComparison or None
        The last recording compared with the training speech.
    audio_path : Path or None
    """

    error = Signal(object)
    status = Signal(str)

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.model = None
        self.training: np.ndarray | None = None
        self.comparison = None
        self.audio_path: Path | None = None
        self.loading = False
        self._job = None
        self.pool = WorkerPool(1, self)       # own thread: a recording never waits behind training

        top = QHBoxLayout()
        self.load_button = QPushButton("Load audio…")
        self.load_button.setToolTip("Read a second speaker's recording (WAV, FLAC, Ogg, MP3, or a video's "
                                    "sound) and draw its speech parameters over the training speaker's")
        self.load_button.clicked.connect(self._menu_load)
        top.addWidget(self.load_button)
        self.file_label = QLabel("")
        self.file_label.setStyleSheet("color: #bdc1c6;")
        top.addWidget(self.file_label, 1)
        self.distance_label = QLabel("")
        self.distance_label.setTextFormat(Qt.TextFormat.RichText)
        self.distance_label.setToolTip("METRICS.md's speech distance: the Frechet distance between Gaussians "
                                       "fitted to the two speakers' speech parameters, in the training "
                                       "speaker's speech PCA space (0: the same distribution)")
        top.addWidget(self.distance_label)

        self.plot = dark_plot("")
        self.plot.setMinimumSize(320, 260)
        self.legend = self.plot.addLegend(offset=(-10, 10), labelTextColor="#e8eaed",
                                          brush=pg.mkBrush(32, 33, 36, 200))
        self.train_item = pg.ScatterPlotItem(size=5, pen=None, brush=pg.mkBrush(*TRAINING_COLOUR, 150))
        self.other_item = pg.ScatterPlotItem(size=5, pen=None, brush=pg.mkBrush(*OTHER_COLOUR, 190))
        self.other_item.setZValue(2)
        self.plot.addItem(self.train_item)
        self.plot.addItem(self.other_item)
        self.plot.setLabel("bottom", "speech parameter s1", color="#bdc1c6")
        self.plot.setLabel("left", "speech parameter s2", color="#bdc1c6")
        self.note = QLabel("")
        self.note.setWordWrap(True)
        self.note.setStyleSheet("color: #bdc1c6;")
        self.hint = QLabel("")
        self.hint.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.hint.setWordWrap(True)
        self.hint.setStyleSheet("color: #9aa0a6; font-size: 13px;")

        lay = QVBoxLayout(self)
        lay.setContentsMargins(8, 8, 8, 8)
        lay.addLayout(top)
        lay.addWidget(self.plot, 1)
        lay.addWidget(self.note)
        lay.addWidget(self.hint, 1)
        self.set_model(None)

    # ------------------------------------------------------------------ model
    def follow(self, session) -> None:
        """Show ``session``'s model whenever it changes."""
        session.model_changed.connect(lambda: self.set_model(session.model))
        self.set_model(session.model)

    def set_model(self, model) -> None:
        self.model = model
        self.comparison = None
        self.audio_path = None
        self.training = None
        self.other_item.setData([], [])
        self.train_item.setData([], [])
        self.legend.clear()
        self.file_label.setText("")
        self.distance_label.setText("")
        self._job = None
        self._set_loading(False)
        problem = None
        if model is None:
            problem = "No trained model yet: train one, or open a project that has one."
        else:
            try:
                self.training = training_speech(model)
            except ModelFileError as exc:
                problem = (f"This model has no training speech to show: {exc}. The other views work; "
                           "train the model again to compare speakers here.")
        self.hint.setText(problem or "")
        self.hint.setVisible(problem is not None)
        self.plot.setVisible(problem is None)
        self.note.setVisible(problem is None)
        self.load_button.setEnabled(problem is None)
        if problem is not None:
            return
        s = _pad2(self.training)
        self.train_item.setData(s[:, 0], s[:, 1])
        self.legend.clear()
        self.legend.addItem(self.train_item, f"training speaker ({len(s)} frames)")
        n_s = self.training.shape[1]
        self.plot.setTitle(f"Training speaker: {len(s)} frames in the speech space ({n_s} modes; the first two "
                           "shown, the paper's Fig 11)", color="#e8eaed", size="10pt")
        self.note.setText("Load a second speaker's recording to draw it over these and measure how far its "
                          "speech lies from the training speaker's (the speech distance: 0 for the same "
                          "distribution). The paper found that a new speaker whose distribution matches the "
                          "training speaker's animates well, and one offset or scaled from it poorly.")
        self.plot.enableAutoRange()

    # ------------------------------------------------------------------ loading
    def _set_loading(self, on: bool) -> None:
        self.loading = on
        self.load_button.setEnabled(not on and self.training is not None)
        self.load_button.setText("Reading…" if on else "Load audio…")

    def _menu_load(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Load a second speaker's recording", str(Path.home()),
                                              AUDIO_FILTER)
        if path:
            self.load_audio(path)

    def load_audio(self, path: str | os.PathLike) -> bool:
        """Compare the recording at ``path`` with the training speech (on a worker thread)."""
        if self.model is None or self.training is None or self.loading:
            return False
        path = Path(path)
        model = self.model
        w = Worker(lambda: _compare(model, path), name=f"compare {path.name}")
        w.signals.finished.connect(lambda result, m=model, p=path: self._compared(m, p, result))
        w.signals.error.connect(lambda exc, m=model: self._failed(m, exc))
        w.signals.done.connect(lambda m=model: self._set_loading(False) if m is self.model else None)
        self._job = w
        self._set_loading(True)
        self.file_label.setText(f"reading {path.name}…")
        self.status.emit(f"reading {path.name}…")
        self.pool.start(w)
        return True

    def _failed(self, model, exc) -> None:
        if model is not self.model:
            return
        self.file_label.setText("")
        self.error.emit(exc)

    def _compared(self, model, path: Path, result) -> None:
        if model is not self.model:      # another model came in meanwhile
            return
        self.comparison = result
        self.audio_path = path
        s = _pad2(result.other)
        self.other_item.setData(s[:, 0], s[:, 1])
        self.legend.clear()
        self.legend.addItem(self.train_item, f"training speaker ({len(self.training)} frames)")
        self.legend.addItem(self.other_item, f"{path.name} ({len(s)} frames)")
        self.file_label.setText(f"{path.name}: {len(s)} frames of speech")
        self.distance_label.setText(f"speech distance <b style='color: rgb{OTHER_COLOUR}; font-size: 15px;'>"
                                    f"{result.distance:.2f}</b>")
        self.plot.enableAutoRange()
        self.status.emit(f"{path.name}: speech distance {result.distance:.2f} from the training speaker")
