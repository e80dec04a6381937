"""The value checks every configuration and reader shares: numbers in range, integers, arrays.

Each raises :class:`~nbvplan.errors.InputError` naming the source (a file, an option, or ""
for a value given in code) and the field, so the CLI can print it as one line. Booleans are
never numbers here: JSON's ``true`` must not pass as 1.
"""

from __future__ import annotations

import math
import reprlib

import numpy as np

from nbvplan.errors import InputError

_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxstring, _REPR.maxother, _REPR.maxlist, _REPR.maxdict = 2, 40, 40, 4, 4


def short_repr(value: object, limit: int = 40) -> str:
    """A short one-line repr of any input value, for error messages; depth- and
    length-limited, so no input value can make it slow or recurse deeply."""
    try:
        text = _REPR.repr(value)
    except (ValueError, RecursionError):  # e.g. an int beyond Python's str digit limit
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[:limit - 3] + "..."


def is_number(value: object) -> bool:
    """A real number (Python or numpy) that is not a bool."""
    return (isinstance(value, int | float | np.integer | np.floating)
            and not isinstance(value, bool | np.bool_))


def _interval_text(low: float, high: float, low_open: bool, high_open: bool) -> str:
    return f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"


def check_number(field: str, value: object, low: float = -math.inf, high: float = math.inf,
                 *, low_open: bool = False, high_open: bool = False,
                 source: str = "") -> float:
    """``value`` as a finite float inside the interval from ``low`` to ``high``.

    The ends are closed unless ``low_open`` / ``high_open``; infinite ends only say "finite".
    """
    if not is_number(value):
        raise InputError(source, field, f"must be a number, got {short_repr(value)}")
    try:
        number = float(value)
    except OverflowError:  # an integer beyond float range
        number = math.inf
    inside = ((number > low if low_open else number >= low)
              and (number < high if high_open else number <= high))
    if not (math.isfinite(number) and inside):
        if math.isinf(low) and math.isinf(high):
            raise InputError(source, field, f"must be finite, got {short_repr(value)}")
        interval = _interval_text(low, high, low_open, high_open)
        raise InputError(source, field, f"must be a number in {interval}, "
                         f"got {short_repr(value)}")
    return number


def check_integer(field: str, value: object, low: int, high: int | None = None, *,
                  source: str = "") -> int:
    """``value`` as an int in ``low..high`` (no upper end when ``high`` is None)."""
    if (isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer)
            or value < low or (high is not None and value > high)):
        span = f">= {low}" if high is None else f"in {low}..{high}"
        raise InputError(source, field, f"must be an integer {span}, got {short_repr(value)}")
    return int(value)


def check_choice(field: str, value: object, choices: tuple[str, ...], *,
                 source: str = "") -> str:
    """``value`` is one of ``choices`` (strings)."""
    if value not in choices:
        raise InputError(source, field, f"must be one of {', '.join(choices)}, "
                         f"got {short_repr(value)}")
    return str(value)


def check_numbers(field: str, value: object, count: int, low: float = -math.inf,
                  high: float = math.inf, *, low_open: bool = False,
                  source: str = "") -> tuple[float, ...]:
    """``value`` as ``count`` finite floats, each inside ``[low, high]`` (``(low`` if open)."""
    try:
        items = tuple(value)  # type: ignore[arg-type]
    except TypeError:
        raise InputError(source, field, f"must be {count} numbers, got {short_repr(value)}"
                         ) from None
    if len(items) != count:
        raise InputError(source, field, f"must be {count} numbers, got {short_repr(value)}")
    return tuple(check_number(field, item, low, high, low_open=low_open, source=source)
                 for item in items)


def check_interval(field: str, value: object, low: float = -math.inf,
                   high: float = math.inf, *, low_open: bool = False,
                   source: str = "") -> tuple[float, float]:
    """A (minimum, maximum) pair inside ``[low, high]``, with minimum <= maximum."""
    lo, hi = check_numbers(field, value, 2, low, high, low_open=low_open, source=source)
    if lo > hi:
        raise InputError(source, field, f"minimum {lo:g} is above maximum {hi:g}")
    return lo, hi


def finite_array(field: str, value: object, shape: tuple[int, ...], *,
                 source: str = "") -> np.ndarray:
    """``value`` as a float64 array of exactly ``shape``, every element finite."""
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise InputError(source, field, f"must be numbers of shape {shape}") from None
    if array.shape != shape:
        raise InputError(source, field, f"expected shape {shape}, got {array.shape}")
    if not np.isfinite(array).all():
        raise InputError(source, field, "must be finite")
    return array
