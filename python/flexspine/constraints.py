"""Constraints of the constrained forward dynamics (MODEL.md section 5).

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

from ._validate import InputTypeError, as_array, as_finite

COORDINATE_NAMES: Tuple[str, ...] = (
    "x_hB", "y_hB", "phi_B", "phi_S", "a_hFL", "a_kFL", "a_hFR", "a_kFR",
    "a_hBL", "a_kBL", "a_hBR", "a_kBR",
)
TOE_NAMES: Tuple[str, ...] = ("FL", "FR", "BL", "BR")

Joint = Union[str, int]
Toe = Union[str, int]


def coordinate_index(joint: Joint) -> int:
    """Index 0..11 of a coordinate given by name or index."""
    if isinstance(joint, str):
        if joint not in COORDINATE_NAMES:
            raise ValueError(f"joint {joint!r} is not a coordinate name; expected one of {COORDINATE_NAMES}")
        return COORDINATE_NAMES.index(joint)
    if isinstance(joint, (int, np.integer)) and not isinstance(joint, bool) and 0 <= int(joint) < 12:
        return int(joint)
    raise ValueError(f"joint must be a coordinate name or an index in 0..11, got {joint!r}")


def toe_index(toe: Toe) -> int:
    """Index 0..3 of a toe given by name (FL, FR, BL, BR) or index."""
    if isinstance(toe, str):
        if toe not in TOE_NAMES:
            raise ValueError(f"toe {toe!r} is not a toe name; expected one of {TOE_NAMES}")
        return TOE_NAMES.index(toe)
    if isinstance(toe, (int, np.integer)) and not isinstance(toe, bool) and 0 <= int(toe) < 4:
        return int(toe)
    raise ValueError(f"toe must be one of {TOE_NAMES} or an index in 0..3, got {toe!r}")


@dataclass(frozen=True)
class ToeContact:
    """Toe ``toe`` held at the ground point ``point`` (2 rows; multipliers = ground force).

    Parameters
    ----------
    toe : str or int
        ``"FL"``, ``"FR"``, ``"BL"``, ``"BR"`` or an index 0..3.
    point : (2,) array_like
        The world point (x, y) [m] the toe is held at. Required: there is no default
        point, and the state a constraint is used with must have the toe there (to the
        simulation's ``constraint_tol``), e.g. ``ToeContact("BL", robot.toe_positions(q)[2])``.
    """

    toe: Toe
    point: Tuple[float, float]

    rows = 2

    def spec(self) -> tuple:
        p = as_array("point", self.point)
        if p.shape != (2,):
            raise ValueError(f"ToeContact point must have shape (2,), got {p.shape}")
        return ("toe", toe_index(self.toe), as_finite("point[0]", p[0]), as_finite("point[1]", p[1]))


@dataclass(frozen=True)
class JointLock:
    """Coordinate ``joint`` locked at ``angle`` (1 row; multiplier = holding torque)."""

    joint: Joint
    angle: float

    rows = 1

    def spec(self) -> tuple:
        return ("lock", coordinate_index(self.joint), as_finite("angle", self.angle))


@dataclass(frozen=True)
class JointTrajectory:
    """Coordinate ``joint`` following a prescribed trajectory (1 row; multiplier =
    the actuator torque the trajectory needs beyond the passive terms).

    Build with :meth:`harmonic` (``offset + amplitude cos(omega t + phase)``; the paper's
    eq. 22 is ``harmonic("phi_S", 0, phi_s0, pi / T_TO, 0)``) or :meth:`table` (cubic
    Hermite through given angles and rates).
    """

    joint: Joint
    kind: str
    params: tuple = field(default=())

    rows = 1

    @classmethod
    def harmonic(cls, joint: Joint, *, offset: float = 0.0, amplitude: float, omega: float, phase: float = 0.0) -> "JointTrajectory":
        vals = tuple(as_finite(n, v) for n, v in (("offset", offset), ("amplitude", amplitude), ("omega", omega), ("phase", phase)))
        return cls(joint, "harmonic", vals)

    @classmethod
    def table(cls, joint: Joint, t: Sequence[float], angle: Sequence[float], rate: Sequence[float]) -> "JointTrajectory":
        arrs = tuple(as_array(n, v) for n, v in (("t", t), ("angle", angle), ("rate", rate)))
        for n, a in zip(("t", "angle", "rate"), arrs):
            if a.ndim != 1:
                raise ValueError(f"JointTrajectory.table {n} must be 1-D, got shape {a.shape}")
        return cls(joint, "table", arrs)

    def evaluate(self, t):
        """(angle, rate, acceleration) at time(s) ``t`` (harmonic only)."""
        if self.kind != "harmonic":
            raise NotImplementedError("evaluate() is provided for harmonic trajectories")
        off, amp, om, ph = self.params
        t = np.asarray(t, dtype=float)
        c, s = np.cos(om * t + ph), np.sin(om * t + ph)
        return off + amp * c, -amp * om * s, -amp * om * om * c

    def spec(self) -> tuple:
        dof = coordinate_index(self.joint)
        if self.kind == "harmonic":
            return ("harmonic", dof, *self.params)
        if self.kind == "table":
            return ("table", dof, *self.params)
        raise ValueError(f"unknown JointTrajectory kind {self.kind!r}")


Constraint = Union[ToeContact, JointLock, JointTrajectory]


def as_constraint_list(constraints: Sequence[Constraint], name: str = "constraints") -> list:
    """``constraints`` as a list, or ``InputTypeError`` (a ``TypeError``) if it is not a sequence of
    constraints (None, a single constraint, a string, a number ...)."""
    if isinstance(constraints, (ToeContact, JointLock, JointTrajectory)):
        raise InputTypeError(f"{name} must be a sequence of constraints; wrap a single constraint in a list: "
                             f"[{type(constraints).__name__}(...)]")
    if constraints is None or isinstance(constraints, (str, bytes, dict)) or not hasattr(constraints, "__iter__"):
        raise InputTypeError(f"{name} must be a sequence of ToeContact / JointLock / JointTrajectory "
                             f"(() for none), got {type(constraints).__name__}")
    return list(constraints)


def specs(constraints: Sequence[Constraint]) -> list:
    """The tuples the extension takes, validating each constraint."""
    out = []
    for k, c in enumerate(as_constraint_list(constraints)):
        if not isinstance(c, (ToeContact, JointLock, JointTrajectory)):
            raise InputTypeError(f"constraints[{k}] must be a ToeContact, JointLock or JointTrajectory, got {type(c).__name__}")
        out.append(c.spec())
    return out


def toe_rows(constraints: Sequence[Constraint]) -> dict:
    """Map toe index -> first multiplier row of its ToeContact."""
    rows, r = {}, 0
    for c in constraints:
        if isinstance(c, ToeContact):
            rows[toe_index(c.toe)] = r
        r += c.rows
    return rows
