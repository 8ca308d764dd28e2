//! Comparing a run with committed results, record by record, outside measured times.
//!
//! * [`compare`] matches records by (table, row, seed, suite) and compares every field of
//!   their [`report::deterministic_part`] (measured times blanked) as the raw CSV writes it:
//!   two records are equal when their CSV lines are byte-identical. Committed records written
//!   before records carried their provenance (empty `urlab_version`) are compared on their
//!   results only.
//! * `urlab reproduce` compares what it computed with the committed tables of its profile
//!   (`results/` for the default profile, `results/<profile>/` otherwise) and reports
//!   "N of M records equal outside measured times", writing the differences, if any, to
//!   `differences.csv` in the run's output directory ([`write_differences`]).
//! * `urlab reproduce --check` ([`reproduces`]) reruns the quick profile from scratch in a
//!   scratch directory and fails on any difference.

use super::report::{self, Record, RecordKey, SuiteId};
use super::tables::TableId;
use super::{Plan, RepCache, RunSpec};
use crate::error::{Error, Result};
use crate::io::{CsvWriter, csv_bytes};
use std::path::{Path, PathBuf};

/// One field of one record that differs (or a record present on one side only: field
/// `record`, value `present` / `absent`).
#[derive(Clone, Debug, PartialEq)]
pub struct Difference {
    pub table: TableId,
    pub row: String,
    pub seed: usize,
    pub suite: SuiteId,
    pub field: String,
    pub committed: String,
    pub this_run: String,
}

/// The outcome of [`compare`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Comparison {
    /// Records compared: the union of both sides' (table, row, seed, suite) keys.
    pub records: usize,
    /// Records byte-identical outside measured times.
    pub equal: usize,
    pub differences: Vec<Difference>,
}

impl Comparison {
    /// "N of M records equal outside measured times".
    pub fn line(&self) -> String {
        format!(
            "{} of {} records equal outside measured times",
            self.equal, self.records
        )
    }
    /// Adds another table's comparison.
    pub fn extend(&mut self, other: Comparison) {
        self.records += other.records;
        self.equal += other.equal;
        self.differences.extend(other.differences);
    }
}

type Key<'a> = RecordKey<'a>;

fn key(r: &Record) -> Key<'_> {
    r.key()
}

/// The header and each record's fields as the raw CSV writes them.
fn csv_fields(records: &[Record]) -> Result<(Vec<String>, Vec<Vec<String>>)> {
    let bytes = csv_bytes(records)?;
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_reader(bytes.as_slice());
    let header = reader
        .headers()
        .map_err(|e| Error::Failed(format!("csv: {e}")))?
        .iter()
        .map(String::from)
        .collect();
    let mut rows = Vec::new();
    for rec in reader.records() {
        let rec = rec.map_err(|e| Error::Failed(format!("csv: {e}")))?;
        rows.push(rec.iter().map(String::from).collect());
    }
    Ok((header, rows))
}

