"""The 12-DOF model's own answer to the take-off and flight (docs/model.md step 10 and section 6 end).

Take-off (step 10): forward simulation (RK4, ``robot.simulate``) of eq. 8 with

* the two back toes held at ``(c, 0)`` (``ToeContact`` BL, BR; their multipliers are the
  ground forces, ``lambda_flex`` = their sum),
* the front legs locked at eq. 23 (``JointLock`` on the four front joints),
* the spine either following eq. 22 (``JointTrajectory.harmonic``; its multiplier is the
  actuator torque beyond the spring ``-k_s phi_S``), or driven by the spring alone
  (``spine="passive"``, no spine row), or locked at 0 (the rigid trunk),
* the back joints driven by ``u_rigid(t)`` (``flexspine.paper.rigid_torques``, variant
  ``"fourier"`` or ``"newton"``) as a linearly interpolated torque table,

from the flexible start pose (step 9) with the rigid plan's velocities at t = 0, until
``T_TO``.

Lift-off: every joint 3..11 is locked (``robot.impact``, a plastic impact: velocities
projected onto the locked set, momentum kept, kinetic energy lost), the toes released.

Flight: the locked robot falls freely (``robot.simulate`` with the nine locks, no toe
rows) until a toe that is above the ground reaches it (event ``"touchdown"``), or a time
cap.  The paper's end criterion (trunk CoM at ``y_LO + y_LA``) is reported beside it.

Everything here is the full model, not the paper's method: see ``flexible.py`` for eq. 24-26.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, List, Optional, Sequence, Tuple, Union

import numpy as np

from .energy import EnergySeries, full_model_energy
from .freeflight import FreeFlight, free_flight
from .torques import rigid_torques
from ..ground import InfeasibleRunError, below_ground, front_toe_below
from .._validate import as_finite

if TYPE_CHECKING:
    from ..trajectory import Trajectory

__all__ = [
    "SPINE_MODES",
    "TORQUE_VARIANTS",
    "FLIGHT_METHODS",
    "TakeoffPlan",
    "FullPhase",
    "FullModelResult",
    "takeoff_plan",
    "simulate_full_model",
    "run_full_models",
    "peak_friction_ratio",
    "check_dt",
    "stage_times",
    "MIN_TAKEOFF_STEPS",
    "DEFAULT_STABILIZATION",
    "loaded_friction_ratio",
]

#: Spine options of the take-off simulation.
SPINE_MODES = ("prescribed", "passive")
#: Inverse-dynamics variants for u_rigid (docs/model.md section 6 step 7 and section 7).
TORQUE_VARIANTS = ("fourier", "newton")
#: How the locked robot's flight is computed (``simulate_full_model(flight=...)``).
FLIGHT_METHODS = ("rk4", "closed_form")
#: Fewest RK4 steps accepted over a take-off (dt validation).
MIN_TAKEOFF_STEPS = 50
#: Baumgarte natural frequency [rad/s] used for every phase.  The core projects the state back
#: onto the constraints after every RK4 step (``Robot.simulate(project=True)``), which holds
#: toes and spine at round-off, so no Baumgarte term is needed.  Without projection, RK4's
#: intermediate stages lie O(h^2) off the constraint manifold and a stiff Baumgarte term reacts
#: to that artefact: the drift then grows about as w^2 above ~20 rad/s (docs/paper-flexible.md
#: has the precision table of both).
DEFAULT_STABILIZATION = 0.0

_FRONT_JOINTS = ("a_hFL", "a_kFL", "a_hFR", "a_kFR")
_LOCKED_IN_FLIGHT = tuple(range(3, 12))
_FRONT_TOES = (0, 1)
_BACK_TOES = (2, 3)


def check_dt(dt: float, T_TO: float, name: str = "dt") -> float:
    """Validate the RK4 step: finite, > 0 and at least MIN_TAKEOFF_STEPS steps per take-off.

    Parameters
    ----------
    dt : float
        RK4 step [s].
    T_TO : float
        Take-off duration [s].
    name : str, optional
        Argument name for the error message.

    Returns
    -------
    float
        ``dt`` as a float.

    Raises
    ------
    ValueError
        If ``dt`` is not finite, not > 0, or above ``T_TO / MIN_TAKEOFF_STEPS`` (the
        message names the limit).

    Examples
    --------
    >>> check_dt(1e-3, 0.2)
    0.001
    >>> check_dt(0.01, 0.2)
    Traceback (most recent call last):
    ...
    ValueError: dt = 0.01 s is too large to resolve the take-off of 0.2000 s: need at least 50 steps, i.e. dt <= 0.004 s
    """
    value = as_finite(name, dt, positive=True)
    limit = T_TO / MIN_TAKEOFF_STEPS
    if value > limit:
        raise ValueError(
            f"{name} = {value:g} s is too large to resolve the take-off of {T_TO:.4f} s: "
            f"need at least {MIN_TAKEOFF_STEPS} steps, i.e. {name} <= {limit:.3g} s"
        )
    return value


def stage_times(T: float, dt: float) -> np.ndarray:
    """Times at which RK4 samples the torques over [0, T]: t_k and t_k + h/2, (2 n + 1,).

    ``n = ceil(T / dt - 1e-9)`` steps of ``h = T / n``, the step rule of ``robot.simulate``
    (rust/core/integrator.rs).  A torque table on these knots makes the linear interpolation
    exact at every stage, so RK4 integrates the smooth u_rigid(t) at full order.

    Parameters
    ----------
    T : float
        Take-off duration [s].
    dt : float
        Requested RK4 step [s] (> 0).

    Returns
    -------
    numpy.ndarray
        (2 n + 1,) knot times [s], 0 .. T.

    Examples
    --------
    >>> stage_times(0.1, 0.03)                    # n = 4 steps of h = 0.025 s
    array([0.    , 0.0125, 0.025 , 0.0375, 0.05  , 0.0625, 0.075 , 0.0875, 0.1   ])
    """
    n = max(1, int(math.ceil(T / dt - 1e-9)))
    return np.linspace(0.0, T, 2 * n + 1)


def peak_friction_ratio(force: np.ndarray) -> Tuple[float, float]:
    """Peak |lambda_x| / lambda_y over the samples with lambda_y > 0, and the time index.

    Parameters
    ----------
    force : numpy.ndarray
        (n, 2) total ground force (lambda_x, lambda_y) [N] per sample.

    Returns
    -------
    ratio : float
        Peak |lambda_x| / lambda_y (dimensionless); nan when lambda_y is never > 0.
    index : int
        Sample where it is attained; -1 when lambda_y is never > 0.

    Examples
    --------
    >>> peak_friction_ratio(np.array([[1.0, 2.0], [3.0, 4.0], [1.0, -1.0]]))
    (0.75, 1)
    """
    f = np.asarray(force, dtype=float)
    pos = f[:, 1] > 0.0
    if not np.any(pos):
        return float("nan"), -1
    ratio = np.full(f.shape[0], -np.inf)
    ratio[pos] = np.abs(f[pos, 0]) / f[pos, 1]
    i = int(np.argmax(ratio))
    return float(ratio[i]), i


def loaded_friction_ratio(force: np.ndarray, share: float = 0.1) -> float:
    """Peak |lambda_x| / lambda_y over the samples with lambda_y >= share * max lambda_y (> 0).

    Parameters
    ----------
    force : numpy.ndarray
        (n, 2) total ground force (lambda_x, lambda_y) [N] per sample.
    share : float, optional
        Fraction of the peak lambda_y that counts as loaded (default 0.1).

    Returns
    -------
    float
        The ratio (dimensionless); nan when lambda_y is never > 0.

    Examples
    --------
    >>> force = np.array([[1.0, 2.0], [3.0, 4.0], [1.0, 0.1]])
    >>> loaded_friction_ratio(force)              # the last sample (0.1 N < 0.4 N) is left out
    0.75
    """
    f = np.asarray(force, dtype=float)
    top = float(np.max(f[:, 1]))
    if not top > 0.0:
        return float("nan")
    keep = f[:, 1] >= share * top
    return float(np.max(np.abs(f[keep, 0]) / f[keep, 1]))


@dataclass(frozen=True)
class TakeoffPlan:
    """What a take-off simulation needs: robot, start state, constraint rows, torque table.

    ``constraints`` are in the order: ToeContact BL, ToeContact BR (multipliers 0..3),
    the four front JointLocks (4..7), then the spine row if any (8).

    Attributes
    ----------
    robot : flexspine.Robot
        The simulated robot (eq. 21's k_s for a flexed trunk).
    q0, qd0 : numpy.ndarray
        (12,) start state (step 9) [m, rad; m/s, rad/s].
    T_TO : float
        Take-off duration [s].
    constraints : tuple
        The take-off's constraint rows (order above).
    torque_times : numpy.ndarray
        (k,) knots of the torque table [s] (:func:`stage_times`).
    torque_values : numpy.ndarray
        (k, 8) u_rigid at the knots, joints 4..11 [N m] (front joints 0: locked).
    dt : float
        RK4 step [s].
    spine : str
        ``"prescribed"``, ``"passive"`` or ``"locked"`` (rigid trunk).
    torques : str
        ``"fourier"`` or ``"newton"`` (:data:`TORQUE_VARIANTS`).
    k_s : float
        Spine stiffness [N m/rad].
    phi_s0 : float or None
        Start spine angle [rad]; None for the rigid trunk.
    start : flexspine.paper.spine.FlexibleStart
        The step-9 start.
    spine_motion : flexspine.paper.spine.SpineMotion or None
        Eq. 22's law for a flexed trunk.
    """

    robot: Any
    q0: np.ndarray
    qd0: np.ndarray
    T_TO: float
    constraints: Tuple[Any, ...]
    torque_times: np.ndarray
    torque_values: np.ndarray
    dt: float
    spine: str            # "prescribed", "passive" or "locked" (rigid trunk)
    torques: str          # "fourier" or "newton"
    k_s: float
    phi_s0: Optional[float]
    start: Any = None            # spine.FlexibleStart (step 9)
    spine_motion: Any = None


def takeoff_plan(rigid_flight: Any, phi_s0: Optional[float], *, dt: float, spine: str = "prescribed",
                 torques: str = "fourier", robot: Any = None, knee: str = "forward",
                 rigid_torques_result: Any = None, rigid_start: Any = None) -> TakeoffPlan:
    """Assemble the step-10 simulation for one case and start spine angle.

    ``phi_s0`` [rad] or None for the rigid trunk (spine locked at 0, spring irrelevant).
    ``dt`` [s] the RK4 step (checked: at least MIN_TAKEOFF_STEPS per take-off); the torque
    table holds u_rigid at the RK4 stage times (``stage_times``).
    ``spine`` in SPINE_MODES, ``torques`` in TORQUE_VARIANTS.  ``robot`` defaults to
    ``rigid_flight.robot``; its ``k_s`` is replaced by eq. 21 for the flexible trunk.
    ``rigid_torques_result`` lets a caller reuse one ``rigid_torques`` answer per case (it
    should be evaluated at ``stage_times(T_TO, dt)``); ``rigid_start`` one
    ``rigid_coordinates(rigid_flight, t=[0])`` (see ``spine.flexible_start``).

    Parameters
    ----------
    rigid_flight : flexspine.paper.RigidFlight
        The case's rigid-trunk solution (its T_TO, toe c and velocities).
    phi_s0 : float or None
        Start spine angle [rad]; None for the rigid trunk.
    dt : float
        RK4 step [s] (at least MIN_TAKEOFF_STEPS per take-off).
    spine : {"prescribed", "passive"}
        Spine on eq. 22 (actuator) or the spring alone (:data:`SPINE_MODES`).
    torques : {"fourier", "newton"}
        Inverse-dynamics variant of u_rigid (:data:`TORQUE_VARIANTS`).
    robot : flexspine.Robot, optional
        Default ``rigid_flight.robot``.
    knee : {"forward", "backward"}
        Back-knee branch.
    rigid_torques_result : flexspine.paper.RigidTorques, optional
        A precomputed ``rigid_torques`` answer at ``stage_times(T_TO, dt)``.
    rigid_start : optional
        A precomputed ``rigid_coordinates(rigid_flight, t=[0])``.

    Returns
    -------
    TakeoffPlan

    Raises
    ------
    ValueError
        An unknown ``spine`` or ``torques``, a bad ``dt``, or a start pose out of reach.

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import rigid_flight, table5
    >>> rf = rigid_flight(table5()[0])
    >>> plan = takeoff_plan(rf, math.radians(-20), dt=1e-3)
    >>> plan.spine, len(plan.constraints), plan.torque_values.shape
    ('prescribed', 7, (459, 8))
    """
    from flexspine import JointLock, ToeContact

    from .spine import flexible_start, spine_motion

    if spine not in SPINE_MODES:
        raise ValueError(f"spine must be one of {SPINE_MODES}, got {spine!r}")
    if torques not in TORQUE_VARIANTS:
        raise ValueError(f"torques must be one of {TORQUE_VARIANTS}, got {torques!r}")
    base = rigid_flight.robot if robot is None else robot
    case = rigid_flight.case
    T_TO = float(rigid_flight.T_TO)
    dt = check_dt(dt, T_TO)
    start = flexible_start(rigid_flight, phi_s0, robot=base, knee=knee, rigid_start=rigid_start)
    if rigid_torques_result is None:
        rigid_torques_result = rigid_torques(rigid_flight, variant=torques, t=stage_times(T_TO, dt), knee=knee)
    times = np.asarray(rigid_torques_result.t, dtype=float)
    values = np.array(rigid_torques_result.u, dtype=float)
    values[:, 0:4] = 0.0   # front joints are locked: their torque only moves the lock multiplier

    rows: List[Any] = [ToeContact("BL", point=(float(case.c), 0.0)), ToeContact("BR", point=(float(case.c), 0.0))]
    for name, index in zip(_FRONT_JOINTS, range(4, 8)):
        rows.append(JointLock(name, angle=float(start.q[index])))
    motion = None
    if phi_s0 is None:
        mode = "locked"
        k_s = float(getattr(base, "k_s", 0.0))
        sim_robot = base
        rows.append(JointLock("phi_S", angle=0.0))
    else:
        motion = spine_motion(case, start.phi_s0, robot=base)
        k_s = motion.k_s
        sim_robot = base.replace(k_s=k_s)
        mode = spine
        if spine == "prescribed":
            rows.append(motion.constraint())
    return TakeoffPlan(robot=sim_robot, q0=start.q, qd0=start.qd, T_TO=T_TO, constraints=tuple(rows),
                       torque_times=times, torque_values=values, dt=dt, spine=mode, torques=torques, k_s=k_s,
                       phi_s0=None if phi_s0 is None else start.phi_s0, start=start,
                       spine_motion=motion)


@dataclass(frozen=True)
class FullPhase:
    """Recorded full-model time series of one phase; n samples.

    t (n,) absolute time; q, qd, qdd (n, 12); u (n, 8) joint torques;
    com, com_vel (n, 2) trunk CoM (eq. 1) and its velocity; phi_B, phi_F (n,) rear and
    front trunk pitch; omega_B (n,); force (n, 2) total ground force on the robot (sum over
    toes: lambda_flex in the take-off, 0 in flight); toe_forces (n, 4, 2);
    toe_height (n, 4) (FL, FR, BL, BR); spine_torque (n,) the spine row's multiplier (the
    actuator torque beyond the spring; for the rigid trunk the locking torque; 0 when
    passive or in flight); spring_torque (n,) = -k_s phi_S; multipliers (n, m);
    energy: EnergySeries (kinetic split, gravity, spring, work of torques and constraints).

    Attributes
    ----------
    t : numpy.ndarray
        (n,) absolute time [s].
    q, qd, qdd : numpy.ndarray
        (n, 12) coordinates, rates and accelerations [m, rad; /s; /s^2].
    u : numpy.ndarray
        (n, 8) joint torques, joints 4..11 [N m].
    com, com_vel : numpy.ndarray
        (n, 2) trunk CoM (eq. 1) [m] and its velocity [m/s].
    phi_B, phi_F, omega_B : numpy.ndarray
        (n,) rear and front trunk pitch [rad], rear pitch rate [rad/s].
    force : numpy.ndarray
        (n, 2) total ground force on the robot [N].
    toe_forces : numpy.ndarray
        (n, 4, 2) ground force per toe FL, FR, BL, BR [N].
    toe_height : numpy.ndarray
        (n, 4) toe heights [m].
    spine_torque, spring_torque : numpy.ndarray
        (n,) spine actuator torque beyond the spring and -k_s phi_S [N m].
    multipliers : numpy.ndarray
        (n, m) constraint multipliers [N or N m].
    energy : flexspine.paper.energy.EnergySeries
        Energy books of the phase [J].
    toe_positions : numpy.ndarray or None
        (n, 4, 2) toe positions [m].
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    u: np.ndarray
    com: np.ndarray
    com_vel: np.ndarray
    phi_B: np.ndarray
    phi_F: np.ndarray
    omega_B: np.ndarray
    force: np.ndarray
    toe_forces: np.ndarray
    toe_height: np.ndarray
    spine_torque: np.ndarray
    spring_torque: np.ndarray
    multipliers: np.ndarray
    energy: EnergySeries
    toe_positions: Optional[np.ndarray] = None


