//! Criterion benches of flexspine-core, one group per algorithm (STYLE.md practice 8).
//!
//! Groups: `kinematics`, `mass_matrix`, `bias`, `inverse_dynamics`, `forward_dynamics`,
//! `constrained_dynamics`, `rk4` (free and constrained rollouts), `batch` (stacks of
//! states on all cores), `sensitivity` (the replay of a take-off with its derivatives). Inputs are seeded pseudo-random states (base in [-1, 1] m,
//! angles in [-pi, pi], rates in [-5, 5]); all setup happens outside the timed loop.
//! Each bench runs ~1 s (0.3 s warm-up) so that `cargo bench` finishes in about a
//! minute or two. The peer comparison (Pinocchio, MuJoCo) is `benches/compare_peers.py`.

use std::f64::consts::PI;
use std::hint::black_box;
use std::time::Duration;

use criterion::measurement::WallTime;
use criterion::{criterion_group, criterion_main, BenchmarkGroup, Criterion, Throughput};

use flexspine_core::batch::{
    coriolis_batch, dynamics_terms_batch, forward_dynamics_batch, gravity_batch,
    inverse_dynamics_batch, mass_matrix_batch, simulate_batch,
};
use flexspine_core::lanes::{dynamics_terms_lanes, forward_dynamics_lanes, inverse_dynamics_lanes};
use flexspine_core::{
    constrained_dynamics, coriolis, forward_dynamics, gravity, impact, inverse_dynamics,
    mass_matrix, simulate, Constraint, ConstraintSet, JointPath, Kinematics, Model, RobotParams,
    SimOptions, Torques, VecQ, VecU, NQ, NU, V2,
};

/// Distinct states per single-state bench (cycled through in the timed loop).
const POOL: usize = 256;
/// States per batched bench.
const BATCH: usize = 20_000;

/// SplitMix64: a tiny seeded generator (no extra dev-dependency needed).
struct Rng(u64);

impl Rng {
    fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
}

struct States {
    q: Vec<VecQ>,
    qd: Vec<VecQ>,
    qdd: Vec<VecQ>,
    u: Vec<VecU>,
    forces: Vec<[V2; 4]>,
}

fn states(n: usize, seed: u64) -> States {
    let mut r = Rng(seed);
    let mut s = States {
        q: vec![],
        qd: vec![],
        qdd: vec![],
        u: vec![],
        forces: vec![],
    };
    for _ in 0..n {
        s.q.push(VecQ::from_fn(|i, _| {
            if i < 2 {
                r.uniform(-1.0, 1.0)
            } else {
                r.uniform(-PI, PI)
            }
        }));
        s.qd.push(VecQ::from_fn(|_, _| r.uniform(-5.0, 5.0)));
        s.qdd.push(VecQ::from_fn(|_, _| r.uniform(-20.0, 20.0)));
        s.u.push(VecU::from_fn(|_, _| r.uniform(-50.0, 50.0)));
        s.forces
            .push([(); 4].map(|_| V2::new(r.uniform(-300.0, 300.0), r.uniform(-300.0, 300.0))));
    }
    s
}

fn flat(v: &[VecQ]) -> Vec<f64> {
    v.iter().flat_map(|x| x.iter().copied()).collect()
}

fn model() -> Model {
    let mut p = RobotParams::bqr3();
    p.k_s = 120.0;
    Model::new(p).expect("BQR3 parameters are valid")
}

fn configure(g: &mut BenchmarkGroup<'_, WallTime>) {
    g.warm_up_time(Duration::from_millis(300));
    g.measurement_time(Duration::from_secs(1));
}

