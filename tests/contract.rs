//! One contract test run against every valid (learner, inference) pair in the registry (faer
//! `test_all_solvers` style): declared capabilities equal exposed ones, policies are
//! distributions, accuracy lies in [0, 1] and the normalised return is at most 1, predicted
//! measures have the right shape, a fixed seed gives the same result, and the exact
//! representation reaches the oracle. Each learner trains once per seed and is then run with
//! every inference phase its capabilities allow.

mod common;

use urlab::contract::{Context, Representation};
use urlab::data::{DataKind, DataParams, Dataset};
use urlab::env::{GridWorld, N_ACTIONS};
use urlab::profile::Profile;
use urlab::registry::{self, InferenceEntry, LearnerEntry};
use urlab::score::{self, TaskTruth};
use urlab::tasks;

/// The quick profile with every training shortened: the contract (capabilities, distributions,
/// shapes, bounds, determinism) holds at any length of training, so short runs test it.
fn contract_profile() -> Profile {
    let mut p = Profile::quick();
    for set in [
        "fb.steps=60",
        "one-step-fb.steps=60",
        "sf.steps=50",
        "dqn.q.steps=150",
        "wm.q.steps=150",
        "gcrl.q.steps=300",
        "rl.q.steps=150",
        "hilp.steps=200",
        "acro.steps=150",
        "csf.steps=150",
        "diayn.rounds=4",
        "psm.codes=64",
    ] {
        p.set(set).unwrap();
    }
    p
}

struct Fixture {
    env: GridWorld,
    data: Dataset,
    profile: Profile,
    tasks: Vec<tasks::Task>,
    truths: Vec<TaskTruth>,
}

impl Fixture {
    fn new() -> Self {
        let env = GridWorld::four_room();
        let data = Dataset::full_coverage(&env);
        Self::with_data(env, data, contract_profile())
    }
    /// A 100-transition random-walk dataset (seed 4) and the light profile.
    fn partial() -> Self {
        let env = GridWorld::four_room();
        let p = DataParams {
            kind: DataKind::RandomWalk,
            size: 100,
            episode_len: 25,
            ..DataParams::default()
        };
        let data = p.collect(&env, 4, common::GAMMA, None).unwrap();
        Self::with_data(env, data, common::light_profile())
    }
    fn with_data(env: GridWorld, data: Dataset, profile: Profile) -> Self {
        let goal = tasks::goal_suite(&env).subset(2);
        let rni = tasks::rni_suite(&env, 2, tasks::RNI_SEED);
        let tasks: Vec<tasks::Task> = goal.tasks.into_iter().chain(rni.tasks).collect();
        let truths = tasks
            .iter()
            .map(|t| TaskTruth::new(&env, t, 0.99).unwrap())
            .collect();
        Fixture {
            env,
            data,
            profile,
            tasks,
            truths,
        }
    }
    fn ctx(&self, seed: u64) -> Context<'_> {
        common::context(&self.env, &self.data, common::GAMMA, seed)
    }
    fn train(&self, learner: &LearnerEntry, seed: u64) -> Box<dyn Representation> {
        let rep = common::try_train(learner, &self.profile, &self.ctx(seed))
            .unwrap_or_else(|e| panic!("{}: {e}", learner.name));
        // A latent family's policies: one latent of its dimension per task, distributions.
        if let Some(l) = rep.latent() {
            let ctx = self.ctx(seed);
            for t in &self.tasks {
                let z = match l.infer_z(t, &ctx) {
                    Ok(z) => z,
                    Err(urlab::Error::Unsupported(_)) => continue,
                    Err(e) => panic!("{} on {}: {e}", learner.name, t.name),
                };
                assert_eq!(z.len(), l.dim(), "{}: latent dimension", learner.name);
                urlab::policy::validate(&self.env, &l.policy(&z, t), learner.name).unwrap();
            }
        }
        rep
    }
    /// (accuracy, normalised return) per task, or None for tasks outside the family's class.
    fn scores(
        &self,
        rep: &dyn Representation,
        l: &LearnerEntry,
        i: &InferenceEntry,
        seed: u64,
    ) -> Vec<Option<(f64, f64)>> {
        let ctx = self.ctx(seed);
        let prepared = i.build(&self.profile).unwrap().prepare(rep, &ctx).unwrap();
        let env = &self.env;
        self.tasks
            .iter()
            .zip(&self.truths)
            .map(|(task, truth)| {
                let inferred = match prepared.infer(task, &ctx) {
                    Ok(x) => x,
                    Err(urlab::Error::OutsideTaskClass(_)) => return None,
                    Err(e) => panic!("{} + {} on {}: {e}", l.name, i.name, task.name),
                };
                let pi = &inferred.policy;
                assert_eq!((pi.nrows(), pi.ncols()), (env.n_states(), N_ACTIONS));
                for &s in env.free_states() {
                    let sum: f64 = (0..N_ACTIONS).map(|a| pi[(s, a)]).sum();
                    assert!(
                        (sum - 1.0).abs() < 1e-9,
                        "{} + {}: row {s} sums to {sum}",
                        l.name,
                        i.name
                    );
                    assert!((0..N_ACTIONS).all(|a| pi[(s, a)] >= 0.0));
                }
                if let Some(m) = &inferred.predicted_measure {
                    assert_eq!(
                        (m.nrows(), m.ncols()),
                        (env.n_states() * N_ACTIONS, env.n_states())
                    );
                    assert!(
                        m.col_iter().all(|c| c.iter().all(|x| x.is_finite())),
                        "{}: non-finite measure",
                        l.name
                    );
                }
                let s = score::score(env, pi, task, truth, 0.99).unwrap();
                assert!(
                    (0.0..=1.0).contains(&s.accuracy),
                    "{}: accuracy {}",
                    l.name,
                    s.accuracy
                );
                assert!(
                    s.normalised_return <= 1.0 + 1e-9,
                    "{}: return {}",
                    l.name,
                    s.normalised_return
                );
                Some((s.accuracy, s.normalised_return))
            })
            .collect()
    }
}

