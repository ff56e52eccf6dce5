"""The experiment (section 4) at --quick size: result objects, tidy CSV and NPZ, every figure,
the report and the claims -- their content, not only that files exist."""

from __future__ import annotations

import json
import math
import os
import struct

import numpy as np
import pandas as pd
import pytest

from flexspine import Robot, plots
from flexspine.paper import table5
from flexspine.studies.claims import CLAIMS, VERDICTS, evaluate_claims, section7_findings
from flexspine.studies.reproduce import NPZ_FORMAT, TIDY_COLUMNS, experiment, npz_block
from flexspine.studies.report import summary_markdown, write_summary

QUICK_CASES = (table5()[0], table5()[3])                       # 2.5 and 7 m/s
QUICK_ANGLES = (math.radians(-15.0), math.radians(-55.0))
DT = 1e-3


PROGRESS = []


@pytest.fixture(scope="module")
def result():
    PROGRESS.clear()
    return experiment(cases=QUICK_CASES, spine_angles=QUICK_ANGLES, dt=DT,
                      progress=lambda done, total, label: PROGRESS.append((done, total, label)))


def _deepcopy(result, monkeypatch):
    """A deep copy of the quick result to alter (the core's Model is shared: it is constant)."""
    import copy

    from flexspine import _core

    monkeypatch.setitem(copy._deepcopy_dispatch, _core.Model, lambda x, memo: x)
    return copy.deepcopy(result)


def _all_methods(res):
    for r in res.runs:
        yield r, res.method_results(r)


@pytest.fixture
def all_feasible(result, monkeypatch):
    """The quick result with every run's verdict set to feasible and every mu bounded: what the claim,
    digest and figure logic does with valid runs (the real quick run has hardly any)."""
    res = _deepcopy(result, monkeypatch)
    for _, ms in _all_methods(res):
        for m in ms:
            m.summary.update(feasible=True, infeasible_reason="", friction_bounded=True, friction_note="")
    return res


def test_runs_and_lookup(result):
    assert len(result.runs) == len(QUICK_CASES) * (1 + len(QUICK_ANGLES))
    assert [r.phi_s0 for r in result.case_runs(1)] == [None, *QUICK_ANGLES]
    r = result.run(4, QUICK_ANGLES[1])
    assert r.case.v_STx == 7.0 and r.spine_angle_deg == pytest.approx(-55.0)
    assert result.run(1, "rigid").is_rigid
    with pytest.raises(KeyError):
        result.run(2, None)
    # both methods carry time arrays over take-off and flight
    for run in result.runs:
        for m in run.methods():
            for ph in (m.takeoff, m.flight):
                assert ph.t.ndim == 1 and ph.com.shape == (len(ph.t), 2) and ph.com_vel.shape == (len(ph.t), 2)
            assert m.takeoff.t[0] == 0.0
            assert m.flight.t[0] == pytest.approx(m.takeoff.t[-1])
    # progress: every simulation and every run reported, ending at total
    calls = PROGRESS
    # total = simulations (every trunk, plus the other torque variant of the rigid trunk) + runs
    # (and one step per case for the consistent take-off)
    assert calls[-1][0] == calls[-1][1] == 2 * len(result.runs) + 2 * len(QUICK_CASES)
    assert [c[0] for c in calls] == sorted(c[0] for c in calls)


def test_both_torque_variants_of_the_rigid_baseline(result):
    rows = result.variant_comparison()
    assert {(d["case"], d["variant"]) for d in rows} == {(c.index, v) for c in QUICK_CASES for v in ("fourier", "newton")}
    for d in rows:
        assert d["v_LO_error"] == pytest.approx(math.hypot(d["v_LOx"] - d["plan_v_LOx"], d["v_LOy"] - d["plan_v_LOy"]))


def test_tidy_csv_opens_in_pandas(result, tmp_path):
    path = result.save_csv(str(tmp_path / "results.csv"))
    df = pd.read_csv(path)
    assert tuple(df.columns) == TIDY_COLUMNS
    tidy = result.tidy()
    assert len(df) == len(tidy["t"]) == sum(len(m.takeoff.t) + len(m.flight.t) for r in result.runs
                                            for m in result.method_results(r))
    for col in TIDY_COLUMNS:
        if col not in ("trunk", "method", "phase", "spine", "torques", "feasible", "infeasible_reason"):
            assert pd.api.types.is_numeric_dtype(df[col]), col
    # every row carries its run's verdict, as the summary rows do (a reason beside every infeasible run)
    assert pd.api.types.is_bool_dtype(df["feasible"])
    verdicts = {(r["case"], round(r["phi_s0"], 6), r["method"]): (r["feasible"], r["infeasible_reason"])
                for r in result.summary_rows()}
    for (case, phi, method), g in df.groupby(["case", df.phi_s0.round(6), "method"]):
        ok, reason = verdicts[(case, phi, method)]
        assert g["feasible"].eq(ok).all() and g["infeasible_reason"].fillna("").eq(reason).all()
        assert ok == (reason == "")
    assert (~df["feasible"]).any() and df["feasible"].any()
    assert set(df["method"]) == {"paper", "full", "consistent_same_com", "consistent_same_legs",
                                 "consistent_same_legs_passive"}
    assert set(df["phase"]) == {"takeoff", "flight"}
    assert set(df["trunk"]) == {"rigid", "flexible"}
    assert df.loc[df["trunk"] == "rigid", "phi_s0"].eq(0.0).all()        # as the sweep's phi_s0: 0 is rigid
    assert set(df.loc[df["trunk"] == "flexible", "phi_s0"].round(6)) == {-15.0, -55.0}
    assert set(df.loc[df["trunk"] == "rigid", "spine"]) == {"locked"}
    assert set(df["torques"]) == {"fourier", "consistent"}
    # one row per case, trunk, method, phase and time step; an impact inside a phase (a joint stop of the
    # passive open loop) is recorded at its time before and after (flexspine.paper.energy): only those repeat
    keys = ["case", "trunk", "phi_s0", "method", "phase", "t"]
    impacts = {(r.case.index, 0.0 if r.phi_s0 is None else round(math.degrees(r.phi_s0), 6), m.method, name): t
               for r in result.runs for m in result.method_results(r)
               for name, ph in (("takeoff", m.takeoff), ("flight", m.flight))
               for t in [np.array([t_k for t_k, _ in ph.energy.impacts])] if t.size}
    repeated = df[df.duplicated(keys, keep=False)]
    assert set(repeated["method"]) <= {"consistent_same_legs_passive"}
    for row in repeated.itertuples():
        times = impacts[(row.case, round(row.phi_s0, 6), row.method, row.phase)]
        assert np.min(np.abs(times - row.t)) <= 1e-9, row      # the CSV's 10 digits; the steps are 1e-3 s apart
    # values are the result's: lift-off height and velocity of a run
    r = result.run(4, QUICK_ANGLES[1])
    sel = df[(df.case == 4) & (df.phi_s0.round(6) == -55.0) & (df.method == "full") & (df.phase == "takeoff")]
    assert sel["y"].iloc[-1] == pytest.approx(r.full.summary["y_LO"], rel=1e-9)
    assert sel["lambda_y_norm"].max() == pytest.approx(r.full.summary["peak_lambda_y"], rel=1e-9)
    assert sel["front_toe_below"].max() == 1.0
    paper = df[(df.case == 4) & (df.method == "paper") & (df.trunk == "flexible")]
    assert paper["toe_height_FL"].isna().all() and paper["spine_torque"].isna().all()
    fl = df[(df.case == 1) & (df.trunk == "rigid") & (df.method == "paper") & (df.phase == "flight")]
    assert fl["lambda_x"].eq(0).all() and fl["vx"].nunique() == 1