@dataclass(frozen=True)
class FullModelResult:
    """The full model's take-off, lift-off impact and flight for one case and trunk.

    Scalars: ``impact_energy_loss`` [J] (kinetic energy lost locking all joints at
    lift-off, >= 0); ``liftoff_com_vel_before`` / ``liftoff_com_vel`` (2,) trunk CoM
    velocity before / after the impact; ``touchdown_toe`` (name or None),
    ``touchdown_time`` (absolute, nan if the cap ended the flight); ``flight_end`` one of
    "touchdown", "cap", "no_liftoff" (the impact leaves the back toes moving into the
    ground: the robot does not leave it, the flight is one sample; ``left_ground`` False); ``com_criterion_time`` the time the trunk CoM descends to
    ``y_LO + y_LA`` (nan if not reached); ``front_toe_below`` (n,) bool over the take-off
    and its summaries; ``toe_drift`` max distance of a held toe from (c, 0) [m];
    ``spine_error`` max |phi_S - eq. 22| [rad] (prescribed only, else nan);
    ``energy_residual`` max |E - E0 - W| over both phases [J];
    ``back_toe_vy_after_impact`` [m/s]; ``front_toe_below_flight`` a front toe below the
    ground at some instant of the flight (the touchdown event only sees toes coming from
    above, so such a flight is unphysical and flagged).

    Attributes
    ----------
    plan : TakeoffPlan
        The simulated plan.
    takeoff, flight : FullPhase
        The two phases.
    impact_energy_loss : float
        Kinetic energy lost in the lift-off lock [J] (>= 0).
    liftoff_com_vel_before, liftoff_com_vel : numpy.ndarray
        (2,) trunk CoM velocity before / after the lock [m/s].
    qd_after_impact : numpy.ndarray
        (12,) rates after the lock.
    flight_end : str
        ``"touchdown"``, ``"cap"`` or ``"no_liftoff"``.
    touchdown_toe : str or None
        The toe that touched down.
    touchdown_time : float
        Absolute touch-down time [s] (nan if the cap ended the flight).
    com_criterion_time : float
        When the trunk CoM reaches ``y_LO + y_LA`` [s] (nan if not).
    front_toe_below : numpy.ndarray
        (n,) bool per take-off sample.
    toe_drift : float
        Largest distance of a held toe from (c, 0) [m].
    spine_error : float
        Largest |phi_S - eq. 22| [rad] (prescribed only, else nan).
    energy_residual : float
        Largest |E - E0 - W| over both phases [J].
    takeoff_event : str or None
        An event that ended the take-off early, if any.
    left_ground : bool
        False for ``flight_end == "no_liftoff"``.
    back_toe_vy_after_impact : float
        Vertical back-toe velocity after the lock [m/s].
    front_toe_below_flight : bool
        A front toe below the ground at some instant of the flight.
    """

    plan: TakeoffPlan
    takeoff: FullPhase
    flight: FullPhase
    impact_energy_loss: float
    liftoff_com_vel_before: np.ndarray
    liftoff_com_vel: np.ndarray
    qd_after_impact: np.ndarray
    flight_end: str
    touchdown_toe: Optional[str]
    touchdown_time: float
    com_criterion_time: float
    front_toe_below: np.ndarray
    toe_drift: float
    spine_error: float
    energy_residual: float
    takeoff_event: Optional[str] = None
    left_ground: bool = True
    back_toe_vy_after_impact: float = float("nan")
    front_toe_below_flight: bool = False

    @property
    def spine(self) -> str:
        """The plan's spine mode: "prescribed", "passive" or "locked"."""
        return self.plan.spine

    @property
    def torques(self) -> str:
        """The plan's u_rigid variant: "fourier" or "newton"."""
        return self.plan.torques

    @property
    def front_toe_ever_below(self) -> bool:
        """True when a front toe is below the ground at some instant of the take-off."""
        return bool(np.any(self.front_toe_below))

    @property
    def front_toe_min_height(self) -> float:
        """Lowest front-toe height over the take-off [m] (negative = below the ground)."""
        return float(np.min(self.takeoff.toe_height[:, list(_FRONT_TOES)]))

    @property
    def infeasible_reason(self) -> str:
        """Why the run left the model's validity ("" if it did not): a front toe below the
        ground in the take-off, no lift-off, a toe below the ground in the flight (the
        touch-down event only sees toes coming from above), a flight ended by its cap."""
        reasons = []
        take = below_ground(self.takeoff.t, self.takeoff.toe_height, "take-off", _FRONT_TOES)
        if take:
            reasons.append(take)
        if self.flight_end == "no_liftoff":
            reasons.append(f"no lift-off: after the lift-off lock the back toes move into the ground "
                           f"(v_y = {self.back_toe_vy_after_impact:.4g} m/s)")
        else:
            fl = below_ground(self.flight.t, self.flight.toe_height, "flight")
            if fl:
                reasons.append(fl)
        if self.flight_end == "cap":
            reasons.append(f"flight: reached its cap of {float(self.flight.t[-1] - self.flight.t[0]):.4g} s "
                           "without a touch-down")
        return "; ".join(reasons)

    @property
    def feasible(self) -> bool:
        """True when the run stayed valid (:attr:`infeasible_reason` is empty)."""
        return not self.infeasible_reason

    def require_feasible(self) -> "FullModelResult":
        """This result if it is feasible, else :class:`InfeasibleRunError` with its reason.

        Returns
        -------
        FullModelResult
            ``self``.

        Raises
        ------
        InfeasibleRunError
            If the run left the model's validity (:attr:`infeasible_reason`).

        Examples
        --------
        >>> import math
        >>> from flexspine.paper import table5, flexible_flight
        >>> full = flexible_flight(table5()[0], math.radians(-15), dt=2e-3).full.detail
        >>> full.require_feasible() is full
        True
        """
        reason = self.infeasible_reason
        if reason:
            raise InfeasibleRunError(f"the full-model run is infeasible: {reason}")
        return self

    @property
    def lambda_flex(self) -> np.ndarray:
        """(n, 2) sum of the two back toes' constraint forces over the take-off (step 10)."""
        return self.takeoff.force

    @property
    def friction_ratio(self) -> float:
        """Peak |lambda_x| / lambda_y over the take-off samples with lambda_y > 0."""
        return peak_friction_ratio(self.takeoff.force)[0]


