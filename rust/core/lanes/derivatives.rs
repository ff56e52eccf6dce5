//! Exact derivatives of inverse and forward dynamics of [`LANES`] states at once, by an
//! analytical recursion of the planar tree (no tangent numbers): `dtau/dq`, `dtau/dqd`
//! and `dtau/dqdd = M` of inverse dynamics, and `dqdd/dq = -M^-1 dtau/dq`,
//! `dqdd/dqd = -M^-1 dtau/dqd`, `dqdd/du = M^-1 B` of forward dynamics with one
//! tree-sparse `L^T D L` of M per state ([`super::forward_dynamics`]) reused for all
//! 28 columns. The toe forces are held fixed, as in
//! [`crate::inverse_dynamics_derivatives`](mod@crate::inverse_dynamics_derivatives).
//!
//! Turning the angle coordinate of body `i` by `d` rotates its subtree rigidly about the
//! joint `O_i`: every relative position and every relative acceleration `a_b - a_O_i` in it
//! turns by `d` (the rates do not change), and the toe forces stay. With, per subtree
//! `i` (`sub(i)`), the first moment `h_i = sum m_b (r_b - O_i)`, the relative force
//! `R_i = sum m_b (a_b - a_O_i)`, the toe moment arm `L_i = sum_t (P_t - O_i) . lambda_t`
//! and `w_i = a_O_i + g e_y`:
//!
//! ```text
//! d tau_j / d q_i = L_j - h_j . w_i                          j in sub(i)
//! d tau_i / d q_j = L_j - h_j . w_j + (O_j - O_i) . R_j      j in sub(i)
//! d (tau_x, tau_y) / d q_i = perp(R_i) = (-R_i.y, R_i.x)
//! ```
//! A rate `qd_i` adds to the rates of `sub(i)`, and `d a_b / d qd_i = 2 perp(v_b - v_O_i)`
//! there; with `P_i = sum m_b (v_b - v_O_i)` and `K_i = sum m_b (r_b - O_i).(v_b - v_O_i)`:
//!
//! ```text
//! d tau_j / d qd_i = 2 (K_j + h_j . (v_O_j - v_O_i))         j in sub(i)
//! d tau_i / d qd_j = 2 (K_j + (O_j - O_i) . P_j)             j in sub(i)
//! d (tau_x, tau_y) / d qd_i = 2 perp(P_i)
//! ```
//! Bodies on different branches couple through zero, as do the base position and
//! velocity; the spine spring adds `k_s` to `d tau_3 / d q_3`; the rotor inertias
//! ([`Model::armature`]) are constant in `q` and `qd` and sit on M's diagonal. The subtree
//! sums are one backward sweep (children first): for a child `b` of `p` at `d = O_b -
//! O_p`, `dv = v_O_b - v_O_p`, `da = a_O_b - a_O_p`,
//!
//! ```text
//! h_p += h_b + m_b d        P_p += P_b + m_b dv      R_p += R_b + m_b da
//! K_p += K_b + h_b . dv + d . P_b + m_b d . dv      L_p += L_b + d . lambda_b
//! ```
//! (`m_b`, `lambda_b`: the subtree's mass and toe-force sum). The results agree with the
//! tangent pass of the scalar path to round-off; `tests/derivatives.rs` checks it.

// index-heavy numeric kernels (the index form follows the equations); the kernels take
// the three outputs as separate slices
#![allow(clippy::needless_range_loop, clippy::too_many_arguments)]

use rayon::prelude::*;

use super::dynamics_terms::terms;
use super::forward_dynamics::{accelerations, generalized_torque, LaneLdl};
use super::{splat, F, LANES};
use crate::error::{check_result, Error, Result};
use crate::model::{with_ancestor_pairs, Model, NB, NQ, NTOE, NU, PARENT, ROOT};

/// The quantities of one forward and one backward sweep of the lanes (origins and
/// velocities relative to the base joint; subtree sums about each joint).
struct Sweep {
    sn: [F; NB],
    cs: [F; NB],
    ox: [F; NB],
    oy: [F; NB],
    vx: [F; NB],
    vy: [F; NB],
    /// `w = a_O + g e_y`.
    wx: [F; NB],
    wy: [F; NB],
    hx: [F; NB],
    hy: [F; NB],
    px: [F; NB],
    py: [F; NB],
    k: [F; NB],
    rx: [F; NB],
    ry: [F; NB],
    lam: [F; NB],
}

