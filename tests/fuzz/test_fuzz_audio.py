"""Mutated sound files give an Audio (and the same blocks from AudioStream) or a HierfaceError: never another
exception, a hang, NaN samples or a second kind of warning.

Seeds are small valid files: PCM16 and float32 WAV, FLAC and Ogg Vorbis written with soundfile, MP3 written
by the bundled ffmpeg. Each example applies one to four mutations (truncate at a position, xor a byte, insert
bytes, delete a run, overwrite a header field with 0 / all ones / 2**31 - 1 / a random value, write a float32
NaN or infinity), sometimes under another file ending (so that a WAV goes to ffmpeg, or an MP3 to
libsndfile first), and reads the file with :func:`load_audio` and with :class:`AudioStream` to the end.

Allowed: an Audio of finite float32 samples in [-1, 1] at 8-96 kHz, at least 40 ms long, equal to the
concatenated blocks; or the same HierfaceError from both. Warnings other than InputWarning fail. Each example
runs under ``no_hang`` (20 s): a hang fails instead of stalling the run.

Examples per test: the profile's count (50 in "default"; 200 without tests/fuzz/conftest.py) for each of the
two tests. Most examples start ffmpeg twice (FLAC, MP3 and whatever libsndfile refuses).

Found by these tests against the code before this change (400 + 200 examples): load_audio and AudioStream
disagreeing about the same file (297), a LibsndfileError escaping AudioStream.blocks (35), numpy overflow
RuntimeWarnings from the downmix (22), a MemoryError allocating 36 GiB (an MP3 under a .wav name whose damaged
header libsndfile trusted). Found after the first fixes and fixed: libsndfile returning uninitialised memory
for a damaged FLAC (different on every read) and NaN in some reads of a damaged MP3 under a .wav name.
"""

from __future__ import annotations

import subprocess
import warnings
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
from hypothesis import HealthCheck, given, note, settings
from hypothesis import strategies as st

from hierface_core.errors import HierfaceError, InputWarning
from hierface_core.files.audio import MAX_RATE, MIN_DURATION_S, MIN_RATE, AudioStream, load_audio
from hierface_core.files.ffmpeg import ffmpeg_exe

from _timeouts import no_hang

TIMEOUT_S = 20
_PROFILES = Path(__file__).with_name("conftest.py").exists()
#: Examples for the libsndfile seeds: the profile's count (50 in "default"), or 200 without a conftest.
N_EXAMPLES = settings.default.max_examples if _PROFILES else 200
#: Examples for the MP3 seed (every one runs ffmpeg twice).
N_FFMPEG_EXAMPLES = N_EXAMPLES


def _settings(n: int) -> settings:
    kw = {} if _PROFILES else {"database": None}
    return settings(max_examples=n, deadline=None, suppress_health_check=list(HealthCheck), **kw)


def _seed_files() -> dict[str, tuple[bytes, str]]:
    """name -> (bytes, file ending) of the small valid files the mutations start from."""
    rng = np.random.default_rng(0)

    def signal_(seconds, rate, channels=1):
        t = np.arange(int(seconds * rate)) / rate
        x = 0.4 * np.sin(2 * np.pi * 440 * t) + 0.05 * rng.standard_normal(t.size)
        return np.tile(x[:, None], (1, channels)).astype(np.float32)

    seeds = {}
    folder = Path(__import__("tempfile").mkdtemp(prefix="hierface-fuzz-seeds-"))
    for name, rate, channels, fmt, subtype, suffix in [
        ("wav16", 16000, 1, "WAV", "PCM_16", ".wav"),
        ("wav32", 22050, 2, "WAV", "FLOAT", ".wav"),
        ("flac", 16000, 1, "FLAC", "PCM_16", ".flac"),
        ("ogg", 16000, 1, "OGG", "VORBIS", ".ogg"),
    ]:
        path = folder / f"{name}{suffix}"
        sf.write(path, signal_(0.25, rate, channels), rate, format=fmt, subtype=subtype)
        seeds[name] = (path.read_bytes(), suffix)
    wav = folder / "for-mp3.wav"
    sf.write(wav, signal_(0.5, 22050), 22050)
    mp3 = folder / "seed.mp3"
    subprocess.run([ffmpeg_exe(), "-hide_banner", "-nostdin", "-v", "error", "-y", "-i", str(wav), "-c:a",
                    "libmp3lame", "-b:a", "32k", str(mp3)], check=True, stdin=subprocess.DEVNULL)
    seeds["mp3"] = (mp3.read_bytes(), ".mp3")
    for p in folder.iterdir():
        p.unlink()
    folder.rmdir()
    return seeds


SEEDS = _seed_files()
_FIELD_VALUES = st.one_of(st.sampled_from([0, 1, 0x7F, 0xFF, 0x7FFF, 0xFFFF, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFF]),
                          st.integers(0, 2 ** 32 - 1))
_SPECIAL_FLOATS = [np.float32(np.nan).tobytes(), np.float32(np.inf).tobytes(), np.float32(-np.inf).tobytes(),
                   np.float32(3e38).tobytes()]


