"""The paper's question for a stride that repeats: the touch-down spine angle a periodic bound arrives at.

The paper starts every take-off from a chosen spine angle phi_s0 (-5 to -55 deg in the
experiment) with the spring's energy given for free. In a periodic stride
(docs/stride.md) the touch-down state, phi_s0 included, is a result.
:func:`stride_section` solves, for each speed, the periodic bound of the rigid trunk, of the
passive spine with eq. 21's k_s, and of the actuated spine, and reports a stride the robot
can run (inside every limit of its file) where one is found, with its phi_s0 beside the
paper's range, or which limit binds where none is (docs/stride-families.md).

Below :data:`FAST_SPEED` the rigid bounds are solved from the highest such speed down: the
first from the designed guess, each next one by continuation in speed from the one above
(warm starts, the step split to at most :data:`MAX_SPEED_STEP` and halved on a failure), the
designed guess again if that fails. From it on (Table 5's 5.2 and 7 m/s) the default lift
piece finds none (its front toe re-touches the ground), and the section solves as
docs/stride.md does: the rigid bound with the lift-off clearance (:data:`CLEARANCE_OPTIONS`)
from the gait-law designed guess at the first such speed and by continuation in speed after
it, then the motor-aware swing (:data:`MOTOR_OPTIONS`) from that orbit. The actuated spine
starts from the rigid orbit at its speed; the passive spine from a stored start
(:data:`PASSIVE_STARTS`), the next speed's passive orbit, or the designed guess.

A periodic stride whose only flags are touch-down impulses outside the friction cone is
solved again with ``find_periodic_stride(..., within_limits=True)`` (the cone held as an
active equation, docs/stride.md "Strides inside the touch-down cone"). A periodic stride
beyond the robot's limits (a motor's envelope, a joint range, the toes' mu) is not a stride
the robot can run as computed: its row is ``"infeasible"`` with the limit that binds as the
reason (:func:`flexspine.stride.motors.binding_limit`), its numbers kept beside it.
"""

from __future__ import annotations

import math
import time
from typing import Any, Dict, List, Optional, Sequence, Tuple

from ..numerics.periodic import InfeasibleStep, PeriodicOrbitError
from ..stride.family import FAMILY_COLUMNS, actuated_stride, k_s_law
from ..stride.motors import binding_limit
from ..stride.periodic import DEFAULT_FREE, SPEED_RANGE, InfeasibleStride, design_guess, find_periodic_stride
from ..stride.state import SectionState, StrideParams

__all__ = ["stride_section", "PAPER_PHI_S0_RANGE_DEG", "FAST_SPEED", "CLEARANCE_OPTIONS", "MOTOR_OPTIONS",
           "MOTOR_STARTS", "PASSIVE_STARTS", "CONE_HALVINGS_SLOW", "CONE_HALVINGS_FAST", "SECTION_COLUMNS",
           "MAX_SPEED_STEP"]

#: The start spine angles of the paper's experiment [deg] (Table 5 x these, docs/model.md 6).
PAPER_PHI_S0_RANGE_DEG = (-55.0, -5.0)
#: From this speed [m/s] on the section solves with the lift-off clearance and the motor-aware swing.
FAST_SPEED = 4.2
#: The options that find the rigid bounds from FAST_SPEED on (docs/stride.md, "Lift-off clearance").
CLEARANCE_OPTIONS: Dict[str, Any] = {"lift": 0.5, "clearance": 0.002}
#: The motor-aware swing, solved from the clearance orbit (docs/stride.md, "The motor-aware swing").
MOTOR_OPTIONS: Dict[str, Any] = {"lift": 0.5, "motor_margin": 0.9}
#: Iterations of the first solve from the gait-law designed guess, and of a continuation step.
FAST_MAX_ITER = 40
STEP_MAX_ITER = 12
#: Iterations of the passive spine's search from the rigid orbit at a fast speed (docs/stride.md has the
#: longer attempts: none reaches a passive orbit at 5.2 or 7 m/s; the section keeps its time short).
PASSIVE_MAX_ITER = 3
#: Largest speed step [m/s] of the rigid continuation between the fast speeds.
MAX_SPEED_STEP = 0.9

