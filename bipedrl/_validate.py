"""Small checks that turn a bad value into a ``ValueError`` naming the field and what is allowed."""

from __future__ import annotations

import math
from collections.abc import Iterable


def choice(field: str, value: object, allowed: Iterable[object]) -> None:
    """Raise unless ``value`` is one of ``allowed``."""
    allowed = tuple(allowed)
    if value not in allowed:
        names = ", ".join(repr(a) for a in allowed)
        raise ValueError(f"{field}={value!r} is not allowed; choose one of: {names}")


def boolean(field: str, value: object) -> None:
    """Raise unless ``value`` is a ``bool``."""
    if not isinstance(value, bool):
        raise ValueError(f"{field}={value!r} must be a bool (true or false)")


def number(
    field: str,
    value: object,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    integer: bool = False,
) -> None:
    """Raise unless ``value`` is a finite number inside the stated range.

    Args:
        field: dotted name shown in the message, e.g. ``"dqn.gamma"``.
        value: the value to check.
        low, high: bounds; ``None`` means unbounded on that side.
        low_open, high_open: exclude the bound itself.
        integer: require an ``int`` (``bool`` is refused).
    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        kind = "an integer" if integer else "a number"
        raise ValueError(f"{field}={value!r} must be {kind}")
    if integer and not isinstance(value, int):
        raise ValueError(f"{field}={value!r} must be an integer")
    if not math.isfinite(value):
        raise ValueError(f"{field}={value!r} must be finite")
    lo_ok = low is None or (value > low if low_open else value >= low)
    hi_ok = high is None or (value < high if high_open else value <= high)
    if not (lo_ok and hi_ok):
        left = "(" if low_open else "["
        right = ")" if high_open else "]"
        lo = "-inf" if low is None else f"{low:g}"
        hi = "inf" if high is None else f"{high:g}"
        raise ValueError(f"{field}={value!r} is out of range; allowed {left}{lo}, {hi}{right}")
