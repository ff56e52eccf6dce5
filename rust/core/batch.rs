//! Batched evaluation over stacks of states (row-major `(N, 12)` slices), spread over
//! all cores with rayon. Each function writes into a caller-provided output slice and
//! returns an error (never panics) if the slices do not hold the same number of rows;
//! the error of a failing row is wrapped in [`Error::InRow`] with its index.
//!
//! Every function that evaluates the dynamics checks each row (or block of [`LANES`]
//! rows) of its output for finiteness right after writing it, while it is still in
//! the cache: with finite inputs, a non-finite entry means inputs too large for
//! float64 arithmetic, and is returned as [`Error::NonFinite`] in its row. A separate
//! pass over a large output afterwards would read it all back from memory, about a
//! third of the time of the M + C + G kernel on a 20,000-state stack.

use rayon::prelude::*;

use crate::bias::gravity_from_kinematics;
use crate::constraints::ConstraintSet;
use crate::error::{check_result, Error, Result};
use crate::forward_dynamics::{forward_dynamics_into, VecU, Workspace};
use crate::integrator::{
    check_record_budget, record_bytes, simulate, time_based, Phase, SimOptions, Torques, Trajectory,
};
use crate::inverse_dynamics::{rnea_from_kinematics, RneaTerms};
use crate::kinematics::{Kinematics, VecQ, V2};
use crate::lanes::constrained::Layout;
use crate::lanes::integrator::simulate_lanes;
use crate::lanes::{dynamics_terms_lanes, forward_dynamics_lanes, inverse_dynamics_lanes, LANES};
use crate::mass_matrix::mass_matrix_into_slice;
use crate::model::{Model, NQ, NTOE, NU};

/// Rows handed to one rayon task at least (amortises scheduling).
const MIN_ROWS_PER_TASK: usize = 64;

/// Below this many rows a batch runs on the calling thread.
const SERIAL_BELOW: usize = 2 * MIN_ROWS_PER_TASK;

/// Call `f(scratch, i, out_row)` for each of the `out.len() / width` rows of `out`, in
/// parallel for large batches; `init` makes one scratch value per worker task.
pub fn for_each_row<W, I, F>(out: &mut [f64], width: usize, init: I, f: F)
where
    I: Fn() -> W + Sync + Send,
    F: Fn(&mut W, usize, &mut [f64]) + Sync + Send,
{
    if out.len() < SERIAL_BELOW * width {
        let mut w = init();
        for (i, row) in out.chunks_mut(width).enumerate() {
            f(&mut w, i, row);
        }
        return;
    }
    out.par_chunks_mut(width)
        .with_min_len(MIN_ROWS_PER_TASK)
        .enumerate()
        .for_each_init(init, |w, (i, row)| f(w, i, row));
}

/// The number of rows `N` shared by `out` (width `out_width`) and every `(name, slice,
/// width)` input; an error naming the first slice that disagrees.
pub fn common_rows(
    out: &[f64],
    out_width: usize,
    inputs: &[(&str, &[f64], usize)],
) -> Result<usize> {
    let shape = |name: &str, len: usize, w: usize| -> Result<usize> {
        if w == 0 || len % w != 0 {
            return Err(Error::arg(
                name,
                format!("length {len} is not a whole number of rows of {w}"),
            ));
        }
        Ok(len / w)
    };
    let n = shape("out", out.len(), out_width)?;
    for &(name, x, w) in inputs {
        let m = shape(name, x.len(), w)?;
        if m != n {
            return Err(Error::arg(
                name,
                format!("has {m} rows but the output has {n}"),
            ));
        }
    }
    Ok(n)
}

/// [`check_result`] of `block`, rows `first_row..` of `width` values each: the error
/// is `(row, NonFinite)` with the entry counted within its row.
#[inline]
fn check_rows(
    what: &'static str,
    first_row: usize,
    width: usize,
    block: &[f64],
) -> std::result::Result<(), (usize, Error)> {
    match check_result(what, block) {
        Err(Error::NonFinite { entry, .. }) => Err((
            first_row + entry / width,
            Error::NonFinite {
                what,
                entry: entry % width,
            },
        )),
        _ => Ok(()),
    }
}

