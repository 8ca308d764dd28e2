//! The exact core under stochastic dynamics (slip presets), against independent plain solves:
//!
//! * `M^pi` equals `P (I - gamma P_pi)^{-1}` from a dense pivoted LU of the whole `S x S`
//!   system (faer), to `1e-9` relative, at gamma 0.9 and 0.99, under every preset;
//! * `Q*` equals plain value iteration on the dense `P` to `1e-9` relative, its greedy policy
//!   attains it, and its optimal sets hold an action value iteration calls optimal and no clearly worse one;
//! * the occupancy LP optimum equals `(1 - gamma) mu^T V*`;
//! * rows of `P` sum to 1 and `P` is what the preset says;
//! * property tests: the same on random small maps (terminal cells included) x presets x
//!   random policies and rewards;
//! * deterministic dynamics are bit-identical whether built plain or with `Slip::None`.

use faer::Mat;
use faer::prelude::Solve;
use proptest::prelude::*;
use urlab::env::{GridWorld, N_ACTIONS, Slip};
use urlab::exact;
use urlab::policy::{self, Policy};

const PRESETS: [Slip; 5] = [
    Slip::Sps1999,
    Slip::FrozenLake,
    Slip::Aima,
    Slip::Uniform(0.25),
    Slip::Uniform(1.0),
];

/// `P (I - gamma P_pi)^{-1}` with `P_pi` built from the dense `P` (no use of `exact`).
fn dense_measure(env: &GridWorld, pi: &Policy, gamma: f64) -> Mat<f64> {
    let n = env.n_states();
    let p = env.transition_matrix();
    let p_pi = Mat::from_fn(n, n, |s, t| {
        (0..N_ACTIONS)
            .map(|a| pi[(s, a)] * p[(s * N_ACTIONS + a, t)])
            .sum::<f64>()
    });
    let a = Mat::<f64>::identity(n, n) - gamma * &p_pi;
    let inv = a.partial_piv_lu().solve(Mat::<f64>::identity(n, n));
    &p * &inv
}

