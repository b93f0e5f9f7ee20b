"""Video frames for display, decoded on a background thread with a cache and read-ahead.

Seeking in an H.264 file decodes from the previous key frame (up to a few hundred
frames), so the GUI never decodes: it asks :class:`FrameLoader` for a frame, shows it
at once when it is cached, and otherwise shows it when ``frame_ready`` arrives. While
idle the loader reads the next frames ahead (annotation walks forwards).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from pathlib import Path

import numpy as np
from PySide6.QtCore import QObject, Signal

from hierface_core.errors import HierfaceError
from hierface_core.files.video import iter_frames


class FrameLoader(QObject):
    """Decode frames of one video (file or image folder) on a daemon thread.

    Parameters
    ----------
    video : Path
    n_frames : int
    cache_bytes : int
        Most bytes of decoded frames kept.
    read_ahead : int
        Frames decoded after the last one asked for, while idle.

    Signals
    -------
    frame_ready(int)
        Frame ``index`` is in the cache (:meth:`frame` returns it).
    failed(int, str)
        Frame ``index`` could not be decoded (the message says why).
    """

    frame_ready = Signal(int)
    failed = Signal(int, str)

    def __init__(self, video: Path, n_frames: int, *, cache_bytes: int = 256 << 20, read_ahead: int = 16,
                 parent: QObject | None = None):
        super().__init__(parent)
        self.video = Path(video)
        self.n_frames = int(n_frames)
        self._cache: OrderedDict[int, np.ndarray] = OrderedDict()
        self._cache_bytes = 0
        self._limit = int(cache_bytes)
        self._read_ahead = int(read_ahead)
        self._lock = threading.Lock()
        self._wake = threading.Condition(self._lock)
        self._want: int | None = None
        self._stop = False
        self._gen = None
        self._gen_next = -1
        self._thread = threading.Thread(target=self._loop, name="hierface-frames", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ GUI side
    def frame(self, index: int) -> np.ndarray | None:
        """Frame ``index`` ``(H, W, 3)`` uint8 BGR if cached, else None (then call :meth:`request`)."""
        with self._lock:
            img = self._cache.get(index)
            if img is not None:
                self._cache.move_to_end(index)
            return img

    def request(self, index: int) -> None:
        """Decode frame ``index`` soon (a newer request replaces an older one not started yet)."""
        with self._wake:
            self._want = int(index)
            self._wake.notify()

    def close(self) -> None:
        with self._wake:
            self._stop = True
            self._wake.notify()
        self._thread.join(timeout=5)

    # ------------------------------------------------------------------ thread side
    def _put(self, index: int, img: np.ndarray) -> None:
        with self._lock:
            if index in self._cache:
                return
            self._cache[index] = img
            self._cache_bytes += img.nbytes
            while self._cache_bytes > self._limit and len(self._cache) > 1:
                _, old = self._cache.popitem(last=False)
                self._cache_bytes -= old.nbytes

    def _decode(self, index: int) -> np.ndarray:
        if self._gen is None or self._gen_next != index:
            if self._gen is not None:
                self._gen.close()
            self._gen = iter_frames(self.video, index)
        try:
            img = next(self._gen)
        except StopIteration:
            self._gen = None
            raise HierfaceError(f"frame {index} of {self.video} could not be decoded") from None
        self._gen_next = index + 1
        return img

    def _loop(self) -> None:
        ahead: list[int] = []
        while True:
            with self._wake:
                while not self._stop and self._want is None and not ahead:
                    self._wake.wait()
                if self._stop:
                    break
                if self._want is not None:
                    target, self._want = self._want, None
                    ahead = [k for k in range(target + 1, min(target + 1 + self._read_ahead, self.n_frames))]
                    cached = target in self._cache
                    emit_for = target
                else:
                    target = ahead.pop(0)
                    cached = target in self._cache
                    emit_for = None
            keep_stream = emit_for is None and self._gen is not None and self._gen_next == target
            if cached and not keep_stream:
                if emit_for is not None:
                    self.frame_ready.emit(emit_for)
                continue
            try:
                img = self._decode(target)
            except (HierfaceError, OSError) as exc:
                self._gen = None
                ahead = []
                if emit_for is not None:
                    self.failed.emit(target, str(exc))
                continue
            self._put(target, img)
            if emit_for is not None:
                self.frame_ready.emit(target)
        if self._gen is not None:
            self._gen.close()
