//! Unilateral Coulomb toes (`flexspine_core::friction`): bad input, the bilateral run for a
//! large mu, Painleve's inconsistency of a sliding rigid body, impacts that never gain energy.

use flexspine_core::friction::{
    simulate_friction, Contact, ContactFailure, ContactState, FrictionError, Mode, Solver,
};
use flexspine_core::*;

fn stand() -> VecQ {
    let mut q = VecQ::from_column_slice(&[
        0.0, 0.5, 0.0, 0.0, 3.49, 2.44, 3.49, 2.44, -1.9, -0.8, -1.9, -0.8,
    ]);
    let kin = Kinematics::at(&Model::bqr3(), &q);
    q[1] -= kin.toe[2].y;
    q
}

fn locks(q: &VecQ) -> ConstraintSet {
    ConstraintSet::new(
        (3..12)
            .map(|dof| Constraint::Lock { dof, angle: q[dof] })
            .collect(),
    )
    .unwrap()
}

#[test]
fn bad_input_is_refused() {
    for mu in [-0.1, f64::NAN, f64::INFINITY] {
        let e = Contact::new([false, false, true, true], mu).unwrap_err();
        assert!(e.to_string().contains("argument mu"), "{e}");
    }
    assert!(Contact::new([false; 4], 0.5)
        .unwrap_err()
        .to_string()
        .contains("argument toes"));
    let m = Model::bqr3();
    let q = stand();
    let kin = Kinematics::at(&m, &q);
    let set = ConstraintSet::new(vec![Constraint::Toe {
        toe: 2,
        point: kin.toe[2],
    }])
    .unwrap();
    let c = Contact::new([false, false, true, true], 0.5).unwrap();
    let opts = SimOptions {
        t_end: 0.01,
        dt: 1e-3,
        ..SimOptions::default()
    };
    match simulate_friction(&m, &set, &c, &q, &VecQ::zeros(), &Torques::Zero, &opts, 10) {
        Err(FrictionError::Core(Error::InvalidArgument { name, .. })) => {
            assert_eq!(name, "constraints")
        }
        other => panic!("{other:?}"),
    }
}

/// With the front legs locked and the back toes loaded, a large mu keeps both toes
/// sticking: the run is the bilateral one of `simulate` (the same steps) to round-off.
#[test]
fn large_mu_is_the_bilateral_run() {
    let m = Model::bqr3();
    let q = stand();
    let kin = Kinematics::at(&m, &q);
    let front: Vec<Constraint> = (4..8)
        .map(|dof| Constraint::Lock { dof, angle: q[dof] })
        .collect();
    let base = ConstraintSet::new(front.clone()).unwrap();
    let mut held = vec![
        Constraint::Toe {
            toe: 2,
            point: kin.toe[2],
        },
        Constraint::Toe {
            toe: 3,
            point: kin.toe[3],
        },
    ];
    held.extend(front);
    let bil_set = ConstraintSet::new(held).unwrap();
    let opts = SimOptions {
        t_end: 0.05,
        dt: 1e-4,
        ..SimOptions::default()
    };
    let bil = simulate(&m, &bil_set, &q, &VecQ::zeros(), &Torques::Zero, &opts).unwrap();
    let c = Contact::new([false, false, true, true], 100.0).unwrap();
    let fr =
        simulate_friction(&m, &base, &c, &q, &VecQ::zeros(), &Torques::Zero, &opts, 10).unwrap();
    assert_eq!(fr.ext.events.len(), 1, "{:?}", fr.ext.events);
    assert_eq!(fr.ext.events[0].after[2], Mode::Stick);
    assert_eq!(fr.t, bil.t);
    let dq =
        fr.q.iter()
            .zip(&bil.q)
            .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
    assert!(dq < 1e-12, "{dq}");
    // toe forces: the bilateral multipliers of the toe rows (0..4)
    let n = bil.len();
    for k in 0..n {
        for j in 0..4 {
            let f = fr.ext.forces[k * 8 + 4 + j];
            let b = bil.multipliers[k * bil.rows + j];
            assert!((f - b).abs() < 1e-9 * 400.0, "{k} {j}: {f} {b}");
        }
    }
}

