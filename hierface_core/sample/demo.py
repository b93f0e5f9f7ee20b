"""``hierface demo``: the whole pipeline on the embedded synthetic sample speaker.

1. generate the sample speaker (eSpeak NG speech, a drawn face with exact landmarks);
2. train a model on it;
3. generate a sentence it never heard, with its exact mouth as ground truth;
4. synthesize a video from that sentence's audio alone and score its lip-sync (r_open).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from hierface_core.evaluation import metrics
from hierface_core.synthesis.animate import render_video
from hierface_core.files.audio import load_audio
from hierface_core.errors import OutputError
from hierface_core.files.landmarks import read_landmarks
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.progress import ConsoleProgress, run
from hierface_core.sample import SYNTHETIC_NOTICE
from hierface_core.files.store import atomic_write_text, is_model_folder
from hierface_core.sample.speaker import TEST_SENTENCE, make_sample_clip, make_sample_speaker
from hierface_core.synthesis.parent_approximation import merged_shapes
from hierface_core.synthesis.predict import speech_features, synthesize
from hierface_core.speech_appearance.train import DEFAULT_TRAINING, TrainConfig, TrainingInput, train


#: The mark a demo leaves in its folder: only such a folder (or an empty one) is written into again.
DEMO_MARK = ".hierface-demo"
#: What a demo writes into its folder.
DEMO_NAMES = frozenset({DEMO_MARK, "training", "model", "test", "demo.mp4", "demo.landmarks.json",
                        "sample.hfproj", "sample.landmarks.json"})
#: The demo's project file (the training video, its landmarks and the model), opened by ``./hf demo``'s app.
DEMO_PROJECT = "sample.hfproj"
#: The sentence the model never heard, with its exact mouth beside it (``clip.landmarks.json``).
DEMO_SOUND = Path("test") / "clip.mp4"


def check_demo_folder(out_dir: Path) -> None:
    """Refuse a demo folder that holds anything but an earlier demo's files.

    Raises
    ------
    OutputError
    """
    if not out_dir.exists():
        return
    if not out_dir.is_dir():
        raise OutputError(f"{out_dir} exists and is not a folder; give the demo another folder (-o DIR)")
    names = {p.name for p in out_dir.iterdir()}
    if (out_dir / DEMO_MARK).is_file() or not names:
        return
    # A demo folder written before the mark existed: only the demo's own names, its model a hierface model.
    if names <= DEMO_NAMES and (not (out_dir / "model").exists() or is_model_folder(out_dir / "model")):
        return
    raise OutputError(f"{out_dir} holds files that are not an earlier demo's; the demo writes only into a new, "
                      "empty or earlier demo folder. Give it another folder (-o DIR)")


def write_demo_project(out_dir: Path, speaker, model_path: Path) -> Path:
    """The project the app opens: the sample speaker's video, its exact landmarks (confirmed) and the model."""
    from hierface_core.files.landmarks import read_landmarks_json
    from hierface_core.files.project import new_project, save_project

    project = new_project(speaker.video_path)
    seq = read_landmarks_json(speaker.landmarks_path)
    project = project.with_landmarks(seq).with_model(model_path)
    path = Path(out_dir) / DEMO_PROJECT
    save_project(path, project)
    return path


def run_demo(out_dir: Path, *, config: TrainConfig = DEFAULT_TRAINING, stream=sys.stdout) -> int:
    from threadpoolctl import threadpool_limits

    out_dir = Path(out_dir)
    check_demo_folder(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the demo folder {out_dir}: {exc.strerror or exc}") from None
    atomic_write_text(out_dir / DEMO_MARK, "written by hierface demo: this folder may be replaced by the next demo\n")
    say = lambda text: print(text, file=stream, flush=True)  # noqa: E731
    say(f"hierface demo\n  {SYNTHETIC_NOTICE}")
    t0 = time.perf_counter()
    with threadpool_limits(1):
        say("1/4 generating the synthetic training speaker ...")
        speaker = make_sample_speaker(out_dir / "training")
        say(f"    {speaker.n_frames} frames: {speaker.video_path}")
        say("2/4 training the hierarchical model (face root + mouth node) ...")
        progress = ConsoleProgress(sys.stderr)
        model = run(train(TrainingInput(speaker.video_path, speaker.landmarks_path), config), progress)
        progress.close()
        model_path = out_dir / "model"
        model.save(model_path)
        write_demo_project(out_dir, speaker, model_path)
        say(f"    {model_path} ({HierfaceModel.size_on_disk(model_path) / 1e6:.1f} MB): "
            + ", ".join(f"{n} k={v['k']}" for n, v in model.info["nodes"].items()))
        say(f"3/4 a sentence the model never heard: \"{TEST_SENTENCE}\"")
        clip = make_sample_clip(TEST_SENTENCE, out_dir / "test")
        say("4/4 synthesizing the video from that sentence's audio alone ...")
        audio = load_audio(clip.audio_path)
        video = out_dir / "demo.mp4"
        progress = ConsoleProgress(sys.stderr)
        run(render_video(model, audio, video, landmarks_out=out_dir / "demo.landmarks.json",
                         source_name=Path(clip.audio_path).name), progress)
        progress.close()
        truth = read_landmarks(clip.landmarks_path).points
        feats = speech_features(model, audio, n_frames=len(truth))
        Q = merged_shapes(model, synthesize(model, feats).params)
        r = metrics.r_open(Q, truth)
        # the same model's clusters (eqs 8-11), for comparison when it was trained with another method
        paper = (metrics.r_open(merged_shapes(model, synthesize(model, feats, method="paper").params), truth)
                 if model.method != "paper" else None)
    say(f"\nwrote {video} ({len(truth)} frames) in {time.perf_counter() - t0:.0f} s")
    say(f"lip-sync against the sentence's exact mouth: r_open {r:.2f} ({model.method} method)"
        + ("" if paper is None else f", {paper:.2f} from the same model's clusters (synth --method paper)"))
    say(f"  {SYNTHETIC_NOTICE}")
    return 0 if np.isfinite(r) else 1
