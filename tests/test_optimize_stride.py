"""flexspine.optimize.stride: the reduced-space stride NLP (docs/optimize.md, "The stride").

Checked against things the NLP does not compute itself: the rows against the stride record's
own samples and energy book, the implicit-function-theorem gradient against central
differences through full orbit solves, and a two-variable optimum against a brute-force scan
of the feasible curve around it.
"""

from __future__ import annotations

import math
from typing import Tuple

import numpy as np
import pytest

import flexspine
from flexspine.optimize.nlp import solve_nlp
from flexspine.optimize.result import KKT_TOLERANCE, VIOLATION_TOLERANCE
from flexspine.optimize.stride import (DENSE_PER_STEP, ORBIT_TOL, SPINE_LAW_FIELDS, STRIDE_OBJECTIVES, StrideProblem,
                                       _trapezoid_weights, dense_resampling, ks_aggregate, optimize_stride, positive_ramp,
                                       spine_law)
from flexspine.stride.periodic import design_guess
from flexspine.stride.state import StrideParams

pytest.importorskip("casadi")

ROBOT = flexspine.Robot.bqr3()
#: Two free parameters: the back stance's horizontal impulse (it sets the speed) and the back
#: legs' swing time (the cost of transport varies along the speed row's curve; no limit binds).
TWO = ("back_impulse_x", "back_swing_time")


@pytest.fixture(scope="module")
def orbit(bqr3_orbit_3_5):
    return bqr3_orbit_3_5          # find_periodic_stride(ROBOT, 3.5, spine="rigid"), solved once (conftest.py)


def _problem(orbit, free, **kw):
    fixed = tuple(n for n in StrideParams.FIELDS if n not in free)
    return StrideProblem(ROBOT, 3.5, orbit, fixed=fixed, **kw)


# ----------------------------------------------------------------------------- smooth pieces
def test_ks_aggregate_bounds_the_sampled_maximum_and_is_continuous():
    t = np.linspace(0.0, 0.2, 401)
    g = np.sin(40.0 * t) - 0.3
    w = _trapezoid_weights(t)
    agg = ks_aggregate(g[:, None], w, 200.0, t[1] - t[0])
    assert g.max() <= agg <= g.max() + math.log(len(t)) / 200.0
    # a sample born at a run's end (zero weight, the end's value) leaves the aggregate unchanged
    t2 = np.append(t, t[-1])
    g2 = np.append(g, g[-1])
    assert ks_aggregate(g2[:, None], _trapezoid_weights(t2), 200.0, t[1] - t[0]) == pytest.approx(agg, abs=1e-14)


def test_dense_resampling_reproduces_cubics_per_run_and_weights_a_vanishing_step_zero():
    # two runs joined at a repeated time (0.3), uneven steps, a last step of 1e-9 s
    t = np.array([0.0, 0.1, 0.2, 0.3, 0.3, 0.35, 0.45, 0.5, 0.5 + 1e-9])
    y = np.where(np.arange(t.size) < 4, t ** 3 - t, 2.0 * t ** 2)    # another cubic on the second run
    times, nodes, coef = dense_resampling(t, 5)
    vals = np.sum(coef * y[nodes], axis=1)
    first = np.arange(times.size) < 16                               # 3 steps x 5 points + the run's end
    assert times.size == 16 + 4 * 5 + 1 and np.count_nonzero(np.diff(times) == 0.0) == 1
    assert np.allclose(vals[first], times[first] ** 3 - times[first], atol=1e-14)
    assert np.allclose(vals[~first], 2.0 * times[~first] ** 2, atol=1e-12)
    w = _trapezoid_weights(times)
    assert float(np.sum(w)) == pytest.approx(0.5 + 1e-9, abs=1e-15)
    assert float(np.max(w[-5:])) <= 1.01e-9 / 5                       # the vanishing step's points
    one = dense_resampling(t, 1)                                      # one point per step: the samples
    assert np.array_equal(one[0], t) and np.allclose(np.sum(one[2] * y[one[1]], axis=1), y, atol=1e-15)


def test_positive_ramp_is_c1_and_exact_outside_its_width():
    p = np.linspace(-2.0, 3.0, 50001)
    r = positive_ramp(p, 1.0)
    assert np.array_equal(r[p <= 0.0], np.zeros(int(np.sum(p <= 0.0))))
    assert np.array_equal(r[p >= 1.0], p[p >= 1.0])
    slope = np.diff(r) / np.diff(p)
    assert float(np.max(np.abs(np.diff(slope)))) < 1e-3         # no jump in the slope
    assert slope.min() >= -1e-12


