//! The one place where core errors become Python exceptions.
//!
//! | core `Error` | Python exception |
//! |---|---|
//! | `InvalidParameter`, `InvalidArgument` | `ValueError` |
//! | `InvalidConstraint`, `SingularConstraints` | `flexspine.ConstraintError` (a `ValueError`) |
//! | `Diverged` | `flexspine.SimulationError` (a `RuntimeError`) |

use flexspine_core::Error;
use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::PyErr;

create_exception!(
    _core,
    ConstraintError,
    PyValueError,
    "A constraint set is malformed, redundant or inconsistent."
);
create_exception!(
    _core,
    SimulationError,
    PyRuntimeError,
    "A simulation could not be continued (the state became non-finite)."
);

/// Map a core error to the Python exception the package documents.
pub fn to_py(e: Error) -> PyErr {
    let msg = e.to_string();
    match e {
        Error::InvalidParameter { .. } | Error::InvalidArgument { .. } => PyValueError::new_err(msg),
        Error::InvalidConstraint(_) | Error::SingularConstraints(_) => ConstraintError::new_err(msg),
        Error::Diverged { .. } => SimulationError::new_err(msg),
    }
}

/// `ValueError` naming an argument.
pub fn arg_error(name: &str, message: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(format!("argument {name}: {message}"))
}
