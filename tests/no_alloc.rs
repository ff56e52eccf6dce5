//! "No heap allocation inside a step": a counting global allocator shows that the
//! number of allocations of a simulation does not grow with its number of steps
//! (the record buffers are reserved once, before the loop).

use flexspine_core::*;

mod common;
#[path = "common/counting.rs"]
mod counting;

use common::takeoff;
use counting::allocations;

fn allocations_of(steps: usize) -> usize {
    let (model, set, q0, torques, opts) = takeoff(steps);
    let before = allocations();
    let tr = simulate(&model, &set, &q0, &VecQ::zeros(), &torques, &opts).unwrap();
    let after = allocations();
    assert_eq!(
        tr.len(),
        steps + 1,
        "the run must not end early on an event"
    );
    after - before
}

/// Allocations of four take-offs simulated four at a time (the lane integrator), counted
/// on this thread: a one-thread pool that runs its work on the calling thread.
fn lane_allocations_of(pool: &rayon::ThreadPool, steps: usize) -> usize {
    let (model, set, q0, torques, opts) = takeoff(steps);
    let (q, qd) = (q0.as_slice().repeat(4), vec![0.0; 4 * NQ]);
    let before = allocations();
    let trs = pool.install(|| batch::simulate_batch(&model, &set, &q, &qd, &torques, &opts));
    let after = allocations();
    assert!(trs.iter().all(|tr| tr.as_ref().unwrap().len() == steps + 1));
    after - before
}

#[test]
fn simulation_allocations_do_not_grow_with_the_number_of_steps() {
    let short = allocations_of(100);
    let long = allocations_of(1000);
    assert_eq!(
        short, long,
        "allocations: {short} for 100 steps, {long} for 1000 steps"
    );
    assert!(
        short <= 8,
        "only the record buffers are allocated, got {short}"
    );
}

#[test]
fn lane_integrator_allocations_do_not_grow_with_the_number_of_steps() {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .use_current_thread()
        .build()
        .unwrap();
    let short = lane_allocations_of(&pool, 100);
    let long = lane_allocations_of(&pool, 1000);
    assert_eq!(
        short, long,
        "allocations: {short} for 100 steps, {long} for 1000 steps"
    );
    assert!(short > 0 && short <= 48, "only the record buffers and the result list are allocated (counted on this thread), got {short}");
}
