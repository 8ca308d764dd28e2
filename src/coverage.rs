//! Exact coverage measures of a dataset against the true MDP.
//!
//! * State coverage: the fraction of free states with at least one seen action; state-action
//!   coverage: the fraction of free pairs `(s, a)` seen at least once.
//! * Concentrability of a task's optimal policy `pi*` (uniform over its optimal set, the exact
//!   optimal actions of [`crate::exact::optimal_actions`]) against the dataset's state-action
//!   distribution `mu(s, a) = n(s, a) / |D|`:
//!   `C = max_{s,a} d^{pi*}(s, a) / mu(s, a)`, with
//!   `d^pi(s, a) = (1 - gamma) sum_t gamma^t Pr(s_t = s, a_t = a)` the normalised discounted
//!   occupancy from `s_0` uniform over the free states, solved exactly
//!   (`d^T = (1 - gamma) mu_0^T (I - gamma P_pi)^{-1}`, `d(s, a) = d(s) pi(a | s)`). `C` is
//!   infinite when `pi*` visits an unseen pair (`d > 1e-12` where `mu = 0`). Per suite, the
//!   median of `C` over its tasks and the fraction of tasks with `C` finite.
//!
//!   The same ratio for the optimal policy kept inside the data ([`seen_optimal_policy`]:
//!   uniform over the *seen* optimal actions where a state has one) is finite more often; the
//!   settings sweep plots regret against it.
//!
//! * The exact overestimation of a value head at unseen free pairs,
//!   `max_{(s,a) unseen} (Q_hat(s, a) - Q*(s, a))` ([`unseen_overestimation`]); the lab
//!   reports its mean over a suite's tasks as the diagnostic `unseen_overestimation` of the
//!   value heads (`dqn`, `wm`, `rl`) on datasets with unseen pairs only.
//!
//! Also here, one level above the dataset: the resolution of the `[data]` section into the
//! dataset of a seed ([`collect`]), since the `expert` kind names a goal task.

use crate::data::{DataKind, DataParams, Dataset};
use crate::env::{GridWorld, N_ACTIONS};
use crate::error::{Error, Result};
use crate::exact;
use crate::tasks::{self, Suite};
use faer::Mat;
use faer::prelude::Solve;

/// Occupancy below this counts as "not visited".
pub const VISIT_TOL: f64 = 1e-12;

/// Fractions of free states and of free state-action pairs the dataset holds.
pub fn coverage(env: &GridWorld, data: &Dataset) -> (f64, f64) {
    let free = env.free_states();
    let states = free
        .iter()
        .filter(|&&s| (0..N_ACTIONS).any(|a| data.seen(s, a)))
        .count();
    let pairs: usize = free
        .iter()
        .map(|&s| (0..N_ACTIONS).filter(|&a| data.seen(s, a)).count())
        .sum();
    (
        states as f64 / free.len() as f64,
        pairs as f64 / (free.len() * N_ACTIONS) as f64,
    )
}

/// The normalised discounted state-action occupancy `d^pi` (`S x A`) from the uniform start
/// over free states.
pub fn occupancy(env: &GridWorld, pi: &Mat<f64>, gamma: f64) -> Result<Mat<f64>> {
    let n = env.n_states();
    let p = exact::state_transition(env, pi);
    let free = env.free_states();
    // (I - gamma P_pi)^T x = (1 - gamma) mu_0.
    let a = Mat::from_fn(n, n, |i, j| {
        (if i == j { 1.0 } else { 0.0 }) - gamma * p[(j, i)]
    });
    let mut b = Mat::<f64>::zeros(n, 1);
    for &s in free {
        b[(s, 0)] = (1.0 - gamma) / free.len() as f64;
    }
    let x = a.partial_piv_lu().solve(&b);
    if (0..n).any(|s| !x[(s, 0)].is_finite()) {
        return Err(Error::Failed(
            "coverage: occupancy solve is not finite".into(),
        ));
    }
    Ok(Mat::from_fn(n, N_ACTIONS, |s, a| x[(s, 0)] * pi[(s, a)]))
}

/// The policy uniform over the exact optimal actions of the state reward `r` at `gamma`.
pub fn optimal_set_policy(env: &GridWorld, r: &[f64], gamma: f64) -> Result<Mat<f64>> {
    let sets = exact::optimal_actions(&exact::optimal_q(env, r, gamma)?);
    Ok(Mat::from_fn(env.n_states(), N_ACTIONS, |s, a| {
        let k = sets[s].iter().filter(|&&b| b).count();
        match k {
            0 => 1.0 / N_ACTIONS as f64,
            _ if sets[s][a] => 1.0 / k as f64,
            _ => 0.0,
        }
    }))
}

