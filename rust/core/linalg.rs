//! Small fixed-size linear algebra for the hot path, with no heap allocation.
//!
//! - [`TreeLdl`]: the `M = L^T D L` factorisation of a joint-space inertia matrix that
//!   exploits its branch-induced sparsity (Featherstone, *Rigid Body Dynamics
//!   Algorithms*, section 6.5, "LTDL"): `M_ij` is non-zero only when coordinate i is an
//!   ancestor of j or the reverse, and the factor keeps that pattern (no fill-in).
//!   Cost O(n d^2) with d the tree depth (here 6), against O(n^3) for dense Cholesky.
//! - [`SmallCholesky`]: dense Cholesky of the `n x n` Schur complement (n <= 12),
//!   with the pivot test that decides whether a constraint set is singular.

use crate::kinematics::{MatQ, VecQ};
use crate::model::NQ;

/// "No parent" in a coordinate parent array.
pub const NO_PARENT: usize = usize::MAX;

/// Parent of each coordinate in the coordinate tree of the model (x_hB -> y_hB ->
/// phi_B -> {phi_S -> front legs, back legs}): M_ij != 0 only for i an ancestor of j or
/// the reverse. A constant, so the factorisation loops unroll at compile time.
pub const DOF_PARENT: [usize; NQ] = [NO_PARENT, 0, 1, 2, 3, 4, 3, 6, 2, 8, 2, 10];

/// `M = L^T D L` with unit lower-triangular L sharing M's sparsity pattern, factored
/// in place: the strictly lower part of `h` becomes L, its diagonal D.
#[derive(Debug, Clone, Copy)]
pub struct TreeLdl {
    h: MatQ,
}

#[inline(always)]
fn at(i: usize, j: usize) -> usize {
    j * NQ + i // column-major
}

impl TreeLdl {
    /// Factor `m` (only its lower triangle and diagonal are read). Returns `None` if M
    /// is not positive definite (a pivot is not > 0 or not finite).
    #[inline]
    pub fn factor(m: &MatQ) -> Option<Self> {
        let mut h = *m;
        if factor_in_place(&mut h) {
            Some(TreeLdl { h })
        } else {
            None
        }
    }

    /// Overwrite `b` with `M^-1 b`.
    #[inline]
    pub fn solve_in_place(&self, b: &mut VecQ) {
        solve_in_place(&self.h, b)
    }

    /// `M^-1 b`.
    #[inline]
    pub fn solve(&self, b: &VecQ) -> VecQ {
        let mut x = *b;
        self.solve_in_place(&mut x);
        x
    }
}

/// Ancestors of each coordinate in [`DOF_PARENT`], nearest first (padded with 0),
/// and their number: the factorisation's loops run over these constant lists.
pub(crate) const ANCESTORS: [[usize; MAX_DEPTH]; NQ] = ancestors();
pub(crate) const DEPTH: [usize; NQ] = depths();
/// Largest number of ancestors of a coordinate in [`DOF_PARENT`].
pub(crate) const MAX_DEPTH: usize = 5;

const fn ancestors() -> [[usize; MAX_DEPTH]; NQ] {
    let mut out = [[0; MAX_DEPTH]; NQ];
    let mut k = 0;
    while k < NQ {
        let mut i = DOF_PARENT[k];
        let mut n = 0;
        while i != NO_PARENT {
            out[k][n] = i;
            n += 1;
            i = DOF_PARENT[i];
        }
        k += 1;
    }
    out
}

const fn depths() -> [usize; NQ] {
    let mut out = [0; NQ];
    let mut k = 0;
    while k < NQ {
        let mut i = DOF_PARENT[k];
        while i != NO_PARENT {
            out[k] += 1;
            i = DOF_PARENT[i];
        }
        k += 1;
    }
    out
}

/// Calls `$m!(K)` for every coordinate `K` as a constant, from 11 down to 0 (`rev`) or
/// from 0 up to 11: the loops over the coordinate tree then have constant bounds
/// (`DEPTH[K]`) and indices (`ANCESTORS[K][a]`), unroll completely and need no bounds
/// checks.
macro_rules! for_each_coordinate {
    (rev $m:ident) => {
        $m!(11);
        $m!(10);
        $m!(9);
        $m!(8);
        $m!(7);
        $m!(6);
        $m!(5);
        $m!(4);
        $m!(3);
        $m!(2);
        $m!(1);
        $m!(0);
    };
    (up $m:ident) => {
        $m!(0);
        $m!(1);
        $m!(2);
        $m!(3);
        $m!(4);
        $m!(5);
        $m!(6);
        $m!(7);
        $m!(8);
        $m!(9);
        $m!(10);
        $m!(11);
    };
}
pub(crate) use for_each_coordinate;

