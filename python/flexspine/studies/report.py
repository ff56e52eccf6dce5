"""The Markdown summary of a flight-phase experiment (``summary.md`` of ``flexspine reproduce``).

:func:`summary_markdown` turns an ``ExperimentResult`` into one Markdown document:

1. the answer: a one-screen digest (:func:`digest_lines`) -- per method, what a flexed spine
   changes against the rigid trunk, with the run's numbers, and how many claims hold;
2. settings and run time;
3. the tables: the paper's method, one row per case and trunk (take-off duration, lift-off
   height and velocity, apex, distances, landing attitude, peak ground forces, friction,
   energies); the full model, the same plus the lift-off impact, the end of flight and the
   flags (front toe below the ground, no lift-off); the rigid-trunk simulation's ground force
   against the Fourier lambda_rigid; the two inverse-dynamics variants (fourier / newton);
4. the paper's claims (sections 4.1-4.3, 5), each with a verdict per method and the numbers;
5. docs/model.md section 7 beside our numbers, and where we differ, why;
6. the consistent take-off (docs/model.md section 8), the third method: same CoM plan and same leg
   torques, one row per case, trunk and variant, and a paragraph on what a flexible spine does
   and does not do under consistent physics.

Every number is computed from the result passed in. Every number of an infeasible run
(its summary's ``feasible`` False, :mod:`flexspine.studies.verdicts`) carries the mark
``MARK`` (a dagger) and its table a footnote with the run's reasons; the digest's ranges and
directions use pairs of feasible runs only, the claims feasible runs only; "mu needed" is
"unbounded" where it is not finite and step-independent.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from .claims import METHOD_TITLES, evaluate_claims, section7_findings
from .verdicts import LOADED_SHARE, reason_names, short_reason

__all__ = ["summary_markdown", "digest_lines", "write_summary", "PAPER_COLUMNS", "FULL_COLUMNS", "SECTIONS",
           "ReportContext"]

#: (summary key, column header, scale, format) of the paper's-method table.
PAPER_COLUMNS = (
    ("T_TO", "T_TO [s]", 1.0, ".3f"),
    ("y_ST", "y_ST [m]", 1.0, ".3f"),
    ("y_LO", "y_LO [m]", 1.0, ".3f"),
    ("v_LOx", "v_LOx [m/s]", 1.0, ".3f"),
    ("v_LOy", "v_LOy [m/s]", 1.0, ".3f"),
    ("apex_height", "apex [m]", 1.0, ".3f"),
    ("takeoff_distance", "x take-off [m]", 1.0, ".3f"),
    ("flight_distance", "x flight [m]", 1.0, ".3f"),
    ("flight_duration", "flight [s]", 1.0, ".3f"),
    ("landing_phi_B_deg", "landing phi_B [deg]", 1.0, ".1f"),
    ("peak_lambda_x_pos", "max lx/m0g", 1.0, ".2f"),
    ("peak_lambda_x_neg", "min lx/m0g", 1.0, ".2f"),
    ("peak_lambda_y", "max ly/m0g", 1.0, ".2f"),
    ("friction_ratio", "mu needed", 1.0, ".2f"),
    ("friction_ratio_high", "mu high force", 1.0, ".2f"),
    ("E_kin_LO", "E_kin LO [J]", 1.0, ".1f"),
    ("E_total_LO", "E LO [J]", 1.0, ".1f"),
    ("W_ground", "W ground [J]", 1.0, ".1f"),
    ("energy_residual_LO", "E not from work [J]", 1.0, ".1f"),
)

#: The full-model table.
FULL_COLUMNS = (
    ("y_ST", "y_ST [m]", 1.0, ".3f"),
    ("y_LO", "y_LO [m]", 1.0, ".3f"),
    ("v_LOx", "v_LOx [m/s]", 1.0, ".3f"),
    ("v_LOy", "v_LOy [m/s]", 1.0, ".3f"),
    ("apex_height", "apex [m]", 1.0, ".3f"),
    ("takeoff_distance", "x take-off [m]", 1.0, ".3f"),
    ("flight_distance", "x flight [m]", 1.0, ".3f"),
    ("flight_duration", "flight [s]", 1.0, ".3f"),
    ("landing_phi_B_deg", "landing phi_B [deg]", 1.0, ".1f"),
    ("peak_lambda_x_pos", "max lx/m0g", 1.0, ".2f"),
    ("peak_lambda_x_neg", "min lx/m0g", 1.0, ".2f"),
    ("peak_lambda_y", "max ly/m0g", 1.0, ".2f"),
    ("min_lambda_y", "min ly/m0g", 1.0, ".3f"),
    ("friction_ratio", "mu needed", 1.0, ".2f"),
    ("friction_ratio_high", "mu high force", 1.0, ".2f"),
    ("E_kin_LO", "E_kin LO [J]", 1.0, ".1f"),
    ("W_torques", "W torques [J]", 1.0, ".1f"),
    ("W_constraints", "W spine [J]", 1.0, ".1f"),
    ("impact_energy_loss", "impact loss [J]", 1.0, ".1f"),
    ("peak_spine_torque", "spine torque [N m]", 1.0, ".0f"),
)


def _num(x: Any, fmt: str) -> str:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return str(x)
    if not math.isfinite(v):
        return "-"
    return format(v, fmt)


def _cell(text: Any) -> str:
    """A table cell: '|' escaped (the claims write |phi_s0|), no line breaks."""
    return str(text).replace("|", "\\|").replace("\n", " ")


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> List[str]:
    out = ["| " + " | ".join(_cell(h) for h in header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(_cell(c) for c in r) + " |" for r in rows]
    return out


def _speed(result: Any, row: Dict[str, Any]) -> str:
    """The first column of a per-case table row: the case's speed, its label where two cases share the speed."""
    case = next(c for c in result.cases if result.case_label(c) == row["case_label"])
    return str(result.case_name(case))


def _trunk(run: Any) -> str:
    return "rigid" if run.phi_s0 is None else f"{math.degrees(run.phi_s0):g}°"


#: The mark beside every number of an infeasible run (docs/model.md section 10).
MARK = "†"


def _ok(s: Optional[Dict[str, Any]]) -> bool:
    """True for a summary row (or comparison row) whose run is feasible."""
    return s is not None and bool(s.get("feasible", True))


def _marked(cells: Sequence[str], feasible: bool) -> List[str]:
    """The cells, each number marked with MARK when the run is infeasible."""
    if feasible:
        return list(cells)
    return [c + MARK if c not in ("", "-") else c for c in cells]


def _mu(s: Dict[str, Any], key: str = "friction_ratio", bounded_key: str = "friction_bounded") -> str:
    """'mu needed': the number where it is finite and step-independent, else 'unbounded'."""
    if not s.get(bounded_key, True):
        return "unbounded"
    return _num(s[key], ".2f")


def _footnotes(notes: Sequence[Tuple[str, str]]) -> List[str]:
    """The footnote of a table's infeasible runs: what each is and why (its ``infeasible_reason``)."""
    if not notes:
        return []
    out = [f"{MARK} infeasible (docs/model.md section 10): the run leaves the model's validity or the robot's limits. "
           "Its numbers are shown, marked, for what they are; none of them enters a claim, a direction, a range or "
           "a comparison. The reasons:", ""]
    out += [f"- {MARK} {who}: {why}" for who, why in notes]
    return out + [""]


