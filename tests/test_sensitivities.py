"""Run sensitivities (Robot.simulate_sensitivities) against what they did not compute:
central differences of whole runs of Robot.simulate (and Robot.impact) with events, the
event times of those runs, and the linearised constraints at the end of a constrained run.

Errors are measured per block of directions as ``||exact - fd||_F / ||fd||_F``; central
differences of a run are good to ~1e-9 here (truncation ~eps^2, the event search's
tolerance / eps), so the bound is the 1e-6 asked of the method.
"""

import numpy as np
import pytest

import flexspine as fs
from flexspine import JointLock, JointTrajectory, ToeContact
from flexspine.stance import Servo, stance_drive

RTOL = 1e-6
PARAMS = fs._core.PARAMETER_NAMES


def stance_pose(robot):
    q = np.array([0, .5, 0.05, -0.3, 10 * np.pi / 9, 7 * np.pi / 9, 10 * np.pi / 9, 7 * np.pi / 9, -1.9, -0.8, -1.9, -0.8])
    q[1] -= robot.toe_positions(q)[2, 1]            # hind toes on the ground
    return q


@pytest.fixture(scope="module")
def robot():
    return fs.Robot.bqr3(k_s=60.0)


def takeoff(robot):
    """Hind toes held, spine and front legs locked, the hind legs pushed by a torque table:
    BR lifts off at ~0.074 s with the CoM moving forward and up."""
    q = stance_pose(robot)
    p = robot.toe_positions(q)
    cons = [ToeContact("BL", p[2]), ToeContact("BR", p[3])] + [JointLock(k, q[k]) for k in range(3, 8)]
    u = np.array([0, 0, 0, 0, -60.0, 60.0, -50.0, 50.0])
    # knots off the stage times: at a knot on a stage time the run has a kink in t_end
    torques = (np.array([0.0, 0.047, 0.3]), np.array([0.5 * u, u, 1.2 * u]))
    kw = dict(t_end=0.4, dt=1.7e-3, constraints=cons, torques=torques, events=("liftoff",), constraint_tol=1e-3)
    return q, np.zeros(12), kw


def flight(robot, impact=False):
    """A free flight, joints driven by a torque table, ending when a front toe lands."""
    q = stance_pose(robot)
    q[1] += 0.15
    qd = np.array([1.0, 0.4, -0.6, 0.5, 0.3, -0.2, 0.25, -0.1, 0.2, 0.1, -0.3, 0.2])
    u = np.array([1.0, -0.5, 0.8, -0.3, 2.0, 1.0, -1.5, 0.5])
    torques = (np.array([0.0, 0.13]), np.array([u, -u]))
    kw = dict(t_end=1.0, dt=1.3e-3, torques=torques, events=("touchdown",), event_toes=("FL", "FR"))
    return q, qd, kw


def central(robot, q0, qd0, kw, impact=False, blocks=("x0", "torques", "params", "points", "targets", "t_end"),
            eps=None):
    """Central differences of whole runs: {block: (d final state, d event time)}."""
    def final(rb, q, qd, **over):
        args = {**kw, **over}
        tr = rb.simulate(q, qd, **args)
        qe, ve = tr.q[-1], tr.qd[-1]
        if impact:
            assert tr.event == "touchdown"
            toe = fs.constraints.toe_index(tr.event_toe)
            landed = list(args.get("constraints", ())) + [ToeContact(tr.event_toe, rb.toe_positions(qe)[toe])]
            ve = rb.impact(qe, ve, landed, t=tr.event_time, tolerance=1e-3)
        return np.concatenate([qe, ve]), tr.event_time

    def diff(plus, minus, h):
        return (plus[0] - minus[0]) / (2 * h), (plus[1] - minus[1]) / (2 * h)

    out = {}
    if "x0" in blocks:
        h = eps or 1e-6
        cols = []
        for k in range(24):
            e = np.zeros(24)
            e[k] = h
            cols.append(diff(final(robot, q0 + e[:12], qd0 + e[12:]), final(robot, q0 - e[:12], qd0 - e[12:]), h))
        out["x0"] = (np.array([c[0] for c in cols]).T, np.array([c[1] for c in cols]))
    if "torques" in blocks and kw.get("torques") is not None:
        times, values = kw["torques"]
        h = 1e-5
        cols = []
        for k in range(values.size):
            e = np.zeros(values.size)
            e[k] = h
            up, dn = values + e.reshape(values.shape), values - e.reshape(values.shape)
            cols.append(diff(final(robot, q0, qd0, torques=(times, up)), final(robot, q0, qd0, torques=(times, dn)), h))
        out["torques"] = (np.array([c[0] for c in cols]).T.reshape(24, *values.shape),
                          np.array([c[1] for c in cols]).reshape(values.shape))
    if "params" in blocks:
        p = robot.to_dict()
        cols = []
        for name in PARAMS:
            h = 1e-6 * max(1.0, abs(p[name]))
            cols.append(diff(final(robot.replace(**{name: p[name] + h}), q0, qd0),
                             final(robot.replace(**{name: p[name] - h}), q0, qd0), h))
        out["params"] = (np.array([c[0] for c in cols]).T, np.array([c[1] for c in cols]))
    cons = list(kw.get("constraints", ()))
    toes = [i for i, c in enumerate(cons) if isinstance(c, ToeContact)]
    if "points" in blocks:
        h = 1e-6
        cols = []
        for i in toes:
            for a in range(2):
                def moved(d):
                    point = np.array(cons[i].point, dtype=float)
                    point[a] += d
                    return cons[:i] + [ToeContact(cons[i].toe, point)] + cons[i + 1:]
                cols.append(diff(final(robot, q0, qd0, constraints=moved(h)), final(robot, q0, qd0, constraints=moved(-h)), h))
        out["points"] = (np.array([c[0] for c in cols]).T.reshape(24, len(toes), 2),
                         np.array([c[1] for c in cols]).reshape(len(toes), 2))
    if "targets" in blocks:
        h = 1e-6
        cols = []
        for i, c in enumerate(cons):
            if isinstance(c, JointLock):
                movers = [lambda d, c=c: JointLock(c.joint, c.angle + d)]
            elif isinstance(c, JointTrajectory) and c.kind == "harmonic":
                def mover(k, c=c):
                    def f(d):
                        p = list(c.params)
                        p[k] += d
                        return JointTrajectory.harmonic(c.joint, offset=p[0], amplitude=p[1], omega=p[2], phase=p[3])
                    return f
                movers = [mover(k) for k in range(4)]
            else:
                continue
            for mv in movers:
                plus, minus = cons[:i] + [mv(h)] + cons[i + 1:], cons[:i] + [mv(-h)] + cons[i + 1:]
                cols.append(diff(final(robot, q0, qd0, constraints=plus), final(robot, q0, qd0, constraints=minus), h))
        out["targets"] = (np.array([c[0] for c in cols]).reshape(-1, 24).T, np.array([c[1] for c in cols]))
    if "t_end" in blocks:
        h = 1e-5                    # (the final state moves little with t_end: a larger step keeps its noise down)
        out["t_end"] = diff(final(robot, q0, qd0, t_end=kw["t_end"] + h), final(robot, q0, qd0, t_end=kw["t_end"] - h), h)
    return out


