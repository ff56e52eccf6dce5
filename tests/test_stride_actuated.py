"""A periodic bound of BQR3 with an actuated spine (docs/stride.md, "What the solve finds").

The spine follows ``phi_S(t) = 0.05 cos(2 pi t / T - pi / 2)`` rad in stride time with T =
0.4344 s (the rigid orbit's stride time): it repeats only if the stride lasts T, so the solve
adds ``stride_time = T`` and frees ``back_impulse_y``. The solve starts from that orbit rounded
to four decimals (found by ``find_periodic_stride(Robot.bqr3(), 3.5, spine=law, guess=rigid
orbit)``); everything asserted is measured on the returned orbit.
"""

import math

import numpy as np
import pytest

import flexspine
from flexspine.constraints import JointTrajectory
from flexspine.stride import SectionState, StrideMap, StrideParams, find_periodic_stride, stride_map

T = 0.4344
Z_NEAR = [0.0919, 0.0, 4.3792, 2.0828, -0.8893, -1.2419, 3.4553, 0.7232, 0.0, -0.0, -2.6665, -10.6411]
P_NEAR = [0.0934, 10.2497, 79.6309, 0.1072, -7.9816, 79.2458, 5.0, 4.3792, 1.1999, -0.8948, -1.2419, 0.1846, 0.2929,
          0.8829, 0.8991]


@pytest.fixture(scope="module")
def robot():
    return flexspine.Robot.bqr3()


@pytest.fixture(scope="module")
def law():
    return JointTrajectory.harmonic("phi_S", offset=0.0, amplitude=0.05, omega=2.0 * math.pi / T, phase=-math.pi / 2)


@pytest.fixture(scope="module")
def orbit(robot, law):
    near = SectionState.from_vector(Z_NEAR), StrideParams.from_vector(P_NEAR)
    return find_periodic_stride(robot, 3.5, spine=law, guess=near)


def test_actuated_orbit_is_periodic_with_its_law(robot, law, orbit):
    assert orbit.spine == "actuated" and orbit.spine_law is law
    assert orbit.residual < 1e-9
    assert orbit.free == ("back_impulse_x", "front_impulse_y", "back_impulse_y")
    assert orbit.equations["stride_time"] == pytest.approx(T, abs=1e-15)
    z1, rec = stride_map(robot, orbit.state, orbit.params, **orbit.map_options)
    assert rec.stride_time == pytest.approx(T, abs=1e-9)
    # the whole section state returns, the spine's angle and rate included (the law's at 0 and T)
    assert np.max(np.abs(z1.to_vector() - orbit.state.to_vector())) < 1e-9
    assert orbit.state.phi_S == pytest.approx(0.0, abs=1e-15)
    assert orbit.state.dphi_S == pytest.approx(0.05 * 2.0 * math.pi / T, rel=1e-12)
    assert len(StrideMap(robot, spine=law).fields) == 10


def test_actuated_orbit_books_the_spine_actuator(orbit):
    book = orbit.record.energy
    assert abs(book.residual) <= 1e-6 * book.scale
    assert book.actuator_work[-1] != 0.0                     # the spine actuator works
    assert 0.0 < orbit.record.torque_usage[-1] < 1.0         # inside the spine motor's envelope
    # no motor or range flag; the pinned front touch-down's impulse asks mu = 0.851 > 0.8
    assert all("touch-down impulse needs mu" in f for f in orbit.flags)
    assert orbit.returns.growth_rate == pytest.approx(orbit.spectral_radius, rel=0.10)


def test_actuated_spine_needs_a_harmonic_law_on_phi_s(robot):
    with pytest.raises(ValueError, match="harmonic JointTrajectory on phi_S"):
        find_periodic_stride(robot, 3.5, spine=JointTrajectory.table("phi_S", [0.0, 1.0], [0.0, 0.1], [0.0, 0.0]))
    with pytest.raises(ValueError, match="harmonic JointTrajectory on phi_S"):
        find_periodic_stride(robot, 3.5, spine=JointTrajectory.harmonic("a_hFL", amplitude=0.1, omega=1.0))
