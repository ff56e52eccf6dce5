"""examples/passive_stride_speeds.py without a long solve: its argument checks, the continuation's
speed order, the orbits' JSON round trip, and the CSV / summary / figure writers on a made-up
result table (docs/optimize-passive.md, "Over speed")."""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
import passive_stride_speeds as pss  # noqa: E402  (examples/passive_stride_speeds.py)


def _row(speed, problem, ok, value, k_s=math.nan, **kw):
    row = pss.empty_row(speed, problem)
    row.update(ok=ok, converged=kw.pop("converged", ok), feasible=ok, value=value, k_s=k_s, k_s_law=131.43,
               kkt=1e-9, violation=1e-13, iterations=100, status=kw.pop("status", "Solve_Succeeded"), **kw)
    return row


def test_speeds_are_checked():
    assert pss.parse_speeds("2.5,3.0, 2") == [2.5, 3.0, 2.0]
    with pytest.raises(ValueError, match="--speeds.*0.5 .. 10"):
        pss.parse_speeds("2.5,11")
    with pytest.raises(ValueError, match="--speeds.*'fast' is not a number"):
        pss.parse_speeds("2.5,fast")
    with pytest.raises(ValueError, match="given twice"):
        pss.parse_speeds("2.5,2.50")
    with pytest.raises(ValueError, match="--speeds"):
        pss.parse_speeds(" ")
    with pytest.raises(ValueError, match="--speeds.*nan"):
        pss.parse_speeds("nan")


def test_problems_are_checked():
    assert pss.parse_problems("rigid,eq21") == ["eq21", "rigid"]
    with pytest.raises(ValueError, match="--problems must be .*eq21,free,rigid"):
        pss.parse_problems("eq21,actuated")
    with pytest.raises(ValueError, match="--problems"):
        pss.parse_problems("")


