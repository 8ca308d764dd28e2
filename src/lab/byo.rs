//! Bring-your-own learner: policies computed outside the lab (in Python, say) scored by the
//! lab's exact scorer ([`crate::score`]) into a record of a results table, with the same
//! columns and provenance as the rows the lab trains itself.
//!
//! * Input: an array of shape `(T, S, 5)`, one policy per task of a named suite (`goal` or
//!   `rni`, as the profile uses it: after its task subset), task `k` of the array for task `k`
//!   of the suite; or `(S, 5)`, one policy for every task. Each `(S, 5)` slice must be a
//!   policy (rows are distributions, [`crate::policy::validate`]).
//! * Provenance: the record carries the run's provenance exactly as [`super::Plan::build`]
//!   computes it for the same profile, discount, map and suites. When the caller states the
//!   fingerprint of the suite its policies were computed for, it must equal the suite's;
//!   and every record already in the target table must carry the same provenance (an error
//!   names the first field that differs).
//! * Output: the record (`row` and `learner` the given name, `inference` `byo`, `status` `ok`,
//!   `accuracy` and `normalised_return` the means over tasks, the goal suite's accuracy by
//!   distance to the goal as for every row) replaces any record of the same (row, seed,
//!   suite) in `<out>/<table>.csv` and is appended otherwise; the file is written atomically.
//!   Columns the lab measures while training or inferring (parameters, times, measure error,
//!   curves) are empty.

use super::PlannedSuite;
use super::probes::Probes;
use super::report::{self, Record, Status, SuiteId};
use super::tables::{TableId, TableRow};
use super::{Plan, RunSpec};
use crate::contract::Inferred;
use crate::env::{GridWorld, N_ACTIONS};
use crate::error::{Error, Result};
use crate::policy::{self, Policy};
use crate::profile::Profile;
use crate::score::{self, TaskScore, TaskTruth};
use crate::tasks::Task;
use std::path::{Path, PathBuf};

/// The value of the `inference` column of a bring-your-own record.
pub const INFERENCE: &str = "byo";

/// Where and how to score.
#[derive(Clone, Debug)]
pub struct ByoSpec {
    /// Row label (and `learner` column).
    pub name: String,
    /// `goal` or `rni`.
    pub suite: String,
    pub table: TableId,
    pub profile: Profile,
    pub gamma: f64,
    pub seed: usize,
    /// Directory of the results table (`<out>/<table stem>.csv`).
    pub out_dir: PathBuf,
    pub map: Option<PathBuf>,
    pub goal_csv: Option<PathBuf>,
    pub rni_csv: Option<PathBuf>,
    /// The fingerprint of the suite the policies were computed for, when the caller knows it.
    pub fingerprint: Option<String>,
}

impl ByoSpec {
    /// The plan whose provenance and exact truth the record uses.
    pub fn plan(&self) -> Result<Plan> {
        check_name(&self.name)?;
        if self.seed >= self.profile.seeds {
            return Err(Error::param(
                "score",
                "seed",
                format!(
                    "{} but profile {} has {} seeds (0..{})",
                    self.seed,
                    self.profile.name,
                    self.profile.seeds,
                    self.profile.seeds.saturating_sub(1)
                ),
            ));
        }
        Plan::build(RunSpec {
            tables: vec![self.table],
            seeds: self.profile.seeds,
            profile: self.profile.clone(),
            gamma: self.gamma,
            out_dir: self.out_dir.clone(),
            goal_csv: self.goal_csv.clone(),
            rni_csv: self.rni_csv.clone(),
            map: self.map.clone(),
            show_progress: false,
            shard: None,
            rows: None,
            fresh: false,
        })
    }
}

fn check_name(name: &str) -> Result<()> {
    if name.trim().is_empty() || name.trim() != name || name.contains(['\n', '\r']) {
        return Err(Error::param(
            "score",
            "name",
            format!(
                "{name:?}: a row name must be non-empty, on one line, without surrounding spaces"
            ),
        ));
    }
    Ok(())
}

