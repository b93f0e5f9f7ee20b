"""The evaluation report: one folder with ``report.json`` (every figure), PNG plots and a short ``report.md``.

A :class:`Report` holds the JSON-ready record an evaluation run made (``data``) and the images it
kept that JSON cannot hold (the contact sheet of the mouth). :func:`write_report` draws the plots
from the record (:func:`report_plots`, OpenCV only: see docs/adr/0012) and writes the folder in
one step: everything goes into a temporary folder beside the target, which is renamed into place
at the end, so an interrupted run leaves no half report; an existing folder is replaced only if it
is a report hierface wrote. :func:`read_report` reads ``report.json`` back (the GUI shows it).

``report.json`` layout (``version`` 1)::

    {"format": "hierface-report", "version": 1, "written_by": "hierface X.Y", "created": ISO time,
     "kind": "video" | "other-speaker" | "audio" | "cross-validation",
     "model": {...}, "input": {...},
     "methods": {method: {figure: value}},                  # one clip: hierface and the baselines
     "table": {row: {figure: {"mean", "worst", "per_fold"}}}, # cross-validation
     "figures": {...}, "series": {...}, "plots": [file names], "notes": [...]}

A figure that is undefined (a constant series, a baseline that does not apply) is ``null``.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hierface_core import __version__
from hierface_core.errors import InputFileError, ReportError
from hierface_core.evaluation.report_schema import KINDS, checked_report
from hierface_core.files.outputs import REPORT_FORMAT, check_outputs, is_report_folder
from hierface_core.files.store import MAX_JSON_BYTES, atomic_dir, parse_json_bounded, read_bytes_bounded

__all__ = ["REPORT_VERSION", "TARGETS", "Report", "write_report", "read_report", "report_markdown",
           "report_plots", "met", "model_report_folder", "report_matches_model"]

REPORT_VERSION = 1

#: The targets a report prints beside its figures (hierface's own; the figures are METRICS.md's), as (text, test).
TARGETS = {
    "r_open": ">= 0.65",                 # cross-validated mean on the same speaker
    "r_open_worst": ">= 0.55",
    "r_open_other": ">= 0.55",           # other speakers' clips
    "opening_amplitude": "0.8-1.2",
    "mouth_sharpness": ">= 0.8",
    "seam_step": "<= 1.5",
    "av_offset": "-1..1",
}


#: Below this peak correlation between the opening and the speech energy, the A/V offset is flagged as weak.
WEAK_AV_CORRELATION = 0.2


@dataclass(frozen=True, eq=False)
class Report:
    """What an evaluation run found.

    Attributes
    ----------
    data : dict
        JSON-ready record (the layout in the module docstring, without the header fields
        ``format``, ``version``, ``written_by``, ``created``, ``plots``, which :func:`write_report` adds).
    images : dict of str to ndarray
        Images kept by the run, ``(H, W, 3)`` uint8 BGR, written as ``NAME.png`` (the contact sheet).
    """

    data: dict
    images: dict = field(default_factory=dict)

    @property
    def kind(self) -> str:
        return self.data["kind"]


def met(value, target: str) -> bool | None:
    """Whether ``value`` meets ``target`` (">= a", "<= a", "a-b" or "a..b"); None when either is missing."""
    if value is None or not target:
        return None
    v = float(value)
    t = target.replace(" ", "")
    if t.startswith(">="):
        return v >= float(t[2:])
    if t.startswith("<="):
        return v <= float(t[2:])
    for sep in ("..", "-"):
        if sep in t[1:]:
            i = t.index(sep, 1)
            return float(t[:i]) <= v <= float(t[i + len(sep):])
    raise ValueError(f"unknown target {target!r}")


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

def _fmt(v, digits: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return f"{v:+d}" if v else "0"
    return f"{v:.{digits}f}"


def _target(v, key: str) -> str:
    t = TARGETS.get(key, "")
    ok = met(v, t)
    if not t:
        return ""
    return f" (target {t}: {'met' if ok else 'missed' if ok is not None else 'n/a'})"


def model_settings(config: dict) -> str:
    """A model's training configuration (``info["config"]``) as one line: the method and what differs from the
    paper's settings."""
    if not config:
        return "not recorded"
    method = config.get("method", "paper")
    bits = [f"method {method}"]
    kernel = config.get("kernel") or {}
    if method == "kernel":
        taper = kernel.get("taper")
        bits.append(f"context {kernel.get('context')}"
                    + (f" with a {taper:g}-frame taper" if isinstance(taper, (int, float)) and taper > 0 else "")
                    + (", whitened" if kernel.get("whiten", True) else "")
                    + ((", predictable spread restored" if kernel.get("gain_mode") == "predictable"
                        else ", spread restored") if kernel.get("gain") else ""))
    if (config.get("mfcc") or {}).get("c0"):
        bits.append("c0 (log energy) in the speech vector")
    if config.get("detail"):
        bits.append("detail layer")
    if config.get("silence"):
        bits.append("silence model")
    if config.get("temporal", "none") != "none":
        bits.append(f"temporal {config['temporal']}")
    tree = config.get("hierarchy")
    if tree:
        from hierface_core.errors import HierfaceError
        from hierface_core.files.hierarchy import Hierarchy, hierarchy_name

        try:
            name = hierarchy_name(Hierarchy.from_dict(tree))
        except HierfaceError:   # a damaged record: say so rather than fail the report
            name = "?"
        if name != "paper":
            bits.append(f"hierarchy {name or 'custom'}")
    for key, default, text in (("smoothing", 5, "smoothing {} frames"),
                               ("speaker_normalisation", "none", "{} at training"),
                               ("interpolation", "linear", "{} warps"), ("speaker_norm", "off", "speaker mapping {}"),
                               ("variance_kept", 0.98, "variance kept {}")):
        v = config.get(key, default)
        if v != default:
            bits.append(text.format(v))
    cl = config.get("clusters") or {}
    if method == "paper":
        bits += [f"{k} {cl[k]}" for k, d in (("choice", "hard"), ("projection", "paper")) if cl.get(k, d) != d]
    return ", ".join(bits)


