"""Exact derivatives of a consistent take-off plan's outcome (docs/derivatives.md, "The take-off plan").

:func:`takeoff_sensitivities` gives the lift-off CoM velocity ``v_G(LO)`` and the landing
attitude ``theta_LA`` of a :class:`~flexspine.takeoff.plan.TakeoffPlan` with their exact
derivatives with respect to the plan's inputs:

- ``c``, the toe position on the ground: it moves the two held toes' ground points, the
  start state (the back legs placed on ``(c, 0)`` with the toes at rest) and the
  reference's start CoM ``r_G0`` and velocity ``v_G0``;
- ``impulse`` ``(I_x, I_y)``, the planned ground impulses: the force series' coefficients
  are linear in them (each shape fits ``lambda_x`` to ``I_x`` and ``lambda_y`` to ``I_y``);
- ``spine``, the spine law's numbers (a harmonic JointTrajectory on phi_S: offset,
  amplitude, omega, phase; a lock: its angle), the start state projected onto it.

Every derivative comes from the Rust core: the run's Jacobian through the toe-force law
(``Robot.simulate_sensitivities``, ``rust/core/sensitivity.rs``), the lift-off lock's, the
CoM's and the toe velocities' (``rust/core/takeoff_derivatives.rs``), the toe Jacobians.
This module only chains them (matrix products and the implicit-function solve of the
start state's placement): it differentiates nothing itself.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict

import numpy as np

from .. import _core
from ..constraints import JointLock, JointTrajectory, coordinate_index, specs
from ..trajectory import Trajectory
from .forces import planned_force
from .pose import BACK_LEGS

__all__ = ["TakeoffSensitivities", "takeoff_sensitivities", "SeededSensitivities", "seeded_sensitivities",
           "SEED_BLOCKS"]

#: The blocks of a seed (:func:`seeded_sensitivities`) and their rows.
SEED_BLOCKS = ("x0", "params", "points", "targets", "law", "t_end", "omega")

#: The rows of the derivatives: v_G(LO) x and y [m/s], theta_LA [rad].
OUTPUTS = ("v_Gx", "v_Gy", "theta_LA")


@dataclass(frozen=True)
class TakeoffSensitivities:
    """A take-off plan's outcome and its exact derivatives.

    Attributes
    ----------
    v_G : ndarray, shape (2,)
        The CoM velocity after the lift-off lock [m/s] (the lock keeps it).
    theta_LA : float
        The landing attitude [rad].
    d : dict of str to ndarray
        ``d(v_Gx, v_Gy, theta_LA) / d(input)``: ``"c"`` (3,), ``"impulse"`` (3, 2),
        ``"spine"`` (3, k) (k = 4 for a harmonic spine law, 1 for a locked spine, 0 for a
        passive one), ``"flight_time"`` (3,).
    x_T, dx_T : ndarray, dict
        The state at T_TO before the lock, (24,), and its derivatives ``(24,) + shape``
        with respect to the same inputs.
    """

    v_G: np.ndarray
    theta_LA: float
    d: Dict[str, np.ndarray]
    x_T: np.ndarray
    dx_T: Dict[str, np.ndarray]


def _unit_impulse_coefficients(plan: Any):
    """The force series' coefficients per unit impulse: ``(sin, cos)`` of ``I_x = 1`` and of
    ``I_y = 1`` (the coefficients are ``I_x C_x + I_y C_y``; checked on the plan's own)."""
    f = plan.planned.omega / (2.0 * np.pi)
    unit = planned_force(plan.force_shape, f, plan.duration, [1.0, 1.0])
    out = []
    for axis in (0, 1):
        s, c = np.zeros_like(unit.sin), np.zeros_like(unit.cos)
        s[:, axis], c[:, axis] = unit.sin[:, axis], unit.cos[:, axis]
        out.append((s, c))
    ix, iy = (float(v) for v in plan.planned.impulse)
    for got, want in ((ix * out[0][0] + iy * out[1][0], plan.planned.sin), (ix * out[0][1] + iy * out[1][1],
                                                                            plan.planned.cos)):
        if got.shape != want.shape or not np.allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max()):
            raise ValueError("plan: its force series is not linear in the impulses (an unknown force shape)")
    return out


