"""Cheap checks and conversions for the small arrays of one control tick (3 to 10 entries,
where numpy's per-call overhead costs more than the arithmetic)."""
from __future__ import annotations

import math

import numpy as np


def all_finite(x: np.ndarray) -> bool:
    """``np.all(np.isfinite(x))`` for a small 1-d float array, ~10x cheaper: a sum is finite
    only if every term is (the exact check runs only when it is not, e.g. on an overflow)."""
    return math.isfinite(sum(x.tolist())) or bool(np.isfinite(x).all())


def floats(values) -> list:
    """A 1-d array or sequence as a list of Python floats (cheap scalar arithmetic)."""
    return np.asarray(values, float).tolist()
