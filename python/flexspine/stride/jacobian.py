"""The exact Jacobian ``dP/dz`` of the stride map by the chain rule of the core's run
sensitivities (docs/stride.md, "Exact Jacobian").

The stride map is a chain of RK4 runs of the core (each from knot to knot of the swing
paths) and two plastic impacts. Every run is differentiated by the core
(:meth:`flexspine.Robot.simulate_sensitivities`: start state, joint-row targets, ground
points, the toe-force law's numbers and the end time, through the touch-down event) and
every impact by :meth:`flexspine.Robot.impact_derivatives`. This module only chains those
Jacobians, with the derivatives of the map's own parametrisations:

- the section state to the full state (the back toe at rest at (0, 0): ``J_B dq = 0``,
  ``J_B dqd = -d(J_B qd)/dq dq`` with the core's toe Jacobians and toe-velocity
  derivative);
- the swing paths' knot data (cubic Hermite polynomials written by the map from the
  state at a piece's start) and their knot times, which move with the touch-down times;
- the start time of a run that starts at a moving knot, by the shift identity of the
  discrete run ``F(a + e, b + e, u) = F(a, b, u(. + e))``: ``dF/da = dF/du u' - dF/db``
  (``u'`` the time derivative of the run's inputs: the paths' tables and the force
  law's series, both exactly representable in the core's directions).

The columns of ``dP/dp`` are chained the same way for the impulses (the planned force's
series is linear in them), the touch-down angles, the swing times and the folds (the swing
pieces' data and knot times), and for the stance durations and the frequency: a stance's
duration T moves the toe-force law's frequency omega (a direction of the core's law; a
half-wave stance has ``omega = pi / T``), the planned force's coefficients (the fit's
conditions differentiated, or ``-coefficients / T`` at the half-wave's fixed ``beta = 1/2``),
the stance's end time (the run's ``t_end`` direction) and every later event time (the next
phase starts at the moving lift-off); the frequency of a stance that is not half-wave moves
omega by ``2 pi`` per hertz and the fit's coefficients.
"""

from __future__ import annotations

from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from .. import _core
from ..constraints import ToeContact
from ..numerics.fourier import LAMBDA_X_POINTS
from ..numerics.periodic import InfeasibleStep
from ..takeoff.forces import planned_force
from .map import (_KNOT_MERGE, _PAIR_TOES, _TOE_NAMES, FLIGHT_CAP, StrideMap, _knots, _Lift, _Piece, _Reach,
                  _retraction_rate, _spine_for)
from .state import SectionState, StrideParams

__all__ = ["stride_state_jacobian", "stride_jacobian", "exact_parameters", "REPLAY_TOL"]

#: Largest difference [rad, rad/s] between the replay's next section state and the map's (the
#: replay runs the same rows, drives and knots; the core's sensitivity runs repeat the plain
#: runs to round-off).
REPLAY_TOL = 1e-9


# --------------------------------------------------------------------------- Hermite algebra
def _herm(t0: float, t1: float, y0: Any, y1: Any, r0: Any, r1: Any, t: float, d: int) -> Any:
    """The ``d``-th time derivative at ``t`` of the cubic Hermite on [t0, t1] with values
    ``y0, y1`` and rates ``r0, r1`` (linear in the data: arrays give the tangents)."""
    h = t1 - t0
    s = (t - t0) / h
    if d == 0:
        b = (2 * s**3 - 3 * s**2 + 1, (s**3 - 2 * s**2 + s) * h, -2 * s**3 + 3 * s**2, (s**3 - s**2) * h)
    elif d == 1:
        b = ((6 * s**2 - 6 * s) / h, 3 * s**2 - 4 * s + 1, (-6 * s**2 + 6 * s) / h, 3 * s**2 - 2 * s)
    elif d == 2:
        b = ((12 * s - 6) / h**2, (6 * s - 4) / h, (-12 * s + 6) / h**2, (6 * s - 2) / h)
    else:
        b = (12 / h**3, 6 / h**2, -12 / h**3, 6 / h**2)
    return b[0] * y0 + b[1] * r0 + b[2] * y1 + b[3] * r1


