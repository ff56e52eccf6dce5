"""flexspine.optimize: the NLP wrapper (IPOPT through CasADi Callbacks) on problems of known
optimum, the take-off problem's pieces, and bad input (docs/optimize.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import flexspine
from flexspine import JointLock
from flexspine.optimize import NLProblem, OptimizationError, TakeoffProblem, design_robot, optimize_takeoff, solve_nlp
from flexspine.optimize.nlp import central_differences
from flexspine.optimize.result import KKT_TOLERANCE, VIOLATION_TOLERANCE

pytest.importorskip("casadi")

ROBOT = flexspine.Robot.bqr3()
G = float(ROBOT.g)
#: The locked robot in the air: its lowest toe H0 above the ground, at rest.
Q_AIR = np.array([0.0, 0.0, 0.0, 0.0, 3.49, 2.44, 3.49, 2.44, -1.9, -0.8, -1.9, -0.8])
Q_AIR[1] = 0.05 - float(np.min(np.asarray(ROBOT.toe_positions(Q_AIR))[:, 1]))
H0 = float(np.min(np.asarray(ROBOT.toe_positions(Q_AIR))[:, 1]))
LOCKS = [JointLock(k, angle=float(Q_AIR[k])) for k in range(3, 12)]
SPEED = 3.0


def _flight(v: np.ndarray, wrt=("x0",)):
    qd0 = np.zeros(12)
    qd0[0], qd0[1] = v
    return ROBOT.simulate_sensitivities(Q_AIR, qd0, t_end=3.0, dt=2e-3, constraints=LOCKS, events=("touchdown",),
                                        wrt=wrt)


def _ballistic(gradient):
    """Longest flight of the locked robot launched at |v| <= SPEED, its lowest toe H0 above the
    ground: the core's RK4 flight to the touch-down event (exact for a parabola)."""

    def evaluate(v: np.ndarray):
        s = _flight(v, wrt=())
        return -(float(s.q[0]) - float(Q_AIR[0])), np.array([v @ v])

    def exact(v: np.ndarray):
        s = _flight(v)
        grad = -np.asarray(s.dx["x0"], dtype=float)[0, 12:14]   # d x_hB(t_e) / d (qd0_x, qd0_y)
        return grad, np.array([[2.0 * v[0], 2.0 * v[1]]])

    return NLProblem(("v_x", "v_y"), np.array([0.1, 0.1]), np.array([10.0, 10.0]), np.ones(2), evaluate,
                     np.array([-np.inf]), np.array([SPEED ** 2]), gradient=exact if gradient == "exact" else "central")


@pytest.mark.parametrize("gradient", ["exact", "central"])
def test_ballistic_flight_reaches_its_closed_form_optimum(gradient):
    """The launch angle of the longest flight from height h at speed V: tan(theta*) = V / sqrt(V^2 + 2 g h),
    distance V sqrt(V^2 + 2 g h) / g; through the same wrapper, exact (run sensitivities) and central gradients."""
    sol = solve_nlp(_ballistic(gradient), [1.0, 2.0])
    theta = math.atan2(sol.x[1], sol.x[0])
    theta_star = math.atan(SPEED / math.sqrt(SPEED ** 2 + 2.0 * G * H0))
    d_star = SPEED * math.sqrt(SPEED ** 2 + 2.0 * G * H0) / G
    assert sol.success, sol.status
    assert abs(theta - theta_star) < 1e-6
    assert abs(-sol.f - d_star) < 1e-8 * d_star
    assert sol.kkt_residual <= KKT_TOLERANCE and sol.constraint_violation <= VIOLATION_TOLERANCE
    assert abs(theta_star - math.pi / 4) > 0.01          # the height moves the optimum off 45 deg


