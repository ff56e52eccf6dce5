"""Exact derivatives of inverse and forward dynamics (docs/derivatives.md).

Checked against what flexspine did not compute the same way:
* Pinocchio's ``computeRNEADerivatives`` and ``computeABADerivatives`` on the model of
  tests/reference/pinocchio_model.py, the spine spring added explicitly (its
  ``k_s`` in ``dtau_3/dq_3``; for ABA the spring moves to the right-hand side,
  ``tau' = B u - k_s phi_S e_3``, so ``dqdd/dq = ddq_dq(tau') - k_s M^-1 e_3 e_3^T``), at
  N_PIN seeded states per parameter set, <= 1e-10 relative;
* the complex step on the SymPy reference (tests/reference/sympy_model.py: M, C, G and the
  toe Jacobians of Lagrange's equations, evaluated at complex arguments), toe forces
  included, at N_SYM states, <= 1e-8 relative; parameter derivatives likewise;
* central differences of flexspine's own inverse and forward dynamics.

Error measure: per state, ||a - b||_F / ||b||_F over the whole Jacobian (as in
tests/test_reference.py); the worst state must pass.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import flexspine as fs
from reference import PARAM_NAMES, as_vector, bqr3_params, make_params, random_states
from reference import pinocchio_model as pinm
from reference import sympy_model as sym

N_PIN = 200
N_SYM = 60
N_PARAM = 20
PIN_RTOL = 1e-10
SYM_RTOL = 1e-8
FD_RTOL = 1e-7
H_CS = 1e-30      # complex step
H_FD = 1e-6       # central differences

PARAM_SETS = {
    "bqr3_spring": bqr3_params(k_s=120.0),
    "custom_inertia": make_params(
        {"m_bB": 9.3, "m_bF": 14.1, "m1": 2.2, "m2": 0.65,
         "l_bB": 0.27, "l_bF": 0.33, "l1": 0.38, "l2": 0.45},
        g=9.80665, k_s=85.0,
        c_bB=0.09, c_bF=0.21, c1=0.13, c2=0.31,
        J_bB=0.071, J_bF=0.19, J1=0.041, J2=0.013,
    ),
}


def rel_err(a, b) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, (a.shape, b.shape)
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def _b(u) -> np.ndarray:
    return np.concatenate([np.zeros(4), u])


@pytest.fixture(scope="module", params=sorted(PARAM_SETS))
def case(request):
    p = PARAM_SETS[request.param]
    robot = fs.Robot(**{k: p[k] for k in PARAM_NAMES})
    Q, QD, QDD, U, F = random_states(N_PIN, seed=4711 + len(request.param))
    return request.param, p, robot, (Q, QD, QDD, U, F)


# ----------------------------------------------------------------------- Pinocchio


def test_inverse_dynamics_derivatives_match_pinocchio(case):
    name, p, robot, (Q, QD, QDD, _, _) = case
    dq, dqd, dqdd = robot.inverse_dynamics_derivatives(Q, QD, QDD)
    pm = pinm.get(p)
    worst = 0.0
    for i in range(N_PIN):
        rq, rv, ra = pin.computeRNEADerivatives(pm.model, pm.data, Q[i], QD[i], QDD[i])
        rq = rq.copy()
        rq[3, 3] += p["k_s"]
        ra = np.triu(ra) + np.triu(ra, 1).T
        worst = max(worst, rel_err(dq[i], rq), rel_err(dqd[i], rv), rel_err(dqdd[i], ra))
    assert worst <= PIN_RTOL, f"{name}: worst {worst:.2e}"


def test_forward_dynamics_derivatives_match_pinocchio(case):
    name, p, robot, (Q, QD, _, U, _) = case
    dq, dqd, du = robot.forward_dynamics_derivatives(Q, QD, U)
    pm = pinm.get(p)
    worst = 0.0
    for i in range(N_PIN):
        tau = _b(U[i]) - pinm.spring_force(p, Q[i])
        aq, av, atau = (x.copy() for x in pin.computeABADerivatives(pm.model, pm.data, Q[i], QD[i], tau))
        atau = np.triu(atau) + np.triu(atau, 1).T          # M^-1, upper triangle filled
        aq[:, 3] -= p["k_s"] * atau[:, 3]
        worst = max(worst, rel_err(dq[i], aq), rel_err(dqd[i], av), rel_err(du[i], atau[:, 4:]))
    assert worst <= PIN_RTOL, f"{name}: worst {worst:.2e}"


# --------------------------------------------------------------- SymPy, complex step


def _sym_id(pv, q, qd, qdd, f):
    """M qdd + C + G - sum J^T lambda of the SymPy reference, at complex arguments."""
    d = sym._derive()
    M = np.array(d["mass_matrix"](pv, list(q)), dtype=complex)
    C = np.array(d["coriolis"](pv, list(q), list(qd)), dtype=complex).reshape(12)
    G = np.array(d["gravity"](pv, list(q)), dtype=complex).reshape(12)
    J = np.array(d["toe_jacobians"](pv, list(q)), dtype=complex).reshape(8, 12)
    return M @ qdd + C + G - J.T @ np.asarray(f, dtype=complex).reshape(8), M


def _sym_fd(pv, q, qd, u, f):
    """qdd = M^-1 (B u + sum J^T lambda - C - G) of the SymPy reference."""
    h, M = _sym_id(pv, q, qd, np.zeros(12), f)
    return np.linalg.solve(M, _b(u) - h)


def _complex_step(fun, x):
    """d fun / d x (columns) by the complex step."""
    cols = []
    for k in range(len(x)):
        xc = np.asarray(x, dtype=complex).copy()
        xc[k] += 1j * H_CS
        cols.append(np.imag(fun(xc)) / H_CS)
    return np.array(cols).T


def test_derivatives_match_the_complex_step_of_sympy(case):
    name, p, robot, (Q, QD, QDD, U, F) = case
    pv = as_vector(p)
    dq, dqd, dqdd = robot.inverse_dynamics_derivatives(Q[:N_SYM], QD[:N_SYM], QDD[:N_SYM], F[:N_SYM])
    fq, fqd, fu = robot.forward_dynamics_derivatives(Q[:N_SYM], QD[:N_SYM], U[:N_SYM], F[:N_SYM])
    worst = {}
    for i in range(N_SYM):
        q, qd, qdd, u, f = Q[i], QD[i], QDD[i], U[i], F[i]
        checks = {
            "dtau/dq": (dq[i], _complex_step(lambda x: _sym_id(pv, x, qd, qdd, f)[0], q)),
            "dtau/dqd": (dqd[i], _complex_step(lambda x: _sym_id(pv, q, x, qdd, f)[0], qd)),
            "dtau/dqdd": (dqdd[i], _complex_step(lambda x: _sym_id(pv, q, qd, x, f)[0], qdd)),
            "dqdd/dq": (fq[i], _complex_step(lambda x: _sym_fd(pv, x, qd, u, f), q)),
            "dqdd/dqd": (fqd[i], _complex_step(lambda x: _sym_fd(pv, q, x, u, f), qd)),
            "dqdd/du": (fu[i], _complex_step(lambda x: _sym_fd(pv, q, qd, x, f), u)),
        }
        for key, (ours, ref) in checks.items():
            worst[key] = max(worst.get(key, 0.0), rel_err(ours, ref))
    bad = {k: v for k, v in worst.items() if v > SYM_RTOL}
    assert not bad, f"{name}: {bad}"


def test_parameter_derivatives_match_the_complex_step_of_sympy(case):
    name, p, robot, (Q, QD, QDD, U, F) = case
    n = N_PARAM
    assert list(fs.Robot.bqr3().to_dict()) == list(PARAM_NAMES) == list(fs._core.PARAMETER_NAMES)
    did = robot.inverse_dynamics_parameter_derivatives(Q[:n], QD[:n], QDD[:n], F[:n])
    dfd = robot.forward_dynamics_parameter_derivatives(Q[:n], QD[:n], U[:n], F[:n])
    assert did.shape == dfd.shape == (n, 12, 18)
    pv = np.array(as_vector(p))
    worst_id = worst_fd = 0.0
    for i in range(n):
        q, qd, qdd, u, f = Q[i], QD[i], QDD[i], U[i], F[i]
        ref_id = _complex_step(lambda x: _sym_id(list(x), q, qd, qdd, f)[0], pv)
        ref_fd = _complex_step(lambda x: _sym_fd(list(x), q, qd, u, f), pv)
        worst_id = max(worst_id, rel_err(did[i], ref_id))
        worst_fd = max(worst_fd, rel_err(dfd[i], ref_fd))
    assert worst_id <= SYM_RTOL and worst_fd <= SYM_RTOL, (name, worst_id, worst_fd)


# -------------------------------------------------------- flexspine's own functions


def _central(fun, x, h=H_FD):
    cols = []
    for k in range(len(x)):
        e = np.zeros(len(x))
        e[k] = h
        cols.append((fun(x + e) - fun(x - e)) / (2 * h))
    return np.array(cols).T


def test_derivatives_match_central_differences_of_flexspine():
    p = PARAM_SETS["custom_inertia"]
    robot = fs.Robot(**{k: p[k] for k in PARAM_NAMES})
    Q, QD, QDD, U, F = random_states(10, seed=99)
    for q, qd, qdd, u, f in zip(Q, QD, QDD, U, F):
        dq, dqd, dqdd = robot.inverse_dynamics_derivatives(q, qd, qdd, f)
        assert rel_err(dq, _central(lambda x: robot.inverse_dynamics(x, qd, qdd, f), q)) <= FD_RTOL
        assert rel_err(dqd, _central(lambda x: robot.inverse_dynamics(q, x, qdd, f), qd)) <= FD_RTOL
        assert rel_err(dqdd, _central(lambda x: robot.inverse_dynamics(q, qd, x, f), qdd)) <= FD_RTOL
        fq, fqd, fu = robot.forward_dynamics_derivatives(q, qd, u, f)
        assert rel_err(fq, _central(lambda x: robot.forward_dynamics(x, qd, u, f), q)) <= FD_RTOL
        assert rel_err(fqd, _central(lambda x: robot.forward_dynamics(q, x, u, f), qd)) <= FD_RTOL
        assert rel_err(fu, _central(lambda x: robot.forward_dynamics(q, qd, x, f), u)) <= FD_RTOL
        # parameters: rebuild the robot with one parameter moved
        did = robot.inverse_dynamics_parameter_derivatives(q, qd, qdd, f)
        dfd = robot.forward_dynamics_parameter_derivatives(q, qd, u, f)
        ref_id, ref_fd = np.empty((12, 18)), np.empty((12, 18))
        for k, key in enumerate(PARAM_NAMES):
            h = H_FD * max(1.0, abs(p[key]))
            plus, minus = robot.replace(**{key: p[key] + h}), robot.replace(**{key: p[key] - h})
            ref_id[:, k] = (plus.inverse_dynamics(q, qd, qdd, f) - minus.inverse_dynamics(q, qd, qdd, f)) / (2 * h)
            ref_fd[:, k] = (plus.forward_dynamics(q, qd, u, f) - minus.forward_dynamics(q, qd, u, f)) / (2 * h)
        assert rel_err(did, ref_id) <= FD_RTOL
        assert rel_err(dfd, ref_fd) <= FD_RTOL


# ---------------------------------------------------------------------- properties


def test_structure_of_the_derivatives():
    """dtau/dqdd is M; dqdd/du = M^-1 B; dqdd/d(q, qd) = -M^-1 dtau/d(q, qd) at the state's
    qdd; C(q, 0) = 0 and dC/dqd(q, 0) = 0; the spring is k_s in dtau_3/dq_3 and phi_S in
    dtau_3/dk_s; the base position does not matter."""
    robot = fs.Robot.bqr3(k_s=70.0)
    Q, QD, _, U, _ = random_states(8, seed=5)
    for q, qd, u in zip(Q, QD, U):
        qdd = robot.forward_dynamics(q, qd, u)
        M = robot.mass_matrix(q)
        dq, dqd, dqdd = robot.inverse_dynamics_derivatives(q, qd, qdd)
        fq, fqd, fu = robot.forward_dynamics_derivatives(q, qd, u)
        assert rel_err(dqdd, M) <= 1e-14
        assert rel_err(fu, np.linalg.solve(M, np.eye(12)[:, 4:])) <= 1e-12
        assert rel_err(fq, -np.linalg.solve(M, dq)) <= 1e-12
        assert rel_err(fqd, -np.linalg.solve(M, dqd)) <= 1e-12
        assert not dq[:, :2].any()                       # x_hB, y_hB: translation invariance
        dh, dc = robot.bias_derivatives(q, np.zeros(12))
        assert not dc.any()
        dh2, _ = robot.bias_derivatives(q, qd)
        no_spring = fs.Robot.bqr3(k_s=0.0).bias_derivatives(q, qd)[0]
        assert dh2[3, 3] - no_spring[3, 3] == pytest.approx(70.0, rel=1e-12)
        dp = robot.inverse_dynamics_parameter_derivatives(q, qd, qdd)
        assert dp[:, 9] == pytest.approx(q[3] * np.eye(12)[3], abs=1e-15)


def test_stack_rows_equal_single_states():
    robot = fs.Robot.bqr3(k_s=30.0)
    Q, QD, QDD, U, F = random_states(150, seed=8)    # above the parallel threshold
    stacked = robot.inverse_dynamics_derivatives(Q, QD, QDD, F) + robot.forward_dynamics_derivatives(Q, QD, U, F)
    pstack = robot.inverse_dynamics_parameter_derivatives(Q, QD, QDD), robot.forward_dynamics_parameter_derivatives(Q, QD, U)
    for i in (0, 63, 149):
        single = robot.inverse_dynamics_derivatives(Q[i], QD[i], QDD[i], F[i]) + \
            robot.forward_dynamics_derivatives(Q[i], QD[i], U[i], F[i])
        for a, b in zip(stacked, single):
            assert np.array_equal(a[i], b)
        assert np.array_equal(pstack[0][i], robot.inverse_dynamics_parameter_derivatives(Q[i], QD[i], QDD[i]))
        assert np.array_equal(pstack[1][i], robot.forward_dynamics_parameter_derivatives(Q[i], QD[i], U[i]))
    assert [a.shape for a in stacked] == [(150, 12, 12)] * 5 + [(150, 12, 8)]
    # u defaults to zero torques, per state or per stack
    for a, b in zip(robot.forward_dynamics_derivatives(Q, QD), robot.forward_dynamics_derivatives(Q, QD, np.zeros((150, 8)))):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("call, match", [
    (lambda r: r.inverse_dynamics_derivatives(np.zeros(11), np.zeros(12), np.zeros(12)), "argument q"),
    (lambda r: r.inverse_dynamics_derivatives(np.zeros(12), np.zeros((2, 12)), np.zeros(12)), "argument qd"),
    (lambda r: r.inverse_dynamics_derivatives(np.zeros(12), np.zeros(12), [0.0] * 11 + [np.nan]), "argument qdd"),
    (lambda r: r.inverse_dynamics_derivatives(np.zeros(12), np.zeros(12), np.zeros(12), np.zeros((4, 3))),
     "argument toe_forces"),
    (lambda r: r.forward_dynamics_derivatives(np.zeros(12), np.zeros(12), np.zeros(7)), "argument u"),
    (lambda r: r.forward_dynamics_derivatives(np.zeros((3, 12)), np.zeros((3, 12)), np.zeros((2, 8))), "argument u"),
    (lambda r: r.forward_dynamics_derivatives(np.zeros(12), [np.inf] + [0.0] * 11), "argument qd"),
    (lambda r: r.bias_derivatives(np.zeros((2, 12)), np.zeros((3, 12))), "argument qd"),
    (lambda r: r.inverse_dynamics_parameter_derivatives(np.zeros(12), np.zeros(12), np.zeros(13)), "argument qdd"),
    (lambda r: r.forward_dynamics_parameter_derivatives(np.zeros(12), np.zeros(12), np.zeros(9)), "argument u"),
])
def test_bad_arguments_are_named(call, match):
    with pytest.raises(ValueError, match=match):
        call(fs.Robot.bqr3())


def test_overflowing_state_is_an_error_not_inf():
    """Finite inputs whose derivatives overflow float64 are reported, not returned."""
    robot = fs.Robot.bqr3()
    qd = np.full(12, 1e160)
    with pytest.raises(ValueError, match="not finite|non-finite|finite"):
        robot.inverse_dynamics_derivatives(np.zeros(12), qd, np.zeros(12))
    with pytest.raises(ValueError, match="state 1"):
        robot.forward_dynamics_derivatives(np.zeros((2, 12)), np.stack([np.zeros(12), qd]))


# ------------------------------------------------------------ constrained dynamics


def _sym_kkt(pv, q, qd, u, held, locks, w):
    """(qdd, mu) of the KKT system built from the SymPy reference, at complex arguments:
    toe rows ``J qdd = -Jdot qd - 2 w J qd - w^2 (P - p)``, lock rows
    ``qdd_k = -2 w qd_k - w^2 (q_k - angle)``, multipliers in the order toes, locks."""
    d = sym._derive()
    h, M = _sym_id(pv, q, qd, np.zeros(12), np.zeros(8))
    J = np.array(d["toe_jacobians"](pv, list(q)), dtype=complex).reshape(4, 2, 12)
    P = np.array(d["toe_positions"](pv, list(q)), dtype=complex).reshape(4, 2)
    jdqd = np.array(d["toe_jdot_qd"](pv, list(q), list(qd)), dtype=complex).reshape(4, 2)
    rows, rhs = [], []
    for toe, point in held:
        for k in range(2):
            rows.append(J[toe, k])
            rhs.append(-jdqd[toe, k] - 2 * w * (J[toe, k] @ qd) - w * w * (P[toe, k] - point[k]))
    for dof, angle in locks:
        e = np.zeros(12, dtype=complex)
        e[dof] = 1.0
        rows.append(e)
        rhs.append(-2 * w * qd[dof] - w * w * (q[dof] - angle))
    A = np.array(rows)
    m = len(rows)
    K = np.block([[M, -A.T], [A, np.zeros((m, m))]])
    sol = np.linalg.solve(K, np.concatenate([_b(u) - h, np.array(rhs)]))
    return sol


STANCE_Q = np.array([0.02, 0.5, 0.1, -0.2, 3.49, 2.44, 3.3, 2.3, -1.9, -0.8, -1.7, -0.9])


@pytest.mark.parametrize("w", [0.0, 25.0])
def test_constrained_derivatives_match_sympy_and_central_differences(w):
    """Two held back toes and a locked spine (the take-off's set, front legs free), with and
    without Baumgarte terms; the state off the rows so that the terms act."""
    p = PARAM_SETS["custom_inertia"]
    robot = fs.Robot(**{k: p[k] for k in PARAM_NAMES})
    pv = as_vector(p)
    rng = np.random.default_rng(17)
    P = robot.toe_positions(STANCE_Q)
    held = [(2, P[2] + [1e-3, -2e-3]), (3, P[3])]
    locks = [(3, -0.15)]
    cons = [fs.ToeContact("BL", held[0][1]), fs.ToeContact("BR", held[1][1]), fs.JointLock("phi_S", -0.15)]
    for _ in range(3):
        q = STANCE_Q + rng.uniform(-0.05, 0.05, 12)
        qd, u = rng.uniform(-2, 2, 12), rng.uniform(-30, 30, 8)
        d = robot.constrained_dynamics_derivatives(q, qd, u, cons, stabilization=w, tolerance=np.inf)
        ours = [np.vstack([d[0], d[3]]), np.vstack([d[1], d[4]]), np.vstack([d[2], d[5]])]
        ref = [_complex_step(lambda x: _sym_kkt(pv, x, qd, u, held, locks, w), q),
               _complex_step(lambda x: _sym_kkt(pv, q, x, u, held, locks, w), qd),
               _complex_step(lambda x: _sym_kkt(pv, q, qd, x, held, locks, w), u)]
        for a, b in zip(ours, ref):
            assert rel_err(a, b) <= SYM_RTOL
        def f(q_, qd_, u_):
            return np.concatenate(robot.constrained_dynamics(q_, qd_, u_, cons, stabilization=w, tolerance=np.inf))
        fd = [_central(lambda x: f(x, qd, u), q), _central(lambda x: f(q, x, u), qd), _central(lambda x: f(q, qd, x), u)]
        for a, b in zip(ours, fd):
            assert rel_err(a, b) <= 1e-6


def test_constrained_derivatives_stack_and_errors():
    robot = fs.Robot.bqr3()
    P = robot.toe_positions(STANCE_Q)
    cons = [fs.ToeContact("BL", P[2]), fs.ToeContact("BR", P[3])]
    Q = np.stack([STANCE_Q] * 3)
    QD = np.random.default_rng(3).uniform(-1, 1, (3, 12))
    U = np.zeros((3, 8))
    d = robot.constrained_dynamics_derivatives(Q, QD, U, cons)
    assert [x.shape for x in d] == [(3, 12, 12), (3, 12, 12), (3, 12, 8), (3, 4, 12), (3, 4, 12), (3, 4, 8)]
    single = robot.constrained_dynamics_derivatives(Q[1], QD[1], U[1], cons)
    for a, b in zip(d, single):
        assert np.array_equal(a[1], b)
    # the held toes do not move whatever the torques: J dqdd/du = 0 (no stabilization)
    J = robot.toe_jacobians(STANCE_Q)
    assert np.abs(J[2:].reshape(4, 12) @ d[2][0]).max() <= 1e-10
    # with no constraints: the unconstrained derivatives
    free = robot.constrained_dynamics_derivatives(Q[0], QD[0], U[0], [])
    for a, b in zip(free[:3], robot.forward_dynamics_derivatives(Q[0], QD[0], U[0])):
        assert rel_err(a, b) <= 1e-12
    assert free[3].shape == (0, 12)
    with pytest.raises(fs.ConstraintError, match="state 2"):
        bad = Q.copy()
        bad[2, 0] += 0.01
        robot.constrained_dynamics_derivatives(bad, QD, U, cons)
    with pytest.raises(ValueError, match="stabilization"):
        robot.constrained_dynamics_derivatives(Q[0], QD[0], U[0], cons, stabilization=-1.0)
    with pytest.raises(ValueError, match="argument u"):
        robot.constrained_dynamics_derivatives(Q, QD, np.zeros((2, 8)), cons)


def test_mass_matrix_derivative_matches_sympy_and_the_inverse_dynamics_derivative():
    p = PARAM_SETS["custom_inertia"]
    robot = fs.Robot(**{k: p[k] for k in PARAM_NAMES})
    pv = as_vector(p)
    d = sym._derive()
    Q, _, V, _, _ = random_states(10, seed=21)
    D = robot.mass_matrix_derivative(Q, V)
    for q, v, Dq in zip(Q, V, D):
        ref = _complex_step(lambda x: np.array(d["mass_matrix"](pv, list(x)), dtype=complex) @ v, q)
        assert rel_err(Dq, ref) <= SYM_RTOL
        # d tau/dq = d(M v)/dq + d(C + G)/dq at qdd = v
        qd = np.zeros(12)
        assert rel_err(robot.inverse_dynamics_derivatives(q, qd, v)[0],
                       Dq + robot.bias_derivatives(q, qd)[0]) <= 1e-12
    with pytest.raises(ValueError, match="argument v"):
        robot.mass_matrix_derivative(Q, V[:3])


@pytest.mark.parametrize("w", [0.0, 25.0])
def test_constrained_parameter_derivatives_match_central_differences(w):
    p = PARAM_SETS["custom_inertia"]
    robot = fs.Robot(**{k: p[k] for k in PARAM_NAMES})
    P = robot.toe_positions(STANCE_Q)
    cons = [fs.ToeContact("BL", P[2] + [1e-3, -2e-3]), fs.ToeContact("BR", P[3]), fs.JointLock("phi_S", -0.15)]
    rng = np.random.default_rng(23)
    q = STANCE_Q + rng.uniform(-0.05, 0.05, 12)
    qd, u = rng.uniform(-2, 2, 12), rng.uniform(-30, 30, 8)
    dqdd, dmu = robot.constrained_dynamics_parameter_derivatives(q, qd, u, cons, stabilization=w, tolerance=np.inf)
    assert dqdd.shape == (12, 18) and dmu.shape == (5, 18)
    ours = np.vstack([dqdd, dmu])
    ref = np.empty_like(ours)
    for k, key in enumerate(PARAM_NAMES):
        h = H_FD * max(1.0, abs(p[key]))
        f = [np.concatenate(robot.replace(**{key: p[key] + s * h}).constrained_dynamics(
            q, qd, u, cons, stabilization=w, tolerance=np.inf)) for s in (1, -1)]
        ref[:, k] = (f[0] - f[1]) / (2 * h)
    assert rel_err(ours, ref) <= 1e-6
    # a stack gives the single state's bits
    st = robot.constrained_dynamics_parameter_derivatives(np.stack([q, q]), np.stack([qd, qd]), np.stack([u, u]), cons,
                                                          stabilization=w, tolerance=np.inf)
    assert np.array_equal(st[0][1], dqdd) and np.array_equal(st[1][0], dmu)


def test_out_arrays_are_written_in_place_and_checked():
    """``out=`` as numpy's: the caller's arrays hold the same bits as new ones and are the
    ones returned; a wrong count, shape, dtype, layout or a shared array is a ValueError
    naming it."""
    from flexspine import ToeContact

    robot = fs.Robot.bqr3(k_s=50.0)
    rng = np.random.default_rng(11)
    Q, V, A = (rng.uniform(-1, 1, (7, 12)) for _ in range(3))
    U = rng.uniform(-10, 10, (7, 8))
    q = np.array([0, .5, 0, 0, 3.49, 2.44, 3.49, 2.44, -1.9, -.8, -1.9, -.8])
    held = [ToeContact("BL", robot.toe_positions(q)[2])]
    calls = [
        (robot.inverse_dynamics_derivatives, (Q, V, A), {}),
        (robot.forward_dynamics_derivatives, (Q, V, U), {}),
        (robot.inverse_dynamics_parameter_derivatives, (Q, V, A), {}),
        (robot.forward_dynamics_parameter_derivatives, (Q, V, U), {}),
        (robot.mass_matrix_derivative, (Q, V), {}),
        (robot.constrained_dynamics_derivatives, (q, V[0], U[0], held), {}),
        (robot.constrained_dynamics_parameter_derivatives, (q, V[0], U[0], held), {}),
    ]
    for f, args, kw in calls:
        new = f(*args, **kw)
        many = isinstance(new, tuple)
        outs = tuple(np.full_like(a, np.nan) for a in (new if many else (new,)))
        got = f(*args, out=outs if many else outs[0], **kw)
        for a, b, o in zip(got if many else (got,), new if many else (new,), outs):
            assert a is o and np.array_equal(a, b), f.__name__
        if many:
            with pytest.raises(ValueError, match=r"out\[0\]"):          # float32
                f(*args, out=(outs[0].astype(np.float32),) + outs[1:], **kw)
            with pytest.raises(ValueError, match=r"out\[1\]"):          # one array twice
                f(*args, out=(outs[0], outs[0]) + outs[2:], **kw)
            with pytest.raises(ValueError, match="out"):
                f(*args, out=outs[:-1], **kw)
            with pytest.raises(ValueError, match="out"):
                f(*args, out=outs[0], **kw)
        else:
            with pytest.raises(ValueError, match="out"):
                f(*args, out=outs[0][..., :-1], **kw)
            with pytest.raises(ValueError, match="out"):                # not C-contiguous
                f(*args, out=np.asfortranarray(outs[0]) if outs[0].ndim > 1 and outs[0].shape[0] > 1
                  else outs[0][::-1], **kw)
    # an output that is also an input
    big = np.zeros((7, 12, 12))
    q_in = big.reshape(-1)[:84].reshape(7, 12)
    q_in[:] = Q
    with pytest.raises(ValueError, match="out"):
        robot.mass_matrix_derivative(q_in, V, out=big)
