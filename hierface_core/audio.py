"""Audio input and output: decode any recording to mono float32, resample, write WAV.

WAV, FLAC and Ogg files are read with soundfile (libsndfile). Anything else (mp3,
m4a, and the audio track of video files: mp4, mpg, mkv, avi, ...) is decoded by the
static ffmpeg that imageio-ffmpeg bundles, run as a subprocess that writes a
32-bit float WAV at the stream's own sample rate and channel count to a pipe (its
header gives the rate, so no separate probe is needed). Only the first
audio stream of a file is read; video frames are never decoded (``-vn``).

Every channel layout is mixed down to mono as the mean of its channels, whichever
decoder read it (ffmpeg's own ``-ac 1`` downmix would weight stereo by 0.707 each
and could exceed full scale). Samples are float32 in [-1, 1].

Resampling is polyphase filtering in numpy (:func:`polyphase_resample`, with Kaiser
designs from :func:`kaiser_order` and :func:`kaiser_lowpass`): the numbers of
``scipy.signal.resample_poly``, ``kaiserord`` and ``firwin``, without importing
scipy.signal, which costs about 0.9 s of start-up with scipy 1.17.
"""

from __future__ import annotations

import functools
import io
import math
import os
import subprocess
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np

from .errors import AudioError
from .store import atomic_path

