"""Which motor limit a stride exceeds, where, and by how much (docs/stride.md, "Limits").

A stride is computed without torque saturation and measured against the robot's motors
(docs/model.md 10): the envelope of a joint's motor at speed omega allows

    |tau| <= tau_peak                                         braking (tau omega <= 0)
    |tau| <= min(tau_peak, tau_stall max(0, 1 - |omega| / omega_0))   driving

so a driving torque at or beyond the no-load speed omega_0 is never possible (usage inf),
and below it the torque line binds. :func:`motor_exceedances` names, for every leg motor
whose envelope the stride exceeds, the sample where it does so worst: the phase, the time,
the rate, the torque, and which part of the envelope binds (``"speed"``: driving at or past
omega_0; ``"torque"``: |tau| above the line or the peak). :func:`binding_limit` puts the
worst into one sentence, the reason a study gives for a stride it marks infeasible.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, List

import numpy as np

from .record import ACTUATORS

__all__ = ["MotorExceedance", "motor_exceedances", "binding_limit"]

_PHASE_WORDS = {"back_stance": "back stance", "flight_a": "flight A", "front_stance": "front stance",
                "flight_b": "flight B"}


@dataclass(frozen=True)
class MotorExceedance:
    """The worst sample of one actuator beyond its motor's envelope.

    Attributes
    ----------
    actuator : str
        The actuator (:data:`flexspine.stride.ACTUATORS`).
    phase : str
        The phase of the stride (``"back_stance"``, ``"flight_a"``, ``"front_stance"``, ``"flight_b"``).
    time : float
        Time from the phase's start [s].
    rate, torque : float
        The joint's rate [rad/s] and torque [N m] there.
    no_load_speed, peak_torque : float
        The motor's omega_0 [rad/s] and tau_peak [N m].
    usage : float
        |tau| over the envelope's bound (> 1; inf when driving at or past omega_0).
    kind : str
        ``"speed"`` (driving at or past the no-load speed) or ``"torque"``.
    speed_share : float
        The stride's largest |rate| of this joint while driving, over omega_0 (how far the
        joint runs past its no-load speed; < 1 when the torque binds).
    """

    actuator: str
    phase: str
    time: float
    rate: float
    torque: float
    no_load_speed: float
    peak_torque: float
    usage: float
    kind: str
    speed_share: float

    def describe(self) -> str:
        """One sentence on the exceedance.

        Returns
        -------
        str
            What exceeds the envelope, by how much, where and when.

        Examples
        --------
        >>> e = MotorExceedance("a_kFL", "front_stance", 0.066, 14.2, -0.17, 13.81, 240.6, math.inf, "speed", 1.03)
        >>> e.describe().split(", in ")[0]
        "a_kFL drives at 14.2 rad/s, past its motor's no-load speed 13.81 rad/s (1.03 x; torque -0.17 N m)"
        """
        where = f"in the {_PHASE_WORDS.get(self.phase, self.phase)}, {1e3 * self.time:.0f} ms in"
        if self.kind == "speed":
            return (f"{self.actuator} drives at {abs(self.rate):.3g} rad/s, past its motor's no-load speed "
                    f"{self.no_load_speed:.4g} rad/s ({self.speed_share:.2f} x; torque {self.torque:.3g} N m), {where}")
        return (f"{self.actuator} asks {abs(self.torque):.3g} N m at {self.rate:.3g} rad/s, {self.usage:.3g} x its "
                f"motor's envelope (peak {self.peak_torque:.4g} N m), {where}")


def motor_exceedances(robot: Any, record: Any) -> List[MotorExceedance]:
    """Every leg motor whose envelope a stride exceeds, worst first.

    Parameters
    ----------
    robot : flexspine.Robot
        The robot whose ``limits`` give the motors (none: an empty list).
    record : flexspine.stride.StrideRecord
        A stride's record with its torques (a map evaluated with the energy book).

    Returns
    -------
    list of MotorExceedance
        One per actuator beyond its envelope, sorted by usage (speed exceedances by how far
        past omega_0), the worst first.

    Examples
    --------
    >>> import flexspine
    >>> from flexspine.stride import SectionState, StrideParams, stride_map
    >>> z = SectionState(0.0, 0.0, 3.4907, 2.4435, -0.0724, -1.4564, 0.0, 0.0, 0.0, 0.0, 2.7466, -11.286)
    >>> p = StrideParams(0.1714, 51.9702, 160.3628, 0.074, -15.724, 88.707, 2.2686, 4.312, 1.725,
    ...                  -0.0724, -1.4564, 0.31, 0.397, 1.027, 0.951)
    >>> robot = flexspine.Robot.bqr3()
    >>> _, rec = stride_map(robot, z, p, spine="rigid")
    >>> worst = motor_exceedances(robot, rec)[0]
    >>> worst.actuator, worst.kind
    ('a_hBL', 'speed')
    """
    lim = getattr(robot, "limits", None)
    if lim is None:
        return []
    out: List[MotorExceedance] = []
    for k, name in enumerate(ACTUATORS[:8]):
        motor = lim[name].motor
        if motor is None:
            continue
        best = None
        top_speed = 0.0
        for ph in record.phases:
            tau = np.asarray(ph.torques)[:, k]
            col = 4 + k
            w = np.asarray(ph.qd)[:, col]
            u = np.asarray(motor.usage(tau, w), dtype=float)
            driving = tau * w > 0.0
            if np.any(driving):
                top_speed = max(top_speed, float(np.max(np.abs(w[driving]))))
            if not np.any(u > 1.0):
                continue
            i = int(np.argmax(np.where(np.isinf(u), np.abs(w) * 1e6, u)))
            key = (math.inf if math.isinf(u[i]) else 0.0, abs(float(w[i])) if math.isinf(u[i]) else float(u[i]))
            if best is None or key > best[0]:
                best = (key, ph, i, float(u[i]))
        if best is None:
            continue
        _, ph, i, usage = best
        w_i, tau_i = float(ph.qd[i, 4 + k]), float(ph.torques[i, k])
        kind = "speed" if (math.isinf(usage) or abs(w_i) >= motor.no_load_speed) and tau_i * w_i > 0 else "torque"
        out.append(MotorExceedance(actuator=name, phase=ph.name, time=float(ph.t[i] - ph.t[0]), rate=w_i,
                                   torque=tau_i, no_load_speed=float(motor.no_load_speed),
                                   peak_torque=float(motor.peak_torque), usage=usage, kind=kind,
                                   speed_share=top_speed / float(motor.no_load_speed)))
    out.sort(key=lambda e: (e.kind == "speed", e.speed_share if e.kind == "speed" else e.usage), reverse=True)
    return out


def binding_limit(robot: Any, record: Any) -> str:
    """The worst motor exceedance of a stride in one sentence, with the count of the others ("" when none).

    Parameters
    ----------
    robot : flexspine.Robot
        The robot.
    record : flexspine.stride.StrideRecord
        The stride's record.

    Returns
    -------
    str
        ``"<the worst>; N more motors beyond their envelopes"`` or ``""``.

    Examples
    --------
    >>> import flexspine
    >>> from flexspine.stride import SectionState, StrideParams, stride_map
    >>> z = SectionState(0.0, 0.0, 3.4907, 2.4435, -0.0724, -1.4564, 0.0, 0.0, 0.0, 0.0, 2.7466, -11.286)
    >>> p = StrideParams(0.1714, 51.9702, 160.3628, 0.074, -15.724, 88.707, 2.2686, 4.312, 1.725,
    ...                  -0.0724, -1.4564, 0.31, 0.397, 1.027, 0.951)
    >>> robot = flexspine.Robot.bqr3()
    >>> binding_limit(robot, stride_map(robot, z, p, spine="rigid")[1]).startswith("a_hBL drives at")
    True
    """
    found = motor_exceedances(robot, record)
    if not found:
        return ""
    more = len(found) - 1
    return found[0].describe() + (f"; {more} more motor{'s' if more > 1 else ''} beyond {'their' if more > 1 else 'its'} "
                                  "envelope" if more else "")
