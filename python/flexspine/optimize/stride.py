"""The periodic stride of least cost of transport (or of highest speed) under the limits
(docs/optimize.md, docs/model.md 9, 10).

Reduced-space formulation. The NLP's variables are the stride's parameters ``p``
(:class:`flexspine.stride.StrideParams` but the frequency, which a half-wave stance takes from
its own duration, and the swing folds) and, for a passive spine with free stiffness,
``log10 k_s``, for an actuated spine the four coefficients of its law
``phi_S(t) = offset + a cos(2 pi t / T) - b sin(2 pi t / T)`` (stride time, t = 0 at the section;
:data:`SPINE_LAW_FIELDS`). The section state is not a variable: every evaluation solves the periodic orbit
``z*(p)``, ``P(z*, p) = z*``, by Newton's method on ``I - dP/dz`` (the exact ``dP/dz`` of
:mod:`flexspine.stride.jacobian`, reused as a chord while it contracts, warm-started from the
last orbit and its tangent). The derivatives follow from the implicit function theorem::

    dz*/dp = (I - dP/dz)^-1 dP/dp,    d c(z*(p), p)/dp_j = c_z dz*/dp_j + c_p e_j

where ``c`` is the objective or a constraint row; the directional derivative along the orbit's
tangent ``(dz*/dp_j, e_j)`` is a central difference of the stride map (no orbit solve inside).

Rows (all smooth, docs/optimize.md): the average speed ``L / T = speed`` (not with
``objective="speed"``); each stance's exact friction demand ``<= mu`` and each touch-down
impulse's ratio ``|P_x| / P_y <= mu`` (a pinned impact outside the cone slides); per leg pair's
motor one Kreisselmeier-Steinhauser aggregate of its four envelope lines (``|tau| <= tau_p``, the
two voltage lines), over the cubic resampling of the stride's samples (:func:`dense_resampling`,
trapezoid weights; on the samples alone the rows jump whenever a run's number of steps changes);
per leg pair's joint one aggregate of its range's two sides (the pair moves alike, so one row
stands for both legs); an actuated spine adds its motor's aggregate and the row ``T_stride - T = 0``
(its law repeats with the stride). The aggregate lies within ``log(n_eff) / rho`` above the sampled maximum; the
optimum's sampled limits are checked afterwards (``StrideRecord.flags`` of the re-simulation).

Objective: the cost of transport (positive actuator work, the spine's actuator included, / (m_tot g L)), optimised as the
trapezoid sum of a C1 ramp of each actuator's power (exact outside ``0 < P < POWER_RAMP``); the
reported value is the stride map's own cost of transport. ``objective="speed"``: the highest
average speed of a periodic stride under the limits.

The optimum is re-solved with the stride map at half the RK4 step (a periodic orbit of the finer
map at the same parameters): its objective must agree to 1e-3, and it must keep every limit.
Its stride is run once more from its section state on the real contact, Coulomb toes with
frictional touch-downs (:func:`stride_on_real_contact`): where the pinned rows are inside mu,
a slide, an early lift-off, an objective off by more than 1e-3 or a periodicity residual above
1e-6 makes the optimum infeasible.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
from numpy.typing import ArrayLike

from ..limits import Limits
from ..numerics.periodic import InfeasibleStep, PeriodicOrbitError
from ..stride.jacobian import _stride_jacobian, exact_parameters, stride_state_jacobian
from ..stride.map import _forget_oldest, StrideMap
from ..stride.periodic import find_periodic_stride
from ..stride.record import ACTUATORS, StrideRecord
from ..stride.state import SectionState, StrideParams
from .nlp import NLProblem, NLPSolution, OptimizationError, central_differences, solve_nlp
from .result import KKT_TOLERANCE, START_AGREEMENT, VIOLATION_TOLERANCE, OptimizationResult
from .takeoff import DESIGNS, K_S_BOUNDS, design_robot

__all__ = ["optimize_stride", "StrideProblem", "StrideOrbit", "STRIDE_DESIGNS", "SPINE_LAW_FIELDS", "SPINE_LAW_BOUNDS", "spine_law", "STRIDE_OBJECTIVES", "STRIDE_GRADIENTS", "warm_start_orbit",
           "ks_aggregate", "positive_ramp", "dense_resampling", "KS_RHO", "PEAK_RHO", "TIGHTEN_MARGIN", "TIGHTEN_ROUNDS", "POWER_RAMP", "ORBIT_TOL", "DENSE_PER_STEP",
           "stride_on_real_contact"]

#: Designs whose stride is posed.
STRIDE_DESIGNS = ("rigid", "passive", "actuated")
#: The actuated spine's law ``phi_S(t) = offset + a cos(2 pi t / T) - b sin(2 pi t / T)`` in stride
#: time (t = 0 at the section): its variables, in this order.
SPINE_LAW_FIELDS = ("spine_offset", "spine_cos", "spine_sin", "spine_period")
#: Bounds of the law's angles [rad]: the offset, a and b within +-pi/2, a box wider than the spine's
#: range (+-60 deg on BQR3), whose row keeps the offset and the amplitude together inside it.
SPINE_LAW_BOUNDS = {"spine_offset": 0.5 * math.pi, "spine_cos": 0.5 * math.pi, "spine_sin": 0.5 * math.pi}
#: The law's period T [s] within this factor of the warm start's stride time (either way).
SPINE_PERIOD_FACTOR = 3.0
#: Objectives of a stride: least cost of transport at a speed, or the highest speed.
STRIDE_OBJECTIVES = ("cot", "speed")
#: Gradient sources: ``"implicit"`` (the implicit function theorem on the exact ``dP/dz``) or
#: ``"central"`` (central differences of the reduced functions, an orbit solve per stencil point).
STRIDE_GRADIENTS = ("implicit", "central")
#: Largest periodicity residual of the half-step re-simulation.
PERIODIC_RESIM_TOL = 1e-6
#: The Kreisselmeier-Steinhauser parameter of the limit rows [1/unit of the row: 1, rad].
KS_RHO = 200.0
#: The aggregates' rho for their samples' maximum (to about ``log(n) / PEAK_RHO``): the optimum's check.
PEAK_RHO = 1e6
#: Margin below the bound by which a row whose samples break its limit is lowered, on top of the
#: aggregate's shortfall (the rows' units: a share of the peak torque, rad, a share of the clearance).
TIGHTEN_MARGIN = 1e-4
#: At most this many re-solves with lowered rows.
TIGHTEN_ROUNDS = 3
#: Width of the C1 ramp that replaces max(0, P) in the optimised positive work [W].
POWER_RAMP = 1.0
#: Width of the C1 ramp that replaces max(0, 1 -+ omega / omega_0) in the voltage lines.
SPEED_RAMP = 0.02
#: The orbit solve's tolerance on ``|P(z, p) - z|_inf`` [rad, rad/s].
ORBIT_TOL = 1e-11
#: Clearance [m] the swinging toes keep from the ground (after a lift-off it builds up as
#: ``c (1 - 1.5 exp(-s / TOE_RISE))``, s the time since the lift-off: -c / 2 at the lift-off).
TOE_CLEARANCE = 2e-3
#: Time constant of the clearance after a lift-off [s].
TOE_RISE = 0.02
#: Relative step of the derivatives along the orbit's tangent (in the O(1)-scaled variables).
TANGENT_STEP = 1e-5
#: The tangent stencil's step is shrunk by these factors, in turn, where the stride fails on both
#: sides of a variable (a point within a step of the stride's feasible set's edge): a column is nan
#: only if every one fails, and IPOPT stops at a nan (``Invalid_Number_Detected``).
TANGENT_SHRINK = (1.0, 0.125, 0.015625)
#: The parameters whose columns of dP/dp the gradient takes as central differences of the map
#: although :func:`flexspine.stride.jacobian.exact_parameters` has them exact: none. (On the
#: rows' samples alone the end game was rough enough that the stance durations' exact columns,
#: 2e-8 from the central ones, moved the rigid 2.5 m/s problem off its convergence; on the
#: resampled rows both converge, docs/optimize.md.)
TANGENT_CENTRAL: Tuple[str, ...] = ()
#: Points per RK4 step of the cubic resampling the aggregates and the smoothed work are taken
#: over (:func:`dense_resampling`; 1: the samples themselves).
DENSE_PER_STEP = 8
#: A start stopped short of the targets is restarted when its violation is at most this.
RESTART_VIOLATION = 1e-6
_FIXED = ("frequency", "front_swing_fold", "back_swing_fold")
_ORBIT_ITER = 40


def _scale(name: str) -> float:
    if name.startswith("spine_"):
        return 0.1
    if name.startswith("d"):
        return 10.0
    if "impulse" in name:
        return 10.0
    if "duration" in name or "time" in name:
        return 0.1
    return 1.0


def spine_law(offset: float, a: float, b: float, period: float) -> Any:
    """The actuated spine's harmonic law ``phi_S(t) = offset + a cos(w t) - b sin(w t)``, ``w = 2 pi / period``.

    Parameters
    ----------
    offset, a, b : float
        [rad].
    period : float
        [s], > 0.

    Returns
    -------
    flexspine.constraints.JointTrajectory
        ``harmonic("phi_S", offset, amplitude=hypot(a, b), omega=w, phase=atan2(b, a))``.

    Examples
    --------
    >>> law = spine_law(0.0, 0.0, 0.05, 0.43)
    >>> round(law.params[1], 6), round(law.params[3], 6)            # amplitude, phase (-b sin: rate -w b at 0)
    (0.05, 1.570796)
    """
    from ..constraints import JointTrajectory

    if not (math.isfinite(period) and period > 0.0):
        raise ValueError(f"spine_period must be a positive finite time [s], got {period!r}")
    return JointTrajectory.harmonic("phi_S", offset=float(offset), amplitude=math.hypot(a, b),
                                    omega=2.0 * math.pi / float(period), phase=math.atan2(b, a))


# ---------------------------------------------------------------------- the passive spine's start
#: log10 k_s [N m/rad] where a free stiffness starts when the warm start does not carry one.
LOG10_K_S_START = 4.0
#: Smallest |phi_S| [rad] at the section from which a passive orbit's k_s is read off its spring energy.
_PHI_FOR_K_S = 1e-3


def _orbit_stiffness(orbit: Any) -> Optional[float]:
    """The passive spine's k_s [N m/rad] on a warm-start orbit, or None when it does not carry one.

    A :class:`StrideOrbit` carries it (``k_s``); a passive ``PeriodicStride`` gives it through its
    section's spring energy, ``k_s = 2 E_spring / phi_S^2`` (exact to round-off when
    ``|phi_S| >= 1e-3`` rad at the section, else None); a rigid or actuated orbit, or a
    (state, params) pair, has none.

    Parameters
    ----------
    orbit : flexspine.stride.PeriodicStride, StrideOrbit or tuple
        The warm start.

    Returns
    -------
    float or None

    Examples
    --------
    >>> _orbit_stiffness(StrideOrbit(SectionState.from_vector([0.0] * 12), StrideParams.from_vector([1.0] * 15),
    ...                             {}, 0.3, k_s=131.4))
    131.4
    """
    k = getattr(orbit, "k_s", None)
    if k is not None:
        k = float(k)
        return k if math.isfinite(k) and k > 0.0 else None
    if getattr(orbit, "spine", None) != "passive":
        return None
    energy = getattr(orbit, "spring_energy", None)
    phi = float(getattr(getattr(orbit, "state", None), "phi_S", 0.0))
    if energy is None or abs(phi) < _PHI_FOR_K_S:
        return None
    k = 2.0 * float(energy) / phi ** 2
    return k if math.isfinite(k) and k > 0.0 else None


def _log10_k_s_start(orbit: Any) -> float:
    """Where a free log10 k_s starts: the warm start's own stiffness (a passive orbit), clipped into
    :data:`K_S_BOUNDS`, else :data:`LOG10_K_S_START`. Starting a soft spine's orbit at 1e4 N m/rad
    puts the first orbit solve far from it and the first iterates where the stride's cost of
    transport is rough in k_s (docs/optimize-passive.md)."""
    k = _orbit_stiffness(orbit)
    if k is None:
        return LOG10_K_S_START
    return float(np.clip(math.log10(k), math.log10(K_S_BOUNDS[0]), math.log10(K_S_BOUNDS[1])))


def _law_of_orbit(orbit: Any) -> Optional[Tuple[float, float, float, float]]:
    """(offset, a, b, period) of a harmonic actuated orbit's law, else None."""
    law = orbit.map_options.get("spine") if hasattr(orbit, "map_options") else None
    if law is None or isinstance(law, str) or getattr(law, "kind", None) != "harmonic":
        return None
    off, amp, om, ph = (float(v) for v in law.params)
    return off, amp * math.cos(ph), amp * math.sin(ph), 2.0 * math.pi / om


