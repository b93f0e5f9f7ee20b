"""The editor workspace (the main window's first tab): canvas, side panel, timeline, toolbar.

It connects the widgets to the :class:`~app.session.Session` (the widgets show what the
session holds; user actions call the session's editing methods) and owns the frame
loader and the ASM controller.
"""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import QRectF, Qt, QTimer, Signal
from PySide6.QtWidgets import (
    QHBoxLayout,
    QLabel,
    QScrollArea,
    QSizePolicy,
    QSpinBox,
    QSplitter,
    QToolBar,
    QVBoxLayout,
    QWidget,
)

from hierface_core.annotation.face_detect import detect_face, template_on_face
from hierface_core.files.landmarks import N_POINTS, point_group
from hierface_core.files.project import ViewState

from ..resources import template
from ..session import Session
from ..video_frames import FrameLoader
from ..workers import WorkerPool
from .asm_jobs import AsmController
from .asm_panel import DEFAULT_NEXT, AsmPanel
from .canvas import LandmarkCanvas
from .side_panel import SidePanel
from .timeline import STATE_COLOURS, FrameTimeline

#: Height of a placed template as a fraction of the visible part of the image.
TEMPLATE_HEIGHT = 0.55


def template_points(view_rect: tuple[float, float, float, float]) -> np.ndarray:
    """The 82-point template, upright, centred in ``view_rect`` (x, y, w, h), ``(82, 2)``."""
    base = template()
    lo, hi = base.min(0), base.max(0)
    x, y, w, h = view_rect
    s = TEMPLATE_HEIGHT * min(w, h) / (hi[1] - lo[1])
    centre = 0.5 * (lo + hi)
    return (base - centre) * s + np.array([x + w / 2, y + h / 2])


