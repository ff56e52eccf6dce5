"""The record of one stride: phases, events, impulses, energy book (docs/stride.md)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Dict, Optional, Tuple

import numpy as np

__all__ = ["ACTUATORS", "PhaseRecord", "ImpactRecord", "StanceRecord", "EnergyBook", "StrideRecord"]

#: The nine actuators of the energy book, in column order: the eight leg joints
#: (docs/model.md section 2 order) and the spine actuator (the torque beyond the spring).
ACTUATORS = ("a_hFL", "a_kFL", "a_hFR", "a_kFR", "a_hBL", "a_kBL", "a_hBR", "a_kBR", "phi_S")


@dataclasses.dataclass(frozen=True)
class PhaseRecord:
    """One continuous phase of the stride.

    Attributes
    ----------
    name : str
        ``"back_stance"``, ``"flight_a"``, ``"front_stance"`` or ``"flight_b"``.
    t : ndarray, shape (n,)
        Stride time [s] (0 at the section).
    q, qd : ndarray, shape (n, 12)
        State [m, rad; m/s, rad/s].
    torques : ndarray, shape (n, 9)
        Actuator torques in :data:`ACTUATORS` order [N m]: stance legs from the toe-force
        law, swing joints and a locked spine from their constraint multipliers.
    toe_forces : ndarray, shape (n, 4, 2)
        Ground force on each toe FL, FR, BL, BR [N] (zero when not held).
    energy : ndarray, shape (n,)
        Total energy T + V (spring included) [J].
    work : ndarray, shape (9,)
        Work of each actuator over the phase [J] (cubic quadrature of torque x rate).
    """

    name: str
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    torques: np.ndarray
    toe_forces: np.ndarray
    energy: np.ndarray
    work: np.ndarray

    @property
    def duration(self) -> float:
        """Length of the phase [s]."""
        return float(self.t[-1] - self.t[0])


@dataclasses.dataclass(frozen=True)
class ImpactRecord:
    """A plastic touch-down impact onto a pair of toes.

    Attributes
    ----------
    pair : str
        ``"front"`` or ``"back"``: the arriving pair.
    t : float
        Stride time [s].
    q : ndarray, shape (12,)
        Configuration at the impact.
    qd_minus, qd_plus : ndarray, shape (12,)
        Velocities before and after.
    toe_impulse : ndarray, shape (2,)
        Impulse of the ground on the pair (sum of its two toes) [N s]; y >= 0.
    energy_change : float
        E+ - E- [J] (= ``toe_work + servo_work + spine_work``).
    toe_work : float
        Work of the ground impulses [J], <= 0: the impact loss.
    servo_work : float
        Work of the swing joints' impulsive torques (the ideal servos hold their rates
        through the impact; a rigid or an actuated spine's row is counted here too) [J].
    friction_ratio : float
        |toe impulse x| / toe impulse y.
    contact : str, default "bilateral"
        The impact's ground: ``"bilateral"`` (two pins) or ``"friction"`` (the frictional
        plastic impact, docs/stride.md "Ground contact").
    modes : tuple of str, default ()
        ``"friction"``: the pair's modes in the impact's last segment (``"stick"``).
    slid : bool or None, default None
        ``"friction"``: True if the toes slid during the impact (the pinned impact's impulse
        is outside the friction cone, and the result differs from it); None for pins.
    spine_work : float, default 0
        ``impact_spine="locked"``: work of the passive spine's locking impulse,
        ``Lambda_S (qd_3- + qd_3+) / 2 = Lambda_S qd_3- / 2`` [J] (the spine's stopped relative
        motion, an impact loss beside the ground's; docs/stride.md "The spine in the
        impacts"); 0 with a free spine.
    """

    pair: str
    t: float
    q: np.ndarray
    qd_minus: np.ndarray
    qd_plus: np.ndarray
    toe_impulse: np.ndarray
    energy_change: float
    toe_work: float
    servo_work: float
    friction_ratio: float
    contact: str = "bilateral"
    modes: Tuple[str, ...] = ()
    slid: Optional[bool] = None
    spine_work: float = 0.0


@dataclasses.dataclass(frozen=True)
class StanceRecord:
    """A stance's planned ground force.

    Attributes
    ----------
    pair : str
        ``"back"`` or ``"front"``.
    t_touchdown, t_liftoff : float
        Stride times of the stance's start (the touch-down impact, 0 for the back
        stance) and its lift-off [s].
    impulse : ndarray, shape (2,)
        Planned impulse of the ground force [N s] (the parameters').
    planned : flexspine.takeoff.forces.PlannedForce
        The planned force (time from the stance's start).
    friction : flexspine.takeoff.forces.FrictionDemand
        Exact friction demand of the planned force.
    peak_normal_force : float
        Largest planned lambda_y [N].
    contact : str, default "bilateral"
        The stance toes' ground: ``"bilateral"`` (held by ToeContact rows) or
        ``"friction"`` (unilateral Coulomb toes, docs/stride.md "Ground contact").
    demand : float, default nan
        The friction demand as run: the largest ``|lambda_x| / lambda_y`` of the pair's toes
        over the recorded states (forces below 1e-6 of the largest left out).
    t_demand : float, default nan
        Stride time of ``demand`` [s].
    stuck : bool or None, default None
        ``"friction"``: True if the pair's toes were in the stick mode at every recorded
        state at which the ground pushed them; None for held toes.
    """

    pair: str
    t_touchdown: float
    t_liftoff: float
    impulse: np.ndarray
    planned: Any
    friction: Any
    peak_normal_force: float
    contact: str = "bilateral"
    demand: float = math.nan
    t_demand: float = math.nan
    stuck: Optional[bool] = None


@dataclasses.dataclass(frozen=True)
class EnergyBook:
    """Energy per stride: ``E_end - E_start = W_act + W_impact + W_damping`` (docs/stride.md).

    Attributes
    ----------
    E_start, E_end : float
        Total energy at the section and at the next section [J].
    actuator_work : ndarray, shape (9,)
        Work of each actuator over the continuous phases [J], :data:`ACTUATORS` order.
    positive_work, absolute_work : float
        Sum over actuators of the integral of max(P, 0), of |P| [J].
    impact_servo_work : float
        Work of the swing joints' impulsive torques at the two impacts [J].
    impact_loss : float
        Work of the ground impulses at the two impacts [J], <= 0, and, with
        ``impact_spine="locked"``, of the passive spine's locking impulses (``impact_spine_loss``).
    damping : float
        Work of the spine damper over the four phases, ``-int c_s qd_3^2 dt`` [J] (<= 0;
        0 without a damper, ``c_s = 0``; docs/damper.md).
    spring_start, spring_end : float
        Spring energy k_s phi_S^2 / 2 at the two sections [J].
    residual : float
        ``E_end - E_start - (sum(actuator_work) + impact_servo_work + impact_loss + damping)``
        [J]: integration round-off.
    cost_of_transport, cost_of_transport_absolute : float
        ``positive_work / (m_tot g L)`` and ``absolute_work / (m_tot g L)``, L the stride length.
    electrical_work : float
        Sum over the leg motors of the integral of max(P_el, 0), ``P_el = (tau / K_t)^2 R +
        tau omega`` (docs/model.md 10; no credit for regeneration) [J]; nan when the robot
        has no limits or a leg motor has no electrical model.
    cost_of_transport_electrical : float
        ``electrical_work / (m_tot g L)`` (nan as above).
    impact_spine_loss : float, default 0
        The share of ``impact_loss`` that the passive spine's locking impulses do at the two
        impacts (``ImpactRecord.spine_work``) [J]; 0 with a free spine.
    """

    E_start: float
    E_end: float
    actuator_work: np.ndarray
    positive_work: float
    absolute_work: float
    impact_servo_work: float
    impact_loss: float
    damping: float
    spring_start: float
    spring_end: float
    residual: float
    cost_of_transport: float
    cost_of_transport_absolute: float
    electrical_work: float
    cost_of_transport_electrical: float
    impact_spine_loss: float = 0.0

    @property
    def work_by_actuator(self) -> Dict[str, float]:
        """``actuator_work`` by name."""
        return {n: float(w) for n, w in zip(ACTUATORS, self.actuator_work)}

    @property
    def scale(self) -> float:
        """The book's energy scale: the largest of |E_start|, |E_end|, the absolute work and
        |impact loss| [J] (the residual's tolerance is relative to it)."""
        return float(max(abs(self.E_start), abs(self.E_end), self.absolute_work, abs(self.impact_loss), 1.0))


@dataclasses.dataclass(frozen=True)
class StrideRecord:
    """Everything one stride did (:func:`flexspine.stride.map.stride_map`).

    Attributes
    ----------
    z_start, z_end : SectionState
        The section states at the start and the end.
    phases : tuple of PhaseRecord
        back stance, flight A, front stance, flight B.
    impacts : tuple of ImpactRecord
        The front and the back touch-down.
    stances : tuple of StanceRecord
        The back and the front stance.
    energy : EnergyBook
    stride_length : float
        Advance of the back toes [m].
    stride_time : float
        [s].
    average_speed : float
        ``stride_length / stride_time`` [m/s].
    peak_torques : ndarray, shape (9,)
        Largest |torque| of each actuator [N m].
    spine : str
        ``"passive"``, ``"rigid"`` or ``"actuated"``.
    dt : float
        Largest RK4 step [s].
    torque_usage : ndarray, shape (9,)
        Largest ratio of |torque| to the motor's torque-speed envelope per actuator over the
        stride (> 1: beyond it); nan for a rigid or passive spine (a lock or a spring, no
        motor) and where the robot has no limits or the joint no motor.
    flags : tuple of str
        Limits the stride exceeds (a friction demand beyond the robot's toe mu, a torque
        beyond a motor's envelope, a joint beyond its range: the model does not saturate
        or stop, so such a stride is reported, not limited) and other notes.
    contact : str, default "bilateral"
        The ground of the stances and touch-downs (``stride_map``'s ``contact``).
    """

    z_start: Any
    z_end: Any
    phases: Tuple[PhaseRecord, ...]
    impacts: Tuple[ImpactRecord, ...]
    stances: Tuple[StanceRecord, ...]
    energy: EnergyBook
    stride_length: float
    stride_time: float
    average_speed: float
    peak_torques: np.ndarray
    spine: str
    dt: float
    torque_usage: np.ndarray
    flags: Tuple[str, ...]
    contact: str = "bilateral"

    @property
    def friction_demand(self) -> float:
        """The stride's friction demand: the largest of the stances' run demand
        (``StanceRecord.demand``) and the touch-down impulses' ``|P_x| / P_y``
        (``ImpactRecord.friction_ratio``). Under ``contact="friction"`` a pinned stride runs
        unchanged on toes of any mu above it (docs/stride.md, "Ground contact")."""
        values = [st.demand for st in self.stances] + [im.friction_ratio for im in self.impacts]
        return float(max(v for v in values if not math.isnan(v)))

    @property
    def t_liftoff_back(self) -> float:
        """Back lift-off [s]."""
        return self.stances[0].t_liftoff

    @property
    def t_touchdown_front(self) -> float:
        """Front touch-down [s]."""
        return self.impacts[0].t

    @property
    def t_liftoff_front(self) -> float:
        """Front lift-off [s]."""
        return self.stances[1].t_liftoff

    @property
    def t_touchdown_back(self) -> float:
        """Back touch-down (the next section) [s]."""
        return self.impacts[1].t

    def phase(self, name: str) -> PhaseRecord:
        """The phase called ``name``.

        Parameters
        ----------
        name : str
            ``"back_stance"``, ``"flight_a"``, ``"front_stance"`` or ``"flight_b"``.

        Returns
        -------
        PhaseRecord

        Raises
        ------
        ValueError
            For another name.

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.stride import SectionState, StrideParams, stride_map
        >>> z = SectionState(0.0, 0.0, 3.4907, 2.4435, -0.0724, -1.4564, 0.0, 0.0, 0.0, 0.0, 2.7466, -11.286)
        >>> p = StrideParams(0.1714, 51.9702, 160.3628, 0.074, -15.724, 88.707, 2.2686, 4.312, 1.725,
        ...                  -0.0724, -1.4564, 0.31, 0.397, 1.027, 0.951)
        >>> _, rec = stride_map(flexspine.Robot.bqr3(), z, p, spine="rigid")
        >>> round(rec.phase("front_stance").duration, 6)
        0.074
        """
        for p in self.phases:
            if p.name == name:
                return p
        raise ValueError(f"no phase {name!r}; phases: {[p.name for p in self.phases]}")
