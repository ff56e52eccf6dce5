"""flexspine.feasibility: a run checked against its robot's limits.

Synthetic trajectories exercise each reason (a joint out of its range, a torque beyond
its motor's envelope, a ground that pulls, friction beyond mu, a toe below the ground, a
non-finite state); the real case is the passive-spine take-off, whose spine runs far
beyond its range.
"""

import math

import numpy as np
import pytest

import flexspine
from flexspine import JointLock, JointTrajectory, Robot, ToeContact, Trajectory
from flexspine.feasibility import KINDS, Feasibility, check_feasibility

DEG = math.pi / 180
ROBOT = Robot.bqr3()
LIM = ROBOT.limits
#: A pose in the air inside every range (front legs folded as eq. 23).
Q_AIR = np.array([0, 1.0, 0, 0, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8])
N = 21
T = np.linspace(0.0, 0.2, N)


def make(q=None, qd=None, u=None, forces=None, constraints=(), multipliers=None, t=T):
    n = t.size
    q = np.tile(Q_AIR, (n, 1)) if q is None else q
    qd = np.zeros((n, 12)) if qd is None else qd
    u = np.zeros((n, 8)) if u is None else u
    forces = np.zeros((n, 4, 2)) if forces is None else forces
    rows = sum(c.rows for c in constraints)
    multipliers = np.zeros((n, rows)) if multipliers is None else multipliers
    return Trajectory(t=t, q=q, qd=qd, qdd=np.zeros((n, 12)), u=u, multipliers=multipliers, toe_forces=forces,
                      event="t_end", event_toe=None, event_time=float(t[-1]), h=float(t[1] - t[0]),
                      constraints=tuple(constraints))


def only(result, kind):
    assert not result.feasible
    assert {v.kind for v in result.reasons} == {kind}, result.summary()
    return result.of_kind(kind)


def test_a_run_within_the_limits_is_feasible():
    r = check_feasibility(ROBOT, make())
    assert r.feasible and r.reasons == () and r.summary() == "feasible" and repr(r) == "Feasibility(feasible=True)"
    assert len(r.demand) == 9 and all(d.peak_torque == 0.0 and d.peak_usage == 0.0 for d in r.demand)


def test_joint_out_of_range_names_joint_worst_value_limit_and_interval():
    q = np.tile(Q_AIR, (N, 1))
    q[:, 3] = np.where((T >= 0.1 - 1e-12) & (T <= 0.15 + 1e-12), -70 * DEG, 0.0)
    q[15, 3] = -80 * DEG                                             # t = 0.15, the worst
    q[18, 9] = 0.1                                                   # back knee past straight at t = 0.18
    (spine, knee) = only(check_feasibility(ROBOT, make(q=q)), "joint_range")
    assert (spine.where, spine.value, spine.limit) == ("phi_S", -80 * DEG, -60 * DEG)
    assert spine.t_start == pytest.approx(0.1) and spine.t_end == pytest.approx(0.15)
    assert spine.t_worst == pytest.approx(0.15) and spine.duration == pytest.approx(0.06)
    assert (knee.where, knee.value, knee.limit) == ("a_kBL", 0.1, 0.0) and knee.t_start == pytest.approx(0.18)
    assert "phi_S: -80 deg < -60 deg" in spine.describe()
    # at the end itself (within the tolerance) it is in range
    q = np.tile(Q_AIR, (N, 1))
    q[:, 3] = -60 * DEG
    assert check_feasibility(ROBOT, make(q=q)).feasible


