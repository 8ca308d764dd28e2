//! The lab: runs table rows, as (learner, inference) pairs, over seeds and writes `results/`.
//!
//! `RunSpec` (cheap, validated) -> `Plan` (env, dataset, suites, exact truth per task, the
//! resolved rows of every requested table, the run's provenance; built once) -> `run` (the
//! runner consumes only the plan).
//!
//! * One plan covers every requested table. Work is grouped by (learner, seed): the learner
//!   trains once (through the [`RepCache`]), each distinct (learner, inference) pair of the
//!   group is evaluated once, and its records are written into every row of every table that
//!   names the pair. Groups run in parallel with rayon (`--jobs`), each single-threaded inside.
//! * Shards are cut by (learner, seed) group: group `k` (seed-major, learners in registry
//!   order among those the requested tables use) belongs to shard `k % n`, so a learner trains
//!   in exactly one shard.
//! * Resume (the default): records on disk whose provenance equals the run's are kept; a
//!   (row, seed) with finished records (ok or outside the task class) is not recomputed, and a
//!   pair finished in one table fills the rows that name it in the others. Records that failed
//!   or were not implemented rerun. A record whose provenance differs is an error naming the
//!   field. `fresh` ignores what is on disk. After each group every table's raw CSV is
//!   rewritten atomically. When a resumed run retrains a learner, every record of that
//!   (learner, seed) takes the new `train_s`, so each (learner, seed) carries one training.

pub mod ablations;
pub mod bench;
pub mod byo;
pub mod check;
pub mod cost;
pub mod data_cmd;
pub mod describe;
pub mod export;
pub mod figures;
pub mod journal;
pub mod morl;
pub mod probes;
pub mod provenance;
pub mod regret;
pub mod report;
pub mod stats;
pub mod sweep;
pub mod tables;
pub mod temporal;
pub mod tuning;

use crate::contract::Inferred;
use crate::contract::{Caps, Context, Representation};
use crate::coverage;
use crate::data::{DataParams, Dataset};
use crate::env::GridWorld;
use crate::error::{Error, Result};
use crate::exact;
use crate::profile::Profile;
use crate::registry::{self, InferenceEntry, LearnerEntry};
use crate::rng::derive_seed;
use crate::score::{self, TaskTruth};
use crate::tasks::{self, Suite};
use indicatif::{ProgressBar, ProgressStyle};
use provenance::Provenance;
use rayon::prelude::*;
use report::{Record, Status};
use std::collections::HashMap;
use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Instant;
use tables::{TableId, TableRow};

/// Most seeds a run accepts.
pub const MAX_SEEDS: usize = 1000;

/// What the user asked for (validated before anything heavy is built).
#[derive(Clone, Debug)]
pub struct RunSpec {
    /// The tables to run, in order (duplicates are ignored).
    pub tables: Vec<TableId>,
    pub seeds: usize,
    pub profile: Profile,
    pub gamma: f64,
    pub out_dir: PathBuf,
    /// Suites to use instead of the committed/generated ones (goal, rni).
    pub goal_csv: Option<PathBuf>,
    pub rni_csv: Option<PathBuf>,
    /// A map spec instead of the built-in four-room map: an ASCII map file or `four-room:N`
    /// ([`GridWorld::from_spec`]). The dynamics come from the profile's `[env] slip`.
    pub map: Option<PathBuf>,
    /// Report progress on stderr: a bar with ETA on a terminal, one line per pair otherwise.
    pub show_progress: bool,
    /// Run only shard `i` of `n` (0-based) of the (learner, seed) groups.
    pub shard: Option<(usize, usize)>,
    /// Run only these rows (labels of any requested table); `None` runs every row.
    pub rows: Option<Vec<String>>,
    /// Ignore results on disk and regenerate every selected row (default: resume).
    pub fresh: bool,
}

