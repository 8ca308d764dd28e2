//! Multi-objective RL on the tabular MDP: vector rewards, exact convex coverage sets, metrics
//! and tabular GPI-LS / GPI-PD (Alegre et al. 2022/2023). Layer: uses
//! only `env` and `exact` (nothing below imports it).
//!
//! # Problem
//!
//! A [`MoProblem`] is a map plus `m` objectives: one reward vector `R(s+) in R^m` per cell,
//! received on arrival at `s+` (the lab's state-reward convention). On a terminal cell `T`
//! (absorbing, `env`) the vector is received once, on arrival; under the lab's state-reward
//! convention this is the state reward `(1 - gamma) R(T)` ([`crate::env::GridWorld::arrival_reward`],
//! the meaning task suites share), whose discounted sum over the absorbing self-loop is exactly
//! `R(T)`. The value vector of a policy is
//! `v^pi = sum_s mu(s) V^pi(s)` per objective, with `mu` the map's start cell `S` (one-hot) or,
//! without one, uniform over free non-terminal cells (the lab's `J`). For a weight `w` on the
//! simplex, `v_w^pi = v^pi . w`.
//!
//! # Multi-objective task files
//!
//! CSV, one row per cell of the map in state order (`row * cols + col`, walls included; their
//! rewards must be 0 as they are never entered): a header `s,<name_1>,...,<name_m>` naming the
//! objectives (1 <= m <= 3), then `s,r_1(s),...,r_m(s)`. Blank lines and lines starting with
//! `#` are skipped. Errors name the file, line and field.
//!
//! # Built-in problems
//!
//! * `four-room`: the four-room map, two objectives `rni_000`, `rni_001` (the first two tasks of
//!   the committed RNI generator, `tasks::rni_suite` with `RNI_SEED`); continuing (no terminal).
//! * `dst`, `dst-concave`: Deep Sea Treasure ([`dst`]).

pub mod ccs;
pub mod dst;
pub mod gpi_ls;
pub mod metrics;

use crate::env::GridWorld;
use crate::error::{Error, Result, check_gamma};
use crate::exact;
use crate::io::{CsvReader, CsvWriter};
use crate::policy::Policy;
use std::path::Path;

/// Most objectives a problem may have (corner weights are enumerated by brute force).
pub const MAX_OBJECTIVES: usize = 3;

/// A multi-objective tabular problem.
#[derive(Clone, Debug)]
pub struct MoProblem {
    pub name: String,
    pub env: GridWorld,
    /// Objective names, `m` of them.
    pub objectives: Vec<String>,
    /// `rewards[s][k]`: objective `k` received on arrival at `s` (once, for a terminal `s`).
    pub rewards: Vec<Vec<f64>>,
}

impl MoProblem {
    /// Checks shapes: one reward vector of length `m` per state, `1 <= m <= 3`, finite values.
    pub fn new(
        name: &str,
        env: GridWorld,
        objectives: Vec<String>,
        rewards: Vec<Vec<f64>>,
    ) -> Result<Self> {
        let m = objectives.len();
        if m == 0 || m > MAX_OBJECTIVES {
            return Err(Error::Input(format!(
                "{name}: {m} objectives, expected 1 to {MAX_OBJECTIVES}"
            )));
        }
        if let Some(k) = (1..m).find(|&k| objectives[..k].contains(&objectives[k])) {
            return Err(Error::Input(format!(
                "{name}: objective {:?} is named twice (objective {} and an earlier one)",
                objectives[k],
                k + 1
            )));
        }
        if rewards.len() != env.n_states() || rewards.iter().any(|r| r.len() != m) {
            return Err(Error::Input(format!(
                "{name}: need {} reward vectors of length {m}",
                env.n_states()
            )));
        }
        Ok(MoProblem {
            name: name.to_string(),
            env,
            objectives,
            rewards,
        })
    }