def rel(a, b, floor=0.0):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), floor, 1e-300))


def check(s, fd, floors=None):
    floors = floors or {}
    for name, (dx, dte) in fd.items():
        assert s.dx[name].shape == dx.shape, name
        e = rel(s.dx[name], dx, floors.get(name, 0.0))
        assert e <= RTOL, f"d(final state)/d({name}): relative error {e:.2e}"
        if s.event != "t_end":
            e = rel(s.dt_event[name], dte, floors.get(name, 0.0))
            assert e <= RTOL, f"d(event time)/d({name}): relative error {e:.2e}"


def test_takeoff_with_liftoff_matches_central_differences_of_whole_runs(robot):
    q0, qd0, kw = takeoff(robot)
    s = robot.simulate_sensitivities(q0, qd0, **kw)
    assert s.event == "liftoff" and s.event_toe == "BR"
    v = robot.com_velocity(s.q, s.qd)
    assert v[0] > 0.5 and v[1] > 0.2                      # a take-off, forward and up
    tr = robot.simulate(q0, qd0, **kw)
    assert s.event_time == tr.event_time and np.allclose(s.x, np.concatenate([tr.q[-1], tr.qd[-1]]), rtol=0, atol=1e-12)
    # the final state moves with h only through RK4's truncation error: a floor for t_end
    check(s, central(robot, q0, qd0, kw), floors={"t_end": 1e-3})
    assert s.dx["torques"].shape == (24, 3, 8) and s.dt_event["torques"].shape == (3, 8)
    assert isinstance(s.dt_event["t_end"], float)


def test_flight_ending_in_touchdown_matches_central_differences(robot):
    q0, qd0, kw = flight(robot)
    s = robot.simulate_sensitivities(q0, qd0, **kw)
    assert s.event == "touchdown" and s.event_toe in ("FL", "FR")
    assert abs(robot.toe_positions(s.q)[fs.constraints.toe_index(s.event_toe), 1]) < 1e-12
    check(s, central(robot, q0, qd0, kw, eps=1e-5), floors={"t_end": 1e-3})


def test_plastic_impact_after_touchdown_matches_central_differences(robot):
    q0, qd0, kw = flight(robot)
    s = robot.simulate_sensitivities(q0, qd0, impact=True, **kw)
    assert s.impact is not None and s.impact.impulses.shape == (2,)
    toe = fs.constraints.toe_index(s.event_toe)
    assert np.allclose(robot.toe_velocities(s.q, s.qd)[toe], 0.0, atol=1e-12)   # the landed toe is at rest
    before = robot.simulate_sensitivities(q0, qd0, **kw)
    for name in s.dx:
        assert np.array_equal(s.impact.dx_minus[name], before.dx[name])
    check(s, central(robot, q0, qd0, kw, impact=True, eps=1e-5), floors={"t_end": 1e-3})