def test_npz_holds_the_arrays_and_summaries(result, tmp_path):
    path = result.save_npz(str(tmp_path / "results.npz"))
    with np.load(path) as z:
        assert str(z["format"]) == NPZ_FORMAT
        r = result.run(1, QUICK_ANGLES[0])
        np.testing.assert_array_equal(npz_block(z, case=1, phi_s0=-15, method="full", phase="takeoff")["q"],
                                      r.full.takeoff.q)
        np.testing.assert_array_equal(npz_block(z, case="1", phi_s0=-15, method="paper", phase="flight")["com"],
                                      r.paper.flight.com)
        rigid4 = npz_block(z, case=4, phi_s0=0, method="full", phase="takeoff")
        np.testing.assert_array_equal(rigid4["force"], result.run(4, None).full.takeoff.force)
        np.testing.assert_array_equal(rigid4["multipliers"], result.run(4, None).full.takeoff.multipliers)
        z_same_com = npz_block(z, case=1, phi_s0=-15, method="consistent_same_com", phase="takeoff")["q"]
        z_feasible = z["block_feasible"].copy()
        assert z["block_infeasible_reason"].shape == z_feasible.shape
        summary = json.loads(str(z["summary_json"]))
        # grouped arrays, not one key per run: a fixed set of keys whatever the number of runs
        assert len(z.files) < 60
        n_blocks = sum(2 * len(result.method_results(run)) for run in result.runs)
        assert len(z["block_start"]) == n_blocks and z["t"].shape == (int(z["block_stop"][-1]),)
        assert set(z["block_method"]) == {"paper", "full", "consistent_same_com", "consistent_same_legs",
                                          "consistent_same_legs_passive"}
        paper = z["block_method"] == "paper"
        q_col = list(z["fields"]).index("q")
        assert not z["block_fields"][paper, q_col].any() and z["block_fields"][~paper, q_col].all()
        with pytest.raises(KeyError, match="no block for case '2'"):
            npz_block(z, case=2, phi_s0=0, method="full", phase="takeoff")
    with pytest.raises(ValueError, match="layout"):
        npz_block({"t": np.zeros(3)}, case=1, phi_s0=0, method="full", phase="takeoff")
    assert summary["settings"]["dt"] == DT
    n_flex = sum(r.phi_s0 is not None for r in result.runs)
    assert len(summary["rows"]) == 3 * len(result.runs) + 2 * n_flex
    assert {row["method"] for row in summary["rows"]} == {"paper", "full", "consistent_same_com",
                                                          "consistent_same_legs", "consistent_same_legs_passive"}
    assert {(row["trunk"], round(row["phi_s0"], 9)) for row in summary["rows"]} == {("rigid", 0.0), ("flexible", -15.0),
                                                                          ("flexible", -55.0)}
    m = result.method_results(r)[2]
    np.testing.assert_array_equal(z_same_com, m.takeoff.q)
    # the findings rest on feasible consistent runs only: a case enters with a feasible rigid reference
    feasible_ref = {row["case_label"] for row in summary["rows"]
                    if row["method"] == "consistent_same_com" and row["trunk"] == "rigid" and row["feasible"]}
    assert set(summary["consistent_findings"]) == feasible_ref
    assert all(isinstance(row["feasible"], bool) and isinstance(row["infeasible_reason"], str)
               for row in summary["rows"])
    assert list(z_feasible) == [bool(row["feasible"]) for row in summary["rows"] for _ in ("takeoff", "flight")]
    assert len(summary["lambda_rigid_comparison"]) == len(QUICK_CASES)


def test_npz_blocks_give_back_every_array_of_every_method(result):
    z = result.npz_arrays()
    labels = result.case_label_map
    seen = 0
    for run in result.runs:
        phi = 0.0 if run.phi_s0 is None else math.degrees(run.phi_s0)
        for m in result.method_results(run):
            for phase in ("takeoff", "flight"):
                ph = getattr(m, phase)
                block = npz_block(z, case=labels[run.case], phi_s0=phi, method=m.method, phase=phase)
                names = (("spine_angle", "spine_rate") if m.method == "paper" else
                         ("q", "qd", "qdd", "u", "toe_forces", "toe_height", "spine_torque", "multipliers"))
                expected = {f: getattr(ph, f) for f in ("t", "com", "com_vel", "phi_B", "phi_F", "omega_B", "force")
                            + names}
                expected.update(ph.energy.as_columns())
                assert set(block) == set(expected)
                for f, a in expected.items():
                    np.testing.assert_array_equal(block[f], np.asarray(a), err_msg=f"{m.method} {phase} {f}")
                seen += 1
    assert seen == len(z["block_start"])


# ----------------------------------------------------------------------------- figures
def _lines(ax, *gids):
    """The data lines of an axes (plots tags them with gid "takeoff", "flight", "paper", ...)."""
    gids = gids or ("takeoff", "flight")
    return [ln for ln in ax.get_lines() if ln.get_gid() in gids]


def _labels_have_units(ax):
    return "[" in ax.get_xlabel() and "]" in ax.get_xlabel() and "[" in ax.get_ylabel() and "]" in ax.get_ylabel()


