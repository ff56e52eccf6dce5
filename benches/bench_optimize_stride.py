"""Time and results of ``flexspine.optimize_stride`` on BQR3 (docs/optimize.md, "The stride").

Per case: the least cost of transport of a periodic stride under BQR3's limits (or the highest
speed), its KKT residual, constraint violation, half-step re-simulation error, the spread of
the starts and the wall time. Cases: the rigid trunk and the passive spine (eq. 21's k_s, 1e4,
free) at 2.5 and 3.5 m/s, the rigid limit (k_s = 3e4) and the highest speed.

    python3 benches/bench_optimize_stride.py            # every case (many minutes)
    python3 benches/bench_optimize_stride.py rigid-3.5  # one case (names below)

One JSON line per case is printed (and appended to ``--out FILE`` when given).
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

import flexspine
from flexspine.stride.family import k_s_law
from flexspine.optimize.stride import warm_start_orbit

ROBOT = flexspine.Robot.bqr3()


def cases():
    out = {}
    for v in (3.5, 2.5):
        out[f"rigid-{v}"] = dict(speed=v, design="rigid")
        out[f"passive-law-{v}"] = dict(speed=v, design="passive", k_s=k_s_law(ROBOT, v))
        out[f"passive-1e4-{v}"] = dict(speed=v, design="passive", k_s=1e4)
    # the stiffest spring the RK4 step 5e-4 s takes (h omega <= 0.25): about 3.3e4 N m/rad
    out["passive-3e4-3.5"] = dict(speed=3.5, design="passive", k_s=3e4, starts=1)
    out["passive-free-3.5"] = dict(speed=3.5, design="passive", starts=1)
    out["speed-rigid"] = dict(speed=3.5, design="rigid", objective="speed", starts=1)
    out["speed-passive-1e4"] = dict(speed=3.5, design="passive", k_s=1e4, objective="speed", starts=1)
    return out


def run(name, spec, orbits):
    spec = dict(spec)
    v = spec.pop("speed")
    if v not in orbits:
        orbits[v] = warm_start_orbit(ROBOT, v)
    t0 = time.perf_counter()
    res = flexspine.optimize_stride(ROBOT, v, orbit=orbits[v], starts=spec.pop("starts", 3), **spec)
    row = dict(case=name, speed=v, design=res.design, objective=res.objective,
               k_s=res.detail.get("k_s") if res.detail else None, value=res.value, ok=res.ok,
               kkt=res.kkt_residual, violation=res.constraint_violation, resimulation_error=res.resimulation_error,
               start_values=list(res.start_values), start_spread=res.start_spread, iterations=res.iterations,
               seconds=time.perf_counter() - t0, status=res.status, reason=res.infeasible_reason,
               start_errors=(res.detail or {}).get("start_errors"))
    if res.converged:
        rec = res.detail["record"]
        row.update(stride_length=rec.stride_length, stride_time=rec.stride_time, average_speed=rec.average_speed,
                   phi_s0=float(rec.z_start.phi_S), usage=np.round(rec.torque_usage[:8], 4).tolist(),
                   active_bounds=list(res.detail["active_bounds"]), smoothed=res.detail["smoothed"])
    return row


def main(argv):
    out = None
    if "--out" in argv:
        i = argv.index("--out")
        out = argv[i + 1]
        argv = argv[:i] + argv[i + 2:]
    table = cases()
    names = argv or list(table)
    orbits = {}
    for name in names:
        try:
            row = run(name, table[name], orbits)
        except (ValueError, RuntimeError) as exc:
            row = dict(case=name, error=f"{type(exc).__name__}: {exc}")
        line = json.dumps(row)
        print(line, flush=True)
        if out:
            with open(out, "a") as fh:
                fh.write(line + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