class _PathT:
    """A path of the map (``_Path``) with the tangents of its knot times ``dt`` (K, nz) and
    of its knot angles and rates ``dy``, ``dyd`` (J, K, nz)."""

    def __init__(self, path: Any, dt: np.ndarray, dy: np.ndarray, dyd: np.ndarray):
        self.path, self.dt, self.dy, self.dyd = path, dt, dy, dyd

    @property
    def dofs(self) -> Tuple[int, ...]:
        return tuple(self.path.dofs)

    def interval(self, at: float) -> int:
        n = len(self.path.t)
        return int(np.searchsorted(self.path.t, at + _KNOT_MERGE, side="right")) - 1 if n else 0

    def fixed_time_change(self, j: int, i: int, dshift: Any = 0.0) -> Tuple[np.ndarray, np.ndarray, np.ndarray,
                                                                             np.ndarray]:
        """Tangents of the node data of interval i at fixed knot times of a clock whose
        origin (in stride time) moves by ``dshift``."""
        P = self.path
        t, y, yd = P.t, P.y[j], P.yd[j]
        acc0 = _herm(t[i], t[i + 1], y[i], y[i + 1], yd[i], yd[i + 1], t[i], 2)
        acc1 = _herm(t[i], t[i + 1], y[i], y[i + 1], yd[i], yd[i + 1], t[i + 1], 2)
        d0, d1 = self.dt[i] - dshift, self.dt[i + 1] - dshift
        D0 = self.dy[j, i] - yd[i] * d0
        R0 = self.dyd[j, i] - acc0 * d0
        D1 = self.dy[j, i + 1] - yd[i + 1] * d1
        R1 = self.dyd[j, i + 1] - acc1 * d1
        return D0, R0, D1, R1

    def row_tangents(self, shift: float, dshift: np.ndarray, at: float) -> Tuple[List[np.ndarray], List[np.ndarray]]:
        """For each row of ``path.rows(shift, at)``: the tangent of its core targets (T, nz)
        and the targets' change per unit time shift of the run's inputs (T,)."""
        P = self.path
        n = len(P.t)
        i = self.interval(at)
        tang, shiftv = [], []
        nz = dshift.shape[0]
        if i >= n - 1:
            dtl = self.dt[-1] - dshift
            for j in range(len(P.dofs)):
                ydl = P.yd[j][-1]
                dy, dyd = self.dy[j, -1], self.dyd[j, -1]
                if ydl == 0.0:
                    tang.append(dy[None, :].copy())
                    shiftv.append(np.zeros(1))
                else:
                    tang.append(np.stack([dy - dyd - ydl * dtl, dy - ydl * dtl, dyd, dyd]))
                    shiftv.append(np.array([ydl, ydl, 0.0, 0.0]))
            return tang, shiftv
        i = max(i, 0)
        t = P.t
        h = float(t[i + 1] - t[i])
        dh = self.dt[i + 1] - self.dt[i]
        dtb = self.dt[i + 1] - dshift
        for j in range(len(P.dofs)):
            y, yd = P.y[j], P.yd[j]
            y0, y1, r0, r1 = y[i], y[i + 1], yd[i], yd[i + 1]
            D0, R0, D1, R1 = self.fixed_time_change(j, i, dshift)
            acc0 = _herm(0.0, h, y0, y1, r0, r1, 0.0, 2)
            acc1 = _herm(0.0, h, y0, y1, r0, r1, h, 2)
            # the post knot as the map writes it, its accel at tb and its constant jerk
            Pv = y1 + r1 + acc1 / 6.0
            Pd = r1
            jerk = 6.0 * (2.0 * (y1 - Pv) + r1 + Pd)
            dy0, dy1, dr0, dr1 = self.dy[j, i], self.dy[j, i + 1], self.dyd[j, i], self.dyd[j, i + 1]
            dacc = (6.0 * (dy0 - dy1) / h**2 - 12.0 * (y0 - y1) * dh / h**3 + (2.0 * dr0 + 4.0 * dr1) / h
                    - (2.0 * r0 + 4.0 * r1) * dh / h**2)
            dacc_p = dacc - jerk * dtb
            dP = D1 + (dacc_p + 4.0 * R1) / 6.0
            zero = np.zeros(nz)
            tang.append(np.stack([zero, D0, D1, dP, zero, R0, R1, zero]))
            p_end_acc = 6.0 * y1 - 6.0 * Pv + 2.0 * r1 + 4.0 * Pd
            shiftv.append(np.array([0.0, r0, r1, Pd, 0.0, acc0, acc1, p_end_acc]))
        return tang, shiftv

    def rate_tangent(self, j: int, at: float, dat: np.ndarray) -> np.ndarray:
        """Tangent of the row's rate at stride time ``at`` (moving by ``dat``)."""
        P = self.path
        n = len(P.t)
        i = self.interval(at)
        if i >= n - 1:
            return self.dyd[j, -1].copy()
        i = max(i, 0)
        t, y, yd = P.t, P.y[j], P.yd[j]
        D0, R0, D1, R1 = self.fixed_time_change(j, i)
        acc = _herm(t[i], t[i + 1], y[i], y[i + 1], yd[i], yd[i + 1], at, 2)
        return _herm(t[i], t[i + 1], D0, D1, R0, R1, at, 1) + acc * dat


class _SpineT:
    """The spine's rows with their tangents (their data do not move with z)."""

    def __init__(self, spine: Any, nz: int):
        self.spine = spine
        self.path = None if spine.path is None else _PathT(spine.path, np.zeros((len(spine.path.t), nz)),
                                                           np.zeros((1, len(spine.path.t), nz)),
                                                           np.zeros((1, len(spine.path.t), nz)))

    def row_tangents(self, shift: float, dshift: np.ndarray, at: float) -> Tuple[List[np.ndarray], List[np.ndarray]]:
        sp = self.spine
        nz = dshift.shape[0]
        if sp.mode == "passive":
            return [], []
        if sp.mode == "rigid":
            return [np.zeros((1, nz))], [np.zeros(1)]
        if self.path is not None:
            return self.path.row_tangents(shift, dshift, at)
        om = float(sp.law.params[2])
        t = np.zeros((4, nz))
        t[3] = om * dshift
        return [t], [np.array([0.0, 0.0, 0.0, om])]

    def rate_tangent(self, at: float, dat: np.ndarray) -> np.ndarray:
        sp = self.spine
        if sp.mode == "rigid":
            return np.zeros_like(dat)
        if self.path is not None:
            return self.path.rate_tangent(0, at, dat)
        off, amp, om, ph = sp.law.params
        return -amp * om * om * np.cos(om * at + ph) * dat


def _piece_t(path: Any, q: np.ndarray, qd: np.ndarray, dX: np.ndarray, dt0: np.ndarray,
             end_rate_t: Optional[Dict[int, np.ndarray]] = None, dth: Optional[Tuple[np.ndarray, np.ndarray]] = None,
             ds: Optional[np.ndarray] = None, dfold: Optional[np.ndarray] = None) -> _PathT:
    """Tangents of a swing piece built from the state (q, qd) with tangent dX (24, nz) at a
    start time moving by dt0, with touch-down angles (hip, knee), swing time and fold moving
    by ``dth``, ``ds``, ``dfold``: the start knot takes the state's angle and rate; the
    hermite piece's mid-point is ``(a + th) / 2`` (+ the fold on a knee), its rate
    ``(th - a) / s``; the end knot the target at rest (a reach's end hip rate:
    ``end_rate_t``); a lift piece's knee the target plus the fold. The knots lie at fixed
    fractions of the swing time after the start."""
    K = len(path.t)
    nz = dX.shape[1]
    zero = np.zeros(nz)
    dth = (zero, zero) if dth is None else dth
    ds = zero if ds is None else ds
    dfold = zero if dfold is None else dfold
    s = float(path.t[-1] - path.t[0])
    J = len(path.dofs)
    dy = np.zeros((J, K, nz))
    dyd = np.zeros((J, K, nz))
    for k, j in enumerate(path.dofs):
        da, dw = dX[j], dX[12 + j]
        knee = k % 2 == 1
        sign = 1.0 if np.sin(float(q[j])) >= 0.0 else -1.0
        d_target = dth[k % 2]
        th = float(path.y[k][-1])
        dy[k, 0], dyd[k, 0] = da, dw
        if isinstance(path, _Piece):
            a = float(q[j])
            dy[k, 1] = 0.5 * (da + d_target) + (sign * dfold if knee else 0.0)
            dyd[k, 1] = (d_target - da) / s - (th - a) * ds / s**2
            dy[k, 2] = d_target
        elif isinstance(path, _Lift):
            if knee:
                dy[k, 1:] = d_target + sign * dfold
            elif K == 3:
                # the hip's interior knot lies on the one cubic from (a, w) at t0 to (th, 0) at t0 + s
                t0, t2 = float(path.t[0]), float(path.t[2])
                tm = float(path.t[1])
                dy[k, 1] = _herm(t0, t2, da, d_target, dw, zero, tm, 0)
                dyd[k, 1] = _herm(t0, t2, da, d_target, dw, zero, tm, 1)
                dy[k, 2] = d_target
            else:
                dy[k, 1] = d_target
        else:   # _Reach
            dy[k, 1] = d_target
        if end_rate_t is not None and k in end_rate_t:
            dyd[k, -1] = end_rate_t[k]
    frac = (np.asarray(path.t, dtype=float) - float(path.t[0])) / s
    dt = np.stack([dt0 + f * ds for f in frac])
    return _PathT(path, dt, dy, dyd)


