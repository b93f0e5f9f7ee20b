"""The analysis of a stream frames the samples once: its frames' log energies (MfccStream.push_frames) equal
frame_log_energy of the whole signal, and come with the frames' MFCCs."""

from __future__ import annotations

import numpy as np
import pytest

from hierface_core.speech.mfcc import MfccConfig, frame_log_energy, mfcc
from hierface_core.speech.stream import MfccStream


def _signal(rate: int, seconds: float, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    n = int(rate * seconds) + 37
    envelope = np.repeat(rng.uniform(0, 1, 60), n // 60 + 1)[:n]
    return (rng.normal(size=n) * envelope * 0.3).astype(np.float32)


def _chunked(stream: MfccStream, x: np.ndarray, seed: int = 1):
    rng, out, pos = np.random.default_rng(seed), [], 0
    while pos < x.size:
        n = int(rng.integers(0, 2500))
        out.append(stream.push_frames(x[pos:pos + n]))
        pos += n
    out.append(stream.flush_frames())
    return out


@pytest.mark.parametrize("rate, fps", [(8000, 25.0), (16000, 25.0), (44100, 30.0), (48000, 24.0)])
def test_chunked_energies_and_features_equal_the_whole_signals(rate, fps):
    x = _signal(rate, 2.3, seed=rate)
    config = MfccConfig(fps=fps)
    parts = _chunked(MfccStream(rate, config), x)
    for p in parts:
        assert len(p.features) == len(p.energy)              # one framing: each frame's both, together
    energy = np.concatenate([p.energy for p in parts])
    np.testing.assert_allclose(energy, frame_log_energy(x, rate, config), atol=1e-7)
    np.testing.assert_allclose(np.concatenate([p.features for p in parts]), mfcc(x, rate, config), atol=2e-4)


def test_reset_starts_a_new_signal():
    rate = 8000
    x = _signal(rate, 0.5)
    s = MfccStream(rate)
    _chunked(s, x)
    s.reset()
    again = np.concatenate([p.energy for p in _chunked(s, x, seed=3)])
    np.testing.assert_allclose(again, frame_log_energy(x, rate), atol=1e-7)
