"""The stride map of a periodic bound (flexspine.stride, docs/stride.md)."""

import math

import numpy as np
import pytest

import flexspine
from flexspine.numerics.periodic import InfeasibleStep, ReturnMap
from flexspine.stride import ACTUATORS, SectionState, StrideMap, StrideParams, stride_map

# A hand-made stride of BQR3 with a rigid trunk: the section state is the touch-down of
# Table 5 case 2 (3.5 m/s) with the back toes placed for its consistent take-off
# (proportional force shape); the back stance is that take-off's duration and impulse,
# the front stance, touch-down angles and swing law are chosen by hand.
Z0 = [0.0, 0.0, 3.4907, 2.4435, -0.0724, -1.4564, 0.0, 0.0, 0.0, 0.0, 2.7466, -11.286]
P0 = [0.1714, 51.9702, 160.3628, 0.074, -15.724, 88.707, 2.2686, 4.312, 1.725, -0.0724, -1.4564,
      0.31, 0.397, 1.027, 0.951]


@pytest.fixture(scope="module")
def robot():
    return flexspine.Robot.bqr3()


@pytest.fixture(scope="module")
def z0():
    return SectionState.from_vector(Z0)


@pytest.fixture(scope="module")
def p0():
    return StrideParams.from_vector(P0)


@pytest.fixture(scope="module")
def stride(robot, z0, p0):
    return stride_map(robot, z0, p0, spine="rigid", dt=5e-4)


# ------------------------------------------------------------------ state and parameters
def test_section_state_round_trip(robot, z0):
    q, qd = z0.to_q(robot, x_toe=0.3)
    P, V = robot.toe_positions(q), robot.toe_velocities(q, qd)
    assert np.allclose(P[2:], [[0.3, 0.0], [0.3, 0.0]], atol=1e-14)
    assert np.allclose(V[2:], 0.0, atol=1e-13)
    assert SectionState.from_q(robot, q, qd) == z0
    assert np.array_equal(SectionState.from_vector(z0.to_vector()).to_vector(), z0.to_vector())
    assert len(SectionState.FIELDS) == 12 and len(StrideParams.FIELDS) == 15


def test_section_state_rejects_a_state_off_the_section(robot, z0):
    q, qd = z0.to_q(robot)
    up = q.copy()
    up[1] += 0.01
    with pytest.raises(ValueError, match="on the ground"):
        SectionState.from_q(robot, up, qd)
    moving = qd.copy()
    moving[0] += 0.1
    with pytest.raises(ValueError, match="at rest"):
        SectionState.from_q(robot, q, moving)
    split = q.copy()
    split[4] += 0.1
    with pytest.raises(ValueError, match="front hips"):
        SectionState.from_q(robot, split, qd)


@pytest.mark.parametrize("bad, match", [
    (dict(back_duration=0.0), "back_duration must be > 0"),
    (dict(front_impulse_y=-1.0), "front_impulse_y must be > 0"),
    (dict(frequency=math.nan), "frequency must be finite"),
    (dict(back_swing_time=-0.1), "back_swing_time must be > 0"),
])
def test_params_reject_bad_values(p0, bad, match):
    with pytest.raises(ValueError, match=match):
        p0.replace(**bad)


def test_params_reject_unknown_fields_and_bad_vectors(p0):
    with pytest.raises(ValueError, match="no field"):
        p0.replace(speed=1.0)
    with pytest.raises(ValueError, match=r"shape \(15,\)"):
        StrideParams.from_vector(P0[:-1])
    with pytest.raises(ValueError, match=r"shape \(12,\)"):
        SectionState.from_vector(Z0 + [0.0])
    with pytest.raises(ValueError, match="finite"):
        SectionState.from_vector([math.inf] + Z0[1:])
    with pytest.raises(TypeError, match="real number"):
        SectionState(*(["a"] + Z0[1:]))