# ----------------------------------------------------------------------------- the rows
def test_rows_at_the_orbit_are_the_records_quantities(orbit):
    problem = StrideProblem(ROBOT, 3.5, orbit)
    assert "frequency" not in problem.names and len(problem.names) == 12
    f, g = problem.evaluate(problem.x0)
    z = problem.orbit_at(problem.x0)
    resid, rec, _ = problem.stride(problem.x0)
    assert float(np.max(np.abs(resid))) <= ORBIT_TOL
    names = problem.row_names
    assert len(names) == g.size == problem.bounds_of_g()[0].size
    assert g[names.index("average_speed")] == pytest.approx(rec.average_speed - 3.5, abs=1e-12)
    assert abs(g[names.index("average_speed")]) < 1e-8          # the warm start is the orbit at 3.5 m/s
    assert g[names.index("mu_back")] == pytest.approx(rec.stances[0].friction.mu)
    assert g[names.index("mu_touchdown_front")] == pytest.approx(rec.impacts[0].friction_ratio)
    assert g[names.index("mu_touchdown_back")] == pytest.approx(rec.impacts[1].friction_ratio)
    # the smoothed objective is the map's cost of transport to its quadrature (cubic against trapezoid)
    assert f == pytest.approx(rec.energy.cost_of_transport, rel=1e-4)
    # each motor's aggregate lies above the largest (|tau| - the envelope's bound) / tau_peak of its
    # samples (Motor.torque_limit), and at most log(n) / rho (and 0.02 for the speed ramps) above it
    # or above 0 (a voltage line reads a braking torque beyond the no-load speed as its margin:
    # small torques there crowd the line at 0)
    n = sum(len(ph.t) for ph in rec.phases)
    tau = np.vstack([ph.torques for ph in rec.phases])
    qd = np.vstack([ph.qd for ph in rec.phases])
    for k, a in enumerate(flexspine.stride.record.ACTUATORS[:8]):
        motor = ROBOT.limits[a].motor
        w = qd[:, 4 + k]
        sampled = float(np.max((np.abs(tau[:, k]) - motor.torque_limit(w, tau[:, k])) / motor.peak_torque))
        agg = g[names.index(f"motor_{a[:-1]}")]              # one row per leg pair (a_hFL, a_hFR: a_hF)
        assert sampled - 1e-12 <= agg <= max(sampled, 0.0) + math.log(n) / problem.rho + 0.02
        assert (sampled <= 0.0) == (rec.torque_usage[k] <= 1.0)
    assert np.allclose(z, problem.map_for().vector(orbit.state), atol=1e-9)


def test_pair_rows_are_each_legs_own_rows(orbit):
    """The map moves a pair's legs alike: the left and right legs' rows agree, and the pair's row
    (both legs' samples at half weight) is each of them."""
    pairs = StrideProblem(ROBOT, 3.5, orbit)
    legs = StrideProblem(ROBOT, 3.5, orbit, pair_rows=False)
    _, gp = pairs.evaluate(pairs.x0)
    _, gl = legs.evaluate(legs.x0)
    assert len(legs.row_names) == len(pairs.row_names) + 8
    for kind in ("motor", "range"):
        for joint in ("a_hF", "a_kF", "a_hB", "a_kB"):
            left, right = (gl[legs.row_names.index(f"{kind}_{joint}{side}")] for side in "LR")
            assert abs(left - right) <= 1e-9 and abs(gp[pairs.row_names.index(f"{kind}_{joint}")] - left) <= 1e-9
    shared = [n for n in pairs.row_names if n in legs.row_names]
    assert np.array_equal(gp[[pairs.row_names.index(n) for n in shared]], gl[[legs.row_names.index(n) for n in shared]])


