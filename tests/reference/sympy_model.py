"""SymPy reference: Lagrange's equations of L = T - V for the 12-DOF planar quadruped.

Derived from docs/model.md sections 1-4 alone (no flexspine code is used):

* coordinates q = (x_hB, y_hB, phi_B, phi_S, a_hFL, a_kFL, a_hFR, a_kFR,
  a_hBL, a_kBL, a_hBR, a_kBR);
* absolute angles psi_bB = phi_B, psi_bF = phi_B + phi_S, thigh psi_1 = psi_trunk + a_h
  (front legs on the front trunk, back legs on the rear trunk), shank psi_2 = psi_1 + a_k;
* points H_B = (x_hB, y_hB), S = H_B + l_bB e(psi_bB), H_F = S + l_bF e(psi_bF),
  K = H + l1 e(psi_1), P = K + l2 e(psi_2), e(psi) = (cos psi, sin psi);
* body b's centre of mass r_b = (proximal joint) + c_b e(psi_b), inertia J_b about it;
* T = sum_b (m_b |r_b'|^2 + J_b psi_b'^2) / 2, V = sum_b m_b g y_b + k_s phi_S^2 / 2;
* with rotors (the optional keys ``armature_*`` of a parameter set: joint k's reflected
  rotor inertia a_k, MuJoCo's ``armature``) T gains sum_k a_k qd_k^2 / 2.

With T = qd^T M(q) qd / 2, Lagrange's equations d/dt dL/dqd - dL/dq = Q give
M qdd + C + G = Q with

    M = sum_b m_b Jr_b^T Jr_b + J_b s_b s_b^T     (Jr_b = dr_b/dq, s_b = dpsi_b/dq)
    C = (d/dt M) qd - dT/dq = jacobian(M qd, q) qd - grad_q(qd^T M qd) / 2
    G = grad_q V.

T is also formed directly from the body velocities (not from M) for the energy check.
The rotors' term T_R = qd^T R qd / 2, R = diag(0, 0, 0, a_3 .. a_11), goes through the
same Lagrange operator: M_R = M + R, C_R = C + jacobian(R qd, q) qd - grad_q T_R, T_R
added to the direct T; the functions ``*_rotors`` take the rotor inertias after the 18
parameters, and the public functions use them when a parameter set has ``armature_*`` keys.
All symbolic work happens once per process (``functools.lru_cache``); the results are
``sympy.lambdify``-ed with common-subexpression elimination.
"""

from __future__ import annotations

import functools
import time
from typing import Callable, Dict, Mapping, Tuple

import numpy as np
import sympy as sp

from . import ARMATURE_NAMES, PARAM_NAMES, armature_vector, as_vector

NQ = 12
#: Toe order of the outputs.
TOE_NAMES = ("FL", "FR", "BL", "BR")
#: Body order of ``body_positions`` (same as flexspine.BODY_NAMES).
BODY_NAMES = ("bB", "bF", "thigh_FL", "shank_FL", "thigh_FR", "shank_FR",
              "thigh_BL", "shank_BL", "thigh_BR", "shank_BR")


def _e(psi: sp.Expr) -> sp.Matrix:
    return sp.Matrix([sp.cos(psi), sp.sin(psi)])