#[inline(always)]
fn sweep(
    model: &Model,
    qv: &[F; NQ],
    vv: &[F; NQ],
    av: &[F; NQ],
    fv: Option<&[F; 2 * NTOE]>,
) -> Sweep {
    let psi = super::absolute(qv);
    let om = super::absolute(vv);
    let al = super::absolute(av);
    let (sn, cs) = super::sin_cos(&psi);
    let z = [splat(0.0); NB];
    let (mut ox, mut oy, mut vx, mut vy, mut wx, mut wy) = (z, z, z, z, z, z);
    let (mut dx, mut dy, mut dvx, mut dvy, mut dax, mut day) = (z, z, z, z, z, z);
    let g = model.params.g;
    for b in 0..NB {
        let p = PARENT[b];
        if p == ROOT {
            for l in 0..LANES {
                wx[b][l] = av[0][l];
                wy[b][l] = av[1][l] + g;
            }
            continue;
        }
        let o = model.joint_offset[b];
        for l in 0..LANES {
            let (c, s, w, a) = (cs[p][l], sn[p][l], om[p][l], al[p][l]);
            let (ow, w2) = (o * w, w * w);
            dx[b][l] = o * c;
            dy[b][l] = o * s;
            dvx[b][l] = -(ow * s);
            dvy[b][l] = ow * c;
            dax[b][l] = o * (-(a * s) - w2 * c);
            day[b][l] = o * (a * c - w2 * s);
            ox[b][l] = ox[p][l] + dx[b][l];
            oy[b][l] = oy[p][l] + dy[b][l];
            vx[b][l] = vx[p][l] + dvx[b][l];
            vy[b][l] = vy[p][l] + dvy[b][l];
            wx[b][l] = wx[p][l] + dax[b][l];
            wy[b][l] = wy[p][l] + day[b][l];
        }
    }
    // each body's own terms about its origin (its CoM at c e_b: K_b = 0)
    let mut mass = model.mass;
    let (mut hx, mut hy, mut px, mut py) = (z, z, z, z);
    let (mut k, mut rx, mut ry, mut lam) = (z, z, z, z);
    let (mut lx, mut ly) = (z, z);
    for b in 0..NB {
        let (m, c) = (model.mass[b], model.com_offset[b]);
        for l in 0..LANES {
            let (ex, ey, w, a) = (cs[b][l], sn[b][l], om[b][l], al[b][l]);
            let (cx, cy) = (c * ex, c * ey);
            hx[b][l] = m * cx;
            hy[b][l] = m * cy;
            let mcw = m * c * w;
            px[b][l] = -(mcw * ey);
            py[b][l] = mcw * ex;
            let (mc, w2) = (m * c, w * w);
            rx[b][l] = mc * (-(a * ey) - w2 * ex);
            ry[b][l] = mc * (a * ex - w2 * ey);
        }
    }
    if let Some(f) = fv {
        for t in 0..NTOE {
            let b = model.toe_body[t];
            let d = model.toe_offset[t];
            for l in 0..LANES {
                let (fx, fy) = (f[2 * t][l], f[2 * t + 1][l]);
                lam[b][l] += d * (cs[b][l] * fx + sn[b][l] * fy);
                lx[b][l] += fx;
                ly[b][l] += fy;
            }
        }
    }
    for b in (1..NB).rev() {
        let p = PARENT[b];
        let mb = mass[b];
        mass[p] += mb;
        for l in 0..LANES {
            let (ddx, ddy) = (dx[b][l], dy[b][l]);
            let (vdx, vdy) = (dvx[b][l], dvy[b][l]);
            k[p][l] += k[b][l]
                + (hx[b][l] * vdx + hy[b][l] * vdy)
                + (ddx * px[b][l] + ddy * py[b][l])
                + mb * (ddx * vdx + ddy * vdy);
            px[p][l] += px[b][l] + mb * vdx;
            py[p][l] += py[b][l] + mb * vdy;
            hx[p][l] += hx[b][l] + mb * ddx;
            hy[p][l] += hy[b][l] + mb * ddy;
            rx[p][l] += rx[b][l] + mb * dax[b][l];
            ry[p][l] += ry[b][l] + mb * day[b][l];
            lam[p][l] += lam[b][l] + (ddx * lx[b][l] + ddy * ly[b][l]);
            lx[p][l] += lx[b][l];
            ly[p][l] += ly[b][l];
        }
    }
    Sweep {
        sn,
        cs,
        ox,
        oy,
        vx,
        vy,
        wx,
        wy,
        hx,
        hy,
        px,
        py,
        k,
        rx,
        ry,
        lam,
    }
}

