//! One contract test run against every valid (learner, inference) pair in the registry (faer
//! `test_all_solvers` style): policies are distributions, accuracy lies in [0, 1] and the
//! normalised return at most 1, declared capabilities equal exposed ones, a fixed seed gives
//! the same result, and the exact representation reaches the oracle.

use urlab::data::Dataset;
use urlab::env::{GridWorld, N_ACTIONS};
use urlab::learn::{Caps, Context};
use urlab::profile::Profile;
use urlab::registry;
use urlab::score::{self, TaskTruth};
use urlab::tasks;

fn sample_tasks(env: &GridWorld) -> Vec<tasks::Task> {
    let goal = tasks::goal_suite(env).subset(2);
    let rni = tasks::rni_suite(env, 2, tasks::RNI_SEED);
    goal.tasks.into_iter().chain(rni.tasks).collect()
}

/// (accuracy, normalised return) per task, or None for tasks outside the family's class.
fn run_pair(
    learner: &registry::LearnerEntry,
    inference: &registry::InferenceEntry,
    seed: u64,
) -> Vec<Option<(f64, f64)>> {
    let env = GridWorld::four_room();
    let data = Dataset::full_coverage(&env);
    let profile = Profile::quick();
    let ctx = Context {
        env: &env,
        data: &data,
        gamma: 0.99,
        profile: &profile,
        seed,
    };
    let rep = (learner.build)(&profile).unwrap().train(&ctx).unwrap();
    assert_eq!(
        Caps::of(rep.as_ref()),
        learner.caps,
        "{}: declared caps differ from exposed caps",
        learner.name
    );
    let prepared = (inference.build)(&profile)
        .unwrap()
        .prepare(rep.as_ref(), &ctx)
        .unwrap();
    sample_tasks(&env)
        .iter()
        .map(|task| {
            let inferred = match prepared.infer(task, &ctx) {
                Ok(i) => i,
                Err(urlab::Error::Unsupported(_)) => return None,
                Err(e) => panic!(
                    "{} + {} on {}: {e}",
                    learner.name, inference.name, task.name
                ),
            };
            let pi = &inferred.policy;
            assert_eq!((pi.nrows(), pi.ncols()), (env.n_states(), N_ACTIONS));
            for &s in env.free_states() {
                let sum: f64 = (0..N_ACTIONS).map(|a| pi[(s, a)]).sum();
                assert!(
                    (sum - 1.0).abs() < 1e-9,
                    "{} + {}: row {s} sums to {sum}",
                    learner.name,
                    inference.name
                );
                assert!((0..N_ACTIONS).all(|a| pi[(s, a)] >= 0.0));
            }
            if let Some(m) = &inferred.predicted_measure {
                assert_eq!(
                    (m.nrows(), m.ncols()),
                    (env.n_states() * N_ACTIONS, env.n_states())
                );
            }
            let truth = TaskTruth::new(&env, task, 0.99).unwrap();
            let s = score::score(&env, pi, task, &truth, 0.99).unwrap();
            assert!(
                (0.0..=1.0).contains(&s.accuracy),
                "{}: accuracy {}",
                learner.name,
                s.accuracy
            );
            assert!(
                s.normalised_return <= 1.0 + 1e-9,
                "{}: return {}",
                learner.name,
                s.normalised_return
            );
            Some((s.accuracy, s.normalised_return))
        })
        .collect()
}

#[test]
fn every_valid_pair_honours_the_contract_and_is_deterministic() {
    let pairs = registry::valid_pairs();
    assert!(!pairs.is_empty());
    for (l, i) in pairs {
        let first = run_pair(l, i, 7);
        assert!(
            first.iter().any(Option::is_some),
            "{} + {} supports none of the sample tasks",
            l.name,
            i.name
        );
        let again = run_pair(l, i, 7);
        assert_eq!(
            first, again,
            "{} + {}: same seed, different result",
            l.name, i.name
        );
    }
}

#[test]
fn the_exact_representation_reaches_the_oracle() {
    let oracle = registry::learner("oracle").unwrap();
    let native = registry::inference("native").unwrap();
    for score in run_pair(oracle, native, 0) {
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