/// `T` policies from a `(T, S, 5)` array, or one `(S, 5)` policy repeated `n_tasks` times;
/// `origin` names the source in errors.
pub fn policies_from_array(
    env: &GridWorld,
    shape: &[usize],
    data: &[f64],
    n_tasks: usize,
    suite: &str,
    origin: &str,
) -> Result<Vec<Policy>> {
    let s_n = env.n_states();
    let per = s_n * N_ACTIONS;
    let shape_text = crate::npy::shape_text(shape);
    let slices: Vec<&[f64]> = match shape {
        [s, a] if *s == s_n && *a == N_ACTIONS => vec![data; n_tasks],
        [t, s, a] if *s == s_n && *a == N_ACTIONS => {
            if *t != n_tasks {
                return Err(Error::Input(format!(
                    "{origin}: policy array has {t} tasks (shape {shape_text}) but suite {suite} has {n_tasks}"
                )));
            }
            data.chunks_exact(per).collect()
        }
        _ => {
            return Err(Error::Input(format!(
                "{origin}: policy array has shape {shape_text}, expected ({n_tasks}, {s_n}, {N_ACTIONS}) \
                 (one policy per task of suite {suite}) or ({s_n}, {N_ACTIONS}) (one for every task)"
            )));
        }
    };
    slices
        .iter()
        .enumerate()
        .map(|(k, d)| {
            let pi = policy::from_rows(s_n, d);
            policy::validate(env, &pi, &format!("{origin}, task {k}"))?;
            Ok(pi)
        })
        .collect()
}

/// Exact scores of `policies[k]` on task `k` (the lab's [`score::score`]).
pub fn score_tasks(
    env: &GridWorld,
    policies: &[Policy],
    tasks: &[Task],
    truths: &[TaskTruth],
    gamma: f64,
) -> Result<Vec<TaskScore>> {
    policies
        .iter()
        .zip(tasks)
        .zip(truths)
        .map(|((pi, task), truth)| score::score(env, pi, task, truth, gamma))
        .collect()
}

/// The record of `policies` (one per task of `spec.suite`, validated) under `plan`.
pub fn record(
    plan: &Plan,
    spec: &ByoSpec,
    policies: &[Policy],
) -> Result<(Record, Vec<TaskScore>)> {
    let planned = planned_suite(plan, spec)?;
    let (suite, truths) = (&planned.suite, &planned.truths);
    check_fingerprint(plan, spec)?;
    if policies.len() != suite.tasks.len() {
        return Err(Error::Input(format!(
            "{} policies but suite {} has {} tasks",
            policies.len(),
            suite.name,
            suite.tasks.len()
        )));
    }
    let scores = score_tasks(&plan.env, policies, &suite.tasks, truths, plan.spec.gamma)?;
    let mut probes = Probes::default();
    for ((pi, task), truth) in policies.iter().zip(&suite.tasks).zip(truths) {
        probes.add(&plan.env, task, truth, &Inferred::new(pi.clone(), 0), None);
    }
    let row = TableRow {
        label: "",
        learner: "",
        inference: INFERENCE,
        paper: None,
    };
    let mut r = Record::empty(
        spec.table,
        &row,
        spec.seed,
        planned.id,
        suite.tasks.len(),
        Status::Ok,
        &plan.provenance,
    );
    r.row = spec.name.clone();
    r.learner = spec.name.clone();
    let n = scores.len() as f64;
    r.accuracy = Some(scores.iter().map(|s| s.accuracy).sum::<f64>() / n);
    r.normalised_return = Some(scores.iter().map(|s| s.normalised_return).sum::<f64>() / n);
    [r.acc_goal_near, r.acc_goal_mid, r.acc_goal_far] = probes.means().acc_goal;
    Ok((r, scores))
}

/// The plan's suite the spec names.
fn planned_suite<'p>(plan: &'p Plan, spec: &ByoSpec) -> Result<&'p PlannedSuite> {
    let id: SuiteId = spec.suite.parse().map_err(|_| {
        Error::param(
            "score",
            "suite",
            format!("{:?} is not a suite; use goal or rni", spec.suite),
        )
    })?;
    Ok(plan.suite(id))
}

/// Ok unless the spec states a suite fingerprint that differs from the plan's suite.
fn check_fingerprint(plan: &Plan, spec: &ByoSpec) -> Result<()> {
    let Some(fp) = &spec.fingerprint else {
        return Ok(());
    };
    let planned = planned_suite(plan, spec)?;
    let expected = match planned.id {
        SuiteId::Goal => &plan.provenance.goal_tasks,
        SuiteId::Rni => &plan.provenance.rni_tasks,
    };
    let n = planned.suite.tasks.len();
    if fp != expected {
        return Err(Error::Input(format!(
            "the policies were computed for a suite with fingerprint {fp}, but suite {} of profile {} \
             ({n} tasks) has fingerprint {expected}: compute them on this suite",
            spec.suite, plan.spec.profile.name
        )));
    }
    Ok(())
}

