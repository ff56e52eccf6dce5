"""A periodic stride re-simulated in MuJoCo: an independent check of the stride map, impacts included.

flexspine's stride map (docs/stride.md) integrates four continuous phases (back stance,
flight A, front stance, flight B) with its own RK4 and projection, holds the stance toes
with bilateral constraints, and joins the phases by plastic touch-down impacts. This
example rebuilds the stride in MuJoCo from the exported MJCF (``robot.to_mjcf()``), three ways:

* **Each stance + flight pair** (:func:`resimulate`): from flexspine's state after the impact that
  begins it, the recorded actuator torques of the stride (``PhaseRecord.torques``: the stance
  legs' toe-force-law torques, the swing legs' servo torques, an actuated spine's torque) applied
  open loop at the midpoint of every MuJoCo step, the stance toes held by ``connect``
  equalities between the toe sites and world mocap bodies placed at their touch-down points
  (bilateral welds, switched on and off with the stance), a rigid trunk's spine held by a joint
  equality (the spine spring is the MJCF joint stiffness). MuJoCo's RK4 at a step ``timestep``
  (default 1e-5 s) integrates; the state is compared with flexspine's record at every recorded time.
* **The whole stride** (:func:`resimulate_stride`): from the section state alone, through both
  touch-downs, which MuJoCo finds itself (a toe of the arriving pair reaching the ground, located
  by an Illinois search on the step length). At a touch-down the arriving toes are welded to the
  ground under them with a short time constant (``impact_timeconst``, default 2.5e-7 s, MuJoCo
  stepping at half of it for 40 of them): a nearly plastic impact. The other pair's swing joints
  are held to their path rates through it by joint equalities to reference hinges (MuJoCo's
  ideal servo; flexspine's swing joints keep their rates through an impact). The torques are
  read from the record by cubic splines between the swing law's knots (:class:`Table`).
* **The impact alone**, twice: in MuJoCo from flexspine's state just before it
  (:func:`resimulate_impact`), and as a formula (:func:`impact_from_mujoco`): MuJoCo's mass
  matrix (``mj_fullM``) and toe Jacobians (``mj_jac``) in the plastic impact's linear system,
  solved with numpy.

Run:  python examples/mujoco_stride.py                    (rigid trunk, 3.5 m/s)
      python examples/mujoco_stride.py --speed 3.0 --timestep 2e-5
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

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



# --------------------------------------------------------------------------- a whole stride, impacts included
#: Joints of each pair's legs (docs/model.md order): the swing servos of the other pair at a touch-down.
PAIR_DOFS = {"front": (4, 5, 6, 7), "back": (8, 9, 10, 11)}
#: Toes of each pair (FL, FR, BL, BR = 0..3).
PAIR_TOES = {"front": (0, 1), "back": (2, 3)}
#: Servo window after a touch-down, in servo time constants: the swing joints' rates are held through it.
SERVO_WINDOW = 40.0
#: Default time constant of the welds, lock and servos through a touch-down [s] (MuJoCo steps at half of it).
IMPACT_TIMECONST = 2.5e-7
#: Time after a touch-down at which the state is compared with flexspine's post-impact state [s].
PROBE = 2e-3
#: How long a MuJoCo flight may outlast flexspine's before the run stops without a touch-down [s].
FLIGHT_OVERRUN = 0.05
#: Solver settings of the impact runs (MuJoCo's Newton solver, converged far below the step's error).
SOLVER_TOLERANCE = 1e-12


def stride_model(robot: Any, timestep: float, *, rigid: bool, timeconst: Optional[float] = None) -> mujoco.MjModel:
    """The exported MJCF prepared for a whole stride: toe welds to ground anchors, the rigid spine's lock and
    velocity servos for the eight leg joints (all inactive until switched on).

    Each toe has a ``connect`` equality to a mocap anchor (switched on at its touch-down, the anchor on the
    ground under the toe), critically damped with the time constant ``timeconst`` and impedance 0.9999: a
    nearly plastic impact that brings the toe to rest within a few ``timeconst``. Each leg joint has a
    reference hinge (a body of its own on the world with a 1e6 kg m^2 armature, so the robot cannot move
    it) and a joint equality ``q_j = q_ref`` with stiffness 0 and damping ``1 / timeconst``: switched on, it
    drives the joint's rate to the reference hinge's rate (set to the swing path's rate before every
    step), the ideal servo that holds a swing joint's rate through an impact.

    Parameters
    ----------
    robot : flexspine.Robot
    timestep : float
        Largest MuJoCo step [s] (RK4).
    rigid : bool
        Lock the spine at 0 with a joint equality (time constant ``timeconst``).
    timeconst : float, optional
        Time constant of the welds, the lock and the servos [s]; default ``2 * timestep``, MuJoCo's
        smallest stable one. Must be >= 2 * timestep.

    Returns
    -------
    mujoco.MjModel
        ``qpos[:12]`` the robot's coordinates, ``qpos[12:20]`` the reference hinges of the eight leg joints.
    """
    tc = 2.0 * timestep if timeconst is None else float(timeconst)
    if not tc >= 2.0 * timestep * (1.0 - 1e-12):
        raise ValueError(f"timeconst must be >= 2 * timestep = {2 * timestep:g} s (MuJoCo's stable limit), got {tc!r}")
    xml = robot.to_mjcf(ground=False, timestep=timestep)
    anchors = "\n".join(f'    <body name="anchor_{t}" mocap="true" pos="0 0 0"><site name="anchor_{t}" size="0.005"/>'
                        f'</body>' for t in _TOES)
    refs = "\n".join(f'    <body name="ref_{j}"><joint name="ref_{j}" type="hinge" axis="0 -1 0" armature="1e6"/>'
                     f'<inertial pos="0 0 0" mass="1e-3" diaginertia="1e-6 1e-6 1e-6"/></body>' for j in range(4, 12))
    xml = xml.replace("<worldbody>", "<worldbody>\n" + anchors, 1)
    xml = xml.replace("</worldbody>", refs + "\n  </worldbody>", 1)
    imp = 'solimp="0.9999 0.9999 0.001 0.5 2"'
    ref = f'solref="{tc!r} 1" {imp}'
    eq = [f'    <connect name="hold_{t}" site1="toe_{t}" site2="anchor_{t}" active="false" {ref}/>' for t in _TOES]
    eq += [f'    <joint name="servo_{j}" joint1="{JOINT_NAMES[j]}" joint2="ref_{j}" polycoef="0 1 0 0 0" '
           f'active="false" solref="-1e-9 {-1.0 / tc!r}" {imp}/>' for j in range(4, 12)]
    if rigid:
        eq.append(f'    <joint name="spine_lock" joint1="{JOINT_NAMES[3]}" polycoef="0 0 0 0 0" {ref}/>')
    xml = xml.replace("</mujoco>", "  <equality>\n" + "\n".join(eq) + "\n  </equality>\n</mujoco>")
    model = mujoco.MjModel.from_xml_string(xml)
    model.opt.tolerance = SOLVER_TOLERANCE
    model.opt.iterations = 200
    return model


def _interp(t: np.ndarray, y: np.ndarray, s: float) -> np.ndarray:
    """y at s, linear between samples (t non-decreasing, a repeated time is a jump: the later value from it)."""
    if s <= t[0]:
        return y[0]
    if s >= t[-1]:
        return y[-1]
    i = int(np.searchsorted(t, s, side="right")) - 1
    w = (s - t[i]) / (t[i + 1] - t[i])
    return (1.0 - w) * y[i] + w * y[i + 1]


class Table:
    """A recorded signal as a function of time: a cubic spline (not-a-knot) on each run between repeated
    times (a repeated time is a knot of the swing law, where the signal jumps; the later value holds from
    it), linear on a run of fewer than four samples, held constant outside the record.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Non-decreasing times [s].
    y : ndarray, shape (n, k)
        Samples.
    """

    def __init__(self, t: np.ndarray, y: np.ndarray) -> None:
        from scipy.interpolate import CubicSpline

        self.t, self.y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
        cuts = [0] + [i + 1 for i in np.flatnonzero(np.diff(self.t) <= 0.0)] + [len(self.t)]
        self.starts = np.array([self.t[a] for a in cuts[:-1]])
        self.pieces: List[Any] = []
        for a, b in zip(cuts[:-1], cuts[1:]):
            tt, yy = self.t[a:b], self.y[a:b]
            self.pieces.append(CubicSpline(tt, yy, axis=0) if b - a >= 4 else (tt, yy))

    def __call__(self, s: float) -> np.ndarray:
        """The signal at time ``s`` [s]."""
        if s <= self.t[0]:
            return self.y[0]
        if s >= self.t[-1]:
            return self.y[-1]
        pc = self.pieces[int(np.searchsorted(self.starts, s, side="right")) - 1]
        if isinstance(pc, tuple):
            return _interp(pc[0], pc[1], s)
        return np.asarray(pc(s))


class StrideSim:
    """MuJoCo state of a stride run: the model of :func:`stride_model`, its data and the switches.

    Parameters
    ----------
    robot : flexspine.Robot
    timestep : float
        Largest MuJoCo step [s].
    spine : str
        The stride's spine mode (``record.spine``): a rigid spine is locked, an actuated one gets its
        recorded torque.
    timeconst : float, optional
        Time constant of the welds, lock and servos [s] (:func:`stride_model`).
    impact_timeconst : float, optional
        Their time constant through an impact [s] (<= ``timeconst``; default ``timeconst``): for
        ``SERVO_WINDOW`` of them after a touch-down the welds, lock and servos take it and MuJoCo steps
        at half of it, then ``timeconst`` and ``timestep`` again.
    """

    def __init__(self, robot: Any, timestep: float, *, spine: str, timeconst: Optional[float] = None,
                 impact_timeconst: Optional[float] = None) -> None:
        self.robot, self.dt, self.spine = robot, float(timestep), spine
        self.model = m = stride_model(robot, timestep, rigid=(spine == "rigid"), timeconst=timeconst)
        self.timeconst = 2.0 * timestep if timeconst is None else float(timeconst)
        self.data = mujoco.MjData(m)
        eq = lambda name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, name)  # noqa: E731
        self.toe_site = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"toe_{t}") for t in _TOES]
        self.anchor = [int(m.body_mocapid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"anchor_{t}")])
                       for t in _TOES]
        self.hold_eq = [eq(f"hold_{t}") for t in _TOES]
        self.servo_eq = {j: eq(f"servo_{j}") for j in range(4, 12)}
        self.ref_dof = {j: int(m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"ref_{j}")])
                        for j in range(4, 12)}
        self.ref_qpos = {j: int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"ref_{j}")])
                         for j in range(4, 12)}
        self.servos: Tuple[int, ...] = ()
        self.drift = 0.0
        self.impact_timeconst = self.timeconst if impact_timeconst is None else float(impact_timeconst)
        if not 0.0 < self.impact_timeconst <= self.timeconst:
            raise ValueError(f"impact_timeconst must be in (0, timeconst = {self.timeconst:g}] s, "
                             f"got {impact_timeconst!r}")
        self.in_impact = False
        self._solref = np.array(m.eq_solref)

    # state ---------------------------------------------------------------
    def set_state(self, t: float, q: np.ndarray, qd: np.ndarray) -> None:
        """Start at time ``t`` [s] in the state (q, qd) (12 each)."""
        d = self.data
        d.time = float(t)
        d.qpos[:12], d.qvel[:12] = q, qd
        mujoco.mj_kinematics(self.model, d)

    @property
    def q(self) -> np.ndarray:
        """(12,) configuration."""
        return np.array(self.data.qpos[:12])

    @property
    def qd(self) -> np.ndarray:
        """(12,) velocities."""
        return np.array(self.data.qvel[:12])

    def toe_heights(self) -> np.ndarray:
        """(4,) toe heights [m] in the current state."""
        mujoco.mj_kinematics(self.model, self.data)
        return np.array([self.data.site_xpos[s][2] for s in self.toe_site])

    # switches ------------------------------------------------------------
    def hold(self, toes: Sequence[int]) -> None:
        """Weld ``toes`` (0..3) to the ground points under them (and release the others)."""
        d = self.data
        mujoco.mj_kinematics(self.model, d)
        for k in range(4):
            d.eq_active[self.hold_eq[k]] = k in toes
            if k in toes:
                p = np.array(d.site_xpos[self.toe_site[k]])
                p[2] = 0.0
                d.mocap_pos[self.anchor[k]] = p

    def begin_impact(self, toes: Sequence[int], dofs: Sequence[int]) -> None:
        """A touch-down: weld ``toes``, servo the leg joints ``dofs``, and give the equalities
        ``impact_timeconst`` (MuJoCo's step then at most half of it: :attr:`max_step`)."""
        self.hold(toes)
        self.servo(dofs)
        m, tc = self.model, self.impact_timeconst
        for i in range(m.neq):
            m.eq_solref[i] = (-1e-9, -1.0 / tc) if self._solref[i][0] < 0 else (tc, 1.0)
        self.in_impact = True

    def end_impact(self) -> None:
        """After the impact's window: the servos off, the equalities' own time constant again."""
        self.servo(())
        self.model.eq_solref[:] = self._solref
        self.in_impact = False

    @property
    def max_step(self) -> float:
        """The largest step now [s]: ``timestep``, or half ``impact_timeconst`` in an impact."""
        return 0.5 * self.impact_timeconst if self.in_impact else self.dt

    def servo(self, dofs: Sequence[int]) -> None:
        """Hold the rates of the leg joints ``dofs`` (4..11) to their paths (and release the others)."""
        self.servos = tuple(dofs)
        for j in range(4, 12):
            self.data.eq_active[self.servo_eq[j]] = j in self.servos
            if j in self.servos:
                self.data.qpos[self.ref_qpos[j]] = self.data.qpos[j]

    # stepping ------------------------------------------------------------
    def step(self, h: float, tau: np.ndarray, rates: Optional[np.ndarray] = None) -> None:
        """One RK4 step of ``h`` [s] with the actuator torques ``tau`` (9, ``ACTUATORS`` order) and the servoed
        joints' path rates ``rates`` (12; only the servoed entries are read)."""
        m, d = self.model, self.data
        m.opt.timestep = h
        d.ctrl[1:9] = tau[:8]
        d.ctrl[0] = tau[8] if self.spine == "actuated" else 0.0
        for j in self.servos:
            d.qvel[self.ref_dof[j]] = 0.0 if rates is None else rates[j]
        mujoco.mj_step(m, d)

    def _save(self) -> Tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        d = self.data
        return float(d.time), np.array(d.qpos), np.array(d.qvel), np.array(d.qacc_warmstart)

    def _restore(self, s: Tuple[float, np.ndarray, np.ndarray, np.ndarray]) -> None:
        d = self.data
        d.time, d.qpos[:], d.qvel[:], d.qacc_warmstart[:] = s[0], s[1], s[2], s[3]


def _touchdown_step(sim: StrideSim, h: float, tau: np.ndarray, toes: Sequence[int]) -> Optional[float]:
    """Step ``h``; if a toe of ``toes`` goes below the ground in it, step instead to the instant the first one
    reaches it (Illinois search on the step length, heights to 1e-13 m) and return that step length."""
    saved = sim._save()
    sim.step(h, tau)
    z1 = float(np.min(sim.toe_heights()[list(toes)]))
    if z1 >= 0.0:
        return None
    sim._restore(saved)
    z0 = float(np.min(sim.toe_heights()[list(toes)]))
    a, fa, b, fb = 0.0, z0, h, z1
    side = 0
    s = b
    for _ in range(60):
        s = b - fb * (b - a) / (fb - fa)
        sim._restore(saved)
        sim.step(s, tau)
        fs = float(np.min(sim.toe_heights()[list(toes)]))
        if abs(fs) < 1e-13 or b - a < 1e-15:
            break
        if fs * fb < 0.0:
            a, fa = b, fb
            side = 0
        else:
            fa = fa / 2.0 if side == 1 else fa
            side = 1
        b, fb = s, fs
    return s


def _phase_errors(sim: StrideSim, ph: Any, t0: float, *, held: Sequence[int], x_shift: float = 0.0,
                  duration: Optional[float] = None, arriving: Optional[Sequence[int]] = None,
                  horizon: Optional[float] = None, cubic: bool = True) -> Dict[str, Any]:
    """Drive ``sim`` through one recorded phase on the phase's own clock (MuJoCo time ``t0`` = the record's
    ``ph.t[0]``) and compare with the record at every recorded time.

    ``duration``: a stance's length (lift-off at ``t0 + duration``); ``arriving``: a flight, ended by MuJoCo's
    own touch-down of these toes; ``horizon``: stop at ``t0 + horizon``. Servos switched on (after a
    touch-down) follow the phase's recorded rates for their first ``SERVO_WINDOW`` time constants;
    ``x_shift`` is added to the record's x. The torques are read from the record by :class:`Table`
    (``cubic``) or linearly between samples.
    """
    tr = np.asarray(ph.t) - float(ph.t[0])
    tau_rec = Table(tr, np.asarray(ph.torques)) if cubic else None
    rate_rec = Table(tr, np.asarray(ph.qd))
    q_rec = np.array(ph.q)
    q_rec[:, 0] += x_shift
    qd_rec = np.asarray(ph.qd)
    window = SERVO_WINDOW * sim.impact_timeconst
    end = duration if duration is not None else (horizon if horizon is not None else math.inf)
    q_err = np.zeros(len(tr))
    qd_err = np.zeros(len(tr))
    n_cmp = 0
    local = sim.data.time - t0
    touchdown = None
    k = 1
    while True:
        # the next target: the next recorded time, or (a flight past its record) one step
        target = tr[k] if k < len(tr) else local + sim.dt
        target = min(target, end)
        while local < target - 1e-14:
            if sim.in_impact and local >= window - 1e-14:
                sim.end_impact()
            sub = min(target, window) if sim.in_impact else target
            n = math.ceil((sub - local) / sim.max_step - 1e-9)
            h = (sub - local) / max(n, 1)
            mid = local + 0.5 * h
            tau = tau_rec(mid) if tau_rec is not None else _interp(tr, np.asarray(ph.torques), mid)
            rates = rate_rec(mid) if sim.servos else None
            if arriving is not None and not sim.in_impact:
                s = _touchdown_step(sim, h, tau, arriving)
                if s is not None:
                    touchdown = sim.data.time
                    break
            else:
                sim.step(h, tau, rates)
            local = sim.data.time - t0
            if not sim.in_impact and held:
                mujoco.mj_kinematics(sim.model, sim.data)
                for j in held:
                    sim.drift = max(sim.drift, float(np.linalg.norm(sim.data.site_xpos[sim.toe_site[j]]
                                                                     - sim.data.mocap_pos[sim.anchor[j]])))
        if touchdown is not None:
            break
        if k < len(tr) and abs(local - tr[k]) < 1e-12:
            q_err[k] = float(np.max(np.abs(sim.q - q_rec[k])))
            qd_err[k] = float(np.max(np.abs(sim.qd - qd_rec[k])))
            n_cmp = k + 1
            k += 1
            while k < len(tr) and tr[k] <= tr[k - 1]:     # a repeated time (a knot)
                q_err[k], qd_err[k] = q_err[k - 1], qd_err[k - 1]
                n_cmp = k + 1
                k += 1
        if local >= end - 1e-14:
            break
        if arriving is None and k >= len(tr):
            break
        if k >= len(tr) and local > tr[-1] + FLIGHT_OVERRUN:    # no touch-down: the caller says so
            break
    return {"q_error": q_err[:n_cmp], "qd_error": qd_err[:n_cmp], "t": tr[:n_cmp], "touchdown": touchdown}


def following_stride(robot: Any, orbit: Any) -> Any:
    """The stride map's next stride from a stride's end (its back stance continues the stride past the back
    touch-down), for a :class:`flexspine.stride.PeriodicStride`."""
    from flexspine.stride import stride_map

    z = orbit.record.z_end
    if orbit.record.spine == "rigid":      # the lock's round-off (1e-16 rad/s) is no bent state
        z = dataclasses.replace(z, phi_S=0.0, dphi_S=0.0)
    return stride_map(robot, z, orbit.params, **orbit.map_options)[1]


def _probe(res: Dict[str, Any], probe: float) -> Tuple[float, float]:
    k = min(int(np.searchsorted(res["t"], probe - 1e-12)), len(res["t"]) - 1)
    return float(res["q_error"][k]), float(res["qd_error"][k])


def resimulate_impact(robot: Any, record: Any, following: Any, pair: str, *, timestep: float = 1e-5,
                      timeconst: Optional[float] = None, impact_timeconst: Optional[float] = IMPACT_TIMECONST,
                      probe: float = PROBE) -> Dict[str, Any]:
    """One touch-down impact in MuJoCo from flexspine's state just before it.

    From the impact's (q, qd-) at its time the arriving toes are welded to the ground under them and the
    other pair's swing joints servoed (:class:`StrideSim`), and MuJoCo runs the phase after the impact (the
    front stance, or for the back touch-down the back stance of ``following``) with its recorded torques.

    Parameters
    ----------
    robot : flexspine.Robot
    record : flexspine.stride.record.StrideRecord
    following : flexspine.stride.record.StrideRecord
        The next stride (:func:`following_stride`).
    pair : str
        ``"front"`` or ``"back"``.
    timestep, timeconst, impact_timeconst : float
        MuJoCo's step, the welds' time constant (default 2 steps) and their time constant through an
        impact (default ``IMPACT_TIMECONST``; None: ``timeconst``) [s] (:class:`StrideSim`).
    probe : float
        Time after the impact [s] at which the state is compared (the recorded time nearest at or after it).

    Returns
    -------
    dict
        ``q_error``, ``qd_error``: largest |q - q_flexspine|, |qd - qd_flexspine| at ``probe``; ``qd_scale``:
        largest |qd+| of flexspine's impact; ``q_errors``, ``qd_errors``, ``t``: at every recorded time.
    """
    imp = {i.pair: i for i in record.impacts}[pair]
    if pair == "front":
        ph, shift = {p.name: p for p in record.phases}["front_stance"], 0.0
    else:
        ph = following.phases[0]
        shift = float(imp.q[0] - ph.q[0, 0])
    sim = StrideSim(robot, timestep, spine=record.spine, timeconst=timeconst, impact_timeconst=impact_timeconst)
    sim.set_state(imp.t, imp.q, imp.qd_minus)
    sim.begin_impact(PAIR_TOES[pair], PAIR_DOFS["back" if pair == "front" else "front"])
    res = _phase_errors(sim, ph, float(imp.t), held=PAIR_TOES[pair], x_shift=shift, horizon=probe * 1.5)
    qe, qde = _probe(res, probe)
    return {"q_error": qe, "qd_error": qde, "qd_scale": float(np.max(np.abs(imp.qd_plus))),
            "q_errors": res["q_error"], "qd_errors": res["qd_error"], "t": res["t"], "toe_drift": sim.drift}


def resimulate_stride(robot: Any, record: Any, following: Any, *, timestep: float = 1e-5,
                      timeconst: Optional[float] = None, impact_timeconst: Optional[float] = IMPACT_TIMECONST,
                      probe: float = PROBE) -> Dict[str, Any]:
    """A whole stride in MuJoCo, impacts included, from the section state alone.

    The stride's recorded torques drive MuJoCo open loop on each phase's clock; the stances last the
    record's durations from MuJoCo's own touch-downs; a flight ends when MuJoCo's toe of the arriving pair
    reaches the ground (located to 1e-13 m), where that pair is welded to the ground (a nearly plastic
    impact, :func:`stride_model`) and the other pair's swing joints are servoed to their path rates through
    the impact. After the back touch-down the run continues into the next stride's back stance
    (``following``) for ``1.5 probe``.

    Parameters
    ----------
    robot : flexspine.Robot
    record : flexspine.stride.record.StrideRecord
    following : flexspine.stride.record.StrideRecord
        The next stride (:func:`following_stride`).
    timestep, timeconst, impact_timeconst : float
        MuJoCo's step, the welds' time constant (default 2 steps) and their time constant through an
        impact (default ``IMPACT_TIMECONST``; None: ``timeconst``) [s] (:class:`StrideSim`).
    probe : float
        Time after a touch-down [s] at which the state is compared with flexspine's post-impact one.

    Returns
    -------
    dict
        ``phases``: per phase (and ``"next_back_stance"``), the largest |q - q_flexspine| and |qd - qd_flexspine|
        on the phase's clock; ``touchdown``: per pair, MuJoCo's touch-down time minus flexspine's [s] and the
        state error there against flexspine's pre-impact state; ``post_impact``: per pair, the error ``probe``
        after the touch-down (``q``, ``qd``) and flexspine's largest |qd+| (``qd_scale``); ``end``: the same
        for the end of the stride (the back touch-down, against the stride map's next section state and its
        continuation); ``toe_drift`` [m]: largest distance of a held toe from its anchor after the impacts'
        servo windows.
    """
    ph = {p.name: p for p in record.phases}
    imp = {i.pair: i for i in record.impacts}
    st = {s.pair: s for s in record.stances}
    sim = StrideSim(robot, timestep, spine=record.spine, timeconst=timeconst, impact_timeconst=impact_timeconst)
    b0 = ph["back_stance"]
    sim.set_state(float(b0.t[0]), b0.q[0], b0.qd[0])
    phases: Dict[str, Tuple[float, float]] = {}
    touch: Dict[str, Dict[str, float]] = {}
    post: Dict[str, Dict[str, float]] = {}

    def note(name: str, res: Dict[str, Any]) -> None:
        phases[name] = (float(np.max(res["q_error"], initial=0.0)), float(np.max(res["qd_error"], initial=0.0)))

    def touchdown(pair: str, res: Dict[str, Any]) -> float:
        if res["touchdown"] is None:
            raise RuntimeError(f"MuJoCo's {pair} toes did not reach the ground within {FLIGHT_OVERRUN:g} s of "
                               f"flexspine's touch-down")
        i = imp[pair]
        touch[pair] = {"dt": float(res["touchdown"] - i.t), "q": float(np.max(np.abs(sim.q - i.q))),
                       "qd": float(np.max(np.abs(sim.qd - i.qd_minus)))}
        return float(res["touchdown"])

    sim.hold(PAIR_TOES["back"])
    note("back_stance", _phase_errors(sim, b0, 0.0, held=PAIR_TOES["back"],
                                      duration=st["back"].t_liftoff - st["back"].t_touchdown))
    sim.hold(())
    res = _phase_errors(sim, ph["flight_a"], float(sim.data.time), held=(), arriving=PAIR_TOES["front"])
    note("flight_a", res)
    t_f = touchdown("front", res)
    sim.begin_impact(PAIR_TOES["front"], PAIR_DOFS["back"])
    res = _phase_errors(sim, ph["front_stance"], t_f, held=PAIR_TOES["front"],
                        duration=st["front"].t_liftoff - st["front"].t_touchdown)
    note("front_stance", res)
    qe, qde = _probe(res, probe)
    post["front"] = {"q": qe, "qd": qde, "qd_scale": float(np.max(np.abs(imp["front"].qd_plus)))}
    sim.hold(())
    res = _phase_errors(sim, ph["flight_b"], float(sim.data.time), held=(), arriving=PAIR_TOES["back"])
    note("flight_b", res)
    t_b = touchdown("back", res)
    sim.begin_impact(PAIR_TOES["back"], PAIR_DOFS["front"])
    nxt = following.phases[0]
    res = _phase_errors(sim, nxt, t_b, held=PAIR_TOES["back"], x_shift=float(imp["back"].q[0] - nxt.q[0, 0]),
                        horizon=1.5 * probe)
    note("next_back_stance", res)
    qe, qde = _probe(res, probe)
    post["back"] = {"q": qe, "qd": qde, "qd_scale": float(np.max(np.abs(imp["back"].qd_plus)))}
    return {"phases": phases, "touchdown": touch, "post_impact": post, "end": post["back"], "toe_drift": sim.drift}


def impact_from_mujoco(robot: Any, impact: Any, *, spine: str, servos: bool = True) -> Dict[str, np.ndarray]:
    """The plastic impact from MuJoCo's mass matrix and toe Jacobians, solved with numpy.

    At the impact's configuration, with MuJoCo's ``M = mj_fullM`` and the arriving toes' ``J = mj_jac``
    (x and vertical rows), the swing joints of the other pair (their rates held) and the spine lock (not a
    passive spine) as rows ``A`` with targets ``b``:

        [M  -A^T] [qd+   ]   [M qd-]
        [A    0 ] [Lambda] = [b    ],   b = (0 for the toes, qd-_j for a held joint)

    Parameters
    ----------
    robot : flexspine.Robot
    impact : flexspine.stride.record.ImpactRecord
    spine : str
        The stride's spine mode.
    servos : bool
        Hold the other pair's swing joints (flexspine's impact does); False drops their rows.

    Returns
    -------
    dict
        ``qd_plus`` (12,), ``toe_impulse`` (2,) the ground's impulse on the pair [N s], ``multipliers``.
    """
    m = mujoco.MjModel.from_xml_string(robot.to_mjcf(ground=False))
    d = mujoco.MjData(m)
    d.qpos[:] = impact.q
    mujoco.mj_forward(m, d)
    nv = m.nv
    M = np.zeros((nv, nv))
    try:
        mujoco.mj_fullM(m, d, M)              # MuJoCo >= 3.5
    except TypeError:
        mujoco.mj_fullM(m, M, d.qM)           # older MuJoCo
    rows: List[np.ndarray] = []
    for k in PAIR_TOES[impact.pair]:
        site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"toe_{_TOES[k]}")
        jacp, jacr = np.zeros((3, nv)), np.zeros((3, nv))
        mujoco.mj_jac(m, d, jacp, jacr, d.site_xpos[site], m.site_bodyid[site])
        rows += [jacp[0], jacp[2]]
    held = (list(PAIR_DOFS["back" if impact.pair == "front" else "front"]) if servos else []) \
        + ([] if spine == "passive" else [3])
    for j in held:
        e = np.zeros(nv)
        e[j] = 1.0
        rows.append(e)
    A = np.vstack(rows)
    qdm = np.asarray(impact.qd_minus, dtype=float)
    b = np.concatenate([np.zeros(2 * len(PAIR_TOES[impact.pair])), qdm[held]])
    r = A.shape[0]
    K = np.block([[M, -A.T], [A, np.zeros((r, r))]])
    sol = np.linalg.solve(K, np.concatenate([M @ qdm, b]))
    lam = sol[nv:]
    return {"qd_plus": sol[:nv], "toe_impulse": lam[0:2] + lam[2:4], "multipliers": lam}


