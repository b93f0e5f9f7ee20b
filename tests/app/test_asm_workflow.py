"""The bootstrapping loop through the GUI: ASM on the next frames, review, confirm, save, reopen.

The ASM is the real :mod:`hierface_core.annotation.annotate`, run on the worker pool.
"""

from __future__ import annotations

import threading
import time

import numpy as np
from PySide6.QtCore import QTimer
from PySide6.QtWidgets import QApplication
from qt_helpers import mouse_drag, wait_frame, wait_idle

from hierface_core.annotation import annotate
from hierface_core.files.landmarks import GROUPS


def test_label_next_frames_review_confirm_save_and_reopen(make_window, seeded_project, sample_truth, qtbot,
                                                          tmp_path):
    win = make_window()
    s = win.session
    assert win.open_project(seeded_project)
    wait_frame(qtbot, win, 0)
    assert s.states[:3] == ("confirmed", "empty", "empty")
    win.editor.asm_panel.next_count.setValue(8)
    n_steps = s.undo_stack.count()
    win.actions["asm_next"].trigger()
    assert s.busy and win.editor.asm_panel.cancel_button.isVisibleTo(win)
    wait_idle(qtbot, win)
    labelled = list(range(1, 9))
    assert [s.states[k] for k in labelled] == ["automatic"] * 8 and s.states[9] == "empty"
    assert [win.editor.timeline.state_at(k) for k in labelled] == ["automatic"] * 8
    err = np.linalg.norm(s.project.landmarks.points[labelled] - sample_truth.points[labelled], axis=2)
    assert err.mean() < 1.5, err.mean()
    assert s.undo_stack.count() == n_steps + 1                  # the whole run is one step
    assert "ASM" in s.undo_stack.undoText()
    win.actions["undo"].trigger()
    assert [s.states[k] for k in labelled] == ["empty"] * 8
    win.actions["redo"].trigger()
    assert [s.states[k] for k in labelled] == ["automatic"] * 8
    # review: the next frame to review is frame 1; correct a point, confirm it
    win.actions["next_review"].trigger()
    wait_frame(qtbot, win, 1)
    before = s.project.landmarks.points[1].copy()
    mouse_drag(win.editor.canvas, before[71], before[71] + (0.0, 3.0))
    win.actions["confirm"].trigger()
    assert s.states[1] == "confirmed" and win.editor.timeline.state_at(1) == "confirmed"
    s.select_group("lip_inner")
    win.actions["toggle_fixed"].trigger()
    edited = s.project.landmarks.points.copy()
    fixed = s.project.fixed.copy()
    win.editor.canvas.zoom_by(2.0)
    QApplication.processEvents()
    rect = win.editor.canvas.view_rect()
    path = tmp_path / "saved" / "work.hfproj"
    assert win.save_as(path)
    assert not s.modified and win.windowTitle().startswith("work.hfproj")
    win.close()

    again = make_window()
    assert again.open_project(path)
    t = again.session
    wait_frame(qtbot, again, 1)
    assert t.current_frame == 1
    assert t.states == s.states
    np.testing.assert_allclose(t.project.landmarks.points[:10], edited[:10], atol=5e-4)
    np.testing.assert_array_equal(t.project.fixed, fixed)
    assert t.project.fixed[1, GROUPS["lip_inner"].indices].all()
    np.testing.assert_allclose(again.editor.canvas.view_rect(), rect, rtol=0.05, atol=2.0)
    assert again.editor.timeline.state_at(1) == "confirmed" and again.editor.timeline.state_at(2) == "automatic"
    assert str(path) == again.recent_files()[0]


def test_fit_this_frame_keeps_fixed_points(window, seeded_project, sample_truth, qtbot):
    s = window.session
    window.open_project(seeded_project)
    wait_frame(qtbot, window, 0)
    window.actions["forward_10"].trigger()
    wait_frame(qtbot, window, 10)
    window.actions["copy_previous"].trigger()            # frame 0's points, a poor start for frame 10
    pinned = [8, 30]                                      # the chin and a brow point, where the user put them
    s.set_selection(np.isin(np.arange(82), pinned))
    corners = sample_truth.points[10][pinned] + (0.4, -0.3)
    pts = s.project.landmarks.points[10].copy()
    pts[pinned] = corners
    s.edit_points(10, pts, "place the corners")
    window.actions["toggle_fixed"].trigger()
    assert s.project.fixed[10, pinned].all()
    window.actions["asm_frame"].trigger()
    wait_idle(qtbot, window)
    out = s.project.landmarks.points[10]
    np.testing.assert_array_equal(out[pinned], corners)        # fixed: exactly where they were
    assert s.states[10] == "automatic"
    err = np.linalg.norm(out - sample_truth.points[10], axis=1)
    assert err.mean() < 1.5, err.mean()
    np.testing.assert_array_equal(window.editor.canvas.shape._fixed[pinned], [True, True])


