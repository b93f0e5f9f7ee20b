"""The hierarchy of facial nodes as data (paper section 5): which landmark groups each node models, and its parent.

The tree is a tuple of :class:`NodeSpec`, root first, each child naming its parent. The default is the paper's:
the whole face as root, the mouth as its child. Projects and models store it (:meth:`Hierarchy.to_dict`); the
geometry of a node inside its parent (margin rings, child placement) is :mod:`hierface_core.appearance.placement`.

Named presets (:data:`HIERARCHIES`; ``hierface train --hierarchy NAME`` and the Training tab's
Preset box; :func:`hierarchy_from_argument` also reads a JSON file holding the list
:meth:`Hierarchy.to_dict` writes):

* ``"paper"``: :data:`DEFAULT_HIERARCHY`, the paper's face > mouth;
* ``"jaw"``: face > jaw > mouth, the paper's own example in section 5 (the jaw node models the
  jaw line and both lip contours, margin 0.1; the mouth under it as in ``"paper"``);
* ``"full"``: face > jaw > mouth, and face > eyes (both eyes) and face > brows (both brows),
  margins 0.1.

Siblings may overlap: nothing refuses it. The merge walk
(:mod:`hierface_core.synthesis.parent_approximation`) takes siblings in the order they are
listed (:meth:`Hierarchy.leaves_up` sorts by depth only), each against its parent as the
earlier siblings left it, so where two siblings overlap the later one wins, and the two are
never blended: its points replace shared points, and its grey levels are what is pasted over
the overlap (the plain paste overwrites; parent-approximation's rough estimate holds the later
sibling's grey levels there, and the earlier one survives only through the parent modes its
own projection moved). The presets have no overlap: in the mean shape of the shared cnn2 clip
(750 frames, 512x512, the face about 230 pixels wide) the eyes' and the brows' meshes with
their 0.1 rings are 4.5 pixels apart (6.5 without rings; 0.3 rings would leave 0.75), the
jaw's and the eyes' 7.3 pixels, the jaw's and the brows' 28 pixels.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hierface_core.errors import ConfigError, TrainingError
from hierface_core.files.landmarks import GROUPS, N_POINTS, group_indices
from hierface_core.files.store import parse_json_bounded, read_bytes_bounded

#: Largest margin ring, as a fraction of an outline point's distance from the centroid.
MAX_MARGIN = 2.0
#: Largest texture scale (frame pixels per image pixel).
MAX_TEXTURE_SCALE = 4.0


#: A node's name: it names the node's arrays in a model file and its plots, so it is a plain word.
NODE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_-]{0,63}")


@dataclass(frozen=True)
class NodeSpec:
    """One node of the hierarchy.

    Attributes
    ----------
    name : str
    groups : tuple of str
        Landmark groups whose points the node models.
    parent : str or None
        None for the root.
    margin : float
        Margin ring size as a fraction of each outline point's distance from the centroid.
    texture_scale : float
        Pixels of the node's shape-free frame per image pixel.
    """

    name: str
    groups: tuple[str, ...]
    parent: str | None = None
    margin: float = 0.0
    texture_scale: float = 1.0

    def __post_init__(self) -> None:
        """Names, groups and sizes checked: a node read from a file can never ask for an unbounded frame."""
        if not (isinstance(self.name, str) and NODE_NAME.fullmatch(self.name)):
            raise ConfigError("a hierarchy node's name must be 1-64 letters, digits, _ or - (not first), got "
                              f"{self.name!r:.80}")
        if not (isinstance(self.groups, tuple) and self.groups and all(isinstance(g, str) for g in self.groups)):
            raise ConfigError(f"node {self.name!r}: groups must be a non-empty list of group names")
        if self.parent is not None and not isinstance(self.parent, str):
            raise ConfigError(f"node {self.name!r}: parent must be a node name or null, got {self.parent!r}")
        for what, value, low, high in (("margin", self.margin, 0.0, MAX_MARGIN),
                                       ("texture_scale", self.texture_scale, 1e-3, MAX_TEXTURE_SCALE)):
            # compared before any conversion: a 400-digit integer is out of range, not an OverflowError; NaN
            # fails every comparison
            if not (isinstance(value, (int, float)) and not isinstance(value, bool) and low <= value <= high):
                raise ConfigError(f"node {self.name!r}: {what} must be a number in {low:g}..{high:g}, "
                                  f"got {value!r:.40}")

    @property
    def points(self) -> np.ndarray:
        """Template indices of the node's landmarks, sorted."""
        return group_indices(self.groups)

    def to_dict(self) -> dict:
        return {"name": self.name, "groups": list(self.groups), "parent": self.parent,
                "margin": self.margin, "texture_scale": self.texture_scale}

    @classmethod
    def from_dict(cls, d: dict) -> "NodeSpec":
        if not isinstance(d, dict) or not isinstance(d.get("groups"), list):
            raise ConfigError(f"a hierarchy node must be an object with a list of groups, got {d!r:.80}")
        return cls(d.get("name"), tuple(d["groups"]), d.get("parent"), d.get("margin", 0.0),
                   d.get("texture_scale", 1.0))


