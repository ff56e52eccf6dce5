//! Constrained forward dynamics and the projection onto the constraints for [`LANES`]
//! states at once: the equations of [`crate::forward_dynamics::constrained_into`] and
//! [`crate::forward_dynamics::project_into`] with the joint rows eliminated as in
//! [`crate::kkt`], every quantity a lane vector.
//!
//! The lanes share the layout of their constraint sets ([`Layout`]: which rows hold
//! which toe, which coordinates are locked or prescribed); each lane has its own ground
//! points, lock angles, paths, time, state and torques. Per lane the evaluation is
//!
//! 1. M, C, G from the fused kernel ([`super::dynamics_terms`]), the rows
//!    `A`, `Phi`, `dPhi/dt` and `b'' - Adot qd` (toes: `J_i`, `P_i - p`, `J_i qd`,
//!    `-Jdot_i qd = sum_a omega_a^2 (X - O_a)` over the bodies a above the toe);
//! 2. the tree-sparse `L^T D L` of M (for the pivot test's scale `a^T M^-1 a`) and of
//!    `M_FF` (the joint coordinates decoupled), the toe rows' `X_G = M_FF^-1 A_GF^T`,
//!    `S = A_GF X_G` and its Cholesky factor with the scaled pivot test (and, after a
//!    small pivot, the round-off test) of [`crate::linalg::SmallCholesky::factor_scaled`];
//! 3. the solve of [`crate::kkt`]: `x_U = gamma_U`, `y = M_FF^-1 (r_F - M_FU x_U)`,
//!    `S mu_G = gamma_G - A_G y`, `x_F = y_F + X_G mu_G`, `mu_U = (M x - r - A_G^T mu_G)_U`.
//!
//! A lane whose M is not positive definite or whose toe rows fail the pivot test is
//! flagged in [`LaneEval::bad`]: the caller evaluates it again with the scalar functions,
//! which fall back to the general Schur complement or report the error. The results
//! agree with the scalar functions to round-off.

use super::dynamics_terms::{terms_of, Terms};
use super::forward_dynamics::{bias_rhs, LaneLdl};
use super::{failed_lanes, splat, F, LANES};
use crate::constraints::{Constraint, ConstraintSet};
use crate::forward_dynamics::SINGULARITY_TOLERANCE;
use crate::linalg::{pivot_roundoff_test, ANCESTORS, DEPTH, ROUNDOFF_GATE};
use crate::model::{Model, NQ, NTOE, PARENT, ROOT, TOE_BODY};

/// Where entry `(u, c)` of M is held in the compact unfactored [`LaneLdl`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Entry {
    Zero,
    Diagonal,
    /// `l[k][a]`.
    Lower(usize, usize),
}

const fn entry(i: usize, j: usize) -> Entry {
    if i == j {
        return Entry::Diagonal;
    }
    let mut a = 0;
    while a < DEPTH[i] {
        if ANCESTORS[i][a] == j {
            return Entry::Lower(i, a);
        }
        a += 1;
    }
    let mut a = 0;
    while a < DEPTH[j] {
        if ANCESTORS[j][a] == i {
            return Entry::Lower(j, a);
        }
        a += 1;
    }
    Entry::Zero
}

/// Every entry of M by its place in the compact factor.
const ENTRIES: [[Entry; NQ]; NQ] = {
    let mut out = [[Entry::Zero; NQ]; NQ];
    let mut i = 0;
    while i < NQ {
        let mut j = 0;
        while j < NQ {
            out[i][j] = entry(i, j);
            j += 1;
        }
        i += 1;
    }
    out
};

#[inline(always)]
fn m_entry(m: &LaneLdl, i: usize, j: usize) -> Option<&F> {
    match ENTRIES[i][j] {
        Entry::Zero => None,
        Entry::Diagonal => Some(&m.d[i]),
        Entry::Lower(k, a) => Some(&m.l[k][a]),
    }
}

/// The layout of a constraint set that lanes share: its rows, its joint rows
/// `(row, coordinate)` and its held toes `(first row, toe)`, in the order of the set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Layout {
    pub(crate) n: usize,
    unit: [(usize, usize); NQ],
    n_unit: usize,
    toes: [(usize, usize); NTOE],
    n_toes: usize,
    /// Index in the set's items of each joint row and each held toe.
    unit_item: [usize; NQ],
    toe_item: [usize; NTOE],
    /// The coordinates a held toe's rows depend on (base x, y and the angles of the
    /// bodies above the toe): the only non-zeros of its Jacobian.
    path: [[usize; NQ]; NTOE],
    path_len: [usize; NTOE],
    free: [bool; NQ],
}

