"""The main window: workspace tabs (the editor first), menus, file handling, errors, recovery.

Every file operation has a method taking a path (``open_path``, ``save_as``,
``import_json``, ...); the menu items only ask for the path with a file dialog and
call it. A :class:`~hierface_core.errors.HierfaceError` raised by the core is shown in
a dialog with its message, and the open project stays as it was: nothing is replaced
until the new data has been read and checked.
"""

from __future__ import annotations

import datetime as _dt
import errno
import os
import sys
from pathlib import Path

import numpy as np
from PySide6.QtCore import QSettings, QStandardPaths, Qt
from PySide6.QtWidgets import (
    QApplication,
    QFileDialog,
    QLabel,
    QMainWindow,
    QMenu,
    QMessageBox,
    QTabWidget,
    QWidget,
)

from hierface_core import __version__
from hierface_core.errors import HierfaceError, OutputError
from hierface_core.files.landmarks import (
    LandmarkSequence,
    read_landmarks_json,
    write_landmarks_json,
)
from hierface_core.files.outputs import EDITOR_EXPORT, check_outputs
from hierface_core.files.project import (
    PROJECT_SUFFIX,
    ProjectVideoMissing,
    landmarks_path_for,
    load_project,
    new_project,
    save_project,
)
from hierface_core.files.pts import read_pts_per_frame, read_shape_pts, write_pts_per_frame
from hierface_core.files.recovery import find_recovery, read_recovery, remove_recovery
from hierface_core.files.video import IMAGE_EXTENSIONS

from .actions import TextFieldKeys, build_actions
from .autosave import Autosaver
from .editor.workspace import EditorWorkspace
from .help_overlay import HelpOverlay
from .playback.workspace import PlaybackWorkspace
from .resources import APP_NAME, ORGANISATION
from .session import Session
from .training.workspace import TrainingWorkspace
from .workers import WorkerPool

MAX_RECENT = 10
VIDEO_FILTER = "Videos (*.mp4 *.m4v *.mov *.avi *.mkv *.mpg *.mpeg *.webm *.ts);;All files (*)"
PROJECT_FILTER = f"hierface projects (*{PROJECT_SUFFIX});;All files (*)"


def default_recovery_dir() -> Path:
    base = QStandardPaths.writableLocation(QStandardPaths.StandardLocation.AppDataLocation)
    return Path(base or Path.home() / ".hierface") / "recovery"


def writable_folder(folder: Path) -> bool:
    """Whether new files can be made in ``folder`` (not on a read-only mount, not without write permission)."""
    return folder.is_dir() and os.access(folder, os.W_OK | os.X_OK)


def documents_dir() -> Path:
    """The user's Documents folder (their home folder when there is none)."""
    loc = QStandardPaths.writableLocation(QStandardPaths.StandardLocation.DocumentsLocation)
    return Path(loc) if loc else Path.home()


def proposed_save_path(project_path: Path | None, video: Path, *, is_writable=writable_folder,
                       fallbacks: tuple[Path, ...] | None = None) -> Path:
    """Where Save As proposes to save: the project file's or the video's folder when it is writable, else the
    first writable of ``fallbacks`` (the user's Documents, then home); shared or mounted videos are often
    read-only. With no writable folder at all, the first candidate (the dialog lets the user choose)."""
    name = project_path.name if project_path is not None else video.stem + PROJECT_SUFFIX
    folders = [project_path.parent] if project_path is not None else []
    folders.append(video.parent)
    folders += list((documents_dir(), Path.home()) if fallbacks is None else fallbacks)
    for folder in folders:
        if is_writable(folder):
            return folder / name
    return folders[0] / name


