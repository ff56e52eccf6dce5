"""flexspine.studies.compare_spines: robots, statistics, verdicts, outputs and the command's parser,
on synthetic tables (the optimisations themselves are tested in tests/test_optimize.py)."""

from __future__ import annotations

import argparse
import math
import os

import numpy as np
import pandas as pd
import pytest

import flexspine
from flexspine.studies import compare_spines as cs


def _table(values):
    """robot_id x speed x design rows with given flight distances (nan: not ok)."""
    rows = []
    for (rid, speed, design), v in values.items():
        ok = math.isfinite(v)
        rows.append({"robot_id": rid, "speed": speed, "design": design, "problem": "takeoff", "objective": "distance",
                     "value": v, "flight_distance": v, "cot": math.nan, "ok": ok, "converged": ok, "feasible": ok,
                     "reason": "" if ok else "no start converged (Infeasible_Problem_Detected)", "k_s": 1e3,
                     "phi_s0_deg": 0.0, "start_spread": 0.0, "resimulation_error": 1e-9, "y_G_ST": 0.5,
                     "apex_G": 0.7 + (0.1 if design != "rigid" else 0.0), "v_GLOx": 3.0, "peak_force": 900.0})
    return pd.DataFrame(rows)


def test_random_robots_are_seeded_and_within_their_ranges():
    bots = cs.random_robots(20, seed=3)
    again = cs.random_robots(20, seed=3)
    base = flexspine.Robot.bqr3()
    assert bots[0] == base and all(a == b for a, b in zip(bots, again))
    assert cs.random_robots(3, seed=4)[1] != bots[1]
    d0 = base.to_dict()
    for r in bots[1:]:
        d = r.to_dict()
        for k, half in cs.RANDOM_RANGES.items():
            assert abs(d[k] / d0[k] - 1.0) <= half + 1e-12
        # CoM offset moves with its length, inertia as m l^2
        assert abs(d["c1"] / d0["c1"] - d["l1"] / d0["l1"]) < 1e-12
        assert abs(d["J1"] / d0["J1"] - (d["m1"] / d0["m1"]) * (d["l1"] / d0["l1"]) ** 2) < 1e-12
        assert r.limits == base.limits
    with pytest.raises(ValueError, match="count"):
        cs.random_robots(0)
    with pytest.raises(ValueError, match="seed"):
        cs.random_robots(2, seed=0.5)


def test_bootstrap_interval_covers_the_mean_of_a_normal_sample():
    """For n = 400 draws of N(1, 1), the 95 % interval is about +-1.96 / 20 around the sample mean."""
    x = np.random.default_rng(7).normal(1.0, 1.0, 400)
    m, lo, hi = cs.bootstrap_mean_ci(x, seed=1)
    assert m == pytest.approx(float(x.mean()))
    assert lo < m < hi
    assert (hi - lo) == pytest.approx(2 * 1.96 * x.std(ddof=1) / 20.0, rel=0.15)
    assert all(math.isnan(v) for v in cs.bootstrap_mean_ci([math.nan]))


def test_paired_differences_pair_robots_and_exclude_failures():
    vals = {}
    for rid in range(5):
        vals[(rid, 2.5, "rigid")] = 1.0 + 0.1 * rid
        vals[(rid, 2.5, "passive")] = 1.0 + 0.1 * rid + (0.05 if rid != 3 else -0.02)
        vals[(rid, 2.5, "actuated")] = math.nan if rid == 0 else 1.0 + 0.1 * rid + 0.2
    d = cs.paired_differences(_table(vals)).set_index("design")
    assert d.at["passive", "pairs"] == 5 and d.at["passive", "excluded"] == 0
    assert d.at["passive", "mean_difference"] == pytest.approx((4 * 0.05 - 0.02) / 5)
    assert d.at["passive", "p_better"] == pytest.approx(0.8)
    assert d.at["actuated", "pairs"] == 4 and d.at["actuated", "excluded"] == 1
    assert d.at["actuated", "ci_low"] == pytest.approx(0.2) and d.at["actuated", "ci_high"] == pytest.approx(0.2)
    assert d.at["actuated", "p_better"] == 1.0


