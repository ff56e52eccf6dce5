"""Families of periodic strides over speed and spine stiffness (docs/stride-families.md).

:func:`stride_family` solves a periodic stride (:func:`flexspine.stride.find_periodic_stride`)
at every point of a (speed, k_s) grid by natural-parameter continuation: along each k_s
line the speeds are taken in increasing order and every solve starts from the previous
point's orbit (``guess=orbit``: the search starts at it, with the square problem's two
free parameters, at most WARM_MAX_ITER iterations); a step that fails is halved (up to
MAX_HALVINGS times, in speed and k_s together: the branch is followed through intermediate
points that are not rows),
and when that fails too the point is solved again from the designed guess. A warm solve starts
from the previous orbit's square-problem Jacobian (``PeriodicOrbit.shooting_jacobian``) and
Broyden-updates it (``find_periodic_stride(initial_jacobian=...)``), evaluating the Jacobian
only at the new root (``reuse_jacobian=False``: differenced at the first iterate). The first point
of a line starts from the previous line's first orbit (continuation in k_s, in one
process), else from the designed guess. A point whose solves all fail is a row with
``status = "infeasible"`` and the solver's reason, never values; the next point then starts
again from the designed guess.

The spine: ``"rigid"`` (k_s plays no part: one row per speed, ``k_s`` nan), ``"passive"``
(the spring k_s of the grid), ``"actuated"`` (the spine driven by the harmonic law

    phi_S(t) = A cos(2 pi t / T - pi / 2),   A = ``actuated_amplitude`` (default 0.05 rad),

beside the spring k_s of the grid, with T the stride time of the rigid orbit at the same
speed: the rigid orbit is solved first, and the actuated one from it with the stride time
held at T, docs/stride.md). The stiffness axis is given in N m / rad
(``k_s``) or as factors of eq. 21's stiffness at each speed (``k_s_factors``):

    k_s,law(v) = pi^2 J_S f(v)^2 / beta(v)^2,   J_S = J_bF + m_bF c_bF^2           (eq. 21)

with f, beta the gait laws (eq. 10) at the speed.

:func:`write_family` writes the rows as one Parquet file (pyarrow), replaced whole or not at
all. Large grids run their k_s lines in worker processes (``workers``) or as Dask tasks
(``backend="dask"``).

``continuation="arclength"`` follows each line's branch by pseudo-arclength continuation in the
speed instead (:mod:`flexspine.numerics.continuation`): the speed a parameter of the map, the
section pitch held at the line's first orbit's, folds passed; every crossing of a grid speed is a
row (``sheet``: the folds before it).
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any, Dict, Iterator, List, Optional, Sequence, Tuple, cast

import numpy as np

from ..gait import gait_laws
from ..numerics.periodic import InfeasibleStep, PeriodicOrbitError
from .periodic import DEFAULT_FREE, SPEED_RANGE, find_periodic_stride

__all__ = ["stride_family", "write_family", "actuated_stride", "k_s_law", "FAMILY_SPINES", "FAMILY_COLUMNS", "MAP_QUANTITIES",
           "CONTINUATIONS", "BACKENDS"]

#: Environment of the worker processes (one thread each: the lines are the parallelism).
WORKER_ENV = {"RAYON_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: How the k_s lines of a family run in parallel (:func:`stride_family`'s ``backend``).
BACKENDS = ("processes", "dask")
#: Dask configuration of a LocalCluster the family starts itself: no statistical profiler and slower
#: monitors (the tasks are long; the sweep's LocalCluster does the same).
DASK_CONFIG = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "1s",
               "distributed.worker.memory.monitor-interval": "1s",
               "distributed.admin.system-monitor.interval": "5s"}
#: The spines of a family.
FAMILY_SPINES = ("rigid", "passive", "actuated")
#: The columns of a family's table, with units.
FAMILY_COLUMNS = {
    "spine": "", "speed": "m/s", "k_s": "N m/rad", "k_s_factor": "1 (of eq. 21)", "status": "", "reason": "",
    "warm_start": "", "average_speed": "m/s", "stride_length": "m", "stride_time": "s", "residual": "",
    "cost_of_transport": "1", "spectral_radius": "1", "stable": "", "phi_s0": "rad", "phi_s0_deg": "deg",
    "phi_B": "rad", "spring_energy": "J", "spring_peak": "J", "peak_ground_force": "N",
    "peak_ground_force_weights": "1", "friction_demand": "1", "flags": "", "solve_time": "s", "sheet": "",
}
#: The quantities of the family's maps (column, label).
MAP_QUANTITIES = (("cost_of_transport", "cost of transport"), ("spectral_radius", "largest |multiplier|"),
                  ("phi_s0_deg", "phi_s0 at touch-down [deg]"),
                  ("peak_ground_force_weights", "peak ground force [weights]"),
                  ("friction_demand", "friction demand |lambda_x| / lambda_y"))


def k_s_law(robot: Any, speed: float) -> float:
    """Eq. 21's spine stiffness at ``speed`` [N m / rad] (gait laws f, beta of eq. 10).

    Parameters
    ----------
    robot : flexspine.Robot
        Its front trunk gives J_S = J_bF + m_bF c_bF^2.
    speed : float
        [m/s].

    Returns
    -------
    float

    Examples
    --------
    >>> import flexspine
    >>> round(k_s_law(flexspine.Robot.bqr3(), 3.5), 3)
    233.275
    """
    laws = gait_laws(float(speed))
    J_S = float(robot.J_bF) + float(robot.m_bF) * float(robot.c_bF) ** 2
    return math.pi ** 2 * J_S * float(laws.f) ** 2 / float(laws.beta) ** 2


def _stance_peaks(orbit: Any, robot: Any) -> Dict[str, float]:
    stances = orbit.record.stances
    peak = max(float(s.peak_normal_force) for s in stances)
    mu = max(float(s.friction.mu) for s in stances)
    weight = float(robot.total_mass) * float(robot.g)
    return {"peak_ground_force": peak, "peak_ground_force_weights": peak / weight, "friction_demand": mu}


def _row(spine: str, speed: float, k_s: float, factor: float) -> Dict[str, Any]:
    row: Dict[str, Any] = {c: math.nan for c in FAMILY_COLUMNS}
    row.update(spine=spine, speed=float(speed), k_s=float(k_s), k_s_factor=float(factor), status="infeasible",
               reason="", warm_start=False, stable=False, flags="", sheet=0)
    return row


def _solve(robot: Any, spine: str, speed: float, guess: Any, options: Dict[str, Any], reuse: bool = False) -> Any:
    """A cold solve from the designed guess, or a warm one from the previous orbit: then the search's free
    parameters are the square problem's (DEFAULT_FREE), the step of natural-parameter continuation."""
    opts = dict(options)
    if guess is not None:
        opts.setdefault("search_free", DEFAULT_FREE)
        J = getattr(getattr(guess, "orbit", None), "shooting_jacobian", None)
        if reuse and J is not None and tuple(guess.free) == tuple(opts.get("free", DEFAULT_FREE)) \
                and guess.spine == spine and opts.get("method", "minimum_norm") == "minimum_norm":
            # the neighbouring orbit's square-problem Jacobian: the warm solves Broyden-update it
            opts.setdefault("initial_jacobian", J)
    return find_periodic_stride(robot, speed, spine=spine, guess=guess, **opts)


