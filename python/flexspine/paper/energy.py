"""Energy over time, for the paper's trunk model and the full 12-DOF model.

Terms (all [J], arrays of shape (n,) on the phase's time grid ``t``):

* ``translational`` kinetic energy sum 1/2 m v^2, ``rotational`` sum 1/2 J omega^2,
* ``gravity`` sum m g y, ``spring`` k_s phi_S^2 / 2,
* ``work_torques`` = integral of u . qd_joints dt (the joint torques' work),
* ``work_constraints`` = integral of the constraint forces' power, sum_k mu_k (A_k qd)
  (held toes and locked joints do none; a prescribed spine does; the plastic impact at
  lift-off is booked here as the negative work -Delta T),
* ``work_ground`` = the ground force's work on the paper's trunk model (its CoM moves,
  the toe does not); 0 in the full model, whose toes are held,
* ``work_impacts`` = the energy changes at the impacts inside a phase (a joint reaching its
  stop, ``open_loop_takeoff(..., stops=True)``): the sum of E(t_k+) - E(t_k-) over the
  impacts up to t, i.e. minus their plastic-impact kinetic-energy losses; 0 without impacts.

Impacts: a trajectory whose run took impacts records each one as a repeated time, the
state before and the state after (same q, rates projected by the impact).  The phase is
then a chain of smooth pieces: each piece's powers are integrated on its own samples (a
quadrature across the velocity jump would fit one cubic through two motions), the works
carried from one piece to the next, and each impact's jump E(t_k+) - E(t_k-) (the kinetic
energy the impulse removes; q does not jump, so the potential energy does not) booked
in ``work_impacts`` and listed in ``impacts`` as (time, loss).  A repeated time without a
velocity jump (a stop's release) books its round-off jump the same way.  The balance then
closes over the whole phase to the quadrature's and the integrator's error (docs/energy.md).

Balance (checked by the tests): ``total - reference - sum(works in in_balance) = residual``,
with ``in_balance = ("work_torques", "work_constraints")`` for the full model (eq. 8:
dE/dt = qd . (B u + sum A_k^T mu_k); ``"work_impacts"`` added where the phase had impacts) and ``("work_ground",)`` for the paper's trunk model
(point mass m0 with the rigid body's rotation: dE/dt = lambda . v_c + M omega).  The paper's
flexible synthesis (eq. 24-26) does not close that balance: its residual is the energy of
the momentum eq. 26 adds without an impulse, and is reported as such.

Integrals are cumulative and fourth-order accurate (a cubic through four neighbouring
samples per interval; non-uniform grids allowed), so the balance residual measures the
simulation, not the quadrature (:func:`flexspine.numerics.integrals.cumulative_integral`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple

import numpy as np

from ..numerics.integrals import cumulative_integral_rows

__all__ = ["EnergySeries", "full_model_energy", "point_mass_energy", "point_mass_energy_rows", "full_model_energy_rows",
           "dot_rows", "impact_samples", "piecewise_integral_rows", "table_work"]


@dataclass(frozen=True)
class EnergySeries:
    """Energy terms of one phase on its time grid (see the module docstring).

    Attributes
    ----------
    t : ndarray, shape (n,)
        Times [s].
    translational, rotational, gravity, spring : ndarray, shape (n,)
        Kinetic (translational, rotational) and potential (gravity, spring) energies [J].
    work_torques, work_constraints, work_ground : ndarray, shape (n,)
        Work done by the joint torques, the constraint forces and the ground force since the
        phase's books began [J].
    reference : float
        The energy the balance starts from (E(t0) minus the works already done before t0, so
        a flight continues its take-off's books) [J].
    in_balance : tuple of str
        The works that close the balance; ``residual`` = total - reference - those works.
    work_impacts : ndarray, shape (n,), optional
        The energy changes at the phase's impacts since the books began (minus their
        kinetic-energy losses) [J]; default zeros (no impact).
    impacts : tuple of (float, float)
        (time [s], kinetic-energy loss [J]) of each impact inside the phase, in time order
        (repeated times of the grid); () without impacts.

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 5)
    >>> e = point_mass_energy(t, np.zeros((5, 2)), np.ones((5, 2)), np.zeros((5, 2)), m0=2.0, g=9.81,
    ...                       rotational=np.zeros(5), moment_power=np.zeros(5), spring=np.zeros(5),
    ...                       work_torques=np.zeros(5))
    >>> e.kinetic.tolist(), float(abs(e.residual).max())
    ([2.0, 2.0, 2.0, 2.0, 2.0], 0.0)
    """

    t: np.ndarray
    translational: np.ndarray
    rotational: np.ndarray
    gravity: np.ndarray
    spring: np.ndarray
    work_torques: np.ndarray
    work_constraints: np.ndarray
    work_ground: np.ndarray
    reference: float
    in_balance: Tuple[str, ...]
    work_impacts: Optional[np.ndarray] = None
    impacts: Tuple[Tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        if self.work_impacts is None:
            object.__setattr__(self, "work_impacts", np.zeros(np.shape(self.t), dtype=float))

    @property
    def impact_loss(self) -> float:
        """Total kinetic energy the phase's impacts dissipated [J] (0 without impacts).

        Returns
        -------
        float

        Examples
        --------
        >>> t = np.array([0.0, 0.5, 0.5, 1.0])
        >>> e = EnergySeries(t=t, translational=np.array([2.0, 2.0, 0.5, 0.5]), rotational=np.zeros(4),
        ...                  gravity=np.zeros(4), spring=np.zeros(4), work_torques=np.zeros(4),
        ...                  work_constraints=np.zeros(4), work_ground=np.zeros(4), reference=2.0,
        ...                  in_balance=("work_torques", "work_constraints", "work_impacts"),
        ...                  work_impacts=np.array([0.0, 0.0, -1.5, -1.5]), impacts=((0.5, 1.5),))
        >>> e.impact_loss, e.residual.tolist()
        (1.5, [0.0, 0.0, 0.0, 0.0])
        """
        return float(sum(loss for _, loss in self.impacts))

    @property
    def kinetic(self) -> np.ndarray:
        """Kinetic energy, translational + rotational [J].

        Returns
        -------
        ndarray, shape (n,)

        Examples
        --------
        >>> t = np.linspace(0.0, 1.0, 3)
        >>> e = point_mass_energy(t, np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 2)), m0=1.0, g=9.81,
        ...                       rotational=np.zeros(3), moment_power=np.zeros(3), spring=np.ones(3),
        ...                       work_torques=np.zeros(3))
        >>> e.kinetic.tolist()
        [0.0, 0.0, 0.0]
        """
        return self.translational + self.rotational

    @property
    def potential(self) -> np.ndarray:
        """Potential energy, gravity + spring [J].

        Returns
        -------
        ndarray, shape (n,)

        Examples
        --------
        >>> t = np.linspace(0.0, 1.0, 3)
        >>> e = point_mass_energy(t, np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 2)), m0=1.0, g=9.81,
        ...                       rotational=np.zeros(3), moment_power=np.zeros(3), spring=np.ones(3),
        ...                       work_torques=np.zeros(3))
        >>> e.potential.tolist()
        [1.0, 1.0, 1.0]
        """
        return self.gravity + self.spring

    @property
    def total(self) -> np.ndarray:
        """Total energy, kinetic + potential [J].

        Returns
        -------
        ndarray, shape (n,)

        Examples
        --------
        >>> t = np.linspace(0.0, 1.0, 3)
        >>> e = point_mass_energy(t, np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 2)), m0=1.0, g=9.81,
        ...                       rotational=np.zeros(3), moment_power=np.zeros(3), spring=np.ones(3),
        ...                       work_torques=np.zeros(3))
        >>> e.total.tolist()
        [1.0, 1.0, 1.0]
        """
        return self.kinetic + self.potential

    @property
    def work_in_balance(self) -> np.ndarray:
        """The sum of the works named in ``in_balance`` [J].

        Returns
        -------
        ndarray, shape (n,)

        Examples
        --------
        >>> t = np.linspace(0.0, 1.0, 3)
        >>> e = point_mass_energy(t, np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 2)), m0=1.0, g=9.81,
        ...                       rotational=np.zeros(3), moment_power=np.zeros(3), spring=np.ones(3),
        ...                       work_torques=np.zeros(3))
        >>> e.work_in_balance.tolist()
        [0.0, 0.0, 0.0]
        """
        w = np.zeros_like(self.t, dtype=float)
        for name in self.in_balance:
            w = w + getattr(self, name)
        return w

    @property
    def residual(self) -> np.ndarray:
        """Energy balance residual: total - reference - work_in_balance [J].

        Returns
        -------
        ndarray, shape (n,)

        Examples
        --------
        >>> t = np.linspace(0.0, 1.0, 3)
        >>> e = point_mass_energy(t, np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 2)), m0=1.0, g=9.81,
        ...                       rotational=np.zeros(3), moment_power=np.zeros(3), spring=np.ones(3),
        ...                       work_torques=np.zeros(3))
        >>> e.residual.tolist()
        [0.0, 0.0, 0.0]
        """
        return self.total - self.reference - self.work_in_balance

    def as_columns(self) -> dict:
        """Flat dict of the series named E_* / W_* for tables.

        Returns
        -------
        dict of str to ndarray
            ``E_translational``, ``E_rotational``, ``E_gravity``, ``E_spring``, ``E_total``,
            ``W_torques``, ``W_constraints``, ``W_ground``, ``W_impacts``, ``E_residual``, each (n,).

        Examples
        --------
        >>> t = np.linspace(0.0, 1.0, 3)
        >>> e = point_mass_energy(t, np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 2)), m0=1.0, g=9.81,
        ...                       rotational=np.zeros(3), moment_power=np.zeros(3), spring=np.zeros(3),
        ...                       work_torques=np.zeros(3))
        >>> sorted(e.as_columns())[:3]
        ['E_gravity', 'E_residual', 'E_rotational']
        """
        return {
            "E_translational": self.translational, "E_rotational": self.rotational,
            "E_gravity": self.gravity, "E_spring": self.spring, "E_total": self.total,
            "W_torques": self.work_torques, "W_constraints": self.work_constraints,
            "W_ground": self.work_ground, "W_impacts": self.work_impacts, "E_residual": self.residual,
        }


def full_model_energy(robot: Any, t: np.ndarray, q: np.ndarray, qd: np.ndarray, u: np.ndarray,
                      multipliers: np.ndarray, rows: Sequence[Tuple[str, Any]],
                      work0: Sequence[float] = (0.0, 0.0), terms: Optional[dict] = None,
                      toe_velocities: Optional[np.ndarray] = None,
                      torque_table: Optional[Tuple[np.ndarray, np.ndarray, np.ndarray]] = None) -> EnergySeries:
    """Energy terms of a full-model phase from its recorded states.

    Parameters
    ----------
    robot : flexspine.Robot
        The robot simulated.
    t : array_like, shape (n,)
        Times [s].
    q, qd : array_like, shape (n, 12)
        Recorded states.
    u : array_like, shape (n, 8)
        Joint torques [N m].
    multipliers : array_like, shape (n, m)
        Constraint multipliers.
    rows : sequence of tuple
        What each multiplier column is: ("toe", (toe index, axis)) or ("joint", coordinate
        index).
    work0 : tuple of float, default (0, 0)
        (work of torques, work of constraints) already done at ``t[0]`` [J], or (torques,
        constraints, impacts) where the books before ``t[0]`` had impacts (a flight after a
        take-off that reached a joint stop).
    terms : dict, optional
        ``robot.energy_terms(q, qd)`` if the caller has it.
    toe_velocities : array_like, shape (n, 4, 2), optional
        If the caller has them.
    torque_table : (knots, values, qdd), optional
        The torques were a table linear between ``knots`` (k,) [s] with ``values`` (k, 8)
        [N m] (``robot.simulate(torques=(t, u))``), ``qdd`` (n, 12) the recorded
        accelerations: ``work_torques`` is then :func:`table_work` (exact for the table's
        kinks, which a step may straddle) instead of the quadrature of the sampled power.

    Returns
    -------
    EnergySeries
        Balanced by ``work_torques`` and ``work_constraints``; on a grid with repeated times
        (impacts, :func:`impact_samples`) also by ``work_impacts``, each smooth piece
        integrated on its own (:func:`piecewise_integral_rows`) and each impact's
        kinetic-energy loss in ``impacts``.

    Raises
    ------
    ValueError
        If ``rows`` does not name every multiplier, or names an unknown kind; a ``work0``
        of neither 2 nor 3 numbers.

    Examples
    --------
    A free fall keeps its energy:

    >>> from flexspine import Robot
    >>> robot = Robot.bqr3()
    >>> traj = robot.simulate(np.zeros(12), np.zeros(12), t_end=0.1, dt=1e-3)
    >>> e = full_model_energy(robot, traj.t, traj.q, traj.qd, traj.u, traj.multipliers, rows=[])
    >>> bool(abs(e.residual).max() < 1e-9)
    True
    """
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    if terms is None:
        terms = robot.energy_terms(q, qd)
    n = len(t)
    mult = np.asarray(multipliers, dtype=float).reshape(n, -1)
    if len(rows) != mult.shape[1]:
        raise ValueError(f"rows names {len(rows)} multipliers, the trajectory has {mult.shape[1]}")
    toe_vel = None if toe_velocities is None else np.asarray(toe_velocities, dtype=float).reshape(n, 4, 2)
    if toe_vel is None and any(kind == "toe" for kind, _ in rows):
        toe_vel = np.asarray(robot.toe_velocities(q, qd), dtype=float).reshape(n, 4, 2)
    parts = {k: np.asarray(terms[k], dtype=float).reshape(n) for k in ("translational", "rotational", "gravity", "spring")}
    w0 = [float(w) for w in work0]
    if len(w0) not in (2, 3):
        raise ValueError(f"work0 must be (torques, constraints) or (torques, constraints, impacts) [J], got {work0!r}")
    tw = None
    if torque_table is not None:
        knots, values, qdd = torque_table
        tw = table_work(np.asarray(t, dtype=float), qd, np.asarray(qdd, dtype=float), knots, values)[None]
    books = full_model_energy_rows(np.asarray(t, dtype=float), qd[None], np.asarray(u, dtype=float).reshape(1, n, 8),
                                   mult[None], rows, terms={k: v[None] for k, v in parts.items()},
                                   toe_velocities=None if toe_vel is None else toe_vel[None],
                                   work0=np.array([w0]), torque_work=tw)
    balance: Tuple[str, ...] = ("work_torques", "work_constraints")
    if books["with_impacts"]:
        balance += ("work_impacts",)
    return EnergySeries(t=np.asarray(t, dtype=float), translational=parts["translational"],
                        rotational=parts["rotational"], gravity=parts["gravity"], spring=parts["spring"],
                        work_torques=books["work_torques"][0], work_constraints=books["work_constraints"][0],
                        work_ground=np.zeros(n), reference=float(books["reference"][0]),
                        in_balance=balance, work_impacts=books["work_impacts"][0], impacts=books["impacts"][0])


def full_model_energy_rows(t: np.ndarray, qd: np.ndarray, u: np.ndarray, multipliers: np.ndarray,
                           rows: Sequence[Tuple[str, Any]], *, terms: Mapping[str, np.ndarray],
                           toe_velocities: Optional[np.ndarray] = None, present: Optional[np.ndarray] = None,
                           work0: Optional[np.ndarray] = None,
                           torque_work: Optional[np.ndarray] = None) -> Dict[str, Any]:
    """:func:`full_model_energy`'s books of B runs on one grid: the one implementation of them.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Times [s].
    qd : ndarray, shape (B, n, 12)
        Recorded rates.
    u : ndarray, shape (B, n, 8)
        Joint torques [N m].
    multipliers : ndarray, shape (B, n, m)
        Constraint multipliers, their columns as ``rows`` names them.
    rows : sequence of tuple
        ("toe", (toe index, axis)) or ("joint", coordinate index) per column.
    terms : mapping
        ``translational``, ``rotational``, ``gravity``, ``spring`` (B, n) [J].
    toe_velocities : ndarray, shape (B, n, 4, 2), optional
        Needed where ``rows`` has toe rows.
    present : ndarray of bool, shape (B, m), optional
        Which columns each run has (the others, zero-padded, add nothing); default all.
    work0 : ndarray, shape (B, 2) or (B, 3), optional
        (torques, constraints[, impacts]) work done before ``t[0]`` [J]; default 0.
    torque_work : ndarray, shape (B, n), optional
        The torques' work from ``t[0]`` computed by the caller (:func:`table_work`) in place
        of the quadrature of u . qd.

    Returns
    -------
    dict
        ``work_torques``, ``work_constraints``, ``work_impacts``, ``total``, ``residual``
        (B, n) and ``reference`` (B,); ``impacts``, per run a tuple of (time [s], kinetic-
        energy loss [J]) at each repeated time of ``t``; ``with_impacts`` (bool) whether
        ``work_impacts`` is in the balance (a grid with repeated times, or a 3-column
        ``work0``). Row b equals :func:`full_model_energy` of run b bit for bit (``total``
        and ``residual`` as ``EnergySeries`` forms them); on a strictly increasing grid
        with a 2-column ``work0`` the books are those of the smooth phase alone.

    Raises
    ------
    ValueError
        For an unknown row kind, toe rows without ``toe_velocities``, or a ``work0`` of
        neither 2 nor 3 columns.

    Examples
    --------
    A free fall keeps its energy, as :func:`full_model_energy` books it:

    >>> from flexspine import Robot
    >>> robot = Robot.bqr3()
    >>> traj = robot.simulate(np.zeros(12), np.zeros(12), t_end=0.1, dt=1e-3)
    >>> terms = {k: v[None] for k, v in robot.energy_terms(traj.q, traj.qd).items()}
    >>> books = full_model_energy_rows(traj.t, traj.qd[None], traj.u[None], np.zeros((1, len(traj.t), 0)), [],
    ...                                terms=terms)
    >>> e = full_model_energy(robot, traj.t, traj.q, traj.qd, traj.u, traj.multipliers, rows=[])
    >>> bool(np.array_equal(books["residual"][0], e.residual)), bool(abs(e.residual).max() < 1e-9)
    (True, True)
    """
    B, n = qd.shape[0], qd.shape[1]
    power_u = dot_rows(u, qd[:, :, 4:])
    power_c = np.zeros((B, n))
    for k, (kind, where) in enumerate(rows):
        if kind == "toe":
            if toe_velocities is None:
                raise ValueError("toe rows need toe_velocities")
            term = multipliers[:, :, k] * toe_velocities[:, :, where[0], where[1]]
        elif kind == "joint":
            term = multipliers[:, :, k] * qd[:, :, int(where)]
        else:
            raise ValueError(f"unknown constraint row kind {kind!r}")
        power_c = power_c + term if present is None else np.where(present[:, k, None], power_c + term, power_c)
    w0 = np.zeros((B, 2)) if work0 is None else np.asarray(work0, dtype=float).reshape(B, -1)
    if w0.shape[1] not in (2, 3):
        raise ValueError(f"work0 must hold (torques, constraints) or (torques, constraints, impacts) per run, "
                         f"got shape {w0.shape}")
    breaks = impact_samples(t)
    stacked = np.concatenate([power_u, power_c])
    ints = cumulative_integral_rows(t, stacked) if breaks.size == 0 else piecewise_integral_rows(t, stacked, breaks)
    w_u = w0[:, 0:1] + (ints[0:B] if torque_work is None else np.asarray(torque_work, dtype=float).reshape(B, n))
    w_c = w0[:, 1:2] + ints[B:2 * B]
    trans, rot, grav, spring = (np.asarray(terms[k], dtype=float) for k in ("translational", "rotational", "gravity",
                                                                             "spring"))
    total0 = trans[:, 0] + rot[:, 0] + grav[:, 0] + spring[:, 0]
    # EnergySeries.total and .residual (kinetic + potential; total - reference - (0 + w_u + w_c [+ w_i]))
    total = (trans + rot) + (grav + spring)
    if breaks.size == 0 and w0.shape[1] == 2:
        ref = total0 - w0[:, 0] - w0[:, 1]
        residual = total - ref[:, None] - ((0.0 + w_u) + w_c)
        return {"work_torques": w_u, "work_constraints": w_c, "work_impacts": np.zeros((B, n)), "total": total,
                "residual": residual, "reference": ref, "impacts": [() for _ in range(B)], "with_impacts": False}
    w_i0 = w0[:, 2] if w0.shape[1] == 3 else np.zeros(B)
    jumps = total[:, breaks + 1] - total[:, breaks]             # (B, k): E(t_k+) - E(t_k-) at each impact
    steps = np.zeros((B, n))
    steps[:, breaks + 1] = jumps
    w_i = w_i0[:, None] + np.cumsum(steps, axis=1)
    ref = total0 - w0[:, 0] - w0[:, 1] - w_i0
    residual = total - ref[:, None] - (((0.0 + w_u) + w_c) + w_i)
    impacts = [tuple((float(t[k]), float(-jumps[b, j])) for j, k in enumerate(breaks)) for b in range(B)]
    return {"work_torques": w_u, "work_constraints": w_c, "work_impacts": w_i, "total": total, "residual": residual,
            "reference": ref, "impacts": impacts, "with_impacts": True}


#: Gauss-Legendre nodes and weights on [-1, 1], three points (exact to degree 5).
_GAUSS3 = (np.array([-math.sqrt(0.6), 0.0, math.sqrt(0.6)]), np.array([5.0, 8.0, 5.0]) / 9.0)


def table_work(t: np.ndarray, qd: np.ndarray, qdd: np.ndarray, knots: np.ndarray, values: np.ndarray) -> np.ndarray:
    """The work of joint torques given as a table linear between knots, along a recorded motion.

    W(t) = integral of u(t) . qd_joints(t) dt, with u linear between ``knots`` (the torque
    table a run interpolates) and qd on each sample interval the cubic Hermite of its two
    ends (qd and qdd there, fourth order). Each interval is cut at the knots inside it and
    every piece integrated by three-point Gauss-Legendre, exact for the linear-times-cubic
    integrand: a knot inside a step (the grid after an event is not the table's) costs no
    order, where the quadrature of the sampled power would fit one cubic across the kink.
    An interval of zero length (an impact, :func:`impact_samples`) adds nothing.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Non-decreasing sample times [s].
    qd, qdd : ndarray, shape (n, 12)
        Recorded rates and accelerations.
    knots : ndarray, shape (k,)
        Increasing table times [s].
    values : ndarray, shape (k, 8)
        Torques of joints 4..11 at the knots [N m].

    Returns
    -------
    ndarray, shape (n,)
        The work from ``t[0]`` to each sample [J].

    Raises
    ------
    ValueError
        For shapes that do not match, a decreasing ``t`` or knots that do not increase.

    Examples
    --------
    A joint turning at a constant rate under a torque ramp: W = integral of t dt.

    >>> t = np.linspace(0.0, 1.0, 4)
    >>> qd = np.zeros((4, 12)); qd[:, 4] = 1.0
    >>> w = table_work(t, qd, np.zeros((4, 12)), np.array([0.0, 0.5, 1.0]), np.outer([0.0, 0.5, 1.0], np.eye(8)[0]))
    >>> round(float(w[-1]), 12)
    0.5
    """
    t = np.asarray(t, dtype=float)
    qd = np.asarray(qd, dtype=float)
    qdd = np.asarray(qdd, dtype=float)
    knots = np.asarray(knots, dtype=float)
    values = np.asarray(values, dtype=float)
    n = t.size
    if qd.shape != (n, 12) or qdd.shape != (n, 12):
        raise ValueError(f"qd and qdd must be ({n}, 12) for t of {n} samples, got {qd.shape} and {qdd.shape}")
    if knots.ndim != 1 or values.shape != (knots.size, 8) or knots.size < 2 or np.any(np.diff(knots) <= 0.0):
        raise ValueError(f"the torque table must be increasing knots (k >= 2,) and values (k, 8), got "
                         f"{knots.shape} and {values.shape}")
    impact_samples(t)                                   # t must not decrease
    out = np.zeros(n)
    if n < 2:
        return out
    inner = knots[(knots > t[0]) & (knots < t[-1])]
    cuts = np.union1d(t, inner)
    a, b = cuts[:-1], cuts[1:]
    i = np.clip(np.searchsorted(t, a, side="right") - 1, 0, n - 2)     # the sample interval of each piece
    h = t[i + 1] - t[i]
    x, w = _GAUSS3
    tt = 0.5 * (a + b)[:, None] + 0.5 * (b - a)[:, None] * x[None, :]   # (p, 3)
    s = (tt - t[i][:, None]) / h[:, None]
    h00, h10 = 2 * s ** 3 - 3 * s ** 2 + 1, s ** 3 - 2 * s ** 2 + s
    h01, h11 = -2 * s ** 3 + 3 * s ** 2, s ** 3 - s ** 2
    v = (h00[..., None] * qd[i, None, 4:] + (h10 * h[:, None])[..., None] * qdd[i, None, 4:]
         + h01[..., None] * qd[i + 1, None, 4:] + (h11 * h[:, None])[..., None] * qdd[i + 1, None, 4:])
    u = np.stack([np.interp(tt, knots, values[:, j]) for j in range(8)], axis=-1)   # (p, 3, 8)
    piece = 0.5 * (b - a) * np.einsum("g,pgj,pgj->p", w, u, v)
    out[1:] = np.cumsum(np.bincount(i, weights=piece, minlength=n - 1))
    return out


def impact_samples(t: np.ndarray) -> np.ndarray:
    """The samples k after which a trajectory's grid repeats its time (t[k + 1] == t[k]): its impacts.

    A run that takes impacts (joint stops) records each as the state before (sample k) and
    after (k + 1) at the same time; the smooth pieces of the phase lie between them.

    Parameters
    ----------
    t : array_like, shape (n,)
        Non-decreasing times [s].

    Returns
    -------
    ndarray of int
        The indices k, increasing; empty on a strictly increasing grid.

    Raises
    ------
    ValueError
        If ``t`` decreases.

    Examples
    --------
    >>> impact_samples(np.array([0.0, 0.1, 0.2, 0.2, 0.3])).tolist()
    [2]
    """
    t = np.asarray(t, dtype=float)
    h = np.diff(t)
    if np.any(h < 0.0):
        raise ValueError("t must not decrease")
    return np.flatnonzero(h == 0.0)


def piecewise_integral_rows(t: np.ndarray, y: np.ndarray, breaks: np.ndarray) -> np.ndarray:
    """Cumulative integral of each row of ``y``, piece by piece between repeated times.

    Each piece (the samples between two impacts, :func:`impact_samples`) is integrated on
    its own samples (:func:`~flexspine.numerics.integrals.cumulative_integral_rows`, fourth
    order), the running integral carried across the impact (whose duration is zero): no
    quadrature spans a jump of the integrand.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Non-decreasing times [s].
    y : ndarray, shape (r, n)
        Samples, one quantity per row.
    breaks : ndarray of int
        The samples k with t[k + 1] == t[k].

    Returns
    -------
    ndarray, shape (r, n)
        The integral from ``t[0]`` to each sample; equal at the two samples of an impact.

    Examples
    --------
    A power that jumps at t = 0.5 integrates exactly on each side (cubics are exact):

    >>> t = np.concatenate([np.linspace(0.0, 0.5, 6), np.linspace(0.5, 1.0, 6)])
    >>> y = np.where(np.arange(12) < 6, t ** 2, 1.0 + t)[None]
    >>> out = piecewise_integral_rows(t, y, impact_samples(t))
    >>> round(float(out[0, -1]), 12) == round(0.5 ** 3 / 3 + 0.5 + (1.0 - 0.25) / 2, 12)
    True
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    out = np.zeros(y.shape)
    starts = np.concatenate([[0], np.asarray(breaks, dtype=int) + 1])
    ends = np.concatenate([np.asarray(breaks, dtype=int) + 1, [len(t)]])
    carry = np.zeros(y.shape[0])
    for a, b in zip(starts, ends):
        out[:, a:b] = carry[:, None] + cumulative_integral_rows(t[a:b], y[:, a:b])
        carry = out[:, b - 1]
    return out


def point_mass_energy(t: np.ndarray, com: np.ndarray, com_vel: np.ndarray, force: np.ndarray, *, m0: float,
                      g: float, rotational: np.ndarray, moment_power: np.ndarray, spring: np.ndarray,
                      work_torques: np.ndarray, work0: float = 0.0,
                      reference: Optional[float] = None) -> EnergySeries:
    """Energy of the paper's trunk model: point mass m0 at the trunk CoM plus rotation.

    The trunk model is driven by the ground force, whose work ``work_ground`` = integral of
    (lambda . v_c + M omega) closes the balance for the rigid trunk.

    Parameters
    ----------
    t : array_like, shape (n,)
        Times [s].
    com, com_vel, force : array_like, shape (n, 2)
        Trunk CoM [m], its velocity [m/s] and the ground force [N].
    m0 : float
        Trunk mass [kg].
    g : float
        Gravity [m/s^2].
    rotational : array_like, shape (n,)
        The rotational kinetic energy the model implies [J].
    moment_power : array_like, shape (n,)
        The power of the moment driving that rotation, M omega [W].
    spring : array_like, shape (n,)
        k_s phi_s^2 / 2 [J].
    work_torques : array_like, shape (n,)
        The joint torques' work along the planned leg motion [J] (information only).
    work0 : float, default 0
        The ground work done before ``t[0]`` [J].
    reference : float, optional
        The energy the balance starts from (default: E(t[0]) - work0) [J].

    Returns
    -------
    EnergySeries
        Balanced by ``work_ground``.

    Examples
    --------
    A constant force F on a mass at rest does work F x = F^2 t^2 / (2 m):

    >>> t = np.linspace(0.0, 1.0, 11)
    >>> com = np.column_stack([t**2 / 2, np.zeros(11)]); vel = np.column_stack([t, np.zeros(11)])
    >>> e = point_mass_energy(t, com, vel, np.tile([1.0, 0.0], (11, 1)), m0=1.0, g=9.81,
    ...                       rotational=np.zeros(11), moment_power=np.zeros(11), spring=np.zeros(11),
    ...                       work_torques=np.zeros(11))
    >>> round(float(e.work_ground[-1]), 12), round(float(abs(e.residual).max()), 12)
    (0.5, 0.0)
    """
    t = np.asarray(t, dtype=float)
    rot = np.asarray(rotational, dtype=float)
    spr = np.asarray(spring, dtype=float)
    rows = point_mass_energy_rows(t, np.asarray(com, dtype=float)[None], np.asarray(com_vel, dtype=float)[None],
                                  np.asarray(force, dtype=float)[None], m0=m0, g=g, rotational=rot[None],
                                  moment_power=np.asarray(moment_power, dtype=float)[None], spring=spr[None],
                                  work0=np.array([float(work0)]),
                                  reference=None if reference is None else np.array([float(reference)]))
    return EnergySeries(t=t, translational=rows["translational"][0], rotational=rot, gravity=rows["gravity"][0],
                        spring=spr,
                        work_torques=np.asarray(work_torques, dtype=float), work_constraints=np.zeros(len(t)),
                        work_ground=rows["work_ground"][0], reference=float(rows["reference"][0]),
                        in_balance=("work_ground",))


def dot_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``einsum("ij,ij->i")`` over the last axis of stacks of any shape.

    The stacks are flattened to two contiguous (N, m) operands, the layout of a single
    series, so that einsum sums in the same order: each row equals the 2-D call bit for bit.

    Parameters
    ----------
    a, b : ndarray, shape (..., m)
        The stacks (broadcastable to one shape).

    Returns
    -------
    ndarray, shape (...)
        The dot product of each row.

    Examples
    --------
    >>> a = np.arange(12.0).reshape(2, 3, 2)
    >>> bool(np.array_equal(dot_rows(a, a)[1], np.einsum("ij,ij->i", a[1], a[1])))
    True
    """
    m = a.shape[-1]
    shape = np.broadcast_shapes(a.shape, b.shape)
    a2 = np.ascontiguousarray(np.broadcast_to(a, shape)).reshape(-1, m)
    b2 = np.ascontiguousarray(np.broadcast_to(b, shape)).reshape(-1, m)
    return np.einsum("ij,ij->i", a2, b2).reshape(shape[:-1])


def point_mass_energy_rows(t: np.ndarray, com: np.ndarray, com_vel: np.ndarray, force: np.ndarray, *, m0: float,
                           g: float, rotational: np.ndarray, moment_power: np.ndarray, spring: np.ndarray,
                           work0: np.ndarray, reference: Optional[np.ndarray] = None) -> Dict[str, np.ndarray]:
    """:func:`point_mass_energy` of F series on one grid: the one implementation of its books.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Times [s].
    com, com_vel, force : ndarray, shape (F, n, 2)
        As for :func:`point_mass_energy`, one series per row.
    m0, g : float
        Trunk mass [kg], gravity [m/s^2].
    rotational, moment_power, spring : ndarray, broadcastable to (F, n)
        [J], [W], [J].
    work0 : ndarray, shape (F,)
        The ground work done before ``t[0]`` [J].
    reference : ndarray, shape (F,), optional
        The energies the balances start from (default: E(t[0]) - work0) [J].

    Returns
    -------
    dict of str to ndarray
        ``translational``, ``rotational``, ``gravity``, ``spring``, ``work_ground``, ``total``,
        ``residual`` (F, n) and ``reference`` (F,); row f equals :func:`point_mass_energy` of
        series f bit for bit (``total`` and ``residual`` as ``EnergySeries`` forms them).

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 11)
    >>> com = np.column_stack([t**2 / 2, np.zeros(11)]); vel = np.column_stack([t, np.zeros(11)])
    >>> z = np.zeros((2, 11))
    >>> e = point_mass_energy_rows(t, np.stack([com, 2 * com]), np.stack([vel, 2 * vel]),
    ...                            np.array([1.0, 2.0])[:, None, None] * [1.0, 0.0], m0=1.0, g=9.81,
    ...                            rotational=z, moment_power=z, spring=z, work0=np.zeros(2))
    >>> [round(float(w), 12) for w in e["work_ground"][:, -1]], round(float(np.abs(e["residual"]).max()), 12)
    ([0.5, 2.0], 0.0)
    """
    v = com_vel
    F, n = com.shape[0], com.shape[1]
    trans = 0.5 * m0 * dot_rows(v, v)
    grav = m0 * g * com[:, :, 1]
    power = dot_rows(force, v) + np.asarray(moment_power, dtype=float)
    w_g = np.asarray(work0, dtype=float)[:, None] + cumulative_integral_rows(t, power)
    rot = np.broadcast_to(np.asarray(rotational, dtype=float), (F, n))
    spr = np.broadcast_to(np.asarray(spring, dtype=float), (F, n))
    total0 = trans[:, 0] + rot[:, 0] + grav[:, 0] + spr[:, 0]
    ref = total0 - work0 if reference is None else np.asarray(reference, dtype=float)
    # EnergySeries.total and .residual (kinetic + potential; total - reference - (0 + work_ground))
    total = (trans + rot) + (grav + spr)
    residual = total - ref[:, None] - (0.0 + w_g)
    return {"translational": trans, "rotational": rot, "gravity": grav, "spring": spr, "work_ground": w_g,
            "total": total, "residual": residual, "reference": ref}
