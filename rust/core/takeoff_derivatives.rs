//! Derivatives of the quantities the consistent take-off plan is judged by, for the chain
//! rule through a planned take-off (docs/derivatives.md, "The take-off plan"):
//!
//! - the lift-off lock (every joint 3..11 locked at the lift-off pose, a plastic impact,
//!   [`crate::forward_dynamics::impact`]) and what it implies for the flight: the CoM
//!   velocity `v_G` after it and the landing attitude `theta_LA = theta(q) + omega T_FL`
//!   (`theta` the trunk chord's direction `phi_B + atan2(l_bF sin phi_S, l_bB + l_bF cos
//!   phi_S)`, `omega` the locked robot's rate, `T_FL` the flight time), with respect to
//!   the state `(q, qd)` before the lock;
//! - the toe velocities' derivative `d(J_i qd)/dq` and the CoM's `J_G`, `d(J_G qd)/dq` (the
//!   implicit derivative of a start state placed with its toes at rest, and of the CoM
//!   reference it starts).

use nalgebra::SMatrix;

use crate::constraints::{Constraint, ConstraintSet};
use crate::drive_derivatives::com_tangent;
use crate::error::{check_finite, Error, Result};
use crate::inverse_dynamics_derivatives::{seeded_state, tangent_pass, TangentModel, NSTATE};
use crate::kinematics::{VecQ, V2};
use crate::model::{Model, NQ, NTOE};
use crate::sensitivity::impact_derivatives;

/// `v_G`, `theta_LA` after the lift-off lock and their derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiftoffDerivatives {
    /// The rates after the lock.
    pub qd_after: VecQ,
    /// The whole-robot CoM velocity after the lock (the lock keeps it).
    pub v_g: V2,
    /// The landing attitude `theta(q) + qd_after[2] T_FL`.
    pub theta_la: f64,
    /// Rows `(v_Gx, v_Gy, theta_LA)`, columns `(q, qd)` before the lock.
    pub d: SMatrix<f64, 3, NSTATE>,
    /// `d theta_LA / d T_FL` (the locked robot's rate).
    pub d_flight_time: f64,
}

/// The lift-off lock at `(q, qd)` and its derivatives (see the module docs).
pub fn liftoff_derivatives(
    model: &Model,
    q: &VecQ,
    qd: &VecQ,
    flight_time: f64,
) -> Result<LiftoffDerivatives> {
    check_finite("q", q.as_slice())?;
    check_finite("qd", qd.as_slice())?;
    if !flight_time.is_finite() {
        return Err(Error::arg(
            "flight_time",
            format!("must be finite, got {flight_time}"),
        ));
    }
    let locks = (3..NQ)
        .map(|dof| Constraint::Lock { dof, angle: q[dof] })
        .collect();
    let set = ConstraintSet::new(locks)?;
    let imp = impact_derivatives(model, &set, 0.0, q, qd)?;
    let qd_after = imp.qd_plus;
    let p = TangentModel::<NSTATE>::constant(model);
    let (tq, tqd, _) = seeded_state(q, &qd_after, &VecQ::zeros());
    let (_, vg) = com_tangent(&p, &tq, &tqd);
    let mut d = SMatrix::<f64, 3, NSTATE>::zeros();
    for a in 0..2 {
        // v_G(q, qd+(q, qd)): d/dq = dv/dq + dv/dqd+ dqd+/dq, d/dqd = dv/dqd+ dqd+/dqd
        for k in 0..NQ {
            let (mut dq, mut dqd) = (vg[a].d[k], 0.0);
            for j in 0..NQ {
                let w = vg[a].d[NQ + j];
                dq += w * imp.qd_dq[(j, k)];
                dqd += w * imp.qd_dqd[(j, k)];
            }
            d[(a, k)] = dq;
            d[(a, NQ + k)] = dqd;
        }
    }
    // theta = phi_B + atan2(y, x), x = l_bB + l_bF cos phi_S, y = l_bF sin phi_S
    let (lb, lf) = (model.params.l_bB, model.params.l_bF);
    let (s, c) = q[3].sin_cos();
    let (x, y) = (lb + lf * c, lf * s);
    let theta = q[2] + y.atan2(x);
    let dtheta_dphi_s = lf * (lb * c + lf) / (x * x + y * y);
    for k in 0..NQ {
        d[(2, k)] = flight_time * imp.qd_dq[(2, k)];
        d[(2, NQ + k)] = flight_time * imp.qd_dqd[(2, k)];
    }
    d[(2, 2)] += 1.0;
    d[(2, 3)] += dtheta_dphi_s;
    let out = LiftoffDerivatives {
        qd_after,
        v_g: V2::new(vg[0].v, vg[1].v),
        theta_la: theta + qd_after[2] * flight_time,
        d,
        d_flight_time: qd_after[2],
    };
    if !(out.d.iter().all(|v| v.is_finite()) && out.theta_la.is_finite()) {
        return Err(Error::arg(
            "q",
            "the lift-off derivatives are not finite at this state",
        ));
    }
    Ok(out)
}

