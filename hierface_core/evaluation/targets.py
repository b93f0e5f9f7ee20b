"""The targets hierface holds its figures to: one table, read by the report, the Report view and the benches.

The figures are METRICS.md's; the targets are hierface's own. A target is a bound on one figure (``>= 0.65``, a range
``0.8-1.2``); :func:`target_for` says which applies to a figure of a kind of report (the worst fold of a
cross-validation, another speaker's clip).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Target:
    """A bound on one figure.

    Attributes
    ----------
    key : str
        Its name in :data:`TARGETS`.
    name : str
        How the report and its view name it ("r_open (mean)").
    low, high : float or None
        The figure must be at least ``low`` and at most ``high`` (None: no bound on that side).
    """

    key: str
    name: str
    low: float | None = None
    high: float | None = None

    @property
    def text(self) -> str:
        """``>= 0.65``, ``<= 1.5``, ``0.8-1.2`` (``-1..1`` when the range starts below 0)."""
        if self.high is None:
            return f">= {self.low:g}"
        if self.low is None:
            return f"<= {self.high:g}"
        return f"{self.low:g}{'..' if self.low < 0 else '-'}{self.high:g}"

    def met(self, value) -> bool | None:
        """Whether ``value`` meets this target; None when there is no value (or it is not finite)."""
        if value is None or isinstance(value, bool) or not isinstance(value, (int, float)) or value != value:
            return None
        v = float(value)
        return (self.low is None or v >= self.low) and (self.high is None or v <= self.high)

    def phrase(self, value) -> str:
        """``target >= 0.65: met`` (or ``missed``, ``n/a``)."""
        ok = self.met(value)
        return f"target {self.text}: {'met' if ok else 'missed' if ok is not None else 'n/a'}"


#: Every target, by key.
TARGETS: dict[str, Target] = {t.key: t for t in (
    Target("r_open", "r_open (mean)", low=0.65),                       # cross-validated mean, the same speaker
    Target("r_open_worst", "worst fold", low=0.55),
    Target("r_open_other", "r_open (another speaker)", low=0.55),      # other speakers' clips
    Target("opening_amplitude", "opening amplitude", low=0.8, high=1.2),
    Target("mouth_sharpness", "mouth sharpness", low=0.8),
    Target("seam_step", "seam step", high=1.5),
    Target("inner_mouth_brightness", "inner-mouth brightness", low=0.95),        # median over open frames
    Target("inner_mouth_brightness_p10", "inner-mouth brightness, 10th percentile", low=0.85),
    Target("av_offset", "A/V offset", low=-1.0, high=1.0),
)}


def target_for(kind: str, figure: str, stat: str = "mean") -> Target | None:
    """The target of ``figure`` in a report of ``kind`` (its ``stat``, in a cross-validation), or None."""
    if figure == "r_open":
        if kind == "cross-validation":
            return TARGETS["r_open_worst" if stat == "worst" else "r_open"]
        return TARGETS["r_open_other" if kind == "other-speaker" else "r_open"]
    if figure in ("seam_step_mouth", "seam_step_face", "seam_step"):
        return TARGETS["seam_step"]
    held = ("opening_amplitude", "mouth_sharpness", "av_offset", "inner_mouth_brightness", "inner_mouth_brightness_p10")
    return TARGETS.get(figure) if figure in held else None
