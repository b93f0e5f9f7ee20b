"""Speech features: mel-cepstral coefficients per video frame (12, and c0 with it if asked), and the speech PCA.

Paper section 2 and 4.3: "mel-cepstral analysis with 40 ms hamming windows, yielding
12 mel-cepstral coefficients per video training frame", then a PCA of those vectors
(eqs 4-5: ``a = mean + P_a s``, ``s = P_a^T (a - mean)``).

How a frame's features are made (every number is a field of :class:`MfccConfig`)
--------------------------------------------------------------------------------
1. The signal, at whatever rate it was recorded, is resampled to one fixed
   ``analysis_rate`` (16 kHz) by polyphase filtering
   (:func:`hierface_core.speech.resample.polyphase_resample`, the numbers of
   ``scipy.signal.resample_poly`` without importing scipy.signal), so an 8 kHz
   telephone recording and a 44.1 kHz one are analysed the same way by the same
   model. The low-pass FIR is designed for the analysis band only (:func:`analysis_fir`):
   flat to ``band[1]`` (3800 Hz), and attenuated by ``resample_attenuation_db`` wherever
   an alias or image could fall inside the band. This is up to 3x shorter than
   resample_poly's general-purpose filter, which matters at 44.1 kHz. The filter is
   designed with numpy alone (:func:`hierface_core.speech.resample.kaiser_order` and
   :func:`~hierface_core.speech.resample.kaiser_lowpass`, scipy's ``kaiserord`` and ``firwin``).
2. Pre-emphasis ``y[n] = x[n] - 0.97 x[n-1]`` (``x[-1] = 0``) at the analysis rate,
   so its spectral tilt is the same whatever the input rate.
3. Frame ``k`` (0-based) of a video at ``fps`` is centred on ``(k + 0.5) / fps`` s; its
   window is ``round(window_s * analysis_rate)`` samples (640 at 16 kHz) of a symmetric
   Hamming window starting at ``floor(centre - length / 2 + 0.5)``. At 25 fps with
   40 ms windows frame ``k`` spans exactly ``[k / fps, (k + 1) / fps)``. Samples outside
   the signal are zeros. The default number of frames is ``floor(duration * fps)``:
   one per whole 40 ms of audio.
4. Power spectrum ``|rfft(frame, n_fft)|^2 / n_fft`` (``n_fft`` the next power of two,
   1024); ``n_filters`` (26) triangular filters equally spaced on the HTK mel scale
   ``2595 log10(1 + f / 700)`` over ``band``, unnormalised (peak 1), with their edges
   on whole FFT bins as python_speech_features has them (:func:`mel_filterbank`);
   natural log of each filter energy, floored at
   ``energy_floor`` (digital silence gives finite numbers, never -inf).
5. Orthonormal DCT-II of the log energies, keeping c1..c12 (c0, the level, is
   dropped), times the sinusoidal lifter ``1 + (lifter / 2) sin(pi n / lifter)``.

Everything is float32 and vectorised over frames (scipy.fft for the spectra);
filterbank, window, DCT matrix and resampling filter are cached per parameter set.

Streaming
---------
:class:`MfccStream` gives the same numbers as :func:`mfcc` on the whole signal. It
keeps the input since the last frame it still needs, and resamples that
span starting at an input index that is a multiple of the ratio's ``down`` factor (so
its output samples fall on the same time grid as the whole-signal output) and reaching
beyond the first output still needed by the filter's half-length (so every output kept
saw exactly the input the whole-signal one saw). Pre-emphasis carries one sample of
state. The outputs are then identical up to float32 rounding in the batched FFT and
filterbank product (measured: max absolute difference 1.5e-5 on MFCCs up to ~70, at 8,
16, 44.1 and 48 kHz input with random chunk sizes; ``tests/core/speech/test_speech.py``
asserts 1e-3). A frame is emitted as soon as the input reaches the end of its window
plus the filter's reach (10 input samples at 44.1 kHz, 7 at 8 kHz); :meth:`MfccStream.flush`
emits the rest, up to ``floor(duration * fps)`` frames, with zeros after the end.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from hierface_core.checks import check_whole
from hierface_core.errors import AudioError, ModelFileError
from hierface_core.files.audio import Audio
from hierface_core.settings import check_fields, setting
from hierface_core.speech.resample import analysis_fir, resample, resample_ratio

#: Frames computed per block (bounds memory on hour-long inputs, keeps arrays in cache).
_BLOCK_FRAMES = 2048


# ----------------------------------------------------------------------------- configuration


#: The paper's video frame rate (section 3: 25 frames/s), the default of an analysis. A model's is its training
#: video's own (:func:`~hierface_core.speech_appearance.train.corpus_mfcc`).
PAPER_FPS = 25.0
#: The top of the band of :func:`wideband_analysis` (Hz).
WIDEBAND_TOP = 20000.0
#: Longest FFT an MFCC configuration may ask for (a model file is read from disk).
MAX_FFT = 1 << 16


@dataclass(frozen=True)
class MfccConfig:
    """Every parameter of the speech features; stored in model manifests.

    Attributes
    ----------
    fps : float
        Video frame rate: one feature vector per video frame.
    n_mfcc : int
        Cepstral coefficients kept, c1..c_n_mfcc (c0 is dropped).
    window_s : float
        Hamming window length in seconds, centred on each frame's centre time.
    analysis_rate : int
        Every signal is resampled to this rate (Hz) before analysis.
    band : (float, float)
        Lowest and highest mel filter edges in Hz.
    n_filters : int
        Triangular mel filters.
    pre_emphasis : float
        Coefficient of ``y[n] = x[n] - a x[n-1]`` (0 disables it).
    lifter : float
        Sinusoidal liftering parameter L (0 disables it).
    n_fft : int or None
        FFT length; None gives the next power of two at least the window length.
    energy_floor : float
        Smallest filter energy before the log.
    resample_attenuation_db : float
        Stop-band attenuation of the resampling filter.
    c0 : bool
        Also keep c0, the frame's log energy in the band (the orthonormal DCT's zeroth term), as the
        first column: ``n_mfcc + 1`` features per frame. The paper drops it (False); the speech
        vector then carries no loudness, and silence sounds like speech to the model.
    """

    fps: float = PAPER_FPS
    n_mfcc: int = 12
    window_s: float = 0.04
    analysis_rate: int = 16000
    band: tuple[float, float] = (80.0, 3800.0)
    n_filters: int = 26
    pre_emphasis: float = 0.97
    lifter: float = 22.0
    n_fft: int | None = None
    energy_floor: float = 1e-10
    resample_attenuation_db: float = 60.0
    c0: bool = setting(False, flag="--energy", label="Log energy (c0)", kind="flag", stage="Speech",
                       help="add c0, each frame's log energy in the band, to the speech vector (the paper drops it)")

    def __post_init__(self) -> None:
        try:
            band = tuple(float(b) for b in self.band)
        except TypeError:
            raise ValueError(f"band must be two frequencies in Hz, got {self.band!r}") from None
        if len(band) != 2:
            raise ValueError(f"band must be two frequencies in Hz, got {self.band!r}")
        object.__setattr__(self, "band", band)
        object.__setattr__(self, "fps", float(self.fps))
        object.__setattr__(self, "window_s", float(self.window_s))
        object.__setattr__(self, "pre_emphasis", float(self.pre_emphasis))
        object.__setattr__(self, "lifter", float(self.lifter))
        object.__setattr__(self, "energy_floor", float(self.energy_floor))
        object.__setattr__(self, "resample_attenuation_db", float(self.resample_attenuation_db))
        for name in ("fps", "window_s", "pre_emphasis", "lifter", "energy_floor", "resample_attenuation_db") + \
                tuple(f"band[{i}]" for i in range(2)):
            value = band[int(name[5])] if name.startswith("band") else getattr(self, name)
            if not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        # Upper bounds too: a model file is read from disk, and these sizes set the cost of every frame.
        for name, low, high in (("n_mfcc", 1, 64), ("analysis_rate", 4000, 96000), ("n_filters", 2, 256)):
            object.__setattr__(self, name, check_whole(name, getattr(self, name), low, high, float_ok=True))
        if self.n_fft is not None:
            object.__setattr__(self, "n_fft", check_whole("n_fft (or None)", self.n_fft, 1, MAX_FFT, float_ok=True))
        if not 0 < self.window_s <= 1.0:
            raise ValueError(f"window_s must be in (0, 1] seconds, got {self.window_s}")
        if not 0 < self.fps <= 1000:
            raise ValueError(f"fps must be in (0, 1000], got {self.fps}")
        if not (self.lifter <= 1000 and self.resample_attenuation_db <= 200):
            raise ValueError("lifter must be at most 1000 and resample_attenuation_db at most 200 dB")
        lo, hi = band
        if not self.fps > 0:
            raise ValueError(f"fps must be positive, got {self.fps}")
        if not self.window_s > 0 or self.window_length < 2:
            raise ValueError(f"window_s={self.window_s} gives fewer than 2 samples at {self.analysis_rate} Hz")
        if not 0 <= lo < hi:
            raise ValueError(f"band must satisfy 0 <= low < high, got {band}")
        if not hi < self.analysis_rate / 2:
            raise ValueError(f"band top {hi} Hz must be below half the analysis rate ({self.analysis_rate} Hz)")
        if self.n_filters < 2:
            raise ValueError(f"n_filters must be at least 2, got {self.n_filters}")
        if not 1 <= self.n_mfcc < self.n_filters:
            raise ValueError(f"n_mfcc must be in 1..n_filters-1 ({self.n_filters - 1}), got {self.n_mfcc}")
        if not 0 <= self.pre_emphasis < 1:
            raise ValueError(f"pre_emphasis must be in [0, 1), got {self.pre_emphasis}")
        if self.lifter < 0:
            raise ValueError(f"lifter must be >= 0, got {self.lifter}")
        if self.n_fft is not None and self.n_fft < self.window_length:
            raise ValueError(f"n_fft={self.n_fft} is shorter than the window ({self.window_length} samples)")
        if not self.energy_floor > 0:
            raise ValueError(f"energy_floor must be positive, got {self.energy_floor}")
        if not self.resample_attenuation_db > 0:
            raise ValueError(f"resample_attenuation_db must be positive, got {self.resample_attenuation_db}")
        check_fields(self)

    @property
    def n_features(self) -> int:
        """Features per frame: ``n_mfcc``, plus one with ``c0``."""
        return self.n_mfcc + int(self.c0)

    @property
    def window_length(self) -> int:
        """Window length in samples at the analysis rate."""
        return int(round(self.window_s * self.analysis_rate))

    @property
    def fft_length(self) -> int:
        return self.n_fft if self.n_fft is not None else 1 << (self.window_length - 1).bit_length()

    def to_dict(self) -> dict:
        """JSON-ready dict of every field (``band`` as a list)."""
        d = dataclasses.asdict(self)
        d["band"] = list(self.band)
        return d

    def analysis_filter(self, rate: int) -> np.ndarray:
        """The low-pass FIR that takes ``rate`` Hz audio to the analysis rate, for this analysis' band
        (:func:`~hierface_core.speech.resample.analysis_fir`; cached)."""
        return analysis_fir(rate, self.analysis_rate, self.band[1], self.resample_attenuation_db)

    @classmethod
    def from_dict(cls, d: dict) -> "MfccConfig":
        """Inverse of :meth:`to_dict`; fields absent from ``d`` take their defaults.

        Raises
        ------
        ModelFileError
            Unknown fields or invalid values (a corrupt or foreign manifest).
        """
        if not isinstance(d, dict):
            raise ModelFileError(f"speech feature settings must be a JSON object, got {type(d).__name__}")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ModelFileError(f"unknown speech feature settings {unknown}; the model was written by "
                                 "another program or a newer hierface")
        try:
            return cls(**d)
        except (TypeError, ValueError) as exc:
            raise ModelFileError(f"invalid speech feature settings in the model ({exc})") from None

    def features(self, audio: Audio, n_frames: int | None = None) -> np.ndarray:
        """MFCCs of ``audio``: ``(n_frames, n_features)`` float32 (see :func:`mfcc`; c0 first when kept)."""
        return _mfcc(audio.samples, audio.rate, self, n_frames)


# ----------------------------------------------------------------------------- cached plans


def hz_to_mel(f):
    """HTK mel scale: ``2595 log10(1 + f / 700)``."""
    return 2595.0 * np.log10(1.0 + np.asarray(f, dtype=np.float64) / 700.0)


def mel_to_hz(m):
    return 700.0 * (10.0 ** (np.asarray(m, dtype=np.float64) / 2595.0) - 1.0)


def mel_band_edges(config: MfccConfig | None = None) -> np.ndarray:
    """``(n_filters + 2,)`` Hz, equally spaced in mel over ``band``: filter ``j`` rises from
    edge ``j``, peaks at ``j + 1`` and ends at ``j + 2`` (before rounding to FFT bins)."""
    cfg = config or MfccConfig()
    lo, hi = cfg.band
    return mel_to_hz(np.linspace(hz_to_mel(lo), hz_to_mel(hi), cfg.n_filters + 2))


def _edge_bins(cfg: MfccConfig) -> np.ndarray:
    return np.floor((cfg.fft_length + 1) * mel_band_edges(cfg) / cfg.analysis_rate).astype(np.int64)


def mel_band_centres(config: MfccConfig | None = None) -> np.ndarray:
    """``(n_filters,)`` Hz: the frequency of the FFT bin where each mel filter peaks."""
    cfg = config or MfccConfig()
    return _edge_bins(cfg)[1:-1] * (cfg.analysis_rate / cfg.fft_length)


def mel_filterbank(config: MfccConfig | None = None) -> np.ndarray:
    """Triangular filters on the HTK mel scale: ``(n_fft // 2 + 1, n_filters)`` float64, peak 1.

    The band edges, equally spaced in mel, are rounded to FFT bins as
    ``floor((n_fft + 1) * f / analysis_rate)`` and each triangle is linear in bin
    number between them: the convention of python_speech_features (and of much
    HTK-derived code). With exact (unrounded) triangles the features of the shared
    speech agreed less with that reference (per-coefficient correlation 0.98 against
    1.000) for no gain in what they tell apart.
    """
    cfg = config or MfccConfig()
    edges = _edge_bins(cfg)
    lower, centre, upper = edges[:-2], edges[1:-1], edges[2:]
    i = np.arange(cfg.fft_length // 2 + 1)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        rise = np.where((i >= lower) & (i < centre), (i - lower) / (centre - lower), 0.0)
        fall = np.where((i >= centre) & (i < upper), (upper - i) / (upper - centre), 0.0)
    return rise + fall


@dataclass(frozen=True)
class _Plan:
    length: int                 # window length, samples
    nfft: int
    window: np.ndarray          # (length,) float32 Hamming
    bins: slice                 # FFT bins any filter touches
    filters: np.ndarray         # (n_bins_used, n_filters) float32, includes the 1/nfft scale
    dct: np.ndarray             # (n_filters, n_features) float32, [c0,] c1..c_n with the lifter folded in
    floor: np.float32


@functools.lru_cache(maxsize=32)
def _plan(cfg: MfccConfig) -> _Plan:
    fb = mel_filterbank(cfg)
    empty = np.flatnonzero(fb.max(axis=0) <= 0)
    if empty.size:
        raise ValueError(f"mel filters {empty.tolist()} cover no FFT bin: use fewer filters, a wider band "
                         f"or a longer n_fft (now {cfg.fft_length})")
    used = np.flatnonzero(fb.max(axis=1) > 0)
    bins = slice(int(used[0]), int(used[-1]) + 1)
    n = cfg.n_filters
    k = np.arange(1, cfg.n_mfcc + 1)
    dct = np.sqrt(2.0 / n) * np.cos(np.pi * np.outer(np.arange(n) + 0.5, k) / n)  # (n_filters, n_mfcc)
    if cfg.lifter > 0:
        dct = dct * (1.0 + 0.5 * cfg.lifter * np.sin(np.pi * k / cfg.lifter))
    if cfg.c0:  # the orthonormal DCT's zeroth row; the lifter leaves c0 as it is
        dct = np.concatenate([np.full((n, 1), np.sqrt(1.0 / n)), dct], axis=1)
    window = np.hamming(cfg.window_length)
    plan = _Plan(length=cfg.window_length, nfft=cfg.fft_length, window=window.astype(np.float32),
                 bins=bins, filters=np.ascontiguousarray(fb[bins] / cfg.fft_length, dtype=np.float32),
                 dct=np.ascontiguousarray(dct, dtype=np.float32), floor=np.float32(cfg.energy_floor))
    for a in (plan.window, plan.filters, plan.dct):
        a.setflags(write=False)
    return plan


def as_mono(samples) -> np.ndarray:
    x = np.asarray(samples, dtype=np.float32)
    if x.ndim == 2:
        x = x.mean(axis=1, dtype=np.float32) if x.shape[1] > 1 else x[:, 0]
    if x.ndim != 1:
        raise ValueError(f"samples must be (n_samples,) or (n_samples, n_channels), got shape {x.shape}")
    return np.ascontiguousarray(x)


def wideband_analysis(rate: int, fps: float) -> MfccConfig:
    """12 MFCCs (c1-c12) over the whole band a recording at ``rate`` Hz carries, up to :data:`WIDEBAND_TOP`: the
    analysis of METRICS.md's baselines (ridge, nearest frame), so that they are done as well as their definition
    allows. hierface's own analysis keeps its speech band (docs/adr/0005). A recording at 44.1 kHz is analysed at
    its own rate, 48 kHz at 48 kHz; its band ends below the Nyquist frequency."""
    arate = int(min(max(int(rate), 8000), 48000))
    return MfccConfig(fps=float(fps), analysis_rate=arate, band=(0.0, min(WIDEBAND_TOP, 0.45 * arate)))


def check_rate(rate, cfg: MfccConfig) -> int:
    if not rate > 0 or int(rate) != rate:
        raise AudioError(f"the sample rate must be a positive whole number of Hz, got {rate!r}")
    rate = int(rate)
    if not cfg.band[1] < rate / 2:
        raise AudioError(
            f"{rate} Hz audio cannot carry the speech band up to {cfg.band[1]:g} Hz that the features use; "
            f"record at {int(2 * cfg.band[1]) + 1} Hz or more (8 kHz telephone audio is the least that works)")
    return rate


def n_frames_for(n_samples: int, rate: float, fps: float) -> int:
    """Default frame count: ``floor(n_samples / rate * fps)``, one per whole frame of audio."""
    return int(math.floor(n_samples * fps / rate + 1e-9))


def _default_n_frames(n_samples: int, rate: float, fps: float) -> int:
    n = n_frames_for(n_samples, rate, fps)
    if n < 1:
        raise AudioError(f"the audio is only {1000 * n_samples / rate:.1f} ms long; at least one "
                         f"{1000 / fps:.0f} ms video frame of audio is needed")
    return n


def frame_starts(k0: int, k1: int, length: int, rate: float, fps: float) -> np.ndarray:
    """First sample of the windows of frames ``k0..k1-1``, centred on ``(k + 0.5) / fps``."""
    centre = (np.arange(k0, k1, dtype=np.float64) + 0.5) * (rate / fps)
    return np.floor(centre - 0.5 * length + 0.5).astype(np.int64)


def pre_emphasise(y: np.ndarray, coef: float, prev: np.float32) -> np.ndarray:
    if coef == 0 or y.size == 0:
        return y
    c = np.float32(coef)
    out = np.empty_like(y)
    out[0] = y[0] - c * np.float32(prev)
    np.multiply(y[:-1], c, out=out[1:])
    np.subtract(y[1:], out[1:], out=out[1:])
    return out


def _analysis_signal(x: np.ndarray, rate: int, cfg: MfccConfig) -> np.ndarray:
    """Resampled to the analysis rate and pre-emphasised, float32."""
    if resample_ratio(rate, cfg.analysis_rate) != (1, 1):
        x = resample(x, rate, cfg.analysis_rate, fir=cfg.analysis_filter(rate))
    return pre_emphasise(x, cfg.pre_emphasis, np.float32(0.0))


def _frames(sig: np.ndarray, offset: int, starts: np.ndarray, length: int) -> np.ndarray:
    """``(n, length)`` windows of ``sig`` (global sample ``offset`` is ``sig[0]``), zeros outside."""
    rel = starts - offset
    lo, hi = int(rel[0]), int(rel[-1]) + length
    if lo >= 0 and hi <= sig.size:
        buf = sig[lo:hi]
    else:
        buf = np.zeros(hi - lo, dtype=np.float32)
        a, b = max(lo, 0), min(hi, sig.size)
        if b > a:
            buf[a - lo:b - lo] = sig[a:b]
    rel = rel - lo
    if rel.size > 1:
        hop = int(rel[1] - rel[0])
        regular = hop > 0 and bool(np.all(np.diff(rel) == hop))
    else:
        hop, regular = 1, True
    if regular:
        buf = np.ascontiguousarray(buf)
        return np.lib.stride_tricks.as_strided(buf, shape=(rel.size, length),
                                               strides=(hop * buf.itemsize, buf.itemsize), writeable=False)
    return buf[rel[:, None] + np.arange(length)]


def frame_features(sig: np.ndarray, offset: int, starts: np.ndarray, cfg: MfccConfig, *,
              log_mel: bool = False) -> np.ndarray:
    """MFCCs (or log mel energies) of the frames starting at ``starts`` of the analysis signal."""
    from scipy import fft

    plan = _plan(cfg)
    width = cfg.n_filters if log_mel else cfg.n_features
    out = np.empty((starts.size, width), dtype=np.float32)
    for b0 in range(0, starts.size, _BLOCK_FRAMES):
        st = starts[b0:b0 + _BLOCK_FRAMES]
        frames = np.zeros((st.size, plan.nfft), dtype=np.float32)
        np.multiply(_frames(sig, offset, st, plan.length), plan.window, out=frames[:, :plan.length])
        spec = fft.rfft(frames, axis=1)[:, plan.bins]
        power = spec.real * spec.real
        power += spec.imag * spec.imag
        energy = power @ plan.filters
        np.maximum(energy, plan.floor, out=energy)
        np.log(energy, out=energy)
        out[b0:b0 + st.size] = energy if log_mel else energy @ plan.dct
    return out


def _mfcc(samples, rate, cfg: MfccConfig, n_frames: int | None, *, log_mel: bool = False) -> np.ndarray:
    x = as_mono(samples)
    rate = check_rate(rate, cfg)
    if n_frames is None:
        n_frames = _default_n_frames(x.size, rate, cfg.fps)
    elif n_frames < 0:
        raise ValueError(f"n_frames must be >= 0, got {n_frames}")
    sig = _analysis_signal(x, rate, cfg)
    starts = frame_starts(0, int(n_frames), cfg.window_length, cfg.analysis_rate, cfg.fps)
    if starts.size == 0:
        return np.zeros((0, cfg.n_filters if log_mel else cfg.n_features), dtype=np.float32)
    return frame_features(sig, 0, starts, cfg, log_mel=log_mel)


# ----------------------------------------------------------------------------- public features


def mfcc(samples: np.ndarray, rate: int, config: MfccConfig | None = None, *,
         n_frames: int | None = None) -> np.ndarray:
    """Mel-frequency cepstral coefficients, one vector per video frame.

    Parameters
    ----------
    samples : ndarray, shape (n_samples,) or (n_samples, n_channels)
        Audio in [-1, 1]; channels are averaged.
    rate : int
        Sample rate of ``samples`` in Hz (any rate above twice ``config.band[1]``).
    config : MfccConfig, optional
        The analysis (default the paper's: :class:`MfccConfig`'s defaults, 12 MFCCs at 25 frames/s).
    n_frames : int, optional
        Frames to compute; default ``floor(duration * fps)``. Frames past the end of
        the audio see zeros (and give the floor's constant log energies).

    Returns
    -------
    ndarray, shape (n_frames, n_features), float32
        Row ``k`` describes the window centred on ``(k + 0.5) / fps`` seconds.

    Raises
    ------
    AudioError
        Audio shorter than one frame (when ``n_frames`` is not given), or a rate too low
        for ``band``.
    """
    return _mfcc(samples, rate, config or MfccConfig(), n_frames)


def log_mel_energies(samples: np.ndarray, rate: int, *, config: MfccConfig | None = None,
                     n_frames: int | None = None) -> np.ndarray:
    """Natural-log mel filter energies, the step before the DCT of :func:`mfcc`.

    Returns
    -------
    ndarray, shape (n_frames, n_filters), float32
        Column ``j`` is the filter peaking at ``mel_band_centres(config)[j]`` Hz.
    """
    return _mfcc(samples, rate, config or MfccConfig(), n_frames, log_mel=True)


def frame_log_energy(samples: np.ndarray, rate: int, config: MfccConfig | None = None, *,
                     n_frames: int | None = None) -> np.ndarray:
    """Log RMS amplitude of each video frame's window (the framing of :func:`mfcc` with the same ``config``).

    Computed at the input's own rate with a rectangular window of ``config.window_s``
    centred on ``(k + 0.5) / config.fps``; samples outside the signal are zeros.

    Returns
    -------
    ndarray, shape (n_frames,), float64
        ``0.5 * log(max(mean(x^2), config.energy_floor))``; a full-scale sine gives log(1/sqrt 2).
    """
    cfg = config or MfccConfig()
    fps, floor = cfg.fps, cfg.energy_floor
    x = as_mono(samples).astype(np.float64)
    if not rate > 0:
        raise AudioError(f"the sample rate must be positive, got {rate!r}")
    if n_frames is None:
        n_frames = _default_n_frames(x.size, rate, fps)
    length = max(1, int(round(cfg.window_s * rate)))
    starts = frame_starts(0, int(n_frames), length, rate, fps)
    cum = np.concatenate([[0.0], np.cumsum(x * x)])
    a = np.clip(starts, 0, x.size)
    b = np.clip(starts + length, 0, x.size)
    mean_square = (cum[b] - cum[a]) / length
    return 0.5 * np.log(np.maximum(mean_square, floor))


# ----------------------------------------------------------------------------- streaming


