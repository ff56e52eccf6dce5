"""Step-to-step feedback on a return map's parameters: discrete LQR and deadbeat gains.

A periodic orbit ``z* = P(z*, p*)`` of a return map (:mod:`flexspine.numerics.periodic`)
with a multiplier outside the unit circle is not a motion a robot can repeat open loop.
Between two crossings of the section the controller may change some of the parameters
(the inputs ``u``, a subset of ``p``); to first order about the orbit (docs/stride-feedback.md)

    dz_{k+1} = A dz_k + B du_k,    A = dP/dz (n x n),  B = dP/dp[:, inputs] (n x m)   (eq. 1)

and the feedback ``du_k = -K dz_k`` (``u_k = u* - K (z_k - z*)``) makes the closed loop
``A - B K``. Two gains:

* :func:`dlqr`: the discrete linear-quadratic regulator minimising
  ``sum dz' Q dz + du' R du``; ``K = (R + B' S B)^-1 B' S A`` with S the stabilising solution
  of the discrete algebraic Riccati equation
  ``S = Q + A' S A - A' S B (R + B' S B)^-1 B' S A``, found by the structure-preserving
  doubling algorithm (Chu, Fan, Lin, Wang 2004), quadratically convergent.
* :func:`deadbeat_gain`: the receding-horizon minimum-energy control that reaches
  ``dz = 0`` in N steps, N the controllability index: ``K`` is the first block of
  ``C_N^+ A^N`` with ``C_N = [A^(N-1) B, ..., A B, B]``. For one input it is the deadbeat
  gain of Ackermann's formula with every closed-loop pole at 0 (``(A - B K)^n = 0``); for
  several it is the terminal-constraint receding-horizon law (Kwon and Pearson 1977),
  stabilising for a controllable pair.

:func:`linearize` takes ``A`` and ``B`` from any :class:`~flexspine.numerics.periodic.ReturnMap`
(its exact ``jacobian`` or central differences), and :func:`feedback_returns` iterates the
nonlinear map (or another map: the world, when the model is wrong) under the feedback,
optionally with integral action on chosen outputs, or with an estimate of the model's
error (offset-free feedback: the world's return less the model's prediction is taken as
a constant disturbance w, and the feedback regulates about the target
:func:`offset_target` computes for it).

Only numpy is needed.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, List, Optional, Sequence, Tuple

import numpy as np

from .._validate import as_count
from .periodic import InfeasibleStep, _has_jacobian, _parameter_index, _vector

__all__ = ["LinearFeedback", "FeedbackRun", "FeedbackError", "linearize", "dlqr", "deadbeat_gain",
           "closed_loop_multipliers", "offset_target", "feedback_returns"]


class FeedbackError(ValueError):
    """A gain that cannot be made: an uncontrollable (or unstabilisable) pair (A, B), a Riccati
    iteration that does not converge, weights that are not positive (semi)definite."""


@dataclasses.dataclass(frozen=True, repr=False)
class LinearFeedback:
    """A state-feedback gain ``du = -K dz`` and what it does to the linearised map.

    Attributes
    ----------
    K : ndarray, shape (m, n)
        The gain.
    A, B : ndarray, shapes (n, n), (n, m)
        The linearisation it was designed on (eq. 1).
    multipliers : ndarray of complex, shape (n,)
        Eigenvalues of ``A - B K``, largest modulus first.
    spectral_radius : float
        Their largest modulus (< 1: the closed loop is stable to first order).
    method : str
        ``"lqr"`` or ``"deadbeat"``.
    S : ndarray or None, shape (n, n)
        The Riccati solution (LQR), else None.
    horizon : int
        Steps of the deadbeat horizon N (0 for LQR).
    """

    K: np.ndarray
    A: np.ndarray
    B: np.ndarray
    multipliers: np.ndarray
    spectral_radius: float
    method: str
    S: Optional[np.ndarray] = None
    horizon: int = 0

    def __repr__(self) -> str:
        from .._repr import short_repr

        return short_repr(self)

    @property
    def stable(self) -> bool:
        """Every closed-loop multiplier strictly inside the unit circle."""
        return bool(self.spectral_radius < 1.0)


def _matrix(name: str, value: Any, shape: Optional[Tuple[int, int]] = None) -> np.ndarray:
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real matrix, got {type(value).__name__}") from None
    if a.ndim != 2:
        raise ValueError(f"{name} must be a 2-D matrix, got shape {a.shape}")
    if shape is not None and a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    return a


def _pair(A: Any, B: Any) -> Tuple[np.ndarray, np.ndarray]:
    a = _matrix("A", A)
    if a.shape[0] != a.shape[1] or a.shape[0] == 0:
        raise ValueError(f"A must be a square (n, n) matrix, got shape {a.shape}")
    b = np.array(B, dtype=float)
    if b.ndim == 1:
        b = b.reshape(-1, 1)
    b = _matrix("B", b)
    if b.shape[0] != a.shape[0] or b.shape[1] == 0:
        raise ValueError(f"B must have shape ({a.shape[0]}, m) with m >= 1 (one column per input), got {b.shape}")
    return a, b


def closed_loop_multipliers(A: Any, B: Any, K: Any) -> np.ndarray:
    """Eigenvalues of ``A - B K``, largest modulus first.

    Parameters
    ----------
    A, B : array_like, shapes (n, n), (n, m)
        The linearised map (eq. 1).
    K : array_like, shape (m, n)
        The gain.

    Returns
    -------
    ndarray of complex, shape (n,)

    Examples
    --------
    >>> closed_loop_multipliers([[2.0]], [[1.0]], [[1.5]])
    array([0.5+0.j])
    """
    a, b = _pair(A, B)
    k = _matrix("K", np.atleast_2d(np.asarray(K, dtype=float)), (b.shape[1], a.shape[0]))
    lam = np.linalg.eigvals(a - b @ k).astype(complex)
    return lam[np.lexsort((-lam.imag, -lam.real, -np.abs(lam)))]


def _weights(name: str, W: Any, size: int, *, definite: bool) -> np.ndarray:
    if W is None:
        return np.eye(size)
    w = np.array(W, dtype=float)
    if w.ndim == 1:
        w = np.diag(w)
    w = _matrix(name, w, (size, size))
    if not np.allclose(w, w.T, rtol=1e-12, atol=1e-12 * max(1.0, float(np.max(np.abs(w))))):
        raise ValueError(f"{name} must be symmetric")
    ev = np.linalg.eigvalsh(0.5 * (w + w.T))
    if definite and not ev[0] > 0.0:
        raise ValueError(f"{name} must be positive definite (smallest eigenvalue {ev[0]:.3g})")
    if not definite and ev[0] < -1e-12 * max(1.0, float(ev[-1])):
        raise ValueError(f"{name} must be positive semidefinite (smallest eigenvalue {ev[0]:.3g})")
    return 0.5 * (w + w.T)


def dlqr(A: Any, B: Any, Q: Any = None, R: Any = None, *, tol: float = 1e-12, max_iter: int = 100) -> LinearFeedback:
    """The discrete LQR gain of ``dz+ = A dz + B du`` for ``sum dz' Q dz + du' R du``.

    The stabilising solution S of the discrete algebraic Riccati equation by the
    structure-preserving doubling algorithm (SDA): with ``G = B R^-1 B'``,
    ``A_0 = A, G_0 = G, H_0 = Q`` and ``W = I + G_k H_k``,

        A_(k+1) = A_k W^-1 A_k,  G_(k+1) = G_k + A_k W^-1 G_k A_k',  H_(k+1) = H_k + A_k' H_k W^-1 A_k,

    H_k -> S quadratically; then ``K = (R + B' S B)^-1 B' S A``.

    Parameters
    ----------
    A, B : array_like, shapes (n, n), (n, m)
        The linearised map (a 1-D B is one input).
    Q : array_like, optional
        (n, n) symmetric positive semidefinite state weight (or its diagonal); default I.
    R : array_like, optional
        (m, m) symmetric positive definite input weight (or its diagonal); default I.
    tol : float
        Relative change of H_k at which the doubling stops.
    max_iter : int
        Most doubling steps (each doubles the horizon: 100 is far more than needed).

    Returns
    -------
    LinearFeedback
        ``method == "lqr"``, ``S`` the Riccati solution.

    Raises
    ------
    ValueError
        Malformed matrices or weights (not symmetric, not (semi)definite).
    FeedbackError
        If the doubling does not converge or the closed loop is not stable: (A, B) not
        stabilisable, or (A, Q) with an undetectable unstable mode.

    Examples
    --------
    Scalar ``x+ = 2 x + u`` with ``q = r = 1``: ``S = 2 + sqrt(5)`` solves
    ``S = 1 + 4 S - 4 S^2 / (1 + S)``, so ``K = 2 S / (1 + S)``:

    >>> g = dlqr([[2.0]], [[1.0]])
    >>> round(float(g.S[0, 0]), 12), round(float(g.K[0, 0]), 12)
    (4.2360679775, 1.61803398875)
    """
    a, b = _pair(A, B)
    n, m = b.shape
    q = _weights("Q", Q, n, definite=False)
    r = _weights("R", R, m, definite=True)
    max_iter = as_count("max_iter", max_iter, lo=1, hi=10_000)
    Ak, Gk, Hk = a.copy(), b @ np.linalg.solve(r, b.T), q.copy()
    eye = np.eye(n)
    converged = False
    with np.errstate(over="ignore", invalid="ignore"):
        for _ in range(max_iter):
            W = eye + Gk @ Hk
            try:
                WA = np.linalg.solve(W, Ak)
                WG = np.linalg.solve(W, Gk)
            except np.linalg.LinAlgError:
                raise FeedbackError("the Riccati doubling met a singular matrix: (A, B) is not stabilisable "
                                    "or (A, Q) not detectable") from None
            H_next = Hk + Ak.T @ Hk @ WA
            G_next = Gk + Ak @ WG @ Ak.T
            Ak = Ak @ WA
            change = float(np.max(np.abs(H_next - Hk)))
            Hk, Gk = 0.5 * (H_next + H_next.T), 0.5 * (G_next + G_next.T)
            if not np.all(np.isfinite(Hk)):
                break
            if change <= tol * max(1.0, float(np.max(np.abs(Hk)))):
                converged = True
                break
    if not converged:
        raise FeedbackError(f"the Riccati doubling did not converge in {max_iter} steps: (A, B) is not stabilisable "
                            "or (A, Q) has an unstable mode Q does not see")
    S = Hk
    K = np.linalg.solve(r + b.T @ S @ b, b.T @ S @ a)
    lam = closed_loop_multipliers(a, b, K)
    rho = float(np.max(np.abs(lam)))
    if not rho < 1.0:
        raise FeedbackError(f"the LQR closed loop has a multiplier of modulus {rho:.6g} >= 1: (A, B) is not "
                            "stabilisable or (A, Q) not detectable")
    return LinearFeedback(K=K, A=a, B=b, multipliers=lam, spectral_radius=rho, method="lqr", S=S)


def deadbeat_gain(A: Any, B: Any, *, rcond: float = 1e-10) -> LinearFeedback:
    """The receding-horizon minimum-energy gain that reaches ``dz = 0`` in N steps.

    N is the controllability index: the least N at which the reachable subspace
    ``span C_N``, ``C_N = [A^(N-1) B, ..., A B, B]``, stops growing (n for a controllable
    pair). The minimum-norm inputs that take ``dz_0`` as close to 0 as they can in N steps are
    ``-C_N^+ A^N dz_0``; the gain is their first block (the input applied now). One input:
    Ackermann's deadbeat gain, ``(A - B K)^n = 0``. A pair that is not controllable keeps its
    unreachable modes (they must lie inside the unit circle: stabilisable).

    Parameters
    ----------
    A, B : array_like, shapes (n, n), (n, m)
        The linearised map.
    rcond : float
        Relative singular-value cut-off of the rank test and the pseudo-inverse.

    Returns
    -------
    LinearFeedback
        ``method == "deadbeat"``, ``horizon`` = N.

    Raises
    ------
    FeedbackError
        If (A, B) is not stabilisable (an unreachable mode on or outside the unit circle).

    Examples
    --------
    The double integrator sampled at T = 1 (x+ = x + v + u/2, v+ = v + u): K = (1/T^2, 3/(2T)).

    >>> g = deadbeat_gain([[1.0, 1.0], [0.0, 1.0]], [[0.5], [1.0]])
    >>> np.round(g.K, 12), g.horizon
    (array([[1. , 1.5]]), 2)
    """
    a, b = _pair(A, B)
    n, m = b.shape
    # N: where the reachable subspace span[B, A B, ..., A^(N-1) B] stops growing (blocks scaled to unit norm
    # for the rank test, so that a strongly unstable A does not hide directions under rcond)
    blocks: List[np.ndarray] = [b]
    basis = np.zeros((n, 0))
    block = b
    rank = 0
    N = 0
    while N < n:
        scaled = block / max(float(np.linalg.norm(block)), 1e-300)
        rest = scaled - basis @ (basis.T @ scaled)
        u_, sv, _ = np.linalg.svd(rest, full_matrices=False)
        new = sv > rcond ** 0.5
        if not np.any(new):
            break
        basis = np.hstack([basis, u_[:, new]])
        rank = basis.shape[1]
        N += 1
        if rank >= n:
            break
        block = a @ block
        blocks.append(block)
    blocks = blocks[:N]
    C = np.hstack(blocks[::-1])
    AN = np.linalg.matrix_power(a, N)
    U = np.linalg.pinv(C, rcond=rcond) @ AN    # rows: u_0 (first block) .. u_(N-1)
    K = U[:m, :]
    lam = closed_loop_multipliers(a, b, K)
    rho = float(np.max(np.abs(lam)))
    if rank < n and not rho < 1.0:
        raise FeedbackError(f"(A, B) is not stabilisable: the reachable subspace has dimension {rank} < n = {n} "
                            f"and the closed loop keeps a multiplier of modulus {rho:.6g} >= 1")
    return LinearFeedback(K=K, A=a, B=b, multipliers=lam, spectral_radius=rho, method="deadbeat", horizon=N)


def linearize(map: Any, z: Any, p: Any, inputs: Sequence[Any], *, jacobian: str = "auto",
              fd_step: float = 1e-6) -> Tuple[np.ndarray, np.ndarray]:
    """``(A, B) = (dP/dz, dP/dp[:, inputs])`` of a return map at ``(z, p)`` (eq. 1).

    Parameters
    ----------
    map : ReturnMap
        The map (``map(z, p)``, ``fields``, ``parameters``; ``jacobian(z, p)`` if it has one).
    z : array_like, shape (n,)
        Section coordinates (the orbit's z*).
    p : array_like, shape (m_p,)
        Parameters (the orbit's p*).
    inputs : sequence of str or int
        The parameters the feedback changes, by name or index.
    jacobian : {"auto", "exact", "central"}
        The map's exact derivatives (``"auto"``: when it has them) or central differences with
        step ``fd_step * max(1, |x_j|)``.
    fd_step : float
        Relative step of the differences, in (0, 0.1].

    Returns
    -------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, len(inputs))

    Raises
    ------
    ValueError
        Bad names or shapes, an unknown ``jacobian``, a non-finite map value.
    flexspine.numerics.periodic.InfeasibleStep
        If the map is infeasible at a difference point.

    Examples
    --------
    >>> from flexspine.numerics.periodic import as_return_map
    >>> m = as_return_map(lambda z, p: 2.0 * z + p[0], fields=("x",), parameters=("u",))
    >>> A, B = linearize(m, [1.0], [0.0], ["u"])
    >>> np.round(A, 9), np.round(B, 9)
    (array([[2.]]), array([[1.]]))
    """
    params = tuple(getattr(map, "parameters", ()))
    zz = _vector("z", z)
    pp = _vector("p", p, len(params)) if params else _vector("p", p)
    if isinstance(inputs, (str, int, np.integer)):
        inputs = (inputs,)
    idx = [_parameter_index("inputs", w, params) for w in inputs]
    if not idx:
        raise ValueError("inputs must name at least one parameter")
    if len(set(idx)) != len(idx):
        raise ValueError(f"inputs names a parameter twice: {inputs!r}")
    if jacobian not in ("auto", "exact", "central"):
        raise ValueError(f"jacobian must be 'auto', 'exact' or 'central', got {jacobian!r}")
    if not (isinstance(fd_step, (int, float)) and math.isfinite(fd_step) and 0.0 < fd_step <= 0.1):
        raise ValueError(f"fd_step must be in (0, 0.1], got {fd_step!r}")
    has = _has_jacobian(map)
    if jacobian == "exact" and not has:
        raise ValueError("jacobian='exact' needs a map with a jacobian(z, p) method; use jacobian='central'")
    if has and jacobian != "central":
        dz, dp = map.jacobian(zz.copy(), pp.copy())
        return np.asarray(dz, dtype=float), np.asarray(dp, dtype=float)[:, idx]

    def value(z_: np.ndarray, p_: np.ndarray) -> np.ndarray:
        out = np.asarray(map(z_, p_), dtype=float)
        if out.shape != zz.shape or not np.all(np.isfinite(out)):
            raise ValueError(f"the return map returned {out!r}, expected a finite array of shape {zz.shape}")
        return out

    n = zz.size
    A = np.empty((n, n))
    for j in range(n):
        h = fd_step * max(1.0, abs(zz[j]))
        e = np.zeros(n)
        e[j] = h
        A[:, j] = (value(zz + e, pp.copy()) - value(zz - e, pp.copy())) / (2.0 * h)
    B = np.empty((n, len(idx)))
    for c, j in enumerate(idx):
        h = fd_step * max(1.0, abs(pp[j]))
        e = np.zeros(pp.size)
        e[j] = h
        B[:, c] = (value(zz.copy(), pp + e) - value(zz.copy(), pp - e)) / (2.0 * h)
    return A, B


def offset_target(A: Any, B: Any, w: Any, *, input_weight: float = 1e-6) -> Tuple[np.ndarray, np.ndarray]:
    """The fixed point the linearised loop can hold under a constant disturbance w.

    ``dz_{k+1} = A dz_k + B du_k + w``: the fixed points satisfy ``(I - A) dz - B du = w``;
    the target is the one with the least ``|dz|^2 + input_weight |du|^2`` (a KKT solve), so
    that the inputs cancel as much of w as they can (all of it when B spans it).

    Parameters
    ----------
    A, B : array_like, shapes (n, n), (n, m)
        The linearised map.
    w : array_like, shape (n,)
        The disturbance (the world's return less the model's).
    input_weight : float
        Weight of the inputs' size, > 0.

    Returns
    -------
    dz, du : ndarray, shapes (n,), (m,)

    Examples
    --------
    >>> dz, du = offset_target([[2.0]], [[1.0]], [0.5])
    >>> np.round(dz, 5), np.round(du, 5)
    (array([-0.]), array([-0.5]))
    """
    a, b = _pair(A, B)
    n, m = b.shape
    ww = _vector("w", w, n)
    if not (isinstance(input_weight, (int, float)) and math.isfinite(input_weight) and input_weight > 0.0):
        raise ValueError(f"input_weight must be finite and > 0, got {input_weight!r}")
    H = np.diag(np.concatenate([np.ones(n), np.full(m, float(input_weight))]))
    C = np.hstack([np.eye(n) - a, -b])
    kkt = np.block([[H, C.T], [C, np.zeros((n, n))]])
    sol = np.linalg.lstsq(kkt, np.concatenate([np.zeros(n + m), ww]), rcond=None)[0]
    return sol[:n], sol[n:n + m]


@dataclasses.dataclass(frozen=True, repr=False)
class FeedbackRun:
    """The map iterated under the feedback (:func:`feedback_returns`).

    Attributes
    ----------
    states : ndarray, shape (k + 1, n)
        The section states z_0 .. z_k.
    inputs : ndarray, shape (k, m)
        The inputs applied before each return (the parameter values, not deviations).
    deviations : ndarray, shape (k + 1,)
        ``|z_i - z*|`` (2-norm, in the fields' own units).
    changes : ndarray, shape (k,)
        ``|z_(i+1) - z_i|``: zero at a fixed point of the closed loop (of the world map,
        which need not be z* when the model is wrong).
    outputs : ndarray, shape (k, r)
        The integral-action outputs after each return (r = 0 without).
    returns : int
        Returns made.
    stopped : str or None
        Why the returns stopped early (an infeasible return, an input leaving its bounds), or None.
    unpredicted : int
        With ``disturbance``: returns the model could not predict (infeasible for the model);
        the disturbance estimate of the previous return was kept for them.
    """

    states: np.ndarray
    inputs: np.ndarray
    deviations: np.ndarray
    changes: np.ndarray
    outputs: np.ndarray
    returns: int
    stopped: Optional[str]
    unpredicted: int = 0

    def __repr__(self) -> str:
        from .._repr import short_repr

        return short_repr(self)


def feedback_returns(map: Any, z_star: Any, p_star: Any, inputs: Sequence[Any], gain: Any, z0: Any, n: int, *,
                     world: Any = None, output: Optional[Callable[[np.ndarray, np.ndarray, Any], Any]] = None,
                     integral: Any = None, bounds: Any = None, disturbance: bool = False) -> FeedbackRun:
    """Iterate ``z_(k+1) = P_world(z_k, p* + E du_k)`` with ``du_k = -K (z_k - z*) - K_I xi_k``.

    With ``disturbance`` the feedback is offset-free: after each return the controller
    predicts it with its own map, takes ``w = z_(k+1) - P(z_k, p_k)`` as the disturbance, and
    regulates about the target of :func:`offset_target`:
    ``du_k = du_t - K (z_k - z* - dz_t)``.

    Parameters
    ----------
    map : ReturnMap
        The model map the gain was designed on (its ``parameters`` name the inputs).
    z_star, p_star : array_like
        The orbit.
    inputs : sequence of str or int
        The m parameters the feedback changes (E selects them).
    gain : LinearFeedback or array_like (m, n)
        K.
    z0 : array_like, shape (n,)
        The perturbed start.
    n : int
        Returns, 1 to 10000.
    world : ReturnMap, optional
        The map actually iterated (default ``map``): another robot, the model being wrong.
    output : callable, optional
        ``output(z_next, p, world) -> (r,)`` after each return (the new state, the parameters
        applied, the world map, e.g. its last record): the outputs ``y_k - y*`` of the
        integral action (``y*`` subtracted by the caller).
    integral : array_like, optional
        (m, r) K_I of the integral action ``xi_(k+1) = xi_k + y_k`` (needs ``output``).
    bounds : array_like, optional
        (m, 2) lower and upper bounds of the inputs; a feedback outside them stops the run.
    disturbance : bool
        Estimate the model's error each return (one evaluation of ``map`` per return) and
        regulate about the offset-free target (needs ``gain`` a LinearFeedback: its A, B).

    Returns
    -------
    FeedbackRun
        Stops early (``stopped``) at an infeasible return (InfeasibleStep) or an input out of
        bounds.

    Raises
    ------
    ValueError
        Bad shapes or names, ``integral`` without ``output``.

    Examples
    --------
    >>> from flexspine.numerics.periodic import as_return_map
    >>> m = as_return_map(lambda z, p: 2.0 * z + p[0], fields=("x",), parameters=("u",))
    >>> run = feedback_returns(m, [0.0], [0.0], ["u"], dlqr([[2.0]], [[1.0]]), [0.1], 20)
    >>> bool(run.deviations[-1] < 1e-9)
    True
    """
    params = tuple(getattr(map, "parameters", ()))
    zs = _vector("z_star", z_star)
    ps = _vector("p_star", p_star, len(params)) if params else _vector("p_star", p_star)
    if isinstance(inputs, (str, int, np.integer)):
        inputs = (inputs,)
    idx = [_parameter_index("inputs", w, params) for w in inputs]
    K = np.asarray(gain.K if isinstance(gain, LinearFeedback) else gain, dtype=float)
    K = _matrix("gain", np.atleast_2d(K), (len(idx), zs.size))
    z = _vector("z0", z0, zs.size)
    count = as_count("n", n, lo=1, hi=10000)
    target = map if world is None else world
    KI: Optional[np.ndarray] = None
    if integral is not None:
        if output is None:
            raise ValueError("integral needs output (the outputs the integral action sums)")
        KI = _matrix("integral", np.atleast_2d(np.asarray(integral, dtype=float)))
        if KI.shape[0] != len(idx):
            raise ValueError(f"integral must have shape ({len(idx)}, r), got {KI.shape}")
    lim: Optional[np.ndarray] = None
    if bounds is not None:
        lim = _matrix("bounds", bounds, (len(idx), 2))
    if not isinstance(disturbance, (bool, np.bool_)):
        raise ValueError(f"disturbance must be True or False, got {disturbance!r}")
    if disturbance and not isinstance(gain, LinearFeedback):
        raise ValueError("disturbance=True needs gain as a LinearFeedback (its A and B give the target)")
    dz_t, du_t = np.zeros(zs.size), np.zeros(len(idx))
    unpredicted = 0
    xi = np.zeros(0 if KI is None else KI.shape[1])
    states, applied, outs = [z.copy()], [], []
    stopped: Optional[str] = None
    for k in range(count):
        du = du_t - K @ (z - zs - dz_t)
        if KI is not None:
            du = du - KI @ xi
        u = ps[idx] + du
        if lim is not None and (np.any(u < lim[:, 0]) or np.any(u > lim[:, 1])):
            stopped = f"return {k + 1}: the feedback asks inputs {u} outside their bounds"
            break
        p = ps.copy()
        p[idx] = u
        try:
            z_next = np.asarray(target(z.copy(), p), dtype=float)
        except InfeasibleStep as exc:
            stopped = f"return {k + 1} is infeasible: {exc.reason}"
            break
        if z_next.shape != zs.shape or not np.all(np.isfinite(z_next)):
            raise ValueError(f"the return map returned {z_next!r}, expected a finite array of shape {zs.shape}")
        applied.append(u)
        if disturbance:
            assert isinstance(gain, LinearFeedback)
            try:
                predicted = np.asarray(map(z.copy(), p.copy()), dtype=float)
            except InfeasibleStep:
                unpredicted += 1     # the model cannot follow this return: keep the last estimate
            else:
                dz_t, du_t = offset_target(gain.A, gain.B, z_next - predicted)
        if output is not None:
            y = np.atleast_1d(np.asarray(output(z_next.copy(), p.copy(), target), dtype=float))
            outs.append(y)
            if KI is not None:
                if y.shape != xi.shape:
                    raise ValueError(f"output must return shape {xi.shape}, got {y.shape}")
                xi = xi + y
        z = z_next
        states.append(z.copy())
    st = np.array(states)
    m = len(idx)
    return FeedbackRun(states=st, inputs=np.array(applied).reshape(-1, m),
                       deviations=np.linalg.norm(st - zs, axis=1), changes=np.linalg.norm(np.diff(st, axis=0), axis=1),
                       outputs=np.array(outs).reshape(len(outs), -1) if outs else np.zeros((len(applied), 0)),
                       returns=len(applied), stopped=stopped, unpredicted=unpredicted)
