//! Per-task probes recorded beside each score, averaged over a suite's tasks:
//!
//! * `ceiling`: accuracy of the row's exact-ceiling policy ([`crate::ceiling`]), where it has one;
//! * `pred_return_ratio`: `mean_{free (s,a)} Qhat / mean Q*`, `Qhat = Mhat r` from the row's
//!   predicted measure (rows that predict one at the lab's discount): far below 1 means the
//!   predicted values are small everywhere (for PSM: the LP barely leaves the centre);
//! * `overshoot_frac`: the fraction of free `(s, a)` with `Qhat > Q* + 0.01 max |Q*|` (a valid
//!   measure of any policy never exceeds `Q*`; overshoot means the relaxation is exploited);
//! * accuracy on goal tasks by BFS distance to the goal: `<= 3`, `4-8`, `>= 9` steps.

use super::record::CurvePoint;
use crate::contract::Context;
use crate::contract::Inferred;
use crate::contract::Prepared;
use crate::env::{GridWorld, N_ACTIONS};
use crate::exact;
use crate::policy::Policy;
use crate::rng::derive_seed;
use crate::score::TaskTruth;
use crate::tasks::Task;
use std::collections::VecDeque;

/// Distance bins of the goal-task accuracy: upper bounds (inclusive) of the first two bins.
pub const NEAR: usize = 3;
pub const MID: usize = 8;

/// Sums of every probe over a suite's tasks.
#[derive(Default)]
pub struct Probes {
    ceiling: Vec<f64>,
    ratio: Vec<f64>,
    overshoot: Vec<f64>,
    bins: [(f64, usize); 3],
}

/// The averaged probes of one suite (`None` where no task had the probe).
pub struct ProbeMeans {
    pub ceiling: Option<f64>,
    pub pred_return_ratio: Option<f64>,
    pub overshoot_frac: Option<f64>,
    pub acc_goal: [Option<f64>; 3],
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// The goal cell of a goal task: its one rewarded cell.
pub fn goal_of(task: &Task) -> Option<usize> {
    let nz: Vec<usize> = (0..task.reward.len())
        .filter(|&s| task.reward[s] != 0.0)
        .collect();
    (nz.len() == 1 && task.reward[nz[0]] > 0.0).then(|| nz[0])
}

/// BFS distances (steps) from every cell to `goal` over the true dynamics (`usize::MAX` where
/// the goal cannot be reached).
pub fn distances_to(env: &GridWorld, goal: usize) -> Vec<usize> {
    let n = env.n_states();
    let mut dist = vec![usize::MAX; n];
    // Reverse edges: s -> s' for every successor of positive probability.
    let mut preds = vec![Vec::new(); n];
    for &s in env.free_states() {
        for a in 0..N_ACTIONS {
            for &(t, _) in env.successors(s, a) {
                preds[t].push(s);
            }
        }
    }
    dist[goal] = 0;
    let mut q = VecDeque::from([goal]);
    while let Some(t) = q.pop_front() {
        for &s in &preds[t] {
            if dist[s] == usize::MAX {
                dist[s] = dist[t] + 1;
                q.push_back(s);
            }
        }
    }
    dist
}

impl Probes {
    /// Adds one task.
    pub fn add(
        &mut self,
        env: &GridWorld,
        task: &Task,
        truth: &TaskTruth,
        inferred: &Inferred,
        ceiling: Option<&Policy>,
    ) {
        if let Some(pi) = ceiling {
            self.ceiling.push(crate::score::accuracy(env, pi, truth));
        }
        if let (Some(m), None) = (&inferred.predicted_measure, inferred.measure_gamma) {
            let q = exact::q_from_measure(m, &task.reward);
            let free = env.free_states();
            let qmax = free
                .iter()
                .flat_map(|&s| (0..N_ACTIONS).map(move |a| (s, a)))
                .map(|(s, a)| truth.q_star[(s, a)].abs())
                .fold(0.0, f64::max);
            let (mut sq, mut sqs, mut over) = (0.0, 0.0, 0usize);
            for &s in free {
                for a in 0..N_ACTIONS {
                    sq += q[(s, a)];
                    sqs += truth.q_star[(s, a)];
                    if q[(s, a)] > truth.q_star[(s, a)] + 0.01 * qmax {
                        over += 1;
                    }
                }
            }
            if sqs.abs() > 1e-12 {
                self.ratio.push(sq / sqs);
            }
            self.overshoot
                .push(over as f64 / (free.len() * N_ACTIONS) as f64);
        }
        if let Some(g) = goal_of(task) {
            let dist = distances_to(env, g);
            for &s in env.free_states() {
                let d = dist[s];
                let bin = if d <= NEAR {
                    0
                } else if d <= MID {
                    1
                } else {
                    2
                };
                if d == usize::MAX {
                    continue;
                }
                let acc: f64 = (0..N_ACTIONS)
                    .filter(|&a| truth.optimal[s][a])
                    .map(|a| inferred.policy[(s, a)])
                    .sum();
                self.bins[bin].0 += acc;
                self.bins[bin].1 += 1;
            }
        }
    }