@st.composite
def mutated(draw, names):
    """(description, bytes, file ending) of a seed after 1-4 mutations."""
    name = draw(st.sampled_from(names))
    data, own_suffix = SEEDS[name]
    data = bytearray(data)
    ops = []
    for op in draw(st.lists(st.sampled_from(["truncate", "flip", "insert", "delete", "field", "float"]),
                            min_size=1, max_size=4)):
        n = len(data)
        if op == "truncate":
            at = draw(st.integers(0, n))
            del data[at:]
            ops.append(f"truncate at {at}")
        elif op == "flip" and n:
            at, mask = draw(st.integers(0, n - 1)), draw(st.integers(1, 255))
            data[at] ^= mask
            ops.append(f"xor {mask:#x} at {at}")
        elif op == "insert":
            at, blob = draw(st.integers(0, n)), draw(st.binary(min_size=1, max_size=64))
            data[at:at] = blob
            ops.append(f"insert {blob!r} at {at}")
        elif op == "delete" and n:
            at, length = draw(st.integers(0, n - 1)), draw(st.integers(1, 4096))
            del data[at:at + length]
            ops.append(f"delete {length} at {at}")
        elif op == "field":
            # The headers: RIFF/fmt/data sizes, FLAC STREAMINFO, Ogg page fields, MP3 frame header and Xing count.
            width = draw(st.sampled_from([1, 2, 4]))
            at = draw(st.integers(0, max(0, min(n, 200) - width)))
            value = draw(_FIELD_VALUES) & ((1 << (8 * width)) - 1)
            data[at:at + width] = value.to_bytes(width, "little")
            ops.append(f"field {value:#x} ({width} bytes) at {at}")
        elif op == "float" and n >= 4:
            at = draw(st.integers(0, (n - 4) // 4)) * 4
            blob = draw(st.sampled_from(_SPECIAL_FLOATS))
            data[at:at + 4] = blob
            ops.append(f"float {np.frombuffer(blob, '<f4')[0]} at {at}")
    suffix = draw(st.sampled_from([own_suffix, own_suffix, own_suffix, ".wav", ".mp3", ".mkv"]))
    return f"{name} -> {suffix}: " + "; ".join(ops), bytes(data), suffix


def _outcome(read):
    """``("ok", value)`` or ``("error", type, message)`` for a HierfaceError; anything else propagates."""
    try:
        return ("ok", read())
    except HierfaceError as exc:
        assert "\n" not in str(exc), f"a multi-line message: {exc!s}"
        return ("error", type(exc), str(exc))


def _stream(path):
    with AudioStream(path, block_frames=1024) as stream:
        blocks = []
        for block in stream.blocks():
            assert block.dtype == np.float32 and block.ndim == 1 and 1 <= block.size <= 1024
            blocks.append(block)
        stream.check_length()
        return np.concatenate(blocks), stream.rate


def _check(path: Path) -> None:
    with no_hang(TIMEOUT_S, "reading one damaged audio file"), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        loaded = _outcome(lambda: load_audio(path))
        streamed = _outcome(lambda: _stream(path))
    others = [w for w in caught if not issubclass(w.category, (InputWarning, ResourceWarning))]
    assert not others, [f"{w.category.__name__}: {w.message}" for w in others]
    for w in caught:
        if issubclass(w.category, InputWarning):
            assert "\n" not in str(w.message)
    note(f"load_audio: {loaded[0]} {loaded[1:] if loaded[0] == 'error' else ''}")
    assert loaded[0] == streamed[0], (loaded, streamed)
    if loaded[0] == "error":
        assert loaded[1:] == streamed[1:]
        return
    audio = loaded[1]
    samples, rate = streamed[1]
    assert audio.samples.dtype == np.float32 and audio.samples.ndim == 1
    assert np.isfinite(audio.samples).all()
    assert np.abs(audio.samples).max(initial=0) <= 1.0
    assert MIN_RATE <= audio.rate <= MAX_RATE and audio.rate == rate
    assert audio.n_samples >= MIN_DURATION_S * audio.rate - 1
    # libsndfile's MP3 decoder (an MP3 under a .wav name) rounds differently with the read size: 5e-5 seen.
    assert samples.size == audio.n_samples
    np.testing.assert_allclose(audio.samples, samples, rtol=0, atol=1e-3)


@pytest.fixture(scope="module")
def case_folder(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz-audio")


def _run(case_folder, case):
    description, data, suffix = case
    note(description)
    path = case_folder / f"case{suffix}"
    path.write_bytes(data)
    try:
        _check(path)
    finally:
        path.unlink()


@_settings(N_EXAMPLES)
@given(case=mutated(["wav16", "wav32", "flac", "ogg"]))
def test_mutated_soundfile_formats(case_folder, case):
    _run(case_folder, case)


@_settings(N_FFMPEG_EXAMPLES)
@given(case=mutated(["mp3"]))
def test_mutated_mp3(case_folder, case):
    _run(case_folder, case)


@pytest.mark.parametrize("name", sorted(SEEDS))
def test_seeds_are_read_whole(case_folder, name):
    data, suffix = SEEDS[name]
    path = case_folder / f"seed{suffix}"
    path.write_bytes(data)
    with warnings.catch_warnings():
        warnings.simplefilter("error", InputWarning)
        audio = load_audio(path)
    assert audio.duration >= 0.25 - 0.01
