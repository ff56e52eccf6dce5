//! Run sensitivities: the exact Jacobian of the final state of a simulated phase (the
//! discrete RK4 map of [`crate::integrator::simulate`], projection included) with
//! respect to the start state, the torques (a table, a per-stage table, a toe-force law's
//! feed-forward), the robot parameters, the ground points of the held toes, the joint
//! rows' targets (tabulated paths' knots included), a toe-force law's numbers and the end
//! time, through the event that ends the phase and an optional plastic impact.
//!
//! The run is first simulated as [`simulate`] does (its checks, its event search); then
//! it is replayed step by step, each quantity carrying its derivatives along `P`
//! directions (the columns of [`Columns`]), as a 12 x P matrix beside the value:
//!
//! - a stage evaluation `qdd = f(t, q, qd, u(t), p)` gets
//!   `dqdd = f_q dq + f_qd dqd + f_u du + f_p dp + f_t dt` from
//!   [`constrained_derivatives_at`](crate::constrained_dynamics_derivatives::constrained_derivatives_at) and [`constrained_parameter_derivatives_at`] (Baumgarte
//!   terms included), `f_t` from the slope of the torque table and the time derivative of
//!   a joint path's acceleration right-hand side (a tabulated path's by its Hermite
//!   weights, [`crate::drive_derivatives`]); a toe-force law's stance torques then move so
//!   that the stance multipliers stay at the desired force (a 4 x 4 solve per direction);
//! - the RK4 combinations are linear in the stage values, the step size `h` and the stage
//!   times `t + c h` (the end time moves `h = (t_end - t0) / n` at a fixed step count `n`);
//! - the projection of a step (`q <- q - z`, `qd <- qd - z_v`, where
//!   `[M -A^T; A 0] [z; y] = [0; Phi]` and `[M -A^T; A 0] [z_v; y_v] = [0; A qd - b']` at the
//!   unprojected state) is differentiated as the KKT systems they are: with the
//!   right-hand sides `-(dM z - dA^T y)` and `dPhi - dA z` (and their rate counterparts)
//!   from tangent Newton-Euler passes, solved with the same Schur complement;
//! - an event `g(x(s)) = 0` ending the last step (size `s`, found by the integrator's
//!   search) moves with the inputs: `ds = -(dg/dx dx|_s + dg/dp) / (dg/dx dx/ds)`, and
//!   the final state gets the saltation term `dx/ds ds`, `dx/ds` the derivative of the
//!   RK4 step (with its projection) with respect to its size;
//! - a plastic impact after a touchdown, `qd+ = qd - z_v` for the set with the landed toe
//!   held, is differentiated as the rate projection.
//!
//! docs/derivatives.md (section "Run sensitivities") writes the equations out.

use nalgebra::{Const, Dyn, OMatrix, RowDVector};

use nalgebra::{Matrix4, Vector4};

use crate::constrained_dynamics_derivatives::{
    constrained_derivatives_with, constrained_parameter_derivatives_at, ConstrainedDerivatives,
};
use crate::constraints::{Constraint, ConstraintSet, JointPath};
use crate::drive_derivatives::{
    com_tangent, desired_force_omega, desired_force_partials, hermite_jerk, hermite_weights,
    law_directions,
};
use crate::error::{Error, Result};
use crate::force_control::ToeForceLaw;
use crate::forward_dynamics::{generalized_torque, impact, project_into, schur, VecU, Workspace};
use crate::integrator::{
    simulate, Event, EventKind, SimOptions, Torques, Trajectory, MAX_PROJECTIONS,
};
use crate::inverse_dynamics_derivatives::{
    mass_matrix_at, seeded_state, state_tangent_pass, tangent_pass, TangentModel, TangentTerms,
    NPARAM, NSTATE,
};
use crate::kinematics::{Kinematics, MatQ, VecQ, V2};
use crate::linalg::factor_in_place;
use crate::mass_matrix::mass_matrix_into;
use crate::model::{Model, NQ, NTOE, NU, TOE_NAMES};
use crate::seeded_sensitivity::{constrained_along, AlongWorkspace, StepTangent};
use crate::tangent::Tangent;

/// 12 x P: the derivatives of 12 values along the P directions.
pub type TanQ = OMatrix<f64, Const<NQ>, Dyn>;
type TanU = OMatrix<f64, Const<NU>, Dyn>;
type Row = RowDVector<f64>;

/// What to differentiate with respect to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Wrt {
    /// The start state `(q0, qd0)` (24 columns).
    pub x0: bool,
    /// The torques: every entry of a [`Torques::Table`]'s values (row-major, `K x 8`
    /// columns) or of a [`Torques::Constant`] (8 columns); none for [`Torques::Zero`].
    pub torques: bool,
    /// The 18 robot parameters, in the order of
    /// [`crate::inverse_dynamics_derivatives::PARAMETER_NAMES`].
    pub params: bool,
    /// The ground points of the held toes ([`Constraint::Toe`], 2 columns each, x then y,
    /// in the order of the set).
    pub points: bool,
    /// The targets of the joint rows, in the order of the set: a [`Constraint::Lock`]'s
    /// angle (1 column), a harmonic [`JointPath`]'s offset, amplitude, omega and phase (4),
    /// a tabulated one's knot angles then knot rates (2 per knot).
    pub targets: bool,
    /// The numbers of a toe-force law ([`Torques::ToeForce`]): its force series' sine and
    /// cosine coefficients, the reference's start CoM and velocity, the gains
    /// ([`crate::drive_derivatives::law_directions`]); none for another drive.
    pub law: bool,
    /// The end time `t_end` (1 column), at a fixed number of steps.
    pub t_end: bool,
    /// The base frequency `omega` of a toe-force law's force series (1 column; none for
    /// another drive): the series' every harmonic `n omega` and the reference's integrals
    /// move with it.
    pub omega: bool,
}

/// Where each block of directions starts among the columns (None: not asked for).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Columns {
    /// First column of the start state (24 columns: q0, then qd0).
    pub x0: Option<usize>,
    /// First column of the torque entries and their number.
    pub torques: Option<(usize, usize)>,
    /// First column of the 18 parameters.
    pub params: Option<usize>,
    /// First column of the ground points and their number (2 per held toe).
    pub points: Option<(usize, usize)>,
    /// First column of the joint rows' targets and their number.
    pub targets: Option<(usize, usize)>,
    /// First column of the toe-force law's numbers and their number.
    pub law: Option<(usize, usize)>,
    /// The column of the end time.
    pub t_end: Option<usize>,
    /// The column of the toe-force law's frequency `omega`.
    pub omega: Option<usize>,
    /// Number of columns.
    pub total: usize,
}

impl Columns {
    pub(crate) fn new(
        wrt: Wrt,
        n_torques: usize,
        n_points: usize,
        n_targets: usize,
        n_law: usize,
    ) -> Self {
        let mut k = 0;
        let mut take = |on: bool, n: usize| {
            if on {
                k += n;
                Some(k - n)
            } else {
                None
            }
        };
        let x0 = take(wrt.x0, 2 * NQ);
        let torques = take(wrt.torques, n_torques).map(|c| (c, n_torques));
        let params = take(wrt.params, NPARAM);
        let points = take(wrt.points, n_points).map(|c| (c, n_points));
        let targets = take(wrt.targets, n_targets).map(|c| (c, n_targets));
        let law = take(wrt.law, n_law).map(|c| (c, n_law));
        let t_end = take(wrt.t_end, 1);
        let omega = take(wrt.omega && n_law > 0, 1);
        Columns {
            x0,
            torques,
            params,
            points,
            targets,
            law,
            t_end,
            omega,
            total: k,
        }
    }
}

/// The plastic impact after a touchdown and its derivatives.
#[derive(Debug, Clone, PartialEq)]
pub struct ImpactSensitivities {
    /// The rates before the impact.
    pub qd_minus: VecQ,
    /// The impulses of the set's rows (the phase's rows, then the landed toe's two).
    pub impulses: Vec<f64>,
    /// `d(impulses)/d(directions)`, one row per impulse (`len(impulses) x P`, row-major).
    pub impulses_d: Vec<f64>,
    /// `d(q, qd-)/d(directions)` before the impact (24 x P).
    pub dx_minus: OMatrix<f64, Dyn, Dyn>,
}

/// The final state of a run and its derivatives.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSensitivities {
    /// Final coordinates (after the impact, if any: they do not change in it).
    pub q: VecQ,
    /// Final rates (after the impact, if any).
    pub qd: VecQ,
    /// The event that ended the phase (its time: the end time, or the event time).
    pub event: Event,
    /// The layout of the columns.
    pub columns: Columns,
    /// `d(q, qd)/d(directions)`: 24 x P (rows q then qd).
    pub dx: OMatrix<f64, Dyn, Dyn>,
    /// `d t_event / d(directions)` (P; for a phase ending at `t_end`, 1 in its column).
    pub dt_event: Vec<f64>,
    /// The step size of the run.
    pub h: f64,
    /// Number of steps taken (the event step included).
    pub steps: usize,
    /// The impact, when asked for and the phase ended in a touchdown.
    pub impact: Option<ImpactSensitivities>,
    /// For a touchdown: the landed toe's position (the ground point of the next phase)
    /// and its derivatives (2 x P, row-major).
    pub landing: Option<(V2, Vec<f64>)>,
}

/// The torque entries of `torques` that are directions: the values of a table, of a
/// per-stage table, of a constant, or of a toe-force law's feed-forward; an error for
/// applied toe forces.
pub fn torque_entries(torques: &Torques) -> Result<usize> {
    match torques {
        Torques::Zero => Ok(0),
        Torques::Constant(_) => Ok(NU),
        Torques::Table { values, .. } => Ok(values.len() * NU),
        Torques::Stages(rows) => Ok(rows.len() * NU),
        Torques::ToeForce(law) => match law.swing() {
            None => Ok(0),
            Some(sw) => torque_entries(sw.feedforward()),
        },
        Torques::Loaded(..) => Err(Error::arg(
            "torques",
            "run sensitivities are not available with forces applied at the toes",
        )),
    }
}

