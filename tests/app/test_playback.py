"""The Playback tab offscreen: load a sound, synthesize, play with the picture on the stream's clock, export,
record, live, and no device at all.

The logic runs on the fake audio backend (its clock moves only when the test says); the device tests run
the same tab through real PortAudio on a PulseAudio null sink (tests/audio_server.py).
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess

import numpy as np
import pytest
import soundfile as sf
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QApplication

from app.audio.fake import FakeBackend
from app.playback.jobs import ExportPaths
from hierface_core.files.audio import load_audio
from hierface_core.files.ffmpeg import ffmpeg_exe
from hierface_core.synthesis.clip import frame_at


@pytest.fixture(scope="module")
def model(trained_sample):
    from hierface_core.speech_appearance.model import HierfaceModel

    return HierfaceModel.load(trained_sample)


def _playback(make_window, model, trained_sample, backend):
    win = make_window(audio_backend=backend)
    pb = win.playback
    pb.set_model(model, trained_sample)
    win.tabs.setCurrentWidget(pb)
    return win, pb


def _load(qtbot, pb, path):
    w = pb.load_sound(path)
    assert w is not None
    qtbot.waitUntil(lambda: pb.clip is not None and pb._job is None, timeout=120000)
    return pb.clip


def test_load_synthesize_and_the_picture_follows_the_fake_stream_clock(make_window, qtbot, model, trained_sample,
                                                                       sample_test_clip):
    """A video with landmarks beside it: synthesized, its truth and r_open drawn; playing, the frame shown is
    always the frame of the time the (fake) device is playing, whatever the device's latency."""
    backend = FakeBackend(output_latency=0.07)
    win, pb = _playback(make_window, model, trained_sample, backend)
    clip = _load(qtbot, pb, sample_test_clip.video_path)
    assert clip.n_rendered == clip.n_frames > 50
    assert pb.truth is not None and pb.truth.r_open is not None and pb.truth.r_open > 0.3
    assert pb.timeline.r_open == pb.truth.r_open
    assert "r_open" in pb.sound_label.text()
    assert pb.play()
    pb._timer.stop()                       # the test drives the polls; the clock is the fake device's
    shown = []
    for _ in range(int(clip.duration_s / 0.005) + 40):
        backend.clock.advance(0.005)
        pb.tick()
        expect = frame_at(pb.player.position_s(), clip.fps, clip.n_frames)
        assert pb._shown_frame == expect
        shown.append(pb._shown_frame)
    assert shown[0] == 0 and shown[-1] == clip.n_frames - 1
    assert np.all(np.diff(shown) >= 0)
    # the device's 70 ms of latency: at clock 0.5 s the sound heard is 0.43 s into the clip
    assert not pb.playing and pb.player.at_end
    assert set(pb.follower.drifts()) == {0}
    # the image on screen is the clip's frame (BGR -> RGB)
    np.testing.assert_array_equal(pb.face.image.image, clip.frame(clip.n_frames - 1)[..., ::-1])


def test_latency_delays_the_picture_with_the_sound(make_window, qtbot, model, trained_sample, sample_test_clip):
    backend = FakeBackend(output_latency=0.1)
    win, pb = _playback(make_window, model, trained_sample, backend)
    clip = _load(qtbot, pb, sample_test_clip.audio_path)
    pb.play()
    pb._timer.stop()
    backend.clock.advance(0.5)
    pb.tick()
    # 0.5 s after play, the device is playing what it was given 0.1 s ago
    assert abs(pb.player.position_s() - 0.4) <= 1024 / clip.audio.rate
    assert pb._shown_frame == frame_at(pb.player.position_s(), clip.fps, clip.n_frames)
    pb.pause()
    frozen = pb._shown_frame
    backend.clock.advance(0.5)
    pb.tick()
    assert pb._shown_frame == frozen
    pb.seek(1.0)
    assert pb._shown_frame == 25
    pb.step(1)
    assert pb._shown_frame == 26


