"""Benchmark of a family of periodic strides (results go to benches/RESULTS.md; not a timed test).

The 51-point rigid family of BQR3, 3.0 to 4.0 m/s in 0.02 m/s steps, in one process
(``stride_family(..., spine="rigid")``, docs/stride-families.md): wall and CPU time, the
time of the cold first point and of the warm steps, the map evaluations, the 1-minute load
average before and after. ``--compare`` runs it again with ``reuse_jacobian=False`` (every
warm solve differences the map at its first iterate) and reports the largest difference of
the orbits' rows; ``--continuation arclength`` runs the pseudo-arclength family instead.

Run on an otherwise idle machine; the load average is printed with the result.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from typing import Any, Dict, List

import numpy as np


def _run(reuse: bool, continuation: str, points: int) -> Dict[str, Any]:
    import flexspine
    from flexspine.stride import map as stride_map_module
    from flexspine.stride.family import stride_family

    count = [0]
    plain = stride_map_module.StrideMap.__call__

    def counted(self: Any, *args: Any, **kw: Any) -> Any:
        count[0] += 1
        return plain(self, *args, **kw)

    stride_map_module.StrideMap.__call__ = counted  # type: ignore[method-assign]
    try:
        robot = flexspine.Robot.bqr3()
        speeds = [round(3.0 + 0.02 * i, 10) for i in range(points)]
        load0 = os.getloadavg()[0]
        cpu0, t0 = time.process_time(), time.perf_counter()
        rows = stride_family(robot, speeds, spine="rigid", reuse_jacobian=reuse, continuation=continuation)
        wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    finally:
        stride_map_module.StrideMap.__call__ = plain  # type: ignore[method-assign]
    warm = [r["solve_time"] for r in rows if r["warm_start"]]
    return dict(reuse_jacobian=reuse, continuation=continuation, points=len(rows), wall_s=round(wall, 2),
                cpu_s=round(cpu, 2), periodic=sum(r["status"] == "ok" for r in rows),
                cold_first_s=round(rows[0]["solve_time"], 3),
                warm_mean_s=round(float(np.mean(warm)), 3) if warm else None, map_evaluations=count[0],
                load_before=load0, load_after=os.getloadavg()[0], rows=rows)


def main(argv: Any = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, default=51)
    ap.add_argument("--compare", action="store_true", help="also run with reuse_jacobian=False")
    ap.add_argument("--continuation", default="natural", choices=("natural", "arclength"))
    args = ap.parse_args(argv)
    out: List[Dict[str, Any]] = [_run(True, args.continuation, args.points)]
    if args.compare:
        out.append(_run(False, args.continuation, args.points))
        a, b = out[0]["rows"], out[1]["rows"]
        diff = {c: max(abs(x[c] - y[c]) for x, y in zip(a, b) if x["status"] == y["status"] == "ok")
                for c in ("phi_B", "stride_time", "cost_of_transport", "spectral_radius")}
        same = [(x["status"], x["warm_start"]) for x in a] == [(y["status"], y["warm_start"]) for y in b]
        print(json.dumps({"statuses_and_starts_equal": same, "largest_row_difference": diff}))
    for rec in out:
        rec.pop("rows")
        print(json.dumps(rec))


if __name__ == "__main__":
    main()
