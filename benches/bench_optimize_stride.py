"""Time and results of ``flexspine.optimize_stride`` on BQR3 (docs/optimize.md, "The stride").

Per case: the least cost of transport of a periodic stride under BQR3's limits (or the highest
speed), its KKT residual, constraint violation, half-step re-simulation error, the spread of
the starts and the wall time. Cases: the rigid trunk, the actuated spine (from the rigid optimum) and
the passive spine (eq. 21's k_s, 1e4, free) at 2.5 and 3.5 m/s (eq. 21's k_s at 2.5 m/s also from
the section's passive bound), the rigid limit (the stiff
passive orbit against the rigid one at the 3.5 m/s orbit's parameters, k_s 3e4..8e5 at 1e-4 s),
and the highest speed.

    python3 benches/bench_optimize_stride.py            # every case (many minutes)
    python3 benches/bench_optimize_stride.py rigid-3.5  # one case (names below)

One JSON line per case is printed (and appended to ``--out FILE`` when given).
"""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np

import flexspine
from flexspine.stride.family import k_s_law
from flexspine.optimize.rigid_limit import rigid_limit_gap
from flexspine.optimize.stride import SPINE_LAW_FIELDS, StrideOrbit, warm_start_orbit
from flexspine.stride.periodic import find_periodic_stride
from flexspine.stride.state import SectionState, StrideParams
from flexspine.studies.stride_section import PASSIVE_STARTS

ROBOT = flexspine.Robot.bqr3()
#: RK4 step of the rigid-limit case [s]: 5e-4 s takes k_s up to about 3.3e4 N m/rad (h omega <= 0.25),
#: 1e-4 s up to about 8e5.
STIFF_DT = 1e-4
#: Its stiffnesses [N m/rad], a continuation in this order.
STIFF_K_S = (3e4, 3.3e4, 3.6e4, 4e4, 4.5e4, 5e4, 6e4, 7e4, 8e4, 1e5, 1.2e5, 1.5e5, 2e5, 3e5, 5e5, 8e5)


def cases():
    out = {}
    for v in (3.5, 2.5):
        out[f"rigid-{v}"] = dict(speed=v, design="rigid")
        # the actuated spine from the rigid optimum (its law at rest), then its own starts
        # (the static flex it ends in is 1 rad away: 300 iterations do not reach it)
        out[f"actuated-{v}"] = dict(speed=v, design="actuated", warm=f"rigid-{v}", starts=1, max_iter=1000)
        out[f"passive-law-{v}"] = dict(speed=v, design="passive", k_s=k_s_law(ROBOT, v))
        out[f"passive-1e4-{v}"] = dict(speed=v, design="passive", k_s=1e4)
    # eq. 21's k_s from the section's passive bound (its stored start, solved on the map without the
    # motor-aware swing, which the stride's exact Jacobian does not take)
    out["passive-law-2.5-bound"] = dict(speed=2.5, design="passive", k_s=k_s_law(ROBOT, 2.5), bound=True, starts=1,
                                        max_iter=600)
    # the stiffest spring the RK4 step 5e-4 s takes (h omega <= 0.25): about 3.3e4 N m/rad
    out["passive-3e4-3.5"] = dict(speed=3.5, design="passive", k_s=3e4, starts=1)
    out["passive-free-3.5"] = dict(speed=3.5, design="passive", starts=1)
    # the rigid limit: the stiff passive orbit against the rigid one at the 3.5 m/s orbit's parameters
    out["rigid-limit-3.5"] = dict(speed=3.5, gap=STIFF_K_S, dt=STIFF_DT)
    out["speed-rigid"] = dict(speed=3.5, design="rigid", objective="speed", starts=1)
    out["speed-rigid-from-2.5"] = dict(speed=2.5, design="rigid", objective="speed", starts=1, warm="rigid-2.5")
    out["speed-passive-1e4"] = dict(speed=3.5, design="passive", k_s=1e4, objective="speed", starts=1)
    return out


