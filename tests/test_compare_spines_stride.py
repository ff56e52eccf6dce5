"""The equal-limits study's stride rows: the actuated spine's continuation in its law's offset box,
the highest-speed rows' start, and the paired stride differences in every output (docs/compare-spines.md).

The optimiser is replaced by a stand-in that records the box it was posed in (fast: no stride is solved).
"""

import math
import time
import os

import numpy as np
import pandas as pd
import pytest

import flexspine
import flexspine.optimize.stride as st
from flexspine.studies import compare_plots as cp
from flexspine.studies import compare_spines as cs

FULL = st.SPINE_LAW_BOUNDS["spine_offset"]


def _result(design, value, *, ok=True, objective="cot", orbit=None, iterations=10, status=None):
    from flexspine.optimize.result import OptimizationResult
    from flexspine.stride.state import SectionState, StrideParams

    params = StrideParams(*([0.05] * 13))
    detail = {"section_state": SectionState.from_vector(np.full(12, 0.0 if design == "rigid" else 0.1)),
              "orbit": cs.WarmOrbit(SectionState.from_vector(np.zeros(12)), params, {"dt": 5e-4}), "k_s": 1e4}
    if ok:
        detail["optimum_orbit"] = orbit if orbit is not None else ("optimum", design, value)
    return OptimizationResult(
        problem="stride", design=design, objective=objective, value=value if ok else math.nan,
        variables={"back_duration": 0.06}, status=status or ("Solve_Succeeded" if ok else "Error_In_Step_Computation"),
        converged=ok, kkt_residual=1e-9 if ok else 1e-3, constraint_violation=1e-12, iterations=iterations,
        evaluations=10, start_values=(value,), start_spread=0.0, starts_agree=True, resimulated=value,
        resimulation_error=1e-5 if ok else math.inf, feasible=ok,
        infeasible_reason="" if ok else f"no start converged ({status or 'Error_In_Step_Computation'})",
        energy=300.0, gradient="implicit", seconds=1.0, detail=detail)


def _fake(calls, *, actuated=(0.1420, 0.1412, 0.1411), fail_at=None):
    """optimize_stride's stand-in: records (design, objective, the offset box, the orbit passed)."""

    def optimize_stride(robot, speed, *, design="rigid", objective="cot", orbit=None, k_s=None, **kw):
        box = st.SPINE_LAW_BOUNDS["spine_offset"]
        calls.append((design, objective, box, orbit))
        if design == "actuated" and objective == "cot":
            step = sum(1 for c in calls if c[0] == "actuated" and c[1] == "cot") - 1
            if fail_at is not None and step == fail_at:
                return _result("actuated", math.nan, ok=False)
            return _result("actuated", actuated[step], orbit=("actuated optimum", step), iterations=100 + step)
        if objective == "speed":
            return _result(design, 4.0 if design == "rigid" else 4.2, objective="speed")
        return _result(design, 0.1422, orbit=("rigid optimum",))
    return optimize_stride


