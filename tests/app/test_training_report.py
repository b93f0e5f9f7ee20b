"""The Training tab's Report view with real widgets: evaluate on a clip, cross-validate, open and save reports."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil

import numpy as np
import pytest
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QApplication, QFileDialog

from app.training.report_jobs import landmarks_beside
from app.training.report_view import EMPTY_NO_REPORT
from hierface_core.errors import InputFileError, OutputError, ReportError
from hierface_core.evaluation.evaluate import evaluate_video
from hierface_core.evaluation.report import model_report_folder, read_report, write_report
from hierface_core.evaluation.report_text import figures_table, fmt
from hierface_core.evaluation.targets import TARGETS
from hierface_core.files.outputs import is_report_folder
from hierface_core.files.store import TMP_PREFIX
from hierface_core.progress import run
from hierface_core.speech_appearance.model import HierfaceModel

WORKER_TIMEOUT_MS = 120_000


@pytest.fixture(scope="module")
def sample_model(trained_sample):
    return HierfaceModel.load(trained_sample)


def _report_tab(win):
    rv = win.training.report_view
    win.tabs.setCurrentWidget(win.training)
    win.training.views.setCurrentWidget(rv)
    QApplication.processEvents()
    return rv


@pytest.fixture
def training(make_window, sample_speaker, sample_model):
    """A window on the sample speaker's video (an unsaved project: its model has no folder), its model shown."""
    win = make_window()
    assert win.open_path(sample_speaker.video_path)
    win.session.set_model(sample_model)
    return win


@pytest.fixture
def project(sample_speaker, sample_truth, trained_sample, tmp_path):
    """A saved project on the sample speaker with its exact landmarks, and its model folder beside it."""
    from hierface_core.files.project import model_path_for, new_project, record_model, save_project

    path = tmp_path / "talk.hfproj"
    save_project(path, new_project(sample_speaker.video_path).with_landmarks(sample_truth))
    folder = model_path_for(path)
    shutil.copytree(trained_sample, folder)
    record_model(path, folder)
    return path


@pytest.fixture
def project_window(make_window, project, qtbot):
    win = make_window()
    assert win.open_project(project)
    qtbot.waitUntil(lambda: win.session.model is not None, timeout=WORKER_TIMEOUT_MS)
    return win


def test_a_project_beside_a_damaged_report_and_an_edited_model_record_opens(make_window, project, qtbot):
    """A good project beside a damaged NAME.model.report, and a model whose record (info) was edited, raised
    uncaught in the Report view, the Summary view and the Train panel. The project opens, the report is left
    aside with one message, and the model is shown with what its record still says."""
    from hierface_core.files.outputs import REPORT_FORMAT
    from hierface_core.files.project import model_path_for

    folder = model_path_for(project)
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["info"]["nodes"]["mouth"] = 5                           # a node's entry that is no object
    manifest["info"]["config"]["kernel"] = {"taper": float("nan")}   # NaN, which a report could not hold
    (folder / "manifest.json").write_text(json.dumps(manifest))
    kept = model_report_folder(folder)
    kept.mkdir()
    (kept / "report.json").write_text(json.dumps({
        "format": REPORT_FORMAT, "version": 1, "kind": "video",
        "series": {"opening": {"hierface": [0.1, 0.2, 0.3], "person": [0.1, float("nan")]}}}))
    win = make_window()
    statuses = []
    win.training.report_view.status.connect(statuses.append)
    assert win.open_project(project)
    qtbot.waitUntil(lambda: win.session.model is not None, timeout=WORKER_TIMEOUT_MS)
    rv = win.training.report_view
    assert rv.doc is None and rv.hint.text() == EMPTY_NO_REPORT
    said = [m for m in statuses if kept.name in m]
    assert len(said) == 1 and "cannot be read" in said[0] and "NaN" in said[0] and "\n" not in said[0]
    assert "mouth k=?" in win.training.train_panel.model_label.text()
    assert any(label == "node face" for label, _ in win.training.summary_view.rows)
    assert win.session.model.info["config"]["kernel"]["taper"] is None
    json.dumps(win.session.model.info, allow_nan=False)


