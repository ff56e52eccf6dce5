//! Physics identities of the core, checked without Python (plain `cargo test`).
//!
//! Tolerances: identities that are exact in exact arithmetic (symmetry, ID(FD(u)) = u,
//! C(q, 0) = 0) are checked to a few hundred ulps of the involved magnitudes (1e-10
//! relative); finite-difference checks to the FD truncation error (central differences
//! with eps = 1e-6: error ~ eps^2 * |third derivative| ~ 1e-8 relative).

use flexspine_core::*;

mod common;

use common::stance_pose;

/// Small deterministic generator (splitmix64) so the tests need no extra crate.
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
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
    fn vec(&mut self, lo: f64, hi: f64) -> VecQ {
        VecQ::from_fn(|_, _| self.uniform(lo, hi))
    }
}

fn model(k_s: f64) -> Model {
    let mut p = RobotParams::bqr3();
    p.k_s = k_s;
    Model::new(p).unwrap()
}

fn total_energy(m: &Model, q: &VecQ, qd: &VecQ) -> f64 {
    let e = energy_terms(m, &Kinematics::at_velocity(m, q, qd), q[3]);
    e.kinetic() + e.potential()
}

#[test]
fn mass_matrix_is_symmetric_positive_definite_and_matches_kinetic_energy() {
    let m = model(0.0);
    let mut rng = Rng(1);
    for _ in 0..200 {
        let q = rng.vec(-3.0, 3.0);
        let qd = rng.vec(-5.0, 5.0);
        let mm = mass_matrix(&m, &Kinematics::at(&m, &q));
        assert!(
            (mm - mm.transpose()).abs().max() == 0.0,
            "M must be exactly symmetric"
        );
        let eig = mm.symmetric_eigenvalues();
        assert!(
            eig.min() > 0.0,
            "M must be positive definite, min eigenvalue {}",
            eig.min()
        );
        // T = 1/2 qd^T M qd, against T summed body by body from velocities.
        let t = energy_terms(&m, &Kinematics::at_velocity(&m, &q, &qd), q[3]).kinetic();
        let tm = 0.5 * (qd.transpose() * mm * qd)[(0, 0)];
        assert!(
            (t - tm).abs() <= 1e-12 * t.max(1.0),
            "T {t} vs qd'Mqd/2 {tm}"
        );
        assert!((mm[(0, 0)] - 40.44).abs() < 1e-12);
    }
}

#[test]
fn coriolis_vanishes_at_rest_and_matches_christoffel_symbols_of_m() {
    let m = model(0.0);
    let mut rng = Rng(2);
    let eps = 1e-6;
    for _ in 0..20 {
        let q = rng.vec(-3.0, 3.0);
        let qd = rng.vec(-3.0, 3.0);
        assert_eq!(coriolis(&m, &q, &VecQ::zeros()).abs().max(), 0.0);
        // C_i = sum_jk (dM_ij/dq_k - 1/2 dM_jk/dq_i) qd_j qd_k by central differences of M.
        let dm: Vec<MatQ> = (0..NQ)
            .map(|k| {
                let mut qp = q;
                let mut qm = q;
                qp[k] += eps;
                qm[k] -= eps;
                (mass_matrix(&m, &Kinematics::at(&m, &qp))
                    - mass_matrix(&m, &Kinematics::at(&m, &qm)))
                    / (2.0 * eps)
            })
            .collect();
        let mut c = VecQ::zeros();
        for i in 0..NQ {
            for j in 0..NQ {
                for k in 0..NQ {
                    c[i] += (dm[k][(i, j)] - 0.5 * dm[i][(j, k)]) * qd[j] * qd[k];
                }
            }
        }
        let cr = coriolis(&m, &q, &qd);
        assert!(
            (c - cr).abs().max() < 1e-7 * cr.abs().max().max(1.0),
            "C mismatch {}",
            (c - cr).abs().max()
        );
    }
}

#[test]
fn gravity_is_the_gradient_of_the_potential_including_the_spring() {
    let m = model(120.0);
    let mut rng = Rng(3);
    let eps = 1e-6;
    for _ in 0..50 {
        let q = rng.vec(-3.0, 3.0);
        let g = gravity(&m, &q);
        for k in 0..NQ {
            let mut qp = q;
            let mut qm = q;
            qp[k] += eps;
            qm[k] -= eps;
            let v = |x: &VecQ| energy_terms(&m, &Kinematics::at(&m, x), x[3]).potential();
            let fd = (v(&qp) - v(&qm)) / (2.0 * eps);
            assert!(
                (fd - g[k]).abs() < 1e-6 * g.abs().max(),
                "G[{k}] {} vs dV/dq {fd}",
                g[k]
            );
        }
    }
}

#[test]
fn toe_jacobian_and_jdot_qd_match_finite_differences() {
    let m = model(0.0);
    let mut rng = Rng(4);
    let eps = 1e-6;
    for _ in 0..50 {
        let q = rng.vec(-3.0, 3.0);
        let qd = rng.vec(-3.0, 3.0);
        let mut kin = Kinematics::at_velocity(&m, &q, &qd);
        kin.update_accelerations(&m, &VecQ::zeros());
        for t in 0..NTOE {
            let j = kin.toe_jacobian(&m, t);
            for k in 0..NQ {
                let (mut qp, mut qm) = (q, q);
                qp[k] += eps;
                qm[k] -= eps;
                let fd =
                    (Kinematics::at(&m, &qp).toe[t] - Kinematics::at(&m, &qm).toe[t]) / (2.0 * eps);
                assert!((fd - j.column(k)).norm() < 1e-8);
            }
            // Jdot qd = d/dt (J qd) at fixed qd along q + s qd.
            let (qp, qm) = (q + qd * eps, q - qd * eps);
            let jp = Kinematics::at(&m, &qp).toe_jacobian(&m, t) * qd;
            let jm = Kinematics::at(&m, &qm).toe_jacobian(&m, t) * qd;
            let fd = (jp - jm) / (2.0 * eps);
            assert!((fd - kin.a_toe[t]).norm() < 1e-6 * fd.norm().max(1.0));
        }
    }
}

#[test]
fn inverse_dynamics_of_forward_dynamics_returns_the_torques() {
    let m = model(40.0);
    let mut rng = Rng(5);
    for _ in 0..200 {
        let q = rng.vec(-3.0, 3.0);
        let qd = rng.vec(-5.0, 5.0);
        let u = VecU::from_fn(|_, _| rng.uniform(-50.0, 50.0));
        let f = [V2::new(rng.uniform(-300.0, 300.0), rng.uniform(0.0, 600.0)); NTOE];
        let qdd = forward_dynamics(&m, &q, &qd, &u, Some(&f)).unwrap();
        let tau = inverse_dynamics(&m, &q, &qd, &qdd, Some(&f));
        let scale = generalized_torque(&u).abs().max().max(1.0) * 1e-10;
        assert!(
            tau.rows(0, 4).abs().max() < scale * 100.0,
            "base rows {:?}",
            tau.rows(0, 4)
        );
        assert!((tau.rows(4, 8) - u).abs().max() < scale * 100.0);
        // and M qdd + C + G - J^T f = tau directly
        let kin = Kinematics::at(&m, &q);
        let mut direct = mass_matrix(&m, &kin) * qdd + coriolis(&m, &q, &qd) + gravity(&m, &q);
        for (t, ft) in f.iter().enumerate() {
            direct -= kin.toe_jacobian(&m, t).transpose() * ft;
        }
        assert!((direct - tau).abs().max() < 1e-9 * direct.abs().max().max(1.0));
    }
}

#[test]
fn power_balance_de_dt_equals_input_power() {
    // dE/dt = qd . (B u + sum J^T lambda) for the unconstrained model with applied toe forces.
    let m = model(60.0);
    let mut rng = Rng(6);
    for _ in 0..20 {
        let q = rng.vec(-2.0, 2.0);
        let qd = rng.vec(-2.0, 2.0);
        let u = VecU::from_fn(|_, _| rng.uniform(-20.0, 20.0));
        let f = [
            V2::new(10.0, 200.0),
            V2::new(-5.0, 100.0),
            V2::zeros(),
            V2::new(1.0, 2.0),
        ];
        let qdd = forward_dynamics(&m, &q, &qd, &u, Some(&f)).unwrap();
        let kin = Kinematics::at(&m, &q);
        let mut gen = generalized_torque(&u);
        for (t, ft) in f.iter().enumerate() {
            gen += kin.toe_jacobian(&m, t).transpose() * ft;
        }
        let power = qd.dot(&gen);
        let h = 1e-6;
        let de = (total_energy(&m, &(q + qd * h + qdd * (h * h / 2.0)), &(qd + qdd * h))
            - total_energy(&m, &(q - qd * h + qdd * (h * h / 2.0)), &(qd - qdd * h)))
            / (2.0 * h);
        assert!(
            (de - power).abs() < 1e-5 * power.abs().max(1.0),
            "dE/dt {de} vs power {power}"
        );
    }
}

fn free_run(m: &Model, q0: &VecQ, qd0: &VecQ, dt: f64, t_end: f64) -> Trajectory {
    let opts = SimOptions {
        t_end,
        dt,
        ..SimOptions::default()
    };
    simulate(m, &ConstraintSet::empty(), q0, qd0, &Torques::Zero, &opts).unwrap()
}

