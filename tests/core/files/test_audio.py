"""Tests of hierface_core.files.audio: decoding, mixing down, typed errors, resampling, WAV output."""

from __future__ import annotations

import dataclasses
import os
import re
import struct
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
from _shared import shared_file
from numpy.testing import assert_allclose

from hierface_core.errors import AudioError, InputFileError, InputWarning
from hierface_core.files import audio as A
from hierface_core.files.audio import Audio, load_audio, write_wav
from hierface_core.files.ffmpeg import ffmpeg_exe

from _numeric import assert_close, tolerance


def tone(freq: float, seconds: float, rate: int, amp: float = 0.5) -> np.ndarray:
    t = np.arange(int(round(seconds * rate))) / rate
    return (amp * np.sin(2 * np.pi * freq * t)).astype(np.float32)


def ffmpeg(*args: str) -> None:
    subprocess.run([ffmpeg_exe(), "-hide_banner", "-nostdin", "-v", "error", "-y", *args],
                   check=True, stdin=subprocess.DEVNULL)


def dominant_hz(x: np.ndarray, rate: int) -> float:
    spec = np.abs(np.fft.rfft(x * np.hanning(x.size)))
    return float(np.argmax(spec) * rate / x.size)


# ----------------------------------------------------------------------------- Audio


def test_audio_holds_mono_float32_and_duration():
    a = Audio(np.zeros(800, dtype=np.float64), 16000)
    assert a.samples.dtype == np.float32
    assert a.n_samples == 800
    assert a.duration == pytest.approx(0.05)
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.rate = 8000  # type: ignore[misc]


@pytest.mark.parametrize("samples, rate", [(np.zeros((10, 2)), 16000), (np.zeros(10), 0), (np.zeros(10), 1.5)])
def test_audio_rejects_bad_shapes_and_rates(samples, rate):
    with pytest.raises(ValueError):
        Audio(samples, rate)


# ----------------------------------------------------------------------------- reading


def test_load_real_wav(shared_data):
    a = load_audio(shared_file(shared_data, "speech/codec2_hts1a.wav"))
    assert a.rate == 8000
    assert a.duration == pytest.approx(3.0)
    assert a.samples.dtype == np.float32 and a.samples.ndim == 1
    assert np.abs(a.samples).max() <= 1.0
    assert a.samples.std() > 0.01  # real speech, not silence


@pytest.mark.parametrize("fmt, subtype, suffix, tol", [
    ("WAV", "PCM_16", ".wav", 1 / 32768),
    ("WAV", "FLOAT", ".wav", 0.0),
    ("FLAC", "PCM_24", ".flac", 1 / 2 ** 23),
])
def test_load_lossless_formats_exactly(tmp_path, fmt, subtype, suffix, tol):
    x = tone(440, 0.5, 16000)
    path = tmp_path / f"tone{suffix}"
    sf.write(path, x, 16000, format=fmt, subtype=subtype)
    a = load_audio(path)
    assert a.rate == 16000
    assert_allclose(a.samples, x, rtol=0, atol=tol + tolerance(np.float32, 1.0, ulps=4))   # quantisation + rounding


def test_load_ogg_vorbis(tmp_path):
    path = tmp_path / "tone.ogg"
    sf.write(path, tone(440, 1.0, 22050), 22050, format="OGG", subtype="VORBIS")
    a = load_audio(path)
    assert a.rate == 22050
    assert a.duration == pytest.approx(1.0, abs=0.01)
    assert dominant_hz(a.samples, a.rate) == pytest.approx(440, abs=3)


