"""Does a flexible spine help? Each design's best motion under equal limits (docs/optimize.md, docs/model.md 10).

Per speed (a Table 5 case's touch-down) and design (rigid, passive, actuated):

* the take-off's longest flight (:func:`flexspine.optimize.optimize_takeoff`, objective
  ``"distance"``) from touch-down states of equal total energy: every design starts from the
  rigid trunk's Table 5 touch-down energy (kinetic + potential + spring);
* with ``stride=True`` (:func:`stride_rows`): the least cost of transport of a periodic stride
  (:func:`flexspine.optimize.optimize_stride`; the passive spine at eq. 21's k_s and with k_s
  re-optimised per speed from that optimum, else the best of a k_s grid), and each design's
  highest stride speed under the limits; a design
  the optimiser does not pose is a row "not available" with the reason. ``takeoff=False``: the
  stride rows alone, at any speed in 0.5 .. 10 m/s. The figures: :mod:`flexspine.studies.compare_plots`.

Over random robots (parameters drawn uniformly around BQR3 within :data:`RANDOM_RANGES`,
seeded; BQR3's limits kept) the paired difference of each flexible design against the rigid
one, with a percentile-bootstrap confidence interval of its mean and the share of robots
for which the flexible design is better. A problem that does not converge, whose optimum does
not re-simulate to 1e-3, or whose re-simulated run breaks a limit is reported with its reason
and enters no difference.

``flexspine compare-spines --speeds 2.5,3.5,5.2,7 --designs rigid,passive,actuated --robots 100 --out DIR``
(:func:`add_parser`, :func:`run`) writes ``results.csv`` (and ``results.parquet`` with pyarrow),
``differences.csv``, ``summary.md`` and the figures.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import time
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..optimize.result import OptimizationResult
from ..optimize.takeoff import DEFAULT_STEPS, DESIGNS, optimize_takeoff
from ..robot import Robot

__all__ = ["compare_spines", "random_robots", "paired_differences", "bootstrap_mean_ci", "equal_limits_verdicts",
           "add_parser", "run", "RANDOM_RANGES", "SPEEDS", "write_outputs", "plain_answer", "solve_case",
           "solve_robot", "read_journal", "table_from_journal", "BACKENDS", "stride_rows", "stride_answer",
           "WarmOrbit", "STRIDE_GRID", "NOT_AVAILABLE", "actuated_stride", "top_speed_solve", "ACTUATED_OFFSET_PATH"]

#: The Table 5 speeds v_STx [m/s].
SPEEDS = (2.5, 3.5, 5.2, 7.0)
#: Relative half-ranges of the random robots' parameters around BQR3 (uniform): masses +-20 %,
#: lengths +-10 %; the CoM offsets scale with their body's length, the inertias as m l^2.
RANDOM_RANGES = {"m_bB": 0.2, "m_bF": 0.2, "m1": 0.2, "m2": 0.2, "l_bB": 0.1, "l_bF": 0.1, "l1": 0.1, "l2": 0.1}
_BODIES = (("bB", "m_bB", "l_bB"), ("bF", "m_bF", "l_bF"), ("1", "m1", "l1"), ("2", "m2", "l2"))
#: Fixed stiffnesses [N m/rad] at which the passive spine is also solved (the free-k_s problem
#: converges slowly where the flight distance hardly changes with a stiff k_s).
PASSIVE_GRID = (1e3, 1e4)
#: A problem's remaining starts are skipped once one is locally infeasible (IPOPT's certificate) at a
#: constraint violation above this (rows in rad, m, torque over peak torque): BQR3's 5.2 and 7 m/s rigid
#: trunks are locally infeasible from each of three starts, the smallest violations 0.67 and 1.12.
GIVE_UP = 0.1
#: Fixed stiffnesses [N m/rad] at which the passive stride is solved where the free-k_s problem is not ok.
STRIDE_GRID = (1e3, 1e4)
#: The actuated stride's continuation in the box of its spine law's offset [rad]: the problem is
#: solved with |offset| <= each bound in turn, each from the last one's optimum, and then in the
#: optimiser's own box (``SPINE_LAW_BOUNDS["spine_offset"]``, pi/2): the path on which
#: ``optimize_stride(design="actuated")`` reaches BQR3's 2.5 m/s optimum (docs/optimize.md).
ACTUATED_OFFSET_PATH = (0.35, 1.0)
#: The Jacobian of the robot continuation's solves (``find_periodic_stride(jacobian=...)``): the exact one
#: (the optimiser's orbits carry neither a lift-off clearance nor the motor-aware swing, which it refuses).
CONTINUATION_JACOBIAN = "exact"
#: A stride row whose optimiser cannot pose the design gives this reason's prefix (and no value).
NOT_AVAILABLE = "not available"
#: Bootstrap resamples.
BOOTSTRAP = 2000
#: Objectives: name -> (column, +1 if larger is better).
OBJECTIVES = {"distance": ("flight_distance", +1.0), "cot": ("cot", -1.0)}


# ----------------------------------------------------------------------------- robots
def random_robots(count: int, *, seed: int = 0, base: Optional[Any] = None) -> List[Any]:
    """``count`` robots: BQR3 first, then ``count - 1`` drawn around it (:data:`RANDOM_RANGES`).

    Parameters
    ----------
    count : int
        Number of robots, >= 1.
    seed : int
        Seed of the draws.
    base : flexspine.Robot, optional
        The robot drawn around (default BQR3 with its limits); its limits are kept.

    Returns
    -------
    list of flexspine.Robot

    Examples
    --------
    >>> robots = random_robots(3, seed=1)
    >>> len(robots), robots[0] == Robot.bqr3(), robots[1] == robots[2]
    (3, True, False)
    """
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or not count >= 1:
        raise ValueError(f"count (--robots) must be an int >= 1, got {count!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"seed must be an int, got {seed!r}")
    base = Robot.bqr3() if base is None else base
    rng = np.random.default_rng(int(seed))
    out = [base]
    d0 = base.to_dict()
    for _ in range(1, int(count)):
        d = dict(d0)
        factor = {k: float(rng.uniform(1.0 - r, 1.0 + r)) for k, r in RANDOM_RANGES.items()}
        for body, m, length in _BODIES:
            d[m] = d0[m] * factor[m]
            d[length] = d0[length] * factor[length]
            if d0.get(f"c_{body}" if body in ("bB", "bF") else f"c{body}") is not None:
                key = f"c_{body}" if body in ("bB", "bF") else f"c{body}"
                d[key] = d0[key] * factor[length]
            jkey = f"J_{body}" if body in ("bB", "bF") else f"J{body}"
            if d0.get(jkey) is not None:
                d[jkey] = d0[jkey] * factor[m] * factor[length] ** 2
        out.append(Robot.from_dict(d).replace(limits=base.limits))
    return out


def _case(speed: float) -> Any:
    from ..paper import table5

    for case in table5():
        if abs(case.v_STx - speed) < 1e-9:
            return case
    raise ValueError(f"speeds: {speed:g} m/s is not a Table 5 speed (one of {', '.join(f'{v:g}' for v in SPEEDS)})")


def touchdown_state(robot: Any, speed: float) -> Tuple[np.ndarray, np.ndarray]:
    """The rigid trunk's Table 5 touch-down state at ``speed`` on ``robot`` (docs/model.md 6 step 9).

    Parameters
    ----------
    robot : flexspine.Robot
        The robot.
    speed : float
        A Table 5 speed v_STx [m/s] (:data:`SPEEDS`).

    Returns
    -------
    q0, qd0 : numpy.ndarray
        (12,) the touch-down state.

    Raises
    ------
    ValueError
        For a speed that is not a Table 5 speed.

    Examples
    --------
    >>> q0, qd0 = touchdown_state(Robot.bqr3(), 2.5)
    >>> q0.shape, round(float(q0[3]), 6)
    ((12,), 0.0)
    """
    from ..paper import rigid_flight
    from ..paper.spine import flexible_start

    start = flexible_start(rigid_flight(_case(speed), robot), None, robot=robot)
    return np.asarray(start.q, dtype=float), np.asarray(start.qd, dtype=float)


# ----------------------------------------------------------------------------- one robot
def _row(robot_id: int, speed: float, res: OptimizationResult, robot: Any, td: Tuple[np.ndarray, np.ndarray]) -> Dict[str, Any]:
    v = res.variables
    row: Dict[str, Any] = {
        "robot_id": robot_id, "speed": speed, "design": res.design, "problem": res.problem,
        "objective": res.objective, "value": res.value, "ok": res.ok, "converged": res.converged,
        "feasible": res.feasible, "status": res.status, "kkt_residual": res.kkt_residual,
        "constraint_violation": res.constraint_violation, "start_spread": res.start_spread,
        "starts_agree": res.starts_agree, "resimulated": res.resimulated,
        "resimulation_error": res.resimulation_error, "energy": res.energy, "seconds": res.seconds,
        "iterations": res.iterations, "reason": res.infeasible_reason, "starts": len(res.start_values),
        "gradient": res.gradient, "contact_value": res.contact_value, "contact_error": res.contact_error,
        "contact_event": res.contact_event,
        "k_s": 10.0 ** v["log10_k_s"] if "log10_k_s" in v else (float(robot.k_s) if res.design != "rigid" else math.nan),
        "phi_s0_deg": math.degrees(v.get("phi_s0", float(td[0][3]))),
    }
    for k in ("v_x", "v_y", "T", "beta", "c", "phi_LO", "phi_LO_rate"):
        row[k] = float(v.get(k, math.nan))
    row["flight_distance"] = res.value if res.problem == "takeoff" and res.objective == "distance" else math.nan
    row["cot"] = res.value if res.problem == "stride" else math.nan
    plan = res.detail.get("plan") if isinstance(res.detail, dict) else None
    if plan is not None:
        row["y_G_ST"] = float(plan.r_G[0, 1])
        row["apex_G"] = float(plan.liftoff.r_G[1] + max(0.0, plan.liftoff.v_G[1]) ** 2 / (2.0 * float(plan.robot.g)))
        row["v_GLOx"], row["v_GLOy"] = (float(x) for x in plan.liftoff.v_G)
        row["peak_force"] = float(np.max(np.linalg.norm(plan.force, axis=1)))
        row["mu_needed"] = float(plan.diagnostics.mu_needed)
    return row


def _from_rigid(res: OptimizationResult, design: str, names: Sequence[str]) -> Optional[np.ndarray]:
    """A start of a flexible design at the rigid optimum (a stiff passive spine, a spine law at rest)."""
    if not res.converged:
        return None
    v = dict(res.variables)
    v.update({"phi_s0": 0.0, "log10_k_s": 3.95, "phi_LO": 0.0, "phi_LO_rate": 0.0})
    return np.array([v[n] for n in names])


def _failed(robot_id: int, speed: float, design: str, reason: str, seconds: float = math.nan,
            problem: str = "takeoff") -> Dict[str, Any]:
    return {"robot_id": robot_id, "speed": speed, "design": design, "problem": problem, "ok": False,
            "converged": False, "feasible": False, "reason": reason, "value": math.nan, "flight_distance": math.nan,
            "cot": math.nan, "seconds": seconds}


def solve_case(robot_id: int, robot: Any, speed: float, designs: Sequence[str], *, starts: int = 3,
               flex_starts: Optional[int] = None, seed: int = 0, stride: bool = False, max_iter: int = 300,
               passive_free: bool = True, passive_grid: Sequence[float] = PASSIVE_GRID,
               gradient: str = "exact", steps: int = DEFAULT_STEPS, takeoff: bool = True,
               stride_warm: Optional[Dict[str, Any]] = None, stride_max_iter: int = 200, stride_starts: int = 1,
               stride_grid: Sequence[float] = STRIDE_GRID, top_speed: bool = False,
               actuated_path: Sequence[float] = ACTUATED_OFFSET_PATH,
               stride_restarts: int = 0, stride_warm_robot: Optional[Any] = None) -> List[Dict[str, Any]]:
    """Every design's problem of one robot at one speed, as table rows (failures included, with their reason).

    The rigid trunk is solved first; each flexible design starts from its optimum (a stiff
    passive spine, a spine law at rest), then from ``flex_starts - 1`` more starts of its
    own. The passive spine is solved at each fixed k_s of ``passive_grid``, then with k_s
    free from the best of those optima.

    Parameters
    ----------
    robot_id : int
        The robot's number in the table (0: BQR3).
    robot : flexspine.Robot
        The robot, with limits.
    speed : float
        A Table 5 speed [m/s].
    designs : sequence of str
        Designs; the rigid trunk is always solved.
    starts : int, optional
        Starts of the rigid problem.
    flex_starts : int, optional
        Starts of each flexible problem, the rigid optimum first (default ``starts``).
    seed : int, optional
        Seed of the perturbed starts.
    stride : bool, optional
        Also the least-cost periodic stride.
    max_iter : int, optional
        IPOPT iterations per start.
    passive_free : bool, optional
        Also solve the passive spine with k_s a variable.
    passive_grid : sequence of float, optional
        Fixed k_s [N m/rad] at which the passive spine is solved; the passive row is the best
        ``ok`` of these problems (``k_s_mode`` "free" or "fixed").
    gradient : "exact", "central" or callable
        The take-off's gradient source (:func:`flexspine.optimize.optimize_takeoff`).
    steps : int, optional
        RK4 steps per take-off (:func:`flexspine.optimize.optimize_takeoff`).
    takeoff : bool, optional
        Solve the take-off problems (False: the stride rows only).
    stride_warm : dict, optional
        The stride rows' warm-start orbits per design (:func:`stride_rows`).
    stride_max_iter : int, optional
        IPOPT iterations per stride start.
    stride_starts : int, optional
        Starts per stride problem, the warm start first.
    stride_grid : sequence of float, optional
        Fixed k_s [N m/rad] of the passive stride where k_s free is not ok.
    top_speed : bool, optional
        Also the highest speed per design (:func:`stride_rows`).
    actuated_path : sequence of float, optional
        The actuated stride's offset-box continuation (:func:`actuated_stride`).
    stride_restarts : int, optional
        Restarts of a stalled stride start (:func:`stride_rows`).
    stride_warm_robot : flexspine.Robot, optional
        The robot whose optima ``stride_warm`` holds, where it is another one (:func:`stride_rows`'s
        ``warm_robot``).

    Returns
    -------
    list of dict
        One row per design (and stride problem).

    Examples
    --------
    >>> rows = solve_case(0, Robot.bqr3(), 2.5, ["rigid"], starts=1)   # doctest: +SKIP
    >>> rows[0]["design"], rows[0]["ok"]                                # doctest: +SKIP
    ('rigid', True)
    """
    n_flex = starts if flex_starts is None else flex_starts
    rows: List[Dict[str, Any]] = []
    if takeoff:
        rows += _takeoff_rows(robot_id, robot, speed, designs, starts=starts, n_flex=n_flex, seed=seed,
                              max_iter=max_iter, passive_free=passive_free, passive_grid=passive_grid,
                              gradient=gradient, steps=steps)
    if stride:
        rows += stride_rows(robot_id, robot, speed, designs, warm=stride_warm, max_iter=stride_max_iter,
                            starts=stride_starts, grid=stride_grid, top_speed=top_speed, seed=seed,
                            actuated_path=actuated_path, restarts=stride_restarts, warm_robot=stride_warm_robot)
    return rows


def _takeoff_rows(robot_id: int, robot: Any, speed: float, designs: Sequence[str], *, starts: int, n_flex: int,
                  seed: int, max_iter: int, passive_free: bool, passive_grid: Sequence[float], gradient: str,
                  steps: int) -> List[Dict[str, Any]]:
    from ..optimize.takeoff import TakeoffProblem

    rows: List[Dict[str, Any]] = []
    try:
        td = touchdown_state(robot, speed)
    except ValueError as exc:
        return [_failed(robot_id, speed, d, f"no touch-down: {exc}") for d in designs]
    energy = float(sum(robot.energy(*td)))
    rigid: Optional[OptimizationResult] = None
    for design in ("rigid",) + tuple(d for d in designs if d != "rigid"):
        t0 = time.perf_counter()
        try:
            variants: List[Optional[float]] = [None]
            if design == "passive":
                variants = [float(k) for k in passive_grid] + ([None] if passive_free else [])
                if not variants:
                    raise ValueError("passive: neither a free k_s nor a grid of k_s to solve")
            found: List[Tuple[OptimizationResult, Optional[float]]] = []
            for k in variants:
                start = None
                names = TakeoffProblem(robot, td, design=design, k_s=k, steps=steps).names
                good = [f for f in found if f[0].converged and f[1] is not None]
                if k is None and good:
                    # the free k_s from the best fixed-k_s optimum
                    best, k_best = max(good, key=lambda f: f[0].value)
                    v = dict(best.variables, log10_k_s=math.log10(float(k_best or 1e3)))
                    start = np.array([v[n] for n in names])
                elif design != "rigid" and rigid is not None:
                    start = _from_rigid(rigid, design, names)
                found.append((optimize_takeoff(robot, td, design=design, energy=energy,
                                               starts=starts if design == "rigid" else n_flex, seed=seed,
                                               start=start, max_iter=max_iter, k_s=k, gradient=gradient,
                                               steps=steps, give_up=GIVE_UP), k))
            good = [f for f in found if f[0].ok]
            res, k_fixed = max(good, key=lambda f: f[0].value) if good else found[0]
        except ValueError as exc:
            rows.append(_failed(robot_id, speed, design, str(exc), time.perf_counter() - t0))
            continue
        if design == "rigid":
            rigid = res
        row = _row(robot_id, speed, res, robot, td)
        row["seconds"] = time.perf_counter() - t0
        if design == "passive":
            row["k_s_mode"] = "free" if k_fixed is None else "fixed"
            if k_fixed is not None:
                row["k_s"] = k_fixed
            row["passive_tried"] = "; ".join(
                f"{'free' if k is None else f'k_s={k:g}'}: {r.value:.5g}{'' if r.ok else ' (not ok: ' + r.status + ')'}"
                for r, k in found)
        rows.append(row)
    return rows


def solve_robot(robot_id: int, robot: Any, speeds: Sequence[float], designs: Sequence[str], *, starts: int = 3,
                seed: int = 0, stride: bool = False, max_iter: int = 300, passive_free: bool = True,
                passive_grid: Sequence[float] = PASSIVE_GRID, flex_starts: Optional[int] = None,
                gradient: str = "exact", steps: int = DEFAULT_STEPS) -> List[Dict[str, Any]]:
    """Every (speed, design) problem of one robot, as table rows: :func:`solve_case` per speed.

    Parameters
    ----------
    robot_id : int
        The robot's number in the table (0: BQR3).
    robot : flexspine.Robot
        The robot, with limits.
    speeds : sequence of float
        Table 5 speeds [m/s].
    designs : sequence of str
        Designs; the rigid trunk is always solved.
    starts : int, optional
        Starts of the rigid problem.
    seed : int, optional
        Seed of the perturbed starts.
    stride : bool, optional
        Also the least-cost periodic stride.
    max_iter : int, optional
        IPOPT iterations per start.
    passive_free : bool, optional
        Also solve the passive spine with k_s a variable.
    passive_grid : sequence of float, optional
        Fixed k_s [N m/rad] of the passive spine.
    flex_starts : int, optional
        Starts of each flexible problem, the rigid optimum first (default ``starts``).
    gradient : "exact", "central" or callable, optional
        The take-off's gradient source.
    steps : int, optional
        RK4 steps per take-off.

    Returns
    -------
    list of dict
        One row per (speed, design, problem).

    Examples
    --------
    >>> rows = solve_robot(0, Robot.bqr3(), [2.5], ["rigid"], starts=1)   # doctest: +SKIP
    >>> rows[0]["design"], rows[0]["ok"]                                   # doctest: +SKIP
    ('rigid', True)
    """
    rows: List[Dict[str, Any]] = []
    for speed in speeds:
        rows += solve_case(robot_id, robot, speed, designs, starts=starts, flex_starts=flex_starts, seed=seed,
                           stride=stride, max_iter=max_iter, passive_free=passive_free, passive_grid=passive_grid,
                           gradient=gradient, steps=steps)
    return rows




class WarmOrbit:
    """The orbit of a stride optimum as a warm start of another problem: what
    :func:`flexspine.optimize.optimize_stride` reads of a ``PeriodicStride`` (``state``,
    ``params``, ``map_options``), kept as plain numbers for the study's journal.

    Parameters
    ----------
    state : flexspine.stride.SectionState
        The section state.
    params : flexspine.stride.StrideParams
        The stride's parameters.
    map_options : dict
        The stride map's options (``dt``, ``swing``, ...).
    k_s : float, optional
        A passive optimum's spine stiffness [N m/rad] (a free k_s starts there).

    Examples
    --------
    >>> from flexspine.stride.state import SectionState, StrideParams
    >>> w = WarmOrbit(SectionState.from_vector([0.0] * 12), StrideParams(*([1.0] * 13)), {"dt": 5e-4})
    >>> WarmOrbit.from_json(w.to_json()).map_options
    {'dt': 0.0005}
    """

    def __init__(self, state: Any, params: Any, map_options: Dict[str, Any], k_s: Optional[float] = None):
        self.state, self.params, self.map_options = state, params, dict(map_options)
        self.k_s = None if k_s is None else float(k_s)

    def to_json(self) -> Dict[str, Any]:
        """The orbit as a JSON-able dict.

        Returns
        -------
        dict
            ``state`` and ``params`` (lists in their classes' ``FIELDS`` order) and
            ``map_options`` (the options that are numbers, strings, booleans or None) and, for a
            passive optimum, ``k_s``.

        Examples
        --------
        >>> from flexspine.stride.state import SectionState, StrideParams
        >>> w = WarmOrbit(SectionState.from_vector([0.0] * 12), StrideParams(*([1.0] * 13)), {"dt": 5e-4})
        >>> len(w.to_json()["params"])
        15
        """
        opts = {k: v for k, v in self.map_options.items()
                if v is None or isinstance(v, (bool, int, float, str, np.floating, np.integer))}
        return {"state": [float(x) for x in self.state.to_vector()],
                "params": [float(x) for x in self.params.to_vector()],
                "map_options": {k: v.item() if isinstance(v, (np.floating, np.integer)) else v for k, v in opts.items()},
                **({} if self.k_s is None else {"k_s": self.k_s})}

    @classmethod
    def from_json(cls, data: Dict[str, Any]) -> "WarmOrbit":
        """The orbit from :meth:`to_json`'s dict.

        Parameters
        ----------
        data : dict
            ``state``, ``params`` and (optionally) ``map_options`` and ``k_s``.

        Returns
        -------
        WarmOrbit

        Examples
        --------
        >>> from flexspine.stride.state import SectionState, StrideParams
        >>> w = WarmOrbit(SectionState.from_vector([0.0] * 12), StrideParams(*([1.0] * 13)), {})
        >>> WarmOrbit.from_json(w.to_json()).params == w.params
        True
        """
        from ..stride.state import SectionState, StrideParams

        return cls(SectionState.from_vector(data["state"]), StrideParams.from_vector(data["params"]),
                   dict(data.get("map_options", {})), data.get("k_s"))


def _optimum_orbit(res: OptimizationResult) -> Optional[Dict[str, Any]]:
    """The JSON warm start at a converged stride optimum (None where it cannot be read)."""
    detail = res.detail if isinstance(res.detail, dict) else {}
    if not res.converged or "section_state" not in detail:
        return None
    problem = detail.get("problem")
    base = getattr(problem, "p_fixed", None)
    if base is None:
        base = getattr(detail.get("orbit"), "params", None)
    if base is None:
        return None
    try:
        fields = set(type(base).FIELDS)
        params = base.replace(**{k: float(v) for k, v in res.variables.items() if k in fields})
        opts = dict(getattr(problem, "options", None) or getattr(detail.get("orbit"), "map_options", {}) or {})
        k_s = float(detail["k_s"]) if res.design == "passive" and "k_s" in detail else None
        return WarmOrbit(detail["section_state"], params, opts, k_s).to_json()
    except (AttributeError, TypeError, ValueError):
        return None


def _stride_row(robot_id: int, speed: float, res: OptimizationResult, robot: Any) -> Dict[str, Any]:
    row = _row(robot_id, speed, res, robot, (np.zeros(12), np.zeros(12)))
    detail = res.detail if isinstance(res.detail, dict) else {}
    state = detail.get("section_state")
    row["phi_s0_deg"] = math.degrees(float(state.phi_S)) if state is not None and res.design != "rigid" else math.nan
    if res.design == "passive":
        row["k_s"] = float(detail.get("k_s", row.get("k_s", math.nan)))
    if res.objective == "speed":
        row["problem"] = "top_speed"
        row["top_speed"] = res.value if res.ok else math.nan
        row["cot"] = math.nan
    row["_orbit"] = _optimum_orbit(res)
    return row


def _stride_solve(robot: Any, speed: float, design: str, warm: Any, *, objective: str = "cot",
                  k_s: Optional[float] = None, starts: int = 1, max_iter: int = 200,
                  seed: int = 0, restarts: int = 0, fallback: bool = True) -> Tuple[OptimizationResult, str]:
    """One stride optimum from ``warm`` (a :class:`WarmOrbit` dict, or an orbit object such as an
    optimum's ``StrideOrbit``, which keeps an actuated spine's law); where that orbit cannot start the
    problem (no periodic orbit of this robot at its parameters), or its solve does not converge, from
    ``optimize_stride``'s default start too (the converged one kept), unless ``fallback`` is False (then
    the warm start's result is returned, and its PeriodicOrbitError raised). Returns the result and
    where it started."""
    from ..numerics.periodic import PeriodicOrbitError
    from ..optimize.stride import optimize_stride

    kw: Dict[str, Any] = dict(design=design, objective=objective, starts=int(starts), max_iter=int(max_iter),
                              seed=int(seed))
    if restarts:
        kw["restarts"] = int(restarts)
    if design == "passive" and k_s is not None:
        kw["k_s"] = float(k_s)
    if warm is not None:
        try:
            res = optimize_stride(robot, speed, orbit=WarmOrbit.from_json(warm) if isinstance(warm, dict) else warm,
                                  **kw)
        except PeriodicOrbitError as exc:
            if not fallback:
                raise
            note = f"default start (the warm start has no orbit: {str(exc)[:120]})"
            return optimize_stride(robot, speed, **kw), note
        if res.converged or not fallback:
            return res, "warm"
        # a warm start that did not converge is not the last word: the default start too, the better kept
        try:
            again = optimize_stride(robot, speed, **kw)
        except PeriodicOrbitError:
            return res, "warm (the default start has no orbit)"
        if again.ok or (again.converged and not res.ok):
            return again, f"default start (from the warm start: {res.status})"
        return res, f"warm (from the default start: {again.status})"
    return optimize_stride(robot, speed, **kw), "default"


@contextlib.contextmanager
def _law_offset_box(bound: float) -> Any:
    """Inside the block, a stride problem bounds its spine law's offset by ``+-bound`` [rad] (the
    optimiser reads ``SPINE_LAW_BOUNDS`` when it poses a problem); restored on leaving it."""
    from ..optimize import stride as st

    old = st.SPINE_LAW_BOUNDS["spine_offset"]
    st.SPINE_LAW_BOUNDS["spine_offset"] = float(bound)
    try:
        yield
    finally:
        st.SPINE_LAW_BOUNDS["spine_offset"] = old


def _iterate_orbit(res: OptimizationResult) -> Any:
    """The orbit at the last iterate of a stride problem that stopped short of the targets (its
    section state, parameters and, actuated, its spine law, as ``optimize_stride`` keeps an
    optimum's), as the start of the same problem again; None where the iterate is not within
    ``RESTART_VIOLATION`` of feasible or its orbit cannot be re-run."""
    from ..numerics.periodic import PeriodicOrbitError
    from ..optimize.stride import RESTART_VIOLATION, StrideOrbit
    from ..stride.state import StrideParams

    detail = res.detail if isinstance(res.detail, dict) else {}
    problem = detail.get("problem")
    tried = [sol for sol in detail.get("solutions", ()) if sol is not None]
    if problem is None or not tried:
        return None
    last = min(tried, key=lambda sol: sol.constraint_violation)
    x = np.asarray(last.x, dtype=float)
    if not (last.constraint_violation <= RESTART_VIOLATION and np.all(np.isfinite(x))):
        return None
    try:
        _, rec, m = problem.stride(x)
    except (ValueError, PeriodicOrbitError):
        return None
    return StrideOrbit(rec.z_start, StrideParams.from_vector(problem.params(x)), {**problem.options, "spine": m.spine},
                       float(rec.stride_time))


def actuated_stride(robot: Any, speed: float, warm: Any = None, *, path: Sequence[float] = ACTUATED_OFFSET_PATH,
                    starts: int = 1, max_iter: int = 200, seed: int = 0, restarts: int = 0,
                    again: int = 1) -> Tuple[OptimizationResult, str]:
    """The actuated spine's least-cost stride by a continuation in the box of its law's offset.

    From a rigid orbit (the law at rest) the least-cost stride is solved with ``|offset| <= b`` for
    each ``b`` of ``path`` in turn, each from the last one's optimum (its orbit and law,
    ``detail["optimum_orbit"]``), and finally in the optimiser's own box
    (``SPINE_LAW_BOUNDS["spine_offset"]``). Only that last problem's optimum is the result: a box
    optimum is a start, never a row. A step that stops short of the targets at a nearly feasible
    point is solved again from its last iterate (its last iterate's orbit and law: a fresh L-BFGS memory),
    up to ``again`` times: IPOPT's path here is sensitive to the start's last digits (the same
    BQR3 problem from two rigid optima equal to 1e-9 converged from one and stopped at
    ``Error_In_Step_Computation`` from the other). Where a step still does not converge (or has
    no orbit to hand on), the continuation stops and its result is returned with the reason
    naming the step.

    Parameters
    ----------
    robot : flexspine.Robot
        The robot, with limits.
    speed : float
        Average speed [m/s] (0.5 .. 10).
    warm : dict or orbit, optional
        The rigid orbit to start from (a :class:`WarmOrbit` dict or an orbit object); default
        ``optimize_stride``'s default orbit.
    path : sequence of float
        The intermediate bounds of the offset [rad], each positive and below the optimiser's own.
    starts, max_iter, seed, restarts : int
        Per step, as :func:`flexspine.optimize.optimize_stride`.
    again : int
        Solves of a step again from its last iterate where it stopped short (>= 0).

    Returns
    -------
    result : OptimizationResult
        The last step's result (``iterations``: summed over the steps).
    path : str
        The steps: each bound and its cost of transport or IPOPT's status.

    Raises
    ------
    ValueError
        A bound of ``path`` that is not in (0, the optimiser's bound); the optimiser's own refusals.
    flexspine.numerics.periodic.PeriodicOrbitError
        No periodic orbit at the start's parameters.

    Examples
    --------
    >>> res, steps = actuated_stride(Robot.bqr3(), 2.5)            # doctest: +SKIP
    >>> res.ok, round(res.value, 4), steps                          # doctest: +SKIP
    (True, 0.1411, 'offset box 0.35 rad: 0.142; 1 rad: 0.1412; 1.571 rad: 0.1411')
    """
    import dataclasses

    from ..optimize.stride import SPINE_LAW_BOUNDS, optimize_stride

    full = float(SPINE_LAW_BOUNDS["spine_offset"])
    for b in path:
        if isinstance(b, bool) or not isinstance(b, (int, float, np.floating)) or not 0.0 < float(b) < full:
            raise ValueError(f"path: each offset bound must lie in (0, {full:.4g}) rad, got {b!r}")
    boxes = sorted(float(b) for b in path) + [full]
    kw: Dict[str, Any] = dict(starts=int(starts), max_iter=int(max_iter), seed=int(seed))
    if restarts:
        kw["restarts"] = int(restarts)
    orbit = WarmOrbit.from_json(warm) if isinstance(warm, dict) else warm
    notes: List[str] = []
    iterations = 0
    res: Optional[OptimizationResult] = None
    if isinstance(again, bool) or not isinstance(again, (int, np.integer)) or again < 0:
        raise ValueError(f"again must be an int >= 0, got {again!r}")
    for k, bound in enumerate(boxes):
        with _law_offset_box(bound):
            res = optimize_stride(robot, speed, design="actuated", orbit=orbit, **kw)
            iterations += int(res.iterations)
            note = f"{bound:.4g} rad: " + (f"{res.value:.5g}" if res.converged else str(res.status))
            for _ in range(int(again)):
                restart = None if res.converged else _iterate_orbit(res)
                if restart is None:
                    break
                res = optimize_stride(robot, speed, design="actuated", orbit=restart, **kw)
                iterations += int(res.iterations)
                note += ", again from its last iterate: " + (f"{res.value:.5g}" if res.converged else str(res.status))
        notes.append(note)
        nxt = res.detail.get("optimum_orbit") if isinstance(res.detail, dict) else None
        if k < len(boxes) - 1 and (not res.converged or nxt is None):
            why = res.infeasible_reason or res.status
            res = dataclasses.replace(res, converged=False, feasible=False, value=math.nan,
                                      infeasible_reason=f"the offset-box continuation stopped at +-{bound:.4g} rad: {why}")
            break
        orbit = nxt
    assert res is not None
    return dataclasses.replace(res, iterations=iterations), "offset box " + "; ".join(notes)


def _at_a_limit(top: Any) -> bool:
    """A highest-speed continuation that ended where a limit binds (or at its ``max_speed``): ok, its
    failed speed a ``"limit"`` (not ``"no orbit"``, nor an error, nor the start speed failing)."""
    return not isinstance(top, str) and bool(top.ok) and str(top.failure) in ("limit", "max_speed")


def top_speed_solve(robot_id: int, robot: Any, speed: float, design: str, orbit: Any, *,
                    k_s: Optional[float] = None) -> Dict[str, Any]:
    """A design's highest stride speed under the limits: the row of :func:`flexspine.optimize.top_speed`.

    The continuation in speed (docs/top-speed.md) runs from the design's least-cost stride ``orbit``
    at ``speed``, and from the designed guess at 3.5 m/s only where that first bracket did not end at a
    binding limit (it is not ok, raised, or its failed speed had no orbit: ``failure`` "no orbit"); the
    row is the higher ``ok`` one (``start`` says which). Its value is a lower bound of the design's highest speed (a stride inside
    every limit exists there: ``top_speed_source`` "continuation"), with the bracket's failed speed
    and the limit that binds there (``top_speed_failed``, ``reason``). The actuated spine is continued
    on :func:`flexspine.stride.family.actuated_stride`'s harmonic law beside the rigid orbit (its start
    is the rigid trunk's orbit); the passive spine at the k_s of its least-cost stride when that had
    it fixed, else at eq. 21's law at each speed.

    Parameters
    ----------
    robot_id : int
        The robot's number (0: BQR3).
    robot : flexspine.Robot
        The robot, with limits.
    speed : float
        The least-cost stride's speed [m/s].
    design : str
        The trunk.
    orbit : orbit or None
        The least-cost stride's orbit (an optimum's ``StrideOrbit``; for the actuated spine the rigid
        trunk's), or None for the designed guess alone.
    k_s : float, optional
        The passive spine's fixed k_s [N m/rad].

    Returns
    -------
    dict
        A row with ``problem`` "top_speed": ``value`` and ``top_speed`` [m/s] (nan unless ok),
        ``top_speed_source``, ``top_speed_failed``, ``top_speed_failure``, ``reason``, ``start``,
        ``seconds``.

    Examples
    --------
    >>> row = top_speed_solve(0, Robot.bqr3(), 2.5, "rigid", None)        # doctest: +SKIP
    >>> row["problem"], row["top_speed_source"]                            # doctest: +SKIP
    ('top_speed', 'continuation')
    """
    from ..numerics.periodic import InfeasibleStep, PeriodicOrbitError
    from ..optimize.top_speed import top_speed

    t0 = time.perf_counter()
    tries: List[Tuple[str, Any]] = []
    starts = ([(f"the least-cost stride at {speed:g} m/s", orbit, float(speed))] if orbit is not None else [])
    starts.append(("the designed guess at 3.5 m/s", None, 3.5))
    for where, o, v0 in starts:
        if tries and _at_a_limit(tries[-1][1]):
            break           # the first bracket ends at a binding limit (or max_speed): no second start
        try:
            tries.append((where, top_speed(robot, design=design, start_speed=v0, orbit=o, k_s=k_s,
                                           options={"n_returns": 1})))
        except (ValueError, PeriodicOrbitError, InfeasibleStep) as exc:
            tries.append((where, str(exc)))
    good = [(w, t) for w, t in tries if not isinstance(t, str) and t.ok]
    row = _failed(robot_id, speed, design, "; ".join(f"from {w}: {t if isinstance(t, str) else (t.limit or t.reason)}"
                                                    for w, t in tries), problem="top_speed")
    row.update({"top_speed": math.nan, "top_speed_source": "", "top_speed_failed": math.nan, "top_speed_failure": ""})
    if good:
        where, top = max(good, key=lambda wt: wt[1].value)
        row.update({"ok": True, "converged": True, "feasible": True, "value": top.value, "top_speed": top.value,
                    "top_speed_source": top.source, "top_speed_failed": top.failed_speed,
                    "top_speed_failure": top.failure, "reason": top.limit or top.reason, "status": top.failure,
                    "k_s": math.nan if k_s is None else float(k_s), "k_s_mode": top.k_s})
        row["start"] = where
    else:
        row["start"] = "; ".join(w for w, _ in tries)
    row["seconds"] = time.perf_counter() - t0
    return row


def _section_bound(robot: Any, speed: float) -> Any:
    """The stride section's stored passive bound (:data:`flexspine.studies.stride_section.PASSIVE_STARTS`)
    made periodic at eq. 21's k_s, for BQR3 at a speed that has one (its map without the motor-aware
    swing, which the optimiser's exact Jacobian does not take); None for another robot or speed. Raises
    PeriodicOrbitError where the stored start does not converge."""
    from ..stride.family import k_s_law
    from ..stride.periodic import find_periodic_stride
    from ..stride.state import SectionState, StrideParams
    from .stride_section import PASSIVE_STARTS

    key = next((v for v in PASSIVE_STARTS if abs(float(v) - float(speed)) < 1e-9), None)
    if key is None or robot.replace(k_s=0.0) != Robot.bqr3():
        return None
    z, p, opts = PASSIVE_STARTS[key]
    opts = {k: v for k, v in opts.items() if k not in ("motor_margin", "clearance")}
    return find_periodic_stride(robot.replace(k_s=k_s_law(robot, speed)), float(speed), spine="passive",
                                guess=(SectionState.from_vector(z), StrideParams.from_vector(p)), n_returns=1, **opts)


def _passive_start(robot: Any, speed: float, warm: Any, warm_robot: Any, rigid_orbit: Any
                   ) -> Tuple[Any, str, bool, List[str]]:
    """The passive stride's start, by the ladder of :func:`stride_rows`: (orbit, where, whether it is a
    passive start of the ladder, notes on the rungs that gave none)."""
    from ..numerics.periodic import InfeasibleStep, PeriodicOrbitError
    from ..stride.family import k_s_law
    from ..stride.robot_path import robot_continuation

    notes: List[str] = []
    same = warm_robot is None or warm_robot == robot
    if warm is not None and same:
        return (WarmOrbit.from_json(warm) if isinstance(warm, dict) else warm), "the warm passive orbit", True, notes
    if same:
        try:
            bound = _section_bound(robot, speed)
        except (PeriodicOrbitError, InfeasibleStep) as exc:
            bound = None
            notes.append(f"the stored section bound: no orbit ({str(exc)[:120]})")
        if bound is not None:
            return bound, "the stored section bound at eq. 21's k_s", True, notes
    else:
        # another robot: robot 0's passive optimum at this speed, else robot 0's stored section bound,
        # carried to this robot along the straight path of the parameters (eq. 21's k_s on the way)
        sources: List[Tuple[str, Any]] = []
        if warm is not None:
            orbit = WarmOrbit.from_json(warm) if isinstance(warm, dict) else warm
            k_a = getattr(orbit, "k_s", None)
            sources.append(("robot 0's passive optimum", (orbit, warm_robot.replace(
                k_s=float(k_a) if k_a is not None else k_s_law(warm_robot, speed)))))
        else:
            notes.append("no passive optimum of robot 0 at this speed to continue (its case had none)")
        sources.append(("robot 0's stored section bound", None))
        for what, src in sources:
            try:
                if src is None:
                    bound = _section_bound(warm_robot, speed)
                    if bound is None:
                        break
                    src = (bound, warm_robot.replace(k_s=k_s_law(warm_robot, speed)))
                cont = robot_continuation(src[1], robot, src[0], speed, design="passive",
                                          jacobian=CONTINUATION_JACOBIAN)
                return cont, f"{what} continued to this robot (eq. 21's k_s)", True, notes
            except (PeriodicOrbitError, InfeasibleStep, ValueError) as exc:
                notes.append(f"the robot continuation of {what}: {str(exc)[:160]}")
    where = "this case's rigid optimum (phi_S = 0 at rest)" if rigid_orbit is not None else "the default orbit"
    return rigid_orbit, where, False, notes


def _passive_ladder(robot_id: int, robot: Any, speed: float, warm: Any, warm_robot: Any, rigid_orbit: Any, *,
                    grid: Sequence[float], starts: int, max_iter: int, seed: int, restarts: int) -> Any:
    """The passive stride's row (:func:`stride_rows`): from the ladder's start at eq. 21's k_s fixed,
    then k_s free from that optimum's orbit, then the fixed grid where neither is ``ok``. Returns
    (result, its fixed k_s or None, row, where) or, where no problem could start, the failed row."""
    from ..numerics.periodic import PeriodicOrbitError
    from ..stride.family import k_s_law

    start, where0, ladder, notes = _passive_start(robot, speed, warm, warm_robot, rigid_orbit)
    k21 = k_s_law(robot, speed)
    kw: Dict[str, Any] = dict(starts=starts, max_iter=max_iter, seed=seed, restarts=restarts)
    found: List[Tuple[Optional[OptimizationResult], Optional[float], str, str]] = []

    def attempt(orbit: Any, k: Optional[float], label: str, fallback: bool) -> Optional[OptimizationResult]:
        try:
            r, w = _stride_solve(robot, speed, "passive", orbit, k_s=k, fallback=fallback, **kw)
        except PeriodicOrbitError as exc:
            found.append((None, k, label, f"no orbit ({str(exc)[:100]})"))
            return None
        found.append((r, k, label, w))
        return r

    fixed = attempt(start, k21, f"k_s={k21:.4g} (eq. 21)", not ladder)
    nxt = fixed.detail.get("optimum_orbit") if fixed is not None and isinstance(fixed.detail, dict) else None
    if fixed is not None and fixed.converged and nxt is not None:
        attempt(nxt, None, "free", False)
    else:
        found.append((None, None, "free", "not tried (the eq. 21 solve did not converge)"))
    if not any(r is not None and r.ok for r, *_ in found):
        for k in grid:
            attempt(start, float(k), f"k_s={float(k):g}", True)
    tried = "; ".join([*notes, f"start: {where0}"] + [
        f"{label}: " + (note if r is None else f"{r.value:.5g}" + ("" if r.ok else f" (not ok: {r.infeasible_reason or r.status})"))
        for r, _, label, note in found])
    good = [f for f in found if f[0] is not None and f[0].ok]
    ran = [f for f in found if f[0] is not None]
    if not ran:
        row = _failed(robot_id, speed, "passive", f"no periodic passive orbit to start from: {tried}", problem="stride")
        row.update(passive_tried=tried, start=where0)
        return row
    res, k_fixed, _, where = min(good, key=lambda f: f[0].value) if good else ran[0]   # type: ignore[union-attr]
    assert res is not None
    row = _stride_row(robot_id, speed, res, robot)
    row["k_s_mode"] = "free" if k_fixed is None else "fixed"
    row["passive_tried"] = tried
    return res, k_fixed, row, f"{where0}, {where}"


def stride_rows(robot_id: int, robot: Any, speed: float, designs: Sequence[str], *,
                warm: Optional[Dict[str, Any]] = None, max_iter: int = 200, starts: int = 1,
                grid: Sequence[float] = STRIDE_GRID, top_speed: bool = False, seed: int = 0,
                actuated_path: Sequence[float] = ACTUATED_OFFSET_PATH, restarts: int = 0,
                warm_robot: Optional[Any] = None) -> List[Dict[str, Any]]:
    """The stride rows of one robot at one speed: per design the least cost of transport of a periodic
    stride under the limits (:func:`flexspine.optimize.optimize_stride`), and with ``top_speed`` the
    highest average speed the limits allow (:func:`top_speed_solve`: the continuation in speed of
    :func:`flexspine.optimize.top_speed` from that optimum and from the designed guess, a lower bound).

    The rigid trunk starts from ``warm["rigid"]`` (another robot's or speed's optimum) or the default
    orbit; an actuated spine from this case's rigid optimum (phi_S = 0 at rest), by the continuation
    in its law's offset box (:func:`actuated_stride`, ``actuated_path``; the row's ``start`` lists
    the steps). The passive spine starts from the first rung of a ladder that has an orbit: (a)
    ``warm["passive"]``, a passive optimum of this robot (at the next lower speed; its orbit carries its
    k_s); (b) else, for BQR3 at a speed of the stride section's stored passive bounds
    (:data:`flexspine.studies.stride_section.PASSIVE_STARTS`), that bound made periodic at eq. 21's
    k_s; (c) else, for another robot (``warm_robot`` given: the warm orbits are robot 0's), robot 0's
    passive optimum at this speed carried to this robot by
    :func:`flexspine.stride.robot_path.robot_continuation` (eq. 21's k_s along the path), and where
    that continuation stops, robot 0's stored section bound (rung b's orbit) carried the same way;
    else this case's rigid optimum (phi_S = 0 at rest). From that start the stride is solved at eq. 21's k_s
    fixed, then with k_s free from that optimum's orbit; the row is the better ``ok`` one
    (``k_s_mode`` "fixed" or "free"), and where neither is ``ok`` the best ``ok`` one of ``grid``'s
    fixed k_s; ``passive_tried`` lists the start and every attempt with its value or reason. A
    design the optimiser does not pose (its ``ValueError``) gives a row "not available" with the reason,
    never a value. Each converged row carries ``_orbit`` (:class:`WarmOrbit` JSON) for the next case.

    Parameters
    ----------
    robot_id : int
        The robot's number (0: BQR3).
    robot : flexspine.Robot
        The robot, with limits.
    speed : float
        Average speed [m/s] (0.5 .. 10).
    designs : sequence of str
        Designs; the rigid trunk is always solved.
    warm : dict, optional
        Design -> a :class:`WarmOrbit` JSON dict (or None).
    max_iter : int, optional
        IPOPT iterations per start.
    starts : int, optional
        Starts per problem (the warm orbit first).
    grid : sequence of float, optional
        Fixed k_s [N m/rad] of the passive fallback.
    top_speed : bool, optional
        Also each design's highest speed.
    seed : int, optional
        Seed of the perturbed starts.
    actuated_path : sequence of float, optional
        The actuated stride's intermediate offset bounds [rad] (:func:`actuated_stride`; empty: the
        optimiser's own box at once).
    restarts : int, optional
        Restarts of a stalled start (``optimize_stride(restarts=...)``: the finite-difference
        Hessian end game), per problem.
    warm_robot : flexspine.Robot, optional
        The robot whose optima the ``warm`` orbits are, where it is not this one (the study: robot 0):
        its passive optimum reaches this robot by the robot continuation (rung c).

    Returns
    -------
    list of dict
        Rows with ``problem`` "stride" (value: the cost of transport) and "top_speed" (value [m/s]).

    Examples
    --------
    >>> rows = stride_rows(0, Robot.bqr3(), 2.5, ["rigid", "actuated"])   # doctest: +SKIP
    >>> [(r["design"], r["ok"]) for r in rows]                             # doctest: +SKIP
    [('rigid', True), ('actuated', False)]
    """
    from ..numerics.periodic import PeriodicOrbitError

    warm = dict(warm or {})
    rows: List[Dict[str, Any]] = []
    best: Dict[str, Tuple[OptimizationResult, Optional[float]]] = {}
    for design in ("rigid",) + tuple(d for d in designs if d != "rigid"):
        t0 = time.perf_counter()
        try:
            if design == "passive":
                rigid_orbit = (_optimum_orbit(best["rigid"][0]) if "rigid" in best else None) or warm.get("rigid")
                out = _passive_ladder(robot_id, robot, speed, warm.get("passive"), warm_robot, rigid_orbit,
                                      grid=grid, starts=starts, max_iter=max_iter, seed=seed, restarts=restarts)
                if isinstance(out, dict):
                    out["seconds"] = time.perf_counter() - t0
                    rows.append(out)
                    continue
                res, k_fixed, row, where = out
            else:
                if design == "actuated":
                    # from a rigid orbit (phi_S = 0 at rest; a journalled orbit keeps no spine law), by the
                    # continuation in the law's offset box
                    w = (_optimum_orbit(best["rigid"][0]) if "rigid" in best else None) or warm.get("rigid")
                    res, where = actuated_stride(robot, speed, w, path=actuated_path, starts=starts,
                                                 max_iter=max_iter, seed=seed, restarts=restarts)
                    where = ("this case's rigid optimum" if "rigid" in best and best["rigid"][0].converged
                             else "warm rigid orbit" if w is not None else "default orbit") + ", " + where
                else:
                    res, where = _stride_solve(robot, speed, design, warm.get(design), starts=starts,
                                               max_iter=max_iter, seed=seed, restarts=restarts)
                row = _stride_row(robot_id, speed, res, robot)
                k_fixed = None
        except ValueError as exc:
            text = str(exc)
            # "not available" only where the optimiser refuses the design itself (its message opens
            # with "design"); any other refusal (a start the model cannot run) is that reason
            reason = f"{NOT_AVAILABLE}: {text}" if design == "actuated" and text.startswith("design") else text
            rows.append(_failed(robot_id, speed, design, reason, time.perf_counter() - t0, problem="stride"))
            continue
        except PeriodicOrbitError as exc:
            rows.append(_failed(robot_id, speed, design, f"no periodic orbit to start from: {exc}",
                                time.perf_counter() - t0, problem="stride"))
            continue
        row["start"] = where
        row["seconds"] = time.perf_counter() - t0
        rows.append(row)
        best[design] = (res, k_fixed)
    if top_speed:
        for design, (res, k_fixed) in best.items():
            # the continuation's actuated law goes beside the rigid orbit: it starts from the rigid optimum
            src = best.get("rigid", (None, None))[0] if design == "actuated" else res
            w = None
            if src is not None and src.converged:
                w = src.detail.get("optimum_orbit") if isinstance(src.detail, dict) else None
                w = w if w is not None else _optimum_orbit(src)
                w = WarmOrbit.from_json(w) if isinstance(w, dict) else w
            rows.append(top_speed_solve(robot_id, robot, speed, design, w, k_s=k_fixed))
    return rows


#: The study's backends: in this process, a pool of spawned processes, Dask.
BACKENDS = ("processes", "dask")


def _task(args: Tuple[Any, ...]) -> Tuple[int, float, List[Dict[str, Any]]]:
    """One (robot, speed) case in a worker: ``(robot_id, speed, rows)``."""
    robot_id, robot, speed, designs, options = args
    try:
        rows = solve_case(robot_id, robot, speed, designs, **options)
    except Exception as exc:  # noqa: BLE001 - a case that breaks is a row with its reason, the study goes on
        rows = [_failed(robot_id, speed, d, f"the case failed: {type(exc).__name__}: {exc}") for d in designs]
    return robot_id, speed, rows


def _journal_key(robot_id: int, speed: float) -> str:
    return f"{int(robot_id)}@{float(speed)!r}"


def read_journal(path: str, settings: Optional[Dict[str, Any]] = None) -> Tuple[Dict[str, List[Dict[str, Any]]], Dict[str, Any]]:
    """The cases a study has finished, from its journal (JSON lines: a settings line, then one line per case).

    Parameters
    ----------
    path : str
        The journal file (``compare_spines(journal=...)``, ``--journal``).
    settings : dict, optional
        The settings of the run that resumes: a journal written with other settings raises.

    Returns
    -------
    cases : dict of str to list of dict
        ``"robot_id@speed"`` -> the case's rows.
    settings : dict
        The journal's settings ({} for a missing or empty file).

    Raises
    ------
    ValueError
        A journal of other settings, or a line that is not JSON.

    Examples
    --------
    >>> import os, tempfile
    >>> read_journal(os.path.join(tempfile.mkdtemp(), "none.jsonl"))
    ({}, {})
    """
    import json

    cases: Dict[str, List[Dict[str, Any]]] = {}
    found: Dict[str, Any] = {}
    if not os.path.exists(path):
        return cases, found
    with open(path) as fh:
        for n, line in enumerate(fh, 1):
            line = line.strip()
            if not line:
                continue
            try:
                entry = json.loads(line)
            except ValueError:
                if n > 1:          # a last line cut by a killed run: the case is run again
                    continue
                raise ValueError(f"journal {path!r}: line {n} is not JSON") from None
            if "settings" in entry:
                found = entry["settings"]
                if settings is not None and found != settings:
                    raise ValueError(f"journal {path!r} was written with other settings ({found}); "
                                     f"give another --journal file or the same settings ({settings})")
                continue
            cases[_journal_key(entry["robot_id"], entry["speed"])] = entry["rows"]
    return cases, found


def table_from_journal(path: str) -> Any:
    """The study's table from a journal's finished cases (a run cut short, or a finished one).

    Parameters
    ----------
    path : str
        The journal file.

    Returns
    -------
    pandas.DataFrame

    Examples
    --------
    >>> import os, tempfile
    >>> len(table_from_journal(os.path.join(tempfile.mkdtemp(), "none.jsonl")))
    0
    """

    cases, _ = read_journal(path)
    rows = [r for key in sorted(cases, key=lambda k: (int(k.split("@")[0]), float(k.split("@")[1]))) for r in cases[key]]
    return _table(rows)


class _Log:
    """One line per finished case: counts, the case's time, elapsed and remaining time."""

    def __init__(self, total: int, done: int, stream: Any) -> None:
        self.total, self.done, self.new, self.stream = total, done, 0, stream
        self.t0 = time.perf_counter()

    def __call__(self, robot_id: int, speed: float, rows: List[Dict[str, Any]]) -> None:
        self.done += 1
        self.new += 1
        if self.stream is None:
            return
        el = time.perf_counter() - self.t0
        eta = el / self.new * (self.total - self.done)
        ok = ",".join(f"{r['design']}{'+' if r.get('ok') else '-'}" for r in rows)
        secs = sum(float(r.get("seconds", 0.0) or 0.0) for r in rows if r.get("seconds") == r.get("seconds"))
        self.stream.write(f"[{self.done}/{self.total}] robot {robot_id} {speed:g} m/s: {ok} ({secs:.1f} s); "
                          f"elapsed {el:.0f} s, eta {eta:.0f} s\n")
        self.stream.flush()


def compare_spines(speeds: Sequence[float] = SPEEDS, designs: Sequence[str] = DESIGNS, *, robots: int = 1,
                   seed: int = 0, starts: int = 3, workers: int = 1, stride: bool = False, max_iter: int = 300,
                   base: Optional[Any] = None, passive_free: bool = True,
                   passive_grid: Sequence[float] = PASSIVE_GRID, flex_starts: Optional[int] = None,
                   gradient: str = "exact", backend: str = "processes", scheduler: Optional[str] = None,
                   journal: Optional[str] = None, log: Any = None, steps: int = DEFAULT_STEPS,
                   takeoff: bool = True, stride_max_iter: int = 200, stride_starts: int = 1,
                   stride_grid: Sequence[float] = STRIDE_GRID, top_speed: bool = True,
                   actuated_path: Sequence[float] = ACTUATED_OFFSET_PATH, stride_restarts: int = 0) -> Any:
    """The study's table: one row per robot, speed, design and problem (module docstring).

    Each (robot, speed) is one case (:func:`solve_case`): the cases run in parallel on
    ``workers`` spawned processes (``backend="processes"``; each dies with this process) or
    on Dask (``backend="dask"``: a ``LocalCluster`` of ``workers`` processes, or the
    cluster at ``scheduler``).

    The stride problems warm-start one another: BQR3 (robot 0) at each speed from its optimum at
    the next lower speed (the lowest from ``optimize_stride``'s default orbit), every other robot
    from BQR3's optimum at the same speed (the passive one carried to it by the robot continuation,
    :func:`stride_rows`); a case starts once the case it starts from has finished (the other robots
    robot by robot, so a study cut short holds whole robots).

    Parameters
    ----------
    speeds : sequence of float
        Table 5 speeds [m/s] (default all four).
    designs : sequence of str
        Designs (default rigid, passive, actuated); the rigid trunk is always solved (the
        reference of the differences and the start of the flexible designs).
    robots : int
        Number of robots: BQR3 and ``robots - 1`` random ones (:func:`random_robots`).
    seed : int
        Seed of the random robots and of the perturbed starts.
    starts : int
        Starts of the rigid problem (>= 3 for the agreement check).
    workers : int
        Processes; 1 with the process backend: in this process.
    stride : bool
        Also the least-cost periodic stride per speed and design.
    max_iter : int
        IPOPT's iteration limit per start.
    base : flexspine.Robot, optional
        The robot drawn around (default BQR3).
    passive_free, passive_grid : bool, sequence of float
        How the passive spine is solved (:func:`solve_case`).
    flex_starts : int, optional
        Starts of each flexible problem, the rigid optimum first (default ``starts``).
    gradient : "exact" or "central"
        The take-off's gradient source (:data:`flexspine.optimize.takeoff.GRADIENTS`).
    backend : {"processes", "dask"}
        Where the cases run.
    scheduler : str, optional
        A Dask scheduler's address (``tcp://host:8786``; ``backend="dask"`` only).
    journal : str, optional
        A JSON-lines file: each finished case is appended, and the cases it holds already
        (written with the same settings) are not run again.
    log : file-like, optional
        One line per finished case (counts, time, remaining time).
    steps : int
        RK4 steps per take-off (50 .. 20000; default :data:`flexspine.optimize.takeoff.DEFAULT_STEPS`).
    takeoff : bool
        Solve the take-off problems (False with ``stride=True``: the stride rows alone; the speeds
        then need not be Table 5 speeds).
    stride_max_iter, stride_starts, stride_grid : int, int, sequence of float
        IPOPT iterations and starts per stride problem; the passive stride's fixed k_s where the
        free-k_s problem is not ok (:func:`stride_rows`).
    top_speed : bool
        With ``stride``: each design's highest speed (:func:`top_speed_solve`), from its least-cost
        stride at the highest of ``speeds``.
    actuated_path : sequence of float
        With ``stride``: the actuated stride's intermediate offset bounds [rad]
        (:func:`actuated_stride`; default :data:`ACTUATED_OFFSET_PATH`).
    stride_restarts : int
        With ``stride``: restarts of a stalled stride start (``optimize_stride(restarts=...)``).


    Returns
    -------
    pandas.DataFrame

    Raises
    ------
    ValueError
        A speed that is not a Table 5 speed, an unknown design, bad counts, an unknown
        backend, a journal of other settings.

    Examples
    --------
    >>> table = compare_spines([2.5], ["rigid", "actuated"], starts=1)     # doctest: +SKIP
    >>> sorted(table["design"])                                           # doctest: +SKIP
    ['actuated', 'rigid']
    """
    import json


    speeds = [float(v) for v in speeds]
    if not takeoff and not stride:
        raise ValueError("takeoff=False needs stride=True: there is no problem to solve")
    for v in speeds:
        if takeoff:
            _case(v)
        elif not (math.isfinite(v) and 0.5 <= v <= 10.0):
            raise ValueError(f"speeds: a stride's speed must lie in 0.5 .. 10 m/s, got {v:g}")
    speeds = sorted(set(speeds)) if stride else speeds
    designs = list(designs)
    for d in designs:
        if d not in DESIGNS:
            raise ValueError(f"designs: {d!r} is not one of {DESIGNS}")
    if not designs or not speeds:
        raise ValueError("speeds and designs must not be empty")
    for name, value, low in (("workers", workers, 1), ("starts", starts, 1), ("max_iter", max_iter, 1), ("steps", steps, 50),
                             ("flex_starts", 1 if flex_starts is None else flex_starts, 1),
                             ("stride_max_iter", stride_max_iter, 1), ("stride_starts", stride_starts, 1),
                             ("stride_restarts", stride_restarts, 0)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
            raise ValueError(f"{name} must be an int >= {low}, got {value!r}")
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if scheduler is not None and backend != "dask":
        raise ValueError("scheduler needs backend='dask'")
    from ..optimize.takeoff import GRADIENTS

    if gradient not in GRADIENTS:
        raise ValueError(f"gradient must be one of {GRADIENTS}, got {gradient!r}")
    bots = random_robots(robots, seed=seed, base=base)
    options: Dict[str, Any] = {"starts": int(starts), "flex_starts": None if flex_starts is None else int(flex_starts),
               "seed": int(seed), "stride": bool(stride), "max_iter": int(max_iter),
               "passive_free": bool(passive_free), "passive_grid": tuple(float(k) for k in passive_grid),
               "gradient": gradient, "steps": int(steps)}
    if not takeoff:
        options["takeoff"] = False
    if stride:
        for k in stride_grid:
            if not (isinstance(k, (int, float, np.floating)) and math.isfinite(float(k)) and float(k) > 0.0):
                raise ValueError(f"stride_grid: each k_s must be a positive finite stiffness [N m/rad], got {k!r}")
        from ..optimize.stride import SPINE_LAW_BOUNDS

        full = float(SPINE_LAW_BOUNDS["spine_offset"])
        for b in actuated_path:
            if isinstance(b, bool) or not isinstance(b, (int, float, np.floating)) or not 0.0 < float(b) < full:
                raise ValueError(f"actuated_path: each offset bound must lie in (0, {full:.4g}) rad, got {b!r}")
        options.update(stride_max_iter=int(stride_max_iter), stride_starts=int(stride_starts),
                       stride_grid=tuple(float(k) for k in stride_grid), top_speed=bool(top_speed))
        if "actuated" in designs:
            options["actuated_path"] = tuple(sorted(float(b) for b in actuated_path))
        if stride_restarts:
            options["stride_restarts"] = int(stride_restarts)
    settings = {"robots": int(robots), "base": bots[0].to_dict(), "speeds": speeds, "designs": designs,
                **{k: list(v) if isinstance(v, tuple) else v for k, v in options.items()}}
    done: Dict[str, List[Dict[str, Any]]] = {}
    if journal is not None:
        done, found = read_journal(journal, settings)
        with open(journal, "a+") as fh:
            if fh.tell() > 0:
                fh.seek(fh.tell() - 1)
                if fh.read(1) != "\n":
                    fh.write("\n")             # a line torn by a killed run stays apart from the next
            if not found:
                fh.write(json.dumps({"settings": settings}) + "\n")
    results: Dict[str, List[Dict[str, Any]]] = dict(done)
    report = _Log(len(bots) * len(speeds), len(done), log)

    def finish(robot_id: int, speed: float, rows: List[Dict[str, Any]]) -> None:
        results[_journal_key(robot_id, speed)] = rows
        if journal is not None:
            with open(journal, "a") as fh:
                fh.write(json.dumps({"robot_id": robot_id, "speed": speed, "rows": rows}, default=_jsonable) + "\n")
        report(robot_id, speed, rows)

    def prepare(t: Tuple[Any, ...]) -> None:
        # the warm starts are read when the case starts: its source case has finished by then
        if stride:
            t[4]["stride_warm"] = _warm_from(results, t[0], t[2], speeds)
            if t[0] != 0:           # robot 0's optima at this speed: its passive one is continued across robots
                t[4]["stride_warm_robot"] = bots[0]

    def ready(t: Tuple[Any, ...]) -> bool:
        source = _warm_source(t[0], t[2], speeds) if stride else None
        return source is None or source in results

    waves = _waves(len(bots), speeds, stride)
    order = [c for w in waves for c in w]
    tasks = [(i, bots[i], s, designs, dict(options, **({"top_speed": bool(top_speed) and s == speeds[-1]}
                                                       if stride else {})))
             for i, s in order if _journal_key(i, s) not in done]
    if backend == "dask":
        for wave in waves:                 # Dask: wave by wave
            keys = set(wave)
            batch = [t for t in tasks if (t[0], t[2]) in keys]
            for t in batch:
                prepare(t)
            if batch:
                _run_dask(batch, finish, workers, scheduler)
    elif workers == 1 or len(tasks) <= 1:
        for t in tasks:
            prepare(t)
            finish(*_task(t))
    else:
        _run_pool(tasks, finish, workers, ready=ready, prepare=prepare)
    rows = [r for i in range(len(bots)) for s in speeds for r in results.get(_journal_key(i, s), [])]
    return _table(rows)


def _table(rows: List[Dict[str, Any]]) -> Any:
    """The study's DataFrame from its rows (the warm-start orbits, keys starting with ``_``, left out)."""
    import pandas as pd

    return pd.DataFrame([{k: v for k, v in r.items() if not k.startswith("_")} for r in rows])


def _waves(n_robots: int, speeds: Sequence[float], stride: bool) -> List[List[Tuple[int, float]]]:
    """The cases in the order their warm starts need: without strides one wave; with them, BQR3 at
    each speed in turn (each from the last), then every other robot at every speed, robot by robot
    (a study cut short holds whole robots)."""
    cases = [(i, float(s)) for i in range(n_robots) for s in speeds]
    if not stride:
        return [cases]
    waves: List[List[Tuple[int, float]]] = [[(0, float(s))] for s in speeds]
    rest = [c for c in cases if c[0] != 0]
    return waves + ([rest] if rest else [])


def _warm_source(robot_id: int, speed: float, speeds: Sequence[float]) -> Optional[str]:
    """The journal key of the case whose optima start a stride case: BQR3's at the next lower speed
    (robot 0; None at the lowest) or at the same speed (the others)."""
    k = list(speeds).index(speed)
    if robot_id == 0:
        return None if k == 0 else _journal_key(0, speeds[k - 1])
    return _journal_key(0, speed)


def _warm_from(results: Dict[str, List[Dict[str, Any]]], robot_id: int, speed: float,
               speeds: Sequence[float]) -> Dict[str, Any]:
    """Per design the warm-start orbit of a stride case (:func:`_warm_source`); {} where there is none."""
    source = _warm_source(robot_id, speed, speeds)
    if source is None:
        return {}
    return {r["design"]: r["_orbit"] for r in results.get(source, [])
            if r.get("problem") == "stride" and r.get("_orbit")}


def _jsonable(value: Any) -> Any:
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, np.bool_):
        return bool(value)
    return str(value)


def _next_ready(queue: List[Tuple[Any, ...]], ready: Any) -> Optional[int]:
    """The index of the first case of ``queue`` whose warm start is ready (None: none is)."""
    for n, t in enumerate(queue):
        if ready is None or ready(t):
            return n
    return None


def _run_pool(tasks: List[Tuple[Any, ...]], finish: Any, workers: int, *, ready: Any = None,
              prepare: Any = None) -> None:
    """The cases on spawned processes that die with this one (the sweep's pool initializer); a case
    whose worker dies is run once more alone, then given its reason. A case starts once ``ready(case)``
    (its warm start's case has finished; the first in order when nothing runs), after ``prepare(case)``."""
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    from ..sweep.runner import _spawn_environ, _worker_init

    ctx = multiprocessing.get_context("spawn")
    pending = list(tasks)
    attempts = {id(t): 0 for t in tasks}
    while pending:
        suspects = [t for t in pending if attempts[id(t)] > 0]
        batch, size = (suspects[:1], 1) if suspects else (list(pending), int(workers))
        with _spawn_environ():
            pool = ProcessPoolExecutor(max_workers=size, mp_context=ctx, initializer=_worker_init,
                                       initargs=(os.getpid(),))
        try:
            queue, broken = list(batch), False
            running: Dict[Any, Tuple[Any, ...]] = {}
            while (queue or running) and not broken:
                while queue and len(running) < 2 * size:
                    n = _next_ready(queue, ready)
                    if n is None and running:
                        break                       # wait for a running case to finish
                    t = queue.pop(0 if n is None else n)
                    if prepare is not None:
                        prepare(t)
                    running[pool.submit(_task, t)] = t
                finished, _ = wait(list(running), return_when=FIRST_COMPLETED)
                for fut in finished:
                    t = running.pop(fut)
                    try:
                        out = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        attempts[id(t)] += 1
                        continue
                    finish(*out)
                    pending.remove(t)
            if broken:
                for fut, t in running.items():
                    fut.cancel()
                    attempts[id(t)] += 1
        except BaseException:
            # interrupted or terminated: no new case starts, and the running ones are stopped here
            # (the executor's exit hook would otherwise wait for each running case to finish)
            workers_now = list((getattr(pool, "_processes", None) or {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            for proc in workers_now:
                proc.terminate()
            for proc in workers_now:
                proc.join(timeout=10)
            # a worker the executor started while it was shut down (not in the first list)
            late = [p for p in list((getattr(pool, "_processes", None) or {}).values()) if p not in workers_now]
            for proc in late:
                proc.terminate()
            for proc in late:
                proc.join(timeout=10)
            raise
        pool.shutdown(wait=True)
        for t in list(pending):
            if attempts[id(t)] >= 2:
                finish(t[0], t[2], [_failed(t[0], t[2], d, f"worker process died {attempts[id(t)]} times on this case")
                                    for d in t[3]])
                pending.remove(t)


def _run_dask(tasks: List[Tuple[Any, ...]], finish: Any, workers: int, scheduler: Optional[str]) -> None:
    """The cases on Dask: a LocalCluster of ``workers`` single-threaded processes, or the cluster at ``scheduler``."""
    from .._extras import require

    require("distributed", "sweep", user="flexspine compare-spines")
    import dask
    from distributed import Client, LocalCluster, as_completed
    from distributed.scheduler import KilledWorker

    from ..sweep.runner import WORKER_DASK_CONFIG, WORKER_ENV, _spawn_environ

    own: List[Any] = []
    if scheduler:
        client = Client(scheduler)
    else:
        with dask.config.set(WORKER_DASK_CONFIG), _spawn_environ():
            cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                                   dashboard_address=":0", env=dict(WORKER_ENV), silence_logs=40)
        own.append(cluster)
        client = Client(cluster)
    own.insert(0, client)
    try:
        n = max(1, len(client.scheduler_info().get("workers", {})) or int(workers))
        queue = list(tasks)
        futures = as_completed()
        keys: Dict[Any, Tuple[Any, ...]] = {}

        def submit(t: Tuple[Any, ...]) -> None:
            fut = client.submit(_task, t, pure=False, key=f"flexspine-case-{t[0]}-{t[2]}-{os.getpid()}-{time.monotonic_ns()}")
            keys[fut.key] = t
            futures.add(fut)

        for _ in range(min(2 * n, len(queue))):
            submit(queue.pop(0))
        for fut in futures:
            t = keys.pop(fut.key)
            try:
                out = fut.result()
            except KilledWorker as err:
                out = (t[0], t[2], [_failed(t[0], t[2], d, f"the Dask worker died on this case: {err}") for d in t[3]])
            finish(*out)
            fut.release()
            if queue:
                submit(queue.pop(0))
    finally:
        for obj in own:
            obj.close()


# ----------------------------------------------------------------------------- statistics
def bootstrap_mean_ci(values: Any, *, level: float = 0.95, resamples: int = BOOTSTRAP,
                      seed: int = 0) -> Tuple[float, float, float]:
    """(mean, lower, upper): the percentile-bootstrap confidence interval of the mean.

    Parameters
    ----------
    values : array_like
        The sample (non-finite entries are left out).
    level : float, optional
        Confidence level (default 0.95).
    resamples : int, optional
        Bootstrap resamples.
    seed : int, optional
        Seed of the resampling.

    Returns
    -------
    mean, lower, upper : float
        nan for an empty sample; all three the value for a sample of one.

    Examples
    --------
    >>> m, lo, hi = bootstrap_mean_ci([1.0, 2.0, 3.0, 4.0])
    >>> m, lo <= m <= hi
    (2.5, True)
    >>> bootstrap_mean_ci([0.7])
    (0.7, 0.7, 0.7)
    """
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan, math.nan, math.nan
    if x.size == 1:
        return float(x[0]), float(x[0]), float(x[0])
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(int(resamples), x.size))].mean(axis=1)
    a = (1.0 - level) / 2.0
    return float(x.mean()), float(np.quantile(means, a)), float(np.quantile(means, 1.0 - a))


def paired_differences(table: Any, *, seed: int = 0) -> Any:
    """Per problem, speed and flexible design: the paired difference to the rigid trunk over the
    robots where both are ``ok`` (mean, 95 % bootstrap CI, P(better), counts).

    ``difference = value_flexible - value_rigid`` (flight distance [m]: larger is better; cost of
    transport: smaller is better), ``relative`` the same over the rigid value.

    Parameters
    ----------
    table : pandas.DataFrame
        The study's table (:func:`compare_spines`).
    seed : int, optional
        Seed of the bootstrap.

    Returns
    -------
    pandas.DataFrame
        Columns ``problem, speed, design, pairs, excluded, mean_difference, ci_low, ci_high,
        mean_relative, relative_ci_low, relative_ci_high, p_better``.

    Examples
    --------
    >>> import pandas as pd
    >>> t = pd.DataFrame({"problem": "takeoff", "speed": 2.5, "robot_id": [0, 0, 1, 1],
    ...                   "design": ["rigid", "actuated"] * 2, "value": [1.0, 1.5, 1.2, 1.6], "ok": True})
    >>> d = paired_differences(t)
    >>> int(d.loc[0, "pairs"]), round(float(d.loc[0, "mean_difference"]), 3), float(d.loc[0, "p_better"])
    (2, 0.45, 1.0)
    """
    import pandas as pd

    out: List[Dict[str, Any]] = []
    if table is None or len(table) == 0:
        return pd.DataFrame(out)
    for (problem, speed), grp in table.groupby(["problem", "speed"]):
        sign = -1.0 if problem == "stride" else 1.0
        rig = grp[grp["design"] == "rigid"].set_index("robot_id")
        for design in sorted(set(grp["design"]) - {"rigid"}):
            flex = grp[grp["design"] == design].set_index("robot_id")
            both = [i for i in flex.index if i in rig.index and bool(flex.at[i, "ok"]) and bool(rig.at[i, "ok"])]
            d = np.array([float(flex.at[i, "value"]) - float(rig.at[i, "value"]) for i in both])
            rel = np.array([float(flex.at[i, "value"]) / float(rig.at[i, "value"]) - 1.0 for i in both])
            m, lo, hi = bootstrap_mean_ci(d, seed=seed)
            mr, lor, hir = bootstrap_mean_ci(rel, seed=seed)
            out.append({"problem": problem, "speed": speed, "design": design, "pairs": len(both),
                        "excluded": int(len(set(flex.index) | set(rig.index)) - len(both)),
                        "mean_difference": m, "ci_low": lo, "ci_high": hi, "mean_relative": mr,
                        "relative_ci_low": lor, "relative_ci_high": hir,
                        "p_better": float(np.mean(sign * d > 0.0)) if d.size else math.nan})
    return pd.DataFrame(out)


# ----------------------------------------------------------------------------- claims
def equal_limits_verdicts(table: Any, *, speeds_high: float = 4.5) -> Dict[str, Tuple[str, str]]:
    """The paper's claims tested on the equal-limits optima: claim id -> (verdict, evidence).

    Verdicts as :data:`flexspine.studies.claims.VERDICTS`. On optima each design has one
    motion (and one spine angle), so the claims about trends in |phi_s0| are "not testable";
    the claims comparing a flexible spine with the rigid trunk are tested on the take-off's
    longest flights (BQR3, robot 0; every ``ok`` pair): 4.1a (touch-down CoM lower), 4.1d
    (apex higher), 4.1f (high speed: flight distance larger), 4.2b (low speed: lift-off v_x
    larger), 4.3d (peak ground force larger).

    Parameters
    ----------
    table : pandas.DataFrame
        The study's table (:func:`compare_spines`).
    speeds_high : float, optional
        Speeds at and above this are "high" [m/s] (the claims table's 4.5).

    Returns
    -------
    dict of str to (str, str)
        Every claim id of :data:`flexspine.studies.claims.CLAIMS` -> (verdict, evidence).

    Examples
    --------
    >>> import pandas as pd
    >>> t = pd.DataFrame({"problem": "takeoff", "robot_id": 0, "speed": 7.0, "design": ["rigid", "actuated"],
    ...                   "ok": True, "flight_distance": [2.0, 2.4], "y_G_ST": 0.5, "apex_G": 0.7,
    ...                   "v_GLOx": 7.0, "peak_force": 1000.0})
    >>> equal_limits_verdicts(t)["4.1f"][0]
    'borne out'
    """
    from .claims import CLAIMS

    t = table[(table["problem"] == "takeoff") & (table["robot_id"] == 0)] if len(table) else table
    tests = {"4.1a": ("y_G_ST", -1.0, None), "4.1d": ("apex_G", +1.0, None),
             "4.1f": ("flight_distance", +1.0, "high"), "4.2b": ("v_GLOx", +1.0, "low"),
             "4.3d": ("peak_force", +1.0, None)}
    out: Dict[str, Tuple[str, str]] = {}
    for claim in CLAIMS:
        cid = claim[0]
        if cid not in tests:
            out[cid] = ("not testable", "a trend in |phi_s0|: each design's optimum has one spine angle")
            continue
        key, sign, which = tests[cid]
        holds: List[bool] = []
        notes: List[str] = []
        for speed, grp in t.groupby("speed") if len(t) else []:
            if which == "high" and speed < speeds_high or which == "low" and speed >= speeds_high:
                continue
            rig = grp[(grp["design"] == "rigid") & grp["ok"].astype(bool)]
            if rig.empty or key not in grp:
                continue
            r = float(rig.iloc[0][key])
            for _, row in grp[(grp["design"] != "rigid") & grp["ok"].astype(bool)].iterrows():
                holds.append(bool(sign * (float(row[key]) - r) > 0.0))
                notes.append(f"{speed:g} m/s {row['design']}: {float(row[key]):.4g} vs rigid {r:.4g}")
        if not holds:
            out[cid] = ("not testable", "no feasible optimum pair")
        else:
            verdict = "borne out" if all(holds) else "not borne out" if not any(holds) else "mixed"
            out[cid] = (verdict, "; ".join(notes))
    return out


# ----------------------------------------------------------------------------- outputs
def plain_answer(table: Any, *, seed: int = 0) -> str:
    """A plain answer to "does a flexible spine help the flight phase", with the numbers and conditions.

    Parameters
    ----------
    table : pandas.DataFrame
        The study's table (:func:`compare_spines`, or its ``results.parquet``).
    seed : int
        Seed of the bootstrap (:func:`paired_differences`).

    Returns
    -------
    str
        One Markdown paragraph (the opening of the study's summary) on the take-off; with stride
        rows, a second one on the strides (:func:`stride_answer`); a table of stride rows alone
        gives that one only.

    Examples
    --------
    >>> import pandas as pd
    >>> t = pd.DataFrame({"problem": "takeoff", "speed": 2.5, "robot_id": 0,
    ...                   "design": ["rigid", "actuated"], "value": [1.0, 1.5], "ok": True})
    >>> plain_answer(t).startswith("**Does a flexible spine help the flight phase?**")
    True
    """
    problems = _problems(table)
    parts = []
    if "takeoff" in problems or "stride" not in problems:
        parts.append(_answer(table, paired_differences(table, seed=seed)))
    if "stride" in problems:
        parts.append(stride_answer(table, seed=seed))
    return "\n\n".join(parts)


def _answer(table: Any, diffs: Any) -> str:
    """The summary's opening: a plain answer with the numbers and the conditions."""
    tk = diffs[(diffs["problem"] == "takeoff") & (diffs["pairs"] > 0)] if len(diffs) else diffs
    if len(tk) == 0:
        return ("**Does a flexible spine help the flight phase?** Not answerable from this run: no flexible design "
                "and rigid trunk both reached a feasible, converged optimum.")
    parts = []
    for design in sorted(set(tk["design"])):
        d = tk[tk["design"] == design]
        better = [f"{r.speed:g} m/s: {100 * r.mean_relative:+.1f} % (CI {100 * r.relative_ci_low:+.1f} .. "
                  f"{100 * r.relative_ci_high:+.1f} %, P(better) {r.p_better:.2f}, {r.pairs} robots)"
                  for r in d.itertuples()]
        parts.append(f"The {design} spine's longest flight against the rigid trunk's: " + "; ".join(better))
    helps = tk["mean_relative"] > 0.0
    lead = ("yes, under these limits" if bool(helps.all()) else "no, not under these limits" if not bool(helps.any())
            else "it depends on the design and the speed")
    n_ok = int(table["ok"].astype(bool).sum())
    take = table[table["problem"] == "takeoff"]
    alone = []
    for speed, grp in take.groupby("speed"):
        ok = sorted(set(grp[grp["ok"].astype(bool)]["design"]))
        if "rigid" not in ok:
            alone.append(f"at {speed:g} m/s the rigid trunk has no feasible take-off"
                         + (f", the {' and '.join(ok)} design{'s' if len(ok) > 1 else ''} {'do' if len(ok) > 1 else 'does'}"
                            if ok else ", nor does any design"))
    if alone:
        parts.append("; ".join(alone).capitalize() + " (no pair: these speeds enter no difference)")
    return (f"**Does a flexible spine help the flight phase?** For the take-off's longest flight from a touch-down "
            f"of equal total energy, each design with its own best motion under BQR3's limits (MIT Cheetah 3 "
            f"motors, mu = 0.8, joint ranges; docs/limits.md): {lead}. " + ". ".join(parts) + ". "
            f"{n_ok} of {len(table)} problems reached a converged, re-simulated, feasible optimum; the others are "
            "listed below and excluded.")


def write_outputs(table: Any, out: str, *, seed: int = 0, dpi: int = 120, note: str = "") -> List[str]:
    """Write results.csv (+ .parquet), differences.csv, summary.md and the figures into ``out``
    (replaced whole or not at all).

    Parameters
    ----------
    table : pandas.DataFrame
        The study's table (:func:`compare_spines`).
    out : str
        Output folder.
    seed : int, optional
        Seed of the bootstrap.
    dpi : int, optional
        Figure resolution.
    note : str, optional
        A paragraph for the summary after its opening (how the run was made, where it stopped).

    Returns
    -------
    list of str
        The files written.

    Examples
    --------
    >>> import os, tempfile, pandas as pd
    >>> t = pd.DataFrame({"problem": "takeoff", "robot_id": 0, "speed": 2.5, "design": ["rigid", "actuated"],
    ...                   "ok": True, "value": [1.0, 1.2], "flight_distance": [1.0, 1.2], "reason": ""})
    >>> "summary.md" in write_outputs(t, os.path.join(tempfile.mkdtemp(), "out"))
    True
    """
    from .._atomic import atomic_output_dir

    diffs = paired_differences(table, seed=seed)
    written: List[str] = []
    with atomic_output_dir(out, what="flexspine compare-spines") as tmp:
        table.to_csv(os.path.join(tmp, "results.csv"), index=False)
        written.append("results.csv")
        try:
            table.to_parquet(os.path.join(tmp, "results.parquet"), index=False)
            written.append("results.parquet")
        except (ImportError, ValueError):
            pass
        diffs.to_csv(os.path.join(tmp, "differences.csv"), index=False)
        written.append("differences.csv")
        written += _figures(table, tmp, dpi=dpi, seed=seed)
        with open(os.path.join(tmp, "summary.md"), "w") as fh:
            fh.write(_summary(table, diffs, note))
        written.append("summary.md")
    return written


def _starts_note(table: Any) -> str:
    """The starts solved per problem, from the table's ``starts`` column (the flexible designs' first
    start is the rigid optimum)."""
    if "starts" not in table or not len(table):
        return "the starts of each problem as run"
    parts = []
    for label, sub in (("rigid trunk", table[table["design"] == "rigid"]),
                       ("each flexible design", table[table["design"] != "rigid"])):
        n = sub["starts"].dropna().astype(int) if len(sub) else sub
        if len(n):
            lo, hi = int(n.min()), int(n.max())
            parts.append(f"{label} {lo if lo == hi else f'{lo}-{hi}'} start{'s' if hi > 1 else ''}")
    return ("starts per problem: " + ", ".join(parts) + " (a flexible design's first start is the rigid optimum; "
            "a second one only where that did not converge)") if parts else "the starts of each problem as run"


def _problems(table: Any) -> set:
    return set(table["problem"]) if len(table) and "problem" in table else set()


def stride_answer(table: Any, *, seed: int = 0) -> str:
    """The stride rows in plain words: per speed each design's least cost of transport (mean over the
    robots where it is ok, 95 % bootstrap interval), the paired difference to the rigid trunk, the
    passive spine's optimal k_s, each design's highest speed, and the designs not available.

    Parameters
    ----------
    table : pandas.DataFrame
        The study's table.
    seed : int
        Seed of the bootstrap.

    Returns
    -------
    str
        One Markdown paragraph ("" without stride rows).

    Examples
    --------
    >>> import pandas as pd
    >>> t = pd.DataFrame({"problem": "stride", "speed": 2.5, "robot_id": 0, "design": ["rigid", "passive"],
    ...                   "value": [0.14, 0.15], "ok": True, "k_s": [float("nan"), 500.0]})
    >>> stride_answer(t).startswith("**Periodic strides under equal limits.**")
    True
    """
    from .compare_plots import design_bands

    if "stride" not in _problems(table):
        return ""
    diffs = paired_differences(table, seed=seed)
    bands = design_bands(table, "stride", seed=seed)
    parts = []
    for speed, grp in bands.groupby("speed"):
        each = [f"{r.design} {r.mean:.4g} (CI {r.low:.4g} .. {r.high:.4g}, {r.robots} robot{'s' if r.robots != 1 else ''})"
                for r in grp.itertuples() if r.robots > 0]
        d = diffs[(diffs["problem"] == "stride") & (diffs["speed"] == speed)] if len(diffs) else diffs
        pair = [(f"{r.design} against rigid {100 * r.mean_relative:+.1f} % (CI {100 * r.relative_ci_low:+.1f} .. "
                 f"{100 * r.relative_ci_high:+.1f} %, P(cheaper) {r.p_better:.2f}, {r.pairs} pair{'s' if r.pairs != 1 else ''}"
                 + (f", {r.excluded} excluded" if r.excluded else "") + ")") if r.pairs
                else f"{r.design} against rigid: no pair (no robot with both strides ok)" for r in d.itertuples()]
        parts.append(f"{speed:g} m/s: " + ("; ".join(each) if each else "no ok stride") + (". " + "; ".join(pair) if pair else ""))
    text = ("**Periodic strides under equal limits.** The least cost of transport of a periodic stride, each design "
            "with its own best stride parameters: " + ". ".join(parts) + ".")
    pas = table[(table["problem"] == "stride") & (table["design"] == "passive") & table["ok"].astype(bool)]
    if len(pas) and "k_s" in pas:
        med = pas.groupby("speed")["k_s"].median()
        modes = pas["k_s_mode"].value_counts().to_dict() if "k_s_mode" in pas else {}
        text += (" The passive spine's least-cost k_s (median over robots): "
                 + ", ".join(f"{v:g} m/s {k:.3g} N m/rad" for v, k in med.items())
                 + (f" ({', '.join(f'{n} {m}' for m, n in sorted(modes.items()))})" if modes else "") + ".")
    top = design_bands(table, "top_speed", seed=seed)
    top = top[top["robots"] > 0]
    if len(top):
        lower = ("top_speed_source" not in table or not (table[table["problem"] == "top_speed"]["top_speed_source"]
                                                          .astype(str) == "optimisation").any())
        text += (" The highest speed of a periodic stride the limits allow"
                 + (" (at least: a continuation in speed found strides inside every limit up to it)" if lower else "")
                 + ": " + "; ".join(f"{r.design} {r.mean:.4g} m/s (CI {r.low:.4g} .. {r.high:.4g}, {r.robots} robots)"
                             for r in top.itertuples()) + ".")
        dt = diffs[(diffs["problem"] == "top_speed") & (diffs["pairs"] > 0)] if len(diffs) else diffs
        if len(dt):
            text += (" Paired: " + "; ".join(
                f"{r.design} against rigid {r.mean_difference:+.3g} m/s (CI {r.ci_low:+.3g} .. {r.ci_high:+.3g}, "
                f"P(faster) {r.p_better:.2f}, {r.pairs} pair{'s' if r.pairs != 1 else ''})" for r in dt.itertuples()) + ".")
    st = table[table["problem"] == "stride"]
    na = st[st["reason"].astype(str).str.startswith(NOT_AVAILABLE)] if "reason" in st else st.iloc[0:0]
    if len(na):
        first = str(na.iloc[0]["reason"])[len(NOT_AVAILABLE) + 2:]
        text += (f" Not available: the {', '.join(sorted(set(na['design'])))} stride ({first.rstrip('.')}); "
                 "these rows carry no value.")
    return text


def _summary(table: Any, diffs: Any, note: str = "") -> str:
    problems = _problems(table)
    opening = _answer(table, diffs) if "takeoff" in problems or "stride" not in problems else ""
    checks = []
    if "takeoff" in problems or not problems:
        checks.append("a take-off's optimum is re-simulated by the CoM tracker to 1e-3 and its open-loop run checked "
                      "against every limit (flexspine.feasibility)")
    if "stride" in problems:
        checks.append("a stride's optimum is re-solved at half the RK4 step (its value within 1e-3, periodic to 1e-6) "
                      "and its sampled limits checked (StrideRecord.flags)")
    lines = ["# Rigid, passive and actuated trunks under equal limits", "",
             *([opening, ""] if opening else []), *([stride_answer(table), ""] if "stride" in problems else []),
             *([note.strip(), ""] if note.strip() else []),
             "Each number is an optimum of docs/optimize.md: IPOPT (CasADi), KKT residual <= 1e-6, constraint "
             f"violation <= 1e-8, {_starts_note(table)}; " + "; ".join(checks) + ".", ""]
    if len(diffs):
        lines += ["## Paired differences against the rigid trunk", "",
                  "| problem | speed [m/s] | design | pairs | mean difference | 95 % CI | relative | P(better) |",
                  "|---|---|---|---|---|---|---|---|"]
        for r in diffs.itertuples():
            if not r.pairs:
                lines.append(f"| {r.problem} | {r.speed:g} | {r.design} | 0 | - | - | - | - |")
                continue
            lines.append(f"| {r.problem} | {r.speed:g} | {r.design} | {r.pairs} | {r.mean_difference:.4g} | "
                         f"{r.ci_low:.4g} .. {r.ci_high:.4g} | {100 * r.mean_relative:+.2f} % | {r.p_better:.2f} |")
        lines.append("")
    bq = table[table["robot_id"] == 0]
    lines += ["## BQR3", "", "| problem | speed | design | value | ok | k_s [N m/rad] | phi_s0 [deg] | starts spread | "
              "resim. error | reason |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in bq.to_dict("records"):
        lines.append(f"| {r.get('problem')} | {r.get('speed'):g} | {r.get('design')} | {r.get('value', math.nan):.5g} | "
                     f"{r.get('ok')} | {r.get('k_s', math.nan):.4g} | {r.get('phi_s0_deg', math.nan):.3g} | "
                     f"{r.get('start_spread', math.nan):.2g} | {r.get('resimulation_error', math.nan):.2g} | "
                     f"{str(r.get('reason', '') or '')[:160]} |")
    failed = table[~table["ok"].astype(bool)]
    lines += ["", f"## Excluded problems ({len(failed)})", ""]
    for r in failed.to_dict("records"):
        lines.append(f"- robot {r['robot_id']}, {r['speed']:g} m/s, {r['design']} ({r.get('problem')}): "
                     f"{str(r.get('reason', '') or r.get('status', ''))[:300]}")
    verdicts = equal_limits_verdicts(table) if len(table) else {}
    if verdicts:
        lines += ["", "## The paper's claims on these optima (\"equal limits\")", "", "| claim | verdict | evidence |",
                  "|---|---|---|"]
        for cid, (verdict, ev) in verdicts.items():
            lines.append(f"| {cid} | {verdict} | {ev[:300]} |")
    return "\n".join(lines) + "\n"


def _figures(table: Any, out: str, *, dpi: int, seed: int) -> List[str]:
    """The study's figures (:func:`flexspine.studies.compare_plots.save_compare_figures`)."""
    from .compare_plots import save_compare_figures

    return save_compare_figures(table, out, dpi=dpi, seed=seed)


# ----------------------------------------------------------------------------- command line
def _floats(text: str) -> List[float]:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}") from None


def _names(text: str) -> List[str]:
    names = [v.strip() for v in text.split(",") if v.strip()]
    for n in names:
        if n not in DESIGNS:
            raise argparse.ArgumentTypeError(f"design {n!r} is not one of {', '.join(DESIGNS)}")
    return names


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``compare-spines`` to an ``argparse`` subparsers object (``set_defaults(func=run)``).

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        ``parser.add_subparsers(...)``.

    Returns
    -------
    argparse.ArgumentParser
        The subcommand's parser.

    Examples
    --------
    >>> parser = argparse.ArgumentParser()
    >>> _ = add_parser(parser.add_subparsers(dest="command"))
    >>> parser.parse_args(["compare-spines", "--speeds", "2.5,7", "--out", "x"]).speeds
    [2.5, 7.0]
    """
    p = subparsers.add_parser("compare-spines", help="each trunk design's best take-off (and stride) under equal limits",
                              description="Rigid, passive and actuated trunks, each with its best motion under the same "
                                          "limits (docs/optimize.md): take-off flight distance from equal touch-down "
                                          "energy, optionally the periodic stride's cost of transport; paired "
                                          "differences over random robots with bootstrap confidence intervals.")
    p.add_argument("--speeds", type=_floats, default=list(SPEEDS), help="Table 5 speeds, comma list (default all)")
    p.add_argument("--designs", type=_names, default=list(DESIGNS), help="comma list of rigid, passive, actuated")
    p.add_argument("--robots", type=int, default=1, help="BQR3 plus robots-1 random robots (default 1: BQR3 alone)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random robots and starts")
    p.add_argument("--starts", type=int, default=3, help="starts per problem (default 3)")
    p.add_argument("--workers", type=int, default=1, help="processes over robots (default 1)")
    p.add_argument("--stride", action="store_true", help="also the least cost of transport of a periodic stride")
    p.add_argument("--max-iter", type=int, default=300, help="IPOPT iterations per start")
    p.add_argument("--passive-grid", type=_floats, default=list(PASSIVE_GRID),
                   help="fixed k_s [N m/rad] at which the passive spine is also solved (comma list; default 1000,10000)")
    p.add_argument("--no-passive-free", action="store_true", help="do not solve the passive spine with k_s free")
    p.add_argument("--flex-starts", type=int, default=None,
                   help="starts of each flexible problem, the rigid optimum first (default --starts)")
    p.add_argument("--backend", choices=BACKENDS, default="processes",
                   help="processes (default; --workers spawned processes) or dask (a LocalCluster of --workers, "
                        "or --scheduler)")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None, help="Dask scheduler, tcp://host:8786")
    p.add_argument("--journal", metavar="FILE", default=None,
                   help="append each finished case to FILE (JSON lines) and skip the cases it holds")
    p.add_argument("--steps", type=int, default=DEFAULT_STEPS, help=f"RK4 steps per take-off (default {DEFAULT_STEPS})")
    p.add_argument("--no-takeoff", action="store_true",
                   help="with --stride: the stride rows alone (the speeds need not be Table 5 speeds)")
    p.add_argument("--stride-max-iter", type=int, default=200, help="IPOPT iterations per stride start (default 200)")
    p.add_argument("--stride-starts", type=int, default=1,
                   help="starts per stride problem, the warm start first (default 1)")
    p.add_argument("--stride-grid", type=_floats, default=list(STRIDE_GRID),
                   help="fixed k_s [N m/rad] of the passive stride where k_s free is not ok (default 1000,10000)")
    p.add_argument("--no-top-speed", action="store_true", help="with --stride: not the highest speed per design")
    p.add_argument("--actuated-path", type=_floats, default=list(ACTUATED_OFFSET_PATH),
                   help="with --stride: the actuated stride's continuation, the bounds [rad] of its law's offset "
                        "solved in turn before the full box (comma list; default 0.35,1)")
    p.add_argument("--stride-restarts", type=int, default=0,
                   help="with --stride: restarts of a stalled stride start with the finite-difference Hessian "
                        "(default 0)")
    p.add_argument("--quiet", action="store_true", help="no line per finished case on stderr")
    p.add_argument("--dpi", type=int, default=120, help="figure resolution")
    p.add_argument("-o", "--out", required=True, metavar="DIR", help="output folder (replaced whole or not at all)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> List[str]:
    """Run ``flexspine compare-spines`` from parsed arguments.

    Parameters
    ----------
    args : argparse.Namespace
        From :func:`add_parser`'s parser.

    Returns
    -------
    list of str
        The files written into ``args.out``.

    Examples
    --------
    >>> parser = argparse.ArgumentParser()
    >>> _ = add_parser(parser.add_subparsers(dest="command"))
    >>> args = parser.parse_args(["compare-spines", "--speeds", "2.5", "--designs", "rigid", "--out", "o"])
    >>> run(args)                                                     # doctest: +SKIP
    ['results.csv', 'results.parquet', 'differences.csv', 'takeoff_flight_distance.png', 'summary.md']
    """
    import sys

    table = compare_spines(args.speeds, args.designs, robots=args.robots, seed=args.seed, starts=args.starts,
                           workers=args.workers, stride=args.stride, max_iter=args.max_iter,
                           passive_free=not args.no_passive_free, passive_grid=args.passive_grid,
                           flex_starts=getattr(args, "flex_starts", None),
                           backend=getattr(args, "backend", "processes"), scheduler=getattr(args, "scheduler", None),
                           journal=getattr(args, "journal", None), steps=getattr(args, "steps", DEFAULT_STEPS),
                           takeoff=not getattr(args, "no_takeoff", False),
                           stride_max_iter=getattr(args, "stride_max_iter", 200),
                           stride_starts=getattr(args, "stride_starts", 1),
                           stride_grid=getattr(args, "stride_grid", STRIDE_GRID),
                           top_speed=not getattr(args, "no_top_speed", False),
                           actuated_path=getattr(args, "actuated_path", ACTUATED_OFFSET_PATH),
                           stride_restarts=getattr(args, "stride_restarts", 0),
                           log=None if getattr(args, "quiet", False) else sys.stderr)
    return write_outputs(table, args.out, seed=args.seed, dpi=args.dpi)
