"""Files through the GUI: bad input leaves the project as it was; import/export; autosave and recovery."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import cv2
import numpy as np
import pytest
from qt_helpers import wait_frame

from hierface_core.files.landmarks import N_POINTS, read_landmarks_json, write_landmarks_json
from hierface_core.files.outputs import existing_output
from hierface_core.files.project import PROJECT_FORMAT_VERSION, landmarks_path_for, load_project
from hierface_core.files.pts import write_pts
from hierface_core.files.recovery import find_recovery, recovery_paths


@pytest.fixture
def opened(window, seeded_project, qtbot):
    assert window.open_project(seeded_project)
    wait_frame(qtbot, window, 0)
    return window


def _snapshot(win):
    s = win.session
    return (s.project.landmarks, s.project.fixed, s.project.video, s.path, s.undo_stack.count(), s.modified,
            s.current_frame)


def _unchanged(win, snap):
    """The same project: the same landmark and fixed-flag objects (nothing was swapped in), path, history."""
    s = win.session
    p = s.project
    assert p.landmarks is snap[0] and p.fixed is snap[1] and p.video == snap[2]
    assert s.path == snap[3] and s.undo_stack.count() == snap[4]
    assert s.modified == snap[5] and s.current_frame == snap[6]


def test_a_video_that_cannot_be_decoded(opened, tmp_path):
    bad = tmp_path / "broken.mp4"
    bad.write_bytes(b"\x00\x00\x00\x18ftypmp42" + b"\x13" * 4000)
    snap = _snapshot(opened)
    assert not opened.open_path(bad)
    assert "not a video hierface can decode" in opened.last_error
    _unchanged(opened, snap)
    assert opened.message_boxes and opened.message_boxes[-1].text() == opened.last_error


def test_an_image_folder_of_mixed_sizes(opened, tmp_path):
    folder = tmp_path / "frames"
    folder.mkdir()
    cv2.imwrite(str(folder / "0001.png"), np.zeros((64, 64, 3), np.uint8))
    cv2.imwrite(str(folder / "0002.png"), np.zeros((64, 80, 3), np.uint8))
    snap = _snapshot(opened)
    assert not opened.new_project_from(folder)
    assert "same size" in opened.last_error and "0002.png" in opened.last_error
    _unchanged(opened, snap)


def test_a_good_image_folder_opens(window, tmp_path, qtbot):
    folder = tmp_path / "frames"
    folder.mkdir()
    for k in range(5):
        cv2.imwrite(str(folder / f"{k:04d}.png"), np.full((60, 80, 3), 40 * k, np.uint8))
    assert window.new_project_from(folder)
    wait_frame(qtbot, window, 0)
    assert window.session.n_frames == 5 and window.editor.canvas.image_size == (80, 60)


def test_a_landmark_file_for_another_number_of_points(opened, sample_truth, tmp_path):
    doc = json.loads((landmarks_path_for(opened.session.path)).read_text())
    for fr in doc["frames"]:
        if fr["points"] is not None:
            fr["points"] = fr["points"][:68]
    bad = tmp_path / "ibug68.json"
    bad.write_text(json.dumps(doc))
    snap = _snapshot(opened)
    assert not opened.import_json(bad)
    assert "68 points" in opened.last_error and "82" in opened.last_error
    _unchanged(opened, snap)
    # a single .pts of 70 points onto this frame
    write_pts(tmp_path / "seventy.pts", np.zeros((70, 2)))
    assert not opened.import_shape(tmp_path / "seventy.pts")
    assert "70 points" in opened.last_error
    _unchanged(opened, snap)
    # landmarks of a video with another frame count
    other = dict(doc, frames=doc["frames"][:10], n_frames=10)
    for fr in other["frames"]:
        fr["points"] = None
    (tmp_path / "short.json").write_text(json.dumps(other))
    assert not opened.import_json(tmp_path / "short.json")
    assert "10 frames" in opened.last_error
    _unchanged(opened, snap)


def test_a_project_file_from_a_newer_version(opened, seeded_project, tmp_path):
    doc = json.loads(seeded_project.read_text())
    doc["format_version"] = PROJECT_FORMAT_VERSION + 1
    newer = tmp_path / "newer.hfproj"
    newer.write_text(json.dumps(doc))
    (tmp_path / "newer.landmarks.json").write_bytes(landmarks_path_for(seeded_project).read_bytes())
    before = newer.read_bytes()
    snap = _snapshot(opened)
    assert not opened.open_project(newer)
    assert "newer hierface" in opened.last_error and "Update hierface" in opened.last_error
    assert newer.read_bytes() == before
    _unchanged(opened, snap)


@pytest.mark.parametrize("field, value", [
    ("view", {"frame": "x"}),
    ("view", {"frame": 0, "rect": [0, 0, "wide", 10]}),
    ("settings", {"asm_next": "many"}),
    ("hierarchy", [{"name": "face", "groups": "jaw"}]),
    ("n_frames", "75"),
    ("fixed", {"0": [-1]}),
])
def test_a_crafted_project_file_shows_the_error(opened, seeded_project, tmp_path, field, value):
    """A project file with a value of the wrong type or range is refused with a message naming it (no crash)."""
    doc = json.loads(seeded_project.read_text())
    doc[field] = value
    crafted = tmp_path / "crafted.hfproj"
    crafted.write_text(json.dumps(doc))
    snap = _snapshot(opened)
    assert not opened.open_project(crafted)
    assert str(crafted) in opened.last_error and field in opened.last_error and "\n" not in opened.last_error
    assert opened.message_boxes and opened.message_boxes[-1].text() == opened.last_error
    _unchanged(opened, snap)


def test_a_failed_save_keeps_the_project_and_the_old_file(opened, seeded_project, monkeypatch):
    s = opened.session
    s.edit_points(0, s.project.landmarks.points[0] + 1.0, "nudge")
    before = seeded_project.read_bytes()
    import app.main_window as mw

    def full(*a, **k):
        raise OSError(28, "No space left on device", str(seeded_project))
    monkeypatch.setattr(mw, "save_project", full)
    assert not opened.save()
    assert "No space left" in opened.last_error
    assert s.modified and seeded_project.read_bytes() == before


def test_import_export_round_trips(opened, sample_truth, tmp_path, qtbot):
    s = opened.session
    out = tmp_path / "out.json"
    assert opened.export_json(out)
    seq = read_landmarks_json(out)
    assert seq.states == s.states and seq.n_frames == s.n_frames and seq.video == "sample.mp4"
    assert opened.export_pts(tmp_path / "pts")
    assert sorted(p.name for p in (tmp_path / "pts").iterdir()) == \
        ["sample_000000.pts", "sample_000030.pts", "sample_000060.pts"]
    # importing replaces every frame as one undo step
    full = tmp_path / "full.json"
    full.write_bytes(opened.session.project.video.with_name("sample.landmarks.json").read_bytes())
    n = s.undo_stack.count()
    assert opened.import_json(full)
    assert s.states == ("confirmed",) * s.n_frames and s.undo_stack.count() == n + 1
    opened.actions["undo"].trigger()
    assert s.states[1] == "empty"
    s.clear_frame(30)
    assert opened.import_pts_folder(tmp_path / "pts")
    assert [k for k, st in enumerate(s.states) if st == "confirmed"] == [0, 30, 60]


def test_the_editors_exports_replace_only_an_earlier_unedited_export(opened, tmp_path, qtbot):
    """Export landmarks wrote over whatever the dialog was given: the project file, its landmarks, the
    video, a user's JSON or a command's output. Now an export replaces only an earlier export nobody
    has edited since; a .pts export goes into a new or empty folder only."""
    s = opened.session
    users = tmp_path / "mine.json"
    users.write_text('{"points": "years of work"}')
    command_output = tmp_path / "synth.landmarks.json"
    write_landmarks_json(command_output, read_landmarks_json(landmarks_path_for(s.path)), output_of="synth")
    for target in (s.path, landmarks_path_for(s.path), s.project.video, users, command_output):
        before = Path(target).read_bytes()
        assert not opened.export_json(target), target
        assert Path(target).read_bytes() == before
        assert str(target) in opened.last_error
    out = tmp_path / "export.json"
    assert opened.export_json(out) and existing_output(out)[0] == "export"
    s.edit_points(0, s.project.landmarks.points[0] + 1.0, "nudge")
    assert opened.export_json(out)                                  # its own earlier export: replaced
    assert read_landmarks_json(out).points[0, 0, 0] == s.project.landmarks.points[0, 0, 0]
    doc = json.loads(out.read_text())
    doc["frames"][0]["points"][0][0] += 1.0                         # edited by hand since
    out.write_text(json.dumps(doc))
    edited = out.read_bytes()
    assert not opened.export_json(out) and out.read_bytes() == edited and "edited since" in opened.last_error
    pts = tmp_path / "pts"
    pts.mkdir()
    (pts / "hand_000000.pts").write_text("someone's points")
    assert not opened.export_pts(pts) and "not an empty folder" in opened.last_error
    assert sorted(p.name for p in pts.iterdir()) == ["hand_000000.pts"]
    assert opened.export_pts(tmp_path / "new-pts")


def test_import_an_ibug_68_shape_onto_a_frame(opened, sample_truth, tmp_path, qtbot):
    s = opened.session
    opened.actions["next_frame"].trigger()
    wait_frame(qtbot, opened, 1)
    t = sample_truth.points[1]
    ibug = np.concatenate([t[0:17], t[17:22], t[27:32], t[53:62], t[[37, 38, 40, 41, 42, 44]],
                           t[[45, 46, 48, 49, 50, 52]], t[62:74], t[74:82]])
    write_pts(tmp_path / "face.pts", ibug)
    assert opened.import_shape(tmp_path / "face.pts")
    assert s.states[1] == "automatic" and s.selection.all()
    got = s.project.landmarks.points[1]
    np.testing.assert_allclose(got[62:82], t[62:82], atol=1e-3)     # lips map one to one
    assert np.linalg.norm(got - t, axis=1).mean() < 2.0


def test_autosave_and_recovery_after_a_crash(make_window, seeded_project, qtbot):
    win = make_window(autosave_ms=50)
    assert win.open_project(seeded_project)
    wait_frame(qtbot, win, 0)
    s = win.session
    moved = s.project.landmarks.points[0] + (2.0, -1.0)
    s.edit_points(0, moved, "nudge")
    s.set_current_frame(30)
    qtbot.waitUntil(lambda: find_recovery(seeded_project) is not None and not win.autosaver.pending, timeout=5000)
    rec = find_recovery(seeded_project)
    assert rec == recovery_paths(seeded_project)[0]
    # "crash": the first window goes away without saving or cleaning up
    win.autosaver.discard = lambda: None
    answers = []
    other = make_window()
    other.ask_recovery = lambda project, recovery: answers.append(recovery) or "recover"
    assert other.open_project(seeded_project)
    assert answers == [rec]
    t = other.session
    np.testing.assert_allclose(t.project.landmarks.points[0], moved)
    assert t.modified and t.path == seeded_project.resolve()
    # the project file itself was never touched
    np.testing.assert_allclose(load_project(seeded_project).landmarks.points[0], moved - (2.0, -1.0), atol=5e-4)
    # saving writes the file and removes the recovery copy
    assert other.save()
    assert find_recovery(seeded_project) is None and not rec.exists()
    np.testing.assert_allclose(load_project(seeded_project).landmarks.points[0], moved, atol=5e-4)


def test_discarding_a_recovery_copy(make_window, seeded_project, qtbot):
    win = make_window(autosave_ms=50)
    win.open_project(seeded_project)
    wait_frame(qtbot, win, 0)
    win.session.clear_frame(0)
    win.autosaver.write_now(wait=True)
    rec = find_recovery(seeded_project)
    assert rec is not None
    win.autosaver.discard = lambda: None
    other = make_window()
    other.ask_recovery = lambda project, recovery: "discard"
    assert other.open_project(seeded_project)
    assert other.session.states[0] == "confirmed" and not other.session.modified
    assert not rec.exists()


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_stop_signal_closes_the_app_keeping_the_unsaved_edits(make_window, seeded_project, qtbot, signum):
    """A SIGTERM (a logout) killed the app on the spot and a Ctrl-C in its terminal did nothing until some Python
    code ran. Each now closes it at once, with no question, the unsaved edits kept as the recovery copy that the
    next start offers; the project file is left as it was saved."""
    from app.__main__ import stop_on_signals

    win = make_window()
    assert win.open_project(seeded_project)
    wait_frame(qtbot, win, 0)
    before = seeded_project.read_bytes()
    win.session.clear_frame(0)
    # as from a terminal: a test run in a shell's background ignores SIGINT, and the app keeps it ignored then
    old = signal.signal(signum, signal.SIG_DFL)
    restore = stop_on_signals(win)
    try:
        os.kill(os.getpid(), signum)
        qtbot.waitUntil(lambda: not win.isVisible(), timeout=10000)
    finally:
        restore()
        signal.signal(signum, old)
    assert seeded_project.read_bytes() == before
    rec = find_recovery(seeded_project)
    assert rec is not None
    other = make_window()
    other.ask_recovery = lambda project, recovery: "recover"
    assert other.open_project(seeded_project)
    assert other.session.states[0] == "empty" and other.session.modified


def test_an_untitled_project_is_recovered_at_start(make_window, sample_speaker, tmp_path, qtbot):
    win = make_window(autosave_ms=50, recovery_dir=tmp_path / "rec")
    win.open_path(sample_speaker.video_path)
    wait_frame(qtbot, win, 0)
    win.actions["place_template"].trigger()
    win.autosaver.write_now(wait=True)
    assert win.autosaver.untitled_recoveries() == [] and len(list((tmp_path / "rec").glob(".untitled-*"))) == 2
    win.autosaver.discard = lambda: None
    other = make_window(recovery_dir=tmp_path / "rec")
    assert other.recover_untitled()
    assert other.session.states[0] == "automatic" and other.session.path is None and other.session.modified
    assert np.isfinite(other.session.project.landmarks.points[0]).all()
    assert other.session.project.landmarks.points.shape[1] == N_POINTS


def test_a_moved_video_is_located_and_the_project_opens(make_window, sample_speaker, sample_truth, tmp_path, qtbot):
    import shutil

    from hierface_core.files.project import new_project, save_project

    clip = tmp_path / "old" / "clip.mp4"
    clip.parent.mkdir()
    shutil.copy(sample_speaker.video_path, clip)
    path = tmp_path / "proj" / "p.hfproj"
    save_project(path, new_project(clip).with_frames({5: (sample_truth.points[5], "confirmed", None)}))
    moved = tmp_path / "new" / "clip.mp4"
    moved.parent.mkdir()
    shutil.move(str(clip), moved)
    win = make_window()
    asked = []
    win.locate_video = lambda missing: asked.append(missing) or None
    assert not win.open_project(path)
    assert asked == [clip] and "missing" in win.last_error and win.session.project is None
    win.locate_video = lambda missing: moved
    assert win.open_project(path)
    assert win.session.project.video == moved and win.session.modified and win.session.states[5] == "confirmed"
    assert win.save()
    assert load_project(path).video == moved
    assert json.loads(path.read_text())["video"] == "../new/clip.mp4"


def test_python_m_app_opens_a_video(sample_speaker, tmp_path, monkeypatch, qtbot):
    import subprocess
    import sys

    from PySide6.QtWidgets import QApplication

    import app.__main__ as entry
    from app.main_window import MainWindow

    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    monkeypatch.setattr(QApplication, "exec", lambda self=None: 0)
    monkeypatch.setattr(MainWindow, "ask_load_landmarks", lambda self, video, landmarks: False)   # no modal
    before = set(QApplication.topLevelWidgets())
    assert entry.main([str(sample_speaker.video_path)]) == 0
    wins = [w for w in QApplication.topLevelWidgets() if isinstance(w, MainWindow) and w not in before]
    assert len(wins) == 1 and wins[0].session.n_frames == sample_speaker.n_frames
    wins[0].close()
    wins[0].editor.shutdown()
    wins[0].deleteLater()
    repo = Path(entry.__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, "-m", "app", "--help"], capture_output=True, text=True, timeout=60,
                         cwd=str(repo), check=False)
    assert out.returncode == 0 and "PROJECT" in out.stdout.upper()


@pytest.mark.parametrize("answer", ["yes", "no"])
def test_landmarks_beside_the_video_are_offered(window, sample_speaker, sample_truth, qtbot, monkeypatch, answer):
    """sample.mp4 with sample.landmarks.json beside it (as `hierface demo` writes them): the question is asked;
    yes loads them as one undo step, no leaves an empty project."""
    from PySide6.QtWidgets import QMessageBox

    del window.ask_load_landmarks                    # the window's real question; QMessageBox answers here
    asked = []
    reply = QMessageBox.StandardButton.Yes if answer == "yes" else QMessageBox.StandardButton.No

    def question(parent, title, text, buttons, default):
        asked.append((parent, text, buttons))
        return reply
    monkeypatch.setattr(QMessageBox, "question", staticmethod(question))
    assert window.open_path(sample_speaker.video_path)
    wait_frame(qtbot, window, 0)
    assert len(asked) == 1
    parent, text, buttons = asked[0]
    assert parent is window and "sample.landmarks.json" in text and "sample.mp4" in text
    assert buttons == QMessageBox.StandardButton.Yes | QMessageBox.StandardButton.No
    s, tl = window.session, window.editor.timeline
    if answer == "yes":
        assert s.states == sample_truth.states and "empty" not in s.states
        assert [tl.state_at(k) for k in (0, 40, s.n_frames - 1)] == [sample_truth.states[k] for k in (0, 40,
                                                                                                     s.n_frames - 1)]
        np.testing.assert_allclose(window.editor.canvas.shape.points, sample_truth.points[0], atol=1e-3)
        assert window.editor.side.state_pill.text() != "EMPTY"
        assert s.undo_stack.count() == 1 and "sample.landmarks.json" in s.undo_stack.undoText()
        window.actions["undo"].trigger()                  # one step unloads them
    else:
        assert s.undo_stack.count() == 0 and not s.modified
    assert s.states == ("empty",) * s.n_frames and tl.state_at(0) == "empty"
    assert window.editor.canvas.shape.points is None and window.last_error is None


def test_landmarks_of_another_video_beside_it_are_refused(window, sample_speaker, tmp_path, qtbot):
    import shutil

    clip = tmp_path / "clip.mp4"
    shutil.copy(sample_speaker.video_path, clip)
    doc = json.loads(sample_speaker.landmarks_path.read_text())
    doc["frames"], doc["n_frames"] = doc["frames"][:10], 10
    (tmp_path / "clip.landmarks.json").write_text(json.dumps(doc))
    asked = []
    window.ask_load_landmarks = lambda video, landmarks: asked.append((video, landmarks)) or True
    assert window.open_path(clip)
    wait_frame(qtbot, window, 0)
    assert asked == [(clip, tmp_path / "clip.landmarks.json")]
    assert "10 frames" in window.last_error                      # said in a dialog
    assert set(window.session.states) == {"empty"} and window.session.undo_stack.count() == 0


def _by_mode_bits(folder: Path) -> bool:
    """Writable by its mode bits (the tests run as root, for whom chmod 0o555 does not stop writes)."""
    return folder.is_dir() and bool(folder.stat().st_mode & 0o200)


def test_save_as_proposes_a_writable_folder(tmp_path, monkeypatch):
    from app.main_window import proposed_save_path, writable_folder

    shared, docs, home = tmp_path / "shared", tmp_path / "Documents", tmp_path / "home"
    for d in (shared, docs, home):
        d.mkdir()
    video = shared / "clip.mp4"
    video.touch()
    fallbacks = (docs, home)
    assert proposed_save_path(None, video, is_writable=_by_mode_bits, fallbacks=fallbacks) == shared / "clip.hfproj"
    shared.chmod(0o555)
    try:
        assert proposed_save_path(None, video, is_writable=_by_mode_bits, fallbacks=fallbacks) == docs / "clip.hfproj"
        no_docs = lambda f: _by_mode_bits(f) and f != docs          # noqa: E731
        assert proposed_save_path(None, video, is_writable=no_docs, fallbacks=fallbacks) == home / "clip.hfproj"
        # a project saved in the read-only folder keeps its name, in a writable folder
        assert proposed_save_path(shared / "work.hfproj", video, is_writable=_by_mode_bits,
                                  fallbacks=fallbacks) == docs / "work.hfproj"
        # nothing writable: the video's folder (the dialog lets the user choose)
        assert proposed_save_path(None, video, is_writable=lambda f: False, fallbacks=fallbacks) == \
            shared / "clip.hfproj"
    finally:
        shared.chmod(0o755)
    # the real check asks os.access for write and search permission on an existing folder
    calls = []
    monkeypatch.setattr("app.main_window.os.access", lambda p, mode: calls.append((Path(p), mode)) or False)
    assert not writable_folder(shared) and calls == [(shared, os.W_OK | os.X_OK)]
    monkeypatch.setattr("app.main_window.os.access", lambda p, mode: True)
    assert writable_folder(shared) and not writable_folder(tmp_path / "not-there")


def test_save_as_from_a_read_only_video_folder(window, sample_speaker, tmp_path, qtbot, monkeypatch):
    """Through File > Save As: the dialog proposes the Documents folder, and the project is saved there."""
    import shutil

    from PySide6.QtWidgets import QFileDialog

    import app.main_window as mw

    shared, docs = tmp_path / "shared", tmp_path / "Documents"
    shared.mkdir()
    docs.mkdir()
    shutil.copy(sample_speaker.video_path, shared / "clip.mp4")
    shared.chmod(0o555)
    monkeypatch.setattr(mw, "writable_folder", _by_mode_bits)
    monkeypatch.setattr(mw, "documents_dir", lambda: docs)
    proposed = []

    def dialog(parent, caption, start, filters):
        proposed.append(start)
        return start, filters                # the user accepts the proposal
    monkeypatch.setattr(QFileDialog, "getSaveFileName", staticmethod(dialog))
    try:
        assert window.open_path(shared / "clip.mp4")
        wait_frame(qtbot, window, 0)
        window.actions["place_template"].trigger()
        window.actions["save_as"].trigger()
    finally:
        shared.chmod(0o755)
    assert proposed == [str(docs / "clip.hfproj")]
    s = window.session
    assert s.path == docs / "clip.hfproj" and not s.modified and window.last_error is None
    assert load_project(docs / "clip.hfproj").video == shared / "clip.mp4"
    assert sorted(p.name for p in shared.iterdir()) == ["clip.mp4"]


@pytest.mark.parametrize("how", ["PermissionError", "through the core", "read-only mount"])
def test_a_save_without_permission_says_so_plainly(opened, tmp_path, monkeypatch, how):
    import errno

    import app.main_window as mw
    from hierface_core.files import store

    s = opened.session
    s.edit_points(0, s.project.landmarks.points[0] + 1.0, "nudge")
    before = s.path
    target = tmp_path / "locked" / "work.hfproj"
    if how == "PermissionError":
        def denied(path, project):
            raise PermissionError(errno.EACCES, "Permission denied", str(path))
        monkeypatch.setattr(mw, "save_project", denied)
    elif how == "through the core":      # what a folder without write permission does to the core's atomic write
        def mkstemp(*a, dir=None, **k):
            raise PermissionError(errno.EACCES, "Permission denied", str(dir))
        monkeypatch.setattr(store.tempfile, "mkstemp", mkstemp)
    else:
        def read_only(path, project):
            raise OSError(errno.EROFS, "Read-only file system", str(path))
        monkeypatch.setattr(mw, "save_project", read_only)
    assert not opened.save_as(target)
    why = "read-only file system" if how == "read-only mount" else "permission denied"
    assert opened.last_error == f"cannot write {target}: {why}; choose a folder you can write to"
    box = opened.message_boxes[-1]
    assert box.text() == opened.last_error and not box.detailedText() and "Errno" not in box.text()
    assert s.modified and s.path == before and not target.exists()
