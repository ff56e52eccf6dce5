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


# --------------------------------------------------------------------------- faster bounds
# 5.2 and 7.0 m/s (Table 5 cases 3 and 4), rigid trunk, the retract law with the lift-off
# clearance (clearance=0.002 m, lift=0.5). 5.2 m/s was found from design_guess(...,
# timing="gait_laws"), 7.0 m/s by warm starts from it (5.5, 5.95, 6.45, 6.95); the solves
# below start from those orbits rounded to four decimals.
FAST = {
    5.2: ([0.0489, 0.0, 4.3186, 2.0926, -0.8455, -1.248, 3.7799, 0.0, -0.0, -0.0, -4.8608, -12.116],
          [0.0685, 10.6942, 78.0343, 0.0754, -7.0057, 77.0404, 7.4286, 4.3186, 1.2066, -0.8293, -1.248, 0.1725,
           0.3158, 0.886, 0.9051]),
    7.0: ([0.0618, 0.0, 4.3289, 2.0972, -0.8466, -1.2339, 4.2377, 0.0, -0.0, -0.0, -6.8076, -14.2161],
          [0.0676, 12.3013, 78.0965, 0.0676, -5.2921, 77.2383, 7.4286, 4.3289, 1.2104, -0.8258, -1.2339, 0.1648,
           0.3121, 0.8868, 0.9168]),
}
CLEAR = dict(lift=0.5, clearance=0.002)


@pytest.fixture(scope="module", params=sorted(FAST))
def fast_orbit(request, robot):
    z, p = FAST[request.param]
    near = SectionState.from_vector(z), StrideParams.from_vector(p)
    return request.param, find_periodic_stride(robot, request.param, spine="rigid", guess=near, **CLEAR)


def test_fast_rigid_orbits(robot, fast_orbit):
    speed, orbit = fast_orbit
    assert orbit.residual < 1e-9
    assert orbit.map_options["clearance"] == 0.002 and orbit.map_options["lift"] == 0.5
    z1, rec = stride_map(robot, orbit.state, orbit.params, **orbit.map_options)
    m = StrideMap(robot, spine="rigid")
    assert np.max(np.abs(m.vector(z1) - m.vector(orbit.state))) < 1e-9
    assert rec.average_speed == pytest.approx(speed, abs=1e-9)
    assert abs(rec.energy.residual) <= 1e-6 * rec.energy.scale
    assert orbit.returns.growth_rate == pytest.approx(orbit.spectral_radius, rel=0.10)
    assert 10.0 < orbit.spectral_radius < 20.0
    # every joint inside the robot file's range; the motors are not: flagged, not a stride the
    # robot can run as computed
    for ph in rec.phases:
        for jl in robot.limits:
            assert jl.lo <= ph.q[:, jl.index].min() and ph.q[:, jl.index].max() <= jl.hi, jl.joint
    assert not any("range" in f for f in orbit.flags)
    assert any("envelope" in f for f in orbit.flags)
    assert all(st.friction.mu < robot.limits.mu for st in rec.stances)
    # the stride time stays near 0.44 s: the stride length carries the speed
    assert orbit.stride_time == pytest.approx(0.44, abs=0.01)


def test_clearance_lifts_the_front_toes(robot):
    # on the 5.2 m/s orbit's parameters: 5 ms after the front lift-off the front toes are
    # higher with the clearance rule than with the tuck at lift x the swing time
    z, p = FAST[5.2]
    heights = []
    for clearance in (None, 0.002):
        _, rec = stride_map(robot, SectionState.from_vector(z), StrideParams.from_vector(p), spine="rigid",
                            swing="retract", half_wave=True, lift=0.5, clearance=clearance)
        ph = rec.phases[3]
        h = np.asarray(robot.toe_positions(ph.q))[:, :2, 1].min(axis=1)
        heights.append(float(np.interp(0.005, ph.t - ph.t[0], h)))
    assert heights[1] > 0.005 > 3.0 * heights[0]


def test_tuck_time_bounds_the_overshoot():
    # the knee cubic with the rule's tuck time overshoots its lift-off angle by the delta
    # that lengthens the leg by the clearance (dense sampling of the Hermite cubic)
    from flexspine.stride.map import _hermite, _tuck_time

    l1 = l2 = 0.42
    a, w, tuck, c = 0.86, -15.0, 2.08, 0.002
    tau = _tuck_time(a, w, tuck, c, (l1, l2))
    t = np.linspace(0.0, tau, 20001)
    q = np.array([_hermite(np.array([0.0, tau]), np.array([a, tuck]), np.array([w, 0.0]), s)[0] for s in t])
    length = np.sqrt(l1 * l1 + l2 * l2 + 2 * l1 * l2 * np.cos(a))
    delta = c * length / (l1 * l2 * np.sin(a))
    assert a - q.min() == pytest.approx(delta, rel=1e-6)
    assert _tuck_time(a, -w, tuck, c, (l1, l2)) == np.inf      # a knee already tucking: no limit


def test_clearance_is_checked(robot):
    z, p = FAST[5.2]
    for bad in (0.0, 1.0, True, "x"):
        with pytest.raises(ValueError, match="clearance"):
            stride_map(robot, SectionState.from_vector(z), StrideParams.from_vector(p), spine="rigid",
                       swing="retract", clearance=bad)
    with pytest.raises(ValueError, match="retract"):
        stride_map(robot, SectionState.from_vector(z), StrideParams.from_vector(p), spine="rigid", clearance=0.002)


