"""The cluster view: a node's training appearance parameters coloured by cluster (the paper's Fig 3), and k.

The scatter shows any two of the node's appearance modes (the first two by default), one point
per training frame, coloured by its k-means cluster
(:meth:`~hierface_core.speech_appearance.clusters.ClusterModel.labels` of the training
parameters reproduces training's clustering). Clicking a point shows that frame (decoded off the
GUI thread) with its cluster and video frame number; "Show in editor" asks the main window to go
there (``jump_to_frame``).

Below, the held-out error of every start at every k tried (one line per start, from the
model's training record) with the chosen k marked, and a coloured note when the chosen k sits at
an end of the grid (the best k may lie beyond it).
"""

from __future__ import annotations

import colorsys
import os
from collections import OrderedDict
from pathlib import Path

import cv2
import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QComboBox,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSizePolicy,
    QSplitter,
    QVBoxLayout,
    QWidget,
)

from hierface_core.errors import HierfaceError
from hierface_core.files.video import read_frame
from hierface_core.progress import Progress
from hierface_core.speech_appearance.summary import grid_cap_note, grid_edge_note, k_selection

from ..numbering import index_text
from ..widgets import ImageView, dark_plot
from ..workers import Worker, WorkerPool

#: Longest side of a frame thumbnail, in pixels.
THUMB = 320
#: Thumbnails kept.
THUMB_CACHE = 48
#: Colours of the k-selection starts.
START_COLOURS = ((138, 180, 248), (242, 139, 130), (129, 201, 149), (253, 214, 99), (197, 138, 249),
                 (120, 217, 236), (255, 171, 145), (200, 200, 200))
NOTE_STYLE = ("background: #5c4400; color: #fde293; border: 1px solid #b08800; border-radius: 5px;"
              " padding: 5px 8px;")


def cluster_colours(k: int) -> list[tuple[int, int, int]]:
    """``k`` well separated colours (golden-ratio hue steps, two lightness levels alternating)."""
    out = []
    for i in range(k):
        h = (0.61803398875 * i + 0.58) % 1.0
        light = 0.62 if i % 2 == 0 else 0.5
        r, g, b = colorsys.hls_to_rgb(h, light, 0.78)
        out.append((int(255 * r), int(255 * g), int(255 * b)))
    return out


