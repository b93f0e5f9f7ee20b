"""Nothing a user has is destroyed, nothing hangs, every bad input is one typed line .

Each test reproduces one finding of the issue on the real command line (``cli.main`` in
process, or ``python -m hierface_core.cli`` in a child process where signals are sent).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from hierface_core import cli
from hierface_core.errors import ModelFileError, OutputError
from hierface_core.files.model_file import is_model_folder, load_model_files, save_model_files
from hierface_core.files.outputs import check_outputs
from hierface_core.files.store import TMP_PREFIX, clear_stale_temporaries, recover_swapped_folder
from hierface_core.speech_appearance.model import HierfaceModel

from _timeouts import fifo_opened_after, no_hang

REPO = Path(__file__).resolve().parents[2]


def _run(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, out, err


def _one_error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.startswith("hierface: error:")]
    assert len(lines) == 1, err
    return lines[0]


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _copy_model(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst)
    return dst


# -- nothing a user has is destroyed -----------------------------------------------------------------------

def test_train_refuses_an_output_folder_that_is_not_a_model(sample_speaker, tmp_path, capsys):
    thesis = tmp_path / "work"
    thesis.mkdir()
    (thesis / "thesis.tex").write_text("three years of work")
    (thesis / "notes").mkdir()
    (thesis / "notes" / "n.txt").write_text("notes")
    before = _tree(thesis)
    code, _, err = _run(capsys, "train", sample_speaker.video_path, "--landmarks", sample_speaker.landmarks_path,
                        "-o", thesis, "--background-frames", 0)
    assert code == 2
    assert "not a hierface model" in _one_error_line(err)
    assert _tree(thesis) == before
    assert "textures" not in err          # refused at the door, before any work


def test_train_refuses_an_output_folder_holding_its_inputs(sample_speaker, capsys):
    folder = Path(sample_speaker.video_path).parent
    before = sorted(p.name for p in folder.iterdir())
    code, _, err = _run(capsys, "train", sample_speaker.video_path, "--landmarks", sample_speaker.landmarks_path,
                        "-o", folder)
    assert code == 2 and "lies inside -o" in err or "not a hierface model" in err
    assert sorted(p.name for p in folder.iterdir()) == before


def test_a_model_folder_with_a_users_file_in_it_is_not_replaced(trained_sample, tmp_path):
    model = _copy_model(trained_sample, tmp_path / "m")
    assert is_model_folder(model)
    (model / "my-notes.txt").write_text("mine")
    assert not is_model_folder(model)
    with pytest.raises(OutputError, match="hierface did not write"):
        save_model_files(model, {}, {"a": np.zeros(2)})
    assert (model / "my-notes.txt").read_text() == "mine"


def test_train_replaces_its_own_model_and_an_empty_folder(small_speaker, trained_sample, tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    mine = _copy_model(trained_sample, tmp_path / "mine")
    for out in (empty, mine):
        code, _, err = _run(capsys, "train", small_speaker.video_path, "--landmarks",
                            small_speaker.landmarks_path, "-o", out, "--frames", "0:200", "--background-frames", 0,
                            "--k-max", 10)
        assert code == 0, err
        assert HierfaceModel.load(out).n_train == 200
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(TMP_PREFIX)]


def test_synth_refuses_an_output_that_is_an_input(trained_sample, sample_test_clip, tmp_path, capsys):
    wav = tmp_path / "in.wav"
    wav.write_bytes(Path(sample_test_clip.audio_path).read_bytes())
    before = wav.read_bytes()
    code, _, err = _run(capsys, "synth", trained_sample, wav, "-o", wav)
    assert code == 2 and "is the input" in _one_error_line(err)
    assert wav.read_bytes() == before
    # the same file under another name (a hard link), and a file inside the model folder
    link = tmp_path / "link.wav"
    os.link(wav, link)
    code, _, err = _run(capsys, "synth", trained_sample, wav, "-o", link)
    assert code == 2 and "is the input" in err
    code, _, err = _run(capsys, "synth", trained_sample, wav, "-o", trained_sample / "arrays.npz")
    assert code == 2 and "inside the model" in err
    code, _, err = _run(capsys, "synth", trained_sample, wav, "-o", tmp_path / "o.mp4", "--params-out",
                        tmp_path / "o.mp4")
    assert code == 2 and "the same file" in err
    assert wav.read_bytes() == before and link.read_bytes() == before


def test_synth_refuses_to_replace_a_file_it_did_not_write(trained_sample, sample_test_clip, tmp_path, capsys):
    users = tmp_path / "holiday.mp4"
    users.write_bytes(b"\x00\x00\x00\x18ftypmp42 someone else's video")
    code, _, err = _run(capsys, "synth", trained_sample, sample_test_clip.audio_path, "-o", users)
    assert code == 2 and "not written by hierface" in _one_error_line(err)
    assert users.read_bytes().endswith(b"someone else's video")
    # its own earlier output is replaced
    out = tmp_path / "o.mp4"
    for _ in range(2):
        code, _, err = _run(capsys, "synth", trained_sample, sample_test_clip.audio_path, "-o", out,
                            "--frames", "0:5", "--params-out", tmp_path / "o.csv")
        assert code == 0, err


def test_check_outputs_refuses_folders_devices_and_duplicates(tmp_path):
    (tmp_path / "d").mkdir()
    with pytest.raises(OutputError, match="is a folder"):
        check_outputs({"-o": (tmp_path / "d", "video")}, {})
    with pytest.raises(OutputError, match="not a regular file"):
        check_outputs({"-o": ("/dev/null", "video")}, {})
    with pytest.raises(OutputError, match="the same file"):
        check_outputs({"-o": (tmp_path / "a.mp4", "video"), "--x": (tmp_path / "." / "a.mp4", "params")}, {})
    check_outputs({"-o": (tmp_path / "new.mp4", "video")}, {"input": tmp_path / "in.wav"})
    with pytest.raises(ValueError, match="kind of output"):
        check_outputs({"-o": (tmp_path / "new.mp4", "movie")}, {})


@pytest.mark.parametrize("target", ["/proc/hierface.mp4", "/proc/self/nope/o.mp4", "dir"])
def test_unwritable_outputs_are_one_line_errors(trained_sample, sample_test_clip, tmp_path, capsys, target):
    if target == "dir":
        target = tmp_path
    code, _, err = _run(capsys, "synth", trained_sample, sample_test_clip.audio_path, "-o", target, "--frames", "0:3")
    assert code == 2
    _one_error_line(err)


# -- nothing hangs: bounds on every size read from an option or a file ----------------------------------------

@pytest.mark.parametrize("argv,needle", [
    (["--smoothing", "1000000000"], "smoothing"),
    (["--smoothing", "-3"], "smoothing"),
    (["--k-step", "0"], "k step"),
    (["--starts", "0"], "starts"),
    (["--variance", "1.5"], "variance"),
    (["--k-min", "20", "--k-max", "10"], "largest k"),
])
def test_train_options_are_checked_before_any_work(sample_speaker, tmp_path, capsys, monkeypatch, argv, needle):
    from hierface_core import progress
    from hierface_core.workflows import training as train

    def work_started(*args, **kwargs):
        raise AssertionError("the training started before the refusal")

    monkeypatch.setattr(train, "train_to_folder", work_started)
    monkeypatch.setattr(progress, "run", work_started)
    code, _, err = _run(capsys, "train", sample_speaker.video_path, "--landmarks", sample_speaker.landmarks_path,
                        "-o", tmp_path / "m", *argv)
    assert code == 2 and needle in _one_error_line(err)
    assert "textures" not in err and not (tmp_path / "m").exists()


@pytest.mark.parametrize("argv", [["--size", "0"], ["--smoothing", "-1"], ["--smoothing", "1000000000"],
                                  ["--frames", "-1:5"], ["--frames", "5:5"], ["--crf", "99"], ["--preset", "x"]])
def test_synth_options_are_refused(trained_sample, sample_test_clip, tmp_path, capsys, argv):
    try:   # argparse's own refusal (usage + error, exit 2) or the configuration's typed error (exit 2)
        code = cli.main(["synth", str(trained_sample), str(sample_test_clip.audio_path), "-o",
                         str(tmp_path / "o.mp4"), *argv])
    except SystemExit as exc:
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert "error:" in err and "Traceback" not in err
    assert not (tmp_path / "o.mp4").exists()


def _edit_manifest(model: Path, **changes) -> None:
    m = json.loads((model / "manifest.json").read_text())
    for k, v in changes.items():
        m[k] = v
    (model / "manifest.json").write_text(json.dumps(m))


def test_a_model_with_a_huge_smoothing_is_refused_on_load(trained_sample, tmp_path):
    model = _copy_model(trained_sample, tmp_path / "m")
    _edit_manifest(model, smoothing=1_000_000_000)
    with no_hang(120, "loading a model with a huge smoothing"), pytest.raises(ModelFileError, match="smoothing"):
        HierfaceModel.load(model)


def test_a_zip_bomb_arrays_file_is_refused_without_reading_it(trained_sample, tmp_path, capsys):
    import resource

    model = _copy_model(trained_sample, tmp_path / "m")
    npz = model / "arrays.npz"
    # 512 MB of zeros in ~0.5 MB: read, it would raise the memory by far more than the bound below (3 GB took
    # 16 s to deflate and proves nothing more)
    with zipfile.ZipFile(npz, "a", compression=zipfile.ZIP_DEFLATED) as zf:
        with zf.open("node.face.bomb.npy", "w", force_zip64=True) as fh:
            header = b"\x93NUMPY\x01\x00" + b"v\x00{'descr': '<f8', 'fortran_order': False, 'shape': (67108864,), }"
            fh.write(header.ljust(128 - 2, b" ")[:118] + b"\n")
            block = bytes(1 << 24)
            for _ in range(512 // 16):
                fh.write(block)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(ModelFileError, match="compressed"):
        load_model_files(model)
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0 < 200_000   # kB: never near 3 GB
    code, out, _ = _run(capsys, "info", model)          # info reads the manifest alone
    assert code == 0 and "node face" in out


def test_info_needs_no_arrays_and_survives_an_edited_info(trained_sample, tmp_path, capsys):
    model = _copy_model(trained_sample, tmp_path / "m")
    (model / "arrays.npz").unlink()
    code, out, _ = _run(capsys, "info", model)
    assert code == 0 and "all frames of the video" in out and "range None" not in out
    m = json.loads((model / "manifest.json").read_text())
    m["info"]["speech"] = "edited"
    m["info"]["nodes"]["face"]["k_selection"] = [{"k": "x"}]
    del m["info"]["frames"]
    (model / "manifest.json").write_text(json.dumps(m))
    code, out, _ = _run(capsys, "info", model)
    assert code == 0 and "?" in out
    _edit_manifest(model, info="edited")
    code, _, err = _run(capsys, "info", model)
    assert code == 2 and "info" in _one_error_line(err)


def _rewrite_array(model: Path, name: str, value: np.ndarray, *, update_manifest: bool) -> None:
    manifest, arrays = load_model_files(model)
    arrays[name] = value
    np.savez(model / "arrays.npz", **arrays)
    if update_manifest:
        m = json.loads((model / "manifest.json").read_text())
        m["arrays"][name] = {"dtype": value.dtype.str, "shape": list(value.shape)}
        (model / "manifest.json").write_text(json.dumps(m))


@pytest.mark.parametrize("case", ["shape vs manifest", "wrong shape", "index out of range", "nan", "hierarchy"])
def test_damaged_model_arrays_are_model_file_errors(trained_sample, tmp_path, case):
    model = _copy_model(trained_sample, tmp_path / "m")
    _, arrays = load_model_files(model)
    if case == "shape vs manifest":
        _rewrite_array(model, "node.face.train_scale", arrays["node.face.train_scale"][:-1], update_manifest=False)
        match = "manifest says"
    elif case == "wrong shape":
        _rewrite_array(model, "node.face.train_scale", arrays["node.face.train_scale"][:-1], update_manifest=True)
        match = "train_scale has shape"
    elif case == "index out of range":
        tri = arrays["node.mouth.app.frame.triangles"].copy()
        tri[0, 0] = 10_000
        _rewrite_array(model, "node.mouth.app.frame.triangles", tri, update_manifest=True)
        match = "indices outside"
    elif case == "nan":
        mean = arrays["speech_pca.mean"].copy()
        mean[0] = np.nan
        _rewrite_array(model, "speech_pca.mean", mean, update_manifest=True)
        match = "NaN"
    else:
        m = json.loads((model / "manifest.json").read_text())
        m["hierarchy"][1]["groups"] = ["no_such_group"]
        (model / "manifest.json").write_text(json.dumps(m))
        match = "hierarchy is invalid"
    with pytest.raises(ModelFileError, match=match) as exc:
        HierfaceModel.load(model)
    assert str(model) in str(exc.value)


def test_landmarks_covering_part_of_the_video_are_refused_unless_asked(sample_speaker, tmp_path, capsys):
    from hierface_core.files.landmarks import LandmarkSequence, write_landmarks_json
    from hierface_core.files.pts import read_landmarks

    seq = read_landmarks(sample_speaker.landmarks_path)
    pts = seq.points.copy()
    pts[100:] = np.nan
    part = tmp_path / "part.json"
    write_landmarks_json(part, LandmarkSequence(pts, tuple("confirmed" if i < 100 else "empty"
                                                          for i in range(seq.n_frames)), seq.image_size, seq.fps))
    argv = ["train", sample_speaker.video_path, "--landmarks", part, "-o", tmp_path / "m", "--background-frames", 0,
            "--k-max", 10]
    code, _, err = _run(capsys, *argv)
    assert code == 2 and "cover only 100" in _one_error_line(err) and "--frames" in err and "--partial" in err
    code, _, err = _run(capsys, *argv, "--frames", "0:100")
    assert code == 0, err
    code, _, err = _run(capsys, *argv, "--partial")
    assert code == 0, err


def test_models_store_input_names_not_absolute_paths(trained_sample):
    inputs = HierfaceModel.read_info(trained_sample)["info"]["inputs"]
    assert inputs["video"] == "sample.mp4" and not os.path.isabs(inputs["landmarks"])
    assert len(inputs["video_sha256"]) == 64


# -- signals: stop as Ctrl-C does; a killed run's leftovers are cleared ----------------------------------------

def _as_from_a_terminal() -> None:
    """The stop signals at their defaults in the child: a test run started under nohup or in a shell's
    background ignores SIGHUP or SIGINT, and hierface keeps a signal it was started ignoring ignored."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_DFL)


