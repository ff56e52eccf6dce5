//! Binding of the friction contact (`flexspine_core::friction`): a run with unilateral
//! Coulomb toes, the mode selection at one state and the frictional impact. A contact
//! problem without a unique answer raises `flexspine.ContactError` (a
//! `flexspine.SimulationError`) carrying `kind`, `t`, `toe`, `q`, `qd`, `modes` and
//! `candidates`.

use flexspine_core::constraints::ConstraintSet;
use flexspine_core::friction::{
    simulate_friction_limited as core_simulate, Contact, ContactError as CoreContactError,
    ContactState, FResult, FrictionError, FrictionTrajectory, Mode, Solver,
};
use flexspine_core::integrator::{SimOptions, Torques};
use flexspine_core::joint_limits::{StopEnd, NJ};
use flexspine_core::{VecQ, VecU, COORDINATE_NAMES, NQ, NTOE, NU, TOE_NAMES, V2};
use pyo3::create_exception;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rayon::prelude::*;

use crate::convert::to_numpy;
use crate::errors::{arg_error, guarded, to_py, SimulationError};
use crate::sensitivity_args::one_start_state;
use crate::{
    labelled, parse_constraints, parse_drive, parse_limits, parse_runs, parse_torques,
    saturation_into, states_into, toe_set, MotorSpec, PyModel,
};

create_exception!(
    _core,
    ContactError,
    SimulationError,
    "A contact problem without a unique consistent answer: no consistent contact mode (Painleve's \
     inconsistency), several (ambiguity), no consistent frictional impact, or chattering contacts. \
     Attributes: kind, t, toe, q, qd, modes, candidates."
);

/// The (x, y) of each vector, in one flat list.
fn flat(v: &[V2]) -> Vec<f64> {
    v.iter().flat_map(|p| [p.x, p.y]).collect()
}

fn modes_list(m: &[Mode; NTOE]) -> Vec<&'static str> {
    m.iter().map(|x| x.name()).collect()
}

fn contact_err(py: Python<'_>, c: &CoreContactError, label: &str) -> PyErr {
    let err = ContactError::new_err(if label.is_empty() {
        c.to_string()
    } else {
        format!("{label}: {c}")
    });
    let v = err.value(py);
    let set = || -> PyResult<()> {
        v.setattr("kind", c.kind.name())?;
        v.setattr("t", c.t)?;
        v.setattr("toe", c.toe.map(|k| TOE_NAMES[k]))?;
        v.setattr("q", to_numpy(py, None, &[NQ], c.q.as_slice().to_vec())?)?;
        v.setattr("qd", to_numpy(py, None, &[NQ], c.qd.as_slice().to_vec())?)?;
        v.setattr("modes", modes_list(&c.modes))?;
        let cands: Vec<Vec<&'static str>> = c.candidates.iter().map(modes_list).collect();
        v.setattr("candidates", cands)?;
        Ok(())
    };
    match set() {
        Ok(()) => err,
        Err(e) => e,
    }
}

fn fr_err(py: Python<'_>, e: FrictionError) -> PyErr {
    match e {
        FrictionError::Core(e) => to_py(e),
        FrictionError::Contact(c) => contact_err(py, &c, ""),
    }
}

fn parse_contact(toes: Vec<usize>, mu: f64) -> PyResult<Contact> {
    Contact::new(toe_set("toes", &toes)?, mu).map_err(to_py)
}

fn parse_modes(modes: Option<Vec<String>>, points: Option<Vec<f64>>) -> PyResult<ContactState> {
    let mut cs = ContactState::free();
    if let Some(m) = modes {
        if m.len() != NTOE {
            return Err(arg_error(
                "modes",
                format!("needs {NTOE} entries (FL, FR, BL, BR)"),
            ));
        }
        for (k, name) in m.iter().enumerate() {
            cs.modes[k] = match name.as_str() {
                "free" => Mode::Free,
                "stick" => Mode::Stick,
                "slip+" => Mode::SlipForward,
                "slip-" => Mode::SlipBackward,
                other => {
                    return Err(arg_error(
                        "modes",
                        format!(
                            "entry {k} is {other:?}; modes are 'free', 'stick', 'slip+', 'slip-'"
                        ),
                    ))
                }
            };
        }
    }
    if let Some(p) = points {
        if p.len() != NTOE || p.iter().any(|v| !v.is_finite()) {
            return Err(arg_error(
                "points",
                format!("needs {NTOE} finite ground points x [m]"),
            ));
        }
        cs.points.copy_from_slice(&p);
    }
    Ok(cs)
}