@dataclass(frozen=True)
class Hierarchy:
    """Nodes, root first; every parent precedes its children."""

    nodes: tuple[NodeSpec, ...]

    def __post_init__(self) -> None:
        names = [n.name for n in self.nodes]
        if len(set(names)) != len(names):
            raise TrainingError("hierarchy node names must be unique")
        if not self.nodes or self.nodes[0].parent is not None:
            raise TrainingError("the first hierarchy node must be the root (no parent)")
        seen = set()
        for n in self.nodes:
            if n.parent is None and n is not self.nodes[0]:
                raise TrainingError(f"node {n.name!r} has no parent: only the first node is the root")
            if n.parent is not None and n.parent not in seen:
                raise TrainingError(f"node {n.name!r}: parent {n.parent!r} must come before it")
            for g in n.groups:
                if g not in GROUPS:
                    raise TrainingError(f"node {n.name!r}: unknown landmark group {g!r}")
            seen.add(n.name)
        for n in self.nodes[1:]:
            parent = self[n.parent]
            if not set(n.points.tolist()) <= set(parent.points.tolist()):
                raise TrainingError(f"node {n.name!r} has points its parent {parent.name!r} lacks")

    @property
    def root(self) -> NodeSpec:
        return self.nodes[0]

    def __getitem__(self, name: str) -> NodeSpec:
        for n in self.nodes:
            if n.name == name:
                return n
        raise KeyError(name)

    @property
    def mouth(self) -> str:
        """The node that is the mouth: the smallest that models both lip contours (the paper's "mouth"; in "jaw"
        and "full" the mouth under the jaw), or the root when no node but it has the lips. The node the
        timelines, the clusters' and the report's views and the evaluation follow."""
        lips = set(group_indices(("lip_outer", "lip_inner")).tolist())
        having = [n for n in self.nodes if lips <= set(n.points.tolist())]
        return min(having, key=lambda n: len(n.points)).name

    def children(self, name: str) -> list[NodeSpec]:
        return [n for n in self.nodes if n.parent == name]

    def leaves_up(self) -> list[NodeSpec]:
        """Non-root nodes, deepest first (the order in which children merge into parents)."""
        depth = {}
        for n in self.nodes:
            depth[n.name] = 0 if n.parent is None else depth[n.parent] + 1
        return sorted(self.nodes[1:], key=lambda n: -depth[n.name])

    def to_dict(self) -> list[dict]:
        return [n.to_dict() for n in self.nodes]

    @classmethod
    def from_dict(cls, items: list[dict]) -> "Hierarchy":
        if not isinstance(items, list) or not 1 <= len(items) <= 32:
            raise ConfigError("a hierarchy must be a list of 1 to 32 nodes")
        return cls(tuple(NodeSpec.from_dict(d) for d in items))


ALL_GROUPS = tuple(GROUPS)
DEFAULT_HIERARCHY = Hierarchy((
    NodeSpec("face", ALL_GROUPS, None, margin=0.12),
    NodeSpec("mouth", ("lip_outer", "lip_inner"), "face", margin=0.35),
))


# -- named presets -------------------------------------------------------------------

def _preset(*children: NodeSpec) -> Hierarchy:
    return Hierarchy((DEFAULT_HIERARCHY.root, *children))


