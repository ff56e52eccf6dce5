"""The passive spine's least-cost stride over speed on BQR3, and its optimal k_s against speed.

For each speed this script solves three problems with ``flexspine.optimize_stride``
(docs/optimize.md "The stride", docs/optimize-passive.md "Over speed"):

* ``eq21``: the passive spine at eq. 21's stiffness ``k_s = pi^2 J_S f^2 / beta^2`` at that
  speed (``flexspine.stride.family.k_s_law``), k_s fixed;
* ``free``: the passive spine with ``log10 k_s`` a variable, started from the ``eq21`` optimum's
  orbit at the same speed (so ``log10 k_s`` starts at eq. 21's value);
* ``rigid``: the rigid trunk's least-cost stride, for the paired comparison.

The speeds are solved by a continuation: the anchor speed first (the requested speed nearest
2.5 m/s that has a start: a stored passive bound of ``stride_section.PASSIVE_STARTS``, or an
orbit given with ``--from`` / ``--resume``), then outwards, each speed started from the optimum
orbit (``detail["optimum_orbit"]``, a ``StrideOrbit`` carrying k_s) of its neighbour towards the
anchor. A neighbour's orbit is first moved to the new speed by ``find_periodic_stride`` (the
square problem of docs/stride.md from that orbit); if that fails, the neighbour's orbit itself is
the start (the speed row then starts violated); a stored bound at the speed is the last resort.

Outputs in ``--out DIR`` (each file replaced whole or not at all, ``flexspine._atomic``; they are
rewritten after every problem, so an interrupted run keeps what it had):

* ``results.csv``: one row per speed and problem (:data:`COLUMNS`);
* ``orbits.json``: the optima's warm orbits (``--from DIR/orbits.json`` starts a later run there);
* ``optimal_k_s.png``: the free k_s against speed, eq. 21's law beside it;
* ``cot_vs_speed.png``: the cost of transport against speed (passive free, passive eq. 21, rigid);
* ``summary.md``: a plain reading; rows that are not ``ok`` are listed with their reason and
  never counted.

Run:  python examples/passive_stride_speeds.py --speeds 2.5,3.0,2.0 --out DIR
      python examples/passive_stride_speeds.py --speeds 2.5 --out DIR --from fixed.pkl --from free.pkl
      python examples/passive_stride_speeds.py --speeds 2.0,2.5,3.0 --out DIR --resume A --resume B
      (``--resume`` takes rows already solved in another output folder instead of solving them again)

A ``--from`` pickle is the dict that a single ``optimize_stride`` run stored (its summary fields
and ``optimum_orbit``; ``which`` = ``fixed``/``eq21``, ``free`` or ``rigid``): its row is reused as
it is, marked so in the ``start`` column.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import inspect
import json
import math
import os
import pickle
import sys
import time
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

import numpy as np

#: The problems solved at each speed, in the order they are solved.
PROBLEMS = ("eq21", "free", "rigid")
#: (design, k_s_mode) of each problem.
PROBLEM_DESIGN = {"eq21": ("passive", "eq21"), "free": ("passive", "free"), "rigid": ("rigid", "")}
#: Labels of the problems in the figures and the summary.
LABELS = {"eq21": "passive, eq. 21's k_s", "free": "passive, k_s free", "rigid": "rigid trunk"}
#: The speed the stored passive bound of the default start belongs to [m/s].
HOME_SPEED = 2.5
#: Speeds the optimiser accepts [m/s] (``optimize_stride``).
SPEED_RANGE = (0.5, 10.0)
#: Columns of results.csv.
COLUMNS = ("speed", "problem", "design", "k_s_mode", "k_s", "k_s_law", "value", "smoothed", "kkt", "violation",
           "iterations", "status", "converged", "ok", "feasible", "reason", "resim_error", "stride_time",
           "stride_length", "phi_s_deg", "dphi_s", "max_motor_usage", "cone_front", "cone_back", "binding",
           "seconds", "start")
#: Results of a row that are numbers (the others are text or booleans).
NUMERIC = ("speed", "k_s", "k_s_law", "value", "smoothed", "kkt", "violation", "iterations", "resim_error",
           "stride_time", "stride_length", "phi_s_deg", "dphi_s", "max_motor_usage", "cone_front", "cone_back",
           "seconds")
BOOLEAN = ("converged", "ok", "feasible")
#: A row within this of a constraint row's bound counts as binding (own units of the row).
BINDING_TOL = 1e-6
#: Largest speed step [m/s] of moving a neighbour's orbit to the next speed (find_periodic_stride).
MOVE_STEP = 0.125
#: Smallest such step before the move is given up [m/s].
MIN_MOVE_STEP = 1.0 / 32.0
#: Stages of the continuation (an optimum at the speed a move reached) at most per speed, and the
#: least progress [m/s] a move must make for its end to become a stage.
MAX_STAGES = 3
MIN_STAGE = 0.05
#: The part of a stopped move's progress a stage backs off from its edge.
BACK_OFF = 0.25


def log(message: str) -> None:
    """Progress on stderr."""
    print(f"[{time.strftime('%H:%M:%S')}] {message}", file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------- arguments
def parse_speeds(text: str) -> List[float]:
    """``--speeds``: comma-separated speeds [m/s], each in ``SPEED_RANGE``, no repeats.

    >>> parse_speeds("2.5, 3.0,2")
    [2.5, 3.0, 2.0]
    """
    if not isinstance(text, str) or not text.strip():
        raise ValueError("--speeds must be comma-separated speeds [m/s], e.g. 2.5,3.0,2.0; got nothing")
    out: List[float] = []
    for item in text.split(","):
        try:
            v = float(item)
        except ValueError:
            raise ValueError(f"--speeds: {item.strip()!r} is not a number [m/s]") from None
        if not (math.isfinite(v) and SPEED_RANGE[0] <= v <= SPEED_RANGE[1]):
            raise ValueError(f"--speeds: each speed must lie in {SPEED_RANGE[0]} .. {SPEED_RANGE[1]} m/s, got {v}")
        if any(abs(v - u) < 1e-9 for u in out):
            raise ValueError(f"--speeds: {v} m/s is given twice")
        out.append(v)
    return out


def parse_problems(text: str) -> List[str]:
    """``--problems``: a comma-separated subset of :data:`PROBLEMS` (solved in that order).

    >>> parse_problems("rigid,eq21")
    ['eq21', 'rigid']
    """
    items = [s.strip() for s in str(text).split(",") if s.strip()]
    bad = [s for s in items if s not in PROBLEMS]
    if bad or not items:
        raise ValueError(f"--problems must be a comma-separated subset of {','.join(PROBLEMS)}, got {text!r}")
    return [p for p in PROBLEMS if p in items]


def _positive_int(name: str, value: Any, low: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} must be an int >= {low}, got {value!r}")
    return int(value)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--speeds", default="2.5,3.0,2.0", help="comma-separated speeds [m/s] (default 2.5,3.0,2.0)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--max-iter", type=int, default=1500, help="IPOPT iterations per start (default 1500)")
    p.add_argument("--starts", type=int, default=1, help="starts per problem (default 1)")
    p.add_argument("--restarts", type=int, default=0, help="optimize_stride's restarts (default 0)")
    p.add_argument("--problems", default=",".join(PROBLEMS), help=f"subset of {','.join(PROBLEMS)}")
    p.add_argument("--from", dest="sources", action="append", default=[], metavar="PICKLE|JSON",
                   help="warm orbits: an orbits.json of an earlier run, or a pickled optimize_stride summary "
                        "(its row is reused); may be given more than once")
    p.add_argument("--no-solve", action="store_true",
                   help="solve nothing: write the outputs of the rows --from / --resume give (the others "
                        "marked not run)")
    p.add_argument("--note", action="append", default=[], help="a line for the summary's notes (repeatable)")
    p.add_argument("--retry", action="store_true",
                   help="solve again the --resume rows that did not converge (e.g. with --restarts 1)")
    p.add_argument("--resume", action="append", default=[], metavar="DIR",
                   help="take the rows (and orbits) already in DIR's results.csv / orbits.json; "
                        "may be given more than once (DIR may be --out itself)")
    return p


@dataclasses.dataclass
class Settings:
    """The checked arguments."""

    speeds: List[float]
    out: str
    max_iter: int
    starts: int
    restarts: int
    problems: List[str]
    sources: List[str]
    resume: List[str]
    no_solve: bool = False
    retry: bool = False
    notes: List[str] = dataclasses.field(default_factory=list)


def check_args(ns: argparse.Namespace) -> Settings:
    """The arguments checked; ValueError naming the option and its valid range."""
    speeds = parse_speeds(ns.speeds)
    problems = parse_problems(ns.problems)
    max_iter = _positive_int("--max-iter", ns.max_iter)
    starts = _positive_int("--starts", ns.starts)
    restarts = _positive_int("--restarts", ns.restarts, low=0)
    if not isinstance(ns.out, str) or not ns.out.strip():
        raise ValueError("--out must be a folder path")
    if os.path.exists(ns.out) and not os.path.isdir(ns.out):
        raise ValueError(f"--out must be a folder, {ns.out!r} is a file")
    for path in ns.sources:
        if not os.path.isfile(path):
            raise ValueError(f"--from: no such file {path!r}")
        if not path.endswith((".pkl", ".pickle", ".json")):
            raise ValueError(f"--from must be a .pkl/.pickle or .json file, got {path!r}")
    for folder in ns.resume:
        if not os.path.isdir(folder):
            raise ValueError(f"--resume: no such folder {folder!r}")
    return Settings(speeds, ns.out, max_iter, starts, restarts, problems, list(ns.sources), list(ns.resume),
                    bool(getattr(ns, "no_solve", False)), bool(getattr(ns, "retry", False)),
                    [str(n) for n in getattr(ns, "note", [])])


# ---------------------------------------------------------------------------- the continuation
def continuation_order(speeds: Sequence[float], anchor: float) -> List[Tuple[float, Optional[float]]]:
    """The order of the speeds: ``anchor`` first, then outwards by distance from it, each with the
    neighbour towards the anchor it starts from (None for the anchor).

    >>> continuation_order([2.0, 2.5, 3.0, 3.5], 2.5)
    [(2.5, None), (2.0, 2.5), (3.0, 2.5), (3.5, 3.0)]
    """
    if not any(abs(v - anchor) < 1e-9 for v in speeds):
        raise ValueError(f"the anchor speed {anchor} m/s must be one of --speeds {list(speeds)}")
    rest = sorted((v for v in speeds if abs(v - anchor) >= 1e-9), key=lambda v: (abs(v - anchor), v))
    out: List[Tuple[float, Optional[float]]] = [(float(anchor), None)]
    done = [float(anchor)]
    for v in rest:
        side = [u for u in done if (u - anchor) * (v - anchor) >= 0.0 and abs(u - anchor) < abs(v - anchor)]
        prev = min(side, key=lambda u: abs(u - v)) if side else float(anchor)
        out.append((float(v), prev))
        done.append(float(v))
    return out


def choose_anchor(speeds: Sequence[float], known: Iterable[float]) -> float:
    """The continuation's first speed: among the requested speeds that have a start (``known``:
    speeds with a stored bound or a given orbit), the one nearest :data:`HOME_SPEED`.

    >>> choose_anchor([2.0, 3.0, 3.5], [2.5, 3.5])
    3.5
    """
    have = [v for v in speeds if any(abs(v - k) < 1e-9 for k in known)]
    if not have:
        raise ValueError(f"--speeds {list(speeds)} must include a speed with a start: one of {sorted(set(known))} "
                         "m/s (a stored passive bound, or an orbit given with --from / --resume)")
    return min(have, key=lambda v: (abs(v - HOME_SPEED), v))


# ---------------------------------------------------------------------------- orbits as JSON
def orbit_to_json(orbit: Any) -> Dict[str, Any]:
    """A ``StrideOrbit`` as plain values (its map options must be plain: a rigid or passive trunk)."""
    opts = dict(orbit.map_options)
    for k, v in opts.items():
        if not (v is None or isinstance(v, (bool, int, float, str))):
            raise ValueError(f"map option {k!r} of the orbit is not a plain value ({type(v).__name__})")
    return {"state": dataclasses.asdict(orbit.state), "params": dataclasses.asdict(orbit.params),
            "map_options": opts, "stride_time": float(orbit.stride_time),
            "k_s": None if orbit.k_s is None else float(orbit.k_s)}


def orbit_from_json(d: Mapping[str, Any]) -> Any:
    """The ``StrideOrbit`` of :func:`orbit_to_json`."""
    from flexspine.optimize.stride import StrideOrbit
    from flexspine.stride.state import SectionState, StrideParams

    return StrideOrbit(SectionState(**d["state"]), StrideParams(**d["params"]), dict(d["map_options"]),
                       float(d["stride_time"]), k_s=None if d.get("k_s") is None else float(d["k_s"]))


def _key(speed: float, problem: str) -> str:
    return f"{float(speed):g}|{problem}"


# ---------------------------------------------------------------------------- rows
def _num(x: Any) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return math.nan
    return v


def empty_row(speed: float, problem: str) -> Dict[str, Any]:
    design, mode = PROBLEM_DESIGN[problem]
    row: Dict[str, Any] = {c: math.nan for c in NUMERIC}
    row.update(speed=float(speed), problem=problem, design=design, k_s_mode=mode, status="", reason="",
               binding="", start="", converged=False, ok=False, feasible=False)
    return row


def _record_fields(rec: Any) -> Dict[str, Any]:
    if rec is None:
        return {}
    usage = np.asarray(rec.torque_usage, dtype=float)
    ratios = [float(imp.friction_ratio) for imp in rec.impacts]
    return {"stride_time": float(rec.stride_time), "stride_length": float(rec.stride_length),
            "phi_s_deg": math.degrees(float(rec.z_start.phi_S)), "dphi_s": float(rec.z_start.dphi_S),
            "max_motor_usage": float(np.nanmax(usage)) if np.any(np.isfinite(usage)) else math.nan,
            "cone_front": ratios[0] if ratios else math.nan, "cone_back": ratios[1] if len(ratios) > 1 else math.nan}


def _unique(reason: str) -> str:
    """A reason without repeated parts (the record and its half-step re-simulation flag alike).

    >>> _unique("a; b; a")
    'a; b'
    """
    return "; ".join(dict.fromkeys(p for p in str(reason).split("; ") if p))


def row_from_result(speed: float, problem: str, result: Any, k_law: float, seconds: float, start: str) -> Dict[str, Any]:
    """One results.csv row of an ``OptimizationResult``."""
    row = empty_row(speed, problem)
    det = result.detail
    row.update(k_s=_num(det.get("k_s")) if PROBLEM_DESIGN[problem][0] == "passive" else math.nan,
               k_s_law=k_law, value=_num(result.value), smoothed=_num(det.get("smoothed")),
               kkt=_num(result.kkt_residual), violation=_num(result.constraint_violation),
               iterations=_num(result.iterations), status=str(result.status), converged=bool(result.converged),
               ok=bool(result.ok), feasible=bool(result.feasible), reason=_unique(result.infeasible_reason or ""),
               resim_error=_num(result.resimulation_error), seconds=float(seconds), start=start)
    if not result.ok and not row["reason"]:
        row["reason"] = f"half-step re-simulation off by {row['resim_error']:.2g}"
    row.update(_record_fields(det.get("record")))
    return row


def row_from_pickle(d: Mapping[str, Any], speed: float, problem: str, k_law: float, name: str) -> Dict[str, Any]:
    """The row of a pickled ``optimize_stride`` summary (the keys of examples' single runs)."""
    row = empty_row(speed, problem)
    usage = np.asarray(d.get("usage", [math.nan]), dtype=float)
    ratios = list(d.get("ratios") or [])
    nstarts = len(d.get("start_values") or ()) or 1
    ok = bool(d.get("ok"))
    reason = _unique(d.get("reason") or "")
    if not ok and not reason:
        reason = f"{d.get('status')}, KKT {_num(d.get('kkt')):.2g}"
    row.update(k_s=_num(d.get("k_s")) if PROBLEM_DESIGN[problem][0] == "passive" else math.nan, k_s_law=k_law,
               value=_num(d.get("value")), smoothed=_num(d.get("smoothed")), kkt=_num(d.get("kkt")),
               violation=_num(d.get("viol")), iterations=_num(d.get("iterations")), status=str(d.get("status")),
               converged=bool(d.get("converged")), ok=ok, feasible=bool(d.get("feasible")), reason=reason,
               resim_error=_num(d.get("resim_err")), stride_time=_num(d.get("stride_time")),
               stride_length=_num(d.get("stride_length")), phi_s_deg=_num(d.get("phi_s0_deg")),
               dphi_s=_num(d.get("dphi_s0")),
               max_motor_usage=float(np.nanmax(usage)) if np.any(np.isfinite(usage)) else math.nan,
               cone_front=_num(ratios[0]) if ratios else math.nan,
               cone_back=_num(ratios[1]) if len(ratios) > 1 else math.nan,
               seconds=_num(d.get("seconds")),
               start=f"reused: {name} ({nstarts} start{'s' if nstarts > 1 else ''})")
    return row


def binding_rows(robot: Any, speed: float, orbit: Any, problem: str) -> str:
    """The constraint rows within :data:`BINDING_TOL` of their bound at an optimum orbit (and the
    variables at a bound), by one evaluation of the stride problem there."""
    from flexspine.optimize.stride import StrideProblem
    from flexspine.stride.family import k_s_law

    design, mode = PROBLEM_DESIGN[problem]
    k = k_s_law(robot, speed) if mode == "eq21" else None
    if design == "passive" and orbit.k_s is not None and mode == "eq21":
        k = float(orbit.k_s)
    prob = StrideProblem(robot, speed, orbit, design=design, k_s=k)
    _, g = prob.evaluate(prob.x0)
    lo, hi = prob.bounds_of_g()
    names = prob.row_names
    out = [n for n, gi, l_, h in zip(names, g, lo, hi)
           if n != "average_speed" and np.isfinite(h) and h - gi <= BINDING_TOL * max(1.0, abs(h))]
    out += [f"{n} at bound" for n, y, l_, h in zip(prob.names, prob.x0, prob.lower, prob.upper)
            if min(y - l_, h - y) <= 1e-6 * max(1.0, abs(y))]
    return "; ".join(out)


# ---------------------------------------------------------------------------- writers
def _cell(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.10g}"
    return str(v)


def write_csv(rows: Sequence[Mapping[str, Any]], path: str) -> None:
    """results.csv (replaced whole or not at all)."""
    from flexspine._atomic import atomic_write_file

    with atomic_write_file(path) as tmp:
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(COLUMNS)
            for r in rows:
                w.writerow([_cell(r.get(c, "")) for c in COLUMNS])


def read_csv(path: str) -> List[Dict[str, Any]]:
    """The rows of a results.csv of :func:`write_csv`."""
    out: List[Dict[str, Any]] = []
    with open(path, newline="") as fh:
        for raw in csv.DictReader(fh):
            row: Dict[str, Any] = dict(raw)
            for c in NUMERIC:
                row[c] = _num(raw.get(c)) if raw.get(c) not in (None, "") else math.nan
            for c in BOOLEAN:
                row[c] = raw.get(c) == "true"
            row["reason"] = _unique(raw.get("reason") or "")
            out.append(row)
    return out


def write_json(data: Any, path: str) -> None:
    from flexspine._atomic import atomic_write_file

    with atomic_write_file(path) as tmp:
        with open(tmp, "w") as fh:
            json.dump(data, fh, indent=1, sort_keys=True)


def _fmt(v: Any, spec: str) -> str:
    v = _num(v)
    return "-" if math.isnan(v) else format(v, spec)


def paired_differences(rows: Sequence[Mapping[str, Any]]) -> List[Tuple[float, str, float, float, float]]:
    """Per speed and passive problem, (speed, problem, passive CoT, rigid CoT, relative difference)
    where both rows are ok (rows not ok never enter).

    >>> rows = [{"speed": 2.5, "problem": "rigid", "ok": True, "value": 0.2},
    ...         {"speed": 2.5, "problem": "eq21", "ok": True, "value": 0.1},
    ...         {"speed": 2.5, "problem": "free", "ok": False, "value": 0.05}]
    >>> paired_differences(rows)
    [(2.5, 'eq21', 0.1, 0.2, -0.5)]
    """
    out = []
    by = {(float(r["speed"]), r["problem"]): r for r in rows}
    for (v, prob), r in sorted(by.items()):
        if prob == "rigid" or not r["ok"]:
            continue
        rig = by.get((v, "rigid"))
        if rig is None or not rig["ok"]:
            continue
        p, q = float(r["value"]), float(rig["value"])
        out.append((v, prob, p, q, (p - q) / q))
    return out


def summary_text(rows: Sequence[Mapping[str, Any]], notes: Sequence[str] = ()) -> str:
    """summary.md: the table, the paired differences, the optimal k_s beside eq. 21, the rows not
    ok with their reasons (never counted)."""
    rows = sorted(rows, key=lambda r: (float(r["speed"]), PROBLEMS.index(r["problem"])))
    ok = [r for r in rows if r["ok"]]
    bad = [r for r in rows if not r["ok"]]
    lines = ["# BQR3: the least-cost stride over speed, passive spine (eq. 21's k_s and k_s free) and rigid trunk",
             "",
             "`examples/passive_stride_speeds.py` (docs/optimize-passive.md, \"Over speed\"). Cost of transport =",
             "positive actuator work / (m_tot g L). `ok`: IPOPT converged to KKT <= 1e-6 and violation <= 1e-8, the",
             "half-step re-simulation within 1e-3 and no limit flag in either record. Rows not ok are no result:",
             "they are listed below with their reason and enter no difference, figure line or claim.",
             "One start per problem unless the start column says otherwise; the start column says how each",
             "problem was started (the continuation in speed: docs/optimize-passive.md).",
             "", f"{len(ok)} of {len(rows)} rows ok.", "",
             "| speed [m/s] | problem | ok | CoT | k_s [N m/rad] | eq. 21 k_s | KKT | violation | iterations "
             "| phi_S at section [deg] | stride T [s], L [m] | binding | start |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {float(r['speed']):g} | {LABELS[r['problem']]} | {'yes' if r['ok'] else '**no**'} "
                     f"| {_fmt(r['value'], '.4f')} | {_fmt(r['k_s'], '.1f')} | {_fmt(r['k_s_law'], '.1f')} "
                     f"| {_fmt(r['kkt'], '.2g')} | {_fmt(r['violation'], '.2g')} | {_fmt(r['iterations'], '.0f')} "
                     f"| {_fmt(r['phi_s_deg'], '.1f')} | {_fmt(r['stride_time'], '.3f')}, "
                     f"{_fmt(r['stride_length'], '.3f')} | {r.get('binding') or '-'} | {r.get('start') or '-'} |")
    lines += ["", "## Paired with the rigid trunk (ok rows only)", ""]
    diffs = paired_differences(rows)
    if diffs:
        for v, prob, p, q, d in diffs:
            lines.append(f"- {v:g} m/s, {LABELS[prob]}: CoT {p:.4f} against the rigid trunk's {q:.4f}: "
                         f"{100 * d:+.1f} %")
    else:
        lines.append("- none: no speed has an ok passive row and an ok rigid row")
    lines += ["", "## The optimal k_s against eq. 21's law", ""]
    free = [r for r in rows if r["problem"] == "free"]
    if not free:
        lines.append("- k_s free was not solved")
    for r in free:
        ratio = _num(r["k_s"]) / _num(r["k_s_law"])
        state = "ok" if r["ok"] else "**not ok, no result**"
        lines.append(f"- {float(r['speed']):g} m/s: k_s {_fmt(r['k_s'], '.1f')} N m/rad ({state}) against eq. 21's "
                     f"{_fmt(r['k_s_law'], '.1f')} (ratio {_fmt(ratio, '.2f')})")
    lines += ["", "## Rows not ok (not counted)", ""]
    if not bad:
        lines.append("- none")
    for r in bad:
        lines.append(f"- {float(r['speed']):g} m/s, {LABELS[r['problem']]}: {r['status'] or 'not solved'}; "
                     f"{r['reason'] or 'no reason recorded'}")
    if notes:
        lines += ["", "## Notes", ""] + [f"- {n}" for n in notes]
    return "\n".join(lines) + "\n"


def write_summary(rows: Sequence[Mapping[str, Any]], path: str, notes: Sequence[str] = ()) -> None:
    from flexspine._atomic import atomic_write_file

    with atomic_write_file(path) as tmp:
        with open(tmp, "w") as fh:
            fh.write(summary_text(rows, notes))


def write_figures(rows: Sequence[Mapping[str, Any]], out: str, robot: Any = None) -> List[str]:
    """optimal_k_s.png and cot_vs_speed.png; ok rows filled, converged rows that are not ok as
    open grey markers (marked as no result), rows that did not converge left out."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from flexspine._atomic import atomic_write_file
    from flexspine.stride.family import k_s_law

    import flexspine

    robot = robot if robot is not None else flexspine.Robot.bqr3()
    speeds = sorted({float(r["speed"]) for r in rows})
    written = []
    style = {"free": ("tab:blue", "o"), "eq21": ("tab:orange", "s"), "rigid": ("tab:gray", "^")}

    def series(problem: str, want_ok: bool) -> Tuple[List[float], List[float], List[float]]:
        sel = sorted((r for r in rows if r["problem"] == problem and bool(r["ok"]) == want_ok
                      and (want_ok or r["converged"]) and math.isfinite(_num(r["value"]))),
                     key=lambda r: float(r["speed"]))
        return [float(r["speed"]) for r in sel], [float(r["value"]) for r in sel], [_num(r["k_s"]) for r in sel]

    # optimal k_s
    fig = Figure(figsize=(6, 4))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    grid = np.linspace(min(speeds + [2.0]) - 0.25, max(speeds + [3.5]) + 0.25, 60)
    ax.semilogy(grid, [k_s_law(robot, float(v)) for v in grid], "-", color="tab:orange", label="eq. 21's law")
    v, _, k = series("free", True)
    if v:
        ax.semilogy(v, k, "o-", color="tab:blue", label="k_s free: least-cost optimum (ok)")
    v, _, k = series("free", False)
    if v:
        ax.semilogy(v, k, "o", mfc="none", color="0.5", label="k_s free: converged, not ok (no result)")
    ax.set_xlabel("average speed [m/s]")
    ax.set_ylabel("passive k_s [N m/rad]")
    ax.set_title("BQR3: the least-cost stride's k_s against speed", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)
    path = os.path.join(out, "optimal_k_s.png")
    with atomic_write_file(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    written.append(path)

    # cost of transport
    fig = Figure(figsize=(6, 4))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for problem in ("free", "eq21", "rigid"):
        colour, marker = style[problem]
        v, c, _ = series(problem, True)
        if v:
            ax.plot(v, c, marker + "-", color=colour, label=LABELS[problem])
        v, c, _ = series(problem, False)
        if v:
            ax.plot(v, c, marker, mfc="none", color=colour, alpha=0.6,
                    label=f"{LABELS[problem]}: converged, not ok (no result)")
    ax.set_xlabel("average speed [m/s]")
    ax.set_ylabel("cost of transport")
    ax.set_title("BQR3: least cost of transport of a periodic stride (one start each)", fontsize=9)
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)
    path = os.path.join(out, "cot_vs_speed.png")
    with atomic_write_file(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    written.append(path)
    return written


# ---------------------------------------------------------------------------- inputs
def load_sources(paths: Sequence[str], speeds: Sequence[float]) -> Tuple[Dict[str, Dict[str, Any]], Dict[str, Any]]:
    """(rows, orbits) keyed ``"speed|problem"``: a pickle's row and orbit, an orbits.json's orbits."""
    from flexspine.stride.family import k_s_law

    import flexspine

    robot = flexspine.Robot.bqr3()
    rows: Dict[str, Dict[str, Any]] = {}
    orbits: Dict[str, Any] = {}
    for path in paths:
        if path.endswith(".json"):
            with open(path) as fh:
                data = json.load(fh)
            for key, d in data.get("orbits", {}).items():
                orbits[key] = orbit_from_json(d)
            continue
        with open(path, "rb") as fh:
            d = pickle.load(fh)   # a file the user names: trusted as their own (like any script input)
        if not isinstance(d, dict) or "optimum_orbit" not in d:
            raise ValueError(f"--from {path!r}: not a pickled optimize_stride summary with 'optimum_orbit'")
        which = {"fixed": "eq21"}.get(str(d.get("which")), str(d.get("which")))
        if which not in PROBLEMS:
            raise ValueError(f"--from {path!r}: 'which' must be fixed/eq21, free or rigid, got {d.get('which')!r}")
        v = _num(d.get("speed", d.get("avg_speed")))
        match = [u for u in speeds if abs(u - v) < 1e-6]
        if not match:
            raise ValueError(f"--from {path!r}: its speed {v} m/s is not one of --speeds {list(speeds)}")
        key = _key(match[0], which)
        rows[key] = row_from_pickle(d, match[0], which, k_s_law(robot, match[0]), os.path.basename(path))
        if d["optimum_orbit"] is not None:
            orbits[key] = d["optimum_orbit"]
    return rows, orbits


def load_resume(folders: Sequence[str]) -> Tuple[Dict[str, Dict[str, Any]], Dict[str, Any]]:
    rows: Dict[str, Dict[str, Any]] = {}
    orbits: Dict[str, Any] = {}
    for folder in folders:
        csv_path, js = os.path.join(folder, "results.csv"), os.path.join(folder, "orbits.json")
        if os.path.isfile(csv_path):
            for r in read_csv(csv_path):
                rows[_key(r["speed"], r["problem"])] = r
        if os.path.isfile(js):
            with open(js) as fh:
                for key, d in json.load(fh).get("orbits", {}).items():
                    orbits[key] = orbit_from_json(d)
    return rows, orbits


# ---------------------------------------------------------------------------- solving
def _moved(robot: Any, speed: float, orbit: Any, design: str, from_speed: float, step: Optional[float] = None,
           k_of: Any = None) -> Any:
    """The neighbour's orbit (at ``from_speed``) moved to ``speed`` by find_periodic_stride (the square
    problem: the back horizontal and front vertical impulses solved for periodicity at the speed),
    in steps of at most ``step`` m/s (default :data:`MOVE_STEP`), each from the last, a failed step
    halved down to :data:`MIN_MOVE_STEP`. A passive spine's k_s follows ``k_of(speed)`` on the way
    (eq. 21's law for the eq. 21 problem), else stays the orbit's own."""
    from flexspine.numerics.periodic import PeriodicOrbitError
    from flexspine.stride.periodic import find_periodic_stride

    h = MOVE_STEP if step is None else float(step)
    accepted = inspect.signature(find_periodic_stride).parameters
    opts = {k: v for k, v in orbit.map_options.items()
            if k in accepted and k not in ("spine", "motor_margin") and v is not None}
    guess: Any = (orbit.state, orbit.params)
    path: List[Tuple[float, Any]] = []          # the periodic orbits the move went through
    u, sign = float(from_speed), (1.0 if speed >= from_speed else -1.0)
    while abs(speed - u) > 1e-12:
        nxt = speed if abs(speed - u) <= h + 1e-12 else u + sign * h
        r = robot
        if design == "passive":
            r = robot.replace(k_s=float(k_of(nxt)) if k_of is not None else float(orbit.k_s))
        try:
            guess = find_periodic_stride(r, float(nxt), spine=design, guess=guess, **opts)
        except (PeriodicOrbitError, ValueError) as exc:
            h *= 0.5
            if h < MIN_MOVE_STEP:
                # the stage backs off from the edge where the move stopped: the last orbit at least
                # BACK_OFF of the way back towards the start (an orbit at the edge has its tangent
                # stencils leave the feasible set), else the last one
                back = [(w, o) for w, o in path if abs(w - from_speed) <= (1.0 - BACK_OFF) * abs(u - from_speed)]
                w, reached = (back[-1] if back else path[-1]) if path else (u, None)
                raise MoveStopped(f"moving the orbit from {from_speed:g} to {speed:g} m/s stopped at "
                                  f"{u:.4g} m/s: {str(exc)[:160]}", reached, w, from_speed) from None
            log(f"  moving to {speed:g} m/s: step to {nxt:.4g} failed, halved to {h:.4g} m/s")
            continue
        u = float(nxt)
        path.append((u, guess))
    return guess


def _plain(orbit: Any) -> Any:
    """A ``StrideOrbit`` without the map option ``force_shape`` where it is the stride map's default:
    ``optimize_stride``'s last-resort orbit search passes the warm start's map options on to
    ``find_periodic_stride``, which does not take that option."""
    from flexspine.optimize.stride import StrideOrbit

    if isinstance(orbit, StrideOrbit) and orbit.map_options.get("force_shape") == "proportional":
        return dataclasses.replace(orbit, map_options={k: v for k, v in orbit.map_options.items()
                                                       if k != "force_shape"})
    return orbit


def _bound(robot: Any, speed: float, k: float) -> Any:
    """The section's stored passive bound at ``speed`` (without the motor-aware swing, which
    StrideProblem does not take), periodic at ``k``."""
    from flexspine.stride.periodic import find_periodic_stride
    from flexspine.stride.state import SectionState, StrideParams
    from flexspine.studies.stride_section import PASSIVE_STARTS

    z, p, _ = PASSIVE_STARTS[speed]
    return find_periodic_stride(robot.replace(k_s=k), speed, spine="passive", lift=0.5,
                                guess=(SectionState.from_vector(z), StrideParams.from_vector(p)))


def candidate_starts(robot: Any, speed: float, problem: str, prev: Optional[float],
                     orbits: Mapping[str, Any]) -> List[Tuple[str, Any]]:
    """The starts of one problem in the order they are tried, as (description, thunk)."""
    from flexspine.stride.family import k_s_law
    from flexspine.studies.stride_section import PASSIVE_STARTS

    design = PROBLEM_DESIGN[problem][0]
    out: List[Tuple[str, Any]] = []
    own = orbits.get(_key(speed, problem))
    if own is not None:
        out.append(("given orbit", lambda: own))
    if problem == "free" and _key(speed, "eq21") in orbits:
        eq = orbits[_key(speed, "eq21")]
        out.append((f"the eq. 21 optimum at {speed:g} m/s", lambda: eq))
    if prev is not None:
        for src in ([problem, "eq21"] if problem == "free" else [problem]):
            nb = orbits.get(_key(prev, src))
            if nb is None:
                continue
            law = (lambda u: k_s_law(robot, u)) if problem == "eq21" else None
            out.append((f"{src} optimum at {prev:g} m/s moved to {speed:g} (find_periodic_stride)",
                        lambda nb=nb, law=law: _moved(robot, speed, nb, design, prev, k_of=law)))
            out.append((f"{src} optimum at {prev:g} m/s", lambda nb=nb: nb))
    if design == "passive" and any(abs(speed - s) < 1e-9 for s in PASSIVE_STARTS):
        s = next(s for s in PASSIVE_STARTS if abs(speed - s) < 1e-9)
        out.append((f"the stored passive bound at {s:g} m/s (lift 0.5)", lambda: _bound(robot, s, k_s_law(robot, s))))
    if design == "rigid":
        out.append(("the rigid orbit (warm_start_orbit)", lambda: None))
    return out


class MoveStopped(ValueError):
    """The move of an orbit to a new speed stopped short: ``orbit`` is periodic at ``speed``
    (reached from ``from_speed``), or None when not one step succeeded."""

    def __init__(self, message: str, orbit: Any, speed: float, from_speed: float) -> None:
        super().__init__(message)
        self.orbit, self.speed, self.from_speed = orbit, float(speed), float(from_speed)


def optimise(robot: Any, speed: float, problem: str, orbit: Any, settings: Settings, label: str,
             orbits: Dict[str, Any]) -> Tuple[Dict[str, Any], Any]:
    """``optimize_stride`` of one problem at one speed from ``orbit``: its row and its optimum's
    orbit (None when it did not converge; else stored in ``orbits``). PeriodicOrbitError and
    ValueError (no orbit at the warm start's parameters) pass through."""
    import flexspine
    from flexspine.stride.family import k_s_law

    design, mode = PROBLEM_DESIGN[problem]
    k_law = k_s_law(robot, speed)
    t0 = time.time()
    log(f"{speed:g} m/s {problem}: optimising from {label}")
    kw: Dict[str, Any] = {"k_s": k_law} if mode == "eq21" else {}
    r = flexspine.optimize_stride(robot, speed, design=design, orbit=_plain(orbit), starts=settings.starts,
                                  max_iter=settings.max_iter, restarts=settings.restarts, **kw)
    row = row_from_result(speed, problem, r, k_law, time.time() - t0,
                          f"{label} ({settings.starts} start{'s' if settings.starts > 1 else ''})")
    opt = r.detail.get("optimum_orbit")
    if opt is not None:
        orbits[_key(speed, problem)] = opt
        try:
            row["binding"] = binding_rows(robot, speed, opt, problem)
        except Exception as exc:     # noqa: BLE001  a report column: say why it is missing
            row["binding"] = f"(not evaluated: {str(exc)[:60]})"
    log(f"{speed:g} m/s {problem}: {r.status}, ok {r.ok}, CoT {row['value']:.5g}, KKT {row['kkt']:.2g}, "
        f"k_s {row['k_s']:.4g}, {row['seconds']:.0f} s")
    return row, opt


def solve(robot: Any, speed: float, problem: str, prev: Optional[float], orbits: Dict[str, Any],
          settings: Settings, on_row: Any = None) -> List[Dict[str, Any]]:
    """One problem at one speed: the first start that gives an orbit, optimised. Where moving the
    neighbour's optimum to the speed stops short (:class:`MoveStopped`), the problem is optimised
    at the speed reached (a stage of the continuation, its own row) and the move goes on from that
    optimum, at most :data:`MAX_STAGES` times. Returns the stages' rows and, last, the speed's row
    (the optima's orbits stored in ``orbits``; ``on_row(row)`` is called with each stage's row)."""
    from flexspine.numerics.periodic import PeriodicOrbitError
    from flexspine.stride.family import k_s_law

    design, mode = PROBLEM_DESIGN[problem]
    law = (lambda u: k_s_law(robot, u)) if mode == "eq21" else None
    tried: List[str] = []
    out: List[Dict[str, Any]] = []
    for label, make in candidate_starts(robot, speed, problem, prev, orbits):
        try:
            try:
                orbit = make()
            except MoveStopped as stop:
                cur: Optional[MoveStopped] = stop
                stages = 0
                while cur is not None:
                    if cur.orbit is None or abs(cur.speed - cur.from_speed) < MIN_STAGE or stages >= MAX_STAGES:
                        raise cur from None
                    stages += 1
                    mid = round(cur.speed, 4)
                    row, opt = optimise(robot, mid, problem, cur.orbit, settings,
                                        f"continuation stage {stages} ({label}, moved to {mid:g} m/s)", orbits)
                    out.append(row)
                    if on_row is not None:
                        on_row(row)            # a stage's row is written at once
                    if opt is None:
                        raise MoveStopped(f"the stage at {mid:g} m/s did not converge ({row['status']})", None,
                                          mid, mid) from None
                    try:
                        orbit = _moved(robot, speed, opt, design, mid, k_of=law)
                        label = f"{label}, via the stage optima at {mid:g} m/s"
                        cur = None
                    except MoveStopped as again:
                        cur = again
            row, _ = optimise(robot, speed, problem, orbit, settings, "; ".join(tried + [label]), orbits)
            return out + [row]
        except (PeriodicOrbitError, ValueError) as exc:
            tried.append(f"{label}: {str(exc)[:100]}")
            log(f"{speed:g} m/s {problem}: start '{label}' failed: {str(exc)[:160]}")
    row = empty_row(speed, problem)
    row.update(k_s_law=k_s_law(robot, speed), status="no start", reason="; ".join(tried) or "no start for this problem",
               start="; ".join(tried))
    return out + [row]


def run(settings: Settings) -> List[Dict[str, Any]]:
    import flexspine
    from flexspine.studies.stride_section import PASSIVE_STARTS

    robot = flexspine.Robot.bqr3()
    os.makedirs(settings.out, exist_ok=True)
    rows, orbits = load_resume(settings.resume)
    lo, hi = min(settings.speeds) - 1e-9, max(settings.speeds) + 1e-9      # stages between the speeds are kept
    rows = {k: r for k, r in rows.items() if lo <= float(r["speed"]) <= hi
            and not (settings.retry and not r["converged"] and r["problem"] in settings.problems)}
    src_rows, src_orbits = load_sources(settings.sources, settings.speeds)
    rows.update(src_rows)
    orbits.update(src_orbits)
    notes = [f"reused from {os.path.basename(p)}" for p in settings.sources] + list(settings.notes)
    known = set(PASSIVE_STARTS) | {float(k.split("|")[0]) for k in orbits}
    if settings.problems == ["rigid"]:
        known |= set(settings.speeds)
    anchor = choose_anchor(settings.speeds, known)
    order = continuation_order(settings.speeds, anchor)
    log(f"continuation: {', '.join(f'{v:g}' + ('' if p is None else f' (from {p:g})') for v, p in order)}")

    def flush() -> None:
        table = sorted(rows.values(), key=lambda r: (float(r["speed"]), PROBLEMS.index(r["problem"])))
        write_csv(table, os.path.join(settings.out, "results.csv"))
        write_json({"orbits": {k: orbit_to_json(o) for k, o in orbits.items() if k in rows}},
                   os.path.join(settings.out, "orbits.json"))
        write_summary(table, os.path.join(settings.out, "summary.md"), notes)
        write_figures(table, settings.out, robot)

    for key, row in src_rows.items():
        if key in orbits and not row.get("binding"):
            try:
                row["binding"] = binding_rows(robot, float(row["speed"]), orbits[key], row["problem"])
            except Exception as exc:     # noqa: BLE001  a report column: say why it is missing
                row["binding"] = f"(not evaluated: {str(exc)[:60]})"
    for v, prev in order:
        for problem in settings.problems:
            key = _key(v, problem)
            if key in rows:
                log(f"{v:g} m/s {problem}: taken from {rows[key].get('start') or 'an earlier run'}")
                continue
            if settings.no_solve:
                row = empty_row(v, problem)
                row.update(status="not run", reason="not run (--no-solve)")
                rows[key] = row
                continue

            def stage(row: Dict[str, Any]) -> None:
                rows[_key(row["speed"], row["problem"])] = row
                flush()

            for row in solve(robot, v, problem, prev, orbits, settings, on_row=stage):
                rows[_key(row["speed"], row["problem"])] = row
            flush()
    flush()
    return sorted(rows.values(), key=lambda r: (float(r["speed"]), PROBLEMS.index(r["problem"])))


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = build_parser()
    ns = parser.parse_args(argv)
    try:
        settings = check_args(ns)
    except ValueError as exc:
        parser.error(str(exc))
    rows = run(settings)
    log(f"wrote {settings.out}: {sum(bool(r['ok']) for r in rows)} of {len(rows)} rows ok")
    return 0


if __name__ == "__main__":
    sys.exit(main())
