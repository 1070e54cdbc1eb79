"""Argument checks shared by the whole package: a number or an integer, or a TypeError / ValueError that names the
argument and what was expected (never an OverflowError from int(inf), never a NaN let through)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["check_number", "check_int", "check_choice"]


def check_number(value, name: str, low=None, low_inclusive: bool = True, allow_inf: bool = False) -> float:
    """``value`` as a float (finite unless ``allow_inf``; >= or > ``low`` if given)."""
    if isinstance(value, bool):
        raise TypeError(f"{name} must be a number, got a bool")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number, got {type(value).__name__}") from None
    if math.isnan(v) or (not allow_inf and not math.isfinite(v)):
        raise ValueError(f"{name} must be finite, got {value}")
    if low is not None and (v < low or (v == low and not low_inclusive)):
        raise ValueError(f"{name} must be {'>=' if low_inclusive else '>'} {low}, got {value}")
    return v


def check_int(value, name: str, low: int | None = None, high: int | None = None) -> int:
    """``value`` as an int (an integral number, not a bool; in [low, high] where given)."""
    ok = not isinstance(value, bool) and isinstance(value, (int, np.integer, float, np.floating)) \
        and math.isfinite(float(value)) and float(value) == int(value)
    if not ok or (low is not None and value < low) or (high is not None and value > high):
        bounds = f" >= {low}" if high is None and low is not None else (f" in {low} .. {high}" if high is not None
                                                                         else "")
        raise ValueError(f"{name} must be an integer{bounds}, got {value!r}")
    return int(value)


def check_choice(value, name: str, choices):
    """``value`` if it is one of ``choices``, else a ValueError naming the argument and the choices."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return value
