"""A report as a person reads it, written once: the figures table, the headline, the other figures, the title.

``report.md`` (:func:`report_markdown`), the Training tab's Report view and ``hierface evaluate``'s summary on the
terminal (:func:`summary_lines`) all draw a report with these functions; the view adds only its colours. A line of
text is a tuple of :class:`Span`, each with a style the reader renders (bold, a target met or missed), so that the
words are the same in every place.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from hierface_core.evaluation.targets import TARGETS, Target, target_for

#: Decimals of a figure (3 unless listed).
DIGITS = {"lip_error": 4, "point_error": 4, "lip_point_error": 4, "jitter": 2, "speech_distance": 2,
          "seam_step": 2, "seam_step_mouth": 2, "seam_step_face": 2, "mouth_sharpness": 2}
#: The columns of a clip's table: (figure, header).
CLIP_COLUMNS = (("r_open", "r_open"), ("lip_error", "lip error"), ("point_error", "point error"),
                ("lip_point_error", "lip point error"), ("opening_amplitude", "opening amplitude"))
#: The columns of a cross-validation table: ((figure, statistic), header).
CV_COLUMNS = ((("r_open", "mean"), "r_open\nmean"), (("r_open", "worst"), "r_open\nworst fold"),
              (("lip_error", "mean"), "lip\nerror"), (("opening_amplitude", "mean"), "opening\namplitude"),
              (("mouth_sharpness", "mean"), "mouth\nsharpness"), (("seam_step_mouth", "mean"), "seam step\nmouth"),
              (("seam_step_face", "mean"), "seam step\nface"),
              (("inner_mouth_brightness", "mean"), "inner mouth\nbrightness"),
              (("inner_mouth_brightness_p10", "mean"), "inner mouth\n10th pct"), (("jitter", "mean"), "jitter"))
#: What each column means (METRICS.md's definitions in a sentence).
COLUMN_TIPS = {
    "r_open": "correlation of the synthesized mouth opening with the person's, frame by frame (1: the same "
              "movement)",
    "lip_error": "mean distance of the lip points from the person's, over the inter-ocular distance (lower is "
                 "better)",
    "point_error": "mean distance of all 82 points from the person's, over the inter-ocular distance",
    "lip_point_error": "mean distance of the lip points only, over the inter-ocular distance",
    "opening_amplitude": "spread of the synthesized opening over the person's (1: as wide; below: a mumbling "
                         "mouth)",
    "mouth_sharpness": "median Laplacian variance of the synthesized mouth over the real one's (1: as sharp)",
    "seam_step_mouth": "grey-level step across the mouth node's boundary over the real frames' (1: no seam)",
    "seam_step_face": "grey-level step across the face's outer boundary over the real frames' (1: no seam)",
    "jitter": "cluster changes per frame of the mouth node (lower: steadier)",
    "inner_mouth_brightness": "90th-percentile luminance inside the inner lips over the person's, on frames where both "
                              "mouths are open (median; 1: the teeth as bright as the person's)",
    "inner_mouth_brightness_p10": "the same ratio's 10th percentile over those frames (the dullest open mouths)",
}
#: Which way each figure is better: "higher", "lower", or "one" (nearest 1: as the person's).
BETTER = {"r_open": "higher", "lip_error": "lower", "point_error": "lower", "lip_point_error": "lower",
          "jitter": "lower", "opening_amplitude": "one", "mouth_sharpness": "one", "seam_step_mouth": "one",
          "seam_step_face": "one", "inner_mouth_brightness": "one", "inner_mouth_brightness_p10": "one"}
KIND_TITLES = {"video": "the trained speaker's own clip", "other-speaker": "another speaker's clip",
               "audio": "sound alone (no truth to score against)", "cross-validation": "cross-validation"}
#: Below this peak correlation between the opening and the speech energy, the A/V offset is flagged as weak.
WEAK_AV_CORRELATION = 0.2
#: The styles of a span: plain, bold, a target met / missed / not applicable, hierface ahead of / behind the best
#: baseline, a note.
STYLES = ("", "strong", "met", "missed", "n/a", "ahead", "behind", "note")


@dataclass(frozen=True)
class Span:
    text: str
    style: str = ""


Line = tuple[Span, ...]


def number(v):
    """``v`` if it is a number (not a bool), else None."""
    return v if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def fmt(value, key: str = "") -> str:
    """A figure as a report shows it: "-" for null (or not finite), ints signed, floats to :data:`DIGITS`."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return f"{value:+d}" if value else "0"
    if not isinstance(value, float) or not math.isfinite(value):
        return "-"
    return f"{value:.{DIGITS.get(key, 3)}f}"


