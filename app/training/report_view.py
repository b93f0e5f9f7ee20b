"""The report view: how good the current model is, against the baselines (``hierface evaluate`` in the GUI).

A report is the record :mod:`hierface_core.evaluation.report` writes as ``report.json``. This view
makes one, opens one, saves one and draws it:

* **Evaluate on a clip…** drives the current model with a video's or a sound's speech
  (:func:`~hierface_core.evaluation.evaluate.evaluate_video`, or
  :func:`~hierface_core.evaluation.evaluate.evaluate_audio` when no ``NAME.landmarks.json`` lies
  beside the video or the file is a sound); "Another speaker" scores another person's clip.
  A model with a folder keeps its report beside it, in
  :func:`~hierface_core.evaluation.report.model_report_folder` (``NAME.model.report``), which is
  shown again whenever that model is (:func:`~hierface_core.evaluation.report.report_matches_model`:
  never the report of an earlier training).
* **Cross-validate** trains folds x seeds models on the open project's video and landmarks with
  the training form's settings (:func:`~hierface_core.evaluation.evaluate.cross_validate`); it
  needs no trained model.
* **Open report…** shows a folder written by ``hierface evaluate``; **Save report…** writes the
  report shown (:func:`~hierface_core.evaluation.report.write_report`, which never replaces a
  folder hierface did not write).

Every evaluation runs on this view's own worker thread (it never waits behind training), with
its progress below the buttons; Cancel stops it at its next step and nothing is written.

On screen: a table of the headline figures per method (hierface first, the baselines after),
each cell green or red where a target of :data:`~hierface_core.evaluation.targets.TARGETS`
applies; the other figures as a list; the plots the report has data for (the mouth opening,
the texture-mode trajectories of Figs 9 and 10, the A/V correlation by lag, r_open per held-out
fold); and the contact sheet of the mouth.
"""

from __future__ import annotations

import html
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QEvent, QObject, Qt, QTimer, Signal
from PySide6.QtGui import QBrush, QColor, QFont, QImage, QPixmap
from PySide6.QtWidgets import (
    QAbstractItemView,
    QApplication,
    QCheckBox,
    QComboBox,
    QFileDialog,
    QFrame,
    QGroupBox,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QProgressBar,
    QPushButton,
    QScrollArea,
    QSizePolicy,
    QSpinBox,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from hierface_core.errors import HierfaceError, ReportError
from hierface_core.evaluation.report import Report, model_report_folder, read_report, report_matches_model
from hierface_core.evaluation.report_text import (
    COLUMN_TIPS,
    Line,
    Row,
    best_rows,
    figure_lines,
    figures_table,
    fmt,
    headline,
    number,
    report_title,
    table_targets,
    target_for,
    target_name,
)
from hierface_core.evaluation.targets import TARGETS
from hierface_core.progress import Progress

from ..flow_layout import flow_row, group
from ..widgets import dark_plot
from ..workers import Worker, WorkerPool
from .report_jobs import (
    AUDIO_SUFFIXES,
    ClipResult,
    cross_validate_job,
    evaluate_clip_job,
    landmarks_beside,
    save_report_job,
)
from .train_panel import time_text

CLIP_FILTER = ("Video or sound (*.mp4 *.m4v *.mov *.mkv *.avi *.mpg *.mpeg *.webm *.wav *.flac *.ogg *.mp3 *.m4a "
               "*.aac *.opus);;All files (*)")
#: Fold and seed counts offered (cross-validation trains folds x seeds models).
FOLDS_RANGE, FOLDS_DEFAULT = (2, 10), 5
SEEDS_RANGE, SEEDS_DEFAULT = (1, 10), 3

EMPTY_NO_MODEL = ("No trained model yet: train one, or open a project that has one, to evaluate it.\n"
                  "Cross-validate trains its own models on the project's video; Open report… shows a report "
                  "written by hierface evaluate.")
EMPTY_NO_REPORT = "No report for this model yet: Evaluate on a clip… or Cross-validate"

# colours (the other views' palette)
HIERFACE = (138, 180, 248)
PERSON = (232, 234, 237)
ROW_COLOURS = {"ridge": (249, 171, 0), "nearest frame": (129, 201, 149), "nearest frame (cmvn)": (120, 217, 236),
               "mean shape": (154, 160, 166), "loudness": (197, 138, 249)}
OPTION_COLOURS = (HIERFACE, (242, 139, 130), (253, 214, 99), (120, 217, 236))
TARGET_COLOUR = "#fdd663"
MET_BG, MET_FG = QColor(30, 84, 52), QColor("#b7efc5")
MISSED_BG, MISSED_FG = QColor(110, 36, 36), QColor("#ffc4bf")
NOTE_STYLE = "color: #bdc1c6;"

# ----------------------------------------------------------------------------------------- the figures
# (the words are hierface_core.evaluation.report_text's, as in report.md; this view adds its colours)

#: The colour of each style of span (:data:`~hierface_core.evaluation.report_text.STYLES`).
SPAN_COLOURS = {"met": "#81c995", "missed": "#f28b82", "n/a": "#9aa0a6", "ahead": "#81c995", "behind": "#f28b82"}


def line_html(line: Line) -> str:
    """A line of the report's text as rich text: bold, coloured verdicts, notes in italics."""
    out = []
    for span in line:
        text = html.escape(span.text)
        if span.style == "strong":
            text = f"<b>{text}</b>"
        elif span.style == "note":
            text = f"<i>{text}</i>"
        elif span.style in SPAN_COLOURS:
            text = f"<span style='color: {SPAN_COLOURS[span.style]};'>{text}</span>"
        out.append(text)
    return "".join(out)


def title_text(doc: dict, folder: Path | None, saved: bool) -> str:
    """The report's title, and where it is kept."""
    text = report_title(doc)
    if folder is not None:
        text += f" · {folder}"
    elif not saved:
        text += " · not saved (Save report… keeps it)"
    return text


# ----------------------------------------------------------------------------------------- worker jobs


# ----------------------------------------------------------------------------------------- widgets

def bgr_pixmap(img: np.ndarray) -> QPixmap:
    """A QPixmap of an ``(H, W, 3)`` uint8 BGR image (a copy)."""
    rgb = np.ascontiguousarray(np.asarray(img, dtype=np.uint8)[..., ::-1])
    h, w = rgb.shape[:2]
    return QPixmap.fromImage(QImage(rgb.data, w, h, 3 * w, QImage.Format.Format_RGB888).copy())


def _series(values) -> np.ndarray:
    """A JSON series as floats, None as NaN (drawn as a gap)."""
    return np.array([np.nan if not isinstance(v, (int, float)) or isinstance(v, bool) else v
                     for v in (values or [])], dtype=np.float64)


def _pen(colour, width: float = 1.6, dashed: bool = False):
    return pg.mkPen(colour, width=width, style=Qt.PenStyle.DashLine if dashed else Qt.PenStyle.SolidLine)


def _legend(plot: pg.PlotWidget) -> pg.LegendItem:
    """A legend in one row along the plot's top left (the plots keep head room for it)."""
    return plot.addLegend(offset=(6, 2), labelTextColor="#e8eaed", brush=pg.mkBrush(32, 33, 36, 210),
                          verSpacing=-6, horSpacing=14)


def _fit_y(plot: pg.PlotWidget, ys, headroom: float = 0.3, lo: float | None = None,
           hi: float | None = None) -> None:
    """Auto range in x; in y the data's extent (and ``lo``/``hi``) with ``headroom`` of it above, for the legend."""
    plot.enableAutoRange(x=True, y=False)
    vals = [np.asarray(y, dtype=np.float64) for y in ys]
    vals = np.concatenate([v[np.isfinite(v)] for v in vals]) if vals else np.zeros(0)
    if lo is not None:
        vals = np.append(vals, lo)
    if hi is not None:
        vals = np.append(vals, hi)
    if not vals.size:
        plot.enableAutoRange()
        return
    a, b = float(vals.min()), float(vals.max())
    span = (b - a) or 1.0
    plot.setYRange(a - 0.04 * span, b + headroom * span, padding=0)


def _report_plot(title: str, height: int = 250) -> pg.PlotWidget:
    w = dark_plot(title)
    for ax in ("left", "bottom"):
        w.getAxis(ax).enableAutoSIPrefix(False)       # opening / IOD is 0.1, not 100 x0.001
    w.setMinimumHeight(height)
    w.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Fixed)
    w.setFixedHeight(height)
    w.getPlotItem().setMouseEnabled(x=True, y=False)     # drag along time; the wheel scrolls the page
    return w


