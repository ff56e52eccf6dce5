"""Periodic bounds: fixed points of the stride map at a given average speed (docs/stride.md).

A periodic stride is a fixed point ``z* = P(z*, p*)`` of the stride map (docs/model.md
section 9): the section state after the next back touch-down is the one the stride started
from. :func:`find_periodic_stride` (default ``method="minimum_norm"``) first searches the
orbit nearest the guess with most parameters free and the average speed as the one extra
equation (the minimum-norm Gauss-Newton step of
:func:`flexspine.numerics.periodic.find_periodic_orbit`, Broyden-updated), then solves the
square problem by Newton from there, with the Jacobian by central differences (or, with
``jacobian="exact"``, chained from the core's run sensitivities by
:mod:`flexspine.stride.jacobian`):

* unknowns: the section state's fields (ten for a rigid trunk or an actuated spine, twelve
  for a passive spine) and the free parameters (default :data:`DEFAULT_FREE`: the back
  stance's horizontal impulse and the front stance's vertical impulse);
* equations: ``P(z, p) - z = 0`` and one extra equation per free parameter (default
  :data:`DEFAULT_EQUATIONS`: the stride's average speed equals ``speed``, and the section
  pitch phi_B equals the search's).

The default guess (:func:`design_guess`) is a designed bound whose every toe and knee stays
above the ground (docs/stride.md, "Periodic strides"). A solve that does not reach the
tolerance raises :class:`~flexspine.numerics.periodic.PeriodicOrbitError` with its reason
and last iterate: nothing is returned as periodic unless its residual is below ``tol``.

With ``within_limits=True`` only a stride inside every limit of the robot is returned: a
touch-down whose pinned impulse leaves the friction cone on the plain orbit gets the equation
``|P_x| / P_y = mu (1 - cone_margin)`` with its pair's touch-down hip angle freed, solved from
the plain orbit (an active-set rule, docs/stride.md "Strides inside the touch-down cone"); a
stride still beyond a limit raises :class:`InfeasibleStride` naming it.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Dict, Mapping, Optional, Sequence, Tuple

import numpy as np

from .._validate import as_count, as_finite
from ..numerics.periodic import (InfeasibleStep, PeriodicOrbit, PeriodicOrbitError, ReturnSimulation,
                                 find_periodic_orbit)
from .map import StrideMap, stride_map
from .record import StrideRecord
from .state import SectionState, StrideParams

__all__ = ["PeriodicStride", "InfeasibleStride", "find_periodic_stride", "design_guess", "DEFAULT_FREE", "DEFAULT_EQUATIONS",
           "EQUATIONS", "PERIODIC_SPINES", "SPEED_RANGE", "DEFAULT_SEARCH_FREE", "METHODS", "TIMINGS",
           "CONE_EQUATIONS", "CONE_FREE", "CONE_MARGIN", "CONE_HALVINGS", "CONE_STEP"]

#: The default free parameters of :func:`find_periodic_stride` (one per extra equation).
DEFAULT_FREE = ("back_impulse_x", "front_impulse_y")

#: The default extra equations: the average speed, and the section pitch held at the guess's
#: (with ``method="minimum_norm"``: at the pitch the search found).
DEFAULT_EQUATIONS = ("average_speed", "section_pitch")

#: The parameters free in the minimum-norm search of ``method="minimum_norm"`` (every
#: StrideParams field but the force shape's frequency, which the half-wave stances tie to
#: their durations): the search solves ``P(z, p) = z`` with the average speed alone.
DEFAULT_SEARCH_FREE = tuple(n for n in StrideParams.FIELDS if n != "frequency")

#: The residual [section units] at which the minimum-norm search hands over to the square
#: problem's Newton iteration (which converges quadratically from there).
SEARCH_TOL = 1e-7

#: The solve methods of :func:`find_periodic_stride`.
METHODS = ("minimum_norm", "homotopy")

#: The extra equations :func:`find_periodic_stride` knows: ``"average_speed"`` (stride
#: length / stride time = ``speed`` [m/s]), ``"section_pitch"`` (phi_B at the section = its
#: target [rad]), ``"stride_time"`` (= its target [s]), ``"front_touchdown_ratio"`` and
#: ``"back_touchdown_ratio"`` (the pinned touch-down impulse's ``|P_x| / P_y`` at that pair's
#: touch-down = its target [-]; docs/stride.md, "Strides inside the touch-down cone").
EQUATIONS = ("average_speed", "section_pitch", "stride_time", "front_touchdown_ratio", "back_touchdown_ratio")

#: The touch-down cone's extra equation per arriving pair (``within_limits=True``).
CONE_EQUATIONS = {"front": "front_touchdown_ratio", "back": "back_touchdown_ratio"}

#: The parameter freed with a pair's cone equation: the arriving pair's hip angle at its
#: touch-down, which sets the leg's direction when it lands and with it the direction of the
#: plastic impact's impulse (docs/stride.md, "Strides inside the touch-down cone").
CONE_FREE = {"front": "a_hF_td", "back": "a_hB_td"}

#: The default share of mu kept free by an active cone equation: ``|P_x| / P_y = mu (1 - margin)``.
CONE_MARGIN = 0.01

#: Largest number of halvings of the cone continuation's step in its target ratio.
CONE_HALVINGS = 4

#: The cone continuation's first step in the target ratio: the target is approached in equal steps of
#: at most this much.
CONE_STEP = 0.25

#: The index in ``StrideRecord.impacts`` of each cone equation's touch-down.
_CONE_IMPACT = {"front_touchdown_ratio": 0, "back_touchdown_ratio": 1}

#: The spine modes of a periodic stride.
PERIODIC_SPINES = ("rigid", "passive")

#: Average speeds a periodic stride is searched at [m/s] (Table 5 spans 2.5 - 7).
SPEED_RANGE = (0.5, 10.0)


# --------------------------------------------------------------------------- the record
@dataclasses.dataclass(frozen=True, repr=False)
class PeriodicStride:
    """A periodic stride: ``|P(z*, p*) - z*|`` with the extra equations below ``tol``.

    Attributes
    ----------
    state : SectionState
        The orbit's section state z* (just after the back touch-down impact).
    params : StrideParams
        The orbit's parameters p* (the free ones as solved).
    spine : str
        ``"rigid"``, ``"passive"`` or ``"actuated"``.
    speed : float
        The average speed asked for [m/s].
    free : tuple of str
        The free parameters (StrideParams fields).
    equations : dict of str to float
        The extra equations and their targets (``"average_speed"`` [m/s],
        ``"section_pitch"`` [rad], ``"stride_time"`` [s]).
    residual : float
        2-norm of ``(P(z*, p*) - z*, h(z*, p*))`` in the section state's own units
        [rad, rad/s] (and the equations' units) at the orbit.
    tol : float
        The tolerance it was solved to.
    multipliers : ndarray of complex, shape (n,)
        Floquet multipliers, eigenvalues of ``dP/dz`` at z* (parameters held; central
        differences of step ``fd_step * max(1, |z_j|)``), largest modulus first.
    spectral_radius : float
        ``max |multiplier|``.
    stable : bool
        Every multiplier strictly inside the unit circle (open loop: no stride-to-stride
        feedback).
    stride_length, stride_time, average_speed : float
        [m], [s], [m/s] of the orbit's stride.
    cost_of_transport, cost_of_transport_absolute, cost_of_transport_electrical : float
        Positive / absolute actuator work and positive electrical energy per stride over
        ``m_tot g L`` (docs/model.md section 9; electrical nan without motor models).
    spring_energy : float
        The spine spring's energy ``k_s phi_S^2 / 2`` at the section [J] (0 for a rigid trunk).
    spring_restored : float
        The spring's energy at the next section [J]: what the stride re-stores (equal to
        ``spring_energy`` to the residual on the orbit).
    spring_peak : float
        The largest spring energy over the stride [J].
    record : StrideRecord
        The orbit's stride (phases, impacts, energy book, flags).
    flags : tuple of str
        Limits the orbit's stride exceeds (``StrideRecord.flags``): such a stride is not one
        the robot can run as computed.
    returns : ReturnSimulation
        ``n_returns`` strides re-simulated from ``z* + d_0`` (renormalised), with the
        observed growth of the perturbation per stride (``returns.growth_rate``) beside
        ``spectral_radius``.
    orbit : PeriodicOrbit
        The shooting solve's record (Jacobian, iterations, evaluations, infeasible trials).
    fd_step : float
        Relative step of the central differences.
    dt : float
        The RK4 step of the stride map [s].
    swing : str
        The swing law of the stride map (``stride_map``'s ``swing``).
    retraction : float
        The retraction factor of the ``"retract"`` swing law.
    half_wave : bool
        Whether each stance's force shape takes f = 1 / (2 T) from its own duration.
    search : PeriodicOrbit or None
        With ``method="minimum_norm"``: the minimum-norm search's orbit (its free parameters
        :data:`DEFAULT_SEARCH_FREE` or ``search_free``, the average speed alone as the extra
        equation); ``orbit`` is then the square problem re-solved by Newton from it.
    method : str
        ``"minimum_norm"`` or ``"homotopy"``.
    lift : float
        The retract law's knee-first share of a lift piece.
    spine_law : JointTrajectory or None
        The actuated spine's harmonic law on phi_S (``spine == "actuated"``), else None.
    clearance : float or None
        The retract law's lift-off clearance [m] (``stride_map``'s ``clearance``), or None.
    motor_margin : float or None
        The motor-aware swing's share of the motors (``stride_map``'s ``motor_margin``), or None.
    contact : str
        The ground of the stances and touch-downs (``stride_map``'s ``contact``).
    impact_spine : str
        The passive spine in the touch-down impacts (``stride_map``'s ``impact_spine``).
    within_limits : bool
        Solved with ``within_limits=True``: the stride is inside every limit of the robot
        (no flag), the touch-down cones held by the active cone equations in ``equations``.
    plain_flags : tuple of str
        With ``within_limits=True``: the flags of the plain orbit (the default square problem)
        the active-set rule answered; ``()`` when that orbit was inside every limit already.
    """

    state: SectionState
    params: StrideParams
    spine: str
    speed: float
    free: Tuple[str, ...]
    equations: Dict[str, float]
    residual: float
    tol: float
    multipliers: np.ndarray
    spectral_radius: float
    stable: bool
    stride_length: float
    stride_time: float
    average_speed: float
    cost_of_transport: float
    cost_of_transport_absolute: float
    cost_of_transport_electrical: float
    spring_energy: float
    spring_restored: float
    spring_peak: float
    record: StrideRecord
    flags: Tuple[str, ...]
    returns: ReturnSimulation
    orbit: PeriodicOrbit
    fd_step: float
    dt: float
    swing: str = "hermite"
    retraction: float = 1.0
    half_wave: bool = False
    search: Optional[PeriodicOrbit] = None
    method: str = "homotopy"
    lift: float = 1.0
    spine_law: Any = None
    clearance: Optional[float] = None
    motor_margin: Optional[float] = None
    contact: str = "bilateral"
    within_limits: bool = False
    plain_flags: Tuple[str, ...] = ()
    impact_spine: str = "free"

    @property
    def phi_s0(self) -> float:
        """The spine angle at the touch-down (the section) [rad]: the paper's phi_s0, a result."""
        return float(self.state.phi_S)

    @property
    def touchdown_ratios(self) -> Tuple[float, float]:
        """The pinned touch-down impulses' ``|P_x| / P_y`` (front, back) [-], against the toes' mu."""
        return (float(self.record.impacts[0].friction_ratio), float(self.record.impacts[1].friction_ratio))

    @property
    def map_options(self) -> Dict[str, Any]:
        """The keyword options of ``stride_map`` / ``StrideMap`` that reproduce this stride."""
        out = dict(spine=self.spine_law if self.spine_law is not None else self.spine, dt=self.dt, swing=self.swing,
                   retraction=self.retraction, half_wave=self.half_wave, lift=self.lift)
        if self.clearance is not None:
            out["clearance"] = self.clearance
        if self.motor_margin is not None:
            out["motor_margin"] = self.motor_margin
        if self.contact != "bilateral":
            out["contact"] = self.contact
        if self.impact_spine != "free":
            out["impact_spine"] = self.impact_spine
        return out

    def __repr__(self) -> str:
        growth = self.returns.growth_rate
        return (f"PeriodicStride(spine={self.spine!r}, speed={self.average_speed:.6g} m/s, "
                f"residual={self.residual:.3g}, stride {self.stride_length:.4g} m in {self.stride_time:.4g} s, "
                f"phi_B={self.state.phi_B:.4g} rad, phi_S={self.state.phi_S:.4g} rad, "
                f"|lambda|max={self.spectral_radius:.4g} ({'stable' if self.stable else 'unstable'}), "
                f"observed growth {growth:.4g} over {self.returns.returns} strides, "
                f"CoT={self.cost_of_transport:.4g}, spring {self.spring_energy:.4g} J -> {self.spring_restored:.4g} J, "
                f"{len(self.flags)} limit flag(s))")


class InfeasibleStride(PeriodicOrbitError):
    """No periodic stride inside every limit of the robot was found (``within_limits=True``).

    Attributes
    ----------
    limit : str
        The binding limit in words: the touch-down cone whose equation the solve could not
        meet, or the first limit the stride found exceeds (a motor's envelope in
        :func:`flexspine.stride.motors.binding_limit`'s words, a joint range, a stance's mu).
    stride : PeriodicStride or None
        The periodic stride computed beyond that limit (the plain orbit, the orbit with the cone
        equations held, or the last point the cone continuation reached, whose ``returns``
        cover one stride), with its numbers, flags and ``plain_flags``; None when none was
        found.
    reason, z, p, residual_norm, iterations
        As :class:`~flexspine.numerics.periodic.PeriodicOrbitError` (the last iterate).
    """

    def __init__(self, reason: str, *, limit: str, stride: Optional["PeriodicStride"] = None,
                 z: Optional[np.ndarray] = None, p: Optional[np.ndarray] = None, residual_norm: float = math.nan,
                 iterations: int = 0):
        super().__init__(reason, z=z, p=p, residual_norm=residual_norm, iterations=iterations)
        self.limit = str(limit)
        self.stride = stride


# --------------------------------------------------------------------------- the guess
#: The designed bound of :func:`design_guess` (BQR3-sized: legs 0.42 + 0.42 m, hips
#: 0.24 m behind and 0.36 m ahead of the spine joint). Angles [rad], times [s],
#: impulses [N s] per unit of ``m_tot`` (scaled by the robot's mass).
_DESIGN = dict(pitch=0.1, reach_back=0.7, reach_front=0.7, toe_angle_back=math.radians(-75.0),
               toe_angle_front=math.radians(-75.0), knee_back=1.0, knee_front=1.0, stance=0.1, flight=0.1,
               back_ix=10.0 / 40.44, front_ix=-8.0 / 40.44, front_iy=70.0 / 40.44, fold_front=0.9, fold_back=0.9,
               front_swing=0.1, back_swing=0.1)


def _leg(l1: float, l2: float, gamma: float, reach: float, knee_sign: float) -> Tuple[float, float]:
    """Absolute thigh angle and knee angle that put the toe at distance ``reach`` from the
    hip in the direction ``gamma``, the knee bent to ``knee_sign``."""
    c = (reach * reach - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    if not -1.0 < c < 1.0:
        raise ValueError(f"a toe at {reach} m from the hip is out of reach of legs {l1} + {l2} m")
    ak = knee_sign * math.acos(c)
    # the toe direction is psi1 + atan2(l2 sin ak, l1 + l2 cos ak)
    psi1 = gamma - math.atan2(l2 * math.sin(ak), l1 + l2 * math.cos(ak))
    return psi1, ak


#: The designed bound of ``design_guess(..., swing="retract")`` (BQR3-sized, knees in the robot
#: file's ranges: back knee forward, front knee backward). Times [s], angles [rad].
_RETRACT_DESIGN = dict(pitch=0.1, reach=0.7, toe_angle=math.radians(-75.0), stance=0.1, sweep=0.35, flight=0.1, fold=0.9,
                       back_ix=10.0 / 40.44, front_ix=-8.0 / 40.44, front_reach_extra=0.09, back_reach_extra=0.2)


#: How :func:`design_guess` times the retract bound's stances and flights.
TIMINGS = ("sweep", "gait_laws")


def _retract_guess(robot: Any, v: float, timing: str = "sweep") -> Tuple[SectionState, StrideParams]:
    """The designed bound for the ``"retract"`` swing law (docs/stride.md, "The designed guess")."""
    d = _RETRACT_DESIGN
    l1, l2 = float(robot.l1), float(robot.l2)
    m, g = float(robot.total_mass), float(robot.g)
    theta, flight, fold = d["pitch"], d["flight"], d["fold"]
    front_extra, back_extra = d["front_reach_extra"], d["back_reach_extra"]
    if timing == "gait_laws":
        # the paper's gait laws (eq. 10, 11): stride 1 / f(v) in two equal stance + flight
        # halves, the stance T_TO(v) unless the toe would sweep more than 0.35 m under the hip
        # (the legs' reach: T_TO v is 0.6 m at 3.5 m/s); the reach times scale with the flight
        from ..gait import gait_laws

        laws = gait_laws(v)
        stance = min(float(laws.T_TO), d["sweep"] / v)
        flight = 0.5 / float(laws.f) - stance
        if flight < 0.01:
            raise ValueError(f"speed: the gait laws at {v:g} m/s leave a flight of {flight:.4g} s per half stride "
                             f"(stance {stance:.4g} s, stride {1.0 / float(laws.f):.4g} s); use timing='sweep'")
        front_extra, back_extra = front_extra * flight / d["flight"], back_extra * flight / d["flight"]
    else:
        # the stance: the toe sweeps about sweep = 0.35 m under the hip (a 0.7 m leg from 75 deg ahead to
        # 75 deg behind): T = sweep / v, at most 0.1 s
        stance = min(d["stance"], d["sweep"] / v)
    psi_b, ak_b = _leg(l1, l2, d["toe_angle"], d["reach"], -1.0)     # back knee forward (a_k < 0)
    psi_f, ak_f = _leg(l1, l2, d["toe_angle"], d["reach"], +1.0)     # front knee backward (a_k > 0)
    ah_b = psi_b - theta
    ah_f = psi_f + theta + 2.0 * math.pi
    omega = 2.0 * theta / flight
    v0 = g * flight / 2.0

    def com_velocity(dh: float, dk: float) -> np.ndarray:
        z = SectionState(theta, 0.0, ah_f, ak_f + fold, ah_b, ak_b, omega, 0.0, 0.0, 0.0, dh, dk)
        return np.asarray(robot.com_velocity(*z.to_q(robot)), dtype=float)

    c0 = com_velocity(0.0, 0.0)
    jac = np.column_stack([com_velocity(1.0, 0.0) - c0, com_velocity(0.0, 1.0) - c0])
    dh, dk = np.linalg.solve(jac, np.array([v, -v0]) - c0)
    z = SectionState(theta, 0.0, ah_f, ak_f + fold, ah_b, ak_b, omega, 0.0, 0.0, 0.0, float(dh), float(dk))
    iy = m * g * (stance + flight)
    p = StrideParams(stance, d["back_ix"] * m, iy, stance, d["front_ix"] * m, iy, 1.0 / (2.0 * stance), ah_f, ak_f,
                     ah_b, ak_b, stance + front_extra, stance + back_extra, fold, fold)
    return z, p


def design_guess(robot: Any, speed: float, *, spine: str = "rigid",
                 swing: str = "hermite", timing: str = "sweep") -> Tuple[SectionState, StrideParams]:
    """A designed bound near ``speed``: the starting point of :func:`find_periodic_stride`.

    The trunk pitches nose-up at the back touch-down (``pitch`` = 0.1 rad, rate
    ``2 pitch / flight``) and nose-down at the front one; each touching-down leg reaches
    0.7 m at 75 deg below the horizontal, ahead of its hip (the back knee bent forward,
    the front knee backward); the trunk CoM moves at ``(speed, -g flight / 2)``; the
    stances (0.1 s each) carry the vertical impulse of a 0.1 s flight after each; the
    horizontal impulses push in the back stance and brake in the front one (their moments
    about the CoM reverse the pitch). With this geometry no toe or knee is below the ground
    at either touch-down (the nose-up section lifts the front hip by 0.06 m; the swing legs
    fold by 0.9 rad at mid-swing and reach their touch-down angles in 0.1 s). It is a guess,
    not an orbit.

    Parameters
    ----------
    robot : flexspine.Robot
        Its leg lengths, trunk lengths and total mass scale the design.
    speed : float
        Average speed [m/s], in :data:`SPEED_RANGE`.
    spine : str, default "rigid"
        ``"rigid"`` or ``"passive"`` (the same guess; the passive spine starts straight and
        at rest).
    swing : str, default "hermite"
        The swing law the guess is designed for. ``"retract"``: the bound of docs/stride.md
        ("The designed guess") for the retract law, both knees in the robot file's ranges
        (back knee forward), the front legs folded at the section, the reach pieces timed to
        end near the touch-downs, vertical impulses ``m g (T + flight)`` per stance.
    timing : {"sweep", "gait_laws"}, default "sweep"
        ``"retract"`` only: the stances last ``T = min(0.1 s, 0.35 m / speed)`` with 0.1 s
        flights (``"sweep"``), or the stride follows the paper's gait laws (``"gait_laws"``,
        :func:`flexspine.gait.gait_laws`): ``T = min(T_TO(speed), 0.35 m / speed)``, the
        flight ``1 / (2 f) - T``, the reach times scaled with the flight.

    Returns
    -------
    SectionState, StrideParams

    Raises
    ------
    ValueError
        For a speed out of range or a spine mode not in :data:`PERIODIC_SPINES`.

    Examples
    --------
    >>> import flexspine
    >>> z, p = design_guess(flexspine.Robot.bqr3(), 3.5)
    >>> round(z.phi_B, 3), round(p.back_duration, 3), round(float(z.trunk_velocity(flexspine.Robot.bqr3())[0]), 2) > 0
    (0.1, 0.1, True)
    """
    v = _speed(speed)
    _spine(spine)
    if not isinstance(timing, str) or timing not in TIMINGS:
        raise ValueError(f"timing must be one of {TIMINGS}, got {timing!r}")
    if swing == "retract":
        return _retract_guess(robot, v, timing)
    if timing != "sweep":
        raise ValueError(f"timing={timing!r} is an option of swing='retract' only")
    if swing != "hermite":
        raise ValueError(f"swing must be one of ('hermite', 'retract'), got {swing!r}")
    d = _DESIGN
    l1, l2 = float(robot.l1), float(robot.l2)
    m, g = float(robot.total_mass), float(robot.g)
    theta, flight, stance = d["pitch"], d["flight"], d["stance"]
    psi_b, ak_b = _leg(l1, l2, d["toe_angle_back"], d["reach_back"], d["knee_back"])
    psi_f, ak_f = _leg(l1, l2, d["toe_angle_front"], d["reach_front"], d["knee_front"])
    ah_b = psi_b - theta                   # back leg at the back touch-down (pitch +theta)
    ah_f = psi_f + theta + 2.0 * math.pi   # front leg at the front touch-down (pitch -theta)
    omega = 2.0 * theta / flight
    v0 = g * flight / 2.0

    def com_velocity(dh: float, dk: float) -> np.ndarray:
        z = SectionState(theta, 0.0, ah_f, ak_f, ah_b, ak_b, omega, 0.0, 0.0, 0.0, dh, dk)
        return np.asarray(robot.com_velocity(*z.to_q(robot)), dtype=float)

    c0 = com_velocity(0.0, 0.0)
    jac = np.column_stack([com_velocity(1.0, 0.0) - c0, com_velocity(0.0, 1.0) - c0])
    dh, dk = np.linalg.solve(jac, np.array([v, -v0]) - c0)
    z = SectionState(theta, 0.0, ah_f, ak_f, ah_b, ak_b, omega, 0.0, 0.0, 0.0, float(dh), float(dk))
    iy = m * (g * stance + 2.0 * v0)
    p = StrideParams(stance, d["back_ix"] * m, iy, stance, d["front_ix"] * m, d["front_iy"] * m,
                     1.0 / (2.0 * stance), ah_f, ak_f, ah_b, ak_b, d["front_swing"], d["back_swing"],
                     d["fold_front"], d["fold_back"])
    return z, p


# --------------------------------------------------------------------------- validation
def _speed(speed: Any) -> float:
    if isinstance(speed, bool) or not isinstance(speed, (int, float, np.integer, np.floating)):
        raise ValueError(f"speed must be a number in [{SPEED_RANGE[0]}, {SPEED_RANGE[1]}] m/s, got {speed!r}")
    v = float(speed)
    if not (math.isfinite(v) and SPEED_RANGE[0] <= v <= SPEED_RANGE[1]):
        raise ValueError(f"speed must be in [{SPEED_RANGE[0]}, {SPEED_RANGE[1]}] m/s, got {speed!r}")
    return v


def _spine(spine: Any) -> str:
    from ..constraints import JointTrajectory, coordinate_index

    if isinstance(spine, JointTrajectory):
        if coordinate_index(spine.joint) != 3 or spine.kind != "harmonic":
            raise ValueError(f"spine: an actuated spine of a periodic stride is a harmonic JointTrajectory on phi_S "
                             f"(periodic in stride time), got {spine!r}")
        return "actuated"
    if not isinstance(spine, str) or spine not in PERIODIC_SPINES:
        raise ValueError(f"spine must be one of {PERIODIC_SPINES} or a harmonic JointTrajectory on phi_S, got {spine!r}")
    return spine


def _law_period(spine: Any) -> Optional[float]:
    """The period 2 pi / omega [s] of an actuated spine's harmonic law; None for a law that
    stands still (amplitude or omega 0: any stride time is periodic)."""
    off, amp, om, ph = (float(v) for v in spine.params)
    if amp == 0.0 or om == 0.0:
        return None
    return 2.0 * math.pi / abs(om)


def _guess(robot: Any, speed: float, spine: str, guess: Any, swing: str = "hermite") -> Tuple[SectionState, StrideParams]:
    if guess is None:
        return design_guess(robot, speed, spine=spine, swing=swing)
    if isinstance(guess, PeriodicStride):
        return guess.state, guess.params
    if isinstance(guess, (tuple, list)) and len(guess) == 2:
        z, p = guess
        z = z if isinstance(z, SectionState) else SectionState.from_vector(z)
        p = p if isinstance(p, StrideParams) else StrideParams.from_vector(p)
        return z, p
    raise ValueError(f"guess must be None, a PeriodicStride or a (SectionState, StrideParams) pair, got {guess!r}")


def _free(free: Any, fixed: Mapping[str, float]) -> Tuple[str, ...]:
    if isinstance(free, str):
        free = (free,)
    if not isinstance(free, (tuple, list)) or not free:
        raise ValueError(f"free must be a non-empty tuple of StrideParams fields {StrideParams.FIELDS}, got {free!r}")
    out = tuple(free)
    for name in out:
        if name not in StrideParams.FIELDS:
            raise ValueError(f"free: {name!r} is not a StrideParams field; fields: {StrideParams.FIELDS}")
        if name in fixed:
            raise ValueError(f"free: {name!r} is also in fixed; a parameter is either solved for or held")
    if len(set(out)) != len(out):
        raise ValueError(f"free names a parameter twice: {out!r}")
    return out


def _fixed(fixed: Any) -> Dict[str, float]:
    if fixed is None:
        return {}
    if not isinstance(fixed, Mapping):
        raise ValueError(f"fixed must be a mapping of StrideParams fields to values, got {fixed!r}")
    out: Dict[str, float] = {}
    for name, value in fixed.items():
        if name not in StrideParams.FIELDS:
            raise ValueError(f"fixed: {name!r} is not a StrideParams field; fields: {StrideParams.FIELDS}")
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                or not math.isfinite(float(value)):
            raise ValueError(f"fixed[{name!r}] must be a finite number, got {value!r}")
        out[name] = float(value)
    return out


def _equations(equations: Any, speed: float, z: SectionState, n_free: int) -> Dict[str, float]:
    if isinstance(equations, str):
        equations = (equations,)
    if isinstance(equations, Mapping):
        items = list(equations.items())
    elif isinstance(equations, (tuple, list)):
        items = [(name, None) for name in equations]
    else:
        raise ValueError(f"equations must be a tuple of names in {EQUATIONS} or a mapping name -> target, "
                         f"got {equations!r}")
    out: Dict[str, float] = {}
    for name, target in items:
        if name not in EQUATIONS:
            raise ValueError(f"equations: {name!r} is not one of {EQUATIONS}")
        if name in out:
            raise ValueError(f"equations names {name!r} twice")
        if target is None:
            if name == "average_speed":
                target = speed
            elif name == "section_pitch":
                target = z.phi_B
            else:
                raise ValueError(f"equations: {name!r} needs a target (give equations as a mapping)")
        if isinstance(target, bool) or not isinstance(target, (int, float, np.integer, np.floating)) \
                or not math.isfinite(float(target)):
            raise ValueError(f"equations[{name!r}] must be a finite number, got {target!r}")
        if name in _CONE_IMPACT and not float(target) > 0.0:
            raise ValueError(f"equations[{name!r}]: a touch-down's |P_x| / P_y target must be > 0, got {target!r}")
        out[name] = float(target)
    if "average_speed" in out and out["average_speed"] != speed:
        raise ValueError(f"equations: the average_speed target {out['average_speed']} differs from speed = {speed}")
    if len(out) != n_free:
        raise ValueError(f"the problem must be square: {n_free} free parameter(s) need as many extra equations, "
                         f"got {len(out)} ({tuple(out)})")
    return out


# --------------------------------------------------------------------------- the solve
class _RecordingMap:
    """The stride map, remembering the record of its last evaluation by ``(z, p)`` so the
    extra equations read the same stride."""

    def __init__(self, inner: StrideMap):
        self.inner = inner
        self.fields = inner.fields
        self.parameters = inner.parameters
        self._key: Optional[Tuple[bytes, bytes]] = None
        self._rec: Optional[StrideRecord] = None

    def __call__(self, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        out = self.inner(z, p)
        self._key = (np.asarray(z, dtype=float).tobytes(), np.asarray(p, dtype=float).tobytes())
        self._rec = self.inner.last_record
        return out

    def record(self, z: np.ndarray, p: np.ndarray) -> StrideRecord:
        key = (np.asarray(z, dtype=float).tobytes(), np.asarray(p, dtype=float).tobytes())
        if key != self._key or self._rec is None:
            self(z, p)
        assert self._rec is not None
        return self._rec



class _ExactMap(_RecordingMap):
    """The recording map with ``jacobian(z, p)`` (stride/jacobian.py): ``dP/dz`` and the
    columns of the free parameters (:attr:`columns`, set by the solve); the other parameter
    columns are not computed (zero) and not read by the solves."""

    def __init__(self, inner: StrideMap, fd_step: float):
        super().__init__(inner)
        self.fd_step = fd_step
        self.columns: Tuple[str, ...] = tuple(inner.parameters)

    def jacobian(self, z: np.ndarray, p: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        from .jacobian import _stride_jacobian

        A, B, gT, gL = _stride_jacobian(self.inner, z, p, self.columns, self.fd_step)
        self._grads = (np.asarray(z, dtype=float).tobytes(), np.asarray(p, dtype=float).tobytes(), gT, gL)
        return A, B

    def extra_jacobian(self, z: np.ndarray, p: np.ndarray, targets: Mapping[str, float],
                       i_pitch: int) -> Tuple[np.ndarray, np.ndarray]:
        """``(dh/dz, dh/dp)`` of the extra equations ``targets`` at the point of the last
        :meth:`jacobian` (average speed L / T, section pitch, stride time)."""
        key = (np.asarray(z, dtype=float).tobytes(), np.asarray(p, dtype=float).tobytes())
        grads = getattr(self, "_grads", None)
        if grads is None or grads[:2] != key:
            self.jacobian(z, p)
            grads = self._grads
        gT, gL = grads[2], grads[3]
        rec = self.record(z, p)
        n = len(self.fields)
        rows = []
        for name in targets:
            if name == "average_speed":
                rows.append(gL / rec.stride_time - rec.stride_length * gT / rec.stride_time ** 2)
            elif name == "section_pitch":
                e = np.zeros(len(gT))
                e[i_pitch] = 1.0
                rows.append(e)
            elif name == "stride_time":
                rows.append(gT.copy())
            else:
                rows.append(self._ratio_row(z, p, _CONE_IMPACT[name], len(gT)))
        g = np.array(rows).reshape(len(rows), len(gT))
        self.record(z, p)           # the differences below leave another record behind
        return g[:, :n], g[:, n:]

    def _ratio_row(self, z: np.ndarray, p: np.ndarray, impact: int, width: int) -> np.ndarray:
        """``d(|P_x| / P_y)`` of touch-down ``impact`` by central differences of step
        ``fd_step * max(1, |x_j|)`` over the section fields and the free columns (the other
        parameter columns zero, as in :meth:`jacobian`)."""
        z = np.asarray(z, dtype=float)
        p = np.asarray(p, dtype=float)
        n = len(self.fields)
        row = np.zeros(width)

        def ratio(zz: np.ndarray, pp: np.ndarray) -> float:
            self(zz, pp)
            assert self._rec is not None
            return float(self._rec.impacts[impact].friction_ratio)

        for j in range(n):
            h = self.fd_step * max(1.0, abs(float(z[j])))
            zp, zm = z.copy(), z.copy()
            zp[j] += h
            zm[j] -= h
            row[j] = (ratio(zp, p) - ratio(zm, p)) / (2.0 * h)
        for name in self.columns:
            c = self.parameters.index(name)
            h = self.fd_step * max(1.0, abs(float(p[c])))
            pp, pm = p.copy(), p.copy()
            pp[c] += h
            pm[c] -= h
            row[n + c] = (ratio(z, pp) - ratio(z, pm)) / (2.0 * h)
        return row


class _Homotopy:
    """The map and extra equations of the Newton homotopy ``F(x) - (1 - s) F(x0) = 0``,
    with ``s`` appended to the parameters (``"homotopy_s"``): at ``s = 0`` the guess
    solves it, at ``s = 1`` it is the periodic-stride problem."""

    def __init__(self, rmap: _RecordingMap, extra: Callable[[np.ndarray, np.ndarray], np.ndarray],
                 r0: np.ndarray, h0: np.ndarray):
        self.rmap, self.extra_eq, self.r0, self.h0 = rmap, extra, r0, h0
        self.fields = rmap.fields
        self.parameters = tuple(rmap.parameters) + ("homotopy_s",)

    def __call__(self, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        return self.rmap(z, p[:-1]) - (1.0 - p[-1]) * self.r0

    def extra(self, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        return self.extra_eq(z, p[:-1]) - (1.0 - p[-1]) * self.h0


def _solve(rmap: _RecordingMap, z0: np.ndarray, p0: np.ndarray, free: Tuple[str, ...],
           extra: Callable[[np.ndarray, np.ndarray], np.ndarray], tol: float, max_iter: int, fd_step: float,
           homotopy_steps: int, what: str, jacobian: str = "central") -> PeriodicOrbit:
    """Shooting from the guess; if it fails, the Newton homotopy from the guess (s = 0) to
    the stride problem (s = 1), followed by pseudo-arclength continuation in s (folds of
    the path in s are passed), each point corrected to 1e-8, at most ``homotopy_steps``
    points; once s leaves [0, 1] above, the last point is corrected at s = 1 to ``tol``."""
    from ..numerics.continuation import continue_orbits

    try:
        return find_periodic_orbit(rmap, z0, p0, free=free, constraints=extra, jacobian=jacobian, tol=tol,
                                   max_iter=max_iter, fd_step=fd_step)
    except PeriodicOrbitError as exc:
        first = exc
    if homotopy_steps <= 0 or "initial guess is infeasible" in first.reason:
        raise PeriodicOrbitError(f"{what}: {first.reason}", z=first.z, p=first.p, residual_norm=first.residual_norm,
                                 iterations=first.iterations) from first
    r0 = rmap(z0, p0) - z0
    h = _Homotopy(rmap, extra, r0, extra(z0, p0))
    start = find_periodic_orbit(h, z0, np.r_[p0, 0.0], free=free, constraints=h.extra, jacobian="central",
                                tol=1e-8, max_iter=max_iter, fd_step=fd_step)
    family = continue_orbits(h, start, "homotopy_s", [0.0, 1.0], method="arclength", free=free,
                             constraints=h.extra, tol=1e-8, max_iter=min(max_iter, 20), step=0.05,
                             max_points=homotopy_steps)
    s_path = np.asarray(family.table["homotopy_s"], dtype=float)
    last = family.orbits[-1]
    if "left the window" in family.stop_reason and float(last.p[-1]) > 0.5:
        # natural steps in s from the last point to s = 1 (halved on a failure)
        z, p, s_now, target, error = last.z, last.p.copy(), float(last.p[-1]), 1.0, None
        for _ in range(20):
            p_try = p.copy()
            p_try[-1] = target
            try:
                step = find_periodic_orbit(h, z, p_try, free=free, constraints=h.extra, jacobian="central",
                                           tol=tol if target == 1.0 else 1e-8, max_iter=max_iter, fd_step=fd_step)
            except PeriodicOrbitError as exc:
                error = exc
                target = 0.5 * (s_now + target)
                continue
            z, p, s_now = step.z, step.p, target
            if s_now == 1.0:
                return find_periodic_orbit(rmap, z, p[:-1], free=free, constraints=extra, jacobian=jacobian,
                                           tol=tol, max_iter=max_iter, fd_step=fd_step)
            target = 1.0
        reason = error.reason if error is not None else "too many steps"
        raise PeriodicOrbitError(f"{what}: the homotopy reached s = {s_now:.4g} but not s = 1: {reason}", z=z,
                                 p=p[:-1], residual_norm=error.residual_norm if error is not None else math.nan,
                                 iterations=error.iterations if error is not None else 0)
    folds = f", folds after points {family.folds}" if family.folds else ""
    raise PeriodicOrbitError(f"{what}: shooting from the guess failed ({first.reason}); the homotopy from the guess "
                             f"reached at most s = {float(np.max(s_path)):.4g} of 1 ({len(family.orbits)} points{folds}) "
                             f"and ended at s = {float(last.p[-1]):.4g}: {family.stop_reason}", z=last.z, p=last.p[:-1],
                             residual_norm=float(np.linalg.norm(rmap(last.z, last.p[:-1]) - last.z)),
                             iterations=last.iterations)


def _scale(fields: Sequence[str], free: Sequence[str]) -> np.ndarray:
    """Typical sizes of the unknowns (z fields, free parameters) for the minimum-norm step:
    1 rad, 10 rad/s, 10 N s, 0.1 s, 1 rad."""
    out = [10.0 if f.startswith("d") else 1.0 for f in fields]
    for name in free:
        out.append(10.0 if "impulse" in name else (0.1 if ("duration" in name or "time" in name) else 1.0))
    return np.asarray(out, dtype=float)


def find_periodic_stride(robot: Any, speed: float, *, spine: str = "rigid", fixed: Optional[Mapping[str, float]] = None,
                         guess: Any = None, jacobian: str = "central", free: Sequence[str] = DEFAULT_FREE,
                         equations: Any = DEFAULT_EQUATIONS, tol: float = 1e-9, max_iter: int = 40,
                         fd_step: float = 1e-6, dt: float = 5e-4, n_returns: int = 20,
                         perturbation: float = 1e-6, homotopy_steps: int = 60, method: str = "minimum_norm",
                         swing: str = "retract", retraction: float = 1.0, half_wave: bool = True,
                         search_free: Optional[Sequence[str]] = None, update: str = "broyden",
                         lift: float = 1.0, clearance: Optional[float] = None,
                         initial_jacobian: Any = None, motor_margin: Optional[float] = None,
                         contact: str = "bilateral", within_limits: bool = False,
                         cone_margin: float = CONE_MARGIN, cone_halvings: int = CONE_HALVINGS,
                         impact_spine: str = "free") -> PeriodicStride:
    """A periodic bound of the planar model at average speed ``speed`` (docs/stride.md).

    Parameters
    ----------
    robot : flexspine.Robot
        The robot (its ``k_s`` is the passive spine's spring).
    speed : float
        Average speed of the stride [m/s], in :data:`SPEED_RANGE`.
    spine : {"rigid", "passive"} or JointTrajectory
        A rigid trunk (the spine locked at 0, ten section fields), the passive spine (the
        spring alone, twelve section fields), or an actuated spine: a harmonic
        ``JointTrajectory`` on phi_S in stride time, followed exactly beside the spring (ten
        section fields; the section's spine angle and rate are the law's at t = 0). A law
        that moves repeats only if the stride lasts its period ``2 pi / omega``: the
        equation ``stride_time`` = that period is added (and, with the default ``free``,
        ``back_impulse_y`` is freed for it).
    fixed : mapping, optional
        StrideParams fields held at given values (they override the guess's; with
        ``method="minimum_norm"`` they are also left out of the search).
    guess : None, PeriodicStride or (SectionState, StrideParams)
        The starting point; None: ``design_guess(robot, speed, swing=swing)``. A
        PeriodicStride warm-starts.
    jacobian : {"central", "auto", "exact"}
        ``"central"`` (and ``"auto"``): central differences of the map. ``"exact"``: ``dP/dz``
        and the free parameters' columns chained from the core's run sensitivities
        (:mod:`flexspine.stride.jacobian`; every column exact but the retract law's swing
        times with ``lift < 1``), with the extra equations' derivatives (docs/stride.md,
        "Exact Jacobian"); a homotopy, if shooting fails, iterates with central differences.
    free : sequence of str, default :data:`DEFAULT_FREE`
        StrideParams fields solved for in the square problem.
    equations : sequence of names or mapping, default :data:`DEFAULT_EQUATIONS`
        One extra equation per free parameter (:data:`EQUATIONS`); a name alone takes its
        default target (``speed``; the section pitch of the guess, or with
        ``method="minimum_norm"`` of the search's orbit).
    tol : float, default 1e-9
        Largest 2-norm of the residual, in the section state's units [rad, rad/s].
    max_iter : int, default 40
        Iterations of each solve.
    fd_step : float, default 1e-6
        Relative step of the central differences, in (0, 0.1].
    dt : float, default 5e-4
        RK4 step of the stride map [s].
    n_returns : int, default 20
        Strides re-simulated from the perturbed orbit (:meth:`PeriodicOrbit.simulate_returns`).
    perturbation : float, default 1e-6
        Size of the initial perturbation of those returns (2-norm, section units).
    homotopy_steps : int, default 60
        ``method="homotopy"``: if shooting from the guess fails, the Newton homotopy
        computes at most this many points of its path (0: shoot from the guess only).
    method : {"minimum_norm", "homotopy"}, default "minimum_norm"
        ``"minimum_norm"``: first the minimum-norm Gauss-Newton search
        (:func:`~flexspine.numerics.periodic.find_periodic_orbit` with ``minimum_norm=True``)
        with every parameter of ``search_free`` free and the average speed as the only
        extra equation, from the guess to the nearest orbit; then the square problem
        (``free``, ``equations``, everything else held at the search's values) solved by
        Newton from there. ``"homotopy"``: square shooting from the guess, then the Newton
        homotopy (docs/stride.md).
    swing : {"retract", "hermite"}, default "retract"
        The stride map's swing law (:func:`~flexspine.stride.map.stride_map`).
    retraction : float, default 1
        The retract law's factor kappa.
    half_wave : bool, default True
        Each stance's force with f = 1 / (2 T) from its own duration (``frequency`` unused).
    search_free : sequence of str, optional
        The parameters free in the minimum-norm search; default :data:`DEFAULT_SEARCH_FREE`
        less ``fixed`` (and less ``frequency`` unless ``half_wave`` is False, when
        ``frequency`` and the durations are held).
    update : {"broyden", "newton"}, default "broyden"
        The search's Jacobian: evaluated once by forward differences and corrected by
        Broyden's rank-one update after each step (``"broyden"``), or evaluated at every
        iterate (``"newton"``).
    lift : float, default 1
        The retract law's knee-first share of the lift piece (``stride_map``'s ``lift``).
    clearance : float or None, default None
        The retract law's lift-off clearance [m] (``stride_map``'s ``clearance``, opt-in):
        the knee tucks fast enough that the lifting leg lengthens by at most this much after
        its lift-off. Needed for the bounds above 4.2 m/s (docs/stride.md).
    initial_jacobian : array_like, optional
        ``method="minimum_norm"`` only: the square problem's Jacobian (eq. 7: rows the section
        fields then ``equations`` in order, columns the fields then ``free``) at or near the
        guess, e.g. ``orbit.orbit.shooting_jacobian`` of a neighbouring orbit (natural
        continuation, docs/stride-families.md). The search starts from its rows and columns
        (when its equations and free parameters are the square problem's) and the square
        Newton from all of it, both Broyden-updated instead of differenced; the orbit's
        Jacobian and multipliers are evaluated at the root as without it.
    motor_margin : float or None, default None
        The motor-aware swing (``stride_map``'s ``motor_margin``, opt-in): the lift pieces
        brake and move the swinging joints inside this share of the motors' peak torque and
        no-load speed, the retraction rate inside this share of the hip's no-load speed
        (docs/stride.md, "The motor-aware swing"). Not with ``jacobian="exact"`` (the
        replay differentiates the lift pieces of ``clearance=None``).
    contact : {"bilateral", "friction"}, default "bilateral"
        The ground of the stances and touch-downs (``stride_map``'s ``contact``):
        ``"friction"`` solves for an orbit with unilateral Coulomb toes of
        ``robot.limits.mu``, a trial that slides or lifts off early being infeasible.
    within_limits : bool, default False
        Return only a stride inside every limit of the robot (``robot.limits`` required), by
        the active-set rule of docs/stride.md ("Strides inside the touch-down cone"): the
        plain orbit is solved as without it; the touch-down whose pinned impulse is furthest
        outside the friction cone (``|P_x| / P_y > mu``) gets the cone equation
        ``|P_x| / P_y = mu (1 - cone_margin)`` (:data:`CONE_EQUATIONS`) with the arriving
        pair's touch-down hip angle freed (:data:`CONE_FREE`), and the orbit is solved again
        from the plain one (the minimum-norm search to the nearest orbit on the cone's
        boundary, then the square problem; the ratio's target approached by natural
        continuation in steps of at most :data:`CONE_STEP`); then the other touch-down, if it
        is outside its cone, the first one's equation kept. A stride still flagged raises
        :class:`InfeasibleStride` naming the binding limit. With ``contact="friction"`` the
        impacts are Coulomb's already and only the flags are checked.
    cone_margin : float, default :data:`CONE_MARGIN`
        The share of mu an active cone equation keeps free, in [0, 1).
    cone_halvings : int, default :data:`CONE_HALVINGS`
        How often the cone continuation's step in the target ratio is halved after a failed
        solve before :class:`InfeasibleStride` is raised, 0 to 20.
    impact_spine : {"free", "locked"}, default "free"
        The passive spine in the touch-down impacts (``stride_map``'s ``impact_spine``,
        docs/stride.md "The spine in the impacts"): ``"locked"`` stops the spine's relative
        rate at each impact (``qd_3+ = 0``, the section's ``dphi_S`` is 0), the stiff spine's
        limit; both Jacobians (central and exact) take it.

    Returns
    -------
    PeriodicStride

    Raises
    ------
    TypeError, ValueError
        For bad input (named, with its valid range); with ``within_limits=True``: a robot
        without limits, a cone parameter in ``free`` or ``fixed``, a cone equation in
        ``equations``, an ``initial_jacobian``.
    InfeasibleStride
        ``within_limits=True`` and no stride inside every limit found: ``limit`` names the
        binding limit, ``stride`` holds the periodic stride beyond it (a subclass of
        PeriodicOrbitError).
    flexspine.numerics.periodic.PeriodicOrbitError
        If the guess is infeasible or the shooting does not converge to ``tol``: the
        message says why (the map's reason for an infeasible guess, the iteration limit,
        a stall and its last infeasible trial); ``z``, ``p``, ``residual_norm`` hold the
        last iterate.

    Examples
    --------
    One iteration from the designed guess: not an orbit, and said so.

    >>> import flexspine
    >>> from flexspine.numerics.periodic import PeriodicOrbitError
    >>> try:
    ...     find_periodic_stride(flexspine.Robot.bqr3(), 3.5, max_iter=1, homotopy_steps=0)
    ... except PeriodicOrbitError as exc:
    ...     print(exc.reason.split(" (free")[0], exc.z.shape)
    no periodic rigid stride at 3.5 m/s (10,)
    """
    import time

    from ..robot import Robot
    from .map import SWING_LAWS

    started = time.perf_counter()
    if not isinstance(robot, Robot):
        raise TypeError(f"robot must be a flexspine.Robot, got {type(robot).__name__}")
    if not isinstance(within_limits, (bool, np.bool_)):
        raise ValueError(f"within_limits must be True or False, got {within_limits!r}")
    margin = as_finite("cone_margin", cone_margin)
    if not 0.0 <= margin < 1.0:
        raise ValueError(f"cone_margin must be in [0, 1) (the share of mu kept free), got {cone_margin!r}")
    halvings = as_count("cone_halvings", cone_halvings, lo=0, hi=20)
    if within_limits:
        options = dict(spine=spine, fixed=fixed, guess=guess, jacobian=jacobian, free=free, equations=equations,
                       tol=tol, max_iter=max_iter, fd_step=fd_step, dt=dt, n_returns=n_returns,
                       perturbation=perturbation, homotopy_steps=homotopy_steps, method=method, swing=swing,
                       retraction=retraction, half_wave=half_wave, search_free=search_free, update=update, lift=lift,
                       clearance=clearance, initial_jacobian=initial_jacobian, motor_margin=motor_margin,
                       contact=contact, impact_spine=impact_spine)
        return _within_limits(robot, speed, options, margin, halvings)
    v = _speed(speed)
    mode = _spine(spine)
    law = spine if mode == "actuated" else None
    if not isinstance(jacobian, str) or jacobian not in ("central", "auto", "exact"):
        raise ValueError(f"jacobian must be 'central', 'auto' or 'exact', got {jacobian!r}")
    # "exact": dP/dz and dP/dp chained from the core's run sensitivities (stride/jacobian.py,
    # exact_parameters); "auto" stays central
    jmethod = "exact" if jacobian == "exact" else "central"
    if jmethod == "exact" and contact != "bilateral":
        raise ValueError(f"jacobian='exact' chains the held toes' runs and the pinned impacts: with "
                         f"contact={contact!r} use jacobian='central'")
    if not isinstance(method, str) or method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if not isinstance(swing, str) or swing not in SWING_LAWS:
        raise ValueError(f"swing must be one of {SWING_LAWS}, got {swing!r}")
    if not isinstance(half_wave, (bool, np.bool_)):
        raise ValueError(f"half_wave must be True or False, got {half_wave!r}")
    tolerance = as_finite("tol", tol, positive=True)
    as_count("max_iter", max_iter, lo=1, hi=10000)
    step = as_finite("fd_step", fd_step, positive=True)
    if step > 0.1:
        raise ValueError(f"fd_step must be in (0, 0.1], got {step}")
    as_count("n_returns", n_returns, lo=1, hi=10000)
    eps = as_finite("perturbation", perturbation, positive=True)
    as_count("homotopy_steps", homotopy_steps, lo=0, hi=10000)
    held = _fixed(fixed)
    names = _free(free, held)
    z0, p0 = _guess(robot, v, "rigid" if mode == "actuated" else mode, guess, swing)
    if held:
        p0 = p0.replace(**held)
    if mode == "rigid" and (z0.phi_S != 0.0 or z0.dphi_S != 0.0):
        raise ValueError(f"guess: a rigid trunk's section state has phi_S = dphi_S = 0, got {z0.phi_S}, {z0.dphi_S}")
    if law is not None and _law_period(law) is not None:
        # the spine's law repeats only if the stride lasts its period: one more equation, and
        # (with the default free parameters) the back stance's vertical impulse to meet it
        period = _law_period(law)
        if isinstance(equations, Mapping):
            equations = dict(equations)
        else:
            equations = {name: None for name in ((equations,) if isinstance(equations, str) else equations)}
        equations.setdefault("stride_time", period)
        if tuple(names) == DEFAULT_FREE and "back_impulse_y" not in held:
            names = names + ("back_impulse_y",)
    eqs = _equations(equations, v, z0, len(names))
    if half_wave and "frequency" in names:
        raise ValueError("free: 'frequency' is not used with half_wave=True (each stance takes f = 1 / (2 T))")
    if search_free is None:
        wide = tuple(n for n in DEFAULT_SEARCH_FREE if n not in held
                     and (half_wave or n not in ("back_duration", "front_duration")))
    else:
        wide = _free(search_free, held)
        if half_wave and "frequency" in wide:
            raise ValueError("search_free: 'frequency' is not used with half_wave=True")
    map_spine = law if law is not None else mode
    inner = StrideMap(robot, spine=map_spine, dt=dt, swing=swing, retraction=retraction, half_wave=bool(half_wave),
                      lift=lift, clearance=clearance, motor_margin=motor_margin, contact=contact,
                      impact_spine=impact_spine)
    if jmethod == "exact" and (inner.clearance is not None or inner.motor_margin is not None):
        raise ValueError("jacobian='exact' differentiates the lift piece without clearance or motor_margin; use "
                         "jacobian='central' with them")
    inner.book = False      # the solves iterate without the energy book; the orbit is re-evaluated with it
    rmap = _RecordingMap(inner) if jmethod == "central" else _ExactMap(inner, step)
    if isinstance(rmap, _ExactMap):
        rmap.columns = tuple(dict.fromkeys(tuple(wide) + tuple(names)))
    i_pitch = rmap.fields.index("phi_B")
    what = f"no periodic {mode} stride at {v:g} m/s (free {names}, equations {tuple(eqs)})"

    def extra_for(targets: Mapping[str, float]) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
        def extra(z: np.ndarray, p: np.ndarray) -> np.ndarray:
            rec = rmap.record(z, p)
            out = []
            for name, target in targets.items():
                if name == "average_speed":
                    out.append(rec.average_speed - target)
                elif name == "section_pitch":
                    out.append(float(z[i_pitch]) - target)
                elif name == "stride_time":
                    out.append(rec.stride_time - target)
                else:       # a touch-down's |P_x| / P_y (impacts: front, then back)
                    out.append(rec.impacts[_CONE_IMPACT[name]].friction_ratio - target)
            return np.array(out)
        if isinstance(rmap, _ExactMap):
            ex = rmap

            def extra_jacobian(z: np.ndarray, p: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
                return ex.extra_jacobian(z, p, targets, i_pitch)
            extra.jacobian = extra_jacobian  # type: ignore[attr-defined]
        return extra

    search: Optional[PeriodicOrbit] = None
    zv, pv = inner.vector(z0), p0.to_vector()
    n_z = len(rmap.fields)
    J0 = None if initial_jacobian is None else np.asarray(initial_jacobian, dtype=float)
    if J0 is not None and (method != "minimum_norm" or J0.shape != (n_z + len(eqs), n_z + len(names))):
        raise ValueError(f"initial_jacobian: method='minimum_norm' and shape ({n_z + len(eqs)}, {n_z + len(names)}) "
                         f"(the square problem's), got method={method!r}, shape {J0.shape}")
    if method == "minimum_norm":
        # the search: every parameter of `wide` free, the equations without the section pitch
        # (unless its target was given)
        explicit = isinstance(equations, Mapping) and equations.get("section_pitch") is not None
        first = {k: t for k, t in eqs.items() if k != "section_pitch" or explicit}
        if "average_speed" not in first:
            first = {"average_speed": v, **first}
        free_all = tuple(dict.fromkeys(tuple(wide) + tuple(names)))
        warm: Dict[str, Any] = {}
        if J0 is not None and update == "broyden" and set(free_all) <= set(names) and set(first) <= set(eqs):
            rows = list(range(n_z)) + [n_z + list(eqs).index(k) for k in first]
            cols = list(range(n_z)) + [n_z + names.index(f) for f in free_all]
            warm = dict(initial_jacobian=J0[np.ix_(rows, cols)], root_jacobian=False)
        try:
            # the search stops at SEARCH_TOL; the square problem's Newton step finishes the job
            search = find_periodic_orbit(rmap, zv, pv, free=free_all, constraints=extra_for(first),
                                         jacobian=jmethod, tol=max(tolerance, SEARCH_TOL), max_iter=max_iter, fd_step=step,
                                         minimum_norm=True, scale=_scale(rmap.fields, free_all), update=update,
                                         **warm)
        except PeriodicOrbitError as exc:
            raise PeriodicOrbitError(f"{what}: the minimum-norm search from the guess failed: {exc.reason}", z=exc.z,
                                     p=exc.p, residual_norm=exc.residual_norm, iterations=exc.iterations) from exc
        zv, pv = search.z, search.p
        if "section_pitch" in eqs and not explicit:
            eqs = {k: (float(zv[i_pitch]) if k == "section_pitch" else t) for k, t in eqs.items()}
        extra = extra_for(eqs)
        square_warm: Dict[str, Any] = {} if J0 is None else {"initial_jacobian": J0, "update": "broyden"}
        try:
            orbit = find_periodic_orbit(rmap, zv, pv, free=names, constraints=extra, jacobian=jmethod,
                                        tol=tolerance, max_iter=max_iter, fd_step=step, **square_warm)
        except PeriodicOrbitError as exc:
            raise PeriodicOrbitError(f"{what}: the square problem from the search's orbit failed: {exc.reason}",
                                     z=exc.z, p=exc.p, residual_norm=exc.residual_norm,
                                     iterations=exc.iterations) from exc
    else:
        extra = extra_for(eqs)
        orbit = _solve(rmap, zv, pv, names, extra, tolerance, max_iter, step, homotopy_steps, what, jmethod)
    z_star, p_star = inner.state(orbit.z), StrideParams.from_vector(orbit.p)
    z1, rec = stride_map(robot, z_star, p_star, spine=map_spine, dt=dt, swing=swing, retraction=retraction,
                         half_wave=bool(half_wave), lift=inner.lift, clearance=inner.clearance,
                         motor_margin=inner.motor_margin, contact=inner.contact, impact_spine=inner.impact_spine)
    r = np.concatenate([inner.vector(z1) - orbit.z, extra(orbit.z, orbit.p)])
    residual = float(np.linalg.norm(r))
    if not residual <= tolerance:     # the solve's own check, repeated on the returned stride
        raise PeriodicOrbitError(f"the orbit's re-evaluated residual {residual:.3g} exceeds tol = {tolerance:g}",
                                 z=orbit.z, p=orbit.p, residual_norm=residual, iterations=orbit.iterations)
    returns = orbit.simulate_returns(n_returns, eps)
    spring = [0.5 * float(robot.k_s) * float(ph.q[k, 3]) ** 2 for ph in rec.phases for k in range(len(ph.t))]
    book = rec.energy
    del started
    return PeriodicStride(state=z_star, params=p_star, spine=mode, speed=v, free=names, equations=eqs,
                          residual=residual, tol=tolerance, multipliers=orbit.multipliers,
                          spectral_radius=orbit.spectral_radius, stable=orbit.stable,
                          stride_length=rec.stride_length, stride_time=rec.stride_time,
                          average_speed=rec.average_speed, cost_of_transport=book.cost_of_transport,
                          cost_of_transport_absolute=book.cost_of_transport_absolute,
                          cost_of_transport_electrical=book.cost_of_transport_electrical,
                          spring_energy=book.spring_start, spring_restored=book.spring_end,
                          spring_peak=float(max(spring)) if spring else 0.0, record=rec, flags=rec.flags,
                          returns=returns, orbit=orbit, fd_step=step, dt=float(dt), swing=swing,
                          retraction=float(retraction), half_wave=bool(half_wave), search=search, method=method,
                          lift=inner.lift, spine_law=law, clearance=inner.clearance,
                          motor_margin=inner.motor_margin, contact=inner.contact,
                          impact_spine=inner.impact_spine)


# --------------------------------------------------------------------------- inside every limit
def _cone_checks(robot: Any, options: Mapping[str, Any], margin: float) -> Tuple[float, float]:
    """``within_limits``' input checked: the toes' mu and the margin."""
    lim = getattr(robot, "limits", None)
    if lim is None:
        raise ValueError("within_limits=True measures the stride against robot.limits, but the robot has none "
                         "(give it limits, e.g. flexspine.Limits.uniform(..., mu=0.8))")
    m = float(margin)
    names = (options["free"],) if isinstance(options["free"], str) else tuple(options["free"])
    held = _fixed(options["fixed"])
    for pair, name in CONE_FREE.items():
        if name in names or name in held:
            raise ValueError(f"within_limits=True frees {name!r} when the {pair} touch-down's cone binds: it cannot "
                             f"be in {'free' if name in names else 'fixed'} too")
    if isinstance(options["equations"], Mapping):
        given = set(options["equations"])
    else:
        given = {options["equations"]} if isinstance(options["equations"], str) else set(options["equations"])
    clash = given & set(CONE_EQUATIONS.values())
    if clash:
        raise ValueError(f"within_limits=True adds the touch-down cone equations itself; equations names {sorted(clash)}")
    if options["initial_jacobian"] is not None:
        raise ValueError("initial_jacobian is not used with within_limits=True (the cone solves change the square "
                         "problem's shape)")
    return float(lim.mu), m


def _within_limits(robot: Any, speed: Any, options: Dict[str, Any], margin: float, halvings: int) -> PeriodicStride:
    """The active-set rule of ``within_limits=True`` (docs/stride.md, "Strides inside the touch-down cone")."""
    mu, m = _cone_checks(robot, options, margin)
    target = mu * (1.0 - m)
    plain = find_periodic_stride(robot, speed, **options)
    orbit = plain
    active: Dict[str, float] = {}
    if options["contact"] == "bilateral":
        # at most one activation per touch-down, the one furthest outside its cone first: its equation is
        # added (the active ones kept) and the orbit solved again; then the other, if it is outside now
        for _ in range(len(CONE_EQUATIONS)):
            over = [(ratio, pair) for pair, ratio in zip(("front", "back"), orbit.touchdown_ratios)
                    if ratio > mu and pair not in active]
            if not over:
                break
            active[max(over)[1]] = target
            orbit = _cone_solve(robot, speed, orbit, plain, active, options, mu, halvings)
    if orbit.flags:
        from .motors import binding_limit

        limit = binding_limit(robot, orbit.record) or orbit.flags[0]
        held = f" with the touch-down cone{'s' if len(active) > 1 else ''} held ({', '.join(active)})" if active else ""
        raise InfeasibleStride(f"no periodic {orbit.spine} stride at {orbit.speed:g} m/s inside every limit: the "
                               f"periodic stride{held} exceeds {limit}", limit=limit,
                               stride=dataclasses.replace(orbit, plain_flags=plain.flags),
                               z=orbit.orbit.z, p=orbit.orbit.p, residual_norm=orbit.residual,
                               iterations=orbit.orbit.iterations)
    return dataclasses.replace(orbit, within_limits=True, plain_flags=plain.flags)


def _cone_solve(robot: Any, speed: Any, orbit: PeriodicStride, plain: PeriodicStride, active: Mapping[str, float],
                options: Mapping[str, Any], mu: float, max_halvings: int = CONE_HALVINGS) -> PeriodicStride:
    """The orbit with the cone equations of ``active`` (pair -> target ratio) held, from ``orbit``.

    ``method="minimum_norm"`` from ``orbit``: the search (the search's parameters and the cone
    parameters :data:`CONE_FREE` free; the average speed, ``plain``'s other equations but the
    section pitch, and the cone equations) goes to the orbit nearest ``orbit`` on which the
    cones hold; the square problem (``plain``'s free parameters and the cone parameters; its
    equations, the section pitch at the search's, and the cone equations) by Newton from
    there. The targets are approached from ``orbit``'s ratios by natural continuation in equal
    steps of at most :data:`CONE_STEP` in the ratio, the step halved on a failure (at most
    ``max_halvings`` times)."""
    index = {"front": 0, "back": 1}
    start = {pair: orbit.touchdown_ratios[index[pair]] for pair in active}
    cone_free = tuple(CONE_FREE[pair] for pair in ("front", "back") if pair in active)
    free = tuple(plain.free) + cone_free
    given = options["equations"]
    explicit = isinstance(given, Mapping) and given.get("section_pitch") is not None
    base: Dict[str, Any] = {k: t for k, t in plain.equations.items() if k != "section_pitch" or explicit}
    if "section_pitch" in plain.equations and not explicit:
        base["section_pitch"] = None        # the search's pitch
    kw = dict(options)
    search_free = options["search_free"]
    if search_free is not None:
        search_free = tuple((search_free,) if isinstance(search_free, str) else search_free) + cone_free
    kw.update(method="minimum_norm", search_free=search_free, initial_jacobian=None, free=free)
    span = max(abs(t - start[pair]) for pair, t in active.items())
    done, step, halvings, current = 0.0, 1.0 / max(1, math.ceil(span / CONE_STEP)), 0, orbit
    while True:
        s = min(1.0, done + step)
        eqs = dict(base)
        eqs.update({CONE_EQUATIONS[pair]: start[pair] + s * (t - start[pair]) for pair, t in active.items()})
        kw.update(guess=current, equations=eqs, n_returns=options["n_returns"] if s == 1.0 else 1)
        try:
            current = find_periodic_stride(robot, speed, **kw)
        except (PeriodicOrbitError, InfeasibleStep, ValueError) as exc:
            halvings += 1
            if halvings > max_halvings:
                moved = [pair for pair, t in active.items() if abs(start[pair] - t) > 1e-6]
                held = [pair for pair in active if pair not in moved]
                which = " and ".join(f"the {pair} touch-down's |P_x| / P_y <= {active[pair]:.4g}" for pair in moved)
                limit = (f"the touch-down cone (mu = {mu:g}): {which} (reached {done:.3g} of the way from "
                         f"{', '.join(f'{start[pair]:.4g}' for pair in moved)}"
                         + (f"; the {' and '.join(held)} touch-down's cone held" if held else "") + ")")
                reason = getattr(exc, "reason", str(exc))
                raise InfeasibleStride(f"no periodic {plain.spine} stride at {plain.speed:g} m/s inside every limit: "
                                       f"{limit}; the last solve: {reason}", limit=limit,
                                       stride=dataclasses.replace(current, plain_flags=plain.flags),
                                       z=getattr(exc, "z", None), p=getattr(exc, "p", None),
                                       residual_norm=getattr(exc, "residual_norm", math.nan),
                                       iterations=getattr(exc, "iterations", 0)) from exc
            step *= 0.5
            continue
        done = s
        if done == 1.0:
            return current
