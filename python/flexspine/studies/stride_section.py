"""The paper's question for a stride that repeats: the touch-down spine angle a periodic bound arrives at.

The paper starts every take-off from a chosen spine angle phi_s0 (-5 to -55 deg in the
experiment) with the spring's energy given for free. In a periodic stride
(docs/stride.md) the touch-down state, phi_s0 included, is a result.
:func:`stride_section` solves, for each speed, the periodic bound of the rigid trunk, of the
passive spine with eq. 21's k_s, and of the actuated spine, and reports the phi_s0 each
arrives at beside the paper's range, or why no periodic stride was found
(docs/stride-families.md).
"""

from __future__ import annotations

from typing import Any, Dict, List, Sequence, Tuple

from ..stride.family import stride_family

__all__ = ["stride_section", "PAPER_PHI_S0_RANGE_DEG"]

#: The start spine angles of the paper's experiment [deg] (Table 5 x these, docs/model.md 6).
PAPER_PHI_S0_RANGE_DEG = (-55.0, -5.0)


def _short(reason: str, n: int = 200) -> str:
    """The solver's own words on why it stopped (after its last "failed: "), at most n characters."""
    reason = " ".join(reason.split())
    if "failed: " in reason:
        reason = reason.rsplit("failed: ", 1)[1]
    return reason if len(reason) <= n else reason[: n - 3] + "..."


def stride_section(robot: Any, speeds: Sequence[float] = (2.5, 3.5, 5.2, 7.0), **options: Any
                   ) -> Tuple[List[str], List[Dict[str, Any]]]:
    """Lines for a report and the family rows: per speed, rigid / passive (eq. 21) / actuated.

    Parameters
    ----------
    robot : flexspine.Robot
        The robot.
    speeds : sequence of float
        Average speeds [m/s] (default Table 5's).
    **options
        Passed to :func:`flexspine.stride.family.stride_family` (``dt``, ``workers``, ...);
        ``spines`` (default rigid, passive, actuated) and ``guesses``: a dict spine -> a start for
        that spine's first speed (``stride_family``'s ``guess``).

    Returns
    -------
    lines : list of str
        Markdown lines: a heading sentence, one line per speed, a closing note.
    records : list of dict
        The family rows (:data:`flexspine.stride.family.FAMILY_COLUMNS`) of the three spines.

    Examples
    --------
    >>> import flexspine
    >>> lines, rows = stride_section(flexspine.Robot.bqr3(), [3.5], spines=("actuated",))
    >>> rows[0]["spine"], rows[0]["status"]
    ('actuated', 'ok')
    """
    spines = tuple(options.pop("spines", ("rigid", "passive", "actuated")))
    guesses = dict(options.pop("guesses", {}) or {})
    records: List[Dict[str, Any]] = []
    for spine in spines:
        kw = dict(options)
        if spine in guesses:
            kw["guess"] = guesses[spine]
        if spine != "rigid":
            kw["k_s_factors"] = [1.0]
        records += stride_family(robot, speeds, spine=spine, **kw)
    lo, hi = PAPER_PHI_S0_RANGE_DEG
    lines = [f"Periodic bounds (section just after the back touch-down, docs/model.md 9): the touch-down spine angle "
             f"phi_s0 each arrives at, beside the paper's start angles {lo:g} to {hi:g} deg (chosen there, with the "
             "spring's energy given for free)."]
    for v in sorted({float(r["speed"]) for r in records}):
        parts = []
        for r in (r for r in records if float(r["speed"]) == v):
            name = {"rigid": "rigid trunk", "passive": f"passive spine (k_s = {r['k_s']:.4g} N m/rad, eq. 21)",
                    "actuated": "actuated spine"}[r["spine"]]
            if r["status"] == "ok":
                inside = lo <= r["phi_s0_deg"] <= hi
                where = ("locked" if r["spine"] == "rigid" else "set by its law" if r["spine"] == "actuated"
                         else ("inside" if inside else "outside") + " the paper's range")
                flags = [f for f in str(r["flags"]).split("; ") if f]
                parts.append(f"{name}: periodic, phi_s0 = {round(r['phi_s0_deg'], 6) + 0.0:.3g} deg ({where}), CoT "
                             f"{r['cost_of_transport']:.3g}, largest |multiplier| {r['spectral_radius']:.3g}"
                             f"{'' if r['stable'] else ' (unstable open loop)'}"
                             + (f", beyond the robot's limits: {_short(flags[0], 120)}"
                                + (f" and {len(flags) - 1} more" if len(flags) > 1 else "") if flags else ""))
            else:
                parts.append(f"{name}: no periodic stride ({_short(r['reason'])})")
        lines.append(f"- {v:g} m/s: " + "; ".join(parts) + ".")
    found = [r for r in records if r["status"] == "ok" and r["spine"] == "passive"]
    if not found:
        lines.append("No periodic stride with a passive spine was found at these speeds from the designed starts, so "
                     "the paper's phi_s0 has no periodic counterpart here (an actuated spine's phi_s0 is its law's).")
    else:
        vals = [r["phi_s0_deg"] for r in found]
        lines.append(f"The passive spine arrives at phi_s0 from {min(vals):+.3g} to {max(vals):+.3g} deg (an actuated "
                     "spine's phi_s0 is its law's).")
    return lines, records
