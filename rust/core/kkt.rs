//! The KKT system of a constrained evaluation with the joint rows eliminated directly.
//!
//! A locked or prescribed joint contributes the row `e_u^T` (a unit vector): its
//! acceleration is known, `qdd_u = gamma_u`, and the system
//!
//! ```text
//! [ M  -A^T ] [ x  ]   [ r     ]
//! [ A   0   ] [ mu ] = [ gamma ]
//! ```
//! splits over the free coordinates F and the joint coordinates U. With the other rows
//! `A_G` (toes) and `X_G = M_FF^-1 A_GF^T`:
//!
//! ```text
//! x_U = gamma_U
//! y   = M_FF^-1 (r_F - M_FU x_U)                  (x_U put in y's U entries)
//! S mu_G = gamma_G - A_G y,   S = A_GF X_G          (a |G| x |G| Cholesky)
//! x_F = y_F + X_G mu_G
//! mu_U = (M x - r - A_G^T mu_G)_U
//! ```
//! `M_FF` is factored by the tree-sparse `L^T D L` of [`crate::linalg`] applied to M with
//! the joint coordinates decoupled (their rows and columns replaced by those of the
//! identity: the free coordinates keep the pattern of their free ancestors, so there is
//! still no fill-in), so a take-off with 4 toe rows and 5 joint
//! rows needs 4 solves and a 4 x 4 Cholesky instead of 9 solves and a 9 x 9 one. The
//! same system with `r = 0` gives the projections of [`crate::forward_dynamics::project_into`]
//! (`x = M^-1 A^T S^-1 gamma`), both from one factorisation.
//!
//! Singularity: joint rows on distinct coordinates are independent. A toe row is
//! tested, as in the general Schur complement, by the squared sine of its angle to the
//! span of the rows eliminated before it in the M^-1 metric, here the joint rows and the
//! toe rows before it: its Cholesky pivot against `tol * a^T M^-1 a`, and after a small
//! pivot every pivot against its own round-off (see
//! [`crate::linalg::SmallCholesky::factor_scaled`]). A set that fails is handed back to
//! the general Schur complement of [`crate::forward_dynamics`](mod@crate::forward_dynamics), which reports the error
//! (or, near the threshold, solves it).

use crate::constraints::{Constraint, ConstraintRows, ConstraintSet};
use crate::kinematics::{MatQ, VecQ};
use crate::linalg::{factor_in_place, inverse_quadratic_form, solve_in_place, SmallCholesky};
use crate::model::NQ;

/// A factored KKT system with its joint rows eliminated (stack-only; lives in the
/// evaluation's [`crate::forward_dynamics::Workspace`] so that nothing is copied).
#[derive(Debug, Clone, Copy)]
pub struct ReducedKkt {
    /// M, unfactored (the rows and columns of the joint coordinates are read).
    m: MatQ,
    /// `M_FF` (joint coordinates decoupled) factored in place by the tree-sparse `L^T D L`.
    mf: MatQ,
    free: [bool; NQ],
    /// (row of the set, coordinate) of each joint row.
    unit: [(usize, usize); NQ],
    n_unit: usize,
    /// Rows of the set that are not joint rows.
    general: [usize; NQ],
    n_general: usize,
    /// `X_G`: column g is `M_FF^-1 a_gF` (zero on the joint coordinates).
    x: [VecQ; NQ],
    cs: SmallCholesky,
}

impl Default for ReducedKkt {
    fn default() -> Self {
        ReducedKkt {
            m: MatQ::zeros(),
            mf: MatQ::zeros(),
            free: [true; NQ],
            unit: [(0, 0); NQ],
            n_unit: 0,
            general: [0; NQ],
            n_general: 0,
            x: [VecQ::zeros(); NQ],
            cs: SmallCholesky::default(),
        }
    }
}

impl ReducedKkt {
    /// Keep a copy of the unfactored M (call before M is factored in place).
    #[inline]
    pub(crate) fn set_mass_matrix(&mut self, m: &MatQ) {
        self.m = *m;
    }

