//! The offline, reward-free dataset, as counts.
//!
//! A dataset is the list of its transitions `(s, a, s')` (duplicates kept: counts matter), the
//! episodes they came from when the collector had episodes, and the empirical table built from
//! them: for every pair `(s, a)` the counts `c(s, a, s')` of its observed successors, `n(s, a)`
//! their total and `p_hat(s' | s, a) = c(s, a, s') / n(s, a)`. A pair with `n(s, a) = 0` is
//! *unseen*, and the table says so ([`Dataset::seen`]): no accessor returns a successor for it,
//! and a pair reached more than once is read through its counts, never as one deterministic
//! successor ([`Dataset::sole_next`] answers only when every sample of the pair agrees).
//!
//! Learners see the MDP only through this dataset: minibatches of transitions, the empirical
//! table, and trajectories ([`Dataset::trajectories`]): the dataset's own episodes when it has
//! them, else random walks stitched from its seen pairs (DIAYN, ACRO and CSF need trajectories
//! offline, without touching `P`).
//!
//! # Kinds (the `[data]` profile section, [`DataParams`])
//!
//! * `full` (the default): every (free state, action) transition once, collected under a
//!   uniform behaviour policy (the expected dataset of that policy, as in the paper's
//!   Appendix G).
//! * `random-walk`: `size` transitions from episodes of `episode_len` steps of the uniform
//!   random policy, each from a uniformly drawn free start (the last episode cut at `size`).
//! * `expert`: the same episodes under the epsilon-greedy optimal policy of one goal task
//!   (uniform over its optimal set with probability `1 - epsilon`, uniform over all actions
//!   with `epsilon`).
//! * `drop-action`: `base` (`full` or `random-walk`) with every transition of `action`
//!   removed; episodes are split where a removed transition was.
//! * `file`: the transitions of a CSV file `s,a,next[,episode]`, each checked against the map
//!   (free source state, action in range, a successor the map's dynamics allow).
//!
//! Collection is seeded by the run seed alone (stream `data/collect`): every family of one seed
//! sees the same dataset, and each seed its own. Successors are drawn through one function,
//! [`step`], the map's dynamics. The default section is left out of the resolved profile and
//! its fingerprint (`registry::OMITTED_AT_DEFAULT`), so results of the default dataset keep
//! their provenance; any other section enters the fingerprint and the representation cache key.
//! The lab writes `coverage.csv` (per seed and suite, [`crate::coverage`]) beside the tables of
//! a run whose `[data]` is not the default.
//!
//! # Training regime (`batch`)
//!
//! `full` (full-batch passes over the dataset, or the state-major table when the dataset has
//! one) or `minibatch`: `batch_size` transitions drawn uniformly with replacement per step from
//! the phase's own seeded stream (the value heads and the TD phases that read
//! [`DataParams::minibatch`]).

use crate::env::{GridWorld, N_ACTIONS};
use crate::error::{Error, Result};
use crate::params::{self as check, ParamError, ParamGuard};
use rand::RngExt;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};
use std::ops::Range;

/// One transition `(s, a, s')`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Transition {
    pub s: usize,
    pub a: usize,
    pub next: usize,
}

/// The successor of `(s, a)` under the map's dynamics for the uniform draw `u` in `[0, 1)`:
/// the one place a collector reads the dynamics.
pub fn step(env: &GridWorld, s: usize, a: usize, u: f64) -> usize {
    env.sample_next(s, a, u)
}

/// The successors the map's dynamics allow from `(s, a)`, with their probabilities.
pub fn successors(env: &GridWorld, s: usize, a: usize) -> &[(usize, f64)] {
    env.successors(s, a)
}

/// Reward-free offline dataset with its empirical (counted) transition table.
#[derive(Clone, Debug)]
pub struct Dataset {
    pub n_states: usize,
    /// Every sample, in collection order (duplicates kept).
    pub transitions: Vec<Transition>,
    /// Source states present in the dataset (states with at least one seen action), ascending.
    pub states: Vec<usize>,
    /// Episodes as index ranges into `transitions` (empty when the dataset has none).
    pub episodes: Vec<Range<usize>>,
    /// Minibatch size of the training regime (`None`: full batch), see [`DataParams`].
    pub minibatch: Option<usize>,
    /// `counts[s * A + a]`: the observed successors of `(s, a)` with their counts, ascending.
    counts: Vec<Vec<(usize, usize)>>,
}