def test_the_actuated_stride_follows_the_offset_box_continuation(monkeypatch):
    """0.35 rad, then 1 rad, then the optimiser's own box, each from the last optimum's orbit; only the
    last is the row, the box restored after; the highest speed starts from the optimum's own orbit."""
    import importlib
    import types

    calls = []

    def top_speed(robot, *, design="rigid", orbit=None, **kw):
        calls.append((design, "speed", st.SPINE_LAW_BOUNDS["spine_offset"], orbit))
        return types.SimpleNamespace(ok=orbit is not None, value={"rigid": 4.0, "actuated": 4.2}[design],
                                     source="continuation", failed_speed=4.3, failure="limit", limit="cone",
                                     reason="", k_s="")

    monkeypatch.setattr(st, "optimize_stride", _fake(calls))
    monkeypatch.setattr(importlib.import_module("flexspine.optimize.top_speed"), "top_speed", top_speed)
    rows = cs.stride_rows(0, flexspine.Robot.bqr3(), 2.5, ["rigid", "actuated"], top_speed=True)
    assert st.SPINE_LAW_BOUNDS["spine_offset"] == FULL
    act_calls = [c for c in calls if c[0] == "actuated" and c[1] == "cot"]
    assert [c[2] for c in act_calls] == [0.35, 1.0, FULL]
    assert isinstance(act_calls[0][3], cs.WarmOrbit)                          # the rigid optimum, journalled form
    assert act_calls[1][3] == ("actuated optimum", 0) and act_calls[2][3] == ("actuated optimum", 1)
    by = {(r["problem"], r["design"]): r for r in rows}
    act = by[("stride", "actuated")]
    assert act["ok"] and act["value"] == 0.1411 and act["iterations"] == 100 + 101 + 102
    assert act["start"] == ("this case's rigid optimum, offset box 0.35 rad: 0.142; 1 rad: 0.1412; "
                            "1.571 rad: 0.1411")
    top = [c for c in calls if c[1] == "speed"]
    # the actuated continuation's law goes beside the rigid orbit: both start from the rigid optimum
    assert ("actuated", "speed", FULL, ("rigid optimum",)) in top
    assert ("rigid", "speed", FULL, ("rigid optimum",)) in top
    assert by[("top_speed", "actuated")]["value"] == 4.2


def test_a_continuation_that_stops_is_a_row_not_ok_with_its_step(monkeypatch):
    calls = []
    monkeypatch.setattr(st, "optimize_stride", _fake(calls, fail_at=1))
    rows = cs.stride_rows(3, flexspine.Robot.bqr3(), 2.5, ["rigid", "actuated"])
    act = [r for r in rows if r["design"] == "actuated"][0]
    assert [c[2] for c in calls if c[0] == "actuated"] == [0.35, 1.0]        # no third step
    assert not act["ok"] and math.isnan(act["value"])
    assert act["reason"] == "the offset-box continuation stopped at +-1 rad: no start converged (Error_In_Step_Computation)"
    assert "1 rad: Error_In_Step_Computation" in act["start"]
    assert st.SPINE_LAW_BOUNDS["spine_offset"] == FULL
    t = pd.DataFrame([{k: v for k, v in r.items() if not k.startswith("_")} for r in rows])
    d = cs.paired_differences(t)
    assert int(d[d["design"] == "actuated"]["pairs"].iloc[0]) == 0       # a row not ok enters no difference


def test_the_box_is_restored_when_the_optimiser_raises(monkeypatch):
    def refuse(robot, speed, **kw):
        raise ValueError("design 'actuated': refused")

    monkeypatch.setattr(st, "optimize_stride", refuse)
    with pytest.raises(ValueError, match="refused"):
        cs.actuated_stride(flexspine.Robot.bqr3(), 2.5)
    assert st.SPINE_LAW_BOUNDS["spine_offset"] == FULL
    for bad in ([0.0], [2.0], [True], [-0.3]):
        with pytest.raises(ValueError, match="path"):
            cs.actuated_stride(flexspine.Robot.bqr3(), 2.5, path=bad)
    with pytest.raises(ValueError, match="actuated_path"):
        cs.compare_spines([2.5], ["rigid", "actuated"], takeoff=False, stride=True, actuated_path=[3.0])


def _paired_table(speeds=(2.5,)):
    """Rigid, passive and actuated strides of five robots (robot 4's actuated row not ok, its value
    far below every other: it must enter nothing), and the highest speeds."""
    rows = []
    for speed in speeds:
        for rid in range(5):
            base = 0.14 + 0.004 * rid + 0.01 * (speed - 2.5)
            rows.append({"robot_id": rid, "speed": speed, "design": "rigid", "problem": "stride", "ok": True,
                         "value": base, "reason": ""})
            ok = rid != 4
            rows.append({"robot_id": rid, "speed": speed, "design": "actuated", "problem": "stride", "ok": ok,
                         "value": base * (1.0 - 0.01 * (rid + 1)) if ok else 0.01,
                         "reason": "" if ok else "the offset-box continuation stopped at +-1 rad: x"})
            rows.append({"robot_id": rid, "speed": speed, "design": "passive", "problem": "stride", "ok": True,
                         "value": base * 1.02, "k_s": 500.0 * (rid + 1), "k_s_mode": "free", "reason": ""})
    top = max(speeds)
    for rid in range(5):
        for design, v in (("rigid", 4.0), ("actuated", 4.1)):
            rows.append({"robot_id": rid, "speed": top, "design": design, "problem": "top_speed", "ok": True,
                         "value": v + 0.01 * rid, "top_speed": v + 0.01 * rid, "reason": ""})
    return pd.DataFrame(rows)