def test_rows_on_the_resampling_are_smooth_in_a_stance_duration(orbit):
    """Along the back stance's duration (15 points over +-1 ms, across changes of the runs' numbers
    of RK4 steps; one stride from the orbit's section state) the rows on the cubic resampling
    follow a cubic to 2e-7; on the samples alone the back knees' motor row and the smoothed work
    jump by more than 1e-6."""
    resid = {}
    for per_step in (DENSE_PER_STEP, 1):
        problem = StrideProblem(ROBOT, 3.5, orbit)
        problem.per_step = per_step
        c, k = problem.names.index("back_duration"), problem.row_names.index("motor_a_kB")
        d = np.linspace(-1e-3, 1e-3, 15)
        vals = []
        for dd in d:                                                 # one stride from the orbit's section
            x = problem.x0.copy()
            x[c] += dd
            f, g = problem.rows(problem.record(x, problem.z_start), x)
            vals.append((f, g[k]))
        v = np.array(vals)
        resid[per_step] = [float(np.max(np.abs(col - np.polyval(np.polyfit(d, col, 3), d)))) for col in v.T]
    assert max(resid[DENSE_PER_STEP]) <= 2e-7
    assert min(resid[1]) >= 1e-6


def test_implicit_gradient_matches_central_differences_through_orbit_solves(orbit):
    problem = _problem(orbit, ("back_duration",) + TWO + ("front_impulse_y",))     # the duration's exact column
    x = problem.x0 * np.array([1.0, 1.01, 0.99, 1.0])
    grad, jac = problem.gradient(x)
    gc, jc = problem._central(x)
    assert np.max(np.abs(grad - gc)) <= 1e-6 * max(1.0, np.max(np.abs(gc)))
    assert np.max(np.abs(jac - jc)) <= 1e-6 * max(1.0, np.max(np.abs(jc)))


# ----------------------------------------------------------------------------- a small optimum
@pytest.fixture(scope="module")
def two_starts(orbit):
    """optimize_stride over the two variables from the orbit and one perturbed start (IPOPT, 60 iterations)."""
    fixed = tuple(n for n in StrideParams.FIELDS if n not in TWO)
    return flexspine.optimize_stride(ROBOT, 3.5, orbit=orbit, fixed=fixed, starts=2, max_iter=60)


def test_two_variable_optimum_is_a_local_minimum_of_the_feasible_curve(two_starts):
    """IPOPT's optimum over (I_Bx, T_swing,B) at 3.5 m/s against a scan: along the speed row's
    curve (T_swing,B moved, I_Bx re-solved by secant steps for the speed) the cost of transport
    rises on each side that keeps every row, and a side where it falls breaks a row (the optimum
    then lies on that bound: flight B's toe clearance)."""
    problem = two_starts.detail["problem"]                       # the first start is the orbit itself
    sol = two_starts.detail["solutions"][0]
    assert problem.names == TWO and np.array_equal(sol.start, problem.x0)
    assert sol.success and sol.kkt_residual <= KKT_TOLERANCE and sol.constraint_violation <= VIOLATION_TOLERANCE
    lo, hi = problem.bounds_of_g()
    active = [n for n, g, u in zip(problem.row_names[1:], sol.g[1:], hi[1:]) if g > u - 1e-4]
    assert set(active) <= {"toes_flight_b"}                      # only the clearance may bind
    assert sol.f < problem.evaluate(problem.x0)[0]

    def on_curve(swing: float) -> Tuple[float, bool]:
        x = sol.x.copy()
        x[1] = swing
        for _ in range(10):
            _, g0 = problem.evaluate(x)
            if abs(g0[0]) < 1e-12:
                break
            h = 1e-4
            _, g1 = problem.evaluate(x + np.array([h, 0.0]))
            x[0] -= g0[0] * h / (g1[0] - g0[0])
        f, g = problem.evaluate(x)
        assert abs(g[0]) < 1e-10
        return f, bool(np.all(g[1:] <= hi[1:] + 1e-9) and np.all(g[1:] >= lo[1:] - 1e-9))

    sides = [on_curve(sol.x[1] + d) for d in (1e-3, -1e-3)]
    assert any(ok for _, ok in sides)
    for f, ok in sides:
        assert f > sol.f or not ok
    assert all(ok for _, ok in sides) == (not active)


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("kwargs, match", [
    ({"speed": 0.1}, "speed must lie in 0.5 .. 10"),
    ({"speed": "fast"}, "speed must be a number"),
    ({"objective": "distance"}, "objective must be one of"),
    ({"design": "bent"}, "design must be one of"),
    ({"restarts": -1}, "restarts must be an int"),
    ({"starts": 0}, "starts must be an int"),
    ({"max_iter": 1.5}, "max_iter must be an int"),
    ({"limits": 0.8}, "limits must be a flexspine.limits.Limits"),
    ({"gradient": "forward"}, "gradient must be one of"),
])
def test_optimize_stride_refuses_bad_input(kwargs, match):
    args = {"speed": 3.5, **kwargs}
    speed = args.pop("speed")
    with pytest.raises(ValueError, match=match):
        optimize_stride(ROBOT, speed, **args)