/// Number of target directions of a joint constraint (None: not a joint row).
fn target_count(c: &Constraint) -> Option<usize> {
    match c {
        Constraint::Toe { .. } => None,
        Constraint::Lock { .. } => Some(1),
        Constraint::Path {
            path: JointPath::Harmonic { .. },
            ..
        } => Some(4),
        Constraint::Path {
            path: JointPath::Table(tab),
            ..
        } => Some(2 * tab.knots().0.len()),
    }
}

/// One target direction of a joint row: `(row, column, d theta, d theta', d theta'')`.
type TargetTerm = (usize, usize, f64, f64, f64);

/// The target directions of the joint rows of `set` at time `t`, the first at column
/// `off`, written into `out` (cleared first; a replay keeps its capacity from one
/// evaluation to the next).
fn target_terms(set: &ConstraintSet, off: usize, t: f64, out: &mut Vec<TargetTerm>) {
    out.clear();
    let (mut r, mut col) = (0, off);
    for c in set.items() {
        match c {
            Constraint::Lock { .. } => {
                out.push((r, col, 1.0, 0.0, 0.0));
                col += 1;
            }
            Constraint::Path {
                path:
                    JointPath::Harmonic {
                        amplitude: a,
                        omega: w,
                        phase,
                        ..
                    },
                ..
            } => {
                let (sn, cs) = (w * t + phase).sin_cos();
                out.push((r, col, 1.0, 0.0, 0.0));
                out.push((r, col + 1, cs, -w * sn, -w * w * cs));
                out.push((
                    r,
                    col + 2,
                    -a * t * sn,
                    -a * sn - a * w * t * cs,
                    -2.0 * a * w * cs + a * w * w * t * sn,
                ));
                out.push((r, col + 3, -a * sn, -a * w * cs, a * w * w * sn));
                col += 4;
            }
            Constraint::Path {
                path: JointPath::Table(tab),
                ..
            } => {
                let n = tab.knots().0.len();
                for (i, rate, w) in hermite_weights(tab, t) {
                    if w != [0.0; 4] {
                        out.push((r, col + i + if rate { n } else { 0 }, w[0], w[1], w[2]));
                    }
                }
                col += 2 * n;
            }
            Constraint::Toe { .. } => {}
        }
        r += c.rows();
    }
}

/// One evaluation with its derivatives (written in place by [`Replay::eval`]).
struct Eval {
    qdd: VecQ,
    mu: VecQ,
    dqdd: TanQ,
    dmu: TanQ,
    /// A toe-force law's stance torques' derivatives (4 x P; written when `stance` is set).
    dus: StanceTan,
    /// A toe-force law's stance torques' indices in `u` (None: not a toe-force law).
    stance: Option<[usize; 4]>,
}

impl Eval {
    /// An evaluation of `p` columns, all zero.
    fn new(p: usize) -> Self {
        Eval {
            qdd: VecQ::zeros(),
            mu: VecQ::zeros(),
            dqdd: tan_zeros(p),
            dmu: tan_zeros(p),
            dus: StanceTan::zeros(p),
            stance: None,
        }
    }

    /// Sized for `p` columns (allocating only when the count changes).
    fn fit(&mut self, p: usize) {
        if self.dqdd.ncols() != p {
            *self = Self::new(p);
        }
    }
}

/// 4 x P: the derivatives of the four stance torques.
type StanceTan = OMatrix<f64, Const<4>, Dyn>;

/// A state with its derivatives.
#[derive(Clone)]
struct State {
    t: f64,
    q: VecQ,
    qd: VecQ,
    dt: Row,
    dq: TanQ,
    dqd: TanQ,
}

impl State {
    /// The state `(0, 0, 0)` with `p` zero derivative columns.
    fn new(p: usize) -> Self {
        State {
            t: 0.0,
            q: VecQ::zeros(),
            qd: VecQ::zeros(),
            dt: Row::zeros(p),
            dq: tan_zeros(p),
            dqd: tan_zeros(p),
        }
    }
}

/// The buffers of one evaluation ([`Replay::eval`]) along `P` columns.
struct EvalBuffers {
    /// `du` of the given torques (8 x P).
    du: TanU,
    /// The slope term of a torque table (8 x P).
    du_slope: TanU,
    /// `d tau_S` of a swing law's spine servo (1 x P).
    spine: Row,
    /// One servo's torque derivative (1 x P).
    servo: Row,
    /// One 12 x P product.
    prod: TanQ,
    /// The right-hand sides that move gamma alone (12 x P).
    g: TanQ,
    /// `S^-1 g` (rows `0..n`).
    sg: TanQ,
    /// The joint rows' target directions at the stage time.
    targets: Vec<TargetTerm>,
    /// `d lambda_des` of a toe-force law (x then y, 1 x P each).
    dl: [Row; 2],
    /// Three row products (1 x P).
    rows: [Row; 3],
}

impl EvalBuffers {
    fn new(p: usize) -> Self {
        EvalBuffers {
            du: TanU::zeros(p),
            du_slope: TanU::zeros(p),
            spine: Row::zeros(p),
            servo: Row::zeros(p),
            prod: tan_zeros(p),
            g: tan_zeros(p),
            sg: tan_zeros(p),
            targets: Vec::new(),
            dl: [Row::zeros(p), Row::zeros(p)],
            rows: [Row::zeros(p), Row::zeros(p), Row::zeros(p)],
        }
    }

    fn fit(&mut self, p: usize) {
        if self.du.ncols() != p {
            let targets = std::mem::take(&mut self.targets);
            *self = Self::new(p);
            self.targets = targets;
        }
    }
}

impl Default for EvalBuffers {
    fn default() -> Self {
        Self::new(0)
    }
}

/// The buffers of the KKT systems of a projection or an impact
/// ([`Replay::kkt_tangent`]) along `P` columns.
struct KktBuffers {
    /// The right-hand sides: `r1` (the equations of motion), `r2` (the set's rows).
    r1: TanQ,
    r2: TanQ,
    /// `-M^-1 r1`.
    a: TanQ,
    /// `r2 - A (-M^-1 r1)` (rows `0..n`).
    rhs: TanQ,
    /// The solution `dz`, `dy` (the rows of `dy` past the set's count zero).
    dz: TanQ,
    dy: TanQ,
    /// A projection's position solution `dz`, kept while its rate system is solved.
    dz_position: TanQ,
    /// Three row products (1 x P).
    rows: [Row; 3],
    /// The joint rows' target directions.
    targets: Vec<TargetTerm>,
}

impl KktBuffers {
    fn new(p: usize) -> Self {
        KktBuffers {
            r1: tan_zeros(p),
            r2: tan_zeros(p),
            a: tan_zeros(p),
            rhs: tan_zeros(p),
            dz: tan_zeros(p),
            dy: tan_zeros(p),
            dz_position: tan_zeros(p),
            rows: [Row::zeros(p), Row::zeros(p), Row::zeros(p)],
            targets: Vec::new(),
        }
    }

    fn fit(&mut self, p: usize) {
        if self.r1.ncols() != p {
            let targets = std::mem::take(&mut self.targets);
            *self = Self::new(p);
            self.targets = targets;
        }
    }
}

impl Default for KktBuffers {
    fn default() -> Self {
        Self::new(0)
    }
}

/// The buffers of one RK4 step ([`Replay::step`]) along `P` columns: `dh / 2`, `dh / 6`,
/// the three inner stage states and their evaluations, the step's end and its evaluation.
struct StepBuffers {
    half: Row,
    sixth: Row,
    stages: [State; 3],
    evals: [Eval; 3],
    end: State,
    end_eval: Eval,
}

impl StepBuffers {
    fn new(p: usize) -> Self {
        StepBuffers {
            half: Row::zeros(p),
            sixth: Row::zeros(p),
            stages: std::array::from_fn(|_| State::new(p)),
            evals: std::array::from_fn(|_| Eval::new(p)),
            end: State::new(p),
            end_eval: Eval::new(p),
        }
    }

    fn fit(&mut self, p: usize) {
        if self.half.ncols() != p {
            *self = Self::new(p);
        }
    }
}

impl Default for StepBuffers {
    fn default() -> Self {
        Self::new(0)
    }
}

/// The workspace of a replay: the buffers of its steps, evaluations and projections,
/// sized at the first use (again only if the column count changes: an event step's one
/// extra column) and overwritten in place, so that a step allocates none of them (as the
/// integrator's [`Workspace`] and the lanes' workspaces). Each part is moved out of the
/// replay while it is in use (a move of the buffers' handles, not of their contents).
#[derive(Default)]
struct ReplayWorkspace {
    eval: EvalBuffers,
    kkt: KktBuffers,
    step: StepBuffers,
}

struct Replay<'a> {
    model: &'a Model,
    set: &'a ConstraintSet,
    torques: &'a Torques,
    w: f64,
    tol: f64,
    project: bool,
    cols: Columns,
    ws: Workspace,
    /// The buffers of the evaluations along a seed's columns ([`constrained_along`]).
    along: AlongWorkspace,
    /// Constant tangent model; the same with neither gravity nor spring.
    p_state: TangentModel<NSTATE>,
    p_state_inertial: TangentModel<NSTATE>,
    /// Parameter-seeded tangent models (when the parameters are directions).
    p_param: Option<(TangentModel<NPARAM>, TangentModel<NPARAM>)>,
    /// Evaluations made (the row of a per-stage torque table), counted as the
    /// integrator's stepper counts them.
    evals: usize,
    /// The torque entries that are directions of this replay (all of them, or a share of
    /// them when the directions are split between threads; see [`Share`]).
    torque_range: (usize, usize),
    /// Whether the multipliers' derivatives are needed (a lift-off event).
    need_mu: bool,
    /// A seed matrix (`cols.total x n`, rows in the layout of `cols`): the replay then
    /// carries its `n` columns, the input directions entering as the seed's rows.
    seed: Option<&'a Mat>,
    /// Number of columns carried (`cols.total`, or the seed's `n`; one more inside an
    /// event step).
    width: usize,
    /// The buffers of the steps, evaluations and projections.
    rw: ReplayWorkspace,
}

/// A dense matrix (the seeds and the Jacobians' layout).
pub(crate) type Mat = OMatrix<f64, Dyn, Dyn>;

