//! Fixed-step RK4 for the constrained system, with phase-ending events.
//!
//! State `x = (q, qd)`, `x' = (qd, qdd(t, q, qd))` with `qdd` from
//! [`crate::forward_dynamics::constrained_into`]. The step is
//!
//! ```text
//! k1 = f(t, x), k2 = f(t + h/2, x + h/2 k1), k3 = f(t + h/2, x + h/2 k2), k4 = f(t + h, x + h k3)
//! x(t + h) = x + h/6 (k1 + 2 k2 + 2 k3 + k4)
//! ```
//! (global error O(h^4)). `k1` of a step is the evaluation recorded at its start, so a
//! step costs four KKT solves, plus one factorisation for the projection of the new
//! state back onto the constraints (on by default; Baumgarte terms are the other option). Events end the phase early:
//! - touchdown: a toe that is not held, and has been higher than
//!   [`TOUCHDOWN_CLEARANCE`] during the phase, crosses from height > 0 to height <= 0;
//! - lift-off: the normal force lambda_y of a held toe falls from > 0 to <= 0;
//! - stop (with joint ranges, [`simulate_limited`]): a free joint reaches an end of its
//!   range; release: the multiplier of a joint held at a stop changes to the sign of a
//!   pull ([`crate::joint_limits`]).
//!
//! With motors given ([`simulate_limited`]) every evaluation clips the joint torques to
//! the motors' torque-speed envelopes at the evaluated state; the record keeps the
//! torques asked for and, per joint, how long they were clipped.
//!
//! The step in which an event fires is re-taken with the step size found by a
//! safeguarded secant (Illinois) search, so the phase ends on the event to ~1e-12.
//! Nothing is allocated on the heap inside a step: the record buffers are reserved
//! before the loop.

use crate::applied_forces::AppliedToeForces;
use crate::constraints::{Constraint, ConstraintSet, JointPath};
use crate::energy::energy_terms;
use crate::error::{check_finite, try_vec, Error, Result};
use crate::force_control::ToeForceLaw;
use crate::forward_dynamics::{
    constrained_compliance, constrained_into, generalized_torque, project_into,
    ConstrainedAcceleration, VecU, Workspace,
};
use crate::joint_limits::{SimLimits, StopEnd, StopWatch, NJ, STOP_TOLERANCE};
use crate::kinematics::VecQ;
use crate::model::{Model, BODY_NAMES, NB, NQ, NTOE, NU};

/// Largest record one simulated phase may allocate \[bytes\]; past it [`simulate`] returns
/// an error instead of letting the allocation fail (which would abort the process).
pub const MAX_RECORD_BYTES: f64 = 4e9;

/// Joint torques u(t) during a simulation.
#[derive(Debug, Clone, PartialEq)]
pub enum Torques {
    /// u = 0.
    Zero,
    /// A constant u.
    Constant(VecU),
    /// Piecewise-linear in time through `(times[k], values[k])`, held constant outside.
    Table {
        /// Strictly increasing times.
        times: Vec<f64>,
        /// One row of eight torques per time.
        values: Vec<[f64; NU]>,
    },
    /// One row per dynamics evaluation of the stepper, in its order: the start, then
    /// (k2, k3, k4, end of step) for every step, `1 + 4 n` rows for `n` steps. Replays a
    /// [`Trajectory::stage_u`] record exactly (a feed-forward applied open loop). Needs a
    /// phase without events (their step refinement re-evaluates stages).
    Stages(Vec<[f64; NU]>),
    /// State feedback: the stance-leg torques of a toe-force law ([`crate::force_control`]),
    /// with its swing law's torques on the other joints, chosen at every evaluation.
    /// Without events its eight joint torques are recorded in [`Trajectory::stage_u`] (a
    /// spine servo's torque acts on row 3 and is booked in the energy balance, but is not
    /// part of that record).
    ToeForce(Box<ToeForceLaw>),
    /// Time-based joint torques (`Zero`, `Constant` or `Table`) plus forces applied at the
    /// toes from outside, `sum_i J_i^T f_i(t)` ([`crate::applied_forces`]).
    Loaded(Box<Torques>, AppliedToeForces),
}

impl Torques {
    /// A validated time table.
    pub fn table(times: Vec<f64>, values: Vec<[f64; NU]>) -> Result<Self> {
        if times.is_empty() {
            return Err(Error::arg("torques", "the time table is empty"));
        }
        if values.len() != times.len() {
            return Err(Error::arg(
                "torques",
                format!("{} torque rows for {} times", values.len(), times.len()),
            ));
        }
        check_finite("torque times", &times)?;
        for (k, row) in values.iter().enumerate() {
            check_finite(&format!("torque values (row {k})"), row)?;
        }
        if let Some(k) = times.windows(2).position(|w| w[1] <= w[0]) {
            return Err(Error::arg(
                "torque times",
                format!(
                    "must be strictly increasing (times[{}] >= times[{}])",
                    k,
                    k + 1
                ),
            ));
        }
        Ok(Torques::Table { times, values })
    }

    /// u(t) of the time-based variants. [`Torques::Stages`] and [`Torques::ToeForce`]
    /// depend on the stepper's state and evaluation order, not on t alone: the stepper
    /// evaluates them itself, and `at` returns zeros for them.
    pub fn at(&self, t: f64) -> VecU {
        match self {
            Torques::Zero | Torques::Stages(_) | Torques::ToeForce(_) => VecU::zeros(),
            Torques::Loaded(inner, _) => inner.at(t),
            Torques::Constant(u) => *u,
            Torques::Table { times, values } => {
                let n = times.len();
                if n == 1 || t <= times[0] {
                    return VecU::from_column_slice(&values[0]);
                }
                if t >= times[n - 1] {
                    return VecU::from_column_slice(&values[n - 1]);
                }
                let k = times.partition_point(|&tk| tk <= t) - 1;
                let s = (t - times[k]) / (times[k + 1] - times[k]);
                let a = VecU::from_column_slice(&values[k]);
                let b = VecU::from_column_slice(&values[k + 1]);
                a + (b - a) * s
            }
        }
    }
}

/// What ended a phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventKind {
    /// The end time was reached.
    End,
    /// A free toe reached the ground.
    Touchdown,
    /// A held toe's normal force reached zero.
    Liftoff,
    /// A free joint reached an end of its range ([`Event::joint`], [`Event::end`]).
    Stop,
    /// The multiplier of a joint held at a stop reached zero: the stop would pull.
    Release,
}

/// The event that ended a phase.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Event {
    /// Kind.
    pub kind: EventKind,
    /// Toe index for touchdown / lift-off.
    pub toe: Option<usize>,
    /// Time \[s\].
    pub t: f64,
    /// Coordinate index (3..12) of the joint of a stop / release.
    pub joint: Option<usize>,
    /// The end of the range of a stop / release.
    pub end: Option<StopEnd>,
}

