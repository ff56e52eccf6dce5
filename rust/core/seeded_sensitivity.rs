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

use nalgebra::{Dyn, OMatrix, RowDVector, SMatrix};

use crate::constrained_dynamics_derivatives::{
    linearised_at, toe_row_rates, ConstrainedDerivatives,
};
use crate::constraints::{Constraint, ConstraintSet};
use crate::error::{Error, Result};
use crate::forward_dynamics::Workspace;
use crate::integrator::{simulate, SimOptions, Torques, Trajectory};
use crate::inverse_dynamics_derivatives::{TangentModel, NSTATE};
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

/// The buffers of [`constrained_along`] for a replay of `P` columns: the right-hand sides
/// of the linearised KKT system along the directions and its solution. A replay holds one
/// (as Pinocchio's `Data` beside its `Model`): sized at its first evaluation (again only
/// if the column count changes: an event step's one extra column) and overwritten at
/// every evaluation, so that the stages of the replay allocate none of them.
#[derive(Debug, Clone)]
pub(crate) struct AlongWorkspace {
    /// `R1 = -(d tau / d x) [dq; dqd]` (12 x P): the equations of motion's rows.
    r1: TanQ,
    /// `R2 = -(d c / d x) [dq; dqd]` (12 x P; rows past the set's count zero): the set's
    /// rows at acceleration level.
    r2: TanQ,
    /// The velocity part of one right-hand-side row (1 x P).
    row: RowDVector<f64>,
    /// `d qdd` along the directions (12 x P), written by [`constrained_along`].
    pub(crate) dqdd: TanQ,
    /// `d mu` along the directions (12 x P; rows past the set's count zero), written by
    /// [`constrained_along`].
    pub(crate) dmu: TanQ,
}

impl Default for AlongWorkspace {
    fn default() -> Self {
        Self::new(0)
    }
}

impl AlongWorkspace {
    /// Buffers for `p` columns.
    pub(crate) fn new(p: usize) -> Self {
        AlongWorkspace {
            r1: TanQ::zeros(p),
            r2: TanQ::zeros(p),
            row: RowDVector::zeros(p),
            dqdd: TanQ::zeros(p),
            dmu: TanQ::zeros(p),
        }
    }

    /// Sized for `p` columns (allocating only when the count changes).
    fn fit(&mut self, p: usize) {
        if self.r1.ncols() != p {
            *self = Self::new(p);
        }
    }
}

/// `m[(i, .)] = -(j_q dq + j_qd dqd)`: one row `j = (j_q, j_qd)` (1 x 24) of a right-hand
/// side's state Jacobian along the directions, written in place (`tmp` holds the velocity
/// part; the same products and sums as the allocating expression).
fn minus_along(
    m: &mut TanQ,
    i: usize,
    j: &SMatrix<f64, 1, NSTATE>,
    dq: &TanQ,
    dqd: &TanQ,
    tmp: &mut RowDVector<f64>,
) {
    let mut out = m.row_mut(i);
    j.fixed_columns::<NQ>(0).mul_to(dq, &mut out);
    j.fixed_columns::<NQ>(NQ).mul_to(dqd, tmp);
    for (o, b) in out.iter_mut().zip(tmp.iter()) {
        *o = -(*o + *b);
    }
}

/// The constrained dynamics at `(t, q, qd)` under the generalised force `tau` (held fixed)
/// and their derivatives along the `P` state directions `(dq, dqd)` (12 x P each) and
/// along the joint torques `u_cols` (indices into the eight): the linearised KKT system of
/// [`crate::constrained_dynamics_derivatives::constrained_derivatives_at`] (the same set-up,
/// toe rows' rates and solve) with its right-hand sides combined along the directions
/// first (`P + 8` solves instead of `24 + 8`); `p_state` is the constant tangent model of
/// `model`. Returns the record with the torque columns
/// `u_cols` filled (the others and the state blocks zero) and writes `(dqdd, dmu)` along
/// the directions into `along` (sized here for `P` columns).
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
    p_state: &TangentModel<NSTATE>,
    ws: &mut Workspace,
    along: &mut AlongWorkspace,
) -> Result<ConstrainedDerivatives> {
    let w = stabilization;
    let p = dq.ncols();
    along.fit(p);
    let lin = linearised_at(model, p_state, set, t, q, qd, tau, w, ws)?;
    let rates = toe_row_rates(set, &lin.terms, w);
    let AlongWorkspace {
        r1,
        r2,
        row,
        dqdd,
        dmu,
    } = along;
    // the right-hand sides along the directions: R = -(d terms / d state) [dq; dqd]
    for i in 0..NQ {
        let jac = SMatrix::<f64, 1, NSTATE>::from_fn(|_, k| lin.terms.tau[i].d[k]);
        minus_along(r1, i, &jac, dq, dqd, row);
    }
    r2.fill(0.0);
    let mut r = 0;
    for c in set.items() {
        match c {
            Constraint::Toe { .. } => {
                for k in 0..2 {
                    let jac = rates.fixed_rows::<1>(r + k).into_owned();
                    minus_along(r2, r + k, &jac, dq, dqd, row);
                }
            }
            Constraint::Lock { dof, .. } | Constraint::Path { dof, .. } => {
                if w != 0.0 {
                    for j in 0..p {
                        r2[(r, j)] = -(dq[(*dof, j)] * (w * w) + dqd[(*dof, j)] * (2.0 * w));
                    }
                }
            }
        }
        r += c.rows();
    }
    let mut out = ConstrainedDerivatives::of(&lin.sol);
    for j in 0..p {
        let (a, b) = lin
            .kkt
            .solve(r1.column(j).into_owned(), &r2.column(j).into_owned());
        dqdd.set_column(j, &a);
        dmu.set_column(j, &b);
    }
    for &k in u_cols {
        let mut e = VecQ::zeros();
        e[4 + k] = 1.0;
        let (a, b) = lin.kkt.solve(e, &VecQ::zeros());
        out.qdd_du.set_column(k, &a);
        out.mu_du.set_column(k, &b);
    }
    Ok(out)
}
