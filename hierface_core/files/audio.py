"""Audio input and output: decode any recording to mono float32, write WAV.

WAV and Ogg files are read with soundfile (libsndfile). Anything else (flac, mp3,
m4a, and the audio track of video files: mp4, mpg, mkv, avi, ...), and any file
libsndfile refuses or fails on part-way, is decoded by the static ffmpeg that
imageio-ffmpeg bundles (started through :mod:`hierface_core.files.ffmpeg`, so it dies with
hierface), run as a subprocess that writes a 32-bit float WAV at the stream's own
sample rate and channel count to a pipe (its header gives the rate, so no separate
probe is needed; everything read from it is bounded). ffmpeg's error output goes
to a temporary file, read only when it fails: a pipe nobody drains would fill and
stall both processes. Only the first audio stream of a file is read; video frames
are never decoded (``-vn``). :func:`load_audio` is :class:`AudioStream` read to the end.

Every channel layout is mixed down to mono as the mean of its channels, whichever
decoder read it (ffmpeg's own ``-ac 1`` downmix would weight stereo by 0.707 each
and could exceed full scale). Samples are float32 in [-1, 1]: finite samples beyond
full scale are clipped, NaN or infinite ones are an :class:`~hierface_core.errors.AudioError`
(the file is damaged). A file shorter than its header promises (a WAV whose data
chunk runs past the end of the file, a FLAC or MP3 that decodes to fewer samples than
its STREAMINFO or Xing header count), or one ffmpeg reports damage in, is accepted
with an :class:`~hierface_core.errors.InputWarning`.

Samples keep the file's own rate; speech analysis resamples them
(:mod:`hierface_core.speech.resample`).
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import struct
import subprocess
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hierface_core.errors import AudioError, InputWarning
from hierface_core.files import ffmpeg as _ffmpeg
from hierface_core.files.store import atomic_path, atomic_step, regular_file_stat

#: Sample rates accepted from files, in Hz (inclusive).
MIN_RATE = 8000
MAX_RATE = 96000
#: Audio shorter than this (seconds) cannot give a single video frame of speech features.
MIN_DURATION_S = 0.04
#: File endings read with soundfile; everything else goes through ffmpeg. (FLAC is not among them:
#: libsndfile 1.2 returns uninitialised memory for some damaged FLAC files, different on every read.)
SOUNDFILE_SUFFIXES = frozenset({".wav", ".wave", ".ogg", ".oga"})
#: libsndfile formats handed to ffmpeg even under a WAV or Ogg name (see :meth:`AudioStream._open_soundfile`).
_FFMPEG_FORMATS = frozenset({"MP3", "MPEG", "FLAC"})


@dataclass(frozen=True)
class Audio:
    """Mono audio.

    Attributes
    ----------
    samples : ndarray, shape (n_samples,), float32
        Mono samples in [-1, 1].
    rate : int
        Sample rate in Hz.
    """

    samples: np.ndarray
    rate: int

    def __post_init__(self) -> None:
        samples = np.ascontiguousarray(self.samples, dtype=np.float32)
        if samples.ndim != 1:
            raise ValueError(f"Audio samples must be 1-D (mono), got shape {samples.shape}")
        rate = int(self.rate)
        if rate != self.rate or rate <= 0:
            raise ValueError(f"Audio rate must be a positive whole number of Hz, got {self.rate!r}")
        object.__setattr__(self, "samples", samples)
        object.__setattr__(self, "rate", rate)

    @property
    def n_samples(self) -> int:
        return int(self.samples.shape[0])

    @property
    def duration(self) -> float:
        """Length in seconds."""
        return self.n_samples / self.rate


# ----------------------------------------------------------------------------- decoding


def load_audio(path: str | os.PathLike) -> Audio:
    """Read the audio of a sound or video file as mono float32.

    The file is decoded exactly as :class:`AudioStream` decodes it (block by block,
    libsndfile first for WAV and Ogg, ffmpeg for the rest or when libsndfile
    fails), so both accept the same files, raise the same errors and warn alike.

    Parameters
    ----------
    path : str or path-like
        A WAV/Ogg file (read with soundfile) or any file ffmpeg can read
        (flac, mp3, m4a, mp4, mpg, mkv, ...: only the first audio stream is decoded).

    Returns
    -------
    Audio
        ``samples`` of shape (n_samples,) float32 in [-1, 1] at the file's own rate
        (finite samples beyond full scale are clipped).

    Raises
    ------
    AudioError
        The file is missing, is not audio, has no audio track, cannot be decoded,
        holds NaN or infinite samples, has a sample rate outside 8-96 kHz, or holds
        less than one 40 ms frame. (AudioError is an InputFileError.) ffmpeg's own
        output, when it failed, is in the error's ``details``.

    Warns
    -----
    InputWarning
        The file is accepted but shorter than its header promises (a truncated WAV,
        FLAC or MP3), or ffmpeg reported damage while decoding it.
    """
    with AudioStream(path, block_frames=1 << 18) as stream:
        blocks = list(stream.blocks())
        rate = stream.rate
    samples = np.concatenate(blocks) if blocks else np.zeros(0, dtype=np.float32)
    return _checked(Path(path), samples, rate)


def _check_rate(path: Path, rate: int) -> None:
    if not MIN_RATE <= rate <= MAX_RATE:
        raise AudioError(
            f"{path} has a sample rate of {rate} Hz; hierface reads {MIN_RATE // 1000}-{MAX_RATE // 1000} kHz. "
            f"Convert it first, e.g. 'ffmpeg -i {path.name} -ar 16000 out.wav'")


def _existing_file(path: str | os.PathLike) -> Path:
    """``path`` as a Path, or AudioError if it is missing, a folder, or not a regular file (a FIFO, a device)."""
    path = Path(path)
    regular_file_stat(path, AudioError, "audio or video file")
    return path


def _checked(path: Path, samples: np.ndarray, rate: int) -> Audio:
    """The decoded samples as an :class:`Audio`, or AudioError if they are too few."""
    _check_rate(path, rate)
    if samples.size == 0:
        raise AudioError(f"{path} holds no audio samples; give a recording with sound in it")
    min_samples = math.ceil(MIN_DURATION_S * rate - 1e-9)
    if samples.size < min_samples:
        raise AudioError(
            f"{path} is only {1000 * samples.size / rate:.1f} ms long; at least one "
            f"{1000 * MIN_DURATION_S:.0f} ms frame of audio is needed")
    return Audio(samples=np.ascontiguousarray(samples, dtype=np.float32), rate=int(rate))


def _to_mono(data: np.ndarray, path: Path, first: int, rate: int) -> np.ndarray:
    """Mean of the channels, clipped to [-1, 1]; AudioError at the first NaN or infinite sample.

    Parameters
    ----------
    data : ndarray, shape (n, channels), float32
    path : Path
        Named in the error.
    first : int
        Index in the whole file of the first row (for the time in the error).
    rate : int
        Sample rate in Hz.

    Returns
    -------
    ndarray, shape (n,), float32
        A new array (``data`` is not changed).
    """
    if data.shape[1] == 1:
        mono = np.array(data[:, 0], dtype=np.float32)
    else:
        with np.errstate(over="ignore", invalid="ignore"):
            mono = data.mean(axis=1, dtype=np.float32)
    finite = np.isfinite(mono)
    if not finite.all():
        bad = np.flatnonzero(~finite)
        rows_bad = ~np.isfinite(data[bad]).all(axis=1)
        if rows_bad.any():
            at = (first + int(bad[np.argmax(rows_bad)])) / max(rate, 1)
            raise AudioError(f"{path} holds NaN or infinite samples at {at:.2f} s; it is damaged "
                             "(export or record it again)")
        # Finite samples near float32's limit can overflow the float32 mean: redo those in float64.
        mono[bad] = np.clip(data[bad].astype(np.float64).mean(axis=1), -1.0, 1.0)
    np.clip(mono, -1.0, 1.0, out=mono)
    return mono


def _decode_command(path: Path) -> list[str]:
    """ffmpeg decoding the first audio stream of ``path`` to a float32 WAV on its standard output."""
    return [_ffmpeg.ffmpeg_exe(AudioError), "-hide_banner", "-nostdin", "-nostats", "-v", "error", "-i",
            _ffmpeg.input_url(path),
            "-map", "0:a:0", "-vn", "-sn", "-dn", "-f", "wav", "-acodec", "pcm_f32le", "pipe:1"]


def _ffmpeg_error(path: Path, log: str) -> AudioError:
    """The AudioError for an ffmpeg that failed reading ``path``: one line, ffmpeg's output in ``details``."""
    line, details = _ffmpeg.summarise(log)
    low = log.lower()
    if "matches no streams" in low:
        msg = f"{path} has no audio track; give a recording or video with sound"
    elif re.search(r"error opening input:.*invalid data found", low) or "could not find codec parameters" in low:
        msg = (f"cannot decode {path}: ffmpeg does not recognise it as audio or video "
               "(is the file damaged or of another kind?)")
    else:
        msg = (f"cannot decode the audio of {path} (ffmpeg: {line}); check that it is a sound or video file and not "
               "damaged")
    return AudioError(msg, details=details or None)