/// Settings of one simulated phase.
#[derive(Debug, Clone, PartialEq)]
pub struct SimOptions {
    /// Start time \[s\].
    pub t0: f64,
    /// End time \[s\] (the phase ends here unless an event comes first).
    pub t_end: f64,
    /// Largest step \[s\]; the step used is `(t_end - t0) / ceil((t_end - t0) / dt)`.
    pub dt: f64,
    /// Baumgarte natural frequency \[rad/s\]; `None` = [`SimOptions::default_stabilization`].
    pub stabilization: Option<f64>,
    /// Project positions and rates back onto the constraints after every step
    /// ([`crate::forward_dynamics::project_into`]); drift then stays at round-off.
    pub project: bool,
    /// End on touchdown of a free toe in `event_toes`.
    pub touchdown: bool,
    /// End on lift-off of a held toe in `event_toes`.
    pub liftoff: bool,
    /// Which toes the events watch.
    pub event_toes: [bool; NTOE],
    /// Record every k-th step (the first and last state are always recorded).
    pub record_every: usize,
    /// Largest constraint error \[m, rad; m/s, rad/s for the rates\] accepted in the
    /// start state and, with `project`, after every projection (see [`simulate`]).
    /// `f64::INFINITY` turns both checks off.
    pub constraint_tolerance: f64,
    /// Largest relative error of the energy balance `E(t) - E(t0) = W(t)` before the run
    /// is stopped as diverging (see [`simulate`]); `f64::INFINITY` turns the check off.
    pub energy_tolerance: f64,
}

/// Default [`SimOptions::constraint_tolerance`] \[m, rad\].
pub const CONSTRAINT_TOLERANCE: f64 = 1e-6;

/// Default [`SimOptions::energy_tolerance`] (relative to the energy scale of the run).
pub const ENERGY_TOLERANCE: f64 = 1e-2;

/// Largest `h omega` accepted for the fastest rate `omega` of the model at the start
/// state (spine spring, Baumgarte frequency, prescribed harmonic paths, body angular
/// speeds). RK4 loses a fraction `(h omega)^6 / 72` of an oscillation's energy per step,
/// 8.5e-5 per period at `h omega = 0.25` (1 % after ~120 periods, where the energy
/// check of [`SimOptions::energy_tolerance`] would stop the run), and is unstable
/// beyond `h omega = 2.83`.
pub const STABILITY_LIMIT: f64 = 0.25;

/// Largest `h omega` accepted for the angular speed `omega` of a body at the start state:
/// a spinning robot's legs swing at multiples of it (measured on BQR3 spinning about
/// its base: relative energy error over 300 steps 6.7e-2 at `h omega = 0.25`, 1.6e-3
/// at 0.1, 5.5e-5 at 0.05).
pub const ROTATION_LIMIT: f64 = 0.1;

/// Largest magnitude of any coordinate \[m, rad\] or rate \[m/s, rad/s\] a simulated
/// state may reach; beyond it the run is stopped as diverging.
pub const MAX_STATE: f64 = 1e8;

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            t0: 0.0,
            t_end: 1.0,
            dt: 1e-4,
            stabilization: None,
            project: true,
            touchdown: false,
            liftoff: false,
            event_toes: [true; NTOE],
            record_every: 1,
            constraint_tolerance: CONSTRAINT_TOLERANCE,
            energy_tolerance: ENERGY_TOLERANCE,
        }
    }
}

impl SimOptions {
    /// Default Baumgarte frequency for step `h` and projection setting: 0 when the
    /// step projects (projection alone holds the constraints at round-off), else
    /// `min(0.025 / h, 50)` rad/s. Larger frequencies make the stabilised error
    /// dynamics stiff and RK4's own truncation error of them grows (measured: at
    /// h = 5e-4 s the toe drift over a take-off is 0.8e-9 m at 50 rad/s, 3e-9 at 100
    /// and 6e-8 at 500; without stabilisation 2.3e-9).
    pub fn default_stabilization(h: f64, project: bool) -> f64 {
        if project {
            0.0
        } else {
            (0.025 / h).min(50.0)
        }
    }

    fn validate(&self) -> Result<()> {
        for (name, v) in [("t0", self.t0), ("t_end", self.t_end), ("dt", self.dt)] {
            if !v.is_finite() {
                return Err(Error::arg(name, format!("must be finite, got {v}")));
            }
        }
        if !(self.dt > 0.0) {
            return Err(Error::arg("dt", format!("must be > 0, got {}", self.dt)));
        }
        if !(self.t_end > self.t0) {
            return Err(Error::arg(
                "t_end",
                format!("must be greater than t0 = {}, got {}", self.t0, self.t_end),
            ));
        }
        let n = ((self.t_end - self.t0) / self.dt).ceil();
        if n > 1e8 {
            return Err(Error::arg(
                "dt",
                format!("{} steps is too many (at most 1e8); use a larger dt", n),
            ));
        }
        if let Some(w) = self.stabilization {
            if !(w.is_finite() && w >= 0.0) {
                return Err(Error::arg(
                    "stabilization",
                    format!("must be finite and >= 0, got {w}"),
                ));
            }
        }
        if self.record_every == 0 {
            return Err(Error::arg("record_every", "must be >= 1"));
        }
        for (name, v) in [
            ("constraint_tolerance", self.constraint_tolerance),
            ("energy_tolerance", self.energy_tolerance),
        ] {
            if !(v > 0.0) {
                return Err(Error::arg(
                    name,
                    format!("must be > 0 (inf turns the check off), got {v}"),
                ));
            }
        }
        Ok(())
    }
}

/// A recorded run, one row per recorded state (arrays row-major): a phase of the core's
/// integrator (`X = ()`), or, with what it records besides in `ext`, a run with friction
/// contact ([`crate::friction::FrictionTrajectory`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory<X = ()> {
    /// Times, `n`.
    pub t: Vec<f64>,
    /// `n x 12`.
    pub q: Vec<f64>,
    /// `n x 12`.
    pub qd: Vec<f64>,
    /// `n x 12`.
    pub qdd: Vec<f64>,
    /// `n x 8` joint torques applied.
    pub u: Vec<f64>,
    /// `n x rows` multipliers of the constraint set.
    pub multipliers: Vec<f64>,
    /// Number of multipliers per row.
    pub rows: usize,
    /// The event that ended the phase.
    pub event: Event,
    /// Step size used.
    pub h: f64,
    /// `(1 + 4 n) x 8` torques of every dynamics evaluation in stepper order (see
    /// [`Torques::Stages`]), recorded for a [`Torques::ToeForce`] drive in a phase without
    /// events; empty otherwise.
    pub stage_u: Vec<f64>,
    /// `n x 8` joint torques asked for (before the motors' envelopes clipped them), with
    /// motors ([`simulate_limited`]); empty otherwise.
    pub u_demand: Vec<f64>,
    /// `n` bit sets of the joints clipped at the recorded evaluations (bit k: u\[k\]), with
    /// motors; empty otherwise.
    pub saturated: Vec<u8>,
    /// Per joint torque u\[k\], the total time \[s\] of the steps in which an evaluation
    /// clipped it.
    pub saturation_time: [f64; NU],
    /// What the kind of run records besides (nothing for a phase).
    pub ext: X,
}

