"""The highest speed the limits allow: the continuation in speed of :func:`flexspine.optimize.top_speed`
(docs/top-speed.md).

The bracket's logic (which speeds are tried, when the step halves, what ends it) is checked against
a hand-worked sequence with a stand-in solver; on BQR3 a coarse continuation (3.5 -> 3.75 m/s) is
checked against what the stride map itself says: the last stride is re-simulated with ``stride_map``
(periodic, at its speed, no limit flag), and the failed speed's binding limit is the project's
``binding_limit`` sentence of the periodic stride beyond it, whose record carries the flags.
"""

import importlib
import json
import math

import numpy as np
import pytest

import flexspine
from flexspine.numerics.periodic import PeriodicOrbitError
from flexspine.optimize import top_speed as top_speed_fn
from flexspine.optimize.top_speed import TRIAL_STATUSES, TopSpeed, _Continuation
from flexspine.stride import SectionState, StrideParams, stride_map
from flexspine.stride.motors import binding_limit
from flexspine.stride.periodic import InfeasibleStride

# the default 3.5 m/s rigid orbit (find_periodic_stride(Robot.bqr3(), 3.5)) rounded to four decimals
# (as tests/test_stride_cone.py starts from it)
Z_NEAR = [0.0802, 0.0, 4.3856, 2.0783, -0.8872, -1.2233, 3.8444, 0.0, 0.0, 0.0, -2.8592, -10.9494]
P_NEAR = [0.0933, 10.4215, 79.6241, 0.1067, -7.8893, 79.0679, 5.0, 4.3856, 1.1964, -0.8724, -1.2233, 0.1845,
          0.2935, 0.8819, 0.8993]


@pytest.fixture(scope="module")
def robot():
    return flexspine.Robot.bqr3()


@pytest.fixture(scope="module")
def coarse(robot):
    near = (SectionState.from_vector(Z_NEAR), StrideParams.from_vector(P_NEAR))
    calls = []
    top = top_speed_fn(robot, start_speed=3.5, orbit=near, step=0.25, min_step=0.25, max_speed=4.0,
                       options={"n_returns": 1}, progress=lambda d, t, label: calls.append((d, t, label)))
    return top, calls


# ------------------------------------------------------------------ the bracket's logic
class _Fake:
    """A stand-in stride: what top_speed reads of one."""

    def __init__(self, v):
        self.average_speed, self.flags, self.cost_of_transport, self.phi_s0 = v, (), 0.3, 0.0


def _fake_solver(monkeypatch, limit_at, no_orbit_at=None):
    """Strides inside every limit below ``limit_at``; above it an InfeasibleStride (a motor binds), and at
    ``no_orbit_at`` a PeriodicOrbitError (no orbit found)."""
    seen = []

    def solve(self, v, guess, warm):
        seen.append((v, None if guess is None else guess.average_speed, warm))
        if no_orbit_at is not None and abs(v - no_orbit_at) < 1e-12:
            raise PeriodicOrbitError("no convergence (stand-in)")
        if v > limit_at:
            raise InfeasibleStride("beyond (stand-in)", limit=f"a motor at {v:g} m/s", stride=None)
        return _Fake(v), None

    monkeypatch.setattr(_Continuation, "solve", solve)
    return seen


def test_halving_sequence(robot, monkeypatch):
    seen = _fake_solver(monkeypatch, limit_at=4.1)
    top = top_speed_fn(robot, start_speed=3.5, step=0.25, min_step=1 / 32)
    # worked by hand: 4.25 fails (step 1/8), 4.125 fails (1/16), 4.0625 ok, 4.125 again from it fails (1/32),
    # 4.09375 ok, 4.125 fails from it: the step would be 1/64 < 1/32, the end
    expected = [3.5, 3.75, 4.0, 4.25, 4.125, 4.0625, 4.125, 4.09375, 4.125]
    assert [t.speed for t in top.trials] == pytest.approx(expected, abs=1e-12)
    assert [v for v, _, _ in seen] == pytest.approx(expected, abs=1e-12)
    # each warm solve starts from the last stride reached; only the first is cold
    assert [g for _, g, _ in seen] == [None, 3.5, 3.75, 4.0, 4.0, 4.0, 4.0625, 4.0625, 4.09375]
    assert [w for _, _, w in seen] == [False] + [True] * 8
    assert top.bracket == (4.09375, 4.125) and top.failed_speed - top.speed < 2 * top.min_step
    assert top.value == 4.09375 and top.source == "continuation" and top.ok
    assert top.failure == "limit" and top.limit == "a motor at 4.125 m/s"
    assert [t.status for t in top.trials].count("ok") == 5
    assert all(t.status in TRIAL_STATUSES for t in top.trials)
    row = top.summary()
    json.dumps(row)                                      # plain values
    assert row["value"] == 4.09375 and row["limit"] == top.limit and len(row["trials"]) == len(expected)
    t3 = row["trials"][3]
    assert (t3["speed"], t3["status"], t3["limit"], t3["start"]) == (4.25, "limit", "a motor at 4.25 m/s", 4.0)


