"""The playback timeline: waveform, synthesized trajectories, chosen clusters, and the ground truth beside them.

Four plots on one time axis (seconds), each with the playhead:

- the waveform (min/max envelope);
- the mouth opening (inner lips / inter-ocular distance), synthesized (solid) and, when the sound
  comes from an annotated video, the person's own (dashed), with its r_open in the title;
- the first texture modes of the mouth node, synthesized (solid) against ground truth (dashed): the
  paper's Figs 9 and 10;
- the cluster chosen for each frame (eq 8) at the mouth node.

A press anywhere on a plot, or a drag from there or from the playhead, asks for a seek
(:attr:`Timeline.seek_requested`).
"""

from __future__ import annotations

import math

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt, Signal

#: Texture modes drawn (the paper's figures show the first few).
N_MODES = 3
MODE_COLOURS = ("#8ab4f8", "#f28b82", "#81c995")
TRUTH_COLOUR = "#fdd663"
SYNTH_COLOUR = "#8ab4f8"
ENVELOPE_BINS = 2000
#: Seconds of the live microphone the timeline shows.
LIVE_WINDOW_S = 6.0


def envelope(samples: np.ndarray, rate: int, bins: int = ENVELOPE_BINS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Min/max envelope of ``samples`` ``(n,)`` in ``bins`` bins: times ``(b,)`` s, lower ``(b,)``, upper ``(b,)``."""
    n = len(samples)
    if n == 0:
        z = np.zeros(1)
        return z, z, z
    bins = max(1, min(bins, n))
    edges = np.linspace(0, n, bins + 1).astype(np.int64)
    lo = np.minimum.reduceat(samples, edges[:-1])
    hi = np.maximum.reduceat(samples, edges[:-1])
    t = (edges[:-1] + edges[1:]) / 2 / rate
    return t, lo, hi


#: The least distance between two labels of a y axis (px): a line of the axis' text and a little air.
TICK_LABEL_GAP_PX = 22


def spaced_ticks(min_value: float, max_value: float, size: float) -> list[tuple[float, float]]:
    """A y axis' tick spacing (``pyqtgraph.AxisItem.tickSpacing``'s form) whose labels are at least
    :data:`TICK_LABEL_GAP_PX` apart however short the row: 1, 2 or 5 times a power of ten."""
    span = abs(max_value - min_value)
    if not math.isfinite(span) or span <= 0 or size <= 0:
        return [(1.0, 0.0)]
    most = max(1, int(size // TICK_LABEL_GAP_PX))
    step = span / most
    power = 10.0 ** math.floor(math.log10(step))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * power >= step - 1e-12 * span:
            return [(m * power, 0.0)]
    return [(10.0 * power, 0.0)]


class Timeline(pg.GraphicsLayoutWidget):
    """The timeline of the clip being played.

    Signals
    -------
    seek_requested(float)
        Clip time in seconds the user clicked or dragged the playhead to.
    """

    seek_requested = Signal(float)

    def __init__(self, parent=None):
        super().__init__(parent)
        self.setBackground("#1b1c1f")
        self.plots: dict[str, pg.PlotItem] = {}
        titles = (("wave", "sound"), ("opening", "opening"), ("modes", "modes"), ("cluster", "cluster"))
        for i, (key, title) in enumerate(titles):
            p = self.addPlot(row=i, col=0, enableMenu=False)
            p.setMouseEnabled(x=False, y=False)
            p.hideButtons()
            p.setLabel("left", title)
            p.getAxis("left").setWidth(62)
            p.getAxis("left").enableAutoSIPrefix(False)
            # labels no closer than a line of text apart, at any height: a short row shows 0 and 1 only
            p.getAxis("left").tickSpacing = spaced_ticks
            p.showGrid(x=True, y=False, alpha=0.15)
            if i:
                p.setXLink(self.plots["wave"])
            if i < len(titles) - 1:
                p.getAxis("bottom").setStyle(showValues=False)
            self.plots[key] = p
        self.plots["cluster"].setLabel("bottom", "time", units="s")
        self.ci.layout.setRowStretchFactor(0, 2)
        self.ci.layout.setRowStretchFactor(2, 2)
        self.playheads = []
        for p in self.plots.values():
            line = pg.InfiniteLine(0, angle=90, movable=True, pen=pg.mkPen("#e8eaed", width=1.5))
            line.sigDragged.connect(self._dragged)
            p.addItem(line)
            self.playheads.append(line)
        self._live_curves = None
        self._scrubbing = False                 # a left-button drag that began on a plot: it seeks as it moves
        self.r_open: float | None = None
        self.duration_s = 0.0

    # ------------------------------------------------------------------ content
    def clear_clip(self) -> None:
        for p in self.plots.values():
            for item in list(p.listDataItems()):
                p.removeItem(item)
            for item in [i for i in p.items if isinstance(i, pg.FillBetweenItem)]:
                p.removeItem(item)
        for p in self.plots.values():
            p.setTitle(None)
        self.r_open = None
        self.duration_s = 0.0

    def set_clip(self, clip, model, truth=None) -> None:
        """Draw ``clip`` (a :class:`~hierface_core.synthesis.clip.SynthesizedClip` of ``model``), and ``truth``
        beside it.

        ``truth`` is a :class:`~app.playback.workspace.ClipTruth` (frames, opening, mouth texture
        parameters, r_open) or None.
        """
        self.clear_clip()
        fps = clip.fps
        T = clip.n_frames
        t = (np.arange(T) + 0.5) / fps
        tw, lo, hi = envelope(clip.audio.samples, clip.audio.rate)
        wave = self.plots["wave"]
        c_lo = wave.plot(tw, lo, pen=pg.mkPen("#5f6368"))
        c_hi = wave.plot(tw, hi, pen=pg.mkPen("#5f6368"))
        wave.addItem(pg.FillBetweenItem(c_lo, c_hi, brush=pg.mkBrush(138, 180, 248, 90)))
        peak = float(max(np.abs(lo).max(), np.abs(hi).max(), 1e-3))
        wave.setYRange(-peak, peak, padding=0.05)
        op = self.plots["opening"]
        op.plot(t, clip.opening, pen=pg.mkPen(SYNTH_COLOUR, width=2))
        op.setTitle(_legend([(SYNTH_COLOUR, "synthesized")]) + " &nbsp;mouth opening / eye distance", size="8pt")
        mouth = clip.mouth
        modes = self.plots["modes"]
        params = clip.result.params[mouth]
        b = model.nodes[mouth].appearance.texture_params(params)
        n_modes = min(N_MODES, b.shape[1])
        for j in range(n_modes):
            modes.plot(t, b[:, j], pen=pg.mkPen(MODE_COLOURS[j], width=2))
        modes_title = _legend([(MODE_COLOURS[j], f"b{j + 1}") for j in range(n_modes)]) + \
            f" &nbsp;{mouth} texture modes (Figs 9, 10)"
        modes.setTitle(modes_title, size="8pt")
        if truth is not None:
            tt = (truth.frames + 0.5) / fps
            op.plot(tt, truth.opening, pen=pg.mkPen(TRUTH_COLOUR, width=1.5, style=Qt.PenStyle.DashLine))
            r = (f" &nbsp;<b>r_open {truth.r_open:.2f}</b> over {len(truth.frames)} frames"
                 + (" against another face" if truth.same_face is False else "")) if truth.r_open is not None else ""
            person = "another face (dashed)" if truth.same_face is False else "the person (dashed)"
            op.setTitle(_legend([(SYNTH_COLOUR, "synthesized"), (TRUTH_COLOUR, person)]) + r, size="8pt")
            self.r_open = truth.r_open
            if truth.texture_params is not None:
                for j in range(min(N_MODES, truth.texture_params.shape[1])):
                    modes.plot(tt, truth.texture_params[:, j],
                               pen=pg.mkPen(MODE_COLOURS[j], width=1.2, style=Qt.PenStyle.DashLine))
                modes.setTitle(modes_title + ", the person's dashed", size="8pt")
        cl = self.plots["cluster"]
        k = clip.result.clusters[mouth]
        cl.plot(np.r_[np.arange(T), T] / fps, k, stepMode="center", pen=pg.mkPen("#c58af9", width=1.5))
        cl.setTitle(f"cluster chosen at the {mouth} node (eq 8)", size="8pt")
        self.duration_s = clip.duration_s
        # a clip's plots do not change while it plays: their ranges are set once. Left on autorange, every move
        # of the playhead re-ranged the plots and repainted each curve whole (bench/bench_timeline.py: 15.0 ms of
        # CPU a frame against 4.3 at 1280x360)
        for key, p in self.plots.items():
            if key != "wave":
                p.getViewBox().autoRange(items=p.listDataItems())
            p.disableAutoRange()
        wave.setXRange(0, max(clip.duration_s, 1 / fps), padding=0.01)

    # ------------------------------------------------------------------ live
    def start_live(self, fps: float, seconds: float = LIVE_WINDOW_S) -> None:
        """Show the live microphone instead of a clip: the last ``seconds`` of level, opening and cluster, at the
        model's ``fps`` frames a second."""
        self._live_fps = float(fps)
        self.clear_clip()
        self.live_window_s = float(seconds)
        self._live_curves = {
            "wave": self.plots["wave"].plot([], [], pen=pg.mkPen("#8ab4f8", width=1.5)),
            "opening": self.plots["opening"].plot([], [], pen=pg.mkPen(SYNTH_COLOUR, width=2)),
            "cluster": self.plots["cluster"].plot([], [], pen=pg.mkPen("#c58af9", width=1.5)),
        }
        self.plots["wave"].setTitle("live: microphone level (RMS)", size="8pt")
        self.plots["opening"].setTitle(_legend([(SYNTH_COLOUR, "synthesized")]) + " &nbsp;mouth opening, live",
                                       size="8pt")
        self.plots["modes"].setTitle("(texture modes are drawn for a clip)", size="8pt")
        self.plots["cluster"].setTitle("cluster chosen at the mouth node, live", size="8pt")
        for line in self.playheads:
            line.hide()
        # fixed ranges, widened only when a value leaves them: an autorange per redraw re-lays the plots out
        for p in self.plots.values():
            p.disableAutoRange()
        self._live_top = {"wave": 0.05, "opening": 0.2, "cluster": 1.0}
        for key, top in self._live_top.items():
            self.plots[key].setYRange(0, top, padding=0.05)

    def draw_live(self, trace, levels) -> None:
        """Redraw the live plots from ``trace`` [(t, opening, cluster)] and ``levels`` [(t, rms)], oldest first."""
        curves = getattr(self, "_live_curves", None)
        if not curves or not trace:
            return
        n = int(self.live_window_s * self._live_fps * 1.2)     # frames in the window (and a little more)
        tr = np.asarray(trace[-n:], dtype=np.float64)
        end = tr[-1, 0]
        keep = tr[:, 0] >= end - self.live_window_s
        curves["opening"].setData(tr[keep, 0], tr[keep, 1], skipFiniteCheck=True)
        curves["cluster"].setData(tr[keep, 0], tr[keep, 2], skipFiniteCheck=True)
        self._widen("opening", tr[keep, 1])
        self._widen("cluster", tr[keep, 2])
        if levels:
            lv = np.asarray(levels[-4 * n:], dtype=np.float64)
            k = lv[:, 0] >= end - self.live_window_s
            curves["wave"].setData(lv[k, 0], lv[k, 1], skipFiniteCheck=True)
            self._widen("wave", lv[k, 1])
        x1 = max(end, self.live_window_s)
        self.plots["wave"].setXRange(x1 - self.live_window_s, x1, padding=0)

    def _widen(self, key: str, values: np.ndarray) -> None:
        top = float(values.max()) if len(values) else 0.0
        if top > self._live_top[key]:
            self._live_top[key] = top * 1.5
            self.plots[key].setYRange(0, self._live_top[key], padding=0.05)

    def stop_live(self) -> None:
        self._live_curves = None
        for p in self.plots.values():
            p.enableAutoRange()
        for line in self.playheads:
            line.show()

    # ------------------------------------------------------------------ playhead
    def set_position(self, t_s: float) -> None:
        for line in self.playheads:
            if not line.moving:
                line.setValue(t_s)

    def _dragged(self, line) -> None:
        self.seek_requested.emit(float(min(max(line.value(), 0.0), self.duration_s)))

    # a press anywhere on a plot seeks there, and a drag from it seeks as it goes (not only a drag that grabs
    # the playhead); live mode has no clip to seek in
    def mousePressEvent(self, ev) -> None:  # noqa: N802 (Qt's name)
        super().mousePressEvent(ev)
        self._scrubbing = ev.button() == Qt.MouseButton.LeftButton and self._seek_at(ev.position())

    def mouseMoveEvent(self, ev) -> None:  # noqa: N802
        super().mouseMoveEvent(ev)
        if self._scrubbing and ev.buttons() & Qt.MouseButton.LeftButton:
            self._seek_at(ev.position())

    def mouseReleaseEvent(self, ev) -> None:  # noqa: N802
        super().mouseReleaseEvent(ev)
        self._scrubbing = False

    def _seek_at(self, pos) -> bool:
        """Ask for a seek to the time under widget position ``pos``; False when it is on no plot."""
        if self.duration_s <= 0 or self._live_curves is not None:
            return False
        scene = self.mapToScene(pos.toPoint())
        for p in self.plots.values():
            if p.vb.sceneBoundingRect().contains(scene):
                x = p.vb.mapSceneToView(scene).x()
                self.seek_requested.emit(float(min(max(x, 0.0), self.duration_s)))
                return True
        return False


def _legend(items) -> str:
    """Rich-text legend for a plot title: ``[(colour, label), ...]``."""
    return " ".join(f"<span style='color:{c}'>━ {label}</span>" for c, label in items)