class _WheelToScroll(QObject):
    """Sends wheel events over the plots to the page's scroll bar (the page scrolls, the plot does not zoom)."""

    def __init__(self, scroll: QScrollArea):
        super().__init__(scroll)
        self.scroll = scroll

    def eventFilter(self, obj, ev) -> bool:
        if ev.type() == QEvent.Type.Wheel:
            QApplication.sendEvent(self.scroll.verticalScrollBar(), ev)
            return True
        return False


class ReportView(QWidget):
    """How good the current model is: the report of an evaluation, made here or opened from a folder.

    Parameters
    ----------
    config : callable, optional
        Returns the :class:`~hierface_core.speech_appearance.train.TrainConfig` cross-validation trains
        with (the training form's current settings; it may raise the core's ConfigError).

    Signals
    -------
    error(object)
        An exception to show the user.
    status(str)
        A status bar message.
    report_changed()
        Another report is shown (or none).

    Attributes
    ----------
    doc : dict or None
        The record shown (``report.json``'s layout).
    folder : Path or None
        The folder it was read from or saved to (None: only in memory).
    last_progress : Progress or None
    """

    error = Signal(object)
    status = Signal(str)
    report_changed = Signal()

    def __init__(self, config: Callable | None = None, parent: QWidget | None = None):
        super().__init__(parent)
        self.config_source = config
        self.session = None
        self.model = None
        self.model_folder: Path | None = None
        self.doc: dict | None = None
        self.folder: Path | None = None
        self._report: Report | None = None          # the computed report shown (its images), if any
        self._sheet_pixmap: QPixmap | None = None
        self._job: Worker | None = None
        self._job_kind: str | None = None
        self._job_model = None
        self._generation = 0
        self._started = 0.0
        self.last_progress: Progress | None = None
        self.opening_curves: dict[str, pg.PlotDataItem] = {}
        self.mode_curves: dict[str, pg.PlotDataItem] = {}
        self.av_curves: dict[str, pg.PlotDataItem] = {}
        self.bar_items: dict[str, pg.BarGraphItem] = {}
        self.pool = WorkerPool(1, self)       # own thread: an evaluation never waits behind training
        app = QApplication.instance()
        if app is not None:
            app.aboutToQuit.connect(self.shutdown)

        self.toolbar = self._build_toolbar()
        self._build_progress()
        self._build_report()
        self._build_plots()
        self._build_page()
        self.hint = QLabel(EMPTY_NO_MODEL)
        self.hint.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.hint.setWordWrap(True)
        self.hint.setStyleSheet("color: #9aa0a6; font-size: 13px;")

        lay = QVBoxLayout(self)
        lay.setContentsMargins(8, 8, 8, 8)
        lay.addWidget(self.toolbar)
        lay.addWidget(self.progress_row)
        lay.addWidget(self.scroll, 1)
        lay.addWidget(self.hint, 1)
        self.clear_report(EMPTY_NO_MODEL)

    def _build_toolbar(self):
        """The buttons, in a toolbar that wraps at a narrow window."""
        self.evaluate_button = QPushButton("Evaluate on a clip…")
        self.evaluate_button.clicked.connect(self._menu_evaluate)
        self.other_box = QCheckBox("Another speaker")
        self.other_box.setToolTip("The clip shows someone other than the trained person: their own mouth "
                                  "opening is the truth for r_open (lip and point errors across faces are not "
                                  "reported)")
        self.render_box = QCheckBox("Render")
        self.render_box.setChecked(True)
        self.render_box.setToolTip("Render the synthesized frames to measure mouth sharpness and the seam step "
                                   "(and keep a contact sheet of the mouth); slower")
        self.cv_button = QPushButton("Cross-validate")
        self.cv_button.clicked.connect(self.cross_validate)
        self.folds_spin = QSpinBox()
        self.folds_spin.setRange(*FOLDS_RANGE)
        self.folds_spin.setValue(FOLDS_DEFAULT)
        self.folds_spin.setPrefix("folds ")
        self.folds_spin.setToolTip("Blocked folds of the project's video: each model is trained on the other "
                                   "folds and scored on its own")
        self.seeds_spin = QSpinBox()
        self.seeds_spin.setRange(*SEEDS_RANGE)
        self.seeds_spin.setValue(SEEDS_DEFAULT)
        self.seeds_spin.setPrefix("seeds ")
        self.seeds_spin.setToolTip("k-means seeds 0..n-1 per fold; each fold's figures are averaged over them")
        for spin in (self.folds_spin, self.seeds_spin):
            spin.valueChanged.connect(lambda _v: self._sync())
        self.open_button = QPushButton("Open report…")
        self.open_button.setToolTip("Show a report folder written by hierface evaluate (or saved here)")
        self.open_button.clicked.connect(self._menu_open)
        self.save_button = QPushButton("Save report…")
        self.save_button.setToolTip("Write the report shown to a new folder: report.json, report.md and the "
                                    "plots (a folder hierface did not write is never replaced)")
        self.save_button.clicked.connect(self._menu_save)
        self.cancel_button = QPushButton("Cancel")
        self.cancel_button.setToolTip("Stop the evaluation at its next step; nothing is written")
        self.cancel_button.clicked.connect(self.cancel)

        # a toolbar that wraps at a narrow window (a laptop's screen): three groups, each kept whole
        top = flow_row(group(self.evaluate_button, self.other_box, self.render_box),
                       group(self.cv_button, self.folds_spin, self.seeds_spin),
                       group(self.open_button, self.save_button, self.cancel_button), spacing=18)
        return top

    def _build_progress(self):
        """The progress row of a running evaluation (hidden between runs)."""
        self.stage_label = QLabel("")
        self.stage_label.setStyleSheet(NOTE_STYLE)
        self.progress_bar = QProgressBar()
        self.progress_bar.setRange(0, 1000)
        self.progress_bar.setTextVisible(False)
        self.progress_bar.setFixedWidth(220)
        self.time_label = QLabel("")
        self.time_label.setStyleSheet(NOTE_STYLE)
        self.progress_row = QWidget()
        pr = QHBoxLayout(self.progress_row)
        pr.setContentsMargins(0, 0, 0, 0)
        pr.addWidget(self.stage_label, 1)
        pr.addWidget(self.progress_bar)
        pr.addWidget(self.time_label)
        self.progress_row.hide()

    def _build_report(self):
        """The report's title, headline, table and its key, and the other figures."""
        self.title_label = QLabel("")
        self.title_label.setWordWrap(True)
        self.title_label.setTextFormat(Qt.TextFormat.PlainText)
        self.title_label.setStyleSheet("color: #9aa0a6;")
        self.title_label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.headline_label = QLabel("")
        self.headline_label.setWordWrap(True)
        self.headline_label.setTextFormat(Qt.TextFormat.RichText)
        self.headline_label.setStyleSheet("font-size: 14px; color: #e8eaed;")
        self.table = QTableWidget()
        self.table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.setSelectionMode(QAbstractItemView.SelectionMode.NoSelection)
        self.table.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        self.table.verticalHeader().hide()
        self.table.setVerticalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        self.table.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAsNeeded)
        self.table.setShowGrid(False)
        self.table.setAlternatingRowColors(False)
        self.table.setStyleSheet("QTableWidget { background: #202124; border: 1px solid #3c4043; }"
                                 "QHeaderView::section { background: #292a2d; color: #bdc1c6; border: 0; "
                                 "border-bottom: 1px solid #3c4043; padding: 4px 8px; }")
        self.table.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Fixed)
        self.key_label = QLabel("")
        self.key_label.setWordWrap(True)
        self.key_label.setTextFormat(Qt.TextFormat.RichText)
        self.key_label.setStyleSheet("color: #9aa0a6;")
        self.figures_label = QLabel("")
        self.figures_label.setWordWrap(True)
        self.figures_label.setTextFormat(Qt.TextFormat.RichText)
        self.figures_label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.figures_label.setStyleSheet("color: #bdc1c6;")

    def _build_plots(self):
        """The plots (folds, opening, texture modes, A/V lags) and the contact sheet."""
        self.folds_plot = _report_plot("r_open on each held-out fold")
        self.folds_plot.getPlotItem().setMouseEnabled(x=False, y=False)
        self.folds_plot.setLabel("left", "r_open", color="#bdc1c6")
        self.folds_legend = _legend(self.folds_plot)
        self.opening_plot = _report_plot("Mouth opening")
        self.opening_plot.setLabel("bottom", "video frame", color="#bdc1c6")
        self.opening_plot.setLabel("left", "opening / IOD", color="#bdc1c6")
        self.opening_legend = _legend(self.opening_plot)
        self.mode_plot = _report_plot("Texture-mode trajectory", 240)
        self.mode_plot.setLabel("bottom", "video frame", color="#bdc1c6")
        self.mode_plot.setLabel("left", "b / s.d.", color="#bdc1c6")
        self.mode_legend = _legend(self.mode_plot)
        self.node_box = QComboBox()
        self.node_box.setToolTip("The node whose texture modes are drawn")
        self.mode_box = QComboBox()
        self.mode_box.setToolTip("The texture mode drawn (the paper's Figs 9 and 10 show the first few)")
        self.node_box.currentIndexChanged.connect(lambda _i: self._node_changed())
        self.mode_box.currentIndexChanged.connect(lambda _i: self._draw_mode())
        self.modes_panel = QWidget()
        mp = QVBoxLayout(self.modes_panel)
        mp.setContentsMargins(0, 0, 0, 0)
        row = QHBoxLayout()
        row.addWidget(QLabel("Node"))
        row.addWidget(self.node_box)
        row.addSpacing(8)
        row.addWidget(QLabel("Mode"))
        row.addWidget(self.mode_box)
        row.addStretch(1)
        mp.addLayout(row)
        mp.addWidget(self.mode_plot)
        self.av_plot = _report_plot("Opening against speech energy by lag", 240)
        self.av_plot.getPlotItem().setMouseEnabled(x=False, y=False)
        self.av_plot.setLabel("bottom", "lag (frames; + = picture late)", color="#bdc1c6")
        self.av_plot.setLabel("left", "correlation", color="#bdc1c6")
        self.av_legend = _legend(self.av_plot)
        self.av_panel = QWidget()
        ap = QVBoxLayout(self.av_panel)
        ap.setContentsMargins(0, 0, 0, 0)
        ap.addStretch(1)
        ap.addWidget(self.av_plot)
        # the contact sheet
        self.sheet_box = QGroupBox("Contact sheet of the mouth")
        sb = QVBoxLayout(self.sheet_box)
        self.sheet_label = QLabel("")
        self.sheet_label.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.sheet_label.setSizePolicy(QSizePolicy.Policy.Ignored, QSizePolicy.Policy.Fixed)
        sb.addWidget(self.sheet_label)

    def _build_page(self):
        """The scrolled page that holds the report, top to bottom."""
        self.page = QWidget()
        pv = QVBoxLayout(self.page)
        pv.setContentsMargins(0, 0, 4, 0)
        pv.setSpacing(8)
        pv.addWidget(self.title_label)
        pv.addWidget(self.headline_label)
        pv.addWidget(self.table)
        pv.addWidget(self.key_label)
        pv.addWidget(self.folds_plot)
        pv.addWidget(self.opening_plot)
        pair = QHBoxLayout()
        pair.addWidget(self.modes_panel, 3)
        pair.addWidget(self.av_panel, 2)
        pv.addLayout(pair)
        figs = QGroupBox("Other figures")
        fl = QVBoxLayout(figs)
        fl.addWidget(self.figures_label)
        self.figures_box = figs
        pv.addWidget(figs)
        pv.addWidget(self.sheet_box)
        pv.addStretch(1)
        self.scroll = QScrollArea()
        self.scroll.setWidgetResizable(True)
        self.scroll.setFrameShape(QFrame.Shape.NoFrame)
        self.scroll.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        self.scroll.setWidget(self.page)
        wheel = _WheelToScroll(self.scroll)
        for plot in (self.folds_plot, self.opening_plot, self.mode_plot, self.av_plot):
            plot.viewport().installEventFilter(wheel)
        self.scroll.viewport().installEventFilter(self)       # the contact sheet follows the page's width

    # ------------------------------------------------------------------ state
    @property
    def running(self) -> bool:
        return self._job is not None

    @property
    def render(self) -> bool:
        return self.render_box.isChecked()

    def follow(self, session) -> None:
        """Evaluate ``session``'s model and show its report (kept beside its folder) whenever it changes."""
        self.session = session
        session.project_changed.connect(self._project_changed)
        session.model_changed.connect(self._model_changed)
        self._model_changed()

    def _project(self):
        return None if self.session is None else self.session.project

    def _why_not_evaluate(self) -> str | None:
        if self.running:
            return "an evaluation is running"
        if self.model is None:
            return "train a model first (or open a project that has one)"
        return None

    def _why_not_cv(self) -> str | None:
        if self.running:
            return "an evaluation is running"
        p = self._project()
        if p is None:
            return "open a project first: cross-validation trains on its video and landmarks"
        if self.config_source is None:
            return "no training settings to cross-validate with"
        return None

    def _sync(self) -> None:
        reason = self._why_not_evaluate()
        self.evaluate_button.setEnabled(reason is None)
        self.evaluate_button.setToolTip(
            reason or "Drive the model with a clip's speech and score it against the baselines: a video with "
                      "NAME.landmarks.json beside it is scored against those landmarks, any other video or a "
                      "sound is judged on its sound alone")
        reason = self._why_not_cv()
        n = self.folds_spin.value() * self.seeds_spin.value()
        self.cv_button.setEnabled(reason is None)
        self.cv_button.setToolTip(
            reason or f"Train {self.folds_spin.value()} folds x {self.seeds_spin.value()} seeds = {n} models on the "
                      "project's video with the training form's settings, each scored on the frames it never saw "
                      "(the report no single clip can give)")
        for w in (self.other_box, self.render_box, self.folds_spin, self.seeds_spin):
            w.setEnabled(not self.running)
        self.save_button.setEnabled(not self.running and self.doc is not None)
        self.cancel_button.setEnabled(self.running)

    # ------------------------------------------------------------------ the session
    def _project_changed(self) -> None:
        """Another project: whatever ran for the old one stops, its report goes."""
        self._generation += 1
        if self._job is not None:
            self._job.cancel()
        self.clear_report()

    def _model_changed(self) -> None:
        s = self.session
        model = None if s is None else s.model
        p = self._project()
        folder = None if p is None else p.model
        if self._job is not None and self._job_kind == "clip" and model is not self._job_model:
            self._job.cancel()                 # its report would be of a model no longer shown
        self.model, self.model_folder = model, folder
        if model is not None and folder is not None:
            rf = model_report_folder(folder)
            if (rf / "report.json").is_file():
                try:
                    doc = read_report(rf).data
                except (HierfaceError, OSError) as exc:
                    doc = None
                    self.status.emit(f"the report beside the model ({rf.name}) cannot be read: {exc}")
                if doc is not None and report_matches_model(doc, model):
                    if self.show_report(doc, folder=rf):
                        return
                elif doc is not None:
                    self.status.emit(f"{rf.name} is the report of an earlier training of this model: evaluate "
                                     "it again")
        if self.doc is not None and self.doc.get("kind") == "cross-validation":
            self._sync()                       # a cross-validation trains its own models: still the project's
            return
        self.clear_report(EMPTY_NO_MODEL if model is None else EMPTY_NO_REPORT)

    # ------------------------------------------------------------------ jobs
    def _start(self, make_work, kind: str, name: str, on_finished) -> Worker:
        gen = self._generation
        w = Worker(make_work, name=name)
        w.signals.progress.connect(lambda p, g=gen: self._progress(p) if g == self._generation else None)
        w.signals.finished.connect(lambda result, g=gen: on_finished(result) if g == self._generation else None)
        w.signals.error.connect(lambda exc, g=gen, k=kind: self._failed(exc, k) if g == self._generation else None)
        w.signals.cancelled.connect(lambda g=gen, k=kind: self._cancelled(k) if g == self._generation else None)
        w.signals.done.connect(lambda w=w: self._done(w))
        self._job, self._job_kind = w, kind
        self._started = time.monotonic()
        self.last_progress = None
        self.stage_label.setText("starting")
        self.progress_bar.setValue(0)
        self.time_label.setText("")
        self.progress_row.show()
        self.pool.start(w)
        self._sync()
        return w

    def _progress(self, p: Progress) -> None:
        self.last_progress = p
        text = f"{p.stage} {p.done}/{p.total}"
        if p.message:
            text += f": {p.message}"
        self.stage_label.setText(text)
        self.progress_bar.setValue(int(round(1000 * min(max(p.fraction, 0.0), 1.0))))
        # a cross-validation is one stage from start to end: its fraction is the whole run's
        overall = p.fraction if self._job_kind == "cv" else 0.0
        self.time_label.setText(time_text(time.monotonic() - self._started, overall))

    def _done(self, worker: Worker) -> None:
        if self._job is worker:
            self._job, self._job_kind, self._job_model = None, None, None
        self._sync()

    def _ended(self, what: str) -> None:
        self.stage_label.setText(what)
        self.time_label.setText(time_text(time.monotonic() - self._started, 1.0))

    def _failed(self, exc: Exception, kind: str) -> None:
        self._ended("failed: the report shown is as it was")
        self.progress_bar.setValue(0)
        self.error.emit(exc)

    def _cancelled(self, kind: str) -> None:
        self._ended("cancelled: nothing was written")
        self.progress_bar.setValue(0)
        what = {"clip": "evaluation", "cv": "cross-validation", "save": "saving"}.get(kind, "job")
        self.status.emit(f"{what} cancelled; nothing was written")

    def cancel(self) -> bool:
        """Ask the running job to stop at its next step."""
        if self._job is None:
            return False
        self._job.cancel()
        self.stage_label.setText("cancelling…")
        self.cancel_button.setEnabled(False)
        return True

    def shutdown(self, timeout_ms: int = 10000) -> bool:
        """Stop the running job and wait for it (the application is closing)."""
        try:
            return self.pool.shutdown(timeout_ms)
        except RuntimeError:          # already deleted with its window
            return True

    # ------------------------------------------------------------------ evaluate on a clip
    def _menu_evaluate(self) -> None:
        start = str(Path(self._project().video).parent) if self._project() is not None else str(Path.home())
        path, _ = QFileDialog.getOpenFileName(self, "Evaluate the model on a clip (a video or a sound)", start,
                                              CLIP_FILTER)
        if path:
            self.evaluate_clip(path)

    def evaluate_clip(self, path: str | os.PathLike) -> bool:
        """Evaluate the current model on the video or sound at ``path`` (on the worker)."""
        reason = self._why_not_evaluate()
        if reason is not None:
            self.status.emit(f"cannot evaluate: {reason}")
            return False
        clip = Path(path)
        model, folder = self.model, self.model_folder
        marks = landmarks_beside(clip)
        speaker = "other" if self.other_box.isChecked() else "same"
        render = self.render
        if marks is not None:
            note = (f"scoring {clip.name} against {marks.name}"
                    + (" as another speaker" if speaker == "other" else ""))
        else:
            why = ("a sound" if clip.suffix.lower() in AUDIO_SUFFIXES else
                   f"no {clip.with_suffix('.landmarks.json').name} beside it")
            note = f"judging {clip.name} on its sound alone ({why})"
        p = self._project()
        if marks is not None and p is not None and clip.resolve() == Path(p.video).resolve():
            note += "; this is the training video: frames the model was trained on score higher than new speech"
        self.status.emit(note)
        w = self._start(lambda: evaluate_clip_job(model, clip, speaker=speaker, render=render, model_folder=folder),
                        "clip", f"evaluate {clip.name}", self._clip_done)
        self._job_model = model
        return w is not None

    def _clip_done(self, result: ClipResult) -> None:
        self._ended("done")
        self.progress_bar.setValue(1000)
        self.show_report(result.report.data, report=result.report, folder=result.saved)
        if result.saved is not None:
            self.status.emit(f"saved the report beside the model: {result.saved}")
        elif result.save_error is not None:
            where = model_report_folder(self.model_folder) if self.model_folder is not None else None
            self.status.emit(f"{where.name if where else 'the report folder'} holds something hierface did not "
                             "write: nothing was saved there (Save report… keeps this report elsewhere)")
        else:
            self.status.emit("the model has no folder yet, so its report is not kept: Save report… keeps it")

    # ------------------------------------------------------------------ cross-validation
    def cross_validate(self) -> bool:
        """Cross-validate the training form's settings on the open project's video and landmarks."""
        reason = self._why_not_cv()
        if reason is not None:
            self.status.emit(f"cannot cross-validate: {reason}")
            return False
        try:
            config = self.config_source()
        except HierfaceError as exc:
            self.error.emit(exc)
            return False
        p = self._project()
        video, landmarks = Path(p.video), p.landmarks
        n_folds, n_seeds, render = self.folds_spin.value(), self.seeds_spin.value(), self.render
        n = n_folds * n_seeds
        self.status.emit(f"cross-validation trains {n_folds} folds x {n_seeds} seeds = {n} models on {video.name}"
                         f"{self._estimate(n, n_folds)}; Cancel stops it")
        self._start(lambda: cross_validate_job(video, landmarks, config, n_folds=n_folds, n_seeds=n_seeds,
                                               render=render), "cv", f"cross-validate {video.name}", self._cv_done)
        return True

    def _estimate(self, n_models: int, n_folds: int) -> str:
        """", about 4 min (from this model's training time)" when the shown model tells, else ""."""
        m = self.model
        timings = (m.info or {}).get("timings_s") if m is not None else None
        if not isinstance(timings, dict):
            return ""
        total = sum(float(v) for v in timings.values() if isinstance(v, (int, float)))
        if total <= 0:
            return ""
        s = n_models * total * (n_folds - 1) / n_folds * 1.15        # each on (n-1)/n of the frames, + scoring
        clock = f"{s / 60:.0f} min" if s >= 90 else f"{s:.0f} s"
        return f" (about {clock}, from the {total:.0f} s this model took to train)"

    def _cv_done(self, report: Report) -> None:
        self._ended("done")
        self.progress_bar.setValue(1000)
        self.show_report(report.data, report=report)
        self.status.emit(f"cross-validation done: {report.data.get('figures', {}).get('models_trained')} models "
                         "in " f"{time_text(time.monotonic() - self._started, 1.0).split(' ')[0]}; Save report… "
                         "keeps it")

    # ------------------------------------------------------------------ open and save
    def _menu_open(self) -> None:
        start = str(self.folder.parent if self.folder else
                    self.model_folder.parent if self.model_folder else Path.home())
        path = QFileDialog.getExistingDirectory(self, "Open a report folder (written by hierface evaluate)", start)
        if path:
            self.open_report(path)

    def open_report(self, folder: str | os.PathLike) -> bool:
        """Show the report in ``folder``; a folder that is not one (or is damaged) is an error, the report shown
        stays."""
        folder = Path(folder)
        try:
            doc = read_report(folder).data
        except (HierfaceError, OSError) as exc:
            self.error.emit(exc)
            return False
        if folder.is_file():
            folder = folder.parent
        if not self.show_report(doc, folder=folder):
            return False
        self.status.emit(f"opened the report {folder}")
        return True

    def _menu_save(self) -> None:
        if self.doc is None:
            return
        base = self.folder.parent if self.folder else (self.model_folder.parent if self.model_folder
                                                       else Path.home())
        name = "cross-validation.report" if self.doc.get("kind") == "cross-validation" else "report"
        path, _ = QFileDialog.getSaveFileName(self, "Save the report as a new folder", str(base / name), "",
                                              options=QFileDialog.Option.DontConfirmOverwrite)
        if path:
            self.save_report(path)

    def save_report(self, folder: str | os.PathLike) -> bool:
        """Write the report shown to ``folder`` (on the worker; an OutputError leaves the folder as it was)."""
        if self.doc is None or self.running:
            return False
        folder = Path(folder)
        doc, source = self.doc, self.folder
        images = dict(self._report.images) if self._report is not None else None
        self._start(lambda: save_report_job(doc, images, source, folder), "save", f"save {folder.name}",
                    lambda out, d=doc: self._saved(out, d))
        return True

    def _saved(self, folder: Path, doc: dict) -> None:
        self._ended("saved")
        self.progress_bar.setValue(1000)
        if doc is self.doc:
            self.folder = Path(folder)
            self.title_label.setText(title_text(self.doc, self.folder, True))
        self.status.emit(f"saved the report to {folder}")

    # ------------------------------------------------------------------ showing
    def clear_report(self, hint: str | None = None) -> None:
        """Show no report: the empty state (``hint``: its text)."""
        if hint is None:
            hint = EMPTY_NO_MODEL if self.model is None else EMPTY_NO_REPORT
        self.doc, self.folder, self._report, self._sheet_pixmap = None, None, None, None
        self.hint.setText(hint)
        self.hint.show()
        self.scroll.hide()
        self.opening_curves, self.mode_curves, self.av_curves, self.bar_items = {}, {}, {}, {}
        self._sync()
        self.report_changed.emit()

    def show_report(self, doc: dict, *, report: Report | None = None, folder: Path | None = None) -> bool:
        """Show the report record ``doc`` (``report``: the computed report, for its images; ``folder``: where it is
        kept). A record this view cannot draw is an error and the report shown before stays."""
        previous = (self.doc, self._report, self.folder)
        try:
            self._draw(doc, report, folder)
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
            if previous[0] is not None:
                try:
                    self._draw(*previous)
                except Exception:                        # noqa: BLE001 - it was drawn once; never lose the view
                    self.clear_report()
            else:
                self.clear_report()
            where = f" {folder / 'report.json'}" if folder is not None else ""
            self.error.emit(ReportError(f"the report{where} is damaged and cannot be shown "
                                        f"({type(exc).__name__}: {exc})"))
            return False
        self._sync()
        self.report_changed.emit()
        return True

    def _draw(self, doc: dict, report: Report | None, folder: Path | None) -> None:
        if not isinstance(doc, dict):
            raise TypeError("the record is not an object")
        kind = doc["kind"]
        keys, headers, rows = figures_table(doc)
        head = "<br>".join(line_html(h) for h in headline(doc))
        lines = [line_html(line) for line in figure_lines(doc)]
        self._fill_table(kind, keys, headers, rows)
        self.doc, self._report, self.folder = doc, report, Path(folder) if folder is not None else None
        self.title_label.setText(title_text(doc, self.folder, report is None))
        self.headline_label.setText(head)
        self.figures_label.setText("<ul style='margin-left: -20px;'>" + "".join(f"<li>{t}</li>" for t in lines)
                                   + "</ul>")
        self._draw_opening(doc)
        self._draw_folds(doc)
        self._fill_modes(doc)
        self._draw_av(doc)
        self._show_sheet(report, self.folder)
        self.hint.hide()
        self.scroll.show()
        QTimer.singleShot(0, self._fit_table_height)        # once the page is laid out at its width

    def _fill_table(self, kind: str, keys: list[str], headers: list[str], rows: list[Row]) -> None:
        t = self.table
        t.clear()
        if not rows:
            t.setRowCount(0)
            t.setColumnCount(0)
            t.hide()
            self.key_label.hide()
            return
        t.show()
        t.setColumnCount(len(headers) + 1)
        t.setRowCount(len(rows))
        head = ["method" if kind != "cross-validation" else "option set / baseline"] + headers
        for j, h in enumerate(head):
            item = QTableWidgetItem(h)
            if j:
                fig = keys[j - 1].split(":")[0]
                tgt = target_for(kind, fig, keys[j - 1].split(":")[1] if ":" in keys[j - 1] else "mean")
                tip = COLUMN_TIPS.get(fig, "")
                if tgt is not None:
                    tip += f"\ntarget {tgt.text}"
                item.setToolTip(tip)
            t.setHorizontalHeaderItem(j, item)
        bold = QFont(t.font())
        bold.setBold(True)
        best = [best_rows(rows, j, keys[j].split(":")[0]) for j in range(len(keys))]
        for i, row in enumerate(rows):
            label = QTableWidgetItem(row.label if row.main else f"{row.label} (baseline)")
            if row.main:
                label.setForeground(QBrush(QColor(*HIERFACE)))
            else:
                label.setForeground(QBrush(QColor("#bdc1c6")))
            t.setItem(i, 0, label)
            for j, c in enumerate(row.cells, start=1):
                item = QTableWidgetItem(c.text)
                item.setTextAlignment(Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter)
                item.setToolTip(c.tip)
                item.setData(Qt.ItemDataRole.UserRole, c.met)
                if i in best[j - 1]:                     # bold: the best of its column, whichever row it is
                    item.setFont(bold)
                if c.met is not None:
                    bg, fg = (MET_BG, MET_FG) if c.met else (MISSED_BG, MISSED_FG)
                    if not row.main:       # a baseline's mark is fainter: the model's own is what is judged
                        bg = QColor(bg.red(), bg.green(), bg.blue(), 120)
                    item.setBackground(QBrush(bg))
                    item.setForeground(QBrush(fg))
                elif c.value is None:
                    item.setForeground(QBrush(QColor("#6f7378")))
                t.setItem(i, j, item)
        hh = t.horizontalHeader()
        hh.setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        hh.setStretchLastSection(False)
        t.resizeColumnsToContents()
        t.resizeRowsToContents()
        self._fit_table_height()
        targets = table_targets(kind, rows)
        self.key_label.setText(
            "<span style='background: #1e5434; color: #b7efc5;'>&nbsp;met&nbsp;</span> "
            "<span style='background: #6e2424; color: #ffc4bf;'>&nbsp;missed&nbsp;</span> &nbsp;targets: "
            + ", ".join(f"{target_name(kind, t)} {html.escape(t.text)}" for t in targets)
            + (". Errors are over the inter-ocular distance" if any("error" in k for k in keys) else "")
            + "; <b>bold</b>: the best of its column; hover a cell for its target"
            + (" and its value on each fold" if kind == "cross-validation" else "") + ".")
        self.key_label.show()

    def _fit_table_height(self) -> None:
        """The table as tall as its rows (no inner vertical scrolling), plus the horizontal scroll bar when the
        columns are wider than the page."""
        t = self.table
        if t.rowCount() == 0:
            return
        hh = t.horizontalHeader()
        height = hh.height() + sum(t.rowHeight(i) for i in range(t.rowCount())) + 2 * t.frameWidth() + 2
        if hh.length() > t.width() - 2 * t.frameWidth():
            height += t.horizontalScrollBar().sizeHint().height()
        if t.height() != height:
            t.setFixedHeight(height)

    # ---- plots
    def _draw_opening(self, doc: dict) -> None:
        plot, legend = self.opening_plot, self.opening_legend
        plot.clear()
        legend.clear()
        self.opening_curves = {}
        series = doc.get("series") or {}
        op = series.get("opening") or {}
        kind = doc["kind"]
        if not op:
            plot.hide()
            return
        plot.show()
        if kind == "cross-validation":
            plot.setLabel("bottom", "video frame", color="#bdc1c6")
            n = len(op.get("person") or [])
            x = np.arange(n, dtype=np.float64)
            lines = [("person", "the person", PERSON, 1.4, True)]
            for i, name in enumerate(doc.get("option_sets") or []):
                lines.append((name, f"{name} (held out, seed {(doc.get('seeds') or [0])[0]})",
                              OPTION_COLOURS[i % len(OPTION_COLOURS)], 1.8, False))
            for a, _b in (doc.get("folds") or [])[1:]:
                plot.addItem(pg.InfiniteLine(a, angle=90, pen=pg.mkPen("#5f6368", width=1,
                                                                          style=Qt.PenStyle.DotLine)))
            plot.setTitle("Mouth opening: every frame predicted by the model that never saw its fold (dotted: the "
                          "folds)", color="#e8eaed", size="10pt")
        else:
            plot.setLabel("bottom", "frame of the sound" if kind == "audio" else "video frame", color="#bdc1c6")
            start = int(((series.get("frames") or [0])[0]) or 0)
            n = len(op.get("hierface") or [])
            x = np.arange(start, start + n, dtype=np.float64)
            lines = [("person", "the person", PERSON, 1.4, True), ("hierface", "hierface", HIERFACE, 2.0, False),
                     ("ridge", "ridge baseline", ROW_COLOURS["ridge"], 1.0, False)]
            r = ((doc.get("methods") or {}).get("hierface") or {}).get("r_open")
            plot.setTitle("Mouth opening (inner lips / IOD)" + (f": r_open {fmt(number(r), 'r_open')}"
                                                                if number(r) is not None else ""),
                          color="#e8eaed", size="10pt")
        for key, label, colour, width, dashed in lines:
            if key not in op:
                continue
            y = _series(op[key])
            curve = plot.plot(x[:len(y)], y, pen=_pen(colour, width, dashed), connect="finite", name=label)
            if key == "hierface" or key in (doc.get("option_sets") or []):
                curve.setZValue(3)
            self.opening_curves[key] = curve
        legend.setColumnCount(max(1, len(self.opening_curves)))
        _fit_y(plot, [c.getData()[1] for c in self.opening_curves.values()], lo=0.0)

    def _draw_folds(self, doc: dict) -> None:
        plot, legend = self.folds_plot, self.folds_legend
        plot.clear()
        legend.clear()
        self.bar_items = {}
        if doc["kind"] != "cross-validation":
            plot.hide()
            return
        table = doc.get("table") or {}
        folds = doc.get("folds") or []
        options = list(doc.get("option_sets") or [])
        rows = [r for r in options + list(doc.get("baselines") or [])      # (a still mouth has no r_open)
                if np.isfinite(_series(((table.get(r) or {}).get("r_open") or {}).get("per_fold"))).any()]
        if not rows or not folds:
            plot.hide()
            return
        plot.show()
        width = 0.8 / len(rows)
        lo = 0.0
        for j, r in enumerate(rows):
            per = _series(table[r]["r_open"]["per_fold"])[:len(folds)]
            ok = np.isfinite(per)
            xs = np.arange(len(per), dtype=np.float64)[ok] + (j - (len(rows) - 1) / 2) * width
            colour = (OPTION_COLOURS[options.index(r) % len(OPTION_COLOURS)] if r in options
                      else ROW_COLOURS.get(r, (200, 200, 200)))
            bars = pg.BarGraphItem(x=xs, height=per[ok], width=width * 0.92, brush=pg.mkBrush(*colour, 220),
                                   pen=pg.mkPen(None))
            plot.addItem(bars)
            legend.addItem(bars, r if r in options else f"{r} (baseline)")
            self.bar_items[r] = bars
            if ok.any():
                lo = min(lo, float(per[ok].min()))
        target = f"{TARGETS['r_open'].low:g}"
        line = pg.InfiniteLine(float(target), angle=0, movable=False,
                               pen=pg.mkPen(TARGET_COLOUR, width=1.5, style=Qt.PenStyle.DashLine),
                               label=f"target {target}", labelOpts={"color": TARGET_COLOUR, "position": 0.03,
                                                                     "anchors": [(0, 1), (0, 1)]})
        line.setZValue(5)
        plot.addItem(line)
        plot.getAxis("bottom").setTicks([[(i, f"frames {a}-{b - 1}") for i, (a, b) in enumerate(folds)]])
        legend.setColumnCount(min(len(rows), 6))
        plot.setTitle("r_open on each held-out fold (hierface: the mean over seeds)", color="#e8eaed", size="10pt")
        plot.setXRange(-0.5, len(folds) - 0.5, padding=0.02)
        plot.setYRange(min(lo, 0.0), 1.25, padding=0)      # room for the legend above the bars

    def _fill_modes(self, doc: dict) -> None:
        self._modes = (doc.get("series") or {}).get("texture_modes") or {}
        self._mode_r = (doc.get("figures") or {}).get("texture_mode_r") or {}
        self._mode_start = int(((doc.get("series") or {}).get("frames") or [0])[0] or 0)
        self.node_box.blockSignals(True)
        keep = self.node_box.currentData()
        self.node_box.clear()
        names = list(self._modes)
        for n in names:
            self.node_box.addItem(n, n)
        if names:
            mouth = (doc.get("figures") or {}).get("mouth_node")     # the model's mouth, as the report records it
            start = keep if keep in names else (mouth if mouth in names else names[0])
            self.node_box.setCurrentIndex(names.index(start))
        self.node_box.blockSignals(False)
        self.modes_panel.setVisible(bool(names))
        self._node_changed()

    def _node_changed(self) -> None:
        node = self.node_box.currentData()
        keep = max(self.mode_box.currentIndex(), 0)
        self.mode_box.blockSignals(True)
        self.mode_box.clear()
        if node is not None:
            rs = self._mode_r.get(node) or []
            for j in range(len(self._modes[node].get("hierface") or [])):
                r = number(rs[j]) if j < len(rs) else None
                self.mode_box.addItem(f"{j + 1}" + (f"  (r {r:.2f})" if r is not None else ""), j)
            self.mode_box.setCurrentIndex(min(keep, self.mode_box.count() - 1))
        self.mode_box.blockSignals(False)
        self._draw_mode()

    def _draw_mode(self) -> None:
        plot, legend = self.mode_plot, self.mode_legend
        plot.clear()
        legend.clear()
        self.mode_curves = {}
        node, j = self.node_box.currentData(), self.mode_box.currentData()
        if node is None or j is None:
            return
        tr = self._modes[node]
        sds = tr.get("sd") or []
        sd = number(sds[j]) if j < len(sds) else None
        sd = sd if sd else 1.0
        h = _series(tr["hierface"][j]) / sd
        x = np.arange(self._mode_start, self._mode_start + len(h), dtype=np.float64)
        for v in (-2.0, 2.0):
            plot.addItem(pg.InfiniteLine(v, angle=0, pen=pg.mkPen("#9aa0a6", width=1, style=Qt.PenStyle.DotLine)))
        if j < len(tr.get("person") or []):
            p = _series(tr["person"][j]) / sd
            self.mode_curves["person"] = plot.plot(x[:len(p)], p, pen=_pen(PERSON, 1.4, True), connect="finite",
                                                   name="the person (projected)")
        self.mode_curves["hierface"] = plot.plot(x, h, pen=_pen(HIERFACE, 2.0), connect="finite", name="hierface")
        legend.setColumnCount(len(self.mode_curves))
        rs = self._mode_r.get(node) or []
        r = number(rs[j]) if j < len(rs) else None
        plot.setTitle(f"{html.escape(str(node))}, texture mode {j + 1} (s.d. units; Figs 9-10)"
                      + (f": r = {r:.2f}" if r is not None else ""), color="#e8eaed", size="10pt")
        _fit_y(plot, [c.getData()[1] for c in self.mode_curves.values()], headroom=0.35, lo=-2.0, hi=2.0)

    def _draw_av(self, doc: dict) -> None:
        plot, legend = self.av_plot, self.av_legend
        plot.clear()
        legend.clear()
        self.av_curves = {}
        av = (doc.get("series") or {}).get("av_correlation")
        if not av or not av.get("lags"):
            self.av_panel.hide()
            return
        self.av_panel.show()
        lags = _series(av["lags"])
        for key, label, colour, dashed in (("person", "the person", PERSON, True),
                                           ("hierface", "hierface", HIERFACE, False)):
            if key in av:
                y = _series(av[key])
                self.av_curves[key] = plot.plot(lags[:len(y)], y, pen=_pen(colour, 1.4 if dashed else 2.0, dashed),
                                                connect="finite", name=label, symbol="o", symbolSize=4,
                                                symbolBrush=colour, symbolPen=None)
        off = number((doc.get("figures") or {}).get("av_offset"))
        if off is not None:
            plot.addItem(pg.InfiniteLine(off, angle=90, pen=pg.mkPen(TARGET_COLOUR, width=1,
                                                                     style=Qt.PenStyle.DashLine)))
        plot.setTitle("Opening vs speech energy by lag" + (f": A/V offset {fmt(off)}" if off is not None else ""),
                      color="#e8eaed", size="10pt")
        legend.setColumnCount(max(1, len(self.av_curves)))
        _fit_y(plot, [c.getData()[1] for c in self.av_curves.values()], headroom=0.35)

    def _show_sheet(self, report: Report | None, folder: Path | None) -> None:
        pix = None
        if report is not None and report.images.get("contact_sheet") is not None:
            pix = bgr_pixmap(report.images["contact_sheet"])
        elif folder is not None and (folder / "contact_sheet.png").is_file():
            pix = QPixmap(str(folder / "contact_sheet.png"))
            if pix.isNull():
                pix = None
        self._sheet_pixmap = pix
        self.sheet_box.setVisible(pix is not None)
        self._scale_sheet()

    @property
    def contact_sheet(self) -> QPixmap | None:
        """The contact sheet shown (full size), or None."""
        return self._sheet_pixmap

    def _scale_sheet(self) -> None:
        pix = self._sheet_pixmap
        if pix is None:
            self.sheet_label.clear()
            return
        width = max(200, min(pix.width(), self.scroll.viewport().width() - 40))
        scaled = pix.scaledToWidth(width, Qt.TransformationMode.SmoothTransformation)
        self.sheet_label.setPixmap(scaled)
        self.sheet_label.setFixedHeight(scaled.height())

    def eventFilter(self, obj, ev) -> bool:
        if ev.type() == QEvent.Type.Resize and obj is self.scroll.viewport():
            self._scale_sheet()
            self._fit_table_height()
        return False
