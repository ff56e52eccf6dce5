"""Joint stops and motor saturation in a simulation (docs/limits.md, docs/model.md section 10).

:meth:`flexspine.Robot.simulate` with ``limits=`` (a :class:`flexspine.limits.Limits`)
applies them inside the Rust integrator:

* **stops**: a free joint that reaches an end of its range ends the phase with the event
  ``"stop"`` (located in time by the same Illinois step refinement as touch-down and
  lift-off, to ~1e-12), ``Trajectory.event_joint`` and ``event_end`` (``"lo"``/``"hi"``)
  naming it. A joint held at a stop (``held_stops=``, a ``JointLock`` at exactly that end
  among the constraints) is watched by the sign of the lock's multiplier mu, the torque
  the stop exerts: a stop only pushes (mu >= 0 at ``lo``, mu <= 0 at ``hi``); when mu
  reaches 0 the phase ends with the event ``"release"``.
* **torques**: every evaluation of the integrator clips the joint torques ``u`` to the
  motors' torque-speed envelopes at the evaluated joint speeds
  (:meth:`flexspine.limits.Motor.torque_limit`; a joint without a motor gives no
  torque). ``Trajectory.u`` is the torque applied, ``u_demand`` the torque asked for,
  ``saturation`` (:class:`Saturation`) where and how long each joint was clipped.

A run whose torques are a per-stage table (the planner's open loop: one row per RK4
evaluation, replayed exactly) cannot have stop events: refining an event's time would
re-evaluate stages the table does not hold, and a stopped joint no longer follows the
motion the stages were planned for. :func:`simulate_stages` therefore saturates the
table's torques to the envelopes (recorded as above) and checks the joint ranges after the
run (:func:`mark_range_exits`): a joint beyond an end marks the run infeasible with the
joint, the end and the time, never a stop the run did not have.

:func:`simulate_with_stops` chains the phases of one run through its stops: at a stop,
the plastic impact onto the limit (:meth:`flexspine.Robot.impact` with the phase's
constraints and a ``JointLock`` at the end: the joint's rate becomes zero, linear and
angular momentum are kept by the joint row, kinetic energy is lost), then the joint held
until the stop would pull, then free again. Its :class:`StopRun` keeps the phases and a
:class:`StopInterval` per stop with the impact's energy book.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from .limits import JOINT_NAMES, Limits
from .trajectory import Trajectory

__all__ = ["LimitedTrajectory", "Saturation", "StopInterval", "StopRun", "simulate_with_stops", "APPLY_LIMITS",
           "range_exits", "mark_range_exits", "simulate_stages"]

#: What ``Robot.simulate(limits=...)`` may apply.
APPLY_LIMITS = ("stops", "torques")

#: The leg joints, whose torques ``u`` the motors saturate (q[4:12]).
LEG_JOINTS: Tuple[str, ...] = JOINT_NAMES[1:]


@dataclass(frozen=True)
class Saturation:
    """Where and how long the motors clipped the joint torques of a phase.

    Attributes
    ----------
    time : numpy.ndarray
        (8,) per leg joint (``a_hFL`` ... ``a_kBR``), the total time [s] of the RK4 steps
        in which an evaluation clipped its torque.
    intervals : tuple of (str, float, float)
        ``(joint, t_start, t_end)``: runs of recorded states at which the joint's torque
        was clipped (a single state gives ``t_start == t_end``).

    Examples
    --------
    >>> import numpy as np
    >>> s = Saturation(np.array([0.0, 0.01] + [0.0] * 6), (("a_kFL", 0.0, 0.01),))
    >>> s
    Saturation(a_kFL 0.01 s)
    >>> s.saturated, s.joints
    (True, ('a_kFL',))
    """

    time: np.ndarray
    intervals: Tuple[Tuple[str, float, float], ...]

    @property
    def saturated(self) -> bool:
        """True if any torque was clipped."""
        return bool(np.any(self.time > 0.0)) or bool(self.intervals)

    @property
    def joints(self) -> Tuple[str, ...]:
        """The joints whose torque was clipped."""
        named = {j for j, _, _ in self.intervals}
        return tuple(n for k, n in enumerate(LEG_JOINTS) if self.time[k] > 0.0 or n in named)

    def __repr__(self) -> str:
        if not self.saturated:
            return "Saturation(none)"
        parts = [f"{n} {float(self.time[LEG_JOINTS.index(n)]):.4g} s" for n in self.joints]
        return "Saturation(" + ", ".join(parts) + ")"

    @classmethod
    def _from_core(cls, t: np.ndarray, saturated: np.ndarray, time: np.ndarray) -> "Saturation":
        intervals = []
        for k, name in enumerate(LEG_JOINTS):
            on = saturated[:, k] > 0.0
            if not on.any():
                continue
            edges = np.flatnonzero(np.diff(np.concatenate(([0], on.astype(np.int8), [0]))))
            for a, b in zip(edges[::2], edges[1::2]):
                intervals.append((name, float(t[a]), float(t[b - 1])))
        intervals.sort(key=lambda x: (x[1], LEG_JOINTS.index(x[0])))
        return cls(np.asarray(time, dtype=float).copy(), tuple(intervals))


@dataclass(frozen=True)
class LimitedTrajectory(Trajectory):
    """A :class:`~flexspine.trajectory.Trajectory` simulated with limits.

    It has the Trajectory's attributes, and these.

    Attributes
    ----------
    event_joint : str or None
        The joint of a ``"stop"`` or ``"release"`` event (``phi_S``, ``a_hFL`` ...).
    event_end : str or None
        ``"lo"`` or ``"hi"``: the end of its range.
    u_demand : numpy.ndarray or None
        (n, 8) torques asked for before the motors' envelopes clipped them (None without
        motors); ``u`` holds those applied.
    saturation : Saturation or None
        Where and how long the torques were clipped (None without motors).
    held_stops : dict
        The joints held at a stop during the phase (name -> ``"lo"``/``"hi"``).
    """

    event_joint: Optional[str] = None
    event_end: Optional[str] = None
    u_demand: Optional[np.ndarray] = None
    saturation: Optional[Saturation] = None
    held_stops: Optional[Dict[str, str]] = None

    @classmethod
    def _from_core_limited(cls, d: dict, constraints: Sequence[Any], held: Dict[str, str]) -> "LimitedTrajectory":
        base = Trajectory._from_core(d, constraints)
        sat = None
        if "saturated" in d:
            sat = Saturation._from_core(d["t"], d["saturated"], d["saturation_time"])
        fields = {f: getattr(base, f) for f in base.__dataclass_fields__}
        return cls(**fields, event_joint=d.get("event_joint"), event_end=d.get("event_end"),
                   u_demand=d.get("u_demand"), saturation=sat, held_stops=dict(held))

    def __repr__(self) -> str:
        text = super().__repr__()[:-1]
        if self.event_joint is not None:
            text = text.replace(f"event={self.event!r}", f"event={self.event!r} ({self.event_joint} {self.event_end})", 1)
        if self.held_stops:
            text += ", held at stops " + ", ".join(f"{j} {e}" for j, e in self.held_stops.items())
        if self.saturation is not None and self.saturation.saturated:
            text += f", saturated {', '.join(self.saturation.joints)}"
        return text + ")"


def _joint_index(joint: Any) -> int:
    if isinstance(joint, str):
        if joint not in JOINT_NAMES:
            raise ValueError(f"held_stops: unknown joint {joint!r}; joints: {JOINT_NAMES}")
        return JOINT_NAMES.index(joint) + 3
    if isinstance(joint, (int, np.integer)) and not isinstance(joint, bool) and 3 <= int(joint) <= 11:
        return int(joint)
    raise ValueError(f"held_stops: a joint is a name of {JOINT_NAMES} or a coordinate index 3..11, got {joint!r}")


def core_limit_args(limits: Any, apply: Any, held_stops: Any) -> Tuple[Dict[str, Any], Dict[str, str]]:
    """Keyword arguments of the core's ``simulate`` for ``limits`` and the held stops by name.

    Parameters
    ----------
    limits : Limits
        The robot's limits.
    apply : sequence of str
        Any of :data:`APPLY_LIMITS`.
    held_stops : mapping or None
        Joint (name or index 3..11) -> ``"lo"`` or ``"hi"``.

    Returns
    -------
    (dict, dict)
        ``stop_ranges``, ``stop_held``, ``motors`` (None where not applied), and the held
        stops by joint name.

    Raises
    ------
    ValueError
        ``limits`` not a Limits, an unknown ``apply`` entry, a bad held stop.
    """
    if not isinstance(limits, Limits):
        raise ValueError(f"limits must be a flexspine.limits.Limits (e.g. robot.limits) or None, got "
                         f"{type(limits).__name__}")
    if isinstance(apply, str) or not hasattr(apply, "__iter__"):
        raise ValueError(f"apply_limits must be a sequence of {APPLY_LIMITS}, got {apply!r}")
    apply = tuple(apply)
    bad = [a for a in apply if a not in APPLY_LIMITS]
    if bad:
        raise ValueError(f"apply_limits: unknown entries {bad}; valid: {APPLY_LIMITS}")
    held: Dict[str, str] = {}
    held_ints = [0] * 9
    if held_stops:
        if "stops" not in apply:
            raise ValueError("held_stops needs the stops applied (apply_limits with 'stops')")
        if not hasattr(held_stops, "items"):
            raise ValueError(f"held_stops must be a mapping joint -> 'lo' or 'hi', got {type(held_stops).__name__}")
        for joint, end in held_stops.items():
            i = _joint_index(joint)
            if end not in ("lo", "hi"):
                raise ValueError(f"held_stops[{joint!r}] must be 'lo' or 'hi', got {end!r}")
            held[JOINT_NAMES[i - 3]] = end
            held_ints[i - 3] = -1 if end == "lo" else 1
    args: Dict[str, Any] = {"stop_ranges": None, "stop_held": None, "motors": None}
    if "stops" in apply:
        args["stop_ranges"] = [[j.lo, j.hi] for j in limits.joints]
        args["stop_held"] = held_ints
    if "torques" in apply:
        args["motors"] = [None if j.motor is None else (j.motor.peak_torque, j.motor.no_load_speed, j.motor.stall_torque)
                          for j in limits.joints[1:]]
    return args, held


@dataclass(frozen=True)
class StopInterval:
    """One stop of a run: the impact onto the limit and the time the joint was held.

    Attributes
    ----------
    joint : str
        ``phi_S``, ``a_hFL`` ...
    end : str
        ``"lo"`` or ``"hi"``.
    angle : float
        The range end [rad].
    t_start : float
        Time of the impact [s].
    t_end : float
        Time of the release [s], or of the run's end while still held (``released`` False).
    released : bool
        True if the stop released the joint before the run ended.
    rate_before : float
        The joint's rate just before the impact [rad/s] (into the stop).
    impact_loss : float
        Kinetic energy the plastic impact dissipates [J], ``T(qd-) - T(qd+)`` (>= 0).
    impulse : float
        The stop's angular impulse on the joint [N m s] (the lock row's impulse).

    Examples
    --------
    >>> StopInterval("phi_S", "lo", -1.0, 0.1, 0.2, True, -3.0, 12.5, 4.0)
    StopInterval(phi_S lo at -57.3 deg, t = 0.1 .. 0.2 s, released, loss 12.5 J)
    """

    joint: str
    end: str
    angle: float
    t_start: float
    t_end: float
    released: bool
    rate_before: float
    impact_loss: float
    impulse: float

    @property
    def duration(self) -> float:
        """``t_end - t_start`` [s]."""
        return self.t_end - self.t_start

    def __repr__(self) -> str:
        state = "released" if self.released else "held to the end"
        return (f"StopInterval({self.joint} {self.end} at {math.degrees(self.angle):.4g} deg, "
                f"t = {self.t_start:.4g} .. {self.t_end:.4g} s, {state}, loss {self.impact_loss:.4g} J)")


@dataclass(frozen=True)
class StopRun:
    """A run chained through its joint stops (:func:`simulate_with_stops`).

    Attributes
    ----------
    phases : tuple of LimitedTrajectory
        The phases in order; each ends on a stop, a release, another event or the end time.
    stops : tuple of StopInterval
        One per stop, in time order.
    event : str
        What ended the run: ``"t_end"`` or an event of ``events`` (``"touchdown"``,
        ``"liftoff"``).
    t, q, qd, u : numpy.ndarray
        The phases' records joined (a state at an impact appears twice: before and after).
    """

    phases: Tuple[LimitedTrajectory, ...]
    stops: Tuple[StopInterval, ...]
    event: str

    @property
    def t(self) -> np.ndarray:
        return np.concatenate([p.t for p in self.phases])

    @property
    def q(self) -> np.ndarray:
        return np.concatenate([p.q for p in self.phases])

    @property
    def qd(self) -> np.ndarray:
        return np.concatenate([p.qd for p in self.phases])

    @property
    def u(self) -> np.ndarray:
        return np.concatenate([p.u for p in self.phases])

    @property
    def impact_loss(self) -> float:
        """Kinetic energy all stop impacts dissipate [J]."""
        return float(sum(s.impact_loss for s in self.stops))

    @property
    def saturation_time(self) -> np.ndarray:
        """(8,) total time [s] each leg joint's torque was clipped (zeros without motors)."""
        out = np.zeros(8)
        for p in self.phases:
            if p.saturation is not None:
                out += p.saturation.time
        return out

    def __repr__(self) -> str:
        t0, t1 = float(self.phases[0].t[0]), float(self.phases[-1].t[-1])
        held = sum(not s.released for s in self.stops)
        return (f"StopRun({len(self.phases)} phases, t = {t0:.4g} .. {t1:.4g} s, {len(self.stops)} stops "
                f"({held} held at the end), impact loss {self.impact_loss:.4g} J, event={self.event!r})")


