//! Seeded run sensitivities and the tangent at every step
//! (`flexspine_core::seeded_sensitivity`), on a stance under the toe-force law with CoM
//! feedback: the seeded replay against the full run Jacobian times the seed (1e-12), the
//! every-step record against the unseeded one times the seed, and the force law's
//! frequency `omega`, a start-state direction, a law coefficient and the end time against
//! central differences of whole runs at every recorded step (state, accelerations and
//! multipliers).

#![allow(clippy::needless_range_loop)] // the records index matrices of one layout

use flexspine_core::force_control::{ComReference, ForceSeries, ToeForceLaw};
use flexspine_core::seeded_sensitivity::{seed_layout, simulate_seeded, Mat, SeededRun};
use flexspine_core::sensitivity::Wrt;
use flexspine_core::*;

const ALL: Wrt = Wrt {
    x0: true,
    torques: false,
    params: true,
    points: true,
    targets: true,
    law: true,
    t_end: true,
    omega: true,
};

struct Case {
    model: Model,
    set: ConstraintSet,
    q0: VecQ,
    qd0: VecQ,
    opts: SimOptions,
}

fn pose() -> VecQ {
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
    q
}

fn com0() -> V2 {
    let m = Model::bqr3();
    Kinematics::at(&m, &pose()).com(&m)
}

fn case(t_end: f64) -> Case {
    let m = Model::bqr3();
    let q = pose();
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
    items.push(Constraint::Path {
        dof: 3,
        path: JointPath::Harmonic {
            offset: 0.0,
            amplitude: 0.05,
            omega: 12.0,
            phase: -std::f64::consts::FRAC_PI_2,
        },
    });
    let set = ConstraintSet::new(items).unwrap();
    let mut qd = VecQ::zeros();
    qd[3] = 0.6;
    Case {
        model: m,
        set,
        q0: q,
        qd0: qd,
        opts: SimOptions {
            t_end,
            dt: 1e-3,
            project: true,
            ..SimOptions::default()
        },
    }
}

/// The law: a two-harmonic series with a cosine term, CoM feedback, numbers `x` moved.
fn law(omega: f64, d_sin: f64) -> Torques {
    let force = ForceSeries::new(
        omega,
        vec![V2::new(-20.0 + d_sin, 150.0), V2::new(10.0, 30.0)],
        vec![V2::new(5.0, 397.0)],
    )
    .unwrap();
    let law = ToeForceLaw::new(
        ComReference {
            force,
            r0: com0() + V2::new(0.005, -0.003),
            v0: V2::new(0.05, 0.02),
            mass: 40.44,
            g: 9.81,
        },
        400.0,
        30.0,
    )
    .unwrap();
    Torques::ToeForce(Box::new(law))
}

const OMEGA: f64 = 9.0;

fn seed_matrix(rows: usize, n: usize) -> Mat {
    Mat::from_fn(rows, n, |i, j| {
        (0.37 * (i as f64 + 1.0) * (j as f64 + 1.3)).sin() * if i % 5 == 0 { 0.1 } else { 1.0 }
    })
}

fn run(c: &Case, torques: &Torques, seed: Option<&Mat>) -> SeededRun {
    simulate_seeded(
        &c.model, &c.set, &c.q0, &c.qd0, torques, &c.opts, ALL, seed, false, true,
    )
    .unwrap()
}

fn max_abs(m: &Mat) -> f64 {
    m.iter().fold(0.0f64, |a, v| a.max(v.abs()))
}

