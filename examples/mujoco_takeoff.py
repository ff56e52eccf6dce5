"""The rigid-trunk take-off in MuJoCo, with real unilateral contact and Coulomb friction.

flexspine's full model holds the back toes with bilateral constraints (a toe can neither
slide nor pull away). This example exports the robot as MJCF with a floor and toe
spheres (``robot.to_mjcf(ground=True)``), starts MuJoCo in the touch-down state of a
Table 5 case (rigid trunk: spine locked at 0, front legs locked at eq. 23, as in
flexspine's take-off), drives the back legs open loop with a torque source, and reports
beside flexspine's own (bilateral) full-model result:

* the whole-robot CoM velocity v_G at the planned lift-off time T_TO, and the trunk
  CoM velocity there (the paper's lift-off velocity is the trunk's);
* when the back toes let go (last instant with a contact force);
* how far the back toes slid along the ground, and the friction the contact used (peak
  |f_x| / f_z over the stance where f_z >= half its peak, and over all loaded samples).

Torque sources are entries of ``TORQUE_SOURCES``: each maps (case, robot, dt) to a
flexspine plan. "paper" is u_rigid of the paper's Fourier force (docs/model.md step 7),
"newton" the whole robot's Newton-law variant (docs/model.md section 7), both a
``flexspine.paper.fullmodel.TakeoffPlan`` (torque table ``torque_values`` on
``torque_times``); "consistent" the rigid-trunk take-off planned for the whole robot
(docs/model.md section 8, ``flexspine.plan_takeoff_for_case``), a
``flexspine.takeoff.TakeoffPlan`` whose feed-forward ``u_ff`` on ``t`` drives the back
legs. :func:`feed_forward` reads either kind.

Locks. The rigid trunk's spine (phi_S = q0[3] = 0) and the front legs (eq. 23) are held
by MuJoCo joint equality constraints, not by stiff position servos: an equality is the
same object as flexspine's ``JointLock`` (a constraint force found with the contact
forces by the same solver, no gains to tune, no steady-state error that a servo's
finite stiffness would leave under the spine's ~200-650 N m locking torque). Its force
on the spine is compared with the plan's ``spine_torque`` (the lock's multiplier in the
plan) as a check; the spine motor stays at 0.

Run:  python examples/mujoco_takeoff.py                      (case 3, mu 0.5 1 2, all sources)
      python examples/mujoco_takeoff.py --case 1 --friction 0.3 3 --robot my_robot.toml
      python examples/mujoco_takeoff.py --scan                (consistent plan, four cases, mu scan)
"""

from __future__ import annotations

import argparse
import math
from typing import Any, Callable, Dict, List, Optional, Sequence

import mujoco
import numpy as np

import flexspine
from flexspine import Robot, paper
from flexspine.export import JOINT_NAMES
from flexspine.paper.fullmodel import simulate_full_model, takeoff_plan
from flexspine.robot_file import add_robot_argument, robot_from_args

#: Torque source name -> function (case, robot, dt) -> plan of the rigid trunk (see the module text).
TORQUE_SOURCES: Dict[str, Callable[[Any, Robot, float], Any]] = {
    "paper": lambda case, robot, dt: takeoff_plan(paper.rigid_flight(case, robot), None, dt=dt, torques="fourier"),
    "newton": lambda case, robot, dt: takeoff_plan(paper.rigid_flight(case, robot), None, dt=dt, torques="newton"),
    "consistent": lambda case, robot, dt: flexspine.plan_takeoff_for_case(case, robot=robot, dt=dt),
}

#: Contact time constant of the runs, in MuJoCo steps (``solref``, critically damped): 2, MuJoCo's
#: stiffest (2e-4 s at the default step 1e-4 s; the toe sinks ~0.1 mm under the peak force).
CONTACT_STEPS = 2
#: Friction coefficients of ``--scan``.
SCAN_FRICTIONS = (0.3, 0.4, 0.44, 0.45, 0.5, 0.6, 0.7, 0.8, 0.85, 0.9, 0.95, 1.0, 1.2, 1.5, 2.0, 3.0)
#: ``--scan`` counts a run as lifting off as planned when |v_G - plan| <= this fraction of |plan|.
SCAN_TOLERANCE = 0.01
#: ... and, for "without slip", the toe travels at most this while loaded [m] (a 1 mm toe sphere
#: rolling through ~1 rad of shank rotation moves its centre ~1 mm without slipping).
SCAN_SLIP = 5e-3

