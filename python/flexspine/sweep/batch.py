"""The scalar metrics of many simulated take-offs at once: one numpy pass per take-off grid.

:func:`finish_group` computes, for the cases of one chunk that share a take-off time grid
and a robot (one rigid plan and RK4 step; the spine stiffness may differ), the summary
rows of the ``"paper"`` and ``"full"`` methods from their simulated take-offs
(``Robot.simulate_many``), without building the per-case time-series objects
(``FullPhase``, ``PaperPhase``, ``EnergySeries``).  The arithmetic is the one of the
per-case functions, in the same order:

* ``fullmodel.simulate_full_model`` (``flight="closed_form"``): the recorded take-off,
  its energy books, the plastic lift-off lock (``Robot.impact`` on the stack of lift-off
  states), the locked robot's free flight in closed form (``freeflight.free_flight``:
  the same grid, touch-down rule and root search) or the one-sample record of a robot
  that does not leave the ground;
* ``flexible.full_method`` and ``flexible.method_summary``, and the run's verdict
  ``FullModelResult.infeasible_reason`` (``methods.run_verdict`` on the stacked toe
  heights of the take-off and the closed-form flight);
* ``flexible.paper_synthesis`` (eq. 24-26 and eq. 9) for the flexible trunk (the rigid
  trunk's paper method is the rigid plan, shared by the cases of the plan).

The kinematics run once per group on the stack of all its states (``Robot`` methods take
``(N, 12)`` stacks); the cumulative integrals of all cases and quantities are one matrix
pass on the shared grid (the weights of ``numerics.integrals.cumulative_integral``).  The rows equal
the per-case path to round-off (tests/test_sweep.py compares them; docs/sweep.md).
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Sequence, Tuple

import numpy as np

from ..paper.energy import dot_rows, full_model_energy_rows
from ..paper.freeflight import touchdown_rows
from ..paper.fullmodel import TAKEOFF_ROWS
from ..paper.flexible import summary_columns, summary_rows, synthesis_rows, synthesis_summaries
from ..paper.records import FullModelSummary

__all__ = ["finish_group", "cumulative_integral_rows", "BatchUnsupported"]

_LOCKED = tuple(range(3, 12))
_TOE_NAMES = ("FL", "FR", "BL", "BR")


class BatchUnsupported(Exception):
    """The group cannot be finished in one pass (the caller runs its cases one by one)."""


def cumulative_integral_rows(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``numerics.integrals.cumulative_integral(t, row)`` of every row of ``y``, in one pass.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Increasing times [s] (n >= 3).
    y : ndarray, shape (r, n)
        Samples, one quantity per row.

    Returns
    -------
    ndarray, shape (r, n)
        The integral from ``t[0]`` to each ``t[i]``, row by row; equal bit for bit to
        ``cumulative_integral`` of each row.

    Raises
    ------
    BatchUnsupported
        For a grid with fewer than 3 samples or repeated times.

    Examples
    --------
    >>> from flexspine.numerics.integrals import cumulative_integral
    >>> t = np.linspace(0.0, 1.0, 9)
    >>> y = np.vstack([t ** 3, np.cos(t)])
    >>> out = cumulative_integral_rows(t, y)
    >>> bool(np.array_equal(out[1], cumulative_integral(t, y[1])))
    True
    """
    from flexspine.numerics.integrals import cumulative_integral_rows as rows

    t = np.asarray(t, dtype=float)
    h = np.diff(t)
    if t.ndim != 1 or len(t) < 3 or not np.all(h > 0.0):
        raise BatchUnsupported("the take-off grid must have >= 3 increasing samples")
    return rows(t, y)


#: ``einsum("ij,ij->i")`` over the last axis of stacks, each row as the 2-D call (bit for bit).
_dot_rows = dot_rows


