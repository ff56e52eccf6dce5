"""Joint ranges, motors and toe friction: the limits of a robot (docs/limits.md).

A :class:`Limits` record holds, for each of the nine joints (the spine ``phi_S`` and the
eight leg joints, in the order of docs/model.md section 2), a :class:`JointLimits`: the
joint's range ``[lo, hi]`` [rad] and, for an actuated joint, its :class:`Motor`; and the
Coulomb friction coefficient ``mu`` of the toes on the ground. A robot carries them as
``robot.limits`` (``None``: no limits at all, an explicit choice, e.g.
``Robot.bqr3(limits=None)``); robot files hold them in a ``[limits]`` table
(docs/robot-files.md).

A motor is given at the joint (after its gearbox): peak torque ``tau_peak`` [N m] and
no-load speed ``omega_0`` [rad/s], optionally a stall torque ``tau_stall >= tau_peak``
(the torque the supply voltage allows at rest; default ``tau_peak``). Its torque-speed
envelope:

* driving (``tau omega > 0``, the motor delivers power):
  ``|tau| <= min(tau_peak, tau_stall max(0, 1 - |omega| / omega_0))``: with the default
  ``tau_stall = tau_peak`` the line from the peak torque at rest to zero at the no-load
  speed; with a larger stall torque the peak current bounds the torque up to the corner
  speed ``omega_0 (1 - tau_peak / tau_stall)`` and the voltage line beyond it;
* braking (``tau omega < 0``, the motor absorbs power) and at rest (``omega = 0``):
  ``|tau| <= tau_peak`` at any speed: the back-EMF helps the current, the peak current
  still bounds it.

Optional: the rotor inertia reflected to the joint, ``N^2 J_rotor`` [kg m^2] (MuJoCo's
``armature``; a robot adds it to the joint's diagonal of M, ``Robot.armature``), and the
joint-side torque constant ``K_t`` [N m/A] with the winding resistance ``R`` [ohm], which
give the electrical power ``P = (tau / K_t)^2 R + tau omega``
(:meth:`Motor.electrical_power`; the energy of a run: :func:`electrical_energy`).
A joint without a motor is passive (the spine of a passive design): any torque asked of
it is beyond its envelope.

Everything is checked on construction (``ValueError`` naming the field and the valid
range); records are frozen and compare exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Dict, Iterator, Mapping, Optional, Tuple, Union

import numpy as np

from ._validate import InputTypeError
from .constraints import COORDINATE_NAMES

__all__ = ["Motor", "JointLimits", "Limits", "JOINT_NAMES", "LimitsError", "CHEETAH3_ROTORS",
           "cheetah3_rotor_inertias", "ElectricalEnergy", "electrical_energy"]

#: The joints that have limits, in the order of q[3:] (docs/model.md section 2).
JOINT_NAMES: Tuple[str, ...] = COORDINATE_NAMES[3:]


class LimitsError(ValueError):
    """Limits that cannot be: a field out of its valid range (the message names it)."""


def _number(owner: str, name: str, value, *, positive: bool = False, nonnegative: bool = False,
            optional: bool = False) -> Optional[float]:
    """``value`` as a finite float, checked; ``LimitsError`` naming ``owner.name`` otherwise."""
    if value is None and optional:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise LimitsError(f"{owner}.{name} must be a number, got {type(value).__name__} {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise LimitsError(f"{owner}.{name} must be finite, got {x!r}")
    if positive and not x > 0.0:
        raise LimitsError(f"{owner}.{name} must be > 0, got {x!r}")
    if nonnegative and not x >= 0.0:
        raise LimitsError(f"{owner}.{name} must be >= 0, got {x!r}")
    return x


@dataclass(frozen=True)
class Motor:
    """A joint's motor, given at the joint (after its gearbox).

    Attributes
    ----------
    peak_torque : float
        tau_peak [N m], > 0: the torque at stall and the bound when braking.
    no_load_speed : float
        omega_0 [rad/s], > 0: where the driving torque falls to zero.
    stall_torque : float or None
        tau_stall [N m] >= ``peak_torque``: the voltage line's torque at rest (None: equal
        to ``peak_torque``, the plain line).
    rotor_inertia : float, default 0
        Rotor inertia reflected to the joint, N^2 J_rotor [kg m^2], >= 0 (MuJoCo's
        ``armature``; 0: not modelled).
    torque_constant : float or None
        K_t [N m/A] at the joint, > 0 (with ``winding_resistance``, or neither).
    winding_resistance : float or None
        R [ohm], >= 0.

    Examples
    --------
    >>> m = Motor(peak_torque=200.0, no_load_speed=16.0)
    >>> m.torque_limit(8.0, 1.0), m.torque_limit(8.0, -1.0)     # driving, braking at 8 rad/s
    (100.0, 200.0)
    """

    peak_torque: float
    no_load_speed: float
    stall_torque: Optional[float] = None
    rotor_inertia: float = 0.0
    torque_constant: Optional[float] = None
    winding_resistance: Optional[float] = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "peak_torque", _number("Motor", "peak_torque", self.peak_torque, positive=True))
        set_(self, "no_load_speed", _number("Motor", "no_load_speed", self.no_load_speed, positive=True))
        set_(self, "stall_torque", _number("Motor", "stall_torque", self.stall_torque, positive=True,
                                           optional=True))
        if self.stall_torque is not None and self.stall_torque < self.peak_torque:
            raise LimitsError(f"Motor.stall_torque must be >= peak_torque = {self.peak_torque!r} (the peak current "
                              f"bounds the torque at rest), got {self.stall_torque!r}")
        set_(self, "rotor_inertia", _number("Motor", "rotor_inertia", self.rotor_inertia, nonnegative=True))
        set_(self, "torque_constant", _number("Motor", "torque_constant", self.torque_constant, positive=True,
                                              optional=True))
        set_(self, "winding_resistance", _number("Motor", "winding_resistance", self.winding_resistance,
                                                 nonnegative=True, optional=True))
        if (self.torque_constant is None) != (self.winding_resistance is None):
            raise LimitsError("Motor.torque_constant and Motor.winding_resistance are given together (the "
                              "electrical power needs both) or not at all; got torque_constant="
                              f"{self.torque_constant!r}, winding_resistance={self.winding_resistance!r}")

    def torque_limit(self, omega, direction):
        """Largest |tau| [N m] the envelope allows at joint speed ``omega`` for a torque of sign ``direction``.

        Parameters
        ----------
        omega : float or array_like
            Joint speed [rad/s].
        direction : float or array_like
            Sign of the torque (only its sign matters; 0 counts as braking).

        Returns
        -------
        float or numpy.ndarray
            ``min(tau_peak, tau_stall max(0, 1 - |omega| / omega_0))`` where
            ``direction * omega > 0`` (driving), ``tau_peak`` elsewhere (braking, at rest).

        Examples
        --------
        >>> Motor(100.0, 10.0).torque_limit([0.0, 5.0, 12.0], 1.0)
        array([100.,  50.,   0.])
        """
        w = np.asarray(omega, dtype=float)
        s = np.asarray(direction, dtype=float)
        driving = s * w > 0.0
        stall = self.peak_torque if self.stall_torque is None else self.stall_torque
        line = np.minimum(self.peak_torque, stall * np.maximum(0.0, 1.0 - np.abs(w) / self.no_load_speed))
        out = np.where(driving, line, self.peak_torque)
        return float(out) if out.ndim == 0 else out

    def usage(self, tau, omega):
        """|tau| over the envelope's bound at ``omega``: <= 1 inside, > 1 (or inf) beyond.

        Parameters
        ----------
        tau : float or array_like
            Joint torque [N m].
        omega : float or array_like
            Joint speed [rad/s].

        Returns
        -------
        float or numpy.ndarray
            0 where tau = 0; inf where a driving torque is asked at or beyond the no-load speed.

        Examples
        --------
        >>> Motor(100.0, 10.0).usage([50.0, -50.0, 10.0], [5.0, 5.0, 10.0])
        array([1. , 0.5, inf])
        """
        t = np.asarray(tau, dtype=float)
        bound = np.asarray(self.torque_limit(omega, t), dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            out = np.where(t == 0.0, 0.0, np.abs(t) / bound)
        return float(out) if out.ndim == 0 else out

    @property
    def has_electrical_model(self) -> bool:
        """True when the torque constant and the winding resistance are given."""
        return self.torque_constant is not None

    def electrical_power(self, tau, omega):
        """Electrical power P = (tau / K_t)^2 R + tau omega [W] (negative: regenerating).

        Parameters
        ----------
        tau : float or array_like
            Joint torque [N m].
        omega : float or array_like
            Joint speed [rad/s].

        Returns
        -------
        float or numpy.ndarray

        Raises
        ------
        LimitsError
            The motor has no torque constant and winding resistance.

        Examples
        --------
        >>> Motor(100.0, 10.0, torque_constant=2.0, winding_resistance=0.5).electrical_power(10.0, 3.0)
        42.5
        """
        if self.torque_constant is None or self.winding_resistance is None:
            raise LimitsError("Motor.electrical_power needs torque_constant and winding_resistance; this motor has "
                              "neither")
        t = np.asarray(tau, dtype=float)
        p = (t / self.torque_constant) ** 2 * self.winding_resistance + t * np.asarray(omega, dtype=float)
        return float(p) if p.ndim == 0 else p


@dataclass(frozen=True)
class JointLimits:
    """One joint's range and motor.

    Attributes
    ----------
    joint : str
        ``phi_S``, ``a_hFL`` ... ``a_kBR`` (:data:`JOINT_NAMES`).
    lo, hi : float
        The range [rad], finite, ``lo < hi``, in the coordinate's own values (docs/model.md
        section 2: a front hip of the folded leg is near 3.49 rad, not -2.79 rad).
    motor : Motor or None
        None: a passive joint (no actuator).
    note : str
        Where the numbers come from (carried into robot files).

    Examples
    --------
    >>> j = JointLimits("phi_S", -1.0, 1.0)
    >>> j.contains(0.5), j.contains(-1.5), j.motor is None
    (True, False, True)
    """

    joint: str
    lo: float
    hi: float
    motor: Optional[Motor] = None
    note: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.joint, str) or self.joint not in JOINT_NAMES:
            raise LimitsError(f"JointLimits.joint must be one of {JOINT_NAMES}, got {self.joint!r}")
        owner = f"JointLimits({self.joint})"
        lo = _number(owner, "lo", self.lo)
        hi = _number(owner, "hi", self.hi)
        if not lo < hi:  # type: ignore[operator]
            raise LimitsError(f"{owner}: the range needs lo < hi, got lo = {lo!r}, hi = {hi!r} [rad]")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)
        if self.motor is not None and not isinstance(self.motor, Motor):
            raise InputTypeError(f"{owner}.motor must be a Motor or None, got {type(self.motor).__name__}")
        if not isinstance(self.note, str):
            raise InputTypeError(f"{owner}.note must be a string, got {type(self.note).__name__}")

    @property
    def index(self) -> int:
        """The joint's index in q (3..11)."""
        return JOINT_NAMES.index(self.joint) + 3

    def contains(self, angle) -> Union[bool, np.ndarray]:
        """True where ``lo <= angle <= hi``.

        Parameters
        ----------
        angle : float or array_like
            Joint angle [rad].

        Returns
        -------
        bool or numpy.ndarray of bool

        Examples
        --------
        >>> JointLimits("a_kBL", -2.0, 0.0).contains([-1.0, 0.1])
        array([ True, False])
        """
        a = np.asarray(angle, dtype=float)
        out = (a >= self.lo) & (a <= self.hi)
        return bool(out) if out.ndim == 0 else out