/// The locked robot sliding backward on one toe: its normal compliance
/// `1/m + (r_x^2 - mu r_x r_y) / I_G` turns negative above mu_P; pressed down by gravity,
/// no mode is consistent there (Painleve), while below mu_P it slides.
#[test]
fn painleve_inconsistency_is_an_error() {
    let m = Model::bqr3();
    let q = stand();
    let set = locks(&q);
    let kin = Kinematics::at(&m, &q);
    let g = kin.com(&m);
    let r = kin.toe[2] - g;
    // I_G of the locked robot: its angular momentum about G turning at 1 rad/s about G
    let mut spin = VecQ::zeros();
    spin[2] = 1.0;
    spin[0] = -(q[1] - g.y);
    spin[1] = q[0] - g.x;
    let kv = Kinematics::at_velocity(&m, &q, &spin);
    let (_, l_g) = momentum(&m, &kv);
    let mass = m.total_mass();
    let mu_p = (l_g / mass + r.x * r.x) / (r.x * r.y);
    assert!(mu_p > 1.0 && mu_p < 3.0, "{mu_p}");
    let mut qd = VecQ::zeros();
    qd[0] = -1.0;
    for (f, ok) in [(0.98, true), (1.02, false)] {
        let c = Contact::new([false, false, true, false], f * mu_p).unwrap();
        let mut s = Solver::new(&m, &set, &c, 0.0).unwrap();
        let r = s.select(
            0.0,
            &q,
            &qd,
            &VecU::zeros(),
            &ContactState::free(),
            None,
            1e-6,
        );
        match (r, ok) {
            (Ok((cs, _)), true) => assert_eq!(cs.modes[2], Mode::SlipBackward),
            (Err(FrictionError::Contact(e)), false) => {
                assert_eq!(e.kind, ContactFailure::Inconsistent);
                assert_eq!(e.toe, Some(2));
                assert_eq!(e.q, q);
            }
            (other, _) => panic!("mu = {f} mu_P: {other:?}"),
        }
    }
}

/// Frictional impacts of one or two arriving toes over a grid of states and mu never add
/// kinetic energy.
#[test]
fn impacts_never_gain_energy() {
    let m = Model::bqr3();
    let mut seed: u64 = 12345;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64) / ((1u64 << 53) as f64)
    };
    let empty = ConstraintSet::empty();
    let mut done = 0;
    for _ in 0..300 {
        let mut q = stand();
        q[2] = rnd() - 0.5;
        q[8] = -1.2 - 1.2 * rnd();
        q[9] = -0.3 - 1.1 * rnd();
        q[10] = q[8];
        q[11] = q[9];
        let kin = Kinematics::at(&m, &q);
        q[1] -= kin.toe[2].y;
        let mut qd = VecQ::zeros();
        for k in 0..12 {
            qd[k] = 6.0 * rnd() - 3.0;
        }
        let kv = Kinematics::at_velocity(&m, &q, &qd);
        if kv.v_toe[2].y > -0.01 {
            qd[1] -= kv.v_toe[2].y + 0.5;
        }
        let mu = 3.0 * rnd();
        let both = rnd() < 0.5;
        let c = Contact::new([false, false, true, both], mu).unwrap();
        let before = energy_terms(&m, &Kinematics::at_velocity(&m, &q, &qd), q[3]).kinetic();
        let mut s = Solver::new(&m, &empty, &c, 0.0).unwrap();
        match s.impact(0.0, &q, &qd, &ContactState::free(), 1e-6) {
            Ok((qd_plus, _, _, loss)) => {
                let after =
                    energy_terms(&m, &Kinematics::at_velocity(&m, &q, &qd_plus), q[3]).kinetic();
                assert!(after <= before * (1.0 + 1e-12), "{before} -> {after}");
                assert!(((before - after) - loss).abs() <= 1e-9 * before.max(1.0));
                done += 1;
            }
            Err(FrictionError::Contact(e)) => {
                assert!(both && e.kind == ContactFailure::Ambiguous, "{e}")
            }
            Err(e) => panic!("{e}"),
        }
    }
    eprintln!("{done} of 300 impacts solved (the others: ambiguous two-toe impacts)");
    assert!(done > 250, "{done}");
}