def test_export_writes_h264_aac_csv_json(make_window, qtbot, model, trained_sample, sample_test_clip, tmp_path):
    win, pb = _playback(make_window, model, trained_sample, FakeBackend())
    clip = _load(qtbot, pb, sample_test_clip.audio_path)
    paths = ExportPaths.beside(tmp_path / "out.mp4")
    w = pb.export(paths)
    assert w is not None
    qtbot.waitUntil(lambda: pb._export is None, timeout=120000)
    probe = subprocess.run([ffmpeg_exe(), "-hide_banner", "-i", str(paths.video), "-map", "0:v:0", "-c", "copy",
                            "-f", "null", "-"], capture_output=True, text=True)
    log = probe.stderr
    assert "Video: h264" in log and "Audio: aac" in log
    frames = int([ln for ln in log.splitlines() if ln.startswith("frame=")][-1].split("frame=")[1].split()[0])
    assert frames == clip.n_frames
    rows = paths.params.read_text().splitlines()
    assert len(rows) == clip.n_frames + 1 and rows[0].startswith("frame,time_s")
    doc = json.loads(paths.landmarks.read_text())
    assert doc["n_frames"] == clip.n_frames and len(doc["frames"]) == clip.n_frames
    got = np.array([f["points"] for f in doc["frames"]])
    np.testing.assert_allclose(got, clip.shapes, atol=0.01)
    assert "wrote out.mp4" in pb.export_label.text()
    # a second export over its own files is allowed; over a file the user made, refused
    (tmp_path / "mine.params.csv").write_text("my own file\n")
    errors = []
    pb.error.connect(errors.append)
    assert pb.export(ExportPaths.beside(tmp_path / "mine.mp4")) is None
    assert errors and "was not written by hierface" in str(errors[0])
    assert (tmp_path / "mine.params.csv").read_text() == "my own file\n"


def test_no_device_says_so_and_everything_else_works(make_window, qtbot, model, trained_sample, sample_test_clip,
                                                     tmp_path):
    win, pb = _playback(make_window, model, trained_sample, FakeBackend(devices=[]))
    assert "No audio output or input device" in pb.device_label.text()
    assert pb.output_device is None and pb.input_device is None
    assert not pb.live_button.isEnabled() and not pb.record_button.isEnabled()
    clip = _load(qtbot, pb, sample_test_clip.audio_path)
    assert not pb.play_button.isEnabled()
    assert pb.play() is False
    pb.seek(1.0)                                   # scrubbing still shows frames
    assert pb._shown_frame == 25
    assert pb.start_live() is False
    pb.open_recorder()
    assert pb.recorder is None
    w = pb.export(ExportPaths.beside(tmp_path / "x.mp4"))
    qtbot.waitUntil(lambda: pb._export is None, timeout=120000)
    assert w is not None and (tmp_path / "x.mp4").stat().st_size > 1000
    assert clip.n_frames > 0


def test_device_lost_mid_play(make_window, qtbot, model, trained_sample, sample_test_clip):
    backend = FakeBackend()
    win, pb = _playback(make_window, model, trained_sample, backend)
    _load(qtbot, pb, sample_test_clip.audio_path)
    pb.play()
    pb._timer.stop()
    backend.clock.advance(0.3)
    pb.tick()
    backend.lose_device()
    backend.clock.advance(0.1)
    pb.tick()
    assert not pb.playing
    assert "stopped" in pb.device_label.text()
    pb.seek(0.5)                                   # the tab keeps working
    assert pb._shown_frame is not None


