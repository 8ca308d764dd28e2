//! Merging shard outputs (raw CSVs of the same tables, profile and provenance) into one raw
//! CSV, summary and Markdown per table.

use super::plan::{Plan, PlannedTable};
use super::record::Record;
use super::report;
use super::runner::RunResults;
use crate::error::{Error, Result};
use std::path::PathBuf;

/// Merges shard outputs into `plan.spec.out_dir`. Every record must carry the plan's
/// provenance (an error names the field) and name a row of its table; a shard without records
/// in any of the tables is refused; a (row, seed, suite) present in two shards must agree
/// outside measured times. Nothing is written unless every table merges, and results of
/// another run (another provenance) in the output directory are refused rather than replaced.
/// With `--rows`, only the records of those rows are merged.
pub fn merge(plan: &Plan, shard_dirs: &[PathBuf]) -> Result<RunResults> {
    let _lock = crate::io::DirLock::acquire(&plan.spec.out_dir)?;
    let mut merged = Vec::new();
    // Records per shard directory, over every table: a shard may hold none of one table.
    let mut shard_records = vec![0usize; shard_dirs.len()];
    for t in &plan.tables {
        let target = plan.raw_path(t.id);
        if let Some(r) = report::read_raw(&target)?.first() {
            plan.provenance.check(
                &r.provenance(),
                &format!("{} (the output of another run)", target.display()),
                "merge into another --out; merge does not replace another run's results",
            )?;
        }
        let mut records: Vec<Record> = Vec::new();
        for (dir, count) in shard_dirs.iter().zip(shard_records.iter_mut()) {
            *count += merge_shard(plan, t, dir, &mut records)?;
        }
        report::sort_records(&mut records, plan, t);
        merged.push((t, records));
    }
    if let Some((dir, _)) = shard_dirs
        .iter()
        .zip(&shard_records)
        .find(|(_, n)| **n == 0)
    {
        return Err(Error::Input(format!(
            "{}: holds no records of tables {}; an empty shard is not a shard of this run",
            dir.display(),
            plan.tables
                .iter()
                .map(|t| t.id.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    let mut out = Vec::new();
    for (t, records) in merged {
        report::write_raw(&plan.raw_path(t.id), &records)?;
        report::write_summary(plan, t, &records)?;
        out.push((t.id, records));
    }
    Ok(RunResults {
        tables: out,
        nothing_to_do: false,
        resumed: None,
        cost: Vec::new(),
    })
}

/// Adds the selected records of table `t` from one shard directory to `records` (checking
/// each against the plan and against the other shards); returns how many records the shard's
/// file holds.
fn merge_shard(
    plan: &Plan,
    t: &PlannedTable,
    dir: &std::path::Path,
    records: &mut Vec<Record>,
) -> Result<usize> {
    let path = dir.join(format!("{}.csv", t.id.stem()));
    if !path.is_file() {
        return Err(Error::Input(format!(
            "{}: no such shard output",
            path.display()
        )));
    }
    let origin = path.display().to_string();
    let shard = report::read_raw(&path)?;
    let n = shard.len();
    for (i, r) in shard.into_iter().enumerate() {
        let at = format!("{origin}, record {} (line {})", i + 1, i + 2);
        check_shard_record(plan, t, &r, &at)?;
        if !plan.selected(&r.row) {
            continue;
        }
        match records.iter().find(|e| e.key() == r.key()) {
            Some(e) if report::deterministic_part(e) != report::deterministic_part(&r) => {
                return Err(Error::Input(format!(
                    "{at}: row {} seed {} suite {} disagrees with another shard",
                    r.row, r.seed, r.suite
                )));
            }
            Some(_) => {}
            None => records.push(r),
        }
    }
    Ok(n)
}

/// A shard's record belongs to this run: its provenance, a row of table `t`, a seed below
/// the run's seed count.
fn check_shard_record(plan: &Plan, t: &PlannedTable, r: &Record, at: &str) -> Result<()> {
    plan.provenance.check(
        &r.provenance(),
        at,
        "merge only shards of one run (same --gamma, --map, suites, --profile, --seeds)",
    )?;
    if r.table != t.id || !t.rows.iter().any(|p| p.row.label == r.row) {
        return Err(Error::Input(format!(
            "{at}: table {} row {:?} is not a row of table {}",
            r.table, r.row, t.id
        )));
    }
    if r.seed >= plan.spec.seeds {
        return Err(Error::Input(format!(
            "{at}: field seed is {} but the run has {} seeds",
            r.seed, plan.spec.seeds
        )));
    }
    Ok(())
}
