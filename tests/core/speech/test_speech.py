"""Tests of hierface_core.speech.mfcc: MFCC framing and values, agreement with python_speech_features,
rate independence, streaming, CMVN and the speech PCA."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import python_speech_features as psf  # noqa: E402  (a test dependency: tests/conftest.py fails the session without it)
from _shared import shared_file
from numpy.testing import assert_allclose
from scipy import signal

from hierface_core.appearance.pca import PCAModel
from hierface_core.errors import AudioError, ModelFileError
from hierface_core.files.audio import Audio, load_audio
from hierface_core.speech import mfcc as S
from hierface_core.speech.mfcc import MfccConfig, frame_log_energy, log_mel_energies, mel_band_centres, mfcc
from hierface_core.speech.normalisation import cmvn
from hierface_core.speech.speech_pca import fit_speech_pca
from hierface_core.speech.stream import MfccStream

from _numeric import assert_close

#: (file, expected rate) of the real speech used for agreement and streaming tests.
SPEECH = {
    8000: "speech/codec2_hts1a.wav",
    16000: "speech/codec2_speech_orig_16k.wav",
    44100: "cnn2/cnn2_train.mp4",
    48000: "speech/alsa_Front_Center.wav",
}


_cache: dict[str, Audio] = {}


def speech(shared_data: Path, rate: int) -> Audio:
    rel = SPEECH[rate]
    if rel not in _cache:
        _cache[rel] = load_audio(shared_file(shared_data, rel))
    a = _cache[rel]
    assert a.rate == rate
    return a


def tone(freq: float, seconds: float, rate: int, amp: float = 0.5) -> np.ndarray:
    t = np.arange(int(round(seconds * rate))) / rate
    return (amp * np.sin(2 * np.pi * freq * t)).astype(np.float32)


def column_correlations(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array([np.corrcoef(a[:, i], b[:, i])[0, 1] for i in range(a.shape[1])])


def psf_mfcc(x: np.ndarray, rate: int, n_frames: int) -> np.ndarray:
    """python_speech_features with our framing: 40 ms Hamming windows every 40 ms, c1..c12.

    At 25 fps a 40 ms window centred on (k + 0.5) / fps starts at k / fps, which is
    where psf's k-th frame starts: no padding is needed to centre it.
    """
    length = int(round(0.04 * rate))
    nfft = 1 << (length - 1).bit_length()
    out = psf.mfcc(np.asarray(x, np.float64), rate, winlen=0.04, winstep=0.04, numcep=13, nfilt=26,
                   nfft=nfft, lowfreq=80, highfreq=3800, preemph=0.97, ceplifter=22,
                   appendEnergy=False, winfunc=np.hamming)
    return out[:n_frames, 1:]


# ----------------------------------------------------------------------------- framing and shapes


@pytest.mark.parametrize("rate", [8000, 16000, 22050, 44100, 48000])
@pytest.mark.parametrize("n_whole", [1, 7, 25])
def test_frame_count_is_floor_of_duration_times_fps(rate, n_whole):
    rng = np.random.default_rng(n_whole)
    per_frame = 0.04 * rate
    exact = int(round(n_whole * per_frame))
    for n_samples, expected in [(exact, n_whole), (exact + int(per_frame) - 1, n_whole),
                                (exact - 1, n_whole - 1)]:
        x = rng.uniform(-0.5, 0.5, n_samples).astype(np.float32)
        if expected == 0:
            with pytest.raises(AudioError, match="40 ms"):
                mfcc(x, rate)
            continue
        m = mfcc(x, rate)
        assert m.shape == (expected, 12) and m.dtype == np.float32
        assert frame_log_energy(x, rate).shape == (expected,)


def test_n_frames_pads_with_silence_and_truncates():
    x = tone(500, 0.2, 16000)  # 5 frames
    full = mfcc(x, 16000)
    longer = mfcc(x, 16000, n_frames=9)
    assert longer.shape == (9, 12)
    assert_close(longer[:5], full)
    # every filter at the floor: a flat log spectrum, whose c1..c12 cancel to rounding of the floor's log
    floor_log = abs(np.log(MfccConfig().energy_floor)) * MfccConfig().n_filters
    assert_close(longer[5:], 0.0, scale=floor_log)
    assert_close(mfcc(x, 16000, n_frames=3), full[:3])
    assert mfcc(x, 16000, n_frames=0).shape == (0, 12)


def test_frame_k_is_the_window_from_k_to_k_plus_1_over_fps():
    """A click at time t lands in frame floor(t * fps) only, at any input rate."""
    for rate in (16000, 8000, 44100):
        for t in (0.013, 0.101, 0.37):
            x = np.zeros(int(0.48 * rate), np.float32)
            x[int(t * rate)] = 0.9
            energy = log_mel_energies(x, rate).sum(axis=1)
            k = int(t * 25)
            assert int(np.argmax(energy)) == k
            others = np.delete(energy, k)
            assert energy[k] > others.max() + 100, (rate, t)
            loud = frame_log_energy(x, rate)
            assert int(np.argmax(loud)) == k


def test_stereo_input_is_mixed_down():
    left, right = tone(300, 0.4, 16000, 0.4), tone(1200, 0.4, 16000, 0.2)
    assert_close(mfcc(np.stack([left, right], 1), 16000), mfcc((left + right) / 2, 16000))


def test_errors_a_user_can_cause():
    with pytest.raises(AudioError, match="40 ms"):
        mfcc(np.zeros(639, np.float32), 16000)
    assert mfcc(np.zeros(640, np.float32), 16000).shape == (1, 12)
    with pytest.raises(AudioError, match="3800"):
        mfcc(np.zeros(6000, np.float32), 6000)
    with pytest.raises(AudioError):
        frame_log_energy(np.zeros(100, np.float32), 16000)
    with pytest.raises(AudioError):
        MfccStream(7000)


# ----------------------------------------------------------------------------- exact small cases


@pytest.mark.parametrize("rate", [8000, 16000, 44100])
@pytest.mark.parametrize("band", [3, 10, 20])
def test_pure_tone_peaks_in_its_mel_band(rate, band):
    freq = float(mel_band_centres()[band])
    logmel = log_mel_energies(tone(freq, 0.4, rate), rate)
    assert logmel.shape == (10, 26)
    assert (np.argmax(logmel, axis=1) == band).all()


def test_silence_is_finite():
    zeros = np.zeros(16000, np.float32)
    m = mfcc(zeros, 16000)
    assert np.isfinite(m).all()
    assert_close(m, 0.0, scale=abs(np.log(MfccConfig().energy_floor)) * MfccConfig().n_filters)
    assert_allclose(log_mel_energies(zeros, 16000), np.log(np.float32(1e-10)), rtol=1e-6)
    loud = frame_log_energy(zeros, 16000)
    assert_allclose(loud, 0.5 * np.log(1e-10))


def test_frame_log_energy_of_a_sine():
    # 40 ms holds 40 whole periods of 1 kHz: RMS is exactly amp / sqrt(2).
    for rate in (8000, 44100):
        loud = frame_log_energy(tone(1000, 1.0, rate, 0.3), rate)
        assert loud.shape == (25,)
        assert_allclose(loud, np.log(0.3 / np.sqrt(2)), atol=1e-3)


def test_gain_changes_only_the_level():
    """c0 is dropped: a louder copy of the same speech has the same c1..c12."""
    rng = np.random.default_rng(3)
    x = (signal.lfilter([1.0], [1.0, -0.9], rng.standard_normal(16000)) * 0.01).astype(np.float32)
    assert_allclose(mfcc(4 * x, 16000), mfcc(x, 16000), atol=2e-3)


def test_filterbank_is_psf_convention_and_cached():
    cfg = MfccConfig()
    ours = S.mel_filterbank(cfg)
    theirs = psf.get_filterbanks(26, 1024, 16000, 80, 3800).T
    assert ours.shape == (513, 26)
    assert_allclose(ours, theirs, atol=1e-12)
    assert S._plan(cfg) is S._plan(MfccConfig())
    assert S.MfccConfig().analysis_filter(44100) is S.MfccConfig().analysis_filter(44100)


def test_analysis_fir_passes_the_band_and_stops_aliases():
    for rate in (8000, 22050, 44100, 48000):
        up, down = S.resample_ratio(rate, 16000)
        h = MfccConfig().analysis_filter(rate)
        w, resp = signal.freqz(h, worN=1 << 16, fs=rate * up)
        gain = np.abs(resp)
        assert np.abs(gain[w <= 3800] - 1).max() < 5e-3  # 0.04 dB
        stop = max(min(rate, 16000) - 3800, 0.5 * (min(rate, 16000) + 3800))
        assert 20 * np.log10(gain[w >= stop].max()) < -57  # designed for 60 dB (Kaiser estimate)


@pytest.mark.parametrize("rate", [8000, 11025, 22050, 32000, 44100, 48000, 96000])
def test_analysis_fir_is_kaiserord_and_firwin(rate):
    """The numpy design gives scipy.signal's taps (scipy stays the reference, in tests only)."""
    up, down = S.resample_ratio(rate, 16000)
    fs_up = rate * up
    low = min(rate, rate * up / down)
    f_stop = max(low - 3800, 0.5 * (low + 3800))
    numtaps, beta = signal.kaiserord(60.0, (f_stop - 3800) / (0.5 * fs_up))
    want = signal.firwin(numtaps | 1, 0.5 * (3800 + f_stop), window=("kaiser", beta), fs=fs_up)
    h = MfccConfig().analysis_filter(rate)
    assert h.shape == want.shape and h.dtype == np.float32 and not h.flags.writeable
    assert_close(h, want.astype(np.float32))


