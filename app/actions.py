"""Every command of the application, its shortcuts, and the mouse gestures: one table.

The menus, the shortcuts and the help overlay (F1) are all built from
:data:`ACTIONS` and :data:`MOUSE`, so the overlay can never disagree with the keys.
"""

from __future__ import annotations

from dataclasses import dataclass

from PySide6.QtCore import QEvent, QObject, Qt
from PySide6.QtGui import QAction, QKeySequence
from PySide6.QtWidgets import QAbstractSpinBox, QLineEdit, QPlainTextEdit, QTextEdit


@dataclass(frozen=True)
class ActionSpec:
    """One command.

    Attributes
    ----------
    name : str
        Key in the action dictionary.
    text : str
        Menu text.
    keys : tuple of str
        Shortcuts (QKeySequence strings); the first is shown in menus.
    section : str
        Heading of the help overlay.
    workspace : str or None
        The workspace tab the action belongs to (enabled only while it is shown);
        None for application-wide actions.
    help : str
        Help overlay text (defaults to ``text``).
    """

    name: str
    text: str
    keys: tuple[str, ...] = ()
    section: str = "File"
    workspace: str | None = None
    help: str = ""

    @property
    def description(self) -> str:
        return self.help or self.text.replace("&", "").rstrip(".…")


E = "editor"
ACTIONS: tuple[ActionSpec, ...] = (
    # File
    ActionSpec("new_video", "&New Project from Video…", ("Ctrl+N",), "File", None, "New project from a video"),
    ActionSpec("new_folder", "New Project from &Image Folder…", ("Ctrl+Shift+N",), "File", None,
               "New project from an image folder"),
    ActionSpec("open", "&Open Project…", ("Ctrl+O",), "File", None, "Open a project"),
    ActionSpec("save", "&Save", ("Ctrl+S",), "File", None, "Save the project"),
    ActionSpec("save_as", "Save &As…", ("Ctrl+Shift+S",), "File", None, "Save the project as…"),
    ActionSpec("import_json", "Import Landmarks (JSON)…", (), "File"),
    ActionSpec("import_pts_folder", "Import Landmarks (.pts per Frame)…", (), "File"),
    ActionSpec("import_shape", "Import Shape onto This Frame (.pts, 82 or iBUG 68)…", (), "File"),
    ActionSpec("export_json", "Export Landmarks (JSON)…", (), "File"),
    ActionSpec("export_pts", "Export Landmarks (.pts per Frame)…", (), "File"),
    ActionSpec("quit", "&Quit", ("Ctrl+Q",), "File"),
    # Edit
    ActionSpec("undo", "&Undo", ("Ctrl+Z",), "Edit", None, "Undo"),
    ActionSpec("redo", "&Redo", ("Ctrl+Shift+Z", "Ctrl+Y"), "Edit", None, "Redo"),
    ActionSpec("select_all", "Select &All Points", ("Ctrl+A",), "Edit", E, "Select all points"),
    ActionSpec("select_none", "Select &None", ("Ctrl+D",), "Edit", E, "Select no point"),
    ActionSpec("toggle_fixed", "&Fix / Unfix Selected Points", ("F",), "Edit", E,
               "Fix / unfix the selected points"),
    # Annotate
    ActionSpec("place_template", "Place the &Template", ("T",), "Annotate", E, "Place the 82-point template"),
    ActionSpec("copy_previous", "&Copy Previous Frame's Points", ("C",), "Annotate", E,
               "Copy the previous frame's points"),
    ActionSpec("confirm", "C&onfirm Frame", ("Return", "Enter"), "Annotate", E, "Confirm this frame"),
    ActionSpec("confirm_next", "Confirm and Go to Next Frame to Review", ("Ctrl+Return",), "Annotate", E,
               "Confirm, go to the next to review"),
    ActionSpec("unconfirm", "&Mark Frame for Review", ("Shift+Return",), "Annotate", E, "Mark this frame for review"),
    ActionSpec("clear_frame", "Clear Frame's Points", ("Delete",), "Annotate", E, "Clear this frame's points"),
    ActionSpec("asm_frame", "&Fit ASM to This Frame", ("R",), "Annotate", E, "Fit the ASM to this frame"),
    ActionSpec("asm_next", "&Label Next N Frames with the ASM", ("Shift+R",), "Annotate", E,
               "Label the next N frames with the ASM"),
    ActionSpec("cancel_job", "Cancel the Running ASM", ("Esc",), "Annotate", E,
               "Cancel the ASM / clear the selection"),
    # Go
    ActionSpec("next_frame", "&Next Frame", ("Right", "D"), "Go", E, "Next frame"),
    ActionSpec("prev_frame", "&Previous Frame", ("Left", "A"), "Go", E, "Previous frame"),
    ActionSpec("forward_10", "Forward 10 Frames", ("PgDown", "Shift+Right"), "Go", E, "10 frames forward"),
    ActionSpec("back_10", "Back 10 Frames", ("PgUp", "Shift+Left"), "Go", E, "10 frames back"),
    ActionSpec("first_frame", "First Frame", ("Home",), "Go", E, "First frame"),
    ActionSpec("last_frame", "Last Frame", ("End",), "Go", E, "Last frame"),
    ActionSpec("next_review", "Next Frame to &Review", ("N",), "Go", E, "Next frame to review (automatic)"),
    ActionSpec("prev_review", "Previous Frame to Review", ("Shift+N",), "Go", E, "Previous frame to review"),
    # View
    ActionSpec("fit_view", "&Fit Image", ("Ctrl+0", "0"), "View", E, "Fit the image"),
    ActionSpec("zoom_face", "&Zoom to the Face", ("Z",), "View", E, "Zoom to the face"),
    ActionSpec("zoom_in", "Zoom &In", ("+", "="), "View", E, "Zoom in"),
    ActionSpec("zoom_out", "Zoom &Out", ("-",), "View", E, "Zoom out"),
    ActionSpec("show_lines", "Contour &Lines", ("L",), "View", E, "Show / hide contour lines"),
    ActionSpec("show_numbers", "Point &Numbers", ("I",), "View", E, "Show / hide point numbers"),
    # Help
    ActionSpec("help", "&Keyboard and Mouse…", ("F1", "?"), "Help", None, "Show / hide this help"),
    ActionSpec("about", "&About hierface", (), "Help"),
)

