//! Property tests of the exact core (`env`, `exact`, `policy`, `tasks`) on random small maps:
//! 4x4 to 7x7 grids with random interior walls and terminal cells (disconnected free cells
//! included: the free states form a closed class whatever the walls), random stochastic or
//! deterministic policies, random rewards and random gamma in (0, 0.995).
//!
//! * rows of `M^pi` are non-negative, sum to `1/(1-gamma)` (the README's Conventions: `t >= 0` counting
//!   `s_{t+1}`) and satisfy `M = P + gamma P Pi M`;
//! * `Q^pi = M^pi r` equals `exact::q_pi` and a direct dense solve of the `(S*A) x (S*A)`
//!   Bellman system `(I - gamma P Pi) Q = P r`;
//! * `exact::optimal_q` equals plain value iteration, dominates every `Q^pi`, and its greedy
//!   policy attains it; the occupancy LP optimum equals `(1-gamma) mu^T V*` and puts mass
//!   only on optimal actions;
//! * optimal action sets do not change when a constant is added to the reward on arrival, and
//!   `Q*` shifts by exactly that constant over `1 - gamma`;
//! * task-suite CSV and policy CSV text round-trip bit for bit (task names with leading or
//!   trailing whitespace, which the reader would trim, are refused on write:
//!   `task_names_with_edge_whitespace_are_refused_on_write`).

use faer::Mat;
use faer::prelude::Solve;
use proptest::prelude::*;
use urlab::env::{GridWorld, N_ACTIONS};
use urlab::policy::{self, Policy};
use urlab::{exact, tasks};

/// Cases per property: the whole file runs in about a second in release.
const CASES: u32 = 256;

/// A random map text: `rows x cols` (4..=7 each) with a wall border; interior cells are walls
/// with probability 3/10, terminal with probability 1/20 when `terminals`, free otherwise; at
/// least one interior cell is free.
fn map_text(terminals: bool) -> impl Strategy<Value = String> {
    (4usize..=7, 4usize..=7)
        .prop_flat_map(move |(rows, cols)| {
            prop::collection::vec(0u8..20, (rows - 2) * (cols - 2)).prop_map(move |cells| {
                let mut text = String::new();
                for r in 0..rows {
                    for c in 0..cols {
                        let ch = if r == 0 || c == 0 || r + 1 == rows || c + 1 == cols {
                            '#'
                        } else {
                            match cells[(r - 1) * (cols - 2) + (c - 1)] {
                                0..=5 => '#',
                                6 if terminals => 'T',
                                _ => ' ',
                            }
                        };
                        text.push(ch);
                    }
                    text.push('\n');
                }
                text
            })
        })
        .prop_filter("at least one free cell", |t| t.contains([' ', 'T']))
}

fn env_of(text: &str) -> GridWorld {
    GridWorld::from_map_str(text).expect("generated maps are valid")
}

/// Weights for a policy over at most 49 states: integer weights 0..=4 (zeros make rows
/// partly or fully deterministic); an all-zero row becomes uniform.
fn policy_weights() -> impl Strategy<Value = Vec<u8>> {
    prop::collection::vec(0u8..=4, 49 * N_ACTIONS)
}

fn policy_of(env: &GridWorld, w: &[u8]) -> Policy {
    let mut pi = Policy::zeros(env.n_states(), N_ACTIONS);
    for s in 0..env.n_states() {
        let row = &w[s * N_ACTIONS..(s + 1) * N_ACTIONS];
        let z: f64 = row.iter().map(|&x| x as f64).sum();
        for a in 0..N_ACTIONS {
            pi[(s, a)] = if z == 0.0 {
                1.0 / N_ACTIONS as f64
            } else {
                row[a] as f64 / z
            };
        }
    }
    pi
}

/// Rewards for at most 49 states, uniform in [-1, 1].
fn rewards() -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(-1.0f64..1.0, 49)
}

fn gamma() -> impl Strategy<Value = f64> {
    0.01f64..0.995
}

fn reward_of(env: &GridWorld, r: &[f64]) -> Vec<f64> {
    r[..env.n_states()].to_vec()
}

