//! Toe-force control (docs/model.md sections 8 and 9): the stance-leg torques that give a
//! held pair of toes a desired ground force, and the whole-robot CoM law that sets that
//! force.
//!
//! # Stance and given torques
//!
//! The law acts on a stance pair of toes (default BL, BR: the take-off; FL, FR for a front
//! stance; any two distinct toes), named explicitly ([`ToeForceLaw::with_stance`]) or
//! taken from the constraint set ([`Stance::Held`]: the set must hold exactly two toes).
//! Each stance toe `i` has its own two leg columns, its hip and knee (coordinates
//! `4 + 2 i`, `5 + 2 i`); they must be free (no lock or prescribed path of the set on
//! them), else the law is an error naming the argument `stance`.
//!
//! The other joints are given torques ([`SwingLaw`], optional): for every servoed
//! coordinate `j` (a leg joint of a non-stance leg, or the spine `phi_S`)
//!
//! ```text
//! tau_j = u_ff,j(t) + k_p,j (theta_j(t) - q_j) + k_d,j (theta_j'(t) - qd_j)
//! ```
//!
//! with `theta_j` a target path ([`JointPath`]: a constant, a harmonic or a cubic Hermite
//! table, e.g. a smooth path to a touch-down angle) and `u_ff` an optional time-based
//! feed-forward of the eight joint torques (zero in the stance columns). They are
//! evaluated inside the law at every evaluation, at the evaluated `(t, q, qd)`. The legs'
//! part is `B u_g`; a spine servo's torque `tau_S` has no column in `B` and acts on row 3
//! as `e_3 tau_S` (an actuator beside the spring; a damper is `k_p = 0`, target 0). The
//! given generalised force is `tau_g = B u_g + e_3 tau_S` (0 without a swing law).
//!
//! # The stance torques
//!
//! With the stance toes held and the other rows of the set given (locks, prescribed
//! joints), the KKT multipliers of [`crate::forward_dynamics`](mod@crate::forward_dynamics)
//! are affine in the stance torques `u_s` (the four stance-leg columns, `B_s` their
//! columns of `B`):
//!
//! ```text
//! mu(u_s) = S^-1 (gamma - A M^-1 (tau_g + B_s u_s - h)) = mu(0) - S^-1 A M^-1 B_s u_s
//! ```
//!
//! Torques of locked joints would only move the lock multipliers (the take-off's front
//! legs: their torques are 0). The four toe-force rows of `mu` give a 4 x 4 system
//!
//! ```text
//! D u_s = mu_toe(0) - lambda_des,      D = [S^-1 A M^-1 B_s]_(toe rows)
//! ```
//!
//! (regular while each stance toe has its own two free leg columns and no stance knee is
//! straight). One factorisation of M and of S serves the whole evaluation: `qdd` follows
//! as `qdd(0) + M^-1 B_s u_s + M^-1 A^T (mu - mu(0))`, `qdd(0) = M^-1 (tau_g - h)`. The
//! law's torques are `u = u_g + u_s` (`u_s` in the stance columns) and `tau_S`.
//!
//! # The desired force
//!
//! The desired total force on the two toes, split equally between them, is
//!
//! ```text
//! lambda_des(t) = lambda(t) + m (k_p (r_G,ref(t) - r_G) + k_d (v_G,ref(t) - v_G))
//! ```
//!
//! with `lambda(t)` the planned whole-robot force (a trigonometric series, [`ForceSeries`]),
//! `m` the planned robot's mass and the reference CoM motion the exact solution of
//! `m r_G'' = lambda - m g` ([`ComReference`]). With zero gains on the planned robot this
//! is the consistent plan itself: the toe force equals `lambda(t)` at every evaluation.
//! Without a swing law, with the back pair, this is the take-off's law of section 8
//! unchanged (the same arithmetic).

use nalgebra::{Matrix4, Vector4};

use crate::bias::bias_from_kinematics;
use crate::constraints::{Constraint, ConstraintSet, JointPath};
use crate::error::{check_finite, Error, Result};
use crate::forward_dynamics::{
    generalized_torque, schur, ConstrainedAcceleration, VecU, Workspace,
};
use crate::integrator::Torques;
use crate::kinematics::{VecQ, V2};
use crate::linalg::{factor_in_place, solve_in_place};
use crate::mass_matrix::mass_matrix_into;
use crate::model::{Model, COORDINATE_NAMES, NQ, NTOE, NU, TOE_NAMES};

