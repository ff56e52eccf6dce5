//! Seeded run sensitivities and the tangent at every step: the replay of
//! [`crate::sensitivity`] carried along `n` given combinations of its input directions
//! instead of every unit direction, and recorded at every step of the run.
//!
//! A caller whose variables `y` (n of them) move the run's inputs `z` (the start state,
//! the toe-force law's numbers and frequency, the ground points, the joint targets, the
//! parameters, the end time) through a known `S = dz/dy` needs `dx/dy = (dx/dz) S`. The
//! forward-mode replay is linear in its seeds, so it can carry `S`'s `n` columns from the
//! start (`dx_0 = S_x0`) and wherever an input enters an evaluation (a unit direction
//! `e_j` of the layout becomes `S`'s row `j`): the cost grows with `n`, not with the
//! number of inputs (41 for a take-off through the toe-force law).
//!
//! The record of every step `k` (the start after its projection, each step's end, the
//! event state) holds `d t_k`, `d (q_k, qd_k)` and the derivatives of the evaluation made
//! there (`qdd_k` and the multipliers `mu_k` of the set's rows, the toe forces among
//! them), so that any function of the recorded samples (a joint range, a toe height, an
//! inverse-dynamics torque) gets its derivative by the chain rule.
//!
//! docs/derivatives.md (section "Seeds and the tangent at every step") writes it out.

use nalgebra::{Dyn, OMatrix};

use crate::constrained_dynamics_derivatives::{
    factored_mass_matrix, toe_forces, ConstrainedDerivatives,
};
use crate::constraints::{Constraint, ConstraintSet};
use crate::error::{Error, Result};
use crate::forward_dynamics::{constrained_into, schur, Workspace};
use crate::forward_dynamics_derivatives::MatQU;
use crate::integrator::{simulate, SimOptions, Torques, Trajectory};
use crate::inverse_dynamics_derivatives::{state_tangent_pass, TangentModel, NSTATE};
use crate::kinematics::{MatQ, VecQ};
use crate::linalg::solve_in_place;
use crate::model::{Model, NQ};
use crate::sensitivity::{
    block_sizes, sensitivities_of, torque_entries, Columns, RunSensitivities, Share, TanQ, Wrt,
};
use crate::tangent::Tangent;

/// A dense matrix.
pub type Mat = OMatrix<f64, Dyn, Dyn>;

/// Largest number of seed columns.
pub const MAX_SEEDS: usize = 64;

/// The derivatives of one recorded step of a run along the replay's columns.
#[derive(Debug, Clone, PartialEq)]
pub struct StepTangent {
    /// The step's time.
    pub t: f64,
    /// `d t_k` (P): nonzero where the end time or an event moves the samples.
    pub dt: Vec<f64>,
    /// `d (q_k, qd_k)`: 24 x P (rows q then qd).
    pub dx: Mat,
    /// `d qdd_k` of the evaluation at the step's state: 12 x P.
    pub dqdd: Mat,
    /// `d mu_k` of the multipliers of the set's rows (in the set's order; rows past the
    /// set's count are zero): 12 x P.
    pub dmu: Mat,
}

impl StepTangent {
    pub(crate) fn of(t: f64, dt: &[f64], dx: Mat, dqdd: &TanQ, dmu: &TanQ) -> Self {
        let p = dqdd.ncols();
        StepTangent {
            t,
            dt: dt.to_vec(),
            dx,
            dqdd: Mat::from_iterator(NQ, p, dqdd.iter().copied()),
            dmu: Mat::from_iterator(NQ, p, dmu.iter().copied()),
        }
    }
}

/// A seeded (or unseeded) replay with its every step.
#[derive(Debug, Clone, PartialEq)]
pub struct SeededRun {
    /// The final state and its derivatives. With a seed, `dx`, `dt_event`, the impact's
    /// and the landing's derivatives have the seed's `n` columns and `columns` is the
    /// layout of the seed's rows.
    pub run: RunSensitivities,
    /// The tangent at every recorded step (empty unless asked for): `steps + 1` records.
    pub steps: Vec<StepTangent>,
    /// The run as [`simulate`] records it at every step.
    pub trajectory: Trajectory,
}

