"""Periodic strides across robots: the continuation in the robot's parameters (docs/stride.md, "Across robots").

One real continuation (BQR3's rigid bound at 3.5 m/s to a random robot, RK4 step 2 ms, the exact
Jacobian), checked with the end robot's own stride map; the step control and the spring's path
with a stand-in solver (no stride is solved).
"""

import math
import types

import numpy as np
import pytest

import flexspine
from flexspine.numerics.periodic import PeriodicOrbitError
from flexspine.stride import robot_path as rp
from flexspine.stride.family import k_s_law
from flexspine.stride.map import StrideMap
from flexspine.stride.periodic import find_periodic_stride
from flexspine.studies.compare_spines import random_robots

SPEED = 3.5
CHEAP = {"dt": 2e-3, "jacobian": "exact"}


@pytest.fixture(scope="module")
def ends():
    a, b = random_robots(2, seed=0)
    rigid = find_periodic_stride(a, SPEED, spine="rigid", n_returns=1, **CHEAP)
    return a, b, rigid


def _map_residual(robot, orbit):
    """|P(z*) - z*| with the robot's own stride map at the orbit's options."""
    m = StrideMap(robot, **orbit.map_options)
    z = m.vector(orbit.state)
    return float(np.linalg.norm(m(z, orbit.params.to_vector()) - z)), m.last_record


def test_a_rigid_orbit_is_carried_to_a_random_robot(ends):
    a, b, rigid = ends
    path = []
    out = rp.robot_continuation(a, b, rigid, SPEED, jacobian="exact", path=path)
    residual, rec = _map_residual(b, out)
    assert residual <= 1e-9                                    # periodic for robot B's own map
    assert rec.average_speed == pytest.approx(SPEED, abs=1e-8)
    assert _map_residual(a, out)[0] > 1e-4                      # and not robot A's orbit any more
    assert np.max(np.abs(out.state.to_vector() - rigid.state.to_vector())) > 1e-3
    assert path[0]["s"] == 0.0 and path[-1]["s"] == 1.0
    assert all(p1["s"] > p0["s"] for p0, p1 in zip(path, path[1:]) if "failed" not in p1)


def test_s_zero_gives_a_s_own_orbit(ends):
    a, b, rigid = ends
    out = rp.robot_continuation(a, b, rigid, SPEED, to=0.0, jacobian="exact")
    assert np.allclose(out.state.to_vector(), rigid.state.to_vector(), rtol=0, atol=1e-9)
    assert np.allclose(out.params.to_vector(), rigid.params.to_vector(), rtol=0, atol=1e-9)
    assert _map_residual(a, out)[0] <= 1e-9


def test_interpolated_robots():
    a, b = random_robots(2, seed=3)
    assert rp.interpolate_robot(a, b, 0.0) is a
    end = rp.interpolate_robot(a, b, 1.0)
    assert end == b and end.limits is b.limits
    mid = rp.interpolate_robot(a, b, 0.25, k_s=50.0)
    assert mid.m_bF == pytest.approx(0.75 * a.m_bF + 0.25 * b.m_bF, rel=1e-15)
    assert mid.J_bF == pytest.approx(0.75 * a.J_bF + 0.25 * b.J_bF, rel=1e-15) and mid.k_s == 50.0


@pytest.mark.parametrize("kwargs, match", [
    ({"design": "passive"}, "the orbit is a rigid orbit"),
    ({"design": "flexible"}, "design must be one of"),
    ({"to": 1.5}, r"to must be a fraction .* in \[0, 1\]"),
    ({"to": -0.1}, r"to must be a fraction .* in \[0, 1\]"),
    ({"to": float("nan")}, r"to must be a fraction"),
    ({"step": 0.0}, "min_step <= step <= max_step"),
    ({"min_step": 0.5, "step": 0.25}, "min_step <= step <= max_step"),
    ({"k_s": -1.0}, "k_s must be a finite stiffness"),
    ({"speed": 12.0}, "speed must be an average speed"),
    ({"max_iter": 0}, "max_iter must be an int"),
    ({"guess": None}, "guess is set by the continuation"),
])
def test_bad_input_is_refused(kwargs, match):
    a, b = random_robots(2, seed=0)
    orbit = types.SimpleNamespace(state=flexspine.stride.SectionState.from_vector(np.zeros(12)),
                                  params=flexspine.stride.StrideParams(*([0.05] * 13)),
                                  map_options={"spine": "rigid", "dt": 2e-3})
    speed = kwargs.pop("speed", SPEED)
    with pytest.raises(ValueError, match=match):
        rp.robot_continuation(a, b, orbit, speed, **kwargs)


def test_no_orbit_and_no_robot_are_refused():
    a, b = random_robots(2, seed=0)
    with pytest.raises(ValueError, match="orbit: no orbit to continue"):
        rp.robot_continuation(a, b, None, SPEED)
    with pytest.raises(ValueError, match="robot_b must be a flexspine.Robot"):
        rp.robot_continuation(a, {"m_bB": 1.0}, None, SPEED)
    with pytest.raises(ValueError, match="does not say its design"):
        rp.robot_continuation(a, b, (np.zeros(12), np.full(15, 0.05)), SPEED)
    with pytest.raises(ValueError, match="must be a PeriodicStride"):
        rp.robot_continuation(a, b, object(), SPEED)
    with pytest.raises(ValueError, match=r"s must be a fraction"):
        rp.interpolate_robot(a, b, 2.0)