def _record(robot: Any, traj: Any, k_s: float, spine_row: Optional[int], work0: Sequence[float] = (0.0, 0.0),
            constraint_rows: Sequence[Tuple[str, Any]] = (),
            torque_table: Optional[Tuple[np.ndarray, np.ndarray]] = None) -> FullPhase:
    """One phase's recorded series and energy books (``torque_table`` (knots, values): the torques were that
    linear table, its work integrated exactly, :func:`flexspine.paper.energy.table_work`)."""
    t = np.asarray(traj.t, dtype=float)
    q = np.asarray(traj.q, dtype=float)
    qd = np.asarray(traj.qd, dtype=float)
    qdd = np.asarray(traj.qdd, dtype=float)
    u = np.asarray(traj.u, dtype=float)
    mult = np.asarray(traj.multipliers, dtype=float).reshape(len(t), -1)
    toe_forces = np.asarray(traj.toe_forces, dtype=float)
    kin = getattr(traj, "kinematics", None)      # closed-form flights carry their kinematics
    if kin is not None:
        com, com_vel, toes = kin["trunk_com"], kin["trunk_com_velocity"], kin["toe_positions"]
        terms, toe_vel = kin["energy_terms"], kin["toe_velocities"]
    else:
        com = np.asarray(robot.trunk_com(q), dtype=float)
        com_vel = np.asarray(robot.trunk_com_velocity(q, qd), dtype=float)
        toes = np.asarray(robot.toe_positions(q), dtype=float)
        terms, toe_vel = None, None
    spine_torque = mult[:, spine_row] if spine_row is not None else np.zeros(len(t))
    table = None if torque_table is None else (torque_table[0], torque_table[1], qdd)
    energy = full_model_energy(robot, t, q, qd, u, mult, constraint_rows, work0=work0, terms=terms,
                               toe_velocities=toe_vel, torque_table=table)
    return FullPhase(
        t=t, q=q, qd=qd, qdd=qdd, u=u, com=com, com_vel=com_vel,
        phi_B=q[:, 2].copy(), phi_F=q[:, 2] + q[:, 3], omega_B=qd[:, 2].copy(),
        force=toe_forces.sum(axis=1), toe_forces=toe_forces, toe_height=toes[:, :, 1].copy(),
        spine_torque=np.asarray(spine_torque, dtype=float), spring_torque=-k_s * q[:, 3],
        multipliers=mult, energy=energy, toe_positions=toes,
    )