#: Stored starts of the motor-aware rigid bound (speed -> section state and parameters as vectors): the
#: 5.2 m/s orbit inside every motor that a Nelder-Mead search over eight held parameters found
#: (docs/stride.md, "The motor-aware swing"), rounded to six decimals; the section solves from it and
#: keeps it only when it is inside every limit (its touch-downs ask mu = 0.895 > BQR3's 0.8, so it is
#: not kept for BQR3) (``motor_starts`` replaces them, ``{}`` solves without).
MOTOR_STARTS: Dict[float, Tuple[Tuple[float, ...], Tuple[float, ...]]] = {
    5.2: ((0.181219, 0.0, 4.11799, 2.160347, -0.703338, -1.484037, 3.26832, 0.0, 0.0, 0.0, -4.59058, -11.666849),
          (0.092281, 14.075045, 76.858738, 0.075673, -6.713033, 78.338033, 7.4286, 4.11799, 1.342625, -0.942806,
           -1.450378, 0.153412, 0.284385, 0.817723, 0.919849)),
}

#: Stored starts of the passive spine at eq. 21's k_s (speed -> section state and parameters as vectors,
#: and the swing options they were found with), rounded to four decimals: at 2.5 m/s the bound inside
#: every limit found from the clearance law's passive orbit with the motor-aware swing, at 3.5 m/s an
#: earlier passive iterate near the extended-spine orbit beyond the back hips' motors (docs/stride.md; the
#: designed guess and continuation from 2.5 m/s find none there). The section solves from them to 1e-9
#: (``passive_starts`` replaces them, ``{}`` solves without).
PASSIVE_STARTS: Dict[float, Tuple[Tuple[float, ...], Tuple[float, ...], Dict[str, Any]]] = {
    2.5: ((0.2534, 0.1366, 3.9664, 1.8443, -0.812, -1.5054, 2.7777, 1.2629, 0.0, 0.0, -2.0197, -8.5213),
          (0.1004, 8.3645, 80.0008, 0.0899, -9.0176, 79.9725, 5.0, 3.9664, 1.011, -0.8149, -1.5054, 0.1671, 0.2825,
           0.8333, 0.9829), {"lift": 0.5, "motor_margin": 0.9}),
    3.5: ((0.1044, 0.2674, 4.1495, 1.9051, -0.7702, -1.3934, 3.0188, 1.5395, 0.0, 0.0, -2.8672, -10.0415),
          (0.0995, 8.9929, 79.4321, 0.0969, -8.9865, 79.6247, 5.0, 4.1495, 1.0421, -0.7582, -1.3934, 0.1702, 0.2839,
           0.8631, 0.9096), {}),
}

#: Halvings of the cone continuation's step (``find_periodic_stride``'s ``cone_halvings``) below and from
#: FAST_SPEED on (where a failed attempt costs tens of seconds and the motor-aware orbits' back
#: touch-downs ask twice the toes' mu: one attempt).
CONE_HALVINGS_SLOW = 2
CONE_HALVINGS_FAST = 0

#: The section's rows carry these beside :data:`flexspine.stride.family.FAMILY_COLUMNS` (not written to
#: the Parquet table): the front and back touch-downs' pinned ``|P_x| / P_y`` of the row's stride, the
#: touch-down cones held as equations (``"front"``, ``"back"``, ``"front, back"`` or ``""``), and the
#: flags of the plain orbit the cone solve answered.
SECTION_COLUMNS = ("touchdown_ratio_front", "touchdown_ratio_back", "cone", "plain_flags")

_ERRORS = (PeriodicOrbitError, InfeasibleStep, ValueError)

#: find_periodic_stride's options the section passes on (stride_family's own are dropped).
_SOLVE_KEYS = ("dt", "tol", "max_iter", "fd_step", "n_returns", "perturbation", "jacobian")


def _short(reason: str, n: int = 200) -> str:
    """The solver's own words on why it stopped (after its last "failed: "), at most n characters."""
    reason = " ".join(reason.split())
    if "failed: " in reason:
        reason = reason.rsplit("failed: ", 1)[1]
    return reason if len(reason) <= n else reason[: n - 3] + "..."


def _with(options: Dict[str, Any], **more: Any) -> Dict[str, Any]:
    out: Dict[str, Any] = dict(options)
    out.update(more)
    return out


def _row(spine: str, speed: float, k_s: float, factor: float) -> Dict[str, Any]:
    row: Dict[str, Any] = {c: math.nan for c in FAMILY_COLUMNS}
    row.update(spine=spine, speed=float(speed), k_s=float(k_s), k_s_factor=float(factor), status="infeasible",
               reason="", warm_start=False, stable=False, flags="", touchdown_ratio_front=math.nan,
               touchdown_ratio_back=math.nan, cone="", plain_flags="", sheet=0)
    return row