#[test]
fn rk4_conserves_energy_and_converges_at_fourth_order() {
    let m = model(80.0);
    let mut rng = Rng(7);
    let q0 = rng.vec(-1.0, 1.0);
    let qd0 = rng.vec(-2.0, 2.0);
    let e0 = total_energy(&m, &q0, &qd0);
    let run = |dt: f64| {
        let tr = free_run(&m, &q0, &qd0, dt, 1.0);
        let mut worst: f64 = 0.0;
        for k in 0..tr.len() {
            let q = VecQ::from_column_slice(&tr.q[k * NQ..(k + 1) * NQ]);
            let qd = VecQ::from_column_slice(&tr.qd[k * NQ..(k + 1) * NQ]);
            worst = worst.max((total_energy(&m, &q, &qd) - e0).abs());
        }
        (worst / e0.abs(), tr.last_state())
    };
    let (drift, _) = run(1e-4);
    assert!(drift < 1e-10, "energy drift {drift} over 1 s at dt = 1e-4");
    // Convergence: compare with a dt/8 reference; error ratio when halving ~ 16.
    let (_, (qr, _)) = run(1e-3 / 8.0);
    let (_, (q1, _)) = run(1e-3);
    let (_, (q2, _)) = run(1e-3 / 2.0);
    let ratio = (q1 - qr).norm() / (q2 - qr).norm();
    assert!(
        ratio > 13.0 && ratio < 19.0,
        "error ratio {ratio}, expected ~16 for RK4"
    );
}

#[test]
fn free_flight_keeps_horizontal_and_angular_momentum() {
    let m = model(50.0);
    let mut rng = Rng(8);
    let q0 = rng.vec(-1.0, 1.0);
    let qd0 = rng.vec(-3.0, 3.0);
    let tr = free_run(&m, &q0, &qd0, 1e-4, 0.5);
    let mom = |k: usize| {
        let q = VecQ::from_column_slice(&tr.q[k * NQ..(k + 1) * NQ]);
        let qd = VecQ::from_column_slice(&tr.qd[k * NQ..(k + 1) * NQ]);
        momentum(&m, &Kinematics::at_velocity(&m, &q, &qd))
    };
    let (p0, l0) = mom(0);
    let t_end = tr.t[tr.len() - 1];
    for k in (0..tr.len()).step_by(100) {
        let (p, l) = mom(k);
        assert!((p.x - p0.x).abs() < 1e-9 * p0.norm().max(1.0));
        // vertical momentum changes by -m g t exactly
        let expect = p0.y - m.total_mass() * m.params.g * tr.t[k];
        assert!((p.y - expect).abs() < 1e-9 * expect.abs().max(1.0));
        assert!(
            (l - l0).abs() < 1e-9 * l0.abs().max(1.0),
            "L {l} vs {l0} at t = {}",
            tr.t[k]
        );
    }
    assert!((t_end - 0.5).abs() < 1e-12);
}

#[test]
fn held_toes_drift_less_than_a_nanometre_and_locks_hold() {
    let m = model(30.0);
    let q0 = stance_pose();
    let kin = Kinematics::at(&m, &q0);
    let (p_bl, p_br) = (kin.toe[2], kin.toe[3]);
    let mut items = vec![
        Constraint::Toe {
            toe: 2,
            point: p_bl,
        },
        Constraint::Toe {
            toe: 3,
            point: p_br,
        },
    ];
    for d in 4..8 {
        items.push(Constraint::Lock {
            dof: d,
            angle: q0[d],
        });
    }
    items.push(Constraint::Path {
        dof: 3,
        path: JointPath::Harmonic {
            offset: 0.0,
            amplitude: -0.3,
            omega: 10.0,
            phase: 0.0,
        },
    });
    let set = ConstraintSet::new(items).unwrap();
    let torques = Torques::table(
        vec![0.0, 0.3],
        vec![
            [0.0, 0.0, 0.0, 0.0, 30.0, 10.0, 30.0, 10.0],
            [0.0, 0.0, 0.0, 0.0, -20.0, 5.0, -20.0, 5.0],
        ],
    )
    .unwrap();
    // Both drift controls: projection (default, round-off) and Baumgarte alone (RK4's
    // truncation error of the constraint, ~1e-12 at dt = 1e-4).
    for (project, bound) in [(true, 1e-13), (false, 1e-9)] {
        let opts = SimOptions {
            t_end: 0.3,
            dt: 1e-4,
            project,
            ..SimOptions::default()
        };
        let tr = simulate(&m, &set, &q0, &VecQ::zeros(), &torques, &opts).unwrap();
        let mut worst: f64 = 0.0;
        let mut worst_lock: f64 = 0.0;
        let mut worst_path: f64 = 0.0;
        for k in 0..tr.len() {
            let q = VecQ::from_column_slice(&tr.q[k * NQ..(k + 1) * NQ]);
            let kin = Kinematics::at(&m, &q);
            worst = worst
                .max((kin.toe[2] - p_bl).norm())
                .max((kin.toe[3] - p_br).norm());
            for d in 4..8 {
                worst_lock = worst_lock.max((q[d] - q0[d]).abs());
            }
            worst_path = worst_path.max((q[3] - (-0.3 * (10.0 * tr.t[k]).cos())).abs());
        }
        assert!(
            worst < bound,
            "toe drift {worst} m over 0.3 s (project = {project})"
        );
        assert!(
            worst_lock < bound,
            "lock drift {worst_lock} rad (project = {project})"
        );
        assert!(
            worst_path < bound,
            "path error {worst_path} rad (project = {project})"
        );
        // Multipliers are the ground forces: the two toes carry (almost) symmetric loads here.
        let n = tr.len() - 1;
        let mu = &tr.multipliers[n * tr.rows..(n + 1) * tr.rows];
        assert!(
            (mu[0] - mu[2]).abs() < 1e-6 * mu[1].abs()
                && (mu[1] - mu[3]).abs() < 1e-6 * mu[1].abs()
        );
    }
}

#[test]
fn touchdown_fires_only_after_the_toe_left_the_ground() {
    // A toe starting exactly on the ground (round-off below or above) and moving down
    // does not end the phase; after it rose above the clearance and came back, it does.
    let m = model(0.0);
    let mut q0 = stance_pose();
    for d in 3..NQ {
        q0[d] = stance_pose()[d];
    }
    let kin = Kinematics::at(&m, &q0);
    let lowest = kin.toe.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
    q0[1] -= lowest - 1e-13; // lowest toe 1e-13 above the ground (a toe just released)
    let set = ConstraintSet::new(
        (3..NQ)
            .map(|d| Constraint::Lock {
                dof: d,
                angle: q0[d],
            })
            .collect(),
    )
    .unwrap();
    let opts = SimOptions {
        t_end: 0.05,
        dt: 1e-3,
        touchdown: true,
        ..SimOptions::default()
    };
    let mut qd0 = VecQ::zeros();
    qd0[1] = -0.01;
    let tr = simulate(&m, &set, &q0, &qd0, &Torques::Zero, &opts).unwrap();
    assert_eq!(
        tr.event.kind,
        EventKind::End,
        "a toe on the ground moving down is not a new touchdown"
    );
    // thrown upwards: leaves the ground, lands again at t = 2 v / g
    qd0[1] = 1.0;
    q0[1] -= 2e-13; // 1e-13 below the ground
    let opts = SimOptions {
        t_end: 1.0,
        dt: 1e-3,
        touchdown: true,
        ..SimOptions::default()
    };
    let tr = simulate(&m, &set, &q0, &qd0, &Torques::Zero, &opts).unwrap();
    assert_eq!(tr.event.kind, EventKind::Touchdown);
    assert!(
        (tr.event.t - 2.0 / m.params.g).abs() < 1e-9,
        "landed at {}",
        tr.event.t
    );
}

#[test]
fn energy_balance_closes_with_constraint_work() {
    // With held toes (no work), locked joints (no work) and torques, dE = work of u.
    let m = model(30.0);
    let q0 = stance_pose();
    let kin = Kinematics::at(&m, &q0);
    let mut items = vec![
        Constraint::Toe {
            toe: 2,
            point: kin.toe[2],
        },
        Constraint::Toe {
            toe: 3,
            point: kin.toe[3],
        },
    ];
    for d in 3..8 {
        items.push(Constraint::Lock {
            dof: d,
            angle: q0[d],
        });
    }
    let set = ConstraintSet::new(items).unwrap();
    let u = VecU::from_column_slice(&[0.0, 0.0, 0.0, 0.0, 40.0, 15.0, 40.0, 15.0]);
    let opts = SimOptions {
        t_end: 0.1,
        dt: 1e-4,
        ..SimOptions::default()
    };
    let tr = simulate(&m, &set, &q0, &VecQ::zeros(), &Torques::Constant(u), &opts).unwrap();
    let mut work = 0.0;
    let n = tr.len();
    let e = |k: usize| {
        total_energy(
            &m,
            &VecQ::from_column_slice(&tr.q[k * NQ..(k + 1) * NQ]),
            &VecQ::from_column_slice(&tr.qd[k * NQ..(k + 1) * NQ]),
        )
    };
    let power = |k: usize| {
        (0..NU)
            .map(|j| tr.u[k * NU + j] * tr.qd[k * NQ + 4 + j])
            .sum::<f64>()
    };
    for k in 1..n {
        work += 0.5 * (power(k) + power(k - 1)) * (tr.t[k] - tr.t[k - 1]);
    }
    let de = e(n - 1) - e(0);
    assert!(
        (de - work).abs() < 1e-6 * work.abs().max(1.0),
        "dE {de} vs work {work}"
    );
}