/// Puts `record` into `<out>/<table>.csv` (see the module doc). Returns the path.
pub fn write_record(plan: &Plan, record: &Record) -> Result<PathBuf> {
    crate::io::check_output_dir(&plan.spec.out_dir)?;
    let path = plan.raw_path(record.table);
    let origin = path.display().to_string();
    let mut records = report::read_raw(&path)?;
    for (i, r) in records.iter().enumerate() {
        let at = format!("{origin}, record {} (line {})", i + 1, i + 2);
        plan.provenance.check(
            &r.provenance(),
            &at,
            "score with the table's --profile, --gamma, --map and suites, or write to another --out",
        )?;
    }
    match records
        .iter_mut()
        .find(|r| r.row == record.row && r.seed == record.seed && r.suite == record.suite)
    {
        Some(old) => *old = record.clone(),
        None => records.push(record.clone()),
    }
    report::write_raw(&path, &records)?;
    Ok(path)
}

/// `urlab score`: reads the policy NPY file, scores it and writes its record. Returns the
/// table's path, the record and the per-task scores.
pub fn run(spec: &ByoSpec, policies_npy: &Path) -> Result<(PathBuf, Record, Vec<TaskScore>)> {
    let array = crate::npy::read(policies_npy)?;
    run_array(
        spec,
        &array.shape,
        &array.data,
        &policies_npy.display().to_string(),
    )
}

/// As [`run`], from an array in memory (`origin` names it in errors).
pub fn run_array(
    spec: &ByoSpec,
    shape: &[usize],
    data: &[f64],
    origin: &str,
) -> Result<(PathBuf, Record, Vec<TaskScore>)> {
    let plan = spec.plan()?;
    let n_tasks = planned_suite(&plan, spec)?.suite.tasks.len();
    check_fingerprint(&plan, spec)?;
    let policies = policies_from_array(&plan.env, shape, data, n_tasks, &spec.suite, origin)?;
    let (record, scores) = record(&plan, spec, &policies)?;
    let path = write_record(&plan, &record)?;
    Ok((path, record, scores))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(out: &Path) -> ByoSpec {
        ByoSpec {
            name: "mine".into(),
            suite: "goal".into(),
            table: TableId::Beyond,
            profile: Profile::by_name("quick").unwrap(),
            gamma: 0.99,
            seed: 0,
            out_dir: out.to_path_buf(),
            map: None,
            goal_csv: None,
            rni_csv: None,
            fingerprint: None,
        }
    }

    #[test]
    fn optimal_policies_score_one_with_the_plans_provenance() {
        let dir = std::env::temp_dir().join(format!("urlab-byo-{}", std::process::id()));
        let spec = spec(&dir);
        let plan = spec.plan().unwrap();
        let (suite, truths) = (&plan.suites[0].suite, &plan.suites[0].truths);
        let n = plan.env.n_states();
        let mut data = Vec::new();
        for t in truths {
            let pi = policy::greedy(&t.q_star);
            data.extend((0..n * N_ACTIONS).map(|i| pi[(i / N_ACTIONS, i % N_ACTIONS)]));
        }
        let shape = [suite.tasks.len(), n, N_ACTIONS];
        let (path, r, scores) = run_array(&spec, &shape, &data, "mem").unwrap();
        assert_eq!(r.accuracy, Some(1.0));
        assert!((r.normalised_return.unwrap() - 1.0).abs() < 1e-9);
        assert_eq!(scores.len(), suite.tasks.len());
        assert_eq!(r.provenance(), plan.provenance);
        assert_eq!((r.row.as_str(), r.inference.as_str()), ("mine", INFERENCE));
        assert_eq!(report::read_raw(&path).unwrap(), vec![r]);
        // Too few tasks, and a stated fingerprint that is not the suite's, are errors.
        let e = run_array(&spec, &[2, n, N_ACTIONS], &data[..2 * n * N_ACTIONS], "mem");
        assert!(e.unwrap_err().to_string().contains("has 2 tasks"));
        let mut wrong = spec.clone();
        wrong.fingerprint = Some("0000000000000000".into());
        let e = run_array(&wrong, &shape, &data, "mem")
            .unwrap_err()
            .to_string();
        assert!(e.contains("fingerprint 0000000000000000"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
