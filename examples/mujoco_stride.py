"""A periodic stride re-simulated in MuJoCo: an independent check of the stride map's phases.

flexspine's stride map (docs/stride.md) integrates four continuous phases (back stance,
flight A, front stance, flight B) with its own RK4 and projection, holds the stance toes
with bilateral constraints, and joins the phases by plastic touch-down impacts. This
example rebuilds each continuous phase in MuJoCo from the exported MJCF
(``robot.to_mjcf()``): the same start state, the recorded actuator torques of the stride
(``PhaseRecord.torques``: the stance legs' toe-force-law torques, the swing legs' servo
torques, an actuated spine's torque) applied open loop at the midpoint of every MuJoCo
step, the stance toes held by ``connect`` equalities between the toe sites and world
mocap bodies placed at their touch-down points (bilateral welds, switched on and off with the stance),
a rigid trunk's spine held by a joint equality (the spine spring is the MJCF joint
stiffness). MuJoCo's RK4 at a step ``timestep`` (default 1e-5 s) integrates; the state is
compared with flexspine's record at every recorded time.

The touch-down impacts are not re-simulated: an instantaneous plastic impact with the swing
joints' servos holding their rates is no object of MuJoCo's soft constraints. The chained
run starts each pair of phases (stance + the flight after it, joined at lift-off in MuJoCo
itself) from flexspine's state after the impact that begins it.

Run:  python examples/mujoco_stride.py                    (rigid trunk, 3.5 m/s)
      python examples/mujoco_stride.py --speed 3.0 --timestep 2e-5
"""

from __future__ import annotations

import argparse
from typing import Any, Dict, List, Sequence

import mujoco
import numpy as np

import flexspine
from flexspine.export import JOINT_NAMES

#: Toes held in each phase (FL, FR, BL, BR = 0..3).
HELD = {"back_stance": (2, 3), "flight_a": (), "front_stance": (0, 1), "flight_b": ()}
_TOES = ("FL", "FR", "BL", "BR")


def mujoco_model(robot: Any, timestep: float, *, rigid: bool) -> mujoco.MjModel:
    """The exported MJCF with four anchor (mocap) bodies and a connect equality per toe (inactive), and the
    rigid trunk's spine lock.

    Parameters
    ----------
    robot : flexspine.Robot
    timestep : float
        MuJoCo step [s] (RK4).
    rigid : bool
        Lock the spine at 0 with a joint equality.

    Returns
    -------
    mujoco.MjModel
    """
    xml = robot.to_mjcf(ground=False, timestep=timestep)
    sites = "\n".join(f'    <body name="anchor_{t}" mocap="true" pos="0 0 0"><site name="anchor_{t}" size="0.005"/></body>'
                      for t in _TOES)
    xml = xml.replace("<worldbody>", "<worldbody>\n" + sites, 1)
    ref = f'solref="{2 * timestep!r} 1" solimp="0.9999 0.9999 0.001 0.5 2"'
    eq = [f'    <connect name="hold_{t}" site1="toe_{t}" site2="anchor_{t}" active="false" {ref}/>' for t in _TOES]
    if rigid:
        eq.append(f'    <joint name="spine_lock" joint1="{JOINT_NAMES[3]}" polycoef="0 0 0 0 0" {ref}/>')
    xml = xml.replace("</mujoco>", "  <equality>\n" + "\n".join(eq) + "\n  </equality>\n</mujoco>")
    return mujoco.MjModel.from_xml_string(xml)


