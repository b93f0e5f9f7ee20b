"""Video input and output: probe, decode frames, write H.264 + AAC mp4 files.

Reading uses OpenCV (``cv2.VideoCapture``); writing pipes raw BGR frames to the
static ffmpeg bundled with imageio-ffmpeg (libx264, yuv420p, ``+faststart``) and
muxes the audio as AAC. OpenCV's own writer has no H.264 on this platform.

A folder of images (``*.png *.jpg *.jpeg *.bmp *.ppm``, in name order) is also a
"video", at an assumed :data:`IMAGE_FOLDER_FPS` frames per second.

Frames are ``(H, W, 3)`` uint8 BGR arrays, as OpenCV has them. Sizes are
``(width, height)``.

A video that decodes to fewer frames than its container promises (a damaged or
truncated file) is accepted with an :class:`~hierface_core.errors.InputWarning` from
:func:`probe_video`; a frame inside a requested range that fails to decode is a
:class:`~hierface_core.errors.VideoError` from :func:`iter_frames`. ffmpeg runs through
:mod:`hierface_core.files.ffmpeg` (it dies with hierface; its output goes to an error's
``details``).
"""

from __future__ import annotations

import contextlib
import functools
import os
import re
import struct
import subprocess
import tempfile
import warnings
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from hierface_core.checks import check_choice, check_fps, check_whole, is_whole_valued
from hierface_core.errors import ConfigError, InputFileError, InputWarning, VideoError
from hierface_core.files import ffmpeg as _ffmpeg
from hierface_core.files.outputs import WRITTEN_BY
from hierface_core.files.store import atomic_path, atomic_step, new_temp_file, regular_file_stat

__all__ = [
    "IMAGE_EXTENSIONS",
    "IMAGE_FOLDER_FPS",
    "VideoInfo",
    "VideoWriter",
    "X264_PRESETS",
    "iter_frames",
    "list_image_files",
    "probe_video",
    "read_frame",
]

#: Image files a folder-as-video may hold (case-insensitive).
IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".ppm")
#: Frame rate assumed for a folder of images.
IMAGE_FOLDER_FPS = 25.0
#: Containers whose frame count and seeking OpenCV gets right (they carry an index).
_INDEXED_CONTAINERS = (".mp4", ".m4v", ".mov")
#: libx264's speed presets, fastest first.
X264_PRESETS = ("ultrafast", "superfast", "veryfast", "faster", "fast", "medium", "slow", "slower", "veryslow",
                "placebo")
#: Largest frame side :class:`VideoWriter` accepts, pixels.
MAX_WRITE_SIDE = 8192
#: Seconds an ffmpeg inspecting a file may take (it reads the packets, never decodes them).
PROBE_TIMEOUT_S = 600.0


@dataclass(frozen=True)
class VideoInfo:
    """What :func:`probe_video` found.

    Attributes
    ----------
    n_frames : int
        Number of decodable frames.
    fps : float
        Frames per second.
    size : (int, int)
        ``(width, height)`` in pixels.
    has_audio : bool
        Whether the file has an audio stream (always False for an image folder).
    duration : float
        ``n_frames / fps``, seconds.
    """

    n_frames: int
    fps: float
    size: tuple[int, int]
    has_audio: bool
    duration: float


# --------------------------------------------------------------------------- probing

def list_image_files(folder: str | os.PathLike) -> list[Path]:
    """The image files of ``folder`` (see :data:`IMAGE_EXTENSIONS`) in name order."""
    folder = Path(folder)
    return sorted((p for p in folder.iterdir()
                   if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS),
                  key=lambda p: p.name)


