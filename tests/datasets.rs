//! Datasets as data: the `[data]` kinds, their determinism, the counted table, the file kind's
//! located errors, the coverage measures on hand-made cases, and every family training on
//! a dataset where a whole room is unseen (the 100-transition random walk is the contract
//! test's partial dataset, `tests/contract.rs`).

mod common;

use urlab::coverage::{self, SuiteCoverage};
use urlab::data::{self, BaseKind, BatchKind, DataKind, DataParams, Dataset, Transition};
use urlab::env::{GridWorld, N_ACTIONS};
use urlab::profile::Profile;
use urlab::registry;
use urlab::score::{self, TaskTruth};
use urlab::tasks;

fn params(kind: DataKind) -> DataParams {
    DataParams {
        kind,
        ..DataParams::default()
    }
}

fn walk(size: usize) -> DataParams {
    DataParams {
        size,
        episode_len: 20,
        ..params(DataKind::RandomWalk)
    }
}

#[test]
fn the_default_section_is_the_full_dataset() {
    let env = GridWorld::four_room();
    let d = coverage::collect(&env, &DataParams::default(), 3, 0.99).unwrap();
    assert_eq!(d.transitions, Dataset::full_coverage(&env).transitions);
    assert!(d.episodes.is_empty() && d.minibatch.is_none());
    assert!(d.is_state_complete());
    let (s, sa) = coverage::coverage(&env, &d);
    assert_eq!((s, sa), (1.0, 1.0));
}

#[test]
fn random_walks_are_seeded_valid_episodes_of_the_requested_size() {
    let env = GridWorld::four_room();
    let p = walk(100);
    let a = p.collect(&env, 5, 0.99, None).unwrap();
    let b = p.collect(&env, 5, 0.99, None).unwrap();
    let c = p.collect(&env, 6, 0.99, None).unwrap();
    assert_eq!(a.transitions, b.transitions);
    assert_ne!(a.transitions, c.transitions);
    assert_eq!(a.len(), 100);
    assert_eq!(a.episodes.len(), 5);
    for r in &a.episodes {
        assert_eq!(r.len(), 20);
        for i in r.clone() {
            let t = a.transitions[i];
            assert_eq!(t.next, env.next_state(t.s, t.a));
            if i + 1 < r.end {
                assert_eq!(a.transitions[i + 1].s, t.next, "episodes chain");
            }
        }
    }
    // Counts: duplicates are kept and counted.
    let total: usize = (0..env.n_states())
        .flat_map(|s| (0..N_ACTIONS).map(move |a| (s, a)))
        .map(|(s, act)| a.n(s, act))
        .sum();
    assert_eq!(total, 100);
    assert!(!a.is_state_complete());
}

#[test]
fn counts_p_hat_and_sole_next_never_invent_a_successor() {
    let tr = |s, a, next| Transition { s, a, next };
    let d = Dataset::from_transitions(10, vec![tr(1, 0, 1), tr(1, 2, 3), tr(1, 2, 3), tr(1, 2, 4)]);
    assert_eq!(d.counts(1, 2), &[(3, 2), (4, 1)]);
    assert_eq!(d.n(1, 2), 3);
    assert_eq!(d.sole_next(1, 2), None, "two successors: not one");
    assert_eq!(d.sole_next(1, 0), Some(1));
    assert_eq!(d.sole_next(1, 1), None);
    assert!(!d.seen(1, 1) && !d.seen(3, 0));
    let p = d.p_hat(1, 2);
    assert!((p.iter().map(|x| x.1).sum::<f64>() - 1.0).abs() < 1e-15);
    assert_eq!(d.states, vec![1]);
    // Walks end at a state without seen actions (3 and 4 have none) instead of looping.
    let mut rng = urlab::rng::rng(0, "t");
    for w in d.random_walks(&mut rng, 50, 10) {
        assert!(w.len() <= 10);
        if w.len() < 10 {
            assert!(matches!(w.states.last(), Some(3 | 4)));
        }
    }
}

#[test]
fn drop_action_removes_every_transition_of_the_action() {
    let env = GridWorld::four_room();
    for base in [BaseKind::Full, BaseKind::RandomWalk] {
        let p = DataParams {
            base,
            action: 3,
            ..walk(300)
        };
        let p = DataParams {
            kind: DataKind::DropAction,
            ..p
        };
        let d = p.collect(&env, 1, 0.99, None).unwrap();
        assert!(d.transitions.iter().all(|t| t.a != 3));
        assert!(!d.is_empty());
        for r in &d.episodes {
            for i in r.start..r.end - 1 {
                assert_eq!(d.transitions[i + 1].s, d.transitions[i].next);
            }
        }
    }
}