# --------------------------------------------------------------------------- section
def _section_tangent(robot: Any, z: SectionState, smap: StrideMap) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q0, qd0) of the section state and d(q0, qd0)/d(fields) (24, n): the angles copied
    (left = right), the base from the back toe BL at rest at (0, 0)."""
    q0, qd0 = z.to_q(robot)
    n = len(smap.fields)
    E = np.zeros((12, n))
    for c, name in enumerate(smap.fields):
        E[SectionState.FIELDS.index(name), c] = 1.0
    ang = {2: 0, 3: 1, 4: 2, 5: 3, 6: 2, 7: 3, 8: 4, 9: 5, 10: 4, 11: 5}
    X = np.zeros((24, n))
    for k, f in ang.items():
        X[k] = E[f]
        X[12 + k] = E[6 + f]
    Jb = np.asarray(robot.toe_jacobians(q0), dtype=float)[2]
    dv = np.asarray(_core.toe_velocity_derivative(robot._model, q0, qd0), dtype=float)[2]
    # J_B[:, :2] is the identity (the base translates the toe)
    X[0:2] = -Jb[:, 2:] @ X[2:12]
    X[12:14] = -(Jb[:, 2:] @ X[14:24] + dv @ X[0:12])
    return q0, qd0, X


# --------------------------------------------------------------------------- runs
def _run(robot: Any, q: np.ndarray, qd: np.ndarray, X: np.ndarray, a: float, b: float, da: np.ndarray,
         db: np.ndarray, rows: List[Any], targ_t: np.ndarray, targ_s: np.ndarray, dt: float, *,
         drive: Any = None, law_t: Optional[Dict[str, np.ndarray]] = None,
         law_s: Optional[Dict[str, np.ndarray]] = None, points_t: Optional[np.ndarray] = None,
         omega_t: Optional[np.ndarray] = None, events: Sequence[str] = ()) -> Tuple[Any, np.ndarray, np.ndarray]:
    """One core run from local time ``a`` to ``b`` and the tangents of its end state (24, nz)
    and of its end time (nz,); ``omega_t`` (nz,) the tangent of the toe-force law's
    frequency (a stance's duration or the frequency moving)."""
    wrt = ["x0", "t_end"]
    if targ_t.shape[0]:
        wrt.append("targets")
    if points_t is not None:
        wrt.append("points")
    if drive is not None:
        wrt.append("law")
    with_omega = drive is not None and omega_t is not None and bool(np.any(omega_t)) and not events
    from .. import ConstraintError, SimulationError

    try:
        s = robot.simulate_sensitivities(q, qd, t0=a, t_end=b, dt=dt, constraints=rows, torques=drive,
                                         events=tuple(events), wrt=tuple(wrt + ["omega"] if with_omega else wrt))
    except (ConstraintError, SimulationError) as exc:   # e.g. a grazing touch-down: no derivative
        raise InfeasibleStep(f"the run [{a:.6g}, {b:.6g}] s cannot be differentiated: {exc}") from None
    dx, dte = s.dx, s.dt_event
    # dF/da by the shift identity: the response to a unit time shift of the run's inputs, less
    # dF/db; an event time also moves one for one with the shift (t_end runs end at b)
    shift_x = -dx["t_end"].copy()
    shift_t = 1.0 - float(dte["t_end"])
    out = dx["x0"] @ X + np.outer(dx["t_end"], db)
    tout = np.asarray(dte["x0"]) @ X + float(dte["t_end"]) * db
    if targ_t.shape[0]:
        out = out + dx["targets"] @ targ_t
        tout = tout + np.asarray(dte["targets"]) @ targ_t
        shift_x = shift_x + dx["targets"] @ targ_s
        if s.event != "t_end":
            shift_t += float(np.asarray(dte["targets"]) @ targ_s)
    if points_t is not None:
        P = dx["points"].reshape(24, -1)
        out = out + P @ points_t
        tout = tout + np.asarray(dte["points"]).reshape(-1) @ points_t
    if drive is not None and law_t is not None and law_s is not None:
        for key in ("law_sin", "law_cos", "law_r0", "law_v0"):
            D = dx[key].reshape(24, -1)
            De = np.asarray(dte[key]).reshape(-1)
            out = out + D @ law_t[key]
            tout = tout + De @ law_t[key]
            shift_x = shift_x + D @ law_s[key]
            if s.event != "t_end":
                shift_t += float(De @ law_s[key])
    if with_omega:
        assert omega_t is not None
        out = out + np.outer(np.asarray(dx["omega"], dtype=float).reshape(24), omega_t)
    out = out + np.outer(shift_x, da)
    if s.event != "t_end":
        tout = tout + shift_t * da
    else:
        tout = np.asarray(db, dtype=float).copy()
    return s, out, tout


def _rows_and_tangents(parts: Sequence[Any], shift: float, dshift: np.ndarray, at: float,
                       nz: int) -> Tuple[List[Any], np.ndarray, np.ndarray]:
    rows: List[Any] = []
    tt: List[np.ndarray] = []
    ts: List[np.ndarray] = []
    for pt in parts:
        if isinstance(pt, _PathT):
            rows += pt.path.rows(shift, at)
        else:
            rows += pt.spine.rows(shift, at)
        a, b = pt.row_tangents(shift, dshift, at)
        tt += a
        ts += b
    if tt:
        return rows, np.vstack(tt), np.concatenate(ts)
    return rows, np.zeros((0, nz)), np.zeros(0)


def _phase(robot: Any, t_start: float, dt_start: np.ndarray, q: np.ndarray, qd: np.ndarray, X: np.ndarray,
           parts: Sequence[Any], end: float, dt: float, *, stance: Optional[Tuple[str, Any, Any]] = None,
           dend: Optional[np.ndarray] = None) -> Tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]:
    """A stance (``stance = (pair, force, (dsin, dcos, domega))``: fixed duration ``end``,
    moving by ``dend``) or a flight (until a touch-down) in runs from knot to knot, as the map
    runs it: the end state, its tangent, the phase's local end time and its tangent."""
    nz = X.shape[1]
    pieces = [pt.path for pt in parts if isinstance(pt, _PathT)] + [pt.spine for pt in parts
                                                                   if isinstance(pt, _SpineT)]
    bounds = [0.0] + _knots(pieces, t_start, end) + [float(end)]
    # the local knot times move against the phase start; the knots' own tangents
    dknot: Dict[float, np.ndarray] = {}
    for pt in parts:
        if isinstance(pt, _PathT):
            for k in range(1, len(pt.path.t)):
                dknot[float(pt.path.t[k]) - t_start] = pt.dt[k] - dt_start
    zero = np.zeros(nz)

    def dbound(v: float) -> np.ndarray:
        if v == float(end) and dend is not None:
            return dend
        if v == 0.0 or v == float(end):
            return zero
        best = min(dknot, key=lambda k: abs(k - v))
        return dknot[best]

    drive = law_t = law_s = None
    points_t = omega_t = None
    contacts: List[Any] = []
    if stance is not None:
        from ..stance import stance_drive

        pair, force, dforce = stance
        toes = _PAIR_TOES[pair]
        Pt = np.asarray(robot.toe_positions(q))
        contacts = [ToeContact(_TOE_NAMES[i], point=(float(Pt[i, 0]), 0.0)) for i in toes]
        Jt = np.asarray(robot.toe_jacobians(q), dtype=float)
        points_t = np.zeros((4, nz))
        for c, i in enumerate(toes):
            points_t[2 * c] = Jt[i, 0] @ X[:12]
        omega, sin, cos = force.spec()
        H = max(len(sin), len(cos))
        S = np.zeros((H, 2))
        C = np.zeros((H, 2))
        S[:len(sin)] = np.asarray(sin, dtype=float).reshape(-1, 2)
        C[:len(cos)] = np.asarray(cos, dtype=float).reshape(-1, 2)
        m, g = float(robot.total_mass), float(robot.g)
        r0 = np.asarray(robot.com(q), dtype=float)
        v0 = np.asarray(robot.com_velocity(q, qd), dtype=float)
        drive = stance_drive((omega, S, C), r0, v0, m, g, stance=tuple(_TOE_NAMES[i] for i in toes))
        jg, dvg = (np.asarray(a, dtype=float) for a in _core.com_derivatives(robot._model, q, qd))
        w = (np.arange(H) + 1.0)[:, None] * omega
        omega_t = dforce[2]
        law_t = {"law_sin": dforce[0][:H].reshape(2 * H, nz), "law_cos": dforce[1][:H].reshape(2 * H, nz),
                 "law_r0": jg @ X[:12], "law_v0": jg @ X[12:] + dvg @ X[:12]}
        law_s = {"law_sin": (-w * C).reshape(-1), "law_cos": (w * S).reshape(-1), "law_r0": v0.copy(),
                 "law_v0": C.sum(axis=0) / m - np.array([0.0, g])}
    t_end = float(end)
    dte = zero
    s = None
    for a, b in zip(bounds[:-1], bounds[1:]):
        rows, tt, ts = _rows_and_tangents(parts, t_start, dt_start, t_start + a, nz)
        s, X, dte = _run(robot, q, qd, X, a, b, dbound(a), dbound(b), contacts + rows, tt, ts, dt, drive=drive,
                         law_t=law_t, law_s=law_s, points_t=points_t, omega_t=omega_t,
                         events=() if stance is not None else ("touchdown",))
        q, qd = np.ascontiguousarray(s.q), np.ascontiguousarray(s.qd)
        t_end = float(s.event_time)
        if s.event == "touchdown":
            break
        if stance is None and float(np.asarray(robot.toe_positions(q))[:, 1].min()) <= 1e-6:
            break
    if stance is None and (s is None or s.event != "touchdown"):
        raise InfeasibleStep("the flight's replay found no touch-down")
    return q, qd, X, t_end, dte


