"""Joint ranges, motors and toe friction: the records, the robot-file table, BQR3's values.

Bad limits raise a ValueError naming the field; in a robot file a RobotFileError naming
the file, the line and the key. Limits travel exactly through to_toml / from_toml and
Robot.replace; Robot.bqr3() has them by default, and None (no limits) only when asked.
"""

import math

import numpy as np
import pytest

import flexspine
from flexspine import Robot
from flexspine.limits import JOINT_NAMES, JointLimits, Limits, LimitsError, Motor
from flexspine.robot_file import RobotFileError, bundled_path, dumps, limits_from_toml, load_text

DEG = math.pi / 180


# --------------------------------------------------------------------------- the envelope
def test_torque_speed_envelope_quadrants():
    m = Motor(peak_torque=200.0, no_load_speed=20.0)
    # driving (tau omega > 0): the line tau_peak (1 - |omega| / omega_0), zero at and beyond omega_0
    assert m.torque_limit(0.0, 1.0) == 200.0
    assert m.torque_limit(10.0, 1.0) == 100.0 and m.torque_limit(-10.0, -1.0) == 100.0
    assert m.torque_limit(20.0, 1.0) == 0.0 and m.torque_limit(30.0, 1.0) == 0.0
    # braking (tau omega < 0): the peak torque at any speed
    assert m.torque_limit(10.0, -1.0) == 200.0 and m.torque_limit(-30.0, 1.0) == 200.0
    np.testing.assert_array_equal(m.usage([100.0, 150.0, -150.0, 1.0, 0.0], [10.0, 10.0, 10.0, 20.0, 50.0]),
                                  [1.0, 1.5, 0.75, np.inf, 0.0])


def test_stall_torque_gives_the_corner_of_the_voltage_line():
    m = Motor(peak_torque=200.0, no_load_speed=20.0, stall_torque=400.0)
    # current-limited up to the corner omega_0 (1 - tau_peak / tau_stall) = 10 rad/s, the voltage line beyond
    assert m.torque_limit(5.0, 1.0) == 200.0 and m.torque_limit(10.0, 1.0) == 200.0
    assert m.torque_limit(15.0, 1.0) == 100.0 and m.torque_limit(15.0, -1.0) == 200.0
    with pytest.raises(LimitsError, match="stall_torque must be >= peak_torque"):
        Motor(200.0, 20.0, stall_torque=100.0)


def test_electrical_power():
    m = Motor(100.0, 10.0, torque_constant=2.0, winding_resistance=0.5)
    assert m.electrical_power(10.0, 3.0) == (10.0 / 2.0) ** 2 * 0.5 + 30.0
    assert m.electrical_power(-10.0, 3.0) == 12.5 - 30.0          # regenerating
    with pytest.raises(LimitsError, match="needs torque_constant and winding_resistance"):
        Motor(100.0, 10.0).electrical_power(1.0, 1.0)


@pytest.mark.parametrize("kwargs,match", [
    (dict(peak_torque=0.0, no_load_speed=1.0), "Motor.peak_torque must be > 0"),
    (dict(peak_torque=1.0, no_load_speed=-1.0), "Motor.no_load_speed must be > 0"),
    (dict(peak_torque=float("nan"), no_load_speed=1.0), "Motor.peak_torque must be finite"),
    (dict(peak_torque="big", no_load_speed=1.0), "Motor.peak_torque must be a number"),
    (dict(peak_torque=True, no_load_speed=1.0), "Motor.peak_torque must be a number"),
    (dict(peak_torque=1.0, no_load_speed=1.0, rotor_inertia=-0.1), "Motor.rotor_inertia must be >= 0"),
    (dict(peak_torque=1.0, no_load_speed=1.0, torque_constant=1.0), "given together"),
    (dict(peak_torque=1.0, no_load_speed=1.0, winding_resistance=1.0), "given together"),
])
def test_bad_motor_names_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Motor(**kwargs)


