//! Equivalence tests of the exact core (linfa `hamerly_lloyd_equivalence` style): the banded
//! successor measure, `V^pi` and policy-iteration `Q*` equal the dense reference paths
//! (`benches/reference/dense.rs`); the occupancy LP optimum equals `Q*` on every committed
//! task; closed forms hold at gamma near 1; committed suites regenerate byte for byte.

#[path = "../benches/reference/dense.rs"]
mod dense;

use faer::Mat;
use urlab::env::{GridWorld, N_ACTIONS};
use urlab::error::Error;
use urlab::{exact, policy, tasks};

fn lp_matches_q_star(suite: &tasks::Suite, gamma: f64) {
    let env = GridWorld::four_room();
    for task in &suite.tasks {
        let q = exact::optimal_q(&env, &task.reward, gamma).unwrap();
        let v: Vec<f64> = (0..env.n_states())
            .map(|s| (0..N_ACTIONS).map(|a| q[(s, a)]).fold(f64::MIN, f64::max))
            .collect();
        let expected = (1.0 - gamma) * exact::mean_free_value(&env, &v);
        let lp = exact::occupancy_lp(&env, &task.reward, gamma).unwrap();
        let tol = 1e-6 * (1.0 + expected.abs());
        assert!(
            (lp.value - expected).abs() < tol,
            "{}: LP {} vs Q* {}",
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
fn occupancy_lp_equals_q_star_on_every_goal_task() {
    let env = GridWorld::four_room();
    lp_matches_q_star(&tasks::goal_suite(&env), 0.99);
}

#[test]
fn occupancy_lp_equals_q_star_on_every_rni_task() {
    let env = GridWorld::four_room();
    lp_matches_q_star(
        &tasks::read_csv("tasks/rni.csv".as_ref(), env.n_states()).unwrap(),
        0.99,
    );
}

#[test]
fn occupancy_lp_equals_q_star_at_another_gamma() {
    let env = GridWorld::four_room();
    lp_matches_q_star(&tasks::rni_suite(&env, 5, 7), 0.9);
}

#[test]
fn optimal_q_satisfies_the_bellman_optimality_equation() {
    let env = GridWorld::four_room();
    let gamma = 0.99;
    for task in tasks::rni_suite(&env, 5, 11).tasks {
        let q = exact::optimal_q(&env, &task.reward, gamma).unwrap();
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
    let pi = policy::from_actions(&actions);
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

/// Three stochastic policies with every action probability positive (a fixed LCG), the
/// uniform policy and a deterministic one.
fn policies(env: &GridWorld) -> Vec<policy::Policy> {
    let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut next = || {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1);
        ((state >> 11) as f64 / (1u64 << 53) as f64) + 0.05
    };
    let mut out = vec![policy::uniform(env)];
    for _ in 0..3 {
        let mut pi = Mat::zeros(env.n_states(), N_ACTIONS);
        for s in 0..env.n_states() {
            let w: Vec<f64> = (0..N_ACTIONS).map(|_| next()).collect();
            let total: f64 = w.iter().sum();
            for a in 0..N_ACTIONS {
                pi[(s, a)] = w[a] / total;
            }
        }
        out.push(pi);
    }
    let actions: Vec<usize> = (0..env.n_states())
        .map(|s| (s * 7 + 2) % N_ACTIONS)
        .collect();
    out.push(policy::from_actions(&actions));
    out
}

#[test]
fn successor_measure_and_v_pi_equal_the_dense_reference() {
    let env = GridWorld::four_room();
    let r = &tasks::rni_suite(&env, 1, 3).tasks[0].reward;
    for gamma in [0.5, 0.9, 0.99] {
        let scale = 1.0 / (1.0 - gamma);
        for pi in policies(&env) {
            let m = exact::successor_measure(&env, &pi, gamma).unwrap();
            let md = dense::successor_measure(&env, &pi, gamma);
            assert_eq!((m.nrows(), m.ncols()), (md.nrows(), md.ncols()));
            for i in 0..m.nrows() {
                for j in 0..m.ncols() {
                    let d = (m[(i, j)] - md[(i, j)]).abs();
                    assert!(d < 1e-12 * scale, "gamma {gamma}: M[{i},{j}] off by {d}");
                }
            }
            let v = exact::v_pi(&env, &pi, gamma, r).unwrap();
            let vd = dense::v_pi(&env, &pi, gamma, r);
            for s in 0..env.n_states() {
                assert!(
                    (v[s] - vd[s]).abs() < 1e-12 * scale,
                    "gamma {gamma}: V[{s}]"
                );
            }
        }
    }
}

#[test]
fn optimal_q_equals_dense_value_iteration_on_every_committed_task() {
    let env = GridWorld::four_room();
    let goal = tasks::goal_suite(&env);
    let rni = tasks::read_csv("tasks/rni.csv".as_ref(), env.n_states()).unwrap();
    for task in goal.tasks.iter().chain(&rni.tasks) {
        let q = exact::optimal_q(&env, &task.reward, 0.99).unwrap();
        let qd = dense::value_iteration(&env, &task.reward, 0.99);
        for &s in env.free_states() {
            for a in 0..N_ACTIONS {
                let d = (q[(s, a)] - qd[(s, a)]).abs();
                assert!(d < 1e-10, "{}: Q[{s},{a}] off by {d}", task.name);
            }
        }
        assert_eq!(
            exact::optimal_actions(&q),
            exact::optimal_actions(&qd),
            "{}: optimal action sets differ",
            task.name
        );
    }
}

/// A corridor of `len` free cells (row 1, columns 1..=len).
fn corridor(len: usize) -> GridWorld {
    let wall = "#".repeat(len + 2);
    GridWorld::from_map_str(&format!("{wall}\n#{}#\n{wall}", " ".repeat(len))).unwrap()
}

#[test]
fn q_star_matches_the_corridor_closed_form_at_gamma_0_9999_and_0_999999() {
    // Goal g, reward 1 on arrival: V*(s) = gamma^(d-1) / (1 - gamma) at distance d >= 1 and
    // V*(g) = 1 / (1 - gamma) (stay); Q*(s, a) = r(s') + gamma V*(s').
    let env = corridor(9);
    for gamma in [0.9999_f64, 0.999999] {
        for &g in env.free_states() {
            let mut r = vec![0.0; env.n_states()];
            r[g] = 1.0;
            let v_star = |s: usize| {
                let d = s.abs_diff(g) as i32;
                let reach = if d == 0 { 1.0 } else { gamma.powi(d - 1) };
                reach / (1.0 - gamma)
            };
            let q = exact::optimal_q(&env, &r, gamma).unwrap();
            for &s in env.free_states() {
                for a in 0..N_ACTIONS {
                    let t = env.next_state(s, a);
                    let want = r[t] + gamma * v_star(t);
                    let rel = (q[(s, a)] - want).abs() / want;
                    assert!(
                        rel < 1e-12,
                        "gamma {gamma}, goal {g}, ({s},{a}): {} vs {want}",
                        q[(s, a)]
                    );
                }
            }
        }
    }
}

#[test]
fn q_star_certifies_on_every_committed_task_up_to_gamma_max() {
    let env = GridWorld::four_room();
    let goal = tasks::goal_suite(&env);
    let rni = tasks::read_csv("tasks/rni.csv".as_ref(), env.n_states()).unwrap();
    for task in goal.tasks.iter().chain(&rni.tasks) {
        for gamma in [0.9999, exact::GAMMA_MAX_Q_STAR] {
            let q = exact::optimal_q(&env, &task.reward, gamma)
                .unwrap_or_else(|e| panic!("{} at gamma {gamma}: {e}", task.name));
            assert!(exact::optimal_actions(&q).iter().all(|o| o.contains(&true)));
        }
    }
    // Beyond the bound: a parameter error naming gamma, not a wrong Q*.
    let err = exact::optimal_q(&env, &goal.tasks[0].reward, 0.999_999_99).unwrap_err();
    assert!(
        matches!(&err, Error::Param { field, .. } if field == "gamma"),
        "{err}"
    );
}

#[test]
fn gamma_one_minus_2_pow_53_rows_sum_to_one_over_one_minus_gamma() {
    // The largest f64 below 1; a pivoted dense LU is off by about 10 % here.
    let env = GridWorld::four_room();
    let gamma = 1.0 - f64::EPSILON / 2.0;
    let target = 1.0 / (1.0 - gamma);
    for pi in policies(&env) {
        let m = exact::successor_measure(&env, &pi, gamma).unwrap();
        for i in 0..m.nrows() {
            let sum: f64 = (0..m.ncols()).map(|j| m[(i, j)]).sum();
            assert!(
                ((sum - target) / target).abs() < 1e-13,
                "row {i} sums to {sum}, expected {target}"
            );
        }
    }
}

#[test]
fn successor_measure_is_entrywise_exact_for_a_deterministic_policy_at_gamma_near_one() {
    // "Right until the wall, then stay": M(s, a, .) = sum_{t<k} gamma^t e_{s_{t+1}} +
    // gamma^k / (1 - gamma) e_f, with f the first fixed point, reached after k steps.
    let env = GridWorld::four_room();
    let gamma = 1.0 - 2f64.powi(-40);
    let actions: Vec<usize> = (0..env.n_states())
        .map(|s| if env.next_state(s, 4) != s { 4 } else { 0 })
        .collect();
    let pi = policy::from_actions(&actions);
    let m = exact::successor_measure(&env, &pi, gamma).unwrap();
    for &s in env.free_states() {
        for a in 0..N_ACTIONS {
            let mut want = vec![0.0; env.n_states()];
            let (mut x, mut w) = (env.next_state(s, a), 1.0);
            while env.next_state(x, actions[x]) != x {
                want[x] += w;
                w *= gamma;
                x = env.next_state(x, actions[x]);
            }
            want[x] += w / (1.0 - gamma);
            for j in 0..env.n_states() {
                let got = m[(s * N_ACTIONS + a, j)];
                assert!(
                    (got - want[j]).abs() <= 1e-13 * want[j],
                    "({s},{a}) -> {j}: {got} vs {}",
                    want[j]
                );
            }
        }
    }
}

#[test]
fn q_star_that_overflows_or_a_non_finite_reward_is_an_error() {
    let env = GridWorld::four_room();
    let mut r = vec![0.0; env.n_states()];
    r[env.free_states()[3]] = 1e308;
    let err = exact::optimal_q(&env, &r, 0.99).unwrap_err();
    assert!(err.to_string().contains("overflows"), "{err}");
    r[env.free_states()[3]] = f64::NAN;
    let err = exact::optimal_q(&env, &r, 0.99).unwrap_err();
    assert!(
        matches!(err, Error::Input(_)) && err.to_string().contains("state"),
        "{err}"
    );
}

#[test]
fn a_penalty_cell_certifies_at_gamma_max() {
    // V* = 0 almost everywhere beside a -1e6 cell: the certificate must scale with each
    // state's own values, not with the largest reward.
    let env = GridWorld::four_room();
    let mut r = vec![0.0; env.n_states()];
    r[env.free_states()[20]] = -1e6;
    let q = exact::optimal_q(&env, &r, exact::GAMMA_MAX_Q_STAR).unwrap();
    let s = env.free_states()[20];
    // Staying on the cell pays -1e6 once, then leaving is free: V* = 0 everywhere.
    assert_eq!(q[(s, 0)], -1e6);
    for &x in env.free_states() {
        let v = (0..N_ACTIONS).map(|a| q[(x, a)]).fold(f64::MIN, f64::max);
        assert_eq!(v, 0.0, "V*({x})");
    }
}