def _record(view):
    """Lists filled by the view's error and status signals."""
    errors, statuses = [], []
    view.error.connect(errors.append)
    view.status.connect(statuses.append)
    return errors, statuses


def _wait(qtbot, view) -> None:
    qtbot.waitUntil(lambda: not view.running, timeout=WORKER_TIMEOUT_MS)


def _column(table, header: str) -> int:
    for j in range(table.columnCount()):
        if table.horizontalHeaderItem(j).text().replace("\n", " ") == header:
            return j
    raise KeyError(header)


def _row(table, label: str) -> int:
    for i in range(table.rowCount()):
        if table.item(i, 0).text() == label:
            return i
    raise KeyError(label)


def _short_grid(win) -> None:
    """A short k grid on the training form: each cross-validation model trains in a few seconds."""
    for key, value in {"clusters.k_min": 5, "clusters.k_max": 10, "clusters.n_starts": 1}.items():
        win.training.train_panel.form.fields[key].setValue(value)


# ---------------------------------------------------------------------------------------------- a clip
def test_evaluate_on_a_clip_fills_the_table_and_draws_the_opening(training, sample_test_clip, monkeypatch, qtbot):
    rv = _report_tab(training)
    errors, statuses = _record(rv)
    assert rv.hint.isVisible() and rv.hint.text() == EMPTY_NO_REPORT and rv.doc is None
    assert not rv.save_button.isEnabled() and not rv.cancel_button.isEnabled()
    # the clip's landmarks lie beside it: it is scored against them
    assert landmarks_beside(sample_test_clip.video_path) == sample_test_clip.landmarks_path
    monkeypatch.setattr(QFileDialog, "getOpenFileName",
                        lambda *a, **k: (str(sample_test_clip.video_path), "Video or sound"))
    rv.evaluate_button.click()
    assert rv.running and rv.cancel_button.isEnabled() and not rv.evaluate_button.isEnabled()
    assert any("against clip.landmarks.json" in s for s in statuses)
    _wait(qtbot, rv)
    assert errors == []
    doc = rv.doc
    assert doc is not None and doc["kind"] == "video" and rv.scroll.isVisible() and not rv.hint.isVisible()
    t = rv.table
    # hierface first, the baselines after it; bold marks each column's best value, whichever row holds it
    assert t.item(0, 0).text() == "hierface"
    _assert_bold_is_each_columns_best(t, doc)
    labels = [t.item(i, 0).text() for i in range(t.rowCount())]
    assert labels[1:] == [f"{m} (baseline)" for m in doc["methods"] if m != "hierface"]
    assert "ridge (baseline)" in labels
    headers = [t.horizontalHeaderItem(j).text() for j in range(t.columnCount())]
    assert headers == ["method", "r_open", "lip error", "point error", "lip point error", "opening amplitude"]
    r = doc["methods"]["hierface"]["r_open"]
    c = _column(t, "r_open")
    assert t.item(0, c).text() == fmt(r, "r_open") == f"{r:.3f}"
    # a target applies: the cell says whether it is met, with the target in its tooltip
    assert t.item(0, c).data(Qt.ItemDataRole.UserRole) == TARGETS["r_open"].met(r)
    assert TARGETS["r_open"].text in t.item(0, c).toolTip()
    a = _column(t, "opening amplitude")
    amp = doc["methods"]["hierface"]["opening_amplitude"]
    assert t.item(0, a).data(Qt.ItemDataRole.UserRole) == TARGETS["opening_amplitude"].met(amp)
    # no target for the errors; null is "-"
    assert t.item(0, _column(t, "lip error")).data(Qt.ItemDataRole.UserRole) is None
    assert doc["methods"]["mean shape"]["r_open"] is None
    assert t.item(_row(t, "mean shape (baseline)"), c).text() == "-"
    assert t.item(_row(t, "loudness (baseline)"), _column(t, "lip error")).text() == "-"
    assert "hierface r_open" in rv.headline_label.text() and "best baseline" in rv.headline_label.text()
    # the opening: one point per frame of the clip, the person dashed
    n = sample_test_clip.n_frames
    x, y = rv.opening_curves["hierface"].getData()
    assert len(x) == len(y) == n and x[0] == 0 and x[-1] == n - 1
    np.testing.assert_allclose(y, np.array(doc["series"]["opening"]["hierface"], dtype=float))
    assert rv.opening_curves["person"].opts["pen"].style() == Qt.PenStyle.DashLine
    assert "ridge" in rv.opening_curves
    # the texture modes (Figs 9-10) of the mouth first, in s.d. units; the A/V correlation by lag
    assert rv.modes_panel.isVisible() and rv.node_box.currentData() == "mouth"
    tr = doc["series"]["texture_modes"]["mouth"]
    _, h = rv.mode_curves["hierface"].getData()
    np.testing.assert_allclose(h, np.array(tr["hierface"][0], dtype=float) / tr["sd"][0])
    rv.mode_box.setCurrentIndex(1)
    _, h = rv.mode_curves["hierface"].getData()
    np.testing.assert_allclose(h, np.array(tr["hierface"][1], dtype=float) / tr["sd"][1])
    assert rv.av_panel.isVisible() and set(rv.av_curves) == {"hierface", "person"}
    assert not rv.folds_plot.isVisible()
    # rendered: the contact sheet, from the report just computed
    assert rv.contact_sheet is not None and rv.sheet_box.isVisible()
    assert rv.contact_sheet.width() > 100 and not rv.sheet_label.pixmap().isNull()
    assert "sharpness" in rv.figures_label.text() and "A/V offset" in rv.figures_label.text()
    # the model has no folder: nothing kept, and the user is told
    assert rv.folder is None and "not saved" in rv.title_label.text()
    assert any("Save report" in s for s in statuses)
    assert rv.save_button.isEnabled()