def test_record_keep_and_play(make_window, qtbot, model, trained_sample, sample_test_clip, tmp_path):
    """Recording through the fake input: the kept file holds exactly what the device captured, and is loaded."""
    speech = load_audio(sample_test_clip.audio_path)
    from hierface_core.speech.resample import resample

    sig = resample(speech.samples, speech.rate, 48000).astype(np.float32)[: 48000 * 2]
    backend = FakeBackend(input_signal=sig)
    win, pb = _playback(make_window, model, trained_sample, backend)
    pb.open_recorder()
    dlg = pb.recorder
    assert dlg is not None and dlg.recording
    for _ in range(25):
        backend.clock.advance(0.08)
        dlg.poll()
    assert dlg.level.value() > -60
    from app.playback.record_dialog import RECORDING_TEXT, STOPPED_TEXT

    assert dlg.heading.text() == RECORDING_TEXT
    dlg.stop()
    assert dlg.heading.text() == STOPPED_TEXT and "Recording" not in dlg.heading.text()   # it says it stopped
    kept = dlg.keep(tmp_path / "take1")
    assert kept == tmp_path / "take1.wav"
    data, rate = sf.read(kept, dtype="float32")
    assert rate == 48000 and len(data) >= 48000 * 2 - 1024
    np.testing.assert_allclose(data[: len(sig)], sig[: len(data)], atol=1 / 32768 * 1.01)
    qtbot.waitUntil(lambda: pb.clip is not None and pb._job is None, timeout=120000)
    assert pb.source == kept


def test_record_discard_leaves_nothing(make_window, qtbot, model, trained_sample, tmp_path):
    backend = FakeBackend(input_signal=np.zeros(48000, np.float32))
    win, pb = _playback(make_window, model, trained_sample, backend)
    pb.open_recorder()
    dlg = pb.recorder
    backend.clock.advance(0.5)
    dlg.poll()
    tmp = dlg.recorder.path
    assert tmp is not None and tmp.exists()
    dlg.reject()
    assert not tmp.exists()


def test_live_on_the_fake_microphone_gives_frames_with_their_latency(make_window, qtbot, model, trained_sample,
                                                                     sample_test_clip):
    speech = load_audio(sample_test_clip.audio_path)
    from hierface_core.speech.resample import resample

    sig = resample(speech.samples, speech.rate, 16000).astype(np.float32)
    backend = FakeBackend(input_signal=sig, input_latency=0.02)
    win, pb = _playback(make_window, model, trained_sample, backend)
    assert pb.start_live()
    live = pb.live
    for _ in range(100):                       # 1 s of microphone, in 10 ms steps
        backend.clock.advance(0.01)
        qtbot.wait(2)
    qtbot.waitUntil(lambda: live.frames >= 20, timeout=20000)
    qtbot.waitUntil(lambda: live.displayed_count > 0, timeout=5000)
    s = live.stats()
    assert s.input_ms == pytest.approx(20.0)
    assert s.window_ms == pytest.approx(40.0)
    assert pb.face.image.image is not None
    # every figure with its unit, in lines the panel keeps room for from the start (it does not jump)
    text = s.text()
    assert "processing" in text and f"processing {s.processing_ms:.1f} ms a frame" in text
    assert all(line.split()[-1] in ("ms", "frame", "overruns") for line in text.splitlines())
    fm = pb.live_label.fontMetrics()
    assert pb.live_label.minimumHeight() >= 3 * fm.lineSpacing()
    pb.stop_live()
    assert pb.live is None and "frames" in pb.live_label.text()


# ---------------------------------------------------------------------------- through real PortAudio

import audio_server  # noqa: E402  (tests/ is on sys.path)

pulse_audio = audio_server.pulse_audio      # the PulseAudio null sink fixture


def _real_playback(make_window, model, trained_sample):
    from PySide6.QtCore import Qt

    from app.audio.portaudio import SoundDeviceBackend

    win, pb = _playback(make_window, model, trained_sample, SoundDeviceBackend())
    for combo in (pb.output_combo, pb.input_combo):
        i = combo.findText("pulse", flags=Qt.MatchFlag.MatchContains)
        assert i >= 0, [combo.itemText(k) for k in range(combo.count())]
        combo.setCurrentIndex(i)
    return win, pb


