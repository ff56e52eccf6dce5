//! Unconstrained forward dynamics of [`LANES`] states at once,
//! `qdd = M^-1 (B u + sum_i J_i^T lambda_i - C - G)` (the equations of
//! [`crate::forward_dynamics`](mod@crate::forward_dynamics)): M, C and G from the fused
//! kernel's subtree moments and centripetal sweep ([`super::dynamics_terms`]), then the
//! tree-sparse `M = L^T D L` of [`crate::linalg`] and its two triangular solves, with
//! every entry of the factor a lane vector.
//!
//! The factor is held compactly: `d[k]` the diagonal and `l[k][a]` the entry of row k in
//! the column of its a-th ancestor (`linalg::ANCESTORS[k][a]`), the only non-zeros of L,
//! with the reciprocals `1 / d[k]` the solves multiply by.

use super::dynamics_terms::{coupling, terms, Terms};
use super::{failed_lanes, splat, F, LANES};
use crate::linalg::{for_each_coordinate, ANCESTORS, DEPTH, MAX_DEPTH};
use crate::model::{with_ancestor_pairs, Model, NB, NQ, NTOE, NU, PARENT, ROOT};

/// Position of coordinate `i` in the ancestor list of coordinate `k`.
const fn ancestor_index(k: usize, i: usize) -> usize {
    let mut a = 0;
    while ANCESTORS[k][a] != i {
        a += 1;
    }
    a
}

/// The tree-sparse `L^T D L` factor of the mass matrices of the lanes (before
/// [`LaneLdl::factor`], M itself in the same compact layout).
#[derive(Clone, Copy)]
pub(crate) struct LaneLdl {
    pub(crate) d: [F; NQ],
    pub(crate) l: [[F; MAX_DEPTH]; NQ],
    /// `1 / d` after [`LaneLdl::factor`] (the factorisation's own reciprocals): the
    /// solves multiply by them instead of dividing, a vector division being about ten
    /// times a multiplication's cost, some 120 of them in a constrained evaluation.
    dinv: [F; NQ],
}

impl LaneLdl {
    /// M of the lanes (its lower triangle in the compact layout) from [`Terms`], the
    /// joints' rotor inertias ([`Model::armature`]) on its diagonal.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // index-heavy numeric kernel: the index form follows the equations
    pub(crate) fn mass_matrix(model: &Model, t: &Terms) -> Self {
        let mut d = [splat(0.0); NQ];
        let mut l = [[splat(0.0); MAX_DEPTH]; NQ];
        d[0] = splat(t.mass);
        d[1] = splat(t.mass);
        for b in 0..NB {
            let k = Model::dof_of_body(b);
            let n = DEPTH[k];
            // the last two ancestors of every angle are y_hB (1) and x_hB (0)
            for ln in 0..LANES {
                l[k][n - 2][ln] = t.hx[b][ln];
                l[k][n - 1][ln] = -t.hy[b][ln];
            }
        }
        macro_rules! couple {
            ($(($i:literal, $j:literal)),*) => { $(
                {
                    const DI: usize = Model::dof_of_body($i);
                    const DJ: usize = Model::dof_of_body($j);
                    for ln in 0..LANES {
                        let v = coupling!(t, ln, $i, $j);
                        if DI == DJ {
                            d[DJ][ln] = v;
                        } else {
                            l[DJ][ancestor_index(DJ, DI)][ln] = v;
                        }
                    }
                }
            )* };
        }
        with_ancestor_pairs!(couple);
        // rotor inertias (adding 0.0 to a positive pivot leaves its bits)
        for k in 3..NQ {
            let a = model.armature[k];
            for ln in 0..LANES {
                d[k][ln] += a;
            }
        }
        LaneLdl {
            d,
            l,
            dinv: [splat(0.0); NQ],
        }
    }