def _image_size(path: Path) -> tuple[int, int] | None:
    """``(width, height)`` from an image file's header, without decoding it.

    Returns None for a header this reader does not understand (the caller then
    decodes the image).
    """
    try:
        with open(path, "rb") as fh:
            head = fh.read(32)
            if head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR":
                w, h = struct.unpack(">II", head[16:24])
                return int(w), int(h)
            if head[:2] == b"BM" and len(head) >= 26:
                w, h = struct.unpack("<ii", head[18:26])
                return int(w), abs(int(h))
            if head[:2] in (b"P3", b"P6", b"P2", b"P5"):
                fh.seek(0)
                text = fh.read(256)
                tokens: list[bytes] = []
                for line in text.split(b"\n"):
                    line = line.split(b"#")[0]
                    tokens += line.split()
                    if len(tokens) >= 3:
                        break
                return int(tokens[1]), int(tokens[2])
            if head[:2] == b"\xff\xd8":
                fh.seek(2)
                while True:
                    marker = fh.read(2)
                    if len(marker) < 2 or marker[0] != 0xFF:
                        return None
                    code = marker[1]
                    if code in (0xD8, 0x01) or 0xD0 <= code <= 0xD7:
                        continue
                    seg_len = struct.unpack(">H", fh.read(2))[0]
                    if code in (0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7,
                                0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF):
                        h, w = struct.unpack(">xHH", fh.read(5))
                        return int(w), int(h)
                    fh.seek(seg_len - 2, 1)
    except (OSError, struct.error, ValueError, IndexError):
        return None
    return None


def _folder_info(folder: Path) -> tuple[VideoInfo, list[Path]]:
    files = list_image_files(folder)
    if not files:
        raise VideoError(
            f"{folder} holds no images ({', '.join(IMAGE_EXTENSIONS)}); "
            "choose a video file or a folder of frame images"
        )
    size0 = None
    for f in files:
        size = _image_size(f)
        if size is None:
            img = cv2.imread(str(f), cv2.IMREAD_COLOR)
            if img is None:
                raise VideoError(f"not a video hierface can decode: image {f} cannot be read")
            size = (img.shape[1], img.shape[0])
        if size0 is None:
            size0 = size
        elif size != size0:
            raise VideoError(
                f"{f.name} is {size[0]}x{size[1]} but the first image of {folder} is "
                f"{size0[0]}x{size0[1]}; every frame of an image folder must have the same size"
            )
    n = len(files)
    return VideoInfo(n, IMAGE_FOLDER_FPS, size0, False, n / IMAGE_FOLDER_FPS), files


def _ffmpeg_stream_report(path: Path, packets: bool = False) -> tuple[str, str]:
    """ffmpeg's ``-i`` report (its standard error) for ``path``, and optionally its video packets.

    With ``packets`` the first video stream is also copied (not decoded) to ffmpeg's
    ``framecrc`` listing, one line per packet (``stream, dts, pts, duration, size, crc``
    after ``#tb`` time-base lines): what the container holds, read in about the time it
    takes to read the file. Returns ``(report, listing)``; the listing is "" without
    ``packets`` or when ffmpeg finds no video stream.
    """
    cmd = [_ffmpeg.ffmpeg_exe(VideoError), "-hide_banner", "-nostdin", "-nostats", "-i", _ffmpeg.input_url(path)]
    if packets:
        cmd += ["-map", "0:v:0", "-c", "copy", "-f", "framecrc", "pipe:1"]
    with tempfile.TemporaryFile() as log:
        try:
            proc = _ffmpeg.run(cmd, timeout=PROBE_TIMEOUT_S, stdout=subprocess.PIPE if packets else subprocess.DEVNULL,
                               stderr=log)
        except OSError as exc:
            raise VideoError(f"cannot run ffmpeg to inspect {path}: {exc}") from None
        except subprocess.TimeoutExpired:
            raise VideoError(f"ffmpeg took over {PROBE_TIMEOUT_S:.0f} s to inspect {path}; "
                             "is it on a slow or stalled drive?") from None
        report = _ffmpeg.read_log(log)
    listing = proc.stdout.decode("ascii", "replace") if packets and proc.returncode == 0 else ""
    return report, listing