def _placement_derivative(robot: Any, q: np.ndarray, qd: np.ndarray):
    """d(q0, qd0)/dc of the start state whose back toes sit at (c, 0) at rest, the hip,
    trunk and front legs fixed: the implicit functions ``p_toe(q) = (c, 0)`` and
    ``J_toe(q) qd = 0`` of each back leg, with the core's toe Jacobians and toe
    velocities' derivative."""
    jac = np.asarray(robot.toe_jacobians(q), dtype=float)
    dv = np.asarray(_core.toe_velocity_derivative(robot._model, q, qd), dtype=float)
    dq, dqd = np.zeros(12), np.zeros(12)
    for toe, (hip, knee) in zip((2, 3), BACK_LEGS):
        legs = [hip, knee]
        dq[legs] = np.linalg.solve(jac[toe][:, legs], np.array([1.0, 0.0]))
    for toe, (hip, knee) in zip((2, 3), BACK_LEGS):
        legs = [hip, knee]
        # J (q) qd = 0: J_legs dqd_legs = -(d(J qd)/dq) dq
        dqd[legs] = np.linalg.solve(jac[toe][:, legs], -(dv[toe] @ dq))
    return dq, dqd


def takeoff_sensitivities(plan: Any) -> TakeoffSensitivities:
    """``v_G(LO)``, ``theta_LA`` of a take-off plan and their exact derivatives.

    Parameters
    ----------
    plan : flexspine.takeoff.TakeoffPlan
        A plan of :func:`~flexspine.takeoff.plan.plan_takeoff` (its robot, start state,
        toe position, force, spine law, duration, step and flight time).

    Returns
    -------
    TakeoffSensitivities
        ``d["c"]``, ``d["impulse"]``, ``d["spine"]``, ``d["flight_time"]``: rows
        ``(v_Gx, v_Gy, theta_LA)``.

    Raises
    ------
    ValueError
        If the plan's force is not linear in its impulses (an unknown shape) or its
        spine law is a tabulated trajectory (its numbers are knots: use
        ``Robot.simulate_sensitivities`` with ``"targets"``).

    Notes
    -----
    The derivative is that of the plan's discrete run (its RK4 steps and projections) and
    of the lock: it agrees with central differences of re-planned take-offs (the toe
    placed again, the force fitted again, the same step count) to their own error
    (``tests/test_sensitivities.py``).

    Examples
    --------
    >>> import flexspine
    >>> from flexspine.paper import rigid_flight, table5
    >>> from flexspine.paper.spine import flexible_start
    >>> rf = rigid_flight(table5()[0])
    >>> start = flexible_start(rf, None)
    >>> plan = flexspine.plan_takeoff(rf.robot, start.q, start.qd, rf.v_LO, duration=rf.T_TO, frequency=rf.f,
    ...                               toe=0.16)
    >>> s = takeoff_sensitivities(plan)
    >>> s.d["c"].shape, s.d["impulse"].shape, s.d["spine"].shape     # rows v_Gx, v_Gy, theta_LA
    ((3,), (3, 2), (3, 1))
    >>> bool(abs(s.theta_LA - plan.liftoff.theta_LA) < 1e-12)
    True
    """
    robot = plan.robot
    cons = list(plan.constraints)
    spine_row = [k for k, c in enumerate(cons) if isinstance(c, (JointLock, JointTrajectory))
                 and coordinate_index(c.joint) == 3]
    if spine_row and isinstance(cons[spine_row[0]], JointTrajectory) and cons[spine_row[0]].kind != "harmonic":
        raise ValueError("plan: a tabulated spine law has knots, not numbers: differentiate the run with "
                         "Robot.simulate_sensitivities(..., wrt=('targets',))")
    s = robot.simulate_sensitivities(plan.q0, plan.qd0, t_end=plan.duration, dt=plan.dt, constraints=cons,
                                     torques=plan.drive(), wrt=("x0", "points", "targets", "law"))
    # d x_T / d c: the ground points (both toes' x), the placed start state, r_G0 and v_G0
    dq0, dqd0 = _placement_derivative(robot, plan.q0, plan.qd0)
    dx0 = np.concatenate([dq0, dqd0])
    # r_G0 = r_G(q0), v_G0 = J_G(q0) qd0 move with the start state
    jg, dvg = (np.asarray(m, dtype=float) for m in _core.com_derivatives(robot._model, plan.q0, plan.qd0))
    dr0, dv0 = jg @ dq0, dvg @ dq0 + jg @ dqd0
    dxc = (s.dx["points"][:, 0, 0] + s.dx["points"][:, 1, 0] + s.dx["x0"] @ dx0
           + s.dx["law_r0"] @ dr0 + s.dx["law_v0"] @ dv0)
    # d x_T / d impulse: the coefficients per unit impulse
    unit = _unit_impulse_coefficients(plan)
    dxi = np.stack([np.tensordot(s.dx["law_sin"], us, axes=2) + np.tensordot(s.dx["law_cos"], uc, axes=2)
                    for us, uc in unit], axis=1)
    # d x_T / d spine law: the spine row's targets (its columns among the joint rows')
    n_before = 0
    for c in cons[:spine_row[0]] if spine_row else []:
        if isinstance(c, JointLock):
            n_before += 1
        elif isinstance(c, JointTrajectory):
            n_before += 4 if c.kind == "harmonic" else 2 * len(np.asarray(c.params[0]))
    k_spine = 0
    if spine_row:
        k_spine = 1 if isinstance(cons[spine_row[0]], JointLock) else 4
    dxs = s.dx["targets"][:, n_before:n_before + k_spine]
    _, v_g, theta_la, dl, d_tf = _core.liftoff_derivatives(robot._model, s.q, s.qd, float(plan.flight_time))
    dx_T = {"c": dxc, "impulse": dxi, "spine": dxs}
    d = {name: dl @ v for name, v in dx_T.items()}
    d["flight_time"] = np.array([0.0, 0.0, float(d_tf)])
    return TakeoffSensitivities(v_G=np.asarray(v_g), theta_LA=float(theta_la), d=d, x_T=s.x, dx_T=dx_T)


