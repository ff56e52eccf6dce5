"""A run with unilateral Coulomb toes (docs/contact.md): :meth:`flexspine.Robot.simulate`
with ``contact=FrictionContact(...)`` returns a :class:`ContactTrajectory`.

The run itself is the Rust core's (``rust/core/friction.rs``): RK4 with the contact modes
fixed between events, each event located in time by the integrator's Illinois step
refinement, a frictional impact at every touch-down and a new mode selection after every
event. This module converts its record.

With ``limits=`` (a :class:`flexspine.limits.Limits`) the run also has the joint stops and
motor envelopes of the limits run (docs/contact.md, "Joint stops and motors in a friction
run"): a free joint reaching an end of its range is the event ``"joint_stop"`` with the
plastic impact onto the stop (frictional at the toes on the ground), the joint is held
while the stop pushes and released (``"joint_release"``) when it would pull; every
evaluation clips the torques to the motors' envelopes. :func:`simulate_contact_many` runs
several independent friction runs in parallel in Rust, each the bits of its run alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from .constraints import CONTACT_MODES, TOE_NAMES, FrictionContact
from .trajectory import Trajectory

__all__ = ["ContactEvent", "ContactTrajectory", "simulate_contact", "simulate_contact_many"]


@dataclass(frozen=True)
class ContactEvent:
    """One contact mode change of a run.

    Attributes
    ----------
    t : float
        Time [s].
    kind : str
        ``"start"`` (the first mode selection), ``"touchdown"`` (a free toe reached the
        ground; a frictional impact followed), ``"liftoff"`` (a toe's normal force reached
        0), ``"slip"`` (a sticking toe's force reached the friction cone), ``"stop"`` (a
        slipping toe's sliding velocity reached 0); with joint ranges also
        ``"joint_stop"`` (a free joint reached an end of its range; the plastic impact onto
        the stop followed and the joint is held) and ``"joint_release"`` (a held joint's
        stop would pull; the joint is free again).
    toe : str or None
        The toe whose event it is (None at the start and for the joint events).
    before, after : tuple of str
        The modes of FL, FR, BL, BR before and after.
    impact_loss : float
        Kinetic energy the impact dissipated [J] (0 without an impact).
    impulses : numpy.ndarray
        (4, 2) the impact's impulses on the toes [N s].
    joint : str or None
        The joint of a joint stop or release (``phi_S``, ``a_hFL`` ...).
    end : str or None
        ``"lo"`` or ``"hi"``: the end of its range.
    rate_before : float
        A joint stop's rate of the joint just before the impact [rad/s] (0 otherwise).
    stop_impulse : float
        A joint stop's angular impulse of the stop on the joint [N m s] (0 otherwise).
    """

    t: float
    kind: str
    toe: Optional[str]
    before: Tuple[str, ...]
    after: Tuple[str, ...]
    impact_loss: float
    impulses: np.ndarray
    joint: Optional[str] = None
    end: Optional[str] = None
    rate_before: float = 0.0
    stop_impulse: float = 0.0

    def __repr__(self) -> str:
        if self.joint is not None:
            return f"ContactEvent({self.kind} {self.joint} {self.end} at t = {self.t:.9g} s)"
        toe = f" {self.toe}" if self.toe else ""
        changed = ", ".join(f"{TOE_NAMES[k]} {a}->{b}" for k, (a, b) in enumerate(zip(self.before, self.after))
                            if a != b) or "no change"
        return f"ContactEvent({self.kind}{toe} at t = {self.t:.9g} s: {changed})"


@dataclass(frozen=True)
class ContactTrajectory(Trajectory):
    """A :class:`~flexspine.trajectory.Trajectory` with unilateral Coulomb toes.

    It has the Trajectory's attributes (``toe_forces`` the ground force on every toe,
    ``multipliers`` those of the ``constraints`` rows only; ``event`` is ``"t_end"``: the
    contact events do not end the run), and these. A state at a mode change is recorded
    twice: the end of the old phase and the start of the new one (after an impact, with
    the rates after it).

    Attributes
    ----------
    mode_codes : numpy.ndarray
        (n, 4) int, the mode of FL, FR, BL, BR at each recorded state: 0 free, 1 stick,
        2 slip forward (``"slip+"``), 3 slip backward (``"slip-"``)
        (:data:`flexspine.constraints.CONTACT_MODES`).
    contact : FrictionContact
        The contact of the run.
    contact_events : tuple of ContactEvent
        The mode changes and joint stops, in time order (the first is the start).
    stops : tuple of flexspine.limits_sim.StopInterval
        With joint ranges: one per joint stop, the impact onto the limit and the time the
        joint was held (as :class:`flexspine.limits_sim.StopRun` books them).
    stop_torque : numpy.ndarray or None
        (n, 9) with joint ranges: the torque [N m] each joint's stop exerts (the
        multiplier of its lock while held: >= 0 at ``lo``, <= 0 at ``hi``; 0 while free).
    u_demand : numpy.ndarray or None
        (n, 8) with motors: the torques asked for before the envelopes clipped them
        (``u`` holds those applied).
    saturation : flexspine.limits_sim.Saturation or None
        With motors: where and how long the torques were clipped.
    """

    mode_codes: Optional[np.ndarray] = None
    contact: Optional[FrictionContact] = None
    contact_events: Tuple[ContactEvent, ...] = ()
    stops: Tuple[Any, ...] = ()
    stop_torque: Optional[np.ndarray] = None
    u_demand: Optional[np.ndarray] = None
    saturation: Optional[Any] = None

    @property
    def modes(self) -> np.ndarray:
        """(n, 4) the modes' names (``"free"``, ``"stick"``, ``"slip+"``, ``"slip-"``)."""
        return np.asarray(CONTACT_MODES, dtype=object)[np.asarray(self.mode_codes, dtype=int)]

    @property
    def slipped(self) -> bool:
        """True if a toe slipped at some recorded state."""
        return bool(np.any(np.asarray(self.mode_codes) >= 2))

    def first_event(self, kind: str, toe: Any = None) -> Optional[ContactEvent]:
        """The first contact event of ``kind`` (of ``toe``, if given), or None.

        Parameters
        ----------
        kind : str
            ``"touchdown"``, ``"liftoff"``, ``"slip"``, ``"stop"`` or ``"start"``.
        toe : str, optional
            FL, FR, BL or BR.

        Returns
        -------
        ContactEvent or None
        """
        for e in self.contact_events:
            if e.kind == kind and (toe is None or e.toe == toe):
                return e
        return None

    @property
    def impact_loss(self) -> float:
        """Kinetic energy all frictional impacts of the run dissipated [J] (the joint stops' included)."""
        return float(sum(e.impact_loss for e in self.contact_events))

    @property
    def stop_impact_loss(self) -> float:
        """Kinetic energy the joint stops' impacts dissipated [J] (part of :attr:`impact_loss`)."""
        return float(sum(s.impact_loss for s in self.stops))

    def slip_distance(self, robot: Any) -> np.ndarray:
        """(4,) largest horizontal travel [m] of each toe from where it was at the ground
        first, over the recorded states at which it touched the ground (stick or slip).

        Parameters
        ----------
        robot : flexspine.Robot
            The simulated robot.

        Returns
        -------
        numpy.ndarray
        """
        x = np.asarray(robot.toe_positions(self.q), dtype=float).reshape(len(self), 4, 2)[:, :, 0]
        codes = np.asarray(self.mode_codes)
        out = np.zeros(4)
        for k in range(4):
            on = codes[:, k] > 0
            if on.any():
                first = int(np.argmax(on))
                out[k] = float(np.max(np.abs(x[on, k] - x[first, k])))
        return out

    def __repr__(self) -> str:
        text = "Contact" + super().__repr__()[:-1]
        kinds = [e.kind for e in self.contact_events[1:]]
        if self.contact is not None:
            text += f", friction mu = {self.contact.mu:g} on {', '.join(str(t) for t in self.contact.toes)}"
        if kinds:
            text += ", events " + ", ".join(f"{k} x{kinds.count(k)}" for k in dict.fromkeys(kinds))
        if self.saturation is not None and self.saturation.saturated:
            text += f", saturated {', '.join(self.saturation.joints)}"
        return text + ")"