/// The share of the start-state and torque directions one replay computes: the replays of
/// one run over disjoint shares give the columns of the whole Jacobian (every column of a
/// forward-mode pass is independent of the others).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Share {
    /// Start-state directions `lo..hi` (of 24).
    pub(crate) x0: (usize, usize),
    /// Torque entries `lo..hi`.
    pub(crate) torques: (usize, usize),
}

/// The outer product `col row`.
fn outer(col: &VecQ, row: &Row) -> TanQ {
    col * row
}

fn tan_zeros(p: usize) -> TanQ {
    TanQ::zeros(p)
}

impl Replay<'_> {
    fn p(&self) -> usize {
        self.width
    }

    /// `m[(r, .)] += v e_col`: the input direction `col` of the layout (its seed row when
    /// seeded; an event step's extra column is no input and has no seed entry).
    fn put(&self, m: &mut TanQ, r: usize, col: usize, v: f64) {
        match self.seed {
            None => m[(r, col)] += v,
            Some(sd) => {
                for j in 0..sd.ncols() {
                    m[(r, j)] += v * sd[(col, j)];
                }
            }
        }
    }

    /// `row += v e_col` (see [`Replay::put`]).
    fn put_row(&self, row: &mut Row, col: usize, v: f64) {
        match self.seed {
            None => row[col] += v,
            Some(sd) => {
                for j in 0..sd.ncols() {
                    row[j] += v * sd[(col, j)];
                }
            }
        }
    }

    /// `m += a E`, `E` the unit columns `off..off + NPARAM` (their seed rows when seeded;
    /// `tmp` holds the product).
    fn put_params(
        &self,
        m: &mut TanQ,
        off: usize,
        a: &crate::inverse_dynamics_derivatives::MatQP,
        tmp: &mut TanQ,
    ) {
        match self.seed {
            None => {
                let mut c = m.fixed_columns_mut::<NPARAM>(off);
                c += a;
            }
            Some(sd) => {
                let k = sd.ncols();
                a.mul_to(&sd.rows(off, NPARAM), &mut tmp.columns_mut(0, k));
                let mut c = m.columns_mut(0, k);
                c += tmp.columns(0, k);
            }
        }
    }

    /// u(t) of the time-based torques `torques` (the phase's, or a swing law's
    /// feed-forward), and du/d(directions) written into `du`, the stage time carrying
    /// derivatives `dt` (`slope`: the buffer of a table's slope term).
    fn torque_tangent(
        &self,
        torques: &Torques,
        t: f64,
        dt: &Row,
        du: &mut TanU,
        slope_du: &mut TanU,
    ) -> VecU {
        let u = torques.at(t);
        du.fill(0.0);
        let (slope, weights): (VecU, [(usize, f64); 2]) = match torques {
            Torques::Constant(_) => (VecU::zeros(), [(0, 1.0), (0, 0.0)]),
            Torques::Table { times, values } => {
                let n = times.len();
                if n == 1 || t <= times[0] {
                    (VecU::zeros(), [(0, 1.0), (0, 0.0)])
                } else if t >= times[n - 1] {
                    (VecU::zeros(), [(n - 1, 1.0), (0, 0.0)])
                } else {
                    let k = times.partition_point(|&tk| tk <= t) - 1;
                    let span = times[k + 1] - times[k];
                    let s = (t - times[k]) / span;
                    let a = VecU::from_column_slice(&values[k]);
                    let b = VecU::from_column_slice(&values[k + 1]);
                    ((b - a) / span, [(k, 1.0 - s), (k + 1, s)])
                }
            }
            _ => return u,
        };
        if let Some((off, _)) = self.cols.torques {
            let (lo, hi) = self.torque_range;
            for (row, wgt) in weights {
                if wgt != 0.0 {
                    for j in 0..NU {
                        let e = row * NU + j;
                        if (lo..hi).contains(&e) {
                            du[(j, off + e - lo)] += wgt;
                        }
                    }
                }
            }
        }
        if slope.iter().any(|v| *v != 0.0) {
            slope.mul_to(dt, slope_du);
            *du += &*slope_du;
        }
        u
    }

    /// `d gamma / dt` of the rows (harmonic paths only; the others do not depend on t).
    fn gamma_rate(&self, t: f64) -> Option<VecQ> {
        let mut g = VecQ::zeros();
        let mut any = false;
        let mut r = 0;
        for c in self.set.items() {
            if let Constraint::Path { path, .. } = c {
                let (_, thd, thdd) = path.eval(t);
                let thddd = match path {
                    JointPath::Harmonic {
                        amplitude,
                        omega,
                        phase,
                        ..
                    } => amplitude * omega * omega * omega * (omega * t + phase).sin(),
                    JointPath::Table(tab) => hermite_jerk(tab, t),
                };
                g[r] = thddd + 2.0 * self.w * thdd + self.w * self.w * thd;
                any = true;
            }
            r += c.rows();
        }
        any.then_some(g)
    }

    /// The torques of the evaluation at `s` that are not a toe-force law's own stance
    /// torques: `u`, with `du` written into `eb.du` and a swing law's spine servo's
    /// `d tau_S` into `eb.spine` (the flag: whether there is one). For a toe-force law `u`
    /// is not used (the law gives it).
    fn given_torques(&self, s: &State, eb: &mut EvalBuffers) -> (VecU, bool) {
        match self.torques {
            Torques::Stages(rows) => {
                let k = self.evals.min(rows.len() - 1);
                eb.du.fill(0.0);
                if let Some((off, _)) = self.cols.torques {
                    let (lo, hi) = self.torque_range;
                    for j in 0..NU {
                        let e = k * NU + j;
                        if (lo..hi).contains(&e) {
                            eb.du[(j, off + e - lo)] = 1.0;
                        }
                    }
                }
                (VecU::from_column_slice(&rows[k]), false)
            }
            Torques::ToeForce(law) => match law.swing() {
                None => {
                    eb.du.fill(0.0);
                    (VecU::zeros(), false)
                }
                Some(sw) => {
                    self.torque_tangent(sw.feedforward(), s.t, &s.dt, &mut eb.du, &mut eb.du_slope);
                    eb.spine.fill(0.0);
                    let mut spine = false;
                    for sv in sw.servos() {
                        // tau = k_p (theta(t) - q) + k_d (theta'(t) - qd)
                        let (_, th1, th2) = sv.target.eval(s.t);
                        let rate = sv.kp * th1 + sv.kd * th2;
                        for j in 0..s.dt.len() {
                            eb.servo[j] = -(s.dq[(sv.dof, j)] * sv.kp) - s.dqd[(sv.dof, j)] * sv.kd
                                + s.dt[j] * rate;
                        }
                        if sv.dof == 3 {
                            eb.spine += &eb.servo;
                            spine = true;
                        } else {
                            let mut r = eb.du.row_mut(sv.dof - 4);
                            r += &eb.servo;
                        }
                    }
                    (VecU::zeros(), spine)
                }
            },
            other => {
                let u = self.torque_tangent(other, s.t, &s.dt, &mut eb.du, &mut eb.du_slope);
                (u, false)
            }
        }
    }

    /// The evaluation at `s` with its derivatives, written into `out`.
    fn eval(&mut self, s: &State, out: &mut Eval) -> Result<()> {
        let mut eb = std::mem::take(&mut self.rw.eval);
        let done = self.eval_with(s, out, &mut eb);
        self.rw.eval = eb;
        done
    }

    fn eval_with(&mut self, s: &State, out: &mut Eval, eb: &mut EvalBuffers) -> Result<()> {
        let p = self.p();
        eb.fit(p);
        out.fit(p);
        let (u_given, spine) = self.given_torques(s, eb);
        self.evals += 1;
        let law = match self.torques {
            Torques::ToeForce(law) => Some(law.as_ref()),
            _ => None,
        };
        // the value: the integrator's own evaluation
        let (value, tau) = match law {
            Some(law) => {
                let (u, spine, acc) = law.evaluate_driven(
                    self.model,
                    self.set,
                    s.t,
                    &s.q,
                    &s.qd,
                    self.w,
                    &mut self.ws,
                )?;
                let mut tau = generalized_torque(&u);
                tau[3] = spine;
                (Some((acc.qdd, acc.multipliers)), tau)
            }
            None => (None, generalized_torque(&u_given)),
        };
        // the multipliers' derivatives are needed by a lift-off event and a toe-force law
        // only (elsewhere they stay zero: two of the four products of every evaluation)
        let need_mu = self.need_mu || law.is_some();
        let (d, row3) = if self.seed.is_some() && !spine {
            // few seeded columns: the linearised KKT system solved along them directly, and
            // along the torques that move (all of them, or a toe-force law's stance torques)
            let mut u_cols = [0usize; NU];
            let n_cols = if eb.du.iter().any(|v| *v != 0.0) {
                u_cols = std::array::from_fn(|k| k);
                NU
            } else if let Some(law) = law {
                let (toes, _) = law.stance_rows(self.set)?;
                u_cols[..4].copy_from_slice(&[
                    2 * toes[0],
                    2 * toes[0] + 1,
                    2 * toes[1],
                    2 * toes[1] + 1,
                ]);
                4
            } else {
                0
            };
            let d = constrained_along(
                self.model,
                self.set,
                s.t,
                &s.q,
                &s.qd,
                &tau,
                self.w,
                &s.dq,
                &s.dqd,
                &u_cols[..n_cols],
                &self.p_state,
                &mut self.ws,
                &mut self.along,
            )?;
            d.qdd_du.mul_to(&eb.du, &mut out.dqdd);
            out.dqdd += &self.along.dqdd;
            d.mu_du.mul_to(&eb.du, &mut out.dmu);
            out.dmu += &self.along.dmu;
            (d, (VecQ::zeros(), VecQ::zeros()))
        } else {
            let (d, row3) = constrained_derivatives_with(
                &self.p_state,
                self.model,
                self.set,
                s.t,
                &s.q,
                &s.qd,
                &tau,
                self.w,
                spine,
                &mut self.ws,
            )?;
            // (f_q dq + f_qd dqd) + f_u du, each product into its buffer
            d.qdd_dq.mul_to(&s.dq, &mut out.dqdd);
            d.qdd_dqd.mul_to(&s.dqd, &mut eb.prod);
            out.dqdd += &eb.prod;
            d.qdd_du.mul_to(&eb.du, &mut eb.prod);
            out.dqdd += &eb.prod;
            if need_mu {
                d.mu_dq.mul_to(&s.dq, &mut out.dmu);
                d.mu_dqd.mul_to(&s.dqd, &mut eb.prod);
                out.dmu += &eb.prod;
                d.mu_du.mul_to(&eb.du, &mut eb.prod);
                out.dmu += &eb.prod;
            } else {
                out.dmu.fill(0.0);
            }
            (d, row3)
        };
        if spine {
            row3.0.mul_to(&eb.spine, &mut eb.prod);
            out.dqdd += &eb.prod;
            if need_mu {
                row3.1.mul_to(&eb.spine, &mut eb.prod);
                out.dmu += &eb.prod;
            }
        }
        if let Some(off) = self.cols.params {
            let (a, b) = constrained_parameter_derivatives_at(
                self.model,
                self.set,
                s.t,
                &s.q,
                &s.qd,
                &tau,
                self.w,
                &mut self.ws,
            )?;
            self.put_params(&mut out.dqdd, off, &a, &mut eb.prod);
            if need_mu {
                self.put_params(&mut out.dmu, off, &b, &mut eb.prod);
            }
        }
        // right-hand sides that move gamma alone: a harmonic path's time derivative along
        // the stage time, a held toe's ground point through the Baumgarte terms (w^2)
        eb.g.fill(0.0);
        let mut any = false;
        if s.dt.iter().any(|v| *v != 0.0) {
            if let Some(rate) = self.gamma_rate(s.t) {
                rate.mul_to(&s.dt, &mut eb.prod);
                eb.g += &eb.prod;
                any = true;
            }
        }
        if let (Some((off, _)), true) = (self.cols.points, self.w != 0.0) {
            let mut r = 0;
            let mut k = 0;
            for c in self.set.items() {
                if let Constraint::Toe { .. } = c {
                    for a in 0..2 {
                        self.put(&mut eb.g, r + a, off + 2 * k + a, self.w * self.w);
                    }
                    k += 1;
                    any = true;
                }
                r += c.rows();
            }
        }
        if let Some((off, _)) = self.cols.targets {
            let w = self.w;
            target_terms(self.set, off, s.t, &mut eb.targets);
            for &(r, col, th, thd, thdd) in &eb.targets {
                // gamma = theta'' - 2 w (qd - theta') - w^2 (q - theta)
                self.put(&mut eb.g, r, col, thdd + 2.0 * w * thd + w * w * th);
                any = true;
            }
        }
        if any && eb.g.iter().any(|v| *v != 0.0) {
            let mut factor = mass_matrix_at(self.model, &s.q);
            factor_in_place(&mut factor);
            let (x, cs) = schur(&factor, &self.ws.rows)?;
            let n = self.ws.rows.n;
            let (_, sinv) = dense_inverses(&factor, &cs, n);
            sinv.view((0, 0), (n, n))
                .mul_to(&eb.g.rows(0, n), &mut eb.sg.rows_mut(0, n));
            x.columns(0, n).mul_to(&eb.sg.rows(0, n), &mut eb.prod);
            out.dqdd += &eb.prod;
            if need_mu {
                let mut top = out.dmu.rows_mut(0, n);
                top += eb.sg.rows(0, n);
            }
        }
        out.stance = match law {
            Some(law) => Some(self.law_correction(law, s, &d, out, eb)?),
            None => None,
        };
        let (qdd, mu) = value.unwrap_or((d.qdd, d.multipliers));
        out.qdd = qdd;
        out.mu = mu;
        Ok(())
    }

    /// The toe-force law's stance torques `u_s` move with the directions so that the
    /// stance rows' multipliers stay at the desired force, half on each toe:
    /// `dmu_sel + (dmu/du_s)_sel du_s = d lambda_des / 2`, solved for `du_s` (4 x P, into
    /// `e.dus`), which then moves `qdd` and `mu` through their `u` columns. `e.dqdd`,
    /// `e.dmu` come in at fixed stance torques. Returns the stance torques' indices in `u`.
    fn law_correction(
        &self,
        law: &ToeForceLaw,
        s: &State,
        d: &ConstrainedDerivatives,
        e: &mut Eval,
        eb: &mut EvalBuffers,
    ) -> Result<[usize; 4]> {
        let p = self.p();
        let (toes, [ra, rb]) = law.stance_rows(self.set)?;
        let cols = [2 * toes[0], 2 * toes[0] + 1, 2 * toes[1], 2 * toes[1] + 1];
        let sel = [ra, ra + 1, rb, rb + 1];
        let (kp, kd) = law.gains();
        let m = law.reference().mass;
        // d lambda_des: the CoM feedback -m (k_p dr_G + k_d dv_G), the time, the law's numbers
        let (tq, tqd, _) = seeded_state(&s.q, &s.qd, &VecQ::zeros());
        let (rg, vg) = com_tangent(&self.p_state, &tq, &tqd);
        let qcols = |t: &Tangent<NSTATE>, from: usize| -> nalgebra::SMatrix<f64, 1, NQ> {
            nalgebra::SMatrix::<f64, 1, NQ>::from_fn(|_, k| t.d[from + k])
        };
        let EvalBuffers { dl, rows, .. } = eb;
        let [dr, dv, dv2] = rows;
        for a in 0..2 {
            // dr = dr_G dq, dv = dv_G/dq dq + dv_G/dqd dqd
            qcols(&rg[a], 0).mul_to(&s.dq, dr);
            qcols(&vg[a], 0).mul_to(&s.dq, dv);
            qcols(&vg[a], NQ).mul_to(&s.dqd, dv2);
            *dv += &*dv2;
            let (cr, cv) = (-m * kp, m * kd);
            for j in 0..p {
                dl[a][j] = dr[j] * cr - dv[j] * cv;
            }
        }
        let (r, v) = (V2::new(rg[0].v, rg[1].v), V2::new(vg[0].v, vg[1].v));
        let (rate, own) = desired_force_partials(law, s.t, r, v);
        for (row, rate) in dl.iter_mut().zip(rate.iter()) {
            for (o, t) in row.iter_mut().zip(s.dt.iter()) {
                *o += t * rate;
            }
        }
        if let Some((off, n)) = self.cols.law {
            for (k, col) in own.iter().enumerate().take(n) {
                self.put_row(&mut dl[0], off + k, col.x);
                self.put_row(&mut dl[1], off + k, col.y);
            }
        }
        if let Some(c) = self.cols.omega {
            let dw = desired_force_omega(law, s.t);
            self.put_row(&mut dl[0], c, dw.x);
            self.put_row(&mut dl[1], c, dw.y);
        }
        if let (Some(off), Some((_, px))) = (self.cols.params, self.p_param.as_ref()) {
            let cst = |v: &VecQ| -> [Tangent<NPARAM>; NQ] {
                std::array::from_fn(|i| Tangent::constant(v[i]))
            };
            let (rp, vp) = com_tangent(px, &cst(&s.q), &cst(&s.qd));
            for a in 0..2 {
                for j in 0..NPARAM {
                    let v = -m * (kp * rp[a].d[j] + kd * vp[a].d[j]);
                    self.put_row(&mut dl[a], off + j, v);
                }
            }
        }
        let dm = Matrix4::from_fn(|i, j| d.mu_du[(sel[i], cols[j])]);
        let lu = dm.lu();
        #[allow(clippy::needless_range_loop)]
        // `col` indexes both rows of `dl`, `e.dmu` and `e.dus`
        for col in 0..p {
            let rhs = Vector4::from_fn(|i, _| 0.5 * dl[i % 2][col] - e.dmu[(sel[i], col)]);
            let us = lu.solve(&rhs).filter(|x| x.iter().all(|v| v.is_finite())).ok_or_else(|| {
                Error::SingularConstraints(format!(
                    "at t = {:.6} s the stance legs ({}, {}) cannot set the toe forces (their Jacobian is singular: a straight knee?)",
                    s.t, TOE_NAMES[toes[0]], TOE_NAMES[toes[1]]
                ))
            })?;
            for (j, &c) in cols.iter().enumerate() {
                e.dus[(j, col)] = us[j];
                for i in 0..NQ {
                    e.dqdd[(i, col)] += d.qdd_du[(i, c)] * us[j];
                    e.dmu[(i, col)] += d.mu_du[(i, c)] * us[j];
                }
            }
        }
        Ok(cols)
    }

    /// The rows, the factored M and the Schur complement at `(t, q, qd)` of `set`.
    fn rows_at(&mut self, set: &ConstraintSet, t: f64, q: &VecQ, qd: &VecQ) -> Result<()> {
        let ws = &mut self.ws;
        ws.kin.update_positions(self.model, q);
        ws.kin.update_velocities(self.model, qd);
        ws.kin.update_velocity_product_accelerations(self.model);
        mass_matrix_into(self.model, &ws.kin, &mut ws.mass);
        if !factor_in_place(&mut ws.mass) {
            return Err(Error::arg("q", "the mass matrix is not positive definite at this state (check the robot parameters)"));
        }
        set.evaluate(self.model, &ws.kin, t, q, qd, &mut ws.rows);
        Ok(())
    }

    /// The derivatives of `z` of the KKT system `[M -A^T; A 0] [z; y] = [0; e]` at the
    /// rows in `self.ws` (set `set`, state `s`): `e` is `Phi` (`rate` false) or
    /// `A qd - b'` (`rate` true). Returns `(z, y, dz, dy)`.
    /// What the position and the rate systems of [`Replay::kkt_tangent`] share at the rows
    /// in `self.ws` (state `s`): the Schur complement, the state's tangent pass (toe points
    /// and rates) and the dense `M^-1`, `S^-1`.
    fn kkt_parts(&self, s: &State) -> Result<KktParts> {
        let (x, cs) = schur(&self.ws.mass, &self.ws.rows)?;
        let pass_x = state_tangent_pass(&self.p_state, &s.q, &s.qd, &VecQ::zeros(), None, true);
        let (minv, sinv) = dense_inverses(&self.ws.mass, &cs, self.ws.rows.n);
        Ok(KktParts {
            x,
            cs,
            pass_x,
            minv,
            sinv,
        })
    }

    /// The derivatives of `z` of the KKT system `[M -A^T; A 0] [z; y] = [0; e]` at the
    /// rows in `self.ws` (set `set`, state `s`): `e` is `Phi` (`rate` false) or
    /// `A qd - b'` (`rate` true). Returns `(z, y)` and writes `dz`, `dy` into `kb`.
    fn kkt_tangent(
        &self,
        set: &ConstraintSet,
        s: &State,
        rate: bool,
        parts: &KktParts,
        kb: &mut KktBuffers,
    ) -> Result<(VecQ, VecQ)> {
        kb.fit(self.p());
        let rows = &self.ws.rows;
        let n = rows.n;
        let (x, cs) = (parts.x, &parts.cs);
        let mut y = VecQ::zeros();
        for k in 0..n {
            y[k] = if rate { rows.err_rate[k] } else { rows.err[k] };
        }
        cs.solve_in_place(&mut y);
        let z = x * y;
        let mut forces = [V2::zeros(); NTOE];
        let mut r = 0;
        for c in set.items() {
            if let Constraint::Toe { toe, .. } = c {
                forces[*toe] = V2::new(y[r], y[r + 1]);
            }
            r += c.rows();
        }
        // M z - A^T y and A z (qd = 0, no gravity, no spring), and the toe points and rates
        let pass_z = state_tangent_pass(
            &self.p_state_inertial,
            &s.q,
            &VecQ::zeros(),
            &z,
            Some(&forces),
            false,
        );
        let pass_x = &parts.pass_x;
        let qcols = |t: &Tangent<NSTATE>, from: usize| -> nalgebra::SMatrix<f64, 1, NQ> {
            nalgebra::SMatrix::<f64, 1, NQ>::from_fn(|_, k| t.d[from + k])
        };
        let KktBuffers {
            r1,
            r2,
            a,
            rhs,
            dz,
            dy,
            rows: prods,
            targets,
            ..
        } = kb;
        for i in 0..NQ {
            qcols(&pass_z.tau[i], 0).mul_to(&s.dq, &mut r1.row_mut(i));
        }
        r2.fill(0.0);
        let [e, e2, az] = prods;
        let mut r = 0;
        let mut n_toes = 0;
        for c in set.items() {
            match c {
                Constraint::Toe { toe, .. } => {
                    for k in 0..2 {
                        if rate {
                            qcols(&pass_x.v_toe[*toe][k], 0).mul_to(&s.dq, e);
                            qcols(&pass_x.v_toe[*toe][k], NQ).mul_to(&s.dqd, e2);
                            *e += &*e2;
                        } else {
                            qcols(&pass_x.p_toe[*toe][k], 0).mul_to(&s.dq, e);
                        }
                        qcols(&pass_z.a_toe[*toe][k], 0).mul_to(&s.dq, az);
                        for j in 0..e.len() {
                            r2[(r + k, j)] = e[j] - az[j];
                        }
                    }
                    if let (false, Some((off, _))) = (rate, self.cols.points) {
                        // Phi = P(q) - point (only the positions see the point)
                        for k in 0..2 {
                            self.put(r2, r + k, off + 2 * n_toes + k, -1.0);
                        }
                    }
                    n_toes += 1;
                }
                Constraint::Lock { dof, .. } => {
                    let src = if rate { &s.dqd } else { &s.dq };
                    r2.row_mut(r).copy_from(&src.row(*dof));
                }
                Constraint::Path { dof, path } => {
                    let (_, thd, thdd) = path.eval(s.t);
                    let (src, b) = if rate { (&s.dqd, thdd) } else { (&s.dq, thd) };
                    for j in 0..s.dt.len() {
                        r2[(r, j)] = src[(*dof, j)] - s.dt[j] * b;
                    }
                }
            }
            r += c.rows();
        }
        if let Some((off, _)) = self.cols.targets {
            // Phi = q - theta(t), dPhi/dt = qd - theta'(t) of the joint rows
            target_terms(set, off, s.t, targets);
            for &(r, col, th, thd, _) in targets.iter() {
                self.put(r2, r, col, -(if rate { thd } else { th }));
            }
        }
        if let (Some(off), Some((pz, px))) = (self.cols.params, self.p_param.as_ref()) {
            let cst = |v: &VecQ| -> [Tangent<NPARAM>; NQ] {
                std::array::from_fn(|i| Tangent::constant(v[i]))
            };
            let tz: TangentTerms<NPARAM> = tangent_pass(
                pz,
                &cst(&s.q),
                &cst(&VecQ::zeros()),
                &cst(&z),
                Some(&forces),
                false,
            );
            let tx: TangentTerms<NPARAM> = tangent_pass(
                px,
                &cst(&s.q),
                &cst(&s.qd),
                &cst(&VecQ::zeros()),
                None,
                true,
            );
            for i in 0..NQ {
                for j in 0..NPARAM {
                    self.put(r1, i, off + j, tz.tau[i].d[j]);
                }
            }
            let mut r = 0;
            for c in set.items() {
                if let Constraint::Toe { toe, .. } = c {
                    for k in 0..2 {
                        let e = if rate {
                            &tx.v_toe[*toe][k]
                        } else {
                            &tx.p_toe[*toe][k]
                        };
                        for j in 0..NPARAM {
                            let v = e.d[j] - tz.a_toe[*toe][k].d[j];
                            self.put(r2, r + k, off + j, v);
                        }
                    }
                }
                r += c.rows();
            }
        }
        // M dz - A^T dy = -r1, A dz = r2: dz = M^-1 (-r1) + X dy, dy = S^-1 (r2 - A M^-1 (-r1)),
        // all P directions at once through the dense M^-1 and S^-1 (matrix products)
        let (minv, sinv) = (parts.minv, parts.sinv);
        minv.mul_to(&*r1, a);
        a.neg_mut();
        dy.fill(0.0);
        if n > 0 {
            let mut top = rhs.rows_mut(0, n);
            rows.a.rows(0, n).mul_to(&*a, &mut top);
            for (o, v) in top.iter_mut().zip(r2.rows(0, n).iter()) {
                *o = *v - *o;
            }
            sinv.view((0, 0), (n, n))
                .mul_to(&rhs.rows(0, n), &mut dy.rows_mut(0, n));
        }
        x.columns(0, n).mul_to(&dy.rows(0, n), dz);
        *dz += &*a;
        Ok((z, y))
    }

    /// [`project_into`] of the state with its derivatives.
    fn project(&mut self, s: &mut State) -> Result<()> {
        if self.set.n_rows() == 0 {
            return Ok(());
        }
        let mut kb = std::mem::take(&mut self.rw.kkt);
        let done = self.project_with(s, &mut kb);
        self.rw.kkt = kb;
        done
    }

    fn project_with(&mut self, s: &mut State, kb: &mut KktBuffers) -> Result<()> {
        // the derivatives are those of the state before the projection
        let (q, qd) = (s.q, s.qd);
        project_into(self.model, self.set, s.t, &mut s.q, &mut s.qd, &mut self.ws)?;
        let (q_new, qd_new) = (s.q, s.qd);
        (s.q, s.qd) = (q, qd);
        self.rows_at(self.set, s.t, &q, &qd)?;
        let parts = self.kkt_parts(s)?;
        self.kkt_tangent(self.set, s, false, &parts, kb)?;
        std::mem::swap(&mut kb.dz, &mut kb.dz_position);
        self.kkt_tangent(self.set, s, true, &parts, kb)?;
        (s.q, s.qd) = (q_new, qd_new);
        s.dq -= &kb.dz_position;
        s.dqd -= &kb.dz;
        Ok(())
    }

    /// The evaluation at the end of a step, re-projected as the integrator does
    /// ([`crate::integrator`]: at most [`MAX_PROJECTIONS`] projections in all), into `out`.
    fn eval_projected(&mut self, s: &mut State, out: &mut Eval) -> Result<()> {
        self.eval(s, out)?;
        if !self.project || self.set.n_rows() == 0 {
            return Ok(());
        }
        let mut k = 1;
        while self
            .set
            .check_satisfied(&self.ws.rows, self.tol, Some(self.tol), ("q", "qd"))
            .is_err()
            && k < MAX_PROJECTIONS
        {
            self.project(s)?;
            self.evals -= 1; // the integrator re-evaluates the same stage (uncount)
            self.eval(s, out)?;
            k += 1;
        }
        Ok(())
    }

    /// One RK4 step of size `h` (derivatives `dh`) from `s` whose evaluation is `a`, as
    /// [`crate::integrator`] takes it: `s` and `a` become the new state and its
    /// evaluation (the stages in the replay's buffers).
    fn step(&mut self, s: &mut State, a: &mut Eval, h: f64, dh: &Row, t_new: f64) -> Result<()> {
        let mut sb = std::mem::take(&mut self.rw.step);
        let done = self.step_with(s, a, h, dh, t_new, &mut sb);
        self.rw.step = sb;
        done
    }

    fn step_with(
        &mut self,
        s: &mut State,
        a0: &mut Eval,
        h: f64,
        dh: &Row,
        t_new: f64,
        sb: &mut StepBuffers,
    ) -> Result<()> {
        let p = self.p();
        sb.fit(p);
        let (q, qd) = (s.q, s.qd);
        for j in 0..p {
            sb.half[j] = dh[j] * 0.5;
        }
        let half = &sb.half;
        let [s2, s3, s4] = &mut sb.stages;
        let [e2, e3, e4] = &mut sb.evals;
        // k1 = (qd, qdd(s)), its derivatives (s.dqd, a0.dqdd)
        let (k1q, k1v) = (qd, a0.qdd);
        let q2 = q + k1q * (h / 2.0);
        let v2 = qd + k1v * (h / 2.0);
        stage_into(s2, s, s.t + h / 2.0, half, q2, v2);
        stage_tangent(&mut s2.dq, &s.dq, &s.dqd, h / 2.0, &k1q, half);
        stage_tangent(&mut s2.dqd, &s.dqd, &a0.dqdd, h / 2.0, &k1v, half);
        self.eval(s2, e2)?;
        let (k2q, k2v) = (v2, e2.qdd);
        let q3 = q + k2q * (h / 2.0);
        let v3 = qd + k2v * (h / 2.0);
        stage_into(s3, s, s.t + h / 2.0, half, q3, v3);
        stage_tangent(&mut s3.dq, &s.dq, &s2.dqd, h / 2.0, &k2q, half);
        stage_tangent(&mut s3.dqd, &s.dqd, &e2.dqdd, h / 2.0, &k2v, half);
        self.eval(s3, e3)?;
        let (k3q, k3v) = (v3, e3.qdd);
        let q4 = q + k3q * h;
        let v4 = qd + k3v * h;
        stage_into(s4, s, s.t + h, dh, q4, v4);
        stage_tangent(&mut s4.dq, &s.dq, &s3.dqd, h, &k3q, dh);
        stage_tangent(&mut s4.dqd, &s.dqd, &e3.dqdd, h, &k3v, dh);
        self.eval(s4, e4)?;
        let (k4q, k4v) = (v4, e4.qdd);
        let sq = k1q + k2q * 2.0 + k3q * 2.0 + k4q;
        let sv = k1v + k2v * 2.0 + k3v * 2.0 + k4v;
        for j in 0..p {
            sb.sixth[j] = dh[j] * (1.0 / 6.0);
        }
        let qn = q + (k1q + k2q * 2.0 + k3q * 2.0 + k4q) * (h / 6.0);
        let vn = qd + (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (h / 6.0);
        // projected at t + h as in the step, evaluated at the integrator's clock t_new
        let sn = &mut sb.end;
        stage_into(sn, s, s.t + h, dh, qn, vn);
        let k_q = [&s.dqd, &s2.dqd, &s3.dqd, &s4.dqd];
        combine_tangent(&mut sn.dq, &s.dq, k_q, h / 6.0, &sq, &sb.sixth);
        let k_v = [&a0.dqdd, &e2.dqdd, &e3.dqdd, &e4.dqdd];
        combine_tangent(&mut sn.dqd, &s.dqd, k_v, h / 6.0, &sv, &sb.sixth);
        if self.project {
            self.project(sn)?;
        }
        sn.t = t_new;
        self.eval_projected(sn, &mut sb.end_eval)?;
        std::mem::swap(s, sn);
        std::mem::swap(a0, &mut sb.end_eval);
        Ok(())
    }
}

