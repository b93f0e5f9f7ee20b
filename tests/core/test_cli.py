"""The command line end to end on the synthetic sample speaker, and every bad input it must explain."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys

import numpy as np
import pytest

from hierface_core import cli
from hierface_core.evaluation import metrics
from hierface_core.files.audio import Audio, write_wav
from hierface_core.files.ffmpeg import ffmpeg_exe
from hierface_core.files.pts import read_landmarks
from hierface_core.files.store import TMP_PREFIX
from hierface_core.files.video import iter_frames, probe_video
from hierface_core.speech_appearance.model import HierfaceModel


def _run(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, out, err


def _names(folder, stem):
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(stem) or p.name.startswith(TMP_PREFIX))


# -- the happy path -------------------------------------------------------------------------------

def test_synth_writes_video_landmarks_and_params(trained_sample, sample_test_clip, tmp_path, capsys):
    out = tmp_path / "out.mp4"
    code, stdout, _ = _run(capsys, "synth", trained_sample, sample_test_clip.audio_path, "-o", out,
                           "--landmarks-out", tmp_path / "out.json", "--params-out", tmp_path / "out.csv")
    assert code == 0, stdout
    info = probe_video(out)
    truth = read_landmarks(sample_test_clip.landmarks_path)
    assert info.n_frames == truth.n_frames  # one frame per 40 ms of audio
    assert info.has_audio and info.size == (256, 256)
    seq = read_landmarks(tmp_path / "out.json")
    assert seq.n_frames == truth.n_frames and set(seq.states) == {"automatic"}
    rows = list(csv.DictReader(open(tmp_path / "out.csv")))
    assert len(rows) == truth.n_frames and "mouth_cluster" in rows[0] and "face_c0" in rows[0]
    # The mouth moves with the speech: the written landmarks follow the exact mouth of the sentence.
    assert metrics.r_open(seq.points, truth.points) > 0.5


def test_synth_size_frames_and_video_input(trained_sample, sample_test_clip, tmp_path, capsys):
    out = tmp_path / "small.mp4"
    code, _, _ = _run(capsys, "synth", trained_sample, sample_test_clip.video_path, "-o", out,
                      "--size", 128, "--frames", "10:40")
    assert code == 0
    info = probe_video(out)
    assert info.size == (128, 128) and info.n_frames == 30


def test_info_reports_what_the_model_was_built_from(trained_sample, capsys):
    code, out, _ = _run(capsys, "info", trained_sample)
    assert code == 0
    for needle in ("sha256", "k selection", "node face", "node mouth", "size on disk", "numpy", "frames"):
        assert needle in out
    code, out, _ = _run(capsys, "info", trained_sample, "--json")
    doc = json.loads(out)
    assert doc["nodes"]["mouth"]["k_selection"] and doc["size_bytes"] > 0


def test_same_seed_same_model(small_speaker, tmp_path, capsys):
    for name in ("a", "b"):
        code, _, _ = _run(capsys, "train", small_speaker.video_path, "--landmarks", small_speaker.landmarks_path,
                          "-o", tmp_path / name, "--frames", "0:200", "--seed", 7, "--background-frames", 0)
        assert code == 0
    with np.load(tmp_path / "a" / "arrays.npz") as a, np.load(tmp_path / "b" / "arrays.npz") as b:
        assert a.files == b.files
        for k in a.files:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_silence_gives_still_closed_mouth_and_a_warning(trained_sample, sample_speaker, tmp_path, capsys):
    wav = tmp_path / "silence.wav"
    write_wav(wav, Audio(np.zeros(16000 * 2, np.float32), 16000))
    out = tmp_path / "still.mp4"
    code, _, err = _run(capsys, "synth", trained_sample, wav, "-o", out, "--landmarks-out", tmp_path / "s.json")
    assert code == 0 and "silent" in err
    pts = read_landmarks(tmp_path / "s.json").points
    assert len(pts) == 50
    assert np.ptp(metrics.opening(pts)) < 1e-6  # still
    train_open = metrics.opening(read_landmarks(sample_speaker.landmarks_path).points)
    assert metrics.opening(pts)[0] <= np.percentile(train_open, 5) + 0.5  # closed


# -- bad input: a clear message, a non-zero exit, nothing left behind -------------------------------

def test_missing_files(trained_sample, sample_speaker, tmp_path, capsys):
    code, _, err = _run(capsys, "train", tmp_path / "nope.mp4", "--landmarks", sample_speaker.landmarks_path,
                        "-o", tmp_path / "m")
    assert code == 2 and "not found" in err
    code, _, err = _run(capsys, "train", sample_speaker.video_path, "--landmarks", tmp_path / "nope.json",
                        "-o", tmp_path / "m")
    assert code == 2 and "not found" in err
    code, _, err = _run(capsys, "synth", tmp_path / "nomodel", sample_speaker.audio_path, "-o", tmp_path / "o.mp4")
    assert code == 2 and "model not found" in err
    code, _, err = _run(capsys, "synth", trained_sample, tmp_path / "nothing.wav", "-o", tmp_path / "o.mp4")
    assert code == 2 and "not found" in err
    assert _names(tmp_path, "m") == [] and _names(tmp_path, "o.mp4") == []


def test_video_without_audio_track(sample_speaker, tmp_path, capsys):
    silent = tmp_path / "noaudio.mp4"
    subprocess.run([ffmpeg_exe(), "-loglevel", "error", "-i", str(sample_speaker.video_path), "-an", "-c:v", "copy",
                    str(silent)], check=True)
    code, _, err = _run(capsys, "train", silent, "--landmarks", sample_speaker.landmarks_path, "-o", tmp_path / "m")
    assert code == 2 and "no audio track" in err
    assert not (tmp_path / "m").exists()


def test_synth_from_a_video_without_audio_track(trained_sample, sample_speaker, tmp_path, capsys):
    silent = tmp_path / "noaudio.mp4"
    subprocess.run([ffmpeg_exe(), "-loglevel", "error", "-i", str(sample_speaker.video_path), "-an", "-c:v", "copy",
                    str(silent)], check=True)
    code, _, err = _run(capsys, "synth", trained_sample, silent, "-o", tmp_path / "o.mp4")
    assert code == 2 and "no audio track" in err
    assert _names(tmp_path, "o.mp4") == []


def _edited_landmarks(src, dst, edit):
    doc = json.loads(open(src).read())
    edit(doc)
    dst.write_text(json.dumps(doc))
    return dst


@pytest.mark.parametrize("case, needle", [
    ("frame_count", "frames but the video has"),
    ("point_count", "points; the template has 82"),
    ("nan", "NaN"),
    ("outside", "outside the"),
])
def test_bad_landmarks(sample_speaker, tmp_path, capsys, case, needle):
    def edit(doc):
        if case == "frame_count":
            doc["frames"] = doc["frames"][:-5]
            doc["n_frames"] -= 5
        elif case == "point_count":
            doc["frames"][3]["points"] = doc["frames"][3]["points"][:68]
        elif case == "nan":
            doc["frames"][3]["points"][10] = [float("nan"), 1.0]
        else:
            doc["frames"][3]["points"][10] = [5000.0, 1.0]
    lm = _edited_landmarks(sample_speaker.landmarks_path, tmp_path / "bad.json", edit)
    code, _, err = _run(capsys, "train", sample_speaker.video_path, "--landmarks", lm, "-o", tmp_path / "m")
    assert code == 2 and needle in err, err
    assert not (tmp_path / "m").exists()


def test_null_frames_are_skipped_and_counted(small_speaker, tmp_path, capsys):
    def edit(doc):
        for f in doc["frames"][100:110]:
            f["points"] = None
    lm = _edited_landmarks(small_speaker.landmarks_path, tmp_path / "holes.json", edit)
    code, _, _ = _run(capsys, "train", small_speaker.video_path, "--landmarks", lm, "-o", tmp_path / "m",
                      "--frames", "0:200", "--background-frames", 0)
    assert code == 0
    info = HierfaceModel.load(tmp_path / "m").info
    assert info["frames"] == {"used": 190, "skipped_without_landmarks": 10, "first": 0, "last": 199}


def test_audio_shorter_than_one_frame(trained_sample, tmp_path, capsys):
    wav = tmp_path / "short.wav"
    write_wav(wav, Audio((0.1 * np.random.default_rng(0).normal(size=300)).astype(np.float32), 16000))
    code, _, err = _run(capsys, "synth", trained_sample, wav, "-o", tmp_path / "o.mp4")
    assert code == 2 and "at least one 40 ms frame" in err
    assert _names(tmp_path, "o.mp4") == []


@pytest.mark.parametrize("damage", ["truncated", "manifest"])
def test_corrupt_model(trained_sample, sample_test_clip, tmp_path, capsys, damage):
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(trained_sample, bad)
    if damage == "truncated":
        data = (bad / "arrays.npz").read_bytes()
        (bad / "arrays.npz").write_bytes(data[: len(data) // 3])
    else:
        (bad / "manifest.json").write_text("{")
    out = tmp_path / "o.mp4"
    out.write_bytes(b"previous output")
    code, _, err = _run(capsys, "synth", bad, sample_test_clip.audio_path, "-o", out)
    assert code == 2 and ("corrupt" in err or "truncated" in err)
    assert out.read_bytes() == b"previous output"
    assert _names(tmp_path, "o.mp4") == ["o.mp4"]


def test_interrupt_leaves_no_partial_output(trained_sample, sample_test_clip, tmp_path, capsys, monkeypatch):
    from hierface_core.synthesis import render

    out = tmp_path / "o.mp4"
    code, _, _ = _run(capsys, "synth", trained_sample, sample_test_clip.audio_path, "-o", out, "--frames", "0:10")
    assert code == 0
    previous = out.read_bytes()
    calls = {"n": 0}
    original = render.FrameRenderer.render

    def interrupted(self, params):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return original(self, params)

    monkeypatch.setattr(render.FrameRenderer, "render", interrupted)
    code, _, err = _run(capsys, "synth", trained_sample, sample_test_clip.audio_path, "-o", out,
                        "--landmarks-out", tmp_path / "o.json")
    assert code == 130 and "nothing was written" in err
    assert out.read_bytes() == previous
    assert _names(tmp_path, "o") == ["o.mp4"]


def test_a_stop_while_an_output_is_put_in_place_waits_for_it_and_says_what_was_written(
        trained_sample, sample_test_clip, tmp_path, capsys, monkeypatch):
    """A SIGTERM between the rename of an output and the fsync of its folder stopped the command
    with "nothing was written" (and, in a folder swap, could leave the old folder aside). The step
    that puts an output in place now finishes first; the message names what is already there."""
    from hierface_core.files import outputs, store

    real_fsync = store.fsync_path
    sent = []

    def fsync(path, *, directory=False):
        if directory and store.in_atomic_step() and not sent:
            sent.append(path)
            signal.raise_signal(signal.SIGTERM)   # lands inside the step: the handler defers it
        real_fsync(path, directory=directory)

    monkeypatch.setattr(store, "fsync_path", fsync)
    video, marks = tmp_path / "o.mp4", tmp_path / "o.json"
    code, _, err = _run(capsys, "synth", trained_sample, sample_test_clip.audio_path, "-o", video,
                        "--landmarks-out", marks, "--frames", "0:10")
    assert sent and code == 128 + signal.SIGTERM, err
    written = [p for p in (video, marks) if p.exists()]
    assert len(written) == 1 and f"written before the stop: {written[0]}; nothing else was written" in err
    assert outputs.existing_output(written[0])[0] in ("video", "landmarks")   # whole, and hierface's
    assert _names(tmp_path, "o") == [written[0].name]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(store.TMP_PREFIX)]


def test_a_stop_that_lands_before_a_temporary_is_in_its_writers_hands_leaves_nothing(
        trained_sample, sample_test_clip, tmp_path, capsys, monkeypatch):
    """Found by bench/signal_sweep.py: 1 synth in 51 left a .hierface-tmp-*.mp4 when the signal landed between the
    temporary's creation and the block that removes it. Every temporary is noted as it is made, and a stop removes
    those that remain."""
    from hierface_core.files import store

    real_new = store.new_temp_file

    def new_then_stopped(folder, suffix=""):
        real_new(folder, suffix)
        raise KeyboardInterrupt          # as a Ctrl-C right after the temporary appears

    monkeypatch.setattr(store, "new_temp_file", new_then_stopped)
    code, _, err = _run(capsys, "synth", trained_sample, sample_test_clip.audio_path, "-o", tmp_path / "o.mp4",
                        "--frames", "0:3")
    assert code == 130 and "nothing was written" in err
    assert list(tmp_path.iterdir()) == []


def test_a_signal_hierface_was_started_ignoring_stays_ignored(trained_sample, capsys, monkeypatch):
    """Under nohup SIGHUP is ignored, in a shell's background job SIGINT: the command's handlers took both over,
    so a hang-up stopped a nohup'ed training. An ignored signal stays ignored; the others stop it."""
    from hierface_core.speech_appearance import summary

    seen = {}
    real = summary.summary_lines

    def lines(*a, **k):
        seen.update({s: signal.getsignal(s) for s in (signal.SIGHUP, signal.SIGINT, signal.SIGTERM)})
        return real(*a, **k)

    monkeypatch.setattr(summary, "summary_lines", lines)
    # SIGHUP ignored, SIGINT and SIGTERM at their defaults (a test run in the background ignores SIGINT too)
    old = {sig: signal.signal(sig, how) for sig, how in ((signal.SIGHUP, signal.SIG_IGN),
                                                        (signal.SIGINT, signal.default_int_handler),
                                                        (signal.SIGTERM, signal.SIG_DFL))}
    try:
        code, _, _ = _run(capsys, "info", trained_sample)
    finally:
        for sig, how in old.items():
            signal.signal(sig, how)
    assert code == 0 and seen[signal.SIGHUP] is signal.SIG_IGN
    assert callable(seen[signal.SIGINT]) and callable(seen[signal.SIGTERM])