def limit_args(robot: Any, limits: Any, apply_limits: Sequence[str]) -> Dict[str, Any]:
    """The core's ``stop_ranges`` and ``motors`` of a friction run with ``limits`` (None: none).

    Parameters
    ----------
    robot : flexspine.Robot
        The simulated robot (its rotor inertias must be those of ``limits``).
    limits : Limits or None
        The limits to apply.
    apply_limits : sequence of str
        Any of ``("stops", "torques")``.

    Returns
    -------
    dict
        ``stop_ranges`` and ``motors`` (None where not applied).

    Raises
    ------
    ValueError
        ``limits`` not a Limits, an unknown ``apply_limits`` entry, other rotor inertias
        than the robot's.
    """
    if limits is None:
        return {"stop_ranges": None, "motors": None}
    from .limits_sim import core_limit_args

    args, _ = core_limit_args(limits, apply_limits, None)
    if tuple(float(a) for a in limits.rotor_inertia) != tuple(float(a) for a in robot.armature[3:]):
        raise ValueError("limits: its motors' rotor inertias differ from the robot's (robot.armature[3:]); "
                         "the rotors are the robot's dynamics: simulate robot.replace(limits=...) instead")
    return {"stop_ranges": args["stop_ranges"], "motors": args["motors"]}


def _stop_intervals(events: Sequence[ContactEvent], t_end: float,
                    ranges: Optional[Sequence[Sequence[float]]]) -> Tuple[Any, ...]:
    """One StopInterval per joint stop of ``events``, closed by its release (or the run's end)."""
    from .limits import JOINT_NAMES
    from .limits_sim import StopInterval

    out: List[Any] = []
    open_at: Dict[str, int] = {}
    for e in events:
        if e.kind == "joint_stop" and e.joint is not None and ranges is not None:
            angle = float(ranges[JOINT_NAMES.index(e.joint)][0 if e.end == "lo" else 1])
            open_at[e.joint] = len(out)
            out.append(StopInterval(e.joint, str(e.end), angle, e.t, t_end, False, e.rate_before, e.impact_loss,
                                    e.stop_impulse))
        elif e.kind == "joint_release" and e.joint is not None and e.joint in open_at:
            k = open_at.pop(e.joint)
            s = out[k]
            out[k] = StopInterval(s.joint, s.end, s.angle, s.t_start, e.t, True, s.rate_before, s.impact_loss,
                                  s.impulse)
    return tuple(out)