#: Most stop and release events one run may have (a run past it chatters between a stop
#: and its release and is refused).
MAX_STOP_EVENTS = 1000


def simulate_with_stops(robot: Any, q0: Any, qd0: Any, *, t_end: float, dt: float = 1e-4, t0: float = 0.0,
                        constraints: Sequence[Any] = (), torques: Any = None, limits: Any = None,
                        saturate: bool = True, events: Sequence[str] = (), event_toes: Sequence = ("FL", "FR", "BL", "BR"),
                        max_events: int = MAX_STOP_EVENTS, **options: Any) -> StopRun:
    """Simulate with the joint ranges as unilateral stops, chaining phases through stops and releases.

    Each phase is :meth:`flexspine.Robot.simulate` with ``limits``. A ``"stop"`` event (joint j
    reaches its end e) is followed by the plastic impact onto the limit,
    ``qd+ = robot.impact(q, qd-, constraints + locks + [JointLock(j, e)])`` (the joint's rate
    zero, kinetic energy ``T(qd-) - T(qd+) >= 0`` lost and booked in the
    :class:`StopInterval`), and the next phase holds the joint there; a ``"release"`` event
    (the stop's multiplier reaches zero: it would pull) drops the lock and the joint is free
    again (the rates are continuous). Any other event ends the run.

    Parameters
    ----------
    robot : flexspine.Robot
        The robot to simulate.
    q0, qd0 : array_like
        (12,) start state, every joint inside its range (or at an end moving inwards).
    t_end : float
        End of the run [s].
    dt : float, default 1e-4
        Largest step [s] (each phase shrinks it to end on ``t_end``).
    t0 : float, default 0
        Start time [s].
    constraints : sequence of Constraint, default ()
        The run's own rows (toes, locks, paths); the stops' locks are added to them.
    torques : tuple, optional
        None or ``(times (K,), values (K, 8))``, a function of time as in :meth:`flexspine.Robot.simulate`.
    limits : Limits, optional
        The ranges (and motors); default ``robot.limits``.
    saturate : bool, default True
        Also clip the torques to the motors' envelopes.
    events : sequence of str, default ()
        ``"touchdown"`` and/or ``"liftoff"``: end the run there.
    event_toes : sequence, default ("FL", "FR", "BL", "BR")
        The toes the events watch.
    max_events : int, default 1000
        Most stops and releases; more raise ``flexspine.SimulationError`` (chattering).
    **options
        Further options of :meth:`flexspine.Robot.simulate` (``stabilization``, ``project``,
        ``record_every``, ``constraint_tol``, ``energy_tol``).

    Returns
    -------
    StopRun

    Raises
    ------
    ValueError
        No limits (``limits`` None and ``robot.limits`` None), a bad argument, a joint starting
        outside its range.
    flexspine.SimulationError
        A run that diverges, or more than ``max_events`` stop events.

    Examples
    --------
    >>> import numpy as np, flexspine
    >>> from flexspine.limits import Limits
    >>> robot = flexspine.Robot.bqr3()
    >>> q0 = np.array([0, .5, 0, 0, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8])
    >>> lim = Limits.uniform(-10.0, 10.0, mu=1.0).replace_joint("a_kFL", lo=2.3, hi=2.6)
    >>> u = np.zeros(8); u[1] = -20.0                      # the front-left knee driven to its lower end
    >>> run = simulate_with_stops(robot, q0, np.zeros(12), t_end=0.1, dt=1e-3, torques=([0.0], [u]), limits=lim,
    ...                           saturate=False)           # uniform limits have no motors
    >>> run.stops[0].joint, run.stops[0].end, run.stops[0].released, run.stops[0].impact_loss >= 0.0
    ('a_kFL', 'lo', False, True)
    >>> bool(abs(run.q[-1, 5] - 2.3) < 1e-9)
    True
    """
    from flexspine import JointLock, SimulationError
    from flexspine.constraints import as_constraint_list, specs

    lim = robot.limits if limits is None else limits
    if lim is None:
        raise ValueError("simulate_with_stops needs limits: the robot has none (robot.limits is None); pass limits=")
    if not isinstance(lim, Limits):
        raise ValueError(f"limits must be a flexspine.limits.Limits, got {type(lim).__name__}")
    if not isinstance(saturate, (bool, np.bool_)):
        raise ValueError(f"saturate must be True or False, got {saturate!r}")
    if isinstance(max_events, bool) or not isinstance(max_events, (int, np.integer)) or max_events < 0:
        raise ValueError(f"max_events must be an integer >= 0, got {max_events!r}")
    if "stop" in events or "release" in events:
        raise ValueError("events: stops and releases are handled by simulate_with_stops; pass only "
                         "'touchdown' and/or 'liftoff'")
    apply = ("stops", "torques") if saturate else ("stops",)
    base = list(constraints)
    q = np.asarray(q0, dtype=float)
    qd = np.asarray(qd0, dtype=float)
    t = float(t0)
    t_end = float(t_end)
    held: Dict[str, str] = {}
    phases: List[LimitedTrajectory] = []
    stops: List[StopInterval] = []
    open_stop: Dict[str, int] = {}
    n_events = 0

    def locks() -> List[Any]:
        return [JointLock(j, angle=float(lim[j].lo if e == "lo" else lim[j].hi)) for j, e in held.items()]

    while True:
        tr = robot.simulate(q, qd, t_end=t_end, t0=t, dt=dt, constraints=base + locks(), torques=torques,
                            events=events, event_toes=event_toes, limits=lim, apply_limits=apply,
                            held_stops=dict(held), **options)
        phases.append(tr)
        q, qd, t = tr.q[-1].copy(), tr.qd[-1].copy(), float(tr.event_time)
        if tr.event == "stop":
            n_events += 1
            joint, end = tr.event_joint, tr.event_end
            angle = float(lim[joint].lo if end == "lo" else lim[joint].hi)
            held[joint] = end
            rows = base + locks()
            # the plastic impact of Robot.impact, with the impulses of its rows (the stop's is the last)
            qd_plus, impulses = robot._model.impact(q, qd, specs(as_constraint_list(rows)), t,
                                                   float(options.get("constraint_tol", 1e-6)))
            qd_plus = np.asarray(qd_plus, dtype=float)
            kin_before = float(robot.energy(q, qd)[0])
            kin_after = float(robot.energy(q, qd_plus)[0])
            i = lim[joint].index
            open_stop[joint] = len(stops)
            stops.append(StopInterval(joint, end, angle, t, t_end, False, float(qd[i]), kin_before - kin_after,
                                      float(np.asarray(impulses)[-1])))
            qd = qd_plus
        elif tr.event == "release":
            n_events += 1
            joint = tr.event_joint
            held.pop(joint, None)
            k = open_stop.pop(joint)
            s = stops[k]
            stops[k] = StopInterval(s.joint, s.end, s.angle, s.t_start, t, True, s.rate_before, s.impact_loss,
                                    s.impulse)
        else:
            return StopRun(tuple(phases), tuple(stops), tr.event)
        if n_events > max_events:
            raise SimulationError(f"more than max_events = {max_events} stop and release events by t = {t:.6g} s: "
                                  f"the joints chatter at their stops; use a smaller dt or other limits")
        if t_end - t <= 1e-12 * max(1.0, abs(t_end)):
            return StopRun(tuple(phases), tuple(stops), "t_end")