def test_info_of_a_manifest_whose_speech_settings_are_no_object(trained_sample, tmp_path, capsys):
    """Found by the model fuzz test at 907 examples: "mfcc": true made hierface info exit 70 (AttributeError)."""
    import json
    import shutil

    model = shutil.copytree(trained_sample, tmp_path / "m")
    doc = json.loads((model / "manifest.json").read_text())
    doc["mfcc"] = True
    doc["info"]["config"]["detail"] = "yes"
    (model / "manifest.json").write_text(json.dumps(doc))
    code, out, _ = _run(capsys, "info", model)
    assert code == 0 and "? MFCCs" in out


def test_a_workers_step_does_not_hold_back_the_main_threads_stop():
    """Found by bench/signal_sweep.py: a SIGTERM that arrived while a worker thread was making a temporary was
    deferred to the worker, which raised it on itself; the main thread, waiting on that worker, never woke and
    evaluate hung. Only the main thread's own steps (it alone is interrupted) hold its signal back."""
    import threading
    import time

    from hierface_core.files import store

    inside, release = threading.Event(), threading.Event()

    def worker():
        with store.atomic_step():
            inside.set()
            release.wait(10)

    t = threading.Thread(target=worker)
    t.start()
    assert inside.wait(5)
    stops = cli._StopSignals()
    old = signal.signal(signal.SIGTERM, signal.SIG_DFL)     # (not ignored, whatever the test run inherited)
    try:
        with stops.installed(keep=False), pytest.raises(cli.Interrupted):
            signal.raise_signal(signal.SIGTERM)
            time.sleep(2)                                     # the handler raises here, in the main thread
    finally:
        signal.signal(signal.SIGTERM, old)
        release.set()
        t.join()