# ----------------------------------------------------------------------------- headers
#
# What a file's header promises, read from its first bytes (never more than
# HEADER_BYTES), so that a file shorter than its header says is reported instead of
# silently giving less audio.

#: Bytes of a file's start read to find what its header promises.
HEADER_BYTES = 64 * 1024
#: WAV data sizes at or above this are placeholders of recorders that streamed to a pipe
#: (as are 0 and 0xFFFFFFFF), not promises.
_WAV_PLACEHOLDER_FROM = 0x7FFFF000


@dataclass(frozen=True)
class _Promise:
    """What a header promises.

    Attributes
    ----------
    seconds : float
        Length the header promises.
    held_seconds : float or None
        Length the file's bytes can hold (WAV: known before decoding); None when only
        decoding tells (FLAC, MP3).
    n_samples : int
        Samples per channel promised (0 for WAV, judged by bytes instead).
    slack : int
        Samples the decoded length may fall short of ``n_samples`` without a warning
        (an MP3 decoder drops the encoder's delay and padding).
    streamed : bool
        A WAV whose data size is a streaming placeholder, with bytes after it
        (libsndfile reads a size of 0 as no samples; ffmpeg reads to the end).
    """

    seconds: float
    held_seconds: float | None = None
    n_samples: int = 0
    slack: int = 0
    streamed: bool = False


