"""Viterbi over the clusters in the one pipeline: a file decoded whole, a stream with a fixed lag."""

from __future__ import annotations

import numpy as np
import pytest

from hierface_core.errors import ConfigError
from hierface_core.evaluation import metrics
from hierface_core.files.audio import load_audio
from hierface_core.files.pts import read_landmarks
from hierface_core.speech_appearance.temporal import node_hmm, viterbi
from hierface_core.synthesis.parent_approximation import merged_shapes
from hierface_core.synthesis.predict import FramePipeline, speech_features, synthesize

from _streams import one_frame


@pytest.fixture(scope="module")
def clip(model, sample_test_clip):
    seq = read_landmarks(sample_test_clip.landmarks_path)
    audio = load_audio(sample_test_clip.audio_path)
    return speech_features(model, audio, n_frames=seq.n_frames), seq, model.mfcc.features(audio, n_frames=seq.n_frames)


def _jitter(c):
    return float(np.mean(c[1:] != c[:-1]))


def test_a_file_takes_the_viterbi_path_and_flips_less(model, clip):
    feats, seq, _ = clip
    plain = synthesize(model, feats)
    hmm = synthesize(model, feats, temporal="viterbi")
    for name, node in model.nodes.items():
        want = viterbi(-0.5 * node.clusters.distances(hmm.speech), node_hmm(node.clusters, node.train_params,
                                                                            model.train_frames))
        np.testing.assert_array_equal(hmm.clusters[name], want)
        assert _jitter(hmm.clusters[name]) < _jitter(plain.clusters[name])
    # the estimate follows the chosen clusters (eqs 9-11 with Viterbi's cluster), and still the mouth
    assert not np.allclose(hmm.params["mouth"], plain.params["mouth"])
    assert metrics.r_open(merged_shapes(model, hmm.params), seq.points) > 0.5


def test_live_viterbi_takes_its_lag_from_the_look_ahead(model, clip):
    _, _, raw = clip
    for lag in (0, 1, 2):
        s = FramePipeline.live(model, lag=lag, temporal="viterbi")
        assert s.lag == lag
        got = [one_frame(s, row) for row in raw]
        assert sum(g is None for g in got) == lag     # the first lag frames wait
        rest = s.flush()
        assert rest.n_frames == lag
    # the look-ahead goes to Viterbi first: with lag 2, the smoothing is causal
    p = FramePipeline(model, lag=2, temporal="viterbi", running_normalisation=True)
    assert next(iter(p.smoothers.values())).lag == 0 and p._decoders["mouth"].lag == 2


def test_an_unknown_temporal_model_is_refused(model):
    with pytest.raises(ConfigError, match="temporal"):
        FramePipeline(model, temporal="hmm")