def test_bad_joint_limits_and_limits_name_the_field():
    with pytest.raises(LimitsError, match=r"JointLimits\(phi_S\): the range needs lo < hi"):
        JointLimits("phi_S", 1.0, -1.0)
    with pytest.raises(LimitsError, match=r"JointLimits\(phi_S\).hi must be finite"):
        JointLimits("phi_S", -1.0, float("inf"))
    with pytest.raises(LimitsError, match="JointLimits.joint must be one of"):
        JointLimits("x_hB", -1.0, 1.0)
    with pytest.raises(TypeError, match="motor must be a Motor"):
        JointLimits("phi_S", -1.0, 1.0, motor=200.0)
    joints = Limits.uniform(-1.0, 1.0, mu=1.0).joints
    with pytest.raises(LimitsError, match="Limits.mu must be > 0"):
        Limits(joints, mu=0.0)
    with pytest.raises(LimitsError, match="nine joints"):
        Limits(joints[:8], mu=1.0)
    with pytest.raises(LimitsError, match="nine joints"):
        Limits(joints[::-1], mu=1.0)
    with pytest.raises(LimitsError, match="missing"):
        Limits.from_mapping({n: (-1.0, 1.0) for n in JOINT_NAMES[1:]}, mu=1.0)
    with pytest.raises(KeyError):
        Limits.uniform(-1.0, 1.0, mu=1.0)["knee"]


def test_records_are_frozen_and_access():
    lim = Limits.uniform(-1.0, 1.0, mu=0.5, motor=Motor(10.0, 5.0, rotor_inertia=0.01))
    import dataclasses

    with pytest.raises(dataclasses.FrozenInstanceError):
        lim.mu = 2.0
    assert lim["a_kBR"] is lim[11] and lim[3].joint == "phi_S" and [j.joint for j in lim] == list(JOINT_NAMES)
    assert lim["a_hFR"].index == 6
    np.testing.assert_array_equal(lim.lo, -np.ones(9))
    np.testing.assert_array_equal(lim.rotor_inertia, np.full(9, 0.01))
    new = lim.replace_joint("phi_S", lo=-0.5, motor=None)
    assert new["phi_S"].lo == -0.5 and new["phi_S"].motor is None and lim["phi_S"].lo == -1.0
    assert new != lim and Limits.uniform(-1.0, 1.0, mu=0.5, motor=Motor(10.0, 5.0, rotor_inertia=0.01)) == lim
    assert "mu=0.5" in repr(lim)


# --------------------------------------------------------------------------- BQR3
def test_bqr3_has_its_limits_by_default_and_none_only_when_asked():
    r = Robot.bqr3()
    lim = r.limits
    assert isinstance(lim, Limits) and lim.mu == 0.8 and "Cheetah 3" in lim.source
    # the spine forbids the passive take-off's -304 deg; the knees never pass straight
    assert lim["phi_S"].lo == -60 * DEG and lim["phi_S"].hi == 60 * DEG and not lim["phi_S"].contains(-304 * DEG)
    for side in "LR":
        assert lim[f"a_kB{side}"].hi == 0.0 and not lim[f"a_kB{side}"].contains(0.01)
        assert lim[f"a_kF{side}"].lo == 0.0 and not lim[f"a_kF{side}"].contains(-0.01)
    hip, knee = lim["a_hBL"].motor, lim["a_kBL"].motor
    assert (hip.peak_torque, hip.no_load_speed, knee.peak_torque, knee.no_load_speed) == (208.5, 15.94, 240.6, 13.81)
    assert lim["phi_S"].motor == hip      # the spine motor is of the hip's class
    # the poses of the paper's take-off are within the ranges (front legs folded by eq. 23)
    q0 = np.array([0, .5, 0, 0, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8])
    assert all(j.contains(q0[j.index]) for j in lim)
    # unlimited: an explicit choice
    assert Robot.bqr3(limits=None).limits is None and r.replace(limits=None).limits is None
    other = Limits.uniform(-1.0, 1.0, mu=0.3)
    assert Robot.bqr3(limits=other, k_s=5.0).limits is other
    # limits do not enter the dynamics (nothing saturates yet) nor ==
    assert Robot.bqr3(limits=None) == r
    q = np.linspace(-1, 1, 12)
    np.testing.assert_array_equal(Robot.bqr3(limits=None).mass_matrix(q), r.mass_matrix(q))


def test_replace_keeps_limits_and_checks_them():
    r = Robot.bqr3()
    assert r.replace(k_s=10.0).limits == r.limits and r.replace(k_s=10.0).k_s == 10.0
    with pytest.raises(TypeError, match="limits must be a flexspine.limits.Limits or None"):
        r.replace(limits={"phi_S": (-1, 1)})
    with pytest.raises(ValueError, match="unknown Robot parameter"):
        r.replace(limit=None)
    with pytest.raises(ValueError, match="unknown Robot parameter"):
        Robot.bqr3(limit=None)


