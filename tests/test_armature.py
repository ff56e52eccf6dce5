"""Rotor inertia (MuJoCo's ``armature``): the motors' reflected rotor inertia on M's diagonal.

A joint k with reflected rotor inertia a_k = N_k^2 J_rotor,k (``Motor.rotor_inertia``)
adds a_k to M_kk, a_k qdd_k to inverse dynamics and a_k qd_k^2 / 2 to T
(docs/limits.md, "Rotor inertia"). Checked against references flexspine did not write:

* SymPy (tests/reference/sympy_model.py): Lagrange's equations with the rotors' kinetic
  energy in L; M, C, G, T, inverse and forward dynamics, the plastic impact.
* MuJoCo: ``dof_armature`` in the hand-built reference MJCF (tests/reference/
  mujoco_model.py) and in flexspine's own export: ``mj_fullM`` (qM), ``mj_inverse``
  (qfrc_inverse) and ``mj_forward`` (qacc).
* Conservation: a free flight keeps its energy (the integrator's book closes).

Tolerance: per state ||a - b|| / ||b|| <= RTOL = 1e-12 (the same quantity by different
algorithms in double precision differs by ~1e-16 to 1e-14: measured 1e-16 for M, 5e-16
for inverse dynamics, 6e-15 for forward dynamics; the rotors change M by ~1e-2
relative, so a missing or misplaced a_k fails by ten orders of magnitude). The impact
(a second solve with the constraint rows): 1e-10. Rotors: the nine joints get different values (0.011 .. 0.091 kg m^2) so that a
value on the wrong joint is seen; the Cheetah 3 values once more.
"""

import math

import mujoco
import numpy as np
import pytest

from flexspine import Robot
from flexspine.constraints import JointLock, ToeContact
from flexspine.limits import JOINT_NAMES, LimitsError, cheetah3_rotor_inertias
from reference import ARMATURE_NAMES, make_params, random_states
from reference import mujoco_model as mjm
from reference import sympy_model as sym

RTOL = 1e-12
N_STATES = 25

#: Distinct rotor inertias per joint [kg m^2].
ROTORS = {name: 0.011 + 0.01 * k for k, name in enumerate(JOINT_NAMES)}


def _with_rotors(robot, values):
    return robot.replace(limits=robot.limits.with_rotor_inertia(values))


ROBOTS = {
    "distinct": _with_rotors(Robot.bqr3(k_s=120.0), ROTORS),
    "cheetah3": _with_rotors(Robot.bqr3(k_s=120.0), cheetah3_rotor_inertias()),
}


def _params(robot):
    """The reference parameter set of ``robot``, rotors included."""
    p = make_params(robot.to_dict())
    p.update({key: float(a) for key, a in zip(ARMATURE_NAMES, robot.armature[3:])})
    return p


def rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


def _b(u):
    return np.concatenate([np.zeros(4), u])


@pytest.fixture(scope="module")
def states():
    return random_states(N_STATES, seed=77)


@pytest.fixture(scope="module", params=sorted(ROBOTS))
def robot(request):
    return ROBOTS[request.param]


def test_the_rotors_are_the_motors_and_enter_equality(robot):
    assert robot.armature[:3].tolist() == [0.0, 0.0, 0.0]
    assert robot.armature[3:].tolist() == robot.limits.rotor_inertia.tolist()
    assert robot._model.armature == robot.armature[3:].tolist()
    assert robot != robot.replace(limits=None) and robot.replace(limits=None) == Robot.bqr3(k_s=120.0)
    assert Robot.from_toml(robot.to_toml()) == robot
    assert Robot.from_toml(robot.to_toml()).limits == robot.limits
    assert Robot.bqr3().armature.tolist() == [0.0] * 12        # the default keeps the paper's model


