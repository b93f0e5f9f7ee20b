"""Running the demo again never loses what a user saved: a whole demo is kept as it is; a rebuild goes in place
only over files still as the demo wrote them, and otherwise to a new folder beside it."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from hierface_core.files.landmarks import read_landmarks_json
from hierface_core.files.project import load_project, save_project
from hierface_core.sample import demo
from hierface_core.sample.demo import DEMO_MARK, DEMO_PROJECT, DEMO_SOUND, demo_changes, run_demo


@pytest.fixture
def demo_folder(tmp_path, sample_speaker, sample_test_clip, trained_sample):
    """A whole demo folder as ``hierface demo`` leaves it (from the session's sample fixtures, no training)."""
    out = tmp_path / "demo-output"
    shutil.copytree(Path(sample_speaker.video_path).parent, out / "training")
    (out / DEMO_SOUND.parent).mkdir(parents=True)
    for f in (sample_test_clip.video_path, sample_test_clip.landmarks_path):
        shutil.copy(f, out / DEMO_SOUND.parent / Path(f).name)
    shutil.copytree(trained_sample, out / "model")
    shutil.copy(sample_test_clip.video_path, out / "demo.mp4")

    class Speaker:
        video_path = out / "training" / Path(sample_speaker.video_path).name
        landmarks_path = out / "training" / Path(sample_speaker.landmarks_path).name

    demo.write_demo_project(out, Speaker, out / "model")
    demo.write_demo_mark(out, complete=True)
    assert demo.demo_is_complete(out) and demo_changes(out) == []
    return out


@pytest.fixture
def builds(monkeypatch):
    """The folders the demo would build into (the build itself replaced: its parts have their own tests)."""
    built = []

    def fake_build(out_dir, config, stream):
        built.append(Path(out_dir))
        return 0

    monkeypatch.setattr(demo, "_build_demo", fake_build)
    return built


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _edit_and_save(folder: Path, frame: int = 70) -> None:
    """What a user does in the editor: move a frame's points and press Ctrl+S."""
    path = folder / DEMO_PROJECT
    project = load_project(path)
    pts = project.frame_points(frame) + 3.0
    save_project(path, project.with_frames({frame: (pts, "confirmed", None)}))


def test_running_the_demo_again_keeps_the_project_as_it_is(demo_folder, builds, capsys):
    before = _snapshot(demo_folder)
    done = run_demo(demo_folder)
    assert (done.code, done.folder, done.built) == (0, demo_folder, False) and builds == []
    assert "kept as it is" in capsys.readouterr().out
    _edit_and_save(demo_folder)
    edited = _snapshot(demo_folder)
    assert edited != before
    done = run_demo(demo_folder)                       # and again, after an edit: the edit stays
    assert not done.built and builds == [] and _snapshot(demo_folder) == edited


def test_a_rebuild_never_replaces_a_changed_project(demo_folder, builds, capsys):
    _edit_and_save(demo_folder)
    assert demo_changes(demo_folder) == ["sample.landmarks.json"]     # the points live in the sidecar
    edited = _snapshot(demo_folder)
    done = run_demo(demo_folder, rebuild=True)
    beside = demo_folder.with_name("demo-output-2")
    assert done.built and done.folder == beside and builds == [beside]
    assert "holds changes of yours (sample.landmarks.json)" in capsys.readouterr().out
    assert _snapshot(demo_folder) == edited
    beside.mkdir()                                     # the next free name after that
    assert run_demo(demo_folder, rebuild=True).folder == demo_folder.with_name("demo-output-3")


def test_a_rebuild_of_an_untouched_demo_goes_in_place(demo_folder, builds):
    done = run_demo(demo_folder, rebuild=True)
    assert done.built and done.folder == demo_folder and builds == [demo_folder]


@pytest.mark.parametrize("change", ["a file of the user's", "a retrained model", "an earlier demo's mark"])
def test_what_counts_as_a_change(demo_folder, change):
    if change == "a file of the user's":
        (demo_folder / "notes.txt").write_text("mine")
        expected = ["notes.txt"]
    elif change == "a retrained model":
        manifest = demo_folder / "model" / "manifest.json"
        manifest.write_text(manifest.read_text().replace('"smoothing"', '"smoothing" ', 1))
        expected = ["model/manifest.json"]
    else:
        (demo_folder / DEMO_MARK).write_text("written by hierface demo: this folder may be replaced\n")
        expected = [DEMO_PROJECT, "sample.landmarks.json", "model/manifest.json"]   # unknown: kept
    assert demo_changes(demo_folder) == expected


def test_an_incomplete_demo_is_built_again(demo_folder, builds):
    (demo_folder / "demo.mp4").unlink()                # e.g. stopped while rendering
    assert not demo.demo_is_complete(demo_folder)
    done = run_demo(demo_folder)
    assert done.built and done.folder == demo_folder
    assert read_landmarks_json(demo_folder / "sample.landmarks.json").n_frames > 0
