"""Periodic bounds of BQR3 at other speeds (docs/stride.md, "What the solve finds").

2.5 m/s (Table 5 case 1), rigid trunk: the solve starts from a nearby stride (an orbit of an
earlier form of the lift piece, rounded to four decimals) and must find the orbit. (2.5 m/s is
also reached by warm starts from the 3.5 m/s orbit in 0.25 m/s steps: measured, not tested.)
"""

import numpy as np
import pytest

import flexspine
from flexspine.stride import SectionState, StrideMap, StrideParams, find_periodic_stride, stride_map

Z_NEAR = [0.2105, 0.0, 4.1356, 2.0592, -0.8091, -1.48, 3.3313, 0.0, 0.0, -0.0, -2.1435, -9.049]
P_NEAR = [0.0955, 8.2583, 80.7586, 0.1021, -9.8361, 78.9701, 5.0, 4.1356, 1.227, -0.7377, -1.48, 0.1769, 0.2962,
          0.8322, 0.8962]


@pytest.fixture(scope="module")
def robot():
    return flexspine.Robot.bqr3()


@pytest.fixture(scope="module")
def orbit(robot):
    near = SectionState.from_vector(Z_NEAR), StrideParams.from_vector(P_NEAR)
    return find_periodic_stride(robot, 2.5, spine="rigid", guess=near)


def test_rigid_orbit_at_2_5_m_s(robot, orbit):
    assert orbit.residual < 1e-9
    z1, rec = stride_map(robot, orbit.state, orbit.params, **orbit.map_options)
    m = StrideMap(robot, spine="rigid")
    assert np.max(np.abs(m.vector(z1) - m.vector(orbit.state))) < 1e-9
    assert rec.average_speed == pytest.approx(2.5, abs=1e-9)
    assert abs(rec.energy.residual) <= 1e-6 * rec.energy.scale
    assert orbit.returns.growth_rate == pytest.approx(orbit.spectral_radius, rel=0.10)
    assert orbit.spectral_radius > 1.0
    for ph in rec.phases:
        for jl in robot.limits:
            assert jl.lo <= ph.q[:, jl.index].min() and ph.q[:, jl.index].max() <= jl.hi, jl.joint
    assert not any("range" in f for f in orbit.flags)


def test_slower_bound_is_shorter(orbit):
    # the stride time stays near 0.43 s: the stride length carries the speed
    assert orbit.stride_time == pytest.approx(0.43, abs=0.03)
    assert orbit.stride_length == pytest.approx(2.5 * orbit.stride_time, rel=1e-9)