#: The continuation methods of :func:`stride_family`.
CONTINUATIONS = ("natural", "arclength")
#: Iterations of a warm solve (a continuation step converges in a few; a failing one is cut short).
WARM_MAX_ITER = 12
#: Times a failed continuation step is halved (speed steps down to 1/4) before the cold solve.
MAX_HALVINGS = 2
_SOLVE_ERRORS = (PeriodicOrbitError, InfeasibleStep, ValueError)


def _warm(make: Any, spine: str, start: Tuple[float, float], orbit: Any, end: Tuple[float, float],
          options: Dict[str, Any], depth: int = 0, reuse: bool = True) -> Any:
    """Continue ``orbit`` at start = (speed, k_s) to end: one warm solve, else through the midpoint of both
    (halved steps, MAX_HALVINGS times)."""
    opts = dict(options)
    opts["max_iter"] = min(int(opts.get("max_iter", 40)), WARM_MAX_ITER)
    try:
        return _solve(make(*end), spine, end[0], orbit, opts, reuse)
    except _SOLVE_ERRORS:
        if depth >= MAX_HALVINGS:
            raise
    mid = (0.5 * (start[0] + end[0]), 0.5 * (start[1] + end[1]))
    between = _warm(make, spine, start, orbit, mid, options, depth + 1, reuse)
    return _warm(make, spine, mid, between, end, options, depth + 1, reuse)


#: The default amplitude A of the actuated spine's harmonic law [rad].
ACTUATED_AMPLITUDE = 0.05


def actuated_stride(robot: Any, speed: float, *, amplitude: float = ACTUATED_AMPLITUDE, rigid: Any = None,
                    **options: Any) -> Any:
    """The periodic bound with the spine driven by ``phi_S(t) = A cos(2 pi t / T - pi / 2)``.

    T is the stride time of the rigid orbit at ``speed`` (solved first, or ``rigid``), and
    the actuated orbit is solved from it with the stride time held at T (the law repeats
    only then; ``find_periodic_stride`` frees ``back_impulse_y`` for it, docs/stride.md).
    The law starts at phi_S = 0 with the rate ``2 pi A / T`` at the section.

    Parameters
    ----------
    robot : flexspine.Robot
        The robot (its spring k_s acts beside the law; the actuator gives the rest).
    speed : float
        Average speed [m/s].
    amplitude : float
        A [rad], in (0, 1).
    rigid : PeriodicStride, optional
        The rigid orbit at ``speed`` (default: solved here).
    **options
        Passed to :func:`flexspine.stride.find_periodic_stride`.

    Returns
    -------
    PeriodicStride
        The actuated orbit (``spine == "actuated"``, ``spine_law`` the law).

    Raises
    ------
    ValueError
        A bad amplitude.
    flexspine.numerics.periodic.PeriodicOrbitError
        No periodic stride (rigid or actuated), with the solver's reason.

    Examples
    --------
    >>> import flexspine
    >>> orbit = actuated_stride(flexspine.Robot.bqr3(), 3.5)
    >>> orbit.spine, orbit.residual < 1e-9, round(orbit.stride_time, 3)
    ('actuated', True, 0.434)
    """
    from ..constraints import JointTrajectory

    amplitude = float(amplitude)
    if not (math.isfinite(amplitude) and 0.0 < amplitude < 1.0):
        raise ValueError(f"amplitude must be finite and in (0, 1) rad, got {amplitude!r}")
    if rigid is None:
        rigid = find_periodic_stride(robot, speed, spine="rigid", **options)
    law = JointTrajectory.harmonic("phi_S", offset=0.0, amplitude=amplitude, omega=2.0 * math.pi / rigid.stride_time,
                                   phase=-math.pi / 2)
    return find_periodic_stride(robot, speed, spine=cast(Any, law), guess=rigid, **options)


