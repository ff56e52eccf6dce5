"""The summary records of the paper's method and of the full model (one dataclass each).

:class:`FlightSummary` holds the scalars every take-off-and-flight method gives;
:class:`PaperSummary` is what ``flexible.paper_synthesis`` and ``flexible.paper_rigid``
give (the rigid plan's or eq. 24-26's take-off and the eq. 9 flight), :class:`FullModelSummary`
what ``flexible.full_method`` gives of a simulated 12-DOF run (docs/model.md step 10 and
section 7).  The fields, their units and meanings are declared once here
(:func:`flexspine.numerics.records.quantity`), and the sweep's columns and the report read them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

from ..numerics.records import NOT_GIVEN, SummaryRecord, quantity

__all__ = ["FlightSummary", "PaperSummary", "FullModelSummary"]


@dataclass(repr=False, eq=True)
class FlightSummary(SummaryRecord):
    """The scalars every method gives of its take-off and flight (``method_summary``).

    Forces are in units of the trunk weight m0 g (as the paper's Fig. 13), angles in
    degrees, energies in J at the start of the take-off (``_ST``), at lift-off (``_LO``)
    and at the end of the flight (``_end``).  The CoM is the trunk's (eq. 1).  Each field's
    unit and meaning are in its metadata (``FlightSummary.units()``, docs/outputs.md).

    Examples
    --------
    >>> s = FlightSummary(v_LOx=4.7, v_LOy=1.4, apex_height=0.62)
    >>> s.v_LOy, s["apex_height"], "T_TO" in s
    (1.4, 0.62, False)
    >>> s
    FlightSummary(v_LOx=4.7, v_LOy=1.4, apex_height=0.62, fields='3 of 45')
    """

    T_TO: float = quantity("s", "take-off duration")
    x_ST: float = quantity("m", "trunk CoM at touch-down, x")
    y_ST: float = quantity("m", "trunk CoM at touch-down, y")
    x_LO: float = quantity("m", "trunk CoM at lift-off, x")
    y_LO: float = quantity("m", "trunk CoM at lift-off, y")
    v_LOx: float = quantity("m/s", "trunk CoM velocity at lift-off (the flight's first sample), x")
    v_LOy: float = quantity("m/s", "trunk CoM velocity at lift-off (the flight's first sample), y")
    apex_height: float = quantity("m", "highest trunk CoM over take-off and flight")
    takeoff_distance: float = quantity("m", "trunk CoM travel in x during the take-off")
    flight_distance: float = quantity("m", "trunk CoM travel in x during the flight")
    flight_duration: float = quantity("s", "flight duration")
    landing_x: float = quantity("m", "trunk CoM at the end of the flight, x")
    landing_y: float = quantity("m", "trunk CoM at the end of the flight, y")
    landing_phi_B_deg: float = quantity("deg", "rear trunk pitch at the end of the flight")
    landing_phi_F_deg: float = quantity("deg", "front trunk pitch at the end of the flight")
    liftoff_phi_B_deg: float = quantity("deg", "rear trunk pitch at lift-off")
    peak_lambda_x_pos: float = quantity("m0 g", "largest ground force lambda_x")
    peak_lambda_x_neg: float = quantity("m0 g", "smallest ground force lambda_x")
    peak_lambda_y: float = quantity("m0 g", "largest ground force lambda_y")
    min_lambda_y: float = quantity("m0 g", "smallest ground force lambda_y (< 0: the ground pulls)")
    impulse_x: float = quantity("N s", "ground impulse over the take-off, x")
    impulse_y: float = quantity("N s", "ground impulse over the take-off, y")
    friction_ratio: float = quantity("1", "friction needed: peak |lambda_x| / lambda_y over lambda_y > 0")
    friction_ratio_loaded: float = quantity("1", "the same over lambda_y >= 10 % of its peak")
    min_vx_takeoff: float = quantity("m/s", "lowest trunk CoM v_x during the take-off")
    vx_dip: float = quantity("m/s", "v_STx minus the lowest v_x (the loss after touch-down, paper 4.2)")
    peak_vy_takeoff: float = quantity("m/s", "largest trunk CoM v_y during the take-off")
    peak_force_norm: float = quantity("m0 g", "largest |lambda|")
    E_kin_ST: float = quantity("J", "kinetic energy at touch-down")
    E_kin_LO: float = quantity("J", "kinetic energy at lift-off")
    E_total_ST: float = quantity("J", "total energy at touch-down")
    E_total_LO: float = quantity("J", "total energy at lift-off")
    E_total_end: float = quantity("J", "total energy at the end of the flight")
    E_spring_ST: float = quantity("J", "spine spring energy at touch-down")
    W_torques: float = quantity("J", "work of the joint torques over the take-off")
    W_constraints: float = quantity("J", "work of the constraint forces over the take-off")
    W_ground: float = quantity("J", "work of the ground force over the take-off")
    energy_residual_LO: float = quantity("J", "energy balance residual at lift-off")
    energy_residual_max: float = quantity("J", "largest |energy balance residual| over take-off and flight")
    flight_end: str = quantity("", "what ended the flight: com_criterion, touchdown, cap or no_liftoff")
    # the verdict (docs/model.md section 10): set by the study that checks the run
    feasible: Optional[bool] = quantity("", "the run stays in the model's validity and the robot's limits",
                                        column="verdict")
    infeasible_reason: Optional[str] = quantity("", "why not ('' when feasible)", column="verdict")
    friction_ratio_high: float = quantity("1", "friction needed over the high-force part of the take-off",
                                          column=False)
    friction_bounded: bool = quantity("", "the friction needed is bounded (lambda_y stays > 0 where it counts)",
                                      column=False)
    friction_note: str = quantity("", "why the friction needed is unbounded ('' when bounded)", column=False)

    @property
    def verdict(self) -> Tuple[bool, str]:
        """``(feasible, infeasible_reason)``: a run without a verdict counts as feasible, with no reason.

        Returns
        -------
        (bool, str)

        Examples
        --------
        >>> FlightSummary().verdict, FlightSummary(feasible=False, infeasible_reason="cap").verdict
        ((True, ''), (False, 'cap'))
        """
        ok = True if self.feasible is NOT_GIVEN else bool(self.feasible)
        return ok, ("" if self.infeasible_reason is NOT_GIVEN else str(self.infeasible_reason))


@dataclass(repr=False, eq=True)
class PaperSummary(FlightSummary):
    """The paper's method (eq. 24-26 and eq. 9, or the rigid plan for the rigid trunk).

    Beyond :class:`FlightSummary`: eq. 26's swing term, the momentum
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

    Beyond :class:`FlightSummary`: the lift-off impact, the touch-down,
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
