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
"""

from __future__ import annotations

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
#: Largest numerator or denominator of the up/down ratio given to resample_poly.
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
    path = Path(path)
    if not path.exists():
        raise AudioError(f"audio file not found: {path}. Check the path and name")
    if path.is_dir():
        raise AudioError(f"{path} is a folder; give an audio or video file")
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
    """Change the sample rate with :func:`scipy.signal.resample_poly`.

    Parameters
    ----------
    samples : ndarray, shape (n_samples,)
    rate_in, rate_out : float
        Sample rates in Hz; the ratio is :func:`resample_ratio`.
    fir : ndarray, shape (n_taps,), optional
        Low-pass FIR coefficients at ``rate_in * up`` with unit DC gain, passed to
        ``resample_poly`` as its ``window``. Default: resample_poly's own Kaiser
        (beta 5) design, cut off at the lower Nyquist frequency.

    Returns
    -------
    ndarray, shape (ceil(n_samples * up / down),), float32
        Zero-phase: output sample ``j`` is at time ``j / rate_out``; outside the
        input the signal is taken as zero.
    """
    from scipy.signal import resample_poly

    x = np.asarray(samples, dtype=np.float32)
    if x.ndim != 1:
        raise ValueError(f"resample expects a 1-D signal, got shape {x.shape}")
    up, down = resample_ratio(rate_in, rate_out)
    if up == down:
        return x.copy()
    window = ("kaiser", 5.0) if fir is None else np.asarray(fir, dtype=np.float32)
    return np.asarray(resample_poly(x, up, down, window=window), dtype=np.float32)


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