/// The records of both sides matched by key, each blanked to its deterministic part; counts
/// the keys in `out` and reports a key on one side only, or repeated, as a difference.
fn matched(expected: &[Record], actual: &[Record], out: &mut Comparison) -> Vec<(Record, Record)> {
    let find = |rs: &[Record], k: &Key| rs.iter().position(|r| key(r) == *k);
    let mut keys: Vec<Key> = Vec::new();
    for r in expected.iter().chain(actual) {
        let k = key(r);
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    out.records = keys.len();
    let mut pairs: Vec<(Record, Record)> = Vec::new();
    for k in &keys {
        let dup = |rs: &[Record]| rs.iter().filter(|r| key(r) == *k).count() > 1;
        let diff = |committed: &str, this_run: &str| Difference {
            table: k.table,
            row: k.row.to_string(),
            seed: k.seed,
            suite: k.suite,
            field: "record".into(),
            committed: committed.into(),
            this_run: this_run.into(),
        };
        match (find(expected, k), find(actual, k)) {
            (Some(_), Some(_)) if dup(expected) || dup(actual) => out.differences.push(diff(
                if dup(expected) { "repeated" } else { "present" },
                if dup(actual) { "repeated" } else { "present" },
            )),
            (Some(e), Some(a)) => {
                let (e, a) = (&expected[e], &actual[a]);
                pairs.push((
                    report::deterministic_part(&with_provenance_of(e, a)),
                    report::deterministic_part(a),
                ));
            }
            (Some(_), None) => out.differences.push(diff("present", "absent")),
            (None, Some(_)) => out.differences.push(diff("absent", "present")),
            (None, None) => unreachable!("a key comes from one side"),
        }
    }
    pairs
}

/// A committed record written before records carried their provenance (empty
/// `urlab_version`) takes `a`'s, so that it is compared on its results only.
fn with_provenance_of(e: &Record, a: &Record) -> Record {
    if !e.urlab_version.is_empty() {
        return e.clone();
    }
    Record {
        gamma: a.gamma,
        map_fingerprint: a.map_fingerprint.clone(),
        goal_fingerprint: a.goal_fingerprint.clone(),
        rni_fingerprint: a.rni_fingerprint.clone(),
        profile_fingerprint: a.profile_fingerprint.clone(),
        n_seeds: a.n_seeds,
        urlab_version: a.urlab_version.clone(),
        ..e.clone()
    }
}

/// Compares `actual` with `expected` record by record outside measured times. Records are
/// matched by (table, row, seed, suite); a key present twice on one side is compared once
/// (its first record) and reported as a difference of field `record`.
pub fn compare(expected: &[Record], actual: &[Record]) -> Result<Comparison> {
    let mut out = Comparison::default();
    let pairs = matched(expected, actual, &mut out);
    let (lhs, rhs): (Vec<Record>, Vec<Record>) = pairs.into_iter().unzip();
    let (header, e_rows) = csv_fields(&lhs)?;
    let (_, a_rows) = csv_fields(&rhs)?;
    for ((e, a), r) in e_rows.iter().zip(&a_rows).zip(&rhs) {
        if e == a {
            out.equal += 1;
            continue;
        }
        for ((name, x), y) in header.iter().zip(e).zip(a) {
            if x != y {
                out.differences.push(Difference {
                    table: r.table,
                    row: r.row.clone(),
                    seed: r.seed,
                    suite: r.suite,
                    field: name.clone(),
                    committed: x.clone(),
                    this_run: y.clone(),
                });
            }
        }
    }
    Ok(out)
}

/// Writes the differences as CSV (`table,row,seed,suite,field,committed,this_run`).
pub fn write_differences(path: &Path, differences: &[Difference]) -> Result<()> {
    let mut w = CsvWriter::new();
    w.record([
        "table",
        "row",
        "seed",
        "suite",
        "field",
        "committed",
        "this_run",
    ])?;
    for d in differences {
        w.record([
            d.table.to_string(),
            d.row.clone(),
            d.seed.to_string(),
            d.suite.to_string(),
            d.field.clone(),
            d.committed.clone(),
            d.this_run.clone(),
        ])?;
    }
    w.write_to(path)
}

/// The first `n` differences, one line each.
pub fn describe(differences: &[Difference], n: usize) -> Vec<String> {
    let mut lines: Vec<String> = differences
        .iter()
        .take(n)
        .map(|d| {
            format!(
                "  table {} {} seed {} {}: {} committed {:?}, this run {:?}",
                d.table, d.row, d.seed, d.suite, d.field, d.committed, d.this_run
            )
        })
        .collect();
    if differences.len() > n {
        lines.push(format!("  ... and {} more", differences.len() - n));
    }
    lines
}

/// The committed records a run of `plan` compares with: for every requested table, the
/// records of `<committed>/<stem>.csv` in the selected rows. `Err(reason)` when there is
/// nothing to compare with (no committed file, or committed under another provenance: the
/// reason names the field).
pub fn committed_for(
    plan: &Plan,
    committed: &Path,
) -> std::result::Result<Vec<(TableId, PathBuf, Vec<Record>)>, String> {
    if plan.spec.shard.is_some() {
        return Err("a shard is compared after `urlab merge`".into());
    }
    let mut out = Vec::new();
    for t in &plan.tables {
        let path = committed.join(format!("{}.csv", t.id.stem()));
        if !path.is_file() {
            return Err(format!("{}: no committed results", path.display()));
        }
        let records = report::read_raw(&path).map_err(|e| e.to_string())?;
        if let Some(first) = records.iter().find(|r| !r.urlab_version.is_empty()) {
            let diffs = plan.provenance.differences(&first.provenance());
            if let Some((field, ours, theirs)) = diffs.first() {
                return Err(format!(
                    "{} was made with {field} {theirs}, this run has {ours}",
                    path.display()
                ));
            }
        }
        let records = records
            .into_iter()
            .filter(|r| plan.selected(&r.row))
            .collect();
        out.push((t.id, path, records));
    }
    Ok(out)
}

/// Compares a run's records with the committed ones ([`committed_for`]).
pub fn compare_run(
    committed: &[(TableId, PathBuf, Vec<Record>)],
    results: &super::RunResults,
) -> Result<Comparison> {
    let mut all = Comparison::default();
    for (t, _, records) in committed {
        all.extend(compare(records, results.records(*t))?);
    }
    Ok(all)
}

/// Reruns `spec` (its tables, from scratch) in a scratch directory and compares every table
/// with `<committed>/<stem>.csv`; any difference is an error listing the first ones. The
/// committed files are read first; the scratch directory is removed whatever happens (and one
/// left by a killed check is swept by the next). `report` receives one line per table
/// reproduced.
pub fn reproduces(mut spec: RunSpec, committed: &Path, mut report: impl FnMut(&str)) -> Result<()> {
    let mut expected = Vec::new();
    for &t in &spec.tables {
        let path = committed.join(format!("{}.csv", t.stem()));
        let records = report::read_raw(&path)?;
        if records.is_empty() {
            return Err(Error::Input(format!(
                "{}: no committed {} results to check against",
                path.display(),
                spec.profile.name
            )));
        }
        expected.push((t, path, records));
    }
    sweep_scratch_dirs();
    let scratch = std::env::temp_dir().join(format!("urlab-check-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    spec.out_dir = scratch.clone();
    spec.fresh = true;
    let outcome = Plan::build(spec).and_then(|plan| super::run(&plan, &RepCache::new()));
    let _ = std::fs::remove_dir_all(&scratch);
    let fresh = outcome?;
    for (t, path, records) in expected {
        let got = fresh.records(t);
        let c = compare(&records, got)?;
        if !c.differences.is_empty() {
            return Err(Error::Failed(format!(
                "{}: {}; the differences:\n{}",
                path.display(),
                c.line(),
                describe(&c.differences, 10).join("\n")
            )));
        }
        report(&format!(
            "{}: reproduced ({} records)",
            path.display(),
            got.len()
        ));
    }
    Ok(())
}

/// Removes `urlab-check-PID` scratch directories whose process no longer runs (a check killed
/// by a timeout). Where liveness cannot be checked (no `/proc`), nothing is removed.
fn sweep_scratch_dirs() {
    let proc_dir = Path::new("/proc");
    if !proc_dir.join("self").exists() {
        return;
    }
    let Ok(entries) = std::fs::read_dir(std::env::temp_dir()) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        let Some(pid) = name
            .strip_prefix("urlab-check-")
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        if pid != std::process::id() && !proc_dir.join(pid.to_string()).exists() {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

/// Compares two runs outside measured times ([`compare`]); the error names
/// `origin`, the count of equal records and the first differences.
pub fn compare_deterministic(expected: &[Record], actual: &[Record], origin: &str) -> Result<()> {
    let c = compare(expected, actual)?;
    if c.differences.is_empty() {
        return Ok(());
    }
    Err(Error::Failed(format!(
        "{origin}: {}; the first differences:\n{}",
        c.line(),
        describe(&c.differences, 5).join("\n")
    )))
}
