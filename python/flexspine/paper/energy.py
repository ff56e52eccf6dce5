"""Energy over time, for the paper's trunk model and the full 12-DOF model.

Terms (all [J], arrays of shape (n,) on the phase's time grid ``t``):

* ``translational`` kinetic energy sum 1/2 m v^2, ``rotational`` sum 1/2 J omega^2,
* ``gravity`` sum m g y, ``spring`` k_s phi_S^2 / 2,
* ``work_torques`` = integral of u . qd_joints dt (the joint torques' work),
* ``work_constraints`` = integral of the constraint forces' power, sum_k mu_k (A_k qd)
  (held toes and locked joints do none; a prescribed spine does; the plastic impact at
  lift-off is booked here as the negative work -Delta T),
* ``work_ground`` = the ground force's work on the paper's trunk model (its CoM moves,
  the toe does not); 0 in the full model, whose toes are held.

Balance (checked by the tests): ``total - reference - sum(works in in_balance) = residual``,
with ``in_balance = ("work_torques", "work_constraints")`` for the full model (eq. 8:
dE/dt = qd . (B u + sum A_k^T mu_k)) and ``("work_ground",)`` for the paper's trunk model
(point mass m0 with the rigid body's rotation: dE/dt = lambda . v_c + M omega).  The paper's
flexible synthesis (eq. 24-26) does not close that balance: its residual is the energy of
the momentum eq. 26 adds without an impulse, and is reported as such.

Integrals are cumulative and fourth-order accurate (a cubic through four neighbouring
samples per interval; non-uniform grids allowed), so the balance residual measures the
simulation, not the quadrature (:func:`flexspine.numerics.integrals.cumulative_integral`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple

import numpy as np

from ..numerics.integrals import cumulative_integral_rows

__all__ = ["EnergySeries", "full_model_energy", "point_mass_energy", "point_mass_energy_rows", "full_model_energy_rows", "dot_rows"]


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
            ``W_torques``, ``W_constraints``, ``W_ground``, ``E_residual``, each (n,).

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
            "W_ground": self.work_ground, "E_residual": self.residual,
        }


def full_model_energy(robot: Any, t: np.ndarray, q: np.ndarray, qd: np.ndarray, u: np.ndarray,
                      multipliers: np.ndarray, rows: Sequence[Tuple[str, Any]],
                      work0: Tuple[float, float] = (0.0, 0.0), terms: Optional[dict] = None,
                      toe_velocities: Optional[np.ndarray] = None) -> EnergySeries:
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
        (work of torques, work of constraints) already done at ``t[0]`` [J].
    terms : dict, optional
        ``robot.energy_terms(q, qd)`` if the caller has it.
    toe_velocities : array_like, shape (n, 4, 2), optional
        If the caller has them.

    Returns
    -------
    EnergySeries
        Balanced by ``work_torques`` and ``work_constraints``.

    Raises
    ------
    ValueError
        If ``rows`` does not name every multiplier, or names an unknown kind.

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
    books = full_model_energy_rows(np.asarray(t, dtype=float), qd[None], np.asarray(u, dtype=float).reshape(1, n, 8),
                                   mult[None], rows, terms={k: v[None] for k, v in parts.items()},
                                   toe_velocities=None if toe_vel is None else toe_vel[None],
                                   work0=np.array([[float(work0[0]), float(work0[1])]]))
    return EnergySeries(t=np.asarray(t, dtype=float), translational=parts["translational"],
                        rotational=parts["rotational"], gravity=parts["gravity"], spring=parts["spring"],
                        work_torques=books["work_torques"][0], work_constraints=books["work_constraints"][0],
                        work_ground=np.zeros(n), reference=float(books["reference"][0]),
                        in_balance=("work_torques", "work_constraints"))


def full_model_energy_rows(t: np.ndarray, qd: np.ndarray, u: np.ndarray, multipliers: np.ndarray,
                           rows: Sequence[Tuple[str, Any]], *, terms: Mapping[str, np.ndarray],
                           toe_velocities: Optional[np.ndarray] = None, present: Optional[np.ndarray] = None,
                           work0: Optional[np.ndarray] = None) -> Dict[str, np.ndarray]:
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
    work0 : ndarray, shape (B, 2), optional
        (torques, constraints) work done before ``t[0]`` [J]; default 0.

    Returns
    -------
    dict of str to ndarray
        ``work_torques``, ``work_constraints``, ``total``, ``residual`` (B, n) and
        ``reference`` (B,); row b equals :func:`full_model_energy` of run b bit for bit
        (``total`` and ``residual`` as ``EnergySeries`` forms them).

    Raises
    ------
    ValueError
        For an unknown row kind, or toe rows without ``toe_velocities``.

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
    w0 = np.zeros((B, 2)) if work0 is None else np.asarray(work0, dtype=float)
    ints = cumulative_integral_rows(t, np.concatenate([power_u, power_c]))
    w_u = w0[:, 0:1] + ints[0:B]
    w_c = w0[:, 1:2] + ints[B:2 * B]
    trans, rot, grav, spring = (np.asarray(terms[k], dtype=float) for k in ("translational", "rotational", "gravity",
                                                                             "spring"))
    total0 = trans[:, 0] + rot[:, 0] + grav[:, 0] + spring[:, 0]
    ref = total0 - w0[:, 0] - w0[:, 1]
    # EnergySeries.total and .residual (kinetic + potential; total - reference - (0 + w_u + w_c))
    total = (trans + rot) + (grav + spring)
    residual = total - ref[:, None] - ((0.0 + w_u) + w_c)
    return {"work_torques": w_u, "work_constraints": w_c, "total": total, "residual": residual, "reference": ref}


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
