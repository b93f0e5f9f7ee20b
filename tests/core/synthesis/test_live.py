"""Live animation (synthesis/live.py): audio blocks in, the frames a file would give out, as soon as they can be."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hierface_core.files.audio import load_audio
from hierface_core.speech.stream import MfccStream
from hierface_core.synthesis.live import LiveAnimator
from hierface_core.synthesis.predict import FramePipeline
from hierface_core.synthesis.render import FrameRenderer


@pytest.fixture(scope="module")
def audio(sample_test_clip):
    a = load_audio(sample_test_clip.audio_path)
    return a.samples[: int(2.0 * a.rate)], a.rate


def _stream(live, samples, block):
    frames = []
    for i in range(0, len(samples), block):
        frames += live.push(samples[i:i + block])
    return frames + live.flush()


@pytest.mark.parametrize("block_ms", [7, 20, 130])
def test_live_frames_are_the_pipeline_rendered_frame_by_frame(model, audio, block_ms):
    """Whatever the block size: one frame per 40 ms, equal to the causal pipeline's parameters rendered in order."""
    samples, rate = audio
    live = LiveAnimator(model, rate, size=(128, 128))
    frames = _stream(live, samples, max(1, rate * block_ms // 1000))
    assert [f.index for f in frames] == list(range(int(len(samples) / rate * model.fps)))
    feats = np.concatenate([(s := MfccStream(rate, model.mfcc)).push(samples), s.flush()])
    params = FramePipeline(model, lag=0, running_normalisation=True).push(feats).params
    want = FrameRenderer(model, output_size=(128, 128)).render(params)
    got = np.stack([f.image for f in frames])
    assert got.shape == want.frames.shape
    assert np.abs(got.astype(int) - want.frames).max() <= 1      # float32 summation order only
    np.testing.assert_allclose(np.stack([f.shape for f in frames]), want.shapes, atol=1e-6)


def test_a_frame_never_comes_before_its_audio(model, audio):
    """Frame i needs at least (i + 1 + lag) * 40 ms of audio; the counts only grow."""
    samples, rate = audio
    for lag in (0, 2):
        live = LiveAnimator(model, rate, size=(64, 64), lag=lag)
        frames = []
        for i in range(0, len(samples), rate // 100):
            frames += live.push(samples[i:i + rate // 100])
        needed = [f.samples_needed for f in frames]
        assert needed == sorted(needed)
        per = rate / model.fps
        assert all(f.samples_needed >= (f.index + 1 + lag) * per - 1 for f in frames)


def test_processing_time_is_measured_on_the_given_clock(model, audio):
    samples, rate = audio
    ticks = itertools.count(0.0, 0.004)               # every clock read advances 4 ms
    live = LiveAnimator(model, rate, size=(64, 64), clock=lambda: next(ticks))
    frames = live.push(samples[: rate // 2])
    assert frames and all(abs(f.processing_s - 0.004) < 1e-9 for f in frames)


def test_reset_starts_a_new_stream(model, audio):
    samples, rate = audio
    live = LiveAnimator(model, rate, size=(64, 64))
    a = _stream(live, samples[: rate], rate // 10)
    live.reset()
    b = _stream(live, samples[: rate], rate // 10)
    assert [f.index for f in a] == [f.index for f in b]
    assert all((x.image == y.image).all() for x, y in zip(a, b))
