"""The study's passive stride rows: the start ladder, eq. 21's k_s fixed then free, the grid last, robot
0's optimum handed to the other robots, and the highest speed's second start (docs/compare-spines.md).

optimize_stride, the stored bound's solve, the robot continuation and top_speed are stand-ins that
record what they are given (no stride is solved).
"""

import importlib
import math
import types

import numpy as np
import pytest

import flexspine
import flexspine.optimize.stride as st
from flexspine.numerics.periodic import PeriodicOrbitError
from flexspine.stride.family import k_s_law
from flexspine.studies import compare_spines as cs

BQR3 = flexspine.Robot.bqr3()
OTHER = cs.random_robots(2, seed=0)[1]


def _result(design, value, *, ok=True, k_s=None, optimum=None):
    from flexspine.optimize.result import OptimizationResult
    from flexspine.stride.state import SectionState, StrideParams

    params = StrideParams(*([0.05] * 13))
    detail = {"section_state": SectionState.from_vector(np.full(12, 0.0 if design == "rigid" else 0.1)),
              "orbit": cs.WarmOrbit(SectionState.from_vector(np.zeros(12)), params, {"dt": 5e-4}),
              "k_s": float(k_s if k_s is not None else 1e4)}
    if ok:
        detail["optimum_orbit"] = optimum
    return OptimizationResult(
        problem="stride", design=design, objective="cot", value=value if ok else math.nan,
        variables={"back_duration": 0.06}, status="Solve_Succeeded" if ok else "Restoration_Failed",
        converged=ok, kkt_residual=1e-9 if ok else 0.5, constraint_violation=1e-12, iterations=10, evaluations=10,
        start_values=(value,), start_spread=0.0, starts_agree=True, resimulated=value,
        resimulation_error=1e-5 if ok else math.inf, feasible=ok,
        infeasible_reason="" if ok else "no start converged (Restoration_Failed)", energy=300.0,
        gradient="implicit", seconds=1.0, detail=detail)


def _fake(calls, *, fixed_ok=True, free_ok=True, free_value=0.0938, no_orbit=()):
    """optimize_stride's stand-in: records (design, k_s, the orbit); the passive value by k_s."""

    def optimize_stride(robot, speed, *, design="rigid", objective="cot", orbit=None, k_s=None, **kw):
        calls.append((design, k_s, orbit))
        if orbit is not None and any(orbit is o for o in no_orbit):
            raise PeriodicOrbitError("no periodic passive orbit at the warm start's parameters")
        if design == "rigid":
            return _result("rigid", 0.1422, optimum=("rigid optimum",))
        if k_s is None:
            return _result("passive", free_value, ok=free_ok, k_s=339.0, optimum=("free optimum",))
        if k_s in cs.STRIDE_GRID:
            return _result("passive", {1e3: 0.18, 1e4: 0.21}[k_s], k_s=k_s, optimum=("grid optimum", k_s))
        return _result("passive", 0.0940, ok=fixed_ok, k_s=k_s, optimum=("eq. 21 optimum", k_s))
    return optimize_stride


def _passive(rows):
    return next(r for r in rows if r["design"] == "passive" and r["problem"] == "stride")


def _warm_passive(k_s=131.4):
    from flexspine.stride.state import SectionState, StrideParams

    return cs.WarmOrbit(SectionState.from_vector(np.full(12, 0.1)), StrideParams(*([0.05] * 13)),
                        {"dt": 5e-4, "lift": 0.5, "spine": "passive"}, k_s).to_json()


@pytest.fixture
def bound(monkeypatch):
    """The stored section bound's stand-in: records (robot, speed), returns a marker orbit."""
    seen = []
    marker = types.SimpleNamespace(name="stored bound")

    def section_bound(robot, speed):
        seen.append((robot, speed))
        return marker if robot.replace(k_s=0.0) == BQR3 and speed == 2.5 else None
    monkeypatch.setattr(cs, "_section_bound", section_bound)
    return seen, marker


@pytest.fixture
def continuation(monkeypatch):
    """flexspine.stride.robot_path.robot_continuation's stand-in."""
    seen = []
    marker = types.SimpleNamespace(name="continued")
    state = {"fail": False}

    def robot_continuation(robot_a, robot_b, orbit, speed, **kw):
        seen.append((robot_a, robot_b, orbit, speed, kw))
        if state["fail"] is True or (callable(state["fail"]) and state["fail"](orbit)):
            raise PeriodicOrbitError("the robot continuation reached s = 0.4375 of 1 (a stand-in)")
        return marker
    monkeypatch.setattr(importlib.import_module("flexspine.stride.robot_path"), "robot_continuation",
                        robot_continuation)
    return seen, marker, state