impl RunSpec {
    pub fn validate(&self) -> Result<()> {
        crate::error::check_gamma(self.gamma)?;
        registry::check_profile(&self.profile)?;
        if self.tables.is_empty() {
            return Err(Error::param(
                "reproduce",
                "table",
                "no table requested; use 3, 4 or beyond",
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
        if self.seeds == 0 || self.seeds > MAX_SEEDS {
            return Err(Error::param(
                "reproduce",
                "seeds",
                format!("{} is not in 1..={MAX_SEEDS}", self.seeds),
            ));
        }
        Ok(())
    }
}

/// A row resolved against the registries.
pub struct PlannedRow {
    pub row: TableRow,
    pub entries: Option<(&'static LearnerEntry, &'static InferenceEntry)>,
}

/// One requested table, its rows resolved.
pub struct PlannedTable {
    pub id: TableId,
    pub rows: Vec<PlannedRow>,
}

/// Everything the runner needs, built once.
pub struct Plan {
    pub spec: RunSpec,
    pub env: GridWorld,
    /// The dataset of each seed (`[data]`; one per seed, shared by every family of the seed).
    pub datasets: Vec<Dataset>,
    /// Whether `[data]` is the default section (full dataset, full batch).
    pub default_data: bool,
    pub suites: Vec<(Suite, Vec<TaskTruth>)>,
    pub tables: Vec<PlannedTable>,
    /// What every record of this run carries (and what resume and merge check).
    pub provenance: Provenance,
    /// Fingerprint of the map and each seed's dataset (part of the representation cache key).
    pub worlds: Vec<String>,
}

impl Plan {
    pub fn build(mut spec: RunSpec) -> Result<Plan> {
        spec.validate()?;
        let mut seen = Vec::new();
        spec.tables.retain(|t| {
            let new = !seen.contains(t);
            seen.push(*t);
            new
        });
        let env = GridWorld::from_map_or_four_room(spec.map.as_deref())?
            .with_slip(spec.profile.section::<crate::env::EnvParams>("env")?.slip)?;
        let data_params: DataParams = spec.profile.section("data")?;
        let default_data = data_params.is_default();
        let datasets = if default_data && env.is_deterministic() {
            vec![Dataset::full_coverage(&env); spec.seeds]
        } else {
            (0..spec.seeds)
                .map(|seed| coverage::collect(&env, &data_params, seed as u64, spec.gamma))
                .collect::<Result<Vec<_>>>()?
        };
        let goal = match &spec.goal_csv {
            Some(p) => tasks::read_csv(p, env.n_states())?,
            None => tasks::goal_suite(&env),
        };
        let rni = match &spec.rni_csv {
            Some(p) => tasks::read_csv(p, env.n_states())?,
            None => tasks::rni_suite(&env, tasks::RNI_TASKS, tasks::RNI_SEED),
        };
        let goal = tasks::goal_subset_for(&env, &goal, spec.profile.goal_tasks);
        let rni = rni.subset(spec.profile.rni_tasks);
        let mut suites = Vec::new();
        for (suite, name) in [(goal, "goal"), (rni, "rni")] {
            let mut suite = suite.on_map(&env, spec.gamma);
            suite.name = name.into();
            let truths = suite
                .tasks
                .iter()
                .map(|t| TaskTruth::new(&env, t, spec.gamma))
                .collect::<Result<Vec<_>>>()?;
            suites.push((suite, truths));
        }
        let tables: Vec<PlannedTable> = spec
            .tables
            .iter()
            .map(|&id| PlannedTable {
                id,
                rows: id
                    .rows()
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
                    .collect(),
            })
            .collect();
        if let Some(wanted) = &spec.rows {
            for w in wanted {
                if !tables
                    .iter()
                    .any(|t| t.rows.iter().any(|r| r.row.label == w))
                {
                    let labels: Vec<String> = tables
                        .iter()
                        .map(|t| {
                            let rows: Vec<&str> = t.rows.iter().map(|r| r.row.label).collect();
                            format!("table {}: {}", t.id, rows.join(", "))
                        })
                        .collect();
                    return Err(Error::param(
                        "reproduce",
                        "rows",
                        format!(
                            "no requested table has a row {w:?}; the rows are {}",
                            labels.join("; ")
                        ),
                    ));
                }
            }
        }
        let provenance = Provenance {
            profile: spec.profile.name.to_string(),
            gamma: spec.gamma,
            map: provenance::map_fingerprint(&env),
            goal_tasks: provenance::suite_fingerprint(&suites[0].0, env.n_states()),
            rni_tasks: provenance::suite_fingerprint(&suites[1].0, env.n_states()),
            profile_hash: provenance::profile_fingerprint(&spec.profile)?,
            seeds: spec.seeds,
            version: Provenance::VERSION.to_string(),
        };
        let worlds = datasets
            .iter()
            .map(|data| {
                let mut text: String = data
                    .transitions
                    .iter()
                    .map(|t| format!("{},{},{};", t.s, t.a, t.next))
                    .collect();
                if !default_data {
                    text.push_str(&format!("{:?}", data_params));
                }
                provenance::fingerprint(
                    format!(
                        "{}|{}",
                        provenance.map,
                        provenance::fingerprint(text.as_bytes())
                    )
                    .as_bytes(),
                )
            })
            .collect();
        Ok(Plan {
            spec,
            env,
            datasets,
            default_data,
            suites,
            tables,
            provenance,
            worlds,
        })
    }

    /// The planned table `id`, if requested.
    pub fn table(&self, id: TableId) -> Option<&PlannedTable> {
        self.tables.iter().find(|t| t.id == id)
    }

    /// Raw CSV of table `id` in the output directory.
    pub fn raw_path(&self, id: TableId) -> PathBuf {
        self.spec.out_dir.join(format!("{}.csv", id.stem()))
    }

    /// Whether a row is selected (`--rows`).
    pub fn selected(&self, label: &str) -> bool {
        self.spec
            .rows
            .as_ref()
            .is_none_or(|wanted| wanted.iter().any(|w| w == label))
    }

    /// The learners the requested tables use (registered rows only), in registry order.
    pub fn learners(&self) -> Vec<&'static LearnerEntry> {
        registry::LEARNERS
            .iter()
            .filter(|l| {
                self.tables.iter().any(|t| {
                    t.rows
                        .iter()
                        .any(|r| r.entries.is_some_and(|(e, _)| e.name == l.name))
                })
            })
            .collect()
    }

    /// Whether the (learner, seed) group belongs to this run's shard: group
    /// `k = seed * L + (learner's index among the plan's L learners)` goes to shard `k % n`.
    pub fn in_shard(&self, learner: &str, seed: usize) -> bool {
        let Some((i, n)) = self.spec.shard else {
            return true;
        };
        let learners = self.learners();
        match learners.iter().position(|l| l.name == learner) {
            Some(li) => (seed * learners.len() + li) % n == i,
            None => false,
        }
    }

    /// The training context of a learner on a seed.
    pub fn train_context(&self, learner: &str, seed: usize) -> Context<'_> {
        Context {
            env: &self.env,
            data: &self.datasets[seed],
            gamma: self.spec.gamma,
            seed: derive_seed(seed as u64, &format!("learn/{learner}")),
        }
    }
}

/// What identifies a trained representation: the learner, a fingerprint of its parameters,
/// the derived training seed, the discount and a fingerprint of the map and dataset.
///
/// Deviation: the parameter fingerprint covers the whole resolved profile (a superset of the
/// learner's own section), since a learner's parameters are not yet addressable by name; two
/// keys can only differ when they should, never collide when they should not.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct CacheKey {
    pub learner: &'static str,
    pub params: String,
    pub seed: u64,
    pub gamma_bits: u64,
    pub world: String,
}

