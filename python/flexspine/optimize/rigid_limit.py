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
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..numerics.periodic import InfeasibleStep
from ..stride.jacobian import stride_state_jacobian
from ..stride.map import DT_RANGE, IMPACT_SPINE, StrideMap
from ..stride.state import SectionState, StrideParams

__all__ = ["rigid_limit_gap", "rigid_limit_order", "LIMIT_ORBIT_TOL"]

#: Largest ``|P(z) - z|_inf`` [rad, rad/s] of an orbit of :func:`rigid_limit_gap` (well below the
#: gaps it measures: 1e-6 needs the two orbits to 1e-11).
LIMIT_ORBIT_TOL = 1e-11
#: Newton steps (each with a fresh exact Jacobian) before an orbit solve gives up.
_NEWTON_STEPS = 12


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


def _book(m: StrideMap, z: np.ndarray, p: np.ndarray) -> Any:
    m.book = True
    try:
        m(z, p)
    finally:
        m.book = False
    return m.last_record


def rigid_limit_gap(robot: Any, orbit: Any, k_s: Sequence[float], *, dt: Optional[float] = None,
                    impact_spine: str = "locked") -> List[Dict[str, Any]]:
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
    dt : float, optional
        The RK4 step [s], in ``DT_RANGE`` (default the orbit's).
    impact_spine : {"locked", "free"}, default "locked"
        The passive spine in the touch-down impacts (``stride_map``'s ``impact_spine``):
        ``"locked"`` is the stiff spine's limit, ``"free"`` the map's default.

    Returns
    -------
    list of dict
        Per k_s, in the given order: ``k_s``, ``cot_gap`` (``|CoT_P / CoT_R - 1|``),
        ``state_gap`` (the largest difference of the ten shared section coordinates [rad,
        rad/s]), ``phi_s0`` and ``dphi_s0`` (the passive section's spine angle [rad] and rate
        [rad/s]), ``cot`` and ``cot_rigid``, ``spine_loss`` (the locking impulses' work per
        stride, ``EnergyBook.impact_spine_loss`` [J]) and ``residual`` (the passive energy
        book's, [J]). A k_s whose orbit the continuation does not reach has nan there and its
        reason as ``error``.

    Raises
    ------
    ValueError
        A bad k_s, dt, impact_spine or orbit (not rigid), or no rigid orbit at ``dt``.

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
    if getattr(orbit, "spine", None) != "rigid" or not hasattr(orbit, "map_options"):
        raise ValueError(f"orbit must be a rigid PeriodicStride (find_periodic_stride(..., spine='rigid')), got "
                         f"{type(orbit).__name__} with spine {getattr(orbit, 'spine', None)!r}")
    opts = {k: v for k, v in orbit.map_options.items() if k not in ("spine", "dt", "impact_spine")}
    own = float(orbit.dt)
    if dt is None:
        step = own
    elif isinstance(dt, bool) or not isinstance(dt, (int, float, np.floating)) or not \
            (math.isfinite(float(dt)) and DT_RANGE[0] <= float(dt) <= DT_RANGE[1]):
        raise ValueError(f"dt must be None or a number in [{DT_RANGE[0]:g}, {DT_RANGE[1]:g}] s, got {dt!r}")
    else:
        step = float(dt)
    p = orbit.params.to_vector() if isinstance(orbit.params, StrideParams) else np.asarray(orbit.params, dtype=float)
    rigid = StrideMap(robot, spine="rigid", dt=step, **opts)
    rigid.book = False
    try:
        zr = _orbit(rigid, rigid.vector(orbit.state), p)
    except InfeasibleStep as exc:
        raise ValueError(f"no rigid orbit at dt = {step:g} s from the given orbit: {exc}") from None
    rec_r = _book(rigid, zr, p)
    cot_r = float(rec_r.energy.cost_of_transport)
    fields = SectionState.FIELDS
    idx = [fields.index(n) for n in rigid.fields]
    zr_full = np.zeros(len(fields))
    zr_full[idx] = zr
    out: List[Dict[str, Any]] = []
    last: Optional[Tuple[float, np.ndarray]] = None
    nan = math.nan
    for i, k in enumerate(ks):
        passive = StrideMap(robot.replace(k_s=k), spine="passive", dt=step, impact_spine=impact_spine, **opts)
        passive.book = False
        guesses = [zr_full.copy()] if last is None else [last[1].copy(), zr_full.copy()]
        z: Optional[np.ndarray] = None
        error = ""
        for g in guesses:
            try:
                if i == 0 and step != own:      # the first at the orbit's own step, then at dt from there
                    try:
                        g = _orbit(StrideMap(robot.replace(k_s=k), spine="passive", dt=own, impact_spine=impact_spine,
                                             **opts), g, p)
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
            out.append({"k_s": k, "cot_gap": nan, "state_gap": nan, "phi_s0": nan, "dphi_s0": nan, "cot": nan,
                        "cot_rigid": cot_r, "spine_loss": nan, "residual": nan, "error": error})
            continue
        last = (k, z)
        rec = _book(passive, z, p)
        cot = float(rec.energy.cost_of_transport)
        out.append({"k_s": k, "cot_gap": abs(cot / cot_r - 1.0), "state_gap": float(np.max(np.abs(z[idx] - zr))),
                    "phi_s0": float(z[fields.index("phi_S")]), "dphi_s0": float(z[fields.index("dphi_S")]),
                    "cot": cot, "cot_rigid": cot_r, "spine_loss": float(rec.energy.impact_spine_loss),
                    "residual": float(rec.energy.residual)})
    return out


def rigid_limit_order(rows: Sequence[Dict[str, Any]], key: str = "state_gap") -> Tuple[float, float]:
    """The least-squares fit ``log gap = log C - n log k_s`` over the rows of
    :func:`rigid_limit_gap` that have the gap: the order n and the constant C.

    Parameters
    ----------
    rows : sequence of dict
        :func:`rigid_limit_gap`'s rows (at least two with a finite, positive ``key``).
    key : str, default "state_gap"
        The gap fitted (``"state_gap"`` or ``"cot_gap"``).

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
    if key not in ("state_gap", "cot_gap"):
        raise ValueError(f"key must be 'state_gap' or 'cot_gap', got {key!r}")
    pts = [(float(r["k_s"]), float(r[key])) for r in rows if math.isfinite(float(r.get(key, math.nan)))
           and float(r[key]) > 0.0]
    if len(pts) < 2:
        raise ValueError(f"rows: at least two rows with a finite positive {key} are needed, got {len(pts)}")
    x = np.log([k for k, _ in pts])
    y = np.log([g for _, g in pts])
    slope, icpt = np.polyfit(x, y, 1)
    return float(-slope), float(math.exp(icpt))
