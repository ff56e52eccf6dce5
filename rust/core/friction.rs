//! Unilateral toe contact with Coulomb friction on the ground `y = 0` (docs/contact.md).
//!
//! Each toe of a [`Contact`] is in one of four modes, chosen by the complementarity
//! conditions of hard contact with Coulomb friction coefficient `mu` (normal force
//! `lambda_n = lambda_y`, tangential force `lambda_t = lambda_x`, toe velocity `v`,
//! acceleration `a`):
//!
//! | mode | rows held | force | consistent when |
//! |---|---|---|---|
//! | free | none | 0 | `a_n >= 0` (a toe at the ground does not sink) |
//! | stick | `x` and `y` of the toe (2 rows) | `(lambda_t, lambda_n)` | `lambda_n >= 0`, `abs(lambda_t) <= mu lambda_n` |
//! | slip forward (`s = +1`) / backward (`s = -1`) | `y` (1 row) | `lambda_t = -s mu lambda_n` | `lambda_n >= 0`, and `s a_t >= 0` if the toe starts from rest |
//!
//! A slipping toe's row is a force-direction constraint: the normal row `J_n qdd = -Jdot_n
//! qd` is held and the force it carries acts along `W = J_n - s mu J_t`, so the KKT system
//! is not symmetric:
//!
//! ```text
//! [ M  -W^T ] [ qdd ]   [ B u - C - G ]
//! [ A   0   ] [ lam ] = [ gamma       ]     (W = A on the stick rows and the locks/paths)
//! ```
//! solved as `lam = (A M^-1 W^T)^-1 (gamma - A M^-1 (B u - C - G))` by an LU of the small
//! Schur complement. The modes stay fixed within a phase of the RK4 integrator; a phase
//! ends on an event located in time by the Illinois step refinement of the core
//! ([`crate::integrator`]): lift-off (`lambda_n` reaches 0), stick -> slip (`mu lambda_n
//! -+ lambda_t` reaches 0), slip -> stick or reversal (`s v_t` reaches 0), touch-down (a
//! free toe's height reaches 0). At a touch-down the arriving toes go through the
//! frictional plastic impact of [`Solver::impact`]; after every event the modes of the
//! toes at the ground are chosen anew by enumerating every combination of candidate
//! modes, solving each one's KKT system and keeping the consistent ones
//! ([`Solver::select`]). None consistent (Painleve's inconsistency) and several distinct
//! ones (ambiguity) are a [`ContactError`], never a guess.
//!
//! With joint ranges and motors ([`simulate_friction_limited`], docs/contact.md "Joint
//! stops and motors in a friction run") a free joint reaching an end of its range is an
//! event too: the frictional plastic impact with a lock at the end among the base rows,
//! the joint then held by that lock while its multiplier pushes and released when it
//! would pull, as the limits run of [`crate::joint_limits`] does; every evaluation clips
//! the torques to the motors' envelopes.

// per-toe loops index several arrays of the toes at once (modes, forces, rows, names):
// the index form follows the equations
#![allow(clippy::needless_range_loop)]

use crate::bias::bias_from_kinematics;
use crate::constraints::{Constraint, ConstraintRows, ConstraintSet};
use crate::energy::energy_terms;
use crate::error::{check_finite, try_vec, Error, Result};
use crate::forward_dynamics::{generalized_torque, VecU};
use crate::integrator::{
    SimOptions, Torques, Trajectory, MAX_PROJECTIONS, MAX_STATE, TOUCHDOWN_CLEARANCE,
};
use crate::joint_limits::{SimLimits, StopEnd, StopWatch, NJ, STOP_TOLERANCE};
use crate::kinematics::{Kinematics, MatQ, VecQ, V2};
use crate::linalg::{factor_in_place, solve_in_place};
use crate::mass_matrix::mass_matrix_into;
use crate::model::{Model, NQ, NTOE, NU, TOE_NAMES};

/// Relative tolerance of the consistency tests on forces and impulses (times the
/// robot's weight `m g`, resp. its momentum scale).
pub const FORCE_TOLERANCE: f64 = 1e-8;
/// Tolerance of the consistency tests on toe accelerations (times `g`).
pub const ACCELERATION_TOLERANCE: f64 = 1e-8;
/// Toe speed \[m/s\] below which a toe counts as at rest (stick possible).
pub const VELOCITY_TOLERANCE: f64 = 1e-7;
/// Relative distance of two candidates' accelerations (or post-impact rates) below which
/// they are the same motion.
pub const SAME_MOTION: f64 = 1e-6;
/// Default most mode changes of one run; beyond it the contacts chatter and the run stops.
pub const MAX_CONTACT_EVENTS: usize = 1000;

/// A toe's contact mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Not touching the ground (or touching it without force).
    Free,
    /// Held at a ground point.
    Stick,
    /// Sliding forward (+x), friction `-mu lambda_n`.
    SlipForward,
    /// Sliding backward (-x), friction `+mu lambda_n`.
    SlipBackward,
}

impl Mode {
    /// The sliding direction `s` (+1, -1; 0 for free and stick).
    pub fn slip_sign(self) -> f64 {
        match self {
            Mode::SlipForward => 1.0,
            Mode::SlipBackward => -1.0,
            _ => 0.0,
        }
    }

    /// The mode's name: `free`, `stick`, `slip+`, `slip-`.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Free => "free",
            Mode::Stick => "stick",
            Mode::SlipForward => "slip+",
            Mode::SlipBackward => "slip-",
        }
    }

    /// Code of the record: 0 free, 1 stick, 2 slip forward, 3 slip backward.
    pub fn code(self) -> u8 {
        match self {
            Mode::Free => 0,
            Mode::Stick => 1,
            Mode::SlipForward => 2,
            Mode::SlipBackward => 3,
        }
    }

    /// The mode of a record code.
    pub fn from_code(c: u8) -> Option<Mode> {
        match c {
            0 => Some(Mode::Free),
            1 => Some(Mode::Stick),
            2 => Some(Mode::SlipForward),
            3 => Some(Mode::SlipBackward),
            _ => None,
        }
    }

    /// Preference among candidates that give the same motion (at a mode boundary):
    /// the weaker contact first.
    fn rank(self) -> u32 {
        match self {
            Mode::Free => 0,
            Mode::SlipForward | Mode::SlipBackward => 1,
            Mode::Stick => 2,
        }
    }
}

/// The toes in unilateral Coulomb contact with the ground `y = 0`, and their friction coefficient.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Which toes (FL, FR, BL, BR) touch the ground.
    pub toes: [bool; NTOE],
    /// Coulomb friction coefficient, finite and >= 0.
    pub mu: f64,
}

impl Contact {
    /// A checked contact: `mu` finite and >= 0, at least one toe.
    pub fn new(toes: [bool; NTOE], mu: f64) -> Result<Self> {
        if !(mu.is_finite() && mu >= 0.0) {
            return Err(Error::arg(
                "mu",
                format!("the friction coefficient must be finite and >= 0, got {mu}"),
            ));
        }
        if !toes.iter().any(|&t| t) {
            return Err(Error::arg("toes", "at least one toe must touch the ground"));
        }
        Ok(Contact { toes, mu })
    }
}

/// What made a contact problem fail.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ContactFailure {
    /// No combination of modes is consistent (Painleve's inconsistency).
    Inconsistent,
    /// Several combinations of modes give different consistent motions.
    Ambiguous,
    /// No consistent frictional impact (the candidate impulses all leave the cone or
    /// reverse the sliding during the impact).
    Impact,
    /// More mode changes than allowed: the contacts chatter.
    Chatter,
}

impl ContactFailure {
    /// `inconsistent`, `ambiguous`, `impact`, `chatter`.
    pub fn name(self) -> &'static str {
        match self {
            ContactFailure::Inconsistent => "inconsistent",
            ContactFailure::Ambiguous => "ambiguous",
            ContactFailure::Impact => "impact",
            ContactFailure::Chatter => "chatter",
        }
    }
}

/// A contact problem without a unique consistent answer, with the state it arose in.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactError {
    /// What failed.
    pub kind: ContactFailure,
    /// Time \[s\].
    pub t: f64,
    /// The toe whose event led to the failure (or the first toe at the ground).
    pub toe: Option<usize>,
    /// The state.
    pub q: VecQ,
    /// The rates.
    pub qd: VecQ,
    /// The modes before the failed selection.
    pub modes: [Mode; NTOE],
    /// The consistent candidates (distinct motions) of an ambiguity.
    pub candidates: Vec<[Mode; NTOE]>,
    /// What happened, in words.
    pub message: String,
}

impl std::fmt::Display for ContactError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "contact {} at t = {:.9} s", self.kind.name(), self.t)?;
        if let Some(toe) = self.toe {
            write!(f, " (toe {})", TOE_NAMES[toe])?;
        }
        write!(f, ": {}", self.message)
    }
}

/// An error of a run with friction contact: one of the core's, or a contact problem.
#[derive(Debug, Clone, PartialEq)]
pub enum FrictionError {
    /// A core error (bad input, singular rows, divergence).
    Core(Error),
    /// A contact problem without a unique consistent answer.
    Contact(Box<ContactError>),
}

impl From<Error> for FrictionError {
    fn from(e: Error) -> Self {
        FrictionError::Core(e)
    }
}

impl std::fmt::Display for FrictionError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FrictionError::Core(e) => write!(f, "{e}"),
            FrictionError::Contact(c) => write!(f, "{c}"),
        }
    }
}

impl std::error::Error for FrictionError {}

/// Result of the friction contact functions.
pub type FResult<T> = std::result::Result<T, FrictionError>;

/// The modes of all toes and the ground points `x` of the sticking ones.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactState {
    /// Mode per toe (FL, FR, BL, BR); toes outside the [`Contact`] are always free.
    pub modes: [Mode; NTOE],
    /// Ground point `x` \[m\] of each sticking toe (0 otherwise).
    pub points: [f64; NTOE],
}

impl ContactState {
    /// Every toe free.
    pub fn free() -> Self {
        ContactState {
            modes: [Mode::Free; NTOE],
            points: [0.0; NTOE],
        }
    }
}