/// The default stance pair: the back toes BL, BR (the take-off of section 8).
const BACK_TOES: [usize; 2] = [2, 3];

/// A planar force as a trigonometric series without constant term,
/// `lambda(t) = sum_{n >= 1} s_n sin(n omega t) + c_n cos(n omega t)` (each coefficient a
/// 2-vector: x and y components), with its integrals from 0 in closed form.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceSeries {
    omega: f64,
    sin: Vec<V2>,
    cos: Vec<V2>,
}

impl ForceSeries {
    /// Validated series: `omega` finite and > 0, coefficients finite, at most 64 harmonics.
    pub fn new(omega: f64, sin: Vec<V2>, cos: Vec<V2>) -> Result<Self> {
        if !(omega.is_finite() && omega > 0.0) {
            return Err(Error::arg(
                "omega",
                format!("must be finite and > 0 rad/s, got {omega}"),
            ));
        }
        if sin.len() > 64 || cos.len() > 64 {
            return Err(Error::arg("force series", "at most 64 harmonics"));
        }
        for (name, c) in [("sine coefficients", &sin), ("cosine coefficients", &cos)] {
            for (k, v) in c.iter().enumerate() {
                check_finite(&format!("{name} (harmonic {})", k + 1), v.as_slice())?;
            }
        }
        Ok(ForceSeries { omega, sin, cos })
    }

    /// The fundamental angular frequency \[rad/s\].
    pub fn omega(&self) -> f64 {
        self.omega
    }

    /// The sine coefficients `s_n` (harmonic `n = 1, 2, ...`).
    pub fn sin(&self) -> &[V2] {
        &self.sin
    }

    /// The cosine coefficients `c_n`.
    pub fn cos(&self) -> &[V2] {
        &self.cos
    }

    /// `(lambda(t), int_0^t lambda, int_0^t int_0^s lambda)`.
    pub fn eval(&self, t: f64) -> (V2, V2, V2) {
        let (mut f, mut f1, mut f2) = (V2::zeros(), V2::zeros(), V2::zeros());
        let n_max = self.sin.len().max(self.cos.len());
        for k in 0..n_max {
            let w = (k + 1) as f64 * self.omega;
            let (s, c) = (w * t).sin_cos();
            if let Some(a) = self.sin.get(k) {
                f += a * s;
                f1 += a * ((1.0 - c) / w);
                f2 += a * (t / w - s / (w * w));
            }
            if let Some(b) = self.cos.get(k) {
                f += b * c;
                f1 += b * (s / w);
                f2 += b * ((1.0 - c) / (w * w));
            }
        }
        (f, f1, f2)
    }
}

/// The planned whole-robot CoM: `m r_G'' = lambda(t) - m g e_y` from `(r0, v0)` at t = 0,
/// exactly (the force's integrals in closed form).
#[derive(Debug, Clone, PartialEq)]
pub struct ComReference {
    /// Planned ground force on the robot (sum over the stance toes) \[N\].
    pub force: ForceSeries,
    /// CoM at t = 0 \[m\].
    pub r0: V2,
    /// CoM velocity at t = 0 \[m/s\].
    pub v0: V2,
    /// Whole-robot mass of the plan \[kg\].
    pub mass: f64,
    /// Gravity \[m/s^2\] along -y.
    pub g: f64,
}

impl ComReference {
    /// `(lambda(t), r_G(t), v_G(t))` of the plan.
    pub fn eval(&self, t: f64) -> (V2, V2, V2) {
        let (f, f1, f2) = self.force.eval(t);
        let r = self.r0 + self.v0 * t + f2 / self.mass - V2::new(0.0, 0.5 * self.g * t * t);
        let v = self.v0 + f1 / self.mass - V2::new(0.0, self.g * t);
        (f, r, v)
    }
}

/// Which toes the law holds at the desired force.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stance {
    /// These two distinct toes (indices 0..4: FL, FR, BL, BR), kept in ascending order.
    Toes([usize; 2]),
    /// The two toes the constraint set holds (it must hold exactly two).
    Held,
}