impl Layout {
    /// The layout of `set`.
    pub(crate) fn of(set: &ConstraintSet) -> Self {
        let mut lay = Layout {
            n: set.n_rows(),
            unit: [(0, 0); NQ],
            n_unit: 0,
            toes: [(0, 0); NTOE],
            n_toes: 0,
            unit_item: [0; NQ],
            toe_item: [0; NTOE],
            path: [[0; NQ]; NTOE],
            path_len: [0; NTOE],
            free: [true; NQ],
        };
        let mut r = 0;
        for (item, c) in set.items().iter().enumerate() {
            match c {
                Constraint::Toe { toe, .. } => {
                    let (k, body) = (lay.n_toes, TOE_BODY[*toe]);
                    lay.toes[k] = (r, *toe);
                    lay.toe_item[k] = item;
                    lay.path[k][..2].copy_from_slice(&[0, 1]);
                    lay.path_len[k] = 2;
                    let mut a = body;
                    loop {
                        lay.path[k][lay.path_len[k]] = Model::dof_of_body(a);
                        lay.path_len[k] += 1;
                        if PARENT[a] == ROOT {
                            break;
                        }
                        a = PARENT[a];
                    }
                    lay.n_toes += 1;
                }
                Constraint::Lock { dof, .. } | Constraint::Path { dof, .. } => {
                    lay.unit[lay.n_unit] = (r, *dof);
                    lay.unit_item[lay.n_unit] = item;
                    lay.free[*dof] = false;
                    lay.n_unit += 1;
                }
            }
            r += c.rows();
        }
        lay
    }
}

/// The inputs of one lane evaluation: time, state, generalised force `tau` (`B u`) and
/// Baumgarte frequency of each lane, and the lane's constraint set (of one [`Layout`]).
pub(crate) struct LaneInput<'s> {
    pub(crate) t: F,
    pub(crate) q: [F; NQ],
    pub(crate) qd: [F; NQ],
    pub(crate) tau: [F; NQ],
    pub(crate) w: F,
    pub(crate) sets: [&'s ConstraintSet; LANES],
}

impl<'s> LaneInput<'s> {
    /// Inputs to be filled, every lane with `set`.
    pub(crate) fn for_set(set: &'s ConstraintSet) -> Self {
        LaneInput {
            t: splat(0.0),
            q: [splat(0.0); NQ],
            qd: [splat(0.0); NQ],
            tau: [splat(0.0); NQ],
            w: splat(0.0),
            sets: [set; LANES],
        }
    }
}

/// What a lane evaluation returns; rows in the order of the constraint set.
pub(crate) struct LaneEval {
    /// qdd (dynamics) or the correction of the coordinates (projection).
    pub(crate) x: [F; NQ],
    /// Multipliers (dynamics) or the correction of the rates (projection).
    pub(crate) y: [F; NQ],
    /// `Phi`, `dPhi/dt` and `A qd` of each row.
    pub(crate) err: [F; NQ],
    pub(crate) err_rate: [F; NQ],
    pub(crate) a_qd: [F; NQ],
    /// Toe heights \[m\].
    pub(crate) toe_y: [F; NTOE],
    /// Kinetic and potential energy \[J\].
    pub(crate) kinetic: F,
    pub(crate) potential: F,
    /// Lanes (bit l) whose M is not positive definite or whose toe rows failed the
    /// pivot test: their results are not meaningful.
    pub(crate) bad: u32,
}

/// The uses of the kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Mode {
    /// qdd, the multipliers and the energy (the evaluation that ends a step).
    Dynamics,
    /// qdd alone (the stages k2, k3, k4 of a step): no multipliers, no energy.
    Stage,
    /// The projection's corrections of q and qd (one factorisation, two solves).
    Projection,
}

super::dispatch! {
    /// One evaluation of [`LANES`] states of one constraint layout (see the module).
    pub(crate) fn evaluate_lanes => kernel(model: &Model, layout: &Layout, inp: &LaneInput, mode: Mode, out: &mut LaneEval) -> ()
}

