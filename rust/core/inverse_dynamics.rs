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
//! the spine spring adds `k_s phi_S` to row 3 (`G = dV/dq`) and the spine damper
//! `c_s qd_3` (docs/damper.md). A joint's reflected
//! rotor inertia `a_k` ([`Model::armature`], the diagonal it adds to M) adds `a_k qdd_k`
//! to row k ([`inverse_dynamics`]; the pass itself is the bodies' part).

use crate::kinematics::{Kinematics, VecQ, V2};
use crate::model::{Model, NB, NQ, NTOE, PARENT, ROOT};

/// Which parts of eq. 8 to include in one Newton-Euler pass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RneaTerms {
    /// Include gravity (the `m g y` part of G).
    pub gravity: bool,
    /// Include the spine spring (`k_s phi_S` in row 3 of G) and damper (`c_s qd_3` in
    /// row 3, from the kinematics' [`Kinematics::spine_rate`]).
    pub spring: bool,
}

/// Newton-Euler pass on kinematics whose velocities and accelerations are current.
/// `toe_forces[i]` is the ground force on toe i (zero for toes off the ground).
#[inline]
#[allow(clippy::needless_range_loop)] // index-heavy numeric kernel: the index form follows the equations
pub fn rnea_from_kinematics(
    model: &Model,
    kin: &Kinematics,
    phi_s: f64,
    toe_forces: Option<&[V2; NTOE]>,
    terms: RneaTerms,
) -> VecQ {
    let g = if terms.gravity { model.params.g } else { 0.0 };
    let mut fx = [0.0; NB];
    let mut fy = [0.0; NB];
    let mut n = [0.0; NB]; // moment about each body's own origin
    for b in 0..NB {
        let m = model.mass[b];
        fx[b] = m * kin.a_com[b].x;
        fy[b] = m * (kin.a_com[b].y + g);
        let (rx, ry) = (
            kin.com[b].x - kin.origin[b].x,
            kin.com[b].y - kin.origin[b].y,
        );
        n[b] = rx * fy[b] - ry * fx[b] + model.inertia[b] * kin.alpha[b];
    }
    if let Some(tf) = toe_forces {
        for t in 0..NTOE {
            let b = model.toe_body[t];
            let (lx, ly) = (tf[t].x, tf[t].y);
            fx[b] -= lx;
            fy[b] -= ly;
            let (rx, ry) = (
                kin.toe[t].x - kin.origin[b].x,
                kin.toe[t].y - kin.origin[b].y,
            );
            n[b] -= rx * ly - ry * lx;
        }
    }
    for b in (1..NB).rev() {
        let p = PARENT[b];
        debug_assert!(p != ROOT);
        let (dx, dy) = (
            kin.origin[b].x - kin.origin[p].x,
            kin.origin[b].y - kin.origin[p].y,
        );
        n[p] += n[b] + dx * fy[b] - dy * fx[b];
        fx[p] += fx[b];
        fy[p] += fy[b];
    }
    let mut tau = VecQ::zeros();
    tau[0] = fx[0];
    tau[1] = fy[0];
    for b in 0..NB {
        tau[Model::dof_of_body(b)] = n[b];
    }
    if terms.spring {
        tau[3] += model.params.k_s * phi_s;
        add_damper_torque(model, kin.spine_rate, &mut tau[3]);
    }
    tau
}

/// Add the spine damper's generalised force `c_s qd_3` to row 3 (`tau3`). A zero `c_s`
/// adds nothing (not even a signed zero), so a model without damper keeps every bit.
#[inline]
pub fn add_damper_torque(model: &Model, spine_rate: f64, tau3: &mut f64) {
    let c = model.params.c_s;
    if c != 0.0 {
        *tau3 += c * spine_rate;
    }
}

/// `tau = M qdd + C + G + c_s qd_3 e_3 - sum J_i^T lambda_i` at `(q, qd, qdd)`.
pub fn inverse_dynamics(
    model: &Model,
    q: &VecQ,
    qd: &VecQ,
    qdd: &VecQ,
    toe_forces: Option<&[V2; NTOE]>,
) -> VecQ {
    let mut kin = Kinematics::at_velocity(model, q, qd);
    kin.update_accelerations(model, qdd);
    let mut tau = rnea_from_kinematics(
        model,
        &kin,
        q[3],
        toe_forces,
        RneaTerms {
            gravity: true,
            spring: true,
        },
    );
    add_rotor_torques(model, qdd.as_slice(), tau.as_mut_slice());
    tau
}

/// Add the rotor inertias' torques `a_k qdd_k` ([`Model::armature`]) to `tau` (12
/// entries): `(M_bodies + diag a) qdd`. A zero `a_k` adds nothing (not even a signed
/// zero), so a model without rotors keeps every bit.
#[inline]
pub fn add_rotor_torques(model: &Model, qdd: &[f64], tau: &mut [f64]) {
    for k in 3..NQ {
        let a = model.armature[k];
        if a != 0.0 {
            tau[k] += a * qdd[k];
        }
    }
}