/// An optimal policy kept inside the data where it can be: at each state uniform over the
/// optimal actions in `optimal` that the dataset has seen, or over the whole optimal set where
/// it has seen none of them. Every mixture of optimal actions is optimal, so this is an optimal
/// policy; its concentrability is finite exactly when, along its own occupancy, every state has
/// a seen optimal action (the single-policy coverage of offline RL theory, for this policy).
pub fn seen_optimal_policy(
    env: &GridWorld,
    data: &Dataset,
    optimal: &[[bool; N_ACTIONS]],
) -> Mat<f64> {
    Mat::from_fn(env.n_states(), N_ACTIONS, |s, a| {
        let seen = (0..N_ACTIONS)
            .filter(|&b| optimal[s][b] && data.seen(s, b))
            .count();
        let all = optimal[s].iter().filter(|&&b| b).count();
        match (seen, all) {
            (_, 0) => 1.0 / N_ACTIONS as f64,
            (0, k) if optimal[s][a] => 1.0 / k as f64,
            (k, _) if k > 0 && optimal[s][a] && data.seen(s, a) => 1.0 / k as f64,
            _ => 0.0,
        }
    })
}

/// `C = max d^pi(s, a) / mu(s, a)` (infinite when `pi` visits an unseen pair).
pub fn concentrability(env: &GridWorld, data: &Dataset, pi: &Mat<f64>, gamma: f64) -> Result<f64> {
    let d = occupancy(env, pi, gamma)?;
    let total = data.len() as f64;
    let mut c: f64 = 0.0;
    for &s in env.free_states() {
        for a in 0..N_ACTIONS {
            if d[(s, a)] <= VISIT_TOL {
                continue;
            }
            let mu = data.n(s, a) as f64 / total;
            if mu == 0.0 {
                return Ok(f64::INFINITY);
            }
            c = c.max(d[(s, a)] / mu);
        }
    }
    Ok(c)
}

/// The coverage measures of one dataset on one suite.
#[derive(Clone, Debug, PartialEq)]
pub struct SuiteCoverage {
    pub state: f64,
    pub state_action: f64,
    /// Concentrability of each task's optimal policy, in suite order.
    pub concentrability: Vec<f64>,
}

impl SuiteCoverage {
    pub fn new(env: &GridWorld, data: &Dataset, suite: &Suite, gamma: f64) -> Result<Self> {
        let (state, state_action) = coverage(env, data);
        let concentrability = suite
            .tasks
            .iter()
            .map(|t| {
                concentrability(
                    env,
                    data,
                    &optimal_set_policy(env, &t.reward, gamma)?,
                    gamma,
                )
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(SuiteCoverage {
            state,
            state_action,
            concentrability,
        })
    }
    /// Median of the concentrabilities (infinite when the middle ones are).
    pub fn median(&self) -> f64 {
        median(&self.concentrability)
    }
    /// Fraction of tasks with finite concentrability.
    pub fn finite(&self) -> f64 {
        let n = self.concentrability.len().max(1) as f64;
        self.concentrability
            .iter()
            .filter(|c| c.is_finite())
            .count() as f64
            / n
    }
    /// The CSV header of [`SuiteCoverage::csv_fields`].
    pub const HEADER: &'static str =
        "state_coverage,state_action_coverage,concentrability_median,concentrability_finite";
    /// The measures as CSV fields (`inf` for an infinite median).
    pub fn csv_fields(&self) -> String {
        format!(
            "{},{},{},{}",
            self.state,
            self.state_action,
            self.median(),
            self.finite()
        )
    }
}

/// Median (NaN for no value).
pub fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// The largest overestimation of a learned `Q_hat` at unseen free pairs,
/// `max_{(s,a) unseen} (Q_hat(s, a) - Q*(s, a))`; `None` when the dataset holds every free pair.
pub fn unseen_overestimation(
    env: &GridWorld,
    data: &Dataset,
    q_hat: &Mat<f64>,
    q_star: &Mat<f64>,
) -> Option<f64> {
    let mut out: Option<f64> = None;
    for &s in env.free_states() {
        for a in 0..N_ACTIONS {
            if !data.seen(s, a) {
                let e = q_hat[(s, a)] - q_star[(s, a)];
                out = Some(out.map_or(e, |o| o.max(e)));
            }
        }
    }
    out
}

/// The reward of the `expert` kind's goal: a free cell index, or the name of a goal-suite task.
pub fn goal_reward(env: &GridWorld, goal: &str) -> Result<Vec<f64>> {
    let goal = goal.trim();
    let bad = |msg: String| Error::param("data", "goal", msg);
    if let Ok(g) = goal.parse::<usize>() {
        if g >= env.n_states() || !env.is_free(g) {
            return Err(bad(format!("cell {g} is not a free cell of the map")));
        }
        let mut r = vec![0.0; env.n_states()];
        r[g] = 1.0;
        return Ok(r);
    }
    let suite = tasks::goal_suite(env);
    suite
        .tasks
        .iter()
        .find(|t| t.name == goal)
        .map(|t| t.reward.clone())
        .ok_or_else(|| {
            bad(format!(
                "{goal:?} is neither a free cell index nor a goal task name (e.g. {:?})",
                suite.tasks.first().map(|t| t.name.as_str()).unwrap_or("")
            ))
        })
}

/// The dataset of run seed `seed` under the `[data]` section.
pub fn collect(env: &GridWorld, params: &DataParams, seed: u64, gamma: f64) -> Result<Dataset> {
    let goal = match params.kind {
        DataKind::Expert => Some(goal_reward(env, &params.goal)?),
        _ => None,
    };
    params.collect(env, seed, gamma, goal.as_deref())
}