    /// Factor the system of `rows` (evaluated for `set`), with `ldl` the
    /// [`crate::linalg::factor_in_place`] factor of the M given to
    /// [`ReducedKkt::set_mass_matrix`]. False if the set has no joint rows (nothing to
    /// eliminate) or fails a pivot test: the caller then takes the general Schur complement.
    #[inline]
    #[allow(clippy::needless_range_loop)] // index-heavy numeric kernel: the index form follows the equations
    pub(crate) fn factor(
        &mut self,
        ldl: &MatQ,
        set: &ConstraintSet,
        rows: &ConstraintRows,
        tol: f64,
    ) -> bool {
        self.free = [true; NQ];
        self.n_unit = 0;
        self.n_general = 0;
        let mut r = 0;
        for c in set.items() {
            match c {
                Constraint::Lock { dof, .. } | Constraint::Path { dof, .. } => {
                    self.free[*dof] = false;
                    self.unit[self.n_unit] = (r, *dof);
                    self.n_unit += 1;
                    r += 1;
                }
                Constraint::Toe { .. } => {
                    self.general[self.n_general] = r;
                    self.general[self.n_general + 1] = r + 1;
                    self.n_general += 2;
                    r += 2;
                }
            }
        }
        if self.n_unit == 0 {
            return false;
        }
        // M_FF, with the joint coordinates decoupled (unit diagonal, zero coupling): the
        // tree factor of it is that of M_FF on the free coordinates, the identity on the
        // others, and its solves leave a zero in every joint entry
        self.mf = self.m;
        for &(_, u) in &self.unit[..self.n_unit] {
            self.mf.row_mut(u).fill(0.0);
            self.mf.column_mut(u).fill(0.0);
            self.mf[(u, u)] = 1.0;
        }
        if !factor_in_place(&mut self.mf) {
            return false;
        }
        let mut s = MatQ::zeros();
        let mut scale = [0.0; NQ];
        for g in 0..self.n_general {
            let a: VecQ = rows.a.row(self.general[g]).transpose();
            scale[g] = inverse_quadratic_form(ldl, &a);
            let mut col = a;
            for &(_, u) in &self.unit[..self.n_unit] {
                col[u] = 0.0;
            }
            solve_in_place(&self.mf, &mut col);
            self.x[g] = col;
        }
        for i in 0..self.n_general {
            for j in 0..=i {
                // X_G is zero on the joint coordinates, so the full row gives A_GF X_G
                let mut v = 0.0;
                for c in 0..NQ {
                    v += rows.a[(self.general[i], c)] * self.x[j][c];
                }
                s[(i, j)] = v;
                s[(j, i)] = v;
            }
        }
        match SmallCholesky::factor_scaled(&s, self.n_general, tol, &scale) {
            Ok(cs) => {
                self.cs = cs;
                true
            }
            Err(_) => false,
        }
    }

    /// Solve the system for the right-hand sides `r` (12) and `gamma` (one entry per row
    /// of the set): returns `(x, mu)`.
    #[inline]
    pub(crate) fn solve(&self, rows: &ConstraintRows, r: &VecQ, gamma: &VecQ) -> (VecQ, VecQ) {
        let (m, mf) = (&self.m, &self.mf);
        let unit = &self.unit[..self.n_unit];
        // y = M_FF^-1 (r_F - M_FU x_U), then x_U into its joint entries
        let mut y = *r;
        for f in 0..NQ {
            if self.free[f] {
                for &(row, u) in unit {
                    y[f] -= m[(f, u)] * gamma[row];
                }
            }
        }
        for &(_, u) in unit {
            y[u] = 0.0;
        }
        solve_in_place(mf, &mut y);
        for &(row, u) in unit {
            y[u] = gamma[row];
        }
        // S mu_G = gamma_G - A_G y
        let mut mu_g = VecQ::zeros();
        for g in 0..self.n_general {
            let row = self.general[g];
            mu_g[g] = gamma[row] - rows.a.row(row).dot(&y.transpose());
        }
        self.cs.solve_in_place(&mut mu_g);
        let mut x = y;
        for g in 0..self.n_general {
            x += self.x[g] * mu_g[g];
        }
        // multipliers: mu_U = (M x - r - A_G^T mu_G)_U, in the order of the set's rows
        let mut mu = VecQ::zeros();
        for g in 0..self.n_general {
            mu[self.general[g]] = mu_g[g];
        }
        for &(row, u) in unit {
            let mut v = -r[u];
            for c in 0..NQ {
                v += m[(u, c)] * x[c];
            }
            for g in 0..self.n_general {
                v -= rows.a[(self.general[g], u)] * mu_g[g];
            }
            mu[row] = v;
        }
        (x, mu)
    }
}