def _fill(row: Dict[str, Any], orbit: Any, robot: Any) -> None:
    """A family row's values from a periodic stride (status "ok" until its limits are looked at)."""
    stances = orbit.record.stances
    peak = max(float(st.peak_normal_force) for st in stances)
    row.update(status="ok", reason="", average_speed=orbit.average_speed, stride_length=orbit.stride_length,
               stride_time=orbit.stride_time, residual=orbit.residual, cost_of_transport=orbit.cost_of_transport,
               spectral_radius=orbit.spectral_radius, stable=bool(orbit.stable), phi_s0=orbit.phi_s0,
               phi_s0_deg=math.degrees(orbit.phi_s0), phi_B=float(orbit.state.phi_B),
               spring_energy=orbit.spring_energy, spring_peak=orbit.spring_peak, flags="; ".join(orbit.flags),
               peak_ground_force=peak, peak_ground_force_weights=peak / (float(robot.total_mass) * float(robot.g)),
               friction_demand=max(float(st.friction.mu) for st in stances),
               touchdown_ratio_front=orbit.touchdown_ratios[0], touchdown_ratio_back=orbit.touchdown_ratios[1],
               cone=", ".join(pair for pair, name in (("front", "front_touchdown_ratio"), ("back", "back_touchdown_ratio"))
                              if name in orbit.equations),
               plain_flags="; ".join(orbit.plain_flags))
    if orbit.flags:
        limit = binding_limit(robot, orbit.record) or orbit.flags[0]
        row.update(status="infeasible", reason=f"periodic, but beyond the robot's limits: {limit}")


def _cone_only(orbit: Any) -> bool:
    """Whether every flag of a periodic stride is a pinned touch-down impulse outside the friction cone."""
    return bool(orbit.flags) and all("touch-down impulse needs mu" in f for f in orbit.flags)


def _settle(row: Dict[str, Any], robot: Any, speed: float, orbit: Any, spine: Any, options: Dict[str, Any],
            halvings: int) -> Any:
    """Fill ``row`` from ``orbit``; if its only flags are touch-down cones, solve it again with
    ``within_limits=True`` from it and fill the row from that stride (or say why there is none).
    Returns the stride the row reports."""
    _fill(row, orbit, robot)
    if not _cone_only(orbit):
        return orbit
    try:
        inside = find_periodic_stride(robot, speed, spine=spine, guess=orbit, within_limits=True,
                                      cone_halvings=halvings, **options)
    except InfeasibleStride as exc:
        held = exc.stride if exc.stride is not None else orbit
        _fill(row, held, robot)
        row["reason"] += f"; with the touch-down cone held as an equation: {_short(exc.limit, 200)}"
        return held
    except _ERRORS as exc:
        row["reason"] += f"; the touch-down cone solve failed ({_short(str(exc), 160)})"
        return orbit
    _fill(row, inside, robot)
    return inside


def _continued(robot: Any, v0: float, orbit: Any, v1: float, options: Dict[str, Any], depth: int = 0,
               spine: str = "rigid") -> Any:
    """The orbit at v0 continued to v1 (warm starts, steps of at most MAX_SPEED_STEP, each halved twice at most)."""
    if abs(v1 - v0) > MAX_SPEED_STEP and depth == 0:
        mid = 0.5 * (v0 + v1)
        return _continued(robot, mid, _continued(robot, v0, orbit, mid, options, spine=spine), v1, options, spine=spine)
    try:
        return find_periodic_stride(robot, v1, spine=spine, guess=orbit, search_free=DEFAULT_FREE,
                                    **_with(options, max_iter=STEP_MAX_ITER))
    except _ERRORS:
        if depth >= 2:
            raise
    mid = 0.5 * (v0 + v1)
    return _continued(robot, mid, _continued(robot, v0, orbit, mid, options, depth + 1, spine), v1, options, depth + 1,
                      spine)


def _solve_options(options: Dict[str, Any]) -> Dict[str, Any]:
    """The section's options that find_periodic_stride takes (one stride re-simulated by default)."""
    base: Dict[str, Any] = {k: val for k, val in options.items() if k in _SOLVE_KEYS}
    base.setdefault("n_returns", 1)
    return base