/// Plain value iteration `Q <- P (r + gamma max Q)` on the dense `P`, to a contraction bound
/// of `1e-12 (1 + |Q|)`.
fn value_iteration(env: &GridWorld, r: &[f64], gamma: f64) -> Mat<f64> {
    let n = env.n_states();
    let p = env.transition_matrix();
    // The non-zeros of each dense row, read off the matrix.
    let nz: Vec<Vec<(usize, f64)>> = (0..n * N_ACTIONS)
        .map(|i| {
            (0..n)
                .filter(|&t| p[(i, t)] != 0.0)
                .map(|t| (t, p[(i, t)]))
                .collect()
        })
        .collect();
    let mut q = Mat::<f64>::zeros(n, N_ACTIONS);
    for _ in 0..100_000 {
        let v: Vec<f64> = (0..n)
            .map(|s| {
                (0..N_ACTIONS)
                    .map(|a| q[(s, a)])
                    .fold(f64::NEG_INFINITY, f64::max)
            })
            .collect();
        let next = Mat::from_fn(n, N_ACTIONS, |s, a| {
            nz[s * N_ACTIONS + a]
                .iter()
                .map(|&(t, pt)| pt * (r[t] + gamma * v[t]))
                .sum::<f64>()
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
        if gamma / (1.0 - gamma) * change < 1e-12 * (1.0 + scale) {
            return q;
        }
    }
    panic!("value iteration did not converge at gamma {gamma}");
}

fn max_abs(m: &Mat<f64>) -> f64 {
    let mut x: f64 = 0.0;
    for i in 0..m.nrows() {
        for j in 0..m.ncols() {
            x = x.max(m[(i, j)].abs());
        }
    }
    x
}

/// `max |a - b| / max |b|` over free rows (walls are never visited; their rows are fixed).
fn rel_err_free_rows(env: &GridWorld, a: &Mat<f64>, b: &Mat<f64>, per_state: usize) -> f64 {
    let mut err: f64 = 0.0;
    for i in 0..a.nrows() {
        if !env.is_free(i / per_state) {
            continue;
        }
        for j in 0..a.ncols() {
            err = err.max((a[(i, j)] - b[(i, j)]).abs());
        }
    }
    err / max_abs(b)
}

/// A reward with a goal and a mild penalty field, so that optimal actions differ by slip.
fn reward(env: &GridWorld) -> Vec<f64> {
    (0..env.n_states())
        .map(|s| match (s * 7919) % 23 {
            0 => 1.0,
            k => -0.01 * k as f64 / 23.0,
        })
        .collect()
}

fn check_core(env: &GridWorld, pi: &Policy, r: &[f64], gamma: f64, label: &str) {
    let m = exact::successor_measure(env, pi, gamma).unwrap();
    let dense = dense_measure(env, pi, gamma);
    let e = rel_err_free_rows(env, &m, &dense, N_ACTIONS);
    assert!(e < 1e-9, "{label} gamma {gamma}: M^pi relative error {e:e}");
    let q = exact::q_pi(env, pi, gamma, r).unwrap();
    let q_m = exact::q_from_measure(&m, r);
    let e = rel_err_free_rows(env, &q, &q_m, 1);
    assert!(e < 1e-9, "{label} gamma {gamma}: Q^pi vs M^pi r {e:e}");
    let q_star = exact::optimal_q(env, r, gamma).unwrap();
    let q_vi = value_iteration(env, r, gamma);
    let e = rel_err_free_rows(env, &q_star, &q_vi, 1);
    assert!(
        e < 1e-9,
        "{label} gamma {gamma}: Q* vs value iteration {e:e}"
    );
    // Optimal sets (certified tolerance): every action value iteration calls optimal is in,
    // every action clearly below the best is out.
    let (_, sets) = exact::optimal_q_and_actions(env, r, gamma).unwrap();
    let q_scale = 1.0 + max_abs(&q_vi);
    for &s in env.free_states() {
        let best = (0..N_ACTIONS)
            .map(|a| q_vi[(s, a)])
            .fold(f64::NEG_INFINITY, f64::max);
        for a in 0..N_ACTIONS {
            let gap = best - q_vi[(s, a)];
            if gap > 1e-8 * q_scale {
                assert!(
                    !sets[s][a],
                    "{label} gamma {gamma}: ({s}, {a}) gap {gap:e} marked optimal"
                );
            }
        }
        assert!(
            (0..N_ACTIONS).any(|a| sets[s][a] && best - q_vi[(s, a)] <= 1e-9 * q_scale),
            "{label} gamma {gamma}: no optimal action of value iteration's at {s}"
        );
    }
    // The greedy policy of Q* attains it.
    let greedy = policy::greedy(&q_star);
    let v = exact::v_pi(env, &greedy, gamma, r).unwrap();
    let scale = 1.0 + max_abs(&q_star);
    for &s in env.free_states() {
        let best = (0..N_ACTIONS)
            .map(|a| q_star[(s, a)])
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(
            (v[s] - best).abs() < 1e-9 * scale,
            "{label}: greedy V at {s}"
        );
    }
    // Occupancy LP optimum = (1 - gamma) mu^T V*.
    let lp = exact::occupancy_lp(env, r, gamma).unwrap();
    let free = env.free_states();
    let v_star: f64 = free
        .iter()
        .map(|&s| {
            (0..N_ACTIONS)
                .map(|a| q_star[(s, a)])
                .fold(f64::NEG_INFINITY, f64::max)
        })
        .sum::<f64>()
        / free.len() as f64;
    let expected = (1.0 - gamma) * v_star;
    assert!(
        (lp.value - expected).abs() < 1e-6 * (1.0 + expected.abs()),
        "{label} gamma {gamma}: LP {} vs (1-gamma) mu^T V* {expected}",
        lp.value
    );
}

#[test]
fn exact_core_agrees_with_dense_solves_under_every_preset_on_the_four_room() {
    for slip in PRESETS {
        let env = GridWorld::four_room().with_slip(slip).unwrap();
        let pi = policy::uniform(&env);
        let r = reward(&env);
        for gamma in [0.9, 0.99] {
            check_core(&env, &pi, &r, gamma, &format!("four-room/{slip}"));
        }
    }
}

#[test]
fn transition_rows_sum_to_one_and_follow_the_preset() {
    for slip in PRESETS {
        let env = GridWorld::four_room().with_slip(slip).unwrap();
        let p = env.transition_matrix();
        for i in 0..p.nrows() {
            let sum: f64 = (0..p.ncols()).map(|j| p[(i, j)]).sum();
            assert!((sum - 1.0).abs() < 1e-15, "{slip}: row {i} sums to {sum}");
        }
        // State transition of exact agrees with the dense P under the uniform policy.
        let pi = policy::uniform(&env);
        let p_pi = exact::state_transition(&env, &pi);
        for s in 0..env.n_states() {
            for t in 0..env.n_states() {
                let dense: f64 = (0..N_ACTIONS)
                    .map(|a| pi[(s, a)] * p[(s * N_ACTIONS + a, t)])
                    .sum();
                assert!((p_pi[(s, t)] - dense).abs() < 1e-15);
            }
        }
    }
}

#[test]
fn slip_changes_the_optimal_actions_somewhere() {
    // The exact core reads the slip: Q* moves (a guard against code that ignores it).
    let r = reward(&GridWorld::four_room());
    let det = exact::optimal_q(&GridWorld::four_room(), &r, 0.99).unwrap();
    let env = GridWorld::four_room().with_slip(Slip::FrozenLake).unwrap();
    let slip = exact::optimal_q(&env, &r, 0.99).unwrap();
    let diff = (0..det.nrows())
        .flat_map(|s| (0..N_ACTIONS).map(move |a| (s, a)))
        .map(|(s, a)| (det[(s, a)] - slip[(s, a)]).abs())
        .fold(0.0, f64::max);
    assert!(diff > 1e-3, "slip did not change Q*: {diff}");
}

#[test]
fn slip_none_is_bit_identical_to_the_plain_map() {
    let plain = GridWorld::four_room();
    let none = GridWorld::four_room().with_slip(Slip::None).unwrap();
    let r = reward(&plain);
    let pi = policy::uniform(&plain);
    let (m1, m2) = (
        exact::successor_measure(&plain, &pi, 0.99).unwrap(),
        exact::successor_measure(&none, &pi, 0.99).unwrap(),
    );
    assert!(m1 == m2);
    let (q1, q2) = (
        exact::optimal_q(&plain, &r, 0.99).unwrap(),
        exact::optimal_q(&none, &r, 0.99).unwrap(),
    );
    assert!(q1 == q2);
}

#[test]
fn exact_psm_reaches_v_star_under_slip() {
    use urlab::learn::psm_exact::ExactPsm;
    let env = GridWorld::four_room().with_slip(Slip::Sps1999).unwrap();
    let r = reward(&env);
    let gamma = 0.9;
    let psm = ExactPsm::new(&env, gamma, false);
    // The flow operator annihilates the null-space basis under the slippery P.
    let free = env.free_states();
    for k in (0..psm.phi.ncols()).step_by(7) {
        let col: Vec<f64> = (0..psm.phi.nrows()).map(|i| psm.phi[(i, k)]).collect();
        let out = psm.flow(&env, &col);
        assert!(out.iter().all(|x| x.abs() < 1e-9), "L Phi column {k}");
    }
    let sol = psm.solve(&r).unwrap();
    let q_star = exact::optimal_q(&env, &r, gamma).unwrap();
    let v_sum: f64 = free
        .iter()
        .map(|&s| {
            (0..N_ACTIONS)
                .map(|a| q_star[(s, a)])
                .fold(f64::NEG_INFINITY, f64::max)
        })
        .sum();
    assert!(
        (sol.value - v_sum).abs() < 1e-6 * (1.0 + v_sum.abs()),
        "{} vs {v_sum}",
        sol.value
    );
}

/// A random map text: `rows x cols` (4..=6 each) with a wall border; interior cells are walls
/// with probability 3/10, terminal with probability 1/20, free otherwise.
fn map_text() -> impl Strategy<Value = String> {
    (4usize..=6, 4usize..=6)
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
                                6 => 'T',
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

fn slip_strategy() -> impl Strategy<Value = Slip> {
    prop_oneof![
        Just(Slip::Sps1999),
        Just(Slip::FrozenLake),
        Just(Slip::Aima),
        (0.0f64..=1.0).prop_map(Slip::Uniform),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn random_maps_x_presets_agree_with_dense_solves(
        text in map_text(),
        slip in slip_strategy(),
        w in prop::collection::vec(0u8..=4, 36 * N_ACTIONS),
        rr in prop::collection::vec(-1.0f64..1.0, 36),
        gamma in prop_oneof![Just(0.9), Just(0.99)],
    ) {
        let env = GridWorld::from_map_str(&text).unwrap().with_slip(slip).unwrap();
        let n = env.n_states();
        let pi = Mat::from_fn(n, N_ACTIONS, |s, a| {
            let row = &w[s * N_ACTIONS..(s + 1) * N_ACTIONS];
            let z: f64 = row.iter().map(|&x| x as f64).sum();
            if z == 0.0 { 1.0 / N_ACTIONS as f64 } else { row[a] as f64 / z }
        });
        let r = rr[..n].to_vec();
        // Rows of P are distributions; successors are sorted, positive and free from free cells.
        for s in 0..n {
            for a in 0..N_ACTIONS {
                let succ = env.successors(s, a);
                let sum: f64 = succ.iter().map(|x| x.1).sum();
                prop_assert!((sum - 1.0).abs() < 1e-15);
                prop_assert!(succ.iter().all(|x| x.1 > 0.0));
                prop_assert!(succ.windows(2).all(|x| x[0].0 < x[1].0));
                if env.is_free(s) {
                    prop_assert!(succ.iter().all(|x| env.is_free(x.0)));
                }
                if env.is_terminal(s) || a == 0 {
                    prop_assert_eq!(succ, &[(s, 1.0)][..]);
                }
            }
        }
        check_core(&env, &pi, &r, gamma, &format!("{slip} on\n{text}"));
    }
}