/// [`kernel_rows`] for the number of toe rows of the layout (a constant in each
/// instance, so that the loops over the toe rows unroll and their arrays have the size used).
#[inline(always)]
fn kernel(model: &Model, layout: &Layout, inp: &LaneInput, mode: Mode, out: &mut LaneEval) {
    match layout.n_toes {
        0 => kernel_rows::<0>(model, layout, inp, mode, out),
        1 => kernel_rows::<2>(model, layout, inp, mode, out),
        2 => kernel_rows::<4>(model, layout, inp, mode, out),
        3 => kernel_rows::<6>(model, layout, inp, mode, out),
        _ => kernel_rows::<8>(model, layout, inp, mode, out),
    }
}

/// The evaluation with `NG = 2 n_toes` toe rows.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // index-heavy numeric kernel: the index form follows the equations
fn kernel_rows<const NG: usize>(
    model: &Model,
    layout: &Layout,
    inp: &LaneInput,
    mode: Mode,
    out: &mut LaneEval,
) {
    let (q, qd) = (&inp.q, &inp.qd);
    let tm = terms_of(model, q, qd, mode != Mode::Projection);
    let mut m = LaneLdl::mass_matrix(model, &tm);
    if mode == Mode::Dynamics {
        energy(model, &tm, &m, q, qd, out);
    }
    let mut toe_x = [splat(0.0); NTOE];
    for toe in 0..NTOE {
        let (b, dl) = (model.toe_body[toe], model.toe_offset[toe]);
        for ln in 0..LANES {
            toe_x[toe][ln] = tm.ox[b][ln] + dl * tm.cs[b][ln];
            out.toe_y[toe][ln] = tm.oy[b][ln] + dl * tm.sn[b][ln];
        }
    }
    if layout.n == 0 {
        // free dynamics: nothing else needs M, so it is factored in place and the
        // right-hand side solved where it is written
        out.x = bias_rhs(model, &tm, q, qd, &inp.tau);
        out.bad = m.factor() | forced_bad();
        m.solve(&mut out.x);
        return;
    }
    let r = match mode {
        Mode::Dynamics | Mode::Stage => bias_rhs(model, &tm, q, qd, &inp.tau),
        Mode::Projection => [splat(0.0); NQ],
    };
    rows_and_solve::<NG>(model, layout, inp, mode, &tm, &m, &toe_x, &r, out);
}

/// T = qd^T M qd / 2 from the compact lower triangle of M (rotor inertias included), V = g sum m_b y_b + k_s phi_S^2 / 2.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // index-heavy numeric kernel: the index form follows the equations
fn energy(model: &Model, tm: &Terms, m: &LaneLdl, q: &[F; NQ], qd: &[F; NQ], out: &mut LaneEval) {
    let mut twice_t = splat(0.0);
    for i in 0..NQ {
        for ln in 0..LANES {
            twice_t[ln] += m.d[i][ln] * qd[i][ln] * qd[i][ln];
        }
        for a in 0..DEPTH[i] {
            let j = ANCESTORS[i][a];
            for ln in 0..LANES {
                twice_t[ln] += 2.0 * m.l[i][a][ln] * qd[i][ln] * qd[j][ln];
            }
        }
    }
    let g = model.params.g;
    for ln in 0..LANES {
        out.kinetic[ln] = 0.5 * twice_t[ln];
        out.potential[ln] = g * (tm.mass * tm.oy[0][ln] + tm.hy[0][ln])
            + 0.5 * model.params.k_s * q[3][ln] * q[3][ln];
    }
}