def _passive(robot: Any, v: float, spine_guess: Any, previous: Optional[Tuple[float, Any]], base: Dict[str, Any],
             starts: Dict[float, Any], row: Dict[str, Any], halvings: int) -> Optional[Tuple[float, Any]]:
    """The passive row at speed v (eq. 21's k_s): from the given guess, the stored start, the previous
    speed's passive orbit (continuation), or the designed guess, in that order; then the cone solve if its
    only flags are touch-down cones. Returns (v, the plain passive orbit) for the next speed, or None."""
    springy = robot.replace(k_s=row["k_s"])
    tried: List[str] = []
    attempts: List[Tuple[str, str, Any, Dict[str, Any]]] = []
    if spine_guess is not None:
        attempts.append(("the given guess", "guess", spine_guess, base))
    if v in starts:
        z, p, swing = starts[v]
        attempts.append(("the stored start", "guess", (SectionState.from_vector(z), StrideParams.from_vector(p)),
                         _with(base, **swing)))
    if previous is not None:
        swing = {k: val for k, val in previous[1].map_options.items() if k in ("lift", "clearance", "motor_margin")}
        attempts.append((f"{previous[0]:g} m/s by continuation", "continue", previous, _with(base, **swing)))
    attempts.append(("the designed guess", "guess", None, base))
    for what, kind, start, opts in attempts:
        try:
            if kind == "continue":
                orbit = _continued(springy, start[0], start[1], v, opts, spine="passive")
                row["warm_start"] = True
            else:
                orbit = find_periodic_stride(springy, v, spine="passive", guess=start, **opts)
        except _ERRORS as exc:
            tried.append(f"from {what}: {_short(str(exc), 160)}")
            continue
        _settle(row, springy, v, orbit, "passive", opts, halvings)
        return (v, orbit)
    row["reason"] = "; ".join(tried)
    return None


def _slow_rows(robot: Any, speeds: Sequence[float], spines: Sequence[str], guesses: Dict[str, Any],
               options: Dict[str, Any], passive_starts: Dict[float, Any]) -> List[Dict[str, Any]]:
    """The rows below FAST_SPEED, from the highest speed down: the rigid orbit (the given or designed
    guess, then continuation in speed), the actuated one from the rigid stride at its speed, the passive
    one (``_passive``); each solved again inside the touch-down cone where that is its only limit."""
    base = _solve_options(options)
    rows: Dict[Tuple[str, float], Dict[str, Any]] = {}
    previous: Optional[Tuple[float, Any]] = None
    previous_passive: Optional[Tuple[float, Any]] = None
    for v in sorted((float(x) for x in speeds), reverse=True):
        t0 = time.perf_counter()
        rigid_row = _row("rigid", v, math.nan, math.nan)
        plain = None
        why: List[str] = []
        if previous is None and guesses.get("rigid") is not None:
            try:
                plain = find_periodic_stride(robot, v, spine="rigid", guess=guesses["rigid"], **base)
            except _ERRORS as exc:
                why.append(f"from the given guess: {_short(str(exc), 160)}")
        if plain is None and previous is not None:
            try:
                plain = _continued(robot, previous[0], previous[1], v, base)
                rigid_row["warm_start"] = True
            except _ERRORS as exc:
                why.append(f"continued from {previous[0]:g} m/s: {_short(str(exc), 160)}")
        if plain is None:
            try:
                plain = find_periodic_stride(robot, v, spine="rigid", **base)
            except _ERRORS as exc:
                why.append(f"from the designed guess: {_short(str(exc), 160)}")
        best = None
        if plain is not None:
            best = _settle(rigid_row, robot, v, plain, "rigid", base, CONE_HALVINGS_SLOW)
            previous = (v, plain)
        else:
            rigid_row["reason"] = "; ".join(why)
            previous = None
        rigid_row["solve_time"] = time.perf_counter() - t0
        rows[("rigid", v)] = rigid_row
        for spine in spines:
            if spine == "rigid":
                continue
            t1 = time.perf_counter()
            if spine == "passive":
                row = _row("passive", v, k_s_law(robot, v), 1.0)
                previous_passive = _passive(robot, v, guesses.get("passive") if previous_passive is None else None,
                                            previous_passive, base, passive_starts, row, CONE_HALVINGS_SLOW)
            else:
                row = _row("actuated", v, float(robot.k_s), math.nan)
                if best is None:
                    row["reason"] = f"no rigid orbit to start from ({_short('; '.join(why), 200)})"
                else:
                    try:
                        orbit = actuated_stride(robot, v, rigid=best, **base)
                        _settle(row, robot, v, orbit, orbit.spine_law, base, CONE_HALVINGS_SLOW)
                    except _ERRORS as exc:
                        row["reason"] = f"from the rigid orbit: {type(exc).__name__}: {exc}"
            row["solve_time"] = time.perf_counter() - t1
            rows[(spine, v)] = row
    return [rows[(sp, float(v))] for sp in spines for v in sorted(float(x) for x in speeds) if (sp, float(v)) in rows]


