"""The registry of settings: each training and synthesis setting declared once, on its configuration field.

A :class:`Setting` says everything about one setting: its command-line flag, its label and help, what values it
takes (a whole number or a number in a range, a fraction, a flag, one of some choices), the stage of the method
it belongs to, and whether ``synth`` and ``evaluate`` may override it on a trained model. It sits on the field of
its configuration dataclass (:func:`setting`), beside the field's default, so that:

- the configuration checks every value through it (:func:`check_fields`: one check, one message);
- ``hierface train``, ``evaluate --cv`` and ``--compare`` get their options from it, and ``synth`` and
  ``evaluate`` their overrides (:func:`add_options`);
- the Training tab's form is drawn from it, and ``hierface info`` lists it.

A configuration may hold others (``TrainConfig.clusters`` is a ``ClusterConfig``): :func:`settings_of` walks
them, naming each setting by its path (``"clusters.k_min"``).
"""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass
from typing import Any

from hierface_core.checks import (
    ErrorFactory,
    check_bool,
    check_choice,
    check_fraction,
    check_number,
    check_whole,
    describe_value,
)
from hierface_core.errors import ConfigError

#: The kinds of value a setting takes.
KINDS = ("whole", "number", "fraction", "flag", "choice")
#: The stages of the method a setting belongs to, in the order the Training tab shows them.
STAGES = ("Appearance", "Speech", "Clusters", "Synthesis", "Training")


@dataclass(frozen=True)
class Setting:
    """One setting of training or synthesis.

    Attributes
    ----------
    flag : str
        The command-line option, ``"--variance"``.
    label : str
        What the Training tab calls it, ``"Variance kept"``; messages use it in lower case.
    help : str
        One or two sentences: what it does (the option's help and the form's tooltip).
    kind : str
        One of :data:`KINDS`.
    stage : str
        One of :data:`STAGES`.
    low, high : number or None
        The range of a "whole" or "number" setting (``high`` None: no upper end).
    low_open : bool
        A "number" must be above ``low``, not at it.
    unit : str
        What a number counts ("frames").
    choices : tuple of str
        The values of a "choice" setting.
    override : bool
        ``synth`` and ``evaluate`` may override it on a trained model (its synthesis follows it).
    override_help : str
        What overriding it does, where that is more than giving it another value.
    """

    flag: str
    label: str
    help: str
    kind: str
    stage: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    unit: str = ""
    choices: tuple[str, ...] = ()
    override: bool = False
    override_help: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS or self.stage not in STAGES or not self.flag.startswith("--"):
            raise ValueError(f"a setting's kind, stage or flag is unknown: {self!r}")
        if (self.kind == "choice") != bool(self.choices):
            raise ValueError(f"{self.flag}: a choice setting, and only one, names its choices")
        if self.kind in ("whole", "number") and self.low is None:
            raise ValueError(f"{self.flag}: a {self.kind} setting has a range")

    @property
    def name(self) -> str:
        """How a message names it: ``"variance kept (--variance)"``."""
        return f"{self.label[0].lower()}{self.label[1:]} ({self.flag})"

    def check(self, value, error: ErrorFactory = ConfigError):
        """``value`` in its plain type if this setting takes it, else ``error`` with the one message."""
        if self.kind == "whole":
            return check_whole(self.name, value, int(self.low), None if self.high is None else int(self.high),
                               unit=self.unit, error=error)
        if self.kind == "number":
            return check_number(self.name, value, self.low, self.high, low_open=self.low_open, unit=self.unit,
                                error=error)
        if self.kind == "fraction":
            return check_fraction(self.name, value, error=error)
        if self.kind == "flag":
            return check_bool(self.name, value, error=error)
        return check_choice(self.name, value, self.choices, error=error)

    def parse(self, text: str):
        """The value a command-line word gives (argparse's ``type``): converted, not checked. A word that is not
        a number stays a string, so that the configuration's one check refuses it, in one line, like any bad value."""
        try:
            if self.kind == "whole":
                return int(text)
            if self.kind in ("number", "fraction"):
                return float(text)
        except ValueError:
            pass
        return text

    def text(self, value) -> str:
        """``value`` as the command line and the form say it: ``on``/``off`` for a flag, ``0.98``, ``cubic``."""
        if self.kind == "flag":
            return "on" if value else "off"
        if isinstance(value, float):
            return f"{value:g}"
        return str(value) if isinstance(value, (int, str)) else describe_value(value)


def option_text(s: Setting, value) -> str:
    """The command-line words that give ``value``: ``--variance 0.98``, ``--detail`` / ``--no-detail``."""
    if s.kind == "flag" and isinstance(value, bool):
        return s.flag if value else "--no-" + s.flag[2:]
    return f"{s.flag} {s.text(value)}"