#: Angle [rad] by which a recorded joint may pass an end of its range before
#: :func:`range_exits` counts it (the event location's round-off, as ``STOP_TOLERANCE``).
RANGE_TOLERANCE = 1e-9


def range_exits(tr: Any, limits: Limits, tol: float = RANGE_TOLERANCE) -> List[Tuple[str, str, float, float]]:
    """The joints of a recorded run that leave their ranges: ``(joint, end, first time, worst angle)``.

    Parameters
    ----------
    tr : Trajectory
        A recorded run (``tr.t``, ``tr.q``).
    limits : Limits
        The ranges.
    tol : float, default 1e-9
        An angle counts when beyond ``lo - tol`` or ``hi + tol`` [rad].

    Returns
    -------
    list of (str, str, float, float)
        Per joint and end left: the joint, ``"lo"``/``"hi"``, the first recorded time beyond
        it [s] and the farthest angle [rad]; in the order of :data:`flexspine.limits.JOINT_NAMES`.

    Examples
    --------
    >>> import numpy as np
    >>> from flexspine.limits import Limits
    >>> class Run: t = np.array([0.0, 0.1]); q = np.zeros((2, 12)); q[1, 3] = 0.7
    >>> range_exits(Run, Limits.uniform(-0.5, 0.5, mu=1.0))
    [('phi_S', 'hi', 0.1, 0.7)]
    """
    if not isinstance(limits, Limits):
        raise ValueError(f"limits must be a flexspine.limits.Limits, got {type(limits).__name__}")
    t = np.asarray(tr.t, dtype=float)
    q = np.asarray(tr.q, dtype=float)
    out = []
    for j in limits.joints:
        a = q[:, j.index]
        for end, beyond, worst in (("lo", a < j.lo - tol, np.min), ("hi", a > j.hi + tol, np.max)):
            if np.any(beyond):
                k = int(np.argmax(beyond))
                out.append((j.joint, end, float(t[k]), float(worst(a))))
    return out