def _speech(path, seconds: float, rate: int) -> np.ndarray:
    from hierface_core.speech.resample import resample

    a = load_audio(path)
    x = resample(a.samples, a.rate, rate).astype(np.float32)
    return np.tile(x, int(np.ceil(seconds * rate / len(x))))[: int(seconds * rate)]


def test_a_minute_through_a_real_device_never_drifts_a_frame(pulse_audio, make_window, qtbot, model, trained_sample,
                                                              sample_test_clip, tmp_path):
    """60 s of sound on the null sink, the real poll timer: every frame shown is within +-1 frame of the frame
    whose audio the device plays at that moment (METRICS.md A/V drift), unless the machine stopped the process
    for longer than a frame while it was being drawn (rare: at most 2% of frames)."""
    from app.playback.follow import drift_summary

    wav = tmp_path / "minute.wav"
    sf.write(str(wav), _speech(sample_test_clip.audio_path, 60.0, 16000), 16000, subtype="PCM_16")
    win, pb = _real_playback(make_window, model, trained_sample)
    clip = _load(qtbot, pb, wav)
    assert clip.n_frames == 1500
    assert pb.play(), pb.device_label.text()
    qtbot.waitUntil(lambda: not pb.playing, timeout=120000)
    assert pb.player.error is None and pb.player.at_end
    log = list(pb.follower.log)
    s = drift_summary(log, clip.n_frames)
    # A frame is judged on what the app does: from the poll that chose it to its being on screen, its drawing
    # takes a few ms. When the machine does not run the process for longer than a frame in between (a shared
    # VM here stalls up to ~110 ms, see bench/av_drift.py), the device moves on meanwhile; such frames are
    # counted, and must stay rare, but their drift measures the machine, not the follower.
    frame_s = 1 / clip.fps
    judged = [e for e in log if e[3] <= frame_s]
    late = [(e[0], e[1], round(1000 * e[3])) for e in judged if abs(e[0] - e[1]) > 1]
    assert not late, (late, s, f"{pb.player.underruns} underruns")
    assert len(judged) >= 0.98 * len(log), (len(log) - len(judged), "frames drawn slower than a frame")
    # frames can be skipped (not a fault: the picture follows a sound that jumped after an underrun, or a GUI
    # thread that stalled on a loaded machine), but they move forward and reach the end
    shown = [e[0] for e in log]
    assert shown[-1] == clip.n_frames - 1 and np.all(np.diff(shown) > 0)
    assert s["shown"] > clip.n_frames // 2


def test_record_from_a_real_device_and_read_it_back(pulse_audio, make_window, qtbot, model, trained_sample,
                                                    tmp_path):
    """A tone played to the null sink is recorded from its monitor by the Record dialog and kept as a WAV."""
    from app.audio.player import Player

    win, pb = _real_playback(make_window, model, trained_sample)
    tone = (0.5 * np.sin(2 * np.pi * 440 * np.arange(16000 * 4) / 16000)).astype(np.float32)
    player = Player(pb.backend, tone, 16000, device=pb.output_device, blocksize=512)
    player.play()
    try:
        pb.open_recorder()
        dlg = pb.recorder
        assert dlg.recording, dlg.message.text()
        qtbot.waitUntil(lambda: dlg.recorder.duration_s >= 1.5, timeout=15000)
        dlg.stop()
    finally:
        player.close()
    kept = dlg.keep(tmp_path / "take.wav")
    data, rate = sf.read(kept, dtype="float32")
    assert rate == 48000 and abs(len(data) / rate - dlg.recorder.duration_s) < 0.05
    assert len(data) >= int(1.5 * rate)
    spec = np.abs(np.fft.rfft(data[-rate:]))
    assert abs(np.argmax(spec) * rate / rate - 440) <= 2        # the tone came back
    qtbot.waitUntil(lambda: pb.clip is not None and pb._job is None, timeout=60000)


