"""flexspine.optimize.stride for the passive spine: where its stiffness starts, and small optima
(docs/optimize-passive.md).

Checked against things the optimiser does not compute itself: the stiffness read off a periodic
orbit against eq. 21's value the orbit was solved with (``flexspine.stride.family.k_s_law``), the
first orbit of the NLP against the orbit solver's own periodic orbit, and the small optimum's
targets (KKT residual, violation, the half-step re-simulation) as ``solve_nlp`` and the stride map
compute them.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import flexspine
from flexspine.optimize.result import KKT_TOLERANCE, VIOLATION_TOLERANCE
from flexspine.optimize.stride import (LOG10_K_S_START, StrideOrbit, StrideProblem, _first_orbit,
                                       _orbit_stiffness, optimize_stride)
from flexspine.optimize.takeoff import K_S_BOUNDS
from flexspine.stride.family import k_s_law
from flexspine.stride.periodic import find_periodic_stride
from flexspine.stride.state import SectionState, StrideParams
from flexspine.studies.stride_section import PASSIVE_STARTS

pytest.importorskip("casadi")

ROBOT = flexspine.Robot.bqr3()
#: Eq. 21's stiffness at 2.5 m/s (about 131.4 N m/rad on BQR3).
K_LAW = k_s_law(ROBOT, 2.5)


@pytest.fixture(scope="module")
def bound():
    """The passive bound at eq. 21's k_s, 2.5 m/s, from the section's stored start on the map
    without the motor-aware swing (which the stride's exact Jacobian does not take)."""
    z, p, _ = PASSIVE_STARTS[2.5]
    return find_periodic_stride(ROBOT.replace(k_s=K_LAW), 2.5, spine="passive", n_returns=1, lift=0.5,
                                guess=(SectionState.from_vector(z), StrideParams.from_vector(p)))


def test_a_passive_orbit_gives_its_own_stiffness(bound):
    assert bound.spine == "passive" and abs(bound.state.phi_S) > 0.1
    assert _orbit_stiffness(bound) == pytest.approx(K_LAW, rel=1e-9)
    carried = StrideOrbit(bound.state, bound.params, {"lift": 0.5}, bound.stride_time, k_s=250.0)
    assert _orbit_stiffness(carried) == 250.0
    assert _orbit_stiffness(StrideOrbit(bound.state, bound.params, {}, bound.stride_time)) is None
    assert _orbit_stiffness(StrideOrbit(bound.state, bound.params, {}, bound.stride_time, k_s=-1.0)) is None
    assert _orbit_stiffness((bound.state, bound.params)) is None


def test_a_free_stiffness_starts_at_the_warm_starts_own(bound):
    """With log10 k_s free, the NLP starts on the warm start's own orbit: the first orbit solve is
    the orbit solver's periodic orbit (no continuation in k_s from 1e4 N m/rad)."""
    problem = StrideProblem(ROBOT, 2.5, bound, design="passive")
    assert problem.names[-1] == "log10_k_s"
    assert problem.x0[-1] == pytest.approx(math.log10(K_LAW), abs=1e-12)
    _first_orbit(problem, ROBOT, 2.5, bound)
    full = bound.state.to_vector()
    z = np.array([full[SectionState.FIELDS.index(n)] for n in problem.z_names])
    assert np.max(np.abs(problem.z_start - z)) < 1e-7
    _, g = problem.evaluate(problem.x0)
    assert abs(g[problem.row_names.index("average_speed")]) < 1e-7
    stiff = StrideOrbit(bound.state, bound.params, {"lift": 0.5}, bound.stride_time, k_s=1e6)
    assert StrideProblem(ROBOT, 2.5, stiff, design="passive").x0[-1] == math.log10(K_S_BOUNDS[1])
    rigid = StrideProblem(ROBOT, 2.5, (bound.state, bound.params), design="passive", map_options={"lift": 0.5})
    assert rigid.x0[-1] == LOG10_K_S_START


def _front_knees_faster(factor: float):
    """BQR3's limits with the front knees' no-load speed times ``factor`` (the bound above drives
    them at 1.41 times theirs in flight B: a start outside the limits that two free parameters of
    the back leg cannot mend)."""
    lim = ROBOT.limits
    assert lim is not None
    for joint in ("a_kFL", "a_kFR"):
        motor = lim[joint].motor
        assert motor is not None
        lim = lim.replace_joint(joint, motor=dataclasses.replace(motor, no_load_speed=motor.no_load_speed * factor))
    return lim


def test_small_passive_optimum_at_eq21_meets_the_targets(bound):
    """Eq. 21's k_s at 2.5 m/s, the back impulse (the speed) and the back swing time free, the front
    knees' no-load speed 1.5 times BQR3's: IPOPT's optimum meets the KKT and violation targets,
    keeps the speed, re-simulates at half the step to 1e-3, is inside every (relaxed) limit and
    costs less than the bound it starts from."""
    fixed = tuple(n for n in StrideParams.FIELDS if n not in ("back_impulse_x", "back_swing_time"))
    res = optimize_stride(ROBOT, 2.5, design="passive", k_s=K_LAW, orbit=bound, limits=_front_knees_faster(1.5),
                          fixed=fixed, starts=1, max_iter=60)
    assert res.converged and res.kkt_residual <= KKT_TOLERANCE and res.constraint_violation <= VIOLATION_TOLERANCE
    assert res.ok and res.feasible and res.resimulation_error <= 1e-3
    assert res.detail["k_s"] == pytest.approx(K_LAW, rel=1e-12)
    rec = res.detail["record"]
    assert abs(rec.average_speed - 2.5) < 1e-7
    assert res.value < bound.record.energy.cost_of_transport
    assert res.detail["optimum_orbit"].k_s == pytest.approx(K_LAW, rel=1e-12)