@dataclass(frozen=True)
class SeededSensitivities:
    """A run and its exact derivatives along the n columns of a seed, at every step.

    Attributes
    ----------
    x : ndarray, shape (24,)
        The final state (q, qd).
    dx : ndarray, shape (24, n)
        Its derivatives along the seed's columns.
    t : ndarray, shape (K,)
        The recorded steps' times (K = steps + 1: the start, then every step's end).
    dt : ndarray, shape (K, n)
        ``d t_k``: the samples move with the end time (``"t_end"``).
    dx_steps : ndarray, shape (K, 24, n)
        ``d (q_k, qd_k)`` at every step.
    dqdd : ndarray, shape (K, 12, n)
        ``d qdd_k`` of the evaluation at every step (the recorded accelerations').
    dmu : ndarray, shape (K, rows, n)
        ``d mu_k`` of the constraint rows' multipliers (the recorded ones'; a held toe's
        two rows are its ground force).
    layout : dict of str to (int, int)
        Each direction block's first row and row count in the core's layout.
    trajectory : flexspine.Trajectory
        The run, recorded at every step.
    """

    x: np.ndarray
    dx: np.ndarray
    t: np.ndarray
    dt: np.ndarray
    dx_steps: np.ndarray
    dqdd: np.ndarray
    dmu: np.ndarray
    layout: Dict[str, Any]
    trajectory: Trajectory