def test_live_mode_on_the_real_loopback_makes_frames(pulse_audio, make_window, qtbot, model, trained_sample,
                                                     sample_test_clip):
    """Speech played to the null sink comes back through its monitor as the microphone: frames, one per 40 ms."""
    from app.audio.player import Player

    win, pb = _real_playback(make_window, model, trained_sample)
    assert pb.start_live(), pb.device_label.text()
    live = pb.live
    player = Player(pb.backend, _speech(sample_test_clip.audio_path, 6.0, 16000), 16000, device=pb.output_device,
                    blocksize=512)
    player.play()
    try:
        qtbot.waitUntil(lambda: live.frames >= 75, timeout=20000)
    finally:
        player.close()
    qtbot.waitUntil(lambda: live.displayed_count >= 50, timeout=5000)
    s = live.stats()
    assert live.error is None
    assert 0 < s.input_ms < 500 and np.isfinite(s.controlled_ms)
    opening = np.array([o for _, o, _ in live.trace])
    assert np.ptp(opening) > 0.02                  # the mouth moved with the speech
    pb.stop_live()
    assert "frames" in pb.live_label.text()


def test_cancel_a_synthesis_leaves_nothing_half_loaded(make_window, qtbot, model, trained_sample, sample_test_clip):
    win, pb = _playback(make_window, model, trained_sample, FakeBackend())
    pb.load_sound(sample_test_clip.video_path)
    pb.cancel()
    qtbot.waitUntil(lambda: pb._job is None, timeout=60000)
    assert pb.clip is None and pb.source is None and pb.player is None
    assert pb.sound_label.text() == "Cancelled"
    assert not pb.progress.isVisible() and pb.open_button.isEnabled()


def test_loop_plays_again_from_the_start(make_window, qtbot, model, trained_sample, sample_test_clip):
    backend = FakeBackend(output_latency=0.0)
    win, pb = _playback(make_window, model, trained_sample, backend)
    clip = _load(qtbot, pb, sample_test_clip.audio_path)
    pb.face.setFocus()
    qtbot.keyClick(pb.face, "l")                    # L: loop on (a shortcut local to the tab)
    assert pb.loop_box.isChecked() and pb.player.loop
    pb.play()
    pb._timer.stop()
    t = 0.0
    while t < clip.duration_s + 0.5:
        backend.clock.advance(0.01)
        t += 0.01
        pb.tick()
    assert pb.playing
    assert pb._shown_frame == frame_at(pb.player.position_s(), clip.fps, clip.n_frames) < 20


def test_space_plays_and_pauses(make_window, qtbot, model, trained_sample, sample_test_clip):
    win, pb = _playback(make_window, model, trained_sample, FakeBackend())
    _load(qtbot, pb, sample_test_clip.audio_path)
    pb.face.setFocus()                              # the face view has the focus, not a button
    qtbot.keyClick(pb.face, " ")
    assert pb.playing and pb.play_button.text() == "Pause"
    qtbot.keyClick(pb.face, " ")
    assert not pb.playing and pb.play_button.text() == "Play"


def test_live_microphone_lost_says_so_and_stops(make_window, qtbot, model, trained_sample):
    backend = FakeBackend(input_signal=np.zeros(16000, np.float32))
    win, pb = _playback(make_window, model, trained_sample, backend)
    assert pb.start_live()
    backend.clock.advance(0.2)
    backend.lose_device()
    backend.clock.advance(0.1)
    qtbot.waitUntil(lambda: pb.live is None, timeout=10000)
    assert "stopped" in pb.device_label.text().lower() or "lost" in pb.device_label.text().lower()
    assert not pb.live_button.isChecked()


def test_the_help_lists_the_playback_keys():
    from app.actions import help_sections

    sections = dict(help_sections())
    assert ("Space", "Play / pause") in sections["Playback"]