#: Sample rates accepted from files, in Hz (inclusive).
MIN_RATE = 8000
MAX_RATE = 96000
#: Audio shorter than this (seconds) cannot give a single video frame of speech features.
MIN_DURATION_S = 0.04
#: File endings read with soundfile; everything else goes through ffmpeg.
SOUNDFILE_SUFFIXES = frozenset({".wav", ".wave", ".flac", ".ogg", ".oga"})
#: Largest numerator or denominator of the up/down resampling ratio.
MAX_RESAMPLE_FACTOR = 1000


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

    Parameters
    ----------
    path : str or path-like
        A WAV/FLAC/Ogg file (read with soundfile) or any file ffmpeg can read
        (mp3, m4a, mp4, mpg, mkv, ...: only the first audio stream is decoded).

    Returns
    -------
    Audio
        ``samples`` of shape (n_samples,) float32 in [-1, 1] at the file's own rate.

    Raises
    ------
    AudioError
        The file is missing, is not audio, has no audio track, cannot be decoded,
        has a sample rate outside 8-96 kHz, or holds less than one 40 ms frame.
        (AudioError is an InputFileError.)
    """
    path = _existing_file(path)
    if path.suffix.lower() in SOUNDFILE_SUFFIXES:
        try:
            samples, rate = _read_soundfile(path)
        except AudioError as sf_error:
            # A .wav or .ogg libsndfile cannot read (an odd codec inside): let ffmpeg try.
            try:
                samples, rate = _read_ffmpeg(path)
            except AudioError:
                raise sf_error from None
    else:
        samples, rate = _read_ffmpeg(path)
    return _checked(path, samples, rate)


def _check_rate(path: Path, rate: int) -> None:
    if not MIN_RATE <= rate <= MAX_RATE:
        raise AudioError(
            f"{path} has a sample rate of {rate} Hz; hierface reads {MIN_RATE // 1000}-{MAX_RATE // 1000} kHz. "
            f"Convert it first, e.g. 'ffmpeg -i {path.name} -ar 16000 out.wav'")


def _existing_file(path: str | os.PathLike) -> Path:
    """``path`` as a Path, or AudioError if it is missing or a folder."""
    path = Path(path)
    if not path.exists():
        raise AudioError(f"audio file not found: {path}. Check the path and name")
    if path.is_dir():
        raise AudioError(f"{path} is a folder; give an audio or video file")
    return path


def _checked(path: Path, samples: np.ndarray, rate: int) -> Audio:
    _check_rate(path, rate)
    if samples.size == 0:
        raise AudioError(f"{path} holds no audio samples; give a recording with sound in it")
    samples = np.asarray(samples, dtype=np.float32)
    if not np.isfinite(samples).all():
        samples = np.nan_to_num(samples, nan=0.0, posinf=1.0, neginf=-1.0)
    samples = np.clip(samples, -1.0, 1.0, out=samples)
    min_samples = math.ceil(MIN_DURATION_S * rate - 1e-9)
    if samples.size < min_samples:
        raise AudioError(
            f"{path} is only {1000 * samples.size / rate:.1f} ms long; at least one "
            f"{1000 * MIN_DURATION_S:.0f} ms frame of audio is needed")
    return Audio(samples=np.ascontiguousarray(samples), rate=int(rate))


def _read_soundfile(path: Path) -> tuple[np.ndarray, int]:
    import soundfile as sf

    try:
        data, rate = sf.read(str(path), dtype="float32", always_2d=True)
    except (sf.LibsndfileError, RuntimeError, TypeError, ValueError) as exc:
        raise AudioError(f"cannot decode {path} as {path.suffix.lstrip('.').upper()} audio ({exc}); "
                         "check that it is a sound file and not damaged") from None
    mono = data[:, 0] if data.shape[1] == 1 else data.mean(axis=1, dtype=np.float32)
    return np.ascontiguousarray(mono, dtype=np.float32), int(rate)


def ffmpeg_exe() -> str:
    """Path of the bundled ffmpeg executable.

    Raises
    ------
    AudioError
        imageio-ffmpeg has no ffmpeg for this platform.
    """
    try:
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError) as exc:  # pragma: no cover - depends on the install
        raise AudioError(f"ffmpeg is not available ({exc}); reinstall hierface or use a WAV file") from None


def _read_ffmpeg(path: Path) -> tuple[np.ndarray, int]:
    """Decode the first audio stream with ffmpeg to a float32 WAV on a pipe, mix to mono.

    ffmpeg keeps the stream's own rate and channels; the WAV header it writes gives
    both, so no separate probe run is needed.
    """
    import soundfile as sf

    exe = ffmpeg_exe()
    cmd = [exe, "-hide_banner", "-nostdin", "-v", "error", "-i", _ffmpeg_url(path),
           "-map", "0:a:0", "-vn", "-sn", "-dn", "-f", "wav", "-acodec", "pcm_f32le", "pipe:1"]
    try:
        proc = subprocess.run(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, check=False)
    except OSError as exc:
        raise AudioError(f"could not run ffmpeg to read {path} ({exc})") from None
    err = proc.stderr.decode("utf-8", "replace")
    if proc.returncode != 0:
        if "matches no streams" in err:
            raise AudioError(f"{path} has no audio track; give a recording or video with sound")
        if "Invalid data found" in err or "could not find codec parameters" in err.lower():
            raise AudioError(f"cannot decode {path}: ffmpeg does not recognise it as audio or video "
                             "(is the file damaged or of another kind?)")
        raise AudioError(f"cannot decode the audio of {path}: {_last_line(err)}")
    try:
        data, rate = sf.read(io.BytesIO(proc.stdout), dtype="float32", always_2d=True)
    except (sf.LibsndfileError, RuntimeError, ValueError) as exc:
        raise AudioError(f"the audio track of {path} decoded to no usable samples ({exc}); "
                         "the file may be truncated") from None
    _check_rate(path, int(rate))
    mono = data[:, 0] if data.shape[1] == 1 else data.mean(axis=1, dtype=np.float32)
    return np.ascontiguousarray(mono, dtype=np.float32), int(rate)


def _ffmpeg_url(path: Path) -> str:
    # Absolute and with the file: protocol, so names starting with '-' or holding ':' are read as files.
    return "file:" + os.fspath(path.absolute())


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1] if lines else "no message"


# ----------------------------------------------------------------------------- resampling


def resample_ratio(rate_in: float, rate_out: float) -> tuple[int, int]:
    """The ``(up, down)`` factors used to go from ``rate_in`` to ``rate_out``.

    Exact for rates whose reduced ratio has terms up to :data:`MAX_RESAMPLE_FACTOR`
    (44100 to 16000 is 160/441); otherwise the nearest fraction with a denominator up
    to that bound (44101 Hz to 16000 Hz: 3.6 parts per million, 0.2 ms a minute).
    """
    if not (rate_in > 0 and rate_out > 0):
        raise ValueError(f"sample rates must be positive, got {rate_in} and {rate_out}")
    frac = Fraction(rate_out) / Fraction(rate_in)
    if max(frac.numerator, frac.denominator) > MAX_RESAMPLE_FACTOR:
        frac = frac.limit_denominator(MAX_RESAMPLE_FACTOR)
    return frac.numerator, frac.denominator


def resample(samples: np.ndarray, rate_in: float, rate_out: float, *,
             fir: np.ndarray | None = None) -> np.ndarray:
    """Change the sample rate by polyphase filtering (:func:`polyphase_resample`).

    The same numbers as ``scipy.signal.resample_poly(samples, up, down, window=...)``
    without importing scipy.signal (about 0.9 s here).

    Parameters
    ----------
    samples : ndarray, shape (n_samples,)
    rate_in, rate_out : float
        Sample rates in Hz; the ratio is :func:`resample_ratio`.
    fir : ndarray, shape (n_taps,), optional
        Low-pass FIR coefficients at ``rate_in * up`` with unit DC gain (they are
        scaled by ``up``). Default: :func:`default_resample_fir`, resample_poly's own
        Kaiser (beta 5) design, cut off at the lower Nyquist frequency.

    Returns
    -------
    ndarray, shape (ceil(n_samples * up / down),), float32
        Zero-phase: output sample ``j`` is at time ``j / rate_out``; outside the
        input the signal is taken as zero.
    """
    x = np.asarray(samples, dtype=np.float32)
    if x.ndim != 1:
        raise ValueError(f"resample expects a 1-D signal, got shape {x.shape}")
    up, down = resample_ratio(rate_in, rate_out)
    if up == down:
        return x.copy()
    h = default_resample_fir(up, down) if fir is None else np.asarray(fir, dtype=np.float32)
    return polyphase_resample(x, up, down, h)


def kaiser_order(attenuation_db: float, width: float) -> tuple[int, float]:
    """Length and beta of a Kaiser-window FIR, by Kaiser's formulas (``scipy.signal.kaiserord``).

    Parameters
    ----------
    attenuation_db : float
        Stop-band attenuation (and pass-band ripple bound) in dB; its absolute value is used.
    width : float
        Transition width as a fraction of the Nyquist frequency (1 is half the sample rate).

    Returns
    -------
    numtaps : int
        ``ceil((A - 7.95) / 2.285 / (pi * width) + 1)``.
    beta : float
        ``0.1102 (A - 8.7)`` above 50 dB, ``0.5842 (A - 21)^0.4 + 0.07886 (A - 21)``
        above 21 dB, else 0.
    """
    a = abs(float(attenuation_db))
    if a < 8:
        raise ValueError(f"attenuation {a:g} dB is too small for Kaiser's formula (8 dB at least)")
    if not width > 0:
        raise ValueError(f"transition width must be positive, got {width!r}")
    if a > 50:
        beta = 0.1102 * (a - 8.7)
    elif a > 21:
        beta = 0.5842 * (a - 21) ** 0.4 + 0.07886 * (a - 21)
    else:
        beta = 0.0
    numtaps = (a - 7.95) / 2.285 / (math.pi * width) + 1
    return int(math.ceil(numtaps)), beta


def kaiser_lowpass(numtaps: int, cutoff: float, beta: float, fs: float = 2.0) -> np.ndarray:
    """Windowed-sinc low-pass FIR with unit DC gain.

    The same taps as ``scipy.signal.firwin(numtaps, cutoff, window=("kaiser", beta),
    scale=True, fs=fs)``.

    Parameters
    ----------
    numtaps : int
        Filter length (odd for a zero-phase filter with a whole-sample delay).
    cutoff : float
        The -6 dB frequency, in the units of ``fs``; ``0 < cutoff < fs / 2``.
    beta : float
        Kaiser window parameter (see :func:`kaiser_order`).
    fs : float
        Sample rate; the default 2 makes ``cutoff`` a fraction of the Nyquist frequency.

    Returns
    -------
    ndarray, shape (numtaps,), float64
        Symmetric taps summing to 1.
    """
    if int(numtaps) != numtaps or numtaps < 1:
        raise ValueError(f"numtaps must be a positive whole number, got {numtaps!r}")
    if not fs > 0:
        raise ValueError(f"fs must be positive, got {fs!r}")
    numtaps = int(numtaps)
    c = float(cutoff) / (0.5 * float(fs))
    if not 0 < c < 1:
        raise ValueError(f"cutoff {cutoff!r} must lie strictly between 0 and fs / 2 = {0.5 * fs!r}")
    m = np.arange(numtaps, dtype=np.float64) - 0.5 * (numtaps - 1)
    h = c * np.sinc(c * m)
    h *= np.kaiser(numtaps, beta)
    h /= h.sum()
    return h


@functools.lru_cache(maxsize=32)
def default_resample_fir(up: int, down: int) -> np.ndarray:
    """resample_poly's default filter for ``(up, down)`` (already reduced), as float32.

    ``max_rate = max(up, down)``; ``kaiser_lowpass(20 * max_rate + 1, 1 / max_rate, 5.0)``:
    cut off at the lower of the two Nyquist frequencies, at the rate ``rate_in * up``.

    Returns
    -------
    ndarray, shape (20 * max(up, down) + 1,), float32, read-only
    """
    max_rate = max(int(up), int(down))
    half_len = 10 * max_rate
    h = kaiser_lowpass(2 * half_len + 1, 1.0 / max_rate, 5.0).astype(np.float32)
    h.setflags(write=False)
    return h


#: Output rows per block of a polyphase branch evaluated tap by tap (fits in cache).
_TAP_BLOCK = 16384
#: Below this many window samples per branch (n_out * taps per branch / up), outputs are
#: gathered all at once instead of branch by branch (44.1 kHz to 16 kHz: up to ~4,300
#: outputs, 0.27 s of input).
_GATHER_PER_BRANCH = 512


def polyphase_resample(x: np.ndarray, up: int, down: int, h: np.ndarray) -> np.ndarray:
    """Upsample by ``up``, filter with ``h``, downsample by ``down``: zero-phase, zeros outside.

    The same numbers as ``scipy.signal.resample_poly(x, up, down, window=h)`` (to float32
    rounding): with ``x_up`` the input with ``up - 1`` zeros after each sample (zero
    outside the input), ``L = len(h)`` and ``up, down`` divided by their gcd, output
    ``m`` is ``up * sum_k h[k] x_up[m * down + (L - 1) // 2 - k]``, for
    ``m < ceil(n * up / down)``.

    Each output ``m = r + up q`` (``r < up``) uses only the taps ``h[p::up]`` of one
    polyphase branch, ``p = (r * down + (L - 1) // 2) mod up``, against input samples
    ending at ``J_r + q * down``: a sliding-window view of the input with a row step of
    ``down``. Where rows do not overlap (``down`` >= taps per branch: decimation, as
    44.1 kHz to 16 kHz) a branch is one matrix-vector product on that view (BLAS, no
    copy); where they do (interpolation, mild decimation) it is a loop over its few
    taps, which was 2-5x faster here than numpy's non-BLAS product on the same view.
    Short inputs (a streamed chunk) gather every output's window in one indexing step
    instead, as the per-branch loop would cost ``up`` Python iterations. Sums are float32,
    as resample_poly's are for float32 input and taps (measured difference to it at most
    2.4e-7 on real speech at 8, 22.05, 44.1 and 48 kHz).

    Parameters
    ----------
    x : ndarray, shape (n,)
        Signal; computed in float32.
    up, down : int
        Positive factors.
    h : ndarray, shape (L,)
        FIR at the upsampled rate; odd ``L`` with symmetric taps gives zero phase.

    Returns
    -------
    ndarray, shape (ceil(n * up / down),), float32
        A copy of ``x`` when ``up == down``.
    """
    x = np.ascontiguousarray(x, dtype=np.float32)
    if x.ndim != 1:
        raise ValueError(f"polyphase_resample expects a 1-D signal, got shape {x.shape}")
    h = np.asarray(h)
    if h.ndim != 1 or h.size == 0:
        raise ValueError(f"the filter must be a non-empty 1-D array, got shape {h.shape}")
    if int(up) != up or int(down) != down or up < 1 or down < 1:
        raise ValueError(f"up and down must be positive whole numbers, got {up!r} and {down!r}")
    g = math.gcd(int(up), int(down))
    up, down = int(up) // g, int(down) // g
    if up == down == 1:
        return x.copy()
    n, n_taps = x.size, h.size
    half = (n_taps - 1) // 2
    n_out = -(-n * up // down)
    if n == 0:
        return np.zeros(n_out, dtype=np.float32)
    taps = (h.astype(np.float64) * up).astype(np.float32)
    k_max = -(-n_taps // up)
    j_max = ((n_out - 1) * down + half) // up          # last input index any output reaches
    pad_left = k_max - 1
    xp = np.zeros(pad_left + max(n, j_max + 1), dtype=np.float32)
    xp[pad_left:pad_left + n] = x
    if n_out * k_max <= min(_GATHER_PER_BRANCH * up, 1 << 20):
        # Few outputs per branch (a streamed chunk): one gather of every output's window
        # costs less than a Python-level pass over up to `up` branches.
        t = np.arange(n_out, dtype=np.int64) * down + half
        table = np.zeros(up * k_max, dtype=np.float32)
        table[:n_taps] = taps
        table = table.reshape(k_max, up).T                 # table[p, i] = taps[p + up * i]
        windows = xp.take((t // up + pad_left)[:, None] - np.arange(k_max))
        return np.einsum("ij,ij->i", windows, table.take(t % up, axis=0))
    y = np.zeros(n_out, dtype=np.float32)
    views: dict[int, np.ndarray] = {}
    for r in range(min(up, n_out)):
        t0 = r * down + half
        p, j0 = t0 % up, t0 // up
        branch = np.ascontiguousarray(taps[p::up][::-1])   # reversed: it meets ascending input
        k = branch.size
        if k == 0:
            continue
        nq = (n_out - r + up - 1) // up
        s0 = j0 - (k - 1) + pad_left                   # first sample of row q = 0, in xp
        out = y[r::up]
        if down >= k:
            if k not in views:
                views[k] = np.lib.stride_tricks.sliding_window_view(xp, k)
            np.matmul(views[k][s0:s0 + (nq - 1) * down + 1:down], branch, out=out)
            continue
        tmp = np.empty(min(nq, _TAP_BLOCK), dtype=np.float32)
        for q0 in range(0, nq, _TAP_BLOCK):
            nb = min(_TAP_BLOCK, nq - q0)
            acc, part = out[q0:q0 + nb], tmp[:nb]
            base = s0 + q0 * down
            stop = (nb - 1) * down + 1
            np.multiply(xp[base:base + stop:down], branch[0], out=acc)
            for i in range(1, k):
                np.multiply(xp[base + i:base + i + stop:down], branch[i], out=part)
                acc += part
    return y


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


class AudioStream:
    """Blocks of mono float32 samples of a sound or video file, decoded as they are read.

    Use as a context manager (it may hold an ffmpeg process)::

        with AudioStream(path) as stream:
            for block in stream.blocks():      # (n,) float32 in [-1, 1] at stream.rate
                ...

    Memory is one block, whatever the length of the file. The same inputs as
    :func:`load_audio` are accepted and the same errors raised (a file that holds less
    than one 40 ms frame is reported when the stream ends: see :meth:`check_length`).
    """

    def __init__(self, path: str | os.PathLike, *, block_frames: int = 1 << 16):
        self.path = Path(path)
        self.block_frames = int(block_frames)
        self.rate = 0
        self.n_samples = 0
        self._proc = None
        self._sf = None
        self._channels = 1

    def __enter__(self) -> "AudioStream":
        path = _existing_file(self.path)
        if path.suffix.lower() in SOUNDFILE_SUFFIXES:
            import soundfile as sf

            try:
                self._sf = sf.SoundFile(str(path))
            except (sf.LibsndfileError, RuntimeError, TypeError, ValueError):
                self._sf = None
        if self._sf is not None:
            self.rate, self._channels = int(self._sf.samplerate), int(self._sf.channels)
        else:
            self._open_ffmpeg()
        _check_rate(path, self.rate)
        return self

    def _open_ffmpeg(self) -> None:
        import struct

        cmd = [ffmpeg_exe(), "-hide_banner", "-nostdin", "-v", "error", "-i", _ffmpeg_url(self.path),
               "-map", "0:a:0", "-vn", "-sn", "-dn", "-f", "wav", "-acodec", "pcm_f32le", "pipe:1"]
        try:
            self._proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                          stderr=subprocess.PIPE)
        except OSError as exc:
            raise AudioError(f"could not run ffmpeg to read {self.path} ({exc})") from None
        out = self._proc.stdout
        head = out.read(12)
        if len(head) < 12 or head[:4] != b"RIFF" or head[8:12] != b"WAVE":
            self._fail()
        while True:
            chunk = out.read(8)
            if len(chunk) < 8:
                self._fail()
            cid, size = chunk[:4], struct.unpack("<I", chunk[4:])[0]
            if cid == b"data":
                break
            body = out.read(size + (size & 1))
            if cid == b"fmt ":
                self._channels = struct.unpack("<H", body[2:4])[0]
                self.rate = struct.unpack("<I", body[4:8])[0]

    def _fail(self):
        self._proc.wait()
        err = self._proc.stderr.read().decode("utf-8", "replace")
        self.close()
        if "matches no streams" in err:
            raise AudioError(f"{self.path} has no audio track; give a recording or video with sound")
        raise AudioError(f"cannot decode the audio of {self.path}: {_last_line(err) or 'no audio data'}")

    def blocks(self):
        """Mono float32 blocks, in order (clipped to [-1, 1], NaN set to 0)."""
        if self._sf is not None:
            for data in self._sf.blocks(self.block_frames, dtype="float32", always_2d=True):
                yield self._mono(data)
            return
        width = 4 * self._channels
        while True:
            raw = self._proc.stdout.read(self.block_frames * width)
            if not raw:
                break
            raw = raw[: len(raw) - len(raw) % width]
            data = np.frombuffer(raw, dtype="<f4").reshape(-1, self._channels)
            yield self._mono(data)
        if self._proc.wait() != 0 and self.n_samples == 0:
            self._fail()

    def _mono(self, data: np.ndarray) -> np.ndarray:
        mono = data[:, 0] if data.shape[1] == 1 else data.mean(axis=1, dtype=np.float32)
        mono = np.nan_to_num(np.asarray(mono, dtype=np.float32), nan=0.0, posinf=1.0, neginf=-1.0)
        np.clip(mono, -1.0, 1.0, out=mono)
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
        if self._sf is not None:
            self._sf.close()
            self._sf = None
        if self._proc is not None:
            if self._proc.poll() is None:
                self._proc.kill()
            self._proc.wait()
            for f in (self._proc.stdout, self._proc.stderr):
                f.close()
            self._proc = None

    def __exit__(self, *exc) -> None:
        self.close()