/// One evaluation of the dynamics under a contact state.
#[derive(Debug, Clone, Copy)]
pub struct ContactEval {
    /// Accelerations.
    pub qdd: VecQ,
    /// The joint torques of the evaluation (those applied: clipped to the motors'
    /// envelopes in a run with motors).
    pub u: VecU,
    /// The joint torques asked for before the motors' envelopes clipped them (= `u`
    /// without motors).
    pub u_demand: VecU,
    /// The joints whose torque the envelopes clipped (bit k: `u[k]`).
    pub saturated: u8,
    /// Multipliers of the rows of the base constraint set (first `nb`).
    pub base: VecQ,
    /// Number of base rows.
    pub nb: usize,
    /// Ground force (lambda_x, lambda_y) on each toe \[N\].
    pub force: [V2; NTOE],
    /// Toe positions, velocities and accelerations.
    pub toe: [V2; NTOE],
    /// Toe velocities.
    pub v_toe: [V2; NTOE],
    /// Toe accelerations.
    pub a_toe: [V2; NTOE],
    /// Power of the joint torques and of all constraint forces \[W\].
    pub power: f64,
    /// Kinetic energy \[J\].
    pub kinetic: f64,
    /// Kinetic plus potential energy \[J\].
    pub energy: f64,
}

/// The rows of one contact state (base rows first, then the toes in order).
#[derive(Clone, Copy)]
struct System {
    n: usize,
    /// Rows held, `A`.
    a: MatQ,
    /// Force directions, `W` (= `A` except on slip rows).
    w: MatQ,
    err: VecQ,
    err_rate: VecQ,
    acc: VecQ,
    /// First row of each toe's rows.
    row: [Option<usize>; NTOE],
}

/// Evaluations of one run: its model, base constraints, contact and scratch space.
pub struct Solver<'a> {
    model: &'a Model,
    /// The base rows (owned: a run with joint stops adds and removes the stops' locks).
    base: ConstraintSet,
    contact: &'a Contact,
    /// Baumgarte frequency \[rad/s\].
    w: f64,
    kin: Kinematics,
    /// M (unfactored) and its `L^T D L` factor.
    mass: MatQ,
    ldl: MatQ,
    rows: ConstraintRows,
    force_tol: f64,
    acc_tol: f64,
    /// A generalised torque on the spine row (a toe-force law's spine servo) added to every
    /// evaluation \[N m\].
    pub spine: f64,
}

#[allow(clippy::too_many_arguments)] // the fields of the error
fn contact_error(
    kind: ContactFailure,
    t: f64,
    toe: Option<usize>,
    q: &VecQ,
    qd: &VecQ,
    modes: [Mode; NTOE],
    candidates: Vec<[Mode; NTOE]>,
    message: String,
) -> FrictionError {
    FrictionError::Contact(Box::new(ContactError {
        kind,
        t,
        toe,
        q: *q,
        qd: *qd,
        modes,
        candidates,
        message,
    }))
}

/// A toe may be held by the base rows or be in the friction contact, not both.
fn check_toes(base: &ConstraintSet, contact: &Contact) -> Result<()> {
    for t in 0..NTOE {
        if contact.toes[t] && base.toe_row(t).is_some() {
            return Err(Error::arg(
                "constraints",
                format!(
                    "toe {} is both held by a ToeContact and in the friction contact; give it to one of them",
                    TOE_NAMES[t]
                ),
            ));
        }
    }
    Ok(())
}

fn describe(modes: &[Mode; NTOE], contact: &Contact) -> String {
    let parts: Vec<String> = (0..NTOE)
        .filter(|&k| contact.toes[k])
        .map(|k| format!("{} {}", TOE_NAMES[k], modes[k].name()))
        .collect();
    parts.join(", ")
}

/// Solve `S x = b` for the leading `n x n` block of `s` (LU with partial pivoting on the
/// padded 12 x 12 matrix); None if a pivot is below `1e-12` of the block's largest entry.
fn solve_small(s: &MatQ, n: usize, b: &VecQ) -> Option<VecQ> {
    let mut p = MatQ::identity();
    let mut scale: f64 = 0.0;
    for i in 0..n {
        for j in 0..n {
            p[(i, j)] = s[(i, j)];
            scale = scale.max(s[(i, j)].abs());
        }
    }
    if n == 0 {
        return Some(VecQ::zeros());
    }
    let lu = p.lu();
    let u = lu.u();
    for i in 0..n {
        if !(u[(i, i)].abs() > 1e-12 * scale) {
            return None;
        }
    }
    let mut rhs = VecQ::zeros();
    rhs.rows_mut(0, n).copy_from(&b.rows(0, n));
    let x = lu.solve(&rhs)?;
    if x.iter().any(|v| !v.is_finite()) {
        return None;
    }
    Some(x)
}

impl<'a> Solver<'a> {
    /// A solver for `model` with the base rows `base` (locks, paths, other held toes) and
    /// the contact `contact`; `w` is the Baumgarte frequency.
    pub fn new(
        model: &'a Model,
        base: &ConstraintSet,
        contact: &'a Contact,
        w: f64,
    ) -> Result<Self> {
        check_toes(base, contact)?;
        let weight = model.total_mass() * model.params.g.abs().max(1.0);
        Ok(Solver {
            model,
            base: base.clone(),
            contact,
            w,
            kin: Kinematics::default(),
            mass: MatQ::zeros(),
            ldl: MatQ::zeros(),
            rows: ConstraintRows::default(),
            force_tol: FORCE_TOLERANCE * weight,
            acc_tol: ACCELERATION_TOLERANCE * model.params.g.abs().max(1.0),
            spine: 0.0,
        })
    }

    /// The base rows.
    pub fn base(&self) -> &ConstraintSet {
        &self.base
    }

    /// Replace the base rows (a joint stop's lock added or removed).
    pub fn set_base(&mut self, base: ConstraintSet) -> Result<()> {
        check_toes(&base, self.contact)?;
        self.base = base;
        Ok(())
    }

    /// Kinematics (positions, velocities, `Jdot qd`), bias, M and its factor, base rows.
    fn prepare(&mut self, t: f64, q: &VecQ, qd: &VecQ) -> Result<VecQ> {
        if q.iter().chain(qd.iter()).any(|v| !(v.abs() <= MAX_STATE)) {
            return Err(crate::integrator::out_of_range(t, q, qd));
        }
        self.kin.update_positions(self.model, q);
        self.kin.update_velocities(self.model, qd);
        let h = bias_from_kinematics(self.model, &mut self.kin, q[3]);
        mass_matrix_into(self.model, &self.kin, &mut self.mass);
        self.ldl = self.mass;
        if !factor_in_place(&mut self.ldl) {
            return Err(Error::arg(
                "q",
                "the mass matrix is not positive definite at this state (check the robot parameters)",
            ));
        }
        self.base
            .evaluate(self.model, &self.kin, t, q, qd, &mut self.rows);
        Ok(h)
    }

    /// The rows of contact state `cs` at the prepared state.
    fn system(&self, cs: &ContactState) -> Result<System> {
        let nb = self.base.n_rows();
        let mut s = System {
            n: 0,
            a: MatQ::zeros(),
            w: MatQ::zeros(),
            err: VecQ::zeros(),
            err_rate: VecQ::zeros(),
            acc: VecQ::zeros(),
            row: [None; NTOE],
        };
        for r in 0..nb {
            s.a.set_row(r, &self.rows.a.row(r));
            s.w.set_row(r, &self.rows.a.row(r));
            s.err[r] = self.rows.err[r];
            s.err_rate[r] = self.rows.err_rate[r];
            s.acc[r] = self.rows.acc[r];
        }
        let mut r = nb;
        let kin = &self.kin;
        for toe in 0..NTOE {
            if !self.contact.toes[toe] || cs.modes[toe] == Mode::Free {
                continue;
            }
            let need = if cs.modes[toe] == Mode::Stick { 2 } else { 1 };
            if r + need > NQ {
                return Err(Error::InvalidConstraint(format!(
                    "{} rows for {NQ} coordinates with toe {} {}: at most {NQ} rows",
                    r + need,
                    TOE_NAMES[toe],
                    cs.modes[toe].name()
                )));
            }
            let j = kin.toe_jacobian(self.model, toe);
            s.row[toe] = Some(r);
            if cs.modes[toe] == Mode::Stick {
                for k in 0..2 {
                    for c in 0..NQ {
                        s.a[(r + k, c)] = j[(k, c)];
                        s.w[(r + k, c)] = j[(k, c)];
                    }
                }
                s.err[r] = kin.toe[toe].x - cs.points[toe];
                s.err[r + 1] = kin.toe[toe].y;
                s.err_rate[r] = kin.v_toe[toe].x;
                s.err_rate[r + 1] = kin.v_toe[toe].y;
                s.acc[r] = -kin.a_toe[toe].x;
                s.acc[r + 1] = -kin.a_toe[toe].y;
            } else {
                let sm = cs.modes[toe].slip_sign() * self.contact.mu;
                for c in 0..NQ {
                    s.a[(r, c)] = j[(1, c)];
                    s.w[(r, c)] = j[(1, c)] - sm * j[(0, c)];
                }
                s.err[r] = kin.toe[toe].y;
                s.err_rate[r] = kin.v_toe[toe].y;
                s.acc[r] = -kin.a_toe[toe].y;
            }
            r += need;
        }
        s.n = r;
        Ok(s)
    }

    /// `X = M^-1 W^T` (columns) and `S = A X`.
    fn schur(&self, s: &System) -> (MatQ, MatQ) {
        let mut x = MatQ::zeros();
        for k in 0..s.n {
            let mut col: VecQ = s.w.row(k).transpose();
            solve_in_place(&self.ldl, &mut col);
            x.set_column(k, &col);
        }
        let sm = s.a * x;
        (x, sm)
    }

    fn singular(&self, cs: &ContactState, what: &str) -> Error {
        Error::SingularConstraints(format!(
            "the {what} of the contact modes {} with the constraint rows is singular (a stretched leg at the \
             ground, a toe held twice, or a slipping toe whose normal row has no inertia along its force)",
            describe(&cs.modes, self.contact)
        ))
    }

    /// The dynamics at `(t, q, qd)` under torques `u` and contact state `cs`.
    pub fn eval(
        &mut self,
        t: f64,
        q: &VecQ,
        qd: &VecQ,
        u: &VecU,
        cs: &ContactState,
    ) -> Result<ContactEval> {
        let h = self.prepare(t, q, qd)?;
        self.eval_prepared(q, qd, u, cs, h)
    }