/// Factor `h` in place (see [`TreeLdl`]); false if M is not positive definite.
#[inline]
#[allow(clippy::reversed_empty_ranges)] // the macro instance of the root coordinate has no ancestors (an empty loop)
pub fn factor_in_place(h: &mut MatQ) -> bool {
    let h: &mut [f64; NQ * NQ] = h.as_mut_slice().try_into().expect("12 x 12");
    macro_rules! eliminate {
        ($k:literal) => {{
            const K: usize = $k;
            let hkk = h[at(K, K)];
            if !(hkk > 0.0 && hkk.is_finite()) {
                return false;
            }
            let inv = 1.0 / hkk;
            const D: usize = DEPTH[K];
            for a_idx in 0..D {
                let i = ANCESTORS[K][a_idx];
                let a = h[at(K, i)] * inv;
                // i itself and every ancestor of i (= the rest of K's list)
                for j_idx in a_idx..D {
                    let j = ANCESTORS[K][j_idx];
                    h[at(i, j)] -= a * h[at(K, j)];
                }
                h[at(K, i)] = a;
            }
        }};
    }
    for_each_coordinate!(rev eliminate);
    true
}

/// Overwrite `b` with `M^-1 b` given the in-place factor `h` of [`factor_in_place`].
#[inline]
pub fn solve_in_place(h: &MatQ, b: &mut VecQ) {
    let h: &[f64; NQ * NQ] = h.as_slice().try_into().expect("12 x 12");
    let b: &mut [f64; NQ] = b.as_mut_slice().try_into().expect("12");
    // L^T y = b
    macro_rules! back {
        ($i:literal) => {{
            const I: usize = $i;
            let bi = b[I];
            for a_idx in 0..DEPTH[I] {
                let j = ANCESTORS[I][a_idx];
                b[j] -= h[at(I, j)] * bi;
            }
        }};
    }
    for_each_coordinate!(rev back);
    for i in 0..NQ {
        b[i] /= h[at(i, i)];
    }
    // L x = D^-1 y
    macro_rules! forward {
        ($i:literal) => {{
            const I: usize = $i;
            let mut bi = b[I];
            for a_idx in 0..DEPTH[I] {
                let j = ANCESTORS[I][a_idx];
                bi -= h[at(I, j)] * b[j];
            }
            b[I] = bi;
        }};
    }
    for_each_coordinate!(up forward);
}

/// `a^T M^-1 a` from the in-place factor of [`factor_in_place`]: with `L^T y = a`,
/// `sum_i y_i^2 / D_i` (half a solve).
#[inline]
pub fn inverse_quadratic_form(h: &MatQ, a: &VecQ) -> f64 {
    let h: &[f64; NQ * NQ] = h.as_slice().try_into().expect("12 x 12");
    let mut b: [f64; NQ] = a.as_slice().try_into().expect("12");
    macro_rules! back {
        ($i:literal) => {{
            const I: usize = $i;
            let bi = b[I];
            for a_idx in 0..DEPTH[I] {
                let j = ANCESTORS[I][a_idx];
                b[j] -= h[at(I, j)] * bi;
            }
        }};
    }
    for_each_coordinate!(rev back);
    let mut v = 0.0;
    for i in 0..NQ {
        v += b[i] * b[i] / h[at(i, i)];
    }
    v
}

/// A pivot below `ROUNDOFF_GATE * S_kk` (a row within ~1.8 degrees of the span of the
/// rows before it) makes [`SmallCholesky::factor_scaled`] run [`pivot_roundoff_test`];
/// while every pivot stays above it the later pivots' round-off stays far below the
/// singularity tolerance, and well-conditioned sets skip the test's cost.
pub(crate) const ROUNDOFF_GATE: f64 = 1e-3;

/// Safety factor of [`pivot_roundoff_test`] over its first-order round-off estimate
/// (measured on 120,000 random constraint sets of BQR3, all toes or some held, some
/// joints locked, states with stretched knees: the computed pivots of exactly dependent
/// rows were at most 0.07 of the estimate, those of independent rows at least 2e4 times it).
pub(crate) const ROUNDOFF_FACTOR: f64 = 32.0;

