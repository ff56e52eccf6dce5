"""The spine damper ``c_s`` (docs/damper.md) against what flexspine did not write.

* MuJoCo: the MJCF export gives the spine joint ``damping = c_s``; MuJoCo's forward
  dynamics ``qacc`` (its passive force ``qfrc_passive = -k_s phi_S - c_s qd_3``) and
  inverse dynamics ``qfrc_inverse`` equal flexspine's ``forward_dynamics`` and
  ``inverse_dynamics`` to 1e-12 relative (the same quantity by two algorithms differs by
  ~1e-14) at random states, with the spring and without.
* A conservation law: with the damper, ``E(t) - E(0) + int_0^t c_s qd_3^2 dt = 0``. The
  integral is Simpson's rule on the RK4 steps (fourth order, like RK4), so the residual
  of a run is RK4's truncation error and halves its step 16-fold: the measured ratios
  (free flight, and a stance with both hind toes held and projected) are 16.0-16.3;
  asserted in [14, 18].
* The stride: a damped passive stride's energy book holds the damper's work and closes; the
  damped map's exact Jacobian against central differences.
* The API: ``Robot(c_s=...)``, ``replace``, ``to_dict`` / ``from_dict``, robot files and
  the range errors; c_s = 0 gives the bits of the model without the damper.
"""

import math

import mujoco
import numpy as np
import pytest

from flexspine import Robot
from flexspine.constraints import ToeContact
from flexspine.robot_file import dumps, loads
from reference import random_states

RTOL = 1e-12


def rel(a, b):
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(b))


@pytest.mark.parametrize("k_s,c_s", [(0.0, 5.0), (120.0, 7.5), (120.0, 300.0)])
def test_forward_and_inverse_dynamics_match_mujoco_joint_damping(k_s, c_s):
    robot = Robot.bqr3(k_s=k_s, c_s=c_s, limits=None)
    xml = robot.to_mjcf()
    assert f'damping="{c_s!r}"' in xml
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    assert m.dof_damping[3] == c_s and not np.delete(m.dof_damping, 3).any()
    Q, QD, QDD, _, _ = random_states(20, seed=7)
    U = np.random.default_rng(3).uniform(-50.0, 50.0, (20, 8))
    worst_fd = worst_id = 0.0
    for q, qd, qdd, u in zip(Q, QD, QDD, U):
        d.qpos[:], d.qvel[:], d.ctrl[:] = q, qd, np.r_[0.0, u]
        mujoco.mj_forward(m, d)
        assert d.qfrc_passive[3] == pytest.approx(-k_s * q[3] - c_s * qd[3], rel=1e-14, abs=1e-12)
        worst_fd = max(worst_fd, rel(robot.forward_dynamics(q, qd, u), d.qacc))
        d.qacc[:] = qdd
        mujoco.mj_inverse(m, d)
        worst_id = max(worst_id, rel(robot.inverse_dynamics(q, qd, qdd), d.qfrc_inverse))
    assert worst_fd <= RTOL and worst_id <= RTOL, (worst_fd, worst_id)


POSE = np.array([0.0, 0.5, 0.1, 0.05, 3.49, 2.44, 3.49, 2.44, -1.9, -0.8, -1.9, -0.8])


def _balance(robot, q0, qd0, constraints, dt, t_end=0.256):
    """E(t_end) - E(0) + int c_s qd_3^2 dt (Simpson on the steps), and the integral."""
    tr = robot.simulate(q0, qd0, t_end=t_end, dt=dt, constraints=constraints)
    kinetic, potential = robot.energy(tr.q, tr.qd)
    e = kinetic + potential
    f = robot.c_s * tr.qd[:, 3] ** 2
    n = len(f) - 1
    assert n % 2 == 0 and np.allclose(np.diff(tr.t), dt, rtol=1e-9)
    w = np.ones(n + 1)
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0
    dissipated = dt / 3.0 * float(w @ f)
    return e[-1] - e[0] + dissipated, dissipated


@pytest.mark.parametrize("phase", ["flight", "stance"])
def test_energy_plus_dissipation_is_conserved_to_fourth_order(phase):
    robot = Robot.bqr3(k_s=300.0, c_s=4.0, limits=None)
    q0 = POSE.copy()
    qd0 = np.zeros(12)
    qd0[3] = 3.0
    constraints = ()
    if phase == "flight":
        q0[1] = 1.0
        qd0[0], qd0[2] = 1.0, 0.5
    else:
        toes = robot.toe_positions(q0)
        constraints = (ToeContact("BL", tuple(toes[2])), ToeContact("BR", tuple(toes[3])))
    res = [_balance(robot, q0, qd0, constraints, dt) for dt in (3.2e-3, 1.6e-3, 8e-4)]
    # the damper dissipates a large share of the spine's energy: the balance needs it
    assert res[-1][1] > 0.1
    assert abs(res[-1][0]) < 1e-3 * res[-1][1]
    ratios = [res[i][0] / res[i + 1][0] for i in range(len(res) - 1)]
    assert all(14.0 <= r <= 18.0 for r in ratios), ratios