def test_load_mp3_through_ffmpeg(tmp_path):
    wav = tmp_path / "tone.wav"
    sf.write(wav, tone(440, 1.0, 22050), 22050)
    mp3 = tmp_path / "tone.mp3"
    ffmpeg("-i", str(wav), "-c:a", "libmp3lame", "-b:a", "64k", str(mp3))
    a = load_audio(mp3)
    assert a.rate == 22050
    assert a.duration == pytest.approx(1.0, abs=0.06)  # encoder padding
    assert dominant_hz(a.samples, a.rate) == pytest.approx(440, abs=3)
    # a lossy codec: the level of a pure tone moves by about 0.5 dB at 64 kb/s
    assert np.sqrt(np.mean(a.samples[2000:-2000] ** 2)) == pytest.approx(0.5 / np.sqrt(2), rel=0.1)


def test_load_ogg_opus_any_decoder(tmp_path):
    opus = tmp_path / "tone.ogg"
    ffmpeg("-f", "lavfi", "-i", "sine=frequency=600:sample_rate=48000:duration=1", "-c:a", "libopus", str(opus))
    a = load_audio(opus)
    assert a.rate == 48000
    assert dominant_hz(a.samples, a.rate) == pytest.approx(600, abs=3)


def test_stereo_wav_mixes_down_to_the_mean(tmp_path):
    left, right = tone(440, 0.5, 16000, 0.6), tone(1000, 0.5, 16000, 0.3)
    path = tmp_path / "stereo.wav"
    sf.write(path, np.stack([left, right], axis=1), 16000, subtype="FLOAT")
    assert_close(load_audio(path).samples, (left + right) / 2)


def test_multichannel_through_ffmpeg_mixes_down_to_the_mean(tmp_path):
    rng = np.random.default_rng(0)
    channels = (rng.uniform(-0.4, 0.4, size=(8000, 6))).astype(np.float32)
    wav = tmp_path / "six.wav"
    sf.write(wav, channels, 16000, subtype="FLOAT")
    mkv = tmp_path / "six.mkv"
    ffmpeg("-i", str(wav), "-c:a", "pcm_f32le", str(mkv))
    for path in (wav, mkv):
        a = load_audio(path)
        assert a.rate == 16000
        assert_close(a.samples, channels.mean(axis=1))


def test_stereo_through_ffmpeg_is_not_boosted(tmp_path):
    # ffmpeg's own -ac 1 would give 0.707 (L + R): full-scale in-phase stereo would clip.
    x = tone(300, 0.5, 16000, 0.9)
    wav = tmp_path / "same.wav"
    sf.write(wav, np.stack([x, x], axis=1), 16000, subtype="FLOAT")
    mkv = tmp_path / "same.mkv"
    ffmpeg("-i", str(wav), "-c:a", "pcm_f32le", str(mkv))
    assert_close(load_audio(mkv).samples, x)


def test_audio_track_of_a_video(tmp_path):
    mp4 = tmp_path / "clip.mp4"
    ffmpeg("-f", "lavfi", "-i", "testsrc=size=64x64:rate=25:duration=1",
           "-f", "lavfi", "-i", "sine=frequency=1000:sample_rate=44100:duration=1",
           "-c:v", "libx264", "-preset", "ultrafast", "-c:a", "aac", "-shortest", str(mp4))
    a = load_audio(mp4)
    assert a.rate == 44100
    assert a.duration == pytest.approx(1.0, abs=0.05)
    assert dominant_hz(a.samples, a.rate) == pytest.approx(1000, abs=3)


@pytest.mark.parametrize("rel, seconds", [("cnn2/cnn2_train.mp4", 30.0), ("speech/bbaf2n.mpg", 3.0)])
def test_real_videos_give_their_audio(shared_data, rel, seconds):
    a = load_audio(shared_file(shared_data, rel))
    assert a.rate == 44100
    assert a.duration == pytest.approx(seconds, abs=0.05)
    assert a.samples.std() > 0.005


# ----------------------------------------------------------------------------- errors


def test_video_without_audio_track(tmp_path):
    mp4 = tmp_path / "silent_film.mp4"
    ffmpeg("-f", "lavfi", "-i", "testsrc=size=64x64:rate=25:duration=1", "-c:v", "libx264",
           "-preset", "ultrafast", str(mp4))
    with pytest.raises(AudioError, match="has no audio track"):
        load_audio(mp4)