# ----------------------------------------------------------------------------- independent reference


@pytest.mark.parametrize("rate", [8000, 16000, 44100])
def test_agrees_with_python_speech_features(shared_data, rate):
    """Per-coefficient Pearson correlation over frames with psf, minimum over c1..c12.

    psf is run on the 16 kHz signal made by an independent resampler (scipy's FFT
    ``resample``), and at the native rate too. Measured minima: 8 kHz 0.9993 (native
    0.9958), 16 kHz 1.0000, 44.1 kHz 1.0000 (native 0.985: psf's 2048-point FFT at
    44.1 kHz puts its triangles on 21.5 Hz bins instead of 15.6 Hz, which moves the
    narrow low filters; that is psf's own rounding, not a disagreement of method).
    """
    a = speech(shared_data, rate)
    ours = mfcc(a.samples, a.rate)
    n = ours.shape[0]
    assert n == int(a.duration * 25 + 1e-9)
    x16 = a.samples if rate == 16000 else signal.resample(a.samples.astype(np.float64),
                                                          int(round(a.n_samples * 16000 / rate)))
    at16 = column_correlations(ours, psf_mfcc(x16, 16000, n))
    native = column_correlations(ours, psf_mfcc(a.samples, rate, n))
    print(f"\n{rate} Hz: min corr vs psf at 16 kHz {at16.min():.4f}, at native rate {native.min():.4f}")
    assert at16.min() >= 0.99
    assert native.min() >= (0.99 if rate <= 16000 else 0.98)


