"""Performing the consistent plan: CoM tracking and the open-loop replay (docs/model.md section 8).

Tolerances and measured values:
- on the plan's own robot and state, tracking equals open loop to 1e-9 relative in v_G(LO)
  (measured <= 7e-10: the PD term only sees the RK4 truncation of r_G against its exact plan);
- touch-down 0.2 m/s faster downwards, or a trunk 10 % heavier: tracked v_G(LO) within 3 % of
  the target in each component (measured <= 1.7 %), while open loop loses more than 10 % of v_y
  (measured 14-23 %).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import flexspine
from flexspine.paper import table5
from flexspine.paper.rigid import rigid_flight
from flexspine.paper.spine import flexible_start, spine_motion

CASES = table5()


@pytest.fixture(scope="module")
def rigid_plans():
    return [flexspine.plan_takeoff_for_case(c) for c in CASES]


def _rel(run, plan):
    return run.v_G_liftoff / plan.target - 1.0


@pytest.mark.parametrize("k", range(4))
def test_tracking_equals_open_loop_on_the_plans_own_robot(rigid_plans, k):
    plans = [rigid_plans[k], flexspine.plan_takeoff_for_case(CASES[k], math.radians(-35))]
    for plan in plans:
        ol = flexspine.open_loop_takeoff(plan, flight=False)
        tk = flexspine.track_takeoff(plan, flight=False)
        assert np.max(np.abs(tk.v_G_liftoff - ol.v_G_liftoff)) < 1e-9 * np.linalg.norm(plan.target)
        assert np.max(np.abs(tk.q - ol.q)) < 1e-8
        assert tk.diagnostics.tracking_error < 1e-9


@pytest.mark.parametrize("k", range(4))
def test_faster_touchdown_is_corrected(rigid_plans, k):
    plan = rigid_plans[k]
    qd0 = plan.qd0.copy()
    qd0[1] -= 0.2
    ol = flexspine.open_loop_takeoff(plan, qd0=qd0, flight=False)
    tk = flexspine.track_takeoff(plan, qd0=qd0, flight=False)
    assert np.all(np.abs(_rel(tk, plan)) < 0.03)
    assert _rel(ol, plan)[1] < -0.10


@pytest.mark.parametrize("k", range(4))
def test_heavier_trunk_is_corrected(rigid_plans, k):
    plan = rigid_plans[k]
    heavy = plan.robot.replace(m_bB=1.1 * plan.robot.m_bB, m_bF=1.1 * plan.robot.m_bF)
    ol = flexspine.open_loop_takeoff(plan, robot=heavy, flight=False)
    tk = flexspine.track_takeoff(plan, robot=heavy, flight=False)
    assert np.all(np.abs(_rel(tk, plan)) < 0.03)
    assert _rel(ol, plan)[1] < -0.10


def test_flight_and_liftoff_lock(rigid_plans):
    plan = rigid_plans[1]
    run = flexspine.track_takeoff(plan)
    lo = run.liftoff
    assert run.touchdown_toe in ("FL", "FR", "BL", "BR") and run.touchdown_time > plan.duration
    assert lo.energy_loss >= 0.0
    # the lock keeps the momenta: v_G and L_G before and after
    p_before = plan.robot.momentum(lo.q, lo.qd_before)
    p_after = plan.robot.momentum(lo.q, lo.qd)
    assert np.allclose(p_before, p_after, atol=1e-9)
    # the locked flight is ballistic: G falls with g, the robot turns at L_G / I_G
    fl = run.flight
    G = plan.robot.com(fl.q)
    tau = fl.t - fl.t[0]
    assert np.allclose(G[:, 1], lo.r_G[1] + lo.v_G[1] * tau - 0.5 * plan.robot.g * tau**2, atol=1e-8)
    assert np.allclose(fl.q[:, 2], lo.q[2] + lo.omega * tau, atol=1e-8)


def test_same_leg_torques_directions(rigid_plans):
    """docs/model.md 8: the rigid trunk's consistent feed-forward on a flexed trunk (eq. 22) gains
    lift-off v_y and loses v_x; the passive spring of eq. 21 is far too soft to follow eq. 22."""
    robot = flexspine.Robot.bqr3()
    for case, plan in zip(CASES, rigid_plans):
        rf = rigid_flight(case, robot)
        for deg in (-15.0, -55.0):
            start = flexible_start(rf, math.radians(deg), robot=robot)
            motion = spine_motion(case, math.radians(deg), robot=robot)
            world = robot.replace(k_s=motion.k_s)
            pres = flexspine.open_loop_takeoff(plan, robot=world, q0=start.q, qd0=start.qd, spine=motion, flight=False)
            gain = _rel(pres, plan) - _rel(flexspine.open_loop_takeoff(plan, flight=False), plan)
            assert gain[1] > 0.01 and gain[0] < 0.0
        passive = flexspine.open_loop_takeoff(plan, robot=world, q0=start.q, qd0=start.qd, spine="passive",
                                              flight=False)
        lo, hi = passive.diagnostics.spine_range
        assert lo < 1.5 * math.radians(-55.0) or hi > 1.5 * math.radians(55.0)


def test_bad_arguments(rigid_plans):
    plan = rigid_plans[0]
    with pytest.raises(ValueError, match="plan must be a TakeoffPlan"):
        flexspine.track_takeoff("plan")
    with pytest.raises(ValueError, match="robot must be a flexspine.Robot"):
        flexspine.track_takeoff(plan, robot=3)
    with pytest.raises(ValueError, match="gains natural frequency"):
        flexspine.track_takeoff(plan, gains=(-25.0, 1.0))
    with pytest.raises(ValueError, match="gains damping ratio"):
        flexspine.track_takeoff(plan, gains=(25.0, float("nan")))
    with pytest.raises(ValueError, match="gains must be"):
        flexspine.track_takeoff(plan, gains=25.0)
    with pytest.raises(ValueError, match="spine must be one of"):
        flexspine.track_takeoff(plan, spine="floppy")
    with pytest.raises(ValueError, match="dt"):
        flexspine.track_takeoff(plan, dt=0.1)
    with pytest.raises(ValueError, match="dt"):
        flexspine.track_takeoff(plan, dt=float("nan"))
    bad = plan.qd0.copy()
    bad[0] = np.inf
    with pytest.raises(ValueError, match="qd0 must be finite"):
        flexspine.open_loop_takeoff(plan, qd0=bad)
    with pytest.raises(ValueError, match=r"q0 must have shape \(12,\)"):
        flexspine.track_takeoff(plan, q0=np.zeros(3))


# ----------------------------------------------------------------------------- the pitch loop
# Measured (docs/consistent-takeoff.md, "The pitch loop"): over the 16 consistent plans and both
# perturbations the attitude at the real touch-down is within 7.5e-6 deg of theta_la and v_G(LO)
# within 1.1e-6 relative of the target; without the loop 3-22 deg off. Tested to 0.01 deg and 1e-4.
def _perturbed(plan, which):
    if which == "faster":
        qd0 = plan.qd0.copy()
        qd0[1] -= 0.2
        return {"qd0": qd0}
    return {"robot": plan.robot.replace(m_bB=1.1 * plan.robot.m_bB, m_bF=1.1 * plan.robot.m_bF)}


@pytest.mark.parametrize("k", range(4))
@pytest.mark.parametrize("which", ["faster", "heavier"])
def test_pitch_loop_lands_at_the_target_attitude(rigid_plans, k, which):
    plan = rigid_plans[k]
    kw = _perturbed(plan, which)
    free = flexspine.track_takeoff(plan, **kw)
    run = flexspine.track_takeoff(plan, pitch=True, **kw)
    assert run.feasible, run.infeasible_reason
    assert run.touchdown_toe is not None
    assert abs(math.degrees(run.diagnostics.theta_TD - plan.theta_la)) < 0.01
    assert np.all(np.abs(_rel(run, plan)) < 1e-4)
    # the CoM loop alone lands 0.8-11 deg off (at the real touch-down, not the eq.-9 time)
    assert abs(math.degrees(free.diagnostics.theta_TD - plan.theta_la)) > 0.5
    # the ground does not pull more than under the CoM loop alone
    assert run.diagnostics.max_pull <= free.diagnostics.max_pull + 1e-6 * np.max(plan.force[:, 1])


def test_pitch_loop_on_a_flexed_trunk():
    case = CASES[1]
    rigid = flexspine.plan_takeoff_for_case(case)
    plan = flexspine.plan_takeoff_for_case(case, math.radians(-15), toe_start=rigid.c,
                                           toe_slope=rigid.diagnostics.theta_slope)
    for which in ("faster", "heavier"):
        run = flexspine.track_takeoff(plan, pitch=True, **_perturbed(plan, which))
        assert abs(math.degrees(run.diagnostics.theta_TD - plan.theta_la)) < 0.01
        assert np.all(np.abs(_rel(run, plan)) < 1e-4)


def test_pitch_loop_identifies_the_world(rigid_plans):
    """The controller's six scales (masses, inertias of rear trunk, front trunk, legs) from the
    measured CoM, the toes' impulse and the angular-momentum balance."""
    plan = rigid_plans[2]
    run = flexspine.track_takeoff(plan, pitch=True, **_perturbed(plan, "heavier"))
    scales = run.pitch_loop.mass_scales
    assert np.allclose(scales[0], 1.0)                       # nothing measured at touch-down
    assert np.allclose(scales[-1], [1.1, 1.1, 1.0, 1.0, 1.0, 1.0], atol=1e-4)
    own = flexspine.track_takeoff(plan, pitch=True)
    assert np.allclose(own.pitch_loop.mass_scales, 1.0, atol=1e-5)
    # its last prediction is what the world did
    assert abs(run.pitch_loop.predicted[-1, 2] - run.diagnostics.theta_TD) < 1e-6
    assert run.pitch_loop.coefficients.shape == (8, 3) and run.pitch_loop.times[0] == 0.0


