"""The rigid trunk as the limit of a very stiff passive spine, for the periodic stride
(docs/optimize.md, "The rigid limit"; docs/stride.md, "The spine in the impacts").

At a rigid orbit's parameters p the rigid orbit z_R(p) is solved at an RK4 step h, then the
passive orbit z_P(p, k_s) at the same step for each stiffness k_s of a list (a continuation
in k_s), each by Newton on ``z - P(z, p) = 0`` with the stride's exact Jacobian
(:func:`flexspine.stride.jacobian.stride_state_jacobian`). The gaps::

    cot_gap(k_s) = |CoT_P / CoT_R - 1|,    state_gap(k_s) = max_i |z_P,i - z_R,i|

(the ten section coordinates the two share) measure how far the stiff passive spine is from
the rigid trunk. With the touch-downs' spine free (``impact_spine="free"``, the map's default)
they do not tend to zero; with it locked (``"locked"``) the section state's falls like
``C / k_s^0.45`` at the 3.5 m/s orbit of BQR3, the cost of transport's hardly at all (the
spring's undamped vibration inside the phases; :func:`rigid_limit_order` fits the order).

With a spine damper of fixed damping ratio (``zeta=``, ``c_s = 2 zeta sqrt(k_s J)``,
docs/damper.md) and the locked impacts, the section state's gap is first order, ``~ 200 / k_s``
from about 1e8 N m/rad (measured within 1e-6 from 3e8, RK4 steps of a few microseconds that
``solver="chord"`` makes affordable), the net actuator work's first order too, the cost of
transport's half order (``~ 1.1 / sqrt(k_s)``: the positive part ``max(P, 0)`` of a power whose
sign a jump of the rigid trunk's lock torque flips, smeared over ``1 / omega``; docs/damper.md,
"The stride's rigid limit with the damper").
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from ..numerics.periodic import InfeasibleStep
from ..stride.jacobian import stride_state_jacobian
from ..stride.map import DT_RANGE, IMPACT_SPINE, StrideMap
from ..stride.state import SectionState, StrideParams

__all__ = ["rigid_limit_gap", "rigid_limit_order", "rigid_limit_stiffness", "LIMIT_ORBIT_TOL", "DAMPER_INERTIA",
           "SOLVERS"]

#: Largest ``|P(z) - z|_inf`` [rad, rad/s] of an orbit of :func:`rigid_limit_gap` (well below the
#: gaps it measures: 1e-6 needs the two orbits to 1e-11).
LIMIT_ORBIT_TOL = 1e-11
#: Newton steps (each with a fresh exact Jacobian) before an orbit solve gives up.
_NEWTON_STEPS = 12
#: Chord steps (the one Jacobian of ``solver="chord"``) before an orbit solve gives up.
_CHORD_STEPS = 20
#: The spine inertia [kg m^2] of a damper at fixed damping ratio: ``c_s = 2 zeta sqrt(k_s J)``
#: (docs/damper.md; the spine's inertia under the phases' constraints is 0.077-0.131 kg m^2 on BQR3).
DAMPER_INERTIA = 0.1
#: The orbit solvers of :func:`rigid_limit_gap`.
SOLVERS = ("newton", "chord")
_GAPS = ("state_gap", "cot_gap", "work_gap")


def _orbit(m: StrideMap, z: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The periodic section state of map ``m`` at ``p`` by Newton from ``z`` (InfeasibleStep if none)."""
    last = math.inf
    for _ in range(_NEWTON_STEPS):
        P, A = stride_state_jacobian(m, z, p)
        r = P - z
        res = float(np.max(np.abs(r)))
        if res <= LIMIT_ORBIT_TOL:
            return z
        if not res < 10.0 * last and res > 1e-6:
            break
        last = res
        z = z + np.linalg.solve(np.eye(len(z)) - A, r)
    r = m(z, p) - z
    res = float(np.max(np.abs(r)))
    if res <= LIMIT_ORBIT_TOL:
        return z
    raise InfeasibleStep(f"no periodic orbit at these parameters (residual {res:.3g} after {_NEWTON_STEPS} "
                         "Newton steps)")


