//! `flexspine._core.simulate_seeded`: the run sensitivities along a seed matrix, with the
//! tangent at every step (`flexspine_core::seeded_sensitivity`); argument parsing and the
//! arrays only.

use flexspine_core::integrator::Torques;
use flexspine_core::inverse_dynamics_derivatives::NPARAM;
use flexspine_core::seeded_sensitivity::{seed_layout, simulate_seeded as seeded_core, Mat};
use flexspine_core::sensitivity::{Columns, Wrt};
use flexspine_core::NQ;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::to_numpy;
use crate::errors::{arg_error, guarded, to_py};
use crate::sensitivity_args::{
    add_direction, finite_derivatives, one_start_state, replay_options, row_major,
};
use crate::{event_items, parse_constraints, parse_drive, trajectory_dict, PyModel};

/// The seed blocks by name: the direction flag they set and their place in the layout
/// `(first row, rows)`.
fn blocks(c: &Columns) -> Vec<(&'static str, Option<(usize, usize)>)> {
    vec![
        ("x0", c.x0.map(|o| (o, 2 * NQ))),
        ("params", c.params.map(|o| (o, NPARAM))),
        ("points", c.points),
        ("targets", c.targets),
        ("law", c.law),
        ("t_end", c.t_end.map(|o| (o, 1))),
        ("omega", c.omega.map(|o| (o, 1))),
    ]
}

