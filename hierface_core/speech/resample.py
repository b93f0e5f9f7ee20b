"""Resampling for speech analysis: polyphase filtering with Kaiser-window designs, in numpy.

:func:`polyphase_resample` with designs from :func:`kaiser_order` and
:func:`kaiser_lowpass` gives the numbers of ``scipy.signal.resample_poly``, ``kaiserord``
and ``firwin`` without importing scipy.signal, which costs about 0.9 s of start-up with
scipy 1.17. :func:`analysis_fir` is the anti-aliasing filter of the MFCC analysis
(:mod:`hierface_core.speech.mfcc`): flat to the top of the speech band, attenuated
wherever an alias would land inside it.
"""

from __future__ import annotations

import functools
import math
from fractions import Fraction

import numpy as np

#: Largest numerator or denominator of the up/down resampling ratio.
MAX_RESAMPLE_FACTOR = 1000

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


@functools.lru_cache(maxsize=32)
def analysis_fir(rate_in: int, analysis_rate: int, band_high: float, attenuation_db: float) -> np.ndarray:
    """Low-pass FIR for resampling ``rate_in`` to ``analysis_rate`` for analysis up to ``band_high``.

    Designed (Kaiser window) at ``rate_in * up`` Hz, with ``(up, down)`` from
    :func:`resample_ratio`: pass band up to ``band_high``; stop
    band from ``max(r - band_high, (r + band_high) / 2)`` with ``r`` the lower of the
    two rates. Above ``r - band_high`` no alias (decimation) or image (interpolation)
    can land below ``band_high``; what lies between may land above the band, where no
    mel filter looks. 60 dB at 44.1 kHz to 16 kHz is 3,047 taps against resample_poly's
    default 8,821.

    Returns
    -------
    ndarray, shape (n_taps,), float32, read-only
        Odd length, unit DC gain (:func:`polyphase_resample` scales it
        by ``up``). The taps of ``scipy.signal.firwin(numtaps, cutoff, window=("kaiser",
        beta), fs=rate_in * up)`` with ``kaiserord``'s length (made odd) and beta.
    """
    up, down = resample_ratio(rate_in, analysis_rate)
    rate_out = rate_in * up / down
    fs_up = rate_in * up
    low_rate = min(rate_in, rate_out)
    if not band_high < low_rate / 2:
        raise ValueError(f"band top {band_high} Hz is not below half of {low_rate} Hz")
    f_stop = max(low_rate - band_high, 0.5 * (low_rate + band_high))
    numtaps, beta = kaiser_order(attenuation_db, (f_stop - band_high) / (0.5 * fs_up))
    numtaps |= 1
    h = kaiser_lowpass(numtaps, 0.5 * (band_high + f_stop), beta, fs_up).astype(np.float32)
    h.setflags(write=False)
    return h


# ----------------------------------------------------------------------------- shared steps
