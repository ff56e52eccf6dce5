"""Periodic strides inside the touch-down cone (docs/stride.md, "Strides inside the touch-down cone").

The default 3.5 m/s rigid orbit of BQR3 is periodic but its pinned front touch-down asks
|P_x| / P_y = 0.87 of the ground, more than the toes' mu = 0.8 (a limit flag). With
``within_limits=True`` the solve holds that ratio at mu (1 - margin) as an equation, the front
touch-down hip angle freed. What is asserted is measured on the returned stride by
re-simulating it with ``stride_map`` (not read back from the solver): periodicity, the average
speed, the ratio at the front touch-down (from the impact's own impulses), no limit flag, and
the plain orbit's flag reproduced beside it.
"""

import dataclasses

import numpy as np
import pytest

import flexspine
from flexspine.numerics.periodic import PeriodicOrbitError
from flexspine.stride import SectionState, StrideMap, StrideParams, find_periodic_stride, stride_map
from flexspine.stride.periodic import CONE_FREE, InfeasibleStride

# the default 3.5 m/s rigid orbit (find_periodic_stride(Robot.bqr3(), 3.5)) rounded to four decimals,
# as tests/test_stride_orbit.py starts from it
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
def plain(robot, near):
    return find_periodic_stride(robot, 3.5, spine="rigid", guess=near, n_returns=1)


@pytest.fixture(scope="module")
def inside(robot, plain):
    return find_periodic_stride(robot, 3.5, spine="rigid", guess=plain, within_limits=True, n_returns=5)


def _ratio(robot, impact):
    """|P_x| / P_y of a touch-down from its own impulses: M (qd+ - qd-) = J_toes^T P + (servo rows), so
    the toes' part is read from the impact record's toe impulse, checked against the momentum jump."""
    P = np.asarray(impact.toe_impulse, dtype=float)
    # the horizontal momentum jump of the whole robot is the toes' horizontal impulse
    m = float(robot.total_mass)
    v_minus = np.asarray(robot.com_velocity(impact.q, impact.qd_minus), dtype=float)
    v_plus = np.asarray(robot.com_velocity(impact.q, impact.qd_plus), dtype=float)
    assert m * (v_plus - v_minus) == pytest.approx(P, abs=1e-7)
    return abs(P[0]) / P[1]


def test_the_plain_orbit_leaves_the_cone_and_is_flagged(robot, plain):
    mu = robot.limits.mu
    assert plain.residual < 1e-9
    ratio = _ratio(robot, plain.record.impacts[0])
    assert ratio > mu
    assert plain.flags == (f"front touch-down impulse needs mu = {ratio:.3g} > the toes' mu = {mu:.3g}",)


def test_the_stride_inside_the_cone_is_periodic_and_unflagged(robot, plain, inside):
    mu = robot.limits.mu
    assert inside.within_limits and inside.flags == ()
    assert inside.plain_flags == plain.flags
    assert inside.free == ("back_impulse_x", "front_impulse_y", CONE_FREE["front"])
    assert inside.equations["front_touchdown_ratio"] == pytest.approx(0.8 * 0.99, abs=0)
    assert inside.residual < 1e-9
    # re-simulated: periodic, at the speed, the ratio at mu (1 - 0.01) to 1e-9, both touch-downs in the cone
    z1, rec = stride_map(robot, inside.state, inside.params, **inside.map_options)
    m = StrideMap(robot, spine="rigid")
    assert np.max(np.abs(m.vector(z1) - m.vector(inside.state))) < 1e-9
    assert rec.average_speed == pytest.approx(3.5, abs=1e-9)
    assert _ratio(robot, rec.impacts[0]) == pytest.approx(mu * 0.99, abs=1e-9)
    assert _ratio(robot, rec.impacts[1]) < mu
    assert rec.flags == ()
    assert all(st.friction.mu < mu for st in rec.stances)
    # the touch-down angle moved (it is what was freed), the orbit still a bound of the same kind
    assert inside.params.a_hF_td != pytest.approx(plain.params.a_hF_td, abs=1e-3)
    assert inside.spectral_radius > 1.0
    assert inside.returns.growth_rate == pytest.approx(inside.spectral_radius, rel=0.10)
    assert abs(rec.energy.residual) <= 1e-6 * rec.energy.scale