fn max_row(q: &Mat<f64>, s: usize) -> f64 {
    (0..N_ACTIONS)
        .map(|a| q[(s, a)])
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Plain value iteration `Q <- P (r + gamma max Q)` until the contraction bound
/// `gamma / (1 - gamma) ||Q_k - Q_{k-1}||` is below `1e-10 (1 + |Q|)`.
fn value_iteration(env: &GridWorld, r: &[f64], gamma: f64) -> Mat<f64> {
    let n = env.n_states();
    let mut q = Mat::<f64>::zeros(n, N_ACTIONS);
    for _ in 0..200_000 {
        let v: Vec<f64> = (0..n).map(|s| max_row(&q, s)).collect();
        let next = Mat::from_fn(n, N_ACTIONS, |s, a| {
            let t = env.next_state(s, a);
            r[t] + gamma * v[t]
        });
        let mut change: f64 = 0.0;
        let mut scale: f64 = 0.0;
        for s in 0..n {
            for a in 0..N_ACTIONS {
                change = change.max((next[(s, a)] - q[(s, a)]).abs());
                scale = scale.max(next[(s, a)].abs());
            }
        }
        q = next;
        if gamma / (1.0 - gamma) * change < 1e-10 * (1.0 + scale) {
            return q;
        }
    }
    panic!("value iteration did not converge at gamma {gamma}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: CASES, ..ProptestConfig::default() })]

    #[test]
    fn measure_rows_sum_to_one_over_one_minus_gamma_and_satisfy_bellman(
        text in map_text(true), w in policy_weights(), gamma in gamma(),
    ) {
        let env = env_of(&text);
        let pi = policy_of(&env, &w);
        let m = exact::successor_measure(&env, &pi, gamma).unwrap();
        let n = env.n_states();
        prop_assert_eq!((m.nrows(), m.ncols()), (n * N_ACTIONS, n));
        let p = env.transition_matrix();
        let pim = Mat::from_fn(n, n, |s, j| {
            (0..N_ACTIONS).map(|a| pi[(s, a)] * m[(s * N_ACTIONS + a, j)]).sum::<f64>()
        });
        let rhs = &p + gamma * (&p * &pim);
        let h = 1.0 / (1.0 - gamma);
        for i in 0..m.nrows() {
            let sum: f64 = (0..n).map(|j| m[(i, j)]).sum();
            prop_assert!((sum - h).abs() <= 1e-12 * h, "row {} sums to {} not {}", i, sum, h);
            for j in 0..n {
                prop_assert!(m[(i, j)] >= 0.0, "M[{},{}] = {}", i, j, m[(i, j)]);
                // Mass only where the agent can be: free rows reach only free columns.
                if env.is_free(i / N_ACTIONS) && !env.is_free(j) {
                    prop_assert_eq!(m[(i, j)], 0.0);
                }
                prop_assert!((m[(i, j)] - rhs[(i, j)]).abs() <= 1e-11 * h,
                    "Bellman residual at ({}, {}): {} vs {}", i, j, m[(i, j)], rhs[(i, j)]);
            }
        }
    }

    #[test]
    fn q_pi_is_measure_times_reward_and_the_direct_bellman_solve(
        text in map_text(true), w in policy_weights(), r in rewards(), gamma in gamma(),
    ) {
        let env = env_of(&text);
        let pi = policy_of(&env, &w);
        let r = reward_of(&env, &r);
        let n = env.n_states();
        let sa = n * N_ACTIONS;
        let m = exact::successor_measure(&env, &pi, gamma).unwrap();
        let q_m = exact::q_from_measure(&m, &r);
        let q_b = exact::q_pi(&env, &pi, gamma, &r).unwrap();
        // (I - gamma P Pi) Q = P r over (s, a) pairs, by a pivoted dense LU.
        let p = env.transition_matrix();
        let a_mat = Mat::from_fn(sa, sa, |i, j| {
            let (t, b) = (j / N_ACTIONS, j % N_ACTIONS);
            (if i == j { 1.0 } else { 0.0 }) - gamma * p[(i, t)] * pi[(t, b)]
        });
        let pr = Mat::from_fn(sa, 1, |i, _| (0..n).map(|t| p[(i, t)] * r[t]).sum::<f64>());
        let q_d = a_mat.partial_piv_lu().solve(pr);
        let tol = 1e-9 / (1.0 - gamma);
        let v = exact::v_pi(&env, &pi, gamma, &r).unwrap();
        for s in 0..n {
            for a in 0..N_ACTIONS {
                let d = q_d[(s * N_ACTIONS + a, 0)];
                prop_assert!((q_m[(s, a)] - d).abs() <= tol, "M r {} vs solve {} at ({}, {})", q_m[(s, a)], d, s, a);
                prop_assert!((q_b[(s, a)] - d).abs() <= tol, "q_pi {} vs solve {} at ({}, {})", q_b[(s, a)], d, s, a);
            }
            let v_from_q: f64 = (0..N_ACTIONS).map(|a| pi[(s, a)] * q_b[(s, a)]).sum();
            if env.is_free(s) {
                prop_assert!((v[s] - v_from_q).abs() <= tol, "V {} vs sum_a pi Q {} at {}", v[s], v_from_q, s);
            }
        }
    }

    #[test]
    fn optimal_q_is_value_iteration_dominates_every_policy_and_its_greedy_policy_attains_it(
        text in map_text(true), w in policy_weights(), r in rewards(), gamma in gamma(),
    ) {
        let env = env_of(&text);
        let r = reward_of(&env, &r);
        let q = exact::optimal_q(&env, &r, gamma).unwrap();
        let vi = value_iteration(&env, &r, gamma);
        let pi = policy_of(&env, &w);
        let q_pi = exact::q_pi(&env, &pi, gamma, &r).unwrap();
        let v_greedy = exact::v_pi(&env, &policy::greedy(&q), gamma, &r).unwrap();
        for &s in env.free_states() {
            let tol = exact::optimality_tol(max_row(&q, s));
            for a in 0..N_ACTIONS {
                prop_assert!((q[(s, a)] - vi[(s, a)]).abs() <= tol,
                    "Q* {} vs VI {} at ({}, {})", q[(s, a)], vi[(s, a)], s, a);
                prop_assert!(q_pi[(s, a)] <= q[(s, a)] + tol,
                    "Q^pi {} > Q* {} at ({}, {})", q_pi[(s, a)], q[(s, a)], s, a);
            }
            prop_assert!((v_greedy[s] - max_row(&q, s)).abs() <= tol,
                "greedy V {} vs V* {} at {}", v_greedy[s], max_row(&q, s), s);
        }
    }

    #[test]
    fn occupancy_lp_optimum_equals_q_star(
        text in map_text(true), r in rewards(), gamma in gamma(),
    ) {
        let env = env_of(&text);
        let r = reward_of(&env, &r);
        let q = exact::optimal_q(&env, &r, gamma).unwrap();
        let v: Vec<f64> = (0..env.n_states()).map(|s| max_row(&q, s)).collect();
        let expected = (1.0 - gamma) * exact::mean_free_value(&env, &v);
        let lp = exact::occupancy_lp(&env, &r, gamma).unwrap();
        let tol = 1e-6 * (1.0 + expected.abs());
        prop_assert!((lp.value - expected).abs() <= tol, "LP {} vs (1-gamma) mu^T V* {}", lp.value, expected);
        // The occupancy is a discounted state-action distribution of mass 1 ...
        let mass: f64 = env.free_states().iter()
            .map(|&s| (0..N_ACTIONS).map(|a| lp.occupancy[(s, a)]).sum::<f64>()).sum();
        prop_assert!((mass - 1.0).abs() <= 1e-6, "occupancy mass {}", mass);
        // ... on optimal actions only.
        let opt = exact::optimal_actions(&q);
        for &s in env.free_states() {
            for a in 0..N_ACTIONS {
                if lp.occupancy[(s, a)] > 1e-6 {
                    prop_assert!(opt[s][a], "LP mass {} on non-optimal ({}, {})", lp.occupancy[(s, a)], s, a);
                }
            }
        }
    }

    #[test]
    fn optimal_actions_are_invariant_to_a_constant_added_on_arrival(
        text in map_text(true), r in rewards(), gamma in gamma(), c in -5.0f64..5.0,
    ) {
        let env = env_of(&text);
        let r = reward_of(&env, &r);
        let shifted: Vec<f64> = r.iter().map(|x| x + c).collect();
        let q = exact::optimal_q(&env, &r, gamma).unwrap();
        let q_c = exact::optimal_q(&env, &shifted, gamma).unwrap();
        let (opt, opt_c) = (exact::optimal_actions(&q), exact::optimal_actions(&q_c));
        for &s in env.free_states() {
            prop_assert_eq!(opt[s], opt_c[s], "state {}: Q* {:?}, shifted {:?}",
                s, (0..N_ACTIONS).map(|a| q[(s, a)]).collect::<Vec<_>>(),
                (0..N_ACTIONS).map(|a| q_c[(s, a)]).collect::<Vec<_>>());
            let tol = exact::optimality_tol(max_row(&q_c, s));
            for a in 0..N_ACTIONS {
                let d = q_c[(s, a)] - q[(s, a)] - c / (1.0 - gamma);
                prop_assert!(d.abs() <= tol, "Q* shifts by {} not c/(1-gamma) at ({}, {})", d, s, a);
            }
        }
    }

    #[test]
    fn task_suite_csv_round_trips(
        n_states in 1usize..60,
        raw in prop::collection::vec(
            (
                // Edge whitespace is refused on write: see
                // `task_names_with_edge_whitespace_are_refused_on_write`.
                "[a-zA-Z0-9_ ,\"\\-\u{e9}]{1,12}"
                    .prop_filter("no edge whitespace", |n| n.trim() == n),
                prop::collection::vec(
                    prop_oneof![
                        Just(0.0), Just(1.0), Just(-1.0), Just(-0.0),
                        -tasks::MAX_ABS_REWARD..tasks::MAX_ABS_REWARD,
                        -1e-300f64..1e-300,
                    ],
                    60,
                ),
                any::<bool>(),
                0usize..60,
            ),
            1..6,
        ),
    ) {
        let suite = tasks::Suite {
            name: "props".into(),
            tasks: raw
                .into_iter()
                .map(|(name, r, one_hot, g)| {
                    let reward: Vec<f64> = if one_hot {
                        (0..n_states).map(|s| if s == g % n_states { 1.0 } else { 0.0 }).collect()
                    } else {
                        r[..n_states].to_vec()
                    };
                    let ones: Vec<usize> = (0..n_states).filter(|&s| reward[s] == 1.0).collect();
                    let goal = (ones.len() == 1 && reward.iter().filter(|&&v| v != 0.0).count() == 1)
                        .then(|| ones[0]);
                    tasks::Task { name, reward, goal }
                })
                .collect(),
        };
        let text = tasks::to_csv(&suite, n_states);
        let back = tasks::parse_csv(&text, n_states, "props", "props.csv").unwrap();
        prop_assert_eq!(back.tasks.len(), suite.tasks.len());
        for (a, b) in suite.tasks.iter().zip(&back.tasks) {
            prop_assert_eq!(&a.name, &b.name);
            prop_assert_eq!(a.goal, b.goal, "{}", a.name);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            prop_assert_eq!(bits(&a.reward), bits(&b.reward), "{}", a.name);
        }
    }

    #[test]
    fn policy_csv_round_trips(text in map_text(true), w in policy_weights()) {
        let env = env_of(&text);
        let pi = policy_of(&env, &w);
        let mut csv = String::from("s,0,1,2,3,4\n");
        for s in 0..env.n_states() {
            csv.push_str(&s.to_string());
            for a in 0..N_ACTIONS {
                csv.push_str(&format!(",{}", pi[(s, a)]));
            }
            csv.push('\n');
        }
        let back = policy::parse_csv(&env, &csv, "props.csv").unwrap();
        for s in 0..env.n_states() {
            for a in 0..N_ACTIONS {
                prop_assert_eq!(back[(s, a)].to_bits(), pi[(s, a)].to_bits());
            }
        }
    }
}

/// Finding (property `task_suite_csv_round_trips` with edge whitespace allowed):
/// `tasks::to_csv` quotes a name with leading or trailing spaces to keep them, but
/// `tasks::parse_csv` trims every field (`csv::Trim::All`), quoted ones included, so `" a"`
/// would read back as `"a"`, and a name of spaces alone would be refused as empty on read. The
/// writer now refuses such names, and leaves no file.
#[test]
fn task_names_with_edge_whitespace_are_refused_on_write() {
    let dir = std::env::temp_dir().join(format!("urlab-props-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for name in [" a", "a ", " a, b ", " ", ""] {
        let suite = tasks::Suite {
            name: "props".into(),
            tasks: vec![tasks::Task {
                name: name.into(),
                reward: vec![0.5, 0.0],
                goal: None,
            }],
        };
        let path = dir.join("suite.csv");
        let e = tasks::write_csv(&suite, 2, &path).unwrap_err().to_string();
        assert!(e.contains("task name"), "{name:?}: {e}");
        assert!(!path.exists(), "{name:?}: a refused suite left a file");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
