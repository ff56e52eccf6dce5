//! The arguments and checks both run-sensitivity bindings share, one parser per argument
//! shape: `simulate_sensitivities` (every unit direction, `sensitivity.rs`) and
//! `simulate_seeded` (a seed's columns, `seeded.rs`) name their directions, read their
//! start state and build the replay's options the same way, and refuse derivatives that
//! are not finite with the same error. The friction bindings read their one start state
//! (or state) with the same parser ([`one_start_state`]).

use flexspine_core::integrator::SimOptions;
use flexspine_core::sensitivity::Wrt;
use flexspine_core::{VecQ, NQ};
use numpy::PyArrayDyn;
use pyo3::prelude::*;

use crate::convert::{common_batch, StateArg};
use crate::errors::arg_error;
use crate::row;

/// The input directions of a replay by name, in the order of its layout.
const DIRECTIONS: [&str; 8] = [
    "x0", "torques", "params", "points", "targets", "law", "t_end", "omega",
];

/// Turn on the direction `name` in `w`. `arg` is the argument that names it, `kind` what
/// it calls a name (`"direction"`, `"block"`), `torques` whether the torque entries are
/// one of its names (a seed cannot cover them); any other name is a `ValueError` that
/// lists the names it takes.
pub(crate) fn add_direction(
    w: &mut Wrt,
    name: &str,
    arg: &str,
    kind: &str,
    torques: bool,
) -> PyResult<()> {
    match name {
        "x0" => w.x0 = true,
        "torques" if torques => w.torques = true,
        "params" => w.params = true,
        "points" => w.points = true,
        "targets" => w.targets = true,
        "law" => w.law = true,
        "t_end" => w.t_end = true,
        "omega" => w.omega = true,
        other => {
            let names: Vec<String> = DIRECTIONS
                .iter()
                .filter(|n| torques || **n != "torques")
                .map(|n| format!("'{n}'"))
                .collect();
            return Err(arg_error(
                arg,
                format!(
                    "unknown {kind} {other:?}; expected any of {}",
                    names.join(", ")
                ),
            ));
        }
    }
    Ok(())
}

/// The options of a run that is replayed with its derivatives: recorded at every step
/// (the replay reads every step), no touch-down or lift-off events (set them on the
/// result where the run watches them).
#[allow(clippy::too_many_arguments)]
pub(crate) fn replay_options(
    t0: f64,
    t_end: f64,
    dt: f64,
    stabilization: Option<f64>,
    project: bool,
    constraint_tol: f64,
    energy_tol: f64,
) -> SimOptions {
    SimOptions {
        t0,
        t_end,
        dt,
        stabilization,
        project,
        record_every: 1,
        constraint_tolerance: constraint_tol,
        energy_tolerance: energy_tol,
        ..SimOptions::default()
    }
}

/// The start states `q0`, `qd0`: (12,) each or stacks `(N, 12)` of one count, and that
/// count (None for one state).
pub(crate) fn start_states<'py>(
    q0: &Bound<'py, PyAny>,
    qd0: &Bound<'py, PyAny>,
) -> PyResult<(StateArg<'py>, StateArg<'py>, Option<usize>)> {
    let (qa, va) = (
        StateArg::new("q0", q0, &[NQ])?,
        StateArg::new("qd0", qd0, &[NQ])?,
    );
    let batch = common_batch(&[&qa, &va])?;
    Ok((qa, va, batch))
}

/// One start state `(q, qd)` of 12 entries each, every entry finite, the errors naming
/// `names` (`("q0", "qd0")` for a run, `("q", "qd")` for a state): float64 numpy arrays of
/// shape (12,) ([`start_states`], a stack refused) or sequences of 12 numbers (a list, an
/// array of another dtype).
pub(crate) fn one_start_state(
    q0: &Bound<'_, PyAny>,
    qd0: &Bound<'_, PyAny>,
    names: (&'static str, &'static str),
) -> PyResult<(VecQ, VecQ)> {
    let is_array = |x: &Bound<'_, PyAny>| x.downcast::<PyArrayDyn<f64>>().is_ok();
    if is_array(q0) && is_array(qd0) {
        let (qa, va) = (
            StateArg::new(names.0, q0, &[NQ])?,
            StateArg::new(names.1, qd0, &[NQ])?,
        );
        if common_batch(&[&qa, &va])?.is_some() {
            return Err(arg_error(names.0, "one start state (12,), not a stack"));
        }
        let (qs, vs) = (qa.slice()?, va.slice()?);
        return Ok((row(qs, 0), row(vs, 0)));
    }
    Ok((state_vector(names.0, q0)?, state_vector(names.1, qd0)?))
}

/// A sequence of 12 finite numbers (the argument `name`).
fn state_vector(name: &str, v: &Bound<'_, PyAny>) -> PyResult<VecQ> {
    let v: Vec<f64> = v.extract().map_err(|_| {
        arg_error(
            name,
            format!(
                "expected a float64 numpy array of shape ({NQ},) or a sequence of {NQ} numbers"
            ),
        )
    })?;
    if v.len() != NQ {
        return Err(arg_error(
            name,
            format!("must have {NQ} entries, got {}", v.len()),
        ));
    }
    if let Some(k) = v.iter().position(|x| !x.is_finite()) {
        return Err(arg_error(
            name,
            format!("entry {k} is {} (every entry must be finite)", v[k]),
        ));
    }
    Ok(VecQ::from_column_slice(&v))
}

/// The refusal of a run's derivatives that are not all finite (`name` the argument the
/// error names): float64 cannot differentiate a run that sensitive.
pub(crate) fn finite_derivatives<'a>(
    name: &str,
    values: impl Iterator<Item = &'a f64>,
) -> PyResult<()> {
    let mut values = values;
    if let Some(k) = values.position(|v| !v.is_finite()) {
        return Err(arg_error(name, format!("the run's derivatives are not finite (entry {k}): the run is too sensitive to be differentiated in float64")));
    }
    Ok(())
}

/// The entries of a matrix row by row (numpy's order).
pub(crate) fn row_major(x: &nalgebra::DMatrix<f64>) -> Vec<f64> {
    (0..x.nrows())
        .flat_map(|i| (0..x.ncols()).map(move |j| x[(i, j)]))
        .collect()
}
