//! The joint-space inertia matrix M(q) of eq. 8 by a composite-rigid-body pass.
//!
//! From `T = 1/2 sum_b (m_b |v_b|^2 + J_b omega_b^2)` with body CoM Jacobians
//! `J_b` and angular-velocity rows `s_b`:
//!
//! ```text
//! M = sum_b m_b J_b^T J_b + J_b s_b^T s_b
//! ```
//! For two angle coordinates i, j with the body of j in the subtree of the body of i:
//! `M_ij = sum_{k in sub(j)} m_k (r_k - O_i).(r_k - O_j) + J_k = I_j + (O_j - O_i).h_j`,
//! where `h_j = sum m_k (r_k - O_j)` and `I_j = sum m_k |r_k - O_j|^2 + J_k` are the
//! subtree's first and second moments about its joint O_j. The base rows are
//! `M_00 = M_11 = m_tot`, `M_0j = -h_j.y`, `M_1j = h_j.x`; bodies on different
//! branches couple through zero. A joint's reflected rotor inertia (MuJoCo's
//! `armature`, [`Model::armature`]) adds to its diagonal entry only: `M_kk += a_k`.

use crate::kinematics::{Kinematics, MatQ};
use crate::model::{with_ancestor_pairs, Model, NB, NQ, PARENT};

/// Write M(q) into `m` (positions of `kin` must be current).
pub fn mass_matrix_into(model: &Model, kin: &Kinematics, m: &mut MatQ) {
    mass_matrix_into_slice(model, kin, m.as_mut_slice());
}

/// Write M(q) into a slice of 144 entries (M is symmetric, so row- and column-major
/// storage are the same).
///
/// # Panics
/// If `out.len() != 144`.
#[inline]
pub fn mass_matrix_into_slice(model: &Model, kin: &Kinematics, out: &mut [f64]) {
    assert_eq!(
        out.len(),
        NQ * NQ,
        "mass matrix storage must have 144 entries"
    );
    // Subtree mass, first moment (x, y) and second moment of each body about its origin.
    let mut mass = [0.0; NB];
    let mut hx = [0.0; NB];
    let mut hy = [0.0; NB];
    let mut second = [0.0; NB];
    for b in 0..NB {
        let r = kin.com[b] - kin.origin[b];
        mass[b] = model.mass[b];
        hx[b] = model.mass[b] * r.x;
        hy[b] = model.mass[b] * r.y;
        second[b] = model.mass[b] * (r.x * r.x + r.y * r.y) + model.inertia[b];
    }
    // Bodies are numbered parents first, so a reverse sweep sees children before parents.
    for b in (1..NB).rev() {
        let p = PARENT[b];
        let dx = kin.origin[b].x - kin.origin[p].x;
        let dy = kin.origin[b].y - kin.origin[p].y;
        let mb = mass[b];
        mass[p] += mb;
        second[p] += second[b] + 2.0 * (dx * hx[b] + dy * hy[b]) + mb * (dx * dx + dy * dy);
        hx[p] += hx[b] + mb * dx;
        hy[p] += hy[b] + mb * dy;
    }
    out.fill(0.0);
    out[0] = mass[0];
    out[NQ + 1] = mass[0];
    for j in 0..NB {
        let dj = Model::dof_of_body(j);
        out[dj * NQ] = -hy[j];
        out[dj] = -hy[j];
        out[dj * NQ + 1] = hx[j];
        out[NQ + dj] = hx[j];
    }
    // Every ancestor angle i of j couples with j: I_j + (O_j - O_i) . h_j, written out
    // for the 27 (ancestor-or-self, body) pairs of the constant tree so that every
    // index is a constant.
    macro_rules! couple {
        ($(($i:literal, $j:literal)),*) => { $(
            {
                const DI: usize = Model::dof_of_body($i);
                const DJ: usize = Model::dof_of_body($j);
                let v = second[$j]
                    + (kin.origin[$j].x - kin.origin[$i].x) * hx[$j]
                    + (kin.origin[$j].y - kin.origin[$i].y) * hy[$j];
                out[DJ * NQ + DI] = v;
                out[DI * NQ + DJ] = v;
            }
        )* };
    }
    with_ancestor_pairs!(couple);
    // rotor inertias on the diagonal (adding 0.0 to a positive entry leaves its bits)
    for k in 3..NQ {
        out[k * NQ + k] += model.armature[k];
    }
}

/// M(q), 12 x 12, symmetric positive definite.
pub fn mass_matrix(model: &Model, kin: &Kinematics) -> MatQ {
    let mut m = MatQ::zeros();
    mass_matrix_into(model, kin, &mut m);
    m
}
