"""Periodic strides across robots: continuation in the robot's parameters (docs/stride.md, "Across robots").

A periodic stride of one robot A is carried to another robot B by natural-parameter continuation
along the straight path between their parameters,

    theta(s) = (1 - s) theta_A + s theta_B,     s in [0, 1],

theta the robot's masses, lengths, CoM offsets and inertias (the eighteen parameters of
``Robot.to_dict`` and the spine damper ``c_s``; the CoM offsets and inertias are resolved, so a
default offset or inertia is interpolated as its value). The robot on the path carries B's limits.
A passive spine's stiffness follows eq. 21 along the path,

    k_s(s) = k_s,law(theta(s), v) + (1 - s) (k_s,A - k_s,law(theta_A, v)),

(k_s,A the orbit's own stiffness: it starts at A's spring and ends at eq. 21's for B), or, with
a given ``k_s``, the line ``(1 - s) k_s,A + s k_s``. At each step the orbit is solved again with
:func:`flexspine.stride.find_periodic_stride` from the previous step's orbit (the square problem's
free parameters in the search, the previous orbit's Jacobian as Broyden's start: the pieces of
:mod:`flexspine.stride.family`'s continuation in speed and k_s). A step that fails is halved; a
step that converges in at most :data:`EASY_ITERATIONS` iterations doubles the next one (up to
``max_step``); a failed step is first tried once more with every parameter free in the search
(``widen``). Where the step falls below ``min_step`` the continuation stops with a
:class:`~flexspine.numerics.periodic.PeriodicOrbitError` naming the fraction reached.
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Mapping, Optional, Tuple

import numpy as np

from ..numerics.periodic import PeriodicOrbitError
from .family import _SOLVE_ERRORS, WARM_MAX_ITER, _solve, k_s_law
from .periodic import DEFAULT_SEARCH_FREE, SPEED_RANGE, PeriodicStride, find_periodic_stride
from .state import SectionState, StrideParams

__all__ = ["interpolate_robot", "robot_continuation", "EASY_ITERATIONS", "MAP_OPTIONS"]

#: A step whose solve took at most this many iterations (search and square problem) doubles the next step.
EASY_ITERATIONS = 3
#: The stride map's options an orbit's ``map_options`` hands to :func:`find_periodic_stride`.
MAP_OPTIONS = ("dt", "swing", "retraction", "half_wave", "lift", "clearance", "motor_margin", "contact",
               "impact_spine")
#: The designs a robot continuation follows.
_DESIGNS = ("rigid", "passive", "actuated")


def _robot(name: str, robot: Any) -> Any:
    from ..robot import Robot

    if not isinstance(robot, Robot):
        raise ValueError(f"{name} must be a flexspine.Robot, got {type(robot).__name__}")
    return robot


def _fraction(name: str, s: Any) -> float:
    if isinstance(s, bool) or not isinstance(s, (int, float, np.integer, np.floating)) or not math.isfinite(float(s)) \
            or not 0.0 <= float(s) <= 1.0:
        raise ValueError(f"{name} must be a fraction of the path from robot A to robot B in [0, 1], got {s!r}")
    return float(s)


def interpolate_robot(robot_a: Any, robot_b: Any, s: float, *, k_s: Optional[float] = None) -> Any:
    """The robot at fraction ``s`` of the straight path from ``robot_a`` to ``robot_b``.

    Parameters
    ----------
    robot_a, robot_b : flexspine.Robot
        The ends of the path.
    s : float
        The fraction, in [0, 1] (0: ``robot_a`` itself; every other point carries ``robot_b``'s limits).
    k_s : float, optional
        The spine stiffness [N m/rad] of the interpolated robot (default: interpolated too).

    Returns
    -------
    flexspine.Robot

    Raises
    ------
    ValueError
        A robot that is not a ``flexspine.Robot``, ``s`` outside [0, 1], a bad ``k_s``.

    Examples
    --------
    >>> import flexspine
    >>> a = flexspine.Robot.bqr3()
    >>> b = a.replace(m_bF=20.0, J_bF=0.2)
    >>> round(interpolate_robot(a, b, 0.5).m_bF, 6)
    18.04
    """
    a, b = _robot("robot_a", robot_a), _robot("robot_b", robot_b)
    s = _fraction("s", s)
    if s == 0.0 and k_s is None:
        return a
    da, db = a.to_dict(), b.to_dict()
    d = {k: (1.0 - s) * float(da.get(k, 0.0)) + s * float(db.get(k, 0.0)) for k in dict.fromkeys([*da, *db])}
    if k_s is not None:
        d["k_s"] = k_s
    out = type(a).from_dict(d)
    return out.replace(limits=a.limits if s == 0.0 else b.limits)


def _orbit_parts(orbit: Any, design: Optional[str], options: Mapping[str, Any]
                 ) -> Tuple[Tuple[SectionState, StrideParams], Any, Dict[str, Any], Optional[float]]:
    """(state, params), the map's spine (a design name or an actuated spine's law), the map options
    and the orbit's own k_s, from any orbit form."""
    if orbit is None:
        raise ValueError("orbit: no orbit to continue (give a PeriodicStride, an orbit with state, params and "
                         "map_options, or a (SectionState, StrideParams) pair)")
    k_own: Optional[float] = None
    if isinstance(orbit, (tuple, list)):
        if len(orbit) != 2:
            raise ValueError(f"orbit: a (section state, parameters) pair, got {len(orbit)} items")
        z, p = orbit
        z = z if isinstance(z, SectionState) else SectionState.from_vector(z)
        p = p if isinstance(p, StrideParams) else StrideParams.from_vector(p)
        if design is None:
            raise ValueError("design: a (state, params) orbit does not say its design; give design='rigid' or 'passive'")
        spine: Any = design
        opts: Dict[str, Any] = {}
    elif isinstance(orbit, Mapping):
        if "state" not in orbit or "params" not in orbit:
            raise ValueError(f"orbit: a dict orbit needs 'state' and 'params', got keys {sorted(orbit)}")
        z, p = SectionState.from_vector(orbit["state"]), StrideParams.from_vector(orbit["params"])
        opts = dict(orbit.get("map_options", {}) or {})
        spine = opts.get("spine", "rigid")
        k_own = orbit.get("k_s")
    else:
        try:
            z, p, opts = orbit.state, orbit.params, dict(orbit.map_options)
        except AttributeError:
            raise ValueError(f"orbit must be a PeriodicStride, an orbit with state, params and map_options, or a "
                             f"(SectionState, StrideParams) pair, got {type(orbit).__name__}") from None
        spine = orbit.spine_law if isinstance(orbit, PeriodicStride) and orbit.spine_law is not None \
            else (orbit.spine if isinstance(orbit, PeriodicStride) else opts.get("spine", "rigid"))
        k_own = getattr(orbit, "k_s", None)
    name = spine if isinstance(spine, str) else "actuated"
    if name not in _DESIGNS:
        raise ValueError(f"orbit: unknown spine {spine!r} in its map options; one of {_DESIGNS}")
    if name == "actuated" and isinstance(spine, str):
        raise ValueError("orbit: an actuated orbit is continued on its spine law (a PeriodicStride of "
                         "flexspine.stride.family.actuated_stride); this orbit carries none")
    if design is not None and design != name:
        raise ValueError(f"design: the orbit is a {name} orbit, not {design!r} (a robot continuation keeps the design)")
    if opts.get("force_shape", "proportional") != "proportional":
        raise ValueError(f"orbit: its map's force_shape {opts['force_shape']!r} is not find_periodic_stride's "
                         "('proportional'): the orbit cannot be continued on its own map")
    opts = {k: v for k, v in opts.items() if k in MAP_OPTIONS and v is not None}
    opts.update({k: v for k, v in options.items()})
    if k_own is not None:
        k_own = float(k_own)
        if not (math.isfinite(k_own) and k_own >= 0.0):
            raise ValueError(f"orbit: its k_s must be a finite stiffness >= 0 [N m/rad], got {k_own!r}")
    return (z, p), spine, opts, k_own


