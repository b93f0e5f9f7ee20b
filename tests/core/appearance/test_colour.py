"""Known-answer tests of :mod:`hierface_core.appearance.colour` (YIQ and NearestSource).

Conventions of the module: images are OpenCV BGR (channel 0 blue, 2 red), Y is on the 0..255
scale of the input, and the matrix is the NTSC 1953 one: Y = 0.299 R + 0.587 G + 0.114 B,
I = 0.595716 R - 0.274453 G - 0.321263 B, Q = 0.211456 R - 0.522591 G + 0.311135 B.
The expected numbers below are those coefficients typed out, not read from the module.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from numpy.testing import assert_allclose

from hierface_core.appearance.colour import NearestSource, bgr_to_luma, bgr_to_yiq, yiq_planes_to_bgr, yiq_to_bgr

from _numeric import assert_close

# (R, G, B) -> (Y, I, Q) per unit of each primary, NTSC.
NTSC = {"R": (0.299, 0.595716, 0.211456),
        "G": (0.587, -0.274453, -0.522591),
        "B": (0.114, -0.321263, 0.311135)}
CUBE = np.array(list(itertools.product([0, 255], repeat=3)), dtype=np.uint8)  # 8 corners, BGR


def _random_bgr(shape=(64, 48, 3), seed=0):
    return np.random.default_rng(seed).integers(0, 256, size=shape, dtype=np.uint8)


# -- known values ----------------------------------------------------------------------------------


@pytest.mark.parametrize("name, bgr", [("B", (255, 0, 0)), ("G", (0, 255, 0)), ("R", (0, 0, 255))])
def test_primaries_give_the_ntsc_coefficients(name, bgr):
    """Pure blue, green and red (in BGR order) give 255 times the NTSC column of that primary."""
    yiq = bgr_to_yiq(np.array(bgr, dtype=np.uint8))
    assert yiq.dtype == np.float32
    assert_close(yiq, 255.0 * np.array(NTSC[name]))


def test_white_is_y_255_with_no_chroma_and_black_is_zero():
    """White has Y = 255 and I = Q = 0 (each chroma row sums to zero); black is all zero; a grey
    level v has Y = v and no chroma."""
    assert_close(bgr_to_yiq(np.array([255, 255, 255], np.uint8)), [255.0, 0.0, 0.0])
    assert_allclose(bgr_to_yiq(np.array([0, 0, 0], np.uint8)), [0.0, 0.0, 0.0], atol=0)
    grey = np.array([[v, v, v] for v in (1, 77, 128, 200)], np.uint8)
    assert_close(bgr_to_yiq(grey), [[1, 0, 0], [77, 0, 0], [128, 0, 0], [200, 0, 0]])


def test_a_mixed_colour_by_hand():
    """BGR (10, 20, 30), i.e. R=30 G=20 B=10: Y = 8.97 + 11.74 + 1.14 = 21.85,
    I = 17.87148 - 5.48906 - 3.21263 = 9.16979, Q = 6.34368 - 10.45182 + 3.11135 = -0.99679."""
    yiq = bgr_to_yiq(np.array([10, 20, 30], np.uint8))
    assert_close(yiq, [21.85, 9.16979, -0.99679])
    assert_close(bgr_to_luma(np.array([[[10, 20, 30]]], np.uint8)), [[21.85]])


def test_yiq_to_bgr_of_known_values_rounds_and_clips():
    """Grey YIQ (v, 0, 0) gives BGR (v, v, v), rounded to nearest; Y beyond 0..255 is clipped; the
    red primary's YIQ gives pure red back in BGR order; pure I and pure Q give the hand-computed
    colours of the NTSC inverse."""
    out = yiq_to_bgr(np.array([[128.0, 0, 0], [100.4, 0, 0], [100.6, 0, 0], [300.0, 0, 0], [-20.0, 0, 0]],
                              np.float32))
    assert out.dtype == np.uint8
    np.testing.assert_array_equal(out, [[128] * 3, [100] * 3, [101] * 3, [255] * 3, [0] * 3])
    red = 255.0 * np.array(NTSC["R"], np.float32)
    np.testing.assert_array_equal(yiq_to_bgr(red), [0, 0, 255])
    # Pure I and pure Q through the NTSC inverse, R = Y + 0.95630 I + 0.62102 Q,
    # G = Y - 0.27212 I - 0.64738 Q, B = Y - 1.10699 I + 1.70462 Q:
    # (128, 40, 0) -> RGB (166.25, 117.12, 83.72); (128, 0, 40) -> RGB (152.84, 102.10, 196.18).
    np.testing.assert_array_equal(yiq_to_bgr(np.array([[128.0, 40.0, 0.0], [128.0, 0.0, 40.0]], np.float32)),
                                  [[84, 117, 166], [196, 102, 153]])


# -- round trips and agreement ---------------------------------------------------------------------


def test_round_trip_is_exact_on_the_cube_corners_and_random_colours():
    """BGR -> YIQ -> BGR returns every colour-cube corner and 3072 random colours exactly (the
    error before rounding is far below half a level)."""
    np.testing.assert_array_equal(yiq_to_bgr(bgr_to_yiq(CUBE)), CUBE)
    img = _random_bgr()
    np.testing.assert_array_equal(yiq_to_bgr(bgr_to_yiq(img)), img)


def test_corners_map_to_the_sums_of_their_primaries():
    """Each corner's YIQ is the sum of the NTSC columns of the primaries it contains (linearity)."""
    for bgr in CUBE:
        want = np.zeros(3)
        for ch, name in zip(bgr, "BGR"):
            if ch:
                want += 255.0 * np.array(NTSC[name])
        assert_close(bgr_to_yiq(bgr), want)