#[test]
fn the_seeded_replay_is_the_full_jacobian_times_the_seed_at_every_step() {
    let c = case(0.1);
    let torques = law(OMEGA, 0.0);
    let layout = seed_layout(&c.set, &torques, ALL).unwrap();
    assert!(layout.omega.is_some());
    let full = run(&c, &torques, None);
    let seed = seed_matrix(layout.total, 3);
    let seeded = run(&c, &torques, Some(&seed));
    // the run itself is the same run
    assert_eq!(full.run.q, seeded.run.q);
    assert_eq!(full.steps.len(), c.trajectory_len());
    assert_eq!(full.steps.len(), seeded.steps.len());
    let check = |a: &Mat, b: &Mat, what: &str| {
        let want = a * &seed;
        let err = max_abs(&(b - &want));
        let scale = max_abs(&want).max(1.0);
        assert!(
            err <= 1e-12 * scale,
            "{what}: seeded differs from full x seed by {err:.3e} (scale {scale:.3e})"
        );
    };
    check(&full.run.dx, &seeded.run.dx, "final state");
    for (k, (f, s)) in full.steps.iter().zip(&seeded.steps).enumerate() {
        check(&f.dx, &s.dx, &format!("step {k} state"));
        check(&f.dqdd, &s.dqdd, &format!("step {k} qdd"));
        check(&f.dmu, &s.dmu, &format!("step {k} multipliers"));
        let dt = Mat::from_row_slice(1, f.dt.len(), &f.dt);
        check(&dt, &Mat::from_row_slice(1, s.dt.len(), &s.dt), "step time");
        assert_eq!(f.t, s.t);
    }
    // the final record is the final state
    let last = full.steps.last().unwrap();
    assert!(max_abs(&(&last.dx - &full.run.dx)) <= 1e-14 * max_abs(&full.run.dx));
    // bad seeds are refused with the argument named
    let bad = seed_matrix(layout.total - 1, 2);
    let e = simulate_seeded(
        &c.model,
        &c.set,
        &c.q0,
        &c.qd0,
        &torques,
        &c.opts,
        ALL,
        Some(&bad),
        false,
        false,
    )
    .unwrap_err();
    assert!(e.to_string().contains("seed"), "{e}");
    let mut nan = seed_matrix(layout.total, 2);
    nan[(3, 1)] = f64::NAN;
    assert!(simulate_seeded(
        &c.model,
        &c.set,
        &c.q0,
        &c.qd0,
        &torques,
        &c.opts,
        ALL,
        Some(&nan),
        false,
        false
    )
    .is_err());
    // omega is a direction of a toe-force law only
    assert!(simulate_seeded(
        &c.model,
        &c.set,
        &c.q0,
        &c.qd0,
        &Torques::Zero,
        &c.opts,
        Wrt {
            omega: true,
            ..Wrt::default()
        },
        None,
        false,
        false
    )
    .is_err());
}

impl Case {
    fn trajectory_len(&self) -> usize {
        let n = ((self.opts.t_end - self.opts.t0) / self.opts.dt - 1e-9).ceil() as usize;
        n + 1
    }
}

/// Central differences of every record of the run (q, qd, qdd, multipliers) against the
/// column `col` of the every-step record.
fn compare_every_step(
    c: &Case,
    exact: &SeededRun,
    col: usize,
    plus: &Trajectory,
    minus: &Trajectory,
    e: f64,
    what: &str,
) {
    let tr = &exact.trajectory;
    assert_eq!(plus.len(), tr.len());
    assert_eq!(minus.len(), tr.len());
    let rows = tr.rows;
    let scale = |v: &[f64]| v.iter().fold(1.0f64, |a, x| a.max(x.abs()));
    let (mut worst_x, mut worst_a, mut worst_m) = (0.0f64, 0.0f64, 0.0f64);
    for (k, st) in exact.steps.iter().enumerate() {
        for i in 0..NQ {
            let fd_q = (plus.q[k * NQ + i] - minus.q[k * NQ + i]) / (2.0 * e);
            let fd_v = (plus.qd[k * NQ + i] - minus.qd[k * NQ + i]) / (2.0 * e);
            let fd_a = (plus.qdd[k * NQ + i] - minus.qdd[k * NQ + i]) / (2.0 * e);
            worst_x = worst_x.max((st.dx[(i, col)] - fd_q).abs());
            worst_x = worst_x.max((st.dx[(NQ + i, col)] - fd_v).abs());
            worst_a = worst_a.max((st.dqdd[(i, col)] - fd_a).abs());
        }
        for r in 0..rows {
            let fd = (plus.multipliers[k * rows + r] - minus.multipliers[k * rows + r]) / (2.0 * e);
            worst_m = worst_m.max((st.dmu[(r, col)] - fd).abs());
        }
    }
    let sx = exact.steps.iter().fold(1.0f64, |a, s| {
        a.max(max_abs(&s.dx.columns(col, 1).into_owned()))
    });
    let sa = exact.steps.iter().fold(1.0f64, |a, s| {
        a.max(max_abs(&s.dqdd.columns(col, 1).into_owned()))
    });
    let sm = scale(&tr.multipliers).max(exact.steps.iter().fold(1.0f64, |a, s| {
        a.max(max_abs(&s.dmu.columns(col, 1).into_owned()))
    }));
    assert!(
        worst_x <= 2e-6 * sx,
        "{what}: state {worst_x:.3e} of {sx:.3e}"
    );
    assert!(
        worst_a <= 2e-6 * sa,
        "{what}: qdd {worst_a:.3e} of {sa:.3e}"
    );
    assert!(
        worst_m <= 2e-6 * sm,
        "{what}: multipliers {worst_m:.3e} of {sm:.3e}"
    );
    let _ = c;
}