def finish_group(ctxs: Sequence[Any], trajs: Sequence[Any], names: Sequence[str], *,
                 flight_cap: float) -> List[Dict[str, Tuple[Any, str, str]]]:
    """The ``"paper"`` and ``"full"`` rows of cases sharing one take-off grid and robot.

    Parameters
    ----------
    ctxs : sequence of flexspine.sweep.methods.CaseContext
        The cases (one rigid plan and RK4 step; the spine mode, start angle and
        stiffness may differ).
    trajs : sequence of flexspine.Trajectory
        Their simulated take-offs, in the order of ``ctxs``.
    names : sequence of str
        The methods wanted, a subset of ``("paper", "full")``.
    flight_cap : float
        Longest flight [s] (``simulate_full_model(flight_cap=...)``).

    Returns
    -------
    list of dict
        Per case: method name -> ``(metrics, status, reason)`` as ``Method.run`` and
        ``Method.status`` give them.

    Raises
    ------
    BatchUnsupported
        If the cases do not share a grid and robot, or a case needs the per-case path
        (its error message is the per-case one).

    Examples
    --------
    >>> from flexspine.sweep.grid import Grid
    >>> from flexspine.sweep.engine import SweepSettings, run_chunk
    >>> rows = run_chunk(0, Grid(speed=[3.5], phi_s0=[-25]).rows(), SweepSettings())
    >>> rows["method"], rows["status"]                    # run_chunk finishes through finish_group
    (['paper', 'full'], ['ok', 'ok'])
    """
    from flexspine import JointLock
    from flexspine.ground import BELOW_GROUND_TOL
    from flexspine.paper.fullmodel import _FRONT_TOES, _crossing_time

    from .methods import run_verdict, takeoff_verdict

    B = len(ctxs)
    if B == 0:
        return []
    robot = ctxs[0].robot
    dt = float(ctxs[0].dt)
    t = np.asarray(trajs[0].t, dtype=float)
    n = len(t)
    for ctx, tr in zip(ctxs, trajs):
        if ctx.robot is not robot or float(ctx.dt) != dt or ctx.rigid is not ctxs[0].rigid:
            raise BatchUnsupported("the cases of a group must share the robot, the rigid plan and dt")
        tt = np.asarray(tr.t)
        if len(tt) != n or not np.array_equal(tt, t) or getattr(tr, "event", "t_end") != "t_end":
            raise BatchUnsupported("the take-offs of a group must share their time grid")
    plans = [c.plan for c in ctxs]
    k_s = np.array([float(p.robot.k_s) for p in plans])
    spine = [p.spine for p in plans]
    has_row = np.array([s in ("prescribed", "locked") for s in spine])
    for p, tr in zip(plans, trajs):
        m = np.asarray(tr.multipliers).reshape(n, -1).shape[1]
        if m != (9 if p.spine in ("prescribed", "locked") else 8):
            raise BatchUnsupported("unexpected constraint rows")

    Q = np.stack([np.asarray(tr.q, dtype=float) for tr in trajs])                   # (B, n, 12)
    QD = np.stack([np.asarray(tr.qd, dtype=float) for tr in trajs])
    U = np.stack([np.asarray(tr.u, dtype=float).reshape(n, 8) for tr in trajs])     # (B, n, 8)
    M = np.zeros((B, n, 9))
    for b, tr in enumerate(trajs):
        mb = np.asarray(tr.multipliers, dtype=float).reshape(n, -1)
        M[b, :, :mb.shape[1]] = mb
    TF = np.stack([np.asarray(tr.toe_forces, dtype=float) for tr in trajs])         # (B, n, 4, 2)
    force = TF.sum(axis=2)                                                          # (B, n, 2)

    # --- the take-off record (fullmodel._record): kinematics on the stack of all states
    Qf, QDf = Q.reshape(B * n, 12), QD.reshape(B * n, 12)
    terms = robot._motion_samples(Qf, QDf)                                          # one kinematics pass
    com = terms["trunk_com"].reshape(B, n, 2)
    com_vel = terms["trunk_com_velocity"].reshape(B, n, 2)
    toes = terms["toe_positions"].reshape(B, n, 4, 2)
    toe_vel = terms["toe_velocities"].reshape(B, n, 4, 2)
    trans = np.asarray(terms["translational"], dtype=float).reshape(B, n)
    rot = np.asarray(terms["rotational"], dtype=float).reshape(B, n)
    grav = np.asarray(terms["gravity"], dtype=float).reshape(B, n)
    spring = 0.5 * k_s[:, None] * Q[:, :, 3] * Q[:, :, 3]                           # k_s phi_S^2 / 2, as the core

    # the energy books of the take-off (energy.full_model_energy_rows, the per-case function's own), rows:
    # toes BL x, BL y, BR x, BR y, joints 4..7 and the spine where it is held
    present = np.ones((B, 9), dtype=bool)
    present[:, 8] = has_row
    books = full_model_energy_rows(t, QD, U, M, TAKEOFF_ROWS, present=present, toe_velocities=toe_vel,
                                   terms={"translational": trans, "rotational": rot, "gravity": grav, "spring": spring})
    w_u, w_c = books["work_torques"], books["work_constraints"]
    total, residual_to = books["total"], books["residual"]
    kin = trans + rot
    impulse = cumulative_integral_rows(t, np.concatenate([force[:, :, 0], force[:, :, 1]]))[:, -1]
    want_paper = "paper" in names
    flex = [b for b in range(B) if ctxs[b].phi is not None]
    m0, g = float(robot.m0), float(robot.g)
    if want_paper and flex:
        P = _paper_takeoff(ctxs, flex, t)

    # --- lift-off: lock joints 3..11 (a plastic impact), release the toes
    q_lo, qd_before = Q[:, -1].copy(), QD[:, -1].copy()
    t_lo = float(t[-1])
    locks = [JointLock(i, angle=0.0) for i in _LOCKED]
    # the lock angles only enter the position check, which holds by construction (angle = q_lo)
    qd_after = np.asarray(robot.impact(q_lo, qd_before, locks, t=t_lo, tolerance=math.inf), dtype=float).reshape(B, 12)
    ke_before = np.asarray(robot.energy(q_lo, qd_before)[0], dtype=float).reshape(B)
    ke_after = np.asarray(robot.energy(q_lo, qd_after)[0], dtype=float).reshape(B)
    loss = ke_before - ke_after
    toe_v = np.asarray(robot.toe_velocities(q_lo, qd_after), dtype=float).reshape(B, 4, 2)
    back_vy = np.max(toe_v[:, 2:4, 1], axis=1)
    lifts = back_vy > 0.0
    lift_idx = np.nonzero(lifts)[0]
    if lift_idx.size:
        q0c = qd_after[lift_idx]
        if np.any(np.max(np.abs(q0c[:, 3:]), axis=1) > 1e-9 * np.maximum(1.0, np.max(np.abs(q0c), axis=1))):
            raise BatchUnsupported("a lift-off leaves a locked joint moving")

    # --- the flight
    fl = _flight(robot, q_lo, qd_after, t_lo, lifts, k_s, dt, flight_cap)
    work0_u = w_u[:, -1]
    work0_c = w_c[:, -1] - loss
    fl_total = fl["total"]                                           # (B, K) padded
    fl_ref = fl["total0"] - work0_u - work0_c
    fl_res = fl_total - fl_ref[:, None] - (work0_u + work0_c)[:, None]
    valid = fl["valid"]
    fl_res_max = np.max(np.where(valid, np.abs(fl_res), -np.inf), axis=1)
    res_to_max = np.max(np.abs(residual_to), axis=1)
    energy_residual = np.maximum(res_to_max, fl_res_max)
    last = fl["last"]                                                  # index of the last flight sample
    ar = np.arange(B)

    impulse_xy = np.stack([impulse[:B], impulse[B:]], axis=1)                      # (B, 2) [N s]

    out: List[Dict[str, Tuple[Any, str, str]]] = [dict() for _ in range(B)]
    if "full" in names:
        front_h = toes[:, :, list(_FRONT_TOES), 1]                    # (B, n, 2)
        front_below = np.min(front_h, axis=2) < -BELOW_GROUND_TOL
        c_toe = np.array([float(p.constraints[0].point[0]) for p in plans])
        back = toes[:, :, 2:4, :]
        dx = back[..., 0] - c_toe[:, None, None]
        dy = back[..., 1] - 0.0
        drift = np.max(np.sqrt(dx * dx + dy * dy).reshape(B, -1), axis=1)
        # spine error against eq. 22 (prescribed), 0 (locked); nan when passive
        target = np.zeros((B, n))
        for b, p in enumerate(plans):
            if p.spine == "prescribed" and p.spine_motion is not None:
                target[b] = _angles(p.spine_motion, t)[0]
        spine_error = np.max(np.abs(Q[:, :, 3] - target), axis=1)
        spine_error = np.where([p.spine == "prescribed" and p.spine_motion is not None or p.spine == "locked"
                                for p in plans], spine_error, np.nan)
        kb = last
        y_lo = com[:, -1, 1]
        # the summary's definitions (flexible.summary_columns), then the full model's own scalars
        values = summary_columns(
            t, {"com": com, "com_vel": com_vel, "force": force, "impulse": impulse_xy, "phi_B_LO": Q[:, -1, 2],
                "kinetic": kin, "total": total, "residual": residual_to, "spring_ST": spring[:, 0],
                "work_torques": w_u[:, -1], "work_constraints": w_c[:, -1], "work_ground": np.zeros(B)},
            {"t": fl["t"], "com_x": fl["com_x"], "com_y": fl["com_y"], "residual": fl_res, "valid": valid,
             "last": kb, "com_vel0": fl["com_vel0"], "phi_B_end": fl["phi_B"][ar, kb], "phi_F_end": fl["phi_F"][ar, kb],
             "total_end": fl_total[ar, kb]}, m0=m0, g=g)
        values.update({
            "spine_angle_LO_deg": np.degrees(Q[:, -1, 3]),
            "v_LOx_before_impact": com_vel[:, -1, 0], "v_LOy_before_impact": com_vel[:, -1, 1],
            "impact_energy_loss": loss,
            "touchdown_time": np.asarray(fl["t_td"], dtype=float),
            "front_toe_min_height": np.min(front_h.reshape(B, -1), axis=1),
            "front_toe_below_fraction": np.mean(front_below, axis=1),
            "back_toe_vy_after_impact": back_vy,
            "toe_drift": drift, "spine_error": spine_error,
            "peak_spine_torque": np.where(has_row, np.max(np.abs(M[:, :, 8]), axis=1), 0.0),
            "energy_residual_max": energy_residual,
            "peak_back_hip_torque": np.max(np.abs(U[:, :, [4, 6]]).reshape(B, -1), axis=1),
            "peak_back_knee_torque": np.max(np.abs(U[:, :, [5, 7]]).reshape(B, -1), axis=1),
        })
        summaries = summary_rows(values)
        flags = {"front_toe_below": np.any(front_below, axis=1).tolist(),
                 "front_toe_below_at_start": front_below[:, 0].tolist(),
                 "front_toe_below_at_liftoff": front_below[:, -1].tolist(),
                 "front_toe_below_flight": fl["front_below"].tolist(), "left_ground": lifts.tolist()}
        for b in range(B):
            p = plans[b]
            k1 = int(kb[b]) + 1
            row = summaries[b]
            s = FullModelSummary(
                **row, **{k: v[b] for k, v in flags.items()},
                infeasible_reason=run_verdict(t, toes[b, :, :, 1], fl["end"][b], float(back_vy[b]),
                                              fl["t"][b, :k1], fl["toe_y"][b, :k1]),
                flight_end=fl["end"][b], touchdown_toe=fl["toe"][b],
                com_criterion_time=_crossing_time(fl["t"][b, :k1], fl["com_y"][b, :k1],
                                                  float(y_lo[b]) + float(ctxs[b].case.y_LA)),
                spine=p.spine, torques=p.torques)
            if lifts[b]:
                out[b]["full"] = (s, "ok", "")
            else:
                out[b]["full"] = (s, "no_liftoff",
                                  "the lift-off impact leaves the back toes moving into the ground: no flight")
    if want_paper:
        for b in range(B):
            if ctxs[b].phi is None:
                from .methods import METHODS

                out[b]["paper"] = (METHODS["paper"].run(ctxs[b]), "ok", "")
        if flex:
            _paper_finish(ctxs, flex, t, force, robot, P, impulse_xy, out, m0, g)
            for b in flex:                  # the verdict of the take-off whose ground force it uses
                metrics, status, _ = out[b]["paper"]
                if status == "ok":
                    metrics.infeasible_reason = takeoff_verdict(t, toes[b, :, :, 1])
    return out


