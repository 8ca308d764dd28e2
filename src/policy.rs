//! Policies over a tabular MDP: an `S x A` matrix of action probabilities (rows are
//! distributions). Helpers to build uniform and greedy policies and to read a policy file: a
//! CSV (see [`read_csv`]) or an NPY array of shape `(S, 5)` (see [`read_npy`]).

use crate::env::{GridWorld, N_ACTIONS};
use crate::error::{Error, Result};
use crate::io::CsvReader;
use faer::Mat;
use std::path::Path;

/// `S x A` action probabilities.
pub type Policy = Mat<f64>;

/// The uniform policy.
pub fn uniform(env: &GridWorld) -> Policy {
    Mat::from_fn(env.n_states(), N_ACTIONS, |_, _| 1.0 / N_ACTIONS as f64)
}

/// Index of the first maximum of a row (deterministic tie-break: the lowest action index).
pub fn argmax(values: impl IntoIterator<Item = f64>) -> usize {
    let mut best = (0, f64::NEG_INFINITY);
    for (i, v) in values.into_iter().enumerate() {
        if v > best.1 {
            best = (i, v);
        }
    }
    best.0
}

/// The deterministic greedy policy of an `S x A` table of action values.
pub fn greedy(q: &Mat<f64>) -> Policy {
    let mut pi = Mat::zeros(q.nrows(), q.ncols());
    for s in 0..q.nrows() {
        let a = argmax((0..q.ncols()).map(|a| q[(s, a)]));
        pi[(s, a)] = 1.0;
    }
    pi
}

/// A deterministic policy from one action per state.
pub fn from_actions(actions: &[usize]) -> Policy {
    let mut pi = Mat::zeros(actions.len(), N_ACTIONS);
    for (s, &a) in actions.iter().enumerate() {
        pi[(s, a)] = 1.0;
    }
    pi
}

/// Checks shape and that every row is a distribution (entries in [0, 1], sum 1 within 1e-6).
pub fn validate(env: &GridWorld, pi: &Policy, origin: &str) -> Result<()> {
    if pi.nrows() != env.n_states() || pi.ncols() != N_ACTIONS {
        return Err(Error::Input(format!(
            "{origin}: policy has shape {}x{}, expected {}x{}",
            pi.nrows(),
            pi.ncols(),
            env.n_states(),
            N_ACTIONS
        )));
    }
    for s in 0..pi.nrows() {
        match row_fault((0..N_ACTIONS).map(|a| pi[(s, a)])) {
            Some(RowFault::OutOfRange { action, p }) => {
                return Err(Error::Input(format!(
                    "{origin}: state {s}, action {action}: probability {} is not in [0, 1]",
                    short(p)
                )));
            }
            Some(RowFault::Sum(sum)) => {
                return Err(Error::Input(format!(
                    "{origin}: state {s}: probabilities sum to {}, not 1",
                    short(sum)
                )));
            }
            None => {}
        }
    }
    Ok(())
}

/// What is wrong with one state's action probabilities, if anything.
enum RowFault {
    /// The first entry outside `[0, 1]` (or not finite).
    OutOfRange { action: usize, p: f64 },
    /// Entries in range that do not sum to 1 within `1e-6`.
    Sum(f64),
}

fn row_fault(row: impl Iterator<Item = f64>) -> Option<RowFault> {
    let mut sum = 0.0;
    for (action, p) in row.enumerate() {
        if !(p.is_finite() && (0.0..=1.0).contains(&p)) {
            return Some(RowFault::OutOfRange { action, p });
        }
        sum += p;
    }
    ((sum - 1.0).abs() > 1e-6).then_some(RowFault::Sum(sum))
}