    fn eval_prepared(
        &self,
        q: &VecQ,
        qd: &VecQ,
        u: &VecU,
        cs: &ContactState,
        h: VecQ,
    ) -> Result<ContactEval> {
        let s = self.system(cs)?;
        let mut tau = generalized_torque(u);
        tau[3] += self.spine;
        let mut qdd = tau - h;
        solve_in_place(&self.ldl, &mut qdd);
        let mut lam = VecQ::zeros();
        if s.n > 0 {
            let (x, sm) = self.schur(&s);
            let w = self.w;
            let mut rhs = VecQ::zeros();
            for k in 0..s.n {
                rhs[k] = s.acc[k]
                    - 2.0 * w * s.err_rate[k]
                    - w * w * s.err[k]
                    - s.a.row(k).dot(&qdd.transpose());
            }
            lam = solve_small(&sm, s.n, &rhs).ok_or_else(|| self.singular(cs, "KKT system"))?;
            for k in 0..s.n {
                qdd += x.column(k) * lam[k];
            }
        }
        let kin = &self.kin;
        let mut force = [V2::zeros(); NTOE];
        let mut a_toe = [V2::zeros(); NTOE];
        for toe in 0..NTOE {
            let j = kin.toe_jacobian(self.model, toe);
            a_toe[toe] = j * qdd + kin.a_toe[toe];
            if let Some(r) = s.row[toe] {
                force[toe] = if cs.modes[toe] == Mode::Stick {
                    V2::new(lam[r], lam[r + 1])
                } else {
                    V2::new(
                        -cs.modes[toe].slip_sign() * self.contact.mu * lam[r],
                        lam[r],
                    )
                };
            }
        }
        let mut power = 0.0;
        for k in 0..NU {
            power += u[k] * qd[4 + k];
        }
        power += self.spine * qd[3];
        for k in 0..s.n {
            power += lam[k] * s.w.row(k).dot(&qd.transpose());
        }
        power -= crate::energy::damper_dissipation(self.model, qd[3]);
        let e = energy_terms(self.model, kin, q[3]);
        let nb = self.base.n_rows();
        let mut base = VecQ::zeros();
        base.rows_mut(0, nb).copy_from(&lam.rows(0, nb));
        Ok(ContactEval {
            qdd,
            u: *u,
            u_demand: *u,
            saturated: 0,
            base,
            nb,
            force,
            toe: kin.toe,
            v_toe: kin.v_toe,
            a_toe,
            power,
            kinetic: e.kinetic(),
            energy: e.kinetic() + e.potential(),
        })
    }

    /// Project `(q, qd)` onto the rows of `cs` (one Gauss-Newton step in the M^-1 metric
    /// for the positions, the M-orthogonal projection for the rates, as
    /// [`crate::forward_dynamics::project_into`]).
    pub fn project(
        &mut self,
        t: f64,
        q: &mut VecQ,
        qd: &mut VecQ,
        cs: &ContactState,
    ) -> Result<()> {
        self.prepare(t, q, qd)?;
        let mut s = self.system(cs)?;
        if s.n == 0 {
            return Ok(());
        }
        s.w = s.a; // the projection is geometric: along M^-1 A^T
        let (x, sm) = self.schur(&s);
        let dq = solve_small(&sm, s.n, &s.err).ok_or_else(|| self.singular(cs, "projection"))?;
        let dv =
            solve_small(&sm, s.n, &s.err_rate).ok_or_else(|| self.singular(cs, "projection"))?;
        for k in 0..s.n {
            *q -= x.column(k) * dq[k];
            *qd -= x.column(k) * dv[k];
        }
        Ok(())
    }

    /// The largest position and rate error of the rows of `cs` at `(t, q, qd)`.
    fn row_errors(&mut self, t: f64, q: &VecQ, qd: &VecQ, cs: &ContactState) -> Result<(f64, f64)> {
        self.prepare(t, q, qd)?;
        let s = self.system(cs)?;
        let e = (0..s.n).fold(0.0f64, |m, k| m.max(s.err[k].abs()));
        let r = (0..s.n).fold(0.0f64, |m, k| m.max(s.err_rate[k].abs()));
        Ok((e, r))
    }

    /// The toes at the ground at `(q, qd)` (prepared): in a contact mode, or free with
    /// height `<= y_tol` and not moving up faster than [`VELOCITY_TOLERANCE`].
    fn at_ground(&self, cs: &ContactState, y_tol: f64) -> [bool; NTOE] {
        std::array::from_fn(|k| {
            self.contact.toes[k]
                && (cs.modes[k] != Mode::Free
                    || (self.kin.toe[k].y <= y_tol && self.kin.v_toe[k].y <= VELOCITY_TOLERANCE))
        })
    }

    /// Choose the modes of the toes at the ground at `(t, q, qd)` under torques `u`:
    /// every combination of candidate modes is solved and checked against the
    /// complementarity conditions; `exclude` removes a toe's old mode (the one an event
    /// just ended). The consistent candidates are grouped by their motion (accelerations
    /// within [`SAME_MOTION`]); one group is the answer (its weakest contacts, free before
    /// slip before stick, where candidates of the group differ), none is Painleve's
    /// inconsistency, several an ambiguity.
    #[allow(clippy::too_many_arguments)]
    pub fn select(
        &mut self,
        t: f64,
        q: &VecQ,
        qd: &VecQ,
        u: &VecU,
        current: &ContactState,
        exclude: Option<(usize, Mode)>,
        y_tol: f64,
    ) -> FResult<(ContactState, ContactEval)> {
        let mut group = self.select_group(t, q, qd, u, current, exclude, y_tol)?;
        Ok(group.swap_remove(0))
    }

    /// [`Solver::select`], returning every candidate of the one consistent motion, the
    /// weakest contacts first (several where candidates coincide at a mode boundary: a
    /// run then keeps the first one that persists over the next step).
    #[allow(clippy::too_many_arguments)]
    pub fn select_group(
        &mut self,
        t: f64,
        q: &VecQ,
        qd: &VecQ,
        u: &VecU,
        current: &ContactState,
        exclude: Option<(usize, Mode)>,
        y_tol: f64,
    ) -> FResult<Vec<(ContactState, ContactEval)>> {
        let h = self.prepare(t, q, qd)?;
        let ground = self.at_ground(current, y_tol);
        let mut options: [[Option<Mode>; 4]; NTOE] = [[None; 4]; NTOE];
        for k in 0..NTOE {
            if !ground[k] {
                options[k][0] = Some(Mode::Free);
                continue;
            }
            let vt = self.kin.v_toe[k].x;
            let mut n = 0;
            for m in [
                Mode::Free,
                Mode::Stick,
                Mode::SlipForward,
                Mode::SlipBackward,
            ] {
                if exclude == Some((k, m)) {
                    continue;
                }
                let ok = match m {
                    Mode::Free => true,
                    Mode::Stick => vt.abs() <= VELOCITY_TOLERANCE,
                    Mode::SlipForward => vt >= -VELOCITY_TOLERANCE,
                    Mode::SlipBackward => vt <= VELOCITY_TOLERANCE,
                };
                if ok {
                    options[k][n] = Some(m);
                    n += 1;
                }
            }
        }
        let counts: [usize; NTOE] =
            std::array::from_fn(|k| options[k].iter().filter(|m| m.is_some()).count());
        let total: usize = counts.iter().product();
        let mut groups: Vec<Vec<(ContactState, ContactEval, u32)>> = Vec::new();
        let mut reasons: Vec<String> = Vec::new();
        let mut last_error: Option<Error> = None;
        for idx in 0..total {
            let mut rest = idx;
            let mut cs = ContactState::free();
            for k in 0..NTOE {
                let m = options[k][rest % counts[k].max(1)].unwrap_or(Mode::Free);
                rest /= counts[k].max(1);
                cs.modes[k] = m;
                cs.points[k] = if m == Mode::Stick {
                    if current.modes[k] == Mode::Stick {
                        current.points[k]
                    } else {
                        self.kin.toe[k].x
                    }
                } else {
                    0.0
                };
            }
            let ev = match self.eval_prepared(q, qd, u, &cs, h) {
                Ok(ev) => ev,
                Err(e) => {
                    reasons.push(format!("[{}] singular", describe(&cs.modes, self.contact)));
                    last_error = Some(e);
                    continue;
                }
            };
            if let Some(why) = self.inconsistency(&cs, &ev, &ground) {
                reasons.push(format!("[{}] {why}", describe(&cs.modes, self.contact)));
                continue;
            }
            let rank: u32 = (0..NTOE)
                .filter(|&k| ground[k])
                .map(|k| cs.modes[k].rank())
                .sum();
            let scale = 1.0 + ev.qdd.amax();
            match groups.iter_mut().find(|g| {
                (g[0].1.qdd - ev.qdd).amax() <= SAME_MOTION * scale.max(1.0 + g[0].1.qdd.amax())
            }) {
                Some(g) => g.push((cs, ev, rank)),
                None => groups.push(vec![(cs, ev, rank)]),
            }
        }
        let toe = exclude
            .map(|e| e.0)
            .or_else(|| (0..NTOE).find(|&k| ground[k]));
        match groups.len() {
            1 => {
                let mut g = groups.pop().expect("one group");
                g.sort_by_key(|m| m.2);
                Ok(g.into_iter().map(|(cs, ev, _)| (cs, ev)).collect())
            }
            0 => {
                if reasons.iter().all(|r| r.ends_with("singular")) {
                    if let Some(e) = last_error {
                        return Err(e.into());
                    }
                }
                Err(contact_error(
                    ContactFailure::Inconsistent,
                    t,
                    toe,
                    q,
                    qd,
                    current.modes,
                    Vec::new(),
                    format!(
                        "no combination of contact modes is consistent (Painleve's paradox: with mu = {} the \
                         ground can neither hold, nor slide, nor release the toes here); candidates: {}",
                        self.contact.mu,
                        reasons.join("; ")
                    ),
                ))
            }
            _ => {
                let cands: Vec<[Mode; NTOE]> = groups.iter().map(|g| g[0].0.modes).collect();
                let list: Vec<String> = cands
                    .iter()
                    .map(|m| format!("[{}]", describe(m, self.contact)))
                    .collect();
                Err(contact_error(
                    ContactFailure::Ambiguous,
                    t,
                    toe,
                    q,
                    qd,
                    current.modes,
                    cands,
                    format!(
                        "{} combinations of contact modes are consistent and give different motions (Painleve's \
                         paradox: the rigid contact model with mu = {} does not decide): {}",
                        groups.len(),
                        self.contact.mu,
                        list.join(", ")
                    ),
                ))
            }
        }
    }