/// Take-off pose (MODEL.md section 6, steps 6 and 9; Table 5 case 3): trunk CoM at
/// (0, 0.45), level rear trunk, front legs at eq. 23, back toes at (0.161, 0) by
/// two-link IK with the knee ahead (a_k < 0), spine at -25 deg.
fn takeoff(model: &Model) -> (VecQ, ConstraintSet) {
    let p = &model.params;
    let m0 = p.m_bB + p.m_bF;
    let d_c = (p.m_bB * p.c_bB + p.m_bF * (p.l_bB + p.c_bF)) / m0;
    let hip = V2::new(-d_c, 0.45);
    let toe = V2::new(0.161, 0.0);
    let d = toe - hip;
    let r = d.norm();
    let cos_k = ((r * r - p.l1 * p.l1 - p.l2 * p.l2) / (2.0 * p.l1 * p.l2)).clamp(-1.0, 1.0);
    let a_k = -cos_k.acos();
    let psi1 = d.y.atan2(d.x) - (p.l2 * a_k.sin()).atan2(p.l1 + p.l2 * a_k.cos());
    let phi_s0 = -25.0_f64.to_radians();
    let (ah_f, ak_f) = (10.0 * PI / 9.0, 7.0 * PI / 9.0);
    let q = VecQ::from_column_slice(&[
        hip.x, hip.y, 0.0, phi_s0, ah_f, ak_f, ah_f, ak_f, psi1, a_k, psi1, a_k,
    ]);
    let set = ConstraintSet::new(vec![
        Constraint::Toe { toe: 2, point: toe },
        Constraint::Toe { toe: 3, point: toe },
        Constraint::Lock {
            dof: 4,
            angle: ah_f,
        },
        Constraint::Lock {
            dof: 5,
            angle: ak_f,
        },
        Constraint::Lock {
            dof: 6,
            angle: ah_f,
        },
        Constraint::Lock {
            dof: 7,
            angle: ak_f,
        },
        Constraint::Path {
            dof: 3,
            path: JointPath::Harmonic {
                offset: 0.0,
                amplitude: phi_s0,
                omega: PI / 0.2,
                phase: 0.0,
            },
        },
    ])
    .expect("take-off constraint set is valid");
    (q, set)
}

fn bench_kinematics(c: &mut Criterion) {
    let m = model();
    let s = states(POOL, 1);
    let mut g = c.benchmark_group("kinematics");
    configure(&mut g);
    let mut i = 0;
    g.bench_function("positions", |b| {
        b.iter(|| {
            i = (i + 1) % POOL;
            black_box(Kinematics::at(&m, black_box(&s.q[i])))
        })
    });
    g.bench_function("positions_velocities_accelerations", |b| {
        b.iter(|| {
            i = (i + 1) % POOL;
            let mut k = Kinematics::at_velocity(&m, black_box(&s.q[i]), black_box(&s.qd[i]));
            k.update_accelerations(&m, black_box(&s.qdd[i]));
            black_box(k)
        })
    });
    let kins: Vec<Kinematics> = s.q.iter().map(|q| Kinematics::at(&m, q)).collect();
    g.bench_function("toe_jacobians_4", |b| {
        b.iter(|| {
            i = (i + 1) % POOL;
            let k = black_box(&kins[i]);
            black_box([0, 1, 2, 3].map(|t| k.toe_jacobian(&m, t)))
        })
    });
    g.finish();
}

fn bench_mass_matrix(c: &mut Criterion) {
    let m = model();
    let s = states(POOL, 2);
    let kins: Vec<Kinematics> = s.q.iter().map(|q| Kinematics::at(&m, q)).collect();
    let mut g = c.benchmark_group("mass_matrix");
    configure(&mut g);
    let mut i = 0;
    g.bench_function("crba_from_kinematics", |b| {
        b.iter(|| {
            i = (i + 1) % POOL;
            black_box(mass_matrix(&m, black_box(&kins[i])))
        })
    });
    g.bench_function("with_kinematics", |b| {
        b.iter(|| {
            i = (i + 1) % POOL;
            black_box(mass_matrix(&m, &Kinematics::at(&m, black_box(&s.q[i]))))
        })
    });
    // four states: M, C and G by the scalar functions against the fused four-lane kernel
    let (fq, fqd) = (flat(&s.q), flat(&s.qd));
    let (mut mo, mut co, mut go) = (vec![0.0; 4 * NQ * NQ], vec![0.0; 4 * NQ], vec![0.0; 4 * NQ]);
    g.bench_function("mcg_4_states_scalar", |b| {
        b.iter(|| {
            i = (i + 4) % (POOL - 4);
            for k in i..i + 4 {
                let q = black_box(&s.q[k]);
                black_box((
                    mass_matrix(&m, &Kinematics::at(&m, q)),
                    coriolis(&m, q, black_box(&s.qd[k])),
                    gravity(&m, q),
                ));
            }
        })
    });
    g.bench_function("mcg_4_states_lanes", |b| {
        b.iter(|| {
            i = (i + 4) % (POOL - 4);
            let r = i * NQ..(i + 4) * NQ;
            dynamics_terms_lanes(
                &m,
                black_box(&fq[r.clone()]),
                black_box(&fqd[r]),
                &mut mo,
                &mut co,
                &mut go,
            );
            black_box((&mo, &co, &go));
        })
    });
    g.finish();
}

