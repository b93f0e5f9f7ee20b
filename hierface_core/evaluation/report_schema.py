"""The layout of ``report.json``, checked whole when a report is read.

:func:`checked_report` takes the parsed document and returns it when every field a reader
uses (``report_markdown``, ``report_plots``, the Report view, a Save) has its type, its
range and the length the other fields give it; otherwise it raises one
:class:`~hierface_core.errors.ReportError` naming the first field that is wrong
(``series.opening.ridge[12]``). So a damaged or hand-edited report is refused in one line
where it is opened, never half-drawn.

The rules, beside the layout in :mod:`hierface_core.evaluation.report`:

* numbers are finite and at most :data:`MAX_MAGNITUDE` (whole numbers where a count, a frame
  or an offset goes); a figure or a point of a series may be ``null`` (undefined);
* every series of one clip has the clip's length (``series.opening.hierface``'s); the lags of
  the A/V correlation and its curves agree; each texture mode has its s.d. and its r;
* a cross-validation report has its folds (``[start, end)``, ``n_folds`` of them) and seeds,
  each row's ``per_fold`` has one value per fold, and every option set has its curve;
* names (methods, option sets, baselines, nodes, figures) are each a :data:`ROW_NAME`, unique, and
  an option set never takes a baseline's name; no text holds a control character;
* ``plots`` names PNG files inside the folder.

A top-level field this version does not know is refused (:func:`~hierface_core.evaluation.report.read_record`);
inside a part, one is kept as it is and read by nobody.
"""

from __future__ import annotations

import math
import re

from hierface_core.errors import ReportError

__all__ = ["KINDS", "MAX_MAGNITUDE", "MAX_NAME_CHARS", "MAX_SERIES", "ROW_NAME", "checked_report"]

#: The kinds of report: the trained speaker's own video, another speaker's clip, sound alone, cross-validation.
KINDS = ("video", "other-speaker", "audio", "cross-validation")
#: Largest magnitude of a number in a report (a frame index, a figure); beyond it plots lose their range.
MAX_MAGNITUDE = 1e12
#: Most points in one series (a 100-hour clip at 25 fps).
MAX_SERIES = 10_000_000
#: Longest name of a method, option set, baseline or node.
MAX_NAME_CHARS = 80
#: Longest text field (a path, a note).
MAX_TEXT_CHARS = 10_000
#: The punctuation a name may hold besides letters, digits and spaces.
ROW_NAME_PUNCTUATION = "_-.,+=()/#%"
#: A name of a row or a column (a method, option set, baseline, node, figure): it starts with a letter or a digit
#: and is safe as it is in a terminal, Markdown and the Report view's rich text.
ROW_NAME = re.compile(r"[^\W_][\w .,+=()/#%%-]{0,%d}" % (MAX_NAME_CHARS - 1))
_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f]")
_PLOT_NAME = re.compile(r"[A-Za-z0-9_.-]{1,100}\.png")


class _Wrong(Exception):
    """A field that is not as the layout says: ``where`` and what it should be."""


def _describe(v) -> str:
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def _obj(v, where: str) -> dict:
    if not isinstance(v, dict):
        raise _Wrong(f"{where} should be an object, got {_describe(v)}")
    return v


def _list(v, where: str, n: int | None = None, max_len: int = MAX_SERIES) -> list:
    if not isinstance(v, list):
        raise _Wrong(f"{where} should be a list, got {_describe(v)}")
    if n is not None and len(v) != n:
        raise _Wrong(f"{where} has {len(v)} entries where {n} belong")
    if len(v) > max_len:
        raise _Wrong(f"{where} has {len(v)} entries, more than {max_len}")
    return v


def _number(v, where: str, *, whole: bool = False, lo: float = -MAX_MAGNITUDE, hi: float = MAX_MAGNITUDE,
            null: bool = True):
    if v is None and null:
        return v
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _Wrong(f"{where} should be a {'whole ' if whole else ''}number, got {_describe(v)}")
    if whole and not isinstance(v, int):
        raise _Wrong(f"{where} should be a whole number, got {_describe(v)}")
    if isinstance(v, float) and not math.isfinite(v) or not lo <= v <= hi:
        raise _Wrong(f"{where} should be a number from {lo:g} to {hi:g}, got {_describe(v)}")
    return v