@pytest.mark.parametrize("method", ["paper", "full"])
def test_fig11_content(result, method):
    fig = plots.fig11_trajectory(result, method)
    axes = [a for a in fig.axes if a.get_visible()]
    assert len(axes) == len(QUICK_CASES)
    n_trunks = 1 + len(QUICK_ANGLES)
    for ax, case in zip(axes, QUICK_CASES):
        assert f"{case.v_STx:g} m/s" in ax.get_title()
        assert _labels_have_units(ax)
        lines = _lines(ax)
        assert len(lines) == 2 * n_trunks
        styles = [ln.get_linestyle() for ln in lines]
        assert styles.count("--") == n_trunks and styles.count("-") == n_trunks       # take-off dashed, flight solid
        # the plotted data are the result's CoM paths
        runs = result.case_runs(case.index)
        m = runs[0].paper if method == "paper" else runs[0].full
        np.testing.assert_array_equal(lines[0].get_ydata(), m.takeoff.com[:, 1])
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "rigid trunk" in labels and any("-55" in t for t in labels) and "take-off" in labels and "flight" in labels
    flags = [ln for ax in axes for ln in ax.get_lines() if ln.get_gid() == "flag"]
    if method == "full":     # -55 deg puts a front toe below the ground in both cases: flagged on the figure
        assert len(flags) >= len(QUICK_CASES) and "front toe below ground in take-off" in labels
    else:
        assert not flags
    assert ("paper's method" if method == "paper" else "full 12-DOF model") in fig._suptitle.get_text()


def test_fig12_fig13_content(result):
    fig = plots.fig12_velocity(result, "full")
    assert len(fig.axes) == 2 * len(QUICK_CASES)
    assert all(_labels_have_units(ax) for ax in fig.axes)
    ax = fig.axes[1]                                      # vertical velocity, 2.5 m/s
    assert "vertical" in ax.get_title() and "2.5 m/s" in ax.get_title()
    r = result.run(1, None)
    np.testing.assert_array_equal(_lines(ax)[0].get_ydata(), r.full.takeoff.com_vel[:, 1])

    fig = plots.fig13_ground_force(result, "paper")
    assert len(fig.axes) == 2 * len(QUICK_CASES)
    ax = fig.axes[3]                                      # vertical force, 7 m/s
    assert "y direction" in ax.get_title() and "7 m/s" in ax.get_title()
    assert "m_0 g" in ax.get_ylabel()
    lines = _lines(ax)
    assert len(lines) == 1 + len(QUICK_ANGLES) and all(ln.get_linestyle() == "--" for ln in lines)
    r = result.run(4, None)
    w = r.rigid.robot.m0 * r.rigid.robot.g
    np.testing.assert_allclose(lines[0].get_ydata(), r.paper.takeoff.force[:, 1] / w)
    assert max(lines[0].get_ydata()) == pytest.approx(r.paper.summary["peak_lambda_y"])


def test_energy_and_comparison_figures(result):
    fig = plots.fig_energy(result, "full")
    assert len(fig.axes) == 4 * len(QUICK_CASES)
    residual_axes = fig.axes[3 * len(QUICK_CASES):]
    for ax in residual_axes:
        top = max(np.max(np.abs(ln.get_ydata())) for ln in _lines(ax))
        assert top < 1e-2                                  # the full model's books close (J)
    paper = plots.fig_energy(result, "paper")
    tops = [max(np.max(np.abs(ln.get_ydata())) for ln in _lines(ax)) for ax in paper.axes[3 * len(QUICK_CASES):]]
    assert min(tops) > 1.0                                 # eq. 26 adds energy without work


def _comparison_checks(res):
    fig = plots.fig_comparison(res)
    assert len(fig.axes) == 4 * len(QUICK_CASES)
    ax = fig.axes[2]                                        # lift-off v_y against phi_s0, 2.5 m/s
    assert "start spine angle" in ax.get_xlabel() and "[m/s]" in ax.get_ylabel()
    for method in ("full", "paper"):
        ms = [getattr(res.run(1, a), method) for a in QUICK_ANGLES]
        values = [m.summary["v_LOy"] for m in ms]
        ok = [m.summary["feasible"] for m in ms]
        (line,) = _lines(ax, method)
        np.testing.assert_allclose(line.get_xdata(), [-15.0, -55.0])
        # a feasible run on the method's line, an infeasible one only as a grey cross beside it
        np.testing.assert_allclose(line.get_ydata(), [v if o else np.nan for v, o in zip(values, ok)])
        grey = _lines(ax, f"{method}-infeasible")
        if all(ok):
            assert not grey
        else:
            (cross,) = grey
            assert cross.get_color() == plots.INFEASIBLE_COLOR
            np.testing.assert_allclose(cross.get_ydata(), [v for v, o in zip(values, ok) if not o])
    rigid_ok = res.run(1, None).full.summary["feasible"]
    (rigid,) = _lines(ax, "rigid-full" if rigid_ok else "rigid-full-infeasible")
    assert rigid.get_ydata()[0] == pytest.approx(res.run(1, None).full.summary["v_LOy"])
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "paper's method" in labels and "full model" in labels and "front toe below ground in take-off" in labels
    return fig, labels


def test_comparison_figure(result, all_feasible):
    _, labels = _comparison_checks(all_feasible)
    assert not any("infeasible" in t for t in labels)
    fig, labels = _comparison_checks(result)
    assert any("infeasible" in t for t in labels)
    # the infeasible runs' paths are grey, the feasible ones in their trunk's colour
    for ax in (fig.axes[0], fig.axes[1]):
        method = "paper" if ax is fig.axes[0] else "full"
        for r, ln in zip(result.case_runs(1), _lines(ax, "takeoff")):
            assert (ln.get_color() == plots.INFEASIBLE_COLOR) == (not getattr(r, method).summary["feasible"])


def _png_size(path):
    with open(path, "rb") as fh:
        head = fh.read(24)
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


def test_save_figures_writes_every_png(result, tmp_path):
    seen = []
    paths = plots.save_figures(result, str(tmp_path), dpi=40, progress=lambda d, n, l: seen.append((d, n, l)))
    assert set(paths) == set(plots.FIGURE_FILES)
    for key, path in paths.items():
        w, h = _png_size(path)
        fig_w, fig_h = {"fig11": (11.0, 4.0 * 1 + 1.4)}.get(key[:5], (None, None))
        assert w > 200 and h > 150
        if fig_w is not None:
            assert (w, h) == (round(fig_w * 40), round(fig_h * 40))
        assert os.path.getsize(path) > 5000
    assert seen[-1][0] == seen[-1][1] == len(plots.FIGURE_FILES)
    with pytest.raises(ValueError, match="dpi"):
        plots.save_figures(result, str(tmp_path), dpi=5)


