//! Tabular GPI-LS and GPI-PD (Alegre et al. 2022, 2023; their Algorithms 1 and 2)
//! and two baselines, all learning from environment interaction with a sample counter.
//!
//! # The shared learner
//!
//! A policy set of members `(w_i, psi_i)`: tabular successor features `psi_i(s, a) in R^m` (the
//! multi-objective action value, `q_w = psi . w`) of the policy greedy in `psi_i . w_i`. A new
//! member for weight `w` is warm-started from the member best for `w` (the first one from the
//! optimistic bound [`optimistic_bound`] on every entry, so untried pairs look good and are
//! explored, as in R-max style optimism) and trained for
//! `steps_per_weight` environment steps. Every transition updates every member, each under its
//! own weight (the tabular form of the seed's weight-conditioned `Q(s, a, w)` trained on all
//! experience; without it stale optimistic members would steer GPI behaviour forever), by SF
//! Q-learning:
//!
//! `psi(s, a) <- psi(s, a) + alpha [R(s') + gamma (1 - done) psi(s', a') - psi(s, a)]`,
//! `a' = argmax_a psi(s', a) . w`,
//!
//! acting epsilon-greedily (random tie-breaks) with a behaviour policy that depends on the
//! method. Episodes start from the problem's start distribution, end at a terminal cell and are
//! truncated (bootstrapped) after `episode_len` steps. Policy evaluation (the seed's
//! `V <- evaluate v^{pi_w}`, Alg. 2 line 5) is exact: `v_i` is the exact value vector of member
//! `i`'s greedy policy ([`MoProblem::value_vector`]), which in this deterministic MDP equals an
//! untruncated Monte-Carlo rollout from each start; like MORL-Baselines' evaluation episodes in
//! a separate environment, it is not counted by the sample counter. These values drive the
//! choice of weights, the warm start and RemoveDominated, and are the reported metrics.
//!
//! # Methods
//!
//! * `gpi-ls`: the first `m` weights are the extrema; then the corner weight of the evaluated
//!   values (not yet in the support `M`) with the largest GPI priority
//!   `g(w) - max_i v_i . w`, `g(w) = sum_s mu(s) max_a max_i psi_i(s, a) . w` (the GPI
//!   estimate); behaviour: GPI over the set and the new member, `argmax_a max_i psi_i(s, a) . w`.
//!   When every corner is in `M`, the corner of largest priority is refined again (its member
//!   continues training).
//! * `gpi-pd`: `gpi-ls` plus a learned tabular model (deterministic: the observed successor of
//!   every tried `(s, a)`, exact once tried) and prioritised Dyna: after every environment step,
//!   `dyna_steps` model updates (of every member) on pairs sampled with probability proportional
//!   to `|w . delta(s, a)| + 1e-6` (the TD error under the model; prioritised sweeping: after
//!   each update the priorities of the pair and of its model predecessors are recomputed).
//! * `ols`: the same learner and weight loop, but corner weights in creation order (first
//!   unchecked corner; when none is left, every corner in turn) and the behaviour is the new
//!   member alone (no GPI).
//! * `random`: a weight drawn uniformly on the simplex per iteration, behaviour the new member.
//!
//! # Deviations from the seed
//!
//! * Tabular SFs per member instead of one weight-conditioned network; every member is updated
//!   on every transition (Alg. 2, line 23 updates one other support weight per step).
//! * GPI-PD's Dyna priority is the model TD error (prioritised sweeping), not the seed's GPI gap
//!   `q^GPI_w - q^pi_w`: with one table per member, own-policy updates never close that gap, so
//!   it would not decay. The model is the deterministic table, not a probabilistic ensemble.
//! * Every member is trained for a fixed `steps_per_weight` (`done` is always true).
//! * No RemoveDominated: with one table per member, removing an unfinished member (e.g. one
//!   whose optimistic greedy policy still loops) would discard its learning, which the seed's
//!   shared network keeps; dominated members change neither EU, MUL nor hypervolume.

