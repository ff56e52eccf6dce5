"""Benchmark: the costs behind the take-off optimiser's gradients and one equal-limits problem.

On BQR3's Table 5 touch-down at 2.5 m/s, at the study's step count:

- one plan evaluation (``TakeoffProblem.evaluate``: the planner's RK4 run under the toe-force
  law and the constraint rows) and the central stencil of a design (2 n evaluations);
- the run Jacobian of the same plan through the toe-force law
  (``Robot.simulate_sensitivities(..., wrt=("x0", "law", "points", "targets"))``: the final
  state only) and one one-step call (what a per-sample chain would need per RK4 step);
- one rigid ``optimize_takeoff`` from the default start, its IPOPT iterations and evaluations.

docs/optimize.md ("Gradient sources") reads these numbers.

Run:  python benches/bench_compare_spines.py [--steps N] [--repeat N] [--no-solve]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time


import flexspine
from flexspine.optimize.takeoff import TakeoffProblem
from flexspine.studies.compare_spines import touchdown_state


def _best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=60, help="RK4 steps per take-off (default 60)")
    ap.add_argument("--repeat", type=int, default=20, help="repetitions of each timing (median)")
    ap.add_argument("--no-solve", action="store_true", help="skip the optimize_takeoff timing")
    args = ap.parse_args()

    robot = flexspine.Robot.bqr3()
    td = touchdown_state(robot, 2.5)
    problem = TakeoffProblem(robot, td, design="rigid", steps=args.steps)
    x = problem.default_start()
    run, rb = problem._motion(x)
    tr = run.traj
    omega, sin, cos = run.planned.spec()
    drive = ("toe_force", omega, sin, cos, run.r0.tolist(), run.v0.tolist(), float(rb.total_mass), float(rb.g),
             0.0, 0.0)
    cons = list(run.constraints)
    h = float(tr.t[1] - tr.t[0])
    wrt = ("x0", "law", "points", "targets")

    t_eval = _best(lambda: problem.evaluate(x), args.repeat)
    t_jac = _best(lambda: rb.simulate_sensitivities(tr.q[0], tr.qd[0], t_end=float(tr.t[-1]), dt=h, constraints=cons,
                                                    torques=drive, wrt=wrt), max(3, args.repeat // 4))
    k = len(tr.t) // 2
    t_step = _best(lambda: rb.simulate_sensitivities(tr.q[k], tr.qd[k], t0=float(tr.t[k]), t_end=float(tr.t[k + 1]),
                                                     dt=h * (1.0 + 1e-7), constraints=cons, torques=drive, wrt=wrt),
                   args.repeat)
    n = len(problem.names)
    print(f"flexspine {flexspine.__version__}, {platform.processor() or platform.machine()}, "
          f"load {os.getloadavg()[0]:.1f}, {args.steps} steps, rigid trunk ({n} variables)")
    print(f"  plan evaluation               {1e3 * t_eval:8.2f} ms")
    print(f"  central stencil (2n runs)     {1e3 * 2 * n * t_eval:8.2f} ms")
    print(f"  run Jacobian (final state)    {1e3 * t_jac:8.2f} ms   ({t_jac / t_eval:.1f} evaluations)")
    print(f"  one-step sensitivity call     {1e3 * t_step:8.2f} ms   (x {args.steps} steps: "
          f"{1e3 * t_step * args.steps:.0f} ms per per-sample chain)")
    if not args.no_solve:
        t0 = time.perf_counter()
        res = flexspine.optimize_takeoff(robot, td, starts=1, steps=args.steps)
        dt = time.perf_counter() - t0
        print(f"  optimize_takeoff rigid, 1 start: {dt:.1f} s, ok {res.ok}, value {res.value:.5f} m, "
              f"{res.iterations} iterations, {res.evaluations} evaluations")



if __name__ == "__main__":
    main()
