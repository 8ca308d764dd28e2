//! `urlab reproduce --check`: a run, regenerated from scratch, must reproduce committed raw
//! results byte for byte outside measured times ([`super::report::compare_deterministic`]).

use super::{Plan, RepCache, RunSpec, report};
use crate::error::{Error, Result};
use std::path::Path;

/// Reruns `spec` (its tables, from scratch) in a scratch directory and compares every table
/// with `<committed>/<stem>.csv`. The committed files are read first; the scratch directory
/// is removed whatever happens. `report` receives one line per table reproduced.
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
    let scratch = std::env::temp_dir().join(format!("urlab-check-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    spec.out_dir = scratch.clone();
    spec.fresh = true;
    let outcome = Plan::build(spec).and_then(|plan| super::run(&plan, &RepCache::new()));
    let _ = std::fs::remove_dir_all(&scratch);
    let fresh = outcome?;
    for (t, path, records) in expected {
        let got = fresh.records(t);
        report::compare_deterministic(&records, got, &path.display().to_string())?;
        report(&format!(
            "{}: reproduced ({} records)",
            path.display(),
            got.len()
        ));
    }
    Ok(())
}
