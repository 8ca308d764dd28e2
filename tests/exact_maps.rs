//! Larger maps and the dynamics in the lab's plumbing:
//!
//! * `four-room:21` and `four-room:39` build; the exact core runs on `four-room:39` (1521
//!   cells, within the 1600-cell limit): rows of `M^pi` sum to `1/(1-gamma)`, deterministic
//!   and under a slip, and `Q*` of a goal task certifies;
//! * the goal suite has one task per free cell; a big map's subsample is seeded, distinct and
//!   stable, while the built-in four-room keeps the evenly spaced subset; the RNI suite runs
//!   on any map with 20% of the free cells each way;
//! * the default profile resolves without an `[env]` section (its fingerprint is unchanged),
//!   a slip puts one in it and in the map fingerprint; a bad slip names the key.

use urlab::env::{GridWorld, N_ACTIONS, Slip};
use urlab::lab::provenance;
use urlab::profile::Profile;
use urlab::{exact, policy, registry, tasks};

#[test]
fn big_four_rooms_build_and_the_exact_core_runs_on_39() {
    let m21 = GridWorld::from_spec("four-room:21").unwrap();
    assert_eq!(m21.free_states().len(), 4 * 9 * 9 + 4);
    let big = GridWorld::from_spec("four-room:39").unwrap();
    assert!(big.n_states() <= urlab::env::MAX_STATES);
    let gamma = 0.99;
    for env in [big.clone(), big.clone().with_slip(Slip::Aima).unwrap()] {
        let pi = policy::uniform(&env);
        let m = exact::successor_measure(&env, &pi, gamma).unwrap();
        let h = 1.0 / (1.0 - gamma);
        for &s in env.free_states().iter().step_by(13) {
            for a in 0..N_ACTIONS {
                let row = s * N_ACTIONS + a;
                let sum: f64 = (0..env.n_states()).map(|j| m[(row, j)]).sum();
                assert!((sum - h).abs() < 1e-10 * h, "row {row} sums to {sum}");
            }
        }
        let goal = &tasks::goal_suite(&env).tasks[500];
        let q = exact::optimal_q(&env, &goal.reward, gamma).unwrap();
        // V^pi of the greedy policy equals max Q* (Q* certified and attained).
        let v = exact::v_pi(&env, &policy::greedy(&q), gamma, &goal.reward).unwrap();
        for &s in env.free_states().iter().step_by(17) {
            let best = (0..N_ACTIONS).map(|a| q[(s, a)]).fold(f64::NEG_INFINITY, f64::max);
            assert!((v[s] - best).abs() < 1e-9 * (1.0 + best.abs()));
        }
    }
}

#[test]
fn goal_and_rni_suites_on_big_maps() {
    let big = GridWorld::from_spec("four-room:39").unwrap();
    let goal = tasks::goal_suite(&big);
    assert_eq!(goal.tasks.len(), big.free_states().len());
    let a = tasks::goal_subset_for(&big, &goal, 50);
    let b = tasks::goal_subset_for(&big, &goal, 50);
    assert_eq!(a, b);
    assert_eq!(a.tasks.len(), 50);
    let mut names: Vec<&str> = a.tasks.iter().map(|t| t.name.as_str()).collect();
    names.dedup();
    assert_eq!(names.len(), 50);
    // Not the evenly spaced subset (a seeded sample), and spread over all four rooms.
    assert_ne!(a, goal.subset(50));
    let m = 19;
    let mut rooms = [0usize; 4];
    for t in &a.tasks {
        let (r, c) = big.coords(t.goal.unwrap());
        rooms[usize::from(r > m) * 2 + usize::from(c > m)] += 1;
    }
    assert!(rooms.iter().all(|&n| n > 0), "{rooms:?}");
    // The built-in four-room (and four-room:11, the same map) keep the evenly spaced subset.
    for env in [GridWorld::four_room(), GridWorld::from_spec("four-room:11").unwrap()] {
        let g = tasks::goal_suite(&env);
        assert_eq!(tasks::goal_subset_for(&env, &g, 8), g.subset(8));
    }
    let rni = tasks::rni_suite(&big, 3, tasks::RNI_SEED);
    let k = (tasks::RNI_FRACTION * big.free_states().len() as f64).round() as usize;
    for t in &rni.tasks {
        assert_eq!(t.reward.iter().filter(|&&x| x == 1.0).count(), k);
        assert_eq!(t.reward.iter().filter(|&&x| x == -1.0).count(), k);
        assert!(big.free_states().iter().any(|&s| t.reward[s] == 0.0));
    }
}

#[test]
fn default_profile_resolves_without_env_and_slip_enters_the_provenance() {
    for name in Profile::NAMES {
        let toml = registry::profile_toml(&Profile::by_name(name).unwrap()).unwrap();
        assert!(!toml.contains("[env]"), "{name}: {toml}");
    }
    let mut p = Profile::quick();
    p.set("env.slip=sps1999").unwrap();
    let toml = registry::profile_toml(&p).unwrap();
    assert!(toml.contains("[env]") && toml.contains("slip = \"sps1999\""), "{toml}");
    let mut none = Profile::quick();
    none.set("env.slip=none").unwrap();
    assert_eq!(
        registry::profile_toml(&none).unwrap(),
        registry::profile_toml(&Profile::quick()).unwrap()
    );
    let mut bad = Profile::quick();
    bad.set("env.slip=slippery").unwrap();
    let e = registry::check_profile(&bad).unwrap_err().to_string();
    assert!(e.contains("slip") && e.contains("slippery"), "{e}");
    let mut bad = Profile::quick();
    bad.set("env.slip=1.5").unwrap();
    assert!(registry::check_profile(&bad).is_err());
    let env = GridWorld::four_room();
    let plain = provenance::map_fingerprint(&env);
    assert_eq!(
        plain,
        provenance::map_fingerprint(&env.clone().with_slip(Slip::None).unwrap())
    );
    assert_ne!(
        plain,
        provenance::map_fingerprint(&env.with_slip(Slip::FrozenLake).unwrap())
    );
}
