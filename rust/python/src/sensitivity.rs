//! `flexspine._core.simulate_sensitivities`: argument parsing and the arrays of the run
//! sensitivities; the derivatives are the core's (`flexspine_core::sensitivity`).

use flexspine_core::integrator::{SimOptions, Torques, Trajectory};
use flexspine_core::inverse_dynamics_derivatives::NPARAM;
use flexspine_core::sensitivity::{
    impact_derivatives as impact_derivatives_core, simulate_with_sensitivities, ImpactDerivatives,
    RunSensitivities, Wrt,
};
use flexspine_core::takeoff_derivatives;
use flexspine_core::{VecQ, NQ, NTOE, NU};
use numpy::PyArrayDyn;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rayon::prelude::*;

use crate::convert::{common_batch, to_numpy, StateArg};
use crate::errors::{arg_error, guarded, to_py};
use crate::sensitivity_args::{
    add_direction, finite_derivatives, replay_options, row_major, start_states,
};
use crate::{
    event_items, labelled, parse_constraints, parse_drive, parse_event_toes, parse_torques, row,
    trajectory_dict, PyModel,
};

/// The number of entries of a direction of shape `tail`.
fn n_of(tail: &[usize]) -> usize {
    tail.iter().product()
}

/// The columns `from..from + n` of the row-major `rows x p` matrix `m`, row-major.
fn block(m: &[f64], rows: usize, p: usize, from: usize, n: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(rows * n);
    for i in 0..rows {
        out.extend_from_slice(&m[i * p + from..i * p + from + n]);
    }
    out
}

/// The exact derivatives of the final state of one simulated phase (see
/// `flexspine.Robot.simulate_sensitivities`): a dict of arrays, or a list of them for a
/// stack of start states (the runs in parallel). `drive` (a drive spec of
/// `Model.simulate_driven`: per-stage torques or a toe-force law) replaces the torque
/// table; with `trajectory`, each record is a pair `(record, run)`, `run` the dict of
/// `Model.simulate` of the same run recorded at every step.
#[pyfunction]
#[pyo3(signature = (model, q0, qd0, constraints=None, torque_times=None, torque_values=None, t0=0.0, t_end=1.0, dt=1e-4, stabilization=None, touchdown=false, liftoff=false, event_toes=None, project=true, constraint_tol=1e-6, energy_tol=1e-2, wrt=None, impact=false, drive=None, trajectory=false))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn simulate_sensitivities<'py>(
    py: Python<'py>,
    model: PyRef<'py, PyModel>,
    q0: &Bound<'py, PyAny>,
    qd0: &Bound<'py, PyAny>,
    constraints: Option<&Bound<'py, PyAny>>,
    torque_times: Option<&Bound<'py, PyAny>>,
    torque_values: Option<&Bound<'py, PyAny>>,
    t0: f64,
    t_end: f64,
    dt: f64,
    stabilization: Option<f64>,
    touchdown: bool,
    liftoff: bool,
    event_toes: Option<Vec<usize>>,
    project: bool,
    constraint_tol: f64,
    energy_tol: f64,
    wrt: Option<Vec<String>>,
    impact: bool,
    drive: Option<&Bound<'py, PyAny>>,
    trajectory: bool,
) -> PyResult<PyObject> {
    guarded(|| {
        let set = parse_constraints(constraints)?;
        let torques = match drive {
            Some(d) if !d.is_none() => {
                if torque_times.is_some() || torque_values.is_some() {
                    return Err(arg_error(
                        "torques",
                        "give a torque table or a drive, not both",
                    ));
                }
                parse_drive(d)?
            }
            _ => parse_torques(torque_times, torque_values)?,
        };
        let toes = parse_event_toes(event_toes)?;
        let mut w = Wrt::default();
        for name in wrt.unwrap_or_else(|| {
            vec![
                "x0".into(),
                "torques".into(),
                "params".into(),
                "points".into(),
                "targets".into(),
                "law".into(),
                "t_end".into(),
            ]
        }) {
            add_direction(&mut w, &name, "wrt", "direction", true)?;
        }
        let opts = SimOptions {
            touchdown,
            liftoff,
            event_toes: toes,
            ..replay_options(
                t0,
                t_end,
                dt,
                stabilization,
                project,
                constraint_tol,
                energy_tol,
            )
        };
        let (qa, va, batch) = start_states(q0, qd0)?;
        let (qs, vs) = (qa.slice()?, va.slice()?);
        let m = &model.inner;
        type Run = flexspine_core::Result<(RunSensitivities, Trajectory)>;
        let runs: Vec<Run> = py.allow_threads(|| {
            (0..batch.unwrap_or(1))
                .into_par_iter()
                .map(|i| {
                    simulate_with_sensitivities(
                        m,
                        &set,
                        &row(qs, i),
                        &row(vs, i),
                        &torques,
                        &opts,
                        w,
                        impact,
                    )
                })
                .collect()
        });
        let one = |(s, tr): (RunSensitivities, Trajectory)| -> PyResult<PyObject> {
            let rec = record(py, s, "q0", &torques)?;
            Ok(if trajectory {
                (rec, trajectory_dict(py, tr)?)
                    .into_pyobject(py)?
                    .into_any()
                    .unbind()
            } else {
                rec.into_any().unbind()
            })
        };
        if batch.is_none() {
            let s = runs.into_iter().next().expect("one run").map_err(to_py)?;
            return one(s);
        }
        let list = PyList::empty(py);
        for (i, r) in runs.into_iter().enumerate() {
            let what = format!("initial state {i}");
            let s = r.map_err(|e| labelled(py, e, &what))?;
            list.append(
                one(s).map_err(|e| PyValueError::new_err(format!("{what}: {}", e.value(py))))?,
            )?;
        }
        Ok(list.into_any().unbind())
    })
}