def _flags(s: Dict[str, Any]) -> str:
    flags = []
    if not s.get("left_ground", True):
        flags.append("no lift-off")
    if s.get("front_toe_below_at_start"):
        flags.append("front toe below ground at touch-down")
    elif s.get("front_toe_below"):
        flags.append(f"front toe below ground {100 * s['front_toe_below_fraction']:.0f} % of take-off")
    if s.get("front_toe_below_flight"):
        flags.append("front toe below ground in flight")
    if s.get("min_lambda_y", 0.0) < 0.0:
        flags.append("ground pulls (lambda_y < 0)")
    if s.get("flight_end") == "cap":
        flags.append("flight capped")
    return "; ".join(flags) or "-"


#: (summary key, name, unit, scale, format) of the digest's changes of a flexed trunk against the rigid one.
DIGEST_QUANTITIES = (
    ("v_LOy", "lift-off v_y", "%", None, "+.1f"),
    ("v_LOx", "lift-off v_x", "%", None, "+.1f"),
    ("apex_height", "apex", "cm", 100.0, "+.1f"),
    ("flight_distance", "x flight", "cm", 100.0, "+.1f"),
)


def _change_range(pairs: Sequence[Tuple[float, float]], scale: Optional[float], fmt: str) -> str:
    """'lo to hi' of the flexed-minus-rigid changes (relative in % when ``scale`` is None)."""
    if scale is None:
        d = [100.0 * (f / r - 1.0) for f, r in pairs if math.isfinite(f) and math.isfinite(r) and r != 0.0]
    else:
        d = [scale * (f - r) for f, r in pairs if math.isfinite(f) and math.isfinite(r)]
    if not d:
        return "-"
    lo, hi = min(d), max(d)
    return format(lo, fmt) if format(lo, fmt) == format(hi, fmt) else f"{format(lo, fmt)} to {format(hi, fmt)}"


def _verdict_count(claims: Sequence[Any], method: str) -> str:
    counts: Dict[str, int] = {}
    for c in claims:
        v = c.verdicts.get(method, "not testable")
        counts[v] = counts.get(v, 0) + 1
    testable = sum(n for v, n in counts.items() if v != "not testable")
    rest = [f"{counts[v]} {v}" for v in ("mixed", "not borne out", "not testable") if counts.get(v)]
    return f"{counts.get('borne out', 0)} of {testable}" + (f" ({', '.join(rest)})" if rest else "")


def digest_lines(result: Any, claims: Optional[Sequence[Any]] = None,
                 findings: Optional[Sequence[Any]] = None) -> List[str]:
    """The summary's opening digest: what each method answers, with the run's own numbers.

    One table row per method: the flexed trunks' lift-off velocity, apex and flight distance
    (trunk CoM, eq. 1) against the rigid trunk of the same case and method, over every case
    and spine angle, and how many of the paper's claims the method bears out; then the
    full model against the plan, the front-toe flags and docs/model.md section 7's tally.

    Parameters
    ----------
    result : flexspine.studies.reproduce.ExperimentResult
        The experiment.
    claims, findings : sequence, optional
        ``evaluate_claims(result)`` and ``section7_findings(result)`` when already computed.

    Returns
    -------
    list of str
        Markdown lines, starting with the ``## The answer`` heading.

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> from flexspine.studies import experiment
    >>> res = experiment(cases=[table5()[0]], spine_angles=[math.radians(-25)], dt=2e-3,
    ...                  compare_variants=False, consistent=False, workers=1)
    >>> lines = digest_lines(res)
    >>> lines[0], lines[6].split(" | ")[0]
    ('## The answer', "| paper's method")
    """
    claims = evaluate_claims(result) if claims is None else claims
    findings = section7_findings(result) if findings is None else findings
    rows = result.summary_rows()
    by = {(r["case_label"], r["phi_s0"], r["method"]): r for r in rows}
    methods = [m for m in getattr(result, "methods", ("paper", "full"))]
    flexed = [r for r in rows if r["trunk"] != "rigid"]
    angles = sorted({r["phi_s0"] for r in flexed})
    span = (f"phi_s0 {angles[0]:g}° to {angles[-1]:g}°" if len(angles) > 1 else f"phi_s0 {angles[0]:g}°") if angles \
        else "no flexed trunk"
    lines = ["## The answer", "",
             f"Each method's flexed trunks ({span}) against the rigid trunk of the same case and method, over "
             f"{len(result.cases)} case(s) ({', '.join(result.case_name(c) for c in result.cases)} m/s); trunk CoM "
             "(eq. 1); the range over cases and angles:", ""]
    header = (["method"] + [f"{name} [{unit}]" for _, name, unit, _, _ in DIGEST_QUANTITIES]
              + ["feasible pairs", "claims borne out"])
    table = []
    for m in methods:
        # the same-leg-torques methods have no rigid run of their own: their reference is the rigid trunk's tracked plan
        ref = "consistent_same_com" if m.startswith("consistent_same_legs") else m
        candidates = [(r, by.get((r["case_label"], 0.0, ref))) for r in flexed if r["method"] == m]
        every = [(f, r) for f, r in candidates if r is not None]
        pairs = [(f, r) for f, r in every if _ok(f) and _ok(r)]      # no infeasible run enters a direction
        table.append([METHOD_TITLES.get(m, m)]
                     + [_change_range([(float(f[k]), float(r[k])) for f, r in pairs], scale, fmt)
                        for k, _, _, scale, fmt in DIGEST_QUANTITIES]
                     + [f"{len(pairs)} of {len(every)}", _verdict_count(claims, m)])
    lines += _table(header, table) + [""]
    lines += [f"Only pairs of feasible runs (flexed and its rigid reference) enter these ranges ('-': none); an "
              f"infeasible run ({MARK} in the tables, docs/model.md section 10) enters no range, direction or claim.", ""]
    for m in [m for m in ("paper", "full") if m in methods]:
        candidates = [(f, by.get((f["case_label"], 0.0, m))) for f in flexed if f["method"] == m]
        every = [(f, r) for f, r in candidates if r is not None]
        pairs = [(f, r) for f, r in every if _ok(f) and _ok(r)]
        if every and not pairs:
            lines += [f"- {METHOD_TITLES.get(m, m).capitalize()}: no pair of feasible runs (flexed and rigid) of "
                      f"{len(every)}: no direction of a flexed spine against the rigid trunk."]
        if pairs:
            higher = sum(float(f["apex_height"]) > float(r["apex_height"]) for f, r in pairs)
            longer = sum(float(f["flight_distance"]) > float(r["flight_distance"]) for f, r in pairs)
            faster = sum(float(f["v_LOy"]) > float(r["v_LOy"]) for f, r in pairs)
            lines += [f"- {METHOD_TITLES.get(m, m).capitalize()}: against the rigid trunk, a flexed spine lifts off "
                      f"faster upwards in {faster} of {len(pairs)} feasible runs, flies higher in {higher} and further "
                      f"in {longer}" + (f" ({len(every) - len(pairs)} infeasible pair(s) left out)"
                                        if len(every) > len(pairs) else "") + "."]

    rigid_paper = [r for r in rows if r["trunk"] == "rigid" and r["method"] == "paper"]
    plan_vs_full = []
    for p in rigid_paper:
        f = by.get((p["case_label"], 0.0, "full"))
        if f is not None:
            fm, pm = ("" if _ok(f) else MARK), ("" if _ok(p) else MARK)
            why = "" if _ok(f) else f" ({MARK} the full model's run is infeasible: {short_reason(f.get('infeasible_reason', ''))})"
            plan_vs_full.append(f"{_speed(result, p)} m/s: v_LO ({f['v_LOx']:.2f}, {f['v_LOy']:.2f}){fm} against "
                                f"({p['v_LOx']:.2f}, {p['v_LOy']:.2f}){pm} m/s, apex {f['apex_height']:.3f}{fm} against "
                                f"{p['apex_height']:.3f}{pm} m{why}")
    if plan_vs_full:
        lines += ["- The rigid trunk, full model against the paper's plan (u_rigid applied to the whole robot): "
                  + "; ".join(plan_vs_full) + "."]
    full_flex = [r for r in flexed if r["method"] == "full"]
    if full_flex:
        below = [r for r in full_flex if r.get("front_toe_below")]
        no_lift = [r for r in full_flex if not r.get("left_ground", True)]
        lines += [f"- Full model, flexed trunks: a front toe goes below the ground in {len(below)} of {len(full_flex)} "
                  f"runs" + (f" (phi_s0 {', '.join(f'{a:g}°' for a in sorted({r['phi_s0'] for r in below}))})"
                             if below else "")
                  + (f"; {len(no_lift)} {'does' if len(no_lift) == 1 else 'do'} not leave the ground"
                     if no_lift else "") + "."]
    tally: Dict[str, int] = {}
    for f in findings:
        tally[f.agrees] = tally.get(f.agrees, 0) + 1
    if findings:
        lines += [f"- docs/model.md section 7: {tally.get('yes', 0)} of {len(findings)} statements reproduced"
                  + "".join(f", {n} {k}" for k, n in sorted(tally.items()) if k != "yes") + " (sections 6-7)."]
    failures = getattr(result, "consistent_failures", ())
    if failures:
        lines += [f"- The consistent take-off could not be planned for case(s) {', '.join(l for l, _ in failures)} "
                  "(section 8)."]
    lines += ["", "The tables and every claim's numbers follow.", ""]
    return lines


