"""What a model was built from and with, as text: ``hierface info`` and the Training tab's summary.

Read from the manifest alone (no array is loaded). Whatever an edit removed from the record shows
as "?" rather than failing.
"""

from __future__ import annotations

import os

from hierface_core.errors import HierfaceError
from hierface_core.files.hierarchy import Hierarchy, hierarchy_name, tree_text


class _Info:
    """Read-only access to a manifest's ``info`` record that shows "?" for whatever an edit removed."""

    def __init__(self, value):
        self.value = value

    def __getitem__(self, key) -> "_Info":
        v = self.value
        if isinstance(v, dict):
            return _Info(v.get(key))
        return _Info(None)

    def num(self, fmt: str = "", scale: float = 1.0) -> str:
        v = self.value
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            if fmt == "d":
                return str(int(v)) if float(v).is_integer() else "?"
            return format(v * scale, fmt)
        return "?"

    def items(self):
        return [(k, _Info(v)) for k, v in self.value.items()] if isinstance(self.value, dict) else []

    def list(self):
        return [_Info(v) for v in self.value] if isinstance(self.value, list) else []

    def __str__(self) -> str:
        return "?" if self.value is None else str(self.value)


def _frames_text(fr: _Info, inp: _Info) -> str:
    used = fr["used"].num("d")
    skipped = fr["skipped_without_landmarks"].num("d")
    rng = inp["frames"].value
    if isinstance(rng, list) and len(rng) == 2:
        where = f"frames {rng[0]}:{rng[1]} of the video"
    else:
        where = "all frames of the video"
    return (f"{used} used ({fr['first'].num('d')}..{fr['last'].num('d')}) from {where}, "
            f"{skipped} skipped without landmarks")


def k_selection(node_info) -> tuple[list[int], list[list[float]]]:
    """The k grid tried for a node and the held-out error of each start at each k (from ``info["nodes"][NAME]``)."""
    table: dict[int, list[float]] = {}
    rows = node_info.get("k_selection") if isinstance(node_info, dict) else None
    for r in rows if isinstance(rows, list) else []:
        if (isinstance(r, dict) and isinstance(r.get("k"), int) and not isinstance(r.get("k"), bool)
                and isinstance(r.get("error"), (int, float)) and not isinstance(r.get("error"), bool)):
            table.setdefault(r["k"], []).append(float(r["error"]))
    ks = sorted(table)
    return ks, [table[k] for k in ks]


def grid_edge_note(node_info) -> str | None:
    """A warning when the chosen k is the smallest or largest k tried (the best k may lie beyond the grid)."""
    ks, _ = k_selection(node_info)
    k = node_info.get("k") if isinstance(node_info, dict) else None
    if len(ks) < 2 or k not in ks:
        return None
    if k == ks[0]:
        return (f"k={k} is the smallest k tried: fewer clusters might predict better "
                "(lower the grid's start, --k-min)")
    if k == ks[-1]:
        return (f"k={k} is the largest k tried: more clusters might predict better "
                "(raise the grid's end, --k-max, or --max-k-share)")
    return None


#: The width of a summary line's label column (``hierface info``'s layout: two spaces, the label, a space).
LABEL_WIDTH = 13


def format_rows(rows: list[tuple[str, str]]) -> list[str]:
    """``(label, text)`` rows as ``hierface info`` prints them: the label in a column, a continuation row
    (label "") indented under the text above it."""
    return [f"  {label:<{LABEL_WIDTH}} {text}" for label, text in rows]


def grid_cap_note(node_info, clusters_config) -> str | None:
    """Why the k grid tried stops below the largest k asked for (``clusters_config``: the training record's
    ``config["clusters"]``), or None when it does not."""
    ks, _ = k_selection(node_info)
    cfg = clusters_config if isinstance(clusters_config, dict) else {}
    k_max, fraction = cfg.get("k_max"), cfg.get("max_k_fraction")
    if not ks or not isinstance(k_max, int) or isinstance(k_max, bool) or ks[-1] >= k_max:
        return None
    share = (f"{fraction:g} of " if isinstance(fraction, (int, float)) and not isinstance(fraction, bool)
             else "a share of ")
    return (f"the grid stops at k={ks[-1]}, below the largest k {k_max}: k is at most {share}the frames the "
            "clusters are fitted on (the held-out blocks left out; --max-k-share)")


def hierarchy_rows(raw) -> list[tuple[str, str]]:
    """The rows on a model's tree (``Hierarchy.to_dict()``'s list): its preset's name, or every node too."""
    try:
        h = Hierarchy.from_dict(raw)
    except (HierfaceError, TypeError, ValueError, KeyError):
        return [("hierarchy", "?")]
    name = hierarchy_name(h)
    rows = [("hierarchy", f"{name or 'custom'}: {tree_text(h)}")]
    if name is None:
        rows += [("", f"{n.name}: {', '.join(n.groups)}; margin {n.margin:g}, texture scale {n.texture_scale:g}")
                 for n in h.nodes]
    return rows


def hierarchy_lines(raw) -> list[str]:
    """:func:`hierarchy_rows` as printed lines."""
    return format_rows(hierarchy_rows(raw))


def summary_title(path: str | os.PathLike) -> str:
    """The first line of ``hierface info MODEL``."""
    return f"hierface model {path}"