#: How long the test holds the ASM blocked at most. Were the ASM on the GUI thread, the GUI could not tick and
#: release it: the hold times out and the test fails, after this long.
HOLD_TIMEOUT_S = 15.0
#: Timer ticks the GUI thread must process while the ASM is held blocked.
TICKS_WHILE_HELD = 10


def test_the_gui_stays_responsive_while_the_asm_runs(window, seeded_project, qtbot, monkeypatch):
    """The ASM runs on a pool thread, never on the GUI thread, and the GUI thread keeps handling events
    while the ASM is held blocked (how long the GUI waits, in ms, is bench/gui_heartbeat.py's figure)."""
    s = window.session
    window.open_project(seeded_project)
    wait_frame(qtbot, window, 0)
    gui_thread = threading.get_ident()
    entered, release, timed_out = threading.Event(), threading.Event(), threading.Event()
    threads: dict[str, set[int]] = {"build": set(), "label_frames": set()}
    real_build, real_label = annotate.LandmarkTracker.build, annotate.label_frames

    def build(cls, *args, **kwargs):
        threads["build"].add(threading.get_ident())
        return real_build(*args, **kwargs)

    def label_frames(*args, **kwargs):
        """The core entry point the editor's job calls per chunk; the first call waits for the GUI's ticks."""
        threads["label_frames"].add(threading.get_ident())
        if not entered.is_set():
            entered.set()
            if not release.wait(HOLD_TIMEOUT_S):
                timed_out.set()
                raise AssertionError(f"the GUI thread did not tick {TICKS_WHILE_HELD} times in {HOLD_TIMEOUT_S} s "
                                     "while the ASM was held")
        return real_label(*args, **kwargs)

    monkeypatch.setattr(annotate.LandmarkTracker, "build", classmethod(build))
    monkeypatch.setattr(annotate, "label_frames", label_frames)
    ticks = []

    def tick():
        if entered.is_set() and not release.is_set():
            ticks.append(threading.get_ident())
            if len(ticks) >= TICKS_WHILE_HELD:
                release.set()
    timer = QTimer()
    timer.setInterval(10)
    timer.timeout.connect(tick)
    timer.start()
    reports = []
    window.editor.asm.progress.connect(lambda p: reports.append(p))
    window.editor.asm_panel.next_count.setValue(12)
    t0 = time.perf_counter()
    window.actions["asm_next"].trigger()
    busy_at_once = s.busy                                 # trigger() returned at once, the job running
    window.actions["last_frame"].trigger()                # navigation answers while it runs
    window.actions["first_frame"].trigger()
    try:
        qtbot.waitUntil(lambda: release.is_set() or timed_out.is_set(), timeout=int(2000 * HOLD_TIMEOUT_S))
        wait_idle(qtbot, window)
    finally:
        timer.stop()
        release.set()
    assert not timed_out.is_set(), (f"the ASM blocked the GUI thread: no {TICKS_WHILE_HELD} timer ticks in "
                                    f"{time.perf_counter() - t0:.1f} s while it was held")
    assert busy_at_once
    assert ticks == [gui_thread] * TICKS_WHILE_HELD          # ticks handled on the GUI thread while it waited
    assert threads["build"] and threads["label_frames"]       # the patched core functions were the ones run
    assert gui_thread not in threads["build"] | threads["label_frames"], threads
    assert reports and reports[-1].done == reports[-1].total
    assert s.states[1:13].count("automatic") == 12 and window.last_error is None