@dataclass(frozen=True)
class ReportContext:
    """What the sections of the summary read: the experiment, its claims and findings, the files.

    Attributes
    ----------
    result : flexspine.studies.reproduce.ExperimentResult
        The experiment.
    claims : list of ClaimResult
        :func:`flexspine.studies.claims.evaluate_claims` of it.
    findings : list of Finding
        :func:`flexspine.studies.claims.section7_findings` of it.
    figures : dict of str to str
        Figure name -> path.
    files : sequence of str
        Further files written beside the summary.
    stride_lines : sequence of str, optional
        The periodic strides' lines
        (:func:`flexspine.studies.stride_section.stride_section`), when they were solved.
    equal_limits : dict of str to (str, str), optional
        Claim id -> (verdict, evidence) on the equal-limits optima
        (:func:`flexspine.studies.compare_spines.equal_limits_verdicts`), when given.
    equal_limits_answer : str, optional
        The equal-limits study's plain answer
        (:func:`flexspine.studies.compare_spines.plain_answer`), opening the digest.

    Examples
    --------
    >>> [f.__name__ for f in SECTIONS][:2], SECTIONS[-1].__name__
    (['_settings_section', '_paper_section'], '_files_section')
    """

    result: Any
    claims: Any
    findings: Any
    figures: Dict[str, str]
    files: Sequence[str]
    stride_lines: Optional[Sequence[str]] = None
    equal_limits: Optional[Dict[str, Tuple[str, str]]] = None
    equal_limits_answer: Optional[str] = None


def _settings_section(ctx: ReportContext) -> List[str]:
    """The settings: cases, angles, step, spine and torques, run time; the two methods and the notation."""
    result = ctx.result
    lines: List[str] = []
    lines += ["## Settings", ""]
    speeds = ", ".join(result.case_name(c) for c in result.cases)
    angles = ", ".join(f"{math.degrees(a):g}" for a in result.spine_angles)
    lines += [
        f"- cases (v_STx): {speeds} m/s; start spine angles phi_s0: {angles} deg, plus the rigid trunk",
        f"- RK4 step dt = {result.dt:g} s; spine during take-off: {result.spine}"
        + (" (eq. 22 imposed; its multiplier is the actuator torque beyond the spring)" if result.spine == "prescribed"
           else " (driven by the spring of eq. 21 alone)")
        + f"; back-leg torques u_rigid: '{result.torques}' inverse dynamics",
        f"- run time: simulations {result.timings.get('simulations', float('nan')):.2f} s, experiment "
        f"{result.timings.get('total', float('nan')):.2f} s"
        + (f", whole run {result.timings['run']:.2f} s" if "run" in result.timings else ""),
        "",
        "Two methods, side by side throughout:",
        "",
        "- **paper's method**: the paper's own synthesis, eq. 24-26 with the ground force lambda_flex of the "
        "full-model take-off and the rigid plan's attitude, then the ballistic flight of eq. 9 until the trunk CoM "
        "is back at y_LO + y_LA. For the rigid trunk it is the rigid plan (eq. 16, eq. 9). docs/model.md section 7: this "
        "is the paper's method, not physics.",
        "- **full model**: the 12-DOF model of eq. 8 simulated (RK4) over the take-off with the back toes held at "
        "(c, 0), the front legs locked (eq. 23), the spine as above and the back joints driven by u_rigid; all joints "
        "locked at lift-off through a plastic impact; the locked robot's flight simulated until a toe that is above "
        "the ground reaches it.",
        "",
        "Forces are divided by the trunk's weight m0 g (as Fig. 13). 'mu needed' is the supremum of |lambda_x| / "
        "lambda_y over the stance where lambda_y > 0, located between samples (exactly for the analytic forces: the "
        "Fourier fits and the consistent plans), the same quantity for every method. It is given only where it is "
        "finite and independent of the step: for the analytic forces, and for a simulated force where the "
        f"supremum lies where lambda_y is at least {LOADED_SHARE:g} of its peak; elsewhere it is 'unbounded' (lambda_y "
        "falls to zero with lambda_x != 0 and the sampled value grows as dt shrinks). 'mu high force' is the same "
        "ratio while lambda_y >= half its peak. "
        f"A run marked {MARK} is infeasible (docs/model.md section 10: a toe below the ground, no lift-off, a ground "
        "that pulls, friction beyond the robot's mu, a joint beyond its range, a torque beyond its motor's envelope, "
        "an unbounded friction demand); every table gives its reasons below it, and no claim, direction, range or "
        "comparison uses it. The robot's limits: docs/limits.md. "
        "'E not from work' is the trunk model's energy at lift-off that no work "
        "accounts for (0 for the rigid plan; for eq. 24-26 the energy the swing term adds). Heights and distances "
        "are of the trunk CoM (eq. 1).",
        "",
    ]

    return lines


def _paper_section(ctx: ReportContext) -> List[str]:
    """Section 1: the paper's method, one row per case and trunk."""
    result = ctx.result
    lines: List[str] = []
    lines += ["## 1. The paper's method (eq. 24-26 + eq. 9), one row per case and trunk", ""]
    header = ["v_STx [m/s]", "trunk", "k_s [N m/rad]"] + [c[1] for c in PAPER_COLUMNS]
    rows = []
    notes: List[Tuple[str, str]] = []
    for r in result.runs:
        s = r.paper.summary
        cells = [_mu(s) if k == "friction_ratio" else _num(getattr(s, k), f) for k, _, _, f in PAPER_COLUMNS]
        rows.append([result.case_name(r.case), _trunk(r), _num(r.k_s, ".0f")] + _marked(cells, _ok(s)))
        if not _ok(s):
            notes.append((f"{result.case_name(r.case)} m/s, {_trunk(r)}", str(s.get("infeasible_reason", ""))))
    lines += _table(header, rows) + [""] + _footnotes(notes)

    return lines


