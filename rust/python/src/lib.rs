//! `flexspine._core`: the pyo3 binding of `flexspine-core`.
//!
//! This layer only converts types (numpy <-> core, in `convert.rs`) and errors (in
//! `errors.rs`); all dynamics live in the pyo3-free core. Every state method accepts
//! one state or a stack with a leading N axis; stacks are evaluated with the GIL
//! released, spread over all cores.
//!
//! What crosses the boundary is checked: every output array is checked to be finite
//! (one pass over it; an error names the state), every allocation that can fail
//! raises `MemoryError`, and every method body runs under `catch_unwind`, so that a
//! panic (a bug) reaches Python as a `RuntimeError`, never as `PanicException`.

mod convert;
mod derivatives;
mod drive_dynamics;
mod errors;
mod friction;
mod pool;
mod seeded;
mod sensitivity;
mod sensitivity_args;

use flexspine_core::applied_forces::AppliedToeForces;
use flexspine_core::batch::{self, try_for_each_row};
use flexspine_core::constraints::{Constraint, ConstraintSet, HermiteTable, JointPath};
use flexspine_core::energy::{energy_terms, momentum};
use flexspine_core::error::try_vec;
use flexspine_core::force_control::{
    ComReference, ForceSeries, JointServo, Stance, SwingLaw, ToeForceLaw,
};
use flexspine_core::forward_dynamics::{constrained_into, generalized_torque, impact, Workspace};
use flexspine_core::integrator::{
    simulate, simulate_limited, Event, EventKind, SimOptions, Torques, Trajectory,
};
use flexspine_core::joint_limits::{Motor, SimLimits, StopEnd, NJ};
use flexspine_core::COORDINATE_NAMES;
use flexspine_core::{Kinematics, Model, RobotParams, VecQ, VecU, NB, NQ, NTOE, NU, TOE_NAMES, V2};
use numpy::{PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};

use convert::{common_batch, to_numpy, StateArg};
use errors::{
    arg_error, guarded, memory_error, to_py, to_py_rows, ConstraintError, SimulationError,
};

type Out<'py> = PyResult<Bound<'py, PyArrayDyn<f64>>>;
/// Two arrays (e.g. qdd and the multipliers).
type Out2<'py> = PyResult<(Bound<'py, PyArrayDyn<f64>>, Bound<'py, PyArrayDyn<f64>>)>;
/// Three arrays (e.g. M, C, G).
type Out3<'py> = PyResult<(
    Bound<'py, PyArrayDyn<f64>>,
    Bound<'py, PyArrayDyn<f64>>,
    Bound<'py, PyArrayDyn<f64>>,
)>;

/// A zeroed output buffer, or `MemoryError` (instead of the process abort of a failed
/// `vec!` allocation) when it cannot be had.
fn zeros(len: usize) -> PyResult<Vec<f64>> {
    let mut v: Vec<f64> = try_vec(len, "output").map_err(|_| memory_error(len))?;
    v.resize(len, 0.0);
    Ok(v)
}

/// Evaluate `f(i, out_row)` for every state of the common batch of `args`, with the GIL
/// released (in parallel for stacks), into an array of shape `(N,)? + out_tail`.
fn run<'py, F>(py: Python<'py>, args: &[&StateArg<'py>], out_tail: &[usize], f: F) -> Out<'py>
where
    F: Fn(usize, &mut [f64]) + Sync + Send,
{
    let batch = common_batch(args)?;
    let n = batch.unwrap_or(1);
    let width: usize = out_tail.iter().product();
    let mut out = zeros(n * width)?;
    // each row checked for finiteness as it is written
    let each = |out: &mut [f64]| {
        try_for_each_row(
            "the result",
            out,
            width,
            || (),
            |_, i, row| {
                f(i, row);
                Ok(())
            },
        )
    };
    match batch {
        None => each(&mut out),
        Some(_) => py.allow_threads(|| each(&mut out)),
    }
    .map_err(|e| to_py_rows(py, e, batch))?;
    to_numpy(py, batch, out_tail, out)
}

/// Fill `out` (a caller's float64 array of shape `(N,)? + tail`, C-contiguous,
/// writeable, not sharing memory with an input) or a new array with `f`, with the GIL
/// released; returns the array written. `f` must write every element (a new array is
/// not initialised) and check what it writes for finiteness, as the core's batched
/// functions do (`flexspine_core::batch`).
fn into_out<'py, F>(
    py: Python<'py>,
    out: Option<&Bound<'py, PyAny>>,
    name: &str,
    batch: Option<usize>,
    tail: &[usize],
    f: F,
) -> Out<'py>
where
    F: FnOnce(&mut [f64]) -> flexspine_core::Result<()> + Send,
{
    let Some(o) = out else {
        return filled(py, batch, tail, f);
    };
    let arr = out_array(o, name, batch, tail)?;
    {
        let mut rw = writable(&arr, name)?;
        let sl = rw
            .as_slice_mut()
            .map_err(|_| arg_error(name, "must be C-contiguous"))?;
        py.allow_threads(|| f(sl))
            .map_err(|e| to_py_rows(py, e, batch))?;
    }
    Ok(arr)
}

/// A caller's output array checked for dtype, shape `(N,)? + tail` and C order.
fn out_array<'py>(
    o: &Bound<'py, PyAny>,
    name: &str,
    batch: Option<usize>,
    tail: &[usize],
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let arr = o
        .downcast::<PyArrayDyn<f64>>()
        .map_err(|_| arg_error(name, "must be a float64 numpy array"))?
        .clone();
    let mut expected: Vec<usize> = batch.into_iter().collect();
    expected.extend_from_slice(tail);
    if arr.shape() != expected.as_slice() {
        return Err(arg_error(
            name,
            format!("expected shape {:?}, got {:?}", expected, arr.shape()),
        ));
    }
    if !arr.is_c_contiguous() {
        return Err(arg_error(name, "must be C-contiguous"));
    }
    Ok(arr)
}

/// Exclusive access to an output array (fails if it is read-only or shares memory with
/// an argument already borrowed).
fn writable<'py>(
    arr: &Bound<'py, PyArrayDyn<f64>>,
    name: &str,
) -> PyResult<numpy::PyReadwriteArrayDyn<'py, f64>> {
    arr.try_readwrite().map_err(|_| {
        arg_error(
            name,
            "must be writeable and must not share memory with an input or another output",
        )
    })
}

/// Values per state of the `motion_samples` kinematics: trunk CoM (2), its velocity (2),
/// toe positions (8) and velocities (8), energy terms (4).
const MOTION_SAMPLES: usize = 24;

/// Outputs of at least this many bytes live in recycled buffers ([`pool`]).
const NUMPY_OUTPUT_BYTES: usize = 1 << 20;

/// Allocate `(N,)? + tail` outputs, fill them with `f` (which writes every element and
/// checks it for finiteness) with the GIL released.
fn filled<'py, F>(py: Python<'py>, batch: Option<usize>, tail: &[usize], f: F) -> Out<'py>
where
    F: FnOnce(&mut [f64]) -> flexspine_core::Result<()> + Send,
{
    let width: usize = tail.iter().product();
    let len = batch.unwrap_or(1) * width;
    if len * 8 >= NUMPY_OUTPUT_BYTES {
        let mut buf = pool::take(len)?;
        py.allow_threads(|| f(&mut buf))
            .map_err(|e| to_py_rows(py, e, batch))?;
        return pool::into_numpy(py, batch, tail, buf);
    }
    let mut out = zeros(len)?;
    py.allow_threads(|| f(&mut out))
        .map_err(|e| to_py_rows(py, e, batch))?;
    to_numpy(py, batch, tail, out)
}

#[inline]
fn row(x: &[f64], i: usize) -> VecQ {
    VecQ::from_column_slice(&x[i * NQ..(i + 1) * NQ])
}

