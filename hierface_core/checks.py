"""The one check of a number, a flag or a choice, with one message for each kind of bad value.

Every setting, file field and option of hierface is checked here, so that "is this a whole number" has one
answer and a bad value reads the same wherever it comes from: ``variance kept (--variance) must be a number in
0..1 (above 0), got 1.5``. A check returns the value in its plain Python type (``int``, ``float``, ``str``,
``bool``) or raises ``error(message)``: :class:`~hierface_core.errors.ConfigError` unless the caller names
another :class:`~hierface_core.errors.HierfaceError` (a file's reader passes a class, or a function that puts
the file's name in front).

The meanings, once:

- a *whole number* is an ``int`` or a NumPy integer, never a ``bool`` (:func:`is_whole_number`); a file may
  also write it as a float with no fraction (``256.0``): :func:`is_whole_valued` takes that too, and
  :func:`check_whole` takes it when ``float_ok`` is set;
- a *number* is an ``int`` or a ``float`` (or NumPy's), never a ``bool``; the checks refuse NaN and infinity;
- a *choice* is one of a tuple of strings, compared exactly.
"""

from __future__ import annotations

import math
import numbers
from typing import Callable, Sequence

import numpy as np

from hierface_core.errors import ConfigError, HierfaceError

#: What a check raises: an error class, or a function of the message giving the error.
ErrorFactory = Callable[[str], HierfaceError]


def describe_value(value) -> str:
    """A short phrase naming a (JSON) value in a message: ``the string '1'``, ``null``, ``a list of 3 items``."""
    if value is None:
        return "null"
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, str):
        text = repr(value)
        return f"the string {text if len(text) <= 40 else text[:36] + '...' + text[0]}"
    if isinstance(value, numbers.Integral):
        value = int(value)
        if value.bit_length() > 64:
            sign = "a negative" if value < 0 else "a"
            return f"{sign} whole number of about {int(value.bit_length() * 0.30103) + 1} digits"
        return str(value)
    if isinstance(value, numbers.Real):
        return repr(float(value))
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)} item{'s' if len(value) != 1 else ''}"
    if isinstance(value, dict):
        return "an object"
    return f"a {type(value).__name__}"


def describe_items(value, most: int = 4) -> str:
    """Like :func:`describe_value`, but a short list shows its items: ``[0, the string 'w', 1]``."""
    if isinstance(value, (list, tuple)) and len(value) <= most:
        return f"[{', '.join(describe_value(v) for v in value)}]"
    return describe_value(value)


def is_whole_number(value) -> bool:
    """True for ints (Python or NumPy), False for bools, floats and everything else."""
    return isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))


def is_whole_valued(value) -> bool:
    """A whole number, or a finite float with no fraction (``256.0``); never a bool, NaN or infinity."""
    if is_whole_number(value):
        return True
    return is_real_number(value) and math.isfinite(float(value)) and float(value).is_integer()


def is_real_number(value) -> bool:
    """True for ints and floats (Python or NumPy), NaN and infinity included; False for bools and the rest."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def as_float(value) -> float:
    """``float(value)`` of a real number, infinite when it is too large for a float (a 400-digit integer)."""
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


def _range_text(low, high, unit: str) -> str:
    unit = f" {unit}" if unit else ""
    if high is None:
        return f"of at least {low:g}{unit}" if isinstance(low, float) else f"of at least {low}{unit}"
    fmt = (lambda v: f"{v:g}") if isinstance(low, float) or isinstance(high, float) else str
    return f"in {fmt(low)}..{fmt(high)}{unit}"


def check_whole(what: str, value, low: int, high: int | None = None, *, unit: str = "", float_ok: bool = False,
                error: ErrorFactory = ConfigError) -> int:
    """``value`` as an ``int`` in ``low..high`` (no upper end when ``high`` is None), or ``error``.

    ``float_ok`` also takes a float with no fraction (:func:`is_whole_valued`), as a file may write one.
    The range is compared before any conversion, so a 400-digit integer is out of range, not an OverflowError.
    """
    whole = is_whole_valued(value) if float_ok else is_whole_number(value)
    if whole and low <= value and (high is None or value <= high):
        return int(value)
    raise error(f"{what} must be a whole number {_range_text(low, high, unit)}, got {describe_value(value)}")


def check_number(what: str, value, low: float, high: float | None = None, *, low_open: bool = False,
                 unit: str = "", error: ErrorFactory = ConfigError) -> float:
    """``value`` as a finite ``float`` in ``low..high`` (above ``low`` when ``low_open``), or ``error``."""
    if is_real_number(value):
        v = as_float(value)
        if math.isfinite(v) and (v > low if low_open else v >= low) and (high is None or v <= high):
            return v
    end = " (above " + (f"{low:g}" if isinstance(low, float) else str(low)) + ")" if low_open else ""
    raise error(f"{what} must be a number {_range_text(low, high, unit)}{end}, got {describe_value(value)}")


def check_finite(what: str, value, *, error: ErrorFactory = ConfigError) -> float:
    """``value`` as a finite ``float`` of any size, or ``error``."""
    if is_real_number(value) and math.isfinite(as_float(value)):
        return as_float(value)
    raise error(f"{what} must be a finite number, got {describe_value(value)}")


def check_fraction(what: str, value, *, error: ErrorFactory = ConfigError) -> float:
    """``value`` as a ``float`` in (0, 1] (a share, a variance kept), or ``error``."""
    if is_real_number(value) and 0 < as_float(value) <= 1:
        return as_float(value)
    raise error(f"{what} must be a fraction in (0, 1] (e.g. 0.98), got {describe_value(value)}")


def check_bool(what: str, value, *, error: ErrorFactory = ConfigError) -> bool:
    """``value`` as a ``bool`` (Python's or NumPy's), or ``error``: 0 and 1 are not flags."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise error(f"{what} must be true or false, got {describe_value(value)}")


def check_choice(what: str, value, choices: Sequence[str], *, error: ErrorFactory = ConfigError) -> str:
    """``value`` if it is one of ``choices``, or ``error`` naming them all."""
    if isinstance(value, str) and value in choices:
        return value
    raise error(f"{what} must be one of {', '.join(choices)}, got {describe_value(value)}")


#: The frame rates hierface reads and writes: a video, a model or a landmark file at another rate is refused.
MIN_FPS = 1.0
MAX_FPS = 1000.0


def check_fps(what: str, value, *, error: ErrorFactory = ConfigError) -> float:
    """``value`` as a float frame rate in :data:`MIN_FPS`..:data:`MAX_FPS` frames/s, or ``error``."""
    return check_number(what, value, MIN_FPS, MAX_FPS, unit="frames/s", error=error)