def test_bqr3_starts_from_the_stored_bound_at_eq_21_then_k_s_free(monkeypatch, bound):
    calls = []
    monkeypatch.setattr(st, "optimize_stride", _fake(calls))
    rows = cs.stride_rows(0, BQR3, 2.5, ["rigid", "passive"])
    k21 = k_s_law(BQR3, 2.5)
    passive = [c for c in calls if c[0] == "passive"]
    assert [(k, o) for _, k, o in passive] == [(k21, bound[1]), (None, ("eq. 21 optimum", k21))]
    pas = _passive(rows)
    assert pas["ok"] and pas["k_s_mode"] == "free" and pas["value"] == 0.0938 and pas["k_s"] == 339.0
    assert pas["start"].startswith("the stored section bound at eq. 21's k_s")
    assert pas["passive_tried"] == ("start: the stored section bound at eq. 21's k_s; k_s=131.4 (eq. 21): 0.094; "
                                    "free: 0.0938")


def test_the_fixed_eq_21_row_stands_where_k_s_free_is_not_ok(monkeypatch, bound):
    calls = []
    monkeypatch.setattr(st, "optimize_stride", _fake(calls, free_ok=False))
    pas = _passive(cs.stride_rows(0, BQR3, 2.5, ["rigid", "passive"]))
    assert pas["ok"] and pas["k_s_mode"] == "fixed" and pas["value"] == 0.094
    assert pas["k_s"] == pytest.approx(k_s_law(BQR3, 2.5))
    assert "free: nan (not ok: no start converged (Restoration_Failed))" in pas["passive_tried"]
    # neither the grid nor the default start: the ladder's start gave an ok row
    passive = [c for c in calls if c[0] == "passive"]
    assert len(passive) == 2 and all(k not in cs.STRIDE_GRID and o is not None for _, k, o in passive)


def test_a_warm_passive_orbit_comes_before_the_stored_bound(monkeypatch, bound):
    calls = []
    monkeypatch.setattr(st, "optimize_stride", _fake(calls, free_value=0.0941))
    pas = _passive(cs.stride_rows(0, BQR3, 2.5, ["rigid", "passive"], warm={"passive": _warm_passive(300.0)}))
    first = [c for c in calls if c[0] == "passive"][0]
    assert isinstance(first[2], cs.WarmOrbit) and first[2].k_s == 300.0 and first[1] == k_s_law(BQR3, 2.5)
    assert bound[0] == []                                       # the stored bound was not made
    assert pas["k_s_mode"] == "fixed" and pas["value"] == 0.094   # fixed 0.0940 below free 0.0941
    assert pas["start"].startswith("the warm passive orbit")


def test_another_robot_continues_robot_0_s_passive_optimum(monkeypatch, bound, continuation):
    calls = []
    monkeypatch.setattr(st, "optimize_stride", _fake(calls))
    warm = {"rigid": _warm_passive(), "passive": _warm_passive(131.4)}
    pas = _passive(cs.stride_rows(1, OTHER, 2.5, ["rigid", "passive"], warm=warm, warm_robot=BQR3))
    seen, marker, _ = continuation
    assert len(seen) == 1
    robot_a, robot_b, orbit, speed, kw = seen[0]
    assert robot_a == BQR3.replace(k_s=131.4) and robot_b is OTHER and speed == 2.5   # at the orbit's own k_s
    assert kw == {"design": "passive", "jacobian": "exact"}
    assert isinstance(orbit, cs.WarmOrbit) and orbit.k_s == 131.4
    passive = [c for c in calls if c[0] == "passive"]
    assert passive[0][1:] == (k_s_law(OTHER, 2.5), marker)      # eq. 21 of this robot, from the continued orbit
    assert pas["ok"] and pas["start"].startswith("robot 0's passive optimum continued to this robot")
    assert bound[0] == []                                       # robot 0's warm orbit is not this robot's own


def test_a_warm_orbit_without_its_k_s_is_continued_from_eq_21_at_robot_0(monkeypatch, bound, continuation):
    monkeypatch.setattr(st, "optimize_stride", _fake([]))
    cs.stride_rows(1, OTHER, 2.5, ["rigid", "passive"], warm={"passive": _warm_passive(None)}, warm_robot=BQR3)
    robot_a = continuation[0][0][0]
    assert robot_a.replace(k_s=0.0) == BQR3 and robot_a.k_s == pytest.approx(k_s_law(BQR3, 2.5))