def _text(v, where: str, *, null: bool = True, max_len: int = MAX_TEXT_CHARS) -> str | None:
    if v is None and null:
        return v
    if not isinstance(v, str):
        raise _Wrong(f"{where} should be text, got {_describe(v)}")
    if len(v) > max_len:
        raise _Wrong(f"{where} is {len(v)} characters long, more than {max_len}")
    if _CONTROL.search(v):
        raise _Wrong(f"{where} holds a control character ({_describe(v)})")
    return v


def _name(v, where: str) -> str:
    name = _text(v, where, null=False, max_len=MAX_NAME_CHARS)
    if not ROW_NAME.fullmatch(name):
        raise _Wrong(f"{where} should be a name of letters, digits, spaces and {ROW_NAME_PUNCTUATION!r}, "
                     f"got {_describe(name)}")
    return name


def _names(v, where: str) -> list[str]:
    names = [_name(x, f"{where}[{i}]") for i, x in enumerate(_list(v, where, max_len=1000))]
    if len(set(names)) != len(names):
        raise _Wrong(f"{where} names one row twice")
    return names


def _numbers(v, where: str, n: int | None = None, **kw) -> list:
    for i, x in enumerate(_list(v, where, n)):
        _number(x, f"{where}[{i}]", **kw)
    return v


def _figures(v, where: str) -> dict:
    """An object of figure name -> number or null."""
    for k, x in _obj(v, where).items():
        _name(k, f"{where} key")
        _number(x, f"{where}.{k}")
    return v


def _part(d: dict, key: str, where: str, empty: type = dict):
    """``d[key]``: an object (a list with ``empty=list``). A null or absent one becomes an empty one in ``d``,
    so that a reader's ``d.get(key, {})`` and ``d[key].get(...)`` hold."""
    v = d.get(key)
    if v is None:
        v = d[key] = empty()
    where = f"{where}.{key}" if where else key
    return _obj(v, where) if empty is dict else _list(v, where, max_len=1000)


def _entries(d: dict, where: str) -> dict:
    """The object ``d`` of name -> object; each key a name, each null entry an empty object."""
    for k in list(_obj(d, where)):
        _name(k, f"{where} key")
        _part(d, k, where)
    return d


def _opt(doc: dict, key: str, check, where: str, *args, **kw):
    """``check(doc[key])`` when the key is there and not null."""
    if doc.get(key) is not None:
        check(doc[key], f"{where}.{key}" if where else key, *args, **kw)


def _span(v, where: str) -> list:
    a, b = _list(v, where, 2)
    _number(a, f"{where}[0]", whole=True, lo=0, null=False)
    _number(b, f"{where}[1]", whole=True, lo=0, null=False)
    if not a < b:
        raise _Wrong(f"{where} should be [start, end) with start < end, got {_describe(v)}")
    return v


# ----------------------------------------------------------------------------- parts

def _config(v, where: str) -> dict:
    """A training configuration (``info["config"]``): what the settings line reads of it."""
    cfg = _obj(v, where)
    for key in ("method", "temporal", "interpolation", "speaker_norm", "speaker_normalisation"):
        _opt(cfg, key, _text, where, max_len=MAX_NAME_CHARS)
    for key in ("smoothing", "variance_kept", "speech_variance_kept", "chroma_scale", "seed", "fps"):
        _opt(cfg, key, _number, where)
    for key in ("detail", "silence"):
        if not isinstance(cfg.get(key, False), bool):
            raise _Wrong(f"{where}.{key} should be true or false, got {_describe(cfg[key])}")
    kernel, _, clusters = (_part(cfg, part, where) for part in ("kernel", "mfcc", "clusters"))
    for key in ("taper", "context"):
        _opt(kernel, key, _number, f"{where}.kernel")
    _opt(kernel, "gain_mode", _text, f"{where}.kernel", max_len=MAX_NAME_CHARS)
    for key in ("choice", "projection"):
        _opt(clusters, key, _text, f"{where}.clusters", max_len=MAX_NAME_CHARS)
    for key in ("k_min", "k_max", "k_step", "n_starts"):
        _opt(clusters, key, _number, f"{where}.clusters")
    _opt(cfg, "hierarchy", _list, where, max_len=64)
    return cfg


def _input(v, where: str) -> None:
    inp = _obj(v, where)
    for key in ("video", "audio", "landmarks", "speaker"):
        _opt(inp, key, _text, where)
    _opt(inp, "frames", _span, where)
    for key in ("n_frames", "frames_with_landmarks"):
        _opt(inp, key, _number, where, whole=True, lo=0)
    _opt(inp, "duration_s", _number, where, lo=0)
    _part(inp, "synthesis", where)