def test_a_report_is_kept_beside_the_model_and_shown_for_that_model_only(training, sample_model, trained_sample,
                                                                         sample_test_clip, tmp_path, qtbot):
    rv = _report_tab(training)
    errors, statuses = _record(rv)
    s = training.session
    folder = tmp_path / "talk.model"
    shutil.copytree(trained_sample, folder)
    s.set_model_folder(folder)
    s.set_model(sample_model)
    assert rv.doc is None and rv.hint.text() == EMPTY_NO_REPORT
    rv.render_box.setChecked(False)
    assert rv.evaluate_clip(sample_test_clip.video_path)
    _wait(qtbot, rv)
    assert errors == []
    kept = model_report_folder(folder)
    assert kept == tmp_path / "talk.model.report" and is_report_folder(kept)
    assert rv.folder == kept and any(str(kept) in m for m in statuses)
    r = read_report(kept).methods["hierface"]["r_open"]
    assert r == pytest.approx(rv.doc["methods"]["hierface"]["r_open"])
    # another model and back: the report comes back from its folder
    s.set_model(None)
    assert rv.doc is None and rv.hint.isVisible()
    s.set_model(sample_model)
    assert rv.doc is not None and rv.folder == kept and rv.scroll.isVisible()
    assert rv.table.item(0, _column(rv.table, "r_open")).text() == fmt(r, "r_open")
    # a model of another training (retrained into the same folder): not its report
    other = dataclasses.replace(sample_model, info={**sample_model.info, "created": "2001-01-01T00:00:00Z"})
    s.set_model(other)
    assert rv.doc is None and rv.hint.text() == EMPTY_NO_REPORT
    # a folder hierface did not write where the report would go: the report is shown, nothing is written there
    foreign_model = tmp_path / "mine.model"
    shutil.copytree(trained_sample, foreign_model)
    foreign = model_report_folder(foreign_model)
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    s.set_model_folder(foreign_model)
    s.set_model(sample_model)
    assert rv.doc is None
    statuses.clear()
    assert rv.evaluate_clip(sample_test_clip.video_path)
    _wait(qtbot, rv)
    assert errors == [] and rv.doc is not None and rv.folder is None
    assert os.listdir(foreign) == ["notes.txt"] and (foreign / "notes.txt").read_text() == "keep me"
    assert any("did not write" in m and "nothing was saved" in m for m in statuses)


