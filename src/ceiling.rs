//! Exact ceilings (the README's Conventions): the policy a family acts with when its own assumption is kept
//! and its learning is exact, on the true dynamics. A learned row is read against its ceiling:
//! a gap to the ceiling is training, a gap from the ceiling to the optimum is the assumption.
//!
//! * X+SF, FB: with `z` the least squares of the task reward on the family's regression design
//!   (its cumulant rows over the dataset's transitions), a converged TD phase acts with the
//!   optimal policy of the projected reward. For the cumulant `phi(s')` that reward is the
//!   state reward `phi z` on arrival. For `phi(s') - phi(s)` it is the potential difference
//!   `Phi(s') - Phi(s)` with `Phi = phi z`, whose discounted return from `(s, a)` is
//!   `(1 - gamma) Q_Phi(s, a) - Phi(s)`: the same greedy actions as the state reward `Phi`. So
//!   both are [`projected_reward_policy`]: the exact optimum (`exact::optimal_q`) of `phi z`.
//! * PSM, PVF: their fits use only the dataset's transition table; where that table is the true
//!   dynamics ([`data_is_exact`]) the learned representation *is* the exact one.
//!
//! A ceiling policy is uniform over the actions that are optimal for the projected reward
//! (the README's (Conventions) tolerance), so exact ties (for example far from every rewarded cell) are not
//! broken in the family's favour or against it.

use crate::data::Dataset;
use crate::env::{GridWorld, N_ACTIONS};
use crate::error::Result;
use crate::exact;
use crate::numerics::linalg::pinv_solve;
use crate::policy::Policy;
use faer::Mat;

/// Uniform over each state's action set (an empty set gets the uniform row).
pub fn set_policy(sets: &[[bool; N_ACTIONS]]) -> Policy {
    Mat::from_fn(sets.len(), N_ACTIONS, |s, a| {
        let n = sets[s].iter().filter(|&&b| b).count();
        match n {
            0 => 1.0 / N_ACTIONS as f64,
            _ if sets[s][a] => 1.0 / n as f64,
            _ => 0.0,
        }
    })
}

/// Uniform over the optimal actions of the state reward `r` (on arrival) at `gamma`, by exact
/// policy iteration on the true dynamics (`exact::optimal_q`).
pub fn optimal_policy(env: &GridWorld, r: &[f64], gamma: f64) -> Result<Policy> {
    let (_, sets) = exact::optimal_q_and_actions(env, r, gamma)?;
    Ok(set_policy(&sets))
}

/// The optimal policy of the projected reward `phi z`, `z` the minimum-norm least squares of
/// `r(s'_i)` on the design rows (`design` row `i` is the cumulant of dataset transition `i`,
/// `arrivals[i]` its next state).
pub fn projected_reward_policy(
    env: &GridWorld,
    phi: &Mat<f64>,
    design: &Mat<f64>,
    arrivals: &[usize],
    r: &[f64],
    gamma: f64,
) -> Result<Policy> {
    let b = Mat::from_fn(arrivals.len(), 1, |i, _| r[arrivals[i]]);
    let z = pinv_solve(design, &b, 1e-10)?;
    let projected: Vec<f64> = (0..phi.nrows())
        .map(|s| (0..phi.ncols()).map(|t| phi[(s, t)] * z[(t, 0)]).sum())
        .collect();
    optimal_policy(env, &projected, gamma)
}

/// Whether the dataset's transition table is the true dynamics: the dynamics are
/// deterministic and every free `(s, a)` is in it, with the true successor.
pub fn data_is_exact(env: &GridWorld, data: &Dataset) -> bool {
    env.is_deterministic()
        && env.free_states()
        .iter()
        .all(|&s| (0..N_ACTIONS).all(|a| data.sole_next(s, a) == Some(env.next_state(s, a))))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tasks;

    /// With one-hot features the projected reward is the reward itself, so the ceiling is the
    /// optimal policy: accuracy 1 on every goal task.
    #[test]
    fn one_hot_ceiling_is_the_optimum() {
        let env = GridWorld::four_room();
        let data = Dataset::full_coverage(&env);
        let n = env.n_states();
        let phi = Mat::<f64>::identity(n, n);
        let design = Mat::from_fn(data.len(), n, |i, t| phi[(data.transitions[i].next, t)]);
        let arrivals: Vec<usize> = data.transitions.iter().map(|t| t.next).collect();
        for task in tasks::goal_suite(&env).tasks.iter().step_by(7) {
            let pi = projected_reward_policy(&env, &phi, &design, &arrivals, &task.reward, 0.99)
                .unwrap();
            let truth = crate::score::TaskTruth::new(&env, task, 0.99).unwrap();
            let acc = crate::score::accuracy(&env, &pi, &truth);
            assert!((acc - 1.0).abs() < 1e-12, "{}: {acc}", task.name);
        }
        assert!(data_is_exact(&env, &data));
        let partial = Dataset::from_transitions(n, data.transitions[1..].to_vec());
        assert!(!data_is_exact(&env, &partial));
    }

    /// A constant feature cannot tell cells apart: the ceiling is uniform (every action ties).
    #[test]
    fn constant_feature_ceiling_is_uniform() {
        let env = GridWorld::four_room();
        let data = Dataset::full_coverage(&env);
        let phi = Mat::from_fn(env.n_states(), 1, |_, _| 1.0);
        let design = Mat::from_fn(data.len(), 1, |_, _| 1.0);
        let arrivals: Vec<usize> = data.transitions.iter().map(|t| t.next).collect();
        let task = &tasks::goal_suite(&env).tasks[10];
        let pi =
            projected_reward_policy(&env, &phi, &design, &arrivals, &task.reward, 0.99).unwrap();
        for &s in env.free_states() {
            for a in 0..N_ACTIONS {
                assert!((pi[(s, a)] - 0.2).abs() < 1e-12);
            }
        }
    }
}
