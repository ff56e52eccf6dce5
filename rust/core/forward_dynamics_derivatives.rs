//! Exact derivatives of unconstrained forward dynamics,
//! `qdd = M(q)^-1 (B u + sum_i J_i(q)^T lambda_i - C(q, qd) - G(q))`, with respect to
//! `q`, `qd` and `u`.
//!
//! Forward dynamics is the inverse of inverse dynamics: `ID(q, qd, FD(q, qd, u)) = B u`.
//! Differentiating that identity (as Pinocchio does for its ABA derivatives) gives
//!
//! ```text
//! dqdd/dq  = -M^-1 dID/dq   (at the qdd of the state)
//! dqdd/dqd = -M^-1 dID/dqd
//! dqdd/du  =  M^-1 B
//! ```
//! with `dID/d(q, qd)` from the tangent Newton-Euler pass of
//! [`crate::inverse_dynamics_derivatives`] and one `L^T D L` factorisation of M
//! ([`crate::linalg`]) for the 32 solves. The toe forces are held fixed.

use nalgebra::SMatrix;

use crate::error::{Error, Result};
use crate::forward_dynamics::{forward_dynamics, VecU};
use crate::inverse_dynamics_derivatives::{
    for_each_row_of, inverse_dynamics_derivatives, inverse_dynamics_parameter_derivatives,
    mass_matrix_at, rows_of, same_rows, state_row, toe_forces_row, write_row_major, MatQP, NPARAM,
};
use crate::kinematics::{MatQ, VecQ, V2};
use crate::linalg::{factor_in_place, solve_in_place};
use crate::model::{Model, NQ, NTOE, NU};

/// 12 x 8: derivatives with respect to the joint torques.
pub type MatQU = SMatrix<f64, NQ, NU>;

/// `qdd` and its derivatives at `(q, qd, u)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForwardDynamicsDerivatives {
    /// `qdd` (the value of [`forward_dynamics()`]).
    pub qdd: VecQ,
    /// `dqdd/dq` (row i, column k: `d qdd_i / d q_k`).
    pub dq: MatQ,
    /// `dqdd/dqd`.
    pub dqd: MatQ,
    /// `dqdd/du = M^-1 B` (columns: the torques of coordinates 4..11).
    pub du: MatQU,
}

fn not_positive_definite() -> Error {
    Error::arg(
        "q",
        "the mass matrix is not positive definite at this state (check the robot parameters)",
    )
}

/// `M^-1 X` column by column, M given by its factor.
fn solve_columns<const C: usize>(factor: &MatQ, x: &mut SMatrix<f64, NQ, C>) {
    for k in 0..C {
        let mut col: VecQ = x.column(k).into_owned();
        solve_in_place(factor, &mut col);
        x.set_column(k, &col);
    }
}

/// The `L^T D L` factor of M(q), or the error of a matrix that is not positive definite.
fn factored_mass_matrix(model: &Model, q: &VecQ) -> Result<MatQ> {
    let mut m = mass_matrix_at(model, q);
    if !factor_in_place(&mut m) {
        return Err(not_positive_definite());
    }
    Ok(m)
}

/// `qdd`, `dqdd/dq`, `dqdd/dqd` and `dqdd/du` of the unconstrained forward dynamics.
pub fn forward_dynamics_derivatives(
    model: &Model,
    q: &VecQ,
    qd: &VecQ,
    u: &VecU,
    toe_forces: Option<&[V2; NTOE]>,
) -> Result<ForwardDynamicsDerivatives> {
    let qdd = forward_dynamics(model, q, qd, u, toe_forces)?;
    let id = inverse_dynamics_derivatives(model, q, qd, &qdd, toe_forces);
    let factor = factored_mass_matrix(model, q)?;
    let (mut dq, mut dqd) = (-id.dq, -id.dqd);
    solve_columns(&factor, &mut dq);
    solve_columns(&factor, &mut dqd);
    let mut du = MatQU::zeros();
    for k in 0..NU {
        du[(4 + k, k)] = 1.0;
    }
    solve_columns(&factor, &mut du);
    Ok(ForwardDynamicsDerivatives { qdd, dq, dqd, du })
}

