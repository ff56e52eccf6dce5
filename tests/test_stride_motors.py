"""The motor-aware swing and which motor limit a stride exceeds (docs/stride.md, "The motor-aware swing").

The 5.2 m/s rigid bound of the lift-off clearance (Table 5 case 3) drives the tucking knees
at 58-91 rad/s (their no-load speed is 13.81 rad/s) and the hips to 3-16x their envelope in
the flights. The motor-aware swing (``motor_margin``) brakes and moves the swinging joints
inside the motors; its periodic bound at 5.2 m/s (found from the clearance orbit; the solve
below starts from it rounded to four decimals) keeps every flight inside every motor, and
what is left beyond them is the stances' (the knees' extension rate at the lift-offs).
"""

import math

import numpy as np
import pytest

import flexspine
from flexspine.stride import SectionState, StrideParams, find_periodic_stride, stride_map
from flexspine.stride.map import MOTOR_MARGIN_RANGE, _brake_then_move, _hermite, _SwingMotors
from flexspine.stride.motors import binding_limit, motor_exceedances
from flexspine.stride.record import ACTUATORS

# the clearance law's 5.2 m/s orbit rounded (tests/test_stride_speeds.py)
Z_CLEAR = [0.0489, 0.0, 4.3186, 2.0926, -0.8455, -1.248, 3.7799, 0.0, -0.0, -0.0, -4.8608, -12.116]
P_CLEAR = [0.0685, 10.6942, 78.0343, 0.0754, -7.0057, 77.0404, 7.4286, 4.3186, 1.2066, -0.8293, -1.248, 0.1725,
           0.3158, 0.886, 0.9051]
# the motor-aware swing's 5.2 m/s orbit (motor_margin=0.9, lift=0.5) rounded
Z_MOTOR = [0.0832, 0.0, 4.253, 2.1052, -0.8586, -1.2615, 3.6745, 0.0, 0.0, 0.0, -4.6984, -12.1719]
P_MOTOR = [0.0569, 11.4418, 78.3907, 0.0756, -5.9715, 77.2147, 7.4286, 4.253, 1.218, -0.8644, -1.2615, 0.1676,
           0.3076, 0.8872, 0.9096]
MOTOR = dict(lift=0.5, motor_margin=0.9)


@pytest.fixture(scope="module")
def robot():
    return flexspine.Robot.bqr3()


def _flight_usage(robot, rec):
    """The largest envelope usage of each leg motor over the two flights (computed here from the record)."""
    out = np.zeros(8)
    for ph in rec.phases:
        if not ph.name.startswith("flight"):
            continue
        for k, name in enumerate(ACTUATORS[:8]):
            motor = robot.limits[name].motor
            out[k] = max(out[k], float(np.max(motor.usage(ph.torques[:, k], ph.qd[:, 4 + k]))))
    return out


def _table_extremes(table):
    """Largest |rate| and |acceleration| of a Hermite table, sampled densely (independent of its closed forms)."""
    t, y, yd = (np.array(v) for v in table)
    s = np.linspace(t[0], t[-1], 40001)
    vals = np.array([_hermite(t, y, yd, x) for x in s])
    acc = np.gradient(vals[:, 1], s)
    return vals, np.max(np.abs(vals[:, 1])), np.max(np.abs(acc[5:-5]))


def test_brake_then_move_respects_its_bounds():
    # a knee extending at 20 rad/s at the lift-off, tucked by 1.3 rad: brake at alpha, then move at most at speed
    speed, alpha = 12.0, 3000.0
    a, w, end = -0.9, 20.0, -2.2
    table = _brake_then_move(a, w, end, abs(w) / alpha, speed, alpha)
    vals, _, acc = _table_extremes(table)
    t_brake = table[0][1]
    after = np.linspace(table[0][0], table[0][-1], 40001) >= t_brake
    assert np.max(np.abs(vals[after, 1])) <= speed * (1 + 1e-9)
    assert acc <= alpha * (1 + 1e-3)
    assert vals[-1, 0] == pytest.approx(end, abs=1e-12) and vals[-1, 1] == pytest.approx(0.0, abs=1e-12)
    # the overshoot of the brake is the parabola's w^2 / (2 alpha)
    assert np.max(vals[:, 0]) - a == pytest.approx(w * w / (2 * alpha), rel=1e-6)
    # moving toward the end slower than the bound: one cubic inside both bounds
    table = _brake_then_move(0.0, 2.0, 1.0, 0.0, speed, alpha)
    vals, rate, acc = _table_extremes(table)
    assert len(table[0]) == 2 and rate <= speed * (1 + 1e-6) and acc <= alpha