def _d(value, digits: int) -> str:
    v = number(value)
    return "-" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


def verdict(value, target: Target | None) -> tuple[Span, ...]:
    """`` (target >= 0.65: met)`` as a span styled by the verdict; nothing when no target applies."""
    if target is None:
        return ()
    ok = target.met(value)
    return (Span(" "), Span(f"({target.phrase(value)})", "met" if ok else "missed" if ok is not None else "n/a"))


# ----------------------------------------------------------------------------------------- the table

@dataclass(frozen=True)
class Cell:
    """One cell of the figures table."""

    text: str
    value: float | None
    target: Target | None = None     # the target that applies
    met: bool | None = None
    tip: str = ""


@dataclass(frozen=True)
class Row:
    label: str
    main: bool                      # hierface (an option set), not a baseline
    cells: tuple[Cell, ...]


def figures_table(doc: dict) -> tuple[list[str], list[str], list[Row]]:
    """The table of a report record: (column figure keys, headers, rows), hierface first.

    Only the columns some row has a value for are kept. A cell's ``met`` says whether its value meets the target
    that applies (None: no target, or no value).
    """
    kind = doc.get("kind")
    if kind == "cross-validation":
        table = doc.get("table") or {}
        options = [r for r in doc.get("option_sets") or [] if r in table]
        rows = options + [r for r in doc.get("baselines") or [] if r in table and r not in options]
        cols = [((k, s), h) for (k, s), h in CV_COLUMNS
                if any(number(((table[r] or {}).get(k) or {}).get(s)) is not None for r in rows)]
        out = []
        for r in rows:
            cells = []
            for (k, s), _ in cols:
                entry = (table[r] or {}).get(k) or {}
                v = number(entry.get(s))
                t = target_for(kind, k, s)
                per = entry.get("per_fold") or []
                tip = [f"{r}: {k.replace('_', ' ')} {s} {fmt(v, k)}"]
                if t is not None:
                    tip.append(t.phrase(v))
                if per:
                    tip.append("per fold: " + ", ".join(fmt(number(x), k) for x in per))
                if entry.get("defined_folds") is not None and entry.get("defined_folds") != len(per):
                    tip.append(f"defined on {entry['defined_folds']} of {len(per)} folds")
                seeds = entry.get("per_seed")
                if seeds and k == "r_open":
                    tip.append("per seed, fold by fold: " + "; ".join(
                        ", ".join(fmt(number(x), k) for x in fold) for fold in seeds))
                cells.append(Cell(fmt(v, k), v, t, t.met(v) if t else None, "\n".join(tip)))
            out.append(Row(r, r in options, tuple(cells)))
        return [f"{k}:{s}" for (k, s), _ in cols], [h for _, h in cols], out
    methods = doc.get("methods") or {}
    names = (["hierface"] if "hierface" in methods else []) + [m for m in methods if m != "hierface"]
    cols = [(k, h) for k, h in CLIP_COLUMNS if any(number((methods[m] or {}).get(k)) is not None for m in names)]
    out = []
    for m in names:
        cells = []
        for k, _ in cols:
            v = number((methods[m] or {}).get(k))
            t = target_for(kind, k)
            tip = f"{m}: {k.replace('_', ' ')} {fmt(v, k)}"
            if t is not None:
                tip += f"\n{t.phrase(v)}"
            if v is None and k == "r_open":
                tip += "\n(undefined: the prediction does not move, or the baseline does not apply)"
            cells.append(Cell(fmt(v, k), v, t, t.met(v) if t else None, tip))
        out.append(Row(m, m == "hierface", tuple(cells)))
    return [k for k, _ in cols], [h for _, h in cols], out


