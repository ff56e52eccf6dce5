//! The constrained forward dynamics of one state under a toe-force law
//! ([`crate::force_control::ToeForceLaw::evaluate_driven`]: the stance torques that make
//! the KKT solution's stance-toe forces equal the planned force with its CoM feedback, the
//! swing servos and the feed-forward) and their exact derivatives in the state and the
//! time. They are the per-stage derivatives of [`crate::sensitivity`] seeded with the
//! state's own directions; docs/derivatives.md writes the equations out.

use nalgebra::SMatrix;

use crate::constraints::ConstraintSet;
use crate::error::Result;
use crate::forward_dynamics::VecU;
use crate::integrator::Torques;
use crate::kinematics::VecQ;
use crate::model::{Model, NQ, NU};

/// The law's torques and accelerations at one state and their derivatives.
#[derive(Debug, Clone, PartialEq)]
pub struct LawDynamicsDerivatives {
    /// The eight joint torques `u = u_g + u_s` (swing law and stance torques).
    pub u: VecU,
    /// The constrained accelerations.
    pub qdd: VecQ,
    /// `du/dq` (8 x 12).
    pub du_dq: SMatrix<f64, NU, NQ>,
    /// `du/dqd` (8 x 12).
    pub du_dqd: SMatrix<f64, NU, NQ>,
    /// `dqdd/dq` (12 x 12).
    pub dqdd_dq: SMatrix<f64, NQ, NQ>,
    /// `dqdd/dqd` (12 x 12).
    pub dqdd_dqd: SMatrix<f64, NQ, NQ>,
    /// `du/dt` at a fixed state.
    pub du_dt: VecU,
    /// `dqdd/dt` at a fixed state.
    pub dqdd_dt: VecQ,
}

/// `(u, qdd)` of the toe-force law `law` (a [`Torques::ToeForce`]) with the rows `set` at
/// `(t, q, qd)` and Baumgarte frequency `stabilization`, with their exact derivatives in
/// `q`, `qd` and `t`. An error for another drive, or where the stance legs cannot set the
/// toe forces (a singular stance Jacobian).
pub fn law_dynamics_derivatives(
    model: &Model,
    set: &ConstraintSet,
    law: &Torques,
    t: f64,
    q: &VecQ,
    qd: &VecQ,
    stabilization: f64,
) -> Result<LawDynamicsDerivatives> {
    let (u, qdd, du, dqdd) =
        crate::sensitivity::law_state_derivatives(model, set, law, t, q, qd, stabilization)?;
    Ok(LawDynamicsDerivatives {
        u,
        qdd,
        du_dq: du.fixed_columns::<NQ>(0).into_owned(),
        du_dqd: du.fixed_columns::<NQ>(NQ).into_owned(),
        dqdd_dq: dqdd.fixed_columns::<NQ>(0).into_owned(),
        dqdd_dqd: dqdd.fixed_columns::<NQ>(NQ).into_owned(),
        du_dt: du.column(2 * NQ).into_owned(),
        dqdd_dt: dqdd.column(2 * NQ).into_owned(),
    })
}
