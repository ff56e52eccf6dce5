"""A run with unilateral Coulomb toes (docs/contact.md): :meth:`flexspine.Robot.simulate`
with ``contact=FrictionContact(...)`` returns a :class:`ContactTrajectory`.

The run itself is the Rust core's (``rust/core/friction.rs``): RK4 with the contact modes
fixed between events, each event located in time by the integrator's Illinois step
refinement, a frictional impact at every touch-down and a new mode selection after every
event. This module converts its record.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional, Sequence, Tuple

import numpy as np

from .constraints import CONTACT_MODES, TOE_NAMES, FrictionContact
from .trajectory import Trajectory

__all__ = ["ContactEvent", "ContactTrajectory", "simulate_contact"]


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
        slipping toe's sliding velocity reached 0).
    toe : str or None
        The toe whose event it is (None at the start).
    before, after : tuple of str
        The modes of FL, FR, BL, BR before and after.
    impact_loss : float
        Kinetic energy the impact dissipated [J] (0 without an impact).
    impulses : numpy.ndarray
        (4, 2) the impact's impulses on the toes [N s].
    """

    t: float
    kind: str
    toe: Optional[str]
    before: Tuple[str, ...]
    after: Tuple[str, ...]
    impact_loss: float
    impulses: np.ndarray

    def __repr__(self) -> str:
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
        The mode changes, in time order (the first is the start).
    """

    mode_codes: Optional[np.ndarray] = None
    contact: Optional[FrictionContact] = None
    contact_events: Tuple[ContactEvent, ...] = ()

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
        """Kinetic energy all frictional impacts of the run dissipated [J]."""
        return float(sum(e.impact_loss for e in self.contact_events))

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
        return text + ")"


def simulate_contact(robot: Any, q0: Any, qd0: Any, contact: FrictionContact, *, t_end: float, dt: float,
                     t0: float, constraints: Sequence[Any], torques: Any, stabilization: Optional[float],
                     project: bool, record_every: int, constraint_tol: float, energy_tol: float,
                     drive: Optional[tuple] = None) -> ContactTrajectory:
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

    Returns
    -------
    ContactTrajectory
    """
    from . import _core
    from .constraints import specs

    times, values = torques
    d = _core.simulate_friction(robot._model, list(q0), list(qd0), specs(constraints), list(contact.toe_indices),
                                contact.mu, times, values, t0, t_end, dt, stabilization, record_every, project,
                                constraint_tol, energy_tol, int(contact.max_events), drive)
    events = tuple(ContactEvent(float(e["t"]), e["kind"], e["toe"], tuple(e["before"]), tuple(e["after"]),
                                float(e["impact_loss"]), np.asarray(e["impulses"])) for e in d["events"])
    return ContactTrajectory(
        t=d["t"], q=d["q"], qd=d["qd"], qdd=d["qdd"], u=d["u"], multipliers=d["base"],
        toe_forces=np.asarray(d["forces"]), event="t_end", event_toe=None, event_time=float(d["t"][-1]),
        h=float(d["h"]), constraints=tuple(constraints),
        mode_codes=np.asarray(d["modes"]).astype(np.int8), contact=contact, contact_events=events,
    )