def test_torque_beyond_the_envelope_driving_but_not_braking():
    hip = LIM["a_hBL"].motor                                         # 208.5 N m, 15.94 rad/s, stall 441.9
    corner = hip.no_load_speed * (1 - hip.peak_torque / hip.stall_torque)
    omega = corner + 0.5 * (hip.no_load_speed - corner)              # on the voltage line: bound = tau_stall / 2 (1 - ...)
    bound = hip.stall_torque * (1 - omega / hip.no_load_speed)
    qd = np.zeros((N, 12))
    qd[:, 8] = omega
    u = np.zeros((N, 8))
    u[:, 4] = 1.2 * bound                                            # a_hBL driving: beyond
    r = check_feasibility(ROBOT, make(qd=qd, u=u))
    (v,) = only(r, "torque")
    assert v.where == "a_hBL" and v.value == pytest.approx(1.2 * bound) and v.limit == pytest.approx(bound)
    assert v.speed == omega and v.duration == pytest.approx(0.2)
    d = r.demand_of("a_hBL")
    assert d.peak_usage == pytest.approx(1.2) and d.peak_torque == pytest.approx(1.2 * bound)
    assert d.peak_power == pytest.approx(1.2 * bound * omega) and d.peak_electrical_power > d.peak_power
    u[:, 4] = -1.2 * bound                                           # the same torque braking: within the peak
    assert check_feasibility(ROBOT, make(qd=qd, u=u)).feasible
    u[:, 4] = -1.01 * hip.peak_torque                                # braking beyond the peak
    assert only(check_feasibility(ROBOT, make(qd=qd, u=u)), "torque")[0].limit == hip.peak_torque


def test_spine_torque_from_its_rows_and_passive_joints():
    rows = [JointTrajectory.harmonic("phi_S", amplitude=0.0, omega=1.0)]
    mult = np.full((N, 1), 300.0)                                    # the spine actuator: 300 > 208.5 N m
    (v,) = only(check_feasibility(ROBOT, make(constraints=rows, multipliers=mult)), "torque")
    assert v.where == "phi_S" and v.value == 300.0 and v.limit == LIM["phi_S"].motor.peak_torque
    # a passive spine (no motor) can give no torque at all
    passive = LIM.replace_joint("phi_S", motor=None)
    mult = np.full((N, 1), 1.0)
    (v,) = only(check_feasibility(ROBOT, make(constraints=rows, multipliers=mult), limits=passive), "torque")
    assert v.limit == 0.0 and "inf x the envelope" in v.describe()
    # a lock on a joint without a motor is structural (the rigid trunk); on a motor, the motor holds it
    lock = [JointLock("phi_S", 0.0)]
    big = np.full((N, 1), 650.0)
    assert check_feasibility(ROBOT, make(constraints=lock, multipliers=big), limits=passive).feasible
    assert only(check_feasibility(ROBOT, make(constraints=lock, multipliers=big)), "torque")[0].value == 650.0
    assert check_feasibility(ROBOT, make(constraints=lock, multipliers=big), locks="rigid").feasible


def _held(fx, fy):
    forces = np.zeros((N, 4, 2))
    forces[:, 2, 0], forces[:, 2, 1] = fx, fy
    mult = np.zeros((N, 2))
    mult[:, 0], mult[:, 1] = fx, fy
    return make(forces=forces, constraints=[ToeContact("BL", (0.0, 0.0))], multipliers=mult)


def test_ground_that_pulls_on_a_held_toe():
    fy = np.full(N, 300.0)
    fy[5:9] = [-10.0, -50.0, -20.0, -1.0]
    (v,) = only(check_feasibility(ROBOT, _held(0.0, fy)), "ground_pulls")
    assert (v.where, v.value, v.limit) == ("BL", -50.0, 0.0)
    assert v.t_start == pytest.approx(T[5]) and v.t_end == pytest.approx(T[8]) and v.t_worst == pytest.approx(T[6])
    # a force that ends at 0 (the lift-off state) does not pull
    fy = np.linspace(300.0, 0.0, N)
    assert check_feasibility(ROBOT, _held(0.0, fy)).feasible