    /// The built-in problems: `four-room`, `dst`, `dst-concave`.
    pub fn builtin(name: &str) -> Result<Self> {
        match name {
            "four-room" => {
                let env = GridWorld::four_room();
                let suite = crate::tasks::rni_suite(&env, 2, crate::tasks::RNI_SEED);
                let rewards = (0..env.n_states())
                    .map(|s| suite.tasks.iter().map(|t| t.reward[s]).collect())
                    .collect();
                let names = suite.tasks.iter().map(|t| t.name.clone()).collect();
                MoProblem::new("four-room", env, names, rewards)
            }
            "dst" => dst::problem(dst::Variant::Convex),
            "dst-concave" => dst::problem(dst::Variant::Concave),
            other => Err(Error::Input(format!(
                "unknown environment {other:?}; expected four-room, dst or dst-concave (or --map FILE --tasks MO_FILE)"
            ))),
        }
    }

    /// The problems a command names: a map with its task file, else the built-in `env`,
    /// else (when `all_by_default`) every built-in problem.
    pub fn select(
        map: Option<&Path>,
        tasks: Option<&Path>,
        env: Option<&str>,
        all_by_default: bool,
    ) -> Result<Vec<Self>> {
        match (map, tasks, env) {
            (Some(map), Some(tasks), _) => Ok(vec![Self::from_files(map, tasks)?]),
            (_, _, Some(env)) => Ok(vec![Self::builtin(env)?]),
            _ if all_by_default => ["dst", "dst-concave", "four-room"]
                .iter()
                .map(|e| Self::builtin(e))
                .collect(),
            _ => Err(Error::Input(
                "give --env NAME or --map FILE --tasks MO_FILE".into(),
            )),
        }
    }

    /// A map file plus a multi-objective task file.
    pub fn from_files(map: &Path, tasks: &Path) -> Result<Self> {
        let env = GridWorld::from_map_file(map)?;
        let text = crate::io::read_text(tasks)?;
        let (objectives, rewards) = parse_mo_tasks(&text, &env, &tasks.display().to_string())?;
        let name = map
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_else(|| "map".into());
        MoProblem::new(&name, env, objectives, rewards)
    }

    pub fn m(&self) -> usize {
        self.objectives.len()
    }

    /// The start distribution `mu` (module doc).
    pub fn start_distribution(&self) -> Vec<f64> {
        let n = self.env.n_states();
        let mut mu = vec![0.0; n];
        match self.env.start() {
            Some(s) => mu[s] = 1.0,
            None => {
                let starts: Vec<usize> = self
                    .env
                    .free_states()
                    .iter()
                    .copied()
                    .filter(|&s| !self.env.is_terminal(s))
                    .collect();
                for &s in &starts {
                    mu[s] = 1.0 / starts.len() as f64;
                }
            }
        }
        mu
    }

    /// Per-objective state rewards for the exact solvers at `gamma`: `R_k(s)`, and
    /// `(1 - gamma) R_k(T)` on terminal cells (module doc). `result[k][s]`.
    pub fn state_rewards(&self, gamma: f64) -> Vec<Vec<f64>> {
        (0..self.m())
            .map(|k| {
                (0..self.env.n_states())
                    .map(|s| self.env.arrival_reward(s, self.rewards[s][k], gamma))
                    .collect()
            })
            .collect()
    }

    /// The scalarised state reward `sum_k w_k r_k(s)` at `gamma`.
    pub fn scalarised(&self, w: &[f64], gamma: f64) -> Vec<f64> {
        let rs = self.state_rewards(gamma);
        (0..self.env.n_states())
            .map(|s| (0..self.m()).map(|k| w[k] * rs[k][s]).sum())
            .collect()
    }