/// `dtau/dq` and `dtau/dqd` of the lanes, column-major (`[c][r]` = `d tau_r / d x_c`).
struct Columns {
    dq: [[F; NQ]; NQ],
    dqd: [[F; NQ]; NQ],
}

#[inline(always)]
fn columns(model: &Model, s: &Sweep) -> Columns {
    let mut dq = [[splat(0.0); NQ]; NQ];
    let mut dqd = [[splat(0.0); NQ]; NQ];
    // L_j - h_j . w_j of every body j (the column j, rows of j and its ancestors)
    let mut own = [splat(0.0); NB];
    for j in 0..NB {
        let c = Model::dof_of_body(j);
        for l in 0..LANES {
            own[j][l] = s.lam[j][l] - (s.hx[j][l] * s.wx[j][l] + s.hy[j][l] * s.wy[j][l]);
            dq[c][0][l] = -s.ry[j][l];
            dq[c][1][l] = s.rx[j][l];
            dqd[c][0][l] = -2.0 * s.py[j][l];
            dqd[c][1][l] = 2.0 * s.px[j][l];
        }
    }
    macro_rules! pairs {
        ($(($i:literal, $j:literal)),*) => { $(
            {
                const DI: usize = Model::dof_of_body($i);
                const DJ: usize = Model::dof_of_body($j);
                for l in 0..LANES {
                    if DI == DJ {
                        dq[DI][DI][l] = own[$j][l];
                        dqd[DI][DI][l] = 2.0 * s.k[$j][l];
                    } else {
                        // column i (an ancestor), row j
                        dq[DI][DJ][l] = s.lam[$j][l]
                            - (s.hx[$j][l] * s.wx[$i][l] + s.hy[$j][l] * s.wy[$i][l]);
                        dqd[DI][DJ][l] = 2.0
                            * (s.k[$j][l]
                                + (s.hx[$j][l] * (s.vx[$j][l] - s.vx[$i][l])
                                    + s.hy[$j][l] * (s.vy[$j][l] - s.vy[$i][l])));
                        // column j, row i
                        let (ex, ey) = (s.ox[$j][l] - s.ox[$i][l], s.oy[$j][l] - s.oy[$i][l]);
                        dq[DJ][DI][l] = own[$j][l] + (ex * s.rx[$j][l] + ey * s.ry[$j][l]);
                        dqd[DJ][DI][l] =
                            2.0 * (s.k[$j][l] + (ex * s.px[$j][l] + ey * s.py[$j][l]));
                    }
                }
            }
        )* };
    }
    with_ancestor_pairs!(pairs);
    let (k_s, c_s) = (model.params.k_s, model.params.c_s);
    for l in 0..LANES {
        dq[3][3][l] += k_s;
    }
    if c_s != 0.0 {
        // the spine damper c_s qd_3
        for l in 0..LANES {
            dqd[3][3][l] += c_s;
        }
    }
    Columns { dq, dqd }
}

/// Write lanes `0..n` of the column-major `x` (C columns of 12) as `n` row-major 12 x C
/// blocks.
#[inline(always)]
fn store_columns<const C: usize>(x: &[[F; NQ]; C], n: usize, out: &mut [f64]) {
    for l in 0..n {
        let o = &mut out[l * NQ * C..(l + 1) * NQ * C];
        for r in 0..NQ {
            for c in 0..C {
                o[r * C + c] = x[c][r][l];
            }
        }
    }
}

