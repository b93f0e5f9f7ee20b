"""YIQ colour (paper section 3) and the colour source of an output frame (section 5).

Luminance Y is modelled; I and Q of the training frame whose root appearance
parameter is nearest are added back at output (NOTES.md 12). A little hysteresis keeps
the source frame from flickering between neighbours of nearly equal distance.
"""

from __future__ import annotations

import numpy as np

# Rows: Y, I, Q from R, G, B (NTSC 1953).
RGB_TO_YIQ = np.array([[0.299, 0.587, 0.114],
                       [0.595716, -0.274453, -0.321263],
                       [0.211456, -0.522591, 0.311135]], dtype=np.float32)
YIQ_TO_RGB = np.linalg.inv(RGB_TO_YIQ.astype(np.float64)).astype(np.float32)
_BGR_TO_YIQ = RGB_TO_YIQ[:, ::-1].copy()
_YIQ_TO_BGR = YIQ_TO_RGB[::-1].copy()


def bgr_to_yiq(image: np.ndarray) -> np.ndarray:
    """``(..., 3)`` uint8 BGR to float32 YIQ (Y in 0..255)."""
    return np.asarray(image, dtype=np.float32) @ _BGR_TO_YIQ.T


def yiq_to_bgr(yiq: np.ndarray) -> np.ndarray:
    """``(..., 3)`` float32 YIQ to uint8 BGR (rounded, clipped)."""
    out = np.asarray(yiq, dtype=np.float32) @ _YIQ_TO_BGR.T
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


def yiq_planes_to_bgr(y: np.ndarray, iq: np.ndarray) -> np.ndarray:
    """``(H, W)`` Y and ``(H, W, 2)`` I, Q (float32) to ``(H, W, 3)`` uint8 BGR, with OpenCV (fast path)."""
    import cv2

    yiq = cv2.merge([np.asarray(y, np.float32), np.asarray(iq[..., 0], np.float32),
                     np.asarray(iq[..., 1], np.float32)])
    return yiq_image_to_bgr(yiq)


def yiq_image_to_bgr(yiq: np.ndarray, *, out: np.ndarray | None = None,
                     scratch: np.ndarray | None = None) -> np.ndarray:
    """``(H, W, 3)`` float32 YIQ (C-contiguous) to ``(H, W, 3)`` uint8 BGR, with OpenCV.

    Rounded to nearest, clipped to 0..255: the same as :func:`yiq_planes_to_bgr`, which calls it.
    ``out`` (uint8) and ``scratch`` (float32), both ``(H, W, 3)`` C-contiguous, are filled
    instead of newly allocated arrays when given (a renderer's buffers, reused every frame).
    """
    import cv2

    bgr = cv2.transform(yiq, _YIQ_TO_BGR) if scratch is None else cv2.transform(yiq, _YIQ_TO_BGR, dst=scratch)
    np.maximum(bgr, 0, out=bgr)
    return cv2.convertScaleAbs(bgr) if out is None else cv2.convertScaleAbs(bgr, dst=out)


def bgr_to_luma(image: np.ndarray) -> np.ndarray:
    """``(H, W, 3)`` uint8 BGR to ``(H, W)`` float32 Y."""
    return np.asarray(image, dtype=np.float32) @ _BGR_TO_YIQ[0]


class NearestSource:
    """Nearest training frame in appearance space, with hysteresis.

    Parameters
    ----------
    train_params : ndarray, shape (n_train, n_c)
    hysteresis : float
        Switch to a new nearest frame only when its distance is below
        ``hysteresis`` times the current frame's distance (1.0: no hysteresis).
    """

    def __init__(self, train_params: np.ndarray, hysteresis: float = 0.8):
        self.train = np.asarray(train_params, dtype=np.float64)
        self._sq = (self.train**2).sum(1)
        self.hysteresis = float(hysteresis)
        self.current: int | None = None

    def reset(self) -> None:
        self.current = None

    def __call__(self, params: np.ndarray) -> np.ndarray:
        """Source frame of each row of ``params`` (T, n_c), in order; returns ``(T,)`` int."""
        params = np.atleast_2d(params)
        d2 = self._sq[None, :] - 2 * params @ self.train.T + (params**2).sum(1)[:, None]
        out = np.empty(len(params), dtype=np.int64)
        for t in range(len(params)):
            best = int(d2[t].argmin())
            cur = self.current
            if cur is None or d2[t, best] < (self.hysteresis**2) * d2[t, cur]:
                cur = best
            self.current = cur
            out[t] = cur
        return out
