"""``hierface demo``: the whole pipeline on the embedded synthetic sample speaker.

1. generate the sample speaker (eSpeak NG speech, a drawn face with exact landmarks);
2. train a model on it;
3. generate a sentence it never heard, with its exact mouth as ground truth;
4. synthesize a video from that sentence's audio alone and score its lip-sync (r_open).

A folder that already holds a whole demo is kept as it is (the app opens its project); ``rebuild`` builds it
afresh, in place only when nobody has changed what the demo wrote (the mark file records the SHA-256 of each
file a user can edit: the project, its landmarks, the model's manifest), and otherwise in a new folder beside
it, so that an edited and saved project is never replaced.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hierface_core.errors import OutputError
from hierface_core.evaluation import metrics
from hierface_core.files.audio import load_audio
from hierface_core.files.model_file import is_model_folder
from hierface_core.files.pts import read_landmarks
from hierface_core.files.store import atomic_write_text, file_sha256
from hierface_core.progress import ConsoleProgress, run
from hierface_core.sample.speaker import SYNTHETIC_NOTICE, TEST_SENTENCE, make_sample_clip, make_sample_speaker
from hierface_core.speech_appearance.config import DEFAULT_TRAINING, TrainConfig
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.speech_appearance.train import TrainingInput
from hierface_core.synthesis.animate import SynthOptions, render_video, synthesize_audio
from hierface_core.synthesis.parent_approximation import merged_shapes
from hierface_core.workflows.training import train

#: The mark a demo leaves in its folder: only such a folder (or an empty one) is written into again.
DEMO_MARK = ".hierface-demo"
#: What a demo writes into its folder.
DEMO_NAMES = frozenset({DEMO_MARK, "training", "model", "test", "demo.mp4", "demo.landmarks.json",
                        "sample.hfproj", "sample.landmarks.json"})
#: The demo's project file (the training video, its landmarks and the model), opened by ``./hf demo``'s app.
DEMO_PROJECT = "sample.hfproj"
#: The sentence the model never heard, with its exact mouth beside it (``clip.landmarks.json``).
DEMO_SOUND = Path("test") / "clip.mp4"
#: The files of a whole demo: when all exist, running the demo again opens them as they are.
DEMO_OUTPUTS = (DEMO_PROJECT, "sample.landmarks.json", "model/manifest.json", str(DEMO_SOUND), "demo.mp4")
#: The demo's files a user may change (the editor saves the project and its landmarks, the Training tab
#: retrains): the mark records their SHA-256 as the demo wrote them.
USER_EDITABLE = (DEMO_PROJECT, "sample.landmarks.json", "model/manifest.json")
#: The mark's format name and version (a JSON object; an earlier demo's mark was a line of text).
MARK_FORMAT, MARK_VERSION = "hierface-demo", 1


@dataclass(frozen=True)
class DemoRun:
    """What :func:`run_demo` did: its exit ``code``, the ``folder`` that holds the demo, and whether it
    ``built`` it now (False: an existing demo was kept as it is)."""

    code: int
    folder: Path
    built: bool


def write_demo_mark(out_dir: Path, *, complete: bool) -> None:
    """The mark file: the folder is a demo's; when ``complete``, the SHA-256 of each user-editable file."""
    files = {name: file_sha256(out_dir / name) for name in USER_EDITABLE
             if complete and (out_dir / name).is_file()}
    atomic_write_text(out_dir / DEMO_MARK, json.dumps(
        {"format": MARK_FORMAT, "version": MARK_VERSION,
         "note": "written by hierface demo: the demo may replace this folder's files while they are as it wrote them",
         "files": files}, indent=1) + "\n")


