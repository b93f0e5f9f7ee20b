"""Video probing, decoding and atomic H.264 + AAC writing."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from hierface_core.errors import InputFileError, VideoError
from hierface_core.video import VideoWriter, iter_frames, probe_video, read_frame

W, H, N = 64, 48, 50


def _frames(n=N, w=W, h=H):
    """Smooth, moving test frames (codec friendly), ``(n, h, w, 3)`` uint8."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    out = np.empty((n, h, w, 3), np.uint8)
    for k in range(n):
        out[k, ..., 0] = 128 + 100 * np.sin(xx / 9.0 + 0.2 * k)
        out[k, ..., 1] = 128 + 100 * np.cos(yy / 7.0 - 0.15 * k)
        out[k, ..., 2] = np.clip(40 + 4 * k + xx, 0, 255)
    return out


def _tone(seconds, rate=16000):
    t = np.arange(int(round(seconds * rate))) / rate
    return (0.3 * np.sin(2 * np.pi * 440 * t)).astype(np.float32), rate


def _grey_error(a, b):
    """Mean absolute luminance difference (chroma is subsampled by yuv420p)."""
    ga = np.stack([cv2.cvtColor(x, cv2.COLOR_BGR2GRAY) for x in np.reshape(a, (-1,) + a.shape[-3:])])
    gb = np.stack([cv2.cvtColor(x, cv2.COLOR_BGR2GRAY) for x in np.reshape(b, (-1,) + b.shape[-3:])])
    return float(np.abs(ga.astype(int) - gb).mean())


def _write(path, frames, audio=None, **kw):
    h, w = frames.shape[1:3]
    with VideoWriter(path, fps=25.0, size=(w, h), audio=audio, **kw) as vw:
        for f in frames:
            vw.write(f)


def test_round_trip_with_audio(tmp_path):
    frames = _frames()
    out = tmp_path / "clip.mp4"
    _write(out, frames, audio=_tone(N / 25.0))
    info = probe_video(out)
    assert info.n_frames == N
    assert info.fps == pytest.approx(25.0)
    assert info.size == (W, H)
    assert info.has_audio
    assert info.duration == pytest.approx(N / 25.0)
    back = np.stack(list(iter_frames(out)))
    assert back.shape == frames.shape and back.dtype == np.uint8
    assert _grey_error(back, frames) < 3.0
    # a range and a single frame agree with the full decode
    part = np.stack(list(iter_frames(out, 20, 23)))
    np.testing.assert_array_equal(part, back[20:23])
    np.testing.assert_array_equal(read_frame(out, 37), back[37])
    # nothing but the output is left in the folder
    assert [p.name for p in tmp_path.iterdir()] == ["clip.mp4"]


def test_no_audio_and_audio_is_not_cut_short(tmp_path):
    frames = _frames(25)
    silent = tmp_path / "silent.mp4"
    _write(silent, frames)
    assert not probe_video(silent).has_audio
    # audio a little longer than the frames (the caller writes one frame per 40 ms)
    longer = tmp_path / "longer.mp4"
    _write(longer, frames, audio=_tone(1.03))
    info = probe_video(longer)
    assert info.n_frames == 25 and info.has_audio


def test_odd_size_is_padded_to_even(tmp_path):
    frames = _frames(10, 33, 25)
    out = tmp_path / "odd.mp4"
    _write(out, frames)
    info = probe_video(out)
    assert info.size == (34, 26)
    back = read_frame(out, 3)
    assert _grey_error(np.ascontiguousarray(back[:25, :33]), frames[3]) < 3.0


@pytest.mark.parametrize("error", [RuntimeError, KeyboardInterrupt])
def test_exception_inside_with_leaves_no_file(tmp_path, error):
    out = tmp_path / "result.mp4"
    with pytest.raises(error):
        with VideoWriter(out, fps=25, size=(W, H), audio=_tone(1.0)) as vw:
            for f in _frames(10):
                vw.write(f)
            raise error("stop")
    assert list(tmp_path.iterdir()) == []


