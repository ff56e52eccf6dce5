"""Running a chunk of sweep cases: rigid plans shared, one batched take-off simulation, rows out.

:func:`run_chunk` is the task a backend (Dask or a process pool) runs.  For the cases of
one chunk it

1. builds each case's robot and :class:`~flexspine.paper.Table5Case` and the rigid plan
   (``rigid_flight``, the start pose and the torque table at the RK4 stage times), once
   per distinct plan -- a chunk's cases are ordered so that they share plans;
2. simulates every take-off of the chunk with :meth:`flexspine.Robot.simulate_many`
   (one Rust call per robot, GIL released; cases sharing a plan -- the rigid trunk's --
   are simulated once);
3. finishes the cases (plastic lift-off, the flight in closed form, the paper's
   synthesis, the summaries): the ``"paper"`` and ``"full"`` rows of the cases that
   share a take-off grid in one numpy pass (:func:`flexspine.sweep.batch.finish_group`),
   any other method case by case (``flexspine.paper.fullmodel.simulate_full_model``).

A case that fails (toe out of reach, singular Fourier fit, a simulation error, a
synthesis that never lands) becomes rows with ``status = "failed"`` and the error as
``reason`` (its requested ``c`` and ``x_LA`` still recorded); a robot that does not
leave the ground has ``status = "no_liftoff"``.  Every row carries the verdict of its
result, ``feasible`` and ``infeasible_reason`` (``FullModelResult.infeasible_reason``:
a toe below the ground, no lift-off, a flight without touch-down), the same on the
batched and the per-case path.  The
rows are the same whichever backend runs the chunk (the computation is deterministic).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from ..numerics.records import SummaryRecord
from .grid import ROBOT_AXES, case_inputs, parse_stiffness
from .methods import METHODS, CaseContext
from .store import columns

__all__ = ["SweepSettings", "run_chunk", "FLIGHT_CAP", "RIGID_K_S_SPEC"]

#: Longest simulated flight [s] (the default of ``flexible_flight``).
FLIGHT_CAP = 1.0
#: ``k_s_spec`` of the rigid trunk's rows: the locked spine (phi_S = 0) has no spring
#: energy, so no k_s enters it (``k_s`` and ``k_s_factor`` are NaN, ``spine`` "locked").
RIGID_K_S_SPEC = "none"


@dataclasses.dataclass(frozen=True)
class SweepSettings:
    """What every case of a sweep shares.

    ``methods`` names in :data:`flexspine.sweep.methods.METHODS`; ``robot`` base robot
    parameters (dict; the grid's robot axes override them); ``flight``: "closed_form"
    (default) or "rk4" for the locked robot's flight; ``flight_cap`` [s]; ``knee``.
    """

    methods: Tuple[str, ...] = ("paper", "full")
    robot: Tuple[Tuple[str, float], ...] = ()
    flight: str = "closed_form"
    flight_cap: float = FLIGHT_CAP
    knee: str = "forward"

    def as_dict(self) -> Dict[str, Any]:
        """JSON-ready settings (the manifest's ``settings``).

        Returns
        -------
        dict
            ``methods``, ``robot`` (parameter -> value), ``flight``, ``flight_cap`` [s],
            ``knee``.

        Examples
        --------
        >>> SweepSettings(methods=("full",)).as_dict()
        {'methods': ['full'], 'robot': {}, 'flight': 'closed_form', 'flight_cap': 1.0, 'knee': 'forward'}
        """
        return {"methods": list(self.methods), "robot": dict(self.robot), "flight": self.flight,
                "flight_cap": self.flight_cap, "knee": self.knee}


_ROBOTS: Dict[Tuple[Tuple[str, float], ...], Any] = {}


def _robot(params: Tuple[Tuple[str, float], ...]) -> Any:
    from flexspine import Robot

    if params not in _ROBOTS:
        if len(_ROBOTS) > 256:
            _ROBOTS.clear()
        _ROBOTS[params] = Robot.bqr3(**dict(params))
    return _ROBOTS[params]


class _CaseFailure(Exception):
    """A failure already described (its message is the row's reason)."""


def _reason(err: BaseException) -> str:
    return str(err) if isinstance(err, _CaseFailure) else f"{type(err).__name__}: {err}"


@functools.lru_cache(maxsize=16)
def _columns(robot_axes: Tuple[str, ...]) -> Dict[str, Tuple[str, str]]:
    return columns(robot_axes)


def _empty_columns(robot_axes: Sequence[str]) -> Dict[str, List[Any]]:
    return {n: [] for n in _columns(tuple(robot_axes))}


def run_chunk(chunk: int, rows: Sequence[Mapping[str, Any]], settings: SweepSettings,
              robot_axes: Sequence[str] = ()) -> Dict[str, List[Any]]:
    """Rows (dict of columns, see ``store.columns``) of one chunk of grid rows.

    Parameters
    ----------
    chunk : int
        Chunk number (written into the rows).
    rows : sequence of dict
        Grid rows (``Grid.rows``): ``case_id`` and every axis.
    settings : SweepSettings
        Methods, base robot, flight and knee shared by every case.
    robot_axes : sequence of str
        The grid's robot-parameter axes (columns of the output).

    Returns
    -------
    dict of lists, one entry per (case, method).

    Examples
    --------
    >>> from flexspine.sweep.grid import Grid
    >>> from flexspine.sweep.engine import run_chunk, SweepSettings
    >>> g = Grid(speed=[3.5], phi_s0=[-25])
    >>> out = run_chunk(0, g.rows(), SweepSettings())
    >>> out["method"], out["status"]
    (['paper', 'full'], ['ok', 'ok'])
    """
    from flexspine.paper.coordinates import rigid_coordinates
    from flexspine.paper.fullmodel import simulate_full_model, stage_times, takeoff_plan
    from flexspine.paper.rigid import rigid_flight, solve_toe_position
    from flexspine.paper.table5 import Table5Case
    from flexspine.paper.torques import rigid_torques

    methods = [METHODS[m] for m in settings.methods]
    base = dict(settings.robot)
    cache: Dict[Any, Any] = {}
    prepared: List[Tuple[Mapping[str, Any], Optional[CaseContext], Optional[str], Dict[str, Any]]] = []
    ctx: Optional[CaseContext]
    for row in rows:
        info: Dict[str, Any] = {}
        try:
            params = dict(base)
            params.update({n: float(row[n]) for n in ROBOT_AXES if n in row})
            robot = _robot(tuple(sorted(params.items())))
            inputs = case_inputs(row)
            info["c_spec"] = row["c"] if isinstance(row["c"], str) else "value"
            info["x_LA"] = float(inputs["x_LA"])      # the requested values, kept in a failed case's rows
            if inputs["c"] != "solve":
                info["c"] = float(inputs["c"])
            rkey = ("rigid", tuple(sorted(params.items())), tuple(sorted((k, str(v)) for k, v in inputs.items())))
            if rkey not in cache:
                try:
                    c = inputs["c"]
                    if c == "solve":
                        probe = Table5Case(index=0, **{**inputs, "c": 0.0})
                        c = solve_toe_position(probe, robot=robot)
                    case = Table5Case(index=0, **{**inputs, "c": float(c)})
                    rf = rigid_flight(case, robot=robot)
                    start = rigid_coordinates(rf, t=np.array([0.0]), knee=settings.knee)
                    cache[rkey] = (case, rf, start, None)
                except Exception as err:  # a case whose rigid plan does not exist
                    cache[rkey] = (None, None, None, _reason(err))
            case, rf, start, rigid_error = cache[rkey]
            if rigid_error is not None:
                raise _CaseFailure(rigid_error)
            info["c"] = float(case.c)
            info["x_LA"] = float(case.x_LA)
            dt = float(row["dt"])
            tkey = ("torques", rkey, dt, row["torques"])
            if tkey not in cache:
                cache[tkey] = rigid_torques(rf, variant=row["torques"], t=stage_times(float(rf.T_TO), dt),
                                            knee=settings.knee)
            phi = None if float(row["phi_s0"]) == 0.0 else math.radians(float(row["phi_s0"]))
            # one plan per start angle and spine mode (eq. 21's k_s; the k_s axis replaces it below); the
            # rigid trunk's plan does not depend on the spine mode either: its cases share one plan
            # object, simulated and finished once
            pkey = ("plan", tkey, phi, row["spine"] if phi is not None else "locked")
            if pkey not in cache:
                cache[pkey] = takeoff_plan(rf, phi, dt=dt, spine=row["spine"], torques=row["torques"], robot=robot,
                                           knee=settings.knee, rigid_torques_result=cache[tkey], rigid_start=start)
            plan = cache[pkey]
            kind, value = parse_stiffness(row["k_s"])
            if phi is not None:
                law_k = plan.k_s                                   # eq. 21
                k_s = law_k * value if kind == "law" else value
                if k_s != plan.k_s:
                    motion = dataclasses.replace(plan.spine_motion, k_s=k_s)
                    rkey_k = ("robot_k", id(robot), k_s)
                    if rkey_k not in cache:
                        cache[rkey_k] = robot.replace(k_s=k_s)
                    plan = dataclasses.replace(plan, robot=cache[rkey_k], k_s=k_s, spine_motion=motion)
                info["k_s"] = plan.k_s
                info["k_s_factor"] = k_s / law_k
            ctx = CaseContext(row=dict(row), case=case, robot=robot, rigid=rf, phi=phi, plan=plan, dt=dt,
                              knee=settings.knee, cache=cache)
            prepared.append((row, ctx, None, info))
        except Exception as err:
            prepared.append((row, None, _reason(err), info))

    # one batched take-off simulation per robot model
    needs_sim = any(m.needs_simulation for m in methods)
    trajs: Dict[int, Any] = {}
    if needs_sim:
        # grouped by robot model (base robot and k_s, not the Robot object: eq. 21's k_s is the same
        # for every start angle of a rigid plan, and takeoff_plan makes one Robot per plan), so that
        # simulate_many gets many runs and fills its four-run lanes
        groups: Dict[Tuple[int, float, float], List[int]] = {}
        for i, (_, ctx, _err, _) in enumerate(prepared):
            if ctx is not None:
                groups.setdefault((id(ctx.robot), float(ctx.plan.robot.k_s), ctx.dt), []).append(i)
        for (_, _, dt), idx_all in groups.items():
            # cases that share a plan object (the rigid trunk's) are simulated once
            first: Dict[int, int] = {}
            for i in idx_all:
                first.setdefault(id(prepared[i][1].plan), i)  # type: ignore[union-attr]
            idx = list(first.values())
            plans = [prepared[i][1].plan for i in idx]  # type: ignore[union-attr]
            runs = [{"q0": p.q0, "qd0": p.qd0, "t_end": p.T_TO, "t0": 0.0, "constraints": list(p.constraints),
                     "torques": (p.torque_times, p.torque_values)} for p in plans]
            failed: Dict[int, str] = {}
            try:
                out = plans[0].robot.simulate_many(runs, dt=dt, events=(), stabilization=0.0, project=True)
                for i, tr in zip(idx, out):
                    trajs[i] = tr
            except Exception:
                for i, run in zip(idx, runs):       # find the failing runs one by one
                    try:
                        trajs[i] = plans[0].robot.simulate_many([run], dt=dt, events=(), stabilization=0.0,
                                                                project=True)[0]
                    except Exception as err:
                        failed[i] = _reason(err)
            for i in idx_all:
                j = first[id(prepared[i][1].plan)]  # type: ignore[union-attr]
                if j in failed:
                    row, ctx, _, info = prepared[i]
                    prepared[i] = (row, None, failed[j], info)
                else:
                    trajs[i] = trajs[j]

    # the batched methods of the cases that share a take-off grid, in one pass (batch.finish_group)
    batched = _finish_batched(prepared, trajs, methods, settings) if needs_sim else {}
    per_case = [m for m in methods if m.name not in _BATCH_NAMES]
    needs_full = any(m.needs_simulation for m in per_case)

    cols = _empty_columns(robot_axes)
    for i, (row, ctx, failure, info) in enumerate(prepared):
        done = batched.get(i)
        if ctx is not None and needs_sim and (done is None or needs_full):
            try:
                ctx.full = simulate_full_model(ctx.plan, flight_cap=settings.flight_cap, y_LA=float(ctx.case.y_LA),
                                               stabilization=0.0, takeoff_traj=trajs[i], flight=settings.flight)
            except Exception as e:
                failure = _reason(e)
        for m in methods:
            metrics: Mapping[str, Any] = {}
            status, reason = "ok", ""
            if done is not None and m.name in done:
                metrics, status, reason = done[m.name]
            elif failure is not None or ctx is None:
                status, reason = "failed", failure or "not prepared"
            else:
                try:
                    metrics = m.run(ctx)
                    if m.status is not None:
                        status, reason = m.status(ctx, metrics)
                except Exception as e:
                    status, reason = "failed", _reason(e)
            _append(cols, chunk, row, m.name, status, reason, info, metrics, robot_axes)
    return cols


#: Methods that :func:`flexspine.sweep.batch.finish_group` computes for a whole group of cases.
_BATCH_NAMES = ("paper", "full")


def _finish_batched(prepared: List[Tuple[Mapping[str, Any], Optional[CaseContext], Optional[str], Dict[str, Any]]],
                    trajs: Mapping[int, Any], methods: Sequence[Any], settings: SweepSettings
                    ) -> Dict[int, Dict[str, Tuple[Mapping[str, Any], str, str]]]:
    """(metrics, status, reason) of the batched methods per prepared case index.

    Cases are grouped by robot, rigid plan and RK4 step (one take-off grid); a case whose
    plan object another case shares (the rigid trunk's) is computed once.  A group that
    :func:`~flexspine.sweep.batch.finish_group` cannot take is left out (its cases run
    through the per-case functions, which also name a failing case's error).
    """
    from .batch import finish_group

    names = [m.name for m in methods if m.name in _BATCH_NAMES and id(METHODS.get(m.name)) == id(m)]
    if not names or settings.flight != "closed_form" or not BATCH_ENABLED:
        return {}
    groups: Dict[Tuple[int, int, float], Dict[int, List[int]]] = {}
    for i, (_, ctx, err, _) in enumerate(prepared):
        if ctx is not None and err is None and i in trajs:
            g = groups.setdefault((id(ctx.robot), id(ctx.rigid), float(ctx.dt)), {})
            g.setdefault(id(ctx.plan), []).append(i)
    out: Dict[int, Dict[str, Tuple[Mapping[str, Any], str, str]]] = {}
    for g in groups.values():
        heads = [idx[0] for idx in g.values()]
        try:
            res = finish_group([prepared[i][1] for i in heads], [trajs[i] for i in heads], names,
                               flight_cap=settings.flight_cap)
        except Exception:  # the per-case path runs these cases (and reports their errors)
            continue
        for idx, r in zip(g.values(), res):
            for i in idx:
                out[i] = r
    return out


#: Switch for the batched finish (False: every case through the per-case functions; the
#: tests compare both).
BATCH_ENABLED = True


def _append(cols: Dict[str, List[Any]], chunk: int, row: Mapping[str, Any], method: str, status: str, reason: str,
            info: Mapping[str, Any], metrics: Mapping[str, Any], robot_axes: Sequence[str]) -> None:
    if isinstance(metrics, SummaryRecord):
        metrics = metrics.as_dict()
    phi = float(row["phi_s0"])
    kind, value = parse_stiffness(row["k_s"])
    # the verdict: a failed case has no valid result; otherwise the method's own (None: it gives none)
    if status == "failed":
        feasible: Optional[bool] = False
        verdict: Optional[str] = f"failed: {reason}"
    elif metrics.get("infeasible_reason") is not None:
        verdict = str(metrics["infeasible_reason"])
        feasible = not verdict
    else:
        feasible, verdict = None, None
    ident = {
        "case_id": int(row["case_id"]), "chunk": int(chunk), "method": method, "status": status, "reason": reason,
        "feasible": feasible, "infeasible_reason": verdict,
        "speed": float(row["speed"]), "phi_s0": phi, "trunk": "rigid" if phi == 0.0 else "flexible",
        "k_s_spec": str(row["k_s"]) if phi != 0.0 else RIGID_K_S_SPEC,
        "k_s_factor": float(info.get("k_s_factor", math.nan)),
        "k_s": float(info.get("k_s", math.nan)), "c": float(info.get("c", math.nan)),
        "c_spec": info.get("c_spec", str(row["c"])), "theta_LA": float(row["theta_LA"]),
        "x_LA": float(info.get("x_LA", math.nan)), "y_LA": float(row["y_LA"]), "h": float(row["h"]),
        "v_STy": float(row["v_STy"]), "dt": float(row["dt"]), "spine": "locked" if phi == 0.0 else row["spine"],
        "torques": row["torques"],
    }
    for name, (typ, _) in _columns(tuple(robot_axes)).items():
        if name in ident:
            cols[name].append(ident[name])
        elif name in robot_axes:
            cols[name].append(float(row[name]))
        else:
            v = metrics.get(name)
            if v is None:
                cols[name].append(math.nan if typ == "f" else None)
            elif typ == "f":
                cols[name].append(float(v))
            elif typ == "b":
                cols[name].append(bool(v))
            else:
                cols[name].append(str(v))