def _actuated(robot: Any, rigid_robot: Any, speed: float, previous: Any, options: Dict[str, Any],
              reuse: bool = True) -> Tuple[Any, Any]:
    """The actuated orbit at ``speed`` for a family: the rigid orbit (warm from ``previous`` = (speed, rigid
    orbit) if given, else cold), then :func:`actuated_stride` from it. Returns (actuated orbit, rigid orbit)."""
    opts = dict(options)
    amplitude = opts.pop("actuated_amplitude", ACTUATED_AMPLITUDE)
    if previous is not None:
        rigid = _warm(lambda v, ks: rigid_robot, "rigid", (previous[0], 0.0), previous[1], (speed, 0.0), opts,
                      reuse=reuse)
    else:
        rigid = _solve(rigid_robot, "rigid", speed, None, opts)
    return actuated_stride(robot, speed, amplitude=amplitude, rigid=rigid, **opts), rigid


def _line(base: Any, spine: str, speeds: Sequence[float], k_s: float, factors: Sequence[float],
          options: Dict[str, Any], seed: Any = None, guess: Any = None) -> Tuple[List[Dict[str, Any]], Any]:
    """One line of the grid: the speeds in order at one stiffness (or one factor of eq. 21).

    ``base`` is the robot (pickled whole for the workers, its limits, which make the rows' flags,
    included). Returns the rows and the orbit of the line's first speed (the next line's seed), or None."""
    options = dict(options)
    reuse = bool(options.pop("reuse_jacobian", True))
    if options.pop("continuation", "natural") == "arclength":
        return _arclength_line(base, spine, speeds, k_s, factors, options, guess, reuse, seed)
    rows = []
    previous: Any = seed          # (speed, k_s, orbit) to continue from
    first: Any = None

    def make(v: float, ks_value: float) -> Any:
        return base if spine == "rigid" else base.replace(k_s=ks_value)

    for k, (speed, factor) in enumerate(zip(speeds, factors)):
        ks = float(k_s) if math.isnan(factor) else factor * k_s_law(base, speed)
        row = _row(spine, speed, ks if spine != "rigid" else math.nan, factor)
        robot = make(speed, ks)
        t0 = time.perf_counter()
        orbit = None
        if spine == "actuated":
            try:
                orbit, rigid = _actuated(robot, base, speed, None if previous is None else (previous[0], previous[3]),
                                         options, reuse)
            except _SOLVE_ERRORS as exc:
                row["reason"] = f"{type(exc).__name__}: {exc}"
                row["solve_time"] = time.perf_counter() - t0
                previous = None
                rows.append(row)
                continue
        elif previous is not None:
            try:
                orbit = _warm(make, spine, (previous[0], previous[1]), previous[2], (speed, ks), options, reuse=reuse)
                row["warm_start"] = True
            except _SOLVE_ERRORS as exc:
                row["reason"] = f"{type(exc).__name__}: {exc}"
        if orbit is None and guess is not None and k == 0:
            try:
                orbit = find_periodic_stride(robot, speed, spine=spine, guess=guess, **options)
            except _SOLVE_ERRORS as exc:
                row["reason"] = f"from the given guess: {type(exc).__name__}: {exc}"
        if orbit is None:
            try:
                orbit = _solve(robot, spine, speed, None, options)
            except _SOLVE_ERRORS as exc:
                cold = f"{type(exc).__name__}: {exc}"
                row["reason"] = (f"continued from {previous[0]:g} m/s, k_s = {previous[1]:.4g} N m/rad: {row['reason']}; "
                                 f"from the designed guess: {cold}" if previous is not None else cold)
        row["solve_time"] = time.perf_counter() - t0
        if orbit is None:
            previous = None
            rows.append(row)
            continue
        previous = (speed, ks if spine != "rigid" else 0.0, orbit) + ((rigid,) if spine == "actuated" else ())
        if k == 0:
            first = previous
        _fill(row, orbit, robot)
        rows.append(row)
    return rows, first