@dataclasses.dataclass(frozen=True)
class StrideOrbit:
    """A periodic stride as a warm start (what :func:`optimize_stride` reads of a
    ``PeriodicStride``): the section state, the parameters, the stride map's options (an actuated
    spine's law as ``map_options["spine"]``), the stride time [s] and a passive spine's k_s
    [N m/rad] (where a free ``log10 k_s`` starts)."""

    state: SectionState
    params: StrideParams
    map_options: Dict[str, Any]
    stride_time: float
    #: A passive spine's stiffness [N m/rad] on this orbit (None: a rigid or actuated trunk, or unknown).
    k_s: Optional[float] = None


def _stride_time(robot: Any, state: SectionState, params: StrideParams, options: Dict[str, Any]) -> float:
    """The stride time [s] of the rigid trunk's stride from (state, params)."""
    opts = {k: v for k, v in options.items() if k != "spine"}
    m = StrideMap(design_robot(robot, "rigid"), spine="rigid", **opts)
    m.book = False
    m(m.vector(state), params.to_vector())
    assert m.last_record is not None
    return float(m.last_record.stride_time)


def _row_groups(items: Sequence[Tuple[str, Any]], pairs: bool) -> List[Tuple[str, Tuple[Any, ...]]]:
    """Rows of named items: one per item, or (``pairs``) one per leg pair, the left and right
    leg's items (names ending in ``FL``/``FR`` or ``BL``/``BR``) together under the name
    without the side (``a_hFL``, ``a_hFR`` -> ``a_hF``)."""
    out: List[Tuple[str, List[Any]]] = []
    for name, item in items:
        key = name[:-1] if pairs and name[-2:] in ("FL", "FR", "BL", "BR") else name
        for row in out:
            if row[0] == key:
                row[1].append(item)
                break
        else:
            out.append((key, [item]))
    return [(key, tuple(group)) for key, group in out]


#: The toes of each phase's clearance row (the swing pair's: front in the back stance, back in
#: flight A and the front stance, front in flight B).
_CLEARANCE_TOES = ((0, 1), (2, 3), (2, 3), (0, 1))


def _trapezoid_weights(t: np.ndarray) -> np.ndarray:
    """Trapezoid weights of samples ``t`` (repeated samples at run boundaries get 0 length)."""
    h = np.diff(t)
    w = np.zeros(len(t))
    w[:-1] += 0.5 * h
    w[1:] += 0.5 * h
    return w


