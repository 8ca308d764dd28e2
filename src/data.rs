//! The offline, reward-free dataset: every (free state, action) transition of the MDP,
//! collected under a uniform behaviour policy (full coverage), as in the paper's Appendix G.
//!
//! Learners see the MDP only through this dataset: minibatches of transitions, the empirical
//! transition table built from them, and random-walk trajectories stitched from that table
//! (DIAYN and ACRO need trajectories offline, without touching `P`).

use crate::env::{GridWorld, N_ACTIONS};
use rand::RngExt;
use rand::rngs::StdRng;

/// One transition `(s, a, s')`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Transition {
    pub s: usize,
    pub a: usize,
    pub next: usize,
}

/// Reward-free offline dataset.
#[derive(Clone, Debug)]
pub struct Dataset {
    pub n_states: usize,
    pub transitions: Vec<Transition>,
    /// Free states present in the dataset, ascending.
    pub states: Vec<usize>,
    /// Empirical successor table `next[s * A + a]`; `usize::MAX` where (s, a) is not in the data.
    table: Vec<usize>,
}

impl Dataset {
    /// Full coverage: every action from every free state, once (under a uniform behaviour
    /// policy every pair is equally likely, so one copy of each is the expected dataset).
    pub fn full_coverage(env: &GridWorld) -> Self {
        let transitions: Vec<Transition> = env
            .free_states()
            .iter()
            .flat_map(|&s| (0..N_ACTIONS).map(move |a| (s, a)))
            .map(|(s, a)| Transition {
                s,
                a,
                next: env.next_state(s, a),
            })
            .collect();
        Self::from_transitions(env.n_states(), transitions)
    }

    pub fn from_transitions(n_states: usize, transitions: Vec<Transition>) -> Self {
        let mut table = vec![usize::MAX; n_states * N_ACTIONS];
        let mut present = vec![false; n_states];
        for t in &transitions {
            table[t.s * N_ACTIONS + t.a] = t.next;
            present[t.s] = true;
        }
        let states = (0..n_states).filter(|&s| present[s]).collect();
        Dataset {
            n_states,
            transitions,
            states,
            table,
        }
    }

    pub fn len(&self) -> usize {
        self.transitions.len()
    }
    pub fn is_empty(&self) -> bool {
        self.transitions.is_empty()
    }

    /// The empirical successor of (s, a), if the dataset holds it.
    pub fn next_of(&self, s: usize, a: usize) -> Option<usize> {
        let t = self.table[s * N_ACTIONS + a];
        (t != usize::MAX).then_some(t)
    }

    /// `batch` transition indices drawn uniformly with replacement.
    pub fn sample_indices(&self, rng: &mut StdRng, batch: usize) -> Vec<usize> {
        (0..batch)
            .map(|_| rng.random_range(0..self.transitions.len()))
            .collect()
    }

    /// A uniformly random dataset state.
    pub fn sample_state(&self, rng: &mut StdRng) -> usize {
        self.states[rng.random_range(0..self.states.len())]
    }

    /// Random-walk trajectories stitched from the empirical transition table: `n` walks of
    /// `len` steps, each starting at a uniformly random dataset state and taking uniformly
    /// random actions among those the dataset holds. Each walk is the list of `len + 1` states
    /// and the `len` actions between them.
    pub fn random_walks(&self, rng: &mut StdRng, n: usize, len: usize) -> Vec<Trajectory> {
        (0..n)
            .map(|_| {
                let mut s = self.sample_state(rng);
                let mut traj = Trajectory {
                    states: vec![s],
                    actions: Vec::with_capacity(len),
                };
                for _ in 0..len {
                    let (a, next) = loop {
                        let a = rng.random_range(0..N_ACTIONS);
                        if let Some(t) = self.next_of(s, a) {
                            break (a, t);
                        }
                    };
                    traj.actions.push(a);
                    traj.states.push(next);
                    s = next;
                }
                traj
            })
            .collect()
    }
}

/// A trajectory: `states[t]`, `actions[t]` taken at `states[t]`, `states[t + 1]` reached.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Trajectory {
    pub states: Vec<usize>,
    pub actions: Vec<usize>,
}

/// The dataset as a state-major table over its free states: `free[i]` the `i`-th free state,
/// `next[i * A + a]` the free index of the successor of `(free[i], a)`, and `rho[j]` the
/// dataset's next-state marginal over free index `j`. Only a full-coverage dataset (every action
/// of every free state, successors among the free states) has one: state-major sweeps (every
/// free state and every action for a latent) are then legal.
#[derive(Clone, Debug)]
pub struct StateTable {
    pub free: Vec<usize>,
    pub next: Vec<usize>,
    pub rho: Vec<f64>,
}

impl StateTable {
    pub fn new(data: &Dataset) -> crate::error::Result<StateTable> {
        let free = data.states.clone();
        let mut index = vec![usize::MAX; data.n_states];
        for (i, &s) in free.iter().enumerate() {
            index[s] = i;
        }
        let mut next = Vec::with_capacity(free.len() * N_ACTIONS);
        for &s in &free {
            for a in 0..N_ACTIONS {
                let t = data
                    .next_of(s, a)
                    .map(|t| index[t])
                    .filter(|&t| t != usize::MAX);
                next.push(t.ok_or_else(|| {
                    crate::error::Error::Failed(format!(
                        "state-major sweeps need a full-coverage dataset: (state {s}, action {a}) \
                         is missing or leaves the dataset's states"
                    ))
                })?);
            }
        }
        let mut rho = vec![0.0; free.len()];
        for t in &data.transitions {
            if index[t.next] != usize::MAX {
                rho[index[t.next]] += 1.0 / data.len() as f64;
            }
        }
        Ok(StateTable { free, next, rho })
    }
    /// Number of free states.
    pub fn len(&self) -> usize {
        self.free.len()
    }
    pub fn is_empty(&self) -> bool {
        self.free.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn full_coverage_holds_every_free_pair_once() {
        let env = GridWorld::four_room();
        let d = Dataset::full_coverage(&env);
        assert_eq!(d.len(), 68 * 5);
        assert_eq!(d.states, env.free_states());
        for &s in env.free_states() {
            for a in 0..N_ACTIONS {
                assert_eq!(d.next_of(s, a), Some(env.next_state(s, a)));
            }
        }
    }

    #[test]
    fn walks_follow_the_dataset_and_are_seeded() {
        let env = GridWorld::four_room();
        let d = Dataset::full_coverage(&env);
        let w1 = d.random_walks(&mut StdRng::seed_from_u64(3), 5, 20);
        let w2 = d.random_walks(&mut StdRng::seed_from_u64(3), 5, 20);
        assert_eq!(w1, w2);
        for w in &w1 {
            for t in 0..20 {
                assert_eq!(w.states[t + 1], env.next_state(w.states[t], w.actions[t]));
            }
        }
    }
}
