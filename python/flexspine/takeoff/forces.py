"""The planned whole-robot ground force of the consistent take-off (docs/model.md section 8).

Impulses (eq. 12-13 for the whole robot, mass ``m_tot``, touch-down CoM velocity v_G0)::

    I = m_tot (v_G,LO - v_G0) + m_tot g T_TO e_y

Two force shapes meet them over ``0 <= t <= T_TO``:

* ``"fourier"``: the paper's forms (eq. 14-15, ``omega = 2 pi f``) fitted to I_y and I_x
  (:func:`flexspine.numerics.fourier.fit_lambda_y` / :func:`~flexspine.numerics.fourier.fit_lambda_x`);
* ``"proportional"``: eq. 14 for lambda_y and ``lambda_x = (I_x / I_y) lambda_y``.

Both are trigonometric series without constant term, so every integral is exact and the
extrema of ``lambda_y`` and of the friction ratio ``|lambda_x| / lambda_y`` are located
between samples by root finding on exact derivatives (:func:`friction_demand`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Tuple

import numpy as np

from ..numerics.fourier import QuasiPolynomial, fit_lambda_x, fit_lambda_y
from ..numerics.roots import sign_change_roots

__all__ = ["FORCE_SHAPES", "PlannedForce", "FrictionDemand", "planned_force", "friction_demand",
           "sampled_friction_demand", "series_minimum", "HIGH_FORCE_SHARE"]

#: Force shapes of the plan.
FORCE_SHAPES = ("fourier", "proportional")
#: The high-force part of the stance: lambda_y >= HIGH_FORCE_SHARE x its peak (docs/model.md 8).
HIGH_FORCE_SHARE = 0.5


@dataclass(frozen=True)
class PlannedForce:
    """The planned total ground force on the robot (sum over the two back toes).

    ``shape`` ("fourier" / "proportional"); ``omega`` [rad/s] the series' base frequency
    (2 pi f); ``duration`` T_TO [s]; ``impulse`` (2,) [N s]; ``x``, ``y`` exact series of
    lambda_x, lambda_y [N]; ``sin``, ``cos`` (H, 2) coefficients of harmonic n = 1..H
    (``lambda(t) = sum sin[n-1] sin(n w t) + cos[n-1] cos(n w t)``), the form the core's
    toe-force law takes.

    Attributes
    ----------
    shape : str
        ``"fourier"`` or ``"proportional"`` (:data:`FORCE_SHAPES`).
    omega : float
        Base frequency of the series, ``2 pi f`` [rad/s].
    duration : float
        Take-off duration T_TO [s].
    impulse : numpy.ndarray
        (2,) impulse (I_x, I_y) the force meets [N s].
    x, y : flexspine.numerics.fourier.QuasiPolynomial
        Exact series of lambda_x(t) and lambda_y(t) [N], t in [s].
    sin, cos : numpy.ndarray
        (H, 2) coefficients [N] of harmonic n = 1..H, columns (x, y).

    Examples
    --------
    >>> force = planned_force("proportional", 1.5, 0.25, [10.0, 50.0])
    >>> force.sin.shape, round(force.omega, 6)
    ((2, 2), 9.424778)
    """

    shape: str
    omega: float
    duration: float
    impulse: np.ndarray
    x: QuasiPolynomial
    y: QuasiPolynomial
    sin: np.ndarray
    cos: np.ndarray

    def __call__(self, t) -> np.ndarray:
        """lambda(t) [N], shape ``t.shape + (2,)``.

        Parameters
        ----------
        t : float or array_like
            Times since touch-down [s], any shape.

        Returns
        -------
        numpy.ndarray
            ``t.shape + (2,)``: (lambda_x, lambda_y) [N].

        Examples
        --------
        >>> force = planned_force("proportional", 1.5, 0.25, [10.0, 50.0])
        >>> force(np.array([0.0, 0.125, 0.25]))
        array([[  0.      ,   0.      ],
               [ 65.12354 , 325.617698],
               [  0.      ,   0.      ]])
        """
        return np.stack([np.asarray(self.x(t)), np.asarray(self.y(t))], axis=-1)

    def integral(self, t) -> np.ndarray:
        """``int_0^t lambda`` [N s], shape ``t.shape + (2,)``.

        Parameters
        ----------
        t : float or array_like
            Upper limits [s], any shape.

        Returns
        -------
        numpy.ndarray
            ``t.shape + (2,)``: the impulse delivered up to t [N s].

        Examples
        --------
        >>> force = planned_force("fourier", 1.5, 0.25, [10.0, 50.0])
        >>> force.integral(0.25)                 # the impulse, met exactly at T_TO
        array([10., 50.])
        """
        return np.stack([np.asarray(self.x.integral()(t)), np.asarray(self.y.integral()(t))], axis=-1)

    def double_integral(self, t) -> np.ndarray:
        """``int_0^t int_0^s lambda`` [N s^2], shape ``t.shape + (2,)``.

        Parameters
        ----------
        t : float or array_like
            Upper limits [s], any shape.

        Returns
        -------
        numpy.ndarray
            ``t.shape + (2,)``: the double integral [N s^2] (m_tot times the force's
            share of the CoM displacement).

        Examples
        --------
        >>> force = planned_force("proportional", 1.5, 0.25, [10.0, 50.0])
        >>> force.double_integral(np.array([0.25]))
        array([[1.369069, 6.845345]])
        """
        return np.stack([np.asarray(self.x.integral().integral()(t)),
                         np.asarray(self.y.integral().integral()(t))], axis=-1)

    def spec(self) -> Tuple[float, list, list]:
        """(omega, sin rows, cos rows) for the core.

        Returns
        -------
        omega : float
            Base frequency [rad/s].
        sin, cos : list
            H rows of ``[x, y]`` coefficients [N] (``sin.tolist()``, ``cos.tolist()``).

        Examples
        --------
        >>> omega, sin, cos = planned_force("proportional", 1.5, 0.25, [10.0, 50.0]).spec()
        >>> round(omega, 6), len(sin), len(cos[0])
        (9.424778, 2, 2)
        """
        return float(self.omega), self.sin.tolist(), self.cos.tolist()


def planned_force(shape: str, frequency: float, duration: float, impulse) -> PlannedForce:
    """The force of ``shape`` meeting ``impulse`` = (I_x, I_y) [N s] over ``duration`` [s].

    Parameters
    ----------
    shape : str
        One of :data:`FORCE_SHAPES`: ``"fourier"`` (eq. 14-15 fitted to I_y and I_x) or
        ``"proportional"`` (eq. 14, ``lambda_x = (I_x / I_y) lambda_y``).
    frequency : float
        f [Hz]; sets eq. 14-15's ``omega = 2 pi f``.
    duration : float
        T_TO [s]; the force vanishes at 0 and T_TO.
    impulse : array_like
        (2,) (I_x, I_y) [N s], finite, I_y > 0.

    Returns
    -------
    PlannedForce

    Raises
    ------
    ValueError
        For an unknown shape, an impulse that is not a finite 2-vector, or I_y <= 0.
    flexspine.numerics.fourier.FitError
        (a ``ValueError``) where the Fourier fit is ill-conditioned at (f, T_TO).

    Examples
    --------
    >>> force = planned_force("fourier", 1.5, 0.25, [10.0, 50.0])
    >>> force.sin.shape, force.cos.shape
    ((5, 2), (5, 2))
    >>> force.integral(0.25)
    array([10., 50.])
    """
    if shape not in FORCE_SHAPES:
        raise ValueError(f"force_shape must be one of {FORCE_SHAPES}, got {shape!r}")
    imp = np.asarray(impulse, dtype=float)
    if imp.shape != (2,) or not np.all(np.isfinite(imp)):
        raise ValueError(f"impulse must be a finite 2-vector, got {impulse!r}")
    if not imp[1] > 0.0:
        raise ValueError(f"the vertical impulse I_y = {imp[1]:.6g} N s must be > 0: the ground only pushes")
    fit_y = fit_lambda_y(frequency, duration, float(imp[1]))
    a = np.asarray(fit_y.coefficients, dtype=float)
    if shape == "fourier":
        fit_x = fit_lambda_x(frequency, duration, float(imp[0]))
        b = np.asarray(fit_x.coefficients, dtype=float)
        sin = np.zeros((5, 2))
        cos = np.zeros((5, 2))
        sin[:4, 0] = b[:4]
        cos[4, 0] = b[4]
        sin[:2, 1] = a
        x = fit_x.series
    else:
        ratio = float(imp[0] / imp[1])
        sin = np.zeros((2, 2))
        cos = np.zeros((2, 2))
        sin[:, 0] = ratio * a
        sin[:, 1] = a
        x = fit_y.series * ratio
    return PlannedForce(shape=shape, omega=float(fit_y.omega), duration=float(duration), impulse=imp.copy(),
                        x=x, y=fit_y.series, sin=sin, cos=cos)


def _grid(p: QuasiPolynomial, T: float) -> int:
    """Grid size resolving every oscillation of p on [0, T] (>= 64 points per period of its top harmonic)."""
    periods = max(1, p.harmonics) * p.omega * T / (2.0 * math.pi)
    return int(max(257, 64 * math.ceil(periods) + 1))


def series_minimum(p: QuasiPolynomial, T: float, *, interior: bool = False) -> Tuple[float, float]:
    """Exact minimum of p on [0, T] (``interior``: on (0, T), endpoints excluded), from the roots of p'.

    Parameters
    ----------
    p : flexspine.numerics.fourier.QuasiPolynomial
        The series, in time [s].
    T : float
        End of the interval [s].
    interior : bool, optional
        Leave out the endpoints 0 and T (default False).

    Returns
    -------
    value : float
        The minimum of p (p's unit).
    time : float
        Where it is attained [s] (``T / 2`` when ``interior`` and p' has no root in (0, T)).

    Examples
    --------
    >>> lam_y = planned_force("proportional", 1.5, 0.25, [10.0, 50.0]).y
    >>> series_minimum(lam_y, 0.25)
    (0.0, 0.0)
    >>> value, time = series_minimum(lam_y, 0.25, interior=True)   # the dip between the peaks
    >>> round(value, 3), round(time, 4)
    (339.545, 0.1046)
    """
    dp = p.derivative()
    cand = [t for t in sign_change_roots(lambda s: dp(s), 0.0, T, _grid(dp, T)) if 0.0 < t < T]
    if not interior:
        cand += [0.0, T]
    if not cand:
        cand = [0.5 * T]
    vals = np.asarray(p(np.array(cand)), dtype=float)
    i = int(np.argmin(vals))
    return float(vals[i]), float(cand[i])


@dataclass(frozen=True)
class FrictionDemand:
    """Friction the ground force needs.

    ``mu`` the supremum of ``|lambda_x| / lambda_y`` over the loaded part (lambda_y > 0)
    of the stance, at time ``t_mu`` [s]; ``mu_high`` the same over the high-force part
    (lambda_y >= ``share`` x its peak), at ``t_high``; ``share`` that fraction.

    Attributes
    ----------
    mu : float
        sup ``|lambda_x| / lambda_y`` over the loaded part (dimensionless; inf where
        lambda_y vanishes with lambda_x not; nan for a force that never pushes).
    t_mu : float
        Where ``mu`` is attained [s].
    mu_high : float
        The same over the high-force part.
    t_high : float
        Where ``mu_high`` is attained [s].
    share : float
        The high-force fraction of the peak lambda_y (:data:`HIGH_FORCE_SHARE`).
    """

    mu: float
    t_mu: float
    mu_high: float
    t_high: float
    share: float


def friction_demand(fx: QuasiPolynomial, fy: QuasiPolynomial, T: float, share: float = HIGH_FORCE_SHARE,
                    rel_tol: float = 1e-9) -> FrictionDemand:
    """Exact friction demand of the force (fx, fy) on [0, T] (series, docs/model.md 8).

    The ratio r = |fx| / fy has its extrema where ``fx' fy - fx fy' = 0`` (a trigonometric
    series: its roots are found by bisection), at the edges of the loaded intervals
    (where fy = 0: the limit fx' / fy' by l'Hopital when fx vanishes there too, else
    infinity) and at the edges of the high-force part (fy = share x peak).

    Parameters
    ----------
    fx, fy : flexspine.numerics.fourier.QuasiPolynomial
        lambda_x(t), lambda_y(t) [N], t in [s].
    T : float
        Stance duration [s].
    share : float, optional
        High-force fraction of the peak lambda_y (default :data:`HIGH_FORCE_SHARE`).
    rel_tol : float, optional
        fy below ``rel_tol`` x its peak counts as an edge of a loaded interval.

    Returns
    -------
    FrictionDemand
        All nan when fy never exceeds 0.

    Examples
    --------
    >>> force = planned_force("fourier", 1.5, 0.25, [10.0, 50.0])
    >>> demand = friction_demand(force.x, force.y, 0.25)
    >>> round(demand.mu, 6), demand.t_mu, round(demand.mu_high, 6)
    (0.716556, 0.25, 0.523981)
    """
    num = fx.derivative() * fy - fx * fy.derivative()
    ny = _grid(num, T)
    top_val, _ = series_minimum(-fy, T)
    peak = -top_val
    if not peak > 0.0:
        return FrictionDemand(float("nan"), float("nan"), float("nan"), float("nan"), share)
    zeros = sorted(set([0.0, T] + [t for t in sign_change_roots(lambda s: fy(s), 0.0, T, _grid(fy, T))]))
    crit = [t for t in sign_change_roots(lambda s: num(s), 0.0, T, ny)]
    dfx, dfy = fx.derivative(), fy.derivative()
    scale_x = max(1e-300, float(np.max(np.abs(fx(np.linspace(0.0, T, 257))))))

    grid = np.linspace(0.0, T, 257)

    def edge_limit(t: float) -> float:
        # fy(t) = 0 and fx(t) = 0: the limit of |fx| / fy by l'Hopital, through as many
        # derivatives as both vanish (a double zero of fy, as at omega T = pi, needs two)
        gx, gy = dfx, dfy
        for _ in range(4):
            sx = max(1e-300, float(np.max(np.abs(gx(grid)))))
            sy = max(1e-300, float(np.max(np.abs(gy(grid)))))
            x, y = float(gx(t)), float(gy(t))
            if abs(y) > rel_tol * sy:
                return abs(x / y)
            if abs(x) > rel_tol * sx:
                return float("inf")
            gx, gy = gx.derivative(), gy.derivative()
        return float("inf")

    def ratio_at(t: float) -> float:
        y = float(fy(t))
        x = float(fx(t))
        if y > rel_tol * peak:
            return abs(x) / y
        # an edge of a loaded interval
        if abs(x) <= rel_tol * scale_x:
            return edge_limit(t)
        return float("inf")

    best, t_best = -1.0, float("nan")
    for a, b in zip(zeros[:-1], zeros[1:]):
        mid = 0.5 * (a + b)
        if not float(fy(mid)) > 0.0:
            continue
        cands = [a, b] + [t for t in crit if a < t < b]
        for t in cands:
            r = ratio_at(t)
            if r > best:
                best, t_best = r, t
    # high-force part
    level = share * peak
    edges = sign_change_roots(lambda s: fy(s) - level, 0.0, T, _grid(fy, T))
    hcands = [t for t in crit + edges + [0.0, T] if float(fy(t)) >= level * (1.0 - 1e-12)]
    if hcands:
        hr = [abs(float(fx(t))) / float(fy(t)) for t in hcands]
        i = int(np.argmax(hr))
        mu_high, t_high = float(hr[i]), float(hcands[i])
    else:
        mu_high, t_high = float("nan"), float("nan")
    return FrictionDemand(float(best), float(t_best), mu_high, t_high, share)


def sampled_friction_demand(t: np.ndarray, force: np.ndarray, share: float = HIGH_FORCE_SHARE) -> FrictionDemand:
    """Friction demand of a sampled force history (a simulation's), located between samples.

    ``t`` (n,), ``force`` (n, 2). The ratio ``|lambda_x| / lambda_y`` on the samples with
    lambda_y > 0 is maximised, and the maximum refined by the vertex of the parabola
    through the best sample and its two neighbours (exact for a locally quadratic ratio).
    Samples where lambda_y <= 1e-9 x its peak (the ends of the stance, where both
    components vanish) are left out: there the ratio of two round-off values means nothing.

    Parameters
    ----------
    t : numpy.ndarray
        (n,) sample times [s], increasing.
    force : numpy.ndarray
        (n, 2) total ground force (lambda_x, lambda_y) [N] at ``t``.
    share : float, optional
        High-force fraction of the peak lambda_y (default :data:`HIGH_FORCE_SHARE`).

    Returns
    -------
    FrictionDemand
        All nan when lambda_y is never > 0.

    Examples
    --------
    >>> force = planned_force("proportional", 1.5, 0.25, [10.0, 50.0])
    >>> t = np.linspace(0.0, 0.25, 101)
    >>> demand = sampled_friction_demand(t, force(t))
    >>> round(demand.mu, 6), round(demand.mu_high, 6)     # I_x / I_y
    (0.2, 0.2)
    """
    t = np.asarray(t, dtype=float)
    f = np.asarray(force, dtype=float)
    peak = float(np.max(f[:, 1])) if f.size else float("nan")
    if not peak > 0.0:
        return FrictionDemand(float("nan"), float("nan"), float("nan"), float("nan"), share)

    def refined(mask: np.ndarray) -> Tuple[float, float]:
        r = np.full(t.size, -np.inf)
        r[mask] = np.abs(f[mask, 0]) / f[mask, 1]
        i = int(np.argmax(r))
        best, tb = float(r[i]), float(t[i])
        # the parabola through the peak and its neighbours (three distinct sample times: a
        # record repeats the time of an event's sample)
        if 0 < i < t.size - 1 and mask[i - 1] and mask[i + 1] and t[i - 1] < t[i] < t[i + 1]:
            y0, y1, y2 = r[i - 1], r[i], r[i + 1]
            x0, x1, x2 = t[i - 1], t[i], t[i + 1]
            denom = (x0 - x1) * (x0 - x2) * (x1 - x2)
            A = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / denom
            B = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / denom
            if A < 0.0:
                xv = -B / (2.0 * A)
                if x0 < xv < x2:
                    C = y1 - A * x1 * x1 - B * x1
                    yv = A * xv * xv + B * xv + C
                    if yv > best:
                        best, tb = float(yv), float(xv)
        return best, tb

    mu, t_mu = refined(f[:, 1] > 1e-9 * peak)
    mu_h, t_h = refined(f[:, 1] >= share * peak)
    return FrictionDemand(mu, t_mu, mu_h, t_h, share)