def _full_section(ctx: ReportContext) -> List[str]:
    """Section 2: the full model, one row per case and trunk."""
    result = ctx.result
    lines: List[str] = []
    lines += ["## 2. The full model, one row per case and trunk", ""]
    header = ["v_STx [m/s]", "trunk"] + [c[1] for c in FULL_COLUMNS] + ["flight end", "flags"]
    rows = []
    notes = []
    for r in result.runs:
        s = r.full.summary
        end = s.flight_end + (f" ({s.touchdown_toe})" if s.get("touchdown_toe") else "")
        cells = [_mu(s) if k == "friction_ratio" else _num(getattr(s, k), f) for k, _, _, f in FULL_COLUMNS]
        rows.append([result.case_name(r.case), _trunk(r)] + _marked(cells, _ok(s)) + [end, _flags(s)])
        if not _ok(s):
            notes.append((f"{result.case_name(r.case)} m/s, {_trunk(r)}", str(s.get("infeasible_reason", ""))))
    lines += _table(header, rows) + [""] + _footnotes(notes)
    lines += ["The full model's lift-off velocity is the trunk CoM's after the plastic impact; 'W spine' is the work of "
              "the prescribed spine's actuator (beyond the spring), 'spine torque' its peak. Held toes do no work.", ""]

    return lines


def _lambda_section(ctx: ReportContext) -> List[str]:
    """Section 3: lambda_flex of the rigid-trunk simulation against lambda_rigid, and the paper's rigid reference."""
    result = ctx.result
    lines: List[str] = []
    lines += ["## 3. lambda_flex of the rigid-trunk simulation against the Fourier lambda_rigid", "",
              "The rigid trunk simulated exactly as the flexible ones (spine locked at 0) gives the full model's "
              "baseline force. Differences over the take-off, in m0 g, and the impulses [N s]:", ""]
    header = ["v_STx [m/s]", "max |d lambda_x|", "max |d lambda_y|", "I_x Fourier", "I_x simulated", "I_y Fourier",
              "I_y simulated", "mu needed Fourier", "mu needed simulated"]
    rows = []
    notes = []
    for d in result.lambda_rigid_comparison():
        sim_ok = bool(d.get("sim_feasible", True))
        sim = _marked([_num(d["impulse_x_sim"], ".2f"), _num(d["impulse_y_sim"], ".2f"),
                       _mu(d, "friction_sim", "friction_sim_bounded")], sim_ok)
        diff = _marked([_num(d["max_dx_norm"], ".3f"), _num(d["max_dy_norm"], ".3f")], sim_ok)
        rows.append([_speed(result, d)] + diff + [_num(d["impulse_x_fourier"], ".2f"), sim[0],
                                                  _num(d["impulse_y_fourier"], ".2f"), sim[1],
                                                  _num(d["friction_fourier"], ".2f"), sim[2]])
        if not sim_ok:
            notes.append((f"{_speed(result, d)} m/s, the rigid-trunk simulation", str(d.get("sim_infeasible_reason", ""))))
    lines += _table(header, rows) + [""] + _footnotes(notes)

    if any(r.phi_s0 is None for r in result.runs):
        lines += ["### The paper's method's rigid reference", "",
                  "The paper compares its flexible trunks (eq. 24-26, driven by the simulated lambda_flex) with the "
                  "rigid plan (driven by the Fourier force). Driven by the rigid-trunk simulation's force instead "
                  "(eq. 24-26 at phi_s0 = 0), the same synthesis gives the 'baseline' rows; the flexible runs' range "
                  "follows. What separates the flexible runs from the baseline is eq. 26's swing term and the spine's "
                  "effect on lambda_flex; what separates the baseline from the plan is the plan-versus-simulation "
                  "force.", ""]
        header = ["v_STx [m/s]", "quantity", "rigid plan", "baseline (eq. 24-26, phi_s0 = 0)", "flexible min",
                  "flexible max"]
        rows = []
        notes = []
        for d in result.paper_baselines():
            plan_ok, base_ok = bool(d.get("plan_feasible", True)), bool(d.get("baseline_feasible", True))
            for k, name in (("y_LO", "y_LO [m]"), ("v_LOy", "v_LOy [m/s]"), ("v_LOx", "v_LOx [m/s]"),
                            ("apex_height", "apex [m]"), ("flight_distance", "x flight [m]")):
                rows.append([_speed(result, d), name] + _marked([_num(d[f"plan_{k}"], ".3f")], plan_ok)
                            + _marked([_num(d[f"baseline_{k}"], ".3f")], base_ok)
                            + [_num(d[f"flex_min_{k}"], ".3f"), _num(d[f"flex_max_{k}"], ".3f")])
            if not plan_ok:
                notes.append((f"{_speed(result, d)} m/s, the rigid plan", str(d.get("plan_infeasible_reason", ""))))
            if not base_ok:
                notes.append((f"{_speed(result, d)} m/s, the baseline (its force is the rigid-trunk simulation's)",
                              str(d.get("baseline_infeasible_reason", ""))))
            if d.get("flex_excluded"):
                notes.append((f"{_speed(result, d)} m/s, flexible range", f"{d['flex_excluded']} infeasible flexible "
                              f"run(s) left out, {d.get('flex_runs', 0)} in the range ('-': none)"))
        lines += _table(header, rows) + [""] + _footnotes(notes)

    return lines


def _variants_section(ctx: ReportContext) -> List[str]:
    """Section 4: the inverse-dynamics variants for u_rigid (when the experiment compared them)."""
    result = ctx.result
    lines: List[str] = []
    rows_v = result.variant_comparison()
    if rows_v:
        lines += ["## 4. Inverse-dynamics variants for u_rigid (rigid trunk, full model)", "",
                  "'fourier': ground force of eq. 14-15 split over the back toes (the paper's); 'newton': the whole "
                  "robot's Newton law along the planned motion, lambda = m_tot (a_G + g).", ""]
        header = ["v_STx [m/s]", "variant", "planned v_LO [m/s]", "simulated v_LO [m/s]", "|error| [m/s]", "y_LO [m]",
                  "flight [s]", "mu needed", "impact loss [J]"]
        rows = []
        notes = []
        for d in rows_v:
            rows.append([_speed(result, d), d["variant"], f"({d['plan_v_LOx']:.3f}, {d['plan_v_LOy']:.3f})"]
                        + _marked([f"({d['v_LOx']:.3f}, {d['v_LOy']:.3f})", _num(d["v_LO_error"], ".3f"),
                                   _num(d["y_LO"], ".3f"), _num(d["flight_duration"], ".3f"), _mu(d),
                                   _num(d["impact_energy_loss"], ".1f")], _ok(d)))
            if not _ok(d):
                notes.append((f"{_speed(result, d)} m/s, {d['variant']}", str(d.get("infeasible_reason", ""))))
        lines += _table(header, rows) + [""] + _footnotes(notes)

    return lines