def test_8_and_16_khz_versions_give_the_same_features(shared_data):
    a = speech(shared_data, 16000)
    x8 = signal.resample_poly(a.samples, 1, 2).astype(np.float32)
    m16, m8 = mfcc(a.samples, 16000), mfcc(x8, 8000)
    assert m8.shape == m16.shape
    corr = column_correlations(m16, m8)
    rel_rms = np.sqrt(((m16 - m8) ** 2).mean(axis=0)) / m16.std(axis=0)
    print(f"\n8 vs 16 kHz: min corr {corr.min():.4f}, max relative RMS difference {rel_rms.max():.3f}")
    assert corr.min() >= 0.995  # measured 0.9989
    assert rel_rms.max() < 0.1  # measured 0.047


def test_44_and_16_khz_versions_give_the_same_features(shared_data):
    a = speech(shared_data, 16000)
    x44 = signal.resample_poly(a.samples, 441, 160).astype(np.float32)
    corr = column_correlations(mfcc(a.samples, 16000), mfcc(x44, 44100))
    assert corr.min() >= 0.999


# ----------------------------------------------------------------------------- streaming


def _stream_all(x: np.ndarray, rate: int, seed: int, max_chunk: int) -> tuple[np.ndarray, list[int]]:
    rng = np.random.default_rng(seed)
    stream = MfccStream(rate)
    outs, counts, i = [], [], 0
    while i < x.size:
        n = int(rng.integers(0, max_chunk))
        if rng.random() < 0.1:
            n = int(rng.integers(0, 3))  # empty and one-sample chunks too
        got = stream.push(x[i:i + n])
        assert got.dtype == np.float32 and got.shape[1] == 12
        outs.append(got)
        counts.append(stream.n_frames_emitted)
        i += n
    outs.append(stream.flush())
    return np.concatenate(outs), counts