def _trajectory(d: Dict[str, Any], contact: FrictionContact, constraints: Sequence[Any],
                ranges: Optional[Sequence[Sequence[float]]]) -> ContactTrajectory:
    """The ContactTrajectory of the core's record ``d``."""
    from .limits_sim import Saturation

    events = tuple(ContactEvent(float(e["t"]), e["kind"], e["toe"], tuple(e["before"]), tuple(e["after"]),
                                float(e["impact_loss"]), np.asarray(e["impulses"]), e.get("joint"), e.get("end"),
                                float(e.get("rate_before", 0.0)), float(e.get("stop_impulse", 0.0)))
                   for e in d["events"])
    sat = Saturation._from_core(d["t"], d["saturated"], d["saturation_time"]) if "saturated" in d else None
    return ContactTrajectory(
        t=d["t"], q=d["q"], qd=d["qd"], qdd=d["qdd"], u=d["u"], multipliers=d["base"],
        toe_forces=np.asarray(d["forces"]), event="t_end", event_toe=None, event_time=float(d["t"][-1]),
        h=float(d["h"]), constraints=tuple(constraints),
        mode_codes=np.asarray(d["modes"]).astype(np.int8), contact=contact, contact_events=events,
        stops=_stop_intervals(events, float(d["t"][-1]), ranges), stop_torque=d.get("stop_torque"),
        u_demand=d.get("u_demand"), saturation=sat,
    )


