//! One error type for the crate. Bad user input, bad parameters and failed training are kept
//! apart (linfa's `param_guard` spirit): a caller can tell "you asked for something invalid"
//! from "the algorithm did not work", and "this representation cannot do that" from "this task
//! is outside the family's task class". Parameter faults ([`ParamError`]) and map faults
//! ([`MapError`]) stay typed inside [`Error`].
//!
//! This module and [`crate::params`] import nothing else of the crate.

use crate::params::{ParamError, ParamKind};
use std::fmt;

#[derive(Debug)]
pub enum Error {
    /// A user-supplied file or value is malformed; the message names the file, line and field.
    Input(String),
    /// A hyper-parameter is invalid: where the value was given (a profile file and line, a
    /// `--set`; empty when not known), the profile section (or command) it belongs to (empty
    /// when the caller did not say), the field, what is wrong.
    Param {
        origin: String,
        section: String,
        field: String,
        kind: ParamKind,
    },
    /// A malformed map; `origin` says where its text came from (a file, `--map ...`), empty for
    /// a string.
    Map { origin: String, error: MapError },
    /// Training or inference ran but failed (divergence, a solver that did not converge, ...).
    Failed(String),
    /// What was asked is not something this code does: a representation lacks the capability
    /// an inference phase needs, or a case is not implemented.
    Unsupported(String),
    /// The task lies outside the class of tasks the family is defined for (a goal-conditioned
    /// family and a dense-reward task); the row reports it instead of a score.
    OutsideTaskClass(String),
    /// Reading or writing a file failed.
    Io { path: String, msg: String },
}

impl Error {
    /// A parameter fault stated in words, for a command or section that checks by hand.
    pub fn param(section: &str, field: &str, msg: impl Into<String>) -> Self {
        ParamError::invalid(field, msg).in_section(section)
    }
    pub fn io(path: impl AsRef<std::path::Path>, e: impl fmt::Display) -> Self {
        Error::Io {
            path: path.as_ref().display().to_string(),
            msg: e.to_string(),
        }
    }
    /// A parameter fault whose section is not yet known, placed in `section`; any other error
    /// unchanged.
    pub fn placed(self, section: &str) -> Self {
        match self {
            Error::Param {
                origin,
                section: s,
                field,
                kind,
            } if s.is_empty() => Error::Param {
                origin,
                section: section.to_string(),
                field,
                kind,
            },
            other => other,
        }
    }
    /// Whether the fault is in what the user gave (input, parameters, a map): exit code 2.
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            Error::Input(_) | Error::Param { .. } | Error::Map { .. }
        )
    }
}

impl ParamError {
    /// The fault, placed at `origin` (a profile file and line, a `--set`) in `section`.
    pub fn at(self, origin: impl Into<String>, section: &str) -> Error {
        Error::Param {
            origin: origin.into(),
            section: section.to_string(),
            field: self.field,
            kind: self.kind,
        }
    }

    /// The fault, placed in `section` (a profile section or a command).
    pub fn in_section(self, section: &str) -> Error {
        self.at("", section)
    }
}

impl MapError {
    /// The fault, placed at `origin` (a file, `--map ...`).
    pub fn at(self, origin: impl Into<String>) -> Error {
        Error::Map {
            origin: origin.into(),
            error: self,
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Input(m) => write!(f, "invalid input: {m}"),
            Error::Param {
                origin,
                section,
                field,
                kind,
            } => match (origin.is_empty(), section.is_empty()) {
                (false, _) => write!(
                    f,
                    "invalid parameter: {origin}: [{section}] {field}: {kind}"
                ),
                (true, false) => write!(f, "invalid parameter {section}.{field}: {kind}"),
                (true, true) => write!(f, "invalid parameter {field}: {kind}"),
            },
            Error::Map { origin, error } if origin.is_empty() => {
                write!(f, "invalid input: {error}")
            }
            Error::Map { origin, error } => write!(f, "invalid input: {origin}: {error}"),
            Error::Failed(m) => write!(f, "failed: {m}"),
            Error::Unsupported(m) => write!(f, "unsupported: {m}"),
            Error::OutsideTaskClass(m) => write!(f, "outside the task class: {m}"),
            Error::Io { path, msg } => write!(f, "{path}: {msg}"),
        }
    }
}
impl std::error::Error for Error {}

/// A parameter fault whose section the caller did not give.
impl From<ParamError> for Error {
    fn from(e: ParamError) -> Self {
        e.in_section("")
    }
}

/// A map fault whose origin the caller did not give (a map string).
impl From<MapError> for Error {
    fn from(e: MapError) -> Self {
        e.at("")
    }
}

pub type Result<T> = std::result::Result<T, Error>;

/// Checks that a discount lies in (0, 1) (section `mdp`, field `gamma`).
pub fn check_gamma(gamma: f64) -> Result<()> {
    crate::params::discount("gamma", gamma).map_err(|e| e.in_section("mdp"))
}

/// A malformed map: what is wrong and where (1-based row and column of the map text).
#[derive(Debug, Clone, PartialEq)]
pub enum MapError {
    Empty,
    /// The text starts with a blank line (a map starts with its first row).
    LeadingBlank,
    Ragged {
        row: usize,
        len: usize,
        expected: usize,
    },
    UnknownChar {
        row: usize,
        col: usize,
        ch: char,
    },
    NoFreeCell,
    /// More than `limit` cells.
    TooLarge {
        rows: usize,
        cols: usize,
        limit: usize,
    },
    TwoStarts {
        row: usize,
        col: usize,
    },
    FreeOnBorder {
        row: usize,
        col: usize,
    },
}

impl fmt::Display for MapError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MapError::Empty => write!(f, "map is empty"),
            MapError::LeadingBlank => write!(
                f,
                "map row 1 is blank: a map starts with its first row of walls (remove the leading blank lines)"
            ),
            MapError::Ragged { row, len, expected } => write!(
                f,
                "map row {row} has {len} characters, expected {expected} (rows must all have the same length)"
            ),
            MapError::UnknownChar { row, col, ch } => write!(
                f,
                "map row {row}, column {col}: unknown character {ch:?} (use '#' for a wall, ' ' or '.' for a free cell, 'T' for a terminal cell, 'S' for the start)"
            ),
            MapError::TwoStarts { row, col } => write!(
                f,
                "map row {row}, column {col}: a second start cell 'S' (at most one)"
            ),
            MapError::NoFreeCell => write!(f, "map has no free cell"),
            MapError::TooLarge { rows, cols, limit } => write!(
                f,
                "map is {rows}x{cols} = {} cells, more than the limit of {limit} cells",
                rows.saturating_mul(*cols)
            ),
            MapError::FreeOnBorder { row, col } => write!(
                f,
                "map row {row}, column {col}: free cell on the border (the map must be enclosed by walls)"
            ),
        }
    }
}
impl std::error::Error for MapError {}
