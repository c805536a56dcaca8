"""Checks for config dataclasses: each names the bad field, its value and what is allowed.

Used from `__post_init__`, so that a bad value fails where it is written, not minutes later inside a
rollout (or never, as a NaN that turns every comparison False would).
"""
from __future__ import annotations

import math
import numbers

import numpy as np


def _is_real(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def check_numbers(config, *, positive=(), non_negative=(), finite=(), unit_interval=()) -> None:
    """Raise ValueError unless each named field is a finite real number in the stated range.

    positive: > 0; non_negative: >= 0; finite: any finite value; unit_interval: in [0, 1].
    """
    owner = type(config).__name__
    rules = [(positive, lambda v: v > 0, "finite and > 0"), (non_negative, lambda v: v >= 0, "finite and >= 0"),
             (finite, lambda v: True, "finite"), (unit_interval, lambda v: 0 <= v <= 1, "in [0, 1]")]
    for names, ok, allowed in rules:
        for name in names:
            v = getattr(config, name)
            if not (_is_real(v) and math.isfinite(v) and ok(v)):
                raise ValueError(f"{owner}.{name}={v!r}: must be {allowed}")


def check_integers(config, minimum: dict[str, int], maximum: dict[str, int] | None = None) -> None:
    """Raise ValueError unless each named field is an integer (not a bool) within [minimum, maximum]."""
    owner, maximum = type(config).__name__, maximum or {}
    for name, lo in minimum.items():
        v, hi = getattr(config, name), maximum.get(name)
        if not (isinstance(v, numbers.Integral) and not isinstance(v, bool) and v >= lo and (hi is None or v <= hi)):
            allowed = f"an integer in [{lo}, {hi}]" if hi is not None else f"an integer >= {lo}"
            raise ValueError(f"{owner}.{name}={v!r}: must be {allowed}")


def check_choice(config, name: str, allowed) -> None:
    """Raise ValueError unless the field's value is one of `allowed`."""
    v = getattr(config, name)
    if v not in tuple(allowed):
        raise ValueError(f"{type(config).__name__}.{name}={v!r}: expected one of {tuple(allowed)}")


def check_bools(config, *names: str) -> None:
    """Raise ValueError unless each named field is a bool (a string 'no' would read as True)."""
    for name in names:
        v = getattr(config, name)
        if not isinstance(v, (bool, np.bool_)):
            raise ValueError(f"{type(config).__name__}.{name}={v!r}: must be True or False")
