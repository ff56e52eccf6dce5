"""find_periodic_stride: the designed guess, the square problem, its failure path and its input
checks (docs/stride.md, "Periodic strides")."""

import math

import numpy as np
import pytest

import flexspine
from flexspine.numerics.periodic import PeriodicOrbitError, find_periodic_orbit
from flexspine.stride import (DEFAULT_EQUATIONS, DEFAULT_FREE, SectionState, StrideMap, design_guess,
                              find_periodic_stride, stride_map)
from flexspine.stride.periodic import _Homotopy, _RecordingMap, _solve


@pytest.fixture(scope="module")
def robot():
    return flexspine.Robot.bqr3()


@pytest.fixture(scope="module")
def guess(robot):
    return design_guess(robot, 3.5)


def test_design_guess_is_a_feasible_stride(robot, guess):
    z, p = guess
    q, qd = z.to_q(robot)
    assert np.asarray(robot.toe_positions(q))[:2, 1].min() > 0.05      # front toes clear at the section
    assert np.asarray(robot.com_velocity(q, qd)) == pytest.approx([3.5, -9.81 * 0.05], abs=1e-9)   # designed
    z1, rec = stride_map(robot, z, p, spine="rigid")                   # raises InfeasibleStep if not
    assert rec.average_speed == pytest.approx(3.5, abs=0.1)            # measured 3.549 m/s
    assert abs(rec.energy.residual) <= 1e-7 * rec.energy.scale
    # every joint stays above the ground over the whole stride (the map checks toes and joints)
    for ph in rec.phases:
        assert np.asarray(robot.joint_positions(ph.q))[:, :, 1].min() > 0.0
    # a guess, not an orbit: the pitch rate and the back leg's rates do not return
    r = StrideMap(robot, spine="rigid").vector(z1) - StrideMap(robot, spine="rigid").vector(z)
    assert np.linalg.norm(r) > 1.0


def test_default_problem_is_square(robot, guess):
    assert len(DEFAULT_FREE) == len(DEFAULT_EQUATIONS) == 2
    m = StrideMap(robot, spine="rigid")
    assert len(m.fields) == 10 and set(DEFAULT_FREE) <= set(m.parameters)


def test_failure_path_raises_with_reason_and_last_iterate(robot):
    with pytest.raises(PeriodicOrbitError) as info:
        find_periodic_stride(robot, 3.5, spine="rigid", max_iter=1, homotopy_steps=0)
    err = info.value
    assert "no periodic rigid stride at 3.5 m/s" in str(err)
    assert "max_iter = 1" in err.reason
    assert err.z is not None and err.z.shape == (10,) and err.p.shape == (15,)
    assert math.isfinite(err.residual_norm) and err.residual_norm > 1e-9 and err.iterations == 1


def test_infeasible_guess_is_named(robot, guess):
    z, p = guess
    # the front legs straight down from a level trunk: the front toes start below the ground
    low = SectionState(0.0, 0.0, -math.pi / 2, 0.3, z.a_hB, z.a_kB, 0.0, 0.0, 0.0, 0.0, z.da_hB, z.da_kB)
    with pytest.raises(PeriodicOrbitError, match="the initial guess is infeasible: wrong footfall"):
        find_periodic_stride(robot, 3.5, guess=(low, p))


def test_passive_design_guess_at_bqr3_own_spring_is_refused_with_its_reason(robot):
    with pytest.raises(PeriodicOrbitError, match="initial guess is infeasible: the back stance cannot be simulated"):
        find_periodic_stride(robot, 3.5, spine="passive", swing="hermite", half_wave=False, method="homotopy")


def test_homotopy_map_starts_at_the_guess(robot, guess):
    z, p = guess
    inner = StrideMap(robot, spine="rigid")
    rmap = _RecordingMap(inner)
    zv, pv = inner.vector(z), p.to_vector()
    r0 = rmap(zv, pv) - zv
    h = _Homotopy(rmap, lambda zz, pp: np.array([rmap.record(zz, pp).average_speed - 3.5]), r0,
                  np.array([rmap.record(zv, pv).average_speed - 3.5]))
    assert h.parameters[-1] == "homotopy_s"
    assert np.array_equal(h(zv, np.r_[pv, 0.0]), zv)              # s = 0: the guess is the fixed point
    assert np.array_equal(h.extra(zv, np.r_[pv, 0.0]), [0.0])
    assert np.array_equal(h(zv, np.r_[pv, 1.0]), zv + r0)         # s = 1: the stride map itself              # s = 1: the stride map itself