#[test]
fn redundant_and_malformed_constraint_sets_are_errors_not_panics() {
    let m = model(0.0);
    let q0 = stance_pose();
    // same toe twice
    assert!(matches!(
        ConstraintSet::new(vec![
            Constraint::Toe {
                toe: 2,
                point: V2::zeros()
            },
            Constraint::Toe {
                toe: 2,
                point: V2::zeros()
            }
        ]),
        Err(Error::InvalidConstraint(_))
    ));
    assert!(matches!(
        ConstraintSet::new(vec![Constraint::Lock {
            dof: 12,
            angle: 0.0
        }]),
        Err(Error::InvalidConstraint(_))
    ));
    assert!(matches!(
        ConstraintSet::new(vec![Constraint::Toe {
            toe: 4,
            point: V2::zeros()
        }]),
        Err(Error::InvalidConstraint(_))
    ));
    // toe held while both its leg joints and the whole trunk are locked: 2 + 2 + 1 + ... dependent rows
    let kin = Kinematics::at(&m, &q0);
    let set = ConstraintSet::new(vec![
        Constraint::Toe {
            toe: 2,
            point: kin.toe[2],
        },
        Constraint::Lock {
            dof: 0,
            angle: q0[0],
        },
        Constraint::Lock {
            dof: 1,
            angle: q0[1],
        },
        Constraint::Lock {
            dof: 2,
            angle: q0[2],
        },
        Constraint::Lock {
            dof: 8,
            angle: q0[8],
        },
        Constraint::Lock {
            dof: 9,
            angle: q0[9],
        },
    ])
    .unwrap();
    let r = constrained_dynamics(&m, &set, 0.0, &q0, &VecQ::zeros(), &VecU::zeros(), 0.0);
    assert!(matches!(r, Err(Error::SingularConstraints(_))), "{r:?}");
    // a stretched leg (knee 0) with the toe held and the base locked: singular too
    let mut q = q0;
    q[9] = 0.0;
    let kin = Kinematics::at(&m, &q);
    let set = ConstraintSet::new(vec![
        Constraint::Toe {
            toe: 2,
            point: kin.toe[2],
        },
        Constraint::Lock {
            dof: 0,
            angle: q[0],
        },
        Constraint::Lock {
            dof: 1,
            angle: q[1],
        },
        Constraint::Lock {
            dof: 2,
            angle: q[2],
        },
    ])
    .unwrap();
    assert!(matches!(
        constrained_dynamics(&m, &set, 0.0, &q, &VecQ::zeros(), &VecU::zeros(), 0.0),
        Err(Error::SingularConstraints(_))
    ));
    // non-finite input and bad options
    let mut bad = q0;
    bad[3] = f64::NAN;
    let opts = SimOptions {
        t_end: 0.01,
        ..SimOptions::default()
    };
    assert!(matches!(
        simulate(
            &m,
            &ConstraintSet::empty(),
            &bad,
            &VecQ::zeros(),
            &Torques::Zero,
            &opts
        ),
        Err(Error::InvalidArgument { .. })
    ));
    let opts = SimOptions {
        t_end: 0.0,
        ..SimOptions::default()
    };
    assert!(simulate(
        &m,
        &ConstraintSet::empty(),
        &q0,
        &VecQ::zeros(),
        &Torques::Zero,
        &opts
    )
    .is_err());
    assert!(Torques::table(vec![0.0, 0.0], vec![[0.0; NU]; 2]).is_err());
    let mut p = RobotParams::bqr3();
    p.m1 = -1.0;
    assert!(matches!(
        Model::new(p),
        Err(Error::InvalidParameter { name: "m1", .. })
    ));
}

#[test]
fn touchdown_event_lands_on_the_ground() {
    let m = model(0.0);
    let mut q0 = stance_pose();
    q0[1] = 1.2; // well above the ground
    let mut items = vec![];
    for d in 3..NQ {
        items.push(Constraint::Lock {
            dof: d,
            angle: q0[d],
        });
    }
    let set = ConstraintSet::new(items).unwrap();
    let opts = SimOptions {
        t_end: 2.0,
        dt: 1e-3,
        touchdown: true,
        ..SimOptions::default()
    };
    let tr = simulate(&m, &set, &q0, &VecQ::zeros(), &Torques::Zero, &opts).unwrap();
    assert_eq!(tr.event.kind, EventKind::Touchdown);
    let (q, _) = tr.last_state();
    let kin = Kinematics::at(&m, &q);
    let toe = tr.event.toe.unwrap();
    assert!(
        kin.toe[toe].y.abs() < 1e-12,
        "toe height at touchdown {}",
        kin.toe[toe].y
    );
    // free fall: lowest toe height h0 reached at t = sqrt(2 h0 / g)
    let kin0 = Kinematics::at(&m, &q0);
    let h0 = kin0.toe.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
    let expect = (2.0 * h0 / m.params.g).sqrt();
    assert!(
        (tr.event.t - expect).abs() < 1e-9,
        "touchdown at {} vs {expect}",
        tr.event.t
    );
}

#[test]
fn liftoff_event_when_the_normal_force_vanishes() {
    // Hold one toe and pull the robot up with strong hip/knee torques: lambda_y falls to 0.
    let m = model(0.0);
    let q0 = stance_pose();
    let kin = Kinematics::at(&m, &q0);
    let mut items = vec![Constraint::Toe {
        toe: 2,
        point: kin.toe[2],
    }];
    for d in 3..8 {
        items.push(Constraint::Lock {
            dof: d,
            angle: q0[d],
        });
    }
    items.push(Constraint::Lock {
        dof: 10,
        angle: q0[10],
    });
    items.push(Constraint::Lock {
        dof: 11,
        angle: q0[11],
    });
    let set = ConstraintSet::new(items).unwrap();
    let opts = SimOptions {
        t_end: 2.0,
        dt: 1e-4,
        liftoff: true,
        ..SimOptions::default()
    };
    let tr = simulate(&m, &set, &q0, &VecQ::zeros(), &Torques::Zero, &opts).unwrap();
    assert_eq!(
        tr.event.kind,
        EventKind::Liftoff,
        "the unpowered robot falls and pulls on the toe"
    );
    let n = tr.len() - 1;
    let lam_y = tr.multipliers[n * tr.rows + 1];
    assert!(lam_y.abs() < 1e-6, "normal force at lift-off {lam_y}");
}

#[test]
fn impact_projects_velocities_keeps_momentum_and_loses_energy() {
    let m = model(0.0);
    let mut rng = Rng(9);
    let q = stance_pose();
    let qd = rng.vec(-2.0, 2.0);
    let set = ConstraintSet::new(
        (3..NQ)
            .map(|d| Constraint::Lock {
                dof: d,
                angle: q[d],
            })
            .collect(),
    )
    .unwrap();
    let (qp, _) = impact(&m, &set, 0.0, &q, &qd).unwrap();
    for d in 3..NQ {
        assert!(qp[d].abs() < 1e-12);
    }
    let k0 = Kinematics::at_velocity(&m, &q, &qd);
    let k1 = Kinematics::at_velocity(&m, &q, &qp);
    let (p0, l0) = momentum(&m, &k0);
    let (p1, l1) = momentum(&m, &k1);
    assert!((p0 - p1).norm() < 1e-10 && (l0 - l1).abs() < 1e-10);
    let t0 = energy_terms(&m, &k0, q[3]).kinetic();
    let t1 = energy_terms(&m, &k1, q[3]).kinetic();
    assert!(t1 < t0);
}

#[test]
fn velocity_product_accelerations_equal_the_general_update_at_zero_qdd() {
    let m = model(0.0);
    let mut rng = Rng(10);
    for _ in 0..100 {
        let q = rng.vec(-3.0, 3.0);
        let qd = rng.vec(-5.0, 5.0);
        let mut a = Kinematics::at_velocity(&m, &q, &qd);
        let mut b = a;
        a.update_accelerations(&m, &VecQ::zeros());
        b.update_velocity_product_accelerations(&m);
        for k in 0..NB {
            assert!((a.a_com[k] - b.a_com[k]).norm() <= 1e-13 * a.a_com[k].norm().max(1.0));
            assert!(
                (a.a_origin[k] - b.a_origin[k]).norm() <= 1e-13 * a.a_origin[k].norm().max(1.0)
            );
            assert_eq!(b.alpha[k], 0.0);
        }
        for t in 0..NTOE {
            assert!((a.a_toe[t] - b.a_toe[t]).norm() <= 1e-13 * a.a_toe[t].norm().max(1.0));
        }
    }
}

