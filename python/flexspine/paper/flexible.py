"""The flexible trunk's flight, by the paper's method and by the full model (section 3.3.3).

**The paper's method** (eq. 24 to 26, then eq. 9; docs/model.md step 11).  From the ground force
``lambda_flex(t)`` of the full-model take-off (step 10):

    v_bB(t) = v'_bF(t) = v_ST_flex + int_0^t (lambda_flex - m0 g) / m0 dt          (eq. 24)
    v*_bF(t) = 1/2 phidot_s l_bF (-sin(phi_s + phi_b_rigid), cos(phi_s + phi_b_rigid))  (eq. 25)
    v_c_flex = (m_bB v_bB + m_bF (v'_bF + v*_bF)) / m0,  r_c = r_ST_flex + int v_c   (eq. 26)

with ``phi_s`` from eq. 22 and ``phi_b_rigid`` the rigid plan's attitude (eq. 16).  The
flight is the ballistic parabola of eq. 9 from the lift-off state until the trunk CoM is
back at ``y_LO + y_LA``; the rear trunk keeps rotating at the rigid plan's lift-off rate,
the spine locked at ``-phi_s0``.  docs/model.md section 7: this is the paper's method, not
physics -- ``(m_bF / m0) v*_bF`` is momentum no external impulse supplies, and the rear
trunk of the full model does not keep the rigid attitude.  Every output labels it.

For the rigid trunk the paper's method is the rigid plan itself (eq. 16 and eq. 9,
``flexspine.paper.rigid_flight``).

**The full model** is ``fullmodel.simulate_full_model`` (take-off, plastic lift-off,
simulated flight to touch-down).

``flexible_flight(case, phi_s0, ...)`` returns both for one case and start spine angle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Dict, List, Mapping, Optional, Tuple, Union

import numpy as np

from .coordinates import rigid_coordinates
from ..numerics.integrals import cumulative_integral, cumulative_integral_rows
from .energy import EnergySeries, dot_rows, point_mass_energy, point_mass_energy_rows
from .fullmodel import (DEFAULT_STABILIZATION, SPINE_MODES, TORQUE_VARIANTS, FullModelResult, check_dt,
                        simulate_full_model, takeoff_plan)
from .rigid import rigid_flight as _rigid_flight
from .rigid import trunk_inertia
from .records import FullModelSummary, PaperSummary
from .torques import rigid_torques
from .spine import FlexibleStart, SpineMotion, check_spine_angle, flexible_start, spine_inertia

__all__ = [
    "PAPER_LABEL",
    "PAPER_LABEL_RIGID",
    "FULL_LABEL",
    "PaperPhase",
    "MethodResult",
    "FlexibleFlightResult",
    "paper_synthesis",
    "paper_rigid",
    "paper_baseline",
    "full_method",
    "full_model_summary",
    "method_summary",
    "summary_columns",
    "summary_rows",
    "synthesis_rows",
    "synthesis_summaries",
    "synthesis_phases",
    "flexible_flight",
    "normalize_spine_angle",
    "DEFAULT_DT",
]

PAPER_LABEL = "paper's method (eq. 24-26, eq. 9)"
PAPER_LABEL_RIGID = "paper's method (rigid plan, eq. 16, eq. 9)"
FULL_LABEL = "full 12-DOF model (simulated)"
#: Default RK4 step [s]: 174 to 456 steps over the Table 5 take-offs.
DEFAULT_DT = 5e-4

SpineAngle = Union[None, str, float]


def normalize_spine_angle(phi_s0: SpineAngle) -> Optional[float]:
    """A spine-angle argument as the code uses it: None for the rigid trunk, else radians.

    Parameters
    ----------
    phi_s0 : float, str or None
        An angle [rad] in (-pi/2, pi/2), or None / "rigid".

    Returns
    -------
    float or None

    Raises
    ------
    ValueError
        On another string or an angle out of range.

    Examples
    --------
    >>> normalize_spine_angle("rigid") is None, normalize_spine_angle(-0.2)
    (True, -0.2)
    """
    if phi_s0 is None:
        return None
    if isinstance(phi_s0, str):
        if phi_s0.strip().lower() == "rigid":
            return None
        raise ValueError(f"phi_s0 must be an angle in radians, None or 'rigid', got {phi_s0!r}")
    return check_spine_angle(phi_s0)


@dataclass(frozen=True)
class PaperPhase:
    """One phase of the paper's trunk model; n samples.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Absolute time [s].
    com, com_vel : ndarray, shape (n, 2)
        Trunk CoM [m] and velocity [m/s].
    phi_B, omega_B : ndarray, shape (n,)
        Rear trunk pitch [rad] and rate [rad/s] (the rigid plan's, eq. 25's assumption).
    phi_F : ndarray, shape (n,)
        Front trunk pitch [rad].
    spine_angle, spine_rate : ndarray, shape (n,)
        Eq. 22 [rad, rad/s].
    force : ndarray, shape (n, 2)
        Ground force [N] (0 in flight).
    energy : EnergySeries
        Of the point-mass trunk model.

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> res = flexible_flight(table5()[0], math.radians(-25), dt=1e-3)
    >>> type(res.paper.takeoff).__name__, res.paper.takeoff.com.shape[1]
    ('PaperPhase', 2)
    """

    t: np.ndarray
    com: np.ndarray
    com_vel: np.ndarray
    phi_B: np.ndarray
    omega_B: np.ndarray
    phi_F: np.ndarray
    spine_angle: np.ndarray
    spine_rate: np.ndarray
    force: np.ndarray
    energy: EnergySeries


@dataclass(frozen=True)
class MethodResult:
    """One method's answer (the paper's or the full model's) in a common shape.

    Attributes
    ----------
    method : str
        "paper" or "full".
    label : str
        The method's name in reports.
    takeoff, flight : PaperPhase or FullModelResult phases
        With at least t, com, com_vel, phi_B, phi_F, omega_B, force, energy.
    summary : PaperSummary, FullModelSummary or ConsistentSummary
        The method's summary record (lift-off, apex, distances, landing attitude, peak
        forces, energies; flexspine.paper.records, flexspine.studies.records).
    detail : object
        The underlying object (PaperPhase pair / RigidFlight / FullModelResult).

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> res = flexible_flight(table5()[0], math.radians(-25), dt=1e-3)
    >>> [m.method for m in res.methods()], "E_total_LO" in res.full.summary
    (['paper', 'full'], True)
    """

    method: str            # "paper" or "full"
    label: str
    takeoff: Any
    flight: Any
    summary: Any
    detail: Any = None


def paper_synthesis(rigid_flight: Any, full: FullModelResult, motion: SpineMotion, start: FlexibleStart,
                    *, dt: float, robot: Any = None, rigid_grid: Any = None, torque_grid: Any = None) -> MethodResult:
    """Eq. 24-26 from lambda_flex of ``full`` (on its take-off grid), then eq. 9.

    Parameters
    ----------
    rigid_flight : RigidFlight
        The case's rigid plan.
    full : FullModelResult
        The full model's simulated take-off (its ground force lambda_flex).
    motion : SpineMotion
        Eq. 22.
    start : FlexibleStart
        The step-9 start.
    dt : float
        Step of the flight's grid [s].
    robot : flexspine.Robot, optional
        Default ``rigid_flight.robot``.
    rigid_grid, torque_grid : optional
        ``rigid_coordinates`` / ``rigid_torques`` on the take-off grid, if the caller has
        them (one per case); computed otherwise.

    Returns
    -------
    MethodResult
        The paper's method.

    Raises
    ------
    ValueError
        If the synthesised CoM never reaches the landing height.

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> res = flexible_flight(table5()[0], math.radians(-25), dt=1e-3)
    >>> again = paper_synthesis(res.rigid, res.full.detail, res.motion, res.start, dt=1e-3)
    >>> again.summary.y_LO == res.paper.summary.y_LO
    True
    """
    robot = rigid_flight.robot if robot is None else robot
    case = rigid_flight.case
    t = np.asarray(full.takeoff.t, dtype=float)
    lam = np.asarray(full.takeoff.force, dtype=float)
    if rigid_grid is None:
        rigid_grid = rigid_coordinates(rigid_flight, t=t)
    if torque_grid is None:
        torque_grid = rigid_torques(rigid_flight, variant=full.torques, t=t)
    p_u = np.einsum("ij,ij->i", np.asarray(torque_grid.u, dtype=float), np.asarray(torque_grid.qd, dtype=float)[:, 4:])
    w_u = cumulative_integral(t, p_u)
    phi_s = motion.angle(t)
    rate_s = motion.rate(t)
    rows = synthesis_rows(t, lam[None], phi_s[None], rate_s[None], rigid_grid, w_u[None],
                          np.asarray(start.com, dtype=float)[None], np.array([float(motion.k_s)]), case=case,
                          dt=dt, robot=robot)
    if 0 in rows["errors"]:
        raise ValueError(rows["errors"][0])
    summary = synthesis_summaries(t, lam[None], rows, m0=float(robot.m0), g=float(robot.g))[0]
    takeoff, flight = synthesis_phases(t, lam, phi_s, rate_s, w_u, rows, 0)
    return MethodResult(method="paper", label=PAPER_LABEL, takeoff=takeoff, flight=flight, summary=summary,
                        detail={"v_bB": rows["v_bB"][0], "v_star_bF": rows["v_star"][0], "v_bF": rows["v_bF"][0]})


def synthesis_rows(t: np.ndarray, lam: np.ndarray, phi_s: np.ndarray, rate_s: np.ndarray, rigid_grid: Any,
                   w_u: np.ndarray, start_com: np.ndarray, k_s: np.ndarray, *, case: Any, dt: float,
                   robot: Any) -> Dict[str, Any]:
    """Eq. 24-26 on the take-off and eq. 9's flight of F runs of one case on one take-off grid.

    The one implementation of the paper's synthesis: :func:`paper_synthesis` runs it for one
    run (F = 1) and builds the phases from it (:func:`synthesis_phases`), the sweep's batch
    for the flexible trunks of a case; :func:`synthesis_summaries` gives both their
    summaries.  The rear trunk is at the rigid plan's attitude (``rigid_grid``: q, qd, qdd on
    the grid ``t``); the flights are padded to the longest (``valid``, ``nfl``).

    Parameters
    ----------
    t : ndarray, shape (n,)
        The take-off grid [s].
    lam : ndarray, shape (F, n, 2)
        lambda_flex, the full model's ground force on it [N].
    phi_s, rate_s : ndarray, shape (F, n)
        Eq. 22 [rad, rad/s].
    rigid_grid : RigidCoordinates-like
        ``q``, ``qd``, ``qdd`` (n, 12) of the rigid plan on ``t``.
    w_u : ndarray, shape (F, n)
        The joint torques' work along the plan [J] (information only).
    start_com : ndarray, shape (F, 2)
        The trunk CoM at touch-down (step 9) [m].
    k_s : ndarray, shape (F,)
        Eq. 21 [N m / rad].
    case : Table5Case
        ``v_STx``, ``v_STy``, ``y_LA``.
    dt : float
        Step of the flight grids [s].
    robot : flexspine.Robot
        Masses, lengths, gravity.

    Returns
    -------
    dict
        Take-off (F, n[, 2]): ``v_bB``, ``v_star``, ``v_bF``, ``v_c``, ``com``, ``energy``
        (:func:`~flexspine.paper.energy.point_mass_energy_rows`), ``phi_b``, ``omega_b``
        (n,); ``shift`` (F, 2), ``speed_star`` (F, n); flight (F, K[, 2]): ``tau``, ``f_x``,
        ``f_y``, ``f_vel``, ``theta``, ``e_trans``, ``e_grav``, ``e_total``, ``res_fl``,
        ``valid``, ``nfl`` (F,), ``e_rot`` (float), ``e_spring``, ``phi_lock``, ``work0`` (F,);
        ``errors``: row -> message of a synthesis that never reaches the landing height.

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> res = flexible_flight(table5()[0], math.radians(-25), dt=1e-3)
    >>> from flexspine.paper.coordinates import rigid_coordinates
    >>> t, m = np.asarray(res.full.takeoff.t), res.motion
    >>> two = lambda x: np.stack([x, x])
    >>> rows = synthesis_rows(t, two(res.full.takeoff.force), two(m.angle(t)), two(m.rate(t)),
    ...                       rigid_coordinates(res.rigid, t=t), np.zeros((2, len(t))), two(res.start.com),
    ...                       np.array([m.k_s, m.k_s]), case=res.case, dt=1e-3, robot=res.rigid.robot)
    >>> bool(np.array_equal(rows["com"][1], res.paper.takeoff.com)), rows["errors"]
    (True, {})
    """
    m0, mB, mF, lF, g = float(robot.m0), float(robot.m_bB), float(robot.m_bF), float(robot.l_bF), float(robot.g)
    F = lam.shape[0]
    phi_b = np.asarray(rigid_grid.q, dtype=float)[:, 2]
    omega_b = np.asarray(rigid_grid.qd, dtype=float)[:, 2]
    alpha_b = np.asarray(rigid_grid.qdd, dtype=float)[:, 2]
    v_st = np.array([float(case.v_STx), float(case.v_STy)])

    # eq. 24: rear trunk (and the force-driven part of the front trunk)
    acc = lam / m0 - np.array([0.0, g])
    ia = cumulative_integral_rows(t, np.concatenate([acc[:, :, 0], acc[:, :, 1]]))
    v_bB = v_st + np.stack([ia[0:F], ia[F:2 * F]], axis=-1)                        # (F, n, 2)
    # eq. 25: the front trunk's swing about the spine joint, rear trunk at the rigid attitude
    psi = phi_s + phi_b
    v_star = 0.5 * rate_s[:, :, None] * lF * np.stack([-np.sin(psi), np.cos(psi)], axis=-1)
    v_bF = v_bB + v_star
    # eq. 26
    v_c = (mB * v_bB + mF * v_bF) / m0
    ratio_mF = mF / m0
    second = cumulative_integral_rows(t, np.concatenate([v_c[:, :, 0], v_c[:, :, 1],
                                                         ratio_mF * v_star[:, :, 0], ratio_mF * v_star[:, :, 1]]))
    com = start_com[:, None, :] + np.stack([second[0:F], second[F:2 * F]], axis=-1)
    shift = np.stack([second[2 * F:3 * F, -1], second[3 * F:4 * F, -1]], axis=1)
    J = trunk_inertia(robot)
    J_S = spine_inertia(robot)
    rot = 0.5 * J * omega_b ** 2 + 0.5 * J_S * rate_s ** 2
    spring = 0.5 * k_s[:, None] * phi_s ** 2
    # the swing's power J_S phidot phidd balances the spring's (eq. 17) -- the oscillator is closed
    energy = point_mass_energy_rows(t, com, v_c, lam, m0=m0, g=g, rotational=rot, moment_power=J * omega_b * alpha_b,
                                    spring=spring, work0=np.zeros(F))

    # eq. 9 from the synthesised lift-off state; the spine locked at -phi_s0, the rear trunk spinning on
    y_LA = float(case.y_LA)
    vy = v_c[:, -1, 1]
    vx = v_c[:, -1, 0]
    disc = vy * vy - 2.0 * g * y_LA
    errors: Dict[int, str] = {}
    duration = np.full(F, np.nan)
    for i in range(F):
        if disc[i] < 0.0:
            errors[i] = (f"the trunk CoM never reaches y_LO + y_LA (v_LOy = {float(vy[i]):g} m/s, "
                         f"y_LA = {y_LA:g} m)")
            continue
        d = (float(vy[i]) + math.sqrt(float(disc[i]))) / g
        if d <= 0.0:
            errors[i] = f"y_LA = {y_LA:g} m must lie below the lift-off point (y_LA < 0 or v_LOy > 0)"
            continue
        duration[i] = d
    ok = np.array([i not in errors for i in range(F)], dtype=bool)
    # the grid of each flight: numpy.linspace(0, duration, nfl) (k * step, the last sample the duration)
    nfl = np.where(ok, np.maximum(2, np.ceil(np.where(ok, duration, 0.0) / dt - 1e-9).astype(int) + 1), 2)
    K = int(np.max(nfl))
    kk = np.arange(K, dtype=float)
    dur = np.where(ok, duration, 1.0)
    step = dur / (nfl - 1)
    tau = kk[None, :] * step[:, None]
    tau[np.arange(F), nfl - 1] = dur
    valid = kk[None, :] < nfl[:, None]
    com_lo = com[:, -1, :]
    f_x = com_lo[:, 0:1] + vx[:, None] * tau
    f_y = com_lo[:, 1:2] + vy[:, None] * tau - 0.5 * g * tau ** 2
    f_vy = vy[:, None] - g * tau
    f_vx = np.broadcast_to(vx[:, None], tau.shape)
    f_vel = np.stack([f_vx, f_vy], axis=-1)
    theta = phi_b[-1] + omega_b[-1] * tau
    # point_mass_energy of the flight: no force and no moment, so the ground's work stays at lift-off's
    e_trans = 0.5 * m0 * dot_rows(f_vel, f_vel)
    e_grav = m0 * g * f_y
    e_rot = 0.5 * J * omega_b[-1] ** 2
    phi_lock = phi_s[:, -1]
    e_spring = 0.5 * k_s * phi_lock ** 2
    work0 = energy["work_ground"][:, -1]
    ref = energy["reference"]
    e_total = (e_trans + e_rot) + (e_grav + e_spring[:, None])
    res_fl = e_total - ref[:, None] - (0.0 + (work0[:, None] + 0.0))
    return {"phi_b": phi_b, "omega_b": omega_b, "v_bB": v_bB, "v_star": v_star, "v_bF": v_bF, "v_c": v_c,
            "com": com, "shift": shift, "speed_star": np.linalg.norm(v_star, axis=2), "energy": energy,
            "errors": errors, "nfl": nfl, "tau": tau, "valid": valid, "f_x": f_x, "f_y": f_y, "f_vel": f_vel,
            "theta": theta, "e_trans": e_trans, "e_grav": e_grav, "e_rot": e_rot, "e_spring": e_spring,
            "phi_lock": phi_lock, "work0": work0, "e_total": e_total, "res_fl": res_fl, "w_u": w_u, "swing_mass": mF}


def synthesis_summaries(t: np.ndarray, lam: np.ndarray, rows: Mapping[str, Any], *, m0: float, g: float,
                        impulse: Optional[np.ndarray] = None) -> List[PaperSummary]:
    """The :class:`PaperSummary` of each run of :func:`synthesis_rows` (:func:`summary_columns`).

    Parameters
    ----------
    t : ndarray, shape (n,)
        The take-off grid [s].
    lam : ndarray, shape (F, n, 2)
        The ground force [N].
    rows : dict
        :func:`synthesis_rows`.
    m0, g : float
        Trunk mass [kg], gravity [m/s^2].
    impulse : ndarray, shape (F, 2), optional
        The ground impulses [N s] where the caller has them (the integrals of ``lam``).

    Returns
    -------
    list of PaperSummary
        One per run (a run of ``rows["errors"]`` has a meaningless one).

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> res = flexible_flight(table5()[0], math.radians(-25), dt=1e-3)
    >>> res.paper.summary.flight_end
    'com_criterion'
    """
    F = lam.shape[0]
    e = rows["energy"]
    tau, kb = rows["tau"], rows["nfl"] - 1
    ai = np.arange(F)
    if impulse is None:
        imp = cumulative_integral_rows(t, np.concatenate([lam[:, :, 0], lam[:, :, 1]]))[:, -1]
        impulse = np.stack([imp[:F], imp[F:]], axis=1)
    theta_end = rows["theta"][ai, kb]
    values = summary_columns(
        t, {"com": rows["com"], "com_vel": rows["v_c"], "force": lam, "impulse": impulse,
            "phi_B_LO": np.full(F, rows["phi_b"][-1]), "kinetic": e["translational"] + e["rotational"],
            "total": e["total"], "residual": e["residual"], "spring_ST": e["spring"][:, 0],
            "work_torques": rows["w_u"][:, -1], "work_constraints": np.zeros(F), "work_ground": e["work_ground"][:, -1]},
        {"t": float(t[-1]) + tau, "com_x": rows["f_x"], "com_y": rows["f_y"], "residual": rows["res_fl"],
         "valid": rows["valid"], "last": kb, "com_vel0": rows["f_vel"][:, 0], "phi_B_end": theta_end,
         "phi_F_end": theta_end + rows["phi_lock"], "total_end": rows["e_total"][ai, kb]}, m0=m0, g=g)
    # eq. 26's swing term: momentum m_bF v*_bF without an external impulse (peak over the take-off; 0 at
    # both ends since phidot_s = 0 there) and the CoM shift it adds by lift-off
    values.update({"swing_momentum_peak": rows["swing_mass"] * np.max(rows["speed_star"], axis=1),
                   "swing_shift_x": rows["shift"][:, 0], "swing_shift_y": rows["shift"][:, 1]})
    return [PaperSummary(**r, flight_end="com_criterion") for r in summary_rows(values)]


def synthesis_phases(t: np.ndarray, lam: np.ndarray, phi_s: np.ndarray, rate_s: np.ndarray, w_u: np.ndarray,
                     rows: Mapping[str, Any], i: int) -> Tuple[PaperPhase, PaperPhase]:
    """The take-off and flight :class:`PaperPhase` of run ``i`` of :func:`synthesis_rows`.

    Parameters
    ----------
    t : ndarray, shape (n,)
        The take-off grid [s].
    lam : ndarray, shape (n, 2)
        Run i's ground force [N].
    phi_s, rate_s, w_u : ndarray, shape (n,)
        Run i's eq. 22 and joint work.
    rows : dict
        :func:`synthesis_rows`.
    i : int
        The run.

    Returns
    -------
    (PaperPhase, PaperPhase)

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> res = flexible_flight(table5()[0], math.radians(-25), dt=1e-3)
    >>> bool(res.paper.flight.t[0] == res.paper.takeoff.t[-1])
    True
    """
    e = rows["energy"]
    n = len(t)
    phi_b, omega_b = rows["phi_b"], rows["omega_b"]
    e_to = EnergySeries(t=t, translational=e["translational"][i], rotational=np.array(e["rotational"][i]),
                        gravity=e["gravity"][i], spring=np.array(e["spring"][i]), work_torques=w_u,
                        work_constraints=np.zeros(n), work_ground=e["work_ground"][i],
                        reference=float(e["reference"][i]), in_balance=("work_ground",))
    takeoff = PaperPhase(t=t, com=rows["com"][i], com_vel=rows["v_c"][i], phi_B=phi_b, omega_B=omega_b,
                         phi_F=phi_b + phi_s, spine_angle=phi_s, spine_rate=rate_s, force=lam, energy=e_to)
    k = int(rows["nfl"][i])
    t_fl = float(t[-1]) + rows["tau"][i, :k]
    phi_lock = float(rows["phi_lock"][i])
    theta = rows["theta"][i, :k]
    e_fl = EnergySeries(t=t_fl, translational=rows["e_trans"][i, :k], rotational=np.full(k, rows["e_rot"]),
                        gravity=rows["e_grav"][i, :k], spring=np.full(k, rows["e_spring"][i]),
                        work_torques=np.full(k, w_u[-1]), work_constraints=np.zeros(k),
                        work_ground=float(rows["work0"][i]) + np.zeros(k), reference=float(e["reference"][i]),
                        in_balance=("work_ground",))
    flight = PaperPhase(t=t_fl, com=np.column_stack([rows["f_x"][i, :k], rows["f_y"][i, :k]]),
                        com_vel=np.array(rows["f_vel"][i, :k]), phi_B=theta, omega_B=np.full(k, omega_b[-1]),
                        phi_F=theta + phi_lock, spine_angle=np.full(k, phi_lock), spine_rate=np.zeros(k),
                        force=np.zeros((k, 2)), energy=e_fl)
    return takeoff, flight


def paper_baseline(run: "FlexibleFlightResult") -> MethodResult:
    """Eq. 24-26 at phi_s0 = 0 driven by the rigid-trunk *simulation*'s force.

    The paper's own comparison sets flexible trunks (driven by simulated forces) against the
    rigid plan (driven by the Fourier force). This baseline is the paper's point-mass
    synthesis with the full model's rigid-trunk force: the difference to it isolates eq.
    26's swing term and the spine's effect on lambda_flex from the plan-versus-simulation
    difference.

    Parameters
    ----------
    run : FlexibleFlightResult
        The rigid-trunk run of a case (phi_s0 None).

    Returns
    -------
    MethodResult

    Raises
    ------
    ValueError
        If ``run`` is not a rigid-trunk run.

    Examples
    --------
    >>> from flexspine.paper import table5
    >>> paper_baseline(flexible_flight(table5()[0], None, dt=1e-3)).method
    'paper'
    """
    if not run.is_rigid:
        raise ValueError("paper_baseline needs the rigid-trunk run of a case (phi_s0 None)")
    full = run.full.detail
    motion = SpineMotion(phi_s0=0.0, f_flex=float(run.rigid.f), beta_flex=float(run.rigid.beta), k_s=0.0)
    res = paper_synthesis(run.rigid, full, motion, run.start, dt=run.dt, robot=run.rigid.robot)
    return MethodResult(method="paper", label=PAPER_LABEL + " at phi_s0 = 0, rigid-trunk simulation's force",
                        takeoff=res.takeoff, flight=res.flight, summary=res.summary, detail=res.detail)


def paper_rigid(rigid_flight: Any, *, torques: str = "fourier", robot: Any = None) -> MethodResult:
    """The rigid trunk's paper's method: the rigid plan (eq. 16, eq. 9) in MethodResult form.

    Parameters
    ----------
    rigid_flight : RigidFlight
        The rigid plan.
    torques : {"fourier", "newton"}
        The inverse-dynamics variant whose joint work is reported.
    robot : flexspine.Robot, optional
        Default ``rigid_flight.robot``.

    Returns
    -------
    MethodResult

    Examples
    --------
    >>> from flexspine.paper import table5, rigid_flight
    >>> paper_rigid(rigid_flight(table5()[0])).label == PAPER_LABEL_RIGID
    True
    """
    robot = rigid_flight.robot if robot is None else robot
    m0, g = float(robot.m0), float(robot.g)
    J = trunk_inertia(robot)
    phases = []
    to = rigid_flight.takeoff
    tq = rigid_torques(rigid_flight, variant=torques, t=np.asarray(to.t, dtype=float))
    p_u = np.einsum("ij,ij->i", np.asarray(tq.u, dtype=float), np.asarray(tq.qd, dtype=float)[:, 4:])
    w_u = cumulative_integral(np.asarray(to.t, dtype=float), p_u)
    reference: Optional[float] = None
    work0 = 0.0
    for ph, is_takeoff in ((rigid_flight.takeoff, True), (rigid_flight.flight, False)):
        t = np.asarray(ph.t, dtype=float)
        n = len(t)
        omega = np.asarray(ph.omega, dtype=float)
        alpha = np.asarray(ph.alpha, dtype=float)
        force = np.asarray(ph.force, dtype=float) if is_takeoff else np.zeros((n, 2))
        energy = point_mass_energy(t, np.asarray(ph.com, dtype=float), np.asarray(ph.com_vel, dtype=float), force,
                                   m0=m0, g=g, rotational=0.5 * J * omega ** 2, moment_power=J * omega * alpha,
                                   spring=np.zeros(n), work_torques=w_u if is_takeoff else np.full(n, w_u[-1]),
                                   work0=work0, reference=reference)
        reference = energy.reference
        work0 = float(energy.work_ground[-1])
        theta = np.asarray(ph.theta, dtype=float)
        phases.append(PaperPhase(t=t, com=np.asarray(ph.com, dtype=float), com_vel=np.asarray(ph.com_vel, dtype=float),
                                 phi_B=theta, omega_B=omega, phi_F=theta.copy(), spine_angle=np.zeros(n),
                                 spine_rate=np.zeros(n), force=force, energy=energy))
    summary = PaperSummary(**method_summary(phases[0], phases[1], m0=m0, g=g), flight_end="com_criterion",
                           swing_momentum_peak=0.0, swing_shift_x=0.0, swing_shift_y=0.0)
    return MethodResult(method="paper", label=PAPER_LABEL_RIGID, takeoff=phases[0], flight=phases[1],
                        summary=summary, detail=rigid_flight)


def summary_columns(t: np.ndarray, takeoff: Mapping[str, np.ndarray], flight: Mapping[str, np.ndarray], *,
                    m0: float, g: float) -> Dict[str, np.ndarray]:
    """The :class:`~flexspine.paper.records.FlightSummary` scalars of B runs that share one take-off grid.

    The one implementation of the summary: :func:`method_summary` calls it for one run
    (B = 1), the sweep's batch (``flexspine.sweep.batch``) for the runs of a take-off grid.
    Forces are normalised by the trunk's weight m0 g (as the paper's Fig. 13);
    ``friction_ratio`` is the peak |lambda_x| / lambda_y over lambda_y > 0 (it grows without
    bound where lambda_y passes through 0 with lambda_x != 0, i.e. the foot slips before
    lift-off; nan where lambda_y is never > 0), ``friction_ratio_loaded`` the same over
    lambda_y >= 10 % of its peak.  Energies in J at touch-down, lift-off and the end of
    the flight.

    Parameters
    ----------
    t : ndarray, shape (n,)
        The take-off grid [s].
    takeoff : mapping of str to ndarray
        ``com``, ``com_vel``, ``force`` (B, n, 2) [m, m/s, N]; ``impulse`` (B, 2) [N s];
        ``phi_B_LO`` (B,) [rad]; ``kinetic``, ``total``, ``residual`` (B, n) and
        ``spring_ST``, ``work_torques``, ``work_constraints``, ``work_ground`` (B,) [J]
        (the works at lift-off).
    flight : mapping of str to ndarray
        Padded to K samples: ``t``, ``com_x``, ``com_y``, ``residual`` (B, K), ``valid``
        (B, K) bool; ``last`` (B,) int (the last sample); ``com_vel0`` (B, 2) [m/s] (the
        first sample's velocity); ``phi_B_end``, ``phi_F_end`` [rad], ``total_end`` [J] (B,).
    m0, g : float
        Trunk mass [kg] (the forces' normalisation m0 g) and gravity [m/s^2].

    Returns
    -------
    dict of str to ndarray, shape (B,)
        The float fields of ``FlightSummary`` (``flight_end`` and the verdict aside); the
        three pitch angles in radians under ``liftoff_phi_B``, ``landing_phi_B``,
        ``landing_phi_F`` (:func:`summary_rows` turns them into the ``_deg`` fields).

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> res = flexible_flight(table5()[0], math.radians(-25), dt=1e-3)
    >>> robot = res.rigid.robot
    >>> cols = summary_columns(np.asarray(res.paper.takeoff.t), _takeoff_stack(res.paper.takeoff),
    ...                        _flight_stack(res.paper.flight), m0=robot.m0, g=robot.g)
    >>> float(cols["v_LOy"][0]) == res.paper.summary.v_LOy
    True
    """
    com, vel, force = takeoff["com"], takeoff["com_vel"], takeoff["force"]
    B = com.shape[0]
    ar = np.arange(B)
    last = np.asarray(flight["last"], dtype=int)
    valid = flight["valid"]
    w = m0 * g
    fx, fy = force[:, :, 0], force[:, :, 1]
    pos = fy > 0.0
    ratio = np.max(np.where(pos, np.abs(fx) / np.where(pos, fy, 1.0), -np.inf), axis=1)
    ratio = np.where(pos.any(axis=1), ratio, np.nan)
    top = np.max(fy, axis=1)
    keep = fy >= (0.1 * top)[:, None]
    loaded = np.max(np.where(keep, np.abs(fx) / np.where(keep, fy, 1.0), -np.inf), axis=1)
    loaded = np.where(top > 0.0, loaded, np.nan)
    vmin = np.min(vel[:, :, 0], axis=1)
    fl_t, fl_x, fl_y = flight["t"], flight["com_x"], flight["com_y"]
    res_to, res_fl = takeoff["residual"], flight["residual"]
    return {
        "T_TO": np.full(B, t[-1] - t[0]),
        "x_ST": com[:, 0, 0], "y_ST": com[:, 0, 1], "x_LO": com[:, -1, 0], "y_LO": com[:, -1, 1],
        "v_LOx": flight["com_vel0"][:, 0], "v_LOy": flight["com_vel0"][:, 1],
        "apex_height": np.maximum(np.max(com[:, :, 1], axis=1), np.max(np.where(valid, fl_y, -np.inf), axis=1)),
        "takeoff_distance": com[:, -1, 0] - com[:, 0, 0],
        "flight_distance": fl_x[ar, last] - fl_x[:, 0],
        "flight_duration": fl_t[ar, last] - fl_t[:, 0],
        "landing_x": fl_x[ar, last], "landing_y": fl_y[ar, last],
        "landing_phi_B": flight["phi_B_end"], "landing_phi_F": flight["phi_F_end"],
        "liftoff_phi_B": takeoff["phi_B_LO"],
        "peak_lambda_x_pos": np.max(fx, axis=1) / w, "peak_lambda_x_neg": np.min(fx, axis=1) / w,
        "peak_lambda_y": np.max(fy, axis=1) / w, "min_lambda_y": np.min(fy, axis=1) / w,
        "impulse_x": takeoff["impulse"][:, 0], "impulse_y": takeoff["impulse"][:, 1],
        "friction_ratio": ratio, "friction_ratio_loaded": loaded,
        "min_vx_takeoff": vmin,
        # the loss of horizontal velocity after touch-down (paper 4.2, 5): v_STx minus the lowest v_x
        "vx_dip": np.maximum(0.0, vel[:, 0, 0] - vmin),
        "peak_vy_takeoff": np.max(vel[:, :, 1], axis=1),
        "peak_force_norm": np.max(np.linalg.norm(force, axis=2), axis=1) / w,
        "E_kin_ST": takeoff["kinetic"][:, 0], "E_kin_LO": takeoff["kinetic"][:, -1],
        "E_total_ST": takeoff["total"][:, 0], "E_total_LO": takeoff["total"][:, -1],
        "E_total_end": flight["total_end"], "E_spring_ST": takeoff["spring_ST"],
        "W_torques": takeoff["work_torques"], "W_constraints": takeoff["work_constraints"],
        "W_ground": takeoff["work_ground"],
        "energy_residual_LO": res_to[:, -1],
        "energy_residual_max": np.maximum(np.max(np.abs(res_to), axis=1),
                                          np.max(np.where(valid, np.abs(res_fl), -np.inf), axis=1)),
    }


#: The pitch angles of :func:`summary_columns` [rad] and their fields in degrees.
_DEGREES = (("liftoff_phi_B", "liftoff_phi_B_deg"), ("landing_phi_B", "landing_phi_B_deg"),
            ("landing_phi_F", "landing_phi_F_deg"))


def summary_rows(columns: Mapping[str, Any]) -> List[Dict[str, Any]]:
    """One dict of Python scalars per run from columns of (B,) arrays (:func:`summary_columns`).

    The pitch angles (``liftoff_phi_B``, ``landing_phi_B``, ``landing_phi_F`` [rad]) are converted to degrees (``numpy.degrees``, which is
    ``math.degrees``' multiplication by 180 / pi).

    Parameters
    ----------
    columns : mapping of str to array_like, shape (B,)
        One array per field (:func:`summary_columns`).

    Returns
    -------
    list of dict

    Examples
    --------
    >>> summary_rows({"v_LOy": np.array([1.0, 2.0]), "liftoff_phi_B": np.array([0.0, math.pi])})
    [{'v_LOy': 1.0, 'liftoff_phi_B_deg': 0.0}, {'v_LOy': 2.0, 'liftoff_phi_B_deg': 180.0}]
    """
    cols = dict(columns)
    for rad, deg in _DEGREES:                  # numpy's rad2deg is math.degrees' x * (180 / pi), bit for bit
        if rad in cols:
            cols[deg] = np.degrees(np.asarray(cols.pop(rad), dtype=float))
    keys = list(cols)
    rows = [dict(zip(keys, values)) for values in zip(*(np.asarray(cols[k]).tolist() for k in keys))]
    return rows


def _takeoff_stack(takeoff: Any) -> Dict[str, np.ndarray]:
    """One phase object's take-off fields for :func:`summary_columns` (B = 1)."""
    t = np.asarray(takeoff.t, dtype=float)
    force = np.asarray(takeoff.force, dtype=float)
    e = takeoff.energy
    impulse = np.array([[cumulative_integral(t, force[:, 0])[-1], cumulative_integral(t, force[:, 1])[-1]]])
    return {"com": np.asarray(takeoff.com, dtype=float)[None], "com_vel": np.asarray(takeoff.com_vel, dtype=float)[None],
            "force": force[None], "impulse": impulse, "phi_B_LO": np.array([float(takeoff.phi_B[-1])]),
            "kinetic": np.asarray(e.kinetic, dtype=float)[None], "total": np.asarray(e.total, dtype=float)[None],
            "residual": np.asarray(e.residual, dtype=float)[None], "spring_ST": np.array([float(e.spring[0])]),
            "work_torques": np.array([float(e.work_torques[-1])]),
            "work_constraints": np.array([float(e.work_constraints[-1])]),
            "work_ground": np.array([float(e.work_ground[-1])])}


def _flight_stack(flight: Any) -> Dict[str, np.ndarray]:
    """One phase object's flight fields for :func:`summary_columns` (B = 1, K = its samples)."""
    t = np.asarray(flight.t, dtype=float)
    com = np.asarray(flight.com, dtype=float)
    return {"t": t[None], "com_x": com[None, :, 0], "com_y": com[None, :, 1],
            "residual": np.asarray(flight.energy.residual, dtype=float)[None], "valid": np.ones((1, len(t)), bool),
            "last": np.array([len(t) - 1]), "com_vel0": np.asarray(flight.com_vel, dtype=float)[None, 0],
            "phi_B_end": np.array([float(flight.phi_B[-1])]), "phi_F_end": np.array([float(flight.phi_F[-1])]),
            "total_end": np.array([float(flight.energy.total[-1])])}


def method_summary(takeoff: Any, flight: Any, *, m0: float, g: float) -> Dict[str, Any]:
    """The :class:`~flexspine.paper.records.FlightSummary` scalars of one method's take-off and flight.

    :func:`summary_columns` of the one run (its definitions); ``flight_end`` and the
    verdict are the caller's.

    Parameters
    ----------
    takeoff, flight : phase objects
        With ``t``, ``com``, ``com_vel``, ``phi_B``, ``phi_F`` (flight), ``force``
        (take-off) and ``energy`` (an ``EnergySeries``).
    m0, g : float
        Trunk mass [kg] and gravity [m/s^2].

    Returns
    -------
    dict of str to float
        The keyword arguments of a ``FlightSummary`` (subclass).

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> res = flexible_flight(table5()[0], math.radians(-25), dt=1e-3)
    >>> s = method_summary(res.paper.takeoff, res.paper.flight, m0=res.rigid.robot.m0, g=res.rigid.robot.g)
    >>> s["y_LO"] == res.paper.summary.y_LO, len(s)
    (True, 39)
    """
    t = np.asarray(takeoff.t, dtype=float)
    return summary_rows(summary_columns(t, _takeoff_stack(takeoff), _flight_stack(flight), m0=m0, g=g))[0]


def full_method(full: FullModelResult, robot: Any) -> MethodResult:
    """The full model's result in MethodResult form (the summary includes the full-model extras).

    Parameters
    ----------
    full : FullModelResult
        The simulated take-off and flight.
    robot : flexspine.Robot
        The robot simulated.

    Returns
    -------
    MethodResult

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> res = flexible_flight(table5()[0], math.radians(-25), dt=1e-3)
    >>> full_method(res.full.detail, res.rigid.robot).label == FULL_LABEL
    True
    """
    m0, g = float(robot.m0), float(robot.g)
    return MethodResult(method="full", label=FULL_LABEL, takeoff=full.takeoff, flight=full.flight,
                        summary=full_model_summary(full, m0=m0, g=g), detail=full)


def full_model_summary(full: FullModelResult, *, m0: float, g: float) -> FullModelSummary:
    """The :class:`~flexspine.paper.records.FullModelSummary` of a simulated run.

    Parameters
    ----------
    full : FullModelResult
        The simulated take-off and flight.
    m0, g : float
        Trunk mass [kg] (the forces' normalisation) and gravity [m/s^2].

    Returns
    -------
    FullModelSummary

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> res = flexible_flight(table5()[0], math.radians(-25), dt=1e-3)
    >>> s = full_model_summary(res.full.detail, m0=res.rigid.robot.m0, g=res.rigid.robot.g)
    >>> s == res.full.summary
    True
    """
    u = np.asarray(full.takeoff.u, dtype=float)
    # v_LOx, v_LOy of the full model: after the plastic impact (the flight's first sample)
    fields = method_summary(full.takeoff, full.flight, m0=m0, g=g)
    fields["energy_residual_max"] = float(full.energy_residual)
    return FullModelSummary(
        **fields,
        v_LOx_before_impact=float(full.liftoff_com_vel_before[0]),
        v_LOy_before_impact=float(full.liftoff_com_vel_before[1]),
        impact_energy_loss=float(full.impact_energy_loss),
        flight_end=full.flight_end, touchdown_toe=full.touchdown_toe,
        touchdown_time=float(full.touchdown_time),
        com_criterion_time=float(full.com_criterion_time),
        front_toe_below=bool(full.front_toe_ever_below),
        front_toe_min_height=float(full.front_toe_min_height),
        front_toe_below_at_start=bool(full.front_toe_below[0]),
        front_toe_below_fraction=float(np.mean(full.front_toe_below)),
        front_toe_below_at_liftoff=bool(full.front_toe_below[-1]),
        front_toe_below_flight=bool(full.front_toe_below_flight),
        left_ground=bool(full.left_ground),
        back_toe_vy_after_impact=float(full.back_toe_vy_after_impact),
        toe_drift=float(full.toe_drift), spine_error=float(full.spine_error),
        peak_spine_torque=float(np.max(np.abs(full.takeoff.spine_torque))),
        spine_angle_LO_deg=math.degrees(float(full.takeoff.q[-1, 3])),
        peak_back_hip_torque=float(np.max(np.abs(u[:, [4, 6]]))) if u.size else float("nan"),
        peak_back_knee_torque=float(np.max(np.abs(u[:, [5, 7]]))) if u.size else float("nan"),
        spine=full.spine, torques=full.torques)


@dataclass(frozen=True)
class FlexibleFlightResult:
    """Both methods for one Table 5 case and one trunk.

    Attributes
    ----------
    case : Table5Case
        The case.
    phi_s0 : float or None
        Start spine angle [rad]; None for the rigid trunk.
    spine, torques : str
        The options used.
    dt : float
        RK4 step [s].
    k_s : float
        Eq. 21 [N m / rad] (nan for the rigid trunk).
    start : FlexibleStart
        Step 9.
    motion : SpineMotion or None
        Eq. 22 (None for the rigid trunk).
    rigid : RigidFlight
        The case's rigid plan.
    paper, full : MethodResult
        The paper's method and the simulated 12-DOF model.

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> res = flexible_flight(table5()[0], math.radians(-25), dt=1e-3)
    >>> res.trunk, round(res.k_s, 3)
    ('-25 deg', 131.431)
    """

    case: Any
    phi_s0: Optional[float]
    spine: str
    torques: str
    dt: float
    k_s: float
    start: FlexibleStart
    motion: Optional[SpineMotion]
    rigid: Any
    paper: MethodResult
    full: MethodResult

    def __repr__(self) -> str:
        from .._repr import short_repr

        keys = ("v_LOx", "v_LOy", "flight_distance", "apex_height")
        return short_repr(self, trunk=self.trunk,
                          **{f"{m.method}.{k}": getattr(m.summary, k) for m in (self.paper, self.full) for k in keys})

    @property
    def is_rigid(self) -> bool:
        """Whether this is the rigid trunk.

        Returns
        -------
        bool

        Examples
        --------
        >>> import math
        >>> from flexspine.paper import table5
        >>> res = flexible_flight(table5()[0], math.radians(-25), dt=1e-3)
        >>> res.is_rigid
        False
        """
        return self.phi_s0 is None

    @property
    def spine_angle_deg(self) -> float:
        """phi_s0 in degrees (nan for the rigid trunk).

        Returns
        -------
        float

        Examples
        --------
        >>> import math
        >>> from flexspine.paper import table5
        >>> res = flexible_flight(table5()[0], math.radians(-25), dt=1e-3)
        >>> round(res.spine_angle_deg, 6)
        -25.0
        """
        return float("nan") if self.phi_s0 is None else math.degrees(self.phi_s0)

    @property
    def trunk(self) -> str:
        """Label of the trunk: ``rigid`` or ``-25 deg``.

        Returns
        -------
        str

        Examples
        --------
        >>> import math
        >>> from flexspine.paper import table5
        >>> res = flexible_flight(table5()[0], math.radians(-25), dt=1e-3)
        >>> res.trunk
        '-25 deg'
        """
        return "rigid" if self.phi_s0 is None else f"{self.spine_angle_deg:g} deg"

    def methods(self):
        """The two methods, paper first.

        Returns
        -------
        tuple of MethodResult

        Examples
        --------
        >>> import math
        >>> from flexspine.paper import table5
        >>> res = flexible_flight(table5()[0], math.radians(-25), dt=1e-3)
        >>> [m.method for m in res.methods()]
        ['paper', 'full']
        """
        return (self.paper, self.full)


def _assemble(rigid_flight: Any, phi: Optional[float], full: FullModelResult, *, dt: float, robot: Any,
              rigid_grid: Any = None, torque_grid: Any = None, paper_rigid_result: Optional[MethodResult] = None,
              knee: str = "forward") -> FlexibleFlightResult:
    plan = full.plan
    start = plan.start if plan.start is not None else flexible_start(rigid_flight, phi, robot=robot, knee=knee)
    if phi is None:
        paper = paper_rigid_result if paper_rigid_result is not None else paper_rigid(rigid_flight, torques=plan.torques,
                                                                                      robot=robot)
        k_s = float("nan")
    else:
        paper = paper_synthesis(rigid_flight, full, plan.spine_motion, start, dt=dt, robot=robot,
                                rigid_grid=rigid_grid, torque_grid=torque_grid)
        k_s = plan.k_s
    return FlexibleFlightResult(case=rigid_flight.case, phi_s0=phi, spine=plan.spine, torques=plan.torques, dt=dt,
                                k_s=k_s, start=start, motion=plan.spine_motion, rigid=rigid_flight, paper=paper,
                                full=full_method(full, plan.robot))


def flexible_flight(case: Any, phi_s0: SpineAngle, robot: Any = None, dt: float = DEFAULT_DT, *,
                    spine: str = "prescribed", torques: str = "fourier", knee: str = "forward",
                    flight_cap: float = 1.0, stabilization: float = DEFAULT_STABILIZATION,
                    rigid: Any = None) -> FlexibleFlightResult:
    """The take-off and flight of one Table 5 case with start spine angle ``phi_s0``.

    ``phi_s0`` [rad] in (-pi/2, pi/2), or None / "rigid" for the rigid trunk.
    ``robot`` default BQR3 (k_s is set by eq. 21).  ``dt`` [s] RK4 step, at least 50 steps
    per take-off.  ``spine``: "prescribed" (eq. 22, with the actuator torque it needs beyond
    the spring) or "passive" (the spring alone).  ``torques``: u_rigid from the "fourier"
    or the "newton" inverse dynamics.  ``flight_cap`` [s] longest simulated flight.
    ``stabilization`` Baumgarte frequency [rad/s] of the simulations.
    ``rigid`` a precomputed ``rigid_flight(case, robot)`` to reuse.

    Parameters
    ----------
    case : Table5Case
        The case.
    phi_s0 : float, str or None
        See above.
    robot : flexspine.Robot, optional
        Default BQR3.
    dt : float, default DEFAULT_DT
        RK4 step [s].
    spine : {"prescribed", "passive"}
        How the spine moves during take-off.
    torques : {"fourier", "newton"}
        The inverse dynamics of u_rigid.
    knee : {"forward", "backward"}
        Rear-knee branch.
    flight_cap : float, default 1
        Longest simulated flight [s].
    stabilization : float
        Baumgarte frequency [rad/s].
    rigid : RigidFlight, optional
        A precomputed rigid plan.

    Returns
    -------
    FlexibleFlightResult
        ``.paper`` (the paper's method: eq. 24-26 + eq. 9, or the rigid plan for the rigid
        trunk) and ``.full`` (the simulated 12-DOF model).

    Raises
    ------
    ValueError
        On an invalid option, spine angle or step.

    Examples
    --------
    >>> import math
    >>> from flexspine.paper import table5
    >>> res = flexible_flight(table5()[0], math.radians(-25), dt=1e-3)
    >>> bool(res.full.summary.y_LO < res.paper.summary.y_LO)     # the full model lifts off lower
    True
    """
    from flexspine import Robot

    phi = normalize_spine_angle(phi_s0)
    if spine not in SPINE_MODES:
        raise ValueError(f"spine must be one of {SPINE_MODES}, got {spine!r}")
    if torques not in TORQUE_VARIANTS:
        raise ValueError(f"torques must be one of {TORQUE_VARIANTS}, got {torques!r}")
    if robot is None:
        robot = Robot.bqr3() if rigid is None else rigid.robot
    rf = rigid if rigid is not None else _rigid_flight(case, robot=robot)
    dt = check_dt(dt, float(rf.T_TO))
    plan = takeoff_plan(rf, phi, dt=dt, spine=spine, torques=torques, robot=robot, knee=knee)
    full = simulate_full_model(plan, flight_cap=flight_cap, y_LA=float(case.y_LA), stabilization=stabilization)
    return _assemble(rf, phi, full, dt=dt, robot=robot, knee=knee)
