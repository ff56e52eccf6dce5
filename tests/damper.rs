//! The spine damper `c_s` (docs/damper.md): the generalised force `c_s qd_3` in row 3 of
//! inverse dynamics and the bias, checked against the model without it (the difference
//! is exactly `c_s qd_3 e_3`), its exact derivatives against central differences (eps =
//! 1e-6, as tests/derivatives.rs), the four-lane kernels and the four-run integrator
//! against the scalar functions, the energy book of a damped run, and the RK4 step guard
//! of an overdamped spine. MuJoCo's joint damping and the energy balance's convergence
//! order are checked from Python (tests/test_damper.py).

use flexspine_core::batch;
use flexspine_core::constrained_dynamics_derivatives::constrained_dynamics_derivatives;
use flexspine_core::forward_dynamics::Workspace;
use flexspine_core::forward_dynamics_derivatives::{
    forward_dynamics_derivatives, forward_dynamics_derivatives_batch,
};
use flexspine_core::inverse_dynamics_derivatives::{
    inverse_dynamics_derivatives, inverse_dynamics_derivatives_batch,
};
use flexspine_core::*;

mod common;

use common::{central, rel};

const FD_RTOL: f64 = 1e-7;
const C_S: f64 = 7.5;

/// splitmix64, as in tests/core.rs.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
    fn vec(&mut self, a: f64) -> VecQ {
        VecQ::from_fn(|_, _| a * (2.0 * self.next() - 1.0))
    }
}

fn model(c_s: f64) -> Model {
    Model::new(RobotParams {
        k_s: 95.0,
        c_s,
        c_bF: 0.2,
        J1: 0.05,
        ..RobotParams::bqr3()
    })
    .unwrap()
}

fn stance_pose() -> VecQ {
    VecQ::from_column_slice(&[
        0.0, 0.5, 0.1, 0.05, 3.49, 2.44, 3.49, 2.44, -1.9, -0.8, -1.9, -0.8,
    ])
}

#[test]
fn the_damper_adds_c_s_qd3_to_row_3_and_nothing_else() {
    let (m0, m1) = (model(0.0), model(C_S));
    let mut rng = Rng(1);
    for _ in 0..10 {
        let (q, qd, qdd) = (rng.vec(3.0), rng.vec(5.0), rng.vec(20.0));
        let d =
            inverse_dynamics(&m1, &q, &qd, &qdd, None) - inverse_dynamics(&m0, &q, &qd, &qdd, None);
        let mut expected = VecQ::zeros();
        expected[3] = C_S * qd[3];
        assert!(
            (d - expected).norm() <= 1e-12 * (1.0 + expected.norm()),
            "{d}"
        );
        // forward dynamics: M (qdd1 - qdd0) = -c_s qd_3 e_3
        let u = VecU::from_fn(|_, _| 50.0 * (2.0 * rng.next() - 1.0));
        let a0 = forward_dynamics(&m0, &q, &qd, &u, None).unwrap();
        let a1 = forward_dynamics(&m1, &q, &qd, &u, None).unwrap();
        let mm = mass_matrix(&m1, &Kinematics::at(&m1, &q));
        assert!((mm * (a1 - a0) + expected).norm() <= 1e-10 * (1.0 + expected.norm()));
        // C and G are the model's (eq. 8): the damper is neither
        assert_eq!(coriolis(&m1, &q, &qd), coriolis(&m0, &q, &qd));
        assert_eq!(gravity(&m1, &q), gravity(&m0, &q));
    }
}

#[test]
fn inverse_and_forward_dynamics_derivatives_with_a_damper_match_central_differences() {
    let m = model(C_S);
    let mut rng = Rng(2);
    for _ in 0..10 {
        let (q, qd, qdd) = (rng.vec(3.0), rng.vec(5.0), rng.vec(20.0));
        let d = inverse_dynamics_derivatives(&m, &q, &qd, &qdd, None);
        let dq = central(|x| inverse_dynamics(&m, x, &qd, &qdd, None), &q);
        let dqd = central(|x| inverse_dynamics(&m, &q, x, &qdd, None), &qd);
        assert!(rel(&d.dq, &dq) < FD_RTOL, "dtau/dq {}", rel(&d.dq, &dq));
        assert!(
            rel(&d.dqd, &dqd) < FD_RTOL,
            "dtau/dqd {}",
            rel(&d.dqd, &dqd)
        );
        let d0 = inverse_dynamics_derivatives(&model(0.0), &q, &qd, &qdd, None);
        assert!((d.dqd[(3, 3)] - d0.dqd[(3, 3)] - C_S).abs() <= 1e-12 * C_S);
        let u = VecU::from_fn(|_, _| 50.0 * (2.0 * rng.next() - 1.0));
        let f = forward_dynamics_derivatives(&m, &q, &qd, &u, None).unwrap();
        let fq = central(|x| forward_dynamics(&m, x, &qd, &u, None).unwrap(), &q);
        let fqd = central(|x| forward_dynamics(&m, &q, x, &u, None).unwrap(), &qd);
        assert!(rel(&f.dq, &fq) < FD_RTOL, "dqdd/dq {}", rel(&f.dq, &fq));
        assert!(
            rel(&f.dqd, &fqd) < FD_RTOL,
            "dqdd/dqd {}",
            rel(&f.dqd, &fqd)
        );
    }
}