def _chord(m: StrideMap, z: np.ndarray, p: np.ndarray, A: np.ndarray) -> Tuple[np.ndarray, Any]:
    """The periodic section state of map ``m`` at ``p`` by the chord iteration
    ``z <- z + (I - A)^-1 (P(z) - z)`` from ``z`` with the one matrix ``A`` (InfeasibleStep if
    it does not converge), and the energy-booked record of its last map evaluation."""
    lu = np.eye(len(z)) - A
    last = math.inf
    m.book = True
    n = 0
    try:
        while n < _CHORD_STEPS:
            n += 1
            r = m(z, p) - z
            res = float(np.max(np.abs(r)))
            if res <= LIMIT_ORBIT_TOL:
                return z, m.last_record
            if not math.isfinite(res) or (not res < 0.5 * last and res > 1e-6):
                break
            last = res
            z = z + np.linalg.solve(lu, r)
    finally:
        m.book = False
    raise InfeasibleStep(f"no periodic orbit at these parameters (chord residual {res:.3g} after {n} map "
                         "evaluations: the rigid orbit's Jacobian is too far from this map's)")


def _book(m: StrideMap, z: np.ndarray, p: np.ndarray) -> Any:
    m.book = True
    try:
        m(z, p)
    finally:
        m.book = False
    return m.last_record


