//! M(q), C(q, qd) and G(q) of [`LANES`] states at once, in structure-of-arrays form:
//! every quantity of the scalar algorithms becomes a `[f64; LANES]`, so each arithmetic
//! operation runs on several states with one vector instruction and the long dependency
//! chains of the tree sweeps of different states overlap. The batched
//! [`crate::batch::dynamics_terms_batch`] runs on this kernel.
//!
//! The equations are those of [`crate::mass_matrix`](mod@crate::mass_matrix), [`crate::bias`] and
//! [`crate::inverse_dynamics`](mod@crate::inverse_dynamics), specialised to what M, C and G need:
//!
//! - G is the subtree first moment that M already needs: `G_angle(b) = g h_b.x`,
//!   `G_y = m_tot g`, `G_x = 0`, plus `k_s phi_S` in row 3.
//! - C needs no linear velocities: with `qdd = 0` a point's acceleration is the sum of the
//!   centripetal terms `-omega_a^2 (P - O_a)` of the bodies above it, and the Newton-Euler
//!   backward sweep of those forces gives `C`.
//!
//! The results agree with the scalar functions to round-off (the sums are grouped
//! differently); `tests/core.rs` checks it.

use crate::model::{with_ancestor_pairs, Model, NB, NQ, PARENT, ROOT};
use crate::trig::sin_cos_array;

/// States per kernel call.
pub const LANES: usize = 4;

/// Entries of M (row-major index) that are zero for every state: pairs of coordinates
/// on different branches, and x_hB-y_hB. Written explicitly instead of clearing all 144.
const STRUCTURAL_ZEROS: [usize; N_ZEROS] = structural_zeros();
const N_ZEROS: usize = count_zeros();

const fn coupled(i: usize, j: usize) -> bool {
    // coordinate i is an ancestor of j (or equal) in the coordinate tree of linalg::DOF_PARENT
    let mut k = j;
    loop {
        if k == i {
            return true;
        }
        if k == 0 {
            return false;
        }
        k = crate::linalg::DOF_PARENT[k];
    }
}

const fn is_zero(i: usize, j: usize) -> bool {
    (i == 0 && j == 1) || (i == 1 && j == 0) || !(coupled(i, j) || coupled(j, i))
}

const fn count_zeros() -> usize {
    let mut n = 0;
    let mut k = 0;
    while k < NQ * NQ {
        if is_zero(k / NQ, k % NQ) {
            n += 1;
        }
        k += 1;
    }
    n
}

const fn structural_zeros() -> [usize; N_ZEROS] {
    let mut out = [0; N_ZEROS];
    let (mut n, mut k) = (0, 0);
    while k < NQ * NQ {
        if is_zero(k / NQ, k % NQ) {
            out[n] = k;
            n += 1;
        }
        k += 1;
    }
    out
}

type F = [f64; LANES];

#[inline(always)]
fn splat(x: f64) -> F {
    [x; LANES]
}

