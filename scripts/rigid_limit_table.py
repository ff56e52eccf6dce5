"""The stride's rigid limit, measured (docs/optimize.md and docs/stride.md, "The rigid limit").

    python scripts/rigid_limit_table.py orbits ZETA K1,K2,... [DT]
    python scripts/rigid_limit_table.py phases ZETA K1,K2,...

At the 3.5 m/s rigid orbit of BQR3 (``find_periodic_stride``, its parameters fixed), with the
touch-downs' spine locked and a spine damper of fixed damping ratio ``c_s = 2 ZETA sqrt(k_s J)``
(J = 0.1 kg m^2, ``DAMPER_INERTIA``):

- ``orbits``: ``rigid_limit_gap(..., solver="chord")`` per k_s, each at its own RK4 step (DT if
  given, else ``STEP_FRACTION`` of the core's bound ``h omega <= 0.25``, omega = sqrt(k_s /
  J_GUARD), at most 1e-4 s), the rigid orbit re-solved at the same step; prints every row,
  the fits ``gap ~ C / k_s^n`` over the rows from 3e7 N m/rad on, and the smallest k_s from
  which the section state is within 1e-6.
- ``phases``: one stride from the rigid orbit's section (the spine straight and at rest), the
  largest difference of the non-spine coordinates and rates at each phase's end to the rigid
  stride's at the same step, and the spine's rate before each touch-down.

Seconds per k_s below 1e7 N m/rad, about 15 s at 3e8 and 40 s at 1e9 (one core, idle).
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np

import flexspine as fs
from flexspine.optimize.rigid_limit import DAMPER_INERTIA, rigid_limit_gap, rigid_limit_order, rigid_limit_stiffness
from flexspine.stride.map import StrideMap
from flexspine.stride.periodic import find_periodic_stride
from flexspine.stride.state import SectionState

#: The spine inertia [kg m^2] of the core's step guard on this orbit (its refusal at k_s = 1e6:
#: omega = 2765 rad/s).
J_GUARD = 0.1308
#: The step taken, as a fraction of the guard's largest.
STEP_FRACTION = 0.8


def step_for(k: float, zeta: float = 1.0) -> float:
    """The RK4 step [s] of stiffness ``k`` [N m/rad] and damping ratio ``zeta``: the guard's
    fastest rate is omega, or the overdamped fast root ``omega (z + sqrt(z^2 - 1))``, z the
    damping ratio at the guard's inertia (docs/damper.md, "The step")."""
    z = zeta * math.sqrt(DAMPER_INERTIA / J_GUARD)
    fast = z + math.sqrt(z * z - 1.0) if z > 1.0 else 1.0
    return min(1e-4, STEP_FRACTION * 0.25 * math.sqrt(J_GUARD / k) / fast)


def orbits(zeta: float, ks: list, dt: float = 0.0) -> None:
    robot = fs.Robot.bqr3()
    orbit = find_periodic_stride(robot, 3.5)
    rows = rigid_limit_gap(robot, orbit, ks, dt=[dt or step_for(k, zeta) for k in ks], zeta=zeta, solver="chord")
    for r in rows:
        print(json.dumps(r), flush=True)
    tail = [r for r in rows if r["k_s"] >= 3e7 and math.isfinite(r["state_gap"])]
    if len(tail) >= 2:
        for key in ("state_gap", "cot_gap", "work_gap"):
            n, C = rigid_limit_order(tail, key)
            print(f"{key} ~ {C:.3g} / k_s^{n:.3f} (k_s >= 3e7)")
    print("state within 1e-6 from k_s =", rigid_limit_stiffness(rows))


def phases(zeta: float, ks: list) -> None:
    robot = fs.Robot.bqr3()
    orbit = find_periodic_stride(robot, 3.5)
    opts = {k: v for k, v in orbit.map_options.items() if k not in ("spine", "dt", "impact_spine")}
    p = orbit.params.to_vector()
    F = SectionState.FIELDS
    keep = [i for i in range(12) if i not in (0, 3)]        # not x, not the spine
    for k in ks:
        dt = step_for(k, zeta)
        rig = StrideMap(robot, spine="rigid", dt=dt, **opts)
        z = rig.vector(orbit.state)
        rig(z, p)
        rr = rig.last_record
        m = StrideMap(robot.replace(k_s=k, c_s=2.0 * zeta * math.sqrt(k * DAMPER_INERTIA)), spine="passive", dt=dt,
                      impact_spine="locked", **opts)
        full = np.zeros(12)
        full[[F.index(n) for n in rig.fields]] = z
        m(full, p)
        rp = m.last_record
        assert rr is not None and rp is not None
        row = {"k_s": k, "dt": dt}
        for a, b in zip(rr.phases, rp.phases):
            row[a.name] = [float(np.max(np.abs(a.q[-1][keep] - b.q[-1][keep]))),
                           float(np.max(np.abs(a.qd[-1][keep] - b.qd[-1][keep])))]
        row["dphi_S_before_front_td"] = float(rp.impacts[0].qd_minus[3])
        row["dphi_S_before_back_td"] = float(rp.impacts[1].qd_minus[3])
        print(json.dumps(row), flush=True)


def main(argv: list) -> int:
    if len(argv) not in (4, 5) or argv[1] not in ("orbits", "phases"):
        print(__doc__)
        return 2
    zeta, ks = float(argv[2]), [float(x) for x in argv[3].split(",")]
    if argv[1] == "orbits":
        orbits(zeta, ks, float(argv[4]) if len(argv) == 5 else 0.0)
    else:
        phases(zeta, ks)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