@pytest.mark.parametrize("rate", [8000, 16000, 44100, 48000])
def test_stream_equals_whole_signal(shared_data, rate):
    a = speech(shared_data, rate)
    x = a.samples[: 8 * rate]
    whole = mfcc(x, rate)
    streamed, _ = _stream_all(x, rate, seed=rate, max_chunk=int(0.1 * rate))
    assert streamed.shape == whole.shape
    # measured max abs difference 1.5e-5 on values up to ~70
    assert_allclose(streamed, whole, rtol=0, atol=1e-3)


@pytest.mark.parametrize("rate", [22050, 11025, 96000])
def test_stream_equals_whole_signal_at_odd_ratios(rate):
    rng = np.random.default_rng(rate)
    x = (signal.lfilter([1.0], [1.0, -0.95], rng.standard_normal(int(1.3 * rate))) * 0.02).astype(np.float32)
    whole = mfcc(x, rate)
    streamed, _ = _stream_all(x, rate, seed=1, max_chunk=3000)
    assert_allclose(streamed, whole, rtol=0, atol=1e-3)


def test_stream_emits_each_frame_as_soon_as_its_window_is_complete():
    rate = 44100
    x = tone(700, 1.0, rate)
    stream = MfccStream(rate)
    margin = 64  # the resampling filter's reach: about 10 input samples at 44.1 kHz
    for k in range(1, 25):
        end = int(k * rate / 25)
        stream.push(x[stream.n_samples_pushed:end + margin])
        assert stream.n_frames_emitted == k
    stream.push(x[stream.n_samples_pushed:])
    before = stream.n_frames_emitted
    assert stream.flush().shape[0] == 25 - before
    assert stream.n_frames_emitted == 25


def test_stream_flush_reset_and_channels():
    x = tone(300, 0.5, 16000)
    stream = MfccStream(16000)
    first = np.concatenate([stream.push(np.stack([x, x], 1)), stream.flush()])
    with pytest.raises(RuntimeError, match="reset"):
        stream.push(x)
    assert stream.flush().shape == (0, 12)
    stream.reset()
    second = np.concatenate([stream.push(x), stream.flush()])
    assert_close(first, second)
    assert_close(second, mfcc(x, 16000))
    short = MfccStream(16000)
    short.push(np.zeros(100, np.float32))
    assert short.flush().shape == (0, 12)


# ----------------------------------------------------------------------------- configuration


