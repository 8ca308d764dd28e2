//! Checked hyper-parameters (linfa's `ParamGuard` idea): a params type states its rules once in
//! [`ParamGuard::validate`], built from the reusable checks below, and a fault is a typed
//! [`ParamError`] naming the field and what is wrong with it.
//!
//! A params type does not know which profile section it was read from: the caller that does
//! (the registry, the profile, a command) places the error with [`ParamError::in_section`] or
//! [`crate::profile::Profile::param_error`] (file, line, section and key). A nested params
//! table (`[dqn.q]`) reports its fields under its key with [`ParamError::within`].
//!
//! This module sits beside the error type and imports nothing of the crate.

use std::fmt;

/// A hyper-parameter fault: the field (a key of the params' section, `q.steps` for a nested
/// table) and what is wrong with its value.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamError {
    pub field: String,
    pub kind: ParamKind,
}

/// What is wrong with a value.
#[derive(Clone, Debug, PartialEq)]
pub enum ParamKind {
    /// A count or size below its minimum.
    BelowMin { min: usize, got: usize },
    /// A size above the limit the crate supports.
    AboveMax { max: usize, got: usize },
    /// A list of layer widths holding a zero.
    ZeroWidth { got: Vec<usize> },
    /// A real number outside its range (NaN and infinities are outside every range).
    OutOfRange { range: Range, got: f64 },
    /// Any other rule, stated in words.
    Invalid(String),
}

/// A real interval `lo..hi` with open or closed ends (`hi = +inf` for a half line).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Range {
    pub lo: f64,
    pub hi: f64,
    pub lo_open: bool,
    pub hi_open: bool,
}

impl Range {
    /// (0, +inf): a positive finite number.
    pub const POSITIVE: Range = Range::new(0.0, f64::INFINITY, true, true);
    /// [0, +inf): a non-negative finite number.
    pub const NON_NEGATIVE: Range = Range::new(0.0, f64::INFINITY, false, true);
    /// [0, 1]: a probability.
    pub const UNIT: Range = Range::new(0.0, 1.0, false, false);
    /// (0, 1): a discount, an expectile.
    pub const OPEN_UNIT: Range = Range::new(0.0, 1.0, true, true);
    /// (0, 1]: a step size of an average (Polyak's tau, a learning-rate fraction).
    pub const STEP: Range = Range::new(0.0, 1.0, true, false);

    pub const fn new(lo: f64, hi: f64, lo_open: bool, hi_open: bool) -> Self {
        Range {
            lo,
            hi,
            lo_open,
            hi_open,
        }
    }

    /// Whether `x` is finite and inside the interval.
    pub fn contains(&self, x: f64) -> bool {
        x.is_finite()
            && if self.lo_open {
                x > self.lo
            } else {
                x >= self.lo
            }
            && if self.hi_open {
                x < self.hi
            } else {
                x <= self.hi
            }
    }
}

impl fmt::Display for Range {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.hi == f64::INFINITY {
            let op = if self.lo_open { ">" } else { ">=" };
            write!(f, "be finite and {op} {}", self.lo)
        } else {
            let l = if self.lo_open { '(' } else { '[' };
            let r = if self.hi_open { ')' } else { ']' };
            write!(f, "lie in {l}{}, {}{r}", self.lo, self.hi)
        }
    }
}

impl fmt::Display for ParamKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamKind::BelowMin { min, got } => write!(f, "must be at least {min}, got {got}"),
            ParamKind::AboveMax { max, got } => {
                write!(f, "{got} is above the limit of {max}")
            }
            ParamKind::ZeroWidth { got } => {
                write!(f, "every width must be at least 1, got {got:?}")
            }
            ParamKind::OutOfRange { range, got } => write!(f, "must {range}, got {got}"),
            ParamKind::Invalid(why) => write!(f, "{why}"),
        }
    }
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.field, self.kind)
    }
}

impl std::error::Error for ParamError {}

impl ParamError {
    pub fn new(field: &str, kind: ParamKind) -> Self {
        ParamError {
            field: field.to_string(),
            kind,
        }
    }

    /// A fault stated in words.
    pub fn invalid(field: &str, why: impl Into<String>) -> Self {
        Self::new(field, ParamKind::Invalid(why.into()))
    }

    /// The same fault, reported under the nested table `key` (`q` makes `steps` `q.steps`).
    pub fn within(self, key: &str) -> Self {
        ParamError {
            field: format!("{key}.{}", self.field),
            kind: self.kind,
        }
    }
}

/// Params that check themselves before anything is built from them.
pub trait ParamGuard {
    /// The first fault, by field, or `Ok` when every field is valid.
    fn validate(&self) -> Result<(), ParamError>;
}

/// `v >= min`.
pub fn at_least(field: &str, v: usize, min: usize) -> Result<(), ParamError> {
    if v >= min {
        Ok(())
    } else {
        Err(ParamError::new(field, ParamKind::BelowMin { min, got: v }))
    }
}