def test_a_stop_after_the_work_is_done_stops_nothing(trained_sample, capsys, monkeypatch):
    """A SIGTERM just after a command's last output was complete killed hierface (exit -15) or
    said "nothing was written". The work is done then: the exit is the work's, and a line says so."""
    real_flush = sys.stdout.flush

    def flush():
        monkeypatch.setattr(sys.stdout, "flush", real_flush)
        signal.raise_signal(signal.SIGTERM)
        real_flush()

    monkeypatch.setattr(sys.stdout, "flush", flush)
    code, out, err = _run(capsys, "info", trained_sample)
    assert code == 0 and "frames" in out
    assert "SIGTERM arrived after the work was done; its outputs are complete" in err


def test_a_video_at_another_rate_needs_landmarks_made_on_its_frames(small_speaker, tmp_path, capsys):
    """A 30 fps copy of the 25 fps clip is not refused for its rate (hierface trains at the video's own rate), but
    the 25 fps landmarks are not its frames'."""
    v30 = tmp_path / "v30.mp4"
    subprocess.run([ffmpeg_exe(), "-loglevel", "error", "-i", str(small_speaker.video_path), "-r", "30",
                    str(v30)], check=True)
    code, _, err = _run(capsys, "train", v30, "--landmarks", small_speaker.landmarks_path, "-o", tmp_path / "m")
    assert code == 2 and "they do not belong together" in err and "frames/s" not in err


