"""The mode viewer: a node's shape, texture or combined appearance model as sliders over its first modes.

Each slider spans -3..+3 standard deviations of one mode's training parameters, the +-2 s.d.
range (the paper's stable bound) painted as a band with a mark at each end, the share of
the model's variance the mode explains beside it. The instance
(:class:`~hierface_core.appearance.instance.NodeInstance`, 512x512) follows the slider while it
moves: it is drawn on ``valueChanged`` (not on release) into a pyqtgraph ImageItem with fixed
levels, so no level search runs per update.

"+2 / -2 side by side" shows one mode as the paper's Fig 4 does (+2 s.d. on the left, -2 s.d. on
the right, every other parameter at the mean) and exports the pair as a PNG.

Keys (listed by the help overlay, :data:`app.actions.TRAINING_KEYS`): the arrow keys move the
focused slider (PgUp / PgDn by 1 s.d., Home / End to the ends), R resets every slider. The R
shortcut is local to this view, so it never competes with the editor's R (fit the ASM).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QPointF, QRectF, Qt, Signal
from PySide6.QtGui import QColor, QKeySequence, QPainter, QPen, QShortcut
from PySide6.QtWidgets import (
    QComboBox,
    QFileDialog,
    QGridLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSizePolicy,
    QSlider,
    QStyle,
    QStyleOptionSlider,
    QVBoxLayout,
    QWidget,
)

from hierface_core.appearance.instance import KINDS, NodeInstance, modes, side_by_side
from hierface_core.errors import HierfaceError
from hierface_core.evaluation.plots import encode_png
from hierface_core.files.outputs import check_outputs
from hierface_core.files.store import atomic_write_bytes

from ..widgets import ImageView

#: Most sliders shown (the first modes explain most of the variance).
MAX_SLIDERS = 8
#: Side of the rendered instance in pixels.
SIZE = 512
#: Gap between the two panels of the exported pair (pixels of white).
PAIR_GAP = 8
#: Standard deviations of the two panels, left then right (the paper's Fig 4: + left, - right).
PAIR_SDS = (2.0, -2.0)
#: Image units above the pair kept for the panels' labels.
PAIR_LABEL_ROOM = 90
KIND_TITLES = {"shape": "Shape", "texture": "Texture", "appearance": "Appearance (combined)"}
BAND = QColor(138, 180, 248, 46)
MARK = QColor(138, 180, 248)


class ModeSlider(QSlider):
    """A horizontal slider over -3..+3 s.d. (0.01 s.d. steps) with the +-2 s.d. range painted on it."""

    UNITS = 100          # slider steps per standard deviation
    LIMIT = 3            # s.d. at each end
    MARKED = 2           # s.d. of the marks

    def __init__(self, mode: int, parent=None):
        super().__init__(Qt.Orientation.Horizontal, parent)
        self.mode = mode
        self.setRange(-self.LIMIT * self.UNITS, self.LIMIT * self.UNITS)
        self.setSingleStep(self.UNITS // 10)
        self.setPageStep(self.UNITS)
        self.setTickPosition(QSlider.TickPosition.TicksBelow)
        self.setTickInterval(self.UNITS)
        self.setTracking(True)
        self.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        self.setMinimumWidth(160)
        self.setToolTip("Drag, or focus it and use the arrow keys (PgUp / PgDn: 1 s.d.); R resets all.\n"
                        "The band marks -2..+2 s.d., the range the paper's syntheses stay within.")

    @property
    def sd(self) -> float:
        """The slider's position in standard deviations."""
        return self.value() / self.UNITS

    def set_sd(self, sd: float) -> None:
        self.setValue(int(round(sd * self.UNITS)))

    def value_x(self, value: float) -> float:
        """Widget x of the handle's centre at slider ``value``."""
        opt = QStyleOptionSlider()
        self.initStyleOption(opt)
        style = self.style()
        groove = style.subControlRect(QStyle.ComplexControl.CC_Slider, opt, QStyle.SubControl.SC_SliderGroove, self)
        handle = style.subControlRect(QStyle.ComplexControl.CC_Slider, opt, QStyle.SubControl.SC_SliderHandle, self)
        span = groove.width() - handle.width()
        frac = (value - self.minimum()) / max(self.maximum() - self.minimum(), 1)
        return groove.x() + handle.width() / 2 + frac * span

    def paintEvent(self, ev) -> None:
        lo, hi = self.value_x(-self.MARKED * self.UNITS), self.value_x(self.MARKED * self.UNITS)
        p = QPainter(self)
        p.fillRect(QRectF(lo, 1, hi - lo, self.height() - 2), BAND)
        p.end()
        super().paintEvent(ev)
        p = QPainter(self)
        p.setRenderHint(QPainter.RenderHint.Antialiasing, True)
        p.setPen(QPen(MARK, 2))
        for x in (lo, hi):
            p.drawLine(QPointF(x, 1), QPointF(x, self.height() - 1))
        p.end()