def _claims_section(ctx: ReportContext) -> List[str]:
    """Section 5: the paper's claims, one column per method of the experiment."""
    result = ctx.result
    claims = ctx.claims
    lines: List[str] = []
    lines += ["## 5. The paper's claims (sections 4.1-4.3 and 5)", "",
              "Each claim is tested as stated in the 'test' line, for both methods. 'borne out': holds in every case it "
              "speaks about; 'not borne out': in none; 'mixed': in some. Low speed: v_STx < 4.5 m/s.", ""]
    methods = [m for m in getattr(result, "methods", ("paper", "full"))]
    eq = ctx.equal_limits
    lines += _table(["claim", "section"] + [METHOD_TITLES.get(m, m) for m in methods] + ["equal limits"],
                    [[f"{c.id}: {c.claim}", c.section] + [c.verdicts[m] for m in methods]
                     + [eq[c.id][0] if eq is not None and c.id in eq else "not run"] for c in claims])
    lines += ["", "'equal limits': the claim tested on each design's best take-off under the same motors, ranges and "
              "ground, from touch-down states of equal total energy (docs/optimize.md; `flexspine compare-spines`)"
              + (", the same test where it applies." if eq is not None else
                 ": not run here (`flexspine compare-spines --out DIR`, then `flexspine reproduce --equal-limits DIR`).")]
    if len(methods) > 2:
        lines += ["", "The last columns are the consistent take-off (docs/model.md section 8, section 8 below): 'same CoM "
                  "plan' plans and tracks every trunk to the same lift-off velocity; 'same leg torques' drives every "
                  "flexed trunk open loop with the rigid trunk's consistent feed-forward (spine on eq. 22, or "
                  "passive), the rigid trunk's tracked plan as their rigid reference."]
    lines += [""]
    for c in claims:
        lines += [f"### {c.id} ({c.section}) {c.claim}", "", f"Test: {c.test}", ""]
        for method in methods:
            label = METHOD_TITLES.get(method, method)
            lines += [f"- {label}: **{c.verdicts[method]}**"]
            lines += [f"  - {e}" for e in c.evidence[method]]
        if eq is not None and c.id in eq:
            lines += [f"- equal limits: **{eq[c.id][0]}**", f"  - {eq[c.id][1]}"]
        lines += [""]

    return lines


def _section7_section(ctx: ReportContext) -> List[str]:
    """Section 6: docs/model.md section 7 against our results."""
    findings = ctx.findings
    lines: List[str] = []
    lines += ["## 6. docs/model.md section 7 against our results", "",
              "Section 7's statements are about the methods themselves (is the reading well-posed, is u_rigid a "
              f"consistent feed-forward, where toes pass below the ground): they read every run, the infeasible ones "
              f"({MARK} above) included, because those runs are what they explain; no claim of section 5 rests on them.",
              ""]
    lines += _table(["#", "docs/model.md section 7", "ours agrees"], [[f.id, f.statement, f.agrees] for f in findings])
    lines += [""]
    for f in findings:
        lines += [f"### {f.id} {f.statement}", "", f"Agrees: **{f.agrees}**.", ""]
        lines += [f"- {o}" for o in f.ours]
        if f.note:
            lines += ["", f"Note: {f.note}."]
        lines += [""]
    return lines


def _differences_section(ctx: ReportContext) -> List[str]:
    """Section 7: where we differ from docs/model.md section 7."""
    findings = ctx.findings
    lines: List[str] = []
    differ = [f for f in findings if f.agrees != "yes"]
    lines += ["## 7. Where we differ from docs/model.md section 7", ""]
    if differ:
        for f in differ:
            lines += [f"- {f.id} ({f.agrees}): {f.statement} {f.note}".rstrip()]
    else:
        lines += ["Every statement of docs/model.md section 7 is reproduced in direction by this run (numbers above)."]
    lines += [""]

    return lines


def _consistent_part(ctx: ReportContext) -> List[str]:
    """Section 8: the consistent take-off (when the experiment ran it)."""
    result = ctx.result
    lines: List[str] = []
    if getattr(result, "consistent", ()) or getattr(result, "consistent_failures", ()):
        lines += consistent_section(result)

    return lines


def _stride_part(ctx: ReportContext) -> List[str]:
    """A stride that repeats: the touch-down spine angle the periodic bounds arrive at (docs/stride.md)."""
    if ctx.stride_lines is None:
        return []
    return ["## A stride that repeats", ""] + list(ctx.stride_lines) + [
        "", "The rows (status, reason, phi_s0, cost of transport, multipliers, flags) are in `strides.parquet`.", ""]


def _files_section(ctx: ReportContext) -> List[str]:
    """The files written beside the summary."""
    figures, files = ctx.figures, ctx.files
    lines: List[str] = []
    if figures or files:
        lines += ["## Files", ""]
        for key, path in (figures or {}).items():
            lines += [f"- `{os.path.basename(path)}` ({key})"]
        for path in files:
            lines += [f"- `{os.path.basename(path)}`"]
        lines += [""]
    return lines


#: The summary's sections after the digest, in order: each a function of the
#: :class:`ReportContext` that gives its Markdown lines ([] to leave itself out).  A study adds
#: its section by inserting its function here (before ``_files_section``, which ends the summary).
SECTIONS: List[Callable[[ReportContext], List[str]]] = [
    _settings_section, _paper_section, _full_section, _lambda_section, _variants_section, _claims_section,
    _section7_section, _differences_section, _consistent_part, _stride_part, _files_section,
]


def summary_markdown(result: Any, *, figures: Optional[Dict[str, str]] = None, files: Sequence[str] = (),
                     title: str = "flexspine reproduce: the flight-phase experiment of Jiang et al. (Table 5)",
                     stride_lines: Optional[Sequence[str]] = None,
                     equal_limits: Optional[Dict[str, Tuple[str, str]]] = None,
                     equal_limits_answer: Optional[str] = None) -> str:
    """The whole summary as a Markdown string (see the module docstring).

    Parameters
    ----------
    result : flexspine.studies.reproduce.ExperimentResult
        The experiment; every number of the summary is computed from it.
    figures : dict of str to str, optional
        Figure name -> path of the figures written beside the summary (listed under
        "Files" by base name).
    files : sequence of str
        Further files written beside the summary (listed under "Files" by base name).
    title : str
        The level-1 heading.
    stride_lines : sequence of str, optional
        The periodic strides' section
        (:func:`flexspine.studies.stride_section.stride_section`'s lines), if solved.
    equal_limits, equal_limits_answer : optional
        The equal-limits verdicts and plain answer (:class:`ReportContext`), if given.

    Returns
    -------
    str
        The Markdown document (sections 1-7, section 8 when the experiment ran the
        consistent method, and the files).

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> from flexspine.studies import experiment
    >>> res = experiment(cases=[table5()[0]], spine_angles=[math.radians(-25)], dt=2e-3,
    ...                  compare_variants=False, consistent=False, workers=1)
    >>> md = summary_markdown(res, files=["/tmp/out/runs.csv"], title="quick run")
    >>> md.splitlines()[0]
    '# quick run'
    >>> "- `runs.csv`" in md
    True
    """
    claims = evaluate_claims(result)
    findings = section7_findings(result)
    ctx = ReportContext(result=result, claims=claims, findings=findings, figures=dict(figures or {}), files=files,
                        stride_lines=stride_lines, equal_limits=equal_limits, equal_limits_answer=equal_limits_answer)
    lines: List[str] = [f"# {title}", ""]
    if equal_limits_answer:
        lines += ["## Under equal limits", "", equal_limits_answer, ""]
    lines += digest_lines(result, claims, findings)
    for section in SECTIONS:
        lines += section(ctx)
    return "\n".join(lines)


