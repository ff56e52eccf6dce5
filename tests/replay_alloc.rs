//! The replay of a run with its derivatives ([`simulate_sensitivities`],
//! [`simulate_seeded`]) keeps its buffers in a workspace sized once per run: a counting
//! global allocator shows how many allocations a step makes (the difference between a
//! run of 200 steps and one of 100, over 100).
//!
//! What is left per step are the packing buffers of the dense products of the 12 x 12 (or
//! 12 x 8, 12 x 18) derivative blocks with the 12 x P tangents (P > 5), which nalgebra
//! hands to `matrixmultiply`: that crate allocates one per call, and computing those
//! products any other way would change their summation order (the replay's results are
//! kept to the bit).

use flexspine_core::seeded_sensitivity::{simulate_seeded, Mat};
use flexspine_core::sensitivity::{simulate_sensitivities, Wrt};
use flexspine_core::*;

mod common;
#[path = "common/counting.rs"]
mod counting;

use common::takeoff;
use counting::allocations;

/// Allocations of the replay along `wrt` (or along `seed`) over `steps` steps, the
/// simulation that precedes it included.
fn allocations_of(steps: usize, wrt: Wrt, seed: Option<&Mat>) -> usize {
    let (model, set, q0, torques, opts) = takeoff(steps);
    let qd0 = VecQ::zeros();
    let before = allocations();
    let n = match seed {
        None => {
            simulate_sensitivities(&model, &set, &q0, &qd0, &torques, &opts, wrt, false)
                .unwrap()
                .steps
        }
        Some(sd) => {
            simulate_seeded(
                &model,
                &set,
                &q0,
                &qd0,
                &torques,
                &opts,
                wrt,
                Some(sd),
                false,
                false,
            )
            .unwrap()
            .run
            .steps
        }
    };
    let after = allocations();
    assert_eq!(n, steps, "the run must not end early on an event");
    after - before
}

/// Allocations per step: (200-step run - 100-step run) / 100.
fn per_step(wrt: Wrt, seed: Option<&Mat>) -> f64 {
    let short = allocations_of(100, wrt, seed);
    let long = allocations_of(200, wrt, seed);
    (long as f64 - short as f64) / 100.0
}

#[test]
fn the_replay_allocates_only_the_dense_products_packing_buffers() {
    // the start state, the parameters, the targets and the end time (54 columns, one
    // thread: fewer than 32 start-state and torque directions)
    let wrt = Wrt {
        x0: true,
        params: true,
        targets: true,
        t_end: true,
        ..Wrt::default()
    };
    let unit = per_step(wrt, None);
    let x0 = Wrt {
        x0: true,
        ..Wrt::default()
    };
    let seed = Mat::from_fn(2 * NQ, 8, |i, j| if i % 8 == j { 1.0 } else { 0.1 });
    let seeded = per_step(x0, Some(&seed));
    eprintln!("allocations per step: {unit} (54 unit columns), {seeded} (8 seeded columns)");
    // unit columns: four evaluations of five products each (f_q dq, f_qd dqd, f_u du and
    // the two of the path's target terms through S^-1) and the projection's two KKT
    // systems of four products each; seeded: four evaluations of two (f_u du for qdd and
    // mu) and the projection's eight. Before the workspace: 172 and 128.
    assert!(
        unit <= 28.0,
        "{unit} allocations a step along the unit columns (at most 28: the products' packing buffers)"
    );
    assert!(
        seeded <= 16.0,
        "{seeded} allocations a step along the seeds (at most 16: the products' packing buffers)"
    );
}