_ANGLES: Dict[Tuple[float, float, float, bytes], Tuple[np.ndarray, np.ndarray]] = {}


def _angles(motion: Any, t: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """``(motion.angle(t), motion.rate(t))`` (eq. 22), kept for the grids of a chunk."""
    key = (motion.phi_s0, motion.f_flex, motion.beta_flex, t.tobytes())
    hit = _ANGLES.get(key)
    if hit is None:
        if len(_ANGLES) > 256:
            _ANGLES.clear()
        hit = _ANGLES[key] = (motion.angle(t), motion.rate(t))
    return hit


def _paper_takeoff(ctxs: Sequence[Any], flex: List[int], t: np.ndarray) -> Dict[str, Any]:
    """Eq. 22 of the flexible cases ``flex`` on the take-off grid (kept per chunk, :func:`_angles`)."""
    phi_s, rate_s = [], []
    for b in flex:
        a, r = _angles(ctxs[b].plan.spine_motion, t)
        phi_s.append(a)
        rate_s.append(r)
    return {"phi_s": np.stack(phi_s), "rate_s": np.stack(rate_s)}


def _paper_finish(ctxs, flex, t, force, robot, P, impulse_xy, out, m0, g) -> None:
    """The paper's method of the flexible cases ``flex`` of a group: ``flexible.synthesis_rows`` and
    ``synthesis_summaries``, the functions ``paper_synthesis`` runs for one case."""
    from flexspine.numerics.integrals import cumulative_integral
    from flexspine.paper.torques import rigid_torques

    ctx0 = ctxs[flex[0]]
    rf, case = ctx0.rigid, ctx0.case
    lam = force[flex]
    torques = {ctxs[b].plan.torques for b in flex}
    grids = {}
    for tq in torques:
        key = ("grid", id(rf), tq, len(t), float(t[-1]))
        if key not in ctx0.cache:        # the key and value of methods._paper's cache
            tqr = rigid_torques(rf, variant=tq, t=t, knee=ctx0.knee)
            ctx0.cache[key] = (tqr, tqr)
        rg, tg = ctx0.cache[key]
        wkey = ("paper_w_u", key)
        if wkey not in ctx0.cache:
            p_u = np.einsum("ij,ij->i", np.asarray(tg.u, dtype=float), np.asarray(tg.qd, dtype=float)[:, 4:])
            ctx0.cache[wkey] = cumulative_integral(t, p_u)
        grids[tq] = (rg, ctx0.cache[wkey])
    rg = grids[ctx0.plan.torques][0]
    w_u = np.stack([grids[ctxs[b].plan.torques][1] for b in flex])                 # (F, n)
    start_com = np.stack([np.asarray(ctxs[b].plan.start.com, dtype=float) for b in flex])
    k_s = np.array([float(ctxs[b].plan.spine_motion.k_s) for b in flex])
    rows = synthesis_rows(t, lam, P["phi_s"], P["rate_s"], rg, w_u, start_com, k_s, case=case, dt=float(ctx0.dt),
                          robot=robot)
    summaries = synthesis_summaries(t, lam, rows, m0=m0, g=g, impulse=impulse_xy[flex])
    for i, b in enumerate(flex):
        if i in rows["errors"]:
            out[b]["paper"] = ({}, "failed", f"ValueError: {rows['errors'][i]}")
        else:
            out[b]["paper"] = (summaries[i], "ok", "")


def _flight(robot: Any, q_lo: np.ndarray, qd_after: np.ndarray, t_lo: float, lifts: np.ndarray, k_s: np.ndarray,
            dt: float, cap: float) -> Dict[str, Any]:
    """The flight record's summaries per case, padded to the longest flight.

    Lifting cases: ``free_flight``'s closed form; the others the one-sample record at
    lift-off (``fullmodel._Still``).  Returns arrays (B, K) ``t``, ``com_x``, ``com_y``,
    ``phi_B``, ``phi_F``, ``total`` and ``valid``; (B, K, 4) ``toe_y`` (toe heights, FL,
    FR, BL, BR); (B,) ``last``, ``total0``,
    ``com_y_max``, ``front_below``; (B, 2) ``com_vel0``; lists ``end``, ``toe``, ``t_td``.
    """
    from flexspine.ground import BELOW_GROUND_TOL

    B = len(q_lo)
    g = float(robot.g)
    n_steps = max(1, int(math.ceil(cap / dt - 1e-9)))
    h = cap / n_steps
    tau_grid = np.arange(n_steps + 1, dtype=float) * h
    tau_grid[-1] = cap
    L_idx = np.nonzero(lifts)[0]
    S_idx = np.nonzero(~lifts)[0]
    res: Dict[str, Any] = {"end": [None] * B, "toe": [None] * B, "t_td": [math.nan] * B}
    nkeep = np.ones(B, dtype=int)
    tau_e_all = np.zeros(B)
    if L_idx.size:
        q0, qd0 = q_lo[L_idx], qd_after[L_idx]
        w = qd0[:, 2].copy()
        G0 = np.asarray(robot.com(q0), dtype=float).reshape(-1, 2)
        vG = np.asarray(robot.com_velocity(q0, qd0), dtype=float).reshape(-1, 2)
        e0 = robot._motion_samples(q0, qd0)                                     # one kinematics pass
        toes0, tc0 = e0["toe_positions"], e0["trunk_com"]
        d = toes0 - G0[:, None, :]
        j, toe, tau_e = touchdown_rows(G0[:, 1], vG[:, 1], w, d, tau_grid, g)
        for k, b in enumerate(L_idx):
            if j[k] >= 0:
                res["end"][b], res["toe"][b] = "touchdown", _TOE_NAMES[int(toe[k])]
                res["t_td"][b] = float(t_lo + tau_e[k])
                nkeep[b] = int(j[k]) + 2
            else:
                res["end"][b] = "cap"
                nkeep[b] = n_steps + 1
            tau_e_all[b] = tau_e[k]
    K = int(np.max(nkeep))
    kidx = np.arange(K)
    tau = np.broadcast_to(tau_grid[:K], (B, K)).copy()
    tau[np.arange(B), nkeep - 1] = tau_e_all
    valid = kidx[None, :] < nkeep[:, None]
    out_t = t_lo + tau
    com_x = np.zeros((B, K))
    com_y = np.zeros((B, K))
    phi_B = np.zeros((B, K))
    phi_F = np.zeros((B, K))
    total = np.zeros((B, K))
    total0 = np.zeros(B)
    com_vel0 = np.zeros((B, 2))
    front_below = np.zeros(B, dtype=bool)
    toe_all = np.zeros((B, K, 4))
    if L_idx.size:
        tl = tau[L_idx]
        s, c = np.sin(w[:, None] * tl), np.cos(w[:, None] * tl)
        Gx = G0[:, 0:1] + vG[:, 0:1] * tl
        Gy = G0[:, 1:2] + vG[:, 1:2] * tl - 0.5 * g * tl * tl
        vGy_t = vG[:, 1:2] - g * tl
        r = tc0 - G0
        rel_x = c * r[:, 0:1] - s * r[:, 1:2]
        rel_y = s * r[:, 0:1] + c * r[:, 1:2]
        com_x[L_idx] = Gx + rel_x
        com_y[L_idx] = Gy + rel_y
        com_vel0[L_idx, 0] = vG[:, 0] + w * (-rel_y[:, 0])
        com_vel0[L_idx, 1] = vGy_t[:, 0] + w * rel_x[:, 0]
        pb = q0[:, 2:3] + w[:, None] * tl
        phi_B[L_idx] = pb
        phi_F[L_idx] = pb + q0[:, 3:4]
        rt = toes0 - G0[:, None, :]                                          # every toe (free_flight's carried)
        toe_y4 = Gy[:, :, None] + (s[:, :, None] * rt[:, None, :, 0] + c[:, :, None] * rt[:, None, :, 1])
        toe_all[L_idx] = toe_y4
        toe_y = toe_y4[:, :, 0:2]                                            # front toes
        lv = valid[L_idx]
        front_below[L_idx] = np.any((np.min(toe_y, axis=2) < -BELOW_GROUND_TOL) & lv, axis=1)
        mass = float(robot.total_mass)
        vx_t = np.broadcast_to(vG[:, 0:1], tl.shape)
        speed2 = vx_t ** 2 + vGy_t ** 2
        vGvG = np.array([float(v @ v) for v in vG])
        tr = np.asarray(e0["translational"], dtype=float).reshape(-1)
        ro = np.asarray(e0["rotational"], dtype=float).reshape(-1)
        gr = np.asarray(e0["gravity"], dtype=float).reshape(-1)
        sp = 0.5 * k_s[L_idx] * q0[:, 3] * q0[:, 3]
        e_trans = tr[:, None] + 0.5 * mass * (speed2 - vGvG[:, None])
        e_grav = gr[:, None] + mass * g * (Gy - G0[:, 1:2])
        total[L_idx] = (e_trans + ro[:, None]) + (e_grav + sp[:, None])
        total0[L_idx] = e_trans[:, 0] + ro + e_grav[:, 0] + sp
    if S_idx.size:
        qs, qds = q_lo[S_idx], qd_after[S_idx]
        es = robot._motion_samples(qs, qds)                                     # one kinematics pass
        cs, cvs, ts = es["trunk_com"], es["trunk_com_velocity"], es["toe_positions"]
        tr = np.asarray(es["translational"], dtype=float).reshape(-1)
        ro = np.asarray(es["rotational"], dtype=float).reshape(-1)
        gr = np.asarray(es["gravity"], dtype=float).reshape(-1)
        sp = 0.5 * k_s[S_idx] * qs[:, 3] * qs[:, 3]
        com_x[S_idx, 0], com_y[S_idx, 0] = cs[:, 0], cs[:, 1]
        com_vel0[S_idx] = cvs
        phi_B[S_idx, 0] = qs[:, 2]
        phi_F[S_idx, 0] = qs[:, 2] + qs[:, 3]
        total[S_idx, 0] = (tr + ro) + (gr + sp)
        total0[S_idx] = tr + ro + gr + sp
        front_below[S_idx] = np.min(ts[:, 0:2, 1], axis=1) < -BELOW_GROUND_TOL
        toe_all[S_idx, 0] = ts[:, :, 1]
        for b in S_idx:
            res["end"][b], res["toe"][b], res["t_td"][b] = "no_liftoff", None, t_lo
        out_t[S_idx, 0] = t_lo
    res.update({"t": out_t, "com_x": com_x, "com_y": com_y, "phi_B": phi_B, "phi_F": phi_F, "total": total,
                "total0": total0, "valid": valid, "last": nkeep - 1, "com_vel0": com_vel0,
                "com_y_max": np.max(np.where(valid, com_y, -np.inf), axis=1), "front_below": front_below,
                "toe_y": toe_all})
    return res