def run_phases(robot: Any, model: mujoco.MjModel, phases: Sequence[Any], *, spine: str,
               q0: np.ndarray, qd0: np.ndarray) -> Dict[str, Any]:
    """Integrate consecutive continuous phases in MuJoCo from (q0, qd0), the recorded torques open loop.

    Parameters
    ----------
    robot : flexspine.Robot
    model : mujoco.MjModel
        From :func:`mujoco_model`.
    phases : sequence of flexspine.stride.record.PhaseRecord
        Consecutive phases without an impact between them (a stance and the flight after it).
    spine : str
        ``"rigid"``, ``"passive"`` or ``"actuated"`` (only an actuated spine's torque is applied).
    q0, qd0 : ndarray
        (12,) start state.

    Returns
    -------
    dict
        ``q_error``, ``qd_error`` [m, rad; m/s, rad/s] largest deviation from flexspine's record over
        the phases; ``end_q_error``, ``end_qd_error`` at the last recorded time; ``toe_drift`` [m]
        largest distance of a held toe from its anchor; ``com_error`` [m] largest |r_G| deviation.
    """
    d = mujoco.MjData(model)
    d.qpos[:], d.qvel[:] = q0, qd0
    d.time = float(phases[0].t[0])
    dt = float(model.opt.timestep)
    anchors = [int(model.body_mocapid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"anchor_{t}")])
               for t in _TOES]
    toes = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"toe_{t}") for t in _TOES]
    holds = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_EQUALITY, f"hold_{t}") for t in _TOES]
    q_err = qd_err = com_err = drift = 0.0
    end_q = end_qd = 0.0
    for ph in phases:
        held = HELD[ph.name]
        mujoco.mj_kinematics(model, d)
        for k in range(4):
            d.eq_active[holds[k]] = k in held
            if k in held:
                d.mocap_pos[anchors[k]] = d.site_xpos[toes[k]]
        t, tau = np.asarray(ph.t), np.asarray(ph.torques)
        n = int(round((float(t[-1]) - float(t[0])) / dt))
        t_start = float(t[0])
        qs = np.empty((n, 12))
        qds = np.empty((n, 12))
        for i in range(n):
            mid = t_start + (i + 0.5) * dt
            u = np.array([np.interp(mid, t, tau[:, j]) for j in range(9)])
            d.ctrl[1:9] = u[:8]
            d.ctrl[0] = u[8] if spine == "actuated" else 0.0
            mujoco.mj_step(model, d)
            qs[i], qds[i] = d.qpos, d.qvel
            for k in held:
                drift = max(drift, float(np.linalg.norm(d.site_xpos[toes[k]] - d.mocap_pos[anchors[k]])))
        # compare at flexspine's recorded times (each a MuJoCo step: t_rec - t_start is a multiple of dt)
        rec_idx = np.clip(np.round((t - t_start) / dt).astype(int) - 1, 0, n - 1)
        q_err = max(q_err, float(np.max(np.abs(qs[rec_idx] - ph.q))))
        qd_err = max(qd_err, float(np.max(np.abs(qds[rec_idx] - ph.qd))))
        com_err = max(com_err, float(np.max(np.linalg.norm(np.asarray(robot.com(qs[rec_idx]))
                                                          - np.asarray(robot.com(ph.q)), axis=1))))
        end_q = float(np.max(np.abs(qs[-1] - ph.q[-1])))
        end_qd = float(np.max(np.abs(qds[-1] - ph.qd[-1])))
    return {"q_error": q_err, "qd_error": qd_err, "end_q_error": end_q, "end_qd_error": end_qd,
            "toe_drift": drift, "com_error": com_err}


def resimulate(robot: Any, record: Any, *, spine: str, timestep: float = 1e-5) -> List[Dict[str, Any]]:
    """The stride's two stance + flight pairs in MuJoCo, each from flexspine's state after its impact.

    Parameters
    ----------
    robot : flexspine.Robot
    record : flexspine.stride.record.StrideRecord
        The stride (``PeriodicStride.record`` or ``StrideMap.last_record``).
    spine : str
        The stride's spine mode (``record.spine``).
    timestep : float
        MuJoCo's step [s].

    Returns
    -------
    list of dict
        One :func:`run_phases` result per pair (back stance + flight A, front stance + flight B), with
        ``phases`` naming them.
    """
    model = mujoco_model(robot, timestep, rigid=(spine == "rigid"))
    ph = {p.name: p for p in record.phases}
    out = []
    for names in (("back_stance", "flight_a"), ("front_stance", "flight_b")):
        first = ph[names[0]]
        res = run_phases(robot, model, [ph[n] for n in names], spine=spine, q0=first.q[0], qd0=first.qd[0])
        res["phases"] = names
        out.append(res)
    return out


def main(argv: Sequence[str] = ()) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--speed", type=float, default=3.5, help="average speed [m/s] (default 3.5)")
    ap.add_argument("--timestep", type=float, default=1e-5, help="MuJoCo step [s] (default 1e-5)")
    args = ap.parse_args(list(argv) or None)
    robot = flexspine.Robot.bqr3()
    orbit = flexspine.find_periodic_stride(robot, args.speed, spine="rigid")
    print(orbit)
    for res in resimulate(robot, orbit.record, spine=orbit.record.spine, timestep=args.timestep):
        print(f"{' + '.join(res['phases'])}: largest |q - q_flexspine| {res['q_error']:.3g}, |qd - qd_flexspine| "
              f"{res['qd_error']:.3g}, at the end {res['end_q_error']:.3g} / {res['end_qd_error']:.3g}; CoM "
              f"{res['com_error']:.3g} m; held toes within {res['toe_drift']:.3g} m of their anchors")
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main(sys.argv[1:]))
