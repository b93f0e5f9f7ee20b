"""A temporal model of the cluster sequence: an HMM over a node's clusters, decoded with Viterbi.

Beyond the paper (docs/adr/0014). Eq 8 picks each frame's cluster on its own, so the
choice can flip between clusters from one frame to the next (the paper's section 7: it ignores
coarticulation). Here a node's clusters are the states of a hidden Markov model:

* transitions ``A[i, j]`` are the training sequence's own: the k-means label of every training
  frame (:meth:`~hierface_core.speech_appearance.clusters.ClusterModel.labels`), counted over
  consecutive frames of each contiguous stretch, plus one pseudo-count per pair (:func:`fit_transitions`);
  the start ``pi`` is the clusters' sizes;
* the emission of cluster ``i`` is eq 8's Gaussian: ``log p(s | i) = -D_i(s) / 2`` (its speech
  Mahalanobis distance; the shared precision's constant cancels).

A file is decoded whole (:func:`viterbi`); a live stream with a fixed lag of ``L`` frames
(:class:`LagViterbi`): the cluster of frame ``t`` is decided when frame ``t + L`` has arrived, by
backtracking from the best path to ``t + L``. The lag is part of the live latency (40 ms a frame).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from hierface_core.errors import ConfigError

#: The temporal models of the cluster choice: none (eq 8 frame by frame) or an HMM decoded with Viterbi.
TEMPORAL_MODELS = ("none", "viterbi")
#: Largest live decoding lag in frames.
MAX_LAG = 2


@dataclass(frozen=True, eq=False)
class ClusterHMM:
    """Log transition and start probabilities of a node's clusters.

    Attributes
    ----------
    log_transitions : ndarray, shape (k, k)
        ``log A[i, j]``, from cluster ``i`` to ``j``; rows sum to 1 in probability.
    log_start : ndarray, shape (k,)
    """

    log_transitions: np.ndarray
    log_start: np.ndarray

    @property
    def k(self) -> int:
        return int(len(self.log_start))


def fit_transitions(labels: np.ndarray, k: int, segments: np.ndarray | None = None, *,
                    pseudo_count: float = 1.0) -> ClusterHMM:
    """The HMM of a label sequence: transition counts within segments plus ``pseudo_count``.

    Parameters
    ----------
    labels : ndarray, shape (n,)
        Cluster of each training frame, 0..k-1, in time order.
    k : int
    segments : ndarray, shape (n,), optional
        Segment label per frame (:func:`~hierface_core.speech.context.segments_from_index`): no
        transition is counted across a change of segment.
    """
    labels = np.asarray(labels, dtype=np.int64)
    if labels.size and (labels.min() < 0 or labels.max() >= k):
        raise ValueError(f"labels must be in 0..{k - 1}")
    counts = np.full((k, k), float(pseudo_count))
    if labels.size > 1:
        same = np.ones(labels.size - 1, bool) if segments is None else (np.diff(np.asarray(segments)) == 0)
        np.add.at(counts, (labels[:-1][same], labels[1:][same]), 1.0)
    start = np.bincount(labels, minlength=k).astype(np.float64) + pseudo_count
    return ClusterHMM(np.log(counts / counts.sum(1, keepdims=True)), np.log(start / start.sum()))


def viterbi(log_emission: np.ndarray, hmm: ClusterHMM) -> np.ndarray:
    """The most likely cluster sequence ``(T,)`` of emissions ``(T, k)`` (log likelihoods)."""
    e = np.asarray(log_emission, dtype=np.float64)
    T = len(e)
    if T == 0:
        return np.zeros(0, np.int64)
    A = hmm.log_transitions
    delta = hmm.log_start + e[0]
    back = np.empty((T, hmm.k), np.int64)
    for t in range(1, T):
        scores = delta[:, None] + A            # (from, to)
        back[t] = scores.argmax(0)
        delta = scores[back[t], np.arange(hmm.k)] + e[t]
    path = np.empty(T, np.int64)
    path[-1] = int(delta.argmax())
    for t in range(T - 1, 0, -1):
        path[t - 1] = back[t, path[t]]
    return path


class LagViterbi:
    """Viterbi decoding frame by frame: frame ``t``'s state is decided once frame ``t + lag`` has been pushed.

    ``lag`` None decides nothing until :meth:`flush`, which then gives :func:`viterbi` of everything
    pushed (a file). With a whole number, a decision is the best path to the newest frame traced back
    ``lag`` frames, and is final (the fixed-lag approximation); :meth:`flush` decides the last ``lag``
    frames from the best final state.
    """

    def __init__(self, hmm: ClusterHMM, lag: int | None):
        if lag is not None and not (isinstance(lag, (int, np.integer)) and 0 <= lag <= 10**6):
            raise ConfigError(f"the Viterbi lag must be a whole number of frames, got {lag!r}")
        self.hmm = hmm
        self.lag = None if lag is None else int(lag)
        self.reset()

    def reset(self) -> None:
        self._delta: np.ndarray | None = None
        self._back: deque = deque()      # back pointers (k,) of the frames not yet decided, oldest first
        self._n = 0                      # frames pushed
        self._decided = 0
        self._emissions: list = []       # lag None: everything, decoded at flush

    def push(self, log_emission: np.ndarray) -> np.ndarray:
        """Push emissions ``(m, k)``; returns the states ``(d,)`` decided now, in order."""
        e = np.atleast_2d(np.asarray(log_emission, dtype=np.float64))
        if self.lag is None:
            self._emissions.extend(e)
            self._n += len(e)
            return np.zeros(0, np.int64)
        out = []
        A, k = self.hmm.log_transitions, self.hmm.k
        for row in e:
            if self._delta is None:
                self._delta = self.hmm.log_start + row
                self._back.append(np.full(k, -1, np.int64))
            else:
                scores = self._delta[:, None] + A
                b = scores.argmax(0)
                self._delta = scores[b, np.arange(k)] + row
                self._back.append(b)
            self._delta -= self._delta.max()      # keep the numbers small; the argmax is unchanged
            self._n += 1
            if self._n - 1 - self._decided >= self.lag:
                out.append(self._trace(int(self._delta.argmax()), self.lag))
                self._back.popleft()
                self._decided += 1
        return np.array(out, dtype=np.int64)

    def _trace(self, state: int, steps: int) -> int:
        """The state ``steps`` frames before the newest on the path ending in ``state``."""
        for j in range(len(self._back) - 1, len(self._back) - 1 - steps, -1):
            state = int(self._back[j][state])
        return state

    def flush(self) -> np.ndarray:
        """The states of every frame not decided yet (the end of the stream)."""
        if self.lag is None:
            path = viterbi(np.array(self._emissions).reshape(-1, self.hmm.k), self.hmm)
            self._emissions = []
            self._decided = self._n
            return path
        if self._delta is None or self._decided == self._n:
            return np.zeros(0, np.int64)
        m = self._n - self._decided
        path = np.empty(m, np.int64)
        state = int(self._delta.argmax())
        path[-1] = state
        for i in range(m - 1, 0, -1):
            state = int(self._back[i][state])
            path[i - 1] = state
        self._back.clear()
        self._decided = self._n
        return path


def node_hmm(clusters, train_params: np.ndarray, train_frames: np.ndarray) -> ClusterHMM:
    """The HMM of one node: its training frames' k-means labels in time order (:func:`fit_transitions`)."""
    from hierface_core.speech.context import segments_from_index

    order = np.argsort(np.asarray(train_frames), kind="stable")
    labels = clusters.labels(np.asarray(train_params)[order])
    return fit_transitions(labels, clusters.k, segments_from_index(np.asarray(train_frames)[order]))
