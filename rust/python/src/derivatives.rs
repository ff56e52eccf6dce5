//! The derivative methods of `flexspine._core.Model`: argument parsing and the
//! allocation of the outputs; the derivatives themselves are the core's
//! (`flexspine_core::inverse_dynamics_derivatives`, `forward_dynamics_derivatives`).

use flexspine_core::forward_dynamics_derivatives::{
    forward_dynamics_derivatives_batch, forward_dynamics_parameter_derivatives_batch,
};
use flexspine_core::inverse_dynamics_derivatives::{
    inverse_dynamics_derivatives_batch, inverse_dynamics_parameter_derivatives_batch, NPARAM,
};
use flexspine_core::{Model, NQ, NTOE, NU};
use numpy::PyArrayDyn;
use pyo3::prelude::*;

use crate::convert::{common_batch, to_numpy, StateArg};
use crate::errors::{arg_error, memory_error, to_py_rows};
use crate::{out_array, writable};

type Arr<'py> = Bound<'py, PyArrayDyn<f64>>;

/// Two arrays of derivatives.
pub type Pair<'py> = (Arr<'py>, Arr<'py>);

/// Three arrays of derivatives.
pub type Triple<'py> = (Arr<'py>, Arr<'py>, Arr<'py>);

/// A zeroed buffer of `len` values, or `MemoryError`.
fn buffer(len: usize) -> PyResult<Vec<f64>> {
    let mut v: Vec<f64> =
        flexspine_core::error::try_vec(len, "output").map_err(|_| memory_error(len))?;
    v.resize(len, 0.0);
    Ok(v)
}

/// The three state arguments `(q, qd, x)` (`x`: qdd of width 12 or u of width 8) and the
/// optional toe forces, checked, with their common batch.
pub(crate) struct Args<'py> {
    pub(crate) q: StateArg<'py>,
    pub(crate) qd: StateArg<'py>,
    pub(crate) x: StateArg<'py>,
    pub(crate) forces: Option<StateArg<'py>>,
    pub(crate) batch: Option<usize>,
}

impl<'py> Args<'py> {
    pub(crate) fn new(
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        x: (&'static str, &Bound<'py, PyAny>, usize),
        toe_forces: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Self> {
        let (q, qd, x) = (
            StateArg::new("q", q, &[NQ])?,
            StateArg::new("qd", qd, &[NQ])?,
            StateArg::new(x.0, x.1, &[x.2])?,
        );
        let forces = match toe_forces {
            Some(f) => Some(StateArg::new("toe_forces", f, &[NTOE, 2])?),
            None => None,
        };
        let mut all = vec![&q, &qd, &x];
        if let Some(f) = &forces {
            all.push(f);
        }
        let batch = common_batch(&all)?;
        Ok(Args {
            q,
            qd,
            x,
            forces,
            batch,
        })
    }

    pub(crate) fn forces(&self) -> PyResult<Option<&[f64]>> {
        match &self.forces {
            Some(f) => Ok(Some(f.slice()?)),
            None => Ok(None),
        }
    }
}

/// Run `f` on `K` output slices with the GIL released and return the `K` arrays, each
/// `(N,)? + tails[k]`: new arrays (with `pooled`, over recycled memory of
/// [`crate::pool`], for an `f` that writes every entry; else zeroed), or the caller's `out` (one float64 C-contiguous
/// writeable array for `K = 1`, else a tuple or list of `K` of them, `out[k]` of the
/// right shape, none sharing memory with an input or another output).
fn with_outputs<'py, const K: usize, F>(
    py: Python<'py>,
    out: Option<&Bound<'py, PyAny>>,
    batch: Option<usize>,
    tails: [&[usize]; K],
    pooled: bool,
    f: F,
) -> PyResult<[Arr<'py>; K]>
where
    F: FnOnce([&mut [f64]; K]) -> flexspine_core::error::Result<()> + Send,
{
    let n = batch.unwrap_or(1);
    let arrays = |v: Vec<Arr<'py>>| -> PyResult<[Arr<'py>; K]> {
        v.try_into()
            .map_err(|_| pyo3::exceptions::PyRuntimeError::new_err("internal error: output count"))
    };
    let Some(o) = out.filter(|o| !o.is_none()) else {
        let mut bufs = Vec::with_capacity(K);
        for t in tails {
            let len = n * t.iter().product::<usize>();
            bufs.push(if pooled {
                crate::pool::take(len)?
            } else {
                buffer(len)?
            });
        }
        {
            let mut it = bufs.iter_mut();
            let sl: [&mut [f64]; K] =
                std::array::from_fn(|_| it.next().expect("K buffers").as_mut_slice());
            py.allow_threads(|| f(sl))
                .map_err(|e| to_py_rows(py, e, batch))?;
        }
        let mut v = Vec::with_capacity(K);
        for (b, t) in bufs.into_iter().zip(tails) {
            v.push(if pooled {
                crate::pool::into_numpy(py, batch, t, b)?
            } else {
                to_numpy(py, batch, t, b)?
            });
        }
        return arrays(v);
    };
    let names: Vec<String> = (0..K)
        .map(|k| {
            if K == 1 {
                "out".to_string()
            } else {
                format!("out[{k}]")
            }
        })
        .collect();
    let is_array = o.downcast::<numpy::PyUntypedArray>().is_ok();
    let items: Vec<Bound<'py, PyAny>> = if K == 1 && is_array {
        vec![o.clone()]
    } else if is_array {
        return Err(arg_error(
            "out",
            format!("must be a tuple of {K} float64 numpy arrays (one per output), not one array"),
        ));
    } else {
        let seq: Vec<Bound<'py, PyAny>> = o.extract().map_err(|_| {
            arg_error(
                "out",
                format!("must be a tuple of {K} float64 numpy arrays (one per output)"),
            )
        })?;
        if seq.len() != K {
            return Err(arg_error(
                "out",
                format!("must hold {K} arrays (one per output), got {}", seq.len()),
            ));
        }
        seq
    };
    let mut arrs = Vec::with_capacity(K);
    for (k, (item, t)) in items.iter().zip(tails).enumerate() {
        arrs.push(out_array(item, &names[k], batch, t)?);
    }
    {
        let mut rws = Vec::with_capacity(K);
        for (k, a) in arrs.iter().enumerate() {
            rws.push(writable(a, &names[k])?);
        }
        let mut sls = Vec::with_capacity(K);
        for (k, rw) in rws.iter_mut().enumerate() {
            sls.push(
                rw.as_slice_mut()
                    .map_err(|_| arg_error(&names[k], "must be C-contiguous"))?,
            );
        }
        let mut it = sls.into_iter();
        let sl: [&mut [f64]; K] = std::array::from_fn(|_| it.next().expect("K outputs"));
        py.allow_threads(|| f(sl))
            .map_err(|e| to_py_rows(py, e, batch))?;
    }
    arrays(arrs)
}