def test_friction_beyond_mu_and_unbounded_demand():
    fy = np.full(N, 100.0)
    fx = np.full(N, 50.0)
    fx[10] = 95.0                                                    # 0.95 > mu = 0.8
    (v,) = only(check_feasibility(ROBOT, _held(fx, fy)), "friction")
    assert (v.where, v.value, v.limit) == ("BL", 0.95, 0.8) and v.t_start == v.t_end == pytest.approx(T[10])
    assert check_feasibility(ROBOT, _held(fx, fy), limits=LIM.__class__(LIM.joints, 1.0)).feasible
    fy[-1], fx[-1] = 0.0, 5.0                                        # a side force without load: unbounded
    (v,) = only(check_feasibility(ROBOT, _held(fx * (np.arange(N) != 10), fy)), "friction")
    assert v.value == math.inf and v.t_worst == pytest.approx(T[-1])


def test_toe_below_the_ground():
    q = np.tile(Q_AIR, (N, 1))
    q[:, 1] = np.linspace(1.0, 0.5, N)                               # the robot sinks
    h = ROBOT.toe_positions(q)[:, :, 1]
    r = check_feasibility(ROBOT, make(q=q))
    reasons = only(r, "below_ground")
    assert {v.where for v in reasons} == {toe for toe, k in zip("FL FR BL BR".split(), range(4)) if h[:, k].min() < 0}
    for v in reasons:
        k = ["FL", "FR", "BL", "BR"].index(v.where)
        assert v.value == pytest.approx(h[:, k].min()) and v.t_end == pytest.approx(0.2)
        assert v.t_start == pytest.approx(T[np.argmax(h[:, k] < -1e-6)])


def test_non_finite_state_is_a_reason_not_a_silent_pass():
    q = np.tile(Q_AIR, (N, 1))
    q[7, 3] = np.nan
    (v,) = only(check_feasibility(ROBOT, make(q=q)), "non_finite")
    assert v.t_start == v.t_end == pytest.approx(T[7])


def test_phases_merge_and_reasons_are_ordered():
    q = np.tile(Q_AIR, (N, 1))
    q[:, 3] = 70 * DEG
    first = make(q=q)
    q2 = q.copy()
    q2[:, 3] = 75 * DEG
    u = np.zeros((N, 8))
    u[:, 0] = 500.0
    second = make(q=q2, u=u, t=T + 0.2)
    r = check_feasibility(ROBOT, [first, second])
    kinds = [v.kind for v in r.reasons]
    assert kinds == sorted(kinds, key=KINDS.index) == ["joint_range", "torque"]
    spine = r.of_kind("joint_range")[0]
    assert spine.value == pytest.approx(75 * DEG) and spine.t_start == 0.0 and spine.t_end == pytest.approx(0.4)
    assert spine.duration == pytest.approx(0.4)
    line = r.summary()
    assert line.startswith("infeasible: joint_range phi_S: 75 deg > 60 deg") and "\n" not in line
    assert "2 reasons" in repr(r) and len(repr(r)) < 200


def test_bad_input():
    traj = make()
    with pytest.raises(ValueError, match="no limits"):
        check_feasibility(Robot.bqr3(limits=None), traj)
    assert check_feasibility(Robot.bqr3(limits=None), traj, limits=LIM).feasible
    with pytest.raises(ValueError, match="locks must be one of"):
        check_feasibility(ROBOT, traj, locks="brake")
    with pytest.raises(ValueError, match="angle_tol must be finite and >= 0"):
        check_feasibility(ROBOT, traj, angle_tol=-1.0)
    with pytest.raises(TypeError, match="run must be a flexspine.Trajectory"):
        check_feasibility(ROBOT, "run")
    with pytest.raises(TypeError, match="robot must be a flexspine.Robot"):
        check_feasibility(None, traj)
    with pytest.raises(ValueError, match="kind must be one of"):
        check_feasibility(ROBOT, traj).of_kind("sliding")


