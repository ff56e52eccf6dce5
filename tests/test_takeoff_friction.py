"""The take-off's open loop and tracker with the back toes in unilateral Coulomb contact
(flexspine.takeoff.track ``contact=``; docs/contact.md, "Friction in the take-off").

Checked against what the take-off code does not compute itself: the core's bilateral
integrator with held toes (the same torque table, the same toe-force law), the plan's
analytic ground force (where its ratio reaches mu, the instant the toes must start to
slide) and the toes' positions (how far they slid). Tolerances and measured values:

- mu = 1e3, open loop: the bilateral run of the same torque table to 1e-9 (measured
  <= 9e-15 in q, 1e-12 N m in the spine torque); against the per-stage replay (the plan's
  exact open loop) v_G(LO) within 1e-3 of |v_G,plan| (the table's O(dt^2) interpolation,
  measured 3.6e-5 m/s case 2, 1.3e-4 m/s case 4);
- mu = 1e3, tracked: the bilateral tracker to 1e-9 (measured <= 2.4e-14 in q);
- mu = 0.9 x the plan's high-force ratio: the toes slide, the run is infeasible with
  reason "slide"; open loop the slide starts where the plan's ratio reaches mu (to 0.01 dt,
  measured 0.004 dt at the plan's dt = 5e-4 s).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import flexspine
from flexspine import FrictionContact
from flexspine.feasibility import SLIDE_TOL, check_feasibility, slide_reason
from flexspine.ground import InfeasibleRunError
from flexspine.paper import table5
from flexspine.takeoff.track import _world

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
import friction_takeoff as ft  # noqa: E402  (examples/friction_takeoff.py: the plan's ratio crossing)

BACK = ("BL", "BR")


@pytest.fixture(scope="module")
def plans():
    return {k: flexspine.plan_takeoff_for_case(table5()[k - 1]) for k in (2, 4)}


def _bilateral_table_run(plan):
    world, q, qd, rows = _world(plan, None, None, None, "prescribed")
    return world.simulate(q, qd, t_end=float(plan.duration), dt=plan.dt, constraints=rows, torques=(plan.t, plan.u_ff))


def _first_change(tr):
    """Index of the first recorded state of a mode change after the start (len if none)."""
    if len(tr.contact_events) < 2:
        return len(tr)
    return int(np.searchsorted(tr.t, tr.contact_events[1].t))


@pytest.mark.parametrize("case", [2, 4])
def test_large_mu_open_loop_is_the_bilateral_run(plans, case):
    plan = plans[case]
    run = flexspine.open_loop_takeoff(plan, contact=FrictionContact(BACK, 1e3))
    bil = _bilateral_table_run(plan)
    tr = run.takeoff_trajectory
    assert run.feasible, run.infeasible_reason
    assert run.contact == FrictionContact(BACK, 1e3) and len(run.constraints) == 5
    assert tr.contact_events[0].after == ("free", "free", "stick", "stick")
    n = _first_change(tr)
    assert n >= len(bil) - 2                                    # the toes stick until lift-off
    np.testing.assert_array_equal(tr.t[:n], bil.t[:n])
    assert np.max(np.abs(run.q[:n] - bil.q[:n])) < 1e-9         # measured <= 9e-15
    scale = np.max(np.abs(bil.toe_forces))
    assert np.max(np.abs(run.toe_forces[:n] - bil.toe_forces[:n])) < 1e-9 * scale
    assert np.max(np.abs(run.spine_torque[:n] - bil.multipliers[:n, 8])) < 1e-9 * scale
    # against the plan's exact open loop (per-stage torques): the table's interpolation
    exact = flexspine.open_loop_takeoff(plan, flight=False)
    assert np.max(np.abs(run.v_G_liftoff - exact.v_G_liftoff)) < 1e-3 * np.linalg.norm(plan.target)
    assert run.flight_end == "touchdown" and run.touchdown_toe is not None


def test_a_slip_that_moves_nothing_is_not_a_slide(plans):
    """Case 4 at mu = 1e3: as lambda_n vanishes at T_TO the toes slip for ~70 ns and lift off,
    travelling ~3e-16 m: below SLIDE_TOL, so no slide."""
    plan = plans[4]
    run = flexspine.open_loop_takeoff(plan, contact=FrictionContact(BACK, 1e3), flight=False)
    tr = run.takeoff_trajectory
    assert tr.slipped and tr.first_event("slip").t > float(plan.duration) - 1e-6
    assert np.max(tr.slip_distance(plan.robot)) < SLIDE_TOL
    assert run.feasible and slide_reason(plan.robot, tr) == ""
    assert not check_feasibility(plan.robot, tr).of_kind("slide")


@pytest.mark.parametrize("case", [2, 4])
def test_large_mu_tracker_is_the_bilateral_tracker(plans, case):
    plan = plans[case]
    run = flexspine.track_takeoff(plan, contact=FrictionContact(BACK, 1e3))
    ref = flexspine.track_takeoff(plan)
    n = _first_change(run.takeoff_trajectory)
    assert n >= len(ref.t) - 2 and run.feasible
    assert np.max(np.abs(run.q[:n] - ref.q[:n])) < 1e-9           # measured <= 2.4e-14
    assert np.max(np.abs(run.v_G_liftoff - ref.v_G_liftoff)) < 1e-9
    assert abs(run.touchdown_time - ref.touchdown_time) < 1e-9


@pytest.mark.parametrize("mode", ["open_loop", "tracked"])
def test_below_the_plans_ratio_the_toes_slide_and_the_run_is_infeasible(plans, mode):
    plan = plans[2]
    mu = 0.9 * plan.diagnostics.mu_high_force
    go = flexspine.open_loop_takeoff if mode == "open_loop" else flexspine.track_takeoff
    run = go(plan, contact=FrictionContact(BACK, mu))
    tr = run.takeoff_trajectory
    assert tr.slipped and not run.feasible
    assert run.infeasible_reason.startswith("slide BL, BR: Coulomb toe slips")
    with pytest.raises(InfeasibleRunError, match="slide"):
        run.require_feasible()
    # the time named is the first slipping state, the distance the toes' travel from the plan's toe point
    k = int(np.argmax(np.any(tr.mode_codes[:, 2:] >= 2, axis=1)))
    assert f"from t = {tr.t[k]:.4g} s" in run.infeasible_reason
    x = np.asarray(plan.robot.toe_positions(run.q), dtype=float)[:, 2:4, 0]
    travel = float(np.max(np.abs(x[tr.mode_codes[:, 2] > 0] - plan.c)))
    assert travel > 0.01 and f"slid {travel:.4g} m" in run.infeasible_reason
    if mode == "open_loop":
        # the run follows the plan until its analytic force ratio reaches mu (to the torque
        # table's interpolation at the plan's step: measured 1.8e-6 s = 0.004 dt at dt = 5e-4 s)
        cross = ft.plan_ratio_crossing({"plan": plan}, mu)
        assert abs(tr.first_event("slip").t - cross) < 0.01 * plan.dt
    # the limits check reads the slide too, per toe, with the same travel
    fz = check_feasibility(plan.robot, run)
    slides = fz.of_kind("slide")
    assert [v.where for v in slides] == ["BL", "BR"] and not fz.feasible
    assert abs(max(v.value for v in slides) - travel) < 1e-12
    assert slides[0].t_start == tr.t[k] and slides[0].duration > 0.0
    from flexspine.studies.verdicts import reason_names
    assert reason_names(run.infeasible_reason)[0] == "slide"


def test_bad_contact_is_refused(plans):
    plan = plans[2]
    with pytest.raises(ValueError, match="contact must be None or a flexspine.FrictionContact"):
        flexspine.open_loop_takeoff(plan, contact=("BL", "BR", 0.8))
    with pytest.raises(ValueError, match="on the back toes BL and BR"):
        flexspine.track_takeoff(plan, contact=FrictionContact(("BL",), 0.8))
    with pytest.raises(ValueError, match="on the back toes BL and BR"):
        flexspine.open_loop_takeoff(plan, contact=FrictionContact(("FL", "BL", "BR"), 0.8))
    with pytest.raises(ValueError, match="not available with pitch=True"):
        flexspine.track_takeoff(plan, contact=FrictionContact(BACK, 0.8), pitch=True)


def test_passive_spine_under_friction(plans):
    """No spine row: the contact run has the four front locks alone and no spine torque; with
    mu = 1e3 the passive tracker is the bilateral one."""
    plan = plans[2]
    run = flexspine.track_takeoff(plan, spine="passive", contact=FrictionContact(BACK, 1e3), flight=False)
    ref = flexspine.track_takeoff(plan, spine="passive", flight=False)
    assert len(run.constraints) == 4 and np.all(run.spine_torque == 0.0)
    assert run.takeoff_trajectory.multipliers.shape[1] == 4
    n = _first_change(run.takeoff_trajectory)
    assert n >= len(ref.t) - 2 and np.max(np.abs(run.q[:n] - ref.q[:n])) < 1e-9


def test_an_undecided_contact_raises(plans):
    """The rigid plan replayed with a passive spine collapses; the two back toes (one plane,
    identical legs) reach lambda_n = 0 together in mid-stance, where the rigid model does not
    decide which lets go: ContactError, never a guess."""
    with pytest.raises(flexspine.ContactError, match="ambiguous"):
        flexspine.open_loop_takeoff(plans[2], spine="passive", contact=FrictionContact(BACK, 1e3), flight=False)