def _impact(robot: Any, pair: str, t: float, dt_: np.ndarray, q: np.ndarray, qd: np.ndarray, X: np.ndarray,
            parts: Sequence[Any], locked: bool = False) -> Tuple[np.ndarray, np.ndarray]:
    """The plastic touch-down impact of the map and the tangent of (q, qd+): the core's
    ``d qd+/d(q, qd-)`` at fixed rows, and the rows' rate targets moving (the servos' path
    rates at the moving touch-down time) through ``d qd+/d b' = (I - d qd+/d qd-) A^+``.
    With ``locked`` a passive spine's lock ``qd_3+ = 0`` is one of the rows (the map's
    ``impact_spine="locked"``): its target is 0 whatever z, and its angle, the spine's own
    at the impact, enters no velocity row."""
    toes = _PAIR_TOES[pair]
    P = np.asarray(robot.toe_positions(q))
    rows: List[Any] = [ToeContact(_TOE_NAMES[i], point=(float(P[i, 0]), 0.0)) for i in toes]
    nz = X.shape[1]
    dbp: List[np.ndarray] = [np.zeros(nz)] * (2 * len(toes))
    A_rows = [np.asarray(robot.toe_jacobians(q), dtype=float)[i] for i in toes]
    for pt in parts:
        if isinstance(pt, _PathT):
            rows += pt.path.rows(t)
            for k, j in enumerate(pt.dofs):
                dbp.append(pt.rate_tangent(k, t, dt_))
                e = np.zeros((1, 12))
                e[0, j] = 1.0
                A_rows.append(e)
        else:
            r = pt.spine.impact_rows(t, q, locked)
            rows += r
            if r:
                dbp.append(np.zeros(nz) if pt.spine.mode == "passive" else pt.rate_tangent(t, dt_))
                e = np.zeros((1, 12))
                e[0, 3] = 1.0
                A_rows.append(e)
    qd_plus = np.asarray(robot.impact(q, qd, rows, t=0.0), dtype=float)
    dq, dqd, _, _ = robot.impact_derivatives(q, qd, rows, t=0.0)
    dq, dqd = np.asarray(dq, dtype=float), np.asarray(dqd, dtype=float)
    A = np.vstack(A_rows)
    K = (np.eye(12) - dqd) @ np.linalg.pinv(A)
    Y = np.zeros_like(X)
    Y[:12] = X[:12]
    Y[12:] = dq @ X[:12] + dqd @ X[12:] + K @ np.vstack(dbp)
    return qd_plus, Y