class ModeView(QWidget):
    """Sliders over a node's first modes and the instance they make.

    Signals
    -------
    error(object)
        An exception to show the user.
    status(str)
        A status bar message.

    Attributes
    ----------
    sliders : list of ModeSlider
    shown : ndarray, shape (512, 512) uint8, or None
        The instance on screen.
    """

    error = Signal(object)
    status = Signal(str)

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.model = None
        self._instances: dict[str, NodeInstance] = {}
        self._modes = None
        self.sliders: list[ModeSlider] = []
        self._value_labels: list[QLabel] = []
        self._rows: list[list[QWidget]] = []
        self.shown: np.ndarray | None = None
        self.pair: tuple[np.ndarray, np.ndarray] | None = None

        top = QHBoxLayout()
        top.addWidget(QLabel("Node"))
        self.node_box = QComboBox()
        self.node_box.setToolTip("The hierarchy node whose models are shown")
        top.addWidget(self.node_box)
        top.addSpacing(12)
        top.addWidget(QLabel("Model"))
        self.kind_box = QComboBox()
        for kind in KINDS:
            self.kind_box.addItem(KIND_TITLES[kind], kind)
        self.kind_box.setCurrentIndex(KINDS.index("appearance"))
        self.kind_box.setToolTip("Shape: the landmarks' PCA (drawn with the mean texture); texture: the "
                                 "shape-free luminance PCA (on the mean shape); appearance: the combined "
                                 "model, shape and texture together (eqs 1-2)")
        top.addWidget(self.kind_box)
        top.addStretch(1)

        self.canvas = ImageView()
        self.canvas.setMinimumSize(320, 320)
        self.canvas.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)
        self.hint = QLabel("No trained model yet: train one, or open a project that has one.")
        self.hint.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.hint.setWordWrap(True)
        self.hint.setStyleSheet("color: #9aa0a6; font-size: 13px;")

        self.modes_box = QGroupBox("Modes")
        mv = QVBoxLayout(self.modes_box)
        self.modes_note = QLabel("")
        self.modes_note.setWordWrap(True)
        self.modes_note.setStyleSheet("color: #9aa0a6;")
        mv.addWidget(self.modes_note)
        self.grid = QGridLayout()
        self.grid.setHorizontalSpacing(8)
        self.grid.setVerticalSpacing(2)
        self.grid.setColumnStretch(1, 1)
        mv.addLayout(self.grid)
        row = QHBoxLayout()
        self.reset_button = QPushButton("Reset (R)")
        self.reset_button.setToolTip("Every slider back to the mean (R)")
        self.reset_button.clicked.connect(self.reset)
        self.reset_button.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        row.addWidget(self.reset_button)
        row.addStretch(1)
        mv.addLayout(row)

        self.pair_box = QGroupBox("One mode at +2 and -2 s.d. (the paper's Fig 4)")
        pv = QVBoxLayout(self.pair_box)
        prow = QHBoxLayout()
        prow.addWidget(QLabel("Mode"))
        self.pair_mode = QComboBox()
        self.pair_mode.setToolTip("The mode shown side by side (the last slider moved)")
        prow.addWidget(self.pair_mode, 1)
        self.pair_button = QPushButton("+2 / -2 side by side")
        self.pair_button.setToolTip("Show the mode at +2 s.d. (left) and -2 s.d. (right), every other "
                                    "parameter at the mean")
        self.pair_button.clicked.connect(self.show_pair)
        prow.addWidget(self.pair_button)
        self.export_button = QPushButton("Export PNG…")
        self.export_button.setToolTip("Save the pair as a PNG image (two 512x512 panels)")
        self.export_button.clicked.connect(self._menu_export)
        prow.addWidget(self.export_button)
        pv.addLayout(prow)
        self.pair_view = ImageView()
        self.pair_view.setMinimumHeight(150)
        self.pair_view.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)
        self._pair_labels = []
        for k, sd in enumerate(PAIR_SDS):
            t = pg.TextItem(f"{sd:+g} s.d.".replace("-", "\u2212"), color=(232, 234, 237), anchor=(0.5, 1.0))
            t.setPos(k * (SIZE + PAIR_GAP) + SIZE / 2, -4)
            t.hide()
            self.pair_view.view.addItem(t, ignoreBounds=True)
            self._pair_labels.append(t)
        pv.addWidget(self.pair_view, 1)

        right = QVBoxLayout()
        right.addLayout(top)
        right.addWidget(self.modes_box)
        right.addWidget(self.pair_box, 1)
        left = QVBoxLayout()
        left.addWidget(self.canvas, 1)
        left.addWidget(self.hint, 1)
        lay = QHBoxLayout(self)
        lay.setContentsMargins(8, 8, 8, 8)
        lay.addLayout(left, 3)
        lay.addLayout(right, 2)

        self.reset_shortcut = QShortcut(QKeySequence("R"), self)
        self.reset_shortcut.setContext(Qt.ShortcutContext.WidgetWithChildrenShortcut)
        self.reset_shortcut.activated.connect(self.reset)
        self.node_box.currentIndexChanged.connect(lambda _i: self._rebuild())
        self.kind_box.currentIndexChanged.connect(lambda _i: self._rebuild())
        self.pair_mode.currentIndexChanged.connect(lambda _i: self._pair_mode_changed())
        self.set_model(None)

    # ------------------------------------------------------------------ model
    @property
    def node_name(self) -> str | None:
        return self.node_box.currentData()

    @property
    def kind(self) -> str:
        return self.kind_box.currentData()

    def follow(self, session) -> None:
        """Show ``session``'s model whenever it changes."""
        session.model_changed.connect(lambda: self.set_model(session.model))
        self.set_model(session.model)

    def set_model(self, model) -> None:
        """Show another model (a HierfaceModel, or None)."""
        self.model = model
        self._instances.clear()
        self.pair = None
        keep = self.node_name
        self.node_box.blockSignals(True)
        self.node_box.clear()
        if model is not None:
            for spec in model.hierarchy.nodes:
                self.node_box.addItem(spec.name, spec.name)
            names = [spec.name for spec in model.hierarchy.nodes]
            self.node_box.setCurrentIndex(names.index(keep) if keep in names else 0)
        self.node_box.blockSignals(False)
        on = model is not None
        for w in (self.node_box, self.kind_box, self.modes_box, self.pair_box):
            w.setEnabled(on)
        self.canvas.setVisible(on)
        self.hint.setVisible(not on)
        self._rebuild()

    def set_node(self, name: str) -> None:
        self.node_box.setCurrentIndex(self.node_box.findData(name))

    def set_kind(self, kind: str) -> None:
        self.kind_box.setCurrentIndex(self.kind_box.findData(kind))

    def instance(self) -> NodeInstance | None:
        """The current node's instance drawer (made on first use)."""
        name = self.node_name
        if self.model is None or name is None:
            return None
        if name not in self._instances:
            self._instances[name] = NodeInstance(self.model.nodes[name], SIZE)
        return self._instances[name]

    def _rebuild(self) -> None:
        """New sliders for the current node and kind, all at the mean."""
        for widgets in self._rows:
            for w in widgets:
                # out of the window at once (deleteLater waits for the event loop; until then an old
                # row would still be drawn under the new one)
                self.grid.removeWidget(w)
                w.hide()
                w.setParent(None)
                w.deleteLater()
        self._rows, self.sliders, self._value_labels = [], [], []
        self.pair = None
        self.pair_view.clear()
        for t in self._pair_labels:
            t.hide()
        self.pair_mode.blockSignals(True)
        self.pair_mode.clear()
        inst = self.instance()
        if inst is None:
            self._modes = None
            self.shown = None
            self.canvas.clear()
            self.modes_note.setText("")
            self.pair_mode.blockSignals(False)
            return
        m = modes(inst.node, self.kind)
        self._modes = m
        n = min(MAX_SLIDERS, m.n_modes)
        self.modes_box.setTitle(f"{KIND_TITLES[self.kind]} modes of node {self.node_name}")
        shown = f"the first {n}" if n < m.n_modes else ("its only mode" if n == 1 else f"all {n}")
        self.modes_note.setText(f"{m.n_modes} mode{'s' if m.n_modes != 1 else ''} in the model, {shown} shown "
                                f"({100 * float(m.explained[:n].sum()):.1f}% of its variance). "
                                "Range ±3 s.d.; the band marks ±2 s.d.")
        head = [QLabel("mode"), QLabel(""), QLabel("value"), QLabel("variance")]
        for c, w in enumerate(head):
            w.setStyleSheet("color: #9aa0a6; font-size: 11px;")
            align = Qt.AlignmentFlag.AlignLeft if c == 1 else Qt.AlignmentFlag.AlignRight
            self.grid.addWidget(w, 0, c, alignment=align)
        self._rows.append(head)
        for i in range(n):
            name = QLabel(f"{i + 1}")
            slider = ModeSlider(i)
            slider.setAccessibleName(f"{self.kind} mode {i + 1}")
            value = QLabel("")
            # a fixed size: a label that may change size re-lays out (and repaints) the whole window
            # at every step of the slider
            fm = value.fontMetrics()
            value.setFixedSize(max(fm.horizontalAdvance(t) for t in ("+3.00 s.d.", "-3.00 s.d.")) + 6,
                               fm.height() + 4)
            value.setAlignment(Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter)
            explained = QLabel(f"{100 * float(m.explained[i]):.1f}%")
            explained.setAlignment(Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter)
            explained.setToolTip(f"Mode {i + 1} explains {100 * float(m.explained[i]):.2f}% of the "
                                 f"{self.kind} model's variance (1 s.d. = {float(m.std[i]):.4g})")
            for c, w in enumerate((name, slider, value, explained)):
                self.grid.addWidget(w, i + 1, c)
            slider.valueChanged.connect(lambda _v, k=i: self._slider_moved(k))
            self.sliders.append(slider)
            self._value_labels.append(value)
            self._rows.append([name, slider, value, explained])
            self.pair_mode.addItem(f"{i + 1}  ({100 * float(m.explained[i]):.1f}%)", i)
        self.pair_mode.blockSignals(False)
        self._update_labels()
        self._draw()

    # ------------------------------------------------------------------ sliders
    def params(self) -> np.ndarray | None:
        """The current parameter vector of the current kind (the sliders' modes set, the rest 0)."""
        if self._modes is None:
            return None
        p = np.zeros(self._modes.n_modes)
        for i, s in enumerate(self.sliders):
            p[i] = s.sd * self._modes.std[i]
        return p

    def _slider_moved(self, i: int) -> None:
        self._update_labels(i)
        if self.pair_mode.currentIndex() != i:
            self.pair_mode.setCurrentIndex(i)
        self._draw()

    def _update_labels(self, i: int | None = None) -> None:
        for k, (s, lab) in enumerate(zip(self.sliders, self._value_labels)):
            if i is None or k == i:
                lab.setText(f"{s.sd:+.2f} s.d.")

    def _draw(self) -> None:
        inst = self.instance()
        if inst is None:
            return
        img = inst.render(self.kind, self.params())
        self.shown = img
        self.canvas.set_image(img)

    def reset(self) -> None:
        """Every slider back to 0 (the mean instance), drawn once."""
        for s in self.sliders:
            s.blockSignals(True)
            s.setValue(0)
            s.blockSignals(False)
        self._update_labels()
        self._draw()

    def set_sds(self, sds) -> None:
        """Put the sliders at ``sds`` standard deviations (tests and screenshots), drawn once."""
        for s, v in zip(self.sliders, sds):
            s.blockSignals(True)
            s.set_sd(float(v))
            s.blockSignals(False)
        self._update_labels()
        self._draw()

    # ------------------------------------------------------------------ Fig 4
    @property
    def pair_mode_index(self) -> int:
        i = self.pair_mode.currentData()
        return 0 if i is None else int(i)

    def _pair_mode_changed(self) -> None:
        if self.pair is not None:
            self.show_pair()

    def make_pair(self, mode: int | None = None) -> tuple[np.ndarray, np.ndarray] | None:
        """The current node and kind's mode ``mode`` (default: the chosen one) at +2 and -2 s.d."""
        inst = self.instance()
        if inst is None:
            return None
        mode = self.pair_mode_index if mode is None else int(mode)
        return inst.mode_pair(self.kind, mode, PAIR_SDS)

    def show_pair(self) -> None:
        pair = self.make_pair()
        if pair is None:
            return
        self.pair = pair
        img = side_by_side(pair, gap=PAIR_GAP)
        self.pair_view.set_image(img)
        # room above the panels for their labels
        self.pair_view.view.setRange(QRectF(0, -PAIR_LABEL_ROOM, img.shape[1], img.shape[0] + PAIR_LABEL_ROOM),
                                     padding=0.0)
        for t in self._pair_labels:
            t.show()

    def pair_image(self) -> np.ndarray | None:
        """The pair as one ``(512, 2 * 512 + gap)`` uint8 image (white gap), as exported."""
        pair = self.pair if self.pair is not None else self.make_pair()
        return None if pair is None else side_by_side(pair, gap=PAIR_GAP)

    def default_export_name(self) -> str:
        return f"{self.node_name}-{self.kind}-mode{self.pair_mode_index + 1}-pm2sd.png"

    def export_pair(self, path: str | os.PathLike) -> bool:
        """Write the chosen mode's pair to ``path`` as PNG (atomically); errors go to :attr:`error`."""
        img = self.pair_image()
        if img is None:
            return False
        path = Path(path)
        if path.suffix.lower() != ".png":
            path = path.with_name(path.name + ".png")
        try:
            check_outputs({"the export": (path, "image")}, {})   # only an image hierface wrote is replaced
            atomic_write_bytes(path, encode_png(img))
        except (HierfaceError, OSError) as exc:
            self.error.emit(exc)
            return False
        self.status.emit(f"wrote {path}")
        return True

    def _menu_export(self) -> None:
        if self.instance() is None:
            return
        if self.pair is None:
            self.show_pair()
        path, _ = QFileDialog.getSaveFileName(self, "Export the mode at +2 / -2 s.d.",
                                              str(Path.home() / self.default_export_name()),
                                              "PNG images (*.png)")
        if path:
            self.export_pair(path)