#: Columns of the consistent take-off's table.
CONSISTENT_COLUMNS = (
    ("v_GLOx", "v_G,LO x [m/s]", 1.0, ".3f"),
    ("v_GLOy", "v_G,LO y [m/s]", 1.0, ".3f"),
    ("y_G_ST", "y_G ST [m]", 1.0, ".3f"),
    ("y_G_LO", "y_G LO [m]", 1.0, ".3f"),
    ("apex_G", "apex G [m]", 1.0, ".3f"),
    ("flight_distance", "x flight [m]", 1.0, ".3f"),
    ("theta_LA_deg", "theta_LA [deg]", 1.0, ".1f"),
    ("toe_c", "c [m]", 1.0, ".4f"),
    ("friction_ratio", "mu needed", 1.0, ".2f"),
    ("friction_ratio_high", "mu high force", 1.0, ".2f"),
    ("leg_work", "W legs [J]", 1.0, ".0f"),
    ("spine_work", "W spine [J]", 1.0, ".0f"),
    ("spine_min_deg", "phi_S min [deg]", 1.0, ".0f"),
    ("spine_max_deg", "phi_S max [deg]", 1.0, ".0f"),
    ("impact_energy_loss", "lock loss [J]", 1.0, ".1f"),
    ("stop_impact_loss", "stop loss [J]", 1.0, ".1f"),
)

_SHORT = {"consistent_same_com": "same CoM plan", "consistent_same_legs": "same legs, eq. 22",
          "consistent_same_legs_passive": "same legs, passive"}


def _consistent_flags(s: Dict[str, Any]) -> str:
    flags = []
    if s.get("front_toe_below"):
        flags.append(f"front toe below ground (min {100 * s['front_toe_min_height']:.1f} cm)")
    if not s.get("left_ground", True):
        flags.append("no lift-off")
    if "flight: toe" in str(s.get("infeasible_reason", "")):
        flags.append("toe below ground in flight")
    if s.get("ground_pull_time", 0.0) > 0.0:
        flags.append(f"ground pulls {1e3 * s['ground_pull_time']:.1f} ms, up to {s['ground_max_pull']:.0f} N")
    if s.get("flight_end") == "cap":
        flags.append("flight capped")
    return "; ".join(flags) or "-"


def consistent_paragraph(result: Any) -> List[str]:
    """What a flexible spine does and does not do under consistent physics, with this run's numbers.

    Parameters
    ----------
    result : flexspine.studies.reproduce.ExperimentResult
        The experiment, run with ``consistent=True`` (otherwise there is nothing to say).

    Returns
    -------
    list of str
        Markdown lines (bullets on the same CoM plan, the same leg torques, the passive
        spine, friction and front toes below the ground); empty without consistent runs.

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> from flexspine.studies import experiment
    >>> res = experiment(cases=[table5()[0]], spine_angles=[math.radians(-25)], dt=2e-3,
    ...                  compare_variants=False, workers=1)
    >>> consistent_paragraph(res)[0].startswith("- **Feasibility**: 4 of 4 consistent runs are infeasible")
    True
    """
    from .consistent import consistent_findings

    rows = result.summary_rows()
    cons = [r for r in rows if str(r.get("method", "")).startswith("consistent")]
    if not cons:
        return []
    bad = [r for r in cons if not _ok(r)]
    f = consistent_findings(rows)
    if bad:
        why: Dict[str, int] = {}
        for r in bad:
            for part in reason_names(r.get("infeasible_reason", "")):
                why[part] = why.get(part, 0) + 1
        head = [f"- **Feasibility**: {len(bad)} of {len(cons)} consistent runs are infeasible ({MARK} in the table, "
                "reasons below it) and enter none of the numbers that follow ("
                + ", ".join(f"{k}: {n}" for k, n in why.items()) + ")."]
    else:
        head = []
    if not f:
        return head + ["- No case has a feasible rigid reference and feasible flexed runs: nothing to compare."]
    same_com = [abs(v) for e in f.values() for a in e["angles"].values() for v in a.get("same_com_dv_rel", [])]
    lines = []
    if same_com:
        lines.append(f"- **Same CoM plan**: every trunk is planned for the same whole-robot impulse, so the spine cannot "
                     f"change it: lift-off v_G differs from the rigid trunk's by at most {100 * max(same_com):.2g} %, "
                     f"and with it the eq.-9 flight.")
    drops: Dict[str, List[Tuple[float, float, float]]] = {}
    for e in f.values():
        for ang, a in e["angles"].items():
            if "dG_ST" in a:
                drops.setdefault(ang, []).append((a["dG_ST"], a["dG_LO"], a["d_apex"]))
    if drops:
        parts = [f"{ang}°: {100 * np.mean([d[0] for d in v]):.1f} cm (lift-off {100 * np.mean([d[1] for d in v]):.1f}, "
                 f"apex {100 * np.mean([d[2] for d in v]):.1f})"
                 for ang, v in sorted(drops.items(), key=lambda kv: -float(kv[0]))]
        lines.append("  The flexed start lowers G at touch-down (mean over the cases, in cm), and lift-off height and "
                     "apex drop by about the same: " + "; ".join(parts) + ".")
    work = []
    for e in f.values():
        w = [a["leg_work"] for a in e["angles"].values() if "leg_work" in a]
        sw = [a["spine_work"] for a in e["angles"].values() if "spine_work" in a]
        if w:
            work.append(f"{e['speed']:g} m/s: legs {e['rigid_leg_work']:.0f} J rigid, {min(w):.0f} to {max(w):.0f} J "
                        f"flexed, spine actuator {min(sw):.0f} to {max(sw):.0f} J")
    if work:
        lines.append("  The spine actuator takes over part of the leg work: " + "; ".join(work) + ".")
    gains = [(e["speed"], [a["same_legs_dv_rel"] for a in e["angles"].values() if "same_legs_dv_rel" in a])
             for e in f.values()]
    gains = [(sp, g) for sp, g in gains if g]
    if gains:
        parts = []
        for sp, g in gains:
            vy = [100 * d[1] for d in g]
            vx = [100 * d[0] for d in g]
            parts.append(f"{sp:g} m/s: v_y {min(vy):+.1f} to {max(vy):+.1f} %, v_x {min(vx):+.1f} to {max(vx):+.1f} %")
        lines.append("- **Same leg torques** (the rigid trunk's consistent feed-forward, spine on eq. 22 by its "
                     "actuator): against the rigid trunk the flexed robot gains lift-off v_y and loses v_x: "
                     + "; ".join(parts) + ". The spine's actuator, not the spring, supplies that energy.")
    passive = [([a["passive_spine_range_deg"] for a in e["angles"].values() if "passive_spine_range_deg" in a],
                [a["passive_dv_rel"][1] for a in e["angles"].values() if "passive_dv_rel" in a]) for e in f.values()]
    passive = [p for p in passive if p[0]]
    if passive:
        lo = min(r[0] for p in passive for r in p[0])
        hi = max(r[1] for p in passive for r in p[0])
        dvy = [100 * v for p in passive for v in p[1]]
        lines.append(f"- **Passive spine** (the eq.-21 spring alone, same leg torques): far too soft to follow eq. 22 -- "
                     f"phi_S runs over [{lo:.0f}°, {hi:.0f}°] -- and lift-off v_y changes by {min(dvy):+.0f} to "
                     f"{max(dvy):+.0f} %.")
    mus = [(e["speed"], e["mu_rigid"], e["mu_high_rigid"]) for e in f.values()]
    lines.append("- **Friction** of the consistent rigid-trunk plan (whole-robot impulses): mu needed "
                 + ", ".join(f"{sp:g} m/s {m:.2f} ({mh:.2f} while lambda_y >= half its peak)" for sp, m, mh in mus)
                 + "; the supremum sits near lift-off, where the force is small.")
    below = sorted({ang for e in f.values() for ang, a in e["angles"].items() if a.get("front_toe_below")},
                   key=lambda a: -float(a))
    if below:
        lines.append(f"- Front toes go below the ground at {', '.join(b + '°' for b in below)} (flagged in the table).")
    return head + lines