def test_config_round_trips_through_json():
    cfg = MfccConfig(fps=30.0, band=[100, 3500], n_filters=24, lifter=0)
    assert cfg.band == (100.0, 3500.0)
    back = MfccConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert back == cfg
    assert MfccConfig.from_dict({}) == MfccConfig()
    assert hash(back) == hash(cfg)


@pytest.mark.parametrize("bad", [{"colour": 1}, {"n_mfcc": 40}, {"band": [80, 9000]}, {"fps": -1}, {"band": 5}])
def test_config_from_a_bad_manifest(bad):
    with pytest.raises(ModelFileError):
        MfccConfig.from_dict(bad)


@pytest.mark.parametrize("kwargs", [dict(n_mfcc=26), dict(band=(3800, 80)), dict(pre_emphasis=1.0),
                                    dict(n_fft=512), dict(energy_floor=0.0), dict(window_s=0.0)])
def test_config_rejects_impossible_settings(kwargs):
    with pytest.raises(ValueError):
        MfccConfig(**kwargs)


def test_config_features_and_settings_take_effect():
    rng = np.random.default_rng(0)
    x = (rng.standard_normal(24000) * 0.1).astype(np.float32)
    audio = Audio(x, 16000)
    assert_allclose(MfccConfig().features(audio), mfcc(x, 16000))
    cfg = MfccConfig(fps=30.0, n_mfcc=8, window_s=0.025)
    feats = cfg.features(audio, n_frames=12)
    assert feats.shape == (12, 8)
    assert_allclose(feats, mfcc(x, 16000, MfccConfig(fps=30.0, n_mfcc=8, window_s=0.025), n_frames=12))
    assert cfg.features(audio).shape == (45, 8)  # floor(1.5 s * 30)
    stream = MfccStream(16000, cfg)
    assert_close(np.concatenate([stream.push(x), stream.flush()]), cfg.features(audio))


@pytest.mark.parametrize("cfg, rate", [
    (MfccConfig(fps=50.0), 16000),                     # windows overlap; the first starts before 0
    (MfccConfig(fps=29.97, window_s=0.03), 16000),     # irregular hop, gaps between windows
    (MfccConfig(window_s=0.02), 44100),                # gaps, with resampling
    (MfccConfig(fps=30.0, window_s=0.05), 22050),
])
def test_overlapping_irregular_and_gapped_windows(cfg, rate):
    rng = np.random.default_rng(1)
    x = (rng.standard_normal(rate) * 0.1).astype(np.float32)
    whole = cfg.features(Audio(x, rate))
    assert whole.shape[0] == int(cfg.fps)
    assert np.isfinite(whole).all()
    for step in (777, 4000):
        stream = MfccStream(rate, cfg)
        parts = [stream.push(x[i:i + step]) for i in range(0, x.size, step)] + [stream.flush()]
        assert_allclose(np.concatenate(parts), whole, atol=1e-3)


# ----------------------------------------------------------------------------- start-up cost


_NO_SCIPY_SIGNAL = """
import sys
import numpy as np
import hierface_core.speech.mfcc, hierface_core.speech.stream, hierface_core.speech.resample, hierface_core.files.audio
assert "scipy.signal" not in sys.modules, "importing the speech path loaded scipy.signal"
from hierface_core.speech.resample import resample
from hierface_core.speech.mfcc import mfcc
from hierface_core.speech.stream import MfccStream
t = np.arange(44100 * 2) / 44100
x = (0.3 * np.sin(2 * np.pi * 440 * t) * (1 + np.sin(2 * np.pi * 3 * t))).astype(np.float32)
assert mfcc(x, 44100).shape == (50, 12)
stream = MfccStream(44100)
assert np.concatenate([stream.push(x[:30000]), stream.push(x[30000:]), stream.flush()]).shape == (50, 12)
assert resample(x, 44100, 16000).shape == (32000,) and resample(x, 16000, 48000).size == 264600
assert mfcc(x[::2], 22050).shape == (50, 12) and mfcc(x[:48000], 8000).shape == (150, 12)
assert "scipy.signal" not in sys.modules, "computing MFCCs loaded scipy.signal"
print("ok")
"""