impl<X> Trajectory<X> {
    /// An empty record with room for `cap` states of `rows` multipliers (and, `motors`, of
    /// the torques asked for and the clipped joints), of step `h`, ending at `t_end` unless
    /// an event comes first.
    pub(crate) fn with_capacity(
        cap: usize,
        rows: usize,
        motors: bool,
        h: f64,
        t_end: f64,
        ext: X,
    ) -> Result<Self> {
        let what = "simulation record";
        Ok(Trajectory {
            t: try_vec(cap, what)?,
            q: try_vec(cap * NQ, what)?,
            qd: try_vec(cap * NQ, what)?,
            qdd: try_vec(cap * NQ, what)?,
            u: try_vec(cap * NU, what)?,
            multipliers: try_vec(cap * rows, what)?,
            rows,
            event: Event {
                kind: EventKind::End,
                toe: None,
                t: t_end,
                joint: None,
                end: None,
            },
            h,
            stage_u: Vec::new(),
            u_demand: try_vec(if motors { cap * NU } else { 0 }, what)?,
            saturated: try_vec(if motors { cap } else { 0 }, what)?,
            saturation_time: [0.0; NU],
            ext,
        })
    }

    /// Record a state `(t, q, qd)`, its accelerations, the torques applied, the `rows`
    /// multipliers and, with motors, the torques asked for and the clipped joints.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn push_state(
        &mut self,
        t: f64,
        q: &VecQ,
        qd: &VecQ,
        qdd: &VecQ,
        u: &VecU,
        multipliers: &[f64],
        motors: Option<(&VecU, u8)>,
    ) {
        self.t.push(t);
        self.q.extend_from_slice(q.as_slice());
        self.qd.extend_from_slice(qd.as_slice());
        self.qdd.extend_from_slice(qdd.as_slice());
        self.u.extend_from_slice(u.as_slice());
        self.multipliers.extend_from_slice(multipliers);
        if let Some((u_demand, bits)) = motors {
            self.u_demand.extend_from_slice(u_demand.as_slice());
            self.saturated.push(bits);
        }
    }

    /// Book an accepted step of size `h` in which the evaluations clipped the joints of
    /// `bits` (bit k: u\[k\]): each counts the whole step.
    pub(crate) fn book_saturation(&mut self, bits: u8, h: f64) {
        if bits != 0 {
            for k in 0..NU {
                if bits & (1 << k) != 0 {
                    self.saturation_time[k] += h;
                }
            }
        }
    }

    /// Number of recorded states.
    pub fn len(&self) -> usize {
        self.t.len()
    }
    /// True if nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
    /// Last recorded (q, qd).
    pub fn last_state(&self) -> (VecQ, VecQ) {
        let n = self.len();
        (
            VecQ::from_column_slice(&self.q[(n - 1) * NQ..n * NQ]),
            VecQ::from_column_slice(&self.qd[(n - 1) * NQ..n * NQ]),
        )
    }
}

/// The evaluations of one run: its model, constraints, torques and scratch space.
pub(crate) struct Stepper<'a> {
    pub(crate) model: &'a Model,
    pub(crate) set: &'a ConstraintSet,
    pub(crate) torques: &'a Torques,
    /// Baumgarte frequency \[rad/s\].
    pub(crate) w: f64,
    pub(crate) project: bool,
    pub(crate) tol: f64,
    pub(crate) ws: Workspace,
    /// Torques of the latest evaluation.
    pub(crate) u: VecU,
    /// Generalised force of the applied toe forces of the latest evaluation (zero unless
    /// [`Torques::Loaded`]), or of a toe-force law's spine servo (row 3).
    applied: VecQ,
    /// Evaluations made so far (the row of a [`Torques::Stages`] table).
    evals: usize,
    /// Where to append every evaluation's torques (capacity reserved before the loop).
    stage_u: Option<Vec<f64>>,
    /// The motors' envelopes the torques are clipped to (None: no saturation).
    motors: Option<&'a SimLimits>,
    /// Torques asked for at the latest evaluation (before clipping).
    pub(crate) u_demand: VecU,
    /// Joints clipped at the latest evaluation (bits), and at any evaluation since the
    /// last accepted step.
    sat_bits: u8,
    sat_step: u8,
}

/// What the integrator reads of an evaluation besides qdd and the multipliers: the toe
/// heights (events) and the energy balance's terms at the evaluated state.
#[derive(Debug, Clone, Copy)]
pub(crate) struct EvalInfo {
    /// Heights of the four toes \[m\].
    pub(crate) toe_y: [f64; NTOE],
    /// Mechanical energy T + V \[J\].
    pub(crate) energy: f64,
    /// Power of the joint torques, applied toe forces, constraint forces and the spine
    /// damper \[W\].
    pub(crate) power: f64,
    /// Kinetic energy T \[J\].
    pub(crate) kinetic: f64,
}

/// Torques that are a function of time and of the evaluation count alone (not of the
/// state): the runs the four-lane integrator can evaluate together.
pub(crate) fn time_based(torques: &Torques) -> bool {
    matches!(
        torques,
        Torques::Zero | Torques::Constant(_) | Torques::Table { .. } | Torques::Stages(_)
    )
}