/// The dict of one run's sensitivities.
fn record<'py>(
    py: Python<'py>,
    s: RunSensitivities,
    name: &str,
    torques: &Torques,
) -> PyResult<Bound<'py, PyDict>> {
    let p = s.columns.total;
    // row-major copies of the 24 x P Jacobians
    let dx = row_major(&s.dx);
    let extra: Vec<f64> = s
        .impact
        .iter()
        .flat_map(|im| {
            im.impulses_d
                .iter()
                .copied()
                .chain(im.impulses.iter().copied())
        })
        .chain(s.landing.iter().flat_map(|(_, d)| d.iter().copied()))
        .collect();
    finite_derivatives(name, dx.iter().chain(s.dt_event.iter()).chain(extra.iter()))?;
    let d = PyDict::new(py);
    d.set_item("q", to_numpy(py, None, &[NQ], s.q.as_slice().to_vec())?)?;
    d.set_item("qd", to_numpy(py, None, &[NQ], s.qd.as_slice().to_vec())?)?;
    event_items(&d, &s.event)?;
    d.set_item("h", s.h)?;
    d.set_item("steps", s.steps)?;
    let c = s.columns;
    let mut blocks: Vec<(&str, usize, Vec<usize>)> = vec![];
    if let Some(o) = c.x0 {
        blocks.push(("x0", o, vec![2 * NQ]));
    }
    if let Some((o, n)) = c.torques {
        blocks.push(("torques", o, vec![n / NU, NU]));
    }
    if let Some(o) = c.params {
        blocks.push(("params", o, vec![NPARAM]));
    }
    if let Some((o, n)) = c.points {
        blocks.push(("points", o, vec![n / 2, 2]));
    }
    if let Some((o, n)) = c.targets {
        blocks.push(("targets", o, vec![n]));
    }
    if let (Some((o, _)), Torques::ToeForce(law)) = (c.law, torques) {
        // the law's numbers: force series (sine, cosine: harmonics x (x, y)), r0, v0, gains
        let f = &law.reference().force;
        let (hs, hc) = (f.sin().len(), f.cos().len());
        blocks.push(("law_sin", o, vec![hs, 2]));
        blocks.push(("law_cos", o + 2 * hs, vec![hc, 2]));
        blocks.push(("law_r0", o + 2 * (hs + hc), vec![2]));
        blocks.push(("law_v0", o + 2 * (hs + hc) + 2, vec![2]));
        blocks.push(("law_gains", o + 2 * (hs + hc) + 4, vec![2]));
    }
    if let Some(o) = c.t_end {
        blocks.push(("t_end", o, vec![]));
    }
    if let Some(o) = c.omega {
        blocks.push(("omega", o, vec![]));
    }
    let jac = PyDict::new(py);
    let dte = PyDict::new(py);
    let imp_d = PyDict::new(py);
    let minus = PyDict::new(py);
    let landing = PyDict::new(py);
    for (name, o, tail) in &blocks {
        if let Some((_, dl)) = &s.landing {
            let mut shape = vec![2];
            shape.extend(tail);
            landing.set_item(
                *name,
                to_numpy(py, None, &shape, block(dl, 2, p, *o, n_of(tail)))?,
            )?;
        }
        let n: usize = tail.iter().product();
        let mut shape = vec![2 * NQ];
        shape.extend(tail);
        jac.set_item(
            *name,
            to_numpy(py, None, &shape, block(&dx, 2 * NQ, p, *o, n))?,
        )?;
        dte.set_item(
            *name,
            to_numpy(py, None, tail, s.dt_event[*o..*o + n].to_vec())?,
        )?;
        if let Some(im) = &s.impact {
            let mr = im.impulses.len();
            let mut shape = vec![mr];
            shape.extend(tail);
            imp_d.set_item(
                *name,
                to_numpy(py, None, &shape, block(&im.impulses_d, mr, p, *o, n))?,
            )?;
            let mut shape = vec![2 * NQ];
            shape.extend(tail);
            minus.set_item(
                *name,
                to_numpy(
                    py,
                    None,
                    &shape,
                    block(&row_major(&im.dx_minus), 2 * NQ, p, *o, n),
                )?,
            )?;
        }
    }
    d.set_item("dx", jac)?;
    d.set_item("dt_event", dte)?;
    match &s.landing {
        Some((point, _)) => {
            d.set_item(
                "landing_point",
                to_numpy(py, None, &[2], vec![point.x, point.y])?,
            )?;
            d.set_item("dlanding", landing)?;
        }
        None => {
            d.set_item("landing_point", py.None())?;
            d.set_item("dlanding", py.None())?;
        }
    }
    if let Some(im) = s.impact {
        let imp = PyDict::new(py);
        imp.set_item(
            "qd_minus",
            to_numpy(py, None, &[NQ], im.qd_minus.as_slice().to_vec())?,
        )?;
        imp.set_item(
            "impulses",
            to_numpy(py, None, &[im.impulses.len()], im.impulses)?,
        )?;
        imp.set_item("dimpulses", imp_d)?;
        imp.set_item("dx_minus", minus)?;
        d.set_item("impact", imp)?;
    } else {
        d.set_item("impact", py.None())?;
    }
    Ok(d)
}

