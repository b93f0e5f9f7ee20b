"""The Training tab's views with real widgets : modes (Fig 4), clusters (Fig 3), speech (Fig 11), summary."""

from __future__ import annotations

import copy
import dataclasses
import shutil
import time

import cv2
import numpy as np
import pytest
import soundfile as sf
from PySide6.QtCore import QEvent, QPoint, QPointF, Qt
from PySide6.QtGui import QMouseEvent
from PySide6.QtTest import QTest
from PySide6.QtWidgets import QApplication, QFileDialog

from hierface_core.appearance.instance import NodeInstance, modes
from hierface_core.files.audio import load_audio
from hierface_core.files.video import read_frame
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.speech_appearance.summary import k_selection

WORKER_TIMEOUT_MS = 60_000


@pytest.fixture(scope="session")
def sample_model(trained_sample):
    return HierfaceModel.load(trained_sample)


@pytest.fixture
def training(make_window, sample_speaker, sample_model, qtbot):
    """A window on the sample speaker's video with its model shown, the Training tab current."""
    win = make_window()
    assert win.open_path(sample_speaker.video_path)
    win.session.set_model(sample_model)
    win.tabs.setCurrentWidget(win.training)
    QApplication.processEvents()
    return win


def _show(win, view) -> None:
    win.training.views.setCurrentWidget(view)
    QApplication.processEvents()


def _displayed(view) -> np.ndarray:
    """The array in the mode view's ImageItem (what is painted)."""
    return np.asarray(view.canvas.image.image)


def _move(widget, pos: QPoint, buttons) -> None:
    ev = QMouseEvent(QEvent.Type.MouseMove, QPointF(pos), QPointF(widget.mapToGlobal(pos)), Qt.MouseButton.NoButton,
                     buttons, Qt.KeyboardModifier.NoModifier)
    QApplication.sendEvent(widget, ev)


def test_a_view_is_built_when_first_shown_and_shows_the_model_set_before(make_window, sample_model, qtbot):
    """The Training tab's views cost a window nothing until they are looked at; a view built late shows the
    model the session had before, and from then on follows it."""
    from app.training.cluster_view import ClusterView
    from app.training.mode_view import ModeView
    from app.training.workspace import VIEWS

    win = make_window()
    tr = win.training
    classes = [type(tr.views.widget(i)).__name__ for i in range(tr.views.count())]
    assert classes == ["QWidget"] * len(VIEWS)                   # placeholders: nothing built yet
    assert [tr.views.tabText(i) for i in range(tr.views.count())] == [v[1] for v in VIEWS]
    win.session.set_model(sample_model)
    win.tabs.setCurrentWidget(tr)                                 # the tab opens on its first view
    QApplication.processEvents()
    top = tr.views.widget(0)
    assert isinstance(top, ModeView) and top.model is sample_model and top.isVisible()
    assert type(tr.views.widget(1)).__name__ == "QWidget"
    tr.views.setCurrentIndex(1)                                   # a click on the Clusters tab
    QApplication.processEvents()
    clusters = tr.views.widget(1)
    assert isinstance(clusters, ClusterView) and clusters.isVisible() and tr.views.currentIndex() == 1
    assert clusters.model is sample_model and tr.cluster_view is clusters     # built once
    win.session.set_model(None)
    assert top.model is None and clusters.model is None          # built views follow the session
    assert type(tr.views.widget(4)).__name__ == "QWidget"         # the Report view was never needed
    assert tr.shutdown(1000)


