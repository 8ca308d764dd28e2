//! Where a run's time goes: `cost.csv` beside the tables, and a short table at the end of the
//! output. Every value is a measured time (seconds), so `cost.csv` is never compared byte for
//! byte.
//!
//! Every part is measured in CPU-seconds of the thread doing it ([`Clock`]); the whole run
//! also in wall time. One line per part:
//! * `pair`: one (learner, inference, seed) this run evaluated, under the labels of every row
//!   naming it (`rows`, `/`-separated): `train_s` the learner's training (on the first pair of
//!   its (learner, seed) group only, since the group trains once), `phase_train_s` the
//!   inference phase's own training (`prepare`: SF's features, the RL heads, FF's search),
//!   `infer_s` the per-task inference, `score_s` scoring the policies against the exact truth,
//!   `ceiling_s` the exact ceilings, `probes_s` the probes (predicted Q, probe policies),
//!   `sm_error_s` the exact successor measures for the SM error, `curve_s` the learning
//!   curves; `total_s` their sum.
//! * `plan`: building the plan (suites and the exact truth of every task).
//! * `figures`: drawing the figures (`total_s`).
//! * `run`: the whole process: `wall_s`, `cpu_s` (user + system CPU-seconds of every thread,
//!   from `/proc/self/stat`; empty where it is not available) and `cores` (threads available).
//!   A resumed run keeps the earlier runs' lines and adds its own.

use crate::error::Result;
use crate::io::{CsvReader, write_csv};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One line of `cost.csv`.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct CostRow {
    pub part: String,
    pub rows: String,
    pub learner: String,
    pub inference: String,
    pub seed: Option<usize>,
    pub train_s: Option<f64>,
    pub phase_train_s: Option<f64>,
    pub infer_s: Option<f64>,
    pub score_s: Option<f64>,
    pub ceiling_s: Option<f64>,
    pub probes_s: Option<f64>,
    pub sm_error_s: Option<f64>,
    pub curve_s: Option<f64>,
    pub total_s: Option<f64>,
    pub wall_s: Option<f64>,
    pub cpu_s: Option<f64>,
    pub cores: Option<usize>,
}

/// The measured parts of one pair's evaluation (seconds).
#[derive(Clone, Copy, Debug, Default)]
pub struct PairCost {
    pub phase_train_s: f64,
    pub infer_s: f64,
    pub score_s: f64,
    pub ceiling_s: f64,
    pub probes_s: f64,
    pub sm_error_s: f64,
    pub curve_s: f64,
}

impl PairCost {
    /// The `pair` line (`train_s` given only on the first pair of a group).
    pub fn row(
        &self,
        rows: &str,
        learner: &str,
        inference: &str,
        seed: usize,
        train_s: Option<f64>,
    ) -> CostRow {
        let total = train_s.unwrap_or(0.0)
            + self.phase_train_s
            + self.infer_s
            + self.score_s
            + self.ceiling_s
            + self.probes_s
            + self.sm_error_s
            + self.curve_s;
        CostRow {
            part: "pair".into(),
            rows: rows.into(),
            learner: learner.into(),
            inference: inference.into(),
            seed: Some(seed),
            train_s,
            phase_train_s: Some(self.phase_train_s),
            infer_s: Some(self.infer_s),
            score_s: Some(self.score_s),
            ceiling_s: Some(self.ceiling_s),
            probes_s: Some(self.probes_s),
            sm_error_s: Some(self.sm_error_s),
            curve_s: Some(self.curve_s),
            total_s: Some(total),
            ..CostRow::default()
        }
    }
}

/// A line with only `total_s` (`plan`, `figures`).
pub fn part(name: &str, seconds: f64) -> CostRow {
    CostRow {
        part: name.into(),
        total_s: Some(seconds),
        ..CostRow::default()
    }
}

/// The `run` line of this process.
pub fn whole_run(wall_s: f64) -> CostRow {
    CostRow {
        part: "run".into(),
        wall_s: Some(wall_s),
        cpu_s: process_cpu_seconds(),
        cores: std::thread::available_parallelism().ok().map(|n| n.get()),
        ..CostRow::default()
    }
}

/// A stopwatch of the calling thread's CPU time (`/proc/thread-self/stat`, 1/100 s ticks,
/// so short intervals are sampled, and unbiased when summed); wall time where that file is
/// not available. CPU time stays meaningful on a machine shared with other work.
pub struct Clock {
    wall: std::time::Instant,
    cpu: Option<f64>,
}

impl Clock {
    pub fn start() -> Clock {
        Clock {
            wall: std::time::Instant::now(),
            cpu: thread_cpu_seconds(),
        }
    }
    /// Seconds since [`Clock::start`].
    pub fn seconds(&self) -> f64 {
        match (self.cpu, thread_cpu_seconds()) {
            (Some(a), Some(b)) => (b - a).max(0.0),
            _ => self.wall.elapsed().as_secs_f64(),
        }
    }
}

/// User + system CPU-seconds of the calling thread.
pub fn thread_cpu_seconds() -> Option<f64> {
    stat_cpu_seconds("/proc/thread-self/stat")
}