@dataclass(frozen=True)
class Limits:
    """The limits of a robot: the nine joints' ranges and motors, and the toes' mu.

    Attributes
    ----------
    joints : tuple of JointLimits
        Nine, in the order of :data:`JOINT_NAMES` (phi_S, a_hFL, a_kFL, ..., a_kBR).
    mu : float
        Coulomb friction coefficient of the toes on the ground, > 0.
    source : str
        Where the numbers come from (carried into robot files).

    Examples
    --------
    >>> lim = Limits.uniform(lo=-3.0, hi=3.0, mu=0.8)
    >>> lim["a_hBL"].hi, lim.mu, len(lim)
    (3.0, 0.8, 9)
    """

    joints: Tuple[JointLimits, ...]
    mu: float
    source: str = field(default="")

    def __post_init__(self) -> None:
        joints = self.joints
        if isinstance(joints, dict):
            raise InputTypeError("Limits.joints must be a sequence of nine JointLimits in the order of JOINT_NAMES; "
                                 "for a dict use Limits.from_mapping")
        try:
            joints = tuple(joints)
        except TypeError:
            raise InputTypeError(f"Limits.joints must be a sequence of JointLimits, got "
                                 f"{type(self.joints).__name__}") from None
        bad = [k for k, j in enumerate(joints) if not isinstance(j, JointLimits)]
        if bad:
            raise InputTypeError(f"Limits.joints[{bad[0]}] must be a JointLimits, got {type(joints[bad[0]]).__name__}")
        names = tuple(j.joint for j in joints)
        if names != JOINT_NAMES:
            raise LimitsError(f"Limits.joints must hold the nine joints {JOINT_NAMES} in this order, got {names}")
        object.__setattr__(self, "joints", joints)
        object.__setattr__(self, "mu", _number("Limits", "mu", self.mu, positive=True))
        if not isinstance(self.source, str):
            raise InputTypeError(f"Limits.source must be a string, got {type(self.source).__name__}")

    # ----------------------------------------------------------------- construction
    @classmethod
    def from_mapping(cls, joints, mu: float, source: str = "") -> "Limits":
        """Limits from ``{joint name: JointLimits or (lo, hi) or (lo, hi, Motor)}`` with all nine joints.

        Parameters
        ----------
        joints : mapping
            Joint name -> JointLimits, or a tuple (lo, hi) or (lo, hi, motor).
        mu : float
            Toe friction coefficient, > 0.
        source : str, optional
            Where the numbers come from.

        Returns
        -------
        Limits

        Raises
        ------
        LimitsError
            A joint missing or unknown, or a value out of range.

        Examples
        --------
        >>> lim = Limits.from_mapping({name: (-1.0, 1.0) for name in JOINT_NAMES}, mu=1.0)
        >>> lim["phi_S"].lo
        -1.0
        """
        if not hasattr(joints, "items"):
            raise InputTypeError(f"joints must be a mapping of joint name to limits, got {type(joints).__name__}")
        unknown = sorted(set(joints) - set(JOINT_NAMES), key=str)
        missing = [n for n in JOINT_NAMES if n not in joints]
        if unknown or missing:
            raise LimitsError(f"joints must name each of {JOINT_NAMES} once; unknown: {unknown}, missing: {missing}")
        out = []
        for name in JOINT_NAMES:
            v = joints[name]
            if isinstance(v, JointLimits):
                if v.joint != name:
                    raise LimitsError(f"joints[{name!r}] is the JointLimits of {v.joint!r}")
                out.append(v)
            elif isinstance(v, (tuple, list)) and len(v) in (2, 3):
                out.append(JointLimits(name, *v))
            else:
                raise InputTypeError(f"joints[{name!r}] must be a JointLimits, (lo, hi) or (lo, hi, Motor), got {v!r}")
        return cls(tuple(out), mu, source)

    @classmethod
    def uniform(cls, lo: float, hi: float, mu: float, motor: Optional[Motor] = None, source: str = "") -> "Limits":
        """The same range (and motor) on all nine joints; for tests and quick studies.

        Parameters
        ----------
        lo, hi : float
            Range [rad].
        mu : float
            Toe friction coefficient.
        motor : Motor, optional
            On every joint (None: all passive).
        source : str, optional
            Where the numbers come from.

        Returns
        -------
        Limits

        Examples
        --------
        >>> Limits.uniform(-1.0, 1.0, mu=0.5, motor=Motor(100.0, 10.0))["a_kFR"].motor.peak_torque
        100.0
        """
        return cls(tuple(JointLimits(n, lo, hi, motor) for n in JOINT_NAMES), mu, source)

    def with_rotor_inertia(self, values: Union[float, Mapping[str, float]]) -> "Limits":
        """A copy whose motors have the reflected rotor inertias ``values`` [kg m^2].

        Parameters
        ----------
        values : float or mapping of joint name to float
            ``N^2 J_rotor`` at the joint (MuJoCo's ``armature``), >= 0: one number for every
            joint with a motor, or per joint (joints not named keep theirs). A passive joint
            (no motor) takes only 0.

        Returns
        -------
        Limits

        Raises
        ------
        LimitsError
            An unknown joint, a negative or non-finite value, or a non-zero value for a
            joint without a motor.

        Examples
        --------
        >>> lim = Limits.uniform(-1.0, 1.0, mu=0.5, motor=Motor(100.0, 10.0)).with_rotor_inertia({"a_hFL": 0.06})
        >>> lim["a_hFL"].motor.rotor_inertia, float(lim.rotor_inertia[0])
        (0.06, 0.0)
        """
        if isinstance(values, Mapping):
            unknown = sorted((str(k) for k in values if k not in JOINT_NAMES))
            if unknown:
                raise LimitsError(f"with_rotor_inertia: unknown joint(s) {unknown}; joints: {JOINT_NAMES}")
            chosen: Dict[str, Any] = dict(values)
        else:
            chosen = {j.joint: values for j in self.joints if j.motor is not None}
        joints = []
        for j in self.joints:
            if j.joint not in chosen:
                joints.append(j)
                continue
            value = float(_number(f"with_rotor_inertia[{j.joint}]", "rotor_inertia", chosen[j.joint],  # type: ignore[arg-type]
                                  nonnegative=True))
            if j.motor is None:
                if value != 0.0:
                    raise LimitsError(f"with_rotor_inertia: joint {j.joint} has no motor, so no rotor; got "
                                      f"rotor_inertia = {value!r}")
                joints.append(j)
                continue
            m = j.motor
            motor = Motor(m.peak_torque, m.no_load_speed, m.stall_torque, value, m.torque_constant,
                          m.winding_resistance)
            joints.append(JointLimits(j.joint, j.lo, j.hi, motor, j.note))
        return Limits(tuple(joints), self.mu, self.source)

    def replace_joint(self, joint: str, **changes) -> "Limits":
        """A copy with one joint's fields changed (``lo``, ``hi``, ``motor``, ``note``).

        Parameters
        ----------
        joint : str
            One of :data:`JOINT_NAMES`.
        **changes
            New values of JointLimits fields.

        Returns
        -------
        Limits

        Examples
        --------
        >>> lim = Limits.uniform(-1.0, 1.0, mu=0.5).replace_joint("phi_S", lo=-0.5)
        >>> lim["phi_S"].lo, lim["a_hFL"].lo
        (-0.5, -1.0)
        """
        j = self[joint]
        unknown = set(changes) - {"lo", "hi", "motor", "note"}
        if unknown:
            raise LimitsError(f"unknown JointLimits field(s) {sorted(unknown)}; valid: lo, hi, motor, note")
        new = JointLimits(j.joint, changes.get("lo", j.lo), changes.get("hi", j.hi), changes.get("motor", j.motor),
                          changes.get("note", j.note))
        return Limits(tuple(new if x.joint == joint else x for x in self.joints), self.mu, self.source)

    # ----------------------------------------------------------------- access
    def __getitem__(self, joint: Union[str, int]) -> JointLimits:
        if isinstance(joint, str):
            if joint not in JOINT_NAMES:
                raise KeyError(f"{joint!r} is not a joint; joints: {JOINT_NAMES}")
            return self.joints[JOINT_NAMES.index(joint)]
        if isinstance(joint, (int, np.integer)) and not isinstance(joint, bool) and 3 <= int(joint) <= 11:
            return self.joints[int(joint) - 3]
        raise KeyError(f"a joint is a name of {JOINT_NAMES} or a coordinate index 3..11, got {joint!r}")

    def __iter__(self) -> Iterator[JointLimits]:
        return iter(self.joints)

    def __len__(self) -> int:
        return len(self.joints)

    def __repr__(self) -> str:
        motors = sum(j.motor is not None for j in self.joints)
        spine = self.joints[0]
        return (f"Limits(spine [{math.degrees(spine.lo):.4g}, {math.degrees(spine.hi):.4g}] deg, "
                f"{motors} of 9 joints with motors, mu={self.mu!r})")

    @property
    def lo(self) -> np.ndarray:
        """(9,) lower ends of the ranges [rad], joints in the order of q[3:]."""
        return np.array([j.lo for j in self.joints])

    @property
    def hi(self) -> np.ndarray:
        """(9,) upper ends of the ranges [rad]."""
        return np.array([j.hi for j in self.joints])

    @property
    def rotor_inertia(self) -> np.ndarray:
        """(9,) reflected rotor inertias [kg m^2] (0 for a passive joint or none given)."""
        return np.array([0.0 if j.motor is None else j.motor.rotor_inertia for j in self.joints])