def test_simulated_free_fall_through_the_floor():
    fall = ROBOT.simulate(Q_AIR, np.zeros(12), t_end=0.4, dt=1e-3)
    r = check_feasibility(ROBOT, fall)
    assert {v.kind for v in r.reasons} == {"below_ground"}
    assert isinstance(r, Feasibility)


def test_passive_spine_takeoff_is_infeasible_by_its_spine_range():
    """The passive-spine take-off: with no spine actuator the spine runs far beyond its stop."""
    plan = flexspine.plan_takeoff_for_case(flexspine.paper.table5()[0], dt=1e-3)
    run = flexspine.open_loop_takeoff(plan, spine="passive")
    r = check_feasibility(ROBOT, run)
    assert not r.feasible
    (lo,) = [v for v in r.of_kind("joint_range") if v.where == "phi_S"]
    assert lo.limit == -60 * DEG and lo.value < -300 * DEG and lo.value == pytest.approx(run.q[:, 3].min())
    assert 0.0 < lo.t_start < plan.duration
    assert "joint_range phi_S" in r.summary()
    # the prescribed run of the same (rigid-trunk) plan keeps its spine at 0 and its toes above the ground
    held = check_feasibility(ROBOT, flexspine.open_loop_takeoff(plan))
    assert not held.of_kind("joint_range") and not held.of_kind("below_ground")
    assert held.demand_of("phi_S").peak_torque == pytest.approx(float(np.abs(run.plan.spine_torque).max()), rel=1e-3)


def _limited(tr, held):
    from flexspine.limits_sim import LimitedTrajectory

    return LimitedTrajectory(**{f: getattr(tr, f) for f in tr.__dataclass_fields__}, held_stops=dict(held))


def test_a_held_stops_lock_is_structural_not_its_motors_torque():
    """A joint held at its stop: the lock's multiplier is the stop's torque, not the motor's."""
    lo = LIM["phi_S"].lo
    q = np.tile(Q_AIR, (N, 1))
    q[:, 3] = lo
    lock = [JointLock("phi_S", lo)]
    big = np.full((N, 1), 309.0)                                     # beyond the spine motor's 208.5 N m
    plain = make(q=q, constraints=lock, multipliers=big)
    assert only(check_feasibility(ROBOT, plain), "torque")[0].value == 309.0     # a motor's lock: its torque
    held = check_feasibility(ROBOT, _limited(plain, {"phi_S": "lo"}))
    assert held.feasible and held.demand_of("phi_S").peak_torque == 0.0
    # the stop of one joint does not free another's lock from its motor
    other = _limited(plain, {"a_hBL": "lo"})
    assert only(check_feasibility(ROBOT, other), "torque")[0].where == "phi_S"


def test_passive_spine_stop_run_has_no_torque_at_its_stop():
    """The passive-spine take-off chained through its stops (simulate_with_stops): the spine
    held at -60 deg is no spine torque (was 309 N m > 208.5 N m), and a StopRun is checked whole."""
    from flexspine.limits_sim import simulate_with_stops
    from flexspine.takeoff.track import _world

    plan = flexspine.plan_takeoff_for_case(flexspine.paper.table5()[0], dt=1e-3)
    world, q, qd, rows = _world(plan, None, None, None, "passive")
    run = simulate_with_stops(world, q, qd, t_end=float(plan.t[-1]), dt=plan.dt, constraints=rows,
                              torques=(plan.t, plan.u_ff), limits=world.limits, saturate=False)
    assert any(s.joint == "phi_S" for s in run.stops)
    r = check_feasibility(world, run)
    assert r.summary() == check_feasibility(world, list(run.phases)).summary()
    assert not [v for v in r.reasons if v.where == "phi_S"]
    assert r.demand_of("phi_S").peak_torque == 0.0
    assert not r.of_kind("joint_range")
    # the stops' impacts are not the ground's: the run is still infeasible by its toes
    assert r.of_kind("ground_pulls")