def dense_resampling(t: np.ndarray, per_step: int = DENSE_PER_STEP) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cubic resampling of one phase's samples onto ``per_step`` points per RK4 step.

    Each step ``[t_i, t_i+1]`` of a run (the phase is cut at repeated times, the runs' joints)
    carries the cubic through four neighbouring samples (``i-1 .. i+2``, one-sided at a run's
    ends; three samples: the quadratic, two: the line), evaluated at ``t_i + k h_i / per_step``,
    ``k = 0 .. per_step - 1``, and at the run's last sample. The resampled values are linear in
    the samples with coefficients that are smooth in the sample times, and a step that shrinks to
    zero length (a sample born at a moving event) contributes points of vanishing weight, so
    quantities of the resampled signal (the aggregates, the smoothed work) keep the samples'
    smoothness in the parameters; on the samples alone they change by the sampling's
    quadrature error whenever a run's number of steps changes or a peak slides between samples
    (docs/optimize.md, "Rows").

    Parameters
    ----------
    t : numpy.ndarray
        (n,) non-decreasing sample times [s] of one phase.
    per_step : int
        Points per step (>= 1; 1 gives the samples themselves).

    Returns
    -------
    times : numpy.ndarray
        (N,) the resampled times (repeated at the runs' joints, like ``t``).
    nodes : numpy.ndarray
        (N, 4) sample indices of each point's cubic (repeated where a run has fewer samples).
    coef : numpy.ndarray
        (N, 4) their Lagrange coefficients: ``values = sum(coef[..., None] * y[nodes], axis=1)``.

    Examples
    --------
    A cubic is reproduced between its samples:

    >>> t = np.array([0.0, 0.1, 0.25, 0.3, 0.5])
    >>> times, nodes, coef = dense_resampling(t, 4)
    >>> bool(np.allclose(np.sum(coef * (t ** 3)[nodes], axis=1), times ** 3))
    True
    """
    t = np.asarray(t, dtype=float)
    cuts = np.flatnonzero(np.diff(t) <= 0.0) + 1
    times: List[np.ndarray] = []
    nodes: List[np.ndarray] = []
    coef: List[np.ndarray] = []
    for a, b in zip(np.concatenate([[0], cuts]), np.concatenate([cuts, [len(t)]])):
        tr = t[a:b]
        n = len(tr)
        if n == 1:
            times.append(tr.copy())
            nodes.append(np.full((1, 4), a))
            coef.append(np.array([[1.0, 0.0, 0.0, 0.0]]))
            continue
        m = min(n, 4)
        i = np.repeat(np.arange(n - 1), per_step)
        s = np.tile(np.arange(per_step) / per_step, n - 1)
        ti = np.append(tr[i] + s * (tr[i + 1] - tr[i]), tr[-1])
        i = np.append(i, n - 2)
        first = np.clip(i - (m // 2 - 1), 0, n - m)
        nd = first[:, None] + np.arange(m)[None, :]                  # (N, m) in the run
        tn = [tr[nd[:, k]] for k in range(m)]                        # the nodes' times
        dn = [ti - tk for tk in tn]
        c = np.empty((len(ti), m))
        for j in range(m):      # prod_{k != j} (t - t_k) / (t_j - t_k), the factors in k order
            cj = np.ones(len(ti))
            for k in range(m):
                if k != j:
                    cj *= dn[k] / (tn[j] - tn[k])
            c[:, j] = cj
        if m < 4:
            nd = np.concatenate([nd, np.repeat(nd[:, :1], 4 - m, axis=1)], axis=1)
            c = np.concatenate([c, np.zeros((len(ti), 4 - m))], axis=1)
        times.append(ti)
        nodes.append(nd + a)
        coef.append(c)
    return np.concatenate(times), np.concatenate(nodes), np.concatenate(coef)


def _resampled(grid: Tuple[np.ndarray, np.ndarray, np.ndarray], y: np.ndarray) -> np.ndarray:
    """Samples ``y`` (n, k) on a :func:`dense_resampling` grid (N, k)."""
    _, nodes, coef = grid
    y = np.asarray(y, dtype=float)
    return np.einsum("nj,njk->nk", coef, y[nodes])


def ks_aggregate(values: np.ndarray, weights: np.ndarray, rho: float, unit_weight: float) -> float:
    """The Kreisselmeier-Steinhauser aggregate ``g_max + log(sum w_i exp(rho (g_i - g_max)) / w_0) / rho``.

    With trapezoid weights ``w_i`` and ``w_0`` the RK4 step, it is a smooth function of the samples,
    continuous when a sample is added at a run's end (its weight starts at 0; samples of weight 0
    do not count), and lies above the
    sampled maximum of a smooth interior peak (by about ``log(n_eff) / rho``, n_eff the samples
    within ``1 / rho`` of the peak).

    Parameters
    ----------
    values : numpy.ndarray
        (n, k) samples of k rows (aggregated together).
    weights : numpy.ndarray
        (n,) quadrature weights [s].
    rho : float
        > 0.
    unit_weight : float
        ``w_0`` [s].

    Returns
    -------
    float

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 1001)
    >>> g = -(t - 0.5) ** 2
    >>> agg = ks_aggregate(g[:, None], _trapezoid_weights(t), 1000.0, 1e-3)
    >>> bool(0.0 <= agg <= 0.005)
    True
    """
    v = np.asarray(values, dtype=float)
    w = np.asarray(weights, dtype=float)
    pos = w > 0.0
    if pos.all():
        vp, wp = v, w
    elif pos.any():
        vp, wp = v[pos], w[pos]
    else:
        vp, wp = v[pos], w[pos]
        top = float(np.max(v))
        return top + math.log(float(np.sum(wp[:, None] * np.exp(rho * (vp - top)))) / unit_weight) / rho
    top = float(np.max(vp))
    e = vp - top
    e *= rho
    np.exp(e, out=e)
    e *= wp[:, None]
    s = float(np.sum(e)) / unit_weight
    return top + math.log(s) / rho


def positive_ramp(power: np.ndarray, width: float = POWER_RAMP) -> np.ndarray:
    """A C1 ramp: 0 for P <= 0, P for P >= width, ``2 P^2 / w - P^3 / w^2`` between.

    Parameters
    ----------
    power : numpy.ndarray
        [W].
    width : float
        [W], > 0.

    Returns
    -------
    numpy.ndarray

    Examples
    --------
    >>> positive_ramp(np.array([-1.0, 0.0, 0.5, 1.0, 3.0])).tolist()
    [0.0, 0.0, 0.375, 1.0, 3.0]
    """
    p = np.asarray(power, dtype=float)
    low = p <= 0.0
    out = np.where(low, 0.0, p)
    between = ~(low | (p >= width))          # NaN too: it stays NaN
    if between.any():
        pm = p[between]
        out[between] = 2.0 * pm * pm / width - pm ** 3 / width ** 2
    return out


class StrideProblem:
    """The reduced-space stride NLP of one design at one speed (module docstring).

    Parameters
    ----------
    robot : flexspine.Robot
        The robot with limits.
    speed : float
        Average speed [m/s] (with ``objective="speed"``: the warm start's).
    orbit : flexspine.stride.PeriodicStride or (SectionState, StrideParams)
        The warm start (a rigid-trunk orbit also starts a passive spine: phi_S = 0 at rest).
    design : {"rigid", "passive", "actuated"}
        The trunk. An actuated spine follows :func:`spine_law` (variables :data:`SPINE_LAW_FIELDS`,
        bounds :data:`SPINE_LAW_BOUNDS`, the period within ``SPINE_PERIOD_FACTOR`` of the
        warm start's stride time); a rigid orbit starts it at rest (its period the stride time),
        an actuated orbit on a harmonic law at that law.
    k_s : float, optional
        Fix the passive spine's k_s (default: ``log10 k_s`` is a variable, starting at the warm
        start's own k_s when it is a passive orbit, else at ``LOG10_K_S_START``).
    map_options : dict, optional
        ``StrideMap`` options for a (state, params) start (a PeriodicStride carries its own).
    objective : {"cot", "speed"}
        The objective.
    fixed : sequence of str, optional
        More StrideParams fields (and, actuated, :data:`SPINE_LAW_FIELDS`) held at the warm
        start's values.
    pair_rows : bool, optional
        One motor row and one range row per leg pair (default): the aggregate over both legs'
        samples with half the weights, which is each leg's own aggregate when the map moves
        the pair alike (it does: the section state has one hip and knee per pair), so the
        right legs' rows are not repeated (a repeated active row makes the constraint
        Jacobian rank-deficient). False: one row per motor and per joint.
    """

    def __init__(self, robot: Any, speed: float, orbit: Any, *, design: str = "rigid", k_s: Optional[float] = None,
                 map_options: Optional[Dict[str, Any]] = None, objective: str = "cot", fixed: Sequence[str] = (),
                 pair_rows: bool = True):
        if design not in STRIDE_DESIGNS:
            raise ValueError(f"design must be one of {STRIDE_DESIGNS} for a stride, got {design!r}")
        if objective not in STRIDE_OBJECTIVES:
            raise ValueError(f"objective must be one of {STRIDE_OBJECTIVES} for a stride, got {objective!r}")
        for name in fixed:
            if name not in StrideParams.FIELDS and not (design == "actuated" and name in SPINE_LAW_FIELDS):
                more = f" or (actuated) {SPINE_LAW_FIELDS}" if design == "actuated" else ""
                raise ValueError(f"fixed: unknown StrideParams field {name!r}; fields: {StrideParams.FIELDS}{more}")
        self.design, self.speed, self.objective = design, float(speed), objective
        self.robot = design_robot(robot, design)
        if isinstance(orbit, tuple) and len(orbit) == 2:
            state, params = orbit
            self.options = dict(map_options or {})
            law0 = None
        else:
            state, params = orbit.state, orbit.params
            self.options = dict(orbit.map_options)
            law0 = _law_of_orbit(orbit)
        self.options["spine"] = design
        for name in ("clearance", "motor_margin"):
            if self.options.get(name) is not None:
                # the orbit's Newton steps and the gradient use the stride's exact Jacobian, which
                # differentiates the lift piece without them (stride.jacobian)
                raise ValueError(f"the warm start's map option {name}={self.options[name]!r} is not taken by "
                                 "the stride's exact Jacobian: start from an orbit of the map without it")
        if design == "passive" and k_s is not None:
            if isinstance(k_s, bool) or not isinstance(k_s, (int, float)) or not (math.isfinite(k_s) and k_s > 0.0):
                raise ValueError(f"k_s must be a positive finite stiffness [N m/rad], got {k_s!r}")
        self.k_fixed = float(k_s) if (k_s is not None and design == "passive") else None
        self._maps: Dict[Tuple[Any, ...], StrideMap] = {}
        self.p_names = tuple(n for n in StrideParams.FIELDS if n not in _FIXED and n not in fixed)
        self.p_fixed = params
        names = list(self.p_names)
        x0 = [float(getattr(params, n)) for n in self.p_names]
        if design == "passive" and self.k_fixed is None:
            names.append("log10_k_s")
            x0.append(_log10_k_s_start(orbit))
        period0 = 0.0
        if design == "actuated":
            if law0 is None:
                # a rigid orbit (phi_S = 0 at rest) starts the law at rest, its period the stride's time
                if abs(float(state.phi_S)) > 1e-12 or abs(float(state.dphi_S)) > 1e-12:
                    raise ValueError("an actuated stride starts from a rigid orbit (phi_S = 0 at rest) or from an "
                                     "actuated orbit on a harmonic law (flexspine.stride.family.actuated_stride)")
                period = _stride_time(robot, state, params, self.options)
                law0 = (0.0, 0.0, 0.0, period)
            names += [n for n in SPINE_LAW_FIELDS if n not in fixed]
            x0 += [v for n, v in zip(SPINE_LAW_FIELDS, law0) if n not in fixed]
            period0 = law0[3]
        #: The actuated spine's law at the warm start (offset, a, b, period); its fixed fields stay there.
        self.law0 = law0 if design == "actuated" else None
        self.names = tuple(names)
        self.x0 = np.array(x0, dtype=float)
        m0 = self._map_x(self.x0, None)
        self.z_names = m0.fields
        self.scale = np.array([max(_scale(n), abs(v)) if n != "log10_k_s" else 1.0 for n, v in zip(names, x0)])
        #: The aggregates' rho (KS_RHO).
        self.rho = KS_RHO
        #: Amounts by which the rows' upper bounds are lowered (None: not at all); set where an
        #: optimum's samples break a limit its aggregate row keeps (:data:`PEAK_RHO`).
        self.row_tightening: Optional[np.ndarray] = None
        #: Points per RK4 step of the rows' resampling (DENSE_PER_STEP).
        self.per_step = DENSE_PER_STEP
        width = np.maximum(0.5 * np.abs(self.x0), self.scale)
        self.lower, self.upper = self.x0 - width, self.x0 + width
        for n in ("back_duration", "front_duration", "front_swing_time", "back_swing_time"):
            if n in names:
                i = names.index(n)
                self.lower[i] = max(self.lower[i], 0.2 * self.x0[i])
        if "log10_k_s" in names:
            i = names.index("log10_k_s")
            self.lower[i], self.upper[i] = math.log10(K_S_BOUNDS[0]), math.log10(K_S_BOUNDS[1])
        for n, bound in SPINE_LAW_BOUNDS.items():
            if n in names:
                i = names.index(n)
                self.lower[i], self.upper[i] = -bound, bound
                self.x0[i] = float(np.clip(self.x0[i], -bound, bound))
        if "spine_period" in names:
            i = names.index("spine_period")
            self.lower[i], self.upper[i] = period0 / SPINE_PERIOD_FACTOR, period0 * SPINE_PERIOD_FACTOR
        full = state.to_vector()
        self.z_start = np.array([full[SectionState.FIELDS.index(n)] for n in self.z_names])
        lim = self.robot.limits
        self.mu = float(lim.mu)
        self.joints = list(lim)
        self.motors = [k for k, a in enumerate(ACTUATORS)
                       if lim[a].motor is not None and (a != "phi_S" or design == "actuated")]
        self.pair_rows = bool(pair_rows)
        self.motor_rows = _row_groups([(ACTUATORS[k], k) for k in self.motors], self.pair_rows)
        self.joint_rows = _row_groups([(j.joint, j) for j in self.joints], self.pair_rows)
        self.evaluations = 0        # stride maps run
        self.orbit_solves = 0
        self.orbit_failures = 0
        self._lin: Optional[Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = None   # x, z, S, (I - A)^-1
        self._orbits: Dict[bytes, np.ndarray] = {}
        self._known: List[Tuple[np.ndarray, np.ndarray]] = []
        self._rows: Dict[bytes, Tuple[float, np.ndarray]] = {}
        self._grids: Dict[Tuple[int, bytes], Tuple[Tuple[np.ndarray, np.ndarray, np.ndarray], np.ndarray]] = {}

    # ------------------------------------------------------------------ pieces
    def unpack(self, x: ArrayLike) -> Dict[str, float]:
        """The variables by name.

        Parameters
        ----------
        x : array_like
            The variables in ``names`` order.

        Returns
        -------
        dict of str to float

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.stride.periodic import design_guess
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = StrideProblem(robot, 3.5, design_guess(robot, 3.5, spine="rigid"))
        >>> list(problem.unpack(problem.x0))[:3]
        ['back_duration', 'back_impulse_x', 'back_impulse_y']
        """
        return dict(zip(self.names, np.asarray(x, dtype=float).reshape(-1).tolist()))

    def _k_of(self, x: Optional[np.ndarray]) -> float:
        if self.design != "passive":
            return float(self.robot.k_s)
        if self.k_fixed is not None:
            return self.k_fixed
        if x is None:
            return 1e4
        return float(10.0 ** float(x[self.names.index("log10_k_s")]))

    def _law_of(self, x: Optional[np.ndarray]) -> Optional[Tuple[float, float, float, float]]:
        if self.design != "actuated":
            return None
        v = self.x0 if x is None else np.asarray(x, dtype=float)
        assert self.law0 is not None
        out = [float(v[self.names.index(n)]) if n in self.names else float(w) for n, w in zip(SPINE_LAW_FIELDS, self.law0)]
        return out[0], out[1], out[2], out[3]

    def law(self, x: ArrayLike) -> Any:
        """The actuated spine's law at x (:func:`spine_law`; None for another design).

        Parameters
        ----------
        x : array_like
            The variables.

        Returns
        -------
        flexspine.constraints.JointTrajectory or None

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.stride.periodic import find_periodic_stride
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = StrideProblem(robot, 3.5, find_periodic_stride(robot, 3.5))   # a rigid trunk
        >>> problem.law(problem.x0) is None
        True
        """
        key = self._law_of(np.asarray(x, dtype=float))
        return None if key is None else spine_law(*key)

    def _map_x(self, x: Optional[np.ndarray], dt: Optional[float]) -> StrideMap:
        return self._map_k(self._k_of(x), dt, self._law_of(x))

    def _map_k(self, k: float, dt: Optional[float], law: Optional[Tuple[float, ...]] = None) -> StrideMap:
        key = (k, dt, law)
        m = self._maps.get(key)
        if m is None:
            robot = self.robot.replace(k_s=k) if self.design == "passive" else self.robot
            opts = dict(self.options)
            if law is not None:
                opts["spine"] = spine_law(*law)
            if dt is not None:
                opts["dt"] = dt
            m = StrideMap(robot, **opts)
            m.book = False
            if len(self._maps) > 16:
                self._maps.clear()
            self._maps[key] = m
        return m

    def map_for(self, x: Optional[ArrayLike] = None, dt: Optional[float] = None) -> StrideMap:
        """The stride map of the design at x (its k_s) and RK4 step ``dt`` (default the orbit's).

        Parameters
        ----------
        x : array_like, optional
            The variables (default: the warm start's k_s).
        dt : float, optional
            [s].

        Returns
        -------
        flexspine.stride.StrideMap

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.stride.periodic import design_guess
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = StrideProblem(robot, 3.5, design_guess(robot, 3.5, spine="rigid"))
        >>> problem.map_for().fields == problem.z_names, problem.map_for(dt=2.5e-4).dt
        (True, 0.00025)
        """
        return self._map_x(None if x is None else np.asarray(x, dtype=float), dt)

    def params(self, x: ArrayLike) -> np.ndarray:
        """The 15 stride parameters at x.

        Parameters
        ----------
        x : array_like
            The variables.

        Returns
        -------
        numpy.ndarray
            (15,) in ``StrideParams.FIELDS`` order.

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.stride.periodic import design_guess
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = StrideProblem(robot, 3.5, design_guess(robot, 3.5, spine="rigid"))
        >>> p = problem.params(problem.x0)
        >>> p.shape, bool(p[StrideParams.FIELDS.index("back_duration")] == problem.x0[0])
        ((15,), True)
        """
        v = self.unpack(x)
        return self.p_fixed.replace(**{n: v[n] for n in self.p_names}).to_vector()

    def _run(self, m: StrideMap, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        self.evaluations += 1
        return m(z, p)

    def solve_orbit(self, x: ArrayLike, dt: Optional[float] = None, z_guess: Optional[np.ndarray] = None) -> np.ndarray:
        """The periodic orbit ``z*(p)`` at x: Newton on ``I - dP/dz`` (a chord while it contracts).

        Parameters
        ----------
        x : array_like
            The variables.
        dt : float, optional
            Another RK4 step [s].
        z_guess : numpy.ndarray, optional
            The first iterate (default: the last linearisation's prediction).

        Returns
        -------
        numpy.ndarray
            z* over ``z_names``, ``|P(z*, p) - z*|_inf <= ORBIT_TOL``.

        Raises
        ------
        flexspine.numerics.periodic.InfeasibleStep
            No orbit (an infeasible stride on the way, or no convergence).

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.stride.periodic import find_periodic_stride
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = StrideProblem(robot, 3.5, find_periodic_stride(robot, 3.5))          # doctest: +SKIP
        >>> z = problem.solve_orbit(problem.x0)                                             # doctest: +SKIP
        >>> bool(abs(problem.map_for()(z, problem.params(problem.x0)) - z).max() <= ORBIT_TOL)  # doctest: +SKIP
        True
        """
        x = np.asarray(x, dtype=float)
        m = self._map_x(x, dt)
        p = self.params(x)
        self.orbit_solves += 1
        inv: Optional[np.ndarray] = None
        if z_guess is not None:
            z = np.asarray(z_guess, dtype=float).copy()
        elif self._lin is not None:
            xl, zl, S, inv = self._lin
            z = zl + S @ (x - xl)
        elif self._known:
            z = min(self._known, key=lambda kz: float(np.max(np.abs((kz[0] - x) / self.scale))))[1].copy()
        else:
            z = self.z_start.copy()
        if self._lin is not None and dt is None:
            inv = self._lin[3]
        fresh = 0
        last = math.inf
        for _ in range(_ORBIT_ITER):
            try:
                r = self._run(m, z, p) - z
            except InfeasibleStep:
                if self._lin is not None and fresh == 0 and z_guess is None and not np.allclose(z, self._lin[1]):
                    z = self._lin[1].copy()          # the prediction left the feasible set: the last orbit
                    continue
                self.orbit_failures += 1
                raise
            res = float(np.max(np.abs(r)))
            if res <= ORBIT_TOL:
                return z
            if inv is None or not res <= 0.3 * last:
                if fresh >= 6:
                    break
                _, A = stride_state_jacobian(m, z, p)
                self.evaluations += 1
                inv = np.linalg.inv(np.eye(len(z)) - A)
                fresh += 1
            last = res
            z = z + inv @ r
        self.orbit_failures += 1
        raise InfeasibleStep(f"no periodic orbit at these parameters (residual {last:.3g} after the Newton steps)")

    def record(self, x: ArrayLike, z: np.ndarray, dt: Optional[float] = None, book: bool = False) -> StrideRecord:
        """The stride record from section state z at x.

        Parameters
        ----------
        x : array_like
            The variables.
        z : numpy.ndarray
            The section state over ``z_names``.
        dt : float, optional
            Another RK4 step [s].
        book : bool
            With the energy book and the limit flags.

        Returns
        -------
        flexspine.stride.StrideRecord

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.stride.periodic import design_guess
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = StrideProblem(robot, 3.5, design_guess(robot, 3.5, spine="rigid"))
        >>> rec = problem.record(problem.x0, problem.z_start)
        >>> rec.stride_length > 0, len(rec.phases)
        (True, 4)
        """
        m = self._map_x(np.asarray(x, dtype=float), dt)
        m.book = bool(book)
        try:
            self._run(m, np.asarray(z, dtype=float), self.params(x))
        finally:
            m.book = False
        rec = m.last_record
        assert rec is not None
        return rec

    def rows(self, rec: StrideRecord, x: Optional[ArrayLike] = None) -> Tuple[float, np.ndarray]:
        """(objective, constraint rows) of one stride record (module docstring).

        Parameters
        ----------
        rec : flexspine.stride.StrideRecord
            The stride.
        x : array_like, optional
            The variables (an actuated spine's law period enters the row ``T - T_law = 0``;
            default the warm start's).

        Returns
        -------
        f : float
            The smoothed cost of transport, or minus the average speed.
        g : numpy.ndarray
            The rows (bounds: :meth:`bounds_of_g`).

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.stride.periodic import design_guess
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = StrideProblem(robot, 3.5, design_guess(robot, 3.5, spine="rigid"))
        >>> f, g = problem.rows(problem.record(problem.x0, problem.z_start))
        >>> g.shape == problem.bounds_of_g()[0].shape
        True
        """
        # every sampled signal on its cubic resampling (dense_resampling), per phase; the toes'
        # heights of the clearance rows on the same grid
        grids = [self._grid(ph.t) for ph in rec.phases]
        w = np.concatenate([gw for _, gw in grids])
        nq = rec.phases[0].q.shape[1]
        width = 2 * nq + rec.phases[0].torques.shape[1]
        parts = [_resampled(grid, np.hstack([ph.q, ph.qd, ph.torques,
                                             np.asarray(self.robot.toe_positions(ph.q))[:, toes, 1]]))
                 for (grid, _), ph, toes in zip(grids, rec.phases, _CLEARANCE_TOES)]
        both = np.vstack([part[:, :width] for part in parts])
        q, qd, tau = both[:, :nq], both[:, nq:2 * nq], both[:, 2 * nq:]
        rates = np.concatenate([qd[:, 4:12], qd[:, 3:4]], axis=1)
        dt0 = float(rec.dt)
        out: List[float] = []
        if self.objective == "cot":
            out.append(rec.average_speed - self.speed)
        out += [float(st.friction.mu) for st in rec.stances]
        # the four envelope lines of every motor at once: +-tau / tau_peak - 1 and the
        # torque-speed lines (tau -+ tau_stall ramp(1 -+ omega / omega_0)) / tau_peak
        motors = [self.robot.limits[ACTUATORS[k]].motor for k in self.motors]
        if motors:
            peak = np.array([mo.peak_torque for mo in motors])
            stall = np.array([mo.stall_torque if mo.stall_torque is not None else mo.peak_torque for mo in motors])
            tk, u = tau[:, self.motors], rates[:, self.motors] / np.array([mo.no_load_speed for mo in motors])
            lines = (tk / peak - 1.0, -tk / peak - 1.0, (tk - stall * positive_ramp(1.0 - u, SPEED_RAMP)) / peak,
                     (-tk - stall * positive_ramp(1.0 + u, SPEED_RAMP)) / peak)
        for _, group in self.motor_rows:        # one row per motor, or per leg pair (pair_rows)
            cols = [self.motors.index(k) for k in group]
            block = np.stack([line[:, c] for c in cols for line in lines], axis=1)
            out.append(ks_aggregate(block, w / len(group), self.rho, dt0))
        for _, joints in self.joint_rows:
            sides = []
            for j in joints:
                col = q[:, j.index]
                sides += [col - j.hi, j.lo - col]
            out.append(ks_aggregate(np.stack(sides, axis=1), w / len(joints), self.rho, dt0))
        for (grid, gw), part, lifted in zip(grids, parts, (False, True, False, True)):
            tt, h = grid[0], part[:, width:]
            need = np.full(len(tt), TOE_CLEARANCE)
            if lifted:
                need = TOE_CLEARANCE * (1.0 - 1.5 * np.exp(-(tt - tt[0]) / TOE_RISE))
            out.append(ks_aggregate((need[:, None] - h) / TOE_CLEARANCE, gw, self.rho, dt0))
        out += [float(im.friction_ratio) for im in rec.impacts]     # the pinned touch-downs' |P_x| / P_y
        if self.design == "actuated":       # the law repeats with the stride: T = T_law
            law = self._law_of(None if x is None else np.asarray(x, dtype=float))
            assert law is not None
            out.append(float(rec.stride_time) - law[3])
        if self.objective == "cot":
            work = float(np.sum(w[:, None] * positive_ramp(tau * rates)))
            length = float(rec.stride_length)
            weight = float(self.robot.total_mass) * float(self.robot.g)
            f = work / (weight * length) if length > 0.0 else math.inf
        else:
            f = -float(rec.average_speed)
        return f, np.asarray(out, dtype=float)

    def _grid(self, t: np.ndarray) -> Tuple[Tuple[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
        """The resampling grid of sample times ``t`` and its trapezoid weights, kept by the
        exact bits of ``t`` (a phase whose samples do not move, like the back stance of the
        tangent strides of most parameters, reuses its grid)."""
        key = (int(self.per_step), np.asarray(t, dtype=float).tobytes())
        hit = self._grids.get(key)
        if hit is None:
            grid = dense_resampling(t, self.per_step)
            hit = (grid, _trapezoid_weights(grid[0]))
            if len(self._grids) >= 16:
                _forget_oldest(self._grids)
            self._grids[key] = hit
        return hit

    def bounds_of_g(self) -> Tuple[np.ndarray, np.ndarray]:
        """(g_lower, g_upper) of :meth:`evaluate`'s rows.

        Returns
        -------
        g_lower, g_upper : numpy.ndarray

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.stride.periodic import design_guess
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = StrideProblem(robot, 3.5, design_guess(robot, 3.5, spine="rigid"))
        >>> lo, hi = problem.bounds_of_g()
        >>> float(hi[1])                     # the back stance's friction: mu
        0.8
        """
        ns = 1 if self.objective == "cot" else 0
        nrest = len(self.motor_rows) + len(self.joint_rows) + 4
        na = 1 if self.design == "actuated" else 0
        lo = np.concatenate([np.zeros(ns), np.full(2, -np.inf), np.full(nrest, -np.inf), np.full(2, -np.inf),
                             np.zeros(na)])
        hi = np.concatenate([np.zeros(ns), np.full(2, self.mu), np.zeros(nrest), np.full(2, self.mu), np.zeros(na)])
        if self.row_tightening is not None:      # the rows' upper bounds lowered (_tighten_sampled_peaks)
            hi = hi - self.row_tightening
        return lo, hi

    @property
    def row_names(self) -> Tuple[str, ...]:
        """Names of the constraint rows."""
        out = ["average_speed"] if self.objective == "cot" else []
        out += ["mu_back", "mu_front"] + [f"motor_{name}" for name, _ in self.motor_rows]
        out += [f"range_{name}" for name, _ in self.joint_rows]
        out += ["toes_back_stance", "toes_flight_a", "toes_front_stance", "toes_flight_b",
                "mu_touchdown_front", "mu_touchdown_back"]
        return tuple(out + (["spine_period"] if self.design == "actuated" else []))

    # ------------------------------------------------------------------ the NLP's functions
    def orbit_at(self, x: ArrayLike) -> np.ndarray:
        """The cached periodic orbit z*(x) (:meth:`solve_orbit`).

        Parameters
        ----------
        x : array_like
            The variables.

        Returns
        -------
        numpy.ndarray

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.stride.periodic import find_periodic_stride
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = StrideProblem(robot, 3.5, find_periodic_stride(robot, 3.5))          # doctest: +SKIP
        >>> problem.orbit_at(problem.x0).shape                                              # doctest: +SKIP
        (10,)
        """
        x = np.asarray(x, dtype=float)
        key = x.tobytes()
        z = self._orbits.get(key)
        if z is None:
            z = self.solve_orbit(x)
            self._remember(x, z)
        return z

    def _remember(self, x: np.ndarray, z: np.ndarray) -> None:
        if len(self._orbits) > 64:
            self._orbits.clear()
            self._known = self._known[-8:]
        self._orbits[x.tobytes()] = z
        self._known.append((x.copy(), z.copy()))

    def orbit_by_continuation(self, x: ArrayLike, dt: Optional[float] = None, steps: int = 16) -> np.ndarray:
        """z*(x) by continuation from the nearest orbit solved so far (in the scaled variables):
        the parameters move along the segment in up to ``steps`` steps, each solve warm-started
        by the last.

        Parameters
        ----------
        x : array_like
            The variables.
        dt : float, optional
            Another RK4 step [s].
        steps : int
            Most steps.

        Returns
        -------
        numpy.ndarray

        Raises
        ------
        flexspine.numerics.periodic.InfeasibleStep
            When a step of the path has no orbit.

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.stride.periodic import find_periodic_stride
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = StrideProblem(robot, 3.5, find_periodic_stride(robot, 3.5))          # doctest: +SKIP
        >>> x = problem.x0 * 1.01                                                           # doctest: +SKIP
        >>> problem.orbit_by_continuation(x).shape                                           # doctest: +SKIP
        (10,)
        """
        x = np.asarray(x, dtype=float)
        if dt is None and x.tobytes() in self._orbits:
            return self._orbits[x.tobytes()]
        known = self._known or [(self.x0, self.z_start)]
        xa, za = min(known, key=lambda kz: float(np.max(np.abs((kz[0] - x) / self.scale))))
        try:
            return self.solve_orbit(x, dt=dt, z_guess=za)
        except InfeasibleStep:
            pass
        z = za
        for s in np.linspace(0.0, 1.0, steps + 1)[1:]:
            z = self.solve_orbit(xa + s * (x - xa), dt=dt, z_guess=z)
        return z

    def evaluate(self, x: ArrayLike) -> Tuple[float, np.ndarray]:
        """(objective, constraint rows) at x, on the periodic orbit z*(x).

        Parameters
        ----------
        x : array_like
            The variables.

        Returns
        -------
        f : float
            Smoothed cost of transport (or minus the average speed).
        g : numpy.ndarray
            The rows (bounds: :meth:`bounds_of_g`).

        Raises
        ------
        ValueError
            No periodic orbit at x (:class:`~flexspine.numerics.periodic.InfeasibleStep`).

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.stride.periodic import find_periodic_stride
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = StrideProblem(robot, 3.5, find_periodic_stride(robot, 3.5))
        >>> cot, g = problem.evaluate(problem.x0)
        >>> bool(0.0 < cot < 1.0), bool(abs(g[0]) < 1e-8), g.shape == problem.bounds_of_g()[0].shape
        (True, True, True)
        """
        x = np.asarray(x, dtype=float)
        key = x.tobytes()
        hit = self._rows.get(key)
        if hit is not None:
            return hit
        z = self.orbit_at(x)
        val = self.rows(self.record(x, z), x)
        if len(self._rows) > 64:
            self._rows.clear()
        self._rows[key] = val
        return val

    def gradient(self, x: ArrayLike) -> Tuple[np.ndarray, np.ndarray]:
        """(grad f, jac g) at x by the implicit function theorem (module docstring).

        Parameters
        ----------
        x : array_like
            The variables.

        Returns
        -------
        grad : numpy.ndarray
            (n,).
        jac : numpy.ndarray
            (m, n).

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.stride.periodic import find_periodic_stride
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = StrideProblem(robot, 3.5, find_periodic_stride(robot, 3.5))          # doctest: +SKIP
        >>> grad, jac = problem.gradient(problem.x0)                                        # doctest: +SKIP
        >>> grad.shape, jac.shape == (problem.bounds_of_g()[0].size, len(problem.names))    # doctest: +SKIP
        ((12,), True)
        """
        try:
            return self._gradient(np.asarray(x, dtype=float))
        except InfeasibleStep:
            n = len(self.names)
            return np.full(n, math.nan), np.full((self.bounds_of_g()[0].size, n), math.nan)

    def _gradient(self, x: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        z = self.orbit_at(x)
        m = self._map_x(x, None)
        p = self.params(x)
        exact = [n for n in self.p_names if n in exact_parameters(m) and n not in TANGENT_CENTRAL]
        A, B, _, _ = _stride_jacobian(m, z, p, exact, 1e-6)
        self.evaluations += 1
        inv = np.linalg.inv(np.eye(len(z)) - A)
        n = len(self.names)
        dPdx = np.zeros((len(z), n))
        for c, name in enumerate(self.p_names):
            j = StrideParams.FIELDS.index(name)
            if name in exact:
                dPdx[:, c] = B[:, j]
                continue
            h = 1e-6 * max(1.0, abs(float(p[j])))
            dPdx[:, c] = _difference(lambda d, j=j: self._run(m, z, _shift(p, j, d)), h)
        if "log10_k_s" in self.names:
            c = self.names.index("log10_k_s")
            h = 1e-4
            xp, xm = x.copy(), x.copy()
            xp[c] += h
            xm[c] -= h
            dPdx[:, c] = _difference(lambda d: self._run(self._map_x(_shift(x, c, d), None), z, p), h)
        for name in (n for n in SPINE_LAW_FIELDS if n in self.names):
            c = self.names.index(name)
            h = 1e-6 * max(self.scale[c], abs(float(x[c])))
            dPdx[:, c] = _difference(lambda d, c=c: self._run(self._map_x(_shift(x, c, d), None), z, p), h)
        S = inv @ dPdx
        self._lin = (x.copy(), z.copy(), S, inv)
        f0, g0 = self.evaluate(x)
        grad = np.zeros(n)
        jac = np.zeros((g0.size, n))
        for c in range(n):
            for shrink in TANGENT_SHRINK:        # a smaller stencil where the stride fails on both sides
                col = self._tangent_column(x, z, S, c, shrink * TANGENT_STEP * max(self.scale[c], abs(x[c])), f0, g0)
                if col is not None:
                    grad[c], jac[:, c] = col
                    break
            else:
                grad[c] = math.nan
                jac[:, c] = math.nan
        return grad, jac

    def _tangent_column(self, x: np.ndarray, z: np.ndarray, S: np.ndarray, c: int, h: float, f0: float,
                        g0: np.ndarray) -> Optional[Tuple[float, np.ndarray]]:
        """Column ``c`` of (grad f, jac g) along the orbit's tangent ``(S[:, c], e_c)`` at step ``h``: the
        central difference, else the second-order one-sided one on the side where the stride runs
        (``x + h``, ``x + 2h`` or ``x - h``, ``x - 2h``), else None (no side runs at this step)."""
        vals: List[Optional[Tuple[float, np.ndarray]]] = []
        for sgn in (1.0, -1.0, 2.0, -2.0):
            xs = x.copy()
            xs[c] += sgn * h
            if not self.lower[c] - 1e-12 <= xs[c] <= self.upper[c] + 1e-12 and abs(sgn) == 1.0:
                vals.append(None)
                continue
            try:
                vals.append(self.rows(self.record(xs, z + sgn * h * S[:, c]), xs))
            except (InfeasibleStep, ValueError):
                vals.append(None)
            if abs(sgn) == 1.0 and len(vals) == 2 and vals[0] is not None and vals[1] is not None:
                break
        if len(vals) >= 2 and vals[0] is not None and vals[1] is not None:
            return (vals[0][0] - vals[1][0]) / (2.0 * h), (vals[0][1] - vals[1][1]) / (2.0 * h)
        if vals[0] is not None and len(vals) > 2 and vals[2] is not None:      # one-sided, forward
            return ((-3.0 * f0 + 4.0 * vals[0][0] - vals[2][0]) / (2.0 * h),
                    (-3.0 * g0 + 4.0 * vals[0][1] - vals[2][1]) / (2.0 * h))
        if vals[1] is not None and len(vals) > 3 and vals[3] is not None:      # one-sided, backward
            return (-(-3.0 * f0 + 4.0 * vals[1][0] - vals[3][0]) / (2.0 * h),
                    -(-3.0 * g0 + 4.0 * vals[1][1] - vals[3][1]) / (2.0 * h))
        return None

    def nlp(self, gradient: Any = "implicit") -> NLProblem:
        """The problem in :func:`flexspine.optimize.nlp.solve_nlp`'s form.

        Parameters
        ----------
        gradient : "implicit", "central" or callable
            The gradient source.

        Returns
        -------
        flexspine.optimize.nlp.NLProblem

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.stride.periodic import design_guess
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = StrideProblem(robot, 3.5, design_guess(robot, 3.5, spine="rigid"))
        >>> problem.nlp().n == len(problem.names)
        True
        """
        lo, hi = self.bounds_of_g()
        grad: Any = gradient
        if isinstance(gradient, str):
            if gradient not in STRIDE_GRADIENTS:
                raise ValueError(f"gradient must be one of {STRIDE_GRADIENTS} or a callable, got {gradient!r}")
            grad = self.gradient if gradient == "implicit" else self._central
        return NLProblem(self.names, self.lower, self.upper, self.scale, self._checked, lo, hi, gradient=grad,
                         constraint_names=self.row_names)

    def _checked(self, x: np.ndarray) -> Tuple[float, np.ndarray]:
        try:
            return self.evaluate(x)
        except InfeasibleStep as exc:
            raise ValueError(f"infeasible stride: {exc}") from None

    def _central(self, x: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        def fun(y: np.ndarray) -> Tuple[float, np.ndarray]:
            try:
                return self.evaluate(y * self.scale)
            except (InfeasibleStep, ValueError):
                return math.nan, np.full(self.bounds_of_g()[0].size, math.nan)
        gy, jy = central_differences(fun, np.asarray(x) / self.scale, self.lower / self.scale, self.upper / self.scale)
        return gy / self.scale, jy / self.scale[None, :]

    def stride(self, x: ArrayLike, dt: Optional[float] = None) -> Tuple[np.ndarray, Any, Any]:
        """(P(z*) - z*, record, map) of the periodic stride at x (solved at step ``dt``).

        Parameters
        ----------
        x : array_like
            The variables.
        dt : float, optional
            Another RK4 step [s] (the re-simulation's): the orbit is re-solved with it.

        Returns
        -------
        residual : numpy.ndarray
            ``P(z*, p) - z*`` over the free section fields.
        record : flexspine.stride.StrideRecord
            With the energy book and the limit flags.
        stride_map : flexspine.stride.StrideMap

        Raises
        ------
        ValueError
            No periodic orbit (:class:`~flexspine.numerics.periodic.InfeasibleStep`).

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.stride.periodic import find_periodic_stride
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = StrideProblem(robot, 3.5, find_periodic_stride(robot, 3.5))          # doctest: +SKIP
        >>> residual, rec, _ = problem.stride(problem.x0)                                   # doctest: +SKIP
        >>> bool(abs(residual).max() <= ORBIT_TOL), rec.flags                               # doctest: +SKIP
        (True, ())
        """
        x = np.asarray(x, dtype=float)
        try:
            if x.tobytes() not in self._orbits:
                self._remember(x, self.orbit_by_continuation(x))
            z = self.orbit_at(x) if dt is None else self.solve_orbit(x, dt=dt, z_guess=self.orbit_at(x))
            rec = self.record(x, z, dt=dt, book=True)
        except InfeasibleStep as exc:
            raise ValueError(f"infeasible stride: {exc}") from None
        m = self._map_x(x, dt)
        return m.vector(rec.z_end) - z, rec, m


def _shift(v: np.ndarray, j: int, d: float) -> np.ndarray:
    out = np.array(v, dtype=float)
    out[j] += d
    return out


def _difference(fun: Any, h: float) -> np.ndarray:
    """``d fun(d) / dd`` at 0: central, else one-sided second order (where one side is infeasible)."""
    vals: Dict[float, Any] = {}

    def at(d: float) -> Any:
        if d not in vals:
            try:
                vals[d] = np.asarray(fun(d), dtype=float)
            except (InfeasibleStep, ValueError):
                vals[d] = None
        return vals[d]
    if at(h) is not None and at(-h) is not None:
        return (at(h) - at(-h)) / (2.0 * h)
    for sgn in (1.0, -1.0):
        if at(sgn * h) is not None and at(2.0 * sgn * h) is not None and at(0.0) is not None:
            return sgn * (-3.0 * at(0.0) + 4.0 * at(sgn * h) - at(2.0 * sgn * h)) / (2.0 * h)
    raise InfeasibleStep("no derivative: the stride is infeasible on both sides of the point")


def _speed(speed: Any) -> float:
    if isinstance(speed, bool) or not isinstance(speed, (int, float, np.integer, np.floating)):
        raise ValueError(f"speed must be a number [m/s], got {speed!r}")
    v = float(speed)
    if not (math.isfinite(v) and 0.5 <= v <= 10.0):
        raise ValueError(f"speed must lie in 0.5 .. 10 m/s, got {v}")
    return v


def _starts(problem: StrideProblem, starts: int, seed: int) -> List[np.ndarray]:
    rng = np.random.default_rng(int(seed))
    points = [problem.x0.copy()]
    for _ in range(int(starts) - 1):
        x = problem.x0.copy()
        k = len(problem.p_names)
        x[:k] *= rng.uniform(0.98, 1.02, size=k)
        if "log10_k_s" in problem.names:
            i = problem.names.index("log10_k_s")
            x[i] = float(np.clip(x[i] + rng.uniform(-0.5, 0.5), problem.lower[i], problem.upper[i]))
        for name in ("spine_cos", "spine_sin"):
            if name in problem.names:
                x[problem.names.index(name)] += rng.uniform(-0.02, 0.02)
        points.append(np.clip(x, problem.lower, problem.upper))
    return points


def _map_options(m: StrideMap) -> Dict[str, Any]:
    """The options of a stride map (but its spine), as ``StrideMap(robot, **options)`` takes them."""
    return {"dt": m.dt, "force_shape": m.force_shape, "swing": m.swing, "retraction": m.retraction,
            "half_wave": m.half_wave, "lift": m.lift, "clearance": m.clearance, "motor_margin": m.motor_margin,
            "contact": m.contact, **({} if m.impact_spine == "free" else {"impact_spine": m.impact_spine})}


def _good(sol: NLPSolution) -> bool:
    return bool(sol.success and sol.kkt_residual <= KKT_TOLERANCE and sol.constraint_violation <= VIOLATION_TOLERANCE)


def _aggregate_rows(problem: StrideProblem) -> np.ndarray:
    """Which of the problem's rows are aggregates (motor, range, toes' clearance)."""
    return np.array([n.startswith(("motor_", "range_", "toes_")) for n in problem.row_names])


def _half_step(problem: StrideProblem) -> float:
    """The half-step re-simulation's RK4 step [s]."""
    return 0.5 * float(problem.options.get("dt", 5e-4))


def _flagged(problem: StrideProblem, x: np.ndarray) -> bool:
    """Whether the stride at ``x`` or its half-step re-simulation has a flag (a sampled limit broken)."""
    if problem.stride(x)[1].flags:
        return True
    try:
        return bool(problem.stride(x, dt=_half_step(problem))[1].flags)
    except ValueError:
        return False


def _row_peaks(problem: StrideProblem, x: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """The rows at ``x`` and the same rows with every aggregate at :data:`PEAK_RHO` (their samples'
    maximum on the resampling, to ``log(n) / PEAK_RHO``), the larger of the stride's and its
    half-step re-simulation's."""
    _, rec, _ = problem.stride(x)
    g = problem.rows(rec, x)[1]
    rho = problem.rho
    try:
        problem.rho = PEAK_RHO
        peaks = problem.rows(rec, x)[1]
        try:
            half = problem.stride(x, dt=_half_step(problem))[1]
            agg = _aggregate_rows(problem)
            peaks = np.where(agg, np.maximum(peaks, problem.rows(half, x)[1]), peaks)
        except ValueError:
            pass
    finally:
        problem.rho = rho
    return g, peaks


def _tighten_sampled_peaks(problem: StrideProblem, best: NLPSolution, gradient: Any, max_iter: int, tol: float,
                           restarts: int, notes: List[str]) -> Tuple[NLPSolution, Dict[str, float]]:
    """``best`` again with lowered row bounds where its record's samples break a limit that its
    aggregate row keeps (rows and module docstring).

    The aggregate ``g_max + log(sum w_i exp(rho (g_i - g_max)) / w_0) / rho`` lies below the samples'
    maximum where a peak is narrower than about ``w_0 = dt`` (its few points weigh less than one step):
    an optimum may then sit on a row whose samples exceed the limit by up to ``log(w_0 / w_peak) / rho``
    (a few per mille at rho = 200), and its record is flagged. Only then (the record has flags), each
    row whose samples' maximum (the aggregate at :data:`PEAK_RHO`) exceeds its bound has the bound
    lowered by the aggregate's shortfall ``peak - g`` plus :data:`TIGHTEN_MARGIN` (the peak: the larger
    of the stride's and its half-step re-simulation's, whose flags count too), and IPOPT starts
    again from ``best`` (at most :data:`TIGHTEN_ROUNDS` times). The new optimum replaces ``best`` only
    if it meets the targets; ``problem.row_tightening`` keeps the bounds used. Returns the solution and
    the lowered rows ``{name: amount}`` (empty where nothing was lowered)."""
    if not _flagged(problem, np.asarray(best.x, dtype=float)):
        return best, {}
    lo, hi0 = problem.bounds_of_g()
    names = problem.row_names
    aggregate = _aggregate_rows(problem)
    tight = np.zeros(hi0.size)
    for _ in range(TIGHTEN_ROUNDS):
        g, peaks = _row_peaks(problem, np.asarray(best.x, dtype=float))
        over = aggregate & (peaks > hi0 - tight)
        if not np.any(over):
            break
        tight = np.where(over, np.maximum(tight, np.maximum(peaks - g, 0.0) + TIGHTEN_MARGIN), tight)
        problem.row_tightening = tight.copy()
        problem._lin = None
        ts = time.perf_counter()
        try:
            sol, note = _solve_with_restarts(problem, problem.nlp(gradient), np.asarray(best.x, dtype=float),
                                             max_iter, tol, restarts)
        except (OptimizationError, InfeasibleStep, ValueError) as exc:
            notes.append(f"rows lowered ({_lowered(names, tight)}): error: {exc}")
            break
        notes.append(f"{time.perf_counter() - ts:.1f} s: rows lowered ({_lowered(names, tight)}): {note}")
        if not _good(sol):
            break
        best = dataclasses.replace(sol, iterations=best.iterations + sol.iterations)
        if not _flagged(problem, np.asarray(best.x, dtype=float)):
            break
    used = {n: float(t) for n, t in zip(names, tight) if t > 0.0}
    problem.row_tightening = tight if used else None
    return best, used if used and _good(best) else {}


def _lowered(names: Sequence[str], tight: np.ndarray) -> str:
    return ", ".join(f"{n} by {t:.2g}" for n, t in zip(names, tight) if t > 0.0)


def _solve_with_restarts(problem: StrideProblem, nlp: NLProblem, start: np.ndarray, max_iter: int, tol: float,
                         restarts: int) -> Tuple[NLPSolution, str]:
    """IPOPT from ``start``; while it stops short of the targets at a nearly feasible point, again from
    there with the Hessian of the Lagrangian by central differences of the IFT gradients (a tenth of
    the iterations, at least 20). The iterations of every run are summed.
    Returns the best run (the targets met, else the least KKT residual) and a note of the runs
    (IPOPT's status and the KKT residual of each)."""
    sol = solve_nlp(nlp, start, max_iter=max_iter, tol=tol)
    total, done = sol.iterations, 0
    best = sol
    notes = [f"{sol.status} at KKT {sol.kkt_residual:.2g}"]
    while done < restarts and not _good(best) and best.constraint_violation <= RESTART_VIOLATION \
            and np.all(np.isfinite(best.x)):
        problem._lin = None
        done += 1
        again = solve_nlp(nlp, best.x, max_iter=max(20, max_iter // 10), tol=tol, hessian="finite-differences")
        total += again.iterations
        notes.append(f"restart: {again.status} at KKT {again.kkt_residual:.2g}")
        if _good(again) or again.kkt_residual < best.kkt_residual:
            best = again
        else:
            break
    return dataclasses.replace(best, iterations=total), "; ".join(notes)


def warm_start_orbit(robot: Any, speed: float, *, anchor: float = 3.5, step: float = 0.5) -> Any:
    """The rigid trunk's periodic orbit at ``speed``: ``find_periodic_stride`` from its designed
    guess, else by continuation in the speed from the orbit at ``anchor`` m/s (steps of at most
    ``step`` m/s, each warm-started by the last).

    Parameters
    ----------
    robot : flexspine.Robot
        The robot.
    speed : float
        [m/s].
    anchor : float
        The speed whose designed guess converges [m/s].
    step : float
        Largest speed step of the continuation [m/s].

    Returns
    -------
    flexspine.stride.PeriodicStride

    Raises
    ------
    flexspine.numerics.periodic.PeriodicOrbitError
        When neither finds the orbit.

    Examples
    --------
    >>> import flexspine
    >>> warm_start_orbit(flexspine.Robot.bqr3(), 2.5).average_speed          # doctest: +SKIP
    2.5
    """
    try:
        return find_periodic_stride(robot, speed, spine="rigid")
    except PeriodicOrbitError:
        if speed == anchor:
            raise
    guess = find_periodic_stride(robot, anchor, spine="rigid")
    n = max(1, int(math.ceil(abs(speed - anchor) / step - 1e-9)))
    for u in np.linspace(anchor, speed, n + 1)[1:]:
        guess = find_periodic_stride(robot, float(u), spine="rigid", guess=guess)
    return guess


def _stiffness_path(problem: StrideProblem, stiff: float = 1e4, per_decade: int = 8) -> np.ndarray:
    """The passive orbit at the warm start's parameters by continuation in k_s from ``stiff``
    N m/rad (a stiff spine next to the rigid orbit, or a passive warm start's own k_s) to the
    problem's k_s, log-spaced."""
    x = problem.x0.copy()
    target = problem._k_of(x)
    n = max(1, int(math.ceil(abs(math.log10(stiff / target)) * per_decade)))
    fixed = problem.k_fixed
    z = problem.z_start.copy()
    try:
        for k in np.logspace(math.log10(stiff), math.log10(target), n + 1):
            if "log10_k_s" in problem.names:
                x[problem.names.index("log10_k_s")] = math.log10(float(k))
            else:
                problem.k_fixed = float(k)
            try:
                z = problem.solve_orbit(x, z_guess=z)
            except ValueError as exc:       # the core's refusal of a step too large for the spring
                raise InfeasibleStep(str(exc)) from None
    finally:
        problem.k_fixed = fixed
        problem._lin = None
    return z


def _first_orbit(problem: StrideProblem, robot: Any, speed: float, orbit: Any) -> None:
    """Make the problem's first orbit solve succeed: Newton from the warm start, else (a passive
    spine far from the warm start's) a continuation in k_s at the warm start's parameters from its
    own stiffness (a passive orbit, :func:`_orbit_stiffness`) or from a stiff spine next to the rigid
    orbit, else find_periodic_stride with the spine's own stiffness."""
    try:
        problem._lin = None
        z = problem.solve_orbit(problem.x0)
    except InfeasibleStep:
        if problem.design != "passive":
            raise
        try:
            z = _stiffness_path(problem, stiff=_orbit_stiffness(orbit) or 1e4)
            problem.z_start = z
            problem._remember(problem.x0, z)
            return
        except InfeasibleStep:
            pass
        opts = {k: v for k, v in problem.options.items() if k not in ("spine", "force_shape")}
        if problem.options.get("force_shape", "proportional") != "proportional":
            # find_periodic_stride runs the map's default toe-force shape only
            raise PeriodicOrbitError(f"no periodic passive orbit at the warm start's parameters, and the orbit search "
                                     f"takes force_shape='proportional' only (the warm start's: "
                                     f"{problem.options.get('force_shape')!r})") from None
        stiff = problem.robot.replace(k_s=problem._k_of(problem.x0))
        rigid = (orbit.state, orbit.params) if not isinstance(orbit, tuple) else orbit
        try:
            ps = find_periodic_stride(stiff, speed, spine="passive", guess=rigid, **opts)
        except (PeriodicOrbitError, ValueError):
            ps = find_periodic_stride(stiff, speed, spine="passive", **opts)      # the designed guess
        problem.p_fixed = ps.params
        problem.x0[:len(problem.p_names)] = [float(getattr(ps.params, n)) for n in problem.p_names]
        problem.z_start = problem._map_x(problem.x0, None).vector(ps.state)
        z = problem.solve_orbit(problem.x0, z_guess=problem.z_start)
    problem.z_start = z
    problem._remember(problem.x0, z)


def stride_on_real_contact(problem: StrideProblem, x: ArrayLike, z: ArrayLike, record: StrideRecord, *,
                           mu: Optional[float] = None) -> Dict[str, Any]:
    """The stride at x run once more from the section state z on the real contact: unilateral
    Coulomb toes of ``mu`` and frictional plastic touch-downs (``contact="friction"``,
    docs/stride.md "Ground contact"), the same parameters and map options (docs/optimize.md,
    "Re-simulation on the real contact").

    Parameters
    ----------
    problem : StrideProblem
        The problem whose stride it is.
    x : array_like
        The variables.
    z : array_like
        The section state over ``problem.z_names`` (the pinned orbit z*).
    record : flexspine.stride.StrideRecord
        The pinned stride from z at x (its friction rows say whether it is inside mu).
    mu : float, optional
        The toes' friction coefficient (default ``robot.limits.mu``, the NLP's).

    Returns
    -------
    dict
        ``"value"`` the objective on the real contact (nan if the run raised), ``"error"`` its
        relative difference to the pinned record's (inf if it raised), ``"residual"``
        ``|P_friction(z) - z|_inf`` (with an actuated spine's ``T - T_law``; nan if it raised),
        ``"event"`` what the real contact raised (``InfeasibleStep.reason``: ``slide``,
        ``lift-off``, ``painleve``, or another; "" for none), ``"inside"`` the pinned record's
        stance demands and touch-down ratios within mu (to
        :data:`flexspine.optimize.result.VIOLATION_TOLERANCE`),
        ``"demand"`` the largest of them, ``"mu"``, ``"record"`` the real-contact StrideRecord
        (None if it raised), ``"reason"`` :func:`flexspine.optimize.result.real_contact_reason`.

    Raises
    ------
    ValueError
        ``mu`` not a positive finite number.

    Examples
    --------
    >>> import flexspine
    >>> from flexspine.stride.periodic import find_periodic_stride
    >>> robot = flexspine.Robot.bqr3()
    >>> problem = StrideProblem(robot, 3.0, find_periodic_stride(robot, 3.0))        # doctest: +SKIP
    >>> z = problem.solve_orbit(problem.x0)                                          # doctest: +SKIP
    >>> real = stride_on_real_contact(problem, problem.x0, z, problem.record(problem.x0, z, book=True))  # doctest: +SKIP
    >>> real["event"], real["error"] < 1e-9, real["residual"] < 1e-9                # doctest: +SKIP
    ('', True, True)
    """
    from .result import real_contact_reason

    x = np.asarray(x, dtype=float)
    z = np.asarray(z, dtype=float)
    pinned = problem.map_for(x)
    robot = pinned.robot
    if mu is None:
        mu_v = float(robot.limits.mu)
    else:
        if isinstance(mu, bool) or not isinstance(mu, (int, float, np.integer, np.floating)) or \
                not (math.isfinite(float(mu)) and float(mu) > 0.0):
            raise ValueError(f"mu must be a positive finite friction coefficient, got {mu!r}")
        mu_v = float(mu)
        robot = robot.replace(limits=dataclasses.replace(robot.limits, mu=mu_v))
    demand = max([float(st.friction.mu) for st in record.stances] + [float(im.friction_ratio) for im in record.impacts])
    inside = bool(demand <= mu_v + VIOLATION_TOLERANCE)
    pinned_value = (float(record.energy.cost_of_transport) if problem.objective == "cot"
                    else float(record.average_speed))
    real = StrideMap(robot, **{**_map_options(pinned), "spine": pinned.spine, "contact": "friction"})
    real.book = True
    value, error, residual, event, rec = math.nan, math.inf, math.nan, "", None
    try:
        z1 = real(z, problem.params(x))
        rec = real.last_record
        assert rec is not None
        value = float(rec.energy.cost_of_transport) if problem.objective == "cot" else float(rec.average_speed)
        error = abs(value - pinned_value) / max(abs(pinned_value), 1e-12) if math.isfinite(value) else math.inf
        gap = np.abs(np.asarray(z1, dtype=float) - z)
        if problem.design == "actuated":
            law = problem._law_of(x)
            assert law is not None
            gap = np.append(gap, abs(float(rec.stride_time) - law[3]))
        residual = float(np.max(gap))
    except InfeasibleStep as exc:
        event = exc.reason
    reason = real_contact_reason(inside=inside, event=event, error=error, residual=residual,
                                 residual_tolerance=PERIODIC_RESIM_TOL)
    return {"value": value, "error": error, "residual": residual, "event": event, "inside": inside,
            "demand": demand, "mu": mu_v, "record": rec, "reason": reason}


def optimize_stride(robot: Any, speed: float, *, design: str = "rigid", objective: str = "cot",
                    limits: Optional[Limits] = None, orbit: Any = None, starts: int = 3, seed: int = 0,
                    k_s: Optional[float] = None, max_iter: int = 300, gradient: Any = "implicit",
                    fixed: Sequence[str] = (), tol: float = 1e-8, restarts: int = 0) -> OptimizationResult:
    """The periodic stride of ``design`` with the least cost of transport at ``speed`` (or the
    highest speed) under the limits.

    Parameters
    ----------
    robot : flexspine.Robot
        The robot, with limits.
    speed : float
        Average speed [m/s], 0.5 .. 10 (with ``objective="speed"``: the warm start's).
    design : {"rigid", "passive", "actuated"}
        The trunk. An actuated spine follows ``phi_S(t) = offset + a cos(2 pi t / T) - b sin(2 pi t / T)``
        (:func:`spine_law`; offset, a, b, T are variables, :data:`SPINE_LAW_BOUNDS`), with
        the row ``T_stride = T`` (the law repeats with the stride), its motor's envelope row and
        its positive work in the cost of transport; from a rigid orbit it starts at rest.
    objective : {"cot", "speed"}
        Cost of transport (positive actuator work / (m_tot g L)) at ``speed``, or the highest
        average speed.
    limits : flexspine.limits.Limits, optional
        Other limits than ``robot.limits``.
    orbit : flexspine.stride.PeriodicStride, optional
        The warm start; default :func:`warm_start_orbit` (the rigid orbit at ``speed``).
    starts : int
        Starts (>= 1): the orbit and seeded perturbations of its parameters (+-2 %; log10 k_s
        +-0.5).
    seed : int
        Seed of the perturbations.
    k_s : float, optional
        Fix a passive spine's k_s [N m/rad] (default: log10 k_s free in :data:`K_S_BOUNDS`, from the
        warm start's own k_s when it is a passive orbit).
    max_iter : int
        IPOPT iterations per start.
    gradient : "implicit", "central" or callable
        Gradient source (module docstring).
    fixed : sequence of str
        StrideParams fields (and, actuated, :data:`SPINE_LAW_FIELDS`) held at the warm start's values.
    tol : float
        IPOPT's tolerance.
    restarts : int
        Restarts (>= 0) of a start that IPOPT stops short of the KKT and violation targets at a
        point within ``RESTART_VIOLATION`` of feasible: IPOPT again from that point with the
        Hessian of the Lagrangian by central differences of the gradients instead of L-BFGS
        (``solve_nlp(hessian="finite-differences")``, a tenth of ``max_iter``, at least 20;
        each iteration costs 2 n gradients; docs/optimize.md). Default 0.

    Returns
    -------
    OptimizationResult
        ``contact_value``, ``contact_error``, ``contact_residual``, ``contact_event``: the optimum's
        stride from its section state on the real contact (:func:`stride_on_real_contact`).
        ``detail``: ``{"record", "resimulated_record", "solutions", "problem", "orbit",
        "smoothed", "active_bounds", "sampled_usage", "section_state", "k_s", "start_errors",
        "spine_law", "optimum_orbit", "real_contact"}`` (``spine_law``: the actuated spine's JointTrajectory, else None;
        ``real_contact``: :func:`stride_on_real_contact`'s dict;
        ``optimum_orbit``: the optimum as a :class:`StrideOrbit`, a warm start of another problem)
        (a start that did not converge: ``{"solutions", "problem", "orbit", "start_errors"}``).

    Raises
    ------
    ValueError
        Bad arguments.
    flexspine.numerics.periodic.PeriodicOrbitError
        No periodic orbit of the design at the warm start's parameters.

    Examples
    --------
    >>> import flexspine
    >>> best = flexspine.optimize_stride(flexspine.Robot.bqr3(), 2.5, starts=1)   # doctest: +SKIP
    >>> best.ok, round(best.value, 3)                                            # doctest: +SKIP
    (True, 0.142)
    """
    v = _speed(speed)
    if objective not in STRIDE_OBJECTIVES:
        raise ValueError(f"objective must be one of {STRIDE_OBJECTIVES} for a stride, got {objective!r}")
    if design not in DESIGNS:
        raise ValueError(f"design must be one of {DESIGNS}, got {design!r}")
    for name, count in (("starts", starts), ("max_iter", max_iter)):
        if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
            raise ValueError(f"{name} must be an int >= 1, got {count!r}")
    if isinstance(restarts, bool) or not isinstance(restarts, (int, np.integer)) or restarts < 0:
        raise ValueError(f"restarts must be an int >= 0, got {restarts!r}")
    if isinstance(gradient, str) and gradient not in STRIDE_GRADIENTS:
        raise ValueError(f"gradient must be one of {STRIDE_GRADIENTS} or a callable, got {gradient!r}")
    if limits is not None:
        if not isinstance(limits, Limits):
            raise ValueError(f"limits must be a flexspine.limits.Limits, got {type(limits).__name__}")
        robot = robot.replace(limits=limits)
    design_robot(robot, design)                      # the robot and its limits are checked here
    t0 = time.perf_counter()
    if orbit is None:
        orbit = warm_start_orbit(robot, v)
    problem = StrideProblem(robot, v, orbit, design=design, k_s=k_s, objective=objective, fixed=fixed)
    try:
        _first_orbit(problem, robot, v, orbit)
    except (InfeasibleStep, PeriodicOrbitError) as exc:
        raise PeriodicOrbitError(f"no periodic {design} orbit at the warm start's parameters: {exc}") from None
    nlp = problem.nlp(gradient)
    sols: List[Optional[NLPSolution]] = []
    errors: List[str] = []
    solved: Dict[int, np.ndarray] = {}
    home = (problem.x0.copy(), problem.z_start.copy())
    for p in _starts(problem, starts, seed):
        problem._lin = None
        problem._known = [(home[0].copy(), home[1].copy())]
        problem._orbits = {home[0].tobytes(): home[1].copy()}
        try:
            if p.tobytes() not in problem._orbits:
                problem._remember(p, problem.orbit_by_continuation(p))
            ts = time.perf_counter()
            sol, note = _solve_with_restarts(problem, nlp, p, int(max_iter), float(tol), int(restarts))
            sols.append(sol)
            errors.append(f"{time.perf_counter() - ts:.1f} s: {note}")
            z_sol = problem._orbits.get(np.asarray(sol.x, dtype=float).tobytes())
            if z_sol is not None:           # the next start resets the cache: keep each solution's orbit
                solved[id(sol)] = z_sol.copy()
        except (OptimizationError, InfeasibleStep, ValueError) as exc:
            sols.append(None)
            errors.append(f"error: {exc}")
    good = [s for s in sols if s is not None and s.success and s.kkt_residual <= KKT_TOLERANCE
            and s.constraint_violation <= VIOLATION_TOLERANCE]
    sign = -1.0 if objective == "speed" else 1.0
    values = tuple(sign * s.f if any(s is g for g in good) else math.nan for s in sols if s is not None)
    seconds = time.perf_counter() - t0
    if not good:
        tried = [s for s in sols if s is not None]
        best_try = min(tried, key=lambda s: s.constraint_violation) if tried else None
        status = best_try.status if best_try is not None else "no start could be evaluated"
        return OptimizationResult(
            problem="stride", design=design, objective=objective, value=math.nan,
            variables=problem.unpack(best_try.x) if best_try is not None else {}, status=status, converged=False,
            kkt_residual=best_try.kkt_residual if best_try is not None else math.inf,
            constraint_violation=best_try.constraint_violation if best_try is not None else math.inf,
            iterations=best_try.iterations if best_try is not None else 0, evaluations=problem.evaluations,
            start_values=values, start_spread=math.nan, starts_agree=False, resimulated=math.nan,
            resimulation_error=math.inf, feasible=False, infeasible_reason=f"no start converged ({status})",
            energy=math.nan, gradient=str(gradient), seconds=seconds,
            detail={"solutions": sols, "problem": problem, "orbit": orbit, "start_errors": errors})
    best = min(good, key=lambda s: s.f)
    finite = [val for val in values if math.isfinite(val)]
    if id(best) in solved:                  # its own orbit, not a continuation from another start's
        problem._remember(np.asarray(best.x, dtype=float), solved[id(best)])
    best, tightened = _tighten_sampled_peaks(problem, best, gradient, int(max_iter), float(tol), int(restarts), errors)
    _, rec, m = problem.stride(best.x)
    value = float(rec.energy.cost_of_transport) if objective == "cot" else float(rec.average_speed)
    spread = (max(finite) - min(finite)) / max(abs(value), 1e-12) if len(finite) > 1 else 0.0
    reason = ""
    try:
        resid2, rec2, _ = problem.stride(best.x, dt=0.5 * float(problem.options.get("dt", 5e-4)))
        resim = float(rec2.energy.cost_of_transport) if objective == "cot" else float(rec2.average_speed)
        if design == "actuated":            # the spine's law repeats only if T = T_law
            law = problem._law_of(best.x)
            assert law is not None
            resid2 = np.append(resid2, rec2.stride_time - law[3])
        if float(np.max(np.abs(resid2))) > PERIODIC_RESIM_TOL:
            reason = f"not periodic at half the step: residual {float(np.max(np.abs(resid2))):.3g}"
        if rec2.flags:
            reason = "; ".join([reason] + list(rec2.flags)) if reason else "; ".join(rec2.flags)
    except ValueError as exc:
        rec2, resim, reason = None, math.nan, f"half-step re-simulation: {exc}"
    if rec.flags:
        reason = "; ".join([reason] + list(rec.flags)) if reason else "; ".join(rec.flags)
    # the same stride from the same section state on Coulomb toes with frictional touch-downs
    real = stride_on_real_contact(problem, best.x, problem.orbit_at(best.x), rec)
    if real["reason"]:
        reason = "; ".join([reason, real["reason"]]) if reason else real["reason"]
    kin, pot = (float(e) for e in m.robot.energy(*rec.z_start.to_q(m.robot)))
    yb = best.x / problem.scale
    active = tuple(n for n, y, lo, hi in zip(problem.names, yb, problem.lower / problem.scale,
                                            problem.upper / problem.scale) if min(y - lo, hi - y) < 1e-6)
    detail = {"record": rec, "resimulated_record": rec2, "solutions": sols, "problem": problem, "orbit": orbit,
              "smoothed": sign * best.f, "active_bounds": active, "sampled_usage": rec.torque_usage,
              "section_state": rec.z_start, "k_s": float(m.robot.k_s), "start_errors": errors,
              "spine_law": problem.law(best.x), "tightened_rows": tightened, "real_contact": real,
              "optimum_orbit": StrideOrbit(rec.z_start, StrideParams.from_vector(problem.params(best.x)),
                                           {**_map_options(m), "spine": m.spine}, float(rec.stride_time),
                                           k_s=float(m.robot.k_s) if design == "passive" else None)}
    return OptimizationResult(
        problem="stride", design=design, objective=objective, value=value, variables=problem.unpack(best.x),
        status=best.status, converged=True, kkt_residual=best.kkt_residual,
        constraint_violation=best.constraint_violation, iterations=best.iterations, evaluations=problem.evaluations,
        start_values=values, start_spread=spread, starts_agree=spread <= START_AGREEMENT, resimulated=resim,
        resimulation_error=abs(resim - value) / max(abs(value), 1e-12) if math.isfinite(resim) else math.inf,
        feasible=not reason, infeasible_reason=reason, energy=kin + pot, gradient=str(gradient),
        seconds=seconds, contact_value=real["value"], contact_error=real["error"], contact_residual=real["residual"],
        contact_event=real["event"], detail=detail)