@functools.lru_cache(maxsize=None)
def _derive() -> Dict[str, Callable]:
    """Do the symbolic derivation once; return lambdified numeric functions."""
    t0 = time.perf_counter()
    q = sp.Matrix(sp.symbols("q0:12", real=True))
    qd = sp.Matrix(sp.symbols("qd0:12", real=True))
    P = dict(zip(PARAM_NAMES, sp.symbols(" ".join(PARAM_NAMES), real=True)))
    pvec = [P[k] for k in PARAM_NAMES]

    psi_bB = q[2]
    psi_bF = q[2] + q[3]
    H_B = sp.Matrix([q[0], q[1]])
    S = H_B + P["l_bB"] * _e(psi_bB)
    H_F = S + P["l_bF"] * _e(psi_bF)

    # bodies: (CoM position, absolute angle, mass, inertia about CoM)
    bodies = [
        (H_B + P["c_bB"] * _e(psi_bB), psi_bB, P["m_bB"], P["J_bB"]),
        (S + P["c_bF"] * _e(psi_bF), psi_bF, P["m_bF"], P["J_bF"]),
    ]
    toes = []
    # legs in the order FL, FR, BL, BR; hip index 4, 6, 8, 10
    for hip_index, hip, psi_trunk in ((4, H_F, psi_bF), (6, H_F, psi_bF),
                                      (8, H_B, psi_bB), (10, H_B, psi_bB)):
        psi1 = psi_trunk + q[hip_index]
        psi2 = psi1 + q[hip_index + 1]
        knee = hip + P["l1"] * _e(psi1)
        toe = knee + P["l2"] * _e(psi2)
        bodies.append((hip + P["c1"] * _e(psi1), psi1, P["m1"], P["J1"]))
        bodies.append((knee + P["c2"] * _e(psi2), psi2, P["m2"], P["J2"]))
        toes.append(toe)

    M = sp.zeros(NQ, NQ)
    T_direct = sp.Integer(0)
    V = P["k_s"] * q[3] ** 2 / 2
    for r, psi, m, J in bodies:
        Jr = r.jacobian(q)                       # 2 x 12
        s = sp.Matrix([[sp.diff(psi, qi) for qi in q]])   # 1 x 12 (constant)
        M += m * (Jr.T * Jr) + J * (s.T * s)
        v = Jr * qd
        w = (s * qd)[0]
        T_direct += m * (v[0] ** 2 + v[1] ** 2) / 2 + J * w ** 2 / 2
        V += m * P["g"] * r[1]

    Mqd = M * qd
    T_quad = (qd.T * Mqd)[0] / 2
    C = Mqd.jacobian(q) * qd - sp.Matrix([sp.diff(T_quad, qi) for qi in q])
    G = sp.Matrix([sp.diff(V, qi) for qi in q])

    # the rotors: T_R = qd^T R qd / 2 through the same Lagrange operator
    rotors = sp.symbols(" ".join(ARMATURE_NAMES), real=True)
    R = sp.diag(0, 0, 0, *rotors)
    Rqd = R * qd
    T_R = (qd.T * Rqd)[0] / 2
    M_R = M + R
    C_R = C + Rqd.jacobian(q) * qd - sp.Matrix([sp.diff(T_R, qi) for qi in q])
    T_direct_R = T_direct + sum(a * qd[k] ** 2 / 2 for k, a in enumerate(rotors, start=3))

    toe_pos = sp.Matrix([[toe[0], toe[1]] for toe in toes])              # 4 x 2
    toe_stack = sp.Matrix([c for toe in toes for c in toe])              # 8 x 1
    toe_jac = toe_stack.jacobian(q)                                      # 8 x 12
    toe_jdot_qd = (toe_jac * qd).jacobian(q) * qd                        # 8 x 1
    m0 = P["m_bB"] + P["m_bF"]
    r_c = (P["m_bB"] * bodies[0][0] + P["m_bF"] * bodies[1][0]) / m0
    m_tot = sum(b[2] for b in bodies)
    r_com = sum((b[2] * b[0] for b in bodies), sp.zeros(2, 1)) / m_tot
    body_pos = sp.Matrix([[b[0][0], b[0][1], b[1]] for b in bodies])     # 10 x 3
    t_sym = time.perf_counter() - t0

    def lam(expr, with_qd: bool, params=None) -> Callable:
        p = pvec if params is None else params
        args = (p, list(q), list(qd)) if with_qd else (p, list(q))
        return sp.lambdify(args, expr, modules="numpy", cse=True)

    with_rotors = pvec + list(rotors)

    funcs = {
        "mass_matrix": lam(M, False),
        "coriolis": lam(C, True),
        "gravity": lam(G, False),
        "toe_positions": lam(toe_pos, False),
        "toe_jacobians": lam(toe_jac, False),
        "toe_jdot_qd": lam(toe_jdot_qd, True),
        "trunk_com": lam(r_c, False),
        "com": lam(r_com, False),
        "body_positions": lam(body_pos, False),
        "kinetic": lam(T_direct, True),
        "potential": lam(V, False),
        "mass_matrix_rotors": lam(M_R, False, with_rotors),
        "coriolis_rotors": lam(C_R, True, with_rotors),
        "kinetic_rotors": lam(T_direct_R, True, with_rotors),
    }
    _TIMING["symbolic_s"] = t_sym
    _TIMING["total_s"] = time.perf_counter() - t0
    return funcs