    /// The exact value vector `v^pi` (module doc).
    pub fn value_vector(&self, pi: &Policy, gamma: f64) -> Result<Vec<f64>> {
        let mu = self.start_distribution();
        self.state_rewards(gamma)
            .iter()
            .map(|r| {
                let v = exact::v_pi(&self.env, pi, gamma, r)?;
                Ok(mu.iter().zip(&v).map(|(p, x)| p * x).sum())
            })
            .collect()
    }

    /// The optimal policy for weight `w` (exact value iteration, greedy) and its value vector.
    pub fn solve(&self, w: &[f64], gamma: f64) -> Result<(Policy, Vec<f64>)> {
        check_gamma(gamma)?;
        let q = exact::optimal_q(&self.env, &self.scalarised(w, gamma), gamma)?;
        let pi = crate::policy::greedy(&q);
        let v = self.value_vector(&pi, gamma)?;
        Ok((pi, v))
    }
}

/// Parses a multi-objective task file (module doc): `(objective names, rewards[s][k])`.
pub fn parse_mo_tasks(
    text: &str,
    env: &GridWorld,
    origin: &str,
) -> Result<(Vec<String>, Vec<Vec<f64>>)> {
    let reader = CsvReader::new(origin).comment(b'#');
    let mut names: Option<Vec<String>> = None;
    let mut rewards: Vec<Vec<f64>> = Vec::new();
    for rec in reader.rows(text.as_bytes()) {
        let rec = rec?;
        let line_no = rec.line;
        let fields = rec.fields();
        let Some(names) = names.as_ref() else {
            if fields[0] != "s" || fields.len() < 2 {
                return Err(Error::Input(format!(
                    "{origin}, line {line_no}: expected a header `s,<objective>,...` naming 1 to {MAX_OBJECTIVES} objectives"
                )));
            }
            let m = fields.len() - 1;
            if m > MAX_OBJECTIVES {
                return Err(Error::Input(format!(
                    "{origin}, line {line_no}: {m} objectives, at most {MAX_OBJECTIVES}"
                )));
            }
            if let Some((j, _)) = fields
                .iter()
                .enumerate()
                .skip(1)
                .find(|(_, f)| f.is_empty())
            {
                return Err(Error::Input(format!(
                    "{origin}, line {line_no}, field {}: empty objective name",
                    j + 1
                )));
            }
            names = Some(fields[1..].iter().map(|f| f.to_string()).collect());
            continue;
        };
        let m = names.len();
        if fields.len() != m + 1 {
            return Err(Error::Input(format!(
                "{origin}, line {line_no}: {} fields, expected {} (state, then {m} rewards)",
                fields.len(),
                m + 1
            )));
        }
        let expected = rewards.len();
        let s: usize = fields[0].parse().map_err(|_| {
            Error::Input(format!(
                "{origin}, line {line_no}, field 1: state {:?} is not a whole number",
                fields[0]
            ))
        })?;
        if s != expected {
            return Err(Error::Input(format!(
                "{origin}, line {line_no}, field 1: state {s}, expected {expected} (one row per cell, in state order)"
            )));
        }
        if s >= env.n_states() {
            return Err(Error::Input(format!(
                "{origin}, line {line_no}, field 1: state {s}, but the map has only {} cells",
                env.n_states()
            )));
        }
        let mut row = Vec::with_capacity(m);
        for (k, field) in fields[1..].iter().enumerate() {
            let v: f64 = field.parse().map_err(|_| {
                Error::Input(format!(
                    "{origin}, line {line_no}, field {} ({}): {field:?} is not a number",
                    k + 2,
                    names[k]
                ))
            })?;
            if !v.is_finite() {
                return Err(Error::Input(format!(
                    "{origin}, line {line_no}, field {} ({}): reward {v} is not finite",
                    k + 2,
                    names[k]
                )));
            }
            if v != 0.0 && !env.is_free(s) {
                return Err(Error::Input(format!(
                    "{origin}, line {line_no}, field {} ({}): state {s} is a wall, its reward must be 0",
                    k + 2,
                    names[k]
                )));
            }
            row.push(v);
        }
        rewards.push(row);
    }
    let names = names.ok_or_else(|| {
        Error::Input(format!(
            "{origin}: empty file (expected a header `s,<objective>,...`)"
        ))
    })?;
    if rewards.len() != env.n_states() {
        return Err(Error::Input(format!(
            "{origin}: {} state rows, expected {} (one per cell of the map)",
            rewards.len(),
            env.n_states()
        )));
    }
    Ok((names, rewards))
}

