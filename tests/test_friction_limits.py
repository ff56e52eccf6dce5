"""Joint stops and motor envelopes in a run with friction contact (docs/contact.md, "Joint
stops and motors in a friction run"; ``Robot.simulate(contact=..., limits=...)``).

Checked against what the friction run does not compute itself:

- mu = 1e3, the passive spine of the "same leg torques" take-off driven onto its -60 deg
  stop: the limits run with the back toes held bilaterally
  (``flexspine.limits_sim.simulate_with_stops``: the core's integrator, phases chained
  through the stop in Python) to 1e-9 until the first slip or lift-off, the stop's impact,
  hold and release included (measured: q 8.4e-15, qd 1.9e-13, toe forces 6.3e-12 N of
  763 N, the stop's torque 9.7e-13 N m, the impact loss 6e-13 J of 65.7 J);
- limits no joint reaches and torques inside the envelopes: the friction run without
  limits, bit for bit;
- every joint stop's impact: the loss is ``T(qd-) - T(qd+)`` of the robot's energy at the
  recorded states (never negative) and the joint is at rest after it; over the run the
  energy balance ``E(t) - E(0) - W_u(t) + losses(t)`` never grows (sticking toes and locks
  do no work, sliding toes dissipate; measured <= 1.2e-4 J on a scale of 757 J), and with
  sticking toes it holds both ways to 3e-5 of the scale (measured 8.9e-3 J: the trapezoid
  rule on the recorded torque power);
- the motors: every applied torque within the envelope of ``flexspine.limits.Motor`` at the
  recorded joint speed, a take-off tracker's toe-force law's included (envelopes far above
  its torques: its bits);
- ``simulate_many(contact=)`` in parallel: each run the bits of the serial loop.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import flexspine
from flexspine import FrictionContact
from flexspine.limits import Limits
from flexspine.limits_sim import simulate_with_stops
from flexspine.paper import rigid_flight, table5
from flexspine.paper.spine import flexible_start, spine_motion
from flexspine.studies.consistent import rigid_consistent_plan
from flexspine.takeoff.track import _world

BACK = ("BL", "BR")
ROBOT = flexspine.Robot.bqr3()
STAND = np.array([0, .5, 0, 0, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8])


def _on_back_toes(q):
    q = np.array(q, dtype=float)
    q[1] -= ROBOT.toe_positions(q)[2, 1]
    return q


def _push():
    """Back legs pushing from a stance on the back toes (a slip, lift-offs, stops, clipping)."""
    u = np.zeros(8)
    u[4], u[5] = -60.0, 80.0
    return _on_back_toes(STAND), ([0.0], [u])


@pytest.fixture(scope="module")
def passive():
    """The "same leg torques, passive" take-off: the passive spine reaches its -60 deg stop."""
    case = table5()[0]
    plan = rigid_consistent_plan(case, robot=ROBOT, dt=5e-4)
    start = flexible_start(rigid_flight(case, ROBOT), math.radians(-20), robot=ROBOT, knee="forward")
    world = ROBOT.replace(k_s=spine_motion(case, start.phi_s0, robot=ROBOT).k_s)
    w, q, qd, rows = _world(plan, world, start.q, start.qd, "passive")
    return plan, w, q, qd, rows


def _friction(passive, mu, apply=("stops",)):
    plan, w, q, qd, rows = passive
    return w.simulate(q, qd, t_end=float(plan.duration), dt=plan.dt, constraints=list(rows[2:]),
                      torques=(plan.t, plan.u_ff), contact=FrictionContact(BACK, mu), limits=w.limits,
                      apply_limits=apply)


def test_large_mu_with_stops_is_the_limits_run(passive):
    plan, w, q, qd, rows = passive
    ref = simulate_with_stops(w, q, qd, t_end=float(plan.duration), dt=plan.dt, constraints=list(rows),
                              torques=(plan.t, plan.u_ff), limits=w.limits, saturate=False, stabilization=None,
                              project=True)
    run = _friction(passive, 1e3)
    kinds = [e.kind for e in run.contact_events]
    assert kinds[:3] == ["start", "joint_stop", "joint_release"]
    assert [(s.joint, s.end, s.released) for s in ref.stops] == [("phi_S", "lo", True)]
    # until the first slip or lift-off (the bilateral run has neither)
    t_toe = min([e.t for e in run.contact_events if e.kind in ("slip", "liftoff")] + [np.inf])
    assert t_toe > ref.stops[0].t_end
    n = int(np.sum(run.t < t_toe))
    assert n == int(np.sum(ref.t < t_toe)) > 300           # the same steps, the events recorded twice in both
    assert np.max(np.abs(run.t[:n] - ref.t[:n])) < 1e-12
    assert np.max(np.abs(run.q[:n] - ref.q[:n])) < 1e-9
    assert np.max(np.abs(run.qd[:n] - ref.qd[:n])) < 1e-9
    forces = np.concatenate([p.toe_forces for p in ref.phases])
    assert np.max(np.abs(run.toe_forces[:n] - forces[:n])) < 1e-9 * np.max(np.abs(forces))
    # the stop: the same impact, hold and release
    mine, theirs = run.stops[0], ref.stops[0]
    assert (mine.joint, mine.end, mine.angle, mine.released) == (theirs.joint, theirs.end, theirs.angle, True)
    assert abs(mine.t_start - theirs.t_start) < 1e-12 and abs(mine.t_end - theirs.t_end) < 1e-12
    assert mine.impact_loss == pytest.approx(theirs.impact_loss, rel=1e-9)
    assert mine.impulse == pytest.approx(theirs.impulse, rel=1e-9)
    assert mine.rate_before == pytest.approx(theirs.rate_before, rel=1e-9)
    n0, held = len(ref.phases[0].t), ref.phases[1]
    lock = held.multipliers[:, -1]                          # the stop's lock row in the limits run
    torque = run.stop_torque[n0:n0 + len(held.t), 0]
    assert np.max(np.abs(torque - lock)) < 1e-9 * np.max(np.abs(lock))
    assert np.all(run.stop_torque[:n0] == 0.0) and np.all(run.stop_torque[n0 + len(held.t):n, 0] == 0.0)
    assert run.multipliers.shape[1] == 4                    # the caller's rows only (the front-leg locks)


def test_unreached_limits_change_no_bit():
    q, u = _push()
    c = FrictionContact(BACK, 2.0)
    plain = ROBOT.simulate(q, np.zeros(12), t_end=0.06, dt=2e-4, torques=u, contact=c)
    limited = ROBOT.simulate(q, np.zeros(12), t_end=0.06, dt=2e-4, torques=u, contact=c, limits=ROBOT.limits)
    assert limited.stops == () and not limited.saturation.saturated
    assert [e.kind for e in limited.contact_events] == [e.kind for e in plain.contact_events]
    for name in ("t", "q", "qd", "qdd", "u", "toe_forces", "multipliers", "mode_codes"):
        np.testing.assert_array_equal(getattr(limited, name), getattr(plain, name), err_msg=name)
    np.testing.assert_array_equal(limited.u_demand, limited.u)
    assert np.all(limited.stop_torque == 0.0)
    wide = Limits.uniform(-100.0, 100.0, mu=1.0)
    watched = ROBOT.simulate(q, np.zeros(12), t_end=0.06, dt=2e-4, torques=u, contact=c, limits=wide,
                             apply_limits=("stops",))
    assert watched.u_demand is None and watched.saturation is None
    np.testing.assert_array_equal(watched.q, plain.q)


def _energy_residual(robot, run):
    """``E(t) - E(0) - W_u(t) + losses(t)`` at the recorded states, and the work scale."""
    E = np.array([sum(robot.energy(run.q[i], run.qd[i])) for i in range(len(run.t))])
    p = np.einsum("ij,ij->i", run.u, run.qd[:, 4:])
    W = np.concatenate([[0.0], np.cumsum(0.5 * np.diff(run.t) * (p[1:] + p[:-1]))])
    losses = np.zeros(len(run.t))
    for e in run.contact_events[1:]:
        k = int(np.flatnonzero(np.abs(run.t - e.t) <= 1e-15)[-1])   # the state after the event
        losses[k:] += e.impact_loss
    return E - E[0] - W + losses, float(np.max(np.abs(W)) + E[0])


@pytest.mark.parametrize("mu", [1e3, 0.5, 0.35])
def test_stop_impacts_never_gain_energy(passive, mu):
    w = passive[1]
    run = _friction(passive, mu)
    stops = [e for e in run.contact_events if e.kind == "joint_stop"]
    assert stops and len(run.stops) == len(stops)
    for e in stops:
        # the records at the event's time: the state before the first event there, then the
        # state after each event at that time, in order
        k = np.flatnonzero(np.abs(run.t - e.t) <= 1e-15)
        same = [x for x in run.contact_events[1:] if abs(x.t - e.t) <= 1e-15]
        assert len(k) == len(same) + 1
        after = int(k[0]) + 1 + same.index(e)
        before = after - 1
        j = flexspine.COORDINATE_NAMES.index(e.joint)
        assert run.qd[before, j] == e.rate_before and abs(run.qd[after, j]) < 1e-9
        loss = w.energy(run.q[before], run.qd[before])[0] - w.energy(run.q[before], run.qd[after])[0]
        assert e.impact_loss == pytest.approx(loss, rel=1e-9, abs=1e-9) and e.impact_loss >= 0.0
        lim = w.limits[e.joint]
        assert abs(run.q[after, j] - (lim.lo if e.end == "lo" else lim.hi)) < 1e-9
    # while held, the stop pushes (>= 0 at lo, <= 0 at hi) at every state between events (at
    # an event's time the stops that pull are released one after the other, as the limits
    # run's phases release them); no recorded joint leaves its range
    at_event = np.any(np.abs(run.t[:, None] - np.array([e.t for e in run.contact_events])[None, :]) <= 1e-15, axis=1)
    for s in run.stops:
        i = flexspine.COORDINATE_NAMES.index(s.joint) - 3
        inside = (run.t > s.t_start) & (run.t < s.t_end) & ~at_event
        sign = 1.0 if s.end == "lo" else -1.0
        assert np.all(sign * run.stop_torque[inside, i] >= -1e-9 * max(1.0, np.abs(run.stop_torque).max()))
    for j in w.limits.joints:
        assert np.all(run.q[:, j.index] >= j.lo - 1e-9) and np.all(run.q[:, j.index] <= j.hi + 1e-9)
    res, scale = _energy_residual(w, run)
    assert np.max(res) < 1e-5 * scale                        # never gains
    if mu == 1e3:                                            # sticking toes: the balance holds until the slip
        t_toe = min(e.t for e in run.contact_events if e.kind in ("slip", "liftoff"))
        assert np.max(np.abs(res[run.t < t_toe])) < 3e-5 * scale   # the trapezoid rule's O(h^2) on W_u
    else:
        assert np.min(res) < -1e-3 * scale                   # the sliding toes dissipate


def test_motors_clip_the_friction_run():
    q, u = _push()
    run = ROBOT.simulate(q, np.zeros(12), t_end=0.3, dt=2e-4, torques=u, contact=FrictionContact(BACK, 2.0),
                         limits=ROBOT.limits)
    sat = run.saturation
    assert sat.saturated and "a_hBL" in sat.joints and "saturated" in repr(run)
    clipped = np.any(run.u != run.u_demand, axis=1)
    assert clipped.any()
    for k, j in enumerate(ROBOT.limits.joints[1:]):
        bound = j.motor.torque_limit(run.qd[:, 4 + k], run.u_demand[:, k])
        assert np.all(np.abs(run.u[:, k]) <= bound * (1 + 1e-12) + 1e-12), j.joint
        on = np.abs(run.u_demand[:, k]) > bound
        np.testing.assert_allclose(np.abs(run.u[on, k]), bound[on], rtol=1e-12)
    assert run.stops and all(s.impact_loss >= 0.0 for s in run.stops)
    assert "StopInterval(" in repr(run.stops[0])


def test_simulate_many_with_contact_is_the_serial_loop():
    q, u = _push()
    u2 = ([0.0], [np.asarray(u[1][0]) * 0.5])
    runs = [dict(q0=q, qd0=np.zeros(12), t_end=0.05, torques=u), dict(q0=q, qd0=np.zeros(12), t_end=0.08),
            dict(q0=q, qd0=np.zeros(12), t_end=0.12, torques=u2), dict(q0=q, qd0=np.zeros(12), t_end=0.2, torques=u)]
    for kw in (dict(contact=FrictionContact(BACK, 2.0)),
               dict(contact=FrictionContact(BACK, 0.4), limits=ROBOT.limits)):
        many = ROBOT.simulate_many(runs, dt=2e-4, **kw)
        for r, tr in zip(runs, many):
            one = ROBOT.simulate(r["q0"], r["qd0"], t_end=r["t_end"], dt=2e-4, torques=r.get("torques"), **kw)
            for name in ("t", "q", "qd", "qdd", "u", "toe_forces", "multipliers", "mode_codes"):
                np.testing.assert_array_equal(getattr(tr, name), getattr(one, name), err_msg=name)
            assert [(e.kind, e.t) for e in tr.contact_events] == [(e.kind, e.t) for e in one.contact_events]
            assert tr.stops == one.stops
    low = q.copy()
    low[1] -= 0.01                                            # the back toes 1 cm below the ground
    with pytest.raises(ValueError, match=r"runs\[1\]: .*below the ground"):
        ROBOT.simulate_many([runs[0], dict(q0=low, qd0=np.zeros(12), t_end=0.01)], dt=1e-3,
                            contact=FrictionContact(BACK, 2.0))
    with pytest.raises(ValueError, match=r"runs\[0\]: q0 and qd0 must have shape"):
        ROBOT.simulate_many([dict(q0=q[:6], qd0=np.zeros(12), t_end=0.01)], dt=1e-3, contact=FrictionContact(BACK, 2.0))


def test_open_loop_takeoff_with_contact_and_stops(passive):
    """``open_loop_takeoff(contact=, stops=True)``: the friction run with the stops; with a
    large mu it is the held-toe run with stops (``stops=True`` alone) until the first slip."""
    case = table5()[0]
    plan = rigid_consistent_plan(case, robot=ROBOT, dt=5e-4)
    start = flexible_start(rigid_flight(case, ROBOT), math.radians(-20), robot=ROBOT, knee="forward")
    world = passive[1]
    kw = dict(robot=world, q0=start.q, qd0=start.qd, spine="passive", flight=False)
    held = flexspine.open_loop_takeoff(plan, stops=True, **kw)
    run = flexspine.open_loop_takeoff(plan, stops=True, contact=FrictionContact(BACK, 1e3), **kw)
    assert [(s.joint, s.end) for s in run.stops] == [(s.joint, s.end) for s in held.stops] == [("phi_S", "lo")]
    assert run.stops[0].impact_loss == pytest.approx(held.stops[0].impact_loss, rel=1e-9)
    assert run.diagnostics.stop_impact_loss == pytest.approx(held.diagnostics.stop_impact_loss, rel=1e-9)
    tr = run.takeoff_trajectory
    t_toe = min([e.t for e in tr.contact_events if e.kind in ("slip", "liftoff")] + [np.inf])
    n = int(np.sum(run.t < t_toe))
    assert n == int(np.sum(held.t < t_toe)) > 300
    assert np.max(np.abs(run.q[:n] - held.q[:n])) < 1e-9
    assert run.diagnostics.spine_range[0] >= world.limits["phi_S"].lo - 1e-9


def test_a_toe_force_law_is_clipped_and_bad_starts_are_refused():
    """The tracker's law under Coulomb toes with the motors: every stage's torques clipped;
    a motor envelope far above the law's torques leaves every bit; a joint starting outside
    its range is refused, naming q0."""
    from flexspine._contact import simulate_contact
    from flexspine.takeoff.track import DEFAULT_GAINS

    plan = flexspine.plan_takeoff_for_case(table5()[1])
    world, q, qd, rows = _world(plan, None, None, None, "prescribed")
    wn, zeta = DEFAULT_GAINS
    drive = plan.drive(wn * wn, 2.0 * zeta * wn)
    kw = dict(t_end=float(plan.duration), dt=plan.dt, t0=0.0, constraints=list(rows[2:]), torques=(None, None),
              drive=drive, stabilization=None, project=True, record_every=1, constraint_tol=1e-6, energy_tol=1e-2)
    c = FrictionContact(BACK, 1e3)
    plain = simulate_contact(world, q, qd, c, **kw)
    half = world.limits
    for j in half.joints[1:]:
        half = half.replace_joint(j.joint, motor=dataclasses.replace(j.motor, peak_torque=0.5 * j.motor.peak_torque,
                                                                     stall_torque=0.5 * j.motor.stall_torque))
    clipped = simulate_contact(world, q, qd, c, limits=half, apply_limits=("torques",), **kw)
    assert clipped.saturation.saturated and clipped.stops == ()
    for k, j in enumerate(half.joints[1:]):
        bound = j.motor.torque_limit(clipped.qd[:, 4 + k], clipped.u_demand[:, k])
        assert np.all(np.abs(clipped.u[:, k]) <= bound * (1 + 1e-12) + 1e-12), j.joint
    assert np.max(np.abs(clipped.q[-1] - plain.q[-1])) > 1e-6
    big = world.limits
    for j in big.joints[1:]:
        big = big.replace_joint(j.joint, motor=dataclasses.replace(j.motor, peak_torque=1e6, stall_torque=1e6,
                                                                   no_load_speed=1e6))
    same = simulate_contact(world, q, qd, c, limits=big, apply_limits=("torques",), **kw)
    assert not same.saturation.saturated
    np.testing.assert_array_equal(same.q, plain.q)
    np.testing.assert_array_equal(same.u, plain.u)
    out = _on_back_toes(STAND)
    out[5] = 3.0                                           # the front-left knee beyond its upper end (160 deg)
    with pytest.raises(ValueError, match=r"argument q0: a_kFL = 3 rad is outside its range"):
        ROBOT.simulate(_on_back_toes(out), np.zeros(12), t_end=0.01, dt=1e-3, contact=c, limits=ROBOT.limits)