#: The rotors of the MIT Cheetah 3's actuators, as published in MIT's Cheetah-Software
#: (``common/include/Dynamics/Cheetah3.h``, ``buildCheetah3``): per actuator class, the
#: rotor's inertia about its spin axis [kg m^2] (the ``Iyy`` of ``hipRotorMassProperties``
#: and ``kneeRotorMassProperties``, whose joints turn about y) and the gear ratio N
#: (``_hipGearRatio``, ``_kneeGearRatio``).
CHEETAH3_ROTORS: Dict[str, Tuple[float, float]] = {
    "hip": (1.015373256571613e-03, 7.66666666667),
    "knee": (8.693209041255046e-04, 8.846),
}


def cheetah3_rotor_inertias() -> Dict[str, float]:
    """BQR3's reflected rotor inertias ``N^2 J_rotor`` [kg m^2] with the MIT Cheetah 3's actuators.

    The hips and the spine (a motor of the hip's class, as in ``robots/bqr3.toml``) take
    the hip rotor, the knees the knee rotor (:data:`CHEETAH3_ROTORS`): 0.05968 and
    0.06803 kg m^2. Not in BQR3's default limits (docs/decisions.md: the paper's model has
    no rotors); apply them with :meth:`Limits.with_rotor_inertia`.

    Returns
    -------
    dict of str to float
        Joint name -> reflected rotor inertia, all nine joints.

    Examples
    --------
    >>> r = cheetah3_rotor_inertias()
    >>> round(r["a_hFL"], 5), round(r["a_kBR"], 5), r["phi_S"] == r["a_hBL"]
    (0.05968, 0.06803, True)
    """
    out = {}
    for name in JOINT_NAMES:
        j, n = CHEETAH3_ROTORS["knee" if name.startswith("a_k") else "hip"]
        out[name] = n * n * j
    return out