/// The round-off test of the pivots of a Cholesky factor `L` (entry `(i, k)` given by
/// `l`) of an `n x n` matrix S with diagonal `diag`: `Err(j)` for the first pivot
/// `d_j = L_jj^2` that is not above its own round-off.
///
/// `d_j` is the minimum of `x^T S x` over the x with `x_j = 1` and no entries after j,
/// reached at `x = (-z, 1)` with `S_11 z = s_j`, that is `L_11^T z = l_j` (row j of L).
/// The factor is the exact one of `S + E` with `|E_ik| <~ eps sqrt(S_ii S_kk)`, so the
/// computed `d_j` is off by up to about `eps x^T diag(S) x (j + 1)`: a pivot not above
/// [`ROUNDOFF_FACTOR`] times that cannot be told from zero, and row j is taken for a
/// combination of the rows before it.
#[inline]
pub(crate) fn pivot_roundoff_test(
    l: impl Fn(usize, usize) -> f64,
    diag: &[f64; NQ],
    n: usize,
) -> Result<(), usize> {
    let mut z = [0.0; NQ];
    for j in 1..n {
        // L_11^T z = l_j, back substitution
        let mut weight = diag[j];
        for i in (0..j).rev() {
            let mut v = l(j, i);
            for (k, zk) in z.iter().enumerate().take(j).skip(i + 1) {
                v -= l(k, i) * zk;
            }
            z[i] = v / l(i, i);
            weight += z[i] * z[i] * diag[i];
        }
        let ljj = l(j, j);
        if !(ljj * ljj > ROUNDOFF_FACTOR * f64::EPSILON * (j + 1) as f64 * weight) {
            return Err(j);
        }
    }
    Ok(())
}

/// Dense Cholesky `S = L L^T` of the leading `n x n` block of a 12 x 12 matrix.
#[derive(Debug, Clone, Copy)]
pub struct SmallCholesky {
    l: MatQ,
    n: usize,
}

impl Default for SmallCholesky {
    /// The factor of the empty (0 x 0) block.
    fn default() -> Self {
        SmallCholesky {
            l: MatQ::zeros(),
            n: 0,
        }
    }
}

impl SmallCholesky {
    /// Factor the leading `n x n` block of `s`. A pivot whose square is below
    /// `tol * S_kk` (the squared sine between row k and the span of the rows before
    /// it, in the metric that S stands for) fails with `Err(k)`.
    #[inline]
    pub fn factor(s: &MatQ, n: usize, tol: f64) -> Result<Self, usize> {
        let mut scale = [0.0; NQ];
        for j in 0..n {
            scale[j] = s[(j, j)];
        }
        Self::factor_scaled(s, n, tol, &scale)
    }

    /// [`SmallCholesky::factor`] with the pivot of row k compared with `tol * scale[k]`
    /// instead of `tol * S_kk` (for an S that is itself a Schur complement, `scale` holds
    /// the diagonal of the full one, so that the test still measures the angle to every
    /// row eliminated before).
    ///
    /// When a pivot is small (`d_k < ROUNDOFF_GATE * S_kk`), every pivot is also
    /// compared with its own round-off (`pivot_roundoff_test`): after a small pivot
    /// the later ones carry errors of about `eps / sin^2` of it, which can make the zero
    /// pivot of an exactly dependent row look like an accepted one.
    #[inline]
    pub fn factor_scaled(s: &MatQ, n: usize, tol: f64, scale: &[f64; NQ]) -> Result<Self, usize> {
        let mut l = MatQ::zeros();
        let mut small = false;
        for j in 0..n {
            let mut d = s[(j, j)];
            for k in 0..j {
                d -= l[(j, k)] * l[(j, k)];
            }
            if !(s[(j, j)] > 0.0) || !(d > tol * scale[j]) || !d.is_finite() {
                return Err(j);
            }
            small |= d < ROUNDOFF_GATE * s[(j, j)];
            let djj = d.sqrt();
            l[(j, j)] = djj;
            for i in j + 1..n {
                let mut v = s[(i, j)];
                for k in 0..j {
                    v -= l[(i, k)] * l[(j, k)];
                }
                l[(i, j)] = v / djj;
            }
        }
        if small {
            let diag: [f64; NQ] = std::array::from_fn(|i| s[(i, i)]);
            pivot_roundoff_test(|i, k| l[(i, k)], &diag, n)?;
        }
        Ok(SmallCholesky { l, n })
    }

