//! The run journal: `<out>/.journal`, written when a run into `<out>` starts computing and
//! removed when it has written every file. A journal found by the next run means the previous
//! one was interrupted: the next run with the same provenance resumes it (its finished records
//! are kept), one with another provenance is refused naming the field. Without a journal, a
//! run whose every selected record is already in `<out>` has nothing to do.
//!
//! Format: `#` comment lines, then `key = value` lines: `started_unix` (seconds), `tables`
//! and the run's provenance under the raw CSV's column names.

use super::Plan;
use super::provenance::Provenance;
use crate::error::{Error, Result};
use std::path::PathBuf;

/// What an interrupted run's journal says.
#[derive(Clone, Debug, PartialEq)]
pub struct Journal {
    pub started_unix: u64,
    pub tables: String,
    pub provenance: Provenance,
}

pub fn path(plan: &Plan) -> PathBuf {
    plan.spec.out_dir.join(".journal")
}

fn tables(plan: &Plan) -> String {
    plan.tables
        .iter()
        .map(|t| t.id.to_string())
        .collect::<Vec<_>>()
        .join(",")
}

/// The journal of an interrupted run in the plan's output directory, if any, checked against
/// the plan's provenance.
pub fn read(plan: &Plan) -> Result<Option<Journal>> {
    let path = path(plan);
    if std::fs::symlink_metadata(&path).is_err() {
        return Ok(None);
    }
    let origin = path.display().to_string();
    let text = crate::io::read_text(&path)?;
    let mut fields: Vec<(String, String, usize)> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let Some((k, v)) = line.split_once('=') else {
            return Err(Error::Input(format!(
                "{origin}, line {}: expected `key = value`; delete the journal or rerun with --fresh",
                i + 1
            )));
        };
        fields.push((k.trim().to_string(), v.trim().to_string(), i + 1));
    }
    let get = |k: &str| -> Result<String> {
        fields
            .iter()
            .find(|f| f.0 == k)
            .map(|f| f.1.clone())
            .ok_or_else(|| {
                Error::Input(format!(
                    "{origin}: no `{k}` line; delete the journal or rerun with --fresh"
                ))
            })
    };
    let number = |k: &str| -> Result<u64> {
        get(k)?.parse().map_err(|_| {
            Error::Input(format!(
                "{origin}: `{k}` is not a whole number; delete the journal or rerun with --fresh"
            ))
        })
    };
    let gamma = get("gamma")?;
    let provenance = Provenance {
        profile: get("profile")?,
        gamma: gamma.parse().map_err(|_| {
            Error::Input(format!(
                "{origin}: gamma {gamma:?} is not a number; delete the journal or rerun with --fresh"
            ))
        })?,
        map: get("map_fingerprint")?,
        goal_tasks: get("goal_fingerprint")?,
        rni_tasks: get("rni_fingerprint")?,
        profile_hash: get("profile_fingerprint")?,
        seeds: number("n_seeds")? as usize,
        version: get("urlab_version")?,
    };
    plan.provenance.check(
        &provenance,
        &format!("{origin} (an interrupted run)"),
        "rerun it with its own arguments to finish it, or with --fresh to start over",
    )?;
    Ok(Some(Journal {
        started_unix: number("started_unix")?,
        tables: get("tables")?,
        provenance,
    }))
}

/// Writes the journal: the run has started and has not finished.
pub fn start(plan: &Plan) -> Result<()> {
    let p = &plan.provenance;
    let started = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let text = format!(
        "# urlab run journal: a run into this directory started and has not finished.\n\
         # `urlab reproduce` with the same arguments resumes it; --fresh starts over.\n\
         started_unix = {started}\ntables = {}\nprofile = {}\ngamma = {}\nmap_fingerprint = {}\n\
         goal_fingerprint = {}\nrni_fingerprint = {}\nprofile_fingerprint = {}\nn_seeds = {}\n\
         urlab_version = {}\n",
        tables(plan),
        p.profile,
        p.gamma,
        p.map,
        p.goal_tasks,
        p.rni_tasks,
        p.profile_hash,
        p.seeds,
        p.version
    );
    crate::io::write_atomic(&path(plan), text.as_bytes())
}

/// Removes the journal: every file of the run is written.
pub fn finish(plan: &Plan) -> Result<()> {
    match std::fs::remove_file(path(plan)) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(Error::io(path(plan), e)),
        _ => Ok(()),
    }
}
