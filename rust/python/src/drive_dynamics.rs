//! `flexspine._core.law_dynamics_derivatives`: a toe-force law's per-state torques and
//! constrained accelerations with their exact derivatives in the state and the time
//! (`flexspine_core::drive_dynamics_derivatives`), for one state or a stack.

use flexspine_core::drive_dynamics_derivatives::law_dynamics_derivatives as core_law;
use flexspine_core::error::Error;
use flexspine_core::integrator::Torques;
use flexspine_core::{VecQ, NQ, NU};
use numpy::PyArrayDyn;
use pyo3::prelude::*;

use crate::convert::{common_batch, to_numpy, StateArg};
use crate::errors::{arg_error, guarded, to_py_rows};
use crate::{parse_constraints, parse_drive, PyModel};

type Arr<'py> = Bound<'py, PyArrayDyn<f64>>;

/// `(u, qdd, du_dq, du_dqd, dqdd_dq, dqdd_dqd, du_dt, dqdd_dt)` of the toe-force law
/// `drive` (a `("toe_force", ...)` spec) with the rows `constraints` at `(t, q, qd)`.
#[pyfunction]
#[pyo3(signature = (model, q, qd, drive, constraints, t=0.0, stabilization=0.0))]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
pub(crate) fn law_dynamics_derivatives<'py>(
    py: Python<'py>,
    model: PyRef<'py, PyModel>,
    q: &Bound<'py, PyAny>,
    qd: &Bound<'py, PyAny>,
    drive: &Bound<'py, PyAny>,
    constraints: &Bound<'py, PyAny>,
    t: f64,
    stabilization: f64,
) -> PyResult<(
    Arr<'py>,
    Arr<'py>,
    Arr<'py>,
    Arr<'py>,
    Arr<'py>,
    Arr<'py>,
    Arr<'py>,
    Arr<'py>,
)> {
    guarded(|| {
        if !t.is_finite() {
            return Err(arg_error("t", "must be finite"));
        }
        if !(stabilization.is_finite() && stabilization >= 0.0) {
            return Err(arg_error("stabilization", "must be finite and >= 0"));
        }
        let set = parse_constraints(Some(constraints))?;
        let law = parse_drive(drive)?;
        if !matches!(law, Torques::ToeForce(_)) {
            return Err(arg_error(
                "drive",
                "must be a toe-force law (flexspine.stance.stance_drive or a take-off plan's drive())",
            ));
        }
        let (qa, va) = (
            StateArg::new("q", q, &[NQ])?,
            StateArg::new("qd", qd, &[NQ])?,
        );
        let batch = common_batch(&[&qa, &va])?;
        let (qs, vs) = (qa.slice()?, va.slice()?);
        let n = batch.unwrap_or(1);
        let m = &model.inner;
        let mut out: [Vec<f64>; 8] = Default::default();
        let res = py.allow_threads(|| -> flexspine_core::error::Result<()> {
            for k in 0..n {
                let q = VecQ::from_column_slice(&qs[k * NQ..(k + 1) * NQ]);
                let qd = VecQ::from_column_slice(&vs[k * NQ..(k + 1) * NQ]);
                let d = core_law(m, &set, &law, t, &q, &qd, stabilization).map_err(|e| {
                    Error::InRow {
                        row: k,
                        error: Box::new(e),
                    }
                })?;
                out[0].extend(d.u.iter());
                out[1].extend(d.qdd.iter());
                // row-major blocks
                for i in 0..NU {
                    out[2].extend((0..NQ).map(|j| d.du_dq[(i, j)]));
                    out[3].extend((0..NQ).map(|j| d.du_dqd[(i, j)]));
                }
                for i in 0..NQ {
                    out[4].extend((0..NQ).map(|j| d.dqdd_dq[(i, j)]));
                    out[5].extend((0..NQ).map(|j| d.dqdd_dqd[(i, j)]));
                }
                out[6].extend(d.du_dt.iter());
                out[7].extend(d.dqdd_dt.iter());
            }
            Ok(())
        });
        res.map_err(|e| to_py_rows(py, e, batch))?;
        if out.iter().flatten().any(|v| !v.is_finite()) {
            return Err(arg_error(
                "q",
                "the law's dynamics or their derivatives are not finite at this state",
            ));
        }
        let tails: [&[usize]; 8] = [
            &[NU],
            &[NQ],
            &[NU, NQ],
            &[NU, NQ],
            &[NQ, NQ],
            &[NQ, NQ],
            &[NU],
            &[NQ],
        ];
        let mut arrs = Vec::with_capacity(8);
        for (v, tail) in out.into_iter().zip(tails) {
            arrs.push(to_numpy(py, batch, tail, v)?);
        }
        let mut it = arrs.into_iter();
        let mut next = || it.next().expect("eight outputs");
        Ok((
            next(),
            next(),
            next(),
            next(),
            next(),
            next(),
            next(),
            next(),
        ))
    })
}
