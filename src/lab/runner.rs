//! The runner: consumes a [`Plan`], computes the groups its [`schedule`] leaves, and writes
//! every table's raw CSV after each group and the summaries and Markdown at the end.
//!
//! Groups run in parallel with rayon (`--jobs`), each single-threaded inside. When a resumed
//! run retrains a learner, every record of that (learner, seed) takes the new `train_s`, so
//! each (learner, seed) carries one training.

use super::cache::{RepCache, Trained};
use super::cost::{self, Clock, CostRow, PairCost};
use super::data_cmd;
use super::evaluate::{evaluate_pair, training_failed};
use super::journal;
use super::plan::{Plan, PlannedTable};
use super::record::Record;
use super::report;
use super::schedule::{self, Group, Schedule};
use super::tables::TableId;
use crate::error::Result;
use crate::registry::InferenceEntry;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use std::io::{IsTerminal, Write};
use std::sync::{Arc, Mutex};

/// Every record of one run, per requested table (table order, then seed, then suite).
pub struct RunResults {
    pub tables: Vec<(TableId, Vec<Record>)>,
    /// Every selected record was already in the output directory (no journal): nothing was
    /// computed or written.
    pub nothing_to_do: bool,
    /// The journal of the interrupted run this one resumed.
    pub resumed: Option<journal::Journal>,
    /// The `cost.csv` lines written so far (pairs of this run and of the run it resumed).
    pub cost: Vec<CostRow>,
}

impl RunResults {
    /// The records of table `id` (empty when it was not requested).
    pub fn records(&self, id: TableId) -> &[Record] {
        self.tables
            .iter()
            .find(|(t, _)| *t == id)
            .map(|(_, r)| r.as_slice())
            .unwrap_or(&[])
    }
    /// Every record of every table.
    pub fn all(&self) -> Vec<Record> {
        self.tables
            .iter()
            .flat_map(|(_, r)| r.iter().cloned())
            .collect()
    }
}

/// Runs the plan, writing every table's raw CSV after each group and the summaries and
/// Markdown at the end. Representations come from (and stay in) `cache`.
pub fn run(plan: &Plan, cache: &RepCache) -> Result<RunResults> {
    let _lock = crate::io::DirLock::acquire(&plan.spec.out_dir)?;
    crate::io::sweep_temp_files(&plan.spec.out_dir);
    let resumed = interrupted_run(plan)?;
    if !plan.default_data {
        data_cmd::write_run_coverage(plan)?;
    }
    let Schedule {
        kept,
        groups,
        filled,
    } = schedule::schedule(plan)?;
    if groups.is_empty()
        && filled == 0
        && resumed.is_none()
        && !plan.spec.fresh
        && plan.outputs_on_disk()
    {
        let mut tables = Vec::new();
        for (t, mut recs) in plan.tables.iter().zip(kept) {
            report::sort_records(&mut recs, plan, t);
            tables.push((t.id, recs));
        }
        return Ok(RunResults {
            tables,
            nothing_to_do: true,
            resumed: None,
            cost: Vec::new(),
        });
    }
    journal::start(plan)?;
    // An interrupted run's cost lines stay, but for the pairs computed again.
    let cost_rows = match resumed {
        Some(_) => cost::resumed(&plan.spec.out_dir, |learner, inference, seed| {
            groups.iter().any(|g| g.computes(learner, inference, seed))
        }),
        None => Vec::new(),
    };
    let bar = progress_bar(plan, groups.iter().map(|g| g.phases.len()).sum());
    let shared = Shared {
        records: Mutex::new(kept),
        cost: Mutex::new(cost_rows),
        write: Mutex::new(()),
    };
    groups
        .par_iter()
        .try_for_each(|g| run_group(plan, cache, g, &bar, &shared))?;
    bar.finish_and_clear();
    shared.finish(plan, resumed)
}

/// The journal of an interrupted run in the output directory (announced on stderr), unless
/// the run is fresh.
fn interrupted_run(plan: &Plan) -> Result<Option<journal::Journal>> {
    if plan.spec.fresh {
        return Ok(None);
    }
    let resumed = journal::read(plan)?;
    if let Some(j) = &resumed
        && plan.spec.show_progress
    {
        let _ = writeln!(
            std::io::stderr(),
            "resuming the interrupted run in {} (tables {}, started at unix time {}; --fresh starts over)",
            plan.spec.out_dir.display(),
            j.tables,
            j.started_unix
        );
    }
    Ok(resumed)
}

/// A bar with ETA on a terminal when progress is shown; hidden otherwise.
fn progress_bar(plan: &Plan, total: usize) -> ProgressBar {
    let bar = if plan.spec.show_progress && std::io::stderr().is_terminal() {
        ProgressBar::new(total as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} (learner, inference, seed), ETA {eta} {msg}",
        )
        .expect("static template")
        .progress_chars("=> "),
    );
    bar
}

/// Prints a progress line on stderr; a closed stderr is ignored.
fn say(bar: &ProgressBar, line: &str) {
    if bar.is_hidden() {
        let _ = writeln!(std::io::stderr(), "{line}");
    } else {
        bar.println(line);
    }
}