def main(argv: Sequence[str] = ()) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--speed", type=float, default=3.5, help="average speed [m/s] (default 3.5)")
    ap.add_argument("--timestep", type=float, default=1e-5, help="MuJoCo step [s] (default 1e-5)")
    args = ap.parse_args(list(argv) or None)
    robot = flexspine.Robot.bqr3()
    orbit = flexspine.find_periodic_stride(robot, args.speed, spine="rigid")
    record = orbit.record
    print(orbit)
    print("\nEach stance + flight from flexspine's post-impact state (recorded torques, linear):")
    for res in resimulate(robot, record, spine=record.spine, timestep=args.timestep):
        print(f"  {' + '.join(res['phases'])}: largest |q - q_flexspine| {res['q_error']:.3g}, |qd - qd_flexspine| "
              f"{res['qd_error']:.3g}, at the end {res['end_q_error']:.3g} / {res['end_qd_error']:.3g}; CoM "
              f"{res['com_error']:.3g} m; held toes within {res['toe_drift']:.3g} m of their anchors")
    print("\nThe plastic impact from MuJoCo's M (mj_fullM) and toe Jacobians (mj_jac), numpy solve:")
    for imp in record.impacts:
        kkt = impact_from_mujoco(robot, imp, spine=record.spine)
        print(f"  {imp.pair}: |qd+ - qd+_flexspine| {np.max(np.abs(kkt['qd_plus'] - imp.qd_plus)):.2g}, toe impulse "
              f"{np.max(np.abs(kkt['toe_impulse'] - imp.toe_impulse)):.2g} N s from flexspine's "
              f"{np.array2string(imp.toe_impulse, precision=4)}")
    following = following_stride(robot, orbit)
    print(f"\nEach impact in MuJoCo from flexspine's pre-impact state (step {args.timestep:g} s), the state "
          f"{PROBE * 1e3:g} ms later:")
    for tc in (1e-5, 1e-6, IMPACT_TIMECONST):
        alone = [resimulate_impact(robot, record, following, pair, timestep=args.timestep, impact_timeconst=tc)
                 for pair in ("front", "back")]
        print(f"  weld time constant {tc:g} s: " + "; ".join(
            f"{p} |q - q_flexspine| {r['q_error']:.2g}, |qd - qd_flexspine| {r['qd_error']:.2g} "
            f"(of |qd+| {r['qd_scale']:.3g})" for p, r in zip(("front", "back"), alone)))
    print(f"\nThe whole stride in MuJoCo from the section state (step {args.timestep:g} s):")
    for weld in (None, 1e-6, IMPACT_TIMECONST):
        run = resimulate_stride(robot, record, following, timestep=args.timestep, impact_timeconst=weld)
        td, end = run["touchdown"], run["end"]
        label = f"{2 * args.timestep:g} s (2 steps)" if weld is None else f"{weld:g} s"
        print(f"  weld time constant {label}: touch-downs {td['front']['dt']:+.2g} / {td['back']['dt']:+.2g} s "
              f"from flexspine's; after the front impact |qd - qd_flexspine| {run['post_impact']['front']['qd']:.2g}; "
              f"end of stride (the next section state, {PROBE * 1e3:g} ms on) |q - q_flexspine| {end['q']:.2g}, "
              f"|qd - qd_flexspine| {end['qd']:.2g} (of |qd+| {end['qd_scale']:.3g}); held toes within "
              f"{run['toe_drift']:.2g} m")
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main(sys.argv[1:]))