def _start(argv, **kw):
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.Popen([sys.executable, "-m", "hierface_core.cli", *map(str, argv)], cwd=REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, preexec_fn=_as_from_a_terminal, **kw)


def _wait_for(proc, needle: bytes, timeout: float = 60) -> bytes:
    """Read stderr until ``needle`` appears (progress lines are plain when stderr is a pipe)."""
    import selectors

    sel = selectors.DefaultSelector()
    sel.register(proc.stderr, selectors.EVENT_READ)
    got = b""
    t = time.monotonic()
    while needle not in got:
        if time.monotonic() - t > timeout or proc.poll() is not None:
            raise AssertionError(f"did not see {needle!r}: {got.decode(errors='replace')}")
        if sel.select(0.2):
            got += os.read(proc.stderr.fileno(), 65536)
    return got


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_sigterm_and_sighup_stop_train_cleanly(sample_speaker, tmp_path, sig):
    out = tmp_path / "m"
    proc = _start(["train", sample_speaker.video_path, "--landmarks", sample_speaker.landmarks_path, "-o", out])
    _wait_for(proc, b"textures")
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig, err
    assert b"nothing was written" in err and b"Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_sigterm_stops_synth_and_its_ffmpeg(trained_sample, sample_test_clip, tmp_path):
    out = tmp_path / "o.mp4"
    proc = _start(["synth", trained_sample, sample_test_clip.audio_path, "-o", out, "--size", "512",
                   "--preset", "slow"])
    _wait_for(proc, b"render")
    children = _children(proc.pid)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert list(tmp_path.iterdir()) == []
    time.sleep(0.5)
    assert not [c for c in children if _alive(c)]