/// The layout of the input directions `wrt` for this phase (the rows a seed must have).
pub fn seed_layout(set: &ConstraintSet, torques: &Torques, wrt: Wrt) -> Result<Columns> {
    let n_torques = torque_entries(torques)?;
    let (n_points, n_targets, n_law) = block_sizes(set, torques);
    Ok(Columns::new(wrt, n_torques, n_points, n_targets, n_law))
}

/// Simulate one phase as [`simulate`] does and replay it with its derivatives along the
/// columns of `seed` (`seed_layout(set, torques, wrt).total x n`, `1 <= n <=`
/// [`MAX_SEEDS`]; None: every unit direction of `wrt`, as
/// [`crate::sensitivity::simulate_sensitivities`]), recording the tangent at every step
/// when `every_step`.
///
/// A seed may not cover the torque entries (`wrt.torques`); `wrt.omega` needs a toe-force
/// law. The replay runs on one thread.
#[allow(clippy::too_many_arguments)] // the arguments of simulate, the directions, the seed and the switches
pub fn simulate_seeded(
    model: &Model,
    set: &ConstraintSet,
    q0: &VecQ,
    qd0: &VecQ,
    torques: &Torques,
    opts: &SimOptions,
    wrt: Wrt,
    seed: Option<&Mat>,
    impact_on_touchdown: bool,
    every_step: bool,
) -> Result<SeededRun> {
    let layout = seed_layout(set, torques, wrt)?;
    if wrt.omega && layout.omega.is_none() {
        return Err(Error::arg(
            "wrt",
            "omega is a direction of a toe-force law's force series only",
        ));
    }
    if let Some(sd) = seed {
        if wrt.torques && layout.torques.is_some_and(|(_, n)| n > 0) {
            return Err(Error::arg(
                "seed",
                "a seed cannot cover the torque entries: leave 'torques' out of the directions",
            ));
        }
        if sd.nrows() != layout.total {
            return Err(Error::arg(
                "seed",
                format!(
                    "must have {} rows (the directions' layout), got {}",
                    layout.total,
                    sd.nrows()
                ),
            ));
        }
        if sd.ncols() == 0 || sd.ncols() > MAX_SEEDS {
            return Err(Error::arg(
                "seed",
                format!("must have 1 .. {MAX_SEEDS} columns, got {}", sd.ncols()),
            ));
        }
        if let Some(k) = sd.iter().position(|v| !v.is_finite()) {
            return Err(Error::arg(
                "seed",
                format!("must be finite (entry {k} is not)"),
            ));
        }
    }
    let mut rec = opts.clone();
    rec.record_every = 1;
    let tr = simulate(model, set, q0, qd0, torques, &rec)?;
    let share = Share {
        x0: (0, if wrt.x0 { 2 * NQ } else { 0 }),
        torques: (0, layout.torques.map_or(0, |(_, n)| n)),
    };
    let mut steps = Vec::new();
    let run = sensitivities_of(
        model,
        set,
        q0,
        qd0,
        torques,
        opts,
        wrt,
        impact_on_touchdown,
        &tr,
        share,
        seed,
        every_step.then_some(&mut steps),
    )?;
    Ok(SeededRun {
        run,
        steps,
        trajectory: tr,
    })
}