def best_rows(rows: list[Row], col: int, figure: str) -> set[int]:
    """The rows holding the best value of column ``col`` (ties all count), by :data:`BETTER`; none when the
    figure has no direction or fewer than two rows have a value."""
    way = BETTER.get(figure)
    values = [(i, r.cells[col].value) for i, r in enumerate(rows)
              if r.cells[col].value is not None and math.isfinite(r.cells[col].value)]
    if way is None or len(values) < 2:
        return set()
    score = {"higher": lambda v: -v, "lower": lambda v: v, "one": lambda v: abs(v - 1.0)}[way]
    top = min(score(v) for _, v in values)
    return {i for i, v in values if score(v) <= top + 1e-12}


def table_targets(kind: str, rows: list[Row]) -> list[Target]:
    """The targets the table's cells are held to, in :data:`TARGETS` order."""
    used = {c.target.key for r in rows for c in r.cells if c.target is not None}
    return [t for k, t in TARGETS.items() if k in used]


def target_name(kind: str, target: Target) -> str:
    return "r_open" if target.key == "r_open" and kind != "cross-validation" else target.name


# ----------------------------------------------------------------------------------------- the lines

def _best_baseline(rows: list[Row], col: int) -> tuple[str, float] | None:
    best = None
    for row in rows:
        v = row.cells[col].value if not row.main else None
        if v is not None and (best is None or v > best[1]):
            best = (row.label, v)
    return best


def headline(doc: dict) -> list[Line]:
    """One line per option set (one clip: hierface): is the model good, and is it ahead of the best baseline?"""
    kind = doc.get("kind")
    f = doc.get("figures") or {}
    if kind == "audio":
        amp, off = number(f.get("opening_amplitude_vs_training")), number(f.get("av_offset"))
        line = [Span(f"opening amplitude against the training speaker's {fmt(amp)}", "strong"),
                *verdict(amp, TARGETS["opening_amplitude"])]
        if number(f.get("speech_distance")) is not None:
            line.append(Span(f" · speech distance {fmt(f['speech_distance'], 'speech_distance')}"))
        line += [Span(f" · A/V offset {fmt(off)} frames"), *verdict(off, TARGETS["av_offset"])]
        return [tuple(line)]
    keys, _, rows = figures_table(doc)
    col = next((i for i, k in enumerate(keys) if k in ("r_open", "r_open:mean")), None)
    if col is None:
        return [(Span("No r_open in this report."),)]
    worst = next((i for i, k in enumerate(keys) if k == "r_open:worst"), None)
    best = _best_baseline(rows, col)
    lines = []
    for row in rows:
        if not row.main:
            continue
        c = row.cells[col]
        what = "r_open mean" if kind == "cross-validation" else "r_open"
        line = [Span(f"{row.label} {what} {c.text}", "strong"), *verdict(c.value, c.target)]
        if worst is not None:
            w = row.cells[worst]
            line += [Span(f", worst fold {w.text}"), *verdict(w.value, w.target)]
        if best is not None and c.value is not None:
            d = c.value - best[1]
            line.append(Span(f" · best baseline: {best[0]} {best[1]:.3f}, "))
            line.append(Span(f"hierface ahead by {d:.3f}", "ahead") if d > 0 else
                        Span(f"the baseline is ahead by {-d:.3f}", "behind") if d < 0 else Span("level with it"))
        lines.append(tuple(line))
    return lines or [(Span("No hierface row in this report."),)]