class EditorWorkspace(QWidget):
    """The landmark editor.

    Signals
    -------
    error(object)
        An exception to show the user (the main window shows a dialog).
    status(str)
        A status bar message.
    """

    title = "Editor"
    error = Signal(object)
    status = Signal(str)

    def __init__(self, session: Session, actions: dict, pool: WorkerPool | None = None, parent=None):
        super().__init__(parent)
        self.session = session
        self.actions = actions
        self.loader: FrameLoader | None = None
        self._pending_view: tuple | None = None

        self.canvas = LandmarkCanvas()
        self.timeline = FrameTimeline()
        self.side = SidePanel(actions)
        self.asm_panel = AsmPanel(actions)
        self.side.add_section(self.asm_panel)
        self.side.finish()
        self.asm = AsmController(session, pool, self)

        # toolbar
        self.toolbar = QToolBar("Editor")
        self.toolbar.setObjectName("editorToolbar")
        self.toolbar.setMovable(False)
        self.toolbar.setToolButtonStyle(Qt.ToolButtonStyle.ToolButtonTextOnly)
        for name in ("first_frame", "prev_frame"):
            self.toolbar.addAction(actions[name])
        self.frame_spin = QSpinBox()
        self.frame_spin.setRange(0, 0)
        self.frame_spin.setKeyboardTracking(False)
        self.frame_spin.setFocusPolicy(Qt.FocusPolicy.ClickFocus)
        self.frame_spin.setToolTip("Go to frame")
        self.frame_spin.valueChanged.connect(session.set_current_frame)
        self.frame_spin.editingFinished.connect(lambda: self.canvas.setFocus())
        self.toolbar.addWidget(self.frame_spin)
        self.frame_total = QLabel(" / 0 ")
        self.toolbar.addWidget(self.frame_total)
        for name in ("next_frame", "last_frame", "next_review"):
            self.toolbar.addAction(actions[name])
        self.toolbar.addSeparator()
        for name in ("place_template", "copy_previous", "confirm"):
            self.toolbar.addAction(actions[name])
        self.toolbar.addSeparator()
        for name in ("asm_frame", "asm_next"):
            self.toolbar.addAction(actions[name])
        self.toolbar.addSeparator()
        for name in ("undo", "redo"):
            self.toolbar.addAction(actions[name])
        spacer = QWidget()
        spacer.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Preferred)
        self.toolbar.addWidget(spacer)
        for name in ("fit_view", "zoom_face", "help"):
            self.toolbar.addAction(actions[name])
        self._short_texts()

        # layout
        side_scroll = QScrollArea()
        side_scroll.setWidget(self.side)
        side_scroll.setWidgetResizable(True)
        side_scroll.setFrameShape(QScrollArea.Shape.NoFrame)
        side_scroll.setMinimumWidth(270)
        side_scroll.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        split = QSplitter(Qt.Orientation.Horizontal)
        split.addWidget(self.canvas)
        split.addWidget(side_scroll)
        split.setStretchFactor(0, 1)
        split.setStretchFactor(1, 0)
        split.setCollapsible(0, False)
        split.setSizes([1000, 290])
        self.splitter = split

        self.legend = QLabel()
        self.legend.setTextFormat(Qt.TextFormat.RichText)
        bottom = QHBoxLayout()
        bottom.setContentsMargins(10, 0, 10, 6)
        bottom.addWidget(self.legend)
        bottom.addStretch(1)
        self.position_label = QLabel("")
        self.position_label.setStyleSheet("color: palette(mid);")
        bottom.addWidget(self.position_label)

        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.setSpacing(0)
        lay.addWidget(self.toolbar)
        lay.addWidget(split, 1)
        lay.addWidget(self.timeline)
        lay.addLayout(bottom)

        self._connect()
        self._view_timer = QTimer(self)
        self._view_timer.setSingleShot(True)
        self._view_timer.setInterval(300)
        self._view_timer.timeout.connect(self._store_view)
        self.set_enabled(False)

    def _short_texts(self) -> None:
        texts = {"first_frame": "|◀", "prev_frame": "◀", "next_frame": "▶", "last_frame": "▶|",
                 "next_review": "Next to review", "place_template": "Template", "copy_previous": "Copy prev.",
                 "confirm": "✓ Confirm", "asm_frame": "Fit ASM", "asm_next": "Label next N",
                 "undo": "Undo", "redo": "Redo", "fit_view": "Fit", "zoom_face": "Face", "help": "?"}
        for name, text in texts.items():
            self.actions[name].setIconText(text)

    # ------------------------------------------------------------------ wiring
    def _connect(self) -> None:
        s, a = self.session, self.actions
        s.project_changed.connect(self._project_changed)
        s.frames_changed.connect(self._frames_changed)
        s.current_frame_changed.connect(self._frame_changed)
        s.selection_changed.connect(self._selection_changed)
        s.busy_changed.connect(self._busy_changed)
        self.timeline.seek_requested.connect(s.set_current_frame)
        self.canvas.shape.edit_finished.connect(self._shape_edited)
        self.canvas.shape.selection_requested.connect(s.set_selection)
        self.canvas.shape.fix_requested.connect(lambda m: s.toggle_fixed(s.current_frame, m))
        self.canvas.shape.hovered.connect(self._hovered)
        self.canvas.view.box_selected.connect(self._box_selected)
        self.canvas.view.background_clicked.connect(self._background_clicked)
        self.canvas.view.sigRangeChanged.connect(lambda *_: self._view_timer.start())
        self.canvas.cursor_moved.connect(self._cursor_moved)
        self.side.group_clicked.connect(lambda name, add: s.select_group(name, add=add))
        self.asm.running_changed.connect(self.asm_panel.set_running)
        self.asm.progress.connect(self.asm_panel.show_progress)
        self.asm.failed.connect(self.error)
        self.asm.finished.connect(self._asm_finished)
        self.asm_panel.next_count_changed.connect(lambda n: s.update_settings(asm_next=int(n)))

        handlers = {
            "next_frame": lambda: s.step(1), "prev_frame": lambda: s.step(-1),
            "forward_10": lambda: s.step(10), "back_10": lambda: s.step(-10),
            "first_frame": lambda: s.set_current_frame(0), "last_frame": lambda: s.set_current_frame(s.n_frames - 1),
            "next_review": lambda: self.go_to_review(1), "prev_review": lambda: self.go_to_review(-1),
            "place_template": self.place_template, "copy_previous": self.copy_previous,
            "confirm": lambda: self.confirm(), "confirm_next": lambda: self.confirm(go_next=True),
            "unconfirm": lambda: s.set_state(s.current_frame, "automatic"),
            "clear_frame": lambda: s.clear_frame(s.current_frame),
            "toggle_fixed": lambda: s.toggle_fixed(s.current_frame, s.selection),
            "select_all": lambda: s.set_selection(np.ones(N_POINTS, bool)),
            "select_none": lambda: s.set_selection(np.zeros(N_POINTS, bool)),
            "asm_frame": self.asm.run_this_frame,
            "asm_next": lambda: self.asm.run_next(self.asm_panel.next_count.value()),
            "cancel_job": self.cancel_or_deselect,
            "fit_view": self.canvas.fit, "zoom_face": self.zoom_face,
            "zoom_in": lambda: self.canvas.zoom_by(1.25), "zoom_out": lambda: self.canvas.zoom_by(0.8),
        }
        for name, fn in handlers.items():
            a[name].triggered.connect(lambda _=False, f=fn: f())
        a["show_lines"].toggled.connect(lambda on: self.canvas.shape.set_display(lines=on))
        a["show_numbers"].toggled.connect(lambda on: self.canvas.shape.set_display(numbers=on))
        self._editor_actions = [n for n in handlers] + ["show_lines", "show_numbers"]

    def editor_action_names(self) -> list[str]:
        return list(self._editor_actions)

    def set_enabled(self, on: bool) -> None:
        for name in self._editor_actions:
            self.actions[name].setEnabled(on)
        self.frame_spin.setEnabled(on)
        self.canvas.setEnabled(on)

    # ------------------------------------------------------------------ session -> widgets
    def _project_changed(self) -> None:
        s = self.session
        self._close_loader()
        p = s.project
        self.canvas.clear_image()
        self.canvas._size = None
        if p is None:
            self.timeline.set_states([])
            self.canvas.shape.set_shape(None)
            self.set_enabled(False)
            self.canvas.show_hint("Open a project or a video (File menu) to start")
            return
        self.set_enabled(True)
        self.loader = FrameLoader(p.video, p.n_frames, parent=self)
        self.loader.frame_ready.connect(self._frame_ready)
        self.loader.failed.connect(self._frame_failed)
        self.frame_spin.blockSignals(True)
        self.frame_spin.setRange(0, p.n_frames - 1)
        self.frame_spin.blockSignals(False)
        self.frame_total.setText(f" / {p.n_frames - 1} ")
        self.timeline.set_states(p.landmarks.states)
        self.asm_panel.next_count.blockSignals(True)
        self.asm_panel.next_count.setValue(int(p.settings.get("asm_next", DEFAULT_NEXT)))
        self.asm_panel.next_count.blockSignals(False)
        self._pending_view = p.view.rect
        self._update_counts()
        self._frame_changed(s.current_frame)

    def _frames_changed(self, frames) -> None:
        s = self.session
        self.timeline.update_states(frames, s.states)
        self._update_counts()
        if s.current_frame in frames:
            self._show_shape()

    def _frame_changed(self, index: int) -> None:
        s = self.session
        if s.project is None:
            return
        self.frame_spin.blockSignals(True)
        self.frame_spin.setValue(index)
        self.frame_spin.blockSignals(False)
        self.timeline.set_current(index)
        img = self.loader.frame(index) if self.loader is not None else None
        if img is not None:
            self.canvas.set_frame_image(index, img)
            self._restore_view()
        elif self.loader is not None:
            self.loader.request(index)
        else:
            return
        if img is not None:
            self.loader.request(index)      # keeps the read-ahead going
        self._show_shape()
        self._view_timer.start()

    def _frame_ready(self, index: int) -> None:
        if self.loader is None or self.sender() is not self.loader:
            return       # a report of a loader closed since
        if index == self.session.current_frame and self.canvas.shown_frame != index:
            img = self.loader.frame(index)
            if img is not None:
                self.canvas.set_frame_image(index, img)
                self._restore_view()
                self._show_shape()

    def _frame_failed(self, index: int, message: str) -> None:
        if self.loader is None or self.sender() is not self.loader:
            return
        self.status.emit(message)
        if index == self.session.current_frame:
            self.canvas.show_hint(f"frame {index} cannot be decoded: {message}")

    def _restore_view(self) -> None:
        if self._pending_view is not None:
            rect, self._pending_view = self._pending_view, None
            self.canvas.set_view_rect(rect)

    def _show_shape(self) -> None:
        s = self.session
        f = s.current_frame
        data = s.frame_data(f)
        loaded = self.canvas.shown_frame == f
        self.canvas.shape.set_shape(data.points, data.fixed)
        self.canvas.shape.set_selection(s.selection)
        self.canvas.shape.set_editable(loaded and not s.busy)
        self.side.show_frame(f, s.n_frames, data.state)
        self.side.show_selection(s.selection, data.fixed)
        if not loaded:
            self.canvas.show_hint(f"decoding frame {f}…")
        elif data.points is None:
            self.canvas.show_hint("Empty frame:  T  places the template  ·  C  copies the previous frame"
                                  "  ·  R  fits the ASM")
        elif s.busy:
            self.canvas.show_hint("the ASM is running: Esc cancels")
        else:
            self.canvas.show_hint(None)

    def _selection_changed(self) -> None:
        s = self.session
        self.canvas.shape.set_selection(s.selection)
        if s.project is not None:
            self.side.show_selection(s.selection, s.project.fixed[s.current_frame])

    def _busy_changed(self, busy: bool) -> None:
        for name in ("undo", "redo"):
            self.actions[name].setEnabled(not busy and (self.session.undo_stack.canUndo() if name == "undo"
                                                        else self.session.undo_stack.canRedo()))
        if self.session.project is not None:
            self._show_shape()

    def _update_counts(self) -> None:
        states = self.session.states
        n = len(states)
        c = sum(1 for x in states if x == "confirmed")
        a = sum(1 for x in states if x == "automatic")
        self.side.show_counts(states)

        def chip(state, label, count):
            col = STATE_COLOURS[state]
            return (f"<span style='color: rgb({col.red()},{col.green()},{col.blue()}); font-size: 14px;'>■</span>"
                    f"&nbsp;{label} <b>{count}</b>")
        self.legend.setText("&nbsp;&nbsp;&nbsp;&nbsp;".join(
            [chip("confirmed", "confirmed", c), chip("automatic", "to review", a), chip("empty", "empty", n - c - a)]))

    def _store_view(self) -> None:
        s = self.session
        if s.project is not None and self.canvas.image_size is not None:
            s.set_view_state(ViewState(s.current_frame, self.canvas.view_rect()))
            self.position_label.setText(f"zoom {self.canvas.zoom_percent():.0f}%")

    def view_state(self) -> ViewState:
        s = self.session
        rect = self.canvas.view_rect() if self.canvas.image_size is not None else None
        return ViewState(s.current_frame, rect)

    # ------------------------------------------------------------------ user actions
    def _shape_edited(self, points, text: str) -> None:
        s = self.session
        s.edit_points(s.current_frame, points, text)
        self._show_shape()

    def _box_selected(self, rect: QRectF, modifiers) -> None:
        s = self.session
        pts = self.canvas.shape.points
        if pts is None:
            return
        inside = ((pts[:, 0] >= rect.left()) & (pts[:, 0] <= rect.right())
                  & (pts[:, 1] >= rect.top()) & (pts[:, 1] <= rect.bottom()))
        if modifiers & (Qt.KeyboardModifier.ShiftModifier | Qt.KeyboardModifier.ControlModifier):
            inside = inside | s.selection
        s.set_selection(inside)

    def _background_clicked(self, modifiers) -> None:
        if not modifiers & (Qt.KeyboardModifier.ShiftModifier | Qt.KeyboardModifier.ControlModifier):
            self.session.set_selection(np.zeros(N_POINTS, bool))

    def _hovered(self, index: int) -> None:
        if index >= 0:
            pts = self.canvas.shape.points
            fixed = self.canvas.shape._fixed[index]
            self.status.emit(f"point {index} ({point_group(index).replace('_', ' ')})"
                             f"{', fixed' if fixed else ''}: x {pts[index, 0]:.1f}, y {pts[index, 1]:.1f}")

    def _cursor_moved(self, x: float, y: float) -> None:
        if self.canvas.image_size is not None:
            self.position_label.setText(f"x {x:7.1f}   y {y:7.1f}   zoom {self.canvas.zoom_percent():.0f}%")

    def place_template(self) -> None:
        """The template on the face found in the frame shown, scaled to it; in the view's centre when no face
        is found (and the status bar says so)."""
        s = self.session
        if s.project is None:
            return
        pts, where = template_points(self.canvas.view_rect()), "in the middle of the view: no face was found here"
        image = self.canvas.shown_image if self.canvas.shown_frame == s.current_frame else None
        if image is not None:
            face = detect_face(image)
            if face is not None:
                pts, where = template_on_face(pts, face), "on the face found in the frame"
        if s.edit_points(s.current_frame, pts, "Place template"):
            s.set_selection(np.ones(N_POINTS, bool))
            self.status.emit(f"template placed {where}: drag it, scale it with the corner handles, rotate it "
                             "with the round handle; double-click a point to work on its group")

    def copy_previous(self) -> None:
        s = self.session
        if s.project is None:
            return
        src = None
        for k in range(s.current_frame - 1, -1, -1):
            if s.states[k] != "empty":
                src = k
                break
        if src is None:
            self.status.emit("no labelled frame before this one to copy from")
            return
        if s.copy_from(src, s.current_frame):
            self.status.emit(f"copied the points of frame {src}")

    def confirm(self, *, go_next: bool = False) -> None:
        s = self.session
        if s.project is None:
            return
        s.set_state(s.current_frame, "confirmed")
        if go_next:
            self.go_to_review(1)

    def go_to_review(self, direction: int) -> None:
        s = self.session
        k = s.find_frame("automatic", direction)
        if k is None:
            self.status.emit("no frame to review " + ("after" if direction > 0 else "before") + " this one")
            return
        s.set_current_frame(k)

    def zoom_face(self) -> None:
        pts = self.canvas.shape.points
        if pts is not None:
            self.canvas.zoom_to_points(pts)

    def cancel_or_deselect(self) -> None:
        if not self.asm.cancel():
            self.session.set_selection(np.zeros(N_POINTS, bool))

    def _asm_finished(self, text: str) -> None:
        self.asm_panel.show_status(text)
        self.status.emit(text)

    def _close_loader(self) -> None:
        if self.loader is not None:
            loader, self.loader = self.loader, None
            loader.frame_ready.disconnect(self._frame_ready)
            loader.failed.disconnect(self._frame_failed)
            loader.close()
            loader.deleteLater()

    def shutdown(self) -> None:
        self.asm.cancel()
        self._close_loader()
