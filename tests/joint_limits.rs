//! Joint stops and motor envelopes in the integrator (`simulate_limited`): the same bits
//! as `simulate` when nothing is reached or applied, stop and release events located on
//! their roots, torques clipped to the envelope, no allocation that grows with the steps.

use flexspine_core::joint_limits::{Motor, SimLimits, StopEnd, NJ};
use flexspine_core::*;

#[path = "common/counting.rs"]
mod counting;

use counting::allocations;

fn q0() -> VecQ {
    VecQ::from_column_slice(&[
        0.0, 0.5, 0.0, 0.0, 3.49, 2.44, 3.49, 2.44, -1.9, -0.8, -1.9, -0.8,
    ])
}

fn wide() -> [[f64; 2]; NJ] {
    [[-100.0, 100.0]; NJ]
}

fn knee_torque(v: f64) -> Torques {
    let mut u = [0.0; NU];
    u[1] = v;
    Torques::Constant(VecU::from_column_slice(&u))
}

#[test]
fn limits_that_apply_nothing_or_are_never_reached_give_the_same_bits() {
    let m = Model::bqr3();
    let set = ConstraintSet::empty();
    let opts = SimOptions {
        t_end: 0.05,
        dt: 1e-3,
        ..SimOptions::default()
    };
    let tq = knee_torque(-5.0);
    let plain = simulate(&m, &set, &q0(), &VecQ::zeros(), &tq, &opts).unwrap();
    let none = simulate_limited(
        &m,
        &set,
        &q0(),
        &VecQ::zeros(),
        &tq,
        &opts,
        &SimLimits::default(),
    )
    .unwrap();
    assert_eq!(plain, none);
    let lim = SimLimits {
        ranges: Some(wide()),
        ..SimLimits::default()
    };
    let watched = simulate_limited(&m, &set, &q0(), &VecQ::zeros(), &tq, &opts, &lim).unwrap();
    assert_eq!(
        (plain.t, plain.q, plain.qd, plain.u),
        (watched.t, watched.q, watched.qd, watched.u)
    );
    assert_eq!(watched.event.kind, EventKind::End);
}