_AUDIO_RE = re.compile(r"^\s*Stream #\d+:\d+.*?: Audio:", re.MULTILINE)
_DURATION_RE = re.compile(r"Duration:\s*(\d+):(\d+):(\d+(?:\.\d+)?)")
#: FFmpeg's AV_NOPTS_VALUE: a packet without a time stamp.
_NO_TIMESTAMP = -(1 << 63)
_TB_RE = re.compile(r"^#tb 0: (\d+)/(\d+)\s*$", re.MULTILINE)


def _packet_promise(listing: str, fps: float) -> tuple[int, int] | None:
    """Frames the container's timeline promises, and the first index where packets are missing.

    From a ``framecrc`` listing of the video packets (see :func:`_ffmpeg_stream_report`):
    the span from the first to the last decoding time stamp (MPEG-PS leaves most
    presentation times unset) at ``fps``, plus one, and the first frame after the
    widest gap between packets if it exceeds 1.5 frame intervals (else the packet
    count: frames are missing at the end). None when the listing has no usable time
    base or packets.
    """
    m = _TB_RE.search(listing)
    if not m or not (np.isfinite(fps) and fps > 0):
        return None
    num, den = int(m.group(1)), int(m.group(2))
    if num <= 0 or den <= 0:
        return None
    dts = []
    for line in listing.splitlines():
        if line.startswith("#"):
            continue
        parts = line.split(",")
        if len(parts) >= 3 and parts[0].strip() == "0":
            with contextlib.suppress(ValueError):
                value = int(parts[1])
                if value != _NO_TIMESTAMP:
                    dts.append(value)
    if not dts:
        return None
    t = np.sort(np.asarray(dts, dtype=np.float64)) * (num / den)      # seconds
    step = 1.0 / fps
    promised = int(round((t[-1] - t[0]) / step)) + 1
    gaps = np.diff(t)
    widest = int(np.argmax(gaps)) if gaps.size else 0
    first_missing = widest + 1 if gaps.size and gaps[widest] > 1.5 * step else len(t)
    return promised, first_missing


