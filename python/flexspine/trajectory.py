"""The record of one simulated phase (returned by :meth:`flexspine.Robot.simulate`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from .constraints import Constraint, toe_rows


@dataclass(frozen=True)
class Trajectory:
    """One RK4 phase. ``n`` recorded states; arrays row per state.

    Attributes
    ----------
    t : (n,) times [s]
    q, qd, qdd : (n, 12) coordinates, velocities, accelerations (MODEL.md section 2 order)
    u : (n, 8) joint torques applied [N m]
    multipliers : (n, m) constraint multipliers in the order of ``constraints`` (2 per toe,
        1 per joint): ``M qdd + C + G = B u + sum A_k^T mu_k``
    toe_forces : (n, 4, 2) ground force on each held toe (zero rows for free toes) [N]
    event : ``"t_end"``, ``"touchdown"`` or ``"liftoff"``: what ended the phase
    event_toe : the toe of a touchdown/lift-off event, else None
    event_time : time the phase ended [s]
    h : the RK4 step used [s]
    constraints : the constraints the phase was simulated with
    ground_pulls : True if the ground pulls a held toe down (normal force lambda_y < 0)
        at some recorded state (see :attr:`pulling_toes`): the phase is then not a
        physical stance (with ``events=("liftoff",)`` the toe would have lifted off)
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    u: np.ndarray
    multipliers: np.ndarray
    toe_forces: np.ndarray
    event: str
    event_toe: Optional[str]
    event_time: float
    h: float
    constraints: tuple

    @classmethod
    def _from_core(cls, d: dict, constraints: Sequence[Constraint]) -> "Trajectory":
        n = d["t"].shape[0]
        forces = np.zeros((n, 4, 2))
        for toe, r in toe_rows(constraints).items():
            forces[:, toe, :] = d["multipliers"][:, r:r + 2]
        return cls(
            t=d["t"], q=d["q"], qd=d["qd"], qdd=d["qdd"], u=d["u"],
            multipliers=d["multipliers"], toe_forces=forces, event=d["event"],
            event_toe=d["event_toe"], event_time=float(d["event_time"]), h=float(d["h"]),
            constraints=tuple(constraints),
        )

    @property
    def pulling_toes(self) -> tuple:
        """Names of the held toes whose normal force is negative (beyond round-off:
        below -1e-9 of the largest ground force of the phase) at some recorded state;
        the lift-off state that ends a ``"liftoff"`` phase (lambda_y = 0) is not counted."""
        from .constraints import TOE_NAMES

        held = sorted(toe_rows(self.constraints))
        if not held or len(self) == 0:
            return ()
        fy = self.toe_forces[:, :, 1]
        if self.event == "liftoff":
            fy = fy[:-1]
        if fy.shape[0] == 0:
            return ()
        scale = max(1.0, float(np.max(np.abs(self.toe_forces))))
        return tuple(TOE_NAMES[k] for k in held if bool(np.any(fy[:, k] < -1e-9 * scale)))

    @property
    def ground_pulls(self) -> bool:
        """True if a held toe is pulled into the ground (see :attr:`pulling_toes`)."""
        return bool(self.pulling_toes)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def final_state(self):
        """(q, qd) at the end of the phase."""
        return self.q[-1].copy(), self.qd[-1].copy()
