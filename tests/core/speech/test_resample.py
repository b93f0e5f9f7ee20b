"""Resampling for speech analysis (hierface_core.speech.resample): scipy's numbers without scipy.signal."""

from __future__ import annotations

import numpy as np
import pytest
from _shared import shared_file
from numpy.testing import assert_allclose

from hierface_core.files.audio import load_audio
from hierface_core.speech import resample as R
from hierface_core.speech.mfcc import MfccConfig
from hierface_core.speech.resample import (
    default_resample_fir,
    kaiser_lowpass,
    kaiser_order,
    polyphase_resample,
    resample,
    resample_ratio,
)

from _numeric import assert_close


def tone(freq: float, seconds: float, rate: int, amp: float = 0.5) -> np.ndarray:
    t = np.arange(int(round(seconds * rate))) / rate
    return (amp * np.sin(2 * np.pi * freq * t)).astype(np.float32)


def dominant_hz(x: np.ndarray, rate: int) -> float:
    spec = np.abs(np.fft.rfft(x * np.hanning(x.size)))
    return float(np.argmax(spec) * rate / x.size)


# ----------------------------------------------------------------------------- resampling


@pytest.mark.parametrize("rate_in, rate_out, expected", [
    (44100, 16000, (160, 441)), (8000, 16000, (2, 1)), (48000, 16000, (1, 3)),
    (16000, 16000, (1, 1)), (22050, 16000, (320, 441)), (16000, 44100, (441, 160)),
])
def test_resample_ratio_exact(rate_in, rate_out, expected):
    assert resample_ratio(rate_in, rate_out) == expected


def test_resample_ratio_approximates_awkward_rates():
    up, down = resample_ratio(44101, 16000)
    assert max(up, down) <= R.MAX_RESAMPLE_FACTOR * 12
    assert up / down == pytest.approx(16000 / 44101, rel=1e-5)


