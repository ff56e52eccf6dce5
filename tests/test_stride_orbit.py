"""A periodic bound of the full BQR3 model (docs/stride.md, "What the solve finds").

The solve starts from the section state and parameters of the default solve's orbit rounded
to four decimals (``find_periodic_stride(Robot.bqr3(), 3.5)``, printed with
``np.round(orbit.state.to_vector(), 4)`` and ``np.round(orbit.params.to_vector(), 4)``): a
point off the orbit (|r| ~ 1e-3), from which the minimum-norm search and the square Newton
solve must find an orbit again. Everything asserted is measured on the returned orbit: its
residual, its periodicity by re-simulation, its multipliers against central differences of
another step, the growth of a perturbation over 20 strides, the energy book, its feasibility
and joint ranges, its dependence on dt.
"""

import math

import numpy as np
import pytest

import flexspine
from flexspine.constraints import JointTrajectory
from flexspine.numerics.periodic import PeriodicOrbitError
from flexspine.stride import SectionState, StrideMap, StrideParams, find_periodic_stride, stride_map

Z_NEAR = [0.0802, 0.0, 4.3856, 2.0783, -0.8872, -1.2233, 3.8444, 0.0, 0.0, 0.0, -2.8592, -10.9494]
P_NEAR = [0.0933, 10.4215, 79.6241, 0.1067, -7.8893, 79.0679, 5.0, 4.3856, 1.1964, -0.8724, -1.2233, 0.1845,
          0.2935, 0.8819, 0.8993]


@pytest.fixture(scope="module")
def robot():
    return flexspine.Robot.bqr3()


@pytest.fixture(scope="module")
def near():
    return SectionState.from_vector(Z_NEAR), StrideParams.from_vector(P_NEAR)


@pytest.fixture(scope="module")
def orbit(robot, near):
    return find_periodic_stride(robot, 3.5, spine="rigid", guess=near)


def test_the_guess_is_not_an_orbit(robot, near):
    z, p = near
    m = StrideMap(robot, spine="rigid", swing="retract", half_wave=True)
    r = m(m.vector(z), p.to_vector()) - m.vector(z)
    assert np.linalg.norm(r) > 1e-4          # the solve has work to do


def test_orbit_residual_and_periodicity_by_resimulation(robot, orbit):
    assert orbit.residual < 1e-9 and orbit.method == "minimum_norm"
    assert orbit.search is not None and orbit.search.residual_norm <= 1e-7
    assert orbit.orbit.residual_norm < 1e-9          # the square problem, by Newton
    assert orbit.free == ("back_impulse_x", "front_impulse_y")
    z1, rec = stride_map(robot, orbit.state, orbit.params, **orbit.map_options)
    m = StrideMap(robot, spine="rigid")
    assert np.max(np.abs(m.vector(z1) - m.vector(orbit.state))) < 1e-9
    assert rec.average_speed == pytest.approx(3.5, abs=1e-9)
    assert orbit.state.phi_B == pytest.approx(orbit.equations["section_pitch"], abs=1e-9)


def test_orbit_is_feasible_and_inside_the_robot_files_ranges(robot, orbit):
    rec = orbit.record
    lim = robot.limits
    for ph in rec.phases:
        for jl in lim:
            col = ph.q[:, jl.index]
            assert jl.lo <= col.min() and col.max() <= jl.hi, jl.joint       # back knee in [-2.793, 0]
        assert np.asarray(robot.joint_positions(ph.q))[:, :, 1].min() > 0.0
    assert not any("range" in f for f in orbit.flags)
    for imp in rec.impacts:
        assert imp.toe_impulse[1] > 1.0                 # the ground pushes at both touch-downs
        assert imp.toe_work < 0.0
    assert [ph.name for ph in rec.phases] == ["back_stance", "flight_a", "front_stance", "flight_b"]
    assert all(ph.duration > 0.02 for ph in rec.phases)   # two real flights
    for st in rec.stances:
        assert st.friction.mu < lim.mu


def test_energy_book_closes(orbit):
    book = orbit.record.energy
    assert abs(book.residual) <= 1e-6 * book.scale        # measured -2.5e-6 J of 529 J
    assert book.E_end == pytest.approx(book.E_start, abs=1e-6 * book.scale)   # periodic: same energy
    # the actuators pay for the impacts
    assert float(np.sum(book.actuator_work)) + book.impact_servo_work == pytest.approx(-book.impact_loss,
                                                                                        abs=1e-6 * book.scale)


def test_multipliers_against_central_differences_of_another_step(robot, orbit):
    m = StrideMap(robot, **orbit.map_options)
    z = m.vector(orbit.state)
    p = orbit.params.to_vector()
    h = 1e-5
    cols = []
    for j in range(len(z)):
        e = np.zeros(len(z))
        e[j] = h * max(1.0, abs(z[j]))
        cols.append((m(z + e, p) - m(z - e, p)) / (2.0 * e[j]))
    lam = np.linalg.eigvals(np.column_stack(cols))
    big = lam[np.argmax(np.abs(lam))]
    assert abs(big - orbit.multipliers[0]) <= 1e-4 * abs(big)
    assert orbit.spectral_radius > 1.0 and not orbit.stable        # open loop: unstable
    # the moduli of the four largest agree
    assert np.sort(np.abs(lam))[::-1][:4] == pytest.approx(np.abs(orbit.multipliers[:4]), rel=1e-3, abs=1e-5)


