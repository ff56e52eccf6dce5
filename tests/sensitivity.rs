//! Run sensitivities (`flexspine_core::sensitivity`) against central differences of whole
//! runs: a free flight, a stance with held toes (projection and Baumgarte), a lift-off
//! and a touchdown followed by a plastic impact; and the replay's final state against
//! the bits of `simulate`.

#![allow(clippy::needless_range_loop)] // the blocks index two matrices of one layout

use flexspine_core::sensitivity::{simulate_sensitivities, RunSensitivities, Wrt};
use flexspine_core::*;

mod common;

use common::stance_pose;

const ALL: Wrt = Wrt {
    x0: true,
    torques: true,
    params: true,
    points: true,
    targets: true,
    law: true,
    t_end: true,
    omega: false,
};

fn model(k_s: f64) -> Model {
    Model::new(RobotParams {
        k_s,
        ..RobotParams::bqr3()
    })
    .unwrap()
}

/// The parameter `k` (order of `PARAMETER_NAMES`) moved by `d`.
fn with_param(m: &Model, k: usize, d: f64) -> Model {
    let mut p = m.params;
    let f: &mut f64 = match k {
        0 => &mut p.m_bB,
        1 => &mut p.m_bF,
        2 => &mut p.m1,
        3 => &mut p.m2,
        4 => &mut p.l_bB,
        5 => &mut p.l_bF,
        6 => &mut p.l1,
        7 => &mut p.l2,
        8 => &mut p.g,
        9 => &mut p.k_s,
        10 => &mut p.c_bB,
        11 => &mut p.c_bF,
        12 => &mut p.c1,
        13 => &mut p.c2,
        14 => &mut p.J_bB,
        15 => &mut p.J_bF,
        16 => &mut p.J1,
        _ => &mut p.J2,
    };
    *f += d;
    Model::new(p).unwrap()
}

struct Case {
    model: Model,
    set: ConstraintSet,
    q0: VecQ,
    qd0: VecQ,
    torques: Torques,
    opts: SimOptions,
    impact: bool,
}

impl Case {
    /// Final state and event time of the run with the inputs moved.
    fn run(
        &self,
        m: &Model,
        q0: &VecQ,
        qd0: &VecQ,
        torques: &Torques,
        t_end: f64,
    ) -> (Vec<f64>, f64) {
        self.run_with(m, &self.set, q0, qd0, torques, t_end)
    }

    /// [`Case::run`] with another constraint set.
    fn run_with(
        &self,
        m: &Model,
        set: &ConstraintSet,
        q0: &VecQ,
        qd0: &VecQ,
        torques: &Torques,
        t_end: f64,
    ) -> (Vec<f64>, f64) {
        let opts = SimOptions {
            t_end,
            ..self.opts.clone()
        };
        let s =
            simulate_sensitivities(m, set, q0, qd0, torques, &opts, Wrt::default(), self.impact)
                .unwrap();
        (s.q.iter().chain(s.qd.iter()).copied().collect(), s.event.t)
    }

