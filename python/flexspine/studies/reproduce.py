"""The paper's flight-phase experiment (section 4): Table 5 x (rigid + six spine angles), both methods.

``experiment(cases=..., spine_angles=...)`` runs, per case, the rigid trunk and each start
spine angle by the paper's method and by the full model (``flexible.flexible_flight``),
the full-model simulations in a thread pool.  The result saves to a compressed NPZ of grouped
arrays (one block per case, trunk, method and phase over one sample axis; :func:`npz_block`
reads one back) and to a tidy CSV (one row per case, trunk, method, phase and time step) that
``pandas.read_csv`` opens; both name their columns as the sweep's dataset does (``speed``,
``phi_s0`` [deg], ``trunk``, ``method``, ``spine``, ``torques``).  Layout and units:
docs/outputs.md.

The rigid trunk's full-model simulation is also run with the other inverse-dynamics
variant (``compare_variants=True``, four extra take-offs) so that the report can set the
"fourier" and "newton" feed-forwards side by side (docs/model.md section 7).

The third method (``consistent=True``, docs/model.md section 8, :mod:`flexspine.studies.consistent`):
every trunk planned for the whole robot and tracked to the same lift-off velocity ("same CoM
plan"), and the rigid trunk's consistent feed-forward applied to every flexed trunk, spine on
eq. 22 and passive ("same leg torques").

Friction: every method's ``friction_ratio`` ("mu needed") is the supremum of |lambda_x| /
lambda_y over the loaded stance, located between samples -- exactly for the analytic forces
(the rigid plan's Fourier fits, the consistent plans), by refining the best sample for the
simulated ones -- and ``friction_ratio_high`` the same over lambda_y >= half its peak
(:mod:`flexspine.takeoff.forces`).

Feasibility: every method's result of every case and trunk carries a verdict in its summary
(``feasible``, ``infeasible_reason``; the model's validity and the robot's limits,
:mod:`flexspine.studies.verdicts`, docs/model.md section 10), and ``friction_bounded`` /
``friction_note``: whether "mu needed" is finite and step-independent. The verdict is a
column of the tidy table and of the NPZ's block index.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np

from ..paper.coordinates import rigid_coordinates
from ..numerics.integrals import cumulative_integral
from ..gait import gait_laws
from ..paper.rigid import rigid_flight
from .._legs import KNEE_BRANCHES as KNEES
from ..paper.table5 import SPINE_ANGLES, Table5Case, table5
from ..paper.torques import rigid_torques
from ..paper.flexible import (DEFAULT_DT, FlexibleFlightResult, MethodResult, _assemble,
                       normalize_spine_angle, paper_rigid)
from ..ground import front_toe_below
from ..paper.fullmodel import DEFAULT_STABILIZATION, SPINE_MODES, TORQUE_VARIANTS, stage_times, FullModelResult, check_dt, loaded_friction_ratio, run_full_models, takeoff_plan
from ..takeoff.forces import FORCE_SHAPES, friction_demand, sampled_friction_demand
from .consistent import DEFAULT_FORCE_SHAPE, consistent_findings, consistent_methods, rigid_consistent_plan
from .verdicts import friction_bound, full_reasons


__all__ = ["ExperimentResult", "experiment", "case_labels", "check_workers", "npz_block", "TIDY_COLUMNS", "NPZ_FORMAT",
           "Progress", "MAX_WORKERS"]

Progress = Callable[[int, int, str], None]

#: Columns of the tidy table, in order.  ``case`` is the Table 5 index, ``case_label`` tells apart
#: cases that share it (:func:`case_labels`).  The case columns carry the names of the sweep's
#: dataset (:data:`flexspine.sweep.store.ID_COLUMNS`): ``speed`` [m/s], ``phi_s0`` [deg] (0 for the
#: rigid trunk), ``trunk`` (rigid / flexible), ``method`` (paper, full, consistent_*), ``spine``
#: (locked / prescribed / passive) and ``torques`` (fourier / newton / consistent).  Every other
#: column is numeric (NaN where a quantity does not exist for that method, e.g. toe heights in the
#: paper's method); units in docs/outputs.md.  ``feasible`` / ``infeasible_reason`` are the run's verdict
#: (:mod:`flexspine.studies.verdicts`, the sweep's names): the same on every row of a case, trunk and method.
TIDY_COLUMNS = (
    "case", "case_label", "speed", "trunk", "phi_s0", "method", "phase", "spine", "torques",
    "feasible", "infeasible_reason",
    "t", "x", "y", "vx", "vy", "phi_B", "phi_F", "omega_B", "spine_angle",
    "lambda_x", "lambda_y", "lambda_x_norm", "lambda_y_norm",
    "E_translational", "E_rotational", "E_gravity", "E_spring", "E_total",
    "W_torques", "W_constraints", "W_ground", "W_impacts", "E_residual",
    "spine_torque", "toe_height_FL", "toe_height_FR", "toe_height_BL", "toe_height_BR", "front_toe_below",
)
_TEXT = ("case_label", "trunk", "method", "phase", "spine", "torques", "feasible", "infeasible_reason")

#: Name and version of the NPZ layout of :meth:`ExperimentResult.save_npz` (its ``format`` key).
NPZ_FORMAT = "flexspine-results 2"
#: The block index of the NPZ (``block_<name>``): name -> dtype.
_NPZ_INDEX: Dict[str, Any] = {"case": np.int64, "case_label": str, "speed": float, "trunk": str, "phi_s0": float,
                              "method": str, "phase": str, "spine": str, "torques": str, "feasible": bool,
                              "infeasible_reason": str}
#: Sample fields of the paper's method and of the simulated methods (then the energy columns).
_NPZ_PAPER_FIELDS = ("t", "com", "com_vel", "phi_B", "phi_F", "omega_B", "force", "spine_angle", "spine_rate")
_NPZ_MODEL_FIELDS = ("t", "com", "com_vel", "phi_B", "phi_F", "omega_B", "force", "q", "qd", "qdd", "u",
                     "toe_forces", "toe_height", "spine_torque", "multipliers")


def npz_block(data: Any, *, case: Any, phi_s0: float, method: str, phase: str) -> Dict[str, np.ndarray]:
    """One block of a results NPZ (:meth:`ExperimentResult.save_npz`): the fields of one case,
    trunk, method and phase, as they were before they were stacked.

    Parameters
    ----------
    data : mapping
        The opened file (``numpy.load(path)``) or :meth:`ExperimentResult.npz_arrays`.
    case : str or int
        The case label ("1", or "4b" where cases share an index).
    phi_s0 : float
        Start spine angle [deg]; 0 for the rigid trunk.
    method : str
        "paper", "full", "consistent_same_com", ...
    phase : {"takeoff", "flight"}

    Returns
    -------
    dict of str to numpy.ndarray
        The block's fields (only those its method has; ``multipliers`` at the block's own width).

    Raises
    ------
    ValueError
        If ``data`` is not of the layout :data:`NPZ_FORMAT`.
    KeyError
        If no block matches (the message lists what there is).

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> ex = experiment([table5()[0]], [math.radians(-20)], dt=1e-3, workers=1, consistent=False, compare_variants=False)
    >>> block = npz_block(ex.npz_arrays(), case=1, phi_s0=0, method="paper", phase="flight")
    >>> bool(np.array_equal(block["com"], ex.run(1).paper.flight.com)), "q" in block
    (True, False)
    """
    fmt = str(data["format"]) if "format" in data else None
    if fmt != NPZ_FORMAT:
        raise ValueError(f"data is not a results file of layout {NPZ_FORMAT!r} (its format: {fmt!r})")
    label = str(case)
    hits = np.flatnonzero((data["block_case_label"] == label) & (np.abs(data["block_phi_s0"] - float(phi_s0)) < 1e-9)
                          & (data["block_method"] == method) & (data["block_phase"] == phase))
    if len(hits) != 1:
        have = sorted({(str(c), float(p)) for c, p in zip(data["block_case_label"], data["block_phi_s0"])})
        raise KeyError(f"no block for case {label!r}, phi_s0 {phi_s0!r} deg, method {method!r}, phase {phase!r}; "
                       f"the file has (case, phi_s0) {have} and methods {sorted(set(map(str, data['block_method'])))}")
    b = int(hits[0])
    rows = slice(int(data["block_start"][b]), int(data["block_stop"][b]))
    out: Dict[str, np.ndarray] = {}
    for f, has in zip(data["fields"], data["block_fields"][b]):
        if not has:
            continue
        f = str(f)
        a = data[f][rows]
        if f"block_width_{f}" in data:
            a = a[:, :int(data[f"block_width_{f}"][b])]
        out[f] = a
    return out


def _trunk_label(phi: Optional[float]) -> str:
    return "rigid" if phi is None else "flexible"


def _phi_s0_deg(run: FlexibleFlightResult) -> float:
    """The run's start spine angle [deg] as the sweep's ``phi_s0`` column gives it: 0 for the rigid trunk."""
    return 0.0 if run.phi_s0 is None else float(run.spine_angle_deg)


def case_labels(cases: Sequence[Any]) -> Dict[Any, str]:
    """A short unique label per case: its ``index`` ("1") where no other case shares it, else
    the index and a letter in the given order ("1a", "1b", ...).

    Cases are keyed by value (a :class:`~flexspine.paper.table5.Table5Case` is a frozen,
    hashable dataclass), so a copy made with ``dataclasses.replace`` that keeps the index
    but changes a field is a case of its own.

    Parameters
    ----------
    cases : sequence of Table5Case
        The cases, in order.

    Returns
    -------
    dict
        ``{case: label}``, in the order of ``cases``.

    Examples
    --------
    >>> import dataclasses
    >>> from flexspine.paper import table5
    >>> one, two = table5()[0], table5()[1]
    >>> list(case_labels([one, dataclasses.replace(one, h=0.2), two]).values())
    ['1a', '1b', '2']
    """
    counts: Dict[int, int] = {}
    for c in cases:
        counts[c.index] = counts.get(c.index, 0) + 1
    seen: Dict[int, int] = {}
    labels: Dict[Any, str] = {}
    for c in cases:
        if counts[c.index] == 1:
            labels[c] = str(c.index)
        else:
            k = seen.get(c.index, 0)
            seen[c.index] = k + 1
            labels[c] = f"{c.index}{_letters(k)}"
    return labels


def _letters(k: int) -> str:
    out = ""
    k += 1
    while k > 0:
        k, r = divmod(k - 1, 26)
        out = chr(ord("a") + r) + out
    return out


@dataclass(frozen=True)
class ExperimentResult:
    """All runs of an experiment.

    ``runs``: FlexibleFlightResult per (case, trunk), cases in the given order, the rigid
    trunk first in each case; each run carries its ``case`` (the Table5Case object that was
    passed in).  ``variant_baselines[case][variant]``: the rigid trunk's FullModelResult per
    torque variant (both when compare_variants), keyed by the case object.  ``timings``
    [s]: "simulations" (wall time of the full-model simulations) and "total".

    Results are keyed by the case itself, never by its ``index`` alone: two cases that share
    an index (a copy made with ``dataclasses.replace``) are kept apart, and in the files they
    carry the labels of :func:`case_labels` ("1a", "1b").

    Attributes
    ----------
    runs : tuple of flexspine.paper.flexible.FlexibleFlightResult
        Per (case, trunk), the rigid trunk first in each case.
    cases : tuple of Table5Case
        The cases, in the given order.
    spine_angles : tuple of float
        Start spine angles [rad] of the flexed trunks.
    dt : float
        RK4 step [s].
    spine : str
        Spine mode of the full model (``"prescribed"`` or ``"passive"``).
    torques : str
        Torque variant of the full model (``"fourier"`` or ``"newton"``).
    variant_baselines : dict
        ``{case: {variant: FullModelResult}}`` of the rigid trunk.
    timings : dict
        Wall times [s]: ``"simulations"`` and ``"total"``.
    consistent : tuple
        Per run, the consistent method's MethodResults (empty when not run).
    force_shape : str
        Ground-force shape of the consistent plans.
    consistent_failures : tuple of (str, str)
        (case label, message) where the consistent plan could not be made.

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> ex = experiment([table5()[0]], [math.radians(-20)], dt=1e-3, workers=1, consistent=False, compare_variants=False)
    >>> len(ex.runs), ex.methods
    (2, ('paper', 'full'))
    """

    runs: Tuple[FlexibleFlightResult, ...]
    cases: Tuple[Any, ...]
    spine_angles: Tuple[float, ...]
    dt: float
    spine: str
    torques: str
    variant_baselines: Dict[Any, Dict[str, FullModelResult]]
    timings: Dict[str, float]
    consistent: Tuple[Tuple[MethodResult, ...], ...] = ()
    force_shape: str = DEFAULT_FORCE_SHAPE
    consistent_failures: Tuple[Tuple[str, str], ...] = ()

    def method_results(self, run: FlexibleFlightResult) -> Tuple[MethodResult, ...]:
        """Every method's result for ``run``: the paper's method, the full model, then the
        consistent method's (``consistent_same_com``, and for a flexed trunk
        ``consistent_same_legs`` and ``consistent_same_legs_passive``) when run.

        Parameters
        ----------
        run : flexspine.paper.flexible.FlexibleFlightResult
            One of ``runs``.

        Returns
        -------
        tuple of flexspine.paper.flexible.MethodResult

        Examples
        --------
        >>> import math
        >>> from flexspine.paper import table5
        >>> ex = experiment([table5()[0]], [math.radians(-20)], dt=1e-3, workers=1)
        >>> [m.method for m in ex.method_results(ex.run(1, math.radians(-20)))]
        ['paper', 'full', 'consistent_same_com', 'consistent_same_legs', 'consistent_same_legs_passive']
        """
        extra: Tuple[MethodResult, ...] = ()
        if self.consistent:
            for r, c in zip(self.runs, self.consistent):
                if r is run:
                    extra = c
                    break
        return tuple(run.methods()) + extra

    @property
    def methods(self) -> Tuple[str, ...]:
        """Method names present for every case: "paper", "full" and the consistent ones that were
        run (none of them when the consistent plan failed for some case: ``consistent_failures``)."""
        names = ["paper", "full"]
        if self.consistent_failures:
            return tuple(names)
        for c in self.consistent:
            for m in c:
                if m.method not in names:
                    names.append(m.method)
        return tuple(names)

    # ---------------------------------------------------------------- lookup
    def find_case(self, case: Any) -> Any:
        """The case of this experiment meant by ``case``.

        Parameters
        ----------
        case : Table5Case or int
            One of ``cases``, or a Table 5 index that exactly one of them has.

        Returns
        -------
        Table5Case

        Raises
        ------
        KeyError
            When no case matches, or several share the index (then the case object is needed).

        Examples
        --------
        >>> import math
        >>> from flexspine.paper import table5
        >>> ex = experiment([table5()[0]], [math.radians(-20)], dt=1e-3, workers=1, consistent=False, compare_variants=False)
        >>> ex.find_case(1) is ex.cases[0]
        True
        """
        if isinstance(case, (int, np.integer)) and not isinstance(case, bool):
            matches = [c for c in self.cases if c.index == case]
            if len(matches) == 1:
                return matches[0]
            if not matches:
                raise KeyError(f"no case with index {case} in this experiment "
                               f"(indices: {sorted({c.index for c in self.cases})})")
            raise KeyError(f"{len(matches)} cases of this experiment have index {case}: pass the case object "
                           f"(labels {', '.join(self.case_label(c) for c in matches)})")
        if case in self.case_label_map:
            return case
        raise KeyError(f"case {case!r} is not one of this experiment's cases")

    @property
    def case_label_map(self) -> Dict[Any, str]:
        """``{case: label}`` (see :func:`case_labels`)."""
        return case_labels(self.cases)

    def case_label(self, case: Any) -> str:
        """The case's label in this experiment's tables and files ("1", or "1a", "1b" for a shared index).

        Parameters
        ----------
        case : Table5Case or int
            As in :meth:`find_case`.

        Returns
        -------
        str

        Examples
        --------
        >>> import math
        >>> from flexspine.paper import table5
        >>> ex = experiment([table5()[0]], [math.radians(-20)], dt=1e-3, workers=1, consistent=False, compare_variants=False)
        >>> ex.case_label(1)
        '1'
        """
        return self.case_label_map[self.find_case(case)]

    def case_name(self, case: Any, unit: str = "") -> str:
        """How tables and figures name a case: its speed ("2.5", with ``unit`` " m/s": "2.5 m/s"),
        plus its label where another case of the experiment has the same speed ("2.5 m/s (case 1b)").

        Parameters
        ----------
        case : Table5Case or int
            As in :meth:`find_case`.
        unit : str, optional
            Appended to the speed, e.g. ``" m/s"``.

        Returns
        -------
        str

        Examples
        --------
        >>> import math
        >>> from flexspine.paper import table5
        >>> ex = experiment([table5()[0]], [math.radians(-20)], dt=1e-3, workers=1, consistent=False, compare_variants=False)
        >>> ex.case_name(1, " m/s")
        '2.5 m/s'
        """
        case = self.find_case(case)
        same = [c for c in self.cases if c.v_STx == case.v_STx]
        name = f"{case.v_STx:g}{unit}"
        return name if len(same) == 1 else f"{name} (case {self.case_label(case)})"

    def run(self, case: Any, phi_s0: Any = None) -> FlexibleFlightResult:
        """The run of ``case`` (a case of ``cases``, or an index only one case has) with ``phi_s0`` [rad] (None = rigid).

        Parameters
        ----------
        case : Table5Case or int
            As in :meth:`find_case`.
        phi_s0 : float, optional
            Start spine angle [rad]; None for the rigid trunk.

        Returns
        -------
        flexspine.paper.flexible.FlexibleFlightResult

        Raises
        ------
        KeyError
            When the case is unknown or has no run at ``phi_s0``.

        Examples
        --------
        >>> import math
        >>> from flexspine.paper import table5
        >>> ex = experiment([table5()[0]], [math.radians(-20)], dt=1e-3, workers=1, consistent=False, compare_variants=False)
        >>> ex.run(1).trunk, round(ex.run(1, math.radians(-20)).spine_angle_deg, 6)
        ('rigid', -20.0)
        """
        case = self.find_case(case)
        phi = normalize_spine_angle(phi_s0)
        for r in self.runs:
            if r.case != case:
                continue
            if phi is None and r.phi_s0 is None:
                return r
            if phi is not None and r.phi_s0 is not None and abs(r.phi_s0 - phi) < 1e-12:
                return r
        raise KeyError(f"no run for case {self.case_label(case)} and phi_s0 {phi_s0!r}")

    def case_runs(self, case: Any) -> List[FlexibleFlightResult]:
        """Every run of ``case`` (a case object, or an index only one case has), the rigid trunk first.

        Parameters
        ----------
        case : Table5Case or int
            As in :meth:`find_case`.

        Returns
        -------
        list of flexspine.paper.flexible.FlexibleFlightResult

        Examples
        --------
        >>> import math
        >>> from flexspine.paper import table5
        >>> ex = experiment([table5()[0]], [math.radians(-20)], dt=1e-3, workers=1, consistent=False, compare_variants=False)
        >>> [r.trunk for r in ex.case_runs(1)]
        ['rigid', '-20 deg']
        """
        case = self.find_case(case)
        return [r for r in self.runs if r.case == case]

    # ---------------------------------------------------------------- comparisons
    def lambda_rigid_comparison(self) -> List[Dict[str, float]]:
        """Per case: the rigid-trunk simulation's lambda_flex against the Fourier lambda_rigid.

        Differences in units of the trunk's weight m0 g (max over the take-off) and impulses [N s].

        Returns
        -------
        list of dict
            One row per case: ``max_dx_norm``, ``max_dy_norm`` (in m0 g), ``impulse_*`` [N s]
            of both forces, and their friction demands (``friction_*``, dimensionless;
            ``friction_sim_bounded`` whether the simulated one is finite and step-independent,
            :func:`flexspine.studies.verdicts.friction_bound`); ``sim_feasible`` and
            ``sim_infeasible_reason``: the rigid-trunk simulation's verdict.

        Examples
        --------
        >>> import math
        >>> from flexspine.paper import table5
        >>> ex = experiment([table5()[0]], [math.radians(-20)], dt=1e-3, workers=1, consistent=False, compare_variants=False)
        >>> row = ex.lambda_rigid_comparison()[0]
        >>> row["case_label"], sorted(k for k in row if k.startswith("impulse_y"))
        ('1', ['impulse_y_fourier', 'impulse_y_sim'])
        """
        rows = []
        labels = self.case_label_map
        for case in self.cases:
            r = self.run(case, None)
            rf = r.rigid
            to = r.full.takeoff
            t = np.asarray(to.t, dtype=float)
            fourier = np.column_stack([np.asarray(rf.fit_x(t), dtype=float), np.asarray(rf.fit_y(t), dtype=float)])
            sim = np.asarray(to.force, dtype=float)
            robot = rf.robot
            w = float(robot.m0) * float(robot.g)
            diff = sim - fourier
            fourier_mu = friction_demand(rf.fit_x.series, rf.fit_y.series, float(rf.T_TO))
            sim_mu = sampled_friction_demand(t, sim)
            bounded, _note = friction_bound(t, sim, float(sim_mu.mu), float(sim_mu.t_mu))
            rows.append({
                "case": case.index, "case_label": labels[case], "speed": float(case.v_STx),
                "max_dx_norm": float(np.max(np.abs(diff[:, 0])) / w),
                "max_dy_norm": float(np.max(np.abs(diff[:, 1])) / w),
                "impulse_x_fourier": float(cumulative_integral(t, fourier[:, 0])[-1]),
                "impulse_x_sim": float(cumulative_integral(t, sim[:, 0])[-1]),
                "impulse_y_fourier": float(cumulative_integral(t, fourier[:, 1])[-1]),
                "impulse_y_sim": float(cumulative_integral(t, sim[:, 1])[-1]),
                "friction_fourier": fourier_mu.mu,
                "friction_sim": sim_mu.mu,
                "friction_fourier_high": fourier_mu.mu_high,
                "friction_sim_high": sim_mu.mu_high,
                "friction_fourier_loaded": loaded_friction_ratio(fourier),
                "friction_sim_loaded": loaded_friction_ratio(sim),
                "friction_sim_bounded": bool(bounded),
                "sim_feasible": r.full.summary.verdict[0],
                "sim_infeasible_reason": r.full.summary.verdict[1],
            })
        return rows

    def paper_baselines(self) -> List[Dict[str, Any]]:
        """Per case: the paper's method for the rigid trunk two ways -- the rigid plan (Fourier force,
        what the paper compares against) and eq. 24-26 at phi_s0 = 0 with the rigid-trunk simulation's
        force (``flexible.paper_baseline``) -- and the flexible runs' range.

        Returns
        -------
        list of dict
            One row per case: ``plan_*``, ``baseline_*``, ``flex_min_*`` and ``flex_max_*`` of
            ``y_LO`` [m], ``v_LOx``, ``v_LOy`` [m/s], ``apex_height`` and ``flight_distance`` [m];
            the flexible range is over the feasible flexible runs only (``flex_runs`` of them,
            ``flex_excluded`` infeasible ones left out); ``plan_feasible``,
            ``plan_infeasible_reason`` the rigid plan's verdict, ``baseline_feasible``,
            ``baseline_infeasible_reason`` that of the rigid-trunk simulation whose force drives
            the baseline.

        Examples
        --------
        >>> import math
        >>> from flexspine.paper import table5
        >>> ex = experiment([table5()[0]], [math.radians(-20)], dt=1e-3, workers=1, consistent=False, compare_variants=False)
        >>> row = ex.paper_baselines()[0]
        >>> row["flex_runs"] + row["flex_excluded"], row["plan_feasible"]
        (1, True)
        """
        from ..paper.flexible import paper_baseline

        keys = ("y_LO", "v_LOx", "v_LOy", "apex_height", "flight_distance")
        rows = []
        labels = self.case_label_map
        for case in self.cases:
            rigid = self.run(case, None)
            base = paper_baseline(rigid).summary
            every = [r.paper.summary for r in self.case_runs(case) if r.phi_s0 is not None]
            flex = [s for s in every if s.verdict[0]]
            row: Dict[str, Any] = {"case": case.index, "case_label": labels[case], "speed": float(case.v_STx),
                                   "flex_runs": len(flex), "flex_excluded": len(every) - len(flex),
                                   "plan_feasible": rigid.paper.summary.verdict[0],
                                   "plan_infeasible_reason": rigid.paper.summary.verdict[1],
                                   "baseline_feasible": rigid.full.summary.verdict[0],
                                   "baseline_infeasible_reason": rigid.full.summary.verdict[1]}
            for k in keys:
                row[f"plan_{k}"] = float(getattr(rigid.paper.summary, k))
                row[f"baseline_{k}"] = float(getattr(base, k))
                row[f"flex_min_{k}"] = float(min(getattr(s, k) for s in flex)) if flex else float("nan")
                row[f"flex_max_{k}"] = float(max(getattr(s, k) for s in flex)) if flex else float("nan")
            rows.append(row)
        return rows

    def variant_comparison(self) -> List[Dict[str, Any]]:
        """Per case and torque variant: the rigid trunk's full-model lift-off against the plan.

        Returns
        -------
        list of dict
            One row per (case, variant): planned and simulated ``v_LO`` [m/s], ``v_LO_error``
            [m/s], ``y_LO`` [m], ``flight_duration`` [s], ``flight_end``, friction demands
            (``friction_bounded``: finite and step-independent), ``impact_energy_loss`` [J] and
            the run's verdict (``feasible``, ``infeasible_reason``).

        Examples
        --------
        >>> import math
        >>> from flexspine.paper import table5
        >>> ex = experiment([table5()[0]], [math.radians(-20)], dt=1e-3, workers=1)
        >>> [row["variant"] for row in ex.variant_comparison()]
        ['fourier', 'newton']
        """
        rows = []
        labels = self.case_label_map
        for case in self.cases:
            r = self.run(case, None)
            plan_v = np.asarray(r.rigid.v_LO, dtype=float)
            for variant, res in sorted(self.variant_baselines.get(case, {}).items()):
                v = np.asarray(res.liftoff_com_vel, dtype=float)
                demand = sampled_friction_demand(res.takeoff.t, res.takeoff.force)
                bounded, note = friction_bound(res.takeoff.t, res.takeoff.force, float(demand.mu), float(demand.t_mu))
                reasons = full_reasons(res) + ([] if bounded else [f"mu needed {note}"])
                rows.append({
                    "case": case.index, "case_label": labels[case], "speed": float(case.v_STx), "variant": variant,
                    "plan_v_LOx": float(plan_v[0]), "plan_v_LOy": float(plan_v[1]),
                    "v_LOx": float(v[0]), "v_LOy": float(v[1]),
                    "v_LO_error": float(np.linalg.norm(v - plan_v)),
                    "y_LO": float(res.takeoff.com[-1, 1]),
                    "flight_duration": float(res.flight.t[-1] - res.flight.t[0]),
                    "flight_end": res.flight_end,
                    "friction_ratio": float(sampled_friction_demand(res.takeoff.t, res.takeoff.force).mu),
                    "friction_ratio_high": float(sampled_friction_demand(res.takeoff.t, res.takeoff.force).mu_high),
                    "friction_ratio_loaded": loaded_friction_ratio(res.takeoff.force),
                    "impact_energy_loss": float(res.impact_energy_loss),
                    "friction_bounded": bool(bounded), "feasible": not reasons,
                    "infeasible_reason": "; ".join(reasons),
                })
        return rows

    # ---------------------------------------------------------------- tidy table
    def _blocks(self) -> Iterable[Tuple[Dict[str, str], Dict[str, np.ndarray]]]:
        labels = self.case_label_map
        for r in self.runs:
            robot = r.rigid.robot
            w = float(robot.m0) * float(robot.g)
            for m in self.method_results(r):
                for phase_name in ("takeoff", "flight"):
                    ph = getattr(m, phase_name)
                    n = len(ph.t)
                    nan = np.full(n, np.nan)
                    cols: Dict[str, np.ndarray] = {
                        "case": np.full(n, float(r.case.index)), "speed": np.full(n, float(r.case.v_STx)),
                        "phi_s0": np.full(n, _phi_s0_deg(r)),
                        "t": ph.t, "x": ph.com[:, 0], "y": ph.com[:, 1], "vx": ph.com_vel[:, 0], "vy": ph.com_vel[:, 1],
                        "phi_B": ph.phi_B, "phi_F": ph.phi_F, "omega_B": ph.omega_B,
                        "spine_angle": np.asarray(ph.spine_angle if m.method == "paper" else ph.q[:, 3]),
                        "lambda_x": ph.force[:, 0], "lambda_y": ph.force[:, 1],
                        "lambda_x_norm": ph.force[:, 0] / w, "lambda_y_norm": ph.force[:, 1] / w,
                    }
                    cols.update(ph.energy.as_columns())
                    if m.method != "paper":
                        cols["spine_torque"] = ph.spine_torque
                        for k, name in enumerate(("FL", "FR", "BL", "BR")):
                            cols[f"toe_height_{name}"] = ph.toe_height[:, k]
                        cols["front_toe_below"] = front_toe_below(ph.toe_height).astype(float)
                    else:
                        for key in ("spine_torque", "toe_height_FL", "toe_height_FR", "toe_height_BL",
                                    "toe_height_BR", "front_toe_below"):
                            cols[key] = nan
                    text = {"case_label": labels[r.case], "trunk": _trunk_label(r.phi_s0), "method": m.method,
                            "phase": phase_name, "spine": _spine_mode(r, m.method),
                            "torques": r.torques if m.method in ("paper", "full") else "consistent",
                            "feasible": str(m.summary.verdict[0]),
                            "infeasible_reason": m.summary.verdict[1]}
                    yield text, cols

    def tidy(self) -> Dict[str, np.ndarray]:
        """The tidy table as a dict of columns (TIDY_COLUMNS), numpy arrays of equal length.

        Returns
        -------
        dict
            ``{column: numpy.ndarray}`` in :data:`TIDY_COLUMNS` order; ``feasible`` is bool, the other
            text columns object arrays, the others float (SI units: s, m, m/s, rad, N, J; ``*_norm``
            in m0 g).

        Examples
        --------
        >>> import math
        >>> from flexspine.paper import table5
        >>> ex = experiment([table5()[0]], [math.radians(-20)], dt=1e-3, workers=1, consistent=False, compare_variants=False)
        >>> table = ex.tidy()
        >>> tuple(table) == TIDY_COLUMNS, sorted(set(table["method"]))
        (True, ['full', 'paper'])
        """
        parts: Dict[str, List[np.ndarray]] = {c: [] for c in TIDY_COLUMNS}
        for text, cols in self._blocks():
            n = len(cols["t"])
            for c in TIDY_COLUMNS:
                if c == "feasible":
                    parts[c].append(np.full(n, text[c] == "True", dtype=bool))
                elif c in _TEXT:
                    parts[c].append(np.full(n, text[c], dtype=object))
                else:
                    parts[c].append(np.asarray(cols[c], dtype=float))
        return {c: np.concatenate(v) if v else np.array([]) for c, v in parts.items()}

    def save_csv(self, path: str) -> str:
        """Write the tidy table to ``path`` (CSV, header TIDY_COLUMNS, NaN as 'nan'; replaced whole or
        not at all); return path.

        Parameters
        ----------
        path : str or os.PathLike
            The CSV file.

        Returns
        -------
        str
            ``path``.

        Examples
        --------
        >>> import math
        >>> from flexspine.paper import table5
        >>> ex = experiment([table5()[0]], [math.radians(-20)], dt=1e-3, workers=1, consistent=False, compare_variants=False)
        >>> import os, tempfile
        >>> with tempfile.TemporaryDirectory() as folder:
        ...     path = ex.save_csv(os.path.join(folder, "experiment.csv"))
        ...     header = open(path).readline()
        >>> header.startswith("case,case_label,speed,trunk")
        True
        """
        from .._atomic import atomic_write_file

        numeric = [c for c in TIDY_COLUMNS if c not in _TEXT]
        with atomic_write_file(path) as tmp, open(tmp, "w", newline="") as fh:
            fh.write(",".join(TIDY_COLUMNS) + "\n")
            for text, cols in self._blocks():
                arr = np.column_stack([np.asarray(cols[c], dtype=float) for c in numeric])
                # text columns are constant within a block: embed them in the row format
                fmt_parts = []
                for c in TIDY_COLUMNS:
                    fmt_parts.append(_csv_text(text[c]).replace("%", "%%") if c in _TEXT else "%.10g")
                np.savetxt(fh, arr, fmt=",".join(fmt_parts), delimiter=",")
        return path

    def save_npz(self, path: str) -> str:
        """Write every run's arrays and the summaries to ``path`` (compressed NPZ); return path.

        The layout (:data:`NPZ_FORMAT`, described in docs/outputs.md) is a table of *blocks*
        -- one per case, trunk, method and phase, in the order of :meth:`summary_rows` with
        the take-off before the flight -- over one sample axis:

        * ``block_case``, ``block_case_label``, ``block_speed`` [m/s], ``block_trunk``,
          ``block_phi_s0`` [deg, 0 for the rigid trunk], ``block_method``, ``block_phase``,
          ``block_spine``, ``block_torques``: what each block is (the sweep's column names);
          ``block_feasible``, ``block_infeasible_reason``: its run's verdict;
          ``block_start``, ``block_stop``: its rows of the sample arrays.
        * one array per field (``t``, ``com``, ``q``, ``force``, the energies, ...; the
          names and order in ``fields``) whose first axis is the sample axis; a field a
          method has not (``q`` for the paper's method) is NaN in its blocks, and
          ``block_fields[b, f]`` says whether block ``b`` has field ``f``; ``multipliers``
          is NaN-padded to the widest constraint set, ``block_width_multipliers`` giving each
          block's own width.
        * ``summary_json``: the summaries and settings (:meth:`summary_dict`) as JSON;
          ``format``: the layout's name and version.

        :func:`npz_block` reads one block back.  ``.npz`` is appended to a path without it (as
        numpy does); the file is replaced whole or not at all.

        Parameters
        ----------
        path : str or os.PathLike
            The NPZ file (``.npz`` appended where missing).

        Returns
        -------
        str
            The path written.

        Examples
        --------
        >>> import math
        >>> from flexspine.paper import table5
        >>> ex = experiment([table5()[0]], [math.radians(-20)], dt=1e-3, workers=1, consistent=False, compare_variants=False)
        >>> import os, tempfile
        >>> with tempfile.TemporaryDirectory() as folder:
        ...     path = ex.save_npz(os.path.join(folder, "experiment"))
        ...     with np.load(path) as z:
        ...         q = npz_block(z, case="1", phi_s0=-20, method="full", phase="takeoff")["q"]
        ...         n_blocks, fmt = len(z["block_start"]), str(z["format"])
        >>> os.path.basename(path), n_blocks, fmt, q.shape[1]
        ('experiment.npz', 8, 'flexspine-results 2', 12)
        """
        from .._atomic import atomic_write_file

        data = self.npz_arrays()
        path = os.fspath(path)
        if not path.endswith(".npz"):  # as numpy.savez_compressed names it
            path += ".npz"
        with atomic_write_file(path) as tmp:               # replaced whole or not at all
            np.savez_compressed(tmp, **data)  # type: ignore[arg-type]
        return path

    def npz_arrays(self) -> Dict[str, np.ndarray]:
        """The arrays :meth:`save_npz` writes, by key (the layout of :meth:`save_npz`).

        Returns
        -------
        dict of str to numpy.ndarray

        Examples
        --------
        >>> import math
        >>> from flexspine.paper import table5
        >>> ex = experiment([table5()[0]], [math.radians(-20)], dt=1e-3, workers=1, consistent=False, compare_variants=False)
        >>> z = ex.npz_arrays()
        >>> z["block_method"][:4].tolist(), z["block_phase"][:2].tolist()
        (['paper', 'paper', 'full', 'full'], ['takeoff', 'flight'])
        >>> z["t"].shape == (int(z["block_stop"][-1]),)
        True
        """
        labels = self.case_label_map
        index: Dict[str, List[Any]] = {k: [] for k in _NPZ_INDEX}
        blocks: List[Dict[str, np.ndarray]] = []
        for r in self.runs:
            for m in self.method_results(r):
                for phase_name in ("takeoff", "flight"):
                    ph = getattr(m, phase_name)
                    names = _NPZ_PAPER_FIELDS if m.method == "paper" else _NPZ_MODEL_FIELDS
                    arrays = {f: np.asarray(getattr(ph, f)) for f in names}
                    arrays.update({k: np.asarray(v) for k, v in ph.energy.as_columns().items()})
                    blocks.append(arrays)
                    for k, v in (("case", r.case.index), ("case_label", labels[r.case]), ("speed", float(r.case.v_STx)),
                                 ("trunk", _trunk_label(r.phi_s0)), ("phi_s0", _phi_s0_deg(r)), ("method", m.method),
                                 ("phase", phase_name), ("spine", _spine_mode(r, m.method)),
                                 ("torques", r.torques if m.method in ("paper", "full") else "consistent"),
                                 ("feasible", m.summary.verdict[0]),
                                 ("infeasible_reason", m.summary.verdict[1])):
                        index[k].append(v)
        fields: List[str] = []
        for b in blocks:
            fields += [f for f in b if f not in fields]
        lengths = [len(b["t"]) for b in blocks]
        stops = np.cumsum(lengths, dtype=np.int64)
        starts = stops - np.asarray(lengths, dtype=np.int64)
        n = int(stops[-1]) if len(stops) else 0
        data: Dict[str, np.ndarray] = {"format": np.array(NPZ_FORMAT)}
        for k, v in index.items():
            data[f"block_{k}"] = np.array(v, dtype=_NPZ_INDEX[k]) if v else np.zeros(0, dtype=_NPZ_INDEX[k])
        data["block_start"], data["block_stop"] = starts, stops
        data["fields"] = np.array(fields)
        data["block_fields"] = np.array([[f in b for f in fields] for b in blocks], dtype=bool).reshape(len(blocks),
                                                                                                         len(fields))
        for f in fields:
            shapes = {b[f].shape[1:] for b in blocks if f in b}
            if len(shapes) == 1:
                tail = shapes.pop()
            elif all(len(s) == 1 for s in shapes):        # a varying width (the multipliers): pad with NaN
                tail = (max(s[0] for s in shapes),)
                data[f"block_width_{f}"] = np.array([b[f].shape[1] if f in b else 0 for b in blocks], dtype=np.int64)
            else:  # pragma: no cover - every field has at most one varying axis
                raise ValueError(f"field {f!r} has shapes {sorted(shapes)} that cannot share one array")
            col = np.full((n,) + tail, np.nan)
            for b, a, z in zip(blocks, starts, stops):
                if f in b:
                    col[(slice(int(a), int(z)),) + tuple(slice(0, d) for d in b[f].shape[1:])] = b[f]
            data[f] = col
        data["summary_json"] = np.array(json.dumps(self.summary_dict(), default=_json_default))
        return data

    def summary_rows(self) -> List[Dict[str, Any]]:
        """One dict per (case, trunk, method) with the report's scalars.

        Returns
        -------
        list of dict
            Keys ``case``, ``case_label``, ``speed`` [m/s], ``trunk`` (rigid / flexible),
            ``phi_s0`` [deg] (0 for the rigid trunk), ``method``, ``label``, ``k_s`` [N m/rad],
            ``spine``, ``torques`` (the sweep's names for them) and the method's summary.

        Examples
        --------
        >>> import math
        >>> from flexspine.paper import table5
        >>> ex = experiment([table5()[0]], [math.radians(-20)], dt=1e-3, workers=1, consistent=False, compare_variants=False)
        >>> [(r["trunk"], round(r["phi_s0"], 9), r["method"]) for r in ex.summary_rows()]
        [('rigid', 0.0, 'paper'), ('rigid', 0.0, 'full'), ('flexible', -20.0, 'paper'), ('flexible', -20.0, 'full')]
        """
        rows = []
        labels = self.case_label_map
        for r in self.runs:
            for m in self.method_results(r):
                row = {"case": r.case.index, "case_label": labels[r.case], "speed": float(r.case.v_STx),
                       "trunk": _trunk_label(r.phi_s0), "phi_s0": _phi_s0_deg(r), "method": m.method,
                       "label": m.label, "k_s": r.k_s, "spine": _spine_mode(r, m.method),
                       "torques": r.torques if m.method in ("paper", "full") else "consistent"}
                row.update(m.summary.as_dict())
                rows.append(row)
        return rows

    def summary_dict(self) -> Dict[str, Any]:
        """Settings, timings, summary rows and comparisons: what ``save_npz`` stores as ``summary_json``.

        Returns
        -------
        dict
            Keys ``settings``, ``timings``, ``rows`` (:meth:`summary_rows`),
            ``lambda_rigid_comparison``, ``paper_baselines``, ``variant_comparison``,
            ``consistent_findings`` and ``consistent_failures``.

        Examples
        --------
        >>> import math
        >>> from flexspine.paper import table5
        >>> ex = experiment([table5()[0]], [math.radians(-20)], dt=1e-3, workers=1, consistent=False, compare_variants=False)
        >>> summary = ex.summary_dict()
        >>> summary["settings"]["cases"], summary["settings"]["dt"]
        ([1], 0.001)
        """
        return {
            "settings": {"dt": self.dt, "spine": self.spine, "torques": self.torques,
                         "consistent_force_shape": self.force_shape if self.consistent else None,
                         "cases": [int(c.index) for c in self.cases],
                         "case_labels": [self.case_label_map[c] for c in self.cases],
                         "speeds": [float(c.v_STx) for c in self.cases],
                         "spine_angles_deg": [math.degrees(a) for a in self.spine_angles]},
            "timings": self.timings,
            "rows": self.summary_rows(),
            "lambda_rigid_comparison": self.lambda_rigid_comparison(),
            "paper_baselines": self.paper_baselines() if any(r.phi_s0 is None for r in self.runs) else [],
            "variant_comparison": self.variant_comparison(),
            "consistent_findings": consistent_findings(self.summary_rows()) if self.consistent else {},
            "consistent_failures": [list(f) for f in self.consistent_failures],
        }


def _csv_text(text: str) -> str:
    """A CSV text cell: quoted (doubled quotes inside) where it holds a comma, a quote or a line break."""
    if any(ch in text for ch in ',"\n\r'):
        return '"' + text.replace('"', '""') + '"'
    return text


def _spine_mode(run: FlexibleFlightResult, method: str) -> str:
    if run.phi_s0 is None:
        return "locked"
    if method == "consistent_same_legs_passive":
        return "passive"
    if method.startswith("consistent"):
        return "prescribed"
    return run.spine


def _set_friction(run: FlexibleFlightResult) -> None:
    """Every method's "mu needed" as the supremum between samples (exact for the rigid plan's fits)."""
    for m in run.methods():
        if m.method == "paper" and run.phi_s0 is None:
            rf = run.rigid
            d = friction_demand(rf.fit_x.series, rf.fit_y.series, float(rf.T_TO))
        else:
            t = np.asarray(m.takeoff.t, dtype=float)
            once = np.r_[True, np.diff(t) > 0.0]         # a joint-stop impact repeats its time: one sample
            d = sampled_friction_demand(t[once], np.asarray(m.takeoff.force, dtype=float)[once])
        m.summary.friction_ratio = float(d.mu)
        m.summary.friction_ratio_high = float(d.mu_high)


def _set_verdicts(runs: Sequence[FlexibleFlightResult], cons: Sequence[Tuple[MethodResult, ...]], robot: Any) -> None:
    """Every method's verdict (``feasible``, ``infeasible_reason``) and friction bound in its summary
    (:mod:`flexspine.studies.verdicts`)."""
    from .verdicts import set_verdict

    for k, r in enumerate(runs):
        extra = cons[k] if k < len(cons) else ()
        for m in tuple(r.methods()) + tuple(extra):
            if m.method == "paper":
                exact = r.phi_s0 is None                          # the rigid plan's Fourier fits
            elif m.method == "full":
                exact = False
            else:                                                 # a consistent run: the plan's force, or sampled
                exact = m.summary.friction_ratio == m.summary.plan_mu_needed
            set_verdict(m, r, robot, exact)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, np.bool_):
        return bool(obj)
    raise TypeError(f"not JSON serialisable: {type(obj)}")


#: Two start spine angles closer than this [rad] are the same trunk (as :meth:`ExperimentResult.run` looks them up).
_SAME_ANGLE = 1e-12

#: Most simulation threads accepted (far beyond any machine's useful parallelism for these runs).
MAX_WORKERS = 1024


def _check_flag(name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def check_workers(workers: Any) -> Optional[int]:
    """``workers`` checked: None (one thread per CPU) or an integer in 1..MAX_WORKERS.

    Parameters
    ----------
    workers : int or None
        Threads requested.

    Returns
    -------
    int or None
        ``workers`` as an int, or None.

    Raises
    ------
    ValueError
        For anything else (a bool, a float, a number out of 1..MAX_WORKERS).

    Examples
    --------
    >>> check_workers(None), check_workers(4)
    (None, 4)
    >>> check_workers(0)
    Traceback (most recent call last):
    ...
    ValueError: workers must lie in 1..1024, got 0
    """
    if workers is None:
        return None
    if isinstance(workers, (bool, np.bool_)) or not isinstance(workers, (int, np.integer)):
        raise ValueError(f"workers must be None or an integer in 1..{MAX_WORKERS}, got {workers!r}")
    if not 1 <= int(workers) <= MAX_WORKERS:
        raise ValueError(f"workers must lie in 1..{MAX_WORKERS}, got {workers!r}")
    return int(workers)


@dataclass(frozen=True)
class _CaseWork:
    """One case through the stages of the experiment: the case, its rigid plan and its torques per variant."""

    case: Any
    rigid: Any
    torques: Dict[str, Any]


@dataclass(frozen=True)
class _Job:
    """One full-model simulation: which case (the _CaseWork itself), which trunk, which torque variant."""

    work: _CaseWork
    phi: Optional[float]
    variant: str


def experiment(cases: Optional[Sequence[Any]] = None, spine_angles: Optional[Sequence[float]] = None,
               dt: float = DEFAULT_DT, *, spine: str = "prescribed", torques: str = "fourier", robot: Any = None,
               knee: str = "forward", flight_cap: float = 1.0, include_rigid: bool = True,
               compare_variants: bool = True, workers: Optional[int] = None,
               stabilization: float = DEFAULT_STABILIZATION,
               progress: Optional[Progress] = None, consistent: bool = True,
               force_shape: str = DEFAULT_FORCE_SHAPE) -> ExperimentResult:
    """Run the section-4 experiment.

    Parameters
    ----------
    cases : sequence of Table5Case, optional
        Default ``table5()``. Cases must differ from each other (in at least one field);
        they may share an ``index`` (e.g. copies made with ``dataclasses.replace``):
        results are keyed by the case object.
    spine_angles : sequence of float, optional
        Start spine angles [rad] (default ``SPINE_ANGLES``, -5 ... -55 deg), each in
        (-pi/2, pi/2), non-zero, each given once; the rigid trunk is added first per case unless
        ``include_rigid=False``.
    dt : float
        RK4 step [s] (at least 50 steps per take-off of every case).
    spine : {"prescribed", "passive"}
        Spine of the flexed trunk's full model: eq. 22 (actuator) or the spring alone.
    torques : {"fourier", "newton"}
        Inverse-dynamics variant of the rigid torques u_rigid.
    robot : flexspine.Robot, optional
        Default BQR3.
    knee : {"forward", "backward"}
        Back-knee branch.
    flight_cap : float
        Longest flight simulated [s] (> 0).
    include_rigid, compare_variants : bool
        Run the rigid trunk; also run it with the other torque variant.
    workers : int, optional
        Threads for the simulations, 1..MAX_WORKERS (default: CPU count).
    stabilization : float
        Baumgarte frequency [rad/s] (>= 0) of every phase.
    progress : callable, optional
        ``progress(done, total, label)``, called as each simulation finishes and each run
        is assembled (total = simulations + runs).
    consistent : bool
        Also run the consistent method (docs/model.md section 8): same CoM plan (tracked) for every
        trunk, same leg torques (the rigid trunk's consistent feed-forward, spine eq. 22 and
        passive) for every flexed trunk.
    force_shape : {"fourier", "proportional"}
        Ground-force shape of the consistent plans.

    Returns
    -------
    ExperimentResult

    Raises
    ------
    ValueError
        For any bad argument, naming it; all input is checked before any simulation starts.

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> ex = experiment([table5()[0]], [math.radians(-20)], dt=1e-3, workers=1)
    >>> [r.trunk for r in ex.runs], len(ex.methods)
    (['rigid', '-20 deg'], 5)
    >>> sorted(ex.variant_baselines[ex.cases[0]])
    ['fourier', 'newton']
    """
    from flexspine import Robot

    t_start = time.perf_counter()
    if spine not in SPINE_MODES:
        raise ValueError(f"spine must be one of {SPINE_MODES}, got {spine!r}")
    if torques not in TORQUE_VARIANTS:
        raise ValueError(f"torques must be one of {TORQUE_VARIANTS}, got {torques!r}")
    if knee not in KNEES:
        raise ValueError(f"knee must be one of {KNEES}, got {knee!r}")
    include_rigid = _check_flag("include_rigid", include_rigid)
    compare_variants = _check_flag("compare_variants", compare_variants)
    consistent = _check_flag("consistent", consistent)

    if force_shape not in FORCE_SHAPES:
        raise ValueError(f"force_shape must be one of {FORCE_SHAPES}, got {force_shape!r}")
    workers = check_workers(workers)
    if progress is not None and not callable(progress):
        raise ValueError(f"progress must be None or a callable progress(done, total, label), got {progress!r}")
    try:
        stabilization = float(stabilization)
    except (TypeError, ValueError):
        raise ValueError(f"stabilization must be a finite rate >= 0 rad/s, got {stabilization!r}") from None
    if not (math.isfinite(stabilization) and stabilization >= 0.0):
        raise ValueError(f"stabilization must be a finite rate >= 0 rad/s, got {stabilization!r}")
    if isinstance(cases, (str, bytes)) or (cases is not None and not isinstance(cases, Iterable)):
        raise ValueError(f"cases must be a sequence of Table5Case, got {cases!r}")
    cases = tuple(table5() if cases is None else cases)
    if not cases:
        raise ValueError("cases must hold at least one Table 5 case")
    for k, c in enumerate(cases):
        if not isinstance(c, Table5Case):
            raise ValueError(f"cases[{k}] must be a Table5Case, got {type(c).__name__}")
        for i in range(k):
            if cases[i] == c:
                raise ValueError(f"cases[{k}] equals cases[{i}]: every case must differ in at least one field")
    if isinstance(spine_angles, (str, bytes)) or (spine_angles is not None and not isinstance(spine_angles, Iterable)):
        raise ValueError(f"spine_angles must be a sequence of angles in radians, got {spine_angles!r}")
    angles_in = tuple(SPINE_ANGLES if spine_angles is None else spine_angles)
    checked = [normalize_spine_angle(a) for a in angles_in]
    angles: Tuple[float, ...] = tuple(a for a in checked if a is not None)
    if len(angles) != len(checked):
        raise ValueError("spine_angles must be angles in radians; the rigid trunk is added by include_rigid=True")
    for k, a in enumerate(angles):
        for i in range(k):
            if abs(angles[i] - a) < _SAME_ANGLE:
                raise ValueError(f"spine_angles[{k}] = {angles_in[k]!r} rad ({math.degrees(a):g} deg) repeats "
                                 f"spine_angles[{i}]: every start spine angle must be given once")
    trunks: List[Optional[float]] = [None] if include_rigid else []
    trunks += list(angles)
    if not trunks:
        raise ValueError("nothing to run: no spine angles and include_rigid=False")
    if robot is None:
        robot = Robot.bqr3()
    # validate every case and dt before any work
    for c in cases:
        g = gait_laws(c.v_STx)
        check_dt(dt, float(g.beta) / float(g.f), name=f"dt (case {c.index}, v_STx = {c.v_STx:g} m/s)")
    if not (math.isfinite(flight_cap) and flight_cap > 0.0):
        raise ValueError(f"flight_cap must be a finite time > 0 s, got {flight_cap!r}")

    # per case: the rigid plan and its torques (both variants if compared), then one job per simulation
    other = [v for v in TORQUE_VARIANTS if v != torques]
    variants = [torques] + (other if (compare_variants and include_rigid) else [])
    works = []
    for c in cases:
        rf = rigid_flight(c, robot=robot)
        tq = {v: rigid_torques(rf, variant=v, t=stage_times(float(rf.T_TO), dt), knee=knee) for v in variants}
        works.append(_CaseWork(c, rf, tq))
    jobs = [_Job(w, phi, torques) for w in works for phi in trunks]
    jobs += [_Job(w, None, v) for w in works for v in variants[1:]]
    plans = [takeoff_plan(j.work.rigid, j.phi, dt=dt, spine=spine, torques=j.variant, robot=robot, knee=knee,
                          rigid_torques_result=j.work.torques[j.variant]) for j in jobs]
    y_la = [float(j.work.case.y_LA) for j in jobs]

    n_runs = sum(1 for j in jobs if j.variant == torques)
    total = len(plans) + n_runs + (len(works) if consistent else 0)

    def _sim_progress(done: int, _total: int) -> None:
        if progress is not None:
            progress(done, total, f"simulated {done}/{len(plans)} take-offs and flights")

    t_sim = time.perf_counter()
    fulls = run_full_models(plans, flight_cap=flight_cap, y_LA=y_la, workers=workers, stabilization=stabilization,
                            progress=_sim_progress)
    sim_time = time.perf_counter() - t_sim

    baselines: Dict[Any, Dict[str, FullModelResult]] = {w.case: {} for w in works}
    for j, full in zip(jobs, fulls):
        if j.phi is None:
            baselines[j.work.case][j.variant] = full
    runs: List[FlexibleFlightResult] = []
    for w in works:
        rf = w.rigid
        grids: Optional[Tuple[Any, Any]] = None
        paper_rigid_result: Optional[MethodResult] = None
        for j, full in zip(jobs, fulls):
            if j.work is not w or j.variant != torques:
                continue
            if j.phi is None:
                paper_rigid_result = paper_rigid(rf, torques=torques, robot=robot)
                rg, tg = None, None
            else:
                t = np.asarray(full.takeoff.t, dtype=float)
                if grids is None or len(grids[0].t) != len(t):
                    grids = (rigid_coordinates(rf, t=t, knee=knee), rigid_torques(rf, variant=torques, t=t, knee=knee))
                rg, tg = grids
            runs.append(_assemble(rf, j.phi, full, dt=dt, robot=robot, rigid_grid=rg, torque_grid=tg,
                                  paper_rigid_result=paper_rigid_result, knee=knee))
            if progress is not None:
                progress(len(plans) + len(runs), total, f"case {w.case.index} ({w.case.v_STx:g} m/s), {runs[-1].trunk}")
    for r in runs:
        _set_friction(r)
    cons: Tuple[Tuple[MethodResult, ...], ...] = ()
    failures: Tuple[Tuple[str, str], ...] = ()
    t_cons = time.perf_counter()
    if consistent:
        def _cons_progress(done: int, case: Any) -> None:
            if progress is not None:
                progress(len(plans) + len(runs) + done, total,
                         f"consistent take-off, case {case.index} ({case.v_STx:g} m/s)")

        cons, failures = _consistent_runs(works, runs, robot=robot, dt=dt, knee=knee, force_shape=force_shape,
                                          workers=workers, progress=_cons_progress)
    _set_verdicts(runs, cons, robot)
    timings = {"simulations": sim_time, "consistent": time.perf_counter() - t_cons,
               "total": time.perf_counter() - t_start}
    return ExperimentResult(runs=tuple(runs), cases=cases, spine_angles=angles, dt=dt, spine=spine,
                            torques=torques, variant_baselines=baselines, timings=timings, consistent=cons,
                            force_shape=force_shape, consistent_failures=failures)


def _consistent_runs(works: Sequence[_CaseWork], runs: Sequence[FlexibleFlightResult], *, robot: Any, dt: float,
                     knee: str, force_shape: str, workers: Optional[int],
                     progress: Optional[Callable[[int, Any], None]] = None
                     ) -> Tuple[Tuple[Tuple[MethodResult, ...], ...], Tuple[Tuple[str, str], ...]]:
    """The consistent method for every run (docs/model.md 8), per case in a thread pool (the core
    releases the GIL while it integrates). A case whose plans cannot be made (e.g. no reachable
    toe position lands at theta_LA for another robot) gets no consistent results; it is listed
    in the failures as (case label, reason)."""
    import os
    from concurrent.futures import ThreadPoolExecutor

    def one_case(w: _CaseWork) -> Tuple[Dict[Optional[float], Tuple[MethodResult, ...]], Optional[str]]:
        out: Dict[Optional[float], Tuple[MethodResult, ...]] = {}
        try:
            plan = rigid_consistent_plan(w.case, robot=robot, dt=dt, knee=knee, force_shape=force_shape)
            for r in runs:
                if r.case is w.case:
                    out[r.phi_s0] = consistent_methods(w.case, w.rigid, r.phi_s0, plan, robot=robot, dt=dt,
                                                       knee=knee, force_shape=force_shape)
        except ValueError as exc:
            return {r.phi_s0: () for r in runs if r.case is w.case}, str(exc)
        return out, None

    n = workers if workers is not None else (os.cpu_count() or 1)
    per_case = []
    if n <= 1 or len(works) <= 1:
        for k, w in enumerate(works, start=1):
            per_case.append(one_case(w))
            if progress is not None:
                progress(k, w.case)
    else:
        with ThreadPoolExecutor(max_workers=min(n, len(works))) as pool:
            for k, (w, d) in enumerate(zip(works, pool.map(one_case, works)), start=1):
                per_case.append(d)
                if progress is not None:
                    progress(k, w.case)
    table = {id(w.case): d for w, (d, _) in zip(works, per_case)}
    labels = case_labels([w.case for w in works])
    failures = tuple((labels[w.case], msg) for w, (_, msg) in zip(works, per_case) if msg is not None)
    return tuple(table[id(r.case)][r.phi_s0] for r in runs), failures