def test_perturbation_grows_like_the_largest_multiplier(orbit):
    ret = orbit.returns
    assert ret.returns == 20 and ret.stopped is None
    assert ret.growth_rate == pytest.approx(orbit.spectral_radius, rel=0.10)


def test_orbit_unchanged_when_dt_is_halved(robot, orbit):
    eqs = {"average_speed": 3.5, "section_pitch": orbit.equations["section_pitch"]}
    fine = find_periodic_stride(robot, 3.5, spine="rigid", guess=orbit, dt=orbit.dt / 2, method="homotopy",
                                homotopy_steps=0, equations=eqs, n_returns=1)
    assert fine.residual < 1e-9
    assert np.max(np.abs(fine.state.to_vector() - orbit.state.to_vector())) < 1e-6
    assert np.max(np.abs(fine.params.to_vector() - orbit.params.to_vector())) < 1e-6 * 80.0   # impulses ~80 N s


def test_rigid_stride_equals_the_spine_locked_stride(robot, orbit):
    """The spine held at 0 by an actuated law (a row on phi_S like the lock) is the rigid stride."""
    opts = dict(orbit.map_options)
    opts.pop("spine")
    z1, rec = stride_map(robot, orbit.state, orbit.params, spine="rigid", **opts)
    held = JointTrajectory.harmonic("phi_S", amplitude=0.0, omega=0.0)
    z2, rec2 = stride_map(robot, orbit.state, orbit.params, spine=held, **opts)
    assert np.max(np.abs(z1.to_vector() - z2.to_vector())) <= 1e-9
    assert rec2.stride_time == pytest.approx(rec.stride_time, abs=1e-9)
    assert rec2.energy.positive_work == pytest.approx(rec.energy.positive_work, rel=1e-9)


def test_phi_s0_and_spring_of_a_rigid_trunk(orbit):
    assert orbit.phi_s0 == 0.0 and orbit.spring_energy == 0.0 and orbit.spring_restored == 0.0


def test_a_solve_that_cannot_converge_says_so(robot, near):
    with pytest.raises(PeriodicOrbitError, match="max_iter = 1"):
        find_periodic_stride(robot, 3.5, guess=(near[0], near[1].replace(back_impulse_x=10.6)), max_iter=1)


@pytest.mark.parametrize("kwargs, match", [
    (dict(method="shooting"), "method must be one of"),
    (dict(swing="pd"), "swing must be one of"),
    (dict(retraction=3.0), "retraction must be a number in"),
    (dict(lift=0.0), "lift must be a number in"),
    (dict(half_wave="yes"), "half_wave must be True or False"),
    (dict(free=("frequency", "back_impulse_x")), "'frequency' is not used with half_wave=True"),
    (dict(search_free=("frequency",)), "'frequency' is not used with half_wave=True"),
    (dict(update="secant"), "update must be"),
])
def test_bad_options_are_named(robot, kwargs, match):
    if "free" in kwargs:
        kwargs = dict(kwargs, equations=("average_speed", "section_pitch"))
    with pytest.raises(ValueError, match=match):
        find_periodic_stride(robot, 3.5, **kwargs)


def test_bad_map_options_are_named(robot, near):
    z, p = near
    for kwargs, match in ((dict(swing="pd"), "swing must be one of"), (dict(retraction=-1.0), "retraction"),
                          (dict(lift=2.0), "lift must be"), (dict(half_wave=1), "half_wave must be")):
        with pytest.raises(ValueError, match=match):
            stride_map(robot, z, p, spine="rigid", **kwargs)
        with pytest.raises(ValueError, match=match):
            StrideMap(robot, spine="rigid", **kwargs)


def test_hermite_law_is_the_default_of_the_map(robot):
    """The map's defaults are the hermite law (retraction and lift are not used by it)."""
    z = SectionState(0.0, 0.0, 3.4907, 2.4435, -0.0724, -1.4564, 0.0, 0.0, 0.0, 0.0, 2.7466, -11.286)
    p = StrideParams(0.1714, 51.9702, 160.3628, 0.074, -15.724, 88.707, 2.2686, 4.312, 1.725, -0.0724, -1.4564,
                     0.31, 0.397, 1.027, 0.951)
    a1, a = stride_map(robot, z, p, spine="rigid")
    b1, b = stride_map(robot, z, p, spine="rigid", swing="hermite", retraction=0.5, lift=0.3, half_wave=False)
    assert a1 == b1 and a.stride_time == b.stride_time and math.isfinite(a.stride_time)
