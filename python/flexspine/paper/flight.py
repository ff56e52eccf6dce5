"""Ballistic flight and take-off impulses (paper eq. 9, 12, 13).

Measured from the lift-off point (LO), the CoM flies a parabola that rises by h
and lands at (x_LA, y_LA) (MODEL.md section 6 step 2):

    v_LOy  = sqrt(2 g h)
    Dt_FL  = (sqrt(2 g h) + sqrt(2 g h - 2 g y_LA)) / g          (eq. 9)
    v_LOx  = x_LA / Dt_FL
    x(t)   = v_LOx t,   y(t) = v_LOy t - g t^2 / 2               (eq. 9)

The take-off must change the CoM velocity from v_ST to v_LO (eq. 12, 13, m = m0):

    I_x = int lambda_x dt = m (v_LOx - v_STx)                     (eq. 12)
    I_y = int lambda_y dt = m g T_TO + m (v_LOy - v_STy)          (eq. 13)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FlightPlan:
    """Eq. 9 for one target: ``v_LO = (v_LOx, v_LOy)`` [m/s], ``Dt_FL`` [s], ``h``, ``x_LA``, ``y_LA`` [m]."""

    v_LOx: float
    v_LOy: float
    Dt_FL: float
    h: float
    x_LA: float
    y_LA: float

    @property
    def v_LO(self) -> np.ndarray:
        return np.array([self.v_LOx, self.v_LOy])


def _finite(name: str, val: float) -> float:
    v = float(val)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite (got {val!r})")
    return v


def flight_duration(h: float, y_LA: float, g: float = 9.81) -> float:
    """Dt_FL of eq. 9 [s]; needs h > 0, y_LA < h, g > 0."""
    h, y_LA, g = _finite("h", h), _finite("y_LA", y_LA), _finite("g", g)
    if g <= 0.0:
        raise ValueError(f"g must be > 0 m/s^2 (got {g!r})")
    if h <= 0.0:
        raise ValueError(f"h must be > 0 m (got {h!r})")
    if not y_LA < h:
        raise ValueError(f"y_LA must be < h = {h!r} m (got {y_LA!r})")
    return (math.sqrt(2.0 * g * h) + math.sqrt(2.0 * g * h - 2.0 * g * y_LA)) / g


def flight_plan(h: float, x_LA: float, y_LA: float, g: float = 9.81) -> FlightPlan:
    """Lift-off velocity and flight time for apex height h and landing (x_LA, y_LA) (eq. 9)."""
    x_LA = _finite("x_LA", x_LA)
    if x_LA <= 0.0:
        raise ValueError(f"x_LA must be > 0 m (got {x_LA!r})")
    dt = flight_duration(h, y_LA, g)
    return FlightPlan(v_LOx=x_LA / dt, v_LOy=math.sqrt(2.0 * g * h), Dt_FL=dt, h=float(h), x_LA=x_LA, y_LA=float(y_LA))


def impulses(m: float, v_ST, v_LO, T_TO: float, g: float = 9.81) -> np.ndarray:
    """Ground impulses (I_x, I_y) [N s] of eq. 12-13 for mass m over a take-off of T_TO."""
    m, T_TO = _finite("m", m), _finite("T_TO", T_TO)
    if m <= 0.0:
        raise ValueError(f"m must be > 0 kg (got {m!r})")
    if T_TO <= 0.0:
        raise ValueError(f"T_TO must be > 0 s (got {T_TO!r})")
    v_ST = np.asarray(v_ST, dtype=float)
    v_LO = np.asarray(v_LO, dtype=float)
    if v_ST.shape != (2,) or v_LO.shape != (2,) or not (np.all(np.isfinite(v_ST)) and np.all(np.isfinite(v_LO))):
        raise ValueError("v_ST and v_LO must be finite 2-vectors")
    return np.array([m * (v_LO[0] - v_ST[0]), m * g * T_TO + m * (v_LO[1] - v_ST[1])])


def ballistic(t, r0, v0, g: float = 9.81):
    """Ballistic CoM from (r0, v0) at t = 0: returns position (n, 2), velocity (n, 2), acceleration (n, 2)."""
    t = np.asarray(t, dtype=float).reshape(-1)
    r0 = np.asarray(r0, dtype=float)
    v0 = np.asarray(v0, dtype=float)
    pos = np.empty((t.size, 2))
    vel = np.empty((t.size, 2))
    pos[:, 0] = r0[0] + v0[0] * t
    pos[:, 1] = r0[1] + v0[1] * t - 0.5 * g * t * t
    vel[:, 0] = v0[0]
    vel[:, 1] = v0[1] - g * t
    acc = np.zeros((t.size, 2))
    acc[:, 1] = -g
    return pos, vel, acc
