"""The frame timeline: every frame's state as a coloured strip; click or drag to seek.

When there are more frames than pixels, a pixel column shows the most urgent state
among its frames: "to review" (automatic) over "confirmed" over "empty", so sparse
confirmed seeds and frames that need review never disappear.
"""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import QPoint, QRect, QRectF, QSize, Qt, Signal
from PySide6.QtGui import QColor, QFont, QImage, QPainter, QPen
from PySide6.QtWidgets import QSizePolicy, QToolTip, QWidget

STATE_COLOURS = {
    "empty": QColor(66, 69, 74),
    "confirmed": QColor(52, 168, 83),
    "automatic": QColor(242, 164, 58),
}
STATE_LABELS = {"empty": "empty", "confirmed": "confirmed", "automatic": "to review (automatic)"}
#: The narrowest mark of a frame that is not empty on the strip (px).
MIN_MARK_PX = 3
# Priority when frames share a pixel column.
_PRIORITY = {"empty": 0, "confirmed": 1, "automatic": 2}
_BY_PRIORITY = ["empty", "confirmed", "automatic"]
_TICK_STEPS = (1, 2, 5, 10, 25, 50, 100, 250, 500, 1000, 2500, 5000, 10000)


class FrameTimeline(QWidget):
    """Frame states and the current frame.

    Signals
    -------
    seek_requested(int)
        The user clicked or dragged to a frame.
    """

    seek_requested = Signal(int)

    MARGIN = 10
    TOP = 16          # room for the current frame's number
    STRIP_H = 18

    def __init__(self, parent=None):
        super().__init__(parent)
        self.setMouseTracking(True)
        self.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Fixed)
        self._codes = np.zeros(0, np.int8)
        self._current = 0
        self._hover: int | None = None
        self._strip: QImage | None = None
        self._strip_w = -1
        self._palette = np.array([[c.red(), c.green(), c.blue()] for c in
                                  (STATE_COLOURS[s] for s in _BY_PRIORITY)], np.uint8)
        self.setToolTip("")

    def sizeHint(self) -> QSize:
        return QSize(800, self.TOP + self.STRIP_H + 22)

    def minimumSizeHint(self) -> QSize:
        return QSize(200, self.TOP + self.STRIP_H + 22)

    # ------------------------------------------------------------------ data
    @property
    def n_frames(self) -> int:
        return len(self._codes)

    def set_states(self, states) -> None:
        self._codes = np.array([_PRIORITY[s] for s in states], np.int8)
        self._strip = None
        self.update()

    def update_states(self, frames, states) -> None:
        for k in frames:
            self._codes[k] = _PRIORITY[states[k]]
        self._strip = None
        self.update()

    def set_current(self, index: int) -> None:
        if index != self._current:
            self._current = int(index)
            self.update()

    def state_at(self, index: int) -> str:
        return _BY_PRIORITY[int(self._codes[index])]

    # ------------------------------------------------------------------ geometry
    def _strip_rect(self) -> QRect:
        return QRect(self.MARGIN, self.TOP, max(1, self.width() - 2 * self.MARGIN), self.STRIP_H)

    def frame_at(self, x: float) -> int:
        r = self._strip_rect()
        n = max(self.n_frames, 1)
        f = int((x - r.left()) / r.width() * n)
        return int(min(max(f, 0), n - 1))

    def x_of(self, frame: float) -> float:
        r = self._strip_rect()
        n = max(self.n_frames, 1)
        return r.left() + (frame + 0.5) / n * r.width()

    def _build_strip(self, width: int) -> QImage:
        n = self.n_frames
        if n == 0:
            cols = np.zeros(width, np.int8)
        elif n <= width:
            cols = self._codes[np.minimum((np.arange(width) * n) // width, n - 1)]
        else:
            starts = (np.arange(width) * n) // width
            cols = np.maximum.reduceat(self._codes, starts)
        if n and width / n < MIN_MARK_PX:
            # a lone frame to review (or a lone seed) is drawn MIN_MARK_PX wide, never a 1-pixel line
            from scipy.ndimage import maximum_filter1d

            cols = maximum_filter1d(cols, MIN_MARK_PX, mode="nearest")
        rgb = np.ascontiguousarray(self._palette[cols][None, :, :])
        img = QImage(rgb.data, width, 1, 3 * width, QImage.Format.Format_RGB888).copy()
        return img

    # ------------------------------------------------------------------ painting
    def paintEvent(self, ev) -> None:
        p = QPainter(self)
        p.fillRect(self.rect(), self.palette().window())
        r = self._strip_rect()
        if self._strip is None or self._strip_w != r.width():
            self._strip = self._build_strip(r.width())
            self._strip_w = r.width()
        p.drawImage(r, self._strip)
        n = self.n_frames
        px_per_frame = r.width() / max(n, 1)
        if n and px_per_frame >= 5:
            p.setPen(QPen(self.palette().window().color(), 1))
            for k in range(1, n):
                x = round(r.left() + k * px_per_frame)
                p.drawLine(x, r.top(), x, r.bottom())
        # ticks and frame numbers
        font = QFont(self.font())
        font.setPointSizeF(max(7.0, font.pointSizeF() - 1.5))
        p.setFont(font)
        fm = p.fontMetrics()
        label_w = fm.horizontalAdvance(str(max(n - 1, 0))) + 24
        step = next((s for s in _TICK_STEPS if s * px_per_frame >= label_w), _TICK_STEPS[-1])
        text_col = self.palette().windowText().color()
        dim = QColor(text_col)
        dim.setAlpha(150)
        p.setPen(QPen(dim, 1))
        y0 = r.bottom() + 1
        for k in range(0, n, step):
            x = round(self.x_of(k))
            p.drawLine(x, y0, x, y0 + 4)
            p.drawText(QRect(x - 40, y0 + 4, 80, fm.height()), Qt.AlignmentFlag.AlignHCenter, str(k))
        # hover and current frame
        if self._hover is not None and n:
            x = self.x_of(self._hover)
            p.setPen(QPen(QColor(255, 255, 255, 90), 1))
            p.drawLine(int(x), r.top(), int(x), r.bottom())
        if n:
            x = self.x_of(self._current)
            w = max(2.0, px_per_frame)
            p.setRenderHint(QPainter.RenderHint.Antialiasing, True)
            p.setPen(QPen(QColor(20, 20, 20), 1))
            p.setBrush(QColor(255, 255, 255))
            p.drawRect(QRectF(x - w / 2 - 1, r.top() - 3, w + 2, r.height() + 6))
            label = str(self._current)
            tw = fm.horizontalAdvance(label) + 10
            lx = min(max(x - tw / 2, 0), self.width() - tw)
            p.setPen(Qt.PenStyle.NoPen)
            p.setBrush(QColor(255, 255, 255))
            p.drawRoundedRect(QRectF(lx, 0, tw, self.TOP - 3), 3, 3)
            p.setPen(QColor(20, 20, 20))
            p.drawText(QRectF(lx, 0, tw, self.TOP - 3), Qt.AlignmentFlag.AlignCenter, label)
        p.end()

    # ------------------------------------------------------------------ mouse
    def mousePressEvent(self, ev) -> None:
        if ev.button() == Qt.MouseButton.LeftButton and self.n_frames:
            self.seek_requested.emit(self.frame_at(ev.position().x()))

    def mouseMoveEvent(self, ev) -> None:
        if not self.n_frames:
            return
        f = self.frame_at(ev.position().x())
        if ev.buttons() & Qt.MouseButton.LeftButton:
            self.seek_requested.emit(f)
        if f != self._hover:
            self._hover = f
            self.update()
            QToolTip.showText(ev.globalPosition().toPoint() + QPoint(0, -40),
                              f"frame {f}: {STATE_LABELS[self.state_at(f)]}", self)

    def leaveEvent(self, ev) -> None:
        self._hover = None
        self.update()
