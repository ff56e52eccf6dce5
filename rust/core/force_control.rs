//! Toe-force control (MODEL.md section 8): the back-leg torques that give the two held
//! back toes a desired ground force, and the whole-robot CoM law that sets that force.
//!
//! With the back toes BL, BR held and the other rows of the set given (front-leg locks,
//! spine row), the KKT multipliers of [`crate::forward_dynamics`] are affine in the joint
//! torques:
//!
//! ```text
//! mu(u) = S^-1 (gamma - A M^-1 (B u - h)) = mu(0) - S^-1 A M^-1 B u
//! ```
//!
//! Only the four back-leg torques `u_b` (coordinates 8..11) are used: the front legs are
//! locked, so their torques would only move the lock multipliers (they are set to 0).
//! The four toe-force rows of `mu` then give a 4 x 4 system
//!
//! ```text
//! D u_b = mu_toe(0) - lambda_des,      D = [S^-1 A M^-1 B_b]_(toe rows)
//! ```
//!
//! (regular while each back toe has its own two leg columns, i.e. no knee is straight).
//! One factorisation of M and of S serves the whole evaluation: `qdd` follows as
//! `qdd(0) + M^-1 B_b u_b + M^-1 A^T (mu - mu(0))`.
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

use nalgebra::{Matrix4, Vector4};

use crate::bias::bias_from_kinematics;
use crate::constraints::ConstraintSet;
use crate::error::{check_finite, Error, Result};
use crate::forward_dynamics::{schur, ConstrainedAcceleration, VecU, Workspace};
use crate::kinematics::{VecQ, V2};
use crate::linalg::{factor_in_place, solve_in_place};
use crate::mass_matrix::mass_matrix_into;
use crate::model::Model;

/// The back toes whose force the law sets (BL, BR) and the first back-leg coordinate.
const BACK_TOES: [usize; 2] = [2, 3];
const FIRST_BACK_JOINT: usize = 8;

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
            return Err(Error::arg("omega", format!("must be finite and > 0 rad/s, got {omega}")));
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
    /// Planned ground force on the robot (sum over the back toes) \[N\].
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

/// The toe-force law: desired total force `lambda(t) + m (k_p e + k_d e')` on the back toes.
#[derive(Debug, Clone, PartialEq)]
pub struct ToeForceLaw {
    reference: ComReference,
    kp: f64,
    kd: f64,
}

impl ToeForceLaw {
    /// Validated law: mass > 0, g, r0, v0 finite; gains `kp` \[1/s^2\], `kd` \[1/s\] finite and >= 0.
    pub fn new(reference: ComReference, kp: f64, kd: f64) -> Result<Self> {
        if !(reference.mass.is_finite() && reference.mass > 0.0) {
            return Err(Error::arg("mass", format!("must be finite and > 0 kg, got {}", reference.mass)));
        }
        check_finite("g", &[reference.g])?;
        check_finite("r0", reference.r0.as_slice())?;
        check_finite("v0", reference.v0.as_slice())?;
        for (name, v) in [("kp", kp), ("kd", kd)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::arg(name, format!("must be finite and >= 0, got {v}")));
            }
        }
        Ok(ToeForceLaw { reference, kp, kd })
    }

    /// The planned CoM motion the law tracks.
    pub fn reference(&self) -> &ComReference {
        &self.reference
    }

    /// Desired total force on the back toes for CoM `r`, velocity `v` at time `t`.
    pub fn desired(&self, t: f64, r: V2, v: V2) -> V2 {
        let (f, r_ref, v_ref) = self.reference.eval(t);
        f + ((r_ref - r) * self.kp + (v_ref - v) * self.kd) * self.reference.mass
    }

    /// Back-leg torques and the constrained dynamics at `(t, q, qd)`: the KKT solution
    /// whose back-toe multipliers equal the desired force, half on each toe. The set must
    /// hold toes BL and BR; `stabilization` is the Baumgarte frequency (as in
    /// [`crate::forward_dynamics::constrained_into`]).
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
        let (Some(r_bl), Some(r_br)) = (set.toe_row(BACK_TOES[0]), set.toe_row(BACK_TOES[1])) else {
            return Err(Error::arg("torques", "the toe-force law needs the back toes BL and BR held"));
        };
        ws.kin.update_positions(model, q);
        ws.kin.update_velocities(model, qd);
        let h = bias_from_kinematics(model, &mut ws.kin, q[3]);
        let lambda = self.desired(t, ws.kin.com(model), ws.kin.com_velocity(model)) * 0.5;
        mass_matrix_into(model, &ws.kin, &mut ws.mass);
        if !factor_in_place(&mut ws.mass) {
            return Err(Error::arg("q", "the mass matrix is not positive definite at this state (check the robot parameters)"));
        }
        let mut qdd = -h;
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
        // columns: M^-1 e_j (effect of a unit back-leg torque on qdd) and S^-1 A M^-1 e_j
        let mut cols = [VecQ::zeros(); 4];
        let mut dmu = [VecQ::zeros(); 4];
        for j in 0..4 {
            let mut c = VecQ::zeros();
            c[FIRST_BACK_JOINT + j] = 1.0;
            solve_in_place(&ws.mass, &mut c);
            let mut d = VecQ::zeros();
            for k in 0..n {
                d[k] = ws.rows.a.row(k).dot(&c.transpose());
            }
            cs.solve_in_place(&mut d);
            cols[j] = c;
            dmu[j] = d;
        }
        let sel = [r_bl, r_bl + 1, r_br, r_br + 1];
        let want = [lambda.x, lambda.y, lambda.x, lambda.y];
        let mut dm = Matrix4::zeros();
        let mut rhs = Vector4::zeros();
        for (i, &r) in sel.iter().enumerate() {
            for j in 0..4 {
                dm[(i, j)] = dmu[j][r];
            }
            rhs[i] = mu[r] - want[i];
        }
        let ub = dm.lu().solve(&rhs).filter(|u| u.iter().all(|v| v.is_finite())).ok_or_else(|| {
            Error::SingularConstraints(format!(
                "at t = {t:.6} s the back legs cannot set the toe forces (their Jacobian is singular: a straight knee?)"
            ))
        })?;
        for j in 0..4 {
            for k in 0..n {
                mu[k] -= dmu[j][k] * ub[j];
            }
            qdd += cols[j] * ub[j];
        }
        // qdd = qdd(0) + M^-1 B_b u_b + M^-1 A^T mu(u)
        for k in 0..n {
            qdd += x.column(k) * mu[k];
        }
        let mut u = VecU::zeros();
        for j in 0..4 {
            u[FIRST_BACK_JOINT - 4 + j] = ub[j];
        }
        Ok((u, ConstrainedAcceleration { qdd, multipliers: mu, n }))
    }
}