    /// Central differences along every column of `s`, as (24 x P, P).
    fn central(&self, s: &RunSensitivities) -> (Vec<Vec<f64>>, Vec<f64>) {
        let mut cols = vec![];
        let mut dts = vec![];
        let mut push = |plus: (Vec<f64>, f64), minus: (Vec<f64>, f64), eps: f64| {
            cols.push(
                plus.0
                    .iter()
                    .zip(&minus.0)
                    .map(|(a, b)| (a - b) / (2.0 * eps))
                    .collect::<Vec<_>>(),
            );
            dts.push((plus.1 - minus.1) / (2.0 * eps));
        };
        let te = self.opts.t_end;
        if s.columns.x0.is_some() {
            for k in 0..2 * NQ {
                let eps = 1e-6;
                let mv = |d: f64| {
                    let (mut q, mut v) = (self.q0, self.qd0);
                    if k < NQ {
                        q[k] += d
                    } else {
                        v[k - NQ] += d
                    }
                    self.run(&self.model, &q, &v, &self.torques, te)
                };
                push(mv(eps), mv(-eps), eps);
            }
        }
        if let Some((_, n)) = s.columns.torques {
            for k in 0..n {
                let eps = 1e-5;
                let mv = |d: f64| {
                    let t = match &self.torques {
                        Torques::Constant(u) => {
                            let mut u = *u;
                            u[k] += d;
                            Torques::Constant(u)
                        }
                        Torques::Table { times, values } => {
                            let mut v = values.clone();
                            v[k / NU][k % NU] += d;
                            Torques::Table {
                                times: times.clone(),
                                values: v,
                            }
                        }
                        _ => unreachable!(),
                    };
                    self.run(&self.model, &self.q0, &self.qd0, &t, te)
                };
                push(mv(eps), mv(-eps), eps);
            }
        }
        if s.columns.params.is_some() {
            for k in 0..18 {
                let eps = 1e-6;
                let mv = |d: f64| {
                    self.run(
                        &with_param(&self.model, k, d),
                        &self.q0,
                        &self.qd0,
                        &self.torques,
                        te,
                    )
                };
                push(mv(eps), mv(-eps), eps);
            }
        }
        if let Some((_, n)) = s.columns.points {
            for k in 0..n {
                let eps = 1e-6;
                let mv = |d: f64| {
                    let mut items = self.set.items().to_vec();
                    let mut seen = 0;
                    for c in items.iter_mut() {
                        if let Constraint::Toe { point, .. } = c {
                            if seen == k / 2 {
                                point[k % 2] += d;
                            }
                            seen += 1;
                        }
                    }
                    let set = ConstraintSet::new(items).unwrap();
                    self.run_with(&self.model, &set, &self.q0, &self.qd0, &self.torques, te)
                };
                push(mv(eps), mv(-eps), eps);
            }
        }
        if let Some((_, n)) = s.columns.targets {
            for k in 0..n {
                let eps = 1e-6;
                let mv = |d: f64| {
                    let mut items = self.set.items().to_vec();
                    let mut col = 0;
                    for c in items.iter_mut() {
                        match c {
                            Constraint::Lock { angle, .. } => {
                                if col == k {
                                    *angle += d;
                                }
                                col += 1;
                            }
                            Constraint::Path {
                                path:
                                    JointPath::Harmonic {
                                        offset,
                                        amplitude,
                                        omega,
                                        phase,
                                    },
                                ..
                            } => {
                                if (col..col + 4).contains(&k) {
                                    *[offset, amplitude, omega, phase][k - col] += d;
                                }
                                col += 4;
                            }
                            _ => {}
                        }
                    }
                    let set = ConstraintSet::new(items).unwrap();
                    self.run_with(&self.model, &set, &self.q0, &self.qd0, &self.torques, te)
                };
                push(mv(eps), mv(-eps), eps);
            }
        }
        if s.columns.t_end.is_some() {
            let eps = 1e-5;
            let mv = |d: f64| self.run(&self.model, &self.q0, &self.qd0, &self.torques, te + d);
            push(mv(eps), mv(-eps), eps);
        }
        (cols, dts)
    }