def _fast_rows(robot: Any, speeds: Sequence[float], spines: Sequence[str], guesses: Dict[str, Any],
               options: Dict[str, Any], motor_starts: Dict[float, Any]) -> List[Dict[str, Any]]:
    """The rows from FAST_SPEED on: rigid (clearance, then motor-aware), passive at eq. 21, actuated."""
    base: Dict[str, Any] = {k: val for k, val in options.items() if k in ("dt", "tol", "n_returns", "fd_step")}
    base.setdefault("n_returns", 1)
    clear_opts = _with(base, **CLEARANCE_OPTIONS)
    motor_opts = _with(base, **MOTOR_OPTIONS)
    max_iter = int(options.get("max_iter", 15))
    rows: Dict[Tuple[str, float], Dict[str, Any]] = {}
    previous: Optional[Tuple[float, Any]] = None
    for v in sorted(float(x) for x in speeds):
        t0 = time.perf_counter()
        rigid_row = _row("rigid", v, math.nan, math.nan)
        clear = motor = None
        why = ""
        try:
            if previous is None:
                start = guesses.get("rigid") or design_guess(robot, v, swing="retract", timing="gait_laws")
                clear = find_periodic_stride(robot, v, spine="rigid", guess=start,
                                             **_with(clear_opts, max_iter=FAST_MAX_ITER))
            else:
                clear = _continued(robot, previous[0], previous[1], v, clear_opts)
                rigid_row["warm_start"] = True
        except _ERRORS as exc:
            why = f"{type(exc).__name__}: {exc}"
        previous = (v, clear) if clear is not None else None
        stored = motor_starts.get(v)
        if stored is not None:
            try:
                start_zp = (SectionState.from_vector(stored[0]), StrideParams.from_vector(stored[1]))
                motor = find_periodic_stride(robot, v, spine="rigid", guess=start_zp,
                                             **_with(motor_opts, max_iter=max_iter))
                if motor.flags and not _cone_only(motor):
                    motor = None
            except _ERRORS:
                motor = None
        if clear is not None and motor is None:
            try:
                motor = find_periodic_stride(robot, v, spine="rigid", guess=clear, **_with(motor_opts, max_iter=max_iter))
            except _ERRORS as exc:
                why = f"{type(exc).__name__}: {exc}"
        best = motor if motor is not None else clear
        if best is not None:
            best = _settle(rigid_row, robot, v, best, "rigid", _with(motor_opts if motor is not None else clear_opts,
                                                                     max_iter=STEP_MAX_ITER), CONE_HALVINGS_FAST)
        rigid_row["solve_time"] = time.perf_counter() - t0
        if best is not None:
            if motor is None and rigid_row["status"] != "ok":
                rigid_row["reason"] += f"; the motor-aware swing finds no periodic stride from it ({_short(why, 120)})"
        else:
            rigid_row["reason"] = f"with the lift-off clearance: {why}"
        rows[("rigid", v)] = rigid_row
        start_opts = motor_opts if motor is not None else clear_opts
        for spine in spines:
            if spine == "rigid":
                continue
            t1 = time.perf_counter()
            ks = k_s_law(robot, v) if spine == "passive" else float(robot.k_s)
            row = _row(spine, v, ks, 1.0 if spine == "passive" else math.nan)
            if best is None:
                row["reason"] = f"no rigid orbit to start from ({_short(why, 160)})"
            elif spine == "actuated" and best.flags:
                # the actuated law is solved from the rigid orbit at its stride time: from one beyond the
                # motors it is not attempted here (docs/stride.md has the actuated orbits)
                row["reason"] = ("not solved: its start, the rigid orbit, is beyond the robot's limits ("
                                 + _short(binding_limit(robot, best.record) or best.flags[0], 160) + ")")
            else:
                try:
                    if spine == "passive":
                        orbit = find_periodic_stride(robot.replace(k_s=ks), v, spine="passive",
                                                     guess=guesses.get("passive") or best,
                                                     **_with(start_opts, max_iter=PASSIVE_MAX_ITER))
                    else:
                        orbit = actuated_stride(robot, v, rigid=best, **_with(start_opts, max_iter=max_iter))
                    _settle(row, robot.replace(k_s=ks) if spine == "passive" else robot, v, orbit,
                            "passive" if spine == "passive" else orbit.spine_law,
                            _with(start_opts, max_iter=STEP_MAX_ITER), CONE_HALVINGS_FAST)
                except _ERRORS as exc:
                    row["reason"] = f"from the rigid orbit: {type(exc).__name__}: {exc}"
            row["solve_time"] = time.perf_counter() - t1
            rows[(spine, v)] = row
    return [rows[(sp, float(v))] for sp in spines for v in sorted(float(x) for x in speeds)]


