//! The toe-force law (force_control.rs) and the per-stage torque table of the integrator.
//!
//! Tolerances: the law's toe multipliers equal the desired force to round-off of the KKT
//! solve (1e-9 relative to forces of ~100 N); the independent check re-solves the KKT
//! system for the law's torques through `constrained_dynamics` (same 1e-9); the replay of
//! the recorded stage torques goes through the identical arithmetic (1e-12).

use flexspine_core::force_control::{ComReference, ForceSeries, ToeForceLaw};
use flexspine_core::*;

#[path = "common/counting.rs"]
mod counting;

use counting::allocations;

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
    ToeForceLaw::new(
        ComReference {
            force,
            r0,
            v0: V2::new(1.0, -0.5),
            mass: 40.44,
            g: 9.81,
        },
        kp,
        kd,
    )
    .unwrap()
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
                assert!(
                    err <= 1e-9 * want.norm(),
                    "toe row {} component {k}: {} vs {}",
                    row,
                    acc.multipliers[row + k],
                    want[k]
                );
            }
        }
        assert!(
            u.iter().take(4).all(|v| *v == 0.0),
            "front-leg torques must stay 0"
        );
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
    let opts = SimOptions {
        t_end: 0.05,
        dt: 1e-3,
        ..SimOptions::default()
    };
    let a = simulate(&m, &set, &q, &qd, &drive, &opts).unwrap();
    assert_eq!(a.stage_u.len(), (1 + 4 * 50) * NU);
    let rows: Vec<[f64; NU]> = a
        .stage_u
        .chunks(NU)
        .map(|c| <[f64; NU]>::try_from(c).unwrap())
        .collect();
    let b = simulate(&m, &set, &q, &qd, &Torques::Stages(rows.clone()), &opts).unwrap();
    let dq =
        a.q.iter()
            .zip(&b.q)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
    let dm = a
        .multipliers
        .iter()
        .zip(&b.multipliers)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(
        dq <= 1e-12 && dm <= 1e-9,
        "replay differs: q {dq}, multipliers {dm}"
    );
    assert_eq!(a.u, b.u);
    // wrong length, events: clear errors
    let short = Torques::Stages(rows[..10].to_vec());
    assert!(matches!(
        simulate(&m, &set, &q, &qd, &short, &opts),
        Err(Error::InvalidArgument { .. })
    ));
    let ev = SimOptions {
        liftoff: true,
        ..opts.clone()
    };
    assert!(matches!(
        simulate(&m, &set, &q, &qd, &Torques::Stages(rows), &ev),
        Err(Error::InvalidArgument { .. })
    ));
}

#[test]
fn law_needs_both_back_toes_and_valid_parameters() {
    let (m, _, q, qd) = crouched();
    let free = ConstraintSet::empty();
    let mut ws = forward_dynamics::Workspace::default();
    assert!(law(0.0, 0.0, V2::zeros())
        .evaluate(&m, &free, 0.0, &q, &qd, 0.0, &mut ws)
        .is_err());
    let f = || ForceSeries::new(1.0, vec![], vec![]).unwrap();
    let reference = |mass: f64| ComReference {
        force: f(),
        r0: V2::zeros(),
        v0: V2::zeros(),
        mass,
        g: 9.81,
    };
    assert!(ToeForceLaw::new(reference(0.0), 0.0, 0.0).is_err());
    assert!(ToeForceLaw::new(reference(1.0), -1.0, 0.0).is_err());
    assert!(ToeForceLaw::new(reference(1.0), 0.0, f64::NAN).is_err());
    assert!(ForceSeries::new(0.0, vec![], vec![]).is_err());
    assert!(ForceSeries::new(1.0, vec![V2::new(f64::INFINITY, 0.0)], vec![]).is_err());
}

// ----------------------------------------------------------------------------- other stances

use flexspine_core::constraints::{HermiteTable, JointPath};
use flexspine_core::force_control::{JointServo, Stance, SwingLaw};

/// The crouched pose standing on its front toes FL, FR: no joint locked, spine free.
fn front_stance() -> (Model, ConstraintSet, VecQ, VecQ) {
    let (m, _, q, qd) = crouched();
    let toe = Kinematics::at(&m, &q).toe[0];
    let set = ConstraintSet::new(vec![
        Constraint::Toe { toe: 0, point: toe },
        Constraint::Toe { toe: 1, point: toe },
    ])
    .unwrap();
    (m, set, q, qd)
}