/// A stage state's values: time `t`, `dt = s.dt + dts`, `(q, qd)`.
fn stage_into(out: &mut State, s: &State, t: f64, dts: &Row, q: VecQ, qd: VecQ) {
    out.t = t;
    out.q = q;
    out.qd = qd;
    for j in 0..dts.len() {
        out.dt[j] = s.dt[j] + dts[j];
    }
}

/// A stage's tangent `out = base + dk c + k dts` (the stage's `x + c k` along the
/// directions, `k`'s value times the stage time's derivatives), element by element as
/// the expression `&base + &dk * c + outer(&k, &dts)` sums.
fn stage_tangent(out: &mut TanQ, base: &TanQ, dk: &TanQ, c: f64, k: &VecQ, dts: &Row) {
    for j in 0..dts.len() {
        for i in 0..NQ {
            out[(i, j)] = (base[(i, j)] + dk[(i, j)] * c) + k[i] * dts[j];
        }
    }
}

/// The step's tangent `out = base + (dk1 + 2 dk2 + 2 dk3 + dk4) c + k dts`, element by
/// element as the RK4 expression sums.
fn combine_tangent(out: &mut TanQ, base: &TanQ, dk: [&TanQ; 4], c: f64, k: &VecQ, dts: &Row) {
    for j in 0..dts.len() {
        for i in 0..NQ {
            let sum = dk[0][(i, j)] + dk[1][(i, j)] * 2.0 + dk[2][(i, j)] * 2.0 + dk[3][(i, j)];
            out[(i, j)] = (base[(i, j)] + sum * c) + k[i] * dts[j];
        }
    }
}

