"""The periodic stride of least cost of transport under the limits (docs/optimize.md, docs/model.md 9, 10).

Variables: the section state's free fields ``z`` (ten for the rigid trunk, twelve for a
passive spine), the stride's parameters ``p`` (:class:`flexspine.stride.StrideParams`, all
but the frequency, which a half-wave stance takes from its own duration) and, for the passive
spine, ``log10 k_s``. They move in a box around the warm start (a periodic orbit of
:func:`flexspine.stride.find_periodic_stride`): ``|x - x0| <= max(0.5 |x0|, scale)``.

Constraints: periodicity ``P(z, p) - z = 0`` (the stride map, :func:`flexspine.stride.stride_map`);
the average speed ``L / T = speed``; each stance's friction demand ``<= mu`` (exact); every
motor's torque inside its envelope (per motor the largest of ``|tau| / tau_p`` and of the two
voltage-line rows of docs/optimize.md over the stride's samples); every joint inside
its range over the stride (the spine too). The footfall order, toes below the ground, a
ground that pulls and a straight knee make the map raise
:class:`~flexspine.numerics.periodic.InfeasibleStep`: the NLP sees no value there and
IPOPT's line search backs off.

Objective: the cost of transport, positive actuator work per stride over ``m_tot g L``.

The optimum is re-simulated with the stride map at half the RK4 step: its cost of
transport must agree to 1e-3, and that stride must be periodic (to 1e-6) and keep every
limit (no ``StrideRecord.flags``).
"""

from __future__ import annotations

import math
import time
from typing import Any, Dict, List, Optional, Tuple

import numpy as np
from numpy.typing import ArrayLike

from ..limits import Limits
from ..numerics.periodic import InfeasibleStep
from ..stride.map import StrideMap
from ..stride.periodic import find_periodic_stride
from ..stride.record import ACTUATORS
from ..stride.state import StrideParams
from .nlp import NLProblem, NLPSolution, OptimizationError, solve_nlp
from .result import KKT_TOLERANCE, START_AGREEMENT, VIOLATION_TOLERANCE, OptimizationResult
from .takeoff import DESIGNS, K_S_BOUNDS, design_robot

__all__ = ["optimize_stride", "StrideProblem", "STRIDE_DESIGNS", "STRIDE_OBJECTIVES"]

#: Designs whose stride is posed (an actuated spine needs a law periodic in the stride time).
STRIDE_DESIGNS = ("rigid", "passive")
#: Objectives of a stride.
STRIDE_OBJECTIVES = ("cot",)
#: Largest periodicity residual of the half-step re-simulation.
PERIODIC_RESIM_TOL = 1e-6
_FIXED = ("frequency", "front_swing_fold", "back_swing_fold")


def _scale(name: str) -> float:
    if name.startswith("d"):
        return 10.0
    if "impulse" in name:
        return 10.0
    if "duration" in name or "time" in name:
        return 0.1
    return 1.0