def consistent_section(result: Any) -> List[str]:
    """Section 8 of the summary: the consistent take-off, one row per case, trunk and variant.

    Parameters
    ----------
    result : flexspine.studies.reproduce.ExperimentResult
        The experiment, run with ``consistent=True``.

    Returns
    -------
    list of str
        Markdown lines: heading, explanation, :func:`consistent_paragraph` and the table
        (CONSISTENT_COLUMNS plus flags).

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> from flexspine.studies import experiment
    >>> res = experiment(cases=[table5()[0]], spine_angles=[math.radians(-25)], dt=2e-3,
    ...                  compare_variants=False, workers=1)
    >>> lines = consistent_section(res)
    >>> lines[0]
    '## 8. The consistent take-off (docs/model.md section 8): a take-off the robot can perform'
    """
    lines = ["## 8. The consistent take-off (docs/model.md section 8): a take-off the robot can perform", "",
             "The plan is made for the whole robot (legs included): whole-robot impulses (eq. 12-13 with m_tot and "
             "the touch-down v_G0), the " + str(getattr(result, "force_shape", "fourier")) + " force shape, the "
             "motion consistent with that force (toes pinned, front legs locked, spine on its law) and the toe "
             "position c solved so that the locked robot lands at the case's theta_LA (chord angle). 'same CoM plan': "
             "every trunk planned for the case's lift-off velocity and tracked with feedback on the whole-robot CoM "
             "(25 rad/s, critically damped; pitch open loop). 'same legs': the rigid trunk's consistent feed-forward "
             "applied open loop to the flexed trunk, spine on eq. 22 (actuator) or passive (spring of eq. 21). v_G is "
             "the whole-robot CoM after the lift-off lock; x flight is the trunk CoM's flight to the first toe "
             "touch-down.", ""]
    for label, msg in getattr(result, "consistent_failures", ()):
        lines += [f"- case {label}: no consistent plan: {msg}. Its consistent rows are missing, and the claims "
                  "table has no consistent columns (every claim needs every case)."]
    lines += consistent_paragraph(result) + [""]
    header = ["v_STx [m/s]", "trunk", "variant"] + [c[1] for c in CONSISTENT_COLUMNS] + ["flags"]
    rows = []
    notes: List[Tuple[str, str]] = []
    stops: List[str] = []
    for r in result.runs:
        for m in result.method_results(r)[2:]:
            s = m.summary
            cells = [_mu(s) if k == "friction_ratio" else _num(s.get(k, math.nan), f) for k, _, _, f in CONSISTENT_COLUMNS]
            rows.append([result.case_name(r.case), _trunk(r), _SHORT.get(m.method, m.method)]
                        + _marked(cells, _ok(s)) + [_consistent_flags(s)])
            if not _ok(s):
                notes.append((f"{result.case_name(r.case)} m/s, {_trunk(r)}, {_SHORT.get(m.method, m.method)}",
                              str(s.get("infeasible_reason", ""))))
            if s.get("stop_events"):
                stops.append(f"- {result.case_name(r.case)} m/s, {_trunk(r)}, {_SHORT.get(m.method, m.method)}: "
                             f"{s.get('stop_events')}")
    lines += _table(header, rows) + [""] + _footnotes(notes)
    if stops:
        lines += ["", "Joint stops reached (plastic impacts onto the range, each loss booked in the energy book, "
                  "docs/energy.md):"] + stops
    return lines


