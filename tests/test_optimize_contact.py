"""Every optimum re-simulated on the real contact (docs/optimize.md, "Re-simulation on the real contact").

The optima are found on held toes and pinned touch-downs. The real-contact model they are run on
again is the project's other ground, not written for the optimiser: unilateral Coulomb toes of
``limits.mu`` (the core's friction run and frictional plastic impact, docs/contact.md). Where the
pinned rows keep every friction demand inside mu the Coulomb toes stick throughout and the two
models give the same motion (checked to 1e-9, far inside the 1e-3 the result asks); with mu
lowered below the optimum's demand the toes slide and the check says so.

Both problems start at their own optimum so that IPOPT needs a few iterations: the stride is the
two-variable problem of tests/test_optimize_stride.py (I_Bx and the back swing time at 3.5 m/s,
its optimum reached from ``find_periodic_stride(Robot.bqr3(), 3.5, spine="rigid")``), the
take-off the rigid one of tests/test_optimize.py (Table 5 case 1's touch-down, its optimum from
the default start). The optima's values are not asserted: each is recomputed here.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import flexspine
from flexspine.optimize.result import KKT_TOLERANCE, RESIMULATION_TOLERANCE, VIOLATION_TOLERANCE, real_contact_reason
from flexspine.optimize.stride import StrideOrbit, optimize_stride, stride_on_real_contact
from flexspine.optimize.takeoff import optimize_takeoff
from flexspine.stride.state import SectionState, StrideParams

pytest.importorskip("casadi")

ROBOT = flexspine.Robot.bqr3()
TWO = ("back_impulse_x", "back_swing_time")
#: The two-variable stride optimum at 3.5 m/s (the warm start; IPOPT re-solves it).
STRIDE_STATE = [0.13656311326990034, 0.0, 4.369919350200104, 1.9900419648972256, -0.9015871931860209,
                -1.2289488555325165, 3.4592662993717203, 0.0, 1.197918470118816, 6.744985662601981,
                -2.6069864618518452, -10.564297756544622]
STRIDE_PARAMS = [0.09268601093226725, 8.675001123172608, 79.55381636421758, 0.10658141103414794,
                 -7.9121173474336155, 79.23373133356463, 5.0, 4.385460700564397, 1.1963472418735162,
                 -0.8750445658013667, -1.2289488555325165, 0.18432274201041932, 0.26306454885321784,
                 0.8822212431145747, 0.899048902404724]
STRIDE_OPTIONS = {"dt": 0.0005, "force_shape": "proportional", "swing": "retract", "retraction": 1.0,
                  "half_wave": True, "lift": 1.0, "spine": "rigid"}
#: The rigid take-off optimum (v_x, v_y, T, beta, c) from Table 5 case 1's touch-down (the start).
TAKEOFF_X = [2.758394182277632, 1.548486165511111, 0.20928800049157498, 0.1500000000482791, 0.24160238919963228]


# ----------------------------------------------------------------------------- the verdict
def test_real_contact_reason_is_a_disagreement_only_inside_the_pinned_rows():
    assert real_contact_reason(inside=True, event="", error=1e-12, residual=1e-12, residual_tolerance=1e-6) == ""
    slide = real_contact_reason(inside=True, event="slide BL, BR: ...", error=0.0)
    assert slide.startswith("real contact (mu inside the pinned rows): slide BL, BR")
    assert "differs" in real_contact_reason(inside=True, event="", error=2.0 * RESIMULATION_TOLERANCE)
    assert "differs" in real_contact_reason(inside=True, event="", error=math.inf)
    assert "differs" in real_contact_reason(inside=True, event="", error=math.nan)
    assert "not periodic" in real_contact_reason(inside=True, event="", error=0.0, residual=1e-5,
                                                 residual_tolerance=1e-6)
    # outside mu the pinned model's own rows or flags mark the optimum: the event is reported only
    for event, error in (("slide BL: ...", 0.3), ("", math.inf), ("lift-off: ...", 0.0)):
        assert real_contact_reason(inside=False, event=event, error=error, residual=1.0, residual_tolerance=1e-6) == ""


# ----------------------------------------------------------------------------- the stride
@pytest.fixture(scope="module")
def stride_optimum():
    orbit = StrideOrbit(SectionState.from_vector(STRIDE_STATE), StrideParams.from_vector(STRIDE_PARAMS),
                        dict(STRIDE_OPTIONS), 0.4328697389111581)
    fixed = tuple(n for n in StrideParams.FIELDS if n not in TWO)
    return optimize_stride(ROBOT, 3.5, orbit=orbit, fixed=fixed, starts=1, max_iter=60)


def test_stride_optimum_runs_unchanged_on_coulomb_toes(stride_optimum):
    """Inside mu (stances 0.11 / 0.10, touch-downs 0.68 / 0.39 against 0.8) the friction stride from
    the optimum's section state is the pinned one: every stance toe sticks, no touch-down slides, the
    cost of transport and the section state agree to 1e-9."""
    res = stride_optimum
    assert res.converged and res.kkt_residual <= KKT_TOLERANCE and res.constraint_violation <= VIOLATION_TOLERANCE
    real = res.detail["real_contact"]
    assert real["inside"] and real["demand"] < ROBOT.limits.mu and real["mu"] == ROBOT.limits.mu
    assert res.contact_event == "" and real["reason"] == ""
    rec = real["record"]
    assert rec.contact == "friction"
    assert all(st.stuck for st in rec.stances) and not any(im.slid for im in rec.impacts)
    assert res.contact_error <= 1e-9 and res.contact_residual <= 1e-9
    assert math.isclose(res.contact_value, float(rec.energy.cost_of_transport), rel_tol=0.0, abs_tol=0.0)
    assert res.ok and res.feasible, res.infeasible_reason
    text = repr(res)
    assert "contact_error=" in text and "contact_event=''" in text


def test_stride_with_mu_below_its_demand_slides(stride_optimum):
    """mu lowered after the solve below the front touch-down's pinned ratio: the front toes slide
    through the frictional impact; below the back stance's demand the back stance slides. The pinned
    rows are outside that mu, so it is an event, not a disagreement; a record whose rows claim to be
    inside makes it the reason."""
    res = stride_optimum
    problem = res.detail["problem"]
    x = np.array([res.variables[n] for n in problem.names])
    z = problem.orbit_at(x)
    rec = res.detail["record"]
    front = next(im for im in rec.impacts if im.pair == "front")
    back = next(st for st in rec.stances if st.pair == "back")
    for mu in (0.95 * front.friction_ratio, 0.9 * back.friction.mu):
        real = stride_on_real_contact(problem, x, z, rec, mu=mu)
        assert real["event"].startswith("slide"), real["event"]
        assert not real["inside"] and real["reason"] == ""
        assert math.isnan(real["value"]) and real["error"] == math.inf
    # the same slide against a record whose rows say inside mu: the two models disagree
    calm = dataclasses.replace(rec, impacts=tuple(dataclasses.replace(im, friction_ratio=0.0) for im in rec.impacts))
    real = stride_on_real_contact(problem, x, z, calm, mu=0.95 * front.friction_ratio)
    assert real["inside"] and real["reason"].startswith("real contact (mu inside the pinned rows): slide")
    with pytest.raises(ValueError, match="mu must be a positive finite"):
        stride_on_real_contact(problem, x, z, rec, mu=-0.1)


# ----------------------------------------------------------------------------- the take-off
@pytest.fixture(scope="module")
def takeoff_optimum():
    from flexspine.paper import rigid_flight, table5
    from flexspine.paper.spine import flexible_start

    touchdown = flexible_start(rigid_flight(table5()[0], ROBOT), None, robot=ROBOT)
    return optimize_takeoff(ROBOT, touchdown, design="rigid", starts=1, start=TAKEOFF_X, max_iter=300)


def test_takeoff_optimum_runs_unchanged_on_coulomb_toes(takeoff_optimum):
    """The tracker on the back toes' Coulomb contact of mu = 0.8 (the plan asks 0.067): both toes
    stick from touch-down to T_TO and the flight distance is the held tracker's to 1e-9 (its own
    re-simulation of the plan's value: 1.3e-8)."""
    res = takeoff_optimum
    assert res.converged and res.ok, res.infeasible_reason
    d = res.detail
    assert d["contact_inside"] and d["plan"].diagnostics.mu_needed < ROBOT.limits.mu
    assert res.contact_event == ""
    modes = np.asarray(d["contact_run"].takeoff_trajectory.mode_codes)
    assert np.all(modes[:, 2:4] == 1)                               # BL, BR stick throughout
    assert d["contact_run"].feasible
    # against the reported (planned) value the tracker's own re-simulation error (1.3e-8) remains
    assert res.contact_error <= res.resimulation_error + 1e-9 and res.contact_error <= 1e-6
    assert abs(res.contact_value - res.resimulated) <= 1e-9 * abs(res.resimulated)
    assert math.isnan(res.contact_residual)
    assert len(repr(res)) < 1200