def seeded_sensitivities(robot: Any, q0: Any, qd0: Any, constraints: Any, drive: tuple, seed: Dict[str, Any], *,
                         t_end: float, dt: float, t0: float = 0.0) -> SeededSensitivities:
    """A driven run (``Robot``'s toe-force law or per-stage torques) and its exact derivatives along a seed.

    The core replays the run carrying the seed's ``n`` columns (``rust/core/seeded_sensitivity.rs``):
    the derivative of the run with respect to ``n`` variables ``y`` whose inputs move by
    ``dz/dy = seed``, at every recorded step, for the cost of one run plus ``n`` tangent columns
    (not one column per input). docs/derivatives.md, "Seeds and the tangent at every step".

    Parameters
    ----------
    robot : flexspine.Robot
        The robot.
    q0, qd0 : array_like, shape (12,)
        The start state.
    constraints : sequence of flexspine constraints
        The phase's constraint set.
    drive : tuple
        A drive spec (:meth:`flexspine.takeoff.TakeoffPlan.drive`, ``("stages", values)``).
    seed : dict of str to array_like
        Blocks of ``dz/dy``, each ``(rows, n)``: ``"x0"`` (24: q0 then qd0), ``"params"`` (18,
        ``flexspine._core.PARAMETER_NAMES``), ``"points"`` (2 per held toe, x then y, in the
        set's order), ``"targets"`` (the joint rows' targets, as ``Robot.simulate_sensitivities``
        orders them), ``"law"`` (the toe-force law's numbers: sine then cosine coefficients,
        harmonic by harmonic, x then y; r_G0; v_G0; k_p, k_d), ``"t_end"`` (1, at a fixed step
        count), ``"omega"`` (1: the law's base frequency). Blocks left out are zero.
    t_end, dt : float
        End time and step [s].
    t0 : float, optional
        Start time [s].

    Returns
    -------
    SeededSensitivities

    Raises
    ------
    ValueError
        A seed block that is unknown, not a direction of this run, of the wrong shape or not
        finite; more than 64 columns; a run the model cannot take.

    Examples
    --------
    >>> import flexspine
    >>> from flexspine.paper import rigid_flight, table5
    >>> from flexspine.paper.spine import flexible_start
    >>> rf = rigid_flight(table5()[0])
    >>> start = flexible_start(rf, None)
    >>> plan = flexspine.plan_takeoff(rf.robot, start.q, start.qd, rf.v_LO, duration=rf.T_TO, frequency=rf.f,
    ...                               toe=0.16)
    >>> s = seeded_sensitivities(plan.robot, plan.q0, plan.qd0, plan.constraints, plan.drive(),
    ...                          {"omega": [[1.0]], "t_end": [[0.0]]}, t_end=plan.duration, dt=plan.dt)
    >>> s.dx.shape, s.dx_steps.shape[1:], len(s.t) == len(plan.t)
    ((24, 1), (24, 1), True)
    """
    if not isinstance(seed, dict) or not seed:
        raise ValueError("seed must be a non-empty dict of blocks (" + ", ".join(SEED_BLOCKS) + ")")
    blocks: Dict[str, list] = {}
    n = None
    for name, value in seed.items():
        if name not in SEED_BLOCKS:
            raise ValueError(f"seed: unknown block {name!r}; expected any of {', '.join(SEED_BLOCKS)}")
        a = np.asarray(value, dtype=float)
        if a.ndim != 2 or not np.all(np.isfinite(a)):
            raise ValueError(f"seed[{name!r}] must be a finite 2-d array (rows, n), got shape {a.shape}")
        if n is not None and a.shape[1] != n:
            raise ValueError(f"seed[{name!r}] has {a.shape[1]} columns, the other blocks {n}")
        n = a.shape[1]
        blocks[name] = a.tolist()
    cons = list(constraints)
    d = _core.simulate_seeded(robot._model, np.ascontiguousarray(q0, dtype=float), np.ascontiguousarray(qd0, dtype=float),
                              specs(cons), drive, blocks, float(t0), float(t_end), float(dt), None, True)
    tr = Trajectory._from_core(d["trajectory"], cons)
    if len(d["trajectory"].get("stage_u", ())):
        object.__setattr__(tr, "stage_u", d["trajectory"]["stage_u"])
    e = d["every_step"]
    return SeededSensitivities(x=np.concatenate([d["q"], d["qd"]]), dx=d["dx"], t=e["t"], dt=e["dt"],
                               dx_steps=e["dx"], dqdd=e["dqdd"], dmu=e["dmu"], layout=dict(d["layout"]), trajectory=tr)
