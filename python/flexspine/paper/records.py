"""The summary records of the paper's method and of the full model (one dataclass each).

:class:`PaperSummary` is what ``flexible.paper_synthesis`` and ``flexible.paper_rigid``
give (the rigid plan's or eq. 24-26's take-off and the eq. 9 flight), :class:`FullModelSummary`
what ``flexible.full_method`` gives of a simulated 12-DOF run (docs/model.md step 10 and
section 7).  Both extend :class:`flexspine._record.FlightSummary`; the fields, their units
and meanings are declared once here, and the sweep's columns and the report read them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from .._record import FlightSummary, quantity

__all__ = ["PaperSummary", "FullModelSummary"]


@dataclass(repr=False, eq=True)
class PaperSummary(FlightSummary):
    """The paper's method (eq. 24-26 and eq. 9, or the rigid plan for the rigid trunk).

    Beyond :class:`~flexspine._record.FlightSummary`: eq. 26's swing term, the momentum
    ``m_bF v*_bF`` no external impulse supplies, and the CoM shift it adds by lift-off
    (0 for the rigid trunk).

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5, flexible_flight
    >>> s = flexible_flight(table5()[0], math.radians(-25), dt=1e-3).paper.summary
    >>> type(s).__name__, s.flight_end, s.swing_momentum_peak > 0.0
    ('PaperSummary', 'com_criterion', True)
    """

    swing_momentum_peak: float = quantity("kg m/s", "eq. 26's swing momentum m_bF |v*_bF|, its peak over the take-off")
    swing_shift_x: float = quantity("m", "trunk CoM shift by eq. 26's swing term at lift-off, x")
    swing_shift_y: float = quantity("m", "trunk CoM shift by eq. 26's swing term at lift-off, y")


@dataclass(repr=False, eq=True)
class FullModelSummary(FlightSummary):
    """The simulated 12-DOF model: take-off, plastic lift-off, flight to touch-down.

    Beyond :class:`~flexspine._record.FlightSummary`: the lift-off impact, the touch-down,
    the front toes against the ground, the stance's drift and spine tracking, peak torques.

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5, flexible_flight
    >>> s = flexible_flight(table5()[0], math.radians(-25), dt=1e-3).full.summary
    >>> type(s).__name__, s.flight_end, s.left_ground
    ('FullModelSummary', 'touchdown', True)
    """

    v_LOx_before_impact: float = quantity("m/s", "trunk CoM velocity before the lift-off impact, x")
    v_LOy_before_impact: float = quantity("m/s", "trunk CoM velocity before the lift-off impact, y")
    impact_energy_loss: float = quantity("J", "kinetic energy the plastic lift-off lock takes")
    touchdown_toe: Optional[str] = quantity("", "the toe that touches down first (None: no touch-down)")
    touchdown_time: float = quantity("s", "time of the touch-down (nan: none)")
    com_criterion_time: float = quantity("s", "time the trunk CoM is back at y_LO + y_LA (the paper's end)")
    front_toe_below: bool = quantity("", "a front toe below the ground during the take-off")
    front_toe_min_height: float = quantity("m", "lowest front toe during the take-off")
    front_toe_below_at_start: bool = quantity("", "a front toe below the ground at touch-down")
    front_toe_below_fraction: float = quantity("1", "fraction of the take-off samples with a front toe below")
    front_toe_below_at_liftoff: bool = quantity("", "a front toe below the ground at lift-off")
    front_toe_below_flight: bool = quantity("", "a front toe below the ground during the flight")
    left_ground: bool = quantity("", "the back toes leave the ground after the lift-off impact")
    back_toe_vy_after_impact: float = quantity("m/s", "largest back-toe v_y after the lift-off impact")
    toe_drift: float = quantity("m", "largest back-toe distance from its stance point")
    spine_error: float = quantity("rad", "largest spine error against eq. 22 (nan: passive spine)")
    peak_spine_torque: float = quantity("N m", "largest |spine actuator torque| beyond the spring")
    spine_angle_LO_deg: float = quantity("deg", "spine angle at lift-off")
    peak_back_hip_torque: float = quantity("N m", "largest |back hip torque|")
    peak_back_knee_torque: float = quantity("N m", "largest |back knee torque|")
    spine: str = quantity("", "spine during the take-off: prescribed, passive or locked", column=False)
    torques: str = quantity("", "inverse dynamics of u_rigid: fourier or newton", column=False)