# ---------------------------------------------------------------------------------------------- modes
def test_mode_slider_drag_redraws_while_it_moves_and_reset_restores_the_mean(training, sample_model, qtbot):
    mv = training.training.mode_view
    _show(training, mv)
    assert mv.kind == "appearance" and mv.node_name == "face"
    m = modes(sample_model.nodes["face"], "appearance")
    assert len(mv.sliders) == min(8, m.n_modes)
    mean = NodeInstance(sample_model.nodes["face"], 512).render("appearance", None)
    np.testing.assert_array_equal(mv.shown, mean)
    np.testing.assert_array_equal(_displayed(mv), mean)
    # the variance each mode explains is beside its slider
    texts = [w.text() for row in mv._rows[1:] for w in row[3:]]
    assert texts[0] == f"{100 * m.explained[0]:.1f}%"

    # a real drag of the first slider's handle: the picture changes before the button is released
    s = mv.sliders[0]
    y = s.height() // 2
    x0 = round(s.value_x(0))
    QTest.mousePress(s, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, QPoint(x0, y))
    seen = []
    for dx in (10, 25, 40):
        time.sleep(0.005)
        _move(s, QPoint(x0 + dx, y), Qt.MouseButton.LeftButton)
        QApplication.processEvents()
        seen.append((s.value(), _displayed(mv).copy()))
    assert s.isSliderDown()
    assert seen[-1][0] > 0
    assert not np.array_equal(seen[-1][1], mean)
    assert not np.array_equal(seen[0][1], seen[-1][1])        # every step drew
    expect = NodeInstance(sample_model.nodes["face"], 512).render("appearance", mv.params())
    np.testing.assert_array_equal(_displayed(mv), expect)
    QTest.mouseRelease(s, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, QPoint(x0 + 40, y))
    assert mv.sliders[0].sd > 0 and mv._value_labels[0].text() == f"{mv.sliders[0].sd:+.2f} s.d."

    # the arrow keys move the focused slider, R resets everything
    mv.sliders[1].setFocus()
    QTest.keyClick(mv.sliders[1], Qt.Key.Key_Left)
    assert mv.sliders[1].sd == pytest.approx(-0.1)
    QTest.keyClick(mv.sliders[1], Qt.Key.Key_R)
    assert all(sl.value() == 0 for sl in mv.sliders)
    np.testing.assert_array_equal(_displayed(mv), mean)
    # and the Reset button
    mv.sliders[2].setValue(150)
    assert not np.array_equal(_displayed(mv), mean)
    mv.reset_button.click()
    np.testing.assert_array_equal(_displayed(mv), mean)


def test_mode_view_kinds_and_nodes(training, sample_model):
    mv = training.training.mode_view
    _show(training, mv)
    for node in ("face", "mouth"):
        mv.set_node(node)
        for kind in ("shape", "texture", "appearance"):
            mv.set_kind(kind)
            m = modes(sample_model.nodes[node], kind)
            assert len(mv.sliders) == min(8, m.n_modes)        # fewer when the model has fewer
            mv.sliders[0].setValue(-250)
            ref = NodeInstance(sample_model.nodes[node], 512)
            p = np.zeros(m.n_modes)
            p[0] = -2.5 * m.std[0]
            np.testing.assert_array_equal(_displayed(mv), ref.render(kind, p))
    assert modes(sample_model.nodes["mouth"], "shape").n_modes < 8
    # the +-2 s.d. marks sit where the slider's handle is at +-2 s.d.
    s = mv.sliders[0]
    assert s.value_x(-200) < s.value_x(0) < s.value_x(200)
    training.session.set_model(None)
    assert mv.sliders == [] and mv.hint.isVisible()


def test_fig4_pair_shown_and_exported_as_png(training, sample_model, tmp_path, monkeypatch):
    mv = training.training.mode_view
    _show(training, mv)
    mv.set_node("mouth")
    mv.sliders[1].setValue(30)                 # the pair follows the last slider moved
    assert mv.pair_mode_index == 1
    mv.pair_mode.setCurrentIndex(0)
    mv.pair_button.click()
    assert mv.pair is not None
    shown = np.asarray(mv.pair_view.image.image)
    assert shown.shape == (512, 2 * 512 + 8)
    out = tmp_path / "fig4.png"
    monkeypatch.setattr(QFileDialog, "getSaveFileName", lambda *a, **k: (str(out), "PNG images (*.png)"))
    mv.export_button.click()
    img = cv2.imread(str(out), cv2.IMREAD_UNCHANGED)
    assert img is not None and img.dtype == np.uint8 and img.shape == (512, 2 * 512 + 8)
    left, gap, right = img[:, :512], img[:, 512:520], img[:, 520:]
    assert (gap == 255).all()
    assert not np.array_equal(left, right)
    plus, minus = NodeInstance(sample_model.nodes["mouth"], 512).mode_pair("appearance", 0, (2.0, -2.0))
    np.testing.assert_array_equal(left, plus)                  # the paper's Fig 4: + on the left
    np.testing.assert_array_equal(right, minus)
    np.testing.assert_array_equal(shown, img)
    # a folder is not a file: an error for the user, nothing written
    errors = []
    mv.error.connect(errors.append)
    (tmp_path / "dir.png").mkdir()
    assert not mv.export_pair(tmp_path / "dir.png")
    assert errors and "folder" in str(errors[0])
    # its own earlier export is replaced; a picture hierface did not write is not (the dialog's "replace?"
    # was all that stood between an export and a user's photo)
    assert mv.export_pair(out)
    photo = tmp_path / "holiday.png"
    photo.write_bytes(cv2.imencode(".png", np.full((4, 4, 3), 7, np.uint8))[1].tobytes())
    before = photo.read_bytes()
    assert not mv.export_pair(photo) and photo.read_bytes() == before
    assert "not written by hierface" in str(errors[-1])