    /// Factor in place (the order of operations of [`crate::linalg::factor_in_place`]);
    /// returns the mask of lanes whose M is not positive definite (a pivot not > 0 or not
    /// finite; also a lane whose pivots' sum overflows, left to the scalar path).
    #[inline(always)]
    #[allow(clippy::needless_range_loop, clippy::reversed_empty_ranges)] // index-heavy kernel; the root coordinate's macro instance has an empty ancestor loop
    pub(crate) fn factor(&mut self) -> u32 {
        let (d, l, dinv) = (&mut self.d, &mut self.l, &mut self.dinv);
        macro_rules! eliminate {
            ($k:literal) => {{
                const K: usize = $k;
                const N: usize = DEPTH[K];
                let mut inv = splat(0.0);
                for ln in 0..LANES {
                    let hkk = d[K][ln];
                    inv[ln] = 1.0 / hkk;
                }
                dinv[K] = inv;
                for a in 0..N {
                    let i = ANCESTORS[K][a];
                    let mut s = splat(0.0);
                    for ln in 0..LANES {
                        s[ln] = l[K][a][ln] * inv[ln];
                    }
                    for ln in 0..LANES {
                        d[i][ln] -= s[ln] * l[K][a][ln];
                    }
                    // the ancestors of i are the rest of K's list
                    for jj in a + 1..N {
                        for ln in 0..LANES {
                            l[i][jj - a - 1][ln] -= s[ln] * l[K][jj][ln];
                        }
                    }
                    l[K][a] = s;
                }
            }};
        }
        for_each_coordinate!(rev eliminate);
        // the pivots are the final d (a coordinate's entry is not changed after its
        // elimination: only its ancestors', eliminated later), tested once after the sweep
        // with two reductions that vectorise (per-lane tests inside the sweep were a fifth of
        // the kernel): the smallest pivot must be > 0 and their sum finite (a NaN or an
        // infinite pivot makes the sum NaN or infinite; a sum that overflows only flags the
        // lane for the scalar path)
        let (mut lo, mut sum) = (splat(f64::INFINITY), splat(0.0));
        for k in 0..NQ {
            for ln in 0..LANES {
                let pivot = d[k][ln];
                lo[ln] = if pivot < lo[ln] { pivot } else { lo[ln] };
                sum[ln] += pivot;
            }
        }
        failed_lanes(std::array::from_fn(|ln| {
            lo[ln] > 0.0 && sum[ln] < f64::INFINITY
        }))
    }

    /// `a^T M^-1 a` of every lane (as [`crate::linalg::inverse_quadratic_form`]: half a
    /// solve, then `sum_i y_i^2 / D_i`, with the reciprocals of the factorisation).
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // index-heavy numeric kernel: the index form follows the equations
    pub(crate) fn quadratic_form(&self, a: &[F; NQ]) -> F {
        let mut b = *a;
        self.back(&mut b);
        let mut v = splat(0.0);
        for i in 0..NQ {
            for ln in 0..LANES {
                v[ln] += b[i][ln] * b[i][ln] * self.dinv[i][ln];
            }
        }
        v
    }

    /// `b <- L^-T b`.
    #[inline(always)]
    fn back(&self, b: &mut [F; NQ]) {
        let l = &self.l;
        macro_rules! back {
            ($i:literal) => {{
                const I: usize = $i;
                for a in 0..DEPTH[I] {
                    let j = ANCESTORS[I][a];
                    for ln in 0..LANES {
                        b[j][ln] -= l[I][a][ln] * b[I][ln];
                    }
                }
            }};
        }
        for_each_coordinate!(rev back);
    }

    /// Overwrite `b` with `M^-1 b` (the order of [`crate::linalg::solve_in_place`], with
    /// `* (1 / D_i)` for its `/ D_i`: within an ulp of it per entry).
    #[inline(always)]
    pub(crate) fn solve(&self, b: &mut [F; NQ]) {
        let (dinv, l) = (&self.dinv, &self.l);
        self.back(b);
        for i in 0..NQ {
            for ln in 0..LANES {
                b[i][ln] *= dinv[i][ln];
            }
        }
        macro_rules! forward {
            ($i:literal) => {{
                const I: usize = $i;
                for a in 0..DEPTH[I] {
                    let j = ANCESTORS[I][a];
                    for ln in 0..LANES {
                        b[I][ln] -= l[I][a][ln] * b[j][ln];
                    }
                }
            }};
        }
        for_each_coordinate!(up forward);
    }
}

/// `tau - C - G - c_s qd_3 e_3` of the lanes from their [`Terms`] (G: `m_tot g` for y_hB,
/// `g h_b.x` per angle, `k_s phi_S` in row 3; the spine damper `c_s qd_3`).
#[inline(always)]
pub(crate) fn bias_rhs(
    model: &Model,
    t: &Terms,
    qv: &[F; NQ],
    vv: &[F; NQ],
    tau: &[F; NQ],
) -> [F; NQ] {
    let g = model.params.g;
    let mut rhs = [splat(0.0); NQ];
    for ln in 0..LANES {
        rhs[0][ln] = tau[0][ln] - t.fx[0][ln];
        rhs[1][ln] = tau[1][ln] - t.fy[0][ln] - t.mass * g;
    }
    for b in 0..NB {
        let k = Model::dof_of_body(b);
        for ln in 0..LANES {
            rhs[k][ln] = tau[k][ln] - t.nm[b][ln] - g * t.hx[b][ln];
        }
    }
    for ln in 0..LANES {
        rhs[3][ln] -= model.params.k_s * qv[3][ln];
    }
    if model.params.c_s != 0.0 {
        let d = damper_lanes(model.params.c_s, vv[3]);
        for ln in 0..LANES {
            rhs[3][ln] -= d[ln];
        }
    }
    rhs
}

