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
}

impl Error {
    pub(crate) fn arg(name: impl Into<String>, message: impl Into<String>) -> Self {
        Error::InvalidArgument { name: name.into(), message: message.into() }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::InvalidParameter { name, value, expected } => {
                write!(f, "robot parameter {name} = {value} is invalid: expected {expected}")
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
        }
    }
}

impl std::error::Error for Error {}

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
