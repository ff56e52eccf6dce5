"""Fourier fits of the take-off ground force (paper eq. 14, 15) and exact calculus on them.

Two pieces live here:

* :class:`QuasiPolynomial` -- the exact algebra the rigid take-off needs. Every
  quantity of section 3.2 (ground force, CoM position, the moment about the CoM
  and the trunk attitude) is a finite sum ``Re sum_{k, n} C[k, n] t^k exp(i n w t)``
  with ``w = 2 pi f``: the force is a trigonometric polynomial, integrating it adds
  powers of ``t``, and the moment ``M = (c - x_c) lambda_y + y_c lambda_x`` is a
  product of two such sums. The class adds, multiplies, differentiates and
  integrates these sums in closed form, so eq. 16 (including the attitude's double
  integral) is evaluated without quadrature; the only error is floating-point
  round-off (about 1e-15 relative to the size of the terms).
* :func:`fit_lambda_y` / :func:`fit_lambda_x` -- the two small linear systems of
  docs/model.md section 6 step 4, returning a :class:`FourierFit`, and
  :func:`fit_conditioning`, which says where they are ill-conditioned.

The fits, as this project reads eq. 14-15 (omega = 2 pi f, T = T_TO = beta / f):

    lambda_y(t) = a1 sin(w t) + a2 sin(2 w t)                                (eq. 14)
        lambda_y(0.4 T) = lambda_y*,  lambda_y(T) = 0,  int_0^T lambda_y = I_y
        unknowns (a1, a2, lambda_y*); lambda_y(0) = 0 holds for any a1, a2.
    lambda_x(t) = b1 sin(w t) + ... + b4 sin(4 w t) + b5 cos(5 w t)          (eq. 15)
        lambda_x(0) = 0, lambda_x(0.14 T) = -lambda_x*, lambda_x(0.28 T) = 0,
        lambda_x(0.8 T) = 0.3 lambda_x*, lambda_x(T) = 0, int_0^T lambda_x = I_x
        unknowns (b1..b5, lambda_x*); the point (0, 0) forces b5 = 0.

How well posed a fit is depends on beta alone (:func:`fit_conditioning`): its *gain*
(peak over mean force) grows without bound where the conditions contradict each other
(eq. 15 near beta = 0.6466, both fits as beta -> 1), and the *condition number* of its
equilibrated system grows where they are dependent (eq. 15 at beta = 25/32) or as
beta -> 0 (the sines become collinear). A fit beyond :data:`MAX_GAIN` or
:data:`MAX_CONDITION` raises :class:`FitError`. Where the determinants vanish but the
conditions stay consistent (both fits at beta = 0.5) nothing is wrong: lambda(T) = 0
holds by itself there and the equilibrated system stays regular. The numbers over the
whole speed range are in ``docs/paper-rigid.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Tuple, Union

import numpy as np

ArrayLike = Union[float, np.ndarray]

#: Largest condition number of a fit's (row- and column-equilibrated) linear system
#: accepted. The coefficients grow and cancel as beta -> 0, and round-off grows with the
#: condition number: beyond 5e5 the closed-form take-off (eq. 16) no longer delivers the
#: designed lift-off velocity and landing point to 1e-9 (m/s, m).
MAX_CONDITION = 5e5
#: Largest gain accepted: peak of the fitted force over its mean over the take-off,
#: ``max |lambda| T_TO / |I|``. The Table 5 fits have 1.5 to 4.3; near a load factor where
#: the fitting conditions contradict each other the gain grows without bound.
MAX_GAIN = 10.0
#: Samples over [0, T_TO] on which the gain is measured.
GAIN_SAMPLES = 1001

#: Fitting points of eq. 14 as fractions of T_TO: (fraction, value in units of lambda_y*).
LAMBDA_Y_POINTS: Tuple[Tuple[float, float], ...] = ((0.0, 0.0), (0.4, 1.0), (1.0, 0.0))
#: Fitting points of eq. 15 as fractions of T_TO: (fraction, value in units of lambda_x*).
LAMBDA_X_POINTS: Tuple[Tuple[float, float], ...] = (
    (0.0, 0.0),
    (0.14, -1.0),
    (0.28, 0.0),
    (0.8, 0.3),
    (1.0, 0.0),
)


def _as_time(t: ArrayLike, name: str = "t") -> np.ndarray:
    arr = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (got non-finite values)")
    return arr


class QuasiPolynomial:
    """Exact real function ``f(t) = Re sum_{k=0}^{K} sum_{n=-N}^{N} C[k, n+N] t^k exp(i n w t)``.

    ``coefficients`` is a complex array of shape ``(K + 1, 2 N + 1)``; ``omega`` the
    base angular frequency ``w`` [rad/s]. Instances are immutable values; ``+``,
    ``-``, ``*`` (with another instance of the same ``omega`` or a scalar),
    :meth:`derivative` and :meth:`integral` (from 0) return new instances and are
    exact (no discretisation). Evaluating returns ``numpy`` arrays of the shape of
    ``t``.

    Parameters
    ----------
    coefficients : array_like, shape (K + 1, 2 N + 1)
        Complex coefficients C[k, n + N] of ``t^k exp(i n w t)``.
    omega : float
        Base angular frequency w [rad/s], > 0.

    Raises
    ------
    ValueError
        On a wrong shape, non-finite coefficients or omega <= 0.

    Examples
    --------
    >>> f = QuasiPolynomial.polynomial([1.0, 0.0, 3.0], omega=1.0)     # 1 + 3 t^2
    >>> float(f(2.0)), float(f.derivative()(2.0)), float(f.integral()(1.0))
    (13.0, 12.0, 2.0)
    """

    __slots__ = ("_c", "_omega")

    def __init__(self, coefficients: np.ndarray, omega: float):
        c = np.array(coefficients, dtype=complex)
        if c.ndim != 2 or c.shape[1] % 2 != 1:
            raise ValueError("coefficients must have shape (K + 1, 2 N + 1)")
        if not np.all(np.isfinite(c)):
            raise ValueError("coefficients must be finite")
        if not (math.isfinite(omega) and omega > 0.0):
            raise ValueError(f"omega must be finite and > 0 (got {omega!r})")
        c.setflags(write=False)
        self._c = c
        self._omega = float(omega)

    # ----- constructors -------------------------------------------------
    @classmethod
    def zero(cls, omega: float) -> "QuasiPolynomial":
        """The zero function.

        Parameters
        ----------
        omega : float
            Base angular frequency [rad/s].

        Returns
        -------
        QuasiPolynomial

        Examples
        --------
        >>> float(QuasiPolynomial.zero(1.0)(3.0))
        0.0
        """
        return cls(np.zeros((1, 1), dtype=complex), omega)

    @classmethod
    def polynomial(cls, coefficients, omega: float) -> "QuasiPolynomial":
        """``sum_k coefficients[k] t^k`` (real coefficients, lowest power first).

        Parameters
        ----------
        coefficients : array_like, shape (K + 1,)
            Real coefficients, lowest power first.
        omega : float
            Base angular frequency [rad/s] (for combining with trigonometric terms).

        Returns
        -------
        QuasiPolynomial

        Examples
        --------
        >>> QuasiPolynomial.polynomial([1.0, 0.0, 3.0], omega=1.0).degree
        2
        """
        p = np.asarray(coefficients, dtype=float).reshape(-1, 1)
        return cls(p.astype(complex), omega)

    @classmethod
    def trig(cls, sin=(), cos=(), omega: float = 1.0) -> "QuasiPolynomial":
        """``sum_n sin[n-1] sin(n w t) + sum_n cos[n-1] cos(n w t)`` (n = 1, 2, ...).

        Parameters
        ----------
        sin, cos : array_like
            Amplitudes of the sine and cosine harmonics (default none).
        omega : float, default 1
            Base angular frequency w [rad/s].

        Returns
        -------
        QuasiPolynomial

        Examples
        --------
        >>> f = QuasiPolynomial.trig(sin=[1.0], omega=2.0)                 # sin(2 t)
        >>> round(float(f(np.pi / 4)), 12), round(float(f.integral()(np.pi / 2)), 12)
        (1.0, 1.0)
        """
        sin = np.asarray(sin, dtype=float).ravel()
        cos = np.asarray(cos, dtype=float).ravel()
        n_max = max(len(sin), len(cos), 0)
        c = np.zeros((1, 2 * n_max + 1), dtype=complex)
        for n, b in enumerate(sin, start=1):
            # sin(x) = (e^{ix} - e^{-ix}) / (2i)
            c[0, n_max + n] += b / 2j
            c[0, n_max - n] -= b / 2j
        for n, a in enumerate(cos, start=1):
            c[0, n_max + n] += a / 2.0
            c[0, n_max - n] += a / 2.0
        return cls(c, omega)

    # ----- properties ---------------------------------------------------
    @property
    def coefficients(self) -> np.ndarray:
        """The complex coefficients, read-only.

        Returns
        -------
        ndarray, shape (K + 1, 2 N + 1)

        Examples
        --------
        >>> QuasiPolynomial.trig(sin=[1.0], omega=2.0).coefficients.shape
        (1, 3)
        """
        return self._c

    @property
    def omega(self) -> float:
        """The base angular frequency w [rad/s].

        Returns
        -------
        float

        Examples
        --------
        >>> QuasiPolynomial.trig(sin=[1.0], omega=2.0).omega
        2.0
        """
        return self._omega

    @property
    def degree(self) -> int:
        """Highest power of t.

        Returns
        -------
        int

        Examples
        --------
        >>> QuasiPolynomial.polynomial([1.0, 2.0], omega=1.0).degree
        1
        """
        return self._c.shape[0] - 1

    @property
    def harmonics(self) -> int:
        """Highest harmonic N.

        Returns
        -------
        int

        Examples
        --------
        >>> QuasiPolynomial.trig(cos=[0.0, 1.0], omega=1.0).harmonics
        2
        """
        return (self._c.shape[1] - 1) // 2

    # ----- algebra ------------------------------------------------------
    def _padded(self, k: int, n: int) -> np.ndarray:
        c = self._c
        out = np.zeros((k + 1, 2 * n + 1), dtype=complex)
        n0 = self.harmonics
        out[: c.shape[0], n - n0 : n + n0 + 1] = c
        return out

    def _check_other(self, other: "QuasiPolynomial") -> None:
        if abs(other._omega - self._omega) > 1e-14 * self._omega:
            raise ValueError("QuasiPolynomial operands must share omega")

    def __add__(self, other):
        if isinstance(other, QuasiPolynomial):
            self._check_other(other)
            k = max(self.degree, other.degree)
            n = max(self.harmonics, other.harmonics)
            return QuasiPolynomial(self._padded(k, n) + other._padded(k, n), self._omega)
        other = float(other)
        c = np.array(self._c)
        c[0, self.harmonics] += other
        return QuasiPolynomial(c, self._omega)

    __radd__ = __add__

    def __neg__(self):
        return QuasiPolynomial(-self._c, self._omega)

    def __sub__(self, other):
        return self + (-other)

    def __rsub__(self, other):
        return (-self) + other

    def __mul__(self, other):
        if isinstance(other, QuasiPolynomial):
            self._check_other(other)
            a, b = self._c, other._c
            k = a.shape[0] + b.shape[0] - 2
            n = self.harmonics + other.harmonics
            out = np.zeros((k + 1, 2 * n + 1), dtype=complex)
            for ka in range(a.shape[0]):
                for kb in range(b.shape[0]):
                    out[ka + kb] += np.convolve(a[ka], b[kb])
            return QuasiPolynomial(out, self._omega)
        return QuasiPolynomial(self._c * float(other), self._omega)

    __rmul__ = __mul__

    def __truediv__(self, other: float):
        return QuasiPolynomial(self._c / float(other), self._omega)

    def derivative(self) -> "QuasiPolynomial":
        """Exact time derivative.

        Returns
        -------
        QuasiPolynomial

        Examples
        --------
        >>> f = QuasiPolynomial.trig(sin=[1.0], omega=2.0)                 # sin(2 t)
        >>> round(float(f.derivative()(0.0)), 12)                          # 2 cos(0)
        2.0
        """
        c = self._c
        kk, nn = c.shape
        n_idx = np.arange(nn) - self.harmonics
        out = np.zeros((max(kk, 1), nn), dtype=complex)
        out[:kk] += c * (1j * n_idx * self._omega)[None, :]
        for k in range(1, kk):
            out[k - 1] += k * c[k]
        return QuasiPolynomial(out, self._omega)

    def integral(self) -> "QuasiPolynomial":
        """Exact antiderivative ``F(t) = int_0^t f(s) ds`` (so ``F(0) = 0``).

        For ``t^k e^{iat}`` with ``a != 0``:
        ``e^{iat} sum_{j=0}^{k} (-1)^j k!/(k-j)! t^{k-j} / (ia)^{j+1}`` minus its value at 0;
        for ``a = 0``: ``t^{k+1} / (k + 1)``.

        Returns
        -------
        QuasiPolynomial

        Examples
        --------
        >>> F = QuasiPolynomial.polynomial([0.0, 1.0], omega=1.0).integral()   # t^2 / 2
        >>> float(F(0.0)), float(F(2.0))
        (0.0, 2.0)
        """
        c = self._c
        kk, nn = c.shape
        N = self.harmonics
        out = np.zeros((kk + 1, nn), dtype=complex)
        for idx in range(nn):
            n = idx - N
            col = c[:, idx]
            if n == 0:
                for k in range(kk):
                    out[k + 1, idx] += col[k] / (k + 1)
                continue
            ia = 1j * n * self._omega
            for k in range(kk):
                ck = col[k]
                if ck == 0:
                    continue
                fall = 1.0  # k! / (k - j)!
                for j in range(k + 1):
                    out[k - j, idx] += ck * ((-1) ** j) * fall / ia ** (j + 1)
                    fall *= k - j
                # subtract the value at t = 0: (-1)^k k! / (ia)^{k+1}
                out[0, N] -= ck * ((-1) ** k) * math.factorial(k) / ia ** (k + 1)
        return QuasiPolynomial(out, self._omega)

    # ----- evaluation ---------------------------------------------------
    def __call__(self, t: ArrayLike) -> Any:
        """Value(s) at t: a numpy float for scalar t, else an array of t's shape."""
        t_arr = _as_time(t)
        flat = t_arr.reshape(-1)
        N = self.harmonics
        n_idx = np.arange(-N, N + 1)
        phase = np.exp(1j * self._omega * np.outer(flat, n_idx))  # (m, 2N+1)
        powers = flat[:, None] ** np.arange(self.degree + 1)[None, :]  # (m, K+1)
        val = np.einsum("mk,kn,mn->m", powers, self._c, phase).real
        if t_arr.ndim == 0:
            return np.float64(val[0])
        return val.reshape(t_arr.shape)

    def __repr__(self) -> str:
        return f"QuasiPolynomial(degree={self.degree}, harmonics={self.harmonics}, omega={self._omega:.6g})"