/// The shared parts of the position and rate systems of a projection.
struct KktParts {
    x: MatQ,
    cs: crate::linalg::SmallCholesky,
    pass_x: TangentTerms<NSTATE>,
    minv: MatQ,
    sinv: MatQ,
}

/// `M^-1` (from its `L^T D L` factor) and `S^-1` (the top-left `n x n` block, from the
/// Cholesky factor of the Schur complement) as dense matrices, for the solves of many
/// directions at once.
fn dense_inverses(factor: &MatQ, cs: &crate::linalg::SmallCholesky, n: usize) -> (MatQ, MatQ) {
    let mut minv = MatQ::identity();
    for k in 0..NQ {
        let mut c: VecQ = minv.column(k).into_owned();
        crate::linalg::solve_in_place(factor, &mut c);
        minv.set_column(k, &c);
    }
    let mut sinv = MatQ::zeros();
    for k in 0..n {
        let mut c = VecQ::zeros();
        c[k] = 1.0;
        cs.solve_in_place(&mut c);
        sinv.set_column(k, &c);
    }
    (minv, sinv)
}

/// The position of toe `toe` at `q` and its derivatives (x and y rows): `J dq`, plus the
/// lengths' share at a fixed `q` when the parameters are directions (from column `params`).
fn toe_tangent(
    model: &Model,
    px: Option<&TangentModel<NPARAM>>,
    params: Option<usize>,
    seed: Option<&Mat>,
    q: &VecQ,
    dq: &TanQ,
    toe: usize,
) -> (V2, [Row; 2]) {
    let kin = Kinematics::at(model, q);
    let j = kin.toe_jacobian(model, toe);
    let mut rows = [j.row(0) * dq, j.row(1) * dq];
    if let (Some(off), Some(px)) = (params, px) {
        let cst: [Tangent<NPARAM>; NQ] = std::array::from_fn(|i| Tangent::constant(q[i]));
        let zero: [Tangent<NPARAM>; NQ] = std::array::from_fn(|_| Tangent::constant(0.0));
        let tx = tangent_pass(px, &cst, &zero, &zero, None, true);
        for (a, row) in rows.iter_mut().enumerate() {
            for k in 0..NPARAM {
                let v = tx.p_toe[toe][a].d[k];
                match seed {
                    None => row[off + k] += v,
                    Some(sd) => {
                        for j in 0..sd.ncols() {
                            row[j] += v * sd[(off + k, j)];
                        }
                    }
                }
            }
        }
    }
    (kin.toe[toe], rows)
}