use super::ccs::{corner_weights, extrema, same_weight};
use super::{MoProblem, dot, metrics};
use crate::env::N_ACTIONS;
use crate::error::{Error, Result};
use crate::params::{self as check, ParamError, ParamGuard};
use crate::policy;
use rand::RngExt;
use rand::rngs::StdRng;

/// A learning method (module doc).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    GpiPd,
    GpiLs,
    Ols,
    Random,
}

impl Method {
    pub const ALL: [Method; 4] = [Method::GpiPd, Method::GpiLs, Method::Ols, Method::Random];
    pub fn name(self) -> &'static str {
        match self {
            Method::GpiPd => "gpi-pd",
            Method::GpiLs => "gpi-ls",
            Method::Ols => "ols",
            Method::Random => "random",
        }
    }
    fn uses_gpi(self) -> bool {
        matches!(self, Method::GpiPd | Method::GpiLs)
    }
}

/// Learning hyper-parameters. Defaults: 40,000 steps, 1,000 per weight, evaluation every 500,
/// `alpha = 1` (deterministic dynamics), `epsilon = 0.1`, episodes of 100 steps, 8 Dyna
/// updates per step, 5 seeds (quick: 2 seeds, 4,000 steps).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MorlParams {
    pub seeds: usize,
    pub steps: usize,
    pub steps_per_weight: usize,
    pub eval_every: usize,
    pub alpha: f64,
    pub epsilon: f64,
    pub episode_len: usize,
    pub dyna_steps: usize,
}

impl Default for MorlParams {
    fn default() -> Self {
        MorlParams {
            seeds: 5,
            steps: 40_000,
            steps_per_weight: 1_000,
            eval_every: 500,
            alpha: 1.0,
            epsilon: 0.1,
            episode_len: 100,
            dyna_steps: 8,
        }
    }
}

impl ParamGuard for MorlParams {
    fn validate(&self) -> std::result::Result<(), ParamError> {
        check::count("seeds", self.seeds)?;
        check::count("steps", self.steps)?;
        check::count("steps_per_weight", self.steps_per_weight)?;
        check::count("eval_every", self.eval_every)?;
        check::count("episode_len", self.episode_len)?;
        check::step("alpha", self.alpha)?;
        check::unit_interval("epsilon", self.epsilon)
    }
}

/// Metrics of the set at one point of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct EvalPoint {
    pub steps: usize,
    pub eu: f64,
    pub mul: f64,
    /// Hypervolume (`m = 2`; NaN otherwise).
    pub hv: f64,
    pub set_size: usize,
}

/// One run: the curve and the exact values of the final set.
#[derive(Clone, Debug)]
pub struct Run {
    pub curve: Vec<EvalPoint>,
    pub final_values: Vec<Vec<f64>>,
}

/// What a run is scored against: the exact CCS values, the EU weights, the HV reference.
pub struct Scoring {
    pub ccs: Vec<Vec<f64>>,
    pub weights: Vec<Vec<f64>>,
    pub reference: [f64; 2],
}

impl Scoring {
    pub fn score(&self, values: &[Vec<f64>], steps: usize) -> EvalPoint {
        EvalPoint {
            steps,
            eu: metrics::expected_utility(values, &self.weights),
            mul: metrics::max_utility_loss(values, &self.ccs, &self.weights),
            hv: if values.first().is_some_and(|v| v.len() == 2) {
                metrics::hypervolume_2d(values, self.reference)
            } else {
                f64::NAN
            },
            set_size: values.len(),
        }
    }
}

struct Member {
    w: Vec<f64>,
    /// `psi[(s * A + a) * m + k]`.
    psi: Vec<f64>,
    /// Exact value vector of the greedy policy it was computed for (the greedy actions).
    exact: Option<(Vec<usize>, Vec<f64>)>,
}

struct Agent<'a> {
    p: &'a MoProblem,
    m: usize,
    gamma: f64,
    mu: Vec<f64>,
    params: &'a MorlParams,
    method: Method,
    rng: StdRng,
    members: Vec<Member>,
    support: Vec<Vec<f64>>,
    /// Learned model (gpi-pd): observed successor of each pair, predecessors of each state.
    model: Vec<Option<usize>>,
    preds: Vec<Vec<usize>>,
    priority: Vec<f64>,
    state: usize,
    episode_t: usize,
    steps: usize,
}