fn bench_bias(c: &mut Criterion) {
    let m = model();
    let s = states(POOL, 3);
    let mut g = c.benchmark_group("bias");
    configure(&mut g);
    let mut i = 0;
    g.bench_function("coriolis", |b| {
        b.iter(|| {
            i = (i + 1) % POOL;
            black_box(coriolis(&m, black_box(&s.q[i]), black_box(&s.qd[i])))
        })
    });
    g.bench_function("gravity", |b| {
        b.iter(|| {
            i = (i + 1) % POOL;
            black_box(gravity(&m, black_box(&s.q[i])))
        })
    });
    g.finish();
}

fn bench_inverse_dynamics(c: &mut Criterion) {
    let m = model();
    let s = states(POOL, 4);
    let mut g = c.benchmark_group("inverse_dynamics");
    configure(&mut g);
    let mut i = 0;
    g.bench_function("rnea", |b| {
        b.iter(|| {
            i = (i + 1) % POOL;
            black_box(inverse_dynamics(
                &m,
                black_box(&s.q[i]),
                black_box(&s.qd[i]),
                black_box(&s.qdd[i]),
                None,
            ))
        })
    });
    g.bench_function("rnea_toe_forces", |b| {
        b.iter(|| {
            i = (i + 1) % POOL;
            black_box(inverse_dynamics(
                &m,
                &s.q[i],
                &s.qd[i],
                &s.qdd[i],
                Some(black_box(&s.forces[i])),
            ))
        })
    });
    // four states: the scalar pass four times against one call of the four-lane kernel
    let (fq, fqd, fqdd) = (flat(&s.q), flat(&s.qd), flat(&s.qdd));
    let mut out = vec![0.0; 4 * NQ];
    g.bench_function("rnea_4_states_scalar", |b| {
        b.iter(|| {
            i = (i + 4) % (POOL - 4);
            for k in i..i + 4 {
                black_box(inverse_dynamics(
                    &m,
                    black_box(&s.q[k]),
                    black_box(&s.qd[k]),
                    black_box(&s.qdd[k]),
                    None,
                ));
            }
        })
    });
    g.bench_function("rnea_4_states_lanes", |b| {
        b.iter(|| {
            i = (i + 4) % (POOL - 4);
            let r = i * NQ..(i + 4) * NQ;
            inverse_dynamics_lanes(
                &m,
                black_box(&fq[r.clone()]),
                black_box(&fqd[r.clone()]),
                black_box(&fqdd[r]),
                None,
                &mut out,
            );
            black_box(&out);
        })
    });
    g.finish();
}

fn bench_forward_dynamics(c: &mut Criterion) {
    let m = model();
    let s = states(POOL, 5);
    let mut g = c.benchmark_group("forward_dynamics");
    configure(&mut g);
    let mut i = 0;
    g.bench_function("unconstrained", |b| {
        b.iter(|| {
            i = (i + 1) % POOL;
            black_box(forward_dynamics(
                &m,
                black_box(&s.q[i]),
                black_box(&s.qd[i]),
                black_box(&s.u[i]),
                None,
            ))
        })
    });
    let (fq, fqd) = (flat(&s.q), flat(&s.qd));
    let fu: Vec<f64> = s.u.iter().flat_map(|x| x.iter().copied()).collect();
    let mut out = vec![0.0; 4 * NQ];
    g.bench_function("unconstrained_4_states_scalar", |b| {
        b.iter(|| {
            i = (i + 4) % (POOL - 4);
            for k in i..i + 4 {
                black_box(forward_dynamics(
                    &m,
                    black_box(&s.q[k]),
                    black_box(&s.qd[k]),
                    black_box(&s.u[k]),
                    None,
                ))
                .ok();
            }
        })
    });
    g.bench_function("unconstrained_4_states_lanes", |b| {
        b.iter(|| {
            i = (i + 4) % (POOL - 4);
            let r = i * NQ..(i + 4) * NQ;
            let bad = forward_dynamics_lanes(
                &m,
                black_box(&fq[r.clone()]),
                black_box(&fqd[r]),
                black_box(&fu[i * NU..(i + 4) * NU]),
                None,
                &mut out,
            );
            black_box((bad, &out));
        })
    });
    g.finish();
}

fn bench_constrained_dynamics(c: &mut Criterion) {
    let m = model();
    let (q, set) = takeoff(&m);
    let s = states(POOL, 6);
    // velocities consistent with the constraints, around the take-off pose
    let qds: Vec<VecQ> =
        s.qd.iter()
            .map(|qd| {
                impact(&m, &set, 0.0, &q, &(qd * 0.1))
                    .expect("impact at the take-off pose")
                    .0
            })
            .collect();
    let w = SimOptions::default_stabilization(1e-4, false); // a Baumgarte term in the KKT right-hand side
    let mut g = c.benchmark_group("constrained_dynamics");
    configure(&mut g);
    let mut i = 0;
    g.bench_function("kkt_takeoff_9_rows", |b| {
        b.iter(|| {
            i = (i + 1) % POOL;
            black_box(constrained_dynamics(
                &m,
                &set,
                0.05,
                black_box(&q),
                black_box(&qds[i]),
                &s.u[i],
                w,
            ))
        })
    });
    g.bench_function("impact_takeoff_9_rows", |b| {
        b.iter(|| {
            i = (i + 1) % POOL;
            black_box(impact(&m, &set, 0.0, black_box(&q), black_box(&s.qd[i])))
        })
    });
    g.finish();
}

