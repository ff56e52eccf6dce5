"""Argument conversion shared by the Python layer: every array argument becomes a
C-contiguous float64 numpy array, or a ValueError that names the argument.

Shape and finiteness are checked in Rust (``rust/python/src/convert.rs``); this module
only turns arbitrary Python input into the dtype and layout the extension accepts.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def as_array(name: str, value: Any) -> np.ndarray:
    """``value`` as a C-contiguous float64 array; ValueError naming ``name`` otherwise."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"argument {name}: expected an array of numbers, got {type(value).__name__} ({exc})") from None
    return np.ascontiguousarray(arr)


def as_finite(name: str, value: Any, *, positive: bool = False, nonnegative: bool = False) -> float:
    """``value`` as a finite float (optionally > 0 or >= 0); ValueError naming ``name`` otherwise."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {x}")
    if positive and not x > 0:
        raise ValueError(f"{name} must be > 0, got {x}")
    if nonnegative and not x >= 0:
        raise ValueError(f"{name} must be >= 0, got {x}")
    return x