/// The lowest-row error of a batch, collected from parallel tasks.
#[derive(Default)]
struct FirstError(std::sync::Mutex<Option<(usize, Error)>>);

impl FirstError {
    fn record(&self, (row, e): (usize, Error)) {
        let mut g = self.0.lock().unwrap_or_else(|p| p.into_inner());
        if g.as_ref().map_or(true, |(j, _)| row < *j) {
            *g = Some((row, e));
        }
    }

    fn into_result(self) -> Result<()> {
        match self.0.into_inner().unwrap_or_else(|p| p.into_inner()) {
            None => Ok(()),
            Some((row, e)) => Err(Error::InRow {
                row,
                error: Box::new(e),
            }),
        }
    }
}

/// Like [`for_each_row`] but each row can fail, and each row written is checked for
/// finiteness (a non-finite entry is [`Error::NonFinite`] of `what`); the error of the
/// lowest failing row is returned, wrapped in [`Error::InRow`] with its index.
pub fn try_for_each_row<W, I, F>(
    what: &'static str,
    out: &mut [f64],
    width: usize,
    init: I,
    f: F,
) -> Result<()>
where
    I: Fn() -> W + Sync + Send,
    F: Fn(&mut W, usize, &mut [f64]) -> Result<()> + Sync + Send,
{
    let first = FirstError::default();
    for_each_row(out, width, init, |w, i, row| {
        if let Err(e) = f(w, i, row)
            .map_err(|e| (i, e))
            .and_then(|()| check_rows(what, i, width, row))
        {
            first.record(e);
        }
    });
    first.into_result()
}