@pytest.mark.parametrize("rate_in, rate_out", [(44100, 16000), (8000, 16000), (48000, 16000), (16000, 22050)])
def test_resample_keeps_tone_and_level(rate_in, rate_out):
    x = tone(1000, 1.0, rate_in, 0.5)
    y = resample(x, rate_in, rate_out)
    up, down = resample_ratio(rate_in, rate_out)
    assert y.dtype == np.float32
    assert y.size == -(-x.size * up // down)
    assert dominant_hz(y, rate_out) == pytest.approx(1000, abs=2)
    inner = y[rate_out // 10: -rate_out // 10]
    assert np.sqrt(np.mean(inner ** 2)) == pytest.approx(0.5 / np.sqrt(2), rel=0.01)


def test_resample_is_zero_phase():
    x = np.zeros(44100, np.float32)
    x[4410] = 1.0  # t = 0.1 s
    y = resample(x, 44100, 16000)
    assert int(np.argmax(y)) == 1600


def test_resample_same_rate_copies():
    x = tone(440, 0.1, 16000)
    y = resample(x, 16000, 16000)
    assert y is not x
    assert_allclose(y, x)


def test_resample_with_given_fir():

    x = tone(1000, 0.5, 44100)
    y = resample(x, 44100, 16000, fir=MfccConfig().analysis_filter(44100))
    assert dominant_hz(y, 16000) == pytest.approx(1000, abs=2)


# ----------------------------------------------------------------------------- filters and polyphase
# scipy.signal is the reference here only: hierface_core never imports it (test_speech.py checks).


@pytest.mark.parametrize("attenuation", [8.0, 15.0, 21.0, 21.5, 30.0, 50.0, 50.1, 60.0, 80.0, 120.0, -60.0])
@pytest.mark.parametrize("width", [0.001, 0.0375, 0.2625, 0.9])
def test_kaiser_order_is_kaiserord(attenuation, width):
    from scipy.signal import kaiserord

    numtaps, beta = kaiser_order(attenuation, width)
    want_taps, want_beta = kaiserord(attenuation, width)
    assert isinstance(numtaps, int) and numtaps == want_taps
    assert beta == pytest.approx(want_beta, rel=1e-15, abs=1e-15)


def test_kaiser_order_rejects_what_the_formula_cannot_do():
    with pytest.raises(ValueError, match="too small"):
        kaiser_order(7.9, 0.1)
    with pytest.raises(ValueError, match="width"):
        kaiser_order(60, 0.0)


@pytest.mark.parametrize("numtaps", [1, 2, 3, 16, 29, 301, 3047, 8821])
@pytest.mark.parametrize("cutoff, beta", [(0.01, 5.0), (0.3, 0.0), (0.5, 5.65), (0.99, 12.0)])
def test_kaiser_lowpass_is_firwin(numtaps, cutoff, beta):
    from scipy.signal import firwin

    h = kaiser_lowpass(numtaps, cutoff, beta)
    want = firwin(numtaps, cutoff, window=("kaiser", beta))
    assert h.shape == (numtaps,) and h.dtype == np.float64
    assert_allclose(h, want, rtol=0, atol=1e-13 * np.abs(want).max())
    assert h.sum() == pytest.approx(1.0, abs=1e-12)
    assert_allclose(h, h[::-1], atol=1e-16)


@pytest.mark.parametrize("numtaps, cutoff, fs", [(301, 5000.0, 16000.0), (3047, 5950.0, 7056000.0), (23, 8000, 48000)])
def test_kaiser_lowpass_in_hz_is_firwin(numtaps, cutoff, fs):
    from scipy.signal import firwin

    want = firwin(numtaps, cutoff, window=("kaiser", 5.65), fs=fs)
    assert_allclose(kaiser_lowpass(numtaps, cutoff, 5.65, fs), want, rtol=0, atol=1e-13 * np.abs(want).max())


@pytest.mark.parametrize("args", [(0, 0.5, 5.0), (2.5, 0.5, 5.0), (11, 0.0, 5.0), (11, 1.0, 5.0),
                                  (11, 100.0, 5.0, 200.0), (11, 0.5, 5.0, 0.0)])
def test_kaiser_lowpass_rejects_bad_designs(args):
    with pytest.raises(ValueError):
        kaiser_lowpass(*args)


@pytest.mark.parametrize("up, down", [(160, 441), (441, 160), (2, 1), (1, 2), (1, 3), (320, 441), (441, 320)])
def test_default_fir_is_resample_polys_design(up, down):
    from scipy.signal import firwin

    max_rate = max(up, down)
    want = firwin(2 * 10 * max_rate + 1, 1.0 / max_rate, window=("kaiser", 5.0)).astype(np.float32)
    h = default_resample_fir(up, down)
    assert h.dtype == np.float32 and not h.flags.writeable
    assert_close(h, want)
    assert default_resample_fir(up, down) is h


def test_polyphase_resample_small_exact_case():
    # up 2, down 3, h = [1, 2, 3] (half 1): y[m] = 2 * sum_k h[k] x_up[3m + 1 - k]
    x = np.array([1.0, 10.0, 100.0, 1000.0], np.float32)   # x_up = 1 0 10 0 100 0 1000 0
    y = polyphase_resample(x, 2, 3, np.array([1.0, 2.0, 3.0]))
    # m=0: 1 x_up[1] + 2 x_up[0] = 2; m=1: 1 x_up[4] + 2 x_up[3] + 3 x_up[2] = 130;
    # m=2: 1 x_up[7] + 2 x_up[6] + 3 x_up[5] = 2000
    assert y.dtype == np.float32 and y.shape == (3,)  # ceil(4 * 2 / 3)
    assert_allclose(y, 2 * np.array([2.0, 130.0, 2000.0]))


def test_polyphase_resample_matches_resample_poly_on_random_cases():
    from scipy.signal import resample_poly

    rng = np.random.default_rng(0)
    for trial in range(400):
        n = int(rng.integers(0, 40)) if trial % 2 else int(rng.integers(40, 2000))
        up, down = int(rng.integers(1, 13)), int(rng.integers(1, 13))    # gcd > 1 too
        h = rng.standard_normal(int(rng.integers(1, 90))).astype(np.float32)  # even, odd, shorter than up
        x = rng.standard_normal(n).astype(np.float32)
        want = resample_poly(x, up, down, window=h)
        got = polyphase_resample(x, up, down, h)
        assert got.dtype == np.float32 and got.shape == want.shape, (n, up, down, h.size)
        assert_allclose(got, want, rtol=0, atol=1e-5 * max(1.0, float(np.abs(want).max(initial=0))))


def test_polyphase_resample_rejects_bad_arguments():
    x = np.zeros(10, np.float32)
    for up, down in [(0, 1), (1, 0), (1.5, 1)]:
        with pytest.raises(ValueError):
            polyphase_resample(x, up, down, np.ones(3))
    with pytest.raises(ValueError):
        polyphase_resample(x, 2, 1, np.ones((3, 1)))
    with pytest.raises(ValueError):
        polyphase_resample(np.zeros((10, 2)), 2, 1, np.ones(3))
    y = polyphase_resample(x, 3, 3, np.ones(3))   # reduces to 1/1: a copy, as resample_poly
    assert y is not x
    assert_allclose(y, x)


#: Real speech at each input rate: (file, rate of the file, decimation to reach the rate).
REAL_SPEECH = {8000: ("speech/codec2_hts1a.wav", 8000, 1), 44100: ("cnn2/cnn2_train.mp4", 44100, 1),
               48000: ("speech/alsa_Front_Center.wav", 48000, 1), 22050: ("cnn2/cnn2_train.mp4", 44100, 2)}


@pytest.mark.parametrize("rate", sorted(REAL_SPEECH))
def test_resample_matches_resample_poly_on_real_speech(shared_data, rate):
    from scipy.signal import resample_poly


    rel, file_rate, factor = REAL_SPEECH[rate]
    a = load_audio(shared_file(shared_data, rel))
    assert a.rate == file_rate
    x = a.samples[: 10 * file_rate]
    if factor > 1:  # 22.05 kHz: the 44.1 kHz voice decimated by scipy
        x = resample_poly(x, 1, factor).astype(np.float32)
    up, down = resample_ratio(rate, 16000)
    for fir in (None, MfccConfig().analysis_filter(rate)):
        window = ("kaiser", 5.0) if fir is None else fir
        want = resample_poly(x, up, down, window=window)
        got = resample(x, rate, 16000, fir=fir)
        assert got.dtype == np.float32 and got.shape == want.shape
        assert np.abs(got - want).max() < 1e-5, (rate, fir is None)