def test_yiq_planes_to_bgr_agrees_with_yiq_to_bgr_on_real_colours():
    """The OpenCV fast path and the numpy path give identical uint8 images for YIQ planes of a real
    image (values a hair from integers, so no rounding ties) and return the image itself."""
    img = _random_bgr(seed=1)
    yiq = bgr_to_yiq(img)
    fast = yiq_planes_to_bgr(yiq[..., 0], yiq[..., 1:])
    assert fast.dtype == np.uint8 and fast.shape == img.shape
    np.testing.assert_array_equal(fast, yiq_to_bgr(yiq))
    np.testing.assert_array_equal(fast, img)


def test_yiq_planes_to_bgr_clips_like_yiq_to_bgr_outside_the_gamut():
    """Out-of-gamut YIQ (Y from -40 to 300, strong chroma) is clipped to 0..255 by both paths: a
    negative channel becomes 0, not its absolute value; agreement is exact except at most a
    rounding tie or two (half-even versus half-up), never by more than one level."""
    rng = np.random.default_rng(2)
    y = rng.uniform(-40, 300, size=(40, 50)).astype(np.float32)
    iq = rng.uniform(-120, 120, size=(40, 50, 2)).astype(np.float32)
    fast = yiq_planes_to_bgr(y, iq)
    slow = yiq_to_bgr(np.dstack([y, iq]))
    diff = np.abs(fast.astype(int) - slow.astype(int))
    assert diff.max() <= 1
    assert (diff > 0).sum() <= 3
    np.testing.assert_array_equal(yiq_planes_to_bgr(np.full((1, 1), -50, np.float32),
                                                    np.zeros((1, 1, 2), np.float32)), [[[0, 0, 0]]])
    np.testing.assert_array_equal(yiq_planes_to_bgr(np.full((1, 1), 300, np.float32),
                                                    np.zeros((1, 1, 2), np.float32)), [[[255, 255, 255]]])