def test_output_frames_show_the_face(trained_sample, sample_test_clip, tmp_path, capsys):
    out = tmp_path / "o.mp4"
    _run(capsys, "synth", trained_sample, sample_test_clip.audio_path, "-o", out)
    frames = np.stack(list(iter_frames(out)))
    truth = np.stack(list(iter_frames(sample_test_clip.video_path)))
    # Same speaker, same place: the synthesized video is close to the real rendering of the sentence.
    assert np.abs(frames.astype(float) - truth.astype(float)).mean() < 20


def test_train_a_project_file(small_speaker, tmp_path, capsys):
    from hierface_core.files.project import new_project, save_project

    project = new_project(small_speaker.video_path).with_landmarks(read_landmarks(small_speaker.landmarks_path))
    save_project(tmp_path / "talk.hfproj", project)
    code, out, err = _run(capsys, "train", tmp_path / "talk.hfproj", "-o", tmp_path / "m", "--frames", "0:200",
                          "--background-frames", 0)
    assert code == 0, err
    info = HierfaceModel.load(tmp_path / "m").info
    assert info["frames"]["used"] == 200
    code, _, err = _run(capsys, "train", tmp_path / "talk.hfproj", "--landmarks", small_speaker.landmarks_path,
                        "-o", tmp_path / "m2")
    assert code == 2 and "drop --landmarks" in err