# --------------------------------------------------------------------------- SymPy
def test_mass_matrix_bias_and_energy_match_sympy_with_rotors(robot, states):
    p = _params(robot)
    Q, QD, _, _, _ = states
    worst = {"M": 0.0, "C": 0.0, "G": 0.0, "T": 0.0, "dM": 0.0}
    for q, qd in zip(Q, QD):
        M = sym.mass_matrix(p, q)
        worst["M"] = max(worst["M"], rel(robot.mass_matrix(q), M))
        worst["C"] = max(worst["C"], rel(robot.coriolis(q, qd), sym.coriolis(p, q, qd)))
        worst["G"] = max(worst["G"], rel(robot.gravity(q), sym.gravity(p, q)))
        T, _ = sym.energy(p, q, qd)
        worst["T"] = max(worst["T"], abs(robot.energy(q, qd)[0] - T) / T)
        # the rotors are the whole difference from the model without them
        plain = robot.replace(limits=None)
        worst["dM"] = max(worst["dM"], rel(robot.mass_matrix(q) - plain.mass_matrix(q), np.diag(robot.armature)))
    assert max(worst.values()) <= RTOL, worst


def test_inverse_and_forward_dynamics_match_sympy_with_rotors(robot, states):
    p = _params(robot)
    Q, QD, QDD, U, F = states
    worst_id, worst_fd = 0.0, 0.0
    for q, qd, qdd, u, f in zip(Q, QD, QDD, U, F):
        M, h = sym.mass_matrix(p, q), sym.coriolis(p, q, qd) + sym.gravity(p, q)
        Jf = np.einsum("ikj,ik->j", sym.toe_jacobians(p, q), f)
        worst_id = max(worst_id, rel(robot.inverse_dynamics(q, qd, qdd, f), M @ qdd + h - Jf))
        worst_fd = max(worst_fd, rel(robot.forward_dynamics(q, qd, u, f), np.linalg.solve(M, _b(u) + Jf - h)))
    assert worst_id <= RTOL and worst_fd <= RTOL, (worst_id, worst_fd)


def test_inverse_dynamics_derivatives_hold_the_rotors(robot, states):
    # dtau/dqdd is M with the rotors; dtau/dq, dtau/dqd are those of the plain model (a qdd is
    # constant in q and qd); forward-dynamics derivatives against central differences
    Q, QD, QDD, U, _ = states
    plain = robot.replace(limits=None)
    for q, qd, qdd, u in list(zip(Q, QD, QDD, U))[:5]:
        dq, dqd, dqdd = robot.inverse_dynamics_derivatives(q, qd, qdd)
        pq, pqd, _ = plain.inverse_dynamics_derivatives(q, qd, qdd)
        assert np.array_equal(dqdd, robot.mass_matrix(q))
        assert rel(dq, pq) <= RTOL and rel(dqd, pqd) <= RTOL
        fq, fqd, fu = robot.forward_dynamics_derivatives(q, qd, u)
        h = 1e-6
        num_u = np.column_stack([(robot.forward_dynamics(q, qd, u + h * e) - robot.forward_dynamics(q, qd, u - h * e))
                                 / (2 * h) for e in np.eye(8)])
        num_q = np.column_stack([(robot.forward_dynamics(q + h * e, qd, u) - robot.forward_dynamics(q - h * e, qd, u))
                                 / (2 * h) for e in np.eye(12)])
        assert rel(fu, num_u) <= 1e-7 and rel(fq, num_q) <= 1e-6


def test_parameter_derivatives_with_rotors_match_central_differences(robot, states):
    # the rotor inertias are not among the 18 parameters: d qdd / d p of the robot with rotors
    # against central differences of robot.replace(p = p +- h), which keeps the rotors
    from reference import PARAM_NAMES

    Q, QD, _, U, _ = states
    q, qd, u = Q[0], QD[0], U[0]
    d = robot.forward_dynamics_parameter_derivatives(q, qd, u)
    for k, name in enumerate(PARAM_NAMES):
        x = getattr(robot, name)
        h = 1e-6 * max(abs(x), 1e-2)
        up, down = robot.replace(**{name: x + h}), robot.replace(**{name: x - h})
        assert up.armature.tolist() == robot.armature.tolist()
        num = (up.forward_dynamics(q, qd, u) - down.forward_dynamics(q, qd, u)) / (2 * h)
        assert np.linalg.norm(d[:, k] - num) <= 1e-6 * max(np.linalg.norm(num), 1.0), name