# ----------------------------------------------------------------------------- report and claims
def test_claims_have_verdicts_and_numbers(all_feasible):
    result = all_feasible
    claims = evaluate_claims(result)
    assert [c.id for c in claims] == [c[0] for c in CLAIMS]
    for c in claims:
        for method in ("paper", "full"):
            assert c.verdicts[method] in VERDICTS
            assert c.evidence[method]
    by_id = {c.id: c for c in claims}
    # geometry: the start CoM falls with |phi_s0| for every method
    assert set(by_id["4.1a"].verdicts.values()) == {"borne out"}
    assert set(by_id["4.1a"].verdicts) == set(result.methods)
    # the full model's rigid trunk stays higher than the flexible ones at lift-off (docs/model.md section 7)
    assert by_id["5b"].verdicts["full"] == "not borne out"
    # numbers in the evidence are the summaries'
    y = result.run(1, QUICK_ANGLES[1]).paper.summary["y_LO"]
    assert any(f"{y:.3g}" in line for line in by_id["4.1c"].evidence["paper"])


def test_claims_not_testable_with_one_angle():
    res = experiment(cases=QUICK_CASES[:1], spine_angles=QUICK_ANGLES[:1], dt=DT, compare_variants=False)
    by_id = {c.id: c for c in evaluate_claims(res)}
    assert by_id["4.1c"].verdicts["paper"] == "not testable"       # a trend needs two angles
    assert by_id["4.1e"].verdicts["full"] == "not testable"        # needs two speeds
    assert by_id["5b"].verdicts["full"] in VERDICTS


def test_section7_findings(result):
    findings = {f.id: f for f in section7_findings(result)}
    assert {"7.1", "7.2", "7.3", "7.4", "7.5", "7.6", "7.7", "7.8", "7.9"} <= set(findings)
    assert findings["7.2"].agrees == "yes"        # u_rigid barely lifts the rigid robot
    assert findings["7.5"].agrees == "yes"        # impact energy loss > 0
    assert findings["7.6"].agrees == "yes"        # front toes flagged for -55 deg
    assert findings["7.7"].agrees == "yes"        # newton closer to the plan
    assert all(f.agrees in ("yes", "no", "partly") and f.ours for f in findings.values())


def test_summary_report_content(result, tmp_path):
    text = summary_markdown(result)
    path = write_summary(result, str(tmp_path / "summary.md"))
    assert open(path).read() == text
    for heading in ("## 1. The paper's method", "## 2. The full model", "## 3. lambda_flex of the rigid-trunk",
                    "## 4. Inverse-dynamics variants", "## 5. The paper's claims", "## 6. docs/model.md section 7",
                    "## 7. Where we differ"):
        assert heading in text
    sec1 = text.split("## 1.")[1].split("## 2.")[0]
    sec2 = text.split("## 2.")[1].split("## 3.")[0]
    for sec in (sec1, sec2):
        rows = [ln for ln in sec.splitlines() if ln.startswith("| 2.5 ") or ln.startswith("| 7 ")]
        assert len(rows) == len(result.runs)                  # one row per case and trunk
    # a full-model row carries its numbers and flags
    r = result.run(4, QUICK_ANGLES[1])
    row = next(ln for ln in sec2.splitlines() if ln.startswith("| 7 | -55° |"))
    assert f"{r.full.summary['y_LO']:.3f}" in row and f"{r.full.summary['impact_energy_loss']:.1f}" in row
    assert "front toe below ground" in row
    comp = result.lambda_rigid_comparison()[0]
    assert f"{comp['max_dy_norm']:.3f}" in text.split("## 3.")[1].split("## 4.")[0]
    for c in CLAIMS:
        assert f"### {c[0]} " in text
    assert "paper's method" in text and "not physics" in text


def test_summary_opens_with_the_answer_from_the_results(all_feasible):
    result = all_feasible
    text = summary_markdown(result)
    lines = text.splitlines()
    assert lines[2] == "## The answer"                       # right after the title
    digest = text.split("## The answer")[1].split("## Settings")[0]
    assert len(digest.splitlines()) < 40                      # one screen
    assert text.index("## Settings") < text.index("## 1. The paper's method")
    rows = {(r["case_label"], round(r["phi_s0"], 6), r["method"]): r for r in result.summary_rows()}
    claims = evaluate_claims(result)
    for method, title in (("paper", "paper's method"), ("full", "full model")):
        line = next(ln for ln in digest.splitlines() if ln.startswith(f"| {title} |"))
        # the lift-off v_y change of every flexed trunk against its case's rigid one, in %, from the results
        changes = [100.0 * (rows[(lab, phi, method)]["v_LOy"] / rows[(lab, 0.0, method)]["v_LOy"] - 1.0)
                   for (lab, phi, m) in rows if m == method and phi != 0.0]
        assert line.split(" | ")[1] == f"{min(changes):+.1f} to {max(changes):+.1f}"
        borne = sum(c.verdicts[method] == "borne out" for c in claims)
        testable = sum(c.verdicts[method] != "not testable" for c in claims)
        assert f"{borne} of {testable}" in line.split(" | ")[-1]
    rigid = result.run(1, None)
    assert f"v_LO ({rigid.full.summary['v_LOx']:.2f}, {rigid.full.summary['v_LOy']:.2f})" in digest
    below = sum(bool(r.full.summary["front_toe_below"]) for r in result.runs if r.phi_s0 is not None)
    assert f"a front toe goes below the ground in {below} of {len(result.runs) - len(QUICK_CASES)} runs" in digest


