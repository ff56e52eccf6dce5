"""The flight of the locked robot in closed form (a rigid body in free flight needs no RK4).

After the plastic lift-off impact every joint 3..11 is locked and no toe touches the
ground, so the robot is one rigid body under gravity.  Its whole-robot centre of mass G
moves on the parabola ``G(tau) = G0 + v_G0 tau - g tau^2 / 2 e_y`` and every body turns at
the constant rate ``omega = qd[2]`` (angular momentum about G and the inertia about G are
both constant, and all absolute body angles are ``phi_B`` plus a locked constant).  A point
fixed on the robot at ``p0`` is at

    p(tau) = G(tau) + R(omega tau) (p0 - G0)                                     (rigid motion)

which gives the hip H_B (``q[0:2]``), its velocity ``v_G + omega e_z x (H_B - G)`` and
acceleration ``-g e_y - omega^2 (H_B - G)``, and the toe heights in closed form.

:func:`free_flight` samples this motion on the grid ``robot.simulate`` would use (step
``h = cap / ceil(cap / dt)``) and ends it where ``robot.simulate``'s ``"touchdown"`` event
would: the first toe that has been higher than ``TOUCHDOWN_CLEARANCE`` at a grid point and
crosses height 0 downwards; the crossing is located by a safeguarded Newton search on the
closed-form height (to ~1e-13 s).  The lock multipliers (the torques the locks carry) are
rows 3..11 of ``M qdd + C + G`` (``robot.inverse_dynamics``), so the record has the fields
of a :class:`flexspine.Trajectory`.  Against the RK4 flight of ``robot.simulate`` (dt =
5e-4 s) the states agree to ~1e-10 (RK4's own error; docs/sweep.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from ..numerics.roots import newton_in_bracket

__all__ = ["FreeFlight", "free_flight", "touchdown_rows", "TOUCHDOWN_CLEARANCE"]

#: Height [m] a toe must have exceeded at a grid point before its touchdown counts
#: (the value of the Rust integrator, ``rust/core/integrator.rs``).
TOUCHDOWN_CLEARANCE = 1e-6
_TOE_NAMES = ("FL", "FR", "BL", "BR")
#: Flight grid steps evaluated per pass of the touch-down search (the search stops at the
#: first block in which every robot has touched down).
_BLOCK = 512


def _root(y0: float, vy: float, g: float, w: float, d0: float, d1: float, lo: float, hi: float) -> float:
    """The touch-down root (:func:`~flexspine.numerics.roots.newton_in_bracket`) on the closed-form
    toe height ``y0 + vy s - g s^2 / 2 + sin(w s) d0 + cos(w s) d1`` (scalar arithmetic)."""
    def f(s: float) -> float:
        return y0 + vy * s - 0.5 * g * s * s + math.sin(w * s) * d0 + math.cos(w * s) * d1

    def df(x: float) -> float:
        return vy - g * x + w * (math.cos(w * x) * d0 - math.sin(w * x) * d1)

    return newton_in_bracket(f, df, lo, hi)


def touchdown_rows(G0y: np.ndarray, vGy: np.ndarray, w: np.ndarray, d: np.ndarray, tau: np.ndarray,
                   g: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The touch-down of L locked robots on one flight grid: the one implementation of the search.

    :func:`free_flight` runs it for one robot (L = 1), the sweep's batch for the robots of a
    take-off grid.  A toe touches down in the first step ``tau[j] -> tau[j+1]`` in which it
    crosses height 0 downwards after having been higher than :data:`TOUCHDOWN_CLEARANCE` at a
    grid point (``robot.simulate``'s ``"touchdown"`` rule); of several toes in that step, the
    one that crosses first by linear interpolation; the crossing is refined by
    :func:`~flexspine.numerics.roots.newton_in_bracket` on the closed-form height.  The grid is
    walked in blocks, stopping at the first block in which every robot has touched down.

    Parameters
    ----------
    G0y, vGy : ndarray, shape (L,)
        Whole-robot CoM height [m] and vertical velocity [m/s] at lift-off.
    w : ndarray, shape (L,)
        The constant pitch rate qd[2] [rad/s].
    d : ndarray, shape (L, 4, 2)
        The toes' offsets from the CoM at lift-off [m] (FL, FR, BL, BR).
    tau : ndarray, shape (N,)
        The flight grid, time since lift-off [s].
    g : float
        Gravity [m/s^2].

    Returns
    -------
    (ndarray, ndarray, ndarray)
        Per robot: the step j (-1 when none touches down), the toe (0..3, -1 when none) and
        the touch-down time since lift-off (``tau[-1]`` when none) [s].

    Examples
    --------
    A point 0.5 m below a CoM that falls from 1 m at rest lands at sqrt(2 * 0.5 / g):

    >>> d = np.zeros((1, 4, 2)); d[0, :, 1] = -0.5
    >>> j, toe, t = touchdown_rows(np.array([1.0]), np.array([0.0]), np.array([0.0]), d,
    ...                            np.linspace(0.0, 1.0, 101), 9.81)
    >>> int(toe[0]), bool(abs(t[0] - math.sqrt(1.0 / 9.81)) < 1e-12)
    (0, True)
    """
    L = len(w)
    N = len(tau)
    j_out = np.full(L, -1)
    toe_out = np.full(L, -1)
    tau_e = np.full(L, float(tau[-1]))
    fall = 0.5 * g * tau * tau
    active = np.arange(L)
    armed = np.zeros((L, 4), dtype=bool)
    last = np.zeros((L, 4))
    start = 0
    while start < N and active.size:
        stop = min(N, start + _BLOCK)
        tb = tau[start:stop]
        a = active
        base = G0y[a, None] + vGy[a, None] * tb[None, :] - fall[None, start:stop]
        wt = w[a, None] * tb[None, :]
        s, c = np.sin(wt)[:, :, None], np.cos(wt)[:, :, None]
        y = base[:, :, None] + s * d[a, None, :, 0] + c * d[a, None, :, 1]          # (A, S, 4)
        if start > 0:
            y = np.concatenate([last[a, None, :], y], axis=1)
            arm = np.maximum.accumulate(y > TOUCHDOWN_CLEARANCE, axis=1) | armed[a, None, :]
            first = start - 1
        else:
            arm = np.maximum.accumulate(y > TOUCHDOWN_CLEARANCE, axis=1)
            first = 0
        fire = arm[:, :-1] & (y[:, :-1] > 0.0) & (y[:, 1:] <= 0.0)                  # (A, S-1, 4)
        any_step = fire.any(axis=2)
        hit = any_step.any(axis=1)
        for k in np.nonzero(hit)[0]:
            jl = int(np.argmax(any_step[k]))
            cand = np.nonzero(fire[k, jl])[0]
            frac = y[k, jl, cand] / (y[k, jl, cand] - y[k, jl + 1, cand])
            i = int(cand[int(np.argmin(frac))])
            b = int(a[k])
            j = first + jl
            j_out[b], toe_out[b] = j, i
            tau_e[b] = _root(float(G0y[b]), float(vGy[b]), g, float(w[b]), float(d[b, i, 0]), float(d[b, i, 1]),
                             float(tau[j]), float(tau[j + 1]))
        armed[a] = arm[:, -1]
        last[a] = y[:, -1]
        active = a[~hit]
        start = stop
    return j_out, toe_out, tau_e