def test_bgr_to_luma_is_the_y_of_bgr_to_yiq():
    """bgr_to_luma equals channel 0 of bgr_to_yiq on a random image and the cube corners."""
    img = _random_bgr(seed=3)
    luma = bgr_to_luma(img)
    assert luma.dtype == np.float32 and luma.shape == img.shape[:2]
    assert_close(luma, bgr_to_yiq(img)[..., 0])
    assert_close(bgr_to_luma(CUBE[None]), bgr_to_yiq(CUBE)[None, :, 0])


# -- NearestSource ---------------------------------------------------------------------------------


def _line_source(hysteresis=0.8):
    """Two training frames at c = 0 and c = 10 (1-d parameters)."""
    return NearestSource(np.array([[0.0], [10.0]]), hysteresis=hysteresis)


def test_nearest_source_without_history_picks_the_nearest_frame():
    """The first call has no current frame: it takes the nearest, whatever the hysteresis; in 2-d
    the nearest by Euclidean distance (not by any one coordinate)."""
    assert _line_source()(np.array([[8.0]])).tolist() == [1]
    assert _line_source()(np.array([[4.9]])).tolist() == [0]
    src = NearestSource(np.array([[0.0, 0.0], [3.0, 4.0], [-1.0, 0.0], [2.5, -4.0]]), hysteresis=0.5)
    out = src(np.array([2.9, 3.9]))  # a single frame may be 1-d
    assert out.dtype == np.int64 and out.tolist() == [1]


def test_hysteresis_keeps_the_current_frame_until_another_is_clearly_nearer():
    """With frames at 0 and 10 and hysteresis 0.8, leaving frame 0 needs 10 - x < 0.8 x, i.e.
    x > 50/9 = 5.556; x = 5.5 (already nearer to 10) keeps frame 0, x = 5.56 switches. Coming back
    needs x < 0.8 (10 - x), i.e. x < 40/9 = 4.444: 4.45 keeps frame 1, 4.44 switches."""
    src = _line_source()
    seq = np.array([[1.0], [5.5], [5.55], [5.56], [5.0], [4.45], [4.44], [9.0]])
    assert src(seq).tolist() == [0, 0, 0, 1, 1, 1, 0, 1]


def test_hysteresis_state_carries_across_calls_and_reset_clears_it():
    """Frame-by-frame calls give the same sources as one call over the sequence; reset forgets the
    current frame, so 5.5 then goes to the nearest (1) instead of staying on 0."""
    src = _line_source()
    assert src(np.array([[1.0]])).tolist() == [0]
    assert src(np.array([[5.5]])).tolist() == [0]
    src.reset()
    assert src.current is None
    assert src(np.array([[5.5]])).tolist() == [1]
    assert src.current == 1


def test_hysteresis_one_is_plain_nearest_neighbour():
    """hysteresis = 1 switches as soon as another frame is strictly nearer: on random 4-d data the
    sources equal the brute-force nearest training frame of every query."""
    rng = np.random.default_rng(5)
    train = rng.normal(size=(15, 4))
    queries = rng.normal(size=(60, 4))
    brute = np.argmin(((queries[:, None, :] - train[None]) ** 2).sum(-1), axis=1)
    np.testing.assert_array_equal(NearestSource(train, hysteresis=1.0)(queries), brute)
    # And on the line: 5.01 is nearer to 10 than to 0, so it switches at once.
    assert _line_source(1.0)(np.array([[1.0], [5.01], [4.99]])).tolist() == [0, 1, 0]


def test_hysteresis_is_on_distance_not_squared_distance():
    """The rule compares distances (d_new < h d_cur), i.e. squared distances against h^2: with
    h = 0.5 on the 0 / 10 line, x = 6.6 (d 3.4 vs 6.6: 3.4 > 3.3) stays and x = 6.7 (3.3 < 3.35)
    switches; a rule on squared distances with h (not h^2) would switch already at x = 5.9."""
    src = _line_source(0.5)
    assert src(np.array([[0.0], [5.9], [6.6], [6.7]])).tolist() == [0, 0, 0, 1]