def test_a_failed_continuation_falls_back_to_the_rigid_optimum_and_says_so(monkeypatch, bound, continuation):
    calls = []
    continuation[2]["fail"] = True
    monkeypatch.setattr(st, "optimize_stride", _fake(calls, fixed_ok=False))
    pas = _passive(cs.stride_rows(1, OTHER, 2.5, ["rigid", "passive"], warm={"passive": _warm_passive()},
                                  warm_robot=BQR3))
    passive = [c for c in calls if c[0] == "passive"]
    # from this case's rigid optimum (its journalled form: phi_S = 0 at rest) at eq. 21's k_s of this robot
    assert passive[0][1] == k_s_law(OTHER, 2.5) and isinstance(passive[0][2], cs.WarmOrbit)
    assert passive[0][2].state.phi_S == 0.0 and passive[0][2].k_s is None
    assert pas["passive_tried"].startswith("the robot continuation of robot 0's passive optimum: the robot "
                                           "continuation reached s = 0.4375")
    assert "the robot continuation of robot 0's stored section bound: the robot continuation reached" \
        in pas["passive_tried"]
    assert "start: this case's rigid optimum (phi_S = 0 at rest)" in pas["passive_tried"]
    assert "free: not tried (the eq. 21 solve did not converge)" in pas["passive_tried"]
    # the grid comes last, from the same start, and gives the row
    assert [c[1] for c in passive][-2:] == [1e3, 1e4]
    assert pas["ok"] and pas["k_s_mode"] == "fixed" and pas["k_s"] == 1e3 and pas["value"] == 0.18


def test_where_the_optimum_does_not_continue_robot_0_s_stored_bound_does(monkeypatch, bound, continuation):
    calls = []
    seen, marker, state = continuation
    state["fail"] = lambda orbit: isinstance(orbit, cs.WarmOrbit)       # the optimum's continuation stops
    monkeypatch.setattr(st, "optimize_stride", _fake(calls))
    pas = _passive(cs.stride_rows(1, OTHER, 2.5, ["rigid", "passive"], warm={"passive": _warm_passive()},
                                  warm_robot=BQR3))
    assert [type(o) for _, _, o, _, _ in seen] == [cs.WarmOrbit, types.SimpleNamespace]
    robot_a, robot_b, orbit, _, _ = seen[1]
    assert orbit is bound[1] and robot_a.k_s == pytest.approx(k_s_law(BQR3, 2.5)) and robot_b is OTHER
    assert bound[0] == [(BQR3, 2.5)]                             # robot 0's bound, not this robot's
    assert [c[1:] for c in calls if c[0] == "passive"][0] == (k_s_law(OTHER, 2.5), marker)
    assert pas["ok"] and pas["start"].startswith("robot 0's stored section bound continued to this robot")


def test_robot_0_without_a_passive_optimum_leaves_the_row_without_that_start(monkeypatch, bound, continuation):
    calls = []
    monkeypatch.setattr(st, "optimize_stride", _fake(calls))
    pas = _passive(cs.stride_rows(1, OTHER, 2.5, ["rigid", "passive"], warm={}, warm_robot=BQR3))
    assert [o for _, _, o, _, _ in continuation[0]] == [bound[1]]     # robot 0's stored bound continued instead
    assert pas["passive_tried"].startswith("no passive optimum of robot 0 at this speed to continue")
    assert pas["start"].startswith("robot 0's stored section bound continued")
    # at a speed without a stored bound: this case's rigid optimum, and the row says why
    pas = _passive(cs.stride_rows(1, OTHER, 3.0, ["rigid", "passive"], warm={}, warm_robot=BQR3))
    assert len(continuation[0]) == 1 and pas["start"].startswith("this case's rigid optimum")
    assert pas["passive_tried"].startswith("no passive optimum of robot 0 at this speed to continue")


def test_no_orbit_anywhere_is_a_row_with_every_reason(monkeypatch, bound):
    calls = []
    monkeypatch.setattr(st, "optimize_stride", _fake(calls, no_orbit=(bound[1],)))
    pas = _passive(cs.stride_rows(0, BQR3, 2.5, ["rigid", "passive"], grid=()))
    assert not pas["ok"] and math.isnan(pas["value"])
    assert pas["reason"].startswith("no periodic passive orbit to start from: start: the stored section bound")
    assert "k_s=131.4 (eq. 21): no orbit (no periodic passive orbit at the warm start" in pas["reason"]


def test_the_stored_bound_is_bqr3_s_at_its_speeds(monkeypatch):
    """The bound is solved from PASSIVE_STARTS at eq. 21's k_s, without the motor-aware swing; not for
    another robot or speed."""
    import flexspine.stride.periodic as periodic
    from flexspine.studies.stride_section import PASSIVE_STARTS

    seen = []
    monkeypatch.setattr(periodic, "find_periodic_stride", lambda robot, speed, **kw: seen.append((robot, speed, kw)) or "b")
    assert cs._section_bound(OTHER, 2.5) is None and cs._section_bound(BQR3, 3.0) is None and seen == []
    assert cs._section_bound(BQR3.replace(k_s=1e3), 2.5) == "b"
    robot, speed, kw = seen[0]
    assert speed == 2.5 and robot.k_s == pytest.approx(k_s_law(BQR3, 2.5)) and kw["spine"] == "passive"
    assert kw["lift"] == 0.5 and "motor_margin" not in kw
    z, p, _ = PASSIVE_STARTS[2.5]
    assert np.allclose(kw["guess"][0].to_vector(), z) and np.allclose(kw["guess"][1].to_vector(), p)


