"""The training form: every setting the core takes, Train / Cancel, and the project's model.

The form shows :class:`~hierface_core.speech_appearance.train.TrainConfig` and its
:class:`~hierface_core.speech_appearance.clusters.ClusterConfig`: each widget starts at the
value of a configuration object (hierface's defaults ``DEFAULT_TRAINING`` with the project's hierarchy, or the
settings the shown model was trained with), never at a number written here. What the form
reads is passed to those objects, whose own checks refuse an invalid value; their message
is shown under the form and Train waits until it is fixed.

Train runs :func:`app.training.model_files.train_project_job` (the generator ``hierface
train PROJECT.hfproj`` runs) on the worker pool, on the project as saved: so the project
must have a file and no unsaved changes (Ctrl+S). The model goes to ``NAME.model/`` beside
``NAME.hfproj``, swapped in whole at the end; Cancel or a failure leaves the previous folder
and the model shown as they were. Opening a project loads the model its file names (or the
``NAME.model`` beside it when it names none), in a worker, after the project is shown.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from PySide6.QtCore import QRegularExpression, Qt, Signal
from PySide6.QtGui import QRegularExpressionValidator
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDoubleSpinBox,
    QFormLayout,
    QGridLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QProgressBar,
    QPushButton,
    QScrollArea,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)

from hierface_core.errors import HierfaceError, ModelFileError
from hierface_core.files.hierarchy import (
    DEFAULT_HIERARCHY,
    HIERARCHIES,
    HIERARCHY_DESCRIPTIONS,
    hierarchy_name,
    tree_text,
)
from hierface_core.files.model_file import is_model_folder
from hierface_core.files.project import model_path_for, project_model_path, record_model
from hierface_core.progress import Progress
from hierface_core.settings import STAGES, Setting, value_at, with_values
from hierface_core.speech_appearance.config import DEFAULT_TRAINING, PAPER, TRAIN_SETTINGS, TrainConfig

from ..session import Session
from ..workers import Worker, WorkerPool
from .hierarchy_editor import HierarchyEditor, NodeRow
from .model_files import TrainOptions, TrainResult, load_model_job, train_project_job

#: What the user reads for each of the core's stage names.
STAGE_NAMES = {"read": "reading video", "align": "shape", "textures": "texture", "appearance": "appearance model",
               "speech": "speech", "saving": "saving the model", "loading the model": "loading the model"}
#: Share of a training's time each stage takes when no earlier training of the project tells (between the
#: sample speaker's and the shared clip's); the clusters' share is split evenly between the nodes. Only the
#: time estimate uses these.
STAGE_WEIGHTS = {"read": 0.06, "align": 0.04, "textures": 0.45, "appearance": 0.2, "speech": 0.01,
                 "clusters": 0.22, "saving": 0.02}

#: The widgets' own bounds, wider than any setting's range: the configuration objects do the checking.
_WIDE = 2**31 - 1
#: The Preset box's entry for a tree that is none of the presets.
CUSTOM = "custom"
#: The train panel's narrowest width: its form scrolls, so this only keeps a label and its box side by side
#: (the window must fit a 1280x720 screen beside the views).
TRAIN_PANEL_MIN_WIDTH = 340


def stage_text(p: Progress) -> str:
    """The stage as the user reads it: ``"reading video"``, ``"clusters (face) k=10 start 2: ..."``."""
    name = STAGE_NAMES.get(p.stage, p.stage)
    return f"{name}: {p.message}" if p.message else name


def stage_weights(model) -> dict[str, float]:
    """:data:`STAGE_WEIGHTS`, with the stage times of ``model``'s own training where it records them.

    A model records how long each stage took (``info["timings_s"]``); the next training of the
    same project takes about as long in each, so its estimate is better than the defaults.
    """
    weights = dict(STAGE_WEIGHTS)
    timings = model.info.get("timings_s") if model is not None else None
    if isinstance(timings, dict) and all(isinstance(timings.get(k), (int, float)) for k in weights if k != "saving"):
        total = sum(float(timings[k]) for k in weights if k != "saving")
        if total > 0:
            scale = 1 - STAGE_WEIGHTS["saving"]
            weights.update({k: scale * float(timings[k]) / total for k in weights if k != "saving"})
    return weights


def overall_fraction(p: Progress, nodes: list[str], weights: dict[str, float] = STAGE_WEIGHTS) -> float:
    """How much of a whole training is done at report ``p``, in [0, 1].

    Parameters
    ----------
    p : Progress
    nodes : list of str
        The hierarchy's node names, in training order (the clusters stage runs once per node,
        as ``"clusters (NAME)"``).
    weights : dict
        Share of the time of each stage (:data:`STAGE_WEIGHTS`, :func:`stage_weights`).
    """
    order = ["read", "align", "textures", "appearance", "speech"]
    shares = [weights[s] for s in order]
    names = list(order)
    for n in nodes:
        names.append(f"clusters ({n})")
        shares.append(weights["clusters"] / max(1, len(nodes)))
    names.append("saving")
    shares.append(weights["saving"])
    if p.stage not in names or sum(shares) <= 0:
        return 0.0
    i = names.index(p.stage)
    done = sum(shares[:i]) + shares[i] * min(max(p.fraction, 0.0), 1.0)
    return min(1.0, done / sum(shares))


def time_text(elapsed: float, fraction: float) -> str:
    """``"0:07 elapsed, about 0:12 left"`` (the remaining time once a little of the work is done)."""
    def clock(s: float) -> str:
        s = int(round(s))
        return f"{s // 60}:{s % 60:02d}"
    text = f"{clock(elapsed)} elapsed"
    if 0.02 < fraction < 1 and elapsed > 1.0:
        text += f", about {clock(elapsed * (1 - fraction) / fraction)} left"
    return text


# --------------------------------------------------------------------------- the hierarchy


# --------------------------------------------------------------------------- the settings

def _tooltip(setting: Setting) -> str:
    return f"{setting.help} (hierface train {setting.flag})"


class TrainForm(QWidget):
    """Every training setting (a :class:`TrainConfig`), its hierarchy included.

    The hierarchy's Preset box shows which of :data:`~hierface_core.files.hierarchy.HIERARCHIES`
    the tree is (or "custom"); choosing a preset replaces the tree, and "custom" then brings back the
    edited tree it replaced (the form has no undo).

    Signals
    -------
    changed()
        Some value changed.
    """

    changed = Signal()

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self._base = DEFAULT_TRAINING
        self.fields: dict[str, QWidget] = {}
        v = QVBoxLayout(self)
        v.setContentsMargins(0, 0, 0, 0)
        box = QGroupBox("Hierarchy")
        bv = QVBoxLayout(box)
        self.hierarchy_editor = HierarchyEditor()
        self.hierarchy_editor.changed.connect(self.changed)
        bv.addWidget(self.hierarchy_editor)
        row = QHBoxLayout()
        self._custom: list[NodeRow] | None = None   # the edited tree a preset replaced (Preset: custom)
        self.preset_box = QComboBox()
        self.preset_box.setToolTip("replace the tree with a named one (hierface train --hierarchy NAME); custom: "
                                   "the tree as edited")
        for name, preset in HIERARCHIES.items():
            self.preset_box.addItem(name)
            self.preset_box.setItemData(self.preset_box.count() - 1,
                                        f"{HIERARCHY_DESCRIPTIONS[name]}: {tree_text(preset)}",
                                        Qt.ItemDataRole.ToolTipRole)
        self.preset_box.addItem(CUSTOM)
        self.preset_box.setItemData(self.preset_box.count() - 1, "the tree as edited: after a preset replaced "
                                    "it, choose this to have it back", Qt.ItemDataRole.ToolTipRole)
        self.preset_box.currentIndexChanged.connect(self._preset_chosen)
        self.hierarchy_editor.changed.connect(self._show_preset)
        row.addWidget(QLabel("Preset"))
        row.addWidget(self.preset_box)
        self.add_node_button = QPushButton("Add node")
        self.add_node_button.clicked.connect(self.hierarchy_editor.add_node)
        self.remove_node_button = QPushButton("Remove node")
        self.remove_node_button.clicked.connect(self._remove_current)
        row.addWidget(self.add_node_button)
        row.addWidget(self.remove_node_button)
        row.addStretch(1)
        bv.addLayout(row)
        v.addWidget(box)
        sections: dict[str, QFormLayout] = {}
        for stage in STAGES:               # the registry's settings, stage by stage (hierface_core.settings)
            for path, setting in TRAIN_SETTINGS.items():
                if setting.stage != stage:
                    continue
                if stage not in sections:
                    group = QGroupBox(stage)
                    sections[stage] = QFormLayout(group)
                    v.addWidget(group)
                w = self._make_widget(setting)
                w.setToolTip(_tooltip(setting))
                self.fields[path] = w
                sections[stage].addRow(setting.label, w)
        self.confirmed_only = QCheckBox("Confirmed frames only")
        self.confirmed_only.setToolTip("train on the frames you confirmed, not those the ASM labelled "
                                       "(hierface train --confirmed-only)")
        self.partial = QCheckBox("Allow an unfinished annotation")
        self.partial.setToolTip("train even if fewer than half of the frames have landmarks (--partial)")
        for cb in (self.confirmed_only, self.partial):
            cb.toggled.connect(self.changed)
            sections["Training"].addRow(cb)
        v.addStretch(1)
        self.set_config(self._base)

    def _make_widget(self, setting: Setting) -> QWidget:
        """The widget of one setting, over its range: a box of its choices, a check box, a spin box, or (a whole
        number beyond a QSpinBox's range: the seed) a line of digits."""
        if setting.kind == "choice":
            w = QComboBox()
            w.addItems(list(setting.choices))
            w.currentTextChanged.connect(self.changed)
        elif setting.kind == "flag":
            w = QCheckBox()
            w.toggled.connect(self.changed)
        elif setting.kind == "whole" and setting.high is not None and setting.high <= _WIDE:
            w = QSpinBox()
            w.setRange(int(setting.low), int(setting.high))
            if setting.unit:
                w.setSuffix(f" {setting.unit}")
            w.valueChanged.connect(self.changed)
        elif setting.kind in ("fraction", "number"):
            w = QDoubleSpinBox()
            w.setDecimals(4)
            low = 0.0 if setting.kind == "fraction" else setting.low
            high = 1.0 if setting.kind == "fraction" else (setting.high if setting.high is not None else 1e6)
            w.setRange(low, high)
            w.setSingleStep(0.01 if setting.kind == "fraction" else 0.5)
            w.valueChanged.connect(self.changed)
        else:
            w = QLineEdit()
            w.setValidator(QRegularExpressionValidator(QRegularExpression(r"\d{0,10}")))
            w.textChanged.connect(self.changed)
        return w

    def _shown_preset(self) -> str | None:
        """The name of the preset the tree shown is, or None (edited, or not yet valid)."""
        try:
            return hierarchy_name(self.hierarchy_editor.hierarchy())
        except HierfaceError:
            return None

    def _show_preset(self) -> None:
        """The Preset box follows the tree: its preset, or custom (selectable when there is a custom tree)."""
        name = self._shown_preset()
        box = self.preset_box
        box.blockSignals(True)
        box.setCurrentText(name or CUSTOM)
        box.model().item(box.findText(CUSTOM)).setEnabled(name is None or self._custom is not None)
        box.blockSignals(False)

    def _preset_chosen(self, index: int) -> None:
        """Show the preset chosen (the edited tree it replaces is kept as custom), or custom's tree back."""
        name = self.preset_box.itemText(index)
        if name == CUSTOM:
            if self._custom is not None:
                rows, self._custom = self._custom, None
                self.hierarchy_editor.set_rows(rows)     # emits changed
            return
        if self._shown_preset() is None:
            self._custom = self.hierarchy_editor.rows()
        self.hierarchy_editor.set_hierarchy(HIERARCHIES[name])

    def _remove_current(self) -> None:
        item = self.hierarchy_editor.currentItem()
        while item is not None and item.parent() is not None:
            item = item.parent()
        if item is not None:
            self.hierarchy_editor.remove_node(item)

    # ---- values
    def set_config(self, config: TrainConfig, options: TrainOptions = TrainOptions()) -> None:
        """Show ``config`` (its mfcc and fps, which the form does not show, are kept as they are)."""
        self._base = config
        self._custom = None
        for path, w in self.fields.items():
            value = value_at(config, path)
            w.blockSignals(True)
            if isinstance(w, QCheckBox):
                w.setChecked(bool(value))
            elif isinstance(w, QComboBox):
                w.setCurrentText(str(value))
            elif isinstance(w, QLineEdit):
                w.setText(str(value))
            else:
                w.setValue(int(value) if isinstance(w, QSpinBox) else float(value))
            w.blockSignals(False)
        for cb, value in ((self.confirmed_only, options.confirmed_only), (self.partial, options.partial)):
            cb.blockSignals(True)
            cb.setChecked(value)
            cb.blockSignals(False)
        self.hierarchy_editor.set_hierarchy(config.hierarchy)    # emits changed

    def _value(self, w: QWidget):
        if isinstance(w, QCheckBox):
            return w.isChecked()
        if isinstance(w, QComboBox):
            return w.currentText()
        if isinstance(w, QLineEdit):
            text = w.text()
            return int(text) if text.isdigit() else text
        return w.value()

    def config(self) -> TrainConfig:
        """The settings shown, as the core's configuration objects (which check every value).

        Raises
        ------
        HierfaceError
            The core's ConfigError (or the hierarchy's TrainingError) naming the bad value.
        """
        values = {path: self._value(w) for path, w in self.fields.items()}
        return with_values(self._base, {**values, "hierarchy": self.hierarchy_editor.hierarchy()})

    def options(self) -> TrainOptions:
        return TrainOptions(confirmed_only=self.confirmed_only.isChecked(), partial=self.partial.isChecked())


# --------------------------------------------------------------------------- the panel

class TrainPanel(QWidget):
    """The training form with Train, Cancel and Reset, the run's progress, and the project's model.

    Parameters
    ----------
    session : Session
        Its ``model`` is what this panel trains or loads.
    pool : WorkerPool

    Signals
    -------
    error(object)
        An exception to show the user.
    status(str)
        A status bar message.
    progress(object)
        Each :class:`~hierface_core.progress.Progress` of a running training.
    save_and_train_requested()
        The user pressed "Save and Train": the window saves the project (as Ctrl+S) and, when the save
        succeeded, calls :meth:`train`.
    """

    error = Signal(object)
    status = Signal(str)
    progress = Signal(object)
    save_and_train_requested = Signal()

    def __init__(self, session: Session, pool: WorkerPool, parent: QWidget | None = None):
        super().__init__(parent)
        self.session = session
        self.pool = pool
        self._generation = 0                      # counts projects: results for an earlier one are not shown
        self._train_worker: Worker | None = None
        self._load_worker: Worker | None = None
        self._started = 0.0
        self._nodes: list[str] = []
        self._weights = STAGE_WEIGHTS
        self.last_progress: Progress | None = None

        self.form = TrainForm()
        scroll = QScrollArea()
        scroll.setWidgetResizable(True)
        scroll.setWidget(self.form)
        self.error_label = QLabel("")
        self.error_label.setWordWrap(True)
        self.error_label.setStyleSheet("color: #d55e00;")
        self.error_label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.reset_button = QPushButton("Reset to Defaults")
        self.reset_button.setToolTip("every setting back to hierface's defaults (hierface train), the hierarchy to "
                                     "the project's")
        self.paper_button = QPushButton("Paper's Settings")
        self.paper_button.setToolTip("every setting to the paper's method exactly (hierface train --paper: the "
                                     "clusters of eqs 8-11, no c0, smoothing 5, linear warps, nothing beyond the "
                                     "paper), the hierarchy to the project's")
        self.train_button = QPushButton("Train")
        self.train_button.setDefault(True)
        self.cancel_button = QPushButton("Cancel")
        self.cancel_button.setToolTip("stop training; the model folder and the model shown stay as they were")
        self.why_label = QLabel("")
        self.why_label.setWordWrap(True)
        self.why_label.setStyleSheet("color: #fdd663;")
        self.save_train_button = QPushButton("Save and Train")
        self.save_train_button.setToolTip("save the project (Ctrl+S), then train its model from the saved file")
        self.save_train_button.clicked.connect(self.save_and_train_requested)
        self.stage_label = QLabel("")
        self.progress_bar = QProgressBar()
        self.progress_bar.setRange(0, 1000)
        self.progress_bar.setTextVisible(False)
        self.time_label = QLabel("")
        self.model_label = QLabel("")
        self.model_label.setWordWrap(True)

        v = QVBoxLayout(self)
        v.addWidget(scroll, 1)
        v.addWidget(self.error_label)
        buttons = QGridLayout()               # two rows, so that the panel stays narrow beside the views
        buttons.addWidget(self.reset_button, 0, 0)
        buttons.addWidget(self.paper_button, 0, 1)
        buttons.addWidget(self.cancel_button, 1, 0)
        buttons.addWidget(self.train_button, 1, 1)
        v.addWidget(self.why_label)
        v.addWidget(self.save_train_button)
        v.addLayout(buttons)
        v.addWidget(self.stage_label)
        v.addWidget(self.progress_bar)
        v.addWidget(self.time_label)
        v.addWidget(self.model_label)
        self.setMinimumWidth(TRAIN_PANEL_MIN_WIDTH)

        self.form.changed.connect(self._sync)
        self.reset_button.clicked.connect(self.reset_defaults)
        self.paper_button.clicked.connect(self.paper_settings)
        self.train_button.clicked.connect(self.train)
        self.cancel_button.clicked.connect(self.cancel)
        session.project_changed.connect(self._project_changed)
        session.path_changed.connect(lambda _p: self._sync())
        session.modified_changed.connect(lambda _m: self._sync())
        session.busy_changed.connect(lambda _b: self._sync())
        session.model_changed.connect(self._show_model)
        self._project_changed()

    # ------------------------------------------------------------------ state
    @property
    def running(self) -> bool:
        return self._train_worker is not None

    @property
    def loading(self) -> bool:
        """A model is being loaded."""
        return self._load_worker is not None

    @property
    def model_path(self) -> Path | None:
        """The model folder of the open project (None: it has none); the session's project records it."""
        p = self.session.project
        return None if p is None else p.model

    def default_config(self, base: TrainConfig = DEFAULT_TRAINING) -> TrainConfig:
        """``base`` (hierface's defaults, :data:`~hierface_core.speech_appearance.train.DEFAULT_TRAINING`) with the
        open project's hierarchy."""
        p = self.session.project
        hierarchy = p.hierarchy if p is not None else DEFAULT_HIERARCHY
        return dataclasses.replace(base, hierarchy=hierarchy)

    def reset_defaults(self) -> None:
        self.form.set_config(self.default_config())

    def paper_settings(self) -> None:
        """Every setting the paper's (``hierface train --paper``), the hierarchy the project's."""
        self.form.set_config(self.default_config(PAPER))

    def _why_not(self) -> str | None:
        """Why Train cannot start now, or None."""
        return self._blocked()[0]

    def _blocked(self) -> tuple[str | None, bool]:
        """Why Train cannot start now (or None), and whether a save is all it waits for."""
        s = self.session
        if s.project is None:
            return "open a project first", False
        waiting = ("the ASM is running: wait for it or cancel it (Esc)" if s.busy else
                   "training is running" if self.running else None)
        if s.path is None:
            return "save the project first (Ctrl+S): its model is saved beside it", waiting is None
        if s.modified:
            return ("save the project first (Ctrl+S): training reads the project as saved, as hierface train "
                    "does"), waiting is None
        return waiting, False

    def _sync(self) -> None:
        try:
            self.form.config()
            problem = None
        except HierfaceError as exc:
            problem = str(exc)
        self.error_label.setText(problem or "")
        self.error_label.setVisible(bool(problem))
        blocked, save_only = self._blocked()
        reason = blocked or (f"fix the settings first: {problem}" if problem else None)
        self.train_button.setEnabled(reason is None)
        self.train_button.setToolTip(reason or "train the project's model (saved beside the project file)")
        # the reason in the panel itself, not only in a disabled button's tooltip; a save is one click away
        self.why_label.setText(f"Train is off: {reason}." if reason and not self.running else "")
        self.why_label.setVisible(bool(reason) and not self.running)
        save_first = save_only and problem is None
        self.save_train_button.setVisible(save_first)
        self.save_train_button.setEnabled(save_first)
        self.cancel_button.setEnabled(self.running)
        self.form.setEnabled(not self.running)
        self.reset_button.setEnabled(not self.running)

    def _show_model(self) -> None:
        m, folder = self.session.model, self.model_path
        if m is None:
            self.model_label.setText("No model yet." if folder is None else
                                     f"No model shown ({folder.name} is not loaded).")
            return
        where = folder.name if folder is not None else "not saved"
        nodes = ", ".join(f"{n} k={info.get('k', '?') if isinstance(info, dict) else '?'}"
                          for n, info in (m.info.get("nodes") or {}).items())   # the record: any JSON
        self.model_label.setText(f"Model: {where}, {m.n_train} training frames; {nodes}")

    # ------------------------------------------------------------------ the project's model
    def _project_changed(self) -> None:
        """Another project: stop what ran for the old one, show the defaults, load the new one's model."""
        self._generation += 1
        if self._train_worker is not None:
            self._train_worker.cancel()
        if self._load_worker is not None:
            self._load_worker.cancel()
        s = self.session
        if s.project is not None and s.path is not None:
            folder = s.project.model
            try:                        # a recovered copy may predate the last training: the file knows
                folder = project_model_path(s.path)
            except (HierfaceError, OSError):
                pass
            side = model_path_for(s.path)
            if folder is None and is_model_folder(side):   # trained, never recorded
                folder = side
            s.set_model_folder(folder)
        self.form.set_config(self.default_config())
        self._clear_progress()
        self._sync()
        self._show_model()
        folder = self.model_path
        if folder is not None:
            if folder.is_dir():
                self.load_model(folder)
            else:
                self.status.emit(f"the project's model {folder} is missing; train it again (Train)")

    def load_model(self, folder: Path) -> Worker:
        """Load ``folder`` in a worker; it becomes ``session.model`` unless another project was opened meanwhile."""
        gen = self._generation
        w = Worker(lambda: load_model_job(folder), name=f"load {folder.name}")
        w.signals.finished.connect(lambda model, g=gen: self._loaded(model, g))
        w.signals.error.connect(lambda exc, g=gen: self._load_failed(exc, folder, g))
        w.signals.done.connect(lambda w=w: self._load_done(w))
        self._load_worker = w
        self.pool.start(w)
        return w

    def _load_done(self, worker: Worker) -> None:
        if self._load_worker is worker:
            self._load_worker = None

    def _loaded(self, model, gen: int) -> None:
        if gen != self._generation:
            return
        if not self.running:   # the form shows what the model was trained with: Train again retrains it alike
            try:
                self.form.set_config(TrainConfig.from_dict(model.info.get("config")))
            except (HierfaceError, TypeError, ValueError):
                pass
        self.session.set_model(model)
        self.status.emit(f"loaded the model {self.model_path.name} ({model.n_train} training frames)")

    def _load_failed(self, exc: Exception, folder: Path, gen: int) -> None:
        if gen != self._generation:
            return
        if isinstance(exc, HierfaceError):
            exc = ModelFileError(f"The project is open, without its model: {exc}")
        self.error.emit(exc)
        self._show_model()

    # ------------------------------------------------------------------ training
    def train(self) -> bool:
        """Train the open project's model in a worker (False when it cannot start; see the button's tooltip)."""
        reason = self._why_not()
        if reason is not None:
            self.status.emit(f"cannot train: {reason}")
            return False
        try:
            config = self.form.config()
        except HierfaceError as exc:
            self.error_label.setText(str(exc))
            return False
        options = self.form.options()
        path = self.session.path
        gen = self._generation
        self._nodes = [n.name for n in config.hierarchy.nodes]
        self._weights = stage_weights(self.session.model)
        w = Worker(lambda: train_project_job(path, config, options), name=f"train {path.name}")
        w.signals.progress.connect(self._progress)
        w.signals.finished.connect(lambda result, g=gen: self._trained(result, path, g))
        w.signals.error.connect(lambda exc, g=gen: self._train_failed(exc, g))
        w.signals.cancelled.connect(lambda g=gen: self._train_cancelled(g))
        w.signals.done.connect(lambda w=w: self._train_done(w))
        self._train_worker = w
        self._started = time.monotonic()
        self.last_progress = None
        self.stage_label.setText("starting")
        self.progress_bar.setValue(0)
        self.time_label.setText("")
        self.pool.start(w)
        self._sync()
        return True

    def cancel(self) -> bool:
        """Ask a running training to stop at its next step."""
        if self._train_worker is None:
            return False
        self._train_worker.cancel()
        self.stage_label.setText("cancelling…")
        self.cancel_button.setEnabled(False)
        return True

    def _progress(self, p: Progress) -> None:
        self.last_progress = p
        f = overall_fraction(p, self._nodes, self._weights)
        self.stage_label.setText(stage_text(p))
        self.progress_bar.setValue(int(round(1000 * f)))
        self.time_label.setText(time_text(time.monotonic() - self._started, f))
        self.progress.emit(p)

    def _clear_progress(self) -> None:
        if not self.running:
            self.stage_label.setText("")
            self.progress_bar.setValue(0)
            self.time_label.setText("")

    def _trained(self, result: TrainResult, project: Path, gen: int) -> None:
        elapsed = time.monotonic() - self._started
        recorded = ""
        if gen == self._generation and self.session.modified:
            # Edited while training ran: the file is left alone (rewriting it would make the recovery copy of
            # those edits look older than it); the next save names the model (Session.set_model_folder).
            recorded = f"; save the project (Ctrl+S) to record it in {project.name}"
        else:
            try:
                record_model(project, result.folder)   # the project file names its model (nothing else changes)
            except (HierfaceError, OSError) as exc:
                recorded = f"; {project.name} could not be updated to name it ({exc})"
        if gen != self._generation:
            self.status.emit(f"the model of {project.name} was saved as {result.folder}{recorded}")
            return
        self.session.set_model_folder(result.folder)
        bg = result.folder / "background.mp4"
        model = dataclasses.replace(result.model, background_video=bg if bg.is_file() else None)
        self.session.set_model(model)
        self.stage_label.setText("done")
        self.progress_bar.setValue(1000)
        self.time_label.setText(time_text(elapsed, 1.0))
        self.status.emit(f"trained on {model.n_train} frames in {elapsed:.1f} s: the model is saved as "
                         f"{result.folder.name}{recorded}")

    def _stopped(self, what: str) -> None:
        """A run that ended without a model: say so, and no time left to wait for."""
        self.stage_label.setText(f"{what}: the previous model is as it was")
        self.progress_bar.setValue(0)
        self.time_label.setText(time_text(time.monotonic() - self._started, 1.0))

    def _train_failed(self, exc: Exception, gen: int) -> None:
        if gen == self._generation:
            self._stopped("failed")
            self.error.emit(exc)

    def _train_cancelled(self, gen: int) -> None:
        if gen == self._generation:
            self._stopped("cancelled")
            self.status.emit("training cancelled; the model folder and the model shown are as they were")

    def _train_done(self, worker: Worker) -> None:
        if self._train_worker is worker:
            self._train_worker = None
        self._sync()
