"""The paper's claims (sections 4.1-4.3 and 5) and docs/model.md section 7, evaluated from our results.

:func:`evaluate_claims` returns one :class:`ClaimResult` per claim with a verdict for each
method -- the paper's method (eq. 24-26 + eq. 9) and the full 12-DOF model -- and the
numbers behind it -- and, when the experiment ran it, for each variant of the consistent
method of docs/model.md section 8 (same CoM plan; same leg torques with the spine on eq. 22 or
passive; their rigid reference is the rigid trunk's tracked consistent plan). The test of
each claim is the same for every method.  Verdicts:

* ``"borne out"``: the stated effect holds in every case it speaks about,
* ``"not borne out"``: it holds in none,
* ``"mixed"``: in some,
* ``"not testable"``: the experiment lacks what the claim needs (e.g. one speed only), or
  every run it needs is infeasible.

Only feasible runs are evaluated (docs/model.md section 10): a run marked infeasible
(its summary's ``feasible`` False, :mod:`flexspine.studies.verdicts`) enters no verdict. A
case whose test reads an infeasible run is left out of the verdict ("excluded - ..." in
the evidence, with the run and its reasons); a claim whose test needs one across cases is
"not testable" for that method. Each method's evidence opens with how many of its runs
were left out and why (``ClaimResult.excluded``).

"Low speed" means v_STx < 4.5 m/s (Table 5 cases 1, 2), "high speed" v_STx > 4.5 m/s
(cases 3, 4; the stiffer springs of eq. 21).  A trend "the larger |phi_s0|, the larger X"
holds in a case when X increases strictly from each spine angle to the next larger |phi_s0|.

:func:`section7_findings` sets each statement of docs/model.md section 7 (an independent
prototype's findings) beside our numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..ground import BELOW_GROUND_TOL

__all__ = ["ClaimResult", "Finding", "CLAIMS", "evaluate_claims", "section7_findings", "LOW_HIGH_SPEED",
           "VERDICTS", "AGREES"]

VERDICTS = ("borne out", "not borne out", "mixed", "not testable")
#: Peak spine torque beyond the spring [N m] above which following eq. 22 counts as needing an actuator.
SPINE_ACTUATOR_MIN = 1.0
#: With the spring alone, a lift-off spine angle further than this from eq. 22's -phi_s0 [deg] counts as
#: not following eq. 22.
SPINE_FOLLOW_TOL_DEG = 1.0
#: Speed [m/s] separating "low" from "high" speed in the paper's wording.
LOW_HIGH_SPEED = 4.5
METHODS = ("paper", "full")
#: Column titles of the methods in the claims table.
METHOD_TITLES = {"paper": "paper's method", "full": "full model", "consistent_same_com": "same CoM plan",
                 "consistent_same_legs": "same leg torques (eq. 22)",
                 "consistent_same_legs_passive": "same leg torques (passive)"}


@dataclass(frozen=True)
class ClaimResult:
    """A claim of the paper and what each method says about it.

    Attributes
    ----------
    id : str
        Claim id, e.g. ``"4.1a"``.
    section : str
        Section of the paper that states it.
    claim : str
        The claim in the paper's words.
    test : str
        How it is tested (the same for every method).
    verdicts : dict of str to str
        ``verdicts[method]``, one of VERDICTS.
    evidence : dict of str to list of str
        ``evidence[method]``: the lines with the numbers behind the verdict (required for
        every verdict).
    excluded : dict of str to int
        ``excluded[method]``: how many of the method's runs are infeasible and left out.

    Raises
    ------
    ValueError
        If a verdict is not in VERDICTS or comes without evidence.

    Examples
    --------
    >>> c = ClaimResult("x", "4.1", "claim", "test", {"paper": "mixed"}, {"paper": ["case 1: 1 < 2"]})
    >>> c.verdicts["paper"]
    'mixed'
    """

    id: str
    section: str
    claim: str
    test: str
    verdicts: Dict[str, str]
    evidence: Dict[str, List[str]]
    excluded: Dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for method, verdict in self.verdicts.items():
            if verdict not in VERDICTS:
                raise ValueError(f"claim {self.id}: verdict must be one of {VERDICTS}, got {verdict!r}")
            if not self.evidence.get(method):
                raise ValueError(f"claim {self.id}: the {method} verdict {verdict!r} comes without its evidence")


#: Verdicts of a docs/model.md section 7 finding.
AGREES = ("yes", "no", "partly", "not testable")


@dataclass(frozen=True)
class Finding:
    """One statement of docs/model.md section 7 beside our result.

    Attributes
    ----------
    id : str
        Finding id, e.g. ``"7.1"``.
    statement : str
        The statement of docs/model.md section 7.
    ours : list of str
        The lines with our numbers (at least one).
    agrees : str
        One of AGREES.
    note : str
        The reason whenever ``agrees`` is not ``"yes"`` (required: a finding that does not
        agree says why).

    Raises
    ------
    ValueError
        If ``agrees`` is not in AGREES, ``ours`` is empty, or a finding that does not agree
        has no note.

    Examples
    --------
    >>> Finding("7.5", "energy is lost", ["0.1 J lost"], "yes").agrees
    'yes'
    >>> Finding("7.5", "energy is lost", ["0 J lost"], "no")
    Traceback (most recent call last):
    ...
    ValueError: finding 7.5: the verdict 'no' comes without its reason
    """

    id: str
    statement: str
    ours: List[str]
    agrees: str
    note: str = ""

    def __post_init__(self) -> None:
        if self.agrees not in AGREES:
            raise ValueError(f"finding {self.id}: agrees must be one of {AGREES}, got {self.agrees!r}")
        if self.agrees != "yes" and not self.note.strip():
            raise ValueError(f"finding {self.id}: the verdict {self.agrees!r} comes without its reason")
        if not self.ours:
            raise ValueError(f"finding {self.id}: no numbers")


def _agreement(flags: Sequence[bool]) -> str:
    """"yes" when every flag holds, "no" when none, "partly" in between, "not testable" without flags."""
    if not flags:
        return "not testable"
    n = sum(bool(f) for f in flags)
    return "yes" if n == len(flags) else ("no" if n == 0 else "partly")


# ----------------------------------------------------------------------------- data access
class _Excluded(Exception):
    """A claim's test read a run that is infeasible: the run enters no verdict."""

    def __init__(self, name: str, method: str, trunk: str, reason: str) -> None:
        super().__init__(f"{name} {trunk} ({METHOD_TITLES.get(method, method)}) is infeasible: {reason}")
        self.key = (name, trunk)


