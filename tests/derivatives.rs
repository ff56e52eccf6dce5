//! The exact derivatives of inverse and forward dynamics (`inverse_dynamics_derivatives`,
//! `forward_dynamics_derivatives`), checked without Python: against central differences
//! of the f64 functions (eps = 1e-6, truncation ~1e-10 relative, so 1e-7 relative over
//! each Jacobian), the identities `dtau/dqdd = M`, `dqdd/dx = -M^-1 dtau/dx`, and the
//! batched functions against the single-state ones (the same bits).

use flexspine_core::forward_dynamics_derivatives::{
    forward_dynamics_derivatives, forward_dynamics_derivatives_batch,
    forward_dynamics_parameter_derivatives,
};
use flexspine_core::inverse_dynamics_derivatives::{
    inverse_dynamics_derivatives, inverse_dynamics_derivatives_batch,
    inverse_dynamics_parameter_derivatives, PARAMETER_NAMES,
};
use flexspine_core::*;
use nalgebra::SMatrix;

mod common;

use common::{central, rel, EPS};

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

const FD_RTOL: f64 = 1e-7;

fn model() -> Model {
    Model::new(RobotParams {
        k_s: 95.0,
        c_bF: 0.2,
        J1: 0.05,
        ..RobotParams::bqr3()
    })
    .unwrap()
}

fn forces(rng: &mut Rng) -> [V2; NTOE] {
    std::array::from_fn(|_| {
        V2::new(
            300.0 * (2.0 * rng.next() - 1.0),
            300.0 * (2.0 * rng.next() - 1.0),
        )
    })
}

#[test]
fn inverse_dynamics_derivatives_match_central_differences() {
    let m = model();
    let mut rng = Rng(11);
    for _ in 0..20 {
        let (q, qd, qdd, f) = (rng.vec(3.0), rng.vec(5.0), rng.vec(20.0), forces(&mut rng));
        let d = inverse_dynamics_derivatives(&m, &q, &qd, &qdd, Some(&f));
        let dq = central(|x| inverse_dynamics(&m, x, &qd, &qdd, Some(&f)), &q);
        let dqd = central(|x| inverse_dynamics(&m, &q, x, &qdd, Some(&f)), &qd);
        assert!(rel(&d.dq, &dq) < FD_RTOL, "dtau/dq {}", rel(&d.dq, &dq));
        assert!(
            rel(&d.dqd, &dqd) < FD_RTOL,
            "dtau/dqd {}",
            rel(&d.dqd, &dqd)
        );
        let tau = inverse_dynamics(&m, &q, &qd, &qdd, Some(&f));
        assert!((d.tau - tau).norm() <= 1e-12 * tau.norm());
    }
}

#[test]
fn forward_dynamics_derivatives_match_central_differences_and_the_identity() {
    let m = model();
    let mut rng = Rng(12);
    for _ in 0..20 {
        let (q, qd) = (rng.vec(3.0), rng.vec(5.0));
        let u = VecU::from_fn(|_, _| 50.0 * (2.0 * rng.next() - 1.0));
        let d = forward_dynamics_derivatives(&m, &q, &qd, &u, None).unwrap();
        let dq = central(|x| forward_dynamics(&m, x, &qd, &u, None).unwrap(), &q);
        let dqd = central(|x| forward_dynamics(&m, &q, x, &u, None).unwrap(), &qd);
        assert!(rel(&d.dq, &dq) < FD_RTOL, "dqdd/dq {}", rel(&d.dq, &dq));
        assert!(
            rel(&d.dqd, &dqd) < FD_RTOL,
            "dqdd/dqd {}",
            rel(&d.dqd, &dqd)
        );
        // M dqdd/dx = -dtau/dx at the state's qdd, and M dqdd/du = B
        let mm = mass_matrix(&m, &Kinematics::at(&m, &q));
        let id = inverse_dynamics_derivatives(&m, &q, &qd, &d.qdd, None);
        assert!(rel(&(mm * d.dq), &(-id.dq)) < 1e-12);
        assert!(rel(&(mm * d.dqd), &(-id.dqd)) < 1e-12);
        let b = mm * d.du;
        for i in 0..NQ {
            for k in 0..NU {
                let expected = if i == k + 4 { 1.0 } else { 0.0 };
                assert!((b[(i, k)] - expected).abs() < 1e-12);
            }
        }
    }
}