/// The text of a multi-objective task file for `problem` (inverse of [`parse_mo_tasks`]).
pub fn to_mo_csv(problem: &MoProblem) -> Result<String> {
    let mut w = CsvWriter::new();
    w.record(std::iter::once("s").chain(problem.objectives.iter().map(String::as_str)))?;
    for (s, r) in problem.rewards.iter().enumerate() {
        w.record(std::iter::once(s.to_string()).chain(r.iter().map(f64::to_string)))?;
    }
    String::from_utf8(w.into_bytes()?).map_err(|e| Error::Failed(format!("csv: {e}")))
}

/// `u . w`.
pub fn dot(u: &[f64], w: &[f64]) -> f64 {
    u.iter().zip(w).map(|(a, b)| a * b).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mo_task_files_round_trip_and_name_line_and_field() {
        let p = MoProblem::builtin("dst").unwrap();
        let text = to_mo_csv(&p).unwrap();
        let (names, rewards) = parse_mo_tasks(&text, &p.env, "mem").unwrap();
        assert_eq!((names, rewards), (p.objectives.clone(), p.rewards.clone()));
        let err = |t: &str| parse_mo_tasks(t, &p.env, "f.csv").unwrap_err().to_string();
        let e = err("");
        assert!(e.contains("f.csv") && e.contains("empty"), "{e}");
        let e = err("s,a,b\n0,0,0\n1,0\n");
        assert!(e.contains("line 3") && e.contains("2 fields"), "{e}");
        let e = err("# objectives\r\n\r\ns,a,b\r\n# state 0\r\n0,0,0\r\n\r\n1,0\r\n");
        assert!(e.contains("line 7") && e.contains("2 fields"), "{e}");
        let e = err("s,a,b\n0,0,x\n");
        assert!(
            e.contains("line 2, field 3 (b)") && e.contains("not a number"),
            "{e}"
        );
        let e = err("s,a,b\n0,0,0\n2,0,0\n");
        assert!(
            e.contains("line 3, field 1") && e.contains("expected 1"),
            "{e}"
        );
        let e = err("s,a,b\n0,1,0\n");
        assert!(e.contains("wall"), "{e}");
        let e = err("s,a,b\n0,0,NaN\n");
        assert!(e.contains("not finite"), "{e}");
        let e = err("s,a,b,c,d\n");
        assert!(e.contains("at most 3"), "{e}");
        let e = err("s,a\n0,0\n");
        assert!(e.contains("1 state rows"), "{e}");
    }

    #[test]
    fn terminal_rewards_are_received_once() {
        // S . T with reward (5, -1) at T and (0, -1) elsewhere: v = (5 gamma, -(1 + gamma)).
        let env = GridWorld::from_map_str("#####\n#S T#\n#####").unwrap();
        let mut rewards = vec![vec![0.0, 0.0]; env.n_states()];
        for s in env.free_states() {
            rewards[*s] = vec![0.0, -1.0];
        }
        rewards[env.state(1, 3)] = vec![5.0, -1.0];
        let p = MoProblem::new("line", env, vec!["t".into(), "time".into()], rewards).unwrap();
        let g = 0.9;
        let (_, v) = p.solve(&[1.0, 0.0], g).unwrap();
        assert!(
            (v[0] - 5.0 * g).abs() < 1e-9 && (v[1] + 1.0 + g).abs() < 1e-9,
            "{v:?}"
        );
    }
}