def test_takeoff_with_mu_below_its_demand_slides(takeoff_optimum):
    res = takeoff_optimum
    problem = res.detail["problem"]
    x = np.array([res.variables[n] for n in problem.names])
    need = res.detail["plan"].diagnostics.mu_needed
    again = problem.resimulate(x, mu=0.9 * need)
    assert again["contact_event"].startswith("slide BL, BR"), again["contact_event"]
    assert not again["contact_inside"]
    assert not again["contact_run"].feasible
    error = abs(again["contact_value"] - res.value) / abs(res.value)
    assert error > RESIMULATION_TOLERANCE                           # a sliding take-off flies another distance
    assert real_contact_reason(inside=again["contact_inside"], event=again["contact_event"], error=error) == ""
    with pytest.raises(ValueError, match="mu must be a positive finite"):
        problem.resimulate(x, mu=math.inf)


def test_a_takeoff_whose_real_contact_disagrees_is_not_ok(monkeypatch):
    """The verdict's wiring in optimize_takeoff: the real contact run at a mu below the plan's demand
    while the rows are taken as inside mu makes the optimum infeasible with the slide as its reason."""
    from flexspine.optimize.takeoff import TakeoffProblem
    from flexspine.paper import rigid_flight, table5
    from flexspine.paper.spine import flexible_start

    original = TakeoffProblem.resimulate

    def disagreeing(self, x, mu=None):
        plan, _ = self.plan(x)
        again = original(self, x, mu=0.9 * plan.diagnostics.mu_needed)
        return {**again, "contact_inside": True}

    monkeypatch.setattr(TakeoffProblem, "resimulate", disagreeing)
    touchdown = flexible_start(rigid_flight(table5()[0], ROBOT), None, robot=ROBOT)
    res = optimize_takeoff(ROBOT, touchdown, design="rigid", starts=1, start=TAKEOFF_X, max_iter=300)
    assert res.converged and res.resimulation_error <= RESIMULATION_TOLERANCE
    assert res.contact_event.startswith("slide BL, BR") and res.contact_error > RESIMULATION_TOLERANCE
    assert not res.feasible and not res.ok
    assert res.infeasible_reason.startswith("real contact (mu inside the pinned rows): slide BL, BR")