def test_equal_limits_verdicts():
    vals = {(0, 2.5, "rigid"): 1.0, (0, 2.5, "passive"): 1.1, (0, 7.0, "rigid"): 2.0, (0, 7.0, "passive"): 1.9,
            (0, 7.0, "actuated"): 2.5}
    v = cs.equal_limits_verdicts(_table(vals))
    from flexspine.studies.claims import CLAIMS, VERDICTS

    assert set(v) == {c[0] for c in CLAIMS}
    assert all(verdict in VERDICTS for verdict, _ in v.values())
    assert v["4.1f"][0] == "mixed"                       # 7 m/s: passive below, actuated above the rigid trunk
    assert v["4.1d"][0] == "borne out"                   # every flexible apex above
    assert v["4.1a"][0] == "not borne out"               # equal touch-down heights are not lower
    assert v["4.1b"][0] == "not testable"


def test_outputs_open_with_the_answer(tmp_path):
    vals = {(rid, s, d): (1.0 + 0.1 * s + (0.05 if d == "actuated" else -0.01 if d == "passive" else 0.0))
            for rid in range(3) for s in (2.5, 3.5) for d in ("rigid", "passive", "actuated")}
    vals[(2, 3.5, "passive")] = math.nan
    out = str(tmp_path / "cmp")
    files = cs.write_outputs(_table(vals), out)
    for name in ("results.csv", "differences.csv", "summary.md", "takeoff_flight_distance.png", "paired_differences.png"):
        assert name in files and os.path.exists(os.path.join(out, name))
    text = open(os.path.join(out, "summary.md")).read()
    first = text.split("\n\n")[1]
    assert first.startswith("**Does a flexible spine help the flight phase?**")
    assert "it depends on the design and the speed" in first and "P(better)" in first
    assert "Excluded problems (1)" in text and "Infeasible_Problem_Detected" in text


def test_the_command_parser():
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command")
    cs.add_parser(sub)
    args = parser.parse_args(["compare-spines", "--speeds", "2.5,7", "--designs", "rigid,actuated", "--robots", "4",
                              "--out", "x"])
    assert args.speeds == [2.5, 7.0] and args.designs == ["rigid", "actuated"] and args.robots == 4
    assert args.func is cs.run
    with pytest.raises(SystemExit):
        parser.parse_args(["compare-spines", "--designs", "bent", "--out", "x"])
    with pytest.raises(SystemExit):
        parser.parse_args(["compare-spines", "--speeds", "fast", "--out", "x"])


@pytest.mark.parametrize("kwargs, match", [
    ({"speeds": [3.0]}, "not a Table 5 speed"),
    ({"designs": ["bent"]}, "is not one of"),
    ({"designs": []}, "must not be empty"),
    ({"robots": 0}, "count"),
    ({"workers": 0}, "workers must be an int"),
    ({"starts": 0}, "starts must be an int"),
])
def test_compare_spines_refuses_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        cs.compare_spines(**kwargs)


def _fake_case(calls):
    def solve_case(robot_id, robot, speed, designs, **options):
        calls.append((robot_id, speed))
        return [{"robot_id": robot_id, "speed": speed, "design": d, "problem": "takeoff", "ok": True,
                 "value": 1.0 + 0.01 * robot_id + (0.1 if d == "actuated" else 0.0), "reason": "",
                 "seconds": 0.0} for d in ("rigid",) + tuple(x for x in designs if x != "rigid")]
    return solve_case