# ------------------------------------------------------------------ one stride
def test_one_stride_runs_through_the_phases(robot, stride):
    z1, rec = stride
    assert [ph.name for ph in rec.phases] == ["back_stance", "flight_a", "front_stance", "flight_b"]
    assert 0.0 < rec.t_liftoff_back < rec.t_touchdown_front < rec.t_liftoff_front < rec.t_touchdown_back
    assert rec.stride_time == pytest.approx(rec.t_touchdown_back)
    assert rec.t_liftoff_back == pytest.approx(P0[0], abs=1e-12)
    assert rec.t_liftoff_front - rec.t_touchdown_front == pytest.approx(P0[3], abs=1e-12)
    assert rec.stride_length > 0.0 and rec.average_speed == pytest.approx(rec.stride_length / rec.stride_time)
    for a, b in zip(rec.phases[:-1], rec.phases[1:]):
        assert a.t[-1] == pytest.approx(b.t[0], abs=1e-12)
    # the stances hold their pair at the planned force (zero gains: the plan itself)
    for ph, st, toes in ((rec.phases[0], rec.stances[0], [2, 3]), (rec.phases[2], rec.stances[1], [0, 1])):
        local = ph.t - st.t_touchdown
        total = ph.toe_forces[:, toes, :].sum(axis=1)
        assert np.max(np.abs(total - st.planned(local))) < 1e-6 * st.peak_normal_force
        assert np.all(ph.toe_forces[:, [i for i in range(4) if i not in toes], :] == 0.0)
    # the next section state is one (back toes down and at rest), with the record's values
    q, qd = z1.to_q(robot)
    assert SectionState.from_q(robot, q, qd) == z1
    assert rec.z_end == z1
    assert rec.spine == "rigid" and z1.phi_S == 0.0 and z1.dphi_S == 0.0
    assert rec.peak_torques.shape == (9,) and np.all(rec.peak_torques > 0.0)
    for st in rec.stances:
        assert 0.0 < st.friction.mu < 1.0
    for imp in rec.impacts:
        assert imp.toe_impulse[1] > 0.0 and imp.toe_work < 0.0


def test_energy_book_closes(robot, z0, p0, stride):
    """E_end - E_start = actuator work + impact terms, to integration round-off: measured
    -3.5e-7 J at dt = 5e-4 s and -2.2e-8 J at 2.5e-4 s on an energy scale of 861 J (RK4
    with the swing paths' knots on run boundaries: fourth order)."""
    _, rec = stride
    book = rec.energy
    assert abs(book.residual) <= 1e-8 * book.scale
    assert book.impact_loss < 0.0 and book.damping == 0.0
    assert book.positive_work >= float(np.sum(np.maximum(book.actuator_work, 0.0))) - 1e-9
    assert book.absolute_work >= book.positive_work
    assert book.cost_of_transport == pytest.approx(
        book.positive_work / (robot.total_mass * robot.g * rec.stride_length))
    assert set(book.work_by_actuator) == set(ACTUATORS)
    assert book.work_by_actuator["phi_S"] == 0.0            # the locked spine does no work
    for ph in rec.phases:                                   # each phase closes on its own
        assert abs(ph.energy[-1] - ph.energy[0] - ph.work.sum()) <= 1e-8 * book.scale
    _, fine = stride_map(robot, z0, p0, spine="rigid", dt=2.5e-4)
    assert abs(fine.energy.residual) < abs(book.residual) / 8.0   # fourth order: 16x observed


def test_passive_spine_book_includes_the_spring(robot, z0, p0):
    stiff = robot.replace(k_s=2000.0)
    z1, rec = stride_map(stiff, z0, p0, spine="passive", dt=5e-4)
    assert z1.phi_S != 0.0                                  # the spine moved
    assert rec.energy.spring_end == pytest.approx(0.5 * 2000.0 * z1.phi_S ** 2)
    assert abs(rec.energy.residual) <= 1e-7 * rec.energy.scale   # measured -1.3e-5 J of 900 J
    assert rec.energy.work_by_actuator["phi_S"] == 0.0      # passive: no spine actuator