def test_the_chosen_devices_are_remembered_by_name(qtbot, tmp_path):
    """Chosen once, the device is chosen again next time, even at another index; gone, the default is used."""
    from PySide6.QtCore import QSettings

    from app.audio.backend import AudioDevice
    from app.playback.workspace import PlaybackWorkspace
    from app.session import Session
    from app.workers import WorkerPool

    devs = [AudioDevice(0, "Speakers", "Fake", 0, 2, 48000.0), AudioDevice(1, "Headphones", "Fake", 0, 2, 48000.0),
            AudioDevice(2, "Mic", "Fake", 1, 0, 48000.0)]
    settings = QSettings(str(tmp_path / "s.ini"), QSettings.Format.IniFormat)

    def tab(devices):
        w = PlaybackWorkspace(Session(), WorkerPool(1), FakeBackend(devices=devices), settings=settings)
        qtbot.addWidget(w)
        return w

    pb = tab(devs)
    assert pb.output_combo.currentText().startswith("Speakers")
    pb.output_combo.setCurrentIndex(pb.output_combo.findText("Headphones", flags=Qt.MatchFlag.MatchStartsWith))
    moved = [AudioDevice(0, "Mic", "Fake", 1, 0, 48000.0), AudioDevice(3, "Speakers", "Fake", 0, 2, 48000.0),
             AudioDevice(5, "Headphones", "Fake", 0, 2, 48000.0)]
    again = tab(moved)
    assert again.output_combo.currentText().startswith("Headphones") and again.output_device == 5
    gone = tab([d for d in moved if d.name != "Headphones"])
    assert gone.output_combo.currentText().startswith("Speakers")


def test_rescan_while_live_is_refused_and_keeps_the_devices(make_window, qtbot, model, trained_sample):
    win, pb = _playback(make_window, model, trained_sample, FakeBackend(input_signal=np.zeros(1600, np.float32)))
    messages = []
    pb.status.connect(messages.append)
    assert pb.start_live()
    before = pb.input_device
    pb.refresh_devices()
    assert pb.live is not None and pb.input_device == before is not None
    assert messages and "before rescanning" in messages[-1]
    pb.stop_live()


def test_cancel_an_export_leaves_no_file(make_window, qtbot, model, trained_sample, sample_test_clip, tmp_path):
    win, pb = _playback(make_window, model, trained_sample, FakeBackend())
    _load(qtbot, pb, sample_test_clip.audio_path)
    paths = ExportPaths.beside(tmp_path / "out.mp4")
    pb.export(paths)
    assert pb.export_button.text() == "Cancel export"
    pb.export_button.click()                       # the same button cancels
    qtbot.waitUntil(lambda: pb._export is None, timeout=60000)
    assert "cancelled" in pb.export_label.text()
    assert not any(p.exists() for p in (paths.video, paths.params, paths.landmarks))
    assert [p.name for p in tmp_path.iterdir()] == []      # no temporary left either
    assert pb.export_button.text().startswith("Export")


def test_a_failed_open_sound_keeps_the_clip_that_was_loaded(make_window, qtbot, model, trained_sample,
                                                            sample_test_clip, tmp_path):
    win, pb = _playback(make_window, model, trained_sample, FakeBackend())
    errors = []
    pb.error.disconnect()
    pb.error.connect(errors.append)
    clip = _load(qtbot, pb, sample_test_clip.video_path)
    pb.seek(1.0)
    shown, time_text = pb._shown_frame, pb.time_label.text()
    not_sound = tmp_path / "notes.wav"
    not_sound.write_text("this is a text file, not a sound")
    pb.load_sound(not_sound)
    # while the new one is synthesized, the clip loaded stays on screen and in the timeline
    assert pb.clip is clip and pb.source == sample_test_clip.video_path and pb.timeline.duration_s == clip.duration_s
    qtbot.waitUntil(lambda: pb._job is None, timeout=60000)
    assert len(errors) == 1
    assert pb.clip is clip and pb.source == sample_test_clip.video_path and pb.player is not None
    assert pb._shown_frame == shown and pb.time_label.text() == time_text
    assert pb.face.image.image is not None and pb.timeline.duration_s == clip.duration_s
    assert "notes.wav: could not be loaded" in pb.sound_label.text()
    assert sample_test_clip.video_path.name in pb.sound_label.text()
    assert pb.play_button.isEnabled() and pb.export_button.isEnabled()
    assert pb.play()