def test_no_event_stance_with_baumgarte_terms_matches_central_differences(robot):
    """Without projection (Baumgarte terms only) and with a harmonic spine trajectory
    (its time derivatives enter through the stage times and the end time)."""
    q0, qd0, kw = takeoff(robot)
    cons = list(kw["constraints"])
    cons[2] = JointTrajectory.harmonic(3, offset=q0[3], amplitude=0.05, omega=15.0, phase=np.pi / 2)
    qd0 = qd0.copy()
    qd0[3] = -0.05 * 15.0                                  # the trajectory's rate at t = 0
    kw = {**kw, "constraints": cons, "events": (), "t_end": 0.05, "project": False}
    s = robot.simulate_sensitivities(q0, qd0, **kw)
    assert s.event == "t_end" and s.dt_event["t_end"] == 1.0 and not s.dt_event["x0"].any()
    tr = robot.simulate(q0, qd0, **kw)
    assert np.array_equal(s.x, np.concatenate([tr.q[-1], tr.qd[-1]]))   # the replay is the run, to the bit
    check(s, central(robot, q0, qd0, kw))


def linearised_constraints(robot, cons, q, qd, h=1e-5):
    """The rows of d(Phi, dPhi/dt)/d(q, qd) at (q, qd): toe rows from Robot.toe_jacobians
    and central differences of Robot.toe_velocities (error ~h^2), joint rows exactly."""
    jac = robot.toe_jacobians(q)
    dv = np.zeros((4, 2, 12))
    for k in range(12):
        e = np.zeros(12)
        e[k] = h
        dv[:, :, k] = (robot.toe_velocities(q + e, qd) - robot.toe_velocities(q - e, qd)) / (2 * h)
    pos, rate = [], []
    for c in cons:
        if isinstance(c, ToeContact):
            t = fs.constraints.toe_index(c.toe)
            for a in range(2):
                pos.append(np.concatenate([jac[t, a], np.zeros(12)]))
                rate.append(np.concatenate([dv[t, a], jac[t, a]]))
        else:
            row = np.zeros(24)
            row[fs.constraints.coordinate_index(c.joint)] = 1.0
            pos.append(row)
            rate.append(np.roll(row, 12))
    return np.array(pos + rate)


