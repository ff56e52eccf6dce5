"""Is a run within the robot's limits? Joint ranges, motor envelopes and the ground (docs/limits.md).

:func:`check_feasibility` takes a robot with :class:`~flexspine.limits.Limits` and a simulated
run (a :class:`~flexspine.trajectory.Trajectory`, a take-off run of :mod:`flexspine.takeoff` with its
flight, or a sequence of phases) and returns a :class:`Feasibility` record: whether the
run stays within the limits and the model's validity, the reasons when it does not, and
the peak demand of every joint against its motor's envelope. It only reads the run:
nothing is saturated or stopped.

A reason (:class:`Violation`) is one of :data:`KINDS`, checked at every recorded sample:

============== ============================================ ======================== =============
kind           condition (beyond the tolerance)             value                    limit
============== ============================================ ======================== =============
joint_range    q_k < lo or q_k > hi                         farthest angle [rad]     the end [rad]
torque         abs(tau_k) > envelope(omega_k)               abs(tau_k) [N m]         bound [N m]
ground_pulls   lambda_y < 0 on a held toe                   lowest lambda_y [N]      0
friction       abs(lambda_x) > mu lambda_y on a held toe    abs(lambda_x) / lambda_y mu
slide          a Coulomb toe slips and travels > SLIDE_TOL  distance slid [m]        0
below_ground   a toe's height < -BELOW_GROUND_TOL           lowest height [m]        0
non_finite     a NaN or infinite state, torque or force     nan                      nan
============== ============================================ ======================== =============

The torque of joint k is what its actuator must give: ``u_k`` (the leg joints' applied
torques) plus the multiplier of a row that drives the joint: a ``JointTrajectory`` (a
prescribed motion, e.g. the spine's, is its actuator's work) and, with ``locks="motor"``
(the default), a ``JointLock`` on a joint that has a motor (the motor holds the lock). A
lock on a joint without a motor is structural (the rigid trunk's spine) and not a
torque demand, and so is the lock of a joint held at its range's stop (a joint of a
:class:`~flexspine.limits_sim.LimitedTrajectory`'s ``held_stops``: the stop holds it);
``locks="rigid"`` treats every lock so. A joint without a motor (a
passive joint) has the envelope 0: any torque asked of it is a reason. The spine's
spring torque ``k_s phi_S`` is in G, not an actuator's.

Held toes are those of the phase's ``ToeContact`` rows. A friction ratio where lambda_y
is 0 but lambda_x is not is infinite: the friction the run needs there is unbounded.

A phase run with unilateral Coulomb toes (a ``ContactTrajectory`` (``flexspine._contact``),
``contact=FrictionContact(...)``, docs/contact.md) has no held toes: its ground cannot
pull and its friction stays in the cone by construction. What it can do is slide: a toe
whose mode is ``slip+`` or ``slip-`` at some sample, and whose horizontal travel from
where it first touched the ground exceeds :data:`SLIDE_TOL` (a slip shorter than the
ground's tolerance, e.g. at the instant the normal force vanishes, moves nothing), is a
``slide``: the run no longer performs the stance it was planned on (the toe does not stay
where the plan put it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, List, Optional, Tuple

import numpy as np

from ._validate import InputTypeError
from .constraints import TOE_NAMES, JointLock, JointTrajectory, ToeContact, coordinate_index
from .ground import BELOW_GROUND_TOL
from .limits import JOINT_NAMES, Limits

__all__ = ["Feasibility", "Violation", "JointDemand", "check_feasibility", "slide_reason", "KINDS", "LOCK_OPTIONS",
           "ANGLE_TOL", "FORCE_RTOL", "SLIDE_TOL"]

#: The kinds of reason, in the order reasons are listed.
KINDS: Tuple[str, ...] = ("non_finite", "joint_range", "below_ground", "ground_pulls", "friction", "slide",
                          "torque")
#: How a JointLock's torque counts: "motor" (held by the joint's motor, if it has one) or "rigid" (structural).
LOCK_OPTIONS: Tuple[str, ...] = ("motor", "rigid")
#: Default tolerance of a joint range [rad].
ANGLE_TOL = 1e-9
#: Default relative tolerance of forces and torques (of the run's largest ground force or torque).
FORCE_RTOL = 1e-9
#: A slipping Coulomb toe that travels more than this [m] from where it first touched the ground slides
#: (the ground's tolerance, flexspine.ground.BELOW_GROUND_TOL).
SLIDE_TOL = BELOW_GROUND_TOL

_WHAT = {"joint_range": "out of its range", "torque": "torque beyond its motor's envelope",
         "ground_pulls": "the ground pulls", "friction": "friction beyond mu", "below_ground": "below the ground",
         "non_finite": "not finite", "slide": "slides on the ground"}


@dataclass(frozen=True)
class Violation:
    """One reason a run is infeasible: what, where, how far, when.

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    where : str
        The joint (``phi_S``, ``a_hBL``, ...) or the toe (``FL`` ... ``BR``); ``state`` for
        ``non_finite``.
    value : float
        The worst value (see the module's table; angles [rad], torques [N m], forces [N],
        heights [m]).
    limit : float
        The limit it breaks at that sample (for ``torque`` the envelope's bound at that speed).
    t_start, t_end : float
        First and last sample time of the violation [s].
    t_worst : float
        Time of the worst value [s].
    duration : float
        Time spent in violation [s] (each sample weighted by half its two intervals).
    speed : float
        For ``torque``: the joint speed [rad/s] at the worst sample; nan otherwise.

    Examples
    --------
    >>> v = Violation("ground_pulls", "BL", -120.0, 0.0, 0.1, 0.2, 0.15, 0.1)
    >>> v.describe()
    'ground_pulls BL: lambda_y -120 N < 0 N, t = 0.1 to 0.2 s (worst at 0.15 s)'
    """

    kind: str
    where: str
    value: float
    limit: float
    t_start: float
    t_end: float
    t_worst: float
    duration: float
    speed: float = math.nan

    @property
    def severity(self) -> float:
        """How far beyond the limit (larger is worse): rad, usage ratio, N, ratio, m."""
        if self.kind == "joint_range":
            return abs(self.value - self.limit)
        if self.kind == "torque":
            return math.inf if self.limit <= 0.0 else abs(self.value) / self.limit
        if self.kind in ("ground_pulls", "below_ground"):
            return -self.value
        if self.kind in ("friction", "slide"):
            return self.value
        return math.inf

    def describe(self) -> str:
        """One line: kind, where, the worst value against the limit, the time interval.

        Returns
        -------
        str

        Examples
        --------
        >>> Violation("joint_range", "phi_S", -5.3, -1.0471975511965976, 0.05, 0.2, 0.2, 0.15).describe()
        'joint_range phi_S: -303.7 deg < -60 deg, t = 0.05 to 0.2 s (worst at 0.2 s)'
        """
        when = f"t = {self.t_start:.4g} to {self.t_end:.4g} s (worst at {self.t_worst:.4g} s)"
        if self.kind == "joint_range":
            sign = "<" if self.value < self.limit else ">"
            what = f"{math.degrees(self.value):.4g} deg {sign} {math.degrees(self.limit):.4g} deg"
        elif self.kind == "torque":
            ratio = "inf" if self.limit <= 0.0 else f"{abs(self.value) / self.limit:.3g}"
            what = (f"|tau| {abs(self.value):.4g} N m > {self.limit:.4g} N m at {self.speed:.4g} rad/s "
                    f"({ratio} x the envelope)")
        elif self.kind == "ground_pulls":
            what = f"lambda_y {self.value:.4g} N < 0 N"
        elif self.kind == "friction":
            what = f"|lambda_x| / lambda_y {self.value:.4g} > mu {self.limit:.4g}"
        elif self.kind == "below_ground":
            what = f"{-self.value:.4g} m deep"
        elif self.kind == "slide":
            what = f"slid {self.value:.4g} m"
        else:
            what = "a NaN or infinite value"
        return f"{self.kind} {self.where}: {what}, {when}"


@dataclass(frozen=True)
class JointDemand:
    """What a run asks of one joint's actuator, against its envelope.

    Attributes
    ----------
    joint : str
        The joint.
    has_motor : bool
        False for a passive joint (envelope 0).
    peak_torque : float
        Largest |tau| [N m] (the actuator's torque; 0 when nothing drives the joint).
    peak_speed : float
        Largest |omega| [rad/s].
    peak_usage : float
        Largest |tau| / envelope(omega): <= 1 within the envelope (inf: a torque on a
        passive joint or a driving torque at or beyond the no-load speed).
    t_peak_usage : float
        When [s] (nan for an empty run).
    peak_power : float
        Largest |tau omega| [W].
    peak_electrical_power : float
        Largest (tau / K_t)^2 R + tau omega [W]; nan without the motor's K_t and R.

    Examples
    --------
    >>> JointDemand("a_hBL", True, 100.0, 5.0, 0.5, 0.1, 300.0, float("nan")).peak_usage
    0.5
    """

    joint: str
    has_motor: bool
    peak_torque: float
    peak_speed: float
    peak_usage: float
    t_peak_usage: float
    peak_power: float
    peak_electrical_power: float


@dataclass(frozen=True)
class Feasibility:
    """Whether a run stays within its robot's limits, why not, and the joints' peak demand.

    Attributes
    ----------
    feasible : bool
        True when there is no reason.
    reasons : tuple of Violation
        One per (kind, joint or toe, range end), in the order of :data:`KINDS`, then by time.
    demand : tuple of JointDemand
        The nine joints, in the order of :data:`flexspine.limits.JOINT_NAMES`.
    limits : flexspine.limits.Limits
        The limits checked.

    Examples
    --------
    >>> import flexspine
    >>> from flexspine.feasibility import check_feasibility
    >>> robot = flexspine.Robot.bqr3()
    >>> traj = robot.simulate(np.zeros(12), np.zeros(12), t_end=0.05, dt=1e-2)   # a fall, straight legs
    >>> check_feasibility(robot, traj).summary()
    'infeasible: joint_range a_hFL: 0 deg < 150 deg, ...; ...'
    """

    feasible: bool
    reasons: Tuple[Violation, ...]
    demand: Tuple[JointDemand, ...]
    limits: Limits

    def __repr__(self) -> str:
        if self.feasible:
            return "Feasibility(feasible=True)"
        names = ", ".join(f"{v.kind} {v.where}" for v in self.reasons[:4])
        more = f", +{len(self.reasons) - 4} more" if len(self.reasons) > 4 else ""
        return f"Feasibility(feasible=False, {len(self.reasons)} reasons: {names}{more})"

    def summary(self) -> str:
        """One line for a report: ``"feasible"`` or ``"infeasible: <reason>; <reason>; ..."``.

        Returns
        -------
        str

        Examples
        --------
        >>> from flexspine.limits import Limits
        >>> Feasibility(True, (), (), Limits.uniform(-1.0, 1.0, mu=1.0)).summary()
        'feasible'
        """
        if self.feasible:
            return "feasible"
        return "infeasible: " + "; ".join(v.describe() for v in self.reasons)

    def of_kind(self, kind: str) -> Tuple[Violation, ...]:
        """The reasons of one kind.

        Parameters
        ----------
        kind : str
            One of :data:`KINDS`.

        Returns
        -------
        tuple of Violation

        Raises
        ------
        ValueError
            An unknown kind.

        Examples
        --------
        >>> from flexspine.limits import Limits
        >>> Feasibility(True, (), (), Limits.uniform(-1.0, 1.0, mu=1.0)).of_kind("torque")
        ()
        """
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
        return tuple(v for v in self.reasons if v.kind == kind)

    def demand_of(self, joint: str) -> JointDemand:
        """The peak demand of one joint.

        Parameters
        ----------
        joint : str
            One of :data:`flexspine.limits.JOINT_NAMES`.

        Returns
        -------
        JointDemand

        Raises
        ------
        ValueError
            An unknown joint.

        Examples
        --------
        >>> import flexspine
        >>> robot = flexspine.Robot.bqr3()
        >>> traj = robot.simulate(np.zeros(12), np.zeros(12), t_end=0.02, dt=1e-2)
        >>> check_feasibility(robot, traj).demand_of("phi_S").peak_torque
        0.0
        """
        for d in self.demand:
            if d.joint == joint:
                return d
        raise ValueError(f"joint must be one of {JOINT_NAMES}, got {joint!r}")


# --------------------------------------------------------------------------- the phases of a run
@dataclass(frozen=True)
class _Phase:
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    u: np.ndarray
    toe_forces: np.ndarray
    multipliers: np.ndarray
    constraints: tuple
    event: str
    held_stops: Tuple[Tuple[str, str], ...] = ()
    mode_codes: Optional[np.ndarray] = None     # (n, 4) Coulomb toe modes of a ContactTrajectory


def _phase(obj: Any, k: int) -> _Phase:
    need = ("t", "q", "qd", "u", "toe_forces", "multipliers", "constraints")
    missing = [a for a in need if not hasattr(obj, a)]
    if missing:
        raise InputTypeError(f"run phase {k} must be a flexspine.Trajectory (t, q, qd, u, toe_forces, multipliers, "
                             f"constraints), got {type(obj).__name__} without {', '.join(missing)}")
    t = np.asarray(obj.t, dtype=float).reshape(-1)
    n = t.size
    arrays = {"q": (n, 12), "qd": (n, 12), "u": (n, 8), "toe_forces": (n, 4, 2)}
    out = {}
    for name, shape in arrays.items():
        a = np.asarray(getattr(obj, name), dtype=float)
        if a.shape != shape:
            raise ValueError(f"run phase {k}: {name} must have shape {shape} (n = {n} samples), got {a.shape}")
        out[name] = a
    mult = np.asarray(obj.multipliers, dtype=float)
    constraints = tuple(obj.constraints)
    rows = sum(int(getattr(c, "rows", 0)) for c in constraints)
    if mult.ndim != 2 or mult.shape[0] != n or mult.shape[1] != rows:
        raise ValueError(f"run phase {k}: multipliers must have shape ({n}, {rows}) for its constraints, "
                         f"got {mult.shape}")
    held = getattr(obj, "held_stops", None) or {}
    if not hasattr(held, "items"):
        raise ValueError(f"run phase {k}: held_stops must be a mapping joint -> 'lo' or 'hi', got "
                         f"{type(held).__name__}")
    held_stops = tuple((str(j), str(e)) for j, e in held.items())
    codes = getattr(obj, "mode_codes", None)
    if codes is not None:
        codes = np.asarray(codes)
        if codes.shape != (n, 4):
            raise ValueError(f"run phase {k}: mode_codes must have shape ({n}, 4), got {codes.shape}")
    return _Phase(t=t, multipliers=mult, constraints=constraints, event=str(getattr(obj, "event", "")),
                  held_stops=held_stops, mode_codes=codes, **out)


def _phases(run: Any) -> List[_Phase]:
    """The phases of ``run``: a Trajectory, a take-off run (its take-off and its flight), or a sequence."""
    if hasattr(run, "takeoff_trajectory") and hasattr(run, "flight"):
        if run.takeoff_trajectory is None:
            raise ValueError("the take-off run has no takeoff_trajectory to check")
        parts = [run.takeoff_trajectory] + ([run.flight] if run.flight is not None else [])
        return [_phase(p, k) for k, p in enumerate(parts)]
    if hasattr(run, "phases") and hasattr(run, "stops"):        # a StopRun: its phases, each with its held stops
        return _phases(list(run.phases))
    if hasattr(run, "t") and hasattr(run, "q"):
        return [_phase(run, 0)]
    if isinstance(run, (list, tuple)) and run:
        out: List[_Phase] = []
        for item in run:
            out += _phases(item)
        return out
    raise InputTypeError(f"run must be a flexspine.Trajectory, a take-off run (flexspine.track_takeoff / "
                         f"open_loop_takeoff) or a non-empty sequence of them, got {type(run).__name__}")


def _slides(robot: Any, q: np.ndarray, codes: np.ndarray) -> List[Tuple[int, np.ndarray, np.ndarray]]:
    """Per toe that slides (docs/contact.md modes, module docstring): (toe index, the samples at
    which it slips, its horizontal travel [m] from where it first touched the ground at every sample)."""
    codes = np.asarray(codes)
    out: List[Tuple[int, np.ndarray, np.ndarray]] = []
    if not np.any(codes >= 2):
        return out
    x = np.asarray(robot.toe_positions(q), dtype=float).reshape(len(q), 4, 2)[:, :, 0]
    for i in range(4):
        on, slips = codes[:, i] > 0, codes[:, i] >= 2
        if not slips.any():
            continue
        first = int(np.argmax(on))
        travel = np.where(np.arange(len(q)) >= first, np.abs(x[:, i] - x[first, i]), 0.0)
        if float(np.max(np.where(on, travel, 0.0))) > SLIDE_TOL:
            out.append((i, slips, travel))
    return out


def slide_reason(robot: Any, traj: Any, where: str = "") -> str:
    """Why a run with Coulomb toes is infeasible because it slid, or "" (module docstring).

    Parameters
    ----------
    robot : flexspine.Robot
        The robot that ran.
    traj : flexspine._contact.ContactTrajectory or flexspine.Trajectory
        The run (a Trajectory without ``mode_codes`` held its toes: it never slides).
    where : str
        The phase's name for the text (``"take-off"``), or "".

    Returns
    -------
    str
        ``"slide BL, BR: ..."`` naming the toes, the first time a toe slipped, the farthest
        travel and its toe, or "" if no toe slid more than :data:`SLIDE_TOL`.

    Examples
    --------
    >>> import flexspine
    >>> robot = flexspine.Robot.bqr3()
    >>> q = np.array([0, .5, 0, 0, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8])
    >>> q[1] -= robot.toe_positions(q)[2, 1]
    >>> locks = [flexspine.JointLock(k, q[k]) for k in range(3, 12)]
    >>> qd = np.zeros(12); qd[0] = 1.0
    >>> run = robot.simulate(q, qd, t_end=0.3, dt=1e-4, constraints=locks,
    ...                      contact=flexspine.FrictionContact(("BL",), mu=0.3))
    >>> slide_reason(robot, run)
    'slide BL: Coulomb toe slips (mu = 0.3) from t = 0 s, slid 0.1... m (BL) by t = 0.3 s'
    """
    codes = getattr(traj, "mode_codes", None)
    if codes is None:
        return ""
    t = np.asarray(traj.t, dtype=float)
    slid = _slides(robot, np.asarray(traj.q, dtype=float), codes)
    if not slid:
        return ""
    names = ", ".join(TOE_NAMES[i] for i, _, _ in slid)
    start = min(float(t[np.argmax(m)]) for _, m, _ in slid)
    far, i_far = max((float(np.max(d)), i) for i, _, d in slid)
    contact = getattr(traj, "contact", None)
    mu = f" (mu = {contact.mu:g})" if contact is not None else ""
    phase = f" in the {where}" if where else ""
    return (f"slide {names}: Coulomb toe slips{mu}{phase} from t = {start:.4g} s, slid {far:.4g} m "
            f"({TOE_NAMES[i_far]}) by t = {float(t[-1]):.4g} s")


def _weights(t: np.ndarray) -> np.ndarray:
    """Each sample's share of the time: half of its two neighbouring intervals."""
    if t.size < 2:
        return np.zeros(t.size)
    d = np.diff(t)
    w = np.zeros(t.size)
    w[:-1] += d / 2
    w[1:] += d / 2
    return w


# --------------------------------------------------------------------------- the checks
class _Collector:
    """Collects violations per (kind, where, end) over the phases, keeping the worst."""

    def __init__(self) -> None:
        self.found: dict = {}

    def add(self, kind: str, where: str, key: str, t: np.ndarray, w: np.ndarray, mask: np.ndarray,
            values: np.ndarray, limits: np.ndarray, severity: np.ndarray, speed: Optional[np.ndarray] = None) -> None:
        if not np.any(mask):
            return
        idx = np.flatnonzero(mask)
        sev = np.where(np.isnan(severity[idx]), np.inf, severity[idx])
        worst = int(idx[int(np.argmax(sev))])
        v = Violation(kind, where, float(values[worst]), float(limits[worst]), float(t[idx[0]]), float(t[idx[-1]]),
                      float(t[worst]), float(np.sum(w[idx])), math.nan if speed is None else float(speed[worst]))
        old = self.found.get((kind, where, key))
        if old is None:
            self.found[(kind, where, key)] = v
            return
        best = v if v.severity > old.severity else old
        self.found[(kind, where, key)] = Violation(kind, where, best.value, best.limit, min(old.t_start, v.t_start),
                                                   max(old.t_end, v.t_end), best.t_worst, old.duration + v.duration,
                                                   best.speed)

    def reasons(self) -> Tuple[Violation, ...]:
        return tuple(sorted(self.found.values(), key=lambda v: (KINDS.index(v.kind), v.t_start, v.where)))


def _joint_torques(ph: _Phase, limits: Limits, locks: str) -> np.ndarray:
    """(n, 9) actuator torque of each joint (phi_S, a_hFL, ...): u plus the multipliers of
    the rows that drive it (see the module docstring). The lock of a joint in the phase's
    ``held_stops`` is its stop's (the simulation holds it there by a JointLock at that
    end): structural."""
    n = ph.t.size
    tau = np.zeros((n, 9))
    tau[:, 1:] = ph.u
    held = dict(ph.held_stops)
    r = 0
    for c in ph.constraints:
        if isinstance(c, (JointLock, JointTrajectory)):
            k = coordinate_index(c.joint) - 3
            if 0 <= k < 9:
                has_motor = limits.joints[k].motor is not None
                stop = isinstance(c, JointLock) and limits.joints[k].joint in held
                if isinstance(c, JointTrajectory) or (locks == "motor" and has_motor and not stop):
                    tau[:, k] += ph.multipliers[:, r]
        r += int(c.rows)
    return tau


def _held_toes(ph: _Phase) -> List[int]:
    from .constraints import toe_index

    return sorted({toe_index(c.toe) for c in ph.constraints if isinstance(c, ToeContact)})


def _tolerance(name: str, value: Any) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number >= 0, got {value!r}") from None
    if not (math.isfinite(x) and x >= 0.0):
        raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
    return x


def check_feasibility(robot: Any, run: Any, *, limits: Optional[Limits] = None, locks: str = "motor",
                      angle_tol: float = ANGLE_TOL, force_rtol: float = FORCE_RTOL,
                      ground_tol: Optional[float] = None) -> Feasibility:
    """Check a run against its robot's limits and the model's validity (module docstring).

    Parameters
    ----------
    robot : flexspine.Robot
        The robot that ran (its toe positions and, unless ``limits`` is given, its limits).
    run : flexspine.Trajectory, take-off run, StopRun, or sequence of them
        The phases to check (a take-off run of ``track_takeoff`` / ``open_loop_takeoff``
        counts with its flight, a :class:`~flexspine.limits_sim.StopRun` with its phases).
    limits : flexspine.limits.Limits, optional
        Other limits than ``robot.limits``.
    locks : {"motor", "rigid"}
        How a JointLock's torque counts (module docstring).
    angle_tol : float
        Joint-range tolerance [rad] (default 1e-9).
    force_rtol : float
        Tolerance of forces and torques, relative to the run's largest ground force and
        torque (default 1e-9).
    ground_tol : float, optional
        Depth below which a toe is below the ground [m] (default
        ``flexspine.ground.BELOW_GROUND_TOL``, 1e-6 m).

    Returns
    -------
    Feasibility

    Raises
    ------
    ValueError
        No limits (``robot.limits`` is None and none given: an unlimited robot has nothing
        to check), a malformed run, an unknown ``locks`` or a bad tolerance
        (``InputTypeError``, also a TypeError, for arguments of the wrong type).

    Examples
    --------
    >>> import flexspine
    >>> robot = flexspine.Robot.bqr3()
    >>> q0 = np.array([0, 1.0, 0, 0, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8])   # in the air
    >>> traj = robot.simulate(q0, np.zeros(12), t_end=0.05, dt=1e-3)
    >>> result = check_feasibility(robot, traj)
    >>> result.feasible, result.demand_of("a_hBL").peak_torque
    (True, 0.0)
    >>> fall = robot.simulate(q0, np.zeros(12), t_end=0.4, dt=1e-3)                  # through the floor
    >>> check_feasibility(robot, fall).summary()
    'infeasible: below_ground BL: ... m deep, t = 0.3... to 0.4 s (worst at 0.4 s); ...'
    >>> check_feasibility(robot.replace(limits=None), fall)
    Traceback (most recent call last):
    ...
    ValueError: the robot has no limits (limits=None: unlimited) and none were given: ...
    """
    if not (hasattr(robot, "toe_positions") and hasattr(robot, "limits")):
        raise InputTypeError(f"robot must be a flexspine.Robot, got {type(robot).__name__}")
    lim = robot.limits if limits is None else limits
    if lim is None:
        raise ValueError("the robot has no limits (limits=None: unlimited) and none were given: give "
                         "limits=flexspine.limits.Limits(...) or a robot with limits (Robot.bqr3())")
    if not isinstance(lim, Limits):
        raise InputTypeError(f"limits must be a flexspine.limits.Limits, got {type(lim).__name__}")
    if locks not in LOCK_OPTIONS:
        raise ValueError(f"locks must be one of {LOCK_OPTIONS}, got {locks!r}")
    angle_tol = _tolerance("angle_tol", angle_tol)
    force_rtol = _tolerance("force_rtol", force_rtol)
    ground_tol = BELOW_GROUND_TOL if ground_tol is None else _tolerance("ground_tol", ground_tol)
    phases = _phases(run)

    taus = [_joint_torques(ph, lim, locks) for ph in phases]
    finite_f = [ph.toe_forces[np.isfinite(ph.toe_forces)] for ph in phases]
    force_scale = max([1.0] + [float(np.max(np.abs(f))) for f in finite_f if f.size])
    finite_tau = [tau[np.isfinite(tau)] for tau in taus]
    torque_scale = max([1.0] + [float(np.max(np.abs(x))) for x in finite_tau if x.size])
    f_tol, tau_tol = force_rtol * force_scale, force_rtol * torque_scale

    found = _Collector()
    peak = {name: [0.0, 0.0, 0.0, math.nan, 0.0, -math.inf] for name in JOINT_NAMES}  # tau, speed, usage, t, P, P_el
    for ph, tau in zip(phases, taus):
        t, w, n = ph.t, _weights(ph.t), ph.t.size
        if n == 0:
            continue
        bad = ~(np.all(np.isfinite(ph.q), axis=1) & np.all(np.isfinite(ph.qd), axis=1)
                & np.all(np.isfinite(tau), axis=1) & np.all(np.isfinite(ph.toe_forces.reshape(n, 8)), axis=1))
        nan = np.full(n, math.nan)
        found.add("non_finite", "state", "", t, w, bad, nan, nan, np.full(n, math.inf))
        ok = ~bad
        # joint ranges
        for k, j in enumerate(lim.joints):
            a = ph.q[:, k + 3]
            found.add("joint_range", j.joint, "lo", t, w, ok & (a < j.lo - angle_tol), a, np.full(n, j.lo), j.lo - a)
            found.add("joint_range", j.joint, "hi", t, w, ok & (a > j.hi + angle_tol), a, np.full(n, j.hi), a - j.hi)
        # toes: below the ground (every toe), pulls and friction (held toes)
        heights = np.full((n, 4), 0.0)
        heights[ok] = np.asarray(robot.toe_positions(ph.q[ok]), dtype=float).reshape(-1, 4, 2)[:, :, 1]
        for i, toe in enumerate(TOE_NAMES):
            h = heights[:, i]
            found.add("below_ground", toe, "", t, w, ok & (h < -ground_tol), h, np.zeros(n), -h)
        for i in _held_toes(ph):
            fx, fy = ph.toe_forces[:, i, 0], ph.toe_forces[:, i, 1]
            pulls = ok & (fy < -f_tol)
            found.add("ground_pulls", TOE_NAMES[i], "", t, w, pulls, fy, np.zeros(n), -fy)
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(fy > 0.0, np.abs(fx) / fy, np.inf)
            slips = ok & ~pulls & (np.abs(fx) > lim.mu * np.maximum(fy, 0.0) + f_tol)
            found.add("friction", TOE_NAMES[i], "", t, w, slips, ratio, np.full(n, lim.mu), ratio)
        if ph.mode_codes is not None and np.any(ok):
            q_ok = np.where(ok[:, None], ph.q, ph.q[ok][0])
            for i, slipping, travel in _slides(robot, q_ok, ph.mode_codes):
                found.add("slide", TOE_NAMES[i], "", t, w, ok & slipping, travel, np.zeros(n), travel)
        # motors
        for k, j in enumerate(lim.joints):
            tk, om = tau[:, k], ph.qd[:, k + 3]
            if j.motor is None:
                bound = np.zeros(n)
                usage = np.where(np.abs(tk) > tau_tol, np.inf, 0.0)
            else:
                bound = np.asarray(j.motor.torque_limit(om, tk), dtype=float).reshape(n)
                with np.errstate(divide="ignore", invalid="ignore"):
                    usage = np.where(np.abs(tk) <= tau_tol, 0.0, np.abs(tk) / bound)
            over = ok & (np.abs(tk) > bound + tau_tol)
            found.add("torque", j.joint, "", t, w, over, np.abs(tk), bound, usage, om)
            p = peak[j.joint]
            if np.any(ok):
                tk_ok, om_ok, us_ok = np.abs(tk[ok]), np.abs(om[ok]), usage[ok]
                p[0] = max(p[0], float(np.max(tk_ok)))
                p[1] = max(p[1], float(np.max(om_ok)))
                m = int(np.argmax(us_ok))
                if not us_ok[m] <= p[2]:
                    p[2], p[3] = float(us_ok[m]), float(t[ok][m])
                elif math.isnan(p[3]):
                    p[3] = float(t[ok][m])
                p[4] = max(p[4], float(np.max(tk_ok * om_ok)))
                if j.motor is not None and j.motor.has_electrical_model:
                    p[5] = max(p[5], float(np.max(j.motor.electrical_power(tk[ok], om[ok]))))
    demand = tuple(JointDemand(name, lim[name].motor is not None, peak_torque=p[0], peak_speed=p[1], peak_usage=p[2],
                               t_peak_usage=p[3], peak_power=p[4],
                               peak_electrical_power=p[5] if math.isfinite(p[5]) else math.nan)
                   for name, p in peak.items())
    reasons = found.reasons()
    return Feasibility(feasible=not reasons, reasons=reasons, demand=demand, limits=lim)