/// A trained representation with its training time and reward-free diagnostics.
pub struct Trained {
    pub rep: Box<dyn Representation>,
    pub train_s: f64,
    /// `name=value` pairs joined by `;` (the `diagnostics` column).
    pub diagnostics: String,
}

/// Representations trained in this process, keyed by [`CacheKey`]: a learner trains once for
/// every table, figure and bench that uses it.
#[derive(Default)]
pub struct RepCache {
    entries: Mutex<HashMap<CacheKey, Arc<Trained>>>,
    trainings: Mutex<Vec<CacheKey>>,
}

impl RepCache {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn key(plan: &Plan, learner: &'static LearnerEntry, seed: usize) -> CacheKey {
        CacheKey {
            learner: learner.name,
            params: plan.provenance.profile_hash.clone(),
            seed: plan.train_context(learner.name, seed).seed,
            gamma_bits: plan.spec.gamma.to_bits(),
            world: plan.worlds[seed].clone(),
        }
    }

    /// The cached representation, or a new training (checked against the learner's declared
    /// capabilities). Failures are not cached.
    pub fn get_or_train(
        &self,
        plan: &Plan,
        learner: &'static LearnerEntry,
        seed: usize,
    ) -> Result<Arc<Trained>> {
        let key = Self::key(plan, learner, seed);
        if let Some(t) = self.entries.lock().expect("cache lock").get(&key) {
            return Ok(t.clone());
        }
        let ctx = plan.train_context(learner.name, seed);
        let t0 = Instant::now();
        let rep = learner
            .build(&plan.spec.profile)
            .and_then(|l| l.train(&ctx))?;
        let train_s = t0.elapsed().as_secs_f64();
        let actual = Caps::of(rep.as_ref());
        if learner.caps != actual {
            return Err(Error::Failed(format!(
                "learner {} declares capabilities {:?} but its representation exposes {:?}",
                learner.name,
                learner.caps.names(),
                actual.names()
            )));
        }
        let diagnostics = rep
            .diagnostics()
            .iter()
            .map(|(k, v)| format!("{k}={v:.4}"))
            .collect::<Vec<_>>()
            .join(";");
        let trained = Arc::new(Trained {
            rep,
            train_s,
            diagnostics,
        });
        self.trainings.lock().expect("cache lock").push(key.clone());
        self.entries
            .lock()
            .expect("cache lock")
            .insert(key, trained.clone());
        Ok(trained)
    }