fn stack(s: &State) -> OMatrix<f64, Dyn, Dyn> {
    let p = s.dq.ncols();
    let mut dx = OMatrix::<f64, Dyn, Dyn>::zeros(2 * NQ, p);
    dx.rows_mut(0, NQ).copy_from(&s.dq);
    dx.rows_mut(NQ, NQ).copy_from(&s.dqd);
    dx
}

/// Simulate one phase as [`simulate`] does and return its final state with the exact
/// derivatives of the discrete run with respect to the directions of `wrt`, through the
/// event that ends it. With `impact_on_touchdown`, a phase that ends in a touchdown is
/// followed by the plastic impact ([`impact`]) onto its constraint set plus the landed
/// toe held where it landed, and the final rates and derivatives are those after it.
///
/// The torques may be zero, constant, a table, a per-stage table or a toe-force law (not
/// forces applied at the toes). With 32 or more start-state and torque directions, the
/// replay runs on two threads, each with a share of those directions. A tabulated joint
/// path's time derivatives and knot weights come from its Hermite basis.
#[allow(clippy::too_many_arguments)] // the arguments of simulate, the directions and the impact switch
pub fn simulate_sensitivities(
    model: &Model,
    set: &ConstraintSet,
    q0: &VecQ,
    qd0: &VecQ,
    torques: &Torques,
    opts: &SimOptions,
    wrt: Wrt,
    impact_on_touchdown: bool,
) -> Result<RunSensitivities> {
    simulate_with_sensitivities(model, set, q0, qd0, torques, opts, wrt, impact_on_touchdown)
        .map(|(s, _)| s)
}

/// [`simulate_sensitivities`] and the run itself as [`simulate`] records it at every step
/// (whatever `opts.record_every`).
#[allow(clippy::too_many_arguments)]
pub fn simulate_with_sensitivities(
    model: &Model,
    set: &ConstraintSet,
    q0: &VecQ,
    qd0: &VecQ,
    torques: &Torques,
    opts: &SimOptions,
    wrt: Wrt,
    impact_on_touchdown: bool,
) -> Result<(RunSensitivities, Trajectory)> {
    let n_torques = torque_entries(torques)?;
    let mut rec = opts.clone();
    rec.record_every = 1;
    let tr = simulate(model, set, q0, qd0, torques, &rec)?;
    let run = |w: Wrt, share: Share| {
        sensitivities_of(
            model,
            set,
            q0,
            qd0,
            torques,
            opts,
            w,
            impact_on_touchdown,
            &tr,
            share,
            None,
            None,
        )
    };
    let n_x0 = if wrt.x0 { 2 * NQ } else { 0 };
    let n_tq = if wrt.torques { n_torques } else { 0 };
    let full = Share {
        x0: (0, n_x0),
        torques: (0, n_tq),
    };
    // many start-state and torque directions: half of them on another thread (the replays
    // repeat the run's values, which cost little beside the directions' columns)
    let others = run_others(set, torques, wrt);
    let k = (n_x0 + n_tq + others) / 2;
    if n_x0 + n_tq < MIN_SPLIT || rayon::current_num_threads() < 2 || k <= others {
        let s = run(wrt, full)?;
        return Ok((s, tr));
    }
    let k = k - others; // the first share: these many of the splittable directions
    let kx = k.min(n_x0);
    let kt = k - kx;
    let a = Share {
        x0: (0, kx),
        torques: (0, kt),
    };
    let b = Share {
        x0: (kx, n_x0),
        torques: (kt, n_tq),
    };
    let wrt_b = Wrt {
        x0: kx < n_x0,
        torques: wrt.torques,
        ..Wrt::default()
    };
    let wrt_a = Wrt {
        x0: kx > 0,
        torques: wrt.torques,
        ..wrt
    };
    let (ra, rb) = rayon::join(|| run(wrt_a, a), || run(wrt_b, b));
    let (ra, rb) = (ra?, rb?);
    let s = merge_shares(set, torques, wrt, [(ra, a), (rb, b)]);
    Ok((s, tr))
}

/// Fewest start-state and torque directions for which a run's directions are split
/// between two threads.
const MIN_SPLIT: usize = 32;