# -- --hierarchy ------------------------------------------------------------------------------------

def _flat(text: str) -> str:
    return " ".join(text.split())


def test_the_hierarchy_option_takes_a_preset_or_a_file(tmp_path, capsys):
    from hierface_core.errors import ConfigError
    from hierface_core.files.hierarchy import DEFAULT_HIERARCHY, HIERARCHIES, Hierarchy, NodeSpec

    def config(*extra):
        return cli._train_config(cli.build_parser().parse_args(["train", "v.mp4", "--landmarks", "l.json", "-o", "m",
                                                                *extra]))

    assert config().hierarchy == DEFAULT_HIERARCHY
    for name, h in HIERARCHIES.items():
        assert config("--hierarchy", name).hierarchy == h
    custom = Hierarchy((DEFAULT_HIERARCHY.root, NodeSpec("lips", ("lip_outer",), "face", margin=0.5)))
    (tmp_path / "tree.json").write_text(json.dumps(custom.to_dict()))
    assert config("--hierarchy", str(tmp_path / "tree.json")).hierarchy == custom
    # A bad one is a usage error naming the option and the presets, before any work.
    for bad, says in (("nope", "unknown hierarchy 'nope'"), (str(tmp_path / "none.json"), "not found")):
        with pytest.raises(SystemExit) as stop:
            cli.main(["train", "v.mp4", "--landmarks", "l.json", "-o", str(tmp_path / "m"), "--hierarchy", bad])
        err = capsys.readouterr().err
        assert stop.value.code == 2 and "argument --hierarchy" in err and says in err
        assert "paper, jaw, full" in err and "Traceback" not in err
    assert not (tmp_path / "m").exists()
    # The help lists the presets and the default.
    with pytest.raises(SystemExit):
        cli.main(["train", "--help"])
    help_text = _flat(capsys.readouterr().out)
    for needle in ("--hierarchy NAME_OR_FILE", "paper = face > mouth", "jaw = face > jaw > mouth",
                   "full = face > jaw > mouth, face > eyes, face > brows", "replaces the project's own",
                   "default: paper"):
        assert needle in help_text, needle
    # evaluate --cv: in an option set, and refused as a usage error there too; without --cv a training option.
    args = cli.build_parser().parse_args(["evaluate", "--cv", "5", "v.mp4", "-o", "r", "--hierarchy", "jaw"])
    sets = cli._compare_sets(args, ["full: --hierarchy full", "same: --smoothing 3"])
    assert {k: c.hierarchy for k, c in sets.items()} == {"default": HIERARCHIES["jaw"], "full": HIERARCHIES["full"],
                                                         "same": HIERARCHIES["jaw"]}
    with pytest.raises(ConfigError, match="--compare bad: argument --hierarchy: unknown hierarchy 'eyes'"):
        cli._compare_sets(args, ["bad: --hierarchy eyes"])
    code, _, err = _run(capsys, "evaluate", "model", "clip.mp4", "-o", tmp_path / "r", "--hierarchy", "full")
    assert code == 2 and "--hierarchy is a training option" in err


