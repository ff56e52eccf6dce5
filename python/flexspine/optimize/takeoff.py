"""The best consistent take-off of a design under the limits (docs/optimize.md, docs/model.md 8, 10).

Variables (own units; the solver sees them divided by ``SCALES``):

* every design: the lift-off CoM velocity ``v_x, v_y`` [m/s] (with the touch-down state and
  T_TO it fixes the whole-robot impulses ``I = m (v_LO - v_G0) + m g T_TO e_y``), the stance
  duration ``T`` [s], the force shape ``beta = f T`` (eq. 14's frequency f relative to the
  stance; the proportional shape ``lambda_x = (I_x / I_y) lambda_y``), the toe position ``c`` [m];
* ``"passive"``: the touch-down spine angle ``phi_s0`` [rad] and ``log10 k_s`` [N m/rad]
  (the RK4 steps grow so that the stiffest spring stays stable: ``h sqrt(k_s (M^-1)_33) <= 0.2``);
* ``"actuated"``: ``phi_s0`` and the spine law's end angle and rate ``phi_LO`` [rad],
  ``dphi_LO`` [rad/s] (a cubic Hermite ``JointTrajectory`` from the touch-down's angle and
  rate to them over T), the spine motor's torque beyond the spring.

Touch-down state: the given one's rear trunk and front legs, the spine bent to ``phi_s0``,
the back legs placed on ``(c, 0)`` at rest, and every rate scaled by one factor s so that
the total energy (kinetic + gravity + spring) equals ``energy`` (default: the given state's):
``s^2 T(q, qd) + V(q) = E``. Designs compared from one touch-down therefore start with equal
total energy, exactly.

Constraints (all on the recorded RK4 samples of the plan, a fixed number of steps): the
landing chord angle ``theta_LA = theta_la`` (eq. 9's flight of the locked robot); friction
``|I_x / I_y| <= mu`` (the proportional shape's ratio, exact); ``min lambda_y >= 0`` over the
open stance (exact); the back toes rise after the lift-off lock; the front toes above the
ground; every joint in its range; every motor's torque inside its envelope
(``|tau| <= tau_p``, ``tau <= tau_s max(0, 1 - omega/omega_0)``, ``-tau <= tau_s max(0, 1 + omega/omega_0)``,
each with a margin of TORQUE_MARGIN of the torque; zero torque beyond the no-load speed is allowed),
the actuator torques being the inverse dynamics' joint rows (legs, front locks, the spine
motor of an actuated spine).

Objectives (maximised): ``"distance"`` the CoM's horizontal travel from lift-off to the first
toe touch-down of the locked robot (a rigid body: closed form, root of the lowest toe's
height), ``"apex"`` the CoM's apex height, ``"speed"`` the lift-off CoM speed v_x.

The optimum is re-simulated by :func:`flexspine.takeoff.track_takeoff` (the full model under
CoM feedback, the core's RK4 flight to the touch-down event) and checked by
:func:`flexspine.feasibility.check_feasibility`; the tracker runs it once more with the back
toes in unilateral Coulomb contact of ``limits.mu``: where the plan is inside mu, a slide, an
early lift-off or an objective off by more than 1e-3 makes the optimum infeasible.

Gradients (``gradient="exact"``, the default): :meth:`TakeoffProblem.exact_derivatives`, the
core's run derivatives along the variables' own directions at every RK4 sample
(:func:`flexspine.takeoff.sensitivity.seeded_sensitivities`) chained through every row;
``gradient="central"``: central differences of whole runs.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
from numpy.typing import ArrayLike

from .. import _core
from ..constraints import JointLock, JointTrajectory, specs, toe_rows
from ..feasibility import check_feasibility
from ..gait import gait_laws
from ..limits import Limits
from ..numerics.fourier import fit_lambda_y
from ..takeoff.forces import series_minimum
from ..takeoff.plan import TakeoffPlan, plan_takeoff
from ..takeoff.plan import _run as _single_plan
from ..takeoff.liftoff import LOCKED_IN_FLIGHT
from ..takeoff.pose import BACK_LEGS, knee_branch, place_back_legs
from ..takeoff.sensitivity import seeded_sensitivities
from ..takeoff.track import open_loop_takeoff, track_takeoff
from .nlp import FD_STEP, NLProblem, NLPSolution, OptimizationError, solve_nlp
from .result import KKT_TOLERANCE, START_AGREEMENT, VIOLATION_TOLERANCE, OptimizationResult

__all__ = ["optimize_takeoff", "TakeoffProblem", "DESIGNS", "TAKEOFF_OBJECTIVES", "K_S_BOUNDS",
           "DEFAULT_STEPS", "design_robot", "GRADIENTS"]

#: The trunk designs.
DESIGNS = ("rigid", "passive", "actuated")
#: Gradient sources of :func:`optimize_takeoff` by name: the core's exact run derivatives chained
#: through every row (:meth:`TakeoffProblem.exact_derivatives`), or central differences of whole runs.
GRADIENTS = ("exact", "central")
#: Objectives of a take-off.
TAKEOFF_OBJECTIVES = ("distance", "apex", "speed")
#: Bounds of a passive spine's stiffness k_s [N m/rad] (the variable is log10 k_s).
K_S_BOUNDS = (10.0, 1e4)
#: RK4 steps per take-off (dt = T / DEFAULT_STEPS: the samples move smoothly with T).
DEFAULT_STEPS = 120
#: Margins kept inside the limits so that the re-simulation's round-off cannot cross them.
ANGLE_MARGIN = 1e-7
TORQUE_MARGIN = 1e-6
HEIGHT_MARGIN = 1e-7
#: The default start's lift-off v_x over the trunk's touch-down speed (Table 5's targets: 1.12 .. 1.35).
START_SPEEDUP = 1.2
#: Landing height of G below lift-off [m] for eq. 9's flight time (Table 5's).
Y_LA = -0.05

_BOUNDS = {"v_x": (0.3, 15.0), "v_y": (0.5, 4.0), "T": (0.05, 0.3), "beta": (0.15, 0.85),
           "phi_LO_rate": (-30.0, 30.0), "log10_k_s": (math.log10(K_S_BOUNDS[0]), math.log10(K_S_BOUNDS[1]))}
SCALES = {"v_x": 1.0, "v_y": 1.0, "T": 0.1, "beta": 0.1, "c": 0.1, "phi_s0": 0.5, "log10_k_s": 1.0,
          "phi_LO": 0.5, "phi_LO_rate": 5.0}
_MOTOR_JOINTS = (("a_hFL", 4), ("a_kFL", 5), ("a_hBL", 8), ("a_kBL", 9))


def design_robot(robot: Any, design: str, *, k_s: Optional[float] = None, spine_motor_mass: float = 0.0) -> Any:
    """The robot of a design: its limits (a spine motor only for ``"actuated"``) and its k_s.

    Parameters
    ----------
    robot : flexspine.Robot
        The robot, with limits.
    design : {"rigid", "passive", "actuated"}
        The trunk design.
    k_s : float, optional
        The passive spine's stiffness [N m/rad] (default the robot's).
    spine_motor_mass : float, optional
        Mass [kg] of the spine motor, added to the rear trunk of the actuated design
        (default 0: the limits' source gives no actuator mass).

    Returns
    -------
    flexspine.Robot

    Raises
    ------
    ValueError
        An unknown design, a robot without limits, an actuated design whose limits have
        no spine motor, a negative or non-finite mass or k_s.

    Examples
    --------
    >>> import flexspine
    >>> rigid = design_robot(flexspine.Robot.bqr3(), "rigid")
    >>> rigid.limits["phi_S"].motor is None, design_robot(flexspine.Robot.bqr3(), "actuated").limits["phi_S"].motor is None
    (True, False)
    """
    if design not in DESIGNS:
        raise ValueError(f"design must be one of {DESIGNS}, got {design!r}")
    if not hasattr(robot, "limits") or not hasattr(robot, "total_mass"):
        raise ValueError(f"robot must be a flexspine.Robot, got {type(robot).__name__}")
    lim = robot.limits
    if not isinstance(lim, Limits):
        raise ValueError("robot has no limits: the designs are compared under equal limits (docs/limits.md); "
                         "give a robot with limits (Robot.bqr3() or robot.replace(limits=...))")
    mass = _real("spine_motor_mass", spine_motor_mass)
    if mass < 0.0:
        raise ValueError(f"spine_motor_mass must be >= 0 kg, got {mass}")
    if design == "actuated":
        if lim["phi_S"].motor is None:
            raise ValueError("design 'actuated' needs a spine motor in robot.limits['phi_S'].motor")
        return robot.replace(m_bB=robot.m_bB + mass)
    out = robot.replace(limits=lim.replace_joint("phi_S", motor=None))
    if k_s is not None:
        k = _real("k_s", k_s)
        if not k >= 0.0:
            raise ValueError(f"k_s must be >= 0 N m/rad, got {k}")
        out = out.replace(k_s=k)
    return out


def _real(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    return v


def _touchdown(touchdown: Any) -> Tuple[np.ndarray, np.ndarray]:
    if hasattr(touchdown, "q") and hasattr(touchdown, "qd"):
        q, qd = touchdown.q, touchdown.qd
    elif isinstance(touchdown, (tuple, list)) and len(touchdown) == 2:
        q, qd = touchdown
    else:
        raise ValueError("touchdown must be a pair (q0, qd0) of 12-vectors or a state with .q and .qd, "
                         f"got {type(touchdown).__name__}")
    out = []
    for name, v in (("touchdown q0", q), ("touchdown qd0", qd)):
        try:
            a = np.array(v, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be 12 numbers, got {v!r}") from None
        if a.shape != (12,) or not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be 12 finite numbers, got shape {a.shape}")
        out.append(a)
    return out[0], out[1]


@dataclass(frozen=True)
class _Eval:
    run: Any
    robot: Any
    value: float
    g: np.ndarray
    touchdown_time: float


@dataclass(frozen=True)
class _Tangents:
    """What the rows' and the objective's derivatives are chained from, each ``(..., n)`` in the
    variables (:meth:`TakeoffProblem.exact_derivatives`): the seeded replay of the take-off and the
    lift-off lock at its end."""
    sens: Any               # the seeded replay (flexspine.takeoff.sensitivity.SeededSensitivities)
    imp: np.ndarray         # (2,) the planned impulse I
    d_imp: np.ndarray       # (2, n) dI
    a_unit: np.ndarray      # eq. 14's coefficients per unit vertical impulse
    da_unit: np.ndarray     # (harmonics, n) their derivatives
    d_omega: np.ndarray     # (n,) d omega of the force law
    q_t: np.ndarray         # (12,) the take-off's last state, before the lock
    dq_t: np.ndarray        # (12, n)
    qd_lo: np.ndarray       # (12,) the rates after the lift-off lock
    dqd_lo: np.ndarray      # (12, n)
    d_lo: np.ndarray        # (3, 24) d(v_Gx, v_Gy, theta_LA) / d(q, qd) before the lock
    d_vg: np.ndarray        # (2, n) d v_G
    v_g: np.ndarray         # (2,) v_G after the lock
    d_tf: float             # d theta_LA / d T_FL
    d_flight: np.ndarray    # (n,) d T_FL
    jac_t: np.ndarray       # (4, 2, 12) the toe Jacobians at q_t


class TakeoffProblem:
    """The take-off NLP of one design from one touch-down state (module docstring).

    Parameters
    ----------
    robot : flexspine.Robot
        The robot with its limits.
    touchdown : (q0, qd0) or a state with ``.q``, ``.qd``
        The touch-down state.
    design : {"rigid", "passive", "actuated"}
    objective : {"distance", "apex", "speed"}
    limits : flexspine.limits.Limits, optional
        Other limits than ``robot.limits``.
    theta_la : float or None
        Landing chord angle [rad] (default -15 deg); None leaves it free.
    energy : float, optional
        Touch-down total energy [J] (default the given state's on ``robot``).
    steps : int
        RK4 steps per take-off (default :data:`DEFAULT_STEPS`, 50 .. 20000).
    k_s : float, optional
        Fix a passive spine's k_s [N m/rad] instead of optimising it.
    spine_motor_mass : float
        See :func:`design_robot`.
    """

    def __init__(self, robot: Any, touchdown: Any, *, design: str = "rigid", objective: str = "distance",
                 limits: Optional[Limits] = None, theta_la: Optional[float] = math.radians(-15.0),
                 energy: Optional[float] = None, steps: int = DEFAULT_STEPS, k_s: Optional[float] = None,
                 spine_motor_mass: float = 0.0):
        if not hasattr(robot, "_model") or not hasattr(robot, "total_mass"):
            raise ValueError(f"robot must be a flexspine.Robot, got {type(robot).__name__}")
        if limits is not None:
            if not isinstance(limits, Limits):
                raise ValueError(f"limits must be a flexspine.limits.Limits, got {type(limits).__name__}")
            robot = robot.replace(limits=limits)
        if design not in DESIGNS:
            raise ValueError(f"design must be one of {DESIGNS}, got {design!r}")
        if objective not in TAKEOFF_OBJECTIVES:
            raise ValueError(f"objective must be one of {TAKEOFF_OBJECTIVES} for a take-off, got {objective!r}")
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or not 50 <= int(steps) <= 20000:
            raise ValueError(f"steps must be an int in 50 .. 20000, got {steps!r}")
        self.theta_la = None if theta_la is None else _real("theta_la", theta_la)
        if k_s is not None and design != "passive":
            raise ValueError(f"k_s fixes a passive spine's stiffness; design {design!r} has none")
        self.k_fixed = None if k_s is None else _real("k_s", k_s)
        if self.k_fixed is not None and not self.k_fixed > 0.0:
            raise ValueError(f"k_s must be > 0 N m/rad, got {self.k_fixed}")
        self.robot = design_robot(robot, design, spine_motor_mass=spine_motor_mass)
        self.q0, self.qd0 = _touchdown(touchdown)
        self.knee = knee_branch(self.q0)
        e_given = float(sum(robot.energy(self.q0, self.qd0)))
        self.energy = e_given if energy is None else _real("energy", energy)
        self.design, self.objective, self.steps = design, objective, int(steps)
        lim = self.robot.limits
        self.mu = float(lim.mu)
        spine = lim["phi_S"]
        reach = 0.9 * float(self.robot.l1 + self.robot.l2)
        x_hip = float(self.q0[0])
        bounds: Dict[str, Tuple[float, float]] = {k: _BOUNDS[k] for k in ("v_x", "v_y", "T", "beta")}
        bounds["c"] = (x_hip - reach, x_hip + reach)
        names = ["v_x", "v_y", "T", "beta", "c"]
        if design in ("passive", "actuated"):
            names.append("phi_s0")
            bounds["phi_s0"] = (spine.lo + ANGLE_MARGIN, spine.hi - ANGLE_MARGIN)
        if design == "passive" and self.k_fixed is None:
            names.append("log10_k_s")
            bounds["log10_k_s"] = _BOUNDS["log10_k_s"]
        if design == "actuated":
            names += ["phi_LO", "phi_LO_rate"]
            bounds["phi_LO"] = (spine.lo + ANGLE_MARGIN, spine.hi - ANGLE_MARGIN)
            bounds["phi_LO_rate"] = _BOUNDS["phi_LO_rate"]
        if design == "passive":
            # RK4 needs h omega <= 0.25 for the spring (the core refuses larger steps):
            # omega^2 ~ k_s (M^-1)_33, at the stiffest k_s and the longest stance
            k_max = self.k_fixed if self.k_fixed is not None else K_S_BOUNDS[1]
            inv33 = float(np.linalg.inv(np.asarray(self.robot.mass_matrix(self.q0), dtype=float))[3, 3])
            need = math.ceil(1.25 * bounds["T"][1] * math.sqrt(k_max * inv33) / 0.25)
            self.steps = max(self.steps, int(need))
            if self.steps > 20000:
                raise ValueError(f"k_s = {k_max:g} N m/rad needs {self.steps} RK4 steps per take-off, more than 20000")
        self.names = tuple(names)
        self.lower = np.array([bounds[n][0] for n in names])
        self.upper = np.array([bounds[n][1] for n in names])
        self.scale = np.array([SCALES[n] for n in names])
        self._moving = [(j.joint, j.index, j) for j in lim]
        self.evaluations = 0

    # ------------------------------------------------------------------ one evaluation
    def unpack(self, x: ArrayLike) -> Dict[str, float]:
        """The variables by name.

        Parameters
        ----------
        x : array_like
            The variables in ``names`` order.

        Returns
        -------
        dict of str to float

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.studies.compare_spines import touchdown_state
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = TakeoffProblem(robot, touchdown_state(robot, 2.5), design="rigid")
        >>> problem.unpack([3.0, 1.4, 0.2, 0.4, 0.17])
        {'v_x': 3.0, 'v_y': 1.4, 'T': 0.2, 'beta': 0.4, 'c': 0.17}
        """
        return dict(zip(self.names, np.asarray(x, dtype=float).reshape(-1).tolist()))

    def robot_at(self, v: Dict[str, float]) -> Any:
        """The design's robot at the variables (a passive spine's k_s).

        Parameters
        ----------
        v : dict of str to float
            The variables by name (:meth:`unpack`).

        Returns
        -------
        flexspine.Robot

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.studies.compare_spines import touchdown_state
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = TakeoffProblem(robot, touchdown_state(robot, 2.5), design="rigid")
        >>> problem.robot_at({}).limits["phi_S"].motor is None       # the rigid trunk has no spine motor
        True
        """
        if self.design != "passive":
            return self.robot
        k = self.k_fixed if self.k_fixed is not None else 10.0 ** v["log10_k_s"]
        return self.robot.replace(k_s=float(k))

    def touchdown_state(self, v: Dict[str, float], robot: Any) -> Tuple[np.ndarray, np.ndarray]:
        """(q0, qd0) of the variables: spine at phi_s0, back legs on c, rates scaled to the energy.

        Parameters
        ----------
        v : dict of str to float
            The variables by name (``c``, and ``phi_s0`` for a flexible design).
        robot : flexspine.Robot
            The design's robot (:meth:`robot_at`).

        Returns
        -------
        q0, qd0 : numpy.ndarray
            (12,) the touch-down state; its total energy is ``energy``.

        Raises
        ------
        ValueError
            If c is out of reach, or the pose's potential and spring energy reach the total.

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.studies.compare_spines import touchdown_state
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = TakeoffProblem(robot, touchdown_state(robot, 2.5), design="rigid")
        >>> q, qd = problem.touchdown_state({"c": 0.17}, problem.robot)
        >>> bool(abs(sum(problem.robot.energy(q, qd)) - problem.energy) < 1e-9 * problem.energy)
        True
        """
        q = self.q0.copy()
        if "phi_s0" in v:
            q[3] = v["phi_s0"]
        qp, qdp = place_back_legs(robot, q, self.qd0, v["c"], self.knee)
        kin, pot = (float(e) for e in robot.energy(qp, qdp))
        if not kin > 0.0 or not self.energy - pot > 0.0:
            raise ValueError(f"energy: the touch-down pose has V = {pot:.6g} J, not below E = {self.energy:.6g} J "
                             "(the spring and gravity take all of it)")
        return qp, qdp * math.sqrt((self.energy - pot) / kin)

    def _spine(self, v: Dict[str, float], q0: np.ndarray, qd0: np.ndarray) -> Any:
        if self.design == "passive":
            return "passive"
        if self.design == "actuated":
            return JointTrajectory.table("phi_S", [0.0, v["T"]], [q0[3], v["phi_LO"]], [qd0[3], v["phi_LO_rate"]])
        return None

    def plan(self, x: ArrayLike) -> Tuple[TakeoffPlan, Any]:
        """The consistent plan at x (:func:`flexspine.plan_takeoff`, toe at c) and the robot it was planned for.

        Parameters
        ----------
        x : array_like
            The variables.

        Returns
        -------
        plan : flexspine.takeoff.TakeoffPlan
        robot : flexspine.Robot

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.studies.compare_spines import touchdown_state
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = TakeoffProblem(robot, touchdown_state(robot, 2.5), design="rigid")
        >>> plan, _ = problem.plan([3.0, 1.4, 0.2284, 0.4596, 0.1777])
        >>> len(plan.t) == problem.steps + 1, plan.force_shape
        (True, 'proportional')
        """
        v = self.unpack(x)
        robot = self.robot_at(v)
        q0, qd0 = self.touchdown_state(v, robot)
        T = v["T"]
        plan = plan_takeoff(robot, q0, qd0, (v["v_x"], v["v_y"]), duration=T, frequency=v["beta"] / T,
                            force_shape="proportional", toe=v["c"], spine=self._spine(v, q0, qd0), y_la=Y_LA,
                            knee=self.knee, dt=T / self.steps)
        return plan, robot

    def _motion(self, x: ArrayLike) -> Tuple[Any, Any]:
        """The planner's one motion at x without its diagnostics (the NLP's inner evaluation):
        the same RK4 run as :meth:`plan` (``flexspine.takeoff.plan``'s single plan at c)."""
        v = self.unpack(x)
        robot = self.robot_at(v)
        q0, qd0 = self.touchdown_state(v, robot)
        T = v["T"]
        target = np.array([v["v_x"], v["v_y"]])
        g = float(robot.g)
        flight_time = (v["v_y"] + math.sqrt(v["v_y"] ** 2 - 2.0 * g * Y_LA)) / g
        run = _single_plan(robot, q0, qd0, v["c"], self.knee, "proportional", v["beta"] / T, T, T / self.steps,
                           target, flight_time, self._spine(v, q0, qd0), check_force=False)
        return run, robot

    def evaluate(self, x: ArrayLike) -> _Eval:
        """Objective and constraint rows at x.

        Parameters
        ----------
        x : array_like
            The variables.

        Returns
        -------
        result
            ``.value`` the objective (maximised), ``.g`` the constraint rows (bounds:
            :meth:`bounds_of_g`), ``.run`` the planner's motion, ``.robot``, ``.touchdown_time``.

        Raises
        ------
        ValueError
            Where the model cannot run (toe out of reach, a take-off the planner cannot follow).

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.studies.compare_spines import touchdown_state
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = TakeoffProblem(robot, touchdown_state(robot, 2.5), design="rigid")
        >>> ev = problem.evaluate([3.0, 1.4, 0.2284, 0.4596, 0.1777])
        >>> round(ev.value, 4), ev.g.shape == problem.bounds_of_g()[0].shape
        (1.2054, True)
        """
        self.evaluations += 1
        run, robot = self._motion(x)
        g, _ = self._rows(run, robot)
        value, t_td, _ = self._objective(run, robot)
        return _Eval(run=run, robot=robot, value=value, g=g, touchdown_time=t_td)

    def _rows(self, run: Any, robot: Any, tan: Optional[_Tangents] = None) -> Tuple[np.ndarray, Optional[np.ndarray]]:
        """The constraint rows at the planner's motion ``run`` (:meth:`bounds_of_g`'s order) and, with
        ``tan``, their derivatives ``(m, n)`` in the variables, each row's value beside its derivative
        by the chain rule (:meth:`exact_derivatives`); the derivatives read the seeded replay's run."""
        lo = run.liftoff
        tr = run.traj
        m_tot = float(robot.total_mass)
        g_acc = float(robot.g)
        rows: List[np.ndarray] = []
        drows: List[np.ndarray] = []
        if self.theta_la is not None:
            rows.append(np.array([lo.theta_LA - self.theta_la]))
            if tan is not None:
                drows.append((tan.d_lo[2] @ tan.sens.dx + float(tan.d_tf) * tan.d_flight)[None, :])
        imp = run.planned.impulse
        rows.append(np.array([imp[0] / imp[1]]))
        if tan is not None:
            drows.append(((tan.d_imp[0] * tan.imp[1] - tan.imp[0] * tan.d_imp[1]) / tan.imp[1] ** 2)[None, :])
        lmin = series_minimum(run.planned.y, run.planned.duration, interior=True)[0]
        rows.append(np.array([lmin / (m_tot * g_acc)]))
        if tan is not None:
            drows.append(_series_minimum_derivative(run.planned, tan.imp, tan.d_imp, tan.a_unit, tan.da_unit,
                                                    tan.d_omega)[None, :] / (m_tot * g_acc))
        back_vy = np.asarray(robot.toe_velocities(lo.q, lo.qd), dtype=float)[2:4, 1]
        rows.append(np.array([float(np.min(back_vy))]))
        if tan is not None:
            dvd_t = np.asarray(_core.toe_velocity_derivative(robot._model, tan.q_t, tan.qd_lo), dtype=float)
            toe = 2 + int(np.argmin((tan.jac_t[:, 1, :] @ tan.qd_lo)[2:4]))
            drows.append((tan.jac_t[toe, 1] @ tan.dqd_lo + dvd_t[toe, 1] @ tan.dq_t)[None, :])
        q, qd = tr.q, tr.qd
        if q.shape[0] != self.steps + 1:
            raise ValueError(f"the take-off took {q.shape[0] - 1} steps, not {self.steps}")
        # per-sample rows: front-toe height, joint ranges, motor torques
        if tan is not None:
            ts = tan.sens.trajectory
            dq_k, dqd_k = tan.sens.dx_steps[:, :12, :], tan.sens.dx_steps[:, 12:, :]
            jac_k = np.asarray(robot.toe_jacobians(ts.q), dtype=float)
        toes = np.asarray(robot.toe_positions(q), dtype=float)
        rows.append(toes[:, 0, 1])
        if tan is not None:
            drows.append(np.einsum("kj,kjn->kn", jac_k[:, 0, 1, :], dq_k))
        for _, k, _j in self._moving:
            rows.append(q[:, k])
            if tan is not None:
                drows.append(dq_k[:, k, :])
        motors = self._motor_rows(robot)
        tau = np.asarray(robot.inverse_dynamics(q, qd, tr.qdd, tr.toe_forces), dtype=float)
        if motors and tan is not None:
            id_q, id_qd, id_qdd = (np.asarray(a, dtype=float) for a in
                                   robot.inverse_dynamics_derivatives(ts.q, ts.qd, ts.qdd, ts.toe_forces))
            dtau = (np.einsum("kij,kjn->kin", id_q, dq_k) + np.einsum("kij,kjn->kin", id_qd, dqd_k)
                    + np.einsum("kij,kjn->kin", id_qdd, tan.sens.dqdd))
            for t_i, r in toe_rows(run.constraints).items():
                # tau = ... - J_i^T lambda_i: the toe forces are the toe rows' multipliers
                dtau -= np.einsum("kai,kan->kin", jac_k[:, t_i], tan.sens.dmu[:, r:r + 2, :])
        for _name, k, motor in motors:
            t_k, w = tau[:, k], qd[:, k]
            stall = motor.stall_torque if motor.stall_torque is not None else motor.peak_torque
            p = motor.peak_torque
            grow = 1.0 + TORQUE_MARGIN
            rows.append(t_k / p)
            rows.append((grow * t_k - stall * np.maximum(0.0, 1.0 - w / motor.no_load_speed)) / p)
            rows.append((-grow * t_k - stall * np.maximum(0.0, 1.0 + w / motor.no_load_speed)) / p)
            if tan is not None:
                w_s, d_t, d_w = ts.qd[:, k], dtau[:, k, :], dqd_k[:, k, :]
                w0 = motor.no_load_speed
                drows.append(d_t / p)
                drows.append((grow * d_t + (stall / w0) * ((1.0 - w_s / w0) > 0.0)[:, None] * d_w) / p)
                drows.append((-grow * d_t - (stall / w0) * ((1.0 + w_s / w0) > 0.0)[:, None] * d_w) / p)
        return np.concatenate(rows), (np.concatenate(drows) if tan is not None else None)

    def _objective(self, run: Any, robot: Any, tan: Optional[_Tangents] = None) -> Tuple[float, float,
                                                                                         Optional[np.ndarray]]:
        """The objective (maximised) at the planner's motion ``run``, the touch-down time (the distance
        objective's; nan otherwise) and, with ``tan``, d(objective)/dx ``(n,)`` (:meth:`exact_derivatives`)."""
        lo = run.liftoff
        g_acc = float(robot.g)
        t_td = math.nan
        dvalue: Optional[np.ndarray] = None
        if self.objective == "distance":
            t_td, i = _first_touchdown(robot, lo)
            value = float(lo.v_G[0]) * t_td
            if tan is not None:
                # the touch-down time's implicit function: toe i's height is zero there
                jg_t = np.asarray(_core.com_derivatives(robot._model, tan.q_t, tan.qd_lo)[0], dtype=float)
                d = np.asarray(robot.toe_positions(tan.q_t), dtype=float)[i] - lo.r_G
                om = float(lo.omega)
                sn, cs = math.sin(om * t_td), math.cos(om * t_td)
                rate = float(lo.v_G[1]) - g_acc * t_td + om * (d[0] * cs - d[1] * sn)
                dq_t, jac_t = tan.dq_t, tan.jac_t
                dh = (jg_t[1] @ dq_t + t_td * tan.d_vg[1] + t_td * (d[0] * cs - d[1] * sn) * tan.dqd_lo[2]
                      + sn * ((jac_t[i, 0] - jg_t[0]) @ dq_t) + cs * ((jac_t[i, 1] - jg_t[1]) @ dq_t))
                dvalue = tan.d_vg[0] * t_td + float(tan.v_g[0]) * (-dh / rate)
        elif self.objective == "apex":
            value = float(lo.r_G[1]) + max(0.0, float(lo.v_G[1])) ** 2 / (2.0 * g_acc)
            if tan is not None:
                jg_t = np.asarray(_core.com_derivatives(robot._model, tan.q_t, tan.qd_lo)[0], dtype=float)
                dvalue = jg_t[1] @ tan.dq_t + (max(0.0, float(tan.v_g[1])) / g_acc) * tan.d_vg[1]
        else:
            value = float(lo.v_G[0])
            if tan is not None:
                dvalue = tan.d_vg[0]
        return value, t_td, dvalue

    # ------------------------------------------------------------------ exact derivatives
    def _touchdown_tangent(self, v: Dict[str, float], robot: Any) -> Tuple[np.ndarray, np.ndarray, np.ndarray,
                                                                             np.ndarray]:
        """The touch-down state of :meth:`touchdown_state` and its derivatives ``(12, n)`` in the variables.

        The back legs' placement is the implicit function ``p_toe(q) = (c, 0)``, ``J_toe(q) qd = 0``
        of each back leg (the core's toe Jacobians and toe velocities' derivative); the rates'
        scale ``s = sqrt((E - V(q)) / T(q, qd))`` is differentiated through ``dV/dq`` (the
        inverse dynamics at rest: gravity and spring), ``dV/dk_s = phi_S^2 / 2`` and
        ``dT = qd^T M dqd + qd^T (dM/dq dq) qd / 2`` (the core's mass-matrix derivative)."""
        n = len(self.names)
        idx = {k: i for i, k in enumerate(self.names)}
        q = self.q0.copy()
        if "phi_s0" in v:
            q[3] = v["phi_s0"]
        qp, qdp = place_back_legs(robot, q, self.qd0, v["c"], self.knee)
        model = robot._model
        jac = np.asarray(robot.toe_jacobians(qp), dtype=float)
        dvd = np.asarray(_core.toe_velocity_derivative(model, qp, qdp), dtype=float)
        dq, dqd = np.zeros((12, n)), np.zeros((12, n))
        moves: List[Tuple[int, np.ndarray]] = [(idx["c"], np.zeros(12))]
        if "phi_s0" in idx:
            e3 = np.zeros(12)
            e3[3] = 1.0
            moves.append((idx["phi_s0"], e3))
        for col, free in moves:
            d = free.copy()
            for toe, (hip, knee) in zip((2, 3), BACK_LEGS):
                legs = [hip, knee]
                want = (np.array([1.0, 0.0]) if col == idx["c"] else np.zeros(2)) - jac[toe] @ free
                d[legs] = np.linalg.solve(jac[toe][:, legs], want)
            dv = np.zeros(12)
            for toe, (hip, knee) in zip((2, 3), BACK_LEGS):
                legs = [hip, knee]
                dv[legs] = np.linalg.solve(jac[toe][:, legs], -(dvd[toe] @ d))
            dq[:, col], dqd[:, col] = d, dv
        kin, pot = (float(e) for e in robot.energy(qp, qdp))
        scale = math.sqrt((self.energy - pot) / kin)
        mass = np.asarray(robot.mass_matrix(qp), dtype=float)
        dmass = np.asarray(robot.mass_matrix_derivative(qp, qdp), dtype=float)
        dpot = np.asarray(robot.inverse_dynamics(qp, np.zeros(12), np.zeros(12)), dtype=float)
        dkin_q = 0.5 * qdp @ dmass                          # d T / dq
        dkin = dkin_q @ dq + (mass @ qdp) @ dqd
        dv_pot = dpot @ dq
        if "log10_k_s" in idx:
            dv_pot[idx["log10_k_s"]] += 0.5 * qp[3] ** 2 * float(robot.k_s) * math.log(10.0)
        dscale = scale * (-0.5 * dv_pot / (self.energy - pot) - 0.5 * dkin / kin)
        return qp, qdp * scale, dq, np.outer(qdp, dscale) + scale * dqd

    def exact_derivatives(self, x: ArrayLike) -> Tuple[np.ndarray, np.ndarray]:
        """d(value)/dx and d(g)/dx at x by the chain rule through the core's exact run derivatives.

        The core replays the take-off along the variables' own directions (the seed ``dz/dx``
        of its inputs: the touch-down state, the force law's coefficients, its frequency
        ``omega = 2 pi beta / T``, the toe points, the spine law's knots, k_s, the end time
        ``T`` with the step ``T / steps``) and returns the tangent at every RK4 sample
        (:func:`flexspine.takeoff.sensitivity.seeded_sensitivities`); every row follows by
        the chain rule: the toe Jacobians (front-toe heights), the inverse dynamics'
        derivatives and the toe forces' (motor torques), the lift-off lock's and the landing
        attitude's (the core's ``liftoff_derivatives``, the lock's impact
        derivatives), the touch-down time's implicit function (flight distance). The fit of
        the planned force's two coefficients to ``(beta, T)`` (a 3 x 3 linear solve, no model)
        is differentiated by central differences. With an actuated spine the T column is a
        central difference of whole runs: T also moves the spine table's end knot, which is
        no direction of the core.

        Parameters
        ----------
        x : array_like
            The variables.

        Returns
        -------
        dvalue : numpy.ndarray
            (n,) derivative of the objective (the maximised value).
        dg : numpy.ndarray
            (m, n) derivative of :meth:`evaluate`'s rows.

        Raises
        ------
        ValueError
            Where the model cannot run (as :meth:`evaluate`).

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.studies.compare_spines import touchdown_state
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = TakeoffProblem(robot, touchdown_state(robot, 2.5), design="rigid")
        >>> dv, dg = problem.exact_derivatives([3.0, 1.4, 0.2284, 0.4596, 0.1777])
        >>> dv.shape, dg.shape == (problem.bounds_of_g()[0].size, 5)
        ((5,), True)
        """
        x = np.asarray(x, dtype=float).reshape(-1)
        v = self.unpack(x)
        names = self.names
        n = len(names)
        idx = {k: i for i, k in enumerate(names)}
        robot = self.robot_at(v)
        model = robot._model
        m_tot, g_acc = float(robot.total_mass), float(robot.g)
        T, beta = v["T"], v["beta"]
        unit = np.zeros((n, n))
        np.fill_diagonal(unit, 1.0)
        q0, qd0, dq0, dqd0 = self._touchdown_tangent(v, robot)
        run, _ = self._motion(x)
        # the law's inputs: impulses, coefficients, reference start, frequency
        jg0, dvg0 = (np.asarray(a, dtype=float) for a in _core.com_derivatives(model, run.q0, run.qd0))
        dr0, dv0 = jg0 @ dq0, dvg0 @ dq0 + jg0 @ dqd0
        imp = np.asarray(run.planned.impulse, dtype=float)
        d_imp = -m_tot * dv0
        d_imp[0] += m_tot * unit[idx["v_x"]]
        d_imp[1] += m_tot * unit[idx["v_y"]]
        d_imp[1] += m_tot * g_acc * unit[idx["T"]]
        a_unit, da_unit = _unit_fit(beta, T, idx, n)
        sin = np.asarray(run.planned.sin, dtype=float)
        cos = np.asarray(run.planned.cos, dtype=float)
        harm = sin.shape[0]
        if not np.allclose(sin, np.outer(a_unit, imp), rtol=1e-9, atol=1e-9 * float(np.abs(sin).max())):
            raise ValueError("plan: the proportional force is not I a(beta, T) (an unknown force shape)")
        d_sin = np.zeros((harm, 2, n))
        for axis in (0, 1):
            d_sin[:, axis, :] = np.outer(a_unit, d_imp[axis]) + imp[axis] * da_unit
        law = np.concatenate([d_sin.reshape(2 * harm, n), np.zeros((cos.size, n)), dr0, dv0, np.zeros((2, n))])
        omega = float(run.planned.omega)
        d_omega = 2.0 * math.pi * (unit[idx["beta"]] / T - beta * unit[idx["T"]] / (T * T))
        points = np.zeros((4, n))
        points[0] = points[2] = unit[idx["c"]]
        targets: List[np.ndarray] = []
        for con in run.constraints:
            if isinstance(con, JointLock):
                targets.append(np.zeros((1, n)))     # the front legs' and a rigid spine's angles: given
            elif isinstance(con, JointTrajectory):
                # the actuated spine's table: angles (phi_s0, phi_LO), then rates (phi_S'(0), phi_LO_rate)
                knots = np.zeros((4, n))
                knots[0], knots[2] = dq0[3], dqd0[3]
                knots[1], knots[3] = unit[idx["phi_LO"]], unit[idx["phi_LO_rate"]]
                targets.append(knots)
        seed: Dict[str, Any] = {"x0": np.concatenate([dq0, dqd0]), "law": law, "omega": d_omega[None, :],
                                "points": points, "t_end": unit[idx["T"]][None, :]}
        if targets:
            seed["targets"] = np.concatenate(targets)
        if "log10_k_s" in idx:
            params = np.zeros((len(_core.PARAMETER_NAMES), n))
            params[list(_core.PARAMETER_NAMES).index("k_s")] = float(robot.k_s) * math.log(10.0) * unit[idx["log10_k_s"]]
            seed["params"] = params
        drive = ("toe_force", omega, sin.tolist(), cos.tolist(), run.r0.tolist(), run.v0.tolist(), m_tot, g_acc,
                 0.0, 0.0)
        sens = seeded_sensitivities(robot, run.q0, run.qd0, run.constraints, drive, seed, t_end=T, dt=T / self.steps)
        tr = sens.trajectory
        if tr.q.shape[0] != self.steps + 1:
            raise ValueError(f"the take-off took {tr.q.shape[0] - 1} steps, not {self.steps}")
        q_t, qd_t = tr.q[-1], tr.qd[-1]
        dq_t, dqd_t = sens.dx[:12], sens.dx[12:]
        # the lift-off lock and the landing attitude
        v_y = v["v_y"]
        root = math.sqrt(v_y * v_y - 2.0 * g_acc * Y_LA)
        flight_time = (v_y + root) / g_acc
        d_flight = (1.0 + v_y / root) / g_acc * unit[idx["v_y"]]
        _, v_g, _, d_lo, d_tf = _core.liftoff_derivatives(model, q_t, qd_t, flight_time)
        d_lo = np.asarray(d_lo, dtype=float)
        locks = [JointLock(i, angle=float(q_t[i])) for i in LOCKED_IN_FLIGHT]
        ddq, ddqd, _, _ = _core.impact_derivatives(model, q_t, qd_t, specs(locks))
        qd_lo = np.asarray(robot.impact(q_t, qd_t, locks), dtype=float)
        dqd_lo = np.asarray(ddq, dtype=float) @ dq_t + np.asarray(ddqd, dtype=float) @ dqd_t
        tan = _Tangents(sens=sens, imp=imp, d_imp=d_imp, a_unit=a_unit, da_unit=da_unit, d_omega=d_omega, q_t=q_t,
                        dq_t=dq_t, qd_lo=qd_lo, dqd_lo=dqd_lo, d_lo=d_lo, d_vg=d_lo[:2] @ sens.dx, v_g=v_g,
                        d_tf=float(d_tf), d_flight=d_flight, jac_t=np.asarray(robot.toe_jacobians(q_t), dtype=float))
        _, dg = self._rows(run, robot, tan)
        _, _, dvalue = self._objective(run, robot, tan)
        if dg is None or dvalue is None:
            raise RuntimeError("the rows' derivatives were not formed")     # unreachable: tan is given
        if self.design == "actuated":
            # T moves the spine table's end knot too: that column by central differences of whole runs
            col = idx["T"]
            fv, fg = self._central_column(x, col)
            dvalue[col], dg[:, col] = fv, fg
        return np.asarray(dvalue, dtype=float), dg

    def _central_column(self, x: np.ndarray, col: int) -> Tuple[float, np.ndarray]:
        """d(value, g)/dx_col by the central stencil of :func:`flexspine.optimize.nlp.central_differences`."""
        h = FD_STEP * max(1.0, abs(x[col] / self.scale[col])) * self.scale[col]
        e = np.zeros_like(x)
        e[col] = h
        if x[col] - h >= self.lower[col] and x[col] + h <= self.upper[col]:
            p, m = self.evaluate(x + e), self.evaluate(x - e)
            return (p.value - m.value) / (2.0 * h), (p.g - m.g) / (2.0 * h)
        sgn = 1.0 if x[col] + 2.0 * h <= self.upper[col] else -1.0
        e0, e1, e2 = self.evaluate(x), self.evaluate(x + sgn * e), self.evaluate(x + 2.0 * sgn * e)
        return (sgn * (-3.0 * e0.value + 4.0 * e1.value - e2.value) / (2.0 * h),
                sgn * (-3.0 * e0.g + 4.0 * e1.g - e2.g) / (2.0 * h))

    def _motor_rows(self, robot: Any) -> List[Tuple[str, int, Any]]:
        lim = robot.limits
        out = [(name, k, lim[name].motor) for name, k in _MOTOR_JOINTS if lim[name].motor is not None]
        if self.design == "actuated":
            out.append(("phi_S", 3, lim["phi_S"].motor))
        return out

    def bounds_of_g(self) -> Tuple[np.ndarray, np.ndarray, Tuple[str, ...]]:
        """(g_lower, g_upper, row names) of :meth:`evaluate`'s rows.

        Returns
        -------
        g_lower, g_upper : numpy.ndarray
            The rows' bounds (equal for an equality).
        names : tuple of str
            Each row's name (``"theta_LA"``, ``"friction"``, ``"torque_a_hBL"``, ...).

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.studies.compare_spines import touchdown_state
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = TakeoffProblem(robot, touchdown_state(robot, 2.5), design="rigid")
        >>> lo, hi, names = problem.bounds_of_g()
        >>> names[:3], float(hi[1])
        (('theta_LA', 'friction', 'lambda_y_min'), 0.8)
        """
        n = self.steps + 1
        lo: List[np.ndarray] = []
        hi: List[np.ndarray] = []
        names: List[str] = []

        def add(name: str, count: int, a: float, b: float) -> None:
            lo.append(np.full(count, a))
            hi.append(np.full(count, b))
            names.extend([name] * count)

        if self.theta_la is not None:
            add("theta_LA", 1, 0.0, 0.0)
        add("friction", 1, -self.mu, self.mu)
        add("lambda_y_min", 1, 0.0, math.inf)
        add("back_toes_rise", 1, 0.0, math.inf)
        add("front_toe_height", n, HEIGHT_MARGIN, math.inf)
        for name, _, j in self._moving:
            add(f"range_{name}", n, j.lo + ANGLE_MARGIN, j.hi - ANGLE_MARGIN)
        for name, _, _m in self._motor_rows(self.robot):
            add(f"torque_{name}", n, -1.0 + TORQUE_MARGIN, 1.0 - TORQUE_MARGIN)
            add(f"driving_{name}", n, -math.inf, 0.0)
            add(f"driving_{name}", n, -math.inf, 0.0)
        return np.concatenate(lo), np.concatenate(hi), tuple(names)

    def nlp(self, gradient: Union[str, Callable[..., Any]] = "exact") -> NLProblem:
        """The problem in :func:`flexspine.optimize.nlp.solve_nlp`'s form (objective: minus the value).

        Parameters
        ----------
        gradient : "exact", "central" or callable
            ``"exact"``: :meth:`exact_derivatives`; ``"central"``: central differences of whole
            runs; or a callable (:class:`~flexspine.optimize.nlp.NLProblem`).

        Returns
        -------
        flexspine.optimize.nlp.NLProblem

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.studies.compare_spines import touchdown_state
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = TakeoffProblem(robot, touchdown_state(robot, 2.5), design="rigid")
        >>> problem.nlp().names
        ('v_x', 'v_y', 'T', 'beta', 'c')
        """
        glo, ghi, gnames = self.bounds_of_g()

        def fun(x: np.ndarray) -> Tuple[float, np.ndarray]:
            ev = self.evaluate(x)
            return -ev.value, ev.g

        def exact(x: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
            try:
                dv, dg = self.exact_derivatives(x)
            except (ValueError, ArithmeticError, _core.SimulationError):
                # where the model cannot run (the value is nan there too): IPOPT backs off
                return np.full(len(self.names), math.nan), np.full((glo.size, len(self.names)), math.nan)
            return -dv, dg

        if isinstance(gradient, str) and gradient not in GRADIENTS:
            raise ValueError(f"gradient must be one of {GRADIENTS} or a callable, got {gradient!r}")
        source: Union[str, Callable[..., Any]] = exact if gradient == "exact" else gradient
        return NLProblem(self.names, self.lower, self.upper, self.scale, fun, glo, ghi, gradient=source,
                         constraint_names=gnames)

    def default_start(self) -> np.ndarray:
        """The start: v_x = START_SPEEDUP x the trunk's touch-down speed, v_y = 1.4 m/s, the gait laws' T and
        f at the trunk's speed, and the c at which the planner's toe solve lands at theta_la.

        Returns
        -------
        numpy.ndarray
            The start, in ``names`` order, inside the bounds.

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.studies.compare_spines import touchdown_state
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = TakeoffProblem(robot, touchdown_state(robot, 2.5), design="rigid")
        >>> [round(float(v), 3) for v in problem.default_start()[:2]]
        [3.0, 1.4]
        """
        robot = self.robot_at({"log10_k_s": 3.0})
        v_trunk = float(np.asarray(robot.trunk_com_velocity(self.q0, self.qd0), dtype=float)[0])
        vx = float(np.clip(START_SPEEDUP * v_trunk, *_BOUNDS["v_x"]))
        try:
            laws = gait_laws(v_trunk)
            T, beta = float(laws.T_TO), float(laws.f * laws.T_TO)
        except ValueError:
            T, beta = 0.15, 0.35
        start = {"v_x": vx, "v_y": 1.4, "T": T, "beta": beta, "c": float(np.asarray(robot.toe_positions(self.q0))[2, 0]),
                 "phi_s0": float(self.q0[3]), "log10_k_s": 3.0, "phi_LO": float(self.q0[3]), "phi_LO_rate": 0.0}
        return self._with_solved_toe(start)

    def _with_solved_toe(self, start: Dict[str, float]) -> np.ndarray:
        x = np.array([start[n] for n in self.names])
        if self.theta_la is None:
            return np.clip(x, self.lower, self.upper)
        v = self.unpack(x)
        robot = self.robot_at(v)
        try:
            q0, qd0 = self.touchdown_state(v, robot)
            plan = plan_takeoff(robot, q0, qd0, (v["v_x"], v["v_y"]), duration=v["T"], frequency=v["beta"] / v["T"],
                                force_shape="proportional", toe="solve", theta_la=self.theta_la,
                                spine=self._spine(v, q0, qd0),
                                y_la=Y_LA, knee=self.knee, dt=v["T"] / self.steps, toe_start=v["c"])
            x[self.names.index("c")] = plan.c
        except ValueError:
            pass
        return np.clip(x, self.lower, self.upper)

    def starts(self, count: int, seed: int = 0) -> List[np.ndarray]:
        """``count`` starts: the default one, then seeded perturbations of it (+-15 % in v, T, beta).

        Parameters
        ----------
        count : int
            Number of starts.
        seed : int, optional
            Seed of the perturbations.

        Returns
        -------
        list of numpy.ndarray

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.studies.compare_spines import touchdown_state
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = TakeoffProblem(robot, touchdown_state(robot, 2.5), design="rigid")
        >>> len(problem.starts(2, seed=1))
        2
        """
        base = self.default_start()
        out = [base]
        rng = np.random.default_rng(seed)
        for _ in range(count - 1):
            v = self.unpack(base)
            for k in ("v_x", "v_y", "T", "beta"):
                v[k] *= float(rng.uniform(0.85, 1.15))
            if "phi_s0" in v:
                v["phi_s0"] = float(rng.uniform(-0.3, 0.3))
                if "phi_LO" in v:
                    v["phi_LO"] = v["phi_s0"]
            if "log10_k_s" in v:
                v["log10_k_s"] = float(rng.uniform(2.0, 3.9))
            out.append(self._with_solved_toe(v))
        return out

    def resimulate(self, x: ArrayLike, mu: Optional[float] = None) -> Dict[str, Any]:
        """The optimum run again, three ways, each with its own flight (the core's RK4 to the
        touch-down event): the full model under the plan's feed-forward torques at every RK4
        stage (:func:`flexspine.takeoff.open_loop_takeoff`), checked against the limits by
        :func:`flexspine.feasibility.check_feasibility`; the CoM tracker
        (:func:`flexspine.takeoff.track_takeoff`), whose objective is the reported
        re-simulation; and the same tracker on the real contact, the back toes in unilateral
        Coulomb contact of ``mu`` (``contact=FrictionContact(("BL", "BR"), mu)``, docs/contact.md
        "Friction in the take-off"; docs/optimize.md "Re-simulation on the real contact").

        Parameters
        ----------
        x : array_like
            The variables.
        mu : float, optional
            The real contact's friction coefficient (default the robot's ``limits.mu``, the NLP's).

        Returns
        -------
        dict
            ``{"value", "open_loop_value", "run", "tracked", "feasibility", "tracked_feasibility",
            "contact_run", "contact_value", "contact_event", "contact_inside", "contact_mu"}``:
            ``contact_run`` the real-contact TakeoffRun (None when the contact has no unique
            answer), ``contact_value`` its objective (nan then), ``contact_event`` what the real
            contact raised ("" for none): ``slide ...`` (:func:`flexspine.feasibility.slide_reason`),
            ``lift-off ...`` (a back toe free more than ``LIFTOFF_TOL`` before T_TO) or
            ``painleve ...`` (:class:`flexspine.ContactError`); ``contact_inside`` the plan's
            friction demand within mu (to ``VIOLATION_TOLERANCE``) and its normal force >= 0.

        Raises
        ------
        ValueError
            ``mu`` not a positive finite number.

        Examples
        --------
        >>> import flexspine
        >>> from flexspine.studies.compare_spines import touchdown_state
        >>> robot = flexspine.Robot.bqr3()
        >>> problem = TakeoffProblem(robot, touchdown_state(robot, 2.5), design="rigid")
        >>> again = problem.resimulate([3.0, 1.4, 0.2284, 0.4596, 0.1777])
        >>> bool(abs(again["value"] - problem.evaluate([3.0, 1.4, 0.2284, 0.4596, 0.1777]).value) < 1e-3)
        True
        >>> again["contact_event"], bool(abs(again["contact_value"] - again["value"]) < 1e-9)
        ('', True)
        """
        from .. import ContactError
        from ..constraints import FrictionContact
        from ..feasibility import slide_reason
        from ..stride.map import LIFTOFF_TOL

        plan, robot = self.plan(x)
        if mu is None:
            mu_v = float(robot.limits.mu)
        else:
            if isinstance(mu, bool) or not isinstance(mu, (int, float, np.integer, np.floating)) or \
                    not (math.isfinite(float(mu)) and float(mu) > 0.0):
                raise ValueError(f"mu must be a positive finite friction coefficient, got {mu!r}")
            mu_v = float(mu)
        run = open_loop_takeoff(plan)
        tracked = track_takeoff(plan)
        inside = bool(plan.diagnostics.mu_needed <= mu_v + VIOLATION_TOLERANCE
                      and plan.diagnostics.min_lambda_y >= -VIOLATION_TOLERANCE * float(robot.total_mass) * float(robot.g))
        real: Optional[Any] = None
        real_value, event = math.nan, ""
        try:
            real = track_takeoff(plan, contact=FrictionContact(("BL", "BR"), mu_v))
        except ContactError as exc:
            event = f"painleve: the back toes' Coulomb contact (mu = {mu_v:g}) in the take-off: {exc}"
        if real is not None:
            real_value = self._run_value(robot, real)
            tr = real.takeoff_trajectory
            events = [slide_reason(robot, tr, "take-off")]
            codes = np.asarray(tr.mode_codes)[:, 2:4]
            early = np.any(codes == 0, axis=1) & (np.asarray(tr.t) < plan.duration - LIFTOFF_TOL)
            if np.any(early):
                k = int(np.argmax(early))
                toe = ("BL", "BR")[int(np.argmax(codes[k] == 0))]
                events.append(f"lift-off: toe {toe} leaves the ground in the take-off at t = {float(tr.t[k]):.6g} s, "
                              f"{plan.duration - float(tr.t[k]):.4g} s before T_TO (mu = {mu_v:g})")
            event = "; ".join(e for e in events if e)
        return {"value": self._run_value(robot, tracked), "open_loop_value": self._run_value(robot, run),
                "run": run, "tracked": tracked, "feasibility": check_feasibility(robot, run),
                "tracked_feasibility": check_feasibility(robot, tracked), "contact_run": real,
                "contact_value": real_value, "contact_event": event, "contact_inside": inside, "contact_mu": mu_v}

    def _run_value(self, robot: Any, run: Any) -> float:
        com = np.asarray(robot.com(run.flight.q), dtype=float)
        if self.objective == "distance":
            return float(com[-1, 0] - com[0, 0])
        if self.objective == "apex":
            return float(np.max(com[:, 1]))
        return float(run.v_G_liftoff[0])


def _first_touchdown(robot: Any, lo: Any) -> Tuple[float, int]:
    """First time after lift-off at which a toe of the locked (rigid) robot reaches the ground, and that toe.

    G flies ballistically, every body turns at omega: toe i's height is
    ``y_G + v_y t - g t^2 / 2 + d_x sin(omega t) + d_y cos(omega t)`` with d its offset from G
    at lift-off. A toe counts once it has risen above the core's clearance (1e-6 m)."""
    from scipy.optimize import brentq

    toes = np.asarray(robot.toe_positions(lo.q), dtype=float)
    d = toes - lo.r_G[None, :]
    g, w = float(robot.g), float(lo.omega)
    yg, vy = float(lo.r_G[1]), float(lo.v_G[1])

    def height(t: np.ndarray, i: int) -> np.ndarray:
        return yg + vy * t - 0.5 * g * t * t + d[i, 0] * np.sin(w * t) + d[i, 1] * np.cos(w * t)

    cap = 2.0 * (vy + math.sqrt(vy * vy + 2.0 * g * max(yg, 0.0) + 1e-12)) / g + 0.5
    t = np.linspace(0.0, cap, 1201)
    best, first = math.inf, -1
    for i in range(4):
        h = height(t, i)
        up = np.nonzero(h > 1e-6)[0]
        if up.size == 0:
            continue
        k0 = int(up[0])
        down = np.nonzero(h[k0:] <= 0.0)[0]
        if down.size == 0:
            continue
        k = k0 + int(down[0])
        root = float(brentq(lambda s, i=i: float(height(np.array(s), i)), t[k - 1], t[k], xtol=1e-15, rtol=1e-15))
        if root < best:
            best, first = root, i
    if not math.isfinite(best):
        raise ValueError("the locked robot does not land within the flight cap")
    return best, first


#: Relative step of the central differences of the force fit's coefficients in (beta, T).
FIT_STEP = 1e-6


def _unit_fit(beta: float, T: float, idx: Dict[str, int], n: int) -> Tuple[np.ndarray, np.ndarray]:
    """eq. 14's coefficients per unit vertical impulse at (beta, T) and their derivatives (2, n) in the variables.

    The fit (:func:`flexspine.numerics.fourier.fit_lambda_y`, a 3 x 3 linear solve of the
    plan's force, no model) is differentiated by central differences of relative step
    FIT_STEP (truncation ~1e-12, round-off ~1e-10 of the coefficients)."""
    def coef(b: float, t: float) -> np.ndarray:
        return np.asarray(fit_lambda_y(b / t, t, 1.0).coefficients, dtype=float)

    a = coef(beta, T)
    out = np.zeros((a.size, n))
    hb, ht = FIT_STEP * beta, FIT_STEP * T
    out[:, idx["beta"]] = (coef(beta + hb, T) - coef(beta - hb, T)) / (2.0 * hb)
    out[:, idx["T"]] = (coef(beta, T + ht) - coef(beta, T - ht)) / (2.0 * ht)
    return a, out


def _series_minimum_derivative(planned: Any, imp: np.ndarray, d_imp: np.ndarray, a_unit: np.ndarray,
                               da_unit: np.ndarray, d_omega: np.ndarray) -> np.ndarray:
    """d(min lambda_y over the open stance) in the variables: ``lambda_y = I_y sum a_h sin(h omega t)`` at the
    minimum's time t* (an interior stationary point: t* does not enter to first order)."""
    t_min = float(series_minimum(planned.y, planned.duration, interior=True)[1])
    w = float(planned.omega)
    harm = np.arange(1, a_unit.size + 1, dtype=float)
    sn, cs = np.sin(harm * w * t_min), np.cos(harm * w * t_min)
    lam_unit = float(a_unit @ sn)
    out: np.ndarray = d_imp[1] * lam_unit + imp[1] * (sn @ da_unit) + imp[1] * float(a_unit @ (harm * t_min * cs)) * d_omega
    return out


def _spread(values: Sequence[float]) -> float:
    ok = [v for v in values if math.isfinite(v)]
    if len(ok) < 2:
        return 0.0
    return (max(ok) - min(ok)) / max(abs(max(ok)), 1e-12)


def _converged(sol: NLPSolution) -> bool:
    return bool(sol.success and sol.kkt_residual <= KKT_TOLERANCE and sol.constraint_violation <= VIOLATION_TOLERANCE)


def optimize_takeoff(robot: Any, touchdown: Any, *, design: str = "rigid", objective: str = "distance",
                     limits: Optional[Limits] = None, theta_la: Optional[float] = math.radians(-15.0),
                     energy: Optional[float] = None, starts: int = 3, seed: int = 0, steps: int = DEFAULT_STEPS,
                     k_s: Optional[float] = None, spine_motor_mass: float = 0.0,
                     gradient: Union[str, Callable[..., Any]] = "exact", max_iter: int = 300,
                     start: Optional[ArrayLike] = None, give_up: Optional[float] = None) -> OptimizationResult:
    """The consistent take-off of ``design`` that maximises ``objective`` under the limits.

    Parameters
    ----------
    robot : flexspine.Robot
        The robot, with limits (``Robot.bqr3()`` carries the MIT Cheetah 3's).
    touchdown : (q0, qd0) or a state with ``.q``, ``.qd``
        The touch-down state (its rear trunk, front legs and rate direction are kept).
    design : {"rigid", "passive", "actuated"}
        The trunk (docs/model.md section 10).
    objective : {"distance", "apex", "speed"}
        Flight distance of the CoM to the first toe touch-down [m], the CoM's apex [m], or
        the lift-off CoM speed v_x [m/s]; maximised.
    limits : flexspine.limits.Limits, optional
        Other limits than ``robot.limits``.
    theta_la : float or None
        Landing chord angle [rad] (default -15 deg, Table 5's); None: free.
    energy : float, optional
        Touch-down total energy [J]; default the given state's (kinetic + potential +
        spring on ``robot``): pass one value to compare designs from equal energy.
    starts : int
        Number of starts (>= 1; default 3): the default start and seeded perturbations.
    seed : int
        Seed of the perturbed starts.
    steps : int
        RK4 steps per take-off (50 .. 20000).
    k_s : float, optional
        Fix the passive spine's k_s [N m/rad] (default: a variable in :data:`K_S_BOUNDS`).
    spine_motor_mass : float
        Mass of the actuated design's spine motor [kg] (:func:`design_robot`).
    gradient : "exact", "central" or callable
        The gradient source: ``"exact"`` (default), the core's run derivatives chained through
        every row (:meth:`TakeoffProblem.exact_derivatives`); ``"central"``, central differences
        of whole runs; or a callable (:class:`flexspine.optimize.nlp.NLProblem`).
    max_iter : int
        IPOPT's iteration limit per start.
    start : sequence of float, optional
        One start of your own (the variables of docs/optimize.md in order) before the
        ``starts - 1`` others; with ``starts=1``, the default start is solved only if this
        one does not converge.
    give_up : float, optional
        Solve no further start once one ends with IPOPT's certificate of local infeasibility
        (``Infeasible_Problem_Detected``: a stationary point of the constraint violation) at a
        violation above ``give_up`` (in the rows' units: rad, m, torque over peak torque).
        Default None: every start is solved.

    Returns
    -------
    OptimizationResult
        ``variables``, ``value``, the checks (KKT, violation, starts, re-simulation,
        feasibility); ``detail``: ``"plan"`` (the optimal :class:`~flexspine.takeoff.TakeoffPlan`),
        ``"run"`` / ``"feasibility"`` (open loop), ``"tracked"`` / ``"tracked_feasibility"``
        (CoM tracker), ``"open_loop_value"``, ``"solutions"`` (per start), ``"problem"``, and the
        real-contact re-simulation's ``"contact_run"``, ``"contact_value"``, ``"contact_event"``,
        ``"contact_inside"``, ``"contact_mu"`` (:meth:`TakeoffProblem.resimulate`); its objective,
        relative difference and event are also ``contact_value``, ``contact_error``,
        ``contact_event``.

    Raises
    ------
    ValueError
        Bad arguments (each names itself and its valid range).

    Examples
    --------
    >>> import flexspine
    >>> from flexspine.studies.compare_spines import touchdown_state
    >>> robot = flexspine.Robot.bqr3()
    >>> best = flexspine.optimize_takeoff(robot, touchdown_state(robot, 2.5), starts=1)   # doctest: +SKIP
    >>> best.ok, round(best.value, 4)                                                    # doctest: +SKIP
    (True, 1.076)
    """
    if isinstance(starts, bool) or not isinstance(starts, (int, np.integer)) or not 1 <= int(starts) <= 50:
        raise ValueError(f"starts must be an int in 1 .. 50, got {starts!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"seed must be an int, got {seed!r}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or not int(max_iter) >= 1:
        raise ValueError(f"max_iter must be an int >= 1, got {max_iter!r}")
    problem = TakeoffProblem(robot, touchdown, design=design, objective=objective, limits=limits, theta_la=theta_la,
                             energy=energy, steps=steps, k_s=k_s, spine_motor_mass=spine_motor_mass)
    nlp = problem.nlp(gradient)
    t0 = time.perf_counter()
    if start is not None:
        s = np.asarray(start, dtype=float).reshape(-1)
        if s.shape != (len(problem.names),) or not np.all(np.isfinite(s)):
            raise ValueError(f"start must be {len(problem.names)} finite numbers ({', '.join(problem.names)})")
        points = [s] + (problem.starts(int(starts) - 1, int(seed)) if int(starts) > 1 else [])
    else:
        points = problem.starts(int(starts), int(seed))
    sols: List[Optional[NLPSolution]] = []
    reasons: List[str] = []

    def solve(p: np.ndarray) -> None:
        try:
            sols.append(solve_nlp(nlp, p, max_iter=int(max_iter)))
        except OptimizationError as exc:
            sols.append(None)
            reasons.append(str(exc))

    if give_up is not None and not (_real("give_up", give_up) > 0.0):
        raise ValueError(f"give_up must be > 0 (a constraint violation), got {give_up!r}")

    def hopeless() -> bool:
        last = sols[-1] if sols else None
        return bool(give_up is not None and last is not None and last.status == "Infeasible_Problem_Detected"
                    and last.constraint_violation > float(give_up))

    for p in points:
        solve(p)
        if hopeless():
            break
    if (start is not None and int(starts) == 1 and not (sols[0] is not None and _converged(sols[0]))
            and not hopeless()):
        solve(problem.default_start())          # the own start failed: the default one as well
    values = tuple(-s.f if s is not None and _converged(s) else math.nan for s in sols)
    seconds = time.perf_counter() - t0
    good = [s for s in sols if s is not None and _converged(s)]
    gname = gradient if isinstance(gradient, str) else getattr(gradient, "__name__", "callable")
    if not good:
        tried = [s for s in sols if s is not None]
        best_try = min(tried, key=lambda s: s.constraint_violation) if tried else None
        status = best_try.status if best_try is not None else "; ".join(reasons)
        why = (f"no start converged ({status}; smallest violation "
               f"{best_try.constraint_violation:.3g})" if best_try is not None else f"no start could be evaluated: {status}")
        if hopeless() and len(sols) < len(points) + (1 if start is not None and int(starts) == 1 else 0):
            why += f"; the other starts not solved (locally infeasible at a violation above give_up = {give_up:g})"
        return OptimizationResult(
            problem="takeoff", design=design, objective=objective, value=math.nan,
            variables=problem.unpack(best_try.x) if best_try is not None else {}, status=status, converged=False,
            kkt_residual=best_try.kkt_residual if best_try is not None else math.inf,
            constraint_violation=best_try.constraint_violation if best_try is not None else math.inf,
            iterations=best_try.iterations if best_try is not None else 0,
            evaluations=problem.evaluations, start_values=values, start_spread=math.nan, starts_agree=False,
            resimulated=math.nan, resimulation_error=math.inf, feasible=False, infeasible_reason=why,
            energy=problem.energy, gradient=gname, seconds=seconds,
            detail={"solutions": sols, "problem": problem})
    best = min(good, key=lambda s: s.f)
    spread = _spread(values)
    ev = problem.evaluate(best.x)
    plan, _robot = problem.plan(best.x)
    again = problem.resimulate(best.x)
    run, feas, resim = again["run"], again["feasibility"], again["value"]
    value = ev.value
    reason = "" if feas.feasible and run.feasible else "; ".join(r for r in (run.infeasible_reason, feas.summary()) if r)
    from .result import real_contact_reason

    c_value = again["contact_value"]
    c_error = abs(c_value - value) / max(abs(value), 1e-12) if math.isfinite(c_value) else math.inf
    real = real_contact_reason(inside=again["contact_inside"], event=again["contact_event"], error=c_error)
    if real:
        reason = "; ".join([reason, real]) if reason else real
    return OptimizationResult(
        problem="takeoff", design=design, objective=objective, value=value, variables=problem.unpack(best.x),
        status=best.status, converged=True, kkt_residual=best.kkt_residual,
        constraint_violation=best.constraint_violation, iterations=best.iterations, evaluations=problem.evaluations,
        start_values=values, start_spread=spread, starts_agree=spread <= START_AGREEMENT, resimulated=resim,
        resimulation_error=abs(resim - value) / max(abs(value), 1e-12),
        feasible=bool(feas.feasible and run.feasible and not real), infeasible_reason=reason, energy=problem.energy,
        gradient=gname, seconds=seconds, contact_value=c_value, contact_error=c_error,
        contact_event=again["contact_event"], detail={"plan": plan, "solutions": sols, "problem": problem, **again})
