"""The methods a sweep can run, by name: one function per method from a prepared case.

A method turns a :class:`CaseContext` (the case's rigid plan, take-off plan and, where
``needs_simulation``, the full model's simulated take-off and flight) into its summary
record (``flexspine.paper.records``, ``flexspine.studies.records``: the summary rows of
``flexspine reproduce`` and the sweep's metric columns).  Adding a method is one
:func:`register` call; its ``record`` class adds its fields as columns::

    register(Method("my_method", "my take-off", needs_simulation=False,
                    run=lambda ctx: MySummary(...), record=MySummary))
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Dict, Mapping, Optional, Tuple

import numpy as np

from ..paper.records import FullModelSummary, PaperSummary
from ..studies.records import ConsistentSummary

__all__ = ["Method", "CaseContext", "METHODS", "register", "method_names", "takeoff_verdict",
           "run_verdict"]


@dataclass
class CaseContext:
    """Everything the methods of one case share.

    ``row`` the grid row; ``case`` the Table5Case; ``robot`` the case's robot (before
    k_s); ``rigid`` the RigidFlight; ``phi`` [rad] or None (rigid trunk); ``plan`` the
    TakeoffPlan; ``full`` the FullModelResult (None until simulated); ``dt`` [s];
    ``cache`` per-chunk values shared by the cases of one rigid plan.
    """

    row: Dict[str, Any]
    case: Any
    robot: Any
    rigid: Any
    phi: Optional[float]
    plan: Any
    dt: float
    knee: str = "forward"
    full: Any = None
    cache: Dict[Any, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Method:
    """A named method: ``run(ctx)`` gives its summary record (or a mapping of the same names).

    ``record`` is the summary record's class (a :class:`flexspine.numerics.records.SummaryRecord`
    subclass): its fields are the method's columns of the sweep (``store.columns``).  The
    result's ``infeasible_reason`` (str, "" when the result stays in the model's validity)
    is the row's verdict (``feasible``, ``infeasible_reason``); a method that does not give
    it leaves both null.

    ``status(ctx, metrics)`` returns ``(status, reason)`` of a result that exists but is
    not a regular one (``("ok", "")`` when omitted); ``needs_simulation``: the method uses
    ``ctx.full`` (the simulated take-off and flight).
    """

    name: str
    label: str
    run: Callable[[CaseContext], Mapping[str, Any]]
    needs_simulation: bool = True
    status: Optional[Callable[[CaseContext, Mapping[str, Any]], Tuple[str, str]]] = None
    record: Optional[type] = None


#: The registered methods by name (filled by :func:`register`).
METHODS: Dict[str, Method] = {}


def register(method: Method) -> Method:
    """Add ``method`` to :data:`METHODS` (its name must be new).

    Parameters
    ----------
    method : Method
        The method; its ``name`` is what ``sweep(methods=...)`` and the ``method`` column
        of the results use.

    Returns
    -------
    Method
        ``method`` itself.

    Raises
    ------
    ValueError
        If a method of that name is already registered.

    Examples
    --------
    >>> m = register(Method("start_height", "trunk CoM height at touch-down", needs_simulation=False,
    ...                     run=lambda ctx: {"y_ST": float(ctx.rigid.takeoff.com[0, 1])}))
    >>> method_names()[-1]
    'start_height'
    >>> del METHODS["start_height"]              # (leave the registry as it was)
    >>> register(METHODS["paper"])
    Traceback (most recent call last):
    ...
    ValueError: method 'paper' is already registered
    """
    if method.name in METHODS:
        raise ValueError(f"method {method.name!r} is already registered")
    METHODS[method.name] = method
    return method


def method_names() -> Tuple[str, ...]:
    """Names of the registered methods, in registration order.

    Returns
    -------
    tuple of str

    Examples
    --------
    >>> method_names()
    ('paper', 'full', 'consistent')
    """
    return tuple(METHODS)


def takeoff_verdict(t: np.ndarray, toe_height: np.ndarray) -> str:
    """Why a simulated take-off leaves the model's validity: its front toes below the ground.

    The take-off part of ``FullModelResult.infeasible_reason``
    (:func:`flexspine.ground.below_ground` over the front toes FL, FR, with
    ``BELOW_GROUND_TOL``); the ``"paper"`` rows of a flexible trunk carry it, their ground
    force being that take-off's.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times of the take-off [s].
    toe_height : ndarray, shape (n, 4)
        Toe heights [m], toes FL, FR, BL, BR.

    Returns
    -------
    str
        The sentence of ``below_ground``, "" when no front toe is below the ground.

    Examples
    --------
    >>> takeoff_verdict(np.array([0.0, 0.1]), np.array([[0.0, 0.0, 0.0, 0.0], [-0.01, -0.01, 0.0, 0.0]]))
    'take-off: toes FL, FR below the ground from t = 0.1 s, deepest 0.01 m at t = 0.1 s'
    """
    from flexspine.ground import below_ground
    from flexspine.paper.fullmodel import _FRONT_TOES

    return below_ground(t, toe_height, "take-off", _FRONT_TOES) or ""


def run_verdict(takeoff_t: np.ndarray, takeoff_toe_height: np.ndarray, flight_end: str, back_toe_vy: float,
                flight_t: np.ndarray, flight_toe_height: np.ndarray) -> str:
    """``FullModelResult.infeasible_reason`` of a run given by its arrays, "" if it stays valid.

    The property itself is evaluated on a view of the arrays (no second implementation):
    front toes below the ground in the take-off, no lift-off, any toe below the ground in
    the flight, a flight ended by its cap (:func:`flexspine.ground.below_ground`,
    ``BELOW_GROUND_TOL``).  The batched sweep rows and the consistent take-off's use it.

    Parameters
    ----------
    takeoff_t, takeoff_toe_height : ndarray, shapes (n,), (n, 4)
        The take-off's sample times [s] and toe heights [m] (FL, FR, BL, BR).
    flight_end : str
        "touchdown", "cap" or "no_liftoff".
    back_toe_vy : float
        Largest back-toe vertical speed after the lift-off lock [m/s].
    flight_t, flight_toe_height : ndarray, shapes (k,), (k, 4)
        The flight's sample times [s] and toe heights [m].

    Returns
    -------
    str

    Examples
    --------
    >>> t = np.array([0.0, 0.1]); h = np.zeros((2, 4))
    >>> run_verdict(t, h, "touchdown", 0.5, t + 0.1, h + 0.01)
    ''
    >>> run_verdict(t, h, "cap", 0.5, t + 0.1, h - 0.01)
    'flight: toes FL, FR, BL, BR below the ground from t = 0.1 s, deepest 0.01 m at t = 0.1 s; flight: reached its cap of 0.1 s without a touch-down'
    """
    from types import SimpleNamespace

    from flexspine.paper.fullmodel import FullModelResult

    view = SimpleNamespace(takeoff=SimpleNamespace(t=takeoff_t, toe_height=takeoff_toe_height),
                           flight=SimpleNamespace(t=flight_t, toe_height=flight_toe_height),
                           flight_end=flight_end, back_toe_vy_after_impact=float(back_toe_vy))
    return FullModelResult.infeasible_reason.fget(view)  # type: ignore[attr-defined]


def _paper(ctx: CaseContext) -> Any:
    import dataclasses

    from flexspine.paper.flexible import paper_rigid, paper_synthesis
    from flexspine.paper.torques import rigid_torques

    plan = ctx.plan
    if ctx.phi is None:
        key = ("paper_rigid", id(ctx.rigid), plan.torques)
        if key not in ctx.cache:
            ctx.cache[key] = paper_rigid(ctx.rigid, torques=plan.torques, robot=ctx.robot)
        # the rigid plan: no simulated toe, nothing leaves the model
        return dataclasses.replace(ctx.cache[key].summary, infeasible_reason="")
    t = np.asarray(ctx.full.takeoff.t, dtype=float)
    grid_key = ("grid", id(ctx.rigid), plan.torques, len(t), float(t[-1]))
    if grid_key not in ctx.cache:
        tq = rigid_torques(ctx.rigid, variant=plan.torques, t=t, knee=ctx.knee)
        ctx.cache[grid_key] = (tq, tq)      # its q, qd, qdd are rigid_coordinates(rigid, t, knee)
    rg, tg = ctx.cache[grid_key]
    s = paper_synthesis(ctx.rigid, ctx.full, plan.spine_motion, plan.start, dt=ctx.dt, robot=ctx.robot,
                        rigid_grid=rg, torque_grid=tg).summary
    s.infeasible_reason = takeoff_verdict(ctx.full.takeoff.t, ctx.full.takeoff.toe_height)
    return s


def _full(ctx: CaseContext) -> Any:
    from flexspine.paper.flexible import full_method

    s = full_method(ctx.full, ctx.plan.robot).summary
    s.infeasible_reason = ctx.full.infeasible_reason
    return s


register(Method("paper", "paper's method (eq. 24-26, eq. 9; the rigid plan for the rigid trunk)", _paper,
                record=PaperSummary))


def _full_status(ctx: CaseContext, metrics: Mapping[str, Any]) -> Tuple[str, str]:
    if not ctx.full.left_ground:
        return "no_liftoff", "the lift-off impact leaves the back toes moving into the ground: no flight"
    return "ok", ""


register(Method("full", "full 12-DOF model (simulated take-off, plastic lift-off, free flight)", _full,
                status=_full_status, record=FullModelSummary))


def _consistent(ctx: CaseContext) -> ConsistentSummary:
    """The consistent take-off (``flexspine.plan_takeoff_for_case``), its plastic lock and free flight."""
    from flexspine.paper.freeflight import free_flight
    from flexspine.ground import BELOW_GROUND_TOL
    from flexspine.paper.fullmodel import loaded_friction_ratio
    from flexspine.studies.consistent import plan_takeoff_for_case

    row, plan = ctx.row, ctx.plan
    if ctx.phi is None:
        spine: Any = None
    elif plan.spine == "passive":
        spine = "passive"
    else:
        spine = plan.spine_motion                      # eq. 22 with the case's k_s (the k_s axis)
    toe = "solve" if row.get("c") == "solve" else float(ctx.case.c)
    tp = plan_takeoff_for_case(ctx.case, ctx.phi, robot=plan.robot, knee=ctx.knee, spine=spine, toe=toe, dt=ctx.dt)
    robot, d, lo = tp.robot, tp.diagnostics, tp.liftoff
    m0, g = float(robot.m0), float(robot.g)
    w = m0 * g
    fl = free_flight(robot, lo.q, lo.qd, lo.t, dt=ctx.dt, cap=1.0)
    kin = fl.kinematics
    if kin is None:  # free_flight records the kinematics of every sample
        raise ValueError("the closed-form flight carries no kinematics")
    com_to = np.asarray(robot.trunk_com(tp.q), dtype=float)
    com_fl = kin["trunk_com"]
    v_lo = kin["trunk_com_velocity"][0]
    force = np.asarray(tp.force, dtype=float)
    from flexspine.numerics.integrals import cumulative_integral

    back_vy = float(np.max(np.asarray(robot.toe_velocities(lo.q, lo.qd), dtype=float)[2:4, 1]))
    verdict = run_verdict(tp.t, np.asarray(robot.toe_positions(tp.q), dtype=float)[:, :, 1],
                          "touchdown" if fl.event == "touchdown" else ("cap" if back_vy > 0.0 else "no_liftoff"),
                          back_vy, fl.t, kin["toe_positions"][:, :, 1])

    fields: Dict[str, Any] = {
        "infeasible_reason": verdict,
        "T_TO": float(tp.duration), "x_ST": float(com_to[0, 0]), "y_ST": float(com_to[0, 1]),
        "x_LO": float(com_to[-1, 0]), "y_LO": float(com_to[-1, 1]),
        "v_LOx": float(v_lo[0]), "v_LOy": float(v_lo[1]),
        "apex_height": float(max(np.max(com_to[:, 1]), np.max(com_fl[:, 1]))),
        "takeoff_distance": float(com_to[-1, 0] - com_to[0, 0]),
        "flight_distance": float(com_fl[-1, 0] - com_fl[0, 0]), "flight_duration": float(fl.t[-1] - fl.t[0]),
        "landing_x": float(com_fl[-1, 0]), "landing_y": float(com_fl[-1, 1]),
        "landing_phi_B_deg": float(np.degrees(fl.q[-1, 2])), "landing_phi_F_deg": float(np.degrees(fl.q[-1, 2] + fl.q[-1, 3])),
        "liftoff_phi_B_deg": float(np.degrees(lo.q[2])),
        "peak_lambda_x_pos": float(np.max(force[:, 0]) / w), "peak_lambda_x_neg": float(np.min(force[:, 0]) / w),
        "peak_lambda_y": float(np.max(force[:, 1]) / w), "min_lambda_y": float(np.min(force[:, 1]) / w),
        "impulse_x": float(cumulative_integral(tp.t, force[:, 0])[-1]),
        "impulse_y": float(cumulative_integral(tp.t, force[:, 1])[-1]),
        "friction_ratio": float(d.mu_needed), "friction_ratio_loaded": loaded_friction_ratio(force),
        "peak_force_norm": float(np.max(np.linalg.norm(force, axis=1)) / w),
        "impact_energy_loss": float(lo.energy_loss), "flight_end": "touchdown" if fl.event == "touchdown" else "cap",
        "touchdown_toe": fl.event_toe, "touchdown_time": float(fl.event_time),
        "front_toe_min_height": float(d.min_front_toe_height),
        "front_toe_below": bool(d.min_front_toe_height < -BELOW_GROUND_TOL),
        "peak_spine_torque": float(d.spine_peak_torque), "spine_work": float(d.spine_work),
        "leg_work": float(d.leg_work), "c_planned": float(tp.c), "mu_high_force": float(d.mu_high_force),
        "base_residual_force": float(d.base_residual_force),
        "peak_back_hip_torque": float(np.max(np.abs(tp.u_ff[:, [4, 6]]))),
        "peak_back_knee_torque": float(np.max(np.abs(tp.u_ff[:, [5, 7]]))),
        "spine_angle_LO_deg": float(np.degrees(lo.q[3])),
    }
    return ConsistentSummary(**fields)


register(Method("consistent", "consistent take-off (whole-robot plan, docs/model.md section 8), locked free flight",
                _consistent, needs_simulation=False, record=ConsistentSummary))
