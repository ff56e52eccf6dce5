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