def test_a_new_sound_replaces_the_clip_only_when_it_is_ready(make_window, qtbot, model, trained_sample,
                                                            sample_test_clip, tmp_path):
    win, pb = _playback(make_window, model, trained_sample, FakeBackend())
    first = _load(qtbot, pb, sample_test_clip.video_path)
    again = shutil.copy(sample_test_clip.audio_path, tmp_path / "again.wav")     # another sound file, as short
    pb.load_sound(again)
    assert pb.clip is first and "stays until it is ready" in pb.sound_label.text()
    pb.cancel()
    qtbot.waitUntil(lambda: pb._job is None, timeout=60000)
    assert pb.clip is first and pb.source == sample_test_clip.video_path and "Cancelled" in pb.sound_label.text()
    second = _load(qtbot, pb, again)
    assert second is not first and pb.source == again
    assert pb.timeline.duration_s == second.duration_s


def test_r_open_is_named_as_another_faces_when_the_clip_is_not_the_models_speaker(
        make_window, qtbot, model, trained_sample, sample_test_clip, tmp_path):
    """The same sentence with the face stretched 30 % wider: other proportions, another face than the model's."""
    from hierface_core.files.pts import read_landmarks

    other = _stretched_clip(sample_test_clip, tmp_path / "other.mp4")
    assert other.with_suffix(".landmarks.json").exists() and read_landmarks(other.with_suffix(".landmarks.json"))
    win, pb = _playback(make_window, model, trained_sample, FakeBackend())
    _load(qtbot, pb, other)
    assert pb.truth is not None and pb.truth.same_face is False
    assert "another face than the model's" in pb.sound_label.text()
    assert "against the person's mouth" not in pb.sound_label.text()
    assert "another face" in pb.timeline.plots["opening"].titleLabel.text
    _load(qtbot, pb, sample_test_clip.video_path)
    assert pb.truth.same_face is True and "against the person's mouth" in pb.sound_label.text()


def _stretched_clip(clip, out, factor: float = 1.3):
    """``clip``'s video and landmarks stretched ``factor`` times wider about the image centre (same sound)."""
    import cv2

    from hierface_core.files.landmarks import write_landmarks_json
    from hierface_core.files.pts import read_landmarks
    from hierface_core.files.video import VideoWriter, iter_frames, probe_video

    info = probe_video(clip.video_path)
    w, h = info.size
    sound = load_audio(clip.video_path)
    M = np.array([[factor, 0.0, (1 - factor) * w / 2], [0.0, 1.0, 0.0]])
    with VideoWriter(out, fps=info.fps, size=info.size, audio=(sound.samples, sound.rate)) as vw:
        for frame in iter_frames(clip.video_path):
            vw.write(cv2.warpAffine(frame, M, (w, h), borderMode=cv2.BORDER_REPLICATE))
    seq = read_landmarks(clip.landmarks_path)
    pts = seq.points.copy()
    pts[..., 0] = factor * pts[..., 0] + (1 - factor) * w / 2
    write_landmarks_json(out.with_suffix(".landmarks.json"), dataclasses.replace(seq, points=pts))
    return out


