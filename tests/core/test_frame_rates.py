"""Any frame rate: a 24 and a 30 frames/s training video (the sample speaker filmed at that rate) trains, and its
model synthesizes, plays and goes live at that rate; ``synth --fps`` gives another rate."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hierface_core import cli
from hierface_core.files.audio import load_audio
from hierface_core.files.video import probe_video
from hierface_core.progress import run
from hierface_core.sample.speaker import TEST_SENTENCE, TRAINING_SENTENCES, make_sample_clip, make_sample_speaker
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.synthesis.clip import synthesize_clip
from hierface_core.synthesis.live import LiveAnimator


@pytest.fixture(scope="module", params=[24.0, 30.0], ids=["24 fps", "30 fps"])
def filmed_at(request, tmp_path_factory):
    """(fps, model folder, a sentence it never heard) of the sample speaker filmed at ``fps``."""
    fps = request.param
    d = tmp_path_factory.mktemp(f"fps{int(fps)}")
    speaker = make_sample_speaker(d / "speaker", sentences=TRAINING_SENTENCES[:5], size=(128, 128), fps=fps)
    clip = make_sample_clip(TEST_SENTENCE, d / "clip", size=(128, 128), fps=fps)
    assert probe_video(speaker.video_path).fps == pytest.approx(fps, abs=0.01)
    assert cli.main(["train", str(speaker.video_path), "--landmarks", str(speaker.landmarks_path), "-o",
                     str(d / "model"), "--paper", "--background-frames", "0"]) == 0
    return fps, d / "model", clip


def test_a_model_trains_at_its_videos_own_rate(filmed_at, capsys):
    fps, model_dir, _ = filmed_at
    model = HierfaceModel.load(model_dir)
    assert model.fps == model.mfcc.fps == fps
    capsys.readouterr()
    assert cli.main(["info", str(model_dir)]) == 0
    assert f"at {fps:g} frames/s" in capsys.readouterr().out


def test_lip_sync_holds_at_that_rate(filmed_at, tmp_path):
    fps, model_dir, clip = filmed_at
    assert cli.main(["evaluate", str(model_dir), str(clip.video_path), "--landmarks", str(clip.landmarks_path),
                     "--no-render", "-o", str(tmp_path / "r")]) == 0
    methods = json.loads((tmp_path / "r" / "report.json").read_text())["methods"]
    # at 25 fps the same sentences and settings give 0.76; 24 and 30 fps gave 0.68 (ridge 0.73-0.76)
    assert methods["hierface"]["r_open"] > 0.55


@pytest.mark.parametrize("out_fps", [None, 25.0])
def test_synth_writes_the_models_rate_or_the_one_asked(filmed_at, tmp_path, out_fps):
    fps, model_dir, clip = filmed_at
    out = tmp_path / "o.mp4"
    extra = [] if out_fps is None else ["--fps", str(out_fps)]
    assert cli.main(["synth", str(model_dir), str(clip.audio_path), "-o", str(out), *extra]) == 0
    info, audio = probe_video(out), load_audio(clip.audio_path)
    want = out_fps or fps
    assert info.fps == pytest.approx(want, abs=0.01)
    assert info.n_frames == int(np.floor(audio.samples.shape[0] / audio.rate * want + 1e-9))


def test_playback_and_live_run_at_the_models_rate(filmed_at):
    fps, model_dir, clip = filmed_at
    model = HierfaceModel.load(model_dir)
    audio = load_audio(clip.audio_path)
    played = run(synthesize_clip(model, audio, render=False))
    assert played.fps == fps and played.frame_at(1.0) == int(fps)
    live = LiveAnimator(model, audio.rate)
    frames = live.push(audio.samples[: audio.rate]) + live.flush()        # one second of the microphone
    assert live.fps == fps and len(frames) == int(fps)
