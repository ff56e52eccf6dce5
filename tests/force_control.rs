//! The toe-force law (force_control.rs) and the per-stage torque table of the integrator.
//!
//! Tolerances: the law's toe multipliers equal the desired force to round-off of the KKT
//! solve (1e-9 relative to forces of ~100 N); the independent check re-solves the KKT
//! system for the law's torques through `constrained_dynamics` (same 1e-9); the replay of
//! the recorded stage torques goes through the identical arithmetic (1e-12).

use flexspine_core::force_control::{ComReference, ForceSeries, ToeForceLaw};
use flexspine_core::*;

fn crouched() -> (Model, ConstraintSet, VecQ, VecQ) {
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
    let kin = Kinematics::at(&m, &q);
    let toe = kin.toe[2];
    let mut items = vec![Constraint::Toe { toe: 2, point: toe }, Constraint::Toe { toe: 3, point: toe }];
    for j in 4..8 {
        items.push(Constraint::Lock { dof: j, angle: q[j] });
    }
    items.push(Constraint::Lock { dof: 3, angle: 0.0 });
    let set = ConstraintSet::new(items).unwrap();
    // a hip velocity with the legs' rates that keep the toes still is not needed here:
    // the state starts at rest
    (m, set, q, VecQ::zeros())
}

fn law(kp: f64, kd: f64, r0: V2) -> ToeForceLaw {
    let force = ForceSeries::new(
        9.0,
        vec![V2::new(-150.0, 700.0), V2::new(40.0, 120.0)],
        vec![V2::new(10.0, 0.0), V2::new(0.0, 0.0), V2::new(-5.0, 0.0)],
    )
    .unwrap();
    ToeForceLaw::new(ComReference { force, r0, v0: V2::new(1.0, -0.5), mass: 40.44, g: 9.81 }, kp, kd).unwrap()
}

#[test]
fn toe_multipliers_equal_the_desired_force_and_the_kkt_solve_agrees() {
    let (m, set, q, qd) = crouched();
    let r = Kinematics::at(&m, &q).com(&m);
    for (kp, kd) in [(0.0, 0.0), (625.0, 50.0)] {
        let law = law(kp, kd, r + V2::new(0.01, -0.02));
        let mut ws = forward_dynamics::Workspace::default();
        let t = 0.07;
        let (u, acc) = law.evaluate(&m, &set, t, &q, &qd, 0.0, &mut ws).unwrap();
        let want = law.desired(t, r, V2::zeros()) * 0.5;
        for row in [0, 2] {
            for k in 0..2 {
                let err = (acc.multipliers[row + k] - want[k]).abs();
                assert!(err <= 1e-9 * want.norm(), "toe row {} component {k}: {} vs {}", row, acc.multipliers[row + k], want[k]);
            }
        }
        assert!(u.iter().take(4).all(|v| *v == 0.0), "front-leg torques must stay 0");
        let check = constrained_dynamics(&m, &set, t, &q, &qd, &u, 0.0).unwrap();
        assert!((check.qdd - acc.qdd).abs().max() <= 1e-9 * acc.qdd.abs().max().max(1.0));
        for k in 0..acc.n {
            assert!((check.multipliers[k] - acc.multipliers[k]).abs() <= 1e-9 * 1000.0);
        }
    }
}

#[test]
fn force_series_integrals_match_quadrature() {
    let law = law(0.0, 0.0, V2::zeros());
    let s = &law.reference().force;
    let t_end = 0.3;
    let n = 20000;
    let h = t_end / n as f64;
    let (mut i1, mut i2) = (V2::zeros(), V2::zeros());
    let mut prev = s.eval(0.0).0;
    let mut prev_i1 = V2::zeros();
    for k in 1..=n {
        let f = s.eval(k as f64 * h).0;
        let new_i1 = i1 + (prev + f) * (h / 2.0);
        i2 += (prev_i1 + new_i1) * (h / 2.0);
        i1 = new_i1;
        prev_i1 = new_i1;
        prev = f;
    }
    let (_, e1, e2) = s.eval(t_end);
    assert!((e1 - i1).norm() < 1e-5 * e1.norm().max(1.0), "{e1} vs {i1}");
    assert!((e2 - i2).norm() < 1e-5 * e2.norm().max(1.0), "{e2} vs {i2}");
}

#[test]
fn stage_table_replays_the_law_exactly() {
    let (m, set, q, qd) = crouched();
    let r = Kinematics::at(&m, &q).com(&m);
    let drive = Torques::ToeForce(Box::new(law(0.0, 0.0, r)));
    let opts = SimOptions { t_end: 0.05, dt: 1e-3, ..SimOptions::default() };
    let a = simulate(&m, &set, &q, &qd, &drive, &opts).unwrap();
    assert_eq!(a.stage_u.len(), (1 + 4 * 50) * NU);
    let rows: Vec<[f64; NU]> = a.stage_u.chunks(NU).map(|c| <[f64; NU]>::try_from(c).unwrap()).collect();
    let b = simulate(&m, &set, &q, &qd, &Torques::Stages(rows.clone()), &opts).unwrap();
    let dq = a.q.iter().zip(&b.q).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    let dm = a.multipliers.iter().zip(&b.multipliers).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    assert!(dq <= 1e-12 && dm <= 1e-9, "replay differs: q {dq}, multipliers {dm}");
    assert_eq!(a.u, b.u);
    // wrong length, events: clear errors
    let short = Torques::Stages(rows[..10].to_vec());
    assert!(matches!(simulate(&m, &set, &q, &qd, &short, &opts), Err(Error::InvalidArgument { .. })));
    let ev = SimOptions { liftoff: true, ..opts.clone() };
    assert!(matches!(simulate(&m, &set, &q, &qd, &Torques::Stages(rows), &ev), Err(Error::InvalidArgument { .. })));
}

#[test]
fn law_needs_both_back_toes_and_valid_parameters() {
    let (m, _, q, qd) = crouched();
    let free = ConstraintSet::empty();
    let mut ws = forward_dynamics::Workspace::default();
    assert!(law(0.0, 0.0, V2::zeros()).evaluate(&m, &free, 0.0, &q, &qd, 0.0, &mut ws).is_err());
    let f = || ForceSeries::new(1.0, vec![], vec![]).unwrap();
    let reference = |mass: f64| ComReference { force: f(), r0: V2::zeros(), v0: V2::zeros(), mass, g: 9.81 };
    assert!(ToeForceLaw::new(reference(0.0), 0.0, 0.0).is_err());
    assert!(ToeForceLaw::new(reference(1.0), -1.0, 0.0).is_err());
    assert!(ToeForceLaw::new(reference(1.0), 0.0, f64::NAN).is_err());
    assert!(ForceSeries::new(0.0, vec![], vec![]).is_err());
    assert!(ForceSeries::new(1.0, vec![V2::new(f64::INFINITY, 0.0)], vec![]).is_err());
}
