"""The nonlinear programs of :mod:`flexspine.optimize` and their solution by IPOPT (docs/optimize.md).

A problem is ``min f(x)`` subject to ``g_lo <= g(x) <= g_hi`` and ``x_lo <= x <= x_hi``,
where one call ``evaluate(x) -> (f, g)`` runs flexspine's model (a planned take-off, a
stride) once. The solver is IPOPT, bundled with CasADi: ``f`` and ``g`` enter CasADi as
``casadi.Callback`` objects whose Jacobians are other Callbacks (``has_jacobian``), so the
model is never re-derived symbolically; CasADi only hands numbers between IPOPT and
flexspine. The Hessian of the Lagrangian is IPOPT's limited-memory (L-BFGS) approximation.

Gradients are pluggable: ``"central"`` differences of the whole
run (one evaluation per stencil point, both f and g at once) or a callable returning
``(grad f, jac g)`` from exact derivatives (e.g. :meth:`flexspine.Robot.simulate_sensitivities`).

After the solve the first-order conditions are checked here, not taken from IPOPT's log:
the KKT residual ``||grad f + J^T lam_g + lam_x||_inf / max(1, ||grad f||_inf)`` at the
returned point and multipliers (in the problem's scaled variables), and the largest
violation of a bound or constraint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
from numpy.typing import ArrayLike

from .._core import SimulationError

__all__ = ["NLProblem", "NLPSolution", "solve_nlp", "central_differences", "GRADIENT_SOURCES",
           "DEFAULT_TOL", "DEFAULT_MAX_ITER", "OptimizationError"]

#: Gradient sources given by name.
GRADIENT_SOURCES = ("central",)
#: IPOPT's convergence tolerance (its scaled NLP error).
DEFAULT_TOL = 1e-8
#: IPOPT's iteration limit.
DEFAULT_MAX_ITER = 300
#: Relative step of the central differences (in the scaled variables, O(1)).
FD_STEP = 1e-5
#: Step of the finite-difference Hessian (scaled variables) of ``solve_nlp(hessian="finite-differences")``.
HESSIAN_FD_STEP = 1e-4
#: IPOPT's Hessian sources of :func:`solve_nlp`.
HESSIANS = ("limited-memory", "finite-differences")


class OptimizationError(ValueError):
    """An optimisation problem that cannot be posed (its start cannot be evaluated, bad options)."""


GradientFn = Callable[[np.ndarray], Tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class NLProblem:
    """``min f(x)`` s.t. ``g_lo <= g(x) <= g_hi``, ``lower <= x <= upper``.

    ``evaluate(x) -> (f, g)`` takes the variables in their own units; ``scale`` gives the
    solver's variables ``y = x / scale`` (O(1)); ``gradient`` is ``"central"`` or a
    callable ``x -> (grad f (n,), jac g (m, n))`` in the variables' own units.
    ``names`` name the variables, ``constraint_names`` (optional) the rows of g.
    """

    names: Tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    scale: np.ndarray
    evaluate: Callable[[np.ndarray], Tuple[float, np.ndarray]]
    g_lower: np.ndarray
    g_upper: np.ndarray
    gradient: Union[str, GradientFn] = "central"
    constraint_names: Tuple[str, ...] = ()

    def __post_init__(self) -> None:
        n = len(self.names)
        for name in ("lower", "upper", "scale"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != (n,):
                raise OptimizationError(f"NLProblem.{name} must have shape ({n},), got {arr.shape}")
            object.__setattr__(self, name, arr)
        if not np.all(self.scale > 0.0) or not np.all(np.isfinite(self.scale)):
            raise OptimizationError("NLProblem.scale must be finite and > 0")
        if not np.all(self.lower < self.upper):
            raise OptimizationError("NLProblem: every lower bound must be below its upper bound")
        for name in ("g_lower", "g_upper"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float).reshape(-1))
        if self.g_lower.shape != self.g_upper.shape or not np.all(self.g_lower <= self.g_upper):
            raise OptimizationError("NLProblem: g_lower and g_upper must have one shape and g_lower <= g_upper")
        if isinstance(self.gradient, str):
            if self.gradient not in GRADIENT_SOURCES:
                raise OptimizationError(f"gradient must be one of {GRADIENT_SOURCES} or a callable "
                                        f"x -> (grad f, jac g), got {self.gradient!r}")
        elif not callable(self.gradient):
            raise OptimizationError(f"gradient must be one of {GRADIENT_SOURCES} or a callable, got {self.gradient!r}")

    @property
    def n(self) -> int:
        """Number of variables."""
        return len(self.names)

    @property
    def m(self) -> int:
        """Number of constraint rows."""
        return int(self.g_lower.size)


@dataclass(frozen=True)
class NLPSolution:
    """One IPOPT solve: ``x`` (variables, own units), ``f``, ``g``, multipliers ``lam_g``,
    ``lam_x`` (of the scaled problem), IPOPT's ``status``, ``iterations``, the ``kkt_residual``
    and ``constraint_violation`` computed here, ``evaluations`` (model runs)."""

    x: np.ndarray
    f: float
    g: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray
    status: str
    success: bool
    iterations: int
    kkt_residual: float
    constraint_violation: float
    evaluations: int
    start: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))


def _inside(y: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.minimum(np.maximum(y, lo), hi)


def central_differences(evaluate: Callable[[np.ndarray], Tuple[float, np.ndarray]], y: np.ndarray,
                        lo: np.ndarray, hi: np.ndarray, step: float = FD_STEP) -> Tuple[np.ndarray, np.ndarray]:
    """(grad f, jac g) of ``evaluate`` at ``y`` by second-order differences of whole runs.

    Central ``(F(y + h e_i) - F(y - h e_i)) / 2h`` with ``h = step max(1, |y_i|)``; where
    ``y_i`` lies within h of a bound, the one-sided second-order stencil
    ``(-3 F(y) + 4 F(y + h) - F(y + 2h)) / 2h`` pointing inwards (so no run leaves the bounds).

    Parameters
    ----------
    evaluate : callable
        ``y -> (f, g)``.
    y : numpy.ndarray
        (n,) the point.
    lo, hi : numpy.ndarray
        (n,) bounds of y.
    step : float, optional
        Relative step (default ``FD_STEP`` = 1e-5).

    Returns
    -------
    grad : numpy.ndarray
        (n,) gradient of f.
    jac : numpy.ndarray
        (m, n) Jacobian of g.

    Examples
    --------
    >>> fun = lambda y: (float(y @ y), np.array([y[0] * y[1]]))
    >>> grad, jac = central_differences(fun, np.array([1.0, 2.0]), np.zeros(2), np.full(2, 3.0))
    >>> np.round(grad, 8).tolist(), np.round(jac, 8).tolist()
    ([2.0, 4.0], [[2.0, 1.0]])
    """
    y = np.asarray(y, dtype=float)
    f0, g0 = evaluate(y)
    g0 = np.asarray(g0, dtype=float)
    n = y.size
    grad = np.zeros(n)
    jac = np.zeros((g0.size, n))
    for i in range(n):
        h = step * max(1.0, abs(y[i]))
        e = np.zeros(n)
        e[i] = h
        done = False
        if y[i] - h >= lo[i] and y[i] + h <= hi[i]:
            fp, gp = evaluate(y + e)
            fm, gm = evaluate(y - e)
            if _finite(fp, gp) and _finite(fm, gm):
                grad[i] = (fp - fm) / (2.0 * h)
                jac[:, i] = (np.asarray(gp) - np.asarray(gm)) / (2.0 * h)
                done = True
        if not done:
            # one-sided, pointing inwards (or away from a side where the model does not run)
            for sgn in ((1.0, -1.0) if y[i] + 2.0 * h <= hi[i] else (-1.0, 1.0)):
                if not lo[i] <= y[i] + 2.0 * sgn * h <= hi[i]:
                    continue
                f1, g1 = evaluate(y + sgn * e)
                f2, g2 = evaluate(y + 2.0 * sgn * e)
                if _finite(f1, g1) and _finite(f2, g2):
                    grad[i] = sgn * (-3.0 * f0 + 4.0 * f1 - f2) / (2.0 * h)
                    jac[:, i] = sgn * (-3.0 * g0 + 4.0 * np.asarray(g1) - np.asarray(g2)) / (2.0 * h)
                    done = True
                    break
        if not done:
            grad[i] = math.nan
            jac[:, i] = math.nan
    return grad, jac


def _finite(f: float, g: Any) -> bool:
    return bool(math.isfinite(f) and np.all(np.isfinite(g)))


class _Model:
    """The scaled problem with a one-point cache: one run gives f and g, one stencil both derivatives."""

    def __init__(self, problem: NLProblem):
        self.p = problem
        self.lo = problem.lower / problem.scale
        self.hi = problem.upper / problem.scale
        self._key: Optional[bytes] = None
        self._val: Tuple[float, np.ndarray] = (math.nan, np.zeros(0))
        self._dkey: Optional[bytes] = None
        self._dval: Tuple[np.ndarray, np.ndarray] = (np.zeros(0), np.zeros((0, 0)))
        self.evaluations = 0
        #: An interruption (KeyboardInterrupt, a signal's exception) raised inside IPOPT's
        #: callbacks: CasADi reports it to IPOPT as a failed evaluation, so it is kept here,
        #: every later evaluation raises it again at once, and solve_nlp re-raises it.
        self.interrupted: Optional[BaseException] = None

    def guard(self) -> None:
        if self.interrupted is not None:
            raise self.interrupted

    def raw(self, y: np.ndarray) -> Tuple[float, np.ndarray]:
        self.guard()
        self.evaluations += 1
        try:
            f, g = self.p.evaluate(np.asarray(y, dtype=float) * self.p.scale)
            g = np.asarray(g, dtype=float).reshape(-1)
            if g.size != self.p.m:
                raise OptimizationError(f"evaluate returned {g.size} constraint rows, the problem has {self.p.m}")
            return float(f), g
        except OptimizationError:
            raise
        except (ValueError, ArithmeticError, SimulationError):
            # a point the model cannot run (out of reach, a plan that fails, a simulation the
            # core stops): IPOPT's line search backs off from a non-finite value
            return math.nan, np.full(self.p.m, math.nan)

    def value(self, y: np.ndarray) -> Tuple[float, np.ndarray]:
        key = np.asarray(y, dtype=float).tobytes()
        if key != self._key:
            self._val = self.raw(y)
            self._key = key
        return self._val

    def derivatives(self, y: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        self.guard()
        y = np.asarray(y, dtype=float)
        key = y.tobytes()
        if key != self._dkey:
            if isinstance(self.p.gradient, str):
                grad, jac = central_differences(self.value_or_raw, y, self.lo, self.hi)
            else:
                self.evaluations += 1
                gx, jx = self.p.gradient(y * self.p.scale)
                grad = np.asarray(gx, dtype=float).reshape(self.p.n) * self.p.scale
                jac = np.asarray(jx, dtype=float).reshape(self.p.m, self.p.n) * self.p.scale[None, :]
            self._dval = (grad, jac)
            self._dkey = key
        return self._dval

    def value_or_raw(self, y: np.ndarray) -> Tuple[float, np.ndarray]:
        return self.value(y) if np.asarray(y).tobytes() == self._key else self.raw(y)


def _kept(model: _Model, call: Any, y: np.ndarray) -> Any:
    """``call(y)``, keeping an interruption (any exception that is not an ``Exception``) on ``model``."""
    try:
        return call(y)
    except Exception:
        raise
    except BaseException as exc:
        if model.interrupted is None:
            model.interrupted = exc
        raise


def _callbacks(model: _Model, fd_hessian: bool = False) -> Tuple[Any, Any, List[Any]]:
    from .._extras import require

    ca: Any = require("casadi", user="flexspine.optimize")

    n, m = model.p.n, model.p.m
    keep: List[Any] = []

    class _Jac(ca.Callback):
        def __init__(self, name: str, which: str):
            ca.Callback.__init__(self)
            self.which = which
            self.rows = 1 if which == "f" else m
            # with fd_hessian, CasADi differentiates these Jacobians by central differences
            # (IPOPT's exact-Hessian mode on the Hessian of the Lagrangian they give)
            self.construct(name, {"enable_fd": True, "fd_method": "central", "fd_options": {"h": HESSIAN_FD_STEP}}
                           if fd_hessian else {})

        def get_n_in(self) -> int:
            return 2

        def get_n_out(self) -> int:
            return 1

        def get_sparsity_in(self, i: int) -> Any:
            return ca.Sparsity.dense(n, 1) if i == 0 else ca.Sparsity.dense(self.rows, 1)

        def get_sparsity_out(self, i: int) -> Any:
            return ca.Sparsity.dense(self.rows, n)

        def eval(self, arg: Sequence[Any]) -> List[Any]:
            grad, jac = _kept(model, model.derivatives, np.asarray(arg[0], dtype=float).reshape(-1))
            return [ca.DM(grad.reshape(1, n)) if self.which == "f" else ca.DM(jac)]

    class _Fun(ca.Callback):
        def __init__(self, name: str, which: str):
            ca.Callback.__init__(self)
            self.which = which
            self.rows = 1 if which == "f" else m
            self.construct(name, {"enable_fd": False})

        def get_n_in(self) -> int:
            return 1

        def get_n_out(self) -> int:
            return 1

        def get_sparsity_in(self, i: int) -> Any:
            return ca.Sparsity.dense(n, 1)

        def get_sparsity_out(self, i: int) -> Any:
            return ca.Sparsity.dense(self.rows, 1)

        def eval(self, arg: Sequence[Any]) -> List[Any]:
            f, g = _kept(model, model.value, np.asarray(arg[0], dtype=float).reshape(-1))
            return [ca.DM(f) if self.which == "f" else ca.DM(g.reshape(m, 1))]

        def has_jacobian(self) -> bool:
            return True

        def get_jacobian(self, name: str, inames: Any, onames: Any, opts: Any) -> Any:
            jac = _Jac(name, self.which)
            keep.append(jac)
            return jac

    fcb, gcb = _Fun("flexspine_f", "f"), _Fun("flexspine_g", "g")
    keep += [fcb, gcb]
    return fcb, gcb, keep


def _violation(problem: NLProblem, x: np.ndarray, g: np.ndarray) -> float:
    if not np.all(np.isfinite(g)):
        return math.inf
    parts = [0.0]
    if g.size:
        parts += [float(np.max(problem.g_lower - g)), float(np.max(g - problem.g_upper))]
    parts += [float(np.max(problem.lower - x)), float(np.max(x - problem.upper))]
    return max(0.0, max(parts))


def solve_nlp(problem: NLProblem, start: ArrayLike, *, tol: float = DEFAULT_TOL,
              max_iter: int = DEFAULT_MAX_ITER, print_level: int = 0, options: Optional[Dict[str, Any]] = None,
              warm: Optional[NLPSolution] = None, hessian: str = "limited-memory") -> NLPSolution:
    """Solve ``problem`` from ``start`` with CasADi's IPOPT (module docstring).

    Parameters
    ----------
    problem : NLProblem
        The problem.
    start : sequence of float
        (n,) start point in the variables' own units (clipped into the bounds).
    tol : float, optional
        IPOPT's ``tol`` (default :data:`DEFAULT_TOL`); ``constr_viol_tol`` is ``tol / 10``.
    max_iter : int, optional
        IPOPT's iteration limit.
    print_level : int, optional
        IPOPT's print level (0: silent).
    options : dict, optional
        More IPOPT options (``{"ipopt.xxx": ...}`` keys without the prefix).
    warm : NLPSolution, optional
        A solution of this problem whose multipliers start IPOPT (``warm_start_init_point``,
        with ``mu_init`` 1e-6): a restart from a point where IPOPT stopped, with a fresh
        limited-memory Hessian. ``start`` is still the primal start.
    hessian : {"limited-memory", "finite-differences"}, optional
        IPOPT's L-BFGS approximation (default), or the Hessian of the Lagrangian by central
        differences of the gradient source (step ``HESSIAN_FD_STEP`` in the scaled variables;
        2 n gradient evaluations an iteration): an end game where L-BFGS stalls.

    Returns
    -------
    NLPSolution

    Raises
    ------
    OptimizationError
        A start of the wrong shape or outside the bounds' box by more than clipping can
        mend (non-finite), or a start the model cannot evaluate.
    KeyboardInterrupt
        An interruption during the solve (Ctrl-C; and so the command line's exception for
        SIGTERM or SIGHUP) stops it and is raised again here: IPOPT would take it for a
        failed evaluation and go on.

    Examples
    --------
    The largest x + y on the unit disc (x = y = 1 / sqrt 2):

    >>> prob = NLProblem(("x", "y"), np.array([-2.0, -2.0]), np.array([2.0, 2.0]), np.ones(2),
    ...                  lambda x: (-(x[0] + x[1]), np.array([x @ x])), np.array([-np.inf]), np.array([1.0]))
    >>> sol = solve_nlp(prob, [0.1, 0.2])
    >>> sol.success, np.round(sol.x, 6).tolist(), sol.kkt_residual < 1e-6
    (True, [0.707107, 0.707107], True)
    """
    from .._extras import require

    ca: Any = require("casadi", user="flexspine.optimize")

    x0 = np.asarray(start, dtype=float).reshape(-1)
    if x0.shape != (problem.n,) or not np.all(np.isfinite(x0)):
        raise OptimizationError(f"start must be {problem.n} finite numbers ({', '.join(problem.names)}), got {start!r}")
    if not (isinstance(max_iter, int) and max_iter > 0):
        raise OptimizationError(f"max_iter must be a positive int, got {max_iter!r}")
    if not (isinstance(tol, float) and 0.0 < tol < 1.0):
        raise OptimizationError(f"tol must be a float in (0, 1), got {tol!r}")
    model = _Model(problem)
    y0 = _inside(x0 / problem.scale, model.lo, model.hi)
    f0, g0 = model.value(y0)
    if not (math.isfinite(f0) and np.all(np.isfinite(g0))):
        raise OptimizationError(f"the start {dict(zip(problem.names, (y0 * problem.scale).round(6).tolist()))} "
                                "cannot be evaluated: the model does not run there")
    if hessian not in HESSIANS:
        raise OptimizationError(f"hessian must be one of {HESSIANS}, got {hessian!r}")
    fcb, gcb, keep = _callbacks(model, fd_hessian=hessian == "finite-differences")
    y = ca.MX.sym("y", problem.n)
    nlp = {"x": y, "f": fcb(y), "g": gcb(y)}
    opts: Dict[str, Any] = {
        "ipopt.print_level": int(print_level), "print_time": False, "ipopt.sb": "yes", "show_eval_warnings": False,
        "ipopt.hessian_approximation": "limited-memory", "ipopt.tol": tol,
        "ipopt.constr_viol_tol": tol / 10.0, "ipopt.dual_inf_tol": tol, "ipopt.compl_inf_tol": tol,
        "ipopt.acceptable_iter": 0, "ipopt.max_iter": max_iter, "ipopt.mu_strategy": "adaptive",
        "ipopt.bound_relax_factor": 0.0, "ipopt.nlp_scaling_method": "none",
        "ipopt.limited_memory_max_history": 30, "ipopt.limited_memory_initialization": "scalar2",
        "ipopt.mu_init": 1e-2,
    }
    args: Dict[str, Any] = {}
    if warm is not None:
        if warm.lam_g.shape != (problem.m,) or warm.lam_x.shape != (problem.n,):
            raise OptimizationError(f"warm: multipliers of shapes {warm.lam_g.shape}, {warm.lam_x.shape}; the problem "
                                    f"has {problem.m} rows and {problem.n} variables")
        opts.update({"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-6,
                     "ipopt.warm_start_bound_push": 1e-9, "ipopt.warm_start_mult_bound_push": 1e-9,
                     "ipopt.warm_start_slack_bound_push": 1e-9})
        args = {"lam_g0": warm.lam_g, "lam_x0": warm.lam_x}
    if hessian == "finite-differences":
        opts["ipopt.hessian_approximation"] = "exact"
    for k, v in (options or {}).items():
        opts[f"ipopt.{k}"] = v
    solver = ca.nlpsol("flexspine_nlp", "ipopt", nlp, opts)
    keep.append(solver)
    try:
        res = solver(x0=y0, lbx=model.lo, ubx=model.hi, lbg=problem.g_lower, ubg=problem.g_upper, **args)
    except Exception:
        model.guard()                   # an interruption inside a callback comes first
        raise
    model.guard()                       # IPOPT took an interruption for a failed evaluation: stop here
    stats = solver.stats()
    ys = np.asarray(res["x"], dtype=float).reshape(-1)
    lam_g = np.asarray(res["lam_g"], dtype=float).reshape(-1)
    lam_x = np.asarray(res["lam_x"], dtype=float).reshape(-1)
    f, g = model.value(ys)
    grad, jac = model.derivatives(ys)
    kkt = grad + (jac.T @ lam_g if problem.m else 0.0) + lam_x
    kkt_res = float(np.max(np.abs(kkt))) / max(1.0, float(np.max(np.abs(grad))))
    x = ys * problem.scale
    status = str(stats.get("return_status", "unknown"))
    return NLPSolution(x=x, f=float(f), g=g, lam_g=lam_g, lam_x=lam_x, status=status,
                       success=bool(stats.get("success", False)), iterations=int(stats.get("iter_count", -1)),
                       kkt_residual=kkt_res if math.isfinite(kkt_res) else math.inf,
                       constraint_violation=_violation(problem, x, g), evaluations=model.evaluations,
                       start=x0.copy())