def test_speech_path_never_imports_scipy_signal():
    """scipy 1.17's ``import scipy.signal`` costs about 0.9 s here: the speech path must not need it."""
    repo = Path(__file__).resolve().parents[3]
    env = dict(os.environ, PYTHONPATH=str(repo), OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-c", _NO_SCIPY_SIGNAL], cwd=repo, env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"


# ----------------------------------------------------------------------------- normalisation and PCA


def test_cmvn():
    rng = np.random.default_rng(0)
    f = (rng.standard_normal((300, 12)) * np.arange(1, 13) + 5).astype(np.float32)
    f[:, 3] = 2.0
    g = cmvn(f)
    assert g.dtype == np.float32 and g.shape == f.shape
    assert np.isfinite(g).all()
    keep = np.arange(12) != 3
    assert_allclose(g[:, keep].mean(0), 0, atol=1e-5)
    assert_allclose(g[:, keep].std(0), 1, atol=1e-5)
    assert_allclose(g[:, 3], 0)
    assert cmvn(np.zeros((0, 12))).shape == (0, 12)


def test_speech_pca_eqs_4_and_5(shared_data):
    a = speech(shared_data, 16000)
    feats = mfcc(a.samples, a.rate)
    model = fit_speech_pca(feats)
    assert isinstance(model, PCAModel)
    assert model.n_features == 12
    assert model.variance_kept >= 0.98
    assert 1 <= model.n_components <= 12
    s = model.project(feats)                      # eq 5: s = P_a^T (a - mean)
    assert s.shape == (feats.shape[0], model.n_components)
    assert_allclose(s, (feats - model.mean) @ model.components, atol=1e-9)
    back = model.reconstruct(s)                   # eq 4: a = mean + P_a s
    resid = ((back - feats) ** 2).sum() / ((feats - feats.mean(0)) ** 2).sum()
    assert resid <= 0.02 + 1e-9
    full = fit_speech_pca(feats, variance_kept=1.0)
    assert_allclose(full.reconstruct(full.project(feats)), feats, atol=1e-3)


def test_c0_is_the_band_log_energy_before_the_paper_coefficients():
    """MfccConfig(c0=True): the orthonormal DCT's zeroth term, sum(log E) / sqrt(n_filters), then c1..c12 unchanged."""
    from hierface_core.files.audio import Audio
    from hierface_core.speech.mfcc import MfccConfig, log_mel_energies

    rng = np.random.default_rng(11)
    x = (0.1 * rng.normal(size=16000) * np.linspace(0.1, 1, 16000)).astype(np.float32)
    audio = Audio(x, 16000)
    plain = MfccConfig().features(audio)
    with_c0 = MfccConfig(c0=True).features(audio)
    assert MfccConfig(c0=True).n_features == 13 and with_c0.shape == (plain.shape[0], 13)
    np.testing.assert_allclose(with_c0[:, 1:], plain, rtol=1e-5, atol=1e-5)
    lme = log_mel_energies(x, 16000)
    np.testing.assert_allclose(with_c0[:, 0], lme.sum(1) / np.sqrt(26), rtol=1e-4, atol=1e-3)
    # a louder copy raises c0 by n_filters^0.5 * log(gain^2) and leaves c1.. as they were
    loud = MfccConfig(c0=True).features(Audio(x * 4, 16000))
    np.testing.assert_allclose(loud[:, 0] - with_c0[:, 0], np.sqrt(26) * np.log(16.0), atol=1e-2)
    np.testing.assert_allclose(loud[:, 1:], with_c0[:, 1:], atol=1e-3)
    assert MfccConfig.from_dict(MfccConfig(c0=True).to_dict()).c0
