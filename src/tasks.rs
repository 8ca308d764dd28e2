//! Downstream reward functions (the reward-based phase's tasks), as state rewards `r(s+)`.
//!
//! * Goal suite: one task per free cell, `r = 1` at the goal, 0 elsewhere. The episode does
//!   not end at the goal (paper, Appendix G).
//! * RNI suite (random network indicator, Farebrother et al. 2023; paper eq. 43): for each task
//!   a frozen random MLP `f` over the cell's normalised `(row, col)` in `[-1, 1]^2`
//!   (2-32-32-1, tanh, weights uniform in `[-w, w]` with `w = 2.5` for the first layer and
//!   `sqrt(3 / fan_in)` after); `r = +1` on the 20% of free cells where `f` is highest, `-1` on
//!   the 20% where it is lowest, 0 elsewhere (the empirical-quantile thresholds that the paper's
//!   expectile/quantile regression estimates). With 68 free cells that is 14 cells each way.
//!
//! On a map with terminal cells `T` a task's reward on `T` is received once, on arrival (the
//! episode ends there), as in the multi-objective problems: [`Suite::on_map`] turns it into
//! the state reward `(1 - gamma) r(T)` ([`GridWorld::arrival_reward`]) before any consumer
//! reads it (the lab's plan, `urlab oracle`); on maps without `T` it changes nothing.
//!
//! Suites are CSV files: a header `task,0,1,...,S-1`, then one row per task, its name and
//! `r(s)` for every cell. `urlab tasks` regenerates `tasks/goal.csv` and `tasks/rni.csv` byte
//! for byte from [`RNI_SEED`].
//!
//! Tuning suites (`urlab tasks --tuning`, `tasks/tuning/`), which share no task with the
//! tables: the RNI suite of [`TUNING_RNI_TASKS`] tasks from [`TUNING_RNI_SEED`] on the
//! four-room (task `i` is seeded `seed + i`, and the two seed ranges are [`MAX_TASKS`] apart,
//! so no suite of at most `MAX_TASKS` tasks from [`RNI_SEED`] reaches it), and the goal suite on
//! the three-rooms map [`THREE_ROOMS`] (every four-room goal task is a table task).

use crate::env::GridWorld;
use crate::error::{Error, Result};
use crate::io::{CsvReader, CsvWriter};
use nalgebra::{SMatrix, SVector, Vector2};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::path::Path;

/// Seed of the committed RNI suite.
pub const RNI_SEED: u64 = 20_250_403;
/// Number of tasks in the committed RNI suite.
pub const RNI_TASKS: usize = 50;
/// Seed of the tuning RNI suite: `RNI_SEED + MAX_TASKS`, so that its seed range
/// `[TUNING_RNI_SEED, TUNING_RNI_SEED + TUNING_RNI_TASKS)` cannot overlap any suite of at most
/// [`MAX_TASKS`] tasks generated from [`RNI_SEED`].
pub const TUNING_RNI_SEED: u64 = RNI_SEED + MAX_TASKS as u64;
/// Number of tasks in the tuning RNI suite.
pub const TUNING_RNI_TASKS: usize = 50;
/// The 11x11 three-rooms map of the tuning goal suite (three rooms in a row, one door each
/// between neighbours in the open row 3; 65 free cells).
pub const THREE_ROOMS: &str = "\
###########
#  #   #  #
#  #   #  #
#         #
#  #   #  #
#  #   #  #
#  #   #  #
#  #   #  #
#  #   #  #
#  #   #  #
###########";
/// Fraction of free cells rewarded +1 (and, separately, -1) in an RNI task.
pub const RNI_FRACTION: f64 = 0.2;

/// One downstream task.
#[derive(Clone, Debug, PartialEq)]
pub struct Task {
    pub name: String,
    /// `r(s)` for every state (walls included; they are never visited).
    pub reward: Vec<f64>,
    /// The goal cell, for goal tasks.
    pub goal: Option<usize>,
}

/// A named list of tasks.
#[derive(Clone, Debug, PartialEq)]
pub struct Suite {
    pub name: String,
    pub tasks: Vec<Task>,
}

impl Suite {
    /// A deterministic, evenly spaced subset of at most `n` tasks (all when `n >= len`).
    pub fn subset(&self, n: usize) -> Suite {
        let len = self.tasks.len();
        if n >= len || n == 0 {
            return self.clone();
        }
        let tasks = (0..n).map(|i| self.tasks[i * len / n].clone()).collect();
        Suite {
            name: self.name.clone(),
            tasks,
        }
    }
}