/// Trains a group's learner (through the cache) and evaluates each of its phases.
fn run_group(
    plan: &Plan,
    cache: &RepCache,
    g: &Group,
    bar: &ProgressBar,
    shared: &Shared,
) -> Result<()> {
    bar.set_message(format!("training {} seed {}", g.learner.name, g.seed));
    let t_train = Clock::start();
    let trained = cache.get_or_train(plan, g.learner, g.seed);
    let train_cpu = t_train.seconds();
    let mut evaluated: Vec<(&'static str, Vec<Record>)> = Vec::new();
    let mut group_cost: Vec<CostRow> = Vec::new();
    for inf in &g.phases {
        let (recs, pair_cost) = evaluate_phase(plan, g, inf, &trained);
        let labels = plan.pair_labels(g.learner.name, inf.name);
        let first = group_cost.is_empty();
        group_cost.push(pair_cost.row(
            &labels,
            g.learner.name,
            inf.name,
            g.seed,
            first.then_some(train_cpu),
        ));
        if plan.spec.show_progress {
            say(bar, &report::one_line(&labels, g.seed, &recs));
        }
        bar.inc(1);
        evaluated.push((inf.name, recs));
    }
    let train_s = trained.as_ref().ok().map(|t| t.train_s);
    shared.store(plan, g, &evaluated, train_s, group_cost)
}

/// The records of one phase of a group, labelled with the first row that names the pair:
/// evaluated when the learner trained, `failed` otherwise.
fn evaluate_phase(
    plan: &Plan,
    g: &Group,
    inf: &InferenceEntry,
    trained: &Result<Arc<Trained>>,
) -> (Vec<Record>, PairCost) {
    let (t, pr) = plan
        .rows()
        .find(|(_, r)| r.row.learner == g.learner.name && r.row.inference == inf.name)
        .expect("a group's phases come from table rows");
    match trained {
        Ok(tr) => evaluate_pair(plan, t, &pr.row, inf, tr, g.seed),
        Err(e) => (
            training_failed(plan, t, &pr.row, g.seed, g.learner.name, e),
            PairCost::default(),
        ),
    }
}

/// What the groups share: every table's records and the cost lines so far, and the lock
/// that orders their writes.
struct Shared {
    records: Mutex<Vec<Vec<Record>>>,
    cost: Mutex<Vec<CostRow>>,
    write: Mutex<()>,
}

impl Shared {
    /// Puts a group's records into every row naming its pairs and rewrites every table's raw
    /// CSV and `cost.csv`.
    fn store(
        &self,
        plan: &Plan,
        g: &Group,
        evaluated: &[(&'static str, Vec<Record>)],
        train_s: Option<f64>,
        group_cost: Vec<CostRow>,
    ) -> Result<()> {
        let _guard = self.write.lock().expect("writer lock");
        let snapshot: Vec<Vec<Record>> = {
            let mut all = self.records.lock().expect("records lock");
            for (t, records) in plan.tables.iter().zip(all.iter_mut()) {
                place(plan, t, records, g, evaluated, train_s);
            }
            all.clone()
        };
        for (t, recs) in plan.tables.iter().zip(&snapshot) {
            report::write_raw(&plan.raw_path(t.id), recs)?;
        }
        let costs = {
            let mut c = self.cost.lock().expect("cost lock");
            c.extend(group_cost);
            c.clone()
        };
        cost::write(&plan.spec.out_dir, &costs)
    }

    /// Writes the final `cost.csv`, raw CSVs, summaries and Markdown, and ends the journal.
    fn finish(self, plan: &Plan, resumed: Option<journal::Journal>) -> Result<RunResults> {
        let cost_rows = self.cost.into_inner().expect("cost lock");
        cost::write(&plan.spec.out_dir, &cost_rows)?;
        let mut out = Vec::new();
        let records = self.records.into_inner().expect("records lock");
        for (t, mut recs) in plan.tables.iter().zip(records) {
            report::sort_records(&mut recs, plan, t);
            report::write_raw(&plan.raw_path(t.id), &recs)?;
            report::write_summary(plan, t, &recs)?;
            out.push((t.id, recs));
        }
        journal::finish(plan)?;
        Ok(RunResults {
            tables: out,
            nothing_to_do: false,
            resumed,
            cost: cost_rows,
        })
    }
}

/// A group's records in table `t`: each selected row naming one of its pairs takes them
/// (relabelled); every record of the (learner, seed) takes this training's time.
fn place(
    plan: &Plan,
    t: &PlannedTable,
    records: &mut Vec<Record>,
    g: &Group,
    evaluated: &[(&'static str, Vec<Record>)],
    train_s: Option<f64>,
) {
    for pr in &t.rows {
        let Some((_, recs)) = evaluated
            .iter()
            .find(|(inf, _)| pr.row.learner == g.learner.name && pr.row.inference == *inf)
        else {
            continue;
        };
        if !plan.selected(pr.row.label) {
            continue;
        }
        records.retain(|r| !(r.row == pr.row.label && r.seed == g.seed));
        records.extend(recs.iter().map(|r| r.relabelled(t.id, &pr.row)));
    }
    if let Some(s) = train_s {
        for r in records
            .iter_mut()
            .filter(|r| r.learner == g.learner.name && r.seed == g.seed)
        {
            r.train_s = Some(s);
        }
    }
}
