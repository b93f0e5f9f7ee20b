"""Training from the GUI: the form, Train and Cancel, and the project's model when it is opened."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QCheckBox, QComboBox, QLineEdit, QSpinBox

from hierface_core.errors import ConfigError
from hierface_core.files.hierarchy import HIERARCHIES, HIERARCHY_DESCRIPTIONS, tree_text
from hierface_core.files.landmarks import read_landmarks_json
from hierface_core.files.model_file import is_model_folder
from hierface_core.files.project import (
    load_project,
    model_path_for,
    new_project,
    project_model_path,
    record_model,
    save_project,
)
from hierface_core.files.store import TMP_PREFIX
from hierface_core.progress import Progress
from hierface_core.settings import STAGES, value_at
from hierface_core.speech_appearance.clusters import ClusterConfig
from hierface_core.speech_appearance.config import DEFAULT_TRAINING, PAPER, TRAIN_SETTINGS
from hierface_core.speech_appearance.model import HierfaceModel

#: A short k grid and one start: the whole training then takes a few seconds.
QUICK = {"clusters.k_min": 5, "clusters.k_max": 10, "clusters.n_starts": 1}
TIMEOUT_MS = 120_000
#: Loading the sample speaker's model takes well under a second.
LOAD_TIMEOUT_MS = 30_000


@pytest.fixture
def project_file(sample_speaker, sample_truth, tmp_path):
    """A saved project on the sample speaker, every frame labelled, without a model."""
    path = tmp_path / "talk.hfproj"
    save_project(path, new_project(sample_speaker.video_path).with_landmarks(sample_truth))
    return path


@pytest.fixture
def small_project(small_speaker, tmp_path):
    """``(project file, its landmarks)`` on the small sample speaker (every frame labelled, no model): for the
    tests that train from the GUI (what they test does not grow with the clip)."""
    truth = read_landmarks_json(small_speaker.landmarks_path)
    path = tmp_path / "talk.hfproj"
    save_project(path, new_project(small_speaker.video_path).with_landmarks(truth))
    return path, truth


@pytest.fixture
def project_with_model(project_file, trained_sample):
    """``(project file, its model folder)``: the sample speaker's model as ``talk.model``, named by the project."""
    folder = model_path_for(project_file)
    shutil.copytree(trained_sample, folder)
    record_model(project_file, folder)
    return project_file, folder


def _open(win, qtbot, path: Path):
    """Open a project and wait until its model (if any) has been loaded or refused; returns the train panel."""
    assert win.open_project(path)
    panel = win.training.train_panel
    qtbot.waitUntil(lambda: not panel.loading, timeout=LOAD_TIMEOUT_MS)
    return panel


def _quick(panel) -> None:
    for key, value in QUICK.items():
        panel.form.fields[key].setValue(value)


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _leftovers(folder: Path) -> list[str]:
    return [p.name for p in folder.iterdir() if p.name.startswith(TMP_PREFIX)]


def test_train_the_sample_speaker_from_the_gui(make_window, qtbot, small_project, small_speaker):
    project_file, sample_truth = small_project
    sample_speaker = small_speaker
    win = make_window()
    panel = _open(win, qtbot, project_file)
    win.tabs.setCurrentWidget(win.training)
    assert win.session.model is None and panel.model_path is None
    _quick(panel)
    seen = []
    panel.progress.connect(lambda p: seen.append((p.stage, panel.stage_label.text())))
    qtbot.mouseClick(panel.train_button, Qt.MouseButton.LeftButton)
    assert panel.running and panel.cancel_button.isEnabled() and not panel.train_button.isEnabled()
    qtbot.waitUntil(lambda: not panel.running, timeout=TIMEOUT_MS)
    assert win.last_error is None

    texts = [t for _, t in seen]
    for name in ("reading video", "shape", "texture", "clusters (face): k="):
        assert any(t.startswith(name) for t in texts), (name, texts)
    assert panel.progress_bar.value() == panel.progress_bar.maximum()
    assert "elapsed" in panel.time_label.text()

    folder = model_path_for(project_file)
    assert folder == project_file.with_name("talk.model") and is_model_folder(folder)
    loaded = HierfaceModel.load(folder)
    assert loaded.n_train == sample_speaker.n_frames
    assert loaded.info["config"]["clusters"]["k_max"] == QUICK["clusters.k_max"]
    shown = win.session.model
    assert shown is not None and np.array_equal(shown.train_frames, loaded.train_frames)
    assert np.array_equal(shown.root.train_params, loaded.root.train_params)
    assert project_model_path(project_file) == folder and panel.model_path == folder
    assert "talk.model" in win.statusBar().currentMessage()
    assert not _leftovers(project_file.parent)

    # Saving keeps the model; reopening the project loads it; another project clears it.
    assert win.save() and load_project(project_file).model == folder
    other = project_file.with_name("other.hfproj")
    save_project(other, new_project(sample_speaker.video_path).with_landmarks(sample_truth))
    _open(win, qtbot, other)
    assert win.session.model is None and panel.model_path is None
    _open(win, qtbot, project_file)
    assert win.session.model is not None and np.array_equal(win.session.model.train_frames, loaded.train_frames)
    assert win.last_error is None