def test_the_hierarchy_option_replaces_a_projects_own(small_speaker, tmp_path, capsys):
    from hierface_core.files.hierarchy import DEFAULT_HIERARCHY, HIERARCHIES, Hierarchy, NodeSpec
    from hierface_core.files.project import new_project, save_project
    from hierface_core.speech_appearance.summary import hierarchy_lines

    own = Hierarchy((DEFAULT_HIERARCHY.root, NodeSpec("mouth", ("lip_outer", "lip_inner"), "face", margin=0.3)))
    project = new_project(small_speaker.video_path, hierarchy=own).with_landmarks(
        read_landmarks(small_speaker.landmarks_path))
    path = tmp_path / "talk.hfproj"
    save_project(path, project)
    parser = cli.build_parser()
    plain = parser.parse_args(["train", str(path), "-o", "m"])
    assert cli._train_config(cli._project_hierarchy(plain, path)).hierarchy == own       # the project's
    given = parser.parse_args(["train", str(path), "-o", "m", "--hierarchy", "full"])
    assert cli._train_config(cli._project_hierarchy(given, path)).hierarchy == HIERARCHIES["full"]
    cv = parser.parse_args(["evaluate", "--cv", "3", str(path), "-o", "r"])
    sets = cli._compare_sets(cli._project_hierarchy(cv, path), ["jaw: --hierarchy jaw", "soft: --choice soft"])
    assert {k: c.hierarchy for k, c in sets.items()} == {"default": own, "jaw": HIERARCHIES["jaw"], "soft": own}
    # Trained for real: --hierarchy jaw over the project's own tree, and `info` names the preset.
    code, out, err = _run(capsys, "train", path, "-o", tmp_path / "m", "--frames", "0:200", "--hierarchy", "jaw",
                          "--k-max", 10, "--starts", 1, "--background-frames", 0)
    assert code == 0, err
    assert "  jaw: " in out and "  mouth: " in out
    assert HierfaceModel.load(tmp_path / "m").hierarchy == HIERARCHIES["jaw"]
    code, out, _ = _run(capsys, "info", tmp_path / "m")
    assert code == 0 and "  hierarchy     jaw: face > jaw > mouth\n" in out
    assert out.index("hierarchy     jaw") < out.index("node face") < out.index("node jaw") < out.index("node mouth")
    # A tree that is no preset: every node listed.
    lines = hierarchy_lines(own.to_dict())
    assert lines[0] == "  hierarchy     custom: face > mouth" and len(lines) == 3
    assert lines[2].split() == ["mouth:", "lip_outer,", "lip_inner;", "margin", "0.3,", "texture", "scale", "1"]
    assert hierarchy_lines(None) == hierarchy_lines([{"name": "face", "groups": "jaw"}]) == ["  hierarchy     ?"]


def test_train_notes_a_k_at_an_end_of_its_grid(small_speaker, tmp_path, capsys):
    """As the Clusters view does: the chosen k at the grid's smallest or largest may mean the best k lies beyond."""
    from hierface_core.speech_appearance.summary import grid_edge_note

    out = tmp_path / "m"
    code = cli.main(["train", str(small_speaker.video_path), "--landmarks", str(small_speaker.landmarks_path),
                     "-o", str(out), "--paper", "--k-min", "2", "--k-max", "3", "--k-step", "1", "--starts", "1"])
    printed = capsys.readouterr().out
    assert code == 0
    nodes = json.loads((out / "manifest.json").read_text())["info"]["nodes"]
    for name, node in nodes.items():
        note = grid_edge_note(node)
        assert note is not None                      # a two-k grid: every choice is at an end
        assert f"    note: {note}" in printed.splitlines()


def test_info_json_is_strict_json_and_a_closed_pipe_ends_it_quietly(trained_sample, tmp_path, capsys):
    """A figure that is not a number is null in ``info --json`` (NaN is not JSON); ``hierface info | head``
    stops without an error when head has read enough."""
    import shutil

    model = tmp_path / "m"
    shutil.copytree(trained_sample, model)
    manifest = json.loads((model / "manifest.json").read_text())
    manifest["info"]["nodes"]["mouth"]["k_selection"][0]["error"] = float("nan")
    (model / "manifest.json").write_text(json.dumps(manifest))
    code, out, _ = _run(capsys, "info", "--json", model)

    def refuse(name):
        raise AssertionError(f"{name} in info --json")

    doc = json.loads(out, parse_constant=refuse)
    assert code == 0 and doc["nodes"]["mouth"]["k_selection"][0]["error"] is None
    proc = subprocess.Popen([sys.executable, "-m", "hierface_core.cli", "info", str(model)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()                           # the reader is gone before anything is written
    err = proc.stderr.read().decode()
    assert proc.wait(60) == 141 and err == ""