def test_disc_problem_and_its_multiplier():
    """max x + y on the disc of radius r: x = y = r / sqrt 2, multiplier 1 / (2 r / sqrt 2) of x^2 + y^2 <= r^2."""
    r = 1.7
    prob = NLProblem(("x", "y"), np.array([-5.0, -5.0]), np.array([5.0, 5.0]), np.ones(2),
                     lambda x: (-(x[0] + x[1]), np.array([x @ x])), np.array([-np.inf]), np.array([r * r]))
    sol = solve_nlp(prob, [0.3, -0.2])
    assert np.allclose(sol.x, r / math.sqrt(2.0), atol=1e-8)
    assert abs(sol.lam_g[0] - 1.0 / (math.sqrt(2.0) * r)) < 1e-7


def test_central_differences_meet_exact_run_sensitivities():
    """The central differences of whole runs agree with the core's exact run derivatives."""
    v = np.array([2.0, 1.5])
    grad, _ = central_differences(lambda y: (float(_flight(y, wrt=()).q[0]), np.zeros(0)), v,
                                  np.zeros(2), np.full(2, 10.0))
    exact = np.asarray(_flight(v).dx["x0"], dtype=float)[0, 12:14]
    assert np.allclose(grad, exact, rtol=1e-7, atol=1e-9)


def test_bad_problems_and_starts():
    f = lambda x: (float(x @ x), np.zeros(0))  # noqa: E731
    with pytest.raises(OptimizationError, match="lower bound"):
        NLProblem(("x",), np.array([1.0]), np.array([0.0]), np.ones(1), f, np.zeros(0), np.zeros(0))
    with pytest.raises(OptimizationError, match="scale"):
        NLProblem(("x",), np.array([0.0]), np.array([1.0]), np.zeros(1), f, np.zeros(0), np.zeros(0))
    with pytest.raises(OptimizationError, match="shape"):
        NLProblem(("x",), np.zeros(2), np.ones(2), np.ones(1), f, np.zeros(0), np.zeros(0))
    with pytest.raises(OptimizationError, match="gradient"):
        NLProblem(("x",), np.zeros(1), np.ones(1), np.ones(1), f, np.zeros(0), np.zeros(0), gradient="exact")
    with pytest.raises(OptimizationError, match="g_lower"):
        NLProblem(("x",), np.zeros(1), np.ones(1), np.ones(1), f, np.ones(1), np.zeros(1))
    prob = NLProblem(("x",), np.zeros(1), np.ones(1), np.ones(1), f, np.zeros(0), np.zeros(0))
    with pytest.raises(OptimizationError, match="start must be 1 finite"):
        solve_nlp(prob, [math.nan])
    with pytest.raises(OptimizationError, match="start must be 1 finite"):
        solve_nlp(prob, [0.1, 0.2])
    with pytest.raises(OptimizationError, match="max_iter"):
        solve_nlp(prob, [0.5], max_iter=0)
    with pytest.raises(OptimizationError, match="tol"):
        solve_nlp(prob, [0.5], tol=2.0)
    broken = NLProblem(("x",), np.zeros(1), np.ones(1), np.ones(1), lambda x: (math.nan, np.zeros(0)),
                       np.zeros(0), np.zeros(0))
    with pytest.raises(OptimizationError, match="cannot be evaluated"):
        solve_nlp(broken, [0.5])


# ----------------------------------------------------------------------------- the take-off problem
def _touchdown():
    from flexspine.paper import rigid_flight, table5
    from flexspine.paper.spine import flexible_start

    return flexible_start(rigid_flight(table5()[0], ROBOT), None, robot=ROBOT)


@pytest.fixture(scope="module")
def touchdown():
    return _touchdown()


def test_touchdown_energy_is_equal_for_every_design(touchdown):
    """Each design's touch-down state (spine bent, legs re-placed) has the given total energy exactly."""
    e_ref = float(sum(ROBOT.energy(touchdown.q, touchdown.qd)))
    for design, extra in (("rigid", {}), ("passive", {"phi_s0": -0.3, "log10_k_s": 3.0}),
                          ("actuated", {"phi_s0": 0.4, "phi_LO": 0.0, "phi_LO_rate": 0.0})):
        p = TakeoffProblem(ROBOT, touchdown, design=design)
        v = {"v_x": 3.0, "v_y": 1.4, "T": 0.2, "beta": 0.4, "c": 0.17, **extra}
        robot = p.robot_at(v)
        q, qd = p.touchdown_state(v, robot)
        assert abs(float(sum(robot.energy(q, qd))) - e_ref) < 1e-9 * e_ref
        assert np.allclose(np.asarray(robot.toe_velocities(q, qd))[2:], 0.0, atol=1e-10)