/// The torques of a friction run: a time table, or a toe-force `drive` spec.
fn friction_torques(
    torque_times: Option<&Bound<'_, PyAny>>,
    torque_values: Option<&Bound<'_, PyAny>>,
    drive: Option<&Bound<'_, PyAny>>,
) -> PyResult<Torques> {
    match drive {
        None => parse_torques(torque_times, torque_values),
        Some(d) => {
            if torque_times.is_some() || torque_values.is_some() {
                return Err(arg_error(
                    "drive",
                    "give a torque table or a drive, not both",
                ));
            }
            parse_drive(d)
        }
    }
}

/// The record of a friction run as a dict of arrays.
fn friction_dict<'py>(py: Python<'py>, mut tr: FrictionTrajectory) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let n = states_into(py, &d, &mut tr)?;
    let ext = std::mem::take(&mut tr.ext);
    d.set_item("forces", to_numpy(py, None, &[n, NTOE, 2], ext.forces)?)?;
    let modes: Vec<f64> = ext.modes.iter().map(|&c| f64::from(c)).collect();
    d.set_item("modes", to_numpy(py, None, &[n, NTOE], modes)?)?;
    let base = std::mem::take(&mut tr.multipliers);
    d.set_item("base", to_numpy(py, None, &[n, tr.rows], base)?)?;
    d.set_item("h", tr.h)?;
    if !ext.stop_torque.is_empty() {
        d.set_item(
            "stop_torque",
            to_numpy(py, None, &[n, NJ], ext.stop_torque)?,
        )?;
    }
    saturation_into(py, &d, n, &mut tr)?;
    let events = PyList::empty(py);
    for e in &ext.events {
        let ed = PyDict::new(py);
        ed.set_item("t", e.t)?;
        ed.set_item("kind", e.kind.name())?;
        ed.set_item("toe", e.toe.map(|k| TOE_NAMES[k]))?;
        ed.set_item("before", modes_list(&e.before))?;
        ed.set_item("after", modes_list(&e.after))?;
        ed.set_item("impact_loss", e.impact_loss)?;
        ed.set_item(
            "impulses",
            to_numpy(py, None, &[NTOE, 2], flat(&e.impulses))?,
        )?;
        ed.set_item("joint", e.joint.map(|j| COORDINATE_NAMES[j]))?;
        ed.set_item(
            "end",
            e.end
                .map(|end| if end == StopEnd::Lo { "lo" } else { "hi" }),
        )?;
        ed.set_item("rate_before", e.rate_before)?;
        ed.set_item("stop_impulse", e.stop_impulse)?;
        events.append(ed)?;
    }
    d.set_item("events", events)?;
    Ok(d)
}

/// The shared options of a friction run.
#[allow(clippy::too_many_arguments)]
fn friction_options(
    t0: f64,
    t_end: f64,
    dt: f64,
    stabilization: Option<f64>,
    record_every: usize,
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
        record_every,
        constraint_tolerance: constraint_tol,
        energy_tolerance: energy_tol,
        ..SimOptions::default()
    }
}

