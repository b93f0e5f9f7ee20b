"""``./hf demo``'s app side: the demo project opens in Playback with its unheard sentence loaded; without a
display the headless demo runs alone and says so."""

from __future__ import annotations

import shutil

import pytest

from app.__main__ import display_available, open_demo
from hierface_core.files.landmarks import read_landmarks_json
from hierface_core.files.project import new_project, save_project
from hierface_core.sample.demo import DEMO_NAMES, DEMO_PROJECT, DEMO_SOUND


@pytest.mark.parametrize("env, platform, expected", [
    ({}, "linux", False),
    ({"DISPLAY": ":0"}, "linux", True),
    ({"WAYLAND_DISPLAY": "wayland-0"}, "linux", True),
    ({"QT_QPA_PLATFORM": "offscreen"}, "linux", True),
    ({}, "darwin", True),
    ({}, "win32", True),
])
def test_display_available(env, platform, expected):
    assert display_available(env, platform) is expected


def test_the_demo_project_opens_in_playback_with_its_sentence(make_window, qtbot, sample_speaker, sample_test_clip,
                                                             trained_sample, tmp_path):
    """The folder `hierface demo` writes (built here from the session's sample fixtures): the app opens its
    project, loads the model, switches to Playback and synthesizes the sentence, with its truth beside it."""
    out = tmp_path / "demo-output"
    (out / DEMO_SOUND.parent).mkdir(parents=True)
    for f in (sample_test_clip.video_path, sample_test_clip.landmarks_path):
        shutil.copy(f, out / DEMO_SOUND.parent / f.name)
    project = new_project(sample_speaker.video_path).with_landmarks(
        read_landmarks_json(sample_speaker.landmarks_path)).with_model(trained_sample)
    save_project(out / DEMO_PROJECT, project)
    assert DEMO_PROJECT in DEMO_NAMES and DEMO_SOUND.parts[0] in DEMO_NAMES
    win = make_window()
    open_demo(win, out)
    pb = win.playback
    qtbot.waitUntil(lambda: pb.clip is not None and pb._job is None, timeout=120000)
    assert win.tabs.currentWidget() is pb
    assert pb.source == out / DEMO_SOUND
    assert pb.truth is not None and pb.truth.r_open > 0.3
    assert pb.play_button.isEnabled()          # the fake devices: ready to press play
