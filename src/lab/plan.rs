//! The run spec and the plan: `RunSpec` (cheap, validated) -> `Plan` (env, dataset, suites,
//! exact truth per task, the resolved rows of every requested table, the run's provenance;
//! built once). The runner consumes only the plan.

use super::provenance::{self, Provenance};
use super::record::SuiteId;
use super::tables::{TableId, TableRow};
use crate::contract::Context;
use crate::coverage;
use crate::data::{DataParams, Dataset};
use crate::env::GridWorld;
use crate::error::{Error, Result};
use crate::profile::Profile;
use crate::registry::{self, InferenceEntry, LearnerEntry};
use crate::rng::derive_seed;
use crate::score::TaskTruth;
use crate::tasks::{self, Suite};
use std::path::PathBuf;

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

/// One task suite of the run with the exact truth of each task.
pub struct PlannedSuite {
    pub id: SuiteId,
    pub suite: Suite,
    pub truths: Vec<TaskTruth>,
}

/// Everything the runner needs, built once.
pub struct Plan {
    pub spec: RunSpec,
    pub env: GridWorld,
    /// The dataset of each seed (`[data]`; one per seed, shared by every family of the seed).
    pub datasets: Vec<Dataset>,
    /// Whether `[data]` is the default section (full dataset, full batch).
    pub default_data: bool,
    /// Every suite of [`SuiteId::ALL`], in that order.
    pub suites: Vec<PlannedSuite>,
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
        let suites = plan_suites(&spec, &env)?;
        let tables: Vec<PlannedTable> = spec.tables.iter().map(|&id| plan_table(id)).collect();
        check_rows(&spec, &tables)?;
        let fingerprint = |id: SuiteId| {
            let s = suites.iter().find(|s| s.id == id).expect("every suite");
            provenance::suite_fingerprint(&s.suite, env.n_states())
        };
        let provenance = Provenance {
            profile: spec.profile.name.to_string(),
            gamma: spec.gamma,
            map: provenance::map_fingerprint(&env),
            goal_tasks: fingerprint(SuiteId::Goal),
            rni_tasks: fingerprint(SuiteId::Rni),
            profile_hash: provenance::profile_fingerprint(&spec.profile)?,
            seeds: spec.seeds,
            version: Provenance::VERSION.to_string(),
        };
        let worlds = datasets
            .iter()
            .map(|data| {
                world_fingerprint(&provenance, data, (!default_data).then_some(&data_params))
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

    /// The planned suite `id`.
    pub fn suite(&self, id: SuiteId) -> &PlannedSuite {
        self.suites
            .iter()
            .find(|s| s.id == id)
            .expect("a plan holds every suite")
    }

    /// The planned table `id`, if requested.
    pub fn table(&self, id: TableId) -> Option<&PlannedTable> {
        self.tables.iter().find(|t| t.id == id)
    }

    /// Raw CSV of table `id` in the output directory.
    pub fn raw_path(&self, id: TableId) -> PathBuf {
        self.spec.out_dir.join(format!("{}.csv", id.stem()))
    }

    /// Whether every requested table's raw CSV, summary and Markdown are in the output directory.
    pub fn outputs_on_disk(&self) -> bool {
        self.tables.iter().all(|t| {
            let stem = t.id.stem();
            [
                format!("{stem}.csv"),
                format!("{stem}.md"),
                format!("{stem}_summary.csv"),
            ]
            .iter()
            .all(|f| self.spec.out_dir.join(f).is_file())
        })
    }

    /// Whether a row is selected (`--rows`).
    pub fn selected(&self, label: &str) -> bool {
        self.spec
            .rows
            .as_ref()
            .is_none_or(|wanted| wanted.iter().any(|w| w == label))
    }

    /// Every planned row of every table, with its table.
    pub fn rows(&self) -> impl Iterator<Item = (TableId, &PlannedRow)> {
        self.tables
            .iter()
            .flat_map(|t| t.rows.iter().map(move |r| (t.id, r)))
    }

    /// The labels of every row (any table) naming (learner, inference), deduplicated, joined
    /// by `/`.
    pub fn pair_labels(&self, learner: &str, inference: &str) -> String {
        let mut labels: Vec<&str> = Vec::new();
        for (_, pr) in self.rows() {
            if pr.row.learner == learner
                && pr.row.inference == inference
                && !labels.contains(&pr.row.label)
            {
                labels.push(pr.row.label);
            }
        }
        labels.join("/")
    }

    /// The learners the requested tables use (registered rows only), in registry order.
    pub fn learners(&self) -> Vec<&'static LearnerEntry> {
        registry::LEARNERS
            .iter()
            .filter(|l| {
                self.rows()
                    .any(|(_, r)| r.entries.is_some_and(|(e, _)| e.name == l.name))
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

    /// The context of the reward-based phase of a row's pair on a seed (each task derives
    /// its own seed from it).
    pub fn pair_context(&self, row: &TableRow, seed: usize) -> Context<'_> {
        Context {
            env: &self.env,
            data: &self.datasets[seed],
            gamma: self.spec.gamma,
            seed: derive_seed(
                seed as u64,
                &format!("infer/{}+{}", row.learner, row.inference),
            ),
        }
    }
}

/// The goal and RNI suites (committed, generated or from `--goal`/`--rni` CSVs), cut to the
/// profile's task counts, each with the exact truth of its tasks.
fn plan_suites(spec: &RunSpec, env: &GridWorld) -> Result<Vec<PlannedSuite>> {
    let goal = match &spec.goal_csv {
        Some(p) => tasks::read_csv(p, env.n_states())?,
        None => tasks::goal_suite(env),
    };
    let rni = match &spec.rni_csv {
        Some(p) => tasks::read_csv(p, env.n_states())?,
        None => tasks::rni_suite(env, tasks::RNI_TASKS, tasks::RNI_SEED),
    };
    let goal = tasks::goal_subset_for(env, &goal, spec.profile.goal_tasks);
    let rni = rni.subset(spec.profile.rni_tasks);
    [(SuiteId::Goal, goal), (SuiteId::Rni, rni)]
        .into_iter()
        .map(|(id, suite)| {
            let mut suite = suite.on_map(env, spec.gamma);
            suite.name = id.name().into();
            let truths = suite
                .tasks
                .iter()
                .map(|t| TaskTruth::new(env, t, spec.gamma))
                .collect::<Result<Vec<_>>>()?;
            Ok(PlannedSuite { id, suite, truths })
        })
        .collect()
}

/// Table `id`'s rows, each resolved against the registries (`None`: not registered, or the
/// learner lacks a capability the phase needs).
fn plan_table(id: TableId) -> PlannedTable {
    let rows = id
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
        .collect();
    PlannedTable { id, rows }
}

/// Every `--rows` label names a row of a requested table.
fn check_rows(spec: &RunSpec, tables: &[PlannedTable]) -> Result<()> {
    let Some(wanted) = &spec.rows else {
        return Ok(());
    };
    for w in wanted {
        if tables
            .iter()
            .any(|t| t.rows.iter().any(|r| r.row.label == w))
        {
            continue;
        }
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
    Ok(())
}

/// Fingerprint of the map and one seed's dataset (its transitions, and the `[data]` section
/// when it is not the default).
fn world_fingerprint(prov: &Provenance, data: &Dataset, params: Option<&DataParams>) -> String {
    let mut text: String = data
        .transitions
        .iter()
        .map(|t| format!("{},{},{};", t.s, t.a, t.next))
        .collect();
    if let Some(p) = params {
        text.push_str(&format!("{p:?}"));
    }
    provenance::fingerprint(
        format!("{}|{}", prov.map, provenance::fingerprint(text.as_bytes())).as_bytes(),
    )
}