def test_missing_file(tmp_path):
    with pytest.raises(AudioError, match="not found") as info:
        load_audio(tmp_path / "nothing.wav")
    assert isinstance(info.value, InputFileError)
    with pytest.raises(AudioError, match="not found"):
        load_audio(tmp_path / "nothing.mp4")


def test_folder_is_not_audio(tmp_path):
    with pytest.raises(AudioError, match="folder"):
        load_audio(tmp_path)


@pytest.mark.parametrize("name", ["junk.wav", "junk.mp3", "junk.mp4", "junk.flac"])
def test_undecodable_file(tmp_path, name):
    path = tmp_path / name
    path.write_bytes(b"this is not a recording\n" * 200)
    with pytest.raises(AudioError, match="cannot decode"):
        load_audio(path)


def test_empty_file(tmp_path):
    path = tmp_path / "empty.mp3"
    path.write_bytes(b"")
    with pytest.raises(AudioError):
        load_audio(path)


def test_too_short_for_one_frame(tmp_path):
    short = tmp_path / "short.wav"
    sf.write(short, np.full(639, 0.1, np.float32), 16000)
    with pytest.raises(AudioError, match="40 ms"):
        load_audio(short)
    ok = tmp_path / "ok.wav"
    sf.write(ok, np.full(640, 0.1, np.float32), 16000)
    assert load_audio(ok).n_samples == 640


def test_too_short_through_ffmpeg(tmp_path):
    mkv = tmp_path / "short.mkv"
    ffmpeg("-f", "lavfi", "-i", "sine=frequency=440:sample_rate=16000:duration=0.02", "-c:a", "pcm_f32le", str(mkv))
    with pytest.raises(AudioError, match="40 ms"):
        load_audio(mkv)


@pytest.mark.parametrize("rate", [4000, 7999, 96001, 192000])
def test_rates_outside_8_to_96_khz(tmp_path, rate):
    path = tmp_path / "odd.wav"
    sf.write(path, np.zeros(rate, np.float32), rate)
    with pytest.raises(AudioError, match="8-96 kHz"):
        load_audio(path)


def test_rate_outside_range_through_ffmpeg(tmp_path):
    mkv = tmp_path / "low.mkv"
    ffmpeg("-f", "lavfi", "-i", "sine=frequency=440:sample_rate=4000:duration=1", "-c:a", "pcm_s16le", str(mkv))
    with pytest.raises(AudioError, match="4000 Hz"):
        load_audio(mkv)