def test_gait_law_guess(robot):
    from flexspine.gait import gait_laws
    from flexspine.stride import design_guess

    laws = gait_laws(5.2)
    z, p = design_guess(robot, 5.2, swing="retract", timing="gait_laws")
    stance = min(laws.T_TO, 0.35 / 5.2)
    flight = 0.5 / laws.f - stance
    assert p.back_duration == pytest.approx(stance, rel=1e-12) and p.front_duration == p.back_duration
    # each stance carries the weight over half a stride of the gait laws
    assert p.back_impulse_y == pytest.approx(robot.total_mass * robot.g / (2.0 * laws.f), rel=1e-12)
    assert z.dphi_B == pytest.approx(0.2 / flight, rel=1e-12)
    assert design_guess(robot, 5.2, swing="retract") != (z, p)
    with pytest.raises(ValueError, match="timing"):
        design_guess(robot, 5.2, swing="retract", timing="paper")
    with pytest.raises(ValueError, match="timing"):
        design_guess(robot, 5.2, swing="hermite", timing="gait_laws")


# passive spine at eq. 21's k_s, 4.0 m/s, with the lift-off clearance: found by warm starts in
# speed (3.5, 3.7, 4.0) from the 3.5 m/s passive orbit; the solve starts from it rounded
Z_PASSIVE_4 = [0.1881, 0.2031, 4.2908, 1.841, -0.799, -1.4222, 3.6424, 0.5129, 0.365, -0.0, -3.989, -10.5593]
P_PASSIVE_4 = [0.1216, 8.9728, 79.2226, 0.0959, -8.6763, 79.8428, 5.0, 4.2917, 0.9956, -0.7534, -1.4222, 0.1731,
               0.2589, 0.8454, 0.8539]


def test_passive_orbit_at_4_m_s(robot):
    from flexspine.gait import gait_laws
    from flexspine.paper.spine import spine_stiffness

    laws = gait_laws(4.0)
    springy = robot.replace(k_s=spine_stiffness(laws.f, laws.beta, robot))
    assert springy.k_s == pytest.approx(295.8, abs=0.1)
    near = SectionState.from_vector(Z_PASSIVE_4), StrideParams.from_vector(P_PASSIVE_4)
    orbit = find_periodic_stride(springy, 4.0, spine="passive", guess=near, **CLEAR)
    assert orbit.residual < 1e-9
    z1, rec = stride_map(springy, orbit.state, orbit.params, **orbit.map_options)
    assert np.max(np.abs(z1.to_vector() - orbit.state.to_vector())) < 1e-9
    assert rec.average_speed == pytest.approx(4.0, abs=1e-9)
    assert abs(rec.energy.residual) <= 1e-6 * rec.energy.scale
    # the spine arrives extended, as at 3.5 m/s; the spring's energy is re-stored by the stride
    assert 0.15 < orbit.phi_s0 < 0.25
    assert orbit.spring_restored == pytest.approx(orbit.spring_energy, abs=1e-6)
    assert orbit.spectral_radius > 1.0
    assert not any("range" in f for f in orbit.flags)
    assert any("envelope" in f for f in orbit.flags)


# passive spine at eq. 21's k_s, 2.5 m/s (Table 5 case 1), with the lift-off clearance: found by
# warm starts in speed down from 3.7 m/s (3.5, 3.2, 3.0, 2.7, 2.5); the solve starts from it rounded
Z_PASSIVE_25 = [0.2996, 0.0183, 3.9586, 1.871, -0.8541, -1.5013, 3.1438, 0.9325, -0.0, 0.0, -2.2615, -8.6912]
P_PASSIVE_25 = [0.1078, 8.1739, 79.955, 0.0962, -9.2591, 79.9354, 5.0, 3.9586, 1.0321, -0.8604, -1.5013, 0.1693,
                0.2812, 0.8389, 0.9897]


def test_passive_orbit_at_2_5_m_s(robot):
    from flexspine.gait import gait_laws
    from flexspine.paper.spine import spine_stiffness

    laws = gait_laws(2.5)
    springy = robot.replace(k_s=spine_stiffness(laws.f, laws.beta, robot))
    assert springy.k_s == pytest.approx(131.4, abs=0.1)
    near = SectionState.from_vector(Z_PASSIVE_25), StrideParams.from_vector(P_PASSIVE_25)
    orbit = find_periodic_stride(springy, 2.5, spine="passive", guess=near, **CLEAR)
    assert orbit.residual < 1e-9
    z1, rec = stride_map(springy, orbit.state, orbit.params, **orbit.map_options)
    assert np.max(np.abs(z1.to_vector() - orbit.state.to_vector())) < 1e-9
    assert rec.average_speed == pytest.approx(2.5, abs=1e-9)
    assert abs(rec.energy.residual) <= 1e-6 * rec.energy.scale
    assert 0.0 < orbit.phi_s0 < 0.05          # extended, by about a degree
    assert orbit.spring_restored == pytest.approx(orbit.spring_energy, abs=1e-6)
    assert orbit.spectral_radius > 1.0
    assert not any("range" in f for f in orbit.flags)
    # only the knees are past their motors (their no-load speed): the hips stay inside
    assert orbit.flags and all(f.startswith("a_k") for f in orbit.flags)