# ---------------------------------------------------------------------------------------------- cross-validation
def test_cross_validation_draws_a_bar_per_fold_and_row(project_window, sample_speaker, qtbot):
    win = project_window
    rv = _report_tab(win)
    errors, statuses = _record(rv)
    _short_grid(win)
    rv.folds_spin.setValue(2)
    rv.seeds_spin.setValue(1)
    rv.render_box.setChecked(False)
    assert "2 folds x 1 seeds = 2 models" in rv.cv_button.toolTip()
    rv.cv_button.click()
    assert rv.running
    assert any("trains 2 folds x 1 seeds = 2 models" in m for m in statuses)
    messages = []
    rv._job.signals.progress.connect(lambda p: messages.append(p.message))
    _wait(qtbot, rv)
    assert errors == []
    assert any(m.startswith("fold 2/2, hierface, seed 0") for m in messages)   # the fold and seed in the progress
    doc = rv.doc
    assert doc["kind"] == "cross-validation" and doc["n_folds"] == 2 and doc["seeds"] == [0]
    assert doc["configs"]["hierface"]["clusters"]["k_max"] == 10           # the training form's settings
    table = doc["table"]
    rows = [r for r in doc["option_sets"] + doc["baselines"]
            if any(v is not None for v in (table[r].get("r_open") or {}).get("per_fold", []))]
    assert rows[0] == "hierface" and "ridge" in rows and "mean shape" not in rows   # a still mouth has no r
    assert rv.folds_plot.isVisible() and list(rv.bar_items) == rows
    assert sum(len(b.opts["height"]) for b in rv.bar_items.values()) == 2 * len(rows)
    for r in rows:
        np.testing.assert_allclose(rv.bar_items[r].opts["height"], table[r]["r_open"]["per_fold"])
    # the table: option set first, then every baseline
    t = rv.table
    assert t.item(0, 0).text() == "hierface"
    assert [t.item(i, 0).text() for i in range(1, t.rowCount())] == [f"{b} (baseline)" for b in doc["baselines"]]
    c = _column(t, "r_open mean")
    mean = table["hierface"]["r_open"]["mean"]
    assert t.item(0, c).text() == fmt(mean, "r_open")
    assert t.item(0, c).data(Qt.ItemDataRole.UserRole) == TARGETS["r_open"].met(mean)
    w = _column(t, "r_open worst fold")
    assert t.item(0, w).data(Qt.ItemDataRole.UserRole) == TARGETS["r_open_worst"].met(
        table["hierface"]["r_open"]["worst"])
    assert "per fold" in t.item(0, c).toolTip()
    # not rendered: no sharpness or seam columns, and the list says so
    assert "mouth sharpness" not in [t.horizontalHeaderItem(j).text().replace("\n", " ")
                                     for j in range(t.columnCount())]
    assert "not measured" in rv.figures_label.text()
    # the held-out opening over the whole video; no texture modes in a cross-validation
    x, _ = rv.opening_curves["hierface"].getData()
    assert len(x) == sample_speaker.n_frames
    assert not rv.modes_panel.isVisible()
    # a cross-validation does not depend on the model: another model keeps it on screen
    win.session.set_model(win.session.model)
    assert rv.doc is doc