def _model(v, where: str) -> None:
    m = _obj(v, where)
    for key in ("path", "hierface_version", "created", "method"):
        _opt(m, key, _text, where)
    t = _part(m, "trained_on", where)
    for key in ("video", "video_sha256", "landmarks", "landmarks_sha256"):
        _opt(t, key, _text, f"{where}.trained_on")
    fr = _part(m, "frames", where)
    for key in ("used", "skipped_without_landmarks", "first", "last"):
        _opt(fr, key, _number, f"{where}.frames", whole=True, lo=0)
    _config(_part(m, "config", where), f"{where}.config")
    _opt(m, "nodes", _names, where)


def _clip_figures(v, where: str) -> None:
    f = _obj(v, where)
    for key in ("opening_amplitude_vs_training", "av_peak_r", "av_peak_r_person", "speech_distance",
                "mouth_sharpness", "sharpness_output", "sharpness_reference", "seconds", "inner_mouth_brightness",
                "inner_mouth_brightness_p10"):
        _opt(f, key, _number, where)
    for key in ("av_offset", "av_offset_person"):
        _opt(f, key, _number, where, whole=True)
    _opt(f, "inner_mouth_frames", _number, where, whole=True, lo=0)
    for key in ("mouth_node", "reference", "background"):
        _opt(f, key, _text, where)
    if f.get("speaker_mapping") is not None:
        w = f"{where}.speaker_mapping"
        sm = _part(f, "speaker_mapping", where)
        _text(sm.get("mode"), f"{w}.mode", null=False, max_len=MAX_NAME_CHARS)
        if not isinstance(sm.get("used"), bool):
            raise _Wrong(f"{w}.used should be true or false, got {_describe(sm.get('used'))}")
        _opt(sm, "distance", _number, w)
        if sm.get("distance") is not None:
            _number(sm.get("threshold"), f"{w}.threshold", null=False)
    for key in ("within_2sd", "jitter"):
        _figures(_part(f, key, where), f"{where}.{key}")
    for node, rs in _part(f, "texture_mode_r", where).items():
        _name(node, f"{where}.texture_mode_r key")
        _numbers(rs, f"{where}.texture_mode_r.{node}")
    for node, s in _entries(_part(f, "seam_step", where), f"{where}.seam_step").items():
        _figures(s, f"{where}.seam_step.{node}")


def _clip_series(v, where: str) -> None:
    s = _obj(v, where)
    opening = _part(s, "opening", where)
    n = None
    if opening:
        if "hierface" not in opening:
            raise _Wrong(f"{where}.opening has no hierface curve")
        n = len(_list(opening["hierface"], f"{where}.opening.hierface"))
        for name, curve in opening.items():
            _name(name, f"{where}.opening key")
            _numbers(curve, f"{where}.opening.{name}", n)
    _opt(s, "frames", _span, where)
    for key in ("present", "energy"):
        if s.get(key) is not None:
            _numbers([int(x) if isinstance(x, bool) else x for x in _list(s[key], f"{where}.{key}")],
                     f"{where}.{key}", n)
    _opt(s, "opening_training", _numbers, where)
    for node, ids in _part(s, "clusters", where).items():
        _name(node, f"{where}.clusters key")
        _numbers(ids, f"{where}.clusters.{node}", n, whole=True, lo=-1)
    if s.get("av_correlation"):
        w = f"{where}.av_correlation"
        av = _part(s, "av_correlation", where)
        lags = len(_numbers(av.get("lags"), f"{w}.lags", whole=True, null=False))
        if not lags:
            raise _Wrong(f"{w}.lags is empty")
        _numbers(av.get("hierface"), f"{w}.hierface", lags)
        _opt(av, "person", _numbers, w, lags)
    if s.get("texture_modes"):
        for node, tr in _entries(_part(s, "texture_modes", where), f"{where}.texture_modes").items():
            w = f"{where}.texture_modes.{node}"
            m = len(_numbers(tr.get("sd"), f"{w}.sd", lo=0))
            for part in ("hierface", "person"):
                for j, curve in enumerate(_list(tr.get(part), f"{w}.{part}", m, max_len=1000)):
                    _numbers(curve, f"{w}.{part}[{j}]", n)
    if s.get("speech"):
        w = f"{where}.speech"
        sp = _part(s, "speech", where)
        for part in ("training", "clip"):
            xs, ys = _list(sp.get(part), f"{w}.{part}", 2)
            _numbers(ys, f"{w}.{part}[1]", len(_numbers(xs, f"{w}.{part}[0]")))