@pytest.mark.parametrize("kwargs, match", [
    (dict(speed=0.1), "speed must be in"),
    (dict(speed=float("nan")), "speed must be in"),
    (dict(speed="fast"), "speed must be a number"),
    (dict(spine="actuated"), "spine must be one of"),
    (dict(jacobian="complex-step"), "jacobian must be"),
    (dict(jacobian="forward"), "jacobian must be"),
    (dict(free=("not_a_field",)), "not a StrideParams field"),
    (dict(free=("back_impulse_x",)), "the problem must be square"),
    (dict(fixed={"back_impulse_x": 3.0}), "also in fixed"),
    (dict(fixed={"spring": 3.0}), "fixed: 'spring' is not a StrideParams field"),
    (dict(fixed={"frequency": float("inf")}), r"fixed\['frequency'\] must be a finite number"),
    (dict(equations=("average_speed", "height")), "'height' is not one of"),
    (dict(equations={"average_speed": 4.0, "section_pitch": 0.1}), "differs from speed"),
    (dict(equations=("average_speed", "stride_time")), "needs a target"),
    (dict(tol=0.0), "tol must be"),
    (dict(fd_step=0.5), r"fd_step must be in \(0, 0.1\]"),
    (dict(perturbation=-1.0), "perturbation must be"),
    (dict(guess="walk"), "guess must be None"),
    (dict(dt=1.0), r"dt must be in"),
])
def test_bad_input_is_named(robot, kwargs, match):
    args = dict(speed=3.5)
    args.update(kwargs)
    speed = args.pop("speed")
    with pytest.raises(ValueError, match=match):
        find_periodic_stride(robot, speed, **args)


def test_bad_counts_and_robot():
    robot = flexspine.Robot.bqr3()
    with pytest.raises(TypeError, match="robot must be a flexspine.Robot"):
        find_periodic_stride("BQR3", 3.5)
    for name in ("max_iter", "n_returns"):
        with pytest.raises(ValueError, match=name):
            find_periodic_stride(robot, 3.5, **{name: 0})
    with pytest.raises(ValueError, match="homotopy_steps"):
        find_periodic_stride(robot, 3.5, homotopy_steps=-1)
    z, p = design_guess(robot, 3.5)
    bent = SectionState(*(z.to_vector() + np.eye(12)[1] * 0.1))
    with pytest.raises(ValueError, match="rigid trunk's section state has phi_S = dphi_S = 0"):
        find_periodic_stride(robot, 3.5, guess=(bent, p))


class _Steep:
    """x -> x - atan(5 (x - c)) (1 + x^2): fixed point x = c, far outside Newton's basin from -3."""
    fields = ("x",)
    parameters = ("c",)

    def __call__(self, z, p):
        return z - np.arctan(5.0 * (z - p[0])) * (1.0 + z ** 2)


def test_homotopy_reaches_a_fixed_point_that_shooting_from_the_guess_misses():
    extra = lambda z, p: np.array([p[0] - 2.0])            # noqa: E731
    with pytest.raises(PeriodicOrbitError):
        find_periodic_orbit(_Steep(), [-3.0], [2.0], free=("c",), constraints=extra, max_iter=3)
    orbit = _solve(_Steep(), np.array([-3.0]), np.array([2.0]), ("c",), extra, 1e-10, 3, 1e-6, 60, "toy")
    assert orbit.z[0] == pytest.approx(2.0, abs=1e-9) and orbit.residual_norm <= 1e-10
    with pytest.raises(PeriodicOrbitError, match="toy: shooting from the guess failed"):
        _solve(_Steep(), np.array([-3.0]), np.array([2.0]), ("c",), extra, 1e-10, 3, 1e-6, 1, "toy")