    /// Why the candidate `cs` violates the complementarity conditions at the toes at the
    /// ground (None if it does not).
    fn inconsistency(
        &self,
        cs: &ContactState,
        ev: &ContactEval,
        ground: &[bool; NTOE],
    ) -> Option<String> {
        let (ft, at) = (self.force_tol, self.acc_tol);
        let mu = self.contact.mu;
        for k in 0..NTOE {
            if !ground[k] {
                continue;
            }
            let f = ev.force[k];
            let a = ev.a_toe[k];
            let name = TOE_NAMES[k];
            match cs.modes[k] {
                Mode::Free => {
                    if a.y < -at {
                        return Some(format!("{name} free would sink (a_n = {:.3e} m/s^2)", a.y));
                    }
                }
                Mode::Stick => {
                    if f.y < -ft {
                        return Some(format!("{name} stick pulls (lambda_n = {:.4e} N)", f.y));
                    }
                    if f.x.abs() > mu * f.y + ft {
                        return Some(format!(
                            "{name} stick outside the cone (|lambda_t| = {:.4e} > mu lambda_n = {:.4e} N)",
                            f.x.abs(),
                            mu * f.y
                        ));
                    }
                }
                Mode::SlipForward | Mode::SlipBackward => {
                    if f.y < -ft {
                        return Some(format!(
                            "{name} {} pulls (lambda_n = {:.4e} N)",
                            cs.modes[k].name(),
                            f.y
                        ));
                    }
                    let s = cs.modes[k].slip_sign();
                    if ev.v_toe[k].x.abs() <= VELOCITY_TOLERANCE && s * a.x < -at {
                        return Some(format!(
                            "{name} {} would accelerate against its direction (a_t = {:.3e} m/s^2)",
                            cs.modes[k].name(),
                            a.x
                        ));
                    }
                }
            }
        }
        None
    }

    /// The frictional plastic impact at `(t, q, qd)` (docs/contact.md): the toes at the
    /// ground (a contact mode, or free at height `<= y_tol`) receive impulses `P` that
    /// end their normal approach, with the locks and paths of the base set taking theirs.
    ///
    /// The impact is a process in the impulse (Darboux-Keller, ended at the end of
    /// compression: plastic). Along a segment the toes' modes are fixed and the impulse
    /// grows along a straight line `tau P*`, `tau` in \[0, 1\], `P*` the impulse that ends
    /// the segment's targets (`v_n = 0` of the stick and slide toes, `v_t = 0` of the
    /// stick toes); the velocities change linearly in `tau`. Per toe the candidates are:
    /// stick (`P_n >= 0`, `|P_t| <= mu P_n`), slide `s` (`P_t = -s mu P_n`, `P_n >= 0`, `s` the
    /// sliding direction at the segment's start) and free (no impulse, `v_n >= 0` after).
    /// A combination is consistent when these hold and no sliding toe's tangential velocity
    /// reaches zero before `tau = 1`; then the impact ends. If none is, the combination
    /// whose sliding toe stops first (`v_t = 0` at `tau_1 < 1`) is followed to `tau_1` and
    /// the modes are chosen anew there (stick, or sliding the other way). Friction then
    /// always opposes the sliding, and the normal impulses act while the toes approach:
    /// the kinetic energy never grows (a gain beyond round-off would be an error). For
    /// one toe this is the exact Darboux-Keller impact; for several toes arriving together
    /// their normal approaches end together along each segment.
    ///
    /// Returns `(qd+, modes of the impact's last segment, impulses per toe, kinetic energy
    /// lost)`.
    pub fn impact(
        &mut self,
        t: f64,
        q: &VecQ,
        qd: &VecQ,
        current: &ContactState,
        y_tol: f64,
    ) -> FResult<(VecQ, ContactState, [V2; NTOE], f64)> {
        let (qd_plus, cs, imp, _, loss) = self.impact_rows(t, q, qd, current, y_tol, 0.0)?;
        Ok((qd_plus, cs, imp, loss))
    }

    /// [`Solver::impact`], also returning the impulses of the base rows (a joint stop's
    /// lock among them: its angular impulse), with `rate_scale` \[m/s, rad/s\] a further
    /// scale of the approach (the rate into a stop) for the velocity tolerances.
    ///
    /// Returns `(qd+, modes of the last segment, impulses per toe, base-row impulses,
    /// kinetic energy lost)`.
    #[allow(clippy::type_complexity)]
    pub fn impact_rows(
        &mut self,
        t: f64,
        q: &VecQ,
        qd: &VecQ,
        current: &ContactState,
        y_tol: f64,
        rate_scale: f64,
    ) -> FResult<(VecQ, ContactState, [V2; NTOE], VecQ, f64)> {
        self.prepare(t, q, qd)?;
        let nb = self.base.n_rows();
        let ground: [bool; NTOE] = std::array::from_fn(|k| {
            self.contact.toes[k] && (current.modes[k] != Mode::Free || self.kin.toe[k].y <= y_tol)
        });
        let t_minus = energy_terms(self.model, &self.kin, q[3]).kinetic();
        let toe = (0..NTOE).find(|&k| ground[k] && current.modes[k] == Mode::Free);
        let jac: [crate::kinematics::Jac2; NTOE] =
            std::array::from_fn(|k| self.kin.toe_jacobian(self.model, k));
        // velocities and impulses are compared relative to the approach: a grazing
        // impact's are tiny
        let approach = (0..NTOE)
            .filter(|&k| ground[k])
            .fold(0.0f64, |m, k| m.max((jac[k] * qd).amax()))
            .max(rate_scale);
        let vtol = IMPACT_VELOCITY_TOLERANCE * approach + 1e-15;
        let p_tol = IMPACT_VELOCITY_TOLERANCE * self.model.total_mass() * approach + 1e-15;
        let mut qd_s = *qd;
        let mut total = [V2::zeros(); NTOE];
        let mut total_base = VecQ::zeros();
        let mut last = ContactState::free();
        for _segment in 0..MAX_IMPACT_SEGMENTS {
            let v_s: [V2; NTOE] = std::array::from_fn(|k| jac[k] * qd_s);
            let mut options: [[Option<Mode>; 4]; NTOE] = [[None; 4]; NTOE];
            for k in 0..NTOE {
                if !ground[k] {
                    options[k][0] = Some(Mode::Free);
                    continue;
                }
                let vt = v_s[k].x;
                let mut n = 0;
                for m in [
                    Mode::Stick,
                    Mode::SlipForward,
                    Mode::SlipBackward,
                    Mode::Free,
                ] {
                    let ok = match m {
                        Mode::SlipForward => vt >= -vtol,
                        Mode::SlipBackward => vt <= vtol,
                        _ => true,
                    };
                    if ok {
                        options[k][n] = Some(m);
                        n += 1;
                    }
                }
            }
            let counts: [usize; NTOE] =
                std::array::from_fn(|k| options[k].iter().filter(|m| m.is_some()).count());
            let n_comb: usize = counts.iter().product();
            // (state, qd at the segment's end, impulses of the segment, base-row impulses, rank)
            let mut complete: Vec<(ContactState, VecQ, [V2; NTOE], VecQ, u32)> = Vec::new();
            // (state, qd at tau_1, impulses up to tau_1, base-row impulses, tau_1)
            let mut partial: Vec<(ContactState, VecQ, [V2; NTOE], VecQ, f64)> = Vec::new();
            let mut reasons: Vec<String> = Vec::new();
            for idx in 0..n_comb {
                let mut rest = idx;
                let mut cs = ContactState::free();
                for k in 0..NTOE {
                    let m = options[k][rest % counts[k].max(1)].unwrap_or(Mode::Free);
                    rest /= counts[k].max(1);
                    cs.modes[k] = m;
                    cs.points[k] = if m == Mode::Stick {
                        self.kin.toe[k].x
                    } else {
                        0.0
                    };
                }
                let label = describe(&cs.modes, self.contact);
                let Ok(sys) = self.system(&cs) else { continue };
                let (x, sm) = self.schur(&sys);
                // the rows' rates at the segment's start (the base rows' stay as they are)
                let mut rhs = VecQ::zeros();
                for r in 0..sys.n {
                    rhs[r] = -(sys.a.row(r) * qd_s)[0];
                    if r < nb {
                        rhs[r] =
                            -(sys.a.row(r) * qd_s)[0] + (sys.a.row(r) * qd)[0] - sys.err_rate[r];
                    }
                }
                let Some(p) = solve_small(&sm, sys.n, &rhs) else {
                    reasons.push(format!("[{label}] singular"));
                    continue;
                };
                let mut qd_end = qd_s;
                for r in 0..sys.n {
                    qd_end += x.column(r) * p[r];
                }
                let mut imp = [V2::zeros(); NTOE];
                let mut imp_base = VecQ::zeros();
                imp_base.rows_mut(0, nb).copy_from(&p.rows(0, nb));
                for k in 0..NTOE {
                    if let Some(r) = sys.row[k] {
                        imp[k] = if cs.modes[k] == Mode::Stick {
                            V2::new(p[r], p[r + 1])
                        } else {
                            V2::new(-cs.modes[k].slip_sign() * self.contact.mu * p[r], p[r])
                        };
                    }
                }
                let v_end: [V2; NTOE] = std::array::from_fn(|k| jac[k] * qd_end);
                let mut why = None;
                let mut tau1: f64 = 1.0;
                for k in (0..NTOE).filter(|&k| ground[k]) {
                    let (pi, ve, vs) = (imp[k], v_end[k], v_s[k]);
                    let name = TOE_NAMES[k];
                    match cs.modes[k] {
                        Mode::Free => {
                            if ve.y < -vtol {
                                why = Some(format!(
                                    "{name} free would sink (v_n = {:.3e} m/s)",
                                    ve.y
                                ));
                            }
                        }
                        Mode::Stick => {
                            if pi.y < -p_tol || pi.x.abs() > self.contact.mu * pi.y + p_tol {
                                why = Some(format!(
                                    "{name} stick impulse ({:.4e}, {:.4e}) N s outside the cone",
                                    pi.x, pi.y
                                ));
                            }
                        }
                        m => {
                            let sg = m.slip_sign();
                            if pi.y < -p_tol {
                                why = Some(format!("{name} {} pulls", m.name()));
                            } else if sg * ve.x < -vtol {
                                if sg * vs.x > vtol {
                                    // the sliding stops within the segment, at tau_1
                                    tau1 = tau1.min(vs.x / (vs.x - ve.x));
                                } else {
                                    why = Some(format!(
                                        "{name} {} would slide the other way (v_t {:.3e} -> {:.3e} m/s)",
                                        m.name(),
                                        vs.x,
                                        ve.x
                                    ));
                                }
                            }
                        }
                    }
                    if why.is_some() {
                        break;
                    }
                }
                if let Some(w) = why {
                    reasons.push(format!("[{label}] {w}"));
                    continue;
                }
                if tau1 < 1.0 {
                    let qd_mid = qd_s + (qd_end - qd_s) * tau1;
                    let imp_mid: [V2; NTOE] = std::array::from_fn(|k| imp[k] * tau1);
                    partial.push((cs, qd_mid, imp_mid, imp_base * tau1, tau1));
                    continue;
                }
                let rank: u32 = (0..NTOE)
                    .filter(|&k| ground[k])
                    .map(|k| 2 - cs.modes[k].rank())
                    .sum();
                let scale = 1.0 + qd_end.amax();
                match complete
                    .iter_mut()
                    .find(|g| (g.1 - qd_end).amax() <= SAME_MOTION * scale)
                {
                    Some(g) => {
                        if rank < g.4 {
                            *g = (cs, qd_end, imp, imp_base, rank);
                        }
                    }
                    None => complete.push((cs, qd_end, imp, imp_base, rank)),
                }
            }
            if complete.len() == 1 {
                let (cs, qd_end, imp, imp_base, _) = complete.pop().expect("one");
                for k in 0..NTOE {
                    total[k] += imp[k];
                }
                total_base += imp_base;
                qd_s = qd_end;
                self.kin.update_velocities(self.model, &qd_s);
                let t_plus = energy_terms(self.model, &self.kin, q[3]).kinetic();
                let loss = t_minus - t_plus;
                if loss < -1e-9 * t_minus.max(1e-3) {
                    return Err(contact_error(
                        ContactFailure::Impact,
                        t,
                        toe,
                        q,
                        qd,
                        current.modes,
                        vec![cs.modes],
                        format!(
                            "the frictional impact would gain {:.3e} J of kinetic energy",
                            -loss
                        ),
                    ));
                }
                return Ok((qd_s, cs, total, total_base, loss));
            }
            if complete.len() > 1 {
                let cands: Vec<[Mode; NTOE]> = complete.iter().map(|g| g.0.modes).collect();
                let list: Vec<String> = cands
                    .iter()
                    .map(|m| format!("[{}]", describe(m, self.contact)))
                    .collect();
                return Err(contact_error(
                    ContactFailure::Ambiguous,
                    t,
                    toe,
                    q,
                    qd,
                    current.modes,
                    cands,
                    format!(
                        "{} frictional impacts are consistent and differ: {}",
                        complete.len(),
                        list.join(", ")
                    ),
                ));
            }
            // no combination ends the impact: follow the one whose sliding stops first
            partial.sort_by(|a, b| a.4.total_cmp(&b.4));
            let distinct = partial
                .iter()
                .filter(|c| (c.1 - partial[0].1).amax() > SAME_MOTION * (1.0 + c.1.amax()))
                .count();
            if partial.is_empty() || distinct > 0 {
                let message = if partial.is_empty() {
                    format!(
                        "no consistent frictional plastic impact with mu = {}: {}",
                        self.contact.mu,
                        reasons.join("; ")
                    )
                } else {
                    format!(
                        "{} segments of the frictional impact are consistent and differ",
                        partial.len()
                    )
                };
                let cands = partial.iter().map(|c| c.0.modes).collect();
                let kind = if partial.is_empty() {
                    ContactFailure::Impact
                } else {
                    ContactFailure::Ambiguous
                };
                return Err(contact_error(
                    kind,
                    t,
                    toe,
                    q,
                    qd,
                    current.modes,
                    cands,
                    message,
                ));
            }
            let (cs, qd_mid, imp_mid, imp_base, _) = partial.swap_remove(0);
            for k in 0..NTOE {
                total[k] += imp_mid[k];
            }
            total_base += imp_base;
            qd_s = qd_mid;
            last = cs;
        }
        Err(contact_error(
            ContactFailure::Impact,
            t,
            toe,
            q,
            qd,
            current.modes,
            vec![last.modes],
            format!(
                "the frictional impact did not end in {MAX_IMPACT_SEGMENTS} segments of sliding and sticking"
            ),
        ))
    }
}