impl Suite {
    /// The suite's rewards as state rewards on `env` at `gamma`: a reward on a terminal cell is
    /// received once, on arrival ([`GridWorld::arrival_reward`]); other cells unchanged.
    pub fn on_map(mut self, env: &GridWorld, gamma: f64) -> Suite {
        for t in &mut self.tasks {
            for (s, r) in t.reward.iter_mut().enumerate() {
                *r = env.arrival_reward(s, *r, gamma);
            }
        }
        self
    }
}

/// Seed of the goal-task subsample on maps other than the built-in four-room.
pub const GOAL_SAMPLE_SEED: u64 = 20_261_217;

impl Suite {
    /// A seeded sample of `n` distinct tasks, kept in suite order (all when `n == 0` or
    /// `n >= len`).
    pub fn sample(&self, n: usize, seed: u64) -> Suite {
        let len = self.tasks.len();
        if n >= len || n == 0 {
            return self.clone();
        }
        let mut rng = StdRng::seed_from_u64(seed);
        let mut idx: Vec<usize> = (0..len).collect();
        // Partial Fisher-Yates: the first n positions are a uniform sample.
        for i in 0..n {
            let j = rng.random_range(i..len);
            idx.swap(i, j);
        }
        let mut keep = idx[..n].to_vec();
        keep.sort_unstable();
        Suite {
            name: self.name.clone(),
            tasks: keep.into_iter().map(|i| self.tasks[i].clone()).collect(),
        }
    }
}

/// At most `n` goal tasks of `suite` on `env` (all when `n == 0`): on the built-in four-room
/// layout the evenly spaced [`Suite::subset`] (what the committed quick results use); on any
/// other map a seeded sample ([`Suite::sample`], [`GOAL_SAMPLE_SEED`]), since evenly spaced
/// indices of row-major cells can line up with a larger map's walls and rooms.
pub fn goal_subset_for(env: &GridWorld, suite: &Suite, n: usize) -> Suite {
    if env.free_mask() == GridWorld::four_room().free_mask() {
        suite.subset(n)
    } else {
        suite.sample(n, GOAL_SAMPLE_SEED)
    }
}

/// The goal suite: one task per free cell.
pub fn goal_suite(env: &GridWorld) -> Suite {
    let tasks = env
        .free_states()
        .iter()
        .map(|&g| {
            let (r, c) = env.coords(g);
            let mut reward = vec![0.0; env.n_states()];
            reward[g] = 1.0;
            Task {
                name: format!("goal_r{r}_c{c}"),
                reward,
                goal: Some(g),
            }
        })
        .collect();
    Suite {
        name: "goal".into(),
        tasks,
    }
}

/// A frozen random MLP over normalised coordinates (see the module doc), in nalgebra's static
/// types: the products accumulate in the order of the loops they replace (input by input),
/// so the values are bit-identical to them (`examples/small_algebra.rs` checks and times both).
fn random_network_values(env: &GridWorld, rng: &mut StdRng) -> Vec<f64> {
    const H: usize = 32;
    let mut uniform =
        |n: usize, w: f64| -> Vec<f64> { (0..n).map(|_| rng.random_range(-w..w)).collect() };
    // Drawn in this order: w1 (column 0 then 1), b1, w2 (column by column), b2, w3.
    let w1 = SMatrix::<f64, H, 2>::from_column_slice(&uniform(2 * H, 2.5));
    let b1 = SVector::<f64, H>::from_column_slice(&uniform(H, 1.0));
    let w2 = SMatrix::<f64, H, H>::from_column_slice(&uniform(H * H, (3.0 / H as f64).sqrt()));
    let b2 = SVector::<f64, H>::from_column_slice(&uniform(H, 0.1));
    let w3 = SMatrix::<f64, 1, H>::from_row_slice(&uniform(H, (3.0 / H as f64).sqrt()));
    let norm = |x: usize, n: usize| 2.0 * x as f64 / (n - 1) as f64 - 1.0;
    (0..env.n_states())
        .map(|s| {
            let (r, c) = env.coords(s);
            let x = Vector2::new(norm(r, env.rows()), norm(c, env.cols()));
            let h1 = (w1 * x + b1).map(f64::tanh);
            let h2 = (w2 * h1 + b2).map(f64::tanh);
            (w3 * h2)[0]
        })
        .collect()
}