def test_the_stride_inside_the_cone_runs_on_coulomb_toes(robot, inside):
    """Its pinned impulses inside the cone, the stride is the same on BQR3's Coulomb ground (mu = 0.8): the
    frictional stride map (sliding allowed) returns the held stride's next section state, the toes sticking."""
    held, _ = stride_map(robot, inside.state, inside.params, **inside.map_options)
    opts = dict(inside.map_options, contact="friction")
    coulomb, rec = stride_map(robot, inside.state, inside.params, **opts)
    assert np.max(np.abs(coulomb.to_vector() - held.to_vector())) < 1e-8
    assert not any(im.slid for im in rec.impacts)


def test_an_orbit_already_inside_activates_nothing(robot, inside):
    """From the stride inside the cone, the plain problem (its touch-down angle held) is inside already:
    nothing is activated, the plain orbit is returned with no flags to answer."""
    again = find_periodic_stride(robot, 3.5, spine="rigid", guess=inside, within_limits=True, n_returns=1)
    assert again.free == ("back_impulse_x", "front_impulse_y") and "front_touchdown_ratio" not in again.equations
    assert again.flags == () and again.plain_flags == () and again.within_limits
    assert again.residual < 1e-9
    assert np.max(np.abs(again.state.to_vector() - inside.state.to_vector())) < 1e-6


def test_bad_input_is_refused(robot, near):
    with pytest.raises(ValueError, match="within_limits"):
        find_periodic_stride(robot, 3.5, guess=near, within_limits="yes")
    with pytest.raises(ValueError, match="cone_margin"):
        find_periodic_stride(robot, 3.5, guess=near, within_limits=True, cone_margin=1.0)
    with pytest.raises(ValueError, match="cone_margin"):
        find_periodic_stride(robot, 3.5, guess=near, cone_margin=-0.1)
    with pytest.raises(ValueError, match="cone_halvings"):
        find_periodic_stride(robot, 3.5, guess=near, within_limits=True, cone_halvings=-1)
    with pytest.raises(ValueError, match="has none"):
        find_periodic_stride(robot.replace(limits=None), 3.5, guess=near, within_limits=True)
    with pytest.raises(ValueError, match="a_hF_td"):
        find_periodic_stride(robot, 3.5, guess=near, within_limits=True, fixed={"a_hF_td": 4.3})
    with pytest.raises(ValueError, match="cone equations"):
        find_periodic_stride(robot, 3.5, guess=near, within_limits=True, free=("back_impulse_x", "front_impulse_y",
                                                                                "back_impulse_y"),
                             equations={"average_speed": 3.5, "section_pitch": 0.08, "front_touchdown_ratio": 0.7})
    with pytest.raises(ValueError, match="must be > 0"):
        find_periodic_stride(robot, 3.5, guess=near, free=("back_impulse_x", "front_impulse_y", "a_hF_td"),
                             equations={"average_speed": 3.5, "section_pitch": 0.08, "front_touchdown_ratio": 0.0})
    with pytest.raises(ValueError, match="needs a target"):
        find_periodic_stride(robot, 3.5, guess=near, free=("back_impulse_x", "front_impulse_y", "a_hF_td"),
                             equations=("average_speed", "section_pitch", "front_touchdown_ratio"))


def test_no_stride_in_a_cone_too_narrow_is_raised_with_the_binding_limit(robot, plain):
    """mu = 0.2 on the toes: the front touch-down's cone cannot be met within one halving of the step; the
    error names the touch-down cone and carries the periodic stride beyond it (its flag kept)."""
    narrow = robot.replace(limits=dataclasses.replace(robot.limits, mu=0.2))
    with pytest.raises(InfeasibleStride) as info:
        find_periodic_stride(narrow, 3.5, spine="rigid", guess=plain, within_limits=True, n_returns=1,
                             cone_halvings=0, max_iter=4)
    exc = info.value
    assert isinstance(exc, PeriodicOrbitError)
    assert exc.limit.startswith("the touch-down cone (mu = 0.2)")
    assert "no periodic rigid stride at 3.5 m/s inside every limit" in exc.reason
    assert exc.stride is not None and exc.stride.flags and exc.stride.residual < 1e-9
    assert exc.stride.plain_flags == exc.stride.flags and "front touch-down impulse needs mu" in exc.stride.flags[0]