/// The whole-robot CoM Jacobian `J_G = d r_G/dq` and `d v_G/dq` of its velocity
/// `v_G = J_G(q) qd` (2 x 12 each), from the tangent CoM pass.
pub fn com_derivatives(
    model: &Model,
    q: &VecQ,
    qd: &VecQ,
) -> (SMatrix<f64, 2, NQ>, SMatrix<f64, 2, NQ>) {
    let p = TangentModel::<NSTATE>::constant(model);
    let (tq, tqd, _) = seeded_state(q, qd, &VecQ::zeros());
    let (rg, vg) = com_tangent(&p, &tq, &tqd);
    (
        SMatrix::from_fn(|a, k| rg[a].d[k]),
        SMatrix::from_fn(|a, k| vg[a].d[k]),
    )
}

/// `d v_i / dq` of the toe velocities `v_i = J_i(q) qd` (toes FL, FR, BL, BR; x, y).
pub fn toe_velocity_derivative(model: &Model, q: &VecQ, qd: &VecQ) -> [[[f64; NQ]; 2]; NTOE] {
    let p = TangentModel::<NSTATE>::constant(model);
    let (tq, tqd, tqdd) = seeded_state(q, qd, &VecQ::zeros());
    let r = tangent_pass(&p, &tq, &tqd, &tqdd, None, true);
    std::array::from_fn(|t| std::array::from_fn(|a| std::array::from_fn(|k| r.v_toe[t][a].d[k])))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forward_dynamics::impact;
    use crate::kinematics::Kinematics;

    fn values(model: &Model, q: &VecQ, qd: &VecQ, tf: f64) -> [f64; 3] {
        let locks = (3..NQ)
            .map(|dof| Constraint::Lock { dof, angle: q[dof] })
            .collect();
        let set = ConstraintSet::new(locks).unwrap();
        let (v, _) = impact(model, &set, 0.0, q, qd).unwrap();
        let mut kin = Kinematics::at(model, q);
        kin.update_velocities(model, &v);
        let g = kin.com_velocity(model);
        let (lb, lf) = (model.params.l_bB, model.params.l_bF);
        let th = q[2] + (lf * q[3].sin()).atan2(lb + lf * q[3].cos());
        [g.x, g.y, th + v[2] * tf]
    }

    #[test]
    fn the_liftoff_derivatives_match_central_differences() {
        let model = Model::bqr3();
        let q = VecQ::from_fn(|i, _| 0.4 * (i as f64 + 0.5).sin());
        let qd = VecQ::from_fn(|i, _| 1.5 * (i as f64 + 1.5).cos());
        let tf = 0.3;
        let d = liftoff_derivatives(&model, &q, &qd, tf).unwrap();
        let v0 = values(&model, &q, &qd, tf);
        assert!((d.theta_la - v0[2]).abs() < 1e-14 && (d.v_g.x - v0[0]).abs() < 1e-13);
        let e = 1e-6;
        for k in 0..NSTATE {
            let (mut qp, mut qm, mut vp, mut vm) = (q, q, qd, qd);
            if k < NQ {
                qp[k] += e;
                qm[k] -= e;
            } else {
                vp[k - NQ] += e;
                vm[k - NQ] -= e;
            }
            let (a, b) = (values(&model, &qp, &vp, tf), values(&model, &qm, &vm, tf));
            for r in 0..3 {
                let fd = (a[r] - b[r]) / (2.0 * e);
                assert!(
                    (d.d[(r, k)] - fd).abs() < 1e-7 * fd.abs().max(1.0),
                    "{r} {k}"
                );
            }
        }
    }
}