/// Call `f(first_row, block)` for the blocks of at most [`LANES`] rows of `out` (rows of
/// `width`), in parallel over chunks of [`MIN_ROWS_PER_TASK`] rows for large batches,
/// and check each block written for finiteness ([`Error::NonFinite`] of `what`); the
/// error of the lowest failing row is returned.
fn try_for_each_lane_block<F>(what: &'static str, out: &mut [f64], width: usize, f: F) -> Result<()>
where
    F: Fn(usize, &mut [f64]) -> std::result::Result<(), (usize, Error)> + Sync + Send,
{
    let first = FirstError::default();
    let run = |start: usize, chunk: &mut [f64]| {
        for (k, block) in chunk.chunks_mut(LANES * width).enumerate() {
            let i = start + k * LANES;
            if let Err(e) = f(i, block).and_then(|()| check_rows(what, i, width, block)) {
                first.record(e);
            }
        }
    };
    if out.len() < SERIAL_BELOW * width {
        run(0, out);
    } else {
        out.par_chunks_mut(MIN_ROWS_PER_TASK * width)
            .enumerate()
            .for_each(|(c, chunk)| run(c * MIN_ROWS_PER_TASK, chunk));
    }
    first.into_result()
}

#[inline]
fn state(x: &[f64], i: usize) -> VecQ {
    VecQ::from_column_slice(&x[i * NQ..(i + 1) * NQ])
}

/// M(q) for each row of `q` (N x 12) into `out` (N x 144, each block symmetric so
/// row- and column-major agree).
pub fn mass_matrix_batch(model: &Model, q: &[f64], out: &mut [f64]) -> Result<()> {
    common_rows(out, NQ * NQ, &[("q", q, NQ)])?;
    try_for_each_row("M", out, NQ * NQ, Kinematics::default, |kin, i, row| {
        kin.update_positions(model, &state(q, i));
        mass_matrix_into_slice(model, kin, row);
        Ok(())
    })
}

/// C(q, qd) for each row into `out` (N x 12).
pub fn coriolis_batch(model: &Model, q: &[f64], qd: &[f64], out: &mut [f64]) -> Result<()> {
    common_rows(out, NQ, &[("q", q, NQ), ("qd", qd, NQ)])?;
    try_for_each_row("C", out, NQ, Kinematics::default, |kin, i, row| {
        let qi = state(q, i);
        kin.update_positions(model, &qi);
        kin.update_velocities(model, &state(qd, i));
        kin.update_velocity_product_accelerations(model);
        let c = rnea_from_kinematics(
            model,
            kin,
            qi[3],
            None,
            RneaTerms {
                gravity: false,
                spring: false,
            },
        );
        row.copy_from_slice(c.as_slice());
        Ok(())
    })
}

/// G(q) for each row into `out` (N x 12).
pub fn gravity_batch(model: &Model, q: &[f64], out: &mut [f64]) -> Result<()> {
    common_rows(out, NQ, &[("q", q, NQ)])?;
    try_for_each_row("G", out, NQ, Kinematics::default, |kin, i, row| {
        let qi = state(q, i);
        kin.update_positions(model, &qi);
        row.copy_from_slice(gravity_from_kinematics(model, kin, qi[3]).as_slice());
        Ok(())
    })
}

/// M, C and G of each row in one pass (kinematics computed once, [`LANES`] states at a
/// time by [`dynamics_terms_lanes`]): `m_out` N x 144, `c_out` and `g_out` N x 12.
pub fn dynamics_terms_batch(
    model: &Model,
    q: &[f64],
    qd: &[f64],
    m_out: &mut [f64],
    c_out: &mut [f64],
    g_out: &mut [f64],
) -> Result<()> {
    let n = common_rows(
        c_out,
        NQ,
        &[
            ("q", q, NQ),
            ("qd", qd, NQ),
            ("m_out", m_out, NQ * NQ),
            ("g_out", g_out, NQ),
        ],
    )?;
    let first = FirstError::default();
    // rows [start, start + len) of every array, LANES at a time
    let run = |start: usize, m: &mut [f64], c: &mut [f64], g: &mut [f64]| {
        let len = c.len() / NQ;
        let mut k = 0;
        while k < len {
            let w = LANES.min(len - k);
            let (r0, r1) = ((start + k) * NQ, (start + k + w) * NQ);
            let (mb, cb, gb) = (
                &mut m[k * NQ * NQ..(k + w) * NQ * NQ],
                &mut c[k * NQ..(k + w) * NQ],
                &mut g[k * NQ..(k + w) * NQ],
            );
            dynamics_terms_lanes(model, &q[r0..r1], &qd[r0..r1], mb, cb, gb);
            for checked in [
                check_rows("M", start + k, NQ * NQ, mb),
                check_rows("C", start + k, NQ, cb),
                check_rows("G", start + k, NQ, gb),
            ] {
                if let Err(e) = checked {
                    first.record(e);
                }
            }
            k += w;
        }
    };
    if n < SERIAL_BELOW {
        run(0, m_out, c_out, g_out);
    } else {
        let rows = MIN_ROWS_PER_TASK;
        m_out
            .par_chunks_mut(rows * NQ * NQ)
            .zip(c_out.par_chunks_mut(rows * NQ))
            .zip(g_out.par_chunks_mut(rows * NQ))
            .enumerate()
            .for_each(|(chunk, ((a, b), c))| run(chunk * rows, a, b, c));
    }
    first.into_result()
}

fn toe_forces(f: Option<&[f64]>, i: usize) -> Option<[V2; NTOE]> {
    f.map(|f| {
        let r = &f[i * 2 * NTOE..(i + 1) * 2 * NTOE];
        [
            V2::new(r[0], r[1]),
            V2::new(r[2], r[3]),
            V2::new(r[4], r[5]),
            V2::new(r[6], r[7]),
        ]
    })
}

/// Inverse dynamics for each row, [`LANES`] states at a time
/// ([`inverse_dynamics_lanes`]); `forces` is N x 8 (toes FL, FR, BL, BR, each (x, y)).
pub fn inverse_dynamics_batch(
    model: &Model,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
    forces: Option<&[f64]>,
    out: &mut [f64],
) -> Result<()> {
    common_rows(
        out,
        NQ,
        &[
            ("q", q, NQ),
            ("qd", qd, NQ),
            ("qdd", qdd, NQ),
            (
                "toe_forces",
                forces.unwrap_or(q),
                if forces.is_some() { 2 * NTOE } else { NQ },
            ),
        ],
    )?;
    try_for_each_lane_block("the inverse dynamics", out, NQ, |i, block| {
        let (r0, r1) = (i * NQ, i * NQ + block.len());
        let f = forces.map(|f| &f[i * 2 * NTOE..(i + block.len() / NQ) * 2 * NTOE]);
        inverse_dynamics_lanes(model, &q[r0..r1], &qd[r0..r1], &qdd[r0..r1], f, block);
        Ok(())
    })
}

/// Unconstrained forward dynamics for each row, [`LANES`] states at a time
/// ([`forward_dynamics_lanes`]); `u` is N x 8. A state whose M the kernel finds not
/// positive definite is re-evaluated by the scalar [`forward_dynamics_into`], whose
/// error is returned.
pub fn forward_dynamics_batch(
    model: &Model,
    q: &[f64],
    qd: &[f64],
    u: &[f64],
    forces: Option<&[f64]>,
    out: &mut [f64],
) -> Result<()> {
    common_rows(
        out,
        NQ,
        &[
            ("q", q, NQ),
            ("qd", qd, NQ),
            ("u", u, NU),
            (
                "toe_forces",
                forces.unwrap_or(q),
                if forces.is_some() { 2 * NTOE } else { NQ },
            ),
        ],
    )?;
    try_for_each_lane_block("the forward dynamics", out, NQ, |i, block| {
        let w = block.len() / NQ;
        let (r0, r1) = (i * NQ, (i + w) * NQ);
        let f = forces.map(|f| &f[i * 2 * NTOE..(i + w) * 2 * NTOE]);
        let bad = forward_dynamics_lanes(
            model,
            &q[r0..r1],
            &qd[r0..r1],
            &u[i * NU..(i + w) * NU],
            f,
            block,
        );
        if bad == 0 {
            return Ok(());
        }
        for l in (0..w).filter(|l| bad & (1 << l) != 0) {
            let k = i + l;
            let uk = VecU::from_column_slice(&u[k * NU..(k + 1) * NU]);
            let fk = toe_forces(forces, k);
            let mut ws = Workspace::default();
            let qdd = forward_dynamics_into(
                model,
                &state(q, k),
                &state(qd, k),
                &uk,
                fk.as_ref(),
                &mut ws,
            )
            .map_err(|e| (k, e))?;
            block[l * NQ..(l + 1) * NQ].copy_from_slice(qdd.as_slice());
        }
        Ok(())
    })
}

/// Runs of one constraint layout given to one task of the four-lane integrator (a
/// multiple of [`LANES`]; smaller batches are split so that every thread gets work).
const RUNS_PER_TASK: usize = 4 * LANES;

/// Split `n` runs into tasks for the four-lane integrator: at most [`RUNS_PER_TASK`] runs,
/// a multiple of [`LANES`], and at least two tasks per thread when there are enough runs.
fn lane_tasks(n: usize) -> usize {
    let threads = rayon::current_num_threads().max(1);
    let per = n.div_ceil(2 * threads).div_ceil(LANES) * LANES;
    per.clamp(LANES, RUNS_PER_TASK)
}

/// Simulate one phase from each of N initial states (rows of `q0`, `qd0`), in parallel.
/// With time-based torques (a function of time and of the evaluation count alone: none,
/// a constant, a time table, a per-stage table) the runs go four at a time through the
/// four-lane integrator (`lanes::integrator`) (each run's bits do not depend on the
/// others); otherwise one at a time.
pub fn simulate_batch(
    model: &Model,
    set: &ConstraintSet,
    q0: &[f64],
    qd0: &[f64],
    torques: &Torques,
    opts: &SimOptions,
) -> Vec<Result<Trajectory>> {
    if q0.len() % NQ != 0 || qd0.len() != q0.len() {
        return vec![Err(Error::arg(
            "qd0",
            format!("q0 and qd0 must hold the same whole number of rows of {NQ}"),
        ))];
    }
    let n = q0.len() / NQ;
    if let Err(e) = check_record_budget(n as f64 * record_bytes(set, opts), n) {
        return vec![Err(e)];
    }
    if time_based(torques) {
        let layout = Layout::of(set);
        let per = lane_tasks(n);
        let starts: Vec<usize> = (0..n).step_by(per).collect();
        return starts
            .into_par_iter()
            .flat_map_iter(|s| {
                let m = per.min(n - s);
                simulate_lanes(model, &layout, m, |k| {
                    Phase::start(
                        model,
                        set,
                        &state(q0, s + k),
                        &state(qd0, s + k),
                        torques,
                        opts,
                    )
                })
            })
            .collect();
    }
    (0..n)
        .into_par_iter()
        .map(|i| simulate(model, set, &state(q0, i), &state(qd0, i), torques, opts))
        .collect()
}

/// One run of [`simulate_runs`]: its own constraints, torques, initial state and times.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// Constraint set of the run.
    pub set: ConstraintSet,
    /// Initial coordinates.
    pub q0: VecQ,
    /// Initial velocities.
    pub qd0: VecQ,
    /// Joint torques.
    pub torques: Torques,
    /// Times, step, events.
    pub opts: SimOptions,
}