#[test]
fn fused_lanes_kernel_matches_the_scalar_m_c_g() {
    // dynamics_terms_batch (LANES states at a time, G from M's first moments, C from the
    // centripetal sweep) against mass_matrix, coriolis and gravity one state at a time;
    // the sums are grouped differently, so round-off: 1e-13 relative.
    let m = model(75.0);
    let mut rng = Rng(11);
    for n in [1usize, 3, 4, 5, 9, 300] {
        let q: Vec<f64> = (0..n * NQ).map(|_| rng.uniform(-3.0, 3.0)).collect();
        let qd: Vec<f64> = (0..n * NQ).map(|_| rng.uniform(-5.0, 5.0)).collect();
        // NaN-filled outputs: every entry must be written (the structural zeros too)
        let (mut mo, mut co, mut go) = (
            vec![f64::NAN; n * NQ * NQ],
            vec![f64::NAN; n * NQ],
            vec![f64::NAN; n * NQ],
        );
        batch::dynamics_terms_batch(&m, &q, &qd, &mut mo, &mut co, &mut go).unwrap();
        for i in 0..n {
            let qi = VecQ::from_column_slice(&q[i * NQ..(i + 1) * NQ]);
            let vi = VecQ::from_column_slice(&qd[i * NQ..(i + 1) * NQ]);
            let mm = mass_matrix(&m, &Kinematics::at(&m, &qi));
            let (c, g) = (coriolis(&m, &qi, &vi), gravity(&m, &qi));
            let mb = MatQ::from_column_slice(&mo[i * NQ * NQ..(i + 1) * NQ * NQ]);
            let cb = VecQ::from_column_slice(&co[i * NQ..(i + 1) * NQ]);
            let gb = VecQ::from_column_slice(&go[i * NQ..(i + 1) * NQ]);
            assert!(
                (mb - mm).norm() <= 1e-13 * mm.norm(),
                "M, n = {n}, state {i}"
            );
            assert!(
                (cb - c).norm() <= 1e-13 * c.norm().max(1.0),
                "C, n = {n}, state {i}: {}",
                (cb - c).norm()
            );
            assert!((gb - g).norm() <= 1e-13 * g.norm(), "G, n = {n}, state {i}");
            assert_eq!(mb, mb.transpose());
        }
    }
}

#[test]
fn batch_functions_return_an_error_for_mismatched_rows() {
    // more output rows than input rows used to index past the input (a panic)
    let m = model(0.0);
    let q = vec![0.0; 2 * NQ];
    let mut out = vec![0.0; 3 * NQ];
    assert!(matches!(
        batch::gravity_batch(&m, &q, &mut out),
        Err(Error::InvalidArgument { .. })
    ));
    assert!(matches!(
        batch::coriolis_batch(&m, &q, &q[..NQ], &mut out[..2 * NQ]),
        Err(Error::InvalidArgument { .. })
    ));
    let mut mm = vec![0.0; 3 * NQ * NQ];
    assert!(batch::mass_matrix_batch(&m, &q, &mut mm).is_err());
    assert!(batch::inverse_dynamics_batch(&m, &q, &q, &q, None, &mut out).is_err());
    assert!(batch::forward_dynamics_batch(&m, &q, &q, &[0.0; 2 * NU], None, &mut out).is_err());
    let (mut c, mut g) = (vec![0.0; 3 * NQ], vec![0.0; 2 * NQ]);
    assert!(batch::dynamics_terms_batch(&m, &q, &q, &mut mm, &mut c, &mut g).is_err());
    assert!(batch::simulate_batch(
        &m,
        &ConstraintSet::empty(),
        &q,
        &q[..NQ],
        &Torques::Zero,
        &SimOptions::default()
    )[0]
    .is_err());
    // matching rows work, and a failing row of a stack is named
    let mut out = vec![0.0; 2 * NQ];
    assert!(batch::gravity_batch(&m, &q, &mut out).is_ok());
    let mut u = vec![0.0; 2 * NU];
    u[NU] = 1e308;
    u[NU + 1] = -1e308;
    let qs: Vec<f64> = stance_pose()
        .iter()
        .chain(stance_pose().iter())
        .copied()
        .collect();
    let r = batch::forward_dynamics_batch(&m, &qs, &[0.0; 2 * NQ], &u, None, &mut out);
    assert!(r.is_ok() || matches!(r, Err(Error::InRow { row: 1, .. })));
}

#[test]
fn simulate_refuses_a_start_state_off_its_constraints() {
    let m = model(0.0);
    let q0 = stance_pose();
    let kin = Kinematics::at(&m, &q0);
    let far = ConstraintSet::new(vec![Constraint::Toe {
        toe: 2,
        point: kin.toe[2] + V2::new(5.0, 0.0),
    }])
    .unwrap();
    let opts = SimOptions {
        t_end: 0.01,
        dt: 1e-3,
        ..SimOptions::default()
    };
    match simulate(&m, &far, &q0, &VecQ::zeros(), &Torques::Zero, &opts) {
        Err(Error::ConstraintViolated {
            what: "q0", error, ..
        }) => assert!((error - 5.0).abs() < 1e-12),
        r => panic!("expected ConstraintViolated, got {r:?}"),
    }
    let on = ConstraintSet::new(vec![Constraint::Toe {
        toe: 2,
        point: kin.toe[2],
    }])
    .unwrap();
    let mut qd0 = VecQ::zeros();
    qd0[1] = -0.5;
    assert!(matches!(
        simulate(&m, &on, &q0, &qd0, &Torques::Zero, &opts),
        Err(Error::ConstraintViolated { what: "qd0", .. })
    ));
    // a tolerance that accepts the start error lets the first projection remove it
    let near = ConstraintSet::new(vec![Constraint::Toe {
        toe: 2,
        point: kin.toe[2] + V2::new(1e-4, 0.0),
    }])
    .unwrap();
    assert!(matches!(
        simulate(&m, &near, &q0, &VecQ::zeros(), &Torques::Zero, &opts),
        Err(Error::ConstraintViolated { .. })
    ));
    let opts = SimOptions {
        constraint_tolerance: 1e-3,
        ..opts
    };
    let r = simulate(&m, &near, &q0, &VecQ::zeros(), &Torques::Zero, &opts);
    assert!(r.is_ok(), "{r:?}");
}

#[test]
fn liftoff_fires_at_t0_when_the_ground_already_pulls() {
    // gravity upwards: the held toes must be pulled down from the start
    let mut p = RobotParams::bqr3();
    p.g = -9.81;
    let m = Model::new(p).unwrap();
    let q0 = stance_pose();
    let kin = Kinematics::at(&m, &q0);
    let mut items = vec![
        Constraint::Toe {
            toe: 2,
            point: kin.toe[2],
        },
        Constraint::Toe {
            toe: 3,
            point: kin.toe[3],
        },
    ];
    for d in 3..8 {
        items.push(Constraint::Lock {
            dof: d,
            angle: q0[d],
        });
    }
    let set = ConstraintSet::new(items).unwrap();
    let opts = SimOptions {
        t_end: 0.1,
        dt: 1e-3,
        liftoff: true,
        ..SimOptions::default()
    };
    let tr = simulate(&m, &set, &q0, &VecQ::zeros(), &Torques::Zero, &opts).unwrap();
    assert_eq!(tr.event.kind, EventKind::Liftoff);
    assert_eq!(tr.event.t, 0.0);
    assert_eq!(tr.len(), 1);
    assert!(tr.multipliers[1] < 0.0 || tr.multipliers[3] < 0.0);
}

#[test]
fn energy_balance_and_range_checks_stop_a_diverging_run() {
    // the step guard refuses a spring too stiff for the step, giving the largest stable one
    let m = model(1e6);
    let mut q0 = VecQ::zeros();
    q0[3] = 0.1;
    let opts = SimOptions {
        t_end: 0.1,
        dt: 1e-3,
        ..SimOptions::default()
    };
    match simulate(
        &m,
        &ConstraintSet::empty(),
        &q0,
        &VecQ::zeros(),
        &Torques::Zero,
        &opts,
    ) {
        Err(Error::InvalidArgument { name, message }) => assert!(
            name == "dt" && message.contains("largest stable dt"),
            "{message}"
        ),
        r => panic!("expected the step guard, got {r:?}"),
    }
    // without the guard's help (the spin starts slow, torques spin it up far beyond what
    // the step resolves) the energy balance or the range check ends the run
    let m = model(0.0);
    let torques = Torques::Constant(VecU::from_element(1e7));
    let opts = SimOptions {
        t_end: 1.0,
        dt: 1e-3,
        ..SimOptions::default()
    };
    let r = simulate(
        &m,
        &ConstraintSet::empty(),
        &stance_pose(),
        &VecQ::zeros(),
        &torques,
        &opts,
    );
    assert!(
        matches!(r, Err(Error::Unstable { .. }) | Err(Error::Diverged { .. })),
        "{r:?}"
    );
}

fn random_rows(rng: &mut Rng, n: usize, width: usize, lo: f64, hi: f64) -> Vec<f64> {
    (0..n * width).map(|_| rng.uniform(lo, hi)).collect()
}