/// Back legs swung by PD toward smooth paths from their crouched angles to touch-down
/// angles, the spine servoed toward 0.2 rad (an actuator beside the spring).
fn back_swing(q: &VecQ) -> SwingLaw {
    let mut servos = Vec::new();
    for (k, dof) in (8..12).enumerate() {
        let end = q[dof] + if k % 2 == 0 { 0.4 } else { -0.3 };
        let path = HermiteTable::new(vec![0.0, 0.1], vec![q[dof], end], vec![0.0, 0.0]).unwrap();
        servos.push(JointServo {
            dof,
            target: JointPath::Table(path),
            kp: 400.0,
            kd: 20.0,
        });
    }
    servos.push(JointServo::hold(3, 0.2, 300.0, 5.0));
    SwingLaw::new(servos, Torques::Zero).unwrap()
}

fn front_law(kp: f64, kd: f64, r0: V2, q: &VecQ) -> ToeForceLaw {
    law(kp, kd, r0)
        .with_stance(Stance::Toes([1, 0]))
        .unwrap()
        .with_swing(back_swing(q))
        .unwrap()
}

#[test]
fn front_pair_with_swinging_back_legs_gets_the_desired_force_and_the_kkt_solve_agrees() {
    let (m, set, q, mut qd) = front_stance();
    // a moving state (toes still: the rates below move only the free back legs and spine)
    qd[3] = 0.3;
    qd[8] = -1.0;
    qd[11] = 2.0;
    let kin = Kinematics::at(&m, &q);
    let r = kin.com(&m);
    for (kp, kd) in [(0.0, 0.0), (625.0, 50.0)] {
        let law = front_law(kp, kd, r + V2::new(0.01, -0.02), &q);
        let mut ws = forward_dynamics::Workspace::default();
        let t = 0.04;
        let (u, spine, acc) = law
            .evaluate_driven(&m, &set, t, &q, &qd, 0.0, &mut ws)
            .unwrap();
        let mut kin_v = Kinematics::at(&m, &q);
        kin_v.update_velocities(&m, &qd);
        let want = law.desired(t, r, kin_v.com_velocity(&m)) * 0.5;
        for row in [0, 2] {
            for k in 0..2 {
                let err = (acc.multipliers[row + k] - want[k]).abs();
                assert!(
                    err <= 1e-9 * want.norm(),
                    "toe row {row} component {k}: {} vs {}",
                    acc.multipliers[row + k],
                    want[k]
                );
            }
        }
        // the back legs and the spine carry exactly the swing law's PD torques
        let sw = back_swing(&q);
        for s in sw.servos() {
            let (theta, rate, _) = s.target.eval(t);
            let tau = s.kp * (theta - q[s.dof]) + s.kd * (rate - qd[s.dof]);
            let got = if s.dof == 3 { spine } else { u[s.dof - 4] };
            assert_eq!(got, tau, "servo on coordinate {}", s.dof);
        }
        assert!(spine.abs() > 10.0, "the spine servo acts: {spine}");
        // independent check: one KKT solve for B u + e_3 tau_S
        let mut tau = forward_dynamics::generalized_torque(&u);
        tau[3] = spine;
        let mut ws2 = forward_dynamics::Workspace::default();
        let check =
            forward_dynamics::constrained_into(&m, &set, t, &q, &qd, &tau, 0.0, &mut ws2).unwrap();
        assert!((check.qdd - acc.qdd).abs().max() <= 1e-9 * acc.qdd.abs().max().max(1.0));
        for k in 0..acc.n {
            assert!((check.multipliers[k] - acc.multipliers[k]).abs() <= 1e-9 * 1000.0);
        }
        // the stance taken from the set is the same law
        let held = law.clone().with_stance(Stance::Held).unwrap();
        let (u2, s2, acc2) = held
            .evaluate_driven(&m, &set, t, &q, &qd, 0.0, &mut ws)
            .unwrap();
        assert_eq!((u2, s2, acc2), (u, spine, acc));
    }
}

#[test]
fn back_pair_without_swing_is_the_take_off_law_bit_for_bit() {
    let (m, set, q, qd) = crouched();
    let r = Kinematics::at(&m, &q).com(&m);
    let base = law(625.0, 50.0, r + V2::new(0.01, -0.02));
    let mut ws = forward_dynamics::Workspace::default();
    let a = base
        .evaluate(&m, &set, 0.07, &q, &qd, 3.0, &mut ws)
        .unwrap();
    for other in [
        base.clone().with_stance(Stance::Toes([3, 2])).unwrap(),
        base.clone().with_stance(Stance::Held).unwrap(),
        base.clone()
            .with_swing(SwingLaw::new(vec![], Torques::Zero).unwrap())
            .unwrap(),
    ] {
        assert_eq!(
            other
                .evaluate(&m, &set, 0.07, &q, &qd, 3.0, &mut ws)
                .unwrap(),
            a
        );
    }
}