def rigid_limit_gap(robot: Any, orbit: Any, k_s: Sequence[float], *,
                    dt: Union[None, float, Sequence[float]] = None, impact_spine: str = "locked",
                    zeta: Optional[float] = None, solver: str = "newton") -> List[Dict[str, Any]]:
    """How far the passive spine's periodic stride lies from the rigid trunk's at the same
    parameters, per stiffness (docs/optimize.md, "The rigid limit").

    The rigid orbit z_R is re-solved at the RK4 step ``dt`` from ``orbit``; then the passive
    orbit for each k_s in the given order (a continuation in k_s): the first from z_R with the
    spine straight and at rest (solved first at the orbit's own step when the spring allows
    it), each next from the last, else from z_R as the first. Every orbit meets
    ``|P(z) - z|_inf <= LIMIT_ORBIT_TOL``.

    Parameters
    ----------
    robot : flexspine.Robot
        The robot (its k_s is replaced by each of ``k_s``).
    orbit : flexspine.stride.PeriodicStride
        A rigid orbit (``spine == "rigid"``); its parameters and map options are used.
    k_s : sequence of float
        Stiffnesses [N m/rad], each positive and finite; ``h omega <= 0.25`` must hold at
        ``dt`` (the core refuses a stiffer spring: about 8e5 N m/rad at 1e-4 s, scaling as
        1 / dt^2); a k_s beyond it gets a row with its ``error``.
    dt : float or sequence of float, optional
        The RK4 step [s], in ``DT_RANGE`` (default the orbit's): one for every k_s, or one per
        k_s (the rigid orbit is then re-solved at each step, and each passive orbit is
        compared with the rigid one at its own step).
    impact_spine : {"locked", "free"}, default "locked"
        The passive spine in the touch-down impacts (``stride_map``'s ``impact_spine``):
        ``"locked"`` is the stiff spine's limit, ``"free"`` the map's default.
    zeta : float, optional
        A spine damper at this fixed damping ratio for every k_s: ``c_s = 2 zeta sqrt(k_s J)``
        with ``J = DAMPER_INERTIA`` (docs/damper.md); positive and finite. Default: the robot's
        own ``c_s`` for every k_s.
    solver : {"newton", "chord"}, default "newton"
        ``"newton"``: Newton with the stride's exact Jacobian at every step. ``"chord"``: the
        chord iteration ``z <- z + (I - A)^-1 (P(z) - z)`` with one matrix, the rigid orbit's
        exact Jacobian at the orbit's own step (the spine's rows and columns zero: the
        section's spine rate is the lock's, its bend a static deflection ``O(1 / k_s)``), each
        next passive orbit from the last extrapolated in ``1 / k_s``; only map evaluations at
        ``dt``, so steps of a few microseconds (k_s to 1e9) cost seconds where an exact
        Jacobian costs minutes. It converges when the stiff passive map's Jacobian is near the
        rigid one (a stiff spine with locked impacts, damped); an orbit it does not reach gets
        its ``error`` (so do the touch-downs' free spine, whose section rate is no lock's, and
        an undamped spine, measured).

    Returns
    -------
    list of dict
        Per k_s, in the given order: ``k_s``, ``dt``, ``c_s``, ``cot_gap`` (``|CoT_P / CoT_R -
        1|``), ``state_gap`` (the largest difference of the ten shared section coordinates
        [rad, rad/s]), ``work_gap`` (``|W_P / W_R - 1|``, W the net work of the actuators over
        the phases, ``sum(EnergyBook.actuator_work)``), ``phi_s0`` and ``dphi_s0`` (the passive
        section's spine angle [rad] and rate [rad/s]), ``cot`` and ``cot_rigid``,
        ``spine_loss`` (the locking impulses' work per stride, ``EnergyBook.impact_spine_loss``
        [J]), ``damping`` (the damper's work per stride, ``EnergyBook.damping`` [J]) and
        ``residual`` (the passive energy book's, [J]). A k_s whose orbit the continuation does
        not reach has nan there and its reason as ``error``.

    Raises
    ------
    ValueError
        A bad k_s, dt, impact_spine, zeta, solver or orbit (not rigid), or no rigid orbit at
        a ``dt``.

    Examples
    --------
    >>> import flexspine
    >>> from flexspine.stride.periodic import find_periodic_stride
    >>> robot = flexspine.Robot.bqr3()
    >>> rows = rigid_limit_gap(robot, find_periodic_stride(robot, 3.5), [1e4, 3e4])       # doctest: +SKIP
    >>> rows[1]["cot_gap"] < rows[0]["cot_gap"] / 2                                      # doctest: +SKIP
    True
    """
    ks = [float(k) for k in k_s] if not isinstance(k_s, (str, bytes)) and hasattr(k_s, "__iter__") else []
    if not ks or not all(math.isfinite(k) and k > 0.0 for k in ks):
        raise ValueError(f"k_s must be a non-empty sequence of positive finite stiffnesses [N m/rad], got {k_s!r}")
    if not isinstance(impact_spine, str) or impact_spine not in IMPACT_SPINE:
        raise ValueError(f"impact_spine must be one of {IMPACT_SPINE}, got {impact_spine!r}")
    if not isinstance(solver, str) or solver not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
    if zeta is not None and (isinstance(zeta, bool) or not isinstance(zeta, (int, float, np.floating))
                             or not (math.isfinite(float(zeta)) and float(zeta) > 0.0)):
        raise ValueError(f"zeta must be None or a positive finite damping ratio, got {zeta!r}")
    if getattr(orbit, "spine", None) != "rigid" or not hasattr(orbit, "map_options"):
        raise ValueError(f"orbit must be a rigid PeriodicStride (find_periodic_stride(..., spine='rigid')), got "
                         f"{type(orbit).__name__} with spine {getattr(orbit, 'spine', None)!r}")
    opts = {k: v for k, v in orbit.map_options.items() if k not in ("spine", "dt", "impact_spine")}
    own = float(orbit.dt)
    steps = _steps(dt, own, len(ks))
    p = orbit.params.to_vector() if isinstance(orbit.params, StrideParams) else np.asarray(orbit.params, dtype=float)
    fields = SectionState.FIELDS
    chord: List[np.ndarray] = []        # the chord's one matrix, made at the first need

    def chord_matrix() -> np.ndarray:
        if not chord:
            coarse = StrideMap(robot, spine="rigid", dt=own, **opts)
            coarse.book = False
            chord.append(stride_state_jacobian(coarse, coarse.vector(orbit.state), p)[1])
        return chord[0]

    rigid_orbits: Dict[float, Tuple[np.ndarray, np.ndarray, float, float]] = {}

    def rigid_at(step: float) -> Tuple[np.ndarray, np.ndarray, float, float]:
        """z_R (shared coordinates) and z_R in the passive section's twelve, CoT_R, W_R at ``step``."""
        if step not in rigid_orbits:
            rigid = StrideMap(robot, spine="rigid", dt=step, **opts)
            rigid.book = False
            try:
                if solver == "chord":
                    zr, rec_r = _chord(rigid, rigid.vector(orbit.state), p, chord_matrix())
                else:
                    zr = _orbit(rigid, rigid.vector(orbit.state), p)
                    rec_r = _book(rigid, zr, p)
            except InfeasibleStep as exc:
                raise ValueError(f"no rigid orbit at dt = {step:g} s from the given orbit: {exc}") from None
            full = np.zeros(len(fields))
            full[[fields.index(n) for n in rigid.fields]] = zr
            rigid_orbits[step] = (zr, full, float(rec_r.energy.cost_of_transport),
                                  float(np.sum(rec_r.energy.actuator_work)))
        return rigid_orbits[step]

    idx = [fields.index(n) for n in StrideMap(robot, spine="rigid", dt=own, **opts).fields]
    A12 = np.zeros((len(fields), len(fields)))
    out: List[Dict[str, Any]] = []
    last: Optional[Tuple[float, np.ndarray, np.ndarray]] = None     # k_s, its orbit, the rigid one at its step
    nan = math.nan
    for i, (k, step) in enumerate(zip(ks, steps)):
        zr, zr_full, cot_r, work_r = rigid_at(step)
        c_s = float(robot.c_s) if zeta is None else 2.0 * float(zeta) * math.sqrt(k * DAMPER_INERTIA)
        stiff = robot.replace(k_s=k) if zeta is None else robot.replace(k_s=k, c_s=c_s)
        passive = StrideMap(stiff, spine="passive", dt=step, impact_spine=impact_spine, **opts)
        passive.book = False
        if solver == "chord":
            if not A12.any():
                A12[np.ix_(idx, idx)] = chord_matrix()
            guesses = [zr_full.copy()] if last is None else \
                [zr_full + (last[0] / k) * (last[1] - last[2]), zr_full.copy()]
        else:
            guesses = [zr_full.copy()] if last is None else [last[1].copy(), zr_full.copy()]
        z: Optional[np.ndarray] = None
        rec: Any = None
        error = ""
        for g in guesses:
            try:
                if solver == "chord":
                    z, rec = _chord(passive, g, p, A12)
                    break
                if i == 0 and step != own:      # the first at the orbit's own step, then at dt from there
                    try:
                        g = _orbit(StrideMap(stiff, spine="passive", dt=own, impact_spine=impact_spine, **opts), g, p)
                    except (InfeasibleStep, ValueError):
                        pass
                z = _orbit(passive, g, p)
                break
            except InfeasibleStep as exc:
                error = str(exc)
            except ValueError as exc:      # the core's refusal of a step too large for the spring
                error = str(exc)
                break
        if z is None:
            out.append({"k_s": k, "dt": step, "c_s": c_s, "cot_gap": nan, "state_gap": nan, "work_gap": nan,
                        "phi_s0": nan, "dphi_s0": nan, "cot": nan, "cot_rigid": cot_r, "spine_loss": nan,
                        "damping": nan, "residual": nan, "error": error})
            continue
        last = (k, z, zr_full)
        if rec is None:
            rec = _book(passive, z, p)
        cot = float(rec.energy.cost_of_transport)
        out.append({"k_s": k, "dt": step, "c_s": c_s, "cot_gap": abs(cot / cot_r - 1.0),
                    "state_gap": float(np.max(np.abs(z[idx] - zr))),
                    "work_gap": abs(float(np.sum(rec.energy.actuator_work)) / work_r - 1.0),
                    "phi_s0": float(z[fields.index("phi_S")]), "dphi_s0": float(z[fields.index("dphi_S")]),
                    "cot": cot, "cot_rigid": cot_r, "spine_loss": float(rec.energy.impact_spine_loss),
                    "damping": float(rec.energy.damping), "residual": float(rec.energy.residual)})
    return out