def test_cases_are_journalled_and_resumed(tmp_path, monkeypatch):
    """Each (robot, speed) case is one line of the journal; a second run with the same settings
    runs only the cases that are missing, and a run with other settings is refused."""
    import io

    calls = []
    monkeypatch.setattr(cs, "solve_case", _fake_case(calls))
    journal = str(tmp_path / "j.jsonl")
    log = io.StringIO()
    first = cs.compare_spines([2.5, 3.5], ["rigid", "actuated"], robots=2, starts=1, journal=journal, log=log)
    assert calls == [(0, 2.5), (0, 3.5), (1, 2.5), (1, 3.5)]
    assert len(first) == 8 and log.getvalue().count("\n") == 4 and "[4/4] robot 1 3.5 m/s" in log.getvalue()
    lines = open(journal).read().splitlines()
    assert len(lines) == 5 and "settings" in lines[0]
    # a run cut short: its last case (and a torn last line) are missing
    with open(journal, "w") as fh:
        fh.write("\n".join(lines[:4]) + "\n" + lines[4][:20])
    calls.clear()
    again = cs.compare_spines([2.5, 3.5], ["rigid", "actuated"], robots=2, starts=1, journal=journal)
    assert calls == [(1, 3.5)]
    assert again.equals(first)
    assert len(cs.table_from_journal(journal)) == 8
    with pytest.raises(ValueError, match="other settings"):
        cs.compare_spines([2.5, 3.5], ["rigid", "actuated"], robots=3, starts=1, journal=journal)


@pytest.mark.parametrize("backend", ["processes", "dask"])
def test_cases_on_workers_keep_their_reasons(backend):
    """On spawned processes and on a Dask LocalCluster: a robot without limits gives every case's rows
    with the reason, none lost."""
    if backend == "dask":
        pytest.importorskip("distributed")
    base = flexspine.Robot.bqr3().replace(limits=None)
    t = cs.compare_spines([2.5, 3.5], ["rigid", "passive"], robots=2, starts=1, workers=2 if backend == "processes" else 1,
                          base=base, backend=backend)
    assert sorted(zip(t["robot_id"], t["speed"], t["design"])) == sorted(
        (r, s, d) for r in (0, 1) for s in (2.5, 3.5) for d in ("rigid", "passive"))
    assert not t["ok"].any() and t["reason"].str.contains("no limits").all()


@pytest.mark.parametrize("kwargs, match", [
    ({"backend": "threads"}, "backend must be one of"),
    ({"scheduler": "tcp://127.0.0.1:8786"}, "scheduler needs backend='dask'"),
    ({"steps": 10}, "steps must be an int >= 50"),
    ({"flex_starts": 0}, "flex_starts must be an int"),
    ({"gradient": "forward"}, "gradient must be one of"),
])
def test_compare_spines_refuses_bad_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        cs.compare_spines([2.5], ["rigid"], **kwargs)


def test_give_up_is_a_positive_violation():
    from flexspine.optimize import optimize_takeoff

    robot = flexspine.Robot.bqr3()
    with pytest.raises(ValueError, match="give_up must be > 0"):
        optimize_takeoff(robot, cs.touchdown_state(robot, 2.5), starts=1, give_up=-1.0)
    assert cs.GIVE_UP > 0.0


# ----------------------------------------------------------------------------- the stride rows
def _result(design, value, *, ok=True, objective="cot", k_s=None, reason=""):
    """An OptimizationResult as optimize_stride returns it (detail: the section state, the orbit)."""
    from flexspine.optimize.result import OptimizationResult
    from flexspine.stride.state import SectionState, StrideParams

    params = StrideParams(*([0.05] * 13))
    detail = {"section_state": SectionState.from_vector(np.full(12, 0.1 if design != "rigid" else 0.0)),
              "orbit": cs.WarmOrbit(SectionState.from_vector(np.zeros(12)), params, {"dt": 5e-4}),
              "k_s": float(k_s if k_s is not None else 1e4)}
    return OptimizationResult(
        problem="stride", design=design, objective=objective, value=value if ok else math.nan,
        variables={"back_duration": 0.06}, status="Solve_Succeeded" if ok else "Maximum_Iterations_Exceeded",
        converged=ok, kkt_residual=1e-9 if ok else 1e-2, constraint_violation=1e-12, iterations=10, evaluations=10,
        start_values=(value,), start_spread=0.0, starts_agree=True, resimulated=value,
        resimulation_error=1e-5 if ok else math.inf, feasible=ok, infeasible_reason=reason, energy=300.0,
        gradient="implicit", seconds=1.0, detail=detail)