class StrideProblem:
    """The stride NLP of one design at one speed from a warm start (module docstring).

    Parameters
    ----------
    robot : flexspine.Robot
        The robot with limits.
    speed : float
        Average speed [m/s].
    orbit : flexspine.stride.PeriodicStride or (SectionState, StrideParams)
        The warm start (a rigid-trunk orbit also starts a passive spine: phi_S = 0 at rest).
    design : {"rigid", "passive"}
        The trunk.
    k_s : float, optional
        Fix the passive spine's k_s (default: a variable).
    map_options : dict, optional
        ``StrideMap`` options for a (state, params) start (a PeriodicStride carries its own).
    """

    def __init__(self, robot: Any, speed: float, orbit: Any, *, design: str = "rigid", k_s: Optional[float] = None,
                 map_options: Optional[Dict[str, Any]] = None):
        if design not in STRIDE_DESIGNS:
            raise ValueError(f"design must be one of {STRIDE_DESIGNS} for a stride (an actuated spine's law must be "
                             f"periodic in the stride time, which the stride map does not pose yet), got {design!r}")
        self.design, self.speed = design, float(speed)
        self.robot = design_robot(robot, design)
        if isinstance(orbit, tuple) and len(orbit) == 2:
            state, params = orbit
            self.options = dict(map_options or {})
        else:
            state, params = orbit.state, orbit.params
            self.options = dict(orbit.map_options)
        self.options["spine"] = design
        self.k_fixed = k_s
        self.map = StrideMap(self.robot, **self.options)
        z0 = state.to_vector()
        full = dict(zip(state.FIELDS, z0))
        self.z_names = self.map.fields
        self.p_names = tuple(n for n in StrideParams.FIELDS if n not in _FIXED)
        self.p_fixed = params
        names = list(self.z_names) + list(self.p_names)
        x0 = [full[n] for n in self.z_names] + [float(getattr(params, n)) for n in self.p_names]
        if design == "passive" and k_s is None:
            names.append("log10_k_s")
            x0.append(4.0)
        self.names = tuple(names)
        self.x0 = np.array(x0, dtype=float)
        self.scale = np.array([_scale(n) if n != "log10_k_s" else 1.0 for n in names])
        width = np.maximum(0.5 * np.abs(self.x0), self.scale)
        self.lower, self.upper = self.x0 - width, self.x0 + width
        if "log10_k_s" in names:
            i = names.index("log10_k_s")
            self.lower[i], self.upper[i] = math.log10(K_S_BOUNDS[0]), math.log10(K_S_BOUNDS[1])
        lim = self.robot.limits
        self.mu = float(lim.mu)
        self.joints = list(lim)
        self.motors = [k for k, a in enumerate(ACTUATORS) if a != "phi_S" and lim[a].motor is not None]
        self.evaluations = 0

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
        ['phi_B', 'a_hF', 'a_kF']
        """
        return dict(zip(self.names, np.asarray(x, dtype=float).reshape(-1).tolist()))

    def _map(self, v: Dict[str, float], dt: Optional[float] = None) -> StrideMap:
        robot = self.robot
        if self.design == "passive":
            robot = robot.replace(k_s=float(self.k_fixed if self.k_fixed is not None else 10.0 ** v["log10_k_s"]))
        if robot is self.robot and dt is None:
            return self.map
        opts = dict(self.options)
        if dt is not None:
            opts["dt"] = dt
        return StrideMap(robot, **opts)

    def stride(self, x: ArrayLike, dt: Optional[float] = None) -> Tuple[np.ndarray, Any, Any]:
        """(z_next - z, record, map) of one stride at x.

        Parameters
        ----------
        x : array_like
            The variables.
        dt : float, optional
            Another RK4 step [s] (the re-simulation's).

        Returns
        -------
        residual : numpy.ndarray
            ``P(z, p) - z`` over the free section fields.
        record : flexspine.stride.StrideRecord
        stride_map : flexspine.stride.StrideMap

        Raises
        ------
        ValueError
            An infeasible stride (the map's :class:`~flexspine.numerics.periodic.InfeasibleStep`).

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.stride.periodic import design_guess
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = StrideProblem(robot, 3.5, design_guess(robot, 3.5, spine="rigid"))
        >>> residual, record, _ = problem.stride(problem.x0)
        >>> residual.shape, record.stride_length > 0
        ((10,), True)
        """
        v = self.unpack(x)
        m = self._map(v, dt)
        z = np.array([v[n] for n in self.z_names])
        p = self.p_fixed.replace(**{n: v[n] for n in self.p_names}).to_vector()
        try:
            z_next = m(z, p)
        except InfeasibleStep as exc:
            raise ValueError(f"infeasible stride: {exc}") from None
        return z_next - z, m.last_record, m

    def evaluate(self, x: ArrayLike) -> Tuple[float, np.ndarray]:
        """(cost of transport, constraint rows) at x.

        Parameters
        ----------
        x : array_like
            The variables.

        Returns
        -------
        cot : float
            Positive actuator work / (m_tot g L).
        g : numpy.ndarray
            The constraint rows (bounds: :meth:`bounds_of_g`).

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.stride.periodic import design_guess
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = StrideProblem(robot, 3.5, design_guess(robot, 3.5, spine="rigid"))
        >>> cot, g = problem.evaluate(problem.x0)
        >>> bool(cot > 0), g.shape == problem.bounds_of_g()[0].shape
        (True, True)
        """
        self.evaluations += 1
        resid, rec, _ = self.stride(x)
        rows = [resid / np.array([_scale(n) for n in self.z_names]), [rec.average_speed - self.speed]]
        rows.append([st.friction.mu for st in rec.stances])
        q = np.vstack([ph.q for ph in rec.phases])
        qd = np.vstack([ph.qd for ph in rec.phases])
        tau = np.vstack([ph.torques for ph in rec.phases])
        grow = 1.0 + 1e-6
        for k in self.motors:
            motor = self.robot.limits[ACTUATORS[k]].motor
            j = self.robot.limits[ACTUATORS[k]].index
            t_k, w = tau[:, k], qd[:, j]
            stall = motor.stall_torque if motor.stall_torque is not None else motor.peak_torque
            rows.append([float(np.max(np.abs(t_k))) / motor.peak_torque,
                         float(np.max(grow * t_k - stall * np.maximum(0.0, 1.0 - w / motor.no_load_speed))) / motor.peak_torque,
                         float(np.max(-grow * t_k - stall * np.maximum(0.0, 1.0 + w / motor.no_load_speed))) / motor.peak_torque])
        rows.append([float(np.min(q[:, j.index])) for j in self.joints])
        rows.append([float(np.max(q[:, j.index])) for j in self.joints])
        return float(rec.energy.cost_of_transport), np.concatenate([np.asarray(r, dtype=float) for r in rows])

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
        >>> float(hi[len(problem.z_names) + 1])                     # the back stance's friction: mu
        0.8
        """
        nz, nj = len(self.z_names), len(self.joints)
        nm = len(self.motors)
        lo = np.concatenate([np.zeros(nz + 1), np.full(2, -np.inf), np.full(3 * nm, -np.inf),
                             [j.lo + 1e-7 for j in self.joints], np.full(nj, -np.inf)])
        hi = np.concatenate([np.zeros(nz + 1), np.full(2, self.mu), np.tile([1.0 - 1e-6, 0.0, 0.0], nm),
                             np.full(nj, np.inf), [j.hi - 1e-7 for j in self.joints]])
        return lo, hi

    def nlp(self, gradient: Any = "central") -> NLProblem:
        """The problem in :func:`flexspine.optimize.nlp.solve_nlp`'s form.

        Parameters
        ----------
        gradient : "central" or callable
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
        return NLProblem(self.names, self.lower, self.upper, self.scale, self.evaluate, lo, hi, gradient=gradient)


def _speed(speed: Any) -> float:
    if isinstance(speed, bool) or not isinstance(speed, (int, float, np.integer, np.floating)):
        raise ValueError(f"speed must be a number [m/s], got {speed!r}")
    v = float(speed)
    if not (math.isfinite(v) and 0.5 <= v <= 10.0):
        raise ValueError(f"speed must lie in 0.5 .. 10 m/s, got {v}")
    return v


def optimize_stride(robot: Any, speed: float, *, design: str = "rigid", objective: str = "cot",
                    limits: Optional[Limits] = None, orbit: Any = None, starts: int = 3, seed: int = 0,
                    k_s: Optional[float] = None, max_iter: int = 100, gradient: Any = "central") -> OptimizationResult:
    """The periodic stride of ``design`` at ``speed`` with the least cost of transport under the limits.

    Parameters
    ----------
    robot : flexspine.Robot
        The robot, with limits.
    speed : float
        Average speed [m/s], 0.5 .. 10.
    design : {"rigid", "passive"}
        The trunk (an actuated spine's stride is refused: its law must be periodic in the
        stride time, not posed yet).
    objective : {"cot"}
        Cost of transport (positive actuator work / (m_tot g L)).
    limits : flexspine.limits.Limits, optional
        Other limits than ``robot.limits``.
    orbit : flexspine.stride.PeriodicStride, optional
        The warm start; default ``find_periodic_stride(robot, speed, spine="rigid")``.
    starts : int
        Starts (>= 1): the orbit and seeded perturbations of its parameters (+-2 %).
    seed : int
        Seed of the perturbations.
    k_s : float, optional
        Fix a passive spine's k_s [N m/rad].
    max_iter : int
        IPOPT iterations per start.
    gradient : "central" or callable
        Gradient source.

    Returns
    -------
    OptimizationResult
        ``detail``: ``{"record", "resimulated_record", "solutions", "problem", "orbit"}``.

    Raises
    ------
    ValueError
        Bad arguments; :class:`flexspine.numerics.PeriodicOrbitError` (a ValueError) when no
        periodic orbit warm-starts the problem.

    Examples
    --------
    >>> import flexspine
    >>> best = flexspine.optimize_stride(flexspine.Robot.bqr3(), 3.5, design="rigid")   # doctest: +SKIP
    >>> best.ok, round(best.value, 3)                                                     # doctest: +SKIP
    """
    v = _speed(speed)
    if objective not in STRIDE_OBJECTIVES:
        raise ValueError(f"objective must be one of {STRIDE_OBJECTIVES} for a stride, got {objective!r}")
    if design not in DESIGNS:
        raise ValueError(f"design must be one of {DESIGNS}, got {design!r}")
    for name, value in (("starts", starts), ("max_iter", max_iter)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name} must be an int >= 1, got {value!r}")
    if limits is not None:
        if not isinstance(limits, Limits):
            raise ValueError(f"limits must be a flexspine.limits.Limits, got {type(limits).__name__}")
        robot = robot.replace(limits=limits)
    if design == "actuated":
        raise ValueError("design 'actuated': optimize_stride does not take a spine law's amplitude and period as "
                         "variables; a periodic actuated stride on a harmonic law is "
                         "flexspine.stride.family.actuated_stride (docs/optimize.md)")
    design_robot(robot, design)                      # the robot and its limits are checked here
    t0 = time.perf_counter()
    if orbit is None:
        orbit = find_periodic_stride(robot.replace(limits=robot.limits), v, spine="rigid")
    problem = StrideProblem(robot, v, orbit, design=design, k_s=k_s)
    nlp = problem.nlp(gradient)
    rng = np.random.default_rng(int(seed))
    points = [problem.x0]
    for _ in range(int(starts) - 1):
        x = problem.x0.copy()
        k = len(problem.z_names)
        x[k:k + len(problem.p_names)] *= rng.uniform(0.98, 1.02, size=len(problem.p_names))
        points.append(x)
    sols: List[Optional[NLPSolution]] = []
    for p in points:
        try:
            sols.append(solve_nlp(nlp, p, max_iter=int(max_iter)))
        except OptimizationError:
            sols.append(None)
    good = [s for s in sols if s is not None and s.success and s.kkt_residual <= KKT_TOLERANCE
            and s.constraint_violation <= VIOLATION_TOLERANCE]
    values = tuple(s.f if s in good else math.nan for s in sols if s is not None)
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
            detail={"solutions": sols, "problem": problem, "orbit": orbit})
    best = min(good, key=lambda s: s.f)
    finite = [x for x in values if math.isfinite(x)]
    spread = (max(finite) - min(finite)) / max(abs(best.f), 1e-12) if len(finite) > 1 else 0.0
    _, rec, m = problem.stride(best.x)
    reason = ""
    try:
        resid2, rec2, _ = problem.stride(best.x, dt=0.5 * float(problem.options.get("dt", 5e-4)))
        resim = float(rec2.energy.cost_of_transport)
        if float(np.max(np.abs(resid2))) > PERIODIC_RESIM_TOL:
            reason = f"not periodic at half the step: residual {float(np.max(np.abs(resid2))):.3g}"
        if rec2.flags:
            reason = "; ".join([reason] + list(rec2.flags)) if reason else "; ".join(rec2.flags)
    except ValueError as exc:
        rec2, resim, reason = None, math.nan, f"half-step re-simulation: {exc}"
    kin, pot = (float(e) for e in m.robot.energy(*rec.z_start.to_q(m.robot)))
    return OptimizationResult(
        problem="stride", design=design, objective=objective, value=best.f, variables=problem.unpack(best.x),
        status=best.status, converged=True, kkt_residual=best.kkt_residual,
        constraint_violation=best.constraint_violation, iterations=best.iterations, evaluations=problem.evaluations,
        start_values=values, start_spread=spread, starts_agree=spread <= START_AGREEMENT, resimulated=resim,
        resimulation_error=abs(resim - best.f) / max(abs(best.f), 1e-12) if math.isfinite(resim) else math.inf,
        feasible=not reason, infeasible_reason=reason, energy=kin + pot, gradient=str(gradient), seconds=seconds,
        detail={"record": rec, "resimulated_record": rec2, "solutions": sols, "problem": problem, "orbit": orbit})