def stride_section(robot: Any, speeds: Sequence[float] = (2.5, 3.5, 5.2, 7.0), **options: Any
                   ) -> Tuple[List[str], List[Dict[str, Any]]]:
    """Lines for a report and the family rows: per speed, rigid / passive (eq. 21) / actuated.

    Parameters
    ----------
    robot : flexspine.Robot
        The robot.
    speeds : sequence of float
        Average speeds [m/s] (default Table 5's), each in
        :data:`flexspine.stride.periodic.SPEED_RANGE` (duplicates solved once).
    **options
        ``dt``, ``tol``, ``max_iter``, ``fd_step``, ``n_returns`` (default 1), ``perturbation``,
        ``jacobian``: passed to :func:`flexspine.stride.find_periodic_stride` (others, e.g.
        ``stride_family``'s ``workers``, are ignored); ``spines`` (default rigid, passive,
        actuated); ``guesses``: a dict spine -> a start for that spine's first speed (rigid:
        the highest speed below :data:`FAST_SPEED`, or the first from it on; passive: tried
        before the stored start); ``motor_starts``: speed -> (section state, parameters)
        vectors, starts of the motor-aware rigid bound tried first at the speeds from
        :data:`FAST_SPEED` on (default :data:`MOTOR_STARTS`; ``{}``: none);
        ``passive_starts``: speed -> (state, parameters, swing options), the passive spine's
        stored starts (default :data:`PASSIVE_STARTS`; ``{}``: none).

    Returns
    -------
    lines : list of str
        Markdown lines: a heading sentence, one line per speed, a closing note.

    Raises
    ------
    ValueError
        Speeds outside the range, no speed, a spine not of the three.
    records : list of dict
        The rows (:data:`flexspine.stride.family.FAMILY_COLUMNS` and :data:`SECTION_COLUMNS`) of
        the spines, ordered by spine then speed.

    Examples
    --------
    >>> import flexspine
    >>> lines, rows = stride_section(flexspine.Robot.bqr3(), [3.5], spines=("rigid",))
    >>> rows[0]["status"], rows[0]["cone"], round(rows[0]["touchdown_ratio_front"], 6)
    ('ok', 'front', 0.792)
    >>> "touch-down impulse needs mu = 0.866" in rows[0]["plain_flags"]
    True
    """
    spines = tuple(options.pop("spines", ("rigid", "passive", "actuated")))
    if not spines or any(sp not in ("rigid", "passive", "actuated") for sp in spines) or len(set(spines)) != len(spines):
        raise ValueError(f"spines must be distinct names of ('rigid', 'passive', 'actuated'), got {spines!r}")
    try:
        values = [float(v) for v in speeds]
    except (TypeError, ValueError):
        raise ValueError(f"speeds must be a sequence of numbers in [{SPEED_RANGE[0]}, {SPEED_RANGE[1]}] m/s, "
                         f"got {speeds!r}") from None
    if not values or not all(math.isfinite(v) and SPEED_RANGE[0] <= v <= SPEED_RANGE[1] for v in values):
        raise ValueError(f"speeds must be a non-empty sequence of numbers in [{SPEED_RANGE[0]}, {SPEED_RANGE[1]}] m/s, "
                         f"got {speeds!r}")
    speeds = sorted(set(values))
    guesses = dict(options.pop("guesses", {}) or {})
    starts = {float(k): val for k, val in dict(options.pop("motor_starts", MOTOR_STARTS) or {}).items()}
    passive_starts = {float(k): val for k, val in dict(options.pop("passive_starts", PASSIVE_STARTS) or {}).items()}
    slow = [float(v) for v in speeds if float(v) < FAST_SPEED]
    fast = [float(v) for v in speeds if float(v) >= FAST_SPEED]
    records: List[Dict[str, Any]] = []
    if slow:
        records += _slow_rows(robot, slow, spines, guesses, options, passive_starts)
    if fast:
        records += _fast_rows(robot, fast, spines, {k: g for k, g in guesses.items() if not slow}, options,
                              starts)
    return _lines(records), records


