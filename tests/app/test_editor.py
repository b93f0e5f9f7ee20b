"""Editing with the real widgets: template placement, dragging, selection, undo/redo, keys, timeline."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6.QtCore import QPoint, Qt
from PySide6.QtTest import QTest
from PySide6.QtWidgets import QApplication
from qt_helpers import image_pos, mouse_click, mouse_drag, wait_frame, widget_pos

from hierface_core.files.landmarks import GROUPS, N_POINTS


@pytest.fixture
def editor(window, sample_speaker, qtbot):
    assert window.open_path(sample_speaker.video_path)
    wait_frame(qtbot, window, 0)
    return window


def _points(win, k=None):
    s = win.session
    return s.project.landmarks.points[s.current_frame if k is None else k].copy()


def test_place_template_then_drag_one_point_is_one_undo_step(editor, qtbot):
    win, s = editor, editor.session
    win.actions["place_template"].trigger()
    assert s.states[0] == "automatic" and s.selection.all()
    placed = _points(win)
    assert np.isfinite(placed).all()
    # the template lies inside the visible image and the whole shape is selected, with handles
    assert win.editor.canvas.shape.handles()
    win.actions["select_none"].trigger()
    n_before = s.undo_stack.count()
    target = placed[65]
    a, b = mouse_drag(win.editor.canvas, target, target + (12.0, 7.0), steps=8)
    after = _points(win)
    moved = np.flatnonzero(np.abs(after - placed).sum(1) > 1e-9)
    assert moved.tolist() == [65]
    np.testing.assert_allclose(after[65], placed[65] + (b - a), atol=1e-6)
    assert s.undo_stack.count() == n_before + 1          # eight mouse moves, one command
    assert "point 65" in s.undo_stack.undoText()
    win.actions["undo"].trigger()
    np.testing.assert_array_equal(_points(win), placed)
    np.testing.assert_array_equal(win.editor.canvas.shape.points, placed)
    win.actions["redo"].trigger()
    np.testing.assert_allclose(_points(win)[65], after[65])
    assert s.modified


def test_move_scale_and_rotate_the_whole_template(editor, qtbot):
    win, s = editor, editor.session
    win.actions["place_template"].trigger()
    shape = win.editor.canvas.shape
    p0 = _points(win)
    # drag a selected point: everything moves
    a, b = mouse_drag(win.editor.canvas, p0[30], p0[30] + (-9.0, 5.0))
    np.testing.assert_allclose(_points(win), p0 + (b - a), atol=1e-6)
    p1 = _points(win)
    # a corner handle scales about the selection's centre
    box = shape.selection_box()
    centre = box.mean(0)
    corner = shape.handles()["scale2"]
    a, b = mouse_drag(win.editor.canvas, corner, centre + 1.2 * (corner - centre))
    p2 = _points(win)
    scale = np.linalg.norm(b - centre) / np.linalg.norm(a - centre)
    np.testing.assert_allclose(p2, centre + scale * (p1 - centre), atol=1e-6)
    assert scale > 1.1
    # the round handle rotates about the centre: distances to it are kept, the angle turns
    box = shape.selection_box()
    centre = box.mean(0)
    handle = shape.handles()["rotate"]
    r = handle - centre
    turned = centre + np.array([r[0] * np.cos(0.4) - r[1] * np.sin(0.4), r[0] * np.sin(0.4) + r[1] * np.cos(0.4)])
    mouse_drag(win.editor.canvas, handle, turned, steps=10)
    p3 = _points(win)
    np.testing.assert_allclose(np.linalg.norm(p3 - centre, axis=1), np.linalg.norm(p2 - centre, axis=1), atol=1e-6)
    v2, v3 = p2[8] - centre, p3[8] - centre
    angle = np.arctan2(v3[1], v3[0]) - np.arctan2(v2[1], v2[0])
    assert 0.3 < angle < 0.5
    assert [s.undo_stack.text(i).split()[0] for i in range(s.undo_stack.count())] == \
        ["Place", "Move", "Scale", "Rotate"]


def test_modifier_drag_scales_and_rotates_one_group(editor, qtbot):
    win, s = editor, editor.session
    win.actions["place_template"].trigger()
    p0 = _points(win)
    lips = GROUPS["lip_outer"].indices
    # double-click a lip point: its group is selected
    mouse_click(win.editor.canvas, p0[lips[3]], double=True)
    assert np.flatnonzero(s.selection).tolist() == lips.tolist()
    centre = win.editor.canvas.shape.selection_box().mean(0)
    start = p0[lips[0]]
    mouse_drag(win.editor.canvas, start, centre + 1.5 * (start - centre), modifiers=Qt.KeyboardModifier.ShiftModifier)
    p1 = _points(win)
    others = np.setdiff1d(np.arange(N_POINTS), lips)
    np.testing.assert_array_equal(p1[others], p0[others])
    width0 = np.ptp(p0[lips, 0])
    assert np.ptp(p1[lips, 0]) > 1.3 * width0
    # ctrl+drag rotates the group
    p = p1[lips[0]]
    mouse_drag(win.editor.canvas, p, p + (0.0, 15.0), modifiers=Qt.KeyboardModifier.ControlModifier)
    p2 = _points(win)
    np.testing.assert_allclose(np.linalg.norm(p2[lips] - centre, axis=1),
                               np.linalg.norm(p1[lips] - centre, axis=1), atol=1e-6)
    assert not np.allclose(p2[lips], p1[lips])
    np.testing.assert_array_equal(p2[others], p0[others])


def test_box_select_then_move_the_selection(editor, qtbot):
    win, s = editor, editor.session
    win.actions["place_template"].trigger()
    win.actions["select_none"].trigger()
    p0 = _points(win)
    mouth = np.r_[GROUPS["lip_outer"].indices, GROUPS["lip_inner"].indices]
    lo, hi = p0[mouth].min(0) - 2, p0[mouth].max(0) + 2
    n = s.undo_stack.count()
    mouse_drag(win.editor.canvas, lo, hi)
    sel = np.flatnonzero(s.selection)
    inside = np.flatnonzero(((p0 >= lo) & (p0 <= hi)).all(1))
    assert set(mouth) <= set(sel) and sel.tolist() == inside.tolist()
    assert s.undo_stack.count() == n                       # selecting is not an edit
    a, b = mouse_drag(win.editor.canvas, p0[71], p0[71] + (0.0, 6.0))
    p1 = _points(win)
    np.testing.assert_allclose(p1[sel], p0[sel] + (b - a), atol=1e-6)
    rest = np.setdiff1d(np.arange(N_POINTS), sel)
    np.testing.assert_array_equal(p1[rest], p0[rest])
    # clicking the background clears the selection
    mouse_click(win.editor.canvas, (5.0, 5.0))
    assert not s.selection.any()


def test_fix_points_are_drawn_red_and_undoable(editor):
    win, s = editor, editor.session
    win.actions["place_template"].trigger()
    s.select_group("lip_inner")
    win.actions["toggle_fixed"].trigger()
    assert s.project.fixed[0, GROUPS["lip_inner"].indices].all() and s.project.fixed[0].sum() == 8
    assert win.editor.canvas.shape._fixed.sum() == 8
    win.actions["toggle_fixed"].trigger()              # all fixed already: unfix
    assert not s.project.fixed[0].any()
    win.actions["undo"].trigger()
    assert s.project.fixed[0].sum() == 8
    # right-click a point fixes it
    win.actions["select_none"].trigger()
    mouse_click(win.editor.canvas, _points(win)[8], button=Qt.MouseButton.RightButton)
    assert s.project.fixed[0, 8]


def test_navigation_copy_previous_confirm_and_timeline(editor, qtbot):
    win, s = editor, editor.session
    tl = win.editor.timeline
    win.actions["place_template"].trigger()
    win.actions["confirm"].trigger()
    assert s.states[0] == "confirmed" and tl.state_at(0) == "confirmed"
    win.actions["next_frame"].trigger()
    wait_frame(qtbot, win, 1)
    assert s.states[1] == "empty"
    win.actions["copy_previous"].trigger()
    np.testing.assert_array_equal(_points(win, 1), _points(win, 0))
    assert s.states[1] == "automatic" and tl.state_at(1) == "automatic"
    win.actions["last_frame"].trigger()
    assert s.current_frame == s.n_frames - 1
    win.actions["next_review"].trigger()                   # nothing after the last frame
    assert s.current_frame == s.n_frames - 1
    win.actions["prev_review"].trigger()
    assert s.current_frame == 1
    win.actions["confirm_next"].trigger()
    assert s.states[1] == "confirmed"
    win.actions["unconfirm"].trigger()
    assert s.states[1] == "automatic"
    win.actions["clear_frame"].trigger()
    assert s.states[1] == "empty" and tl.state_at(1) == "empty"
    # click the timeline to seek
    x = int(tl.x_of(200))
    QTest.mouseClick(tl, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, QPoint(x, tl.TOP + 5))
    assert s.current_frame == 200
    wait_frame(qtbot, win, 200)
    assert win.editor.frame_spin.value() == 200


def test_keyboard_shortcuts_reach_the_actions(editor, qtbot):
    win, s = editor, editor.session
    win.activateWindow()
    win.editor.canvas.setFocus()
    qtbot.waitUntil(lambda: QApplication.activeWindow() is win, timeout=3000)
    QTest.keyClick(win.editor.canvas, Qt.Key.Key_T)
    assert s.states[0] == "automatic"
    QTest.keyClick(win.editor.canvas, Qt.Key.Key_Return)
    assert s.states[0] == "confirmed"
    QTest.keyClick(win.editor.canvas, Qt.Key.Key_Right)
    assert s.current_frame == 1
    QTest.keyClick(win.editor.canvas, Qt.Key.Key_C)
    assert s.states[1] == "automatic"
    QTest.keyClick(win.editor.canvas, Qt.Key.Key_Z, Qt.KeyboardModifier.ControlModifier)
    assert s.states[1] == "empty"
    QTest.keyClick(win.editor.canvas, Qt.Key.Key_F1)
    assert win.help_overlay.isVisible()
    QTest.keyClick(win.help_overlay, Qt.Key.Key_Escape)
    assert not win.help_overlay.isVisible()


def test_help_overlay_lists_every_shortcut(window):
    from app.actions import ACTIONS, MOUSE, help_sections, key_text

    listed = {text for _, rows in help_sections() for _, text in rows}
    keys = {k for _, rows in help_sections() for k, _ in rows}
    for spec in ACTIONS:
        if spec.keys and spec.name != "quit":
            assert spec.description in listed, spec.name
            assert any(key_text(spec.keys[0]) in k for k in keys), spec.name
    for gesture, _ in MOUSE:
        assert gesture in keys
    window.actions["help"].trigger()
    assert window.help_overlay.isVisible()
    img = window.help_overlay.grab()
    assert img.width() > 500
    window.actions["help"].trigger()
    assert not window.help_overlay.isVisible()


def test_editing_is_locked_without_a_project_and_zoom_works(window, sample_speaker, qtbot):
    assert not window.actions["place_template"].isEnabled()
    window.open_path(sample_speaker.video_path)
    wait_frame(qtbot, window, 0)
    c = window.editor.canvas
    w0 = c.view_rect()[2]
    window.actions["zoom_in"].trigger()
    assert c.view_rect()[2] < w0
    window.actions["place_template"].trigger()
    window.actions["zoom_face"].trigger()
    pts = _points(window)
    x, _, w, _ = c.view_rect()
    assert x <= pts[:, 0].min() and pts[:, 0].max() <= x + w
    window.actions["fit_view"].trigger()
    assert c.view_rect()[2] >= 255
    # the mouse position maps to image pixels both ways
    p = widget_pos(c, (100.0, 120.0))
    np.testing.assert_allclose(image_pos(c, p), (100.0, 120.0), atol=c.view_rect()[2] / c.width() + 1e-6)


def test_typing_in_the_frame_box_is_not_taken_by_shortcuts(editor, qtbot):
    win, s = editor, editor.session
    win.actions["place_template"].trigger()
    win.activateWindow()
    qtbot.waitUntil(lambda: QApplication.activeWindow() is win, timeout=3000)
    spin = win.editor.frame_spin
    spin.setFocus()
    qtbot.waitUntil(spin.hasFocus)
    spin.lineEdit().selectAll()
    QTest.keyClicks(spin, "50")                     # "0" is also the Fit shortcut
    QTest.keyClick(spin, Qt.Key.Key_Return)         # Enter also confirms a frame
    assert s.current_frame == 50 and s.states[0] == "automatic"
    assert win.editor.canvas.hasFocus()             # back to the canvas: shortcuts work again
    QTest.keyClick(win.editor.canvas, Qt.Key.Key_Left)
    assert s.current_frame == 49


def test_wheel_zooms_and_right_drag_pans(editor, qtbot):
    from PySide6.QtCore import QPointF
    from PySide6.QtGui import QWheelEvent

    c = editor.editor.canvas
    x0, _, w0, _ = c.view_rect()
    vp = c.viewport()
    centre = widget_pos(c, (128.0, 128.0))
    ev = QWheelEvent(QPointF(centre), QPointF(vp.mapToGlobal(centre)), QPoint(0, 0), QPoint(0, 240),
                     Qt.MouseButton.NoButton, Qt.KeyboardModifier.NoModifier, Qt.ScrollPhase.NoScrollPhase, False)
    QApplication.sendEvent(vp, ev)
    x1, y1, w1, _ = c.view_rect()
    assert w1 < 0.9 * w0
    assert abs((x1 + w1 / 2) - (x0 + w0 / 2)) < 0.1 * w0          # about the cursor (the image centre)
    n = editor.session.undo_stack.count()
    a, b = mouse_drag(c, (100.0, 100.0), (130.0, 110.0), button=Qt.MouseButton.RightButton)
    x2, y2, _, _ = c.view_rect()
    np.testing.assert_allclose((x2 - x1, y2 - y1), -(b - a), atol=1.0)   # the image follows the mouse
    assert editor.session.undo_stack.count() == n and not editor.session.selection.any()


def test_side_panel_buttons_are_off_until_a_video_is_open(window, sample_speaker, qtbot):
    """A fresh window's Template, Confirm and Fit buttons are disabled and say why; a video enables them."""
    from app.editor.side_panel import NO_PROJECT_TIP

    ed = window.editor
    buttons = {"Template": ed.side.button("place_template"), "Copy prev.": ed.side.button("copy_previous"),
               "Confirm": ed.side.button("confirm"), "All": ed.side.button("select_all"),
               "Fit this frame": ed.asm_panel.fit_button, "Label next": ed.asm_panel.next_button}
    assert [b.text() for b in buttons.values()] == list(buttons)
    for text, b in buttons.items():
        assert b.isVisible() and not b.isEnabled(), text
        assert b.toolTip() == NO_PROJECT_TIP and "Open a video first" in b.toolTip(), text
    assert window.open_path(sample_speaker.video_path)
    wait_frame(qtbot, window, 0)
    for text, b in buttons.items():
        assert b.isEnabled() and "Open a video first" not in b.toolTip() and b.toolTip(), text
    s = window.session
    qtbot.mouseClick(buttons["Template"], Qt.MouseButton.LeftButton)
    assert s.states[0] == "automatic"
    qtbot.mouseClick(buttons["Confirm"], Qt.MouseButton.LeftButton)
    assert s.states[0] == "confirmed"
    # while the ASM runs the ASM buttons are off (not for lack of a project), then on again
    qtbot.mouseClick(buttons["Fit this frame"], Qt.MouseButton.LeftButton)
    assert s.busy and not buttons["Fit this frame"].isEnabled() and not buttons["Label next"].isEnabled()
    assert buttons["Template"].isEnabled()
    qtbot.waitUntil(lambda: not s.busy and buttons["Fit this frame"].isEnabled(), timeout=60000)
    assert buttons["Label next"].isEnabled() and window.last_error is None