def test_actuated_spine_at_rest_on_coulomb_toes_is_the_rigid_trunks():
    """The actuated stride whose law holds the spine at rest is the rigid trunk's stride: on Coulomb
    toes too (the objective to 1e-12), and its residual holds the law's period row T - T_law."""
    from flexspine.optimize.stride import StrideProblem, _first_orbit

    orbit = StrideOrbit(SectionState.from_vector(STRIDE_STATE), StrideParams.from_vector(STRIDE_PARAMS),
                        dict(STRIDE_OPTIONS), 0.4328697389111581)
    fixed = tuple(n for n in StrideParams.FIELDS if n not in TWO)
    found = {}
    for design in ("rigid", "actuated"):
        problem = StrideProblem(ROBOT, 3.5, orbit, design=design, fixed=fixed)
        _first_orbit(problem, ROBOT, 3.5, orbit)
        z = problem.orbit_at(problem.x0)
        found[design] = stride_on_real_contact(problem, problem.x0, z, problem.record(problem.x0, z, book=True))
    real, rigid = found["actuated"], found["rigid"]
    assert real["event"] == "" and real["inside"] and real["reason"] == ""
    assert abs(real["value"] - rigid["value"]) <= 1e-12 * rigid["value"]
    assert real["residual"] <= 1e-9 and real["error"] <= 1e-12
    assert real["record"].contact == "friction"
