"""app/audio: the player's clock, the microphone queue and the recorder, on the fake clock and on a real device.

The first part runs on :class:`~app.audio.fake.FakeBackend` (deterministic: the test moves the clock and
the callbacks run inside ``clock.advance``). With block period T and output latency L, output block k of a
stream started at t0 is asked for at t0 + k*T and heard from t0 + k*T + L, so a clip played from 0 at
t0 = 0 is heard at clock t at ``max(0, t - L)`` exactly, once the first block is anchored.

The second part plays and records through PortAudio on a private PulseAudio null sink
(``tests/audio_server.py``; its monitor is the loopback): a few seconds each, in the normal suite.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest
import soundfile as sf

from app.audio import capture as capture_mod
from app.audio.backend import NO_INPUT_MESSAGE, NO_OUTPUT_MESSAGE, AudioDevice, AudioDeviceError
from app.audio.capture import Capture, Recorder
from app.audio.fake import FakeBackend, FakeClock
from app.audio.player import Player
from app.audio.portaudio import SoundDeviceBackend
from hierface_core.errors import HierfaceError, OutputError
from hierface_core.files.store import TMP_PREFIX

import audio_server

#: The session's PulseAudio null sink (a fixture: pytest finds it by this name in the module).
pulse_audio = audio_server.pulse_audio

RATE = 16000
EXACT = 1e-9          # "exactly": float rounding only (a sample is 62.5 us)


def clip(seconds: float, rate: int = RATE, seed: int = 0) -> np.ndarray:
    """(n,) float32: a clip whose every sample is distinct (a ramp plus noise), to see what was copied."""
    n = int(round(seconds * rate))
    rng = np.random.default_rng(seed)
    return (0.5 * np.arange(n) / n + 0.01 * rng.standard_normal(n)).astype(np.float32)


def fake_player(seconds=1.0, *, blocksize=160, latency=0.05, loop=False, start=0.0):
    backend = FakeBackend(FakeClock(start), output_latency=latency)
    x = clip(seconds)
    return backend, x, Player(backend, x, RATE, blocksize=blocksize, loop=loop)


def played(backend) -> np.ndarray:
    """Everything the output streams were given, channel 0, concatenated."""
    return np.concatenate([b[:, 0] for b in backend.played]) if backend.played else np.zeros(0, np.float32)


# =============================================================================== Player on the fake clock

@pytest.mark.parametrize("blocksize", [160, 1024])        # a block shorter and longer than the latency
@pytest.mark.parametrize("start", [0.0, 1234.5])
def test_position_is_the_clock_minus_the_output_latency(blocksize, start):
    backend, x, p = fake_player(2.0, blocksize=blocksize, start=start)
    clock = backend.clock
    assert p.position_s() == 0.0 and not p.playing
    p.play()
    assert p.playing
    assert p.position_s() == 0.0                          # no callback yet: the start position
    t = 0.0
    for dt in [0.0] + [0.0137] * 100:                     # not a multiple of the block period
        clock.advance(dt)
        t += dt
        assert p.position_s() == pytest.approx(max(0.0, t - 0.05), abs=EXACT), t
        assert p.position_s(now=start + t + 0.01) == pytest.approx(max(0.0, t + 0.01 - 0.05), abs=EXACT)
    # what the device was given is the clip, sample for sample, from the start
    got = played(backend)
    assert np.array_equal(got, x[:len(got)])
    assert len(got) == (int(t / (blocksize / RATE) + 1e-6) + 1) * blocksize   # blocks asked for at k*T <= t


def test_pause_freezes_and_resume_waits_for_its_sound():
    backend, x, p = fake_player(3.0)
    clock = backend.clock
    p.play()
    clock.advance(0.5)
    assert p.position_s() == pytest.approx(0.45, abs=EXACT)
    p.pause()
    assert not p.playing
    assert p.position_s() == pytest.approx(0.45, abs=EXACT)
    n_before = len(backend.played)
    clock.advance(1.0)
    assert p.position_s() == pytest.approx(0.45, abs=EXACT)
    assert len(backend.played) == n_before + 100          # the stream stays open while paused ...
    assert not np.any(played(backend)[n_before * 160:])   # ... playing zeros
    p.play()                                              # at 1.5: the next block is asked for at 1.51
    assert p.position_s() == pytest.approx(0.45, abs=EXACT)
    clock.advance(0.05)                                   # 1.55: that block is heard only from 1.56
    assert p.position_s() == pytest.approx(0.45, abs=EXACT)
    assert p.position_s(now=clock.now) == pytest.approx(0.45, abs=EXACT)
    clock.advance(0.04)                                   # 1.59
    assert p.position_s() == pytest.approx(0.45 + 0.03, abs=EXACT)
    resumed = backend.played[n_before + 100][:, 0]        # the first block after play(): from 0.45 s on
    assert np.array_equal(resumed, x[7200:7360])


def test_seek_jumps_and_holds_the_target_until_it_is_heard():
    backend, x, p = fake_player(3.0)
    clock = backend.clock
    p.seek(1.0)                                           # paused: the frozen position moves
    assert p.position_s() == 1.0 and not p.playing
    p.play()
    clock.advance(0.5)
    assert p.position_s() == pytest.approx(1.45, abs=EXACT)
    p.seek(2.0)
    assert p.position_s() == 2.0                          # the target until the next callback anchors
    clock.advance(0.005)
    assert p.position_s() == 2.0
    clock.advance(0.005)                                  # 0.51: the block from 2.0 s, heard from 0.56
    assert np.array_equal(backend.played[-1][:, 0], x[32000:32160])
    clock.advance(0.045)                                  # 0.555: older blocks still sound; hold the target
    assert p.position_s() == 2.0
    assert p.position_s(now=clock.now) == 2.0             # the same without the live answers' ratchet
    clock.advance(0.045)                                  # 0.6
    assert p.position_s() == pytest.approx(2.04, abs=EXACT)
    p.seek(-5.0)
    assert p.position_s() == 0.0
    p.seek(99.0)                                          # beyond the end: the end
    assert p.position_s() == pytest.approx(3.0, abs=EXACT)


def test_loop_wraps_around_without_a_gap():
    backend, x, p = fake_player(0.5, loop=True)
    clock = backend.clock
    p.play()
    clock.advance(1.23)
    assert p.playing and not p.at_end
    assert p.position_s() == pytest.approx((1.23 - 0.05) % 0.5, abs=EXACT)
    got = played(backend)
    assert np.array_equal(got, np.tile(x, 4)[:len(got)])  # sample after sample, across every wrap
    p.loop = False                                        # the lap being played (the third) is the last
    clock.advance(0.319)                                  # 1.549: heard 1.499 -> 0.499 of the third lap
    assert p.playing
    assert p.position_s() == pytest.approx(0.499, abs=EXACT)
    clock.advance(0.002)                                  # its end was heard at 1.55
    assert not p.playing and p.at_end
    assert p.position_s() == pytest.approx(0.5, abs=EXACT)


def test_the_end_stops_playing_when_its_sound_has_been_heard():
    backend, x, p = fake_player(0.5)
    clock = backend.clock
    p.play()
    clock.advance(0.549)
    assert p.playing and not p.at_end
    assert p.position_s() == pytest.approx(0.499, abs=EXACT)
    clock.advance(0.002)                                  # the last sample was heard at 0.55
    assert not p.playing and p.at_end
    assert p.position_s() == pytest.approx(0.5, abs=EXACT)
    clock.advance(1.0)
    assert p.position_s() == pytest.approx(0.5, abs=EXACT)
    got = played(backend)
    assert np.array_equal(got[:8000], x) and not np.any(got[8000:])
    p.play()                                              # at the end (1.551), play starts again at 0
    assert p.playing and p.position_s() == 0.0
    clock.advance(0.1)                                    # the block asked for at 1.56 is heard from 1.61
    assert p.position_s() == pytest.approx(0.041, abs=EXACT)


def test_underruns_are_counted():
    backend, x, p = fake_player(1.0)
    p.play()
    backend.clock.advance(0.1)
    assert p.underruns == 0
    backend.underrun_next(2)
    backend.clock.advance(0.1)
    assert p.underruns == 2
    backend.clock.advance(0.1)
    assert p.underruns == 2


def test_a_stall_of_the_device_holds_the_picture_until_the_sound_goes_on():
    backend, x, p = fake_player(3.0)
    clock = backend.clock
    p.play()
    clock.advance(0.5)
    backend.stall_output(0.1)             # block 51, due at 0.51, is asked for at 0.61 and heard from 0.66
    seen = []
    for _ in range(300):
        clock.advance(0.001)
        seen.append((clock.now, p.position_s()))
    t, pos = np.array(seen).T
    assert np.all(np.diff(pos) >= -EXACT)
    held = (t > 0.56 + 1e-6) & (t < 0.66 - 1e-6)
    assert np.allclose(pos[held], 0.51, atol=EXACT)      # the end of the sound handed over before the stall
    late = t > 0.66 + 1e-6
    assert np.allclose(pos[late], t[late] - 0.15, atol=EXACT)
    assert p.clock_jumps == 1 and p.underruns == 0


def test_a_lost_device_stops_playing_with_a_message():
    backend, x, p = fake_player(3.0)
    p.play()
    backend.clock.advance(1.28)
    assert p.error is None
    backend.lose_device()
    backend.clock.advance(0.5)                            # nobody looks for a while
    assert not p.playing
    assert p.error == ("the output device stopped (disconnected?) at 1.2 s; "
                       "choose another in Devices and press play")
    assert p.position_s() == pytest.approx(1.23, abs=EXACT)   # frozen where the sound stopped
    backend.clock.advance(1.0)
    assert p.position_s() == pytest.approx(1.23, abs=EXACT)
    with pytest.raises(AudioDeviceError, match="stopped"):
        p.stream.start()                                  # a lost stream is never restarted
    with pytest.raises(AudioDeviceError) as err:          # play() opens a new stream: there is no device
        p.play()
    assert str(err.value) == NO_OUTPUT_MESSAGE
    assert not p.playing


def test_a_device_that_dies_without_telling_is_noticed():
    """A stream that is no longer active though nobody stopped it counts as lost (no finished callback)."""
    backend, x, p = fake_player(3.0)
    p.play()
    backend.clock.advance(0.53)
    p.stream._active = False                              # died silently
    assert not p.playing
    assert "stopped (disconnected?) at 0.5 s" in p.error
    assert p.position_s() == pytest.approx(0.48, abs=EXACT)


def test_without_a_device_play_and_start_say_what_to_do():
    backend = FakeBackend(devices=[])
    assert backend.devices() == [] and backend.default_device("output") is None
    p = Player(backend, clip(1.0), RATE)                 # nothing opens until play()
    with pytest.raises(AudioDeviceError) as err:
        p.play()
    assert isinstance(err.value, HierfaceError)
    assert str(err.value) == NO_OUTPUT_MESSAGE
    assert "hierface can still synthesize and export" in str(err.value)
    assert not p.playing and p.error is None
    with pytest.raises(AudioDeviceError) as err:
        Capture(backend).start()
    assert str(err.value) == NO_INPUT_MESSAGE
    only_out = FakeBackend(devices=[AudioDevice(3, "Speakers", "Fake", 0, 2, 48000.0)])
    with pytest.raises(AudioDeviceError, match="'Speakers' has no inputs"):
        Capture(only_out, device=3).start()
    with pytest.raises(AudioDeviceError, match="number 7 is not connected"):
        Player(only_out, clip(1.0), RATE, device=7).play()


def test_close_releases_the_stream_and_play_reopens_it():
    backend, x, p = fake_player(3.0)
    p.play()
    backend.clock.advance(0.5)
    first = p.stream
    p.close()
    assert first.closed and p.stream is None and not p.playing
    assert p.error is None                                # our own stop is no lost device
    assert p.position_s() == pytest.approx(0.45, abs=EXACT)
    p.play()
    assert p.stream is not first and p.playing
    backend.clock.advance(0.1)
    assert p.position_s() == pytest.approx(0.50, abs=EXACT)


# =============================================================================== Capture on the fake clock

def test_capture_delivers_the_input_in_order_with_its_times():
    signal = clip(0.07, seed=3)                           # 1120 samples: 7 blocks of 160
    backend = FakeBackend(FakeClock(2.0), input_signal=signal, input_latency=0.01)
    cap = Capture(backend, rate=RATE, blocksize=160)
    assert cap.read() == []
    cap.start()
    backend.clock.advance(0.0999)
    blocks = cap.read()
    assert len(blocks) == 9
    backend.clock.advance(0.0001)
    blocks += cap.read()
    assert [b.index for b in blocks] == [160 * k for k in range(10)]
    got = np.concatenate([b.samples for b in blocks])
    assert got.dtype == np.float32 and got.shape == (1600,)
    assert np.array_equal(got[:1120], signal) and not np.any(got[1120:])    # then silence
    for k, b in enumerate(blocks):
        assert b.adc_time == pytest.approx(2.0 + 0.01 * k - 0.01, abs=EXACT)
        assert b.arrival_time == pytest.approx(2.0 + 0.01 * (k + 1), abs=EXACT)
    assert cap.n_samples == 1600
    assert cap.latency_s == pytest.approx(0.01)
    assert cap.read() == []


def test_capture_counts_overruns_and_reports_a_lost_device():
    backend = FakeBackend(input_signal=clip(1.0))
    cap = Capture(backend, rate=RATE, blocksize=160)
    cap.start()
    backend.overrun_next(3)
    backend.clock.advance(0.1)
    assert cap.overruns == 3 and cap.error is None
    cap.stop()
    assert cap.error is None                              # our own stop
    cap.start()
    backend.clock.advance(0.123)
    backend.lose_device()
    assert cap.error == ("the input device (microphone) stopped (disconnected?) after 0.1 s; "
                         "choose another in Devices and start again")
    assert len(cap.read()) == 12
    with pytest.raises(AudioDeviceError, match="no audio input device"):
        cap.start()


def test_read_blocking_returns_what_arrived_or_nothing_after_the_timeout():
    backend = FakeBackend(input_signal=clip(1.0))
    cap = Capture(backend, rate=RATE, blocksize=160)
    cap.start()
    t0 = time.monotonic()
    assert cap.read_blocking(0.05) == []
    assert time.monotonic() - t0 >= 0.04
    backend.clock.advance(0.03)
    assert [b.index for b in cap.read_blocking(1.0)] == [0, 160, 320]


def test_capture_mixes_several_channels_down_to_their_mean():
    from app.audio.backend import StreamStatus, StreamTime

    cap = Capture(FakeBackend(), rate=RATE, blocksize=4)
    block = np.array([[1.0, 0.0], [0.5, 0.5], [-1.0, 0.0], [0.25, 0.75]], np.float32)
    cap._callback(block, 4, StreamTime(inputBufferAdcTime=1.0, currentTime=1.5), StreamStatus())
    (b,) = cap.read()
    assert np.array_equal(b.samples, np.array([0.5, 0.5, -0.5, 0.5], np.float32))
    assert (b.adc_time, b.arrival_time, b.index) == (1.0, 1.5, 0)


# =============================================================================== Recorder on the fake clock

def fake_recording(tmp_path, seconds=0.5, subtype="PCM_16"):
    signal = (0.9 * np.sin(np.arange(int(seconds * RATE)) * 0.05)).astype(np.float32)
    signal[:1600] *= 0.1                                  # a quiet start: the meter must see it
    backend = FakeBackend(input_signal=signal)
    cap = Capture(backend, rate=RATE, blocksize=160)
    rec = Recorder(cap, subtype=subtype)
    tmp_path.mkdir(parents=True, exist_ok=True)
    rec.start(tmp_path)
    return backend, cap, rec, signal


@pytest.mark.parametrize("subtype, tol", [("FLOAT", 0.0), ("PCM_16", 2.0 / 32768)])   # 16 bits: x*32767/32768
def test_recorder_writes_what_was_captured(tmp_path, subtype, tol):
    backend, cap, rec, signal = fake_recording(tmp_path, subtype=subtype)
    tmp = rec.path
    assert tmp.parent == tmp_path and tmp.name.startswith(TMP_PREFIX) and tmp.suffix == ".wav"
    assert rec.poll() == -math.inf                        # nothing yet
    backend.clock.advance(0.1)
    quiet = rec.poll()
    assert quiet == pytest.approx(20 * math.log10(np.abs(signal[800:1600]).max()), abs=1e-3)
    backend.clock.advance(0.3)
    loud = rec.poll()
    assert loud == pytest.approx(20 * math.log10(np.abs(signal[5600:6400]).max()), abs=1e-3)
    assert loud > quiet + 15
    backend.clock.advance(0.2)                            # past the signal's end: silence
    assert rec.poll() == -math.inf
    assert rec.poll() == -math.inf                        # nothing new: the same answer
    assert rec.duration_s == pytest.approx(0.6)
    path = rec.stop()
    assert path == tmp and not cap.running
    data, rate = sf.read(str(path), dtype="float32")
    assert rate == RATE and data.shape == (9600,)
    assert np.abs(data[:8000] - signal).max() <= tol and not np.any(data[8000:])
    assert rec.peak_dbfs == pytest.approx(20 * math.log10(np.abs(signal).max()), abs=1e-3)
    assert rec.stop() == path                             # stop twice: the same file


def test_keep_renames_atomically_and_refuses_a_foreign_file(tmp_path):
    backend, cap, rec, signal = fake_recording(tmp_path / "work")
    backend.clock.advance(0.6)
    tmp = rec.stop()
    inode = os.stat(tmp).st_ino
    foreign = tmp_path / "mine.wav"
    foreign.write_bytes(b"the user's own file")
    with pytest.raises(OutputError, match="was not written by hierface"):
        rec.keep(foreign)
    assert foreign.read_bytes() == b"the user's own file"
    assert tmp.exists()                                   # still there: keep it under another name
    with pytest.raises(OutputError, match="is a folder"):
        rec.keep(tmp_path / "work")
    target = tmp_path / "take.wav"
    assert rec.keep(target) == target
    assert not tmp.exists() and rec.path is None
    assert os.stat(target).st_ino == inode               # renamed, not copied
    data, rate = sf.read(str(target), dtype="float32")
    assert rate == RATE and np.abs(data[:8000] - signal).max() <= 2 / 32768
    assert [p.name for p in (tmp_path / "work").iterdir()] == []
    # a second take may replace a recording hierface kept
    backend2, cap2, rec2, _ = fake_recording(tmp_path / "work", seconds=0.2)
    backend2.clock.advance(0.3)
    rec2.keep(target)
    assert sf.info(str(target)).frames == 4800


def test_keep_copies_across_file_systems_then_renames(tmp_path, monkeypatch):
    backend, cap, rec, signal = fake_recording(tmp_path / "work")
    backend.clock.advance(0.6)
    tmp = rec.stop()
    monkeypatch.setattr(capture_mod, "_same_filesystem", lambda path, folder: False)
    renames = []
    real_replace = os.replace
    monkeypatch.setattr(os, "replace", lambda a, b: (renames.append((a, b)), real_replace(a, b)))
    target = tmp_path / "out" / "take.wav"
    rec.keep(target)
    assert not tmp.exists() and target.exists()
    (src, dst), = renames                                 # one rename, of a copy beside the target
    assert os.path.dirname(src) == str(target.parent) and os.path.basename(src).startswith(TMP_PREFIX)
    assert str(dst) == str(target)
    assert sf.info(str(target)).frames == 9600
    assert sorted(p.name for p in target.parent.iterdir()) == ["take.wav"]


def test_discard_removes_the_temporary_file(tmp_path):
    backend, cap, rec, signal = fake_recording(tmp_path)
    backend.clock.advance(0.2)
    rec.poll()
    tmp = rec.path
    assert tmp.exists()
    rec.discard()                                         # while recording: stops first
    assert not tmp.exists() and rec.path is None and not cap.running
    assert list(tmp_path.iterdir()) == []
    rec.discard()                                         # twice: nothing left to do
    with pytest.raises(OutputError):
        rec.keep(tmp_path / "x.wav")


def test_recorder_without_a_microphone_leaves_no_file(tmp_path):
    rec = Recorder(Capture(FakeBackend(devices=[])))
    with pytest.raises(AudioDeviceError, match="no audio input device"):
        rec.start(tmp_path)
    assert list(tmp_path.iterdir()) == [] and rec.path is None


def test_sounddevice_backend_without_portaudio_lists_nothing(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_portaudio(name, *args, **kwargs):
        if name == "sounddevice":
            raise OSError("PortAudio library not found")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_portaudio)
    b = SoundDeviceBackend()
    assert b.devices() == [] and b.default_device("output") is None
    assert b.unavailable_reason().startswith("PortAudio (libportaudio2) is not installed: PortAudio library not")
    with pytest.raises(AudioDeviceError, match="libportaudio2"):
        Player(b, clip(0.1), RATE).play()


# =============================================================================== a real device (PulseAudio)

@pytest.fixture(scope="module")
def real(pulse_audio):
    """(backend, the 'pulse' device's index) on the session's null sink."""
    backend = SoundDeviceBackend()
    assert backend.unavailable_reason() is None
    dev = backend.device_named("pulse", "output")
    assert dev is not None, f"PortAudio does not list 'pulse': {[d.label for d in backend.devices()]}"
    return backend, dev.index


def play_and_watch(backend, dev, seconds=2.0):
    """Play a clip of ``seconds`` on ``dev`` and read its position every ~20 ms; returns the readings and the player.

    Readings: (wall time since play, position) with the wall time the middle of a read that took < 5 ms.
    """
    p = Player(backend, clip(seconds), RATE, device=dev, blocksize=1024)
    readings = []
    try:
        p.play()
        t0 = time.monotonic()
        while p.playing and time.monotonic() - t0 < seconds + 2.0:
            a = time.monotonic()
            pos = p.position_s()
            b = time.monotonic()
            if b - a < 0.005:
                readings.append(((a + b) / 2 - t0, pos))
            time.sleep(0.02)
        assert p.at_end, f"the {seconds:g} s clip did not finish within {seconds + 2:g} s"
    finally:
        p.close()
    return np.array(readings), p


def test_real_position_follows_the_wall_clock(real):
    """Wall-clock deltas and position deltas agree within 20 ms after the first second, and it never goes back.

    When the sound itself stalls (an underrun, or a clock jump: the sound server ran dry on this busy
    2-core machine) the position rightly follows the sound, not the wall: such an attempt is reported and
    played again, up to 3 times.
    """
    backend, dev = real
    attempts = []
    for _ in range(3):
        r, p = play_and_watch(backend, dev)
        wall, pos = r[:, 0], r[:, 1]
        assert np.all(np.diff(pos) >= 0), "the position went backwards"
        steady = (wall > 1.0) & (pos < 2.0)
        assert steady.sum() > 20
        w, q = wall[steady], pos[steady]
        err = (q - q[0]) - (w - w[0])
        attempts.append(f"latency {p.latency_s * 1000:.0f} ms, {p.underruns} underruns, {p.clock_jumps} clock "
                        f"jumps, {len(r)} readings, position - wall after 1 s {err.min() * 1000:+.1f}.."
                        f"{err.max() * 1000:+.1f} ms")
        if not (p.underruns or p.clock_jumps):
            break
    print("\nreal play: " + "; ".join(attempts))
    assert not (p.underruns or p.clock_jumps), f"the sound stalled in every attempt: {attempts}"
    assert np.abs(err).max() <= 0.020, attempts[-1]


def test_real_loopback_brings_back_the_tone_played(real):
    backend, dev = real
    x = np.zeros(int(1.2 * RATE), np.float32)
    onset = int(0.5 * RATE)
    x[onset:onset + 4000] = 0.5 * np.sin(2 * np.pi * 1000 * np.arange(4000) / RATE)
    cap = Capture(backend, device=dev, rate=RATE, blocksize=160)
    p = Player(backend, x, RATE, device=dev, blocksize=1024)
    blocks, readings = [], []
    try:
        cap.start()
        deadline = time.monotonic() + 5.0
        while not blocks and time.monotonic() < deadline:    # the microphone has started delivering
            blocks += cap.read_blocking(0.1)
        assert blocks, "no input within 5 s"
        p.play()
        deadline = time.monotonic() + 4.0
        while p.playing and time.monotonic() < deadline:
            now = p.stream.time
            readings.append((now, p.position_s(now)))
            blocks += cap.read_blocking(0.02)
        time.sleep(0.2)
        blocks += cap.read()
        in_latency, out_latency, overruns = cap.latency_s, p.latency_s, cap.overruns
    finally:
        p.close()
        cap.close()
    idx = [b.index for b in blocks]
    assert idx == list(range(idx[0], idx[0] + 160 * len(idx), 160)), "blocks missing or out of order"
    r = np.array(readings)
    sel = (r[:, 1] > 0.6) & (r[:, 1] < 0.74)
    assert sel.any()
    dac_onset = np.median(r[sel, 0] + 0.5 - r[sel, 1])   # when the tone's first sample reached the "speaker"
    sig = np.concatenate([b.samples for b in blocks])
    hits = np.flatnonzero(np.abs(sig) > 0.1)
    assert len(hits), "the tone did not come back through the monitor"
    first = hits[0]
    k = np.searchsorted(np.array(idx) - idx[0], first, side="right") - 1
    block = blocks[k]
    adc_onset = block.adc_time + (first - (block.index - idx[0])) / RATE
    delay = adc_onset - dac_onset
    arrival_delay = block.arrival_time - dac_onset
    print(f"\nreal loopback: ADC - DAC time of the onset {delay * 1000:+.1f} ms, the block holding it arrived "
          f"{arrival_delay * 1000:.0f} ms after its DAC time; latency out {out_latency * 1000:.0f} ms, "
          f"in {in_latency * 1000:.0f} ms; {overruns} overruns")
    assert abs(delay) < 0.030
    # the null sink renders (into its monitor) up to its 20 ms latency before the DAC time it reports
    assert -0.030 < arrival_delay < 0.5
    back = sig[first:first + 3000]
    assert np.abs(back).max() == pytest.approx(0.5, abs=0.05)     # the same level (the sink is s16)


def test_real_recorder_records_a_second(real, tmp_path):
    backend, dev = real
    cap = Capture(backend, device=dev, rate=RATE, blocksize=160)
    rec = Recorder(cap)
    rec.start(tmp_path)
    try:
        t0 = time.monotonic()
        while not rec.duration_s and time.monotonic() - t0 < 5.0:   # the first block
            rec.poll()
            time.sleep(0.02)
        start_frames = int(round(rec.duration_s * RATE))
        with pytest.raises(AudioDeviceError, match="before rescanning"):
            backend.refresh()                                   # never under an open stream
        assert abs(backend.now() - cap.stream.time) < 0.01     # the clock of the streams' times
        t1 = time.monotonic()
        while time.monotonic() - t1 < 1.0:
            rec.poll()
            time.sleep(0.05)
        path = rec.stop()
        elapsed = time.monotonic() - t1
    finally:
        cap.close()
    info = sf.info(str(path))
    assert (info.samplerate, info.channels, info.subtype) == (RATE, 1, "PCM_16")
    assert info.frames == cap.n_samples == int(round(rec.duration_s * RATE))
    recorded = (info.frames - start_frames) / RATE
    print(f"\nreal record: {info.frames} frames, {recorded:.3f} s in {elapsed:.3f} s of wall time, "
          f"{cap.overruns} overruns")
    assert abs(recorded - elapsed) < 0.15
    kept = rec.keep(tmp_path / "take.wav")
    assert sf.info(str(kept)).frames == info.frames


def test_real_player_asks_for_more_buffering_when_told(real):
    backend, dev = real
    p = Player(backend, clip(0.5), RATE, device=dev, blocksize=1024, latency=0.3)
    try:
        p.play()
        assert p.latency_s >= 0.25
        time.sleep(0.2)
        assert p.playing
    finally:
        p.close()
    assert p.stream is None and not p.playing and p.error is None