impl Stepper<'_> {
    /// Before an evaluation of time-based torques ([`time_based`]) made elsewhere (the
    /// four-lane kernels, which check the state's range themselves): the torques of the
    /// evaluation at `t`, counted and recorded as [`Stepper::eval`] does.
    pub(crate) fn stage_torques(&mut self, t: f64) -> VecU {
        self.u = self.time_torques(t);
        self.count();
        self.u
    }

    /// u of the time-based variants at `t`: the row of the evaluation count in a
    /// [`Torques::Stages`] table, else [`Torques::at`].
    #[inline]
    fn time_torques(&self, t: f64) -> VecU {
        match self.torques {
            Torques::Stages(rows) => VecU::from_column_slice(&rows[self.evals.min(rows.len() - 1)]),
            other => other.at(t),
        }
    }

    /// Count the evaluation just made and record its torques (see [`Stepper::uncount`]).
    #[inline]
    fn count(&mut self) {
        self.evals += 1;
        if let Some(rec) = self.stage_u.as_mut() {
            rec.extend_from_slice(self.u.as_slice());
        }
    }

    pub(crate) fn eval(&mut self, t: f64, q: &VecQ, qd: &VecQ) -> Result<ConstrainedAcceleration> {
        if q.iter().chain(qd.iter()).any(|v| !(v.abs() <= MAX_STATE)) {
            return Err(out_of_range(t, q, qd));
        }
        let acc = match self.torques {
            Torques::ToeForce(law) => {
                let (u, spine, acc) =
                    law.evaluate_driven(self.model, self.set, t, q, qd, self.w, &mut self.ws)?;
                self.u = u;
                self.applied[3] = spine;
                if self.saturate(qd) != 0 {
                    // the law's torques were clipped: the motion under the torques applied
                    let tau = generalized_torque(&self.u) + self.applied;
                    constrained_into(self.model, self.set, t, q, qd, &tau, self.w, &mut self.ws)?
                } else {
                    acc
                }
            }
            Torques::Loaded(inner, loads) => {
                self.u = inner.at(t);
                self.saturate(qd);
                self.ws.kin.update_positions(self.model, q);
                self.applied = loads.generalized(self.model, &self.ws.kin, t);
                let tau = generalized_torque(&self.u) + self.applied;
                constrained_into(self.model, self.set, t, q, qd, &tau, self.w, &mut self.ws)?
            }
            _ => {
                self.u = self.time_torques(t);
                self.saturate(qd);
                let tau = generalized_torque(&self.u);
                constrained_into(self.model, self.set, t, q, qd, &tau, self.w, &mut self.ws)?
            }
        };
        self.count();
        Ok(acc)
    }

    /// Clip the torques `u` of the evaluation at rates `qd` to the motors' envelopes (if
    /// any), keeping the torques asked for; the joints clipped (bits).
    #[inline]
    fn saturate(&mut self, qd: &VecQ) -> u8 {
        let Some(lim) = self.motors else { return 0 };
        self.u_demand = self.u;
        let bits = lim.saturate(&mut self.u, qd);
        self.sat_bits = bits;
        self.sat_step |= bits;
        bits
    }

    /// One RK4 step of size h from (t, q, qd) whose derivative k1 is `a0`.
    pub(crate) fn step(
        &mut self,
        t: f64,
        q: &VecQ,
        qd: &VecQ,
        a0: &VecQ,
        h: f64,
    ) -> Result<(VecQ, VecQ)> {
        let (k1q, k1v) = (*qd, *a0);
        let q2 = q + k1q * (h / 2.0);
        let v2 = qd + k1v * (h / 2.0);
        let k2v = self.eval(t + h / 2.0, &q2, &v2)?.qdd;
        let k2q = v2;
        let q3 = q + k2q * (h / 2.0);
        let v3 = qd + k2v * (h / 2.0);
        let k3v = self.eval(t + h / 2.0, &q3, &v3)?.qdd;
        let k3q = v3;
        let q4 = q + k3q * h;
        let v4 = qd + k3v * h;
        let k4v = self.eval(t + h, &q4, &v4)?.qdd;
        let k4q = v4;
        let mut qn = q + (k1q + k2q * 2.0 + k3q * 2.0 + k4q) * (h / 6.0);
        let mut vn = qd + (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (h / 6.0);
        if qn.iter().chain(vn.iter()).any(|v| !(v.abs() <= MAX_STATE)) {
            return Err(out_of_range(t + h, &qn, &vn));
        }
        if self.project {
            project_into(self.model, self.set, t + h, &mut qn, &mut vn, &mut self.ws)?;
        }
        Ok((qn, vn))
    }

    /// [`Stepper::eval`] at a state that ends a step; with projection on, the remaining
    /// constraint error (computed by the evaluation anyway) is checked against the
    /// tolerance and the state re-projected (at most [`MAX_PROJECTIONS`] times in all)
    /// until it holds, else the run ends with [`Error::Unstable`].
    pub(crate) fn eval_projected(
        &mut self,
        t: f64,
        q: &mut VecQ,
        qd: &mut VecQ,
    ) -> Result<ConstrainedAcceleration> {
        let mut a = self.eval(t, q, qd)?;
        if !self.project || a.n == 0 {
            return Ok(a);
        }
        let mut k = 1;
        loop {
            match self.set.check_satisfied(&self.ws.rows, self.tol, Some(self.tol), ("the projected position", "the projected velocity")) {
                Ok(()) => return Ok(a),
                Err(e) if k >= MAX_PROJECTIONS => {
                    return Err(Error::Unstable {
                        t,
                        message: format!(
                            "the projection onto the constraints did not converge in {MAX_PROJECTIONS} iterations ({e}); \
                             the constraints cannot be held (out of reach, or a singular pose), or dt is too large"
                        ),
                    })
                }
                Err(_) => {}
            }
            project_into(self.model, self.set, t, q, qd, &mut self.ws)?;
            self.uncount();
            a = self.eval(t, q, qd)?;
            k += 1;
        }
    }

    /// Forget the latest evaluation in the stage count and the stage torque record: the
    /// next one re-evaluates the same stage (at a re-projected state).
    pub(crate) fn uncount(&mut self) {
        self.evals -= 1;
        if let Some(rec) = self.stage_u.as_mut() {
            rec.truncate(rec.len().saturating_sub(NU));
        }
    }

    /// [`EvalInfo`] of the state last evaluated: the toe heights, the mechanical energy
    /// T + V, the power `u . qd_joints + f_applied . qd + mu . (A qd) - c_s qd_3^2` of the
    /// joint torques, the applied toe forces, the constraint forces and the spine damper
    /// there, and T.
    pub(crate) fn info(&self, q: &VecQ, qd: &VecQ, a: &ConstrainedAcceleration) -> EvalInfo {
        let e = energy_terms(self.model, &self.ws.kin, q[3]);
        let u = self.u;
        let mut p = 0.0;
        for k in 0..NU {
            p += u[k] * qd[4 + k];
        }
        p += self.applied.dot(qd);
        for r in 0..a.n {
            p += a.multipliers[r] * self.ws.rows.a.row(r).dot(&qd.transpose());
        }
        p -= crate::energy::damper_dissipation(self.model, qd[3]);
        let toe_y = std::array::from_fn(|t| self.ws.kin.toe[t].y);
        EvalInfo {
            toe_y,
            energy: e.kinetic() + e.potential(),
            power: p,
            kinetic: e.kinetic(),
        }
    }
}

/// Projections (the one of the step included) allowed to bring a state back onto the
/// constraints before the run is stopped.
pub const MAX_PROJECTIONS: usize = 4;

pub(crate) fn out_of_range(t: f64, q: &VecQ, qd: &VecQ) -> Error {
    if q.iter().chain(qd.iter()).any(|v| !v.is_finite()) {
        return Error::Diverged { t };
    }
    let (i, v, what) = match q.iter().position(|v| v.abs() > MAX_STATE) {
        Some(i) => (i, q[i], "q"),
        None => {
            let i = qd.iter().position(|v| v.abs() > MAX_STATE).unwrap_or(0);
            (i, qd[i], "qd")
        }
    };
    Error::Unstable {
        t,
        message: format!(
            "simulation diverged: {what}[{i}] ({}) = {v:.3e} left the range |x| <= {MAX_STATE:.0e}; use a smaller dt",
            crate::model::COORDINATE_NAMES[i]
        ),
    }
}

/// Energy balance of a run: `E(t) - E(t0) - W(t)`, with the work `W` of the joint torques
/// and constraint forces integrated by the trapezoidal rule over the steps, must stay
/// below `tolerance * scale`, where the scale is the largest kinetic energy, potential
/// energy change and total absolute work seen so far (plus 1 mJ).
struct EnergyBook {
    e0: f64,
    kinetic0: f64,
    work: f64,
    abs_work: f64,
    scale: f64,
    p_prev: f64,
    tolerance: f64,
}