def test_shipped_bqr3_file_states_values_and_source():
    with open(bundled_path("bqr3")) as fh:
        text = fh.read()
    assert "[limits]" in text and "Bledt" in text and "IROS 2018" in text and "Cheetah-Software" in text
    assert 'range = ["-60.0 deg", "60.0 deg"]' in text and 'peak_torque = "208.5 N m"' in text
    assert limits_from_toml(bundled_path("bqr3")) == Robot.bqr3().limits
    assert limits_from_toml(bundled_path("example-long-trunk")) is None
    assert flexspine.robot_file.load_robot("example-long-trunk").limits is None


# --------------------------------------------------------------------------- robot files
def _random_limits(rng):
    joints = []
    for name in JOINT_NAMES:
        lo = float(rng.uniform(-4, 0))
        hi = lo + float(rng.uniform(1e-3, 6))
        motor = None
        if rng.random() < 0.8:
            peak = float(rng.uniform(1, 500))
            kw = {}
            if rng.random() < 0.5:
                kw["stall_torque"] = peak * float(rng.uniform(1, 3))
            if rng.random() < 0.5:
                kw["rotor_inertia"] = float(rng.uniform(0, 0.1))
            if rng.random() < 0.5:
                kw.update(torque_constant=float(rng.uniform(0.1, 5)), winding_resistance=float(rng.uniform(0, 2)))
            motor = Motor(peak, float(rng.uniform(1, 50)), **kw)
        joints.append(JointLimits(name, lo, hi, motor, "note \"quoted\"" if rng.random() < 0.3 else ""))
    return Limits(tuple(joints), float(rng.uniform(0.05, 3)), "random \\ source" if rng.random() < 0.5 else "")


def test_limits_round_trip_exactly():
    rng = np.random.default_rng(19)
    for _ in range(40):
        lim = _random_limits(rng)
        r = Robot.bqr3(limits=lim, k_s=float(rng.uniform(0, 100)))
        back = Robot.from_toml(r.to_toml())
        assert back == r and back.limits == lim
        assert Robot.from_toml(back.to_toml()).limits == lim and back.to_toml() == r.to_toml()
    # degrees are written where they read back exactly, radians otherwise
    text = Robot.bqr3().to_toml()
    assert '"150.0 deg"' in text and '"-160.0 deg"' in text
    odd = Robot.bqr3(limits=Limits.uniform(-1.0, 0.1234567890123, mu=1.0)).to_toml()
    assert Robot.from_toml(odd).limits["a_kBR"].hi == 0.1234567890123


_LIMITED = Robot.bqr3(limits=Limits.uniform(-1.0, 1.0, mu=0.7, motor=Motor(100.0, 10.0))).to_toml()


def _file_error(text):
    with pytest.raises(RobotFileError) as info:
        load_text(text, "lim.toml")
    return info.value


def _line_of(text, needle, after=0):
    return next(i for i, line in enumerate(text.splitlines(), start=1) if i > after and needle in line)


def test_units_of_limits():
    text = (_LIMITED.replace('range = ["-1.0 rad", "1.0 rad"]', 'range = ["-30 deg", "0.5 rad"]', 1)
            .replace('no_load_speed = "10.0 rad/s"', 'no_load_speed = "60 rpm"', 1)
            .replace('peak_torque = "100.0 N m"', 'peak_torque = "100 N*m"', 1))
    j = load_text(text).limits["phi_S"]
    assert j.lo == -30 * (math.pi / 180) and j.hi == 0.5
    assert j.motor.no_load_speed == pytest.approx(2 * math.pi, rel=1e-15) and j.motor.peak_torque == 100.0
    text = _LIMITED.replace('no_load_speed = "10.0 rad/s"', 'no_load_speed = "10 rad/s"\n'
                            'torque_constant = "2 N m/A"\nwinding_resistance = "450 mOhm"', 1)
    m = load_text(text).limits["phi_S"].motor
    assert m.torque_constant == 2.0 and m.winding_resistance == pytest.approx(0.45, rel=1e-15)


