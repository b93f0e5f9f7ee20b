"""The project's model on disk: train it into the project's model folder, load it, check it fits.

A project ``NAME.hfproj`` keeps its model in the folder ``NAME.model/`` beside it
(:func:`~hierface_core.files.project.model_path_for`); the project document's ``"model"``
field names it. The jobs here are core generators (``Progress`` reports, a ``return``
value) that :class:`~app.workers.Worker` runs on the pool; they never touch Qt.

Training runs :func:`hierface_core.workflows.training.train_to_folder`, the very
generator ``hierface train PROJECT.hfproj -o NAME.model`` runs, on the saved project:
the same inputs, the same thread limit, so the same arrays.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

from hierface_core.errors import ModelFileError
from hierface_core.files.landmarks import GROUPS, N_POINTS, group_indices
from hierface_core.files.outputs import check_outputs
from hierface_core.files.project import model_path_for, project_landmarks_path
from hierface_core.progress import Progress, Work
from hierface_core.speech_appearance.config import TrainConfig
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.workflows.training import train_to_folder, training_input

__all__ = ["REPORT_EVERY_S", "TrainOptions", "TrainResult", "load_model_job", "template_problem", "throttled",
           "train_project_job"]

T = TypeVar("T")

#: Shortest time between two progress reports of the same stage that reach the GUI (seconds).
REPORT_EVERY_S = 0.2


@dataclass(frozen=True)
class TrainOptions:
    """What to train on, beyond :class:`~hierface_core.speech_appearance.train.TrainConfig`.

    Attributes
    ----------
    confirmed_only : bool
        Train on confirmed frames only (``hierface train --confirmed-only``).
    partial : bool
        Train even when the landmarks cover less than half of the video (``--partial``).
    """

    confirmed_only: bool = False
    partial: bool = False


@dataclass(frozen=True)
class TrainResult:
    """A finished training: the model and the folder it was written to."""

    model: HierfaceModel
    folder: Path


def template_problem(hierarchy: list) -> str | None:
    """Why a hierarchy (``Hierarchy.to_dict()`` form) does not fit the landmark template, or None.

    Every node's groups must be groups of the template, and the root must cover all
    :data:`~hierface_core.files.landmarks.N_POINTS` points (the synthesized face, its landmarks
    and the editor's frames are the whole template).
    """
    if not isinstance(hierarchy, list) or not hierarchy or not all(isinstance(n, dict) for n in hierarchy):
        return "it has no hierarchy of nodes"
    for node in hierarchy:
        groups = node.get("groups")
        if not isinstance(groups, list):
            return f"node {node.get('name')!r} lists no groups"
        unknown = [g for g in groups if not isinstance(g, str) or g not in GROUPS]
        if unknown:
            return f"node {node.get('name')!r} covers the group {str(unknown[0])[:40]!r}, which this template lacks"
    root = hierarchy[0]
    n_root = len(group_indices(root["groups"]))
    if n_root != N_POINTS:
        return f"its root node {root.get('name')!r} has {n_root} points, not the template's {N_POINTS}"
    return None


def throttled(work: Work[T], every_s: float = REPORT_EVERY_S) -> Work[T]:
    """``work`` with fewer reports: a new stage and a stage's last report at once, the rest ``every_s`` apart.

    Each report a worker passes on wakes the GUI thread, which takes the GIL from the work for a
    while (the slot, the repaint, the application's Python event filter). Passing on all of them
    (a hundred a second while the clusters are chosen) made training from the GUI 15-25% slower
    than ``hierface train`` (bench/bench_train_gui.py). Closing this generator closes ``work``.
    """
    stage, last = None, -math.inf
    try:
        while True:
            try:
                p = next(work)
            except StopIteration as stop:
                return stop.value
            now = time.monotonic()
            if (not isinstance(p, Progress) or p.stage != stage or p.done >= p.total
                    or now - last >= every_s):
                stage, last = getattr(p, "stage", None), now
                yield p
    finally:
        work.close()


def load_model_job(folder: Path) -> Work[HierfaceModel]:
    """Generator: read and check the model folder ``folder``; ``return`` the model.

    Raises
    ------
    ModelFileError
        Missing, corrupt or truncated files, or a model trained for another landmark template.
    """
    folder = Path(folder)
    yield Progress("loading the model", 0, 2, folder.name)
    manifest = HierfaceModel.read_info(folder)
    problem = template_problem(manifest.get("hierarchy"))
    if problem is not None:
        raise ModelFileError(
            f"{folder} was trained for another landmark template: {problem}. This hierface's template has "
            f"{N_POINTS} points in the groups {', '.join(GROUPS)}; train the model again from this project")
    yield Progress("loading the model", 1, 2, folder.name)
    model = HierfaceModel.load(folder)
    yield Progress("loading the model", 2, 2, folder.name)
    return model


def train_project_job(project: Path, config: TrainConfig, options: TrainOptions = TrainOptions()
                      ) -> Work[TrainResult]:
    """Generator: train the saved project file ``project`` into its model folder ``NAME.model``.

    The same calls as ``hierface train PROJECT -o NAME.model`` (with ``--confirmed-only`` and
    ``--partial`` as ``options`` say), except that ``config`` carries the hierarchy to train
    (the form's; the command line takes the project's). The folder is replaced atomically at
    the very end: a run stopped (``close()``) or failing before leaves it as it was.

    Raises
    ------
    OutputError
        ``NAME.model`` exists and is not a hierface model folder (it is left as it is).
    HierfaceError
        Whatever training refuses (too few frames, a video of another rate, ...).
    """
    project = Path(project)
    folder = model_path_for(project)
    yield Progress("read", 0, 3, "reading the project")
    inp = training_input(project, include_automatic=not options.confirmed_only)
    inp = dataclasses.replace(inp, partial=options.partial)
    check_outputs({"the model folder": (folder, "model")},
                  {"project": project, "video": inp.video, "landmarks": project_landmarks_path(project)})
    model = yield from throttled(train_to_folder(inp, config, folder))
    return TrainResult(model, folder)
