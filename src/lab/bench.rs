//! `urlab bench`: the cost of every inference phase. Runs each implemented row of the requested
//! tables on one seed, as one plan (each learner trains once, each pair is evaluated once),
//! and reports, per row, the median and mean inference seconds per task over all tasks of
//! both suites, the machine's core count and the paper's wall-clock column, in
//! `results/inference_cost.csv`. Seconds are noisy: compare rows measured in the same run.

use super::tables::TableId;
use super::{Plan, RepCache, RunSpec};
use crate::error::Result;
use crate::io::write_csv;
use serde::Serialize;
use std::path::{Path, PathBuf};

#[derive(Serialize, Debug)]
pub struct CostRow {
    pub table: TableId,
    pub row: String,
    pub learner: String,
    pub inference: String,
    pub profile: String,
    pub n_tasks: usize,
    pub median_seconds_per_task: f64,
    pub mean_seconds_per_task: f64,
    pub trainable_params: u64,
    pub cores: usize,
    pub paper_wall_seconds: Option<f64>,
}

fn median(xs: &mut [f64]) -> f64 {
    xs.sort_by(f64::total_cmp);
    let n = xs.len();
    if n % 2 == 1 {
        xs[n / 2]
    } else {
        0.5 * (xs[n / 2 - 1] + xs[n / 2])
    }
}

/// Runs the plan (meant for one seed, into a scratch directory) and returns one cost row per
/// implemented row of each table.
pub fn measure(plan: &Plan, cache: &RepCache) -> Result<Vec<CostRow>> {
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    // Per-task times of computations, not of lookups: PVF's results kept for other seeds go.
    crate::learn::pvf::forget_shared_results();
    let results = super::run(plan, cache)?;
    let mut rows = Vec::new();
    for planned in &plan.tables {
        let records = results.records(planned.id);
        for pr in &planned.rows {
            let recs: Vec<_> = records
                .iter()
                .filter(|r| r.row == pr.row.label && r.is_ok())
                .collect();
            let mut secs: Vec<f64> = recs
                .iter()
                .flat_map(|r| r.task_seconds.iter().copied())
                .collect();
            if secs.is_empty() {
                continue;
            }
            let mean = secs.iter().sum::<f64>() / secs.len() as f64;
            rows.push(CostRow {
                table: planned.id,
                row: pr.row.label.to_string(),
                learner: pr.row.learner.to_string(),
                inference: pr.row.inference.to_string(),
                profile: plan.spec.profile.name.to_string(),
                n_tasks: secs.len(),
                median_seconds_per_task: median(&mut secs),
                mean_seconds_per_task: mean,
                trainable_params: recs
                    .iter()
                    .filter_map(|r| r.trainable_params)
                    .max()
                    .unwrap_or(0),
                cores,
                paper_wall_seconds: pr.row.paper.map(|p| p.wall_seconds),
            });
        }
    }
    Ok(rows)
}

pub fn write(path: &Path, rows: &[CostRow]) -> Result<()> {
    write_csv(path, rows)
}

/// `urlab bench`: measures `spec`'s rows on one seed in a scratch directory (removed
/// whatever happens) and writes the cost rows atomically to `inference_cost.csv` in
/// `spec.out_dir`, checked before anything runs. Returns that path and the rows.
pub fn run(mut spec: RunSpec) -> Result<(PathBuf, Vec<CostRow>)> {
    let out = spec.out_dir.join("inference_cost.csv");
    crate::io::check_output(&out)?;
    let scratch = std::env::temp_dir().join(format!("urlab-bench-{}", std::process::id()));
    spec.seeds = 1;
    spec.out_dir = scratch.clone();
    let measured = Plan::build(spec).and_then(|plan| measure(&plan, &RepCache::new()));
    let _ = std::fs::remove_dir_all(&scratch);
    let rows = measured?;
    write(&out, &rows)?;
    Ok((out, rows))
}