    pub fn means(&self) -> ProbeMeans {
        ProbeMeans {
            ceiling: mean(&self.ceiling),
            pred_return_ratio: mean(&self.ratio),
            overshoot_frac: mean(&self.overshoot),
            acc_goal: self.bins.map(|(s, n)| (n > 0).then(|| s / n as f64)),
        }
    }
}

/// Every `CURVE_STRIDE`-th task of a suite is in its learning-curve subset.
pub const CURVE_STRIDE: usize = 4;

/// The learning curve of a phase with snapshots ([`crate::contract::Prepared::checkpoints`]):
/// at each snapshot the mean accuracy on the curve subset of the suite and the mean
/// successor-measure error of the acting policy (where the snapshot predicts a measure).
/// Empty for phases without snapshots, and when a snapshot fails on a task.
pub fn curve(
    plan: &super::Plan,
    prepared: &dyn Prepared,
    suite: &str,
    tasks: &[Task],
    truths: &[TaskTruth],
    base: &Context,
) -> Vec<CurvePoint> {
    let mut out = Vec::new();
    for (step, snap) in prepared.checkpoints() {
        let (mut acc, mut sm, mut n) = (0.0, Vec::new(), 0usize);
        for (k, (task, truth)) in tasks.iter().zip(truths).enumerate() {
            if k % CURVE_STRIDE != 0 {
                continue;
            }
            let ctx = base.with_seed(derive_seed(base.seed, &format!("{suite}/{k}")));
            let Ok(inf) = snap.infer(task, &ctx) else {
                return Vec::new();
            };
            acc += crate::score::accuracy(&plan.env, &inf.policy, truth);
            n += 1;
            if let Some(m) = &inf.predicted_measure {
                let g = inf.measure_gamma.unwrap_or(plan.spec.gamma);
                if let Ok(e) = exact::successor_measure(&plan.env, &inf.policy, g) {
                    sm.push(exact::measure_error(&plan.env, m, &e));
                }
            }
        }
        if n == 0 {
            continue;
        }
        out.push(CurvePoint::new(step, acc / n as f64, mean(&sm)));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances_on_the_four_room_are_bfs_steps() {
        let env = GridWorld::four_room();
        let g = 12; // (1, 1)
        let d = distances_to(&env, g);
        assert_eq!(d[g], 0);
        assert_eq!(d[13], 1);
        assert_eq!(d[24], 2); // (2, 2)
        // The map's diameter is 16 steps: every free cell is reachable within it.
        assert!(env.free_states().iter().all(|&s| d[s] <= 16));
        assert!(env.free_states().iter().any(|&s| d[s] >= 9));
    }
}