#[test]
fn parameter_derivatives_match_central_differences() {
    let m = model();
    let mut rng = Rng(13);
    let (q, qd, qdd, f) = (rng.vec(3.0), rng.vec(5.0), rng.vec(20.0), forces(&mut rng));
    let u = VecU::from_fn(|_, _| 50.0 * (2.0 * rng.next() - 1.0));
    let did = inverse_dynamics_parameter_derivatives(&m, &q, &qd, &qdd, Some(&f));
    let dfd = forward_dynamics_parameter_derivatives(&m, &q, &qd, &u, Some(&f)).unwrap();
    let set = |p: &RobotParams, k: usize, v: f64| -> Model {
        let mut p = *p;
        let slot = match PARAMETER_NAMES[k] {
            "m_bB" => &mut p.m_bB,
            "m_bF" => &mut p.m_bF,
            "m1" => &mut p.m1,
            "m2" => &mut p.m2,
            "l_bB" => &mut p.l_bB,
            "l_bF" => &mut p.l_bF,
            "l1" => &mut p.l1,
            "l2" => &mut p.l2,
            "g" => &mut p.g,
            "k_s" => &mut p.k_s,
            "c_bB" => &mut p.c_bB,
            "c_bF" => &mut p.c_bF,
            "c1" => &mut p.c1,
            "c2" => &mut p.c2,
            "J_bB" => &mut p.J_bB,
            "J_bF" => &mut p.J_bF,
            "J1" => &mut p.J1,
            _ => &mut p.J2,
        };
        *slot += v;
        Model::new(p).unwrap()
    };
    for (k, name) in PARAMETER_NAMES.iter().enumerate() {
        // a step of 1e-5 keeps the round-off of the forward dynamics (|qdd| ~ 1e3) below 1e-8
        let h = 1e-5;
        let (plus, minus) = (set(&m.params, k, h), set(&m.params, k, -h));
        let id = (inverse_dynamics(&plus, &q, &qd, &qdd, Some(&f))
            - inverse_dynamics(&minus, &q, &qd, &qdd, Some(&f)))
            / (2.0 * h);
        let fd = (forward_dynamics(&plus, &q, &qd, &u, Some(&f)).unwrap()
            - forward_dynamics(&minus, &q, &qd, &u, Some(&f)).unwrap())
            / (2.0 * h);
        assert!(
            (did.column(k) - id).norm() <= FD_RTOL * id.norm().max(1.0),
            "{name}: {} vs {}",
            did.column(k),
            id
        );
        assert!(
            (dfd.column(k) - fd).norm() <= FD_RTOL * fd.norm().max(1.0),
            "{name}: {} vs {}",
            dfd.column(k),
            fd
        );
    }
    // d tau / d k_s = phi_S e_3
    let mut e3 = VecQ::zeros();
    e3[3] = q[3];
    assert_eq!(did.column(9).into_owned(), e3);
}

/// Largest `||a - b||_F / ||b||_F` of row-major 12 x C blocks of `a` against `b`.
fn worst_block<const C: usize>(a: &[f64], b: &[SMatrix<f64, NQ, C>]) -> f64 {
    let mut worst: f64 = 0.0;
    for (i, m) in b.iter().enumerate() {
        let mut num = 0.0;
        for r in 0..NQ {
            for k in 0..C {
                num += (a[i * NQ * C + r * C + k] - m[(r, k)]).powi(2);
            }
        }
        worst = worst.max(num.sqrt() / m.norm().max(f64::MIN_POSITIVE));
    }
    worst
}