def test_cancel_keeps_the_finished_frames_as_one_step(window, seeded_project, qtbot):
    s = window.session
    window.open_project(seeded_project)
    wait_frame(qtbot, window, 0)
    window.editor.asm_panel.next_count.setValue(400)
    parts = []
    window.actions["asm_next"].trigger()
    worker = window.editor.asm.worker
    worker.signals.partial.connect(lambda v: parts.append(v[0]))
    qtbot.waitUntil(lambda: "frames" in parts, timeout=60000)
    # editing is refused while the ASM works
    assert not s.edit_points(0, s.project.landmarks.points[0] + 1, "nope")
    window.actions["cancel_job"].trigger()
    wait_idle(qtbot, window)
    auto = [k for k in range(1, 401) if s.states[k] == "automatic"]
    assert auto and len(auto) < 398
    assert auto == [k for k in range(1, auto[-1] + 1) if k not in (30, 60)]   # a prefix, in order
    assert "cancelled" in window.editor.asm_panel.status.text()
    window.actions["undo"].trigger()
    assert not any(s.states[k] == "automatic" for k in range(1, 401))
    assert s.states[0] == "confirmed"


def test_the_asm_explains_that_it_needs_a_confirmed_frame(window, sample_speaker, qtbot):
    window.open_path(sample_speaker.video_path)
    wait_frame(qtbot, window, 0)
    window.actions["asm_next"].trigger()
    assert not window.session.busy
    assert "confirm" in window.last_error
    window.actions["place_template"].trigger()
    window.actions["asm_frame"].trigger()                 # still nothing confirmed
    assert not window.session.busy and window.session.states[0] == "automatic"


def test_fit_this_frame_reuses_the_asm_until_the_confirmed_frames_change(make_window, sample_speaker, sample_truth,
                                                                         qtbot, tmp_path):
    """Every frame confirmed (the demo project): the first fit learns from a sample of them; the next fits, each
    of which turns a confirmed frame automatic, reuse it; the progress words sit under the bar, whole."""
    from app.editor import asm_jobs
    from hierface_core.files.project import new_project, save_project

    path = tmp_path / "all.hfproj"
    save_project(path, new_project(sample_speaker.video_path).with_landmarks(sample_truth))
    win = make_window()
    win.open_project(path)
    wait_frame(qtbot, win, 0)
    builds = []
    real = asm_jobs.annotate.LandmarkTracker.build
    stages = []
    win.editor.asm.progress.connect(lambda p: stages.append(p.stage))

    def counted(images, shapes, **kw):
        builds.append(len(images))
        return real(images, shapes, **kw)

    asm_jobs.annotate.LandmarkTracker.build = counted
    try:
        for frame in (40, 41, 300, 770):
            win.session.set_current_frame(frame)
            wait_frame(qtbot, win, frame)
            win.actions["asm_frame"].trigger()
            wait_idle(qtbot, win)
            assert win.session.states[frame] == "automatic"
    finally:
        asm_jobs.annotate.LandmarkTracker.build = real
    assert builds == [asm_jobs.TRACKER_MAX_FRAMES]          # one build, from the sample, for all four fits
    assert "reading confirmed frames" in stages and stages.count("building the ASM") == 2   # its start and end
    panel = win.editor.asm_panel
    from hierface_core.progress import Progress

    panel.show_progress(Progress("reading confirmed frames", 77, 120, "frame 770"))
    assert panel.progress.format() == "%v / %m"                          # the bar: numbers only
    assert panel.status.text() == "reading confirmed frames: frame 770" and panel.status.wordWrap()


def test_the_asm_is_rebuilt_once_enough_frames_change():
    from app.editor.asm_jobs import TRACKER_STALE_SHARE, tracker_key, tracker_still_fits
    from hierface_core.files.landmarks import LandmarkSequence

    pts = np.random.default_rng(0).normal(size=(40, 82, 2))
    seq = LandmarkSequence(pts, ("confirmed",) * 20 + ("empty",) * 20)
    built = tracker_key(seq)
    assert tracker_still_fits(built, seq) and len(built) == 20
    one = seq.with_frame(3, pts[3] + 1.0, "confirmed")                  # one edit of twenty: reused
    assert tracker_still_fits(built, one) == (int(TRACKER_STALE_SHARE * 20) >= 1)
    many = seq
    for k in range(5):                                                  # a quarter of them: rebuilt
        many = many.with_frame(k, pts[k] + 1.0, "confirmed")
    assert not tracker_still_fits(built, many)
    grown = seq
    for k in range(20, 25):                                             # five more confirmed: rebuilt
        grown = grown.with_frame(k, pts[k], "confirmed")
    assert not tracker_still_fits(built, grown)
    small = LandmarkSequence(pts[:3], ("confirmed", "empty", "empty"))  # a handful: any change rebuilds
    assert not tracker_still_fits(tracker_key(small), small.with_frame(1, pts[1], "confirmed"))
