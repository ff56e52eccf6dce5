"""The take-off NLP's exact gradient (``gradient="exact"``) against central differences of whole runs.

:meth:`TakeoffProblem.exact_derivatives` chains the core's seeded run sensitivities (the tangent
at every RK4 sample along the variables' own directions, the force law's frequency omega and
the end time among them) through every row; it must agree with the central differences of the
whole evaluation (:func:`flexspine.optimize.nlp.central_differences`, which differentiate nothing
themselves) to 1e-6 of each column's scale, for every design and objective. The seeded core run
itself is tested against the full run Jacobian and central differences in ``tests/seeds.rs``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import flexspine
from flexspine.optimize import TakeoffProblem
from flexspine.optimize.nlp import central_differences
from flexspine.studies.compare_spines import touchdown_state
from flexspine.takeoff.sensitivity import seeded_sensitivities

ROBOT = flexspine.Robot.bqr3()
TD = touchdown_state(ROBOT, 2.5)
ENERGY = float(sum(ROBOT.energy(*TD)))
#: Agreement of the exact gradient with central differences, relative to each column's scale.
TOL = 1e-6


def _central(problem: TakeoffProblem, x: np.ndarray):
    def fun(y):
        ev = problem.evaluate(y * problem.scale)
        return ev.value, ev.g

    grad, jac = central_differences(fun, x / problem.scale, problem.lower / problem.scale,
                                    problem.upper / problem.scale)
    return grad / problem.scale, jac / problem.scale[None, :]


def _compare(problem: TakeoffProblem, x: np.ndarray) -> float:
    dv, dg = problem.exact_derivatives(x)
    cv, cg = _central(problem, x)
    assert dv.shape == cv.shape and dg.shape == cg.shape
    assert np.all(np.isfinite(dv)) and np.all(np.isfinite(dg))
    worst = 0.0
    for j, name in enumerate(problem.names):
        scale = max(1.0, float(np.max(np.abs(cg[:, j]))), abs(float(cv[j])))
        err = max(float(np.max(np.abs(dg[:, j] - cg[:, j]))), abs(float(dv[j] - cv[j])))
        assert err <= TOL * scale, f"{name}: exact and central differ by {err:.3g} (column scale {scale:.3g})"
        worst = max(worst, err / scale)
    return worst


@pytest.mark.parametrize("design, kwargs", [
    ("rigid", {}),
    ("passive", {"k_s": 1e3}),
    ("passive", {}),                      # k_s free: the parameter direction log10 k_s
    ("actuated", {}),
])
def test_exact_gradient_meets_central_differences(design, kwargs):
    problem = TakeoffProblem(ROBOT, TD, design=design, energy=ENERGY, **kwargs)
    x = problem.default_start()
    _compare(problem, x)
    # and away from the start: every variable moved inside its bounds
    y = x + 0.03 * (problem.upper - problem.lower) * np.sin(np.arange(1, x.size + 1))
    _compare(problem, np.clip(y, problem.lower, problem.upper))


@pytest.mark.parametrize("objective, theta_la", [("apex", math.radians(-15.0)), ("speed", None)])
def test_exact_gradient_of_the_other_objectives(objective, theta_la):
    problem = TakeoffProblem(ROBOT, TD, design="rigid", objective=objective, theta_la=theta_la, energy=ENERGY)
    _compare(problem, problem.default_start())


def test_the_nlp_takes_the_exact_gradient_in_its_scaled_variables():
    problem = TakeoffProblem(ROBOT, TD, design="rigid", energy=ENERGY)
    x = problem.default_start()
    nlp = problem.nlp("exact")
    gx, jx = nlp.gradient(x)
    dv, dg = problem.exact_derivatives(x)
    assert np.array_equal(gx, -dv) and np.array_equal(jx, dg)       # minimises -value
    # a point the model cannot run: nan derivatives, as its value (IPOPT backs off)
    far = x.copy()
    far[problem.names.index("c")] = problem.upper[problem.names.index("c")] + 5.0
    gbad, jbad = nlp.gradient(far)
    assert np.all(np.isnan(gbad)) and np.all(np.isnan(jbad))
    with pytest.raises(ValueError, match="gradient must be one of"):
        problem.nlp("forward")


def test_seeded_sensitivities_refuse_bad_seeds():
    problem = TakeoffProblem(ROBOT, TD, design="rigid", energy=ENERGY)
    run, robot = problem._motion(problem.default_start())
    plan = problem.plan(problem.default_start())[0]
    args = (robot, run.q0, run.qd0, run.constraints, plan.drive())
    kw = {"t_end": plan.duration, "dt": plan.dt}
    good = seeded_sensitivities(*args, {"omega": [[1.0, 0.0]], "t_end": [[0.0, 1.0]]}, **kw)
    assert good.dx.shape == (24, 2) and good.dx_steps.shape == (len(good.t), 24, 2)
    assert np.array_equal(good.trajectory.q, run.traj.q)              # the same run
    for seed, match in [({}, "non-empty dict"), ({"speed": [[1.0]]}, "unknown block"),
                        ({"omega": [1.0]}, "2-d array"), ({"omega": [[math.nan]]}, "finite"),
                        ({"omega": [[1.0]], "t_end": [[1.0, 2.0]]}, "columns"),
                        ({"x0": np.zeros((23, 1))}, "shape"), ({"omega": np.ones((1, 65))}, "1 .. 64")]:
        with pytest.raises(ValueError, match=match):
            seeded_sensitivities(*args, seed, **kw)


def test_omega_is_a_direction_of_the_unseeded_run_sensitivities_too():
    """The core binding's unseeded ``wrt=[..., "omega"]`` column equals the seeded run along omega."""
    from flexspine import _core
    from flexspine.constraints import specs

    problem = TakeoffProblem(ROBOT, TD, design="rigid", energy=ENERGY)
    plan = problem.plan(problem.default_start())[0]
    cons = list(plan.constraints)
    full = _core.simulate_sensitivities(ROBOT._model, plan.q0, plan.qd0, specs(cons), t_end=plan.duration,
                                        dt=plan.dt, wrt=["law", "omega"], drive=plan.drive())
    seeded = seeded_sensitivities(ROBOT, plan.q0, plan.qd0, cons, plan.drive(), {"omega": [[1.0]]},
                                  t_end=plan.duration, dt=plan.dt)
    col = full["dx"]["omega"]
    assert col.shape == (24,)
    assert np.max(np.abs(col - seeded.dx[:, 0])) <= 1e-12 * max(1.0, float(np.max(np.abs(col))))
    assert float(np.max(np.abs(col))) > 1e-3                                  # omega moves the run
    # the public method takes "omega" by name (not among its defaults) and gives the same column
    public = ROBOT.simulate_sensitivities(plan.q0, plan.qd0, t_end=plan.duration, dt=plan.dt, constraints=cons,
                                          torques=plan.drive(), wrt=("law", "omega"))
    assert np.array_equal(public.dx["omega"], col)
    from flexspine.sensitivities import DIRECTIONS
    assert "omega" not in DIRECTIONS
    with pytest.raises(ValueError, match="omega"):                             # the error lists it
        ROBOT.simulate_sensitivities(plan.q0, plan.qd0, t_end=plan.duration, dt=plan.dt, constraints=cons,
                                     torques=plan.drive(), wrt=("frequency",))