@dataclass(frozen=True)
class FourierFit:
    """One fitted ground-force component, eq. 14 (``component = "y"``) or 15 (``"x"``).

    Attributes
    ----------
    component : "x" or "y"
    coefficients : ndarray
        ``(a1, a2)`` for eq. 14; ``(b1, b2, b3, b4, b5)`` for eq. 15 (b5 multiplies
        ``cos(5 w t)``).
    lambda_star : float
        The fitted peak parameter lambda_y* or lambda_x* [N].
    omega : float
        ``2 pi f`` [rad/s].
    duration : float
        The take-off duration T_TO = beta / f [s] the fit was made for.
    impulse : float
        The impulse condition ``int_0^T lambda dt`` [N s] the fit meets.
    condition : float
        Condition number of the (row- and column-equilibrated) linear system solved.
    gain : float
        Peak of the force for a unit impulse times T_TO: ``max |lambda| T_TO / |I|``
        (see :class:`FitConditioning`).
    series : QuasiPolynomial
        The force as an exact series (used for the closed-form integrals).

    Examples
    --------
    >>> fit = fit_lambda_y(f=2.0, T_TO=0.3, I_y=100.0)
    >>> round(float(fit.integral(0.3)), 9), round(abs(float(fit(0.3))), 9)   # impulse met, zero at T_TO
    (100.0, 0.0)
    """

    component: str
    coefficients: np.ndarray
    lambda_star: float
    omega: float
    duration: float
    impulse: float
    condition: float
    gain: float
    series: QuasiPolynomial

    def __call__(self, t: ArrayLike) -> np.ndarray:
        """Force [N] at time(s) t (eq. 14 / 15)."""
        return self.series(t)

    def integral(self, t: ArrayLike) -> np.ndarray:
        """``int_0^t lambda(s) ds``, closed form.

        Parameters
        ----------
        t : float or array_like
            Time(s) since the start of the take-off [s].

        Returns
        -------
        ndarray
            [N s], of the shape of ``t``.

        Examples
        --------
        >>> fit = fit_lambda_y(f=2.0, T_TO=0.3, I_y=100.0)
        >>> round(float(fit.integral(0.3)), 9)
        100.0
        """
        return self.series.integral()(t)

    def double_integral(self, t: ArrayLike) -> np.ndarray:
        """``int_0^t int_0^s lambda(u) du ds``, closed form.

        Parameters
        ----------
        t : float or array_like
            Time(s) since the start of the take-off [s].

        Returns
        -------
        ndarray
            [N s^2], of the shape of ``t``.

        Examples
        --------
        >>> fit = fit_lambda_y(f=2.0, T_TO=0.3, I_y=100.0)
        >>> round(float(fit.double_integral(0.3)), 4)
        21.1509
        """
        return self.series.integral().integral()(t)

    def derivative(self, t: ArrayLike) -> np.ndarray:
        """``d lambda / dt``, closed form.

        Parameters
        ----------
        t : float or array_like
            Time(s) since the start of the take-off [s].

        Returns
        -------
        ndarray
            [N/s], of the shape of ``t``.

        Examples
        --------
        >>> fit = fit_lambda_y(f=2.0, T_TO=0.3, I_y=100.0)
        >>> round(float(fit.derivative(0.0)), 3)
        17458.506
        """
        return self.series.derivative()(t)

    @property
    def points(self) -> Tuple[Tuple[float, float], ...]:
        """The fitting points ``(t, value)`` (absolute time [s], newtons) this fit meets.

        Returns
        -------
        tuple of tuple of float

        Examples
        --------
        >>> fit = fit_lambda_y(f=2.0, T_TO=0.3, I_y=100.0)
        >>> [(round(t, 6), round(v, 3)) for t, v in fit.points]          # lambda_y* at 0.4 T_TO
        [(0.0, 0.0), (0.12, 668.217), (0.3, 0.0)]
        """
        table = LAMBDA_Y_POINTS if self.component == "y" else LAMBDA_X_POINTS
        return tuple((frac * self.duration, val * self.lambda_star) for frac, val in table)