def test_stride_problem_refuses_bad_options():
    guess = design_guess(ROBOT, 3.5, spine="rigid")
    with pytest.raises(ValueError, match="fixed: unknown StrideParams field"):
        StrideProblem(ROBOT, 3.5, guess, fixed=("stance",))
    with pytest.raises(ValueError, match="k_s must be a positive finite"):
        StrideProblem(ROBOT, 3.5, guess, design="passive", k_s=-1.0)
    with pytest.raises(ValueError, match="objective must be one of"):
        StrideProblem(ROBOT, 3.5, guess, objective="apex")
    assert STRIDE_OBJECTIVES == ("cot", "speed")
    speed = StrideProblem(ROBOT, 3.5, guess, objective="speed")
    assert "average_speed" not in speed.row_names
    passive = StrideProblem(ROBOT, 3.5, guess, design="passive")
    assert len(passive.z_names) == 12 and passive.names[-1] == "log10_k_s"


def test_several_starts_are_solved_and_compared(two_starts):
    """Two starts of the two-variable problem: both converge to the same optimum, whose value they report."""
    res = two_starts
    assert res.converged and len(res.start_values) == 2
    assert all(math.isfinite(v) for v in res.start_values)
    assert res.starts_agree and res.start_spread <= 0.01


# ----------------------------------------------------------------------------- the actuated spine
#: The small actuated problem: the back impulse (the speed), the law's sine coefficient and its
#: period (the row T_stride = T_law); the rest of the stride and the law held.
ACT = ("back_impulse_x", "back_swing_time")
ACT_LAW_FIXED = ("spine_offset", "spine_cos")


def test_actuated_spine_at_rest_is_the_rigid_trunk_and_its_law_enters_rows_and_work(orbit):
    """From the rigid orbit the law starts at rest (period = the stride time): every row and the
    objective are the rigid trunk's (and the spine's period row is 0); with a law, the spine's
    motor row and its positive work are the record's."""
    rigid = StrideProblem(ROBOT, 3.5, orbit)
    act = StrideProblem(ROBOT, 3.5, orbit, design="actuated")
    assert act.names[-4:] == SPINE_LAW_FIELDS and act.x0[-1] == pytest.approx(orbit.stride_time, rel=1e-12)
    fr, gr = rigid.evaluate(rigid.x0)
    fa, ga = act.evaluate(act.x0)
    names = act.row_names
    assert names[-1] == "spine_period" and "motor_phi_S" in names and "motor_phi_S" not in rigid.row_names
    assert fa == pytest.approx(fr, rel=1e-9)
    shared = [names.index(n) for n in rigid.row_names]
    assert np.allclose(ga[shared], gr, atol=1e-9) and abs(ga[-1]) < 1e-9
    x = act.x0.copy()
    x[act.names.index("spine_sin")] = -0.05                 # phi_S = 0.05 sin(2 pi t / T)
    f, g = act.evaluate(x)
    _, rec, m = act.stride(x)
    assert m.spine == spine_law(0.0, 0.0, -0.05, x[-1]) and rec.spine == "actuated"
    assert abs(g[-1] - (rec.stride_time - x[-1])) < 1e-12
    tau = np.vstack([ph.torques for ph in rec.phases])[:, 8]
    rate = np.vstack([ph.qd for ph in rec.phases])[:, 3]
    assert float(np.max(np.abs(rate))) == pytest.approx(0.05 * 2.0 * math.pi / x[-1], rel=1e-3)
    assert rec.energy.actuator_work[8] != 0.0 and float(np.max(np.abs(tau))) > 1.0
    assert f == pytest.approx(rec.energy.cost_of_transport, rel=1e-4)       # the spine's work is in it
    motor = act.robot.limits["phi_S"].motor
    sampled = float(np.max((np.abs(tau) - motor.torque_limit(rate, tau)) / motor.peak_torque))
    assert sampled - 1e-12 <= g[names.index("motor_phi_S")]