/// The constraint rows, the factorisations and the solve of the evaluation.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
#[allow(clippy::needless_range_loop)] // index-heavy numeric kernel: the index form follows the equations
fn rows_and_solve<const NG: usize>(
    model: &Model,
    layout: &Layout,
    inp: &LaneInput,
    mode: Mode,
    tm: &Terms,
    m: &LaneLdl,
    toe_x: &[F; NTOE],
    r: &[F; NQ],
    out: &mut LaneEval,
) {
    let (q, qd) = (&inp.q, &inp.qd);
    debug_assert!(layout.n > 0, "a free evaluation is solved by kernel_rows");
    let mut full = *m;
    let mut bad = full.factor();

    // the rows: A of the toes (dense lane rows), Phi, dPhi/dt, b'' - Adot qd, A qd
    let om = super::absolute(qd);
    let ng = NG;
    debug_assert_eq!(NG, 2 * layout.n_toes);
    // A_G, and X_G's right-hand sides A_GF^T (A_G without the joint coordinates) written
    // beside it rather than copied from it afterwards
    let mut ga = [[splat(0.0); NQ]; NG];
    let mut xg = [[splat(0.0); NQ]; NG];
    let mut acc = [splat(0.0); NQ];
    for (g, &(row, toe)) in layout.toes[..layout.n_toes].iter().enumerate() {
        let (b, dl) = (model.toe_body[toe], model.toe_offset[toe]);
        let (px, py) = (toe_x[toe], out.toe_y[toe]);
        ga[2 * g][0] = splat(1.0);
        ga[2 * g + 1][1] = splat(1.0);
        xg[2 * g][0] = splat(1.0);
        xg[2 * g + 1][1] = splat(1.0);
        let (mut vx, mut vy) = (qd[0], qd[1]);
        // -Jdot qd: the centripetal terms, from the toe up to the root
        let (mut jx, mut jy) = (splat(0.0), splat(0.0));
        for ln in 0..LANES {
            let k = dl * om[b][ln] * om[b][ln];
            jx[ln] = -k * tm.cs[b][ln];
            jy[ln] = -k * tm.sn[b][ln];
        }
        let mut a = b;
        loop {
            let d = Model::dof_of_body(a);
            for ln in 0..LANES {
                let cx = -(py[ln] - tm.oy[a][ln]);
                let cy = px[ln] - tm.ox[a][ln];
                ga[2 * g][d][ln] = cx;
                ga[2 * g + 1][d][ln] = cy;
                xg[2 * g][d][ln] = cx;
                xg[2 * g + 1][d][ln] = cy;
                vx[ln] += cx * qd[d][ln];
                vy[ln] += cy * qd[d][ln];
            }
            let p = PARENT[a];
            if p == ROOT {
                break;
            }
            let o = model.joint_offset[a];
            for ln in 0..LANES {
                let k = o * om[p][ln] * om[p][ln];
                jx[ln] -= k * tm.cs[p][ln];
                jy[ln] -= k * tm.sn[p][ln];
            }
            a = p;
        }
        for ln in 0..LANES {
            let point = match &inp.sets[ln].items()[layout.toe_item[g]] {
                Constraint::Toe { point, .. } => *point,
                _ => unreachable!("the lanes share the layout"),
            };
            out.err[row][ln] = px[ln] - point.x;
            out.err[row + 1][ln] = py[ln] - point.y;
            out.err_rate[row][ln] = vx[ln];
            out.err_rate[row + 1][ln] = vy[ln];
            out.a_qd[row][ln] = vx[ln];
            out.a_qd[row + 1][ln] = vy[ln];
            acc[row][ln] = -jx[ln];
            acc[row + 1][ln] = -jy[ln];
        }
    }
    for (k, &(row, dof)) in layout.unit[..layout.n_unit].iter().enumerate() {
        for ln in 0..LANES {
            let (target, rate, accel) = match &inp.sets[ln].items()[layout.unit_item[k]] {
                Constraint::Lock { angle, .. } => (*angle, 0.0, 0.0),
                Constraint::Path { path, .. } => path.eval(inp.t[ln]),
                Constraint::Toe { .. } => unreachable!("the lanes share the layout"),
            };
            out.err[row][ln] = q[dof][ln] - target;
            out.err_rate[row][ln] = qd[dof][ln] - rate;
            out.a_qd[row][ln] = qd[dof][ln];
            acc[row][ln] = accel;
        }
    }

    // M_FF with the joint coordinates decoupled, and the toe rows' X_G, S
    let mut mf = *m;
    for &(_, u) in &layout.unit[..layout.n_unit] {
        mf.d[u] = splat(1.0);
        for a in 0..DEPTH[u] {
            mf.l[u][a] = splat(0.0);
        }
        for k in 0..NQ {
            for a in 0..DEPTH[k] {
                if ANCESTORS[k][a] == u {
                    mf.l[k][a] = splat(0.0);
                }
            }
        }
    }
    bad |= mf.factor();
    let mut scale = [splat(0.0); NG];
    for g in 0..NG {
        scale[g] = full.quadratic_form(&ga[g]);
        for &(_, u) in &layout.unit[..layout.n_unit] {
            xg[g][u] = splat(0.0);
        }
        mf.solve(&mut xg[g]);
    }
    // Cholesky of S = A_GF X_G with the scaled pivot test
    let mut l = [[splat(0.0); NG]; NG];
    let mut linv = [splat(0.0); NG];
    let mut s_diag = [splat(0.0); NG];
    let mut small = 0;
    for j in 0..ng {
        let pj = &layout.path[j / 2][..layout.path_len[j / 2]];
        let sjj = dot(pj, &ga[j], &xg[j]);
        s_diag[j] = sjj;
        let mut d = sjj;
        for k in 0..j {
            for ln in 0..LANES {
                d[ln] -= l[j][k][ln] * l[j][k][ln];
            }
        }
        bad |= failed_lanes(std::array::from_fn(|ln| {
            sjj[ln] > 0.0 && d[ln] > SINGULARITY_TOLERANCE * scale[j][ln] && d[ln] < f64::INFINITY
        }));
        small |= failed_lanes(std::array::from_fn(|ln| !(d[ln] < ROUNDOFF_GATE * sjj[ln])));
        let mut djj = splat(0.0);
        for ln in 0..LANES {
            djj[ln] = d[ln].sqrt();
        }
        l[j][j] = djj;
        for ln in 0..LANES {
            linv[j][ln] = 1.0 / djj[ln];
        }
        for i in j + 1..ng {
            let mut v = dot(
                &layout.path[i / 2][..layout.path_len[i / 2]],
                &ga[i],
                &xg[j],
            );
            for k in 0..j {
                for ln in 0..LANES {
                    v[ln] -= l[i][k][ln] * l[j][k][ln];
                }
            }
            for ln in 0..LANES {
                l[i][j][ln] = v[ln] * linv[j][ln];
            }
        }
    }
    // the round-off test of SmallCholesky::factor_scaled, for the lanes with a small pivot
    if small & !bad != 0 {
        bad |= roundoff_failures(&l, &s_diag, small & !bad);
    }
    let sys = Reduced {
        layout,
        m,
        mf: &mf,
        ga: &ga,
        xg: &xg,
        l: &l,
        linv: &linv,
    };
    match mode {
        Mode::Dynamics | Mode::Stage => {
            let mut gamma = [splat(0.0); NQ];
            for k in 0..layout.n {
                for ln in 0..LANES {
                    let w = inp.w[ln];
                    gamma[k][ln] =
                        acc[k][ln] - 2.0 * w * out.err_rate[k][ln] - w * w * out.err[k][ln];
                }
            }
            (out.x, out.y) = sys.solve(r, &gamma, mode == Mode::Dynamics);
        }
        Mode::Projection => {
            out.x = sys.solve(r, &out.err, false).0;
            out.y = sys.solve(r, &out.err_rate, false).0;
        }
    }
    out.bad = bad | forced_bad();
}