#[test]
fn a_stop_is_located_on_the_end_and_a_held_stop_releases_on_its_multiplier() {
    let m = Model::bqr3();
    let mut ranges = wide();
    ranges[2] = [2.3, 2.6]; // a_kFL, coordinate 5
    let lim = SimLimits {
        ranges: Some(ranges),
        ..SimLimits::default()
    };
    let opts = SimOptions {
        t_end: 0.1,
        dt: 1e-3,
        ..SimOptions::default()
    };
    let tr = simulate_limited(
        &m,
        &ConstraintSet::empty(),
        &q0(),
        &VecQ::zeros(),
        &knee_torque(-20.0),
        &opts,
        &lim,
    )
    .unwrap();
    assert_eq!(
        (tr.event.kind, tr.event.joint, tr.event.end),
        (EventKind::Stop, Some(5), Some(StopEnd::Lo))
    );
    let (q, qd) = tr.last_state();
    assert!(
        (q[5] - 2.3).abs() < 1e-10 && qd[5] < 0.0,
        "q = {}, qd = {}",
        q[5],
        qd[5]
    );
    // the plastic impact onto the stop, then held: the stop pushes against -20 N m
    let set = ConstraintSet::new(vec![Constraint::Lock { dof: 5, angle: 2.3 }]).unwrap();
    let (qd_plus, _) = impact(&m, &set, tr.event.t, &q, &qd).unwrap();
    assert!(qd_plus[5].abs() < 1e-12);
    let mut held = lim.clone();
    held.held[2] = Some(StopEnd::Lo);
    let opts2 = SimOptions {
        t0: tr.event.t,
        t_end: 0.2,
        dt: 1e-3,
        ..SimOptions::default()
    };
    // the torque turns at 0.1 s: the stop's multiplier falls through zero
    let turn = Torques::table(
        vec![0.0, 0.1, 0.1001],
        vec![
            [0.0, -20.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [0.0, -20.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [0.0, 20.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ],
    )
    .unwrap();
    let h = simulate_limited(&m, &set, &q, &qd_plus, &turn, &opts2, &held).unwrap();
    assert_eq!(
        (h.event.kind, h.event.joint, h.event.end),
        (EventKind::Release, Some(5), Some(StopEnd::Lo))
    );
    assert!(
        h.event.t > 0.1 && h.event.t < 0.1001,
        "release at {}",
        h.event.t
    );
    let n = h.len();
    assert!(h.multipliers[..n - 1].iter().all(|&mu| mu > 0.0));
    assert!(h.multipliers[n - 1].abs() < 1e-9);
    // a held joint without its lock is refused
    assert!(simulate_limited(
        &m,
        &ConstraintSet::empty(),
        &q,
        &qd_plus,
        &turn,
        &opts2,
        &held
    )
    .is_err());
}

#[test]
fn the_envelope_clips_the_torques_at_every_evaluation() {
    let m = Model::bqr3();
    let motor = Motor::new(100.0, 10.0, None).unwrap();
    let lim = SimLimits {
        motors: Some([Some(motor); NU]),
        ..SimLimits::default()
    };
    let mut qd0 = VecQ::zeros();
    qd0[4] = 8.0;
    let u = Torques::Constant(VecU::from_column_slice(&[
        90.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
    ]));
    let opts = SimOptions {
        t_end: 0.01,
        dt: 1e-3,
        ..SimOptions::default()
    };
    let tr = simulate_limited(&m, &ConstraintSet::empty(), &q0(), &qd0, &u, &opts, &lim).unwrap();
    for k in 0..tr.len() {
        let w = tr.qd[k * NQ + 4];
        assert_eq!(tr.u[k * NU], 90.0f64.min(motor.torque_limit(w, 1.0)));
        assert_eq!(tr.u_demand[k * NU], 90.0);
        assert_eq!(tr.saturated[k] & 1, 1);
    }
    assert!(
        (tr.saturation_time[0] - 0.01).abs() < 1e-15
            && tr.saturation_time[1..].iter().all(|&s| s == 0.0)
    );
}

#[test]
fn a_limited_step_allocates_nothing() {
    let m = Model::bqr3();
    let mut ranges = wide();
    ranges[2] = [2.3, 2.6];
    let lim = SimLimits {
        ranges: Some(ranges),
        motors: Some([Some(Motor::new(100.0, 10.0, None).unwrap()); NU]),
        ..SimLimits::default()
    };
    let count = |steps: usize| {
        let opts = SimOptions {
            t_end: steps as f64 * 1e-4,
            dt: 1e-4,
            ..SimOptions::default()
        };
        let before = allocations();
        let tr = simulate_limited(
            &m,
            &ConstraintSet::empty(),
            &q0(),
            &VecQ::zeros(),
            &knee_torque(-1.0),
            &opts,
            &lim,
        )
        .unwrap();
        let after = allocations();
        assert_eq!(tr.len(), steps + 1);
        after - before
    };
    assert_eq!(count(10), count(100));
}

/// The crouched stance of tests/force_control.rs: back toes on one ground point, front
/// legs and spine locked.
fn crouched() -> (Model, ConstraintSet, VecQ) {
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
    let toe = Kinematics::at(&m, &q).toe[2];
    let mut items = vec![
        Constraint::Toe { toe: 2, point: toe },
        Constraint::Toe { toe: 3, point: toe },
    ];
    for j in 4..8 {
        items.push(Constraint::Lock {
            dof: j,
            angle: q[j],
        });
    }
    items.push(Constraint::Lock { dof: 3, angle: 0.0 });
    (m, ConstraintSet::new(items).unwrap(), q)
}

#[test]
fn a_saturated_toe_force_law_moves_the_robot_as_its_applied_torques() {
    use flexspine_core::force_control::{ComReference, ForceSeries, ToeForceLaw};
    let (m, set, q) = crouched();
    let r0 = Kinematics::at(&m, &q).com(&m);
    let force = ForceSeries::new(
        9.0,
        vec![V2::new(-150.0, 700.0), V2::new(40.0, 120.0)],
        vec![V2::new(10.0, 0.0)],
    )
    .unwrap();
    let law = ToeForceLaw::new(
        ComReference {
            force,
            r0,
            v0: V2::new(1.0, -0.5),
            mass: 40.44,
            g: 9.81,
        },
        0.0,
        0.0,
    )
    .unwrap();
    let drive = Torques::ToeForce(Box::new(law));
    let opts = SimOptions {
        t_end: 0.03,
        dt: 1e-3,
        ..SimOptions::default()
    };
    let free = simulate(&m, &set, &q, &VecQ::zeros(), &drive, &opts).unwrap();
    let peak = 0.5 * free.u.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let lim = SimLimits {
        motors: Some([Some(Motor::new(peak, 1e3, Some(1e6)).unwrap()); NU]),
        ..SimLimits::default()
    };
    let sat = simulate_limited(&m, &set, &q, &VecQ::zeros(), &drive, &opts, &lim).unwrap();
    assert!(sat.u.iter().all(|v| v.abs() <= peak) && sat.saturated.iter().any(|&b| b != 0));
    assert!(sat.u_demand.iter().any(|v| v.abs() > peak));
    // the clipped torques of every evaluation (stage_u) replayed without limits give the same motion
    let rows: Vec<[f64; NU]> = sat
        .stage_u
        .chunks(NU)
        .map(|c| <[f64; NU]>::try_from(c).unwrap())
        .collect();
    assert!(rows.iter().flatten().all(|v| v.abs() <= peak));
    let replay = simulate(&m, &set, &q, &VecQ::zeros(), &Torques::Stages(rows), &opts).unwrap();
    let dq = sat
        .q
        .iter()
        .zip(&replay.q)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    let dm = sat
        .multipliers
        .iter()
        .zip(&replay.multipliers)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(
        dq <= 1e-12 && dm <= 1e-9,
        "replay differs: q {dq}, multipliers {dm}"
    );
    let dq_free = sat
        .q
        .iter()
        .zip(&free.q)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(
        dq_free > 1e-6,
        "the saturation changed the motion ({dq_free})"
    );
}
