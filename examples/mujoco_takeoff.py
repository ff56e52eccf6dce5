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
flexspine ``TakeoffPlan`` (start state, torque table, locks). "paper" is u_rigid of the
paper's Fourier force (MODEL.md step 7), "newton" the whole robot's Newton-law variant
(MODEL.md section 7). A new feed-forward (e.g. a take-off planned for the whole robot)
is one more entry returning a plan of the same shape.

Run:  python examples/mujoco_takeoff.py                      (case 3, mu 0.5 1 2, both sources)
      python examples/mujoco_takeoff.py --case 1 --friction 0.3 3 --robot my_robot.toml
"""

from __future__ import annotations

import argparse
import math
from typing import Any, Callable, Dict, List

import mujoco
import numpy as np

from flexspine import Robot, paper
from flexspine.export import JOINT_NAMES, TOE_SITES
from flexspine.paper.fullmodel import TakeoffPlan, simulate_full_model, takeoff_plan
from flexspine.robot_file import add_robot_argument, robot_from_args

#: Torque source name -> function (case, robot, dt) -> TakeoffPlan of the rigid trunk.
TORQUE_SOURCES: Dict[str, Callable[[Any, Robot, float], TakeoffPlan]] = {
    "paper": lambda case, robot, dt: takeoff_plan(paper.rigid_flight(case, robot), None, dt=dt, torques="fourier"),
    "newton": lambda case, robot, dt: takeoff_plan(paper.rigid_flight(case, robot), None, dt=dt, torques="newton"),
}

_BACK_TOES = ("toe_BL", "toe_BR")


def mujoco_model(robot: Robot, plan: TakeoffPlan, friction: float, timestep: float) -> mujoco.MjModel:
    """The exported MJCF with ground, plus stiff joint locks: spine at 0, front legs at the plan's angles."""
    xml = robot.to_mjcf(ground=True, friction=friction, timestep=timestep, contact_timeconst=max(2e-3, 2 * timestep))
    locks = [(3, 0.0)] + [(k, float(plan.q0[k])) for k in range(4, 8)]
    eq = "\n".join(f'    <joint joint1="{JOINT_NAMES[k]}" polycoef="{a!r} 0 0 0 0" solref="{2 * timestep!r} 1"/>'
                   for k, a in locks)
    xml = xml.replace("</mujoco>", f"  <equality>\n{eq}\n  </equality>\n</mujoco>")
    return mujoco.MjModel.from_xml_string(xml)


def run_mujoco(robot: Robot, plan: TakeoffPlan, friction: float, timestep: float = 1e-4) -> Dict[str, Any]:
    """Drive MuJoCo with the plan's back-leg torques from its start state until T_TO."""
    m = mujoco_model(robot, plan, friction, timestep)
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = plan.q0, plan.qd0
    mujoco.mj_forward(m, d)
    toe_geoms = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, s) for s in _BACK_TOES]
    sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s) for s in _BACK_TOES]
    start_x = d.site_xpos[sites, 0].copy()
    times, values = plan.torque_times, plan.torque_values   # (K,), (K, 8): joints 4..11
    n = int(round(plan.T_TO / timestep))
    force = np.zeros((n, 2))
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
        if total[1] > 0.0:
            last_contact = d.time
            slip = max(slip, float(np.max(np.abs(d.site_xpos[sites, 0] - start_x))))
    q, qd = d.qpos.copy(), d.qvel.copy()
    loaded = force[:, 1] > 0
    half = force[:, 1] >= 0.5 * force[:, 1].max()
    return {
        "v_G": robot.com_velocity(q, qd), "v_trunk": robot.trunk_com_velocity(q, qd),
        "last_contact": last_contact, "slip": slip,
        "mu_loaded": float(np.max(np.abs(force[loaded, 0]) / force[loaded, 1])) if loaded.any() else float("nan"),
        "mu_half_peak": float(np.max(np.abs(force[half, 0]) / force[half, 1])),
        "peak_fz": float(force[:, 1].max()),
    }


def flexspine_reference(plan: TakeoffPlan) -> Dict[str, Any]:
    """flexspine's full model (bilateral toes) on the same plan, at T_TO before the lift-off impact."""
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
        lines.append(f"| {name} | flexspine (bilateral) | - | ({ref['v_G'][0]:.3f}, {ref['v_G'][1]:.3f}) | "
                     f"({ref['v_trunk'][0]:.3f}, {ref['v_trunk'][1]:.3f}) | {plan.T_TO:.4f} (T_TO) | 0 | "
                     f"{ref['mu_half_peak']:.2f} | {ref['mu_loaded']:.2f} |")
        for mu in frictions:
            r = run_mujoco(plan.robot, plan, mu, timestep=min(dt, 1e-4))
            lines.append(f"| {name} | MuJoCo (contact) | {mu:g} | ({r['v_G'][0]:.3f}, {r['v_G'][1]:.3f}) | "
                         f"({r['v_trunk'][0]:.3f}, {r['v_trunk'][1]:.3f}) | {r['last_contact']:.4f} | "
                         f"{1e3 * r['slip']:.1f} | {r['mu_half_peak']:.2f} | {r['mu_loaded']:.2f} |")
    plan_v = paper.rigid_flight(case, robot).v_LO
    lines += ["", f"The paper's plan: trunk lift-off velocity ({plan_v[0]:.3f}, {plan_v[1]:.3f}) m/s at "
                  f"T_TO = {plan.T_TO:.4f} s."]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--case", type=int, default=3, choices=(1, 2, 3, 4), help="Table 5 case (default 3)")
    parser.add_argument("--friction", type=float, nargs="+", default=[0.5, 1.0, 2.0], help="Coulomb mu values")
    parser.add_argument("--torques", nargs="+", default=list(TORQUE_SOURCES), choices=list(TORQUE_SOURCES))
    parser.add_argument("--dt", type=float, default=1e-4, help="step of both simulations [s]")
    add_robot_argument(parser)
    args = parser.parse_args()
    if any(not (math.isfinite(mu) and mu > 0) for mu in args.friction):
        parser.error("--friction values must be > 0")
    print(report(args.case, robot_from_args(args), args.friction, args.torques, args.dt))


if __name__ == "__main__":
    main()
