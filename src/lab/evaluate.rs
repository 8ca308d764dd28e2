//! Evaluating one (learner, inference, seed): the phase is prepared once on the trained
//! representation, then every task of every suite is inferred, scored against its exact truth,
//! probed ([`super::probes`]) and, where the phase predicts a measure, compared with the exact
//! successor measure. A suite's record holds the means over its tasks; a task that fails ends
//! its suite (`outside task class` when the phase declines the task, `failed` otherwise).

use super::cache::Trained;
use super::cost::{Clock, PairCost};
use super::plan::{Plan, PlannedSuite};
use super::probes;
use super::record::{Diagnostic, Record, Status};
use super::tables::{TableId, TableRow};
use crate::contract::{Context, Inferred, Prepared};
use crate::coverage;
use crate::error::Error;
use crate::exact;
use crate::registry::InferenceEntry;
use crate::rng::derive_seed;
use crate::score::{self, TaskTruth};
use crate::tasks::Task;
use std::time::Instant;

/// Scores of one (learner, inference, seed) on every suite, labelled with `table` and `row`
/// (one of the rows that name the pair; [`Record::relabelled`] gives the others).
pub fn evaluate_pair(
    plan: &Plan,
    table: TableId,
    row: &TableRow,
    inference: &InferenceEntry,
    trained: &Trained,
    seed: usize,
) -> (Vec<Record>, PairCost) {
    let mut cost = PairCost::default();
    let base = plan.pair_context(row, seed);
    let record = |suite: &PlannedSuite, status: Status| {
        let n = suite.suite.tasks.len();
        let mut r = Record::empty(table, row, seed, suite.id, n, status, &plan.provenance);
        r.train_s = Some(trained.train_s);
        r
    };
    let t_prepare = Clock::start();
    let prepared = inference
        .build(&plan.spec.profile)
        .and_then(|inf| inf.prepare(trained.rep.as_ref(), &base));
    cost.phase_train_s = t_prepare.seconds();
    let prepared = match prepared {
        Ok(p) => p,
        Err(e) => {
            let recs = plan
                .suites
                .iter()
                .map(|s| record(s, Status::Failed(e.to_string())))
                .collect();
            return (recs, cost);
        }
    };
    let mut out = Vec::new();
    for suite in &plan.suites {
        let mut scores = SuiteScores::default();
        let status = scores.run(plan, suite, prepared.as_ref(), &base, &mut cost);
        let ok = status.is_ok();
        let mut r = record(suite, status);
        if ok {
            scores.fill(&mut r, trained);
            let t_curve = Clock::start();
            let s = &suite.suite;
            r.curve = probes::curve(
                plan,
                prepared.as_ref(),
                &s.name,
                &s.tasks,
                &suite.truths,
                &base,
            );
            cost.curve_s += t_curve.seconds();
        }
        out.push(r);
    }
    (out, cost)
}