def _crossing_time(t: np.ndarray, y: np.ndarray, level: float) -> float:
    """First time after the maximum of y where y falls to ``level`` (linear interpolation)."""
    if len(t) < 2:
        return float("nan")
    top = int(np.argmax(y))
    below = np.nonzero(y[top:] <= level)[0]
    if len(below) == 0:
        return float("nan")
    j = top + int(below[0])
    if j == 0:
        return float(t[0])
    y0, y1 = y[j - 1], y[j]
    s = 0.0 if y1 == y0 else (y0 - level) / (y0 - y1)
    return float(t[j - 1] + s * (t[j] - t[j - 1]))


#: The take-off's multipliers, (kind, index) each: ("toe", (toe, axis)) for the back toes, ("joint", q index)
#: for the back legs' joints and, last, the spine where it is held (prescribed or locked).
TAKEOFF_ROWS: Tuple[Tuple[str, Any], ...] = (("toe", (2, 0)), ("toe", (2, 1)), ("toe", (3, 0)), ("toe", (3, 1)),
                                             ("joint", 4), ("joint", 5), ("joint", 6), ("joint", 7), ("joint", 3))


def _takeoff_rows(plan: TakeoffPlan) -> List[Tuple[str, Any]]:
    """(kind, index) per multiplier of the plan's take-off (:data:`TAKEOFF_ROWS`, the spine's where held)."""
    return list(TAKEOFF_ROWS if plan.spine in ("prescribed", "locked") else TAKEOFF_ROWS[:-1])