/// The constrained dynamics at `(t, q, qd)` under the generalised force `tau` (held fixed)
/// and their derivatives along the `P` state directions `(dq, dqd)` (12 x P each) and
/// along the joint torques `u_cols` (indices into the eight): the linearised KKT system of
/// [`crate::constrained_dynamics_derivatives::constrained_derivatives_at`] with its
/// right-hand sides combined along the directions first (`P + 8` solves instead of
/// `24 + 8`). Returns the record with the torque columns `u_cols` filled (the others and
/// the state blocks zero) and `(dqdd, dmu)` along the directions.
#[allow(clippy::too_many_arguments)]
pub(crate) fn constrained_along(
    model: &Model,
    set: &ConstraintSet,
    t: f64,
    q: &VecQ,
    qd: &VecQ,
    tau: &VecQ,
    stabilization: f64,
    dq: &TanQ,
    dqd: &TanQ,
    u_cols: &[usize],
    ws: &mut Workspace,
) -> Result<(ConstrainedDerivatives, TanQ, TanQ)> {
    let sol = constrained_into(model, set, t, q, qd, tau, stabilization, ws)?;
    let n = sol.n;
    let w = stabilization;
    let p = dq.ncols();
    let forces = toe_forces(set, &sol.multipliers);
    let tm = TangentModel::<NSTATE>::constant(model);
    let terms = state_tangent_pass(&tm, q, qd, &sol.qdd, Some(&forces), w != 0.0);
    let factor = factored_mass_matrix(model, q)?;
    let schur_parts = if n > 0 {
        Some(schur(&factor, &ws.rows)?)
    } else {
        None
    };
    // the right-hand sides along the directions: R = -(d terms / d state) [dq; dqd]
    let jac = |v: &Tangent<NSTATE>| -> nalgebra::SMatrix<f64, 1, NSTATE> {
        nalgebra::SMatrix::<f64, 1, NSTATE>::from_fn(|_, k| v.d[k])
    };
    let along = |row: nalgebra::SMatrix<f64, 1, NSTATE>| -> nalgebra::RowDVector<f64> {
        row.fixed_columns::<NQ>(0) * dq + row.fixed_columns::<NQ>(NQ) * dqd
    };
    let mut r1 = TanQ::zeros(p);
    for i in 0..NQ {
        r1.row_mut(i).copy_from(&(-along(jac(&terms.tau[i]))));
    }
    let mut r2 = TanQ::zeros(p);
    let mut r = 0;
    for c in set.items() {
        match c {
            Constraint::Toe { toe, .. } => {
                for k in 0..2 {
                    let mut dc = jac(&terms.a_toe[*toe][k]);
                    if w != 0.0 {
                        dc += jac(&terms.v_toe[*toe][k]) * (2.0 * w)
                            + jac(&terms.p_toe[*toe][k]) * (w * w);
                    }
                    r2.row_mut(r + k).copy_from(&(-along(dc)));
                }
            }
            Constraint::Lock { dof, .. } | Constraint::Path { dof, .. } => {
                if w != 0.0 {
                    let row = -(dq.row(*dof) * (w * w) + dqd.row(*dof) * (2.0 * w));
                    r2.row_mut(r).copy_from(&row);
                }
            }
        }
        r += c.rows();
    }
    let mut out = ConstrainedDerivatives {
        qdd: sol.qdd,
        multipliers: sol.multipliers,
        n,
        qdd_dq: MatQ::zeros(),
        qdd_dqd: MatQ::zeros(),
        qdd_du: MatQU::zeros(),
        mu_dq: MatQ::zeros(),
        mu_dqd: MatQ::zeros(),
        mu_du: MatQU::zeros(),
    };
    let solve = |r1: VecQ, r2: &VecQ| -> (VecQ, VecQ) {
        let mut dqdd = r1;
        solve_in_place(&factor, &mut dqdd);
        let mut dmu = VecQ::zeros();
        if let Some((x, cs)) = &schur_parts {
            for k in 0..n {
                dmu[k] = r2[k] - ws.rows.a.row(k).dot(&dqdd.transpose());
            }
            cs.solve_in_place(&mut dmu);
            for k in 0..n {
                dqdd += x.column(k) * dmu[k];
            }
        }
        (dqdd, dmu)
    };
    let (mut dqdd, mut dmu) = (TanQ::zeros(p), TanQ::zeros(p));
    for j in 0..p {
        let (a, b) = solve(r1.column(j).into_owned(), &r2.column(j).into_owned());
        dqdd.set_column(j, &a);
        dmu.set_column(j, &b);
    }
    for &k in u_cols {
        let mut e = VecQ::zeros();
        e[4 + k] = 1.0;
        let (a, b) = solve(e, &VecQ::zeros());
        out.qdd_du.set_column(k, &a);
        out.mu_du.set_column(k, &b);
    }
    Ok((out, dqdd, dmu))
}