#[test]
fn constrained_dynamics_derivatives_with_a_damper_match_central_differences() {
    let m = model(C_S);
    let q = stance_pose();
    let kin = Kinematics::at(&m, &q);
    let mut rng = Rng(3);
    let mut qd = rng.vec(1.0);
    qd[3] = 2.0;
    let u = VecU::from_fn(|_, _| 10.0 * (2.0 * rng.next() - 1.0));
    // both hind toes held, the spine free: its damper pushes against the legs
    let set = ConstraintSet::new(vec![
        Constraint::Toe {
            toe: 2,
            point: kin.toe[2],
        },
        Constraint::Toe {
            toe: 3,
            point: kin.toe[3],
        },
        Constraint::Lock { dof: 4, angle: 3.0 },
    ])
    .unwrap();
    let nr = set.n_rows();
    // a step of 1e-5: the accelerations of this stance are ~1e2, whose round-off over a
    // step of 1e-6 is ~1e-6 (the truncation error at 1e-5 is ~1e-9)
    let eps = 1e-5;
    for w in [0.0, 15.0] {
        let mut ws = Workspace::default();
        let d = constrained_dynamics_derivatives(&m, &set, 0.1, &q, &qd, &u, w, &mut ws).unwrap();
        let eval = |q: &VecQ, qd: &VecQ| {
            let a = constrained_dynamics(&m, &set, 0.1, q, qd, &u, w).unwrap();
            (a.qdd, a.multipliers)
        };
        for k in 0..2 * NQ {
            let (mut dq, mut dqd) = (VecQ::zeros(), VecQ::zeros());
            if k < NQ {
                dq[k] = eps;
            } else {
                dqd[k - NQ] = eps;
            }
            let (ap, mp) = eval(&(q + dq), &(qd + dqd));
            let (am, mm) = eval(&(q - dq), &(qd - dqd));
            let (fa, fm) = ((ap - am) / (2.0 * eps), (mp - mm) / (2.0 * eps));
            let (oa, om): (VecQ, VecQ) = if k < NQ {
                (d.qdd_dq.column(k).into(), d.mu_dq.column(k).into())
            } else {
                (
                    d.qdd_dqd.column(k - NQ).into(),
                    d.mu_dqd.column(k - NQ).into(),
                )
            };
            assert!(
                (oa - fa).norm() <= 1e-6 * fa.norm().max(1.0),
                "w {w}, direction {k}: qdd {oa} vs {fa}"
            );
            let (om, fm) = (om.rows(0, nr).into_owned(), fm.rows(0, nr).into_owned());
            assert!(
                (&om - &fm).norm() <= 1e-6 * fm.norm().max(1.0),
                "w {w}, direction {k}: mu {om} vs {fm}"
            );
        }
    }
}

#[test]
fn four_lane_kernels_with_a_damper_agree_with_the_scalar_functions() {
    let m = model(C_S);
    let mut rng = Rng(4);
    let n = 5; // one block of four lanes and a remainder
    let (mut q, mut qd, mut qdd, mut u) = (vec![], vec![], vec![], vec![]);
    for _ in 0..n {
        q.extend_from_slice(rng.vec(3.0).as_slice());
        qd.extend_from_slice(rng.vec(5.0).as_slice());
        qdd.extend_from_slice(rng.vec(20.0).as_slice());
        u.extend((0..NU).map(|_| 50.0 * (2.0 * rng.next() - 1.0)));
    }
    let row = |x: &[f64], i: usize| VecQ::from_column_slice(&x[i * NQ..(i + 1) * NQ]);
    let urow = |i: usize| VecU::from_column_slice(&u[i * NU..(i + 1) * NU]);
    let mut tau = vec![0.0; n * NQ];
    batch::inverse_dynamics_batch(&m, &q, &qd, &qdd, None, &mut tau).unwrap();
    let mut acc = vec![0.0; n * NQ];
    batch::forward_dynamics_batch(&m, &q, &qd, &u, None, &mut acc).unwrap();
    let (mut a, mut b, mut c) = (
        vec![0.0; n * NQ * NQ],
        vec![0.0; n * NQ * NQ],
        vec![0.0; n * NQ * NQ],
    );
    inverse_dynamics_derivatives_batch(&m, &q, &qd, &qdd, None, &mut a, &mut b, &mut c).unwrap();
    let (mut fa, mut fb, mut fc) = (
        vec![0.0; n * NQ * NQ],
        vec![0.0; n * NQ * NQ],
        vec![0.0; n * NQ * NU],
    );
    forward_dynamics_derivatives_batch(&m, &q, &qd, &u, None, &mut fa, &mut fb, &mut fc).unwrap();
    let block = |x: &[f64], i: usize| MatQ::from_row_slice(&x[i * NQ * NQ..(i + 1) * NQ * NQ]);
    for i in 0..n {
        let (qi, qdi, qddi) = (row(&q, i), row(&qd, i), row(&qdd, i));
        let t = inverse_dynamics(&m, &qi, &qdi, &qddi, None);
        assert!((row(&tau, i) - t).norm() <= 1e-12 * t.norm());
        let fd = forward_dynamics(&m, &qi, &qdi, &urow(i), None).unwrap();
        assert!((row(&acc, i) - fd).norm() <= 1e-11 * fd.norm());
        let id = inverse_dynamics_derivatives(&m, &qi, &qdi, &qddi, None);
        assert!(rel(&block(&a, i), &id.dq) <= 1e-12);
        assert!(rel(&block(&b, i), &id.dqd) <= 1e-12);
        let fdd = forward_dynamics_derivatives(&m, &qi, &qdi, &urow(i), None).unwrap();
        assert!(rel(&block(&fa, i), &fdd.dq) <= 1e-11);
        assert!(rel(&block(&fb, i), &fdd.dqd) <= 1e-11);
    }
}

