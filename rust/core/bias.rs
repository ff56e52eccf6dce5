//! The velocity and gravity terms of eq. 8: the Coriolis/centrifugal vector
//! C(q, qd) (with C(q, 0) = 0) and G(q) = dV/dq, V = sum m_b g y_b + k_s phi_S^2 / 2
//! (Appendix A, eq. b). Both are Newton-Euler passes with qdd = 0.

use crate::inverse_dynamics::{rnea_from_kinematics, RneaTerms};
use crate::kinematics::{Kinematics, VecQ};
use crate::model::Model;

/// C(q, qd): `M qdd + C` is the inertial generalised force.
pub fn coriolis(model: &Model, q: &VecQ, qd: &VecQ) -> VecQ {
    let mut kin = Kinematics::at_velocity(model, q, qd);
    kin.update_accelerations(model, &VecQ::zeros());
    rnea_from_kinematics(model, &kin, q[3], None, RneaTerms { gravity: false, spring: false })
}

/// G(q) = dV/dq: gravity of the ten bodies plus `k_s phi_S` in row 3.
pub fn gravity(model: &Model, q: &VecQ) -> VecQ {
    let mut kin = Kinematics::at_velocity(model, q, &VecQ::zeros());
    kin.update_accelerations(model, &VecQ::zeros());
    rnea_from_kinematics(model, &kin, q[3], None, RneaTerms { gravity: true, spring: true })
}

/// The whole bias `h = C(q, qd) + G(q)` from kinematics with current velocities
/// (accelerations are overwritten with the `qdd = 0` values).
pub fn bias_from_kinematics(model: &Model, kin: &mut Kinematics, phi_s: f64) -> VecQ {
    kin.update_accelerations(model, &VecQ::zeros());
    rnea_from_kinematics(model, kin, phi_s, None, RneaTerms { gravity: true, spring: true })
}
