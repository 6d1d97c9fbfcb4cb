"""Argument checks shared by every public constructor: bad input gets a ``ValueError`` that names it, early.

Each check returns the value it accepted (converted where that is lossless: an ``np.integer`` to
``int``, an ``int`` to ``float``), so a constructor can write ``self.gamma = check_range("gamma", gamma, 0, 1)``.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Any

__all__ = [
    "check_count",
    "check_number",
    "check_range",
    "check_step_sizes",
]


def check_count(name: str, value: Any, minimum: int = 1) -> int:
    """An integer ``>= minimum`` (``bool`` and ``2.5`` are rejected, ``2.0`` too: counts are integers)."""
    kind = {0: "a non-negative integer", 1: "a positive integer"}.get(minimum, f"an integer >= {minimum}")
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be {kind}, got {value!r} ({type(value).__name__}).")
    if value < minimum:
        raise ValueError(f"{name} must be {kind}, got {value!r}.")
    return int(value)


def check_number(name: str, value: Any, *, positive: bool = False, non_negative: bool = False) -> float:
    """A finite real number (optionally ``> 0`` or ``>= 0``); strings, ``nan`` and ``inf`` are rejected."""
    condition = " > 0" if positive else " >= 0" if non_negative else ""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a finite number{condition}, got {value!r} ({type(value).__name__}).")
    value = float(value)
    if not math.isfinite(value) or (positive and value <= 0) or (non_negative and value < 0):
        raise ValueError(f"{name} must be a finite number{condition}, got {value!r}.")
    return value


def check_range(name: str, value: Any, low: float, high: float, *, low_open: bool = False, high_open: bool = False) -> float:
    """A finite number in the interval from ``low`` to ``high`` (open at either end if asked)."""
    interval = f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(float(value)):
        raise ValueError(f"{name} must be a number in {interval}, got {value!r}.")
    value = float(value)
    below = value <= low if low_open else value < low
    above = value >= high if high_open else value > high
    if below or above:
        raise ValueError(f"{name} must be in {interval}, got {value!r}.")
    return value


def check_step_sizes(name: str, value: Any) -> tuple[float, ...]:
    """One positive step size, or a non-empty sequence of them (one per inner step), as a tuple."""
    values = [value] if isinstance(value, (numbers.Real, str)) else value
    if hasattr(values, "tolist"):  # numpy arrays and tensors
        values = values.tolist()
    if not isinstance(values, Sequence) or isinstance(values, str) or len(values) == 0:
        raise ValueError(
            f"{name} must be a positive number or a non-empty sequence of them (one per inner step), got {value!r}."
        )
    return tuple(check_number(f"{name}[{i}]" if len(values) > 1 else name, v, positive=True) for i, v in enumerate(values))