# ---------------------------------------------------------------------------------------------- clusters
def _isolated_point(plot, xy: np.ndarray) -> int:
    """Index of the point farthest (on screen) from its nearest neighbour."""
    vb = plot.getPlotItem().vb
    screen = np.array([[p.x(), p.y()] for p in (plot.mapFromScene(vb.mapViewToScene(QPointF(*map(float, q))))
                                                for q in xy)])
    d = np.linalg.norm(screen[:, None] - screen[None], axis=2)
    np.fill_diagonal(d, np.inf)
    return int(np.argmax(d.min(1))), screen


def test_click_a_scatter_point_shows_its_frame_and_cluster(training, sample_model, sample_speaker, qtbot):
    # training frames that are not video frames 0..n-1 in order (as after --frames or skipped frames)
    model = dataclasses.replace(sample_model, train_frames=sample_model.train_frames[::-1].copy())
    training.session.set_model(model)
    sample_model = model
    cv = training.training.cluster_view
    _show(training, cv)
    assert cv.node_name == "mouth"                              # the paper's Fig 3 is of the mouth
    node = sample_model.nodes["mouth"]
    labels = node.clusters.labels(node.train_params)
    np.testing.assert_array_equal(cv.labels, labels)
    assert len(np.unique(cv.labels)) == node.clusters.k
    # colours by cluster: points of one cluster share a brush, two clusters differ
    brushes = [b.color().name() for b in cv.scatter.data["brush"]]
    by = {}
    for b, lab in zip(brushes, labels):
        by.setdefault(lab, set()).add(b)
    assert all(len(v) == 1 for v in by.values()) and len({next(iter(v)) for v in by.values()}) == node.clusters.k
    assert "Cluster" in cv.key.text()
    qtbot.wait(50)
    i, screen = _isolated_point(cv.scatter_plot, node.train_params[:, :2])
    pos = QPoint(int(round(screen[i, 0])), int(round(screen[i, 1])))
    QTest.mouseClick(cv.scatter_plot.viewport(), Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, pos)
    assert cv.selected == i
    vf = int(sample_model.train_frames[i])
    assert vf != i
    qtbot.waitUntil(lambda: cv.shown_frame == vf, timeout=WORKER_TIMEOUT_MS)
    thumb = np.asarray(cv.thumb.image.image)
    frame = read_frame(sample_speaker.video_path, vf)
    assert thumb.shape == frame.shape                            # 256x256: no downscale needed
    np.testing.assert_array_equal(thumb, frame[..., ::-1])
    assert f"Video frame {vf}" in cv.frame_text.text()
    # one numbering, from 0 with the last index beside it (app/numbering.py), for frames and clusters alike
    assert f"training frame {i} / {len(labels) - 1}" in cv.frame_text.text()
    assert f"Cluster {labels[i]} / {node.clusters.k - 1}," in cv.frame_text.text()
    assert " of " not in cv.frame_text.text()
    # another pair of modes moves the points and the marker
    cv.set_axes(2, 0)
    np.testing.assert_allclose(cv.scatter.data["x"], node.train_params[:, 2])
    np.testing.assert_allclose(cv.marker.data["x"], [node.train_params[i, 2]])
    # Show in editor: the editor, at that frame
    assert cv.editor_button.isEnabled()
    cv.editor_button.click()
    assert training.tabs.currentWidget() is training.editor
    assert training.session.current_frame == vf


def test_k_selection_plot_one_curve_per_start_and_the_chosen_k(training, sample_model):
    cv = training.training.cluster_view
    _show(training, cv)
    for name in ("face", "mouth"):
        cv.set_node(name)
        info = sample_model.info["nodes"][name]
        ks, errors = k_selection(info)
        n_starts = sample_model.info["config"]["clusters"]["n_starts"]
        assert n_starts > 1 and all(len(e) == n_starts for e in errors)
        assert len(cv.k_curves) == n_starts
        for s, curve in enumerate(cv.k_curves):
            x, y = curve.getData()
            np.testing.assert_array_equal(x, ks)
            np.testing.assert_allclose(y, [e[s] for e in errors])
        assert cv.k_line.isVisible() and cv.k_line.value() == info["k"]
        assert f"chosen k = {info['k']}" in cv.k_line.label.toPlainText()
        np.testing.assert_allclose(cv.k_best.data["x"], [info["k"]])
        np.testing.assert_allclose(cv.k_best.data["y"], [min(errors[ks.index(info["k"])])])


