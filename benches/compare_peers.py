#!/usr/bin/env python
"""flexspine against Pinocchio and MuJoCo on the same states, in one run.

Usage (from the repository root, after ``maturin develop --release``)::

    /work/venv/bin/python benches/compare_peers.py                 # 20,000 states
    /work/venv/bin/python benches/compare_peers.py --quick         # small smoke run
    /work/venv/bin/python benches/compare_peers.py --json out.json

Pairs timed (model: BQR3 of Table 4 with a spine spring, the same model in every
library; see tests/reference/ for the Pinocchio and MuJoCo builds and their checks):

1. ``mcg``: flexspine batched M + C + G (``robot.dynamics_terms(Q, QD, out=...)``, the
   fused call that fills all three for (N, 12) stacks into preallocated arrays, as
   Pinocchio fills its ``data``; ``mcg_alloc`` the same call returning new arrays
   (target >= 25x as well), ``mcg_separate``
   the three separate calls ``robot.mass_matrix(Q)``, ``robot.coriolis(Q, QD)``,
   ``robot.gravity(Q)``) vs Pinocchio's
   ``crba``, ``nonLinearEffects`` and ``computeGeneralizedGravity`` called state by
   state from Python. Target >= 25x. The ratio is taken against the strict loop (the
   three calls only, results left in Pinocchio's data); ``mcg_kept`` reports beside it
   the same loop keeping a copy of each result, as flexspine's batched call does.
2. ``inverse_dynamics``: ``robot.inverse_dynamics(Q, QD, QDD, out=...)`` vs
   ``pin.rneaInParallel(threads, ModelPool, q, v, a)``. Target >= 12x.
3. ``forward_dynamics``: ``robot.forward_dynamics(Q, QD, U, out=...)`` vs
   ``pin.abaInParallel(threads, ModelPool, q, v, tau)``. Target >= 12x.
4. ``rollout``: RK4 free-model rollouts, 64 initial states x 2,000 steps of 1e-4 s:
   ``robot.simulate(Q0, QD0, t_end=0.2, dt=1e-4, events=())`` vs
   ``mujoco.rollout.Rollout(nthread=threads).rollout(...)`` with integrator RK4.
   Steps per second (runs x steps / wall time). Target >= 12x.
5. ``takeoff``: the constrained take-off's steps per second (back toes held with
   ToeContact, front legs JointLock, spine following eq. 22, a back-leg torque table),
   64 runs x 2,000 steps, reported beside the rollout (no peer; target >= 0.8 M steps/s).
6. ``call_id``, ``call_fd``: the latency of one single-state call from Python,
   ``robot.inverse_dynamics(q, qd, qdd)`` vs ``pin.rnea(model, data, q, v, a)`` and
   ``robot.forward_dynamics(q, qd, u)`` vs ``pin.aba(model, data, q, v, tau)``, over
   the first 2,000 states one call at a time (no target: single-state calls must not
   get slower than Pinocchio's).

Pinocchio has no spine spring: its inputs get the spring force k_s phi_S added or
subtracted outside the timed region (this favours Pinocchio slightly). The MuJoCo
model carries it as joint stiffness. flexspine is run with RAYON_NUM_THREADS set to
``--threads`` (default 2), the same thread count as the peers.

Every time is the best (minimum) wall time of ``--repeat`` rounds of ``--inner``
back-to-back calls (default 5 x 10) after one warm-up call; the rounds of flexspine and
its peer alternate, so both see the same machine load, while within a round each
library runs in steady state: its data warm in the caches, and the machine's second
core busy long enough to be at full speed. On this VM a core that was idle (as the
second one is while the single-threaded Pinocchio loop runs) needs about ten calls of
a few milliseconds to come back to full speed; ``--inner 1`` times each call right after
the other library's, in that cold state (benches/RESULTS.md reports both). The
1-minute load average before and after is printed: on a busy machine the ratios are
not trustworthy.
The ``agree`` column is the worst per-state norm-wise relative difference between
flexspine's and the peer's outputs (a benchmark of different answers would mean
nothing).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable, Dict, List, Tuple

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))

TARGETS = {"mcg": 25.0, "mcg_alloc": 25.0, "inverse_dynamics": 12.0, "forward_dynamics": 12.0, "rollout": 12.0,
           "call_id": None, "call_fd": None, "id_derivatives": 10.0, "fd_derivatives": 10.0,
           "takeoff_jacobian": 2.0}

#: Target of the constrained take-off [steps/s] (no peer).
TAKEOFF_TARGET = 0.8e6


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--states", type=int, default=20000,
                    help="states per batched benchmark (default 20000)")
    ap.add_argument("--runs", type=int, default=64, help="rollout initial states (default 64)")
    ap.add_argument("--steps", type=int, default=2000, help="RK4 steps per rollout (default 2000)")
    ap.add_argument("--dt", type=float, default=1e-4, help="RK4 step [s] (default 1e-4)")
    ap.add_argument("--threads", type=int, default=2, help="threads for every library (default 2)")
    ap.add_argument("--repeat", type=int, default=5, help="timed rounds, best kept (default 5)")
    ap.add_argument("--inner", type=int, default=10,
                    help="back-to-back calls of each function per round (default 10: sustained throughput; "
                         "1 = each call right after the other library's)")
    ap.add_argument("--seed", type=int, default=2, help="random seed (default 2)")
    ap.add_argument("--k-s", type=float, default=120.0, dest="k_s",
                    help="spine spring constant of the benchmark model [N m/rad] (default 120)")
    ap.add_argument("--quick", action="store_true",
                    help="smoke run: 2000 states, 8 runs x 200 steps, 2 repeats")
    ap.add_argument("--ramp", action="store_true",
                    help="instead of the comparison: time the 1st, 2nd, ... 10th back-to-back flexspine call "
                         "after 0.2 s idle (median over 15 repetitions), to show the cold-start cost")
    ap.add_argument("--only", choices=("derivatives",), default=None,
                    help="run only these rows: 'derivatives' = the per-state derivatives against Pinocchio's "
                         "and the take-off run Jacobian against central differences")
    ap.add_argument("--json", type=Path, default=None, metavar="PATH",
                    help="also write the results as JSON to PATH")
    args = ap.parse_args(argv)
    if args.quick:
        args.states, args.runs, args.steps, args.repeat = 2000, 8, 200, 2
    for name in ("states", "runs", "steps", "threads", "repeat", "inner"):
        if getattr(args, name) < 1:
            ap.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    if not (args.dt > 0.0):
        ap.error(f"--dt must be > 0, got {args.dt}")
    if not (args.k_s >= 0.0):
        ap.error(f"--k-s must be >= 0, got {args.k_s}")
    return args


# ----------------------------------------------------------------------------- helpers


#: Back-to-back calls of each function within a round (set by --inner).
INNER = 10


def best_times(fns: List[Callable[[], object]], repeat: int) -> Tuple[List[float], List[object]]:
    """Run each fn once to warm up, then `repeat` rounds in which every fn runs INNER
    times back to back (the rounds interleave the functions, so that a change in machine
    load hits all of them alike; within a round a function runs in steady state, its
    data warm in the caches, as in a loop that calls it repeatedly); return (best seconds
    of each, last result of each). With --inner 1 each call follows the other library's
    and starts with cold caches."""
    outs = [fn() for fn in fns]
    best = [float("inf")] * len(fns)
    for _ in range(repeat):
        for k, fn in enumerate(fns):
            for _ in range(INNER):
                t0 = time.perf_counter()
                outs[k] = fn()
                best[k] = min(best[k], time.perf_counter() - t0)
    return best, outs


def worst_rel(a, b) -> float:
    """Worst over the leading axis of ||a_i - b_i||_F / ||b_i||_F."""
    import numpy as np

    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.shape != b.shape:
        raise AssertionError(f"shape mismatch {a.shape} vs {b.shape}")
    axes = tuple(range(1, a.ndim))
    num = np.sqrt(np.sum((a - b) ** 2, axis=axes))
    den = np.sqrt(np.sum(b ** 2, axis=axes))
    return float(np.max(num / den))


def _run(cmd: List[str]) -> str:
    try:
        return subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=30).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def machine_info(threads: int) -> Dict[str, object]:
    import mujoco
    import numpy
    import pinocchio

    import flexspine

    cpu = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        cpu = platform.processor()
    try:
        from importlib.metadata import version

        fs_version = getattr(flexspine, "__version__", None) or version("flexspine")
    except Exception:  # noqa: BLE001 - report whatever is known
        fs_version = getattr(flexspine, "__version__", "unknown")
    commit = _run(["git", "rev-parse", "HEAD"])
    dirty = bool(_run(["git", "status", "--porcelain", "--untracked-files=no"]))
    return {
        "nproc": os.cpu_count(),
        "affinity": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "cpu": cpu,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "threads": threads,
        "loadavg_start": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "RAYON_NUM_THREADS": os.environ.get("RAYON_NUM_THREADS"),
        "OMP_WAIT_POLICY": os.environ.get("OMP_WAIT_POLICY"),
        "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),
        "versions": {
            "flexspine": fs_version,
            "pinocchio": pinocchio.__version__,
            "mujoco": mujoco.__version__,
            "numpy": numpy.__version__,
            "rustc": _run(["rustc", "--version"]),
        },
        "git_commit": commit + ("-dirty" if dirty else ""),
    }


# -------------------------------------------------------------------------- benchmarks


def bench_batched(robot, p, args) -> List[Dict[str, object]]:
    import numpy as np
    import pinocchio as pin

    from reference import pinocchio_model as pinm

    n = args.states
    from reference import random_states

    Q, QD, QDD, U, _ = random_states(n, args.seed)
    pm = pinm.get(p)
    model, data = pm.model, pm.data
    spring = np.zeros((n, 12))
    spring[:, 3] = p["k_s"] * Q[:, 3]
    results = []

    # 1. M + C + G
    outs = (np.empty((n, 12, 12)), np.empty((n, 12)), np.empty((n, 12)))

    def ours_mcg():
        # written into preallocated arrays, as Pinocchio writes into its data
        return robot.dynamics_terms(Q, QD, out=outs)

    def ours_mcg_alloc():
        return robot.dynamics_terms(Q, QD)

    def ours_mcg_separate():
        return robot.mass_matrix(Q), robot.coriolis(Q, QD), robot.gravity(Q)

    qs, vs = list(Q), list(QD)

    def pin_mcg():
        # strict baseline: the three calls only; Pinocchio overwrites data.M, data.nle,
        # data.g in place, so nothing is kept (the cheapest way to call it)
        for q, v in zip(qs, vs):
            pin.crba(model, data, q)
            pin.nonLinearEffects(model, data, q, v)
            pin.computeGeneralizedGravity(model, data, q)

    def pin_mcg_kept():
        # the same calls keeping every result (what flexspine's batched call returns)
        Ms, Ns, Gs = [], [], []
        for q, v in zip(qs, vs):
            Ms.append(pin.crba(model, data, q).copy())
            Ns.append(pin.nonLinearEffects(model, data, q, v).copy())
            Gs.append(pin.computeGeneralizedGravity(model, data, q).copy())
        return Ms, Ns, Gs

    (t_ours, t_alloc, t_sep, t_pin, t_pin_kept), ((M, C, G), (M1, C1, G1), (M2, C2, G2), _, (Ms, Ns, Gs)) = best_times(
        [ours_mcg, ours_mcg_alloc, ours_mcg_separate, pin_mcg, pin_mcg_kept], args.repeat)
    assert np.array_equal(M, M1) and np.array_equal(C, C1) and np.array_equal(G, G1)
    # the separate calls run one state at a time: the same values to round-off
    assert max(worst_rel(M, M2), worst_rel(C, C2), worst_rel(G, G2)) < 1e-12
    Mp = np.array(Ms)
    Mp = np.triu(Mp) + np.swapaxes(np.triu(Mp, 1), 1, 2)
    Gp = np.array(Gs) + spring
    Cp = np.array(Ns) - np.array(Gs)
    agree = max(worst_rel(M, Mp), worst_rel(C, Cp), worst_rel(G, Gp))
    results.append(_row("mcg", "flexspine batched M+C+G",
                        "pin crba+nonLinearEffects+computeGeneralizedGravity, per state from Python "
                        "(results not kept)", t_ours / n, t_pin / n, agree, n))
    kept = _row("mcg", "flexspine batched M+C+G",
                "the same Pinocchio loop keeping a copy of every result", t_ours / n, t_pin_kept / n, agree, n)
    kept.update(name="mcg_kept", target=None, status="info")
    results.append(kept)
    alloc = _row("mcg", "flexspine batched M+C+G returning new arrays",
                 "pin crba+nonLinearEffects+computeGeneralizedGravity, per state from Python "
                 "(results not kept)", t_alloc / n, t_pin / n, agree, n)
    alloc.update(name="mcg_alloc", target=TARGETS["mcg_alloc"],
                 status="PASS" if alloc["ratio"] >= TARGETS["mcg_alloc"] else "MISS")
    results.append(alloc)
    sep = _row("mcg", "flexspine M, C, G as three separate batched calls (new arrays)",
               "pin crba+nonLinearEffects+computeGeneralizedGravity, per state from Python "
               "(results not kept)", t_sep / n, t_pin / n, agree, n)
    sep.update(name="mcg_separate", target=None, status="info")
    results.append(sep)

    pool = pin.ModelPool(model, args.threads)
    qT, vT, aT = Q.T, QD.T, QDD.T

    # 2. inverse dynamics
    id_out = np.empty((n, 12))

    def ours_id():
        return robot.inverse_dynamics(Q, QD, QDD, out=id_out)

    tau_out = np.zeros((12, n), order="F")

    def pin_id():
        pin.rneaInParallel(args.threads, pool, qT, vT, aT, tau_out)
        return tau_out

    (t_ours, t_pin), (tau, tau_p) = best_times([ours_id, pin_id], args.repeat)
    agree = worst_rel(tau, tau_p.T + spring)
    results.append(_row("inverse_dynamics", "flexspine batched inverse_dynamics",
                        f"pin.rneaInParallel, {args.threads} threads", t_ours / n, t_pin / n, agree, n))

    # 3. forward dynamics (unconstrained), tau = B u; Pinocchio gets B u - spring
    tau_fd = np.zeros((n, 12))
    tau_fd[:, 4:] = U
    tau_fd_T = np.asfortranarray((tau_fd - spring).T)
    qdd_out = np.zeros((12, n), order="F")

    fd_out = np.empty((n, 12))

    def ours_fd():
        return robot.forward_dynamics(Q, QD, U, out=fd_out)

    def pin_fd():
        pin.abaInParallel(args.threads, pool, qT, vT, tau_fd_T, qdd_out)
        return qdd_out

    (t_ours, t_pin), (qdd, qdd_p) = best_times([ours_fd, pin_fd], args.repeat)
    agree = worst_rel(qdd, qdd_p.T)
    results.append(_row("forward_dynamics", "flexspine batched forward_dynamics",
                        f"pin.abaInParallel, {args.threads} threads", t_ours / n, t_pin / n, agree, n))

    results += bench_derivatives(robot, p, args)

    # 4. single-state calls, one at a time from Python (per-call latency)
    m = min(n, 2000)
    qs1, vs1, as1 = list(Q[:m]), list(QD[:m]), list(QDD[:m])
    us1, sp1 = list(U[:m]), list(spring[:m])
    taus1 = list((tau_fd - spring)[:m])

    def ours_call_id():
        return [robot.inverse_dynamics(q, v, a) for q, v, a in zip(qs1, vs1, as1)]

    def pin_call_id():
        return [pin.rnea(model, data, q, v, a).copy() for q, v, a in zip(qs1, vs1, as1)]

    def ours_call_fd():
        return [robot.forward_dynamics(q, v, u) for q, v, u in zip(qs1, vs1, us1)]

    def pin_call_fd():
        return [pin.aba(model, data, q, v, t).copy() for q, v, t in zip(qs1, vs1, taus1)]

    (t_oi, t_pi, t_of, t_pf), (ti, tpi, fo, fp) = best_times([ours_call_id, pin_call_id, ours_call_fd, pin_call_fd],
                                                             args.repeat)
    results.append(_row("call_id", "flexspine inverse_dynamics, one state per call", "pin.rnea, one state per call",
                        t_oi / m, t_pi / m, worst_rel(np.array(ti), np.array(tpi) + np.array(sp1)), m))
    results.append(_row("call_fd", "flexspine forward_dynamics, one state per call", "pin.aba, one state per call",
                        t_of / m, t_pf / m, worst_rel(np.array(fo), np.array(fp)), m))
    return results


def bench_rollout(robot, p, args) -> List[Dict[str, object]]:
    import mujoco
    import numpy as np
    from mujoco import rollout as mj_rollout

    import flexspine
    from reference import mujoco_model as mjm

    runs, steps, dt = args.runs, args.steps, args.dt
    t_end = steps * dt
    rng = np.random.default_rng(args.seed + 1)
    Q0 = np.empty((runs, 12))
    Q0[:, :2] = rng.uniform(-1.0, 1.0, (runs, 2))
    Q0[:, 2:] = rng.uniform(-np.pi, np.pi, (runs, 10))
    QD0 = rng.uniform(-2.0, 2.0, (runs, 12))

    def ours():
        return robot.simulate(Q0, QD0, t_end=t_end, dt=dt, events=())

    model = mjm.build(p, timestep=dt)
    datas = [mujoco.MjData(model) for _ in range(args.threads)]
    s0 = mjm.full_physics_state(model, Q0, QD0)
    out = np.zeros((runs, steps, s0.shape[1]))
    with mj_rollout.Rollout(nthread=args.threads) as pool:
        def peer():
            pool.rollout(model, datas, s0, nstep=steps, state=out)
            return out

        (t_ours, t_peer), (trajs, _) = best_times([ours, peer], args.repeat)
    for tr in trajs:
        if tr.q.shape[0] != steps + 1 or tr.event not in (None, "t_end"):
            raise AssertionError(f"flexspine rollout ended early: {tr.q.shape[0]} rows, event {tr.event}")
    q_mj, qd_mj = mjm.state_qpos_qvel(model, out[:, -1, :])
    q_fs = np.array([tr.q[-1] for tr in trajs])
    qd_fs = np.array([tr.qd[-1] for tr in trajs])
    agree = max(worst_rel(q_fs, q_mj), worst_rel(qd_fs, qd_mj))
    total = runs * steps
    rows = [_row("rollout", f"flexspine simulate RK4 ({runs} x {steps} steps of {dt:g} s)",
                 f"mujoco rollout RK4, {args.threads} threads",
                 t_ours / total, t_peer / total, agree, total, steps_per_s=True)]

    # constrained take-off: back toes held, front legs locked, spine on eq. 22
    q_start, toe_point, phi_s0, T_to = takeoff_pose(p)
    cons = [
        flexspine.ToeContact("BL", point=toe_point),
        flexspine.ToeContact("BR", point=toe_point),
        flexspine.JointLock("a_hFL", angle=10 * np.pi / 9),
        flexspine.JointLock("a_kFL", angle=7 * np.pi / 9),
        flexspine.JointLock("a_hFR", angle=10 * np.pi / 9),
        flexspine.JointLock("a_kFR", angle=7 * np.pi / 9),
        flexspine.JointTrajectory.harmonic("phi_S", offset=0.0, amplitude=phi_s0,
                                           omega=np.pi / T_to, phase=0.0),
    ]
    Qc = np.tile(q_start, (runs, 1))
    QDc = robot.impact(Qc, rng.uniform(-0.5, 0.5, (runs, 12)), cons)
    times = np.linspace(0.0, t_end, 11)
    torque_values = np.zeros((11, 8))
    torque_values[:, 4] = np.linspace(60.0, 0.0, 11)    # a_hBL
    torque_values[:, 6] = np.linspace(60.0, 0.0, 11)    # a_hBR

    def ours_takeoff():
        return robot.simulate(Qc, QDc, t_end=t_end, dt=dt, constraints=cons,
                              torques=(times, torque_values), events=())

    (t_c,), (trajs_c,) = best_times([ours_takeoff], args.repeat)
    drift = max(float(np.max(np.abs(robot.toe_positions(tr.q)[:, 2:, :] - np.asarray(toe_point))))
                for tr in trajs_c)
    rows.append({
        "name": "takeoff", "ours": f"flexspine simulate RK4, constrained take-off "
                                   f"({runs} x {steps} steps, 9 constraint rows)",
        "peer": None, "ours_s_per_item": t_c / total, "peer_s_per_item": None,
        "ratio": None, "target": TAKEOFF_TARGET, "status": "PASS" if total / t_c >= TAKEOFF_TARGET else "MISS",
        "agree": None, "items": total, "steps_per_s": total / t_c, "peer_steps_per_s": None,
        "max_toe_drift_m": drift,
    })
    return rows


def bench_derivatives(robot, p, args) -> List[Dict[str, object]]:
    """The exact per-state derivatives, batched, against Pinocchio's analytical RNEA / ABA
    derivatives on the same min(states, 5000) seeded states."""
    import numpy as np
    import pinocchio as pin

    from reference import pinocchio_model as pinm
    from reference import random_states

    n = min(args.states, 5000)
    Q, QD, QDD, U, _ = random_states(n, args.seed)
    pm = pinm.get(p)
    model, data = pm.model, pm.data
    spring = np.zeros((n, 12))
    spring[:, 3] = p["k_s"] * Q[:, 3]
    tau_fd = np.zeros((n, 12))
    tau_fd[:, 4:] = U
    results: List[Dict[str, object]] = []

    # 3b. exact derivatives: d tau/d(q, qd, qdd) and d qdd/d(q, qd, u), batched, against
    # Pinocchio's analytical RNEA / ABA derivatives (no parallel variant: per state from
    # Python, the results left in its data as in the strict M + C + G loop)
    m_d = min(n, 5000)
    Qd_, QDd_, QDDd_, Ud_ = Q[:m_d], QD[:m_d], QDD[:m_d], U[:m_d]
    qs_d, vs_d, as_d = list(Qd_), list(QDd_), list(QDDd_)
    taus_d = list((tau_fd - spring)[:m_d])

    def ours_id_d():
        return robot.inverse_dynamics_derivatives(Qd_, QDd_, QDDd_)

    def pin_id_d():
        for q, v, a in zip(qs_d, vs_d, as_d):
            pin.computeRNEADerivatives(model, data, q, v, a)

    def ours_fd_d():
        return robot.forward_dynamics_derivatives(Qd_, QDd_, Ud_)

    def pin_fd_d():
        for q, v, t in zip(qs_d, vs_d, taus_d):
            pin.computeABADerivatives(model, data, q, v, t)

    (t_oid, t_pid, t_ofd, t_pfd), (id_d, _, fd_d, _) = best_times([ours_id_d, pin_id_d, ours_fd_d, pin_fd_d],
                                                                  args.repeat)
    # agreement on a sample of states (Pinocchio's spring-free derivatives plus the spring's)
    sample = range(0, m_d, max(1, m_d // 200))
    worst_id = worst_fd = 0.0
    for i in sample:
        dq, dv, da = (np.array(x) for x in pin.computeRNEADerivatives(model, data, qs_d[i], vs_d[i], as_d[i]))
        dq[3, 3] += p["k_s"]
        da = np.triu(da) + np.triu(da, 1).T
        worst_id = max(worst_id, worst_rel(np.stack([id_d[0][i], id_d[1][i], id_d[2][i]]), np.stack([dq, dv, da])))
        fq, fv, ft = (np.array(x) for x in pin.computeABADerivatives(model, data, qs_d[i], vs_d[i], taus_d[i]))
        fq = fq - ft[:, 3:4] * p["k_s"] * np.eye(12)[3:4, :]
        worst_fd = max(worst_fd, worst_rel(np.stack([fd_d[0][i], fd_d[1][i]]), np.stack([fq, fv])),
                       worst_rel(fd_d[2][i][None], ft[:, 4:][None]))
    results.append(_row("id_derivatives", "flexspine batched inverse_dynamics_derivatives",
                        "pin.computeRNEADerivatives, per state from Python", t_oid / m_d, t_pid / m_d,
                        worst_id, m_d))
    results.append(_row("fd_derivatives", "flexspine batched forward_dynamics_derivatives",
                        "pin.computeABADerivatives, per state from Python", t_ofd / m_d, t_pfd / m_d,
                        worst_fd, m_d))

    return results


def bench_takeoff_jacobian(robot, p, args) -> List[Dict[str, object]]:
    """The Jacobian of a constrained take-off's final state with respect to its 24 start-state
    directions and its torque table (11 x 8 entries): exact (``simulate_sensitivities``)
    against central differences of whole runs with the same batched core (``simulate_many``,
    2 runs per direction, in parallel)."""
    import numpy as np

    import flexspine

    steps, dt = args.steps, args.dt
    t_end = steps * dt
    q_start, toe_point, phi_s0, T_to = takeoff_pose(p)
    cons = [
        flexspine.ToeContact("BL", point=toe_point),
        flexspine.ToeContact("BR", point=toe_point),
        flexspine.JointLock("a_hFL", angle=10 * np.pi / 9),
        flexspine.JointLock("a_kFL", angle=7 * np.pi / 9),
        flexspine.JointLock("a_hFR", angle=10 * np.pi / 9),
        flexspine.JointLock("a_kFR", angle=7 * np.pi / 9),
        flexspine.JointTrajectory.harmonic("phi_S", offset=0.0, amplitude=phi_s0, omega=np.pi / T_to, phase=0.0),
    ]
    qd_start = robot.impact(q_start, np.random.default_rng(args.seed + 2).uniform(-0.5, 0.5, 12), cons)
    times = np.linspace(0.0, t_end, 11)
    values = np.zeros((11, 8))
    values[:, 4] = values[:, 6] = np.linspace(60.0, 0.0, 11)
    x0 = np.concatenate([q_start, qd_start])
    eps_x, eps_u = 2e-7, 1e-4          # a start within the constraint tolerance (1e-6), projected

    def ours():
        return robot.simulate_sensitivities(q_start, qd_start, t_end=t_end, dt=dt, constraints=cons,
                                            torques=(times, values), wrt=("x0", "torques"))

    def central():
        runs = []
        for k in range(24):
            for sgn in (1.0, -1.0):
                x = x0.copy()
                x[k] += sgn * eps_x
                runs.append(dict(q0=x[:12], qd0=x[12:], t_end=t_end, constraints=cons, torques=(times, values)))
        for k in range(values.size):
            for sgn in (1.0, -1.0):
                v = values.copy().reshape(-1)
                v[k] += sgn * eps_u
                runs.append(dict(q0=q_start, qd0=qd_start, t_end=t_end, constraints=cons,
                                 torques=(times, v.reshape(values.shape))))
        trajs = robot.simulate_many(runs, dt=dt)
        ends = np.array([np.concatenate([tr.q[-1], tr.qd[-1]]) for tr in trajs])
        d = (ends[0::2] - ends[1::2]).T
        return d[:, :24] / (2 * eps_x), d[:, 24:] / (2 * eps_u)

    (t_ours, t_fd), (sens, (jx_fd, ju_fd)) = best_times([ours, central], max(1, args.repeat // 2))
    jx = np.asarray(sens.dx["x0"]).reshape(24, 24)
    ju = np.asarray(sens.dx["torques"]).reshape(24, -1)
    agree = max(float(np.linalg.norm(jx - jx_fd) / np.linalg.norm(jx)),
                float(np.linalg.norm(ju - ju_fd) / np.linalg.norm(ju)))
    row = _row("takeoff_jacobian", f"flexspine simulate_sensitivities, take-off ({steps} steps, "
                                   f"24 + {values.size} directions, exact)",
               f"central differences, {2 * (24 + values.size)} runs of simulate_many", t_ours, t_fd, agree, 1)
    return [row]


def ramp(robot, args) -> None:
    """Median time of the k-th back-to-back call (k = 1..10) after the machine idled 0.2 s:
    the first calls pay for waking the worker threads, warming the caches and the idle
    core's return to full speed; the later ones are the sustained rate."""
    import numpy as np

    from reference import random_states

    n = args.states
    Q, QD, QDD, U, _ = random_states(n, args.seed)
    outs = (np.empty((n, 12, 12)), np.empty((n, 12)), np.empty((n, 12)))
    o12 = np.empty((n, 12))
    fns = {"mcg": lambda: robot.dynamics_terms(Q, QD, out=outs),
           "inverse_dynamics": lambda: robot.inverse_dynamics(Q, QD, QDD, out=o12),
           "forward_dynamics": lambda: robot.forward_dynamics(Q, QD, U, out=o12)}
    print(f"time per state [us] of the k-th call after 0.2 s idle, median of 15 ({n} states, "
          f"{args.threads} threads); load average {os.getloadavg()[0]:.2f}")
    print(f"{'call':<18}" + "".join(f"{k:>8}" for k in range(1, 11)))
    for name, fn in fns.items():
        fn()
        times = np.empty((15, 10))
        for r in range(15):
            time.sleep(0.2)
            for k in range(10):
                t0 = time.perf_counter()
                fn()
                times[r, k] = time.perf_counter() - t0
        med = np.median(times, axis=0) / n * 1e6
        print(f"{name:<18}" + "".join(f"{v:8.4f}" for v in med))


