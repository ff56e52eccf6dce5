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

#[cfg(test)]
mod tests {
    //! Central differences (h = 1e-6) of the law's own `(u, qdd)`, on a front-toe stance
    //! whose back legs follow tabulated swing paths under PD servos and whose spine is
    //! servoed: tolerance 1e-6 relative to each block's largest entry.
    use super::*;
    use crate::constraints::{Constraint, HermiteTable, JointPath};
    use crate::force_control::{
        ComReference, ForceSeries, JointServo, Stance, SwingLaw, ToeForceLaw,
    };
    use crate::kinematics::{Kinematics, V2};

    fn setup() -> (Model, ConstraintSet, Torques, VecQ, VecQ) {
        let m = Model::bqr3();
        let mut q = VecQ::zeros();
        q[1] = 0.6;
        q[4] = 10.0 * std::f64::consts::PI / 9.0;
        q[5] = 7.0 * std::f64::consts::PI / 9.0;
        q[6] = q[4];
        q[7] = q[5];
        for hip in [8, 10] {
            q[hip] = -std::f64::consts::FRAC_PI_2 - 0.5;
            q[hip + 1] = 1.0;
        }
        let toe = Kinematics::at(&m, &q).toe[0];
        let set = ConstraintSet::new(vec![
            Constraint::Toe { toe: 0, point: toe },
            Constraint::Toe { toe: 1, point: toe },
        ])
        .unwrap();
        let mut servos = Vec::new();
        for (k, dof) in (8..12).enumerate() {
            let end = q[dof] + if k % 2 == 0 { 0.4 } else { -0.3 };
            let path =
                HermiteTable::new(vec![0.0, 0.1], vec![q[dof], end], vec![0.0, 0.0]).unwrap();
            servos.push(JointServo {
                dof,
                target: JointPath::Table(path),
                kp: 400.0,
                kd: 20.0,
            });
        }
        servos.push(JointServo::hold(3, 0.2, 300.0, 5.0));
        let swing = SwingLaw::new(servos, Torques::Zero).unwrap();
        let force = ForceSeries::new(
            9.0,
            vec![V2::new(-150.0, 700.0), V2::new(40.0, 120.0)],
            vec![V2::new(10.0, 0.0), V2::new(-5.0, 0.0)],
        )
        .unwrap();
        let reference = ComReference {
            force,
            r0: Kinematics::at(&m, &q).com(&m),
            v0: V2::new(1.0, -0.5),
            mass: 40.44,
            g: 9.81,
        };
        let law = ToeForceLaw::new(reference, 625.0, 50.0)
            .unwrap()
            .with_stance(Stance::Toes([1, 0]))
            .unwrap()
            .with_swing(swing)
            .unwrap();
        let mut qd = VecQ::zeros();
        qd[3] = 0.3;
        qd[8] = -1.0;
        qd[9] = 0.7;
        qd[10] = 0.5;
        (m, set, Torques::ToeForce(Box::new(law)), q, qd)
    }

    fn value(
        m: &Model,
        set: &ConstraintSet,
        law: &Torques,
        t: f64,
        q: &VecQ,
        qd: &VecQ,
    ) -> Vec<f64> {
        let d = law_dynamics_derivatives(m, set, law, t, q, qd, 30.0).unwrap();
        d.u.iter().chain(d.qdd.iter()).copied().collect()
    }

    #[test]
    fn the_derivatives_match_central_differences() {
        let (m, set, law, q, qd) = setup();
        let t = 0.04;
        let d = law_dynamics_derivatives(&m, &set, &law, t, &q, &qd, 30.0).unwrap();
        let h = 1e-6;
        // columns: q (12), qd (12), t (1); rows: u (8), qdd (12)
        let mut fd = vec![[0.0; 25]; NU + NQ];
        for c in 0..25 {
            let (mut qp, mut qm, mut vp, mut vm, mut dt) = (q, q, qd, qd, 0.0);
            if c < NQ {
                qp[c] += h;
                qm[c] -= h;
            } else if c < 2 * NQ {
                vp[c - NQ] += h;
                vm[c - NQ] -= h;
            } else {
                dt = h;
            }
            let fp = value(&m, &set, &law, t + dt, &qp, &vp);
            let fm = value(&m, &set, &law, t - dt, &qm, &vm);
            for r in 0..NU + NQ {
                fd[r][c] = (fp[r] - fm[r]) / (2.0 * h);
            }
        }
        let exact = |r: usize, c: usize| -> f64 {
            match (r < NU, c) {
                (true, c) if c < NQ => d.du_dq[(r, c)],
                (true, c) if c < 2 * NQ => d.du_dqd[(r, c - NQ)],
                (true, _) => d.du_dt[r],
                (false, c) if c < NQ => d.dqdd_dq[(r - NU, c)],
                (false, c) if c < 2 * NQ => d.dqdd_dqd[(r - NU, c - NQ)],
                (false, _) => d.dqdd_dt[r - NU],
            }
        };
        let blocks = [
            (0..NU, 0..2 * NQ),
            (0..NU, 24..25),
            (NU..NU + NQ, 0..2 * NQ),
            (NU..NU + NQ, 24..25),
        ];
        for (rows, cols) in blocks {
            let (mut err, mut scale) = (0.0f64, 0.0f64);
            for r in rows.clone() {
                for c in cols.clone() {
                    err = err.max((exact(r, c) - fd[r][c]).abs());
                    scale = scale.max(fd[r][c].abs());
                }
            }
            assert!(scale > 1.0, "block {rows:?} x {cols:?} is not exercised");
            assert!(
                err < 1e-6 * scale,
                "block {rows:?} x {cols:?}: {err:e} of {scale:e}"
            );
        }
    }

    #[test]
    fn another_drive_is_an_error() {
        let (m, set, _, q, qd) = setup();
        assert!(law_dynamics_derivatives(&m, &set, &Torques::Zero, 0.0, &q, &qd, 0.0).is_err());
    }
}
