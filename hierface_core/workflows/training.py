"""Training, whole: from a landmarked video or a project to a model, or to a model folder.

:func:`train` runs the appearance stage, the speech-appearance stage and, when the configuration asks for it,
the detail layer (each training frame rendered by :mod:`hierface_core.synthesis.render`, which is why this
sits above the stages). :func:`train_to_folder` is the one path of ``hierface train`` and the GUI's Train;
:func:`training_input` and :func:`train_config` read what a project file says to train on.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from hierface_core.appearance.detail import fit_detail
from hierface_core.files.project import load_project, project_landmarks_path
from hierface_core.files.store import new_temp_dir
from hierface_core.files.video import VideoWriter, iter_frames
from hierface_core.progress import Progress, Work
from hierface_core.speech_appearance.config import DEFAULT_TRAINING, TrainConfig, replace_config
from hierface_core.speech_appearance.model import HierfaceModel
from hierface_core.speech_appearance.train import AppearanceStage, TrainingInput, train_appearance, train_clusters
from hierface_core.synthesis.render import FrameRenderer


def train(inp: TrainingInput, config: TrainConfig = TrainConfig()) -> Work[HierfaceModel]:
    """All stages; ``return`` the model (use :func:`hierface_core.progress.run`).

    :func:`~hierface_core.speech_appearance.train.train_appearance` then :func:`train_from_appearance`: the
    second is all that depends on the k-means seed, the cluster options and the smoothing, so a caller
    training several of those on the same frames (the cross-validation's seeds and option sets) may run the
    first once.
    """
    stage = yield from train_appearance(inp, config)
    return (yield from train_from_appearance(stage, config))


def train_from_appearance(stage: AppearanceStage, config: TrainConfig = TrainConfig()) -> Work[HierfaceModel]:
    """The speech-appearance stage on ``stage`` (:func:`~hierface_core.speech_appearance.train.train_clusters`),
    then the detail layer when ``config.detail``."""
    model = yield from train_clusters(stage, config)
    if config.detail:
        yield Progress("detail", 0, 1)
        model = with_detail(model, stage.details)
        yield Progress("detail", 1, 1)
    return model


def with_detail(model: HierfaceModel, details: dict, block: int = 64) -> HierfaceModel:
    """``model`` with a detail layer on each child of the root that ``details`` holds
    (:attr:`~hierface_core.speech_appearance.train.AppearanceStage.details`).

    Each training frame is rendered from its own appearance parameters (the merge and eq 2, the renderer's own
    :meth:`~hierface_core.synthesis.render.FrameRenderer.merged`, with that frame as its photometric source);
    its detail is the frame minus that (:func:`~hierface_core.appearance.detail.fit_detail`).
    """
    renderer = FrameRenderer(model, detail=False, hysteresis=1.0, photometric_alpha=1.0)
    if renderer.render_frame is not model.root.appearance.frame:
        raise AssertionError("a renderer at the training video's size renders in the root's own frame")
    rendered = {name: [] for name in details}
    for i in range(0, model.n_train, block):
        params = {k: n.train_params[i:i + block] for k, n in model.nodes.items()}
        _, grey, _, _ = renderer.merged(params)
        for name, (pixels, _, _) in details.items():
            rendered[name].append(grey[:, pixels])
    nodes = dict(model.nodes)
    for name, (pixels, weights, frames) in details.items():
        nodes[name] = dataclasses.replace(nodes[name], detail=fit_detail(pixels, weights, frames,
                                                                         np.concatenate(rendered[name])))
    return dataclasses.replace(model, nodes=nodes)


#: Training frames kept in a model for ``synth --background loop`` (``hierface train --background-frames``).
BACKGROUND_FRAMES = 250


def write_background_video(model: HierfaceModel, video: Path, out: Path, n_max: int) -> Path | None:
    """The first ``n_max`` training frames of ``video`` as ``out`` (for ``--background loop``); None if n_max is 0."""
    if n_max <= 0:
        return None
    frames = set(int(f) for f in model.train_frames[:n_max])
    last = max(frames)
    with VideoWriter(out, fps=model.fps, size=model.image_size, crf=23) as w:
        for f, img in enumerate(iter_frames(video, 0, last + 1)):
            if f in frames:
                w.write(img)
    return out


def train_to_folder(inp: TrainingInput, config: TrainConfig, out: str | Path, *,
                    background_frames: int = BACKGROUND_FRAMES) -> Work[HierfaceModel]:
    """Train and write the model folder ``out``: what ``hierface train`` and the GUI's Train both run.

    BLAS and OpenMP run one thread each (threadpoolctl, on the thread that drives this
    generator), so the same inputs and seed give equal arrays wherever it runs. The folder
    is written as a temporary folder beside ``out`` and swapped in whole
    (:meth:`HierfaceModel.save`); only a folder hierface wrote as a model is replaced.
    Nothing is yielded once the writing has started, so a caller that stops the work at a
    yield (Ctrl-C, the GUI's Cancel) always leaves ``out`` as it was before.

    Parameters
    ----------
    inp, config
        As for :func:`train`.
    out : path-like
        The model folder to write (replaced only if it is a hierface model folder).
    background_frames : int
        Training frames kept as the model's background video (0: none).

    Returns
    -------
    HierfaceModel
        The model written (``return`` value of the generator).

    Raises
    ------
    OutputError
        ``out`` is something other than a hierface model folder, or cannot be written; it is left as it is.
    """
    out = Path(out)
    with threadpool_limits(1):
        model = yield from train(inp, config)
        yield Progress("saving", 0, 1, out.name)     # the last chance to stop: from here on nothing yields
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = new_temp_dir(out.resolve().parent)
        try:
            bg = write_background_video(model, Path(inp.video), tmp / "background.mp4", background_frames)
            model.save(out, background_video=bg)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    return model


def training_input(path: str | os.PathLike, *, include_automatic: bool = True):
    """What ``hierface train PROJECT`` trains on.

    Parameters
    ----------
    path : path-like
        A project file.
    include_automatic : bool
        Also train on frames the ASM labelled that nobody confirmed (the paper trains on
        every bootstrapped frame). False keeps only confirmed frames.

    Returns
    -------
    TrainingInput
        The project's video and landmarks: the landmark file the project names in its
        ``"landmarks"`` field (:func:`project_landmarks_path`, the file the GUI shows) when
        every labelled frame is used, else the project's landmarks without the automatic frames.
    """
    path = Path(os.path.abspath(path))
    project = load_project(path)
    if include_automatic:
        side = project_landmarks_path(path)
        return TrainingInput(project.video, side if side is not None else project.landmarks)
    seq = project.landmarks
    keep = {k: (None, "empty", None) for k, s in enumerate(seq.states) if s == "automatic"}
    return TrainingInput(project.video, project.with_frames(keep).landmarks)


def train_config(path: str | os.PathLike, base=None):
    """``base`` (a :class:`~hierface_core.speech_appearance.config.TrainConfig`, default hierface's defaults) with
    the project's hierarchy."""
    project = load_project(path)
    return replace_config(base if base is not None else DEFAULT_TRAINING, hierarchy=project.hierarchy)