def test_pitch_modes_vanish_at_touchdown_and_liftoff(rigid_plans):
    from flexspine.takeoff.track import _pitch_modes, _sine_integrals

    for plan in rigid_plans:
        modes = _pitch_modes(plan)
        w, T = plan.planned.omega, plan.duration
        n = np.arange(1, modes.shape[1] + 1)
        for j, mode in enumerate(modes):
            at_T = np.sum(mode * np.sin(n * w * T)[:, None], axis=0)
            assert np.all(np.abs(at_T) < 1e-9 * np.max(np.abs(mode)))
            one, _ = _sine_integrals(w, mode, T)
            expected = np.array([1.0, 0.0]) if j == 0 else np.array([0.0, 1.0]) if j == 1 else np.zeros(2)
            assert np.allclose(one, expected, atol=1e-12)       # unit impulse, or none for the turn


def test_touchdown_attitude_matches_the_simulated_flight(rigid_plans):
    from flexspine.takeoff.liftoff import simulate_flight
    from flexspine.takeoff.pose import chord_angle

    for plan in rigid_plans:
        th, tau, toe = flexspine.takeoff.track.touchdown_attitude(plan.robot, plan.liftoff)
        fl = simulate_flight(plan.robot, plan.liftoff, dt=plan.dt)
        assert fl.event == "touchdown"
        assert abs(tau - (fl.t[-1] - fl.t[0])) < 1e-9
        assert abs(th - float(chord_angle(plan.robot, fl.q[-1]))) < 1e-9
        assert ("FL", "FR", "BL", "BR")[toe] == fl.event_toe


def test_pitch_loop_bad_arguments(rigid_plans):
    plan = rigid_plans[0]
    with pytest.raises(ValueError, match="pitch must be True or False"):
        flexspine.track_takeoff(plan, pitch="yes")
    for bad in (0, 65, 2.5, True):
        with pytest.raises(ValueError, match="pitch_updates"):
            flexspine.track_takeoff(plan, pitch=True, pitch_updates=bad)