def test_a_press_or_drag_anywhere_on_the_timeline_seeks(make_window, qtbot, model, trained_sample, sample_test_clip):
    from PySide6.QtCore import QPoint, QPointF
    from PySide6.QtTest import QTest

    win, pb = _playback(make_window, model, trained_sample, FakeBackend())
    clip = _load(qtbot, pb, sample_test_clip.video_path)
    tl = pb.timeline
    seeks = []
    tl.seek_requested.connect(seeks.append)
    plot = tl.plots["opening"]

    def widget_x(t):
        scene = plot.vb.mapViewToScene(QPointF(t, 0.0))
        return tl.mapFromScene(scene).x()

    y = tl.mapFromScene(plot.vb.sceneBoundingRect().center()).y()
    a, b = QPoint(widget_x(0.2 * clip.duration_s), y), QPoint(widget_x(0.7 * clip.duration_s), y)
    QTest.mousePress(tl.viewport(), Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, a)
    for i in range(1, 6):                      # away from the playhead (at 0): a drag from anywhere seeks
        p = QPoint(a.x() + (b.x() - a.x()) * i // 5, y)
        ev_move(tl.viewport(), p)
    QTest.mouseRelease(tl.viewport(), Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, b)
    assert seeks and abs(seeks[0] - 0.2 * clip.duration_s) < 0.1 and abs(seeks[-1] - 0.7 * clip.duration_s) < 0.1
    assert all(b >= a - 1e-9 for a, b in zip(seeks, seeks[1:])) and len(seeks) >= 5
    assert abs(pb._shown_frame - clip.frame_at(seeks[-1])) <= 1


def ev_move(widget, pos):
    from PySide6.QtCore import QEvent, QPointF
    from PySide6.QtGui import QMouseEvent

    ev = QMouseEvent(QEvent.Type.MouseMove, QPointF(pos), QPointF(widget.mapToGlobal(pos)), Qt.MouseButton.NoButton,
                     Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier)
    QApplication.sendEvent(widget, ev)


def test_the_drift_counter_starts_afresh_per_clip_and_ignores_stepped_frames(make_window, qtbot, model,
                                                                             trained_sample, sample_test_clip,
                                                                             tmp_path):
    backend = FakeBackend()
    win, pb = _playback(make_window, model, trained_sample, backend)
    _load(qtbot, pb, sample_test_clip.video_path)
    for _ in range(5):                          # stepping while paused: frames shown, but not played
        pb.step(1)
    assert len(pb.follower.log) == 0
    assert pb.play()
    pb._timer.stop()
    for _ in range(60):
        backend.clock.advance(0.01)
        pb.tick()
    pb.toggle_play()
    assert len(pb.follower.log) > 0 and "A/V drift" in pb.sync_label.text()
    _load(qtbot, pb, shutil.copy(sample_test_clip.audio_path, tmp_path / "next.wav"))   # another clip: its own
    # counter, from nothing
    assert len(pb.follower.log) == 0 and pb.sync_label.text() == ""


def test_a_model_opened_in_playback_says_it_is_not_the_projects(make_window, qtbot, model, trained_sample,
                                                                sample_speaker, sample_truth, tmp_path):
    from hierface_core.files.project import new_project, save_project

    path = tmp_path / "talk.hfproj"
    save_project(path, new_project(sample_speaker.video_path).with_landmarks(sample_truth))
    win = make_window()
    assert win.open_project(path)
    win.session.set_model(model)                   # the project's model: Training and Playback show the same
    pb = win.playback
    assert pb.plays_the_projects_model and "opened here" not in pb.model_label.text()
    other = shutil.copytree(trained_sample, tmp_path / "other.model")
    pb.open_model(other)
    qtbot.waitUntil(lambda: pb.model_folder == other, timeout=60000)
    assert not pb.plays_the_projects_model and win.session.model is model        # the other tabs keep theirs
    assert "other.model" in pb.model_label.text() and "opened here" in pb.model_label.text()
    assert "talk.hfproj" in pb.model_label.text()