/// A count: `v >= 1`.
pub fn count(field: &str, v: usize) -> Result<(), ParamError> {
    at_least(field, v, 1)
}

/// A minibatch gradient phase: `steps >= 1`, `batch >= 1` and `lr > 0` (in that order).
pub fn minibatch(steps: usize, batch: usize, lr: f64) -> Result<(), ParamError> {
    count("steps", steps)?;
    count("batch", batch)?;
    positive("lr", lr)
}

/// Trajectory sampling for a multi-step objective: offsets up to `k_max >= 1` inside `walks >= 1`
/// random walks of `walk_len >= k_max` steps (in that order).
pub fn walks(k_max: usize, walks: usize, walk_len: usize) -> Result<(), ParamError> {
    count("k_max", k_max)?;
    count("walks", walks)?;
    at_least("walk_len", walk_len, k_max)
}

/// A bounded size: `min <= v <= max`.
pub fn size(field: &str, v: usize, min: usize, max: usize) -> Result<(), ParamError> {
    at_least(field, v, min)?;
    if v > max {
        return Err(ParamError::new(field, ParamKind::AboveMax { max, got: v }));
    }
    Ok(())
}

/// Layer widths: every width `>= 1` (an empty list is a network without hidden layers).
pub fn widths(field: &str, w: &[usize]) -> Result<(), ParamError> {
    if w.contains(&0) {
        return Err(ParamError::new(
            field,
            ParamKind::ZeroWidth { got: w.to_vec() },
        ));
    }
    Ok(())
}

/// `x` finite and inside `range`.
pub fn in_range(field: &str, x: f64, range: Range) -> Result<(), ParamError> {
    if range.contains(x) {
        Ok(())
    } else {
        Err(ParamError::new(
            field,
            ParamKind::OutOfRange { range, got: x },
        ))
    }
}

/// Finite and `> 0`.
pub fn positive(field: &str, x: f64) -> Result<(), ParamError> {
    in_range(field, x, Range::POSITIVE)
}

/// Finite and `>= 0`.
pub fn non_negative(field: &str, x: f64) -> Result<(), ParamError> {
    in_range(field, x, Range::NON_NEGATIVE)
}

/// In `[0, 1]`.
pub fn unit_interval(field: &str, x: f64) -> Result<(), ParamError> {
    in_range(field, x, Range::UNIT)
}

/// In `(0, 1]` (Polyak's tau and other averaging steps).
pub fn step(field: &str, x: f64) -> Result<(), ParamError> {
    in_range(field, x, Range::STEP)
}

/// A discount: in `(0, 1)`.
pub fn discount(field: &str, g: f64) -> Result<(), ParamError> {
    in_range(field, g, Range::OPEN_UNIT)
}

/// A learning rate `lr > 0` and, when the schedule decays, its final value in `(0, lr]`
/// (fields `lr` and `lr_final`).
pub fn lr(lr: f64, lr_final: Option<f64>) -> Result<(), ParamError> {
    positive("lr", lr)?;
    match lr_final {
        Some(f) => in_range("lr_final", f, Range::new(0.0, lr, true, false)),
        None => Ok(()),
    }
}

/// A family's own TD discount, when it has one (field `train_gamma`): in `(0, 1)`.
pub fn train_gamma(g: Option<f64>) -> Result<(), ParamError> {
    g.map_or(Ok(()), |g| discount("train_gamma", g))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checks_accept_their_range_and_name_the_field() {
        assert!(count("steps", 1).is_ok());
        let e = count("steps", 0).unwrap_err();
        assert_eq!(e.to_string(), "steps: must be at least 1, got 0");
        assert!(size("d", 64, 1, 64).is_ok());
        assert_eq!(
            size("d", 65, 1, 64).unwrap_err().to_string(),
            "d: 65 is above the limit of 64"
        );
        assert!(widths("hidden", &[]).is_ok());
        assert!(widths("hidden", &[8, 0]).is_err());
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(positive("lr", bad).is_err(), "{bad}");
        }
        assert!(non_negative("ridge", 0.0).is_ok());
        assert!(unit_interval("p", 1.0).is_ok() && unit_interval("p", 1.1).is_err());
        assert!(step("tau", 1.0).is_ok() && step("tau", 0.0).is_err());
        assert!(discount("gamma", 0.99).is_ok() && discount("gamma", 1.0).is_err());
        assert_eq!(
            step("tau", 2.0).unwrap_err().to_string(),
            "tau: must lie in (0, 1], got 2"
        );
        assert_eq!(
            positive("lr", -1.0).unwrap_err().to_string(),
            "lr: must be finite and > 0, got -1"
        );
        assert!(lr(1e-3, Some(1e-3)).is_ok());
        assert_eq!(lr(1e-3, Some(1e-2)).unwrap_err().field, "lr_final");
        assert!(train_gamma(None).is_ok() && train_gamma(Some(1.0)).is_err());
        assert_eq!(count("steps", 0).unwrap_err().within("q").field, "q.steps");
    }
}