def test_actuated_law_gradient_matches_central_differences(orbit):
    fixed = tuple(n for n in StrideParams.FIELDS if n not in ACT)
    problem = StrideProblem(ROBOT, 3.5, orbit, design="actuated", fixed=fixed)
    x = problem.x0.copy()
    x[problem.names.index("spine_sin")] = -0.03
    x[problem.names.index("spine_cos")] = 0.02
    problem._remember(x, problem.orbit_by_continuation(x))
    grad, jac = problem.gradient(x)
    gc, jc = problem._central(x)
    assert np.max(np.abs(grad - gc)) <= 1e-6 * max(1.0, np.max(np.abs(gc)))
    assert np.max(np.abs(jac - jc)) <= 1e-6 * max(1.0, np.max(np.abs(jc)))


def test_small_actuated_optimum_meets_the_targets_and_beats_its_start(orbit):
    """The law's sine coefficient and period with the back impulse and swing time free: IPOPT's
    optimum meets the KKT and violation targets, holds T_stride = T_law and the speed, and
    costs less than the trunk at rest it started from."""
    fixed = tuple(n for n in StrideParams.FIELDS if n not in ACT) + ACT_LAW_FIXED
    res = optimize_stride(ROBOT, 3.5, design="actuated", orbit=orbit, fixed=fixed, starts=1, max_iter=80)
    assert res.converged and res.kkt_residual <= KKT_TOLERANCE and res.constraint_violation <= VIOLATION_TOLERANCE
    rec = res.detail["record"]
    law = res.detail["spine_law"]
    assert abs(rec.stride_time - 2.0 * math.pi / law.params[2]) < 1e-7
    assert abs(rec.average_speed - 3.5) < 1e-7
    rigid_cot = orbit.record.energy.cost_of_transport
    assert res.value < rigid_cot
    assert res.resimulation_error <= 1e-3


# ----------------------------------------------------------------------------- the stiff passive spine
def test_stiff_passive_spine_keeps_the_touch_downs_spine_vibration(orbit):
    """At the rigid orbit's parameters the stiff passive spine bends little (|phi_S| at the section
    ~ 2e-3 rad at k_s = 3e4 and 1e4) but keeps a spine rate of order 0.1 rad/s and a cost of
    transport 0.9-5 % from the rigid trunk's: the plastic touch-down is instantaneous, so the
    spring gives no impulse there and the spine's rate jumps whatever k_s; the vibration it starts
    is undamped (docs/optimize.md, "The rigid limit")."""
    from flexspine.optimize.rigid_limit import rigid_limit_gap

    rows = rigid_limit_gap(ROBOT, orbit, [3e4, 1e4], impact_spine="free")     # a continuation from the stiffer
    assert rows[0]["cot_rigid"] == pytest.approx(orbit.record.energy.cost_of_transport, rel=1e-8)
    for row in rows:
        assert "error" not in row and abs(row["phi_s0"]) < 3e-3
        assert abs(row["dphi_s0"]) > 0.02 and row["cot_gap"] > 1e-3


# ----------------------------------------------------------------------------- the end game's Hessian
def test_solve_nlp_with_a_finite_difference_hessian_reaches_a_known_optimum():
    """Rosenbrock's valley inside the disc x^2 + y^2 <= 2.5 (its minimum (1, 1) lies inside): IPOPT
    with the Hessian by central differences of the exact gradient reaches it in fewer iterations
    than with L-BFGS; a bad name is refused."""
    from flexspine.optimize.nlp import NLProblem, OptimizationError

    def fg(x):
        return float(100.0 * (x[1] - x[0] ** 2) ** 2 + (1.0 - x[0]) ** 2), np.array([x @ x])

    def grad(x):
        gx = np.array([-400.0 * x[0] * (x[1] - x[0] ** 2) - 2.0 * (1.0 - x[0]), 200.0 * (x[1] - x[0] ** 2)])
        return gx, (2.0 * x).reshape(1, 2)

    prob = NLProblem(("x", "y"), np.array([-2.0, -2.0]), np.array([2.0, 2.0]), np.ones(2), fg,
                     np.array([-np.inf]), np.array([2.5]), gradient=grad)
    exact = solve_nlp(prob, [-1.2, 1.0], hessian="finite-differences")
    bfgs = solve_nlp(prob, [-1.2, 1.0])
    assert exact.success and exact.kkt_residual <= 1e-8 and np.allclose(exact.x, [1.0, 1.0], atol=1e-7)
    assert exact.iterations < bfgs.iterations
    with pytest.raises(OptimizationError, match="hessian must be one of"):
        solve_nlp(prob, [0.0, 0.0], hessian="bfgs")