_BACK_TOES = ("toe_BL", "toe_BR")


def feed_forward(plan: Any) -> Dict[str, Any]:
    """The open-loop drive of a plan: start state, duration, back-leg torque table.

    Parameters
    ----------
    plan : flexspine.paper.fullmodel.TakeoffPlan or flexspine.takeoff.TakeoffPlan
        A rigid-trunk plan of one of the ``TORQUE_SOURCES``.

    Returns
    -------
    dict
        ``q0``, ``qd0`` (12,) start state; ``T_TO`` [s]; ``times`` (K,) [s] and ``values``
        (K, 8) joint torques 4..11 [N m] (interpolated linearly in time); ``spine_torque``
        (K,) the planned spine locking torque [N m] or None; ``v_G_plan`` (2,) the planned
        whole-robot lift-off velocity [m/s] or None.
    """
    if hasattr(plan, "u_ff"):      # the consistent plan (flexspine.takeoff)
        return {"q0": plan.q0, "qd0": plan.qd0, "T_TO": float(plan.duration), "times": plan.t,
                "values": plan.u_ff, "spine_torque": plan.spine_torque, "v_G_plan": plan.v_G_liftoff}
    return {"q0": plan.q0, "qd0": plan.qd0, "T_TO": float(plan.T_TO), "times": plan.torque_times,
            "values": plan.torque_values, "spine_torque": None, "v_G_plan": None}


def mujoco_model(robot: Robot, plan: Any, friction: float, timestep: float,
                 contact_timeconst: Optional[float] = None) -> mujoco.MjModel:
    """The exported MJCF with ground, plus joint locks: spine at q0[3], front legs at the plan's angles.

    Parameters
    ----------
    robot : flexspine.Robot
    plan : a plan of ``TORQUE_SOURCES`` (its ``q0`` gives the lock angles)
    friction : float
        Coulomb mu of the toe-floor contact (> 0).
    timestep : float
        MuJoCo step [s].
    contact_timeconst : float, optional
        Contact time constant [s] (``solref``; at least 2 timestep). Default
        ``CONTACT_STEPS`` timestep.

    Returns
    -------
    mujoco.MjModel
    """
    tc = CONTACT_STEPS * timestep if contact_timeconst is None else max(contact_timeconst, 2 * timestep)
    # limits=False: the flexspine runs compared here are unlimited (no stops, no clipping)
    xml = robot.to_mjcf(ground=True, friction=friction, timestep=timestep, contact_timeconst=tc, limits=False)
    locks = [(3, float(plan.q0[3]))] + [(k, float(plan.q0[k])) for k in range(4, 8)]
    eq = "\n".join(f'    <joint joint1="{JOINT_NAMES[k]}" polycoef="{a!r} 0 0 0 0" solref="{2 * timestep!r} 1"/>'
                   for k, a in locks)
    xml = xml.replace("</mujoco>", f"  <equality>\n{eq}\n  </equality>\n</mujoco>")
    return mujoco.MjModel.from_xml_string(xml)