fn parse_constraints(obj: Option<&Bound<'_, PyAny>>) -> PyResult<ConstraintSet> {
    let Some(obj) = obj else {
        return Ok(ConstraintSet::empty());
    };
    let list: Vec<Bound<'_, PyAny>> = obj
        .extract()
        .map_err(|_| arg_error("constraints", "expected a sequence of constraint specs"))?;
    let mut items = Vec::with_capacity(list.len());
    for (k, item) in list.iter().enumerate() {
        let tup = item.downcast::<PyTuple>().map_err(|_| {
            arg_error("constraints", format!("item {k} is not a constraint spec tuple; build constraints with flexspine.ToeContact / JointLock / JointTrajectory"))
        })?;
        let bad = |what: &str| arg_error("constraints", format!("item {k}: {what}"));
        let kind: String = tup
            .get_item(0)?
            .extract()
            .map_err(|_| bad("first entry must be the kind"))?;
        let c = match (kind.as_str(), tup.len()) {
            ("toe", 4) => Constraint::Toe {
                toe: tup
                    .get_item(1)?
                    .extract()
                    .map_err(|_| bad("toe index must be an int"))?,
                point: V2::new(tup.get_item(2)?.extract()?, tup.get_item(3)?.extract()?),
            },
            ("lock", 3) => Constraint::Lock {
                dof: tup
                    .get_item(1)?
                    .extract()
                    .map_err(|_| bad("coordinate index must be an int"))?,
                angle: tup.get_item(2)?.extract()?,
            },
            ("harmonic", 6) => Constraint::Path {
                dof: tup
                    .get_item(1)?
                    .extract()
                    .map_err(|_| bad("coordinate index must be an int"))?,
                path: JointPath::Harmonic {
                    offset: tup.get_item(2)?.extract()?,
                    amplitude: tup.get_item(3)?.extract()?,
                    omega: tup.get_item(4)?.extract()?,
                    phase: tup.get_item(5)?.extract()?,
                },
            },
            ("table", 5) => {
                let t = convert::f64_vec(&tup.get_item(2)?)
                    .map_err(|_| bad("t must be a 1-D float64 array"))??;
                let y = convert::f64_vec(&tup.get_item(3)?)
                    .map_err(|_| bad("angle must be a 1-D float64 array"))??;
                let yd = convert::f64_vec(&tup.get_item(4)?)
                    .map_err(|_| bad("rate must be a 1-D float64 array"))??;
                Constraint::Path {
                    dof: tup
                        .get_item(1)?
                        .extract()
                        .map_err(|_| bad("coordinate index must be an int"))?,
                    path: JointPath::Table(HermiteTable::new(t, y, yd).map_err(to_py)?),
                }
            }
            _ => {
                return Err(bad(&format!(
                    "unknown constraint spec ({kind:?} with {} entries)",
                    tup.len()
                )))
            }
        };
        items.push(c);
    }
    ConstraintSet::new(items).map_err(to_py)
}

fn parse_torques(
    times: Option<&Bound<'_, PyAny>>,
    values: Option<&Bound<'_, PyAny>>,
) -> PyResult<Torques> {
    match (times, values) {
        (None, None) => Ok(Torques::Zero),
        (Some(t), Some(v)) => {
            let t = convert::f64_vec(t)
                .map_err(|_| arg_error("torques", "times must be a 1-D float64 array"))??;
            let flat = convert::f64_vec_2d(v, NU)
                .map_err(|_| arg_error("torques", "values must be a (K, 8) float64 array"))??;
            let mut rows: Vec<[f64; NU]> =
                try_vec(flat.len() / NU, "torque table").map_err(to_py)?;
            rows.extend(
                flat.chunks_exact(NU)
                    .map(|r| <[f64; NU]>::try_from(r).expect("chunks of NU")),
            );
            Torques::table(t, rows).map_err(to_py)
        }
        _ => Err(arg_error(
            "torques",
            "give both times and values, or neither",
        )),
    }
}

/// Joint stops and motors of `simulate`: `stop_ranges` (9, 2) \[rad\] of q\[3..12\],
/// `stop_held` nine ints (0 free, -1 held at lo, 1 held at hi), `motors` eight entries of
/// None (passive) or (peak torque, no-load speed, stall torque or None).
type MotorSpec = Option<(f64, f64, Option<f64>)>;

fn parse_limits(
    ranges: Option<Vec<Vec<f64>>>,
    held: Option<Vec<i64>>,
    motors: Option<Vec<MotorSpec>>,
) -> PyResult<SimLimits> {
    let mut lim = SimLimits::default();
    if let Some(r) = ranges {
        if r.len() != NJ || r.iter().any(|row| row.len() != 2) {
            return Err(arg_error(
                "stops",
                format!("the ranges must be a ({NJ}, 2) array of [lo, hi] of q[3:12]"),
            ));
        }
        lim.ranges = Some(std::array::from_fn(|j| [r[j][0], r[j][1]]));
    }
    if let Some(h) = held {
        if h.len() != NJ {
            return Err(arg_error(
                "held",
                format!(
                    "needs {NJ} entries (0 free, -1 lower, 1 upper), got {}",
                    h.len()
                ),
            ));
        }
        for (j, v) in h.iter().enumerate() {
            lim.held[j] = match v {
                0 => None,
                -1 => Some(StopEnd::Lo),
                1 => Some(StopEnd::Hi),
                _ => {
                    return Err(arg_error(
                        "held",
                        format!("entry {j} must be 0, -1 or 1, got {v}"),
                    ))
                }
            };
        }
    }
    if let Some(m) = motors {
        if m.len() != NU {
            return Err(arg_error(
                "motors",
                format!(
                    "needs {NU} entries (the leg joints q[4:12]), got {}",
                    m.len()
                ),
            ));
        }
        let mut out = [None; NU];
        for (k, spec) in m.into_iter().enumerate() {
            if let Some((peak, w0, stall)) = spec {
                out[k] = Some(Motor::new(peak, w0, stall).map_err(|e| {
                    arg_error("motors", format!("{}: {e}", COORDINATE_NAMES[4 + k]))
                })?);
            }
        }
        lim.motors = Some(out);
    }
    Ok(lim)
}

/// The states of a record into `d`: `t` (n,), `q`, `qd`, `qdd` (n, 12) and `u` (n, 8)
/// (moved out of `tr`); returns n.
fn states_into<X>(
    py: Python<'_>,
    d: &Bound<'_, PyDict>,
    tr: &mut Trajectory<X>,
) -> PyResult<usize> {
    let n = tr.len();
    let take = std::mem::take::<Vec<f64>>;
    d.set_item("t", to_numpy(py, None, &[n], take(&mut tr.t))?)?;
    d.set_item("q", to_numpy(py, None, &[n, NQ], take(&mut tr.q))?)?;
    d.set_item("qd", to_numpy(py, None, &[n, NQ], take(&mut tr.qd))?)?;
    d.set_item("qdd", to_numpy(py, None, &[n, NQ], take(&mut tr.qdd))?)?;
    d.set_item("u", to_numpy(py, None, &[n, NU], take(&mut tr.u))?)?;
    Ok(n)
}

/// With motors (a record of the clipped joints), `saturated` (n, 8) of 0/1, `u_demand`
/// (n, 8) and `saturation_time` (8,) into `d` (moved out of `tr`); nothing otherwise.
fn saturation_into<X>(
    py: Python<'_>,
    d: &Bound<'_, PyDict>,
    n: usize,
    tr: &mut Trajectory<X>,
) -> PyResult<()> {
    if tr.saturated.is_empty() {
        return Ok(());
    }
    let sat: Vec<f64> = tr
        .saturated
        .iter()
        .flat_map(|b| (0..NU).map(move |k| f64::from((b >> k) & 1)))
        .collect();
    d.set_item("saturated", to_numpy(py, None, &[n, NU], sat)?)?;
    let u_demand = std::mem::take(&mut tr.u_demand);
    d.set_item("u_demand", to_numpy(py, None, &[n, NU], u_demand)?)?;
    d.set_item(
        "saturation_time",
        to_numpy(py, None, &[NU], tr.saturation_time.to_vec())?,
    )
}