def test_dt_halving_changes_the_next_state_at_fourth_order(robot, z0, p0, stride):
    """Observed: |z(dt) - z(dt/2)| = 5.7e-8 at dt = 5e-4 s and 3.5e-9 at 2.5e-4 s (ratio 16)."""
    za = stride[0].to_vector()
    zb = stride_map(robot, z0, p0, spine="rigid", dt=2.5e-4)[0].to_vector()
    zc = stride_map(robot, z0, p0, spine="rigid", dt=1.25e-4)[0].to_vector()
    d1, d2 = np.max(np.abs(za - zb)), np.max(np.abs(zb - zc))
    assert d1 < 1e-6
    assert d2 < d1 / 8.0


def test_stride_map_class_is_a_return_map(robot, z0, p0, stride):
    m = StrideMap(robot, spine="rigid", dt=5e-4)
    assert isinstance(m, ReturnMap)
    # the locked spine is not free at the section: ten coordinates
    assert m.fields == tuple(n for n in SectionState.FIELDS if n not in ("phi_S", "dphi_S"))
    assert m.parameters == StrideParams.FIELDS
    out = m(m.vector(z0), p0.to_vector())
    assert np.array_equal(out, m.vector(stride[0]))
    assert m.state(out) == stride[0]
    assert m.last_record is not None and m.last_record.stride_length == stride[1].stride_length
    assert StrideMap(robot, spine="passive").fields == SectionState.FIELDS
    with pytest.raises(ValueError, match=r"z must have shape \(10,\)"):
        m(z0.to_vector(), p0.to_vector())


def test_the_shooting_solver_reports_an_infeasible_guess(robot, z0, p0):
    from flexspine.numerics.periodic import PeriodicOrbitError, find_periodic_orbit

    m = StrideMap(robot, spine="rigid")
    low = SectionState(**{**{n: getattr(z0, n) for n in SectionState.FIELDS}, "a_hF": 4.71, "a_kF": 0.1})
    with pytest.raises(PeriodicOrbitError, match="wrong footfall: the front toes are at height"):
        find_periodic_orbit(m, m.vector(low), p0.to_vector(), max_iter=2)


