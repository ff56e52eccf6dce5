"""The consistent take-off (docs/model.md section 8) as the experiment's third method.

The paper's question -- what does a flexible spine do? -- asked of a take-off the full robot
really performs (:mod:`flexspine.takeoff`), two ways per Table 5 case:

* ``same_com`` ("same CoM plan"): every trunk (rigid, each start spine angle) is planned for
  the case's lift-off velocity (eq. 9) with the whole-robot impulses and tracked with the CoM
  feedback (:func:`flexspine.track_takeoff`; spine on eq. 22 for a flexed trunk);
* ``same_legs`` / ``same_legs_passive`` ("same leg torques"): the rigid trunk's consistent
  feed-forward applied open loop to every flexed trunk (:func:`flexspine.open_loop_takeoff`),
  spine on eq. 22 (its actuator), or passive (the eq.-21 spring alone). The passive spine
  runs against the robot's joint ranges as stops (``open_loop_takeoff(..., stops=True)``
  where the robot has limits): a joint that reaches an end of its range takes the plastic
  impact onto it and is held there, so the run ends at the stop, not beyond it. Its energy
  books carry each stop's kinetic-energy loss as their own line (``W_impacts``,
  :mod:`flexspine.paper.energy`), its summary the stops (``stop_count``,
  ``stop_impact_loss``, ``stop_events``).

Each run becomes a :class:`~flexspine.paper.flexible.MethodResult` with the full model's
phases (:class:`~flexspine.paper.fullmodel.FullPhase`: trunk CoM, forces, toes, energy
books), so the tidy CSV, the NPZ, the summaries and the figures treat it like the other two.
Its summary adds the whole-robot CoM lift-off velocity (``v_GLOx``, ``v_GLOy``), the plan's
toe position and landing attitude, and the exact friction demand.
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from ..ground import BELOW_GROUND_TOL
from ..paper.flexible import MethodResult, method_summary
from .records import ConsistentSummary
from ..paper.flight import flight_plan
from ..paper.fullmodel import _record
from ..paper.rigid import rigid_flight
from ..paper.spine import flexible_start, spine_motion
from ..robot import Robot
from ..takeoff import open_loop_takeoff, track_takeoff
from ..takeoff.plan import FOR_CASE_SPEEDS, TakeoffPlan, TakeoffPlanError, plan_takeoff

__all__ = ["CONSISTENT_METHODS", "CONSISTENT_LABELS", "consistent_methods", "consistent_method",
           "rigid_consistent_plan", "DEFAULT_FORCE_SHAPE", "plan_takeoff_for_case"]

#: The consistent method's variants, as they appear in the ``method`` column.
CONSISTENT_METHODS = ("consistent_same_com", "consistent_same_legs", "consistent_same_legs_passive")
CONSISTENT_LABELS = {
    "consistent_same_com": "consistent plan: same CoM plan, tracked (docs/model.md 8)",
    "consistent_same_legs": "consistent plan: rigid trunk's leg torques, spine eq. 22 (open loop)",
    "consistent_same_legs_passive": "consistent plan: rigid trunk's leg torques, passive spine (open loop)",
}
#: Force shape of the experiment's consistent plans (the paper's eq. 14-15 forms).
DEFAULT_FORCE_SHAPE = "fourier"

_TAKEOFF_ROWS = [("toe", (2, 0)), ("toe", (2, 1)), ("toe", (3, 0)), ("toe", (3, 1))] + [("joint", i) for i in range(4, 8)]
_FLIGHT_ROWS = [("joint", i) for i in range(3, 12)]


def rigid_consistent_plan(case: Any, *, robot: Any, dt: float, knee: str = "forward",
                          force_shape: str = DEFAULT_FORCE_SHAPE) -> Any:
    """The rigid trunk's consistent plan of ``case`` (toe solved for the case's theta_LA).

    Parameters
    ----------
    case : flexspine.paper.Table5Case
        The case (its flight, eq. 9, is the target; its T_TO, f and theta_LA are used).
    robot : flexspine.Robot
        The robot planned for.
    dt : float
        RK4 step [s] (at least 50 steps per take-off).
    knee : {"forward", "backward"}
        Back-knee branch.
    force_shape : {"fourier", "proportional"}
        Shape of the planned ground force (default :data:`DEFAULT_FORCE_SHAPE`).

    Returns
    -------
    flexspine.takeoff.TakeoffPlan

    Raises
    ------
    ValueError
        As :func:`flexspine.plan_takeoff_for_case` (bad ``dt``, unreachable toe, ...).

    Examples
    --------
    >>> import math, flexspine
    >>> from flexspine.paper import table5
    >>> case, robot = table5()[0], flexspine.Robot.bqr3()
    >>> plan = rigid_consistent_plan(case, robot=robot, dt=1e-3)
    >>> round(math.degrees(plan.diagnostics.theta_LA), 4), round(plan.c, 4)
    (-15.0, 0.1589)
    """
    return plan_takeoff_for_case(case, None, robot=robot, knee=knee, dt=dt, force_shape=force_shape)


def consistent_method(name: str, run: Any, *, m0: float, g: float, torque_table: bool = False) -> MethodResult:
    """One :class:`~flexspine.takeoff.TakeoffRun` as a MethodResult (full-model phases and summary).

    Parameters
    ----------
    name : str
        One of :data:`CONSISTENT_METHODS` (the ``method`` column).
    run : flexspine.takeoff.TakeoffRun
        A tracked or open-loop take-off with its flight.
    m0 : float
        Trunk mass [kg] (the summaries' normalisation, as for the other methods).
    g : float
        Gravity [m/s^2].
    torque_table : bool
        The run applied the plan's torque table ``(plan.t, plan.u_ff)``, linear between its
        knots (``open_loop_takeoff(..., stops=True)``): the torques' work is integrated
        exactly for that table (:func:`flexspine.paper.energy.table_work`).

    Returns
    -------
    flexspine.paper.flexible.MethodResult
        Take-off and flight phases of the full model; the summary adds ``v_GLOx``,
        ``v_GLOy`` [m/s], ``toe_c`` [m], ``theta_LA_deg``, the exact friction demand
        and the plan's diagnostics; for a run that reached joint stops ``stop_count``,
        ``stop_impact_loss`` [J] and ``stop_events``.

    Raises
    ------
    ValueError
        An unknown ``name``; ``torque_table`` True for a run whose torques are not the
        plan's table.

    Examples
    --------
    >>> import math, flexspine
    >>> from flexspine.paper import table5
    >>> case, robot = table5()[0], flexspine.Robot.bqr3()
    >>> plan = rigid_consistent_plan(case, robot=robot, dt=1e-3)
    >>> res = consistent_method("consistent_same_com", flexspine.track_takeoff(plan), m0=robot.m0, g=robot.g)
    >>> res.summary.flight_end, round(res.summary.v_GLOy, 5), round(float(plan.target[1]), 5)
    ('touchdown', 1.40071, 1.40071)
    """
    if name not in CONSISTENT_LABELS:
        raise ValueError(f"name must be one of {sorted(CONSISTENT_LABELS)}, got {name!r}")
    robot = run.robot
    has_spine = len(run.constraints) > 6
    rows = _TAKEOFF_ROWS + ([("joint", 3)] if has_spine else [])
    k_s = float(robot.k_s)
    table = None
    if torque_table:
        knots, values = np.asarray(run.plan.t, dtype=float), np.asarray(run.plan.u_ff, dtype=float)
        u = np.asarray(run.takeoff_trajectory.u, dtype=float)
        at = np.column_stack([np.interp(run.takeoff_trajectory.t, knots, values[:, j]) for j in range(values.shape[1])])
        if not np.allclose(at, u, rtol=1e-12, atol=1e-9 * max(1.0, float(np.max(np.abs(values))))):
            raise ValueError("torque_table=True, but the run's torques are not the plan's table (plan.t, plan.u_ff): "
                             "give it only for open_loop_takeoff(..., stops=True) runs")
        table = (knots, values)
    takeoff = _record(robot, run.takeoff_trajectory, k_s, 8 if has_spine else None, constraint_rows=rows,
                      torque_table=table)
    lo = run.liftoff
    e = takeoff.energy
    work0: Tuple[float, ...] = (float(e.work_torques[-1]), float(e.work_constraints[-1]) - lo.energy_loss)
    if "work_impacts" in e.in_balance:          # the take-off reached joint stops: the flight carries their loss
        work0 += (float(np.asarray(e.work_impacts)[-1]),)
    flight = _record(robot, run.flight, k_s, None, work0=work0, constraint_rows=_FLIGHT_ROWS)
    s = ConsistentSummary(**method_summary(takeoff, flight, m0=m0, g=g))
    d = run.diagnostics
    plan = run.plan
    planned = plan.planned(run.t)
    same_force = float(np.max(np.abs(run.force - planned))) <= 1e-6 * float(np.max(np.abs(planned)))
    # the run's force is the plan's (its own robot and state): its friction demand is the plan's exact one
    mu, mu_high = ((plan.diagnostics.mu_needed, plan.diagnostics.mu_high_force) if same_force
                   else (d.mu_needed, d.mu_high_force))
    front = takeoff.toe_height[:, :2].min(axis=1) < -BELOW_GROUND_TOL
    s.update({
        "v_GLOx": float(lo.v_G[0]), "v_GLOy": float(lo.v_G[1]),
        "target_v_GLOx": float(plan.target[0]), "target_v_GLOy": float(plan.target[1]),
        "y_G_ST": float(run.r_G[0, 1]), "y_G_LO": float(lo.r_G[1]),
        "apex_G": float(lo.r_G[1] + max(0.0, lo.v_G[1]) ** 2 / (2.0 * float(robot.g))),
        "toe_c": float(plan.c), "theta_LA_deg": math.degrees(d.theta_LA), "phi_B_LA_deg": math.degrees(d.phi_B_LA),
        "friction_ratio": float(mu), "friction_ratio_high": float(mu_high),
        "impact_energy_loss": float(lo.energy_loss), "min_lambda_y_N": float(d.min_lambda_y),
        "ground_pull_time": float(d.pull_time), "ground_max_pull": float(d.max_pull),
        "tracking_error": float(d.tracking_error), "knee_margin_deg": math.degrees(d.knee_margin),
        "front_toe_below": bool(np.any(front)), "front_toe_min_height": float(d.min_front_toe_height),
        "spine_min_deg": math.degrees(float(d.spine_range[0])), "spine_max_deg": math.degrees(float(d.spine_range[1])),
        "spine_work": float(d.spine_work), "leg_work": float(d.leg_work),
        "peak_spine_torque": float(d.spine_peak_torque),
        "flight_end": "touchdown" if math.isfinite(run.touchdown_time) else "cap",
        "touchdown_toe": run.touchdown_toe, "touchdown_time": float(run.touchdown_time),
        "plan_mu_needed": float(plan.diagnostics.mu_needed), "plan_mu_high_force": float(plan.diagnostics.mu_high_force),
        "left_ground": run.flight_end != "no_liftoff", "feasible": bool(run.feasible),
        "infeasible_reason": run.infeasible_reason,
    })
    stops = tuple(getattr(run, "stops", ()))
    if stops or "work_impacts" in e.in_balance:
        s.update({"stop_count": len(stops), "stop_impact_loss": float(d.stop_impact_loss),
                  "stop_events": stop_events_text(stops)})
    return MethodResult(method=name, label=CONSISTENT_LABELS[name], takeoff=takeoff, flight=flight, summary=s,
                        detail=run)


def consistent_methods(case: Any, rigid_flight: Any, phi: Optional[float], rigid_plan: Any, *, robot: Any,
                       dt: float, knee: str = "forward", force_shape: str = DEFAULT_FORCE_SHAPE) -> Tuple[MethodResult, ...]:
    """The consistent method's results for one case and trunk.

    Rigid trunk (``phi`` None): the tracked rigid plan (``consistent_same_com``). Flexed
    trunk: its own plan tracked (``consistent_same_com``), and the rigid plan's feed-forward
    open loop with the spine on eq. 22 and passive (``consistent_same_legs[_passive]``; the
    passive run against the robot's joint stops where it has limits).

    Parameters
    ----------
    case : flexspine.paper.Table5Case
        The case.
    rigid_flight : flexspine.paper.RigidFlight
        The case's rigid-trunk solution (:func:`flexspine.paper.rigid_flight`): the touch-down state.
    phi : float or None
        Start spine angle [rad]; None for the rigid trunk.
    rigid_plan : flexspine.takeoff.TakeoffPlan
        The rigid trunk's plan (:func:`rigid_consistent_plan`): tracked for ``phi`` None,
        replayed open loop otherwise; it also starts the flexed trunk's toe solve.
    robot : flexspine.Robot
        The robot (for a flexed trunk its k_s is replaced by eq. 21's).
    dt : float
        RK4 step [s].
    knee : {"forward", "backward"}
        Back-knee branch.
    force_shape : {"fourier", "proportional"}
        Shape of the flexed trunk's planned ground force.

    Returns
    -------
    tuple of flexspine.paper.flexible.MethodResult
        One result (rigid trunk) or three (flexed trunk), in :data:`CONSISTENT_METHODS` order.

    Raises
    ------
    ValueError
        Where a plan cannot be made (unreachable toe, negative lambda_y, ...).

    Examples
    --------
    >>> import math, flexspine
    >>> from flexspine.paper import table5
    >>> case, robot = table5()[0], flexspine.Robot.bqr3()
    >>> plan = rigid_consistent_plan(case, robot=robot, dt=1e-3)
    >>> from flexspine.paper import rigid_flight
    >>> results = consistent_methods(case, rigid_flight(case, robot), math.radians(-20), plan, robot=robot, dt=1e-3)
    >>> [r.method for r in results] == list(CONSISTENT_METHODS)
    True
    """
    m0, g = float(robot.m0), float(robot.g)
    if phi is None:
        return (consistent_method("consistent_same_com", track_takeoff(rigid_plan), m0=m0, g=g),)
    slope = rigid_plan.diagnostics.theta_slope          # nan for a plan whose c was not solved
    plan = plan_takeoff_for_case(case, phi, robot=robot, knee=knee, dt=dt, force_shape=force_shape,
                                 toe_start=rigid_plan.c, toe_slope=None if math.isnan(slope) else slope)
    out: List[MethodResult] = [consistent_method("consistent_same_com", track_takeoff(plan), m0=m0, g=g)]
    start = flexible_start(rigid_flight, phi, robot=robot, knee=knee)
    motion = spine_motion(case, start.phi_s0, robot=robot)
    world = robot.replace(k_s=motion.k_s)
    run = open_loop_takeoff(rigid_plan, robot=world, q0=start.q, qd0=start.qd, spine=motion)
    out.append(consistent_method("consistent_same_legs", run, m0=m0, g=g))
    # the passive spine against its joint stops (a robot with ranges): it ends at the stop, not beyond it.
    # A start outside a range (phi_s0 beyond the spine's end) has no stop to run against: that run goes
    # without stops, and its verdict names the range it leaves (joint_range).
    stops = _starts_in_range(world, rigid_plan, start.q, start.qd)
    run = open_loop_takeoff(rigid_plan, robot=world, q0=start.q, qd0=start.qd, spine="passive", stops=stops)
    out.append(consistent_method("consistent_same_legs_passive", run, m0=m0, g=g, torque_table=stops))
    return tuple(out)


def _starts_in_range(world: Any, plan: Any, q: np.ndarray, qd: np.ndarray) -> bool:
    """Whether the world robot has ranges and the take-off's start (back legs on the plan's toe) lies in them."""
    from ..limits_sim import RANGE_TOLERANCE
    from ..takeoff.pose import place_back_legs

    lim = getattr(world, "limits", None)
    if lim is None:
        return False
    q0, _ = place_back_legs(world, q, qd, plan.c, plan.knee)
    joints = np.asarray(q0, dtype=float)[3:12]
    return bool(np.all(joints >= np.asarray(lim.lo) - RANGE_TOLERANCE)
                and np.all(joints <= np.asarray(lim.hi) + RANGE_TOLERANCE))


def stop_events_text(stops: Any) -> str:
    """The joint stops of a run as one text cell: "joint end at t s (loss J)", "; "-separated.

    Parameters
    ----------
    stops : sequence of flexspine.limits_sim.StopInterval
        The stops the run reached, in time order.

    Returns
    -------
    str
        "" without stops.

    Examples
    --------
    >>> import math
    >>> from flexspine.limits_sim import StopInterval
    >>> stop_events_text([StopInterval("phi_S", "lo", -math.pi / 3, 0.0858, 0.1505, True, -3.0, 65.7, 4.0)])
    'phi_S lo (-60 deg) at 0.0858 s, loss 65.7 J, released at 0.1505 s'
    """
    parts = []
    for st in stops:
        end = f"released at {st.t_end:.4g} s" if st.released else "held to the end"
        parts.append(f"{st.joint} {st.end} ({math.degrees(st.angle):.4g} deg) at {st.t_start:.4g} s, "
                     f"loss {st.impact_loss:.4g} J, {end}")
    return "; ".join(parts)


def consistent_findings(rows: List[Dict[str, Any]]) -> Dict[str, Any]:
    """Numbers for the summary paragraph, from the summary rows of the consistent methods.

    Per case (keyed by case label): rigid lift-off v_G; the largest relative change of v_G(LO)
    under the same CoM plan; the drop of G at touch-down and of the lift-off height per spine
    angle; the same-leg-torques change of v_G(LO) per spine angle (eq. 22 and passive); the
    passive spine's range; the friction each needs.

    Only feasible rows enter (``feasible`` not False, docs/model.md section 10): a case
    whose rigid reference is infeasible has no entry, an infeasible flexed row adds nothing
    to its angle.
    """
    out: Dict[str, Any] = {}
    by_case: Dict[str, List[Dict[str, Any]]] = {}
    for r in rows:
        if str(r.get("method", "")).startswith("consistent") and r.get("feasible", True) is not False:
            by_case.setdefault(str(r["case_label"]), []).append(r)
    for label, rs in by_case.items():
        rigid = next((r for r in rs if r["trunk"] == "rigid" and r["method"] == "consistent_same_com"), None)
        if rigid is None:
            continue
        v0 = np.array([rigid["v_GLOx"], rigid["v_GLOy"]])
        entry: Dict[str, Any] = {"speed": rigid["speed"], "v_GLO_rigid": v0.tolist(),
                                 "mu_rigid": rigid["friction_ratio"], "mu_high_rigid": rigid["friction_ratio_high"],
                                 "angles": {}}
        for r in rs:
            if r["trunk"] == "rigid":
                continue
            a = entry["angles"].setdefault(f"{r['phi_s0']:g}", {})
            v = np.array([r["v_GLOx"], r["v_GLOy"]])
            rel = (v / v0 - 1.0).tolist()
            if r["method"] == "consistent_same_com":
                a.update({"same_com_dv_rel": rel, "dG_ST": rigid["y_G_ST"] - r["y_G_ST"],
                          "dG_LO": rigid["y_G_LO"] - r["y_G_LO"], "d_apex": rigid["apex_G"] - r["apex_G"],
                          "leg_work": r["leg_work"], "spine_work": r["spine_work"], "mu": r["friction_ratio"],
                          "front_toe_below": r["front_toe_below"]})
            elif r["method"] == "consistent_same_legs":
                a.update({"same_legs_dv_rel": rel, "same_legs_mu": r["friction_ratio"]})
            else:
                a.update({"passive_dv_rel": rel, "passive_spine_range_deg": [r["spine_min_deg"], r["spine_max_deg"]]})
        entry["rigid_leg_work"] = rigid["leg_work"]
        out[label] = entry
    return out


def plan_takeoff_for_case(case: Any, phi_s0: Optional[float] = None, *, robot: Any = None, knee: str = "forward",
                          **options: Any) -> TakeoffPlan:
    """:func:`~flexspine.takeoff.plan_takeoff` from a Table 5 case's touch-down state (docs/model.md section 6 step 9).

    For BQR3 the Table 5 cases (rigid trunk, theta_LA = -15 deg) are planned for v_STx from
    about 2.3 to 8.1 m/s (:data:`~flexspine.takeoff.plan.FOR_CASE_SPEEDS`), a narrower range than the Fourier fit's
    (to 14.778 m/s): below it the planned lambda_y goes negative, above it the toe that lands
    at theta_LA lies beyond the back leg's reach (the locked robot spins in flight), and from
    about 10 m/s the mean ground force exceeds MAX_LOAD_FACTOR weights. Errors that come from
    the case name its fields.

    Parameters
    ----------
    case : flexspine.paper.Table5Case
        The case (h, x_LA, y_LA, theta_LA, v_STx).
    phi_s0 : float, optional
        Start spine angle [rad]; None: the rigid trunk. A flexed trunk follows eq. 22 with
        k_s from eq. 21 (the robot's k_s is replaced), unless ``spine=`` is given.
    robot : flexspine.Robot, optional
        Default BQR3.
    knee : {"forward", "backward"}
        Back-knee branch.
    **options
        Passed to :func:`~flexspine.takeoff.plan_takeoff` (``force_shape``, ``toe``, ``theta_la``, ``mu_max``,
        ``dt`` ...). Defaults: the case's flight (eq. 9) as target, its T_TO and f, its
        theta_LA, its c as the start of the toe solve.

    Returns
    -------
    TakeoffPlan

    Raises
    ------
    ValueError
        As :func:`~flexspine.takeoff.plan_takeoff`; messages about the target, the touch-down state or theta_la
        start with the case's fields (v_STx, v_STy, h, x_LA, y_LA, phi_s0).

    Examples
    --------
    >>> import math, flexspine
    >>> from flexspine.paper import table5
    >>> plan = flexspine.plan_takeoff_for_case(table5()[1], math.radians(-35), force_shape="proportional")
    >>> bool(plan.diagnostics.mu_needed < 0.35)
    True
    """
    base = Robot.bqr3() if robot is None else robot
    rf = rigid_flight(case, base)
    start = flexible_start(rf, phi_s0, robot=base, knee=knee)
    spine = options.pop("spine", "__default__")
    plan_robot = base
    if spine == "__default__":
        spine = None
        if phi_s0 is not None:
            motion = spine_motion(case, start.phi_s0, robot=base)
            plan_robot = base.replace(k_s=motion.k_s)
            spine = motion
    target = options.pop("target", flight_plan(case.h, case.x_LA, case.y_LA, float(base.g)))
    options.setdefault("duration", rf.T_TO)
    options.setdefault("frequency", rf.f)
    options.setdefault("theta_la", case.theta_LA)
    try:
        return plan_takeoff(plan_robot, start.q, start.qd, target, knee=knee, spine=spine, **options)
    except TakeoffPlanError as exc:
        angle = "rigid trunk" if phi_s0 is None else f"phi_s0 = {math.degrees(start.phi_s0):.4g} deg"
        hint = (f" (BQR3's Table 5 cases land at theta_LA = -15 deg for v_STx from about {FOR_CASE_SPEEDS[0]:g} to "
                f"{FOR_CASE_SPEEDS[1]:g} m/s: above, the toe needed lies beyond the back leg's reach and the "
                "locked robot spins in flight; docs/consistent-takeoff.md)") \
            if "theta_la" in str(exc) or not FOR_CASE_SPEEDS[0] <= case.v_STx <= FOR_CASE_SPEEDS[1] else ""
        raise TakeoffPlanError(f"case {case.index} (v_STx = {case.v_STx:.6g} m/s, v_STy = {case.v_STy:.6g} m/s, "
                              f"h = {case.h:.6g} m, x_LA = {case.x_LA:.6g} m, y_LA = {case.y_LA:.6g} m, {angle}): "
                              f"{exc}{hint}") from None