def test_cancel_stops_the_work_and_writes_nothing(project_window, project, sample_test_clip, qtbot):
    from hierface_core.files.project import model_path_for

    win = project_window
    rv = _report_tab(win)
    errors, statuses = _record(rv)
    folder = model_path_for(project)
    assert rv.model_folder == folder and rv.doc is None
    before = sorted(os.listdir(project.parent))
    rv.folds_spin.setValue(2)
    rv.seeds_spin.setValue(1)
    rv.render_box.setChecked(False)
    assert rv.cross_validate()
    qtbot.waitUntil(lambda: rv.last_progress is not None and "fold 1/2" in rv.last_progress.message,
                    timeout=WORKER_TIMEOUT_MS)
    job = rv._job
    rv.cancel_button.click()
    _wait(qtbot, rv)
    assert job.wait(1)
    assert errors == [] and rv.doc is None and rv.hint.isVisible()
    assert "cancelled" in rv.stage_label.text() and any("cancelled" in m for m in statuses)
    # an evaluation of the model (which would be kept beside it) cancelled at once: no report folder either
    assert rv.evaluate_clip(sample_test_clip.video_path)
    rv.cancel()
    _wait(qtbot, rv)
    assert errors == [] and rv.doc is None
    assert not model_report_folder(folder).exists()
    after = sorted(os.listdir(project.parent))
    assert set(after) - set(before) <= {"recovery"}            # (the window's own recovery folder)
    assert not [n for n in after if n.startswith(TMP_PREFIX)]


# ---------------------------------------------------------------------------------------------- open and save
@pytest.fixture(scope="module")
def written_report(sample_model, sample_test_clip, tmp_path_factory):
    out = tmp_path_factory.mktemp("reports") / "clip.report"
    rep = run(evaluate_video(sample_model, sample_test_clip.video_path, sample_test_clip.landmarks_path,
                             render=False))
    write_report(rep, out)
    return out


def test_open_report_of_a_damaged_folder_is_an_error_and_keeps_the_report_shown(training, written_report, tmp_path,
                                                                                monkeypatch):
    rv = _report_tab(training)
    errors, _ = _record(rv)
    chosen = {}
    monkeypatch.setattr(QFileDialog, "getExistingDirectory", lambda *a, **k: str(chosen["path"]))
    chosen["path"] = written_report
    rv.open_button.click()
    assert errors == [] and rv.folder == written_report
    shown = rv.doc
    r_text = rv.table.item(0, 1).text()
    assert r_text == fmt(read_report(written_report).methods["hierface"]["r_open"], "r_open")
    assert rv.contact_sheet is None and not rv.sheet_box.isVisible()      # not rendered: no contact sheet
    # cut short
    bad = tmp_path / "bad.report"
    bad.mkdir()
    (bad / "report.json").write_text(written_report.joinpath("report.json").read_text()[:500])
    chosen["path"] = bad
    rv.open_button.click()
    assert len(errors) == 1 and isinstance(errors[0], ReportError)
    assert rv.doc is shown and rv.folder == written_report and rv.table.item(0, 1).text() == r_text
    # a hierface report header over contents that are not a report's
    doc = json.loads(written_report.joinpath("report.json").read_text())
    doc["methods"] = "nonsense"
    (bad / "report.json").write_text(json.dumps(doc))
    rv.open_button.click()
    assert len(errors) == 2 and isinstance(errors[1], ReportError) and "damaged" in str(errors[1])
    assert rv.doc is shown and rv.folder == written_report and rv.table.item(0, 1).text() == r_text
    assert rv.opening_curves and rv.scroll.isVisible()
    # not a report at all
    chosen["path"] = tmp_path
    rv.open_button.click()
    assert len(errors) == 3 and isinstance(errors[2], InputFileError) and rv.doc is shown