def test_impact_matches_the_sympy_mass_matrix(robot, states):
    # plastic impact onto two held toes and a locked knee: qd+ = qd- - M^-1 A^T (A M^-1 A^T)^-1 A qd-
    p = _params(robot)
    Q, QD, _, _, _ = states
    for q, qd in list(zip(Q, QD))[:8]:
        toes = robot.toe_positions(q)
        cons = [ToeContact("BL", point=tuple(toes[2])), ToeContact("BR", point=tuple(toes[3])),
                JointLock("a_kFL", angle=float(q[5]))]
        plus = robot.impact(q, qd, cons)
        M = sym.mass_matrix(p, q)
        J = sym.toe_jacobians(p, q)
        A = np.vstack([J[2], J[3], np.eye(12)[5]])
        Mi_At = np.linalg.solve(M, A.T)
        want = qd - Mi_At @ np.linalg.solve(A @ Mi_At, A @ qd)
        assert rel(plus, want) <= 1e-10
        assert sym.energy(p, q, plus)[0] <= sym.energy(p, q, qd)[0]


def test_constrained_dynamics_matches_the_sympy_kkt_system(robot, states):
    # M qdd + C + G = B u + A^T mu, A qdd = -Adot qd (toes BL, BR held, the front-left knee locked)
    p = _params(robot)
    Q, QD, _, U, _ = states
    worst = 0.0
    for q, qd, u in list(zip(Q, QD, U))[:8]:
        toes = robot.toe_positions(q)
        cons = [ToeContact("BL", point=tuple(toes[2])), ToeContact("BR", point=tuple(toes[3])),
                JointLock("a_kFL", angle=float(q[5]))]
        qd = robot.impact(q, qd, cons)                          # rates on the constraints
        qdd, mu = robot.constrained_dynamics(q, qd, u, cons)
        M, h = sym.mass_matrix(p, q), sym.coriolis(p, q, qd) + sym.gravity(p, q)
        J, jd = sym.toe_jacobians(p, q), sym.toe_jdot_qd(p, q, qd)
        A = np.vstack([J[2], J[3], np.eye(12)[5]])
        kkt = np.block([[M, -A.T], [A, np.zeros((5, 5))]])
        rhs = np.concatenate([_b(u) - h, -np.concatenate([jd[2], jd[3], [0.0]])])
        want = np.linalg.solve(kkt, rhs)
        worst = max(worst, rel(np.concatenate([qdd, mu]), want))
    assert worst <= 1e-10, worst


def test_a_driven_run_with_rotors_closes_its_energy_book():
    # E(t) - E(0) = int u . qd_legs dt (Simpson's rule on the 1e-4 s record: 1e-9 relative); without
    # the rotors' energy in T (the rotors carry up to a third of it here) the balance is off by 1e-1
    robot = ROBOTS["cheetah3"]
    q0 = np.array([0, .5, 0, 0, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8])
    qd0 = np.array([0.5, 0.2, 0.3, -1.0, 2.0, -3.0, 1.0, 2.0, -2.0, 3.0, 2.0, -1.0])
    u = np.array([30.0, -20.0, 25.0, -10.0, 40.0, 15.0, -30.0, 20.0])
    tr = robot.simulate(q0, qd0, t_end=0.05, dt=1e-4, torques=([0.0], [u]), energy_tol=1e-4)
    T, V = robot.energy(tr.q, tr.qd)
    power, h = tr.qd[:, 4:] @ u, float(tr.t[1] - tr.t[0])
    assert len(power) % 2 == 1 and np.allclose(np.diff(tr.t), h, rtol=1e-9)
    work = h / 3.0 * (power[0] + power[-1] + 4.0 * power[1:-1:2].sum() + 2.0 * power[2:-1:2].sum())
    change = (T[-1] + V[-1]) - (T[0] + V[0])
    assert abs(change - work) <= 1e-9 * (abs(work) + T.max()), (change, work)
    rotor = 0.5 * np.einsum("ij,j,ij->i", tr.qd, robot.armature, tr.qd)
    assert rotor.max() > 0.1 * T.max()                        # the rotors matter in this run