@pytest.mark.parametrize("rate", [8000, 96000])
def test_rate_limits_are_inclusive(tmp_path, rate):
    path = tmp_path / "edge.wav"
    sf.write(path, np.zeros(rate // 10, np.float32), rate)
    assert load_audio(path).rate == rate


def test_name_starting_with_a_dash_goes_to_ffmpeg_as_a_file(tmp_path):
    wav = tmp_path / "t.wav"
    sf.write(wav, tone(440, 0.5, 16000), 16000)
    odd = tmp_path / "-odd:name.mkv"
    ffmpeg("-i", str(wav), "-c:a", "pcm_f32le", "file:" + str(odd))
    assert load_audio(odd).rate == 16000


# ----------------------------------------------------------------------------- writing


def test_write_wav_round_trip_pcm16(tmp_path):
    x = tone(440, 0.25, 16000, 0.8)
    x[:3] = [1.5, -2.0, 0.25]  # out of range: clipped
    path = tmp_path / "out.wav"
    write_wav(path, Audio(x, 16000))
    info = sf.info(path)
    assert (info.samplerate, info.channels, info.subtype, info.format) == (16000, 1, "PCM_16", "WAV")
    back = load_audio(path).samples
    assert_allclose(back, np.clip(x, -1, 1), atol=1 / 32767 + 1e-7)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.wav"]


def test_write_wav_replaces_whole_or_not_at_all(tmp_path, monkeypatch):
    path = tmp_path / "out.wav"
    write_wav(path, Audio(tone(440, 0.1, 8000), 8000))
    before = path.read_bytes()
    write_wav(path, Audio(tone(880, 0.2, 8000), 8000))
    assert load_audio(path).n_samples == 1600

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(sf, "write", broken)
    before = path.read_bytes()
    with pytest.raises(OSError):
        write_wav(path, Audio(tone(440, 0.1, 8000), 8000))
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.wav"]


# ----------------------------------------------------------------------------- damaged and hostile input


def wav_bytes(data: bytes, *, tag: int = 1, channels: int = 1, rate: int = 16000, bits: int = 16,
              data_size: int | None = None, fmt_size: int | None = None) -> bytes:
    """A RIFF WAVE file: a 16-byte fmt chunk (its declared size may lie) and a data chunk."""
    fmt = struct.pack("<HHIIHH", tag, channels, rate, rate * channels * bits // 8, channels * bits // 8, bits)
    size = len(data) if data_size is None else data_size
    body = (b"WAVE" + b"fmt " + struct.pack("<I", len(fmt) if fmt_size is None else fmt_size) + fmt
            + b"data" + struct.pack("<I", size) + data)
    return b"RIFF" + struct.pack("<I", len(body)) + body


def run_python(code: str, timeout: float) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter; a hang fails the test after ``timeout`` seconds instead of hanging it."""
    try:
        return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"hung: no answer within {timeout} s")


def bogus_adpcm(path: Path, n_bytes: int = 1 << 20) -> Path:
    """A WAV header claiming 1-channel MS ADPCM over random bytes: ffmpeg prints an error per packet (~40% of
    the input's size), far more than a pipe holds."""
    data = np.random.default_rng(0).integers(0, 256, n_bytes, dtype=np.uint8).tobytes()
    path.write_bytes(wav_bytes(data, tag=2))
    return path


@pytest.mark.parametrize("name", ["bogus.mp3", "bogus.wav"])
def test_ffmpeg_error_flood_does_not_hang_the_stream(tmp_path, name):
    """Stderr was a pipe read only on failure; ffmpeg filled it and both processes waited for ever.

    ``.mp3`` goes to ffmpeg directly; ``.wav`` is refused by libsndfile first and falls through to ffmpeg.
    """
    path = bogus_adpcm(tmp_path / name)
    code = f"""
import time
from hierface_core.files.audio import AudioStream, load_audio
from hierface_core.errors import AudioError
for reader in ("stream", "load"):
    t = time.time()
    try:
        if reader == "stream":
            with AudioStream({str(path)!r}) as s:
                for _ in s.blocks():
                    pass
        else:
            load_audio({str(path)!r})
        print(reader, "no error")
    except AudioError as exc:
        assert "\\n" not in str(exc), str(exc)
        assert exc.details and len(exc.details) > 64 * 1024 and len(exc.details) < 300 * 1024, len(exc.details or "")
        print(reader, "AudioError %.1f s" % (time.time() - t))
"""
    proc = run_python(code, timeout=30)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.split("\n")
    assert lines[0].startswith("stream AudioError") and lines[1].startswith("load AudioError"), proc.stdout


def fake_ffmpeg(tmp_path: Path, monkeypatch, output: bytes) -> Path:
    """Make ``$IMAGEIO_FFMPEG_EXE`` a script that writes ``output`` whatever it is asked; returns an input for it."""
    blob = tmp_path / "ffmpeg-output.bin"
    blob.write_bytes(output)
    exe = tmp_path / "fake-ffmpeg"
    exe.write_text(f"#!/bin/sh\nexec cat '{blob}'\n")
    exe.chmod(0o755)
    monkeypatch.setenv("IMAGEIO_FFMPEG_EXE", str(exe))
    src = tmp_path / "input.mkv"
    src.write_bytes(b"\0" * 100)
    return src


def float_stream_header(*, channels: int = 1, rate: int = 16000, fmt_size: int = 16, extra: bytes = b"") -> bytes:
    fmt = struct.pack("<HHIIHH", 3, channels, rate, rate * 4 * channels, 4 * channels, 32)
    return (b"RIFF\xff\xff\xff\xffWAVE" + b"fmt " + struct.pack("<I", fmt_size) + fmt + extra
            + b"data\xff\xff\xff\xff")


@pytest.mark.parametrize("header, message", [
    (float_stream_header(channels=0), "0 channels"),
    (float_stream_header(channels=65), "65 channels"),
    (float_stream_header(rate=4000), "4000 Hz"),
    (float_stream_header(fmt_size=0xFFFFFF00), "format chunk of 4294967040 bytes"),
    (b"RIFF\xff\xff\xff\xffWAVEdata\xff\xff\xff\xff", "no format chunk"),
    (b"RIFF\xff\xff\xff\xffWAVEfmt \x04\x00\x00\x00abcd", "format chunk of 4 bytes"),
    (b"RIFX\xff\xff\xff\xffWAVE", "not a WAV stream"),
], ids=["0-channels", "65-channels", "4-khz", "4-gb-fmt", "no-fmt", "short-fmt", "not-riff"])
def test_ffmpeg_wav_header_values_are_checked(tmp_path, monkeypatch, header, message):
    """Channels, rate and chunk sizes from ffmpeg's WAV header are bounded (0 channels was a reshape error)."""
    src = fake_ffmpeg(tmp_path, monkeypatch, header + b"\0" * 4000)
    for read in (load_audio, lambda p: list(A.AudioStream(p).__enter__().blocks())):
        with pytest.raises(AudioError, match=message):
            read(src)


def test_ffmpeg_wav_header_chunk_sizes_never_allocate_them(tmp_path):
    """A chunk claiming ~4 GB was read in one piece (a 4 GB allocation); now skipped in 64 KB pieces.

    Run under an address-space limit of 1 GB above the interpreter's size: reading the chunk whole is a
    MemoryError there, skipping it ends in the AudioError for a stream that stops inside its header.
    """
    out = float_stream_header()[:-8] + b"LIST" + struct.pack("<I", 0xFFFFFF00) + b"\0" * 200_000
    blob = tmp_path / "out.bin"
    blob.write_bytes(out)
    exe = tmp_path / "fake-ffmpeg"
    exe.write_text(f"#!/bin/sh\nexec cat '{blob}'\n")
    exe.chmod(0o755)
    src = tmp_path / "in.mkv"
    src.write_bytes(b"\0" * 100)
    code = f"""
import os, resource
os.environ["IMAGEIO_FFMPEG_EXE"] = {str(exe)!r}
from hierface_core.files.audio import AudioStream
from hierface_core.errors import AudioError
vm = int([l for l in open("/proc/self/status") if l.startswith("VmSize")][0].split()[1]) * 1024
resource.setrlimit(resource.RLIMIT_AS, (vm + (1 << 30), resource.RLIM_INFINITY))
try:
    with AudioStream({str(src)!r}) as s:
        list(s.blocks())
except AudioError as exc:
    print("AudioError", exc)
"""
    proc = run_python(code, timeout=30)
    assert proc.returncode == 0 and proc.stdout.startswith("AudioError"), proc.stdout + proc.stderr


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("suffix, channels", [(".wav", 1), (".wav", 2), (".mkv", 1)])
def test_nan_or_inf_samples_are_refused(tmp_path, bad, suffix, channels):
    """NaN/inf were silently replaced by 0/±1 (and synth failed later at muxing)."""
    x = np.tile(tone(440, 2.0, 16000)[:, None], (1, channels))
    x[19680, channels - 1] = bad           # 1.23 s
    wav = tmp_path / "float.wav"
    sf.write(wav, x, 16000, subtype="FLOAT")
    path = wav
    if suffix == ".mkv":
        path = tmp_path / "float.mkv"
        ffmpeg("-i", str(wav), "-c:a", "pcm_f32le", str(path))
    message = rf"{re.escape(str(path))} holds NaN or infinite samples at 1\.23 s; it is damaged"
    with pytest.raises(AudioError, match=message) as info:
        load_audio(path)
    assert "\n" not in str(info.value)
    with A.AudioStream(path, block_frames=4096) as stream:
        blocks = stream.blocks()
        assert next(blocks).size == 4096       # the blocks before the damage are given
        with pytest.raises(AudioError, match=message):
            list(blocks)


def test_finite_samples_beyond_full_scale_are_clipped_even_when_their_mean_overflows(tmp_path):
    x = np.zeros((1600, 4), np.float32)
    x[:, :2] = 3e38                      # float32 sum of the first two rows overflows
    x[:, 2:] = -3e38                     # and of the last two: inf + -inf would be NaN
    x[800:] = [[2.0, 0.5, -0.5, 0.0]]
    path = tmp_path / "loud.wav"
    sf.write(path, x, 16000, subtype="FLOAT")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        a = load_audio(path)
    assert np.isfinite(a.samples).all()
    assert_allclose(a.samples[:800], 0.0, atol=1e-6)
    assert_close(a.samples[800:], 0.5)


def test_truncated_wav_warns(tmp_path):
    """A WAV whose header promises 3.6 s but holds 0.4 s was silently shortened."""
    full = tmp_path / "full.wav"
    sf.write(full, tone(440, 3.6, 16000), 16000, subtype="PCM_16")
    data = full.read_bytes()
    cut = tmp_path / "cut.wav"
    cut.write_bytes(data[:44 + 2 * 6400])
    message = rf"{re.escape(str(cut))} is truncated: its header promises 3\.6 s of audio, the file holds 0\.4 s"
    with pytest.warns(InputWarning, match=message):
        assert load_audio(cut).n_samples == 6400
    with pytest.warns(InputWarning, match=message):
        with A.AudioStream(cut) as stream:
            assert sum(b.size for b in stream.blocks()) == 6400
    renamed = tmp_path / "cut.mp3"               # decoded by ffmpeg: the header is read all the same
    renamed.write_bytes(cut.read_bytes())
    with pytest.warns(InputWarning, match="promises 3.6 s of audio, the file holds 0.4 s"):
        load_audio(renamed)


@pytest.mark.parametrize("size", [0, 0xFFFFFFFF])
def test_streamed_wav_placeholder_sizes_are_not_truncation(tmp_path, size):
    """A recorder streaming to a pipe cannot go back to fill in the size: 0 and 0xFFFFFFFF mean "to the end"."""
    pcm = (tone(440, 0.5, 16000) * 32767).astype("<i2").tobytes()
    path = tmp_path / "streamed.wav"
    path.write_bytes(wav_bytes(pcm, data_size=size))
    with warnings.catch_warnings():
        warnings.simplefilter("error", InputWarning)
        assert load_audio(path).n_samples == 8000


def test_whole_files_do_not_warn(tmp_path):
    x = tone(440, 1.0, 16000)
    paths = []
    for name, kw in [("a.wav", {}), ("a.flac", {}), ("a.ogg", {"format": "OGG", "subtype": "VORBIS"})]:
        sf.write(tmp_path / name, x, 16000, **kw)
        paths.append(tmp_path / name)
    ffmpeg("-i", str(paths[0]), "-c:a", "libmp3lame", str(tmp_path / "a.mp3"))
    ffmpeg("-i", str(paths[0]), "-c:a", "aac", str(tmp_path / "a.m4a"))
    with warnings.catch_warnings():
        warnings.simplefilter("error", InputWarning)
        for p in paths + [tmp_path / "a.mp3", tmp_path / "a.m4a"]:
            load_audio(p)


@pytest.mark.parametrize("fmt", ["flac", "mp3", "mkv", "m4a"])
def test_truncated_compressed_files_warn(tmp_path, fmt):
    """other formats: FLAC's STREAMINFO and MP3's Xing count, or ffmpeg's own complaint."""
    wav = tmp_path / "full.wav"
    sf.write(wav, tone(440, 3.6, 16000), 16000)
    full = tmp_path / f"full.{fmt}"
    if fmt == "flac":
        sf.write(full, tone(440, 3.6, 16000), 16000)
    else:
        codec = {"mp3": ["libmp3lame"], "mkv": ["pcm_s16le"], "m4a": ["aac", "-movflags", "+faststart"]}[fmt]
        ffmpeg("-i", str(wav), "-c:a", *codec, str(full))
    data = full.read_bytes()
    cut = tmp_path / f"cut.{fmt}"
    cut.write_bytes(data[:len(data) // 4])
    expected = {"flac": r"promises 3\.6 s of audio, only 0\.\d s could be decoded",
                "mp3": r"promises 3\.6 s of audio, only 0\.\d s could be decoded",
                "mkv": r"ffmpeg reported damage in .*File ended prematurely",
                "m4a": r"ffmpeg reported damage in .*partial file"}[fmt]
    for read in (load_audio, lambda p: list(A.AudioStream(p).__enter__().blocks())):
        with pytest.warns(InputWarning, match=expected):
            read(cut)


def test_stream_carries_on_with_ffmpeg_when_libsndfile_fails_part_way(tmp_path, monkeypatch):
    """libsndfile raising after some blocks (a lost sync): ffmpeg decodes the rest, no sample twice or lost."""
    x = np.clip(0.2 * np.random.default_rng(0).standard_normal(48000), -1, 1).astype(np.float32)
    path = tmp_path / "speech.wav"
    sf.write(path, x, 16000, subtype="FLOAT")
    real_blocks = sf.SoundFile.blocks

    def failing_blocks(self, *args, **kwargs):
        for i, block in enumerate(real_blocks(self, *args, **kwargs)):
            if i == 2:
                raise sf.LibsndfileError(0, "flac decoder lost sync")
            yield block

    monkeypatch.setattr(sf.SoundFile, "blocks", failing_blocks)
    with A.AudioStream(path, block_frames=4096) as stream:
        streamed = np.concatenate(list(stream.blocks()))
    np.testing.assert_array_equal(streamed, x)
    np.testing.assert_array_equal(load_audio(path).samples, x)


def test_flac_and_mp3_under_a_wav_name_go_to_ffmpeg(tmp_path):
    """libsndfile decodes damaged FLAC to uninitialised memory (different on each read) and damaged MP3 to NaN in
    some reads only (the fuzz tests found both): files of those kinds are decoded by ffmpeg, whatever their name."""
    x = tone(440, 0.5, 16000)
    flac = tmp_path / "a.flac"
    sf.write(flac, x, 16000)
    renamed = tmp_path / "flac-inside.wav"
    renamed.write_bytes(flac.read_bytes())
    with A.AudioStream(renamed) as stream:
        assert stream._sf is None and stream._proc is not None
        assert_allclose(np.concatenate(list(stream.blocks())), x, atol=1 / 32768 + 1e-7)


def test_a_fifo_is_refused_not_waited_on(tmp_path):
    """Opening a FIFO blocks until a writer comes; a device like /dev/zero never ends."""
    fifo = tmp_path / "pipe.wav"
    os.mkfifo(fifo)
    proc = run_python(f"""
from hierface_core.files.audio import load_audio
from hierface_core.errors import AudioError
try:
    load_audio({str(fifo)!r})
except AudioError as exc:
    print(exc)
""", timeout=20)
    assert "is not a regular file" in proc.stdout, proc.stdout + proc.stderr


def test_too_many_channels_through_libsndfile(tmp_path):
    path = tmp_path / "many.wav"
    sf.write(path, np.zeros((800, 65), np.float32), 16000)
    with pytest.raises(AudioError, match="65 channels"):
        load_audio(path)
