"""Periodic orbits of return maps: shooting, Floquet multipliers, perturbed returns.

A hybrid system (a walker, a bounding robot) that repeats its motion is a fixed point of
its return map: pick a section (e.g. the state just after a touch-down impact), let
``z`` be the coordinates of the section and ``p`` the parameters, and let ``P(z, p)`` be
the section coordinates at the next crossing (docs/periodic-orbits.md, eq. 1). A periodic
orbit is a solution of

    r(z) = P(z, p) - z = 0                                           (eq. 2)

found by Newton / Levenberg-Marquardt shooting (:func:`find_periodic_orbit`), and its
stability is read from the Floquet multipliers, the eigenvalues of ``dP/dz`` at ``z*``
(eq. 5): the orbit is asymptotically stable when all of them lie inside the unit circle.

The numerics work on float arrays; a map names its coordinates (``fields``) and its
parameters (``parameters``) for callers (:class:`ReturnMap`). A map signals an evaluation
outside its model (a fall, a toe below the ground, no touch-down) by raising
:class:`InfeasibleStep`; the solvers step back from such a trial point and count it, and
report it when they cannot. A solve that does not converge raises
:class:`PeriodicOrbitError`: nothing is returned as an orbit unless its residual is below
the tolerance. Continuation of families of orbits is in :mod:`flexspine.numerics.continuation`.

Only numpy is needed here (the textbook examples of :mod:`flexspine.numerics.examples`
integrate with SciPy).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, Callable, Dict, List, NamedTuple, Optional, Sequence, Tuple

from typing import Protocol, runtime_checkable

import numpy as np

from .._validate import as_array, as_bool, as_count, as_finite

__all__ = [
    "ReturnMap", "ReturnMapWithJacobian", "InfeasibleStep", "PeriodicOrbitError", "PeriodicOrbit",
    "ReturnSimulation", "FunctionMap", "as_return_map", "find_periodic_orbit", "floquet_multipliers",
    "JACOBIAN_METHODS",
]

#: How the solvers differentiate the return map: ``"exact"`` (the map's own
#: ``jacobian(z, p)``), ``"central"`` (central differences of ``P``) or ``"auto"`` (exact
#: when the map has a ``jacobian`` method, central otherwise).
JACOBIAN_METHODS = ("auto", "exact", "central")


# ---------------------------------------------------------------------------------- errors
class InfeasibleStep(ValueError):
    """A return-map evaluation outside the model's validity (the walker falls, a toe is
    below the ground, no touch-down happens).

    A map raises it instead of returning a state; the solvers of this package step back
    from the trial point that caused it and count it (``PeriodicOrbit.infeasible_trials``),
    and raise :class:`PeriodicOrbitError` naming ``reason`` when they cannot step back.

    Attributes
    ----------
    reason : str
        What made the step infeasible, in words.
    """

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = str(reason)


class PeriodicOrbitError(RuntimeError):
    """A shooting solve that did not converge (or could not start).

    Attributes
    ----------
    reason : str
        Why, in words (iteration limit, no step reduces the residual, infeasible initial
        guess, ...).
    z : ndarray or None
        The last iterate of the section coordinates.
    p : ndarray or None
        The parameters at the last iterate (free parameters included).
    residual_norm : float
        ``|r|`` (2-norm of eq. 2 with the extra equations) at the last iterate; nan if
        it could not be evaluated.
    iterations : int
        Newton / Levenberg-Marquardt iterations made.
    """

    def __init__(self, reason: str, *, z: Optional[np.ndarray] = None, p: Optional[np.ndarray] = None,
                 residual_norm: float = math.nan, iterations: int = 0):
        norm = f" (|r| = {residual_norm:.3g} after {iterations} iterations)" if math.isfinite(residual_norm) else ""
        super().__init__(f"{reason}{norm}")
        self.reason = str(reason)
        self.z = z
        self.p = p
        self.residual_norm = float(residual_norm)
        self.iterations = int(iterations)


# ---------------------------------------------------------------------------------- protocol
@runtime_checkable
class ReturnMap(Protocol):
    """The protocol of a return map ``P(z, p) -> z_next`` (docs/periodic-orbits.md, eq. 1).

    ``z`` is a float array of shape ``(n,)`` (the section coordinates), ``p`` a float
    array of shape ``(m,)`` (the parameters, ``m`` may be 0); the call returns the section
    coordinates at the next crossing, shape ``(n,)``, finite. An evaluation outside the
    model raises :class:`InfeasibleStep`; a non-finite output is refused by the solvers
    (``ValueError``).

    Attributes
    ----------
    fields : tuple of str
        The names of the ``n`` section coordinates, in order.
    parameters : tuple of str
        The names of the ``m`` parameters, in order.
    """

    fields: Tuple[str, ...]
    parameters: Tuple[str, ...]

    def __call__(self, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        """``P(z, p)``, shape ``(n,)``."""
        ...  # pragma: no cover


@runtime_checkable
class ReturnMapWithJacobian(ReturnMap, Protocol):
    """A :class:`ReturnMap` with exact derivatives: ``jacobian(z, p) -> (dP/dz, dP/dp)``,
    arrays of shapes ``(n, n)`` and ``(n, m)``, the derivatives of the map at ``(z, p)``
    (docs/periodic-orbits.md, eq. 3-4). It may raise :class:`InfeasibleStep` as the call does.

    Attributes
    ----------
    fields : tuple of str
        The names of the ``n`` section coordinates, in order.
    parameters : tuple of str
        The names of the ``m`` parameters, in order.
    """

    def jacobian(self, z: np.ndarray, p: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """The exact derivatives of the map at ``(z, p)``.

        Parameters
        ----------
        z : ndarray, shape (n,)
            Section coordinates.
        p : ndarray, shape (m,)
            Parameters.

        Returns
        -------
        dP_dz : ndarray, shape (n, n)
        dP_dp : ndarray, shape (n, m)

        Examples
        --------
        >>> from flexspine.numerics.examples import RimlessWheel
        >>> isinstance(RimlessWheel(alpha=0.3), ReturnMapWithJacobian)
        True
        """
        ...  # pragma: no cover


@dataclasses.dataclass(frozen=True)
class FunctionMap:
    """A :class:`ReturnMap` made of plain functions (:func:`as_return_map`).

    Attributes
    ----------
    function : callable
        ``function(z, p) -> z_next``.
    fields : tuple of str
        Names of the section coordinates.
    parameters : tuple of str
        Names of the parameters.
    derivative : callable or None
        ``derivative(z, p) -> (dP/dz, dP/dp)``, or None (no exact derivatives).
    """

    function: Callable[[np.ndarray, np.ndarray], Any]
    fields: Tuple[str, ...]
    parameters: Tuple[str, ...]
    derivative: Optional[Callable[[np.ndarray, np.ndarray], Any]] = None

    def __call__(self, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        """``P(z, p)``: the wrapped function.

        Parameters
        ----------
        z : ndarray, shape (n,)
            Section coordinates.
        p : ndarray, shape (m,)
            Parameters.

        Returns
        -------
        ndarray, shape (n,)

        Examples
        --------
        >>> m = as_return_map(lambda z, p: z**2 + p[0], fields=("x",), parameters=("c",))
        >>> m(np.array([0.5]), np.array([0.25]))
        array([0.5])
        """
        return np.asarray(self.function(z, p), dtype=float)

    def has_jacobian(self) -> bool:
        """Whether exact derivatives were given.

        Returns
        -------
        bool

        Examples
        --------
        >>> as_return_map(lambda z, p: z, fields=("x",)).has_jacobian()
        False
        """
        return self.derivative is not None

    def jacobian(self, z: np.ndarray, p: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """``(dP/dz, dP/dp)`` from the wrapped derivative.

        Parameters
        ----------
        z : ndarray, shape (n,)
            Section coordinates.
        p : ndarray, shape (m,)
            Parameters.

        Returns
        -------
        dP_dz : ndarray, shape (n, n)
        dP_dp : ndarray, shape (n, m)

        Raises
        ------
        ValueError
            If the map was made without ``jacobian``.

        Examples
        --------
        >>> m = as_return_map(lambda z, p: z**2 + p[0], fields=("x",), parameters=("c",),
        ...                   jacobian=lambda z, p: (np.diag(2 * z), np.ones((1, 1))))
        >>> m.jacobian(np.array([0.5]), np.array([0.25]))[0]
        array([[1.]])
        """
        if self.derivative is None:
            raise ValueError("this return map has no exact jacobian (made without jacobian=); use jacobian='central'")
        a, b = self.derivative(z, p)
        return np.asarray(a, dtype=float), np.asarray(b, dtype=float)


def as_return_map(function: Callable[[np.ndarray, np.ndarray], Any], *, fields: Sequence[str],
                  parameters: Sequence[str] = (), jacobian: Optional[Callable] = None) -> FunctionMap:
    """A :class:`ReturnMap` from a plain function ``function(z, p) -> z_next``.

    Parameters
    ----------
    function : callable
        ``P(z, p)``: float arrays ``(n,)`` and ``(m,)`` in, ``(n,)`` out.
    fields : sequence of str
        Names of the ``n`` section coordinates (distinct, non-empty).
    parameters : sequence of str
        Names of the ``m`` parameters (distinct, none equal to a field name).
    jacobian : callable, optional
        ``jacobian(z, p) -> (dP/dz (n, n), dP/dp (n, m))``, the exact derivatives.

    Returns
    -------
    FunctionMap

    Raises
    ------
    ValueError
        If ``function`` (or ``jacobian``) is not callable or the names are not distinct
        non-empty strings.

    Examples
    --------
    >>> m = as_return_map(lambda z, p: np.cos(z), fields=("x",))
    >>> m.fields, m.parameters
    (('x',), ())
    """
    if not callable(function):
        raise ValueError(f"function must be callable P(z, p), got {type(function).__name__}")
    if jacobian is not None and not callable(jacobian):
        raise ValueError(f"jacobian must be callable jacobian(z, p) or None, got {type(jacobian).__name__}")
    f, q = _names("fields", fields, allow_empty=False), _names("parameters", parameters, allow_empty=True)
    _distinct(f, q)
    return FunctionMap(function, f, q, jacobian)


def _names(arg: str, names: Any, *, allow_empty: bool) -> Tuple[str, ...]:
    if isinstance(names, str) or not isinstance(names, (tuple, list)):
        raise ValueError(f"{arg} must be a tuple or list of names, got {names!r}")
    out = tuple(names)
    if not allow_empty and not out:
        raise ValueError(f"{arg} must name at least one coordinate")
    if not all(isinstance(n, str) and n for n in out):
        raise ValueError(f"{arg} must be non-empty strings, got {out!r}")
    if len(set(out)) != len(out):
        raise ValueError(f"{arg} must be distinct, got {out!r}")
    return out


def _distinct(fields: Tuple[str, ...], parameters: Tuple[str, ...]) -> None:
    both = set(fields) & set(parameters)
    if both:
        raise ValueError(f"a name is both a field and a parameter: {sorted(both)}")


def _map_names(rmap: Any, n: int, m: int) -> Tuple[Tuple[str, ...], Tuple[str, ...]]:
    """The map's field and parameter names, checked against the sizes of z0 and p."""
    fields = getattr(rmap, "fields", None)
    params = getattr(rmap, "parameters", None)
    fields = tuple(f"z{i}" for i in range(n)) if fields is None else _names("map.fields", fields, allow_empty=False)
    params = tuple(f"p{i}" for i in range(m)) if params is None else _names("map.parameters", params, allow_empty=True)
    if len(fields) != n:
        raise ValueError(f"z0 must have shape ({len(fields)},) (the map's fields {fields}), got ({n},)")
    if len(params) != m:
        raise ValueError(f"p must have shape ({len(params)},) (the map's parameters {params}), got ({m},)")
    _distinct(fields, params)
    return fields, params