def passive_bound(v):
    """The passive orbit at eq. 21's k_s from the section's stored start at v (the lift piece of the
    start's swing, without its motor-aware swing and clearance)."""
    z, p, swing = PASSIVE_STARTS[v]
    opts = {k: val for k, val in swing.items() if k not in ("motor_margin", "clearance")}
    return find_periodic_stride(ROBOT.replace(k_s=k_s_law(ROBOT, v)), v, spine="passive",
                                guess=(SectionState.from_vector(z), StrideParams.from_vector(p)), n_returns=1, **opts)


def run(name, spec, orbits, optima=None):
    spec = dict(spec)
    optima = {} if optima is None else optima
    v = spec.pop("speed")
    warm = spec.pop("warm", None)
    bound = spec.pop("bound", False)
    dt = spec.pop("dt", None)
    if "gap" in spec:
        if v not in orbits:
            orbits[v] = warm_start_orbit(ROBOT, v)
        t0 = time.perf_counter()
        rows = rigid_limit_gap(ROBOT, orbits[v], spec["gap"], dt=dt, impact_spine=spec.get("impact_spine", "locked"))
        return dict(case=name, speed=v, dt=dt, rows=rows, seconds=time.perf_counter() - t0, load=os.getloadavg()[0])
    if warm is not None:
        if warm not in optima:
            print(json.dumps(run(warm, cases()[warm], orbits, optima)), flush=True)
        if warm not in optima:
            raise RuntimeError(f"the warm start {warm!r} did not converge")
        orbit = optima[warm]
    elif bound:
        orbit = passive_bound(v)
    else:
        if v not in orbits:
            orbits[v] = warm_start_orbit(ROBOT, v)
        orbit = orbits[v]
    if dt is not None:
        orbit = StrideOrbit(orbit.state, orbit.params, {**orbit.map_options, "dt": dt}, orbit.stride_time)
    t0 = time.perf_counter()
    res = flexspine.optimize_stride(ROBOT, v, orbit=orbit, starts=spec.pop("starts", 3), **spec)
    if res.converged:
        optima[name] = res.detail["optimum_orbit"]
    row = dict(case=name, speed=v, design=res.design, objective=res.objective,
               k_s=res.detail.get("k_s") if res.detail else None, value=res.value, ok=res.ok,
               kkt=res.kkt_residual, violation=res.constraint_violation, resimulation_error=res.resimulation_error,
               start_values=list(res.start_values), start_spread=res.start_spread, iterations=res.iterations,
               seconds=time.perf_counter() - t0, status=res.status, reason=res.infeasible_reason,
               start_errors=(res.detail or {}).get("start_errors"), evaluations=res.evaluations,
               load=os.getloadavg()[0])
    if res.converged:
        rec = res.detail["record"]
        row.update(stride_length=rec.stride_length, stride_time=rec.stride_time, average_speed=rec.average_speed,
                   phi_s0=float(rec.z_start.phi_S), usage=np.round(rec.torque_usage[:8], 4).tolist(),
                   active_bounds=list(res.detail["active_bounds"]), smoothed=res.detail["smoothed"])
        if res.design == "actuated":
            row.update(spine_law={n: res.variables.get(n) for n in SPINE_LAW_FIELDS},
                       spine_work=float(rec.energy.actuator_work[8]))
    return row


def main(argv):
    out = None
    if "--out" in argv:
        i = argv.index("--out")
        out = argv[i + 1]
        argv = argv[:i] + argv[i + 2:]
    table = cases()
    names = argv or list(table)
    orbits, optima = {}, {}
    for name in names:
        try:
            row = run(name, table[name], orbits, optima)
        except (ValueError, RuntimeError) as exc:
            row = dict(case=name, error=f"{type(exc).__name__}: {exc}")
        line = json.dumps(row)
        print(line, flush=True)
        if out:
            with open(out, "a") as fh:
                fh.write(line + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
