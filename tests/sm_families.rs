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