impl Dataset {
    /// Full coverage: every action from every free state, once (under a uniform behaviour
    /// policy every pair is equally likely, so one copy of each is the expected dataset).
    /// Under stochastic dynamics each pair's successor is drawn from the fixed stream
    /// `data/full` (seed 0); [`DataParams::collect`] draws it from the run seed's stream.
    pub fn full_coverage(env: &GridWorld) -> Self {
        Self::full_drawn(env, &mut crate::rng::rng(0, "data/full"))
    }

    /// Every free pair once, successors drawn from `rng` (no draw under deterministic
    /// dynamics).
    pub fn full_drawn(env: &GridWorld, rng: &mut StdRng) -> Self {
        let det = env.is_deterministic();
        let mut transitions = Vec::with_capacity(env.free_states().len() * N_ACTIONS);
        for &s in env.free_states() {
            for a in 0..N_ACTIONS {
                let next = if det {
                    env.next_state(s, a)
                } else {
                    step(env, s, a, rng.random::<f64>())
                };
                transitions.push(Transition { s, a, next });
            }
        }
        Self::from_transitions(env.n_states(), transitions)
    }

    /// A dataset without episodes.
    pub fn from_transitions(n_states: usize, transitions: Vec<Transition>) -> Self {
        Self::with_episodes(n_states, transitions, Vec::new())
    }

    /// A dataset whose transitions come in `episodes` (ranges into `transitions`).
    pub fn with_episodes(
        n_states: usize,
        transitions: Vec<Transition>,
        episodes: Vec<Range<usize>>,
    ) -> Self {
        let mut counts: Vec<Vec<(usize, usize)>> = vec![Vec::new(); n_states * N_ACTIONS];
        for t in &transitions {
            let c = &mut counts[t.s * N_ACTIONS + t.a];
            match c.binary_search_by_key(&t.next, |&(n, _)| n) {
                Ok(i) => c[i].1 += 1,
                Err(i) => c.insert(i, (t.next, 1)),
            }
        }
        let states = (0..n_states)
            .filter(|&s| (0..N_ACTIONS).any(|a| !counts[s * N_ACTIONS + a].is_empty()))
            .collect();
        Dataset {
            n_states,
            transitions,
            states,
            episodes,
            minibatch: None,
            counts,
        }
    }

    pub fn len(&self) -> usize {
        self.transitions.len()
    }
    pub fn is_empty(&self) -> bool {
        self.transitions.is_empty()
    }

    /// The observed successors of `(s, a)` and their counts (empty: unseen).
    pub fn counts(&self, s: usize, a: usize) -> &[(usize, usize)] {
        &self.counts[s * N_ACTIONS + a]
    }
    /// Number of samples of `(s, a)`.
    pub fn n(&self, s: usize, a: usize) -> usize {
        self.counts(s, a).iter().map(|&(_, c)| c).sum()
    }
    /// Whether the dataset holds `(s, a)` at least once.
    pub fn seen(&self, s: usize, a: usize) -> bool {
        !self.counts(s, a).is_empty()
    }
    /// The empirical successor distribution `p_hat(. | s, a)` (empty: unseen).
    pub fn p_hat(&self, s: usize, a: usize) -> Vec<(usize, f64)> {
        let n = self.n(s, a) as f64;
        self.counts(s, a)
            .iter()
            .map(|&(t, c)| (t, c as f64 / n))
            .collect()
    }
    /// The successor of `(s, a)` when every sample of the pair reached the same state; `None`
    /// when the pair is unseen or its samples disagree.
    pub fn sole_next(&self, s: usize, a: usize) -> Option<usize> {
        match self.counts(s, a) {
            [(t, _)] => Some(*t),
            _ => None,
        }
    }
    /// The seen actions of `s`, ascending.
    pub fn seen_actions(&self, s: usize) -> Vec<usize> {
        (0..N_ACTIONS).filter(|&a| self.seen(s, a)).collect()
    }
    /// A hash of the samples and the training regime (state count, transitions in order,
    /// minibatch size): equal datasets hash equal within a process (`DefaultHasher`), which
    /// keys results memoised across seeds (`learn::pvf`).
    pub fn fingerprint(&self) -> u64 {
        use std::hash::{Hash, Hasher};
        let mut h = std::hash::DefaultHasher::new();
        (self.n_states, self.minibatch).hash(&mut h);
        for t in &self.transitions {
            (t.s, t.a, t.next).hash(&mut h);
        }
        h.finish()
    }