def write_summary(result: Any, path: str, **kwargs: Any) -> str:
    """Write :func:`summary_markdown` to ``path`` (replaced whole or not at all); return the path.

    Parameters
    ----------
    result : flexspine.studies.reproduce.ExperimentResult
        The experiment.
    path : str
        The Markdown file to write (its folder must exist).
    **kwargs
        Passed on to :func:`summary_markdown` (``figures``, ``files``, ``title``).

    Returns
    -------
    str
        ``path``.

    Raises
    ------
    OSError
        If the file cannot be written (an existing file is then left as it was).

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> from flexspine.studies import experiment
    >>> res = experiment(cases=[table5()[0]], spine_angles=[math.radians(-25)], dt=2e-3,
    ...                  compare_variants=False, consistent=False, workers=1)
    >>> import os, tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     out = write_summary(res, os.path.join(d, "summary.md"))
    ...     print(open(out, encoding="utf-8").readline().strip())
    # flexspine reproduce: the flight-phase experiment of Jiang et al. (Table 5)
    """
    from .._atomic import atomic_write_file

    text = summary_markdown(result, **kwargs)
    with atomic_write_file(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
    return path


# ----------------------------------------------------------------------------- docs/paper-flexible.md
BEGIN_MARK = "<!-- BEGIN GENERATED: python -c 'from flexspine.studies.report import refresh_doc; refresh_doc()' -->"
END_MARK = "<!-- END GENERATED -->"


def precision_table(cases: Optional[Sequence[Any]] = None,
                    settings: Sequence[Tuple[str, float, float, bool]] = (
                        ("prescribed", 1e-3, 0.0, True), ("prescribed", 5e-4, 0.0, True), ("passive", 5e-4, 0.0, True),
                        ("prescribed", 1e-3, 10.0, False), ("prescribed", 5e-4, 10.0, False),
                        ("prescribed", 2.5e-4, 10.0, False), ("prescribed", 5e-4, 0.0, False),
                        ("prescribed", 5e-4, 100.0, False), ("passive", 5e-4, 10.0, False),
                        ("passive", 2.5e-4, 10.0, False), ("passive", 2.5e-4, 50.0, False))
                    ) -> List[str]:
    """Markdown table: largest held-toe drift, spine error and relative energy residual over the
    Table 5 take-offs (rigid + six angles) per (spine mode, dt, Baumgarte frequency, projection).

    Parameters
    ----------
    cases : sequence of Table5Case, optional
        The cases (default ``table5()``); each is simulated with the rigid trunk and every
        angle of SPINE_ANGLES.
    settings : sequence of (str, float, float, bool)
        One row per ``(spine, dt [s], Baumgarte frequency [rad/s], projection)``; the
        default is the table of docs/paper-flexible.md (several hundred take-offs).

    Returns
    -------
    list of str
        Markdown table lines: header, rule, one row per setting (drift [m], spine error
        [rad] for ``"prescribed"``, largest energy residual over the largest total energy).

    Examples
    --------
    >>> from flexspine.paper import table5
    >>> rows = precision_table(cases=[table5()[0]], settings=[("prescribed", 2e-3, 0.0, True)])
    >>> len(rows), rows[2].split(" | ")[:4]
    (3, ['| prescribed', '0.002', '0', 'yes'])
    """
    from flexspine import Robot
    from flexspine.paper import SPINE_ANGLES, rigid_flight, table5
    from flexspine.paper.fullmodel import simulate_full_model, takeoff_plan

    robot = Robot.bqr3()
    rfs = [rigid_flight(c, robot=robot) for c in (table5() if cases is None else cases)]
    rows = []
    for spine, dt, stab, project in settings:
        drift = err = res = 0.0
        for rf in rfs:
            for phi in (None,) + tuple(SPINE_ANGLES):
                f = simulate_full_model(takeoff_plan(rf, phi, dt=dt, spine=spine, robot=robot), y_LA=rf.case.y_LA,
                                        stabilization=stab, project=project)
                drift = max(drift, f.toe_drift)
                if phi is not None and spine == "prescribed":
                    err = max(err, f.spine_error)
                e = f.takeoff.energy
                res = max(res, float(max(abs(e.residual))) / float(max(abs(e.total))))
        rows.append([spine, f"{dt:g}", f"{stab:g}", "yes" if project else "no", f"{drift:.1e}",
                     f"{err:.1e}" if spine == "prescribed" else "-", f"{res:.1e}"])
    return _table(["spine", "dt [s]", "Baumgarte [rad/s]", "projection", "max toe drift [m]", "max spine error [rad]",
                   "max energy residual / E"], rows)


def findings_markdown(result: Any, *, precision: bool = True) -> str:
    """The generated findings section of docs/paper-flexible.md (numbers from ``result``).

    Parameters
    ----------
    result : flexspine.studies.reproduce.ExperimentResult
        The experiment (docs/paper-flexible.md uses the defaults of ``flexspine reproduce``).
    precision : bool
        Also the precision table (:func:`precision_table` with its defaults: slow, several
        hundred take-offs).

    Returns
    -------
    str
        Markdown: lift-off and flight of both methods, the claims, docs/model.md section 7, the
        baselines, lambda_rigid against the simulation, [precision], run time.

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> from flexspine.studies import experiment
    >>> res = experiment(cases=[table5()[0]], spine_angles=[math.radians(-25)], dt=2e-3,
    ...                  compare_variants=False, consistent=False, workers=1)
    >>> md = findings_markdown(res, precision=False)
    >>> md.splitlines()[2]
    '### Lift-off and flight, both methods'
    """
    lines: List[str] = []
    lines += [f"Generated from `experiment()` with dt = {result.dt:g} s, spine '{result.spine}', torques "
              f"'{result.torques}' (the defaults of `flexspine reproduce`).", ""]
    lines += ["### Lift-off and flight, both methods", ""]
    header = ["v_STx", "trunk", "paper: y_LO [m]", "v_LOy [m/s]", "apex [m]", "x flight [m]",
              "full: y_LO [m]", "v_LOy [m/s]", "apex [m]", "x flight [m]", "impact loss [J]", "flags"]
    rows = []
    for r in result.runs:
        p, f = r.paper.summary, r.full.summary
        rows.append([result.case_name(r.case), _trunk(r), _num(p.y_LO, ".3f"), _num(p.v_LOy, ".3f"),
                     _num(p.apex_height, ".3f"), _num(p.flight_distance, ".3f"), _num(f.y_LO, ".3f"),
                     _num(f.v_LOy, ".3f"), _num(f.apex_height, ".3f"), _num(f.flight_distance, ".3f"),
                     _num(f.impact_energy_loss, ".1f"), _flags(f)])
    lines += _table(header, rows) + [""]
    lines += ["### The paper's claims", ""]
    lines += _table(["claim", "paper's method", "full model"],
                    [[f"{c.id}: {c.claim}", c.verdicts["paper"], c.verdicts["full"]] for c in evaluate_claims(result)])
    lines += ["", "### docs/model.md section 7", ""]
    lines += _table(["#", "statement", "agrees", "our numbers (first lines)"],
                    [[f.id, f.statement, f.agrees, "; ".join(f.ours[:2])] for f in section7_findings(result)])
    lines += ["", "### The paper's method: rigid plan, baseline from the rigid simulation, flexible range", ""]
    lines += _table(["v_STx", "y_LO plan / baseline / flexible [m]", "v_LOy plan / baseline / flexible [m/s]",
                     "apex plan / baseline / flexible [m]"],
                    [[_speed(result, d)] + [f"{_num(d[f'plan_{k}'], '.3f')} / {_num(d[f'baseline_{k}'], '.3f')} / "
                                            f"{_num(d[f'flex_min_{k}'], '.3f')} to {_num(d[f'flex_max_{k}'], '.3f')}"
                                            for k in ("y_LO", "v_LOy", "apex_height")]
                     for d in result.paper_baselines()])
    lines += ["", "### lambda_flex of the rigid-trunk simulation against the Fourier lambda_rigid", ""]
    lines += _table(["v_STx", "max |d lambda_x| / m0 g", "max |d lambda_y| / m0 g", "I_y Fourier [N s]",
                     "I_y simulated [N s]", "mu needed Fourier", "mu needed simulated"],
                    [[_speed(result, d), _num(d["max_dx_norm"], ".3f"), _num(d["max_dy_norm"], ".3f"),
                      _num(d["impulse_y_fourier"], ".2f"), _num(d["impulse_y_sim"], ".2f"),
                      _num(d["friction_fourier"], ".2f"), _num(d["friction_sim"], ".2f")]
                     for d in result.lambda_rigid_comparison()])
    if precision:
        lines += ["", "### Precision of the simulations (Table 5, rigid + six angles, take-off)", ""]
        lines += precision_table()
    lines += ["", f"Experiment run time: simulations {result.timings['simulations']:.2f} s, whole experiment "
                  f"{result.timings['total']:.2f} s (figures and files not included; see benches/bench_reproduce.py)."]
    return "\n".join(lines)


def refresh_doc(path: Optional[str] = None, result: Any = None) -> str:
    """Rewrite the generated section of docs/paper-flexible.md between BEGIN_MARK and END_MARK.

    The section is :func:`findings_markdown` with the precision table (slow: the default
    experiment and several hundred take-offs when ``result`` is None). The file is
    replaced whole or not at all.

    Parameters
    ----------
    path : str, optional
        The Markdown file (default: docs/paper-flexible.md of the source tree).
    result : flexspine.studies.reproduce.ExperimentResult, optional
        The experiment (default: ``experiment()`` with its defaults).

    Returns
    -------
    str
        ``path``.

    Raises
    ------
    ValueError
        If the file lacks BEGIN_MARK or END_MARK (checked before anything is computed).

    Examples
    --------
    A file without the markers is refused before any simulation runs:

    >>> import os, tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     p = os.path.join(d, "notes.md")
    ...     with open(p, "w") as fh:
    ...         _ = fh.write("# notes")
    ...     refresh_doc(p)
    Traceback (most recent call last):
    ...
    ValueError: ... has no generated section (...)
    """
    from .reproduce import experiment

    if path is None:
        path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "docs", "paper-flexible.md")
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    if BEGIN_MARK not in text or END_MARK not in text:
        raise ValueError(f"{path} has no generated section ({BEGIN_MARK!r} ... {END_MARK!r})")
    head, rest = text.split(BEGIN_MARK, 1)
    _, tail = rest.split(END_MARK, 1)
    body = findings_markdown(experiment() if result is None else result)
    from .._atomic import atomic_write_file

    with atomic_write_file(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(head + BEGIN_MARK + "\n\n" + body + "\n\n" + END_MARK + tail)
    return path