def simulate_full_model(plan: TakeoffPlan, *, flight_cap: float = 1.0, y_LA: Optional[float] = None,
                        stabilization: float = DEFAULT_STABILIZATION, project: bool = True,
                        takeoff_traj: Any = None, flight: str = "rk4") -> FullModelResult:
    """Run take-off, lift-off impact and flight of the full model for one TakeoffPlan.

    The RK4 step is ``plan.dt``; ``flight_cap`` [s] longest flight simulated; ``y_LA`` the
    landing height of the paper's criterion (measured from the lift-off trunk CoM; default:
    none reported); ``stabilization`` the Baumgarte frequency [rad/s] of both phases;
    ``project`` whether each RK4 step ends with a projection onto the constraints.
    ``takeoff_traj`` lets a batched caller pass an already simulated take-off Trajectory.
    ``flight`` in FLIGHT_METHODS: "rk4" simulates the locked robot's flight with
    ``robot.simulate``; "closed_form" evaluates the rigid body's free flight exactly
    (``freeflight.free_flight``: same grid and touchdown rule, states equal to RK4's error).

    Parameters
    ----------
    plan : TakeoffPlan
        The take-off to simulate (its ``dt`` is the RK4 step).
    flight_cap : float
        Longest flight [s] (finite, > 0).
    y_LA : float, optional
        Landing height of the paper's criterion below the lift-off trunk CoM [m].
    stabilization : float
        Baumgarte frequency [rad/s] of both phases (default :data:`DEFAULT_STABILIZATION`).
    project : bool
        End each RK4 step with a projection onto the constraints.
    takeoff_traj : flexspine.Trajectory, optional
        An already simulated take-off of ``plan``.
    flight : {"rk4", "closed_form"}
        How the locked flight is computed (:data:`FLIGHT_METHODS`).

    Returns
    -------
    FullModelResult

    Raises
    ------
    ValueError
        A ``plan`` that is not a TakeoffPlan, an unknown ``flight``, a ``flight_cap`` not
        finite and > 0, a ``y_LA`` not finite, a ``stabilization`` not finite and >= 0, a
        ``project`` not a bool (and the core's errors for bad inputs).

    A run that leaves the model's validity (a front toe below the ground, no lift-off, a toe
    below the ground in flight, a flight ended by ``flight_cap``) is returned marked:
    ``result.feasible`` is False and ``result.infeasible_reason`` says what, where and when
    (``result.require_feasible()`` raises :class:`InfeasibleRunError` instead).

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import rigid_flight, table5
    >>> rf = rigid_flight(table5()[0])
    >>> plan = takeoff_plan(rf, math.radians(-20), dt=1e-3)
    >>> result = simulate_full_model(plan, y_LA=rf.case.y_LA)
    >>> result.flight_end, result.touchdown_toe, round(result.impact_energy_loss, 3)
    ('touchdown', 'FL', 11.138)
    >>> bool(result.toe_drift < 1e-12 and result.energy_residual < 1e-4)
    True
    """
    if flight not in FLIGHT_METHODS:
        raise ValueError(f"flight must be one of {FLIGHT_METHODS}, got {flight!r}")
    from flexspine import JointLock

    if not isinstance(plan, TakeoffPlan):
        raise ValueError(f"plan must be a flexspine.paper.fullmodel.TakeoffPlan (takeoff_plan), got "
                         f"{type(plan).__name__}")
    dt = plan.dt
    flight_cap = as_finite("flight_cap", flight_cap, positive=True)
    if y_LA is not None:
        y_LA = as_finite("y_LA", y_LA)
    stabilization = as_finite("stabilization", stabilization, nonnegative=True)
    if not isinstance(project, (bool, np.bool_)):
        raise ValueError(f"project must be True or False, got {project!r}")
    robot = plan.robot
    if takeoff_traj is None:
        takeoff_traj = robot.simulate(plan.q0, plan.qd0, t_end=plan.T_TO, dt=dt, t0=0.0,
                                      constraints=list(plan.constraints),
                                      torques=(plan.torque_times, plan.torque_values),
                                      events=(), stabilization=stabilization, project=project)
    spine_row = 8 if plan.spine in ("prescribed", "locked") else None
    rows = _takeoff_rows(plan)
    takeoff = _record(robot, takeoff_traj, plan.k_s, spine_row, constraint_rows=rows)

    # lift-off: lock every joint (plastic impact), release the toes
    q_lo = takeoff.q[-1].copy()
    qd_before = takeoff.qd[-1].copy()
    t_lo = float(takeoff.t[-1])
    locks = [JointLock(i, angle=float(q_lo[i])) for i in _LOCKED_IN_FLIGHT]
    qd_after = np.asarray(robot.impact(q_lo, qd_before, locks, t=t_lo), dtype=float)
    ke_before = float(robot.energy(q_lo, qd_before)[0])
    ke_after = float(robot.energy(q_lo, qd_after)[0])
    loss = ke_before - ke_after

    # flight: locked robot, no toe rows, until a toe reaches the ground.  If the impact leaves the
    # back toes moving into the ground, the robot does not lift off: the flight is empty.
    toe_v = np.asarray(robot.toe_velocities(q_lo, qd_after), dtype=float)
    lifts = bool(np.max(toe_v[list(_BACK_TOES), 1]) > 0.0)
    flight_traj: Union[FreeFlight, Trajectory, _Still]
    if lifts and flight == "closed_form":
        flight_traj = free_flight(robot, q_lo, qd_after, t_lo, dt=dt, cap=flight_cap)
    elif lifts:
        flight_traj = robot.simulate(q_lo, qd_after, t_end=t_lo + flight_cap, dt=dt, t0=t_lo, constraints=locks,
                                     torques=None, events=("touchdown",), stabilization=stabilization,
                                     project=project)
    else:
        flight_traj = _still(t_lo, q_lo, qd_after, len(locks))
    e_end = takeoff.energy
    work0 = (float(e_end.work_torques[-1]), float(e_end.work_constraints[-1]) - loss)
    flown = _record(robot, flight_traj, plan.k_s, None,
                    work0=work0, constraint_rows=[("joint", i) for i in _LOCKED_IN_FLIGHT])
    # the flight continues the take-off's books: the impact loss is booked as (negative) constraint
    # work at the lift-off instant, so total - reference - works stays the take-off's residual scale

    event = getattr(flight_traj, "event", None)
    if not lifts:
        end, toe, t_td = "no_liftoff", None, t_lo
    elif event == "touchdown":
        end, toe, t_td = "touchdown", getattr(flight_traj, "event_toe", None), float(flight_traj.event_time)
    else:
        end, toe, t_td = "cap", None, float("nan")
    y_lo = float(takeoff.com[-1, 1])
    t_com = _crossing_time(flown.t, flown.com[:, 1], y_lo + y_LA) if y_LA is not None else float("nan")

    front = front_toe_below(takeoff.toe_height)
    held = takeoff.toe_height[:, list(_BACK_TOES)]
    if takeoff.toe_positions is None:  # _record fills them on every phase
        raise ValueError("the take-off record has no toe positions")
    toes_xy = takeoff.toe_positions[:, list(_BACK_TOES), :]
    c = float(plan.constraints[0].point[0]) if hasattr(plan.constraints[0], "point") else float("nan")
    target = np.array([c, 0.0])
    drift = float(np.max(np.linalg.norm(toes_xy - target, axis=2))) if math.isfinite(c) else float(np.max(np.abs(held)))
    if plan.spine == "prescribed" and plan.spine_motion is not None:
        spine_error = float(np.max(np.abs(takeoff.q[:, 3] - plan.spine_motion.angle(takeoff.t))))
    elif plan.spine == "locked":
        spine_error = float(np.max(np.abs(takeoff.q[:, 3])))
    else:
        spine_error = float("nan")
    residual = max(float(np.max(np.abs(takeoff.energy.residual))), float(np.max(np.abs(flown.energy.residual))))
    return FullModelResult(
        plan=plan, takeoff=takeoff, flight=flown, impact_energy_loss=loss,
        liftoff_com_vel_before=takeoff.com_vel[-1].copy(),
        liftoff_com_vel=np.asarray(robot.trunk_com_velocity(q_lo, qd_after), dtype=float),
        qd_after_impact=qd_after, flight_end=end, touchdown_toe=toe, touchdown_time=t_td,
        com_criterion_time=t_com, front_toe_below=front, toe_drift=drift, spine_error=spine_error,
        energy_residual=residual, takeoff_event=getattr(takeoff_traj, "event", None),
        left_ground=lifts, back_toe_vy_after_impact=float(np.max(toe_v[list(_BACK_TOES), 1])),
        front_toe_below_flight=bool(np.any(front_toe_below(flown.toe_height))),
    )