def _fit_rows(component: str, w: float, T: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The planned force's fit ``A x = (0, ..., 0, I)`` (eq. 14 ``"y"``: x = (a1, a2,
    lambda_y*); eq. 15 ``"x"``: x = (b1..b4, lambda_x*), b5 = 0; the conditions of
    :func:`flexspine.numerics.fourier.fit_lambda_y` and ``fit_lambda_x``) and its
    derivatives ``dA/dw``, ``dA/dT``: a point row ``sin(n w c T)`` gives ``n c T cos(n w c T)``
    and ``n w c cos(n w c T)``, the impulse row ``(1 - cos(n w T)) / (n w)`` gives
    ``T sin(n w T) / w - (1 - cos(n w T)) / (n w^2)`` and ``sin(n w T)``."""
    points: Tuple[Tuple[float, float], ...] = ((0.4, 1.0), (1.0, 0.0)) if component == "y" else \
        tuple(LAMBDA_X_POINTS[1:])
    H = 2 if component == "y" else 4
    n = np.arange(1, H + 1, dtype=float)
    A = np.zeros((H + 1, H + 1))
    Aw = np.zeros_like(A)
    AT = np.zeros_like(A)
    for r, (c, v) in enumerate(points):
        A[r, :H] = np.sin(n * w * c * T)
        A[r, H] = -v
        Aw[r, :H] = n * c * T * np.cos(n * w * c * T)
        AT[r, :H] = n * w * c * np.cos(n * w * c * T)
    A[H, :H] = (1.0 - np.cos(n * w * T)) / (n * w)
    Aw[H, :H] = T * np.sin(n * w * T) / w - (1.0 - np.cos(n * w * T)) / (n * w * w)
    AT[H, :H] = np.sin(n * w * T)
    return A, Aw, AT


def _fit_derivatives(component: str, w: float, T: float, impulse: float) -> Tuple[np.ndarray, np.ndarray]:
    """``d(coefficients)/dw`` and ``d(coefficients)/dT`` of a fit (the sine coefficients of
    eq. 14 or 15 for ``impulse``): ``dx = -A^-1 (dA x)`` of its linear conditions."""
    A, Aw, AT = _fit_rows(component, w, T)
    H = A.shape[0] - 1
    end = H - 1                             # the last point's row: lambda(T) = 0
    if float(np.max(np.abs(A[end, :H]))) <= 64.0 * H * np.finfo(float).eps * max(1.0, abs(w * T)):
        raise InfeasibleStep(f"the planned force's fit at beta = f T = {w * T / (2 * np.pi):.12g} (a half-integer) "
                             f"takes lambda'(T) = 0 for lambda(T) = 0: its derivative in f is not that of the "
                             f"fit's conditions (a half-wave stance is half_wave=True)")
    r = np.max(np.abs(A), axis=1)           # the rows equilibrated, as the fit solves them
    A, Aw, AT = A / r[:, None], Aw / r[:, None], AT / r[:, None]
    rhs = np.zeros(A.shape[0])
    rhs[-1] = impulse / r[-1]
    x = np.linalg.solve(A, rhs)
    return -np.linalg.solve(A, Aw @ x)[:-1], -np.linalg.solve(A, AT @ x)[:-1]


def _force_tangent(shape: str, frequency: float, duration: float, force: Any, ex: np.ndarray,
                   ey: np.ndarray, eT: Optional[np.ndarray] = None, ef: Optional[np.ndarray] = None,
                   half_wave: bool = False) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tangents (H, 2, nz) of the planned force's sine and cosine coefficients (padded to one
    length H) and (nz,) of its frequency omega, along the impulse seeds ``ex``, ``ey``, the
    duration's ``eT`` and the frequency's ``ef``.

    The fit is linear in the impulse (each axis's series scales with its impulse; checked in
    tests/test_stride_jacobian.py), so the derivative along I_x is the plan of the impulse
    moved by a step, less the plan, over the step. The fit's conditions lie at fixed
    fractions of T and the impulse is an integral over [0, T], so the coefficients are
    ``(I / T) c(beta)`` with ``beta = f T``: for a half-wave stance (``f = 1 / (2 T)``,
    ``beta = 1/2`` whatever T) ``d coefficients / dT = -coefficients / T`` and
    ``d omega / dT = -omega / T``; otherwise ``omega = 2 pi f`` and the coefficients'
    derivatives in ``w = 2 pi f`` and T are those of the fit's linear conditions
    (:func:`_fit_derivatives`)."""
    omega, sin, cos = force.spec()
    H = max(len(sin), len(cos))
    nz = ex.shape[0]
    dS = np.zeros((H, 2, nz))
    dC = np.zeros((H, 2, nz))
    dw = np.zeros(nz)
    eT = np.zeros(nz) if eT is None else eT
    ef = np.zeros(nz) if ef is None else ef

    def pad(rows: Any) -> np.ndarray:
        out = np.zeros((H, 2))
        a = np.asarray(rows, dtype=float).reshape(-1, 2)
        out[:len(a)] = a
        return out

    S0, C0 = pad(sin), pad(cos)
    imp = np.asarray(force.impulse, dtype=float)
    for k, e in ((0, ex), (1, ey)):
        if not np.any(e):
            continue
        h = max(1.0, abs(float(imp[k])))
        moved = imp.copy()
        moved[k] += h
        _, s1, c1 = planned_force(shape, frequency, duration, moved).spec()
        dS += ((pad(s1) - S0) / h)[:, :, None] * e
        dC += ((pad(c1) - C0) / h)[:, :, None] * e
    T = float(duration)
    if half_wave:
        if np.any(eT):
            dS -= (S0 / T)[:, :, None] * eT
            dC -= (C0 / T)[:, :, None] * eT
            dw -= float(omega) / T * eT
        return dS, dC, dw
    if not (np.any(eT) or np.any(ef)):
        return dS, dC, dw
    w = 2.0 * np.pi * float(frequency)
    dw += 2.0 * np.pi * ef
    ay_w, ay_T = _fit_derivatives("y", w, T, float(imp[1]))
    if shape == "fourier":
        bx_w, bx_T = _fit_derivatives("x", w, T, float(imp[0]))
    else:
        ratio = float(imp[0] / imp[1])
        bx_w, bx_T = ratio * ay_w, ratio * ay_T
    for col, (cw, cT) in ((0, (bx_w, bx_T)), (1, (ay_w, ay_T))):
        m = len(cw)
        dS[:m, col] += np.outer(cw, 2.0 * np.pi * ef) + np.outer(cT, eT)
    return dS, dC, dw


