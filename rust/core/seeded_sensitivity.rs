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

use crate::constraints::ConstraintSet;
use crate::error::{Error, Result};
use crate::integrator::{simulate, SimOptions, Torques, Trajectory};
use crate::kinematics::VecQ;
use crate::model::{Model, NQ};
use crate::sensitivity::{
    block_sizes, sensitivities_of, torque_entries, Columns, RunSensitivities, Share, TanQ, Wrt,
};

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
