//! Fixtures shared by the integration tests (`mod common;` in each test file): the four-room
//! env with its full-coverage dataset and the quick profile, the one place a [`Context`] is
//! built, the CLI binary, scratch paths and small matrix helpers.
//!
//! Each test file compiles this module on its own, so a helper one file does not use is not
//! dead code.
#![allow(dead_code)]

use faer::Mat;
use rand::RngExt;
use rand::rngs::StdRng;
use std::path::PathBuf;
use std::process::Command;
use urlab::contract::{Caps, Context, Representation};
use urlab::data::Dataset;
use urlab::env::{GridWorld, N_ACTIONS};
use urlab::policy::Policy;
use urlab::profile::Profile;
use urlab::registry::{self, LearnerEntry};

/// The lab's default discount (the README's Conventions).
pub const GAMMA: f64 = 0.99;

/// The only construction of a [`Context`] in the test suite: every fixture and test goes
/// through here, so a change to `Context`'s fields is one edit.
pub fn context<'a>(env: &'a GridWorld, data: &'a Dataset, gamma: f64, seed: u64) -> Context<'a> {
    Context {
        env,
        data,
        gamma,
        seed,
    }
}

/// An env, its full-coverage dataset and a profile (the quick one unless replaced).
pub struct Fixture {
    pub env: GridWorld,
    pub data: Dataset,
    pub profile: Profile,
}

impl Fixture {
    /// The four-room map, full coverage, the quick profile.
    pub fn four_room() -> Self {
        Self::on(GridWorld::four_room())
    }
    /// Any map, full coverage, the quick profile.
    pub fn on(env: GridWorld) -> Self {
        let data = Dataset::full_coverage(&env);
        Fixture {
            env,
            data,
            profile: Profile::quick(),
        }
    }
    /// The same env and dataset with another profile.
    pub fn with_profile(self, profile: Profile) -> Self {
        Fixture { profile, ..self }
    }
    /// A context at the lab's gamma (0.99).
    pub fn ctx(&self, seed: u64) -> Context<'_> {
        self.ctx_at(GAMMA, seed)
    }
    /// A context at another gamma.
    pub fn ctx_at(&self, gamma: f64, seed: u64) -> Context<'_> {
        context(&self.env, &self.data, gamma, seed)
    }
}

/// A small two-room map (16 free cells, one wide door; 5 x 8 cells) for the tests whose
/// training cost grows with the number of cells and whose property holds on any map.
pub fn two_room() -> GridWorld {
    GridWorld::from_map_str(
        "########\n\
         #   #  #\n\
         #      #\n\
         #   #  #\n\
         ########",
    )
    .unwrap()
}

/// The four-room env and its full-coverage dataset.
pub fn setup() -> (GridWorld, Dataset) {
    let env = GridWorld::four_room();
    let data = Dataset::full_coverage(&env);
    (env, data)
}

/// The one "build from the registry, train, check the capabilities" of the test suite: builds
/// `learner` from its profile section, trains it on `ctx` and checks that the capabilities it
/// exposes are the ones it declares and that its state features, if any, are finite with one
/// row per state. Training errors are returned (a family may refuse a dataset).
pub fn try_train(
    learner: &LearnerEntry,
    profile: &Profile,
    ctx: &Context,
) -> urlab::Result<Box<dyn Representation>> {
    let rep = learner.build(profile)?.train(ctx)?;
    assert_eq!(
        Caps::of(rep.as_ref()),
        learner.caps,
        "{}: declared caps differ from exposed caps",
        learner.name
    );
    if let Some(f) = rep.features() {
        let phi = f.phi();
        assert_eq!(
            phi.nrows(),
            ctx.env.n_states(),
            "{}: feature rows",
            learner.name
        );
        assert!(phi.ncols() >= 1, "{}: no feature columns", learner.name);
        assert!(
            phi.col_iter().all(|c| c.iter().all(|x| x.is_finite())),
            "{}: non-finite features",
            learner.name
        );
    }
    Ok(rep)
}