def _steps(dt: Any, own: float, n: int) -> List[float]:
    """The RK4 step per k_s from ``dt`` (None: the orbit's own ``own``; a number; one per k_s)."""
    def one(v: Any) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not \
                (math.isfinite(float(v)) and DT_RANGE[0] <= float(v) <= DT_RANGE[1]):
            raise ValueError(f"dt must be None, a number in [{DT_RANGE[0]:g}, {DT_RANGE[1]:g}] s or one such "
                             f"number per k_s, got {dt!r}")
        return float(v)
    if dt is None:
        return [own] * n
    if isinstance(dt, np.ndarray) and dt.ndim == 0:
        return [one(dt.item())] * n
    if isinstance(dt, (list, tuple, np.ndarray)):
        if len(dt) != n:
            raise ValueError(f"dt must be None, a number in [{DT_RANGE[0]:g}, {DT_RANGE[1]:g}] s or one such "
                             f"number per k_s ({n}), got {len(dt)} steps")
        return [one(v) for v in dt]
    return [one(dt)] * n


def rigid_limit_order(rows: Sequence[Dict[str, Any]], key: str = "state_gap") -> Tuple[float, float]:
    """The least-squares fit ``log gap = log C - n log k_s`` over the rows of
    :func:`rigid_limit_gap` that have the gap: the order n and the constant C.

    Parameters
    ----------
    rows : sequence of dict
        :func:`rigid_limit_gap`'s rows (at least two with a finite, positive ``key``).
    key : str, default "state_gap"
        The gap fitted (``"state_gap"``, ``"cot_gap"`` or ``"work_gap"``).

    Returns
    -------
    (float, float)
        n and C (gap ~ C / k_s^n).

    Raises
    ------
    ValueError
        Fewer than two usable rows, or an unknown key.

    Examples
    --------
    >>> n, C = rigid_limit_order([{"k_s": 1e4, "state_gap": 1e-3}, {"k_s": 1e5, "state_gap": 1e-4}])
    >>> round(n, 12), round(C, 6)
    (1.0, 10.0)
    """
    if key not in _GAPS:
        raise ValueError(f"key must be 'state_gap', 'cot_gap' or 'work_gap', got {key!r}")
    pts = [(float(r["k_s"]), float(r[key])) for r in rows if math.isfinite(float(r.get(key, math.nan)))
           and float(r[key]) > 0.0]
    if len(pts) < 2:
        raise ValueError(f"rows: at least two rows with a finite positive {key} are needed, got {len(pts)}")
    x = np.log([k for k, _ in pts])
    y = np.log([g for _, g in pts])
    slope, icpt = np.polyfit(x, y, 1)
    return float(-slope), float(math.exp(icpt))