def test_constrained_run_maps_constraint_preserving_perturbations_to_constraint_preserving_ones(robot):
    """With the projection, to the drift of one step before its projection (the rate
    projection uses A at the unprojected state): 2.6e-9 at dt = 1.7e-3, 7e-12 at 5e-4."""
    q0, qd0, kw = takeoff(robot)
    kw = {**kw, "events": (), "t_end": 0.06, "dt": 5e-4}
    s = robot.simulate_sensitivities(q0, qd0, wrt=("x0",), **kw)
    c0 = linearised_constraints(robot, kw["constraints"], q0, qd0)
    c1 = linearised_constraints(robot, kw["constraints"], s.q, s.qd)
    _, sv, vt = np.linalg.svd(c0)
    tangent = vt[len(sv[sv > 1e-9 * sv[0]]):].T            # a basis of the constraint-preserving perturbations
    assert tangent.shape == (24, 24 - 2 * c0.shape[0] // 2)
    image = s.dx["x0"] @ tangent
    worst = np.abs(c1 @ image).max(axis=0) / (np.linalg.norm(c1, 2) * np.linalg.norm(image, axis=0))
    assert worst.max() <= 1e-9, worst.max()
    # and the property can fail: a perturbation off the constraints is not preserved
    # without the projection
    off = robot.simulate_sensitivities(q0, qd0, wrt=("x0",), **{**kw, "project": False})
    normal = vt[0]
    leak = np.abs(c1 @ off.dx["x0"] @ normal).max() / np.linalg.norm(off.dx["x0"] @ normal)
    assert leak > 1e-3


def test_derivatives_of_a_phase_without_events_and_the_final_state_bits(robot):
    q0, qd0, kw = flight(robot)
    kw = {**kw, "events": (), "t_end": 0.05}
    s = robot.simulate_sensitivities(q0, qd0, **kw)
    tr = robot.simulate(q0, qd0, **kw)
    assert np.array_equal(s.x, np.concatenate([tr.q[-1], tr.qd[-1]]))
    assert s.event == "t_end" and s.event_time == 0.05 and s.steps == len(tr.t) - 1
    check(s, central(robot, q0, qd0, kw))
    # the start state of a free flight over a step: d q(h)/d qd0 = h I on the coordinates
    one = robot.simulate_sensitivities(q0, qd0, t_end=1e-3, dt=1e-3, wrt=("x0",))
    assert np.allclose(one.dx["x0"][:12, :12], np.eye(12), atol=1e-3)          # I + O(h^2)
    assert np.allclose(np.diag(one.dx["x0"][:12, 12:])[:2], 1e-3, rtol=1e-12)


def test_wrt_selects_the_blocks(robot):
    q0, qd0, kw = flight(robot)
    kw = {**kw, "events": (), "t_end": 0.01}
    full = robot.simulate_sensitivities(q0, qd0, **kw)
    part = robot.simulate_sensitivities(q0, qd0, wrt=("params",), **kw)
    assert set(part.dx) == {"params"} and set(full.dx) == {"x0", "torques", "params", "points", "targets", "t_end"}
    assert full.dx["points"].shape == (24, 0, 2)            # no toe is held
    assert np.array_equal(part.dx["params"], full.dx["params"])
    none = robot.simulate_sensitivities(q0, qd0, wrt=("torques",), **{**kw, "torques": None})
    assert none.dx["torques"].shape == (24, 0, 8)


def test_bad_arguments_raise_value_errors_naming_them(robot):
    q0, qd0, kw = flight(robot)
    kw = {**kw, "events": (), "t_end": 0.01}
    with pytest.raises(ValueError, match="wrt"):
        robot.simulate_sensitivities(q0, qd0, wrt=("x1",), **kw)
    with pytest.raises(ValueError, match="q0"):
        robot.simulate_sensitivities(np.zeros((2, 11)), np.zeros((2, 11)), **kw)
    with pytest.raises(ValueError, match="dt"):
        robot.simulate_sensitivities(q0, qd0, **{**kw, "dt": -1.0})
    with pytest.raises(ValueError, match="torques"):
        robot.simulate_sensitivities(q0, qd0, **{**kw, "torques": ("bogus", np.zeros((1, 8)))})
    with pytest.raises(ValueError, match="torques"):                 # a per-stage table of the wrong length
        robot.simulate_sensitivities(q0, qd0, **{**kw, "torques": ("stages", np.zeros((3, 8)))})
    with pytest.raises(ValueError, match="record_every"):
        robot.simulate(q0, qd0, record_every=2, sensitivities=("x0",), **kw)
    with pytest.raises(ValueError, match="limits"):
        robot.simulate(q0, qd0, limits=robot.limits, sensitivities=True, **kw)


def test_a_run_that_leaves_the_model_is_marked_infeasible(robot):
    """A free toe that starts on the ground moving down sinks through it without an event
    (as Robot.simulate marks it); the record says so."""
    q0 = np.array([0, .5, 0, 0, 3.49, 2.44, 3.49, 2.44, 4.0, -1.0, 4.0, -1.0])
    q0[1] -= robot.toe_positions(q0)[0, 1]
    qd0 = np.zeros(12)
    qd0[1] = -1.0
    s = robot.simulate_sensitivities(q0, qd0, t_end=0.02, dt=1e-3, events=("touchdown",), wrt=("x0",))
    assert s.event == "t_end" and not s.feasible and "below the ground" in s.infeasible_reason
    ok = robot.simulate_sensitivities(*flight(robot)[:2], **{**flight(robot)[2], "t_end": 0.01, "events": ()})
    assert ok.feasible and ok.infeasible_reason == "" and not ok.ground_pulls


def test_liftoff_at_the_start_has_a_fixed_event_time(robot):
    """A held toe that already pulls lifts off at t0: no step, the event time is t0 whatever
    the inputs, and the final state is the (projected) start state."""
    q0, qd0, kw = takeoff(robot)
    u = np.array([0, 0, 0, 0, 60.0, -60.0, 50.0, -50.0])
    kw = {**kw, "torques": (np.array([0.0]), u[None, :])}
    s = robot.simulate_sensitivities(q0, qd0, **kw)
    assert s.event == "liftoff" and s.event_time == 0.0 and s.steps == 0
    assert all(not np.any(v) for v in s.dt_event.values())
    assert not s.dx["torques"].any() and not s.dx["t_end"].any()
    # a length moves the held toe off its point at a fixed q0: the start projection moves q0
    assert s.dx["params"].any()
    check(s, central(robot, q0, qd0, kw, blocks=("x0", "params")))
    # the start projection's derivative is a projector: applied twice it changes nothing
    p = s.dx["x0"]
    assert np.allclose(p @ p, p, rtol=0, atol=1e-9) and not np.allclose(p, np.eye(24))


def test_the_landing_point_and_a_second_phase_chain_through_a_touchdown(robot):
    """A flight to touchdown with its plastic impact, then a stance on the landed toe: the
    chain rule through the landing point (dlanding of the flight, "points" of the stance)
    against central differences of the two phases run one after the other."""
    q0, qd0, kw = flight(robot)
    dur = 0.02

    def two_phases(q, qd):
        a = robot.simulate(q, qd, **kw)
        toe = fs.constraints.toe_index(a.event_toe)
        qe, point = a.q[-1], robot.toe_positions(a.q[-1])[toe]
        held = [ToeContact(a.event_toe, point)]
        vp = robot.impact(qe, a.qd[-1], held, t=a.event_time, tolerance=1e-3)
        b = robot.simulate(qe, vp, t0=a.event_time, t_end=a.event_time + dur, dt=1.3e-3, constraints=held,
                           constraint_tol=1e-3)
        return np.concatenate([b.q[-1], b.qd[-1]]), point

    one = robot.simulate_sensitivities(q0, qd0, impact=True, wrt=("x0",), **kw)
    held = [ToeContact(one.event_toe, one.landing_point)]
    two = robot.simulate_sensitivities(one.q, one.qd, t0=one.event_time, t_end=one.event_time + dur, dt=1.3e-3,
                                       constraints=held, constraint_tol=1e-3, wrt=("x0", "points"))
    # d x2 / d x0 = d x2/d x1 . d x1/d x0 + d x2/d point . d point/d x0 (the start time t0 of
    # the stance moves with x0 too: it only shifts time here, nothing depends on t)
    chain = two.dx["x0"] @ one.dx["x0"] + two.dx["points"][:, 0, :] @ one.dlanding["x0"]
    h = 1e-5
    fd = np.zeros((24, 24))
    fd_point = np.zeros((2, 24))
    for k in range(24):
        e = np.zeros(24)
        e[k] = h
        (xp, pp), (xm, pm) = two_phases(q0 + e[:12], qd0 + e[12:]), two_phases(q0 - e[:12], qd0 - e[12:])
        fd[:, k] = (xp - xm) / (2 * h)
        fd_point[:, k] = (pp - pm) / (2 * h)
    assert rel(one.dlanding["x0"], fd_point) <= RTOL
    assert rel(chain, fd) <= RTOL
    # the points block itself against moved ground points
    q1, qd1 = one.q, one.qd
    kw2 = dict(t0=one.event_time, t_end=one.event_time + dur, dt=1.3e-3, constraints=held, constraint_tol=1e-3)
    check(two, central(robot, q1, qd1, kw2, blocks=("points",)))


def test_a_stack_of_start_states_gives_the_records_of_the_runs_alone(robot):
    q0, qd0, kw = flight(robot)
    kw = {**kw, "t_end": 0.02, "events": ()}
    Q, V = np.stack([q0, q0 + 0.01, q0 - 0.02]), np.stack([qd0, 0.5 * qd0, qd0])
    many = robot.simulate_sensitivities(Q, V, **kw)
    assert isinstance(many, list) and len(many) == 3
    for i, s in enumerate(many):
        one = robot.simulate_sensitivities(Q[i], V[i], **kw)
        assert np.array_equal(s.x, one.x) and s.feasible
        for name in one.dx:
            assert np.array_equal(s.dx[name], one.dx[name]), name
    bad = V.copy()
    bad[2, 5] = 1e9                                      # the third run diverges: named
    with pytest.raises(fs.SimulationError, match="initial state 2"):
        robot.simulate_sensitivities(Q, bad, **kw)


def test_impact_derivatives_match_central_differences_of_the_impact(robot):
    """The impact map is a closed form: its central differences are good to ~1e-10."""
    q = stance_pose(robot)
    p = robot.toe_positions(q)
    cons = [ToeContact("BL", p[2]), JointLock(3, q[3]),
            JointTrajectory.harmonic(5, offset=q[5] - 0.1, amplitude=0.1, omega=3.0)]
    qd = np.array([0.3, -0.8, 0.2, 0.4, -0.5, 0.7, 0.1, -0.2, 0.6, -0.4, 0.3, 0.2])
    t = 0.0
    dv_dq, dv_dqd, di_dq, di_dqd = robot.impact_derivatives(q, qd, cons, t=t)
    _, imp0 = fs._core.Model.impact(robot._model, q, qd, fs.constraints.specs(cons), t, 1e-3)
    h = 1e-6
    fd = {k: np.zeros((n, 12)) for k, n in (("vq", 12), ("vv", 12), ("iq", 4), ("iv", 4))}
    for k in range(12):
        e = np.zeros(12)
        e[k] = h
        for (dq, dv), (kv, ki) in (((e, 0 * e), ("vq", "iq")), ((0 * e, e), ("vv", "iv"))):
            vp, ip = fs._core.Model.impact(robot._model, q + dq, qd + dv, fs.constraints.specs(cons), t, 1e-3)
            vm, im = fs._core.Model.impact(robot._model, q - dq, qd - dv, fs.constraints.specs(cons), t, 1e-3)
            fd[kv][:, k] = (vp - vm) / (2 * h)
            fd[ki][:, k] = (ip - im) / (2 * h)
    assert imp0.shape == (4,) and di_dq.shape == (4, 12)
    for exact, name in ((dv_dq, "vq"), (dv_dqd, "vv"), (di_dq, "iq"), (di_dqd, "iv")):
        assert rel(exact, fd[name]) <= 1e-8, name
    # a stack gives the rows of its states alone
    Q, V = np.stack([q, q]), np.stack([qd, 2 * qd])
    stacked = robot.impact_derivatives(Q, V, cons, t=t)
    assert stacked[0].shape == (2, 12, 12) and np.array_equal(stacked[1][0], dv_dqd)
    with pytest.raises(fs.ConstraintError):
        robot.impact_derivatives(q + 0.01, qd, cons)          # q off the held toe's point


# ------------------------------------------------------------------ drives and tabulated joint paths
def fd_columns(final, n, h):
    """Central differences of ``final(k, d)`` (the final state with direction k moved by d)."""
    return np.array([(final(k, h) - final(k, -h)) / (2 * h) for k in range(n)]).T


def law_takeoff(robot):
    """The planner's drive: hind toes held under the toe-force law (CoM feedback on a
    reference that is not the robot's own start), front legs locked, a harmonic spine."""
    q0 = stance_pose(robot)
    p = robot.toe_positions(q0)
    cons = [ToeContact("BL", p[2]), ToeContact("BR", p[3])] + [JointLock(k, q0[k]) for k in range(4, 8)]
    cons.append(JointTrajectory.harmonic(3, offset=q0[3] + 0.02, amplitude=-0.02, omega=12.0, phase=0.0))
    m, g = robot.total_mass, robot.g
    force = (9.0, [[150.0, 1.2 * m * g], [20.0, -30.0]], [[0.0, 0.0], [10.0, 5.0]])
    drive = stance_drive(force, robot.com(q0) + np.array([0.003, -0.002]), [0.02, 0.0], 1.02 * m, g,
                         stance=("BL", "BR"), kp=400.0, kd=30.0)
    kw = dict(t_end=0.08, dt=2.1e-3, constraints=cons, torques=drive, constraint_tol=1e-3, energy_tol=np.inf)
    return q0, np.zeros(12), kw


def moved_drive(drive, block, k, d):
    dr = list(drive)
    sn, cs = np.array(dr[2], float), np.array(dr[3], float)
    r0, v0 = np.array(dr[4], float), np.array(dr[5], float)
    {"law_sin": sn, "law_cos": cs, "law_r0": r0, "law_v0": v0}.get(block, np.zeros(2)).flat[k] += d
    dr[2], dr[3], dr[4], dr[5] = sn, cs, r0, v0
    if block == "law_gains":
        dr[8 + k] += d
    return tuple(dr)


def final_of(robot, q0, qd0, kw):
    def final(**over):
        return robot.simulate_sensitivities(q0, qd0, wrt=(), **{**kw, **over}).x
    return final


def central_t_end(final, t_end, h=1e-5):
    """d final / d t_end by central differences (the runs keep their number of steps:
    (t_end +- h) / dt stays off an integer, and no stage time crosses a table's knot)."""
    return (final(t_end=t_end + h) - final(t_end=t_end - h)) / (2 * h)


def test_a_takeoff_under_the_toe_force_law_matches_central_differences(robot):
    q0, qd0, kw = law_takeoff(robot)
    tr, s = robot.simulate(q0, qd0, sensitivities=True, **kw)
    assert np.array_equal(s.x, np.concatenate([tr.q[-1], tr.qd[-1]]))       # the replay is the run, to the bit
    assert np.allclose(tr.toe_forces[-1, 2:].sum(axis=0), tr.toe_forces[-1, 2] * 2)
    final = final_of(robot, q0, qd0, kw)
    h = 1e-6

    def x0(k, d):
        e = np.zeros(24)
        e[k] = d
        return robot.simulate_sensitivities(q0 + e[:12], qd0 + e[12:], wrt=(), **kw).x
    assert rel(s.dx["x0"], fd_columns(x0, 24, h)) <= RTOL
    drive = kw["torques"]
    for block, n, step in (("law_sin", 4, 1e-4), ("law_cos", 4, 1e-4), ("law_r0", 2, 1e-6), ("law_v0", 2, 1e-6),
                           ("law_gains", 2, 1e-4)):
        fd = fd_columns(lambda k, d: final(torques=moved_drive(drive, block, k, d)), n, step)
        assert rel(s.dx[block].reshape(24, n), fd) <= RTOL, block
    p = robot.to_dict()

    def param(k, d):
        name = PARAMS[k]
        step = 1e-6 * max(1.0, abs(p[name]))
        return robot.replace(**{name: p[name] + d * step}).simulate_sensitivities(q0, qd0, wrt=(), **kw).x / step
    assert rel(s.dx["params"], fd_columns(param, 18, 1.0)) <= RTOL
    cons = kw["constraints"]

    def point(k, d):
        i, a = divmod(k, 2)
        pt = np.array(cons[i].point, float)
        pt[a] += d
        return final(constraints=cons[:i] + [ToeContact(cons[i].toe, pt)] + cons[i + 1:])
    assert rel(s.dx["points"].reshape(24, 4), fd_columns(point, 4, h)) <= RTOL
    assert rel(s.dx["t_end"], central_t_end(final, kw["t_end"])) <= RTOL


def swing_rows(q, qd, dofs, t1, span):
    """Tabulated joint paths from (q, qd) at t = 0 to a bent pose at t1, held after: the
    stride's swing legs (a knot inside the run)."""
    out = []
    for j in dofs:
        out.append(JointTrajectory.table(j, [0.0, t1, t1 + span], [q[j], q[j] + 0.15, q[j] + 0.1],
                                         [qd[j], 0.5, 0.0]))
    return out


def test_a_stride_stance_with_swing_paths_and_servos_matches_central_differences(robot):
    """The front pair under the toe-force law, the BR leg on tabulated joint paths (a knot
    inside the run), the BL leg and the spine on PD servos, a feed-forward table."""
    q0 = np.array([0, .5, -0.05, 0.2, 10 * np.pi / 9, 7 * np.pi / 9, 10 * np.pi / 9, 7 * np.pi / 9,
                   -1.9, -0.8, -1.9, -0.8])
    q0[1] -= robot.toe_positions(q0)[0, 1]
    qd0 = np.zeros(12)
    qd0[[10, 11]] = [0.4, -0.3]
    P = robot.toe_positions(q0)
    cons = [ToeContact("FL", P[0]), ToeContact("FR", P[1])] + swing_rows(q0, qd0, (10, 11), 0.031, 0.2)
    servos = [Servo(JointTrajectory.harmonic(3, offset=0.2, amplitude=0.05, omega=10.0), 80.0, 4.0),
              Servo.hold(8, q0[8] + 0.05, 300.0, 10.0), Servo.hold(9, q0[9], 200.0, 8.0)]
    ff = (np.array([0.0, 0.023, 0.1]), np.array([[0, 0, 0, 0, 1.0, -2.0, 0, 0], [0, 0, 0, 0, 3.0, 1.0, 0, 0],
                                                  [0, 0, 0, 0, -1.0, 0.5, 0, 0]]))
    m, g = robot.total_mass, robot.g
    drive = stance_drive((8.0, [[-60.0, 1.1 * m * g]], [[5.0, 0.0]]), robot.com(q0), [0.1, 0.0], m, g,
                         stance=("FL", "FR"), kp=100.0, kd=20.0, servos=servos, feedforward=ff)
    kw = dict(t_end=0.06, dt=1.6e-3, constraints=cons, torques=drive, constraint_tol=1e-3, energy_tol=np.inf)
    s = robot.simulate_sensitivities(q0, qd0, wrt=("x0", "torques", "targets", "t_end"), **kw)
    assert s.dx["torques"].shape == (24, 3, 8) and s.dx["targets"].shape == (24, 12)
    final = final_of(robot, q0, qd0, kw)

    def x0(k, d):
        e = np.zeros(24)
        e[k] = d
        return robot.simulate_sensitivities(q0 + e[:12], qd0 + e[12:], wrt=(), **kw).x
    assert rel(s.dx["x0"], fd_columns(x0, 24, 1e-6)) <= RTOL

    def ff_entry(k, d):                               # the BL, BR columns (the stance legs' are the law's own)
        v = ff[1].copy()
        v[k // 4, 4 + k % 4] += d
        return final(torques=stance_drive((8.0, [[-60.0, 1.1 * m * g]], [[5.0, 0.0]]), robot.com(q0), [0.1, 0.0],
                                          m, g, stance=("FL", "FR"), kp=100.0, kd=20.0, servos=servos,
                                          feedforward=(ff[0], v)))
    fd = fd_columns(ff_entry, 12, 1e-5).reshape(24, 3, 4)
    assert rel(s.dx["torques"][:, :, 4:], fd) <= RTOL
    assert np.abs(s.dx["torques"][:, :, :4]).max() <= 1e-9 * np.abs(fd).max()

    def knot(k, d):
        i, rest = divmod(k, 6)
        c = cons[2 + i]
        t, y, yd = (np.array(v, float) for v in c.params)
        (y if rest < 3 else yd)[rest % 3] += d
        return final(constraints=cons[:2 + i] + [JointTrajectory.table(c.joint, t, y, yd)] + cons[3 + i:])
    assert rel(s.dx["targets"], fd_columns(knot, 12, 1e-6)) <= RTOL
    assert rel(s.dx["t_end"], central_t_end(final, kw["t_end"])) <= RTOL


def test_a_flight_on_tabulated_swing_paths_through_touchdown_and_impact(robot):
    q0, qd0, kw = flight(robot)
    cons = swing_rows(q0, qd0, (8, 9), 0.04, 0.3)
    kw = {**kw, "constraints": cons, "constraint_tol": 1e-3}
    s = robot.simulate_sensitivities(q0, qd0, impact=True, wrt=("x0", "targets", "t_end"), **kw)
    assert s.event == "touchdown" and s.event_time > 0.04          # the run crosses the inner knot
    fd = central(robot, q0, qd0, kw, impact=True, blocks=("x0", "t_end"), eps=1e-5)

    def knot(k, d):
        i, rest = divmod(k, 6)
        c = cons[i]
        t, y, yd = (np.array(v, float) for v in c.params)
        (y if rest < 3 else yd)[rest % 3] += d
        moved = cons[:i] + [JointTrajectory.table(c.joint, t, y, yd)] + cons[i + 1:]
        tr = robot.simulate(q0, qd0, **{**kw, "constraints": moved})
        toe = fs.constraints.toe_index(tr.event_toe)
        landed = moved + [ToeContact(tr.event_toe, robot.toe_positions(tr.q[-1])[toe])]
        ve = robot.impact(tr.q[-1], tr.qd[-1], landed, t=tr.event_time, tolerance=1e-3)
        return np.concatenate([tr.q[-1], ve, [tr.event_time]])
    both = fd_columns(knot, 12, 1e-6)
    fd["targets"] = (both[:24], both[24])
    check(s, fd, floors={"t_end": 1e-3})


def test_a_per_stage_torque_table_replays_the_law_and_its_derivatives(robot):
    """The take-off law's torques of every evaluation (stage_u) replayed open loop: the same
    run, and the derivative along the stage table against central differences along a few
    random directions of the (1 + 4 n) x 8 table."""
    q0, qd0, kw = law_takeoff(robot)
    tr, law = robot.simulate(q0, qd0, sensitivities=("x0",), **kw)
    stages = tr.stage_u
    kw2 = {**kw, "torques": ("stages", stages)}
    tr2, s = robot.simulate(q0, qd0, sensitivities=("x0", "torques"), **kw2)
    assert s.dx["torques"].shape == (24,) + stages.shape
    assert np.allclose(s.x, law.x, rtol=0, atol=1e-9)
    rng = np.random.default_rng(3)
    for _ in range(3):
        e = rng.standard_normal(stages.shape)
        h = 1e-4
        fd = (final_of(robot, q0, qd0, kw2)(torques=("stages", stages + h * e))
              - final_of(robot, q0, qd0, kw2)(torques=("stages", stages - h * e))) / (2 * h)
        assert rel(np.tensordot(s.dx["torques"], e, axes=2), fd) <= RTOL
    # open loop, the start state moves the run differently than under the feedback law
    assert rel(s.dx["x0"], law.dx["x0"]) > 1e-3


def test_the_law_run_maps_constraint_preserving_perturbations_to_constraint_preserving_ones(robot):
    q0, qd0, kw = law_takeoff(robot)
    kw = {**kw, "dt": 5e-4, "t_end": 0.04}
    s = robot.simulate_sensitivities(q0, qd0, wrt=("x0",), **kw)
    cons = kw["constraints"][:-1]                  # the rows of the toes and locks (the spine path moves in t)
    c0 = linearised_constraints(robot, cons, q0, qd0)
    c1 = linearised_constraints(robot, cons, s.q, s.qd)
    _, sv, vt = np.linalg.svd(c0)
    tangent = vt[len(sv[sv > 1e-9 * sv[0]]):].T
    image = s.dx["x0"] @ tangent
    worst = np.abs(c1 @ image).max(axis=0) / (np.linalg.norm(c1, 2) * np.linalg.norm(image, axis=0))
    assert worst.max() <= 1e-9, worst.max()


# ------------------------------------------------------------------ the take-off plan
def test_takeoff_plan_sensitivities_match_central_differences_of_replanned_takeoffs():
    """d(v_G(LO), theta_LA)/d(c, impulses, spine law) of a plan (Table 5's first case, a
    harmonic spine law) against central differences of re-planned take-offs: the back legs
    placed again on the moved toe, the force fitted again to the moved impulses, the moved
    spine law (the start state projected onto it), the same RK4 step, the lift-off lock."""
    from flexspine.paper import rigid_flight, table5
    from flexspine.paper.spine import flexible_start
    from flexspine.takeoff.forces import planned_force
    from flexspine.takeoff.liftoff import lock_at_liftoff
    from flexspine.takeoff.pose import place_back_legs
    from flexspine.takeoff.sensitivity import takeoff_sensitivities

    rf = rigid_flight(table5()[0])
    start = flexible_start(rf, None)
    T = rf.T_TO
    law = JointTrajectory.harmonic(3, offset=start.q[3] - 0.04, amplitude=0.04, omega=np.pi / T, phase=0.0)
    plan = fs.plan_takeoff(rf.robot, start.q, start.qd, rf.v_LO, duration=T, frequency=rf.f, toe=0.16, spine=law)
    s = takeoff_sensitivities(plan)
    assert np.allclose(s.v_G, plan.liftoff.v_G, rtol=0, atol=1e-9) and abs(s.theta_LA - plan.liftoff.theta_LA) < 1e-9
    robot, f = plan.robot, plan.planned.omega / (2 * np.pi)

    def outcome(c, impulse, spine=law):
        q0, qd0 = place_back_legs(robot, plan.q0, plan.qd0, c, plan.knee)
        omega, sin, cos = planned_force(plan.force_shape, f, T, impulse).spec()
        drive = ("toe_force", omega, sin, cos, robot.com(q0).tolist(), robot.com_velocity(q0, qd0).tolist(),
                 robot.total_mass, float(robot.g), 0.0, 0.0)
        rows = [ToeContact("BL", (c, 0.0)), ToeContact("BR", (c, 0.0))] + list(plan.constraints[2:-1]) + [spine]
        run = robot.simulate_sensitivities(q0, qd0, t_end=T, dt=plan.dt, constraints=rows, torques=drive, wrt=(),
                                           constraint_tol=1e-3)
        lo = lock_at_liftoff(robot, T, run.q, run.qd, plan.flight_time)
        return np.array([lo.v_G[0], lo.v_G[1], lo.theta_LA])

    c, imp = plan.c, np.asarray(plan.planned.impulse, dtype=float)
    h = 1e-6
    assert rel(s.d["c"], (outcome(c + h, imp) - outcome(c - h, imp)) / (2 * h)) <= RTOL
    fd = np.array([(outcome(c, imp + e) - outcome(c, imp - e)) / 2e-4 for e in 1e-4 * np.eye(2)]).T
    assert rel(s.d["impulse"], fd) <= RTOL

    def moved(k, d):
        p = list(law.params)
        p[k] += d
        return JointTrajectory.harmonic(3, offset=p[0], amplitude=p[1], omega=p[2], phase=p[3])
    fd = np.array([(outcome(c, imp, moved(k, h)) - outcome(c, imp, moved(k, -h))) / (2 * h) for k in range(4)]).T
    assert s.d["spine"].shape == (3, 4) and rel(s.d["spine"], fd) <= RTOL
    assert s.d["flight_time"][2] == plan.liftoff.omega