class _Guarded(dict):
    """Rows or results keyed by (method, case, phi); reading an infeasible one raises _Excluded."""

    def __init__(self, table: "_Table") -> None:
        super().__init__()
        self.table = table

    def __getitem__(self, key: Any) -> Any:
        value = dict.__getitem__(self, key)
        ok, reason = self.table.verdicts.get(key, (True, ""))
        if not ok and self.table.guard:
            from .verdicts import short_reason

            method, case, phi = key
            raise _Excluded(self.table.name(case), method, "rigid" if phi is None else _deg(phi), short_reason(reason))
        return value


class _Table:
    """Summaries of an ExperimentResult keyed by (method, case, phi or None); the case is the case object."""

    def __init__(self, result: Any, guard: bool = True) -> None:
        self.result = result
        self.guard = guard
        self.cases = list(result.cases)
        self.verdicts: Dict[Tuple[str, Any, Optional[float]], Tuple[bool, str]] = {}
        self.rows: Dict[Tuple[str, Any, Optional[float]], Dict[str, Any]] = _Guarded(self)
        self.results: Dict[Tuple[str, Any, Optional[float]], Any] = _Guarded(self)
        self.runs: Dict[Tuple[Any, Optional[float]], Any] = {}
        methods_of = getattr(result, "method_results", lambda r: r.methods())
        for r in result.runs:
            key = None if r.phi_s0 is None else round(r.phi_s0, 12)
            self.runs[(r.case, key)] = r
            for m in methods_of(r):
                self.rows[(m.method, r.case, key)] = m.summary
                self.results[(m.method, r.case, key)] = m
                self.verdicts[(m.method, r.case, key)] = m.summary.verdict
        # the same-leg-torques variants start from the rigid trunk's consistent plan: that is their rigid reference
        for (method, case, key), m in list(self.results.items()):
            if method == "consistent_same_com" and key is None:
                for other in ("consistent_same_legs", "consistent_same_legs_passive"):
                    self.rows.setdefault((other, case, None), m.summary)
                    self.results.setdefault((other, case, None), m)
                    self.verdicts.setdefault((other, case, None), self.verdicts[(method, case, key)])
        self.methods = tuple(getattr(result, "methods", METHODS))
        self.angles = sorted({k[1] for k in self.runs if k[1] is not None}, key=abs)
        self.has_rigid = any(k[1] is None for k in self.runs)

    def excluded(self, method: str) -> List[Tuple[Any, Optional[float], str]]:
        """(case, phi, reason) of the method's infeasible runs (its own, not the borrowed rigid reference)."""
        return [(case, phi, reason) for (m, case, phi), (ok, reason) in self.verdicts.items()
                if m == method and not ok and (m, case, phi) in self._own]

    @property
    def _own(self) -> set:
        return {(m.method, r.case, None if r.phi_s0 is None else round(r.phi_s0, 12))
                for r in self.result.runs for m in getattr(self.result, "method_results", lambda r: r.methods())(r)}

    def value(self, method: str, case: Any, phi: Optional[float], key: str) -> float:
        return float(getattr(self.rows[(method, case, phi)], key))

    def name(self, case: Any) -> str:
        """The case as the evidence names it: "2.5 m/s", or "2.5 m/s (case 1b)" where two cases share the speed."""
        return str(self.result.case_name(case, unit=" m/s"))

    def flex(self, method: str, case: Any, key: str) -> List[float]:
        return [self.value(method, case, a, key) for a in self.angles]

    def rigid(self, method: str, case: Any, key: str) -> float:
        return self.value(method, case, None, key) if self.has_rigid else float("nan")

    def speeds(self, which: str) -> List[Any]:
        if which == "low":
            return [c for c in self.cases if c.v_STx < LOW_HIGH_SPEED]
        if which == "high":
            return [c for c in self.cases if c.v_STx > LOW_HIGH_SPEED]
        return list(self.cases)


def _fmt(x: float) -> str:
    if not math.isfinite(x):
        return "n/a"
    return f"{x:.3g}" if abs(x) < 1000 else f"{x:.4g}"


def _deg(a: float) -> str:
    return f"{math.degrees(a):g}°"


def _name(run: Any) -> str:
    return "rigid" if run.phi_s0 is None else _deg(run.phi_s0)


def _row(t: _Table, method: str, case: Any, key: str, unit: str = "") -> str:
    parts = []
    if t.has_rigid:
        parts.append(f"rigid {_fmt(t.rigid(method, case, key))}")
    parts += [f"{_deg(a)} {_fmt(v)}" for a, v in zip(t.angles, t.flex(method, case, key))]
    return f"{t.name(case)}: " + ", ".join(parts) + (f" {unit}" if unit else "")


def _increasing(values: Sequence[float]) -> bool:
    return len(values) >= 2 and all(b > a for a, b in zip(values, values[1:]))


def _decreasing(values: Sequence[float]) -> bool:
    return len(values) >= 2 and all(b < a for a, b in zip(values, values[1:]))