# --------------------------------------------------------------------------- MuJoCo
def _exported(robot):
    m = mujoco.MjModel.from_xml_string(robot.to_mjcf())
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_LIMIT)   # random states lie outside the ranges
    return m


def test_mujoco_armature_qm_inverse_and_forward_match(robot, states):
    """qM, qfrc_inverse (mj_inverse) and qacc (mj_forward) of MuJoCo's armature, in the hand-built
    reference MJCF and in flexspine's export, against flexspine with the rotors."""
    ref = mjm.build(_params(robot))
    ours = _exported(robot)
    assert np.array_equal(ours.dof_armature, robot.armature) and np.array_equal(ref.dof_armature, robot.armature)
    Q, QD, QDD, U, _ = states
    worst = {"M": 0.0, "inverse": 0.0, "energy": 0.0}
    worst_fd = 0.0
    for model in (ref, ours):
        d = mujoco.MjData(model)
        actuated = model.nu > 0 and not model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
        for q, qd, qdd, u in zip(Q, QD, QDD, U):
            M = mjm.mass_matrix(model, d, q)
            worst["M"] = max(worst["M"], rel(robot.mass_matrix(q), M))
            d.qpos[:], d.qvel[:], d.qacc[:] = q, qd, qdd
            mujoco.mj_inverse(model, d)
            # qfrc_inverse = M qacc + qfrc_bias - qfrc_passive: eq. 8's tau, the spring in G
            worst["inverse"] = max(worst["inverse"], rel(robot.inverse_dynamics(q, qd, qdd), d.qfrc_inverse))
            d.qpos[:], d.qvel[:] = q, qd
            d.qfrc_applied[:] = 0.0
            if actuated:
                d.ctrl[:] = np.concatenate([[0.0], u])        # u_phi_S, then the eight leg joints
            else:
                d.qfrc_applied[:] = _b(u)
            mujoco.mj_forward(model, d)
            worst_fd = max(worst_fd, rel(robot.forward_dynamics(q, qd, u), d.qacc))
            mujoco.mj_energyPos(model, d)
            mujoco.mj_energyVel(model, d)
            worst["energy"] = max(worst["energy"], abs(robot.energy(q, qd)[0] - d.energy[1]) / d.energy[1])
    assert max(worst.values()) <= RTOL, worst
    assert worst_fd <= RTOL, worst_fd


def test_mjcf_writes_the_rotors_without_limits_too(robot):
    m = mujoco.MjModel.from_xml_string(robot.to_mjcf(limits=False))
    assert np.array_equal(m.dof_armature, robot.armature)
    assert not m.jnt_limited.any() and m.nu == 9 and not m.actuator_ctrllimited.any()


# --------------------------------------------------------------------------- simulation
def test_free_flight_with_rotors_conserves_energy_and_differs_from_the_plain_model(robot):
    q0 = np.array([0, .5, 0.1, 0.2, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8])
    qd0 = np.array([1.0, 0.5, 0.3, -2.0, 4.0, -3.0, 1.0, 2.0, -4.0, 3.0, 2.0, -1.0])
    tr = robot.simulate(q0, qd0, t_end=0.2, dt=1e-4)
    T, V = robot.energy(tr.q, tr.qd)
    e = T + V
    assert abs(e - e[0]).max() <= 1e-9 * abs(e[0])
    plain = robot.replace(limits=None).simulate(q0, qd0, t_end=0.2, dt=1e-4)
    assert abs(tr.q[-1] - plain.q[-1]).max() > 1e-3           # the rotors act
    # and the many-run path gives the same run
    many = robot.simulate_many([dict(q0=q0, qd0=qd0, t_end=0.2)], dt=1e-4)[0]
    assert abs(many.q - tr.q).max() <= 1e-11 * abs(tr.q).max()


