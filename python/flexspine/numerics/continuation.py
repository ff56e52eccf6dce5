"""Families of periodic orbits: natural-parameter and pseudo-arclength continuation.

:func:`continue_orbits` follows a periodic orbit of a return map (a
:class:`~flexspine.numerics.periodic.PeriodicOrbit`) as one parameter ``lambda`` changes
(docs/periodic-orbits.md, eq. 11-14):

- ``method="natural"``: ``lambda`` takes the given values in turn; each orbit is corrected
  by the shooting solve at fixed ``lambda``, from a secant predictor through the last two
  orbits (the previous orbit for the first step). It cannot pass a fold (a turning point
  of the family in ``lambda``, where a multiplier crosses +1), and with values too far
  apart the corrector may converge onto another family: keep the steps small.
- ``method="arclength"``: ``(z, p_free, lambda)`` move together along the family's
  tangent by a step ``ds`` and are corrected on the hyperplane normal to it
  (pseudo-arclength, Keller 1977): folds are passed, and reported.

The family ends with a stated reason: all values done, the parameter left its window,
the point limit, or a corrector that failed (natural: at the next value, after a retry
from the last orbit; arclength: with the step halved down to ``min_step``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

from .._validate import as_count, as_finite
from .periodic import (InfeasibleStep, PeriodicOrbit, PeriodicOrbitError, _free_indices, _jacobian_method,
                       _lm_solve, _orbit, _parameter_index, _Shooting, _vector, find_periodic_orbit)

__all__ = ["OrbitFamily", "continue_orbits", "crossings", "CONTINUATION_METHODS"]

#: The continuation methods of :func:`continue_orbits`.
CONTINUATION_METHODS = ("natural", "arclength")


@dataclasses.dataclass(frozen=True, repr=False)
class OrbitFamily:
    """A family of periodic orbits along one parameter (:func:`continue_orbits`).

    Attributes
    ----------
    orbits : list of PeriodicOrbit
        The converged orbits in the order of the family (the starting orbit first).
    parameter : str
        The continuation parameter's name.
    method : str
        ``"natural"`` or ``"arclength"``.
    table : dict of str to ndarray
        One array per column, one row per orbit: the parameter values of every parameter
        and the fields of ``z*`` by name, ``"residual_norm"``, ``"iterations"``,
        ``"spectral_radius"``, ``"stable"`` (bool) and ``"multipliers"`` (complex, shape
        ``(k, n)``, largest modulus first); with arclength also ``"s"``, the arclength of
        each orbit from the first.
    folds : list of int
        Indices ``i`` of the orbits after which the parameter turned back (a fold lies
        between orbits ``i`` and ``i + 1``); arclength only.
    stop_reason : str
        Why the family ends ("completed: ..." when every value was reached).
    completed : bool
        Whether it ended normally (all values, the window's edge or the point limit)
        rather than on a failed corrector.
    """

    orbits: List[PeriodicOrbit]
    parameter: str
    method: str
    table: Dict[str, np.ndarray]
    folds: List[int]
    stop_reason: str
    completed: bool

    def __repr__(self) -> str:
        from .._repr import short_repr

        return short_repr(self, size=len(self.orbits))

    def __len__(self) -> int:
        return len(self.orbits)


def _table(orbits: List[PeriodicOrbit], s: Optional[List[float]]) -> Dict[str, np.ndarray]:
    first = orbits[0]
    table: Dict[str, np.ndarray] = {}
    for j, name in enumerate(first.parameters):
        table[name] = np.array([o.p[j] for o in orbits])
    for j, name in enumerate(first.fields):
        table[name] = np.array([o.z[j] for o in orbits])
    table["residual_norm"] = np.array([o.residual_norm for o in orbits])
    table["iterations"] = np.array([o.iterations for o in orbits], dtype=int)
    table["spectral_radius"] = np.array([o.spectral_radius for o in orbits])
    table["stable"] = np.array([o.stable for o in orbits], dtype=bool)
    table["multipliers"] = np.array([o.multipliers for o in orbits])
    if s is not None:
        table["s"] = np.array(s)
    return table


def continue_orbits(map: Any, orbit: PeriodicOrbit, parameter: Any, values: Any, *, method: str = "natural",
                    jacobian: str = "auto", free: Any = None, constraints: Optional[Callable] = None,
                    tol: Optional[float] = None, max_iter: int = 30, step: Optional[float] = None,
                    min_step: Optional[float] = None, max_step: Optional[float] = None,
                    max_points: int = 200, update: str = "newton") -> OrbitFamily:
    """Follow a periodic orbit as one parameter changes (docs/periodic-orbits.md, eq. 11-14).

    Parameters
    ----------
    map : ReturnMap
        The return map the orbit belongs to.
    orbit : PeriodicOrbit
        The starting orbit (from :func:`~flexspine.numerics.periodic.find_periodic_orbit`).
    parameter : str or int
        The continuation parameter ``lambda`` (name or index); not one of ``free``.
    values : array_like, shape (k,)
        ``natural``: the parameter values to visit, in order (a value equal to the
        orbit's own is skipped). ``arclength``: the window ``[min(values), max(values)]``
        the parameter must stay in; the family starts towards ``values[-1]`` (at least
        two distinct values).
    method : {"natural", "arclength"}
        Natural-parameter (secant predictor) or pseudo-arclength continuation.
    jacobian : {"auto", "exact", "central"}
        As for :func:`~flexspine.numerics.periodic.find_periodic_orbit`.
    free : str, int, sequence or None
        Free parameters solved along the family with ``constraints``; default: the
        orbit's own (``orbit.free``).
    constraints : callable, optional
        ``h(z, p) -> (len(free),)``, the extra equations (required with free parameters).
    tol : float, optional
        Residual tolerance of each corrector (default: the orbit's ``tol``).
    max_iter : int
        Iteration limit of each corrector, 1 to 10000.
    step : float, optional
        Arclength: the first step ``ds`` in the space of ``(z, p_free, lambda)`` (default:
        1/20 of the window). Natural: unused.
    min_step, max_step : float, optional
        Arclength: the step is halved on a failed corrector down to ``min_step`` (default
        ``step / 1024``), and grown by 1.5 after an easy one up to ``max_step`` (default
        ``8 step``).
    max_points : int
        Arclength: the most orbits computed after the first, 1 to 100000.
    update : {"newton", "broyden"}, default "newton"
        ``"newton"``: every corrector iteration evaluates the Jacobian. ``"broyden"``: each
        corrector starts from the previous orbit's Jacobian (arclength: bordered by the new
        tangent; natural: the orbit's ``shooting_jacobian``) and corrects it by Broyden's
        rank-one update; the Jacobian is evaluated once at each converged orbit (its
        tangent and multipliers are exact as with ``"newton"``). About one Jacobian per
        orbit instead of one per iteration.

    Returns
    -------
    OrbitFamily
        Never empty (the starting orbit is its first member); ``stop_reason`` says why it
        ends, ``completed`` whether normally.

    Raises
    ------
    ValueError
        For bad input (the message names the argument and its range).

    Examples
    --------
    >>> from flexspine.numerics import as_return_map, find_periodic_orbit
    >>> m = as_return_map(lambda z, p: z**2 + p[0], fields=("x",), parameters=("c",))
    >>> o = find_periodic_orbit(m, [0.0], [0.0])
    >>> fam = continue_orbits(m, o, "c", [0.0, 0.5], method="arclength", step=0.05)
    >>> fam.folds, bool(fam.table["x"][-1] > 0.5)          # past the fold at c = 1/4, x = 1/2
    ([4], True)
    """
    if not isinstance(orbit, PeriodicOrbit):
        raise ValueError(f"orbit must be a PeriodicOrbit (from find_periodic_orbit), got {type(orbit).__name__}")
    if not callable(map):
        raise ValueError(f"map must be a callable return map P(z, p), got {type(map).__name__}")
    if not isinstance(method, str) or method not in CONTINUATION_METHODS:
        raise ValueError(f"method must be one of {CONTINUATION_METHODS}, got {method!r}")
    params = orbit.parameters
    k_par = _parameter_index("parameter", parameter, params)
    name = params[k_par]
    vals = _vector("values", values)
    if vals.size == 0:
        raise ValueError("values must hold at least one parameter value")
    free_idx = _free_indices(orbit.free if free is None else free, params)
    if k_par in free_idx:
        raise ValueError(f"parameter {name!r} is one of the free parameters {[params[i] for i in free_idx]}")
    if free_idx and constraints is None:
        raise ValueError(f"the free parameters {[params[i] for i in free_idx]} need constraints=h(z, p)")
    if constraints is not None and not callable(constraints):
        raise ValueError(f"constraints must be callable h(z, p) or None, got {type(constraints).__name__}")
    if constraints is not None and not free_idx:
        raise ValueError("constraints need free parameters to solve for (free=...): the system must stay square")
    mode = _jacobian_method(map, jacobian)
    tolerance = orbit.tol if tol is None else as_finite("tol", tol, positive=True)
    iters = as_count("max_iter", max_iter, lo=1, hi=10000)
    if not isinstance(update, str) or update not in ("newton", "broyden"):
        raise ValueError(f"update must be 'newton' or 'broyden', got {update!r}")
    broyden = update == "broyden"
    if method == "natural":
        return _natural(map, orbit, k_par, vals, mode, free_idx, constraints, tolerance, iters, broyden)
    if vals.size < 2 or float(np.max(vals) - np.min(vals)) <= 0.0:
        raise ValueError(f"values must give a window of two distinct parameter values for arclength, got {vals}")
    lo, hi = float(np.min(vals)), float(np.max(vals))
    ds = (hi - lo) / 20.0 if step is None else as_finite("step", step, positive=True)
    ds_min = ds / 1024.0 if min_step is None else as_finite("min_step", min_step, positive=True)
    ds_max = 8.0 * ds if max_step is None else as_finite("max_step", max_step, positive=True)
    if not ds_min <= ds <= ds_max:
        raise ValueError(f"the steps must satisfy min_step <= step <= max_step, got {ds_min}, {ds}, {ds_max}")
    points = as_count("max_points", max_points, lo=1, hi=100000)
    lam0 = float(orbit.p[k_par])
    if not lo <= lam0 <= hi:
        raise ValueError(f"the orbit's {name} = {lam0} lies outside the window values = [{lo}, {hi}]")
    target = float(vals[-1]) if float(vals[-1]) != lam0 else float(vals[0])
    return _arclength(map, orbit, k_par, (lo, hi), math.copysign(1.0, target - lam0), mode, free_idx,
                      constraints, tolerance, iters, ds, ds_min, ds_max, points, broyden)


def crossings(family: OrbitFamily, value: float) -> List[Tuple[int, float, np.ndarray, np.ndarray]]:
    """Where a family passes its parameter ``lambda = value``, in the family's order.

    A family followed through folds (arclength) may pass one value several times: once on
    each sheet between folds. Between orbits ``i`` and ``i + 1`` with ``lambda_i`` and
    ``lambda_{i+1}`` on either side of ``value`` (or ``lambda_i = value``), the linear
    interpolation of the unknowns

        w = (value - lambda_i) / (lambda_{i+1} - lambda_i),
        (z, p) = (1 - w) (z_i, p_i) + w (z_{i+1}, p_{i+1}),   p[lambda] = value,

    is a start for the shooting solve at ``lambda = value`` (the error of the start is
    O(h^2) in the step h between the orbits).

    Parameters
    ----------
    family : OrbitFamily
        From :func:`continue_orbits`.
    value : float
        The parameter value, finite.

    Returns
    -------
    list of (int, float, ndarray, ndarray)
        ``(i, w, z, p)`` per crossing, ``0 <= w < 1`` (``w = 0``: orbit i is at the value).

    Raises
    ------
    ValueError
        A non-finite value or not an OrbitFamily.

    Examples
    --------
    The fixed points of ``z -> z^2 + c`` are ``(1 -+ sqrt(1 - 4 c)) / 2``: followed past the
    fold at c = 1/4, the family passes c = 0.2 twice.

    >>> from flexspine.numerics import as_return_map, find_periodic_orbit
    >>> m = as_return_map(lambda z, p: z**2 + p[0], fields=("x",), parameters=("c",))
    >>> fam = continue_orbits(m, find_periodic_orbit(m, [0.0], [0.0]), "c", [0.0, 0.5], method="arclength",
    ...                       step=0.05)
    >>> [round(float(z[0]), 1) for _, _, z, _ in crossings(fam, 0.2)]
    [0.3, 0.7]
    """
    if not isinstance(family, OrbitFamily):
        raise ValueError(f"family must be an OrbitFamily (from continue_orbits), got {type(family).__name__}")
    v = as_finite("value", value)
    orbits = family.orbits
    k = orbits[0].parameters.index(family.parameter)
    lam = [float(o.p[k]) for o in orbits]
    out: List[Tuple[int, float, np.ndarray, np.ndarray]] = []
    for i, li in enumerate(lam):
        if li == v:
            out.append((i, 0.0, orbits[i].z.copy(), orbits[i].p.copy()))
            continue
        if i + 1 < len(lam) and lam[i + 1] != v and (li - v) * (lam[i + 1] - v) < 0.0:
            w = (v - li) / (lam[i + 1] - li)
            z = (1.0 - w) * orbits[i].z + w * orbits[i + 1].z
            p = (1.0 - w) * orbits[i].p + w * orbits[i + 1].p
            p[k] = v
            out.append((i, w, z, p))
    return out


def _natural(rmap: Any, orbit: PeriodicOrbit, k_par: int, vals: np.ndarray, mode: str, free_idx: List[int],
             constraints: Optional[Callable], tol: float, iters: int, broyden: bool = False) -> OrbitFamily:
    params = orbit.parameters
    name = params[k_par]
    orbits = [orbit]
    stop, completed = f"completed: all {vals.size} values of {name}", True
    free_names = [params[i] for i in free_idx]

    def unknowns(o: PeriodicOrbit) -> np.ndarray:
        return np.concatenate([o.z, o.p[free_idx]])

    for v in vals:
        last = orbits[-1]
        lam_last = float(last.p[k_par])
        if float(v) == lam_last:
            continue
        guesses = [unknowns(last)]
        if len(orbits) >= 2 and float(orbits[-2].p[k_par]) != lam_last:
            prev = orbits[-2]
            slope = (unknowns(last) - unknowns(prev)) / (lam_last - float(prev.p[k_par]))
            guesses.insert(0, unknowns(last) + slope * (float(v) - lam_last))    # the secant predictor
        error: Optional[PeriodicOrbitError] = None
        for guess in guesses:
            p = last.p.copy()
            p[k_par] = float(v)
            n = len(last.z)
            p[free_idx] = guess[n:]
            warm: Dict[str, Any] = {}
            if broyden and last.shooting_jacobian is not None:
                warm = dict(update="broyden", initial_jacobian=last.shooting_jacobian)
            try:
                new = find_periodic_orbit(rmap, guess[:n], p, free=free_names, constraints=constraints,
                                          jacobian=mode, tol=tol, max_iter=iters, fd_step=last.fd_step, **warm)
            except PeriodicOrbitError as exc:
                error = exc
                continue
            orbits.append(new)
            error = None
            break
        if error is not None:
            stop, completed = f"the corrector failed at {name} = {float(v):g}: {error}", False
            break
    return OrbitFamily(orbits, name, "natural", _table(orbits, None), [], stop, completed)


def _tangent(J: np.ndarray, previous: Optional[np.ndarray]) -> np.ndarray:
    """The unit null vector of the (N-1) x N Jacobian (eq. 12), oriented along ``previous``."""
    _, _, vt = np.linalg.svd(J)
    t = vt[-1]
    if previous is not None and float(t @ previous) < 0.0:
        t = -t
    return t / float(np.linalg.norm(t))


def _arclength(rmap: Any, orbit: PeriodicOrbit, k_par: int, window: Tuple[float, float], direction: float,
               mode: str, free_idx: List[int], constraints: Optional[Callable], tol: float, iters: int,
               ds: float, ds_min: float, ds_max: float, points: int, broyden: bool = False) -> OrbitFamily:
    params = orbit.parameters
    name = params[k_par]
    n = len(orbit.z)
    lo, hi = window
    # unknowns y = (z, p[free], lambda): the continuation parameter is the last free one
    shooting = _Shooting(rmap, orbit.p, free_idx + [k_par], constraints, mode, orbit.fd_step, n,
                         equations=len(free_idx))
    held: Dict[str, np.ndarray] = {}

    def base_jacobian(y: np.ndarray, r_top: np.ndarray) -> np.ndarray:
        J, held["a"] = _square_free(shooting, y, r_top)
        return J

    y = shooting.join(orbit.z, orbit.p)
    r0 = shooting.residual(y)
    try:
        J0 = base_jacobian(y, r0)
    except InfeasibleStep as exc:       # a neighbour of the starting orbit is outside the model
        return OrbitFamily([orbit], name, "arclength", _table([orbit], [0.0]), [],
                           f"the tangent at the starting orbit cannot be evaluated: {exc.reason}", False)
    t = _tangent(J0, None)
    if t[-1] * direction < 0.0:
        t = -t
    orbits = [orbit]
    s_list = [0.0]
    folds: List[int] = []
    stop, completed = f"completed: max_points = {points} orbits", True
    h = ds
    J_base = J0
    while len(orbits) <= points:
        evaluations, infeasible = shooting.evaluations, shooting.infeasible
        predicted = y + h * t
        tan = t.copy()

        def residual(x: np.ndarray, _pred: np.ndarray = predicted, _t: np.ndarray = tan) -> np.ndarray:
            return np.concatenate([shooting.residual(x), [float(_t @ (x - _pred))]])

        def jac(x: np.ndarray, r: np.ndarray, _t: np.ndarray = tan) -> np.ndarray:
            return np.vstack([base_jacobian(x, r[:-1]), _t[None, :]])

        try:
            def describe(x: np.ndarray) -> Dict[str, Any]:
                return dict(zip(("z", "p"), shooting.split(x)))

            if broyden:     # from the last orbit's Jacobian bordered by the new tangent; evaluated at the root
                y_new, r_new, _, it = _lm_solve(residual, jac, predicted, tol, iters, describe, broyden=True,
                                                initial=np.vstack([J_base, tan[None, :]]))
                try:
                    J_new = jac(y_new, r_new)
                except InfeasibleStep as exc:
                    raise PeriodicOrbitError(f"the Jacobian cannot be evaluated at the corrected orbit: {exc.reason}",
                                             **describe(y_new)) from exc
            else:
                y_new, r_new, J_new, it = _lm_solve(residual, jac, predicted, tol, iters, describe)
        except PeriodicOrbitError as exc:
            if h / 2.0 < ds_min:
                stop, completed = (f"the corrector failed after {name} = {float(y[-1]):g} with the step halved "
                                   f"to {h:g} (min_step = {ds_min:g}): {exc}"), False
                break
            h /= 2.0
            continue
        lam = float(y_new[-1])
        if not lo <= lam <= hi:
            stop = f"completed: {name} left the window [{lo:g}, {hi:g}]"
            break
        t_new = _tangent(J_new[:-1], t)
        if t_new[-1] * t[-1] < 0.0:
            folds.append(len(orbits) - 1)
        z_new, p_new = shooting.split(y_new)
        shooting_view = _Shooting(rmap, p_new, free_idx, constraints, mode, orbit.fd_step, n)
        shooting_view.evaluations = shooting.evaluations - evaluations        # this orbit's corrector alone
        shooting_view.infeasible = shooting.infeasible - infeasible
        r_orbit = np.concatenate([r_new[:n], r_new[n:-1]])
        orbits.append(_orbit(shooting_view, shooting_view.join(z_new, p_new), r_orbit, held["a"], it, tol,
                             orbit.fields, params, tuple(params[i] for i in free_idx), full=J_new[:-1, :-1]))
        s_list.append(s_list[-1] + float(np.linalg.norm(y_new - y)))
        y, t, J_base = y_new, t_new, J_new[:-1]
        if it <= 3:
            h = min(1.5 * h, ds_max)
    return OrbitFamily(orbits, name, "arclength", _table(orbits, s_list), folds, stop, completed)


def _square_free(shooting: _Shooting, y: np.ndarray, r: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """``(dF/dy, dP/dz)``: the shooting Jacobian with all free parameters as columns (the
    continuation parameter last); its rows are the map's and the extra equations'."""
    return shooting.jacobian(y, r)