def mark_range_exits(tr: Any, limits: Limits, tol: float = RANGE_TOLERANCE) -> Any:
    """``tr`` marked infeasible (``infeasible_reason``) when a joint leaves its range; else ``tr``.

    For runs that cannot stop at the ranges (a per-stage torque table, a run simulated
    without ``limits=``): the reason names each joint, the end, when it was first passed
    and the farthest angle. A reason already there is kept (the new one is appended).

    Parameters
    ----------
    tr : Trajectory
        A recorded run.
    limits : Limits
        The ranges.
    tol : float, default 1e-9
        [rad], as :func:`range_exits`.

    Returns
    -------
    Trajectory
        The same type as ``tr``.

    Examples
    --------
    >>> import numpy as np, flexspine
    >>> from flexspine.limits import Limits
    >>> robot = flexspine.Robot.bqr3()
    >>> q0 = np.array([0, .5, 0, 0.4, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8])
    >>> tr = robot.simulate(q0, np.zeros(12), t_end=0.01, dt=1e-3)
    >>> marked = mark_range_exits(tr, Limits.uniform(-4.0, 4.0, mu=1.0).replace_joint("phi_S", lo=-0.3, hi=0.3))
    >>> marked.feasible, marked.infeasible_reason[48:]
    (False, 'phi_S beyond its upper end 17.19 deg from t = 0 s (to 22.92 deg)')
    """
    import dataclasses

    exits = range_exits(tr, limits, tol)
    if not exits:
        return tr
    words = "; ".join(f"{j} beyond its {'lower' if e == 'lo' else 'upper'} end "
                      f"{math.degrees(getattr(limits[j], e)):.4g} deg from t = {t:.6g} s "
                      f"(to {math.degrees(a):.4g} deg)" for j, e, t, a in exits)
    reason = f"joint range left, no stop possible in this run: {words}"
    if tr.infeasible_reason:
        reason = f"{tr.infeasible_reason}; {reason}"
    return dataclasses.replace(tr, infeasible_reason=reason)