    /// The representation of (learner, seed) if this cache holds it (no training).
    pub fn cached(
        &self,
        plan: &Plan,
        learner: &'static LearnerEntry,
        seed: usize,
    ) -> Option<Arc<Trained>> {
        let key = Self::key(plan, learner, seed);
        self.entries.lock().expect("cache lock").get(&key).cloned()
    }

    /// Every training this cache ran, in order.
    pub fn trainings(&self) -> Vec<CacheKey> {
        self.trainings.lock().expect("cache lock").clone()
    }
}

/// Scores of one (learner, inference, seed) on every suite, labelled with `table` and `row`
/// (one of the rows that name the pair; [`Record::relabelled`] gives the others).
fn evaluate_pair(
    plan: &Plan,
    table: TableId,
    row: &TableRow,
    inference: &InferenceEntry,
    trained: &Trained,
    seed: usize,
) -> (Vec<Record>, cost::PairCost) {
    let mut cost = cost::PairCost::default();
    let profile = &plan.spec.profile;
    let rep = trained.rep.as_ref();
    let base = Context {
        env: &plan.env,
        data: &plan.datasets[seed],
        gamma: plan.spec.gamma,
        seed: derive_seed(
            seed as u64,
            &format!("infer/{}+{}", row.learner, row.inference),
        ),
    };
    let record = |suite: &str, n: usize, status: Status| {
        let mut r = Record::empty(table, row, seed, suite, n, status, &plan.provenance);
        r.train_s = Some(trained.train_s);
        r
    };
    let t_prepare = cost::Clock::start();
    let prepared = inference
        .build(profile)
        .and_then(|inf| inf.prepare(rep, &base));
    cost.phase_train_s = t_prepare.seconds();
    let prepared = match prepared {
        Ok(p) => p,
        Err(e) => {
            let recs = plan
                .suites
                .iter()
                .map(|(s, _)| record(&s.name, s.tasks.len(), Status::Failed(e.to_string())))
                .collect();
            return (recs, cost);
        }
    };
    let mut out = Vec::new();
    for (suite, truths) in &plan.suites {
        let mut acc = Vec::new();
        let mut ret = Vec::new();
        let mut sm_err = Vec::new();
        let mut params = 0usize;
        let mut task_seconds = Vec::new();
        let mut probes = probes::Probes::default();
        let mut probe_acc: Vec<(&'static str, f64)> = Vec::new();
        let mut task_diag: Vec<(&'static str, f64)> = Vec::new();
        let mut status = Status::Ok;
        let mut overestimation = Vec::new();
        for (k, (task, truth)) in suite.tasks.iter().zip(truths).enumerate() {
            let ctx = base.with_seed(derive_seed(base.seed, &format!("{}/{k}", suite.name)));
            let t0 = Instant::now();
            let t_infer = cost::Clock::start();
            let inferred: Result<Inferred> = prepared.infer(task, &ctx);
            task_seconds.push(t0.elapsed().as_secs_f64());
            cost.infer_s += t_infer.seconds();
            let inferred = match inferred {
                Ok(i) => i,
                Err(Error::OutsideTaskClass(m)) => {
                    status = Status::OutsideTaskClass(m);
                    break;
                }
                Err(e) => {
                    status = Status::Failed(e.to_string());
                    break;
                }
            };
            let t_score = cost::Clock::start();
            let scored = score::score(&plan.env, &inferred.policy, task, truth, plan.spec.gamma);
            cost.score_s += t_score.seconds();
            match scored {
                Ok(s) => {
                    acc.push(s.accuracy);
                    ret.push(s.normalised_return);
                }
                Err(e) => {
                    status = Status::Failed(e.to_string());
                    break;
                }
            }
            let t_ceiling = cost::Clock::start();
            let ceiling = prepared.ceiling(task, &ctx, &inferred);
            cost.ceiling_s += t_ceiling.seconds();
            let ceiling = match ceiling {
                Some(Ok(pi)) => Some(pi),
                Some(Err(e)) => {
                    status = Status::Failed(format!("ceiling: {e}"));
                    break;
                }
                None => None,
            };
            let t_probes = cost::Clock::start();
            probes.add(&plan.env, task, truth, &inferred, ceiling.as_ref());
            for (name, pi) in &inferred.probe_policies {
                probe_acc.push((name, score::accuracy(&plan.env, pi, truth)));
            }
            cost.probes_s += t_probes.seconds();
            if let Some(q) = &inferred.q_values {
                overestimation.extend(coverage::unseen_overestimation(
                    &plan.env,
                    base.data,
                    q,
                    &truth.q_star,
                ));
            }
            task_diag.extend(inferred.task_diagnostics.iter().copied());
            params = params.max(inferred.trainable_params);
            let t_sm = cost::Clock::start();
            if let Some(m) = &inferred.predicted_measure
                && let Ok(exact_m) = exact::successor_measure(
                    &plan.env,
                    &inferred.policy,
                    inferred.measure_gamma.unwrap_or(plan.spec.gamma),
                )
            {
                sm_err.push(exact::measure_error(&plan.env, m, &exact_m));
            }
            cost.sm_error_s += t_sm.seconds();
        }
        let ok = status.is_ok();
        let mut r = record(&suite.name, suite.tasks.len(), status);
        if ok {
            let n = suite.tasks.len() as f64;
            r.accuracy = Some(acc.iter().sum::<f64>() / n);
            r.normalised_return = Some(ret.iter().sum::<f64>() / n);
            r.trainable_params = Some(params as u64);
            r.inference_seconds_per_task = Some(task_seconds.iter().sum::<f64>() / n);
            r.task_seconds = task_seconds;
            r.task_accuracy = acc;
            r.task_return = ret;
            r.sm_error =
                (!sm_err.is_empty()).then(|| sm_err.iter().sum::<f64>() / sm_err.len() as f64);
            let pm = probes.means();
            r.ceiling = pm.ceiling;
            r.pred_return_ratio = pm.pred_return_ratio;
            r.overshoot_frac = pm.overshoot_frac;
            [r.acc_goal_near, r.acc_goal_mid, r.acc_goal_far] = pm.acc_goal;
            let mut diag = trained.diagnostics.clone();
            let mut names: Vec<&str> = probe_acc.iter().map(|p| p.0).collect();
            names.sort_unstable();
            names.dedup();
            for name in names {
                let v: Vec<f64> = probe_acc
                    .iter()
                    .filter(|p| p.0 == name)
                    .map(|p| p.1)
                    .collect();
                diag.push_str(&format!(";{name}_acc={:.4}", v.iter().sum::<f64>() / n));
            }
            if !overestimation.is_empty() {
                let m = overestimation.iter().sum::<f64>() / overestimation.len() as f64;
                diag.push_str(&format!(";unseen_overestimation={m:.4}"));
            }
            let mut names: Vec<&str> = task_diag.iter().map(|p| p.0).collect();
            names.sort_unstable();
            names.dedup();
            for name in names {
                let v: Vec<f64> = task_diag
                    .iter()
                    .filter(|p| p.0 == name)
                    .map(|p| p.1)
                    .collect();
                diag.push_str(&format!(";{name}={:.4}", v.iter().sum::<f64>() / n));
            }
            r.diagnostics = diag;
            let t_curve = cost::Clock::start();
            r.curve = probes::curve(
                plan,
                prepared.as_ref(),
                &suite.name,
                &suite.tasks,
                truths,
                &base,
            );
            cost.curve_s += t_curve.seconds();
        }
        out.push(r);
    }
    (out, cost)
}

/// Every record of one run, per requested table (table order, then seed, then suite).
pub struct RunResults {
    pub tables: Vec<(TableId, Vec<Record>)>,
    /// Every selected record was already in the output directory (no journal): nothing was
    /// computed or written.
    pub nothing_to_do: bool,
    /// The journal of the interrupted run this one resumed.
    pub resumed: Option<journal::Journal>,
    /// The `cost.csv` lines written so far (pairs of this run and of the run it resumed).
    pub cost: Vec<cost::CostRow>,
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

/// One (learner, seed) group: the distinct inference phases to evaluate on it.
struct Group {
    learner: &'static LearnerEntry,
    seed: usize,
    phases: Vec<&'static InferenceEntry>,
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
    plan.suites.iter().all(|(s, _)| {
        records
            .iter()
            .any(|r| r.row == label && r.seed == seed && r.suite == s.name)
    })
}

/// The labels of every row (any table) naming (learner, inference), deduplicated.
fn pair_labels(plan: &Plan, learner: &str, inference: &str) -> String {
    let mut labels: Vec<&str> = Vec::new();
    for t in &plan.tables {
        for pr in &t.rows {
            if pr.row.learner == learner
                && pr.row.inference == inference
                && !labels.contains(&pr.row.label)
            {
                labels.push(pr.row.label);
            }
        }
    }
    labels.join("/")
}

/// Prints a progress line on stderr; a closed stderr is ignored.
fn say(bar: &ProgressBar, line: &str) {
    if bar.is_hidden() {
        let _ = writeln!(std::io::stderr(), "{line}");
    } else {
        bar.println(line);
    }
}

/// Runs the plan, writing every table's raw CSV after each group and the summaries and
/// Markdown at the end. Representations come from (and stay in) `cache`.
pub fn run(plan: &Plan, cache: &RepCache) -> Result<RunResults> {
    let _lock = crate::io::DirLock::acquire(&plan.spec.out_dir)?;
    crate::io::sweep_temp_files(&plan.spec.out_dir);
    let resumed = if plan.spec.fresh {
        None
    } else {
        journal::read(plan)?
    };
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
    if !plan.default_data {
        data_cmd::write_run_coverage(plan)?;
    }
    let seeds = plan.spec.seeds;
    // Finished records on disk, per table.
    let mut kept: Vec<Vec<Record>> = Vec::new();
    for t in &plan.tables {
        kept.push(if plan.spec.fresh {
            Vec::new()
        } else {
            resumable_records(plan, t)?
        });
    }
    // Finished pair results (any table), by (learner, inference, seed).
    let mut finished: HashMap<(String, String, usize), Vec<Record>> = HashMap::new();
    for (ti, t) in plan.tables.iter().enumerate() {
        for pr in &t.rows {
            for seed in 0..seeds {
                let key = (
                    pr.row.learner.to_string(),
                    pr.row.inference.to_string(),
                    seed,
                );
                if !finished.contains_key(&key)
                    && has_all_suites(plan, &kept[ti], pr.row.label, seed)
                {
                    let recs = kept[ti]
                        .iter()
                        .filter(|r| r.row == pr.row.label && r.seed == seed)
                        .cloned()
                        .collect();
                    finished.insert(key, recs);
                }
            }
        }
    }
    // Fill rows from finished pairs, record unimplemented rows, and collect the groups to run.
    let mut groups: Vec<Group> = Vec::new();
    let mut filled = 0usize;
    for seed in 0..seeds {
        for (ti, t) in plan.tables.iter().enumerate() {
            for pr in &t.rows {
                if !plan.selected(pr.row.label)
                    || has_all_suites(plan, &kept[ti], pr.row.label, seed)
                {
                    continue;
                }
                let Some((learner, inference)) = pr.entries else {
                    for (s, _) in &plan.suites {
                        kept[ti].push(Record::empty(
                            t.id,
                            &pr.row,
                            seed,
                            &s.name,
                            s.tasks.len(),
                            Status::NotImplemented,
                            &plan.provenance,
                        ));
                    }
                    continue;
                };
                if !plan.in_shard(learner.name, seed) {
                    continue;
                }
                kept[ti].retain(|r| !(r.row == pr.row.label && r.seed == seed));
                let key = (learner.name.to_string(), inference.name.to_string(), seed);
                if let Some(recs) = finished.get(&key) {
                    kept[ti].extend(recs.iter().map(|r| r.relabelled(t.id, &pr.row)));
                    filled += 1;
                    continue;
                }
                match groups
                    .iter_mut()
                    .find(|g| g.learner.name == learner.name && g.seed == seed)
                {
                    Some(g) if g.phases.iter().any(|p| p.name == inference.name) => {}
                    Some(g) => g.phases.push(inference),
                    None => groups.push(Group {
                        learner,
                        seed,
                        phases: vec![inference],
                    }),
                }
            }
        }
    }
    // Learners in registry order within a seed: a stable schedule.
    let order = plan.learners();
    groups.sort_by_key(|g| {
        (
            g.seed,
            order
                .iter()
                .position(|l| l.name == g.learner.name)
                .unwrap_or(usize::MAX),
        )
    });
    let total: usize = groups.iter().map(|g| g.phases.len()).sum();
    let on_disk = plan.tables.iter().all(|t| {
        let stem = t.id.stem();
        ["csv", "md"]
            .iter()
            .all(|ext| plan.spec.out_dir.join(format!("{stem}.{ext}")).is_file())
            && plan
                .spec
                .out_dir
                .join(format!("{stem}_summary.csv"))
                .is_file()
    });
    if groups.is_empty() && filled == 0 && resumed.is_none() && !plan.spec.fresh && on_disk {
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
    let cost_rows: Vec<cost::CostRow> = if resumed.is_some() {
        cost::read(&plan.spec.out_dir)
            .into_iter()
            .filter(|c| {
                c.part == "run"
                    || (c.part == "pair"
                        && !groups.iter().any(|g| {
                            g.learner.name == c.learner
                                && Some(g.seed) == c.seed
                                && g.phases.iter().any(|p| p.name == c.inference)
                        }))
            })
            .map(|mut c| {
                if c.part == "run" {
                    c.part = "run (interrupted)".into();
                }
                c
            })
            .collect()
    } else {
        Vec::new()
    };
    let cost_shared = Mutex::new(cost_rows);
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
    let shared = Mutex::new(kept);
    let write_lock = Mutex::new(());
    groups.par_iter().try_for_each(|g| -> Result<()> {
        bar.set_message(format!("training {} seed {}", g.learner.name, g.seed));
        let t_train = cost::Clock::start();
        let trained = cache.get_or_train(plan, g.learner, g.seed);
        let train_cpu = t_train.seconds();
        // The records of each phase, labelled with the first row that names the pair.
        let mut evaluated: Vec<(&'static str, Vec<Record>)> = Vec::new();
        let mut group_cost: Vec<cost::CostRow> = Vec::new();
        for inf in &g.phases {
            let (t, row) = plan
                .tables
                .iter()
                .flat_map(|t| t.rows.iter().map(move |r| (t.id, &r.row)))
                .find(|(_, r)| r.learner == g.learner.name && r.inference == inf.name)
                .expect("a group's phases come from table rows");
            let (recs, pair_cost) = match &trained {
                Ok(tr) => evaluate_pair(plan, t, row, inf, tr, g.seed),
                Err(e) => (
                    plan.suites
                        .iter()
                        .map(|(s, _)| {
                            Record::empty(
                                t,
                                row,
                                g.seed,
                                &s.name,
                                s.tasks.len(),
                                Status::Failed(format!("training {}: {e}", g.learner.name)),
                                &plan.provenance,
                            )
                        })
                        .collect(),
                    cost::PairCost::default(),
                ),
            };
            let labels = pair_labels(plan, g.learner.name, inf.name);
            let first = group_cost.is_empty();
            group_cost.push(pair_cost.row(
                &labels,
                g.learner.name,
                inf.name,
                g.seed,
                first.then_some(train_cpu),
            ));
            if plan.spec.show_progress {
                say(&bar, &report::one_line(&labels, g.seed, &recs));
            }
            bar.inc(1);
            evaluated.push((inf.name, recs));
        }
        let train_s = trained.as_ref().ok().map(|t| t.train_s);
        let _guard = write_lock.lock().expect("writer lock");
        let snapshot: Vec<Vec<Record>> = {
            let mut all = shared.lock().expect("records lock");
            for (ti, t) in plan.tables.iter().enumerate() {
                for pr in &t.rows {
                    let Some((_, recs)) = evaluated.iter().find(|(inf, _)| {
                        pr.row.learner == g.learner.name && pr.row.inference == *inf
                    }) else {
                        continue;
                    };
                    if !plan.selected(pr.row.label) {
                        continue;
                    }
                    all[ti].retain(|r| !(r.row == pr.row.label && r.seed == g.seed));
                    all[ti].extend(recs.iter().map(|r| r.relabelled(t.id, &pr.row)));
                }
                // One training per (learner, seed): kept records take this one's time.
                if let Some(s) = train_s {
                    for r in all[ti]
                        .iter_mut()
                        .filter(|r| r.learner == g.learner.name && r.seed == g.seed)
                    {
                        r.train_s = Some(s);
                    }
                }
            }
            all.clone()
        };
        for (t, recs) in plan.tables.iter().zip(&snapshot) {
            report::write_raw(&plan.raw_path(t.id), recs)?;
        }
        let costs = {
            let mut c = cost_shared.lock().expect("cost lock");
            c.extend(group_cost);
            c.clone()
        };
        cost::write(&plan.spec.out_dir, &costs)?;
        Ok(())
    })?;
    bar.finish_and_clear();
    let cost_rows = cost_shared.into_inner().expect("cost lock");
    cost::write(&plan.spec.out_dir, &cost_rows)?;
    let mut out = Vec::new();
    for (t, mut recs) in plan
        .tables
        .iter()
        .zip(shared.into_inner().expect("records lock"))
    {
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

/// Merges shard outputs (raw CSVs of the same tables, profile and provenance) into one raw CSV,
/// summary and Markdown per table in `plan.spec.out_dir`. Every record must carry the plan's
/// provenance (an error names the field) and name a row of its table; a shard without records
/// in any of the tables is refused; a (row, seed, suite) present in two shards must agree outside measured times.
/// Nothing is written unless every table merges, and results of another run (another
/// provenance) in the output directory are refused rather than replaced. With `--rows`, only
/// the records of those rows are merged.
pub fn merge(plan: &Plan, shard_dirs: &[PathBuf]) -> Result<RunResults> {
    let _lock = crate::io::DirLock::acquire(&plan.spec.out_dir)?;
    let mut merged = Vec::new();
    // Records per shard directory, over every table: a shard may hold none of one table.
    let mut shard_records: Vec<(&PathBuf, usize)> = shard_dirs.iter().map(|d| (d, 0)).collect();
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
        for dir in shard_dirs {
            let path = dir.join(format!("{}.csv", t.id.stem()));
            if !path.is_file() {
                return Err(Error::Input(format!(
                    "{}: no such shard output",
                    path.display()
                )));
            }
            let origin = path.display().to_string();
            let shard = report::read_raw(&path)?;
            if let Some(n) = shard_records.iter_mut().find(|(d, _)| *d == dir) {
                n.1 += shard.len();
            }
            for (i, r) in shard.into_iter().enumerate() {
                let at = format!("{origin}, record {} (line {})", i + 1, i + 2);
                plan.provenance.check(
                    &r.provenance(),
                    &at,
                    "merge only shards of one run (same --gamma, --map, suites, --profile, --seeds)",
                )?;
                if r.table != t.id || !t.rows.iter().any(|p| p.row.label == r.row) {
                    return Err(Error::Input(format!(
                        "{at}: table {} row {:?} is not a row of table {}",
                        r.table, r.row, t.id
                    )));
                }
                if !plan.suites.iter().any(|(s, _)| s.name == r.suite) {
                    return Err(Error::Input(format!(
                        "{at}: suite {:?} is not a suite of this run",
                        r.suite
                    )));
                }
                if r.seed >= plan.spec.seeds {
                    return Err(Error::Input(format!(
                        "{at}: field seed is {} but the run has {} seeds",
                        r.seed, plan.spec.seeds
                    )));
                }
                if !plan.selected(&r.row) {
                    continue;
                }
                match records
                    .iter()
                    .find(|e| e.row == r.row && e.seed == r.seed && e.suite == r.suite)
                {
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
        }
        report::sort_records(&mut records, plan, t);
        merged.push((t, records));
    }
    if let Some((dir, _)) = shard_records.iter().find(|(_, n)| *n == 0) {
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