def _read_thumbnail(video: Path, frame: int):
    """Worker job: frame ``frame`` of ``video`` as an RGB thumbnail (longest side :data:`THUMB`)."""
    yield Progress("frame", 0, 1, f"reading frame {frame}")
    img = read_frame(video, frame)
    h, w = img.shape[:2]
    s = min(1.0, THUMB / max(h, w))
    if s < 1.0:
        img = cv2.resize(img, (max(1, round(w * s)), max(1, round(h * s))), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(img[..., ::-1])


class ClusterView(QWidget):
    """Fig 3 for every node, the frame behind a point, and the choice of k.

    Signals
    -------
    error(object)
    status(str)
    jump_to_frame(int)
        Show this video frame in the editor.

    Attributes
    ----------
    labels : ndarray, shape (n_train,) or None
        Cluster of every training frame of the current node.
    selected : int or None
        Training index of the clicked point.
    shown_frame : int or None
        Video frame whose thumbnail is on screen.
    """

    error = Signal(object)
    status = Signal(str)
    jump_to_frame = Signal(int)

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.model = None
        self._edge: str | None = None           # the notes under the k curve (summary.py's words)
        self._cap: str | None = None
        self.labels: np.ndarray | None = None
        self.selected: int | None = None
        self.shown_frame: int | None = None
        self._video: Path | None = None
        self._thumbs: OrderedDict[tuple[str, int], np.ndarray] = OrderedDict()
        self._wanted: int | None = None
        self.pool = WorkerPool(1, self)       # own thread: a thumbnail never waits behind training

        top = QHBoxLayout()
        top.addWidget(QLabel("Node"))
        self.node_box = QComboBox()
        top.addWidget(self.node_box)
        top.addSpacing(12)
        top.addWidget(QLabel("Modes"))
        self.x_box, self.y_box = QComboBox(), QComboBox()
        self.x_box.setToolTip("Appearance mode on the horizontal axis")
        self.y_box.setToolTip("Appearance mode on the vertical axis")
        top.addWidget(self.x_box)
        top.addWidget(QLabel("against"))
        top.addWidget(self.y_box)
        top.addStretch(1)

        # Fig 3
        self.scatter_plot = dark_plot("")
        self.scatter_plot.setMinimumSize(320, 260)
        self.scatter = pg.ScatterPlotItem(size=6, pen=None, hoverable=True, hoverSize=9, tip=None)
        self.scatter.sigClicked.connect(self._clicked)
        self.scatter_plot.addItem(self.scatter)
        self.marker = pg.ScatterPlotItem(size=16, pen=pg.mkPen("#ffffff", width=2), brush=None, symbol="o")
        self.marker.setZValue(10)
        self.scatter_plot.addItem(self.marker)
        self.key = QLabel("")
        self.key.setWordWrap(True)
        self.key.setTextFormat(Qt.TextFormat.RichText)
        self.key.setToolTip("Each training frame is coloured by its cluster; the number is the cluster's size")

        # the frame behind a point
        self.frame_box = QGroupBox("Training frame")
        fv = QVBoxLayout(self.frame_box)
        self.thumb = ImageView()
        self.thumb.setMinimumSize(220, 180)
        self.thumb.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)
        fv.addWidget(self.thumb, 1)
        self.frame_text = QLabel("Click a point to see its training frame.")
        self.frame_text.setWordWrap(True)
        fv.addWidget(self.frame_text)
        self.editor_button = QPushButton("Show in editor")
        self.editor_button.setToolTip("Go to this frame in the editor")
        self.editor_button.setEnabled(False)
        self.editor_button.clicked.connect(self._show_in_editor)
        fv.addWidget(self.editor_button)

        # the choice of k
        self.k_plot = dark_plot("Choice of k: held-out error of c predicted from s")
        self.k_plot.setLabel("bottom", "k (clusters)", color="#bdc1c6")
        self.k_plot.setLabel("left", "held-out error", color="#bdc1c6")
        self.k_plot.setMinimumHeight(170)
        self.k_legend = self.k_plot.addLegend(offset=(-10, 10), labelTextColor="#e8eaed",
                                              brush=pg.mkBrush(32, 33, 36, 200))
        self.k_curves: list[pg.PlotDataItem] = []
        self.k_line = pg.InfiniteLine(angle=90, movable=False, pen=pg.mkPen("#fdd663", width=2,
                                                                          style=Qt.PenStyle.DashLine),
                                      label="", labelOpts={"color": "#fdd663", "position": 0.9,
                                                           "anchors": [(0, 0.5), (0, 0.5)]})
        self.k_line.setZValue(5)
        self.k_plot.addItem(self.k_line)
        self.k_line.hide()
        self.k_best = pg.ScatterPlotItem(size=16, symbol="star", pen=pg.mkPen("#202124"), brush="#fdd663")
        self.k_best.setZValue(6)
        self.k_plot.addItem(self.k_best)
        self.k_note = QLabel("")
        self.k_note.setWordWrap(True)
        self.k_note.setStyleSheet(NOTE_STYLE)
        self.k_note.hide()

        self.hint = QLabel("No trained model yet: train one, or open a project that has one.")
        self.hint.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.hint.setStyleSheet("color: #9aa0a6; font-size: 13px;")

        upper = QWidget()
        ul = QHBoxLayout(upper)
        ul.setContentsMargins(0, 0, 0, 0)
        left = QVBoxLayout()
        left.addWidget(self.scatter_plot, 1)
        left.addWidget(self.key)
        ul.addLayout(left, 3)
        ul.addWidget(self.frame_box, 1)
        lower = QWidget()
        ll = QVBoxLayout(lower)
        ll.setContentsMargins(0, 0, 0, 0)
        ll.addWidget(self.k_plot, 1)
        ll.addWidget(self.k_note)
        self.splitter = QSplitter(Qt.Orientation.Vertical)
        self.splitter.addWidget(upper)
        self.splitter.addWidget(lower)
        self.splitter.setStretchFactor(0, 3)
        self.splitter.setStretchFactor(1, 2)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(8, 8, 8, 8)
        lay.addLayout(top)
        lay.addWidget(self.splitter, 1)
        lay.addWidget(self.hint, 1)

        self.node_box.currentIndexChanged.connect(lambda _i: self._node_changed())
        self.x_box.currentIndexChanged.connect(lambda _i: self._draw_scatter())
        self.y_box.currentIndexChanged.connect(lambda _i: self._draw_scatter())
        self.set_model(None)

    # ------------------------------------------------------------------ inputs
    @property
    def node_name(self) -> str | None:
        return self.node_box.currentData()

    @property
    def node(self):
        return None if self.model is None or self.node_name is None else self.model.nodes[self.node_name]

    @property
    def video(self) -> Path | None:
        return self._video

    def follow(self, session) -> None:
        """Show ``session``'s model, with frames from the open project's video, whenever either changes."""
        def video():
            if session.project is not None:
                self.set_video_path(session.project.video)

        def model():
            video()
            self.set_model(session.model)
        session.project_changed.connect(video)
        session.model_changed.connect(model)
        model()

    def set_video_path(self, path: str | os.PathLike | None) -> None:
        """The training video the frames are read from (the project's video; None: not known)."""
        path = None if path is None else Path(path)
        if path != self._video:
            self._video = path
            self._thumbs.clear()
            if self.selected is not None:
                self._show_selected()

    def set_model(self, model) -> None:
        self.model = model
        keep = self.node_name
        self.node_box.blockSignals(True)
        self.node_box.clear()
        if model is not None:
            names = [spec.name for spec in model.hierarchy.nodes]
            for n in names:
                self.node_box.addItem(n, n)
            # the paper's Fig 3 is of the mouth node: start there when there is one
            start = keep if keep in names else model.mouth
            self.node_box.setCurrentIndex(names.index(start))
        self.node_box.blockSignals(False)
        on = model is not None
        self.splitter.setVisible(on)
        for w in (self.node_box, self.x_box, self.y_box):
            w.setEnabled(on)
        self.hint.setVisible(not on)
        self._node_changed()

    def set_node(self, name: str) -> None:
        self.node_box.setCurrentIndex(self.node_box.findData(name))

    def set_axes(self, x: int, y: int) -> None:
        self.x_box.blockSignals(True)
        self.x_box.setCurrentIndex(x)
        self.x_box.blockSignals(False)
        self.y_box.setCurrentIndex(y)
        self._draw_scatter()

    def node_info(self) -> dict:
        """The training record of the current node (``info["nodes"][NAME]``; {} when missing)."""
        info = self.model.info if self.model is not None else {}
        nodes = info.get("nodes") if isinstance(info, dict) else None
        n = nodes.get(self.node_name) if isinstance(nodes, dict) else None
        return n if isinstance(n, dict) else {}

    # ------------------------------------------------------------------ drawing
    def _node_changed(self) -> None:
        self.selected = None
        self.marker.setData([], [])
        self._clear_frame()
        node = self.node
        for box in (self.x_box, self.y_box):
            box.blockSignals(True)
            box.clear()
        if node is None:
            self.labels = None
            self.scatter.setData([], [])
            self.key.setText("")
        else:
            self.labels = node.clusters.labels(node.train_params)
            std = node.appearance.combined_pca.std
            total = node.appearance.combined_pca.total_variance or 1.0
            var = node.appearance.combined_pca.variances / total
            for i in range(node.train_params.shape[1]):
                text = f"mode {i + 1} ({100 * float(var[i]):.1f}%)"
                self.x_box.addItem(text, i)
                self.y_box.addItem(text, i)
            self.x_box.setCurrentIndex(0)
            self.y_box.setCurrentIndex(1 if len(std) > 1 else 0)
        for box in (self.x_box, self.y_box):
            box.blockSignals(False)
        self._draw_scatter()
        self._draw_k()

    def _draw_scatter(self) -> None:
        node = self.node
        if node is None or self.labels is None:
            return
        xi, yi = max(self.x_box.currentIndex(), 0), max(self.y_box.currentIndex(), 0)
        c = node.train_params
        k = node.clusters.k
        colours = cluster_colours(k)
        brushes = [pg.mkBrush(*col, 210) for col in colours]
        self.scatter.setData(x=c[:, xi], y=c[:, yi], brush=[brushes[i] for i in self.labels],
                             data=np.arange(len(c)))
        self.scatter_plot.setLabel("bottom", f"appearance parameter c{xi + 1}", color="#bdc1c6")
        self.scatter_plot.setLabel("left", f"appearance parameter c{yi + 1}", color="#bdc1c6")
        self.scatter_plot.setTitle(f"Node {self.node_name}: {len(c)} training frames in {k} clusters "
                                   f"(the paper's Fig 3)", color="#e8eaed", size="10pt")
        self.scatter_plot.enableAutoRange()
        sizes = np.bincount(self.labels, minlength=k)
        chips = " ".join(
            f"<span style='color: rgb{colours[i]}; font-size: 15px;'>&#9632;</span>"
            f"<span style='color: #bdc1c6;'>{i + 1}&nbsp;({int(sizes[i])})</span>&nbsp;"
            for i in range(k))
        self.key.setText(f"<span style='color: #9aa0a6;'>Cluster (frames):</span> {chips}")
        if self.selected is not None:
            self.marker.setData([c[self.selected, xi]], [c[self.selected, yi]])

    def _draw_k(self) -> None:
        for curve in self.k_curves:
            self.k_plot.removeItem(curve)
        self.k_curves = []
        self.k_legend.clear()
        self.k_line.hide()
        self.k_note.hide()
        if self.node is None:
            return
        info = self.node_info()
        ks, errors = k_selection(info)
        n_starts = max((len(e) for e in errors), default=0)
        for s in range(n_starts):
            x = [k for k, e in zip(ks, errors) if len(e) > s]
            y = [e[s] for e in errors if len(e) > s]
            col = START_COLOURS[s % len(START_COLOURS)]
            curve = self.k_plot.plot(x, y, pen=pg.mkPen(col, width=1.6), symbol="o", symbolSize=5,
                                     symbolBrush=col, symbolPen=None, name=f"start {s + 1}")
            self.k_curves.append(curve)
        self.k_legend.setColumnCount(max(n_starts, 1))
        chosen = info.get("k")
        self.k_best.setData([], [])
        if isinstance(chosen, int) and not isinstance(chosen, bool):
            self.k_line.setValue(chosen)
            self.k_line.show()              # (the label only updates while shown)
            self.k_line.label.setFormat(f" chosen k = {chosen}")
            if chosen in ks:
                self.k_best.setData([chosen], [min(errors[ks.index(chosen)])])
        if not ks:
            self.k_plot.setTitle("Choice of k: this model's training record has no k-selection table",
                                 color="#e8eaed", size="10pt")
        else:
            self.k_plot.setTitle(f"Choice of k for node {self.node_name}: held-out error of c predicted from s "
                                 f"({n_starts} start{'s' if n_starts != 1 else ''} per k)",
                                 color="#e8eaed", size="10pt")
        self.k_plot.enableAutoRange()
        if ks:
            lo = min(min(e) for e in errors)
            hi = max(max(e) for e in errors)
            pad = 0.08 * (hi - lo or 1.0)
            step = (ks[-1] - ks[0]) or 1
            # room for the legend above the curves and for the chosen k's label beside its line
            self.k_plot.setRange(xRange=(ks[0] - 0.04 * step, ks[-1] + 0.04 * step),
                                 yRange=(lo - pad, hi + 6 * pad), padding=0)
        config = ((self.model.info or {}).get("config") or {}).get("clusters") if self.model is not None else None
        self._edge, self._cap = grid_edge_note(info), grid_cap_note(info, config)
        notes = [n for n in (self._edge, self._cap) if n]
        if notes:
            self.k_note.setText("\n".join(f"\u26a0 {n}" for n in notes))
            self.k_note.show()

    @property
    def edge_note(self) -> str | None:
        """The grid-edge note on screen (None when not shown)."""
        return self._edge if not self.k_note.isHidden() else None

    @property
    def cap_note(self) -> str | None:
        """The note on screen on why the grid stops below the largest k asked for (None when not shown)."""
        return self._cap if not self.k_note.isHidden() else None

    # ------------------------------------------------------------------ points and frames
    def _clicked(self, _item, points, _ev) -> None:
        if len(points):
            self.select(int(points[0].data()))

    def select(self, index: int) -> None:
        """Show training frame ``index`` (as a click on its point does)."""
        node = self.node
        if node is None or not 0 <= index < len(node.train_params):
            return
        self.selected = index
        xi, yi = max(self.x_box.currentIndex(), 0), max(self.y_box.currentIndex(), 0)
        self.marker.setData([node.train_params[index, xi]], [node.train_params[index, yi]])
        self._show_selected()

    def selected_video_frame(self) -> int | None:
        if self.selected is None or self.model is None:
            return None
        return int(self.model.train_frames[self.selected])

    def _show_selected(self) -> None:
        i = self.selected
        vf = self.selected_video_frame()
        cluster = int(self.labels[i])
        size = int(np.sum(self.labels == cluster))
        k = self.node.clusters.k
        self.frame_text.setText(f"Video frame {vf}; training frame {index_text(i, len(self.labels))}\n"
                                f"Cluster {index_text(cluster, k)}, {size} frames")
        self.editor_button.setEnabled(True)
        self.frame_box.setTitle(f"Training frame: video frame {vf}")
        if self._video is None:
            self.thumb.clear()
            self.shown_frame = None
            self.frame_text.setText(self.frame_text.text() + "\n(the training video is not open: open the "
                                    "project to see the frame)")
            return
        key = (str(self._video), vf)
        if key in self._thumbs:
            self._thumbs.move_to_end(key)
            self._set_thumb(vf, self._thumbs[key])
            return
        self._wanted = vf
        video = self._video
        w = Worker(lambda: _read_thumbnail(video, vf), name=f"read frame {vf}")
        w.signals.finished.connect(lambda img, k=key: self._thumb_read(k, img))
        w.signals.error.connect(lambda exc, f=vf: self._thumb_failed(f, exc))
        self.pool.start(w)

    def _thumb_read(self, key, img: np.ndarray) -> None:
        self._thumbs[key] = img
        while len(self._thumbs) > THUMB_CACHE:
            self._thumbs.popitem(last=False)
        if key[0] == str(self._video) and key[1] == self.selected_video_frame():
            self._set_thumb(key[1], img)

    def _thumb_failed(self, frame: int, exc) -> None:
        if frame == self.selected_video_frame():
            self.thumb.clear()
            self.shown_frame = None
            msg = str(exc) if isinstance(exc, (HierfaceError, OSError)) else f"{type(exc).__name__}: {exc}"
            self.frame_text.setText(self.frame_text.text() + f"\n(cannot read the frame: {msg})")

    def _set_thumb(self, frame: int, img: np.ndarray) -> None:
        self.thumb.set_image(img)
        self.shown_frame = frame

    def _clear_frame(self) -> None:
        self.thumb.clear()
        self.shown_frame = None
        self.editor_button.setEnabled(False)
        self.frame_box.setTitle("Training frame")
        self.frame_text.setText("Click a point to see its training frame." if self.model is not None else "")

    def _show_in_editor(self) -> None:
        vf = self.selected_video_frame()
        if vf is not None:
            self.jump_to_frame.emit(vf)