/// What the tasks of one suite gave, task by task.
#[derive(Default)]
struct SuiteScores {
    accuracy: Vec<f64>,
    normalised_return: Vec<f64>,
    sm_error: Vec<f64>,
    trainable_params: usize,
    task_seconds: Vec<f64>,
    probes: probes::Probes,
    probe_accuracy: Vec<(&'static str, f64)>,
    task_diagnostics: Vec<(&'static str, f64)>,
    overestimation: Vec<f64>,
}

impl SuiteScores {
    /// Every task of the suite in order, until one fails; the suite's status.
    fn run(
        &mut self,
        plan: &Plan,
        suite: &PlannedSuite,
        prepared: &dyn Prepared,
        base: &Context,
        cost: &mut PairCost,
    ) -> Status {
        let s = &suite.suite;
        for (k, (task, truth)) in s.tasks.iter().zip(&suite.truths).enumerate() {
            let ctx = base.with_seed(derive_seed(base.seed, &format!("{}/{k}", s.name)));
            if let Err(status) = self.task(plan, prepared, task, truth, &ctx, cost) {
                return status;
            }
        }
        Status::Ok
    }

    /// Infers, scores and probes one task.
    fn task(
        &mut self,
        plan: &Plan,
        prepared: &dyn Prepared,
        task: &Task,
        truth: &TaskTruth,
        ctx: &Context,
        cost: &mut PairCost,
    ) -> Result<(), Status> {
        let t0 = Instant::now();
        let t_infer = Clock::start();
        let inferred = prepared.infer(task, ctx);
        self.task_seconds.push(t0.elapsed().as_secs_f64());
        cost.infer_s += t_infer.seconds();
        let inferred = inferred.map_err(|e| match e {
            Error::OutsideTaskClass(m) => Status::OutsideTaskClass(m),
            e => Status::Failed(e.to_string()),
        })?;
        let t_score = Clock::start();
        let scored = score::score(&plan.env, &inferred.policy, task, truth, plan.spec.gamma);
        cost.score_s += t_score.seconds();
        let scored = scored.map_err(|e| Status::Failed(e.to_string()))?;
        self.accuracy.push(scored.accuracy);
        self.normalised_return.push(scored.normalised_return);
        let t_ceiling = Clock::start();
        let ceiling = prepared.ceiling(task, ctx, &inferred).transpose();
        cost.ceiling_s += t_ceiling.seconds();
        let ceiling = ceiling.map_err(|e| Status::Failed(format!("ceiling: {e}")))?;
        let t_probes = Clock::start();
        self.probes
            .add(&plan.env, task, truth, &inferred, ceiling.as_ref());
        for (name, pi) in &inferred.probe_policies {
            self.probe_accuracy
                .push((name, score::accuracy(&plan.env, pi, truth)));
        }
        cost.probes_s += t_probes.seconds();
        if let Some(q) = &inferred.q_values {
            self.overestimation.extend(coverage::unseen_overestimation(
                &plan.env,
                ctx.data,
                q,
                &truth.q_star,
            ));
        }
        self.task_diagnostics
            .extend(inferred.task_diagnostics.iter().copied());
        self.trainable_params = self.trainable_params.max(inferred.trainable_params);
        let t_sm = Clock::start();
        self.measure_error(plan, &inferred);
        cost.sm_error_s += t_sm.seconds();
        Ok(())
    }

    /// The error of the predicted measure of the acting policy, where the phase predicts one.
    fn measure_error(&mut self, plan: &Plan, inferred: &Inferred) {
        if let Some(m) = &inferred.predicted_measure
            && let Ok(exact_m) = exact::successor_measure(
                &plan.env,
                &inferred.policy,
                inferred.measure_gamma.unwrap_or(plan.spec.gamma),
            )
        {
            self.sm_error
                .push(exact::measure_error(&plan.env, m, &exact_m));
        }
    }

    /// Writes the suite's means into its (ok) record.
    fn fill(self, r: &mut Record, trained: &Trained) {
        let n = r.n_tasks as f64;
        r.accuracy = Some(self.accuracy.iter().sum::<f64>() / n);
        r.normalised_return = Some(self.normalised_return.iter().sum::<f64>() / n);
        r.trainable_params = Some(self.trainable_params as u64);
        r.inference_seconds_per_task = Some(self.task_seconds.iter().sum::<f64>() / n);
        r.sm_error = (!self.sm_error.is_empty())
            .then(|| self.sm_error.iter().sum::<f64>() / self.sm_error.len() as f64);
        let pm = self.probes.means();
        r.ceiling = pm.ceiling;
        r.pred_return_ratio = pm.pred_return_ratio;
        r.overshoot_frac = pm.overshoot_frac;
        [r.acc_goal_near, r.acc_goal_mid, r.acc_goal_far] = pm.acc_goal;
        r.diagnostics = trained.diagnostics.clone();
        r.diagnostics
            .extend(means_by_name(&self.probe_accuracy, n, "_acc"));
        if !self.overestimation.is_empty() {
            let m = self.overestimation.iter().sum::<f64>() / self.overestimation.len() as f64;
            r.diagnostics
                .push(Diagnostic::new("unseen_overestimation", m));
        }
        r.diagnostics
            .extend(means_by_name(&self.task_diagnostics, n, ""));
        r.task_seconds = self.task_seconds;
        r.task_accuracy = self.accuracy;
        r.task_return = self.normalised_return;
    }
}

/// One diagnostic per distinct name, in name order: the sum of its values over the suite's
/// `n` tasks divided by `n`, named `<name><suffix>`.
fn means_by_name(values: &[(&'static str, f64)], n: f64, suffix: &str) -> Vec<Diagnostic> {
    let mut names: Vec<&str> = values.iter().map(|p| p.0).collect();
    names.sort_unstable();
    names.dedup();
    names
        .into_iter()
        .map(|name| {
            let sum: f64 = values.iter().filter(|p| p.0 == name).map(|p| p.1).sum();
            Diagnostic::new(format!("{name}{suffix}"), sum / n)
        })
        .collect()
}

/// The records of a pair whose learner failed to train: one per suite, `failed`.
pub fn training_failed(
    plan: &Plan,
    table: TableId,
    row: &TableRow,
    seed: usize,
    learner: &str,
    e: &Error,
) -> Vec<Record> {
    plan.suites
        .iter()
        .map(|s| {
            Record::empty(
                table,
                row,
                seed,
                s.id,
                s.suite.tasks.len(),
                Status::Failed(format!("training {learner}: {e}")),
                &plan.provenance,
            )
        })
        .collect()
}