def _fake_stride(calls, *, free_ok=True, actuated=None, orbitless=False, warm_stalls=False):
    """optimize_stride's stand-in: records (design, objective, k_s, warm) and answers by design."""
    from flexspine.numerics.periodic import PeriodicOrbitError

    def optimize_stride(robot, speed, *, design="rigid", objective="cot", orbit=None, k_s=None, **kw):
        calls.append((design, objective, k_s, orbit is not None))
        if design == "actuated":
            if actuated is None:
                raise ValueError("design 'actuated': the spine law's amplitude and period are not variables")
            return _result("actuated", actuated)
        if orbitless and orbit is not None:
            raise PeriodicOrbitError("Newton did not converge")
        if warm_stalls and orbit is not None:
            return _result(design, 0.15, ok=False, reason="no start converged (Maximum_Iterations_Exceeded)")
        if objective == "speed":
            return _result(design, 4.0 if design == "rigid" else 3.8, objective="speed", k_s=k_s)
        if design == "passive":
            if k_s is None:
                return _result("passive", 0.2, ok=free_ok, k_s=450.0,
                               reason="" if free_ok else "no start converged (Maximum_Iterations_Exceeded)")
            if k_s not in (1e3, 1e4):           # eq. 21's k_s: not ok here
                return _result("passive", 0.3, ok=False, k_s=k_s, reason="no start converged (Restoration_Failed)")
            return _result("passive", {1e3: 0.18, 1e4: 0.21}[k_s], k_s=k_s)
        return _result("rigid", 0.15)
    return optimize_stride


def _fake_top(calls, values, where=lambda design, orbit, k_s: (design, "speed", k_s, orbit is not None)):
    """flexspine.optimize.top_speed's stand-in: records ``where(...)``; from the designed guess (no
    orbit) 0.1 m/s slower than from the least-cost stride."""
    import types

    def top_speed(robot, *, design="rigid", start_speed=3.5, orbit=None, k_s=None, **kw):
        calls.append(where(design, orbit, k_s))
        return types.SimpleNamespace(ok=True, value=values[design] - (0.1 if orbit is None else 0.0),
                                     source="continuation", failed_speed=values[design] + 0.03, failure="limit",
                                     limit="a_kFL past its no-load speed", reason="", k_s="fixed")
    return top_speed


def test_stride_rows_actuated_not_available_and_the_passive_fallback(monkeypatch):
    """An actuated stride the optimiser does not pose is a row "not available" with its reason and no
    value; a passive spine whose free-k_s problem is not ok takes the best ok k_s of the grid."""
    import flexspine.optimize.stride as st

    calls = []
    import importlib

    from flexspine.stride.family import k_s_law

    monkeypatch.setattr(st, "optimize_stride", _fake_stride(calls, free_ok=False))
    monkeypatch.setattr(importlib.import_module("flexspine.optimize.top_speed"), "top_speed",
                        _fake_top(calls, {"rigid": 4.0, "passive": 3.8}))
    monkeypatch.setattr(cs, "_section_bound", lambda robot, speed: None)      # no stored bound: the rigid optimum
    rows = cs.stride_rows(0, flexspine.Robot.bqr3(), 2.5, ["rigid", "passive", "actuated"], top_speed=True)
    by = {(r["problem"], r["design"]): r for r in rows}
    act = by[("stride", "actuated")]
    assert not act["ok"] and math.isnan(act["value"]) and act["reason"].startswith(cs.NOT_AVAILABLE + ":")
    pas = by[("stride", "passive")]
    assert pas["ok"] and pas["k_s_mode"] == "fixed" and pas["k_s"] == 1e3 and pas["value"] == 0.18
    assert "free: " in pas["passive_tried"] and "not ok" in pas["passive_tried"] and "k_s=10000: 0.21" in pas["passive_tried"]
    assert by[("stride", "rigid")]["value"] == 0.15 and by[("stride", "rigid")]["_orbit"] is not None
    # the passive spine starts from the rigid optimum's orbit at eq. 21's k_s (not ok: no free k_s from it);
    # the highest speed from each least-cost stride
    assert ("passive", "cot", k_s_law(flexspine.Robot.bqr3(), 2.5), True) in calls
    assert ("passive", "cot", None, True) not in calls and "free: not tried" in pas["passive_tried"]
    assert by[("top_speed", "rigid")]["value"] == 4.0 and by[("top_speed", "passive")]["top_speed"] == 3.8
    assert by[("top_speed", "rigid")]["top_speed_source"] == "continuation"   # a lower bound, said so
    assert by[("top_speed", "rigid")]["start"] == "the least-cost stride at 2.5 m/s"  # the higher of the two starts
    assert by[("top_speed", "rigid")]["top_speed_failed"] == pytest.approx(4.03)
    assert ("passive", "speed", 1e3, True) in calls                 # at the least-cost k_s of the grid
    # the first bracket ended at a binding limit: the designed guess is not run
    assert ("passive", "speed", 1e3, False) not in calls and ("rigid", "speed", None, False) not in calls
    assert ("top_speed", "actuated") not in by                      # no least-cost stride, no highest speed


