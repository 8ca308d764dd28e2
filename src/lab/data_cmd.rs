//! `urlab data`: collects the dataset a profile's `[data]` section gives for one seed, writes
//! it as CSV (`s,a,next,episode`) and returns its coverage measures
//! ([`crate::coverage`]); and the per-run `coverage.csv` a run with a non-default `[data]`
//! writes beside its tables (one row per seed and suite).

use crate::coverage::{self, SuiteCoverage};
use crate::data::{DataParams, Dataset};
use crate::env::GridWorld;
use crate::error::Result;
use crate::profile::Profile;
use crate::registry;
use crate::tasks::{self, Suite};
use std::path::Path;

/// The CSV header of the coverage rows.
pub fn header() -> String {
    format!("seed,suite,transitions,{}\n", SuiteCoverage::HEADER)
}

/// One coverage row per suite for the dataset of `seed`.
pub fn rows(
    env: &GridWorld,
    data: &Dataset,
    seed: usize,
    suites: &[&Suite],
    gamma: f64,
) -> Result<String> {
    let mut out = String::new();
    for suite in suites {
        let c = SuiteCoverage::new(env, data, suite, gamma)?;
        out.push_str(&format!(
            "{seed},{},{},{}\n",
            suite.name,
            data.len(),
            c.csv_fields()
        ));
    }
    Ok(out)
}

/// Writes `coverage.csv` into `dir` for the plan's datasets (every seed, every suite).
pub fn write_run_coverage(plan: &super::Plan) -> Result<()> {
    let suites: Vec<&Suite> = plan.suites.iter().map(|s| &s.suite).collect();
    let mut text = header();
    for (seed, data) in plan.datasets.iter().enumerate() {
        text.push_str(&rows(&plan.env, data, seed, &suites, plan.spec.gamma)?);
    }
    let path = plan.spec.out_dir.join("coverage.csv");
    crate::io::write_atomic(&path, text.as_bytes())
}

/// `urlab data`: the dataset of `seed` under `profile` (after `--set`s) on `map`, written to
/// `out`; returns the coverage CSV (goal and RNI suites).
pub fn run(
    profile: &Profile,
    map: Option<&Path>,
    seed: usize,
    gamma: f64,
    out: &Path,
) -> Result<String> {
    registry::check_profile(profile)?;
    let env = GridWorld::from_map_or_four_room(map)?
        .with_slip(profile.section::<crate::env::EnvParams>("env")?.slip)?;
    let params: DataParams = profile.section("data")?;
    let data = coverage::collect(&env, &params, seed as u64, gamma)?;
    crate::io::check_output(out)?;
    crate::io::write_atomic(out, data.to_csv().as_bytes())?;
    let mut goal = tasks::goal_suite(&env);
    goal.name = "goal".into();
    let mut rni = tasks::rni_suite(&env, tasks::RNI_TASKS, tasks::RNI_SEED);
    rni.name = "rni".into();
    Ok(header() + &rows(&env, &data, seed, &[&goal, &rni], gamma)?)
}