def test_cases_sharing_an_index_are_kept_apart(tmp_path):
    """A copy made with dataclasses.replace keeps its index: results are keyed by the case object."""
    import dataclasses

    a = table5()[3]                                        # 7 m/s, index 4
    b = dataclasses.replace(a, c=0.17)                     # same index and speed, another toe position
    res = experiment(cases=(a, b), spine_angles=(math.radians(-25.0),), dt=DT)
    robot = Robot.bqr3()
    assert res.case_label(a) == "4a" and res.case_label(b) == "4b"
    ra, rb = res.run(a, None), res.run(b, None)
    assert ra.case is a and rb.case is b and ra is not rb
    assert ra.rigid.case.c == a.c and rb.rigid.case.c == b.c
    # each case's own full-model baselines: the toe stands where that case puts it
    for case in (a, b):
        for variant, full in res.variant_baselines[case].items():
            toes = robot.toe_positions(np.asarray(full.takeoff.q)[0])
            assert full.plan.torques == variant and toes[2, 0] == pytest.approx(case.c, abs=1e-9)
        np.testing.assert_array_equal(res.run(case, None).full.takeoff.com,
                                      res.variant_baselines[case][res.torques].takeoff.com)
    assert res.variant_baselines[a]["fourier"] is not res.variant_baselines[b]["fourier"]
    assert ra.full.summary["y_LO"] != rb.full.summary["y_LO"]
    with pytest.raises(KeyError, match="2 cases of this experiment have index 4"):
        res.run(4, None)
    assert [r.case for r in res.case_runs(b)] == [b, b]
    # tables and files carry the labels; nothing of one case is reported under the other
    rows = res.variant_comparison()
    assert {(d["case_label"], d["variant"]) for d in rows} == {(x, v) for x in ("4a", "4b") for v in ("fourier", "newton")}
    by = {(d["case_label"], d["variant"]): d for d in rows}
    assert by[("4a", "fourier")]["y_LO"] == pytest.approx(ra.full.summary["y_LO"])
    assert by[("4b", "fourier")]["y_LO"] == pytest.approx(rb.full.summary["y_LO"])
    csv = tmp_path / "r.csv"
    res.save_csv(str(csv))
    df = pd.read_csv(csv, dtype={"case_label": str})
    assert set(df["case_label"]) == {"4a", "4b"} and set(df["case"]) == {4}
    sel = df[(df.case_label == "4b") & (df.method == "full") & (df.trunk == "rigid") & (df.phase == "takeoff")]
    assert sel["y"].iloc[-1] == pytest.approx(rb.full.takeoff.com[-1, 1], rel=1e-9)
    npz = np.load(res.save_npz(str(tmp_path / "r.npz")))
    assert np.allclose(npz_block(npz, case="4a", phi_s0=0, method="full", phase="takeoff")["com"], ra.full.takeoff.com)
    assert np.allclose(npz_block(npz, case="4b", phi_s0=0, method="full", phase="takeoff")["com"], rb.full.takeoff.com)
    assert set(npz["block_case_label"]) == {"4a", "4b"} and set(npz["block_case"]) == {4}
    text = summary_markdown(res)
    assert "7 (case 4a)" in text and "7 (case 4b)" in text
    assert any("7 m/s (case 4b)" in line for f in section7_findings(res) for line in f.ours)
    assert json.loads(str(npz["summary_json"]))["settings"]["case_labels"] == ["4a", "4b"]


def test_equal_cases_and_bad_options_are_refused_before_any_work(monkeypatch):
    import importlib

    ex = importlib.import_module("flexspine.studies.reproduce")

    def no_work(*args, **kwargs):
        raise AssertionError("work started before the input was checked")

    monkeypatch.setattr(ex, "rigid_flight", no_work)
    a = table5()[0]
    for kwargs, message in [
        ({"cases": (a, table5()[0])}, r"cases\[1\] equals cases\[0\]"),
        ({"cases": (a, "case 2")}, r"cases\[1\] must be a Table5Case"),
        ({"cases": 3}, "cases must be a sequence"),
        ({"workers": 0}, "workers must lie in 1..1024"),
        ({"workers": 2.5}, "workers must be None or an integer"),
        ({"workers": True}, "workers must be None or an integer"),
        ({"progress": "yes"}, "progress must be None or a callable"),
        ({"knee": "sideways"}, "knee must be one of"),
        ({"include_rigid": "no"}, "include_rigid must be True or False"),
        ({"compare_variants": None}, "compare_variants must be True or False"),
        ({"stabilization": float("nan")}, "stabilization must be a finite rate"),
        ({"flight_cap": 0.0}, "flight_cap must be a finite time"),
        ({"spine_angles": 0.3}, "spine_angles must be a sequence"),
    ]:
        kwargs.setdefault("cases", (a,))
        with pytest.raises(ValueError, match=message):
            ex.experiment(dt=DT, **kwargs)


def test_duplicate_spine_angles_are_refused_naming_the_argument(monkeypatch):
    import importlib

    ex = importlib.import_module("flexspine.studies.reproduce")
    monkeypatch.setattr(ex, "rigid_flight", lambda *a, **k: pytest.fail("work started before the input was checked"))
    for angles, message in [
        ([math.radians(-15), math.radians(-15)], r"spine_angles\[1\] .*\(-15 deg\) repeats spine_angles\[0\]"),
        ([math.radians(-5), math.radians(-25), math.radians(-5)], r"spine_angles\[2\] .*repeats spine_angles\[0\]"),
    ]:
        with pytest.raises(ValueError, match=message):
            ex.experiment(cases=(table5()[0],), spine_angles=angles, dt=DT)


# ----------------------------------------------------------------------------- the consistent method
def test_consistent_method_answers_the_papers_question(result):
    """docs/model.md 8 directions at --quick size: the same CoM plan keeps the lift-off velocity (within
    1 %) and lowers G; the same leg torques with eq. 22 gain v_y; mu needed is one exact value per
    method (the consistent rigid plan's supremum equals the plan's)."""
    for case in QUICK_CASES:
        rigid = result.method_results(result.run(case, None))[2].summary
        for phi in QUICK_ANGLES:
            same_com, legs, passive = (m.summary for m in result.method_results(result.run(case, phi))[2:])
            assert abs(same_com["v_GLOy"] / rigid["v_GLOy"] - 1.0) < 0.01
            assert abs(same_com["v_GLOx"] / rigid["v_GLOx"] - 1.0) < 0.01
            assert same_com["y_G_ST"] < rigid["y_G_ST"] - 0.02
            assert legs["v_GLOy"] > rigid["v_GLOy"] and legs["v_GLOx"] < rigid["v_GLOx"]
            assert abs(math.degrees(math.radians(same_com["theta_LA_deg"])) + 15.0) < 0.05
        plan = result.method_results(result.run(case, None))[2].detail.plan
        assert rigid["friction_ratio"] == plan.diagnostics.mu_needed
    md = summary_markdown(result)
    assert "## 8. The consistent take-off" in md and "same CoM plan" in md and "**Feasibility**" in md


def test_consistent_paragraph_of_feasible_runs(all_feasible):
    md = summary_markdown(all_feasible)
    assert "## 8. The consistent take-off" in md and "same CoM plan" in md and "Same leg torques" in md
    assert "**Feasibility**" not in md


def test_consistent_figure_shows_the_three_methods(all_feasible):
    result = all_feasible
    fig = plots.fig_consistent(result)
    try:
        axes = fig.axes
        vy = axes[1]                       # first case, lift-off v_y against the spine angle
        gids = {ln.get_gid() for ln in vy.get_lines()}
        assert {"paper", "full", "consistent_same_com", "consistent_same_legs"} <= gids
        line = next(ln for ln in vy.get_lines() if ln.get_gid() == "consistent_same_com")
        rigid = result.method_results(result.run(QUICK_CASES[0], None))[2].summary["v_LOy"]
        assert line.get_ydata()[0] == pytest.approx(rigid)
        mu = axes[2]
        assert mu.get_yscale() == "log" and any(ln.get_gid() == "full-high" for ln in mu.get_lines())
    finally:
        plt_close(fig)