/// The `event`, `event_toe` and `event_time` items of a run's dict: the event that ended it.
pub(crate) fn event_items(d: &Bound<'_, PyDict>, event: &Event) -> PyResult<()> {
    let kind = match event.kind {
        EventKind::End => "t_end",
        EventKind::Touchdown => "touchdown",
        EventKind::Liftoff => "liftoff",
        EventKind::Stop => "stop",
        EventKind::Release => "release",
    };
    d.set_item("event", kind)?;
    d.set_item("event_toe", event.toe.map(|t| TOE_NAMES[t]))?;
    d.set_item("event_time", event.t)?;
    Ok(())
}

fn trajectory_dict<'py>(py: Python<'py>, mut tr: Trajectory) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let n = states_into(py, &d, &mut tr)?;
    let multipliers = std::mem::take(&mut tr.multipliers);
    d.set_item(
        "multipliers",
        to_numpy(py, None, &[n, tr.rows], multipliers)?,
    )?;
    event_items(&d, &tr.event)?;
    if let Some(j) = tr.event.joint {
        d.set_item("event_joint", COORDINATE_NAMES[j])?;
        d.set_item(
            "event_end",
            tr.event
                .end
                .map(|e| if e == StopEnd::Lo { "lo" } else { "hi" }),
        )?;
    }
    saturation_into(py, &d, n, &mut tr)?;
    d.set_item("h", tr.h)?;
    let ns = tr.stage_u.len() / NU;
    d.set_item("stage_u", to_numpy(py, None, &[ns, NU], tr.stage_u)?)?;
    Ok(d)
}