/// Write M of lanes `0..n` (row-major 144 blocks) with the operations of
/// [`crate::mass_matrix::mass_matrix_into_slice`] on the positions of
/// [`crate::kinematics::Kinematics::update_positions`] (the CoM offset as `com - origin`,
/// absolute origins), so that every entry has the bits of the single-state M.
#[inline(always)]
fn store_mass_matrix(model: &Model, qv: &[F; NQ], s: &Sweep, n: usize, out: &mut [f64]) {
    let (ox, oy) = super::origins(model, qv, &s.sn, &s.cs);
    let z = [splat(0.0); NB];
    let (mut hx, mut hy, mut second) = (z, z, z);
    for b in 0..NB {
        let (m, c) = (model.mass[b], model.com_offset[b]);
        for l in 0..LANES {
            let rx = (ox[b][l] + c * s.cs[b][l]) - ox[b][l];
            let ry = (oy[b][l] + c * s.sn[b][l]) - oy[b][l];
            hx[b][l] = m * rx;
            hy[b][l] = m * ry;
            second[b][l] = m * (rx * rx + ry * ry) + model.inertia[b];
        }
    }
    let mut mass = model.mass;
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
    for l in 0..n {
        let mo = &mut out[l * NQ * NQ..(l + 1) * NQ * NQ];
        mo.fill(0.0);
        mo[0] = mass[0];
        mo[NQ + 1] = mass[0];
        for j in 0..NB {
            let dj = Model::dof_of_body(j);
            mo[dj * NQ] = -hy[j][l];
            mo[dj] = -hy[j][l];
            mo[dj * NQ + 1] = hx[j][l];
            mo[NQ + dj] = hx[j][l];
        }
        macro_rules! couple {
            ($(($i:literal, $j:literal)),*) => { $(
                {
                    const DI: usize = Model::dof_of_body($i);
                    const DJ: usize = Model::dof_of_body($j);
                    let v = second[$j][l]
                        + (ox[$j][l] - ox[$i][l]) * hx[$j][l]
                        + (oy[$j][l] - oy[$i][l]) * hy[$j][l];
                    mo[DJ * NQ + DI] = v;
                    mo[DI * NQ + DJ] = v;
                }
            )* };
        }
        with_ancestor_pairs!(couple);
        for k in 3..NQ {
            mo[k * NQ + k] += model.armature[k];
        }
    }
}

super::dispatch! {
    /// `dtau/dq`, `dtau/dqd`, `dtau/dqdd = M` for `n <= LANES` states: `q`, `qd`, `qdd`
    /// hold `n` rows of 12, `forces` (if given) `n` rows of 8; `dq`, `dqd`, `dqdd` get `n`
    /// row-major 12 x 12 blocks (M with the bits of [`crate::mass_matrix()`]).
    pub fn inverse_dynamics_derivatives_lanes => id_kernel(model: &Model, q: &[f64], qd: &[f64], qdd: &[f64], forces: Option<&[f64]>, dq: &mut [f64], dqd: &mut [f64], dqdd: &mut [f64]) -> ()
}

#[inline(always)]
fn id_kernel(
    model: &Model,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
    forces: Option<&[f64]>,
    dq: &mut [f64],
    dqd: &mut [f64],
    dqdd: &mut [f64],
) {
    let n = q.len() / NQ;
    debug_assert!((1..=LANES).contains(&n));
    let qv: [F; NQ] = super::load(q, n);
    let vv: [F; NQ] = super::load(qd, n);
    let av: [F; NQ] = super::load(qdd, n);
    let fv: Option<[F; 2 * NTOE]> = forces.map(|f| super::load(f, n));
    let s = sweep(model, &qv, &vv, &av, fv.as_ref());
    let c = columns(model, &s);
    store_columns(&c.dq, n, dq);
    store_columns(&c.dqd, n, dqd);
    store_mass_matrix(model, &qv, &s, n, dqdd);
}

super::dispatch! {
    /// `dqdd/dq`, `dqdd/dqd` (row-major 12 x 12 blocks) and `dqdd/du` (12 x 8) for
    /// `n <= LANES` states: `q`, `qd` hold `n` rows of 12, `u` and `forces` (if given) `n`
    /// rows of 8. Returns the mask of the states (bit l = row l) whose M is not positive
    /// definite; their blocks are not meaningful.
    pub fn forward_dynamics_derivatives_lanes => fd_kernel(model: &Model, q: &[f64], qd: &[f64], u: &[f64], forces: Option<&[f64]>, dq: &mut [f64], dqd: &mut [f64], du: &mut [f64]) -> u32
}