def test_stiff_passive_spine_tends_to_the_rigid_trunk(touchdown):
    """The passive design's objective at k_s tends to the rigid one's as 1/k_s: below 1e-6 m at k_s = 1e7."""
    x = np.array([3.0, 1.4, 0.2284, 0.4596, 0.1777])
    rigid = TakeoffProblem(ROBOT, touchdown, design="rigid", steps=6000).evaluate(x).value
    gaps = [abs(TakeoffProblem(ROBOT, touchdown, design="passive", k_s=k, steps=n).evaluate(np.r_[x, 0.0]).value
                - rigid) for k, n in ((1e5, 2000), (1e6, 6000))]
    assert gaps[1] < 2e-6                     # measured 1.8e-6 at 1e6, 1.8e-7 at 1e7 (6000+ steps), 1.8e-8 at 1e8
    assert 8.0 < gaps[0] / gaps[1] < 12.0     # first order in 1 / k_s


def test_the_rigid_optimum_converges_and_resimulates(touchdown):
    """One start of the rigid take-off: IPOPT converges (KKT, violation), the tracked re-simulation
    reaches the objective to 1e-3, and the open-loop run passes the feasibility check."""
    r = optimize_takeoff(ROBOT, touchdown, design="rigid", starts=1, max_iter=300)
    assert r.converged, r.status
    assert r.kkt_residual <= KKT_TOLERANCE and r.constraint_violation <= VIOLATION_TOLERANCE
    assert r.resimulation_error <= 1e-3
    assert r.feasible, r.infeasible_reason
    assert r.ok
    plan = r.detail["plan"]
    assert abs(math.degrees(plan.diagnostics.theta_LA) + 15.0) < 1e-5
    assert plan.diagnostics.mu_needed <= ROBOT.limits.mu + 1e-9
    assert "OptimizationResult(" in repr(r) and len(repr(r)) < 1200


def test_own_start_first_and_the_default_only_when_it_fails(touchdown):
    """``start=`` is solved first; with one start the default start follows only if it does not
    converge (one IPOPT iteration converges nowhere here: both are tried); with two starts, the own
    start and the default one."""
    x = [3.0, 1.4, 0.2284, 0.4596, 0.1777]
    one = optimize_takeoff(ROBOT, touchdown, design="rigid", starts=1, start=x, max_iter=1)
    sols = one.detail["solutions"]
    assert not one.converged and len(sols) == 2
    assert np.allclose(sols[0].start, x) and not np.allclose(sols[1].start, x)
    two = optimize_takeoff(ROBOT, touchdown, design="rigid", starts=2, start=x, max_iter=1)
    assert len(two.detail["solutions"]) == 2 and np.allclose(two.detail["solutions"][0].start, x)
    assert np.allclose(two.detail["solutions"][1].start, sols[1].start)      # the default start


def test_design_robot():
    assert design_robot(ROBOT, "rigid").limits["phi_S"].motor is None
    assert design_robot(ROBOT, "passive", k_s=300.0).k_s == 300.0
    heavy = design_robot(ROBOT, "actuated", spine_motor_mass=1.5)
    assert abs(heavy.total_mass - ROBOT.total_mass - 1.5) < 1e-12
    with pytest.raises(ValueError, match="design must be one of"):
        design_robot(ROBOT, "flexible")
    with pytest.raises(ValueError, match="no limits"):
        design_robot(ROBOT.replace(limits=None), "rigid")
    with pytest.raises(ValueError, match="spine motor"):
        design_robot(ROBOT.replace(limits=ROBOT.limits.replace_joint("phi_S", motor=None)), "actuated")
    with pytest.raises(ValueError, match="spine_motor_mass"):
        design_robot(ROBOT, "actuated", spine_motor_mass=-1.0)
    with pytest.raises(ValueError, match="k_s"):
        design_robot(ROBOT, "passive", k_s=math.nan)