def test_a_sigkilled_runs_temporaries_are_cleared_by_the_next_run(trained_sample, sample_test_clip, tmp_path,
                                                                   capsys):
    out = tmp_path / "o.mp4"
    proc = _start(["synth", trained_sample, sample_test_clip.audio_path, "-o", out, "--size", "512"])
    _wait_for(proc, b"render")
    children = _children(proc.pid)
    proc.kill()
    proc.wait()
    left = [p.name for p in tmp_path.iterdir()]
    assert left and all(n.startswith(TMP_PREFIX) for n in left)
    time.sleep(1.0)
    assert not [c for c in children if _alive(c)], "ffmpeg outlived its parent"
    code, _, err = _run(capsys, "synth", trained_sample, sample_test_clip.audio_path, "-o", out, "--frames", "0:3")
    assert code == 0, err
    assert [p.name for p in tmp_path.iterdir()] == ["o.mp4"]


def test_clear_stale_temporaries_keeps_a_live_writers_files(tmp_path):
    live = tmp_path / f"{TMP_PREFIX}{os.getpid()}-abc.mp4"
    live.write_bytes(b"x")
    dead_pid = _dead_pid()
    dead = tmp_path / f"{TMP_PREFIX}{dead_pid}-abc"
    dead.mkdir()
    (dead / "arrays.npz").write_bytes(b"x")
    old = tmp_path / f"{TMP_PREFIX}abcdefgh.mp4"      # an older version's name: stale after a day
    old.write_bytes(b"x")
    os.utime(old, (time.time() - 3 * 86400,) * 2)
    young = tmp_path / f"{TMP_PREFIX}ijklmnop.mp4"
    young.write_bytes(b"x")
    mine = tmp_path / "users.mp4"
    mine.write_bytes(b"x")
    removed = clear_stale_temporaries(tmp_path)
    assert sorted(p.name for p in removed) == sorted([dead.name, old.name])
    assert live.exists() and young.exists() and mine.exists()


