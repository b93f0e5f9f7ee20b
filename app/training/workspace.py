"""The Training tab: the training form on the left, the views of the trained model on the right.

The form (:mod:`app.training.train_panel`) trains the open project's model in a worker; the views
(modes, clusters, speech, summary, report) follow :attr:`app.session.Session.model` through its
``model_changed`` signal. The report view (:mod:`app.training.report_view`) cross-validates with
the form's current settings.
"""

from __future__ import annotations

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import QHBoxLayout, QSplitter, QTabWidget, QWidget

from ..session import Session
from ..workers import WorkerPool

#: The form's width when the tab opens (px): its widest rows whole; the splitter can narrow it to the panel's
#: minimum (the form then scrolls).
TRAIN_PANEL_WIDTH = 440


class TrainingWorkspace(QWidget):
    """The Training tab.

    Signals
    -------
    error(object)
        An exception to show the user (the main window shows a dialog).
    status(str)
        A status bar message.
    jump_to_frame(int)
        The user asked to see a training frame in the editor (video frame index).
    """

    title = "Training"
    error = Signal(object)
    status = Signal(str)
    jump_to_frame = Signal(int)

    def __init__(self, session: Session, pool: WorkerPool, parent: QWidget | None = None):
        super().__init__(parent)
        self.session = session
        self.pool = pool
        self.splitter = QSplitter(Qt.Orientation.Horizontal)
        self.views = QTabWidget()
        self.views.setDocumentMode(True)
        # -- the training form (train_panel.py) -------------------------------------------------
        from .train_panel import TrainPanel

        self.train_panel = TrainPanel(session, pool)
        self.train_panel.error.connect(self.error)
        self.train_panel.status.connect(self.status)
        self.splitter.addWidget(self.train_panel)
        # -- the views (mode_view.py, cluster_view.py, speech_view.py, summary_view.py, report_view.py)
        from .cluster_view import ClusterView
        from .mode_view import ModeView
        from .report_view import ReportView
        from .speech_view import SpeechView
        from .summary_view import SummaryView

        self.mode_view, self.cluster_view = ModeView(), ClusterView()
        self.speech_view, self.summary_view = SpeechView(), SummaryView()
        self.report_view = ReportView(config=self.train_panel.form.config)   # the form as it is now
        for view, title in ((self.mode_view, "Modes"), (self.cluster_view, "Clusters"),
                            (self.speech_view, "Speech"), (self.summary_view, "Summary"),
                            (self.report_view, "Report")):
            self.add_view(view, title)
            view.error.connect(self.error)
            view.status.connect(self.status)
        for view in (self.mode_view, self.cluster_view, self.speech_view, self.summary_view, self.report_view):
            view.follow(session)
        self.cluster_view.jump_to_frame.connect(self.jump_to_frame)
        self.splitter.addWidget(self.views)
        self.splitter.setStretchFactor(0, 0)          # a wider window widens the views, not the form
        self.splitter.setStretchFactor(1, 1)
        self.splitter.setSizes([TRAIN_PANEL_WIDTH, 1280 - TRAIN_PANEL_WIDTH])
        lay = QHBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.addWidget(self.splitter)

    def add_view(self, widget: QWidget, title: str) -> None:
        self.views.addTab(widget, title)

    def shutdown(self, timeout_ms: int = 10000) -> bool:
        """Stop the report view's evaluation, if one runs, and wait for it (the window is closing)."""
        return self.report_view.shutdown(timeout_ms)
