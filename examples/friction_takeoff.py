"""The consistent take-off plans under exact Coulomb contact: where they start to slide.

flexspine's take-off holds the back toes bilaterally. This example replays the consistent
rigid-trunk plan of each Table 5 case (``flexspine.plan_takeoff_for_case``, docs/model.md
section 8) open loop with its feed-forward torque table, the back toes in unilateral
Coulomb contact (``flexspine.FrictionContact``, docs/contact.md), and reports per case:

* the first instant a back toe slides, beside the first instant the plan's own force
  ratio ``|lambda_x| / lambda_y`` reaches mu (they agree to the event tolerance while the
  run follows the plan);
* the slide threshold: the smallest mu from which the whole-robot CoM velocity at T_TO is
  within 1 % of the planned lift-off velocity (the criterion of
  ``examples/mujoco_takeoff.py --scan``), found by bisection to 1e-3, beside MuJoCo's
  (soft contact, 1 mm toe spheres): the grid values of that scan (0.44 / 0.85 / 0.90 /
  0.90: the smallest scanned mu that lifts off as planned) and the same criterion bisected
  in MuJoCo to 0.003 (``MUJOCO_BISECTED``; ``--mujoco`` recomputes it).

Run:  python examples/friction_takeoff.py               (four cases, dt = 1e-4 s)
      python examples/friction_takeoff.py --case 3 --dt 2e-4
      python examples/friction_takeoff.py --mujoco      (also bisect MuJoCo's threshold; needs mujoco)
"""

from __future__ import annotations

import argparse
from typing import Any, Dict, Optional, Sequence, Tuple

import numpy as np

import flexspine
from flexspine import paper
from flexspine.constraints import JointLock

#: MuJoCo's slide thresholds of the consistent plans (examples/mujoco_takeoff.py --scan):
#: the smallest scanned mu from which every larger one lifts off within 1 % of the plan.
MUJOCO_THRESHOLDS = {1: 0.44, 2: 0.85, 3: 0.90, 4: 0.90}
#: The scanned mu just below each MuJoCo threshold.
MUJOCO_BELOW = {1: 0.40, 2: 0.80, 3: 0.85, 4: 0.85}
#: MuJoCo's threshold of the same criterion bisected to 0.003 (``mujoco_threshold``, dt = 1e-4 s,
#: examples/mujoco_takeoff.py's model: contact time constant 2 steps, 1 mm toe spheres):
#: the midpoints of the brackets (0.3969, 0.4), (0.8031, 0.8063), (0.8688, 0.8719), (0.8438, 0.8469).
MUJOCO_BISECTED = {1: 0.398, 2: 0.805, 3: 0.870, 4: 0.845}
#: Lift-off within this fraction of the planned v_G counts as "as planned".
TOLERANCE = 0.01

_FRONT = (4, 5, 6, 7)


def takeoff_setup(case_index: int, dt: float = 1e-4) -> Dict[str, Any]:
    """The consistent rigid-trunk plan of a Table 5 case and the rows of its open-loop run.

    Parameters
    ----------
    case_index : int
        1..4.
    dt : float
        RK4 step of the plan and of the runs [s].

    Returns
    -------
    dict
        ``plan``, ``robot``, ``q0``, ``qd0``, ``constraints`` (front legs and spine locked),
        ``torques`` ``(plan.t, plan.u_ff)``.
    """
    case = paper.table5()[case_index - 1]
    plan = flexspine.plan_takeoff_for_case(case, dt=dt)
    q0, qd0 = plan.q0.copy(), plan.qd0.copy()
    rows = [JointLock(i, angle=float(q0[i])) for i in _FRONT] + [JointLock("phi_S", angle=float(q0[3]))]
    return {"plan": plan, "robot": plan.robot, "q0": q0, "qd0": qd0, "constraints": rows,
            "torques": (plan.t, plan.u_ff)}


def run_with_friction(setup: Dict[str, Any], mu: float, dt: float = 1e-4) -> flexspine.Trajectory:
    """The plan open loop to T_TO with the back toes in Coulomb contact of coefficient mu."""
    plan = setup["plan"]
    return setup["robot"].simulate(setup["q0"], setup["qd0"], t_end=float(plan.duration), dt=dt,
                                   constraints=setup["constraints"], torques=setup["torques"],
                                   contact=flexspine.FrictionContact(("BL", "BR"), mu))


def liftoff_error(setup: Dict[str, Any], run: Any) -> float:
    """|v_G(T_TO) - v_G,plan| / |v_G,plan| of a run."""
    v = np.asarray(setup["robot"].com_velocity(run.q[-1], run.qd[-1]), dtype=float)
    target = np.asarray(setup["plan"].v_G_liftoff, dtype=float)
    return float(np.linalg.norm(v - target) / np.linalg.norm(target))