/// Number of directions of `wrt` other than the start state and the torques.
fn run_others(set: &ConstraintSet, torques: &Torques, wrt: Wrt) -> usize {
    let (n_points, n_targets, n_law) = block_sizes(set, torques);
    usize::from(wrt.params) * NPARAM
        + usize::from(wrt.points) * n_points
        + usize::from(wrt.targets) * n_targets
        + usize::from(wrt.law) * n_law
        + usize::from(wrt.t_end)
        + usize::from(wrt.omega && n_law > 0)
}

/// The numbers of ground-point, target and law directions of a phase.
pub(crate) fn block_sizes(set: &ConstraintSet, torques: &Torques) -> (usize, usize, usize) {
    let n_points = 2 * set
        .items()
        .iter()
        .filter(|c| matches!(c, Constraint::Toe { .. }))
        .count();
    let n_targets = set.items().iter().filter_map(target_count).sum();
    let n_law = match torques {
        Torques::ToeForce(law) => law_directions(law),
        _ => 0,
    };
    (n_points, n_targets, n_law)
}

/// The record of the whole set of directions `wrt` from the records of the shares (their
/// columns scattered to the columns of the whole layout).
fn merge_shares(
    set: &ConstraintSet,
    torques: &Torques,
    wrt: Wrt,
    parts: [(RunSensitivities, Share); 2],
) -> RunSensitivities {
    let (n_points, n_targets, n_law) = block_sizes(set, torques);
    let n_torques = torque_entries(torques).unwrap_or(0);
    let full = Columns::new(wrt, n_torques, n_points, n_targets, n_law);
    let p = full.total;
    let mut out = parts[0].0.clone();
    out.columns = full;
    out.dx = OMatrix::<f64, Dyn, Dyn>::zeros(2 * NQ, p);
    out.dt_event = vec![0.0; p];
    if let Some(im) = out.impact.as_mut() {
        im.impulses_d = vec![0.0; im.impulses.len() * p];
        im.dx_minus = OMatrix::<f64, Dyn, Dyn>::zeros(2 * NQ, p);
    }
    if let Some((_, d)) = out.landing.as_mut() {
        *d = vec![0.0; 2 * p];
    }
    for (part, share) in &parts {
        let c = part.columns;
        // the column of the whole layout of each of this share's columns
        let mut map = vec![usize::MAX; c.total];
        let mut put = |from: Option<usize>, to: Option<usize>, n: usize, first: usize| {
            if let (Some(f), Some(t)) = (from, to) {
                for k in 0..n {
                    map[f + k] = t + first + k;
                }
            }
        };
        put(c.x0, full.x0, share.x0.1 - share.x0.0, share.x0.0);
        put(
            c.torques.map(|t| t.0),
            full.torques.map(|t| t.0),
            share.torques.1 - share.torques.0,
            share.torques.0,
        );
        put(c.params, full.params, NPARAM, 0);
        put(c.points.map(|t| t.0), full.points.map(|t| t.0), n_points, 0);
        put(
            c.targets.map(|t| t.0),
            full.targets.map(|t| t.0),
            n_targets,
            0,
        );
        put(c.law.map(|t| t.0), full.law.map(|t| t.0), n_law, 0);
        put(c.t_end, full.t_end, 1, 0);
        put(c.omega, full.omega, 1, 0);
        for (k, &to) in map.iter().enumerate() {
            out.dx.set_column(to, &part.dx.column(k));
            out.dt_event[to] = part.dt_event[k];
            if let (Some(im), Some(pim)) = (out.impact.as_mut(), part.impact.as_ref()) {
                for r in 0..im.impulses.len() {
                    im.impulses_d[r * p + to] = pim.impulses_d[r * c.total + k];
                }
                im.dx_minus.set_column(to, &pim.dx_minus.column(k));
            }
            if let (Some((_, d)), Some((_, pd))) = (out.landing.as_mut(), part.landing.as_ref()) {
                for r in 0..2 {
                    d[r * p + to] = pd[r * c.total + k];
                }
            }
        }
    }
    out
}

/// The replay of the run `tr` (recorded at every step) with its derivatives: along the
/// unit directions of `wrt` (those of `share`), or along the `n` columns of `seed`
/// (`Columns::new(wrt, ..).total x n`, the whole layout), and with `steps_out` the
/// tangent at every recorded step.
#[allow(clippy::too_many_arguments)]
pub(crate) fn sensitivities_of(
    model: &Model,
    set: &ConstraintSet,
    q0: &VecQ,
    qd0: &VecQ,
    torques: &Torques,
    opts: &SimOptions,
    wrt: Wrt,
    impact_on_touchdown: bool,
    tr: &Trajectory,
    share: Share,
    seed: Option<&Mat>,
    mut steps_out: Option<&mut Vec<StepTangent>>,
) -> Result<RunSensitivities> {
    let (n_points, n_targets, n_law) = block_sizes(set, torques);
    let mut cols = Columns::new(
        wrt,
        share.torques.1 - share.torques.0,
        n_points,
        n_targets,
        n_law,
    );
    if let Some(off) = cols.x0 {
        // a share of the start state's 24 directions: the columns after it move up
        let n = share.x0.1 - share.x0.0;
        let shift = 2 * NQ - n;
        cols = Columns {
            torques: cols.torques.map(|(c, m)| (c - shift, m)),
            params: cols.params.map(|c| c - shift),
            points: cols.points.map(|(c, m)| (c - shift, m)),
            targets: cols.targets.map(|(c, m)| (c - shift, m)),
            law: cols.law.map(|(c, m)| (c - shift, m)),
            t_end: cols.t_end.map(|c| c - shift),
            omega: cols.omega.map(|c| c - shift),
            total: cols.total - shift,
            x0: Some(off),
        };
    }
    let p = seed.map_or(cols.total, |sd| sd.ncols());
    let span = opts.t_end - opts.t0;
    let n_steps = (span / opts.dt - 1e-9).ceil().max(1.0) as usize;
    let h = span / n_steps as f64;
    let w = opts
        .stabilization
        .unwrap_or_else(|| SimOptions::default_stabilization(h, opts.project));
    let mut p_state_inertial = TangentModel::<NSTATE>::constant(model);
    p_state_inertial.g = Tangent::constant(0.0);
    p_state_inertial.k_s = Tangent::constant(0.0);
    let p_param = wrt.params.then(|| {
        let mut pz = TangentModel::seeded(model);
        pz.g = Tangent::constant(0.0);
        pz.k_s = Tangent::constant(0.0);
        (pz, TangentModel::seeded(model))
    });
    let mut rp = Replay {
        model,
        set,
        torques,
        w,
        tol: opts.constraint_tolerance,
        project: opts.project,
        cols,
        ws: Workspace::default(),
        along: AlongWorkspace::default(),
        p_state: TangentModel::constant(model),
        p_state_inertial,
        p_param,
        evals: 0,
        torque_range: share.torques,
        need_mu: opts.liftoff || steps_out.is_some(),
        seed,
        width: p,
        rw: ReplayWorkspace::default(),
    };
    // the start state: unit derivatives along its own columns
    let mut s = State {
        t: opts.t0,
        q: *q0,
        qd: *qd0,
        dt: Row::zeros(p),
        dq: tan_zeros(p),
        dqd: tan_zeros(p),
    };
    if let (Some(off), Some(sd)) = (cols.x0, seed) {
        s.dq.copy_from(&sd.rows(off, NQ));
        s.dqd.copy_from(&sd.rows(off + NQ, NQ));
    } else if let Some(off) = cols.x0 {
        for d in share.x0.0..share.x0.1 {
            if d < NQ {
                s.dq[(d, off + d - share.x0.0)] = 1.0;
            } else {
                s.dqd[(d - NQ, off + d - share.x0.0)] = 1.0;
            }
        }
    }
    // the integrator projects a start state that is off the constraints by round-off or
    // more: any perturbation off them is projected, so the derivative always includes the
    // projection (whose value changes nothing at a state exactly on them)
    if set.n_rows() > 0 && opts.project {
        rp.project(&mut s)?;
    }
    let mut a = Eval::new(p);
    rp.eval(&s, &mut a)?;
    let mut dh = Row::zeros(p);
    if let Some(c) = cols.t_end {
        rp.put_row(&mut dh, c, 1.0 / n_steps as f64);
    }
    let mut record = |s: &State, a: &Eval| {
        if let Some(out) = steps_out.as_deref_mut() {
            out.push(StepTangent::of(
                s.t,
                s.dt.as_slice(),
                stack(s),
                &a.dqdd,
                &a.dmu,
            ));
        }
    };
    record(&s, &a);
    let n_rec = tr.len();
    let ended_on_event = tr.event.kind != EventKind::End;
    let regular = if ended_on_event {
        n_rec.saturating_sub(2)
    } else {
        n_rec - 1
    };
    for k in 0..regular {
        let t_new = opts.t0 + (k + 1) as f64 * h;
        let hk = t_new - s.t;
        rp.step(&mut s, &mut a, hk, &dh, t_new)?;
        record(&s, &a);
    }
    let mut steps = regular;
    if ended_on_event && n_rec >= 2 {
        // the event step: its size is one more direction (column p), then eliminated
        let se = tr.t[n_rec - 1] - tr.t[n_rec - 2];
        let pa = p + 1;
        let widen = |m: &TanQ| m.clone().insert_column(p, 0.0);
        let mut sa = State {
            t: s.t,
            q: s.q,
            qd: s.qd,
            dt: s.dt.clone().insert_column(p, 0.0),
            dq: widen(&s.dq),
            dqd: widen(&s.dqd),
        };
        let mut en = Eval {
            qdd: a.qdd,
            mu: a.mu,
            dqdd: widen(&a.dqdd),
            dmu: widen(&a.dmu),
            dus: StanceTan::zeros(pa),
            stance: None,
        };
        rp.width = pa;
        let mut unit = Row::zeros(pa);
        unit[p] = 1.0;
        let t_step = sa.t + se;
        rp.step(&mut sa, &mut en, se, &unit, t_step)?;
        rp.width = p;
        let g: Row = match (tr.event.kind, tr.event.toe) {
            (EventKind::Liftoff, Some(toe)) => {
                let r = set.toe_row(toe).expect("a lift-off toe is held") + 1;
                en.dmu.row(r).into_owned()
            }
            (EventKind::Touchdown, Some(toe)) => {
                let px = rp.p_param.as_ref().map(|p| &p.1);
                let (_, rows) = toe_tangent(model, px, cols.params, seed, &sa.q, &sa.dq, toe);
                rows[1].clone()
            }
            _ => {
                return Err(Error::arg(
                    "events",
                    "run sensitivities through stop or release events are not available",
                ))
            }
        };
        let rate = g[p];
        if !(rate.abs()
            > 1e-12
                * g.iter()
                    .fold(0.0f64, |m, v| m.max(v.abs()))
                    .max(f64::MIN_POSITIVE))
        {
            return Err(Error::Unstable {
                t: tr.event.t,
                message: "the event is grazing (its function does not change along the step): the event time is not differentiable".into(),
            });
        }
        let ds: Row = -g.columns(0, p) / rate;
        let fin = |m: &TanQ| -> TanQ {
            m.columns(0, p).into_owned() + outer(&m.column(p).into_owned(), &ds)
        };
        s = State {
            t: tr.event.t,
            q: sa.q,
            qd: sa.qd,
            dt: sa.dt.columns(0, p).into_owned() + &ds,
            dq: fin(&sa.dq),
            dqd: fin(&sa.dqd),
        };
        let at_event = Eval {
            qdd: en.qdd,
            mu: en.mu,
            dqdd: fin(&en.dqdd),
            dmu: fin(&en.dmu),
            dus: StanceTan::zeros(p),
            stance: None,
        };
        record(&s, &at_event);
        steps += 1;
    }
    let mut dt_event: Vec<f64> = s.dt.iter().copied().collect();
    if !ended_on_event {
        let mut end = Row::zeros(p);
        if let Some(c) = cols.t_end {
            rp.put_row(&mut end, c, 1.0);
        }
        dt_event = end.iter().copied().collect();
    }
    let landing = match (tr.event.kind, tr.event.toe) {
        (EventKind::Touchdown, Some(toe)) => {
            let px = rp.p_param.as_ref().map(|p| &p.1);
            let (point, rows) = toe_tangent(model, px, cols.params, seed, &s.q, &s.dq, toe);
            let d: Vec<f64> = rows.iter().flat_map(|r| r.iter().copied()).collect();
            Some((point, d))
        }
        _ => None,
    };
    let mut out = RunSensitivities {
        q: s.q,
        qd: s.qd,
        event: tr.event,
        columns: cols,
        dx: stack(&s),
        dt_event,
        h,
        steps,
        impact: None,
        landing,
    };
    if impact_on_touchdown {
        if let (EventKind::Touchdown, Some(toe)) = (tr.event.kind, tr.event.toe) {
            let kin = Kinematics::at(model, &s.q);
            let mut items = set.items().to_vec();
            items.push(Constraint::Toe {
                toe,
                point: kin.toe[toe],
            });
            let landed = ConstraintSet::new(items)?;
            let (qd_plus, imp) = impact(model, &landed, s.t, &s.q, &s.qd)?;
            rp.rows_at(&landed, s.t, &s.q, &s.qd)?;
            let parts = rp.kkt_parts(&s)?;
            let mut kb = KktBuffers::default();
            rp.kkt_tangent(&landed, &s, true, &parts, &mut kb)?;
            let (dzv, dyv) = (&kb.dz, &kb.dy);
            let m = landed.n_rows();
            let mut impulses_d = Vec::with_capacity(m * p);
            for r in 0..m {
                impulses_d.extend((0..p).map(|c| -dyv[(r, c)]));
            }
            let dx_minus = out.dx.clone();
            let after = State {
                dqd: &s.dqd - dzv,
                ..s.clone()
            };
            out.dx = stack(&after);
            out.impact = Some(ImpactSensitivities {
                qd_minus: s.qd,
                impulses: imp.as_slice()[..m].to_vec(),
                impulses_d,
                dx_minus,
            });
            out.qd = qd_plus;
        }
    }
    Ok(out)
}

