//! The lab: runs table rows, as (learner, inference) pairs, over seeds and writes `results/`.
//!
//! `RunSpec` (cheap, validated) -> `Plan` (env, dataset, suites, exact truth per task, resolved
//! rows; built once) -> `run` (the runner consumes only the plan). Work is grouped by
//! (learner, seed): a representation is trained once and every row that uses it is evaluated
//! on it. Groups run in parallel with rayon, each single-threaded inside. After each group the
//! raw CSV is rewritten atomically, so an interrupted run resumes from what is on disk.

pub mod bench;
pub mod figures;
pub mod morl;
pub mod report;
pub mod tables;

use crate::data::Dataset;
use crate::env::GridWorld;
use crate::error::{Error, Result};
use crate::exact;
use crate::infer::Inferred;
use crate::learn::{Caps, Context};
use crate::profile::Profile;
use crate::registry::{self, InferenceEntry, LearnerEntry};
use crate::rng::derive_seed;
use crate::score::{self, TaskTruth};
use crate::tasks::{self, Suite};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use report::Record;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;
use tables::TableRow;

/// What the user asked for (validated before anything heavy is built).
#[derive(Clone, Debug)]
pub struct RunSpec {
    pub table: u8,
    pub seeds: usize,
    pub profile: Profile,
    pub gamma: f64,
    pub out_dir: PathBuf,
    /// Suites to use instead of the committed/generated ones (goal, rni).
    pub goal_csv: Option<PathBuf>,
    pub rni_csv: Option<PathBuf>,
    /// An ASCII map file instead of the built-in four-room map.
    pub map: Option<PathBuf>,
    pub show_progress: bool,
    /// Run only shard `i` of `n` (0-based) of the (row, seed) pairs: pair `k` (seed-major,
    /// table order) belongs to shard `k % n`.
    pub shard: Option<(usize, usize)>,
    /// Run only these rows (labels of the table); `None` runs every row.
    pub rows: Option<Vec<String>>,
}

impl RunSpec {
    pub fn validate(&self) -> Result<()> {
        crate::error::check_gamma(self.gamma)?;
        self.profile.validate()?;
        if tables::table(self.table).is_none() {
            return Err(Error::param(
                "reproduce",
                "table",
                format!("{} is not a table; use 3 or 4", self.table),
            ));
        }
        if let Some((i, n)) = self.shard
            && (n == 0 || i >= n)
        {
            return Err(Error::param(
                "reproduce",
                "shard",
                format!("{i}/{n} is not a shard: use i/n with 0 <= i < n"),
            ));
        }
        if self.seeds == 0 {
            return Err(Error::param("reproduce", "seeds", "must be at least 1"));
        }
        Ok(())
    }
}

/// A row resolved against the registries.
pub struct PlannedRow {
    pub row: TableRow,
    pub entries: Option<(&'static LearnerEntry, &'static InferenceEntry)>,
}

/// Everything the runner needs, built once.
pub struct Plan {
    pub spec: RunSpec,
    pub env: GridWorld,
    pub data: Dataset,
    pub suites: Vec<(Suite, Vec<TaskTruth>)>,
    pub rows: Vec<PlannedRow>,
}