def test_c_s_flows_through_the_robot_api_and_robot_files():
    r = Robot.bqr3(k_s=50.0, c_s=2.5)
    assert r.c_s == 2.5 and r._model.c_s == 2.5
    assert r.to_dict()["c_s"] == 2.5 and "c_s" not in Robot.bqr3().to_dict()
    assert Robot.from_dict(r.to_dict()) == r.replace(limits=None)
    assert r.replace(c_s=0.0) == Robot.bqr3(k_s=50.0) and r != Robot.bqr3(k_s=50.0)
    back = loads(dumps(r))
    assert back.c_s == 2.5 and back == r
    assert "damping" not in dumps(Robot.bqr3())
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="c_s"):
            Robot.bqr3(c_s=bad)
    with pytest.raises(ValueError, match=r"c_s.*\[0, 1e12\] N m s/rad"):
        Robot.bqr3(c_s=2e12)


def test_zero_damping_keeps_every_bit():
    q, qd, qdd, _, _ = random_states(8, seed=5)
    u = np.random.default_rng(4).uniform(-50.0, 50.0, (8, 8))
    a, b = Robot.bqr3(k_s=80.0), Robot.bqr3(k_s=80.0, c_s=0.0)
    assert np.array_equal(a.forward_dynamics(q, qd, u), b.forward_dynamics(q, qd, u))
    assert np.array_equal(a.inverse_dynamics(q, qd, qdd), b.inverse_dynamics(q, qd, qdd))
    damped = Robot.bqr3(k_s=80.0, c_s=3.0)
    diff = damped.inverse_dynamics(q, qd, qdd) - a.inverse_dynamics(q, qd, qdd)
    assert np.allclose(diff[:, 3], 3.0 * qd[:, 3], rtol=1e-12, atol=1e-10)
    assert np.abs(np.delete(diff, 3, axis=1)).max() <= 1e-10


# the hand-made stride of stride_map's example (tests/test_rigid_limit.py); a stiff spring keeps it feasible
HAND_Z = (0.0, 0.0, 3.4907, 2.4435, -0.0724, -1.4564, 0.0, 0.0, 0.0, 0.0, 2.7466, -11.286)
HAND_P = (0.1714, 51.9702, 160.3628, 0.074, -15.724, 88.707, 2.2686, 4.312, 1.725,
          -0.0724, -1.4564, 0.31, 0.397, 1.027, 0.951)


def test_a_damped_passive_stride_books_the_damper_and_closes():
    """A passive stride with the damper (k_s = 1000 N m/rad, c_s = 2 zeta sqrt(k_s J), zeta = 0.5,
    J = 0.1 kg m^2): its energy book's ``damping`` is the damper's work ``-int c_s qd_3^2 dt``
    (the cubic quadrature; the trapezoid on the recorded samples agrees to 1e-6: measured -42.2888
    and -42.2888 J), < 0, and the book closes with it to round-off (measured 1.4e-6 J of a 426 J
    book); without it the residual would be that work."""
    from flexspine.stride import SectionState, StrideParams, stride_map

    c_s = 2 * 0.5 * math.sqrt(1000.0 * 0.1)
    robot = Robot.bqr3(k_s=1000.0, c_s=c_s)
    _, rec = stride_map(robot, SectionState.from_vector(HAND_Z), StrideParams.from_vector(HAND_P),
                        spine="passive", dt=5e-4)
    book = rec.energy
    assert book.damping < -1e-3
    trapezoid = -sum(float(np.trapezoid(c_s * ph.qd[:, 3] ** 2, ph.t)) for ph in rec.phases)
    assert book.damping == pytest.approx(trapezoid, rel=1e-4)
    assert abs(book.residual) <= 1e-6 * abs(book.E_start) and abs(book.residual) < 1e-3 * abs(book.damping)


def test_the_damped_stride_maps_exact_jacobian_matches_central_differences():
    """dP/dz of the damped passive stride map (locked impacts; the core's run sensitivities carry
    the damper) against central differences of whole maps along four section coordinates
    (relative step 1e-6), each column to 1e-5 relative (measured 4e-9 .. 8e-9; the undamped map's
    Jacobian is 100 % off these columns, so the damper's terms are there)."""
    from flexspine.stride import SectionState, StrideMap, StrideParams
    from flexspine.stride.jacobian import stride_state_jacobian

    robot = Robot.bqr3(k_s=1000.0, c_s=2 * 0.5 * math.sqrt(1000.0 * 0.1))
    m = StrideMap(robot, spine="passive", impact_spine="locked")
    m.book = False
    z = m.vector(SectionState.from_vector(HAND_Z))
    p = StrideParams.from_vector(HAND_P).to_vector()
    P, A = stride_state_jacobian(m, z, p)
    assert np.array_equal(P, m(z, p))
    for name in ("phi_B", "phi_S", "dphi_B", "dphi_S"):
        j = m.fields.index(name)
        h = 1e-6 * max(1.0, abs(z[j]))
        a, b = z.copy(), z.copy()
        a[j] += h
        b[j] -= h
        fd = (m(a, p) - m(b, p)) / (2.0 * h)
        assert np.linalg.norm(A[:, j] - fd) <= 1e-5 * np.linalg.norm(fd), name