/// The lanes (bits of `lanes`) whose Cholesky factor `l` of S (diagonal `s_diag`) fails
/// [`pivot_roundoff_test`] (rarely needed: kept out of the kernel's body).
#[cold]
#[inline(never)]
fn roundoff_failures<const NG: usize>(l: &[[F; NG]; NG], s_diag: &[F; NG], lanes: u32) -> u32 {
    let mut failed = 0;
    for ln in 0..LANES {
        if lanes >> ln & 1 == 1 {
            let diag: [f64; NQ] = std::array::from_fn(|i| if i < NG { s_diag[i][ln] } else { 0.0 });
            if pivot_roundoff_test(|i, k| l[i][k][ln], &diag, NG).is_err() {
                failed |= 1 << ln;
            }
        }
    }
    failed
}

#[cfg(test)]
thread_local! {
    /// Lanes the kernel reports as flagged on this thread (tests of the scalar fallback).
    pub(crate) static FORCE_BAD: std::cell::Cell<u32> = const { std::cell::Cell::new(0) };
}

#[inline(always)]
fn forced_bad() -> u32 {
    #[cfg(test)]
    return FORCE_BAD.with(|f| f.get());
    #[cfg(not(test))]
    0
}

/// The factored reduced KKT system of the lanes (see the module).
struct Reduced<'a, const NG: usize> {
    layout: &'a Layout,
    /// M, unfactored.
    m: &'a LaneLdl,
    /// `M_FF`, factored.
    mf: &'a LaneLdl,
    /// Toe rows `A_G` and `X_G = M_FF^-1 A_GF^T`.
    ga: &'a [[F; NQ]; NG],
    xg: &'a [[F; NQ]; NG],
    /// Cholesky factor of `S = A_GF X_G`, and the reciprocals of its diagonal (the
    /// solves multiply by them instead of dividing).
    l: &'a [[F; NG]; NG],
    linv: &'a [F; NG],
}