@pytest.mark.parametrize("argv, message", [
    (["--out", "X", "--max-iter", "0"], "--max-iter must be an int >= 1"),
    (["--out", "X", "--starts", "0"], "--starts must be an int >= 1"),
    (["--out", "X", "--restarts", "-1"], "--restarts must be an int >= 0"),
    (["--out", "X", "--speeds", "0.1"], "--speeds: each speed must lie in 0.5 .. 10"),
    (["--out", "X", "--from", "/nonexistent/orbit.pkl"], "--from: no such file"),
    (["--out", "X", "--resume", "/nonexistent/dir"], "--resume: no such folder"),
])
def test_command_line_errors_name_the_option(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        pss.main(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_out_must_be_a_folder_and_from_a_pickle_or_json(tmp_path, capsys):
    f = tmp_path / "file.txt"
    f.write_text("x")
    with pytest.raises(SystemExit):
        pss.main(["--out", str(f)])
    assert "--out must be a folder" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        pss.main(["--out", str(tmp_path / "o"), "--from", str(f)])
    assert "--from must be a .pkl/.pickle or .json file" in capsys.readouterr().err


def test_continuation_order_goes_outwards_from_the_anchor():
    assert pss.continuation_order([2.5, 3.0, 2.0, 3.5], 2.5) == [(2.5, None), (2.0, 2.5), (3.0, 2.5), (3.5, 3.0)]
    # every speed starts from the already-solved neighbour on its side of the anchor
    order = pss.continuation_order([1.5, 2.0, 2.5, 3.0, 3.5, 4.0], 3.0)
    assert order[0] == (3.0, None)
    seen = {3.0}
    for v, prev in order[1:]:
        assert prev in seen and abs(prev - v) <= 0.5 + 1e-12 and (prev - 3.0) * (v - 3.0) >= 0.0
        seen.add(v)
    assert [v for v, _ in order] == [3.0, 2.5, 3.5, 2.0, 4.0, 1.5]
    with pytest.raises(ValueError, match="anchor speed 2.5 m/s must be one of --speeds"):
        pss.continuation_order([2.0, 3.0], 2.5)


def test_anchor_is_the_start_nearest_home():
    assert pss.choose_anchor([2.0, 2.5, 3.0], [2.5, 3.5]) == 2.5
    assert pss.choose_anchor([2.0, 3.0, 3.5], [2.5, 3.5]) == 3.5
    assert pss.choose_anchor([3.0, 2.0], [2.0, 3.0]) == 2.0           # equal distance: the lower
    with pytest.raises(ValueError, match="must include a speed with a start"):
        pss.choose_anchor([2.0, 3.0], [2.5, 3.5])


def test_orbit_json_round_trip():
    from flexspine.optimize.stride import StrideOrbit
    from flexspine.stride.state import SectionState, StrideParams
    from flexspine.studies.stride_section import PASSIVE_STARTS

    z, p, _ = PASSIVE_STARTS[2.5]
    orbit = StrideOrbit(SectionState.from_vector(z), StrideParams.from_vector(p),
                        {"dt": 5e-4, "lift": 0.5, "clearance": None, "spine": "passive"}, 0.25, k_s=131.4)
    back = pss.orbit_from_json(pss.orbit_to_json(orbit))
    assert back == orbit
    with pytest.raises(ValueError, match="map option 'spine'"):
        pss.orbit_to_json(StrideOrbit(orbit.state, orbit.params, {"spine": object()}, 0.25))


def test_paired_differences_count_only_ok_rows():
    rows = [_row(2.5, "rigid", True, 0.1422), _row(2.5, "eq21", True, 0.0940, 131.4),
            _row(2.5, "free", False, 0.0464, 859.4, converged=True, reason="a_hBL asks 1.001 x its envelope"),
            _row(3.0, "rigid", False, math.nan, reason="no start converged"), _row(3.0, "eq21", True, 0.11, 180.0)]
    diffs = pss.paired_differences(rows)
    assert len(diffs) == 1
    v, prob, p, q, d = diffs[0]
    assert (v, prob) == (2.5, "eq21") and d == pytest.approx((0.0940 - 0.1422) / 0.1422, rel=1e-12)


def test_writers_on_a_made_up_table(tmp_path):
    rows = [_row(2.0, "eq21", True, 0.085, 96.0, phi_s_deg=-20.0),
            _row(2.5, "rigid", True, 0.1422, start="the rigid orbit (warm_start_orbit) (1 start)"),
            _row(2.5, "eq21", True, 0.0940, 131.4, start="reused: fixed3.pkl (3 starts)", binding="motor_a_hF"),
            _row(2.5, "free", False, 0.0464, 859.4, converged=True, reason="a_hBL asks 1.001 x its envelope"),
            _row(3.0, "free", True, 0.10, 400.0),
            _row(3.0, "rigid", False, math.nan, converged=False, status="Maximum_Iterations_Exceeded",
                 reason="no start converged (Maximum_Iterations_Exceeded)")]
    out = str(tmp_path)
    pss.write_csv(rows, os.path.join(out, "results.csv"))
    back = pss.read_csv(os.path.join(out, "results.csv"))
    assert [r["problem"] for r in back] == [r["problem"] for r in rows]
    for a, b in zip(rows, back):
        assert b["ok"] is a["ok"] and b["speed"] == a["speed"]
        assert (math.isnan(b["value"]) and math.isnan(a["value"])) or b["value"] == pytest.approx(a["value"], rel=1e-9)
        assert b["reason"] == a["reason"] and b["start"] == a["start"]
    text = pss.summary_text(back, ["the 2.5 m/s eq. 21 row reused"])
    assert "4 of 6 rows ok." in text
    assert "2.5 m/s, passive, eq. 21's k_s: CoT 0.0940 against the rigid trunk's 0.1422: -33.9 %" in text
    # the free row that is not ok is listed with its reason, and enters no difference
    assert "2.5 m/s, passive, k_s free: Solve_Succeeded; a_hBL asks 1.001 x its envelope" in text
    assert "k_s free:" not in text.split("## Paired")[1].split("## The optimal")[0]
    assert "3 m/s, rigid trunk: Maximum_Iterations_Exceeded" in text
    assert "2.5 m/s: k_s 859.4 N m/rad (**not ok, no result**) against eq. 21's 131.4 (ratio 6.54)" in text
    assert "the 2.5 m/s eq. 21 row reused" in text
    pss.write_summary(back, os.path.join(out, "summary.md"))
    written = pss.write_figures(back, out)
    for name in ("optimal_k_s.png", "cot_vs_speed.png", "summary.md", "results.csv"):
        path = os.path.join(out, name)
        assert os.path.getsize(path) > 200
    assert sorted(os.path.basename(p) for p in written) == ["cot_vs_speed.png", "optimal_k_s.png"]
    assert not [f for f in os.listdir(out) if "tmp" in f]        # no temporary file left beside them


def test_resume_takes_rows_and_orbits_of_an_earlier_folder(tmp_path):
    from flexspine.optimize.stride import StrideOrbit
    from flexspine.stride.state import SectionState, StrideParams
    from flexspine.studies.stride_section import PASSIVE_STARTS

    z, p, _ = PASSIVE_STARTS[3.5]
    orbit = StrideOrbit(SectionState.from_vector(z), StrideParams.from_vector(p), {"dt": 5e-4, "spine": "passive"},
                        0.2, k_s=233.3)
    pss.write_csv([_row(3.5, "eq21", True, 0.12, 233.3)], str(tmp_path / "results.csv"))
    pss.write_json({"orbits": {"3.5|eq21": pss.orbit_to_json(orbit)}}, str(tmp_path / "orbits.json"))
    rows, orbits = pss.load_resume([str(tmp_path)])
    assert list(rows) == ["3.5|eq21"] and rows["3.5|eq21"]["ok"] is True
    assert orbits["3.5|eq21"] == orbit


def test_candidate_starts_follow_the_neighbour():
    import flexspine

    robot = flexspine.Robot.bqr3()
    orbits = {"2.5|eq21": "E25", "2.5|free": "F25", "3|eq21": "E30"}
    free = [label for label, _ in pss.candidate_starts(robot, 3.0, "free", 2.5, orbits)]
    assert free[0] == "the eq. 21 optimum at 3 m/s"
    assert free[1:] == ["free optimum at 2.5 m/s moved to 3 (find_periodic_stride)", "free optimum at 2.5 m/s",
                        "eq21 optimum at 2.5 m/s moved to 3 (find_periodic_stride)", "eq21 optimum at 2.5 m/s"]
    starts = dict(pss.candidate_starts(robot, 3.0, "free", 2.5, orbits))
    assert starts["free optimum at 2.5 m/s"]() == "F25"
    # the anchor's eq. 21 problem without a given orbit starts from the stored bound, the rigid from its orbit
    assert [lbl for lbl, _ in pss.candidate_starts(robot, 2.5, "eq21", None, {})] == [
        "the stored passive bound at 2.5 m/s (lift 0.5)"]
    assert [lbl for lbl, _ in pss.candidate_starts(robot, 2.0, "rigid", None, {})] == [
        "the rigid orbit (warm_start_orbit)"]
    assert pss.candidate_starts(robot, 2.0, "eq21", None, {}) == []


def test_no_solve_writes_what_it_is_given_and_marks_the_rest(tmp_path):
    from flexspine.optimize.stride import StrideOrbit
    from flexspine.stride.state import SectionState, StrideParams
    from flexspine.studies.stride_section import PASSIVE_STARTS

    z, p, _ = PASSIVE_STARTS[2.5]
    orbit = StrideOrbit(SectionState.from_vector(z), StrideParams.from_vector(p), {"dt": 5e-4, "spine": "rigid"}, 0.2)
    given = tmp_path / "given"
    given.mkdir()
    pss.write_csv([_row(2.5, "rigid", True, 0.1422), _row(2.125, "eq21", True, 0.1109, 100.3)],
                  str(given / "results.csv"))
    pss.write_json({"orbits": {"2.5|rigid": pss.orbit_to_json(orbit)}}, str(given / "orbits.json"))
    out = tmp_path / "out"
    assert pss.main(["--speeds", "2.0,2.5", "--no-solve", "--resume", str(given), "--out", str(out)]) == 0
    rows = {(r["speed"], r["problem"]): r for r in pss.read_csv(str(out / "results.csv"))}
    assert rows[(2.5, "rigid")]["ok"] and rows[(2.125, "eq21")]["ok"]          # a stage between the speeds is kept
    assert rows[(2.0, "eq21")]["status"] == "not run" and not rows[(2.0, "eq21")]["ok"]
    assert len(rows) == 2 + 5
    assert "2 of 7 rows ok." in (out / "summary.md").read_text()
    assert "2.5|rigid" in (out / "orbits.json").read_text()