/// The RNI suite of `n` tasks from `seed`.
pub fn rni_suite(env: &GridWorld, n: usize, seed: u64) -> Suite {
    let free = env.free_states();
    let k = (RNI_FRACTION * free.len() as f64).round() as usize;
    let tasks = (0..n)
        .map(|i| {
            let mut rng = StdRng::seed_from_u64(seed.wrapping_add(i as u64));
            let f = random_network_values(env, &mut rng);
            let mut order: Vec<usize> = free.to_vec();
            order.sort_by(|&a, &b| f[a].total_cmp(&f[b]).then(a.cmp(&b)));
            let mut reward = vec![0.0; env.n_states()];
            for &s in &order[..k] {
                reward[s] = -1.0;
            }
            for &s in &order[order.len() - k..] {
                reward[s] = 1.0;
            }
            Task {
                name: format!("rni_{i:03}"),
                reward,
                goal: None,
            }
        })
        .collect();
    Suite {
        name: "rni".into(),
        tasks,
    }
}

/// Largest reward magnitude a task file may hold (larger values would overflow the exact
/// values at gamma near 1 and leave states without an optimal action).
pub const MAX_ABS_REWARD: f64 = 1e6;
/// Most tasks a suite file may hold.
pub const MAX_TASKS: usize = 100_000;

/// The CSV writer of a suite: header `task,0,...,S-1`, then each task's name (quoted where
/// CSV needs it) and `r(s)` for every state.
fn suite_writer(suite: &Suite, n_states: usize) -> Result<CsvWriter> {
    let mut w = CsvWriter::new();
    w.record(std::iter::once("task".to_string()).chain((0..n_states).map(|s| s.to_string())))?;
    for t in &suite.tasks {
        if t.reward.len() != n_states {
            return Err(Error::Failed(format!(
                "task {}: {} rewards for {n_states} states",
                t.name,
                t.reward.len()
            )));
        }
        // The reader trims every field (quoted ones included), so such a name would not
        // read back as written: refuse it here rather than write a file that changes it.
        if t.name.trim() != t.name || t.name.is_empty() {
            return Err(Error::Input(format!(
                "task name {:?}: empty, or leading/trailing whitespace, which the task CSV \
                 reader trims; trim the name",
                t.name
            )));
        }
        w.record(std::iter::once(t.name.clone()).chain(t.reward.iter().map(f64::to_string)))?;
    }
    Ok(w)
}

/// CSV text of a suite (task names quoted where CSV needs it). Every task must have
/// `n_states` rewards and a trimmed, non-empty name, as every suite built or read here does;
/// panics otherwise ([`write_csv`] returns the error).
pub fn to_csv(suite: &Suite, n_states: usize) -> String {
    let bytes = suite_writer(suite, n_states)
        .and_then(CsvWriter::into_bytes)
        .expect("a suite's rewards have one entry per state");
    String::from_utf8(bytes).expect("CSV of UTF-8 fields is UTF-8")
}

/// Writes a suite atomically.
pub fn write_csv(suite: &Suite, n_states: usize, path: &Path) -> Result<()> {
    suite_writer(suite, n_states)?.write_to(path)
}

/// Regenerates the committed suites, `<dir>/goal.csv` and `<dir>/rni.csv`, byte for byte on
/// the four-room map (`urlab tasks`). Returns the two paths; neither is written unless both
/// may be.
pub fn write_committed(dir: &Path) -> Result<(std::path::PathBuf, std::path::PathBuf)> {
    let env = GridWorld::four_room();
    let (goal, rni) = (dir.join("goal.csv"), dir.join("rni.csv"));
    crate::io::check_output(&goal)?;
    crate::io::check_output(&rni)?;
    write_csv(&goal_suite(&env), env.n_states(), &goal)?;
    write_csv(&rni_suite(&env, RNI_TASKS, RNI_SEED), env.n_states(), &rni)?;
    Ok((goal, rni))
}