def _has_jacobian(rmap: Any) -> bool:
    if isinstance(rmap, FunctionMap):
        return rmap.has_jacobian()
    return callable(getattr(rmap, "jacobian", None))


def _vector(name: str, value: Any, size: Optional[int] = None) -> np.ndarray:
    arr = np.array(as_array(name, value), dtype=float)   # a copy: the caller's array is never kept
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array, got shape {arr.shape}")
    if size is not None and arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr}")
    return arr


def _parameter_index(name: str, which: Any, parameters: Tuple[str, ...]) -> int:
    if isinstance(which, str):
        if which not in parameters:
            raise ValueError(f"{name}: unknown parameter {which!r}; the map's parameters are {parameters}")
        return parameters.index(which)
    if isinstance(which, (bool, np.bool_)) or not isinstance(which, (int, np.integer)):
        raise ValueError(f"{name} must be a parameter name or index, got {which!r}")
    if not 0 <= int(which) < len(parameters):
        raise ValueError(f"{name}: parameter index must be in [0, {len(parameters) - 1}], got {which}"
                         if parameters else f"{name}: the map has no parameters")
    return int(which)


# ---------------------------------------------------------------------------------- the problem
class _Shooting:
    """The residual of eq. 2 with the extra equations, and its Jacobian (eq. 6-7).

    Unknowns ``x = (z, p[free])``; residual ``F(x) = (P(z, p) - z, h(z, p))``. Used by
    :func:`find_periodic_orbit` and by the continuation (which appends the continuation
    parameter to ``free`` and its own equation).
    """

    def __init__(self, rmap: Any, p: np.ndarray, free: Sequence[int], constraints: Optional[Callable],
                 method: str, fd_step: float, n: int, equations: Optional[int] = None):
        self.map = rmap
        self.p = p.copy()
        self.free = list(free)
        self.constraints = constraints
        self.method = method
        self.fd_step = fd_step
        self.n = n
        self.k_eq = len(self.free) if equations is None else int(equations)   # extra equations h
        self.evaluations = 0
        self.infeasible = 0
        self.last_infeasible: Optional[str] = None

    # x <-> (z, p)
    def split(self, x: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        p = self.p.copy()
        p[self.free] = x[self.n:]
        return x[:self.n].copy(), p

    def join(self, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        return np.concatenate([z, p[self.free]])

    def value(self, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        """``P(z, p)``, checked; InfeasibleStep passes through (counted)."""
        self.evaluations += 1
        try:
            out = self.map(z.copy(), p.copy())
        except InfeasibleStep as exc:
            self.infeasible += 1
            self.last_infeasible = exc.reason
            raise
        out = np.asarray(out, dtype=float)
        if out.shape != (self.n,):
            raise ValueError(f"the return map returned shape {out.shape}, expected ({self.n},) (one value per field)")
        if not np.all(np.isfinite(out)):
            raise ValueError(f"the return map returned a non-finite state {out} at z={z}, p={p}; a map signals "
                             "an evaluation outside its model by raising InfeasibleStep")
        return out

    def extra(self, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        if self.constraints is None:
            return np.zeros(0)
        h = np.atleast_1d(np.asarray(self.constraints(z.copy(), p.copy()), dtype=float))
        if h.shape != (self.k_eq,):
            raise ValueError(f"constraints must return shape ({self.k_eq},) (one equation per free parameter), "
                             f"got {h.shape}")
        if not np.all(np.isfinite(h)):
            raise ValueError(f"constraints returned a non-finite value {h} at z={z}, p={p}")
        return h

    def residual(self, x: np.ndarray) -> np.ndarray:
        z, p = self.split(x)
        return np.concatenate([self.value(z, p) - z, self.extra(z, p)])

    def forward_jacobian(self, x: np.ndarray, r: np.ndarray) -> np.ndarray:
        """J of eq. 7 by forward differences (one evaluation per unknown; backward next to an
        infeasible side): the starting Jacobian of the Broyden-updated search."""
        J = np.zeros((len(r), len(x)))
        for j in range(len(x)):
            h = self.fd_step * max(1.0, abs(float(x[j])))
            for sign in (1.0, -1.0):
                xx = x.copy()
                xx[j] += sign * h
                try:
                    J[:, j] = sign * (self.residual(xx) - r) / h
                    break
                except InfeasibleStep:
                    if sign < 0.0:
                        raise
        return J

    def jacobian(self, x: np.ndarray, r: np.ndarray, extra_columns: Sequence[int] = ()) -> Tuple[np.ndarray, np.ndarray]:
        """``(J, dP/dz)``: J of eq. 7 (rows: n map rows, then the extra equations; columns:
        z, then p[free]); ``dP/dz`` at ``x``. ``extra_columns`` are parameter indices whose
        ``dF/dp`` columns are appended (not unknowns: used for tangents)."""
        n, k = self.n, self.k_eq
        cols = self.free + list(extra_columns)
        z, p = self.split(x)
        J = np.zeros((n + k, n + len(cols)))
        if self.method == "exact":
            try:
                a, b = self.map.jacobian(z.copy(), p.copy())
            except InfeasibleStep as exc:
                self.infeasible += 1
                self.last_infeasible = exc.reason
                raise
            a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
            if a.shape != (n, n) or b.shape != (n, len(self.p)):
                raise ValueError(f"map.jacobian returned shapes {a.shape}, {b.shape}; expected ({n}, {n}) and "
                                 f"({n}, {len(self.p)})")
            if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
                raise ValueError(f"map.jacobian returned non-finite derivatives at z={z}, p={p}")
            J[:n, :n] = a - np.eye(n)
            J[:n, n:] = b[:, cols]
            ejac = getattr(self.constraints, "jacobian", None)
            if k and callable(ejac):   # the extra equations' own derivatives (dh/dz, dh/dp)
                ez, ep = (np.asarray(v, dtype=float) for v in ejac(z.copy(), p.copy()))
                if ez.shape != (k, n) or ep.shape != (k, len(self.p)) or not (np.all(np.isfinite(ez))
                                                                            and np.all(np.isfinite(ep))):
                    raise ValueError(f"constraints.jacobian returned shapes {ez.shape}, {ep.shape} (or non-finite "
                                     f"values); expected finite ({k}, {n}) and ({k}, {len(self.p)})")
                J[n:, :n] = ez
                J[n:, n:] = ep[:, cols]
            elif k:   # the extra equations: central differences (they are cheap, algebraic)
                for j in range(n + len(cols)):
                    J[n:, j] = self._central(lambda zz, pp: self.extra(zz, pp), z, p, j, cols)
            return J, a
        for j in range(n + len(cols)):
            J[:, j] = self._central(lambda zz, pp: np.concatenate([self.value(zz, pp) - zz, self.extra(zz, pp)]),
                                    z, p, j, cols, center=r)
        return J, J[:n, :n] + np.eye(n)

    def _central(self, f: Callable, z: np.ndarray, p: np.ndarray, j: int, cols: List[int],
                 center: Optional[np.ndarray] = None) -> np.ndarray:
        """Column j of df/d(z, p[cols]) by central differences (one-sided next to an
        infeasible side)."""
        n = self.n

        def shifted(delta: float) -> Tuple[np.ndarray, np.ndarray]:
            zz, pp = z.copy(), p.copy()
            if j < n:
                zz[j] += delta
            else:
                pp[cols[j - n]] += delta
            return zz, pp

        x_j = z[j] if j < n else p[cols[j - n]]
        h = self.fd_step * max(1.0, abs(x_j))
        sides = []
        for sign in (1.0, -1.0):
            try:
                sides.append(f(*shifted(sign * h)))
            except InfeasibleStep:
                sides.append(None)
        if sides[0] is not None and sides[1] is not None:
            return (sides[0] - sides[1]) / (2 * h)
        if sides[0] is None and sides[1] is None:
            raise InfeasibleStep(f"both central-difference neighbours of the point are infeasible "
                                 f"(coordinate {j}, step {h:.3g}): {self.last_infeasible}")
        c = f(z, p) if center is None else center
        return (sides[0] - c) / h if sides[0] is not None else (c - sides[1]) / h


def _lm_solve(residual: Callable[[np.ndarray], np.ndarray],
              jacobian: Callable[[np.ndarray, np.ndarray], np.ndarray],
              x0: np.ndarray, tol: float, max_iter: int,
              describe: Callable[[np.ndarray], Dict[str, Any]], broyden: bool = False,
              initial: Optional[np.ndarray] = None) -> Tuple[np.ndarray, np.ndarray, Any, int]:
    """Damped Newton / Levenberg-Marquardt on ``F(x) = 0`` (docs/periodic-orbits.md, eq. 8).

    Returns ``(x, r, J, iterations)`` with ``|r| <= tol`` and ``J`` the Jacobian at
    ``x``; raises PeriodicOrbitError otherwise. A trial point that raises InfeasibleStep
    or does not reduce ``|r|`` is rejected: the damping grows and a shorter step is tried.

    With ``broyden`` the Jacobian (``initial`` if given, else evaluated at ``x0``) is
    corrected by Broyden's rank-one update after each trial step, as in
    :func:`_min_norm_solve` (evaluated again when no step reduces ``|r|`` or the accepted one
    reduces it by less than a factor 2); the returned ``J`` is then the last updated one,
    not evaluated at the root.
    """
    return _damped_solve(residual, jacobian, x0, tol, max_iter, describe, broyden, initial,
                         _square_steps, floor=1e-3, reset=1e-6, poor=0.5)


def _damped_solve(residual: Callable[[np.ndarray], np.ndarray],
                  jacobian: Callable[[np.ndarray, np.ndarray], np.ndarray],
                  x0: np.ndarray, tol: float, max_iter: int,
                  describe: Callable[[np.ndarray], Dict[str, Any]], broyden: bool, initial: Optional[np.ndarray],
                  steps: Callable[[np.ndarray], Callable[[np.ndarray, np.ndarray, float], Tuple[np.ndarray, float]]],
                  floor: float, reset: float, poor: float) -> Tuple[np.ndarray, np.ndarray, Any, int]:
    """The damped iteration of :func:`_lm_solve` and :func:`_min_norm_solve`: at each
    iterate the Jacobian (evaluated, or with ``broyden`` the updated one), then the trial
    steps of :func:`_damped_trials` with the step ``steps(J)`` and the damping's ``floor``
    and ``reset``. With ``broyden`` the Jacobian starts from ``initial`` (if given) and is
    evaluated again when no step reduces ``|r|`` or the accepted one leaves more than
    ``poor`` of it. Returns ``(x, r, J, iterations)`` with ``|r| <= tol``; raises
    PeriodicOrbitError otherwise (an infeasible start or Jacobian, ``max_iter`` reached, a
    stall)."""
    x = x0.copy()
    try:
        r = residual(x)
    except InfeasibleStep as exc:
        raise PeriodicOrbitError(f"the initial guess is infeasible: {exc.reason}", **describe(x)) from exc
    norm = float(np.linalg.norm(r))
    mu = 0.0
    it = 0
    infeasible, last_reason = 0, ""
    J: Optional[np.ndarray] = None if initial is None or not broyden else np.array(initial, dtype=float)
    fresh = False
    while True:
        if broyden and norm <= tol:
            return x, r, J, it
        if J is None or not broyden:
            try:
                J = jacobian(x, r)
            except InfeasibleStep as exc:
                raise PeriodicOrbitError(f"the Jacobian cannot be evaluated: {exc.reason}", **describe(x),
                                         residual_norm=norm, iterations=it) from exc
            fresh = True
        if norm <= tol:
            return x, r, J, it
        if it >= max_iter:
            seen = (f"; {infeasible} trial points were infeasible (the last: {last_reason})" if infeasible else "")
            raise PeriodicOrbitError(f"no convergence to tol = {tol:g} in max_iter = {max_iter} iterations{seen}",
                                     **describe(x), residual_norm=norm, iterations=it)
        it += 1
        t = _damped_trials(residual, x, r, norm, J, mu, steps(J), floor, reset, broyden)
        infeasible += t.infeasible
        if t.last_infeasible is not None:
            last_reason = t.last_infeasible
        J, mu = t.J, t.mu
        if t.updated:
            fresh = False
        if t.accepted:
            if broyden and t.norm > poor * norm:
                J = None    # a poor step: the updated Jacobian is not good enough, evaluate it again
            x, r, norm = t.x, t.r, t.norm
        if broyden and not t.accepted and not fresh:
            J, mu = None, 0.0       # no step with the updated Jacobian: evaluate it again
            continue
        if not t.accepted:
            raise _stalled(t.last_infeasible, describe(x), norm, it)


def _square_steps(J: np.ndarray) -> Callable[[np.ndarray, np.ndarray, float], Tuple[np.ndarray, float]]:
    """The damped Newton step of an iteration of the square solve from the Jacobian ``J``
    at its start (:func:`_square_step` with the damping measured in ``J``'s scale)."""
    return functools.partial(_square_step, scale=max(float(np.max(np.diag(J.T @ J))), 1e-300))


def _square_step(J: np.ndarray, r: np.ndarray, mu: float, scale: float) -> Tuple[np.ndarray, float]:
    """The damped Newton step of the square solve (docs/periodic-orbits.md, eq. 8): least
    squares at ``mu = 0``, else ``(J^T J + mu diag(max(diag(J^T J), 1e-12 scale))) delta =
    -J^T r``; the damping is measured in ``scale`` (the largest diagonal entry of ``J^T J``
    at the iteration's start)."""
    if mu == 0.0:
        return np.linalg.lstsq(J, -r, rcond=None)[0], scale
    JtJ = J.T @ J
    return np.linalg.solve(JtJ + mu * np.diag(np.maximum(np.diag(JtJ), 1e-12 * scale)), -(J.T @ r)), scale


def _min_norm_step(J: np.ndarray, r: np.ndarray, mu: float, scale: np.ndarray) -> Tuple[np.ndarray, float]:
    """The damped minimum-norm step in the unknowns scaled by ``scale`` (docs/periodic-orbits.md,
    eq. 8b): ``delta = D delta_y``, ``delta_y = -J_D^T (J_D J_D^T + mu I)^{-1} r`` (least
    squares at ``mu = 0``); the damping is measured in the largest diagonal entry of
    ``J_D J_D^T``."""
    JD = J * scale
    G = JD @ JD.T
    big = max(float(np.max(np.diag(G))), 1e-300)
    if mu == 0.0:
        dy = np.linalg.lstsq(JD, -r, rcond=None)[0]
    else:
        dy = -JD.T @ np.linalg.solve(G + mu * np.eye(len(r)), r)
    return scale * dy, big


class _Trials(NamedTuple):
    """What the trial steps of one damped iteration (:func:`_damped_trials`) reached."""

    #: A trial point reduced ``|r|``: ``(x, r, norm)`` are that point, else the start.
    accepted: bool
    x: np.ndarray
    r: np.ndarray
    norm: float
    #: The Jacobian (Broyden-updated after each feasible trial when ``updated``).
    J: np.ndarray
    updated: bool
    #: The damping to go on with.
    mu: float
    #: Infeasible trial points met, and the reason of the last one (None: none).
    infeasible: int
    last_infeasible: Optional[str]


def _damped_trials(residual: Callable[[np.ndarray], np.ndarray], x: np.ndarray, r: np.ndarray, norm: float,
                   J: np.ndarray, mu: float, step: Callable[[np.ndarray, np.ndarray, float], Tuple[np.ndarray, float]],
                   floor: float, reset: float, broyden: bool) -> _Trials:
    """The trial steps of one Levenberg-Marquardt iteration from ``x`` (docs/periodic-orbits.md,
    eq. 8 and 8b), at most 40: ``step(J, r, mu)`` gives the damped step and the scale ``big`` the
    damping is measured in. A step that is not finite, whose trial point is infeasible
    (InfeasibleStep) or does not reduce ``|r|`` raises the damping to
    ``max(10 mu, floor big)`` and is tried again; a step that vanishes (below 1e-15 of
    ``max(1, |x|)``) ends the trials unaccepted. The first trial point that reduces ``|r|``
    is accepted, the damping then divided by 10 (0 once it is at most ``reset big``). With
    ``broyden`` each feasible trial corrects the Jacobian by Broyden's rank-one update
    ``J += (r_new - r - J delta) delta^T / (delta^T delta)``."""
    infeasible, last_infeasible, updated = 0, None, False
    for _ in range(40):
        delta, big = step(J, r, mu)
        if not np.all(np.isfinite(delta)):
            mu = max(10.0 * mu, floor * big)
            continue
        if float(np.linalg.norm(delta)) <= 1e-15 * max(1.0, float(np.linalg.norm(x))):
            break       # the step vanished: damping cannot help any more
        trial = x + delta
        try:
            r_new = residual(trial)
        except InfeasibleStep as exc:
            last_infeasible = exc.reason
            infeasible += 1
            mu = max(10.0 * mu, floor * big)
            continue
        n_new = float(np.linalg.norm(r_new))
        if broyden:
            J = J + np.outer(r_new - r - J @ delta, delta) / float(delta @ delta)
            updated = True
        if n_new < norm:
            return _Trials(True, trial, r_new, n_new, J, updated, 0.0 if mu <= reset * big else mu / 10.0,
                           infeasible, last_infeasible)
        mu = max(10.0 * mu, floor * big)
    return _Trials(False, x, r, norm, J, updated, mu, infeasible, last_infeasible)


def _stalled(last_infeasible: Optional[str], described: Dict[str, Any], norm: float, it: int) -> PeriodicOrbitError:
    """The error of an iteration no trial step of which reduced ``|r|``."""
    why = (f"the last shorter step was infeasible: {last_infeasible}" if last_infeasible
           else "no step reduces the residual: a local minimum of |r| that is not a root, or a tolerance "
                "below the map's round-off")
    return PeriodicOrbitError(f"the iteration stalled ({why})", **described, residual_norm=norm, iterations=it)


# ---------------------------------------------------------------------------------- results
def floquet_multipliers(jacobian: Any) -> np.ndarray:
    """The Floquet multipliers: eigenvalues of ``dP/dz`` at a fixed point, sorted by
    modulus, largest first (docs/periodic-orbits.md, eq. 5).

    Parameters
    ----------
    jacobian : array_like, shape (n, n)
        ``dP/dz`` at the fixed point, finite.

    Returns
    -------
    ndarray of complex, shape (n,)

    Raises
    ------
    ValueError
        If ``jacobian`` is not a finite square matrix.

    Examples
    --------
    >>> floquet_multipliers([[0.5, 0.0], [0.0, -2.0]])
    array([-2. +0.j,  0.5+0.j])
    """
    a = as_array("jacobian", jacobian)
    if a.ndim != 2 or a.shape[0] != a.shape[1] or a.shape[0] == 0:
        raise ValueError(f"jacobian must be a square (n, n) matrix, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("jacobian must be finite")
    lam = np.linalg.eigvals(a).astype(complex)
    order = np.lexsort((-lam.imag, -lam.real, -np.abs(lam)))
    return lam[order]


@dataclasses.dataclass(frozen=True, repr=False)
class ReturnSimulation:
    """Perturbed returns from a periodic orbit (:meth:`PeriodicOrbit.simulate_returns`).

    Attributes
    ----------
    states : ndarray, shape (k + 1, n)
        The section states visited: ``z* + d_0``, then each return (with ``renormalize``,
        the perturbed start of each return).
    deviations : ndarray, shape (k + 1,)
        ``|d_i|``, the 2-norm of each state's deviation from ``z*`` after the return
        (with ``renormalize``, before it is scaled back to the initial size).
    amplification : ndarray, shape (k,)
        ``|d_{i+1}| / |d_i|`` of each return.
    growth_rate : float
        The observed growth per return (eq. 9): ``exp`` of the least-squares slope of
        ``log |d_i|`` (the accumulated amplification) against the return number ``i`` over
        the second half of the returns, so that the transient of the first returns (a
        non-normal ``dP/dz`` can amplify a deviation by more than its largest multiplier
        for a few returns) is left out. Compare with ``spectral_radius``.
    spectral_radius : float
        The largest multiplier modulus of the orbit.
    renormalized : bool
        Whether each return started from a deviation of the initial size (eq. 10).
    returns : int
        Returns made (``k``).
    stopped : str or None
        Why the returns stopped before ``n`` (an infeasible return), or None.
    """

    states: np.ndarray
    deviations: np.ndarray
    amplification: np.ndarray
    growth_rate: float
    spectral_radius: float
    renormalized: bool
    returns: int
    stopped: Optional[str]

    def __repr__(self) -> str:
        from .._repr import short_repr

        return short_repr(self)


@dataclasses.dataclass(frozen=True, repr=False)
class PeriodicOrbit:
    """A converged periodic orbit: ``|P(z*, p*) - z*|`` (with the extra equations) is at
    most the tolerance it was solved to.

    Attributes
    ----------
    z : ndarray, shape (n,)
        The fixed point ``z*`` of the return map.
    p : ndarray, shape (m,)
        The parameters (the free ones as solved).
    fields : tuple of str
        Names of the section coordinates.
    parameters : tuple of str
        Names of the parameters.
    free : tuple of str
        The parameters that were unknowns of the solve.
    residual_norm : float
        2-norm of the residual (eq. 2 with the extra equations) at ``z*``.
    tol : float
        The tolerance it was solved to.
    iterations : int
        Newton / Levenberg-Marquardt iterations.
    evaluations : int
        Return-map evaluations (Jacobian columns by differences included).
    jacobian : ndarray, shape (n, n)
        ``dP/dz`` at ``z*`` (parameters held), by ``jacobian_method``.
    multipliers : ndarray of complex, shape (n,)
        The Floquet multipliers, eigenvalues of ``jacobian``, largest modulus first.
    spectral_radius : float
        ``max |multiplier|``.
    stable : bool
        Every multiplier strictly inside the unit circle.
    jacobian_method : str
        ``"exact"`` or ``"central"``; ``"broyden"`` when the solve was asked not to evaluate
        the Jacobian at the root (``root_jacobian=False``): ``jacobian`` is then the last
        Broyden-updated approximation and the multipliers are approximate.
    infeasible_trials : int
        Trial points of the solve at which the map raised :class:`InfeasibleStep` (each
        rejected, the step shortened).
    converged : bool
        Always True: a solve that does not converge raises :class:`PeriodicOrbitError`.
    shooting_jacobian : ndarray or None
        J of eq. 7 evaluated at the root (rows: the fields, then the extra equations;
        columns: the fields, then ``free``), by ``jacobian_method``: a start for the solve of
        a neighbouring orbit (``find_periodic_orbit(initial_jacobian=...)``). None when it
        was not evaluated there (a Broyden-updated minimum-norm solve).
    """

    z: np.ndarray
    p: np.ndarray
    fields: Tuple[str, ...]
    parameters: Tuple[str, ...]
    free: Tuple[str, ...]
    residual_norm: float
    tol: float
    iterations: int
    evaluations: int
    jacobian: np.ndarray
    multipliers: np.ndarray
    spectral_radius: float
    stable: bool
    jacobian_method: str
    infeasible_trials: int
    converged: bool = True
    map: Any = dataclasses.field(default=None, repr=False, compare=False)
    fd_step: float = dataclasses.field(default=1e-6, repr=False, compare=False)
    shooting_jacobian: Optional[np.ndarray] = dataclasses.field(default=None, repr=False, compare=False)

    def __repr__(self) -> str:
        from .._repr import short_repr

        return short_repr(self)

    @property
    def state(self) -> Dict[str, float]:
        """``z*`` by field name.

        Returns
        -------
        dict
            ``{field: value}``.

        Examples
        --------
        >>> m = as_return_map(lambda z, p: 0.5 * z + 1.0, fields=("x",))
        >>> {k: round(v, 9) for k, v in find_periodic_orbit(m, [0.0]).state.items()}
        {'x': 2.0}
        """
        return {f: float(v) for f, v in zip(self.fields, self.z)}

    @property
    def parameter_values(self) -> Dict[str, float]:
        """``p`` by parameter name.

        Returns
        -------
        dict
            ``{parameter: value}``.

        Examples
        --------
        >>> m = as_return_map(lambda z, p: 0.5 * z + p[0], fields=("x",), parameters=("c",))
        >>> find_periodic_orbit(m, [0.0], [1.0]).parameter_values
        {'c': 1.0}
        """
        return {q: float(v) for q, v in zip(self.parameters, self.p)}

    def simulate_returns(self, n: int, perturbation: Any, *, renormalize: bool = True) -> ReturnSimulation:
        """Iterate the map from the perturbed orbit ``z* + d_0`` and measure the growth of
        the perturbation per return (docs/periodic-orbits.md, eq. 9-10).

        Parameters
        ----------
        n : int
            Returns to make, 1 to 10000.
        perturbation : float or array_like, shape (n_fields,)
            ``d_0``, non-zero and finite; a float ``e`` is ``e (1, ..., 1) / sqrt(n_fields)``.
        renormalize : bool
            If True (default) each return starts from ``z* + |d_0| d_i / |d_i|``: the
            deviation keeps its direction and its initial size, so an unstable orbit can
            be followed for many returns in the linear range (the growth rate then
            estimates the spectral radius, as power iteration does). If False the map is
            simply iterated (a stable orbit's deviation decays; an unstable one's grows
            until the returns leave the linear range or the model).

        Returns
        -------
        ReturnSimulation
            Ends early (``stopped`` says why) when a return raises InfeasibleStep.

        Raises
        ------
        ValueError
            If ``n`` or ``perturbation`` is out of range, or the orbit has no map.

        Examples
        --------
        >>> m = as_return_map(lambda z, p: 0.5 * z + 1.0, fields=("x",))
        >>> orbit = find_periodic_orbit(m, [0.0], [])
        >>> round(orbit.simulate_returns(5, 1e-3).growth_rate, 6)
        0.5
        """
        count = as_count("n", n, lo=1, hi=10000)
        renorm = as_bool("renormalize", renormalize)
        size = len(self.z)
        if isinstance(perturbation, (int, float, np.integer, np.floating)) and not isinstance(perturbation, bool):
            eps = as_finite("perturbation", perturbation)
            d0 = np.full(size, eps / math.sqrt(size))
        else:
            d0 = _vector("perturbation", perturbation, size)
        eps0 = float(np.linalg.norm(d0))
        if eps0 == 0.0:
            raise ValueError("perturbation must be non-zero")
        if self.map is None:
            raise ValueError("this orbit holds no map to iterate")
        shooting = _Shooting(self.map, self.p, [], None, "central", self.fd_step, size)
        states = [self.z + d0]
        devs = [eps0]
        amp: List[float] = []
        stopped = None
        start = self.z + d0
        for _ in range(count):
            try:
                nxt = shooting.value(start, self.p)
            except InfeasibleStep as exc:
                stopped = f"return {len(amp) + 1} is infeasible: {exc.reason}"
                break
            d = nxt - self.z
            dn = float(np.linalg.norm(d))
            amp.append(dn / float(np.linalg.norm(start - self.z)))
            devs.append(dn)
            if renorm:
                if dn == 0.0:
                    stopped = f"return {len(amp)} landed exactly on the orbit (deviation 0)"
                    break
                start = self.z + d * (eps0 / dn)
            else:
                start = nxt
            states.append(start.copy())
        amps = np.asarray(amp)
        return ReturnSimulation(np.asarray(states), np.asarray(devs), amps, _growth(amps), self.spectral_radius,
                                renorm, len(amp), stopped)


def _growth(amplification: np.ndarray) -> float:
    """The growth per return (eq. 9): ``exp`` of the least-squares slope of
    ``log D_i = sum_{j < i} log a_j`` over the second half of the returns (the first
    returns' transient left out); the single amplification for one return."""
    if amplification.size == 0 or not np.all(amplification > 0):
        return math.nan
    logs = np.concatenate([[0.0], np.cumsum(np.log(amplification))])
    if amplification.size == 1:
        return float(amplification[0])
    i = np.arange(logs.size)
    keep = i >= amplification.size // 2
    slope = np.polyfit(i[keep], logs[keep], 1)[0]
    return float(np.exp(slope))


# ---------------------------------------------------------------------------------- the solve
def _jacobian_method(rmap: Any, jacobian: Any) -> str:
    if not isinstance(jacobian, str) or jacobian not in JACOBIAN_METHODS:
        raise ValueError(f"jacobian must be one of {JACOBIAN_METHODS}, got {jacobian!r}")
    has = _has_jacobian(rmap)
    if jacobian == "exact" and not has:
        raise ValueError("jacobian='exact' needs a map with a jacobian(z, p) method; use jacobian='central'")
    if jacobian == "auto":
        return "exact" if has else "central"
    return jacobian


def _free_indices(free: Any, parameters: Tuple[str, ...]) -> List[int]:
    if isinstance(free, (str, int, np.integer)):
        free = (free,)
    if not isinstance(free, (tuple, list)):
        raise ValueError(f"free must be a parameter name or index, or a tuple/list of them, got {free!r}")
    idx = [_parameter_index("free", f, parameters) for f in free]
    if len(set(idx)) != len(idx):
        raise ValueError(f"free names a parameter twice: {free!r}")
    return idx


def _orbit(shooting: _Shooting, x: np.ndarray, r: np.ndarray, a: np.ndarray, it: int, tol: float,
           fields: Tuple[str, ...], params: Tuple[str, ...], free_names: Tuple[str, ...],
           full: Optional[np.ndarray] = None, method: Optional[str] = None) -> PeriodicOrbit:
    z, p = shooting.split(x)
    lam = floquet_multipliers(a)
    rho = float(np.max(np.abs(lam)))
    return PeriodicOrbit(z=z, p=p, fields=fields, parameters=params, free=free_names,
                         residual_norm=float(np.linalg.norm(r)), tol=tol, iterations=it,
                         evaluations=shooting.evaluations, jacobian=a.copy(), multipliers=lam,
                         spectral_radius=rho, stable=bool(rho < 1.0),
                         jacobian_method=shooting.method if method is None else method,
                         infeasible_trials=shooting.infeasible, map=shooting.map, fd_step=shooting.fd_step,
                         shooting_jacobian=None if full is None else full.copy())


def _min_norm_solve(residual: Callable[[np.ndarray], np.ndarray],
                    jacobian: Callable[[np.ndarray, np.ndarray], np.ndarray],
                    x0: np.ndarray, scale: np.ndarray, tol: float, max_iter: int,
                    describe: Callable[[np.ndarray], Dict[str, Any]],
                    broyden: bool = False, initial: Optional[np.ndarray] = None
                    ) -> Tuple[np.ndarray, np.ndarray, Any, int]:
    """Minimum-norm Gauss-Newton / Levenberg-Marquardt on an underdetermined ``F(x) = 0``
    (docs/periodic-orbits.md, eq. 8b): in the scaled unknowns ``y = x / D`` the step is

        delta_y = -J_D^T (J_D J_D^T + mu I)^{-1} r,   J_D = J diag(D),

    the shortest step (in the scaled norm) that solves the linearised equations when
    ``mu = 0`` (then taken by least squares, rank-deficient rows allowed). From a guess on
    a manifold of roots it converges quadratically to a nearby root. Trial points that are
    infeasible or do not reduce ``|r|`` raise the damping, as in :func:`_lm_solve`.

    With ``broyden`` the Jacobian is evaluated once and then corrected by Broyden's rank-one
    update after each accepted step, ``J += (r_new - r - J delta) delta^T / (delta^T delta)``
    (one map evaluation per iteration instead of one per unknown, superlinear convergence);
    it is evaluated again when no damped step reduces ``|r|`` or a step reduces it by less
    than a factor 10; ``initial``, if given, is the Jacobian it starts from instead of the
    first evaluation. The returned Jacobian is then the last updated one (not evaluated at
    the root)."""
    return _damped_solve(residual, jacobian, x0, tol, max_iter, describe, broyden, initial,
                         lambda J: functools.partial(_min_norm_step, scale=scale), floor=1e-6, reset=1e-9, poor=0.1)


def find_periodic_orbit(map: Any, z0: Any, p: Any = (), *, free: Any = (), constraints: Optional[Callable] = None,
                        jacobian: str = "auto", tol: float = 1e-10, max_iter: int = 50,
                        fd_step: float = 1e-6, minimum_norm: bool = False, scale: Any = None,
                        update: str = "newton", initial_jacobian: Any = None,
                        root_jacobian: bool = True) -> PeriodicOrbit:
    """A fixed point ``z* = P(z*, p)`` of a return map by Newton / Levenberg-Marquardt
    shooting (docs/periodic-orbits.md, eq. 2, 6-8), with its Floquet multipliers.

    Parameters
    ----------
    map : ReturnMap
        ``P(z, p)`` (:class:`ReturnMap`; with a ``jacobian`` method for exact derivatives).
        A plain callable is accepted too (fields named ``z0, z1, ...``).
    z0 : array_like, shape (n,)
        The initial guess of the section coordinates, finite.
    p : array_like, shape (m,)
        The parameters (the free ones: their initial guesses), finite.
    free : str, int or sequence of them
        Parameters solved for together with ``z``; as many as the equations of
        ``constraints`` (the system is square).
    constraints : callable, optional
        ``h(z, p) -> (k,)``: the extra equations ``h = 0`` (fix a phase, an average speed,
        a stride length), ``k = len(free)``; differentiated by central differences.
    jacobian : {"auto", "exact", "central"}
        How ``dP/dz`` (and ``dP/dp``) are obtained: the map's ``jacobian`` (exact), central
        differences of step ``fd_step * max(1, |x_j|)``, or exact when the map has a
        ``jacobian`` (auto).
    tol : float
        Convergence when the 2-norm of the residual (eq. 2 and the extra equations) is at
        most ``tol`` (> 0, finite; in the units of the section coordinates).
    max_iter : int
        Iteration limit, 1 to 10000.
    fd_step : float
        Relative step of the central differences, in (0, 0.1].
    minimum_norm : bool, default False
        If True, ``constraints`` may have fewer equations than ``free`` has parameters (an
        underdetermined problem: a manifold of orbits); the solve takes the minimum-norm
        Gauss-Newton / Levenberg-Marquardt step in the unknowns scaled by ``scale``
        (docs/periodic-orbits.md, eq. 8b) and returns a root near the guess.
    scale : array_like, shape (n + len(free),), optional
        Typical sizes D of the unknowns ``(z, p[free])`` (positive, finite): the minimum-norm
        step is shortest in ``|delta / D|``. Default: ones. Only with ``minimum_norm``.
    update : {"newton", "broyden"}, default "newton"
        Only with ``minimum_norm``: ``"broyden"`` evaluates the Jacobian once (by forward
        differences, or exactly with ``jacobian="exact"``) and corrects it by Broyden's
        rank-one update after each step (evaluated again only when a step does not reduce
        ``|r|`` tenfold), about one map evaluation per iteration; the returned
        orbit's ``jacobian`` (and multipliers) are then evaluated once at the root.
        Without ``minimum_norm`` (the square problem), with ``initial_jacobian``: damped
        Newton from that Jacobian, Broyden-updated (evaluated again when a step reduces
        ``|r|`` by less than half), the Jacobian of eq. 7 evaluated once at the root
        (``shooting_jacobian``).
    initial_jacobian : array_like, shape (n + k, n + len(free)), optional
        Only with ``update="broyden"``: the Jacobian of eq. 7 (rows: the fields, then the k
        extra equations; columns: the fields, then ``free``) the iteration starts from
        instead of evaluating it at ``z0``, e.g. the ``shooting_jacobian`` of a
        neighbouring orbit (natural continuation). It only steers the iteration: the root
        is checked against ``tol`` as always.
    root_jacobian : bool, default True
        Only with ``update="broyden"``: False skips the evaluation at the root; the orbit's
        ``jacobian`` is then the Broyden-updated approximation (``jacobian_method =
        "broyden"``, approximate multipliers), for an intermediate solve whose multipliers
        are not read.

    Returns
    -------
    PeriodicOrbit

    Raises
    ------
    ValueError
        For bad input (the message names the argument and its range), or a map that
        returns a wrong shape or a non-finite state.
    PeriodicOrbitError
        If the solve does not converge (iteration limit, stalled, infeasible initial guess);
        the error carries the last iterate and its residual.

    Examples
    --------
    >>> m = as_return_map(lambda z, p: np.array([z[0] ** 2 + p[0]]), fields=("x",), parameters=("c",))
    >>> orbit = find_periodic_orbit(m, [0.1], [0.21])
    >>> round(orbit.state["x"], 10), orbit.stable
    (0.3, True)
    >>> np.round(orbit.multipliers.real, 6)
    array([0.6])
    """
    if not callable(map):
        raise ValueError(f"map must be a callable return map P(z, p), got {type(map).__name__}")
    z = _vector("z0", z0)
    if z.size == 0:
        raise ValueError("z0 must have at least one coordinate")
    pv = _vector("p", p) if not (isinstance(p, (tuple, list)) and len(p) == 0) else np.zeros(0)
    fields, params = _map_names(map, z.size, pv.size)
    method = _jacobian_method(map, jacobian)
    tolerance = as_finite("tol", tol, positive=True)
    iters = as_count("max_iter", max_iter, lo=1, hi=10000)
    step = as_finite("fd_step", fd_step, positive=True)
    if step > 0.1:
        raise ValueError(f"fd_step must be in (0, 0.1], got {step}")
    idx = _free_indices(free, params)
    if constraints is not None and not callable(constraints):
        raise ValueError(f"constraints must be callable h(z, p) or None, got {type(constraints).__name__}")
    if idx and constraints is None:
        raise ValueError(f"free parameters {[params[i] for i in idx]} need as many extra equations: "
                         "give constraints=h(z, p) returning one value per free parameter")
    if constraints is not None and not idx:
        raise ValueError("constraints need free parameters to solve for (free=...): the system must stay square")
    wide = as_bool("minimum_norm", minimum_norm)
    if scale is not None and not wide:
        raise ValueError("scale is used only with minimum_norm=True")
    n_eq: Optional[int] = None
    if wide:
        D = np.ones(z.size + len(idx)) if scale is None else _vector("scale", scale, z.size + len(idx))
        if not np.all(D > 0.0):
            raise ValueError(f"scale must be positive, got {D}")
        if constraints is not None:
            try:
                n_eq = int(np.atleast_1d(np.asarray(constraints(z.copy(), pv.copy()), dtype=float)).size)
            except InfeasibleStep as exc:
                raise PeriodicOrbitError(f"the initial guess is infeasible: {exc.reason}", z=z, p=pv) from exc
            if n_eq > len(idx):
                raise ValueError(f"constraints return {n_eq} equations for {len(idx)} free parameters: "
                                 "minimum_norm needs at most as many equations as free parameters")
        else:
            n_eq = 0
    shooting = _Shooting(map, pv, idx, constraints, method, step, z.size, equations=n_eq)
    free_names = tuple(params[i] for i in idx)

    def describe(x: np.ndarray) -> Dict[str, Any]:
        zz, pp = shooting.split(x)
        return {"z": zz, "p": pp}

    held: Dict[str, np.ndarray] = {}

    def jac(x: np.ndarray, r: np.ndarray) -> np.ndarray:
        J, held["a"] = shooting.jacobian(x, r)
        return J

    if not isinstance(update, str) or update not in ("newton", "broyden"):
        raise ValueError(f"update must be 'newton' or 'broyden', got {update!r}")
    if update == "broyden" and not wide and initial_jacobian is None:
        raise ValueError("update='broyden' is used only with minimum_norm=True, or with an initial_jacobian for the "
                         "square problem")
    broyden = update == "broyden"
    at_root = as_bool("root_jacobian", root_jacobian)
    J0: Optional[np.ndarray] = None
    if initial_jacobian is not None:
        if not broyden:
            raise ValueError("initial_jacobian is used only with update='broyden'")
        k = len(idx) if n_eq is None else n_eq
        J0 = as_array("initial_jacobian", initial_jacobian)
        if J0.shape != (z.size + k, z.size + len(idx)) or not np.all(np.isfinite(J0)):
            raise ValueError(f"initial_jacobian must be a finite array of shape ({z.size + k}, {z.size + len(idx)}) "
                             f"(rows: {z.size} fields and {k} extra equations; columns: the fields and the free "
                             f"parameters), got shape {J0.shape}")
    if not at_root and not broyden:
        raise ValueError("root_jacobian=False is used only with update='broyden'")
    full: Optional[np.ndarray] = None
    label: Optional[str] = None
    if wide:
        first = jac if update == "newton" or method == "exact" else (lambda xx, rr: shooting.forward_jacobian(xx, rr))
        x, r, Jw, it = _min_norm_solve(shooting.residual, first, shooting.join(z, pv), D, tolerance, iters, describe,
                                       broyden=broyden, initial=J0)
        if broyden and (at_root or Jw is None):     # dP/dz at the root (z columns only), for the multipliers
            zr, pr = shooting.split(x)
            root = _Shooting(map, pr, [], None, method, step, z.size, equations=0)
            held["a"] = root.jacobian(zr, r[:z.size])[1]
            shooting.evaluations += root.evaluations
        elif broyden:
            held["a"], label = Jw[:z.size, :z.size] + np.eye(z.size), "broyden"
        else:
            full = Jw
    else:
        x, r, Jl, it = _lm_solve(shooting.residual, jac, shooting.join(z, pv), tolerance, iters, describe,
                                 broyden=broyden, initial=J0)
        if not broyden:
            full = Jl
        elif at_root or Jl is None:     # J of eq. 7 at the root, for the multipliers (and the next solve)
            try:
                full = jac(x, r)
            except InfeasibleStep as exc:
                raise PeriodicOrbitError(f"the Jacobian cannot be evaluated at the root: {exc.reason}", **describe(x),
                                         residual_norm=float(np.linalg.norm(r)), iterations=it) from exc
        else:
            held["a"], label = Jl[:z.size, :z.size] + np.eye(z.size), "broyden"
    return _orbit(shooting, x, r, held["a"], it, tolerance, fields, params, free_names, full=full, method=label)