def plt_close(fig):
    import matplotlib.pyplot as plt

    plt.close(fig)

def test_front_toe_below_uses_the_ground_tolerance(result, tmp_path):
    from flexspine import animation
    from flexspine.paper import freeflight
    from flexspine.ground import BELOW_GROUND_TOL, front_toe_below

    h = np.array([[-1e-12, 0.2, 0.0, 0.0],      # a toe at a touch-down event: on the ground
                  [0.1, -0.9e-6, 0.0, 0.0],     # within the tolerance
                  [-2e-6, 0.1, 0.0, 0.0],       # below
                  [0.1, 0.1, -1.0, -1.0]])      # back toes do not count
    assert front_toe_below(h).tolist() == [False, False, True, False]
    with pytest.raises(ValueError, match=r"toe_height must have shape \(n, 4\)"):
        front_toe_below(np.zeros((3, 2)))
    # one tolerance in the project: the core's touch-down clearance
    assert BELOW_GROUND_TOL == freeflight.TOUCHDOWN_CLEARANCE == -animation.BELOW_GROUND == 1e-6
    # the CSV column says what the summaries say, sample by sample
    df = pd.read_csv(result.save_csv(str(tmp_path / "r.csv")), dtype={"case_label": str})
    for r in result.runs:
        rows = df[(df.case_label == result.case_label(r.case)) & (df.method == "full")]
        if r.phi_s0 is None:
            sel = rows[rows.trunk == "rigid"]
        else:
            sel = rows[(rows.trunk == "flexible") & (rows.phi_s0.round(6) == round(r.spine_angle_deg, 6))]
        to = sel[sel.phase == "takeoff"]["front_toe_below"].to_numpy().astype(bool)
        fl = sel[sel.phase == "flight"]["front_toe_below"].to_numpy().astype(bool)
        assert to.tolist() == front_toe_below(r.full.takeoff.toe_height).tolist()
        assert fl.any() == r.full.summary["front_toe_below_flight"]
        assert to.any() == r.full.summary["front_toe_below"]


# ----------------------------------------------------------------------------- section 7 can say "no"
@pytest.fixture
def altered(result, monkeypatch):
    """A deep copy of the quick result to alter (the core's Model is shared: it is constant)."""
    return _deepcopy(result, monkeypatch)


def _finding(res, fid):
    return next(f for f in section7_findings(res) if f.id == fid)


def _says_no(res, fid, reason):
    f = _finding(res, fid)
    assert f.agrees == "no", (fid, f.agrees, f.note)
    assert reason in f.note, (fid, f.note)


def test_section7_agrees_on_the_real_run(result):
    assert {f.id: f.agrees for f in section7_findings(result)} == {
        "7.1": "yes", "7.2": "yes", "7.3": "yes", "7.4": "yes", "7.5": "yes", "7.6": "yes", "7.7": "yes",
        "7.8": "yes", "7.9": "yes"}


def test_7_1_says_no_when_the_energy_does_not_balance(altered):
    for r in altered.runs:
        r.full.summary["energy_residual_max"] = 1e-3 * abs(r.full.summary["E_total_ST"]) + 1.0
    _says_no(altered, "7.1", "energy balance misses")


def test_7_2_says_no_when_the_robot_lifts_off_as_planned(altered):
    for case in altered.cases:
        r = altered.run(case, None)
        r.full.summary["v_LOy"] = float(r.rigid.v_LO[1])
    _says_no(altered, "7.2", "at least half the planned v_y in 2.5 m/s, 7 m/s")


def test_7_3_says_no_when_the_rear_trunk_keeps_turning_with_the_spine(altered):
    for r in altered.runs:
        if r.phi_s0 is not None:
            ref = altered.run(r.case, None).full.summary["liftoff_phi_B_deg"]
            r.full.summary["liftoff_phi_B_deg"] = ref + 10.0 * math.copysign(1.0, -r.phi_s0)
    _says_no(altered, "7.3", "does not counter-rotate")


def test_7_4_says_no_when_the_spring_alone_follows_eq_22(altered):
    for r in altered.runs:
        if r.phi_s0 is not None:
            r.full.takeoff.spine_torque[:] = 0.0
    _says_no(altered, "7.4", "the spring alone follows eq. 22")
    for r in altered.runs:                               # the passive spine: ends at eq. 22's angle
        if r.phi_s0 is not None:
            object.__setattr__(r, "spine", "passive")
            r.full.summary["spine_angle_LO_deg"] = -math.degrees(r.phi_s0)
    _says_no(altered, "7.4", "the spring alone ends within 1° of eq. 22")


def test_7_5_says_no_without_energy_loss(altered):
    for r in altered.runs:
        r.full.summary["impact_energy_loss"] = 0.0
    _says_no(altered, "7.5", "no energy is lost at lift-off")


def test_7_6_says_no_when_no_front_toe_goes_below(altered):
    for r in altered.runs:
        r.full.summary["front_toe_below"] = False
    _says_no(altered, "7.6", "has a front toe below the ground")


def test_7_7_says_no_when_the_fourier_force_meets_the_plan(altered):
    for case in altered.cases:
        plan_v = np.asarray(altered.run(case, None).rigid.v_LO, dtype=float)
        altered.variant_baselines[case]["fourier"].liftoff_com_vel[:] = plan_v
    _says_no(altered, "7.7", "the Fourier force comes at least as close")


def test_7_8_says_no_when_the_friction_demand_is_low(altered):
    rows = altered.lambda_rigid_comparison()
    for row in rows:
        row["friction_fourier"] = row["friction_fourier_high"] = row["friction_fourier_loaded"] = 0.5
    object.__setattr__(altered, "lambda_rigid_comparison", lambda: rows)
    _says_no(altered, "7.8", "stays within a friction ratio of 1")


def test_7_9_says_no_when_no_toe_lands(altered):
    for r in altered.runs:
        r.full.summary["flight_end"] = "cap"
        r.full.summary["touchdown_toe"] = None
    _says_no(altered, "7.9", "no toe reaches the ground before the flight cap")


def test_a_verdict_other_than_yes_needs_its_reason():
    from flexspine.studies.claims import ClaimResult, Finding

    for agrees in ("no", "partly", "not testable"):
        with pytest.raises(ValueError, match="without its reason"):
            Finding("7.x", "statement", ["numbers"], agrees)
    with pytest.raises(ValueError, match="agrees must be one of"):
        Finding("7.x", "statement", ["numbers"], "maybe", "why")
    with pytest.raises(ValueError, match="without its evidence"):
        ClaimResult("4.1a", "4.1", "claim", "test", {"paper": "not borne out"}, {"paper": []})