def takeoff_pose(p) -> Tuple["object", Tuple[float, float], float, float]:
    """Start pose of a take-off (docs/model.md section 6, steps 6 and 9), Table 5 case 3:
    trunk CoM at (0, 0.45) m, level rear trunk, H_B = r_c - d_c e(0), front legs at
    a_h = 10 pi/9, a_k = 7 pi/9 (eq. 23), back toes at (c, 0) = (0.161, 0) by two-link
    inverse kinematics with the knee ahead of the hip-toe line (a_k < 0), spine at
    phi_s0 = -25 deg; T_TO = 0.2 s for the spine's eq. 22 (benchmark only, not the
    paper's gait law)."""
    import numpy as np

    m0 = p["m_bB"] + p["m_bF"]
    d_c = (p["m_bB"] * p["c_bB"] + p["m_bF"] * (p["l_bB"] + p["c_bF"])) / m0
    hip = np.array([0.0 - d_c, 0.45])
    toe = np.array([0.161, 0.0])
    d = toe - hip
    r = float(np.hypot(*d))
    l1, l2 = p["l1"], p["l2"]
    cos_k = (r * r - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    a_k = -float(np.arccos(np.clip(cos_k, -1.0, 1.0)))            # knee ahead: a_k < 0
    psi1 = float(np.arctan2(d[1], d[0]) - np.arctan2(l2 * np.sin(a_k), l1 + l2 * np.cos(a_k)))
    phi_s0 = -25 * np.pi / 180
    q = np.zeros(12)
    q[0:2] = hip
    q[2] = 0.0
    q[3] = phi_s0
    q[4:8] = [10 * np.pi / 9, 7 * np.pi / 9, 10 * np.pi / 9, 7 * np.pi / 9]
    q[8:12] = [psi1, a_k, psi1, a_k]
    return q, (float(toe[0]), float(toe[1])), phi_s0, 0.2


def _row(name, ours, peer, t_ours, t_peer, agree, items, steps_per_s=False) -> Dict[str, object]:
    ratio = t_peer / t_ours
    target = TARGETS[name]
    status = "info" if target is None else ("PASS" if ratio >= target else "MISS")
    row = {"name": name, "ours": ours, "peer": peer, "ours_s_per_item": t_ours,
           "peer_s_per_item": t_peer, "ratio": ratio, "target": target,
           "status": status, "agree": agree, "items": items}
    if steps_per_s:
        row["steps_per_s"] = 1.0 / t_ours
        row["peer_steps_per_s"] = 1.0 / t_peer
    return row


def print_report(info, args, rows) -> None:
    print("flexspine vs peers" + ("  (QUICK run: sizes reduced, ratios indicative only)" if args.quick else ""))
    print(f"machine: nproc {info['nproc']} (affinity {info['affinity']}), CPU {info['cpu']}")
    print(f"platform: {info['platform']}, python {info['python']}")
    v = info["versions"]
    print(f"versions: flexspine {v['flexspine']}, pinocchio {v['pinocchio']}, mujoco {v['mujoco']}, "
          f"numpy {v['numpy']}, {v['rustc']}")
    print(f"git commit: {info['git_commit']}")
    print(f"load average (1 min): {info['loadavg_start']} at start, {info.get('loadavg_end')} at end")
    print(f"threads: {args.threads} for every library (RAYON_NUM_THREADS={info['RAYON_NUM_THREADS']}, "
          f"OMP_WAIT_POLICY={info['OMP_WAIT_POLICY']}, OPENBLAS_NUM_THREADS={info['OPENBLAS_NUM_THREADS']}); "
          f"states {args.states}; rollouts {args.runs} x {args.steps} steps of {args.dt:g} s; "
          f"best of {args.repeat} rounds x {args.inner} calls after a warm-up; k_s = {args.k_s}")
    print(f"command: {' '.join([Path(sys.executable).name] + sys.argv)}")
    print()
    hdr = f"{'benchmark':<18}{'flexspine':>14}{'peer':>14}{'ratio':>9}{'target':>8}  {'result':<6}{'agree':>10}"
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        if r.get("steps_per_s") is not None:
            ours = f"{r['steps_per_s'] / 1e6:.3f} Mst/s"
            peer = "-" if r["peer_steps_per_s"] is None else f"{r['peer_steps_per_s'] / 1e6:.3f} Mst/s"
        else:
            ours = f"{r['ours_s_per_item'] * 1e6:.4f} us"
            peer = f"{r['peer_s_per_item'] * 1e6:.4f} us"
        ratio = "-" if r["ratio"] is None else f"{r['ratio']:.2f}x"
        if r["target"] is None:
            target = "-"
        elif r["ratio"] is None:
            target = f"{r['target'] / 1e6:g}M/s"
        else:
            target = f"{r['target']:g}x"
        agree = "-" if r["agree"] is None else f"{r['agree']:.1e}"
        print(f"{r['name']:<18}{ours:>14}{peer:>14}{ratio:>9}{target:>8}  {r['status']:<6}{agree:>10}")
    print()
    for r in rows:
        print(f"  {r['name']}: {r['ours']}  vs  {r['peer'] or '(no peer)'}")
        if "max_toe_drift_m" in r:
            print(f"    back-toe constraint drift over the runs: {r['max_toe_drift_m']:.2e} m")
    print("  times are per state (batched rows) or per RK4 step (rollouts, shown as steps/s);")
    print("  ratio = peer time / flexspine time; agree = worst per-state relative difference of the outputs")


def main(argv=None) -> int:
    args = parse_args(argv)
    global INNER
    INNER = args.inner
    os.environ["RAYON_NUM_THREADS"] = str(args.threads)   # before flexspine starts its pool
    # Pinocchio's *InParallel run on OpenMP, whose idle threads busy-wait after a parallel
    # region by default; with the runs of the two libraries alternating, the spinning threads
    # would take the cores from the next flexspine run. Passive waiting changes nothing in
    # Pinocchio's own timed region (one large parallel call per run).
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    # numpy's OpenBLAS pool likewise spins after a BLAS call (the reference builds use
    # numpy.linalg) and takes a core from every multi-threaded library timed after it; no
    # timed region uses BLAS.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

    import flexspine
    from reference import PARAM_NAMES, bqr3_params

    p = bqr3_params(k_s=args.k_s)
    robot = flexspine.Robot(**{k: p[k] for k in PARAM_NAMES})
    if args.ramp:
        ramp(robot, args)
        return 0
    info = machine_info(args.threads)
    if args.only == "derivatives":
        rows = bench_derivatives(robot, p, args) + bench_takeoff_jacobian(robot, p, args)
    else:
        rows = bench_batched(robot, p, args) + bench_rollout(robot, p, args) + bench_takeoff_jacobian(robot, p, args)
    info["loadavg_end"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    print_report(info, args, rows)
    if args.json is not None:
        payload = {"machine": info, "args": {k: (str(v) if isinstance(v, Path) else v)
                                             for k, v in vars(args).items()},
                   "command": sys.argv, "results": rows}
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(payload, indent=2) + "\n")
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