/// Every inference phase of `learner`: trained twice on one seed, each phase honours the
/// contract and gives the same result on both trainings.
fn honours_the_contract_and_is_deterministic(learner: &str) {
    let fx = Fixture::new();
    let learner = registry::learner(learner).expect("a registered learner");
    let phases: Vec<&InferenceEntry> = registry::valid_pairs()
        .iter()
        .filter(|(l, _)| l.name == learner.name)
        .map(|(_, i)| *i)
        .collect();
    assert!(
        !phases.is_empty(),
        "{} supports no inference phase",
        learner.name
    );
    let first = fx.train(learner, 7);
    let again = fx.train(learner, 7);
    for inference in phases {
        let a = fx.scores(first.as_ref(), learner, inference, 7);
        assert!(
            a.iter().any(Option::is_some),
            "{} + {} supports none of the sample tasks",
            learner.name,
            inference.name
        );
        let b = fx.scores(again.as_ref(), learner, inference, 7);
        assert_eq!(
            a, b,
            "{} + {}: same seed, different result",
            learner.name, inference.name
        );
    }
}

/// One test per registered learner (they run in parallel), and a test that every registered
/// learner has one.
macro_rules! contract_tests {
    ($($test:ident => $learner:literal),* $(,)?) => {
        $(
            #[test]
            fn $test() {
                honours_the_contract_and_is_deterministic($learner);
            }
        )*
        #[test]
        fn every_registered_learner_has_a_contract_test() {
            let listed = [$($learner),*];
            for l in registry::LEARNERS {
                assert!(listed.contains(&l.name), "no contract test for learner {}", l.name);
            }
        }
    };
}

contract_tests! {
    contract_oracle => "oracle",
    contract_one_step_exact => "one-step-exact",
    contract_fb => "fb",
    contract_one_step_fb => "one-step-fb",
    contract_psm => "psm",
    contract_psm_exact => "psm-exact",
    contract_pvf => "pvf",
    contract_dqn => "dqn",
    contract_wm => "wm",
    contract_gcrl => "gcrl",
    contract_diayn => "diayn",
    contract_hilp => "hilp",
    contract_acro => "acro",
    contract_csf => "csf",
    contract_cfb => "cfb",
}

#[test]
fn every_valid_pair_honours_the_contract_on_a_partial_dataset() {
    let fx = Fixture::partial();
    assert!(!fx.data.is_state_complete());
    let pairs = registry::valid_pairs();
    for learner in registry::LEARNERS {
        let Some(rep) = common::train_on_partial(learner, &fx.profile, &fx.ctx(3)) else {
            continue;
        };
        for (_, inference) in pairs.iter().filter(|(l, _)| l.name == learner.name) {
            let a = fx.scores(rep.as_ref(), learner, inference, 3);
            assert!(
                a.iter().any(Option::is_some),
                "{} + {} supports none of the sample tasks",
                learner.name,
                inference.name
            );
        }
    }
}

#[test]
fn the_exact_representation_reaches_the_oracle() {
    let fx = Fixture::new();
    let oracle = registry::learner("oracle").unwrap();
    let native = registry::inference("native").unwrap();
    let rep = fx.train(oracle, 0);
    for score in fx.scores(rep.as_ref(), oracle, native, 0) {
        let (acc, ret) = score.unwrap();
        assert_eq!(acc, 1.0);
        assert!((ret - 1.0).abs() < 1e-9);
    }
}

#[test]
fn every_table_row_names_registered_entries_or_is_reported_not_implemented() {
    // Rows whose entries exist must be capability-compatible (otherwise the table is wrong).
    for t in [3u8, 4] {
        for row in urlab::lab::tables::table(t).unwrap() {
            if let (Some(l), Some(i)) = (
                registry::learner(row.learner),
                registry::inference(row.inference),
            ) {
                assert!(
                    l.caps.covers(i.requires),
                    "table {t} row {}: {} lacks {:?}",
                    row.label,
                    l.name,
                    i.requires.names()
                );
            }
        }
    }
}