def run_mujoco(robot: Robot, plan: Any, friction: float, timestep: float = 1e-4,
               contact_timeconst: Optional[float] = None) -> Dict[str, Any]:
    """Drive MuJoCo with the plan's back-leg torques from its start state until T_TO.

    Parameters
    ----------
    robot : flexspine.Robot
        The robot exported (usually ``plan.robot``).
    plan : a plan of ``TORQUE_SOURCES`` (read by :func:`feed_forward`)
    friction : float
        Coulomb mu of the toe-floor contact (> 0).
    timestep : float
        MuJoCo's RK4 step [s]; the torques are held over a step at their value at its start.
    contact_timeconst : float, optional
        Contact time constant [s]; default ``CONTACT_STEPS`` timestep.

    Returns
    -------
    dict
        ``v_G``, ``v_trunk`` (2,) whole-robot and trunk CoM velocity at T_TO [m/s];
        ``last_contact`` [s] last instant with a back-toe force; ``slip`` [m] largest
        horizontal toe travel while loaded; ``mu_loaded`` / ``mu_half_peak`` largest
        |f_x| / f_z over the loaded samples / where f_z >= half its peak; ``peak_fz`` [N];
        ``spine_lock_error`` / ``spine_lock_rms`` [N m] largest / RMS |MuJoCo's spine lock
        torque - plan's spine_torque| (nan if the plan has none); ``peak_spine_torque``
        [N m] MuJoCo's.
    """
    ff = feed_forward(plan)
    m = mujoco_model(robot, plan, friction, timestep, contact_timeconst)
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = ff["q0"], ff["qd0"]
    mujoco.mj_forward(m, d)
    toe_geoms = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, s) for s in _BACK_TOES]
    sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s) for s in _BACK_TOES]
    start_x = d.site_xpos[sites, 0].copy()
    times, values = ff["times"], ff["values"]   # (K,), (K, 8): joints 4..11
    n = int(round(ff["T_TO"] / timestep))
    force = np.zeros((n, 2))
    spine = np.zeros(n)
    slip = 0.0
    last_contact = float("nan")
    f6 = np.zeros(6)
    for i in range(n):
        t = d.time
        d.ctrl[1:9] = [np.interp(t, times, values[:, j]) for j in range(8)]   # ctrl[0] = spine motor: 0
        mujoco.mj_step(m, d)
        total = np.zeros(2)
        for c in range(d.ncon):
            con = d.contact[c]
            if con.geom1 in toe_geoms or con.geom2 in toe_geoms:
                mujoco.mj_contactForce(m, d, c, f6)          # in the contact frame: normal, tangent 1, 2
                world = con.frame.reshape(3, 3).T @ f6[:3]    # frame rows are the axes
                sign = 1.0 if con.geom2 in toe_geoms else -1.0  # force on geom2 (the toe) by convention
                total += sign * world[[0, 2]]
        force[i] = total
        spine[i] = d.qfrc_constraint[3]     # only the spine lock acts on row 3 (toes hang off the rear trunk)
        if total[1] > 0.0:
            last_contact = d.time
            slip = max(slip, float(np.max(np.abs(d.site_xpos[sites, 0] - start_x))))
    q, qd = d.qpos.copy(), d.qvel.copy()
    loaded = force[:, 1] > 0
    half = force[:, 1] >= 0.5 * force[:, 1].max()
    lock_error = lock_rms = float("nan")
    if ff["spine_torque"] is not None:
        diff = spine - np.interp(timestep * np.arange(n), times, ff["spine_torque"])
        lock_error, lock_rms = float(np.max(np.abs(diff))), float(np.sqrt(np.mean(diff ** 2)))
    return {
        "v_G": robot.com_velocity(q, qd), "v_trunk": robot.trunk_com_velocity(q, qd),
        "last_contact": last_contact, "slip": slip,
        "mu_loaded": float(np.max(np.abs(force[loaded, 0]) / force[loaded, 1])) if loaded.any() else float("nan"),
        "mu_half_peak": float(np.max(np.abs(force[half, 0]) / force[half, 1])),
        "peak_fz": float(force[:, 1].max()),
        "spine_lock_error": lock_error, "spine_lock_rms": lock_rms, "peak_spine_torque": float(np.max(np.abs(spine))),
    }