def summary_rows(manifest: dict, size_bytes: int) -> list[tuple[str, str]]:
    """What ``hierface info`` says of a model's ``manifest`` (``size_bytes`` on disk), as ``(label, text)``
    rows; a row with the label "" continues the one above it."""
    rows: list[tuple[str, str]] = []
    row = rows.append
    info = _Info(manifest.get("info", {}))
    inp, fr = info["inputs"], info["frames"]
    w, h = manifest["image_size"]
    row(("created", f"{info['created']} by hierface {info['hierface_version']}, Python {info['python']}"))
    row(("video", f"{inp['video']}  sha256 {str(inp['video_sha256'])[:16]}..."))
    row(("landmarks", f"{inp['landmarks']}  sha256 {str(inp['landmarks_sha256'])[:16]}..."))
    row(("frames", _frames_text(fr, inp)))
    row(("image", f"{w}x{h} at {manifest['fps']:g} frames/s"))
    row(("speech", f"{info['speech']['modes'].num('d')} PCA modes "
                   f"({info['speech']['variance_kept'].num('.1f', 100)}% variance) of "
                   f"{_Info(manifest.get('mfcc'))['n_mfcc'].num('d')} MFCCs; "
                   f"speaker normalisation {manifest.get('speaker_norm', '?')}"
                   + ("; with c0 (log energy)" if _Info(manifest.get("mfcc"))["c0"].value is True else "")))
    row(("smoothing", f"{manifest['smoothing']} frames"))
    method = manifest.get("method", "paper")
    if method == "kernel":
        k = info["config"]["kernel"]
        spread = ""
        if k["gain"].value is True:
            spread = (", the predictable spread restored" if k["gain_mode"].value == "predictable"
                      else ", spread restored")
        scale = "z-scored" if k["whiten"].value is not False else "at the speech PCA's scale"
        taper = k["taper"].value
        taper = (f", weighted by a {taper:g}-frame taper" if isinstance(taper, (int, float)) and taper > 0 else "")
        row(("method", f"kernel: appearance from {k['context'].num('d')} speech frames either side, "
                       f"{scale}{taper} (kernel ridge regression{spread}); clusters kept for display"))
    else:
        row(("method", "paper: the clusters of eqs 8-11"))
    row(("warps", f"{manifest.get('interpolation', 'linear')} interpolation"))
    config = info["config"]
    row(("detail", "a layer from the training frames on each child of the root" if config["detail"].value is True
         else "off"))
    silence = info["silence"].value
    if isinstance(silence, dict):
        s = _Info(silence)
        row(("silence", f"under {s['threshold'].num('.2f')} nats below each recording's speech level "
                        f"({s['threshold_source'].value}), at least {s['min_frames'].num('d')} frames, rests on the "
                        f"closed mouth of {s['n_closed'].num('d')} training frames"))
    else:
        row(("silence", "off"))
    row(("temporal", f"{manifest.get('temporal', config['temporal'].value or 'none')}"))
    # the manifest's own tree; a model in memory (the Training tab's) has it in its configuration
    rows += hierarchy_rows(manifest.get("hierarchy", info["config"]["hierarchy"].value))
    for name, n in info["nodes"].items():
        row((f"node {name}", f"{n['points'].num('d')} points, {n['pixels'].num('d')} pixels; modes: shape "
                             f"{n['shape_modes'].num('d')} ({n['shape_variance_kept'].num('.1f', 100)}%), texture "
                             f"{n['texture_modes'].num('d')} ({n['texture_variance_kept'].num('.1f', 100)}%), "
                             f"appearance {n['appearance_modes'].num('d')} "
                             f"({n['appearance_variance_kept'].num('.1f', 100)}%)"))
        row(("", f"k={n['k'].num('d')}, W_s r={n['shape_weight'].num('.3g')}, W_c={n['w_c'].num('.3g')}"))
        table: dict[str, list[str]] = {}
        for r in n["k_selection"].list():
            table.setdefault(r["k"].num("d"), []).append(r["error"].num(".3f"))
        if table:
            row(("", "k selection (held-out error per start): " + "; ".join(
                f"k={k}: " + " ".join(errs) for k, errs in table.items())))
        edge = grid_edge_note(n.value)
        if edge:
            row(("", f"note: {edge}"))
        cap = grid_cap_note(n.value, info["config"]["clusters"].value)
        if cap:
            row(("", f"note: {cap}"))
    rows += settings_rows(manifest)
    row(("packages", ", ".join(f"{k} {v}" for k, v in info["packages"].items())))
    for w_ in info["warnings"].list():
        row(("warning", f"{w_}"))
    row(("size on disk", f"{size_bytes / 1e6:.1f} MB"))
    return rows


def settings_rows(manifest: dict) -> list[tuple[str, str]]:
    """Every training setting the model was trained with (its ``info["config"]``), stage by stage, as the options
    of ``hierface train`` that give it: ``("settings", "Appearance: --variance 0.98, ...")``."""
    from hierface_core.settings import STAGES, option_text, recorded_value
    from hierface_core.speech_appearance.config import TRAIN_SETTINGS

    config = _Info(manifest.get("info", {}))["config"].value
    rows = []
    for stage in STAGES:
        words = []
        for path, s in TRAIN_SETTINGS.items():
            if s.stage == stage:
                value = recorded_value(config, path)
                words.append(f"{s.flag} ?" if value is None else option_text(s, value))
        if words:
            rows.append(("settings" if not rows else "", f"{stage}: {', '.join(words)}"))
    return rows


def summary_lines(manifest: dict, size_bytes: int, path: str | os.PathLike) -> list[str]:
    """The lines ``hierface info MODEL`` prints for a model's ``manifest`` (``size_bytes`` on disk)."""
    return [summary_title(path)] + format_rows(summary_rows(manifest, size_bytes))