/// A run with friction contact (torques a time table, or a toe-force `drive` spec as
/// `Model.simulate_driven` takes it); a dict of arrays (`t`, `q`, `qd`, `qdd`, `u`, `forces`
/// (n, 4, 2), `modes` (n, 4) codes 0 free / 1 stick / 2 slip+ / 3 slip-, `base` (n, nb),
/// `events` (a list of dicts), `h`). With `stop_ranges` ((9, 2) \[rad\] of q\[3..12\]) the
/// ranges are stops (events `joint_stop`, `joint_release`; `stop_torque` (n, 9)); with
/// `motors` (as `Model.simulate` takes them) the torques are clipped to the envelopes
/// (`u_demand`, `saturated` (n, 8), `saturation_time` (8,)).
#[pyfunction]
#[pyo3(signature = (model, q0, qd0, constraints, toes, mu, torque_times=None, torque_values=None, t0=0.0, t_end=1.0, dt=1e-4, stabilization=None, record_every=1, project=true, constraint_tol=1e-6, energy_tol=1e-2, max_events=1000, drive=None, stop_ranges=None, motors=None))]
#[allow(clippy::too_many_arguments)]
pub fn simulate_friction<'py>(
    py: Python<'py>,
    model: &Bound<'py, PyModel>,
    q0: &Bound<'py, PyAny>,
    qd0: &Bound<'py, PyAny>,
    constraints: Option<&Bound<'py, PyAny>>,
    toes: Vec<usize>,
    mu: f64,
    torque_times: Option<&Bound<'py, PyAny>>,
    torque_values: Option<&Bound<'py, PyAny>>,
    t0: f64,
    t_end: f64,
    dt: f64,
    stabilization: Option<f64>,
    record_every: usize,
    project: bool,
    constraint_tol: f64,
    energy_tol: f64,
    max_events: usize,
    drive: Option<&Bound<'py, PyAny>>,
    stop_ranges: Option<Vec<Vec<f64>>>,
    motors: Option<Vec<MotorSpec>>,
) -> PyResult<Bound<'py, PyDict>> {
    guarded(|| {
        let set = parse_constraints(constraints)?;
        let torques = friction_torques(torque_times, torque_values, drive)?;
        let contact = parse_contact(toes, mu)?;
        let limits = parse_limits(stop_ranges, None, motors)?;
        let (q0, qd0) = one_start_state(q0, qd0, ("q0", "qd0"))?;
        let opts = friction_options(
            t0,
            t_end,
            dt,
            stabilization,
            record_every,
            project,
            constraint_tol,
            energy_tol,
        );
        let m = &model.get().inner;
        let tr = py
            .allow_threads(|| {
                core_simulate(
                    m, &set, &contact, &q0, &qd0, &torques, &opts, max_events, &limits,
                )
            })
            .map_err(|e| fr_err(py, e))?;
        friction_dict(py, tr)
    })
}

/// Independent friction runs in parallel (rayon), each a tuple (q0, qd0, constraints,
/// torque_times, torque_values, t0, t_end); the contact, step, options and limits are
/// shared. Each run is the one `simulate_friction` gives (the same bits); a failed run
/// raises its error, named `runs[i]`, the first in the order of `runs`.
#[pyfunction]
#[pyo3(signature = (model, runs, toes, mu, dt=1e-4, stabilization=None, record_every=1, project=true, constraint_tol=1e-6, energy_tol=1e-2, max_events=1000, stop_ranges=None, motors=None))]
#[allow(clippy::too_many_arguments)]
pub fn simulate_friction_many<'py>(
    py: Python<'py>,
    model: &Bound<'py, PyModel>,
    runs: &Bound<'py, PyAny>,
    toes: Vec<usize>,
    mu: f64,
    dt: f64,
    stabilization: Option<f64>,
    record_every: usize,
    project: bool,
    constraint_tol: f64,
    energy_tol: f64,
    max_events: usize,
    stop_ranges: Option<Vec<Vec<f64>>>,
    motors: Option<Vec<MotorSpec>>,
) -> PyResult<Bound<'py, PyList>> {
    guarded(|| {
        let contact = parse_contact(toes, mu)?;
        let limits = parse_limits(stop_ranges, None, motors)?;
        let parsed = parse_runs(
            py,
            runs,
            |q0, qd0| one_start_state(q0, qd0, ("q0", "qd0")),
            |(q0, qd0), set, torques, t0, t_end| {
                Ok(FrictionRun {
                    set,
                    q0,
                    qd0,
                    torques,
                    opts: friction_options(
                        t0,
                        t_end,
                        dt,
                        stabilization,
                        record_every,
                        project,
                        constraint_tol,
                        energy_tol,
                    ),
                })
            },
        )?;
        let m = &model.get().inner;
        let results: Vec<FResult<FrictionTrajectory>> = py.allow_threads(|| {
            parsed
                .par_iter()
                .map(|r| {
                    core_simulate(
                        m, &r.set, &contact, &r.q0, &r.qd0, &r.torques, &r.opts, max_events,
                        &limits,
                    )
                })
                .collect()
        });
        let list = PyList::empty(py);
        for (i, r) in results.into_iter().enumerate() {
            let label = format!("runs[{i}]");
            let tr = r.map_err(|e| match e {
                FrictionError::Core(e) => labelled(py, e, &label),
                FrictionError::Contact(c) => contact_err(py, &c, &label),
            })?;
            list.append(friction_dict(py, tr)?)?;
        }
        Ok(list)
    })
}

/// One run of `simulate_friction_many`, parsed.
struct FrictionRun {
    set: ConstraintSet,
    q0: VecQ,
    qd0: VecQ,
    torques: Torques,
    opts: SimOptions,
}