@dataclass(frozen=True)
class ElectricalEnergy:
    """The electrical energy of a run's motors (:func:`electrical_energy`).

    Attributes
    ----------
    per_joint : dict of str to float
        Joint -> ``int P dt`` [J] with ``P = (tau / K_t)^2 R + tau omega`` (negative power,
        regeneration, counts against it).
    copper_loss : dict of str to float
        Joint -> ``int (tau / K_t)^2 R dt`` [J], the heat in the windings.
    drawn : dict of str to float
        Joint -> ``int max(P, 0) dt`` [J]: what a supply that cannot take energy back gives.
    total : float
        Sum of ``per_joint`` [J].
    """

    per_joint: Dict[str, float]
    copper_loss: Dict[str, float]
    drawn: Dict[str, float]
    total: float

    @property
    def total_drawn(self) -> float:
        """Sum of ``drawn`` [J]."""
        return float(sum(self.drawn.values()))

    @property
    def total_copper_loss(self) -> float:
        """Sum of ``copper_loss`` [J]."""
        return float(sum(self.copper_loss.values()))


def _trapezoid(y: np.ndarray, t: np.ndarray) -> float:
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t))) if t.size > 1 else 0.0


def electrical_energy(limits: Limits, t, tau, omega, joints=None) -> ElectricalEnergy:
    """The electrical energy the motors of ``limits`` take over a run (trapezoidal rule in t).

    ``P_k = (tau_k / K_t,k)^2 R_k + tau_k omega_k`` per motor (:meth:`Motor.electrical_power`)
    integrated over the recorded samples; for a :class:`flexspine.Trajectory` pass
    ``tr.t``, the actuator torques and ``tr.qd[:, 3:]`` (or the columns of the joints named
    in ``joints``).

    Parameters
    ----------
    limits : Limits
        The motors (each joint integrated must have a torque constant and a resistance).
    t : array_like, shape (K,)
        Sample times [s], non-decreasing.
    tau, omega : array_like, shape (K, J)
        Joint torques [N m] and speeds [rad/s] at the samples, one column per joint of
        ``joints``.
    joints : sequence of str, optional
        The columns' joints; default the nine of :data:`JOINT_NAMES` when J = 9, the eight
        leg joints (``a_hFL`` ... ``a_kBR``, the columns of ``Trajectory.u``) when J = 8.

    Returns
    -------
    ElectricalEnergy

    Raises
    ------
    LimitsError
        A joint without a motor or without the electrical model, shapes that do not
        agree, non-finite values or decreasing times.

    Examples
    --------
    >>> m = Motor(100.0, 10.0, torque_constant=2.0, winding_resistance=0.5)
    >>> lim = Limits.uniform(-1.0, 1.0, mu=1.0, motor=m)
    >>> e = electrical_energy(lim, [0.0, 1.0], [[10.0], [10.0]], [[3.0], [3.0]], joints=["a_hFL"])
    >>> e.total, e.copper_loss["a_hFL"]                # (10/2)^2 0.5 + 10 3 = 42.5 W for 1 s
    (42.5, 12.5)
    """
    if not isinstance(limits, Limits):
        raise InputTypeError(f"limits must be a flexspine.limits.Limits, got {type(limits).__name__}")
    tt = np.asarray(t, dtype=float)
    ta = np.asarray(tau, dtype=float)
    wa = np.asarray(omega, dtype=float)
    if ta.ndim == 1:
        ta = ta[:, None]
    if wa.ndim == 1:
        wa = wa[:, None]
    if tt.ndim != 1 or ta.shape != wa.shape or ta.ndim != 2 or ta.shape[0] != tt.size:
        raise LimitsError(f"electrical_energy: t must be (K,) and tau, omega (K, J) of the same shape; got t "
                          f"{tt.shape}, tau {ta.shape}, omega {wa.shape}")
    if not (np.all(np.isfinite(tt)) and np.all(np.isfinite(ta)) and np.all(np.isfinite(wa))):
        raise LimitsError("electrical_energy: t, tau and omega must be finite")
    if np.any(np.diff(tt) < 0.0):
        raise LimitsError("electrical_energy: t must be non-decreasing")
    if joints is None:
        if ta.shape[1] == 9:
            joints = JOINT_NAMES
        elif ta.shape[1] == 8:
            joints = JOINT_NAMES[1:]
        else:
            raise LimitsError(f"electrical_energy: {ta.shape[1]} columns; give joints= (9 or 8 columns name "
                              "themselves)")
    joints = tuple(joints)
    if len(joints) != ta.shape[1]:
        raise LimitsError(f"electrical_energy: {len(joints)} joints for {ta.shape[1]} columns")
    per, loss, drawn = {}, {}, {}
    for c, name in enumerate(joints):
        m = limits[name].motor
        if m is None or not m.has_electrical_model:
            raise LimitsError(f"electrical_energy: joint {name} has "
                              f"{'no motor' if m is None else 'no torque_constant and winding_resistance'}")
        p = np.asarray(m.electrical_power(ta[:, c], wa[:, c]), dtype=float)
        heat = (ta[:, c] / m.torque_constant) ** 2 * m.winding_resistance
        per[name] = _trapezoid(p, tt)
        loss[name] = _trapezoid(heat, tt)
        drawn[name] = _trapezoid(np.maximum(p, 0.0), tt)
    return ElectricalEnergy(per, loss, drawn, float(sum(per.values())))