def test_stride_rows_fall_back_to_the_default_start(monkeypatch):
    """A warm start that has no orbit for this robot is replaced by optimize_stride's default start, and
    the row says so."""
    import flexspine.optimize.stride as st

    calls = []
    monkeypatch.setattr(st, "optimize_stride", _fake_stride(calls, orbitless=True))
    warm = {"rigid": cs.WarmOrbit.from_json(_result("rigid", 0.1).detail["orbit"].to_json()).to_json()}
    rows = cs.stride_rows(1, flexspine.Robot.bqr3(), 3.0, ["rigid"], warm=warm)
    assert calls == [("rigid", "cot", None, True), ("rigid", "cot", None, False)]
    assert rows[0]["ok"] and rows[0]["start"].startswith("default start (the warm start has no orbit")


def test_warm_orbit_round_trip():
    from flexspine.stride.state import SectionState, StrideParams

    z = SectionState.from_vector(np.linspace(-0.3, 0.4, 12))
    p = StrideParams(*np.linspace(0.05, 0.5, 13))
    w = cs.WarmOrbit.from_json(cs.WarmOrbit(z, p, {"dt": 2.5e-4, "swing": "retract", "law": object()}).to_json())
    assert np.array_equal(w.state.to_vector(), z.to_vector()) and np.array_equal(w.params.to_vector(), p.to_vector())
    assert w.map_options == {"dt": 2.5e-4, "swing": "retract"}        # only plain options are journalled


def test_stride_cases_warm_start_in_order_and_resume(tmp_path, monkeypatch):
    """BQR3 at each speed from its optimum at the lower speed, every other robot from BQR3's at the
    same speed; the orbits ride in the journal (a resumed run finds them) and stay out of the table."""
    calls = []

    def solve_case(robot_id, robot, speed, designs, **options):
        calls.append((robot_id, speed, dict(options.get("stride_warm") or {}), options.get("top_speed")))
        return [{"robot_id": robot_id, "speed": speed, "design": "rigid", "problem": "stride", "ok": True,
                 "value": 0.1 + speed / 100 + robot_id / 1000, "reason": "", "seconds": 0.0,
                 "_orbit": {"from": [robot_id, speed]}}]

    monkeypatch.setattr(cs, "solve_case", solve_case)
    journal = str(tmp_path / "s.jsonl")
    t = cs.compare_spines([3.0, 2.5], ["rigid"], robots=2, stride=True, takeoff=False, journal=journal)
    assert [c[:2] for c in calls] == [(0, 2.5), (0, 3.0), (1, 2.5), (1, 3.0)]
    assert calls[0][2] == {} and calls[1][2] == {"rigid": {"from": [0, 2.5]}}
    assert calls[2][2] == {"rigid": {"from": [0, 2.5]}} and calls[3][2] == {"rigid": {"from": [0, 3.0]}}
    assert [c[3] for c in calls] == [False, True, False, True]      # the highest speed from the top speed's case
    assert "_orbit" not in t.columns and len(t) == 4
    assert "_orbit" not in cs.table_from_journal(journal).columns
    lines = open(journal).read().splitlines()
    with open(journal, "w") as fh:
        fh.write("\n".join(lines[:3]) + "\n")                       # BQR3's two cases done
    calls.clear()
    cs.compare_spines([2.5, 3.0], ["rigid"], robots=2, stride=True, takeoff=False, journal=journal)
    assert [c[:2] for c in calls] == [(1, 2.5), (1, 3.0)] and calls[1][2] == {"rigid": {"from": [0, 3.0]}}
    with pytest.raises(ValueError, match="needs stride=True"):
        cs.compare_spines([2.5], ["rigid"], takeoff=False)
    with pytest.raises(ValueError, match="0.5 .. 10"):
        cs.compare_spines([12.0], ["rigid"], takeoff=False, stride=True)
    with pytest.raises(ValueError, match="stride_grid"):
        cs.compare_spines([2.5], ["rigid"], takeoff=False, stride=True, stride_grid=[-1.0])


