"""The Report view's work, run on its worker thread: evaluating the model on a clip (and keeping its report beside the
model), cross-validating the Train form's settings on the project, and saving a report. No widgets here.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hierface_core.errors import OutputError
from hierface_core.evaluation.report import Report, model_report_folder, write_report
from hierface_core.progress import Progress, Work

from .model_files import throttled

#: Files "Evaluate on a clip…" judges as sound alone (no frames to score against).
AUDIO_SUFFIXES = frozenset({".wav", ".flac", ".ogg", ".mp3", ".m4a", ".aac", ".opus"})


#: Name of the training form's option set in a cross-validation run from the GUI.
OPTION_SET = "hierface"


@dataclass(frozen=True)
class ClipResult:
    """What "Evaluate on a clip…" made: the report, whether it was saved beside the model, and why not."""

    report: Report
    saved: Path | None = None
    save_error: Exception | None = None


def landmarks_beside(clip: Path) -> Path | None:
    """``NAME.landmarks.json`` beside a video ``NAME.EXT`` (what the clip is scored against), or None."""
    clip = Path(clip)
    if clip.suffix.lower() in AUDIO_SUFFIXES:
        return None
    beside = clip.with_suffix(".landmarks.json")
    return beside if beside.is_file() else None


def evaluate_clip_job(model, clip: Path, *, speaker: str = "same", render: bool = True,
                      model_folder: Path | None = None) -> Work[ClipResult]:
    """Generator: evaluate ``model`` on ``clip`` (against its landmarks if it has them, else its sound alone);
    with ``model_folder``, write the report to :func:`model_report_folder` (an OutputError is returned, not
    raised: the report is still shown). Stopped before the end, it writes nothing."""
    from threadpoolctl import threadpool_limits

    from hierface_core.evaluation.evaluate import evaluate_audio, evaluate_video

    clip = Path(clip)
    marks = landmarks_beside(clip)
    with threadpool_limits(1):             # as hierface evaluate: the same figures from the same inputs
        if marks is None:
            work = evaluate_audio(model, clip, model_path=model_folder, render=render)
        else:
            work = evaluate_video(model, clip, marks, speaker=speaker, model_path=model_folder, render=render)
        report = yield from throttled(work)
        if model_folder is None:
            return ClipResult(report)
        target = model_report_folder(model_folder)
        yield Progress("saving", 0, 1, target.name)      # the last stop: from here on it writes, whole or not
        try:
            write_report(report, target)
        except OutputError as exc:
            return ClipResult(report, None, exc)
    return ClipResult(report, target)


def cross_validate_job(video: Path, landmarks, config, *, n_folds: int, n_seeds: int,
                       render: bool = True) -> Work[Report]:
    """Generator: :func:`~hierface_core.evaluation.evaluate.cross_validate` with one option set (the form's)."""
    from threadpoolctl import threadpool_limits

    from hierface_core.evaluation.evaluate import cross_validate

    with threadpool_limits(1):
        report = yield from throttled(cross_validate(Path(video), landmarks, n_folds=n_folds,
                                                     seeds=list(range(n_seeds)), configs={OPTION_SET: config},
                                                     render=render))
    return report


#: Header fields :func:`write_report` writes itself.
_HEADER = ("format", "version", "written_by", "created", "plots")


def save_report_job(doc: dict, images: dict | None, source: Path | None, folder: Path) -> Work[Path]:
    """Generator: write the report record ``doc`` (with ``images``, or the contact sheet of the folder it was
    read from) to ``folder``."""
    yield Progress("saving", 0, 1, Path(folder).name)
    if images is None:
        images = {}
        sheet = None if source is None else Path(source) / "contact_sheet.png"
        if sheet is not None and sheet.is_file():
            import cv2

            img = cv2.imread(str(sheet), cv2.IMREAD_COLOR)
            if img is not None:
                images["contact_sheet"] = img
    data = {k: v for k, v in doc.items() if k not in _HEADER}
    return write_report(Report.of(data, images), folder)