/// Tolerance of the impact's velocity tests, relative to the fastest approach of a toe.
pub const IMPACT_VELOCITY_TOLERANCE: f64 = 1e-9;

/// Most segments (a sliding toe that stops, then sticks or slides the other way) of one
/// frictional impact.
pub const MAX_IMPACT_SEGMENTS: usize = 16;

/// Kind of a mode change of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ContactEventKind {
    /// The start of the run (the first mode selection).
    Start,
    /// A free toe reached the ground (a frictional impact followed).
    Touchdown,
    /// A toe's normal force reached zero.
    Liftoff,
    /// A sticking toe's force reached the friction cone.
    Slip,
    /// A slipping toe's sliding velocity reached zero.
    Stop,
    /// A free joint reached an end of its range (a plastic impact onto the stop
    /// followed; the joint is then held there).
    JointStop,
    /// The torque of a joint held at a stop reached zero: the stop would pull, the
    /// joint is free again.
    JointRelease,
}

impl ContactEventKind {
    /// `start`, `touchdown`, `liftoff`, `slip`, `stop`, `joint_stop`, `joint_release`.
    pub fn name(self) -> &'static str {
        match self {
            ContactEventKind::Start => "start",
            ContactEventKind::Touchdown => "touchdown",
            ContactEventKind::Liftoff => "liftoff",
            ContactEventKind::Slip => "slip",
            ContactEventKind::Stop => "stop",
            ContactEventKind::JointStop => "joint_stop",
            ContactEventKind::JointRelease => "joint_release",
        }
    }
}

/// One mode change of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactEvent {
    /// Time \[s\].
    pub t: f64,
    /// What happened.
    pub kind: ContactEventKind,
    /// The toe (None for the start).
    pub toe: Option<usize>,
    /// Modes before.
    pub before: [Mode; NTOE],
    /// Modes after.
    pub after: [Mode; NTOE],
    /// Kinetic energy the impact of a touch-down dissipated \[J\] (0 otherwise).
    pub impact_loss: f64,
    /// Impulses of the impact per toe \[N s\] (zero otherwise).
    pub impulses: [V2; NTOE],
    /// The joint of a joint stop or release: coordinate index 3..12.
    pub joint: Option<usize>,
    /// The end of its range.
    pub end: Option<StopEnd>,
    /// The joint's rate just before a joint stop's impact \[rad/s\] (0 otherwise).
    pub rate_before: f64,
    /// The stop's angular impulse on the joint in a joint stop's impact \[N m s\] (0
    /// otherwise).
    pub stop_impulse: f64,
}

/// The record of a run with friction contact, one row per recorded state (a state at a
/// mode change appears twice: the end of the old phase and the start of the new one): the
/// states, torques and saturation as a phase of the core's integrator records them, the
/// multipliers those of the base rows (`multipliers`, `n x rows`), the event the end at
/// `t_end` (the mode changes are in `ext.events`), no per-stage torques; what friction
/// adds is [`FrictionRecord`].
pub type FrictionTrajectory = Trajectory<FrictionRecord>;

/// What a run with friction contact records besides the states ([`FrictionTrajectory`]).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FrictionRecord {
    /// `n x 4 x 2` ground force per toe \[N\].
    pub forces: Vec<f64>,
    /// `n x 4` mode codes ([`Mode::code`]).
    pub modes: Vec<u8>,
    /// The mode changes, in time order.
    pub events: Vec<ContactEvent>,
    /// `n x 9` torque of each joint's stop \[N m\] (the multiplier of its lock while
    /// held, 0 while free), with joint ranges; empty otherwise.
    pub stop_torque: Vec<f64>,
}

/// Watched functions: three per toe, then the two ends of each joint's range, then the
/// stop torque of each joint held at a stop.
const NW: usize = 3 * NTOE + 3 * NJ;

/// First index of the stop functions (joint j: `STOPS + 2 j` lower, `+ 1` upper end).
const STOPS: usize = 3 * NTOE;

/// First index of the release functions (joint j: `RELEASES + j`).
const RELEASES: usize = 3 * NTOE + 2 * NJ;

/// Depth \[m\] a free toe that has not yet risen above [`TOUCHDOWN_CLEARANCE`] (one that
/// just left the ground) must sink before its touch-down fires: round-off-level heights of
/// a toe at the ground do not make impacts.
pub const GRAZING_DEPTH: f64 = 1e-10;

/// The watched functions: per toe (a free toe) its height, (a sticking toe) `lambda_n`,
/// `mu lambda_n + lambda_t`, `mu lambda_n - lambda_t`, (a slipping toe) `lambda_n`, `s v_t`;
/// per joint (free, with a range) `q_j - lo_j` and `hi_j - q_j`, (held at a stop) the
/// stop's torque `mu_j` at the lower end, `-mu_j` at the upper end (as the core's
/// integrator watches them, [`crate::joint_limits`]).
fn watch_values(
    cs: &ContactState,
    ev: &ContactEval,
    contact: &Contact,
    armed: &[bool; NTOE],
    q: &VecQ,
    stops: &[StopWatch; NJ],
) -> [f64; NW] {
    let mut v = [f64::NAN; NW];
    for k in 0..NTOE {
        if !contact.toes[k] {
            continue;
        }
        let f = ev.force[k];
        match cs.modes[k] {
            Mode::Free => v[3 * k] = ev.toe[k].y + if armed[k] { 0.0 } else { GRAZING_DEPTH },
            Mode::Stick => {
                v[3 * k] = f.y;
                v[3 * k + 1] = contact.mu * f.y + f.x;
                v[3 * k + 2] = contact.mu * f.y - f.x;
            }
            m => {
                v[3 * k] = f.y;
                v[3 * k + 1] = m.slip_sign() * ev.v_toe[k].x;
            }
        }
    }
    for j in 0..NJ {
        match stops[j] {
            StopWatch::None => {}
            StopWatch::Free { lo, hi } => {
                v[STOPS + 2 * j] = q[3 + j] - lo;
                v[STOPS + 2 * j + 1] = hi - q[3 + j];
            }
            StopWatch::Held { end, row } => {
                let mu = ev.base[row];
                v[RELEASES + j] = if end == StopEnd::Lo { mu } else { -mu };
            }
        }
    }
    v
}

/// Index of the watched function that crossed from > 0 to <= 0 first (linear estimate).
fn fired(prev: &[f64; NW], now: &[f64; NW]) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for k in 0..NW {
        if prev[k] > 0.0 && now[k] <= 0.0 {
            let frac = prev[k] / (prev[k] - now[k]);
            if best.map_or(true, |(_, f)| frac < f) {
                best = Some((k, frac));
            }
        }
    }
    best.map(|(k, _)| k)
}

/// A phase's start values: those at or below zero (accepted by the mode selection
/// within its tolerance) raised to the smallest positive number, so that a further
/// decrease fires.
fn arm(v: &mut [f64; NW]) {
    for x in v.iter_mut() {
        if *x <= 0.0 {
            *x = f64::MIN_POSITIVE;
        }
    }
}

