"""The Playback tab's logic without a window: the frame follower and the live session's latency bookkeeping."""

from __future__ import annotations

import numpy as np
import pytest

from app.playback.follow import FrameFollower
from app.playback.jobs import ExportPaths, preview_size


class ClockPlayer:
    """A player whose position is whatever the test sets."""

    def __init__(self):
        self.t = 0.0

    def position_s(self) -> float:
        return self.t


def test_follower_answers_the_frame_of_the_clock_once():
    p = ClockPlayer()
    f = FrameFollower(p, 25.0, 100)
    assert f.poll() == 0
    f.shown(0)
    assert f.poll() is None                 # still frame 0: nothing to draw
    p.t = 0.039
    assert f.poll() is None
    p.t = 0.041
    assert f.poll() == 1
    p.t = 10.0                              # beyond the clip: the last frame
    assert f.poll() == 99


def test_follower_drift_is_shown_minus_playing_after_drawing():
    """A frame drawn late, while the device already plays the next frame's audio, has drift -1."""
    p = ClockPlayer()
    f = FrameFollower(p, 25.0, 100)
    p.t = 0.079
    frame = f.poll()
    assert frame == 1
    assert f.shown(frame) == 0
    p.t = 0.081                             # drawing took 2 ms: frame 2's audio has begun
    frame = f.poll()
    p.t = 0.125                             # ... and this one took 44 ms
    assert f.shown(frame) == -1
    assert f.drifts() == [0, -1]
    assert f.worst_drift == -1 and f.n_shown == 2
    f.forget()
    assert f.poll() == 3
    p.t = 0.2
    assert f.shown(f.poll()) == 0             # a later frame on time: the worst stays the worst
    assert f.worst_drift == -1 and f.n_shown == 3


def test_preview_size_keeps_the_training_size_unless_the_frames_do_not_fit():
    class M:
        image_size = (512, 512)
        fps = 25.0

    assert preview_size(M(), 30.0) is None                       # 750 frames of 512x512: 590 MB
    side = preview_size(M(), 120.0)                              # 3000 frames: 2.4 GB at full size
    assert side is not None and side % 2 == 0
    assert 3000 * side * side * 3 <= 1 << 30
    assert preview_size(M(), 3600.0) == 256                      # never smaller than 256


def test_export_paths_beside_the_video(tmp_path):
    p = ExportPaths.beside(tmp_path / "talk.mp4")
    assert (p.video.name, p.params.name, p.landmarks.name) == ("talk.mp4", "talk.params.csv", "talk.landmarks.json")
    assert ExportPaths.beside(tmp_path / "talk").video.name == "talk.mp4"


@pytest.mark.parametrize("n", [0, 1])
def test_envelope_bounds_the_samples(n):
    from app.playback.timeline import envelope

    x = np.sin(np.linspace(0, 40, 10001)).astype(np.float32) * (0.5 + n)
    t, lo, hi = envelope(x, 1000, bins=100)
    assert len(t) == len(lo) == len(hi) == 100
    assert np.all(lo <= hi) and lo.min() == x.min() and hi.max() == x.max()
    assert t[0] > 0 and t[-1] < 10.001


def test_live_session_times_each_frame_from_the_block_holding_its_last_sample(trained_sample, sample_test_clip):
    """The arrival a frame's latency counts from is that of the block holding the last sample the frame needed
    (the block whose push completed it), whatever the block size; look-ahead and window come from the frame."""
    from app.audio.capture import Capture
    from app.audio.fake import FakeBackend
    from app.playback.live import LiveSession
    from hierface_core.files.audio import load_audio
    from hierface_core.speech.resample import resample
    from hierface_core.speech_appearance.model import HierfaceModel

    model = HierfaceModel.load(trained_sample)
    a = load_audio(sample_test_clip.audio_path)
    sig = resample(a.samples, a.rate, 16000).astype(np.float32)[:16000]
    backend = FakeBackend(input_signal=sig, input_latency=0.0)
    cap = Capture(backend, rate=16000, blocksize=400)          # 25 ms blocks: frames complete mid-block
    session = LiveSession(model, cap, clock=lambda: backend.now() + 0.003)   # processing "takes" 3 ms
    cap.start()
    outputs = []
    for _ in range(40):
        backend.clock.advance(0.025)
        for block in cap.read():
            outputs += session.process(block)
    assert len(outputs) >= 20
    for o in outputs:
        need = o.frame.samples_needed
        block_of_last_sample = (need - 1) // 400
        # input block k is delivered at (k + 1) * 25 ms on the fake clock
        assert o.arrival_time == pytest.approx((block_of_last_sample + 1) * 0.025)
        assert o.ready_time == pytest.approx(o.arrival_time + 0.003)
    # frames overwritten before the view took them are counted as dropped
    assert session.dropped == len(outputs) - 1
    assert session.take() is outputs[-1] and session.take() is None
    part = session.displayed(outputs[-1], when=outputs[-1].arrival_time + 0.012)
    assert part == pytest.approx(0.012)
    s = session.stats()
    assert s.window_ms == pytest.approx(40.0) and s.controlled_ms == pytest.approx(12.0)
    assert s.total_ms == pytest.approx(s.input_ms + 40.0 + s.lookahead_ms + 12.0)
