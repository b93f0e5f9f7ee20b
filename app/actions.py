"""Every command of the application, its shortcuts, and the mouse gestures: one table.

The menus, the shortcuts and the help overlay (F1) are all built from
:data:`ACTIONS` and :data:`MOUSE`, so the overlay can never disagree with the keys.
"""

from __future__ import annotations

from dataclasses import dataclass

from PySide6.QtCore import QObject, Qt
from PySide6.QtGui import QAction, QKeySequence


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
    ActionSpec("new_video", "&New Project from Video…", ("Ctrl+N",), "File"),
    ActionSpec("new_folder", "New Project from &Image Folder…", ("Ctrl+Shift+N",), "File"),
    ActionSpec("open", "&Open Project…", ("Ctrl+O",), "File"),
    ActionSpec("save", "&Save", ("Ctrl+S",), "File"),
    ActionSpec("save_as", "Save &As…", ("Ctrl+Shift+S",), "File"),
    ActionSpec("import_json", "Import Landmarks (JSON)…", (), "File"),
    ActionSpec("import_pts_folder", "Import Landmarks (.pts per Frame)…", (), "File"),
    ActionSpec("import_shape", "Import Shape onto This Frame (.pts, 82 or iBUG 68)…", (), "File"),
    ActionSpec("export_json", "Export Landmarks (JSON)…", (), "File"),
    ActionSpec("export_pts", "Export Landmarks (.pts per Frame)…", (), "File"),
    ActionSpec("quit", "&Quit", ("Ctrl+Q",), "File"),
    # Edit
    ActionSpec("undo", "&Undo", ("Ctrl+Z",), "Edit"),
    ActionSpec("redo", "&Redo", ("Ctrl+Shift+Z", "Ctrl+Y"), "Edit"),
    ActionSpec("select_all", "Select &All Points", ("Ctrl+A",), "Edit", E),
    ActionSpec("select_none", "Select &None", ("Ctrl+D",), "Edit", E),
    ActionSpec("toggle_fixed", "&Fix / Unfix Selected Points", ("F",), "Edit", E,
               "Fix / unfix the selected points (the ASM keeps fixed points where they are)"),
    # Frame (annotation)
    ActionSpec("place_template", "Place the &Template", ("T",), "Annotate", E,
               "Place the 82-point template on this frame (then move, scale, rotate it)"),
    ActionSpec("copy_previous", "&Copy Previous Frame's Points", ("C",), "Annotate", E,
               "Copy the previous labelled frame's points onto this frame"),
    ActionSpec("confirm", "C&onfirm Frame", ("Return", "Enter"), "Annotate", E),
    ActionSpec("confirm_next", "Confirm and Go to Next Frame to Review", ("Ctrl+Return",), "Annotate", E),
    ActionSpec("unconfirm", "&Mark Frame for Review", ("Shift+Return",), "Annotate", E),
    ActionSpec("clear_frame", "Clear Frame's Points", ("Delete",), "Annotate", E),
    ActionSpec("asm_frame", "&Fit ASM to This Frame", ("R",), "Annotate", E,
               "Run the ASM on this frame (from its points, or from the nearest labelled frame)"),
    ActionSpec("asm_next", "&Label Next N Frames with the ASM", ("Shift+R",), "Annotate", E,
               "Run the ASM on the next N frames (N is set in the side panel)"),
    ActionSpec("cancel_job", "Cancel the Running ASM", ("Esc",), "Annotate", E,
               "Cancel the running ASM (or clear the selection)"),
    # Go
    ActionSpec("next_frame", "&Next Frame", ("Right", "D"), "Go", E),
    ActionSpec("prev_frame", "&Previous Frame", ("Left", "A"), "Go", E),
    ActionSpec("forward_10", "Forward 10 Frames", ("PgDown", "Shift+Right"), "Go", E),
    ActionSpec("back_10", "Back 10 Frames", ("PgUp", "Shift+Left"), "Go", E),
    ActionSpec("first_frame", "First Frame", ("Home",), "Go", E),
    ActionSpec("last_frame", "Last Frame", ("End",), "Go", E),
    ActionSpec("next_review", "Next Frame to &Review", ("N",), "Go", E,
               "Next frame to review (labelled by the ASM, not confirmed)"),
    ActionSpec("prev_review", "Previous Frame to Review", ("Shift+N",), "Go", E),
    # View
    ActionSpec("fit_view", "&Fit Image", ("Ctrl+0", "0"), "View", E),
    ActionSpec("zoom_face", "&Zoom to the Face", ("Z",), "View", E),
    ActionSpec("zoom_in", "Zoom &In", ("+", "="), "View", E),
    ActionSpec("zoom_out", "Zoom &Out", ("-",), "View", E),
    ActionSpec("show_lines", "Contour &Lines", ("L",), "View", E),
    ActionSpec("show_numbers", "Point &Numbers", ("I",), "View", E),
    # Help
    ActionSpec("help", "&Keyboard and Mouse…", ("F1", "?"), "Help", None, "Show / hide this help"),
    ActionSpec("about", "&About hierface", (), "Help"),
)

CHECKABLE = {"show_lines": True, "show_numbers": False}

#: Mouse gestures on the canvas, for the help overlay: (gesture, what it does).
MOUSE: tuple[tuple[str, str], ...] = (
    ("Drag a point", "move it (or all selected points, if it is selected)"),
    ("Drag on the image", "select the points inside the box (Shift: add)"),
    ("Click / Ctrl+click", "select a point / add or remove it"),
    ("Double-click a point", "select its whole group (Shift: add)"),
    ("Drag a corner handle", "scale the selection about its centre"),
    ("Drag the round handle", "rotate the selection about its centre"),
    ("Shift+drag / Ctrl+drag", "scale / rotate the selection (on a selected point)"),
    ("Wheel", "zoom about the cursor"),
    ("Right or middle drag", "pan"),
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


def help_sections() -> list[tuple[str, list[tuple[str, str]]]]:
    """``[(section, [(keys, description), ...]), ...]`` for the help overlay."""
    order = ["Go", "Annotate", "Edit", "View", "File", "Help"]
    sections: dict[str, list[tuple[str, str]]] = {s: [] for s in order}
    for spec in ACTIONS:
        if not spec.keys or spec.name in ("quit",):
            continue
        keys = [k for k in spec.keys if k != "Enter"]
        sections.setdefault(spec.section, []).append((" / ".join(key_text(k) for k in keys), spec.description))
    out = [(s, rows) for s, rows in sections.items() if rows]
    out.append(("Mouse", list(MOUSE)))
    return out
