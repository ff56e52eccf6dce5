//! Inverse dynamics by a recursive Newton-Euler pass: the generalised force
//!
//! ```text
//! tau = M(q) qdd + C(q, qd) + G(q) - sum_i J_i(q)^T lambda_i          (eq. 8)
//! ```
//! Forward sweep: body accelerations (kinematics). Each body then needs the force
//! `F_b = m_b (a_b + g e_y)` and moment `n_b = J_b alpha_b`; a toe force lambda_i
//! applied at P_i is subtracted. Backward sweep: subtree force `F^c` and moment about
//! each joint `N^c_j = sum (r_k - O_j) x F_k + n_k`; then `tau_0, tau_1 = F^c_root`,
//! `tau_angle(j) = N^c_j` (the planar `J^T F` with Jacobian columns `perp(r - O_j)`),
//! and the spine spring adds `k_s phi_S` to row 3 (`G = dV/dq`).

use crate::kinematics::{cross, Kinematics, VecQ, V2};
use crate::model::{Model, NB, NTOE, ROOT};

/// Which parts of eq. 8 to include in one Newton-Euler pass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RneaTerms {
    /// Include gravity (the `m g y` part of G).
    pub gravity: bool,
    /// Include the spine spring (`k_s phi_S` in row 3 of G).
    pub spring: bool,
}

/// Newton-Euler pass on kinematics whose velocities and accelerations are current.
/// `toe_forces[i]` is the ground force on toe i (zero for toes off the ground).
pub fn rnea_from_kinematics(
    model: &Model,
    kin: &Kinematics,
    phi_s: f64,
    toe_forces: Option<&[V2; NTOE]>,
    terms: RneaTerms,
) -> VecQ {
    let g = if terms.gravity { model.params.g } else { 0.0 };
    let mut force = [V2::zeros(); NB];
    let mut moment = [0.0; NB]; // about each body's own origin
    for b in 0..NB {
        let f = model.mass[b] * (kin.a_com[b] + V2::new(0.0, g));
        force[b] = f;
        moment[b] = cross(kin.com[b] - kin.origin[b], f) + model.inertia[b] * kin.alpha[b];
    }
    if let Some(tf) = toe_forces {
        for t in 0..NTOE {
            let b = model.toe_body[t];
            force[b] -= tf[t];
            moment[b] -= cross(kin.toe[t] - kin.origin[b], tf[t]);
        }
    }
    for b in (1..NB).rev() {
        let p = model.parent[b];
        debug_assert!(p != ROOT);
        let (fb, nb) = (force[b], moment[b]);
        force[p] += fb;
        moment[p] += nb + cross(kin.origin[b] - kin.origin[p], fb);
    }
    let mut tau = VecQ::zeros();
    tau[0] = force[0].x;
    tau[1] = force[0].y;
    for b in 0..NB {
        tau[Model::dof_of_body(b)] = moment[b];
    }
    if terms.spring {
        tau[3] += model.params.k_s * phi_s;
    }
    tau
}

/// `tau = M qdd + C + G - sum J_i^T lambda_i` at `(q, qd, qdd)`.
pub fn inverse_dynamics(
    model: &Model,
    q: &VecQ,
    qd: &VecQ,
    qdd: &VecQ,
    toe_forces: Option<&[V2; NTOE]>,
) -> VecQ {
    let mut kin = Kinematics::at_velocity(model, q, qd);
    kin.update_accelerations(model, qdd);
    rnea_from_kinematics(model, &kin, q[3], toe_forces, RneaTerms { gravity: true, spring: true })
}