def simulate_contact(robot: Any, q0: Any, qd0: Any, contact: FrictionContact, *, t_end: float, dt: float,
                     t0: float, constraints: Sequence[Any], torques: Any, stabilization: Optional[float],
                     project: bool, record_every: int, constraint_tol: float, energy_tol: float,
                     drive: Optional[tuple] = None, limits: Any = None,
                     apply_limits: Sequence[str] = ("stops", "torques")) -> ContactTrajectory:
    """The run of :meth:`flexspine.Robot.simulate` with ``contact=`` (arguments validated there).

    Parameters
    ----------
    robot : flexspine.Robot
    q0, qd0 : numpy.ndarray
        (12,) start state.
    contact : FrictionContact
    t_end, dt, t0, stabilization, project, record_every, constraint_tol, energy_tol
        As in :meth:`flexspine.Robot.simulate`.
    constraints : list of Constraint
        The rows held throughout (validated).
    torques : tuple
        ``(times, values)`` or ``(None, None)``.
    drive : tuple, optional
        Instead of ``torques``: a toe-force law's drive spec (``TakeoffPlan.drive(kp, kd)``),
        evaluated at every RK4 stage as if every contact toe were held where it is.
    limits : Limits, optional
        Joint ranges as stops and motor envelopes (module docstring); None: none.
    apply_limits : sequence of str, default ("stops", "torques")
        What of ``limits`` to apply.

    Returns
    -------
    ContactTrajectory
    """
    from . import _core
    from .constraints import specs

    args = limit_args(robot, limits, apply_limits)
    times, values = torques
    d = _core.simulate_friction(robot._model, list(q0), list(qd0), specs(constraints), list(contact.toe_indices),
                                contact.mu, times, values, t0, t_end, dt, stabilization, record_every, project,
                                constraint_tol, energy_tol, int(contact.max_events), drive, **args)
    return _trajectory(d, contact, constraints, args["stop_ranges"])


def simulate_contact_many(robot: Any, runs: Sequence[tuple], contact: FrictionContact, *, dt: float,
                          stabilization: Optional[float], project: bool, record_every: int, constraint_tol: float,
                          energy_tol: float, limits: Any = None,
                          apply_limits: Sequence[str] = ("stops", "torques")) -> List[ContactTrajectory]:
    """Independent friction runs in parallel in Rust (:meth:`flexspine.Robot.simulate_many` with ``contact=``).

    Parameters
    ----------
    robot : flexspine.Robot
    runs : sequence of tuple
        ``(q0, qd0, constraints (validated list), times, values, t0, t_end)`` per run.
    contact : FrictionContact
    dt, stabilization, project, record_every, constraint_tol, energy_tol
        As in :meth:`flexspine.Robot.simulate` (validated).
    limits, apply_limits
        As in :func:`simulate_contact`.

    Returns
    -------
    list of ContactTrajectory
        In the order of ``runs``; each the bits :func:`simulate_contact` gives it alone.
    """
    from . import _core
    from .constraints import specs

    args = limit_args(robot, limits, apply_limits)
    packed = [(list(q0), list(qd0), specs(cons), times, values, t0, t_end)
              for q0, qd0, cons, times, values, t0, t_end in runs]
    out = _core.simulate_friction_many(robot._model, packed, list(contact.toe_indices), contact.mu, dt, stabilization,
                                       record_every, project, constraint_tol, energy_tol, int(contact.max_events),
                                       **args)
    return [_trajectory(d, contact, r[2], args["stop_ranges"]) for d, r in zip(out, runs)]