/// The batched derivatives (four states at a time, analytical recursion) agree with the
/// single-state tangent pass to 1e-13 relative per block (`dtau/dqdd = M` to the bit),
/// with and without toe forces,
/// spring and rotor inertias, at every block remainder (n = 1..5 and a parallel batch);
/// a row's bits do not depend on the rows it shares its block with.
#[test]
fn batches_match_the_single_state_path_and_name_bad_rows() {
    let rotors = model()
        .with_armature([
            0.02, 0.004, 0.003, 0.0045, 0.0025, 0.005, 0.002, 0.0035, 0.001,
        ])
        .unwrap();
    for (mi, m) in [model(), rotors].iter().enumerate() {
        for (n, with_forces) in [(1, true), (2, false), (3, true), (5, false), (70, true)] {
            let mut rng = Rng(14 + n as u64 + 100 * mi as u64);
            let (mut q, mut qd, mut qdd, mut f) = (vec![], vec![], vec![], vec![]);
            let mut fs = vec![];
            for _ in 0..n {
                q.extend_from_slice(rng.vec(3.0).as_slice());
                qd.extend_from_slice(rng.vec(5.0).as_slice());
                qdd.extend_from_slice(rng.vec(20.0).as_slice());
                let ff = forces(&mut rng);
                f.extend(ff.iter().flat_map(|v| [v.x, v.y]));
                fs.push(ff);
            }
            let u: Vec<f64> = (0..n * NU)
                .map(|_| 50.0 * (2.0 * rng.next() - 1.0))
                .collect();
            let fo = with_forces.then_some(f.as_slice());
            let (mut a, mut b, mut c) =
                (vec![0.0; n * 144], vec![0.0; n * 144], vec![0.0; n * 144]);
            inverse_dynamics_derivatives_batch(m, &q, &qd, &qdd, fo, &mut a, &mut b, &mut c)
                .unwrap();
            let (mut fa, mut fb, mut fc) =
                (vec![0.0; n * 144], vec![0.0; n * 144], vec![0.0; n * 96]);
            forward_dynamics_derivatives_batch(m, &q, &qd, &u, fo, &mut fa, &mut fb, &mut fc)
                .unwrap();
            let row = |x: &[f64], i: usize| VecQ::from_column_slice(&x[i * NQ..(i + 1) * NQ]);
            let (mut ids, mut mms, mut fds) = (vec![], vec![], vec![]);
            for i in 0..n {
                let fi = with_forces.then_some(&fs[i]);
                ids.push(inverse_dynamics_derivatives(
                    m,
                    &row(&q, i),
                    &row(&qd, i),
                    &row(&qdd, i),
                    fi,
                ));
                mms.push(mass_matrix(m, &Kinematics::at(m, &row(&q, i))));
                let ui = VecU::from_column_slice(&u[i * NU..(i + 1) * NU]);
                fds.push(
                    forward_dynamics_derivatives(m, &row(&q, i), &row(&qd, i), &ui, fi).unwrap(),
                );
            }
            let dq: Vec<MatQ> = ids.iter().map(|d| d.dq).collect();
            let dqd: Vec<MatQ> = ids.iter().map(|d| d.dqd).collect();
            let fdq: Vec<MatQ> = fds.iter().map(|d| d.dq).collect();
            let fdqd: Vec<MatQ> = fds.iter().map(|d| d.dqd).collect();
            let fdu: Vec<SMatrix<f64, NQ, NU>> = fds.iter().map(|d| d.du).collect();
            for (what, e) in [
                ("dtau/dq", worst_block(&a, &dq)),
                ("dtau/dqd", worst_block(&b, &dqd)),
                ("dqdd/dq", worst_block(&fa, &fdq)),
                ("dqdd/dqd", worst_block(&fb, &fdqd)),
                ("dqdd/du", worst_block(&fc, &fdu)),
            ] {
                assert!(e <= 1e-13, "{what}, n = {n}, model {mi}: {e:e}");
            }
            // dtau/dqdd is M with its bits
            for (i, mm) in mms.iter().enumerate() {
                for r in 0..NQ {
                    for k in 0..NQ {
                        assert_eq!(c[i * 144 + r * 12 + k], mm[(r, k)]);
                    }
                }
            }
            // the last row alone gives the bits it had in its block
            let k = n - 1;
            let (r0, r1) = (k * NQ, n * NQ);
            let f1 = fo.map(|f| &f[k * 8..n * 8]);
            let (mut a1, mut b1, mut c1) = (vec![0.0; 144], vec![0.0; 144], vec![0.0; 144]);
            inverse_dynamics_derivatives_batch(
                m,
                &q[r0..r1],
                &qd[r0..r1],
                &qdd[r0..r1],
                f1,
                &mut a1,
                &mut b1,
                &mut c1,
            )
            .unwrap();
            assert_eq!(
                (&a[k * 144..], &b[k * 144..], &c[k * 144..]),
                (&a1[..], &b1[..], &c1[..])
            );
            let (mut fa1, mut fb1, mut fc1) = (vec![0.0; 144], vec![0.0; 144], vec![0.0; 96]);
            forward_dynamics_derivatives_batch(
                m,
                &q[r0..r1],
                &qd[r0..r1],
                &u[k * NU..],
                f1,
                &mut fa1,
                &mut fb1,
                &mut fc1,
            )
            .unwrap();
            assert_eq!(
                (&fa[k * 144..], &fb[k * 144..], &fc[k * 96..]),
                (&fa1[..], &fb1[..], &fc1[..])
            );
        }
    }
    let m = model();
    let mut rng = Rng(14);
    let n = 70; // above the parallel threshold
    let mut q = vec![];
    let mut qd = vec![];
    let mut qdd = vec![];
    for _ in 0..n {
        q.extend_from_slice(rng.vec(3.0).as_slice());
        qd.extend_from_slice(rng.vec(5.0).as_slice());
        qdd.extend_from_slice(rng.vec(20.0).as_slice());
    }
    let u: Vec<f64> = (0..n * NU)
        .map(|_| 50.0 * (2.0 * rng.next() - 1.0))
        .collect();
    let (mut a, mut b, mut c) = (vec![0.0; n * 144], vec![0.0; n * 144], vec![0.0; n * 144]);
    let (mut fa, mut fb, mut fc) = (vec![0.0; n * 144], vec![0.0; n * 144], vec![0.0; n * 96]);
    // a row that overflows is named; mismatched inputs are errors, not panics
    qd[40 * NQ + 2] = 1e200;
    let e = inverse_dynamics_derivatives_batch(&m, &q, &qd, &qdd, None, &mut a, &mut b, &mut c)
        .unwrap_err();
    assert!(matches!(e, Error::InRow { row: 40, .. }), "{e:?}");
    let e = forward_dynamics_derivatives_batch(
        &m,
        &q,
        &qd[..NQ * (n - 1)],
        &u,
        None,
        &mut fa,
        &mut fb,
        &mut fc,
    )
    .unwrap_err();
    assert!(
        matches!(e, Error::InvalidArgument { ref name, .. } if name == "qd"),
        "{e:?}"
    );
}