/// `(dqd+/dq, dqd+/dqd-, dimpulses/dq, dimpulses/dqd-)` of the plastic impact of
/// `Model.impact` (see `flexspine.Robot.impact_derivatives`), for one state or a stack.
#[pyfunction]
#[pyo3(signature = (model, q, qd, constraints, t=0.0, tolerance=1e-6))]
#[allow(clippy::type_complexity)]
pub(crate) fn impact_derivatives<'py>(
    py: Python<'py>,
    model: PyRef<'py, PyModel>,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
    constraints: &Bound<'py, PyAny>,
    t: f64,
    tolerance: f64,
) -> PyResult<(
    Bound<'py, PyArrayDyn<f64>>,
    Bound<'py, PyArrayDyn<f64>>,
    Bound<'py, PyArrayDyn<f64>>,
    Bound<'py, PyArrayDyn<f64>>,
)> {
    guarded(|| {
        let set = parse_constraints(Some(constraints))?;
        if !t.is_finite() {
            return Err(arg_error("t", "must be finite"));
        }
        if !(tolerance > 0.0) {
            return Err(arg_error(
                "tolerance",
                format!("must be > 0 (inf turns the check off), got {tolerance}"),
            ));
        }
        let (qa, va) = (
            StateArg::new("q", q, &[NQ])?,
            StateArg::new("qd", qd, &[NQ])?,
        );
        let batch = common_batch(&[&qa, &va])?;
        let (qs, vs) = (qa.slice()?, va.slice()?);
        let m = &model.inner;
        let nr = set.n_rows();
        let n = batch.unwrap_or(1);
        let runs: Vec<flexspine_core::Result<ImpactDerivatives>> = py.allow_threads(|| {
            (0..n)
                .into_par_iter()
                .map(|i| {
                    set.check_state(m, t, &row(qs, i), None, tolerance, ("q", "qd"))?;
                    impact_derivatives_core(m, &set, t, &row(qs, i), &row(vs, i))
                })
                .collect()
        });
        let mut outs: [Vec<f64>; 4] = Default::default();
        for (i, r) in runs.into_iter().enumerate() {
            let d = r.map_err(|e| match batch {
                Some(_) => labelled(py, e, &format!("state {i}")),
                None => to_py(e),
            })?;
            let blocks = [
                (&d.qd_dq, NQ),
                (&d.qd_dqd, NQ),
                (&d.impulses_dq, nr),
                (&d.impulses_dqd, nr),
            ];
            for (k, (mat, rows)) in blocks.iter().enumerate() {
                for a in 0..*rows {
                    for b in 0..NQ {
                        outs[k].push(mat[(a, b)]);
                    }
                }
            }
        }
        if let Some(k) = outs.iter().flatten().position(|v| !v.is_finite()) {
            return Err(arg_error(
                "q",
                format!("the impact's derivatives are not finite (entry {k})"),
            ));
        }
        let [a, b, c, e] = outs;
        Ok((
            to_numpy(py, batch, &[NQ, NQ], a)?,
            to_numpy(py, batch, &[NQ, NQ], b)?,
            to_numpy(py, batch, &[nr, NQ], c)?,
            to_numpy(py, batch, &[nr, NQ], e)?,
        ))
    })
}

