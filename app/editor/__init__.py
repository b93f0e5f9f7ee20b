"""The landmark editor workspace: canvas, shape item, timeline, side panels, ASM controls.

One widget per module; :class:`app.editor.workspace.EditorWorkspace` puts them together.
"""