def test_data_files_are_replaced_whole_or_not_at_all(result, tmp_path, monkeypatch):
    csv, npz, md = tmp_path / "r.csv", tmp_path / "r.npz", tmp_path / "s.md"
    result.save_csv(str(csv))
    result.save_npz(str(npz))
    write_summary(result, str(md))
    old = (csv.read_bytes(), npz.read_bytes(), md.read_bytes())

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savetxt", broken)
    monkeypatch.setattr(np, "savez_compressed", broken)
    import flexspine.studies.report as report

    monkeypatch.setattr(report, "summary_markdown", lambda *a, **k: "x" * 10 + broken())
    for call in (lambda: result.save_csv(str(csv)), lambda: result.save_npz(str(npz)),
                 lambda: write_summary(result, str(md))):
        with pytest.raises(OSError, match="disk full"):
            call()
    assert (csv.read_bytes(), npz.read_bytes(), md.read_bytes()) == old
    assert sorted(os.listdir(tmp_path)) == ["r.csv", "r.npz", "s.md"]
    monkeypatch.undo()
    assert result.save_npz(str(tmp_path / "noext")) == str(tmp_path / "noext.npz")
    assert (tmp_path / "noext.npz").is_file()


def _compare_script():
    import importlib.util

    path = os.path.join(os.path.dirname(__file__), os.pardir, "scripts", "compare_reproduce.py")
    spec = importlib.util.spec_from_file_location("compare_reproduce", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_results_of_the_earlier_flat_layout_compare_equal_and_a_changed_number_is_found(result, tmp_path):
    cmp = _compare_script()
    new = result.save_npz(str(tmp_path / "new.npz"))
    # the earlier layout: one key per case, trunk, method, phase and field; the earlier names in the rows
    labels = result.case_label_map
    arrays = result.npz_arrays()
    flat = {}
    for run in result.runs:
        trunk = "rigid" if run.phi_s0 is None else f"s{run.spine_angle_deg:g}"
        phi = 0.0 if run.phi_s0 is None else run.spine_angle_deg
        for m in result.method_results(run):
            for phase in ("takeoff", "flight"):
                block = npz_block(arrays, case=labels[run.case], phi_s0=phi, method=m.method, phase=phase)
                flat.update({f"c{labels[run.case]}_{trunk}_{m.method}_{phase}_{f}": a for f, a in block.items()})
    summary = result.summary_dict()
    for row in summary["rows"]:
        row["spine_angle_deg"] = float("nan") if row["trunk"] == "rigid" else row.pop("phi_s0")
        row.pop("phi_s0", None)
        row["spine_mode"], row["torque_variant"] = row.pop("spine"), row.pop("torques")
        row["trunk"] = "rigid" if row["trunk"] == "rigid" else f"{row['spine_angle_deg']:g} deg"
    flat["summary_json"] = np.array(json.dumps(summary))
    np.savez_compressed(tmp_path / "old.npz", **flat)
    assert cmp.compare_npz(str(tmp_path / "old.npz"), new) == []
    key = next(k for k in flat if k.endswith("_full_takeoff_q"))
    flat[key] = flat[key].copy()
    flat[key][3, 4] = np.nextafter(flat[key][3, 4], np.inf)          # one bit of one number
    np.savez_compressed(tmp_path / "old.npz", **flat)
    assert cmp.compare_npz(str(tmp_path / "old.npz"), new) == [f"{key}: differs (shapes {flat[key].shape} / "
                                                                 f"{flat[key].shape})"]
    # the CSV: the earlier names map onto the current ones cell by cell
    result.save_csv(str(tmp_path / "new.csv"))
    text = open(tmp_path / "new.csv").read().splitlines()
    head = text[0].split(",")
    i_method, i_trunk, i_phi = head.index("method"), head.index("trunk"), head.index("phi_s0")
    old_rows = [",".join(head).replace("phi_s0", "spine_angle_deg").replace(",spine,", ",spine_mode,")
                .replace(",torques,", ",torque_variant,")]
    for line in text[1:]:
        cells = line.split(",")
        cells[i_method] = {"paper": "paper_method", "full": "full_model"}.get(cells[i_method], cells[i_method])
        if cells[i_trunk] == "rigid":
            cells[i_phi] = "nan"
        old_rows.append(",".join(cells))
    (tmp_path / "old.csv").write_text("\n".join(old_rows) + "\n")
    assert cmp.compare_csv(str(tmp_path / "old.csv"), str(tmp_path / "new.csv")) == []
    old_rows[5] = old_rows[5].replace(old_rows[5].split(",")[-3], "1234.5", 1)
    (tmp_path / "old.csv").write_text("\n".join(old_rows) + "\n")
    assert len(cmp.compare_csv(str(tmp_path / "old.csv"), str(tmp_path / "new.csv"))) == 1


# ----------------------------------------------------------------------------- feasibility of every run
def test_every_run_carries_its_verdict_and_reason(result):
    """Each method's result of each case and trunk: feasible, or infeasible with its reasons
    (the model's validity and the robot's limits, docs/model.md section 10)."""
    rows = result.summary_rows()
    for row in rows:
        assert isinstance(row["feasible"], bool) and row["feasible"] == (row["infeasible_reason"] == "")
        assert isinstance(row["friction_bounded"], bool)
    by = {(r["case_label"], round(r["phi_s0"], 6), r["method"]): r for r in rows}
    assert by[("1", 0.0, "paper")]["feasible"]                               # the rigid plan: within every limit
    assert "friction" in by[("4", 0.0, "paper")]["infeasible_reason"]        # its 7 m/s force needs mu 2.1 > 0.8
    assert "ground_pulls" in by[("1", 0.0, "full")]["infeasible_reason"]     # u_rigid on the whole robot pulls
    # the same leg torques with a passive spine: the spine ends at its -60 deg stop (a joint stop, not a range
    # exit), and the robot still does not leave the ground
    row = by[("1", -15.0, "consistent_same_legs_passive")]
    passive = row["infeasible_reason"]
    assert "joint_range" not in passive and "no lift-off" in passive
    assert row["stop_events"].startswith("phi_S lo (-60 deg)") and row["spine_min_deg"] == pytest.approx(-60.0)
    # the tracked consistent plans ask more of the hips than the robot's motors have
    assert "torque a_hBL" in by[("1", 0.0, "consistent_same_com")]["infeasible_reason"]
    # the full model's front toes below the ground at -55 deg are a reason (before: a flag only)
    assert "below the ground" in by[("1", -55.0, "full")]["infeasible_reason"]


def test_claims_leave_out_infeasible_runs_and_say_so(result, all_feasible):
    """No number of an infeasible run enters a claim's verdict; the evidence says how many are left
    out and why."""
    for c in evaluate_claims(result):
        for method in result.methods:
            ex = c.excluded[method]
            n_bad = sum(1 for r, ms in _all_methods(result) for m in ms if m.method == method and not m.summary["feasible"])
            assert ex == n_bad
            if ex:
                assert c.evidence[method][0].startswith(f"{ex} of ") and "left out" in c.evidence[method][0]
            assert not any(line.startswith(("holds", "fails")) and "infeasible" in line for line in c.evidence[method])
    # the full model at the quick size: every run infeasible, so no claim is testable on it
    assert {c.verdicts["full"] for c in evaluate_claims(result)} == {"not testable"}
    # one infeasible run among feasible ones: its case leaves the verdict, the other case decides
    claims = {c.id: c for c in evaluate_claims(all_feasible)}
    assert claims["4.1a"].verdicts["full"] == "borne out" and claims["4.1a"].excluded["full"] == 0
    bad = all_feasible.run(1, QUICK_ANGLES[1]).full.summary
    bad.update(feasible=False, infeasible_reason="ground_pulls BL: lambda_y -1 N < 0 N")
    claims = {c.id: c for c in evaluate_claims(all_feasible)}
    c = claims["4.1a"]
    assert c.verdicts["full"] == "borne out" and c.excluded["full"] == 1
    assert any(line.startswith("excluded - 2.5 m/s -55°") and "ground_pulls BL" in line for line in c.evidence["full"])
    assert not any(line.startswith(("holds", "fails")) and line.split(" - ")[1].startswith("2.5 m/s")
                   for line in c.evidence["full"])
    assert any(line.startswith("holds - 7 m/s") for line in c.evidence["full"])
    assert c.verdicts["paper"] == "borne out" and c.excluded["paper"] == 0


def test_summary_marks_every_number_of_an_infeasible_run(result):
    text = summary_markdown(result)
    full = text.split("## 2. The full model")[1].split("## 3.")[0]
    table = [ln for ln in full.splitlines() if ln.startswith("| 2.5 | rigid |")]
    (row,) = table
    cells = row.strip("|").split(" | ")[2:-2]                       # the numbers, not the flight end or the flags
    assert all(c.strip().endswith("†") for c in cells), row
    assert "unbounded†" in row                                      # its mu needed depends on the step
    reason = result.run(1, None).full.summary["infeasible_reason"]
    assert f"- † 2.5 m/s, rigid: {reason}" in full
    paper = text.split("## 1. The paper's method")[1].split("## 2.")[0]
    (rigid,) = [ln for ln in paper.splitlines() if ln.startswith("| 2.5 | rigid |")]
    assert "†" not in rigid and f"{result.run(1, None).paper.summary['friction_ratio']:.2f}" in rigid
    digest = text.split("## The answer")[1].split("## Settings")[0]
    (line,) = [ln for ln in digest.splitlines() if ln.startswith("| full model |")]
    assert line.split(" | ")[1:5] == ["-"] * 4 and "0 of 4" in line    # no feasible pair, no direction


def test_digest_ranges_use_feasible_pairs_only(all_feasible):
    res = all_feasible
    bad = res.run(4, QUICK_ANGLES[1]).full.summary
    bad.update(feasible=False, infeasible_reason="friction BL: 2 > mu 0.8")
    digest = summary_markdown(res).split("## The answer")[1].split("## Settings")[0]
    (line,) = [ln for ln in digest.splitlines() if ln.startswith("| full model |")]
    rows = {(r["case_label"], round(r["phi_s0"], 6), r["method"]): r for r in res.summary_rows()}
    changes = [100.0 * (rows[(lab, phi, "full")]["v_LOy"] / rows[(lab, 0.0, "full")]["v_LOy"] - 1.0)
               for (lab, phi, m) in rows if m == "full" and phi != 0.0 and (lab, phi) != ("4", -55.0)]
    assert line.split(" | ")[1] == f"{min(changes):+.1f} to {max(changes):+.1f}"
    assert "3 of 4" in line


def test_mu_needed_is_a_number_only_where_it_does_not_depend_on_the_step():
    """Case 2 at -35 deg: a sampled supremum where lambda_y vanishes changes with dt (the open-loop
    same-leg-torques run: 9.5 at dt = 1e-3, 51.8 at 5e-4); it is reported 'unbounded'. Where it is
    reported, it agrees at dt and dt/2 within 2 %."""
    from flexspine.studies.verdicts import friction_bound

    rows = {}
    for dt in (1e-3, 5e-4):
        res = experiment([table5()[1]], [math.radians(-35.0)], dt=dt, workers=1, compare_variants=False)
        rows[dt] = {(r["trunk"], r["method"]): r for r in res.summary_rows()}
    for key, a in rows[1e-3].items():
        b = rows[5e-4][key]
        if a["friction_bounded"] and b["friction_bounded"]:
            assert b["friction_ratio"] == pytest.approx(a["friction_ratio"], rel=0.02), key
        if abs(b["friction_ratio"] / a["friction_ratio"] - 1.0) > 0.02:
            assert not a["friction_bounded"] and not b["friction_bounded"], key
            assert "unbounded" in a["friction_note"] and "mu needed unbounded" in a["infeasible_reason"]
    assert not rows[1e-3][("flexible", "consistent_same_legs")]["friction_bounded"]
    assert rows[1e-3][("rigid", "paper")]["friction_bounded"]                  # the exact Fourier supremum
    with pytest.raises(ValueError, match="force must have shape"):
        friction_bound(np.zeros(3), np.zeros((2, 2)), 1.0, 0.0)


def test_a_robot_without_limits_is_checked_for_the_models_validity_alone():
    """limits=None: no joint range, motor or mu to break, but a ground that pulls, a toe below the
    ground and an unbounded friction demand still leave the model."""
    res = experiment([table5()[0]], [math.radians(-15.0)], dt=DT, workers=1, robot=Robot.bqr3(limits=None))
    by = {(r["trunk"], r["method"]): r for r in res.summary_rows()}
    assert by[("rigid", "consistent_same_com")]["feasible"]             # with limits: its hips exceed 208.5 N m
    assert by[("flexible", "consistent_same_com")]["feasible"]
    assert by[("rigid", "full")]["infeasible_reason"].startswith("ground_pulls BL, BR: lambda_y")
    assert "no lift-off" in by[("flexible", "consistent_same_legs_passive")]["infeasible_reason"]
    assert not any(k in r["infeasible_reason"] for r in by.values() for k in ("torque", "joint_range", "friction "))
