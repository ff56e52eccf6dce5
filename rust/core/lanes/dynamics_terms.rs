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
//! - M's diagonal holds the joints' rotor inertias ([`Model::armature`]).
//!
//! The results agree with the scalar functions to round-off (the sums are grouped
//! differently); `tests/core.rs` checks it.

use super::{splat, F, LANES};
use crate::model::{with_ancestor_pairs, Model, NB, NQ, PARENT, ROOT};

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

/// The per-lane quantities M, C and G are read from: the joint origins, the axes, the
/// subtree moments about each joint and the centripetal Newton-Euler sweep.
pub(crate) struct Terms {
    /// Whole-robot mass (the same for every lane).
    pub mass: f64,
    /// Joint origins.
    pub ox: [F; NB],
    pub oy: [F; NB],
    /// Body axes `e(psi_b) = (cs, sn)`.
    pub cs: [F; NB],
    pub sn: [F; NB],
    /// Subtree first moments `h_b` and second moments `I_b` about each body's origin.
    pub hx: [F; NB],
    pub hy: [F; NB],
    pub second: [F; NB],
    /// Subtree force and moment about each joint of the `qdd = 0`, no-gravity sweep:
    /// `C_x = fx[0]`, `C_y = fy[0]`, `C_angle(b) = nm[b]`.
    pub fx: [F; NB],
    pub fy: [F; NB],
    pub nm: [F; NB],
}

/// [`Terms`] of the lanes `qv`, `vv` (coordinate-major).
#[inline(always)]
pub(crate) fn terms(model: &Model, qv: &[F; NQ], vv: &[F; NQ]) -> Terms {
    terms_of(model, qv, vv, true)
}

/// [`Terms`] of the lanes `qv`, `vv`; without `with_velocities` only the positions and
/// moments (what M needs), with `fx`, `fy`, `nm` left zero.
#[inline(always)]
pub(crate) fn terms_of(model: &Model, qv: &[F; NQ], vv: &[F; NQ], with_velocities: bool) -> Terms {
    // absolute angles
    let psi = super::absolute(qv);
    let (sn, cs) = super::sin_cos(&psi);
    let (ox, oy) = super::origins(model, qv, &sn, &cs);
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
            second[p][l] +=
                second[b][l] + 2.0 * (dx * hx[b][l] + dy * hy[b][l]) + mb * (dx * dx + dy * dy);
            hx[p][l] += hx[b][l] + mb * dx;
            hy[p][l] += hy[b][l] + mb * dy;
        }
    }
    let (mut fx, mut fy, mut nm) = ([splat(0.0); NB], [splat(0.0); NB], [splat(0.0); NB]);
    if with_velocities {
        centripetal(model, vv, (&ox, &oy, &cs, &sn), (&mut fx, &mut fy, &mut nm));
    }
    // built as the last expression, in the caller's slot (a Terms assembled first and then
    // mutated was copied whole, 3 kB a call)
    Terms {
        mass: mass[0],
        ox,
        oy,
        cs,
        sn,
        hx,
        hy,
        second,
        fx,
        fy,
        nm,
    }
}

/// The `qdd = 0`, no-gravity Newton-Euler sweep of the lanes' velocities `vv` into the
/// `fx`, `fy`, `nm` of [`Terms`] at the joint origins and axes `(ox, oy, cs, sn)`: the
/// centripetal accelerations `-omega_a^2 (P - O_a)` of the bodies above each body, their
/// forces and moments.
#[allow(clippy::type_complexity)]
#[inline(always)]
fn centripetal(
    model: &Model,
    vv: &[F; NQ],
    (ox, oy, cs, sn): (&[F; NB], &[F; NB], &[F; NB], &[F; NB]),
    (fx, fy, nm): (&mut [F; NB], &mut [F; NB], &mut [F; NB]),
) {
    let om = super::absolute(vv);
    // centripetal accelerations (qdd = 0) and the Newton-Euler sweep for C
    let mut ax = [splat(0.0); NB];
    let mut ay = [splat(0.0); NB];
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
}

/// Calls `$f!(di, dj, i, j)` (coordinates and bodies) for every coupling of M between an
/// ancestor-or-self body `i` and body `j`, `v = I_j + (O_j - O_i) . h_j` computed by the caller.
macro_rules! coupling {
    ($t:expr, $l:expr, $i:expr, $j:expr) => {
        $t.second[$j][$l]
            + ($t.ox[$j][$l] - $t.ox[$i][$l]) * $t.hx[$j][$l]
            + ($t.oy[$j][$l] - $t.oy[$i][$l]) * $t.hy[$j][$l]
    };
}
pub(super) use coupling;

/// G of lane `l`: `g h_b.x` per angle, `m_tot g` for y_hB, `k_s phi_S` in row 3.
#[inline(always)]
pub(crate) fn gravity_lane(model: &Model, t: &Terms, phi_s: f64, l: usize, go: &mut [f64]) {
    let g = model.params.g;
    go[0] = 0.0;
    go[1] = t.mass * g;
    for j in 0..NB {
        go[Model::dof_of_body(j)] = g * t.hx[j][l];
    }
    go[3] += model.params.k_s * phi_s;
}

super::dispatch! {
    /// M, C, G for `n <= LANES` states: `q`, `qd` hold `n` rows of 12; `m_out` `n` blocks of
    /// 144, `c_out` and `g_out` `n` rows of 12. Unused lanes compute on copies of the first
    /// state and are not written.
    pub fn dynamics_terms_lanes => kernel(model: &Model, q: &[f64], qd: &[f64], m_out: &mut [f64], c_out: &mut [f64], g_out: &mut [f64]) -> ()
}

#[inline(always)]
fn kernel(
    model: &Model,
    q: &[f64],
    qd: &[f64],
    m_out: &mut [f64],
    c_out: &mut [f64],
    g_out: &mut [f64],
) {
    let n = q.len() / NQ;
    debug_assert!((1..=LANES).contains(&n));
    let qv: [F; NQ] = super::load(q, n);
    let vv: [F; NQ] = super::load(qd, n);
    let t = terms(model, &qv, &vv);
    // write the n real lanes
    for l in 0..n {
        let mo = &mut m_out[l * NQ * NQ..(l + 1) * NQ * NQ];
        for &k in STRUCTURAL_ZEROS.iter() {
            mo[k] = 0.0;
        }
        mo[0] = t.mass;
        mo[NQ + 1] = t.mass;
        let co = &mut c_out[l * NQ..(l + 1) * NQ];
        co[0] = t.fx[0][l];
        co[1] = t.fy[0][l];
        for j in 0..NB {
            let dj = Model::dof_of_body(j);
            mo[dj * NQ] = -t.hy[j][l];
            mo[dj] = -t.hy[j][l];
            mo[dj * NQ + 1] = t.hx[j][l];
            mo[NQ + dj] = t.hx[j][l];
            co[dj] = t.nm[j][l];
        }
        gravity_lane(model, &t, qv[3][l], l, &mut g_out[l * NQ..(l + 1) * NQ]);
        macro_rules! couple {
            ($(($i:literal, $j:literal)),*) => { $(
                {
                    const DI: usize = Model::dof_of_body($i);
                    const DJ: usize = Model::dof_of_body($j);
                    let v = coupling!(t, l, $i, $j);
                    mo[DJ * NQ + DI] = v;
                    mo[DI * NQ + DJ] = v;
                }
            )* };
        }
        with_ancestor_pairs!(couple);
        // rotor inertias on the diagonal (adding 0.0 to a positive entry leaves its bits)
        for k in 3..NQ {
            mo[k * NQ + k] += model.armature[k];
        }
    }
}