def test_max_speed_reached_and_no_orbit(robot, monkeypatch):
    _fake_solver(monkeypatch, limit_at=9.0)
    top = top_speed_fn(robot, start_speed=3.5, step=0.5, min_step=0.5, max_speed=4.2)
    assert [t.speed for t in top.trials] == pytest.approx([3.5, 4.0, 4.2])
    assert top.value == pytest.approx(4.2) and top.failure == "max_speed" and math.isnan(top.failed_speed)
    _fake_solver(monkeypatch, limit_at=9.0, no_orbit_at=4.0)
    top = top_speed_fn(robot, start_speed=3.5, step=0.5, min_step=0.25, max_speed=4.2)
    assert [t.speed for t in top.trials] == pytest.approx([3.5, 4.0, 3.75, 4.0])
    assert top.bracket == (3.75, 4.0) and top.failure == "no orbit" and top.limit == ""
    assert "no convergence" in top.reason


def test_start_orbit_carries_its_map_options(robot, monkeypatch):
    from flexspine.optimize.stride import StrideOrbit

    seen = []

    def solve(self, v, guess, warm):
        seen.append((dict(self.options), guess))
        return _Fake(v), None

    monkeypatch.setattr(_Continuation, "solve", solve)
    near = (SectionState.from_vector(Z_NEAR), StrideParams.from_vector(P_NEAR))
    start = StrideOrbit(near[0], near[1], {"spine": "rigid", "lift": 0.5, "motor_margin": 0.9, "dt": 5e-4}, 0.43)
    top_speed_fn(robot, orbit=start, max_speed=3.5, options={"lift": 0.4})
    opts, guess = seen[0]
    assert opts == {"lift": 0.4, "motor_margin": 0.9, "dt": 5e-4}          # the given options win; no spine
    assert guess == near


def _optimum(value, ok=True, flags=()):
    """A stand-in speed NLP result (what the acceptance rule reads of one)."""
    from flexspine.optimize import OptimizationResult

    class _Rec:
        pass

    rec = _Rec()
    rec.flags = flags
    return OptimizationResult(problem="stride", design="rigid", objective="speed", value=value, variables={},
                              status="Solve_Succeeded", converged=ok, kkt_residual=1e-9, constraint_violation=0.0,
                              iterations=10, evaluations=20, start_values=(value,), start_spread=0.0, starts_agree=True,
                              resimulated=value, resimulation_error=0.0, feasible=ok, infeasible_reason="",
                              energy=0.0, gradient="implicit", seconds=1.0, detail={"record": rec})


@pytest.mark.parametrize("optimum, source, value", [
    (_optimum(4.3), "optimisation", 4.3),                      # ok, inside every limit, faster: taken
    (_optimum(4.05), "continuation", 4.09375),                 # ok but slower than the continuation's stride
    (_optimum(4.3, ok=False), "continuation", 4.09375),        # not converged
    (_optimum(4.3, flags=("a_kFL beyond",)), "continuation", 4.09375),   # its record is flagged
])
def test_the_speed_nlp_is_taken_only_when_ok(robot, monkeypatch, optimum, source, value):
    module = importlib.import_module("flexspine.optimize.top_speed")    # the package's top_speed is the function

    _fake_solver(monkeypatch, limit_at=4.1)
    monkeypatch.setattr(module, "_speed_nlp", lambda *args: optimum)
    top = top_speed_fn(robot, nlp=True)
    assert top.source == source and top.value == value and top.optimum is optimum
    assert top.bracket == (4.09375, 4.125)                    # the bracket is the continuation's either way


def test_the_speed_nlp_that_does_not_start(robot, monkeypatch):
    module = importlib.import_module("flexspine.optimize.top_speed")    # the package's top_speed is the function

    def fail(*args):
        raise PeriodicOrbitError("no periodic rigid orbit at the warm start's parameters (stand-in)")

    _fake_solver(monkeypatch, limit_at=4.1)
    monkeypatch.setattr(module, "_speed_nlp", fail)
    top = top_speed_fn(robot, nlp=True)
    assert top.optimum is None and top.source == "continuation" and "did not start" in top.nlp_note
    assert top.summary()["nlp_status"] == top.nlp_note and not top.summary()["nlp_ok"]