fn pairs(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<V2>> {
    let rows: Vec<Vec<f64>> = obj
        .extract()
        .map_err(|_| arg_error(name, "must be an (H, 2) float array"))?;
    rows.iter()
        .map(|r| {
            if r.len() == 2 {
                Ok(V2::new(r[0], r[1]))
            } else {
                Err(arg_error(name, "must be an (H, 2) float array"))
            }
        })
        .collect()
}

fn v2(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<V2> {
    let r: Vec<f64> = obj
        .extract()
        .map_err(|_| arg_error(name, "must be a float 2-vector"))?;
    if r.len() != 2 {
        return Err(arg_error(
            name,
            format!("must have 2 entries, got {}", r.len()),
        ));
    }
    Ok(V2::new(r[0], r[1]))
}

/// The stance entry of a toe-force drive: None (the back pair BL, BR), `"held"` (the two
/// toes the constraint set holds) or two toe indices 0..4.
fn parse_stance(obj: &Bound<'_, PyAny>) -> PyResult<Stance> {
    if obj.is_none() {
        return Ok(Stance::Toes([2, 3]));
    }
    if let Ok(s) = obj.extract::<String>() {
        if s == "held" {
            return Ok(Stance::Held);
        }
        return Err(arg_error(
            "stance",
            format!("must be None, \"held\" or two toe indices 0..4 (FL, FR, BL, BR), got {s:?}"),
        ));
    }
    let toes: Vec<i64> = obj.extract().map_err(|_| {
        arg_error(
            "stance",
            "must be None, \"held\" or two toe indices 0..4 (FL, FR, BL, BR)",
        )
    })?;
    if toes.len() != 2 {
        return Err(arg_error(
            "stance",
            format!("must name two toes, got {}", toes.len()),
        ));
    }
    let idx = |t: i64| {
        usize::try_from(t).map_err(|_| {
            arg_error(
                "stance",
                format!("toe index {t} out of range 0..4 (FL, FR, BL, BR)"),
            )
        })
    };
    Ok(Stance::Toes([idx(toes[0])?, idx(toes[1])?]))
}

/// The swing entry of a toe-force drive: None, or `(servos, ff_times | None, ff_values | None)`
/// with each servo `(target, kp, kd)`, the target a joint spec as in the constraints
/// (`("lock", dof, angle)`, `("harmonic", dof, ...)` or `("table", dof, t, y, yd)`).
fn parse_swing(obj: &Bound<'_, PyAny>) -> PyResult<Option<SwingLaw>> {
    if obj.is_none() {
        return Ok(None);
    }
    let shape = "must be None or (servos, feed-forward times | None, feed-forward values | None)";
    let tup = obj
        .downcast::<PyTuple>()
        .map_err(|_| arg_error("swing", shape))?;
    if tup.len() != 3 {
        return Err(arg_error(
            "swing",
            format!("{shape}: got {} entries", tup.len()),
        ));
    }
    let items: Vec<Bound<'_, PyAny>> = tup
        .get_item(0)?
        .extract()
        .map_err(|_| arg_error("swing", "servos must be a sequence of (target, kp, kd)"))?;
    let mut servos = Vec::with_capacity(items.len());
    for (k, item) in items.iter().enumerate() {
        let bad = |what: &str| arg_error("swing", format!("servo {k}: {what}"));
        let st = item
            .downcast::<PyTuple>()
            .map_err(|_| bad("must be a (target, kp, kd) tuple"))?;
        if st.len() != 3 {
            return Err(bad(&format!(
                "must be a (target, kp, kd) tuple, got {} entries",
                st.len()
            )));
        }
        let kp: f64 = st
            .get_item(1)?
            .extract()
            .map_err(|_| bad("kp must be a float"))?;
        let kd: f64 = st
            .get_item(2)?
            .extract()
            .map_err(|_| bad("kd must be a float"))?;
        let one = PyList::new(item.py(), [st.get_item(0)?])?;
        let set = parse_constraints(Some(one.as_any()))
            .map_err(|e| bad(&format!("target: {}", e.value(item.py()))))?;
        let servo = match &set.items()[0] {
            Constraint::Lock { dof, angle } => JointServo::hold(*dof, *angle, kp, kd),
            Constraint::Path { dof, path } => JointServo {
                dof: *dof,
                target: path.clone(),
                kp,
                kd,
            },
            Constraint::Toe { .. } => {
                return Err(bad(
                    "the target must be a joint spec (lock, harmonic or table), not a toe",
                ))
            }
        };
        servos.push(servo);
    }
    let (tt, tv) = (tup.get_item(1)?, tup.get_item(2)?);
    let ff = parse_torques(
        if tt.is_none() { None } else { Some(&tt) },
        if tv.is_none() { None } else { Some(&tv) },
    )
    .map_err(|e| arg_error("swing", format!("feed-forward: {}", e.value(obj.py()))))?;
    SwingLaw::new(servos, ff).map(Some).map_err(to_py)
}

/// A drive spec: `("stages", values (K, 8))`,
/// `("toe_force", omega, sin (H, 2), cos (H, 2), r0 (2,), v0 (2,), mass, g, kp, kd[, stance[, swing]])`
/// (stance: [`parse_stance`], default the back pair; swing: [`parse_swing`], default none) or
/// `("toe_loads", torque_times | None, torque_values | None, force_times (K,), forces (K, 8))`.
fn parse_drive(obj: &Bound<'_, PyAny>) -> PyResult<Torques> {
    let tup = obj
        .downcast::<PyTuple>()
        .map_err(|_| arg_error("drive", "expected a drive spec tuple"))?;
    let kind: String = tup
        .get_item(0)?
        .extract()
        .map_err(|_| arg_error("drive", "first entry must be the kind"))?;
    match (kind.as_str(), tup.len()) {
        ("stages", 2) => {
            let rows: Vec<Vec<f64>> = tup
                .get_item(1)?
                .extract()
                .map_err(|_| arg_error("torques", "stage values must be a (K, 8) float array"))?;
            let v = rows
                .into_iter()
                .enumerate()
                .map(|(k, r)| {
                    <[f64; NU]>::try_from(r.as_slice()).map_err(|_| {
                        arg_error(
                            "torques",
                            format!("stage row {k} has {} entries, expected 8", r.len()),
                        )
                    })
                })
                .collect::<PyResult<Vec<_>>>()?;
            Ok(Torques::Stages(v))
        }
        ("toe_force", 10..=12) => {
            let omega: f64 = tup.get_item(1)?.extract()?;
            let force = ForceSeries::new(
                omega,
                pairs(&tup.get_item(2)?, "sin")?,
                pairs(&tup.get_item(3)?, "cos")?,
            )
            .map_err(to_py)?;
            let reference = ComReference {
                force,
                r0: v2(&tup.get_item(4)?, "r0")?,
                v0: v2(&tup.get_item(5)?, "v0")?,
                mass: tup.get_item(6)?.extract()?,
                g: tup.get_item(7)?.extract()?,
            };
            let mut law = ToeForceLaw::new(
                reference,
                tup.get_item(8)?.extract()?,
                tup.get_item(9)?.extract()?,
            )
            .map_err(to_py)?;
            if tup.len() > 10 {
                law = law
                    .with_stance(parse_stance(&tup.get_item(10)?)?)
                    .map_err(to_py)?;
            }
            if tup.len() > 11 {
                if let Some(sw) = parse_swing(&tup.get_item(11)?)? {
                    law = law.with_swing(sw).map_err(to_py)?;
                }
            }
            Ok(Torques::ToeForce(Box::new(law)))
        }
        ("toe_loads", 5) => {
            let (tt, tv) = (tup.get_item(1)?, tup.get_item(2)?);
            let inner = parse_torques(
                if tt.is_none() { None } else { Some(&tt) },
                if tv.is_none() { None } else { Some(&tv) },
            )?;
            let times: Vec<f64> = tup
                .get_item(3)?
                .extract()
                .map_err(|_| arg_error("toe forces", "times must be a 1-D float array"))?;
            let rows: Vec<Vec<f64>> = tup
                .get_item(4)?
                .extract()
                .map_err(|_| arg_error("toe forces", "values must be a (K, 8) float array"))?;
            let forces = rows
                .into_iter()
                .enumerate()
                .map(|(k, r)| {
                    <[f64; 2 * NTOE]>::try_from(r.as_slice()).map_err(|_| {
                        arg_error(
                            "toe forces",
                            format!("row {k} has {} entries, expected 8", r.len()),
                        )
                    })
                })
                .collect::<PyResult<Vec<_>>>()?;
            let loads = AppliedToeForces::new(times, forces).map_err(to_py)?;
            Ok(Torques::Loaded(Box::new(inner), loads))
        }
        _ => Err(arg_error(
            "drive",
            format!("unknown drive spec ({kind:?} with {} entries)", tup.len()),
        )),
    }
}

/// The constant robot model (parameters of `flexspine.Robot`). Use `flexspine.Robot`;
/// this class is its engine.
#[pyclass(frozen, module = "flexspine._core", name = "Model")]
struct PyModel {
    inner: Model,
}

#[allow(non_snake_case, clippy::too_many_arguments)]
#[pymethods]
impl PyModel {
    #[new]
    #[pyo3(signature = (*, m_bB, m_bF, m1, m2, l_bB, l_bF, l1, l2, g, k_s, c_bB, c_bF, c1, c2, J_bB, J_bF, J1, J2, armature=None, c_s=0.0))]
    fn new(
        m_bB: f64,
        m_bF: f64,
        m1: f64,
        m2: f64,
        l_bB: f64,
        l_bF: f64,
        l1: f64,
        l2: f64,
        g: f64,
        k_s: f64,
        c_bB: f64,
        c_bF: f64,
        c1: f64,
        c2: f64,
        J_bB: f64,
        J_bF: f64,
        J1: f64,
        J2: f64,
        armature: Option<Vec<f64>>,
        c_s: f64,
    ) -> PyResult<Self> {
        guarded(|| {
            let p = RobotParams {
                m_bB,
                m_bF,
                m1,
                m2,
                l_bB,
                l_bF,
                l1,
                l2,
                g,
                k_s,
                c_s,
                c_bB,
                c_bF,
                c1,
                c2,
                J_bB,
                J_bF,
                J1,
                J2,
            };
            let mut inner = Model::new(p).map_err(to_py)?;
            if let Some(a) = armature {
                let a = <[f64; NQ - 3]>::try_from(a.as_slice()).map_err(|_| {
                    arg_error(
                        "armature",
                        format!(
                            "expected 9 rotor inertias (joints phi_S .. a_kBR), got {}",
                            a.len()
                        ),
                    )
                })?;
                inner = inner.with_armature(a).map_err(to_py)?;
            }
            Ok(PyModel { inner })
        })
    }

    /// Whole-robot mass [kg].
    #[getter]
    fn total_mass(&self) -> f64 {
        self.inner.total_mass()
    }

    /// The spine damper c_s [N m s/rad] (generalised force c_s qd_3 in row 3).
    #[getter]
    fn c_s(&self) -> f64 {
        self.inner.params.c_s
    }

    /// The nine joints' reflected rotor inertias [kg m^2] (joints phi_S .. a_kBR).
    #[getter]
    fn armature(&self) -> Vec<f64> {
        self.inner.armature[3..].to_vec()
    }

    #[pyo3(signature = (q, out=None))]
    fn mass_matrix<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> Out<'py> {
        guarded(|| {
            let qa = StateArg::new("q", q, &[NQ])?;
            let qs = qa.slice()?;
            let m = &self.inner;
            into_out(py, out, "out", qa.batch, &[NQ, NQ], |o| {
                batch::mass_matrix_batch(m, qs, o)
            })
        })
    }

    #[pyo3(signature = (q, qd, out=None))]
    fn coriolis<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> Out<'py> {
        guarded(|| {
            let (qa, va) = (
                StateArg::new("q", q, &[NQ])?,
                StateArg::new("qd", qd, &[NQ])?,
            );
            let b = common_batch(&[&qa, &va])?;
            let (qs, vs) = (qa.slice()?, va.slice()?);
            let m = &self.inner;
            into_out(py, out, "out", b, &[NQ], |o| {
                batch::coriolis_batch(m, qs, vs, o)
            })
        })
    }

    #[pyo3(signature = (q, out=None))]
    fn gravity<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> Out<'py> {
        guarded(|| {
            let qa = StateArg::new("q", q, &[NQ])?;
            let qs = qa.slice()?;
            let m = &self.inner;
            into_out(py, out, "out", qa.batch, &[NQ], |o| {
                batch::gravity_batch(m, qs, o)
            })
        })
    }

    /// (M, C, G) in one pass over each state; `out` optionally three arrays to fill.
    #[pyo3(signature = (q, qd, out=None))]
    fn dynamics_terms<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        out: Option<(Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>)>,
    ) -> Out3<'py> {
        guarded(|| {
            let (qa, va) = (
                StateArg::new("q", q, &[NQ])?,
                StateArg::new("qd", qd, &[NQ])?,
            );
            let b = common_batch(&[&qa, &va])?;
            let (qs, vs) = (qa.slice()?, va.slice()?);
            let m = &self.inner;
            match out {
                None => {
                    // new arrays in recycled buffers (pool.rs keeps only the large ones)
                    let n = b.unwrap_or(1);
                    let (mut mo, mut co, mut go) = (
                        pool::take(n * NQ * NQ)?,
                        pool::take(n * NQ)?,
                        pool::take(n * NQ)?,
                    );
                    py.allow_threads(|| {
                        batch::dynamics_terms_batch(m, qs, vs, &mut mo, &mut co, &mut go)
                    })
                    .map_err(|e| to_py_rows(py, e, b))?;
                    Ok((
                        pool::into_numpy(py, b, &[NQ, NQ], mo)?,
                        pool::into_numpy(py, b, &[NQ], co)?,
                        pool::into_numpy(py, b, &[NQ], go)?,
                    ))
                }
                Some((om, oc, og)) => {
                    let am = out_array(&om, "out[0]", b, &[NQ, NQ])?;
                    let ac = out_array(&oc, "out[1]", b, &[NQ])?;
                    let ag = out_array(&og, "out[2]", b, &[NQ])?;
                    {
                        let (mut wm, mut wc, mut wg) = (
                            writable(&am, "out[0]")?,
                            writable(&ac, "out[1]")?,
                            writable(&ag, "out[2]")?,
                        );
                        let contiguous = |name: &str| arg_error(name, "must be C-contiguous");
                        let sm = wm.as_slice_mut().map_err(|_| contiguous("out[0]"))?;
                        let sc = wc.as_slice_mut().map_err(|_| contiguous("out[1]"))?;
                        let sg = wg.as_slice_mut().map_err(|_| contiguous("out[2]"))?;
                        py.allow_threads(|| batch::dynamics_terms_batch(m, qs, vs, sm, sc, sg))
                            .map_err(|e| to_py_rows(py, e, b))?;
                    }
                    Ok((am, ac, ag))
                }
            }
        })
    }

    /// Per-state kinematic quantities, selected by `what`.
    #[pyo3(signature = (what, q, qd=None))]
    fn kinematics<'py>(
        &self,
        py: Python<'py>,
        what: &str,
        q: &Bound<'py, PyAny>,
        qd: Option<&Bound<'py, PyAny>>,
    ) -> Out<'py> {
        guarded(|| {
            let qa = StateArg::new("q", q, &[NQ])?;
            let va = match qd {
                Some(v) => Some(StateArg::new("qd", v, &[NQ])?),
                None => None,
            };
            let needs_v = matches!(
                what,
                "toe_velocities"
                    | "toe_jdot_qd"
                    | "body_velocities"
                    | "trunk_com_velocity"
                    | "com_velocity"
                    | "momentum"
                    | "energy_terms"
                    | "motion_samples"
            );
            if needs_v && va.is_none() {
                return Err(arg_error("qd", format!("{what} needs the velocities qd")));
            }
            let tail: Vec<usize> = match what {
                "toe_positions" | "toe_velocities" | "toe_jdot_qd" => vec![NTOE, 2],
                "toe_jacobians" => vec![NTOE, 2, NQ],
                "body_positions" | "body_velocities" => vec![NB, 3],
                "joint_positions" => vec![NB, 2],
                "trunk_com" | "trunk_com_velocity" | "com" | "com_velocity" => vec![2],
                "momentum" => vec![3],
                "energy_terms" => vec![4],
                "motion_samples" => vec![MOTION_SAMPLES],
                _ => {
                    return Err(PyValueError::new_err(format!(
                        "unknown kinematic quantity {what:?}"
                    )))
                }
            };
            let qs = qa.slice()?;
            let vs = match &va {
                Some(v) => Some(v.slice()?),
                None => None,
            };
            let mut args = vec![&qa];
            if let Some(v) = &va {
                args.push(v);
            }
            let m = &self.inner;
            let what = what.to_string();
            run(py, &args, &tail, move |i, out| {
                let q = row(qs, i);
                let mut kin = Kinematics::at(m, &q);
                if let Some(vs) = vs {
                    kin.update_velocities(m, &row(vs, i));
                }
                match what.as_str() {
                    "toe_positions" => (0..NTOE)
                        .for_each(|t| out[2 * t..2 * t + 2].copy_from_slice(kin.toe[t].as_slice())),
                    "toe_velocities" => (0..NTOE).for_each(|t| {
                        out[2 * t..2 * t + 2].copy_from_slice(kin.v_toe[t].as_slice())
                    }),
                    "toe_jdot_qd" => {
                        kin.update_velocity_product_accelerations(m);
                        (0..NTOE).for_each(|t| {
                            out[2 * t..2 * t + 2].copy_from_slice(kin.a_toe[t].as_slice())
                        })
                    }
                    "toe_jacobians" => {
                        for t in 0..NTOE {
                            let j = kin.toe_jacobian(m, t);
                            for r in 0..2 {
                                for c in 0..NQ {
                                    out[(t * 2 + r) * NQ + c] = j[(r, c)];
                                }
                            }
                        }
                    }
                    "body_positions" => (0..NB).for_each(|b| {
                        out[3 * b] = kin.com[b].x;
                        out[3 * b + 1] = kin.com[b].y;
                        out[3 * b + 2] = kin.psi[b];
                    }),
                    "body_velocities" => (0..NB).for_each(|b| {
                        out[3 * b] = kin.v_com[b].x;
                        out[3 * b + 1] = kin.v_com[b].y;
                        out[3 * b + 2] = kin.omega[b];
                    }),
                    "joint_positions" => (0..NB).for_each(|b| {
                        out[2 * b..2 * b + 2].copy_from_slice(kin.origin[b].as_slice())
                    }),
                    "trunk_com" => out.copy_from_slice(kin.trunk_com(m).as_slice()),
                    "trunk_com_velocity" => {
                        out.copy_from_slice(kin.trunk_com_velocity(m).as_slice())
                    }
                    "com" => out.copy_from_slice(kin.com(m).as_slice()),
                    "com_velocity" => out.copy_from_slice(kin.com_velocity(m).as_slice()),
                    "momentum" => {
                        let (p, l) = momentum(m, &kin);
                        out.copy_from_slice(&[p.x, p.y, l]);
                    }
                    "energy_terms" => {
                        let e = energy_terms(m, &kin, q[3]);
                        out.copy_from_slice(&[e.translational, e.rotational, e.gravity, e.spring]);
                    }
                    "motion_samples" => {
                        // trunk CoM and its velocity, toe positions and velocities, energy terms
                        out[0..2].copy_from_slice(kin.trunk_com(m).as_slice());
                        out[2..4].copy_from_slice(kin.trunk_com_velocity(m).as_slice());
                        for t in 0..NTOE {
                            out[4 + 2 * t..6 + 2 * t].copy_from_slice(kin.toe[t].as_slice());
                            out[12 + 2 * t..14 + 2 * t].copy_from_slice(kin.v_toe[t].as_slice());
                        }
                        let e = energy_terms(m, &kin, q[3]);
                        out[20..24].copy_from_slice(&[
                            e.translational,
                            e.rotational,
                            e.gravity,
                            e.spring,
                        ]);
                    }
                    _ => {}
                }
            })
        })
    }

    #[pyo3(signature = (q, qd, qdd, toe_forces=None, out=None))]
    fn inverse_dynamics<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        qdd: &Bound<'py, PyAny>,
        toe_forces: Option<&Bound<'py, PyAny>>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> Out<'py> {
        guarded(|| {
            let a = derivatives::Args::new(q, qd, ("qdd", qdd, NQ), toe_forces)?;
            let (qs, vs, as_, fs) = (a.q.slice()?, a.qd.slice()?, a.x.slice()?, a.forces()?);
            let m = &self.inner;
            into_out(py, out, "out", a.batch, &[NQ], |o| {
                batch::inverse_dynamics_batch(m, qs, vs, as_, fs, o)
            })
        })
    }

    #[pyo3(signature = (q, qd, u, toe_forces=None, out=None))]
    fn forward_dynamics<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
        toe_forces: Option<&Bound<'py, PyAny>>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> Out<'py> {
        guarded(|| {
            let a = derivatives::Args::new(q, qd, ("u", u, NU), toe_forces)?;
            let (qs, vs, us, fs) = (a.q.slice()?, a.qd.slice()?, a.x.slice()?, a.forces()?);
            let m = &self.inner;
            into_out(py, out, "out", a.batch, &[NQ], |o| {
                batch::forward_dynamics_batch(m, qs, vs, us, fs, o)
            })
        })
    }

    /// (dtau/dq, dtau/dqd, dtau/dqdd) of inverse dynamics, toe forces held fixed.
    #[pyo3(signature = (q, qd, qdd, toe_forces=None, out=None))]
    fn inverse_dynamics_derivatives<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        qdd: &Bound<'py, PyAny>,
        toe_forces: Option<&Bound<'py, PyAny>>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<derivatives::Triple<'py>> {
        guarded(|| {
            derivatives::inverse_dynamics_derivatives(py, &self.inner, q, qd, qdd, toe_forces, out)
        })
    }

    /// (dqdd/dq, dqdd/dqd, dqdd/du) of unconstrained forward dynamics, toe forces held fixed.
    #[pyo3(signature = (q, qd, u, toe_forces=None, out=None))]
    fn forward_dynamics_derivatives<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
        toe_forces: Option<&Bound<'py, PyAny>>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<derivatives::Triple<'py>> {
        guarded(|| {
            derivatives::forward_dynamics_derivatives(py, &self.inner, q, qd, u, toe_forces, out)
        })
    }

    /// d tau/d(parameters) (`forward=False`, `x` = qdd) or d qdd/d(parameters)
    /// (`forward=True`, `x` = u), columns in the order of `PARAMETER_NAMES`.
    #[pyo3(signature = (forward, q, qd, x, toe_forces=None, out=None))]
    fn parameter_derivatives<'py>(
        &self,
        py: Python<'py>,
        forward: bool,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        x: &Bound<'py, PyAny>,
        toe_forces: Option<&Bound<'py, PyAny>>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> Out<'py> {
        guarded(|| {
            derivatives::parameter_derivatives(py, &self.inner, forward, q, qd, x, toe_forces, out)
        })
    }

    /// d(M(q) v)/dq.
    #[pyo3(signature = (q, v, out=None))]
    fn mass_matrix_derivative<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        v: &Bound<'py, PyAny>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> Out<'py> {
        guarded(|| derivatives::mass_matrix_derivative(py, &self.inner, q, v, out))
    }

    /// (dqdd/dq, dqdd/dqd, dqdd/du, dmu/dq, dmu/dqd, dmu/du) of the KKT solve of
    /// `constrained_dynamics`.
    #[pyo3(signature = (q, qd, u, constraints, t=0.0, stabilization=0.0, tolerance=1e-6, out=None))]
    #[allow(clippy::type_complexity, clippy::too_many_arguments)]
    fn constrained_dynamics_derivatives<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
        constraints: &Bound<'py, PyAny>,
        t: f64,
        stabilization: f64,
        tolerance: f64,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(
        Bound<'py, PyArrayDyn<f64>>,
        Bound<'py, PyArrayDyn<f64>>,
        Bound<'py, PyArrayDyn<f64>>,
        Bound<'py, PyArrayDyn<f64>>,
        Bound<'py, PyArrayDyn<f64>>,
        Bound<'py, PyArrayDyn<f64>>,
    )> {
        guarded(|| {
            let set = kkt_args(constraints, t, Some(stabilization), tolerance)?;
            derivatives::constrained_dynamics_derivatives(
                py,
                &self.inner,
                &set,
                q,
                qd,
                u,
                t,
                stabilization,
                tolerance,
                out,
            )
        })
    }

    /// (dqdd/d(parameters), dmu/d(parameters)) of the KKT solve of `constrained_dynamics`.
    #[pyo3(signature = (q, qd, u, constraints, t=0.0, stabilization=0.0, tolerance=1e-6, out=None))]
    #[allow(clippy::too_many_arguments)]
    fn constrained_dynamics_parameter_derivatives<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
        constraints: &Bound<'py, PyAny>,
        t: f64,
        stabilization: f64,
        tolerance: f64,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<derivatives::Pair<'py>> {
        guarded(|| {
            let set = kkt_args(constraints, t, Some(stabilization), tolerance)?;
            derivatives::constrained_parameter_derivatives(
                py,
                &self.inner,
                &set,
                q,
                qd,
                u,
                t,
                stabilization,
                tolerance,
                out,
            )
        })
    }

    /// One KKT solve per state: returns (qdd, multipliers).
    #[pyo3(signature = (q, qd, u, constraints, t=0.0, stabilization=0.0, tolerance=1e-6))]
    fn constrained_dynamics<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        u: &Bound<'py, PyAny>,
        constraints: &Bound<'py, PyAny>,
        t: f64,
        stabilization: f64,
        tolerance: f64,
    ) -> Out2<'py> {
        guarded(|| {
            let set = kkt_args(constraints, t, Some(stabilization), tolerance)?;
            let (qa, va, ua) = (
                StateArg::new("q", q, &[NQ])?,
                StateArg::new("qd", qd, &[NQ])?,
                StateArg::new("u", u, &[NU])?,
            );
            let batch = common_batch(&[&qa, &va, &ua])?;
            let (qs, vs, us) = (qa.slice()?, va.slice()?, ua.slice()?);
            let nr = set.n_rows();
            let n = batch.unwrap_or(1);
            let mut out = zeros(n * (NQ + nr))?;
            let m = &self.inner;
            let f = |ws: &mut Workspace, i: usize, o: &mut [f64]| -> flexspine_core::Result<()> {
                let tau = generalized_torque(&VecU::from_column_slice(&us[i * NU..(i + 1) * NU]));
                let a = constrained_into(
                    m,
                    &set,
                    t,
                    &row(qs, i),
                    &row(vs, i),
                    &tau,
                    stabilization,
                    ws,
                )?;
                set.check_satisfied(&ws.rows, tolerance, None, ("q", "qd"))?;
                o[..NQ].copy_from_slice(a.qdd.as_slice());
                o[NQ..].copy_from_slice(&a.multipliers.as_slice()[..nr]);
                Ok(())
            };
            py.allow_threads(|| {
                try_for_each_row(
                    "the constrained dynamics",
                    &mut out,
                    NQ + nr,
                    Workspace::default,
                    f,
                )
            })
            .map_err(|e| to_py_rows(py, e, batch))?;
            split_pair(py, batch, out, NQ, nr)
        })
    }

    /// Plastic impact onto the constraint set: returns (qd_plus, impulses).
    #[pyo3(signature = (q, qd, constraints, t=0.0, tolerance=1e-6))]
    fn impact<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        constraints: &Bound<'py, PyAny>,
        t: f64,
        tolerance: f64,
    ) -> Out2<'py> {
        guarded(|| {
            let set = kkt_args(constraints, t, None, tolerance)?;
            let (qa, va) = (
                StateArg::new("q", q, &[NQ])?,
                StateArg::new("qd", qd, &[NQ])?,
            );
            let batch = common_batch(&[&qa, &va])?;
            let (qs, vs) = (qa.slice()?, va.slice()?);
            let nr = set.n_rows();
            let n = batch.unwrap_or(1);
            let mut out = zeros(n * (NQ + nr))?;
            let m = &self.inner;
            let f = |_: &mut (), i: usize, o: &mut [f64]| -> flexspine_core::Result<()> {
                set.check_state(m, t, &row(qs, i), None, tolerance, ("q", "qd"))?;
                let (v, imp) = impact(m, &set, t, &row(qs, i), &row(vs, i))?;
                o[..NQ].copy_from_slice(v.as_slice());
                o[NQ..].copy_from_slice(&imp.as_slice()[..nr]);
                Ok(())
            };
            py.allow_threads(|| try_for_each_row("the impact", &mut out, NQ + nr, || (), f))
                .map_err(|e| to_py_rows(py, e, batch))?;
            split_pair(py, batch, out, NQ, nr)
        })
    }

    /// RK4 simulation of one phase; a dict of arrays, or a list of dicts for a stack.
    #[pyo3(signature = (q0, qd0, constraints=None, torque_times=None, torque_values=None, t0=0.0, t_end=1.0, dt=1e-4, stabilization=None, touchdown=false, liftoff=false, event_toes=None, record_every=1, project=true, constraint_tol=1e-6, energy_tol=1e-2, stop_ranges=None, stop_held=None, motors=None))]
    fn simulate<'py>(
        &self,
        py: Python<'py>,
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
        record_every: usize,
        project: bool,
        constraint_tol: f64,
        energy_tol: f64,
        stop_ranges: Option<Vec<Vec<f64>>>,
        stop_held: Option<Vec<i64>>,
        motors: Option<Vec<MotorSpec>>,
    ) -> PyResult<PyObject> {
        guarded(|| {
            let set = parse_constraints(constraints)?;
            let torques = parse_torques(torque_times, torque_values)?;
            let toes = parse_event_toes(event_toes)?;
            let limits = parse_limits(stop_ranges, stop_held, motors)?;
            let opts = SimOptions {
                t0,
                t_end,
                dt,
                stabilization,
                project,
                touchdown,
                liftoff,
                event_toes: toes,
                record_every,
                constraint_tolerance: constraint_tol,
                energy_tolerance: energy_tol,
            };
            let (qa, va) = (
                StateArg::new("q0", q0, &[NQ])?,
                StateArg::new("qd0", qd0, &[NQ])?,
            );
            let batch = common_batch(&[&qa, &va])?;
            let (qs, vs) = (qa.slice()?, va.slice()?);
            let m = &self.inner;
            if !limits.is_empty() {
                // joint stops and motor envelopes: the scalar integrator, run by run
                let n = batch.unwrap_or(1);
                let mut results = Vec::with_capacity(n);
                for i in 0..n {
                    let r = py.allow_threads(|| {
                        simulate_limited(
                            m,
                            &set,
                            &row(qs, i),
                            &row(vs, i),
                            &torques,
                            &opts,
                            &limits,
                        )
                    });
                    results.push(r);
                }
                if batch.is_none() {
                    let tr = results.pop().expect("one run").map_err(to_py)?;
                    return Ok(trajectory_dict(py, tr)?.into_any().unbind());
                }
                let list = PyList::empty(py);
                for (i, r) in results.into_iter().enumerate() {
                    let tr = r.map_err(|e| labelled(py, e, &format!("initial state {i}")))?;
                    list.append(trajectory_dict(py, tr)?)?;
                }
                return Ok(list.into_any().unbind());
            }
            match batch {
                None => {
                    let tr = py
                        .allow_threads(|| {
                            simulate(m, &set, &row(qs, 0), &row(vs, 0), &torques, &opts)
                        })
                        .map_err(to_py)?;
                    Ok(trajectory_dict(py, tr)?.into_any().unbind())
                }
                Some(_) => {
                    let results = py.allow_threads(|| {
                        flexspine_core::batch::simulate_batch(m, &set, qs, vs, &torques, &opts)
                    });
                    let list = PyList::empty(py);
                    for (i, r) in results.into_iter().enumerate() {
                        let tr = r.map_err(|e| labelled(py, e, &format!("initial state {i}")))?;
                        list.append(trajectory_dict(py, tr)?)?;
                    }
                    Ok(list.into_any().unbind())
                }
            }
        })
    }

    /// RK4 simulation of one phase driven by a per-stage torque table or a toe-force law
    /// (`parse_drive`); the dict has `stage_u`, the torques of every evaluation. With
    /// `motors` (as in `simulate`) every evaluation clips the torques to the envelopes
    /// (a phase without events: no stops).
    #[pyo3(signature = (q0, qd0, constraints, drive, t0, t_end, dt, stabilization=None, project=true, motors=None))]
    fn simulate_driven<'py>(
        &self,
        py: Python<'py>,
        q0: &Bound<'py, PyAny>,
        qd0: &Bound<'py, PyAny>,
        constraints: &Bound<'py, PyAny>,
        drive: &Bound<'py, PyAny>,
        t0: f64,
        t_end: f64,
        dt: f64,
        stabilization: Option<f64>,
        project: bool,
        motors: Option<Vec<MotorSpec>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        guarded(|| {
            let set = parse_constraints(Some(constraints))?;
            let torques = parse_drive(drive)?;
            let limits = parse_limits(None, None, motors)?;
            let opts = SimOptions {
                t0,
                t_end,
                dt,
                stabilization,
                project,
                touchdown: false,
                liftoff: false,
                event_toes: [false; NTOE],
                record_every: 1,
                ..SimOptions::default()
            };
            let (q, qd) = one_state(q0, qd0, "one initial state of shape (12,)")?;
            let m = &self.inner;
            let tr = py
                .allow_threads(|| {
                    if limits.is_empty() {
                        simulate(m, &set, &q, &qd, &torques, &opts)
                    } else {
                        simulate_limited(m, &set, &q, &qd, &torques, &opts, &limits)
                    }
                })
                .map_err(to_py)?;
            trajectory_dict(py, tr)
        })
    }

    /// Independent runs in parallel, each a tuple (q0, qd0, constraints, torque_times,
    /// torque_values, t0, t_end); the step, events and drift control are shared.
    #[pyo3(signature = (runs, dt=1e-4, stabilization=None, touchdown=false, liftoff=false, event_toes=None, record_every=1, project=true, constraint_tol=1e-6, energy_tol=1e-2))]
    fn simulate_many<'py>(
        &self,
        py: Python<'py>,
        runs: &Bound<'py, PyAny>,
        dt: f64,
        stabilization: Option<f64>,
        touchdown: bool,
        liftoff: bool,
        event_toes: Option<Vec<usize>>,
        record_every: usize,
        project: bool,
        constraint_tol: f64,
        energy_tol: f64,
    ) -> PyResult<Bound<'py, PyList>> {
        guarded(|| {
            let toes = parse_event_toes(event_toes)?;
            let parsed = parse_runs(
                py,
                runs,
                |q0, qd0| one_state(q0, qd0, "each run has one initial state of shape (12,)"),
                |(q0, qd0), set, torques, t0, t_end| {
                    let opts = SimOptions {
                        t0,
                        t_end,
                        dt,
                        stabilization,
                        project,
                        touchdown,
                        liftoff,
                        event_toes: toes,
                        record_every,
                        constraint_tolerance: constraint_tol,
                        energy_tolerance: energy_tol,
                    };
                    Ok(batch::Run {
                        set,
                        q0,
                        qd0,
                        torques,
                        opts,
                    })
                },
            )?;
            let m = &self.inner;
            let results = py.allow_threads(|| batch::simulate_runs(m, &parsed));
            let list = PyList::empty(py);
            for (i, r) in results.into_iter().enumerate() {
                let tr = r.map_err(|e| labelled(py, e, &format!("runs[{i}]")))?;
                list.append(trajectory_dict(py, tr)?)?;
            }
            Ok(list)
        })
    }
}