/// The spine damper's force `c_s qd_3` of the lanes (`v3`: their spine rates), out of line
/// and by value: the undamped model's hot kernels (`c_s = 0`) keep their code, and no array
/// of theirs escapes to memory.
#[cold]
#[inline(never)]
pub(crate) fn damper_lanes(c_s: f64, v3: F) -> F {
    let mut d = splat(0.0);
    for ln in 0..LANES {
        d[ln] = c_s * v3[ln];
    }
    d
}

/// qdd of the lanes `qv`, `vv` (coordinate-major) for the generalised input force `tau`
/// and optional toe forces `fv` (rows 2t, 2t + 1: toe t's (x, y)); returns qdd, the
/// mask of lanes whose M is not positive definite, and the [`Terms`] (positions) of
/// the lanes.
#[inline(always)]
pub(crate) fn accelerations(
    model: &Model,
    qv: &[F; NQ],
    vv: &[F; NQ],
    tau: &[F; NQ],
    fv: Option<&[F; 2 * NTOE]>,
) -> ([F; NQ], u32, Terms) {
    let t = terms(model, qv, vv);
    let mut rhs = bias_rhs(model, &t, qv, vv, tau);
    if let Some(f) = fv {
        // J_i^T lambda_i: (lambda_x, lambda_y) on the base rows, perp(P_i - O_a) . lambda_i
        // on the angle of every body a on the path to the toe's shank
        for toe in 0..NTOE {
            let b = model.toe_body[toe];
            let dl = model.toe_offset[toe];
            for ln in 0..LANES {
                let (fx, fy) = (f[2 * toe][ln], f[2 * toe + 1][ln]);
                let px = t.ox[b][ln] + dl * t.cs[b][ln];
                let py = t.oy[b][ln] + dl * t.sn[b][ln];
                rhs[0][ln] += fx;
                rhs[1][ln] += fy;
                let mut a = b;
                loop {
                    let k = Model::dof_of_body(a);
                    rhs[k][ln] += -(py - t.oy[a][ln]) * fx + (px - t.ox[a][ln]) * fy;
                    if PARENT[a] == ROOT {
                        break;
                    }
                    a = PARENT[a];
                }
            }
        }
    }
    let mut ldl = LaneLdl::mass_matrix(model, &t);
    let bad = ldl.factor();
    ldl.solve(&mut rhs);
    (rhs, bad, t)
}

/// `B u` of the lanes: `u` in rows 4..11.
#[inline(always)]
pub(crate) fn generalized_torque(uv: &[F; NU]) -> [F; NQ] {
    let mut tau = [splat(0.0); NQ];
    tau[4..].copy_from_slice(uv);
    tau
}

super::dispatch! {
    /// qdd for `n <= LANES` states: `q`, `qd`, `out` hold `n` rows of 12, `u` `n` rows of
    /// 8, `forces` (if given) `n` rows of 8. Returns the mask of the states (bit l = row l)
    /// whose M is not positive definite; their rows of `out` are not meaningful.
    pub fn forward_dynamics_lanes => kernel(model: &Model, q: &[f64], qd: &[f64], u: &[f64], forces: Option<&[f64]>, out: &mut [f64]) -> u32
}

#[inline(always)]
fn kernel(
    model: &Model,
    q: &[f64],
    qd: &[f64],
    u: &[f64],
    forces: Option<&[f64]>,
    out: &mut [f64],
) -> u32 {
    let n = q.len() / NQ;
    debug_assert!((1..=LANES).contains(&n));
    let qv: [F; NQ] = super::load(q, n);
    let vv: [F; NQ] = super::load(qd, n);
    let uv: [F; NU] = super::load(u, n);
    let fv: Option<[F; 2 * NTOE]> = forces.map(|f| super::load(f, n));
    let (qdd, bad, _) = accelerations(model, &qv, &vv, &generalized_torque(&uv), fv.as_ref());
    super::store(&qdd, n, out);
    bad & ((1 << n) - 1)
}