#[test]
fn front_stance_runs_with_the_spine_servo_in_the_energy_balance() {
    let (m, set, q, qd) = front_stance();
    let r = Kinematics::at(&m, &q).com(&m);
    let law = front_law(0.0, 0.0, r, &q);
    let opts = SimOptions {
        t_end: 0.05,
        dt: 2e-4,
        ..SimOptions::default()
    };
    let tr = simulate(
        &m,
        &set,
        &q,
        &qd,
        &Torques::ToeForce(Box::new(law.clone())),
        &opts,
    )
    .unwrap();
    assert_eq!(tr.rows, 4);
    // zero gains: each front toe carries half the planned force at every recorded state
    for (k, &t) in tr.t.iter().enumerate() {
        let half = law.reference().force.eval(t).0 * 0.5;
        for toe in 0..2 {
            for c in 0..2 {
                let got = tr.multipliers[k * 4 + 2 * toe + c];
                assert!(
                    (got - half[c]).abs() <= 1e-8 * half.norm().max(1.0),
                    "t = {t}: toe {toe} {c}: {got} vs {}",
                    half[c]
                );
            }
        }
    }
    // the spine servo did real work, a large share of the run's: were it not booked
    // through row 3, the run's energy balance (1 % default tolerance) would have failed
    let n = tr.len();
    let mut spine_work = 0.0;
    let mut leg_work = 0.0;
    let sw = back_swing(&q);
    for k in 1..n {
        let h = tr.t[k] - tr.t[k - 1];
        let p = |i: usize| {
            let qi = VecQ::from_column_slice(&tr.q[i * 12..(i + 1) * 12]);
            let vi = VecQ::from_column_slice(&tr.qd[i * 12..(i + 1) * 12]);
            let (_, s) = sw.torques(tr.t[i], &qi, &vi);
            (
                s * vi[3],
                (0..8).map(|j| tr.u[i * 8 + j] * vi[4 + j]).sum::<f64>(),
            )
        };
        let (a, b) = (p(k - 1), p(k));
        spine_work += 0.5 * h * (a.0 + b.0);
        leg_work += 0.5 * h * (a.1.abs() + b.1.abs());
    }
    assert!(
        spine_work.abs() > 0.2 * leg_work,
        "spine work {spine_work} J vs leg work {leg_work} J"
    );
}