@pytest.mark.parametrize("old,new,key,needle,problem", [
    ('mu = 0.7', 'mu = "0.7"', "limits.mu", "mu =", "expected a number"),
    ('mu = 0.7', 'mu = -0.7', "limits.mu", "mu =", "must be finite and > 0"),
    ('mu = 0.7', 'mu = inf', "limits.mu", "mu =", "must be finite and > 0"),
    ('mu = 0.7', 'mu = 0.7\nfriction = 1', "limits.friction", "friction =", "unknown key 'friction' in [limits]"),
    ('range = ["-1.0 rad", "1.0 rad"]', 'range = ["1.0 rad", "-1.0 rad"]', "limits.phi_S.range", "range =",
     "needs lo < hi"),
    ('range = ["-1.0 rad", "1.0 rad"]', 'range = ["-1.0 rad"]', "limits.phi_S.range", "range =", "two angles"),
    ('range = ["-1.0 rad", "1.0 rad"]', 'range = ["-1.0 m", "1.0 rad"]', "limits.phi_S.range[0]", "range =",
     "wrong unit 'm' for an angle"),
    ('range = ["-1.0 rad", "1.0 rad"]', 'range = [-1.0, 1.0]', "limits.phi_S.range[0]", "range =", "has no unit"),
    ('peak_torque = "100.0 N m"', 'peak_torque = "100.0 N"', "limits.phi_S.peak_torque", "peak_torque =",
     "wrong unit 'N' for a torque"),
    ('peak_torque = "100.0 N m"', 'peak_torque = "-100.0 N m"', "limits.phi_S.peak_torque", "peak_torque =",
     "must be > 0"),
    ('no_load_speed = "10.0 rad/s"', 'no_load_speed = "10.0 rad"', "limits.phi_S.no_load_speed", "no_load_speed =",
     "wrong unit"),
    ('no_load_speed = "10.0 rad/s"', 'no_load_speed = "10.0 rad/s"\nstall_torque = "50 N m"',
     "limits.phi_S.stall_torque", "stall_torque =", "stall_torque must be >= peak_torque"),
    ('no_load_speed = "10.0 rad/s"', 'no_load_speed = "10.0 rad/s"\ntorque_constant = "2 N m/A"',
     "limits.phi_S.winding_resistance", "[limits.phi_S]", "missing key 'winding_resistance'"),
    ('no_load_speed = "10.0 rad/s"', 'no_load_speed = "10.0 rad/s"\ngear = 7', "limits.phi_S.gear", "gear =",
     "unknown key 'gear' in [limits.phi_S]"),
    ('peak_torque = "100.0 N m"\n', '', "limits.phi_S.peak_torque", "[limits.phi_S]", "missing key 'peak_torque'"),
    ('range = ["-1.0 rad", "1.0 rad"]\n', '', "limits.phi_S.range", "[limits.phi_S]", "missing key 'range'"),
    ('note = ""', 'note = 3', "limits.phi_S.note", "note =", "expected a string"),
])
def test_bad_limits_name_file_line_and_key(old, new, key, needle, problem):
    base = _LIMITED.replace('no_load_speed = "10.0 rad/s"', 'no_load_speed = "10.0 rad/s"\nnote = ""', 1)
    assert old in base
    text = base.replace(old, new, 1)
    err = _file_error(text)
    assert err.key == key, str(err)
    assert problem in str(err), str(err)
    assert err.line == _line_of(text, needle, after=_line_of(text, "[limits]") - 1), str(err)
    assert str(err).startswith(f"lim.toml:{err.line}: {key}:")


def test_missing_joint_table_and_limits_as_value():
    start = _LIMITED.index("[limits.a_kBR]")
    err = _file_error(_LIMITED[:start])
    assert err.key == "limits.a_kBR" and "missing table [limits.a_kBR]" in str(err)
    assert err.line == _line_of(_LIMITED, "[limits]")
    head = _LIMITED[:_LIMITED.index("[limits]")]
    err = _file_error('limits = "none"\n' + head)
    assert err.key == "limits" and err.line == 1 and "expected a table [limits]" in str(err)
    err = _file_error(head + "[limits]\n")
    assert err.key == "limits.mu" and "missing key 'mu'" in str(err)


def test_a_joint_without_motor_keys_is_passive():
    start = _LIMITED.index("[limits.phi_S]")
    end = _LIMITED.index("[limits.a_hFL]")
    passive = _LIMITED[:start] + '[limits.phi_S]\nrange = ["-60 deg", "60 deg"]\n\n' + _LIMITED[end:]
    lim = load_text(passive).limits
    assert lim["phi_S"].motor is None and lim["a_hFL"].motor == Motor(100.0, 10.0)
    assert load_text(dumps(load_text(passive))).limits == lim


def test_file_without_limits_reads_as_before():
    r = Robot.bqr3(limits=None)
    assert "[limits]" not in r.to_toml() and Robot.from_toml(r.to_toml()).limits is None