def flexspine_reference(plan: Any) -> Dict[str, Any]:
    """flexspine's full model (bilateral toes) on the same plan, at T_TO before the lift-off impact.

    For the consistent plan this is the plan itself (its open-loop replay reproduces it to
    round-off); its friction is the plan's exact demand.

    Parameters
    ----------
    plan : a plan of ``TORQUE_SOURCES``

    Returns
    -------
    dict
        ``v_G``, ``v_trunk`` (2,) [m/s] at T_TO; ``mu_loaded``, ``mu_half_peak`` friction used.
    """
    if hasattr(plan, "u_ff"):
        q, qd = plan.q[-1], plan.qd[-1]
        return {"v_G": plan.robot.com_velocity(q, qd), "v_trunk": plan.robot.trunk_com_velocity(q, qd),
                "mu_loaded": plan.diagnostics.mu_needed, "mu_half_peak": plan.diagnostics.mu_high_force}
    res = simulate_full_model(plan, flight_cap=0.05)
    q, qd = res.takeoff.q[-1], res.takeoff.qd[-1]
    f = res.takeoff.force
    return {"v_G": plan.robot.com_velocity(q, qd), "v_trunk": plan.robot.trunk_com_velocity(q, qd),
            "mu_loaded": res.friction_ratio,
            "mu_half_peak": float(np.max(np.abs(f[f[:, 1] >= 0.5 * f[:, 1].max(), 0])
                                         / f[f[:, 1] >= 0.5 * f[:, 1].max(), 1]))}


