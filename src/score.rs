//! Scoring a policy on a task against the exact optimum (the README's Conventions):
//!
//! * accuracy = mean over free states of the probability the policy puts on optimal actions
//!   (for a greedy policy, the fraction of free states whose action is optimal);
//! * normalised return = `(J(pi) - J(unif)) / (J(pi*) - J(unif))`, `J` the mean over free start
//!   states of `V`, computed exactly. It is at most 1 and negative when `pi` is worse than the
//!   uniform policy; when `J(pi*) = J(unif)` (every policy is optimal) it is 1.

use crate::env::{GridWorld, N_ACTIONS};
use crate::error::Result;
use crate::exact;
use crate::policy::{self, Policy};
use crate::tasks::Task;
use faer::Mat;

/// The exact truth for one task, computed once and shared by every row.
#[derive(Clone, Debug)]
pub struct TaskTruth {
    pub q_star: Mat<f64>,
    pub optimal: Vec<[bool; N_ACTIONS]>,
    pub j_star: f64,
    pub j_uniform: f64,
}

impl TaskTruth {
    pub fn new(env: &GridWorld, task: &Task, gamma: f64) -> Result<Self> {
        let (q_star, optimal) = exact::optimal_q_and_actions(env, &task.reward, gamma)?;
        let v_star: Vec<f64> = (0..env.n_states())
            .map(|s| {
                (0..N_ACTIONS)
                    .map(|a| q_star[(s, a)])
                    .fold(f64::NEG_INFINITY, f64::max)
            })
            .collect();
        let j_star = exact::mean_free_value(env, &v_star);
        let j_uniform = exact::mean_free_value(
            env,
            &exact::v_pi(env, &policy::uniform(env), gamma, &task.reward)?,
        );
        Ok(TaskTruth {
            q_star,
            optimal,
            j_star,
            j_uniform,
        })
    }
}

/// Accuracy: mean over free states of the probability on optimal actions.
pub fn accuracy(env: &GridWorld, pi: &Policy, truth: &TaskTruth) -> f64 {
    let free = env.free_states();
    let total: f64 = free
        .iter()
        .map(|&s| {
            (0..N_ACTIONS)
                .filter(|&a| truth.optimal[s][a])
                .map(|a| pi[(s, a)])
                .sum::<f64>()
        })
        .sum();
    total / free.len() as f64
}

/// Normalised return of `pi` (see the module doc).
pub fn normalised_return(
    env: &GridWorld,
    pi: &Policy,
    task: &Task,
    truth: &TaskTruth,
    gamma: f64,
) -> Result<f64> {
    let j = exact::mean_free_value(env, &exact::v_pi(env, pi, gamma, &task.reward)?);
    let span = truth.j_star - truth.j_uniform;
    if span.abs() <= 1e-12 * (1.0 + truth.j_star.abs()) {
        return Ok(1.0);
    }
    Ok((j - truth.j_uniform) / span)
}

/// Both scores of one policy on one task.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TaskScore {
    pub accuracy: f64,
    pub normalised_return: f64,
}

pub fn score(
    env: &GridWorld,
    pi: &Policy,
    task: &Task,
    truth: &TaskTruth,
    gamma: f64,
) -> Result<TaskScore> {
    Ok(TaskScore {
        accuracy: accuracy(env, pi, truth),
        normalised_return: normalised_return(env, pi, task, truth, gamma)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tasks;

    #[test]
    fn optimal_policy_scores_one_and_uniform_scores_zero_return() {
        let env = GridWorld::four_room();
        let task = &tasks::goal_suite(&env).tasks[10];
        let truth = TaskTruth::new(&env, task, 0.99).unwrap();
        let best = policy::greedy(&truth.q_star);
        let s = score(&env, &best, task, &truth, 0.99).unwrap();
        assert_eq!(s.accuracy, 1.0);
        assert!((s.normalised_return - 1.0).abs() < 1e-9);
        let u = score(&env, &policy::uniform(&env), task, &truth, 0.99).unwrap();
        assert!(u.normalised_return.abs() < 1e-9);
        assert!(u.accuracy > 0.0 && u.accuracy < 1.0);
        // A policy that always stays is far from optimal.
        let stay = policy::from_actions(&vec![0; env.n_states()]);
        let st = score(&env, &stay, task, &truth, 0.99).unwrap();
        assert!(st.accuracy < 0.05, "{}", st.accuracy);
    }
}