def _lines(records: Sequence[Dict[str, Any]]) -> List[str]:
    """The section's lines from its rows."""
    lo, hi = PAPER_PHI_S0_RANGE_DEG
    lines = [f"Periodic bounds (section just after the back touch-down, docs/model.md 9): the touch-down spine angle "
             f"phi_s0 each arrives at, beside the paper's start angles {lo:g} to {hi:g} deg (chosen there, with the "
             "spring's energy given for free). \"Runnable\": inside every limit of the robot file (motors, joint "
             "ranges, the toes' mu at the stances and at the touch-downs' pinned impulses |P_x| / P_y), the "
             "touch-down cone held as an equation where the plain orbit left it."]
    for v in sorted({float(r["speed"]) for r in records}):
        parts = []
        for r in (r for r in records if float(r["speed"]) == v):
            name = {"rigid": "rigid trunk", "passive": f"passive spine (k_s = {r['k_s']:.4g} N m/rad, eq. 21)",
                    "actuated": "actuated spine"}[r["spine"]]
            limited = r["status"] != "ok" and str(r["reason"]).startswith("periodic, but")
            if r["status"] == "ok" or limited:
                inside = lo <= r["phi_s0_deg"] <= hi
                where = ("locked" if r["spine"] == "rigid" else "set by its law" if r["spine"] == "actuated"
                         else ("inside" if inside else "outside") + " the paper's range")
                ratios = f"touch-down |P_x| / P_y {r['touchdown_ratio_front']:.3g} / {r['touchdown_ratio_back']:.3g}"
                if r.get("cone"):
                    ratios += (f" ({r['cone']} cone held; the plain orbit: "
                               f"{_short(str(r['plain_flags']), 200)})")
                parts.append(f"{name}: {'no stride the robot can run: periodic' if limited else 'runnable'}, phi_s0 = "
                             f"{round(r['phi_s0_deg'], 6) + 0.0:.3g} deg ({where}), CoT "
                             f"{r['cost_of_transport']:.3g}, largest |multiplier| {r['spectral_radius']:.3g}"
                             f"{'' if r['stable'] else ' (unstable open loop)'}, {ratios}"
                             + (f", {_short(str(r['reason']).split('periodic, but ', 1)[1], 400)}" if limited else ""))
            elif str(r["reason"]).startswith("not solved"):
                parts.append(f"{name}: {_short(r['reason'], 260)}")
            else:
                parts.append(f"{name}: no periodic stride ({_short(r['reason'])})")
        lines.append(f"- {v:g} m/s: " + "; ".join(parts) + ".")
    found = [r for r in records if r["spine"] == "passive" and (r["status"] == "ok"
                                                                 or str(r["reason"]).startswith("periodic, but"))]
    if not found:
        lines.append("No periodic stride with a passive spine was found at these speeds from the designed starts, so "
                     "the paper's phi_s0 has no periodic counterpart here (an actuated spine's phi_s0 is its law's).")
    else:
        valid = [r["phi_s0_deg"] for r in found if r["status"] == "ok"]
        limited = [r["phi_s0_deg"] for r in found if r["status"] != "ok"]

        def span(values: List[float]) -> str:
            lo_, hi_ = min(values), max(values)
            return f"{lo_:+.3g} deg" if f"{lo_:+.3g}" == f"{hi_:+.3g}" else f"{lo_:+.3g} to {hi_:+.3g} deg"

        text = (f"Inside every limit the passive spine arrives at phi_s0 = {span(valid)}"
                if valid else "No periodic passive stride here is inside every limit")
        if limited:
            text += (f"; the periodic strides beyond the robot's limits (not strides it can run) arrive at "
                     f"{span(limited)}")
        lines.append(text + " (an actuated spine's phi_s0 is its law's).")
    return lines