def test_swing_motors_accelerations(robot):
    sm = _SwingMotors(robot, 0.9)
    d = robot.to_dict()
    alpha_h, alpha_k = sm.accelerations(math.pi / 2)
    Ik = d["J2"] + d["m2"] * d["c2"] ** 2
    knee = robot.limits["a_kFL"].motor.peak_torque
    hip = robot.limits["a_hFL"].motor.peak_torque
    assert alpha_k == pytest.approx(0.9 * min(knee / Ik, hip / (2 * (d["J2"] + d["m2"] * d["c2"] ** 2))), rel=1e-12)
    Ih = d["J1"] + d["m1"] * d["c1"] ** 2 + d["J2"] + d["m2"] * (d["l1"] ** 2 + d["c2"] ** 2)
    assert alpha_h == pytest.approx(0.9 * hip / (2 * Ih), rel=1e-12)
    assert sm.knee_speed == pytest.approx(0.9 * robot.limits["a_kFL"].motor.no_load_speed, rel=1e-15)


def test_motor_aware_swing_keeps_the_flights_inside_the_motors(robot):
    z, p = SectionState.from_vector(Z_CLEAR), StrideParams.from_vector(P_CLEAR)
    opts = dict(spine="rigid", swing="retract", half_wave=True, lift=0.5)
    _, clear = stride_map(robot, z, p, clearance=0.002, **opts)
    _, motor = stride_map(robot, z, p, motor_margin=0.9, **opts)
    assert np.all(_flight_usage(robot, clear)[1::2] > 1.0)          # the clearance's tuck: knees past no-load
    assert np.all(_flight_usage(robot, motor) <= 1.0)               # every flight inside every motor
    worst = motor_exceedances(robot, clear)[0]
    assert worst.kind == "speed" and worst.phase.startswith("flight") and worst.speed_share > 3.0
    assert all(e.phase.endswith("stance") for e in motor_exceedances(robot, motor))
    assert binding_limit(robot, clear).startswith(worst.actuator + " drives at")


def test_motor_aware_orbit_at_5_2_m_s(robot):
    near = SectionState.from_vector(Z_MOTOR), StrideParams.from_vector(P_MOTOR)
    orbit = find_periodic_stride(robot, 5.2, spine="rigid", guess=near, n_returns=5, **MOTOR)
    assert orbit.residual < 1e-9
    assert orbit.map_options["motor_margin"] == 0.9 and "clearance" not in orbit.map_options
    z1, rec = stride_map(robot, orbit.state, orbit.params, **orbit.map_options)
    assert rec.average_speed == pytest.approx(5.2, abs=1e-9)
    assert abs(rec.energy.residual) <= 1e-6 * rec.energy.scale
    assert 10.0 < orbit.spectral_radius < 20.0
    assert orbit.returns.growth_rate == pytest.approx(orbit.spectral_radius, rel=0.10)
    # a third of the clearance orbit's cost of transport (0.899), and the flights inside the motors
    assert orbit.cost_of_transport < 0.35
    assert np.all(_flight_usage(robot, rec) <= 1.0)
    # still flagged: the stances' knees (their extension rate at the lift-offs; the knee torque in the stance)
    found = motor_exceedances(robot, rec)
    assert orbit.flags and found and all(e.actuator.startswith("a_k") and e.phase.endswith("stance") for e in found)
    assert max(e.speed_share for e in found if e.kind == "speed") < 1.1


def test_motor_margin_is_checked(robot):
    z, p = SectionState.from_vector(Z_CLEAR), StrideParams.from_vector(P_CLEAR)
    for bad in (0.0, 1.5, True, "x", MOTOR_MARGIN_RANGE[0] / 2):
        with pytest.raises(ValueError, match="motor_margin"):
            stride_map(robot, z, p, spine="rigid", swing="retract", motor_margin=bad)
    with pytest.raises(ValueError, match="retract"):
        stride_map(robot, z, p, spine="rigid", motor_margin=0.9)
    with pytest.raises(ValueError, match="motors"):
        stride_map(robot.replace(limits=None), z, p, spine="rigid", swing="retract", motor_margin=0.9)
    with pytest.raises(ValueError, match="exact"):
        find_periodic_stride(robot, 5.2, guess=(z, p), jacobian="exact", **MOTOR)


def test_section_marks_the_fast_rigid_bound_beyond_the_motors(robot):
    """reproduce's section at 5.2 m/s: the clearance orbit, then the motor-aware one from it; beyond the
    motors (a stance knee), so "infeasible" with the limit that binds, its numbers beside it."""
    from flexspine.studies.stride_section import stride_section

    near = SectionState.from_vector(Z_CLEAR), StrideParams.from_vector(P_CLEAR)
    lines, rows = stride_section(robot, [5.2], spines=("rigid", "actuated"), guesses={"rigid": near}, motor_starts={})
    rigid, actuated = rows
    assert rigid["spine"] == "rigid" and rigid["status"] == "infeasible"
    assert rigid["reason"].startswith("periodic, but beyond the robot's limits: a_k")
    assert rigid["residual"] < 1e-9 and rigid["cost_of_transport"] < 0.35     # the motor-aware orbit's
    assert actuated["status"] == "infeasible" and actuated["reason"].startswith("not solved")
    assert "- 5.2 m/s: rigid trunk: no stride the robot can run: periodic" in lines[1]