@dataclass(frozen=True)
class FreeFlight:
    """A closed-form flight with the fields of :class:`flexspine.Trajectory`.

    ``t`` (n,) [s]; ``q``, ``qd``, ``qdd`` (n, 12); ``u`` (n, 8) zeros; ``multipliers``
    (n, 9) the lock torques of joints 3..11 [N m]; ``toe_forces`` (n, 4, 2) zeros;
    ``event`` "touchdown" or "t_end"; ``event_toe`` the toe name or None;
    ``event_time`` [s]; ``h`` the grid step [s].  ``kinematics``: the record's kinematic
    quantities in closed form (``fullmodel._record`` uses them instead of evaluating the
    kinematics on every sample): "trunk_com", "trunk_com_velocity" (n, 2),
    "toe_positions", "toe_velocities" (n, 4, 2), "energy_terms" (dict of (n,) arrays).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    u: np.ndarray
    multipliers: np.ndarray
    toe_forces: np.ndarray
    event: str
    event_toe: Optional[str]
    event_time: float
    h: float
    kinematics: Optional[dict] = None

    def __len__(self) -> int:
        return int(self.t.shape[0])


def free_flight(robot, q0, qd0, t0: float, *, dt: float, cap: float, touchdown: bool = True) -> FreeFlight:
    """The locked robot's flight from ``(q0, qd0)`` at ``t0`` in closed form.

    Parameters
    ----------
    robot : flexspine.Robot
        The robot (its masses, inertias and g).
    q0, qd0 : array (12,)
        State right after the lift-off impact; ``qd0[3:]`` must be 0 (joints locked).
    t0 : float
        Lift-off time [s].
    dt : float
        Largest grid step [s]; the step is ``cap / ceil(cap / dt - 1e-9)`` as in
        :meth:`flexspine.Robot.simulate`.
    cap : float
        Longest flight [s] (> 0).
    touchdown : bool
        End at the first toe touchdown (the ``"touchdown"`` event of ``simulate``).

    Returns
    -------
    FreeFlight

    Raises
    ------
    ValueError
        If ``qd0`` moves a locked joint, or ``dt`` / ``cap`` are not finite and > 0.

    Examples
    --------
    >>> import numpy as np
    >>> from flexspine import Robot
    >>> from flexspine.paper.freeflight import free_flight
    >>> robot = Robot.bqr3()
    >>> q = np.array([0, 0.5, 0, 0, 3.49, 2.44, 3.49, 2.44, 4.0, -1.0, 4.0, -1.0])
    >>> qd = np.zeros(12); qd[:3] = (1.0, 1.0, 0.5)
    >>> fl = free_flight(robot, q, qd, 0.0, dt=1e-3, cap=1.0)
    >>> fl.event, round(fl.event_time, 3) > 0
    ('touchdown', True)
    """
    q0 = np.asarray(q0, dtype=float).reshape(12)
    qd0 = np.asarray(qd0, dtype=float).reshape(12)
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be a finite step > 0 s, got {dt!r}")
    if not (math.isfinite(cap) and cap > 0.0):
        raise ValueError(f"cap must be a finite time > 0 s, got {cap!r}")
    if np.max(np.abs(qd0[3:])) > 1e-9 * max(1.0, float(np.max(np.abs(qd0)))):
        raise ValueError("qd0[3:] must be 0: free_flight needs every joint locked (apply robot.impact first)")
    g = float(robot.g)
    n_steps = max(1, int(math.ceil(cap / dt - 1e-9)))
    h = cap / n_steps
    w = float(qd0[2])
    G0 = np.asarray(robot.com(q0), dtype=float)
    vG = np.asarray(robot.com_velocity(q0, qd0), dtype=float)
    toes0 = np.asarray(robot.toe_positions(q0), dtype=float)            # (4, 2)
    d = toes0 - G0[None, :]                                             # body-fixed offsets from G
    r_hip = q0[0:2] - G0

    k = np.arange(n_steps + 1, dtype=float)
    tau = k * h
    tau[-1] = cap
    event, toe, n_keep, tau_e = "t_end", None, n_steps + 1, cap
    if touchdown:
        js, toes_hit, taus = touchdown_rows(np.array([G0[1]]), np.array([vG[1]]), np.array([w]), d[None], tau, g)
        if js[0] >= 0:
            j, i, tau_e = int(js[0]), int(toes_hit[0]), float(taus[0])
            event, toe, n_keep = "touchdown", _TOE_NAMES[i], j + 2
    tau = tau[:n_keep].copy()
    tau[-1] = tau_e
    n = tau.size
    s, c = np.sin(w * tau), np.cos(w * tau)
    G = np.column_stack([G0[0] + vG[0] * tau, G0[1] + vG[1] * tau - 0.5 * g * tau * tau])
    rel = np.column_stack([c * r_hip[0] - s * r_hip[1], s * r_hip[0] + c * r_hip[1]])
    q = np.tile(q0, (n, 1))
    q[:, 0:2] = G + rel
    q[:, 2] = q0[2] + w * tau
    qd = np.zeros((n, 12))
    qd[:, 0] = vG[0] - w * rel[:, 1]
    qd[:, 1] = vG[1] - g * tau + w * rel[:, 0]
    qd[:, 2] = w
    qdd = np.zeros((n, 12))
    qdd[:, 0:2] = -w * w * rel
    qdd[:, 1] -= g
    gen = np.asarray(robot.inverse_dynamics(q, qd, qdd), dtype=float).reshape(n, 12)
    # body-fixed points p move as p(tau) = G(tau) + R(w tau)(p0 - G0), with velocity v_G + w e_z x (p - G)
    vGt = np.column_stack([np.full(n, vG[0]), vG[1] - g * tau])

    def carried(p0: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:        # (k, 2) -> (n, k, 2) twice
        r = p0 - G0[None, :]
        rel_p = np.stack([c[:, None] * r[None, :, 0] - s[:, None] * r[None, :, 1],
                          s[:, None] * r[None, :, 0] + c[:, None] * r[None, :, 1]], axis=-1)
        pos = G[:, None, :] + rel_p
        vel = vGt[:, None, :] + w * np.stack([-rel_p[..., 1], rel_p[..., 0]], axis=-1)
        return pos, vel

    tc, tcv = carried(np.asarray(robot.trunk_com(q0), dtype=float)[None, :])
    toes, toe_v = carried(toes0)
    # energy: translational = 1/2 M |v_G|^2 + const (the spin part), rotational, spring constant,
    # gravity = M g G_y
    e0 = robot.energy_terms(q0, qd0)
    mass = float(robot.total_mass)
    speed2 = vGt[:, 0] ** 2 + vGt[:, 1] ** 2
    terms = {"translational": float(e0["translational"]) + 0.5 * mass * (speed2 - float(vG @ vG)),
             "rotational": np.full(n, float(e0["rotational"])),
             "gravity": float(e0["gravity"]) + mass * g * (G[:, 1] - G0[1]),
             "spring": np.full(n, float(e0["spring"]))}
    kin = {"trunk_com": tc[:, 0, :], "trunk_com_velocity": tcv[:, 0, :], "toe_positions": toes,
           "toe_velocities": toe_v, "energy_terms": terms}
    return FreeFlight(t=t0 + tau, q=q, qd=qd, qdd=qdd, u=np.zeros((n, 8)), multipliers=gen[:, 3:].copy(),
                      toe_forces=np.zeros((n, 4, 2)), event=event, event_toe=toe, event_time=float(t0 + tau_e), h=h,
                      kinematics=kin)