def test_paired_stride_differences_in_the_answer_the_summary_and_the_figures(tmp_path):
    """Actuated against rigid: robots 0-3 at -1 .. -4 % (mean -2.5 %, P(cheaper) 1, 4 pairs, the fifth
    excluded); the highest speed +0.1 m/s; both in summary.md, the plain answer and the figures."""
    t = _paired_table()
    d = cs.paired_differences(t).set_index(["problem", "speed", "design"])
    a = d.loc[("stride", 2.5, "actuated")]
    assert a["pairs"] == 4 and a["excluded"] == 1 and a["p_better"] == 1.0
    assert a["mean_relative"] == pytest.approx(-0.025) and a["relative_ci_low"] <= -0.025 <= a["relative_ci_high"]
    assert -0.04 <= a["relative_ci_low"] and a["relative_ci_high"] <= -0.01     # inside the sample's range
    assert d.loc[("top_speed", 2.5, "actuated"), "mean_difference"] == pytest.approx(0.1)
    answer = cs.stride_answer(t)
    assert "actuated against rigid -2.5 % (CI" in answer and "P(cheaper) 1.00, 4 pairs, 1 excluded" in answer
    assert "actuated against rigid +0.1 m/s" in answer                       # the highest speed's pairs too
    files = cs.write_outputs(t, str(tmp_path / "o"), dpi=30)
    for name in ("cot_vs_speed.png", "optimal_k_s.png", "top_speed.png"):
        assert name in files
    text = open(os.path.join(tmp_path / "o", "summary.md")).read()
    assert "| stride | 2.5 | actuated | 4 |" in text and "-2.50 %" in text
    assert "robot 4, 2.5 m/s, actuated (stride): the offset-box continuation stopped" in text
    # one speed: the band is an interval bar (a band of one speed has no width)
    fig = cp.fig_cot_vs_speed(t)
    bars = [c for c in fig.axes[0].containers if c.__class__.__name__ == "ErrorbarContainer"]
    assert len(bars) == 3
    spans = [tuple(float(y) for y in b.lines[2][0].get_segments()[0][:, 1]) for b in bars]
    _, lo, hi = cs.bootstrap_mean_ci(t[(t["design"] == "rigid") & (t["problem"] == "stride")]["value"])
    assert any(s == pytest.approx((lo, hi)) for s in spans) and lo < hi
    top = cp.fig_top_speed(t)
    assert any("vs rigid" in x.get_text() for x in top.axes[0].texts)
    ks = cp.fig_optimal_k_s(t)
    assert ks is not None and len(ks.axes[0].lines[0].get_xdata()) == 5


def test_an_interrupted_pool_stops_its_running_cases():
    """An interruption while a case runs (here raised when the next case is prepared) stops the
    running case's worker at once: nothing is left running to hold the process at its exit."""
    import multiprocessing

    task = (0, flexspine.Robot.bqr3(), 2.5, ["rigid"], {"takeoff": False, "stride": True})

    def prepare(t):
        if t is tasks[1]:
            raise KeyboardInterrupt

    tasks = [task, task[:4] + (dict(task[4]),)]                       # two distinct cases
    with pytest.raises(KeyboardInterrupt):
        cs._run_pool(tasks, lambda *a: None, 1, prepare=prepare)
    # a terminated worker may take a moment to be reaped (a loaded machine): at most 5 s
    deadline = time.monotonic() + 5.0
    while multiprocessing.active_children() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert multiprocessing.active_children() == []


