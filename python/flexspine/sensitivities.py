"""The record of a run's sensitivities (returned by :meth:`flexspine.Robot.simulate_sensitivities`).

The derivatives are computed in the Rust core (``rust/core/sensitivity.rs``); this module
only holds them. docs/derivatives.md ("Run sensitivities") gives the equations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, Optional

import numpy as np

from ._repr import short_repr

__all__ = ["RunSensitivities", "ImpactSensitivities", "DIRECTIONS", "ALL_DIRECTIONS"]

#: The directions a run is differentiated along by default.
DIRECTIONS = ("x0", "torques", "params", "points", "targets", "law", "t_end")
#: Every direction a run can be differentiated along: the defaults and a toe-force law's
#: frequency ``"omega"`` (docs/derivatives.md), asked for by name only.
ALL_DIRECTIONS = DIRECTIONS + ("omega",)


@dataclass(frozen=True)
class ImpactSensitivities:
    """The plastic impact that follows a touchdown, and its derivatives.

    Attributes
    ----------
    qd_minus : ndarray, shape (12,)
        The rates just before the impact.
    impulses : ndarray, shape (m,)
        The impulses of the rows of the landed set (the phase's rows, then the landed
        toe's x and y).
    dimpulses : dict of str to ndarray
        ``d impulses / d(direction)`` per direction, shape ``(m,) + shape of the direction``.
    dx_minus : dict of str to ndarray
        ``d(q, qd-) / d(direction)`` before the impact, shape ``(24,) + shape of the direction``.
    """

    qd_minus: np.ndarray
    impulses: np.ndarray
    dimpulses: Dict[str, np.ndarray]
    dx_minus: Dict[str, np.ndarray]

    def __repr__(self) -> str:
        return short_repr(self)


@dataclass(frozen=True)
class RunSensitivities:
    """The final state of one simulated phase and its exact derivatives.

    The derivatives are those of the discrete run (RK4 steps, projections, the event step
    of the integrator's event search), not of the ODE: they agree with central
    differences of whole runs to the differences' own error.

    Attributes
    ----------
    q, qd : ndarray, shape (12,)
        The final state (after the impact, if one was applied).
    event : str
        What ended the phase: ``"t_end"``, ``"touchdown"`` or ``"liftoff"``.
    event_toe : str or None
        The toe of the event.
    event_time : float
        The time the phase ended [s].
    h : float
        The step size [s].
    steps : int
        The steps taken (the event step included).
    dx : dict of str to ndarray
        ``d(q, qd) / d(direction)`` for each direction asked for: ``"x0"`` (24, 24),
        ``"torques"`` (24, K, 8) for a table of K rows, ``"params"`` (24, 18) in the order
        of ``flexspine.PARAMETER_NAMES``, ``"points"`` (24, T, 2) for the ground points of
        the T held toes (``ToeContact`` in the order of the constraints), ``"targets"``
        (24, J) for the targets of the joint rows (in the order of the constraints: a
        ``JointLock``'s angle, a harmonic ``JointTrajectory``'s offset, amplitude, omega
        and phase; a tabulated one's knot angles, then its knot rates), ``"t_end"`` (24,).
        A toe-force law's own numbers (``"law"`` in ``wrt``) come as ``"law_sin"`` (24, H, 2)
        and ``"law_cos"`` (24, H, 2), its force series' coefficients (harmonic, then x and
        y), ``"law_r0"`` and ``"law_v0"`` (24, 2), the reference's start CoM and velocity,
        and ``"law_gains"`` (24, 2), ``(k_p, k_d)``. For a per-stage torque table
        ``"torques"`` is (24, K, 8) over its K rows, for a toe-force law its swing
        feed-forward's table.
        Rows: the 12 coordinates, then the 12 rates.
    dt_event : dict of str to ndarray
        ``d event_time / d(direction)``, shaped as the direction (a float for ``"t_end"``):
        for a phase that ends at ``t_end``, 1 for ``"t_end"`` and 0 otherwise.
    impact : ImpactSensitivities or None
        The plastic impact after a touchdown, when asked for.
    landing_point : ndarray, shape (2,), or None
        For a phase ending in a touchdown: where the toe landed (the ground point of the
        next phase's ``ToeContact``).
    dlanding : dict of str to ndarray, or None
        ``d landing_point / d(direction)``, shape ``(2,) + shape of the direction``: with
        :attr:`dx` of this phase and ``"points"`` of the next, the chain rule through a
        touchdown.
    infeasible_reason : str
        Why the phase left the model's validity (as ``Trajectory.infeasible_reason`` of the
        same run: with a ``"touchdown"`` event, a watched free toe below the ground), ""
        if it did not. The derivatives of an infeasible run are those of the numbers
        computed, not of a physical motion.
    ground_pulls : bool
        True if the ground pulls a held toe at a recorded state of the run (as
        ``Trajectory.ground_pulls``).
    feasible : bool
        True when :attr:`infeasible_reason` is empty.
    """

    q: np.ndarray
    qd: np.ndarray
    event: str
    event_toe: Optional[str]
    event_time: float
    h: float
    steps: int
    dx: Dict[str, np.ndarray]
    dt_event: Dict[str, Any]
    impact: Optional[ImpactSensitivities]
    landing_point: Optional[np.ndarray] = None
    dlanding: Optional[Dict[str, np.ndarray]] = None
    infeasible_reason: str = ""
    ground_pulls: bool = False

    @property
    def feasible(self) -> bool:
        """True when the phase stayed in the model's validity (:attr:`infeasible_reason` is empty)."""
        return not self.infeasible_reason

    @classmethod
    def _from_core(cls, d: Dict[str, Any], infeasible_reason: str = "", ground_pulls: bool = False) -> "RunSensitivities":
        imp = d["impact"]
        impact = None if imp is None else ImpactSensitivities(
            qd_minus=imp["qd_minus"], impulses=imp["impulses"], dimpulses=dict(imp["dimpulses"]),
            dx_minus=dict(imp["dx_minus"]))
        dt_event = {k: (float(v) if np.ndim(v) == 0 else v) for k, v in d["dt_event"].items()}
        return cls(q=d["q"], qd=d["qd"], event=d["event"], event_toe=d["event_toe"], event_time=float(d["event_time"]),
                   h=float(d["h"]), steps=int(d["steps"]), dx=dict(d["dx"]), dt_event=dt_event, impact=impact,
                   landing_point=d["landing_point"], dlanding=None if d["dlanding"] is None else dict(d["dlanding"]),
                   infeasible_reason=infeasible_reason, ground_pulls=bool(ground_pulls))

    @property
    def x(self) -> np.ndarray:
        """The final state ``(q, qd)`` as one (24,) vector (the rows of :attr:`dx`)."""
        return np.concatenate([self.q, self.qd])

    def __repr__(self) -> str:
        return short_repr(self)