fn bench_rk4(c: &mut Criterion) {
    let m = model();
    let s = states(POOL, 7);
    let steps = 200usize;
    let opts = SimOptions {
        t_end: steps as f64 * 1e-4,
        dt: 1e-4,
        ..SimOptions::default()
    };
    let free = ConstraintSet::empty();
    let (q_to, set_to) = takeoff(&m);
    let qd_to = impact(&m, &set_to, 0.0, &q_to, &VecQ::zeros())
        .expect("impact")
        .0;
    let torques = Torques::table(
        vec![0.0, 0.02],
        vec![[0.0, 0.0, 0.0, 0.0, 60.0, 0.0, 60.0, 0.0], [0.0; NU]],
    )
    .expect("torque table");
    let mut g = c.benchmark_group("rk4");
    configure(&mut g);
    g.sample_size(20);
    g.throughput(Throughput::Elements(steps as u64));
    let mut i = 0;
    g.bench_function("free_rollout_200_steps", |b| {
        b.iter(|| {
            i = (i + 1) % POOL;
            black_box(
                simulate(&m, &free, &s.q[i], &s.qd[i], &Torques::Zero, &opts)
                    .expect("free rollout"),
            )
        })
    });
    g.bench_function("takeoff_rollout_200_steps", |b| {
        b.iter(|| {
            black_box(
                simulate(&m, &set_to, &q_to, &qd_to, &torques, &opts).expect("take-off rollout"),
            )
        })
    });
    // four take-offs on one thread: one at a time, and four at a time in lanes
    let qd4: Vec<VecQ> = (0..4)
        .map(|k| {
            impact(&m, &set_to, 0.0, &q_to, &(s.qd[k] * 0.1))
                .expect("impact")
                .0
        })
        .collect();
    let (q4, qd4f) = (flat(&[q_to; 4]), flat(&qd4));
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("a one-thread pool");
    g.throughput(Throughput::Elements(4 * steps as u64));
    g.bench_function("takeoff_4_runs_scalar", |b| {
        b.iter(|| {
            for qd in &qd4 {
                black_box(
                    simulate(&m, &set_to, &q_to, qd, &torques, &opts).expect("take-off rollout"),
                );
            }
        })
    });
    g.bench_function("takeoff_4_runs_lanes", |b| {
        b.iter(|| {
            one.install(|| black_box(simulate_batch(&m, &set_to, &q4, &qd4f, &torques, &opts)))
        })
    });
    let free4 = (flat(&s.q[..4]), flat(&s.qd[..4]));
    g.bench_function("free_4_runs_scalar", |b| {
        b.iter(|| {
            for k in 0..4 {
                black_box(
                    simulate(&m, &free, &s.q[k], &s.qd[k], &Torques::Zero, &opts)
                        .expect("free rollout"),
                );
            }
        })
    });
    g.bench_function("free_4_runs_lanes", |b| {
        b.iter(|| {
            one.install(|| {
                black_box(simulate_batch(
                    &m,
                    &free,
                    &free4.0,
                    &free4.1,
                    &Torques::Zero,
                    &opts,
                ))
            })
        })
    });
    g.finish();
}

