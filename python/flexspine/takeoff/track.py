"""Performing a consistent take-off plan: CoM feedback tracking and the open-loop replay.

:func:`track_takeoff` simulates the take-off with feedback on the whole-robot CoM
(docs/model.md section 8). At every RK4 stage the core's toe-force law
(``rust/core/force_control.rs``) chooses the four back-leg torques so that the
constrained dynamics' toe force equals

    lambda_des(t) = m_plan (a_G,plan(t) + g) + m_plan (k_p (r_G,plan - r_G) + k_d (v_G,plan - v_G))

(``m_plan (a_G,plan + g)`` is the planned force lambda(t); ``k_p = omega_n^2``,
``k_d = 2 zeta omega_n``), half on each back toe. The world robot, its touch-down state
and its spine may differ from the plan's: the plan is made with one robot, the world is
another. Pitch stays open loop: the two leg actuators of the plane (left = right) set
the two force components, and the trunk's attitude follows from the dynamics; only the
toe position of the plan (solved for the landing attitude) shapes it.

With ``pitch=True`` a pitch loop (docs/consistent-takeoff.md, "The pitch loop") adds to
the planned force three modes of zero value at touch-down and lift-off,

    lambda_plan(t) + p_x s(t) e_x + p_y s(t) e_y + p_th s(t) (cos(w t) - c_w) e_y,
    s = lambda_y,plan / I_y,   c_w = int_0^T s(t) cos(w t) dt,

(the first two move the impulse, the third moves none and turns the robot about G) and
re-solves their coefficients p at ``pitch_updates`` instants of the stance so that the
robot's predicted lift-off velocity and attitude at the real touch-down (the first toe
to reach the ground in the locked flight) equal the plan's target velocity and
``theta_la``. The prediction runs the rest of the take-off on the controller's model
from the measured state; the model's three mass scales (rear trunk, front trunk, legs)
are identified from the measured CoM and the impulse the toes gave.

:func:`open_loop_takeoff` applies the plan's feed-forward torques ``u_ff`` as they were
at every RK4 evaluation of the plan (the per-stage table ``plan.stage_u``), through the
same integrator: on the plan's own robot and state it reproduces the plan to round-off.

Both end at T_TO with the plastic lock (:mod:`flexspine.takeoff.liftoff`) and the locked
flight until the first toe reaches the ground. By default the ground is bilateral during
the take-off (the toes are held until T_TO); ``diagnostics.pull_time`` and ``max_pull``
report where a real ground would have let go (lambda_y < 0).

With ``contact=FrictionContact(("BL", "BR"), mu)`` the back toes are instead in unilateral
Coulomb contact (docs/contact.md, "Friction in the take-off"): the run is
``flexspine._contact.simulate_contact`` with the front-leg locks and the spine row, the
open loop replaying the plan's torque table ``(plan.t, plan.u_ff)`` (the per-stage table
cannot take contact events), the tracker its toe-force law. A run in which a back toe
slides (:func:`flexspine.feasibility.slide_reason`) is marked infeasible with reason
``slide``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, List, Optional, Sequence, Tuple

import numpy as np

from ..constraints import FrictionContact, JointLock, ToeContact, specs
from ..feasibility import slide_reason
from ..ground import InfeasibleRunError, below_ground
from ..numerics.integrals import cumulative_integral
from .forces import FrictionDemand, sampled_friction_demand
from .liftoff import Liftoff, lock_at_liftoff, simulate_flight
from .plan import MAX_TAKEOFF_STEPS, TakeoffPlan, _simulate, _spine_row, _state, _work
from .pose import BACK_LEGS, chord_angle, place_back_legs

__all__ = ["TakeoffRun", "RunDiagnostics", "PitchLoop", "track_takeoff", "open_loop_takeoff", "touchdown_attitude",
           "DEFAULT_GAINS", "DEFAULT_PITCH_UPDATES", "SPINE_OPTIONS", "InfeasibleRunError"]

#: Default CoM feedback: natural frequency [rad/s] and damping ratio (critically damped).
DEFAULT_GAINS = (25.0, 1.0)
#: Default number of pitch-loop updates over the take-off (at t = k T_TO / n, k = 0 .. n - 1).
DEFAULT_PITCH_UPDATES = 8
#: Most pitch-loop updates accepted.
MAX_PITCH_UPDATES = 64
#: The pitch loop corrects all three modes while the share of the impulse still to come is at least this;
#: afterwards only the turning mode (the CoM loop holds v_G).
PITCH_FULL_SHARE = 0.25
#: Spine options of a simulated take-off (or a spine law: SpineMotion / JointTrajectory).
SPINE_OPTIONS = ("prescribed", "passive")
_FRONT_JOINTS = (4, 5, 6, 7)
#: Position of the spine row among the take-off constraints (after 2 toes and 4 locks; its multiplier is row 8).
_SPINE_ITEM = 6


@dataclass(frozen=True)
class RunDiagnostics:
    """What a simulated take-off asked of the robot and how it ended.

    ``friction``: :class:`~flexspine.takeoff.forces.FrictionDemand` of the simulated total
    ground force (sampled at the RK4 steps, the maximum located between samples);
    ``min_lambda_y`` [N]; ``pull_time`` [s] total time with lambda_y < 0 (a bilateral
    ground pulling) and ``max_pull`` [N] its largest pull; ``tracking_error`` [m] largest
    |r_G - r_G,plan|; ``knee_margin`` [rad] smallest |a_k| of a back knee;
    ``min_front_toe_height`` [m]; ``spine_work`` [J], ``spine_peak_torque`` [N m] of the
    spine actuator; ``leg_work`` [J]; ``liftoff_energy_loss`` [J]; ``theta_LA``,
    ``phi_B_LA`` [rad] landing attitude after the plan's Dt_FL; ``v_G_error`` (2,) [m/s]
    v_G(LO) - planned target; ``spine_range`` (2,) [rad] min and max phi_S over the take-off;
    ``theta_TD``, ``phi_B_TD`` [rad] chord angle and rear-trunk pitch at the real touch-down
    (the first toe to reach the ground in the simulated flight; nan without a flight or a
    touch-down); ``peak_leg_torque`` [N m] largest |u| of the back-leg joints;
    ``stop_impact_loss`` [J] kinetic energy the joint stops' plastic impacts dissipated
    (``open_loop_takeoff(..., stops=True)``; 0 otherwise).
    """

    friction: FrictionDemand
    min_lambda_y: float
    pull_time: float
    max_pull: float
    tracking_error: float
    knee_margin: float
    min_front_toe_height: float
    spine_work: float
    spine_peak_torque: float
    leg_work: float
    liftoff_energy_loss: float
    theta_LA: float
    phi_B_LA: float
    v_G_error: np.ndarray
    spine_range: np.ndarray
    theta_TD: float = float("nan")
    phi_B_TD: float = float("nan")
    peak_leg_torque: float = float("nan")
    stop_impact_loss: float = 0.0

    @property
    def mu_needed(self) -> float:
        """Supremum of |lambda_x| / lambda_y over the loaded stance."""
        return self.friction.mu

    @property
    def mu_high_force(self) -> float:
        """Largest |lambda_x| / lambda_y where lambda_y >= half its peak."""
        return self.friction.mu_high


@dataclass(frozen=True)
class TakeoffRun:
    """A simulated take-off ("tracked" or "open_loop"), its lift-off lock and its flight.

    n recorded states (the RK4 steps of the take-off).

    Attributes
    ----------
    mode : str
        ``"tracked"`` or ``"open_loop"``.
    plan : TakeoffPlan
        The plan performed.
    robot : flexspine.Robot
        The world robot.
    gains : (float, float) or None
        (omega_n [rad/s], zeta) of the CoM feedback; None open loop.
    spine : str or spine law
        The spine option.
    t : numpy.ndarray
        (n,) times [s].
    q, qd, qdd : numpy.ndarray
        (n, 12) motion [m, rad; /s; /s^2].
    u : numpy.ndarray
        (n, 8) joint torques applied, joints 4..11 [N m].
    toe_forces : numpy.ndarray
        (n, 4, 2) ground force per toe [N].
    force : numpy.ndarray
        (n, 2) total ground force [N].
    spine_torque : numpy.ndarray
        (n,) spine actuator torque beyond the spring [N m] (0 when passive).
    r_G, v_G : numpy.ndarray
        (n, 2) whole-robot CoM [m] and velocity [m/s].
    r_G_plan, v_G_plan : numpy.ndarray
        (n, 2) the plan's, at the same times.
    L_G : numpy.ndarray
        (n,) angular momentum about G [kg m^2/s].
    liftoff : flexspine.takeoff.liftoff.Liftoff
        After the plastic lock at T_TO.
    flight : flexspine.Trajectory
        The locked flight.
    touchdown_time : float
        [s]; nan if the flight cap came first.
    touchdown_toe : str or None
        The toe that touched down.
    diagnostics : RunDiagnostics
        What the run asked of the robot.
    takeoff_trajectory : flexspine.Trajectory
        The take-off (multipliers in the order of ``constraints``).
    constraints : tuple
        The take-off's rows.
    flight_end : str or None
        ``"touchdown"``, ``"cap"`` (the flight's time cap came first) or ``"no_liftoff"``
        (after the lift-off lock the back toes move into the ground); None without a flight.
    infeasible_reason : str
        Why the run left the model's validity, "" if it did not: a front toe below the ground
        in the take-off, no lift-off, a toe below the ground in the flight (the touch-down
        event only sees toes coming from above), a flight ended by its cap; each names the
        toe, its depth and the time. ``feasible`` is its negation; ``require_feasible()``
        raises :class:`InfeasibleRunError` with it.
    pitch_loop : PitchLoop or None
        The pitch loop's record (``track_takeoff(..., pitch=True)``), else None.
    contact : FrictionContact or None
        The back toes' Coulomb contact of the take-off, or None (held toes). With it
        ``takeoff_trajectory`` is a ``flexspine._contact.ContactTrajectory`` (its
        ``modes``, ``contact_events``) and ``constraints`` are its rows (the front-leg
        locks and the spine row: the toes are not rows); a run whose toes slide has an
        ``infeasible_reason`` starting ``"slide"``.
    stops : tuple of flexspine.limits_sim.StopInterval
        With ``open_loop_takeoff(..., stops=True)``: the joint stops the take-off reached
        (joint, end, impact time, release, the impact's kinetic-energy loss), in time
        order; () otherwise. ``diagnostics.stop_impact_loss`` is their total loss.

    Examples
    --------
    >>> import flexspine
    >>> from flexspine.paper import table5
    >>> run = flexspine.track_takeoff(flexspine.plan_takeoff_for_case(table5()[0]))
    >>> run.mode, run.q.shape[1], run.touchdown_toe
    ('tracked', 12, 'BL')
    """

    mode: str
    plan: TakeoffPlan
    robot: Any
    gains: Optional[Tuple[float, float]]
    spine: Any
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    u: np.ndarray
    toe_forces: np.ndarray
    force: np.ndarray
    spine_torque: np.ndarray
    r_G: np.ndarray
    v_G: np.ndarray
    r_G_plan: np.ndarray
    v_G_plan: np.ndarray
    L_G: np.ndarray
    liftoff: Liftoff
    flight: Any
    touchdown_time: float
    touchdown_toe: Optional[str]
    diagnostics: RunDiagnostics
    takeoff_trajectory: Any = None
    constraints: Tuple[Any, ...] = ()
    flight_end: Optional[str] = None
    infeasible_reason: str = ""
    pitch_loop: Optional["PitchLoop"] = None
    contact: Optional[FrictionContact] = None
    stops: Tuple[Any, ...] = ()

    def __repr__(self) -> str:
        from .._repr import short_repr

        return short_repr(self, v_G_liftoff=self.v_G_liftoff, feasible=self.feasible)

    @property
    def feasible(self) -> bool:
        """True when the run stayed within the model's validity (no :attr:`infeasible_reason`)."""
        return not self.infeasible_reason

    def require_feasible(self) -> "TakeoffRun":
        """This run if it is feasible, else :class:`InfeasibleRunError` naming what happened.

        Returns
        -------
        TakeoffRun
            ``self``.

        Raises
        ------
        InfeasibleRunError
            If the run left the model's validity (:attr:`infeasible_reason`).

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.paper import table5
        >>> plan = flexspine.plan_takeoff_for_case(table5()[0], dt=1e-3)
        >>> run = flexspine.open_loop_takeoff(plan, spine="passive")
        >>> run.feasible, run.flight_end
        (False, 'no_liftoff')
        >>> run.require_feasible()
        Traceback (most recent call last):
        ...
        flexspine.ground.InfeasibleRunError: the open_loop take-off is infeasible: take-off: toes FL, FR below the ground from t = 0.1137 s, deepest 0.2046 m at t = 0.2284 s; no lift-off: ...
        """
        if self.infeasible_reason:
            raise InfeasibleRunError(f"the {self.mode} take-off is infeasible: {self.infeasible_reason}")
        return self

    @property
    def v_G_liftoff(self) -> np.ndarray:
        """(2,) whole-robot CoM velocity at lift-off (after the lock) [m/s]."""
        return self.liftoff.v_G.copy()


def _world(plan: TakeoffPlan, robot: Any, q0: Any, qd0: Any, spine: Any) -> Tuple[Any, np.ndarray, np.ndarray, List[Any]]:
    """World robot, touch-down state (back legs on the plan's toe) and the take-off's rows."""
    if not isinstance(plan, TakeoffPlan):
        raise ValueError(f"plan must be a TakeoffPlan (flexspine.plan_takeoff), got {type(plan).__name__}")
    world = plan.robot if robot is None else robot
    if not hasattr(world, "_model") or not hasattr(world, "total_mass"):
        raise ValueError(f"robot must be a flexspine.Robot, got {type(world).__name__}")
    q = plan.q0 if q0 is None else _state("q0", q0)
    qd = plan.qd0 if qd0 is None else _state("qd0", qd0)
    q, qd = place_back_legs(world, q, qd, plan.c, plan.knee)
    rows: List[Any] = [ToeContact("BL", point=(plan.c, 0.0)), ToeContact("BR", point=(plan.c, 0.0))]
    rows += [JointLock(i, angle=float(q[i])) for i in _FRONT_JOINTS]
    if isinstance(spine, str):
        if spine not in SPINE_OPTIONS:
            raise ValueError(f"spine must be one of {SPINE_OPTIONS} or a spine law (SpineMotion / JointTrajectory "
                             f"on phi_S), got {spine!r}")
        plan_row = plan.constraints[_SPINE_ITEM] if len(plan.constraints) > _SPINE_ITEM else None
        if spine == "prescribed":
            if plan_row is not None:
                if isinstance(plan_row, JointLock):
                    plan_row = JointLock("phi_S", angle=float(q[3]))
                rows.append(plan_row)
    else:
        row = _spine_row(spine, q, qd)
        if row is not None:
            rows.append(row)
    return world, q, qd, rows


def _flag(name: str, value: Any) -> bool:
    """``value`` as a bool: True/False only (not "no", 0 or None)."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise ValueError(f"{name} must be True or False, got {value!r} ({type(value).__name__})")


def _gains(gains: Any) -> Tuple[float, float]:
    try:
        wn, zeta = (float(v) for v in gains)
    except (TypeError, ValueError):
        raise ValueError(f"gains must be (natural frequency [rad/s], damping ratio), got {gains!r}") from None
    for name, v in (("gains natural frequency", wn), ("gains damping ratio", zeta)):
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"{name} must be finite and >= 0, got {v}")
    return wn, zeta


def _contact_check(contact: Any) -> Optional[FrictionContact]:
    """``contact`` validated: None, or a FrictionContact on the back toes BL and BR."""
    if contact is None:
        return None
    if not isinstance(contact, FrictionContact):
        raise ValueError(f"contact must be None or a flexspine.FrictionContact on the back toes (BL, BR), "
                         f"got {type(contact).__name__}")
    if set(contact.toes) != {"BL", "BR"}:
        raise ValueError(f"contact must be a FrictionContact on the back toes BL and BR (the take-off's stance), "
                         f"got toes {contact.toes}")
    return contact


def _simulate_contact(world: Any, q: np.ndarray, qd: np.ndarray, rows: Sequence[Any], contact: FrictionContact,
                      T: float, step: float, torques: Any, drive: Optional[tuple], limits: Any = None) -> Any:
    """The take-off with the back toes in Coulomb contact: the rows after the two toe rows
    (with ``limits``, their joint ranges as stops)."""
    from .._contact import simulate_contact

    return simulate_contact(world, q, qd, contact, t_end=float(T), dt=float(step), t0=0.0, constraints=list(rows[2:]),
                            torques=torques, drive=drive, stabilization=None, project=True, record_every=1,
                            constraint_tol=1e-6, energy_tol=1e-2, limits=limits, apply_limits=("stops",))


def _simulate_stops(world: Any, q: np.ndarray, qd: np.ndarray, rows: Sequence[Any], plan: TakeoffPlan) -> Tuple[Any, Any]:
    """The open loop with the world robot's joint ranges as stops (the plan's torque table).

    Returns the phases joined into one Trajectory over ``rows`` (the stops' own lock rows
    left out: a held stop's lock is structural, docs/limits.md) and the StopRun."""
    from ..limits import Limits
    from ..limits_sim import simulate_with_stops
    from ..trajectory import Trajectory

    if not isinstance(getattr(world, "limits", None), Limits):
        raise ValueError("stops=True needs a robot with limits (its joint ranges are the stops): the world robot "
                         "has limits=None; give robot=flexspine.Robot.bqr3() or robot.replace(limits=...)")
    run = simulate_with_stops(world, q, qd, t_end=float(plan.duration), dt=plan.dt, constraints=list(rows),
                              torques=(plan.t, plan.u_ff), limits=world.limits, saturate=False, stabilization=None,
                              project=True)
    m = sum(int(r.rows) for r in rows)
    ph = run.phases
    tr = Trajectory(t=run.t, q=run.q, qd=run.qd, qdd=np.concatenate([p.qdd for p in ph]), u=run.u,
                    multipliers=np.concatenate([p.multipliers[:, :m] for p in ph]),
                    toe_forces=np.concatenate([p.toe_forces for p in ph]), event="t_end", event_toe=None,
                    event_time=float(ph[-1].t[-1]), h=float(ph[-1].h), constraints=tuple(rows))
    return tr, run


def _finish(mode: str, plan: TakeoffPlan, world: Any, gains: Optional[Tuple[float, float]], spine: Any, tr: Any,
            rows: Sequence[Any], dt: float, flight: bool, pitch_loop: Optional["PitchLoop"] = None,
            contact: Optional[FrictionContact] = None, stops: Tuple[Any, ...] = ()) -> TakeoffRun:
    t, q, qd, qdd = tr.t, tr.q, tr.qd, tr.qdd
    n = t.size
    force = tr.toe_forces.sum(axis=1)
    has_spine_row = len(rows) > _SPINE_ITEM
    # the spine row's multiplier: after 2 toes (4 rows) and 4 locks, or after the locks alone with contact
    spine_col = 4 if contact is not None else 8
    spine_torque = tr.multipliers[:, spine_col].copy() if has_spine_row else np.zeros(n)
    r_G = np.asarray(world.com(q), dtype=float)
    v_G = np.asarray(world.com_velocity(q, qd), dtype=float)
    r_ref, v_ref = plan.reference(t)
    mom = np.asarray(world.momentum(q, qd), dtype=float)
    toes = np.asarray(world.toe_positions(q), dtype=float)
    lo = lock_at_liftoff(world, float(t[-1]), q[-1], qd[-1], plan.flight_time)
    # the model's validity: toes above the ground, a lift-off, a flight that ends by a touch-down
    reasons = []
    take = below_ground(t, toes[:, :, 1], "take-off", (0, 1))
    if take:
        reasons.append(take)
    slid = slide_reason(world, tr, "take-off") if contact is not None else ""
    if slid:
        reasons.append(slid)
    back_vy = float(np.max(np.asarray(world.toe_velocities(lo.q, lo.qd), dtype=float)[2:4, 1]))
    lifts = back_vy > 0.0
    if not lifts:
        reasons.append(f"no lift-off: after the lift-off lock the back toes move into the ground "
                       f"(v_y = {back_vy:.4g} m/s)")
    end: Optional[str]   # how the flight ended; None with no flight simulated
    if flight:
        fl = simulate_flight(world, lo, dt=dt)
        td_time = float(fl.event_time) if fl.event == "touchdown" else float("nan")
        td_toe = fl.event_toe if fl.event == "touchdown" else None
        end = "touchdown" if fl.event == "touchdown" else "cap"
        air = below_ground(fl.t, np.asarray(world.toe_positions(fl.q), dtype=float)[:, :, 1], "flight")
        if air:
            reasons.append(air)
        if end == "cap":
            reasons.append(f"flight: reached its cap of {float(fl.t[-1] - fl.t[0]):.4g} s without a touch-down")
        if not lifts:
            end = "no_liftoff"
    else:
        fl, td_time, td_toe = None, float("nan"), None
        end = None if lifts else "no_liftoff"
    theta_td = phi_b_td = float("nan")
    if fl is not None and fl.event == "touchdown":
        theta_td, phi_b_td = float(chord_angle(world, fl.q[-1])), float(fl.q[-1][2])
    ly = force[:, 1]
    neg = ly < 0.0
    once = np.concatenate([[True], np.diff(t) > 0.0])   # a contact run records a mode change twice
    dts = np.gradient(t) if n > 1 else np.zeros(n)
    diag = RunDiagnostics(
        friction=sampled_friction_demand(t[once], force[once]),
        min_lambda_y=float(np.min(ly)),
        pull_time=float(np.sum(dts[neg])),
        max_pull=float(max(0.0, -np.min(ly))),
        tracking_error=float(np.max(np.linalg.norm(r_G - r_ref, axis=1))),
        knee_margin=float(np.min(np.abs(q[:, [k for _, k in BACK_LEGS]]))),
        min_front_toe_height=float(np.min(toes[:, 0:2, 1])),
        spine_work=_work(spine_torque * qd[:, 3], t),
        spine_peak_torque=float(np.max(np.abs(spine_torque))),
        leg_work=_work(np.sum(tr.u[:, 4:8] * qd[:, 8:12], axis=1), t),
        liftoff_energy_loss=lo.energy_loss,
        theta_LA=lo.theta_LA,
        phi_B_LA=lo.phi_B_LA,
        v_G_error=lo.v_G - plan.target,
        spine_range=np.array([float(np.min(q[:, 3])), float(np.max(q[:, 3]))]),
        theta_TD=theta_td,
        phi_B_TD=phi_b_td,
        peak_leg_torque=float(np.max(np.abs(tr.u[:, 4:8]))),
        stop_impact_loss=float(sum(st.impact_loss for st in stops)),
    )
    return TakeoffRun(mode=mode, plan=plan, robot=world, gains=gains, spine=spine, t=t, q=q, qd=qd, qdd=qdd,
                      u=tr.u.copy(), toe_forces=tr.toe_forces.copy(), force=force, spine_torque=spine_torque,
                      r_G=r_G, v_G=v_G, r_G_plan=r_ref, v_G_plan=v_ref, L_G=mom[:, 2].copy(), liftoff=lo, flight=fl,
                      touchdown_time=td_time, touchdown_toe=td_toe, diagnostics=diag, takeoff_trajectory=tr,
                      constraints=tuple(rows[2:] if contact is not None else rows), flight_end=end,
                      infeasible_reason="; ".join(reasons), pitch_loop=pitch_loop, contact=contact,
                      stops=tuple(stops))


# ----------------------------------------------------------------------------- the pitch loop
@dataclass(frozen=True)
class PitchLoop:
    """What the pitch loop did: K updates at times ``times``.

    Attributes
    ----------
    times : numpy.ndarray
        (K,) update times [s] (RK4 step boundaries, k T_TO / K).
    coefficients : numpy.ndarray
        (K, 3) mode coefficients (p_x, p_y, p_th) [N s] in force after each update.
    mass_scales : numpy.ndarray
        (K, 6) the controller's scales of the masses (rear trunk, front trunk, legs) and of
        the inertias (same groups) at each update (1 at the first: nothing measured yet).
    predicted : numpy.ndarray
        (K, 3) predicted (v_Gx [m/s], v_Gy [m/s], theta_TD [rad]) after each update.
    target : numpy.ndarray
        (3,) the targets: the plan's v_G,LO and its landing attitude (``theta_la``, or the
        plan's theta_LA for a fixed toe).
    modes : numpy.ndarray
        (3, H, 2) sine coefficients [N per N s] of the three modes (harmonics n w, n = 1..H).
    """

    times: np.ndarray
    coefficients: np.ndarray
    mass_scales: np.ndarray
    predicted: np.ndarray
    target: np.ndarray
    modes: np.ndarray


def touchdown_attitude(robot: Any, lo: Liftoff) -> Tuple[float, float, int]:
    """The locked robot's first touch-down after ``lo``, in closed form.

    The locked robot is one rigid body: G flies ballistically and every point turns about
    it at ``omega``, so a toe at ``p_i`` from G at lift-off is at height
    ``y_G + v_y tau - g tau^2 / 2 + sin(omega tau) p_ix + cos(omega tau) p_iy``. The first
    toe to come down to 0 after having been above the ground by 1e-6 m (the core's
    touch-down event) ends the flight; its time is bisected to round-off.

    Parameters
    ----------
    robot : flexspine.Robot
        The robot that lifted off.
    lo : Liftoff
        The state after the lift-off lock.

    Returns
    -------
    theta_TD : float
        Chord angle at the touch-down [rad] (nan if no toe lands within ``2 Dt_FL + 0.5`` s).
    tau : float
        Flight time [s] (nan likewise).
    toe : int
        Index of the landing toe (FL, FR, BL, BR = 0..3; -1 likewise).

    Examples
    --------
    >>> import flexspine
    >>> from flexspine.paper import table5
    >>> from flexspine.takeoff.liftoff import simulate_flight
    >>> plan = flexspine.plan_takeoff_for_case(table5()[1])
    >>> th, tau, toe = touchdown_attitude(plan.robot, plan.liftoff)
    >>> fl = simulate_flight(plan.robot, plan.liftoff, dt=plan.dt)
    >>> bool(abs(tau - (fl.t[-1] - fl.t[0])) < 1e-9), toe, fl.event_toe
    (True, 0, 'FL')
    """
    from ..numerics.roots import bisect_sign

    P = np.asarray(robot.toe_positions(lo.q), dtype=float) - lo.r_G
    g, w = float(robot.g), float(lo.omega)
    y0, vy = float(lo.r_G[1]), float(lo.v_G[1])
    cap = 2.0 * lo.flight_time + 0.5
    tau = np.linspace(0.0, cap, 4001)
    ang = w * tau
    y = (y0 + vy * tau - 0.5 * g * tau * tau)[:, None] + np.sin(ang)[:, None] * P[None, :, 0] \
        + np.cos(ang)[:, None] * P[None, :, 1]
    armed = np.maximum.accumulate(y > 1e-6, axis=0)
    hit = armed & (y <= 0.0)
    best: Tuple[float, int] = (float("nan"), -1)
    for i in range(4):
        if not hit[:, i].any():
            continue
        j = int(np.argmax(hit[:, i]))

        def height(x: float, i: int = i) -> float:
            return y0 + vy * x - 0.5 * g * x * x + math.sin(w * x) * P[i, 0] + math.cos(w * x) * P[i, 1]

        a = float(tau[j - 1])
        x = bisect_sign(height, a, float(tau[j]), height(a)) if a > 0.0 else float(tau[j])
        if best[1] < 0 or x < best[0]:
            best = (x, i)
    if best[1] < 0:
        return float("nan"), float("nan"), -1
    return float(lo.theta + w * best[0]), best[0], best[1]


def _pitch_modes(plan: TakeoffPlan) -> np.ndarray:
    """(3, H, 2) sine coefficients of the modes s e_x, s e_y and s (cos w t - c_w) e_y."""
    a = np.asarray(plan.planned.sin, dtype=float)[:2, 1] / float(plan.planned.impulse[1])
    w, T = float(plan.planned.omega), float(plan.duration)
    H = max(3, int(plan.planned.sin.shape[0]))
    modes = np.zeros((3, H, 2))
    modes[0, :2, 0] = a
    modes[1, :2, 1] = a
    # s cos(w t) = a1/2 sin 2wt + a2/2 (sin wt + sin 3wt)   (sin(nx) cos x = (sin (n+1)x + sin (n-1)x) / 2)
    b = np.array([0.5 * a[1], 0.5 * a[0], 0.5 * a[1]])
    c_w = sum(b[n] * (1.0 - math.cos((n + 1) * w * T)) / ((n + 1) * w) for n in range(3))  # int s = 1
    modes[2, :3, 1] = b
    modes[2, :2, 1] -= c_w * a
    return modes


def _sine_integrals(omega: float, sin: np.ndarray, t: float) -> Tuple[np.ndarray, np.ndarray]:
    """(int_0^t, int_0^t int_0^s) of ``sum sin[n-1] sin(n omega t)``, each (2,)."""
    n = np.arange(1, sin.shape[0] + 1, dtype=float)[:, None] * omega
    one = np.sum(sin * (1.0 - np.cos(n * t)) / n, axis=0)
    two = np.sum(sin * (t / n - np.sin(n * t) / (n * n)), axis=0)
    return one, two


#: The controller's mass groups: rear trunk, front trunk, the eight leg links (bodies of docs/model.md 3).
_GROUPS = ((0,), (1,), tuple(range(2, 10)))


def _group_masses(robot: Any) -> np.ndarray:
    return np.array([float(robot.m_bB), float(robot.m_bF), 4.0 * (float(robot.m1) + float(robot.m2))])


def _body_params(robot: Any) -> Tuple[np.ndarray, np.ndarray]:
    """(10,) masses and (10,) inertias of the bodies (docs/model.md 3 order)."""
    m = [float(robot.m_bB), float(robot.m_bF)] + [float(robot.m1), float(robot.m2)] * 4
    J = [float(robot.J_bB), float(robot.J_bF)] + [float(robot.J1), float(robot.J2)] * 4
    return np.array(m), np.array(J)


def _scaled(robot: Any, s: np.ndarray) -> Any:
    """``robot`` with the masses (s[0:3]) and inertias (s[3:6]) of rear trunk, front trunk, legs scaled."""
    return robot.replace(m_bB=s[0] * robot.m_bB, m_bF=s[1] * robot.m_bF, m1=s[2] * robot.m1, m2=s[2] * robot.m2,
                         J_bB=s[3] * robot.J_bB, J_bF=s[4] * robot.J_bF, J1=s[5] * robot.J1, J2=s[5] * robot.J2)


#: Weight of the prior (scale 1) in the identification, against rows normalised to O(1).
_PRIOR_WEIGHT = 1e-3


def _identify(model: Any, measured: Sequence[Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]],
              impulse: np.ndarray, dv: np.ndarray) -> np.ndarray:
    """Mass and inertia scales s (6,) of the model's groups from what the controller measures.

    ``measured``: per update pose (q, qd, r_G, v_G, Delta L_G) with the measured CoM, its
    velocity and the change of the angular momentum about G since touch-down, integrated
    from the toe forces (``L_G' = sum (P_toe - r_G) x lambda_toe``). Rows (least squares,
    normalised, with a weak prior s = 1):

    - total mass: ``sum_i s_i m_i = (a . I) / (a . a)``, ``a = v_G(t) - v_G(0) + g t e_y``;
    - CoM at every pose: ``sum_i s_i sum_(b in i) m_b (r_b(q) - r_G) = 0``;
    - angular momentum about the measured G at every pose, less its value at touch-down:
      ``sum_i s_i sum_b m_b (r_b - r_G) x (v_b - v_G) + s_(3+i) sum_b J_b omega_b = Delta L_G``.
    """
    mb, Jb = _body_params(model)
    m_tot = float(mb.sum())
    m_hat = float(dv @ impulse) / float(dv @ dv)
    rows: List[np.ndarray] = [np.concatenate([_group_masses(model), np.zeros(3)]) / m_tot]
    rhs: List[float] = [m_hat / m_tot]
    ang0: Optional[np.ndarray] = None
    for q, qd, g, vg, dL in measured:
        body = np.asarray(model.body_positions(q), dtype=float)
        vel = np.asarray(model.body_velocities(q, qd), dtype=float)
        rel, vrel = body[:, :2] - g, vel[:, :2] - vg
        for axis in range(2):
            row = np.zeros(6)
            for i, grp in enumerate(_GROUPS):
                row[i] = sum(mb[b] * rel[b, axis] for b in grp)
            rows.append(row / (0.01 * m_tot))
            rhs.append(0.0)
        cross = rel[:, 0] * vrel[:, 1] - rel[:, 1] * vrel[:, 0]
        ang = np.zeros(6)
        for i, grp in enumerate(_GROUPS):
            ang[i] = sum(mb[b] * cross[b] for b in grp)
            ang[3 + i] = sum(Jb[b] * vel[b, 2] for b in grp)
        if ang0 is None:
            ang0 = ang
            continue
        rows.append((ang - ang0) / 0.01)
        rhs.append(dL / 0.01)
    A = np.vstack(rows + [_PRIOR_WEIGHT * np.eye(6)])
    y = np.concatenate([np.array(rhs), _PRIOR_WEIGHT * np.ones(6)])
    x, *_ = np.linalg.lstsq(A, y, rcond=None)
    if not (np.all(np.isfinite(x)) and np.all(x > 0.2) and np.all(x < 5.0)):
        # an ill-posed estimate: one scale for the whole robot, from the total mass
        x = np.full(6, m_hat / m_tot)
    return x


def _pitch_check(pitch: Any, updates: Any) -> Tuple[bool, int]:
    pitch = _flag("pitch", pitch)
    if isinstance(updates, (bool, np.bool_)) or not isinstance(updates, (int, np.integer)):
        raise ValueError(f"pitch_updates must be an integer in [1, {MAX_PITCH_UPDATES}], got {updates!r}")
    if not 1 <= int(updates) <= MAX_PITCH_UPDATES:
        raise ValueError(f"pitch_updates must be in [1, {MAX_PITCH_UPDATES}], got {updates}")
    return pitch, int(updates)


def _merge(segments: List[dict], rows: Sequence[Any]) -> Any:
    """One take-off Trajectory from consecutive core segments (a segment's first row is the previous one's last)."""
    from ..trajectory import Trajectory

    keys = ("t", "q", "qd", "qdd", "u", "multipliers")
    d = dict(segments[-1])
    for key in keys:
        d[key] = np.concatenate([segments[0][key]] + [seg[key][1:] for seg in segments[1:]])
    stage = np.concatenate([segments[0]["stage_u"]] + [seg["stage_u"][1:] for seg in segments[1:]])
    tr = Trajectory._from_core(d, list(rows))
    object.__setattr__(tr, "stage_u", stage)
    return tr


def _pitch_track(plan: TakeoffPlan, world: Any, q: np.ndarray, qd: np.ndarray, rows: List[Any], kp: float,
                 kd: float, step: float, updates: int) -> Tuple[Any, PitchLoop]:
    """The take-off under the CoM loop and the pitch loop (module docstring)."""
    from .. import ConstraintError, SimulationError

    T = float(plan.duration)
    n = max(1, int(math.ceil(T / step - 1e-9)))
    h = T / n
    idx = sorted({int(round(k * n / updates)) for k in range(updates)}) + [n]
    modes = _pitch_modes(plan)
    H = modes.shape[1]
    base = np.zeros((H, 2))
    base[:plan.planned.sin.shape[0]] = plan.planned.sin
    cos = np.zeros((H, 2))
    cos[:plan.planned.cos.shape[0]] = plan.planned.cos
    omega, m_plan, g = float(plan.planned.omega), float(plan.mass), float(plan.robot.g)
    target = np.array([plan.target[0], plan.target[1],
                       plan.theta_la if plan.theta_la is not None else plan.liftoff.theta_LA])
    ey = np.array([0.0, 1.0])
    spec = specs(list(rows))
    p = np.zeros(3)
    s = np.ones(6)
    r0, v0 = plan.r_G[0].copy(), plan.v_G[0].copy()
    model = plan.robot
    qk, qdk = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
    v_start = np.asarray(world.com_velocity(qk, qdk), dtype=float)
    measured = [(qk, qdk, np.asarray(world.com(qk), dtype=float), v_start, 0.0)]
    impulse = np.zeros(2)
    d_L = 0.0
    toe_point = np.array([plan.c, 0.0])
    share = np.asarray(plan.planned.sin, dtype=float)[:2, 1] / float(plan.planned.impulse[1])
    segments: List[dict] = []
    rec_t, rec_p, rec_s, rec_y = [], [], [], []

    def drive(pp: np.ndarray, r_0: np.ndarray, v_0: np.ndarray, scale: float) -> tuple:
        sin = base + np.tensordot(pp, modes, axes=1)
        return ("toe_force", omega, (scale * sin).tolist(), (scale * cos).tolist(), r_0.tolist(), v_0.tolist(),
                scale * m_plan, g, kp, kd)

    def rebase(dp: np.ndarray, tk: float, r_0: np.ndarray, v_0: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        # keep the reference continuous at tk: r_ref, v_ref unchanged there by the new modes
        one, two = _sine_integrals(omega, np.tensordot(dp, modes, axes=1), tk)
        return r_0 - two / m_plan + one * tk / m_plan, v_0 - one / m_plan

    for k in range(len(idx) - 1):
        tk, t_next = idx[k] * h, idx[k + 1] * h
        if k > 0:
            dv = np.asarray(world.com_velocity(qk, qdk), dtype=float) - v_start + g * tk * ey
            s = _identify(plan.robot, measured, impulse, dv)
            model = _scaled(plan.robot, s)
        scale = float(_group_masses(model).sum() / _group_masses(plan.robot).sum())
        left = 1.0 - float(_sine_integrals(omega, np.column_stack([share, share]), tk)[0][0])
        free = (0, 1, 2) if left >= PITCH_FULL_SHARE else (2,)

        def predict(pp: np.ndarray, now: Tuple[np.ndarray, np.ndarray, np.ndarray], t_k: float = tk,
                    mdl: Any = model, q_k: np.ndarray = qk, qd_k: np.ndarray = qdk,
                    sc: float = scale) -> Tuple[np.ndarray, Tuple[np.ndarray, np.ndarray]]:
            """Predicted (v_Gx, v_Gy, theta_TD) with modes pp from t_k on (modes ``now`` = (p, r0, v0) in
            force so far), and the reference that keeps continuous."""
            ref = rebase(pp - now[0], t_k, now[1], now[2])
            d = mdl._model.simulate_driven(q_k, qd_k, spec, drive(pp, ref[0], ref[1], sc), t_k, T, h, None, True)
            lo = lock_at_liftoff(mdl, T, d["q"][-1], d["qd"][-1], plan.flight_time)
            return np.array([lo.v_G[0], lo.v_G[1], touchdown_attitude(mdl, lo)[0]]), ref

        y = target
        try:
            for _ in range(3 if k == 0 else 1):
                now = (p, r0, v0)
                y, _ = predict(p, now)
                if not np.all(np.isfinite(y)):
                    break
                J = np.empty((3, len(free)))
                for c, j in enumerate(free):
                    e = p.copy()
                    e[j] += 1.0
                    J[:, c] = predict(e, now)[0] - y
                if len(free) == 3:
                    dp_free = np.linalg.solve(J, target - y)
                else:
                    dp_free = np.array([(target[2] - y[2]) / J[2, 0]])
                if not np.all(np.isfinite(dp_free)):
                    break
                p_new = p.copy()
                p_new[list(free)] += dp_free
                y, (r0, v0) = predict(p_new, now)
                p = p_new
                if abs(y[2] - target[2]) < 1e-7 and len(free) == 1:
                    break
        except (ConstraintError, SimulationError, np.linalg.LinAlgError):
            pass      # no usable prediction here: keep the modes in force
        rec_t.append(tk)
        rec_p.append(p.copy())
        rec_s.append(s.copy())
        rec_y.append(np.asarray(y, dtype=float).copy())
        seg = world._model.simulate_driven(qk, qdk, spec, drive(p, r0, v0, scale), tk, t_next, h, None, True)
        segments.append(seg)
        lam = seg["multipliers"][:, 0:2] + seg["multipliers"][:, 2:4]
        impulse = impulse + np.array([cumulative_integral(seg["t"], lam[:, i])[-1] for i in range(2)])
        arm = toe_point - np.asarray(world.com(seg["q"]), dtype=float)
        d_L += float(cumulative_integral(seg["t"], arm[:, 0] * lam[:, 1] - arm[:, 1] * lam[:, 0])[-1])
        qk, qdk = np.ascontiguousarray(seg["q"][-1]), np.ascontiguousarray(seg["qd"][-1])
        measured.append((qk, qdk, np.asarray(world.com(qk), dtype=float),
                         np.asarray(world.com_velocity(qk, qdk), dtype=float), d_L))
    loop = PitchLoop(times=np.array(rec_t), coefficients=np.array(rec_p), mass_scales=np.array(rec_s),
                     predicted=np.array(rec_y), target=target, modes=modes)
    return _merge(segments, rows), loop


def track_takeoff(plan: TakeoffPlan, *, robot: Any = None, q0: Any = None, qd0: Any = None,
                  gains: Sequence[float] = DEFAULT_GAINS, spine: Any = "prescribed", dt: Optional[float] = None,
                  flight: bool = True, pitch: bool = False, pitch_updates: int = DEFAULT_PITCH_UPDATES,
                  contact: Optional[FrictionContact] = None) -> TakeoffRun:
    """Simulate a take-off plan with feedback on the whole-robot CoM (docs/model.md section 8).

    The back-leg torques are chosen at every RK4 stage so that the toe force equals the
    planned force plus a PD term on the CoM error (module docstring). Without ``pitch``
    nothing feeds back the trunk's attitude; with it the pitch loop re-shapes the planned
    force so that the robot lands at the plan's attitude at the real touch-down.

    Parameters
    ----------
    plan : TakeoffPlan
        The plan tracked.
    robot : flexspine.Robot, optional
        The world robot (default the plan's): may differ from the plan's (model error).
    q0, qd0 : array_like, optional
        (12,) world touch-down state [m, rad; m/s, rad/s] (default the plan's); the back legs are placed on the
        plan's toe point with the toes at rest.
    gains : (float, float)
        Natural frequency omega_n [rad/s] and damping ratio zeta of the CoM feedback
        (default 25 rad/s, critically damped); (0, 0) applies the planned force alone.
    spine : "prescribed", "passive", or a spine law
        "prescribed": the plan's spine row (its law, or the rigid trunk's lock);
        "passive": no spine actuator (the world robot's spring k_s alone, also for a rigid
        plan); or a SpineMotion / JointTrajectory prescribed by the actuator.
    dt : float, optional
        RK4 step [s] (default the plan's).
    flight : bool
        Also simulate the locked flight until a toe reaches the ground.
    pitch : bool
        Add the pitch loop (module docstring; docs/consistent-takeoff.md): the planned
        force's three modes re-solved at ``pitch_updates`` instants for the plan's v_G,LO
        and its landing attitude (``theta_la``) at the real touch-down. The run's
        ``pitch_loop`` records it.
    pitch_updates : int
        Number of pitch-loop updates, at t = k T_TO / n (k = 0 .. n - 1), 1 to
        MAX_PITCH_UPDATES (64).
    contact : FrictionContact, optional
        The back toes BL, BR in unilateral Coulomb contact instead of held (module
        docstring; docs/contact.md): the law is evaluated at every stage as if the
        contact toes were held where they are, its torques act on the toes as they are. A
        run whose toes slide is marked infeasible (reason ``slide``). Not with ``pitch``.

    Returns
    -------
    TakeoffRun

    Raises
    ------
    ValueError
        A malformed plan, robot, state, gain or spine option; a non-finite input; a ``dt``
        outside [T_TO / MAX_TAKEOFF_STEPS, T_TO / 50]; ``flight`` or ``pitch`` not a bool;
        ``pitch_updates`` not an integer in [1, 64]; ``contact`` not a FrictionContact on
        BL and BR, or given with ``pitch=True`` (the pitch loop's predictions and its
        segment restarts hold the toes).
    flexspine.ContactError
        With ``contact``: a contact state the rigid model does not decide (docs/contact.md,
        mode selection), e.g. both back toes reaching lambda_n = 0 together in mid-stance.

    A run that leaves the model's validity is returned marked (``feasible`` False,
    ``infeasible_reason``; :meth:`TakeoffRun.require_feasible` raises).

    Examples
    --------
    >>> import flexspine
    >>> from flexspine.paper import table5
    >>> plan = flexspine.plan_takeoff_for_case(table5()[0])
    >>> qd0 = plan.qd0.copy(); qd0[1] -= 0.2          # touch-down 0.2 m/s faster downwards
    >>> run = flexspine.track_takeoff(plan, qd0=qd0)
    >>> bool(abs(run.v_G_liftoff[1] / plan.target[1] - 1.0) < 0.03)
    True
    """
    flight = _flag("flight", flight)
    world, q, qd, rows = _world(plan, robot, q0, qd0, spine)
    wn, zeta = _gains(gains)
    try:
        step = plan.dt if dt is None else float(dt)
    except (TypeError, ValueError):
        raise ValueError(f"dt must be a time step [s], got {dt!r}") from None
    lo_dt = plan.duration / MAX_TAKEOFF_STEPS
    if not (math.isfinite(step) and lo_dt <= step <= plan.duration / 50):
        raise ValueError(f"dt must be finite and in [T_TO / {MAX_TAKEOFF_STEPS}, T_TO / 50] = [{lo_dt:.3g}, "
                         f"{plan.duration / 50:.3g}] s (MAX_TAKEOFF_STEPS to 50 RK4 steps), got {dt!r}")
    use_pitch, updates = _pitch_check(pitch, pitch_updates)
    contact = _contact_check(contact)
    if use_pitch:
        if contact is not None:
            raise ValueError("contact (Coulomb toes) is not available with pitch=True: the pitch loop predicts and "
                             "restarts the stance with held toes; give pitch=False or contact=None")
        tr, loop = _pitch_track(plan, world, q, qd, rows, wn * wn, 2.0 * zeta * wn, step, updates)
        return _finish("tracked", plan, world, (wn, zeta), spine, tr, rows, step, flight, loop)
    drive = plan.drive(wn * wn, 2.0 * zeta * wn)
    if contact is not None:
        tr = _simulate_contact(world, q, qd, rows, contact, plan.duration, step, (None, None), drive)
        return _finish("tracked", plan, world, (wn, zeta), spine, tr, rows, step, flight, contact=contact)
    tr = _simulate(world, q, qd, rows, drive, plan.duration, step)
    return _finish("tracked", plan, world, (wn, zeta), spine, tr, rows, step, flight)


def open_loop_takeoff(plan: TakeoffPlan, *, robot: Any = None, q0: Any = None, qd0: Any = None,
                      spine: Any = "prescribed", flight: bool = True,
                      contact: Optional[FrictionContact] = None, stops: bool = False) -> TakeoffRun:
    """Apply the plan's feed-forward torques open loop (at the plan's RK4 stages and step).

    Parameters
    ----------
    plan : TakeoffPlan
        The plan replayed (its ``stage_u`` and ``dt``).
    robot : flexspine.Robot, optional
        The world robot (default the plan's).
    q0, qd0 : array_like, optional
        (12,) world touch-down state (default the plan's), as in :func:`track_takeoff`.
    spine : "prescribed", "passive", or a spine law
        As in :func:`track_takeoff`.
    flight : bool
        Also simulate the locked flight until a toe reaches the ground.
    contact : FrictionContact, optional
        The back toes BL, BR in unilateral Coulomb contact instead of held (module
        docstring; docs/contact.md). The torques are then the plan's torque table
        ``(plan.t, plan.u_ff)``, linear between the plan's steps, not its per-stage
        table (which cannot take contact events): on the plan's own robot with a large mu
        the run is the plan to the table's interpolation error (O(dt^2)). A run whose toes
        slide is marked infeasible (reason ``slide``).
    stops : bool
        The world robot's joint ranges (``robot.limits``) as unilateral stops during the
        take-off (:func:`flexspine.limits_sim.simulate_with_stops`): a joint reaching an end
        of its range takes the plastic impact onto it (its kinetic-energy loss in
        ``run.stops`` and ``diagnostics.stop_impact_loss``), is held there while the stop
        pushes and released when it would pull. The torques are then the plan's torque
        table as with ``contact`` (the per-stage table cannot take the stops' events), not
        clipped to the motors (``check_feasibility`` reads their envelopes). With
        ``contact`` the stops are those of the friction run (docs/contact.md, "Joint stops
        and motors in a friction run"; the events in ``run.takeoff_trajectory.contact_events``).

    Returns
    -------
    TakeoffRun

    Raises
    ------
    ValueError
        A malformed plan, robot, state or spine option; a non-finite input; ``flight`` not a
        bool; ``contact`` not a FrictionContact on BL and BR; ``stops`` not a bool or with a
        world robot without limits; a joint starting outside its range.
    flexspine.ContactError
        With ``contact``: a contact state the rigid model does not decide (docs/contact.md,
        mode selection), e.g. both back toes reaching lambda_n = 0 together in mid-stance.

    A run that leaves the model's validity is returned marked (``feasible`` False,
    ``infeasible_reason``; :meth:`TakeoffRun.require_feasible` raises).

    Examples
    --------
    >>> import flexspine
    >>> from flexspine.paper import table5
    >>> plan = flexspine.plan_takeoff_for_case(table5()[2])
    >>> run = flexspine.open_loop_takeoff(plan)
    >>> bool(abs(run.v_G_liftoff - plan.v_G_liftoff).max() < 1e-9)
    True
    """
    flight = _flag("flight", flight)
    use_stops = _flag("stops", stops)
    world, q, qd, rows = _world(plan, robot, q0, qd0, spine)
    contact = _contact_check(contact)
    if use_stops:
        if contact is not None:
            from ..limits import Limits

            if not isinstance(getattr(world, "limits", None), Limits):
                raise ValueError("stops=True needs a robot with limits (its joint ranges are the stops): the world "
                                 "robot has limits=None; give robot=flexspine.Robot.bqr3() or robot.replace(limits=...)")
            tr = _simulate_contact(world, q, qd, rows, contact, plan.duration, plan.dt, (plan.t, plan.u_ff), None,
                                   limits=world.limits)
            return _finish("open_loop", plan, world, None, spine, tr, rows, plan.dt, flight, contact=contact,
                           stops=tr.stops)
        tr, stop_run = _simulate_stops(world, q, qd, rows, plan)
        return _finish("open_loop", plan, world, None, spine, tr, rows, plan.dt, flight, stops=stop_run.stops)
    if contact is not None:
        tr = _simulate_contact(world, q, qd, rows, contact, plan.duration, plan.dt, (plan.t, plan.u_ff), None)
        return _finish("open_loop", plan, world, None, spine, tr, rows, plan.dt, flight, contact=contact)
    tr = _simulate(world, q, qd, rows, ("stages", plan.stage_u.tolist()), plan.duration, plan.dt)
    return _finish("open_loop", plan, world, None, spine, tr, rows, plan.dt, flight)