def test_limits_change_no_simulated_number():
    """Limits are only carried and checked: a take-off and its flight are bit-identical without them."""
    case = flexspine.paper.table5()[1]
    runs = [flexspine.open_loop_takeoff(flexspine.plan_takeoff_for_case(case, dt=1e-3, robot=r))
            for r in (Robot.bqr3(), Robot.bqr3(limits=None))]
    for name in ("q", "qd", "u", "toe_forces", "spine_torque"):
        np.testing.assert_array_equal(getattr(runs[0], name), getattr(runs[1], name))
    np.testing.assert_array_equal(runs[0].flight.q, runs[1].flight.q)


# --------------------------------------------------------------------------- rotors and electrical energy
def test_cheetah3_rotor_inertias_are_the_published_rotors_times_the_gear_squared():
    from flexspine.limits import CHEETAH3_ROTORS, cheetah3_rotor_inertias

    r = cheetah3_rotor_inertias()
    assert set(r) == set(JOINT_NAMES)
    # Cheetah-Software Cheetah3.h: Iyy of the hip and knee rotors, gears 7.667 and 8.846
    assert CHEETAH3_ROTORS["hip"] == (1.015373256571613e-03, 7.66666666667)
    assert CHEETAH3_ROTORS["knee"] == (8.693209041255046e-04, 8.846)
    assert r["a_hBL"] == pytest.approx(0.0596814, rel=1e-6) and r["a_kFR"] == pytest.approx(0.0680259, rel=1e-6)
    assert r["phi_S"] == r["a_hFL"]
    # BQR3's default limits carry none (docs/decisions.md): the paper's model
    assert Robot.bqr3().limits.rotor_inertia.tolist() == [0.0] * 9


def test_electrical_energy_integrates_the_power_of_each_motor():
    from flexspine.limits import electrical_energy

    m = Motor(100.0, 10.0, torque_constant=2.0, winding_resistance=0.5)
    lim = Limits.uniform(-1.0, 1.0, mu=1.0, motor=m)
    t = np.linspace(0.0, 2.0, 2001)
    tau = np.column_stack([10.0 * np.ones_like(t), 4.0 * np.sin(np.pi * t)])
    omega = np.column_stack([3.0 * np.ones_like(t), -np.ones_like(t)])
    e = electrical_energy(lim, t, tau, omega, joints=["a_hFL", "a_kBR"])
    # constant: P = 25 * 0.5 + 30 = 42.5 W for 2 s; sine: int (2 sin)^2 0.5 - 4 sin dt = 2 - 0 over [0, 2]
    assert e.per_joint["a_hFL"] == pytest.approx(85.0, rel=1e-12)
    assert e.per_joint["a_kBR"] == pytest.approx(2.0, rel=1e-5)
    assert e.copper_loss["a_kBR"] == pytest.approx(2.0, rel=1e-5)
    assert e.drawn["a_kBR"] > e.per_joint["a_kBR"]        # the supply gives, the motor gives back
    assert e.total == pytest.approx(87.0, rel=1e-5) and e.total_copper_loss == pytest.approx(27.0, rel=1e-5)
    # on a run: the eight columns of Trajectory.u name themselves
    robot = Robot.bqr3()
    q0 = np.array([0, .5, 0, 0, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8])
    u = np.full(8, 20.0)
    tr = robot.simulate(q0, np.zeros(12), t_end=0.05, dt=1e-3, torques=([0.0], [u]))
    run = electrical_energy(robot.limits, tr.t, tr.u, tr.qd[:, 4:])
    p = [robot.limits[n].motor.electrical_power(tr.u[:, k], tr.qd[:, 4 + k]) for k, n in enumerate(JOINT_NAMES[1:])]
    assert run.total == pytest.approx(float(np.sum([np.trapezoid(pk, tr.t) for pk in p])), rel=1e-12)
    with pytest.raises(LimitsError, match="joint phi_S has no motor"):
        electrical_energy(lim.replace_joint("phi_S", motor=None), t, tau[:, 0], omega[:, 0], joints=["phi_S"])
    with pytest.raises(LimitsError, match="no torque_constant"):
        electrical_energy(Limits.uniform(-1.0, 1.0, mu=1.0, motor=Motor(1.0, 1.0)), t, tau, omega,
                          joints=["a_hFL", "a_kFL"])
    with pytest.raises(LimitsError, match="non-decreasing"):
        electrical_energy(lim, t[::-1], tau, omega, joints=["a_hFL", "a_kBR"])
    with pytest.raises(LimitsError, match="same shape"):
        electrical_energy(lim, t, tau, omega[:, :1], joints=["a_hFL", "a_kBR"])
    with pytest.raises(LimitsError, match="give joints="):
        electrical_energy(lim, t, tau, omega)