/// The plastic impact of [`impact`] and its exact derivatives with respect to the state
/// before it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImpactDerivatives {
    /// The rates after the impact.
    pub qd_plus: VecQ,
    /// The impulses of the set's rows (first `n` used).
    pub impulses: VecQ,
    /// Number of rows.
    pub n: usize,
    /// `d qd+ / dq`.
    pub qd_dq: MatQ,
    /// `d qd+ / dqd-`.
    pub qd_dqd: MatQ,
    /// `d impulses / dq` (rows `0..n`).
    pub impulses_dq: MatQ,
    /// `d impulses / dqd-` (rows `0..n`).
    pub impulses_dqd: MatQ,
}

/// [`impact`] at `(t, q, qd)` onto `set` with its derivatives: the rate projection
/// `qd+ = qd - z_v`, `[M -A^T; A 0] [z_v; y_v] = [0; A qd - b']`, differentiated as the
/// KKT system it solves (the impulses are `-y_v`).
pub fn impact_derivatives(
    model: &Model,
    set: &ConstraintSet,
    t: f64,
    q: &VecQ,
    qd: &VecQ,
) -> Result<ImpactDerivatives> {
    let (qd_plus, impulses) = impact(model, set, t, q, qd)?;
    let n = set.n_rows();
    let mut out = ImpactDerivatives {
        qd_plus,
        impulses,
        n,
        qd_dq: MatQ::zeros(),
        qd_dqd: MatQ::identity(),
        impulses_dq: MatQ::zeros(),
        impulses_dqd: MatQ::zeros(),
    };
    if n == 0 {
        return Ok(out);
    }
    let mut p_state_inertial = TangentModel::<NSTATE>::constant(model);
    p_state_inertial.g = Tangent::constant(0.0);
    p_state_inertial.k_s = Tangent::constant(0.0);
    let x0 = Wrt {
        x0: true,
        ..Wrt::default()
    };
    let mut rp = Replay {
        model,
        set,
        torques: &Torques::Zero,
        w: 0.0,
        tol: f64::INFINITY,
        project: false,
        cols: Columns::new(x0, 0, 0, 0, 0),
        ws: Workspace::default(),
        along: AlongWorkspace::default(),
        p_state: TangentModel::constant(model),
        p_state_inertial,
        p_param: None,
        evals: 0,
        torque_range: (0, 0),
        need_mu: false,
        seed: None,
        width: 2 * NQ,
        rw: ReplayWorkspace::default(),
    };
    let p = 2 * NQ;
    let mut s = State {
        t,
        q: *q,
        qd: *qd,
        dt: Row::zeros(p),
        dq: tan_zeros(p),
        dqd: tan_zeros(p),
    };
    for i in 0..NQ {
        s.dq[(i, i)] = 1.0;
        s.dqd[(i, NQ + i)] = 1.0;
    }
    rp.rows_at(set, t, q, qd)?;
    let parts = rp.kkt_parts(&s)?;
    let mut kb = KktBuffers::default();
    rp.kkt_tangent(set, &s, true, &parts, &mut kb)?;
    let (dzv, dyv) = (&kb.dz, &kb.dy);
    for i in 0..NQ {
        for k in 0..NQ {
            out.qd_dq[(i, k)] = -dzv[(i, k)];
            out.qd_dqd[(i, k)] -= dzv[(i, NQ + k)];
            out.impulses_dq[(i, k)] = -dyv[(i, k)];
            out.impulses_dqd[(i, k)] = -dyv[(i, NQ + k)];
        }
    }
    Ok(out)
}

/// A toe-force law's per-state dynamics and their exact derivatives (the evaluation of
/// one RK4 stage of [`simulate_with_sensitivities`], seeded with the state and the time):
/// `(u, qdd, du/d(q, qd, t), dqdd/d(q, qd, t))`, the derivatives `8 x 25` and `12 x 25`
/// (columns `q`, then `qd`, then `t`). `u` holds the eight joint torques `u_g + u_s`
/// (a swing law's spine servo, if any, acts on row 3 and is not among them). An error
/// when `torques` is not a toe-force law. See [`crate::drive_dynamics_derivatives`].
pub(crate) fn law_state_derivatives(
    model: &Model,
    set: &ConstraintSet,
    torques: &Torques,
    t: f64,
    q: &VecQ,
    qd: &VecQ,
    stabilization: f64,
) -> Result<(VecU, VecQ, TanU, TanQ)> {
    let Torques::ToeForce(law) = torques else {
        return Err(Error::arg("drive", "must be a toe-force law"));
    };
    let wrt = Wrt {
        x0: true,
        t_end: true,
        ..Wrt::default()
    };
    let cols = Columns::new(wrt, 0, 0, 0, 0);
    let p = cols.total;
    let mut p_state_inertial = TangentModel::<NSTATE>::constant(model);
    p_state_inertial.g = Tangent::constant(0.0);
    p_state_inertial.k_s = Tangent::constant(0.0);
    let mut rp = Replay {
        model,
        set,
        torques,
        w: stabilization,
        tol: 0.0,
        project: false,
        cols,
        ws: Workspace::default(),
        along: AlongWorkspace::default(),
        p_state: TangentModel::constant(model),
        p_state_inertial,
        p_param: None,
        evals: 0,
        torque_range: (0, 0),
        need_mu: false,
        seed: None,
        width: p,
        rw: ReplayWorkspace::default(),
    };
    let mut s = State {
        t,
        q: *q,
        qd: *qd,
        dt: Row::zeros(p),
        dq: tan_zeros(p),
        dqd: tan_zeros(p),
    };
    for k in 0..NQ {
        s.dq[(k, k)] = 1.0;
        s.dqd[(k, NQ + k)] = 1.0;
    }
    s.dt[2 * NQ] = 1.0;
    let mut eb = EvalBuffers::new(p);
    rp.given_torques(&s, &mut eb);
    let mut du = eb.du;
    let mut e = Eval::new(p);
    rp.eval(&s, &mut e)?;
    if let Some(idx) = &e.stance {
        for (j, &c) in idx.iter().enumerate() {
            let mut r = du.row_mut(c);
            r += e.dus.row(j);
        }
    }
    let (u, _, _) = law.evaluate_driven(model, set, t, q, qd, stabilization, &mut rp.ws)?;
    Ok((u, e.qdd, du, e.dqdd))
}