/// Absolute floor of the energy scale \[J\]: a robot at rest has a balance of round-off.
const ENERGY_FLOOR: f64 = 1e-3;

impl EnergyBook {
    fn new(e0: f64, p0: f64, t0_kinetic: f64, tolerance: f64) -> Self {
        EnergyBook {
            e0,
            kinetic0: t0_kinetic,
            work: 0.0,
            abs_work: 0.0,
            scale: t0_kinetic + ENERGY_FLOOR,
            p_prev: p0,
            tolerance,
        }
    }

    /// Book a step of size `h` ending in the state of `info`; an error if the balance is off.
    fn step(&mut self, t: f64, h: f64, info: &EvalInfo) -> Result<()> {
        let (e, p, kin) = (info.energy, info.power, info.kinetic);
        self.work += 0.5 * h * (self.p_prev + p);
        self.abs_work += 0.5 * h * (self.p_prev.abs() + p.abs());
        self.p_prev = p;
        let de = e - self.e0;
        let dv = de - (kin - self.kinetic0);
        self.scale = self
            .scale
            .max(kin + self.abs_work + dv.abs() + ENERGY_FLOOR);
        let residual = de - self.work;
        if !(residual.abs() <= self.tolerance * self.scale) {
            return Err(Error::Unstable {
                t,
                message: format!(
                    "simulation diverged: the energy changed by {de:.4e} J but the joint torques and constraint \
                     forces did {:.4e} J of work (balance off by {residual:.3e} J, more than {:.1e} of the run's \
                     energy scale {:.3e} J); the step is too large for this motion: use a smaller dt",
                    self.work, self.tolerance, self.scale
                ),
            });
        }
        Ok(())
    }
}

/// Before a run: the largest rate `omega` of the model at the start state (spine
/// spring against its constrained inertia, Baumgarte frequency, harmonic paths, body
/// angular speeds) must satisfy `h omega <= STABILITY_LIMIT`.
fn stability_guard(
    model: &Model,
    set: &ConstraintSet,
    ws: &Workspace,
    h: f64,
    w: f64,
) -> Result<()> {
    #[derive(Clone, Copy)]
    enum Rate {
        Spring,
        Damper,
        Baumgarte,
        Path(usize),
        Body(usize),
    }
    let mut fastest: Option<(f64, Rate)> = None;
    let mut consider = |omega: f64, what: Rate| {
        if omega > fastest.map_or(0.0, |f| f.0) {
            fastest = Some((omega, what));
        }
    };
    let (k_s, c_s) = (model.params.k_s, model.params.c_s);
    if k_s > 0.0 || c_s > 0.0 {
        // the spine's oscillator J qdd + c_s qd + k_s phi = 0 (1/J the constrained
        // compliance): its fastest rate is omega = sqrt(k_s / J) when underdamped, else
        // the larger |eigenvalue| a + sqrt(a^2 - omega^2), a = c_s / (2 J) (c_s / J for k_s = 0)
        let c = constrained_compliance(ws, 3)?.max(0.0);
        let omega = (k_s * c).sqrt();
        let a = 0.5 * c_s * c;
        if a > omega {
            consider(a + (a * a - omega * omega).sqrt(), Rate::Damper);
        } else {
            consider(omega, Rate::Spring);
        }
    }
    if set.n_rows() > 0 {
        consider(w, Rate::Baumgarte);
    }
    for c in set.items() {
        if let Constraint::Path {
            dof,
            path: JointPath::Harmonic { omega, .. },
        } = c
        {
            consider(omega.abs(), Rate::Path(*dof));
        }
    }
    for b in 0..NB {
        // scaled so that the comparison with STABILITY_LIMIT below is with ROTATION_LIMIT
        consider(
            ws.kin.omega[b].abs() * (STABILITY_LIMIT / ROTATION_LIMIT),
            Rate::Body(b),
        );
    }
    let Some((omega, rate)) = fastest else {
        return Ok(());
    };
    let (omega, limit) = match rate {
        Rate::Body(_) => (omega * (ROTATION_LIMIT / STABILITY_LIMIT), ROTATION_LIMIT),
        _ => (omega, STABILITY_LIMIT),
    };
    if h * omega > limit {
        let what = match rate {
            Rate::Spring => format!(
                "the spine spring k_s = {} N m/rad against the spine's inertia",
                model.params.k_s
            ),
            Rate::Damper => format!(
                "the spine damper c_s = {} N m s/rad (with k_s = {} N m/rad) against the spine's inertia",
                model.params.c_s, model.params.k_s
            ),
            Rate::Baumgarte => "the Baumgarte stabilization frequency".to_string(),
            Rate::Path(d) => format!(
                "the harmonic trajectory of {}",
                crate::model::COORDINATE_NAMES[d]
            ),
            Rate::Body(b) => format!("the angular speed of body {}", BODY_NAMES[b]),
        };
        return Err(Error::arg(
            "dt",
            format!(
                "the step h = {h:.3e} s is too large for {what} ({omega:.4e} rad/s): RK4 needs h omega <= {limit} \
                 to stay stable and accurate; the largest stable dt is {:.3e} s",
                limit / omega
            ),
        ));
    }
    Ok(())
}

/// Height a free toe must have reached (since the phase began) before its touchdown
/// can fire: "the first toe to reach the ground after leaving it" (MODEL.md 7), robust
/// to the round-off-level heights of a toe that was held on the ground until now.
pub const TOUCHDOWN_CLEARANCE: f64 = 1e-6;

/// Number of watched functions: toe heights, normal forces, the two ends of each
/// joint's range, the multiplier of each joint held at a stop.
const NV: usize = 2 * NTOE + 3 * NJ;

/// First index of the stop functions (joint j: `STOPS + 2 j` lower, `+ 1` upper end).
const STOPS: usize = 2 * NTOE;

/// First index of the release functions (joint j: `RELEASES + j`).
const RELEASES: usize = 2 * NTOE + 2 * NJ;

/// Event watch: which values are tracked and the smallest one (a root of it ends the phase).
#[derive(Clone, Copy)]
struct Watch {
    touchdown: [bool; NTOE],
    liftoff: [Option<usize>; NTOE], // normal-force row per watched held toe
    armed: [bool; NTOE],            // free toe has been above TOUCHDOWN_CLEARANCE
    stops: [StopWatch; NJ],
}

impl Watch {
    fn new(set: &ConstraintSet, opts: &SimOptions, stops: [StopWatch; NJ]) -> Self {
        let mut w = Watch {
            touchdown: [false; NTOE],
            liftoff: [None; NTOE],
            armed: [false; NTOE],
            stops,
        };
        for t in 0..NTOE {
            if !opts.event_toes[t] {
                continue;
            }
            match set.toe_row(t) {
                None => w.touchdown[t] = opts.touchdown,
                Some(r) => {
                    if opts.liftoff {
                        w.liftoff[t] = Some(r + 1)
                    }
                }
            }
        }
        w
    }