def figure_lines(doc: dict) -> list[Line]:
    """The figures the table does not show, with their targets, then the notes."""
    kind = doc.get("kind")
    f = doc.get("figures") or {}
    out: list[Line] = []
    if kind == "cross-validation":
        out += _cv_lines(doc)
    else:
        if "opening_amplitude_vs_training" in f and kind != "audio":
            v = number(f["opening_amplitude_vs_training"])
            out.append((Span(f"opening amplitude against the training speaker's: {fmt(v)}"),
                        *verdict(v, TARGETS["opening_amplitude"])))
        if "mouth_sharpness" in f:
            v = number(f["mouth_sharpness"])
            out.append((Span(f"mouth sharpness {fmt(v, 'mouth_sharpness')}"), *verdict(v, TARGETS["mouth_sharpness"]),
                        Span(f": median Laplacian variance {_d(f.get('sharpness_output'), 1)} synthesized against "
                             f"{_d(f.get('sharpness_reference'), 1)} on "
                             f"{f.get('reference', 'the reference frames')}")))
            for node, s in (f.get("seam_step") or {}).items():
                s = s or {}
                v = number(s.get("step"))
                where = "the face's outer boundary" if node == "face" else f"the {node} node's boundary"
                out.append((Span(f"seam step at {where} {fmt(v, 'seam_step')}"), *verdict(v, TARGETS["seam_step"]),
                            Span(f": {fmt(number(s.get('output_grey_levels')), 'seam_step')} grey levels against "
                                 f"{fmt(number(s.get('reference_grey_levels')), 'seam_step')}"
                                 + (f"; background {f['background']}" if f.get("background") else ""))))
            if number(f.get("inner_mouth_brightness")) is not None:
                v, p10 = number(f["inner_mouth_brightness"]), number(f.get("inner_mouth_brightness_p10"))
                out.append((Span(f"inner-mouth brightness {fmt(v)}"), *verdict(v, TARGETS["inner_mouth_brightness"]),
                            Span(f", 10th percentile {fmt(p10)}"),
                            *verdict(p10, TARGETS["inner_mouth_brightness_p10"]),
                            Span(f": the teeth and mouth interior against the person's, on the "
                                 f"{f.get('inner_mouth_frames', '?')} frames where both mouths are open")))
        elif kind != "cross-validation":
            out.append((Span("mouth sharpness and seam step: not measured (the frames were not rendered)"),))
        off, peak = number(f.get("av_offset")), number(f.get("av_peak_r"))
        line = [Span(f"A/V offset {fmt(off)} frames"), *verdict(off, TARGETS["av_offset"])]
        if peak is not None:
            line.append(Span(f" (its correlation is only {peak:.2f}: the opening hardly follows the speech energy, "
                             "so the offset means little)" if peak < WEAK_AV_CORRELATION else
                             f" (correlation {peak:.2f})"))
        if "av_offset_person" in f:
            line.append(Span(f"; the person's own opening against the same sound: "
                             f"{fmt(number(f['av_offset_person']))}"))
        out.append(tuple(line))
        sm = f.get("speaker_mapping")
        if isinstance(sm, dict) and sm.get("mode") not in (None, "off"):
            why = (f" (speech distance {sm['distance']:.1f} against the threshold {sm['threshold']:.1f})"
                   if number(sm.get("distance")) is not None and number(sm.get("threshold")) is not None else "")
            out.append((Span(f"speaker mapping ({sm['mode']}): {'used' if sm.get('used') else 'not used'}{why}"),))
        if f.get("jitter"):
            out.append((Span("jitter (cluster changes per frame): " + ", ".join(
                f"{k} {fmt(number(v), 'jitter')}" for k, v in f["jitter"].items())),))
        if f.get("within_2sd"):
            out.append((Span("parameters within ±2 s.d.: " + ", ".join(
                f"{k} {100 * v:.1f}%" for k, v in f["within_2sd"].items() if number(v) is not None)),))
        if number(f.get("speech_distance")) is not None:
            out.append((Span(f"speech distance to the training speaker (Fig 11): "
                             f"{fmt(f['speech_distance'], 'speech_distance')} (0: the same distribution)"),))
        if f.get("texture_mode_r"):
            out.append((Span("texture-mode trajectories against the person's (Figs 9 and 10), r per mode: " + "; ".join(
                f"{k} " + ", ".join(_d(v, 2) for v in rs) for k, rs in f["texture_mode_r"].items())),))
        if number(f.get("seconds")) is not None:
            out.append((Span(f"evaluated in {f['seconds']:.1f} s"),))
    for note in doc.get("notes") or []:
        out.append((Span(f"note: {note}", "note"),))
    return out


