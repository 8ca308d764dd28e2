//! The optimal-action tolerance follows the certified error of `Q*` (exact.rs, "Optimal
//! actions"), and the new command-line surface of the dynamics and maps:
//!
//! * on the committed goal and RNI suites the sets equal the fixed-magnitude rule at gamma
//!   0.9, 0.99 and 0.999 (the default results do not move);
//! * at gamma 0.9999999 the oracle no longer marks (nearly) every action optimal: the count
//!   stays that of gamma 0.99 within a few, where the magnitude rule marks almost all;
//! * at gamma 1e-300 the gaps are below what f64 resolves: a parameter error naming gamma,
//!   exit 2 from `urlab oracle`;
//! * `urlab map`, `measure --slip`, `oracle --slip` and `--map four-room:N`.

mod common;
use common::urlab;
use std::path::Path;
use urlab::env::{GridWorld, N_ACTIONS};
use urlab::error::Error;
use urlab::{exact, tasks};

fn suites() -> Vec<tasks::Task> {
    let goal = tasks::read_csv(Path::new("tasks/goal.csv"), 121).unwrap();
    let rni = tasks::read_csv(Path::new("tasks/rni.csv"), 121).unwrap();
    goal.tasks.into_iter().chain(rni.tasks).collect()
}

fn count(sets: &[[bool; N_ACTIONS]], env: &GridWorld) -> usize {
    env.free_states()
        .iter()
        .map(|&s| sets[s].iter().filter(|&&b| b).count())
        .sum()
}

#[test]
fn certified_sets_equal_the_magnitude_rule_at_ordinary_discounts() {
    let env = GridWorld::four_room();
    for gamma in [0.9, 0.99, 0.999] {
        for t in suites() {
            let (q, sets) = exact::optimal_q_and_actions(&env, &t.reward, gamma).unwrap();
            assert_eq!(sets, exact::optimal_actions(&q), "{} at gamma {gamma}", t.name);
            assert!(q == exact::optimal_q(&env, &t.reward, gamma).unwrap());
        }
    }
}

#[test]
fn extreme_gamma_resolves_the_gaps_or_refuses() {
    let env = GridWorld::four_room();
    let goal = tasks::read_csv(Path::new("tasks/goal.csv"), 121).unwrap();
    let (mut base, mut near_one, mut magnitude) = (0, 0, 0);
    for t in &goal.tasks {
        base += count(&exact::optimal_q_and_actions(&env, &t.reward, 0.99).unwrap().1, &env);
        let (q, sets) = exact::optimal_q_and_actions(&env, &t.reward, 0.9999999).unwrap();
        near_one += count(&sets, &env);
        magnitude += count(&exact::optimal_actions(&q), &env);
    }
    let all = goal.tasks.len() * env.free_states().len() * N_ACTIONS;
    // The magnitude rule marks nearly every action optimal near gamma = 1 ...
    assert!(magnitude as f64 > 0.9 * all as f64, "{magnitude} of {all}");
    // ... the certified one keeps the real gaps (ties between equally short paths only grow
    // in number as the discount stops separating path lengths far from the goal).
    assert!(near_one < all / 2, "{near_one} of {all}");
    assert!(near_one >= base && near_one <= base + base / 50, "{near_one} vs {base} at 0.99");
    let e = exact::optimal_q_and_actions(&env, &goal.tasks[3].reward, 1e-300).unwrap_err();
    assert!(matches!(e, Error::Param { .. }), "{e}");
    assert!(e.to_string().contains("gamma 1e-300") && e.to_string().contains("resolve"), "{e}");
    // At gamma 1e-10 the gaps one step further (1e-10 x a reward difference) hide below the
    // rounding of Q ~ 1 on some RNI tasks: those refuse, the others resolve.
    let all_tasks = suites();
    let refused = all_tasks
        .iter()
        .filter(|t| exact::optimal_q_and_actions(&env, &t.reward, 1e-10).is_err())
        .count();
    assert!(refused > 0 && refused < all_tasks.len(), "{refused}");
}

#[test]
fn oracle_refuses_unresolvable_gamma_with_exit_2() {
    let out = common::tmp("exact_tol", "o.csv");
    let o = urlab()
        .args(["oracle", "--tasks", "tasks/goal.csv", "--gamma", "1e-300", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("gamma 1e-300"), "{err}");
    assert!(!out.exists());
}

#[test]
fn map_slip_and_big_map_flags() {
    let map = common::tmp("exact_tol", "fr21.txt");
    let st = urlab()
        .args(["map", "--map", "four-room:21", "--out"])
        .arg(&map)
        .status()
        .unwrap();
    assert!(st.success());
    let env = GridWorld::from_map_file(&map).unwrap();
    assert_eq!(env.free_mask(), GridWorld::from_spec("four-room:21").unwrap().free_mask());
    let o = urlab()
        .args(["map", "--map", "four-room:20", "--out"])
        .arg(common::tmp("exact_tol", "bad.txt"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--map \"four-room:20\""));
    // measure under a slip, on a map spec: rows still sum to 1/(1-gamma) and differ from the
    // deterministic measure.
    let read = |slip: &str| {
        let out = common::tmp("exact_tol", &format!("m_{slip}.csv"));
        let st = urlab()
            .args(["measure", "--map", "four-room:11", "--gamma", "0.9", "--slip", slip, "--out"])
            .arg(&out)
            .status()
            .unwrap();
        assert!(st.success());
        let text = std::fs::read_to_string(&out).unwrap();
        let row: Vec<f64> = text.lines().nth(1 + 12 * 5 + 4).unwrap().split(',')
            .map(|f| f.parse().unwrap()).collect();
        row
    };
    let (det, slip) = (read("none"), read("sps1999"));
    for row in [&det, &slip] {
        let sum: f64 = row[2..].iter().sum();
        assert!((sum - 10.0).abs() < 1e-9, "{sum}");
    }
    assert!(det != slip);
    let o = urlab()
        .args(["oracle", "--tasks", "tasks/goal.csv", "--slip", "2", "--out"])
        .arg(common::tmp("exact_tol", "o2.csv"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--slip"));
}
