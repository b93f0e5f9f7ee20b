"""Tests of hierface_core.speech.silence: silence detection relative to the speech level, ramps, gain
invariance, the closed mouth, storage, the live version against the file version, and real GRID audio."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
from _shared import shared_file
from numpy.testing import assert_allclose, assert_array_equal

from hierface_core.errors import ConfigError, ModelFileError, TrainingError
from hierface_core.speech.silence import (
    DEFAULT_THRESHOLD,
    THRESHOLD_RANGE,
    SilenceModel,
    StreamingSilence,
    fit_silence,
    learn_threshold,
    raised_cosine,
)

SPEECH_LEVEL = -1.0


def speech(n: int, rng) -> np.ndarray:
    """Speech-like log energies: broad, 0..1.8 nats under a top near -0.8."""
    return rng.uniform(SPEECH_LEVEL - 1.8, SPEECH_LEVEL + 0.2, n)


def noise(n: int, rng, floor: float = -5.0, spread: float = 0.1) -> np.ndarray:
    return floor + spread * rng.standard_normal(n)


def sequence(parts, seed: int = 0, *, floor: float = -5.0, spread: float = 0.1):
    """Concatenate ("s", n) speech and ("q", n) quiet blocks; returns (energy, list of quiet (a, b))."""
    rng = np.random.default_rng(seed)
    out, quiet, t = [], [], 0
    for kind, n in parts:
        out.append(speech(n, rng) if kind == "s" else noise(n, rng, floor, spread))
        if kind == "q":
            quiet.append((t, t + n))
        t += n
    return np.concatenate(out), quiet


MODEL = SilenceModel(threshold=-2.7, hysteresis=0.3, min_frames=4, ramp=2, train_level=SPEECH_LEVEL)


# ----------------------------------------------------------------------------- ramps and detection


@pytest.mark.parametrize("ramp", [1, 2, 3, 5])
def test_raised_cosine_rises_strictly_inside_0_1(ramp):
    k = np.arange(-2, ramp + 3)
    r = raised_cosine(k, ramp)
    assert_array_equal(r[k < 0], 0.0)
    assert_array_equal(r[k >= ramp], 1.0)
    inside = r[(k >= 0) & (k < ramp)]
    assert np.all(np.diff(inside) > 0) and inside.min() > 0 and inside.max() < 1
    assert_allclose(inside + inside[::-1], 1.0)            # symmetric: exit mirrors entry
    if ramp == 2:
        assert_allclose(inside, [0.25, 0.75])


def test_short_gaps_are_not_silent_long_ones_are():
    e, quiet = sequence([("s", 40), ("q", 2), ("s", 40), ("q", 3), ("s", 40), ("q", 4), ("s", 40),
                         ("q", 12), ("s", 40)], seed=1)
    assert MODEL.silences(e) == quiet[2:]                  # 2 and 3 frames: stop closures, not silence
    w = MODEL.weights(e)
    for a, b in quiet[:2]:
        assert_array_equal(w[a:b], 0.0)
    a, b = quiet[3]
    assert_array_equal(w[a + 2:b - 2], 1.0)                # the long one rests fully in its middle
    assert_allclose(w[[a, a + 1, b - 2, b - 1]], [0.25, 0.75, 0.75, 0.25])
    a, b = quiet[2]                                        # 4 frames: ramps in and out, never fully
    assert_allclose(w[a:b], [0.25, 0.75, 0.75, 0.25])
    speech_frames = np.ones(e.size, bool)
    for a, b in quiet:
        speech_frames[a:b] = False
    assert_array_equal(w[speech_frames], 0.0)              # the mouth is free on every speech frame
    # min_frames is the setting that decides
    m3 = SilenceModel(threshold=-2.7, min_frames=3)
    assert m3.silences(e) == quiet[1:]


@pytest.mark.parametrize("ramp", [0, 1, 2, 4])
def test_ramps_are_monotone_within_0_1_and_free_on_speech(ramp):
    e, quiet = sequence([("q", 15), ("s", 30), ("q", 20), ("s", 25), ("q", 9), ("s", 30), ("q", 18)], seed=2)
    model = SilenceModel(threshold=-2.7, ramp=ramp)
    w = model.weights(e)
    assert w.min() >= 0 and w.max() <= 1
    assert model.silences(e) == quiet
    for i, (a, b) in enumerate(quiet):
        seg = w[a:b]
        peak = int(np.argmax(seg))
        assert np.all(np.diff(seg[:peak + 1]) >= 0) and np.all(np.diff(seg[peak:]) <= 0)
        if b < e.size:
            assert w[b] == 0.0                              # open again on the first speech frame
        if a > 0:
            assert w[a - 1] == 0.0                          # never closing over sound
            assert seg[0] == (1.0 if ramp == 0 else raised_cosine(0, ramp))
    assert_array_equal(w[:quiet[0][1] - ramp], 1.0)         # a file that starts silent starts closed
    assert w[-1] == 1.0                                     # and one that ends silent stays closed
    if ramp == 0:
        assert set(np.unique(w)) == {0.0, 1.0}


def test_hysteresis_keeps_a_silence_whole_through_noise_bursts():
    e, quiet = sequence([("s", 40), ("q", 20), ("s", 40)], seed=3)
    level = MODEL.speech_level(e)
    burst = e.copy()
    burst[50] = level + MODEL.threshold + 0.5 * MODEL.hysteresis   # above the threshold, within the margin
    assert MODEL.silences(burst) == quiet
    burst[50] = level + MODEL.threshold + 1.5 * MODEL.hysteresis   # above the margin: two silences
    assert MODEL.silences(burst) == [(40, 50), (51, 60)]


@pytest.mark.parametrize("gain", [-5.0, -2.3, 1.1, 4.0])     # 0.007x .. 55x in amplitude
def test_weights_do_not_depend_on_the_recording_level(gain):
    e, _ = sequence([("q", 12), ("s", 50), ("q", 6), ("s", 60), ("q", 30), ("s", 20), ("q", 3), ("s", 10)], seed=4)
    w = MODEL.weights(e)
    assert 0 < (w > 0).mean() < 1
    assert_array_equal(MODEL.weights(e + gain), w)
    # an absolute threshold would not survive this: the same file 2.3 nats quieter is still mostly speech
    assert (MODEL.weights(e - 2.3) > 0).mean() == (w > 0).mean()


def test_segments_split_silences_and_their_ends_have_no_ramps():
    e, _ = sequence([("s", 30), ("q", 20), ("s", 30)], seed=5)
    seg = np.r_[np.zeros(40, int), np.ones(40, int)]        # a landmark gap after frame 39
    assert MODEL.silences(e, segments=seg) == [(30, 40), (40, 50)]
    w = MODEL.weights(e, segments=seg)
    assert_allclose(w[30:40], [0.25, 0.75] + [1.0] * 8)     # closed up to the segment's end
    assert_allclose(w[40:50], [1.0] * 8 + [0.75, 0.25])     # and from the next one's start
    with pytest.raises(ValueError):
        MODEL.weights(e, segments=seg[:-1])


def test_speech_without_pauses_is_never_clamped_and_mostly_silent_files_are_not_judged():
    rng = np.random.default_rng(6)
    assert (MODEL.weights(speech(300, rng)) == 0).all()     # a sentence trimmed tight: free throughout
    # the documented limit: with more than 95% silence the 95th percentile is the noise itself
    e, quiet = sequence([("s", 10), ("q", 300)], seed=7)
    assert MODEL.speech_level(e) < -4.0 and MODEL.silences(e) == []
    assert MODEL.silences(e, level=SPEECH_LEVEL) == quiet    # given the speaker's level, it is found


def test_bad_settings_and_inputs_raise_typed_errors():
    for bad in (dict(threshold=0.0), dict(threshold=0.5), dict(threshold=float("nan")), dict(threshold=True),
                dict(hysteresis=-0.1), dict(threshold=-0.2, hysteresis=0.3), dict(min_frames=0),
                dict(min_frames=2.5), dict(ramp=-1), dict(ramp="2"), dict(threshold_source="guess"),
                dict(closed={"mouth": [[1.0, 2.0]]}), dict(closed={"mouth": [np.nan]}), dict(silent_share=2.0)):
        with pytest.raises(ConfigError):
            SilenceModel(**bad)
    with pytest.raises(ValueError):
        MODEL.weights(np.array([[1.0, 2.0]]))
    with pytest.raises(ValueError):
        MODEL.weights(np.array([-1.0, np.nan, -2.0]))
    with pytest.raises(ConfigError):
        StreamingSilence(MODEL, lag=-1)


# ----------------------------------------------------------------------------- learning


def test_threshold_is_learnt_in_the_valley_above_the_noise_floor():
    e, _ = sequence([("s", 80), ("q", 15)] * 8, seed=8, floor=-4.5, spread=0.15)
    rel = e - np.percentile(e, 95)
    thr, source = learn_threshold(rel)
    assert source == "learnt"
    floor_rel = -4.5 - np.percentile(e, 95)
    lowest_speech = SPEECH_LEVEL - 1.8 - np.percentile(e, 95)
    assert floor_rel + 0.3 < thr < lowest_speech               # between the noise and the quietest speech
    # a studio's digital silence, 8 nats down: the middle of that empty valley is clipped to the
    # lowest threshold that still finds an ordinary microphone's noise floor
    e, _ = sequence([("s", 80), ("q", 15)] * 8, seed=8, floor=-9.0, spread=0.05)
    assert learn_threshold(e - np.percentile(e, 95)) == (THRESHOLD_RANGE[0], "learnt")
    # no silence to learn from: the documented default
    assert learn_threshold(speech(500, np.random.default_rng(9)) - SPEECH_LEVEL) == (DEFAULT_THRESHOLD, "default")


def _training(seed: int = 10):
    """Training frames: speech with bilabial closures, silences where the mouth is partly closed."""
    rng = np.random.default_rng(seed)
    e, quiet = sequence([("s", 60), ("q", 20)] * 6 + [("s", 60)], seed=seed, floor=-4.5, spread=0.15)
    n = e.size
    silent = np.zeros(n, bool)
    for a, b in quiet:
        silent[a:b] = True
    opening = rng.uniform(0.3, 1.0, n)
    rest = silent & (rng.random(n) < 0.5)                   # half the silent frames: lips together
    bilabial = ~silent & (rng.random(n) < 0.15)             # closures inside speech: pressed lips
    opening[rest] = rng.uniform(0.0, 0.01, rest.sum())
    opening[bilabial] = rng.uniform(0.0, 0.01, bilabial.sum())
    params = np.zeros((n, 3))
    params[:] = [5.0, 5.0, 5.0]                              # open mouths
    params[rest] = [1.0, -1.0, 0.5]                           # the resting closed mouth
    params[bilabial] = [-3.0, 2.0, 0.0]                       # pressed lips
    return e, opening, {"mouth": params, "jaw": params[:, :2] * 2}, rest, bilabial


def test_the_closed_mouth_comes_from_the_most_closed_silent_frames():
    e, opening, params, rest, _ = _training()
    opening[5] = np.nan                                       # a frame without landmarks is skipped
    m = fit_silence(e, opening, params)
    assert m.threshold_source == "learnt" and m.closed_source == "silent"
    assert_allclose(m.closed["mouth"], [1.0, -1.0, 0.5])      # the resting mouth, not the pressed lips
    assert_allclose(m.closed["jaw"], [2.0, -2.0])
    assert 0.0 <= m.closed_opening <= 0.01
    assert m.n_closed >= 3 and 0.1 < m.silent_share < 0.3
    assert m.train_level == pytest.approx(np.percentile(e, 95))


def test_the_closed_mouth_falls_back_to_the_most_closed_frames_overall():
    e, opening, params, rest, bilabial = _training()
    opening[rest] = 0.5                                      # nobody closes their mouth in silence
    m = fit_silence(e, opening, params)
    assert m.closed_source == "most-closed"
    assert_allclose(m.closed["mouth"], [-3.0, 2.0, 0.0])
    assert 3 <= m.n_closed <= bilabial.sum() and m.closed_opening <= 0.01


def test_fit_rejects_what_it_cannot_learn_from():
    e, opening, params, _, _ = _training()
    with pytest.raises(TrainingError):
        fit_silence(e, np.full(e.size, np.nan), params)
    with pytest.raises(ValueError):
        fit_silence(e, opening[:-1], params)
    with pytest.raises(ValueError):
        fit_silence(e, opening, {"mouth": params["mouth"][:-1]})
    with pytest.raises(ConfigError):
        fit_silence(e, opening, params, ramp=-2)
    given = fit_silence(e, opening, params, threshold=-3.5)
    assert given.threshold == -3.5 and given.threshold_source == "given"


def test_blend_moves_each_node_toward_its_closed_mouth():
    m = SilenceModel(closed={"mouth": [1.0, 2.0], "jaw": [0.0]})
    c = {"mouth": np.array([[3.0, 4.0], [3.0, 4.0], [3.0, 4.0]]), "jaw": np.array([[2.0], [2.0], [2.0]])}
    out = m.blend(c, [0.0, 0.5, 1.0])
    assert_allclose(out["mouth"], [[3.0, 4.0], [2.0, 3.0], [1.0, 2.0]])
    assert_allclose(out["jaw"], [[2.0], [1.0], [0.0]])
    assert list(out) == ["mouth", "jaw"] and c["mouth"][2, 0] == 3.0     # inputs untouched
    with pytest.raises(ValueError):
        m.blend({"brow": np.zeros((3, 1))}, [0.0, 0.5, 1.0])
    with pytest.raises(ValueError):
        m.blend(c, [0.0, 0.5, 1.5])


# ----------------------------------------------------------------------------- storage


def test_arrays_round_trip_through_an_npz_without_pickle():
    e, opening, params, _, _ = _training()
    m = fit_silence(e, opening, params)
    arrays = m.to_arrays("silence")
    assert all(np.asarray(a).dtype.kind in "iuf" for a in arrays.values())
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    buf.seek(0)
    with np.load(buf, allow_pickle=False) as npz:
        back = SilenceModel.from_arrays(dict(npz), "silence")
    assert back == m                                          # every field but the arrays
    assert list(back.closed) == list(m.closed)
    for node in m.closed:
        assert_array_equal(back.closed[node], m.closed[node])
    assert_array_equal(back.weights(e), m.weights(e))
    bad = dict(arrays)
    del bad["silence.ramp"]
    with pytest.raises(ModelFileError):
        SilenceModel.from_arrays(bad, "silence")
    for key, value in (("silence.closed_source", np.array(7)), ("silence.threshold", np.array(0.4)),
                       ("silence.min_frames", np.array([4, 4]))):
        with pytest.raises(ModelFileError):
            SilenceModel.from_arrays({**arrays, key: value}, "silence")


# ----------------------------------------------------------------------------- streaming


def stream_weights(model, e, lag, *, level=None, chunk=1, **kw):
    s = StreamingSilence(model, lag, level=level, **kw)
    parts = [s.push(e[i:i + chunk]) for i in range(0, e.size, chunk)] + [s.flush()]
    return np.concatenate(parts)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("chunk", [1, 7])
def test_a_stream_with_enough_lookahead_gives_the_files_weights(seed, chunk):
    parts = [("q", 9), ("s", 30), ("q", 3), ("s", 20), ("q", 4), ("s", 25), ("q", 5), ("s", 15), ("q", 25),
             ("s", 40), ("q", 2)]
    e, _ = sequence(parts, seed=seed)
    for min_frames, ramp in ((4, 2), (4, 3), (6, 1), (1, 0)):
        m = SilenceModel(threshold=-2.7, min_frames=min_frames, ramp=ramp)
        lag = max(min_frames - 1, ramp)
        level = m.speech_level(e)
        assert_array_equal(stream_weights(m, e, lag, level=level, chunk=chunk), m.weights(e, level=level))
        if lag > 0:   # one frame less look-ahead is not enough: the test can tell
            assert not np.array_equal(stream_weights(m, e, lag - 1, level=level), m.weights(e, level=level))


@pytest.mark.parametrize("lag, expected", [
    (0, [0, 0, 0, 0.25, 0.75, 1, 1, 1, 1, 1, 0]),            # enters 3 frames late, released in one step
    (1, [0, 0, 0.25, 0.75, 1, 1, 1, 1, 1, 0.25, 0]),
    (2, [0, 0.25, 0.75, 1, 1, 1, 1, 1, 0.75, 0.25, 0]),
    (3, [0.25, 0.75, 1, 1, 1, 1, 1, 1, 0.75, 0.25, 0]),       # = the file version
])
def test_a_live_stream_enters_late_and_leaves_on_time(lag, expected):
    e, quiet = sequence([("s", 40), ("q", 10), ("s", 40)], seed=11)
    level = MODEL.speech_level(e)
    w = stream_weights(MODEL, e, lag, level=level)
    assert_allclose(w[40:51], expected)
    assert_array_equal(w[:40], 0.0) and assert_array_equal(w[51:], 0.0)


def test_a_stream_outputs_each_weight_from_what_it_has_heard():
    e, _ = sequence([("s", 30), ("q", 12), ("s", 30)], seed=12)
    other = e.copy()
    other[45:] = -5.0                                        # a different future from frame 45 on
    for lag in (0, 2):
        a, b = StreamingSilence(MODEL, lag), StreamingSilence(MODEL, lag)
        out_a = np.concatenate([a.push(x) for x in e[:45]])
        out_b = np.concatenate([b.push(x) for x in other[:45]])
        assert out_a.size == 45 - lag
        assert_array_equal(out_a, out_b)


def test_the_running_level_adapts_to_the_gain_after_the_first_second():
    parts = [("s", 40), ("q", 20), ("s", 60), ("q", 8), ("s", 50), ("q", 30), ("s", 40)]
    e, quiet = sequence(parts, seed=13)
    ref = stream_weights(MODEL, e, 0)
    assert_allclose(ref[60:], stream_weights(MODEL, e, 0, level=MODEL.speech_level(e))[60:], atol=0.0)
    for gain in (-2.3, 1.1):
        w = stream_weights(MODEL, e + gain, 0)
        assert_array_equal(w[60:], ref[60:])
    # 2.3 nats quieter than the training speaker: speech is judged as speech once its own level is in
    w = stream_weights(MODEL, e - 2.3, 0)
    for a, b in ((60, 120), (128, 178)):
        assert_array_equal(w[a:b], 0.0)


def test_a_long_silence_holds_the_running_level():
    rng = np.random.default_rng(14)
    e = np.concatenate([speech(100, rng), rng.uniform(-5.5, -3.5, 1000), speech(100, rng)])  # 40 s of noise
    w = stream_weights(MODEL, e, 0)
    assert_array_equal(w[110:1100], 1.0)
    assert_array_equal(w[1100:], 0.0)
    # the level is held at the speech's, not fed the noise: a 10 s running percentile of the last
    # 250 frames would have sunk to the noise, under which noise is "speech"
    s = StreamingSilence(MODEL, 0, window=250)
    s.push(e[:100])
    speech_level = s.level
    s.push(e[100:1100])
    assert s.level == pytest.approx(speech_level, abs=0.05)    # only the unconfirmed first frames went in
    assert np.percentile(e[850:1100], 95) < speech_level - 2.0


# ----------------------------------------------------------------------------- real recordings


@pytest.fixture(scope="module")
def cnn2_model(shared_data: Path) -> SilenceModel:
    from hierface_core.evaluation.metrics import iod, opening
    from hierface_core.files.audio import load_audio
    from hierface_core.files.pts import read_landmarks
    from hierface_core.speech.mfcc import frame_log_energy

    audio = load_audio(shared_file(shared_data, "cnn2/cnn2_train.mp4"))
    lm = read_landmarks(shared_file(shared_data, "cnn2/cnn2_train.landmarks.json"))
    n = lm.points.shape[0]
    e = frame_log_energy(audio.samples, audio.rate, n_frames=n)
    o = opening(lm.points) / np.nanmedian(iod(lm.points))
    return fit_silence(e, o, {"lips": lm.points[:, 62:82].reshape(n, -1)})


def test_the_newsreaders_threshold_and_closed_mouth(cnn2_model):
    m = cnn2_model
    assert m.threshold_source == "learnt" and -2.85 < m.threshold < -2.6     # measured: -2.72
    assert m.closed_source == "silent" and m.n_closed >= 3
    assert m.closed_opening < 0.01                           # lips together (opening / IOD)
    assert 0.05 < m.silent_share < 0.3


def test_a_grid_clips_leading_and_trailing_silence_are_found(shared_data, cnn2_model):
    from hierface_core.evaluation.metrics import iod, opening
    from hierface_core.files.audio import load_audio
    from hierface_core.files.pts import read_landmarks
    from hierface_core.speech.mfcc import frame_log_energy

    audio = load_audio(shared_file(shared_data, "speech/bbaf2n.mpg"))
    lm = read_landmarks(shared_file(shared_data, "speech/bbaf2n.landmarks.json"))
    n = lm.points.shape[0]
    e = frame_log_energy(audio.samples, audio.rate, n_frames=n)
    w = cnn2_model.weights(e)                                # another speaker, another microphone and level
    assert_array_equal(w[:20], 1.0)                          # "bin blue at f two now" starts at frame 25
    assert_array_equal(w[66:], 1.0)                          # and has ended by frame 54
    assert_array_equal(w[25:50], 0.0)
    assert 0.3 < (w > 0).mean() < 0.75
    o = opening(lm.points) / np.nanmedian(iod(lm.points))
    assert o[w == 1][-5:].max() < 0.02                       # the speaker's own mouth is closed there
    for gain in (0.1, 3.0):                                  # the same clip quieter and louder
        scaled = frame_log_energy(audio.samples.astype(np.float64) * gain, audio.rate, n_frames=n)
        assert np.abs(cnn2_model.weights(scaled) - w).max() < 1e-9
