"""A clip for playback (synthesis/clip.py): the frames ``hierface synth`` writes, by index, and the frame of a time."""

from __future__ import annotations

import numpy as np
import pytest

from hierface_core.files.audio import Audio, load_audio
from hierface_core.files.video import iter_frames
from hierface_core.progress import run
from hierface_core.synthesis.animate import SynthOptions, render_video, synthesize_audio
from hierface_core.synthesis.clip import frame_at, normalised_opening, synthesize_clip
from hierface_core.synthesis.render import FrameRenderer


@pytest.fixture(scope="module")
def audio(sample_test_clip):
    a = load_audio(sample_test_clip.audio_path)
    return Audio(a.samples[: int(2.4 * a.rate)], a.rate)


@pytest.mark.parametrize("t, expected", [(0.0, 0), (0.0399, 0), (0.04, 1), (0.0401, 1), (0.999, 24), (1.0, 25),
                                         (-0.5, 0), (100.0, 49)])
def test_frame_at_is_floor_of_time_times_fps(t, expected):
    """Frame i shows the audio i/fps .. (i+1)/fps (METRICS.md, A/V drift); clamped to the clip."""
    assert frame_at(t, 25.0, 50) == expected


def test_clip_frames_are_the_exported_video_frames(model, audio, tmp_path):
    """Frame t of the clip is frame t of `hierface synth`'s video (same parameters, same renderer, in order)."""
    clip = run(synthesize_clip(model, audio, SynthOptions(size=128)))
    assert clip.n_rendered == clip.n_frames == int(audio.duration * 25)
    ref = synthesize_audio(model, audio, SynthOptions(size=128))
    for k in ref.params:
        np.testing.assert_array_equal(clip.result.params[k], ref.params[k])
    # exactly the renderer's frames, rendered in order (here in one batch; the clip renders 25 at a time)
    whole = FrameRenderer(model, output_size=(128, 128)).render(ref.params).frames
    assert all(np.array_equal(whole[t], clip.frame(t)) for t in range(clip.n_frames))
    out = tmp_path / "x.mp4"
    run(render_video(model, audio, out, options=SynthOptions(size=128, crf=0, preset="ultrafast")))
    video = list(iter_frames(out))
    assert len(video) == clip.n_frames
    # crf 0 is lossless in YUV 4:2:0, but the RGB -> YUV -> RGB round trip moves pixels by a few grey levels
    for t in (0, clip.n_frames // 2, clip.n_frames - 1):
        diff = np.abs(video[t].astype(int) - clip.frame(t).astype(int))
        assert np.median(diff) <= 2 and diff.mean() < 2.5, t


def test_clip_shapes_and_opening(model, audio):
    """Shapes are the synthesized landmarks in output pixels; the opening is normalised by the eye distance."""
    clip = run(synthesize_clip(model, audio, SynthOptions(size=128), render=False))
    assert clip.n_rendered == 0 and clip.frame(0) is None
    assert clip.shapes.shape == (clip.n_frames, 82, 2)
    assert clip.size == (128, 128)
    assert 0 <= clip.shapes[..., 0].min() and clip.shapes[..., 0].max() <= 128
    np.testing.assert_allclose(normalised_opening(clip.shapes * 3.0), clip.opening, rtol=1e-9)
    assert np.ptp(clip.opening) > 0.01


def test_frame_at_of_a_clip_follows_its_length(model, audio):
    clip = run(synthesize_clip(model, audio, render=False))
    assert clip.frame_at(0.0) == 0
    assert clip.frame_at(clip.duration_s + 1) == clip.n_frames - 1
    assert clip.frame_at(10 / 25 + 1e-6) == 10