# --------------------------------------------------------------------------- the map
def stride_state_jacobian(smap: StrideMap, z: Any, p: Any, _trace: Optional[list] = None) -> Tuple[np.ndarray, np.ndarray]:
    """``P(z, p)`` and the exact ``dP/dz`` of a :class:`StrideMap` (docs/stride.md, "Exact
    Jacobian").

    Parameters
    ----------
    smap : StrideMap
        The map (any spine mode, swing law and force shape).
    z : array_like, shape (len(smap.fields),)
        The section coordinates.
    p : array_like, shape (15,)
        The parameters in ``StrideParams.FIELDS`` order.
    _trace : list, optional
        Receives ``(phase, (q, qd), d(q, qd)/dz)`` after each phase (for checks phase by
        phase).

    Returns
    -------
    P : ndarray, shape (n,)
        The next section state's coordinates (the map's value, from the replay).
    dP_dz : ndarray, shape (n, n)
        Its Jacobian, chained from the core's run and impact derivatives.

    Raises
    ------
    TypeError, ValueError
        For a map that is not a StrideMap, or z, p of the wrong shape or out of range.
    flexspine.numerics.periodic.InfeasibleStep
        Where the map itself is infeasible (the map is evaluated first), a run has no
        derivative (a grazing touch-down), or the replay does not end within
        :data:`REPLAY_TOL` of the map.

    Examples
    --------
    The hand-made stride of :func:`flexspine.stride.map.stride_map`'s example, rigid trunk:

    >>> import flexspine
    >>> from flexspine.stride import SectionState, StrideParams
    >>> z = SectionState(0.0, 0.0, 3.4907, 2.4435, -0.0724, -1.4564, 0.0, 0.0, 0.0, 0.0, 2.7466, -11.286)
    >>> p = StrideParams(0.1714, 51.9702, 160.3628, 0.074, -15.724, 88.707, 2.2686, 4.312, 1.725,
    ...                  -0.0724, -1.4564, 0.31, 0.397, 1.027, 0.951)
    >>> m = StrideMap(flexspine.Robot.bqr3(), spine="rigid")
    >>> P, A = stride_state_jacobian(m, m.vector(z), p.to_vector())
    >>> A.shape, bool(np.array_equal(P, m(m.vector(z), p.to_vector())))
    ((10, 10), True)

    """
    value, D, _, _ = _replay(smap, z, p, (), _trace)
    return value, D