/// The joint stops of a run: the ranges (and motors) applied, the joints held at a stop
/// (in the order they reached it) and the watch of each joint.
struct Stops {
    /// Ranges and motors; `held` names the joints held now.
    lim: SimLimits,
    /// The caller's base rows (the stops' locks come after them).
    user: ConstraintSet,
    /// The joints (0..NJ) held at a stop, in the order they reached it.
    order: Vec<usize>,
    /// How each joint is watched.
    watch: [StopWatch; NJ],
}

impl Stops {
    fn new(lim: &SimLimits, user: &ConstraintSet) -> Result<Self> {
        if let Some(j) = lim.held.iter().position(|h| h.is_some()) {
            return Err(Error::arg(
                "held",
                format!(
                    "{} is held at a stop: a run with friction contact holds and releases its stops itself; \
                     start with every joint inside its range (or at an end, moving inwards)",
                    crate::model::COORDINATE_NAMES[3 + j]
                ),
            ));
        }
        let watch = lim.watches(user)?;
        Ok(Stops {
            lim: lim.clone(),
            user: user.clone(),
            order: Vec::new(),
            watch,
        })
    }

    /// The base rows: the caller's, then a lock at the end of each held joint.
    fn set(&self) -> Result<ConstraintSet> {
        let mut items = self.user.items().to_vec();
        for &j in &self.order {
            let [lo, hi] = self.lim.ranges.expect("held joints have ranges")[j];
            let angle = if self.lim.held[j] == Some(StopEnd::Lo) {
                lo
            } else {
                hi
            };
            items.push(Constraint::Lock { dof: 3 + j, angle });
        }
        ConstraintSet::new(items)
    }

    /// Hold joint `j` at `end` (or release it: `None`); the new base rows.
    fn change(&mut self, j: usize, end: Option<StopEnd>) -> Result<ConstraintSet> {
        self.lim.held[j] = end;
        self.order.retain(|&k| k != j);
        if end.is_some() {
            self.order.push(j);
        }
        let set = self.set()?;
        self.watch = self.lim.watches(&set)?;
        Ok(set)
    }

    /// The torque of each joint's stop in `ev` \[N m\] (0 for a free joint).
    fn torques(&self, ev: &ContactEval) -> [f64; NJ] {
        std::array::from_fn(|j| match self.watch[j] {
            StopWatch::Held { row, .. } => ev.base[row],
            _ => 0.0,
        })
    }

    /// A stop event due at once at a phase's start (`vals` its watched values): a held
    /// joint whose stop already pulls releases; a free joint at an end moving out of its
    /// range (faster than [`VELOCITY_TOLERANCE`]) stops. A free joint beyond an end by
    /// more than [`STOP_TOLERANCE`] is an error.
    fn due(&self, t: f64, q: &VecQ, qd: &VecQ, vals: &[f64; NW]) -> Result<Option<usize>> {
        for j in 0..NJ {
            match self.watch[j] {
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
                                    "{} = {} rad is outside its range [{lo}, {hi}] at t = {t} s (beyond {bound} by \
                                     {:.3e} rad); start inside the range",
                                    crate::model::COORDINATE_NAMES[3 + j],
                                    q[3 + j],
                                    -g
                                ),
                            ));
                        }
                        let out = if e == 0 { -qd[3 + j] } else { qd[3 + j] };
                        if g <= 0.0 && out > VELOCITY_TOLERANCE {
                            return Ok(Some(STOPS + 2 * j + e));
                        }
                    }
                }
            }
        }
        Ok(None)
    }
}

struct Run<'a> {
    solver: Solver<'a>,
    torques: &'a Torques,
    /// Scratch space of a toe-force law.
    ws: crate::forward_dynamics::Workspace,
    /// A toe-force law's model of the stance (every contact toe held, then the base
    /// rows), its toe points moved to the toes at every evaluation.
    law_set: Option<ConstraintSet>,
    stops: Stops,
    /// Torques asked for at the latest evaluation, the joints the envelopes clipped
    /// there, and at any evaluation since the last accepted step (bits).
    u_demand: VecU,
    sat_bits: u8,
    sat_step: u8,
    project: bool,
    tol: f64,
}

impl Run<'_> {
    /// The law's set for the solver's base rows: the contact toes (held where they will
    /// be moved to), then the base rows.
    fn rebuild_law_set(&mut self) -> Result<()> {
        if !matches!(self.torques, Torques::ToeForce(_)) {
            return Ok(());
        }
        let mut items: Vec<Constraint> = Vec::with_capacity(NQ);
        for k in 0..NTOE {
            if self.solver.contact.toes[k] {
                items.push(Constraint::Toe {
                    toe: k,
                    point: V2::zeros(),
                });
            }
        }
        items.extend(self.solver.base.items().iter().cloned());
        self.law_set = Some(ConstraintSet::new(items)?);
        Ok(())
    }

    /// Hold joint `j` at `end` (or release it: `None`): the solver's base rows and the
    /// law's set follow.
    fn change_stop(&mut self, j: usize, end: Option<StopEnd>) -> Result<()> {
        let set = self.stops.change(j, end)?;
        self.solver.set_base(set)?;
        self.rebuild_law_set()
    }

    /// The joint torques at `(t, q, qd)` (and the spine servo's torque, set on the solver):
    /// a function of time, or a toe-force law evaluated as if every contact toe were held
    /// where it is (the law's own model of the stance); clipped to the motors' envelopes
    /// at the joint speeds of `qd` in a run with motors.
    fn controls(&mut self, t: f64, q: &VecQ, qd: &VecQ) -> Result<VecU> {
        self.solver.spine = 0.0;
        let mut u = match self.torques {
            Torques::ToeForce(law) => {
                let model = self.solver.model;
                let kin = Kinematics::at(model, q);
                let set = self
                    .law_set
                    .as_mut()
                    .expect("a toe-force law's set is built with the run");
                for k in 0..NTOE {
                    if self.solver.contact.toes[k] {
                        set.move_toe(k, kin.toe[k])?;
                    }
                }
                let (u, spine, _) =
                    law.evaluate_driven(model, set, t, q, qd, self.solver.w, &mut self.ws)?;
                self.solver.spine = spine;
                u
            }
            other => other.at(t),
        };
        self.u_demand = u;
        self.sat_bits = self.stops.lim.saturate(&mut u, qd);
        self.sat_step |= self.sat_bits;
        Ok(u)
    }

    fn eval(&mut self, t: f64, q: &VecQ, qd: &VecQ, cs: &ContactState) -> Result<ContactEval> {
        let u = self.controls(t, q, qd)?;
        let mut ev = self.solver.eval(t, q, qd, &u, cs)?;
        ev.u_demand = self.u_demand;
        ev.saturated = self.sat_bits;
        Ok(ev)
    }

    /// The watched functions at `(q, ev)` (the toes' and the joints').
    fn watch(
        &self,
        cs: &ContactState,
        ev: &ContactEval,
        armed: &[bool; NTOE],
        q: &VecQ,
    ) -> [f64; NW] {
        watch_values(cs, ev, self.solver.contact, armed, q, &self.stops.watch)
    }

    /// One RK4 step of size `h` from `(t, q, qd)` with derivative `a0`, projected.
    fn step(
        &mut self,
        t: f64,
        q: &VecQ,
        qd: &VecQ,
        a0: &VecQ,
        h: f64,
        cs: &ContactState,
    ) -> Result<(VecQ, VecQ, ContactEval)> {
        let (k1q, k1v) = (*qd, *a0);
        let (q2, v2) = (q + k1q * (h / 2.0), qd + k1v * (h / 2.0));
        let k2v = self.eval(t + h / 2.0, &q2, &v2, cs)?.qdd;
        let (q3, v3) = (q + v2 * (h / 2.0), qd + k2v * (h / 2.0));
        let k3v = self.eval(t + h / 2.0, &q3, &v3, cs)?.qdd;
        let (q4, v4) = (q + v3 * h, qd + k3v * h);
        let k4v = self.eval(t + h, &q4, &v4, cs)?.qdd;
        let mut qn = q + (k1q + v2 * 2.0 + v3 * 2.0 + v4) * (h / 6.0);
        let mut vn = qd + (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (h / 6.0);
        if qn.iter().chain(vn.iter()).any(|v| !(v.abs() <= MAX_STATE)) {
            return Err(crate::integrator::out_of_range(t + h, &qn, &vn));
        }
        if self.project {
            let mut k = 0;
            loop {
                self.solver.project(t + h, &mut qn, &mut vn, cs)?;
                k += 1;
                let (e, r) = self.solver.row_errors(t + h, &qn, &vn, cs)?;
                if e <= self.tol && r <= self.tol {
                    break;
                }
                if k >= MAX_PROJECTIONS {
                    return Err(Error::Unstable {
                        t: t + h,
                        message: format!(
                            "the projection onto the contact rows did not converge in {MAX_PROJECTIONS} iterations \
                             (errors {e:.3e}, {r:.3e}); the contacts cannot be held, or dt is too large"
                        ),
                    });
                }
            }
        }
        let ev = self.eval(t + h, &qn, &vn, cs)?;
        Ok((qn, vn, ev))
    }
}

/// Energy balance `E(t) - E(t0) - W(t)` of one phase (as the core's integrator books it).
struct Book {
    e0: f64,
    k0: f64,
    work: f64,
    abs_work: f64,
    scale: f64,
    p_prev: f64,
    tol: f64,
}

impl Book {
    fn new(ev: &ContactEval, tol: f64) -> Self {
        Book {
            e0: ev.energy,
            k0: ev.kinetic,
            work: 0.0,
            abs_work: 0.0,
            scale: ev.kinetic + 1e-3,
            p_prev: ev.power,
            tol,
        }
    }

    fn step(&mut self, t: f64, h: f64, ev: &ContactEval) -> Result<()> {
        self.work += 0.5 * h * (self.p_prev + ev.power);
        self.abs_work += 0.5 * h * (self.p_prev.abs() + ev.power.abs());
        self.p_prev = ev.power;
        let de = ev.energy - self.e0;
        let dv = de - (ev.kinetic - self.k0);
        self.scale = self.scale.max(ev.kinetic + self.abs_work + dv.abs() + 1e-3);
        let res = de - self.work;
        if !(res.abs() <= self.tol * self.scale) {
            return Err(Error::Unstable {
                t,
                message: format!(
                    "simulation diverged: the energy changed by {de:.4e} J but the torques and contact forces did \
                     {:.4e} J of work (off by {res:.3e} J, more than {:.1e} of the scale {:.3e} J); use a smaller dt",
                    self.work, self.tol, self.scale
                ),
            });
        }
        Ok(())
    }
}