def _with_k(model, node: str, k: int):
    info = copy.deepcopy(model.info)
    info["nodes"][node]["k"] = k
    return dataclasses.replace(model, info=info)


def test_grid_edge_note_shown_only_when_k_is_at_an_end(training, sample_model):
    cv = training.training.cluster_view
    s = training.session
    ks, _ = k_selection(sample_model.info["nodes"]["mouth"])
    for k, word in ((ks[0], "smallest"), (ks[-1], "largest"), (ks[len(ks) // 2], None)):
        s.set_model(_with_k(sample_model, "mouth", k))
        _show(training, cv)
        cv.set_node("mouth")
        if word is None:
            assert cv.edge_note is None and "smallest" not in cv.k_note.text() and "largest k tried" \
                not in cv.k_note.text()
        else:
            assert cv.k_note.isVisible() and word in cv.edge_note and f"k={k}" in cv.edge_note
        # the sample's grid stops below --k-max 80: the clusters are fitted on fewer frames; the view says why
        grid_max = sample_model.info["config"]["clusters"]["k_max"]
        if ks[-1] < grid_max:
            assert cv.cap_note is not None and f"stops at k={ks[-1]}" in cv.cap_note and str(grid_max) in cv.cap_note
    # a damaged record: no table, no note, no curves, no failure
    info = copy.deepcopy(sample_model.info)
    info["nodes"]["mouth"]["k_selection"] = "damaged"
    s.set_model(dataclasses.replace(sample_model, info=info))
    cv.set_node("mouth")
    assert cv.k_curves == [] and cv.edge_note is None


# ---------------------------------------------------------------------------------------------- speech
def _wait_speech(qtbot, sv) -> None:
    qtbot.waitUntil(lambda: not sv.loading, timeout=WORKER_TIMEOUT_MS)


def test_speech_view_draws_a_second_recording_with_its_distance(training, sample_model, sample_speaker,
                                                                 sample_test_clip, tmp_path, qtbot):
    sv = training.training.speech_view
    _show(training, sv)
    train = sample_model.train_speech
    np.testing.assert_allclose(sv.train_item.data["x"], train[:, 0])
    np.testing.assert_allclose(sv.train_item.data["y"], train[:, 1])
    # a second recording: the test clip's sound written as a WAV
    audio = load_audio(sample_test_clip.video_path)
    wav = tmp_path / "other speaker.wav"
    sf.write(str(wav), audio.samples, audio.rate, subtype="PCM_16")
    assert sv.load_audio(wav)
    _wait_speech(qtbot, sv)
    c = sv.comparison
    assert c is not None and np.isfinite(c.distance) and c.distance > 0
    assert len(sv.other_item.data) == len(c.other) > 10
    np.testing.assert_allclose(sv.other_item.data["x"], c.other[:, 0])
    assert f"{c.distance:.2f}" in sv.distance_label.text()
    # the training speaker's own recording lies on the training speech: distance ~0
    assert sv.load_audio(sample_speaker.video_path)
    _wait_speech(qtbot, sv)
    assert sv.comparison.distance < 0.05 * c.distance
    # a file that is not sound: a message, the last comparison kept
    errors = []
    sv.error.connect(errors.append)
    bad = tmp_path / "notes.wav"
    bad.write_text("not audio")
    previous = sv.comparison
    assert sv.load_audio(bad)
    _wait_speech(qtbot, sv)
    assert errors and sv.comparison is previous


def test_speech_view_old_model_says_so(training, sample_model):
    sv = training.training.speech_view
    _show(training, sv)
    training.session.set_model(dataclasses.replace(sample_model, train_speech=None))
    assert sv.hint.isVisible() and "train" in sv.hint.text().lower()
    assert not sv.plot.isVisible() and not sv.load_button.isEnabled()
    assert not sv.load_audio("whatever.wav")
    # the other views still work on it
    assert training.training.mode_view.shown is not None


# ---------------------------------------------------------------------------------------------- summary
def test_summary_shows_what_hierface_info_prints(training, trained_sample, capsys):
    from hierface_core import cli

    sm = training.training.summary_view
    _show(training, sm)
    sm.set_model_path(trained_sample)
    assert cli.main(["info", str(trained_sample)]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert sm.lines == printed
    # a table: a label column and a text column, each row one of the CLI's lines without its indentation
    table = sm.table
    cells = [(table.item(i, 0).text(), table.item(i, 1).text()) for i in range(table.rowCount())]
    assert cells == sm.rows and len(cells) == len(printed) - 1
    assert [f"  {label:<13} {text}" for label, text in cells] == printed[1:]
    assert any(label.startswith("node ") for label, _ in cells) and any(label == "" for label, _ in cells)
    assert table.editTriggers() == table.EditTrigger.NoEditTriggers
    # a long line wraps inside its cell at a narrow width (nothing hidden off the side, nothing elided)
    table.resize(420, 600)
    table.resizeRowsToContents()
    longest = max(range(len(cells)), key=lambda i: len(cells[i][1]))
    shortest = min(range(len(cells)), key=lambda i: len(cells[i][1]))
    assert table.rowHeight(longest) >= 2 * table.rowHeight(shortest) - 2
    assert table.horizontalScrollBar().maximum() == 0
    sm.copy_button.click()
    assert QApplication.clipboard().text().splitlines() == printed
    # a model with no folder: its own record, without a size on disk
    sm.set_model_path(None)
    assert any("node mouth" in line for line in sm.lines)
    assert not any("size on disk" in line for line in sm.lines)


def test_the_views_follow_the_model_a_project_opens_with(make_window, sample_speaker, sample_truth, trained_sample,
                                                          tmp_path, qtbot, capsys):
    from hierface_core import cli
    from hierface_core.files.project import model_path_for, new_project, record_model, save_project

    path = tmp_path / "talk.hfproj"
    save_project(path, new_project(sample_speaker.video_path).with_landmarks(sample_truth))
    folder = model_path_for(path)
    shutil.copytree(trained_sample, folder)
    record_model(path, folder)
    win = make_window()
    assert win.open_project(path)
    qtbot.waitUntil(lambda: win.session.model is not None, timeout=WORKER_TIMEOUT_MS)
    assert cli.main(["info", str(folder)]) == 0
    printed = capsys.readouterr().out.splitlines()
    ws = win.training
    assert ws.summary_view.lines == printed                      # the project's model folder, as the CLI has it
    assert ws.mode_view.shown is not None and ws.mode_view.model is win.session.model
    assert ws.cluster_view.video == sample_speaker.video_path and ws.cluster_view.labels is not None
    assert ws.speech_view.training is not None
    win.session.set_project(None)                                # closed: every view empty again
    assert ws.summary_view.lines == [] and ws.mode_view.shown is None and ws.cluster_view.labels is None


def test_after_training_from_the_gui_the_views_show_the_new_model(make_window, small_speaker, tmp_path, qtbot, capsys):
    from hierface_core import cli
    from hierface_core.files.landmarks import read_landmarks_json
    from hierface_core.files.project import model_path_for, new_project, save_project

    path = tmp_path / "talk.hfproj"
    truth = read_landmarks_json(small_speaker.landmarks_path)
    save_project(path, new_project(small_speaker.video_path).with_landmarks(truth))
    win = make_window()
    assert win.open_project(path)
    panel, ws = win.training.train_panel, win.training
    for key, value in {"clusters.k_min": 5, "clusters.k_max": 10, "clusters.n_starts": 1}.items():
        panel.form.fields[key].setValue(value)                  # a short k grid: a few seconds
    assert panel.train()
    qtbot.waitUntil(lambda: not panel.running, timeout=120_000)
    assert win.last_error is None and win.session.model is not None
    folder = model_path_for(path)
    assert cli.main(["info", str(folder)]) == 0
    assert ws.summary_view.lines == capsys.readouterr().out.splitlines()   # the folder it was trained into
    assert ws.mode_view.model is win.session.model and ws.cluster_view.model is win.session.model
    ks = [r["k"] for r in win.session.model.info["nodes"]["mouth"]["k_selection"]]
    assert sorted(set(ks)) == [5, 10] and len(ws.cluster_view.k_curves) == 1


def test_help_lists_the_mode_viewer_keys():
    from app.actions import TRAINING_KEYS, help_sections

    sections = dict(help_sections())
    assert sections["Training"] == list(TRAINING_KEYS)
    assert any(k == "R" for k, _ in TRAINING_KEYS)