#[test]
fn lanes_inverse_dynamics_matches_the_scalar_rnea() {
    // inverse_dynamics_batch (LANES states at a time) against inverse_dynamics one state
    // at a time, with and without toe forces, at counts with remainders: 1e-13 relative.
    let m = model(75.0);
    let mut rng = Rng(21);
    for n in [1usize, 2, 3, 4, 5, 7, 9, 300] {
        let q = random_rows(&mut rng, n, NQ, -3.0, 3.0);
        let qd = random_rows(&mut rng, n, NQ, -5.0, 5.0);
        let qdd = random_rows(&mut rng, n, NQ, -20.0, 20.0);
        let f = random_rows(&mut rng, n, 2 * NTOE, -300.0, 300.0);
        for forces in [None, Some(&f[..])] {
            let mut out = vec![f64::NAN; n * NQ];
            batch::inverse_dynamics_batch(&m, &q, &qd, &qdd, forces, &mut out).unwrap();
            for i in 0..n {
                let r = |x: &[f64]| VecQ::from_column_slice(&x[i * NQ..(i + 1) * NQ]);
                let tf = forces
                    .map(|f| [0, 1, 2, 3].map(|t| V2::new(f[i * 8 + 2 * t], f[i * 8 + 2 * t + 1])));
                let tau = inverse_dynamics(&m, &r(&q), &r(&qd), &r(&qdd), tf.as_ref());
                let err = (r(&out) - tau).norm();
                assert!(
                    err <= 1e-13 * tau.norm().max(1.0),
                    "n = {n}, state {i}, forces {}: {err}",
                    forces.is_some()
                );
            }
        }
    }
}

#[test]
fn lanes_forward_dynamics_matches_the_scalar_solve() {
    // forward_dynamics_batch (M, C, G and the L^T D L in lanes) against forward_dynamics
    // one state at a time. Both solve M qdd = rhs with the same factorisation order; the
    // inputs of the solve agree to 1e-13 relative, the solution to that times M's
    // condition number (below 1e4 at these states): 1e-10 relative. Each result is also
    // checked against its own residual M qdd - rhs.
    let m = model(75.0);
    let mut rng = Rng(22);
    for n in [1usize, 2, 3, 4, 5, 7, 9, 300] {
        let q = random_rows(&mut rng, n, NQ, -3.0, 3.0);
        let qd = random_rows(&mut rng, n, NQ, -5.0, 5.0);
        let u = random_rows(&mut rng, n, NU, -50.0, 50.0);
        let f = random_rows(&mut rng, n, 2 * NTOE, -300.0, 300.0);
        for forces in [None, Some(&f[..])] {
            let mut out = vec![f64::NAN; n * NQ];
            batch::forward_dynamics_batch(&m, &q, &qd, &u, forces, &mut out).unwrap();
            for i in 0..n {
                let r = |x: &[f64]| VecQ::from_column_slice(&x[i * NQ..(i + 1) * NQ]);
                let ui = VecU::from_column_slice(&u[i * NU..(i + 1) * NU]);
                let tf = forces
                    .map(|f| [0, 1, 2, 3].map(|t| V2::new(f[i * 8 + 2 * t], f[i * 8 + 2 * t + 1])));
                let qdd = forward_dynamics(&m, &r(&q), &r(&qd), &ui, tf.as_ref()).unwrap();
                let err = (r(&out) - qdd).norm();
                assert!(
                    err <= 1e-10 * qdd.norm().max(1.0),
                    "n = {n}, state {i}, forces {}: {err}",
                    forces.is_some()
                );
                // the lanes' qdd satisfies eq. 8: inverse dynamics gives back B u
                let tau = inverse_dynamics(&m, &r(&q), &r(&qd), &r(&out), tf.as_ref());
                let res = (tau - generalized_torque(&ui)).norm();
                assert!(res <= 1e-9 * tau.norm().max(1.0), "residual {res}");
            }
        }
    }
}

#[test]
fn lanes_forward_dynamics_reports_the_failing_state() {
    // a state whose M cannot be factored (NaN here, which the Python boundary rejects
    // earlier) fails with the scalar path's error, for the lowest such row
    let m = model(0.0);
    let mut rng = Rng(23);
    let n = 9;
    let mut q = random_rows(&mut rng, n, NQ, -3.0, 3.0);
    let qd = random_rows(&mut rng, n, NQ, -5.0, 5.0);
    let u = random_rows(&mut rng, n, NU, -50.0, 50.0);
    q[5 * NQ + 4] = f64::NAN;
    q[7 * NQ + 2] = f64::NAN;
    let mut out = vec![0.0; n * NQ];
    let err = batch::forward_dynamics_batch(&m, &q, &qd, &u, None, &mut out).unwrap_err();
    let r = |x: &[f64], i: usize| VecQ::from_column_slice(&x[i * NQ..(i + 1) * NQ]);
    let scalar = forward_dynamics(
        &m,
        &r(&q, 5),
        &r(&qd, 5),
        &VecU::from_column_slice(&u[5 * NU..6 * NU]),
        None,
    )
    .unwrap_err();
    // the batch names the failing state (its index in the stack) around the scalar error
    match err {
        Error::InRow { row, error } => {
            assert_eq!(row, 5);
            assert_eq!(*error, scalar);
        }
        e => panic!("expected the error of state 5, got {e:?}"),
    }
}

#[test]
fn lanes_kernels_give_the_same_bits_in_both_builds() {
    // the AVX2 build of the four-state kernels (chosen at run time) only widens the
    // vectors: the results are bit-identical to the baseline x86-64 build
    let m = model(75.0);
    let mut rng = Rng(24);
    let n = 13;
    let q = random_rows(&mut rng, n, NQ, -3.0, 3.0);
    let qd = random_rows(&mut rng, n, NQ, -5.0, 5.0);
    let qdd = random_rows(&mut rng, n, NQ, -20.0, 20.0);
    let u = random_rows(&mut rng, n, NU, -50.0, 50.0);
    let f = random_rows(&mut rng, n, 2 * NTOE, -300.0, 300.0);
    let run = || {
        let (mut mo, mut co, mut go) =
            (vec![0.0; n * NQ * NQ], vec![0.0; n * NQ], vec![0.0; n * NQ]);
        batch::dynamics_terms_batch(&m, &q, &qd, &mut mo, &mut co, &mut go).unwrap();
        let mut id = vec![0.0; n * NQ];
        batch::inverse_dynamics_batch(&m, &q, &qd, &qdd, Some(&f), &mut id).unwrap();
        let mut fd = vec![0.0; n * NQ];
        batch::forward_dynamics_batch(&m, &q, &qd, &u, Some(&f), &mut fd).unwrap();
        [mo, co, go, id, fd].map(|v| v.iter().map(|x| x.to_bits()).collect::<Vec<u64>>())
    };
    let default = lanes::wide_vectors();
    lanes::set_wide_vectors(false);
    let baseline = run();
    let wide = lanes::set_wide_vectors(true);
    let widest = run();
    lanes::set_wide_vectors(default);
    assert_eq!(baseline, widest, "AVX2 build used: {wide}");
}

/// The KKT system solved densely by nalgebra's LU (the reference for the solver that
/// eliminates the joint rows): returns (qdd, multipliers).
fn dense_kkt(
    m: &Model,
    set: &ConstraintSet,
    t: f64,
    q: &VecQ,
    qd: &VecQ,
    tau: &VecQ,
    w: f64,
) -> (VecQ, Vec<f64>) {
    let mut kin = Kinematics::at_velocity(m, q, qd);
    kin.update_velocity_product_accelerations(m);
    let mm = mass_matrix(m, &kin);
    let h = coriolis(m, q, qd) + gravity(m, q);
    let mut rows = constraints::ConstraintRows::default();
    set.evaluate(m, &kin, t, q, qd, &mut rows);
    let n = rows.n;
    let mut k = nalgebra::DMatrix::<f64>::zeros(NQ + n, NQ + n);
    let mut b = nalgebra::DVector::<f64>::zeros(NQ + n);
    for i in 0..NQ {
        for j in 0..NQ {
            k[(i, j)] = mm[(i, j)];
        }
        b[i] = tau[i] - h[i];
    }
    for r in 0..n {
        for c in 0..NQ {
            k[(NQ + r, c)] = rows.a[(r, c)];
            k[(c, NQ + r)] = -rows.a[(r, c)];
        }
        b[NQ + r] = rows.acc[r] - 2.0 * w * rows.err_rate[r] - w * w * rows.err[r];
    }
    let x = k.lu().solve(&b).expect("regular KKT system");
    (
        VecQ::from_fn(|i, _| x[i]),
        (0..n).map(|r| x[NQ + r]).collect(),
    )
}

