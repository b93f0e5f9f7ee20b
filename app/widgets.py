"""Widgets the workspaces share: an image view for frames and faces, and a plot in the application's colours."""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QRectF

#: The background of every image and plot (the application's dark palette).
BACKGROUND = "#1b1c1f"


class ImageView(pg.GraphicsView):
    """An image in a ViewBox with locked aspect (y down), drawn by an ImageItem with fixed levels (0, 255).

    Attributes
    ----------
    view : pg.ViewBox
    image : pg.ImageItem
    """

    def __init__(self, parent=None, *, mouse: bool = False):
        super().__init__(parent, background=BACKGROUND)
        self.view = pg.ViewBox(lockAspect=True, invertY=True, enableMenu=False, defaultPadding=0.0)
        self.view.setMouseEnabled(mouse, mouse)
        self.setCentralItem(self.view)
        self.image = pg.ImageItem(axisOrder="row-major")
        self.image.setAutoDownsample(False)
        self.view.addItem(self.image)
        self._shape: tuple[int, ...] | None = None

    def set_image(self, img: np.ndarray) -> None:
        """Show ``img``: ``(H, W)`` grey or ``(H, W, 3)`` RGB uint8."""
        self.image.setImage(img, autoLevels=False, levels=(0, 255))
        if img.shape[:2] != self._shape:
            self._shape = img.shape[:2]
            self.view.setRange(QRectF(0, 0, img.shape[1], img.shape[0]), padding=0.0)

    def clear(self) -> None:
        self.image.clear()
        self._shape = None


def dark_plot(title: str) -> pg.PlotWidget:
    """A PlotWidget in the application's dark colours (no context menu, a faint grid)."""
    w = pg.PlotWidget(background=BACKGROUND, enableMenu=False)    # no menu built (a window has a dozen plots)
    w.showGrid(x=True, y=True, alpha=0.15)
    w.setTitle(title, color="#e8eaed", size="10pt")
    for ax in ("left", "bottom"):
        w.getAxis(ax).setTextPen("#bdc1c6")
        w.getAxis(ax).setPen("#5f6368")
    return w
