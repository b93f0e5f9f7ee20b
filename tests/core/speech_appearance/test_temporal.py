"""The HMM over a node's clusters: transitions from the training sequence, Viterbi for files, a fixed lag live."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hierface_core.errors import ConfigError
from hierface_core.speech_appearance.temporal import ClusterHMM, LagViterbi, fit_transitions, viterbi


def _brute_force(e: np.ndarray, hmm: ClusterHMM) -> np.ndarray:
    best, arg = -np.inf, None
    for path in itertools.product(range(hmm.k), repeat=len(e)):
        score = hmm.log_start[path[0]] + e[0, path[0]]
        score += sum(hmm.log_transitions[a, b] + e[t + 1, b] for t, (a, b) in enumerate(zip(path, path[1:])))
        if score > best:
            best, arg = score, path
    return np.array(arg)


def _random_hmm(rng, k: int) -> ClusterHMM:
    A = rng.dirichlet(np.ones(k) * 0.5, size=k)
    return ClusterHMM(np.log(A), np.log(rng.dirichlet(np.ones(k))))


def test_transitions_are_counted_within_segments():
    labels = np.array([0, 0, 1, 1, 2, 0])
    hmm = fit_transitions(labels, 3, segments=np.array([0, 0, 0, 0, 1, 1]), pseudo_count=0.0 + 1e-12)
    A = np.exp(hmm.log_transitions)
    np.testing.assert_allclose(A.sum(1), 1.0)
    assert A[0, 0] == pytest.approx(0.5) and A[0, 1] == pytest.approx(0.5)
    assert A[1, 1] == pytest.approx(1.0)            # 1 -> 2 crosses the segment change: not counted
    assert A[2, 0] == pytest.approx(1.0)
    np.testing.assert_allclose(np.exp(hmm.log_start), [0.5, 2 / 6, 1 / 6], atol=1e-9)
    with pytest.raises(ValueError):
        fit_transitions(np.array([0, 3]), 3)


@pytest.mark.parametrize("seed", range(6))
def test_viterbi_finds_the_best_path(seed):
    rng = np.random.default_rng(seed)
    hmm = _random_hmm(rng, 3)
    e = rng.normal(size=(6, 3)) * 2
    np.testing.assert_array_equal(viterbi(e, hmm), _brute_force(e, hmm))


def test_sticky_transitions_remove_one_frame_flips():
    k = 2
    hmm = ClusterHMM(np.log(np.array([[0.95, 0.05], [0.05, 0.95]])), np.log(np.array([0.5, 0.5])))
    truth = np.repeat([0, 1, 0], 10)
    e = np.where(np.arange(k)[None] == truth[:, None], 0.0, -2.0)
    e[5] = [-2.0, 0.0]                      # a one-frame flip in the evidence
    frame_by_frame = e.argmax(1)
    assert (frame_by_frame != truth).sum() == 1
    np.testing.assert_array_equal(viterbi(e, hmm), truth)


def test_no_lag_means_the_whole_file_at_flush():
    rng = np.random.default_rng(3)
    hmm = _random_hmm(rng, 4)
    e = rng.normal(size=(40, 4))
    dec = LagViterbi(hmm, None)
    assert dec.push(e[:25]).size == 0 and dec.push(e[25:]).size == 0
    np.testing.assert_array_equal(dec.flush(), viterbi(e, hmm))


@pytest.mark.parametrize("lag", [0, 1, 2])
def test_a_fixed_lag_decides_each_frame_lag_frames_later(lag):
    rng = np.random.default_rng(lag)
    hmm = _random_hmm(rng, 4)
    e = rng.normal(size=(60, 4)) * 1.5
    dec = LagViterbi(hmm, lag)
    got = []
    for t in range(len(e)):
        out = dec.push(e[t:t + 1])
        assert len(out) == (1 if t >= lag else 0)
        got.extend(out)
        if t >= lag:                   # the decision is the best path to frame t, traced back lag frames
            assert out[0] == viterbi(e[:t + 1], hmm)[t - lag]
    got.extend(dec.flush())
    assert len(got) == len(e)
    np.testing.assert_array_equal(got[-lag or len(got):] if lag else [], viterbi(e, hmm)[-lag:] if lag else [])
    # lag 0 is the filtered argmax; with more lag the decoding agrees more with the whole file's
    agree = np.mean(np.array(got) == viterbi(e, hmm))
    assert agree > (0.5 if lag == 0 else 0.7)
    dec.reset()
    assert dec.push(e[:1]).size == (1 if lag == 0 else 0)


def test_a_bad_lag_is_refused():
    with pytest.raises(ConfigError):
        LagViterbi(ClusterHMM(np.zeros((1, 1)), np.zeros(1)), -1)