#[test]
fn damped_runs_balance_their_energy_and_the_lanes_agree_with_one_run_at_a_time() {
    // a free flight with a fast spine and a strict energy book: the damper's work
    // -int c_s qd_3^2 dt is booked (the run would stop with it left out)
    let m = model(3.0);
    let mut rng = Rng(5);
    let n = 5;
    let mut q0 = vec![];
    let mut qd0 = vec![];
    for _ in 0..n {
        let mut q = stance_pose();
        q[1] = 1.0;
        q0.extend_from_slice(q.as_slice());
        let mut v = rng.vec(1.0);
        v[3] = 4.0;
        qd0.extend_from_slice(v.as_slice());
    }
    let opts = SimOptions {
        t_end: 0.3,
        dt: 1e-3,
        energy_tolerance: 1e-4,
        ..SimOptions::default()
    };
    let free = ConstraintSet::empty();
    let stack = batch::simulate_batch(&m, &free, &q0, &qd0, &Torques::Zero, &opts);
    for (i, r) in stack.iter().enumerate() {
        let lanes = r.as_ref().unwrap();
        let one = simulate(
            &m,
            &free,
            &VecQ::from_column_slice(&q0[i * NQ..(i + 1) * NQ]),
            &VecQ::from_column_slice(&qd0[i * NQ..(i + 1) * NQ]),
            &Torques::Zero,
            &opts,
        )
        .unwrap();
        let (a, b) = (lanes.last_state(), one.last_state());
        assert!((a.0 - b.0).norm() + (a.1 - b.1).norm() <= 1e-10);
        // the spine's relative rate is damped out (a rate of 4 rad/s at the start)
        assert!(a.1[3].abs() < 0.5, "qd_3 = {}", a.1[3]);
    }
    // without the damper's power in the book the balance would be off by the energy
    // dissipated, far more than the tolerance (1e-4 of the ~18 J scale, 2 mJ)
    let q = VecQ::from_column_slice(&q0[..NQ]);
    let v = VecQ::from_column_slice(&qd0[..NQ]);
    let tr = simulate(&m, &free, &q, &v, &Torques::Zero, &opts).unwrap();
    let e = |q: &VecQ, v: &VecQ| {
        let t = energy_terms(&m, &Kinematics::at_velocity(&m, q, v), q[3]);
        t.kinetic() + t.potential()
    };
    let (qe, ve) = tr.last_state();
    let lost = e(&q, &v) - e(&qe, &ve);
    assert!(lost > 0.3, "the damper dissipates {lost} J");
}

#[test]
fn an_overdamped_spine_bounds_the_step() {
    // k_s = 0: the damper's rate c_s / J alone (J ~ 0.077 kg m^2 in flight); h c_s / J >
    // 0.25 is refused, naming it
    let m = Model::new(RobotParams {
        c_s: 500.0,
        ..RobotParams::bqr3()
    })
    .unwrap();
    let mut q = stance_pose();
    q[1] = 1.0;
    let opts = SimOptions {
        t_end: 0.05,
        dt: 5e-3,
        ..SimOptions::default()
    };
    let err = simulate(
        &m,
        &ConstraintSet::empty(),
        &q,
        &VecQ::zeros(),
        &Torques::Zero,
        &opts,
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("spine damper c_s = 500"), "{err}");
    let fine = SimOptions {
        dt: 1e-5,
        t_end: 0.01,
        ..opts
    };
    simulate(
        &m,
        &ConstraintSet::empty(),
        &q,
        &VecQ::zeros(),
        &Torques::Zero,
        &fine,
    )
    .unwrap();
}
