//! The lab: runs table rows, as (learner, inference) pairs, over seeds and writes `results/`.
//!
//! `RunSpec` (cheap, validated) -> `Plan` (env, dataset, suites, exact truth per task, the
//! resolved rows of every requested table, the run's provenance; built once; [`plan`]) ->
//! [`run`] (the runner consumes only the plan; [`runner`]).
//!
//! * One plan covers every requested table. Work is grouped by (learner, seed): the learner
//!   trains once (through the [`RepCache`]; [`cache`]), each distinct (learner, inference)
//!   pair of the group is evaluated once ([`evaluate`]), and its records ([`record`]) are
//!   written into every row of every table that names the pair.
//! * Shards are cut by (learner, seed) group: group `k` (seed-major, learners in registry
//!   order among those the requested tables use) belongs to shard `k % n`, so a learner trains
//!   in exactly one shard ([`Plan::in_shard`]); [`merge`] joins the shards' outputs.
//! * Resume (the default) keeps finished records on disk that carry the run's provenance and
//!   computes only what is missing ([`schedule`]); an interrupted run leaves a journal
//!   ([`journal`]). After each group every table's raw CSV is rewritten atomically; the
//!   summaries and Markdown ([`report`]) at the end.

pub mod ablations;
pub mod bench;
pub mod byo;
pub mod cache;
pub mod check;
pub mod cost;
pub mod data_cmd;
pub mod describe;
pub mod evaluate;
pub mod export;
pub mod figures;
pub mod journal;
pub mod merge;
pub mod morl;
pub mod plan;
pub mod probes;
pub mod provenance;
pub mod record;
pub mod regret;
pub mod report;
pub mod runner;
pub mod schedule;
pub mod stats;
pub mod sweep;
pub mod tables;
pub mod temporal;
pub mod tuning;

pub use cache::{CacheKey, RepCache, Trained};
pub use merge::merge;
pub use plan::{MAX_SEEDS, Plan, PlannedRow, PlannedSuite, PlannedTable, RunSpec};
pub use runner::{RunResults, run};
