"""The hierarchy editor of the Train form: the tree of nodes (section 5), each with the template groups it covers,
its margin and texture scale; the tree shown is built, and so checked, by the core's
:class:`~hierface_core.files.hierarchy.Hierarchy`.
"""

from __future__ import annotations

import dataclasses

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QComboBox,
    QDoubleSpinBox,
    QHeaderView,
    QTreeWidget,
    QTreeWidgetItem,
    QWidget,
)

from hierface_core.errors import ConfigError
from hierface_core.files.hierarchy import (
    Hierarchy,
    NodeSpec,
)
from hierface_core.files.landmarks import GROUPS

from .model_files import template_problem


def _field_default(cls, name: str):
    f = cls.__dataclass_fields__[name]
    return f.default if f.default is not dataclasses.MISSING else f.default_factory()


@dataclasses.dataclass(frozen=True)
class NodeRow:
    """A node row not yet valid (no groups ticked): the fields of a NodeSpec, unchecked."""

    name: str
    groups: tuple
    parent: str | None
    margin: float
    texture_scale: float


class HierarchyEditor(QTreeWidget):
    """The hierarchy's nodes (root first), each with its parent, margin, texture scale and template groups.

    A node is a top-level row (its name editable); its groups are checkable rows under it.

    Signals
    -------
    changed()
    """

    changed = Signal()
    COLUMNS = ("Node / groups", "Parent", "Margin", "Texture scale")

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.setColumnCount(len(self.COLUMNS))
        self.setHeaderLabels(list(self.COLUMNS))
        self.header().setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        self.header().setStretchLastSection(False)
        self.setMinimumHeight(260)
        self.setToolTip("Each node models the points of the template groups ticked under it; the root (first) "
                        "models the whole face, each child a part of its parent (section 5 of the paper)")
        self._filling = False
        self.itemChanged.connect(self._item_changed)

    # ---- rows
    def nodes(self) -> list[QTreeWidgetItem]:
        return [self.topLevelItem(i) for i in range(self.topLevelItemCount())]

    def node_names(self) -> list[str]:
        return [it.text(0) for it in self.nodes()]

    def parent_box(self, node: QTreeWidgetItem) -> QComboBox | None:
        w = self.itemWidget(node, 1)
        return w if isinstance(w, QComboBox) else None

    def spin(self, node: QTreeWidgetItem, column: int) -> QDoubleSpinBox:
        return self.itemWidget(node, column)

    def group_item(self, node: QTreeWidgetItem, group: str) -> QTreeWidgetItem:
        for j in range(node.childCount()):
            if node.child(j).data(0, Qt.ItemDataRole.UserRole) == group:
                return node.child(j)
        raise KeyError(group)

    def _add_row(self, spec: NodeSpec) -> QTreeWidgetItem:
        """A node's row (``spec`` has the fields of a NodeSpec; its groups may be empty) and its group rows."""
        item = QTreeWidgetItem([spec.name])
        item.setData(0, Qt.ItemDataRole.UserRole, spec.name)
        item.setFlags(item.flags() | Qt.ItemFlag.ItemIsEditable)
        self.addTopLevelItem(item)
        for g, grp in GROUPS.items():
            child = QTreeWidgetItem([f"{g} ({grp.count})"])
            child.setToolTip(0, f"template group {g}: points {grp.start}-{grp.start + grp.count - 1}")
            child.setData(0, Qt.ItemDataRole.UserRole, g)
            child.setFlags((child.flags() | Qt.ItemFlag.ItemIsUserCheckable) & ~Qt.ItemFlag.ItemIsEditable)
            child.setCheckState(0, Qt.CheckState.Checked if g in spec.groups else Qt.CheckState.Unchecked)
            item.addChild(child)
        for col, value, tip in ((2, spec.margin, "margin ring, as a share of each outline point's distance from "
                                 "the node's centre (docs/adr/0003)"),
                                (3, spec.texture_scale, "pixels of the node's shape-free texture per image pixel")):
            box = QDoubleSpinBox()
            box.setRange(0.0, 1000.0)
            box.setDecimals(3)
            box.setSingleStep(0.05)
            box.setValue(value)
            box.setToolTip(tip)
            box.valueChanged.connect(self.changed)
            self.setItemWidget(item, col, box)
        item.setData(1, Qt.ItemDataRole.UserRole, spec.parent)
        return item

    def _refresh_parents(self) -> None:
        """One parent box per child row listing the other nodes (the root has none)."""
        names = self.node_names()
        for i, item in enumerate(self.nodes()):
            wanted = item.data(1, Qt.ItemDataRole.UserRole)
            if i == 0:
                self.removeItemWidget(item, 1)
                item.setText(1, "(root)")
                continue
            box = self.parent_box(item)
            if box is None:
                box = QComboBox()
                box.setToolTip("the node this one is a part of; it must come before it in the list")
                box.currentTextChanged.connect(lambda text, it=item: self._parent_chosen(it, text))
                self.setItemWidget(item, 1, box)
                item.setText(1, "")
            box.blockSignals(True)
            box.clear()
            box.addItems([n for j, n in enumerate(names) if j != i])
            box.setCurrentIndex(box.findText(wanted) if wanted is not None else -1)
            if box.currentIndex() < 0 and wanted is not None:   # a name the user has not typed yet
                box.addItem(wanted)
                box.setCurrentText(wanted)
            box.blockSignals(False)

    def _parent_chosen(self, item: QTreeWidgetItem, text: str) -> None:
        self._filling = True
        try:
            item.setData(1, Qt.ItemDataRole.UserRole, text or None)
        finally:
            self._filling = False
        self.changed.emit()

    def _item_changed(self, item: QTreeWidgetItem, column: int) -> None:
        if self._filling:
            return
        old = item.data(0, Qt.ItemDataRole.UserRole)
        if item.parent() is None and column == 0 and old != item.text(0):   # renamed: its children follow it
            new = item.text(0)
            self._filling = True
            try:
                item.setData(0, Qt.ItemDataRole.UserRole, new)
                for other in self.nodes():
                    if other is not item and other.data(1, Qt.ItemDataRole.UserRole) == old:
                        other.setData(1, Qt.ItemDataRole.UserRole, new)
                self._refresh_parents()
            finally:
                self._filling = False
        self.changed.emit()

    # ---- values
    def set_hierarchy(self, hierarchy: Hierarchy) -> None:
        self.set_rows(hierarchy.nodes)

    def rows(self) -> list[NodeRow]:
        """The rows as they are, valid or not (for :meth:`set_rows`)."""
        return [NodeRow(item.text(0), tuple(item.child(j).data(0, Qt.ItemDataRole.UserRole)
                                             for j in range(item.childCount())
                                             if item.child(j).checkState(0) == Qt.CheckState.Checked),
                         item.data(1, Qt.ItemDataRole.UserRole) if i else None, self.spin(item, 2).value(),
                         self.spin(item, 3).value())
                for i, item in enumerate(self.nodes())]

    def set_rows(self, rows) -> None:
        """Show ``rows`` (NodeSpecs, or :meth:`rows` of an earlier tree), root first."""
        self._filling = True
        try:
            self.clear()
            for spec in rows:
                self._add_row(spec)
            self._refresh_parents()
            self.expandAll()
        finally:
            self._filling = False
        self.changed.emit()

    def add_node(self) -> QTreeWidgetItem:
        """A new child of the root with no groups yet (the user ticks them)."""
        names = set(self.node_names())
        n = 1
        while f"node{n}" in names:
            n += 1
        root = self.node_names()[0] if names else None
        spec = NodeRow(f"node{n}", (), root, _field_default(NodeSpec, "margin"),
                        _field_default(NodeSpec, "texture_scale"))
        self._filling = True
        try:
            item = self._add_row(spec)
            self._refresh_parents()
            item.setExpanded(True)
        finally:
            self._filling = False
        self.setCurrentItem(item)
        self.changed.emit()
        return item

    def remove_node(self, item: QTreeWidgetItem) -> bool:
        """Remove a node that is not the root; its children move to its parent."""
        index = self.indexOfTopLevelItem(item)
        if index <= 0:
            return False
        name, parent = item.text(0), item.data(1, Qt.ItemDataRole.UserRole)
        self.takeTopLevelItem(index)
        for other in self.nodes():
            if other.data(1, Qt.ItemDataRole.UserRole) == name:
                other.setData(1, Qt.ItemDataRole.UserRole, parent)
        self._refresh_parents()
        self.changed.emit()
        return True

    def hierarchy(self) -> Hierarchy:
        """The hierarchy shown, built (and so checked) by the core.

        Raises
        ------
        HierfaceError
            ConfigError or TrainingError of :class:`~hierface_core.files.hierarchy.Hierarchy`, or a
            ConfigError when the root does not cover the whole template.
        """
        hierarchy = Hierarchy(tuple(NodeSpec(*dataclasses.astuple(row)) for row in self.rows()))
        problem = template_problem(hierarchy.to_dict())
        if problem is not None:
            raise ConfigError(f"the hierarchy does not fit the landmark template: {problem}; tick every group "
                              "under the root")
        return hierarchy
