"""Video probing, decoding and atomic H.264 + AAC writing."""

from __future__ import annotations

import os
import re
import subprocess
import warnings

import cv2
import numpy as np
import pytest

from hierface_core.errors import ConfigError, InputFileError, InputWarning, VideoError
from hierface_core.files.ffmpeg import ffmpeg_exe
from hierface_core.files.video import VideoWriter, iter_frames, probe_video, read_frame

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


def test_ffmpeg_failure_is_a_one_line_video_error(tmp_path):
    """An audio file ffmpeg cannot read: one line naming the cause; ffmpeg's output only in ``details``.

    (Before, the message held ffmpeg's last 8 lines.)
    """
    junk = tmp_path / "junk.m4a"
    junk.write_bytes(b"not audio at all\n" * 100)
    out = tmp_path / "bad.mp4"
    with pytest.raises(VideoError, match="ffmpeg") as info:
        with VideoWriter(out, fps=25, size=(W, H), audio_file=(junk, 0.0, 1.0)) as vw:
            for f in _frames(200):
                vw.write(f)
    message = str(info.value)
    assert "\n" not in message and "moov atom not found" in message, message
    assert "Error opening input file" in info.value.details and "\n" in info.value.details
    assert sorted(p.name for p in tmp_path.iterdir()) == ["junk.m4a"]


@pytest.mark.parametrize("kw, message", [
    ({"size": (0, 48)}, "frame size"), ({"size": (64, -2)}, "frame size"), ({"size": (8194, 48)}, "frame size"),
    ({"size": (64.5, 48)}, "frame size"), ({"size": (64,)}, "frame size"),
    ({"fps": 0}, "frame rate"), ({"fps": -25}, "frame rate"), ({"fps": float("nan")}, "frame rate"),
    ({"fps": float("inf")}, "frame rate"), ({"fps": "fast"}, "frame rate"), ({"fps": 1e6}, "frame rate"),
    ({"crf": -1}, "crf"), ({"crf": 52}, "crf"), ({"crf": 20.5}, "crf"),
    ({"preset": "no-such-preset"}, "preset"), ({"preset": "-y"}, "preset"),
    ({"audio_bitrate": "lots"}, "bit rate"), ({"audio_bitrate": "-1k"}, "bit rate"),
])
def test_writer_refuses_bad_options(tmp_path, kw, message):
    """Sizes, rates and encoder settings are bounded before ffmpeg starts (an unknown preset
    was an ffmpeg failure after the first frames; a 0x0 or 100000-pixel size reached ffmpeg)."""
    args = {"fps": 25, "size": (W, H), **kw}
    with pytest.raises(ConfigError, match=message) as info:
        VideoWriter(tmp_path / "x.mp4", **args)
    assert "\n" not in str(info.value)
    assert list(tmp_path.iterdir()) == []


def test_writer_accepts_edge_options(tmp_path):
    for kw in ({"crf": 0, "preset": "ultrafast"}, {"crf": 51, "preset": "placebo"}, {"size": (np.int64(W), H)},
               {"size": (1, 1)}, {"fps": 29.97}):
        VideoWriter(tmp_path / "x.mp4", **{"fps": 25, "size": (W, H), **kw})


@pytest.mark.parametrize("failure", [KeyboardInterrupt, OSError])
def test_a_writer_that_fails_to_start_leaves_the_output_as_it_was(tmp_path, monkeypatch, failure):
    """Found by the signal sweep: a Ctrl-C (or any error) while ffmpeg was being started closed the
    writer's stack as on success, so the empty temporary was moved over the earlier video."""
    from hierface_core.files import ffmpeg as _ffmpeg

    out = tmp_path / "clip.mp4"
    out.write_bytes(b"the earlier video")

    def fails(*_a, **_k):
        raise failure()

    monkeypatch.setattr(_ffmpeg, "popen", fails)
    with pytest.raises(KeyboardInterrupt if failure is KeyboardInterrupt else VideoError):
        with VideoWriter(out, fps=25, size=(W, H), audio=_tone(0.4)):
            pass
    assert out.read_bytes() == b"the earlier video"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.mp4"]


