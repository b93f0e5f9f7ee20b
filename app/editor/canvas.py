"""The canvas: the video frame (a pyqtgraph ImageItem with fixed levels) and the shape on it.

Left-drag on the image draws a selection box, right- or middle-drag pans, the wheel
zooms about the cursor; the aspect ratio is locked and y points down, so the view's
coordinates are the landmarks' image pixels.
"""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QPointF, QRectF, Qt, Signal
from PySide6.QtGui import QColor, QPainter, QPen
from PySide6.QtWidgets import QGraphicsRectItem, QLabel

from .shape_item import ShapeItem

BACKGROUND = "#1b1c1f"
#: Up to this zoom (screen pixels per image pixel) the frame is drawn smoothly; beyond, every
#: image pixel shows as a square, so a point can be put on the pixel it belongs to.
SMOOTH_UP_TO = 4.0


class FrameImageItem(pg.ImageItem):
    """An ImageItem drawn with smooth scaling up to :data:`SMOOTH_UP_TO`, pixel squares beyond."""

    def paint(self, p, *args):
        t = p.transform()
        zoom = (abs(t.m11() * t.m22() - t.m12() * t.m21())) ** 0.5
        p.setRenderHint(QPainter.RenderHint.SmoothPixmapTransform, zoom <= SMOOTH_UP_TO)
        super().paint(p, *args)


class EditorViewBox(pg.ViewBox):
    """A view box whose left drag selects instead of panning.

    Signals
    -------
    box_selected(object, object)
        ``(QRectF in image coordinates, Qt.KeyboardModifiers)`` when a selection box is released.
    background_clicked(object)
        ``Qt.KeyboardModifiers`` of a left click on no point.
    """

    box_selected = Signal(object, object)
    background_clicked = Signal(object)

    def __init__(self):
        super().__init__(lockAspect=True, invertY=True, enableMenu=False, defaultPadding=0.02)
        self.box_select_enabled = True
        self._band = QGraphicsRectItem(0, 0, 1, 1)
        pen = QPen(QColor(255, 255, 255, 220), 1.0, Qt.PenStyle.DashLine)
        pen.setCosmetic(True)
        self._band.setPen(pen)
        self._band.setBrush(QColor(120, 170, 255, 40))
        self._band.setParentItem(self)
        self._band.setZValue(1e9)
        self._band.hide()

    def mouseDragEvent(self, ev, axis=None):
        btn = ev.button()
        if btn == Qt.MouseButton.LeftButton:
            ev.accept()
            if not self.box_select_enabled:
                return
            r = QRectF(ev.buttonDownPos(), ev.pos()).normalized()
            if ev.isFinish():
                self._band.hide()
                self.box_selected.emit(self.childGroup.mapRectFromParent(r), ev.modifiers())
            else:
                self._band.setRect(r)
                self._band.show()
            return
        if btn in (Qt.MouseButton.RightButton, Qt.MouseButton.MiddleButton):
            ev.accept()
            dif = -(ev.pos() - ev.lastPos())
            tr = pg.functions.invertQTransform(self.childGroup.transform())
            tr = tr.map(dif) - tr.map(QPointF(0, 0))
            self._resetTarget()
            self.translateBy(x=tr.x(), y=tr.y())
            self.sigRangeChangedManually.emit(self.state["mouseEnabled"])
            return
        super().mouseDragEvent(ev, axis)

    def mouseClickEvent(self, ev):
        ev.accept()
        if ev.button() == Qt.MouseButton.LeftButton:
            self.background_clicked.emit(ev.modifiers())


class LandmarkCanvas(pg.GraphicsView):
    """The frame and its landmarks.

    Attributes
    ----------
    view : EditorViewBox
    image : pg.ImageItem
    shape : ShapeItem

    Signals
    -------
    cursor_moved(float, float)
        Image coordinates under the mouse.
    """

    cursor_moved = Signal(float, float)

    def __init__(self, parent=None):
        super().__init__(parent, background=BACKGROUND)
        self.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        self.view = EditorViewBox()
        self.setCentralItem(self.view)
        self.image = FrameImageItem(axisOrder="row-major")
        self.image.setAutoDownsample(False)
        self.view.addItem(self.image)
        self.shape = ShapeItem()
        self.view.addItem(self.shape, ignoreBounds=True)
        self._size: tuple[int, int] | None = None
        self.shown_frame: int | None = None
        self.shown_image: np.ndarray | None = None     # the frame shown, BGR (the template is placed on it)
        self.hint = QLabel(self)
        self.hint.setObjectName("canvasHint")
        self.hint.setStyleSheet(
            "#canvasHint { background: rgba(20, 20, 22, 200); color: #e8eaed; border-radius: 6px;"
            " padding: 6px 12px; font-size: 12px; }")
        self.hint.hide()
        self.scene().sigMouseMoved.connect(self._mouse_moved)

    # ------------------------------------------------------------------ image
    def set_frame_image(self, index: int, bgr: np.ndarray) -> None:
        """Show frame ``index`` (``(H, W, 3)`` uint8 BGR, or ``(H, W)`` grey)."""
        img = bgr[..., ::-1] if bgr.ndim == 3 else bgr
        self.image.setImage(np.ascontiguousarray(img), autoLevels=False, levels=(0, 255))
        h, w = bgr.shape[:2]
        if self._size != (w, h):
            self._size = (w, h)
            self.shape.set_image_size(w, h)
            self.fit()
        self.shown_frame = index
        self.shown_image = bgr

    def clear_image(self) -> None:
        self.image.clear()
        self.shown_frame = None
        self.shown_image = None

    @property
    def image_size(self) -> tuple[int, int] | None:
        return self._size

    # ------------------------------------------------------------------ view
    def fit(self) -> None:
        if self._size is not None:
            self.view.setRange(QRectF(0, 0, *self._size), padding=0.02)

    def view_rect(self) -> tuple[float, float, float, float]:
        r = self.view.viewRect()
        return (r.x(), r.y(), r.width(), r.height())

    def set_view_rect(self, rect) -> None:
        x, y, w, h = rect
        self.view.setRange(QRectF(x, y, w, h), padding=0)

    def zoom_to_points(self, pts: np.ndarray, margin: float = 0.25) -> None:
        lo, hi = pts.min(0), pts.max(0)
        size = hi - lo
        pad = margin * size.max()
        self.view.setRange(QRectF(lo[0] - pad, lo[1] - pad, size[0] + 2 * pad, size[1] + 2 * pad), padding=0)

    def zoom_by(self, factor: float) -> None:
        self.view.scaleBy((1.0 / factor, 1.0 / factor))

    def zoom_percent(self) -> float:
        """Screen pixels per image pixel, in percent."""
        r = self.view.viewRect()
        vw = self.view.width()
        return 100.0 * vw / r.width() if r.width() > 0 else 100.0

    # ------------------------------------------------------------------ hint
    def show_hint(self, text: str | None) -> None:
        if not text:
            self.hint.hide()
            return
        self.hint.setText(text)
        self.hint.adjustSize()
        self._place_hint()
        self.hint.show()
        self.hint.raise_()

    def _place_hint(self) -> None:
        self.hint.move(max(8, (self.width() - self.hint.width()) // 2), 12)

    def resizeEvent(self, ev):
        super().resizeEvent(ev)
        hint = getattr(self, "hint", None)
        if hint is not None and hint.isVisible():
            self._place_hint()

    def _mouse_moved(self, scene_pos) -> None:
        p = self.view.mapSceneToView(scene_pos)
        self.cursor_moved.emit(p.x(), p.y())
