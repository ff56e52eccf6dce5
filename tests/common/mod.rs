//! Set-ups shared by the integration tests (`mod common;` in a test file): the BQR3
//! stance pose, the take-off phase of the allocation tests, and the central differences
//! the derivative tests check against. Each test binary uses a part of them.
#![allow(dead_code)]

use std::f64::consts::PI;

use flexspine_core::*;

/// Step of the central differences.
pub const EPS: f64 = 1e-6;

/// A stance pose of the BQR3 robot: trunk at (0, 0.5) pitched 0.05 rad, spine at
/// -0.3 rad, front legs at 10 pi / 9 and 7 pi / 9, back legs at (-1.9, -0.8).
pub fn stance_pose() -> VecQ {
    VecQ::from_column_slice(&[
        0.0,
        0.5,
        0.05,
        -0.3,
        10.0 * PI / 9.0,
        7.0 * PI / 9.0,
        10.0 * PI / 9.0,
        7.0 * PI / 9.0,
        -1.9,
        -0.8,
        -1.9,
        -0.8,
    ])
}

/// A take-off phase of `steps` steps of 1e-4 s from [`stance_pose`]: back toes held
/// where they are, front legs locked, the spine on a Hermite table, a torque table (no
/// event within 0.1 s).
pub fn takeoff(steps: usize) -> (Model, ConstraintSet, VecQ, Torques, SimOptions) {
    let model = Model::bqr3();
    let q0 = stance_pose();
    let kin = Kinematics::at(&model, &q0);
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
    let table = HermiteTable::new(
        vec![0.0, 0.05, 0.1],
        vec![-0.3, 0.0, 0.3],
        vec![0.0, 6.0, 0.0],
    )
    .unwrap();
    items.push(Constraint::Path {
        dof: 3,
        path: JointPath::Table(table),
    });
    let set = ConstraintSet::new(items).unwrap();
    let torques = Torques::table(
        vec![0.0, 0.1],
        vec![[0.0, 0.0, 0.0, 0.0, 30.0, 10.0, 30.0, 10.0]; 2],
    )
    .unwrap();
    let opts = SimOptions {
        t_end: steps as f64 * 1e-4,
        dt: 1e-4,
        ..SimOptions::default()
    };
    (model, set, q0, torques, opts)
}

/// The central differences `(f(x + EPS e_k) - f(x - EPS e_k)) / (2 EPS)`, column by column.
pub fn central(f: impl Fn(&VecQ) -> VecQ, x: &VecQ) -> MatQ {
    let mut out = MatQ::zeros();
    for k in 0..NQ {
        let mut e = VecQ::zeros();
        e[k] = EPS;
        out.set_column(k, &((f(&(x + e)) - f(&(x - e))) / (2.0 * EPS)));
    }
    out
}

/// `|a - b| / |b|` (Frobenius norms).
pub fn rel(a: &MatQ, b: &MatQ) -> f64 {
    (a - b).norm() / b.norm()
}
