"""The paper's flight-phase experiment (section 4): Table 5 x (rigid + six spine angles), both methods.

``experiment(cases=..., spine_angles=...)`` runs, per case, the rigid trunk and each start
spine angle by the paper's method and by the full model (``flexible.flexible_flight``),
the full-model simulations in a thread pool.  The result saves to NPZ and to a tidy CSV
(one row per case, trunk, method, phase and time step) that ``pandas.read_csv`` opens.

The rigid trunk's full-model simulation is also run with the other inverse-dynamics
variant (``compare_variants=True``, four extra take-offs) so that the report can set the
"fourier" and "newton" feed-forwards side by side (MODEL.md section 7).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np

from .coordinates import rigid_coordinates
from .energy import cumulative_integral
from .gait import gait_laws
from .rigid import rigid_flight
from .table5 import SPINE_ANGLES, table5
from .torques import rigid_torques
from .flexible import (DEFAULT_DT, FlexibleFlightResult, MethodResult, _assemble,
                       normalize_spine_angle, paper_rigid)
from .fullmodel import (DEFAULT_STABILIZATION, SPINE_MODES, TORQUE_VARIANTS, stage_times, FullModelResult, check_dt, loaded_friction_ratio, peak_friction_ratio,
                        run_full_models, takeoff_plan)

__all__ = ["ExperimentResult", "experiment", "TIDY_COLUMNS", "Progress"]

Progress = Callable[[int, int, str], None]

#: Columns of the tidy table, in order.  Text columns first; every other column is numeric
#: (NaN where a quantity does not exist for that method, e.g. toe heights in the paper's method).
TIDY_COLUMNS = (
    "case", "speed", "trunk", "spine_angle_deg", "method", "phase", "spine_mode", "torque_variant",
    "t", "x", "y", "vx", "vy", "phi_B", "phi_F", "omega_B", "spine_angle",
    "lambda_x", "lambda_y", "lambda_x_norm", "lambda_y_norm",
    "E_translational", "E_rotational", "E_gravity", "E_spring", "E_total",
    "W_torques", "W_constraints", "W_ground", "E_residual",
    "spine_torque", "toe_height_FL", "toe_height_FR", "toe_height_BL", "toe_height_BR", "front_toe_below",
)
_TEXT = ("trunk", "method", "phase", "spine_mode", "torque_variant")


def _trunk_label(phi: Optional[float]) -> str:
    return "rigid" if phi is None else "flexible"


@dataclass(frozen=True)
class ExperimentResult:
    """All runs of an experiment.

    ``runs``: FlexibleFlightResult per (case, trunk), cases in the given order, the rigid
    trunk first in each case.  ``variant_baselines[case.index][variant]``: the rigid
    trunk's FullModelResult per torque variant (both when compare_variants).  ``timings``
    [s]: "simulations" (wall time of the full-model simulations) and "total".
    """

    runs: Tuple[FlexibleFlightResult, ...]
    cases: Tuple[Any, ...]
    spine_angles: Tuple[float, ...]
    dt: float
    spine: str
    torques: str
    variant_baselines: Dict[int, Dict[str, FullModelResult]]
    timings: Dict[str, float]

    # ---------------------------------------------------------------- lookup
    def run(self, case_index: int, phi_s0: Any = None) -> FlexibleFlightResult:
        """The run of Table 5 case ``case_index`` (1-based) with ``phi_s0`` [rad] (None = rigid)."""
        phi = normalize_spine_angle(phi_s0)
        for r in self.runs:
            if r.case.index != case_index:
                continue
            if phi is None and r.phi_s0 is None:
                return r
            if phi is not None and r.phi_s0 is not None and abs(r.phi_s0 - phi) < 1e-12:
                return r
        raise KeyError(f"no run for case {case_index} and phi_s0 {phi_s0!r}")

    def case_runs(self, case_index: int) -> List[FlexibleFlightResult]:
        return [r for r in self.runs if r.case.index == case_index]

    # ---------------------------------------------------------------- comparisons
    def lambda_rigid_comparison(self) -> List[Dict[str, float]]:
        """Per case: the rigid-trunk simulation's lambda_flex against the Fourier lambda_rigid.

        Differences in units of the trunk's weight m0 g (max over the take-off) and impulses [N s].
        """
        rows = []
        for case in self.cases:
            r = self.run(case.index, None)
            rf = r.rigid
            to = r.full.takeoff
            t = np.asarray(to.t, dtype=float)
            fourier = np.column_stack([np.asarray(rf.fit_x(t), dtype=float), np.asarray(rf.fit_y(t), dtype=float)])
            sim = np.asarray(to.force, dtype=float)
            robot = rf.robot
            w = float(robot.m0) * float(robot.g)
            diff = sim - fourier
            rows.append({
                "case": case.index, "speed": float(case.v_STx),
                "max_dx_norm": float(np.max(np.abs(diff[:, 0])) / w),
                "max_dy_norm": float(np.max(np.abs(diff[:, 1])) / w),
                "impulse_x_fourier": float(cumulative_integral(t, fourier[:, 0])[-1]),
                "impulse_x_sim": float(cumulative_integral(t, sim[:, 0])[-1]),
                "impulse_y_fourier": float(cumulative_integral(t, fourier[:, 1])[-1]),
                "impulse_y_sim": float(cumulative_integral(t, sim[:, 1])[-1]),
                "friction_fourier": peak_friction_ratio(fourier)[0],
                "friction_sim": peak_friction_ratio(sim)[0],
                "friction_fourier_loaded": loaded_friction_ratio(fourier),
                "friction_sim_loaded": loaded_friction_ratio(sim),
            })
        return rows

    def paper_baselines(self) -> List[Dict[str, Any]]:
        """Per case: the paper's method for the rigid trunk two ways -- the rigid plan (Fourier force,
        what the paper compares against) and eq. 24-26 at phi_s0 = 0 with the rigid-trunk simulation's
        force (``flexible.paper_baseline``) -- and the flexible runs' range."""
        from .flexible import paper_baseline

        keys = ("y_LO", "v_LOx", "v_LOy", "apex_height", "flight_distance")
        rows = []
        for case in self.cases:
            rigid = self.run(case.index, None)
            base = paper_baseline(rigid).summary
            flex = [r.paper.summary for r in self.case_runs(case.index) if r.phi_s0 is not None]
            row: Dict[str, Any] = {"case": case.index, "speed": float(case.v_STx)}
            for k in keys:
                row[f"plan_{k}"] = float(rigid.paper.summary[k])
                row[f"baseline_{k}"] = float(base[k])
                row[f"flex_min_{k}"] = float(min(s[k] for s in flex)) if flex else float("nan")
                row[f"flex_max_{k}"] = float(max(s[k] for s in flex)) if flex else float("nan")
            rows.append(row)
        return rows

    def variant_comparison(self) -> List[Dict[str, Any]]:
        """Per case and torque variant: the rigid trunk's full-model lift-off against the plan."""
        rows = []
        for case in self.cases:
            r = self.run(case.index, None)
            plan_v = np.asarray(r.rigid.v_LO, dtype=float)
            for variant, res in sorted(self.variant_baselines.get(case.index, {}).items()):
                v = np.asarray(res.liftoff_com_vel, dtype=float)
                rows.append({
                    "case": case.index, "speed": float(case.v_STx), "variant": variant,
                    "plan_v_LOx": float(plan_v[0]), "plan_v_LOy": float(plan_v[1]),
                    "v_LOx": float(v[0]), "v_LOy": float(v[1]),
                    "v_LO_error": float(np.linalg.norm(v - plan_v)),
                    "y_LO": float(res.takeoff.com[-1, 1]),
                    "flight_duration": float(res.flight.t[-1] - res.flight.t[0]),
                    "flight_end": res.flight_end,
                    "friction_ratio": float(res.friction_ratio),
                    "friction_ratio_loaded": loaded_friction_ratio(res.takeoff.force),
                    "impact_energy_loss": float(res.impact_energy_loss),
                })
        return rows

    # ---------------------------------------------------------------- tidy table
    def _blocks(self) -> Iterable[Tuple[Dict[str, str], Dict[str, np.ndarray]]]:
        for r in self.runs:
            robot = r.rigid.robot
            w = float(robot.m0) * float(robot.g)
            for m in r.methods():
                for phase_name in ("takeoff", "flight"):
                    ph = getattr(m, phase_name)
                    n = len(ph.t)
                    nan = np.full(n, np.nan)
                    cols: Dict[str, np.ndarray] = {
                        "case": np.full(n, float(r.case.index)), "speed": np.full(n, float(r.case.v_STx)),
                        "spine_angle_deg": np.full(n, r.spine_angle_deg),
                        "t": ph.t, "x": ph.com[:, 0], "y": ph.com[:, 1], "vx": ph.com_vel[:, 0], "vy": ph.com_vel[:, 1],
                        "phi_B": ph.phi_B, "phi_F": ph.phi_F, "omega_B": ph.omega_B,
                        "spine_angle": np.asarray(ph.spine_angle if m.method == "paper" else ph.q[:, 3]),
                        "lambda_x": ph.force[:, 0], "lambda_y": ph.force[:, 1],
                        "lambda_x_norm": ph.force[:, 0] / w, "lambda_y_norm": ph.force[:, 1] / w,
                    }
                    cols.update(ph.energy.as_columns())
                    if m.method == "full":
                        cols["spine_torque"] = ph.spine_torque
                        for k, name in enumerate(("FL", "FR", "BL", "BR")):
                            cols[f"toe_height_{name}"] = ph.toe_height[:, k]
                        cols["front_toe_below"] = (ph.toe_height[:, :2].min(axis=1) < 0.0).astype(float)
                    else:
                        for key in ("spine_torque", "toe_height_FL", "toe_height_FR", "toe_height_BL",
                                    "toe_height_BR", "front_toe_below"):
                            cols[key] = nan
                    text = {"trunk": _trunk_label(r.phi_s0), "method": "paper_method" if m.method == "paper" else "full_model",
                            "phase": phase_name, "spine_mode": r.spine if r.phi_s0 is not None else "locked",
                            "torque_variant": r.torques}
                    yield text, cols

    def tidy(self) -> Dict[str, np.ndarray]:
        """The tidy table as a dict of columns (TIDY_COLUMNS), numpy arrays of equal length."""
        parts: Dict[str, List[np.ndarray]] = {c: [] for c in TIDY_COLUMNS}
        for text, cols in self._blocks():
            n = len(cols["t"])
            for c in TIDY_COLUMNS:
                if c in _TEXT:
                    parts[c].append(np.full(n, text[c], dtype=object))
                else:
                    parts[c].append(np.asarray(cols[c], dtype=float))
        return {c: np.concatenate(v) if v else np.array([]) for c, v in parts.items()}

    def save_csv(self, path: str) -> str:
        """Write the tidy table to ``path`` (CSV, header TIDY_COLUMNS, NaN as 'nan'); return path."""
        numeric = [c for c in TIDY_COLUMNS if c not in _TEXT]
        with open(path, "w", newline="") as fh:
            fh.write(",".join(TIDY_COLUMNS) + "\n")
            for text, cols in self._blocks():
                arr = np.column_stack([np.asarray(cols[c], dtype=float) for c in numeric])
                # text columns are constant within a block: embed them in the row format
                fmt_parts = []
                for c in TIDY_COLUMNS:
                    fmt_parts.append(text[c].replace("%", "%%") if c in _TEXT else "%.10g")
                np.savetxt(fh, arr, fmt=",".join(fmt_parts), delimiter=",")
        return path

    def save_npz(self, path: str) -> str:
        """Write every run's arrays and the summaries to ``path`` (compressed NPZ); return path.

        Keys ``c{case}_{trunk}_{method}_{phase}_{field}`` with trunk ``rigid`` or
        ``s{deg}`` (e.g. ``c1_s-15_full_takeoff_q``); ``summary_json`` holds the summaries and
        settings as JSON.
        """
        data: Dict[str, np.ndarray] = {}
        for r in self.runs:
            trunk = "rigid" if r.phi_s0 is None else f"s{r.spine_angle_deg:g}"
            for m in r.methods():
                for phase_name in ("takeoff", "flight"):
                    ph = getattr(m, phase_name)
                    key = f"c{r.case.index}_{trunk}_{m.method}_{phase_name}"
                    fields = ["t", "com", "com_vel", "phi_B", "phi_F", "omega_B", "force"]
                    if m.method == "full":
                        fields += ["q", "qd", "qdd", "u", "toe_forces", "toe_height", "spine_torque", "multipliers"]
                    else:
                        fields += ["spine_angle", "spine_rate"]
                    for f in fields:
                        data[f"{key}_{f}"] = np.asarray(getattr(ph, f))
                    for name, col in ph.energy.as_columns().items():
                        data[f"{key}_{name}"] = np.asarray(col)
        data["summary_json"] = np.array(json.dumps(self.summary_dict(), default=_json_default))
        np.savez_compressed(path, **data)  # type: ignore[arg-type]
        return path

    def summary_rows(self) -> List[Dict[str, Any]]:
        """One dict per (case, trunk, method) with the report's scalars."""
        rows = []
        for r in self.runs:
            for m in r.methods():
                row = {"case": r.case.index, "speed": float(r.case.v_STx), "trunk": r.trunk,
                       "spine_angle_deg": r.spine_angle_deg, "method": m.method, "label": m.label,
                       "k_s": r.k_s, "spine_mode": r.spine if r.phi_s0 is not None else "locked",
                       "torque_variant": r.torques}
                row.update(m.summary)
                rows.append(row)
        return rows

    def summary_dict(self) -> Dict[str, Any]:
        return {
            "settings": {"dt": self.dt, "spine": self.spine, "torques": self.torques,
                         "cases": [int(c.index) for c in self.cases],
                         "speeds": [float(c.v_STx) for c in self.cases],
                         "spine_angles_deg": [math.degrees(a) for a in self.spine_angles]},
            "timings": self.timings,
            "rows": self.summary_rows(),
            "lambda_rigid_comparison": self.lambda_rigid_comparison(),
            "paper_baselines": self.paper_baselines() if any(r.phi_s0 is None for r in self.runs) else [],
            "variant_comparison": self.variant_comparison(),
        }


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, np.bool_):
        return bool(obj)
    raise TypeError(f"not JSON serialisable: {type(obj)}")