#[test]
fn kkt_with_joint_rows_eliminated_matches_a_dense_solve() {
    // constrained_dynamics (joint rows eliminated directly, M_FF by the tree L^T D L)
    // against the dense LU of the whole KKT matrix, for sets of toes, locks and paths in
    // several orders, at random states near the stance pose: 1e-9 relative (the KKT
    // matrix's condition number is ~1e4 here)
    let m = model(40.0);
    let mut rng = Rng(31);
    let path = JointPath::Harmonic {
        offset: 0.1,
        amplitude: 0.2,
        omega: 9.0,
        phase: 0.3,
    };
    for case in 0..40 {
        let mut q = stance_pose();
        for k in 0..NQ {
            q[k] += rng.uniform(-0.2, 0.2);
        }
        let qd = rng.vec(-1.0, 1.0);
        let tau = generalized_torque(&VecU::from_fn(|_, _| rng.uniform(-30.0, 30.0)));
        let kin = Kinematics::at(&m, &q);
        let toe = |t: usize| Constraint::Toe {
            toe: t,
            point: kin.toe[t] + V2::new(1e-3, -2e-3),
        };
        let lock = |d: usize| Constraint::Lock {
            dof: d,
            angle: q[d] + 1e-3,
        };
        let items = match case % 4 {
            0 => vec![
                toe(2),
                toe(3),
                lock(4),
                lock(5),
                lock(6),
                lock(7),
                Constraint::Path {
                    dof: 3,
                    path: path.clone(),
                },
            ],
            1 => vec![
                lock(5),
                toe(2),
                Constraint::Path {
                    dof: 3,
                    path: path.clone(),
                },
                lock(6),
            ],
            2 => vec![lock(4), lock(5), lock(10)],
            _ => vec![toe(0), lock(11), toe(3)],
        };
        let set = ConstraintSet::new(items).unwrap();
        let w = 20.0;
        let t = 0.01 * case as f64;
        let a = forward_dynamics::constrained_into(
            &m,
            &set,
            t,
            &q,
            &qd,
            &tau,
            w,
            &mut forward_dynamics::Workspace::default(),
        )
        .unwrap();
        let (qdd, mu) = dense_kkt(&m, &set, t, &q, &qd, &tau, w);
        assert!(
            (a.qdd - qdd).norm() <= 1e-9 * qdd.norm().max(1.0),
            "case {case}: {}",
            (a.qdd - qdd).norm()
        );
        let scale = mu.iter().fold(1.0f64, |s, v| s.max(v.abs()));
        for (r, mu_r) in mu.iter().enumerate().take(a.n) {
            assert!(
                (a.multipliers[r] - mu_r).abs() <= 1e-9 * scale,
                "case {case} row {r}: {} vs {mu_r}",
                a.multipliers[r]
            );
        }
        // the projection is the same system with r = 0: q - dq satisfies A dq = Phi
        let (mut qp, mut vp) = (q, qd);
        forward_dynamics::project_into(
            &m,
            &set,
            t,
            &mut qp,
            &mut vp,
            &mut forward_dynamics::Workspace::default(),
        )
        .unwrap();
        let mut rows = constraints::ConstraintRows::default();
        let mut kq = Kinematics::at_velocity(&m, &q, &qd);
        kq.update_velocity_product_accelerations(&m);
        set.evaluate(&m, &kq, t, &q, &qd, &mut rows);
        let (dq, dv) = (q - qp, qd - vp);
        for r in 0..rows.n {
            let (adq, adv) = (
                rows.a.row(r).dot(&dq.transpose()),
                rows.a.row(r).dot(&dv.transpose()),
            );
            assert!(
                (adq - rows.err[r]).abs() <= 1e-12,
                "case {case} row {r}: A dq {adq} vs Phi {}",
                rows.err[r]
            );
            assert!(
                (adv - rows.err_rate[r]).abs() <= 1e-12,
                "case {case} row {r}"
            );
        }
        // and the smallest such step in the M metric: dq = M^-1 A^T nu
        let mm = mass_matrix(&m, &kq);
        let md = mm * dq;
        let an = nalgebra::DMatrix::from_fn(rows.n, NQ, |i, j| rows.a[(i, j)]);
        let nu = (an.clone() * an.transpose())
            .lu()
            .solve(&(an.clone() * nalgebra::DVector::from_column_slice(md.as_slice())))
            .unwrap();
        let back = an.transpose() * nu;
        for c in 0..NQ {
            assert!(
                (back[c] - md[c]).abs() <= 1e-10 * md.norm().max(1e-12),
                "case {case}: M dq not in the row space of A"
            );
        }
    }
}

#[test]
fn energy_balance_books_the_work_of_applied_toe_forces() {
    // a free robot pushed at its back toes by a force table gains tens of joules: the energy
    // balance (default tolerance, 1 %) closes only because the applied forces' work is booked
    use flexspine_core::applied_forces::AppliedToeForces;
    let m = model(40.0);
    let mut row = [0.0; 2 * NTOE];
    row[4] = 30.0;
    row[5] = 300.0;
    row[6] = 30.0;
    row[7] = 300.0;
    let loads = AppliedToeForces::new(vec![0.0, 0.2], vec![row, [0.0; 2 * NTOE]]).unwrap();
    let torques = Torques::Loaded(Box::new(Torques::Constant(VecU::from_element(2.0))), loads);
    let opts = SimOptions {
        t_end: 0.2,
        dt: 1e-3,
        ..SimOptions::default()
    };
    let tr = simulate(
        &m,
        &ConstraintSet::empty(),
        &stance_pose(),
        &VecQ::zeros(),
        &torques,
        &opts,
    )
    .unwrap();
    let (q, qd) = tr.last_state();
    let gained = total_energy(&m, &q, &qd) - total_energy(&m, &stance_pose(), &VecQ::zeros());
    assert!(gained > 10.0, "the pushes did work: {gained} J");
}

#[test]
fn all_finite_finds_every_non_finite_entry() {
    use flexspine_core::error::{all_finite, check_result};
    for &n in &[0usize, 1, 7, 8, 9, 100, 1 << 17, (1 << 17) + 5] {
        let mut x: Vec<f64> = (0..n).map(|i| (i as f64 - 3.0) * 1e300).collect();
        assert!(all_finite(&x), "n = {n}");
        for &at in &[0usize, n / 3, n.saturating_sub(1)] {
            if at >= n {
                continue;
            }
            for bad in [f64::INFINITY, f64::NEG_INFINITY, f64::NAN] {
                let keep = x[at];
                x[at] = bad;
                assert!(!all_finite(&x), "n = {n}, entry {at} = {bad}");
                assert!(check_result("x", &x).is_err());
                x[at] = keep;
            }
        }
    }
}

/// Every batched evaluation checks the rows it writes: finite inputs too large for
/// float64 arithmetic in one row give `InRow { row, NonFinite }` naming that row, on the
/// calling thread (small stacks) and on the pool (large ones), and in the remainder
/// block of the lanes.
#[test]
fn batched_calls_name_the_first_row_whose_result_is_not_finite() {
    let m = Model::bqr3();
    let q0 = stance_pose();
    for &(n, bad) in &[(9usize, 8usize), (10, 5), (300, 201), (300, 299)] {
        let q: Vec<f64> = (0..n).flat_map(|_| q0.iter().copied()).collect();
        let mut qd = vec![0.0; n * NQ];
        let mut u = vec![0.0; n * NU];
        for k in 0..NQ {
            qd[bad * NQ + k] = 1e200;
        }
        for k in 0..NU {
            u[(bad + 1).min(n - 1) * NU + k] = 1e308;
        }
        let row_of = |r: flexspine_core::Result<()>, what: &str| match r {
            Err(Error::InRow { row, error }) => {
                assert!(matches!(*error, Error::NonFinite { .. }), "{error}");
                assert!(error.to_string().starts_with(what), "{error}");
                row
            }
            other => panic!("expected a non-finite row, got {other:?}"),
        };
        let (mut mo, mut co, mut go) =
            (vec![0.0; n * NQ * NQ], vec![0.0; n * NQ], vec![0.0; n * NQ]);
        assert_eq!(
            row_of(
                batch::dynamics_terms_batch(&m, &q, &qd, &mut mo, &mut co, &mut go),
                "C"
            ),
            bad,
            "n = {n}"
        );
        assert_eq!(
            row_of(batch::coriolis_batch(&m, &q, &qd, &mut co), "C"),
            bad,
            "n = {n}"
        );
        let mut out = vec![0.0; n * NQ];
        assert_eq!(
            row_of(
                batch::inverse_dynamics_batch(&m, &q, &qd, &qd, None, &mut out),
                "the inverse dynamics"
            ),
            bad,
            "n = {n}"
        );
        let zeros = vec![0.0; n * NQ];
        assert_eq!(
            row_of(
                batch::forward_dynamics_batch(&m, &q, &zeros, &u, None, &mut out),
                "the forward dynamics"
            ),
            (bad + 1).min(n - 1),
            "n = {n}"
        );
        // the same stacks without the bad rows are finite and pass
        assert!(batch::dynamics_terms_batch(&m, &q, &zeros, &mut mo, &mut co, &mut go).is_ok());
        assert!(
            batch::forward_dynamics_batch(&m, &q, &zeros, &zeros[..n * NU], None, &mut out).is_ok()
        );
    }
}