impl Member {
    fn q(&self, s: usize, a: usize, w: &[f64], m: usize) -> f64 {
        let base = (s * N_ACTIONS + a) * m;
        dot(&self.psi[base..base + m], w)
    }
    fn greedy(&self, s: usize, w: &[f64], m: usize) -> usize {
        policy::argmax((0..N_ACTIONS).map(|a| self.q(s, a, w, m)))
    }
    fn actions(&self, n: usize, m: usize) -> Vec<usize> {
        (0..n).map(|s| self.greedy(s, &self.w, m)).collect()
    }
}

impl<'a> Agent<'a> {
    fn n(&self) -> usize {
        self.p.env.n_states()
    }

    fn reset(&mut self) -> usize {
        let u: f64 = self.rng.random();
        let mut acc = 0.0;
        for (s, &p) in self.mu.iter().enumerate() {
            acc += p;
            if p > 0.0 && u < acc {
                return s;
            }
        }
        self.mu.iter().rposition(|&p| p > 0.0).unwrap_or(0)
    }

    /// The GPI estimate `g(w)` minus the best member's evaluated value at `w`.
    fn gpi_priority(&self, w: &[f64], values: &[Vec<f64>]) -> f64 {
        let g: f64 = self
            .mu
            .iter()
            .enumerate()
            .filter(|(_, p)| **p > 0.0)
            .map(|(s, p)| {
                p * self
                    .members
                    .iter()
                    .flat_map(|mem| (0..N_ACTIONS).map(move |a| mem.q(s, a, w, self.m)))
                    .fold(f64::NEG_INFINITY, f64::max)
            })
            .sum();
        g - metrics::utility(values, w)
    }

    /// The next weight, from the evaluated values of the members (module doc).
    fn next_weight(&mut self, iteration: usize, values: &[Vec<f64>]) -> Vec<f64> {
        if self.method == Method::Random {
            let e: Vec<f64> = (0..self.m)
                .map(|_| -(1.0 - self.rng.random::<f64>()).ln())
                .collect();
            let z: f64 = e.iter().sum();
            return e.iter().map(|x| x / z).collect();
        }
        if iteration < self.m {
            return extrema(self.m)[iteration].clone();
        }
        let corners = corner_weights(values, self.m);
        let fresh: Vec<Vec<f64>> = corners
            .iter()
            .filter(|w| !self.support.iter().any(|s| same_weight(s, w)))
            .cloned()
            .collect();
        if self.method == Method::Ols {
            // The first unchecked corner; when none is left, refine the corners in turn.
            return match fresh.first() {
                Some(w) => w.clone(),
                None if corners.is_empty() => extrema(self.m)[iteration % self.m].clone(),
                None => corners[iteration % corners.len()].clone(),
            };
        }
        let pool = if fresh.is_empty() { &corners } else { &fresh };
        let mut best = (f64::NEG_INFINITY, extrema(self.m)[0].clone());
        for w in pool {
            let pr = self.gpi_priority(w, values);
            if pr > best.0 {
                best = (pr, w.clone());
            }
        }
        best.1
    }

    /// Behaviour action for the member in training (index `cur`) at weight `w`.
    fn act(&mut self, s: usize, cur: usize, w: &[f64]) -> usize {
        if self.rng.random::<f64>() < self.params.epsilon {
            return self.rng.random_range(0..N_ACTIONS);
        }
        let q: Vec<f64> = (0..N_ACTIONS)
            .map(|a| {
                if self.method.uses_gpi() {
                    self.members
                        .iter()
                        .map(|mem| mem.q(s, a, w, self.m))
                        .fold(f64::NEG_INFINITY, f64::max)
                } else {
                    self.members[cur].q(s, a, w, self.m)
                }
            })
            .collect();
        let max = q.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let ties: Vec<usize> = (0..N_ACTIONS).filter(|&a| q[a] >= max - 1e-12).collect();
        ties[self.rng.random_range(0..ties.len())]
    }