def report_markdown(data: dict) -> str:
    """``report.md``: the figures as a person reads them, the plots below."""
    kind = data["kind"]
    inp = data.get("input", {})
    lines = []
    if kind == "cross-validation":
        lines.append(f"# hierface cross-validation: {inp.get('video')}")
        lines.append("")
        lines.append(f"{data['n_folds']} blocked folds of the {inp.get('n_frames')} frames x seeds "
                     f"{', '.join(str(s) for s in data['seeds'])}; each model trained on the other folds only "
                     f"({data['figures'].get('models_trained')} models, {data['figures'].get('seconds')} s).")
        lines.append("")
        cols = [("r_open", "mean"), ("r_open", "worst"), ("lip_error", "mean"), ("opening_amplitude", "mean"),
                ("mouth_sharpness", "mean"), ("seam_step_mouth", "mean"), ("seam_step_face", "mean"),
                ("jitter", "mean")]
        head = ["r_open mean", "r_open worst fold", "lip error", "opening amplitude", "mouth sharpness",
                "seam step (mouth)", "seam step (face)", "jitter"]
        lines.append("| | " + " | ".join(head) + " |")
        lines.append("|---" * (len(head) + 1) + "|")
        for row in list(data.get("option_sets", [])) + list(data.get("baselines", [])):
            t = data["table"].get(row, {})
            cells = [_fmt((t.get(k) or {}).get(s)) for k, s in cols]
            label = f"**{row}**" if row in data.get("option_sets", []) else f"{row} (baseline)"
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        lines.append("")
        lines.append("Targets: r_open mean >= 0.65, worst fold >= 0.55, opening amplitude 0.8-1.2, "
                     "mouth sharpness >= 0.8, seam step <= 1.5.")
        lines.append("")
        for name in data.get("option_sets", []):
            lines.append(f"- **{name}**: {model_settings((data.get('configs') or {}).get(name) or {})}")
        lines.append("")
        lines.append("r_open per fold:")
        lines.append("")
        lines.append("| | " + " | ".join(f"{a}-{b - 1}" for a, b in data["folds"]) + " |")
        lines.append("|---" * (len(data["folds"]) + 1) + "|")
        for row in list(data.get("option_sets", [])) + list(data.get("baselines", [])):
            pf = (data["table"].get(row, {}).get("r_open") or {}).get("per_fold") or [None] * len(data["folds"])
            lines.append(f"| {row} | " + " | ".join(_fmt(v) for v in pf) + " |")
    else:
        what = inp.get("video") or inp.get("audio")
        span = inp.get("frames")
        title = {"video": "the trained speaker's own video", "other-speaker": "another speaker's clip",
                 "audio": "sound alone"}[kind]
        lines.append(f"# hierface evaluation: {what}" + (f", frames {span[0]}-{span[1] - 1}" if span else ""))
        lines.append("")
        model = data.get("model", {})
        trained = (model.get("trained_on") or {}).get("video")
        fr = model.get("frames") or {}
        lines.append(f"Model {model.get('path') or ''} trained on {fr.get('used', '?')} frames of {trained} "
                     f"({fr.get('first', '?')}-{fr.get('last', '?')}); {title}.")
        lines.append("")
        lines.append(f"Model settings: {model_settings(model.get('config') or {})}.")
        lines.append("")
        methods = data.get("methods", {})
        if methods:
            keys = [("r_open", "r_open"), ("lip_error", "lip error"), ("point_error", "point error"),
                    ("lip_point_error", "lip point error"), ("opening_amplitude", "opening amplitude")]
            keys = [(k, h) for k, h in keys if any(k in m for m in methods.values())]
            lines.append("| method | " + " | ".join(h for _, h in keys) + " |")
            lines.append("|---" * (len(keys) + 1) + "|")
            for name, m in methods.items():
                label = "**hierface**" if name == "hierface" else f"{name} (baseline)"
                lines.append(f"| {label} | " + " | ".join(_fmt(m.get(k)) for k, _ in keys) + " |")
            lines.append("")
            lines.append(("Errors are over the inter-ocular distance; r" if kind == "video" else "R") +
                         "_open and the opening amplitude are against the person's own opening (METRICS.md).")
            lines.append("")
        f = data.get("figures", {})
        lines.append("## Figures")
        lines.append("")
        if "opening_amplitude_vs_training" in f:
            lines.append(f"- opening amplitude against the training speaker's: "
                         f"{_fmt(f['opening_amplitude_vs_training'])}"
                         f"{_target(f['opening_amplitude_vs_training'], 'opening_amplitude')}")
        if "mouth_sharpness" in f:
            lines.append(f"- mouth sharpness: {_fmt(f['mouth_sharpness'])}"
                         f"{_target(f['mouth_sharpness'], 'mouth_sharpness')}"
                         f" (median Laplacian variance {_fmt(f.get('sharpness_output'), 1)} against "
                         f"{_fmt(f.get('sharpness_reference'), 1)} on {f.get('reference')})")
            for node, s in (f.get("seam_step") or {}).items():
                where = "the face's outer boundary" if node == "face" else f"the {node} node's boundary"
                lines.append(f"- seam step at {where}: {_fmt(s.get('step'), 2)}{_target(s.get('step'), 'seam_step')}"
                             f" ({_fmt(s.get('output_grey_levels'), 2)} grey levels against "
                             f"{_fmt(s.get('reference_grey_levels'), 2)}; background {f.get('background')})")
        peak = f.get("av_peak_r")
        weak = (f" (its correlation is only {peak:.2f}: the opening hardly follows the speech energy, so the "
                "offset means little)" if peak is not None and peak < WEAK_AV_CORRELATION else
                f" (correlation {peak:.2f})" if peak is not None else "")
        lines.append(f"- A/V offset: {_fmt(f.get('av_offset'))} frames{_target(f.get('av_offset'), 'av_offset')}{weak}"
                     + (f"; the person's own opening against the same sound: {_fmt(f.get('av_offset_person'))}"
                        if "av_offset_person" in f else ""))
        sm = f.get("speaker_mapping")
        if sm and sm.get("mode") != "off":
            why = (f" (speech distance {sm['distance']:.1f} against the threshold {sm['threshold']:.1f})"
                   if sm.get("distance") is not None else "")
            lines.append(f"- speaker mapping ({sm['mode']}): {'used' if sm['used'] else 'not used'}{why}")
        if f.get("jitter"):
            lines.append("- jitter (cluster changes per frame): " +
                         ", ".join(f"{k} {_fmt(v, 2)}" for k, v in f["jitter"].items()))
        if f.get("within_2sd"):
            lines.append("- parameters within +-2 s.d.: " +
                         ", ".join(f"{k} {100 * v:.1f}%" for k, v in f["within_2sd"].items() if v is not None))
        if f.get("speech_distance") is not None:
            lines.append(f"- speech distance to the training speaker (Fig 11): {_fmt(f['speech_distance'], 2)}")
        if f.get("texture_mode_r"):
            lines.append("- texture-mode trajectories against the person's (Figs 9 and 10), r per mode: " +
                         "; ".join(f"{k} " + ", ".join(_fmt(v, 2) for v in rs)
                                   for k, rs in f["texture_mode_r"].items()))
    for note in data.get("notes", []):
        lines.append("")
        lines.append(f"Note: {note}")
    for name in data.get("plots", []):
        lines.append("")
        lines.append(f"![{Path(name).stem}]({name})")
    lines.append("")
    return "\n".join(lines)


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
    data = dict(report.data)
    images = dict(report_plots(data))
    images |= report.images
    header = {"format": REPORT_FORMAT, "version": REPORT_VERSION, "written_by": f"hierface {__version__}",
              "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    # The header leads the file and always describes this write (a record read back keeps its own fields).
    data = {**header, **{k: v for k, v in data.items() if k not in header and k != "plots"},
            "plots": [f"{k}.png" for k in images]}
    pngs = {f"{k}.png": encode_png(v) for k, v in images.items()}
    text = json.dumps(data, indent=1, allow_nan=False)
    with atomic_dir(folder, replaceable=is_report_folder) as tmp:
        (tmp / "report.json").write_text(text, encoding="utf-8")
        (tmp / "report.md").write_text(report_markdown(data), encoding="utf-8")
        for name, blob in pngs.items():
            (tmp / name).write_bytes(blob)
    return folder


def read_report(folder: str | Path) -> dict:
    """The record of a report folder (``report.json``), checked whole (:func:`~.report_schema.checked_report`).

    Raises
    ------
    InputFileError
        No report.json there.
    ReportError
        Not a hierface report, damaged (NaN included), or of a newer version.
    """
    folder = Path(folder)
    path = folder / "report.json" if folder.is_dir() else folder
    if not path.exists():
        raise InputFileError(f"no report at {folder} (report.json missing); write one with hierface evaluate")
    doc = parse_json_bounded(read_bytes_bounded(path, MAX_JSON_BYTES, ReportError), path, ReportError,
                             "report", strict=True)
    if not isinstance(doc, dict) or doc.get("format") != REPORT_FORMAT:
        raise ReportError(f"{path} is not a hierface report")
    version = doc.get("version")
    if isinstance(version, bool) or not isinstance(version, int) or not 1 <= version <= REPORT_VERSION:
        shown = version if isinstance(version, int) and abs(version) < 10**6 else "?"
        raise ReportError(f"{path} is a report of version {shown}; this hierface reads version "
                          f"{REPORT_VERSION}" + (": update hierface" if isinstance(shown, int) and shown > 1 else ""))
    if doc.get("kind") not in KINDS:
        raise ReportError(f"{path} holds a report of an unknown kind")
    return checked_report(doc, path)