def test_a_stalled_step_is_solved_again_from_its_last_iterate(monkeypatch):
    """A step that stops short nearly feasible is solved again from the orbit at its last iterate
    (its state, parameters and law); one that stops far from feasible is not."""
    import dataclasses
    from types import SimpleNamespace

    from flexspine.stride.state import SectionState, StrideParams

    law = st.spine_law(-0.2, 0.0, 0.0, 0.2)

    class Problem:
        options = {"dt": 5e-4, "spine": "actuated"}

        def stride(self, x):
            rec = SimpleNamespace(z_start=SectionState.from_vector(np.full(12, float(x[0]))), stride_time=0.2)
            return None, rec, SimpleNamespace(spine=law)

        def params(self, x):
            return np.full(15, 0.05)

    def stalled(violation):
        res = _result("actuated", math.nan, ok=False)
        sol = SimpleNamespace(x=np.array([0.3]), constraint_violation=violation)
        return dataclasses.replace(res, detail={**res.detail, "problem": Problem(), "solutions": [sol]})

    calls = []

    def optimize_stride(robot, speed, *, design="rigid", orbit=None, **kw):
        calls.append((st.SPINE_LAW_BOUNDS["spine_offset"], orbit))
        if len(calls) == 1:
            return stalled(1e-12)
        return _result("actuated", 0.14, orbit=("optimum", len(calls)))

    monkeypatch.setattr(st, "optimize_stride", optimize_stride)
    res, steps = cs.actuated_stride(flexspine.Robot.bqr3(), 2.5, path=[0.35])
    assert [c[0] for c in calls] == [0.35, 0.35, FULL] and res.ok and res.value == 0.14
    again = calls[1][1]
    assert isinstance(again, st.StrideOrbit) and again.map_options == {"dt": 5e-4, "spine": law}
    assert again.state.to_vector()[0] == 0.3 and again.params == StrideParams.from_vector(np.full(15, 0.05))
    assert steps == "offset box 0.35 rad: Error_In_Step_Computation, again from its last iterate: 0.14; 1.571 rad: 0.14"
    calls.clear()
    monkeypatch.setattr(st, "optimize_stride", lambda robot, speed, **kw: calls.append(1) or stalled(1e-3))
    res, steps = cs.actuated_stride(flexspine.Robot.bqr3(), 2.5, path=[0.35])
    assert len(calls) == 1 and not res.ok and "stopped at +-0.35 rad" in res.infeasible_reason
    with pytest.raises(ValueError, match="again"):
        cs.actuated_stride(flexspine.Robot.bqr3(), 2.5, again=-1)


def test_an_actuated_start_the_model_cannot_run_is_not_called_not_available(monkeypatch):
    def refuse(robot, speed, *, design="rigid", **kw):
        if design == "actuated":
            raise ValueError("a ground that pulls: the back touch-down impulse is -3.9 N s upwards")
        return _result(design, 0.14)

    monkeypatch.setattr(st, "optimize_stride", refuse)
    rows = cs.stride_rows(3, flexspine.Robot.bqr3(), 2.5, ["rigid", "actuated"])
    act = [r for r in rows if r["design"] == "actuated"][0]
    assert not act["ok"] and act["reason"].startswith("a ground that pulls")


def test_a_passive_optimum_s_warm_orbit_carries_its_k_s():
    """The journalled warm start of a passive optimum keeps its k_s, so a free k_s starts there
    (optimize_stride reads it off the orbit) and not at the stiff default."""
    from flexspine.stride.state import SectionState, StrideParams

    w = cs.WarmOrbit(SectionState.from_vector(np.zeros(12)), StrideParams(*([0.05] * 13)), {"dt": 5e-4}, 131.4)
    back = cs.WarmOrbit.from_json(w.to_json())
    assert back.k_s == 131.4 and st._orbit_stiffness(back) == 131.4
    rigid = cs.WarmOrbit.from_json(cs.WarmOrbit(w.state, w.params, {}).to_json())
    assert rigid.k_s is None and "k_s" not in rigid.to_json() and st._orbit_stiffness(rigid) is None
    assert st._log10_k_s_start(back) == pytest.approx(np.log10(131.4))