/// User + system CPU-seconds of this process, all threads.
pub fn process_cpu_seconds() -> Option<f64> {
    stat_cpu_seconds("/proc/self/stat")
}

/// User + system CPU-seconds from a `/proc` `stat` file (fields 14 and
/// 15, in clock ticks of 1/100 s, the kernel's fixed `USER_HZ` for this file).
fn stat_cpu_seconds(file: &str) -> Option<f64> {
    let stat = std::fs::read_to_string(file).ok()?;
    // Fields after the command name (which may hold spaces) start at field 3.
    let rest = &stat[stat.rfind(')')? + 1..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

pub fn path(out_dir: &Path) -> PathBuf {
    out_dir.join("cost.csv")
}

/// The lines of an earlier `cost.csv` (an interrupted run's), or none when it is missing or
/// unreadable (it holds measured times only; nothing depends on it).
pub fn read(out_dir: &Path) -> Vec<CostRow> {
    let p = path(out_dir);
    if !p.is_file() {
        return Vec::new();
    }
    crate::io::read_input(&p, crate::io::MAX_INPUT_BYTES)
        .ok()
        .and_then(|b| {
            CsvReader::new(&p.display().to_string())
                .deserialize(&b)
                .ok()
        })
        .unwrap_or_default()
}

/// The lines an interrupted run left in `out_dir` that a resumed run keeps: its `run` lines
/// (renamed `run (interrupted)`) and its `pair` lines but those `recomputed(learner,
/// inference, seed)` says the resumed run computes again.
pub fn resumed(out_dir: &Path, recomputed: impl Fn(&str, &str, usize) -> bool) -> Vec<CostRow> {
    read(out_dir)
        .into_iter()
        .filter(|c| {
            c.part == "run"
                || (c.part == "pair"
                    && !c
                        .seed
                        .is_some_and(|s| recomputed(&c.learner, &c.inference, s)))
        })
        .map(|mut c| {
            if c.part == "run" {
                c.part = "run (interrupted)".into();
            }
            c
        })
        .collect()
}

pub fn write(out_dir: &Path, rows: &[CostRow]) -> Result<()> {
    write_csv(&path(out_dir), rows)
}

/// The end-of-run table: seconds per kind of work, summed over the lines, the costliest pairs
/// and the whole run's wall and CPU time.
pub fn summary(rows: &[CostRow]) -> Vec<String> {
    let sum = |f: fn(&CostRow) -> Option<f64>| -> f64 { rows.iter().filter_map(f).sum() };
    let part = |name: &str| -> f64 {
        rows.iter()
            .filter(|r| r.part == name)
            .filter_map(|r| r.total_s)
            .sum()
    };
    let trainings = rows.iter().filter(|r| r.train_s.is_some()).count();
    let parts: Vec<(String, f64)> = vec![
        (
            format!("learner training ({trainings} trainings)"),
            sum(|r| r.train_s),
        ),
        (
            "inference phases' own training".into(),
            sum(|r| r.phase_train_s),
        ),
        ("inference per task".into(), sum(|r| r.infer_s)),
        ("scoring against the exact truth".into(), sum(|r| r.score_s)),
        ("ceilings".into(), sum(|r| r.ceiling_s)),
        ("probes".into(), sum(|r| r.probes_s)),
        ("SM error (exact measures)".into(), sum(|r| r.sm_error_s)),
        ("learning curves".into(), sum(|r| r.curve_s)),
        ("plan (exact truth of every task)".into(), part("plan")),
        ("figures".into(), part("figures")),
    ];
    let total: f64 = parts.iter().map(|p| p.1).sum();
    let mut out = vec!["where the time went (CPU-seconds of the threads doing each part; cost.csv has every pair):".to_string()];
    for (name, s) in &parts {
        let share = if total > 0.0 { 100.0 * s / total } else { 0.0 };
        out.push(format!("  {name:<40} {s:>9.1}  {share:>5.1}%"));
    }
    let mut pairs: Vec<&CostRow> = rows.iter().filter(|r| r.part == "pair").collect();
    pairs.sort_by(|a, b| {
        b.total_s
            .unwrap_or(0.0)
            .total_cmp(&a.total_s.unwrap_or(0.0))
    });
    if !pairs.is_empty() {
        let top: Vec<String> = pairs
            .iter()
            .take(3)
            .map(|r| {
                format!(
                    "{} seed {} {:.1}",
                    r.rows,
                    r.seed.unwrap_or(0),
                    r.total_s.unwrap_or(0.0)
                )
            })
            .collect();
        out.push(format!("  costliest pairs: {}", top.join("; ")));
    }
    for r in rows.iter().filter(|r| r.part == "run") {
        out.push(format!(
            "  whole run: wall {:.1} s, CPU {} on {} cores",
            r.wall_s.unwrap_or(0.0),
            r.cpu_s.map_or("unknown".into(), |c| format!("{c:.1} s")),
            r.cores.map_or("?".into(), |c| c.to_string())
        ));
    }
    out
}