def _clip(doc: dict) -> None:
    _model(_part(doc, "model", ""), "model")
    for name, m in _entries(_part(doc, "methods", ""), "methods").items():
        _figures(m, f"methods.{name}")
    figures, series = _part(doc, "figures", ""), _part(doc, "series", "")
    _clip_figures(figures, "figures")
    _clip_series(series, "series")
    modes = series.get("texture_modes") or {}
    for node, rs in figures["texture_mode_r"].items():        # one r per texture mode drawn
        if node in modes and len(rs) != len(modes[node]["sd"]):
            raise _Wrong(f"figures.texture_mode_r.{node} has {len(rs)} entries where {len(modes[node]['sd'])} "
                         "(the texture modes of series.texture_modes) belong")


def _cross_validation(doc: dict) -> None:
    folds = _list(doc.get("folds"), "folds", max_len=1000)
    if not folds:
        raise _Wrong("folds is empty")
    for i, fold in enumerate(folds):
        _span(fold, f"folds[{i}]")
    _number(doc.get("n_folds"), "n_folds", whole=True, lo=len(folds), hi=len(folds), null=False)
    seeds = _numbers(doc.get("seeds"), "seeds", whole=True, null=False)
    if not seeds:
        raise _Wrong("seeds is empty")
    options = _names(_part(doc, "option_sets", "", list), "option_sets")
    baselines = _names(_part(doc, "baselines", "", list), "baselines")
    both = set(options) & set(baselines)
    if both:
        raise _Wrong(f"option set {sorted(both)[0]!r} has a baseline's name")
    for name, cfg in _entries(_part(doc, "configs", ""), "configs").items():
        _config(cfg, f"configs.{name}")
    for row, entry in _entries(_obj(doc.get("table"), "table"), "table").items():
        for metric, cell in _entries(entry, f"table.{row}").items():
            w = f"table.{row}.{metric}"
            for key in ("mean", "worst"):
                _opt(cell, key, _number, w)
            _opt(cell, "per_fold", _numbers, w, len(folds))
            _opt(cell, "defined_folds", _number, w, whole=True, lo=0, hi=len(folds))
            if cell.get("per_seed") is not None:
                for i, per in enumerate(_list(cell["per_seed"], f"{w}.per_seed", len(folds))):
                    _numbers(per, f"{w}.per_seed[{i}]", len(seeds))
    figures = _part(doc, "figures", "")
    _opt(figures, "models_trained", _number, "figures", whole=True, lo=0)
    _opt(figures, "seconds", _number, "figures", lo=0)
    series = _obj(doc.get("series"), "series")
    opening = _obj(series.get("opening"), "series.opening")
    for name in opening:
        _name(name, "series.opening key")
    n = len(_numbers(opening.get("person"), "series.opening.person"))
    for name in options:
        _numbers(opening.get(name), f"series.opening.{name}", n)


def checked_report(doc, path) -> dict:
    """``doc`` (a parsed ``report.json``) when its every field is as the layout says.

    Parameters
    ----------
    doc : object
        The parsed JSON (format, version and kind already checked by the reader).
    path : path
        The file, for the message.

    Raises
    ------
    ReportError
        The first field that is wrong, in one line.
    """
    try:
        doc = _obj(doc, "the report")
        for key in ("written_by", "created"):
            _opt(doc, key, _text, "", max_len=200)
        if doc.get("kind") not in KINDS:
            raise _Wrong(f"kind should be one of {', '.join(KINDS)}, got {_describe(doc.get('kind'))}")
        for i, name in enumerate(_part(doc, "plots", "", list)):
            if not isinstance(name, str) or not _PLOT_NAME.fullmatch(name):
                raise _Wrong(f"plots[{i}] should name a PNG file in the report folder, got {_describe(name)}")
        for i, note in enumerate(_part(doc, "notes", "", list)):
            _text(note, f"notes[{i}]", null=False)
        _input(_part(doc, "input", ""), "input")
        if doc["kind"] == "cross-validation":
            _cross_validation(doc)
        else:
            _clip(doc)
    except _Wrong as exc:
        raise ReportError(f"{path} is a damaged report: {exc}") from None
    return doc