    /// The SF Q-learning update of every member (each under its own weight) on `(s, a, s')`.
    fn td_update(&mut self, s: usize, a: usize, next: usize) {
        let m = self.m;
        let (alpha, gamma) = (self.params.alpha, self.gamma);
        let done = self.p.env.is_terminal(next);
        for mem in &mut self.members {
            let a2 = mem.greedy(next, &mem.w, m);
            let base = (s * N_ACTIONS + a) * m;
            let nbase = (next * N_ACTIONS + a2) * m;
            for k in 0..m {
                let boot = if done {
                    0.0
                } else {
                    gamma * mem.psi[nbase + k]
                };
                let target = self.p.rewards[next][k] + boot;
                mem.psi[base + k] += alpha * (target - mem.psi[base + k]);
            }
        }
    }

    /// `|w . delta|` of member `cur` at pair `i` under the model.
    fn model_priority(&self, cur: usize, i: usize, w: &[f64]) -> f64 {
        let Some(next) = self.model[i] else {
            return 0.0;
        };
        let mem = &self.members[cur];
        let (s, a) = (i / N_ACTIONS, i % N_ACTIONS);
        let done = self.p.env.is_terminal(next);
        let a2 = mem.greedy(next, w, self.m);
        let target = dot(&self.p.rewards[next], w)
            + if done {
                0.0
            } else {
                self.gamma * mem.q(next, a2, w, self.m)
            };
        (target - mem.q(s, a, w, self.m)).abs() + 1e-6
    }

    fn dyna(&mut self, cur: usize, w: &[f64]) {
        for _ in 0..self.params.dyna_steps {
            let total: f64 = self.priority.iter().sum();
            if total <= 0.0 {
                return;
            }
            let mut u = self.rng.random::<f64>() * total;
            let mut pick = None;
            for (i, &p) in self.priority.iter().enumerate() {
                if p > 0.0 {
                    pick = Some(i);
                    if u < p {
                        break;
                    }
                    u -= p;
                }
            }
            let Some(i) = pick else { return };
            let next = self.model[i].expect("only tried pairs have priority");
            let (s, a) = (i / N_ACTIONS, i % N_ACTIONS);
            self.td_update(s, a, next);
            self.priority[i] = self.model_priority(cur, i, w);
            for j in self.preds[s].clone() {
                self.priority[j] = self.model_priority(cur, j, w);
            }
        }
    }

    /// One environment step (the sample counter) of member `cur` at `w`.
    fn env_step(&mut self, cur: usize, w: &[f64]) {
        let s = self.state;
        let a = self.act(s, cur, w);
        let next = self.p.env.next_state(s, a);
        self.steps += 1;
        self.episode_t += 1;
        self.td_update(s, a, next);
        if self.method == Method::GpiPd {
            let i = s * N_ACTIONS + a;
            if self.model[i].is_none() {
                self.model[i] = Some(next);
                self.preds[next].push(i);
            }
            self.priority[i] = self.model_priority(cur, i, w);
            for j in self.preds[s].clone() {
                self.priority[j] = self.model_priority(cur, j, w);
            }
            self.dyna(cur, w);
        }
        if self.p.env.is_terminal(next) || self.episode_t >= self.params.episode_len {
            self.state = self.reset();
            self.episode_t = 0;
        } else {
            self.state = next;
        }
    }

    /// Exact value vectors of every member's greedy policy (recomputed only when it changed).
    fn exact_values(&mut self, gamma: f64) -> Result<Vec<Vec<f64>>> {
        let (n, m) = (self.n(), self.m);
        let mut out = Vec::with_capacity(self.members.len());
        for mem in &mut self.members {
            let actions = mem.actions(n, m);
            match &mem.exact {
                Some((cached, v)) if *cached == actions => out.push(v.clone()),
                _ => {
                    let v = self
                        .p
                        .value_vector(&policy::from_actions(&actions), gamma)?;
                    out.push(v.clone());
                    mem.exact = Some((actions, v));
                }
            }
        }
        Ok(out)
    }
}

