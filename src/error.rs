//! One error type for the crate. Bad user input, bad parameters and failed training are kept
//! apart (linfa's `param_guard` spirit): a caller can tell "you asked for something invalid"
//! from "the algorithm did not work".

use std::fmt;

#[derive(Debug)]
pub enum Error {
    /// A user-supplied file or value is malformed; the message names the file, line and field.
    Input(String),
    /// A hyper-parameter is invalid: which learner or phase, which field, why.
    Param {
        owner: String,
        field: String,
        msg: String,
    },
    /// Training or inference ran but failed (divergence, a solver that did not converge, ...).
    Failed(String),
    /// A representation lacks the capability an inference phase needs.
    Unsupported(String),
    /// Reading or writing a file failed.
    Io { path: String, msg: String },
}

impl Error {
    pub fn param(owner: &str, field: &str, msg: impl Into<String>) -> Self {
        Error::Param {
            owner: owner.to_string(),
            field: field.to_string(),
            msg: msg.into(),
        }
    }
    pub fn io(path: impl AsRef<std::path::Path>, e: impl fmt::Display) -> Self {
        Error::Io {
            path: path.as_ref().display().to_string(),
            msg: e.to_string(),
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Input(m) => write!(f, "invalid input: {m}"),
            Error::Param { owner, field, msg } => {
                write!(f, "invalid parameter {owner}.{field}: {msg}")
            }
            Error::Failed(m) => write!(f, "failed: {m}"),
            Error::Unsupported(m) => write!(f, "unsupported: {m}"),
            Error::Io { path, msg } => write!(f, "{path}: {msg}"),
        }
    }
}
impl std::error::Error for Error {}

impl From<crate::env::MapError> for Error {
    fn from(e: crate::env::MapError) -> Self {
        Error::Input(e.to_string())
    }
}

pub type Result<T> = std::result::Result<T, Error>;

/// Checks that a discount lies in (0, 1).
pub fn check_gamma(gamma: f64) -> Result<()> {
    if gamma.is_finite() && gamma > 0.0 && gamma < 1.0 {
        Ok(())
    } else {
        Err(Error::param(
            "mdp",
            "gamma",
            format!("must lie in (0, 1), got {gamma}"),
        ))
    }
}