def _verdict(holds: Sequence[bool]) -> str:
    if not holds:
        return "not testable"
    n = sum(bool(h) for h in holds)
    if n == len(holds):
        return "borne out"
    if n == 0:
        return "not borne out"
    return "mixed"


CaseTest = Callable[[_Table, str, Any], Tuple[bool, str]]


def _per_case(t: _Table, method: str, cases: Sequence[Any], test: CaseTest, need_rigid: bool = False,
              need_trend: bool = False) -> Tuple[str, List[str]]:
    if (need_rigid and not t.has_rigid) or (need_trend and len(t.angles) < 2) or not t.angles or not cases:
        return "not testable", ["the experiment lacks the cases, spine angles or rigid trunk this claim needs"]
    holds, lines = [], []
    for case in cases:
        try:
            ok, line = test(t, method, case)
        except _Excluded as exc:
            lines.append(f"excluded - {exc}")
            continue
        holds.append(ok)
        lines.append(("holds - " if ok else "fails - ") + line)
    return _verdict(holds), lines


def _trend_test(key: str, *, up: bool, vs_rigid: Optional[str] = None, unit: str = "") -> CaseTest:
    """Monotone in |phi_s0| (``up``: increasing); vs_rigid: "above"/"below" every flexible value."""

    def test(t: _Table, method: str, case: Any) -> Tuple[bool, str]:
        vals = t.flex(method, case, key)
        ok = _increasing(vals) if up else _decreasing(vals)
        if vs_rigid is not None:
            r = t.rigid(method, case, key)
            ok = ok and all((v > r) if vs_rigid == "above" else (v < r) for v in vals)
        return ok, _row(t, method, case, key, unit)

    return test


def _vs_rigid_test(key: str, *, above: bool, which: str = "all", angles: Optional[Sequence[float]] = None,
                   unit: str = "", magnitude: bool = False) -> CaseTest:
    """Every (which="all") or some (which="any") flexible value above (or below) the rigid trunk's."""

    def test(t: _Table, method: str, case: Any) -> Tuple[bool, str]:
        sel = t.angles if angles is None else [a for a in t.angles if any(abs(a - b) < 1e-9 for b in angles)]
        vals = [t.value(method, case, a, key) for a in sel]
        r = t.rigid(method, case, key)
        if magnitude:
            vals, r = [abs(v) for v in vals], abs(r)
        cmp = [(v > r) if above else (v < r) for v in vals]
        ok = bool(cmp) and (all(cmp) if which == "all" else any(cmp))
        return ok, _row(t, method, case, key, unit)

    return test


# ----------------------------------------------------------------------------- the claims
def _claim_takeoff_vs_flight_distance(t: _Table, method: str) -> Tuple[str, List[str]]:
    if len(t.cases) < 2:
        return "not testable", ["needs at least two speeds"]
    trunks = ([None] if t.has_rigid else []) + list(t.angles)
    holds, lines = [], []
    for a in trunks:
        to = [t.value(method, c, a, "takeoff_distance") for c in t.cases]
        fl = [t.value(method, c, a, "flight_distance") for c in t.cases]
        rel_to = (max(to) - min(to)) / max(abs(float(np.mean(to))), 1e-12)
        rel_fl = (max(fl) - min(fl)) / max(abs(float(np.mean(fl))), 1e-12)
        ok = _increasing(fl) and rel_to < 0.5 * rel_fl
        holds.append(ok)
        name = "rigid" if a is None else _deg(a)
        lines.append(("holds - " if ok else "fails - ") +
                     f"{name}: take-off distance {', '.join(_fmt(v) for v in to)} m (spread {100 * rel_to:.0f} %), "
                     f"flight distance {', '.join(_fmt(v) for v in fl)} m (spread {100 * rel_fl:.0f} %)")
    return _verdict(holds), lines


def _claim_lambda_y_fluctuates(t: _Table, method: str) -> Tuple[str, List[str]]:
    cases = t.speeds("low")
    if not cases or not t.has_rigid or not t.angles:
        return "not testable", ["needs a low-speed case, the rigid trunk and a spine angle"]
    holds, lines = [], []
    for case in cases:
        rigid = t.runs[(case, None)]
        m_r = t.results[(method, case, None)]
        w = float(rigid.rigid.robot.m0) * float(rigid.rigid.robot.g)
        parts, ok_all = [], True
        for a in t.angles:
            m = t.results[(method, case, a)]
            tt = np.asarray(m.takeoff.t)
            ref = np.interp(tt, np.asarray(m_r.takeoff.t), np.asarray(m_r.takeoff.force)[:, 1])
            d = (np.asarray(m.takeoff.force)[:, 1] - ref) / w
            ok = bool(d.max() > 0.01 and d.min() < -0.01)
            ok_all = ok_all and ok
            parts.append(f"{_deg(a)} [{_fmt(d.min())}, {_fmt(d.max())}]")
        holds.append(ok_all)
        lines.append(("holds - " if ok_all else "fails - ") +
                     f"{t.name(case)}: lambda_y - lambda_y,rigid in m0 g: " + ", ".join(parts))
    return _verdict(holds), lines


def _claim_generally_larger_forces(t: _Table, method: str) -> Tuple[str, List[str]]:
    if not t.has_rigid or not t.angles:
        return "not testable", ["needs the rigid trunk and a spine angle"]
    n = above = 0
    lines = []
    for case in t.cases:
        for key in ("peak_lambda_y", "peak_lambda_x_pos", "peak_lambda_x_neg"):
            r = abs(t.rigid(method, case, key))
            for v in t.flex(method, case, key):
                n += 1
                above += abs(v) > r
        lines.append(_row(t, method, case, "peak_force_norm", "m0 g (peak |lambda|)"))
    frac = above / n
    verdict = "borne out" if frac >= 2 / 3 else ("not borne out" if frac <= 1 / 3 else "mixed")
    lines.insert(0, f"{above} of {n} (case, angle, peak) comparisons exceed the rigid trunk ({100 * frac:.0f} %)")
    return verdict, lines