def _marked_files(out_dir: Path) -> dict[str, str] | None:
    """The SHA-256 the mark records for each file ({} for a build that had not written them yet), or None
    for a mark of another form (an earlier demo's line of text) or none."""
    try:
        doc = json.loads((out_dir / DEMO_MARK).read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if not isinstance(doc, dict) or doc.get("format") != MARK_FORMAT or not isinstance(doc.get("files"), dict):
        return None
    return {k: v for k, v in doc["files"].items() if isinstance(k, str) and isinstance(v, str)}


def demo_is_complete(out_dir: Path) -> bool:
    """Whether ``out_dir`` holds every file of a whole demo."""
    return all((Path(out_dir) / name).is_file() for name in DEMO_OUTPUTS)


def demo_changes(out_dir: Path) -> list[str]:
    """What in a demo folder is not as the demo wrote it: user-editable files whose content changed (every one
    that exists, when the mark records no checksums) and names the demo does not write."""
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        return []
    recorded = _marked_files(out_dir)
    changed = []
    for name in USER_EDITABLE:
        path = out_dir / name
        if recorded is None:
            if path.exists():
                changed.append(name)
        elif path.exists() != (name in recorded) or (path.is_file() and file_sha256(path) != recorded[name]):
            changed.append(name)
    changed += sorted(p.name for p in out_dir.iterdir() if p.name not in DEMO_NAMES)
    return changed


def free_folder_beside(out_dir: Path) -> Path:
    """``out_dir`` with the first of ``-2``, ``-3``, ... that names nothing yet."""
    n = 2
    while (candidate := out_dir.with_name(f"{out_dir.name}-{n}")).exists():
        n += 1
    return candidate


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


def run_demo(out_dir: Path, *, rebuild: bool = False, config: TrainConfig = DEFAULT_TRAINING,
             stream=None) -> DemoRun:
    """Build the demo in ``out_dir`` (see the module's text); a whole demo already there is kept unless
    ``rebuild``, and a rebuild over files a user changed goes to a new folder beside it."""
    out_dir = Path(out_dir)
    stream = sys.stdout if stream is None else stream
    check_demo_folder(out_dir)
    say = lambda text: print(text, file=stream, flush=True)  # noqa: E731
    if demo_is_complete(out_dir) and not rebuild:
        say(f"hierface demo: the sample project is already built in {out_dir}; kept as it is, with any change "
            f"you saved (--rebuild builds it afresh, never over your changes)")
        return DemoRun(0, out_dir, built=False)
    changes = demo_changes(out_dir)
    if changes:
        target = free_folder_beside(out_dir)
        say(f"hierface demo: {out_dir} holds changes of yours ({', '.join(changes)}), so it is kept as it is; "
            f"the new sample project goes to {target}")
        out_dir = target
    return DemoRun(_build_demo(out_dir, config, stream), out_dir, built=True)


def _build_demo(out_dir: Path, config: TrainConfig, stream) -> int:
    from threadpoolctl import threadpool_limits

    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the demo folder {out_dir}: {exc.strerror or exc}") from None
    write_demo_mark(out_dir, complete=False)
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
        write_demo_mark(out_dir, complete=True)          # from here on, a change of the user's is told apart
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
        # the score of what was rendered: the landmarks of the video's own frames
        shown = read_landmarks(out_dir / "demo.landmarks.json").points
        n = min(len(shown), len(truth))
        r = metrics.r_open(shown[:n], truth[:n])
        # the same model's clusters (eqs 8-11) on the same way to the frames, for comparison when it was trained
        # with another method
        paper = None
        if model.method != "paper":
            clusters = merged_shapes(model, synthesize_audio(model, audio, SynthOptions(method="paper")).params)
            paper = metrics.r_open(clusters[:n], truth[:n])
    say(f"\nwrote {video} ({len(shown)} frames) in {time.perf_counter() - t0:.0f} s")
    say(f"lip-sync against the sentence's exact mouth: r_open {r:.2f} ({model.method} method)"
        + ("" if paper is None else f", {paper:.2f} from the same model's clusters (synth --method paper)"))
    say(f"  {SYNTHETIC_NOTICE}")
    return 0 if np.isfinite(r) else 1
