//! Resume and schedule: what a run keeps from disk, what it fills from pairs finished in
//! another table, and the (learner, seed) groups it still has to compute.
//!
//! Records on disk whose provenance equals the run's are kept; a (row, seed) with finished
//! records (ok or outside the task class) is not recomputed, and a pair finished in one table
//! fills the rows that name it in the others. Records that failed or were not implemented
//! rerun. A record whose provenance differs is an error naming the field. `fresh` ignores what
//! is on disk. Groups are sorted by seed, then by the learner's registry order: a stable
//! schedule.

use super::plan::{Plan, PlannedRow, PlannedTable};
use super::record::{Record, Status};
use super::report;
use super::tables::TableId;
use crate::error::{Error, Result};
use crate::registry::{InferenceEntry, LearnerEntry};
use std::collections::HashMap;

/// A (learner, inference, seed): trained once and evaluated once, whichever rows name it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct PairKey {
    pub learner: &'static str,
    pub inference: &'static str,
    pub seed: usize,
}

impl PairKey {
    /// The pair a planned row names, on `seed`.
    pub fn of(row: &PlannedRow, seed: usize) -> Self {
        PairKey {
            learner: row.row.learner,
            inference: row.row.inference,
            seed,
        }
    }
}

/// One (learner, seed) group: the distinct inference phases to evaluate on it.
pub struct Group {
    pub learner: &'static LearnerEntry,
    pub seed: usize,
    pub phases: Vec<&'static InferenceEntry>,
}

impl Group {
    /// Whether the group evaluates the pair (learner, inference, seed).
    pub fn computes(&self, learner: &str, inference: &str, seed: usize) -> bool {
        self.learner.name == learner
            && self.seed == seed
            && self.phases.iter().any(|p| p.name == inference)
    }
}

/// What a run starts from.
pub struct Schedule {
    /// Per requested table, the records kept (from disk, filled from finished pairs, or
    /// `not implemented`).
    pub kept: Vec<Vec<Record>>,
    /// The groups to compute, in schedule order.
    pub groups: Vec<Group>,
    /// How many (row, seed) were filled from a pair finished in another row.
    pub filled: usize,
}

impl Schedule {
    /// How many (learner, inference, seed) the groups evaluate.
    pub fn pairs(&self) -> usize {
        self.groups.iter().map(|g| g.phases.len()).sum()
    }
}

/// The schedule of `plan` against what is in its output directory.
pub fn schedule(plan: &Plan) -> Result<Schedule> {
    let mut kept: Vec<Vec<Record>> = Vec::new();
    for t in &plan.tables {
        kept.push(if plan.spec.fresh {
            Vec::new()
        } else {
            resumable_records(plan, t)?
        });
    }
    let finished = finished_pairs(plan, &kept);
    let mut out = Schedule {
        kept,
        groups: Vec::new(),
        filled: 0,
    };
    for seed in 0..plan.spec.seeds {
        for (ti, t) in plan.tables.iter().enumerate() {
            for pr in &t.rows {
                out.row(plan, ti, t.id, pr, seed, &finished);
            }
        }
    }
    let order = plan.learners();
    out.groups.sort_by_key(|g| {
        let li = order.iter().position(|l| l.name == g.learner.name);
        (g.seed, li.unwrap_or(usize::MAX))
    });
    Ok(out)
}

impl Schedule {
    /// Schedules one (row, seed) of table `ti`: skipped when not selected, finished or in
    /// another shard; `not implemented` when unregistered; filled from a finished pair; or
    /// added to its (learner, seed) group.
    fn row(
        &mut self,
        plan: &Plan,
        ti: usize,
        table: TableId,
        pr: &PlannedRow,
        seed: usize,
        finished: &HashMap<PairKey, Vec<Record>>,
    ) {
        let label = pr.row.label;
        if !plan.selected(label) || has_all_suites(plan, &self.kept[ti], label, seed) {
            return;
        }
        let Some((learner, inference)) = pr.entries else {
            for s in &plan.suites {
                self.kept[ti].push(Record::empty(
                    table,
                    &pr.row,
                    seed,
                    s.id,
                    s.suite.tasks.len(),
                    Status::NotImplemented,
                    &plan.provenance,
                ));
            }
            return;
        };
        if !plan.in_shard(learner.name, seed) {
            return;
        }
        self.kept[ti].retain(|r| !(r.row == label && r.seed == seed));
        if let Some(recs) = finished.get(&PairKey::of(pr, seed)) {
            self.kept[ti].extend(recs.iter().map(|r| r.relabelled(table, &pr.row)));
            self.filled += 1;
            return;
        }
        let group = self
            .groups
            .iter_mut()
            .find(|g| g.learner.name == learner.name && g.seed == seed);
        match group {
            Some(g) if g.phases.iter().any(|p| p.name == inference.name) => {}
            Some(g) => g.phases.push(inference),
            None => self.groups.push(Group {
                learner,
                seed,
                phases: vec![inference],
            }),
        }
    }
}

/// Finished pair results of any table, by pair (the first row naming a pair wins).
fn finished_pairs(plan: &Plan, kept: &[Vec<Record>]) -> HashMap<PairKey, Vec<Record>> {
    let mut finished = HashMap::new();
    for (ti, t) in plan.tables.iter().enumerate() {
        for pr in &t.rows {
            for seed in 0..plan.spec.seeds {
                let key = PairKey::of(pr, seed);
                if finished.contains_key(&key)
                    || !has_all_suites(plan, &kept[ti], pr.row.label, seed)
                {
                    continue;
                }
                let recs = kept[ti]
                    .iter()
                    .filter(|r| r.row == pr.row.label && r.seed == seed)
                    .cloned()
                    .collect();
                finished.insert(key, recs);
            }
        }
    }
    finished
}

/// Reads table `id`'s raw CSV for resuming: every record must carry the run's provenance,
/// name a row of the table and a seed below the seed count. Returns the finished records.
fn resumable_records(plan: &Plan, planned: &PlannedTable) -> Result<Vec<Record>> {
    let path = plan.raw_path(planned.id);
    let origin = path.display().to_string();
    let records = report::read_raw(&path)?;
    let hint = "rerun with --fresh to regenerate, or write to another --out";
    for (i, r) in records.iter().enumerate() {
        let at = format!("{origin}, record {} (line {})", i + 1, i + 2);
        plan.provenance.check(&r.provenance(), &at, hint)?;
        if r.table != planned.id {
            return Err(Error::Input(format!(
                "{at}: field table is {} but the file holds table {}",
                r.table, planned.id
            )));
        }
        if r.seed >= plan.spec.seeds {
            return Err(Error::Input(format!(
                "{at}: field seed is {} but the run has {} seeds",
                r.seed, plan.spec.seeds
            )));
        }
    }
    Ok(records
        .into_iter()
        .filter(|r| r.status.is_final() && planned.rows.iter().any(|p| p.row.label == r.row))
        .collect())
}

/// Whether `records` hold every suite of (row, seed).
fn has_all_suites(plan: &Plan, records: &[Record], label: &str, seed: usize) -> bool {
    plan.suites.iter().all(|s| {
        records
            .iter()
            .any(|r| r.row == label && r.seed == seed && r.suite == s.id)
    })
}