/// [`try_train`] of the registered learner `name`, which must train.
pub fn train(name: &str, profile: &Profile, ctx: &Context) -> Box<dyn Representation> {
    let learner = registry::learner(name).unwrap_or_else(|| panic!("{name} is not registered"));
    try_train(learner, profile, ctx).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// [`try_train`] on a dataset that is not state-complete: every learner trains except PSM,
/// whose table is not implemented there (a "not implemented" error, then `None`).
pub fn train_on_partial(
    learner: &LearnerEntry,
    profile: &Profile,
    ctx: &Context,
) -> Option<Box<dyn Representation>> {
    match try_train(learner, profile, ctx) {
        Ok(rep) => Some(rep),
        Err(e) if learner.name == "psm" => {
            assert!(e.to_string().contains("not implemented"), "{e}");
            None
        }
        Err(e) => panic!("{} on a partial dataset: {e}", learner.name),
    }
}

/// The `urlab` binary built for the integration tests.
pub fn urlab() -> Command {
    Command::new(env!("CARGO_BIN_EXE_urlab"))
}

/// A path in this process's scratch directory `urlab-<prefix>-<pid>` (created).
pub fn tmp(prefix: &str, name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("urlab-{prefix}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// The `n x n` identity (one-hot features over all cells).
pub fn identity(n: usize) -> Mat<f64> {
    Mat::from_fn(n, n, |i, j| if i == j { 1.0 } else { 0.0 })
}

/// A fixed, seed-dependent `n x m` matrix with entries in [-0.5, 0.5) (gradient checks).
pub fn pseudo(n: usize, m: usize, seed: u64) -> Mat<f64> {
    Mat::from_fn(n, m, |i, j| {
        let x = ((i * 31 + j * 17 + seed as usize * 7) % 97) as f64 / 97.0;
        x - 0.5
    })
}

/// Column-major flattening of a matrix.
pub fn flat(m: &Mat<f64>) -> Vec<f64> {
    (0..m.ncols())
        .flat_map(|j| (0..m.nrows()).map(move |i| m[(i, j)]))
        .collect()
}

/// The inverse of [`flat`].
pub fn unflat(v: &[f64], n: usize, m: usize) -> Mat<f64> {
    Mat::from_fn(n, m, |i, j| v[i + j * n])
}

/// An `n x m` matrix with entries uniform in [-1, 1).
pub fn rand_mat(rng: &mut StdRng, n: usize, m: usize) -> Mat<f64> {
    Mat::from_fn(n, m, |_, _| rng.random_range(-1.0..1.0))
}

/// A random policy over every state: deterministic (one uniformly drawn action per state) or
/// stochastic (every action has probability at least about `1e-3 / 5`).
pub fn random_policy(env: &GridWorld, rng: &mut StdRng, deterministic: bool) -> Policy {
    if deterministic {
        let actions: Vec<usize> = (0..env.n_states())
            .map(|_| rng.random_range(0..N_ACTIONS))
            .collect();
        return urlab::policy::from_actions(&actions);
    }
    let mut pi = Policy::zeros(env.n_states(), N_ACTIONS);
    for s in 0..env.n_states() {
        let w: Vec<f64> = (0..N_ACTIONS).map(|_| rng.random::<f64>() + 1e-3).collect();
        let z: f64 = w.iter().sum();
        for a in 0..N_ACTIONS {
            pi[(s, a)] = w[a] / z;
        }
    }
    pi
}

/// The quick profile with fewer steps: the partial-data tests check that training runs and
/// gives valid policies, not how well.
pub fn light_profile() -> Profile {
    let mut p = Profile::quick();
    for s in [
        "fb.steps=40",
        "one-step-fb.steps=40",
        "sf.steps=40",
        "hilp.steps=150",
        "acro.steps=100",
        "csf.steps=100",
        "dqn.q.steps=150",
        "wm.q.steps=150",
        "gcrl.q.steps=300",
        "rl.q.steps=150",
        "diayn.rounds=3",
    ] {
        p.set(s).unwrap();
    }
    p
}

/// The predicted measure of a latent family's own greedy policy against the exact one, on the
/// goal tasks at cells `0`, `nf / 3` and `2 nf / 3` of `ctx`'s map: `(task index, relative
/// error, predicted measure)` per task.
pub fn own_policy_measure_errors(
    family: &dyn urlab::contract::LatentPolicies,
    ctx: &Context,
    gamma: f64,
) -> Vec<(usize, f64, Mat<f64>)> {
    let env = ctx.env;
    let nf = env.free_states().len();
    let suite = urlab::tasks::goal_suite(env);
    [0, nf / 3, 2 * nf / 3]
        .into_iter()
        .map(|k| {
            let t = &suite.tasks[k];
            let z = family.infer_z(t, ctx).unwrap();
            let pi = family.policy(&z, t);
            let m = family.predicted_measure(&z);
            let me = urlab::exact::successor_measure(env, &pi, gamma).unwrap();
            (k, urlab::exact::measure_error(env, &m, &me), m)
        })
        .collect()
}
