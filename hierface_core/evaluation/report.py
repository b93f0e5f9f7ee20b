"""The evaluation report: one folder with ``report.json`` (every figure), PNG plots and a short ``report.md``.

A :class:`Report` holds the JSON-ready record an evaluation run made (``data``) and the images it
kept that JSON cannot hold (the contact sheet of the mouth). :func:`write_report` draws the plots
from the record (:func:`report_plots`, OpenCV only: see docs/adr/0012) and writes the folder in
one step: everything goes into a temporary folder beside the target, which is renamed into place
at the end, so an interrupted run leaves no half report; an existing folder is replaced only if it
is a report hierface wrote. :func:`read_report` reads ``report.json`` back (the GUI shows it).

``report.json`` layout (``version`` 2; a version-1 report is read through :data:`MIGRATIONS`)::

    {"format": "hierface-report", "version": 2, "written_by": "hierface X.Y", "created": ISO time,
     "kind": "video" | "other-speaker" | "audio" | "cross-validation",
     "model": {...}, "input": {...},
     "methods": {method: {figure: value}},                  # one clip: hierface and the baselines
     "table": {row: {figure: {"mean", "worst", "per_fold"}}}, # cross-validation
     "figures": {...}, "series": {...}, "plots": [file names], "notes": [...]}

A figure that is undefined (a constant series, a baseline that does not apply) is ``null``. A cross-validation
also holds ``n_folds``, ``folds``, ``seeds``, ``configs``, ``option_sets`` and ``baselines``. A field this version
does not know is refused (the report is from a newer hierface, or not hierface's).
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hierface_core import __version__
from hierface_core.errors import InputFileError, ReportError
from hierface_core.evaluation.report_schema import KINDS, checked_report
from hierface_core.evaluation.report_text import report_markdown
from hierface_core.files.model_file import config_v1_to_v2
from hierface_core.files.outputs import REPORT_FORMAT, check_outputs, is_report_folder
from hierface_core.files.store import MAX_JSON_BYTES, atomic_dir, parse_json_bounded, read_bytes_bounded

__all__ = ["REPORT_VERSION", "MIGRATIONS", "Report", "write_report", "read_report", "report_plots",
           "model_report_folder", "report_matches_model"]

REPORT_VERSION = 2


def _v1_to_v2(doc: dict) -> dict:
    """Version 1 (hierface 0.1): its training configurations (``configs``, ``model.config``) as version 2 records
    them (:func:`~hierface_core.files.model_file.config_v1_to_v2`: one speaker-normalisation setting)."""
    doc = dict(doc)
    if isinstance(doc.get("configs"), dict):
        doc["configs"] = {k: config_v1_to_v2(v) if isinstance(v, dict) else v for k, v in doc["configs"].items()}
    model = doc.get("model")
    if isinstance(model, dict) and isinstance(model.get("config"), dict):
        doc["model"] = {**model, "config": config_v1_to_v2(model["config"])}
    return doc


#: ``MIGRATIONS[v]`` upgrades a report from version v to v + 1.
MIGRATIONS = {1: _v1_to_v2}
#: The fields of a report of one clip alone, and of a cross-validation alone.
CLIP_FIELDS = ("model", "methods")
CV_FIELDS = ("table", "configs", "option_sets", "baselines", "n_folds", "folds", "seeds")
#: The header :func:`write_report` writes (it describes that write).
HEADER = ("format", "version", "written_by", "created")


@dataclass(frozen=True, eq=False)
class Report:
    """What an evaluation run found: the record of ``report.json`` (its layout in the module docstring), typed
    at the top, and the images JSON cannot hold.

    Attributes
    ----------
    kind : str
        One of :data:`~hierface_core.evaluation.report_schema.KINDS`.
    model, input, figures, series : dict
        The model evaluated (a clip's), the input, the figures beyond the table, the curves the plots draw.
    methods : dict
        One clip: each method's (hierface's and the baselines') figures.
    table, configs : dict
        A cross-validation: each row's figures (mean, worst, per fold), each option set's training configuration.
    option_sets, baselines, seeds : tuple
    folds : tuple of (start, end)
    n_folds : int or None
    notes, plots : tuple of str
    written_by, created : str or None
        Who wrote the report and when (None until it is written).
    images : dict of str to ndarray
        Images kept by the run, ``(H, W, 3)`` uint8 BGR, written as ``NAME.png`` (the contact sheet).
    """

    kind: str
    model: dict = field(default_factory=dict)
    input: dict = field(default_factory=dict)
    methods: dict = field(default_factory=dict)
    table: dict = field(default_factory=dict)
    configs: dict = field(default_factory=dict)
    option_sets: tuple = ()
    baselines: tuple = ()
    n_folds: int | None = None
    folds: tuple = ()
    seeds: tuple = ()
    figures: dict = field(default_factory=dict)
    series: dict = field(default_factory=dict)
    notes: tuple = ()
    plots: tuple = ()
    written_by: str | None = None
    created: str | None = None
    images: dict = field(default_factory=dict, repr=False)

    #: The record's fields, in the order report.json holds them.
    FIELDS = ("kind", "model", "input", "methods", "table", "configs", "option_sets", "baselines", "n_folds",
              "folds", "seeds", "figures", "series", "notes", "plots")

    @classmethod
    def of(cls, record: dict, images: dict | None = None) -> "Report":
        """The report of a record an evaluation made (no header yet)."""
        unknown = set(record) - set(cls.FIELDS) - set(HEADER)
        if unknown:
            raise ValueError(f"a report has no field {sorted(unknown)[0]!r}")
        lists = ("option_sets", "baselines", "folds", "seeds", "notes", "plots")
        return cls(**{k: (tuple(v) if k in lists and v is not None else v) for k, v in record.items()
                      if k not in ("format", "version")}, images=dict(images or {}))

    @property
    def data(self) -> dict:
        """The record as ``report.json`` holds it (without the format header), for the formatters and plots."""
        out = {k: getattr(self, k) for k in ("written_by", "created") if getattr(self, k) is not None}
        skip = CLIP_FIELDS if self.kind == "cross-validation" else CV_FIELDS
        for k in self.FIELDS:
            if k not in skip:
                v = getattr(self, k)
                out[k] = [list(f) for f in v] if k == "folds" else list(v) if isinstance(v, tuple) else v
        return out

    def to_json(self) -> dict:
        """The whole ``report.json`` record: the format header first, then :attr:`data`."""
        return {"format": REPORT_FORMAT, "version": REPORT_VERSION, **self.data}


def read_record(doc, path) -> Report:
    """The report of a parsed ``report.json``: format and version checked, migrated to this version, every field
    checked (:func:`~.report_schema.checked_report`), and a field this version does not know refused.

    Raises
    ------
    ReportError
    """
    if not isinstance(doc, dict) or doc.get("format") != REPORT_FORMAT:
        raise ReportError(f"{path} is not a hierface report")
    version = doc.get("version")
    if isinstance(version, bool) or not isinstance(version, int) or not 1 <= version <= REPORT_VERSION:
        shown = version if isinstance(version, int) and abs(version) < 10**6 else "?"
        raise ReportError(f"{path} is a report of version {shown}; this hierface reads versions 1 to "
                          f"{REPORT_VERSION}" + (": update hierface" if isinstance(shown, int) and shown > 1 else ""))
    if doc.get("kind") not in KINDS:
        raise ReportError(f"{path} holds a report of an unknown kind")
    while version < REPORT_VERSION:
        doc = MIGRATIONS[version](doc)
        version += 1
    unknown = sorted(set(doc) - set(Report.FIELDS) - set(HEADER))
    if unknown:
        raise ReportError(f"{path} holds a field this hierface does not know ({unknown[0]!r:.40}): a report of a "
                          "newer hierface, or not hierface's")
    return Report.of(checked_report({**doc, "version": REPORT_VERSION}, path))


# ----------------------------------------------------------------------------- plots

def _arr(values) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], dtype=np.float64)


def report_plots(data: dict) -> dict[str, np.ndarray]:
    """The report's PNG plots, drawn from its record: file stem -> ``(H, W, 3)`` uint8 BGR image."""
    from hierface_core.evaluation import plots as pl

    out: dict[str, np.ndarray] = {}
    series = data.get("series", {})
    kind = data["kind"]
    x0 = (series.get("frames") or [0])[0]
    opening = series.get("opening") or {}
    if opening and kind != "cross-validation":
        lines = []
        if "person" in opening:
            lines.append(pl.Series("the person", _arr(opening["person"]), color=(40, 40, 40), style="dashed"))
        lines.append(pl.Series("hierface", _arr(opening["hierface"]), color=pl.PALETTE[0]))
        if kind == "audio" and series.get("energy"):
            # no truth to draw: the speech energy, scaled to the opening's mean and s.d., shows where speech is
            e, o = _arr(series["energy"]), _arr(opening["hierface"])
            if np.nanstd(e) > 0:
                scaled = np.nanmean(o) + np.nanstd(o) * (e - np.nanmean(e)) / np.nanstd(e)
                lines.append(pl.Series("speech energy (log RMS, scaled)", scaled, color=(150, 150, 150), width=1))
        for name, colour in (("ridge", pl.PALETTE[1]), ("nearest frame", pl.PALETTE[2])):
            if name in opening:
                lines.append(pl.Series(f"{name} baseline", _arr(opening[name]), color=colour, width=1))
        n = len(opening["hierface"])
        x = np.arange(x0, x0 + n, dtype=np.float64)
        lines = [pl.Series(s.label, s.y, x=x, color=s.color, style=s.style, width=s.width) for s in lines]
        r = (data.get("methods", {}).get("hierface") or {}).get("r_open")
        title = "mouth opening (inner lips / IOD)" + (f": r_open {r:.2f}" if r is not None else "")
        out["opening"] = pl.line_plot(lines, title=title, xlabel="video frame", ylabel="opening / IOD")
    if kind == "cross-validation":
        out |= _cv_plots(data, pl)
    modes = series.get("texture_modes") or {}
    if modes:
        panels = []
        mode_r = data.get("figures", {}).get("texture_mode_r", {})
        for node, tr in modes.items():
            for j, (h, p) in enumerate(zip(tr["hierface"], tr["person"])):
                sd = tr["sd"][j] or 1.0
                n = len(h)
                x = np.arange(x0, x0 + n, dtype=np.float64)
                r = (mode_r.get(node) or [None] * (j + 1))[j]
                title = f"{node} node, texture mode {j + 1} (s.d. units)" + (f": r = {r:.2f}" if r is not None else "")
                panels.append(pl.line_plot(
                    [pl.Series("the person (projected)", _arr(p) / sd, x=x, color=(40, 40, 40), style="dashed"),
                     pl.Series("hierface", _arr(h) / sd, x=x, color=pl.PALETTE[0])],
                    title=title, xlabel="video frame", ylabel="b / s.d.", size=(960, 240), hlines=(-2.0, 2.0)))
        out["trajectories"] = pl.stack(panels, columns=1)
    av = series.get("av_correlation")
    if av:
        lags = np.asarray(av["lags"], dtype=np.float64)
        lines = [pl.Series("hierface", _arr(av["hierface"]), x=lags, color=pl.PALETTE[0])]
        if "person" in av:
            lines.append(pl.Series("the person", _arr(av["person"]), x=lags, color=(40, 40, 40), style="dashed"))
        off = data.get("figures", {}).get("av_offset")
        out["av_offset"] = pl.line_plot(
            lines, title="opening against speech energy by lag" + (f": A/V offset {off:+d} frames"
                                                                  if off is not None else ""),
            xlabel="lag (frames; + = picture late)", ylabel="correlation", size=(640, 320))
    speech = series.get("speech")
    if speech and len(speech.get("training", [])) >= 2:
        tr, cl = speech["training"], speech["clip"]
        d = data.get("figures", {}).get("speech_distance")
        out["speech"] = pl.scatter_plot(
            [pl.Series("training speaker", _arr(tr[1]), x=_arr(tr[0]), color=(40, 40, 40), style="points"),
             pl.Series("this clip", _arr(cl[1]), x=_arr(cl[0]), color=pl.PALETTE[1], style="points")],
            title="speech parameters 1 and 2 (Fig 11)" + (f": distance {d:.2f}" if d is not None else ""),
            xlabel="speech mode 1", ylabel="speech mode 2")
    return out


def _cv_plots(data: dict, pl) -> dict[str, np.ndarray]:
    out = {}
    table = data["table"]
    rows = list(data.get("option_sets", [])) + list(data.get("baselines", []))
    folds = data["folds"]
    cats = [f"{a}-{b - 1}" for a, b in folds]
    groups = {row: [v for v in (table[row].get("r_open") or {}).get("per_fold", [None] * len(folds))]
              for row in rows if row in table}
    groups = {k: [np.nan if v is None else v for v in vs] for k, vs in groups.items()}
    out["folds"] = pl.bar_plot(cats, groups, title="r_open on each held-out fold (hierface: mean over seeds)",
                               ylabel="r_open", target=0.65)
    op = data["series"]["opening"]
    person = _arr(op["person"])
    lines = [pl.Series("the person", person, color=(40, 40, 40), style="dashed")]
    for i, name in enumerate(data.get("option_sets", [])):
        lines.append(pl.Series(f"{name} (held out, seed {data['seeds'][0]})", _arr(op[name]),
                               color=pl.PALETTE[i % len(pl.PALETTE)], width=1 if i else 2))
    out["opening"] = pl.line_plot(lines, title="mouth opening, every frame predicted by the model that never saw "
                                  "its fold", xlabel="video frame", ylabel="opening / IOD", size=(1600, 360))
    return out


# ----------------------------------------------------------------------------- markdown

# ----------------------------------------------------------------------------- files

def model_report_folder(model_folder: str | Path) -> Path:
    """Where the GUI keeps a model's report: ``NAME.report`` beside the model folder ``NAME`` (a model folder
    holds only the model's own files)."""
    model_folder = Path(model_folder)
    return model_folder.with_name(model_folder.name + ".report")


def report_matches_model(doc: dict, model) -> bool:
    """Whether report record ``doc`` was made with ``model`` (the same training run: its creation time and
    training video), so that a report beside a retrained model is not shown as its own."""
    info = getattr(model, "info", None) or {}
    m = doc.get("model") or {}
    return (m.get("created") is not None and m.get("created") == info.get("created")
            and (m.get("trained_on") or {}).get("video_sha256") == (info.get("inputs") or {}).get("video_sha256"))


def write_report(report: Report, folder: str | Path) -> Path:
    """Write ``folder``: report.json, report.md and the PNGs, in one rename.

    Raises
    ------
    OutputError
        Something at ``folder`` is not a report hierface wrote (it is left as it was).
    """
    from hierface_core.evaluation.plots import encode_png

    folder = Path(folder)
    check_outputs({"the report folder": (folder, "report")}, {})
    images = dict(report_plots(report.data))
    images |= report.images
    # The header leads the file and always describes this write (a report read back keeps its own fields).
    written = dataclasses.replace(report, written_by=f"hierface {__version__}",
                                  created=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                                  plots=tuple(f"{k}.png" for k in images))
    doc = written.to_json()
    pngs = {f"{k}.png": encode_png(v) for k, v in images.items()}
    text = json.dumps(doc, indent=1, allow_nan=False)
    with atomic_dir(folder, replaceable=is_report_folder) as tmp:
        (tmp / "report.json").write_text(text, encoding="utf-8")
        (tmp / "report.md").write_text(report_markdown(written.data), encoding="utf-8")
        for name, blob in pngs.items():
            (tmp / name).write_bytes(blob)
    return folder


def read_report(folder: str | Path) -> Report:
    """The report of a folder (its ``report.json``; :func:`read_record`).

    Raises
    ------
    InputFileError
        No report.json there.
    ReportError
        Not a hierface report, damaged (NaN included), of a newer version, or holding a field this version does
        not know.
    """
    folder = Path(folder)
    path = folder / "report.json" if folder.is_dir() else folder
    if not path.exists():
        raise InputFileError(f"no report at {folder} (report.json missing); write one with hierface evaluate")
    doc = parse_json_bounded(read_bytes_bounded(path, MAX_JSON_BYTES, ReportError), path, ReportError,
                             "report", strict=True)
    return read_record(doc, path)