class _SpeedMap:
    """The stride map with the average speed appended to its parameters (``"speed"``), and the
    square problem's extra equations with the speed as their target: a return map whose
    continuation parameter is the speed. On a line of eq.-21 factors the spring follows the
    speed, ``k_s = factor k_s,law(v)`` (one StrideMap per speed, the last few kept)."""

    def __init__(self, base: Any, spine: str, k_s: float, factor: float, map_options: Dict[str, Any],
                 pitch: float, speed: float):
        from .map import StrideMap
        from .state import StrideParams

        self._make = StrideMap
        self.base, self.spine, self.k_s, self.factor, self.options = base, spine, float(k_s), float(factor), map_options
        self.pitch = float(pitch)
        self.parameters = tuple(StrideParams.FIELDS) + ("speed",)
        self._maps: Dict[float, Any] = {}
        self.fields = self._map(speed).fields
        self._i_pitch = self.fields.index("phi_B")
        self._key: Any = None
        self._rec: Any = None

    def robot(self, v: float) -> Any:
        if self.spine == "rigid":
            return self.base
        return self.base.replace(k_s=self.k_s if math.isnan(self.factor) else self.factor * k_s_law(self.base, v))

    def _cache_key(self, v: float) -> float:
        return math.nan if (self.spine == "rigid" or math.isnan(self.factor)) else float(v)

    def _target(self, p: np.ndarray) -> float:
        return float(p[-1])

    def _map(self, v: float) -> Any:
        key = self._cache_key(v)
        for k, m in self._maps.items():
            if k == key or (math.isnan(k) and math.isnan(key)):
                return m
        if len(self._maps) > 8:
            self._maps.pop(next(iter(self._maps)))
        m = self._make(self.robot(v), **self.options)
        m.book = False
        self._maps[key] = m
        return m

    def __call__(self, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        inner = self._map(float(p[-1]))
        out = inner(z, p[:-1])
        self._key, self._rec = (z.tobytes(), p.tobytes()), inner.last_record
        return out

    def extra(self, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        if self._key != (z.tobytes(), p.tobytes()):
            self(z, p)
        return np.array([self._rec.average_speed - self._target(p), float(z[self._i_pitch]) - self.pitch])


class _StiffnessMap(_SpeedMap):
    """The passive spine's stride map with the spring appended to its parameters (``"k_s"``), the
    square problem's extra equations at the fixed speed ``speed``: a return map whose continuation
    parameter is k_s (one StrideMap per k_s, the last few kept)."""

    def __init__(self, base: Any, map_options: Dict[str, Any], pitch: float, speed: float, k_s: float):
        self.speed = float(speed)
        super().__init__(base, "passive", k_s, math.nan, map_options, pitch, k_s)
        self.parameters = self.parameters[:-1] + ("k_s",)

    def robot(self, v: float) -> Any:
        return self.base.replace(k_s=float(v))

    def _cache_key(self, v: float) -> float:
        return float(v)

    def _target(self, p: np.ndarray) -> float:
        return self.speed

    def __call__(self, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        if not float(p[-1]) >= 0.0:
            raise InfeasibleStep(f"k_s = {float(p[-1]):.6g} N m/rad < 0")
        return super().__call__(z, p)


def _seed_in_k_s(base: Any, seed: Any, k_s: float, options: Dict[str, Any], reuse: bool) -> Any:
    """The orbit at spring ``k_s`` on the branch through ``seed = (speed, k_s0, orbit)``: pseudo-arclength
    continuation in k_s at the seed's speed (its section pitch held; folds in k_s passed), corrected at
    ``k_s`` on the first crossing. Raises PeriodicOrbitError (or InfeasibleStep) where there is none."""
    from ..numerics.continuation import continue_orbits, crossings
    from ..numerics.periodic import find_periodic_orbit
    from .state import StrideParams

    v, k0, orbit = float(seed[0]), float(seed[1]), seed[2]
    smap = _StiffnessMap(base, orbit.map_options, float(orbit.state.phi_B), v, k0)
    start = find_periodic_orbit(smap, orbit.orbit.z, np.r_[orbit.orbit.p, k0], free=DEFAULT_FREE,
                                constraints=smap.extra, tol=float(orbit.tol), fd_step=orbit.fd_step, update="broyden",
                                initial_jacobian=orbit.orbit.shooting_jacobian)
    span = abs(float(k_s) - k0)
    if span == 0.0:
        return orbit
    margin = span / 2.0            # the largest step: a point past k_s is still inside the window
    window = [k0 - math.copysign(margin, k_s - k0), float(k_s) + math.copysign(margin, k_s - k0)]
    if window[0] < 0.0:
        window[0] = 0.0 if k0 > 0.0 else window[0]
    family = continue_orbits(smap, start, "k_s", window, method="arclength", free=DEFAULT_FREE,
                             constraints=smap.extra, tol=float(orbit.tol), step=span / 4.0, min_step=span / 256.0,
                             max_step=span / 2.0, max_points=40, max_iter=WARM_MAX_ITER,
                             update="broyden" if reuse else "newton")
    hits = crossings(family, float(k_s))
    if not hits:
        raise PeriodicOrbitError(f"the arclength branch in k_s from {k0:.4g} N m/rad does not reach {float(k_s):.4g} "
                                 f"N m/rad: {family.stop_reason}")
    i, w, z, p = hits[0]
    near = family.orbits[i if w < 0.5 else min(i + 1, len(family.orbits) - 1)]
    opts: Dict[str, Any] = dict(options, search_free=DEFAULT_FREE,
                                equations={"average_speed": v, "section_pitch": smap.pitch})
    if reuse and near.shooting_jacobian is not None:
        opts["initial_jacobian"] = near.shooting_jacobian
    return find_periodic_stride(smap.robot(float(k_s)), v, spine="passive",
                                guess=(smap._map(float(k_s)).state(z), StrideParams.from_vector(p[:-1])), **opts)


def _arclength_line(base: Any, spine: str, speeds: Sequence[float], k_s: float, factors: Sequence[float],
                    options: Dict[str, Any], guess: Any, reuse: bool, seed: Any = None
                    ) -> Tuple[List[Dict[str, Any]], Any]:
    """One line by pseudo-arclength continuation in the speed (docs/stride-families.md): the first
    periodic stride of the line (a passive line's first speed continued in k_s from ``seed`` =
    (speed, k_s, orbit) of the previous line if given, else cold, in speed order), then the branch of the square problem with the
    section pitch held at that orbit's, followed through folds across the line's speeds; each crossing of
    a grid speed is a row, corrected at that speed. Where the branch ends (its corrector fails) the first
    speed it did not reach is solved cold and a new branch starts there; a speed without a periodic
    stride is a row with the reasons. Returns the rows and (speed, k_s, orbit) of the line's first speed
    (the next line's seed), or None."""
    rows: List[Dict[str, Any]] = []
    todo, why, first = [float(v) for v in speeds], "", None
    while todo:
        part, todo, why, start = _arclength_segment(base, spine, todo, k_s, factors, options,
                                                    guess if not rows else None, reuse, why,
                                                    seed if not rows else None)
        if not rows and start is not None and start[0] == float(speeds[0]):
            first = start
        rows += part
    return rows, first


def _arclength_segment(base: Any, spine: str, speeds: Sequence[float], k_s: float, factors: Sequence[float],
                       options: Dict[str, Any], guess: Any, reuse: bool, why: str, seed: Any = None
                       ) -> Tuple[List[Dict[str, Any]], List[float], str, Any]:
    """The first periodic stride among ``speeds`` (the first speed continued in k_s from ``seed``, or from
    ``guess``, else cold; ``why`` prefixes the reasons of those that fail) and its branch: the rows of
    the speeds up to where the branch ends, the speeds after it, why it ended ("" when it left the
    line), and (speed, k_s, orbit) of the branch's first orbit (None without one)."""
    from ..numerics.continuation import continue_orbits, crossings
    from ..numerics.periodic import find_periodic_orbit
    from .state import StrideParams

    factor = float(factors[0])
    t0 = time.perf_counter()
    first, k0, reasons, seeded = None, 0, [], False
    for k0, v in enumerate(speeds):
        robot = base if spine == "rigid" else base.replace(k_s=k_s if math.isnan(factor) else factor * k_s_law(base, v))
        tried = ""
        if seed is not None and k0 == 0 and spine == "passive" and float(seed[0]) == float(v):
            try:
                first, seeded = _seed_in_k_s(base, seed, float(robot.k_s), options, reuse), True
                break
            except _SOLVE_ERRORS as exc:
                tried = f"continued in k_s from {float(seed[1]):.4g} N m/rad: {type(exc).__name__}: {exc}; "
        if guess is not None and k0 == 0:
            try:
                first = find_periodic_stride(robot, v, spine=spine, guess=guess, **options)
                break
            except _SOLVE_ERRORS as exc:
                tried = f"from the given guess: {type(exc).__name__}: {exc}; "
        try:
            first = _solve(robot, spine, v, None, options)
            break
        except _SOLVE_ERRORS as exc:
            reasons.append(f"{why}{tried}{'from the designed guess: ' if why or tried else ''}"
                           f"{type(exc).__name__}: {exc}")
    out_rows: List[Dict[str, Any]] = []
    for j in range(len(reasons)):
        v = speeds[j]
        ks = (k_s if math.isnan(factor) else factor * k_s_law(base, v)) if spine != "rigid" else math.nan
        row = _row(spine, v, ks, factor)
        row["reason"] = reasons[j]
        out_rows.append(row)
    if first is None:
        return out_rows, [], "", None
    v0 = float(speeds[k0])
    start_info = (v0, float(_line_k_s(base, spine, k_s, factor, v0)), first)
    wmap = _SpeedMap(base, spine, k_s, factor, first.map_options, float(first.state.phi_B), v0)
    tol = float(first.tol)
    rest = [float(v) for v in speeds[k0:]]
    family: Any = None
    branch_error = ""
    try:
        start = find_periodic_orbit(wmap, first.orbit.z, np.r_[first.orbit.p, v0], free=DEFAULT_FREE,
                                    constraints=wmap.extra, tol=tol, fd_step=first.fd_step, update="broyden",
                                    initial_jacobian=first.orbit.shooting_jacobian)
    except _SOLVE_ERRORS as exc:
        branch_error = f"the branch's first orbit: {type(exc).__name__}: {exc}"
    if len(rest) > 1 and not branch_error:
        # the step: about one grid spacing in speed along the branch's tangent (J's speed column is
        # -1 in the speed equation; the map's own dependence on the speed, through k_s, is left out)
        J = np.asarray(start.shooting_jacobian)
        col = np.zeros((J.shape[0], 1))
        col[len(wmap.fields)] = -1.0
        tangent = np.linalg.svd(np.hstack([J, col]))[2][-1]
        dv = float(np.min(np.diff(rest)))
        ds = dv / max(abs(float(tangent[-1])), 1e-6)
        # the window reaches the largest step past the line's ends (the speed moves by at most the step),
        # so the branch's last points bracket them
        window = [max(SPEED_RANGE[0], v0 - 2.0 * ds), min(SPEED_RANGE[1], rest[-1] + 2.0 * ds)]
        try:
            family = continue_orbits(wmap, start, "speed", window, method="arclength", free=DEFAULT_FREE,
                                     constraints=wmap.extra, tol=tol, step=ds, min_step=ds / 64.0,
                                     max_step=2.0 * ds, max_points=8 * len(rest) + 20, max_iter=WARM_MAX_ITER,
                                     update="broyden" if reuse else "newton")
        except _SOLVE_ERRORS as exc:
            branch_error = f"{type(exc).__name__}: {exc}"
    wanted = dict(options)
    wanted.update(search_free=DEFAULT_FREE)
    for n_done, v in enumerate(rest):
        ks = (k_s if math.isnan(factor) else factor * k_s_law(base, v)) if spine != "rigid" else math.nan
        hits: List[Any] = [(0, 0.0, None, None)] if v == v0 else []
        if family is not None:      # the start itself is not a crossing; after a fold v0 may be crossed again
            hits += [h for h in crossings(family, v) if h[0] > 0 or h[1] > 0.0]
        if not hits:
            stop = family.stop_reason if family is not None else (branch_error or "no branch")
            if branch_error or (family is not None and not family.completed):   # ended: a new branch from v, cold
                return (out_rows, rest[n_done:], f"the arclength branch from {v0:g} m/s ended before {v:g} m/s: "
                        f"{stop}; ", start_info)
            row = _row(spine, v, ks, factor)
            row["reason"] = f"the arclength branch from {v0:g} m/s does not reach {v:g} m/s: {stop}"
            row["solve_time"] = 0.0
            out_rows.append(row)
            continue
        for i, w, z, p in hits:
            row = _row(spine, v, ks, factor)
            folds = sum(1 for f in (family.folds if family is not None else []) if f < i)
            t1 = time.perf_counter()
            if z is None:
                orbit, row["solve_time"] = first, time.perf_counter() - t0
                row["warm_start"] = seeded
            else:
                near = family.orbits[i if w < 0.5 else i + 1]   # type: ignore[union-attr]
                opts: Dict[str, Any] = dict(wanted, equations={"average_speed": v, "section_pitch": wmap.pitch})
                if reuse and near.shooting_jacobian is not None:
                    opts["initial_jacobian"] = near.shooting_jacobian
                try:
                    orbit = find_periodic_stride(wmap.robot(v), v, spine=spine,
                                                 guess=(wmap._map(v).state(z), StrideParams.from_vector(p[:-1])),
                                                 **opts)
                except _SOLVE_ERRORS as exc:
                    row["reason"] = f"on the arclength branch (sheet {folds}): {type(exc).__name__}: {exc}"
                    row["solve_time"] = time.perf_counter() - t1
                    out_rows.append(row)
                    continue
                row["warm_start"] = True
                row["solve_time"] = time.perf_counter() - t1
            row["sheet"] = folds
            _fill(row, orbit, wmap.robot(v))
            out_rows.append(row)
    return out_rows, [], "", start_info


def _line_k_s(base: Any, spine: str, k_s: float, factor: float, v: float) -> float:
    """The spring of a line's robot at speed ``v`` [N m / rad] (0 for a rigid trunk)."""
    if spine == "rigid":
        return 0.0
    return float(k_s) if math.isnan(factor) else float(factor) * k_s_law(base, v)


def _fill(row: Dict[str, Any], orbit: Any, robot: Any) -> None:
    row.update(status="ok", reason="", average_speed=orbit.average_speed, stride_length=orbit.stride_length,
               stride_time=orbit.stride_time, residual=orbit.residual, cost_of_transport=orbit.cost_of_transport,
               spectral_radius=orbit.spectral_radius, stable=bool(orbit.stable), phi_s0=orbit.phi_s0,
               phi_s0_deg=math.degrees(orbit.phi_s0), phi_B=float(orbit.state.phi_B),
               spring_energy=orbit.spring_energy, spring_peak=orbit.spring_peak,
               flags="; ".join(orbit.flags), **_stance_peaks(orbit, robot))


def _line_rows(*args: Any) -> List[Dict[str, Any]]:
    """:func:`_line`'s rows (for a worker process: an orbit does not cross processes)."""
    return _line(*args)[0]


def stride_family(robot: Any, speeds: Sequence[float], *, k_s: Optional[Sequence[float]] = None,
                  k_s_factors: Optional[Sequence[float]] = None, spine: str = "passive", workers: int = 1,
                  backend: str = "processes", client: Any = None, scheduler: Optional[str] = None,
                  n_returns: int = 1, guess: Any = None, continuation: str = "natural",
                  reuse_jacobian: bool = True, **options: Any) -> List[Dict[str, Any]]:
    """Periodic strides over a (speed, k_s) grid by natural-parameter continuation.

    Parameters
    ----------
    robot : flexspine.Robot
        The robot (its k_s is replaced by the grid's for a passive spine).
    speeds : sequence of float
        Average speeds [m/s] in :data:`~flexspine.stride.periodic.SPEED_RANGE`, at least one.
    k_s : sequence of float, optional
        Spring stiffnesses [N m / rad], >= 0.
    k_s_factors : sequence of float, optional
        Stiffnesses as factors (> 0) of eq. 21's at each speed (:func:`k_s_law`); default
        (neither given) the robot's own k_s. Not both.
    spine : {"rigid", "passive", "actuated"}
        The spine (:data:`FAMILY_SPINES`).
    workers : int
        Processes for the k_s lines (1: this process, unless a Dask ``client`` or
        ``scheduler`` is given).
    backend : {"processes", "dask"}, default "processes"
        How the lines run in parallel: a spawned process pool of ``workers``, or Dask
        (``client``, else a scheduler at ``scheduler``, else a ``distributed.LocalCluster``
        of ``workers`` single-threaded worker processes started and closed here; the
        ``sweep`` extra). Each line is one task; the rows come back in the grid's order.
    client : distributed.Client, optional
        ``backend="dask"``: run on this client.
    scheduler : str, optional
        ``backend="dask"``: the address of a running scheduler (``tcp://host:8786``).
    n_returns : int
        Strides re-simulated per orbit for the observed growth (``find_periodic_stride``).
    guess : optional
        A start for the first point of the first line (``find_periodic_stride``'s ``guess``: a
        PeriodicStride or a (SectionState, StrideParams) pair), tried before the designed guess.
    continuation : {"natural", "arclength"}, default "natural"
        Natural-parameter continuation along each line (one row per grid point), or
        pseudo-arclength in the speed (rigid and passive spines; the branch with the section
        pitch held at the line's first orbit's, through folds: one row per crossing of a grid
        speed, ``sheet`` the folds before it; docs/stride-families.md).
    reuse_jacobian : bool, default True
        A warm step starts its solves from the previous orbit's square-problem Jacobian
        (``find_periodic_stride(initial_jacobian=...)``), Broyden-updated, instead of
        differencing the map at its first iterate (docs/stride-families.md); False
        differences it (as a cold solve does).
    **options
        Passed to :func:`~flexspine.stride.find_periodic_stride` (``dt``, ``tol``, ...).

    Returns
    -------
    list of dict
        One row per grid point (rigid: per speed), columns :data:`FAMILY_COLUMNS`; a point
        without a periodic stride has ``status = "infeasible"`` and its ``reason``, its values nan.

    Raises
    ------
    ValueError
        Bad speeds, stiffnesses, spine or workers.

    Examples
    --------
    >>> import flexspine
    >>> rows = stride_family(flexspine.Robot.bqr3(), [3.5], spine="passive", k_s_factors=[1.0], max_iter=1)
    >>> rows[0]["status"], rows[0]["reason"][:18]
    ('infeasible', 'PeriodicOrbitError')
    """
    if spine not in FAMILY_SPINES:
        raise ValueError(f"spine must be one of {FAMILY_SPINES}, got {spine!r}")
    if not isinstance(continuation, str) or continuation not in CONTINUATIONS:
        raise ValueError(f"continuation must be one of {CONTINUATIONS}, got {continuation!r}")
    if "actuated_amplitude" in options:
        amplitude = options["actuated_amplitude"]
        if spine != "actuated":
            raise ValueError(f"actuated_amplitude is an option of spine='actuated', not of spine={spine!r}")
        if not (isinstance(amplitude, (int, float)) and math.isfinite(amplitude) and 0.0 < amplitude < 1.0):
            raise ValueError(f"actuated_amplitude must be finite and in (0, 1) rad, got {amplitude!r}")
    if not hasattr(robot, "to_dict") or not hasattr(robot, "total_mass"):
        raise ValueError(f"robot must be a flexspine.Robot, got {type(robot).__name__}")
    try:
        v = np.array(speeds, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"speeds must be numbers [m/s], got {speeds!r}") from None
    if v.size == 0 or not np.all(np.isfinite(v)) or np.any(v < SPEED_RANGE[0]) or np.any(v > SPEED_RANGE[1]):
        raise ValueError(f"speeds must be finite, at least one, in [{SPEED_RANGE[0]}, {SPEED_RANGE[1]}] m/s, got {speeds!r}")
    v = np.sort(v)
    if k_s is not None and k_s_factors is not None:
        raise ValueError("give k_s or k_s_factors, not both")
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or not 1 <= int(workers) <= 256:
        raise ValueError(f"workers must be an integer in [1, 256], got {workers!r}")
    if not isinstance(backend, str) or backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend != "dask" and (client is not None or scheduler is not None):
        raise ValueError("client and scheduler are options of backend='dask'")
    if scheduler is not None and (not isinstance(scheduler, str) or not scheduler):
        raise ValueError(f"scheduler must be an address such as 'tcp://host:8786', got {scheduler!r}")
    lines: List[tuple] = []
    if spine == "rigid":
        lines.append((math.nan, [math.nan] * v.size))
    elif k_s_factors is not None:
        f = np.array(k_s_factors, dtype=float).reshape(-1)
        if f.size == 0 or not np.all(np.isfinite(f)) or np.any(f <= 0.0):
            raise ValueError(f"k_s_factors must be finite numbers > 0, at least one, got {k_s_factors!r}")
        lines += [(math.nan, [float(x)] * v.size) for x in f]
    else:
        ks = np.array([robot.k_s] if k_s is None else k_s, dtype=float).reshape(-1)
        if ks.size == 0 or not np.all(np.isfinite(ks)) or np.any(ks < 0.0):
            raise ValueError(f"k_s must be finite stiffnesses >= 0 N m/rad, at least one, got {k_s!r}")
        lines += [(float(x), [math.nan] * v.size) for x in ks]
    if not isinstance(reuse_jacobian, (bool, np.bool_)):
        raise ValueError(f"reuse_jacobian must be True or False, got {reuse_jacobian!r}")
    if continuation == "arclength" and spine == "actuated":
        raise ValueError("continuation='arclength' follows the rigid and passive spines (an actuated spine's law "
                         "is timed by the rigid orbit at each speed); use continuation='natural'")
    opts = dict(options, n_returns=n_returns, reuse_jacobian=bool(reuse_jacobian), continuation=continuation)
    speeds_list = [float(x) for x in v]
    dask_given = backend == "dask" and (client is not None or scheduler is not None)
    if backend == "dask" and len(lines) > 1 and (int(workers) > 1 or dask_given):
        return _dask_lines(robot, spine, speeds_list, lines, opts, int(workers), client, scheduler)
    if int(workers) == 1 or len(lines) == 1:
        out: List[Dict[str, Any]] = []
        seed = None
        for ks_value, factors in lines:
            rows, first = _line(robot, spine, speeds_list, ks_value, factors, opts, seed, guess if seed is None
                                else None)
            out += rows
            seed = first if first is not None else seed
        return out
    # spawned (not forked) single-threaded workers, as the sweep's process pool: a fork of a process
    # whose core has started its threads can deadlock
    with _worker_environ():
        with ProcessPoolExecutor(max_workers=min(int(workers), len(lines)),
                                 mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = [pool.submit(_line_rows, robot, spine, speeds_list, ks_value, factors, opts)
                       for ks_value, factors in lines]
            out = []
            for fut in futures:
                out += fut.result()
    return out


@contextlib.contextmanager
def _worker_environ() -> Iterator[None]:
    """``os.environ`` with WORKER_ENV while worker processes are spawned (they inherit it before they
    import numpy or start the core's threads); restored afterwards."""
    saved = {k: os.environ.get(k) for k in WORKER_ENV}
    os.environ.update(WORKER_ENV)
    try:
        yield
    finally:
        for key, old in saved.items():
            if old is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = old


def _dask_lines(robot: Any, spine: str, speeds: List[float], lines: List[tuple], opts: Dict[str, Any],
                workers: int, client: Any, scheduler: Optional[str]) -> List[Dict[str, Any]]:
    """The lines as Dask tasks (one per line): on ``client``, a scheduler at ``scheduler``, or a
    LocalCluster of ``workers`` single-threaded processes started (and closed) here."""
    from .._extras import require

    require("distributed", "sweep", user="flexspine.stride.family")
    from distributed import Client, LocalCluster

    own: List[Any] = []
    if client is None:
        if scheduler is not None:
            client = Client(scheduler)
        else:
            import dask

            with dask.config.set(DASK_CONFIG), _worker_environ():
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       dashboard_address=":0", env=dict(WORKER_ENV), silence_logs=40)
                own.append(cluster)
                client = Client(cluster)
        own.insert(0, client)
    try:
        futures = [client.submit(_line_rows, robot, spine, speeds, ks_value, factors, opts, pure=False)
                   for ks_value, factors in lines]
        out: List[Dict[str, Any]] = []
        for fut in futures:
            out += fut.result()
        return out
    finally:
        for obj in own:
            obj.close()


def write_family(rows: Sequence[Dict[str, Any]], path: str) -> str:
    """Write a family's rows as one Parquet file (replaced whole or not at all).

    Parameters
    ----------
    rows : sequence of dict
        From :func:`stride_family`.
    path : str
        The ``.parquet`` file.

    Returns
    -------
    str
        The path written.

    Raises
    ------
    ValueError
        No rows, or rows without the family's columns.
    ImportError
        Without pyarrow (the ``sweep`` extra).

    Examples
    --------
    >>> import os, tempfile, flexspine
    >>> import pyarrow.parquet as pq
    >>> rows = stride_family(flexspine.Robot.bqr3(), [3.5], spine="passive", k_s_factors=[1.0], max_iter=1)
    >>> path = write_family(rows, os.path.join(tempfile.mkdtemp(), "family.parquet"))
    >>> pq.read_table(path).column("status").to_pylist()
    ['infeasible']
    """
    from .._atomic import atomic_write_file
    from .._extras import require

    pa = require("pyarrow", "sweep", user="flexspine.stride.family")
    pq = require("pyarrow.parquet", "sweep", user="flexspine.stride.family")
    if not rows:
        raise ValueError("rows must hold at least one row")
    missing = [c for c in FAMILY_COLUMNS if c not in rows[0]]
    if missing:
        raise ValueError(f"rows miss the family columns {missing}")
    columns = {c: [r[c] for r in rows] for c in FAMILY_COLUMNS}
    table = pa.table(columns)
    table = table.replace_schema_metadata({f"unit:{c}": u for c, u in FAMILY_COLUMNS.items() if u})
    with atomic_write_file(path) as tmp:
        pq.write_table(table, tmp)
    return str(path)