def experiment(cases: Optional[Sequence[Any]] = None, spine_angles: Optional[Sequence[float]] = None,
               dt: float = DEFAULT_DT, *, spine: str = "prescribed", torques: str = "fourier", robot: Any = None,
               knee: str = "forward", flight_cap: float = 1.0, include_rigid: bool = True,
               compare_variants: bool = True, workers: Optional[int] = None,
               stabilization: float = DEFAULT_STABILIZATION,
               progress: Optional[Progress] = None) -> ExperimentResult:
    """Run the section-4 experiment.

    ``cases`` Table5Case sequence (default ``table5()``); ``spine_angles`` start spine
    angles [rad] (default ``SPINE_ANGLES``, -5 ... -55 deg), each in (-pi/2, pi/2); the rigid
    trunk is added first per case unless ``include_rigid=False``.  ``dt`` [s] RK4 step (at
    least 50 steps per take-off of every case).  ``spine``/``torques`` as in
    ``flexible_flight``.  ``workers`` threads for the simulations (default: CPU count).
    ``progress(done, total, label)`` is called as each simulation finishes and each run is
    assembled (total = simulations + runs).
    All input is checked before any simulation starts.
    """
    from flexspine import Robot

    t_start = time.perf_counter()
    if spine not in SPINE_MODES:
        raise ValueError(f"spine must be one of {SPINE_MODES}, got {spine!r}")
    if torques not in TORQUE_VARIANTS:
        raise ValueError(f"torques must be one of {TORQUE_VARIANTS}, got {torques!r}")
    cases = tuple(table5() if cases is None else cases)
    if not cases:
        raise ValueError("cases must hold at least one Table 5 case")
    angles_in = tuple(SPINE_ANGLES if spine_angles is None else spine_angles)
    checked = [normalize_spine_angle(a) for a in angles_in]
    angles: Tuple[float, ...] = tuple(a for a in checked if a is not None)
    if len(angles) != len(checked):
        raise ValueError("spine_angles must be angles in radians; the rigid trunk is added by include_rigid=True")
    trunks: List[Optional[float]] = [None] if include_rigid else []
    trunks += list(angles)
    if not trunks:
        raise ValueError("nothing to run: no spine angles and include_rigid=False")
    if robot is None:
        robot = Robot.bqr3()
    # validate every case and dt before any work
    laws = [gait_laws(c.v_STx) for c in cases]
    for c, g in zip(cases, laws):
        check_dt(dt, float(g.beta) / float(g.f), name=f"dt (case {c.index}, v_STx = {c.v_STx:g} m/s)")
    if not (math.isfinite(flight_cap) and flight_cap > 0.0):
        raise ValueError(f"flight_cap must be a finite time > 0 s, got {flight_cap!r}")

    # per case: the rigid plan, its torques (both variants if compared) and the plans of every run
    rigids = [rigid_flight(c, robot=robot) for c in cases]
    plans = []
    keys = []           # (case position, phi or None, variant)
    other = [v for v in TORQUE_VARIANTS if v != torques]
    tq_cache: Dict[Tuple[int, str], Any] = {}
    for i, rf in enumerate(rigids):
        variants = [torques] + (other if (compare_variants and include_rigid) else [])
        for v in variants:
            tq_cache[(i, v)] = rigid_torques(rf, variant=v, t=stage_times(float(rf.T_TO), dt), knee=knee)
        for phi in trunks:
            plans.append(takeoff_plan(rf, phi, dt=dt, spine=spine, torques=torques, robot=robot, knee=knee,
                                      rigid_torques_result=tq_cache[(i, torques)]))
            keys.append((i, phi, torques))
        if compare_variants and include_rigid:
            for v in other:
                plans.append(takeoff_plan(rf, None, dt=dt, spine=spine, torques=v, robot=robot, knee=knee,
                                          rigid_torques_result=tq_cache[(i, v)]))
                keys.append((i, None, v))
    y_la = [float(cases[i].y_LA) for i, _, _ in keys]

    n_runs = sum(1 for k in keys if k[2] == torques)
    total = len(plans) + n_runs

    def _sim_progress(done: int, _total: int) -> None:
        if progress is not None:
            progress(done, total, f"simulated {done}/{len(plans)} take-offs and flights")

    t_sim = time.perf_counter()
    fulls = run_full_models(plans, flight_cap=flight_cap, y_LA=y_la, workers=workers, stabilization=stabilization,
                            progress=_sim_progress)
    sim_time = time.perf_counter() - t_sim

    runs: List[FlexibleFlightResult] = []
    baselines: Dict[int, Dict[str, FullModelResult]] = {}
    grid_cache: Dict[int, Tuple[Any, Any]] = {}
    paper_rigid_cache: Dict[int, MethodResult] = {}
    for (i, phi, v), full in zip(keys, fulls):
        case = cases[i]
        baselines.setdefault(case.index, {})
        if phi is None:
            baselines[case.index][v] = full
        if v != torques:
            continue
        rf = rigids[i]
        if phi is not None and i not in grid_cache:
            t = np.asarray(full.takeoff.t, dtype=float)
            grid_cache[i] = (rigid_coordinates(rf, t=t, knee=knee),
                             rigid_torques(rf, variant=torques, t=t, knee=knee))
        if phi is None and i not in paper_rigid_cache:
            paper_rigid_cache[i] = paper_rigid(rf, torques=torques, robot=robot)
        rg, tg = grid_cache.get(i, (None, None))
        if rg is not None and len(rg.t) != len(full.takeoff.t):
            rg, tg = None, None
        runs.append(_assemble(rf, phi, full, dt=dt, robot=robot, rigid_grid=rg, torque_grid=tg,
                              paper_rigid_result=paper_rigid_cache.get(i), knee=knee))
        if progress is not None:
            progress(len(plans) + len(runs), total, f"case {case.index} ({case.v_STx:g} m/s), {runs[-1].trunk}")
    timings = {"simulations": sim_time, "total": time.perf_counter() - t_start}
    return ExperimentResult(runs=tuple(runs), cases=cases, spine_angles=angles, dt=dt, spine=spine,
                            torques=torques, variant_baselines=baselines, timings=timings)