def test_edits_while_training_stay_unsaved_and_the_next_save_names_the_model(make_window, qtbot, small_project):
    project_file, sample_truth = small_project
    side = project_file.with_name("talk.landmarks.json")
    document, landmarks = project_file.read_bytes(), side.read_bytes()
    win = make_window()
    panel = _open(win, qtbot, project_file)
    _quick(panel)
    assert panel.train()
    assert win.session.edit_points(5, sample_truth.points[5] + 1.0, "Move frame 5")
    qtbot.waitUntil(lambda: not panel.running, timeout=TIMEOUT_MS)
    folder = model_path_for(project_file)
    assert win.last_error is None and win.session.model is not None and is_model_folder(folder)
    assert project_file.read_bytes() == document and side.read_bytes() == landmarks   # nothing saved unasked
    assert win.session.modified and "Ctrl+S" in win.statusBar().currentMessage()
    assert not panel.train_button.isEnabled()
    assert win.save()
    saved = load_project(project_file)
    assert saved.model == folder and np.array_equal(saved.landmarks.points[5], sample_truth.points[5] + 1.0)


def test_a_model_folder_beside_the_project_is_its_model(make_window, qtbot, project_file, trained_sample):
    shutil.copytree(trained_sample, model_path_for(project_file))    # hierface train talk.hfproj -o talk.model
    assert project_model_path(project_file) is None
    win = make_window()
    panel = _open(win, qtbot, project_file)
    assert win.last_error is None and win.session.model is not None
    assert panel.model_path == model_path_for(project_file)


def test_reports_reach_the_gui_thinned_but_every_stage_and_its_end(monkeypatch):
    from app.training import model_files

    closed = []

    def work():
        try:
            for i in range(101):
                yield Progress("textures", i, 100)
            yield Progress("saving", 0, 1)
            return "model"
        finally:
            closed.append(True)

    clock = iter(range(1000))
    monkeypatch.setattr(model_files.time, "monotonic", lambda: next(clock) * 0.01)   # 10 ms per report
    gen = model_files.throttled(work(), every_s=0.2)
    seen = []
    with pytest.raises(StopIteration) as end:
        while True:
            seen.append(next(gen))
    assert end.value.value == "model" and closed
    assert seen[0] == Progress("textures", 0, 100) and Progress("textures", 100, 100) in seen
    assert seen[-1] == Progress("saving", 0, 1) and 5 <= len(seen) <= 8
    inner = work()
    stopped = model_files.throttled(inner)
    next(stopped)
    stopped.close()                     # the GUI's Cancel: the work's own clean-up runs at once
    assert len(closed) == 2 and inner.gi_frame is None


def _widget_value(w):
    if isinstance(w, QCheckBox):
        return w.isChecked()
    if isinstance(w, QComboBox):
        return w.currentText()
    if isinstance(w, QLineEdit):
        return int(w.text())
    return w.value()