#[inline(always)]
fn fd_kernel(
    model: &Model,
    q: &[f64],
    qd: &[f64],
    u: &[f64],
    forces: Option<&[f64]>,
    dq: &mut [f64],
    dqd: &mut [f64],
    du: &mut [f64],
) -> u32 {
    let n = q.len() / NQ;
    debug_assert!((1..=LANES).contains(&n));
    let qv: [F; NQ] = super::load(q, n);
    let vv: [F; NQ] = super::load(qd, n);
    let uv: [F; NU] = super::load(u, n);
    let fv: Option<[F; 2 * NTOE]> = forces.map(|f| super::load(f, n));
    let (qdd, bad, _) = accelerations(model, &qv, &vv, &generalized_torque(&uv), fv.as_ref());
    let mut ldl = LaneLdl::mass_matrix(model, &terms(model, &qv, &vv));
    let bad = bad | ldl.factor();
    let s = sweep(model, &qv, &vv, &qdd, fv.as_ref());
    let mut c = columns(model, &s);
    // columns 0, 1 (base position and velocity) are zero, and so are their solutions
    for col in 2..NQ {
        for x in [&mut c.dq[col], &mut c.dqd[col]] {
            for v in x.iter_mut() {
                for l in 0..LANES {
                    v[l] = -v[l];
                }
            }
            ldl.solve(x);
        }
    }
    let mut b = [[splat(0.0); NQ]; NU];
    for (k, col) in b.iter_mut().enumerate() {
        col[4 + k] = splat(1.0);
        ldl.solve(col);
    }
    store_columns(&c.dq, n, dq);
    store_columns(&c.dqd, n, dqd);
    store_columns(&b, n, du);
    bad & ((1 << n) - 1)
}

/// Rows handed to one rayon task at least (a multiple of [`LANES`]).
const ROWS_PER_TASK: usize = 4 * LANES;

/// Call `f(first_row, rows, blocks)` for the blocks of at most [`LANES`] rows of the three
/// outputs (row widths `widths`), in parallel over tasks of [`ROWS_PER_TASK`] rows for
/// more than two tasks' rows, and check each row written for finiteness
/// ([`Error::NonFinite`] of `what`); returns the error of the lowest failing row, wrapped
/// in [`Error::InRow`].
pub(crate) fn for_each_block3<G>(
    what: &'static str,
    outs: [&mut [f64]; 3],
    widths: [usize; 3],
    n: usize,
    f: G,
) -> Result<()>
where
    G: Fn(usize, usize, [&mut [f64]; 3]) -> std::result::Result<(), (usize, Error)> + Sync + Send,
{
    for k in 0..3 {
        if outs[k].len() != n * widths[k] {
            return Err(Error::arg(
                "out",
                format!(
                    "output {k} has {} entries, expected {}",
                    outs[k].len(),
                    n * widths[k]
                ),
            ));
        }
    }
    let [a, b, c] = outs;
    let run =
        |start: usize, a: &mut [f64], b: &mut [f64], c: &mut [f64]| -> Option<(usize, Error)> {
            let rows = a.len() / widths[0];
            let mut k = 0;
            while k < rows {
                let w = LANES.min(rows - k);
                let (ba, bb, bc) = (
                    &mut a[k * widths[0]..(k + w) * widths[0]],
                    &mut b[k * widths[1]..(k + w) * widths[1]],
                    &mut c[k * widths[2]..(k + w) * widths[2]],
                );
                if let Err(e) = f(start + k, w, [&mut *ba, &mut *bb, &mut *bc]) {
                    return Some(e);
                }
                for r in 0..w {
                    for (x, wd) in [(&*ba, widths[0]), (&*bb, widths[1]), (&*bc, widths[2])] {
                        if let Err(e) = check_result(what, &x[r * wd..(r + 1) * wd]) {
                            return Some((start + k + r, e));
                        }
                    }
                }
                k += w;
            }
            None
        };
    let first = if n > 2 * ROWS_PER_TASK {
        a.par_chunks_mut(ROWS_PER_TASK * widths[0])
            .zip(b.par_chunks_mut(ROWS_PER_TASK * widths[1]))
            .zip(c.par_chunks_mut(ROWS_PER_TASK * widths[2]))
            .enumerate()
            .filter_map(|(t, ((a, b), c))| run(t * ROWS_PER_TASK, a, b, c))
            .min_by_key(|(i, _)| *i)
    } else {
        run(0, a, b, c)
    };
    match first {
        None => Ok(()),
        Some((row, error)) => Err(Error::InRow {
            row,
            error: Box::new(error),
        }),
    }
}