/// One initial state `(q0, qd0)` of shape (12,) each (`what` the error otherwise).
fn one_state(q0: &Bound<'_, PyAny>, qd0: &Bound<'_, PyAny>, what: &str) -> PyResult<(VecQ, VecQ)> {
    let (qa, va) = (
        StateArg::new("q0", q0, &[NQ])?,
        StateArg::new("qd0", qd0, &[NQ])?,
    );
    if qa.batch.is_some() || va.batch.is_some() {
        return Err(arg_error("q0/qd0", what));
    }
    Ok((row(qa.slice()?, 0), row(va.slice()?, 0)))
}

/// The run tuples `(q0, qd0, constraints, torque_times, torque_values, t0, t_end)` of a
/// `*_many` call, in order: `states` reads `(q0, qd0)`, then the constraints, the torque
/// table (None, None: none) and the times are read, and `make` builds the run of them. An
/// error names its run, `runs[i]: ...` (a `ConstraintError` stays one, any other error is
/// a `ValueError`).
fn parse_runs<'py, S, T>(
    py: Python<'py>,
    runs: &Bound<'py, PyAny>,
    mut states: impl FnMut(&Bound<'py, PyAny>, &Bound<'py, PyAny>) -> PyResult<S>,
    mut make: impl FnMut(S, ConstraintSet, Torques, f64, f64) -> PyResult<T>,
) -> PyResult<Vec<T>> {
    let items: Vec<Bound<'py, PyAny>> = runs
        .extract()
        .map_err(|_| arg_error("runs", "expected a sequence of run tuples"))?;
    let mut parsed = Vec::with_capacity(items.len());
    for (i, item) in items.iter().enumerate() {
        let run = (|| -> PyResult<T> {
            let tup = item
                .downcast::<PyTuple>()
                .map_err(|_| arg_error("runs", "each run must be a tuple"))?;
            if tup.len() != 7 {
                return Err(arg_error(
                    "runs",
                    format!("a run tuple has 7 entries, got {}", tup.len()),
                ));
            }
            let st = states(&tup.get_item(0)?, &tup.get_item(1)?)?;
            let cons = tup.get_item(2)?;
            let (tt, tv) = (tup.get_item(3)?, tup.get_item(4)?);
            let set = parse_constraints(Some(&cons))?;
            let torques = parse_torques(
                if tt.is_none() { None } else { Some(&tt) },
                if tv.is_none() { None } else { Some(&tv) },
            )?;
            let (t0, t_end): (f64, f64) =
                (tup.get_item(5)?.extract()?, tup.get_item(6)?.extract()?);
            make(st, set, torques, t0, t_end)
        })()
        .map_err(|e| {
            let msg = format!("runs[{i}]: {}", e.value(py));
            if e.is_instance_of::<ConstraintError>(py) {
                ConstraintError::new_err(msg)
            } else {
                PyValueError::new_err(msg)
            }
        })?;
        parsed.push(run);
    }
    Ok(parsed)
}

