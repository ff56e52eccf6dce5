"""MuJoCo peer: the 12-DOF planar quadruped of docs/model.md as an MJCF model (benchmark only).

Mapping from docs/model.md's plane to MuJoCo's world
-----------------------------------------------
MuJoCo's gravity points along -z, so the model lives in MuJoCo's x-z plane:

* our x (forward)  -> MuJoCo x;  our y (up) -> MuJoCo z;  gravity (0, 0, -g).
* our counter-clockwise angle (x towards y) is a rotation that turns MuJoCo x towards
  +z, i.e. a rotation about **-y** (R_y(theta) maps x to (cos, 0, -sin)). Every hinge
  therefore has ``axis="0 -1 0"`` and MuJoCo's hinge angle equals ours, sign included.
* the base (x_hB, y_hB, phi_B) is three joints of the rear-trunk body, in that order:
  slide ``axis="1 0 0"``, slide ``axis="0 0 1"``, hinge ``axis="0 -1 0"``. The slides
  sit at the body origin H_B, so qpos[0:3] = (x_hB, y_hB, phi_B) and MuJoCo's qpos, qvel
  and generalised forces are in our coordinate order (docs/model.md section 2) with no
  sign change. Hence ``qM`` (``mj_fullM``) is our M and ``qfrc_bias`` is our C + G
  without the spring.

The spine spring is a joint ``stiffness`` (spring reference 0) on the spine hinge, so it
appears in ``qfrc_passive = -k_s phi_S`` (not in ``qfrc_bias``). A joint's rotor inertia
(the optional ``armature_*`` keys of the parameter set) is its ``armature``. No damping,
friction loss, joint limits, geoms or contacts; integrator RK4; contact and constraint
stages disabled.

Bodies are rods along their local x axis: mass m, centre of mass at (c, 0, 0),
``diaginertia="J J J"`` (only the inertia about the hinge axis acts in planar motion).
"""

from __future__ import annotations

from typing import Mapping

import mujoco
import numpy as np

from . import ARMATURE_NAMES, PARAM_NAMES

NQ = 12


def _inertial(m: float, c: float, J: float) -> str:
    return (f'<inertial pos="{c!r} 0 0" mass="{m!r}" diaginertia="{J!r} {J!r} {J!r}"/>')


def mjcf(params: Mapping[str, float], timestep: float = 1e-4) -> str:
    """The MJCF text of the model (see the module docstring for the mapping)."""
    p = {k: float(params[k]) for k in PARAM_NAMES}
    arm = {k[len("armature_"):]: float(params.get(k, 0.0)) for k in ARMATURE_NAMES}

    def a(joint: str) -> str:
        return f' armature="{arm[joint]!r}"' if arm[joint] else ""

    def leg(side: str, hip_x: float, indent: str) -> str:
        return (
            f'{indent}<body name="thigh_{side}" pos="{hip_x!r} 0 0">\n'
            f'{indent}  <joint name="a_h{side}" type="hinge" axis="0 -1 0"{a("a_h" + side)}/>\n'
            f'{indent}  {_inertial(p["m1"], p["c1"], p["J1"])}\n'
            f'{indent}  <body name="shank_{side}" pos="{p["l1"]!r} 0 0">\n'
            f'{indent}    <joint name="a_k{side}" type="hinge" axis="0 -1 0"{a("a_k" + side)}/>\n'
            f'{indent}    {_inertial(p["m2"], p["c2"], p["J2"])}\n'
            f'{indent}    <site name="toe_{side}" pos="{p["l2"]!r} 0 0"/>\n'
            f'{indent}  </body>\n'
            f'{indent}</body>\n'
        )

    return f"""<mujoco model="flexspine_bqr3_planar">
  <compiler angle="radian" autolimits="false" inertiafromgeom="false" balanceinertia="false"/>
  <option timestep="{timestep!r}" integrator="RK4" gravity="0 0 {-p['g']!r}">
    <flag contact="disable" constraint="disable" frictionloss="disable" limit="disable"
          equality="disable" actuation="disable"/>
  </option>
  <worldbody>
    <body name="bB" pos="0 0 0">
      <joint name="x_hB" type="slide" axis="1 0 0"/>
      <joint name="y_hB" type="slide" axis="0 0 1"/>
      <joint name="phi_B" type="hinge" axis="0 -1 0"/>
      {_inertial(p["m_bB"], p["c_bB"], p["J_bB"])}
      <body name="bF" pos="{p['l_bB']!r} 0 0">
        <joint name="phi_S" type="hinge" axis="0 -1 0" stiffness="{p['k_s']!r}" springref="0"{a("phi_S")}/>
        {_inertial(p["m_bF"], p["c_bF"], p["J_bF"])}
{leg("FL", p["l_bF"], "        ")}{leg("FR", p["l_bF"], "        ")}      </body>
{leg("BL", 0.0, "      ")}{leg("BR", 0.0, "      ")}    </body>
  </worldbody>
</mujoco>
"""