def test_the_form_starts_at_the_core_defaults_and_shows_the_cores_refusals(window, qtbot, project_file):
    panel = _open(window, qtbot, project_file)
    defaults = DEFAULT_TRAINING
    assert panel.form.config() == defaults
    # every setting of the registry, and nothing else: its label, its flag in the tooltip, its range
    assert list(panel.form.fields) == [p for stage in STAGES for p, s in TRAIN_SETTINGS.items() if s.stage == stage]
    for path, w in panel.form.fields.items():
        s = TRAIN_SETTINGS[path]
        assert _widget_value(w) == value_at(defaults, path), path
        assert f"hierface train {s.flag}" in w.toolTip() and s.help in w.toolTip()
        if isinstance(w, QSpinBox):
            assert (w.minimum(), w.maximum()) == (s.low, s.high), path
        elif isinstance(w, QComboBox):
            assert tuple(w.itemText(i) for i in range(w.count())) == s.choices, path
    # every setting beyond the paper is there and reaches the configuration
    panel.form.fields["method"].setCurrentText("paper")
    panel.form.fields["kernel.context"].setValue(1)
    panel.form.fields["kernel.gain"].setChecked(False)
    panel.form.fields["mfcc.c0"].setChecked(False)
    panel.form.fields["interpolation"].setCurrentText("linear")
    panel.form.fields["speaker_norm"].setCurrentText("off")
    panel.form.fields["detail"].setChecked(False)
    panel.form.fields["silence"].setChecked(True)
    panel.form.fields["temporal"].setCurrentText("viterbi")
    beyond = panel.form.config()
    assert (beyond.method, beyond.kernel.context, beyond.kernel.gain, beyond.mfcc.c0, beyond.interpolation,
            beyond.speaker_norm, beyond.detail, beyond.silence, beyond.temporal) == (
        "paper", 1, False, False, "linear", "off", False, True, "viterbi")
    # Paper's Settings: the paper's method exactly; Reset to Defaults: hierface's
    panel.paper_button.click()
    assert panel.form.config() == PAPER
    panel.reset_button.click()
    assert panel.form.config() == defaults
    panel.form.set_config(defaults)
    editor = panel.form.hierarchy_editor
    assert editor.node_names() == [n.name for n in defaults.hierarchy.nodes]

    panel.form.fields["clusters.k_max"].setValue(20)
    panel.form.fields["variance_kept"].setValue(0.9)
    editor.group_item(editor.nodes()[1], "jaw").setCheckState(0, Qt.CheckState.Checked)
    changed = panel.form.config()
    assert changed.clusters.k_max == 20 and changed.variance_kept == 0.9
    assert "jaw" in changed.hierarchy["mouth"].groups
    qtbot.mouseClick(panel.reset_button, Qt.MouseButton.LeftButton)
    assert panel.form.config() == defaults

    # A value the core refuses: its own message beside the form, and no Train.
    panel.form.fields["clusters.k_min"].setValue(50)
    panel.form.fields["clusters.k_max"].setValue(10)
    with pytest.raises(ConfigError) as refused:
        ClusterConfig(k_min=50, k_max=10)
    assert panel.error_label.text() == str(refused.value) and not panel.error_label.isHidden()
    assert not panel.train_button.isEnabled() and str(refused.value) in panel.train_button.toolTip()
    assert not panel.train() and not panel.running
    panel.form.fields["clusters.k_min"].setValue(5)
    assert panel.error_label.isHidden() and panel.train_button.isEnabled()
    # The hierarchy is checked by the core too: a node without groups.
    for group in ("lip_outer", "lip_inner"):
        editor.group_item(editor.nodes()[1], group).setCheckState(0, Qt.CheckState.Unchecked)
    assert "groups must be a non-empty list" in panel.error_label.text()
    assert not panel.train_button.isEnabled()
    assert window.last_error is None


def test_the_preset_box_replaces_the_tree_and_gives_the_edited_one_back(window, qtbot, project_file):
    panel = _open(window, qtbot, project_file)
    form, editor, box = panel.form, panel.form.hierarchy_editor, panel.form.preset_box
    names = list(HIERARCHIES)
    assert [box.itemText(i) for i in range(box.count())] == [*names, "custom"]
    for i, name in enumerate(names):
        tip = box.itemData(i, Qt.ItemDataRole.ToolTipRole)
        assert HIERARCHY_DESCRIPTIONS[name] in tip and tree_text(HIERARCHIES[name]) in tip
    custom = box.model().item(box.findText("custom"))
    assert box.currentText() == "paper" and not custom.isEnabled()        # nothing edited to go back to

    box.setCurrentText("full")
    assert editor.node_names() == ["face", "jaw", "mouth", "eyes", "brows"]
    assert [editor.parent_box(it).currentText() for it in editor.nodes()[1:]] == ["face", "jaw", "face", "face"]
    assert form.config().hierarchy == HIERARCHIES["full"]
    assert panel.error_label.isHidden() and panel.train_button.isEnabled()
    # An edit makes it custom; another preset replaces it, and custom brings the edited tree back.
    editor.group_item(editor.nodes()[3], "nose").setCheckState(0, Qt.CheckState.Checked)
    edited = form.config().hierarchy
    assert edited["eyes"].groups == ("eye_left", "eye_right", "nose") and box.currentText() == "custom"
    box.setCurrentText("jaw")
    assert form.config().hierarchy == HIERARCHIES["jaw"] and custom.isEnabled()
    box.setCurrentText("custom")
    assert form.config().hierarchy == edited
    # A tree not yet valid (a node without groups) is kept as it was, its refusal shown again.
    editor.add_node()
    refusal = panel.error_label.text()
    assert "groups must be a non-empty list" in refusal and box.currentText() == "custom"
    box.setCurrentText("paper")
    assert form.config().hierarchy == HIERARCHIES["paper"] and panel.error_label.isHidden()
    box.setCurrentText("custom")
    assert editor.node_names() == ["face", "jaw", "mouth", "eyes", "brows", "node1"]
    assert panel.error_label.text() == refusal and not panel.train_button.isEnabled()
    # Reset: the project's tree (the paper's), nothing to go back to.
    qtbot.mouseClick(panel.reset_button, Qt.MouseButton.LeftButton)
    assert box.currentText() == "paper" and not custom.isEnabled()
    assert form.config() == DEFAULT_TRAINING
    assert window.last_error is None