def test_a_folder_swap_killed_half_way_is_recovered_on_open(trained_sample, tmp_path):
    model = _copy_model(trained_sample, tmp_path / "m")
    aside = tmp_path / f"{TMP_PREFIX}{_dead_pid()}-old-m"
    os.replace(model, aside)                 # the moment between the two renames of the fallback swap
    assert recover_swapped_folder(model) is False or model.exists()
    HierfaceModel.load(model)
    assert not aside.exists()


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_demo_writes_only_into_a_new_empty_or_earlier_demo_folder(tmp_path, capsys):
    from hierface_core.sample.demo import DEMO_MARK, check_demo_folder

    users = tmp_path / "work"
    users.mkdir()
    (users / "thesis.tex").write_text("mine")
    code, _, err = _run(capsys, "demo", "-o", users)
    assert code == 2 and "not an earlier demo's" in _one_error_line(err)
    assert [p.name for p in users.iterdir()] == ["thesis.tex"]
    check_demo_folder(tmp_path / "new")
    (tmp_path / "empty").mkdir()
    check_demo_folder(tmp_path / "empty")
    (users / DEMO_MARK).write_text("x")
    check_demo_folder(users)


def test_saving_a_project_never_replaces_reference_landmarks_beside_the_video(sample_speaker, tmp_path):
    from hierface_core.files.project import load_project, new_project, save_project
    from hierface_core.files.pts import read_landmarks

    video = tmp_path / "clip.mp4"
    video.write_bytes(Path(sample_speaker.video_path).read_bytes())
    reference = tmp_path / "clip.landmarks.json"      # someone else's file, as the shared data has them
    doc = json.loads(Path(sample_speaker.landmarks_path).read_text())
    doc.pop("written_by", None)
    reference.write_text(json.dumps(doc))
    before = reference.read_bytes()
    project = new_project(video).with_landmarks(read_landmarks(sample_speaker.landmarks_path))
    with pytest.raises(OutputError, match="not written by hierface"):
        save_project(tmp_path / "clip.hfproj", project)
    assert reference.read_bytes() == before and not (tmp_path / "clip.hfproj").exists()
    save_project(tmp_path / "mine.hfproj", project)   # another name: saved, and saved again over itself
    save_project(tmp_path / "mine.hfproj", project)
    assert load_project(tmp_path / "mine.hfproj").n_frames == project.n_frames