def _replay(smap: StrideMap, z: Any, p: Any, _params: Sequence[str], _trace: Optional[list]
            ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The replay of the map: ``P``, ``d P / d(fields, params)`` (n, n + len(params)) and the
    tangents of the stride time and of the stride length (the back toe's landing x; the
    section's toe is at x = 0)."""
    if not isinstance(smap, StrideMap):
        raise TypeError(f"smap must be a flexspine.stride.StrideMap, got {type(smap).__name__}")
    if smap.contact != "bilateral":
        raise ValueError(f"smap: the exact Jacobian chains the held toes' runs and the pinned impacts; a StrideMap "
                         f"with contact={smap.contact!r} is differentiated by central differences")
    zv = np.asarray(z, dtype=float)
    value = smap(zv, p)                     # the map's own checks (feasibility, footfall)
    robot, dt = smap.robot, smap.dt
    zs = smap.state(zv)
    prm = StrideParams.from_vector(p)
    q0, qd0, Xz = _section_tangent(robot, zs, smap)
    names = tuple(_params)
    X = np.hstack([Xz, np.zeros((24, len(names)))])
    nz = X.shape[1]
    zero = np.zeros(nz)

    def seed(name: str) -> np.ndarray:
        e = np.zeros(nz)
        if name in names:
            e[Xz.shape[1] + names.index(name)] = 1.0
        return e
    spine = _SpineT(_spine_for(smap.spine, zs), nz)
    locked = smap.impact_spine == "locked"
    retract = smap.swing == "retract"
    front_td = (prm.a_hF_td, prm.a_kF_td)
    back_td = (prm.a_hB_td, prm.a_kB_td)

    def seeds(pair: str) -> Tuple[Tuple[np.ndarray, np.ndarray], np.ndarray, np.ndarray]:
        c = "F" if pair == "front" else "B"
        return ((seed(f"a_h{c}_td"), seed(f"a_k{c}_td")), seed(f"{pair}_swing_time"), seed(f"{pair}_swing_fold"))

    def lift_piece(pair: str, t0: float, dt0: np.ndarray, q: np.ndarray, qd: np.ndarray, Xs: np.ndarray) -> _PathT:
        td, s, fold = (front_td, prm.front_swing_time, prm.front_swing_fold) if pair == "front" else \
            (back_td, prm.back_swing_time, prm.back_swing_fold)
        path = _Piece(pair, t0, q, qd, td, s, fold) if not retract else _Lift(pair, t0, q, qd, td, s, fold, smap.lift)
        dth, ds, dfold = seeds(pair)
        return _piece_t(path, q, qd, Xs, dt0, None, dth, ds, dfold)

    def reach(pair: str, t0: float, dt0: np.ndarray, q: np.ndarray, qd: np.ndarray, Xs: np.ndarray,
              impulse_x: float) -> _PathT:
        td, s = (front_td, prm.front_swing_time) if pair == "front" else (back_td, prm.back_swing_time)
        dth, ds, _ = seeds(pair)
        dimp = seed("back_impulse_x" if pair == "front" else "front_impulse_x")
        if not retract:
            return _piece_t(_Piece(pair, t0, q, qd, td, s), q, qd, Xs, dt0, None, dth, ds)
        rate = _retraction_rate(robot, pair, q, qd, td, impulse_x, smap.retraction)
        path = _Reach(pair, t0, q, qd, td, s, rate)
        end: Dict[int, np.ndarray] = {}
        kappa = smap.retraction
        if kappa != 0.0:
            jg, dvg = (np.asarray(a, dtype=float) for a in _core.com_derivatives(robot._model, q, qd))
            v = float(np.asarray(robot.com_velocity(q, qd))[0]) + impulse_x / float(robot.total_mass)
            dv = jg[0] @ Xs[12:] + dvg[0] @ Xs[:12] + dimp / float(robot.total_mass)
            front = pair == "front"
            pitch = float(q[2] + (q[3] if front else 0.0))
            dpitch = Xs[2] + (Xs[3] if front else 0.0)
            drate = Xs[14] + (Xs[15] if front else 0.0)
            psi1 = pitch + float(td[0])
            psi2 = psi1 + float(td[1])
            ry = float(robot.l1) * np.sin(psi1) + float(robot.l2) * np.sin(psi2)
            dry = ((float(robot.l1) * np.cos(psi1) + float(robot.l2) * np.cos(psi2)) * (dpitch + dth[0])
                   + float(robot.l2) * np.cos(psi2) * dth[1])
            dw = kappa * (dv / ry - v * dry / ry**2) + drate
            end = {0: dw, 2: dw}
        return _piece_t(path, q, qd, Xs, dt0, end, dth, ds)

    half = smap.half_wave
    freq_b = 0.5 / prm.back_duration if half else prm.frequency
    freq_f = 0.5 / prm.front_duration if half else prm.frequency
    dTb, dTf, df = seed("back_duration"), seed("front_duration"), seed("frequency")
    # 1. back stance
    f1 = reach("front", 0.0, zero, q0, qd0, X, prm.back_impulse_x)
    force_b = planned_force(smap.force_shape, freq_b, prm.back_duration, [prm.back_impulse_x, prm.back_impulse_y])
    q, qd, X, _, _ = _phase(robot, 0.0, zero, q0, qd0, X, [f1, spine], prm.back_duration, dt,
                            stance=("back", force_b, _force_tangent(smap.force_shape, freq_b, prm.back_duration,
                                                                    force_b, seed("back_impulse_x"),
                                                                    seed("back_impulse_y"), dTb, df, half)),
                            dend=dTb)
    t = float(prm.back_duration)
    if _trace is not None:
        _trace.append(('stance_b', np.concatenate([q, qd]), X.copy()))
    # 2. flight A
    b1 = lift_piece("back", t, dTb, q, qd, X)
    q, qd, X, te, dte = _phase(robot, t, dTb, q, qd, X, [f1, b1, spine], FLIGHT_CAP, dt)
    t_f, dt_f = t + te, dTb + dte
    if _trace is not None:
        _trace.append(('flight_a', np.concatenate([q, qd]), X.copy()))
    # 3. front touch-down
    qd, X = _impact(robot, "front", t_f, dt_f, q, qd, X, [b1, spine], locked)
    if _trace is not None:
        _trace.append(('impact_f', np.concatenate([q, qd]), X.copy()))
    # 4. front stance
    b2 = reach("back", t_f, dt_f, q, qd, X, prm.front_impulse_x) if retract else b1
    force_f = planned_force(smap.force_shape, freq_f, prm.front_duration, [prm.front_impulse_x, prm.front_impulse_y])
    q, qd, X, _, _ = _phase(robot, t_f, dt_f, q, qd, X, [b2, spine], prm.front_duration, dt,
                            stance=("front", force_f, _force_tangent(smap.force_shape, freq_f, prm.front_duration,
                                                                     force_f, seed("front_impulse_x"),
                                                                     seed("front_impulse_y"), dTf, df, half)),
                            dend=dTf)
    t_lo, dt_lo = t_f + float(prm.front_duration), dt_f + dTf
    if _trace is not None:
        _trace.append(('stance_f', np.concatenate([q, qd]), X.copy()))
    # 5. flight B
    f2 = lift_piece("front", t_lo, dt_lo, q, qd, X)
    q, qd, X, te, dte = _phase(robot, t_lo, dt_lo, q, qd, X, [b2, f2, spine], FLIGHT_CAP, dt)
    t_b, dt_b = t_lo + te, dt_lo + dte
    if _trace is not None:
        _trace.append(('flight_b', np.concatenate([q, qd]), X.copy()))
    # 6. back touch-down
    qd, X = _impact(robot, "back", t_b, dt_b, q, qd, X, [f2, spine], locked)
    if _trace is not None:
        _trace.append(('impact_b', np.concatenate([q, qd]), X.copy()))
    sel = [2, 3, 4, 5, 8, 9, 14, 15, 16, 17, 20, 21]
    idx = [SectionState.FIELDS.index(n) for n in smap.fields]
    replayed = np.concatenate([q, qd])[sel][idx]
    gap = float(np.max(np.abs(replayed - value)))
    if not gap <= REPLAY_TOL:
        raise InfeasibleStep(f"the replay of the stride ends {gap:.3g} from the map's next section state (more than "
                             f"{REPLAY_TOL:g}): its derivative would not be the map's")
    d_length = np.asarray(robot.toe_jacobians(q), dtype=float)[2, 0] @ X[:12]
    return value, X[sel][idx], dt_b, d_length


def exact_parameters(smap: StrideMap) -> Tuple[str, ...]:
    """The ``StrideParams.FIELDS`` whose columns of ``dP/dp`` :func:`stride_jacobian` chains
    exactly for this map: every field (the stance durations, the four impulses, the frequency,
    the touch-down angles, the swing times and the folds) but the swing times of the
    ``"retract"`` law with ``lift < 1``, which are central differences. A half-wave map does
    not read the frequency: its column is exactly zero.

    Parameters
    ----------
    smap : StrideMap
        The map.

    Returns
    -------
    tuple of str

    Examples
    --------
    >>> import flexspine
    >>> m = StrideMap(flexspine.Robot.bqr3(), spine="rigid")
    >>> len(exact_parameters(m)), "back_duration" in exact_parameters(m)
    (15, True)
    >>> len(exact_parameters(StrideMap(flexspine.Robot.bqr3(), spine="rigid", swing="retract", lift=0.5)))
    13
    """
    if not isinstance(smap, StrideMap):
        raise TypeError(f"smap must be a flexspine.stride.StrideMap, got {type(smap).__name__}")
    out = list(StrideParams.FIELDS)
    if smap.swing == "retract" and smap.lift < 1.0:
        out = [n for n in out if not n.endswith("swing_time")]
    return tuple(out)


def stride_jacobian(smap: StrideMap, z: Any, p: Any, *, parameters: Optional[Sequence[str]] = None,
                    fd_step: float = 1e-6) -> Tuple[np.ndarray, np.ndarray]:
    """``(dP/dz, dP/dp)`` of a :class:`StrideMap`: ``dP/dz`` exact, the columns of ``dP/dp``
    named in ``parameters`` (default all) exact for :func:`exact_parameters`, by central
    differences of the map for the others (the swing times of the ``"retract"`` law with
    ``lift < 1``); the columns not named are zero.

    Parameters
    ----------
    smap : StrideMap
        The map.
    z, p : array_like
        Section coordinates (len(smap.fields),) and parameters (15,).
    parameters : sequence of str, optional
        The ``StrideParams.FIELDS`` whose columns are computed (default all).
    fd_step : float, default 1e-6
        Relative step of the central differences, in (0, 0.1].

    Returns
    -------
    dP_dz : ndarray, shape (n, n)
    dP_dp : ndarray, shape (n, 15)

    Raises
    ------
    ValueError
        For an unknown parameter name or a step out of range.

    Examples
    --------
    >>> import flexspine
    >>> from flexspine.stride import SectionState, StrideParams
    >>> z = SectionState(0.0, 0.0, 3.4907, 2.4435, -0.0724, -1.4564, 0.0, 0.0, 0.0, 0.0, 2.7466, -11.286)
    >>> p = StrideParams(0.1714, 51.9702, 160.3628, 0.074, -15.724, 88.707, 2.2686, 4.312, 1.725,
    ...                  -0.0724, -1.4564, 0.31, 0.397, 1.027, 0.951)
    >>> m = StrideMap(flexspine.Robot.bqr3(), spine="rigid")
    >>> A, B = stride_jacobian(m, m.vector(z), p.to_vector(), parameters=("front_impulse_y",))
    >>> B.shape, int(np.count_nonzero(np.any(B != 0.0, axis=0)))
    ((10, 15), 1)
    """
    names = StrideParams.FIELDS if parameters is None else tuple(parameters)
    for nm in names:
        if nm not in StrideParams.FIELDS:
            raise ValueError(f"parameters: unknown field {nm!r}; fields: {StrideParams.FIELDS}")
    if isinstance(fd_step, bool) or not isinstance(fd_step, (int, float)) or not 0.0 < float(fd_step) <= 0.1:
        raise ValueError(f"fd_step must be a number in (0, 0.1], got {fd_step!r}")
    if not isinstance(smap, StrideMap):
        raise TypeError(f"smap must be a flexspine.stride.StrideMap, got {type(smap).__name__}")
    A, B, _, _ = _stride_jacobian(smap, z, p, names, float(fd_step))
    return A, B


def _stride_jacobian(smap: StrideMap, z: Any, p: Any, names: Sequence[str], fd_step: float
                     ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`stride_jacobian` and the gradients (n + 15,) of the stride time and length
    (the same columns: exact, or central differences of the records of the same runs)."""
    pv = np.asarray(p, dtype=float)
    exact = tuple(nm for nm in exact_parameters(smap) if nm in names)
    _, D, dT, dL = _replay(smap, z, pv, exact, None)
    n = len(smap.fields)
    m = len(StrideParams.FIELDS)
    A = D[:, :n]
    B = np.zeros((n, m))
    gT, gL = np.zeros(n + m), np.zeros(n + m)
    gT[:n], gL[:n] = dT[:n], dL[:n]
    for c, nm in enumerate(exact):
        j = StrideParams.FIELDS.index(nm)
        B[:, j] = D[:, n + c]
        gT[n + j], gL[n + j] = dT[n + c], dL[n + c]
    zv = np.asarray(z, dtype=float)
    for nm in names:
        if nm in exact:
            continue
        j = StrideParams.FIELDS.index(nm)
        h = fd_step * max(1.0, abs(float(pv[j])))
        pp, pm = pv.copy(), pv.copy()
        pp[j] += h
        pm[j] -= h
        up = smap(zv, pp)
        rp = smap.last_record
        down = smap(zv, pm)
        rm = smap.last_record
        assert rp is not None and rm is not None
        B[:, j] = (up - down) / (2.0 * h)
        gT[n + j] = (rp.stride_time - rm.stride_time) / (2.0 * h)
        gL[n + j] = (rp.stride_length - rm.stride_length) / (2.0 * h)
    return A, B, gT, gL
