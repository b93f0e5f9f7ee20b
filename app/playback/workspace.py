"""The Playback tab: watch the trained face speak a file, a recording or the live microphone.

Left, the controls: the model, the sound (open a file or a video's sound track, record one), the
transport, live mode, export, and the audio devices. Centre, the face. Below, the timeline
(:mod:`app.playback.timeline`).

- **Sound**: a file is synthesized and rendered in a worker with progress (:func:`app.playback.jobs.clip_job`,
  the same per-frame pipeline and renderer as ``hierface synth``); then Play.
- **Picture follows sound**: a precise timer polls :class:`~app.playback.follow.FrameFollower`, which
  reads the output stream's clock (:class:`~app.audio.player.Player`); the frame shown is the one whose
  audio the device is playing. With no output device the clip can still be scrubbed and exported.
- **Live**: :class:`~app.playback.live.LiveSession` on the input device; each new frame is posted to the
  GUI thread, drawn, and its latency shown.
- **Export**: the video (H.264 + AAC), parameters (CSV) and landmarks (JSON), as the CLI writes them.
"""

from __future__ import annotations

import time
from pathlib import Path

import cv2
from PySide6.QtCore import QObject, Qt, QTimer, Signal
from PySide6.QtGui import QFont, QKeySequence, QShortcut
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QFileDialog,
    QFormLayout,
    QFrame,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QProgressBar,
    QPushButton,
    QScrollArea,
    QSplitter,
    QStyle,
    QVBoxLayout,
    QWidget,
)

from hierface_core.errors import HierfaceError
from hierface_core.progress import Progress
from hierface_core.synthesis.animate import SynthOptions

from ..numbering import index_text
from ..session import Session
from ..widgets import ImageView
from ..workers import Worker, WorkerPool
from .follow import FrameFollower
from .jobs import ExportPaths, check_export, clip_job, export_job, truth_text
from .timeline import Timeline

SOUND_FILTER = ("Sound or video (*.wav *.flac *.ogg *.mp3 *.m4a *.aac *.opus *.mp4 *.m4v *.mov *.mkv *.avi *.mpg "
                "*.mpeg *.webm);;All files (*)")
#: Poll period of the frame follower (ms): a frame lasts 40, so the picture is at most this late.
POLL_MS = 4
#: Output buffer of file playback (s): generous, so a busy machine does not underrun; the picture follows the
#: device's clock, so sync does not depend on it (only how soon the sound starts after Play).
PLAYER_LATENCY_S = 0.2
#: How often the live timeline and figures are redrawn (ms): often enough to read, rarely enough that the paint
#: does not delay the frames (at 10 Hz the hierface part of the latency had a p95 of 62 ms, without it 41).
LIVE_REDRAW_MS = 200
#: Lines of the live figures (LiveStats.text()'s three, its first wrapped); the label keeps room for them.
LIVE_TEXT_LINES = 4
#: The side panel's width (px, without its scroll bar): the devices' names and the live figures fit in it.
SIDE_WIDTH = 330


def default_backend():
    """The real audio backend (sounddevice / PortAudio)."""
    from ..audio.portaudio import SoundDeviceBackend

    return SoundDeviceBackend()


class _Poster(QObject):
    """Carries a call from a worker thread to the GUI thread (queued signal)."""

    posted = Signal()


