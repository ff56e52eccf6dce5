"""The stride's rigid limit with a spine damper of fixed damping ratio (docs/damper.md,
"The stride's rigid limit with the damper").

    python scripts/damper_rigid_limit.py ZETA DT K1,K2,...

At the 3.5 m/s rigid orbit of BQR3 (``find_periodic_stride``) the rigid orbit is re-solved at
the RK4 step ``DT``, then the passive orbit with ``impact_spine="locked"`` for each k_s (a
continuation from the rigid orbit), with ``c_s = 2 ZETA sqrt(k_s J)``, J = 0.1 kg m^2; every
orbit to ``|P(z) - z|_inf <= 1e-11`` by Newton with the exact stride Jacobian (the solver of
``flexspine.optimize.rigid_limit``). Prints per k_s the gaps of ``rigid_limit_gap`` (state,
cost of transport), the damper's work and the energy book's residual, then Richardson's
extrapolation ``2 z(2 k) - z(k)`` of the state and the cost of transport for consecutive
stiffnesses a factor 2 apart. A few minutes at DT = 1e-4 s, about four times that at 1.25e-5 s.
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np

import flexspine as fs
from flexspine.optimize.rigid_limit import _book, _orbit
from flexspine.stride.map import StrideMap
from flexspine.stride.periodic import find_periodic_stride
from flexspine.stride.state import SectionState

J_REF = 0.1


def main(argv: list) -> int:
    if len(argv) != 4:
        print(__doc__)
        return 2
    zeta, dt = float(argv[1]), float(argv[2])
    ks = [float(x) for x in argv[3].split(",")]
    robot = fs.Robot.bqr3()
    orbit = find_periodic_stride(robot, 3.5)
    opts = {k: v for k, v in orbit.map_options.items() if k not in ("spine", "dt", "impact_spine")}
    p = orbit.params.to_vector()
    rigid = StrideMap(robot, spine="rigid", dt=dt, **opts)
    rigid.book = False
    zr = _orbit(rigid, rigid.vector(orbit.state), p)
    cot_r = float(_book(rigid, zr, p).energy.cost_of_transport)
    fields = SectionState.FIELDS
    idx = [fields.index(n) for n in rigid.fields]
    zr_full = np.zeros(len(fields))
    zr_full[idx] = zr
    last = zr_full.copy()
    rows = []
    for k in ks:
        c_s = 2.0 * zeta * math.sqrt(k * J_REF)
        m = StrideMap(robot.replace(k_s=k, c_s=c_s), spine="passive", dt=dt, impact_spine="locked", **opts)
        m.book = False
        try:
            z = _orbit(m, last.copy(), p)
        except Exception:       # the continuation lost the orbit: from the rigid one
            z = _orbit(m, zr_full.copy(), p)
        last = z
        book = _book(m, z, p).energy
        cot = float(book.cost_of_transport)
        row = {"k_s": k, "c_s": c_s, "state_gap": float(np.max(np.abs(z[idx] - zr))),
               "cot_gap": abs(cot / cot_r - 1.0), "damping": float(book.damping), "residual": float(book.residual)}
        rows.append((row, z[idx], cot))
        print(json.dumps(row), flush=True)
    for (a, za, ca), (b, zb, cb) in zip(rows, rows[1:]):
        if abs(b["k_s"] / a["k_s"] - 2.0) < 1e-9:
            zi, ci = 2.0 * zb - za, 2.0 * cb - ca
            print(f"richardson {a['k_s']:g} {b['k_s']:g}: state {np.max(np.abs(zi - zr)):.3e}, "
                  f"cot {abs(ci / cot_r - 1.0):.3e}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