struct Recorder {
    tr: FrictionTrajectory,
    stops: bool,
    motors: bool,
}

impl Recorder {
    fn push(
        &mut self,
        t: f64,
        q: &VecQ,
        qd: &VecQ,
        cs: &ContactState,
        ev: &ContactEval,
        stops: &Stops,
    ) {
        let tr = &mut self.tr;
        tr.push_state(
            t,
            q,
            qd,
            &ev.qdd,
            &ev.u,
            &ev.base.as_slice()[..tr.rows],
            self.motors.then_some((&ev.u_demand, ev.saturated)),
        );
        let ext = &mut tr.ext;
        for k in 0..NTOE {
            ext.forces.push(ev.force[k].x);
            ext.forces.push(ev.force[k].y);
            ext.modes.push(cs.modes[k].code());
        }
        if self.stops {
            ext.stop_torque.extend_from_slice(&stops.torques(ev));
        }
    }

    /// Book the saturation of an accepted step of size `h` (a joint clipped at any
    /// evaluation since the last accepted step counts the whole step, as the core's
    /// integrator books it).
    fn book_saturation(&mut self, run: &mut Run<'_>, h: f64) {
        if self.motors {
            self.tr.book_saturation(run.sat_step, h);
        }
        run.sat_step = run.sat_bits;
    }
}