def test_temporary_wav_is_a_store_temporary(tmp_path):
    """The muxed WAV is named .hierface-tmp-PID-*, so a later run clears it if this one is killed."""
    seen = []
    with VideoWriter(tmp_path / "clip.mp4", fps=25, size=(W, H), audio=_tone(0.4)) as vw:
        seen = sorted(p.name for p in tmp_path.iterdir())
        for f in _frames(10):
            vw.write(f)
    wavs = [n for n in seen if n.endswith(".wav")]
    assert len(wavs) == 1 and wavs[0].startswith(f".hierface-tmp-{os.getpid()}-"), seen
    assert [p.name for p in tmp_path.iterdir()] == ["clip.mp4"]


# --------------------------------------------------------------------------- damaged input


@pytest.fixture(scope="module")
def clean_videos(tmp_path_factory):
    """A 250-frame H.264 mp4 written by VideoWriter, and the same as MPEG-1 .mpg and as .mkv."""
    folder = tmp_path_factory.mktemp("videos")
    mp4 = folder / "clean.mp4"
    _write(mp4, _frames(250))
    mpg, mkv = folder / "clean.mpg", folder / "clean.mkv"
    _ffmpeg_cli("-i", str(mp4), "-c:v", "mpeg1video", "-q:v", "4", str(mpg))
    _ffmpeg_cli("-i", str(mp4), "-c", "copy", str(mkv))
    return {"mp4": mp4, "mpg": mpg, "mkv": mkv}


def _ffmpeg_cli(*args):
    subprocess.run([ffmpeg_exe(), "-hide_banner", "-nostdin", "-v", "error", "-y", *args], check=True)


def _corrupt_middle(src, dst, n_bytes):
    data = bytearray(src.read_bytes())
    mid = len(data) // 2
    data[mid:mid + n_bytes] = np.random.default_rng(1).integers(0, 256, n_bytes, dtype=np.uint8).tobytes()
    dst.write_bytes(bytes(data))
    return dst


def test_clean_videos_probe_without_warnings(clean_videos):
    with warnings.catch_warnings():
        warnings.simplefilter("error", InputWarning)
        for path in clean_videos.values():
            info = probe_video(path)
            assert info.n_frames == 250
            assert sum(1 for _ in iter_frames(path)) == 250


@pytest.mark.parametrize("kind, n_bytes", [("mpg", 2000), ("mkv", 500)])
def test_corrupt_middle_of_an_unindexed_video_warns(clean_videos, tmp_path, kind, n_bytes):
    """A file without an index is decoded to count its frames; a damaged middle silently gave fewer."""
    bad = _corrupt_middle(clean_videos[kind], tmp_path / f"bad.{kind}", n_bytes)
    pattern = (r"bad\.%s decoded (\d+) of the 250 frames its header promises; frames from (\d+) on "
               r"are missing or damaged" % kind)
    with pytest.warns(InputWarning, match=pattern) as record:
        info = probe_video(bad)
    decoded, first = (int(v) for v in re.search(pattern, str(record[0].message)).groups())
    assert info.n_frames == decoded < 248
    assert 100 <= first <= 150                 # near the middle, where the bytes were damaged
    assert "\n" not in str(record[0].message)
    # each probe says so (the result is cached, the warning is not); reading the frames does not repeat it
    with pytest.warns(InputWarning, match=pattern):
        probe_video(bad)
    with warnings.catch_warnings():
        warnings.simplefilter("error", InputWarning)
        assert sum(1 for _ in iter_frames(bad)) == decoded


def test_corrupt_middle_of_an_indexed_video_is_an_error_at_that_frame(clean_videos, tmp_path):
    """mp4: the index gives the count; the first frame that fails to decode is a VideoError naming it."""
    bad = _corrupt_middle(clean_videos["mp4"], tmp_path / "bad.mp4", 2000)
    assert probe_video(bad).n_frames == 250
    with pytest.raises(VideoError, match=r"frame \d+ of .*bad\.mp4 could not be decoded") as info:
        for _ in iter_frames(bad):
            pass
    assert "\n" not in str(info.value)
    frames = list(iter_frames(bad, 0, 50))     # frames before the damage are read without complaint
    assert len(frames) == 50


def test_names_that_look_like_options_are_probed_as_files(clean_videos, tmp_path):
    odd = tmp_path / "-i:odd.mkv"
    odd.write_bytes(clean_videos["mkv"].read_bytes())
    assert probe_video(odd).n_frames == 250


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