/// The arguments of a solve onto a constraint set at given states, checked in order: the
/// set, the time `t` (finite), the Baumgarte `stabilization` (finite and >= 0; None: the
/// solve takes none) and the `tolerance` ([`check_tolerance`]).
fn kkt_args(
    constraints: &Bound<'_, PyAny>,
    t: f64,
    stabilization: Option<f64>,
    tolerance: f64,
) -> PyResult<ConstraintSet> {
    let set = parse_constraints(Some(constraints))?;
    if !t.is_finite() {
        return Err(arg_error("t", "must be finite"));
    }
    if let Some(w) = stabilization {
        if !(w.is_finite() && w >= 0.0) {
            return Err(arg_error("stabilization", "must be finite and >= 0"));
        }
    }
    check_tolerance("tolerance", tolerance)?;
    Ok(set)
}

fn check_tolerance(name: &str, v: f64) -> PyResult<()> {
    if !(v > 0.0) {
        return Err(arg_error(
            name,
            format!("must be > 0 (inf turns the check off), got {v}"),
        ));
    }
    Ok(())
}

/// The toes of a list of indices 0..4 as a set (`name` in the error of one out of range).
fn toe_set(name: &str, toes: &[usize]) -> PyResult<[bool; NTOE]> {
    let mut set = [false; NTOE];
    for &t in toes {
        if t >= NTOE {
            return Err(arg_error(name, format!("toe index {t} out of range 0..4")));
        }
        set[t] = true;
    }
    Ok(set)
}