def simulate_stages(robot: Any, q0: Any, qd0: Any, stage_u: Any, *, t_end: float, dt: float, t0: float = 0.0,
                    constraints: Sequence[Any] = (), limits: Any = None, saturate: bool = True,
                    stabilization: Optional[float] = None, project: bool = True) -> LimitedTrajectory:
    """A run driven by a per-stage torque table, with the robot's motors and ranges.

    The torques of every RK4 evaluation (``stage_u``: the start, then four rows per step,
    ``1 + 4 n`` rows for ``n`` steps; the planner's ``stage_u``) are clipped at each
    evaluation to the motors' envelopes at the evaluated joint speeds (``saturate``; the
    result's ``u_demand`` and ``saturation`` record it). The ranges cannot be stops here
    (module text): the run is marked infeasible (:func:`mark_range_exits`) when a joint
    leaves its range.

    Parameters
    ----------
    robot : flexspine.Robot
        The robot (its rotor inertias in M).
    q0, qd0 : array_like
        (12,) start state, consistent with ``constraints``.
    stage_u : array_like
        (1 + 4 n, 8) torques of every evaluation [N m].
    t_end, dt, t0 : float
        The span [s] and the step (``n = ceil((t_end - t0) / dt)`` steps).
    constraints : sequence of Constraint
        The run's rows (toes, locks, paths).
    limits : Limits, optional
        Default ``robot.limits``; their rotor inertias must be the robot's.
    saturate : bool, default True
        Clip to the envelopes; False only checks the ranges.
    stabilization : float, optional
        Baumgarte frequency, as in :meth:`flexspine.Robot.simulate`.
    project : bool, default True
        Project onto the constraints after each step, as in :meth:`flexspine.Robot.simulate`.

    Returns
    -------
    LimitedTrajectory

    Raises
    ------
    ValueError
        No limits, other rotors than the robot's, a table of the wrong length or a bad
        argument (the core's message names it).

    Examples
    --------
    >>> import numpy as np, flexspine
    >>> robot = flexspine.Robot.bqr3()
    >>> q0 = np.array([0, .5, 0, 0, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8])
    >>> stages = np.zeros((1 + 4 * 50, 8)); stages[:, 0] = 300.0       # beyond the hip's 208.5 N m
    >>> tr = simulate_stages(robot, q0, np.zeros(12), stages, t_end=0.005, dt=1e-4)
    >>> tr.saturation.joints, float(tr.u[0, 0]), tr.feasible
    (('a_hFL',), 208.5, True)
    """
    from .constraints import as_constraint_list, specs
    from ._validate import as_array, as_finite

    lim = robot.limits if limits is None else limits
    if lim is None:
        raise ValueError("simulate_stages needs limits: the robot has none (robot.limits is None); pass limits=")
    if not isinstance(lim, Limits):
        raise ValueError(f"limits must be a flexspine.limits.Limits, got {type(lim).__name__}")
    if tuple(float(a) for a in lim.rotor_inertia) != tuple(robot.armature[3:].tolist()):
        raise ValueError("limits: its motors' rotor inertias differ from the robot's (robot.armature[3:]); "
                         "simulate robot.replace(limits=...) instead")
    if not isinstance(saturate, (bool, np.bool_)):
        raise ValueError(f"saturate must be True or False, got {saturate!r}")
    cons = as_constraint_list(constraints)
    table = as_array("stage_u", stage_u)
    if table.ndim != 2 or table.shape[1] != 8:
        raise ValueError(f"stage_u must be a (1 + 4 n, 8) array, got shape {table.shape}")
    motors = core_limit_args(lim, ("torques",), None)[0]["motors"] if saturate else None
    d = robot._model.simulate_driven(as_array("q0", q0), as_array("qd0", qd0), specs(cons), ("stages", table),
                                     as_finite("t0", t0), as_finite("t_end", t_end),
                                     as_finite("dt", dt, positive=True), stabilization, bool(project), motors)
    tr = LimitedTrajectory._from_core_limited(d, cons, {})
    object.__setattr__(tr, "stage_u", d["stage_u"])
    return mark_range_exits(tr, lim)