def robot_continuation(robot_a: Any, robot_b: Any, orbit: Any, speed: float, *, design: Optional[str] = None,
                       k_s: Optional[float] = None, to: float = 1.0, step: float = 0.25, min_step: float = 1.0 / 64.0,
                       max_step: float = 0.5, max_iter: int = WARM_MAX_ITER, widen: bool = True,
                       path: Optional[List[Dict[str, Any]]] = None, **options: Any) -> PeriodicStride:
    """Continue a periodic stride of ``robot_a`` to ``robot_b`` along the straight path of their parameters.

    Parameters
    ----------
    robot_a : flexspine.Robot
        The robot the orbit belongs to (its ``k_s`` is the passive spring unless the orbit carries one).
    robot_b : flexspine.Robot
        The robot to reach (its limits are the path's).
    orbit : PeriodicStride, orbit or (SectionState, StrideParams)
        A periodic stride of ``robot_a`` at ``speed``: a ``PeriodicStride``, an object with ``state``,
        ``params``, ``map_options`` (and a passive spine's ``k_s``), such as an optimum's orbit, a dict
        of those, or a (state, params) pair with ``design``.
    speed : float
        The average speed held along the path [m/s], in 0.5 .. 10.
    design : {"rigid", "passive", "actuated"}, optional
        The orbit's design (default: the orbit's own; another one raises).
    k_s : float, optional
        A passive spine's stiffness at ``robot_b`` [N m/rad] (default: eq. 21's along the path).
    to : float
        The fraction of the path to reach, in [0, 1] (0: the orbit solved again on ``robot_a``).
    step, min_step, max_step : float
        The first, smallest and largest step in s, with 0 < min_step <= step <= max_step <= 1.
    max_iter : int
        Iterations of each step's solve (the first solve on ``robot_a`` takes at least 40).
    widen : bool
        A failed step is solved once more with every parameter of
        :data:`~flexspine.stride.periodic.DEFAULT_SEARCH_FREE` free in the minimum-norm search before it
        is halved (unless ``search_free`` is given).
    path : list, optional
        If given, one dict per converged point is appended (``s``, ``k_s``, ``iterations``) and one per
        failed step (``s``, ``failed``: the reason).
    **options
        Passed to :func:`flexspine.stride.find_periodic_stride` (over the orbit's map options);
        ``n_returns`` defaults to 1 (the path's strides are starts, not results).

    Returns
    -------
    PeriodicStride
        The periodic stride of the robot at ``to`` (``robot_b`` at 1, with its k_s as above).

    Raises
    ------
    ValueError
        Robots that are not ``flexspine.Robot``, no orbit or an orbit of another design than
        ``design``, ``to`` outside [0, 1], bad steps, a bad ``k_s`` or speed.
    flexspine.numerics.periodic.PeriodicOrbitError
        The orbit is not periodic for ``robot_a`` within the solver's reach, or the continuation
        stopped: the message names the fraction of the path reached.

    Examples
    --------
    >>> import flexspine
    >>> from flexspine.studies.compare_spines import random_robots
    >>> a, b = random_robots(2, seed=0)
    >>> rigid = find_periodic_stride(a, 3.5, dt=2e-3, jacobian="exact")              # doctest: +SKIP
    >>> robot_continuation(a, b, rigid, 3.5, dt=2e-3, jacobian="exact").residual < 1e-9  # doctest: +SKIP
    True
    """
    a, b = _robot("robot_a", robot_a), _robot("robot_b", robot_b)
    if design is not None and design not in _DESIGNS:
        raise ValueError(f"design must be one of {_DESIGNS} or None (the orbit's own), got {design!r}")
    target = _fraction("to", to)
    h0, h_min, h_max = (float(x) if isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)
                        else math.nan for x in (step, min_step, max_step))
    if not (0.0 < h_min <= h0 <= h_max <= 1.0):
        raise ValueError(f"steps: need 0 < min_step <= step <= max_step <= 1, got min_step={min_step!r}, "
                         f"step={step!r}, max_step={max_step!r}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or not 1 <= max_iter <= 10000:
        raise ValueError(f"max_iter must be an int in 1 .. 10000, got {max_iter!r}")
    if isinstance(speed, bool) or not isinstance(speed, (int, float, np.integer, np.floating)) \
            or not (math.isfinite(float(speed)) and SPEED_RANGE[0] <= float(speed) <= SPEED_RANGE[1]):
        raise ValueError(f"speed must be an average speed in {SPEED_RANGE[0]:g} .. {SPEED_RANGE[1]:g} m/s, got {speed!r}")
    v = float(speed)
    if k_s is not None and (isinstance(k_s, bool) or not isinstance(k_s, (int, float, np.integer, np.floating))
                            or not (math.isfinite(float(k_s)) and float(k_s) >= 0.0)):
        raise ValueError(f"k_s must be a finite stiffness >= 0 [N m/rad] or None (eq. 21), got {k_s!r}")
    options = dict(options)
    options.setdefault("n_returns", 1)
    for key in ("spine", "guess", "max_iter"):
        if key in options:
            raise ValueError(f"{key} is set by the continuation (the orbit's spine, the previous point, max_iter)")
    if not isinstance(widen, (bool, np.bool_)):
        raise ValueError(f"widen must be True or False, got {widen!r}")
    wide = bool(widen) and "search_free" not in options
    guess, spine, opts, k_own = _orbit_parts(orbit, design, options)
    name = spine if isinstance(spine, str) else "actuated"
    passive = name == "passive"
    k_a = (k_own if k_own is not None else float(a.k_s)) if passive else float(a.k_s)
    law_a = k_s_law(a, v)

    def robot_at(s: float) -> Tuple[Any, float]:
        if s == 0.0:
            return a.replace(k_s=k_a), k_a
        if not passive:
            r = interpolate_robot(a, b, s)
            return r, float(r.k_s)
        if k_s is None:
            geometry = interpolate_robot(a, b, s, k_s=0.0)
            k = max(0.0, k_s_law(geometry, v) + (1.0 - s) * (k_a - law_a))
        else:
            k = (1.0 - s) * k_a + s * float(k_s)
        return interpolate_robot(a, b, s, k_s=k), k

    def record(entry: Dict[str, Any]) -> None:
        if path is not None:
            path.append(entry)

    r0, k0 = robot_at(0.0)
    first: Dict[str, Any] = dict(opts, max_iter=max(40, int(max_iter)))
    try:
        current = find_periodic_stride(r0, v, spine=spine, guess=guess, **first)
    except PeriodicOrbitError as exc:
        raise PeriodicOrbitError(f"the robot continuation reached s = 0 of {target:g}: the orbit is not a periodic "
                                 f"stride of robot A at {v:g} m/s: {exc.reason}", z=exc.z, p=exc.p,
                                 residual_norm=exc.residual_norm, iterations=exc.iterations) from exc
    record({"s": 0.0, "k_s": k0, "iterations": _iterations(current)})
    s, h = 0.0, h0
    steps: Dict[str, Any] = dict(opts, max_iter=int(max_iter))
    while s < target:
        t = min(target, s + h)
        r_t, k_t = robot_at(t)
        try:
            try:
                nxt = _solve(r_t, spine, v, current, steps, reuse=True)
            except _SOLVE_ERRORS as exc:
                if not wide:
                    raise
                record({"s": t, "failed": getattr(exc, "reason", str(exc)), "widen": True})
                # once more with every parameter free in the minimum-norm search: the nearest orbit may
                # move a touch-down angle or a swing time where the square problem's two cannot
                nxt = _solve(r_t, spine, v, current, dict(steps, search_free=DEFAULT_SEARCH_FREE), reuse=False)
        except _SOLVE_ERRORS as exc:
            why = getattr(exc, "reason", str(exc))
            record({"s": t, "failed": why})
            h *= 0.5
            if h < h_min:
                raise PeriodicOrbitError(
                    f"the robot continuation reached s = {s:.6g} of {target:g} (the step to s = {t:.6g} failed and "
                    f"a step below min_step = {h_min:g} is not taken: {why})") from exc
            continue
        s, current = t, nxt
        n = _iterations(nxt)
        record({"s": s, "k_s": k_t, "iterations": n})
        if n <= EASY_ITERATIONS:
            h = min(h_max, 2.0 * h)
    return current


def _iterations(orbit: PeriodicStride) -> int:
    """Iterations of a stride's solve: the minimum-norm search's and the square problem's."""
    search = orbit.search.iterations if orbit.search is not None else 0
    return int(search) + int(orbit.orbit.iterations)