impl Plan {
    pub fn build(spec: RunSpec) -> Result<Plan> {
        spec.validate()?;
        let env = match &spec.map {
            Some(path) => GridWorld::from_map_file(path)?,
            None => GridWorld::four_room(),
        };
        let data = Dataset::full_coverage(&env);
        let goal = match &spec.goal_csv {
            Some(p) => tasks::read_csv(p, env.n_states())?,
            None => tasks::goal_suite(&env),
        };
        let rni = match &spec.rni_csv {
            Some(p) => tasks::read_csv(p, env.n_states())?,
            None => tasks::rni_suite(&env, tasks::RNI_TASKS, tasks::RNI_SEED),
        };
        let goal = goal.subset(spec.profile.goal_tasks);
        let rni = rni.subset(spec.profile.rni_tasks);
        let mut suites = Vec::new();
        for mut suite in [goal, rni] {
            suite.name = if suites.is_empty() {
                "goal".into()
            } else {
                "rni".into()
            };
            let truths = suite
                .tasks
                .iter()
                .map(|t| TaskTruth::new(&env, t, spec.gamma))
                .collect::<Result<Vec<_>>>()?;
            suites.push((suite, truths));
        }
        let rows = tables::table(spec.table)
            .expect("validated")
            .iter()
            .map(|r| {
                let entries = match (
                    registry::learner(r.learner),
                    registry::inference(r.inference),
                ) {
                    (Some(l), Some(i)) if l.caps.covers(i.requires) => Some((l, i)),
                    _ => None,
                };
                PlannedRow { row: *r, entries }
            })
            .collect();
        let rows: Vec<PlannedRow> = match &spec.rows {
            None => rows,
            Some(wanted) => {
                for w in wanted {
                    if !rows.iter().any(|r| r.row.label == w) {
                        let labels: Vec<&str> = rows.iter().map(|r| r.row.label).collect();
                        return Err(Error::param(
                            "reproduce",
                            "rows",
                            format!(
                                "table {} has no row {w:?}; its rows are {}",
                                spec.table,
                                labels.join(", ")
                            ),
                        ));
                    }
                }
                rows
            }
        };
        Ok(Plan {
            spec,
            env,
            data,
            suites,
            rows,
        })
    }

    /// Whether (row, seed) is to run: the row is selected (`--rows`) and the pair belongs to
    /// this run's shard. Reports always cover every row of the table.
    pub fn in_shard(&self, row_index: usize, seed: usize) -> bool {
        if let Some(wanted) = &self.spec.rows
            && !wanted.iter().any(|w| w == self.rows[row_index].row.label)
        {
            return false;
        }
        match self.spec.shard {
            None => true,
            Some((i, n)) => (seed * self.rows.len() + row_index) % n == i,
        }
    }

    pub fn raw_path(&self) -> PathBuf {
        self.spec
            .out_dir
            .join(format!("table{}.csv", self.spec.table))
    }
}

/// Scores of one (row, seed, suite).
fn evaluate_row(
    plan: &Plan,
    row: &TableRow,
    inference: &InferenceEntry,
    rep: &dyn crate::learn::Representation,
    seed: usize,
    diagnostics: &str,
) -> Vec<Record> {
    let profile = &plan.spec.profile;
    let base = Context {
        env: &plan.env,
        data: &plan.data,
        gamma: plan.spec.gamma,
        profile,
        seed: derive_seed(
            seed as u64,
            &format!("infer/{}+{}", row.learner, row.inference),
        ),
    };
    let record = |suite: &str, n: usize, status: String| {
        Record::empty(plan.spec.table, row, seed, suite, n, status, profile.name)
    };
    let prepared = (inference.build)(profile).and_then(|inf| inf.prepare(rep, &base));
    let prepared = match prepared {
        Ok(p) => p,
        Err(e) => {
            return plan
                .suites
                .iter()
                .map(|(s, _)| record(&s.name, s.tasks.len(), format!("failed: {e}")))
                .collect();
        }
    };
    let mut out = Vec::new();
    for (suite, truths) in &plan.suites {
        let mut acc = Vec::new();
        let mut ret = Vec::new();
        let mut sm_err = Vec::new();
        let mut params = 0usize;
        let mut task_seconds = Vec::new();
        let mut status = "ok".to_string();
        for (k, (task, truth)) in suite.tasks.iter().zip(truths).enumerate() {
            let ctx = base.with_seed(derive_seed(base.seed, &format!("{}/{k}", suite.name)));
            let t0 = Instant::now();
            let inferred: Result<Inferred> = prepared.infer(task, &ctx);
            task_seconds.push(t0.elapsed().as_secs_f64());
            let inferred = match inferred {
                Ok(i) => i,
                Err(Error::Unsupported(m)) => {
                    status = format!("outside task class: {m}");
                    break;
                }
                Err(e) => {
                    status = format!("failed: {e}");
                    break;
                }
            };
            match score::score(&plan.env, &inferred.policy, task, truth, plan.spec.gamma) {
                Ok(s) => {
                    acc.push(s.accuracy);
                    ret.push(s.normalised_return);
                }
                Err(e) => {
                    status = format!("failed: {e}");
                    break;
                }
            }
            params = params.max(inferred.trainable_params);
            if let Some(m) = &inferred.predicted_measure
                && let Ok(exact_m) =
                    exact::successor_measure(&plan.env, &inferred.policy, plan.spec.gamma)
            {
                sm_err.push(exact::measure_error(&plan.env, m, &exact_m));
            }
        }
        let mut r = record(&suite.name, suite.tasks.len(), status.clone());
        if status == "ok" {
            let n = suite.tasks.len() as f64;
            r.accuracy = Some(acc.iter().sum::<f64>() / n);
            r.normalised_return = Some(ret.iter().sum::<f64>() / n);
            r.trainable_params = Some(params as u64);
            r.inference_seconds_per_task = Some(task_seconds.iter().sum::<f64>() / n);
            r.task_seconds = task_seconds;
            r.sm_error =
                (!sm_err.is_empty()).then(|| sm_err.iter().sum::<f64>() / sm_err.len() as f64);
            r.diagnostics = diagnostics.to_string();
        }
        out.push(r);
    }
    out
}