/// One state of shape (12,) from `q`, `qd`, or an error naming them.
fn one_state(q: &Bound<'_, PyAny>, qd: &Bound<'_, PyAny>) -> PyResult<(VecQ, VecQ)> {
    let (qa, va) = (
        StateArg::new("q", q, &[NQ])?,
        StateArg::new("qd", qd, &[NQ])?,
    );
    if qa.batch.is_some() || va.batch.is_some() {
        return Err(arg_error("q/qd", "one state of shape (12,)"));
    }
    Ok((row(qa.slice()?, 0), row(va.slice()?, 0)))
}

/// The lift-off lock at `(q, qd)` (joints 3..11 locked, a plastic impact) and its
/// derivatives: `(qd_after (12,), v_G (2,), theta_LA, d (3, 24), d theta_LA/d T_FL)`,
/// `d` the rows `(v_Gx, v_Gy, theta_LA)` over the columns `(q, qd)` before the lock.
#[pyfunction]
#[pyo3(signature = (model, q, qd, flight_time))]
#[allow(clippy::type_complexity)]
pub(crate) fn liftoff_derivatives<'py>(
    py: Python<'py>,
    model: PyRef<'py, PyModel>,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
    flight_time: f64,
) -> PyResult<(
    Bound<'py, PyArrayDyn<f64>>,
    Bound<'py, PyArrayDyn<f64>>,
    f64,
    Bound<'py, PyArrayDyn<f64>>,
    f64,
)> {
    guarded(|| {
        let (q, qd) = one_state(q, qd)?;
        let d = takeoff_derivatives::liftoff_derivatives(&model.inner, &q, &qd, flight_time)
            .map_err(to_py)?;
        let rows: Vec<f64> = (0..3)
            .flat_map(|r| (0..2 * NQ).map(move |k| (r, k)))
            .map(|(r, k)| d.d[(r, k)])
            .collect();
        Ok((
            to_numpy(py, None, &[NQ], d.qd_after.as_slice().to_vec())?,
            to_numpy(py, None, &[2], vec![d.v_g.x, d.v_g.y])?,
            d.theta_la,
            to_numpy(py, None, &[3, 2 * NQ], rows)?,
            d.d_flight_time,
        ))
    })
}

/// `d(J_i qd)/dq` of the toe velocities at one state: (4, 2, 12).
#[pyfunction]
#[pyo3(signature = (model, q, qd))]
pub(crate) fn toe_velocity_derivative<'py>(
    py: Python<'py>,
    model: PyRef<'py, PyModel>,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    guarded(|| {
        let (q, qd) = one_state(q, qd)?;
        let d = takeoff_derivatives::toe_velocity_derivative(&model.inner, &q, &qd);
        let flat: Vec<f64> = d.iter().flatten().flatten().copied().collect();
        if flat.iter().any(|v| !v.is_finite()) {
            return Err(arg_error(
                "q",
                "the toe velocities' derivative is not finite at this state",
            ));
        }
        to_numpy(py, None, &[NTOE, 2, NQ], flat)
    })
}

/// `(J_G, d v_G/dq)` of the whole-robot CoM at one state: (2, 12) each.
#[pyfunction]
#[pyo3(signature = (model, q, qd))]
#[allow(clippy::type_complexity)]
pub(crate) fn com_derivatives<'py>(
    py: Python<'py>,
    model: PyRef<'py, PyModel>,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
) -> PyResult<(Bound<'py, PyArrayDyn<f64>>, Bound<'py, PyArrayDyn<f64>>)> {
    guarded(|| {
        let (q, qd) = one_state(q, qd)?;
        let (j, dv) = takeoff_derivatives::com_derivatives(&model.inner, &q, &qd);
        let flat = |m: &nalgebra::SMatrix<f64, 2, NQ>| -> Vec<f64> {
            (0..2)
                .flat_map(|a| (0..NQ).map(move |k| m[(a, k)]))
                .collect()
        };
        let (a, b) = (flat(&j), flat(&dv));
        if a.iter().chain(b.iter()).any(|v| !v.is_finite()) {
            return Err(arg_error(
                "q",
                "the CoM derivatives are not finite at this state",
            ));
        }
        Ok((
            to_numpy(py, None, &[2, NQ], a)?,
            to_numpy(py, None, &[2, NQ], b)?,
        ))
    })
}