@pytest.mark.parametrize("kwargs, match", [
    ({"design": "bent"}, "design must be one of"),
    ({"objective": "cot"}, "objective must be one of"),
    ({"starts": 0}, "starts must be an int"),
    ({"starts": True}, "starts must be an int"),
    ({"seed": 1.5}, "seed must be an int"),
    ({"max_iter": 0}, "max_iter"),
    ({"steps": 10}, "steps must be an int in 50 .. 20000"),
    ({"theta_la": math.nan}, "theta_la must be finite"),
    ({"theta_la": "flat"}, "theta_la must be a real number"),
    ({"energy": math.inf}, "energy must be finite"),
    ({"k_s": 100.0}, "k_s fixes a passive spine"),
    ({"design": "passive", "k_s": -1.0}, "k_s must be > 0"),
    ({"limits": "mu=0.8"}, "limits must be a flexspine.limits.Limits"),
    ({"spine_motor_mass": -2.0, "design": "actuated"}, "spine_motor_mass"),
    ({"gradient": "forward"}, "gradient must be one of"),
    ({"start": [1.0, 2.0]}, "start must be 5 finite numbers"),
])
def test_optimize_takeoff_refuses_bad_input(touchdown, kwargs, match):
    with pytest.raises(ValueError, match=match):
        optimize_takeoff(ROBOT, touchdown, **kwargs)


def test_optimize_takeoff_refuses_bad_robot_and_touchdown(touchdown):
    with pytest.raises(ValueError, match="robot must be a flexspine.Robot"):
        optimize_takeoff("bqr3", touchdown)
    with pytest.raises(ValueError, match="touchdown must be a pair"):
        optimize_takeoff(ROBOT, 3.0)
    with pytest.raises(ValueError, match="touchdown q0 must be 12 finite"):
        optimize_takeoff(ROBOT, (np.zeros(11), np.zeros(12)))
    with pytest.raises(ValueError, match="touchdown qd0 must be 12 finite"):
        optimize_takeoff(ROBOT, (np.zeros(12), np.full(12, math.nan)))
    with pytest.raises(ValueError, match="no limits"):
        optimize_takeoff(ROBOT.replace(limits=None), touchdown)


@pytest.mark.parametrize("where", ["value", "gradient"])
def test_an_interruption_inside_ipopt_stops_the_solve(where):
    """Ctrl-C (or the command line's exception for SIGTERM) raised inside a callback is not
    taken by IPOPT for a failed evaluation: the solve stops and raises it again."""
    calls = {"f": 0, "g": 0}

    def evaluate(x):
        calls["f"] += 1
        if where == "value" and calls["f"] == 3:
            raise KeyboardInterrupt
        return -(x[0] + x[1]), np.array([x @ x])

    def gradient(x):
        calls["g"] += 1
        if where == "gradient" and calls["g"] == 3:
            raise KeyboardInterrupt
        return -np.ones(2), (2.0 * x).reshape(1, 2)

    prob = NLProblem(("x", "y"), np.array([-2.0, -2.0]), np.array([2.0, 2.0]), np.ones(2), evaluate,
                     np.array([-np.inf]), np.array([1.0]), gradient=gradient)
    with pytest.raises(KeyboardInterrupt):
        solve_nlp(prob, [0.1, 0.2])
    n_f, n_g = calls["f"], calls["g"]
    assert n_f <= 4 and n_g <= 4                     # nothing evaluated after the interruption
    ok = NLProblem(("x", "y"), np.array([-2.0, -2.0]), np.array([2.0, 2.0]), np.ones(2),
                   lambda x: (-(x[0] + x[1]), np.array([x @ x])), np.array([-np.inf]), np.array([1.0]))
    assert solve_nlp(ok, [0.1, 0.2]).success        # an uninterrupted solve as before
