"""Constraints of the constrained forward dynamics (docs/model.md section 5).

Each constraint is a set of rows ``Phi(q, t) = 0`` solved together with the equations
of motion ``M qdd + C + G = B u + sum A_k^T mu_k`` as one KKT system:

====================  ====  ==============================  =======================================
constraint            rows  Phi                              multiplier mu
====================  ====  ==============================  =======================================
``ToeContact``        2     toe position - ground point      ground force on the toe (lambda_x, lambda_y)
``JointLock``         1     q_k - angle                      the torque that holds the joint
``JointTrajectory``   1     q_k - theta(t)                   the actuator torque the path needs
                                                             (beyond the spring, which is in G)
====================  ====  ==============================  =======================================

Joints are named by coordinate name (``"phi_S"``, ``"a_hFL"``, ...) or index 0..11; toes
by ``"FL"``, ``"FR"``, ``"BL"``, ``"BR"`` or index 0..3.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence, Tuple, Union

import numpy as np
from numpy.typing import ArrayLike

from ._validate import InputTypeError, as_array, as_finite

#: The generalised coordinates' names in the order of q (docs/model.md section 2).
COORDINATE_NAMES: Tuple[str, ...] = (
    "x_hB", "y_hB", "phi_B", "phi_S", "a_hFL", "a_kFL", "a_hFR", "a_kFR",
    "a_hBL", "a_kBL", "a_hBR", "a_kBR",
)
#: Toe names in the order of every toe array.
TOE_NAMES: Tuple[str, ...] = ("FL", "FR", "BL", "BR")

Joint = Union[str, int]
Toe = Union[str, int]


def coordinate_index(joint: Joint) -> int:
    """Index 0..11 of a coordinate given by name or index.

    Parameters
    ----------
    joint : str or int
        A name of ``COORDINATE_NAMES`` or an index 0..11.

    Returns
    -------
    int

    Raises
    ------
    ValueError
        On an unknown name or an index out of range.

    Examples
    --------
    >>> coordinate_index("phi_S"), coordinate_index(7)
    (3, 7)
    """
    return _index(joint, COORDINATE_NAMES, f"joint {joint!r} is not a coordinate name",
                  f"joint must be a coordinate name or an index in 0..11, got {joint!r}")


#: Indices of the joints (the spine and the leg joints): the coordinates a JointLock holds.
JOINT_INDICES = range(3, 12)


def joint_index(joint: Joint, name: str = "joint") -> int:
    """Index 3..11 of a joint (the spine or a leg joint) given by name or index.

    Parameters
    ----------
    joint : str or int
        ``phi_S``, ``a_hFL`` ... ``a_kBR``, or an index 3..11.
    name : str, default "joint"
        The argument's name, for the message.

    Returns
    -------
    int

    Raises
    ------
    ValueError
        On an unknown name, an index out of range or a base coordinate (0..2).

    Examples
    --------
    >>> joint_index("phi_S"), joint_index(11)
    (3, 11)
    """
    k = _index(joint, COORDINATE_NAMES, f"{name} {joint!r} is not a coordinate name",
               f"{name} must be a joint, coordinate 3..11 (phi_S, a_hFL, ..., a_kBR), got {joint!r}")
    if k not in JOINT_INDICES:
        raise ValueError(f"{name} must be a joint, coordinate 3..11 (phi_S, a_hFL, ..., a_kBR), got {joint!r}: "
                         f"the base coordinates x_hB, y_hB, phi_B (0..2) are not joints")
    return k


def toe_index(toe: Toe) -> int:
    """Index 0..3 of a toe given by name (FL, FR, BL, BR) or index.

    Parameters
    ----------
    toe : str or int
        A name of ``TOE_NAMES`` or an index 0..3.

    Returns
    -------
    int

    Raises
    ------
    ValueError
        On an unknown name or an index out of range.

    Examples
    --------
    >>> toe_index("BL"), toe_index(1)
    (2, 1)
    """
    return _index(toe, TOE_NAMES, f"toe {toe!r} is not a toe name",
                  f"toe must be one of {TOE_NAMES} or an index in 0..3, got {toe!r}")


def _index(value, names, unknown: str, bad: str) -> int:
    """Index of ``value`` in ``names`` (a name, or an index into them); ``ValueError`` with
    ``unknown`` (plus the names) for an unknown name, ``bad`` for anything else."""
    if isinstance(value, str):
        if value not in names:
            raise ValueError(f"{unknown}; expected one of {names}")
        return names.index(value)
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool) and 0 <= int(value) < len(names):
        return int(value)
    raise ValueError(bad)


@dataclass(frozen=True)
class ToeContact:
    """Toe ``toe`` held at the ground point ``point`` (2 rows; multipliers = ground force).

    Attributes
    ----------
    toe : str or int
        FL, FR, BL, BR or 0..3.
    point : tuple of float
        The ground point (x, y) [m]. Required: there is no default point, and a state
        used with the constraint must have the toe there (to the simulation's
        ``constraint_tol``), e.g. ``ToeContact("BL", robot.toe_positions(q)[2])``.

    Examples
    --------
    >>> ToeContact("BL", (0.155, 0.0)).spec()
    ('toe', 2, 0.155, 0.0)
    """

    toe: Toe
    point: Tuple[float, float]

    rows = 2

    def spec(self) -> tuple:
        """The row description the extension takes (validated).

        Returns
        -------
        tuple
            The kind, the toe or coordinate index and the numbers.

        Raises
        ------
        ValueError
            On an unknown toe or joint, or a non-finite number.

        Examples
        --------
        >>> JointLock("phi_S", 0.0).spec()
        ('lock', 3, 0.0)
        """
        p = as_array("point", self.point)
        if p.shape != (2,):
            raise ValueError(f"ToeContact point must have shape (2,), got {p.shape}")
        return ("toe", toe_index(self.toe), as_finite("point[0]", p[0]), as_finite("point[1]", p[1]))


@dataclass(frozen=True)
class JointLock:
    """Coordinate ``joint`` locked at ``angle`` (1 row; multiplier = holding torque).

    Checked on construction (``ValueError`` naming the argument): only joints can be
    locked, the spine and the leg joints, coordinates 3..11 (``phi_S``, ``a_hFL`` ...
    ``a_kBR``); the base coordinates x_hB, y_hB, phi_B (0..2) are not joints.

    Attributes
    ----------
    joint : str or int
        A joint's coordinate name or index, 3..11 (the spine and the leg joints).
    angle : float
        The locked angle [rad], finite.

    Examples
    --------
    >>> JointLock("a_hFL", 3.49).spec()
    ('lock', 4, 3.49)
    >>> JointLock("x_hB", 0.0)
    Traceback (most recent call last):
    ...
    ValueError: JointLock joint must be a joint, coordinate 3..11 (phi_S, a_hFL, ..., a_kBR), got 'x_hB': the base coordinates x_hB, y_hB, phi_B (0..2) are not joints
    """

    joint: Joint
    angle: float

    rows = 1

    def __post_init__(self) -> None:
        joint_index(self.joint, "JointLock joint")
        as_finite("JointLock angle", self.angle)

    def spec(self) -> tuple:
        """The row description the extension takes (validated).

        Returns
        -------
        tuple
            The kind, the toe or coordinate index and the numbers.

        Raises
        ------
        ValueError
            On an unknown toe or joint, or a non-finite number.

        Examples
        --------
        >>> JointLock("phi_S", 0.0).spec()
        ('lock', 3, 0.0)
        """
        return ("lock", joint_index(self.joint, "JointLock joint"), as_finite("angle", self.angle))


@dataclass(frozen=True)
class JointTrajectory:
    """Coordinate ``joint`` following a prescribed trajectory (1 row).

    The multiplier is the actuator torque the trajectory needs beyond the passive terms.
    Build with :meth:`harmonic` (``offset + amplitude cos(omega t + phase)``; the paper's
    eq. 22 is ``harmonic("phi_S", offset=0, amplitude=phi_s0, omega=pi / T_TO)``) or
    :meth:`table` (cubic Hermite through given angles and rates).

    Attributes
    ----------
    joint : str or int
        A coordinate name or index.
    kind : str
        ``"harmonic"`` or ``"table"``.
    params : tuple
        The trajectory's numbers (see the two constructors).

    Examples
    --------
    >>> traj = JointTrajectory.harmonic("phi_S", amplitude=-0.3, omega=np.pi / 0.2)
    >>> traj.kind, traj.params
    ('harmonic', (0.0, -0.3, 15.707963267948966, 0.0))
    """

    joint: Joint
    kind: str
    params: tuple = field(default=())

    rows = 1

    @classmethod
    def harmonic(cls, joint: Joint, *, offset: float = 0.0, amplitude: float, omega: float, phase: float = 0.0) -> "JointTrajectory":
        """A harmonic path ``angle(t) = offset + amplitude cos(omega t + phase)``.

        Parameters
        ----------
        joint : str or int
            A coordinate name or index.
        offset, amplitude : float
            [rad] (offset default 0).
        omega : float
            Angular frequency [rad/s].
        phase : float, default 0
            [rad].

        Returns
        -------
        JointTrajectory

        Raises
        ------
        ValueError
            If a number is not finite.

        Examples
        --------
        >>> traj = JointTrajectory.harmonic("phi_S", amplitude=-0.5, omega=np.pi)
        >>> [round(float(v), 6) for v in traj.evaluate(0.0)]          # angle, rate, acceleration
        [-0.5, 0.0, 4.934802]
        """
        vals = tuple(as_finite(n, v) for n, v in (("offset", offset), ("amplitude", amplitude), ("omega", omega), ("phase", phase)))
        return cls(joint, "harmonic", vals)

    @classmethod
    def table(cls, joint: Joint, t: ArrayLike, angle: ArrayLike, rate: ArrayLike) -> "JointTrajectory":
        """A path through tabulated angles and rates (cubic Hermite between the samples).

        Parameters
        ----------
        joint : str or int
            A coordinate name or index.
        t : array_like, shape (K,)
            Increasing sample times [s].
        angle : array_like, shape (K,)
            Angles at the samples [rad].
        rate : array_like, shape (K,)
            Rates at the samples [rad/s].

        Returns
        -------
        JointTrajectory

        Raises
        ------
        ValueError
            If an array is not 1-D or not finite.

        Examples
        --------
        >>> traj = JointTrajectory.table("phi_S", [0.0, 0.1], [0.0, 0.2], [0.0, 0.0])
        >>> traj.kind, traj.spec()[1]
        ('table', 3)
        """
        arrs = tuple(as_array(n, v) for n, v in (("t", t), ("angle", angle), ("rate", rate)))
        for n, a in zip(("t", "angle", "rate"), arrs):
            if a.ndim != 1:
                raise ValueError(f"JointTrajectory.table {n} must be 1-D, got shape {a.shape}")
        return cls(joint, "table", arrs)

    def evaluate(self, t):
        """Angle, rate and acceleration at time(s) ``t`` (harmonic paths only).

        Parameters
        ----------
        t : float or array_like
            Time(s) [s].

        Returns
        -------
        angle, rate, acceleration : float or ndarray
            [rad], [rad/s], [rad/s^2], of the shape of ``t``.

        Raises
        ------
        NotImplementedError
            For a table path.

        Examples
        --------
        >>> traj = JointTrajectory.harmonic("phi_S", amplitude=0.2, omega=np.pi)
        >>> angle, rate, acc = traj.evaluate(np.array([0.0, 0.5]))
        >>> angle.round(6).tolist(), rate.round(6).tolist()
        ([0.2, 0.0], [-0.0, -0.628319])
        """
        if self.kind != "harmonic":
            raise NotImplementedError("evaluate() is provided for harmonic trajectories")
        off, amp, om, ph = self.params
        t = np.asarray(t, dtype=float)
        c, s = np.cos(om * t + ph), np.sin(om * t + ph)
        return off + amp * c, -amp * om * s, -amp * om * om * c

    def spec(self) -> tuple:
        """The row description the extension takes (validated).

        Returns
        -------
        tuple
            The kind, the toe or coordinate index and the numbers.

        Raises
        ------
        ValueError
            On an unknown toe or joint, or a non-finite number.

        Examples
        --------
        >>> JointLock("phi_S", 0.0).spec()
        ('lock', 3, 0.0)
        """
        dof = coordinate_index(self.joint)
        if self.kind == "harmonic":
            return ("harmonic", dof, *self.params)
        if self.kind == "table":
            return ("table", dof, *self.params)
        raise ValueError(f"unknown JointTrajectory kind {self.kind!r}")



#: Contact modes of a :class:`FrictionContact` toe, in the order of their codes 0..3.
CONTACT_MODES: Tuple[str, ...] = ("free", "stick", "slip+", "slip-")


@dataclass(frozen=True)
class FrictionContact:
    """Toes in unilateral contact with Coulomb friction on the ground y = 0 (docs/contact.md).

    Not a row of the constraint set: given to :meth:`flexspine.Robot.simulate` as
    ``contact=``. Each toe of ``toes`` is free, sticking, slipping forward (``"slip+"``)
    or backward (``"slip-"``), as the complementarity conditions choose: lambda_y >= 0,
    ``abs(lambda_x) <= mu lambda_y``, a slipping toe's friction ``-s mu lambda_y`` against
    its sliding direction s; touch-downs are frictional plastic impacts. The bilateral
    :class:`ToeContact` stays the model of a toe pinned to the ground.

    Checked on construction (``ValueError`` naming the argument).

    Attributes
    ----------
    toes : sequence of str or int
        The toes in contact with the ground (names FL, FR, BL, BR or indices 0..3), at
        least one, each once.
    mu : float
        Coulomb friction coefficient, finite and >= 0.
    max_events : int, default 1000
        Most contact mode changes of one run; more raise :class:`flexspine.ContactError`
        (chattering contacts).

    Examples
    --------
    >>> FrictionContact(("BL", "BR"), mu=0.8)
    FrictionContact(toes=('BL', 'BR'), mu=0.8, max_events=1000)
    >>> FrictionContact(("BL",), mu=-0.1)
    Traceback (most recent call last):
    ...
    ValueError: FrictionContact mu must be finite and >= 0, got -0.1
    """

    toes: Tuple[Toe, ...]
    mu: float
    max_events: int = 1000

    def __post_init__(self) -> None:
        toes = self.toes
        if isinstance(toes, (str, int, np.integer)):
            toes = (toes,)
        if toes is None or not hasattr(toes, "__iter__"):
            raise ValueError(f"FrictionContact toes must be a sequence of toes (FL, FR, BL, BR), got {toes!r}")
        names = []
        for t in toes:
            try:
                names.append(TOE_NAMES[toe_index(t)])
            except ValueError as err:
                raise ValueError(f"FrictionContact toes: {err}") from None
        if not names:
            raise ValueError("FrictionContact toes must name at least one toe (FL, FR, BL, BR)")
        if len(set(names)) != len(names):
            raise ValueError(f"FrictionContact toes: a toe is given twice in {tuple(names)}")
        object.__setattr__(self, "toes", tuple(names))
        mu = self.mu
        if isinstance(mu, (bool, np.bool_)) or not isinstance(mu, (int, float, np.integer, np.floating)):
            raise ValueError(f"FrictionContact mu must be a real number >= 0, got {mu!r}")
        if not (np.isfinite(mu) and mu >= 0.0):
            raise ValueError(f"FrictionContact mu must be finite and >= 0, got {mu!r}")
        object.__setattr__(self, "mu", float(mu))
        me = self.max_events
        if isinstance(me, (bool, np.bool_)) or not isinstance(me, (int, np.integer)) or me < 0:
            raise ValueError(f"FrictionContact max_events must be an integer >= 0, got {me!r}")

    @property
    def toe_indices(self) -> Tuple[int, ...]:
        """The toes as indices 0..3."""
        return tuple(TOE_NAMES.index(t) for t in self.toes)

    def modes(self, robot, q, qd, u=None, constraints: Sequence["Constraint"] = (), current=None,
              points=None, t: float = 0.0):
        """The contact modes at one state, chosen by the complementarity conditions.

        Every combination of candidate modes of the toes at the ground is solved (the KKT
        system with ``constraints`` and the contact rows) and checked; exactly one
        consistent motion must remain (docs/contact.md).

        Parameters
        ----------
        robot : flexspine.Robot
            The robot.
        q, qd : array_like, shape (12,)
            The state [m, rad; m/s, rad/s].
        u : array_like, shape (8,), optional
            Joint torques (default 0).
        constraints : sequence of Constraint, default ()
            Rows held besides the contact (locks, paths, other toes held bilaterally).
        current : sequence of 4 str, optional
            The toes' present modes (default all free: a toe at the ground is enumerated).
        points : sequence of 4 float, optional
            Ground points x [m] of the toes in ``current`` "stick".
        t : float, default 0
            Time [s] (of the paths among ``constraints``).

        Returns
        -------
        (tuple of str, ndarray (4, 2), ndarray (12,))
            The modes of FL, FR, BL, BR, the ground force on each toe [N], qdd.

        Raises
        ------
        flexspine.ContactError
            No consistent combination (Painleve's inconsistency) or several (ambiguity).

        Examples
        --------
        >>> import flexspine
        >>> robot = flexspine.Robot.bqr3()
        >>> q = np.array([0, .5, 0, 0, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8])
        >>> q[1] -= robot.toe_positions(q)[2, 1]          # back toes on the ground
        >>> modes, force, qdd = FrictionContact(("BL", "BR"), 3.0).modes(robot, q, np.zeros(12))
        >>> modes, bool(force[2, 1] > 0)                  # held: |lambda_x| = 1.27 lambda_y
        (('free', 'free', 'stick', 'stick'), True)
        >>> FrictionContact(("BL", "BR"), 1.0).modes(robot, q, np.zeros(12))[0]   # mu = 1: they slide back
        ('free', 'free', 'slip-', 'slip-')
        """
        from . import _core

        uu = np.zeros(8) if u is None else as_array("u", u)
        out = _core.contact_modes(robot._model, list(as_array("q", q)), list(as_array("qd", qd)), list(uu),
                                  specs(constraints), list(self.toe_indices), self.mu,
                                  None if current is None else list(current),
                                  None if points is None else [float(p) for p in points], as_finite("t", t))
        modes, force, qdd = out
        return tuple(modes), np.asarray(force), np.asarray(qdd)

    def impact(self, robot, q, qd, constraints: Sequence["Constraint"] = (), current=None, t: float = 0.0):
        """The frictional plastic impact of the toes at the ground (docs/contact.md).

        The toes at the ground (in a contact mode of ``current``, or free at height <=
        1e-6 m) receive impulses that end their approach: stick (at rest after, the
        impulse inside the friction cone), or slide (no normal velocity after, the
        tangential impulse ``-s mu`` times the normal one, s the sliding direction,
        unchanged through the impact), or none (a toe that leaves). Exactly one
        consistent combination must exist; the kinetic energy never grows.

        Parameters
        ----------
        robot : flexspine.Robot
            The robot.
        q, qd : array_like, shape (12,)
            The state just before the impact.
        constraints : sequence of Constraint, default ()
            Rows held through the impact (locks, paths, bilateral toes).
        current : sequence of 4 str, optional
            The toes' modes before the impact (default all free).
        t : float, default 0
            Time [s] (of the paths among ``constraints``).

        Returns
        -------
        (ndarray (12,), tuple of str, ndarray (4, 2), float)
            qd after, each toe's mode during the impact, the impulses [N s], the kinetic
            energy lost [J] (>= 0).

        Raises
        ------
        flexspine.ContactError
            No consistent frictional impact, or several.

        Examples
        --------
        >>> import flexspine
        >>> robot = flexspine.Robot.bqr3()
        >>> q = np.array([0, .5, 0, 0, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8])
        >>> q[1] -= robot.toe_positions(q)[2, 1]
        >>> qd = np.zeros(12); qd[0], qd[1] = 1.0, -1.0        # landing, moving forward
        >>> qd_plus, modes, impulse, loss = FrictionContact(("BL", "BR"), 0.2).impact(robot, q, qd)
        >>> modes[2:], bool(loss > 0), bool(abs(robot.toe_velocities(q, qd_plus)[2, 1]) < 1e-12)
        (('slip+', 'slip+'), True, True)
        """
        from . import _core

        out = _core.friction_impact(robot._model, list(as_array("q", q)), list(as_array("qd", qd)),
                                    specs(constraints), list(self.toe_indices), self.mu,
                                    None if current is None else list(current), as_finite("t", t))
        qd_plus, modes, imp, loss = out
        return np.asarray(qd_plus), tuple(modes), np.asarray(imp), float(loss)


Constraint = Union[ToeContact, JointLock, JointTrajectory]


def as_constraint_list(constraints: Sequence[Constraint], name: str = "constraints") -> list:
    """The constraints of a sequence as a list, refusing what is not a sequence of them.

    Parameters
    ----------
    constraints : sequence of Constraint
        ToeContact, JointLock and JointTrajectory rows (``()`` for none).
    name : str, default "constraints"
        The argument's name, for the message.

    Returns
    -------
    list of Constraint

    Raises
    ------
    TypeError
        (``InputTypeError``, also a ``ValueError``) for None, a single constraint, a string,
        a number or a dict.

    Examples
    --------
    >>> as_constraint_list((JointLock("phi_S", 0.0),))
    [JointLock(joint='phi_S', angle=0.0)]
    >>> as_constraint_list(JointLock("phi_S", 0.0))
    Traceback (most recent call last):
    ...
    flexspine._validate.InputTypeError: constraints must be a sequence of constraints; wrap a single constraint in a list: [JointLock(...)]
    """
    if isinstance(constraints, (ToeContact, JointLock, JointTrajectory)):
        raise InputTypeError(f"{name} must be a sequence of constraints; wrap a single constraint in a list: "
                             f"[{type(constraints).__name__}(...)]")
    if constraints is None or isinstance(constraints, (str, bytes, dict)) or not hasattr(constraints, "__iter__"):
        raise InputTypeError(f"{name} must be a sequence of ToeContact / JointLock / JointTrajectory "
                             f"(() for none), got {type(constraints).__name__}")
    return list(constraints)


def specs(constraints: Sequence[Constraint]) -> list:
    """The row descriptions the extension takes, validating each constraint.

    Parameters
    ----------
    constraints : sequence of Constraint
        ToeContact, JointLock and JointTrajectory rows (``()`` for none).

    Returns
    -------
    list of tuple

    Raises
    ------
    TypeError
        (``InputTypeError``, also a ``ValueError``) if ``constraints`` is not a sequence
        (None, a single constraint) or an entry is not a constraint (its index named).
    ValueError
        For a bad entry.

    Examples
    --------
    >>> specs([ToeContact("BR", (0.2, 0.0)), JointLock("phi_S", 0.0)])
    [('toe', 3, 0.2, 0.0), ('lock', 3, 0.0)]
    """
    out = []
    for k, c in enumerate(as_constraint_list(constraints)):
        if not isinstance(c, (ToeContact, JointLock, JointTrajectory)):
            raise InputTypeError(f"constraints[{k}] must be a ToeContact, JointLock or JointTrajectory, got {type(c).__name__}")
        out.append(c.spec())
    return out


def toe_rows(constraints: Sequence[Constraint]) -> dict:
    """Map toe index -> first multiplier row of its ToeContact.

    Parameters
    ----------
    constraints : sequence of Constraint
        The constraint set, in the order given to the solver.

    Returns
    -------
    dict of int to int

    Examples
    --------
    >>> toe_rows([JointLock("phi_S", 0.0), ToeContact("BL", (0.1, 0.0)), ToeContact("BR", (0.1, 0.0))])
    {2: 1, 3: 3}
    """
    rows, r = {}, 0
    for c in constraints:
        if isinstance(c, ToeContact):
            rows[toe_index(c.toe)] = r
        r += c.rows
    return rows