/// Runs of one take-off layout (two back toes held, front legs locked, spine on a
/// harmonic path), each with its own ground points, lock angles, path, torques, times
/// and start velocity: the inputs of the four-run integrator tests.
fn takeoff_runs(m: &Model, rng: &mut Rng, n: usize) -> Vec<batch::Run> {
    let q0 = stance_pose();
    let kin = Kinematics::at(m, &q0);
    (0..n)
        .map(|i| {
            let mut items = vec![
                Constraint::Toe {
                    toe: 2,
                    point: kin.toe[2],
                },
                Constraint::Toe {
                    toe: 3,
                    point: kin.toe[3],
                },
            ];
            for d in 4..8 {
                items.push(Constraint::Lock {
                    dof: d,
                    angle: q0[d],
                });
            }
            let amplitude = -0.3 + 0.02 * rng.uniform(-1.0, 1.0);
            let mut q = q0;
            q[3] = amplitude;
            items.push(Constraint::Path {
                dof: 3,
                path: JointPath::Harmonic {
                    offset: 0.0,
                    amplitude,
                    omega: rng.uniform(8.0, 12.0),
                    phase: 0.0,
                },
            });
            let set = ConstraintSet::new(items).unwrap();
            let qd0 = impact(m, &set, 0.0, &q, &(rng.vec(-1.0, 1.0) * 0.3))
                .unwrap()
                .0;
            let push = rng.uniform(20.0, 60.0);
            let torques = Torques::table(
                vec![0.0, 0.2],
                vec![[0.0, 0.0, 0.0, 0.0, push, 10.0, push, 10.0], [0.0; NU]],
            )
            .unwrap();
            // different lengths (lanes are refilled as runs end), steps and events
            let opts = SimOptions {
                t_end: 0.05 + 0.01 * (i % 5) as f64,
                dt: 1e-4 * (1.0 + (i % 3) as f64),
                liftoff: i % 2 == 0,
                ..SimOptions::default()
            };
            batch::Run {
                set,
                q0: q,
                qd0,
                torques,
                opts,
            }
        })
        .collect()
}

fn assert_same_runs(lanes: &[Result<Trajectory>], runs: &[batch::Run], m: &Model, tol: f64) {
    for (i, (got, r)) in lanes.iter().zip(runs).enumerate() {
        let want = simulate(m, &r.set, &r.q0, &r.qd0, &r.torques, &r.opts);
        match (got, &want) {
            (Ok(a), Ok(b)) => {
                assert_eq!(a.len(), b.len(), "run {i}: record lengths");
                assert_eq!(
                    (a.event.kind, a.event.toe),
                    (b.event.kind, b.event.toe),
                    "run {i}: events"
                );
                assert!(
                    (a.event.t - b.event.t).abs() <= 1e-12,
                    "run {i}: event time {} vs {}",
                    a.event.t,
                    b.event.t
                );
                for (name, x, y) in [
                    ("t", &a.t, &b.t),
                    ("q", &a.q, &b.q),
                    ("qd", &a.qd, &b.qd),
                    ("qdd", &a.qdd, &b.qdd),
                    ("u", &a.u, &b.u),
                    ("multipliers", &a.multipliers, &b.multipliers),
                ] {
                    let scale = y.iter().fold(1.0f64, |s, v| s.max(v.abs()));
                    let err = x
                        .iter()
                        .zip(y.iter())
                        .fold(0.0f64, |e, (p, q)| e.max((p - q).abs()));
                    assert!(
                        err <= tol * scale,
                        "run {i}: {name} differs by {err:.3e} (scale {scale:.3e})"
                    );
                }
            }
            (Err(a), Err(b)) => assert_eq!(
                std::mem::discriminant(a),
                std::mem::discriminant(b),
                "run {i}: {a} vs {b}"
            ),
            (a, b) => panic!(
                "run {i}: four at a time {:?}, one at a time {:?}",
                a.as_ref().map(|t| t.event),
                b.as_ref().map(|t| t.event)
            ),
        }
    }
}

#[test]
fn four_run_integrator_matches_one_run_at_a_time() {
    // simulate_runs groups runs of one layout four at a time; every run must agree with
    // simulate to round-off (1e-11 of each array's scale over up to 1,500 steps), with
    // its events, lengths and errors; 7 runs leave a lane empty, runs of different
    // lengths refill lanes, and a free run and a time-independent set join the batch.
    let m = model(40.0);
    let mut rng = Rng(31);
    let mut runs = takeoff_runs(&m, &mut rng, 7);
    // a run whose start is off its constraints (an error) and a free run with touchdown
    let mut bad = runs[1].clone();
    bad.q0[8] += 1e-3;
    runs.push(bad);
    let mut q = stance_pose();
    q[1] += 0.05;
    runs.push(batch::Run {
        set: ConstraintSet::empty(),
        q0: q,
        qd0: rng.vec(-1.0, 1.0),
        torques: Torques::Zero,
        opts: SimOptions {
            t_end: 0.5,
            dt: 1e-3,
            touchdown: true,
            ..SimOptions::default()
        },
    });
    let out = batch::simulate_runs(&m, &runs);
    assert!(out[7].is_err(), "a start off the constraints is an error");
    let kinds: Vec<EventKind> = out.iter().flatten().map(|t| t.event.kind).collect();
    for kind in [EventKind::End, EventKind::Liftoff, EventKind::Touchdown] {
        assert!(kinds.contains(&kind), "no run ended by {kind:?}: {kinds:?}");
    }
    assert_same_runs(&out, &runs, &m, 1e-11);
    // a run's bits do not depend on the runs that share its call (or its lane)
    for k in [0, 3, 6, 8] {
        let alone = batch::simulate_runs(&m, &runs[k..k + 1]);
        assert_eq!(
            alone[0].as_ref().ok(),
            out[k].as_ref().ok(),
            "run {k} alone"
        );
    }
    let reversed: Vec<batch::Run> = runs.iter().rev().cloned().collect();
    let back = batch::simulate_runs(&m, &reversed);
    for (k, r) in back.iter().rev().enumerate() {
        assert_eq!(
            r.as_ref().ok(),
            out[k].as_ref().ok(),
            "run {k} in reversed order"
        );
    }
    // free runs (stacks, one set): lanes against one at a time, 5 runs
    let free = ConstraintSet::empty();
    let (q0, qd0) = (
        random_rows(&mut rng, 5, NQ, -1.0, 1.0),
        random_rows(&mut rng, 5, NQ, -2.0, 2.0),
    );
    let opts = SimOptions {
        t_end: 0.1,
        dt: 1e-4,
        ..SimOptions::default()
    };
    let stack = batch::simulate_batch(&m, &free, &q0, &qd0, &Torques::Zero, &opts);
    let as_runs: Vec<batch::Run> = (0..5)
        .map(|i| batch::Run {
            set: free.clone(),
            q0: VecQ::from_column_slice(&q0[i * NQ..(i + 1) * NQ]),
            qd0: VecQ::from_column_slice(&qd0[i * NQ..(i + 1) * NQ]),
            torques: Torques::Zero,
            opts: opts.clone(),
        })
        .collect();
    assert_same_runs(&stack, &as_runs, &m, 1e-11);
}

#[test]
fn four_run_integrator_reports_the_errors_of_one_run_at_a_time() {
    // a constraint tolerance no projection can meet: every run stops after the
    // re-projections (the scalar path the lanes fall back to) with the same error;
    // a step too large for a prescribed path's frequency is refused before the first step
    let m = model(40.0);
    let mut rng = Rng(32);
    let mut runs = takeoff_runs(&m, &mut rng, 5);
    for r in runs.iter_mut().take(3) {
        r.opts.constraint_tolerance = 1e-300;
        r.opts.liftoff = false;
        r.qd0 = VecQ::zeros(); // a start exactly on the constraints passes the check
    }
    for r in runs.iter_mut().skip(3) {
        let items = r.set.items().iter().map(|c| match c {
            Constraint::Path {
                dof,
                path:
                    JointPath::Harmonic {
                        offset, amplitude, ..
                    },
            } => Constraint::Path {
                dof: *dof,
                path: JointPath::Harmonic {
                    offset: *offset,
                    amplitude: *amplitude,
                    omega: 5000.0,
                    phase: 0.0,
                },
            },
            other => other.clone(),
        });
        r.set = ConstraintSet::new(items.collect()).unwrap();
    }
    let out = batch::simulate_runs(&m, &runs);
    assert!(
        out[..3]
            .iter()
            .all(|r| matches!(r, Err(Error::Unstable { .. }))),
        "{:?}",
        out[..3]
            .iter()
            .map(|r| r.as_ref().err().map(|e| e.to_string()))
            .collect::<Vec<_>>()
    );
    assert!(
        out[3..]
            .iter()
            .all(|r| matches!(r, Err(Error::InvalidArgument { .. }))),
        "h omega of the path above the stability limit"
    );
    assert_same_runs(&out, &runs, &m, 1e-11);
}

// ---------------------------------------------------------------- rotor inertia (armature)

/// BQR3 (k_s = 40) with the reflected rotor inertias of the MIT Cheetah 3's actuators
/// (hip class 0.0597, knee 0.0680 kg m^2) and a spine rotor of 0.03.
fn rotor_model() -> Model {
    let (h, k) = (
        1.015373256571613e-3 * (23.0f64 / 3.0).powi(2),
        8.693209041255046e-4 * 8.846 * 8.846,
    );
    model(40.0)
        .with_armature([0.03, h, k, h, k, h, k, h, k])
        .unwrap()
}