# the passive spine at eq. 21's k_s, 2.5 m/s (Table 5 case 1), with the motor-aware swing: found from
# the clearance law's passive orbit (tests/test_stride_speeds.py) with motor_margin=0.9; rounded here
Z_PASSIVE_25 = [0.2534, 0.1366, 3.9664, 1.8443, -0.812, -1.5054, 2.7777, 1.2629, 0.0, 0.0, -2.0197, -8.5213]
P_PASSIVE_25 = [0.1004, 8.3645, 80.0008, 0.0899, -9.0176, 79.9725, 5.0, 3.9664, 1.011, -0.8149, -1.5054, 0.1671,
                0.2825, 0.8333, 0.9829]


def test_passive_orbit_inside_the_motors_at_2_5_m_s(robot):
    from flexspine.stride.family import k_s_law

    springy = robot.replace(k_s=k_s_law(robot, 2.5))
    assert springy.k_s == pytest.approx(131.4, abs=0.1)
    near = SectionState.from_vector(Z_PASSIVE_25), StrideParams.from_vector(P_PASSIVE_25)
    orbit = find_periodic_stride(springy, 2.5, spine="passive", guess=near, n_returns=5, **MOTOR)
    assert orbit.residual < 1e-9
    z1, rec = stride_map(springy, orbit.state, orbit.params, **orbit.map_options)
    assert np.max(np.abs(z1.to_vector() - orbit.state.to_vector())) < 1e-9
    assert rec.average_speed == pytest.approx(2.5, abs=1e-9)
    assert abs(rec.energy.residual) <= 1e-6 * rec.energy.scale
    assert orbit.spring_restored == pytest.approx(orbit.spring_energy, abs=1e-6)
    # inside every limit of the robot file: no flag (the touch-down impulses inside the friction cone
    # too), and every leg motor inside its envelope over the whole stride (computed here from the
    # record), every joint inside its range
    assert orbit.flags == ()
    assert all(im.friction_ratio < robot.limits.mu for im in rec.impacts)
    for ph in rec.phases:
        for k, name in enumerate(ACTUATORS[:8]):
            assert np.all(robot.limits[name].motor.usage(ph.torques[:, k], ph.qd[:, 4 + k]) <= 1.0), name
        for jl in robot.limits:
            assert jl.lo <= ph.q[:, jl.index].min() and ph.q[:, jl.index].max() <= jl.hi, jl.joint
    assert all(st.friction.mu < robot.limits.mu for st in rec.stances)
    # the spine arrives extended (about +8 deg), outside the paper's -55 .. -5 deg
    assert 0.10 < orbit.phi_s0 < 0.18
    assert orbit.spectral_radius > 1.0
    assert orbit.returns.growth_rate == pytest.approx(orbit.spectral_radius, rel=0.10)


def test_rigid_orbit_inside_the_motors_at_5_2_m_s(robot):
    """The 5.2 m/s rigid bound inside every motor and range (Table 5 case 3), flagged only for its
    touch-down impulses, which ask more friction than BQR3's ground has: the motor-aware swing with eight
    parameters set by a Nelder-Mead search on the largest motor usage (docs/stride.md); the solve starts
    from it rounded to six decimals (the front toe clears the ground by only ~13 um in flight B, so
    coarser rounding puts it back on the ground)."""
    from flexspine.studies.stride_section import MOTOR_STARTS

    z, p = MOTOR_STARTS[5.2]
    orbit = find_periodic_stride(robot, 5.2, spine="rigid", guess=(SectionState.from_vector(z),
                                                                   StrideParams.from_vector(p)), n_returns=5, **MOTOR)
    assert orbit.residual < 1e-9
    z1, rec = stride_map(robot, orbit.state, orbit.params, **orbit.map_options)
    assert rec.average_speed == pytest.approx(5.2, abs=1e-9)
    assert abs(rec.energy.residual) <= 1e-6 * rec.energy.scale
    # inside every motor and range; its pinned touch-downs' impulses leave BQR3's friction cone (mu 0.8)
    assert orbit.flags and all("touch-down impulse needs mu" in f for f in orbit.flags)
    for ph in rec.phases:
        for k, name in enumerate(ACTUATORS[:8]):
            assert np.all(robot.limits[name].motor.usage(ph.torques[:, k], ph.qd[:, 4 + k]) <= 1.0), name
        for jl in robot.limits:
            assert jl.lo <= ph.q[:, jl.index].min() and ph.q[:, jl.index].max() <= jl.hi, jl.joint
    assert all(st.friction.mu < robot.limits.mu for st in rec.stances)
    assert orbit.cost_of_transport < 0.35
    # a flip instability (largest multiplier -7.2) that 5 renormalised strides observe
    assert orbit.multipliers[0].real < -1.0
    assert orbit.returns.growth_rate == pytest.approx(orbit.spectral_radius, rel=0.10)