def _inspect_header(path: Path) -> tuple[_Promise | None, bool]:
    """What the header of a WAV, FLAC or MP3 file promises (None: another kind, or no promise), and
    whether the file is FLAC or MPEG audio by its first bytes (ffmpeg decodes those, whatever the name)."""
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            head = fh.read(HEADER_BYTES)
    except OSError:
        return None, False
    start = _id3_end(head)
    mpeg_or_flac = (head[start:start + 4] == b"fLaC" or start > 0
                    or (len(head) >= 2 and head[0] == 0xFF and head[1] & 0xE0 == 0xE0))
    try:
        if head[:4] == b"RIFF" and head[8:12] == b"WAVE":
            return _wav_promise(head, size), False
        if head[start:start + 4] == b"fLaC":
            return _flac_promise(head, start), True
        return _mp3_promise(head, start), mpeg_or_flac
    except (struct.error, IndexError, ValueError, ZeroDivisionError):
        return None, mpeg_or_flac


def _wav_promise(head: bytes, size: int) -> _Promise | None:
    """The data chunk of a RIFF WAVE: promised and held seconds when it declares more than the file has."""
    pos, byte_rate = 12, 0
    while pos + 8 <= len(head):
        cid = head[pos:pos + 4]
        n = struct.unpack_from("<I", head, pos + 4)[0]
        if cid == b"fmt " and n >= 16 and pos + 24 <= len(head):
            _tag, channels, rate, avg, align = struct.unpack_from("<HHIIH", head, pos + 8)
            byte_rate = avg or rate * align
        elif cid == b"data":
            held = max(size - (pos + 8), 0)
            if n == 0 or n >= _WAV_PLACEHOLDER_FROM:
                return _Promise(seconds=0.0, streamed=True) if held else None
            if n <= held or byte_rate <= 0:
                return None
            return _Promise(seconds=n / byte_rate, held_seconds=held / byte_rate)
        pos += 8 + n + (n & 1)
    return None


def _id3_end(head: bytes) -> int:
    """Offset after an ID3v2 tag at the start of ``head`` (0 when there is none)."""
    if head[:3] != b"ID3" or len(head) < 10:
        return 0
    size = 0
    for b in head[6:10]:
        if b & 0x80:
            return 0
        size = (size << 7) | b
    return 10 + size + (10 if head[5] & 0x10 else 0)