#[test]
fn armature_adds_to_the_diagonal_of_m_and_a_qdd_to_inverse_dynamics() {
    // M_a = M + diag(0, 0, 0, a_3 .. a_11): off the diagonal the same bits, on it a to
    // round-off; ID_a(qdd) = ID(qdd) + a qdd; T_a = qd' M_a qd / 2 = T + sum a qd^2 / 2;
    // ID(FD(u)) = u and the derivatives' tau equal the pass with the rotors.
    let (plain, m) = (model(40.0), rotor_model());
    assert!(m.has_armature() && !plain.has_armature());
    assert_eq!(m.armature[..3], [0.0; 3]);
    let mut rng = Rng(41);
    for _ in 0..100 {
        let q = rng.vec(-3.0, 3.0);
        let qd = rng.vec(-5.0, 5.0);
        let qdd = rng.vec(-20.0, 20.0);
        let (m0, m1) = (
            mass_matrix(&plain, &Kinematics::at(&plain, &q)),
            mass_matrix(&m, &Kinematics::at(&m, &q)),
        );
        for i in 0..NQ {
            for j in 0..NQ {
                if i == j {
                    let d = m1[(i, i)] - m0[(i, i)] - m.armature[i];
                    assert!(d.abs() <= 1e-15 * m1[(i, i)], "M[{i},{i}]: {d}");
                } else {
                    assert_eq!(m1[(i, j)].to_bits(), m0[(i, j)].to_bits(), "M[{i},{j}]");
                }
            }
        }
        let f = [V2::new(rng.uniform(-300.0, 300.0), rng.uniform(0.0, 600.0)); NTOE];
        let (t0, t1) = (
            inverse_dynamics(&plain, &q, &qd, &qdd, Some(&f)),
            inverse_dynamics(&m, &q, &qd, &qdd, Some(&f)),
        );
        let want = t0 + VecQ::from_fn(|i, _| m.armature[i] * qdd[i]);
        assert!((t1 - want).norm() <= 1e-13 * want.norm());
        let direct = m1 * qdd + coriolis(&m, &q, &qd) + gravity(&m, &q) - {
            let kin = Kinematics::at(&m, &q);
            (0..NTOE).fold(VecQ::zeros(), |s, t| {
                s + kin.toe_jacobian(&m, t).transpose() * f[t]
            })
        };
        assert!((direct - t1).norm() <= 1e-12 * t1.norm());
        let kinetic = energy_terms(&m, &Kinematics::at_velocity(&m, &q, &qd), q[3]).kinetic();
        let quad = 0.5 * (qd.transpose() * m1 * qd)[(0, 0)];
        assert!(
            (kinetic - quad).abs() <= 1e-12 * quad,
            "T {kinetic} vs {quad}"
        );
        let u = VecU::from_fn(|_, _| rng.uniform(-50.0, 50.0));
        let a = forward_dynamics(&m, &q, &qd, &u, Some(&f)).unwrap();
        let back = inverse_dynamics(&m, &q, &qd, &a, Some(&f));
        assert!((back - generalized_torque(&u)).norm() <= 1e-9 * back.norm().max(1.0));
        let d =
            inverse_dynamics_derivatives::inverse_dynamics_derivatives(&m, &q, &qd, &qdd, Some(&f));
        assert!((d.tau - t1).norm() <= 1e-12 * t1.norm());
    }
}

#[test]
fn armature_in_the_lane_kernels_matches_the_scalar_path() {
    // M (fused kernel), inverse and forward dynamics four states at a time against the
    // scalar functions with the rotors: the tolerances of the lane tests without them.
    let m = rotor_model();
    let mut rng = Rng(42);
    for n in [1usize, 3, 4, 5, 9] {
        let q = random_rows(&mut rng, n, NQ, -3.0, 3.0);
        let qd = random_rows(&mut rng, n, NQ, -5.0, 5.0);
        let qdd = random_rows(&mut rng, n, NQ, -20.0, 20.0);
        let u = random_rows(&mut rng, n, NU, -50.0, 50.0);
        let (mut mo, mut co, mut go) = (
            vec![f64::NAN; n * NQ * NQ],
            vec![f64::NAN; n * NQ],
            vec![f64::NAN; n * NQ],
        );
        batch::dynamics_terms_batch(&m, &q, &qd, &mut mo, &mut co, &mut go).unwrap();
        let mut tau = vec![f64::NAN; n * NQ];
        batch::inverse_dynamics_batch(&m, &q, &qd, &qdd, None, &mut tau).unwrap();
        let mut acc = vec![f64::NAN; n * NQ];
        batch::forward_dynamics_batch(&m, &q, &qd, &u, None, &mut acc).unwrap();
        for i in 0..n {
            let r = |x: &[f64]| VecQ::from_column_slice(&x[i * NQ..(i + 1) * NQ]);
            let mm = mass_matrix(&m, &Kinematics::at(&m, &r(&q)));
            let mb = MatQ::from_column_slice(&mo[i * NQ * NQ..(i + 1) * NQ * NQ]);
            assert!((mb - mm).norm() <= 1e-13 * mm.norm(), "M, state {i}");
            let t = inverse_dynamics(&m, &r(&q), &r(&qd), &r(&qdd), None);
            assert!((r(&tau) - t).norm() <= 1e-13 * t.norm(), "ID, state {i}");
            let ui = VecU::from_column_slice(&u[i * NU..(i + 1) * NU]);
            let a = forward_dynamics(&m, &r(&q), &r(&qd), &ui, None).unwrap();
            assert!(
                (r(&acc) - a).norm() <= 1e-10 * a.norm().max(1.0),
                "FD, state {i}"
            );
        }
    }
}

#[test]
fn zero_armature_keeps_every_bit() {
    // with_armature of nine zeros is the model without rotors, result for result
    let plain = model(40.0);
    let zero = model(40.0).with_armature([0.0; NQ - 3]).unwrap();
    assert_eq!(plain, zero);
    let mut rng = Rng(43);
    let q = random_rows(&mut rng, 5, NQ, -3.0, 3.0);
    let qd = random_rows(&mut rng, 5, NQ, -5.0, 5.0);
    let qdd = random_rows(&mut rng, 5, NQ, -20.0, 20.0);
    let (mut a, mut b) = (vec![0.0; 5 * NQ], vec![0.0; 5 * NQ]);
    batch::inverse_dynamics_batch(&plain, &q, &qd, &qdd, None, &mut a).unwrap();
    batch::inverse_dynamics_batch(&zero, &q, &qd, &qdd, None, &mut b).unwrap();
    assert_eq!(a, b);
    let (q0, qd0) = (rng.vec(-1.0, 1.0), rng.vec(-2.0, 2.0));
    let (r0, r1) = (
        free_run(&plain, &q0, &qd0, 1e-3, 0.05),
        free_run(&zero, &q0, &qd0, 1e-3, 0.05),
    );
    assert_eq!(r0.q, r1.q);
    assert_eq!(r0.qd, r1.qd);
}

#[test]
fn armature_out_of_range_is_an_error_naming_the_joint() {
    for (k, bad) in [
        (0usize, -1e-3),
        (4, f64::NAN),
        (8, f64::INFINITY),
        (2, 2e12),
    ] {
        let mut a = [0.0; NQ - 3];
        a[k] = bad;
        match model(0.0).with_armature(a) {
            Err(Error::InvalidParameter { name, .. }) => {
                assert_eq!(name, model::ARMATURE_NAMES[k]);
                assert!(name.ends_with(COORDINATE_NAMES[k + 3]));
            }
            other => panic!("armature[{k}] = {bad}: {other:?}"),
        }
    }
}

#[test]
fn free_flight_with_rotors_conserves_energy_and_the_bodies_momenta() {
    // the rotors add inertia, no force: energy stays (RK4, dt = 1e-4: 1e-10 relative over
    // 0.5 s), and the base rows of M, which hold no armature, keep the horizontal and
    // angular momentum of the bodies
    let m = rotor_model();
    let mut rng = Rng(44);
    let (q0, qd0) = (rng.vec(-1.0, 1.0), rng.vec(-3.0, 3.0));
    let tr = free_run(&m, &q0, &qd0, 1e-4, 0.5);
    let e0 = total_energy(&m, &q0, &qd0);
    let (p0, l0) = momentum(&m, &Kinematics::at_velocity(&m, &q0, &qd0));
    for k in (0..tr.len()).step_by(250) {
        let q = VecQ::from_column_slice(&tr.q[k * NQ..(k + 1) * NQ]);
        let qd = VecQ::from_column_slice(&tr.qd[k * NQ..(k + 1) * NQ]);
        let e = total_energy(&m, &q, &qd);
        assert!((e - e0).abs() <= 1e-10 * e0.abs(), "E {e} vs {e0}");
        let (p, l) = momentum(&m, &Kinematics::at_velocity(&m, &q, &qd));
        assert!((p.x - p0.x).abs() < 1e-9 * p0.norm().max(1.0));
        assert!((l - l0).abs() < 1e-9 * l0.abs().max(1.0), "L {l} vs {l0}");
    }
    // and the plain model's run differs (the rotors act)
    let plain = free_run(&model(40.0), &q0, &qd0, 1e-4, 0.5);
    let diff =
        tr.q.iter()
            .zip(&plain.q)
            .fold(0.0f64, |s, (a, b)| s.max((a - b).abs()));
    assert!(diff > 1e-3, "rotor inertia changed the run by only {diff}");
}

#[test]
fn four_run_integrator_with_rotors_matches_one_run_at_a_time() {
    let m = rotor_model();
    let mut rng = Rng(45);
    let runs = takeoff_runs(&m, &mut rng, 5);
    let out = batch::simulate_runs(&m, &runs);
    assert_same_runs(&out, &runs, &m, 1e-11);
}