def test_exception_leaves_existing_output_byte_identical(tmp_path):
    out = tmp_path / "result.mp4"
    _write(out, _frames(5))
    before = out.read_bytes()
    with pytest.raises(RuntimeError):
        with VideoWriter(out, fps=25, size=(W, H), audio=_tone(1.0)) as vw:
            for f in _frames(20):
                vw.write(f)
            raise RuntimeError("stop")
    assert out.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["result.mp4"]


def test_ffmpeg_failure_is_a_video_error(tmp_path):
    out = tmp_path / "bad.mp4"
    with pytest.raises(VideoError, match="ffmpeg"):
        with VideoWriter(out, fps=25, size=(W, H), preset="no-such-preset") as vw:
            for f in _frames(200):
                vw.write(f)
    assert list(tmp_path.iterdir()) == []


def test_wrong_frame_and_no_frames(tmp_path):
    out = tmp_path / "x.mp4"
    with pytest.raises(VideoError, match="uint8"):
        with VideoWriter(out, fps=25, size=(W, H)) as vw:
            vw.write(np.zeros((H, W + 2, 3), np.uint8))
    with pytest.raises(VideoError, match="no frames"):
        with VideoWriter(out, fps=25, size=(W, H)):
            pass
    assert list(tmp_path.iterdir()) == []


def test_missing_and_undecodable_files(tmp_path):
    with pytest.raises(InputFileError, match="not found"):
        probe_video(tmp_path / "nope.mp4")
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"this is not a video\n" * 100)
    with pytest.raises(VideoError, match="not a video hierface can decode"):
        probe_video(bad)
    with pytest.raises(VideoError):
        list(iter_frames(bad))


def test_out_of_range_start(tmp_path):
    out = tmp_path / "c.mp4"
    _write(out, _frames(5))
    with pytest.raises(VideoError, match="outside"):
        read_frame(out, 5)


def test_image_folder_is_a_video(tmp_path):
    frames = _frames(4, 32, 24)
    for k, f in enumerate(frames[:3]):
        cv2.imwrite(str(tmp_path / f"f{k:03d}.png"), f)
    cv2.imwrite(str(tmp_path / "f003.bmp"), frames[3])
    (tmp_path / "notes.txt").write_text("ignored")
    info = probe_video(tmp_path)
    assert (info.n_frames, info.fps, info.size, info.has_audio) == (4, 25.0, (32, 24), False)
    back = np.stack(list(iter_frames(tmp_path)))
    np.testing.assert_array_equal(back, frames)       # png and bmp are lossless
    np.testing.assert_array_equal(read_frame(tmp_path, 2), frames[2])
    cv2.imwrite(str(tmp_path / "f004.jpg"), frames[0])
    assert probe_video(tmp_path).n_frames == 5


def test_image_folder_with_mixed_sizes(tmp_path):
    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((24, 32, 3), np.uint8))
    cv2.imwrite(str(tmp_path / "b.jpg"), np.zeros((24, 32, 3), np.uint8))
    cv2.imwrite(str(tmp_path / "c.png"), np.zeros((20, 32, 3), np.uint8))
    cv2.imwrite(str(tmp_path / "d.png"), np.zeros((10, 10, 3), np.uint8))
    with pytest.raises(VideoError, match=r"c\.png"):
        probe_video(tmp_path)
    with pytest.raises(VideoError, match=r"c\.png"):
        list(iter_frames(tmp_path))


def test_empty_folder(tmp_path):
    with pytest.raises(VideoError, match="no images"):
        probe_video(tmp_path)


def test_grid_mpg_count_and_seek(shared_data):
    """MPEG-PS clips have no index: counts and seeks must still be exact."""
    clip = shared_data / "speech" / "bbaf2n.mpg"
    info = probe_video(clip)
    assert info.n_frames == 75 and info.fps == pytest.approx(25.0) and info.has_audio
    every = list(iter_frames(clip))
    assert len(every) == 75
    for k in (1, 7, 40, 74):
        np.testing.assert_array_equal(read_frame(clip, k), every[k])


def test_shared_mp4_probe(shared_data):
    info = probe_video(shared_data / "cnn2" / "cnn2_train.mp4")
    assert (info.n_frames, info.size, info.has_audio) == (750, (512, 512), True)