def setting(default, **declared) -> Any:
    """A dataclass field with ``default`` and the :class:`Setting` ``declared`` (its metadata)."""
    return dataclasses.field(default=default, metadata={"setting": Setting(**declared)})


def settings_of(config_class) -> dict[str, Setting]:
    """Every setting of ``config_class`` and of the configurations its fields hold, by path, in field order."""
    out: dict[str, Setting] = {}
    for f in dataclasses.fields(config_class):
        if "setting" in f.metadata:
            out[f.name] = f.metadata["setting"]
        elif isinstance(f.default_factory, type) and dataclasses.is_dataclass(f.default_factory):
            out.update({f"{f.name}.{k}": s for k, s in settings_of(f.default_factory).items()})
    return out


def check_fields(config, error: ErrorFactory = ConfigError) -> None:
    """Check every setting declared on ``config``'s own fields, and store each in its plain type (frozen too).

    A field whose default is None is optional: None passes (a synthesis option the model decides).
    """
    for f in dataclasses.fields(config):
        s = f.metadata.get("setting")
        value = getattr(config, f.name)
        if s is not None and not (value is None and f.default is None):
            object.__setattr__(config, f.name, s.check(value, error))


def value_at(config, path: str):
    """The value of setting ``path`` (``"clusters.k_min"``) of ``config``."""
    for part in path.split("."):
        config = getattr(config, part)
    return config


def recorded_value(record, path: str):
    """The value of setting ``path`` in a configuration as a file records it (``TrainConfig.to_dict``'s nested
    JSON objects), or None where the record lacks it or is not an object."""
    for part in path.split("."):
        record = record.get(part) if isinstance(record, dict) else None
    return record


def with_values(config, values: dict[str, Any]):
    """``config`` with the settings ``values`` (by path) replaced, nested configurations included; checked."""
    own, nested = {}, {}
    for path, value in values.items():
        head, _, rest = path.partition(".")
        if rest:
            nested.setdefault(head, {})[rest] = value
        else:
            own[head] = value
    for head, inner in nested.items():
        own[head] = with_values(getattr(config, head), inner)
    return dataclasses.replace(config, **own) if own else config


def dest(path: str) -> str:
    """The argparse destination of setting ``path``."""
    return "setting:" + path


def add_options(parser: argparse.ArgumentParser, settings: dict[str, Setting], defaults=None, *,
                overriding: str | None = None, grouped: bool = False) -> None:
    """An option per setting: its flag, its parser, its help with its range and default (from ``defaults``, a
    configuration, when given). ``overriding``: the options override a trained model's (``"the model's"``), so
    their default is the model's own. Every option's value is None unless given. With ``grouped``, the
    options are listed under their stages (:data:`STAGES`), in that order."""
    groups = {}
    if grouped:
        order = sorted(settings.items(), key=lambda item: STAGES.index(item[1].stage))
        settings = dict(order)
        groups = {stage: parser.add_argument_group(f"{stage.lower()} settings") for stage in STAGES
                  if any(s.stage == stage for s in settings.values())}
    for path, s in settings.items():
        kw: dict[str, Any] = {"dest": dest(path), "default": None}
        if s.kind == "flag":
            kw["action"] = argparse.BooleanOptionalAction
        else:
            kw["type"] = s.parse
            kw["metavar"] = "{" + ",".join(s.choices) + "}" if s.kind == "choice" else s.kind.upper()
        if overriding:
            what = s.override_help or f"override {overriding} own (train {s.flag}): {s.help}"
        else:
            default = "" if defaults is None else f"; default {s.text(value_at(defaults, path))}"
            what = f"{s.help} ({describe_range(s)}{default})" if s.kind != "choice" else f"{s.help} ({default[2:]})"
        groups.get(s.stage, parser).add_argument(s.flag, help=what.replace("%", "%%"), **kw)


def describe_range(s: Setting) -> str:
    """What values ``s`` takes, for its help: ``1..101 frames``, ``a share in 0..1, above 0``, ``on or off``."""
    if s.kind == "fraction":
        return "a share in 0..1, above 0"
    if s.kind == "flag":
        return "on or off"
    if s.kind == "choice":
        return "one of " + ", ".join(s.choices)
    fmt = (lambda v: f"{v:g}") if s.kind == "number" else (lambda v: str(int(v)))
    span = f"{fmt(s.low)}.." + ("" if s.high is None else fmt(s.high))
    return span + (f" {s.unit}" if s.unit else "") + (f", above {fmt(s.low)}" if s.low_open else "")


def given(args: argparse.Namespace, settings: dict[str, Setting]) -> dict[str, Any]:
    """The settings given on the command line, by path."""
    values = vars(args)
    return {path: values[dest(path)] for path in settings if values.get(dest(path)) is not None}

