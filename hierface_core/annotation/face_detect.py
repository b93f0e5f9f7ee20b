"""Where the face is in a frame: the place for the template (the editor's T) before any point is labelled.

OpenCV's frontal-face Haar cascade, which ships with OpenCV's wheels (``cv2.data.haarcascades``, no download).
The largest face found is taken. The template's 82 points are then placed by the box: its bounding box centred
:data:`TEMPLATE_DY` box heights below the box's centre, :data:`TEMPLATE_HEIGHT` box heights tall. Measured on
18 frames with reference landmarks (cnn2, macron, three GRID speakers, the synthetic sample speaker; three
frames each): the landmarks' box is centred 0.156 (s.d. 0.012) box heights below the detection's centre and
-0.024 (0.017) widths beside it, 0.77 (0.04) box heights tall and 0.73 (0.04) box widths wide.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

#: The cascade file (in ``cv2.data.haarcascades``).
CASCADE = "haarcascade_frontalface_default.xml"
#: The template's centre below the detection's centre, in box heights; its height, in box heights.
TEMPLATE_DY, TEMPLATE_HEIGHT = 0.156, 0.77
#: The smallest face looked for, as a fraction of the frame's shorter side.
MIN_FACE_FRACTION = 1 / 8

_cascade: cv2.CascadeClassifier | None = None


@dataclass(frozen=True)
class FaceBox:
    """A face found in a frame: ``x, y, width, height`` in pixels (top left, size)."""

    x: float
    y: float
    width: float
    height: float

    @property
    def centre(self) -> np.ndarray:
        return np.array([self.x + self.width / 2, self.y + self.height / 2])


def _classifier() -> cv2.CascadeClassifier:
    global _cascade
    if _cascade is None:
        c = cv2.CascadeClassifier(cv2.data.haarcascades + CASCADE)
        if c.empty():
            raise RuntimeError(f"OpenCV's face cascade {CASCADE} could not be read from {cv2.data.haarcascades}")
        _cascade = c
    return _cascade


def detect_face(image: np.ndarray) -> FaceBox | None:
    """The largest frontal face in ``image`` (``(H, W, 3)`` uint8 BGR or ``(H, W)`` grey), or None."""
    img = np.asarray(image)
    grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.ndim == 3 else img
    grey = cv2.equalizeHist(np.ascontiguousarray(grey, dtype=np.uint8))
    side = max(24, int(min(grey.shape) * MIN_FACE_FRACTION))
    faces = _classifier().detectMultiScale(grey, scaleFactor=1.1, minNeighbors=5, minSize=(side, side))
    if len(faces) == 0:
        return None
    x, y, w, h = max(faces, key=lambda f: int(f[2]) * int(f[3]))
    return FaceBox(float(x), float(y), float(w), float(h))


def template_on_face(template: np.ndarray, face: FaceBox) -> np.ndarray:
    """``template`` ``(82, 2)`` (any position and scale, upright) moved and scaled onto ``face``."""
    t = np.asarray(template, np.float64)
    lo, hi = t.min(axis=0), t.max(axis=0)
    scale = TEMPLATE_HEIGHT * face.height / max(hi[1] - lo[1], 1e-9)
    centre = face.centre + np.array([0.0, TEMPLATE_DY * face.height])
    return (t - 0.5 * (lo + hi)) * scale + centre