/// The toes whose events are watched: all of them when none are named.
fn parse_event_toes(event_toes: Option<Vec<usize>>) -> PyResult<[bool; NTOE]> {
    match event_toes {
        None => Ok([true; NTOE]),
        Some(list) => toe_set("event_toes", &list),
    }
}

/// A core error as its Python exception, its message prefixed with `what`.
fn labelled(py: Python<'_>, e: flexspine_core::Error, what: &str) -> PyErr {
    let err = to_py(e);
    let msg = format!("{what}: {}", err.value(py));
    if err.is_instance_of::<SimulationError>(py) {
        SimulationError::new_err(msg)
    } else if err.is_instance_of::<ConstraintError>(py) {
        ConstraintError::new_err(msg)
    } else {
        PyValueError::new_err(msg)
    }
}

fn split_pair<'py>(
    py: Python<'py>,
    batch: Option<usize>,
    out: Vec<f64>,
    a: usize,
    b: usize,
) -> Out2<'py> {
    let n = batch.unwrap_or(1);
    let mut x: Vec<f64> = try_vec(n * a, "output").map_err(|_| memory_error(n * a))?;
    let mut y: Vec<f64> = try_vec(n * b, "output").map_err(|_| memory_error(n * b))?;
    for i in 0..n {
        let r = &out[i * (a + b)..(i + 1) * (a + b)];
        x.extend_from_slice(&r[..a]);
        y.extend_from_slice(&r[a..]);
    }
    Ok((to_numpy(py, batch, &[a], x)?, to_numpy(py, batch, &[b], y)?))
}

