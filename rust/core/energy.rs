//! Energy and momentum of the whole robot (Appendix A, eq. a and b).
//!
//! ```text
//! T = sum_b 1/2 m_b |v_b|^2 + 1/2 J_b omega_b^2 + sum_k 1/2 a_k qd_k^2,
//! V = sum_b m_b g y_b + 1/2 k_s phi_S^2
//! ```
//! `a_k` is joint k's reflected rotor inertia ([`Model::armature`], the diagonal it adds
//! to M), so `T = qd^T M qd / 2` still. The momenta are the bodies' alone (MuJoCo's
//! armature carries no momentum of its own): the base rows 0..2 of M have no armature, so
//! the momenta that flight conserves are unchanged. The spine damper (`c_s`) stores no
//! energy: it dissipates `c_s qd_3^2` ([`damper_dissipation`]).

use crate::kinematics::{cross, Kinematics, V2};
use crate::model::{Model, NB, PARENT};

/// The parts of the mechanical energy \[J\].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EnergyTerms {
    /// Translational kinetic energy of the ten CoMs.
    pub translational: f64,
    /// Rotational kinetic energy: the bodies' `J_b omega_b^2 / 2` and the rotors'
    /// `a_k qd_k^2 / 2`.
    pub rotational: f64,
    /// Gravitational potential energy (zero at y = 0).
    pub gravity: f64,
    /// Spine spring energy k_s phi_S^2 / 2.
    pub spring: f64,
}

impl EnergyTerms {
    /// T.
    pub fn kinetic(&self) -> f64 {
        self.translational + self.rotational
    }
    /// V.
    pub fn potential(&self) -> f64 {
        self.gravity + self.spring
    }
}

/// Energy terms from kinematics with current positions and velocities. The rotors'
/// energy needs the joint rates, read from the bodies' angular velocities
/// (`qd_k = omega_b - omega_parent(b)`, exact to round-off).
pub fn energy_terms(model: &Model, kin: &Kinematics, phi_s: f64) -> EnergyTerms {
    let mut e = EnergyTerms::default();
    for b in 0..NB {
        e.translational += 0.5 * model.mass[b] * kin.v_com[b].norm_squared();
        e.rotational += 0.5 * model.inertia[b] * kin.omega[b] * kin.omega[b];
        e.gravity += model.mass[b] * model.params.g * kin.com[b].y;
    }
    for (b, &parent) in PARENT.iter().enumerate().skip(1) {
        let k = Model::dof_of_body(b);
        let a = model.armature[k];
        if a != 0.0 {
            let rate = kin.omega[b] - kin.omega[parent];
            e.rotational += 0.5 * a * rate * rate;
        }
    }
    e.spring = 0.5 * model.params.k_s * phi_s * phi_s;
    e
}

/// The power the spine damper dissipates, `c_s qd_3^2` \[W\] (`qd_3` the spine's rate):
/// with the damper, `dE/dt = P_applied - c_s qd_3^2` (docs/damper.md). Exactly zero for
/// `c_s = 0`.
#[inline]
pub fn damper_dissipation(model: &Model, spine_rate: f64) -> f64 {
    let c = model.params.c_s;
    if c == 0.0 {
        0.0
    } else {
        c * spine_rate * spine_rate
    }
}

/// Linear momentum `(p_x, p_y)` and angular momentum about the whole-robot CoM.
pub fn momentum(model: &Model, kin: &Kinematics) -> (V2, f64) {
    let c = kin.com(model);
    let mut p = V2::zeros();
    let mut l = 0.0;
    for b in 0..NB {
        let pb = model.mass[b] * kin.v_com[b];
        p += pb;
        l += cross(kin.com[b] - c, pb) + model.inertia[b] * kin.omega[b];
    }
    (p, l)
}