def permission_problem(exc: BaseException | None) -> str | None:
    """``"permission denied"`` or ``"read-only file system"`` when ``exc``, or the error it was raised
    from (the core turns an OSError into an OutputError), is one; else None."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, PermissionError) or (isinstance(exc, OSError) and exc.errno in (errno.EACCES,
                                                                                             errno.EPERM)):
            return "permission denied"
        if isinstance(exc, OSError) and exc.errno == errno.EROFS:
            return "read-only file system"
        exc = exc.__cause__ or exc.__context__
    return None


class MainWindow(QMainWindow):
    """hierface's main window.

    Parameters
    ----------
    settings : QSettings, optional
        Where recent files and window geometry are kept (tests pass a temporary one).
    recovery_dir : Path, optional
        Where recovery copies of never-saved projects go.
    autosave_ms : int
        Delay between a change and the recovery copy.
    """

    def __init__(self, *, settings: QSettings | None = None, recovery_dir: Path | None = None,
                 autosave_ms: int = 2000, audio_backend=None):
        super().__init__()
        self.settings = settings if settings is not None else QSettings(ORGANISATION, APP_NAME)
        self.session = Session(self)
        self.pool = WorkerPool(1, self)
        self.actions = build_actions(self)
        self.last_error: str | None = None
        #: The signal that closed the window (:meth:`stop_for_signal`), else None.
        self.stopped_by: int | None = None
        self.message_boxes: list[QMessageBox] = []

        self.tabs = QTabWidget()
        self.tabs.setDocumentMode(True)
        self.setCentralWidget(self.tabs)
        self.editor = EditorWorkspace(self.session, self.actions, self.pool)
        self.workspaces: list[QWidget] = []
        self.add_workspace(self.editor, self.editor.title)
        self.training = TrainingWorkspace(self.session, self.pool)
        self.add_workspace(self.training, self.training.title)
        self.playback = PlaybackWorkspace(self.session, self.pool, audio_backend, settings=self.settings)
        self.add_workspace(self.playback, self.playback.title)
        self.tabs.currentChanged.connect(self._tab_changed)
        self.help_overlay = HelpOverlay(self.tabs)

        self.autosaver = Autosaver(self.session, recovery_dir or default_recovery_dir(), delay_ms=autosave_ms,
                                   view_state=self.editor.view_state, parent=self)
        self.autosaver.failed.connect(lambda m: self.statusBar().showMessage(m, 8000))

        self._build_menus()
        self._connect()
        self._text_keys = TextFieldKeys(self)
        QApplication.instance().installEventFilter(self._text_keys)
        self.status_state = QLabel("")
        self.statusBar().addPermanentWidget(self.status_state)
        self.statusBar().showMessage("Open a project (Ctrl+O) or start one from a video (Ctrl+N)")
        self._update_title()
        self._update_file_actions()
        self.resize(1440, 900)
        geometry = self.settings.value("window/geometry")
        if geometry is not None:
            self.restoreGeometry(geometry)

    # ------------------------------------------------------------------ structure
    def add_workspace(self, widget: QWidget, title: str) -> int:
        """Add a workspace tab (the editor now; training and playback when they exist)."""
        self.workspaces.append(widget)
        return self.tabs.addTab(widget, title)

    def _show_frame_in_editor(self, frame: int) -> None:
        """Switch to the editor at video frame ``frame`` (from a training view)."""
        if self.session.project is None or not 0 <= frame < self.session.n_frames:
            return
        self.tabs.setCurrentWidget(self.editor)
        self.session.set_current_frame(int(frame))

    def _tab_changed(self, index: int) -> None:
        on = self.tabs.widget(index) is self.editor and self.session.project is not None
        self.editor.set_enabled(on)

    def _build_menus(self) -> None:
        a = self.actions
        mb = self.menuBar()
        m = mb.addMenu("&File")
        for name in ("new_video", "new_folder", "open"):
            m.addAction(a[name])
        self.recent_menu = QMenu("Open &Recent", self)
        self.recent_menu.aboutToShow.connect(self._fill_recent)
        m.addMenu(self.recent_menu)
        m.addSeparator()
        m.addAction(a["save"])
        m.addAction(a["save_as"])
        m.addSeparator()
        imp = m.addMenu("&Import")
        for name in ("import_json", "import_pts_folder", "import_shape"):
            imp.addAction(a[name])
        exp = m.addMenu("&Export")
        for name in ("export_json", "export_pts"):
            exp.addAction(a[name])
        m.addSeparator()
        m.addAction(a["quit"])
        m = mb.addMenu("&Edit")
        for name in ("undo", "redo"):
            m.addAction(a[name])
        m.addSeparator()
        for name in ("select_all", "select_none", "toggle_fixed"):
            m.addAction(a[name])
        m = mb.addMenu("&Annotate")
        for name in ("place_template", "copy_previous", "confirm", "confirm_next", "unconfirm", "clear_frame"):
            m.addAction(a[name])
        m.addSeparator()
        for name in ("asm_frame", "asm_next", "cancel_job"):
            m.addAction(a[name])
        m = mb.addMenu("&Go")
        for name in ("next_frame", "prev_frame", "forward_10", "back_10", "first_frame", "last_frame"):
            m.addAction(a[name])
        m.addSeparator()
        m.addAction(a["next_review"])
        m.addAction(a["prev_review"])
        m = mb.addMenu("&View")
        for name in ("fit_view", "zoom_face", "zoom_in", "zoom_out"):
            m.addAction(a[name])
        m.addSeparator()
        m.addAction(a["show_lines"])
        m.addAction(a["show_numbers"])
        m = mb.addMenu("&Help")
        m.addAction(a["help"])
        m.addAction(a["about"])
        # Every action works by its shortcut even when its menu is closed.
        for act in a.values():
            self.addAction(act)

    def _connect(self) -> None:
        a, s = self.actions, self.session
        a["new_video"].triggered.connect(self._menu_new_video)
        a["new_folder"].triggered.connect(self._menu_new_folder)
        a["open"].triggered.connect(self._menu_open)
        a["save"].triggered.connect(self.save)
        a["save_as"].triggered.connect(self._menu_save_as)
        a["import_json"].triggered.connect(self._menu_import_json)
        a["import_pts_folder"].triggered.connect(self._menu_import_pts_folder)
        a["import_shape"].triggered.connect(self._menu_import_shape)
        a["export_json"].triggered.connect(self._menu_export_json)
        a["export_pts"].triggered.connect(self._menu_export_pts)
        a["quit"].triggered.connect(self.close)
        a["undo"].triggered.connect(s.undo)
        a["redo"].triggered.connect(s.redo)
        s.undo_stack.canUndoChanged.connect(lambda ok: a["undo"].setEnabled(ok and not s.busy))
        s.undo_stack.canRedoChanged.connect(lambda ok: a["redo"].setEnabled(ok and not s.busy))
        s.undo_stack.undoTextChanged.connect(lambda t: a["undo"].setText(f"&Undo {t}" if t else "&Undo"))
        s.undo_stack.redoTextChanged.connect(lambda t: a["redo"].setText(f"&Redo {t}" if t else "&Redo"))
        a["undo"].setEnabled(False)
        a["redo"].setEnabled(False)
        a["help"].triggered.connect(self.help_overlay.toggle)
        a["about"].triggered.connect(self._about)
        s.modified_changed.connect(lambda _m: self._update_title())
        s.path_changed.connect(lambda _p: self._update_title())
        s.project_changed.connect(self._update_file_actions)
        s.busy_changed.connect(lambda _b: self._update_file_actions())
        s.status_message.connect(lambda m: self.statusBar().showMessage(m, 6000))
        s.current_frame_changed.connect(lambda _f: self._update_state_label())
        s.frames_changed.connect(lambda _f: self._update_state_label())
        self.editor.status.connect(lambda m: self.statusBar().showMessage(m, 6000))
        self.editor.error.connect(lambda exc: self.show_error(exc, "The ASM stopped"))
        self.training.status.connect(lambda m: self.statusBar().showMessage(m, 6000))
        self.training.error.connect(lambda exc: self.show_error(exc, "Training"))
        self.training.jump_to_frame.connect(self._show_frame_in_editor)
        self.training.train_panel.save_and_train_requested.connect(self.save_and_train)
        self.playback.status.connect(lambda m: self.statusBar().showMessage(m, 6000))
        self.playback.error.connect(lambda exc: self.show_error(exc, "Playback"))

    def _update_title(self) -> None:
        s = self.session
        if s.project is None:
            self.setWindowTitle(f"{APP_NAME} {__version__}")
            self.setWindowModified(False)
            return
        name = s.path.name if s.path is not None else f"untitled ({s.project.video.name})"
        self.setWindowTitle(f"{name}[*] — {APP_NAME}")
        self.setWindowModified(s.modified)

    def _update_file_actions(self) -> None:
        has = self.session.project is not None
        busy = self.session.busy
        for name in ("save", "save_as", "import_json", "import_pts_folder", "import_shape", "export_json",
                     "export_pts"):
            self.actions[name].setEnabled(has and not (busy and name.startswith("import")))
        for name in ("new_video", "new_folder", "open"):
            self.actions[name].setEnabled(not busy)
        self.recent_menu.setEnabled(not busy)
        self._tab_changed(self.tabs.currentIndex())
        self._update_state_label()

    def _update_state_label(self) -> None:
        s = self.session
        if s.project is None:
            self.status_state.setText("")
            return
        self.status_state.setText(f"frame {s.current_frame} · {s.states[s.current_frame]}  ")

    # ------------------------------------------------------------------ messages (tests replace these)
    def show_error(self, exc, title: str = "hierface") -> None:
        """A non-blocking warning dialog with the error's message."""
        if isinstance(exc, HierfaceError):
            text, detail = str(exc), None
        elif isinstance(exc, OSError):
            text, detail = f"{exc.strerror or exc}: {exc.filename}" if exc.filename else str(exc), None
        else:
            text = f"Something went wrong inside hierface ({type(exc).__name__}: {exc}). Please report it."
            detail = getattr(exc, "traceback_text", None)
        self.last_error = text
        box = QMessageBox(QMessageBox.Icon.Warning, title, text, QMessageBox.StandardButton.Ok, self)
        if detail:
            box.setDetailedText(detail)
        box.setWindowModality(Qt.WindowModality.WindowModal)
        box.finished.connect(lambda _r, b=box: self.message_boxes.remove(b) if b in self.message_boxes else None)
        self.message_boxes.append(box)
        box.open()

    def confirm_discard(self) -> bool:
        """Ask what to do with unsaved changes; True when the caller may go on."""
        if not self.session.modified:
            return True
        r = QMessageBox.question(
            self, APP_NAME, "The project has unsaved changes. Save them first?",
            QMessageBox.StandardButton.Save | QMessageBox.StandardButton.Discard
            | QMessageBox.StandardButton.Cancel, QMessageBox.StandardButton.Save)
        if r == QMessageBox.StandardButton.Save:
            return self.save()
        return r == QMessageBox.StandardButton.Discard

    def ask_recovery(self, project_path: Path | None, recovery: Path) -> str:
        """``"recover"``, ``"discard"`` or ``"cancel"`` for a recovery copy found on opening."""
        when = _dt.datetime.fromtimestamp(recovery.stat().st_mtime).strftime("%Y-%m-%d %H:%M")
        what = project_path.name if project_path is not None else "a project that was never saved"
        box = QMessageBox(QMessageBox.Icon.Question, APP_NAME,
                          f"hierface found unsaved changes to {what} from {when} (hierface did not close "
                          "normally). Recover them?", parent=self)
        rec = box.addButton("Recover", QMessageBox.ButtonRole.AcceptRole)
        dis = box.addButton("Discard Them", QMessageBox.ButtonRole.DestructiveRole)
        box.addButton(QMessageBox.StandardButton.Cancel)
        box.exec()
        return "recover" if box.clickedButton() is rec else "discard" if box.clickedButton() is dis else "cancel"

    def ask_load_landmarks(self, video: Path, landmarks: Path) -> bool:
        """Whether to load the landmark file found beside a video just opened."""
        r = QMessageBox.question(
            self, APP_NAME, f"{landmarks.name} sits beside {video.name}: it may hold landmarks of this video. "
            "Load them?", QMessageBox.StandardButton.Yes | QMessageBox.StandardButton.No,
            QMessageBox.StandardButton.Yes)
        return r == QMessageBox.StandardButton.Yes

    def locate_video(self, missing: Path) -> Path | None:
        """Ask where a project's moved video is now (None: the user gave up)."""
        box = QMessageBox(QMessageBox.Icon.Question, APP_NAME,
                          f"The project's video {missing} is not there any more. Locate it?", parent=self)
        file_btn = box.addButton("Locate the Video…", QMessageBox.ButtonRole.AcceptRole)
        dir_btn = box.addButton("Locate the Image Folder…", QMessageBox.ButtonRole.AcceptRole)
        box.addButton(QMessageBox.StandardButton.Cancel)
        box.exec()
        start = str(missing.parent if missing.parent.exists() else Path.home())
        if box.clickedButton() is file_btn:
            path, _ = QFileDialog.getOpenFileName(self, f"Where is {missing.name}?", start, VIDEO_FILTER)
        elif box.clickedButton() is dir_btn:
            path = QFileDialog.getExistingDirectory(self, f"Where is {missing.name}?", start)
        else:
            return None
        return Path(path) if path else None

    # ------------------------------------------------------------------ opening
    def open_path(self, path: str | os.PathLike) -> bool:
        """Open a project file, or start a new project on a video or image folder."""
        path = Path(path)
        if path.suffix == PROJECT_SUFFIX:
            return self.open_project(path)
        return self.new_project_from(path)

    def new_project_from(self, video: str | os.PathLike) -> bool:
        try:
            project = new_project(video)
        except (HierfaceError, OSError) as exc:
            self.show_error(exc, "Cannot open the video")
            return False
        if not self.confirm_discard():
            return False
        self._show_project(project, None)
        self.statusBar().showMessage(
            f"{project.video.name}: {project.n_frames} frames of {project.image_size[0]}x{project.image_size[1]}. "
            "Place the template (T) on a first frame", 10000)
        side = landmarks_path_for(project.video)       # sample.mp4 -> sample.landmarks.json (hierface demo)
        if side.is_file() and self.ask_load_landmarks(project.video, side) and self.import_json(side):
            n = sum(st != "empty" for st in self.session.states)
            self.statusBar().showMessage(f"loaded {side.name}: {n} labelled frames (Ctrl+Z unloads them)", 10000)
        return True

    def open_project(self, path: str | os.PathLike) -> bool:
        path = Path(os.path.abspath(path))
        recovery = None
        dirty = False
        try:
            found = find_recovery(path)
            if found is not None:
                choice = self.ask_recovery(path, found)
                if choice == "cancel":
                    return False
                if choice == "recover":
                    project, _orig = read_recovery(found)
                    recovery = found
                else:
                    remove_recovery(found)
            if recovery is None:
                try:
                    project = load_project(path)
                except ProjectVideoMissing as missing:
                    video = self.locate_video(missing.video)
                    if video is None:
                        raise
                    project = load_project(path, video=video)
                    dirty = True
        except (HierfaceError, OSError) as exc:
            self.show_error(exc, "Cannot open the project")
            return False
        if not self.confirm_discard():
            return False
        self._show_project(project, path, dirty=dirty or recovery is not None, recovery=recovery)
        self._add_recent(path)
        if dirty and recovery is None:
            self.statusBar().showMessage(f"the video is now {project.video}; save the project to keep that", 10000)
        return True

    def recover_untitled(self) -> bool:
        """Offer the newest recovery copy of a never-saved project, if there is one."""
        found = self.autosaver.untitled_recoveries()
        if not found:
            return False
        choice = self.ask_recovery(None, found[0])
        if choice == "discard":
            remove_recovery(found[0])
            return False
        if choice != "recover":
            return False
        try:
            project, _orig = read_recovery(found[0])
        except (HierfaceError, OSError) as exc:
            self.show_error(exc, "Cannot recover the project")
            return False
        self._show_project(project, None, dirty=True, recovery=found[0])
        return True

    def _show_project(self, project, path: Path | None, *, dirty: bool = False, recovery: Path | None = None) -> None:
        self.autosaver.discard()          # the old project's changes were saved or given up by now
        self.session.set_project(project, path, dirty=dirty)
        self.autosaver.adopt(recovery)
        self.tabs.setCurrentWidget(self.editor)
        self.editor.canvas.setFocus()

    # ------------------------------------------------------------------ saving
    def save(self) -> bool:
        s = self.session
        if s.project is None:
            return False
        if s.path is None:
            return self._menu_save_as()
        return self.save_as(s.path)

    def save_and_train(self) -> bool:
        """Save the project (as Ctrl+S, a new one asks where) and train its model when the save succeeded."""
        return self.save() and self.training.train_panel.train()

    def save_as(self, path: str | os.PathLike) -> bool:
        s = self.session
        if s.project is None:
            return False
        path = Path(os.path.abspath(path))
        if path.suffix != PROJECT_SUFFIX:
            path = path.with_name(path.name + PROJECT_SUFFIX)
        view = self.editor.view_state()
        s.set_view_state(view)
        try:
            save_project(path, s.project)
        except (HierfaceError, OSError) as exc:
            self.show_error(self._plain_write_error(exc, path), "Cannot save the project")
            return False
        self.autosaver.discard()
        s.mark_saved(path)
        self._add_recent(path)
        self.statusBar().showMessage(f"saved {path}", 5000)
        return True

    @staticmethod
    def _plain_write_error(exc: Exception, path: Path) -> Exception:
        """A write refused for lack of permission, said plainly (with what to do); other errors as they are."""
        problem = permission_problem(exc)
        if problem is None:
            return exc
        return HierfaceError(f"cannot write {path}: {problem}; choose a folder you can write to")

    # ------------------------------------------------------------------ import / export
    def import_json(self, path: str | os.PathLike) -> bool:
        try:
            seq = read_landmarks_json(path)
            self.session.replace_landmarks(seq, f"Import {Path(path).name}")
            return not self.session.busy
        except (HierfaceError, OSError) as exc:
            self.show_error(exc, "Cannot import the landmarks")
            return False

    def import_pts_folder(self, folder: str | os.PathLike) -> bool:
        try:
            seq = read_pts_per_frame(folder, self.session.n_frames)
            self.session.replace_landmarks(seq, f"Import {Path(folder).name}/*.pts")
            return not self.session.busy
        except (HierfaceError, OSError) as exc:
            self.show_error(exc, "Cannot import the landmarks")
            return False

    def import_shape(self, path: str | os.PathLike) -> bool:
        """Put the shape of one .pts file (82 points, or 68 iBUG converted) on the current frame."""
        s = self.session
        try:
            pts = read_shape_pts(path)
        except (HierfaceError, OSError) as exc:
            self.show_error(exc, "Cannot import the shape")
            return False
        ok = s.edit_points(s.current_frame, pts, f"Import shape {Path(path).name}")
        if ok:
            s.set_selection(np.ones(len(pts), bool))
        return ok

    def _export_seq(self) -> LandmarkSequence:
        p = self.session.project
        seq = p.landmarks
        return LandmarkSequence(seq.points, seq.states, p.image_size, p.fps, p.video.name,
                                seq.provenance or "hierface editor")

    def _project_files(self) -> dict[str, Path | None]:
        """The project's own files, which an export never replaces (docs/adr/0008)."""
        s = self.session
        return {"project": s.path, "project's landmarks": landmarks_path_for(s.path) if s.path else None,
                "video": s.project.video}

    def export_json(self, path: str | os.PathLike) -> bool:
        """Export the landmarks as landmark JSON; replaces only an earlier export nobody has edited since."""
        try:
            check_outputs({"the export": (path, "export")}, self._project_files())
            write_landmarks_json(path, self._export_seq(), output_of=EDITOR_EXPORT)
        except (HierfaceError, OSError) as exc:
            self.show_error(self._plain_write_error(exc, Path(path)), "Cannot export the landmarks")
            return False
        self.statusBar().showMessage(f"exported {path}", 5000)
        return True

    def export_pts(self, folder: str | os.PathLike) -> bool:
        """Export one ``.pts`` file per labelled frame into ``folder``, which must be new or empty
        (a ``.pts`` file has no room for hierface's mark: one there may be someone's hand-made points)."""
        folder = Path(folder)
        try:
            if folder.exists() and (not folder.is_dir() or any(True for _ in folder.iterdir())):
                raise OutputError(f"{folder} is not an empty folder; the .pts export goes into a new or empty "
                                  "folder, so that it replaces nobody's points. Choose or make an empty folder")
            n = write_pts_per_frame(folder, self._export_seq(), stem=self.session.project.video.stem)
        except (HierfaceError, OSError) as exc:
            self.show_error(self._plain_write_error(exc, Path(folder)), "Cannot export the landmarks")
            return False
        self.statusBar().showMessage(f"wrote {n} .pts files to {folder}", 5000)
        return True

    # ------------------------------------------------------------------ menus (dialogs)
    def _start_dir(self) -> str:
        s = self.session
        if s.path is not None:
            return str(s.path.parent)
        if s.project is not None:
            return str(s.project.video.parent)
        return str(self.settings.value("dirs/last", str(Path.home())))

    def _menu_new_video(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "New project from a video", self._start_dir(), VIDEO_FILTER)
        if path:
            self.settings.setValue("dirs/last", str(Path(path).parent))
            self.new_project_from(path)

    def _menu_new_folder(self) -> None:
        path = QFileDialog.getExistingDirectory(
            self, f"New project from a folder of images ({', '.join(IMAGE_EXTENSIONS)})", self._start_dir())
        if path:
            self.new_project_from(path)

    def _menu_open(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open project", self._start_dir(), PROJECT_FILTER)
        if path:
            self.open_project(path)

    def _menu_save_as(self) -> bool:
        s = self.session
        if s.project is None:
            return False
        suggested = proposed_save_path(s.path, s.project.video, is_writable=writable_folder)  # (tests replace it)
        path, _ = QFileDialog.getSaveFileName(self, "Save project as", str(suggested), PROJECT_FILTER)
        return bool(path) and self.save_as(path)

    def _menu_import_json(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Import landmarks", self._start_dir(),
                                              "Landmark JSON (*.json);;All files (*)")
        if path:
            self.import_json(path)

    def _menu_import_pts_folder(self) -> None:
        path = QFileDialog.getExistingDirectory(self, "Import a folder of .pts files (one per frame)",
                                                self._start_dir())
        if path:
            self.import_pts_folder(path)

    def _menu_import_shape(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Import a shape onto this frame", self._start_dir(),
                                              "Point files (*.pts);;All files (*)")
        if path:
            self.import_shape(path)

    def _menu_export_json(self) -> None:
        s = self.session
        default = str((s.path or s.project.video).with_suffix("")) + ".landmarks.json"
        path, _ = QFileDialog.getSaveFileName(self, "Export landmarks", default, "Landmark JSON (*.json)")
        if path:
            self.export_json(path)

    def _menu_export_pts(self) -> None:
        path = QFileDialog.getExistingDirectory(self, "Export .pts files into folder", self._start_dir())
        if path:
            self.export_pts(path)

    def _about(self) -> None:
        box = QMessageBox(QMessageBox.Icon.Information, f"About {APP_NAME}",
                          f"<b>{APP_NAME} {__version__}</b><br>Speech-driven facial animation with a "
                          "hierarchical model (Cosker et al. 2004).<br>Landmark editor with ASM bootstrapping.",
                          QMessageBox.StandardButton.Ok, self)
        box.open()
        self.message_boxes.append(box)

    # ------------------------------------------------------------------ recent files
    def recent_files(self) -> list[str]:
        v = self.settings.value("recent_files", [])
        if isinstance(v, str):
            v = [v]
        return [str(x) for x in (v or [])]

    def _add_recent(self, path: Path) -> None:
        items = [str(path)] + [p for p in self.recent_files() if p != str(path)]
        self.settings.setValue("recent_files", items[:MAX_RECENT])

    def _fill_recent(self) -> None:
        self.recent_menu.clear()
        files = self.recent_files()
        for p in files:
            act = self.recent_menu.addAction(p)
            act.setEnabled(Path(p).exists())
            act.triggered.connect(lambda _=False, path=p: self.open_project(path))
        if not files:
            self.recent_menu.addAction("(none)").setEnabled(False)
        else:
            self.recent_menu.addSeparator()
            self.recent_menu.addAction("Clear the List").triggered.connect(
                lambda: self.settings.setValue("recent_files", []))

    # ------------------------------------------------------------------ closing
    def stop_for_signal(self, signum: int) -> None:
        """Close as a logout or a Ctrl-C in the terminal asks (SIGTERM, SIGINT, SIGHUP): no question, and unsaved
        edits are kept as the recovery copy, which the next start offers (nothing saved is replaced)."""
        import signal as _signal

        name = _signal.Signals(signum).name
        self.stopped_by = int(signum)
        if self.session.modified:
            path = self.autosaver.write_now(wait=True)
            print(f"hierface: stopped by {name}; the unsaved changes are kept in {path} (offered when hierface "
                  "starts again)", file=sys.stderr)
        else:
            print(f"hierface: stopped by {name}", file=sys.stderr)
        for _ in range(10):          # a question open (its own event loop) is answered "cancel" first
            modal = QApplication.activeModalWidget()
            if modal is None:
                break
            modal.close()
        self.close()

    def closeEvent(self, ev) -> None:
        if self.session.busy:
            self.editor.asm.cancel()
        stopped = self.stopped_by is not None
        if not stopped and not self.confirm_discard():
            ev.ignore()
            return
        self.playback.shutdown()
        self.training.shutdown()
        self.pool.shutdown(10000)
        self.editor.shutdown()
        if not (stopped and self.session.modified):
            self.autosaver.discard()       # (stopped with unsaved edits: the recovery copy keeps them)
        QApplication.instance().removeEventFilter(self._text_keys)
        self.settings.setValue("window/geometry", self.saveGeometry())
        ev.accept()

