"""Speech context windows: whole sequences and streams give the same windows; live look-ahead pads with the newest."""

from __future__ import annotations

import numpy as np
import pytest

from hierface_core.speech.context import ContextWindow, segments_from_index, stack_context


def test_stack_context_known_answer():
    f = np.arange(5.0)[:, None] * [1, 10]                      # frame t = (t, 10 t)
    w = stack_context(f, 1)
    assert w.shape == (5, 6)
    np.testing.assert_array_equal(w[0], [0, 0, 0, 0, 1, 10])   # edge: frame 0 repeated before it
    np.testing.assert_array_equal(w[2], [1, 10, 2, 20, 3, 30])
    np.testing.assert_array_equal(w[4], [3, 30, 4, 40, 4, 40])
    # a gap in the frame numbers is a segment: no window crosses it
    seg = segments_from_index([0, 1, 2, 7, 8])
    w = stack_context(f, 1, seg)
    np.testing.assert_array_equal(w[2], [1, 10, 2, 20, 2, 20])
    np.testing.assert_array_equal(w[3], [3, 30, 3, 30, 4, 40])
    np.testing.assert_array_equal(stack_context(f, 0), f)
    with pytest.raises(ValueError):
        stack_context(f, -1)


@pytest.mark.parametrize("context", [0, 1, 2, 4])
@pytest.mark.parametrize("chunk", [1, 3, 50])
def test_a_stream_with_full_lookahead_gives_the_whole_sequences_windows(context, chunk):
    rng = np.random.default_rng(context + chunk)
    f = rng.normal(size=(23, 3))
    cw = ContextWindow(context)
    parts = [cw.push(f[i:i + chunk]) for i in range(0, len(f), chunk)] + [cw.flush()]
    got = np.concatenate([p for p in parts if p.size])
    np.testing.assert_allclose(got, stack_context(f, context))
    # each window is out as soon as its look-ahead is in
    cw.reset()
    out = [len(cw.push(row)) for row in f]
    assert out == [0] * min(context, len(f)) + [1] * (len(f) - context)


def test_short_lookahead_repeats_the_newest_frame_for_the_future():
    f = np.arange(6.0)[:, None]
    cw = ContextWindow(2, lookahead=1)
    assert cw.push(f[0]).size == 0
    w = cw.push(f[1])                          # frame 0, with frame 1 heard and frame 2 not yet
    np.testing.assert_array_equal(w, [[0, 0, 0, 1, 1]])
    w = cw.push(f[2])
    np.testing.assert_array_equal(w, [[0, 0, 1, 2, 2]])
    rest = cw.flush()
    np.testing.assert_array_equal(rest, [[0, 1, 2, 2, 2]])     # frame 2 at the end: nothing after it
    with pytest.raises(ValueError):
        ContextWindow(1, lookahead=2)


def test_smooth_frames_is_the_files_smoothing_within_each_segment():
    from hierface_core.speech.context import smooth_frames
    from hierface_core.synthesis.predict import FrameSmoother

    rng = np.random.default_rng(0)
    x = rng.normal(size=(23, 3))
    seg = np.array([0] * 10 + [1] * 13)
    got = smooth_frames(x, 5, seg)
    for r in (slice(0, 10), slice(10, 23)):
        sm = FrameSmoother(5)
        want = [y for row in x[r] if (y := sm.push(row)) is not None] + sm.flush()
        np.testing.assert_allclose(got[r], np.array(want), atol=1e-12)
    np.testing.assert_array_equal(smooth_frames(x, 1), x)
    assert smooth_frames(x, 5).std(0).max() < x.std(0).min()