def test_cancel_leaves_the_previous_model_as_it_was(make_window, qtbot, project_with_model):
    path, folder = project_with_model
    before = _files(folder)
    win = make_window()
    panel = _open(win, qtbot, path)
    old = win.session.model
    assert old is not None and panel.model_path == folder
    _quick(panel)
    stages = []
    panel.progress.connect(lambda p: stages.append(p.stage))
    assert panel.train()
    qtbot.waitUntil(lambda: "textures" in stages, timeout=TIMEOUT_MS)
    qtbot.mouseClick(panel.cancel_button, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: not panel.running, timeout=TIMEOUT_MS)
    assert "saving" not in stages and "cancelled" in panel.stage_label.text()
    assert _files(folder) == before                      # byte for byte
    HierfaceModel.load(folder)
    assert win.session.model is old and win.last_error is None
    assert project_model_path(path) == folder and not _leftovers(path.parent)
    assert panel.train_button.isEnabled()


def test_a_failed_training_leaves_the_previous_model_as_it_was(make_window, qtbot, project_with_model, sample_truth):
    path, folder = project_with_model
    unconfirmed = load_project(path)
    unconfirmed = unconfirmed.with_frames({k: (sample_truth.points[k], "automatic", None)
                                           for k in range(unconfirmed.n_frames)})
    save_project(path, unconfirmed.with_model(folder))
    before = _files(folder)
    win = make_window()
    panel = _open(win, qtbot, path)
    old = win.session.model
    assert old is not None
    panel.form.confirmed_only.setChecked(True)           # no frame is confirmed: training refuses
    assert panel.train()
    qtbot.waitUntil(lambda: not panel.running, timeout=TIMEOUT_MS)
    assert win.last_error is not None and "cover only 0 of the" in win.last_error
    assert "failed" in panel.stage_label.text()
    assert _files(folder) == before
    assert win.session.model is old and not _leftovers(path.parent)


def test_a_folder_that_is_not_a_model_is_never_replaced(make_window, qtbot, project_file):
    folder = model_path_for(project_file)
    folder.mkdir()
    (folder / "notes.txt").write_text("the user's own file")
    win = make_window()
    panel = _open(win, qtbot, project_file)
    assert win.last_error is None and panel.model_path is None
    assert panel.train()
    qtbot.waitUntil(lambda: not panel.running, timeout=TIMEOUT_MS)
    assert win.last_error is not None and "not a hierface model" in win.last_error
    assert _files(folder) == {"notes.txt": b"the user's own file"} and not _leftovers(project_file.parent)
    assert project_model_path(project_file) is None and win.session.model is None


def _project_snapshot(win):
    s = win.session
    return s.path, s.modified, s.undo_stack.count(), s.project.landmarks.states, s.project.landmarks.points.copy()


def _same_project(win, snap, path):
    s = win.session
    assert s.project is not None and s.path == snap[0] == path
    assert s.modified == snap[1] is False and s.undo_stack.count() == snap[2]
    assert s.project.landmarks.states == snap[3]
    assert np.array_equal(s.project.landmarks.points, snap[4], equal_nan=True)