/// The run of `Model.simulate_driven` (a drive spec) and its exact derivatives along the
/// `n` columns of `seed`: a dict of blocks, each `(rows, n)` (`"x0"` 24, `"params"` 18,
/// `"points"` 2 per held toe, `"targets"` the joint rows' targets, `"law"` the toe-force
/// law's numbers in the core's order, `"t_end"` 1, `"omega"` 1), the blocks left out zero.
/// Returns a dict: the final `q`, `qd`, `dx` (24, n), `dt_event` (n,), `h`, `steps`,
/// `event`, `event_toe`, `event_time`, `layout` (block -> (first row, rows)), `every_step`
/// (with `every_step`: `t` (K,), `dt` (K, n), `dx` (K, 24, n), `dqdd` (K, 12, n), `dmu`
/// (K, rows, n); else None) and `trajectory` (the run recorded at every step).
#[pyfunction]
#[pyo3(signature = (model, q0, qd0, constraints, drive, seed, t0=0.0, t_end=1.0, dt=1e-4, stabilization=None, project=true, constraint_tol=1e-6, energy_tol=1e-2, every_step=true))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn simulate_seeded<'py>(
    py: Python<'py>,
    model: PyRef<'py, PyModel>,
    q0: &Bound<'py, PyAny>,
    qd0: &Bound<'py, PyAny>,
    constraints: Option<&Bound<'py, PyAny>>,
    drive: &Bound<'py, PyAny>,
    seed: &Bound<'py, PyDict>,
    t0: f64,
    t_end: f64,
    dt: f64,
    stabilization: Option<f64>,
    project: bool,
    constraint_tol: f64,
    energy_tol: f64,
    every_step: bool,
) -> PyResult<PyObject> {
    guarded(|| {
        let set = parse_constraints(constraints)?;
        let torques: Torques = parse_drive(drive)?;
        let mut given: Vec<(String, Vec<Vec<f64>>)> = Vec::new();
        let mut w = Wrt::default();
        for (k, v) in seed.iter() {
            let name: String = k
                .extract()
                .map_err(|_| arg_error("seed", "its keys must be block names"))?;
            add_direction(&mut w, &name, "seed", "block", false)?;
            let rows: Vec<Vec<f64>> = v.extract().map_err(|_| {
                arg_error(
                    "seed",
                    format!("block {name:?} must be a 2-d array (rows, n) of floats"),
                )
            })?;
            given.push((name, rows));
        }
        let layout = seed_layout(&set, &torques, w).map_err(to_py)?;
        if w.omega && layout.omega.is_none() {
            return Err(arg_error(
                "seed",
                "'omega' is a direction of a toe-force law's force series only",
            ));
        }
        let n = given
            .first()
            .map_or(0, |(_, r)| r.first().map_or(0, |x| x.len()));
        let mut m = Mat::zeros(layout.total, n);
        let places = blocks(&layout);
        for (name, rows) in &given {
            let (first, count) = places
                .iter()
                .find(|(b, _)| b == name)
                .and_then(|(_, p)| *p)
                .ok_or_else(|| {
                    arg_error(
                        "seed",
                        format!("block {name:?} is not a direction of this run"),
                    )
                })?;
            if rows.len() != count || rows.iter().any(|r| r.len() != n) {
                return Err(arg_error(
                    "seed",
                    format!(
                        "block {name:?} must have shape ({count}, {n}), got ({}, {})",
                        rows.len(),
                        rows.first().map_or(0, |r| r.len())
                    ),
                ));
            }
            for (i, r) in rows.iter().enumerate() {
                for (j, v) in r.iter().enumerate() {
                    m[(first + i, j)] = *v;
                }
            }
        }
        let opts = replay_options(
            t0,
            t_end,
            dt,
            stabilization,
            project,
            constraint_tol,
            energy_tol,
        );
        let (q, qd) = one_start_state(q0, qd0, ("q0", "qd0"))?;
        let inner = &model.inner;
        let out = py
            .allow_threads(|| {
                seeded_core(
                    inner,
                    &set,
                    &q,
                    &qd,
                    &torques,
                    &opts,
                    w,
                    Some(&m),
                    false,
                    every_step,
                )
            })
            .map_err(to_py)?;
        let s = &out.run;
        let dx = row_major(&s.dx);
        finite_derivatives("q0", dx.iter().chain(s.dt_event.iter()))?;
        let d = PyDict::new(py);
        d.set_item("q", to_numpy(py, None, &[NQ], s.q.as_slice().to_vec())?)?;
        d.set_item("qd", to_numpy(py, None, &[NQ], s.qd.as_slice().to_vec())?)?;
        d.set_item("dx", to_numpy(py, None, &[2 * NQ, n], dx)?)?;
        d.set_item("dt_event", to_numpy(py, None, &[n], s.dt_event.clone())?)?;
        d.set_item("h", s.h)?;
        d.set_item("steps", s.steps)?;
        event_items(&d, &s.event)?;
        let lay = PyDict::new(py);
        for (name, place) in &places {
            if let Some((first, count)) = place {
                lay.set_item(*name, (*first, *count))?;
            }
        }
        d.set_item("layout", lay)?;
        if every_step {
            let k = out.steps.len();
            let rows = out.trajectory.rows;
            let (mut t, mut dts) = (Vec::with_capacity(k), Vec::with_capacity(k * n));
            let (mut dxs, mut dqdd, mut dmu) = (
                Vec::with_capacity(k * 2 * NQ * n),
                Vec::with_capacity(k * NQ * n),
                Vec::with_capacity(k * rows * n),
            );
            for st in &out.steps {
                t.push(st.t);
                dts.extend_from_slice(&st.dt);
                dxs.extend(row_major(&st.dx));
                dqdd.extend(row_major(&st.dqdd));
                dmu.extend(row_major(&st.dmu.rows(0, rows).into_owned()));
            }
            if let Some(i) = dxs
                .iter()
                .chain(dqdd.iter())
                .chain(dmu.iter())
                .position(|v| !v.is_finite())
            {
                return Err(arg_error(
                    "q0",
                    format!("the run's step derivatives are not finite (entry {i})"),
                ));
            }
            let e = PyDict::new(py);
            e.set_item("t", to_numpy(py, None, &[k], t)?)?;
            e.set_item("dt", to_numpy(py, None, &[k, n], dts)?)?;
            e.set_item("dx", to_numpy(py, None, &[k, 2 * NQ, n], dxs)?)?;
            e.set_item("dqdd", to_numpy(py, None, &[k, NQ, n], dqdd)?)?;
            e.set_item("dmu", to_numpy(py, None, &[k, rows, n], dmu)?)?;
            d.set_item("every_step", e)?;
        } else {
            d.set_item("every_step", py.None())?;
        }
        d.set_item("trajectory", trajectory_dict(py, out.trajectory)?)?;
        Ok(d.into_any().unbind())
    })
}