/// A number for an error message: exponent notation outside `[1e-4, 1e6)` (so `1e308` is not
/// printed with 309 digits).
fn short(x: f64) -> String {
    if x.is_finite() && x != 0.0 && !(1e-4..1e6).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// Reads a policy CSV: an optional header line (`s,0,1,2,3,4`), then one row per state with
/// the state index and its 5 action probabilities, in state order. Read faults are input
/// errors naming the file.
pub fn read_csv(env: &GridWorld, path: &Path) -> Result<Policy> {
    let text = crate::io::read_text(path)?;
    parse_csv(env, &text, &path.display().to_string())
}

/// The policy named on the command line: `uniform`, the path of a policy NPY file (name
/// ending in `.npy`, [`read_npy`]) or of a policy CSV ([`read_csv`]).
pub fn load(env: &GridWorld, which: &str) -> Result<Policy> {
    if which == "uniform" {
        Ok(uniform(env))
    } else if which.to_ascii_lowercase().ends_with(".npy") {
        read_npy(env, Path::new(which))
    } else {
        read_csv(env, Path::new(which))
    }
}

/// Reads a policy NPY file: an array of shape `(S, 5)`, row `s` the action probabilities of
/// state `s` (any dtype [`crate::npy`] reads). Errors name the file.
pub fn read_npy(env: &GridWorld, path: &Path) -> Result<Policy> {
    let array = crate::npy::read(path)?;
    let origin = path.display().to_string();
    if array.shape != [env.n_states(), N_ACTIONS] {
        return Err(Error::Input(format!(
            "{origin}: policy array has shape {}, expected ({}, {N_ACTIONS}) (one row per state, one column per action)",
            array.shape_text(),
            env.n_states()
        )));
    }
    let pi = from_rows(env.n_states(), &array.data);
    validate(env, &pi, &origin)?;
    Ok(pi)
}

/// The `n x A` policy whose row `s` is `data[s * A..(s + 1) * A]` (C order); not validated.
pub fn from_rows(n: usize, data: &[f64]) -> Policy {
    Mat::from_fn(n, N_ACTIONS, |s, a| data[s * N_ACTIONS + a])
}

/// Parses policy-CSV text (see [`read_csv`]); `origin` names the source in errors. A
/// byte-order mark and CRLF line ends are tolerated; more state rows than the map has
/// states is an error.
pub fn parse_csv(env: &GridWorld, text: &str, origin: &str) -> Result<Policy> {
    let reader = CsvReader::new(origin);
    let mut pi = Mat::zeros(env.n_states(), N_ACTIONS);
    let mut next_state = 0;
    for rec in reader.rows(text.as_bytes()) {
        let rec = rec?;
        let line_no = rec.line;
        let fields = rec.fields();
        if line_no == 1 && fields[0].parse::<f64>().is_err() {
            continue; // header
        }
        if fields.len() != N_ACTIONS + 1 {
            return Err(Error::Input(format!(
                "{origin}, line {line_no}: {} fields, expected {} (state, then {N_ACTIONS} probabilities)",
                fields.len(),
                N_ACTIONS + 1
            )));
        }
        let s: usize = fields[0].parse().map_err(|_| {
            Error::Input(format!(
                "{origin}, line {line_no}, field 1: state {:?} is not an integer",
                fields[0]
            ))
        })?;
        if s >= env.n_states() {
            return Err(Error::Input(format!(
                "{origin}, line {line_no}, field 1: state {s}, but the map has only {} states (0..{})",
                env.n_states(),
                env.n_states() - 1
            )));
        }
        if s != next_state {
            return Err(Error::Input(format!(
                "{origin}, line {line_no}, field 1: state {s}, expected {next_state} (rows in state order)"
            )));
        }
        for a in 0..N_ACTIONS {
            let v: f64 = fields[a + 1].parse().map_err(|_| {
                Error::Input(format!(
                    "{origin}, line {line_no}, field {}: {:?} is not a number",
                    a + 2,
                    fields[a + 1]
                ))
            })?;
            pi[(s, a)] = v;
        }
        match row_fault((0..N_ACTIONS).map(|a| pi[(s, a)])) {
            Some(RowFault::OutOfRange { action, p }) => {
                return Err(Error::Input(format!(
                    "{origin}, line {line_no}, field {}: probability {} (state {s}, action {action}) is not in [0, 1]",
                    action + 2,
                    short(p)
                )));
            }
            Some(RowFault::Sum(sum)) => {
                return Err(Error::Input(format!(
                    "{origin}, line {line_no}: the probabilities of state {s} sum to {}, not 1",
                    short(sum)
                )));
            }
            None => {}
        }
        next_state += 1;
    }
    if next_state != env.n_states() {
        return Err(Error::Input(format!(
            "{origin}: {next_state} state rows, expected {}",
            env.n_states()
        )));
    }
    // Every row was checked at its line and the shape is the map's: nothing left to validate.
    Ok(pi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_name_the_physical_line_past_blank_lines_and_crlf() {
        let env = GridWorld::from_map_str("#####\n#   #\n#####").unwrap();
        let mut text = String::from("s,0,1,2,3,4\r\n\r\n");
        for s in 0..env.n_states() {
            text.push_str(&format!("{s},0.2,0.2,0.2,0.2,0.2\r\n"));
        }
        assert!(parse_csv(&env, &text, "p.csv").is_ok());
        // Line 3 holds state 0; break state 2 (line 5).
        let bad = text.replacen("\n2,0.2,", "\n2,x,", 1);
        let e = parse_csv(&env, &bad, "p.csv").unwrap_err().to_string();
        assert!(e.contains("p.csv, line 5, field 2"), "{e}");
        // Out-of-range and non-normalised rows name their line; a huge value stays short.
        let huge = text.replacen("\n2,0.2,", "\n2,1e308,", 1);
        let e = parse_csv(&env, &huge, "p.csv").unwrap_err().to_string();
        assert!(
            e.contains("p.csv, line 5, field 2: probability 1e308"),
            "{e}"
        );
        assert!(e.len() < 200, "{e}");
        let unnormalised = text.replacen("\n3,0.2,", "\n3,0.3,", 1);
        let e = parse_csv(&env, &unnormalised, "p.csv")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("p.csv, line 6: the probabilities of state 3 sum to"),
            "{e}"
        );
    }
}