/// An upper bound `U_k` on every return of objective `k`, the optimistic initial SF: with `c`
/// the largest non-terminal and `t` the largest terminal (one-shot) reward,
/// `U_k = max(c, 0) / (1 - gamma) + max(t, 0)` when either is positive, else `max(c, t)`.
pub fn optimistic_bound(problem: &MoProblem, gamma: f64) -> Vec<f64> {
    let env = &problem.env;
    (0..problem.m())
        .map(|k| {
            let max_of = |terminal: bool| {
                env.free_states()
                    .iter()
                    .filter(|&&s| env.is_terminal(s) == terminal)
                    .map(|&s| problem.rewards[s][k])
                    .fold(f64::NEG_INFINITY, f64::max)
            };
            let (c, t) = (max_of(false), max_of(true));
            if c > 0.0 || t > 0.0 {
                c.max(0.0) / (1.0 - gamma) + t.max(0.0)
            } else {
                c.max(t)
            }
        })
        .collect()
}

/// Runs one method on one problem for `params.steps` environment steps, scoring the set every
/// `eval_every` steps (the member in training included).
pub fn run(
    problem: &MoProblem,
    method: Method,
    params: &MorlParams,
    gamma: f64,
    seed: u64,
    scoring: &Scoring,
) -> Result<Run> {
    params.validate().map_err(|e| e.in_section("morl"))?;
    crate::error::check_gamma(gamma)?;
    if !problem.env.is_deterministic() {
        return Err(Error::Unsupported(format!(
            "{}: GPI-LS / GPI-PD learn a deterministic model; stochastic dynamics (slip {}) are not implemented",
            problem.name,
            problem.env.slip()
        )));
    }
    let n = problem.env.n_states();
    let m = problem.m();
    let mut agent = Agent {
        p: problem,
        m,
        gamma,
        mu: problem.start_distribution(),
        params,
        method,
        rng: crate::rng::rng(seed, &format!("morl/{}/{}", problem.name, method.name())),
        members: Vec::new(),
        support: Vec::new(),
        model: vec![None; n * N_ACTIONS],
        preds: vec![Vec::new(); n],
        priority: vec![0.0; n * N_ACTIONS],
        state: 0,
        episode_t: 0,
        steps: 0,
    };
    agent.state = agent.reset();
    let mut curve = Vec::new();
    let mut iteration = 0;
    while agent.steps < params.steps {
        let values = agent.exact_values(gamma)?;
        let w = agent.next_weight(iteration, &values);
        iteration += 1;
        // A weight already in the set continues its member (the seed's Q(s, a, w) for w in M
        // keeps learning); a new weight starts from the member best for it.
        let cur = match agent.members.iter().position(|mem| same_weight(&mem.w, &w)) {
            Some(i) => i,
            None => {
                let start = (0..agent.members.len())
                    .max_by(|&i, &j| dot(&values[i], &w).total_cmp(&dot(&values[j], &w)));
                let psi = match start {
                    Some(i) => agent.members[i].psi.clone(),
                    None => {
                        let u = optimistic_bound(problem, gamma);
                        (0..n * N_ACTIONS * m).map(|i| u[i % m]).collect()
                    }
                };
                agent.members.push(Member {
                    w: w.clone(),
                    psi,
                    exact: None,
                });
                agent.members.len() - 1
            }
        };
        if method == Method::GpiPd {
            for i in 0..n * N_ACTIONS {
                agent.priority[i] = agent.model_priority(cur, i, &w);
            }
        }
        for _ in 0..params.steps_per_weight {
            if agent.steps >= params.steps {
                break;
            }
            agent.env_step(cur, &w);
            if agent.steps % params.eval_every == 0 {
                let values = agent.exact_values(gamma)?;
                curve.push(scoring.score(&values, agent.steps));
            }
        }
        agent.support.push(w);
    }
    let final_values = agent.exact_values(gamma)?;
    Ok(Run {
        curve,
        final_values,
    })
}