class PlaybackWorkspace(QWidget):
    """The Playback tab.

    Parameters
    ----------
    session : Session
        Its model (:attr:`Session.model`) is what is played; the project's video and landmarks
        give ground truth when the sound is the project's video.
    pool : WorkerPool
    backend : AudioBackend, optional
        Default :func:`default_backend` (tests pass the fake one or a real one on a null sink).
    settings : QSettings, optional
        Where the chosen devices are remembered (by name: indices change when devices come and go).

    Signals
    -------
    error(object), status(str)
    """

    title = "Playback"
    error = Signal(object)
    status = Signal(str)

    def __init__(self, session: Session, pool: WorkerPool, backend=None, parent: QWidget | None = None, *,
                 settings=None):
        super().__init__(parent)
        self.settings = settings
        self.session = session
        self.pool = pool
        self.backend = backend if backend is not None else default_backend()
        self.model = None
        self.model_folder: Path | None = None
        self.clip = None
        self.truth = None
        self.source: Path | None = None             # the sound of the clip shown
        self._pending_source: Path | None = None    # the sound being synthesized (shown when it is ready)
        self._clip_text = ""                         # the sound label of the clip shown
        self.player = None
        self.follower: FrameFollower | None = None
        self.live = None
        self.recorder = None
        self._job: Worker | None = None
        self._export: Worker | None = None
        self._job_gen = 0
        self._shown_frame: int | None = None
        self._build()
        self._timer = QTimer(self)
        self._timer.setTimerType(Qt.TimerType.PreciseTimer)
        self._timer.setInterval(POLL_MS)
        self._timer.timeout.connect(self.tick)
        self._live_poster = _Poster(self)
        self._live_poster.posted.connect(self._show_live_frame, Qt.ConnectionType.QueuedConnection)
        self._live_timer = QTimer(self)
        self._live_timer.setInterval(LIVE_REDRAW_MS)
        self._live_timer.timeout.connect(self._update_live_stats)
        session.model_changed.connect(self._model_changed)
        session.project_changed.connect(self._show_model_label)
        self.refresh_devices()
        self._model_changed()

    # ------------------------------------------------------------------ layout
    def _build(self) -> None:
        side = QWidget()
        side.setFixedWidth(SIDE_WIDTH)
        col = QVBoxLayout(side)
        col.setContentsMargins(8, 8, 8, 8)

        g = QGroupBox("Model")
        lay = QVBoxLayout(g)
        self.model_label = QLabel("")
        self.model_label.setWordWrap(True)
        self.open_model_button = QPushButton("Open model…")
        self.open_model_button.clicked.connect(self._ask_model)
        lay.addWidget(self.model_label)
        lay.addWidget(self.open_model_button)
        col.addWidget(g)

        g = QGroupBox("Sound")
        lay = QVBoxLayout(g)
        row = QHBoxLayout()
        self.open_button = QPushButton("Open sound…")
        self.open_button.setToolTip("A sound file (wav, flac, ogg, mp3) or a video's sound track")
        self.open_button.clicked.connect(self._ask_sound)
        self.record_button = QPushButton("Record…")
        self.record_button.setToolTip("Record from the microphone into a file (Ctrl+R)")
        self.record_button.clicked.connect(self.open_recorder)
        row.addWidget(self.open_button)
        row.addWidget(self.record_button)
        lay.addLayout(row)
        self.sound_label = QLabel("No sound loaded")
        self.sound_label.setWordWrap(True)
        lay.addWidget(self.sound_label)
        row = QHBoxLayout()
        self.progress = QProgressBar()
        self.progress.setRange(0, 1000)
        self.progress.setVisible(False)
        self.cancel_button = QPushButton("Cancel")
        self.cancel_button.setVisible(False)
        self.cancel_button.clicked.connect(self.cancel)
        row.addWidget(self.progress)
        row.addWidget(self.cancel_button)
        lay.addLayout(row)
        col.addWidget(g)

        g = QGroupBox("Play")
        lay = QVBoxLayout(g)
        row = QHBoxLayout()
        self.play_button = QPushButton("Play")
        self._icons = {k: self.style().standardIcon(v) for k, v in (
            ("play", QStyle.StandardPixmap.SP_MediaPlay), ("pause", QStyle.StandardPixmap.SP_MediaPause),
            ("start", QStyle.StandardPixmap.SP_MediaSkipBackward))}
        self.play_button.setIcon(self._icons["play"])
        self.play_button.setToolTip("Play / pause (Space)")
        self.play_button.clicked.connect(self.toggle_play)
        self.start_button = QPushButton()
        self.start_button.setIcon(self._icons["start"])
        self.start_button.setToolTip("Back to the start (Home)")
        self.start_button.clicked.connect(lambda: self.seek(0.0))
        self.loop_box = QCheckBox("Loop")
        self.loop_box.setToolTip("Loop (L)")
        self.loop_box.toggled.connect(self._loop_toggled)
        row.addWidget(self.play_button, 1)
        row.addWidget(self.start_button)
        row.addWidget(self.loop_box)
        lay.addLayout(row)
        self.time_label = QLabel("")
        self.time_label.setStyleSheet("font-family: monospace")
        self.sync_label = QLabel("")
        self.sync_label.setWordWrap(True)
        lay.addWidget(self.time_label)
        lay.addWidget(self.sync_label)
        col.addWidget(g)

        g = QGroupBox("Live microphone")
        lay = QVBoxLayout(g)
        self.live_button = QPushButton("Start live")
        self.live_button.setCheckable(True)
        self.live_button.setToolTip("Animate the face from the microphone as you speak (Ctrl+L)")
        self.live_button.toggled.connect(self._live_toggled)
        self.live_label = QLabel("")
        self.live_label.setWordWrap(True)
        small = QFont(self.live_label.font())
        small.setPixelSize(11)
        self.live_label.setFont(small)
        # room for the figures' lines from the start: the panel does not jump as they arrive
        self.live_label.setMinimumHeight(LIVE_TEXT_LINES * self.live_label.fontMetrics().lineSpacing() + 4)
        lay.addWidget(self.live_button)
        lay.addWidget(self.live_label)
        col.addWidget(g)

        g = QGroupBox("Export")
        lay = QVBoxLayout(g)
        self.export_button = QPushButton("Export video, parameters, landmarks…")
        self.export_button.setToolTip("H.264 + AAC video, parameters (CSV) and landmarks (JSON), as "
                                      "`hierface synth` writes them (Ctrl+E)")
        self.export_button.clicked.connect(self._ask_export)
        self.export_label = QLabel("")
        self.export_label.setWordWrap(True)
        lay.addWidget(self.export_button)
        lay.addWidget(self.export_label)
        col.addWidget(g)

        g = QGroupBox("Devices")
        form = QFormLayout(g)
        self.output_combo = QComboBox()
        self.input_combo = QComboBox()
        for c in (self.output_combo, self.input_combo):
            c.setSizeAdjustPolicy(QComboBox.SizeAdjustPolicy.AdjustToMinimumContentsLengthWithIcon)
            c.setMinimumContentsLength(18)
        self.output_combo.currentIndexChanged.connect(self._output_changed)
        self.output_combo.currentIndexChanged.connect(lambda _i: self._remember_device("output"))
        self.input_combo.currentIndexChanged.connect(lambda _i: self._remember_device("input"))
        form.addRow("Output", self.output_combo)
        form.addRow("Input", self.input_combo)
        self.rescan_button = QPushButton("Rescan devices")
        self.rescan_button.clicked.connect(self.refresh_devices)
        form.addRow(self.rescan_button)
        self.device_label = QLabel("")
        self.device_label.setWordWrap(True)
        self.device_label.setStyleSheet("color: #fdd663")
        form.addRow(self.device_label)
        col.addWidget(g)
        col.addStretch(1)

        self.face = ImageView()
        self.face.setMinimumSize(240, 240)
        self.timeline = Timeline()
        self.timeline.seek_requested.connect(self.seek)
        self.timeline.setMinimumHeight(200)
        right = QSplitter(Qt.Orientation.Vertical)
        right.addWidget(self.face)
        right.addWidget(self.timeline)
        right.setStretchFactor(0, 3)
        right.setStretchFactor(1, 2)
        # the side panel scrolls when the window is short (a laptop's screen): every box stays whole
        self.side_scroll = QScrollArea()
        self.side_scroll.setWidget(side)
        self.side_scroll.setWidgetResizable(True)
        self.side_scroll.setFrameShape(QFrame.Shape.NoFrame)
        self.side_scroll.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        self.side_scroll.setFixedWidth(SIDE_WIDTH + self.style().pixelMetric(QStyle.PixelMetric.PM_ScrollBarExtent))
        lay = QHBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.addWidget(self.side_scroll)
        lay.addWidget(right, 1)

        ctx = Qt.ShortcutContext.WidgetWithChildrenShortcut
        for key, slot in (("Space", self.toggle_play), ("Home", lambda: self.seek(0.0)),
                          ("Left", lambda: self.step(-1)), ("Right", lambda: self.step(1)),
                          ("L", self.loop_box.toggle), ("Ctrl+R", self.open_recorder),
                          ("Ctrl+L", self.live_button.toggle), ("Ctrl+E", self._ask_export)):
            sc = QShortcut(QKeySequence(key), self)
            sc.setContext(ctx)
            sc.activated.connect(slot)
        self._update_controls()

    # ------------------------------------------------------------------ model
    def _model_changed(self) -> None:
        model = self.session.model
        if model is not None and model is not self.model:
            self.set_model(model, self.session.project.model if self.session.project is not None else None)
        elif model is None and self.model is None:
            self._update_controls()
        else:
            self._show_model_label()             # the project's model changed: say again whose this one is

    def set_model(self, model, folder: Path | None = None) -> None:
        """Play ``model`` from now on (a loaded clip is synthesized again with it)."""
        self.stop_live()
        self.model, self.model_folder = model, Path(folder) if folder is not None else None
        self._show_model_label()
        if self.source is not None:
            self.load_sound(self.source)
        self._update_controls()

    @property
    def plays_the_projects_model(self) -> bool:
        """Whether the model played is the one the Training tab shows (the open project's)."""
        return self.model is not None and self.model is self.session.model

    def _show_model_label(self) -> None:
        """Which model this tab plays, and, when it is not the project's, that the other tabs show another."""
        model = self.model
        if model is None:
            return
        name = self.model_folder.name if self.model_folder is not None else "the project's model"
        W, H = model.image_size
        text = (f"{name}: {len(model.nodes)} nodes ({', '.join(model.nodes)}), "
                f"{model.n_train} training frames, {W}x{H}")
        project = self.session.project
        if not self.plays_the_projects_model and project is not None:
            theirs = project.model.name if project.model is not None else "no model yet"
            path = self.session.path.name if self.session.path is not None else "the open project"
            text += (f"\nopened here: the Editor and Training tabs show {path} and its model "
                     f"({theirs})")
        self.model_label.setText(text)

    def _ask_model(self) -> None:
        folder = QFileDialog.getExistingDirectory(self, "Open a trained model (NAME.model)")
        if folder:
            self.open_model(Path(folder))

    def open_model(self, folder: Path) -> Worker:
        """Load the model folder ``folder`` in a worker and play it."""
        from ..training.model_files import load_model_job

        folder = Path(folder)
        w = Worker(lambda: load_model_job(folder), name=f"load {folder.name}")
        w.signals.finished.connect(lambda model: self.set_model(model, folder))
        w.signals.error.connect(self.error)
        self.pool.start(w)
        return w

    # ------------------------------------------------------------------ sound
    def _ask_sound(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open a sound or a video", "", SOUND_FILTER)
        if path:
            self.load_sound(Path(path))

    def _landmarks_for(self, source: Path) -> Path | None:
        """Landmarks of ``source`` when it is the project's own (saved) video; else None (the job looks beside it)."""
        from hierface_core.files.project import landmarks_path_for

        proj, path = self.session.project, self.session.path
        if proj is not None and path is not None and source.resolve() == Path(proj.video).resolve():
            lm = landmarks_path_for(path)
            return lm if lm.is_file() else None
        return None

    def load_sound(self, source: Path) -> Worker | None:
        """Synthesize and render ``source`` in a worker; Play is enabled when it is ready.

        The clip shown stays, paused, until the new one is ready: a failed or cancelled load leaves it as it was.
        """
        if self.model is None:
            self.status.emit("Open or train a model first (Training tab, or Open model…)")
            return None
        self.stop()
        self.cancel()
        source = Path(source)
        self._pending_source = source
        self._job_gen += 1
        gen = self._job_gen
        model = self.model
        options = SynthOptions()
        landmarks = self._landmarks_for(source)
        w = Worker(lambda: clip_job(model, source, options, landmarks=landmarks), name=f"synthesize {source.name}")
        w.signals.progress.connect(lambda p, g=gen: self._progress(p, g))
        w.signals.finished.connect(lambda r, g=gen: self._clip_ready(r, g))
        w.signals.error.connect(lambda exc, g=gen: self._clip_failed(exc, g))
        w.signals.cancelled.connect(lambda g=gen: self._clip_cancelled(g))
        w.signals.done.connect(lambda g=gen: self._job_done(g))
        self._job = w
        keeping = f"\n{self.source.name} stays until it is ready" if self.clip is not None else ""
        self.sound_label.setText(f"{source.name}: synthesizing…{keeping}")
        self.progress.setValue(0)
        self.progress.setVisible(True)
        self.cancel_button.setVisible(True)
        self.pool.start(w)
        self._update_controls()
        return w

    def _progress(self, p: Progress, gen: int) -> None:
        if gen != self._job_gen:
            return
        weights = {"decoding": (0.0, 0.05), "synthesis": (0.05, 0.1), "render": (0.15, 0.8),
                   "ground truth": (0.95, 0.05)}
        a, b = weights.get(p.stage, (0.0, 1.0))
        self.progress.setValue(int(1000 * (a + b * min(max(p.fraction, 0.0), 1.0))))
        self.progress.setFormat(f"{p.stage} {p.message}".strip())

    def _clip_ready(self, result, gen: int) -> None:
        if gen != self._job_gen:
            return
        self._close_player()                               # the clip shown until now makes way
        self.timeline.clear_clip()
        self.face.clear()
        self.source, self._pending_source = self._pending_source, None
        self.clip, self.truth = result
        clip = self.clip
        self.timeline.set_clip(clip, self.model, self.truth)
        text = f"{self.source.name}: {clip.duration_s:.2f} s, {clip.n_frames} frames at {clip.size[0]}x{clip.size[1]}"
        text += truth_text(self.truth)
        self._clip_text = text
        self.sound_label.setText(text)
        self.follower = None
        self.sync_label.setText("")                        # the drift of the clip before is not this one's
        self._open_player()
        self.show_frame(0)
        self._update_time(0.0)
        self.status.emit(f"Synthesized {clip.n_frames} frames of {self.source.name}: press Space to play")

    def _restore_sound_label(self, note: str) -> None:
        """The label of the clip still shown (or none), with ``note`` on what became of the load."""
        self.sound_label.setText(f"{self._clip_text}\n{note}" if self.clip is not None else note)

    def _clip_failed(self, exc, gen: int) -> None:
        if gen != self._job_gen:
            return
        failed = self._pending_source.name if self._pending_source is not None else "sound"
        self._pending_source = None
        self._restore_sound_label(f"{failed}: could not be loaded" + (" (the clip above is kept)"
                                                                      if self.clip is not None else ""))
        self.error.emit(exc)

    def _clip_cancelled(self, gen: int) -> None:
        if gen == self._job_gen:
            self._pending_source = None
            self._restore_sound_label("Cancelled")

    def _job_done(self, gen: int) -> None:
        if gen == self._job_gen:
            self._job = None
            self.progress.setVisible(False)
            self.cancel_button.setVisible(False)
            self._update_controls()

    def cancel(self) -> None:
        """Cancel the synthesis running (if any)."""
        if self._job is not None:
            self._job.cancel()

    # ------------------------------------------------------------------ devices
    def refresh_devices(self) -> None:
        """List the audio devices again (a device plugged in since)."""
        if self.player is not None and self.player.playing:
            self.status.emit("Pause before rescanning the devices")
            return
        if self.live is not None or self.recorder is not None and self.recorder.isVisible():
            self.status.emit("Stop live mode and recording before rescanning the devices")
            return
        self._close_player()
        try:
            self.backend.refresh()
            devices = self.backend.devices()
        except HierfaceError as exc:
            devices = []
            self.device_label.setText(str(exc))
        for combo, kind in ((self.output_combo, "output"), (self.input_combo, "input")):
            combo.blockSignals(True)
            combo.clear()
            default = self.backend.default_device(kind)
            chosen = self.settings.value(f"playback/{kind}_device") if self.settings is not None else None
            chans = "max_output_channels" if kind == "output" else "max_input_channels"
            usable = [d for d in devices if getattr(d, chans) > 0]
            pick = next((d.index for d in usable if d.name == chosen), default)
            for d in usable:
                combo.addItem(d.label, d.index)
                if d.index == pick:
                    combo.setCurrentIndex(combo.count() - 1)
            if combo.count() == 0:
                combo.addItem(f"no {kind} device", None)
            combo.blockSignals(False)
        reason = self.backend.unavailable_reason()
        missing = [k for k, c in (("output", self.output_combo), ("input", self.input_combo))
                   if c.currentData() is None]
        if reason:
            self.device_label.setText(reason)
        elif missing:
            self.device_label.setText(
                f"No audio {' or '.join(missing)} device: " +
                ("playback shows the frames without sound (drag the timeline); " if "output" in missing else "") +
                ("recording and live need a microphone; " if "input" in missing else "") +
                "synthesis and export still work. Connect one and press Rescan.")
        else:
            self.device_label.setText("")
        if self.clip is not None:
            self._open_player()
        self._update_controls()

    @property
    def output_device(self) -> int | None:
        return self.output_combo.currentData()

    @property
    def input_device(self) -> int | None:
        return self.input_combo.currentData()

    def _remember_device(self, kind: str) -> None:
        combo = self.output_combo if kind == "output" else self.input_combo
        d = self.backend.device(combo.currentData()) if combo.currentData() is not None else None
        if d is not None and self.settings is not None:
            self.settings.setValue(f"playback/{kind}_device", d.name)

    def _output_changed(self, _i: int) -> None:
        if self.clip is not None:
            pos = self.position_s()
            self._open_player()
            self.seek(pos)

    # ------------------------------------------------------------------ transport
    def _open_player(self) -> None:
        from ..audio.player import Player

        self._close_player()
        if self.clip is None or self.output_device is None:
            self._update_controls()
            return
        a = self.clip.audio
        self.player = Player(self.backend, a.samples, a.rate, device=self.output_device, loop=self.loop_box.isChecked(),
                             latency=PLAYER_LATENCY_S)
        self.follower = FrameFollower(self.player, self.clip.fps, self.clip.n_frames)
        self._update_controls()

    def _close_player(self) -> None:
        self._timer.stop()
        if self.player is not None:
            try:
                self.player.close()
            except HierfaceError:
                pass
        self.player = None
        self.follower = None
        self._update_controls()

    @property
    def playing(self) -> bool:
        return self.player is not None and self.player.playing

    def position_s(self) -> float:
        """The clip time being heard (or shown, without an output device)."""
        if self.player is not None:
            return self.player.position_s()
        if self.clip is not None and self._shown_frame is not None:
            return self._shown_frame / self.clip.fps
        return 0.0

    def toggle_play(self) -> None:
        if self.playing:
            self.pause()
        else:
            self.play()

    def play(self) -> bool:
        """Start (or resume) playing the clip; False (with the reason shown) when it cannot."""
        if self.clip is None:
            self.status.emit("Open a sound first")
            return False
        if self.player is None:
            self.status.emit("No audio output device: drag the timeline to see the frames, or connect one and "
                             "press Rescan devices")
            return False
        self.stop_live()
        if self.player.at_end:
            self.player.seek(0.0)
        try:
            self.player.play()
        except HierfaceError as exc:
            self.device_label.setText(str(exc))
            self.error.emit(exc)
            return False
        self.device_label.setText("")
        self.follower.forget()
        self._timer.start()
        self._update_controls()
        return True

    def pause(self) -> None:
        if self.player is not None:
            self.player.pause()
        self._timer.stop()
        self.tick()
        self._update_controls()

    def stop(self) -> None:
        if self.player is not None and self.player.playing:
            self.pause()

    def seek(self, t_s: float) -> None:
        """Go to clip time ``t_s`` (playing or not)."""
        if self.clip is None:
            return
        t_s = float(min(max(t_s, 0.0), self.clip.duration_s))
        if self.player is not None:
            self.player.seek(t_s)
            self.follower.forget()
            self.tick()
        else:
            self.show_frame(self.clip.frame_at(t_s))
            self._update_time(t_s)

    def step(self, delta: int) -> None:
        """One frame back or forward (paused)."""
        if self.clip is None or self.playing:
            return
        cur = self._shown_frame or 0
        f = int(min(max(cur + delta, 0), self.clip.n_frames - 1))
        self.seek((f + 0.5) / self.clip.fps)

    def _loop_toggled(self, on: bool) -> None:
        if self.player is not None:
            self.player.loop = on

    def tick(self) -> None:
        """Show the frame whose audio is playing now (the timer calls this every :data:`POLL_MS` ms)."""
        p, f = self.player, self.follower
        if p is None or f is None:
            return
        frame = f.poll()
        if frame is not None:
            self.show_frame(frame)
            if p.playing:
                f.shown(frame)          # a frame of playback: its drift counts
            else:
                f.moved_to(frame)       # a seek or a step while paused: no drift to measure
            # the playhead, time and drift text move with the picture, once a frame: redrawn at every poll
            # (250 Hz) they cost the GUI thread a core
            self._update_time(p.position_s())
        if p.error:
            self._timer.stop()
            self.device_label.setText(p.error)
            self.status.emit(p.error)
            self._update_controls()
        elif not p.playing and self._timer.isActive():
            self._timer.stop()
            self._update_controls()

    def show_frame(self, index: int) -> None:
        """Draw frame ``index`` of the clip."""
        if self.clip is None:
            return
        img = self.clip.frame(index)
        if img is None:
            return
        self.face.set_image(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
        self._shown_frame = int(index)

    def _update_time(self, t_s: float) -> None:
        if self.clip is None:
            self.time_label.setText("")
            return
        self.timeline.set_position(t_s)
        f = self._shown_frame if self._shown_frame is not None else 0
        self.time_label.setText(f"{t_s:6.2f} / {self.clip.duration_s:.2f} s   "
                                f"frame {index_text(f, self.clip.n_frames)}")
        follower = self.follower
        if follower is not None and follower.n_shown:
            under = f", {self.player.underruns} underruns" if self.player is not None and self.player.underruns else ""
            self.sync_label.setText(f"A/V drift: worst {follower.worst_drift:+d} frames over {follower.n_shown} "
                                    f"shown{under}")

    # ------------------------------------------------------------------ record
    def open_recorder(self) -> None:
        """Record from the input device into a file (a dialog: level, stop, keep or discard)."""
        from .record_dialog import RecordDialog

        if self.input_device is None:
            self.status.emit("No audio input device: connect a microphone and press Rescan devices")
            self.device_label.setText("No audio input device: recording needs a microphone")
            return
        self.stop()
        self.stop_live()
        folder = self.session.path.parent if self.session.path is not None else None
        dlg = RecordDialog(self.backend, self.input_device, folder=folder, parent=self)
        dlg.kept.connect(self.load_sound)
        dlg.failed.connect(self.error)
        self.recorder = dlg
        dlg.open()

    # ------------------------------------------------------------------ live
    def _live_toggled(self, on: bool) -> None:
        if on:
            if not self.start_live():
                self.live_button.blockSignals(True)
                self.live_button.setChecked(False)
                self.live_button.blockSignals(False)
        else:
            self.stop_live()

    def start_live(self, *, lag: int = 0) -> bool:
        """Animate the face from the input device; False (with the reason shown) when it cannot start.

        ``lag``: frames of smoothing look-ahead (0, causal, by default; each frame adds one frame of latency,
        40 ms at 25 frames/s).
        """
        from ..audio.capture import Capture
        from .live import LIVE_BLOCK, LIVE_RATE, LiveSession

        if self.model is None:
            self.status.emit("Open or train a model first")
            return False
        if self.input_device is None:
            self.device_label.setText("No audio input device: live mode needs a microphone")
            return False
        self.stop()
        try:
            cap = Capture(self.backend, device=self.input_device, rate=LIVE_RATE, blocksize=LIVE_BLOCK)
            self.live = LiveSession(self.model, cap, on_frame=self._live_poster.posted.emit, clock=self.backend.now,
                                    lag=lag)
            self.live.start()
        except HierfaceError as exc:
            self.live = None
            self.device_label.setText(str(exc))
            self.error.emit(exc)
            return False
        self.device_label.setText("")
        self.live_button.blockSignals(True)
        self.live_button.setChecked(True)
        self.live_button.setText("Stop live")
        self.live_button.blockSignals(False)
        self.live_label.setText("listening… (the first frames take a moment while the microphone starts)")
        self.timeline.start_live(self.model.fps)
        self._live_timer.start()
        self._update_controls()
        return True

    def stop_live(self) -> None:
        if self.live is None:
            return
        live, self.live = self.live, None
        live.close()
        self._live_timer.stop()
        self.live_button.blockSignals(True)
        self.live_button.setChecked(False)
        self.live_button.setText("Start live")
        self.live_button.blockSignals(False)
        s = live.stats()
        self.live_label.setText("stopped. " + s.text())
        self.timeline.stop_live()
        if self.clip is not None:
            self.timeline.set_clip(self.clip, self.model, self.truth)
        self._update_controls()

    def _show_live_frame(self) -> None:
        live = self.live
        if live is None:
            return
        out = live.take()
        if out is None:
            return
        self.face.set_image(out.rgb)          # converted on the live worker: the GUI thread only draws it
        self.face.viewport().repaint()
        live.displayed(out)

    def _update_live_stats(self) -> None:
        live = self.live
        if live is None:
            return
        if live.error:
            msg = live.error
            self.stop_live()
            self.device_label.setText(msg)
            self.status.emit(msg)
            return
        if live.frames:
            self.live_label.setText(live.stats().text())
            self.timeline.draw_live(list(live.trace), list(live.levels))

    # ------------------------------------------------------------------ export
    def _ask_export(self) -> None:
        if self._export is not None:              # the button reads "Cancel export" while one runs
            self.cancel_export()
            return
        if self.clip is None or self.source is None:
            self.status.emit("Open a sound first")
            return
        start = str(self.source.with_name(self.source.stem + "-hierface.mp4"))
        path, _ = QFileDialog.getSaveFileName(self, "Export the synthesized video", start, "MP4 video (*.mp4)")
        if path:
            self.export(ExportPaths.beside(Path(path)))

    def export(self, paths: ExportPaths) -> Worker | None:
        """Write the video, parameters and landmarks of the loaded sound (a worker); None when refused."""
        if self.clip is None or self.source is None or self.model is None:
            return None
        try:
            check_export(paths, self.model_folder, self.source)
        except HierfaceError as exc:
            self.error.emit(exc)
            return None
        model, source = self.model, self.source
        w = Worker(lambda: export_job(model, source, paths), name=f"export {paths.video.name}")
        t0 = time.perf_counter()
        w.signals.progress.connect(lambda p: self.export_label.setText(f"{p.stage} {p.done}/{p.total}"))
        w.signals.finished.connect(lambda r: self._exported(r, paths, time.perf_counter() - t0))
        w.signals.error.connect(lambda exc: (self.export_label.setText("export failed"), self.error.emit(exc)))
        w.signals.cancelled.connect(lambda: self.export_label.setText("export cancelled"))
        w.signals.done.connect(self._export_done)
        self._export = w
        self.export_label.setText("exporting…")
        self.pool.start(w)
        self._update_controls()
        return w

    def _exported(self, report: dict, paths: ExportPaths, seconds: float) -> None:
        self.export_label.setText(f"wrote {paths.video.name} ({report['frames']} frames), {paths.params.name}, "
                                  f"{paths.landmarks.name} in {seconds:.1f} s")
        self.status.emit(f"Exported {paths.video}")

    def cancel_export(self) -> None:
        """Stop the running export; its files are not left half written (each goes to a temporary name first)."""
        if self._export is not None:
            self._export.cancel()

    def _export_done(self) -> None:
        self._export = None
        self._update_controls()

    # ------------------------------------------------------------------ state
    def _update_controls(self) -> None:
        have_model = self.model is not None
        busy = self._job is not None
        self.open_button.setEnabled(have_model and not busy)
        self.record_button.setEnabled(have_model and not busy and self.input_device is not None)
        self.play_button.setEnabled(self.clip is not None and self.player is not None and self.live is None)
        self.play_button.setText("Pause" if self.playing else "Play")
        self.play_button.setIcon(self._icons["pause" if self.playing else "play"])
        self.start_button.setEnabled(self.clip is not None)
        self.export_button.setEnabled(self.clip is not None)
        self.export_button.setText("Cancel export" if self._export is not None
                                   else "Export video, parameters, landmarks…")
        self.live_button.setEnabled(have_model and (self.input_device is not None or self.live is not None))
        if not have_model:
            self.model_label.setText("No model: train one in the Training tab, or open a model folder")

    def shutdown(self) -> None:
        """Stop every stream (the window is closing)."""
        self.stop_live()
        self._close_player()
        if self.recorder is not None:
            self.recorder.reject()
