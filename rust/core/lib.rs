//! # flexspine-core
//!
//! Planar multi-body dynamics of a quadruped with a torsion-spring spine: the 12-DOF
//! model of Jiang et al. (eq. 7-8 and Appendix A), with the conventions of
//! `MODEL.md`. The crate is free of Python; the `flexspine._core` extension wraps it.
//!
//! | module | what | paper |
//! |---|---|---|
//! | [`model`] | parameters (Table 4) and the constant planar tree | Table 4, Fig. 3 |
//! | [`kinematics`] | positions, velocities, accelerations, toe Jacobians | Appendix A (f) |
//! | [`mass_matrix`](mod@mass_matrix) | M(q) by composite rigid bodies | eq. 8, Appendix A (a) |
//! | [`bias`] | C(q, qd), G(q) | eq. 8, Appendix A (a, b) |
//! | [`inverse_dynamics`](mod@inverse_dynamics) | M qdd + C + G - sum J^T lambda by Newton-Euler | eq. 7-8 |
//! | [`energy`] | kinetic/potential energy, momentum | Appendix A (a, b) |
//! | [`constraints`] | held toes, locked and prescribed joints | MODEL.md 5, eq. 22 |
//! | [`forward_dynamics`](mod@forward_dynamics) | unconstrained and KKT forward dynamics, plastic impact | MODEL.md 5 |
//! | [`applied_forces`] | forces applied at the toes from outside, `sum J_i^T f_i(t)` | eq. 7-8, section 2.1 |
//! | [`force_control`] | stance-leg torques that set a held toe pair's forces (any pair), PD swing of the other joints; the CoM law of the consistent take-off and of a stride's stances | MODEL.md 8, 9 |
//! | [`integrator`] | fixed-step RK4 with events | MODEL.md 5-6 |
//! | [`friction`] | unilateral toes with Coulomb friction: contact modes, their selection, frictional impacts, the run with mode events | docs/contact.md |
//! | [`joint_limits`] | joint stops (events, held stops) and motor torque-speed envelopes in a simulation | docs/model.md 10 |
//! | [`batch`] | the above over stacks of states, on all cores | |
//! | [`lanes`] | four-state kernels (structure of arrays): M + C + G, inverse, forward and constrained dynamics, RK4 of four runs | eq. 8, MODEL.md 5 |
//! | [`kkt`] | the KKT system with the joint rows eliminated directly | MODEL.md 5 |
//! | [`linalg`] | sparse `L^T D L` of M, small Cholesky of the Schur complement | |
//! | [`inverse_dynamics_derivatives`] | d tau / d(q, qd, qdd) and / d(parameters), by a tangent Newton-Euler pass | eq. 8 |
//! | [`forward_dynamics_derivatives`] | d qdd / d(q, qd, u) and / d(parameters) | eq. 8 |
//! | [`constrained_dynamics_derivatives`] | d(qdd, mu) / d(q, qd, u) of the KKT system | docs/model.md 5 |
//! | [`drive_derivatives`] | the CoM, the toe-force law's desired force and a tabulated joint path in tangent numbers (for the run sensitivities) | docs/derivatives.md |
//! | [`sensitivity`] | the Jacobian of a simulated phase's final state (start state, torques, parameters, end time), through events and a plastic impact | docs/derivatives.md |
//! | [`takeoff_derivatives`] | the lift-off lock's v_G and landing attitude, and the toe velocities, with their derivatives (the chain rule through a take-off plan) | docs/derivatives.md |
//! | [`tangent`] | forward-mode tangent numbers of the derivative passes | |
//! | [`trig`] | vectorisable `sin_cos` for the kinematics | |
//!
//! ```
//! use flexspine_core::{Model, VecQ, mass_matrix, Kinematics};
//! let model = Model::bqr3();
//! let q = VecQ::zeros();
//! let m = mass_matrix(&model, &Kinematics::at(&model, &q));
//! assert!((m[(0, 0)] - 40.44).abs() < 1e-12);
//! ```
#![warn(missing_docs)]

pub mod applied_forces;
pub mod batch;
pub mod bias;
pub mod constrained_dynamics_derivatives;
pub mod constraints;
pub mod drive_derivatives;
pub mod drive_dynamics_derivatives;
pub mod energy;
pub mod error;
pub mod force_control;
pub mod forward_dynamics;
pub mod forward_dynamics_derivatives;
pub mod friction;
pub mod integrator;
pub mod inverse_dynamics;
pub mod inverse_dynamics_derivatives;
pub mod joint_limits;
pub mod kinematics;
pub mod kkt;
pub mod lanes;
pub mod linalg;
pub mod mass_matrix;
pub mod model;
pub mod seeded_sensitivity;
pub mod sensitivity;
pub mod takeoff_derivatives;
pub mod tangent;
pub mod trig;

pub use bias::{coriolis, gravity};
pub use constraints::{Constraint, ConstraintSet, HermiteTable, JointPath};
pub use energy::{energy_terms, momentum, EnergyTerms};
pub use error::{Error, Result};
pub use forward_dynamics::{
    constrained_dynamics, forward_dynamics, generalized_torque, impact, ConstrainedAcceleration,
    VecU,
};
pub use integrator::{
    simulate, simulate_limited, Event, EventKind, SimOptions, Torques, Trajectory,
};
pub use inverse_dynamics::inverse_dynamics;
pub use kinematics::{Jac2, Kinematics, MatQ, VecQ, V2};
pub use mass_matrix::mass_matrix;
pub use model::{Model, RobotParams, BODY_NAMES, COORDINATE_NAMES, NB, NQ, NTOE, NU, TOE_NAMES};