def _shortfall_message(p: Path, decoded: int, promised: int, first_missing: int) -> str | None:
    """The warning for a video that decodes to fewer frames than promised (None: close enough)."""
    # Clean files of every container tried (mpg, ts, avi, mkv, webm, flv) were within one frame.
    if promised - decoded <= max(1, promised // 1000):
        return None
    first = min(first_missing, decoded)
    return (f"{p} decoded {decoded} of the {promised} frames its header promises; frames from {first} on "
            "are missing or damaged (re-encode it or copy it again: ffmpeg -i IN -c:v libx264 OUT.mp4)")


def _decode_count(path: Path) -> int:
    cap = cv2.VideoCapture(str(path))
    try:
        n = 0
        while cap.grab():
            n += 1
        return n
    finally:
        cap.release()


def _open_capture(path: Path) -> cv2.VideoCapture:
    regular_file_stat(path, VideoError, "video")   # a FIFO would block the open, a device never end
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        cap.release()
        raise VideoError(
            f"not a video hierface can decode: {path} (OpenCV could not open it: it is not a "
            "video, or its codec is unsupported; convert it with ffmpeg -i IN -c:v libx264 OUT.mp4)"
        )
    return cap


@functools.lru_cache(maxsize=64)
def _probe_cached(path: str, mtime_ns: int, size_bytes: int) -> tuple[VideoInfo, str | None]:
    """VideoInfo of a video file and the warning to give about it (None if it is whole)."""
    p = Path(path)
    cap = _open_capture(p)
    try:
        fps = float(cap.get(cv2.CAP_PROP_FPS))
        w = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        h = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        count = int(round(cap.get(cv2.CAP_PROP_FRAME_COUNT)))
        ok = cap.grab()
    finally:
        cap.release()
    if not ok or w <= 0 or h <= 0:
        raise VideoError(
            f"not a video hierface can decode: {p} (no decodable video frame; "
            "it may be audio-only, truncated or in an unsupported codec)"
        )
    if not (np.isfinite(fps) and fps > 0):
        raise VideoError(f"{p} has no usable frame rate; re-encode it with a fixed rate (ffmpeg -r 25)")
    indexed = p.suffix.lower() in _INDEXED_CONTAINERS and count > 0
    report, listing = _ffmpeg_stream_report(p, packets=not indexed)
    has_audio = bool(_AUDIO_RE.search(report))
    trusted = indexed
    if trusted:
        m = _DURATION_RE.search(report)
        if m:
            dur = int(m.group(1)) * 3600 + int(m.group(2)) * 60 + float(m.group(3))
            # The container's duration may include a longer audio track: only a count
            # *above* what the duration allows is suspicious.
            trusted = count <= dur * fps + 1.5
    if trusted:
        # An index is exact; a frame that then fails to decode is iter_frames' VideoError.
        return VideoInfo(count, fps, (w, h), has_audio, count / fps), None
    if indexed:
        # An index whose count the duration does not allow: judge by the packets instead.
        listing = _ffmpeg_stream_report(p, packets=True)[1]
    n = _decode_count(p)
    if n <= 0:
        raise VideoError(f"not a video hierface can decode: {p} (no frames could be decoded)")
    promise = _packet_promise(listing, fps) if listing else None
    warning = _shortfall_message(p, n, *promise) if promise else None
    return VideoInfo(n, fps, (w, h), has_audio, n / fps), warning


def probe_video(path: str | os.PathLike) -> VideoInfo:
    """Frame count, frame rate, size and audio presence of a video or image folder.

    Parameters
    ----------
    path : path-like
        A video file, or a folder of images read in name order at 25 fps.

    Returns
    -------
    VideoInfo
        ``n_frames`` is the number of frames that decode.

    Raises
    ------
    InputFileError
        If ``path`` does not exist.
    VideoError
        If it cannot be decoded, or an image folder's images differ in size.

    Warns
    -----
    InputWarning
        A file without an index (mpg, ts, mkv, ...; decoded to count) decodes to fewer
        frames than its packets' timeline promises (a damaged middle, a truncated end),
        on every call. Files with an index (mp4, mov) report a frame that fails to
        decode from :func:`iter_frames` instead.
    """
    info, warning = _probe(path)
    if warning:
        warnings.warn(warning, InputWarning, stacklevel=2)
    return info


def _probe(path: str | os.PathLike) -> tuple[VideoInfo, str | None]:
    """:func:`probe_video` without the warning: (info, warning text or None)."""
    p = Path(path)
    if not p.exists():
        raise InputFileError(f"video not found: {p}")
    if p.is_dir():
        return _folder_info(p)[0], None
    st = regular_file_stat(p, VideoError, "video")   # before anything opens it: a FIFO would block for ever
    return _probe_cached(str(p.resolve()), st.st_mtime_ns, st.st_size)


# --------------------------------------------------------------------------- reading

def _check_range(start: int, stop: int | None, n: int, p: Path) -> tuple[int, int]:
    if start < 0 or start >= n:
        raise VideoError(f"start frame {start} is outside {p.name}, which has frames 0-{n - 1}")
    stop = n if stop is None else min(int(stop), n)
    return int(start), stop


def iter_frames(path: str | os.PathLike, start: int = 0, stop: int | None = None
                ) -> Iterator[np.ndarray]:
    """Decode frames ``start`` (inclusive) to ``stop`` (exclusive) of a video or image folder.

    Parameters
    ----------
    path : path-like
        A video file or a folder of images.
    start, stop : int
        Frame range; ``stop=None`` (or beyond the end) reads to the last frame.

    Yields
    ------
    frame : ndarray, shape (H, W, 3), uint8
        BGR.

    Raises
    ------
    InputFileError, VideoError
        A frame that fails to decode raises VideoError naming its index.
    """
    p = Path(path)
    if not p.exists():
        raise InputFileError(f"video not found: {p}")
    if p.is_dir():
        info, files = _folder_info(p)
        start, stop = _check_range(start, stop, info.n_frames, p)
        w, h = info.size
        for i in range(start, stop):
            img = cv2.imread(str(files[i]), cv2.IMREAD_COLOR)
            if img is None:
                raise VideoError(f"frame {i} ({files[i].name}) of {p} could not be decoded")
            if (img.shape[1], img.shape[0]) != (w, h):
                raise VideoError(
                    f"{files[i].name} is {img.shape[1]}x{img.shape[0]} but the other frames are {w}x{h}")
            yield img
        return
    info = _probe(p)[0]      # probe_video warns about a shortened file; iterating does not repeat it
    start, stop = _check_range(start, stop, info.n_frames, p)
    cap = _open_capture(p)
    try:
        seeked = False
        if start > 0 and p.suffix.lower() in _INDEXED_CONTAINERS:
            cap.set(cv2.CAP_PROP_POS_FRAMES, start)
            seeked = int(round(cap.get(cv2.CAP_PROP_POS_FRAMES))) == start
            if not seeked:
                cap.release()
                cap = _open_capture(p)
        if not seeked:
            # Containers without an index (mpg, ts, ...) seek inexactly: decode up to start.
            for i in range(start):
                if not cap.grab():
                    raise VideoError(f"frame {i} of {p} could not be decoded (the file may be truncated)")
        for i in range(start, stop):
            ok, frame = cap.read()
            if not ok or frame is None:
                raise VideoError(
                    f"frame {i} of {p} could not be decoded (the video has {info.n_frames} frames; "
                    "the file may be truncated or damaged)"
                )
            if frame.ndim == 2:
                frame = cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
            yield frame
    finally:
        cap.release()


def read_frame(path: str | os.PathLike, index: int) -> np.ndarray:
    """Decode one frame, ``(H, W, 3)`` uint8 BGR (see :func:`iter_frames`)."""
    for frame in iter_frames(path, index, index + 1):
        return frame
    raise VideoError(f"frame {index} of {path} could not be decoded")


# --------------------------------------------------------------------------- writing

_BITRATE_RE = re.compile(r"^[1-9][0-9]{0,6}(\.[0-9]+)?[kKM]?$")


def _checked_size(size) -> tuple[int, int]:
    """``(width, height)`` as ints, or ConfigError unless both are whole numbers in 1..MAX_WRITE_SIDE."""
    try:
        w, h = size
    except (TypeError, ValueError):
        raise ConfigError(f"the frame size must be (width, height), got {size!r}") from None
    if not (is_whole_valued(w) and is_whole_valued(h) and 1 <= w <= MAX_WRITE_SIDE and 1 <= h <= MAX_WRITE_SIDE):
        raise ConfigError(f"the frame size must be (width, height) in whole pixels from 1 to {MAX_WRITE_SIDE}, "
                          f"got {tuple(size)!r}")
    return int(w), int(h)


def _write_wav16(path: Path, samples: np.ndarray, rate: int) -> None:
    import soundfile as sf
    x = np.asarray(samples, dtype=np.float32)
    if x.ndim == 2 and x.shape[1] > x.shape[0]:
        x = x.T  # (channels, n) -> (n, channels)
    sf.write(str(path), np.clip(x, -1.0, 1.0), int(rate), subtype="PCM_16", format="WAV")


class VideoWriter:
    """Write an H.264 mp4 (with optional AAC audio), atomically.

    Use as a context manager::

        with VideoWriter("out.mp4", fps=25, size=(256, 256), audio=(samples, 22050)) as vw:
            for frame in frames:
                vw.write(frame)

    The file is encoded into a temporary file beside ``path`` and moved into place
    only when the ``with`` block ends without an exception; otherwise ffmpeg is
    killed, the temporary files are removed and an existing ``path`` is untouched.

    Parameters
    ----------
    path : path-like
        Output ``.mp4``.
    fps : float
        Frame rate.
    size : (int, int)
        ``(width, height)`` of the frames. Odd dimensions are padded by one pixel
        (libx264's yuv420p needs even ones) with the edge pixels repeated.
    audio : (ndarray, int), Audio or None
        ``(samples, rate)`` (or an object with ``.samples`` and ``.rate``): float32
        samples in [-1, 1], shape ``(n,)`` or ``(n, channels)``; muxed as AAC. Never cut to the video's length:
        the caller writes one frame per ``1/fps`` seconds of audio.
    audio_file : (path, start_s, duration_s) or None
        Instead of samples: mux that stretch of the first audio stream of a file
        (mixed to mono, AAC), read by ffmpeg itself, so long audio never sits in memory.
    crf : int
        libx264 constant rate factor, 0..51 (lower is better quality, bigger files).
    preset : str
        libx264 speed preset, one of :data:`X264_PRESETS`.
    audio_bitrate : str
        AAC bit rate, e.g. ``"128k"``.

    Raises
    ------
    ConfigError
        From the constructor: a side outside 1..8192, a frame rate that is not a
        positive finite number up to 1000, ``crf`` outside 0..51, an unknown preset or a
        malformed bit rate.
    VideoError
        If ffmpeg fails (one line; ffmpeg's output is in the error's ``details``) or a
        frame has the wrong size or type.
    """

    def __init__(self, path: str | os.PathLike, *, fps: float,
                 size: tuple[int, int] = (256, 256), audio: tuple[np.ndarray, int] | None = None,
                 audio_file: tuple[str | os.PathLike, float, float] | None = None,
                 crf: int = 20, preset: str = "veryfast", audio_bitrate: str = "128k") -> None:
        self.path = Path(path)
        self.fps = check_fps("the frame rate", fps)
        self.size = _checked_size(size)
        w, h = self.size
        if audio is not None and audio_file is not None:
            raise ValueError("give audio samples or an audio file, not both")
        self.audio = audio
        self.audio_file = audio_file
        self.crf = check_whole("the libx264 quality (crf)", crf, 0, 51, float_ok=True)
        self.preset = check_choice("the libx264 preset", preset, X264_PRESETS)
        if not (isinstance(audio_bitrate, str) and _BITRATE_RE.match(audio_bitrate)):
            raise ConfigError(f"the AAC bit rate must be a number of bits per second such as '128k', "
                              f"got {audio_bitrate!r}")
        self.audio_bitrate = audio_bitrate
        self.n_written = 0
        self._frame_shape = (h, w, 3)
        self._proc: subprocess.Popen | None = None
        self._stack: contextlib.ExitStack | None = None
        self._stderr = None
        self._tmp_video: Path | None = None

    # -- lifecycle
    def __enter__(self) -> "VideoWriter":
        stack = contextlib.ExitStack()
        try:
            self._tmp_video = stack.enter_context(atomic_path(self.path, suffix=".mp4"))
            cmd = [_ffmpeg.ffmpeg_exe(VideoError), "-hide_banner", "-nostdin", "-nostats", "-loglevel", "error", "-y",
                   "-f", "rawvideo", "-pix_fmt", "bgr24", "-s", f"{self.size[0]}x{self.size[1]}",
                   "-r", str(Fraction(self.fps).limit_denominator(1001)), "-i", "pipe:0"]
            if self.audio is not None:
                if hasattr(self.audio, "samples") and hasattr(self.audio, "rate"):
                    samples, rate = self.audio.samples, self.audio.rate   # an audio.Audio
                else:
                    samples, rate = self.audio
                wav_path = new_temp_file(self._tmp_video.parent, ".wav")
                stack.callback(lambda: wav_path.unlink(missing_ok=True))
                _write_wav16(wav_path, samples, rate)
                cmd += ["-i", str(wav_path), "-map", "0:v:0", "-map", "1:a:0",
                        "-c:a", "aac", "-b:a", self.audio_bitrate]
            elif self.audio_file is not None:
                src, start, duration = self.audio_file
                cmd += ["-ss", f"{float(start):.6f}", "-t", f"{float(duration):.6f}",
                        "-i", "file:" + os.fspath(Path(src).absolute()), "-map", "0:v:0", "-map", "1:a:0",
                        "-ac", "1", "-c:a", "aac", "-b:a", self.audio_bitrate]
            w, h = self.size
            if w % 2 or h % 2:
                cmd += ["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2:0:0,fillborders=right=%d:bottom=%d:mode=smear"
                        % (w % 2, h % 2)]
            cmd += ["-c:v", "libx264", "-preset", self.preset, "-crf", str(self.crf),
                    "-pix_fmt", "yuv420p", "-metadata", f"comment={WRITTEN_BY}", "-movflags", "+faststart", "-f", "mp4",
                    str(self._tmp_video)]
            self._stderr = stack.enter_context(tempfile.TemporaryFile())
            stack.callback(self._kill)        # before it starts: ffmpeg is stopped before its output goes
            try:
                with atomic_step():   # a stop lands after the child is this writer's (its _kill stops it)
                    self._proc = _ffmpeg.popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                               stderr=self._stderr)
            except OSError as exc:
                raise VideoError(f"cannot start ffmpeg to write {self.path}: {exc}; "
                                 "reinstall hierface's dependencies (pip install imageio-ffmpeg)") from None
        except BaseException as err:
            # The stack is left as on an error (ExitStack.close() would be a success: the empty
            # temporary moved over the output), so atomic_path removes the temporary.
            stack.__exit__(type(err), err, err.__traceback__)   # nothing in it swallows an error
            raise
        self._stack = stack
        return self

    def _kill(self) -> None:
        proc = self._proc
        if proc is None:
            return
        if proc.poll() is None:
            with contextlib.suppress(OSError):
                proc.kill()
        with contextlib.suppress(OSError, ValueError):
            if proc.stdin:
                proc.stdin.close()
        with contextlib.suppress(Exception):
            proc.wait(timeout=10)

    def _ffmpeg_error(self, what: str) -> VideoError:
        """``what`` plus ffmpeg's first cause, in one line; ffmpeg's whole output in ``details``."""
        log = _ffmpeg.read_log(self._stderr) if self._stderr is not None else ""
        line, details = _ffmpeg.summarise(log)
        return VideoError(f"{what} ({line}); check the output folder's free space and the audio input",
                          details=details or None)

    def __exit__(self, exc_type, exc, tb) -> bool:
        stack, self._stack = self._stack, None
        if stack is None:
            return False
        if exc_type is not None:
            # ffmpeg is killed first, then atomic_path removes the temporary file.
            self._kill()
            stack.__exit__(exc_type, exc, tb)
            return False
        try:
            self._finish()
        except BaseException as err:
            self._kill()
            if not stack.__exit__(type(err), err, err.__traceback__):
                raise
            return False
        stack.close()
        return False

    def _finish(self) -> None:
        proc = self._proc
        assert proc is not None
        if self.n_written == 0:
            raise VideoError(f"no frames were written to {self.path}; nothing to encode")
        with contextlib.suppress(BrokenPipeError, OSError):
            proc.stdin.close()
        rc = proc.wait()
        if rc != 0:
            raise self._ffmpeg_error(f"ffmpeg failed writing {self.path} (exit {rc})")

    # -- frames
    def write(self, frame: np.ndarray) -> None:
        """Append one frame, ``(H, W, 3)`` uint8 BGR of the writer's ``size``."""
        if self._proc is None or self._stack is None:
            raise VideoError("VideoWriter.write called outside its 'with' block")
        if frame.shape != self._frame_shape or frame.dtype != np.uint8:
            raise VideoError(
                f"frame {self.n_written} is {frame.dtype} {frame.shape}; this writer takes uint8 "
                f"{self._frame_shape} (H, W, 3) BGR frames"
            )
        if not frame.flags.c_contiguous:
            frame = np.ascontiguousarray(frame)
        try:
            self._proc.stdin.write(memoryview(frame).cast("B"))
        except (BrokenPipeError, OSError, ValueError):
            self._proc.wait()
            raise self._ffmpeg_error(f"ffmpeg stopped while writing {self.path} "
                                     f"(exit {self._proc.returncode})") from None
        self.n_written += 1