def rigid_limit_stiffness(rows: Sequence[Dict[str, Any]], tol: float = 1e-6, key: str = "state_gap") -> Optional[float]:
    """The smallest k_s of :func:`rigid_limit_gap`'s rows from which on every row (in k_s)
    has its gap ``key`` at most ``tol``: the stiffness that recovers the rigid trunk to
    ``tol``, as measured (None when the stiffest row's gap is above it, or has none).

    Parameters
    ----------
    rows : sequence of dict
        :func:`rigid_limit_gap`'s rows (at least one).
    tol : float, default 1e-6
        The gap [rad, rad/s for the state; relative for the others], positive and finite.
    key : str, default "state_gap"
        ``"state_gap"``, ``"cot_gap"`` or ``"work_gap"``.

    Returns
    -------
    float or None

    Raises
    ------
    ValueError
        No rows, a bad tol or an unknown key.

    Examples
    --------
    >>> rigid_limit_stiffness([{"k_s": 1e7, "state_gap": 2e-5}, {"k_s": 1e8, "state_gap": 2e-6},
    ...                        {"k_s": 4e8, "state_gap": 5e-7}, {"k_s": 1e9, "state_gap": 2e-7}])
    400000000.0
    """
    if key not in _GAPS:
        raise ValueError(f"key must be 'state_gap', 'cot_gap' or 'work_gap', got {key!r}")
    if isinstance(tol, bool) or not isinstance(tol, (int, float, np.floating)) or not (math.isfinite(tol) and tol > 0.0):
        raise ValueError(f"tol must be a positive finite gap, got {tol!r}")
    if not rows:
        raise ValueError("rows: at least one row of rigid_limit_gap is needed, got none")
    reached: Optional[float] = None
    for r in sorted(rows, key=lambda r: float(r["k_s"]), reverse=True):
        g = float(r.get(key, math.nan))
        if not (math.isfinite(g) and g <= tol):
            break
        reached = float(r["k_s"])
    return reached
