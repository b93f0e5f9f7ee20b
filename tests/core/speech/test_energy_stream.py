"""EnergyStream: the frame log energies of live audio equal frame_log_energy of the whole signal."""

from __future__ import annotations

import numpy as np
import pytest

from hierface_core.errors import AudioError
from hierface_core.speech.mfcc import EnergyStream, MfccStream, frame_log_energy


def _signal(rate: int, seconds: float, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    n = int(rate * seconds) + 37
    envelope = np.repeat(rng.uniform(0, 1, 60), n // 60 + 1)[:n]
    return (rng.normal(size=n) * envelope * 0.3).astype(np.float32)


@pytest.mark.parametrize("rate", [8000, 16000, 44100, 48000])
def test_chunked_equals_whole(rate):
    x = _signal(rate, 2.3, seed=rate)
    rng = np.random.default_rng(1)
    stream, out, pos = EnergyStream(rate), [], 0
    while pos < x.size:
        n = int(rng.integers(0, 2500))
        out.append(stream.push(x[pos:pos + n]))
        pos += n
    out.append(stream.flush())
    got = np.concatenate(out)
    want = frame_log_energy(x, rate)
    assert got.shape == want.shape
    np.testing.assert_allclose(got, want, atol=1e-7)


def test_a_frame_comes_out_once_its_window_has_arrived_and_never_after_the_mfccs():
    rate = 16000
    x = _signal(rate, 1.0)
    energy, mfcc = EnergyStream(rate), MfccStream(rate)
    n_e = n_m = 0
    for i in range(0, x.size, 160):
        n_e += len(energy.push(x[i:i + 160]))
        n_m += len(mfcc.push(x[i:i + 160]))
        assert n_e >= n_m                      # a live frame's weight is ready when its MFCCs are
        # frame k's 40 ms window ends at (k + 1) * 640 samples
        assert n_e == min((i + 160) // 640, 25)


def test_reset_and_bad_rate():
    rate = 8000
    x = _signal(rate, 0.5)
    s = EnergyStream(rate)
    s.push(x)
    s.flush()
    s.reset()
    again = np.concatenate([s.push(x), s.flush()])
    np.testing.assert_allclose(again, frame_log_energy(x, rate), atol=1e-7)
    with pytest.raises(AudioError):
        EnergyStream(0)