#: Seconds spent in the symbolic derivation (filled by the first call).
_TIMING: Dict[str, float] = {}


def derivation_time() -> Dict[str, float]:
    """Seconds spent deriving (``symbolic_s``) and deriving + lambdifying (``total_s``)."""
    _derive()
    return dict(_TIMING)


def _rotors(params: Mapping[str, float]) -> bool:
    return any(k in params for k in ARMATURE_NAMES)


def _pv_rotors(params: Mapping[str, float]) -> list:
    """The 18 parameters, then the nine rotor inertias (0 when absent)."""
    return as_vector(params) + armature_vector(params)


def _state(x, name: str) -> list:
    a = np.asarray(x, dtype=float)
    if a.shape != (NQ,):
        raise ValueError(f"{name} must have shape (12,), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    return list(a)


def mass_matrix(params: Mapping[str, float], q) -> np.ndarray:
    """M(q), (12, 12) (with the rotors' diagonal when ``params`` has ``armature_*`` keys)."""
    if _rotors(params):
        return np.array(_derive()["mass_matrix_rotors"](_pv_rotors(params), _state(q, "q")), dtype=float)
    return np.array(_derive()["mass_matrix"](as_vector(params), _state(q, "q")), dtype=float)


def coriolis(params: Mapping[str, float], q, qd) -> np.ndarray:
    """C(q, qd), (12,): Coriolis and centrifugal vector, C(q, 0) = 0."""
    if _rotors(params):
        f = _derive()["coriolis_rotors"]
        return np.array(f(_pv_rotors(params), _state(q, "q"), _state(qd, "qd")), dtype=float).reshape(NQ)
    f = _derive()["coriolis"]
    return np.array(f(as_vector(params), _state(q, "q"), _state(qd, "qd")), dtype=float).reshape(NQ)


def gravity(params: Mapping[str, float], q) -> np.ndarray:
    """G(q) = dV/dq, (12,), spring k_s phi_S included in row 3."""
    return np.array(_derive()["gravity"](as_vector(params), _state(q, "q")), dtype=float).reshape(NQ)


def toe_positions(params: Mapping[str, float], q) -> np.ndarray:
    """Toes FL, FR, BL, BR, (4, 2)."""
    return np.array(_derive()["toe_positions"](as_vector(params), _state(q, "q")), dtype=float)


def toe_jacobians(params: Mapping[str, float], q) -> np.ndarray:
    """J_i = dP_i/dq, (4, 2, 12)."""
    j = np.array(_derive()["toe_jacobians"](as_vector(params), _state(q, "q")), dtype=float)
    return j.reshape(4, 2, NQ)


def toe_jdot_qd(params: Mapping[str, float], q, qd) -> np.ndarray:
    """Jdot_i qd, (4, 2): toe acceleration at qdd = 0."""
    f = _derive()["toe_jdot_qd"]
    return np.array(f(as_vector(params), _state(q, "q"), _state(qd, "qd")), dtype=float).reshape(4, 2)


def trunk_com(params: Mapping[str, float], q) -> np.ndarray:
    """r_c of eq. 1 (the two trunk segments only), (2,)."""
    return np.array(_derive()["trunk_com"](as_vector(params), _state(q, "q")), dtype=float).reshape(2)


def com(params: Mapping[str, float], q) -> np.ndarray:
    """Whole-robot centre of mass (legs included), (2,)."""
    return np.array(_derive()["com"](as_vector(params), _state(q, "q")), dtype=float).reshape(2)


def body_positions(params: Mapping[str, float], q) -> np.ndarray:
    """CoM x, y and absolute angle of each body in BODY_NAMES order, (10, 3)."""
    return np.array(_derive()["body_positions"](as_vector(params), _state(q, "q")), dtype=float)


def energy(params: Mapping[str, float], q, qd) -> Tuple[float, float]:
    """(T, V): kinetic energy from the body velocities, potential incl. the spring."""
    d = _derive()
    pv = as_vector(params)
    kinetic = (d["kinetic_rotors"](_pv_rotors(params), _state(q, "q"), _state(qd, "qd")) if _rotors(params)
               else d["kinetic"](pv, _state(q, "q"), _state(qd, "qd")))
    return float(kinetic), float(d["potential"](pv, _state(q, "q")))