/// A contact problem at one state, parsed ([`at_state`]).
struct AtState {
    set: ConstraintSet,
    contact: Contact,
    cs: ContactState,
    q: VecQ,
    qd: VecQ,
    /// The joint torques (zero when none were given).
    u: VecU,
}

/// The arguments of a contact problem at one state, in order: the rows held, the contact,
/// the current modes and stick points, `q` and `qd` (12 finite entries each, read as a
/// start state is: [`one_start_state`]), the joint torques `u` if given (8 finite entries).
#[allow(clippy::too_many_arguments)]
fn at_state(
    constraints: Option<&Bound<'_, PyAny>>,
    toes: Vec<usize>,
    mu: f64,
    modes: Option<Vec<String>>,
    points: Option<Vec<f64>>,
    q: &Bound<'_, PyAny>,
    qd: &Bound<'_, PyAny>,
    u: Option<Vec<f64>>,
) -> PyResult<AtState> {
    let set = parse_constraints(constraints)?;
    let contact = parse_contact(toes, mu)?;
    let cs = parse_modes(modes, points)?;
    let (q, qd) = one_start_state(q, qd, ("q", "qd"))?;
    let u = match u {
        Some(u) if u.len() != NU || u.iter().any(|v| !v.is_finite()) => {
            return Err(arg_error("u", format!("needs {NU} finite joint torques")));
        }
        Some(u) => VecU::from_column_slice(&u),
        None => VecU::zeros(),
    };
    Ok(AtState {
        set,
        contact,
        cs,
        q,
        qd,
        u,
    })
}

/// The contact modes at one state: `(modes, forces (4, 2), qdd (12,))` chosen by the
/// complementarity conditions, from the current `modes` and stick `points`.
#[pyfunction]
#[pyo3(signature = (model, q, qd, u, constraints, toes, mu, modes=None, points=None, t=0.0, y_tol=1e-6))]
#[allow(clippy::too_many_arguments)]
pub fn contact_modes<'py>(
    py: Python<'py>,
    model: &Bound<'py, PyModel>,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
    u: Vec<f64>,
    constraints: Option<&Bound<'py, PyAny>>,
    toes: Vec<usize>,
    mu: f64,
    modes: Option<Vec<String>>,
    points: Option<Vec<f64>>,
    t: f64,
    y_tol: f64,
) -> PyResult<PyObject> {
    guarded(|| {
        let a = at_state(constraints, toes, mu, modes, points, q, qd, Some(u))?;
        let m = &model.get().inner;
        let mut solver = Solver::new(m, &a.set, &a.contact, 0.0).map_err(to_py)?;
        let (cs, ev) = solver
            .select(t, &a.q, &a.qd, &a.u, &a.cs, None, y_tol)
            .map_err(|e| fr_err(py, e))?;
        let out = (
            modes_list(&cs.modes),
            to_numpy(py, None, &[NTOE, 2], flat(&ev.force))?,
            to_numpy(py, None, &[NQ], ev.qdd.as_slice().to_vec())?,
        );
        Ok(out.into_pyobject(py)?.into_any().unbind())
    })
}

/// The frictional plastic impact at one state: `(qd+, modes of the impact, impulses (4, 2),
/// kinetic energy lost)`.
#[pyfunction]
#[pyo3(signature = (model, q, qd, constraints, toes, mu, modes=None, t=0.0, y_tol=1e-6))]
#[allow(clippy::too_many_arguments)]
pub fn friction_impact<'py>(
    py: Python<'py>,
    model: &Bound<'py, PyModel>,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
    constraints: Option<&Bound<'py, PyAny>>,
    toes: Vec<usize>,
    mu: f64,
    modes: Option<Vec<String>>,
    t: f64,
    y_tol: f64,
) -> PyResult<PyObject> {
    guarded(|| {
        let a = at_state(constraints, toes, mu, modes, None, q, qd, None)?;
        let m = &model.get().inner;
        let mut solver = Solver::new(m, &a.set, &a.contact, 0.0).map_err(to_py)?;
        let (qd_plus, cs, imp, loss) = solver
            .impact(t, &a.q, &a.qd, &a.cs, y_tol)
            .map_err(|e| fr_err(py, e))?;
        let out = (
            to_numpy(py, None, &[NQ], qd_plus.as_slice().to_vec())?,
            modes_list(&cs.modes),
            to_numpy(py, None, &[NTOE, 2], flat(&imp))?,
            loss,
        );
        Ok(out.into_pyobject(py)?.into_any().unbind())
    })
}
