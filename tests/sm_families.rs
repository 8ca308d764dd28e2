//! Tests of the successor-measure families (PVF, PSM, FB) and the generic `sf` / `ff`
//! inference phases against `exact`. Release, quick budgets.

use faer::Mat;
use urlab::data::Dataset;
use urlab::env::{GridWorld, N_ACTIONS};
use urlab::exact;
use urlab::learn::pvf;
use urlab::policy;
use urlab::tasks;

fn setup() -> (GridWorld, Dataset) {
    let env = GridWorld::four_room();
    let data = Dataset::full_coverage(&env);
    (env, data)
}

/// LSTDQ with one-hot state features over all 121 cells (wall columns are zero, so the LSTDQ
/// matrix is rank deficient) equals the exact `Q^pi` on free states, and its LSTD measure
/// equals the exact `M^pi`.
#[test]
fn lstdq_one_hot_equals_exact_q_pi() {
    let (env, data) = setup();
    let n = env.n_states();
    let phi = Mat::from_fn(n, n, |i, j| if i == j { 1.0 } else { 0.0 });
    let goal = tasks::goal_suite(&env).tasks[7].clone();
    let r = &goal.reward;
    // A stochastic policy and a deterministic one.
    let pis = [policy::uniform(&env), {
        let acts: Vec<usize> = (0..n).map(|s| (s * 7) % N_ACTIONS).collect();
        policy::from_actions(&acts)
    }];
    for pi in &pis {
        let ev = pvf::lstdq(&data, &phi, pi, r, 0.99, 0.0, 1e-10, true).unwrap();
        let q = exact::q_pi(&env, pi, 0.99, r).unwrap();
        let m = exact::successor_measure(&env, pi, 0.99).unwrap();
        let mut err: f64 = 0.0;
        for &s in env.free_states() {
            for a in 0..N_ACTIONS {
                assert!(ev.q[(s, a)].is_finite());
                err = err.max((ev.q[(s, a)] - q[(s, a)]).abs());
            }
        }
        assert!(err < 1e-6, "max |Q_lstdq - Q^pi| = {err}");
        let me = exact::measure_error(&env, ev.measure.as_ref().unwrap(), &m);
        assert!(me < 1e-8, "measure error {me}");
    }
}

#[test]
fn pvf_features_are_orthonormal_smooth_and_zero_on_walls() {
    let (env, data) = setup();
    let (phi, vals) = pvf::laplacian_features(&data, 40).unwrap();
    assert_eq!(phi.nrows(), 121);
    assert!(vals[0].abs() < 1e-9, "smallest eigenvalue {}", vals[0]);
    for w in vals.windows(2) {
        assert!(w[0] <= w[1] + 1e-12);
    }
    for s in 0..121 {
        if !env.free_states().contains(&s) {
            assert!((0..40).all(|c| phi[(s, c)] == 0.0));
        }
    }
    let g = phi.transpose() * &phi;
    for i in 0..40 {
        for j in 0..40 {
            let want = if i == j { 1.0 } else { 0.0 };
            assert!((g[(i, j)] - want).abs() < 1e-9);
        }
    }
}

use urlab::learn::psm_exact::ExactPsm;

#[test]
fn exact_psm_basis_spans_the_flow_null_space() {
    let (env, _) = setup();
    let psm = ExactPsm::new(&env, 0.99, false);
    for k in 0..psm.phi.ncols() {
        let col: Vec<f64> = (0..psm.phi.nrows()).map(|r| psm.phi[(r, k)]).collect();
        assert!(psm.flow(&env, &col).iter().all(|v| v.abs() < 1e-9));
    }
    for i0 in [0, 17, 67] {
        let f = psm.flow(&env, &psm.particular(i0));
        for (i, v) in f.iter().enumerate() {
            assert!((v - if i == i0 { 1.0 } else { 0.0 }).abs() < 1e-9);
        }
    }
    // The occupancy of a real policy is b + Phi w with w its non-stay entries.
}

/// The exact-PSM LP optimum equals the oracle: value sum_s0 V*(s0), greedy accuracy 1, and
/// its `Q = M r` equals `Q*`. On a fixed sample of goal and RNI
/// tasks (every 4th goal, every 5th RNI task) to stay within the test budget.
#[test]
fn exact_psm_lp_equals_oracle() {
    let (env, _) = setup();
    let psm = ExactPsm::new(&env, 0.99, false);
    let goal = tasks::goal_suite(&env);
    let rni = tasks::rni_suite(&env, tasks::RNI_TASKS, tasks::RNI_SEED);
    let sample: Vec<_> = goal
        .tasks
        .iter()
        .step_by(4)
        .chain(rni.tasks.iter().step_by(5))
        .collect();
    for t in sample {
        let sol = psm.solve(&t.reward).unwrap();
        let q_star = exact::value_iteration(&env, &t.reward, 0.99).unwrap();
        let v_star: f64 = env
            .free_states()
            .iter()
            .map(|&s| {
                (0..N_ACTIONS)
                    .map(|a| q_star[(s, a)])
                    .fold(f64::MIN, f64::max)
            })
            .sum();
        assert!(
            (sol.value - v_star).abs() < 1e-5 * (1.0 + v_star.abs()),
            "{}: LP {} vs oracle {v_star}",
            t.name,
            sol.value
        );
        let q = exact::q_from_measure(&sol.measure, &t.reward);
        let pi = policy::greedy(&q);
        let opt = exact::optimal_actions(&q_star);
        for &s in env.free_states() {
            let a = policy::argmax((0..N_ACTIONS).map(|a| pi[(s, a)]));
            assert!(opt[s][a], "{}: state {s} action {a} not optimal", t.name);
        }
        // Q = M r equals Q* (the measure itself may mix optimal policies across starts when
        // several are optimal, so it is compared through Q).
        for &s in env.free_states() {
            for a in 0..N_ACTIONS {
                let tol = 1e-5 * (1.0 + q_star[(s, a)].abs());
                assert!(
                    (q[(s, a)] - q_star[(s, a)]).abs() < tol,
                    "{}: Q({s},{a})",
                    t.name
                );
            }
        }
    }
}

/// Row generation reaches the full LP's optimum (exact PSM, a goal and an RNI task).
#[test]
fn exact_psm_row_generation_agrees_with_full_lp() {
    let (env, _) = setup();
    let full = ExactPsm::new(&env, 0.99, false);
    let rg = ExactPsm::new(&env, 0.99, true);
    let goal = tasks::goal_suite(&env);
    let rni = tasks::rni_suite(&env, tasks::RNI_TASKS, tasks::RNI_SEED);
    for t in [&goal.tasks[30], &rni.tasks[3]] {
        let a = full.solve(&t.reward).unwrap();
        let b = rg.solve(&t.reward).unwrap();
        assert!(
            (a.value - b.value).abs() < 1e-5 * (1.0 + a.value.abs()),
            "{}: full {} vs row generation {} ({} rounds)",
            t.name,
            a.value,
            b.value,
            b.rounds
        );
        let qa = exact::q_from_measure(&a.measure, &t.reward);
        let qb = exact::q_from_measure(&b.measure, &t.reward);
        for &s in env.free_states() {
            for k in 0..N_ACTIONS {
                assert!((qa[(s, k)] - qb[(s, k)]).abs() < 1e-4 * (1.0 + qa[(s, k)].abs()));
            }
        }
    }
}