fn validate(opts: &SimOptions) -> Result<()> {
    for (name, v) in [("t0", opts.t0), ("t_end", opts.t_end), ("dt", opts.dt)] {
        if !v.is_finite() {
            return Err(Error::arg(name, format!("must be finite, got {v}")));
        }
    }
    if !(opts.dt > 0.0) {
        return Err(Error::arg("dt", format!("must be > 0, got {}", opts.dt)));
    }
    if !(opts.t_end > opts.t0) {
        return Err(Error::arg(
            "t_end",
            format!("must be greater than t0 = {}, got {}", opts.t0, opts.t_end),
        ));
    }
    if (opts.t_end - opts.t0) / opts.dt > 1e8 {
        return Err(Error::arg("dt", "more than 1e8 steps; use a larger dt"));
    }
    if opts.record_every == 0 {
        return Err(Error::arg("record_every", "must be >= 1"));
    }
    if let Some(w) = opts.stabilization {
        if !(w.is_finite() && w >= 0.0) {
            return Err(Error::arg(
                "stabilization",
                format!("must be finite and >= 0, got {w}"),
            ));
        }
    }
    for (name, v) in [
        ("constraint_tolerance", opts.constraint_tolerance),
        ("energy_tolerance", opts.energy_tolerance),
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

/// Simulate from `(q0, qd0)` at `opts.t0` to `opts.t_end` with the toes of `contact` in
/// unilateral Coulomb contact with the ground `y = 0` and the rows of `base` (locks,
/// paths, toes held bilaterally) held throughout; torques a function of time (`Zero`,
/// `Constant`, `Table`) or a toe-force law. The step is `opts.dt` shrunk to end on
/// `t_end`; `opts.project`, `stabilization`, `record_every`, `constraint_tolerance` and
/// `energy_tolerance` as in [`crate::integrator::simulate`] (the energy is booked per
/// phase, between mode changes); the touch-down and lift-off options of `opts` are not
/// read (every contact event is watched). At most `max_events` mode changes.
///
/// At the start, a contact toe above the ground by more than the constraint tolerance is
/// free; one at the ground moving down goes through the frictional impact first; the
/// modes of the toes at the ground are then selected ([`Solver::select`]).
#[allow(clippy::too_many_arguments)]
pub fn simulate_friction(
    model: &Model,
    base: &ConstraintSet,
    contact: &Contact,
    q0: &VecQ,
    qd0: &VecQ,
    torques: &Torques,
    opts: &SimOptions,
    max_events: usize,
) -> FResult<FrictionTrajectory> {
    simulate_friction_limited(
        model,
        base,
        contact,
        q0,
        qd0,
        torques,
        opts,
        max_events,
        &SimLimits::default(),
    )
}

/// [`simulate_friction`] with the joint ranges of `limits` as unilateral stops and the
/// torques clipped to its motors' envelopes (docs/contact.md, "Joint stops and motors in
/// a friction run"; [`crate::joint_limits`]).
///
/// A free joint reaching an end of its range is an event (located like the contact
/// events): the plastic impact onto the stop follows, the frictional impact of
/// [`Solver::impact_rows`] with a lock at the end among the base rows (the joint's rate
/// becomes zero, the toes at the ground take their impulses in their friction cones,
/// kinetic energy is lost, never gained), and the joint is held by that lock while its
/// multiplier (the stop's torque) pushes: `>= 0` at the lower end, `<= 0` at the upper
/// end. When it would pull (a root of it) the joint is released and free again. The
/// modes of the toes are selected anew after both, and the run goes on with a new grid of
/// whole steps (of at most `opts.dt`) from the event to `t_end`, as the next phase of the
/// limits run (`flexspine.limits_sim.simulate_with_stops`) does. The locks come after the rows of
/// `base`; the record keeps the multipliers of `base`'s rows and the stops' torques
/// apart. Every evaluation clips the joint torques (a toe-force law's included) to the
/// envelopes at its joint speeds. `limits.held` must be empty (the run holds its stops
/// itself). Limits that apply nothing give [`simulate_friction`]'s bits; a run with
/// ranges no joint reaches and torques inside the envelopes does too.
#[allow(clippy::too_many_arguments)]
pub fn simulate_friction_limited(
    model: &Model,
    base: &ConstraintSet,
    contact: &Contact,
    q0: &VecQ,
    qd0: &VecQ,
    torques: &Torques,
    opts: &SimOptions,
    max_events: usize,
    limits: &SimLimits,
) -> FResult<FrictionTrajectory> {
    validate(opts)?;
    Contact::new(contact.toes, contact.mu)?;
    check_finite("q0", q0.as_slice())?;
    check_finite("qd0", qd0.as_slice())?;
    if !matches!(
        torques,
        Torques::Zero | Torques::Constant(_) | Torques::Table { .. } | Torques::ToeForce(_)
    ) {
        return Err(Error::arg(
            "torques",
            "a run with friction contact takes torques that are a function of time (none, a constant, a time \
             table) or a toe-force law",
        )
        .into());
    }
    let stops = Stops::new(limits, base)?;
    let (with_stops, with_motors) = (limits.ranges.is_some(), limits.motors.is_some());
    let span = opts.t_end - opts.t0;
    let mut n_steps = (span / opts.dt - 1e-9).ceil().max(1.0) as usize;
    let mut h = span / n_steps as f64;
    let w = opts
        .stabilization
        .unwrap_or_else(|| SimOptions::default_stabilization(h, opts.project));
    let tol = opts.constraint_tolerance;
    let y_tol = tol.min(1e-6);
    let cap = n_steps / opts.record_every + 2;
    let extra = if with_stops { NJ } else { 0 } + if with_motors { NU + 1 } else { 0 };
    let bytes = cap as f64 * (1 + 3 * NQ + NU + 3 * NTOE + base.n_rows() + extra) as f64 * 8.0;
    crate::integrator::check_state_budget(cap, bytes)?;
    let what = "simulation record";
    let ext = FrictionRecord {
        forces: try_vec(cap * 2 * NTOE, what)?,
        modes: try_vec(cap * NTOE, what)?,
        events: Vec::new(),
        stop_torque: try_vec(if with_stops { cap * NJ } else { 0 }, what)?,
    };
    let mut rec = Recorder {
        tr: Trajectory::with_capacity(cap, base.n_rows(), with_motors, h, opts.t_end, ext)?,
        stops: with_stops,
        motors: with_motors,
    };
    let mut run = Run {
        solver: Solver::new(model, base, contact, w)?,
        torques,
        ws: crate::forward_dynamics::Workspace::default(),
        law_set: None,
        stops,
        u_demand: VecU::zeros(),
        sat_bits: 0,
        sat_step: 0,
        project: opts.project,
        tol,
    };
    run.rebuild_law_set()?;
    let (mut q, mut qd) = (*q0, *qd0);
    let mut t = opts.t0;
    // start: toes below the ground are an error; toes at the ground moving down impact
    let kin = Kinematics::at_velocity(model, &q, &qd);
    for k in 0..NTOE {
        if contact.toes[k] && kin.toe[k].y < -tol {
            return Err(Error::arg(
                "q0",
                format!(
                    "toe {} starts {:.3e} m below the ground (more than the constraint tolerance {tol:.1e})",
                    TOE_NAMES[k], -kin.toe[k].y
                ),
            )
            .into());
        }
    }
    base.check_state(model, t, &q, Some(&qd), tol, ("q0", "qd0"))?;
    let mut cs = ContactState::free();
    let mut start = ContactEvent {
        t,
        kind: ContactEventKind::Start,
        toe: None,
        before: cs.modes,
        after: cs.modes,
        impact_loss: 0.0,
        impulses: [V2::zeros(); NTOE],
        joint: None,
        end: None,
        rate_before: 0.0,
        stop_impulse: 0.0,
    };
    if (0..NTOE).any(|k| {
        contact.toes[k] && kin.toe[k].y <= y_tol.max(tol) && kin.v_toe[k].y < -VELOCITY_TOLERANCE
    }) {
        let (qp, _, imp, loss) = run.solver.impact(t, &q, &qd, &cs, y_tol.max(tol))?;
        qd = qp;
        start.impact_loss = loss;
        start.impulses = imp;
    }
    let u0 = run.controls(t, &q, &qd)?;
    let group = run
        .solver
        .select_group(t, &q, &qd, &u0, &cs, None, y_tol.max(tol))?;
    let mut armed = [false; NTOE];
    cs = persistent(&mut run, t, &q, &qd, group, LOOK_AHEAD * h, &armed)?;
    if opts.project && cs.modes.iter().any(|&m| m != Mode::Free) {
        run.solver.project(t, &mut q, &mut qd, &cs)?;
    }
    let mut ev = run.eval(t, &q, &qd, &cs)?;
    start.after = cs.modes;
    rec.tr.ext.events.push(start);
    rec.push(t, &q, &qd, &cs, &ev, &run.stops);
    run.sat_step = run.sat_bits;
    let mut book = Book::new(&ev, opts.energy_tolerance);
    let rise = |armed: &mut [bool; NTOE], cs: &ContactState, ev: &ContactEval| {
        for k in 0..NTOE {
            armed[k] = cs.modes[k] == Mode::Free && (armed[k] || ev.toe[k].y > TOUCHDOWN_CLEARANCE);
        }
    };
    rise(&mut armed, &cs, &ev);
    let mut vals = run.watch(&cs, &ev, &armed, &q);
    let mut pending = run.stops.due(t, &q, &qd, &vals)?;
    arm(&mut vals);
    let mut k = 0usize;
    // the start of the step grid (a joint stop or release starts a new one, as a phase of
    // the limits run does)
    let mut grid0 = opts.t0;
    let mut n_events = 0usize;
    loop {
        let (idx, t_new) = match pending.take() {
            // a stop or release due at the state reached (no step)
            Some(idx) => (idx, None),
            None => {
                if k >= n_steps {
                    break;
                }
                let t_new = grid0 + (k + 1) as f64 * h;
                let (qn, vn, evn) = run.step(t, &q, &qd, &ev.qdd, t_new - t, &cs)?;
                let vals_new = run.watch(&cs, &evn, &armed, &qn);
                let Some(idx) = fired(&vals, &vals_new) else {
                    book.step(t_new, t_new - t, &evn)?;
                    rec.book_saturation(&mut run, t_new - t);
                    k += 1;
                    (t, q, qd, ev) = (t_new, qn, vn, evn);
                    rise(&mut armed, &cs, &ev);
                    vals = run.watch(&cs, &ev, &armed, &q);
                    if k % opts.record_every == 0 || k == n_steps {
                        rec.push(t, &q, &qd, &cs, &ev, &run.stops);
                    }
                    continue;
                };
                // the event: the step re-taken to its root
                let (s, qe, ve, ee) = refine(
                    &mut run,
                    &cs,
                    &armed,
                    idx,
                    t,
                    &q,
                    &qd,
                    &ev.qdd,
                    t_new - t,
                    vals[idx],
                    vals_new[idx],
                )?;
                book.step(t + s, s, &ee)?;
                rec.book_saturation(&mut run, s);
                t += s;
                (q, qd) = (qe, ve);
                rec.push(t, &q, &qd, &cs, &ee, &run.stops);
                (idx, Some(t_new))
            }
        };
        n_events += 1;
        if n_events > max_events {
            return Err(contact_error(
                ContactFailure::Chatter,
                t,
                (idx < STOPS).then_some(idx / 3),
                &q,
                &qd,
                cs.modes,
                Vec::new(),
                format!(
                    "more than max_events = {max_events} contact mode changes: the contacts chatter (a Zeno \
                     sequence of impacts or stick-slip changes, or a joint bouncing at its stop); use a smaller \
                     dt, other torques or another mu"
                ),
            ));
        }
        let mut event = ContactEvent {
            t,
            kind: ContactEventKind::Start,
            toe: None,
            before: cs.modes,
            after: cs.modes,
            impact_loss: 0.0,
            impulses: [V2::zeros(); NTOE],
            joint: None,
            end: None,
            rate_before: 0.0,
            stop_impulse: 0.0,
        };
        let exclude = if idx < STOPS {
            let toe = idx / 3;
            let slot = idx % 3;
            let old = cs.modes[toe];
            event.toe = Some(toe);
            event.kind = match (old, slot) {
                (Mode::Free, _) => ContactEventKind::Touchdown,
                (_, 0) => ContactEventKind::Liftoff,
                (Mode::Stick, _) => ContactEventKind::Slip,
                _ => ContactEventKind::Stop,
            };
            if event.kind == ContactEventKind::Touchdown {
                let (qp, _, imp, loss) = run.solver.impact(t, &q, &qd, &cs, y_tol)?;
                qd = qp;
                event.impact_loss = loss;
                event.impulses = imp;
                None
            } else {
                Some((toe, old))
            }
        } else if idx < RELEASES {
            // a free joint reached an end: the plastic impact onto the stop, then held
            let j = (idx - STOPS) / 2;
            let end = if (idx - STOPS) % 2 == 0 {
                StopEnd::Lo
            } else {
                StopEnd::Hi
            };
            event.kind = ContactEventKind::JointStop;
            event.joint = Some(3 + j);
            event.end = Some(end);
            event.rate_before = qd[3 + j];
            run.change_stop(j, Some(end))?;
            let (qp, _, imp, pb, loss) =
                run.solver
                    .impact_rows(t, &q, &qd, &cs, y_tol, qd[3 + j].abs())?;
            qd = qp;
            event.impact_loss = loss;
            event.impulses = imp;
            if let StopWatch::Held { row, .. } = run.stops.watch[j] {
                event.stop_impulse = pb[row];
            }
            None
        } else {
            // the stop of a held joint would pull: the joint is free again
            let j = idx - RELEASES;
            if let StopWatch::Held { end, .. } = run.stops.watch[j] {
                event.end = Some(end);
            }
            event.kind = ContactEventKind::JointRelease;
            event.joint = Some(3 + j);
            run.change_stop(j, None)?;
            None
        };
        // after an impact, a toe it sent up off the ground is free
        let current = if matches!(
            event.kind,
            ContactEventKind::Touchdown | ContactEventKind::JointStop
        ) {
            left_ground(model, contact, &q, &qd, &cs)
        } else {
            cs
        };
        let u = run.controls(t, &q, &qd)?;
        let group = run
            .solver
            .select_group(t, &q, &qd, &u, &current, exclude, y_tol)?;
        cs = persistent(&mut run, t, &q, &qd, group, LOOK_AHEAD * h, &armed)?;
        if opts.project {
            run.solver.project(t, &mut q, &mut qd, &cs)?;
        }
        ev = run.eval(t, &q, &qd, &cs)?;
        run.sat_step = run.sat_bits;
        event.after = cs.modes;
        rec.tr.ext.events.push(event);
        rec.push(t, &q, &qd, &cs, &ev, &run.stops);
        book = Book::new(&ev, opts.energy_tolerance);
        rise(&mut armed, &cs, &ev);
        vals = run.watch(&cs, &ev, &armed, &q);
        pending = run.stops.due(t, &q, &qd, &vals)?;
        arm(&mut vals);
        if idx >= STOPS {
            // after a joint stop or release the run goes on as the next phase of the limits
            // run: a new grid of whole steps from the event to t_end
            let rest = opts.t_end - t;
            if rest <= 1e-12 * opts.t_end.abs().max(1.0) {
                break;
            }
            grid0 = t;
            k = 0;
            n_steps = (rest / opts.dt - 1e-9).ceil().max(1.0) as usize;
            h = rest / n_steps as f64;
        } else if t_new.is_some_and(|t_new| t_new - t <= 1e-9 * h) {
            // the event sat on the step's end: the step is done
            k += 1;
        }
    }
    Ok(rec.tr)
}

/// `cs` with the toes that move up off the ground at `(q, qd)` (faster than
/// [`VELOCITY_TOLERANCE`]: an impact sent them up) free.
fn left_ground(
    model: &Model,
    contact: &Contact,
    q: &VecQ,
    qd: &VecQ,
    cs: &ContactState,
) -> ContactState {
    let kin = Kinematics::at_velocity(model, q, qd);
    let mut out = *cs;
    for k in 0..NTOE {
        if contact.toes[k] && out.modes[k] != Mode::Free && kin.v_toe[k].y > VELOCITY_TOLERANCE {
            out.modes[k] = Mode::Free;
            out.points[k] = 0.0;
        }
    }
    out
}

/// Speed \[m/s\] into the ground above which a free toe at the ground counts as sinking
/// at the end of the trial step that decides between candidates of one motion (far above the round-off of a rate,
/// far below the `a tau^2` of a toe pushed into the ground over the trial step).
pub const SINKING_SPEED: f64 = 1e-12;

/// Length of the trial step that decides between candidates of one motion, relative to
/// the run's step: short, so that a mode that holds only for a moment after the boundary
/// (a force ratio that starts above mu and falls below it within the step) is seen.
pub const LOOK_AHEAD: f64 = 1e-3;

/// Of the candidates of one motion (a mode boundary, where they coincide), the first
/// (weakest contacts first) that persists over a trial step of size `h`: none of its
/// watched functions crosses zero. If none persists, the one whose first crossing comes
/// latest.
fn persistent(
    run: &mut Run<'_>,
    t: f64,
    q: &VecQ,
    qd: &VecQ,
    group: Vec<(ContactState, ContactEval)>,
    h: f64,
    armed: &[bool; NTOE],
) -> Result<ContactState> {
    if group.len() == 1 {
        return Ok(group[0].0);
    }
    let mut best: Option<(ContactState, f64)> = None;
    for (cs, ev) in &group {
        let mut v0 = run.watch(cs, ev, armed, q);
        arm(&mut v0);
        let (mut qp, mut vp) = (*q, *qd);
        if run.project {
            run.solver.project(t, &mut qp, &mut vp, cs)?;
        }
        let e0 = run.eval(t, &qp, &vp, cs)?;
        let frac = match run.step(t, &qp, &vp, &e0.qdd, h, cs) {
            Ok((q1, _, e1)) => {
                let v1 = run.watch(cs, &e1, armed, &q1);
                // a free toe at the ground persists only if it does not start to move down
                let sinks = (0..NTOE).any(|k| {
                    run.solver.contact.toes[k]
                        && cs.modes[k] == Mode::Free
                        && !armed[k]
                        && e1.toe[k].y < TOUCHDOWN_CLEARANCE
                        && e1.v_toe[k].y < -SINKING_SPEED
                });
                match fired(&v0, &v1) {
                    None if !sinks => return Ok(*cs),
                    None => 0.0,
                    Some(k) => v0[k] / (v0[k] - v1[k]),
                }
            }
            Err(_) => -1.0,
        };
        if best.map_or(true, |b| frac > b.1) {
            best = Some((*cs, frac));
        }
    }
    Ok(best.expect("a non-empty group").0)
}

/// The step size `s` in (0, h] at which watched function `idx` reaches zero
/// ([`crate::integrator::illinois_step`], each trial one projected RK4 step).
#[allow(clippy::too_many_arguments)]
fn refine(
    run: &mut Run<'_>,
    cs: &ContactState,
    armed: &[bool; NTOE],
    idx: usize,
    t: f64,
    q: &VecQ,
    qd: &VecQ,
    a0: &VecQ,
    h: f64,
    f_lo: f64,
    f_hi: f64,
) -> Result<(f64, VecQ, VecQ, ContactEval)> {
    let (s, (qn, vn, ev)) = crate::integrator::illinois_step(h, f_lo, f_hi, |s| {
        let (qn, vn, ev) = run.step(t, q, qd, a0, s, cs)?;
        let f = run.watch(cs, &ev, armed, &qn)[idx];
        Ok((f, (qn, vn, ev)))
    })?;
    Ok((s, qn, vn, ev))
}