/// A batched core derivative with three outputs: `(q, qd, x, toe forces) -> (d/dq, d/dqd, d/dx)`.
type ThreeOutputs = fn(
    &Model,
    &[f64],
    &[f64],
    &[f64],
    Option<&[f64]>,
    &mut [f64],
    &mut [f64],
    &mut [f64],
) -> flexspine_core::error::Result<()>;

/// Run `f` on the checked arguments with the GIL released and return its three outputs,
/// each `(N,)? + (12, 12)` but the last, `(N,)? + (12, x_cols)`.
fn three_outputs<'py>(
    py: Python<'py>,
    model: &Model,
    a: &Args<'py>,
    x_cols: usize,
    f: ThreeOutputs,
    out: Option<&Bound<'py, PyAny>>,
) -> PyResult<Triple<'py>> {
    let (qs, vs, xs, fs) = (a.q.slice()?, a.qd.slice()?, a.x.slice()?, a.forces()?);
    let t = [NQ, NQ];
    // the batched kernels write every entry of the three outputs
    let [dq, dqd, dx] = with_outputs(
        py,
        out,
        a.batch,
        [&t, &t, &[NQ, x_cols]],
        true,
        |[o0, o1, o2]| f(model, qs, vs, xs, fs, o0, o1, o2),
    )?;
    Ok((dq, dqd, dx))
}

/// `(dtau/dq, dtau/dqd, dtau/dqdd)` of inverse dynamics, each `(N,)? + (12, 12)`.
pub fn inverse_dynamics_derivatives<'py>(
    py: Python<'py>,
    model: &Model,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
    qdd: &Bound<'py, PyAny>,
    toe_forces: Option<&Bound<'py, PyAny>>,
    out: Option<&Bound<'py, PyAny>>,
) -> PyResult<Triple<'py>> {
    let a = Args::new(q, qd, ("qdd", qdd, NQ), toe_forces)?;
    three_outputs(py, model, &a, NQ, inverse_dynamics_derivatives_batch, out)
}

/// `(dqdd/dq, dqdd/dqd, dqdd/du)` of forward dynamics: `(N,)? + (12, 12)`, `(12, 12)`, `(12, 8)`.
pub fn forward_dynamics_derivatives<'py>(
    py: Python<'py>,
    model: &Model,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
    u: &Bound<'py, PyAny>,
    toe_forces: Option<&Bound<'py, PyAny>>,
    out: Option<&Bound<'py, PyAny>>,
) -> PyResult<Triple<'py>> {
    let a = Args::new(q, qd, ("u", u, NU), toe_forces)?;
    three_outputs(py, model, &a, NU, forward_dynamics_derivatives_batch, out)
}