    /// Whether every action of every dataset state is seen with one successor, inside the
    /// dataset's states: the state-major table ([`StateTable`]) exists.
    pub fn is_state_complete(&self) -> bool {
        self.states.iter().all(|&s| {
            (0..N_ACTIONS).all(|a| {
                self.sole_next(s, a)
                    .is_some_and(|t| self.states.binary_search(&t).is_ok())
            })
        })
    }

    /// `batch` transition indices drawn uniformly with replacement.
    pub fn sample_indices(&self, rng: &mut StdRng, batch: usize) -> Vec<usize> {
        (0..batch)
            .map(|_| rng.random_range(0..self.transitions.len()))
            .collect()
    }

    /// The transition indices of one training step: every transition in order when the phase
    /// asks for at least the whole dataset and the regime is full batch, else `batch` (or the
    /// regime's minibatch size) drawn uniformly with replacement from `rng`.
    pub fn batch_indices(&self, rng: &mut StdRng, batch: usize) -> Vec<usize> {
        match self.minibatch {
            Some(b) => self.sample_indices(rng, b),
            None if batch >= self.len() => (0..self.len()).collect(),
            None => self.sample_indices(rng, batch),
        }
    }

    /// A uniformly random dataset state.
    pub fn sample_state(&self, rng: &mut StdRng) -> usize {
        self.states[rng.random_range(0..self.states.len())]
    }

    /// A successor of the seen pair `(s, a)` drawn from its counts (no draw when the pair has
    /// one successor).
    fn sample_next(&self, rng: &mut StdRng, s: usize, a: usize) -> usize {
        let c = self.counts(s, a);
        if let [(t, _)] = c {
            return *t;
        }
        let mut k = rng.random_range(0..self.n(s, a));
        for &(t, n) in c {
            if k < n {
                return t;
            }
            k -= n;
        }
        unreachable!("k < n(s, a)")
    }

    /// Random-walk trajectories stitched from the empirical table: `n` walks of at most `len`
    /// steps, each starting at a uniformly random dataset state, taking uniformly random
    /// actions among those the dataset holds at the current state and a successor drawn from
    /// its counts. A walk that reaches a state with no seen action ends there (shorter).
    pub fn random_walks(&self, rng: &mut StdRng, n: usize, len: usize) -> Vec<Trajectory> {
        (0..n)
            .map(|_| {
                let mut s = self.sample_state(rng);
                let mut traj = Trajectory {
                    states: vec![s],
                    actions: Vec::with_capacity(len),
                };
                for _ in 0..len {
                    if (0..N_ACTIONS).all(|a| !self.seen(s, a)) {
                        break;
                    }
                    let a = loop {
                        let a = rng.random_range(0..N_ACTIONS);
                        if self.seen(s, a) {
                            break a;
                        }
                    };
                    let next = self.sample_next(rng, s, a);
                    traj.actions.push(a);
                    traj.states.push(next);
                    s = next;
                }
                traj
            })
            .collect()
    }

    /// The dataset's own episodes as trajectories (empty when it has none).
    pub fn episode_trajectories(&self) -> Vec<Trajectory> {
        self.episodes
            .iter()
            .filter(|r| !r.is_empty())
            .map(|r| {
                let tr = &self.transitions[r.clone()];
                let mut states = vec![tr[0].s];
                states.extend(tr.iter().map(|t| t.next));
                Trajectory {
                    states,
                    actions: tr.iter().map(|t| t.a).collect(),
                }
            })
            .collect()
    }

    /// Trajectories for the trajectory-based families: the dataset's own episodes when it has
    /// them (`n` and `len` unused), else [`Dataset::random_walks`].
    pub fn trajectories(&self, rng: &mut StdRng, n: usize, len: usize) -> Vec<Trajectory> {
        if self.episodes.is_empty() {
            self.random_walks(rng, n, len)
        } else {
            self.episode_trajectories()
        }
    }
}

/// A trajectory: `states[t]`, `actions[t]` taken at `states[t]`, `states[t + 1]` reached.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Trajectory {
    pub states: Vec<usize>,
    pub actions: Vec<usize>,
}

impl Trajectory {
    /// Number of steps.
    pub fn len(&self) -> usize {
        self.actions.len()
    }
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }
}

