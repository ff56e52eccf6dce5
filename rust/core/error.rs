//! One error type for the whole core. The Python binding maps each variant to a
//! Python exception in one place (`rust/python/src/errors.rs`).

use std::fmt;

/// Everything that can go wrong in the core. No function of the crate panics on
/// user input: it returns one of these instead.
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// A robot parameter is out of its valid range (`name` is the paper's symbol).
    InvalidParameter {
        /// Parameter name, e.g. `"m_bB"`.
        name: &'static str,
        /// The offending value.
        value: f64,
        /// The valid range, in words, e.g. `"a positive finite number"`.
        expected: &'static str,
    },
    /// A function argument is malformed (length, finiteness, ordering, index).
    InvalidArgument {
        /// Argument name, e.g. `"q"`.
        name: String,
        /// What was wrong and what was expected.
        message: String,
    },
    /// A constraint set is malformed (unknown toe or joint, the same toe or joint twice, too many rows).
    InvalidConstraint(String),
    /// The constraint rows are linearly dependent (redundant or inconsistent) at this state.
    SingularConstraints(String),
    /// The integration produced a non-finite state (e.g. a torque table that makes the model blow up).
    Diverged {
        /// Time at which the state stopped being finite.
        t: f64,
    },
    /// A state does not satisfy the constraint rows it is given (the start state of a
    /// simulation, or the state of a constrained evaluation).
    ConstraintViolated {
        /// What was checked, e.g. `"q0"` or `"qd0"`.
        what: &'static str,
        /// The violated row, described ("row 2 (ToeContact BR, x)").
        row: String,
        /// `Phi` (positions) or `dPhi/dt` (velocities) of that row.
        error: f64,
        /// The tolerance it exceeds.
        tolerance: f64,
    },
    /// A simulation could not be continued: the projection onto the constraints did
    /// not converge, or the energy balance / the state range shows it diverging.
    Unstable {
        /// Time at which the run was stopped \[s\].
        t: f64,
        /// What happened and what to do.
        message: String,
    },
    /// An output (or a record) could not be allocated.
    OutOfMemory {
        /// What was being allocated.
        what: &'static str,
        /// Its size \[bytes\].
        bytes: f64,
    },
    /// The result of a computation is not finite although every input is: the inputs
    /// are too large for float64 arithmetic.
    NonFinite {
        /// Which computation.
        what: &'static str,
        /// The first non-finite entry of the result.
        entry: usize,
    },
    /// An error of one row of a stack of states.
    InRow {
        /// The row (state index in the stack).
        row: usize,
        /// The row's error.
        error: Box<Error>,
    },
}

impl Error {
    pub(crate) fn arg(name: impl Into<String>, message: impl Into<String>) -> Self {
        Error::InvalidArgument { name: name.into(), message: message.into() }
    }

    /// The error of a single row, without the [`Error::InRow`] wrapper(s).
    pub fn innermost(&self) -> &Error {
        match self {
            Error::InRow { error, .. } => error.innermost(),
            e => e,
        }
    }
}

/// An empty vector with room for `len` elements, or [`Error::OutOfMemory`] (instead of
/// the process abort of a failed allocation).
pub fn try_vec<T>(len: usize, what: &'static str) -> Result<Vec<T>> {
    let mut v = Vec::new();
    v.try_reserve_exact(len)
        .map_err(|_| Error::OutOfMemory { what, bytes: len as f64 * std::mem::size_of::<T>() as f64 })?;
    Ok(v)
}

/// `Err(NonFinite)` if an entry of the result `x` is not finite.
#[inline]
pub fn check_result(what: &'static str, x: &[f64]) -> Result<()> {
    // the sum is non-finite iff some entry is (or the sum overflows, which is as bad)
    if x.iter().sum::<f64>().is_finite() {
        return Ok(());
    }
    match x.iter().position(|v| !v.is_finite()) {
        Some(entry) => Err(Error::NonFinite { what, entry }),
        None => Ok(()),
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::InvalidParameter { name, value, expected } => {
                write!(f, "robot parameter {name} = {} is invalid: expected {expected}", number(*value))
            }
            Error::InvalidArgument { name, message } => write!(f, "argument {name}: {message}"),
            Error::InvalidConstraint(m) => write!(f, "invalid constraint set: {m}"),
            Error::SingularConstraints(m) => write!(
                f,
                "singular constraint set (redundant or inconsistent rows): {m}"
            ),
            Error::Diverged { t } => write!(
                f,
                "simulation diverged: the state became non-finite at t = {t:.6} s"
            ),
            Error::ConstraintViolated { what, row, error, tolerance } => write!(
                f,
                "{what} does not satisfy the constraints: {row} is off by {error:.3e} (tolerance {tolerance:.1e}); \
                 start from a state on the constraints (e.g. hold a toe where it stands, lock a joint at its \
                 angle, start a trajectory at q0; for velocities apply Robot.impact first)"
            ),
            Error::Unstable { t, message } => write!(f, "simulation stopped at t = {t:.6} s: {message}"),
            Error::OutOfMemory { what, bytes } => {
                write!(f, "cannot allocate the {what} ({:.2} GB)", bytes / 1e9)
            }
            Error::NonFinite { what, entry } => write!(
                f,
                "{what}: entry {entry} of the result is not finite although every input is; \
                 the inputs are too large for float64 arithmetic"
            ),
            Error::InRow { row, error } => write!(f, "state {row}: {error}"),
        }
    }
}

impl std::error::Error for Error {}

/// `v` in plain notation when moderate, else in scientific notation (`1e308`, not 309 digits).
pub fn number(v: f64) -> String {
    if v == 0.0 || !v.is_finite() || (1e-4..1e6).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// Result alias of the core.
pub type Result<T> = std::result::Result<T, Error>;

/// Check that every entry of `x` is finite; the error names the argument.
pub(crate) fn check_finite(name: &str, x: &[f64]) -> Result<()> {
    match x.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(Error::arg(
            name,
            format!("entry {i} is {} (every entry must be finite)", x[i]),
        )),
    }
}