CHECKABLE = {"show_lines": True, "show_numbers": False}

#: Mouse gestures on the canvas, for the help overlay: (gesture, what it does).
MOUSE: tuple[tuple[str, str], ...] = (
    ("Drag a point", "Move it (and the rest of the selection)"),
    ("Drag on the image", "Box-select (Shift adds)"),
    ("Click, Ctrl+click", "Select a point, add / remove it"),
    ("Double-click a point", "Select its group (Shift adds)"),
    ("Right-click a point", "Fix / unfix it"),
    ("Corner handle", "Scale the selection"),
    ("Round handle", "Rotate the selection"),
    ("Shift+drag, Ctrl+drag", "Scale, rotate the selection"),
    ("Wheel", "Zoom about the cursor"),
    ("Right or middle drag", "Pan"),
)

#: Keys of the Training tab's mode viewer, for the help overlay: (keys, what they do). They are the
#: view's own (the sliders' arrow keys, a shortcut local to the view for R), not window-wide actions,
#: so R there never competes with the editor's R.
TRAINING_KEYS: tuple[tuple[str, str], ...] = (
    ("Left / Right", "Move the focused mode slider"),
    ("PgUp / PgDn", "Mode slider by 1 s.d."),
    ("R", "Reset the mode sliders to the mean"),
)

