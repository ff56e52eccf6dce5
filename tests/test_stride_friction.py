"""The stride map on Coulomb ground (docs/stride.md, "Ground contact"): contact="friction".

References not written here: the core's bilateral runs and pinned plastic impacts (the
friction model with a cone that never binds must reproduce them), and the friction
model's own complementarity (docs/contact.md): a toe whose demand exceeds mu slides.
"""

import dataclasses
import re

import numpy as np
import pytest

import flexspine
from flexspine.numerics.periodic import InfeasibleStep
from flexspine.stride import StrideMap, find_periodic_stride, stride_map
from flexspine.stride.jacobian import stride_state_jacobian

ROBOT = flexspine.Robot.bqr3()


def with_mu(mu):
    return ROBOT.replace(limits=dataclasses.replace(ROBOT.limits, mu=mu))


@pytest.fixture(scope="module")
def orbit35(bqr3_orbit_3_5):
    """The default rigid orbit at 3.5 m/s on held toes (find_periodic_stride(ROBOT, 3.5), solved once: conftest.py)."""
    return bqr3_orbit_3_5


@pytest.fixture(scope="module")
def orbit30():
    """The default rigid orbit at 3.0 m/s on held toes."""
    return find_periodic_stride(ROBOT, 3.0)


def test_default_is_bilateral_and_bit_identical(orbit35):
    z1, rec = stride_map(ROBOT, orbit35.state, orbit35.params, **orbit35.map_options)
    z2, rec2 = stride_map(ROBOT, orbit35.state, orbit35.params, contact="bilateral", **orbit35.map_options)
    assert np.array_equal(z1.to_vector(), z2.to_vector())
    assert rec.contact == "bilateral" and all(st.stuck is None for st in rec.stances)
    assert all(im.slid is None and im.contact == "bilateral" for im in rec.impacts)
    assert "contact" not in orbit35.map_options and orbit35.contact == "bilateral"


def test_large_mu_equals_bilateral(orbit35):
    """With mu = 1e3 the cone never binds: the friction stride is the held-toe stride."""
    z1, rec1 = stride_map(ROBOT, orbit35.state, orbit35.params, **orbit35.map_options)
    z2, rec2 = stride_map(with_mu(1e3), orbit35.state, orbit35.params, contact="friction", **orbit35.map_options)
    assert np.max(np.abs(z1.to_vector() - z2.to_vector())) < 1e-9
    assert rec2.contact == "friction"
    assert all(st.stuck is True and st.contact == "friction" for st in rec2.stances)
    assert all(im.modes == ("stick", "stick") and im.slid is False for im in rec2.impacts)
    for a, b in zip(rec1.impacts, rec2.impacts):
        assert abs(a.toe_work - b.toe_work) < 1e-9 and b.toe_work < 0.0
        assert np.max(np.abs(a.toe_impulse - b.toe_impulse)) < 1e-9
    for a, b in zip(rec1.stances, rec2.stances):
        assert abs(a.demand - b.demand) < 1e-9
        # the proportional force's ratio is |I_x / I_y| throughout: the run's demand is the plan's
        assert abs(b.demand - b.friction.mu) < 1e-9
    assert abs(rec2.energy.residual - rec1.energy.residual) < 1e-9


def test_bqr3_mu_slides_at_the_front_touchdown(orbit35):
    """BQR3's mu = 0.8: the stances ask 0.13 and 0.10, but the front touch-down's pinned
    impulse asks 0.866: that impact slides, the toes leave it sliding: infeasible, "slide"."""
    rec = orbit35.record
    assert ROBOT.limits.mu == 0.8
    assert max(st.demand for st in rec.stances) < 0.2
    front = rec.impacts[0]
    assert front.pair == "front" and front.friction_ratio > 0.85
    assert rec.friction_demand == front.friction_ratio
    with pytest.raises(InfeasibleStep) as err:
        stride_map(ROBOT, orbit35.state, orbit35.params, contact="friction", **orbit35.map_options)
    assert err.value.reason.startswith("slide")
    assert "front" in err.value.reason and "touch-down" in err.value.reason


def test_mu_either_side_of_the_demand(orbit35):
    """Just above the stride's demand the friction stride is the held one; just below the
    binding touch-down it slides; just below a stance's demand that stance slides."""
    demand = orbit35.record.friction_demand
    z1, _ = stride_map(ROBOT, orbit35.state, orbit35.params, **orbit35.map_options)
    z2, rec2 = stride_map(with_mu(1.001 * demand), orbit35.state, orbit35.params, contact="friction",
                          **orbit35.map_options)
    assert np.max(np.abs(z1.to_vector() - z2.to_vector())) < 1e-9
    assert all(st.stuck for st in rec2.stances)
    with pytest.raises(InfeasibleStep) as err:
        stride_map(with_mu(0.999 * demand), orbit35.state, orbit35.params, contact="friction", **orbit35.map_options)
    assert err.value.reason.startswith("slide: the front toes")
    back = orbit35.record.stances[0]
    with pytest.raises(InfeasibleStep) as err:
        stride_map(with_mu(0.99 * back.demand), orbit35.state, orbit35.params, contact="friction",
                   **orbit35.map_options)
    assert err.value.reason.startswith("slide BL, BR") and "back stance" in err.value.reason


def test_impacts_never_gain_energy(orbit35):
    """Random perturbations of the orbit: every feasible friction stride's touch-downs take
    energy (the ground's impulses do no positive work)."""
    rng = np.random.default_rng(7)
    smap = StrideMap(with_mu(0.9), **orbit35.map_options, contact="friction")
    z0 = smap.vector(orbit35.state)
    seen = 0
    for _ in range(8):
        z = z0 + 1e-2 * rng.standard_normal(len(z0)) * np.maximum(1.0, np.abs(z0))
        try:
            smap(z, orbit35.params.to_vector())
        except InfeasibleStep:
            continue
        seen += 1
        for im in smap.last_record.impacts:
            assert im.toe_work <= 0.0
    assert seen >= 2