def _sin_rows(n_harm: int, w: float, t: float) -> np.ndarray:
    return np.array([math.sin(n * w * t) for n in range(1, n_harm + 1)])


def _sin_int(n_harm: int, w: float, T: float) -> np.ndarray:
    # int_0^T sin(n w t) dt = (1 - cos(n w T)) / (n w) = 2 sin^2(n w T / 2) / (n w): the second form
    # keeps full relative precision when n w T is small (short take-offs, beta -> 0)
    return np.array([2.0 * math.sin(0.5 * n * w * T) ** 2 / (n * w) for n in range(1, n_harm + 1)])


def _system(component: str, w: float, T: float) -> Tuple[np.ndarray, int]:
    """The fit's linear system A x = (0, ..., 0, I) and its number of sine terms.

    eq. 14 (``"y"``): unknowns (a1, a2, lambda_y*); rows lambda_y(0.4 T) = lambda_y*,
    lambda_y(T) = 0, int_0^T lambda_y = I_y.
    eq. 15 (``"x"``): the point (0, 0) reads b5 cos 0 = 0, so b5 = 0 exactly and the
    system is the remaining five conditions in (b1..b4, lambda_x*).
    """
    if component == "y":
        A = np.zeros((3, 3))
        A[0, :2] = _sin_rows(2, w, 0.4 * T)
        A[0, 2] = -1.0
        A[1, :2] = _end_row(2, w, T)
        A[2, :2] = _sin_int(2, w, T)
        return A, 2
    A = np.zeros((5, 5))
    for row, (frac, val) in enumerate(LAMBDA_X_POINTS[1:]):
        A[row, :4] = _end_row(4, w, T) if frac == 1.0 else _sin_rows(4, w, frac * T)
        A[row, 4] = -val  # lambda(t) - val * lambda_x* = 0
    A[4, :4] = _sin_int(4, w, T)
    return A, 4