    /// Arm the touchdown of every watched toe that is above the clearance now.
    fn arm(&mut self, toe_y: &[f64; NTOE]) {
        for (t, &y) in toe_y.iter().enumerate() {
            if self.touchdown[t] && y > TOUCHDOWN_CLEARANCE {
                self.armed[t] = true;
            }
        }
    }

    /// A watched held toe whose normal force is already <= 0 in `vals`.
    fn pulling(&self, vals: &[f64; NV]) -> Option<usize> {
        (0..NTOE).find(|&t| self.liftoff[t].is_some() && vals[NTOE + t] <= 0.0)
    }

    /// True when any joint is watched for a stop or a release.
    fn any_stop(&self) -> bool {
        self.stops.iter().any(|s| !matches!(s, StopWatch::None))
    }

    /// Values of the watched functions (toe heights, normal forces, distances to the
    /// ends of the ranges, the pushing multipliers of the held stops); NaN for unwatched
    /// or not yet armed ones.
    fn values(&self, toe_y: &[f64; NTOE], q: &VecQ, a: &ConstrainedAcceleration) -> [f64; NV] {
        let mut v = [f64::NAN; NV];
        for t in 0..NTOE {
            if self.touchdown[t] && self.armed[t] {
                v[t] = toe_y[t];
            }
            if let Some(r) = self.liftoff[t] {
                v[NTOE + t] = a.multipliers[r];
            }
        }
        for j in 0..NJ {
            match self.stops[j] {
                StopWatch::None => {}
                StopWatch::Free { lo, hi } => {
                    v[STOPS + 2 * j] = q[3 + j] - lo;
                    v[STOPS + 2 * j + 1] = hi - q[3 + j];
                }
                StopWatch::Held { end, row } => {
                    let mu = a.multipliers[row];
                    v[RELEASES + j] = if end == StopEnd::Lo { mu } else { -mu };
                }
            }
        }
        v
    }

    /// The event of watched function `idx`.
    fn event(&self, idx: usize, t: f64) -> Event {
        let none = Event {
            kind: EventKind::End,
            toe: None,
            t,
            joint: None,
            end: None,
        };
        if idx < NTOE {
            Event {
                kind: EventKind::Touchdown,
                toe: Some(idx),
                ..none
            }
        } else if idx < STOPS {
            Event {
                kind: EventKind::Liftoff,
                toe: Some(idx - NTOE),
                ..none
            }
        } else if idx < RELEASES {
            let j = (idx - STOPS) / 2;
            let end = if (idx - STOPS) % 2 == 0 {
                StopEnd::Lo
            } else {
                StopEnd::Hi
            };
            Event {
                kind: EventKind::Stop,
                joint: Some(3 + j),
                end: Some(end),
                ..none
            }
        } else {
            let j = idx - RELEASES;
            let end = match self.stops[j] {
                StopWatch::Held { end, .. } => Some(end),
                _ => None,
            };
            Event {
                kind: EventKind::Release,
                joint: Some(3 + j),
                end,
                ..none
            }
        }
    }

    /// At the start of a phase: an error for a free joint beyond an end of its range by
    /// more than [`STOP_TOLERANCE`]; the index of an event that fires at once (a held
    /// stop that already pulls, a free joint at an end moving out of its range); and
    /// the values of the free joints that start at an end moving inwards, raised to the
    /// smallest positive number so that a return to the end fires.
    fn start_stops(&self, q: &VecQ, qd: &VecQ, vals: &mut [f64; NV]) -> Result<Option<usize>> {
        for j in 0..NJ {
            match self.stops[j] {
                StopWatch::None => {}
                StopWatch::Held { .. } => {
                    if vals[RELEASES + j] <= 0.0 {
                        return Ok(Some(RELEASES + j));
                    }
                }
                StopWatch::Free { lo, hi } => {
                    for (e, bound) in [(0, lo), (1, hi)] {
                        let g = vals[STOPS + 2 * j + e];
                        if g < -STOP_TOLERANCE {
                            return Err(Error::arg(
                                "q0",
                                format!(
                                    "{} = {} rad starts outside its range [{lo}, {hi}] (beyond {bound} by {:.3e} rad); \
                                     start inside the range, or hold the joint at its stop",
                                    crate::model::COORDINATE_NAMES[3 + j],
                                    q[3 + j],
                                    -g
                                ),
                            ));
                        }
                        if g <= 0.0 {
                            let outward = if e == 0 {
                                qd[3 + j] < 0.0
                            } else {
                                qd[3 + j] > 0.0
                            };
                            if outward {
                                return Ok(Some(STOPS + 2 * j + e));
                            }
                            vals[STOPS + 2 * j + e] = f64::MIN_POSITIVE;
                        }
                    }
                }
            }
        }
        Ok(None)
    }
}

/// Index of the first watched function that is armed at `prev` (> 0) and fired at `now` (<= 0),
/// taking the one that went deepest relative to its change.
fn fired(prev: &[f64; NV], now: &[f64; NV]) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for k in 0..NV {
        if prev[k] > 0.0 && now[k] <= 0.0 {
            let frac = prev[k] / (prev[k] - now[k]); // linear estimate of the crossing within the step
            if best.map_or(true, |(_, f)| frac < f) {
                best = Some((k, frac));
            }
        }
    }
    best.map(|(k, _)| k)
}

/// Bytes the record of one phase with these options needs (at most; an event may end it earlier).
pub fn record_bytes(set: &ConstraintSet, opts: &SimOptions) -> f64 {
    let steps = ((opts.t_end - opts.t0) / opts.dt).ceil().max(1.0);
    let cap = (steps / opts.record_every.max(1) as f64).floor() + 2.0;
    cap * (1 + 3 * NQ + NU + set.n_rows()) as f64 * 8.0
}

/// Check that a record of `cap` states taking `bytes` fits under [`MAX_RECORD_BYTES`].
pub(crate) fn check_state_budget(cap: usize, bytes: f64) -> Result<()> {
    if bytes > MAX_RECORD_BYTES {
        return Err(Error::arg(
            "record_every",
            format!(
                "recording {cap} states would need {:.1} GB (more than {:.0} GB); record fewer states \
                 (a larger record_every) or use a larger dt",
                bytes / 1e9,
                MAX_RECORD_BYTES / 1e9
            ),
        ));
    }
    Ok(())
}

/// Check that `n` records of this size fit under [`MAX_RECORD_BYTES`] together.
pub fn check_record_budget(total_bytes: f64, runs: usize) -> Result<()> {
    if total_bytes > MAX_RECORD_BYTES {
        return Err(Error::arg(
            "record_every",
            format!(
                "recording {runs} runs would need {:.1} GB (more than {:.0} GB); record fewer states \
                 (a larger record_every), fewer runs per call, or use a larger dt",
                total_bytes / 1e9,
                MAX_RECORD_BYTES / 1e9
            ),
        ));
    }
    Ok(())
}

