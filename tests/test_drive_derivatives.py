"""Exact derivatives of a toe-force law's per-state dynamics (docs/derivatives.md).

``Robot.drive_dynamics_derivatives`` gives ``(u, qdd)`` of the law at a state and
``d(u, qdd)/d(q, qd, t)``; they are checked against central differences of its own
``(u, qdd)`` (the law's KKT solve, evaluated anew at every perturbed state) at states of a
take-off plan's stance, under the plan's drive and under a drive with swing servos, a spine
servo and a feed-forward table.
"""

import numpy as np
import pytest

import flexspine
from flexspine import ToeContact
from flexspine.paper import table5
from flexspine.stance import Servo, stance_drive

H = 1e-6
RTOL = 1e-6


@pytest.fixture(scope="module")
def plan():
    return flexspine.plan_takeoff_for_case(table5()[1])


def servo_drive(plan):
    """The plan's force with CoM gains, the front legs and the spine under PD servos and a sloped
    feed-forward on the front hips (none of them locked: the servos' terms are differentiated)."""
    q0 = plan.q[0]
    servos = [Servo.hold(j, float(q0[j]), 80.0, 3.0) for j in (4, 5, 6, 7)]
    servos.append(Servo.hold("phi_S", 0.0, 150.0, 2.0))
    ff = np.zeros((2, 8))
    ff[1, 0], ff[1, 2] = 4.0, -3.0
    return stance_drive(plan.planned, plan.r_G[0], plan.v_G[0], plan.mass, float(plan.robot.g),
                        ("BL", "BR"), kp=625.0, kd=50.0, servos=servos,
                        feedforward=([0.0, plan.duration], ff))


def law(robot, q, qd, drive, cons, t, w):
    u, qdd, *_ = robot.drive_dynamics_derivatives(q, qd, drive, cons, t=t, stabilization=w)
    return np.concatenate([u, qdd])


def central(robot, q, qd, drive, cons, t, w):
    """Central differences of (u, qdd) (20 values) in q, qd (12 each) and t."""
    cols = []
    for which in range(25):
        dq, dqd, dt = np.zeros(12), np.zeros(12), 0.0
        if which < 12:
            dq[which] = H
        elif which < 24:
            dqd[which - 12] = H
        else:
            dt = H
        fp = law(robot, q + dq, qd + dqd, drive, cons, t + dt, w)
        fm = law(robot, q - dq, qd - dqd, drive, cons, t - dt, w)
        cols.append((fp - fm) / (2 * H))
    return np.array(cols).T          # (20, 25)


def exact(robot, q, qd, drive, cons, t, w):
    _, _, du_dq, du_dqd, dqdd_dq, dqdd_dqd, du_dt, dqdd_dt = robot.drive_dynamics_derivatives(
        q, qd, drive, cons, t=t, stabilization=w)
    top = np.hstack([du_dq, du_dqd, du_dt[:, None]])
    bottom = np.hstack([dqdd_dq, dqdd_dqd, dqdd_dt[:, None]])
    return np.vstack([top, bottom])


def rel(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


@pytest.mark.parametrize("kind", ["plan", "servos"])
def test_matches_central_differences_along_the_stance(plan, kind):
    robot = plan.robot
    if kind == "plan":
        drive, cons, w = plan.drive(625.0, 50.0), plan.constraints, 40.0
    else:
        drive, cons, w = servo_drive(plan), [c for c in plan.constraints if isinstance(c, ToeContact)], 40.0
    worst = []
    for k in np.linspace(0, len(plan.t) - 1, 4).astype(int)[:3] + 5:
        q, qd, t = plan.q[k], plan.qd[k], float(plan.t[k])
        J, F = exact(robot, q, qd, drive, cons, t, w), central(robot, q, qd, drive, cons, t, w)
        # each block against its own scale: du/d(q, qd), du/dt, dqdd/d(q, qd), dqdd/dt
        for rows in (slice(0, 8), slice(8, 20)):
            for c in (slice(0, 24), slice(24, 25)):
                if np.max(np.abs(F[rows, c])) > 1e-6:
                    worst.append(rel(J[rows, c], F[rows, c]))
        if kind == "plan":      # the front legs are locked rows, not driven: their torques stay 0
            assert np.max(np.abs(J[:4])) == 0.0
    assert len(worst) >= 10
    assert max(worst) < RTOL, worst


def test_values_are_the_simulated_law(plan):
    """(u, qdd) at a plan state are the stance run's recorded torques and accelerations."""
    robot, k = plan.robot, len(plan.t) // 2
    u, qdd, *_ = robot.drive_dynamics_derivatives(plan.q[k], plan.qd[k], plan.drive(), plan.constraints,
                                                  t=float(plan.t[k]))
    assert np.max(np.abs(u - plan.u_ff[k])) <= 1e-12 * np.max(np.abs(plan.u_ff[k]))
    assert np.max(np.abs(qdd - plan.qdd[k])) <= 1e-12 * np.max(np.abs(plan.qdd[k]))


def test_a_stack_is_the_states_one_by_one(plan):
    robot, idx = plan.robot, [3, 60, 120]
    drive = plan.drive(625.0, 50.0)
    many = robot.drive_dynamics_derivatives(plan.q[idx], plan.qd[idx], drive, plan.constraints, t=0.05)
    for j, k in enumerate(idx):
        one = robot.drive_dynamics_derivatives(plan.q[k], plan.qd[k], drive, plan.constraints, t=0.05)
        for a, b in zip(many, one):
            assert a.shape[1:] == b.shape
            np.testing.assert_array_equal(a[j], b)


@pytest.mark.parametrize("change, match", [
    (dict(q=np.zeros(11)), r"\bq\b"),
    (dict(qd=np.zeros((2, 12))), r"qd"),
    (dict(t=float("nan")), r"\bt\b"),
    (dict(stabilization=-1.0), r"stabilization"),
    (dict(drive=None), r"drive"),
    (dict(drive=("stages", np.zeros((4, 8)))), r"drive"),
    (dict(constraints=[]), r"held by the constraint set"),
])
def test_bad_input_is_named(plan, change, match):
    args = dict(q=plan.q[10], qd=plan.qd[10], drive=plan.drive(), constraints=plan.constraints, t=0.0,
                stabilization=0.0)
    args.update(change)
    with pytest.raises(ValueError, match=match):
        plan.robot.drive_dynamics_derivatives(**args)
