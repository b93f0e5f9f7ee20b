"""The application's look: Qt's Fusion style with a dark palette (images read best on dark grey)."""

from __future__ import annotations

from PySide6.QtGui import QColor, QPalette
from PySide6.QtWidgets import QApplication

_STYLE = """
QToolBar#editorToolbar { spacing: 2px; padding: 3px 6px; border: 0; border-bottom: 1px solid #3c4043; }
QToolBar#editorToolbar QToolButton { padding: 3px 8px; border-radius: 4px; }
QToolBar#editorToolbar QToolButton:hover { background: #3c4043; }
QToolBar#editorToolbar QToolButton:disabled { color: #6f7378; }
QGroupBox { border: 1px solid #3c4043; border-radius: 6px; margin-top: 14px; padding: 8px 6px 6px 6px; }
QGroupBox::title { subcontrol-origin: margin; left: 8px; padding: 0 4px; color: #9aa0a6; font-weight: 600; }
QTabWidget::pane { border: 0; }
QTabBar::tab { padding: 5px 16px; }
QStatusBar { border-top: 1px solid #3c4043; }
QSplitter::handle { background: #3c4043; }
QSplitter::handle:horizontal { width: 1px; }
QProgressBar { border: 1px solid #5f6368; border-radius: 4px; text-align: center; height: 16px; }
QProgressBar::chunk { background: #8ab4f8; border-radius: 3px; }
"""


def apply_theme(app: QApplication) -> None:
    """Fusion, a dark palette and a few style sheet touches, application-wide."""
    app.setStyle("Fusion")
    pal = QPalette()
    window, base, text = QColor(41, 42, 45), QColor(32, 33, 36), QColor(232, 234, 237)
    pal.setColor(QPalette.ColorRole.Window, window)
    pal.setColor(QPalette.ColorRole.WindowText, text)
    pal.setColor(QPalette.ColorRole.Base, base)
    pal.setColor(QPalette.ColorRole.AlternateBase, window)
    pal.setColor(QPalette.ColorRole.ToolTipBase, QColor(60, 64, 67))
    pal.setColor(QPalette.ColorRole.ToolTipText, text)
    pal.setColor(QPalette.ColorRole.Text, text)
    pal.setColor(QPalette.ColorRole.Button, QColor(53, 54, 58))
    pal.setColor(QPalette.ColorRole.ButtonText, text)
    pal.setColor(QPalette.ColorRole.Highlight, QColor(138, 180, 248))
    pal.setColor(QPalette.ColorRole.HighlightedText, QColor(20, 20, 20))
    pal.setColor(QPalette.ColorRole.Mid, QColor(154, 160, 166))
    pal.setColor(QPalette.ColorRole.PlaceholderText, QColor(154, 160, 166))
    for role in (QPalette.ColorRole.WindowText, QPalette.ColorRole.Text, QPalette.ColorRole.ButtonText):
        pal.setColor(QPalette.ColorGroup.Disabled, role, QColor(111, 115, 120))
    app.setPalette(pal)
    app.setStyleSheet(_STYLE)
