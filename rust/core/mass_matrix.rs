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
//! branches couple through zero.

use crate::kinematics::{Kinematics, MatQ, V2};
use crate::model::{Model, NB, ROOT};

/// Composite (subtree) moments of every body about its own origin.
#[derive(Debug, Clone, Copy)]
struct Composite {
    mass: [f64; NB],
    first: [V2; NB],
    second: [f64; NB],
}

fn composites(model: &Model, kin: &Kinematics) -> Composite {
    let mut c = Composite { mass: [0.0; NB], first: [V2::zeros(); NB], second: [0.0; NB] };
    for b in 0..NB {
        let r = kin.com[b] - kin.origin[b];
        c.mass[b] = model.mass[b];
        c.first[b] = model.mass[b] * r;
        c.second[b] = model.mass[b] * r.norm_squared() + model.inertia[b];
    }
    // Bodies are numbered parents first, so a reverse sweep sees children before parents.
    for b in (1..NB).rev() {
        let p = model.parent[b];
        debug_assert!(p != ROOT);
        let d = kin.origin[b] - kin.origin[p];
        let (mb, hb, ib) = (c.mass[b], c.first[b], c.second[b]);
        c.mass[p] += mb;
        c.first[p] += hb + mb * d;
        c.second[p] += ib + 2.0 * d.dot(&hb) + mb * d.norm_squared();
    }
    c
}

/// Write M(q) into `m` (positions of `kin` must be current).
pub fn mass_matrix_into(model: &Model, kin: &Kinematics, m: &mut MatQ) {
    let c = composites(model, kin);
    m.fill(0.0);
    m[(0, 0)] = c.mass[0];
    m[(1, 1)] = c.mass[0];
    for j in 0..NB {
        let dj = Model::dof_of_body(j);
        let h = c.first[j];
        m[(0, dj)] = -h.y;
        m[(1, dj)] = h.x;
        m[(dj, 0)] = -h.y;
        m[(dj, 1)] = h.x;
        // Walk from j up to the root: every ancestor angle couples with j.
        let mut i = j;
        loop {
            let di = Model::dof_of_body(i);
            let v = c.second[j] + (kin.origin[j] - kin.origin[i]).dot(&h);
            m[(di, dj)] = v;
            m[(dj, di)] = v;
            if model.parent[i] == ROOT {
                break;
            }
            i = model.parent[i];
        }
    }
}

/// M(q), 12 x 12, symmetric positive definite.
pub fn mass_matrix(model: &Model, kin: &Kinematics) -> MatQ {
    let mut m = MatQ::zeros();
    mass_matrix_into(model, kin, &mut m);
    m
}
