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

use crate::env::{GridWorld, N_ACTIONS, Slip};
use crate::error::{Result, check_gamma};
use crate::exact;
use crate::io::{CsvWriter, check_output};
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

/// `urlab oracle`: reads the suite `tasks` on the map (the four-room without one) and writes
/// its oracle CSV to `out`. Returns the number of tasks.
pub fn oracle(
    tasks_csv: &Path,
    map: Option<&Path>,
    slip: Slip,
    gamma: f64,
    out: &Path,
) -> Result<usize> {
    check_output(out)?;
    check_gamma(gamma)?;
    let env = GridWorld::from_map_or_four_room(map)?.with_slip(slip)?;
    let suite = tasks::read_csv(tasks_csv, env.n_states())?;
    oracle_csv(&env, &suite, gamma)?.write_to(out)?;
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
pub fn measure(which: &str, map: Option<&Path>, slip: Slip, gamma: f64, out: &Path) -> Result<()> {
    check_output(out)?;
    check_gamma(gamma)?;
    let env = GridWorld::from_map_or_four_room(map)?.with_slip(slip)?;
    let pi = policy::load(&env, which)?;
    measure_csv(&env, &pi, gamma)?.write_to(out)
}

/// `urlab map`: the ASCII of the map `spec` ([`GridWorld::from_spec`]), written atomically to
/// `out`. Returns the map.
pub fn map(spec: &str, out: &Path) -> Result<GridWorld> {
    check_output(out)?;
    let env = GridWorld::from_spec(spec)?;
    crate::io::write_atomic(out, env.to_map_string().as_bytes())?;
    Ok(env)
}