def test_frames_are_numbered_from_0_with_the_last_index_beside(editor, qtbot):
    """One convention with the files and the command line: "Frame 1 / N-1" beside the frame box's " / N-1"."""
    win, s = editor, editor.session
    win.actions["next_frame"].trigger()
    wait_frame(qtbot, win, 1)
    last = s.project.n_frames - 1
    label = win.editor.side.frame_label.text()
    assert "Frame 1<" in label and f"/ {last}<" in label and " of " not in label
    assert win.editor.frame_total.text().strip() == f"/ {last}"
    assert "numbered from 0" in win.editor.side.frame_label.toolTip()


def test_a_single_frame_to_review_is_a_visible_mark_on_the_timeline(qtbot):
    from app.editor.timeline import MIN_MARK_PX, STATE_COLOURS, FrameTimeline

    tl = FrameTimeline()
    qtbot.addWidget(tl)
    tl.resize(400, tl.sizeHint().height())
    states = ["confirmed"] * 883
    states[500] = "automatic"
    tl.set_states(states)
    tl.show()
    qtbot.waitExposed(tl)
    img = tl.grab().toImage()
    r = tl._strip_rect()
    y = r.top() + r.height() // 2
    want = STATE_COLOURS["automatic"]
    row = [img.pixelColor(x, y) for x in range(r.left(), r.right() + 1)]
    marked = [x for x, c in enumerate(row) if (c.red(), c.green(), c.blue()) == (want.red(), want.green(), want.blue())]
    assert len(marked) >= MIN_MARK_PX and max(marked) - min(marked) == len(marked) - 1     # one solid mark