/// Runs the plan, writing the raw CSV after each group and the summary and Markdown at the end.
/// Returns every record (old and new).
pub fn run(plan: &Plan) -> Result<Vec<Record>> {
    let raw_path = plan.raw_path();
    let mut existing = report::read_raw(&raw_path)?;
    // Keep finished results of this profile; rows that were not implemented or failed rerun.
    existing.retain(|r| {
        r.profile == plan.spec.profile.name
            && r.status != "not implemented"
            && !r.status.starts_with("failed")
    });
    let is_done = |existing: &[Record], label: &str, seed: usize| {
        plan.suites.iter().all(|(s, _)| {
            existing
                .iter()
                .any(|r| r.row == label && r.seed == seed && r.suite == s.name)
        })
    };
    // An interrupted run resumes; a run whose every target (selected row, seed in this shard)
    // is already on disk is a finished run, and running it again regenerates those targets.
    let targets: Vec<(&str, usize)> = (0..plan.spec.seeds)
        .flat_map(|seed| {
            plan.rows
                .iter()
                .enumerate()
                .filter(move |(ri, _)| plan.in_shard(*ri, seed))
                .map(move |(_, pr)| (pr.row.label, seed))
        })
        .collect();
    if targets
        .iter()
        .all(|&(label, seed)| is_done(&existing, label, seed))
    {
        existing.retain(|r| {
            !targets
                .iter()
                .any(|&(label, seed)| r.row == label && r.seed == seed)
        });
    }
    let done = |label: &str, seed: usize| is_done(&existing, label, seed);
    let mut records: Vec<Record> = existing.clone();
    // Rows that are not implemented are recorded without running anything.
    for (ri, pr) in plan.rows.iter().enumerate() {
        if pr.entries.is_none() {
            for seed in 0..plan.spec.seeds {
                if plan.in_shard(ri, seed) && !done(pr.row.label, seed) {
                    for (s, _) in &plan.suites {
                        records.push(Record::empty(
                            plan.spec.table,
                            &pr.row,
                            seed,
                            &s.name,
                            s.tasks.len(),
                            "not implemented".into(),
                            plan.spec.profile.name,
                        ));
                    }
                }
            }
        }
    }
    // Groups: (learner, seed) -> the rows to evaluate on that representation.
    let mut groups: Vec<(
        &'static LearnerEntry,
        usize,
        Vec<(&TableRow, &'static InferenceEntry)>,
    )> = Vec::new();
    for seed in 0..plan.spec.seeds {
        for (ri, pr) in plan.rows.iter().enumerate() {
            let Some((l, i)) = pr.entries else { continue };
            if !plan.in_shard(ri, seed) || done(pr.row.label, seed) {
                continue;
            }
            match groups
                .iter_mut()
                .find(|g| g.0.name == l.name && g.1 == seed)
            {
                Some(g) => g.2.push((&pr.row, i)),
                None => groups.push((l, seed, vec![(&pr.row, i)])),
            }
        }
    }
    let total: usize = groups.iter().map(|g| g.2.len()).sum();
    let bar = if plan.spec.show_progress {
        ProgressBar::new(total as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} (row, seed) {msg}")
            .expect("static template")
            .progress_chars("=> "),
    );
    let shared = Mutex::new(records);
    let write_lock = Mutex::new(());
    groups.par_iter().try_for_each(|(learner, seed, rows)| -> Result<()> {
        bar.set_message(format!("training {} seed {seed}", learner.name));
        let ctx = Context {
            env: &plan.env,
            data: &plan.data,
            gamma: plan.spec.gamma,
            profile: &plan.spec.profile,
            seed: derive_seed(*seed as u64, &format!("learn/{}", learner.name)),
        };
        let t0 = Instant::now();
        let trained = (learner.build)(&plan.spec.profile).and_then(|l| l.train(&ctx));
        let train_seconds = t0.elapsed().as_secs_f64();
        let mut new_records = Vec::new();
        match trained {
            Ok(rep) => {
                let declared = learner.caps;
                let actual = Caps::of(rep.as_ref());
                if declared != actual {
                    return Err(Error::Failed(format!(
                        "learner {} declares capabilities {:?} but its representation exposes {:?}",
                        learner.name,
                        declared.names(),
                        actual.names()
                    )));
                }
                let mut diag: Vec<String> = rep.diagnostics().iter().map(|(k, v)| format!("{k}={v:.4}")).collect();
                diag.insert(0, format!("train_s={train_seconds:.2}"));
                let diag = diag.join(";");
                for (row, inf) in rows {
                    let recs = evaluate_row(plan, row, inf, rep.as_ref(), *seed, &diag);
                    let line = report::one_line(row.label, *seed, &recs);
                    if bar.is_hidden() {
                        if plan.spec.show_progress {
                            eprintln!("{line}");
                        }
                    } else {
                        bar.println(line);
                    }
                    new_records.extend(recs);
                    bar.inc(1);
                }
            }
            Err(e) => {
                for (row, _) in rows {
                    for (s, _) in &plan.suites {
                        new_records.push(Record::empty(
                            plan.spec.table,
                            row,
                            *seed,
                            &s.name,
                            s.tasks.len(),
                            format!("failed: training {}: {e}", learner.name),
                            plan.spec.profile.name,
                        ));
                    }
                    bar.inc(1);
                }
            }
        }
        let _guard = write_lock.lock().expect("writer lock");
        let snapshot = {
            let mut all = shared.lock().expect("records lock");
            all.extend(new_records);
            all.clone()
        };
        report::write_raw(&raw_path, &snapshot)
    })?;
    bar.finish_and_clear();
    let mut records = shared.into_inner().expect("records lock");
    report::sort_records(&mut records, plan);
    report::write_raw(&raw_path, &records)?;
    report::write_summary(plan, &records)?;
    Ok(records)
}

/// Merges shard outputs (raw CSVs of the same table and profile) into one raw CSV, summary and
/// Markdown in `plan.spec.out_dir`. A (row, seed, suite) present in two shards must agree
/// outside measured times.
pub fn merge(plan: &Plan, shard_dirs: &[PathBuf]) -> Result<Vec<Record>> {
    let mut records: Vec<Record> = Vec::new();
    for dir in shard_dirs {
        let path = dir.join(format!("table{}.csv", plan.spec.table));
        if !path.exists() {
            return Err(Error::Input(format!(
                "{}: no such shard output",
                path.display()
            )));
        }
        for r in report::read_raw(&path)? {
            if r.profile != plan.spec.profile.name {
                return Err(Error::Input(format!(
                    "{}: record for row {} seed {} has profile {}, expected {}",
                    path.display(),
                    r.row,
                    r.seed,
                    r.profile,
                    plan.spec.profile.name
                )));
            }
            match records
                .iter()
                .find(|e| e.row == r.row && e.seed == r.seed && e.suite == r.suite)
            {
                Some(e) if report::deterministic_part(e) != report::deterministic_part(&r) => {
                    return Err(Error::Input(format!(
                        "{}: row {} seed {} suite {} disagrees with another shard",
                        path.display(),
                        r.row,
                        r.seed,
                        r.suite
                    )));
                }
                Some(_) => {}
                None => records.push(r),
            }
        }
    }
    report::sort_records(&mut records, plan);
    report::write_raw(&plan.raw_path(), &records)?;
    report::write_summary(plan, &records)?;
    Ok(records)
}
