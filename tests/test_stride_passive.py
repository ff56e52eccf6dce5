"""A periodic bound of BQR3 with the passive spine at eq. 21's k_s (docs/stride.md, "What the
solve finds").

The solve starts from the orbit's section state and parameters rounded to four decimals (found
by ``find_periodic_stride(Robot.bqr3().replace(k_s=k_s_21), 3.5, spine="passive", guess=...)``
from the first passive orbit of the k_s = 233 N m/rad spring, and printed with
``np.round(..., 4)``); the solve must find the orbit again. Everything asserted is measured on
the returned orbit.
"""

import numpy as np
import pytest

import flexspine
from flexspine.gait import gait_laws
from flexspine.paper.spine import spine_stiffness
from flexspine.stride import SectionState, StrideMap, StrideParams, find_periodic_stride, stride_map

Z_NEAR = [0.1044, 0.2674, 4.1495, 1.9051, -0.7702, -1.3934, 3.0188, 1.5395, 0.0, -0.0, -2.8672, -10.0415]
P_NEAR = [0.0995, 8.9929, 79.4321, 0.0969, -8.9865, 79.6247, 5.0, 4.1495, 1.0421, -0.7582, -1.3934, 0.1702, 0.2839,
          0.8631, 0.9096]


@pytest.fixture(scope="module")
def robot():
    bqr3 = flexspine.Robot.bqr3()
    laws = gait_laws(3.5)
    return bqr3.replace(k_s=spine_stiffness(laws.f, laws.beta, bqr3))


@pytest.fixture(scope="module")
def orbit(robot):
    near = SectionState.from_vector(Z_NEAR), StrideParams.from_vector(P_NEAR)
    return find_periodic_stride(robot, 3.5, spine="passive", guess=near)


def test_eq21_spring(robot):
    assert robot.k_s == pytest.approx(233.27, abs=0.01)


def test_passive_orbit_is_periodic_by_resimulation(robot, orbit):
    assert orbit.residual < 1e-9 and orbit.spine == "passive"
    z1, rec = stride_map(robot, orbit.state, orbit.params, **orbit.map_options)
    m = StrideMap(robot, spine="passive")
    assert len(m.fields) == 12
    assert np.max(np.abs(m.vector(z1) - m.vector(orbit.state))) < 1e-9
    assert rec.average_speed == pytest.approx(3.5, abs=1e-9)


def test_the_spring_is_restored_by_the_stride(robot, orbit):
    # the spine arrives extended (phi_s0 > 0), outside the paper's flexed range -5 .. -55 deg
    assert orbit.phi_s0 == orbit.state.phi_S and 0.1 < orbit.phi_s0 < 0.5
    assert orbit.spring_energy == pytest.approx(0.5 * robot.k_s * orbit.phi_s0 ** 2, rel=1e-12)
    assert orbit.spring_restored == pytest.approx(orbit.spring_energy, abs=1e-8)
    assert orbit.spring_peak > orbit.spring_energy
    book = orbit.record.energy
    assert abs(book.residual) <= 1e-6 * book.scale


def test_passive_orbit_multipliers_and_growth(orbit):
    assert not orbit.stable and orbit.spectral_radius > 1.0
    assert orbit.returns.growth_rate == pytest.approx(orbit.spectral_radius, rel=0.10)


def test_passive_orbit_stays_in_the_joint_ranges_but_is_flagged_for_its_motors(robot, orbit):
    """Feasible (no wrong footfall, toe below the ground, pull, knee past straight: the map raises on
    those) and inside every joint range; the back hips pass their motor's no-load speed, so the
    record flags it: not a stride the robot can run as computed."""
    assert not any("range" in f for f in orbit.flags)
    assert any("a_hB" in f and "envelope" in f for f in orbit.flags)
    for ph in orbit.record.phases:
        for jl in robot.limits:
            assert jl.lo <= ph.q[:, jl.index].min() and ph.q[:, jl.index].max() <= jl.hi, jl.joint