/// Build rayon's global thread pool now, fallibly: with the size the environment asks
/// for (`RAYON_NUM_THREADS`), else with the number of cores, else with one thread. A
/// pool that cannot be built at all leaves the stack calls to fail with a normal
/// exception (a panic caught at the boundary) instead of a `PanicException`.
fn init_thread_pool() {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    for threads in [None, Some(cores), Some(1)] {
        let mut b = rayon::ThreadPoolBuilder::new();
        if let Some(k) = threads {
            b = b.num_threads(k);
        }
        if b.build_global().is_ok() {
            return;
        }
    }
}

/// The extension module.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    init_thread_pool();
    m.add_class::<PyModel>()?;
    m.add_function(wrap_pyfunction!(sensitivity::simulate_sensitivities, m)?)?;
    m.add_function(wrap_pyfunction!(
        drive_dynamics::law_dynamics_derivatives,
        m
    )?)?;
    m.add_function(wrap_pyfunction!(sensitivity::impact_derivatives, m)?)?;
    m.add_function(wrap_pyfunction!(seeded::simulate_seeded, m)?)?;
    m.add_function(wrap_pyfunction!(friction::simulate_friction, m)?)?;
    m.add_function(wrap_pyfunction!(friction::simulate_friction_many, m)?)?;
    m.add_function(wrap_pyfunction!(friction::contact_modes, m)?)?;
    m.add_function(wrap_pyfunction!(friction::friction_impact, m)?)?;
    m.add("ContactError", py.get_type::<friction::ContactError>())?;
    m.add_function(wrap_pyfunction!(sensitivity::liftoff_derivatives, m)?)?;
    m.add_function(wrap_pyfunction!(sensitivity::toe_velocity_derivative, m)?)?;
    m.add_function(wrap_pyfunction!(sensitivity::com_derivatives, m)?)?;
    m.add("ConstraintError", py.get_type::<ConstraintError>())?;
    m.add("SimulationError", py.get_type::<SimulationError>())?;
    m.add("NQ", NQ)?;
    m.add("NU", NU)?;
    m.add(
        "COORDINATE_NAMES",
        flexspine_core::COORDINATE_NAMES.to_vec(),
    )?;
    m.add("BODY_NAMES", flexspine_core::BODY_NAMES.to_vec())?;
    m.add("TOE_NAMES", TOE_NAMES.to_vec())?;
    m.add(
        "PARAMETER_NAMES",
        flexspine_core::inverse_dynamics_derivatives::PARAMETER_NAMES.to_vec(),
    )?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