def _end_row(n_harm: int, w: float, T: float) -> np.ndarray:
    """The row of lambda(T) = 0: ``sin(n w T)``; where every entry is round-off (beta = w T /
    (2 pi) a half-integer, e.g. a half-wave stance's f = 1 / (2 T)) the condition holds by
    itself and the row is its limit as beta tends there, ``sin(n w T) / (w T - k pi) ->
    n cos(n w T)`` (lambda'(T) = 0), which the equilibration would otherwise take from the
    round-off of each ``sin(n w T)``."""
    row = _sin_rows(n_harm, w, T)
    if float(np.max(np.abs(row))) <= 64.0 * n_harm * np.finfo(float).eps * max(1.0, abs(w * T)):
        return np.array([n * math.cos(n * w * T) for n in range(1, n_harm + 1)])
    return row


def _equilibrated(A: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(R A C, r, c)`` with diagonal R = diag(r), C = diag(c) making every row and column max 1."""
    B = np.array(A, dtype=float)
    r_tot = np.ones(B.shape[0])
    c_tot = np.ones(B.shape[1])
    for _ in range(8):
        r = np.max(np.abs(B), axis=1)
        r[r == 0.0] = 1.0
        B /= r[:, None]
        r_tot /= r
        c = np.max(np.abs(B), axis=0)
        c[c == 0.0] = 1.0
        B /= c[None, :]
        c_tot /= c
    return B, r_tot, c_tot


@dataclass(frozen=True)
class FitConditioning:
    """How well posed a fit is at one load factor beta (independent of f and of the impulse).

    ``condition``: 2-norm condition number of the fit's linear system after row and
    column equilibration (how much relative round-off or a relative change of the
    fitting conditions is amplified in the coefficients). ``gain``: the peak of the
    fitted force over the take-off divided by its mean, ``max |lambda(t)| T_TO / |I|``
    (the force for a unit impulse; a function of beta alone). Near a load factor where
    the fitting conditions contradict each other the gain grows without bound, which
    is what makes the fitted force meaningless; ``usable`` is True when both numbers
    are within :data:`MAX_CONDITION` and :data:`MAX_GAIN`.

    Attributes
    ----------
    component : str
        "x" (eq. 15) or "y" (eq. 14).
    beta : float
        The load factor.
    condition : float
        Condition number of the equilibrated system.
    gain : float
        ``max |lambda(t)| T_TO / |I|``.

    Examples
    --------
    >>> q = fit_conditioning("y", 0.3)
    >>> q.usable, round(q.condition, 3), round(q.gain, 3)
    (True, 3.271, 1.604)
    """

    component: str
    beta: float
    condition: float
    gain: float

    @property
    def usable(self) -> bool:
        """Whether condition and gain are within ``MAX_CONDITION`` and ``MAX_GAIN``.

        Returns
        -------
        bool

        Examples
        --------
        >>> fit_conditioning("y", 0.999).usable                  # the conditions contradict near beta = 1
        False
        """
        return bool(math.isfinite(self.condition) and self.condition <= MAX_CONDITION
                    and math.isfinite(self.gain) and self.gain <= MAX_GAIN)


def _unit_fit(component: str, w: float, T: float) -> Tuple[np.ndarray, FitConditioning]:
    """Solution of the fit for a unit impulse (coefficients..., lambda*) and its conditioning."""
    A, n_sin = _system(component, w, T)
    B, r, c = _equilibrated(A)
    rhs = np.zeros(A.shape[0])
    rhs[-1] = 1.0
    try:
        cond = float(np.linalg.cond(B))
        y = np.linalg.solve(B, rhs * r)
    except np.linalg.LinAlgError:
        cond, y = math.inf, np.full(A.shape[0], math.nan)
    x = y * c
    if math.isfinite(cond) and np.all(np.isfinite(x)):
        t = np.linspace(0.0, T, GAIN_SAMPLES)
        lam = np.sin(np.outer(t, np.arange(1, n_sin + 1)) * w) @ x[:n_sin]
        gain = float(np.max(np.abs(lam)) * T)
    else:
        gain = math.inf
    beta = w * T / (2.0 * math.pi)
    return x, FitConditioning(component, float(beta), cond, gain)


def fit_conditioning(component: str, beta: float) -> FitConditioning:
    """Condition number and gain of fit ``component`` ("x": eq. 15, "y": eq. 14) at load factor ``beta``.

    Parameters
    ----------
    component : {"x", "y"}
    beta : float
        Load factor, > 0 (the fits depend on f and T_TO only through w T = 2 pi beta).

    Returns
    -------
    FitConditioning

    Raises
    ------
    ValueError
        On an unknown component or a beta that is not a finite number > 0.

    Examples
    --------
    >>> fit_conditioning("x", 0.3).usable
    True
    """
    if component not in ("x", "y"):
        raise ValueError(f"component must be 'x' or 'y' (got {component!r})")
    try:
        b = float(beta)
    except (TypeError, ValueError):
        raise ValueError(f"beta must be a real number > 0 (got {beta!r})") from None
    if not (math.isfinite(b) and b > 0.0):
        raise ValueError(f"beta must be a finite load factor > 0 (got {beta!r})")
    return _unit_fit(component, 2.0 * math.pi, b)[1]


def _fit(component: str, f: float, T: float, impulse: float, what: str) -> Tuple[np.ndarray, float, FitConditioning]:
    w = 2.0 * math.pi * f
    x, q = _unit_fit(component, w, T)
    if not q.usable:
        if not (math.isfinite(q.gain) and q.gain <= MAX_GAIN):
            why = (f"its peak force would be {q.gain:.3g} times its mean (at most {MAX_GAIN:g} accepted): the "
                   f"fitting conditions nearly contradict each other at this load factor, so the force is meaningless")
        else:
            why = ("its conditions are nearly dependent here, so round-off dominates the coefficients")
        raise FitError(
            f"the {what} Fourier fit is ill-conditioned at beta = {q.beta:.6g} (f = {f:.6g} Hz, T_TO = {T:.6g} s): "
            f"{why} (gain {q.gain:.3g}, limit {MAX_GAIN:g}; condition number of the equilibrated system "
            f"{q.condition:.3g}, limit {MAX_CONDITION:.0e})", q)
    x = x * impulse
    return x[:-1], float(x[-1]), q


class FitError(ValueError):
    """A Fourier fit is ill-conditioned at this load factor; ``conditioning`` holds the numbers.

    Parameters
    ----------
    message : str
        What failed, with the numbers.
    conditioning : FitConditioning
        The conditioning of the failed fit.
    """

    def __init__(self, message: str, conditioning: FitConditioning) -> None:
        super().__init__(message)
        self.conditioning = conditioning


def _check_fit_args(f: float, T: float, impulse: float, name: str) -> None:
    for arg, val in (("f", f), ("T_TO", T), (name, impulse)):
        if not math.isfinite(val):
            raise ValueError(f"{arg} must be finite (got {val!r})")
    if f <= 0.0:
        raise ValueError(f"f must be > 0 Hz (got {f!r})")
    if T <= 0.0:
        raise ValueError(f"T_TO must be > 0 s (got {T!r})")


def fit_lambda_y(f: float, T_TO: float, I_y: float) -> FourierFit:
    """Fit eq. 14: ``lambda_y = a1 sin(w t) + a2 sin(2 w t)``, w = 2 pi f.

    Solves the 3x3 system in (a1, a2, lambda_y*)::

        [sin(0.4 wT)  sin(0.8 wT)   -1] [a1 ]   [0  ]
        [sin(wT)      sin(2 wT)      0] [a2 ] = [0  ]
        [int sin(wt)  int sin(2wt)   0] [ly*]   [I_y]

    (row- and column-equilibrated). Its determinant is proportional to
    ``sin(2 pi beta) (1 - cos(2 pi beta))^2``, but the zero at beta = 0.5 is harmless:
    there lambda_y(T) = 0 holds by itself and the equilibrated system tends to
    lambda_y'(T) = 0 instead, so the force stays smooth. Only near beta = 1 do the
    conditions contradict each other.

    Parameters
    ----------
    f : float
        Stride frequency [Hz], > 0.
    T_TO : float
        Take-off duration [s], > 0 (beta = f T_TO).
    I_y : float
        Vertical impulse [N s].

    Returns
    -------
    FourierFit

    Raises
    ------
    ValueError
        For non-finite or non-positive f, T_TO, non-finite I_y; :class:`FitError` (a
        ``ValueError``) where the fit is ill-conditioned (:func:`fit_conditioning`).

    Examples
    --------
    >>> fit = fit_lambda_y(f=2.0, T_TO=0.3, I_y=100.0)
    >>> fit.coefficients.round(3), round(fit.lambda_star, 3)
    (array([621.316, 383.994]), 668.217)
    """
    _check_fit_args(f, T_TO, I_y, "I_y")
    coeffs, lam, q = _fit("y", f, T_TO, I_y, "lambda_y (eq. 14)")
    coeffs = coeffs.copy()
    coeffs.setflags(write=False)
    w = 2.0 * math.pi * f
    series = QuasiPolynomial.trig(sin=coeffs, omega=w)
    return FourierFit("y", coeffs, lam, w, float(T_TO), float(I_y), q.condition, q.gain, series)


def fit_lambda_x(f: float, T_TO: float, I_x: float) -> FourierFit:
    """Fit eq. 15: ``lambda_x = sum_{n=1}^{4} b_n sin(n w t) + b5 cos(5 w t)``.

    Six unknowns (b1..b5, lambda_x*), six linear conditions: the five points
    (0, 0), (0.14 T, -lambda_x*), (0.28 T, 0), (0.8 T, 0.3 lambda_x*), (T, 0) and
    the impulse I_x. The first condition reads b5 = 0 exactly, so eq. 15's cosine term
    drops out and the remaining five conditions are solved for (b1..b4, lambda_x*)
    (row- and column-equilibrated); ``coefficients[4]`` (b5) is 0.

    Parameters
    ----------
    f : float
        Stride frequency [Hz], > 0.
    T_TO : float
        Take-off duration [s], > 0 (beta = f T_TO).
    I_x : float
        Horizontal impulse [N s].

    Returns
    -------
    FourierFit

    Raises
    ------
    ValueError
        For non-finite or non-positive f, T_TO, non-finite I_x; :class:`FitError` (a
        ``ValueError``) where the fit is ill-conditioned (:func:`fit_conditioning`).

    Examples
    --------
    >>> fit = fit_lambda_x(f=2.0, T_TO=0.3, I_x=10.0)
    >>> fit.coefficients.round(3), round(fit.lambda_star, 3)          # b5 = 0
    (array([57.429, -3.316, -5.695, 53.58 ,  0.   ]), -66.288)
    >>> round(float(fit.integral(0.3)), 9)
    10.0
    """
    _check_fit_args(f, T_TO, I_x, "I_x")
    sines, lam, q = _fit("x", f, T_TO, I_x, "lambda_x (eq. 15)")
    coeffs = np.concatenate([sines, [0.0]])
    coeffs.setflags(write=False)
    w = 2.0 * math.pi * f
    series = QuasiPolynomial.trig(sin=coeffs[:4], omega=w)
    return FourierFit("x", coeffs, lam, w, float(T_TO), float(I_x), q.condition, q.gain, series)