#[test]
fn constrained_dynamics_derivatives_match_central_differences() {
    use flexspine_core::constrained_dynamics_derivatives::constrained_dynamics_derivatives;
    use flexspine_core::forward_dynamics::Workspace;
    let m = model();
    let q = VecQ::from_column_slice(&[
        0.0, 0.5, 0.1, 0.05, 3.49, 2.44, 3.49, 2.44, -1.9, -0.8, -1.9, -0.8,
    ]);
    let kin = Kinematics::at(&m, &q);
    let mut rng = Rng(15);
    let qd = rng.vec(1.0);
    let u = VecU::from_fn(|_, _| 10.0 * (2.0 * rng.next() - 1.0));
    let path = JointPath::Harmonic {
        offset: 0.0,
        amplitude: 0.3,
        omega: 4.0,
        phase: 0.2,
    };
    let set = ConstraintSet::new(vec![
        Constraint::Toe {
            toe: 2,
            point: kin.toe[2],
        },
        Constraint::Toe {
            toe: 3,
            point: kin.toe[3],
        },
        Constraint::Path { dof: 3, path },
        Constraint::Lock { dof: 4, angle: 3.0 },
    ])
    .unwrap();
    let nr = set.n_rows();
    for w in [0.0, 15.0] {
        let mut ws = Workspace::default();
        let d = constrained_dynamics_derivatives(&m, &set, 0.1, &q, &qd, &u, w, &mut ws).unwrap();
        let eval = |q: &VecQ, qd: &VecQ, u: &VecU| {
            let a = constrained_dynamics(&m, &set, 0.1, q, qd, u, w).unwrap();
            (a.qdd, a.multipliers)
        };
        for k in 0..NQ + NQ + NU {
            let (mut dq, mut dqd, mut du) = (VecQ::zeros(), VecQ::zeros(), VecU::zeros());
            match k {
                k if k < NQ => dq[k] = EPS,
                k if k < 2 * NQ => dqd[k - NQ] = EPS,
                k => du[k - 2 * NQ] = EPS,
            }
            let (ap, mp) = eval(&(q + dq), &(qd + dqd), &(u + du));
            let (am, mm) = eval(&(q - dq), &(qd - dqd), &(u - du));
            let (fa, fm) = ((ap - am) / (2.0 * EPS), (mp - mm) / (2.0 * EPS));
            let (oa, om): (VecQ, VecQ) = match k {
                k if k < NQ => (d.qdd_dq.column(k).into(), d.mu_dq.column(k).into()),
                k if k < 2 * NQ => (
                    d.qdd_dqd.column(k - NQ).into(),
                    d.mu_dqd.column(k - NQ).into(),
                ),
                k => (
                    d.qdd_du.column(k - 2 * NQ).into(),
                    d.mu_du.column(k - 2 * NQ).into(),
                ),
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
fn avx2_and_baseline_builds_of_the_derivative_pass_give_the_same_bits() {
    let m = model();
    let mut rng = Rng(16);
    let states: Vec<(VecQ, VecQ, VecQ)> = (0..20)
        .map(|_| (rng.vec(3.0), rng.vec(5.0), rng.vec(20.0)))
        .collect();
    let run = || -> Vec<(MatQ, MatQ)> {
        states
            .iter()
            .map(|(q, qd, qdd)| {
                let d = inverse_dynamics_derivatives(&m, q, qd, qdd, None);
                (d.dq, d.dqd)
            })
            .collect()
    };
    // the four-state batched kernels (inverse and forward dynamics derivatives), with a
    // remainder block
    let n = states.len() - 1;
    let flat = |k: usize| -> Vec<f64> {
        states[..n]
            .iter()
            .flat_map(|s| [s.0, s.1, s.2][k].as_slice().to_vec())
            .collect()
    };
    let (q, qd, qdd) = (flat(0), flat(1), flat(2));
    let u: Vec<f64> = qdd.chunks(NQ).flat_map(|r| r[4..].to_vec()).collect();
    let forces: Vec<f64> = (0..n * 8).map(|k| 10.0 * (k % 7) as f64 - 30.0).collect();
    let batches = || -> Vec<Vec<f64>> {
        let mut o: Vec<Vec<f64>> = [144, 144, 144, 144, 144, 96]
            .iter()
            .map(|w| vec![0.0; n * w])
            .collect();
        let [a, b, c, d, e, f] = &mut o[..] else {
            unreachable!()
        };
        inverse_dynamics_derivatives_batch(&m, &q, &qd, &qdd, Some(&forces), a, b, c).unwrap();
        forward_dynamics_derivatives_batch(&m, &q, &qd, &u, Some(&forces), d, e, f).unwrap();
        o
    };
    let default = lanes::wide_vectors();
    lanes::set_wide_vectors(false);
    let baseline = (run(), batches());
    lanes::set_wide_vectors(true);
    let wide = (run(), batches());
    lanes::set_wide_vectors(default);
    assert_eq!(baseline, wide);
}