fn traj(c: &Case, torques: &Torques, q0: &VecQ, qd0: &VecQ, opts: &SimOptions) -> Trajectory {
    simulate(&c.model, &c.set, q0, qd0, torques, opts).unwrap()
}

#[test]
fn omega_a_start_rate_a_coefficient_and_the_end_time_match_central_differences_at_every_step() {
    let c = case(0.1);
    let torques = law(OMEGA, 0.0);
    let layout = seed_layout(&c.set, &torques, ALL).unwrap();
    // four seed columns: omega, qd0[0], the first sine coefficient's x, t_end
    let mut seed = Mat::zeros(layout.total, 4);
    let omega_col = layout.omega.unwrap();
    let x0 = layout.x0.unwrap();
    let (law0, _) = layout.law.unwrap();
    let t_col = layout.t_end.unwrap();
    seed[(omega_col, 0)] = 1.0;
    seed[(x0 + NQ, 1)] = 1.0;
    seed[(law0, 2)] = 1.0;
    seed[(t_col, 3)] = 1.0;
    let exact = run(&c, &torques, Some(&seed));
    let o = &c.opts;
    // omega
    let e = 1e-5 * OMEGA;
    let p = traj(&c, &law(OMEGA + e, 0.0), &c.q0, &c.qd0, o);
    let m = traj(&c, &law(OMEGA - e, 0.0), &c.q0, &c.qd0, o);
    compare_every_step(&c, &exact, 0, &p, &m, e, "omega");
    // the start rate qd0[0] (the start is projected onto the rows)
    let e = 5e-7; // inside the start's constraint tolerance (1e-6): projected, not refused
    let mut vp = c.qd0;
    vp[0] += e;
    let mut vm = c.qd0;
    vm[0] -= e;
    let p = traj(&c, &torques, &c.q0, &vp, o);
    let m = traj(&c, &torques, &c.q0, &vm, o);
    compare_every_step(&c, &exact, 1, &p, &m, e, "qd0[0]");
    // a sine coefficient
    let e = 1e-3;
    let p = traj(&c, &law(OMEGA, e), &c.q0, &c.qd0, o);
    let m = traj(&c, &law(OMEGA, -e), &c.q0, &c.qd0, o);
    compare_every_step(&c, &exact, 2, &p, &m, e, "sin[0].x");
    // the end time at a fixed step count (every sample's time moves)
    let e = 1e-6;
    let n = c.trajectory_len() - 1;
    let at = |t_end: f64| SimOptions {
        t_end,
        dt: t_end / n as f64,
        ..o.clone()
    };
    let p = traj(&c, &torques, &c.q0, &c.qd0, &at(o.t_end + e));
    let m = traj(&c, &torques, &c.q0, &c.qd0, &at(o.t_end - e));
    assert_eq!(p.len(), n + 1);
    compare_every_step(&c, &exact, 3, &p, &m, e, "t_end");
    for (k, st) in exact.steps.iter().enumerate() {
        let want = k as f64 / n as f64;
        assert!((st.dt[3] - want).abs() <= 1e-12, "d t_{k} / d t_end");
        assert!(st.dt[0].abs() + st.dt[1].abs() + st.dt[2].abs() == 0.0);
    }
}