/// Joint ranges and motors in a friction run (`simulate_friction_limited`): limits that
/// nothing reaches give the bits of the run without; a spine range it reaches is a stop
/// with a plastic impact (kinetic energy lost, never gained), the spine then held at its
/// end at rest while the stop pushes.
#[test]
fn joint_stops_in_a_friction_run() {
    use flexspine_core::friction::{simulate_friction_limited, ContactEventKind};
    use flexspine_core::joint_limits::{Motor, SimLimits, NJ};
    let m = Model::bqr3();
    let q = stand();
    let base = ConstraintSet::new(
        (4..8)
            .map(|dof| Constraint::Lock { dof, angle: q[dof] })
            .collect(),
    )
    .unwrap();
    let opts = SimOptions {
        t_end: 0.05,
        dt: 1e-4,
        ..SimOptions::default()
    };
    // (with a large mu the stop's frictional impact on the resting toes is ambiguous: the
    // stick and the free toes both consistent, a ContactError by design)
    let c = Contact::new([false, false, true, true], 0.8).unwrap();
    let run = |lim: &SimLimits| {
        simulate_friction_limited(
            &m,
            &base,
            &c,
            &q,
            &VecQ::zeros(),
            &Torques::Zero,
            &opts,
            10,
            lim,
        )
        .unwrap()
    };
    let plain =
        simulate_friction(&m, &base, &c, &q, &VecQ::zeros(), &Torques::Zero, &opts, 10).unwrap();
    let motor = Motor::new(1e4, 1e3, None).unwrap();
    let wide = SimLimits {
        ranges: Some([[-10.0, 10.0]; NJ]),
        motors: Some([Some(motor); NU]),
        ..SimLimits::default()
    };
    for lim in [SimLimits::default(), wide] {
        let tr = run(&lim);
        assert_eq!((&tr.t, &tr.q, &tr.qd), (&plain.t, &plain.q, &plain.qd));
        assert_eq!(
            (&tr.ext.forces, &tr.multipliers),
            (&plain.ext.forces, &plain.multipliers)
        );
        assert_eq!(tr.ext.events.len(), plain.ext.events.len());
    }
    // the spine sags under the robot's weight: a range of +-0.5 mrad stops it
    let spine = plain.q.chunks(NQ).fold(0.0f64, |a, r| a.max(r[3].abs()));
    assert!(spine > 1e-3, "{spine}");
    let mut ranges = [[-10.0, 10.0]; NJ];
    ranges[0] = [-5e-4, 5e-4];
    let tr = run(&SimLimits {
        ranges: Some(ranges),
        ..SimLimits::default()
    });
    let (k, stop) = tr
        .ext
        .events
        .iter()
        .enumerate()
        .find(|(_, e)| e.kind == ContactEventKind::JointStop)
        .expect("a joint stop");
    assert_eq!(stop.joint, Some(3));
    assert!(
        stop.impact_loss >= 0.0 && stop.rate_before != 0.0,
        "{stop:?}"
    );
    let end = if stop.rate_before < 0.0 { -5e-4 } else { 5e-4 };
    // the state after the impact: held at the end, at rest
    let i = tr.t.iter().position(|&t| t == stop.t).unwrap() + 1;
    assert!((tr.q[i * NQ + 3] - end).abs() < 1e-12);
    assert!(tr.qd[i * NQ + 3].abs() < 1e-12);
    assert_eq!(tr.ext.stop_torque.len(), tr.t.len() * NJ);
    // while held, the stop pushes
    let last = tr.ext.events.get(k + 1).map_or(f64::INFINITY, |e| e.t);
    let sign = if end < 0.0 { 1.0 } else { -1.0 };
    for (r, &t) in tr.t.iter().enumerate() {
        if t > stop.t && t < last {
            assert!(sign * tr.ext.stop_torque[r * NJ] >= 0.0, "{t}");
            assert!((tr.q[r * NQ + 3] - end).abs() < 1e-9);
        }
    }
}

#[test]
fn move_toe_moves_the_point_in_place() {
    let mut set = ConstraintSet::new(vec![
        Constraint::Lock { dof: 3, angle: 0.1 },
        Constraint::Toe {
            toe: 2,
            point: V2::new(0.0, 0.0),
        },
    ])
    .unwrap();
    set.move_toe(2, V2::new(0.3, -0.1)).unwrap();
    assert_eq!(
        set.items()[1],
        Constraint::Toe {
            toe: 2,
            point: V2::new(0.3, -0.1)
        }
    );
    assert_eq!((set.n_rows(), set.toe_row(2)), (3, Some(1)));
    assert!(set.move_toe(1, V2::zeros()).is_err());
    assert!(set.move_toe(2, V2::new(f64::NAN, 0.0)).is_err());
}