def test_start_that_fails(robot, monkeypatch):
    _fake_solver(monkeypatch, limit_at=3.0)
    top = top_speed_fn(robot, start_speed=3.5)
    assert not top.ok and math.isnan(top.value) and math.isnan(top.speed) and top.source == ""
    assert top.failure == "start" and top.failed_speed == 3.5 and top.limit == "a motor at 3.5 m/s"
    assert top.stride is None and len(top.trials) == 1


# ------------------------------------------------------------------ BQR3
def test_bqr3_coarse_bracket_against_the_record(robot, coarse):
    top, calls = coarse
    assert isinstance(top, TopSpeed) and top.design == "rigid" and top.ok
    # 3.5 m/s inside every limit (the front cone held), 3.75 m/s from it beyond a knee motor
    assert [(t.speed, t.status) for t in top.trials] == [(3.5, "ok"), (3.75, "limit")]
    assert top.bracket == (3.5, 3.75) and top.value == 3.5 and top.source == "continuation"
    # the last stride, re-simulated by the stride map: periodic, at 3.5 m/s, inside every limit
    s = top.stride
    z1, rec = stride_map(robot, s.state, s.params, **s.map_options)
    assert np.max(np.abs(z1.to_vector() - s.state.to_vector())) < 1e-8
    assert rec.average_speed == pytest.approx(3.5, abs=1e-8)
    assert rec.flags == () and s.within_limits
    assert max(s.touchdown_ratios) <= float(robot.limits.mu)
    # the failed speed: a periodic stride beyond the limits, whose record names what binds
    f = top.failed_stride
    assert top.failure == "limit" and f is not None and f.flags
    assert f.average_speed == pytest.approx(3.75, abs=1e-8)
    assert top.limit == (binding_limit(robot, f.record) or f.flags[0])
    assert top.limit in top.reason
    # progress: the step's halvings, ending done
    assert calls[0][0] == 0 and calls[-1][0] == calls[-1][1] and "highest 3.5" in calls[-1][2]


def test_bqr3_max_speed_from_the_stride(robot, coarse):
    top0, _ = coarse
    top = top_speed_fn(robot, start_speed=3.5, orbit=top0.stride, max_speed=3.5, options={"n_returns": 1})
    assert top.value == 3.5 and top.failure == "max_speed" and math.isnan(top.failed_speed)
    assert len(top.trials) == 1 and top.trials[0].ok
    assert top.stride.cost_of_transport == pytest.approx(top0.stride.cost_of_transport, rel=1e-6)


def test_bqr3_no_orbit_at_the_start(robot):
    top = top_speed_fn(robot, start_speed=3.5, options={"max_iter": 1, "n_returns": 1})
    assert not top.ok and top.failure == "start" and top.trials[0].status == "no orbit" and top.limit == ""


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize("kwargs, match", [
    (dict(design="wavy"), "design must be one of"),
    (dict(start_speed=0.1), "start_speed must lie in"),
    (dict(start_speed=float("nan")), "start_speed must be finite"),
    (dict(step=0.0), "step must be > 0"),
    (dict(step=0.1, min_step=0.2), r"min_step must lie in \(0, step\]"),
    (dict(start_speed=4.0, max_speed=3.0), "max_speed must lie in"),
    (dict(max_speed=12.0), "max_speed must lie in"),
    (dict(k_s=200.0), "k_s is the passive spine's stiffness"),
    (dict(design="passive", k_s=-1.0), "k_s must be > 0"),
    (dict(design="passive", k_s=float("inf")), "k_s must be finite"),
    (dict(amplitude=1.5), "amplitude must lie in"),
    (dict(options={"within_limits": False}), "set by top_speed itself"),
    (dict(options=[1, 2]), "options must be a mapping"),
    (dict(progress=3), "progress must be None or a callable"),
    (dict(orbit="fast"), "orbit must be None, a PeriodicStride"),
])
def test_bad_input(robot, kwargs, match):
    with pytest.raises(ValueError, match=match):
        top_speed_fn(robot, **kwargs)


def test_bad_input_types(robot):
    with pytest.raises(TypeError, match="robot must be a flexspine.Robot"):
        top_speed_fn("bqr3")
    with pytest.raises(TypeError, match="nlp must be True or False"):
        top_speed_fn(robot, nlp="yes")
    with pytest.raises(ValueError, match=r"warm_max_iter must be an integer in \[1, 10000\]"):
        top_speed_fn(robot, warm_max_iter=0)
    with pytest.raises(TypeError, match="nlp_max_iter must be an integer"):
        top_speed_fn(robot, nlp_max_iter=1.5)
    with pytest.raises(ValueError, match="no limits|has none"):
        top_speed_fn(robot.replace(limits=None))
    with pytest.raises(TypeError):      # an option find_periodic_stride does not know
        top_speed_fn(robot, options={"no_such_option": 1})