def _flac_promise(head: bytes, start: int) -> _Promise | None:
    """STREAMINFO's total samples (0 there means unknown)."""
    block = start + 4
    if head[block] & 0x7F != 0:           # the first metadata block must be STREAMINFO
        return None
    info = head[block + 4:block + 4 + 34]
    if len(info) < 34:
        return None
    bits = int.from_bytes(info[10:18], "big")
    rate = bits >> 44
    total = bits & ((1 << 36) - 1)
    if total == 0 or not MIN_RATE <= rate <= MAX_RATE:
        return None
    return _Promise(seconds=total / rate, n_samples=total, slack=max(1, rate // 1000))


#: MPEG audio sample rates by version bits (3: MPEG-1, 2: MPEG-2, 0: MPEG-2.5) and rate index.
_MP3_RATES = {3: (44100, 48000, 32000), 2: (22050, 24000, 16000), 0: (11025, 12000, 8000)}


def _mp3_promise(head: bytes, start: int) -> _Promise | None:
    """The frame count of an MP3's Xing/Info header (LAME and most encoders write one).

    Only the first frame header at ``start`` (after any ID3v2 tag) is looked at.
    """
    if start + 4 > len(head):
        return None
    b0, b1, b2, b3 = head[start:start + 4]
    version, layer = (b1 >> 3) & 3, (b1 >> 1) & 3
    if b0 != 0xFF or b1 & 0xE0 != 0xE0 or version == 1 or layer != 1 or (b2 >> 2) & 3 == 3 or b2 >> 4 in (0, 15):
        return None
    rate = _MP3_RATES[version][(b2 >> 2) & 3]
    mono = (b3 >> 6) & 3 == 3
    side = (17 if mono else 32) if version == 3 else (9 if mono else 17)
    at = start + 4 + side
    if head[at:at + 4] not in (b"Xing", b"Info"):
        return None
    flags = struct.unpack_from(">I", head, at + 4)[0]
    if not flags & 1:
        return None
    frames = struct.unpack_from(">I", head, at + 8)[0]
    per_frame = 1152 if version == 3 else 576
    total = frames * per_frame
    # A LAME-style tag after the optional fields gives the encoder's delay and padding,
    # which decoders drop (12 bits each, 21 bytes into the tag).
    tag = at + 12 + (4 if flags & 2 else 0) + (100 if flags & 4 else 0) + (4 if flags & 8 else 0)
    if head[tag:tag + 4] in (b"LAME", b"Lavc", b"Lavf", b"GOGO") and tag + 24 <= len(head):
        d = head[tag + 21:tag + 24]
        total -= min(((d[0] << 4) | (d[1] >> 4)) + (((d[1] & 0xF) << 8) | d[2]), total)
    if total <= 0:
        return None
    # Decoders also drop their own delay (529 samples) and may differ by a frame.
    return _Promise(seconds=total / rate, n_samples=total, slack=2 * per_frame)


def _truncation_message(path: Path, promised_s: float, held_s: float) -> str:
    """A WAV whose data chunk runs past the end of the file."""
    return (f"{path} is truncated: its header promises {promised_s:.1f} s of audio, the file holds "
            f"{held_s:.1f} s; the rest is missing (copy the file again from its source)")


def _shortfall_message(path: Path, promised_s: float, decoded_s: float) -> str:
    """A FLAC or MP3 that decodes to less than its header counts."""
    return (f"{path} is truncated or damaged: its header promises {promised_s:.1f} s of audio, only "
            f"{decoded_s:.1f} s could be decoded (copy the file again from its source)")


# ----------------------------------------------------------------------------- writing


def write_wav(path: str | os.PathLike, audio: Audio) -> None:
    """Write ``audio`` as a 16-bit PCM WAV file, atomically.

    Samples outside [-1, 1] are clipped. An existing file is replaced whole, or left
    untouched if writing fails.
    """
    import soundfile as sf

    samples = np.clip(np.asarray(audio.samples, dtype=np.float32), -1.0, 1.0)
    with atomic_path(path, suffix=".wav") as tmp:
        sf.write(str(tmp), samples, int(audio.rate), subtype="PCM_16", format="WAV")


# ----------------------------------------------------------------------------- streaming

#: Largest ``fmt `` chunk accepted from ffmpeg's WAV stream (its own are 18 or 40 bytes).
_MAX_FMT_BYTES = 1024
#: Other chunks of ffmpeg's WAV stream are skipped in pieces of this many bytes.
_SKIP_PIECE = 1 << 16
#: Most channels accepted.
MAX_CHANNELS = 64
#: Seconds to wait for an ffmpeg that has closed its output to exit.
_EXIT_WAIT_S = 30.0
_WAVE_FORMAT_IEEE_FLOAT = 3
_WAVE_FORMAT_EXTENSIBLE = 0xFFFE


class _EndOfStream(Exception):
    """ffmpeg's output ended inside its WAV header (ffmpeg failed: read its log)."""


def _read_stream_header(out, path: Path) -> tuple[int, int]:
    """Rate and channels from the WAV header ffmpeg writes to a pipe, leaving ``out`` at the samples.

    Everything read is bounded: a ``fmt `` chunk over :data:`_MAX_FMT_BYTES` is refused,
    other chunks are skipped :data:`_SKIP_PIECE` bytes at a time, whatever size they claim.

    Parameters
    ----------
    out : binary file
        ffmpeg's standard output.
    path : Path
        The file being decoded (named in errors).

    Returns
    -------
    rate : int
        Hz, within 8-96 kHz.
    channels : int
        1 to :data:`MAX_CHANNELS`.

    Raises
    ------
    _EndOfStream
        The output ended before the samples began.
    AudioError
        The header is not a 32-bit float WAV header, or its rate or channels are out of range.
    """
    def bad(why: str) -> AudioError:
        return AudioError(f"cannot decode the audio of {path}: ffmpeg's output is unusable ({why}); "
                          "check that it is a sound or video file and not damaged")

    head = out.read(12)
    if len(head) < 12:
        raise _EndOfStream
    if head[:4] != b"RIFF" or head[8:12] != b"WAVE":
        raise bad("not a WAV stream")
    fmt = None
    while True:
        chunk = out.read(8)
        if len(chunk) < 8:
            raise _EndOfStream
        cid, size = chunk[:4], struct.unpack("<I", chunk[4:])[0]
        if cid == b"data":
            break
        if cid == b"fmt ":
            if not 16 <= size <= _MAX_FMT_BYTES:
                raise bad(f"a format chunk of {size} bytes")
            fmt = out.read(size + (size & 1))
            if len(fmt) < size:
                raise _EndOfStream
            continue
        left = size + (size & 1)
        while left:
            piece = out.read(min(left, _SKIP_PIECE))
            if not piece:
                raise _EndOfStream
            left -= len(piece)
    if fmt is None:
        raise bad("no format chunk before the samples")
    tag, channels, rate, _avg, align, bits = struct.unpack_from("<HHIIHH", fmt)
    if tag == _WAVE_FORMAT_EXTENSIBLE and len(fmt) >= 26:
        tag = struct.unpack_from("<H", fmt, 24)[0]
    if tag != _WAVE_FORMAT_IEEE_FLOAT or bits != 32:
        raise bad(f"format {tag:#x} with {bits}-bit samples, not 32-bit float")
    if not 1 <= channels <= MAX_CHANNELS:
        raise bad(f"{channels} channels; hierface reads 1 to {MAX_CHANNELS}")
    if align != 4 * channels:
        raise bad(f"{align}-byte frames for {channels} channels")
    _check_rate(path, rate)
    return int(rate), int(channels)


class AudioStream:
    """Blocks of mono float32 samples of a sound or video file, decoded as they are read.

    Use as a context manager (it may hold an ffmpeg process)::

        with AudioStream(path) as stream:
            for block in stream.blocks():      # (n,) float32 in [-1, 1] at stream.rate
                ...

    Memory is one block, whatever the length of the file. WAV and Ogg files are read
    with libsndfile; anything else, or one libsndfile cannot open or fails on
    part-way (then ffmpeg carries on from where it stopped), is decoded by ffmpeg,
    whose error output goes to a temporary file (a pipe nobody reads could fill and
    stall both processes). The same inputs as :func:`load_audio` are accepted and the
    same errors raised (a file that holds less than one 40 ms frame is reported when
    the stream ends: see :meth:`check_length`).

    Parameters
    ----------
    path : str or path-like
    block_frames : int
        Frames per block (the last block may be shorter).

    Raises
    ------
    AudioError
        From ``__enter__`` (missing, undecodable, unsupported rate) and from
        :meth:`blocks` (NaN or infinite samples, decoding failing before any sample).

    Warns
    -----
    InputWarning
        A truncated WAV (on entering), a FLAC or MP3 shorter than its header promises,
        or ffmpeg reporting damage (when the blocks end).
    """

    def __init__(self, path: str | os.PathLike, *, block_frames: int = 1 << 16):
        self.path = Path(path)
        self.block_frames = int(block_frames)
        if self.block_frames < 1:
            raise ValueError(f"block_frames must be at least 1, got {block_frames!r}")
        self.rate = 0
        self.n_samples = 0
        self._proc: subprocess.Popen | None = None
        self._log = None
        self._sf = None
        self._sf_error: AudioError | None = None
        self._channels = 1
        self._promise: _Promise | None = None
        self._warned = False
        self._damage = ""
        self._started = False

    def __enter__(self) -> "AudioStream":
        path = _existing_file(self.path)
        try:
            self._promise, ffmpeg_kind = _inspect_header(path)
            if self._promise is not None and self._promise.held_seconds is not None:
                self._warn(_truncation_message(path, self._promise.seconds, self._promise.held_seconds))
            if path.suffix.lower() in SOUNDFILE_SUFFIXES and not ffmpeg_kind:
                self._open_soundfile()
            if self._sf is not None:
                self.rate, self._channels = int(self._sf.samplerate), int(self._sf.channels)
                _check_rate(path, self.rate)
                if not 1 <= self._channels <= MAX_CHANNELS:
                    raise AudioError(f"{path} has {self._channels} channels; hierface reads 1 to {MAX_CHANNELS}")
            else:
                self._open_ffmpeg()
        except BaseException:
            self.close()
            raise
        return self

    def _warn(self, message: str) -> None:
        self._warned = True
        warnings.warn(message, InputWarning, stacklevel=3)

    # -- libsndfile

    def _open_soundfile(self) -> None:
        import soundfile as sf

        try:
            self._sf = sf.SoundFile(str(self.path))
        except (sf.LibsndfileError, RuntimeError, TypeError, ValueError, OverflowError) as exc:
            self._sf = None
            self._sf_error = self._soundfile_error(exc)
            return
        if self._sf.format in _FFMPEG_FORMATS:
            # An MP3 or FLAC under a .wav name. On damaged files libsndfile's mpg123 gives NaN in some
            # reads and not in others, its FLAC decoder uninitialised memory; ffmpeg is deterministic.
            self._sf.close()
            self._sf = None

    def _soundfile_error(self, exc: Exception) -> AudioError:
        reason = " ".join(str(exc).split())[:200]
        return AudioError(f"cannot decode {self.path} as {self.path.suffix.lstrip('.').upper()} audio "
                          f"({reason}); check that it is a sound file and not damaged")

    def _soundfile_blocks(self):
        import soundfile as sf

        reader = self._sf.blocks(self.block_frames, dtype="float32", always_2d=True)
        failure = None
        while True:
            try:
                data = next(reader)
            except StopIteration:
                if self.n_samples or not (self._promise and self._promise.streamed):
                    return
                break        # a streamed WAV with a data size of 0: libsndfile sees no samples, ffmpeg reads on
            except (sf.LibsndfileError, RuntimeError, TypeError, ValueError, OverflowError) as exc:
                failure = self._soundfile_error(exc)
                break
            if data.shape[0]:
                yield self._mono(data)
        # libsndfile gave up part-way: ffmpeg decodes the rest.
        rate, channels, done = self.rate, self._channels, self.n_samples
        self._sf.close()
        self._sf = None
        self._sf_error = failure
        self._open_ffmpeg()
        if (self.rate, self._channels) != (rate, channels):
            raise failure or AudioError(f"{self.path} holds no audio samples libsndfile can read, and ffmpeg "
                                        "reads it differently; check that it is not damaged")
        yield from self._ffmpeg_blocks(skip=done)

    # -- ffmpeg

    def _open_ffmpeg(self) -> None:
        """Start ffmpeg and read its WAV header (rate, channels); AudioError if that fails."""
        self._log = tempfile.TemporaryFile()
        try:
            with atomic_step():    # a stop lands after the child is this reader's, which then stops it
                self._proc = _ffmpeg.popen(_decode_command(self.path), stdout=subprocess.PIPE, stderr=self._log)
        except OSError as exc:
            raise AudioError(f"could not run ffmpeg to read {self.path} ({exc}); "
                             "reinstall hierface's dependencies (pip install imageio-ffmpeg)") from None
        try:
            self.rate, self._channels = _read_stream_header(self._proc.stdout, self.path)
        except _EndOfStream:
            raise self._failure() from None

    def _stop_ffmpeg(self) -> int:
        """Close ffmpeg's output and wait for it (killing it after :data:`_EXIT_WAIT_S`); its exit code."""
        proc = self._proc
        with contextlib.suppress(OSError, ValueError):
            proc.stdout.close()
        try:
            return proc.wait(timeout=_EXIT_WAIT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            return proc.wait()

    def _failure(self) -> AudioError:
        """The error for an ffmpeg that produced nothing usable (libsndfile's, if it failed first)."""
        self._stop_ffmpeg()
        log = _ffmpeg.read_log(self._log)
        error = _ffmpeg_error(self.path, log)
        if self._sf_error is not None:
            return AudioError(str(self._sf_error), details=error.details)
        return error

    def _ffmpeg_blocks(self, skip: int = 0):
        width = 4 * self._channels
        out = self._proc.stdout
        decoded = 0
        while True:
            raw = out.read(self.block_frames * width)
            if not raw:
                break
            data = np.frombuffer(raw, dtype="<f4", count=len(raw) // width * self._channels)
            data = data.reshape(-1, self._channels)
            if skip > decoded:
                data = data[skip - decoded:]
            decoded += len(raw) // width
            if data.shape[0]:
                yield self._mono(data)
        rc = self._stop_ffmpeg()
        log = _ffmpeg.read_log(self._log)
        if rc != 0 and self.n_samples == 0:
            raise self._failure()
        line, _ = _ffmpeg.summarise(log)
        if rc != 0:
            self._damage = (f"ffmpeg stopped decoding {self.path} after {self.n_samples / self.rate:.1f} s "
                            f"({line}); the rest of its audio is missing")
        elif log.strip():
            self._damage = (f"ffmpeg reported damage in {self.path} ({line}); "
                            "parts of its audio may be missing or wrong")

    # -- blocks

    def blocks(self):
        """Mono float32 blocks, in order.

        Yields
        ------
        ndarray, shape (n,), float32
            The mean of the channels, clipped to [-1, 1]; ``1 <= n <= block_frames``.

        Raises
        ------
        AudioError
            A NaN or infinite sample (naming its time), or decoding failed before any sample.

        The stream is read once: a second call yields nothing.
        """
        if self._started:
            return
        self._started = True
        if self._sf is not None:
            yield from self._soundfile_blocks()
        elif self._proc is not None:
            yield from self._ffmpeg_blocks()
        else:
            return
        # One warning per file: a shortfall against the header says most, then ffmpeg's complaint.
        promise = self._promise
        if self._warned:
            return
        if promise is not None and promise.n_samples and self.n_samples < promise.n_samples - promise.slack:
            self._warn(_shortfall_message(self.path, promise.seconds, self.n_samples / self.rate))
        elif self._damage:
            self._warn(self._damage)

    def _mono(self, data: np.ndarray) -> np.ndarray:
        mono = _to_mono(data, self.path, self.n_samples, self.rate)
        self.n_samples += mono.size
        return mono

    def check_length(self) -> None:
        """Raise :class:`AudioError` if the stream held less than one 40 ms frame."""
        if self.n_samples == 0:
            raise AudioError(f"{self.path} holds no audio samples; give a recording with sound in it")
        if self.n_samples < math.ceil(MIN_DURATION_S * self.rate - 1e-9):
            raise AudioError(f"{self.path} is only {1000 * self.n_samples / self.rate:.1f} ms long; at least one "
                             f"{1000 * MIN_DURATION_S:.0f} ms frame of audio is needed")

    def close(self) -> None:
        """Close the file, kill ffmpeg if it still runs. Safe to call twice."""
        if self._sf is not None:
            self._sf.close()
            self._sf = None
        if self._proc is not None:
            proc, self._proc = self._proc, None
            if proc.poll() is None:
                with contextlib.suppress(OSError):
                    proc.kill()
            with contextlib.suppress(OSError, ValueError):
                proc.stdout.close()
            proc.wait()
        if self._log is not None:
            with contextlib.suppress(OSError):
                self._log.close()
            self._log = None

    def __exit__(self, *exc) -> None:
        self.close()
