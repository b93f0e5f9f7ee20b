"""The Training tab: the training form on the left, the views of the trained model on the right.

The form (:mod:`app.training.train_panel`) trains the open project's model in a worker; the views
(modes, clusters, speech, summary, report) follow :attr:`app.session.Session.model` through its
``model_changed`` signal. The report view (:mod:`app.training.report_view`) cross-validates with
the form's current settings.
"""

from __future__ import annotations

from importlib import import_module

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import QHBoxLayout, QSplitter, QTabWidget, QWidget

from ..session import Session
from ..workers import WorkerPool

#: The form's width when the tab opens (px): its widest rows whole; the splitter can narrow it to the panel's
#: minimum (the form then scrolls).
TRAIN_PANEL_WIDTH = 440

#: The views of the trained model, in tab order: (attribute, tab title, module, class). A view is built when it
#: is first shown or asked for: a window that never opens them (most windows of a session's life: the Editor,
#: Playback) does not pay for their dozen plots.
VIEWS = (("mode_view", "Modes", ".mode_view", "ModeView"),
         ("cluster_view", "Clusters", ".cluster_view", "ClusterView"),
         ("speech_view", "Speech", ".speech_view", "SpeechView"),
         ("summary_view", "Summary", ".summary_view", "SummaryView"),
         ("report_view", "Report", ".report_view", "ReportView"))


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
        # -- the views (mode_view.py, cluster_view.py, speech_view.py, summary_view.py, report_view.py): each is
        # built the first time it is shown or asked for, and from then on follows the session
        self._built: dict[str, QWidget] = {}
        for _, title, _, _ in VIEWS:
            self.views.addTab(QWidget(), title)
        self.views.currentChanged.connect(lambda i: self.view(VIEWS[i][0]) if 0 <= i < len(VIEWS) else None)
        self.splitter.addWidget(self.views)
        self.splitter.setStretchFactor(0, 0)          # a wider window widens the views, not the form
        self.splitter.setStretchFactor(1, 1)
        self._sized = False              # the form is given its width when the tab is first shown
        lay = QHBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.addWidget(self.splitter)

    def view(self, name: str) -> QWidget:
        """The view ``name`` of :data:`VIEWS` (``"mode_view"``, ...), built now if it was not yet."""
        built = self._built.get(name)
        if built is not None:
            return built
        i = [v[0] for v in VIEWS].index(name)
        _, title, module, cls = VIEWS[i]
        factory = getattr(import_module(module, __package__), cls)
        view = factory(config=self.train_panel.form.config) if name == "report_view" else factory()
        self._built[name] = view
        view.error.connect(self.error)
        view.status.connect(self.status)
        if name == "cluster_view":
            view.jump_to_frame.connect(self.jump_to_frame)
        view.follow(self.session)
        # the built view takes its placeholder's tab, the current tab staying current
        current = self.views.currentIndex()
        placeholder = self.views.widget(i)
        self.views.blockSignals(True)
        self.views.removeTab(i)
        self.views.insertTab(i, view, title)
        self.views.setCurrentIndex(current)
        self.views.blockSignals(False)
        placeholder.deleteLater()
        return view

    mode_view = property(lambda self: self.view("mode_view"), doc="The Modes view (built when first asked for).")
    cluster_view = property(lambda self: self.view("cluster_view"), doc="The Clusters view.")
    speech_view = property(lambda self: self.view("speech_view"), doc="The Speech view.")
    summary_view = property(lambda self: self.view("summary_view"), doc="The Summary view.")
    report_view = property(lambda self: self.view("report_view"), doc="The Report view.")

    def showEvent(self, event) -> None:  # noqa: N802 (Qt's name)
        self.view(VIEWS[self.views.currentIndex()][0])    # the view on top when the tab first opens
        if not self._sized:
            # the form at its width and the views the rest, once the splitter has the window's width (sizes set
            # before are shared out in proportion)
            self._sized = True
            width = self.splitter.width()
            self.splitter.setSizes([TRAIN_PANEL_WIDTH, max(1, width - TRAIN_PANEL_WIDTH)])
        super().showEvent(event)

    def shutdown(self, timeout_ms: int = 10000) -> bool:
        """Stop the report view's evaluation, if one runs, and wait for it (the window is closing)."""
        report = self._built.get("report_view")
        return report.shutdown(timeout_ms) if report is not None else True