    /// Overwrite the first `n` entries of `b` with `S^-1 b`.
    #[inline]
    pub fn solve_in_place(&self, b: &mut VecQ) {
        let (l, n) = (&self.l, self.n);
        for i in 0..n {
            let mut v = b[i];
            for k in 0..i {
                v -= l[(i, k)] * b[k];
            }
            b[i] = v / l[(i, i)];
        }
        for i in (0..n).rev() {
            let mut v = b[i];
            for k in i + 1..n {
                v -= l[(k, i)] * b[k];
            }
            b[i] = v / l[(i, i)];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::Kinematics;
    use crate::mass_matrix::mass_matrix;
    use crate::model::Model;

    #[test]
    fn tree_ldl_solves_like_dense_cholesky() {
        let model = Model::bqr3();
        let mut seed = 3u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 6.0
        };
        for _ in 0..100 {
            let q = VecQ::from_fn(|_, _| rnd());
            let b = VecQ::from_fn(|_, _| rnd());
            let m = mass_matrix(&model, &Kinematics::at(&model, &q));
            let x = TreeLdl::factor(&m).unwrap().solve(&b);
            let x0 = m.cholesky().unwrap().solve(&b);
            assert!((x - x0).norm() < 1e-10 * x0.norm().max(1.0));
            assert!((m * x - b).norm() < 1e-10 * b.norm().max(1.0));
        }
    }

    #[test]
    fn small_cholesky_solves_and_flags_dependent_rows() {
        let mut s = MatQ::identity();
        s[(0, 0)] = 4.0;
        s[(0, 1)] = 2.0;
        s[(1, 0)] = 2.0;
        s[(1, 1)] = 3.0;
        let c = SmallCholesky::factor(&s, 2, 1e-12).unwrap();
        let mut b = VecQ::zeros();
        b[0] = 1.0;
        b[1] = 2.0;
        c.solve_in_place(&mut b);
        assert!(
            (4.0 * b[0] + 2.0 * b[1] - 1.0).abs() < 1e-14
                && (2.0 * b[0] + 3.0 * b[1] - 2.0).abs() < 1e-14
        );
        s[(1, 1)] = 1.0; // rank 1: row 1 = row 0 / 2
        assert_eq!(SmallCholesky::factor(&s, 2, 1e-12).unwrap_err(), 1);
    }

    /// The Gram matrix of the rows `e0`, `e0 + e e1` and `r2`.
    fn gram(e: f64, r2_dependent: bool) -> MatQ {
        let mut s = MatQ::identity();
        s[(0, 1)] = 1.0;
        s[(1, 0)] = 1.0;
        s[(1, 1)] = 1.0 + e * e;
        if r2_dependent {
            // r2 = e1 = (r1 - r0) / e
            s[(1, 2)] = e;
            s[(2, 1)] = e;
        }
        s
    }

    #[test]
    fn a_dependent_row_after_a_small_pivot_is_singular() {
        // rows 0 and 1 at an angle e (pivot e^2, above the 1e-9 tolerance), row 2 their
        // scaled difference: the last pivot is the round-off of a zero one, about
        // eps / e^2 ~ 1e-8, and for about one e in eight it is positive and above the
        // tolerance; the round-off test refuses every one
        let mut above_tolerance = 0;
        for k in 0..400 {
            let e = 10f64.powf(-4.0 - 0.45 * k as f64 / 400.0);
            let s = gram(e, true);
            // the pivots as the factorisation computes them
            let l21 = e / (s[(1, 1)] - 1.0).sqrt();
            above_tolerance += usize::from(s[(2, 2)] - l21 * l21 > 1e-9);
            assert_eq!(
                SmallCholesky::factor(&s, 3, 1e-9).unwrap_err(),
                2,
                "e = {e}"
            );
        }
        assert!(above_tolerance > 20, "{above_tolerance}");
        // the same small pivot with an independent third row is accepted
        for k in 0..400 {
            let e = 10f64.powf(-4.0 - 0.45 * k as f64 / 400.0);
            assert!(
                SmallCholesky::factor(&gram(e, false), 3, 1e-9).is_ok(),
                "e = {e}"
            );
        }
    }
}