def _stand_in(monkeypatch, fails, calls, iterations=5, options_seen=None):
    """find_periodic_stride and family's step solve replaced: a step to s in ``fails(s, h)`` raises."""
    a, b = random_robots(2, seed=0)
    state = {"s": 0.0}
    calls_options = options_seen if options_seen is not None else []

    def orbit(robot):
        return types.SimpleNamespace(search=None, orbit=types.SimpleNamespace(iterations=iterations), robot=robot)

    def first(robot, speed, **kw):
        calls.append((0.0, float(robot.k_s)))
        return orbit(robot)

    def step(robot, spine, speed, guess, options, reuse=False):
        calls_options.append(dict(options))
        s = round((robot.m_bF - a.m_bF) / (b.m_bF - a.m_bF), 12)       # the fraction, from one mass
        assert robot == rp.interpolate_robot(a, b, s, k_s=robot.k_s)
        calls.append((s, float(robot.k_s)))
        if fails(s, s - state["s"]):
            raise PeriodicOrbitError("a stand-in failure")
        state["s"] = s
        return orbit(robot)

    monkeypatch.setattr(rp, "find_periodic_stride", first)
    monkeypatch.setattr(rp, "_solve", step)
    return a, b


def test_a_failed_step_is_halved_and_an_easy_one_grows(monkeypatch):
    calls = []
    # every step longer than 0.1 fails: 0.25 -> 0.125 -> 0.0625 (ok, hard: stays), ...
    a, b = _stand_in(monkeypatch, lambda s, h: h > 0.1, calls)
    rp.robot_continuation(a, b, (np.zeros(12), np.full(15, 0.05)), SPEED, design="rigid", widen=False)
    s_tried = [c[0] for c in calls]
    assert s_tried[:4] == [0.0, 0.25, 0.125, 0.0625]
    assert s_tried[-1] == 1.0 and all(abs(y - x - 0.0625) < 1e-12 for x, y in zip(s_tried[3:], s_tried[4:]))
    calls.clear()
    a, b = _stand_in(monkeypatch, lambda s, h: False, calls, iterations=2)      # easy: 0.25, then 0.5 (max)
    rp.robot_continuation(a, b, (np.zeros(12), np.full(15, 0.05)), SPEED, design="rigid")
    assert [c[0] for c in calls] == [0.0, 0.25, 0.75, 1.0]


def test_a_continuation_that_stops_names_the_fraction_reached(monkeypatch):
    calls = []
    a, b = _stand_in(monkeypatch, lambda s, h: s > 0.52, calls)
    with pytest.raises(PeriodicOrbitError, match=r"reached s = 0\.5 of 1 .*a stand-in failure"):
        rp.robot_continuation(a, b, (np.zeros(12), np.full(15, 0.05)), SPEED, design="rigid", min_step=1 / 16,
                              widen=False)
    # halved from 0.25 to 1/16 before it gives up: s = 0.75, 0.625, 0.5625 tried after 0.5
    assert [c[0] for c in calls][-3:] == [0.75, 0.625, 0.5625]


def test_a_failed_step_is_widened_before_it_is_halved(monkeypatch):
    from flexspine.stride.periodic import DEFAULT_SEARCH_FREE

    calls, options = [], []
    # the narrow search (the square problem's two parameters) fails at s = 0.25; the wide one does not
    a, b = _stand_in(monkeypatch, lambda s, h: False, calls, options_seen=options)
    inner = rp._solve

    def narrow_fails(robot, spine, speed, guess, opts, reuse=False):
        if "search_free" not in opts and not calls[1:]:
            calls.append(("narrow failed",))
            raise PeriodicOrbitError("a stand-in failure")
        return inner(robot, spine, speed, guess, opts, reuse)
    monkeypatch.setattr(rp, "_solve", narrow_fails)
    path = []
    rp.robot_continuation(a, b, (np.zeros(12), np.full(15, 0.05)), SPEED, design="rigid", path=path)
    assert calls[1] == ("narrow failed",) and calls[2][0] == 0.25
    assert options[0]["search_free"] == DEFAULT_SEARCH_FREE and "search_free" not in options[1]
    assert path[1] == {"s": 0.25, "failed": "a stand-in failure", "widen": True} and path[2]["s"] == 0.25
    with pytest.raises(ValueError, match="widen must be True or False"):
        rp.robot_continuation(a, b, (np.zeros(12), np.full(15, 0.05)), SPEED, design="rigid", widen=1)


def test_the_passive_spring_follows_eq_21_along_the_path(monkeypatch):
    calls = []
    a, b = _stand_in(monkeypatch, lambda s, h: False, calls)
    orbit = {"state": np.zeros(12), "params": np.full(15, 0.05), "map_options": {"spine": "passive"}, "k_s": 300.0}
    rp.robot_continuation(a, b, orbit, SPEED)
    ks = dict(calls)
    assert ks[0.0] == 300.0                                   # the orbit's own spring at A
    assert ks[1.0] == pytest.approx(k_s_law(b, SPEED), rel=1e-12)   # eq. 21's at B
    law_a = k_s_law(a, SPEED)
    mid = rp.interpolate_robot(a, b, 0.5, k_s=0.0)
    assert ks[0.5] == pytest.approx(k_s_law(mid, SPEED) + 0.5 * (300.0 - law_a), rel=1e-12)
    calls.clear()
    a, b = _stand_in(monkeypatch, lambda s, h: False, calls)
    rp.robot_continuation(a, b, orbit, SPEED, k_s=500.0)       # a given end stiffness: the straight line
    assert dict(calls)[1.0] == pytest.approx(500.0) and dict(calls)[0.5] == pytest.approx(400.0)
    assert not math.isnan(dict(calls)[0.25])