def test_periodic_orbit_on_coulomb_ground(orbit30):
    """At 3.0 m/s the held orbit asks at most 0.73 < 0.8 (front touch-down): it is also the
    orbit on BQR3's Coulomb ground, a fixed point of the friction map, and the friction
    solve returns it."""
    rec = orbit30.record
    assert rec.friction_demand < ROBOT.limits.mu
    z1, rec1 = stride_map(ROBOT, orbit30.state, orbit30.params, contact="friction", **orbit30.map_options)
    assert np.max(np.abs(z1.to_vector() - orbit30.state.to_vector())) < 1e-9
    assert all(st.stuck for st in rec1.stances) and not any(im.slid for im in rec1.impacts)
    orbit = find_periodic_stride(ROBOT, 3.0, contact="friction", guess=orbit30)
    assert orbit.contact == "friction" and orbit.map_options["contact"] == "friction"
    assert orbit.residual < 1e-9
    assert np.max(np.abs(orbit.state.to_vector() - orbit30.state.to_vector())) < 1e-9
    assert np.max(np.abs(orbit.params.to_vector() - orbit30.params.to_vector())) < 1e-9
    assert orbit.record.contact == "friction"


def test_bad_contact_is_named(orbit35):
    with pytest.raises(ValueError, match="contact must be one of"):
        stride_map(ROBOT, orbit35.state, orbit35.params, contact="coulomb", **orbit35.map_options)
    with pytest.raises(ValueError, match="contact must be one of"):
        StrideMap(ROBOT, contact=None)
    with pytest.raises(ValueError, match="robot.limits"):
        StrideMap(ROBOT.replace(limits=None), contact="friction")
    with pytest.raises(ValueError, match="jacobian='exact'"):
        find_periodic_stride(ROBOT, 3.5, contact="friction", jacobian="exact")
    smap = StrideMap(ROBOT, **orbit35.map_options, contact="friction")
    with pytest.raises(ValueError, match="central differences"):
        stride_state_jacobian(smap, smap.vector(orbit35.state), orbit35.params.to_vector())


def test_early_liftoff_is_infeasible(orbit35):
    """A planned force whose normal part reaches zero mid-stance (a full sine wave): the
    Coulomb toes let go there, before the planned end: infeasible, "lift-off"."""
    from flexspine.constraints import JointLock
    from flexspine.stance import stance_drive
    from flexspine.stride.map import _coulomb_run
    from flexspine.takeoff.forces import planned_force

    q0, qd0 = orbit35.state.to_q(ROBOT)
    T = orbit35.params.back_duration
    force = planned_force("proportional", 0.7 / T, T, [orbit35.params.back_impulse_x, orbit35.params.back_impulse_y])
    drive = stance_drive(force, ROBOT.com(q0), ROBOT.com_velocity(q0, qd0), ROBOT.total_mass, ROBOT.g,
                         stance=("BL", "BR"))
    rows = [JointLock(k, float(q0[k])) for k in range(3, 8)]
    with pytest.raises(InfeasibleStep) as err:
        # the run goes past the planned normal force's zero; the stance would last T
        _coulomb_run(ROBOT, "back stance", (2, 3), q0, qd0, rows, drive, 0.0, 0.75 * T, 5e-4, 1e3, 0.0, T)
    assert err.value.reason.startswith("lift-off: toe B")
    # where the planned lambda_y (the law's total normal force) crosses zero, found here by Brent's method
    from scipy.optimize import brentq

    grid = np.linspace(0.0, 0.75 * T, 400)
    fy = np.array([float(force.y(t)) for t in grid])
    k = int(np.argmax(fy < 0.0))
    t_zero = brentq(lambda t: float(force.y(t)), grid[k - 1], grid[k], xtol=1e-14)
    t_off = float(re.search(r"at t = ([0-9.e-]+) s", err.value.reason).group(1))
    assert abs(t_off - t_zero) < 1e-6


def test_painleve_is_infeasible():
    """docs/contact.md's classic case: the locked robot sliding backward on one toe has no
    consistent contact mode above mu_P = (I_G / m + r_x^2) / (r_x r_y) (computed here from
    the robot's momentum): a stance run there is infeasible, "painleve"; just below it slides."""
    from flexspine import JointLock
    from flexspine.stride.map import _coulomb_run

    q = np.array([0, .5, 0, 0, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8])
    q[1] -= ROBOT.toe_positions(q)[2, 1]
    locks = [JointLock(k, q[k]) for k in range(3, 12)]
    spin = np.zeros(12)
    spin[2] = 1.0
    G = ROBOT.com(q)
    spin[0:2] = (-(q[1] - G[1]), q[0] - G[0])
    I_G = ROBOT.momentum(q, spin)[2]
    r = ROBOT.toe_positions(q)[2] - G
    mu_P = (I_G / ROBOT.total_mass + r[0] ** 2) / (r[0] * r[1])
    back = np.zeros(12)
    back[0] = -1.0
    with pytest.raises(InfeasibleStep) as err:
        _coulomb_run(ROBOT, "back stance", (2,), q, back, locks, None, 0.0, 0.01, 1e-4, 1.01 * mu_P, 0.0, 0.01)
    assert err.value.reason.startswith("painleve") and "inconsistent" in err.value.reason
    with pytest.raises(InfeasibleStep) as err:
        _coulomb_run(ROBOT, "back stance", (2,), q, back, locks, None, 0.0, 0.01, 1e-4, 0.99 * mu_P, 0.0, 0.01)
    assert err.value.reason.startswith("slide BL")