def _claim_high_speed_velocity_gain(t: _Table, method: str) -> Tuple[str, List[str]]:
    def test(t: _Table, method: str, case: Any) -> Tuple[bool, str]:
        ok = True
        for key in ("v_LOx", "v_LOy"):
            vals = t.flex(method, case, key)
            ok = ok and _increasing(vals) and all(v > t.rigid(method, case, key) for v in vals)
        return ok, _row(t, method, case, "v_LOx", "m/s (v_LOx)") + "; " + _row(t, method, case, "v_LOy", "m/s (v_LOy)")

    return _per_case(t, method, t.speeds("high"), test, need_rigid=True, need_trend=True)


def _claim_horizontal_peaks(t: _Table, method: str) -> Tuple[str, List[str]]:
    def test(t: _Table, method: str, case: Any) -> Tuple[bool, str]:
        pos = t.flex(method, case, "peak_lambda_x_pos")
        neg = [abs(v) for v in t.flex(method, case, "peak_lambda_x_neg")]
        ok = _increasing(pos) and _increasing(neg)
        return ok, (_row(t, method, case, "peak_lambda_x_pos", "m0 g (max lambda_x)") + "; "
                    + _row(t, method, case, "peak_lambda_x_neg", "m0 g (min lambda_x)"))

    return _per_case(t, method, t.cases, test, need_trend=True)


def _claim_high_speed_impulses(t: _Table, method: str) -> Tuple[str, List[str]]:
    def test(t: _Table, method: str, case: Any) -> Tuple[bool, str]:
        ok = _increasing(t.flex(method, case, "impulse_y")) and _increasing(t.flex(method, case, "impulse_x"))
        return ok, _row(t, method, case, "impulse_y", "N s (I_y)") + "; " + _row(t, method, case, "impulse_x", "N s (I_x)")

    return _per_case(t, method, t.speeds("high"), test, need_trend=True)


def _claim_larger_forces_with_angle(t: _Table, method: str) -> Tuple[str, List[str]]:
    def test(t: _Table, method: str, case: Any) -> Tuple[bool, str]:
        vals = t.flex(method, case, "peak_force_norm")
        r = t.rigid(method, case, "peak_force_norm")
        return _increasing(vals) and all(v > r for v in vals), _row(t, method, case, "peak_force_norm", "m0 g")

    return _per_case(t, method, t.cases, test, need_rigid=True, need_trend=True)


def _moderate(t: _Table) -> List[float]:
    return [a for a in t.angles if math.radians(15.0) - 1e-9 <= abs(a) <= math.radians(35.0) + 1e-9]


def _claim_moderate_dip(t: _Table, method: str) -> Tuple[str, List[str]]:
    mods = _moderate(t)
    if not mods:
        return "not testable", ["needs a moderate spine angle (15 to 35 deg)"]
    return _per_case(t, method, t.cases, _vs_rigid_test("vx_dip", above=False, angles=mods, unit="m/s"),
                     need_rigid=True)


def _fastest(t: _Table) -> List[Any]:
    return [max(t.cases, key=lambda c: c.v_STx)] if t.cases and max(c.v_STx for c in t.cases) > LOW_HIGH_SPEED else []


Evaluator = Callable[[_Table, str], Tuple[str, List[str]]]


def _simple(cases: str, test: CaseTest, *, need_rigid: bool = False, need_trend: bool = False) -> Evaluator:
    def run(t: _Table, method: str) -> Tuple[str, List[str]]:
        chosen = _fastest(t) if cases == "fastest" else t.speeds(cases)
        return _per_case(t, method, chosen, test, need_rigid=need_rigid, need_trend=need_trend)

    return run