#[test]
fn stance_and_swing_arguments_are_checked() {
    let (m, front, q, qd) = front_stance();
    let (_, back, _, _) = crouched();
    let base = law(0.0, 0.0, V2::zeros());
    let name = |e: Error| match e.innermost() {
        Error::InvalidArgument { name, message } => format!("{name}: {message}"),
        other => panic!("not an argument error: {other:?}"),
    };
    let mut ws = forward_dynamics::Workspace::default();
    // stance
    assert!(
        name(base.clone().with_stance(Stance::Toes([0, 4])).unwrap_err())
            .starts_with("stance: toe index 4")
    );
    assert!(
        name(base.clone().with_stance(Stance::Toes([1, 1])).unwrap_err())
            .starts_with("stance: the two stance toes must differ")
    );
    let fl_fr = base.clone().with_stance(Stance::Toes([0, 1])).unwrap();
    let e = name(
        fl_fr
            .evaluate(&m, &back, 0.0, &q, &qd, 0.0, &mut ws)
            .unwrap_err(),
    );
    assert!(
        e.starts_with("stance:") && e.contains("needs toe FL held"),
        "{e}"
    );
    // the take-off set locks the front legs: a front stance there has no free leg columns
    let kin = Kinematics::at(&m, &q);
    let mut items = vec![
        Constraint::Toe {
            toe: 0,
            point: kin.toe[0],
        },
        Constraint::Toe {
            toe: 1,
            point: kin.toe[1],
        },
    ];
    items.push(Constraint::Lock {
        dof: 7,
        angle: q[7],
    });
    let locked = ConstraintSet::new(items).unwrap();
    let e = name(
        fl_fr
            .evaluate(&m, &locked, 0.0, &q, &qd, 0.0, &mut ws)
            .unwrap_err(),
    );
    assert!(
        e.starts_with("stance: coordinate a_kFR of stance toe FR's leg is locked"),
        "{e}"
    );
    let all = ConstraintSet::new(
        (0..4)
            .map(|t| Constraint::Toe {
                toe: t,
                point: kin.toe[t],
            })
            .collect(),
    )
    .unwrap();
    let held = base.clone().with_stance(Stance::Held).unwrap();
    let e = name(
        held.evaluate(&m, &all, 0.0, &q, &qd, 0.0, &mut ws)
            .unwrap_err(),
    );
    assert!(
        e.starts_with(
            "stance: taken from the constraint set, which holds 4 toe(s) (FL, FR, BL, BR)"
        ),
        "{e}"
    );
    // swing
    let servo = |dof: usize, kp: f64| JointServo::hold(dof, 0.0, kp, 1.0);
    assert!(
        name(SwingLaw::new(vec![servo(2, 1.0)], Torques::Zero).unwrap_err())
            .starts_with("swing: servo 0: coordinate index 2 out of range 3..12")
    );
    assert!(
        name(SwingLaw::new(vec![servo(8, 1.0), servo(8, 1.0)], Torques::Zero).unwrap_err())
            .contains("a_hBL is servoed twice")
    );
    assert!(
        name(SwingLaw::new(vec![servo(9, -1.0)], Torques::Zero).unwrap_err())
            .contains("kp must be finite and >= 0")
    );
    let nan_target = JointServo::hold(9, f64::NAN, 1.0, 1.0);
    assert!(
        name(SwingLaw::new(vec![nan_target], Torques::Zero).unwrap_err())
            .contains("finite parameters")
    );
    assert!(
        name(SwingLaw::new(vec![], Torques::ToeForce(Box::new(base.clone()))).unwrap_err())
            .starts_with("swing: the feed-forward")
    );
    let e = name(
        fl_fr
            .clone()
            .with_swing(SwingLaw::new(vec![servo(5, 1.0)], Torques::Zero).unwrap())
            .unwrap_err(),
    );
    assert!(
        e.starts_with("swing: drives a_kFL, a leg coordinate of stance toe FL"),
        "{e}"
    );
    let mut ff = [0.0; NU];
    ff[2] = 1.0; // a_hFR
    let table = Torques::table(vec![0.0, 1.0], vec![[0.0; NU], ff]).unwrap();
    let sw = SwingLaw::new(vec![], table).unwrap();
    assert!(sw.drives(6) && !sw.drives(8));
    assert!(
        name(fl_fr.clone().with_swing(sw.clone()).unwrap_err()).starts_with("swing: drives a_hFR")
    );
    // with the stance taken from the set, the same conflict is found at evaluation
    let late = base
        .with_swing(sw)
        .unwrap()
        .with_stance(Stance::Held)
        .unwrap();
    assert!(name(
        late.evaluate(&m, &front, 0.0, &q, &qd, 0.0, &mut ws)
            .unwrap_err()
    )
    .starts_with("swing: drives a_hFR"));
}

// ----------------------------------------------------------------------------- no allocation

#[test]
fn a_stance_with_a_swing_law_allocates_nothing_inside_a_step() {
    let (m, set, q, qd) = front_stance();
    let r = Kinematics::at(&m, &q).com(&m);
    let mut ff = [0.0; NU];
    ff[4] = 3.0; // a_hBL
    let sw = back_swing(&q);
    let swing = SwingLaw::new(
        sw.servos().to_vec(),
        Torques::table(vec![0.0, 0.05], vec![[0.0; NU], ff]).unwrap(),
    )
    .unwrap();
    let law = law(0.0, 0.0, r)
        .with_stance(Stance::Held)
        .unwrap()
        .with_swing(swing)
        .unwrap();
    let drive = Torques::ToeForce(Box::new(law));
    let run = |steps: usize| {
        let opts = SimOptions {
            t_end: steps as f64 * 2e-4,
            dt: 2e-4,
            ..SimOptions::default()
        };
        let before = allocations();
        let tr = simulate(&m, &set, &q, &qd, &drive, &opts).unwrap();
        let after = allocations();
        assert_eq!(tr.len(), steps + 1);
        after - before
    };
    let (a, b) = (run(50), run(100));
    assert_eq!(
        a, b,
        "allocations grow with the number of steps: {a} for 50, {b} for 100"
    );
}
