"""The paper's flight-phase parameterisation (Jiang et al., section 3), as docs/model.md section 6 reads it.

One module per step, named after the paper's equations:

========================  ==========================================================
module                    equations
========================  ==========================================================
``table5``                Table 5 (the four cases, spine angles)
``gait``                  eq. 10-11 (gait laws, take-off duration)
``flight``                eq. 9 (ballistic flight), eq. 12-13 (impulses)
``rigid``                 eq. 16 (take-off CoM and attitude), eq. 9 (flight, landing attitude)
``coordinates``           section 3.3.2, Fig. 9a, eq. 23 (generalised coordinates)
``torques``               section 3.3.2 (rear-leg torques u_rigid by inverse dynamics)
``spine``                 eq. 17-22 (spine stiffness k_s, phi_s(t)), step 9 (start pose)
``fullmodel``             step 10 and docs/model.md section 7: the 12-DOF take-off, impact, flight
``flexible``              eq. 24-26 + eq. 9 (the paper's synthesis) beside the full model
``energy``                the energy comparison (kinetic, potential, spring, work)
========================  ==========================================================

The Fourier fits of eq. 14-15 and their exact calculus are general tools shared with the
consistent take-off: :mod:`flexspine.numerics.fourier` (re-exported here). The experiment of
section 4 and the claims run this method over many cases and sit above it, in
:mod:`flexspine.studies`.

Typical use::

    from flexspine.paper import table5, rigid_flight, rigid_torques, flexible_flight
    rf = rigid_flight(table5()[0])
    tq = rigid_torques(rf, variant="fourier")
    res = flexible_flight(table5()[0], -0.436)        # phi_s0 = -25 deg
"""

from .coordinates import FRONT_HIP, FRONT_KNEE, Coordinates, reachable_toe_positions, rigid_coordinates
from .flight import FlightPlan, ballistic, flight_duration, flight_plan, impulses
from ..numerics.fourier import FitConditioning, FitError, FourierFit, QuasiPolynomial, fit_conditioning, fit_lambda_x, fit_lambda_y
from ..gait import GaitLaws, gait_laws, speed_range
from .rigid import (
    Phase,
    RigidFlight,
    State,
    TakeoffSeries,
    landing_attitude,
    rigid_flight,
    solve_toe_position,
    trunk_inertia,
    usable_speed_ranges,
)
from .table5 import SPINE_ANGLES, Table5Case, table5, validate_case
from .torques import RigidTorques, rigid_torques

__all__ = [
    "Coordinates",
    "FRONT_HIP",
    "FRONT_KNEE",
    "FitConditioning",
    "FitError",
    "FlightPlan",
    "FourierFit",
    "GaitLaws",
    "Phase",
    "QuasiPolynomial",
    "RigidFlight",
    "RigidTorques",
    "SPINE_ANGLES",
    "State",
    "Table5Case",
    "TakeoffSeries",
    "ballistic",
    "fit_conditioning",
    "fit_lambda_x",
    "fit_lambda_y",
    "flight_duration",
    "flight_plan",
    "gait_laws",
    "impulses",
    "landing_attitude",
    "reachable_toe_positions",
    "rigid_coordinates",
    "rigid_flight",
    "rigid_torques",
    "solve_toe_position",
    "speed_range",
    "table5",
    "trunk_inertia",
    "usable_speed_ranges",
    "validate_case",
]

# spine (eq. 17-22), flexible (eq. 24-26 + eq. 9 and the full model side by side), fullmodel (step 10 and
# the simulated flight), energy.
from .energy import EnergySeries  # noqa: E402
from .flexible import FlexibleFlightResult, MethodResult, flexible_flight, paper_synthesis  # noqa: E402
from .fullmodel import FullModelResult, simulate_full_model, takeoff_plan  # noqa: E402
from .records import FlightSummary, FullModelSummary, PaperSummary  # noqa: E402
from .spine import FlexibleStart, SpineMotion, flexible_start, spine_motion, spine_stiffness  # noqa: E402

__all__ += [
    "EnergySeries", "FlexibleFlightResult", "FlexibleStart", "FlightSummary", "FullModelResult", "FullModelSummary",
    "MethodResult",
    "PaperSummary", "SpineMotion",
    "flexible_flight", "flexible_start", "paper_synthesis", "simulate_full_model",
    "spine_motion", "spine_stiffness", "takeoff_plan",
]