#: (id, section, the paper's claim, how we test it, evaluator)
CLAIMS: Tuple[Tuple[str, str, str, str, Evaluator], ...] = (
    ("4.1a", "4.1", "The larger |phi_s0|, the lower the trunk CoM at the start (touch-down) point.",
     "y_ST falls strictly with |phi_s0| and lies below the rigid trunk's, in every case.",
     _simple("all", _trend_test("y_ST", up=False, vs_rigid="below", unit="m"), need_rigid=True, need_trend=True)),
    ("4.1b", "4.1", "The larger |phi_s0|, the faster the CoM rises during the take-off.",
     "The rise y_LO - y_ST over the (common) take-off time grows strictly with |phi_s0|.",
     _simple("all", lambda t, m, c: (_increasing([t.value(m, c, a, "y_LO") - t.value(m, c, a, "y_ST") for a in t.angles]),
                                     f"{t.name(c)}: rise " + ", ".join(
                                         ([f"rigid {_fmt(t.rigid(m, c, 'y_LO') - t.rigid(m, c, 'y_ST'))}"] if t.has_rigid else [])
                                         + [f"{_deg(a)} {_fmt(t.value(m, c, a, 'y_LO') - t.value(m, c, a, 'y_ST'))}" for a in t.angles]) + " m"),
             need_trend=True)),
    ("4.1c", "4.1", "The larger |phi_s0|, the higher the lift-off (take-off) point.",
     "y_LO grows strictly with |phi_s0|.",
     _simple("all", _trend_test("y_LO", up=True, unit="m"), need_trend=True)),
    ("4.1d", "4.1", "The larger |phi_s0|, the higher the highest CoM position of the whole motion.",
     "The apex (highest trunk CoM y over take-off and flight) grows strictly with |phi_s0|.",
     _simple("all", _trend_test("apex_height", up=True, unit="m"), need_trend=True)),
    ("4.1e", "4.1", "For the same spine angle the take-off's horizontal distance hardly changes with speed, "
                    "while the flight's horizontal distance increases significantly.",
     "Per trunk: flight distance increases strictly with speed, and the relative spread of the take-off "
     "distance over the speeds is below half that of the flight distance.",
     _claim_takeoff_vs_flight_distance),
    ("4.1f", "4.1", "At larger speed a flexible spine increases the horizontal distance of the flight.",
     "High-speed cases: every spine angle's flight distance exceeds the rigid trunk's.",
     _simple("high", _vs_rigid_test("flight_distance", above=True, unit="m"), need_rigid=True)),
    ("4.2a", "4.2", "An appropriate spine angle reduces the horizontal-velocity fluctuation caused by touch-down.",
     "In every case some spine angle has a smaller horizontal-velocity dip (v_STx minus the lowest v_x "
     "before its take-off maximum) than the rigid trunk.",
     _simple("all", _vs_rigid_test("vx_dip", above=False, which="any", unit="m/s"), need_rigid=True)),
    ("4.2b", "4.2", "At low speed an appropriate spine angle raises the horizontal CoM velocity at lift-off above "
                    "the rigid trunk's.",
     "Low-speed cases: some spine angle's v_LOx exceeds the rigid trunk's.",
     _simple("low", _vs_rigid_test("v_LOx", above=True, which="any", unit="m/s"), need_rigid=True)),
    ("4.2c", "4.2", "At high speed, the larger the spine angle, the larger the gain in horizontal and vertical "
                    "lift-off velocity.",
     "High-speed cases: v_LOx and v_LOy both grow strictly with |phi_s0| and exceed the rigid trunk's.",
     _claim_high_speed_velocity_gain),
    ("4.3a", "4.3", "The larger the spine angle, the larger the peak horizontal ground force in both directions.",
     "In every case max lambda_x and |min lambda_x| grow strictly with |phi_s0|.",
     _claim_horizontal_peaks),
    ("4.3b", "4.3", "At low speed the vertical ground force fluctuates about the rigid trunk's curve as the spine "
                    "angle grows.",
     "Low-speed cases: for every spine angle lambda_y - lambda_y,rigid takes both signs beyond 1 % of m0 g "
     "(rigid curve: the Fourier force for the paper's method, the rigid simulation for the full model).",
     _claim_lambda_y_fluctuates),
    ("4.3c", "4.3", "At high speed the vertical impulse grows with the spine angle; so does the horizontal one.",
     "High-speed cases: I_y and I_x (integrals of lambda over the take-off) grow strictly with |phi_s0|.",
     _claim_high_speed_impulses),
    ("4.3d", "4.3", "A flexible spine gives larger foot-ground forces than a rigid one, the more so the larger the "
                    "angle.",
     "In every case the peak |lambda| exceeds the rigid trunk's for every angle and grows strictly with |phi_s0|.",
     _claim_larger_forces_with_angle),
    ("5a", "5", "A flexible spine increases the upward speed during the transition (take-off).",
     "In every case every spine angle's peak v_y over the take-off exceeds the rigid trunk's.",
     _simple("all", _vs_rigid_test("peak_vy_takeoff", above=True, unit="m/s"), need_rigid=True)),
    ("5b", "5", "A flexible spine achieves a higher vertical position at the take-off (lift-off) point.",
     "In every case every spine angle's y_LO exceeds the rigid trunk's.",
     _simple("all", _vs_rigid_test("y_LO", above=True, unit="m"), need_rigid=True)),
    ("5c", "5", "A flexible spine gives a higher maximum height in the aerial phase.",
     "In every case every spine angle's apex exceeds the rigid trunk's.",
     _simple("all", _vs_rigid_test("apex_height", above=True, unit="m"), need_rigid=True)),
    ("5d", "5", "At high speed with high spine stiffness the flexible spine covers a longer horizontal distance in "
                "the aerial phase.",
     "Fastest case (stiffest spring of eq. 21): every spine angle's flight distance exceeds the rigid trunk's.",
     _simple("fastest", _vs_rigid_test("flight_distance", above=True, unit="m"), need_rigid=True)),
    ("5e", "5", "For moderate spine angles the flexible spine reduces the loss of horizontal velocity at the "
                "beginning of touch-down.",
     "In every case the horizontal-velocity dip of every moderate angle (15 to 35 deg) is below the rigid trunk's.",
     _claim_moderate_dip),
    ("5f", "5", "A flexible spine generally leads to larger ground reaction forces.",
     "Share of (case, angle, peak max lambda_y / max lambda_x / min lambda_x) comparisons in which the flexible "
     "magnitude exceeds the rigid one: >= 2/3 borne out, <= 1/3 not borne out.",
     _claim_generally_larger_forces),
)


def evaluate_claims(result: Any) -> List[ClaimResult]:
    """Every claim of CLAIMS evaluated for every method of the result (``result.methods``).

    Parameters
    ----------
    result : flexspine.studies.reproduce.ExperimentResult
        The section-4 experiment (any cases and spine angles; a claim whose cases or
        trends the experiment lacks is ``"not testable"``).

    Returns
    -------
    list of ClaimResult
        One per entry of CLAIMS, in that order, with a verdict (one of VERDICTS) and the
        evidence lines for every method of the result.

    Examples
    --------
    One case, one spine angle, coarse dt: the trends of section 4 are not testable.

    >>> import math
    >>> from flexspine.paper import table5
    >>> from flexspine.studies import experiment
    >>> res = experiment(cases=[table5()[0]], spine_angles=[math.radians(-25)], dt=2e-3,
    ...                  compare_variants=False, consistent=False, workers=1)
    >>> claims = evaluate_claims(res)
    >>> len(claims) == len(CLAIMS)
    True
    >>> claims[0].id, claims[0].verdicts["paper"]
    ('4.1a', 'not testable')
    """
    from .verdicts import reason_names

    t = _Table(result)
    out = []
    left_out = {}
    for method in t.methods:
        ex = t.excluded(method)
        why: Dict[str, int] = {}
        for _, _, reason in ex:
            for part in reason_names(reason):
                why[part] = why.get(part, 0) + 1
        n_all = sum(1 for k in t._own if k[0] == method)
        left_out[method] = (len(ex), (f"{len(ex)} of {n_all} runs of this method are infeasible and left out ("
                                      + ", ".join(f"{k}: {n}" for k, n in why.items()) + ")") if ex else "")
    for cid, section, text, test, fn in CLAIMS:
        verdicts, evidence, excluded = {}, {}, {}
        for method in t.methods:
            try:
                v, lines = fn(t, method)
            except _Excluded as exc:
                v, lines = "not testable", [f"not testable on feasible runs: {exc}"]
            n, note = left_out[method]
            verdicts[method], evidence[method], excluded[method] = v, ([note] if note else []) + lines, n
        out.append(ClaimResult(id=cid, section=section, claim=text, test=test, verdicts=verdicts, evidence=evidence,
                               excluded=excluded))
    return out