fn bench_batch(c: &mut Criterion) {
    let m = model();
    let s = states(BATCH, 8);
    let (q, qd, qdd) = (flat(&s.q), flat(&s.qd), flat(&s.qdd));
    let u: Vec<f64> = s.u.iter().flat_map(|x| x.iter().copied()).collect();
    let mut out_m = vec![0.0; BATCH * NQ * NQ];
    let mut out = vec![0.0; BATCH * NQ];
    let mut out2 = vec![0.0; BATCH * NQ];
    let mut g = c.benchmark_group("batch");
    configure(&mut g);
    g.sample_size(20);
    g.throughput(Throughput::Elements(BATCH as u64));
    g.bench_function("mass_coriolis_gravity_20000", |b| {
        b.iter(|| {
            mass_matrix_batch(&m, black_box(&q), &mut out_m).expect("batch shapes");
            coriolis_batch(&m, &q, black_box(&qd), &mut out).expect("batch shapes");
            gravity_batch(&m, &q, &mut out2).expect("batch shapes");
            black_box((&out_m, &out, &out2));
        })
    });
    let mut out3 = vec![0.0; BATCH * NQ];
    g.bench_function("dynamics_terms_fused_20000", |b| {
        b.iter(|| {
            dynamics_terms_batch(
                &m,
                black_box(&q),
                black_box(&qd),
                &mut out_m,
                &mut out,
                &mut out3,
            )
            .expect("batch shapes");
            black_box((&out_m, &out, &out3));
        })
    });
    g.bench_function("inverse_dynamics_20000", |b| {
        b.iter(|| {
            inverse_dynamics_batch(&m, black_box(&q), &qd, &qdd, None, &mut out)
                .expect("batch shapes");
            black_box(&out);
        })
    });
    g.bench_function("forward_dynamics_20000", |b| {
        b.iter(|| {
            forward_dynamics_batch(&m, black_box(&q), &qd, &u, None, &mut out)
                .expect("forward dynamics");
            black_box(&out);
        })
    });
    // 64 free rollouts of 200 RK4 steps (compare_peers.py runs the full 2,000 steps)
    let runs = 64usize;
    let steps = 200usize;
    let rs = states(runs, 9);
    let (q0, qd0) = (flat(&rs.q), flat(&rs.qd));
    let opts = SimOptions {
        t_end: steps as f64 * 1e-4,
        dt: 1e-4,
        ..SimOptions::default()
    };
    let free = ConstraintSet::empty();
    g.throughput(Throughput::Elements((runs * steps) as u64));
    g.bench_function("rollout_64x200_steps", |b| {
        b.iter(|| {
            black_box(simulate_batch(
                &m,
                &free,
                black_box(&q0),
                &qd0,
                &Torques::Zero,
                &opts,
            ))
        })
    });
    g.finish();
}

fn bench_sensitivity(c: &mut Criterion) {
    use flexspine_core::seeded_sensitivity::{simulate_seeded, Mat};
    use flexspine_core::sensitivity::{simulate_sensitivities, Wrt};
    let m = model();
    let steps = 100usize;
    let opts = SimOptions {
        t_end: steps as f64 * 1e-4,
        dt: 1e-4,
        ..SimOptions::default()
    };
    let (q_to, set_to) = takeoff(&m);
    let qd_to = impact(&m, &set_to, 0.0, &q_to, &VecQ::zeros())
        .expect("impact")
        .0;
    let torques = Torques::table(
        vec![0.0, 0.02],
        vec![[0.0, 0.0, 0.0, 0.0, 60.0, 0.0, 60.0, 0.0], [0.0; NU]],
    )
    .expect("torque table");
    let x0 = Wrt {
        x0: true,
        ..Wrt::default()
    };
    let x0_params = Wrt {
        x0: true,
        params: true,
        targets: true,
        t_end: true,
        ..Wrt::default()
    };
    // eight seed columns over the 24 start-state directions
    let seed = Mat::from_fn(2 * NQ, 8, |i, j| if i % 8 == j { 1.0 } else { 0.1 });
    let mut g = c.benchmark_group("sensitivity");
    configure(&mut g);
    g.sample_size(10);
    g.throughput(Throughput::Elements(steps as u64));
    g.bench_function("takeoff_x0_100_steps", |b| {
        b.iter(|| {
            black_box(
                simulate_sensitivities(&m, &set_to, &q_to, &qd_to, &torques, &opts, x0, false)
                    .expect("run sensitivities"),
            )
        })
    });
    g.bench_function("takeoff_x0_params_targets_t_end_100_steps", |b| {
        b.iter(|| {
            black_box(
                simulate_sensitivities(
                    &m, &set_to, &q_to, &qd_to, &torques, &opts, x0_params, false,
                )
                .expect("run sensitivities"),
            )
        })
    });
    g.bench_function("takeoff_seeded_8_100_steps", |b| {
        b.iter(|| {
            black_box(
                simulate_seeded(
                    &m,
                    &set_to,
                    &q_to,
                    &qd_to,
                    &torques,
                    &opts,
                    x0,
                    Some(&seed),
                    false,
                    false,
                )
                .expect("seeded run"),
            )
        })
    });
    g.finish();
}

criterion_group!(
    benches,
    bench_kinematics,
    bench_mass_matrix,
    bench_bias,
    bench_inverse_dynamics,
    bench_forward_dynamics,
    bench_constrained_dynamics,
    bench_rk4,
    bench_batch,
    bench_sensitivity
);
criterion_main!(benches);