def test_a_project_written_before_the_mark_is_still_saved_over(sample_speaker, tmp_path):
    from hierface_core.files.project import new_project, save_project
    from hierface_core.files.pts import read_landmarks

    project = new_project(sample_speaker.video_path).with_landmarks(read_landmarks(sample_speaker.landmarks_path))
    path = tmp_path / "old.hfproj"
    save_project(path, project)
    side = tmp_path / "old.landmarks.json"
    doc = json.loads(side.read_text())
    del doc["written_by"]                    # as an earlier hierface wrote it
    side.write_text(json.dumps(doc))
    save_project(path, project)              # the project file names it as its own sidecar
    assert "written_by" in json.loads(side.read_text())


@pytest.mark.parametrize("node,needle", [({"margin": 38963179.0}, "margin"), ({"texture_scale": 0}, "texture_scale"),
                                         ({"name": ""}, "name"), ({"groups": "jaw"}, "groups")])
def test_hierarchy_nodes_are_bounded(trained_sample, tmp_path, node, needle):
    model = _copy_model(trained_sample, tmp_path / "m")
    m = json.loads((model / "manifest.json").read_text())
    m["hierarchy"][1].update(node)
    (model / "manifest.json").write_text(json.dumps(m))
    with no_hang(120, "loading a model with an unbounded node"), pytest.raises(ModelFileError, match=needle):
        HierfaceModel.load(model)