def test_a_corrupt_model_gives_a_message_and_the_project_as_it_was(make_window, qtbot, project_with_model):
    path, folder = project_with_model
    npz = folder / "arrays.npz"
    npz.write_bytes(npz.read_bytes()[: npz.stat().st_size // 2])
    before = _files(folder)
    win = make_window()
    panel = _open(win, qtbot, path)
    qtbot.waitUntil(lambda: win.last_error is not None, timeout=LOAD_TIMEOUT_MS)
    assert "without its model" in win.last_error and "corrupt or truncated" in win.last_error
    assert win.message_boxes and win.message_boxes[-1].text() == win.last_error
    snap = _project_snapshot(win)
    expected = load_project(path)
    assert snap[3] == expected.landmarks.states and np.array_equal(snap[4], expected.landmarks.points,
                                                                   equal_nan=True)
    assert win.session.model is None
    _same_project(win, snap, path)
    assert panel.model_path == folder and _files(folder) == before     # the project still names it, untouched
    assert panel.train_button.isEnabled()                                # training again is the way out


@pytest.mark.parametrize("damage, words", [
    ("unknown_group", "covers the group 'jaw68', which this template lacks"),
    ("small_root", "root node 'face' has 65 points, not the template's 82"),
])
def test_a_model_for_another_template_gives_a_message(make_window, qtbot, project_with_model, damage, words):
    path, folder = project_with_model
    manifest = json.loads((folder / "manifest.json").read_text())
    root = manifest["hierarchy"][0]
    if damage == "unknown_group":
        root["groups"] = ["jaw68" if g == "jaw" else g for g in root["groups"]]
    else:
        root["groups"] = [g for g in root["groups"] if g != "jaw"]
    (folder / "manifest.json").write_text(json.dumps(manifest))
    win = make_window()
    _open(win, qtbot, path)
    qtbot.waitUntil(lambda: win.last_error is not None, timeout=LOAD_TIMEOUT_MS)
    assert "trained for another landmark template" in win.last_error and words in win.last_error
    assert win.session.model is None
    _same_project(win, _project_snapshot(win), path)


def test_train_waits_for_a_saved_project(window, qtbot, sample_speaker, sample_truth, tmp_path):
    assert window.new_project_from(sample_speaker.video_path)
    panel = window.training.train_panel
    assert window.session.path is None
    assert not panel.train_button.isEnabled()
    tip = panel.train_button.toolTip()
    assert "save the project first" in tip and "Ctrl+S" in tip
    assert not panel.train() and not panel.running
    assert window.save_as(tmp_path / "fresh.hfproj")
    assert panel.train_button.isEnabled()
    # An unsaved change: training reads the saved project, so it waits for Ctrl+S again.
    assert window.session.edit_points(0, sample_truth.points[0], "Place the template")
    assert not panel.train_button.isEnabled() and "Ctrl+S" in panel.train_button.toolTip()
    assert window.save()
    assert panel.train_button.isEnabled()


def test_the_panel_says_why_train_is_off_and_save_and_train_does_both(make_window, qtbot, project_file,
                                                                      sample_truth):
    win = make_window()
    panel = _open(win, qtbot, project_file)
    win.tabs.setCurrentWidget(win.training)
    assert panel.train_button.isEnabled() and not panel.why_label.isVisible()
    assert not panel.save_train_button.isVisible()
    # an edit: Train waits for a save, and the panel says so in words, with the save one click away
    assert win.session.edit_points(5, sample_truth.points[5] + 2.0, "Move")
    assert not panel.train_button.isEnabled()
    assert panel.why_label.isVisible() and "save the project first" in panel.why_label.text()
    assert panel.save_train_button.isVisible() and panel.save_train_button.isEnabled()
    _quick(panel)
    before = project_file.read_bytes()
    panel.save_train_button.click()
    assert not win.session.modified and project_file.read_bytes() != before        # saved...
    assert panel.running and not panel.why_label.isVisible()                       # ...and training
    assert not panel.save_train_button.isVisible()
    panel.cancel()                  # a whole training from the GUI is tested above; this one only had to start
    qtbot.waitUntil(lambda: not panel.running, timeout=120000)


def test_save_and_train_trains_nothing_when_the_save_is_refused(make_window, qtbot, sample_speaker, sample_truth):
    win = make_window()
    assert win.new_project_from(sample_speaker.video_path)
    panel = win.training.train_panel
    win.tabs.setCurrentWidget(win.training)
    assert panel.save_train_button.isVisible() and "save the project first" in panel.why_label.text()
    win._menu_save_as = lambda: False                           # the user cancels the Save As dialog
    panel.save_train_button.click()
    assert not panel.running and win.session.path is None and panel.save_train_button.isVisible()
