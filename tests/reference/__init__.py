"""Independent reference models of the flexspine 12-DOF planar quadruped.

These modules rebuild the model of ``docs/model.md`` (sections 1-4) without using any
flexspine code, so that the Rust core can be checked against them:

* :mod:`tests.reference.sympy_model`     - Lagrange's equations from L = T - V (SymPy).
* :mod:`tests.reference.pinocchio_model` - the same multibody in Pinocchio.
* :mod:`tests.reference.mujoco_model`    - the same multibody as MJCF (benchmark peer).

A parameter set is a plain ``dict`` with exactly the keys of :data:`PARAM_NAMES`.
``c_*`` is the centre of mass's distance from the body's proximal joint along the
body axis (rod default ``l / 2``), ``J_*`` the inertia about the centre of mass
(rod default ``m l^2 / 12``). All four legs share ``m1, m2, l1, l2, c1, c2, J1, J2``.
:func:`bqr3_params` fills the BQR3 values of the paper's Table 4.
"""

from __future__ import annotations

import math
from typing import Dict, List, Mapping, Optional

PARAM_NAMES = (
    "m_bB", "m_bF", "m1", "m2",
    "l_bB", "l_bF", "l1", "l2",
    "g", "k_s",
    "c_bB", "c_bF", "c1", "c2",
    "J_bB", "J_bF", "J1", "J2",
)

#: BQR3, paper Table 4 (docs/model.md section 3).
BQR3_TABLE4 = {
    "m_bB": 10.72, "m_bF": 16.08, "m1": 2.6, "m2": 0.81,
    "l_bB": 0.24, "l_bF": 0.36, "l1": 0.42, "l2": 0.42,
}

#: (mass key, length key, CoM-offset key, inertia key) of the four body kinds.
BODY_KINDS = (
    ("m_bB", "l_bB", "c_bB", "J_bB"),
    ("m_bF", "l_bF", "c_bF", "J_bF"),
    ("m1", "l1", "c1", "J1"),
    ("m2", "l2", "c2", "J2"),
)


#: Optional keys of a parameter set: the reflected rotor inertia (MuJoCo's ``armature``)
#: of each joint, coordinates 3..11 [kg m^2], default 0. It adds ``a_k`` to M's diagonal
#: and ``a_k qd_k^2 / 2`` to T (the rotor turning with the joint rate, geared).
ARMATURE_NAMES = tuple("armature_" + n for n in (
    "phi_S", "a_hFL", "a_kFL", "a_hFR", "a_kFR", "a_hBL", "a_kBL", "a_hBR", "a_kBR"))


def armature_vector(params: Mapping[str, float]) -> List[float]:
    """The nine rotor inertias of ``params`` in the order of :data:`ARMATURE_NAMES` (0 if absent)."""
    return [float(params.get(k, 0.0)) for k in ARMATURE_NAMES]


def make_params(base: Mapping[str, float], **overrides: Optional[float]) -> Dict[str, float]:
    """Complete a parameter set: fill ``g`` (9.81), ``k_s`` (0) and the rod defaults.

    ``base`` must hold the eight masses and lengths; ``overrides`` may set any key
    of :data:`PARAM_NAMES` (``None`` means "use the default").
    """
    p: Dict[str, Optional[float]] = {k: None for k in PARAM_NAMES}
    p.update({"g": 9.81, "k_s": 0.0})
    for key, value in list(base.items()) + list(overrides.items()):
        if key not in PARAM_NAMES:
            raise ValueError(f"unknown parameter {key!r}; valid names are {PARAM_NAMES}")
        if value is not None:
            p[key] = float(value)
    for mkey, lkey, ckey, jkey in BODY_KINDS:
        m, length = p[mkey], p[lkey]
        if m is None or length is None:
            raise ValueError(f"parameters {mkey!r} and {lkey!r} are required")
        if p[ckey] is None:
            p[ckey] = length / 2.0
        if p[jkey] is None:
            p[jkey] = m * length ** 2 / 12.0
    out = {k: float(v) for k, v in p.items()}  # type: ignore[arg-type]
    for k, v in out.items():
        if not math.isfinite(v):
            raise ValueError(f"parameter {k!r} must be finite, got {v}")
    return out


def bqr3_params(**overrides: Optional[float]) -> Dict[str, float]:
    """BQR3 of Table 4 with rod defaults, ``g = 9.81``, ``k_s = 0`` unless overridden."""
    return make_params(BQR3_TABLE4, **overrides)


def as_vector(params: Mapping[str, float]) -> List[float]:
    """The parameter values in the order of :data:`PARAM_NAMES`."""
    missing = [k for k in PARAM_NAMES if k not in params]
    if missing:
        raise ValueError(f"parameter set lacks {missing}")
    return [float(params[k]) for k in PARAM_NAMES]


def random_states(n: int, seed: int):
    """(Q, QD, QDD, U, F): n seeded states shared by the reference tests and the peer
    benchmark: base position uniform in [-1, 1] m, angles in [-pi, pi], rates in [-5, 5],
    accelerations in [-20, 20], torques in [-50, 50] N m, toe forces in [-300, 300] N."""
    import numpy as np

    rng = np.random.default_rng(seed)
    Q = np.empty((n, 12))
    Q[:, :2] = rng.uniform(-1.0, 1.0, (n, 2))
    Q[:, 2:] = rng.uniform(-np.pi, np.pi, (n, 10))
    QD = rng.uniform(-5.0, 5.0, (n, 12))
    QDD = rng.uniform(-20.0, 20.0, (n, 12))
    U = rng.uniform(-50.0, 50.0, (n, 8))
    F = rng.uniform(-300.0, 300.0, (n, 4, 2))
    return Q, QD, QDD, U, F