def test_save_report_never_replaces_a_foreign_folder(training, written_report, tmp_path, monkeypatch, qtbot):
    rv = _report_tab(training)
    errors, statuses = _record(rv)
    assert rv.open_report(written_report)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    target = {}
    monkeypatch.setattr(QFileDialog, "getSaveFileName", lambda *a, **k: (str(target["path"]), ""))
    target["path"] = mine
    rv.save_button.click()
    _wait(qtbot, rv)
    assert len(errors) == 1 and isinstance(errors[0], OutputError)
    assert os.listdir(mine) == ["notes.txt"] and (mine / "notes.txt").read_text() == "keep me"
    assert rv.folder == written_report
    # a new folder: the report shown, written whole
    target["path"] = tmp_path / "copy.report"
    rv.save_button.click()
    _wait(qtbot, rv)
    assert len(errors) == 1 and is_report_folder(tmp_path / "copy.report")
    assert read_report(tmp_path / "copy.report").methods == read_report(written_report).methods
    assert rv.folder == tmp_path / "copy.report" and any("saved the report" in m for m in statuses)
    assert not [n for n in os.listdir(tmp_path) if n.startswith(TMP_PREFIX)]


# ---------------------------------------------------------------------------------------------- the table alone
def test_table_targets_follow_the_kind_of_report():
    doc = {"kind": "other-speaker",
           "methods": {"nearest frame (cmvn)": {"r_open": 0.6, "opening_amplitude": None},
                       "hierface": {"r_open": 0.56, "opening_amplitude": 1.3}}}
    keys, headers, rows = figures_table(doc)
    assert keys == ["r_open", "opening_amplitude"] and headers == ["r_open", "opening amplitude"]
    assert [r.label for r in rows] == ["hierface", "nearest frame (cmvn)"] and rows[0].main
    r, amp = rows[0].cells
    assert r.target.key == "r_open_other" and r.met is True          # 0.56 meets another speaker's 0.55
    assert amp.met is False and "0.8-1.2" in amp.tip
    assert rows[1].cells[1].text == "-" and rows[1].cells[1].met is None
    doc["kind"] = "video"
    assert figures_table(doc)[2][0].cells[0].met is False          # the same speaker's target is 0.65
    assert fmt(None) == "-" and fmt(float("nan")) == "-" and fmt(0.80123, "r_open") == "0.801"
    assert fmt(0.02412, "lip_error") == "0.0241" and fmt(1) == "+1" and fmt(0) == "0"


def _assert_bold_is_each_columns_best(t, doc) -> None:
    """In every column with a direction, the bold cells are exactly those with its best value."""
    from hierface_core.evaluation.report_text import BETTER, CLIP_COLUMNS

    names = [t.item(i, 0).text().removesuffix(" (baseline)") for i in range(t.rowCount())]
    header_key = {h: k for k, h in CLIP_COLUMNS}
    checked = 0
    for j in range(1, t.columnCount()):
        key = header_key[t.horizontalHeaderItem(j).text()]
        values = {i: (doc["methods"][n] or {}).get(key) for i, n in enumerate(names)}
        values = {i: v for i, v in values.items() if isinstance(v, (int, float))}
        if key not in BETTER or len(values) < 2:
            continue
        score = {"higher": lambda v: -v, "lower": lambda v: v, "one": lambda v: abs(v - 1)}[BETTER[key]]
        top = min(score(v) for v in values.values())
        best = {i for i, v in values.items() if score(v) <= top + 1e-12}
        assert {i for i in range(t.rowCount()) if t.item(i, j).font().bold()} == best, key
        checked += 1
    assert checked >= 3


def test_bold_goes_to_the_best_value_not_to_hierfaces_row():
    from hierface_core.evaluation.report_text import Cell, Row, best_rows

    def row(name, *values):
        return Row(name, name == "hierface", tuple(Cell(f"{v}", v) for v in values))

    rows = [row("hierface", 0.5, 0.0626, 0.7), row("ridge", 0.6, 0.05, 1.1), row("mean shape", None, 0.07, 0.0)]
    assert best_rows(rows, 0, "r_open") == {1}                 # higher is better
    assert best_rows(rows, 1, "point_error") == {1}            # lower is better: not hierface's 0.0626
    assert best_rows(rows, 2, "opening_amplitude") == {1}      # nearest 1 (1.1 beats 0.7)
    assert best_rows(rows[:1], 0, "r_open") == set()           # one value: nothing to compare
    assert best_rows(rows, 0, "av_offset") == set()            # no direction