def _stride_table():
    rows = []
    for rid in range(4):
        for speed in (2.5, 3.0):
            base = 0.14 + 0.02 * (speed - 2.5) + 0.005 * rid
            rows.append({"robot_id": rid, "speed": speed, "design": "rigid", "problem": "stride", "ok": True,
                         "value": base, "cot": base, "reason": ""})
            ok = not (rid == 3 and speed == 3.0)
            rows.append({"robot_id": rid, "speed": speed, "design": "passive", "problem": "stride", "ok": ok,
                         # a value that is not ok (here one far below every ok one) must enter nothing
                         "value": base * 1.1 if ok else 0.01, "cot": base * 1.1, "k_s": 300.0 * (1 + rid) * speed,
                         "k_s_mode": "free" if rid else "fixed", "reason": "" if ok else "not periodic at half the step"})
            rows.append({"robot_id": rid, "speed": speed, "design": "actuated", "problem": "stride", "ok": False,
                         "value": math.nan, "cot": math.nan, "reason": "not available: the spine law is not posed"})
        for design, v in (("rigid", 4.0), ("passive", 3.7)):
            rows.append({"robot_id": rid, "speed": 3.0, "design": design, "problem": "top_speed", "ok": True,
                         "value": v + 0.01 * rid, "top_speed": v + 0.01 * rid, "reason": ""})
    return pd.DataFrame(rows)


def test_a_row_that_is_not_ok_never_enters_a_difference_or_a_band():
    t = _stride_table()
    d = cs.paired_differences(t).set_index(["problem", "speed", "design"])
    assert d.loc[("stride", 3.0, "passive"), "pairs"] == 3 and d.loc[("stride", 3.0, "passive"), "excluded"] == 1
    assert d.loc[("stride", 3.0, "passive"), "mean_relative"] == pytest.approx(0.1)
    assert d.loc[("stride", 3.0, "passive"), "p_better"] == 0.0          # costlier: not better
    assert d.loc[("stride", 2.5, "actuated"), "pairs"] == 0
    assert d.loc[("top_speed", 3.0, "passive"), "p_better"] == 0.0       # slower: not better
    from flexspine.studies.compare_plots import design_bands

    b = design_bands(t).set_index(["design", "speed"])
    assert b.loc[("passive", 3.0), "robots"] == 3 and b.loc[("passive", 3.0), "excluded"] == 1
    assert b.loc[("passive", 3.0), "low"] > 0.1                          # the 0.01 of the row not ok is out
    assert b.loc[("actuated", 2.5), "robots"] == 0 and math.isnan(b.loc[("actuated", 2.5), "mean"])