def test_a_demo_folder_from_before_the_mark_is_reused(trained_sample, tmp_path):
    from hierface_core.sample.demo import check_demo_folder

    old = tmp_path / "demo-output"
    (old / "training").mkdir(parents=True)
    (old / "demo.mp4").write_bytes(b"x")
    _copy_model(trained_sample, old / "model")
    check_demo_folder(old)
    (old / "thesis.tex").write_text("mine")
    with pytest.raises(OutputError):
        check_demo_folder(old)


@pytest.mark.parametrize("key,value", [("n_fft", "inf"), ("n_fft", 10**9), ("analysis_rate", 10**9),
                                       ("n_filters", 10**7), ("window_s", 1e6), ("n_mfcc", True)])
def test_speech_settings_in_a_model_are_bounded(trained_sample, tmp_path, key, value):
    """Found by the model fuzz test (bench profile): n_fft = inf raised OverflowError; huge sizes would
    make every synthesized frame cost gigabytes."""
    model = _copy_model(trained_sample, tmp_path / "m")
    text = (model / "manifest.json").read_text()
    m = json.loads(text)
    m["mfcc"][key] = float("inf") if value == "inf" else value
    (model / "manifest.json").write_text(json.dumps(m, allow_nan=True))
    with pytest.raises(ModelFileError, match="speech") as exc:
        HierfaceModel.load(model)
    assert str(model / "manifest.json") in str(exc.value)


@pytest.mark.parametrize("key", ["method", "interpolation", "speaker_norm", "temporal"])
@pytest.mark.parametrize("value", [[], {}, ["linear"], 3, None])
def test_a_named_setting_that_is_no_name_is_one_line(trained_sample, tmp_path, key, value):
    """Found by the model fuzz test: "interpolation": [] raised TypeError (unhashable) instead of the file's error."""
    model = _copy_model(trained_sample, tmp_path / "m")
    _edit_manifest(model, **{key: value})
    with pytest.raises(ModelFileError, match=f"unknown {key}"):
        HierfaceModel.load(model)