#: Keys of the Playback tab (shortcuts local to it, so Space, Home, L and the arrows there never compete with
#: the editor's), for the help overlay: (keys, what they do).
PLAYBACK_KEYS: tuple[tuple[str, str], ...] = (
    ("Space", "Play / pause"),
    ("Home", "Back to the start"),
    ("Left / Right", "Previous / next frame (paused)"),
    ("L", "Loop on / off"),
    ("Ctrl+R", "Record from the microphone"),
    ("Ctrl+L", "Live microphone on / off"),
    ("Ctrl+E", "Export video, parameters, landmarks"),
)

SPECS = {a.name: a for a in ACTIONS}


def build_actions(parent: QObject) -> dict[str, QAction]:
    """One QAction per :data:`ACTIONS` entry, with its shortcuts (window-wide)."""
    out: dict[str, QAction] = {}
    for spec in ACTIONS:
        act = QAction(spec.text, parent)
        act.setObjectName(f"action_{spec.name}")
        if spec.keys:
            act.setShortcuts([QKeySequence(k) for k in spec.keys])
            act.setShortcutContext(Qt.ShortcutContext.WindowShortcut)
        tip = spec.description
        if spec.keys:
            tip += f"  ({spec.keys[0]})"
        act.setToolTip(tip)
        act.setStatusTip(spec.description)
        if spec.name in CHECKABLE:
            act.setCheckable(True)
            act.setChecked(CHECKABLE[spec.name])
        out[spec.name] = act
    return out


def key_text(key: str) -> str:
    """How a shortcut is written in the help overlay."""
    names = {"Return": "Enter", "PgDown": "PgDn", "Esc": "Esc", "Delete": "Del"}
    return "+".join(names.get(k, k) for k in key.split("+")) if key != "+" else "+"


#: Order of the help overlay's sections (filled into columns in this order).
HELP_ORDER = ("Go", "Edit", "File", "Annotate", "View", "Mouse", "Training", "Playback", "Help")


def help_sections() -> list[tuple[str, list[tuple[str, str]]]]:
    """``[(section, [(keys, description), ...]), ...]`` for the help overlay.

    Keys are ``" / "``-separated shortcuts; in the ``"Mouse"`` section they are gestures.
    """
    sections: dict[str, list[tuple[str, str]]] = {s: [] for s in HELP_ORDER}
    for spec in ACTIONS:
        if not spec.keys or spec.name in ("quit",):
            continue
        keys = [k for k in spec.keys if k != "Enter"]
        sections.setdefault(spec.section, []).append((" / ".join(key_text(k) for k in keys), spec.description))
    sections["Mouse"] = list(MOUSE)
    sections["Training"] = list(TRAINING_KEYS)
    sections["Playback"] = list(PLAYBACK_KEYS)
    return [(s, rows) for s, rows in sections.items() if rows]


_EDIT_KEYS = {Qt.Key.Key_Return, Qt.Key.Key_Enter, Qt.Key.Key_Left, Qt.Key.Key_Right, Qt.Key.Key_Up,
              Qt.Key.Key_Down, Qt.Key.Key_Home, Qt.Key.Key_End, Qt.Key.Key_Backspace, Qt.Key.Key_Delete,
              Qt.Key.Key_PageUp, Qt.Key.Key_PageDown}
_TEXT_FIELDS = (QLineEdit, QAbstractSpinBox, QTextEdit, QPlainTextEdit)


class TextFieldKeys(QObject):
    """Give typing keys to the focused text field, not to the one-key shortcuts.

    Without this, typing ``50`` + Enter in the frame box would fit the view (0) and confirm
    the frame (Enter). Install it on the application (``app.installEventFilter``).
    """

    def eventFilter(self, obj, ev) -> bool:
        if ev.type() == QEvent.Type.ShortcutOverride and isinstance(obj, _TEXT_FIELDS):
            mods = ev.modifiers() & (Qt.KeyboardModifier.ControlModifier | Qt.KeyboardModifier.AltModifier
                                     | Qt.KeyboardModifier.MetaModifier)
            text = ev.text()
            if not mods and (ev.key() in _EDIT_KEYS or (text and text.isprintable())):
                ev.accept()
                return True
        return False
