"""Integrals of sampled functions: the cumulative, fourth-order accurate integral of samples
on any increasing grid (a cubic through four neighbouring samples per interval).

The weights depend on the grid only and are kept for the last few grids, so a batch of
quantities on one grid (a sweep's take-off grid) is integrated with one set of weights.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Tuple

import numpy as np

__all__ = ["cumulative_integral", "cumulative_integral_rows"]


def cumulative_integral(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Cumulative integral of samples ``y`` over ``t``, 0 at ``t[0]``.

    Each interval [t_i, t_i+1] is integrated exactly for the cubic through four neighbouring
    samples (i-1 .. i+2; one-sided at the ends), so the error is O(h^4) overall for smooth y
    on any increasing grid. Three samples: the quadratic; two: the trapezoid. Repeated times
    (an event refined onto a step) are merged.

    Parameters
    ----------
    t : array_like, shape (n,)
        Non-decreasing times.
    y : array_like, shape (n,)
        Samples.

    Returns
    -------
    ndarray, shape (n,)
        The integral from ``t[0]`` to each ``t[i]``.

    Raises
    ------
    ValueError
        If the shapes differ or ``t`` decreases.

    Examples
    --------
    A cubic is integrated exactly, on an uneven grid too:

    >>> t = np.array([0.0, 0.1, 0.35, 0.5, 1.0])
    >>> round(float(cumulative_integral(t, t**3)[-1]), 12)      # integral of t^3 over [0, 1]
    0.25
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or y.shape != t.shape:
        raise ValueError(f"t and y must be 1-D of equal length, got {t.shape} and {y.shape}")
    n = len(t)
    out = np.zeros(n)
    if n < 2:
        return out
    h = np.diff(t)
    if np.any(h < 0.0):
        raise ValueError("t must not decrease")
    if np.any(h == 0.0):
        idx = np.concatenate([[0], np.nonzero(h > 0.0)[0] + 1])
        sub = cumulative_integral(t[idx], y[idx])
        # a repeated time adds nothing: carry the integral at the first occurrence forward
        pos = np.searchsorted(idx, np.arange(n), side="right") - 1
        return sub[pos]
    m = min(n, 4)
    if m == 2:
        out[1] = 0.5 * h[0] * (y[0] + y[1])
        return out
    nodes, w = _cubic_weights(t)
    pieces = h * np.einsum("ij,ij->i", w, y[nodes])
    out[1:] = np.cumsum(pieces)
    return out


def cumulative_integral_rows(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """:func:`cumulative_integral` of every row of ``y`` on one grid ``t``, the weights formed once.

    Each row's result equals ``cumulative_integral(t, row)`` bit for bit (the same weights,
    the same per-interval sums and the same running sum).

    Parameters
    ----------
    t : array_like, shape (n,)
        Non-decreasing times.
    y : array_like, shape (r, n)
        Samples, one quantity per row.

    Returns
    -------
    ndarray, shape (r, n)

    Raises
    ------
    ValueError
        If ``y`` is not (r, n) or ``t`` decreases.

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 9)
    >>> y = np.vstack([t ** 3, np.cos(t)])
    >>> out = cumulative_integral_rows(t, y)
    >>> bool(np.array_equal(out[1], cumulative_integral(t, y[1]))), float(out[0, -1])
    (True, 0.25)
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or y.ndim != 2 or y.shape[1] != len(t):
        raise ValueError(f"t must be 1-D and y 2-D with len(t) columns, got {t.shape} and {y.shape}")
    h = np.diff(t)
    if len(t) < 3 or not np.all(h > 0.0):              # short grids and repeated times: row by row
        return np.array([cumulative_integral(t, row) for row in y]).reshape(y.shape)
    nodes, w = _cubic_weights(t)
    pieces = np.empty((y.shape[0], len(h)))
    for r in range(y.shape[0]):                         # the 1-D call's einsum on each row (same summation)
        pieces[r] = np.einsum("ij,ij->i", w, y[r][nodes])
    out = np.zeros(y.shape)
    out[:, 1:] = np.cumsum(h * pieces, axis=1)
    return out


_WEIGHTS: "OrderedDict[bytes, Tuple[np.ndarray, np.ndarray]]" = OrderedDict()
_WEIGHTS_KEPT = 64
_WEIGHTS_LOCK = threading.Lock()


def _cubic_weights(t: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Node indices (n-1, m) and weights (n-1, m) of ``cumulative_integral`` on grid ``t``.

    They depend on the grid only, so they are kept for the last few grids: a sweep
    integrates many quantities of many cases on the same take-off grid.
    """
    key = t.tobytes()
    with _WEIGHTS_LOCK:
        hit = _WEIGHTS.get(key)
        if hit is not None:
            _WEIGHTS.move_to_end(key)
            return hit
    n = len(t)
    m = min(n, 4)
    h = np.diff(t)
    # nodes per interval i: first node index s_i, m consecutive samples
    i = np.arange(n - 1)
    first = np.clip(i - (m // 2 - 1), 0, n - m)
    nodes = first[:, None] + np.arange(m)[None, :]                      # (n-1, m)
    x = (t[nodes] - t[i][:, None]) / h[:, None]                           # nodes scaled to the interval [0, 1]
    powers = np.arange(m)
    vt = np.transpose(x[:, :, None] ** powers[None, None, :], (0, 2, 1))  # (n-1, m, m): row k = x_j^k
    moments = 1.0 / (powers + 1.0)                                        # int_0^1 x^k dx
    w = np.linalg.solve(vt, np.broadcast_to(moments, (n - 1, m))[..., None])[..., 0]
    nodes.setflags(write=False)
    w.setflags(write=False)
    with _WEIGHTS_LOCK:
        _WEIGHTS[key] = (nodes, w)
        if len(_WEIGHTS) > _WEIGHTS_KEPT:
            _WEIGHTS.popitem(last=False)
    return nodes, w