def report(case_index: int, robot: Robot, frictions: List[float], sources: List[str], dt: float) -> str:
    case = paper.table5()[case_index - 1]
    lines = [f"## Case {case.index} (v_STx = {case.v_STx:g} m/s), rigid trunk, robot {robot.name}", "",
             "| torque source | model | mu | v_G at T_TO [m/s] | v_trunk at T_TO [m/s] | toes let go [s] | "
             "toe slip [mm] | friction used (f_z >= peak/2) | (all loaded) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name in sources:
        plan = TORQUE_SOURCES[name](case, robot, dt)
        ref = flexspine_reference(plan)
        T_TO = feed_forward(plan)["T_TO"]
        lines.append(f"| {name} | flexspine (bilateral) | - | ({ref['v_G'][0]:.3f}, {ref['v_G'][1]:.3f}) | "
                     f"({ref['v_trunk'][0]:.3f}, {ref['v_trunk'][1]:.3f}) | {T_TO:.4f} (T_TO) | 0 | "
                     f"{ref['mu_half_peak']:.2f} | {ref['mu_loaded']:.2f} |")
        for mu in frictions:
            r = run_mujoco(plan.robot, plan, mu, timestep=min(dt, 1e-4))
            lines.append(f"| {name} | MuJoCo (contact) | {mu:g} | ({r['v_G'][0]:.3f}, {r['v_G'][1]:.3f}) | "
                         f"({r['v_trunk'][0]:.3f}, {r['v_trunk'][1]:.3f}) | {r['last_contact']:.4f} | "
                         f"{1e3 * r['slip']:.1f} | {r['mu_half_peak']:.2f} | {r['mu_loaded']:.2f} |")
    rf = paper.rigid_flight(case, robot)
    plan_v, rf_T = rf.v_LO, rf.T_TO
    lines += ["", f"The paper's plan: trunk lift-off velocity ({plan_v[0]:.3f}, {plan_v[1]:.3f}) m/s at "
                  f"T_TO = {rf_T:.4f} s."]
    return "\n".join(lines)


def scan_friction(robot: Robot, frictions: Sequence[float], dt: float, cases: Sequence[int] = (1, 2, 3, 4),
                  progress: Optional[Callable[[str], None]] = None) -> str:
    """The consistent rigid-trunk plan in MuJoCo for each case and friction coefficient.

    Parameters
    ----------
    robot : flexspine.Robot
    frictions : sequence of float
        Coulomb mu values (> 0), scanned in increasing order.
    dt : float
        Step of the plan and of MuJoCo [s].
    cases : sequence of int
        Table 5 case numbers (1-4).
    progress : callable, optional
        Called with one line per run.

    Returns
    -------
    str
        Markdown: per case the plan's v_G,LO and friction demand, one row per mu (v_G at
        T_TO, its relative error, toe slip, when the toes let go, friction used), and the
        smallest scanned mu from which every larger one lifts off within ``SCAN_TOLERANCE``
        (and, besides, with toe travel <= ``SCAN_SLIP``).
    """
    frictions = sorted(float(mu) for mu in frictions)
    lines = [f"Consistent rigid-trunk plan (flexspine.plan_takeoff_for_case) in MuJoCo, robot {robot.name}: "
             f"toe spheres 1 mm, contact time constant {CONTACT_STEPS} steps = {CONTACT_STEPS * dt:g} s, "
             f"elliptic cone, RK4, step {dt:g} s.", ""]
    summary = []
    for index in cases:
        case = paper.table5()[index - 1]
        plan = TORQUE_SOURCES["consistent"](case, robot, dt)
        v_plan = plan.v_G_liftoff
        lines += [f"### Case {index} (v_STx = {case.v_STx:g} m/s): planned v_G,LO = ({v_plan[0]:.3f}, {v_plan[1]:.3f}) "
                  f"m/s at T_TO = {plan.duration:.4f} s, mu needed {plan.diagnostics.mu_needed:.3f} (supremum), "
                  f"{plan.diagnostics.mu_high_force:.3f} (lambda_y >= peak/2)", "",
                  "| mu | v_G at T_TO [m/s] | error | toe slip [mm] | toes let go [s] | friction used (f_z >= peak/2) "
                  "| (all loaded) | spine lock vs plan, max / RMS [N m] |",
                  "|---|---|---|---|---|---|---|---|"]
        ok, stuck = [], []
        for mu in frictions:
            r = run_mujoco(plan.robot, plan, mu, timestep=dt)
            err = float(np.linalg.norm(r["v_G"] - v_plan) / np.linalg.norm(v_plan))
            ok.append(err <= SCAN_TOLERANCE)
            stuck.append(ok[-1] and r["slip"] <= SCAN_SLIP)
            row = (f"| {mu:g} | ({r['v_G'][0]:.3f}, {r['v_G'][1]:.3f}) | {100 * err:.2f} % | {1e3 * r['slip']:.1f} | "
                   f"{r['last_contact']:.4f} | {r['mu_half_peak']:.2f} | {r['mu_loaded']:.2f} | "
                   f"{r['spine_lock_error']:.0f} / {r['spine_lock_rms']:.1f} |")
            lines.append(row)
            if progress is not None:
                progress(f"case {index} mu {mu:g}: error {100 * err:.2f} %, slip {1e3 * r['slip']:.1f} mm")
        first = next((frictions[k] for k in range(len(ok)) if all(ok[k:])), None)
        clean = next((frictions[k] for k in range(len(stuck)) if all(stuck[k:])), None)
        summary.append(f"case {index}: {'none' if first is None else f'mu >= {first:g}'} "
                       f"({'none' if clean is None else f'mu >= {clean:g}'} without slip)")
        lines.append("")
    lines.append(f"Lift-off within {100 * SCAN_TOLERANCE:g} % of the planned v_G for every scanned mu from "
                 f"(without slip: toe travel <= {1e3 * SCAN_SLIP:g} mm): "
                 + "; ".join(summary) + ".")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--case", type=int, default=3, choices=(1, 2, 3, 4), help="Table 5 case (default 3)")
    parser.add_argument("--friction", type=float, nargs="+", default=[0.5, 1.0, 2.0], help="Coulomb mu values")
    parser.add_argument("--torques", nargs="+", default=list(TORQUE_SOURCES), choices=list(TORQUE_SOURCES))
    parser.add_argument("--dt", type=float, default=1e-4, help="step of both simulations [s]")
    parser.add_argument("--scan", action="store_true",
                        help="consistent plan, four cases, mu of --friction (default SCAN_FRICTIONS)")
    add_robot_argument(parser)
    args = parser.parse_args()
    if any(not (math.isfinite(mu) and mu > 0) for mu in args.friction):
        parser.error("--friction values must be > 0")
    if not (math.isfinite(args.dt) and 0 < args.dt <= 1e-3):
        parser.error(f"--dt must be in (0, 1e-3] s, got {args.dt:g}")
    if args.scan:
        import sys
        frictions = SCAN_FRICTIONS if "--friction" not in sys.argv else args.friction
        print(scan_friction(robot_from_args(args), frictions, args.dt,
                            progress=lambda line: print(line, file=sys.stderr, flush=True)))
        return
    print(report(args.case, robot_from_args(args), args.friction, args.torques, args.dt))


if __name__ == "__main__":
    main()