# ------------------------------------------------------------------ bad arguments
@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(spine="flexible"), ValueError, "spine must be one of"),
    (dict(force_shape="square"), ValueError, "force_shape must be one of"),
    (dict(dt=0.0), ValueError, r"dt must be in \[1e-06, 0.005\]"),
    (dict(dt=1e-2), ValueError, r"dt must be in"),
    (dict(dt=math.nan), ValueError, "dt must be a finite number"),
    (dict(dt=True), ValueError, "dt must be a finite number"),
])
def test_bad_options(robot, z0, p0, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        stride_map(robot, z0, p0, **{"spine": "rigid", **kwargs})
    with pytest.raises(exc, match=match):
        StrideMap(robot, **{"spine": "rigid", **kwargs})


def test_bad_robot_state_and_params(robot, z0, p0):
    with pytest.raises(TypeError, match="robot must be a flexspine.Robot"):
        stride_map("bqr3", z0, p0)
    with pytest.raises(ValueError, match=r"z must have shape \(12,\)"):
        stride_map(robot, Z0[:6], p0)
    with pytest.raises(ValueError, match=r"p must have shape \(15,\)"):
        stride_map(robot, z0, P0[:3])
    bent = SectionState.from_vector([0.0, -0.2] + Z0[2:])
    with pytest.raises(ValueError, match="spine='rigid' locks phi_S at 0"):
        stride_map(robot, bent, p0, spine="rigid")


# ------------------------------------------------------------------ infeasible strides
def _with(z, **changes):
    return SectionState(**{**{n: getattr(z, n) for n in SectionState.FIELDS}, **changes})


@pytest.mark.parametrize("state, params, match", [
    (dict(a_hF=4.71, a_kF=0.1), {}, "wrong footfall: the front toes are at height"),
    (dict(a_kB=0.0), {}, "knee is straight at the section"),
    ({}, dict(back_swing_fold=0.0, back_swing_time=0.2), "wrong footfall: toe FL touches down first in the flight B"),
    ({}, dict(a_kB_td=0.3, back_swing_fold=0.0), "wrong footfall: toe BL touches down first in the flight A"),
    ({}, dict(frequency=8.0), "a ground that pulls: the back stance's planned normal force"),
    ({}, dict(a_kB_td=0.3, back_swing_time=0.15), "knee a_kBL past straight during the flight A"),
    ({}, dict(a_kF_td=-0.3), "toe FL below the ground during the back stance"),
    ({}, dict(back_swing_fold=-1.5), "toe BL below the ground during the flight A"),
])
def test_infeasible_strides_raise_with_the_reason(robot, z0, p0, state, params, match):
    with pytest.raises(InfeasibleStep, match=match) as info:
        stride_map(robot, _with(z0, **state), p0.replace(**params) if params else p0, spine="rigid")
    assert match.split(":")[0] in info.value.reason


# ------------------------------------------------------------------ limits (reported, not enforced)
def test_limits_are_reported_not_hidden(robot, z0, p0, stride):
    _, rec = stride
    # BQR3's MIT Cheetah 3 motors: the back hips are driven beyond the no-load speed
    assert rec.torque_usage.shape == (9,) and math.isnan(rec.torque_usage[8])
    assert rec.torque_usage[4] == math.inf and rec.torque_usage[6] == math.inf
    assert any("a_hBL drives past its motor's no-load speed" in f for f in rec.flags)
    assert rec.energy.electrical_work > rec.energy.positive_work     # the winding heat comes on top
    assert rec.energy.cost_of_transport_electrical == pytest.approx(
        rec.energy.electrical_work / (robot.total_mass * robot.g * rec.stride_length))
    _, bare = stride_map(robot.replace(limits=None), z0, p0, spine="rigid")
    assert np.all(np.isnan(bare.torque_usage)) and math.isnan(bare.energy.electrical_work)
    assert bare.flags == ()
    assert bare.energy.residual == rec.energy.residual               # limits do not change the motion


# ------------------------------------------------------------------ actuated spine
def test_spine_held_by_its_actuator_at_zero_is_the_rigid_trunk(robot, z0, p0, stride):
    held = flexspine.JointTrajectory.harmonic("phi_S", offset=0.0, amplitude=0.0, omega=0.0)
    z1, rec = stride_map(robot, z0, p0, spine=held)
    assert rec.spine == "actuated"
    assert np.max(np.abs(z1.to_vector() - stride[0].to_vector())) <= 1e-12
    assert rec.energy.residual == pytest.approx(stride[1].energy.residual, abs=1e-12)


def test_actuated_spine_path_is_followed_and_booked(robot, z0, p0):
    law = flexspine.JointTrajectory.table("phi_S", [0.0, 0.3, 0.725], [0.0, -0.15, 0.0], [0.0, 0.0, 0.0])
    z1, rec = stride_map(robot, z0, p0, spine=law, dt=5e-4)
    q = np.vstack([ph.q for ph in rec.phases])
    assert q[:, 3].min() == pytest.approx(-0.15, abs=1e-9)   # the path's knot, on a run boundary
    assert z1.phi_S == pytest.approx(0.0, abs=1e-12)          # held after its last knot
    book = rec.energy
    assert abs(book.work_by_actuator["phi_S"]) > 0.1          # the spine actuator works
    assert abs(book.residual) <= 1e-8 * book.scale            # measured -3.5e-7 J
    assert math.isfinite(rec.torque_usage[8])                 # the spine's motor is measured
    _, fine = stride_map(robot, z0, p0, spine=law, dt=2.5e-4)
    assert abs(fine.energy.residual) < abs(book.residual) / 8.0


def test_actuated_spine_bad_laws(robot, z0, p0):
    with pytest.raises(ValueError, match="JointTrajectory on phi_S"):
        stride_map(robot, z0, p0, spine=flexspine.JointTrajectory.harmonic("a_hBL", amplitude=0.1, omega=1.0))
    with pytest.raises(ValueError, match="the law starts at phi_S = 0.1 rad"):
        stride_map(robot, z0, p0, spine=flexspine.JointTrajectory.harmonic("phi_S", amplitude=0.1, omega=1.0))
    late = flexspine.JointTrajectory.table("phi_S", [0.1, 0.3], [0.0, 0.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="must start at t = 0"):
        stride_map(robot, z0, p0, spine=late)
    with pytest.raises(ValueError, match="spine must be one of"):
        stride_map(robot, z0, p0, spine=None)