def test_undo_and_redo_clear_the_selection_and_its_box(editor, qtbot):
    win, s = editor, editor.session
    item = win.editor.canvas.shape
    win.actions["place_template"].trigger()
    win.actions["select_none"].trigger()
    p0 = _points(win)
    mouth = np.r_[GROUPS["lip_outer"].indices, GROUPS["lip_inner"].indices]
    mouse_drag(win.editor.canvas, p0[mouth].min(0) - 2, p0[mouth].max(0) + 2)
    mouse_drag(win.editor.canvas, p0[71], p0[71] + (0.0, 12.0))
    assert s.selection.any() and item.selection_box() is not None and item.handles()
    win.actions["undo"].trigger()
    np.testing.assert_array_equal(_points(win), p0)
    assert not s.selection.any() and item.selection_box() is None and item.handles() == {}
    s.set_selection(np.isin(np.arange(N_POINTS), mouth))
    win.actions["redo"].trigger()
    assert not s.selection.any() and item.selection_box() is None
    assert not np.array_equal(_points(win), p0)


def test_t_places_the_template_on_the_face_found_in_the_frame(editor, sample_truth, qtbot):
    win, _s = editor, editor.session
    statuses = []
    win.editor.status.connect(statuses.append)
    win.actions["place_template"].trigger()
    placed, truth = _points(win), sample_truth.points[0]
    iod = np.linalg.norm(truth[GROUPS["eye_left"].indices].mean(0) - truth[GROUPS["eye_right"].indices].mean(0))
    assert np.linalg.norm(placed - truth, axis=1).mean() / iod < 0.25
    assert "on the face found" in statuses[-1]


def test_t_falls_back_to_the_centre_of_the_view_with_a_message(editor, qtbot, monkeypatch):
    from app.editor import workspace
    from app.editor.workspace import template_points

    win, _s = editor, editor.session
    statuses = []
    win.editor.status.connect(statuses.append)
    monkeypatch.setattr(workspace, "detect_face", lambda image: None)
    win.actions["place_template"].trigger()
    np.testing.assert_allclose(_points(win), template_points(win.editor.canvas.view_rect()))
    assert "no face was found" in statuses[-1]