/// M, C, G for `n <= LANES` states: `q`, `qd` hold `n` rows of 12; `m_out` `n` blocks of
/// 144, `c_out` and `g_out` `n` rows of 12. Unused lanes compute on copies of the first
/// state and are not written.
pub fn dynamics_terms_lanes(
    model: &Model,
    q: &[f64],
    qd: &[f64],
    m_out: &mut [f64],
    c_out: &mut [f64],
    g_out: &mut [f64],
) {
    let n = q.len() / NQ;
    debug_assert!(n >= 1 && n <= LANES);
    // transpose to coordinate-major lanes
    let mut qv = [splat(0.0); NQ];
    let mut vv = [splat(0.0); NQ];
    for l in 0..LANES {
        let src = if l < n { l } else { 0 };
        for k in 0..NQ {
            qv[k][l] = q[src * NQ + k];
            vv[k][l] = qd[src * NQ + k];
        }
    }
    // absolute angles and angular velocities
    let mut psi = [splat(0.0); NB];
    let mut om = [splat(0.0); NB];
    for b in 0..NB {
        let p = PARENT[b];
        let d = Model::dof_of_body(b);
        for l in 0..LANES {
            if p == ROOT {
                psi[b][l] = qv[2][l];
                om[b][l] = vv[2][l];
            } else {
                psi[b][l] = psi[p][l] + qv[d][l];
                om[b][l] = om[p][l] + vv[d][l];
            }
        }
    }
    let mut flat = [0.0; NB * LANES];
    for b in 0..NB {
        flat[b * LANES..(b + 1) * LANES].copy_from_slice(&psi[b]);
    }
    let (mut sf, mut cf) = ([0.0; NB * LANES], [0.0; NB * LANES]);
    sin_cos_array(&flat, &mut sf, &mut cf);
    let mut sn = [splat(0.0); NB];
    let mut cs = [splat(0.0); NB];
    for b in 0..NB {
        sn[b].copy_from_slice(&sf[b * LANES..(b + 1) * LANES]);
        cs[b].copy_from_slice(&cf[b * LANES..(b + 1) * LANES]);
    }
    // joint origins
    let mut ox = [splat(0.0); NB];
    let mut oy = [splat(0.0); NB];
    for b in 0..NB {
        let p = PARENT[b];
        let o = model.joint_offset[b];
        for l in 0..LANES {
            if p == ROOT {
                ox[b][l] = qv[0][l];
                oy[b][l] = qv[1][l];
            } else {
                ox[b][l] = ox[p][l] + o * cs[p][l];
                oy[b][l] = oy[p][l] + o * sn[p][l];
            }
        }
    }
    // subtree mass, first and second moments about each body's origin (mass_matrix.rs)
    let mut mass = model.mass;
    let mut hx = [splat(0.0); NB];
    let mut hy = [splat(0.0); NB];
    let mut second = [splat(0.0); NB];
    for b in 0..NB {
        let (m, c) = (model.mass[b], model.com_offset[b]);
        for l in 0..LANES {
            let (rx, ry) = (c * cs[b][l], c * sn[b][l]);
            hx[b][l] = m * rx;
            hy[b][l] = m * ry;
            second[b][l] = m * (rx * rx + ry * ry) + model.inertia[b];
        }
    }
    for b in (1..NB).rev() {
        let p = PARENT[b];
        let mb = mass[b];
        mass[p] += mb;
        for l in 0..LANES {
            let dx = ox[b][l] - ox[p][l];
            let dy = oy[b][l] - oy[p][l];
            second[p][l] += second[b][l] + 2.0 * (dx * hx[b][l] + dy * hy[b][l]) + mb * (dx * dx + dy * dy);
            hx[p][l] += hx[b][l] + mb * dx;
            hy[p][l] += hy[b][l] + mb * dy;
        }
    }
    // centripetal accelerations (qdd = 0) and the Newton-Euler sweep for C
    let mut ax = [splat(0.0); NB];
    let mut ay = [splat(0.0); NB];
    let mut fx = [splat(0.0); NB];
    let mut fy = [splat(0.0); NB];
    let mut nm = [splat(0.0); NB];
    for b in 0..NB {
        let p = PARENT[b];
        let (o, c, m) = (model.joint_offset[b], model.com_offset[b], model.mass[b]);
        for l in 0..LANES {
            let (a0x, a0y) = if p == ROOT {
                (0.0, 0.0)
            } else {
                let k = o * om[p][l] * om[p][l];
                (ax[p][l] - k * cs[p][l], ay[p][l] - k * sn[p][l])
            };
            ax[b][l] = a0x;
            ay[b][l] = a0y;
            let k = c * om[b][l] * om[b][l];
            let (acx, acy) = (a0x - k * cs[b][l], a0y - k * sn[b][l]);
            fx[b][l] = m * acx;
            fy[b][l] = m * acy;
            // moment about the origin of the force at the CoM (r = c axis); alpha = 0
            nm[b][l] = c * (cs[b][l] * fy[b][l] - sn[b][l] * fx[b][l]);
        }
    }
    for b in (1..NB).rev() {
        let p = PARENT[b];
        for l in 0..LANES {
            let dx = ox[b][l] - ox[p][l];
            let dy = oy[b][l] - oy[p][l];
            nm[p][l] += nm[b][l] + dx * fy[b][l] - dy * fx[b][l];
            fx[p][l] += fx[b][l];
            fy[p][l] += fy[b][l];
        }
    }
    // write the n real lanes
    let g = model.params.g;
    let k_s = model.params.k_s;
    for l in 0..n {
        let mo = &mut m_out[l * NQ * NQ..(l + 1) * NQ * NQ];
        for &k in STRUCTURAL_ZEROS.iter() {
            mo[k] = 0.0;
        }
        mo[0] = mass[0];
        mo[NQ + 1] = mass[0];
        let co = &mut c_out[l * NQ..(l + 1) * NQ];
        let go = &mut g_out[l * NQ..(l + 1) * NQ];
        co[0] = fx[0][l];
        co[1] = fy[0][l];
        go[0] = 0.0;
        go[1] = mass[0] * g;
        for j in 0..NB {
            let dj = Model::dof_of_body(j);
            mo[dj * NQ] = -hy[j][l];
            mo[dj] = -hy[j][l];
            mo[dj * NQ + 1] = hx[j][l];
            mo[NQ + dj] = hx[j][l];
            co[dj] = nm[j][l];
            go[dj] = g * hx[j][l];
        }
        go[3] += k_s * qv[3][l];
        macro_rules! couple {
            ($(($i:literal, $j:literal)),*) => { $(
                {
                    const DI: usize = Model::dof_of_body($i);
                    const DJ: usize = Model::dof_of_body($j);
                    let v = second[$j][l] + (ox[$j][l] - ox[$i][l]) * hx[$j][l] + (oy[$j][l] - oy[$i][l]) * hy[$j][l];
                    mo[DJ * NQ + DI] = v;
                    mo[DI * NQ + DJ] = v;
                }
            )* };
        }
        with_ancestor_pairs!(couple);
    }
}