/// Simulate one phase from `(q0, qd0)` at `opts.t0`.
pub fn simulate(
    model: &Model,
    set: &ConstraintSet,
    q0: &VecQ,
    qd0: &VecQ,
    torques: &Torques,
    opts: &SimOptions,
) -> Result<Trajectory> {
    let mut phase = Phase::start(model, set, q0, qd0, torques, opts)?;
    while !phase.done {
        phase.step()?;
    }
    Ok(phase.finish())
}

/// Simulate one phase as [`simulate`] does, with the joint ranges of `limits` as stops
/// (the phase ends with a [`EventKind::Stop`] when a free joint reaches an end of its
/// range, with a [`EventKind::Release`] when a joint held at a stop would be pulled) and
/// the torques clipped to its motors' envelopes at every evaluation
/// ([`crate::joint_limits`]). Limits that apply nothing give [`simulate`]'s bits. Always
/// the scalar integrator.
pub fn simulate_limited(
    model: &Model,
    set: &ConstraintSet,
    q0: &VecQ,
    qd0: &VecQ,
    torques: &Torques,
    opts: &SimOptions,
    limits: &SimLimits,
) -> Result<Trajectory> {
    let mut phase = Phase::start_limited(model, set, q0, qd0, torques, opts, Some(limits))?;
    while !phase.done {
        phase.step()?;
    }
    Ok(phase.finish())
}

/// One run in progress: its stepper, the state at the start of the next step, the
/// energy book, the event watch and the record. [`simulate`] drives it one step at a
/// time; the four-lane integrator ([`crate::lanes::integrator`]) computes the
/// evaluations of a regular step for four runs together and hands them to
/// [`Phase::accept`].
pub(crate) struct Phase<'a> {
    pub(crate) st: Stepper<'a>,
    opts: &'a SimOptions,
    /// Step size \[s\].
    pub(crate) h: f64,
    n_steps: usize,
    /// Steps taken.
    k: usize,
    /// Time, coordinates and rates at the start of the next step, and their evaluation
    /// (its qdd is the next step's k1).
    pub(crate) t: f64,
    pub(crate) q: VecQ,
    pub(crate) qd: VecQ,
    pub(crate) acc: ConstrainedAcceleration,
    book: EnergyBook,
    watch: Watch,
    vals: [f64; NV],
    tr: Trajectory,
    /// The phase has ended (end time or event).
    pub(crate) done: bool,
}

impl<'a> Phase<'a> {
    /// Validate the inputs, evaluate and check the start state (projected onto the
    /// constraints within the tolerance), check the step against the model's fastest
    /// rate and record the start; `done` at once if a held toe already pulls.
    pub(crate) fn start(
        model: &'a Model,
        set: &'a ConstraintSet,
        q0: &VecQ,
        qd0: &VecQ,
        torques: &'a Torques,
        opts: &'a SimOptions,
    ) -> Result<Self> {
        Self::start_limited(model, set, q0, qd0, torques, opts, None)
    }

    /// [`Phase::start`] with joint stops and motor envelopes (see [`simulate_limited`]).
    pub(crate) fn start_limited(
        model: &'a Model,
        set: &'a ConstraintSet,
        q0: &VecQ,
        qd0: &VecQ,
        torques: &'a Torques,
        opts: &'a SimOptions,
        limits: Option<&'a SimLimits>,
    ) -> Result<Self> {
        opts.validate()?;
        let limits = limits.filter(|l| !l.is_empty());
        let stops = match limits {
            Some(l) => l.watches(set)?,
            None => [StopWatch::None; NJ],
        };
        let motors = limits.filter(|l| l.motors.is_some());
        check_finite("q0", q0.as_slice())?;
        check_finite("qd0", qd0.as_slice())?;
        let span = opts.t_end - opts.t0;
        let n_steps = (span / opts.dt - 1e-9).ceil().max(1.0) as usize;
        let h = span / n_steps as f64;
        let w = opts
            .stabilization
            .unwrap_or_else(|| SimOptions::default_stabilization(h, opts.project));
        let rows = set.n_rows();
        let cap = n_steps / opts.record_every + 2;
        let tol = opts.constraint_tolerance;
        let evals = 1 + 4 * n_steps;
        let has_events =
            opts.touchdown || opts.liftoff || stops.iter().any(|s| !matches!(s, StopWatch::None));
        if let Torques::Loaded(inner, _) = torques {
            if !matches!(
                **inner,
                Torques::Zero | Torques::Constant(_) | Torques::Table { .. }
            ) {
                return Err(Error::arg(
                    "torques",
                    "the joint torques beside applied toe forces must be a function of time",
                ));
            }
        }
        if let Torques::Stages(table) = torques {
            if has_events {
                return Err(Error::arg(
                    "torques",
                    "a per-stage torque table needs a phase without events",
                ));
            }
            if table.len() != evals {
                return Err(Error::arg(
                    "torques",
                    format!("the per-stage table has {} rows; {n_steps} steps need 1 + 4 x {n_steps} = {evals}", table.len()),
                ));
            }
            for (k, row) in table.iter().enumerate() {
                check_finite(&format!("stage torques (row {k})"), row)?;
            }
        }
        let stage_u = if matches!(torques, Torques::ToeForce(_)) && !has_events {
            Some(try_vec(evals * NU, "stage torque record")?)
        } else {
            None
        };
        check_state_budget(cap, record_bytes(set, opts))?;
        let tr = Trajectory::with_capacity(cap, rows, motors.is_some(), h, opts.t_end, ())?;
        let mut st = Stepper {
            model,
            set,
            torques,
            w,
            project: opts.project,
            tol,
            ws: Workspace::default(),
            u: VecU::zeros(),
            applied: VecQ::zeros(),
            evals: 0,
            stage_u,
            motors,
            u_demand: VecU::zeros(),
            sat_bits: 0,
            sat_step: 0,
        };
        let (mut q, mut qd) = (*q0, *qd0);
        let t = opts.t0;
        let mut acc = st.eval(t, &q, &qd)?;
        // the start state must lie on the constraints (positions and rates); an error within
        // the tolerance is projected away before the first step, so that the record and the
        // energy balance start on the constraints
        if rows > 0 {
            set.check_satisfied(&st.ws.rows, tol, Some(tol), ("q0", "qd0"))?;
            let r = &st.ws.rows;
            if opts.project && (0..rows).any(|k| r.err[k] != 0.0 || r.err_rate[k] != 0.0) {
                project_into(model, set, t, &mut q, &mut qd, &mut st.ws)?;
                st.uncount();
                acc = st.eval(t, &q, &qd)?;
            }
        }
        stability_guard(model, set, &st.ws, h, w)?;
        let info = st.info(&q, &qd, &acc);
        let book = EnergyBook::new(info.energy, info.power, info.kinetic, opts.energy_tolerance);
        let mut watch = Watch::new(set, opts, stops);
        watch.arm(&info.toe_y);
        let mut vals = watch.values(&info.toe_y, &q, &acc);
        let at_once = if watch.any_stop() {
            watch.start_stops(&q, &qd, &mut vals)?
        } else {
            None
        };
        let mut phase = Phase {
            st,
            opts,
            h,
            n_steps,
            k: 0,
            t,
            q,
            qd,
            acc,
            book,
            watch,
            vals,
            tr,
            done: false,
        };
        phase.st.sat_step = phase.st.sat_bits;
        phase.record_state();
        // a held toe that already pulls (lambda_y <= 0) lifts off at t0
        if let Some(toe) = phase.watch.pulling(&phase.vals) {
            phase.tr.event = Event {
                kind: EventKind::Liftoff,
                toe: Some(toe),
                t,
                joint: None,
                end: None,
            };
            phase.done = true;
        } else if let Some(idx) = at_once {
            // a held stop that already pulls releases, a joint at an end moving out stops, at t0
            phase.tr.event = phase.watch.event(idx, t);
            phase.done = true;
        }
        Ok(phase)
    }