# ----------------------------------------------------------------------------- docs/model.md section 7
def section7_findings(result: Any) -> List[Finding]:
    """docs/model.md section 7 statement by statement, with our numbers and whether they agree.

    Section 7's statements are about the methods themselves (is the reading well-posed,
    is u_rigid a consistent feed-forward, where do toes pass below the ground): they read
    every run, the infeasible ones included, since those are what they explain.

    Parameters
    ----------
    result : flexspine.studies.reproduce.ExperimentResult
        The section-4 experiment; statements it cannot test (e.g. no |phi_s0| >= 35 deg,
        no case above LOW_HIGH_SPEED) get ``agrees == "not testable"``.

    Returns
    -------
    list of Finding
        Findings 7.1, 7.2, ... in the order of docs/model.md section 7 (7.2 needs the rigid
        trunk, 7.3 and 7.4 a flexed one, 7.7 both torque variants).

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> from flexspine.studies import experiment
    >>> res = experiment(cases=[table5()[0]], spine_angles=[math.radians(-25)], dt=2e-3,
    ...                  compare_variants=False, consistent=False, workers=1)
    >>> findings = section7_findings(res)
    >>> [f.id for f in findings]
    ['7.1', '7.2', '7.3', '7.4', '7.5', '7.6', '7.8', '7.9']
    >>> all(f.agrees in AGREES for f in findings)
    True
    """
    t = _Table(result, guard=False)     # the methods themselves: every run, the infeasible ones included
    out: List[Finding] = []
    fulls = [(r, r.full.summary) for r in result.runs]

    drift = max(s.toe_drift for _, s in fulls)
    spine_err = max((s.spine_error for r, s in fulls if r.phi_s0 is not None and r.spine == "prescribed"), default=float("nan"))
    rel_res = max(s.energy_residual_max / max(abs(s.E_total_ST), 1.0) for _, s in fulls)
    held = drift <= 1e-9 and (not math.isfinite(spine_err) or spine_err <= 1e-9)
    balanced = rel_res < 1e-6
    regular = held and balanced
    tight = drift <= 1e-11 and (not math.isfinite(spine_err) or spine_err <= 1e-11)
    why_not = "; ".join(([] if balanced else [f"the energy balance misses by {rel_res:.2g} of the start energy "
                                              f"(more than 1e-6)"])
                        + ([] if held else [f"the constraints drift by up to {max(drift, spine_err if math.isfinite(spine_err) else 0.0):.2g} "
                                            f"(more than 1e-9)"]))
    out.append(Finding(
        "7.1", "The reading is well-posed: the KKT system is regular, toes and spine can be held to ~1e-12, energy balances.",
        [f"every take-off solved without a singular KKT system ({len(fulls)} runs)",
         f"largest held-toe drift {drift:.2g} m, largest spine error from eq. 22 {spine_err:.2g} rad",
         f"largest energy-balance residual {rel_res:.2g} of the start energy"],
        "yes" if regular and tight else ("partly" if regular else "no"),
        "" if regular and tight else why_not if not regular else
        f"regular and balanced, but held to {max(drift, spine_err if math.isfinite(spine_err) else 0.0):.1g} rather than "
        f"~1e-12: without the core's projection step the drift is RK4's truncation error (fourth order in dt; this "
        f"run dt = {result.dt:g} s). Halving dt divides it by about 16 (docs/paper-flexible.md has the precision "
        f"table)"))

    if t.has_rigid:
        lines, barely = [], []
        for case in t.cases:
            r = t.runs[(case, None)]
            s = r.full.summary
            plan_vy = float(r.rigid.v_LO[1])
            barely.append(s.v_LOy < 0.5 * plan_vy)
            lines.append(f"{t.name(case)}: full-model lift-off v_y {_fmt(s.v_LOy)} m/s (plan {_fmt(plan_vy)}), "
                         f"CoM rises {_fmt(s.apex_height - s.y_LO)} m above lift-off (plan {_fmt(float(r.rigid.apex_rise))}), "
                         f"flight {_fmt(s.flight_duration)} s (plan {_fmt(float(r.rigid.Dt_FL))}), "
                         f"y_LO {_fmt(s.y_LO)} m (plan {_fmt(float(r.rigid.liftoff.com[1]))})")
        out.append(Finding(
            "7.2", "u_rigid is not a consistent feed-forward: driven by it, the full rigid-trunk robot barely leaves the ground.",
            lines, _agreement(barely),
            f"torque variant of this run: {result.torques}" + ("" if all(barely) else
            f"; the full model lifts off with at least half the planned v_y in "
            f"{', '.join(t.name(c) for c, b in zip(t.cases, barely) if not b)}")))

    if t.angles:
        lines = []
        counter = []
        not_counter = []
        for case in t.cases:
            for a in (t.angles[0], t.angles[-1]):
                r = t.runs[(case, a)]
                sp = r.paper.summary
                # the rear trunk's pitch at lift-off against the rigid trunk's in the same (full) model
                ref = (t.rigid("full", case, "liftoff_phi_B_deg") if t.has_rigid
                       else math.degrees(float(r.rigid.liftoff.theta)))
                d_phi = r.full.summary.liftoff_phi_B_deg - ref
                counter.append(d_phi * (-a) < 0)   # spine opens by -2 phi_s0: the rear trunk turns the other way
                if not counter[-1]:
                    not_counter.append(f"{t.name(case)} {_deg(a)} ({_fmt(d_phi)}°)")
                lines.append(f"{t.name(case)}, {_deg(a)}: eq. 26 swing term peaks at {_fmt(sp.swing_momentum_peak)} N s "
                             f"and shifts the lift-off CoM by ({_fmt(sp.swing_shift_x)}, {_fmt(sp.swing_shift_y)}) m; "
                             f"full-model rear trunk at lift-off {_fmt(r.full.summary.liftoff_phi_B_deg)}° against "
                             f"{_fmt(ref)}° for the rigid trunk (eq. 25 assumes the rigid plan's "
                             f"{_fmt(math.degrees(float(r.rigid.liftoff.theta)))}°)")
        out.append(Finding(
            "7.3", "Eq. 24-26 are the paper's method, not physics: (m_bF/m0) v*_bF adds momentum no impulse supplies, and the "
                   "rear trunk of the full model counter-rotates instead of keeping the rigid attitude.",
            lines, _agreement(counter),
            "v*_bF vanishes at both ends of the take-off (phidot_s = 0 there), so the added momentum is transient; what "
            "remains at lift-off is the CoM shift it integrates to"
            + ("" if all(counter) else "; the full model's rear trunk does not counter-rotate (pitch at lift-off minus the "
               "rigid trunk's, against the spine's opening) in " + ", ".join(not_counter))))

        pres = [r for r in result.runs if r.phi_s0 is not None and r.spine == "prescribed"]
        if pres:
            lines = []
            for case in t.cases:
                rs = [r for r in pres if r.case == case]
                if not rs:
                    continue
                act = max(float(np.max(np.abs(r.full.takeoff.spine_torque))) for r in rs)
                spr = max(float(np.max(np.abs(r.full.takeoff.spring_torque))) for r in rs)
                lines.append(f"{t.name(case)} (k_s = {_fmt(rs[0].k_s)} N m/rad): peak actuator torque beyond the "
                             f"spring {_fmt(act)} N m, peak spring torque {_fmt(spr)} N m")
            needs = [float(np.max(np.abs(r.full.takeoff.spine_torque))) > SPINE_ACTUATOR_MIN for r in pres]
            agrees = _agreement(needs)
            out.append(Finding("7.4", "Following eq. 22 exactly needs a spine actuator beyond the spring.", lines,
                               agrees,
                               "the passive alternative is flexspine reproduce --spine passive" + ("" if agrees == "yes" else
                               f"; the spring alone follows eq. 22 (actuator torque <= {SPINE_ACTUATOR_MIN:g} N m) in "
                               + ", ".join(f"{t.name(r.case)} {_name(r)}" for r, n in zip(pres, needs) if not n))))
        else:
            flex = [r for r in result.runs if r.phi_s0 is not None]
            lines, off = [], []
            for r in flex:
                miss = r.full.summary.spine_angle_LO_deg - (-math.degrees(r.phi_s0))
                off.append(abs(miss) > SPINE_FOLLOW_TOL_DEG)
                lines.append(f"{t.name(r.case)}, {_name(r)}: spine at lift-off {_fmt(r.full.summary.spine_angle_LO_deg)}° "
                             f"(eq. 22: {_fmt(-math.degrees(r.phi_s0))}°, off by {_fmt(miss)}°)")
            agrees = _agreement(off)
            out.append(Finding("7.4", "Following eq. 22 needs a spine actuator: the spring alone does not reach eq. 22's "
                                      "lift-off angle -phi_s0.", lines, agrees,
                               "spine driven by the spring alone in this run" + ("" if agrees == "yes" else
                               f"; the spring alone ends within {SPINE_FOLLOW_TOL_DEG:g}° of eq. 22 in "
                               + ", ".join(f"{t.name(r.case)} {_name(r)}" for r, o in zip(flex, off) if not o))))

    losses = [s.impact_energy_loss for _, s in fulls]
    lossy = [x > 0 for x in losses]
    agrees = _agreement(lossy)
    out.append(Finding("7.5", "Locking the joints at lift-off is a plastic impact: momentum kept, energy lost.",
                       [f"energy lost at lift-off: {_fmt(min(losses))} to {_fmt(max(losses))} J over {len(losses)} runs"],
                       agrees, "" if agrees == "yes" else
                       "no energy is lost at lift-off in " + ", ".join(f"{t.name(r.case)} {_name(r)} ({_fmt(s.impact_energy_loss)} J)"
                                                                      for (r, s), x in zip(fulls, lossy) if not x)))

    flagged = [(r.case, r.phi_s0) for r, s in fulls if s.front_toe_below]
    lines = ["front toe below the ground during the take-off: "
             + (", ".join(f"{t.name(c)} {('rigid' if a is None else _deg(a))}" for c, a in flagged) or "none")]
    lines += ["front toe below the ground at touch-down (start pose): "
              + (", ".join(f"{t.name(r.case)} {_name(r)}" for r, s in fulls if s.front_toe_below_at_start) or "none")]
    lines += ["front toe below the ground in the flight: "
              + (", ".join(f"{t.name(r.case)} {_name(r)}" for r, s in fulls if s.front_toe_below_flight) or "none")]
    lines += ["robot does not leave the ground (back toes driven into it by the lift-off impact): "
              + (", ".join(f"{t.name(r.case)} {_name(r)}" for r, s in fulls if not s.left_ground) or "none")]
    big_flag = any(a is not None and abs(a) >= math.radians(35.0) - 1e-9 for _, a in flagged)
    small_flag = any(a is None or abs(a) <= math.radians(5.0) + 1e-9 for _, a in flagged)
    big_run = any(r.phi_s0 is not None and abs(r.phi_s0) >= math.radians(35.0) - 1e-9 for r, _ in fulls)
    agrees = "yes" if big_flag and not small_flag else ("no" if not big_flag else "partly")
    if not big_run:
        agrees = "not testable"
    why = ("" if agrees == "yes" else "no run with |phi_s0| >= 35° in this experiment" if agrees == "not testable" else
           f"no run with |phi_s0| >= 35° has a front toe below the ground (more than {BELOW_GROUND_TOL:g} m)"
           if not big_flag else "front toes also pass below the ground with the rigid trunk or |phi_s0| <= 5°, "
                                "so it is not a matter of a large spine angle alone")
    out.append(Finding("7.6", "With large |phi_s0| the front toes start or pass below the ground during take-off: flag them.",
                       lines, agrees, why))

    rows = result.variant_comparison()
    if rows:
        by_case: Dict[str, Dict[str, Dict[str, Any]]] = {}
        for row in rows:
            by_case.setdefault(row["case_label"], {})[row["variant"]] = row
        names = {result.case_label(c): t.name(c) for c in t.cases}
        lines, closer = [], []
        for label, d in by_case.items():
            if "fourier" in d and "newton" in d:
                closer.append(d["newton"]["v_LO_error"] < d["fourier"]["v_LO_error"])
                lines.append(f"{names[label]}: planned v_LO ({_fmt(d['fourier']['plan_v_LOx'])}, "
                             f"{_fmt(d['fourier']['plan_v_LOy'])}) m/s; fourier ({_fmt(d['fourier']['v_LOx'])}, "
                             f"{_fmt(d['fourier']['v_LOy'])}), error {_fmt(d['fourier']['v_LO_error'])}; newton "
                             f"({_fmt(d['newton']['v_LOx'])}, {_fmt(d['newton']['v_LOy'])}), error {_fmt(d['newton']['v_LO_error'])} m/s")
        if closer:
            agrees = _agreement(closer)
            farther = [names[label] for label, d in by_case.items() if "fourier" in d and "newton" in d
                       and not d["newton"]["v_LO_error"] < d["fourier"]["v_LO_error"]]
            out.append(Finding("7.7", "The 'newton' inverse dynamics (lambda = m_tot (a_G + g)) lifts the full model much closer to "
                                      "the planned lift-off velocity than the Fourier force.", lines, agrees,
                               "" if agrees == "yes" else
                               "the Fourier force comes at least as close to the planned lift-off velocity in "
                               + ", ".join(farther)))

    lines, high = [], []
    names = {result.case_label(c): t.name(c) for c in t.cases}
    for row in result.lambda_rigid_comparison():
        lines.append(f"{names[row['case_label']]}: mu needed (supremum of |lambda_x|/lambda_y over lambda_y > 0) of the "
                     f"Fourier force {_fmt(row['friction_fourier'])}, {_fmt(row['friction_fourier_high'])} while "
                     f"lambda_y >= half its peak; of the rigid-trunk simulation {_fmt(row['friction_sim'])} and "
                     f"{_fmt(row['friction_sim_high'])}")
        if row["speed"] > LOW_HIGH_SPEED:
            high.append(row["friction_fourier"])
    for case in t.cases:
        vals = [t.value("full", case, a, "friction_ratio_high") for a in ([None] if t.has_rigid else []) + t.angles]
        lines.append(f"{t.name(case)}: full model, while lambda_y >= half its peak: "
                     f"{_fmt(min(vals))} to {_fmt(max(vals))}")
    agrees = _agreement([h > 1.0 for h in high])
    why = {"yes": "", "not testable": f"no case above {LOW_HIGH_SPEED:g} m/s in this run",
           "no": "at every high speed the Fourier force stays within a friction ratio of 1 while loaded",
           "partly": "at some high speeds the Fourier force stays within a friction ratio of 1 while loaded"}[agrees]
    out.append(Finding("7.8", "Friction: at high speed the paper's force shape asks far more than any real foot has.",
                       lines, agrees,
                       "a real foot has a friction coefficient of about 0.5 to 1; the ratio over lambda_y > 0 is unbounded "
                       "wherever lambda_y passes through zero with lambda_x != 0 (the foot slips before lift-off)"
                       + (f"; {why}" if why else "")))

    lines = []
    for r, s in fulls:
        lines.append(f"{t.name(r.case)} {_name(r)}: flight ends by {s.flight_end}"
                     + (f" of {s.touchdown_toe}" if s.touchdown_toe else "")
                     + f" at {_fmt(s.touchdown_time)} s; CoM reaches y_LO + y_LA at "
                     + (f"{_fmt(s.com_criterion_time)} s" if math.isfinite(s.com_criterion_time) else "- (not before the flight ends)"))
    flown = [(r, s) for r, s in fulls if s.flight_end != "no_liftoff"]
    ended = [s.flight_end == "touchdown" and bool(s.touchdown_toe) for _, s in flown]
    agrees = _agreement(ended)
    why = {"yes": "",
           "not testable": "the robot leaves the ground in no run, so no flight ends",
           }.get(agrees, "no toe reaches the ground before the flight cap in "
                 + ", ".join(f"{t.name(r.case)} {_name(r)} (ended by {s.flight_end})"
                             for (r, s), e in zip(flown, ended) if not e))
    out.append(Finding("7.9", "End of flight: the paper's method at the CoM criterion; the full model at the first toe to "
                              "reach the ground after leaving it, the CoM criterion beside it.", lines, agrees, why))
    return out