/// Simulate independent runs (each with its own constraints, torques and times), in
/// parallel. Runs with time-based torques go four at a time through the four-lane
/// integrator (`lanes::integrator`; runs of one constraint layout share the lanes; a run
/// gives the same bits whichever runs it shares them with, alone included); the others
/// one at a time.
pub fn simulate_runs(model: &Model, runs: &[Run]) -> Vec<Result<Trajectory>> {
    let total: f64 = runs.iter().map(|r| record_bytes(&r.set, &r.opts)).sum();
    if let Err(e) = check_record_budget(total, runs.len()) {
        return vec![Err(e)];
    }
    // tasks: runs of one layout (in the order given), or single runs for the scalar path
    let mut groups: Vec<(Option<Layout>, Vec<usize>)> = Vec::new();
    for (i, r) in runs.iter().enumerate() {
        if !time_based(&r.torques) {
            groups.push((None, vec![i]));
            continue;
        }
        let layout = Layout::of(&r.set);
        match groups.iter_mut().find(|(l, _)| *l == Some(layout)) {
            Some((_, idx)) => idx.push(i),
            None => groups.push((Some(layout), vec![i])),
        }
    }
    let mut tasks: Vec<(Option<Layout>, &[usize])> = Vec::new();
    for (layout, idx) in &groups {
        let per = if layout.is_some() {
            lane_tasks(idx.len())
        } else {
            1
        };
        tasks.extend(idx.chunks(per).map(|c| (*layout, c)));
    }
    let done: Vec<(usize, Result<Trajectory>)> = tasks
        .into_par_iter()
        .flat_map_iter(|(layout, idx)| {
            let results = match layout {
                Some(layout) => simulate_lanes(model, &layout, idx.len(), |k| {
                    let r = &runs[idx[k]];
                    Phase::start(model, &r.set, &r.q0, &r.qd0, &r.torques, &r.opts)
                }),
                _ => idx
                    .iter()
                    .map(|&i| {
                        let r = &runs[i];
                        simulate(model, &r.set, &r.q0, &r.qd0, &r.torques, &r.opts)
                    })
                    .collect(),
            };
            idx.iter().copied().zip(results)
        })
        .collect();
    let mut out: Vec<Option<Result<Trajectory>>> = (0..runs.len()).map(|_| None).collect();
    for (i, r) in done {
        out[i] = Some(r);
    }
    out.into_iter()
        .map(|r| r.expect("every run was simulated"))
        .collect()
}