impl<const NG: usize> Reduced<'_, NG> {
    /// `(x, mu)` for the right-hand sides `r` (12) and `gamma` (one per row of the set);
    /// without `multipliers`, `mu` is left zero.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // index-heavy numeric kernel: the index form follows the equations
    fn solve(&self, r: &[F; NQ], gamma: &[F; NQ], multipliers: bool) -> ([F; NQ], [F; NQ]) {
        let (layout, m, mf, ga, xg, l, linv, ng) = (
            self.layout,
            self.m,
            self.mf,
            self.ga,
            self.xg,
            self.l,
            self.linv,
            NG,
        );
        let unit = &layout.unit[..layout.n_unit];
        // y = M_FF^-1 (r_F - M_FU x_U), then x_U into its joint entries
        let mut y = *r;
        for f in 0..NQ {
            if layout.free[f] {
                for &(row, u) in unit {
                    if let Some(mfu) = m_entry(m, f, u) {
                        for ln in 0..LANES {
                            y[f][ln] -= mfu[ln] * gamma[row][ln];
                        }
                    }
                }
            }
        }
        for &(_, u) in unit {
            y[u] = splat(0.0);
        }
        mf.solve(&mut y);
        for &(row, u) in unit {
            y[u] = gamma[row];
        }
        // S mu_G = gamma_G - A_G y
        let mut mu_g = [splat(0.0); NG];
        for g in 0..ng {
            let row = layout.toes[g / 2].0 + g % 2;
            let ay = dot(&layout.path[g / 2][..layout.path_len[g / 2]], &ga[g], &y);
            for ln in 0..LANES {
                mu_g[g][ln] = gamma[row][ln] - ay[ln];
            }
        }
        for i in 0..ng {
            let mut v = mu_g[i];
            for k in 0..i {
                for ln in 0..LANES {
                    v[ln] -= l[i][k][ln] * mu_g[k][ln];
                }
            }
            for ln in 0..LANES {
                mu_g[i][ln] = v[ln] * linv[i][ln];
            }
        }
        for i in (0..ng).rev() {
            let mut v = mu_g[i];
            for k in i + 1..ng {
                for ln in 0..LANES {
                    v[ln] -= l[k][i][ln] * mu_g[k][ln];
                }
            }
            for ln in 0..LANES {
                mu_g[i][ln] = v[ln] * linv[i][ln];
            }
        }
        let mut x = y;
        for g in 0..ng {
            for c in 0..NQ {
                for ln in 0..LANES {
                    x[c][ln] += xg[g][c][ln] * mu_g[g][ln];
                }
            }
        }
        // multipliers in the order of the set's rows: mu_U = (M x - r - A_G^T mu_G)_U
        let mut mu = [splat(0.0); NQ];
        if !multipliers {
            return (x, mu);
        }
        for g in 0..ng {
            mu[layout.toes[g / 2].0 + g % 2] = mu_g[g];
        }
        for &(row, u) in unit {
            let mut v = splat(0.0);
            for ln in 0..LANES {
                v[ln] = -r[u][ln];
            }
            for c in 0..NQ {
                if let Some(muc) = m_entry(m, u, c) {
                    for ln in 0..LANES {
                        v[ln] += muc[ln] * x[c][ln];
                    }
                }
            }
            for g in 0..ng {
                for ln in 0..LANES {
                    v[ln] -= ga[g][u][ln] * mu_g[g][ln];
                }
            }
            mu[row] = v;
        }
        (x, mu)
    }
}

/// `sum_c a_c b_c` over the coordinates `coords` (where `a` may be non-zero).
#[inline(always)]
fn dot(coords: &[usize], a: &[F; NQ], b: &[F; NQ]) -> F {
    let mut v = splat(0.0);
    for &c in coords {
        for ln in 0..LANES {
            v[ln] += a[c][ln] * b[c][ln];
        }
    }
    v
}

impl Default for LaneEval {
    fn default() -> Self {
        let z = [splat(0.0); NQ];
        LaneEval {
            x: z,
            y: z,
            err: z,
            err_rate: z,
            a_qd: z,
            toe_y: [splat(0.0); NTOE],
            kinetic: splat(0.0),
            potential: splat(0.0),
            bad: 0,
        }
    }
}
