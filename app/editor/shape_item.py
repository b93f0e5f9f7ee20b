"""The 82-point shape on the canvas: drawing, hit testing, and every mouse edit of it.

The item lives in image pixel coordinates (it is a child of the view box's scene
group). It draws in device pixels, so points, lines and handles keep their size at
every zoom. A drag edits a *preview* of the points; only when the drag ends does the
item emit ``edit_finished`` with the new points, which the workspace turns into one
undo command.

Gestures (also listed by the help overlay, :data:`app.actions.MOUSE`):

* drag a point: move it, or the whole selection when it is selected;
* Shift+drag / Ctrl+drag on a selected point: scale / rotate the selection about its centre;
* with two or more points selected, a box with four corner handles (scale) and a round
  handle above it (rotate);
* click, Ctrl+click, Shift+click: select, toggle, add; double-click: the point's group;
* right-click a point: fix / unfix it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QPointF, QRectF, Qt, Signal
from PySide6.QtGui import QBrush, QColor, QFont, QPainter, QPainterPath, QPen, QPolygonF

from hierface_core.files.landmarks import GROUP_COLOURS, GROUPS, N_POINTS, point_group

FIXED_COLOUR = QColor(226, 35, 35)
SELECT_COLOUR = QColor(255, 255, 255)
HALO = QColor(0, 0, 0, 150)

_GROUP_OF = np.array([list(GROUPS).index(point_group(i)) for i in range(N_POINTS)])
_COLOURS = [QColor(*GROUP_COLOURS[g]) for g in GROUPS]


@dataclass
class _Drag:
    kind: str                 # "move", "scale" or "rotate"
    indices: np.ndarray       # points that move
    start: np.ndarray         # (2,) item coordinates where the drag began
    origin: np.ndarray        # (82, 2) points when the drag began
    centre: np.ndarray        # (2,) pivot of scale / rotate
    corners: np.ndarray       # (4, 2) selection box when the drag began (item coordinates)


def _transform_points(kind: str, pts: np.ndarray, centre: np.ndarray, start: np.ndarray,
                      now: np.ndarray) -> np.ndarray:
    """``pts`` (n, 2) moved by the gesture from ``start`` to ``now`` (item coordinates)."""
    if kind == "move":
        return pts + (now - start)
    a, b = start - centre, now - centre
    if kind == "scale":
        na = float(np.hypot(*a))
        s = float(np.hypot(*b)) / na if na > 1e-9 else 1.0
        s = min(max(s, 0.05), 20.0)
        return centre + s * (pts - centre)
    ang = math.atan2(b[1], b[0]) - math.atan2(a[1], a[0])
    c, s = math.cos(ang), math.sin(ang)
    rot = np.array([[c, s], [-s, c]])     # row vectors: p @ rot rotates by ang (y down)
    return centre + (pts - centre) @ rot


class ShapeItem(pg.GraphicsObject):
    """Draw and edit one frame's 82 points.

    Signals
    -------
    edit_finished(object, str)
        A drag ended: the new ``(82, 2)`` points and a description for the undo stack.
    selection_requested(object)
        The ``(82,)`` bool selection the user clicked.
    fix_requested(object)
        ``(82,)`` bool: points to fix / unfix (a right-click).
    hovered(int)
        The point under the cursor, or -1.
    """

    edit_finished = Signal(object, str)
    selection_requested = Signal(object)
    fix_requested = Signal(object)
    hovered = Signal(int)

    POINT_RADIUS = 3.6
    HIT_RADIUS = 9.0
    HANDLE_SIZE = 9.0
    BOX_PAD = 10.0
    ROTATE_OFFSET = 26.0

    def __init__(self):
        super().__init__()
        self._points: np.ndarray | None = None
        self._fixed = np.zeros(N_POINTS, bool)
        self._selected = np.zeros(N_POINTS, bool)
        self._preview: np.ndarray | None = None
        self._drag: _Drag | None = None
        self._preview_now = np.zeros(2)
        self._hover = -1
        self._hover_handle: str | None = None
        self._image_rect = QRectF(0, 0, 1, 1)
        self._bounds = QRectF(0, 0, 1, 1)
        self.editable = True
        self.show_lines = True
        self.show_numbers = False
        self.setZValue(10)
        self.setAcceptHoverEvents(True)

    # ------------------------------------------------------------------ data
    @property
    def points(self) -> np.ndarray | None:
        """The points as drawn (the preview during a drag), ``(82, 2)`` or None."""
        return None if self._points is None else (self._preview if self._preview is not None else self._points)

    @property
    def dragging(self) -> bool:
        return self._drag is not None

    def set_image_size(self, width: int, height: int) -> None:
        self._image_rect = QRectF(0, 0, float(width), float(height))
        self._update_bounds()

    def set_shape(self, points: np.ndarray | None, fixed: np.ndarray | None = None) -> None:
        """Show ``points`` ``(82, 2)`` (None: nothing); ends any drag without an edit."""
        self._points = None if points is None else np.array(points, dtype=np.float64)
        self._fixed = np.zeros(N_POINTS, bool) if fixed is None else np.asarray(fixed, bool).copy()
        self._preview = None
        self._drag = None
        self._update_bounds()
        self.update()

    def set_selection(self, mask: np.ndarray) -> None:
        self._selected = np.asarray(mask, bool).copy()
        self.update()

    def set_editable(self, editable: bool) -> None:
        self.editable = bool(editable)
        if not editable:
            self._drag = None
            self._preview = None
        self.update()

    def set_display(self, *, lines: bool | None = None, numbers: bool | None = None) -> None:
        if lines is not None:
            self.show_lines = bool(lines)
        if numbers is not None:
            self.show_numbers = bool(numbers)
        self.update()

    # ------------------------------------------------------------------ geometry
    def _update_bounds(self) -> None:
        r = QRectF(self._image_rect)
        pts = self.points
        if pts is not None:
            lo, hi = pts.min(0), pts.max(0)
            r = r.united(QRectF(lo[0], lo[1], hi[0] - lo[0], hi[1] - lo[1]))
        m = 0.35 * max(r.width(), r.height()) + 10
        r = r.adjusted(-m, -m, m, m)
        if r != self._bounds:
            self.prepareGeometryChange()
            self._bounds = r

    def boundingRect(self) -> QRectF:
        return self._bounds

    def _device_matrix(self):
        t = self.deviceTransform_()
        if t is None:
            return None
        return np.array([[t.m11(), t.m12()], [t.m21(), t.m22()]]), np.array([t.m31(), t.m32()])

    def to_device(self, pts: np.ndarray) -> np.ndarray | None:
        """Item (image) coordinates ``(n, 2)`` to viewport pixels."""
        m = self._device_matrix()
        if m is None:
            return None
        return np.asarray(pts, dtype=np.float64) @ m[0] + m[1]

    def from_device(self, pts: np.ndarray) -> np.ndarray | None:
        m = self._device_matrix()
        if m is None:
            return None
        return (np.asarray(pts, dtype=np.float64) - m[1]) @ np.linalg.inv(m[0])

    def _pixel(self) -> float:
        """Image pixels per viewport pixel."""
        m = self._device_matrix()
        return 1.0 if m is None else 1.0 / max(abs(np.linalg.det(m[0])) ** 0.5, 1e-9)

    def selection_box(self) -> np.ndarray | None:
        """``(4, 2)`` corners (item coordinates, clockwise from top-left) around the selection, or None."""
        pts = self.points
        if pts is None or self._selected.sum() < 2:
            return None
        sel = pts[self._selected]
        pad = self.BOX_PAD * self._pixel()
        (x0, y0), (x1, y1) = sel.min(0) - pad, sel.max(0) + pad
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])

    def _current_box(self) -> np.ndarray | None:
        if self._drag is not None and self._drag.kind != "move" and len(self._drag.corners):
            now = self._preview_now
            return _transform_points(self._drag.kind, self._drag.corners, self._drag.centre, self._drag.start, now)
        return self.selection_box()

    def handles(self) -> dict[str, np.ndarray]:
        """Item coordinates of the handles: ``scale0..3`` (corners) and ``rotate``."""
        box = self._current_box()
        if box is None or not self.editable:
            return {}
        out = {f"scale{i}": box[i] for i in range(4)}
        top_mid = 0.5 * (box[0] + box[1])
        centre = box.mean(0)
        up = top_mid - centre
        n = float(np.hypot(*up))
        up = up / n if n > 1e-9 else np.array([0.0, -1.0])
        out["rotate"] = top_mid + up * self.ROTATE_OFFSET * self._pixel()
        return out

    def hit(self, pos: np.ndarray) -> tuple[str, int]:
        """What is at item position ``pos``: ``("handle", i)``/``("rotate", -1)``, ``("point", i)`` or ``("", -1)``."""
        pts = self.points
        if pts is None:
            return "", -1
        dev_pos = self.to_device(np.asarray(pos, float)[None])
        if dev_pos is None:
            return "", -1
        dev_pos = dev_pos[0]
        for name, hp in self.handles().items():
            d = self.to_device(hp[None])[0]
            if np.hypot(*(d - dev_pos)) <= self.HANDLE_SIZE:
                return ("rotate", -1) if name == "rotate" else ("scale", int(name[-1]))
        dev = self.to_device(pts)
        dist = np.hypot(*(dev - dev_pos).T)
        i = int(np.argmin(dist))
        if dist[i] <= self.HIT_RADIUS:
            return "point", i
        return "", -1

    # ------------------------------------------------------------------ painting
    def paint(self, p: QPainter, opt, widget=None) -> None:
        pts = self.points
        if pts is None:
            return
        t = p.transform()
        m = np.array([[t.m11(), t.m12()], [t.m21(), t.m22()]])
        off = np.array([t.m31(), t.m32()])
        dev = pts @ m + off
        p.save()
        p.resetTransform()
        p.setRenderHint(QPainter.RenderHint.Antialiasing, True)
        if self.show_lines:
            halo = QPen(HALO, 3.2)
            halo.setCosmetic(True)
            for g in GROUPS.values():
                poly = QPolygonF([QPointF(*dev[i]) for i in g.indices])
                path = QPainterPath()
                path.addPolygon(poly)
                if g.closed:
                    path.closeSubpath()
                p.setPen(halo)
                p.setBrush(Qt.BrushStyle.NoBrush)
                p.drawPath(path)
                pen = QPen(QColor(*GROUP_COLOURS[g.name]), 1.5)
                pen.setCosmetic(True)
                p.setPen(pen)
                p.drawPath(path)
        box = self._current_box() if self.editable else None
        if box is not None:
            bdev = box @ m + off
            pen = QPen(QColor(255, 255, 255, 200), 1.0, Qt.PenStyle.DashLine)
            pen.setCosmetic(True)
            p.setPen(pen)
            p.setBrush(Qt.BrushStyle.NoBrush)
            p.drawPolygon(QPolygonF([QPointF(*c) for c in bdev]))
        r = self.POINT_RADIUS
        outline = QPen(QColor(20, 20, 20, 220), 1.0)
        for i in range(N_POINTS):
            x, y = dev[i]
            rr = r + (1.2 if i == self._hover else 0.0)
            if self._selected[i]:
                p.setPen(QPen(SELECT_COLOUR, 2.0))
                rr += 0.8
            else:
                p.setPen(outline)
            if self._fixed[i]:
                # fixed points: red (as in am_markup), and a diamond so they read apart from the lips
                d = rr * 1.45
                p.setBrush(QBrush(FIXED_COLOUR))
                p.drawPolygon(QPolygonF([QPointF(x, y - d), QPointF(x + d, y), QPointF(x, y + d),
                                         QPointF(x - d, y)]))
                continue
            p.setBrush(QBrush(_COLOURS[_GROUP_OF[i]]))
            p.drawEllipse(QPointF(x, y), rr, rr)
        if self.show_numbers:
            font = QFont()
            font.setPointSizeF(7.0)
            p.setFont(font)
            for i in range(N_POINTS):
                x, y = dev[i]
                p.setPen(QColor(0, 0, 0, 200))
                p.drawText(QPointF(x + 5.0, y - 3.0), str(i))
                p.setPen(QColor(255, 255, 255))
                p.drawText(QPointF(x + 4.0, y - 4.0), str(i))
        if box is not None:
            hs = self.HANDLE_SIZE * 0.5
            for name, hp in self.handles().items():
                d = hp @ m + off
                hot = self._hover_handle == name
                p.setPen(QPen(QColor(30, 30, 30), 1.0))
                p.setBrush(QBrush(QColor(255, 214, 10) if hot else QColor(245, 245, 245)))
                if name == "rotate":
                    top = 0.5 * (bdev[0] + bdev[1])
                    p.setPen(QPen(QColor(255, 255, 255, 200), 1.0))
                    p.drawLine(QPointF(*top), QPointF(*d))
                    p.setPen(QPen(QColor(30, 30, 30), 1.0))
                    p.drawEllipse(QPointF(*d), hs + 1, hs + 1)
                else:
                    p.drawRect(QRectF(d[0] - hs, d[1] - hs, 2 * hs, 2 * hs))
        p.restore()

    # ------------------------------------------------------------------ mouse
    def hoverEvent(self, ev) -> None:
        if ev.isExit():
            self._set_hover(-1, None)
            return
        kind, idx = self.hit(np.array([ev.pos().x(), ev.pos().y()]))
        if kind and self.editable:
            ev.acceptDrags(Qt.MouseButton.LeftButton)
            ev.acceptClicks(Qt.MouseButton.LeftButton)
            ev.acceptClicks(Qt.MouseButton.RightButton)
        if kind == "point":
            self._set_hover(idx, None)
            self.setCursor(Qt.CursorShape.PointingHandCursor if self.editable else Qt.CursorShape.ArrowCursor)
        elif kind == "scale":
            self._set_hover(-1, f"scale{idx}")
            self.setCursor(Qt.CursorShape.SizeFDiagCursor if idx in (0, 2) else Qt.CursorShape.SizeBDiagCursor)
        elif kind == "rotate":
            self._set_hover(-1, "rotate")
            self.setCursor(Qt.CursorShape.CrossCursor)
        else:
            self._set_hover(-1, None)
            self.unsetCursor()

    def _set_hover(self, idx: int, handle: str | None) -> None:
        if idx != self._hover or handle != self._hover_handle:
            self._hover, self._hover_handle = idx, handle
            self.hovered.emit(idx)
            self.update()

    def mouseClickEvent(self, ev) -> None:
        pos = np.array([ev.pos().x(), ev.pos().y()])
        kind, idx = self.hit(pos)
        if kind != "point" or not self.editable:
            ev.ignore()
            return
        ev.accept()
        mods = ev.modifiers()
        if ev.button() == Qt.MouseButton.RightButton:
            mask = np.zeros(N_POINTS, bool)
            if self._selected[idx]:
                mask = self._selected.copy()
            else:
                mask[idx] = True
            self.fix_requested.emit(mask)
            return
        if ev.button() != Qt.MouseButton.LeftButton:
            return
        shift = bool(mods & Qt.KeyboardModifier.ShiftModifier)
        if ev.double():
            mask = self._selected.copy() if shift else np.zeros(N_POINTS, bool)
            mask[GROUPS[point_group(idx)].indices] = True
        elif mods & Qt.KeyboardModifier.ControlModifier:
            mask = self._selected.copy()
            mask[idx] = not mask[idx]
        elif shift:
            mask = self._selected.copy()
            mask[idx] = True
        else:
            mask = np.zeros(N_POINTS, bool)
            mask[idx] = True
        self.selection_requested.emit(mask)

    def mouseDragEvent(self, ev) -> None:
        if ev.button() != Qt.MouseButton.LeftButton:
            ev.ignore()
            return
        pos = np.array([ev.pos().x(), ev.pos().y()])
        if ev.isStart():
            if not self.editable or self._points is None:
                ev.ignore()
                return
            down = ev.buttonDownPos()
            if not self.begin_drag(np.array([down.x(), down.y()]), ev.modifiers()):
                ev.ignore()
                return
        if self._drag is None:
            ev.ignore()
            return
        ev.accept()
        self.drag_to(pos)
        if ev.isFinish():
            self.end_drag()

    # The three steps of a drag, also callable directly (tests drive them through the real item).
    def begin_drag(self, pos: np.ndarray, modifiers=Qt.KeyboardModifier.NoModifier) -> bool:
        """Start a drag at item position ``pos``; False when nothing draggable is there."""
        kind, idx = self.hit(pos)
        if not kind:
            return False
        pts = self._points.copy()
        sel = self._selected.copy()
        corners = np.zeros((0, 2))
        if kind == "point":
            if not sel[idx]:
                sel = np.zeros(N_POINTS, bool)
                sel[idx] = True
                self.selection_requested.emit(sel)
                self._selected = sel.copy()
            gesture = "move"
            if sel.sum() >= 2:
                if modifiers & Qt.KeyboardModifier.ShiftModifier:
                    gesture = "scale"
                elif modifiers & Qt.KeyboardModifier.ControlModifier:
                    gesture = "rotate"
        else:
            gesture = "scale" if kind == "scale" else "rotate"
        box = self.selection_box()
        if box is not None:
            corners = box
            centre = box.mean(0)
        else:
            centre = pts[sel].mean(0)
        self._drag = _Drag(gesture, np.flatnonzero(sel), np.asarray(pos, float), pts, centre, corners)
        self._preview_now = np.asarray(pos, float)
        self._preview = pts.copy()
        return True

    def drag_to(self, pos: np.ndarray) -> None:
        d = self._drag
        if d is None:
            return
        self._preview_now = np.asarray(pos, float)
        new = d.origin.copy()
        new[d.indices] = _transform_points(d.kind, d.origin[d.indices], d.centre, d.start, self._preview_now)
        self._preview = new
        self._update_bounds()
        self.update()

    def end_drag(self) -> None:
        d, new = self._drag, self._preview
        self._drag = None
        self._preview = None
        if d is None or new is None:
            return
        self._points = new.copy()
        self._update_bounds()
        self.update()
        if np.allclose(new, d.origin):
            return
        n = len(d.indices)
        what = f"point {d.indices[0]}" if n == 1 else f"{n} points"
        verb = {"move": "Move", "scale": "Scale", "rotate": "Rotate"}[d.kind]
        self.edit_finished.emit(new, f"{verb} {what}")