/// `dqdd/d(parameters)` (12 x 18, columns in the order of
/// [`crate::inverse_dynamics_derivatives::PARAMETER_NAMES`]) of the unconstrained
/// forward dynamics: `-M^-1 dID/d(parameters)` at the state's `qdd`.
pub fn forward_dynamics_parameter_derivatives(
    model: &Model,
    q: &VecQ,
    qd: &VecQ,
    u: &VecU,
    toe_forces: Option<&[V2; NTOE]>,
) -> Result<MatQP> {
    let qdd = forward_dynamics(model, q, qd, u, toe_forces)?;
    let factor = factored_mass_matrix(model, q)?;
    let mut dp: SMatrix<f64, NQ, NPARAM> =
        -inverse_dynamics_parameter_derivatives(model, q, qd, &qdd, toe_forces);
    solve_columns(&factor, &mut dp);
    Ok(dp)
}

/// [`forward_dynamics_derivatives`] for each row of `(N, 12)` stacks (`u`: `N x 8`,
/// `forces`: `N x 8`), in parallel and [`crate::lanes::LANES`] states at a time
/// ([`crate::lanes::derivatives`]: the analytical recursion and one tree-sparse
/// factorisation of M per state; equal to the single-state path to round-off): `dq`, `dqd` are `N x 144` (12 x 12 blocks,
/// row-major), `du` is `N x 96` (12 x 8 blocks, row-major).
#[allow(clippy::too_many_arguments)]
pub fn forward_dynamics_derivatives_batch(
    model: &Model,
    q: &[f64],
    qd: &[f64],
    u: &[f64],
    forces: Option<&[f64]>,
    dq: &mut [f64],
    dqd: &mut [f64],
    du: &mut [f64],
) -> Result<()> {
    let n = rows_of("q", q, NQ)?;
    same_rows(n, &[("qd", qd, NQ), ("u", u, NU)])?;
    if let Some(f) = forces {
        same_rows(n, &[("toe_forces", f, 2 * NTOE)])?;
    }
    crate::lanes::derivatives::for_each_block3(
        "the forward-dynamics derivatives",
        [dq, dqd, du],
        [NQ * NQ, NQ * NQ, NQ * NU],
        n,
        |i, w, [a, b, c]| {
            let (r0, r1) = (i * NQ, (i + w) * NQ);
            let f = forces.map(|f| &f[i * 2 * NTOE..(i + w) * 2 * NTOE]);
            let bad = crate::lanes::derivatives::forward_dynamics_derivatives_lanes(
                model,
                &q[r0..r1],
                &qd[r0..r1],
                &u[i * NU..(i + w) * NU],
                f,
                a,
                b,
                c,
            );
            // a state whose M the kernel finds not positive definite: the scalar path
            // decides (and names the error)
            for l in (0..w).filter(|l| bad & (1 << l) != 0) {
                let k = i + l;
                let uk = VecU::from_column_slice(&u[k * NU..(k + 1) * NU]);
                let fk = toe_forces_row(forces, k);
                let d = forward_dynamics_derivatives(
                    model,
                    &state_row(q, k),
                    &state_row(qd, k),
                    &uk,
                    fk.as_ref(),
                )
                .map_err(|e| (k, e))?;
                write_row_major(&d.dq, &mut a[l * NQ * NQ..(l + 1) * NQ * NQ]);
                write_row_major(&d.dqd, &mut b[l * NQ * NQ..(l + 1) * NQ * NQ]);
                write_row_major(&d.du, &mut c[l * NQ * NU..(l + 1) * NQ * NU]);
            }
            Ok(())
        },
    )
}

/// [`forward_dynamics_parameter_derivatives`] for each row: `out` is `N x 216`.
pub fn forward_dynamics_parameter_derivatives_batch(
    model: &Model,
    q: &[f64],
    qd: &[f64],
    u: &[f64],
    forces: Option<&[f64]>,
    out: &mut [f64],
) -> Result<()> {
    let n = rows_of("q", q, NQ)?;
    same_rows(n, &[("qd", qd, NQ), ("u", u, NU)])?;
    if let Some(f) = forces {
        same_rows(n, &[("toe_forces", f, 2 * NTOE)])?;
    }
    for_each_row_of(
        "the parameter derivatives",
        [out],
        [NQ * NPARAM],
        n,
        |i, o| {
            let ui = VecU::from_column_slice(&u[i * NU..(i + 1) * NU]);
            let fi = toe_forces_row(forces, i);
            let d = forward_dynamics_parameter_derivatives(
                model,
                &state_row(q, i),
                &state_row(qd, i),
                &ui,
                fi.as_ref(),
            )?;
            write_row_major(&d, o[0]);
            Ok(())
        },
    )
}