def _cv_lines(doc: dict) -> list[Line]:
    f = doc.get("figures") or {}
    folds, seeds = doc.get("folds") or [], doc.get("seeds") or []
    out: list[Line] = [(Span(f"{len(folds)} blocked folds (frames " + ", ".join(f"{a}-{b - 1}" for a, b in folds)
                             + f") x seeds {', '.join(str(s) for s in seeds)}: {f.get('models_trained', '?')} "
                             f"models trained in {_d(f.get('seconds'), 1)} s; each on the other folds only"),)]
    table = doc.get("table") or {}
    for name in doc.get("option_sets") or []:
        t = table.get(name) or {}
        line: list[Span] = []
        for k, label in (("point_error", "point error"), ("av_offset", "A/V offset (frames)"),
                         ("within_2sd", "parameters within ±2 s.d.")):
            v = number((t.get(k) or {}).get("mean"))
            if v is None:
                continue
            line.append(Span("; " if line else f"{name} (mean over folds): "))
            if k == "within_2sd":
                line.append(Span(f"{label} {100 * v:.1f}%"))
            else:
                line += [Span(f"{label} {fmt(v, k)}"), *verdict(v, target_for("cross-validation", k))]
        if line:
            out.append(tuple(line))
        config = (doc.get("configs") or {}).get(name)
        if config:
            out.append((Span(f"{name} trained with {settings_line(config)}"),))
    if not any(number(((table.get(n) or {}).get("mouth_sharpness") or {}).get("mean")) is not None
               for n in doc.get("option_sets") or []):
        out.append((Span("mouth sharpness and seam step: not measured (the held-out frames were not rendered)"),))
    return out


def settings_line(config: dict) -> str:
    """A training configuration (a model's ``info["config"]``) as the options of ``hierface train`` that give it
    beyond the paper's method (``--paper``): ``--method kernel --smoothing 3 --detail``; "the paper's settings"
    when there are none."""
    from hierface_core.errors import HierfaceError
    from hierface_core.files.hierarchy import Hierarchy, hierarchy_name
    from hierface_core.settings import option_text, recorded_value, value_at
    from hierface_core.speech_appearance.config import PAPER, TRAIN_SETTINGS

    if not isinstance(config, dict) or not config:
        return "settings not recorded"
    words = []
    for path, s in TRAIN_SETTINGS.items():
        value = recorded_value(config, path)
        if value is not None and value != value_at(PAPER, path) and path != "seed":
            words.append(option_text(s, value))
    if config.get("hierarchy"):
        try:
            name = hierarchy_name(Hierarchy.from_dict(config["hierarchy"]))
        except HierfaceError:              # a damaged record: say so rather than fail the report
            name = "?"
        if name != "paper":
            words.append(f"--hierarchy {name or 'custom'}")
    return " ".join(words) if words else "the paper's settings (--paper)"