/// The dataset as a state-major table over its states: `free[i]` the `i`-th dataset state,
/// `next[i * A + a]` the index of the successor of `(free[i], a)`, and `rho[j]` the dataset's
/// next-state marginal over index `j`. Only a state-complete dataset
/// ([`Dataset::is_state_complete`]: every action of every dataset state seen, with one
/// successor among the dataset's states) has one, and then state-major sweeps (every state and
/// every action for a latent) are legal; the families fall back to transition batches
/// otherwise.
#[derive(Clone, Debug)]
pub struct StateTable {
    pub free: Vec<usize>,
    pub next: Vec<usize>,
    pub rho: Vec<f64>,
}

impl StateTable {
    pub fn new(data: &Dataset) -> Result<StateTable> {
        let free = data.states.clone();
        let mut index = vec![usize::MAX; data.n_states];
        for (i, &s) in free.iter().enumerate() {
            index[s] = i;
        }
        let mut next = Vec::with_capacity(free.len() * N_ACTIONS);
        for &s in &free {
            for a in 0..N_ACTIONS {
                let t = data
                    .sole_next(s, a)
                    .map(|t| index[t])
                    .filter(|&t| t != usize::MAX);
                next.push(t.ok_or_else(|| {
                    Error::Failed(format!(
                        "state-major sweeps need a state-complete dataset: (state {s}, action {a}) \
                         is unseen, has several successors or leaves the dataset's states"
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
    /// The table when the dataset is state-complete, else `None`.
    pub fn try_new(data: &Dataset) -> Option<StateTable> {
        data.is_state_complete()
            .then(|| StateTable::new(data).ok())
            .flatten()
    }
    /// Number of free states.
    pub fn len(&self) -> usize {
        self.free.len()
    }
    pub fn is_empty(&self) -> bool {
        self.free.is_empty()
    }
}

/// What the dataset holds (`[data] kind`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DataKind {
    #[default]
    Full,
    RandomWalk,
    Expert,
    DropAction,
    File,
}

/// The dataset a `drop-action` dataset removes an action from (`[data] base`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BaseKind {
    #[default]
    Full,
    RandomWalk,
}

/// The training regime of the value heads and TD phases (`[data] batch`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BatchKind {
    #[default]
    Full,
    Minibatch,
}

/// The `[data]` profile section: which dataset every family of a seed trains on, and the
/// training regime (module doc). The default is today's full-coverage dataset, full batch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DataParams {
    pub kind: DataKind,
    /// `random-walk`, `expert`: number of transitions.
    pub size: usize,
    /// `random-walk`, `expert`: steps per episode.
    pub episode_len: usize,
    /// `expert`: probability of a uniformly random action.
    pub epsilon: f64,
    /// `expert`: the goal task, a free cell index or a goal-suite task name.
    pub goal: String,
    /// `drop-action`: the dataset the action is removed from.
    pub base: BaseKind,
    /// `drop-action`: the action removed (0 stay, 1 up, 2 down, 3 left, 4 right).
    pub action: usize,
    /// `file`: the CSV `s,a,next[,episode]`.
    pub path: String,
    pub batch: BatchKind,
    /// `minibatch`: transitions per step.
    pub batch_size: usize,
}

impl Default for DataParams {
    fn default() -> Self {
        DataParams {
            kind: DataKind::Full,
            size: 1000,
            episode_len: 50,
            epsilon: 0.1,
            goal: String::new(),
            base: BaseKind::Full,
            action: 3,
            path: String::new(),
            batch: BatchKind::Full,
            batch_size: 256,
        }
    }
}

/// Checks every key of the `[data]` section.
impl ParamGuard for DataParams {
    fn validate(&self) -> std::result::Result<(), ParamError> {
        let e = |field: &str, msg: &str| Err(ParamError::invalid(field, msg));
        let walks = matches!(self.kind, DataKind::RandomWalk | DataKind::Expert)
            || (self.kind == DataKind::DropAction && self.base == BaseKind::RandomWalk);
        if walks {
            check::count("size", self.size)?;
            check::count("episode_len", self.episode_len)?;
        }
        check::unit_interval("epsilon", self.epsilon)?;
        if self.kind == DataKind::Expert && self.goal.trim().is_empty() {
            return e(
                "goal",
                "kind = \"expert\" needs a goal (a free cell index or a task name)",
            );
        }
        if self.action >= N_ACTIONS {
            return e(
                "action",
                "must be an action index 0..=4 (stay, up, down, left, right)",
            );
        }
        if self.kind == DataKind::File && self.path.trim().is_empty() {
            return e("path", "kind = \"file\" needs the path of a CSV s,a,next");
        }
        if self.batch == BatchKind::Minibatch {
            check::count("batch_size", self.batch_size)?;
        }
        Ok(())
    }
}

impl DataParams {
    /// Whether the section is the default one (today's dataset and regime).
    pub fn is_default(&self) -> bool {
        *self == DataParams::default()
    }

    /// The minibatch size of the regime (`None`: full batch).
    pub fn minibatch(&self) -> Option<usize> {
        (self.batch == BatchKind::Minibatch).then_some(self.batch_size)
    }

    /// Collects the dataset of run seed `seed` (stream `data/collect`). `goal_reward` is the
    /// expert's goal reward (needed for `expert` only), `gamma` its discount.
    pub fn collect(
        &self,
        env: &GridWorld,
        seed: u64,
        gamma: f64,
        goal_reward: Option<&[f64]>,
    ) -> Result<Dataset> {
        self.validate().map_err(|e| e.in_section("data"))?;
        let mut rng = crate::rng::rng(seed, "data/collect");
        let mut data = match (self.kind, self.base) {
            (DataKind::Full, _) | (DataKind::DropAction, BaseKind::Full) => {
                Dataset::full_drawn(env, &mut rng)
            }
            (DataKind::RandomWalk, _) | (DataKind::DropAction, BaseKind::RandomWalk) => {
                let uniform = |_: usize, rng: &mut StdRng| rng.random_range(0..N_ACTIONS);
                episodes(env, &mut rng, self.size, self.episode_len, uniform)
            }
            (DataKind::Expert, _) => {
                let r = goal_reward.ok_or_else(|| {
                    Error::param("data", "goal", "the expert dataset needs its goal task")
                })?;
                let sets = crate::exact::optimal_actions(&crate::exact::optimal_q(env, r, gamma)?);
                let eps = self.epsilon;
                let act = move |s: usize, rng: &mut StdRng| {
                    let opt: Vec<usize> = (0..N_ACTIONS).filter(|&a| sets[s][a]).collect();
                    if rng.random::<f64>() < eps || opt.is_empty() {
                        rng.random_range(0..N_ACTIONS)
                    } else {
                        opt[rng.random_range(0..opt.len())]
                    }
                };
                episodes(env, &mut rng, self.size, self.episode_len, act)
            }
            (DataKind::File, _) => read_csv(env, std::path::Path::new(&self.path))?,
        };
        if self.kind == DataKind::DropAction {
            data = data.without_action(self.action);
        }
        if data.is_empty() {
            return Err(Error::param(
                "data",
                "kind",
                "the dataset holds no transition",
            ));
        }
        data.minibatch = self.minibatch();
        Ok(data)
    }
}

/// `size` transitions from episodes of at most `len` steps from uniformly drawn free starts,
/// actions from `act(state, rng)` and successors from [`step`].
fn episodes(
    env: &GridWorld,
    rng: &mut StdRng,
    size: usize,
    len: usize,
    mut act: impl FnMut(usize, &mut StdRng) -> usize,
) -> Dataset {
    let free = env.free_states();
    let mut transitions = Vec::with_capacity(size);
    let mut eps = Vec::new();
    while transitions.len() < size {
        let start = transitions.len();
        let mut s = free[rng.random_range(0..free.len())];
        for _ in 0..len.min(size - start) {
            let a = act(s, rng);
            let next = step(env, s, a, rng.random::<f64>());
            transitions.push(Transition { s, a, next });
            s = next;
        }
        eps.push(start..transitions.len());
    }
    Dataset::with_episodes(env.n_states(), transitions, eps)
}

impl Dataset {
    /// The dataset without any transition of action `a`; episodes are split where a removed
    /// transition was.
    pub fn without_action(&self, a: usize) -> Dataset {
        let mut transitions = Vec::new();
        let mut eps = Vec::new();
        for r in &self.episodes {
            let mut start = transitions.len();
            for t in &self.transitions[r.clone()] {
                if t.a == a {
                    if transitions.len() > start {
                        eps.push(start..transitions.len());
                    }
                    start = transitions.len();
                } else {
                    transitions.push(*t);
                }
            }
            if transitions.len() > start {
                eps.push(start..transitions.len());
            }
        }
        if self.episodes.is_empty() {
            transitions = self
                .transitions
                .iter()
                .filter(|t| t.a != a)
                .copied()
                .collect();
        }
        let mut d = Dataset::with_episodes(self.n_states, transitions, eps);
        d.minibatch = self.minibatch;
        d
    }

    /// The dataset as CSV `s,a,next,episode` (the episode id empty when it has none).
    pub fn to_csv(&self) -> String {
        let mut ep = vec![None; self.len()];
        for (k, r) in self.episodes.iter().enumerate() {
            for i in r.clone() {
                ep[i] = Some(k);
            }
        }
        let mut out = String::from("s,a,next,episode\n");
        for (t, e) in self.transitions.iter().zip(ep) {
            let e = e.map(|e| e.to_string()).unwrap_or_default();
            out.push_str(&format!("{},{},{},{e}\n", t.s, t.a, t.next));
        }
        out
    }
}

/// Reads a dataset CSV (header `s,a,next` or `s,a,next,episode`), every row checked against
/// the map. Errors name the file, line and field.
pub fn read_csv(env: &GridWorld, path: &std::path::Path) -> Result<Dataset> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse_csv(env, &text, &path.display().to_string())
}

/// Parses dataset CSV text (see [`read_csv`]); `origin` names it in errors. Rows with the same
/// episode id on consecutive lines form an episode; an empty id is no episode.
pub fn parse_csv(env: &GridWorld, text: &str, origin: &str) -> Result<Dataset> {
    let bad = |line: usize, field: &str, msg: String| {
        Error::Input(format!("{origin} line {line}: field {field}: {msg}"))
    };
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines
        .next()
        .ok_or_else(|| Error::Input(format!("{origin}: empty file; expected a header s,a,next")))?;
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    let with_ep = match cols.as_slice() {
        ["s", "a", "next"] => false,
        ["s", "a", "next", "episode"] => true,
        _ => {
            return Err(Error::Input(format!(
                "{origin} line 1: header {header:?}: expected s,a,next or s,a,next,episode"
            )));
        }
    };
    let mut transitions = Vec::new();
    let mut eps: Vec<Range<usize>> = Vec::new();
    let mut last_ep: Option<String> = None;
    for (i, line) in lines {
        let ln = i + 1;
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if f.len() != cols.len() {
            return Err(bad(
                ln,
                "-",
                format!("{} fields, the header has {}", f.len(), cols.len()),
            ));
        }
        let num = |k: usize, name: &str| {
            f[k].parse::<usize>()
                .map_err(|_| bad(ln, name, format!("{:?} is not a whole number >= 0", f[k])))
        };
        let (s, a, next) = (num(0, "s")?, num(1, "a")?, num(2, "next")?);
        for (v, name) in [(s, "s"), (next, "next")] {
            if v >= env.n_states() {
                return Err(bad(
                    ln,
                    name,
                    format!("state {v} is not on the map ({} cells)", env.n_states()),
                ));
            }
            if !env.is_free(v) {
                let (r, c) = env.coords(v);
                return Err(bad(
                    ln,
                    name,
                    format!("state {v} (row {r}, col {c}) is a wall"),
                ));
            }
        }
        if a >= N_ACTIONS {
            return Err(bad(
                ln,
                "a",
                format!("action {a} is not in 0..={}", N_ACTIONS - 1),
            ));
        }
        if !successors(env, s, a)
            .iter()
            .any(|&(t, p)| t == next && p > 0.0)
        {
            return Err(bad(
                ln,
                "next",
                format!(
                    "{next} cannot follow state {s} and action {a} ({}) under the map's dynamics",
                    crate::env::ACTION_NAMES[a]
                ),
            ));
        }
        let k = transitions.len();
        transitions.push(Transition { s, a, next });
        if with_ep {
            let id = f[3].to_string();
            match (&last_ep, eps.last_mut()) {
                (Some(prev), Some(r)) if !id.is_empty() && *prev == id && r.end == k => {
                    r.end = k + 1
                }
                _ if !id.is_empty() => eps.push(k..k + 1),
                _ => {}
            }
            last_ep = (!id.is_empty()).then_some(id);
        }
    }
    if transitions.is_empty() {
        return Err(Error::Input(format!(
            "{origin}: no transition after the header"
        )));
    }
    Ok(Dataset::with_episodes(env.n_states(), transitions, eps))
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
                assert_eq!(d.sole_next(s, a), Some(env.next_state(s, a)));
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