    /// The exact Jacobian against central differences: the worst relative error of a
    /// column block (x0, torques, params, t_end), and of the event-time row.
    fn check(&self, rtol: f64) -> RunSensitivities {
        let s = simulate_sensitivities(
            &self.model,
            &self.set,
            &self.q0,
            &self.qd0,
            &self.torques,
            &self.opts,
            ALL,
            self.impact,
        )
        .unwrap();
        let (fd, fd_t) = self.central(&s);
        let c = &s.columns;
        let mut blocks = vec![];
        if let Some(o) = c.x0 {
            blocks.push(("x0", o, 2 * NQ));
        }
        if let Some((o, n)) = c.torques {
            blocks.push(("torques", o, n));
        }
        if let Some(o) = c.params {
            blocks.push(("params", o, 18));
        }
        if let Some((o, n)) = c.points {
            blocks.push(("points", o, n));
        }
        if let Some((o, n)) = c.targets {
            blocks.push(("targets", o, n));
        }
        if let Some(o) = c.t_end {
            blocks.push(("t_end", o, 1));
        }
        for (name, o, n) in blocks {
            let (mut num, mut den) = (0.0, 0.0);
            for j in o..o + n {
                for i in 0..2 * NQ {
                    num += (s.dx[(i, j)] - fd[j][i]).powi(2);
                    den += fd[j][i].powi(2);
                }
            }
            // relative to the block's size, or to 1 for a block that is zero but for the
            // noise of the differences (a locked free fall is quadratic in t, so RK4 is
            // exact and its final state does not move with the step size)
            let e = (num / den.max(1.0)).sqrt();
            if e > rtol {
                for j in o..o + n {
                    let d: f64 = (0..2 * NQ)
                        .map(|i| (s.dx[(i, j)] - fd[j][i]).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    let b: f64 = (0..2 * NQ).map(|i| fd[j][i].powi(2)).sum::<f64>().sqrt();
                    eprintln!("col {j}: |diff| {d:.3e} |fd| {b:.3e}");
                    if d > 1e-6 * b {
                        eprintln!(
                            " exact {:?}\n fd {:?}",
                            s.dx.column(j).iter().collect::<Vec<_>>(),
                            fd[j]
                        );
                    }
                }
            }
            assert!(
                e <= rtol,
                "{name}: relative error {e:.3e} of the state Jacobian"
            );
            if s.event.kind != EventKind::End {
                let (mut num, mut den) = (0.0f64, 0.0f64);
                for j in o..o + n {
                    num += (s.dt_event[j] - fd_t[j]).powi(2);
                    den += fd_t[j].powi(2);
                }
                // the event time moves with t_end only through the truncation error: its
                // derivative is measured against 1 (the scale of dt_e/dt_end)
                let floor = if name == "t_end" { 1.0 } else { 1e-300 };
                let e = (num / den.max(floor)).sqrt();
                assert!(
                    e <= rtol,
                    "{name}: relative error {e:.3e} of the event-time derivatives"
                );
            }
        }
        s
    }
}

fn table() -> Torques {
    let times = vec![0.0, 0.017, 0.05]; // knots off the stage times (a kink there has one-sided derivatives)
    let values = vec![
        [2.0, -3.0, 1.0, 4.0, -2.0, 3.0, -1.0, 2.0],
        [-1.0, 2.0, 3.0, -2.0, 1.0, 0.5, 2.0, -3.0],
        [0.5, 1.0, -2.0, 1.0, 2.0, -1.0, 0.5, 1.0],
    ];
    Torques::table(times, values).unwrap()
}

#[test]
fn free_flight_matches_central_differences_and_the_bits_of_simulate() {
    let mut qd0 = VecQ::zeros();
    for (k, v) in qd0.iter_mut().enumerate() {
        *v = 0.3 * ((k as f64) * 1.7).sin();
    }
    let case = Case {
        model: model(40.0),
        set: ConstraintSet::empty(),
        q0: {
            let mut q = stance_pose();
            q[1] = 1.0;
            q
        },
        qd0,
        torques: table(),
        opts: SimOptions {
            t_end: 0.04,
            dt: 1.3e-3,
            ..SimOptions::default()
        },
        impact: false,
    };
    let s = case.check(1e-6);
    let tr = simulate(
        &case.model,
        &case.set,
        &case.q0,
        &case.qd0,
        &case.torques,
        &case.opts,
    )
    .unwrap();
    let (q, qd) = tr.last_state();
    assert_eq!(
        (s.q, s.qd),
        (q, qd),
        "the replay gives the bits of simulate"
    );
}

fn stance(project: bool) -> Case {
    let m = model(40.0);
    let q0 = stance_pose();
    let kin = Kinematics::at(&m, &q0);
    let set = ConstraintSet::new(vec![
        Constraint::Toe {
            toe: 2,
            point: kin.toe[2],
        },
        Constraint::Toe {
            toe: 3,
            point: kin.toe[3],
        },
        Constraint::Path {
            dof: 3,
            path: JointPath::Harmonic {
                offset: -0.3,
                amplitude: 0.1,
                omega: 20.0,
                phase: -std::f64::consts::FRAC_PI_2,
            },
        },
    ])
    .unwrap();
    Case {
        model: m,
        set,
        q0,
        qd0: {
            let mut v = VecQ::zeros();
            v[3] = 2.0;
            v
        },
        torques: table(),
        opts: SimOptions {
            t_end: 0.03,
            dt: 1.1e-3,
            project,
            constraint_tolerance: 1e-3,
            ..SimOptions::default()
        },
        impact: false,
    }
}

#[test]
fn stance_with_projection_matches_central_differences() {
    let case = stance(true);
    let s = case.check(1e-6);
    let tr = simulate(
        &case.model,
        &case.set,
        &case.q0,
        &case.qd0,
        &case.torques,
        &case.opts,
    )
    .unwrap();
    let (q, qd) = tr.last_state();
    assert_eq!(
        (s.q, s.qd),
        (q, qd),
        "the replay gives the bits of simulate"
    );
}

#[test]
fn stance_with_baumgarte_terms_matches_central_differences() {
    stance(false).check(1e-6);
}

#[test]
fn liftoff_matches_central_differences_of_the_run_and_of_the_event_time() {
    let m = model(5.0);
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
    let case = Case {
        model: m,
        set: ConstraintSet::new(items).unwrap(),
        q0,
        qd0: VecQ::zeros(),
        torques: Torques::Constant(VecU::from_column_slice(&[
            0.0, 0.0, 0.0, 0.0, 5.0, -3.0, 0.0, 0.0,
        ])),
        opts: SimOptions {
            t_end: 2.0,
            dt: 1.7e-3,
            liftoff: true,
            constraint_tolerance: 1e-3,
            ..SimOptions::default()
        },
        impact: false,
    };
    let s = case.check(1e-6);
    assert_eq!(s.event.kind, EventKind::Liftoff);
}

#[test]
fn touchdown_and_plastic_impact_match_central_differences() {
    let m = model(30.0);
    let mut q0 = stance_pose();
    q0[1] = 0.9;
    q0[10] += 0.05; // the hind legs apart: one toe lands first whatever the perturbation
    let set = ConstraintSet::new(
        (3..NQ)
            .map(|d| Constraint::Lock {
                dof: d,
                angle: q0[d],
            })
            .collect(),
    )
    .unwrap();
    let mut qd0 = VecQ::zeros();
    qd0[0] = 1.0;
    qd0[2] = 0.4;
    let case = Case {
        model: m,
        set,
        q0,
        qd0,
        torques: Torques::Zero,
        opts: SimOptions {
            t_end: 1.0,
            dt: 1.3e-3,
            touchdown: true,
            constraint_tolerance: 1e-3,
            ..SimOptions::default()
        },
        impact: true,
    };
    let s = case.check(1e-6);
    assert_eq!(s.event.kind, EventKind::Touchdown);
    assert!(s.impact.is_some());
}

#[test]
fn applied_toe_forces_are_refused_and_stage_tables_and_tabulated_paths_are_differentiated() {
    use flexspine_core::applied_forces::AppliedToeForces;
    let m = model(30.0);
    let q0 = stance_pose();
    let opts = SimOptions {
        t_end: 0.01,
        dt: 1e-3,
        ..SimOptions::default()
    };
    let loads = Torques::Loaded(
        Box::new(Torques::Zero),
        AppliedToeForces::new(vec![0.0, 1.0], vec![[0.0; 8]; 2]).unwrap(),
    );
    let run = |set: &ConstraintSet, torques: &Torques, opts: &SimOptions| {
        simulate_sensitivities(&m, set, &q0, &VecQ::zeros(), torques, opts, ALL, false)
    };
    let e = run(&ConstraintSet::empty(), &loads, &opts).unwrap_err();
    assert!(e.to_string().contains("torques"), "{e}");
    // a per-stage table: one row per evaluation (1 + 4 x 10), each entry a direction
    let stages = Torques::Stages(vec![[0.0; NU]; 41]);
    let s = run(&ConstraintSet::empty(), &stages, &opts).unwrap();
    assert_eq!(s.columns.torques.map(|t| t.1), Some(41 * NU));
    let events = SimOptions {
        touchdown: true,
        ..opts.clone()
    };
    let e = run(&ConstraintSet::empty(), &stages, &events).unwrap_err();
    assert!(e.to_string().contains("torques"), "{e}");
    // a tabulated path with the end time moving: its knots are targets (2 per knot)
    let tab = HermiteTable::new(vec![0.0, 1.0], vec![q0[3]; 2], vec![0.0; 2]).unwrap();
    let set = ConstraintSet::new(vec![Constraint::Path {
        dof: 3,
        path: JointPath::Table(tab),
    }])
    .unwrap();
    let s = run(&set, &Torques::Zero, &opts).unwrap();
    assert_eq!(s.columns.targets.map(|t| t.1), Some(4));
    assert!(s.dx.iter().all(|v| v.is_finite()));
}

#[test]
fn impact_derivatives_match_central_differences_of_the_impact() {
    use flexspine_core::sensitivity::impact_derivatives;
    let m = model(30.0);
    let q = stance_pose();
    let kin = Kinematics::at(&m, &q);
    let set = ConstraintSet::new(vec![
        Constraint::Toe {
            toe: 3,
            point: kin.toe[3],
        },
        Constraint::Lock {
            dof: 3,
            angle: q[3],
        },
    ])
    .unwrap();
    let qd = VecQ::from_fn(|i, _| 0.5 * ((i as f64) * 0.9).cos());
    let d = impact_derivatives(&m, &set, 0.0, &q, &qd).unwrap();
    let eps = 1e-6;
    let (mut num, mut den) = (0.0, 0.0);
    for k in 0..2 * NQ {
        let mv = |s: f64| {
            let (mut a, mut b) = (q, qd);
            if k < NQ {
                a[k] += s
            } else {
                b[k - NQ] += s
            }
            impact(&m, &set, 0.0, &a, &b).unwrap()
        };
        let ((vp, ip), (vm, im)) = (mv(eps), mv(-eps));
        for i in 0..NQ {
            let fd = (vp[i] - vm[i]) / (2.0 * eps);
            let ex = if k < NQ {
                d.qd_dq[(i, k)]
            } else {
                d.qd_dqd[(i, k - NQ)]
            };
            num += (ex - fd).powi(2);
            den += fd * fd;
        }
        for r in 0..d.n {
            let fd = (ip[r] - im[r]) / (2.0 * eps);
            let ex = if k < NQ {
                d.impulses_dq[(r, k)]
            } else {
                d.impulses_dqd[(r, k - NQ)]
            };
            num += (ex - fd).powi(2);
            den += fd * fd;
        }
    }
    let e = (num / den).sqrt();
    assert!(e < 1e-8, "relative error {e:.3e}");
    assert_eq!(d.qd_plus, impact(&m, &set, 0.0, &q, &qd).unwrap().0);
}

/// The model with a spine spring `k_s` and damper `c_s`.
fn damped(k_s: f64, c_s: f64) -> Model {
    Model::new(RobotParams {
        k_s,
        c_s,
        ..RobotParams::bqr3()
    })
    .unwrap()
}

#[test]
fn a_spine_damper_is_differentiated_in_flight_in_stance_and_through_a_touchdown() {
    // flight: the spine free, its rate damped
    let mut qd0 = VecQ::zeros();
    for (k, v) in qd0.iter_mut().enumerate() {
        *v = 0.3 * ((k as f64) * 1.7).sin();
    }
    qd0[3] = 1.5;
    let mut q_air = stance_pose();
    q_air[1] = 1.0;
    let flight = Case {
        model: damped(40.0, 6.0),
        set: ConstraintSet::empty(),
        q0: q_air,
        qd0,
        torques: table(),
        opts: SimOptions {
            t_end: 0.04,
            dt: 1.3e-3,
            ..SimOptions::default()
        },
        impact: false,
    };
    let s = flight.check(1e-6);
    let tr = simulate(
        &flight.model,
        &flight.set,
        &flight.q0,
        &flight.qd0,
        &flight.torques,
        &flight.opts,
    )
    .unwrap();
    assert_eq!(
        (s.q, s.qd),
        tr.last_state(),
        "the replay gives the bits of simulate"
    );
    // stance: both hind toes held, the spine free (its damper against the legs)
    let m = damped(40.0, 6.0);
    let q0 = stance_pose();
    let kin = Kinematics::at(&m, &q0);
    let set = ConstraintSet::new(vec![
        Constraint::Toe {
            toe: 2,
            point: kin.toe[2],
        },
        Constraint::Toe {
            toe: 3,
            point: kin.toe[3],
        },
    ])
    .unwrap();
    for project in [true, false] {
        Case {
            model: m.clone(),
            set: set.clone(),
            q0,
            qd0: {
                let mut v = VecQ::zeros();
                v[3] = 2.0;
                v
            },
            torques: table(),
            opts: SimOptions {
                t_end: 0.03,
                dt: 1.1e-3,
                project,
                constraint_tolerance: 1e-3,
                ..SimOptions::default()
            },
            impact: false,
        }
        .check(1e-6);
    }
    // a touchdown and its plastic impact with the spine free and damped
    let mut q0 = stance_pose();
    q0[1] = 0.9;
    q0[10] += 0.05;
    let set = ConstraintSet::new(
        (4..NQ)
            .map(|d| Constraint::Lock {
                dof: d,
                angle: q0[d],
            })
            .collect(),
    )
    .unwrap();
    let mut qd0 = VecQ::zeros();
    qd0[0] = 1.0;
    qd0[2] = 0.4;
    qd0[3] = -1.0;
    let case = Case {
        model: damped(30.0, 4.0),
        set,
        q0,
        qd0,
        torques: Torques::Zero,
        opts: SimOptions {
            t_end: 1.0,
            dt: 1.3e-3,
            touchdown: true,
            constraint_tolerance: 1e-3,
            ..SimOptions::default()
        },
        impact: true,
    };
    let s = case.check(1e-6);
    assert_eq!(s.event.kind, EventKind::Touchdown);
}
