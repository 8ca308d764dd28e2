//! Equivalence tests of the exact core (linfa `hamerly_lloyd_equivalence` style): the occupancy
//! LP optimum equals value iteration on every committed task; committed suites regenerate
//! byte for byte.

use urlab::env::{GridWorld, N_ACTIONS};
use urlab::exact;
use urlab::tasks;

fn lp_matches_vi(suite: &tasks::Suite, gamma: f64) {
    let env = GridWorld::four_room();
    for task in &suite.tasks {
        let q = exact::value_iteration(&env, &task.reward, gamma).unwrap();
        let v: Vec<f64> = (0..env.n_states())
            .map(|s| (0..N_ACTIONS).map(|a| q[(s, a)]).fold(f64::MIN, f64::max))
            .collect();
        let expected = (1.0 - gamma) * exact::mean_free_value(&env, &v);
        let lp = exact::occupancy_lp(&env, &task.reward, gamma).unwrap();
        let tol = 1e-6 * (1.0 + expected.abs());
        assert!(
            (lp.value - expected).abs() < tol,
            "{}: LP {} vs VI {}",
            task.name,
            lp.value,
            expected
        );
        // The LP's occupancy only uses optimal actions (where it has mass).
        let opt = exact::optimal_actions(&q);
        for &s in env.free_states() {
            for a in 0..N_ACTIONS {
                if lp.occupancy[(s, a)] > 1e-6 {
                    assert!(
                        opt[s][a],
                        "{}: LP puts mass {} on non-optimal ({s},{a})",
                        task.name,
                        lp.occupancy[(s, a)]
                    );
                }
            }
        }
    }
}

#[test]
fn occupancy_lp_equals_value_iteration_on_every_goal_task() {
    let env = GridWorld::four_room();
    lp_matches_vi(&tasks::goal_suite(&env), 0.99);
}

#[test]
fn occupancy_lp_equals_value_iteration_on_every_rni_task() {
    let env = GridWorld::four_room();
    lp_matches_vi(
        &tasks::read_csv("tasks/rni.csv".as_ref(), env.n_states()).unwrap(),
        0.99,
    );
}

#[test]
fn occupancy_lp_equals_value_iteration_at_another_gamma() {
    let env = GridWorld::four_room();
    lp_matches_vi(&tasks::rni_suite(&env, 5, 7), 0.9);
}

#[test]
fn value_iteration_satisfies_the_bellman_optimality_equation() {
    let env = GridWorld::four_room();
    let gamma = 0.99;
    for task in tasks::rni_suite(&env, 5, 11).tasks {
        let q = exact::value_iteration(&env, &task.reward, gamma).unwrap();
        for &s in env.free_states() {
            for a in 0..N_ACTIONS {
                let t = env.next_state(s, a);
                let v_t = (0..N_ACTIONS).map(|b| q[(t, b)]).fold(f64::MIN, f64::max);
                assert!((q[(s, a)] - (task.reward[t] + gamma * v_t)).abs() < 1e-8);
            }
        }
    }
}

#[test]
fn committed_task_suites_regenerate_byte_for_byte() {
    let env = GridWorld::four_room();
    let goal = tasks::to_csv(&tasks::goal_suite(&env), env.n_states());
    let rni = tasks::to_csv(
        &tasks::rni_suite(&env, tasks::RNI_TASKS, tasks::RNI_SEED),
        env.n_states(),
    );
    assert_eq!(
        goal,
        std::fs::read_to_string("tasks/goal.csv").unwrap(),
        "tasks/goal.csv is stale: run `urlab tasks`"
    );
    assert_eq!(
        rni,
        std::fs::read_to_string("tasks/rni.csv").unwrap(),
        "tasks/rni.csv is stale: run `urlab tasks`"
    );
    let back = tasks::read_csv("tasks/rni.csv".as_ref(), env.n_states()).unwrap();
    assert_eq!(back.tasks.len(), tasks::RNI_TASKS);
}

#[test]
fn successor_measure_of_a_deterministic_policy_matches_rollout_sums() {
    // M^pi(s,a,.) = sum_t gamma^t e_{s_{t+1}} for deterministic dynamics and policy.
    let env = GridWorld::four_room();
    let gamma = 0.95;
    let actions: Vec<usize> = (0..env.n_states())
        .map(|s| (s * 3 + 1) % N_ACTIONS)
        .collect();
    let pi = urlab::policy::from_actions(&actions);
    let m = exact::successor_measure(&env, &pi, gamma).unwrap();
    for &s0 in env.free_states().iter().step_by(9) {
        for a0 in 0..N_ACTIONS {
            let mut acc = vec![0.0; env.n_states()];
            let mut s = env.next_state(s0, a0);
            let mut w = 1.0;
            for _ in 0..2000 {
                acc[s] += w;
                w *= gamma;
                s = env.next_state(s, actions[s]);
            }
            for j in 0..env.n_states() {
                assert!((m[(s0 * N_ACTIONS + a0, j)] - acc[j]).abs() < 1e-8);
            }
        }
    }
}