/// Writes the tuning suites (module doc) under `dir`: `three_rooms.txt` (the map),
/// `goal.csv` (one goal task per free cell of that map) and `rni.csv` (four-room, from
/// [`TUNING_RNI_SEED`]). Returns the three paths; none is written unless all may be.
pub fn write_tuning(dir: &Path) -> Result<[std::path::PathBuf; 3]> {
    let map = dir.join("three_rooms.txt");
    let (goal, rni) = (dir.join("goal.csv"), dir.join("rni.csv"));
    for p in [&map, &goal, &rni] {
        crate::io::check_output(p)?;
    }
    let three = GridWorld::from_map_str(THREE_ROOMS)
        .map_err(|e| Error::Failed(format!("three-rooms map: {e:?}")))?;
    let four = GridWorld::four_room();
    std::fs::write(&map, format!("{THREE_ROOMS}\n"))
        .map_err(|e| Error::Input(format!("{}: {e}", map.display())))?;
    write_csv(&goal_suite(&three), three.n_states(), &goal)?;
    write_csv(
        &rni_suite(&four, TUNING_RNI_TASKS, TUNING_RNI_SEED),
        four.n_states(),
        &rni,
    )?;
    Ok([map, goal, rni])
}

/// Whether a first line is a header: its first cell is `task`, or more than half of its cells
/// after the first are their state label (`0, 1, ..., S-1` in place). A header's labels are then checked one by one (an
/// error names the first wrong one), so `task`, `Task` or `name` in the first cell all work
/// and a mislabelled header is an error rather than a bogus task.
fn header_kind(fields: &[&str], n_states: usize, origin: &str) -> Result<bool> {
    let labels = &fields[1..];
    let in_place = labels
        .iter()
        .enumerate()
        .filter(|(j, l)| **l == j.to_string())
        .count();
    // A header: the name cell reads `task`, or most labels are in place.
    let named = fields[0].eq_ignore_ascii_case("task");
    if !named && 2 * in_place <= labels.len().max(1) {
        return Ok(false);
    }
    if labels.len() != n_states {
        return Err(Error::Input(format!(
            "{origin}, line 1: header has {} columns, expected {} (task name, then one per state 0..{})",
            fields.len(),
            n_states + 1,
            n_states.saturating_sub(1)
        )));
    }
    match labels
        .iter()
        .enumerate()
        .find(|(j, l)| **l != j.to_string())
    {
        None => Ok(true),
        Some((j, bad)) => Err(Error::Input(format!(
            "{origin}, line 1, column {}: header label {bad:?}, expected \"{j}\" (the header is the task-name cell, then the states 0..{})",
            j + 2,
            n_states.saturating_sub(1)
        ))),
    }
}

/// Parses a suite CSV (see the module doc). `origin` names the source in errors. A UTF-8
/// byte-order mark, CRLF line ends and blank lines are tolerated; task names may be quoted.
/// The header (optional) is the first line when its name cell is `task` or most labels are
/// their state `0..S-1`; its labels must then be exactly
/// `0..S-1`, and a header line repeated further down is an error. Rewards must be finite
/// with `|r| <= MAX_ABS_REWARD`. A task whose reward is 1 on exactly one cell and 0
/// elsewhere is recognised as a goal task.
pub fn parse_csv(text: &str, n_states: usize, suite_name: &str, origin: &str) -> Result<Suite> {
    let reader = CsvReader::new(origin);
    let mut tasks = Vec::new();
    let mut first = true;
    for rec in reader.rows(text.as_bytes()) {
        let rec = rec?;
        let line_no = rec.line;
        let fields = rec.fields();
        if first {
            first = false;
            if header_kind(&fields, n_states, origin)? {
                continue;
            }
        }
        if fields[0].eq_ignore_ascii_case("task")
            && fields[1..]
                .iter()
                .enumerate()
                .filter(|(j, l)| **l == j.to_string())
                .count()
                * 2
                > fields.len() - 1
        {
            return Err(Error::Input(format!(
                "{origin}, line {line_no}: a header line again; the header is the first line only"
            )));
        }
        if fields.len() != n_states + 1 {
            return Err(Error::Input(format!(
                "{origin}, line {line_no}: {} columns, expected {} (task name, then r(s) for {} states)",
                fields.len(),
                n_states + 1,
                n_states
            )));
        }
        if tasks.len() == MAX_TASKS {
            return Err(Error::Input(format!(
                "{origin}, line {line_no}: more than {MAX_TASKS} tasks (the limit)"
            )));
        }
        if fields[0].is_empty() {
            return Err(Error::Input(format!(
                "{origin}, line {line_no}, column 1: the task name is empty"
            )));
        }
        let mut reward = Vec::with_capacity(n_states);
        for (j, field) in fields[1..].iter().enumerate() {
            let at = format!("{origin}, line {line_no}, column {} (state {j})", j + 2);
            let v: f64 = field
                .parse()
                .map_err(|_| Error::Input(format!("{at}: {field:?} is not a number")))?;
            if !v.is_finite() {
                return Err(Error::Input(format!("{at}: reward {v} is not finite")));
            }
            if v.abs() > MAX_ABS_REWARD {
                return Err(Error::Input(format!(
                    "{at}: reward {v} exceeds the bound |r| <= {MAX_ABS_REWARD:e}"
                )));
            }
            reward.push(v);
        }
        let ones: Vec<usize> = (0..n_states).filter(|&s| reward[s] == 1.0).collect();
        let goal =
            (ones.len() == 1 && reward.iter().filter(|&&v| v != 0.0).count() == 1).then(|| ones[0]);
        tasks.push(Task {
            name: fields[0].to_string(),
            reward,
            goal,
        });
    }
    if tasks.is_empty() {
        return Err(Error::Input(format!(
            "{origin}: no tasks (the file is empty or holds only a header)"
        )));
    }
    Ok(Suite {
        name: suite_name.to_string(),
        tasks,
    })
}