def report_title(doc: dict) -> str:
    """What the report is of: the clip and the model, or the cross-validated video."""
    kind = doc.get("kind")
    inp = doc.get("input") or {}
    if kind == "cross-validation":
        return (f"Cross-validation of {inp.get('video')}: {inp.get('n_frames')} frames, "
                f"{inp.get('frames_with_landmarks')} with landmarks")
    what = inp.get("video") or inp.get("audio")
    span = inp.get("frames")
    text = f"{what}" + (f", frames {span[0]}-{span[1] - 1}" if isinstance(span, list) and len(span) == 2 else "")
    text += f": {KIND_TITLES.get(kind, kind)}"
    model = doc.get("model") or {}
    fr = model.get("frames") or {}
    trained = (model.get("trained_on") or {}).get("video")
    if trained:
        text += f". Model trained on {fr.get('used', '?')} frames of {trained}"
        if fr.get("first") is not None:
            text += f" ({fr.get('first')}-{fr.get('last')})"
    return text


# ----------------------------------------------------------------------------------------- the renderings

def line_text(line: Line) -> str:
    """A line as plain text."""
    return "".join(s.text for s in line)


def line_markdown(line: Line) -> str:
    """A line as Markdown: bold spans in ``**``."""
    return "".join(f"**{s.text}**" if s.style == "strong" else s.text for s in line)


def _markdown_table(headers: list[str], rows: list[list[str]]) -> list[str]:
    return (["| " + " | ".join(headers) + " |", "|---" * len(headers) + "|"]
            + ["| " + " | ".join(r) + " |" for r in rows])


def report_markdown(doc: dict) -> str:
    """``report.md``: the figures as a person reads them, the plots below."""
    kind = doc.get("kind")
    title = "cross-validation" if kind == "cross-validation" else "evaluation"
    lines = [f"# hierface {title}: {report_title(doc)}", ""]
    model = doc.get("model") or {}
    if kind != "cross-validation":
        lines += [f"Model {model.get('path') or ''}: {settings_line(model.get('config') or {})}.", ""]
    lines += [line_markdown(h) + "  " for h in headline(doc)] + [""]
    keys, headers, rows = figures_table(doc)
    if rows:
        body = [[f"**{r.label}**" if r.main else f"{r.label} (baseline)"] + [c.text for c in r.cells] for r in rows]
        first = "option set" if kind == "cross-validation" else "method"
        lines += _markdown_table([first] + [h.replace("\n", " ") for h in headers], body) + [""]
        targets = table_targets(kind, rows)
        if targets:
            lines += ["Targets: " + ", ".join(f"{target_name(kind, t)} {t.text}" for t in targets)
                      + (". Errors are over the inter-ocular distance; r_open and the opening amplitude are against "
                         "the person's own opening (METRICS.md)." if kind != "cross-validation" else "."), ""]
    if kind == "cross-validation" and rows:
        folds = doc.get("folds") or []
        table = doc.get("table") or {}
        per = [[r.label] + [fmt(number(v)) for v in
                            ((table.get(r.label) or {}).get("r_open") or {}).get("per_fold") or [None] * len(folds)]
               for r in rows]
        lines += ["r_open per held-out fold:", ""]
        lines += _markdown_table([""] + [f"{a}-{b - 1}" for a, b in folds], per) + [""]
    figures = figure_lines(doc)
    if figures:
        lines += ["## Figures", ""] + [f"- {line_markdown(line)}" for line in figures] + [""]
    for name in doc.get("plots") or []:
        lines += [f"![{Path(name).stem}]({name})", ""]
    return "\n".join(lines)


def summary_lines(doc: dict) -> list[str]:
    """The headline figures of a report for the terminal (``hierface evaluate``): the table, then the headline."""
    keys, headers, rows = figures_table(doc)
    out = []
    if rows:
        heads = [h.replace("\n", " ") for h in headers]
        width = max(len(r.label) for r in rows) + 2
        out.append(" " * width + "  ".join(f"{h:>{max(9, len(h))}}" for h in heads))
        for r in rows:
            out.append(f"{r.label:<{width}}" + "  ".join(f"{c.text:>{max(9, len(h))}}" for c, h in zip(r.cells, heads)))
    out += [line_text(h) for h in headline(doc)]
    return out