def test_a_fifo_as_the_video_or_the_background_is_refused_without_opening_it(small_speaker, trained_sample,
                                                                               sample_test_clip, tmp_path, capsys):
    """Opening a FIFO blocks until a writer appears (and Ctrl-C cannot stop a blocked open): every command that
    reads a video refuses what is not a regular file before it opens it."""
    fifo = tmp_path / "f.mp4"
    os.mkfifo(fifo)
    lm = small_speaker.landmarks_path
    for argv in (["train", fifo, "--landmarks", lm, "-o", tmp_path / "m"],
                 ["annotate", fifo, "--landmarks", lm, "-o", tmp_path / "o.json"],
                 ["evaluate", "--cv", "2", fifo, "--landmarks", lm, "-o", tmp_path / "cv"],
                 ["evaluate", trained_sample, fifo, "--landmarks", lm, "-o", tmp_path / "r"]):
        with no_hang(20, f"hierface {argv[0]} on a FIFO"), fifo_opened_after(fifo, 5):
            code, _, err = _run(capsys, *argv)
        assert code == 2 and "not a regular file" in _one_error_line(err), (argv, err)
    model = _copy_model(trained_sample, tmp_path / "model")
    (model / "background.mp4").unlink()
    os.mkfifo(model / "background.mp4")
    with no_hang(20, "synth with a FIFO as the model's background"), \
            fifo_opened_after(model / "background.mp4", 5):
        code, _, err = _run(capsys, "synth", model, sample_test_clip.audio_path, "-o", tmp_path / "o.mp4",
                            "--background", "loop", "--frames", "0:3")
    assert code == 2 and "not a regular file" in _one_error_line(err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.mp4", "model"]


def test_a_link_or_a_write_protected_output_is_refused_before_any_work(trained_sample, small_speaker, tmp_path,
                                                                        capsys, monkeypatch):
    """A read-only model or report folder is the user saying "keep this": it is not replaced (it was, leaving a
    hidden temporary nobody could remove); a symbolic link as -o would have replaced the link and left the model
    it names as it was. Both are refused before the training starts."""
    from hierface_core import progress
    from hierface_core.workflows import training as train

    def work_started(*args, **kwargs):
        raise AssertionError("the work started before the refusal")

    model = _copy_model(trained_sample, tmp_path / "model")
    link = tmp_path / "link"
    link.symlink_to(model)
    frozen = _copy_model(trained_sample, tmp_path / "frozen")
    frozen.chmod(0o555)
    monkeypatch.setattr(train, "train_to_folder", work_started)
    monkeypatch.setattr(progress, "run", work_started)
    try:
        before = _tree(model), _tree(frozen)
        for out, needle in ((link, "symbolic link"), (frozen, "read-only")):
            code, _, err = _run(capsys, "train", small_speaker.video_path, "--landmarks", small_speaker.landmarks_path,
                                "-o", out)
            assert code == 2 and needle in _one_error_line(err), err
        assert (_tree(model), _tree(frozen)) == before and link.is_symlink()
        assert not [p for p in tmp_path.iterdir() if p.name.startswith(TMP_PREFIX)]
    finally:
        frozen.chmod(0o755)
    # a folder the process cannot write in is named before the work (here: write access refused by the system)
    monkeypatch.setattr(os, "access", lambda path, mode, **kw: Path(path) != tmp_path)
    code, _, err = _run(capsys, "train", small_speaker.video_path, "--landmarks", small_speaker.landmarks_path,
                        "-o", tmp_path / "new-model")
    assert code == 2 and "cannot write in" in _one_error_line(err)


@pytest.mark.parametrize("damage,needle", [
    (lambda m: m["mfcc"].__setitem__("c0", not m["mfcc"]["c0"]), "features a frame"),
    (lambda m: m.__setitem__("fps", 1000), "frame rate"),
    (lambda m: m["mfcc"].__setitem__("fps", 1000), "frame rate"),
])
def test_a_manifest_whose_fields_disagree_is_one_line(trained_sample, tmp_path, damage, needle):
    """Fields of a manifest checked against each other when it is read: speech settings that do not give the
    speech model's features (exit 70 at synthesis), a frame rate other than the speech analysis' (1 s of sound
    became 0.025 s of video), an info record whose sections are of another type (info's exit 70)."""
    model = _copy_model(trained_sample, tmp_path / "m")
    manifest = json.loads((model / "manifest.json").read_text())
    damage(manifest)
    (model / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ModelFileError, match=needle) as info:
        HierfaceModel.load(model)
    assert "\n" not in str(info.value)


def test_info_sections_of_another_type_are_left_out(trained_sample, tmp_path, capsys):
    """The info record only describes the model: ``info.config = 5`` or ``info.frames = "x"`` (info's exit 70)
    leave those sections out; the model loads and info prints what is left."""
    model = _copy_model(trained_sample, tmp_path / "m")
    _edit_manifest(model, info={**json.loads((model / "manifest.json").read_text())["info"], "config": 5,
                                "frames": "x", "warnings": {}})
    info = HierfaceModel.read_info(model)["info"]
    assert "config" not in info and "frames" not in info and "warnings" not in info and "nodes" in info
    assert HierfaceModel.load(model).info == info
    code, out, err = _run(capsys, "info", model)
    assert code == 0 and "node face" in out and "Traceback" not in err


def test_a_background_video_longer_than_the_poses_is_cut_to_them(trained_sample):
    """synth --background loop on a model whose background.mp4 holds more frames than it has poses (a video
    replaced by hand), over more frames than the poses, raised IndexError (exit 70). The loop takes one
    frame per pose: forwards, then backwards."""
    import dataclasses
    import itertools

    from hierface_core.synthesis.animate import _loop_background

    model = HierfaceModel.load(trained_sample)
    shapes = None if model.train_shapes is None else model.train_shapes[:4]
    short = dataclasses.replace(model, train_poses=model.train_poses[:4], train_shapes=shapes)
    got = list(itertools.islice(_loop_background(short), 14))
    assert len(got) == 14
    first = [frame for frame, _, _ in got[:6]]
    assert all(np.array_equal(a, b) for a, b in zip(first, [first[i] for i in (0, 1, 2, 3, 2, 1)]))
    assert np.array_equal(got[6][0], first[0])          # and round again