    /// End time of the next step.
    #[inline]
    pub(crate) fn next_time(&self) -> f64 {
        self.opts.t0 + (self.k + 1) as f64 * self.h
    }

    fn record_state(&mut self) {
        let st = &self.st;
        self.tr.push_state(
            self.t,
            &self.q,
            &self.qd,
            &self.acc.qdd,
            &st.u,
            &self.acc.multipliers.as_slice()[..self.acc.n],
            st.motors.map(|_| (&st.u_demand, st.sat_bits)),
        );
    }

    /// Book the saturation of the step of size `h` just accepted: a joint clipped at any
    /// evaluation since the last accepted step counts the whole step.
    fn book_saturation(&mut self, h: f64) {
        self.tr.book_saturation(self.st.sat_step, h);
        self.st.sat_step = self.st.sat_bits;
    }

    /// Take the next step on this thread (the scalar evaluations).
    pub(crate) fn step(&mut self) -> Result<()> {
        let t_new = self.next_time();
        let (mut qn, mut vn) =
            self.st
                .step(self.t, &self.q, &self.qd, &self.acc.qdd, t_new - self.t)?;
        let acc_new = self.st.eval_projected(t_new, &mut qn, &mut vn)?;
        let info = self.st.info(&qn, &vn, &acc_new);
        self.accept(qn, vn, acc_new, &info)
    }

    /// Finish the step ending at [`Phase::next_time`] in `(qn, vn)` (projected and
    /// checked), evaluated as `acc_new` with `info` (the stepper's torques `u` are those
    /// of that evaluation): an event within the step re-takes it with the step size
    /// that ends on the event; the energy balance is booked and the state recorded.
    pub(crate) fn accept(
        &mut self,
        qn: VecQ,
        vn: VecQ,
        acc_new: ConstrainedAcceleration,
        info: &EvalInfo,
    ) -> Result<()> {
        let t_new = self.next_time();
        let t = self.t;
        let vals_new = self.watch.values(&info.toe_y, &qn, &acc_new);
        if let Some(idx) = fired(&self.vals, &vals_new) {
            let (s, qe, ve, ae) = refine(
                &mut self.st,
                &self.watch,
                idx,
                t,
                &self.q,
                &self.qd,
                &self.acc.qdd,
                t_new - t,
                self.vals[idx],
                vals_new[idx],
            )?;
            let info = self.st.info(&qe, &ve, &ae);
            self.book.step(t + s, s, &info)?;
            if self.st.motors.is_some() {
                self.book_saturation(s);
            }
            (self.t, self.q, self.qd, self.acc) = (t + s, qe, ve, ae);
            self.record_state();
            self.tr.event = self.watch.event(idx, t + s);
            self.done = true;
            return Ok(());
        }
        self.book.step(t_new, t_new - t, info)?;
        if self.st.motors.is_some() {
            self.book_saturation(t_new - t);
        }
        self.k += 1;
        (self.t, self.q, self.qd, self.acc) = (t_new, qn, vn, acc_new);
        self.watch.arm(&info.toe_y);
        self.vals = self.watch.values(&info.toe_y, &self.q, &self.acc);
        if self.k % self.opts.record_every == 0 || self.k == self.n_steps {
            self.record_state();
        }
        if self.k == self.n_steps {
            self.done = true;
        }
        Ok(())
    }

    /// The record of the phase.
    pub(crate) fn finish(mut self) -> Trajectory {
        self.tr.stage_u = self.st.stage_u.take().unwrap_or_default();
        self.tr
    }
}

/// The Illinois variant of regula falsi for the step size `s` in (0, h] at which a watched
/// function reaches zero: `trial(s)` takes one step of size s and returns the function's
/// value there with what the step produced; the bracket starts at `(0, f_lo)`, `(h, f_hi)`.
/// Returns the last trial's `s` and its product (|f| below 1e-13 of the start's scale, or a
/// bracket below 1e-15 h). Shared by every event location of the core.
pub(crate) fn illinois_step<T>(
    h: f64,
    f_lo: f64,
    f_hi: f64,
    mut trial: impl FnMut(f64) -> Result<(f64, T)>,
) -> Result<(f64, T)> {
    let (mut lo, mut hi) = (0.0, h);
    let (mut flo, mut fhi) = (f_lo, f_hi);
    let mut side = 0i8;
    let tol = 1e-13 * f_lo.abs().max(1.0);
    let mut best = None;
    for _ in 0..100 {
        let s = if fhi != flo {
            (lo * fhi - hi * flo) / (fhi - flo)
        } else {
            0.5 * (lo + hi)
        };
        let s = if s > lo && s < hi { s } else { 0.5 * (lo + hi) };
        let (f, product) = trial(s)?;
        best = Some((s, product));
        if f.abs() < tol || (hi - lo) < 1e-15 * h.max(1e-300) {
            break;
        }
        if f > 0.0 {
            lo = s;
            flo = f;
            if side == 1 {
                fhi *= 0.5;
            }
            side = 1;
        } else {
            hi = s;
            fhi = f;
            if side == -1 {
                flo *= 0.5;
            }
            side = -1;
        }
    }
    Ok(best.expect("at least one refinement trial ran"))
}

/// Find the step size `s` in (0, h] at which watched function `idx` reaches zero, by the
/// Illinois variant of regula falsi on `s` (each trial is one RK4 step of size s).
#[allow(clippy::too_many_arguments)]
fn refine(
    st: &mut Stepper<'_>,
    watch: &Watch,
    idx: usize,
    t: f64,
    q: &VecQ,
    qd: &VecQ,
    a0: &VecQ,
    h: f64,
    f_lo: f64,
    f_hi: f64,
) -> Result<(f64, VecQ, VecQ, ConstrainedAcceleration)> {
    let (s, (qn, vn, an)) = illinois_step(h, f_lo, f_hi, |s| {
        let (mut qn, mut vn) = st.step(t, q, qd, a0, s)?;
        let an = st.eval_projected(t + s, &mut qn, &mut vn)?;
        let toe_y = std::array::from_fn(|k| st.ws.kin.toe[k].y);
        let f = watch.values(&toe_y, &qn, &an)[idx];
        Ok((f, (qn, vn, an)))
    })?;
    Ok((s, qn, vn, an))
}