# --------------------------------------------------------------------------- limits in many runs and stage tables
Q0 = np.array([0, .5, 0, 0, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8])


def test_simulate_many_with_limits_is_simulate_with_limits_run_by_run():
    from flexspine.limits_sim import LimitedTrajectory

    robot = Robot.bqr3()
    lim = robot.limits.replace_joint("a_kFL", lo=2.3, hi=2.6)
    strong, weak = np.zeros(8), np.zeros(8)
    strong[1], weak[1] = -300.0, -5.0                    # the knee beyond its 240.6 N m, and gently
    runs = [dict(q0=Q0, qd0=np.zeros(12), t_end=0.03, torques=([0.0], [u])) for u in (strong, weak)]
    many = robot.simulate_many(runs, dt=1e-4, limits=lim)
    for run, tr in zip(runs, many):
        alone = robot.simulate(run["q0"], run["qd0"], t_end=0.03, dt=1e-4, torques=run["torques"], limits=lim)
        assert isinstance(tr, LimitedTrajectory)
        np.testing.assert_array_equal(tr.q, alone.q)
        assert (tr.event, tr.event_joint, tr.event_end) == (alone.event, alone.event_joint, alone.event_end)
    assert many[0].event == "stop" and many[0].event_joint == "a_kFL" and many[0].event_end == "lo"
    assert many[0].saturation.joints == ("a_kFL",) and float(many[0].u_demand[0, 1]) == -300.0
    assert not many[1].saturation.saturated
    with pytest.raises(ValueError, match=r"runs\[1\]: .*q0"):
        robot.simulate_many([runs[0], dict(runs[0], q0=np.zeros(3))], dt=1e-4, limits=lim)
    # without limits nothing changes
    plain = robot.simulate_many(runs, dt=1e-4)
    assert plain[0].event == "t_end" and not hasattr(plain[0], "saturation")


def test_stage_tables_saturate_and_mark_a_range_left_as_infeasible():
    from flexspine.limits_sim import mark_range_exits, range_exits, simulate_stages

    robot = Robot.bqr3()
    n = 50
    table = np.zeros((1 + 4 * n, 8))
    table[:, 0] = np.linspace(150.0, 400.0, 1 + 4 * n)             # the front-left hip, past 208.5 N m
    tr = simulate_stages(robot, Q0, np.zeros(12), table, t_end=0.005, dt=1e-4)
    env = robot.limits["a_hFL"].motor
    bound = env.torque_limit(tr.qd[:, 4], tr.u_demand[:, 0])
    np.testing.assert_allclose(tr.u[:, 0], np.minimum(tr.u_demand[:, 0], bound), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(tr.u_demand[:, 0], table[::4, 0])    # the recorded states are the step ends
    assert tr.saturation.joints == ("a_hFL",) and tr.saturation.time[0] > 0.0 and tr.feasible
    free = simulate_stages(robot, Q0, np.zeros(12), table, t_end=0.005, dt=1e-4, saturate=False)
    np.testing.assert_array_equal(free.u[:, 0], table[::4, 0])
    assert free.saturation is None
    # a range the run leaves: marked, with the joint, end and time, not stopped
    tight = robot.limits.replace_joint("a_hFL", lo=3.48, hi=3.495)
    out = simulate_stages(robot.replace(limits=tight), Q0, np.zeros(12), table, t_end=0.005, dt=1e-4)
    assert not out.feasible and "a_hFL beyond its upper end" in out.infeasible_reason
    (joint, end, t_first, worst), = range_exits(out, tight)
    assert (joint, end) == ("a_hFL", "hi") and worst > 3.495 and 0.0 < t_first <= 0.005
    assert out.q.shape == free.q.shape and out.event == "t_end"
    assert mark_range_exits(tr, robot.limits) is tr
    with pytest.raises(ValueError, match="per-stage table has"):
        simulate_stages(robot, Q0, np.zeros(12), table[:-1], t_end=0.005, dt=1e-4)
    with pytest.raises(ValueError, match="stage_u must be"):
        simulate_stages(robot, Q0, np.zeros(12), table[:, :7], t_end=0.005, dt=1e-4)
    with pytest.raises(ValueError, match="needs limits"):
        simulate_stages(robot.replace(limits=None), Q0, np.zeros(12), table, t_end=0.005, dt=1e-4)
