//! Batched evaluation over stacks of states (row-major `(N, 12)` slices), spread over
//! all cores with rayon. Each function writes into a caller-provided output slice.

use rayon::prelude::*;

use crate::bias::{coriolis, gravity};
use crate::constraints::ConstraintSet;
use crate::error::Result;
use crate::forward_dynamics::{forward_dynamics, VecU};
use crate::integrator::{simulate, SimOptions, Torques, Trajectory};
use crate::inverse_dynamics::inverse_dynamics;
use crate::kinematics::{Kinematics, VecQ, V2};
use crate::mass_matrix::mass_matrix_into;
use crate::model::{Model, NQ, NTOE, NU};

/// Rows handed to one rayon task at least (amortises scheduling).
const MIN_ROWS_PER_TASK: usize = 64;

/// Call `f(i, out_row)` for each of the `out.len() / width` rows of `out`, in parallel.
pub fn for_each_row<F>(out: &mut [f64], width: usize, f: F)
where
    F: Fn(usize, &mut [f64]) + Sync + Send,
{
    out.par_chunks_mut(width)
        .with_min_len(MIN_ROWS_PER_TASK)
        .enumerate()
        .for_each(|(i, row)| f(i, row));
}

/// Like [`for_each_row`] but each row can fail; the first error (lowest row) is returned.
pub fn try_for_each_row<F>(out: &mut [f64], width: usize, f: F) -> Result<()>
where
    F: Fn(usize, &mut [f64]) -> Result<()> + Sync + Send,
{
    let errors: Vec<(usize, crate::error::Error)> = out
        .par_chunks_mut(width)
        .with_min_len(MIN_ROWS_PER_TASK)
        .enumerate()
        .filter_map(|(i, row)| f(i, row).err().map(|e| (i, e)))
        .collect();
    match errors.into_iter().min_by_key(|(i, _)| *i) {
        None => Ok(()),
        Some((_, e)) => Err(e),
    }
}

#[inline]
fn state(x: &[f64], i: usize) -> VecQ {
    VecQ::from_column_slice(&x[i * NQ..(i + 1) * NQ])
}

/// M(q) for each row of `q` (N x 12) into `out` (N x 144, each block symmetric so
/// row- and column-major agree).
pub fn mass_matrix_batch(model: &Model, q: &[f64], out: &mut [f64]) {
    for_each_row(out, NQ * NQ, |i, row| {
        let kin = Kinematics::at(model, &state(q, i));
        let mut m = crate::kinematics::MatQ::zeros();
        mass_matrix_into(model, &kin, &mut m);
        row.copy_from_slice(m.as_slice());
    });
}

/// C(q, qd) for each row into `out` (N x 12).
pub fn coriolis_batch(model: &Model, q: &[f64], qd: &[f64], out: &mut [f64]) {
    for_each_row(out, NQ, |i, row| {
        row.copy_from_slice(coriolis(model, &state(q, i), &state(qd, i)).as_slice());
    });
}

/// G(q) for each row into `out` (N x 12).
pub fn gravity_batch(model: &Model, q: &[f64], out: &mut [f64]) {
    for_each_row(out, NQ, |i, row| {
        row.copy_from_slice(gravity(model, &state(q, i)).as_slice());
    });
}

fn toe_forces(f: Option<&[f64]>, i: usize) -> Option<[V2; NTOE]> {
    f.map(|f| {
        let r = &f[i * 2 * NTOE..(i + 1) * 2 * NTOE];
        [V2::new(r[0], r[1]), V2::new(r[2], r[3]), V2::new(r[4], r[5]), V2::new(r[6], r[7])]
    })
}

/// Inverse dynamics for each row; `forces` is N x 8 (toes FL, FR, BL, BR, each (x, y)).
pub fn inverse_dynamics_batch(
    model: &Model,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
    forces: Option<&[f64]>,
    out: &mut [f64],
) {
    for_each_row(out, NQ, |i, row| {
        let f = toe_forces(forces, i);
        let tau = inverse_dynamics(model, &state(q, i), &state(qd, i), &state(qdd, i), f.as_ref());
        row.copy_from_slice(tau.as_slice());
    });
}

/// Unconstrained forward dynamics for each row; `u` is N x 8.
pub fn forward_dynamics_batch(
    model: &Model,
    q: &[f64],
    qd: &[f64],
    u: &[f64],
    forces: Option<&[f64]>,
    out: &mut [f64],
) -> Result<()> {
    try_for_each_row(out, NQ, |i, row| {
        let ui = VecU::from_column_slice(&u[i * NU..(i + 1) * NU]);
        let f = toe_forces(forces, i);
        let qdd = forward_dynamics(model, &state(q, i), &state(qd, i), &ui, f.as_ref())?;
        row.copy_from_slice(qdd.as_slice());
        Ok(())
    })
}

/// Simulate one phase from each of N initial states (rows of `q0`, `qd0`), in parallel.
pub fn simulate_batch(
    model: &Model,
    set: &ConstraintSet,
    q0: &[f64],
    qd0: &[f64],
    torques: &Torques,
    opts: &SimOptions,
) -> Vec<Result<Trajectory>> {
    let n = q0.len() / NQ;
    (0..n)
        .into_par_iter()
        .map(|i| simulate(model, set, &state(q0, i), &state(qd0, i), torques, opts))
        .collect()
}
