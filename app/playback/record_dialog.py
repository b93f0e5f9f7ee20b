"""Record from the microphone into a file: a level meter, Stop, then Keep (save as) or Discard.

The samples go to a temporary WAV as they arrive (:class:`~app.audio.capture.Recorder`), so a crash
loses at most the last blocks and memory does not grow with the recording's length. Keep renames the
file into place (never over a file hierface did not write); Discard, or closing the dialog, deletes it.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

from PySide6.QtCore import QTimer, Signal
from PySide6.QtWidgets import (
    QDialog,
    QFileDialog,
    QHBoxLayout,
    QLabel,
    QProgressBar,
    QPushButton,
    QVBoxLayout,
)

from hierface_core.errors import HierfaceError

#: The meter's range, dBFS.
METER_FLOOR_DB = -60.0


#: The dialog's heading while it records, and once it stopped.
RECORDING_TEXT = "Recording… speak, then press Stop."
STOPPED_TEXT = "Stopped. Keep the recording to synthesize it, or Discard it."


class RecordDialog(QDialog):
    """Records from input device ``device`` of ``backend`` into a WAV.

    Parameters
    ----------
    backend : AudioBackend
    device : int or None
    folder : Path, optional
        Where Keep proposes to save (the project's folder).
    rate : int
        Recording rate, Hz.

    Signals
    -------
    kept(object)
        The Path of the kept recording.
    failed(object)
        An exception to show.
    """

    kept = Signal(object)
    failed = Signal(object)

    def __init__(self, backend, device, *, folder: Path | None = None, rate: int = 48000, parent=None):
        super().__init__(parent)
        from ..audio.capture import Capture, Recorder

        self.setWindowTitle("Record from the microphone")
        self.folder = folder
        self.capture = Capture(backend, device=device, rate=rate, blocksize=1024)
        self.recorder = Recorder(self.capture)
        self.level = QProgressBar()
        self.level.setRange(int(METER_FLOOR_DB), 0)
        self.level.setFormat("%v dBFS")
        self.level.setValue(int(METER_FLOOR_DB))
        self.time_label = QLabel("0.0 s")
        self.message = QLabel("")
        self.message.setWordWrap(True)
        self.stop_button = QPushButton("Stop")
        self.keep_button = QPushButton("Keep…")
        self.discard_button = QPushButton("Discard")
        self.stop_button.clicked.connect(self.stop)
        self.keep_button.clicked.connect(self._ask_keep)
        self.discard_button.clicked.connect(self.reject)
        lay = QVBoxLayout(self)
        self.heading = QLabel(RECORDING_TEXT)
        lay.addWidget(self.heading)
        row = QHBoxLayout()
        row.addWidget(self.level, 1)
        row.addWidget(self.time_label)
        lay.addLayout(row)
        lay.addWidget(self.message)
        row = QHBoxLayout()
        for b in (self.stop_button, self.keep_button, self.discard_button):
            row.addWidget(b)
        lay.addLayout(row)
        self.keep_button.setEnabled(False)
        self._timer = QTimer(self)
        self._timer.setInterval(50)
        self._timer.timeout.connect(self.poll)
        self.resize(420, 150)
        self._start()

    def _start(self) -> None:
        self._tmp = Path(tempfile.mkdtemp(prefix="hierface-rec-"))
        try:
            self.recorder.start(self._tmp)
        except HierfaceError as exc:
            self.message.setText(str(exc))
            self.stop_button.setEnabled(False)
            self.failed.emit(exc)
            return
        self._timer.start()

    @property
    def recording(self) -> bool:
        return self._timer.isActive()

    def poll(self) -> None:
        """Write what has arrived and show its level (the timer calls this)."""
        try:
            db = self.recorder.poll()
        except HierfaceError as exc:
            self._timer.stop()
            self.message.setText(str(exc))
            self.failed.emit(exc)
            return
        self.level.setValue(int(max(METER_FLOOR_DB, db if math.isfinite(db) else METER_FLOOR_DB)))
        self.time_label.setText(f"{self.recorder.duration_s:.1f} s")
        if self.capture.error:
            self.message.setText(self.capture.error)
            self.stop()
        elif self.capture.overruns:
            self.message.setText(f"{self.capture.overruns} blocks lost (input overrun): the system was busy")

    def stop(self) -> Path | None:
        """Stop recording; Keep and Discard remain."""
        if not self.recording:
            return None
        self._timer.stop()
        path = self.recorder.stop()
        self.stop_button.setEnabled(False)
        self.keep_button.setEnabled(self.recorder.duration_s > 0)
        peak = self.recorder.peak_dbfs
        quiet = " (very quiet: is the right microphone chosen?)" if peak < -40 else ""
        self.message.setText(f"{self.recorder.duration_s:.1f} s recorded, peak {peak:.0f} dBFS{quiet}")
        self.heading.setText(STOPPED_TEXT)
        return path

    def _ask_keep(self) -> None:
        start = str((self.folder or Path.home()) / "recording.wav")
        path, _ = QFileDialog.getSaveFileName(self, "Keep the recording as", start, "WAV sound (*.wav)")
        if path:
            self.keep(Path(path))

    def keep(self, path: Path) -> Path | None:
        """Save the recording as ``path`` (a new file, or one hierface wrote) and load it for playback."""
        self.stop()
        if path.suffix.lower() != ".wav":
            path = path.with_name(path.name + ".wav")
        try:
            out = self.recorder.keep(path)
        except HierfaceError as exc:
            self.message.setText(str(exc))
            self.failed.emit(exc)
            return None
        self._cleanup()
        self.accept()
        self.kept.emit(out)
        return out

    def reject(self) -> None:
        """Discard the recording and close."""
        self._timer.stop()
        try:
            if self.capture is not None:
                self.recorder.stop()
        except HierfaceError:
            pass
        self.recorder.discard()
        self._cleanup()
        super().reject()

    def _cleanup(self) -> None:
        self.capture.close()
        try:
            self._tmp.rmdir()
        except OSError:
            pass
