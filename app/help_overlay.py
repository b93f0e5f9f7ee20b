"""The help overlay (F1 or ?): every shortcut and mouse gesture, drawn over the window.

It is built from :func:`app.actions.help_sections`, the same table the menus and
shortcuts come from. Click anywhere, or press F1, ? or Esc, to close it.
"""

from __future__ import annotations

from PySide6.QtCore import QEvent, QRectF, Qt, Signal
from PySide6.QtGui import QColor, QFont, QFontMetrics, QPainter, QPen
from PySide6.QtWidgets import QWidget

from .actions import help_sections


class HelpOverlay(QWidget):
    """A translucent panel listing the shortcuts; covers its parent widget.

    Signals
    -------
    closed()
    """

    closed = Signal()

    def __init__(self, parent: QWidget):
        super().__init__(parent)
        self.setAttribute(Qt.WidgetAttribute.WA_StyledBackground, False)
        self.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        self.sections = help_sections()
        parent.installEventFilter(self)
        self.hide()

    def eventFilter(self, obj, ev) -> bool:
        if obj is self.parent() and ev.type() == QEvent.Type.Resize:
            self.setGeometry(self.parent().rect())
        return False

    def toggle(self) -> None:
        if self.isVisible():
            self.close_overlay()
        else:
            self.setGeometry(self.parent().rect())
            self.show()
            self.raise_()
            self.setFocus()

    def close_overlay(self) -> None:
        if self.isVisible():
            self.hide()
            self.closed.emit()

    def mousePressEvent(self, ev) -> None:
        self.close_overlay()

    _CLOSE_KEYS = (Qt.Key.Key_Escape, Qt.Key.Key_F1, Qt.Key.Key_Question)

    def event(self, ev) -> bool:
        # The overlay, not the window's shortcuts (Esc cancels the ASM, F1 toggles help), gets its keys.
        if ev.type() == QEvent.Type.ShortcutOverride and ev.key() in self._CLOSE_KEYS:
            ev.accept()
            return True
        return super().event(ev)

    def keyPressEvent(self, ev) -> None:
        if ev.key() in self._CLOSE_KEYS:
            self.close_overlay()
            return
        super().keyPressEvent(ev)

    # ------------------------------------------------------------------ painting
    def paintEvent(self, ev) -> None:
        p = QPainter(self)
        p.setRenderHint(QPainter.RenderHint.Antialiasing, True)
        p.fillRect(self.rect(), QColor(10, 10, 12, 170))
        base = QFont(self.font())
        base.setPointSizeF(max(9.0, base.pointSizeF()))
        key_font = QFont(base)
        key_font.setPointSizeF(base.pointSizeF() - 0.5)
        key_font.setBold(True)
        head_font = QFont(base)
        head_font.setPointSizeF(base.pointSizeF() + 0.5)
        head_font.setBold(True)
        title_font = QFont(base)
        title_font.setPointSizeF(base.pointSizeF() + 5)
        title_font.setBold(True)
        fm, kfm, hfm = QFontMetrics(base), QFontMetrics(key_font), QFontMetrics(head_font)
        row_h = max(fm.height(), kfm.height()) + 9

        # lay the sections out in columns of similar height
        n_cols = 3 if self.width() >= 1150 else 2
        col_w = min(430, (self.width() - 140 - (n_cols - 1) * 28) // n_cols)
        key_w = min(180, int(col_w * 0.42))
        heights = [hfm.height() + 10 + row_h * len(rows) + 14 for _, rows in self.sections]
        cols: list[list[int]] = [[] for _ in range(n_cols)]
        col_h = [0] * n_cols
        target = sum(heights) / n_cols
        c = 0
        for i, h in enumerate(heights):
            if col_h[c] + h > target * 1.08 and c < n_cols - 1 and cols[c]:
                c += 1
            cols[c].append(i)
            col_h[c] += h
        panel_w = n_cols * col_w + (n_cols - 1) * 28 + 56
        title_h = 56
        panel_h = max(col_h) + title_h + 44
        x0 = (self.width() - panel_w) / 2
        y0 = max(12.0, (self.height() - panel_h) / 2)
        p.setPen(QPen(QColor(255, 255, 255, 30), 1))
        p.setBrush(QColor(32, 33, 36, 246))
        p.drawRoundedRect(QRectF(x0, y0, panel_w, panel_h), 12, 12)
        p.setFont(title_font)
        p.setPen(QColor(240, 240, 240))
        p.drawText(QRectF(x0 + 28, y0 + 16, panel_w - 56, 32), Qt.AlignmentFlag.AlignLeft, "Keyboard and mouse")
        p.setFont(base)
        p.setPen(QColor(160, 164, 170))
        p.drawText(QRectF(x0 + 28, y0 + 22, panel_w - 56, 32), Qt.AlignmentFlag.AlignRight,
                   "F1, ? or Esc closes")
        for ci, col in enumerate(cols):
            x = x0 + 28 + ci * (col_w + 28)
            y = y0 + title_h + 8
            for si in col:
                name, rows = self.sections[si]
                p.setFont(head_font)
                p.setPen(QColor(138, 180, 248))
                p.drawText(QRectF(x, y, col_w, hfm.height()), Qt.AlignmentFlag.AlignLeft, name.upper())
                y += hfm.height() + 10
                for keys, text in rows:
                    if name == "Mouse":
                        self._draw_gesture(p, key_font, kfm, x, y, key_w, row_h, keys)
                    else:
                        self._draw_keys(p, key_font, kfm, x, y, key_w, row_h, keys)
                    p.setFont(base)
                    p.setPen(QColor(225, 227, 230))
                    elided = fm.elidedText(text, Qt.TextElideMode.ElideRight, int(col_w - key_w - 10))
                    p.drawText(QRectF(x + key_w + 10, y, col_w - key_w - 10, row_h - 4),
                               Qt.AlignmentFlag.AlignVCenter | Qt.AlignmentFlag.AlignLeft, elided)
                    y += row_h
                y += 14
        p.end()

    def _draw_gesture(self, p, font, fm, x, y, width, row_h, text: str) -> None:
        p.setFont(font)
        p.setPen(QColor(253, 214, 99))
        p.drawText(QRectF(x, y, width, row_h - 4), Qt.AlignmentFlag.AlignVCenter | Qt.AlignmentFlag.AlignLeft,
                   fm.elidedText(text, Qt.TextElideMode.ElideRight, int(width)))

    def _draw_keys(self, p, font, fm, x, y, width, row_h, keys: str) -> None:
        """Key caps for ``"A / B"`` (alternatives that do not fit are left out)."""
        p.setFont(font)
        cx = x
        h = fm.height() + 4
        top = y + (row_h - 4 - h) / 2
        for i, k in enumerate(keys.split(" / ")):
            w = fm.horizontalAdvance(k) + 12
            if i and cx + 14 + w > x + width:
                break
            if i:
                p.setPen(QColor(140, 144, 150))
                p.drawText(QRectF(cx, y, 14, row_h - 4), Qt.AlignmentFlag.AlignCenter, "/")
                cx += 14
            p.setPen(QPen(QColor(95, 99, 104), 1))
            p.setBrush(QColor(60, 64, 67))
            p.drawRoundedRect(QRectF(cx, top, w, h), 4, 4)
            p.setPen(QColor(240, 240, 240))
            p.drawText(QRectF(cx, top, w, h), Qt.AlignmentFlag.AlignCenter, k)
            cx += w + 2