def test_the_study_hands_robot_0_s_passive_optimum_to_the_others(monkeypatch, tmp_path):
    """Robot 0's case at a speed finishes before any other robot's at that speed, and its passive
    orbit (from the run or from the journal) is their warm start, with robot 0 as its robot."""
    seen = []

    def solve_case(robot_id, robot, speed, designs, **options):
        seen.append((robot_id, speed, dict(options.get("stride_warm") or {}), options.get("stride_warm_robot")))
        return [{"robot_id": robot_id, "speed": speed, "design": d, "problem": "stride", "ok": True, "value": 0.1,
                 "_orbit": {"robot": robot_id, "speed": speed, "design": d}} for d in designs]

    monkeypatch.setattr(cs, "solve_case", solve_case)
    journal = str(tmp_path / "j.jsonl")
    cs.compare_spines([2.5, 3.0], ["rigid", "passive"], robots=3, stride=True, takeoff=False, journal=journal,
                      top_speed=False)
    order = [(r, s) for r, s, _, _ in seen]
    assert order[:2] == [(0, 2.5), (0, 3.0)]
    for rid, speed, warm, warm_robot in seen[2:]:
        assert rid != 0 and warm["passive"] == {"robot": 0, "speed": speed, "design": "passive"}
        assert warm_robot == cs.random_robots(3)[0]
    assert seen[1][2]["passive"] == {"robot": 0, "speed": 2.5, "design": "passive"} and seen[1][3] is None
    # resumed: robot 0 comes from the journal, the others still get its orbits
    lines = open(journal).read().splitlines()
    open(journal, "w").write("\n".join(lines[:3]) + "\n")          # the settings and robot 0's two cases
    seen.clear()
    cs.compare_spines([2.5, 3.0], ["rigid", "passive"], robots=3, stride=True, takeoff=False, journal=journal,
                      top_speed=False)
    assert {(r, s) for r, s, _, _ in seen} == {(1, 2.5), (1, 3.0), (2, 2.5), (2, 3.0)}
    assert all(w["passive"]["robot"] == 0 and w["passive"]["speed"] == s for _, s, w, _ in seen)


# ----------------------------------------------------------------------------- the highest speed's starts
def _tops(monkeypatch, answers):
    """flexspine.optimize.top_speed's stand-in: the n-th call answers ``answers[n]`` (an exception raises)."""
    calls = []

    def top_speed(robot, *, design="rigid", start_speed=3.5, orbit=None, k_s=None, **kw):
        a = answers[len(calls)]
        calls.append((design, start_speed, orbit))
        if isinstance(a, Exception):
            raise a
        ok, value, failure = a
        return types.SimpleNamespace(ok=ok, value=value if ok else math.nan, source="continuation" if ok else "",
                                     failed_speed=value + 0.03, failure=failure,
                                     limit="a_hBL past its envelope" if failure == "limit" else "",
                                     reason=failure, k_s="")
    monkeypatch.setattr(importlib.import_module("flexspine.optimize.top_speed"), "top_speed", top_speed)
    return calls


def test_no_second_start_where_the_first_bracket_ends_at_a_limit(monkeypatch):
    calls = _tops(monkeypatch, [(True, 3.72, "limit")])
    row = cs.top_speed_solve(0, BQR3, 2.5, "rigid", ("least-cost orbit",))
    assert calls == [("rigid", 2.5, ("least-cost orbit",))]
    assert row["ok"] and row["value"] == 3.72 and row["start"] == "the least-cost stride at 2.5 m/s"
    assert row["reason"] == "a_hBL past its envelope"


@pytest.mark.parametrize("first", [(True, 3.0, "no orbit"), (False, 0.0, "start"),
                                   PeriodicOrbitError("no periodic rigid orbit at the start")])
def test_the_designed_guess_runs_where_the_first_bracket_did_not_end_at_a_limit(monkeypatch, first):
    calls = _tops(monkeypatch, [first, (True, 3.75, "limit")])
    row = cs.top_speed_solve(0, BQR3, 2.5, "rigid", ("least-cost orbit",))
    assert [c[1:] for c in calls] == [(2.5, ("least-cost orbit",)), (3.5, None)]
    assert row["ok"] and row["value"] == 3.75 and row["start"] == "the designed guess at 3.5 m/s"


def test_without_an_orbit_the_designed_guess_alone(monkeypatch):
    calls = _tops(monkeypatch, [(True, 3.0, "limit")])
    row = cs.top_speed_solve(0, BQR3, 2.5, "rigid", None)
    assert calls == [("rigid", 3.5, None)] and row["value"] == 3.0