def test_the_bootstrap_band_against_a_hand_computed_case():
    """Four robots with CoT 0, 0, 0, 1: a resample's mean is k/4 with k ~ Binomial(4, 1/4), so
    P(mean = 0) = 81/256 > 2.5 % and P(mean >= 3/4) = 13/256 = 5.1 % > 2.5 % > P(mean = 1) = 1/256:
    the 95 % percentile band is [0, 3/4] about the mean 1/4. Two robots (a, b): the band is [a, b]."""
    from flexspine.studies.compare_plots import design_bands

    t = pd.DataFrame({"problem": "stride", "speed": 2.5, "design": "rigid", "robot_id": range(4), "ok": True,
                      "value": [0.0, 0.0, 0.0, 1.0]})
    b = design_bands(t, seed=3).iloc[0]
    assert (b["robots"], b["mean"], b["low"], b["high"]) == (4, 0.25, 0.0, 0.75)
    t2 = pd.DataFrame({"problem": "stride", "speed": 2.5, "design": "rigid", "robot_id": [0, 1], "ok": True,
                       "value": [0.12, 0.2]})
    b2 = design_bands(t2, seed=5).iloc[0]
    assert b2["low"] == pytest.approx(0.12) and b2["high"] == pytest.approx(0.2) and b2["mean"] == pytest.approx(0.16)


def test_stride_outputs_and_figures(tmp_path):
    t = _stride_table()
    out = str(tmp_path / "stride")
    files = cs.write_outputs(t, out, dpi=30)
    for name in ("cot_vs_speed.png", "optimal_k_s.png", "top_speed.png", "summary.md", "differences.csv"):
        assert name in files and os.path.getsize(os.path.join(out, name)) > 0
    assert "takeoff_flight_distance.png" not in files                    # no take-off row to draw
    text = open(os.path.join(out, "summary.md")).read()
    assert "not available: the spine law is not posed" in text and "not periodic at half the step" in text
    answer = cs.plain_answer(t)
    assert answer.startswith("**Periodic strides under equal limits.**") and "+10.0 %" in answer
    assert "rigid 4.015 m/s" in answer and "Not available: the actuated stride" in answer
    from flexspine.studies import compare_plots as cp

    fig = cp.fig_cot_vs_speed(t)
    labels = [x.get_text() for x in fig.axes[0].get_legend().get_texts()]
    assert any(lab.startswith("rigid (robots per speed: 4, 4)") for lab in labels)
    assert any(lab.startswith("passive (robots per speed: 4, 3)") for lab in labels)
    assert "actuated: no ok stride" in labels
    with pytest.raises(ValueError, match="dpi"):
        cp.save_compare_figures(t, out, dpi=0)
    with pytest.raises(ValueError, match="out_dir"):
        cp.save_compare_figures(t, str(tmp_path / "none"))


def test_a_case_waits_for_its_warm_start():
    """The pool starts the first case whose warm-start case has finished, in the study's order."""
    queue = [(0, None, 3.0), (1, None, 2.5), (1, None, 3.0)]
    done = {"0@2.5"}
    ready = lambda t: t[0] != 0 and f"0@{t[2]!r}" in done or t[0] == 0     # noqa: E731
    assert cs._next_ready(queue, ready) == 0
    done.clear()
    assert cs._next_ready(queue[1:], lambda t: f"0@{t[2]!r}" in done) is None
    done.add("0@2.5")
    assert cs._next_ready(queue[1:], lambda t: f"0@{t[2]!r}" in done) == 0
    assert cs._warm_source(0, 2.5, [2.5, 3.0]) is None and cs._warm_source(0, 3.0, [2.5, 3.0]) == "0@2.5"
    assert cs._warm_source(4, 3.0, [2.5, 3.0]) == "0@3.0"


def test_a_warm_start_that_does_not_converge_is_followed_by_the_default_start(monkeypatch):
    import flexspine.optimize.stride as st

    calls = []
    monkeypatch.setattr(st, "optimize_stride", _fake_stride(calls, warm_stalls=True))
    warm = {"rigid": _result("rigid", 0.1).detail["orbit"].to_json()}
    rows = cs.stride_rows(2, flexspine.Robot.bqr3(), 3.0, ["rigid"], warm=warm)
    assert calls == [("rigid", "cot", None, True), ("rigid", "cot", None, False)]
    assert rows[0]["ok"] and rows[0]["value"] == 0.15
    assert rows[0]["start"] == "default start (from the warm start: Maximum_Iterations_Exceeded)"
