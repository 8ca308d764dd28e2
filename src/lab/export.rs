//! `urlab oracle` and `urlab measure`: exact quantities of the MDP as CSV, written atomically.
//!
//! * Oracle: `task,s,a,q_star,optimal`, one line per task, free state and action: `Q*(s,a)`
//!   and whether `a` is optimal (1) or not (0) under the lab's tolerance
//!   ([`exact::optimal_q_and_actions`]).
//! * Measure: `s,a,0,...,S-1`, one line per `(s, a)` (line `s * 5 + a` after the header): the
//!   exact successor measure `M^pi(s, a, .)` over every state.
//!
//! * Map: the ASCII of a map spec (`four-room:N` or a map file), [`GridWorld::to_map_string`].
//!
//! Numbers are written with Rust's shortest round-tripping decimal (`{}`).
//!
//! With `--format npy` ([`Format::Npy`], little-endian `f64`, read by `numpy.load`):
//!
//! * Oracle: `OUT` holds `Q*` of shape `(T, S, 5)` (task, state, action; every state, walls
//!   included) and `OUT` with `.npy` replaced by `.optimal.npy` holds the optimal-action
//!   mask of the same shape as 0.0 / 1.0.
//! * Measure: `OUT` holds `M^pi` of shape `(S * 5, S)`, row `s * 5 + a`.

use crate::env::{GridWorld, N_ACTIONS, Slip};
use crate::error::{Result, check_gamma};
use crate::exact;
use crate::io::{CsvWriter, check_output};
use crate::npy::{self, NpyArray};
use crate::policy::{self, Policy};
use crate::tasks::{self, Suite};
use std::path::Path;

/// The oracle CSV of every task of `suite`.
pub fn oracle_csv(env: &GridWorld, suite: &Suite, gamma: f64) -> Result<CsvWriter> {
    let mut w = CsvWriter::new();
    w.record(["task", "s", "a", "q_star", "optimal"])?;
    for task in &suite.tasks {
        let (q, opt) = exact::optimal_q_and_actions(env, &task.reward, gamma)?;
        for &s in env.free_states() {
            for a in 0..N_ACTIONS {
                w.record([
                    task.name.clone(),
                    s.to_string(),
                    a.to_string(),
                    q[(s, a)].to_string(),
                    (opt[s][a] as u8).to_string(),
                ])?;
            }
        }
    }
    Ok(w)
}

/// An export's file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Csv,
    Npy,
}

impl Format {
    /// `csv` or `npy`.
    pub fn parse(text: &str) -> Result<Format> {
        match text {
            "csv" => Ok(Format::Csv),
            "npy" => Ok(Format::Npy),
            other => Err(crate::error::Error::param(
                "export",
                "format",
                format!("{other:?} is not a format; use csv or npy"),
            )),
        }
    }
}

/// The path of the optimal-action mask beside an oracle NPY file `out`.
pub fn optimal_mask_path(out: &Path) -> std::path::PathBuf {
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let stem = name.strip_suffix(".npy").unwrap_or(&name);
    out.with_file_name(format!("{stem}.optimal.npy"))
}

/// The oracle arrays of `suite`: `Q*` and the optimal-action mask, each `(T, S, 5)`.
pub fn oracle_arrays(env: &GridWorld, suite: &Suite, gamma: f64) -> Result<(NpyArray, NpyArray)> {
    let (mut q_all, mut opt_all) = (Vec::new(), Vec::new());
    for task in &suite.tasks {
        let (q, opt) = exact::optimal_q_and_actions(env, &task.reward, gamma)?;
        for s in 0..env.n_states() {
            for a in 0..N_ACTIONS {
                q_all.push(q[(s, a)]);
                opt_all.push(if opt[s][a] { 1.0 } else { 0.0 });
            }
        }
    }
    let shape = vec![suite.tasks.len(), env.n_states(), N_ACTIONS];
    Ok((
        NpyArray::new(shape.clone(), q_all)?,
        NpyArray::new(shape, opt_all)?,
    ))
}

/// `urlab oracle`: reads the suite `tasks` on the map (the four-room without one) and writes
/// its oracle CSV (or NPY pair, module doc) to `out`. Returns the number of tasks.
pub fn oracle(
    tasks_csv: &Path,
    map: Option<&Path>,
    slip: Slip,
    gamma: f64,
    out: &Path,
    format: Format,
) -> Result<usize> {
    check_output(out)?;
    check_gamma(gamma)?;
    let env = GridWorld::from_map_or_four_room(map)?.with_slip(slip)?;
    let suite = tasks::read_csv(tasks_csv, env.n_states())?.on_map(&env, gamma);
    match format {
        Format::Csv => oracle_csv(&env, &suite, gamma)?.write_to(out)?,
        Format::Npy => {
            let mask_path = optimal_mask_path(out);
            check_output(&mask_path)?;
            let (q, opt) = oracle_arrays(&env, &suite, gamma)?;
            npy::write(out, &q)?;
            npy::write(&mask_path, &opt)?;
        }
    }
    Ok(suite.tasks.len())
}

/// The successor-measure CSV of `pi`.
pub fn measure_csv(env: &GridWorld, pi: &Policy, gamma: f64) -> Result<CsvWriter> {
    let m = exact::successor_measure(env, pi, gamma)?;
    let n = env.n_states();
    let mut w = CsvWriter::new();
    w.record(
        ["s".to_string(), "a".to_string()]
            .into_iter()
            .chain((0..n).map(|j| j.to_string())),
    )?;
    for s in 0..n {
        for a in 0..N_ACTIONS {
            let row = s * N_ACTIONS + a;
            w.record(
                [s.to_string(), a.to_string()]
                    .into_iter()
                    .chain((0..n).map(|j| m[(row, j)].to_string())),
            )?;
        }
    }
    Ok(w)
}

/// `urlab measure`: the successor measure of `which` (`uniform` or a policy CSV,
/// [`policy::load`]) on the map (the four-room without one), written to `out`.
pub fn measure(
    which: &str,
    map: Option<&Path>,
    slip: Slip,
    gamma: f64,
    out: &Path,
    format: Format,
) -> Result<()> {
    check_output(out)?;
    check_gamma(gamma)?;
    let env = GridWorld::from_map_or_four_room(map)?.with_slip(slip)?;
    let pi = policy::load(&env, which)?;
    match format {
        Format::Csv => measure_csv(&env, &pi, gamma)?.write_to(out),
        Format::Npy => {
            let m = exact::successor_measure(&env, &pi, gamma)?;
            let data: Vec<f64> = (0..m.nrows())
                .flat_map(|i| (0..m.ncols()).map(move |j| (i, j)))
                .map(|(i, j)| m[(i, j)])
                .collect();
            npy::write(out, &NpyArray::new(vec![m.nrows(), m.ncols()], data)?)
        }
    }
}

/// `urlab map`: the ASCII of the map `spec` ([`GridWorld::from_spec`]), written atomically to
/// `out`. Returns the map.
pub fn map(spec: &str, out: &Path) -> Result<GridWorld> {
    check_output(out)?;
    let env = GridWorld::from_spec(spec)?;
    crate::io::write_atomic(out, env.to_map_string().as_bytes())?;
    Ok(env)
}