def build(params: Mapping[str, float], timestep: float = 1e-4) -> mujoco.MjModel:
    """Compile the MJCF model; asserts that MuJoCo's dof order is ours."""
    model = mujoco.MjModel.from_xml_string(mjcf(params, timestep))
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(model.njnt)]
    expected = ["x_hB", "y_hB", "phi_B", "phi_S", "a_hFL", "a_kFL", "a_hFR", "a_kFR",
                "a_hBL", "a_kBL", "a_hBR", "a_kBR"]
    if names != expected or model.nq != NQ or model.nv != NQ:
        raise AssertionError(f"unexpected MuJoCo joint order {names}")
    if list(model.jnt_qposadr) != list(range(NQ)) or list(model.jnt_dofadr) != list(range(NQ)):
        raise AssertionError("MuJoCo qpos/dof addresses are not 0..11")
    return model


def set_state(model: mujoco.MjModel, data: mujoco.MjData, q, qd) -> None:
    """Set qpos = q, qvel = qd (our coordinates, no mapping needed) and run mj_forward."""
    data.qpos[:] = np.asarray(q, dtype=float)
    data.qvel[:] = np.asarray(qd, dtype=float)
    data.qacc[:] = 0.0
    mujoco.mj_forward(model, data)


def mass_matrix(model: mujoco.MjModel, data: mujoco.MjData, q) -> np.ndarray:
    """Dense M(q) from ``mj_fullM`` (our coordinates)."""
    set_state(model, data, q, np.zeros(NQ))
    M = np.zeros((NQ, NQ))
    mujoco.mj_fullM(model, data, M)
    return M


def bias(model: mujoco.MjModel, data: mujoco.MjData, q, qd) -> np.ndarray:
    """``qfrc_bias`` = C(q, qd) + G(q) without the spring."""
    set_state(model, data, q, qd)
    return data.qfrc_bias.copy()


def passive(model: mujoco.MjModel, data: mujoco.MjData, q, qd) -> np.ndarray:
    """``qfrc_passive`` = -k_s phi_S e_3 (spine spring)."""
    set_state(model, data, q, qd)
    return data.qfrc_passive.copy()


def full_physics_state(model: mujoco.MjModel, Q: np.ndarray, QD: np.ndarray) -> np.ndarray:
    """Rows of ``mjSTATE_FULLPHYSICS`` for initial states (N, 12), (N, 12), for ``rollout``."""
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    data = mujoco.MjData(model)
    out = np.zeros((Q.shape[0], mujoco.mj_stateSize(model, spec)))
    for i in range(Q.shape[0]):
        mujoco.mj_resetData(model, data)
        data.qpos[:] = Q[i]
        data.qvel[:] = QD[i]
        mujoco.mj_getState(model, data, out[i], spec)
    return out


def state_qpos_qvel(model: mujoco.MjModel, state: np.ndarray) -> tuple:
    """Split ``mjSTATE_FULLPHYSICS`` rows (..., nstate) into qpos, qvel (..., 12) each.

    FULLPHYSICS = TIME (1) | QPOS (nq) | QVEL (nv) | ACT | ...
    """
    return state[..., 1:1 + model.nq], state[..., 1 + model.nq:1 + model.nq + model.nv]