/// A coordinate servoed toward a target path:
/// `tau = k_p (theta(t) - q) + k_d (theta'(t) - qd)` (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct JointServo {
    /// Coordinate index 3..12: the spine `phi_S` or a leg joint.
    pub dof: usize,
    /// Target path `theta(t)` (a constant is a harmonic of amplitude 0).
    pub target: JointPath,
    /// Stiffness \[N m/rad\], finite and >= 0.
    pub kp: f64,
    /// Damping \[N m s/rad\], finite and >= 0.
    pub kd: f64,
}

impl JointServo {
    /// A servo holding `dof` at the constant `angle`.
    pub fn hold(dof: usize, angle: f64, kp: f64, kd: f64) -> Self {
        JointServo {
            dof,
            target: JointPath::Harmonic {
                offset: angle,
                amplitude: 0.0,
                omega: 0.0,
                phase: 0.0,
            },
            kp,
            kd,
        }
    }
}

/// The given torques of the joints the stance does not use: PD servos toward target
/// paths plus a time-based feed-forward of the eight joint torques.
#[derive(Debug, Clone, PartialEq)]
pub struct SwingLaw {
    servos: Vec<JointServo>,
    feedforward: Torques,
    /// Coordinates (3..12) the law drives: a servo, or a feed-forward column not all zero.
    driven: [bool; NQ],
}

impl SwingLaw {
    /// Validated swing law. `servos`: each coordinate 3..12 at most once, gains finite and
    /// non-negative, harmonic targets finite; `feedforward`: [`Torques::Zero`],
    /// [`Torques::Constant`] (finite) or [`Torques::Table`] (built by [`Torques::table`]).
    /// Errors name the argument `swing`.
    pub fn new(servos: Vec<JointServo>, feedforward: Torques) -> Result<Self> {
        let mut driven = [false; NQ];
        for (k, s) in servos.iter().enumerate() {
            if !(3..NQ).contains(&s.dof) {
                return Err(Error::arg(
                    "swing",
                    format!("servo {k}: coordinate index {} out of range 3..12 (phi_S and the leg joints; the base has no actuator)", s.dof),
                ));
            }
            if driven[s.dof] {
                return Err(Error::arg(
                    "swing",
                    format!(
                        "servo {k}: coordinate {} is servoed twice",
                        COORDINATE_NAMES[s.dof]
                    ),
                ));
            }
            driven[s.dof] = true;
            for (name, v) in [("kp", s.kp), ("kd", s.kd)] {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(Error::arg(
                        "swing",
                        format!(
                            "servo {k} ({}): {name} must be finite and >= 0, got {v}",
                            COORDINATE_NAMES[s.dof]
                        ),
                    ));
                }
            }
            if let JointPath::Harmonic {
                offset,
                amplitude,
                omega,
                phase,
            } = s.target
            {
                if ![offset, amplitude, omega, phase]
                    .iter()
                    .all(|v| v.is_finite())
                {
                    return Err(Error::arg(
                        "swing",
                        format!(
                            "servo {k} ({}): the harmonic target must have finite parameters",
                            COORDINATE_NAMES[s.dof]
                        ),
                    ));
                }
            }
        }
        let mut any = [false; NU];
        match &feedforward {
            Torques::Zero => {}
            Torques::Constant(u) => {
                check_finite("swing feed-forward", u.as_slice())?;
                for j in 0..NU {
                    any[j] = u[j] != 0.0;
                }
            }
            Torques::Table { values, .. } => {
                for row in values {
                    check_finite("swing feed-forward", row)?;
                    for j in 0..NU {
                        any[j] |= row[j] != 0.0;
                    }
                }
            }
            _ => return Err(Error::arg("swing", "the feed-forward must be zero, a constant or a time table of the eight joint torques")),
        }
        for j in 0..NU {
            driven[4 + j] |= any[j];
        }
        Ok(SwingLaw {
            servos,
            feedforward,
            driven,
        })
    }

    /// The servos.
    pub fn servos(&self) -> &[JointServo] {
        &self.servos
    }

    /// The feed-forward.
    pub fn feedforward(&self) -> &Torques {
        &self.feedforward
    }

    /// True if the law gives coordinate `dof` a torque (a servo or a nonzero feed-forward).
    pub fn drives(&self, dof: usize) -> bool {
        dof < NQ && self.driven[dof]
    }

    /// `(u_g, tau_S)` at `(t, q, qd)`: the eight joint torques and the spine torque.
    pub fn torques(&self, t: f64, q: &VecQ, qd: &VecQ) -> (VecU, f64) {
        let mut u = self.feedforward.at(t);
        let mut spine = 0.0;
        for s in &self.servos {
            let (theta, rate, _) = s.target.eval(t);
            let tau = s.kp * (theta - q[s.dof]) + s.kd * (rate - qd[s.dof]);
            if s.dof == 3 {
                spine += tau;
            } else {
                u[s.dof - 4] += tau;
            }
        }
        (u, spine)
    }
}