def plan_ratio_crossing(setup: Dict[str, Any], mu: float) -> Optional[float]:
    """The first time the plan's force ratio |lambda_x| / lambda_y reaches mu (None if never).

    The plan's total back-toe force (split equally between the toes, so each toe's ratio is
    the total's) is evaluated on a fine grid of its analytic form and the crossing
    refined by bisection to 1e-13 s.
    """
    plan = setup["plan"]
    T = float(plan.duration)

    def g(t: float) -> float:
        f = np.asarray(plan.planned(t), dtype=float)
        return mu * f[1] - abs(f[0])

    grid = np.linspace(0.0, T, 20001)[1:-1]
    vals = np.array([g(t) for t in grid])
    below = np.flatnonzero(vals <= 0.0)
    if below.size == 0:
        return None
    k = int(below[0])
    if k == 0:
        return float(grid[0])
    lo, hi = float(grid[k - 1]), float(grid[k])
    while hi - lo > 1e-13:
        mid = 0.5 * (lo + hi)
        if g(mid) > 0.0:
            lo = mid
        else:
            hi = mid
    return hi


def slide_threshold(setup: Dict[str, Any], lo: float = 0.2, hi: float = 3.0, tol: float = 1e-3,
                    dt: float = 1e-4) -> Tuple[float, Dict[float, float]]:
    """The smallest mu from which the run lifts off within TOLERANCE of the plan (bisection).

    Returns
    -------
    (float, dict)
        The threshold and the errors of the mu values tried.
    """
    tried: Dict[float, float] = {}

    def ok(mu: float) -> bool:
        tried[mu] = liftoff_error(setup, run_with_friction(setup, mu, dt))
        return tried[mu] <= TOLERANCE

    if not ok(hi):
        raise ValueError(f"even mu = {hi} does not lift off within {TOLERANCE:.0%} of the plan")
    if ok(lo):
        return lo, tried
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if ok(mid):
            hi = mid
        else:
            lo = mid
    return hi, tried


def mujoco_threshold(case_index: int, lo: float, hi: float, tol: float = 0.004, dt: float = 1e-4) -> Tuple[float, float]:
    """MuJoCo's slide threshold of the same criterion, bracketed by bisection in [lo, hi].

    Uses ``examples/mujoco_takeoff.py`` (``run_mujoco``); needs the ``mujoco`` package.

    Returns
    -------
    (float, float)
        The bracket: ``lo`` fails (or is the given lower end), ``hi`` lifts off within 1 %.
    """
    import mujoco_takeoff as mt   # examples/mujoco_takeoff.py, beside this file

    plan = flexspine.plan_takeoff_for_case(paper.table5()[case_index - 1], dt=dt)
    target = np.asarray(plan.v_G_liftoff, dtype=float)

    def ok(mu: float) -> bool:
        r = mt.run_mujoco(plan.robot, plan, mu, timestep=dt)
        return float(np.linalg.norm(r["v_G"] - target) / np.linalg.norm(target)) <= TOLERANCE

    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if ok(mid):
            hi = mid
        else:
            lo = mid
    return lo, hi


def report(cases: Sequence[int], dt: float, mujoco: bool = False) -> str:
    lines = ["Consistent rigid-trunk plans, open loop, back toes in exact Coulomb contact (flexspine.FrictionContact), "
             f"RK4 step {dt:g} s.", "",
             "| case | mu needed (sup) | (lambda_y >= peak/2) | slide threshold (1 % of v_G) | MuJoCo scan | "
             "MuJoCo bisected | first slide at mu = 0.8 [s] | plan's ratio reaches 0.8 [s] |",
             "|---|---|---|---|---|---|---|---|"]
    for c in cases:
        setup = takeoff_setup(c, dt)
        d = setup["plan"].diagnostics
        mu_star, _ = slide_threshold(setup, dt=dt)
        run = run_with_friction(setup, 0.8, dt)
        slip = run.first_event("slip")
        if slip is not None and slip.t > float(setup["plan"].duration) - 1e-6:
            slip = None     # in the last microsecond, where the force is the torque table's round-off
        cross = plan_ratio_crossing(setup, 0.8)
        if mujoco:
            a, b = mujoco_threshold(c, mu_star - 0.1, mu_star + 0.1, dt=dt)
            mj = f"({a:.4f}, {b:.4f})"
        else:
            mj = f"{MUJOCO_BISECTED[c]:.3f}"
        lines.append(f"| {c} | {d.mu_needed:.3f} | {d.mu_high_force:.3f} | {mu_star:.3f} | "
                     f"{MUJOCO_THRESHOLDS[c]:.2f} (> {MUJOCO_BELOW[c]:.2f}) | {mj} | "
                     f"{'-' if slip is None else f'{slip.t:.9f}'} | {'-' if cross is None else f'{cross:.9f}'} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--case", type=int, nargs="+", default=[1, 2, 3, 4], choices=(1, 2, 3, 4))
    parser.add_argument("--dt", type=float, default=1e-4, help="RK4 step [s]")
    parser.add_argument("--mujoco", action="store_true", help="also bisect MuJoCo's threshold (needs mujoco)")
    args = parser.parse_args()
    if not (0.0 < args.dt <= 1e-3):
        parser.error(f"--dt must be in (0, 1e-3] s, got {args.dt:g}")
    print(report(args.case, args.dt, args.mujoco))


if __name__ == "__main__":
    main()
