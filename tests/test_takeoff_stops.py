"""The open-loop take-off with the joint ranges as stops (``open_loop_takeoff(..., stops=True)``,
docs/consistent-takeoff.md, "Joint stops in the open loop").

The rigid trunk's consistent feed-forward replayed on a flexed trunk with a passive spine
(the "same leg torques, passive" run) drives phi_S past its -60 deg end. With stops the spine
takes a plastic impact onto the end, is held and released. Checked against what the take-off
code does not compute itself:

- before the stop the run is the core's integrator without limits on the same torque table
  (to 1e-9; measured 0 difference: the same steps);
- the impact: qd+ and the kinetic-energy loss of the plastic impact written here from M and
  the rows' Jacobian (Delassus: loss = 1/2 w^T D^-1 w, w = J qd-, D = J M^-1 J^T), to 1e-9
  relative (measured: qd+ to 1.3e-14 rad/s, the loss 65.70 J to 2e-15 relative);
- while held phi_S is at its end (1e-9 rad; measured exactly) at rest, and no recorded joint
  leaves its range.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import flexspine
from flexspine.feasibility import check_feasibility
from flexspine.limits_sim import range_exits
from flexspine.paper import rigid_flight, table5
from flexspine.paper.spine import flexible_start, spine_motion
from flexspine.studies.consistent import rigid_consistent_plan
from flexspine.takeoff.track import _world


@pytest.fixture(scope="module")
def passive():
    robot = flexspine.Robot.bqr3()
    case = table5()[0]
    plan = rigid_consistent_plan(case, robot=robot, dt=5e-4)
    start = flexible_start(rigid_flight(case, robot), math.radians(-20), robot=robot, knee="forward")
    world = robot.replace(k_s=spine_motion(case, start.phi_s0, robot=robot).k_s)
    kw = dict(robot=world, q0=start.q, qd0=start.qd, spine="passive")
    return plan, world, kw


def test_the_passive_spine_stops_at_its_end(passive):
    plan, world, kw = passive
    free = flexspine.open_loop_takeoff(plan, **kw)
    run = flexspine.open_loop_takeoff(plan, stops=True, **kw)
    lim = world.limits
    # without stops phi_S runs far past its end; with them it stops there
    assert free.diagnostics.spine_range[0] < lim["phi_S"].lo - 1.0
    assert [(s.joint, s.end) for s in run.stops] == [("phi_S", "lo")]
    stop = run.stops[0]
    assert stop.rate_before < 0.0 and stop.impact_loss > 0.0
    assert run.diagnostics.stop_impact_loss == pytest.approx(stop.impact_loss, rel=1e-15)
    assert run.diagnostics.spine_range[0] >= lim["phi_S"].lo - 1e-9
    assert range_exits(run.takeoff_trajectory, lim) == []
    kinds = {v.kind for v in check_feasibility(world, run).of_kind("joint_range")}
    assert kinds == set() and check_feasibility(world, free).of_kind("joint_range")
    # held at the end, at rest, between the impact and the release
    held = (run.t > stop.t_start) & (run.t < stop.t_end)
    assert held.sum() > 10
    assert np.max(np.abs(run.q[held, 3] - lim["phi_S"].lo)) < 1e-9
    assert np.max(np.abs(run.qd[held, 3])) < 1e-9


def test_before_the_stop_the_run_is_the_unlimited_one(passive):
    plan, world, kw = passive
    run = flexspine.open_loop_takeoff(plan, stops=True, flight=False, **kw)
    w, q, qd, rows = _world(plan, kw["robot"], kw["q0"], kw["qd0"], "passive")
    ref = w.replace(limits=None).simulate(q, qd, t_end=float(plan.duration), dt=plan.dt, constraints=rows,
                                          torques=(plan.t, plan.u_ff))
    t_stop = run.stops[0].t_start
    n = int(np.searchsorted(ref.t, t_stop))            # the steps before the stop's event
    assert n > 50
    np.testing.assert_array_equal(run.t[:n], ref.t[:n])
    assert np.max(np.abs(run.q[:n] - ref.q[:n])) < 1e-9
    assert np.max(np.abs(run.qd[:n] - ref.qd[:n])) < 1e-9


def test_the_stop_impact_is_the_plastic_impact_of_its_rows(passive):
    plan, world, kw = passive
    run = flexspine.open_loop_takeoff(plan, stops=True, flight=False, **kw)
    tr = run.takeoff_trajectory
    k = int(np.flatnonzero(tr.t == run.stops[0].t_start)[0])   # recorded twice: before, after the impact
    q, v_minus, v_plus = tr.q[k], tr.qd[k], tr.qd[k + 1]
    assert np.max(np.abs(tr.q[k + 1] - q)) < 1e-9               # the next phase starts where the impact was
    # the rows at the impact: BL and BR toes, the four front-leg locks, the stop on phi_S
    Jt = np.asarray(world.toe_jacobians(q), dtype=float)
    J = np.vstack([Jt[2], Jt[3]] + [np.eye(12)[i] for i in (4, 5, 6, 7, 3)])
    M = np.asarray(world.mass_matrix(q), dtype=float)
    MinvJt = np.linalg.solve(M, J.T)
    D = J @ MinvJt
    w = J @ v_minus
    assert np.max(np.abs(w[:-1])) < 1e-9 * abs(w[-1])        # only the stop's row approaches
    lam = np.linalg.solve(D, w)
    expected = v_minus - MinvJt @ lam
    assert np.max(np.abs(v_plus - expected)) < 1e-9 * np.max(np.abs(v_minus))
    loss = 0.5 * float(w @ lam)
    assert run.stops[0].impact_loss == pytest.approx(loss, rel=1e-9)
    kin = 0.5 * float(v_minus @ M @ v_minus) - 0.5 * float(v_plus @ M @ v_plus)
    assert kin == pytest.approx(loss, rel=1e-9)


def test_no_stop_reached_is_the_table_run():
    plan = flexspine.plan_takeoff_for_case(table5()[1])
    run = flexspine.open_loop_takeoff(plan, stops=True, flight=False)
    w, q, qd, rows = _world(plan, None, None, None, "prescribed")
    ref = w.simulate(q, qd, t_end=float(plan.duration), dt=plan.dt, constraints=rows, torques=(plan.t, plan.u_ff))
    assert run.stops == () and run.diagnostics.stop_impact_loss == 0.0
    assert len(run.t) == len(ref.t) and np.max(np.abs(run.q - ref.q)) < 1e-12
    assert np.max(np.abs(run.spine_torque - ref.multipliers[:, 8])) < 1e-9 * np.max(np.abs(ref.toe_forces))


def test_bad_stops_are_refused(passive):
    plan, world, kw = passive
    with pytest.raises(ValueError, match="stops must be True or False"):
        flexspine.open_loop_takeoff(plan, stops="yes", **kw)
    with pytest.raises(ValueError, match="stops=True needs a robot with limits"):
        flexspine.open_loop_takeoff(plan, stops=True, contact=flexspine.FrictionContact(("BL", "BR"), 0.8),
                                    **{**kw, "robot": world.replace(limits=None)})
    unlimited = dict(kw, robot=world.replace(limits=None))
    with pytest.raises(ValueError, match="stops=True needs a robot with limits"):
        flexspine.open_loop_takeoff(plan, stops=True, **unlimited)