def test_simulate_refuses_limits_with_other_rotors(robot):
    q0 = np.array([0, .5, 0, 0, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8])
    with pytest.raises(ValueError, match="rotor inertias differ from the robot's"):
        robot.simulate(q0, np.zeros(12), t_end=0.01, dt=1e-3, limits=Robot.bqr3().limits)
    tr = robot.simulate(q0, np.zeros(12), t_end=0.01, dt=1e-3, limits=robot.limits)
    assert tr.t[-1] == pytest.approx(0.01)


# --------------------------------------------------------------------------- input
def test_rotor_inertia_input_is_checked():
    lim = Robot.bqr3().limits
    with pytest.raises(LimitsError, match="rotor_inertia must be >= 0"):
        lim.with_rotor_inertia({"a_hFL": -1e-3})
    with pytest.raises(LimitsError, match="unknown joint"):
        lim.with_rotor_inertia({"a_hXX": 1e-3})
    with pytest.raises(LimitsError, match="must be finite"):
        lim.with_rotor_inertia(math.inf)
    passive = lim.replace_joint("phi_S", motor=None)
    with pytest.raises(LimitsError, match="phi_S has no motor"):
        passive.with_rotor_inertia({"phi_S": 0.01})
    assert passive.with_rotor_inertia(0.02).rotor_inertia.tolist() == [0.0] + [0.02] * 8
    from flexspine import _core

    with pytest.raises(ValueError, match="armature_a_kFL = -1 is invalid"):
        _core.Model(**Robot.bqr3().to_dict(), armature=[0.0, 0.0, -1.0] + [0.0] * 6)
    with pytest.raises(ValueError, match="expected 9 rotor inertias"):
        _core.Model(**Robot.bqr3().to_dict(), armature=[0.0] * 8)


def test_zero_rotors_are_bit_identical_to_none(states):
    from flexspine import _core

    d = Robot.bqr3(k_s=50.0).to_dict()
    a, b = _core.Model(**d), _core.Model(**d, armature=[0.0] * 9)
    Q, QD, QDD, U, F = states
    assert np.array_equal(a.mass_matrix(Q), b.mass_matrix(Q))
    assert np.array_equal(a.inverse_dynamics(Q, QD, QDD, F), b.inverse_dynamics(Q, QD, QDD, F))
    assert np.array_equal(a.forward_dynamics(Q, QD, U, F), b.forward_dynamics(Q, QD, U, F))


def test_forward_dynamics_derivatives_hold_the_rotors(robot, states):
    """d qdd/d(q, qd, u) with rotors against central differences of the forward dynamics
    (the rotors enter through M's diagonal), 1e-6 relative per matrix."""
    q, qd = states[0][:4], states[1][:4]
    rng = np.random.default_rng(5)
    u = rng.normal(0.0, 20.0, (len(q), 8))
    dq, dqd, du = robot.forward_dynamics_derivatives(q, qd, u)
    h = 1e-6
    for i in range(len(q)):
        fd_q, fd_qd = np.zeros((12, 12)), np.zeros((12, 12))
        for j in range(12):
            e = np.zeros(12)
            e[j] = h
            fd_q[:, j] = (robot.forward_dynamics(q[i] + e, qd[i], u[i])
                          - robot.forward_dynamics(q[i] - e, qd[i], u[i])) / (2 * h)
            fd_qd[:, j] = (robot.forward_dynamics(q[i], qd[i] + e, u[i])
                           - robot.forward_dynamics(q[i], qd[i] - e, u[i])) / (2 * h)
        assert rel(dq[i], fd_q) < 1e-6
        assert rel(dqd[i], fd_qd) < 1e-6
        m_inv_b = np.linalg.solve(robot.mass_matrix(q[i]), np.vstack([np.zeros((4, 8)), np.eye(8)]))
        assert rel(du[i], m_inv_b) < 1e-12