class _Still:
    """A one-sample 'trajectory' at lift-off, for a robot that does not leave the ground."""

    def __init__(self, t: float, q: np.ndarray, qd: np.ndarray, rows: int) -> None:
        self.t = np.array([t])
        self.q = q[None, :].copy()
        self.qd = qd[None, :].copy()
        self.qdd = np.zeros((1, 12))
        self.u = np.zeros((1, 8))
        self.multipliers = np.zeros((1, rows))
        self.toe_forces = np.zeros((1, 4, 2))
        self.event = "no_liftoff"
        self.event_toe = None
        self.event_time = t


def _still(t: float, q: np.ndarray, qd: np.ndarray, rows: int) -> _Still:
    return _Still(t, q, qd, rows)


def run_full_models(plans: Sequence[TakeoffPlan], *, flight_cap: float = 1.0,
                    y_LA: Optional[Sequence[Optional[float]]] = None, workers: Optional[int] = None,
                    stabilization: float = DEFAULT_STABILIZATION,
                    progress: Optional[Callable[[int, int], None]] = None) -> List[FullModelResult]:
    """simulate_full_model for many plans, in a thread pool (the Rust core releases the GIL).

    ``workers`` defaults to the number of CPUs; 1 runs sequentially.  ``progress(done,
    total)`` is called from the calling thread as runs finish.  Results keep the plans' order.

    Parameters
    ----------
    plans : sequence of TakeoffPlan
        The take-offs.
    flight_cap : float
        Longest flight [s].
    y_LA : sequence of float or None, optional
        One landing height [m] (or None) per plan.
    workers : int, optional
        Threads (default the number of CPUs; 1 runs sequentially).
    stabilization : float
        Baumgarte frequency [rad/s].
    progress : callable, optional
        ``progress(done, total)``.

    Returns
    -------
    list of FullModelResult
        In the order of ``plans``.

    Raises
    ------
    ValueError
        If ``y_LA`` has not one entry per plan (and as :func:`simulate_full_model`).

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import rigid_flight, table5
    >>> rf = rigid_flight(table5()[0])
    >>> plan = takeoff_plan(rf, math.radians(-20), dt=1e-3)
    >>> results = run_full_models([takeoff_plan(rf, None, dt=1e-3), plan], workers=1)
    >>> [r.spine for r in results]
    ['locked', 'prescribed']
    """
    import os
    from concurrent.futures import ThreadPoolExecutor, as_completed

    ys = list(y_LA) if y_LA is not None else [None] * len(plans)
    if len(ys) != len(plans):
        raise ValueError(f"y_LA must have one entry per plan ({len(plans)}), got {len(ys)}")
    n = workers if workers is not None else (os.cpu_count() or 1)
    total = len(plans)
    if n <= 1 or total <= 1:
        out = []
        for k, (p, y) in enumerate(zip(plans, ys)):
            out.append(simulate_full_model(p, flight_cap=flight_cap, y_LA=y, stabilization=stabilization))
            if progress is not None:
                progress(k + 1, total)
        return out
    results: List[Optional[FullModelResult]] = [None] * total
    with ThreadPoolExecutor(max_workers=n) as pool:
        futures = {pool.submit(simulate_full_model, p, flight_cap=flight_cap, y_LA=y,
                               stabilization=stabilization): k for k, (p, y) in enumerate(zip(plans, ys))}
        for done, fut in enumerate(as_completed(futures), start=1):
            results[futures[fut]] = fut.result()
            if progress is not None:
                progress(done, total)
    return [r for r in results if r is not None]