/// Reads a suite CSV file; the suite is named after the file stem.
pub fn read_csv(path: &Path, n_states: usize) -> Result<Suite> {
    let text = crate::io::read_text(path)?;
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_else(|| "tasks".into());
    parse_csv(&text, n_states, &name, &path.display().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rni_tasks_have_the_paper_proportions_and_vary() {
        let env = GridWorld::four_room();
        let suite = rni_suite(&env, 10, RNI_SEED);
        for t in &suite.tasks {
            let plus = t.reward.iter().filter(|&&v| v == 1.0).count();
            let minus = t.reward.iter().filter(|&&v| v == -1.0).count();
            assert_eq!((plus, minus), (14, 14), "{}", t.name);
            for s in 0..env.n_states() {
                if !env.is_free(s) {
                    assert_eq!(t.reward[s], 0.0);
                }
            }
        }
        assert_ne!(suite.tasks[0].reward, suite.tasks[1].reward);
    }

    #[test]
    fn csv_round_trips() {
        let env = GridWorld::four_room();
        let suite = rni_suite(&env, 3, 1);
        let text = to_csv(&suite, env.n_states());
        let back = parse_csv(&text, env.n_states(), "rni", "mem").unwrap();
        assert_eq!(back, suite);
        let goals = goal_suite(&env);
        let back = parse_csv(&to_csv(&goals, 121), 121, "goal", "mem").unwrap();
        assert_eq!(back, goals);
    }

    #[test]
    fn more_tasks_than_the_limit_is_an_error_naming_it() {
        let text = "t,1\n".repeat(MAX_TASKS + 1);
        let e = parse_csv(&text, 1, "x", "f.csv").unwrap_err().to_string();
        assert!(
            e.contains(&format!("more than {MAX_TASKS} tasks")) && e.contains("f.csv"),
            "{e}"
        );
        assert_eq!(
            parse_csv(&"t,1\n".repeat(10), 1, "x", "f.csv")
                .unwrap()
                .tasks
                .len(),
            10
        );
    }

    #[test]
    fn bad_csv_names_the_line() {
        let ok_row = |name: &str| format!("{name}{}", ",0".repeat(121));
        let e = parse_csv("", 121, "x", "f.csv").unwrap_err().to_string();
        assert!(e.contains("no tasks"), "{e}");
        let e = parse_csv(&format!("{}\nshort,1,2\n", ok_row("a")), 121, "x", "f.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2") && e.contains("3 columns"), "{e}");
        let bad = ok_row("b").replacen(",0", ",NaN", 1);
        let e = parse_csv(&bad, 121, "x", "f.csv").unwrap_err().to_string();
        assert!(e.contains("line 1") && e.contains("not finite"), "{e}");
        let bad = ok_row("b").replacen(",0", ",inf", 1);
        let e = parse_csv(&bad, 121, "x", "f.csv").unwrap_err().to_string();
        assert!(e.contains("not finite"), "{e}");
        let bad = ok_row("b").replacen(",0", ",abc", 1);
        let e = parse_csv(&bad, 121, "x", "f.csv").unwrap_err().to_string();
        assert!(e.contains("column 2") && e.contains("not a number"), "{e}");
    }
}