_JAW = NodeSpec("jaw", ("jaw", "lip_outer", "lip_inner"), "face", margin=0.1)
_MOUTH_IN_JAW = NodeSpec("mouth", ("lip_outer", "lip_inner"), "jaw", margin=DEFAULT_HIERARCHY["mouth"].margin)

#: The named hierarchies (see the module docstring for the overlap of siblings).
HIERARCHIES: dict[str, Hierarchy] = {
    "paper": DEFAULT_HIERARCHY,
    "jaw": _preset(_JAW, _MOUTH_IN_JAW),
    "full": _preset(_JAW, _MOUTH_IN_JAW, NodeSpec("eyes", ("eye_left", "eye_right"), "face", margin=0.1),
                    NodeSpec("brows", ("brow_left", "brow_right"), "face", margin=0.1)),
}

#: What each preset is, one line (``--hierarchy``'s help, the Preset box's tooltips).
HIERARCHY_DESCRIPTIONS: dict[str, str] = {
    "paper": "the paper's tree: the whole face, the mouth its child",
    "jaw": "the mouth under a jaw node under the face (the paper's example, section 5)",
    "full": "the mouth under a jaw node, and the eyes and the brows, each a node under the face",
}

#: Largest hierarchy file :func:`hierarchy_from_argument` reads (32 nodes take a few kB).
MAX_HIERARCHY_BYTES = 1024 * 1024


def tree_text(hierarchy: Hierarchy) -> str:
    """The tree as its root-to-leaf paths: ``"face > jaw > mouth, face > eyes, face > brows"``."""
    def paths(name: str) -> list[str]:
        below = [p for child in hierarchy.children(name) for p in paths(child.name)]
        return [f"{name} > {p}" for p in below] or [name]

    return ", ".join(paths(hierarchy.root.name))


def _key(hierarchy: Hierarchy) -> tuple:
    """What makes two hierarchies the same tree: the nodes in order, their groups in any order."""
    return tuple((n.name, frozenset(n.groups), n.parent, float(n.margin), float(n.texture_scale))
                 for n in hierarchy.nodes)


def hierarchy_name(hierarchy: Hierarchy) -> str | None:
    """The name of the preset of :data:`HIERARCHIES` equal to ``hierarchy`` (groups in any order), or None."""
    key = _key(hierarchy)
    return next((name for name, preset in HIERARCHIES.items() if _key(preset) == key), None)


def hierarchy_from_argument(text: str | os.PathLike) -> Hierarchy:
    """A preset's name (:data:`HIERARCHIES`) or the path of a JSON file of nodes, as a :class:`Hierarchy`.

    A preset's name wins over a file of that name in the current folder (give ``./jaw`` for the
    file). The file holds the list :meth:`Hierarchy.to_dict` writes (a model's
    ``info.config.hierarchy``, a project's ``hierarchy``), at most :data:`MAX_HIERARCHY_BYTES`,
    and its root must cover the whole landmark template.

    Raises
    ------
    ConfigError
        An unknown name (the message lists the presets), a file that is missing, unreadable,
        too large or not JSON, or a list that is not a valid hierarchy; naming the file.
    """
    text = os.fspath(text)
    if text in HIERARCHIES:
        return HIERARCHIES[text]
    names = ", ".join(HIERARCHIES)
    path = Path(text)
    if not path.exists() and not path.suffix and os.sep not in text and "/" not in text:
        raise ConfigError(f"unknown hierarchy {text[:64]!r}: give one of the presets {names}, or a JSON file "
                          "of nodes")
    try:
        data = read_bytes_bounded(path, MAX_HIERARCHY_BYTES, ConfigError, "hierarchy file")
        doc = parse_json_bounded(data, path, ConfigError, "hierarchy file")
    except ConfigError as exc:
        raise ConfigError(f"{exc}; a hierarchy is one of the presets {names} or a JSON file of nodes") from None
    try:
        hierarchy = Hierarchy.from_dict(doc)
    except (ConfigError, TrainingError) as exc:
        raise ConfigError(f"{path} is not a valid hierarchy: {exc}") from None
    n_root = len(hierarchy.root.points)
    if n_root != N_POINTS:
        raise ConfigError(f"{path}: the root node {hierarchy.root.name!r} has {n_root} points, not the template's "
                          f"{N_POINTS}; list every group under it")
    return hierarchy


# -- the margin ring ----------------------------------------------------------------