#[test]
fn epsilon_zero_expert_takes_only_optimal_actions() {
    let env = GridWorld::four_room();
    let p = DataParams {
        kind: DataKind::Expert,
        epsilon: 0.0,
        goal: "goal_r1_c1".into(),
        size: 200,
        episode_len: 30,
        ..DataParams::default()
    };
    let d = coverage::collect(&env, &p, 0, 0.99).unwrap();
    let r = coverage::goal_reward(&env, "goal_r1_c1").unwrap();
    let sets = urlab::exact::optimal_actions(&urlab::exact::optimal_q(&env, &r, 0.99).unwrap());
    assert!(d.transitions.iter().all(|t| sets[t.s][t.a]));
    assert!(coverage::goal_reward(&env, "nowhere").is_err());
    assert!(
        coverage::goal_reward(&env, "0").is_err(),
        "cell 0 is a wall"
    );
}

#[test]
fn file_kind_round_trips_and_locates_errors() {
    let env = GridWorld::four_room();
    let d = walk(60).collect(&env, 2, 0.99, None).unwrap();
    let back = data::parse_csv(&env, &d.to_csv(), "d.csv").unwrap();
    assert_eq!(back.transitions, d.transitions);
    assert_eq!(back.episodes, d.episodes);
    let s = env.free_states()[0];
    let good = env.next_state(s, 4);
    let wrong = env
        .free_states()
        .iter()
        .copied()
        .find(|&t| t != good && t != s)
        .unwrap();
    let cases = [
        ("s,a\n".to_string(), "line 1"),
        (
            format!("s,a,next\n{s},4,{good}\n{s},x,{good}\n"),
            "line 3: field a",
        ),
        (format!("s,a,next\n{s},9,{good}\n"), "line 2: field a"),
        (format!("s,a,next\n999,0,{good}\n"), "line 2: field s"),
        (format!("s,a,next\n0,0,0\n"), "is a wall"),
        (
            format!("s,a,next\n{s},4,{good}\n{s},4,{wrong}\n"),
            "line 3: field next",
        ),
        ("s,a,next\n".to_string(), "no transition"),
    ];
    for (text, want) in cases {
        let e = data::parse_csv(&env, &text, "d.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("d.csv") && e.contains(want), "{text:?}: {e}");
    }
}

#[test]
fn profile_data_section_is_checked_and_left_out_of_the_default_fingerprint() {
    let quick = Profile::quick();
    let base = registry::profile_toml(&quick).unwrap();
    assert!(!base.contains("[data]"));
    let mut p = Profile::quick();
    p.set("data.kind=full").unwrap();
    assert_eq!(
        registry::profile_toml(&p).unwrap(),
        base,
        "explicit default = default"
    );
    p.set("data.kind=random-walk").unwrap();
    let t = registry::profile_toml(&p).unwrap();
    assert!(t.contains("[data]") && t.contains("random-walk"));
    let mut bad = Profile::quick();
    bad.set("data.batch_size=0").unwrap();
    bad.set("data.batch=minibatch").unwrap();
    let e = registry::check_profile(&bad).unwrap_err().to_string();
    assert!(e.contains("[data] batch_size"), "{e}");
    let mut bad = Profile::quick();
    bad.set("data.kind=sideways").unwrap();
    assert!(registry::check_profile(&bad).is_err());
}

#[test]
fn concentrability_on_hand_made_datasets() {
    let env = GridWorld::four_room();
    let gamma = 0.99;
    let full = Dataset::full_coverage(&env);
    let goal = tasks::goal_suite(&env);
    let c = SuiteCoverage::new(&env, &full, &goal, gamma).unwrap();
    assert_eq!(c.finite(), 1.0);
    // sum d = sum mu = 1, so max d/mu >= 1; mu is uniform, so C = |D| max d <= |D|.
    for &x in &c.concentrability {
        assert!((1.0..=full.len() as f64 + 1e-9).contains(&x), "{x}");
    }
    // The occupancy of a policy is a distribution over free pairs.
    let pi = coverage::optimal_set_policy(&env, &goal.tasks[0].reward, gamma).unwrap();
    let d = coverage::occupancy(&env, &pi, gamma).unwrap();
    let total: f64 = (0..env.n_states())
        .flat_map(|s| (0..N_ACTIONS).map(move |a| (s, a)))
        .map(|(s, a)| d[(s, a)])
        .sum();
    assert!((total - 1.0).abs() < 1e-9, "{total}");
    // Without "left" (3): a goal in the top-left corner needs left from the cells to its
    // right, so its C is infinite; a goal reached by no left move from anywhere is rare.
    let no_left = full.without_action(3);
    let r = coverage::goal_reward(&env, "goal_r1_c1").unwrap();
    let pi = coverage::optimal_set_policy(&env, &r, gamma).unwrap();
    assert_eq!(
        coverage::concentrability(&env, &no_left, &pi, gamma).unwrap(),
        f64::INFINITY
    );
    assert!(
        coverage::concentrability(&env, &full, &pi, gamma)
            .unwrap()
            .is_finite()
    );
    let (s, sa) = coverage::coverage(&env, &no_left);
    assert_eq!(s, 1.0);
    assert!((sa - 0.8).abs() < 1e-12);
}

#[test]
fn unseen_overestimation_is_reported_only_on_partial_data() {
    let env = GridWorld::four_room();
    let full = Dataset::full_coverage(&env);
    let q = faer::Mat::<f64>::zeros(env.n_states(), N_ACTIONS);
    assert_eq!(coverage::unseen_overestimation(&env, &full, &q, &q), None);
    let no_left = full.without_action(3);
    let mut q_hat = q.clone();
    let s = env.free_states()[3];
    q_hat[(s, 3)] = 2.5;
    q_hat[(s, 4)] = 9.0; // a seen pair: not counted
    assert_eq!(
        coverage::unseen_overestimation(&env, &no_left, &q_hat, &q),
        Some(2.5)
    );
}

/// A dataset where a whole room (every cell with row and column below 5) is never seen.
fn without_a_room(env: &GridWorld) -> Dataset {
    let full = Dataset::full_coverage(env);
    let keep: Vec<Transition> = full
        .transitions
        .iter()
        .filter(|t| {
            let (r, c) = env.coords(t.s);
            let (r2, c2) = env.coords(t.next);
            !(r < 5 && c < 5) && !(r2 < 5 && c2 < 5)
        })
        .copied()
        .collect();
    Dataset::from_transitions(env.n_states(), keep)
}

/// Every learner trains on `data` and each of its phases infers a valid policy on a few
/// tasks, except PSM, whose table is not implemented on such datasets (a located error).
fn every_family_trains_on(data: &Dataset, env: &GridWorld) {
    let profile = common::light_profile();
    let goal = tasks::goal_suite(env).subset(2);
    let rni = tasks::rni_suite(env, 1, tasks::RNI_SEED);
    let tasks: Vec<tasks::Task> = goal.tasks.into_iter().chain(rni.tasks).collect();
    let pairs = registry::valid_pairs();
    for l in registry::LEARNERS {
        let ctx = common::context(env, data, common::GAMMA, 11);
        let Some(rep) = common::train_on_partial(l, &profile, &ctx) else {
            continue;
        };
        for (_, i) in pairs.iter().filter(|(pl, _)| pl.name == l.name) {
            let prepared = match i.build(&profile).unwrap().prepare(rep.as_ref(), &ctx) {
                Ok(p) => p,
                Err(e) => panic!("{} + {}: prepare: {e}", l.name, i.name),
            };
            for task in &tasks {
                let inferred = match prepared.infer(task, &ctx) {
                    Ok(x) => x,
                    Err(urlab::Error::OutsideTaskClass(_)) => continue,
                    Err(e) => panic!("{} + {} on {}: {e}", l.name, i.name, task.name),
                };
                let truth = TaskTruth::new(env, task, common::GAMMA).unwrap();
                let s = score::score(env, &inferred.policy, task, &truth, common::GAMMA).unwrap();
                assert!((0.0..=1.0).contains(&s.accuracy), "{} + {}", l.name, i.name);
            }
        }
    }
}

#[test]
fn every_family_trains_where_a_room_is_never_seen() {
    let env = GridWorld::four_room();
    let data = without_a_room(&env);
    assert!(coverage::coverage(&env, &data).0 < 0.8);
    every_family_trains_on(&data, &env);
}

#[test]
fn the_minibatch_regime_reaches_the_families() {
    let env = GridWorld::four_room();
    let p = DataParams {
        batch: BatchKind::Minibatch,
        batch_size: 32,
        ..DataParams::default()
    };
    let mb = coverage::collect(&env, &p, 0, 0.99).unwrap();
    assert_eq!(mb.minibatch, Some(32));
    let full = Dataset::full_coverage(&env);
    let profile = Profile::quick();
    let native = registry::inference("native").unwrap();
    let task = &tasks::goal_suite(&env).tasks[5];
    let run = |data: &Dataset| {
        let ctx = common::context(&env, data, common::GAMMA, 3);
        let rep = common::train("dqn", &profile, &ctx);
        let prepared = native
            .build(&profile)
            .unwrap()
            .prepare(rep.as_ref(), &ctx)
            .unwrap();
        prepared.infer(task, &ctx).unwrap().policy
    };
    assert_ne!(run(&mb), run(&full), "the regime changes what DQN computes");
    let mut rng = urlab::rng::rng(1, "b");
    assert_eq!(mb.batch_indices(&mut rng, 10_000).len(), 32);
    assert_eq!(full.batch_indices(&mut rng, 10_000).len(), full.len());
}