/// The toe-force law: desired total force `lambda(t) + m (k_p e + k_d e')` on the stance
/// toes, the other joints under an optional [`SwingLaw`].
#[derive(Debug, Clone, PartialEq)]
pub struct ToeForceLaw {
    reference: ComReference,
    kp: f64,
    kd: f64,
    stance: Stance,
    swing: Option<SwingLaw>,
}

impl ToeForceLaw {
    /// Validated law on the back pair BL, BR, no swing law: mass > 0, g, r0, v0 finite;
    /// gains `kp` \[1/s^2\], `kd` \[1/s\] finite and >= 0.
    pub fn new(reference: ComReference, kp: f64, kd: f64) -> Result<Self> {
        if !(reference.mass.is_finite() && reference.mass > 0.0) {
            return Err(Error::arg(
                "mass",
                format!("must be finite and > 0 kg, got {}", reference.mass),
            ));
        }
        check_finite("g", &[reference.g])?;
        check_finite("r0", reference.r0.as_slice())?;
        check_finite("v0", reference.v0.as_slice())?;
        for (name, v) in [("kp", kp), ("kd", kd)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::arg(
                    name,
                    format!("must be finite and >= 0, got {v}"),
                ));
            }
        }
        Ok(ToeForceLaw {
            reference,
            kp,
            kd,
            stance: Stance::Toes(BACK_TOES),
            swing: None,
        })
    }

    /// The same law on another stance: two distinct toes 0..4 (any order), or
    /// [`Stance::Held`]. Errors name the argument `stance`, or `swing` when the swing law
    /// drives a stance leg.
    pub fn with_stance(mut self, stance: Stance) -> Result<Self> {
        if let Stance::Toes([a, b]) = stance {
            for t in [a, b] {
                if t >= NTOE {
                    return Err(Error::arg(
                        "stance",
                        format!("toe index {t} out of range 0..4 (FL, FR, BL, BR)"),
                    ));
                }
            }
            if a == b {
                return Err(Error::arg(
                    "stance",
                    format!(
                        "the two stance toes must differ, got {} twice",
                        TOE_NAMES[a]
                    ),
                ));
            }
            self.stance = Stance::Toes([a.min(b), a.max(b)]);
        } else {
            self.stance = stance;
        }
        self.check_swing()?;
        Ok(self)
    }

    /// The same law with given torques for the other joints (see [`SwingLaw`]).
    pub fn with_swing(mut self, swing: SwingLaw) -> Result<Self> {
        self.swing = Some(swing);
        self.check_swing()?;
        Ok(self)
    }

    fn check_swing(&self) -> Result<()> {
        if let (Stance::Toes(toes), Some(sw)) = (self.stance, &self.swing) {
            stance_legs_undriven(toes, sw)?;
        }
        Ok(())
    }

    /// The planned CoM motion the law tracks.
    pub fn reference(&self) -> &ComReference {
        &self.reference
    }

    /// The CoM gains `(k_p, k_d)` \[1/s^2, 1/s\].
    pub fn gains(&self) -> (f64, f64) {
        (self.kp, self.kd)
    }

    /// The stance the law holds.
    pub fn stance(&self) -> Stance {
        self.stance
    }

    /// The swing law, if any.
    pub fn swing(&self) -> Option<&SwingLaw> {
        self.swing.as_ref()
    }

    /// The stance toes in the set `set` and the first row of each: the explicit pair, or
    /// the two toes the set holds. Errors (argument `stance`, or `swing`) when a toe is
    /// not held, the set does not hold exactly two toes for [`Stance::Held`], a stance leg
    /// coordinate is locked or prescribed by the set, or the swing law drives it.
    pub fn stance_rows(&self, set: &ConstraintSet) -> Result<([usize; 2], [usize; 2])> {
        let toes = match self.stance {
            Stance::Toes(toes) => toes,
            Stance::Held => {
                // no heap allocation here: the law is evaluated inside the integrator's step
                let (mut held, mut n) = ([0; NTOE], 0);
                for toe in 0..NTOE {
                    if set.toe_row(toe).is_some() {
                        held[n] = toe;
                        n += 1;
                    }
                }
                if n != 2 {
                    let names: Vec<&str> = held[..n].iter().map(|&t| TOE_NAMES[t]).collect();
                    return Err(Error::arg(
                        "stance",
                        format!(
                            "taken from the constraint set, which holds {n} toe(s) ({}): hold exactly two or name the stance pair",
                            if names.is_empty() { "none".to_string() } else { names.join(", ") }
                        ),
                    ));
                }
                [held[0], held[1]]
            }
        };
        let mut rows = [0; 2];
        for (i, &toe) in toes.iter().enumerate() {
            rows[i] = set.toe_row(toe).ok_or_else(|| {
                Error::arg(
                    "stance",
                    format!(
                        "the toe-force law on the stance pair ({}, {}) needs toe {} held by the constraint set",
                        TOE_NAMES[toes[0]],
                        TOE_NAMES[toes[1]],
                        TOE_NAMES[toe]
                    ),
                )
            })?;
        }
        for c in set.items() {
            let dof = match c {
                Constraint::Lock { dof, .. } | Constraint::Path { dof, .. } => *dof,
                Constraint::Toe { .. } => continue,
            };
            if let Some(&toe) = toes.iter().find(|&&t| dof == 4 + 2 * t || dof == 5 + 2 * t) {
                return Err(Error::arg(
                    "stance",
                    format!(
                        "coordinate {} of stance toe {}'s leg is locked or prescribed by the constraint set: \
                         each stance toe needs its own two free leg columns to set its force",
                        COORDINATE_NAMES[dof],
                        TOE_NAMES[toe]
                    ),
                ));
            }
        }
        if let Some(sw) = &self.swing {
            stance_legs_undriven(toes, sw)?;
        }
        Ok((toes, rows))
    }

    /// Desired total force on the stance toes for CoM `r`, velocity `v` at time `t`.
    pub fn desired(&self, t: f64, r: V2, v: V2) -> V2 {
        let (f, r_ref, v_ref) = self.reference.eval(t);
        f + ((r_ref - r) * self.kp + (v_ref - v) * self.kd) * self.reference.mass
    }

    /// Joint torques and the constrained dynamics at `(t, q, qd)`: the KKT solution whose
    /// stance-toe multipliers equal the desired force, half on each toe, with the swing
    /// law's torques on the other joints. The spine servo's torque (if any) is applied but
    /// not returned: see [`ToeForceLaw::evaluate_driven`]. `stabilization` is the
    /// Baumgarte frequency (as in [`crate::forward_dynamics::constrained_into`]).
    #[allow(clippy::too_many_arguments)]
    pub fn evaluate(
        &self,
        model: &Model,
        set: &ConstraintSet,
        t: f64,
        q: &VecQ,
        qd: &VecQ,
        stabilization: f64,
        ws: &mut Workspace,
    ) -> Result<(VecU, ConstrainedAcceleration)> {
        self.evaluate_driven(model, set, t, q, qd, stabilization, ws)
            .map(|(u, _, acc)| (u, acc))
    }

    /// As [`ToeForceLaw::evaluate`], returning `(u, tau_S, acc)`: the eight joint torques
    /// (`u_g + u_s`), the spine servo's torque on row 3 (0 without one) and the dynamics.
    #[allow(clippy::too_many_arguments)]
    pub fn evaluate_driven(
        &self,
        model: &Model,
        set: &ConstraintSet,
        t: f64,
        q: &VecQ,
        qd: &VecQ,
        stabilization: f64,
        ws: &mut Workspace,
    ) -> Result<(VecU, f64, ConstrainedAcceleration)> {
        let (toes, [r_a, r_b]) = self.stance_rows(set)?;
        let given = self.swing.as_ref().map(|sw| sw.torques(t, q, qd));
        ws.kin.update_positions(model, q);
        ws.kin.update_velocities(model, qd);
        let h = bias_from_kinematics(model, &mut ws.kin, q[3]);
        let lambda = self.desired(t, ws.kin.com(model), ws.kin.com_velocity(model)) * 0.5;
        mass_matrix_into(model, &ws.kin, &mut ws.mass);
        if !factor_in_place(&mut ws.mass) {
            return Err(Error::arg("q", "the mass matrix is not positive definite at this state (check the robot parameters)"));
        }
        // qdd(0) = M^-1 (tau_g - h)
        let mut qdd = -h;
        if let Some((ug, spine)) = given {
            let mut tau = generalized_torque(&ug);
            tau[3] = spine;
            qdd += tau;
        }
        solve_in_place(&ws.mass, &mut qdd);
        set.evaluate(model, &ws.kin, t, q, qd, &mut ws.rows);
        let (x, cs) = schur(&ws.mass, &ws.rows)?;
        let n = ws.rows.n;
        let w = stabilization;
        let mut mu = VecQ::zeros();
        for k in 0..n {
            let gamma = ws.rows.acc[k] - 2.0 * w * ws.rows.err_rate[k] - w * w * ws.rows.err[k];
            mu[k] = gamma - ws.rows.a.row(k).dot(&qdd.transpose());
        }
        cs.solve_in_place(&mut mu);
        // stance columns (hip, knee of each stance toe): M^-1 e_j and S^-1 A M^-1 e_j
        let dofs = [
            4 + 2 * toes[0],
            5 + 2 * toes[0],
            4 + 2 * toes[1],
            5 + 2 * toes[1],
        ];
        let mut cols = [VecQ::zeros(); 4];
        let mut dmu = [VecQ::zeros(); 4];
        for j in 0..4 {
            let mut c = VecQ::zeros();
            c[dofs[j]] = 1.0;
            solve_in_place(&ws.mass, &mut c);
            let mut d = VecQ::zeros();
            for k in 0..n {
                d[k] = ws.rows.a.row(k).dot(&c.transpose());
            }
            cs.solve_in_place(&mut d);
            cols[j] = c;
            dmu[j] = d;
        }
        let sel = [r_a, r_a + 1, r_b, r_b + 1];
        let want = [lambda.x, lambda.y, lambda.x, lambda.y];
        let mut dm = Matrix4::zeros();
        let mut rhs = Vector4::zeros();
        for (i, &r) in sel.iter().enumerate() {
            for j in 0..4 {
                dm[(i, j)] = dmu[j][r];
            }
            rhs[i] = mu[r] - want[i];
        }
        let us = dm.lu().solve(&rhs).filter(|u| u.iter().all(|v| v.is_finite())).ok_or_else(|| {
            Error::SingularConstraints(format!(
                "at t = {t:.6} s the stance legs ({}, {}) cannot set the toe forces (their Jacobian is singular: a straight knee?)",
                TOE_NAMES[toes[0]],
                TOE_NAMES[toes[1]]
            ))
        })?;
        for j in 0..4 {
            for k in 0..n {
                mu[k] -= dmu[j][k] * us[j];
            }
            qdd += cols[j] * us[j];
        }
        // qdd = qdd(0) + M^-1 B_s u_s + M^-1 A^T mu(u_s)
        for k in 0..n {
            qdd += x.column(k) * mu[k];
        }
        let (mut u, spine) = given.unwrap_or((VecU::zeros(), 0.0));
        for j in 0..4 {
            u[dofs[j] - 4] = us[j];
        }
        Ok((
            u,
            spine,
            ConstrainedAcceleration {
                qdd,
                multipliers: mu,
                n,
            },
        ))
    }
}

/// Error (argument `swing`) when the swing law drives a leg coordinate of a stance toe.
fn stance_legs_undriven(toes: [usize; 2], sw: &SwingLaw) -> Result<()> {
    for toe in toes {
        for dof in [4 + 2 * toe, 5 + 2 * toe] {
            if sw.drives(dof) {
                return Err(Error::arg(
                    "swing",
                    format!(
                        "drives {}, a leg coordinate of stance toe {}: the stance legs' torques are the law's own \
                         (no servo there, feed-forward 0 in that column)",
                        COORDINATE_NAMES[dof],
                        TOE_NAMES[toe]
                    ),
                ));
            }
        }
    }
    Ok(())
}