/// `d tau/d(parameters)` (`what == "inverse"`, `x` = qdd) or `d qdd/d(parameters)`
/// (`what == "forward"`, `x` = u), `(N,)? + (12, 18)`.
#[allow(clippy::too_many_arguments)]
pub fn parameter_derivatives<'py>(
    py: Python<'py>,
    model: &Model,
    forward: bool,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
    x: &Bound<'py, PyAny>,
    toe_forces: Option<&Bound<'py, PyAny>>,
    out: Option<&Bound<'py, PyAny>>,
) -> PyResult<Arr<'py>> {
    let spec = if forward {
        ("u", x, NU)
    } else {
        ("qdd", x, NQ)
    };
    let a = Args::new(q, qd, spec, toe_forces)?;
    let (qs, vs, xs, fs) = (a.q.slice()?, a.qd.slice()?, a.x.slice()?, a.forces()?);
    let [d] = with_outputs(py, out, a.batch, [&[NQ, NPARAM]], false, |[o]| {
        if forward {
            forward_dynamics_parameter_derivatives_batch(model, qs, vs, xs, fs, o)
        } else {
            inverse_dynamics_parameter_derivatives_batch(model, qs, vs, xs, fs, o)
        }
    })?;
    Ok(d)
}

/// The six derivative blocks of the constrained dynamics: `(dqdd/dq, dqdd/dqd,
/// dqdd/du, dmu/dq, dmu/dqd, dmu/du)`, `(N,)? + (12, 12), (12, 12), (12, 8), (m, 12),
/// (m, 12), (m, 8)`.
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
pub fn constrained_dynamics_derivatives<'py>(
    py: Python<'py>,
    model: &Model,
    set: &flexspine_core::ConstraintSet,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
    u: &Bound<'py, PyAny>,
    t: f64,
    stabilization: f64,
    tolerance: f64,
    out: Option<&Bound<'py, PyAny>>,
) -> PyResult<(Arr<'py>, Arr<'py>, Arr<'py>, Arr<'py>, Arr<'py>, Arr<'py>)> {
    let a = Args::new(q, qd, ("u", u, NU), None)?;
    let (qs, vs, us) = (a.q.slice()?, a.qd.slice()?, a.x.slice()?);
    let m = set.n_rows();
    let tails: [&[usize]; 6] = [
        &[NQ, NQ],
        &[NQ, NQ],
        &[NQ, NU],
        &[m, NQ],
        &[m, NQ],
        &[m, NU],
    ];
    let [x0, x1, x2, x3, x4, x5] = with_outputs(py, out, a.batch, tails, false, |outs| {
        flexspine_core::constrained_dynamics_derivatives::constrained_dynamics_derivatives_batch(
            model,
            set,
            t,
            qs,
            vs,
            us,
            stabilization,
            tolerance,
            outs,
        )
    })?;
    Ok((x0, x1, x2, x3, x4, x5))
}

/// `d(M(q) v)/dq`, `(N,)? + (12, 12)`.
pub fn mass_matrix_derivative<'py>(
    py: Python<'py>,
    model: &Model,
    q: &Bound<'py, PyAny>,
    v: &Bound<'py, PyAny>,
    out: Option<&Bound<'py, PyAny>>,
) -> PyResult<Arr<'py>> {
    let (qa, va) = (StateArg::new("q", q, &[NQ])?, StateArg::new("v", v, &[NQ])?);
    let batch = common_batch(&[&qa, &va])?;
    let (qs, vs) = (qa.slice()?, va.slice()?);
    let [d] = with_outputs(py, out, batch, [&[NQ, NQ]], false, |[o]| {
        flexspine_core::inverse_dynamics_derivatives::mass_matrix_contracted_derivative_batch(
            model, qs, vs, o,
        )
    })?;
    Ok(d)
}

/// `(dqdd/d(parameters), dmu/d(parameters))` of the constrained dynamics: `(N,)? + (12,
/// 18), (m, 18)`.
#[allow(clippy::too_many_arguments)]
pub fn constrained_parameter_derivatives<'py>(
    py: Python<'py>,
    model: &Model,
    set: &flexspine_core::ConstraintSet,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
    u: &Bound<'py, PyAny>,
    t: f64,
    stabilization: f64,
    tolerance: f64,
    out: Option<&Bound<'py, PyAny>>,
) -> PyResult<Pair<'py>> {
    let a = Args::new(q, qd, ("u", u, NU), None)?;
    let (qs, vs, us) = (a.q.slice()?, a.qd.slice()?, a.x.slice()?);
    let m = set.n_rows();
    let [dq, dmu] = with_outputs(
        py,
        out,
        a.batch,
        [&[NQ, NPARAM], &[m, NPARAM]],
        false,
        |outs| {
            flexspine_core::constrained_dynamics_derivatives::constrained_dynamics_parameter_derivatives_batch(
            model, set, t, qs, vs, us, stabilization, tolerance, outs,
        )
        },
    )?;
    Ok((dq, dmu))
}
