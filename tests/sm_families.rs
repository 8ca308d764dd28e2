//! Tests of the successor-measure families (PVF, PSM, FB) and the generic `sf` / `ff`
//! inference phases against `exact`. Release, quick budgets.

mod common;
use common::{flat, pseudo, setup, unflat};

use faer::Mat;
use urlab::data::Dataset;
use urlab::env::{GridWorld, N_ACTIONS};
use urlab::exact;
use urlab::learn::pvf;
use urlab::policy;
use urlab::profile::FromParams;
use urlab::tasks;

/// LSTDQ with one-hot state features over all 121 cells (wall columns are zero, so the LSTDQ
/// matrix is rank deficient) equals the exact `Q^pi` on free states, and its LSTD measure
/// equals the exact `M^pi`.
#[test]
fn lstdq_one_hot_equals_exact_q_pi() {
    let (env, data) = setup();
    let n = env.n_states();
    let phi = Mat::from_fn(n, n, |i, j| if i == j { 1.0 } else { 0.0 });
    lstdq_equals_exact_q_pi(&env, &data, &phi);
}

/// The same with dense features spanning the same space (an invertible mix of the free cells'
/// indicators, no zero entry on a free cell): LSTDQ's system is built without skipping terms.
#[test]
fn lstdq_dense_full_rank_features_equal_exact_q_pi() {
    let (env, data) = setup();
    let n = env.n_states();
    let free = env.free_states().to_vec();
    // I + 0.1 11^T on the free cells: invertible (eigenvalues 1 and 1 + 0.1 |free|).
    let phi = Mat::from_fn(n, free.len(), |s, j| {
        match free.iter().position(|&f| f == s) {
            Some(i) => 0.1 + if i == j { 1.0 } else { 0.0 },
            None => 0.0,
        }
    });
    assert!(
        free.iter()
            .all(|&s| (0..free.len()).all(|j| phi[(s, j)] != 0.0))
    );
    lstdq_equals_exact_q_pi(&env, &data, &phi);
}

fn lstdq_equals_exact_q_pi(env: &GridWorld, data: &Dataset, phi: &Mat<f64>) {
    let n = env.n_states();
    let goal = tasks::goal_suite(env).tasks[7].clone();
    let r = &goal.reward;
    // A stochastic policy and a deterministic one.
    let pis = [policy::uniform(env), {
        let acts: Vec<usize> = (0..n).map(|s| (s * 7) % N_ACTIONS).collect();
        policy::from_actions(&acts)
    }];
    for pi in &pis {
        let ev = pvf::lstdq(data, phi, pi, r, 0.99, 0.0, 1e-10, true).unwrap();
        let q = exact::q_pi(env, pi, 0.99, r).unwrap();
        let m = exact::successor_measure(env, pi, 0.99).unwrap();
        let mut err: f64 = 0.0;
        for &s in env.free_states() {
            for a in 0..N_ACTIONS {
                assert!(ev.q[(s, a)].is_finite());
                err = err.max((ev.q[(s, a)] - q[(s, a)]).abs());
            }
        }
        assert!(err < 1e-6, "max |Q_lstdq - Q^pi| = {err}");
        let me = exact::measure_error(env, ev.measure.as_ref().unwrap(), &m);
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
/// its `Q = M r` equals `Q*`, on every fourth goal and RNI task (30 of the 118; every task
/// is one more LP of the same program).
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
        .chain(rni.tasks.iter().step_by(4))
        .collect();
    assert_eq!(sample.len(), 30);
    for t in sample {
        let sol = psm.solve(&t.reward).unwrap();
        let q_star = exact::optimal_q(&env, &t.reward, 0.99).unwrap();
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

use urlab::contract::Context;
use urlab::infer::sf;
use urlab::learn::{fb, psm};
use urlab::nn::gradcheck::check_gradient;
use urlab::profile::Profile;

/// Gradcheck of the FB loss (both heads and B) and of the sqrt(d) normalisation.
#[test]
fn fb_loss_and_normalisation_gradients_pass_gradcheck() {
    let (n, d) = (6, 4);
    let f1 = pseudo(n, d, 1);
    let f2 = pseudo(n, d, 2);
    let y = pseudo(n, d, 3);
    let t = pseudo(n, n, 4);
    let loss_of = |f1: &Mat<f64>, f2: &Mat<f64>, y: &Mat<f64>| {
        fb::fb_loss(
            [f1, f2],
            &urlab::numerics::measure_loss::normalise_rows(y),
            &t,
            0.9,
            1.0,
        )
    };
    let (_, dfs, db) = loss_of(&f1, &f2, &y);
    let dy = urlab::numerics::measure_loss::normalise_rows_backward(&y, &db);
    let mut x = flat(&f1);
    x.extend(flat(&f2));
    x.extend(flat(&y));
    let mut g = flat(&dfs[0]);
    g.extend(flat(&dfs[1]));
    g.extend(flat(&dy));
    let k = n * d;
    let rep = check_gradient(
        |v| {
            loss_of(
                &unflat(&v[..k], n, d),
                &unflat(&v[k..2 * k], n, d),
                &unflat(&v[2 * k..], n, d),
            )
            .0
        },
        &x,
        &g,
        1e-5,
        1e-6,
    );
    println!("fb loss gradcheck: {rep}");
    assert!(rep.passed(), "{rep}");
}

#[test]
fn sf_td_loss_gradient_passes_gradcheck() {
    let (n, d) = (5, 3);
    let p1 = pseudo(n, d, 5);
    let p2 = pseudo(n, d, 6);
    let y = pseudo(n, d, 7);
    let (_, g) = sf::sf_td_loss([&p1, &p2], &y);
    let mut x = flat(&p1);
    x.extend(flat(&p2));
    let mut ga = flat(&g[0]);
    ga.extend(flat(&g[1]));
    let k = n * d;
    let rep = check_gradient(
        |v| sf::sf_td_loss([&unflat(&v[..k], n, d), &unflat(&v[k..], n, d)], &y).0,
        &x,
        &ga,
        1e-5,
        1e-6,
    );
    assert!(rep.passed(), "{rep}");
}

/// Gradcheck of the learned-PSM loss w.r.t. phi, b and w on a tiny problem.
#[test]
fn psm_loss_gradient_passes_gradcheck() {
    let (nf, n_rows, d, k) = (3, 4, 2, 2);
    let phi = pseudo(n_rows * nf, d, 8);
    let b: Vec<f64> = flat(&pseudo(n_rows * nf, 1, 9));
    let w = pseudo(k, d, 10);
    let w_t = pseudo(k, d, 13);
    let phi_t = pseudo(n_rows * nf, d, 11);
    let b_t: Vec<f64> = flat(&pseudo(n_rows * nf, 1, 12));
    let next_col = vec![0, 2, 1, 1];
    let next_row = vec![vec![1, 3, 0, 2], vec![2, 2, 1, 0]];
    let rho = vec![0.2, 0.5, 0.3];
    let loss = |phi: &Mat<f64>, b: &[f64], w: &Mat<f64>| {
        psm::psm_loss(
            phi, b, w, &w_t, &phi_t, &b_t, &next_col, &next_row, &rho, 0.9,
        )
    };
    let (_, dphi, db, dw) = loss(&phi, &b, &w);
    let mut x = flat(&phi);
    x.extend(&b);
    x.extend(flat(&w));
    let mut g = flat(&dphi);
    g.extend(&db);
    g.extend(flat(&dw));
    let (a1, a2) = (n_rows * nf * d, n_rows * nf * d + n_rows * nf);
    let rep = check_gradient(
        |v| {
            loss(
                &unflat(&v[..a1], n_rows * nf, d),
                &v[a1..a2],
                &unflat(&v[a2..], k, d),
            )
            .0
        },
        &x,
        &g,
        1e-5,
        1e-6,
    );
    assert!(rep.passed(), "{rep}");
}

/// The SF regression recovers z exactly when r lies in the span of phi.
#[test]
fn sf_regression_recovers_z_in_span() {
    let (env, data) = setup();
    let (phi, _) = pvf::laplacian_features(&data, 10).unwrap();
    let z: Vec<f64> = (0..10).map(|k| (k as f64 - 4.5) / 3.0).collect();
    let r: Vec<f64> = (0..env.n_states())
        .map(|s| (0..10).map(|k| phi[(s, k)] * z[k]).sum())
        .collect();
    let got = sf::regress(&phi, &data.states, &r).unwrap();
    for k in 0..10 {
        assert!(
            (got[k] - z[k]).abs() < 1e-9,
            "z[{k}] {} vs {}",
            got[k],
            z[k]
        );
    }
}

fn ctx<'a>(env: &'a GridWorld, data: &'a Dataset) -> Context<'a> {
    common::context(env, data, common::GAMMA, 5)
}

/// The quick profile's PSM codebook size.
fn quick_codes() -> usize {
    Profile::quick()
        .section::<urlab::learn::psm::PsmParams>("psm")
        .unwrap()
        .codes
}

/// Learned PSM with `codes` codes (32 or the quick profile's), fitted once per test binary
/// (seed 5, deterministic) and shared by the tests.
fn fit_psm(c: &Context, codes: usize) -> &'static psm::PsmRep {
    use std::sync::OnceLock;
    static SMALL: OnceLock<psm::PsmRep> = OnceLock::new();
    static QUICK: OnceLock<psm::PsmRep> = OnceLock::new();
    let cell = match codes {
        32 => &SMALL,
        k if k == quick_codes() => &QUICK,
        k => panic!("fit_psm: no cache for {k} codes"),
    };
    cell.get_or_init(|| {
        psm::PsmLearner::new(psm::PsmParams {
            codes,
            d: codes.min(psm::PsmParams::default().d),
            ..psm::PsmParams::default()
        })
        .unwrap()
        .fit(c)
        .unwrap()
    })
}

/// Mean relative error of the predicted measures of the codebook's own policies,
/// `M(z) = rho (phi w(z) + b) / (1 - gamma)`, against `exact::successor_measure(pi_z)`.
fn codebook_error(env: &GridWorld, rep: &psm::PsmRep) -> (f64, f64) {
    let mut errs = Vec::new();
    for (k, &z) in rep.codes.iter().enumerate() {
        let pi = psm::code_policy(z, env.n_states(), env.free_states());
        let m = exact::successor_measure(env, &pi, 0.99).unwrap();
        let pred = rep.predicted_measure(&rep.code_weights(k));
        errs.push(exact::measure_error(env, &pred, &m));
        // the README's Conventions convention: rows of the predicted measure sum to 1/(1 - gamma).
        if k == 0 {
            for &s in env.free_states() {
                for a in 0..N_ACTIONS {
                    let sum: f64 = (0..env.n_states())
                        .map(|t| pred[(s * N_ACTIONS + a, t)])
                        .sum();
                    assert!((sum - 100.0).abs() < 1e-6 * 100.0, "row sum {sum}");
                }
            }
        }
    }
    let mean = errs.iter().sum::<f64>() / errs.len() as f64;
    let max = errs.iter().copied().fold(0.0, f64::max);
    (mean, max)
}

/// Learned PSM reconstructs the measures of its own codebook policies. With `K <= d + 1`
/// codes the affine model is exact (error < 1e-6 per code) and the tables sit at a
/// stationary point of the reference loss (its gradient vanishes); with the quick profile's
/// `K = 128 > d + 1` codes the error is the rank-50 truncation (measured 0.48 mean; bound 0.55).
#[test]
fn learned_psm_reconstructs_its_codebook_measures() {
    let (env, data) = setup();
    let c = ctx(&env, &data);
    let rep = fit_psm(&c, 32);
    let (mean, max) = codebook_error(&env, rep);
    println!("K = 32: codebook measure error mean {mean:.2e} max {max:.2e}");
    assert!(max < 1e-6, "K = 32: max error {max}");
    assert!(rep.code_violation < 1e-6);
    // Stationary point of the loss (targets = the tables): gradients vanish.
    let nf = rep.free.len();
    let mut index = vec![usize::MAX; env.n_states()];
    for (i, &s) in rep.free.iter().enumerate() {
        index[s] = i;
    }
    let next_col: Vec<usize> = (0..nf * N_ACTIONS)
        .map(|i| {
            index[data
                .sole_next(rep.free[i / N_ACTIONS], i % N_ACTIONS)
                .unwrap()]
        })
        .collect();
    let next_row: Vec<Vec<usize>> = rep
        .codes
        .iter()
        .map(|&z| {
            next_col
                .iter()
                .map(|&j| j * N_ACTIONS + psm::code_action(z, rep.free[j]))
                .collect()
        })
        .collect();
    let (_, dphi, db, dw) = psm::psm_loss(
        &rep.phi,
        &rep.b,
        &rep.code_w,
        &rep.code_w,
        &rep.phi,
        &rep.b,
        &next_col,
        &next_row,
        &rep.rho,
        0.99,
    );
    let gmax = db
        .iter()
        .copied()
        .chain(flat(&dphi))
        .chain(flat(&dw))
        .fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(gmax < 1e-9, "loss gradient at the fit: {gmax}");

    let rep = fit_psm(&c, quick_codes());
    let (mean, max) = codebook_error(&env, rep);
    println!(
        "K = {}: codebook measure error mean {mean:.3} max {max:.3}",
        quick_codes()
    );
    assert!(mean < 0.55, "K = {}: mean error {mean}", quick_codes());
}

/// Learned PSM's program: row generation reaches the full program's optimum, the optimum is
/// at least every (feasible) code's objective, and `w*` satisfies the constraints.
#[test]
fn learned_psm_lp_rowgen_agrees_and_beats_every_code() {
    let (env, data) = setup();
    let c = ctx(&env, &data);
    let goal = tasks::goal_suite(&env).tasks[20].clone();
    let rni = tasks::rni_suite(&env, tasks::RNI_TASKS, tasks::RNI_SEED).tasks[0].clone();
    // One task per codebook: the full program (the reference) is the costly solve.
    for (codes, sample) in [(32, vec![&goal]), (quick_codes(), vec![&rni])] {
        let rep = fit_psm(&c, codes);
        for t in sample {
            let full = rep.solve(&t.reward, false).unwrap();
            let rg = rep.solve(&t.reward, true).unwrap();
            assert!(
                (full.value - rg.value).abs() < 1e-5 * (1.0 + full.value.abs()),
                "{}: full {} vs row generation {} ({} rounds, {} rows)",
                t.name,
                full.value,
                rg.value,
                rg.rounds,
                rg.rows_used
            );
            assert!(rg.max_violation < 1e-6 + rep.slack);
            let norm = rg.w.iter().map(|x| x * x).sum::<f64>().sqrt();
            assert!(norm <= rep.radius * (1.0 + 1e-6));
            if codes <= rep.d + 1 {
                // Every code is feasible, so the optimum is at least each code's objective.
                let (cvec, _) = rep.program_parts(&t.reward);
                for k in 0..codes {
                    let v: f64 = rep
                        .code_weights(k)
                        .iter()
                        .zip(&cvec)
                        .map(|(a, b)| a * b)
                        .sum();
                    assert!(
                        v <= rg.value + 1e-6 * (1.0 + v.abs()),
                        "code {k}: {v} > {}",
                        rg.value
                    );
                }
            }
            println!(
                "K = {codes} {}: rowgen {} rounds {} rows of {}",
                t.name,
                rg.rounds,
                rg.rows_used,
                rep.lp_rows.len()
            );
        }
    }
}

use urlab::contract::{LatentPolicies, Representation};
use urlab::infer::{Inference, ff};

/// `J_hat` of an `Inferred` (its own policy and predicted measure).
fn inferred_return(inf: &urlab::contract::Inferred, task: &tasks::Task, free: &[usize]) -> f64 {
    let q = exact::q_from_measure(inf.predicted_measure.as_ref().unwrap(), &task.reward);
    free.iter()
        .map(|&s| {
            (0..N_ACTIONS)
                .map(|a| inf.policy[(s, a)] * q[(s, a)])
                .sum::<f64>()
        })
        .sum::<f64>()
        / free.len() as f64
}

/// A latent family whose predicted measure is `(1 + z_0) M_unif` while its policy is always
/// uniform: the predicted return grows with `z_0`, the true return never changes.
struct Scaled {
    m: Mat<f64>,
    n: usize,
}
impl Representation for Scaled {
    fn latent(&self) -> Option<&dyn LatentPolicies> {
        Some(self)
    }
}
impl LatentPolicies for Scaled {
    fn dim(&self) -> usize {
        2
    }
    fn infer_z(&self, _: &tasks::Task, _: &Context) -> urlab::error::Result<Vec<f64>> {
        Ok(vec![0.0, 1.0])
    }
    fn policy(&self, _: &[f64], _: &tasks::Task) -> policy::Policy {
        Mat::from_fn(self.n, N_ACTIONS, |_, _| 1.0 / N_ACTIONS as f64)
    }
    fn predicted_measure(&self, z: &[f64]) -> Mat<f64> {
        Mat::from_fn(self.m.nrows(), self.m.ncols(), |i, j| {
            (1.0 + z[0]) * self.m[(i, j)]
        })
    }
}

/// `ff` is scored by the predicted return: on a family where only the predicted return can
/// change it moves `z` to raise it; and on learned PSM it never lowers the predicted return
/// of the starting latent (the LP's `w*`).
#[test]
fn ff_maximises_the_predicted_return_and_never_lowers_it() {
    let (env, data) = setup();
    let profile = Profile::quick();
    let c = ctx(&env, &data);
    let free = env.free_states();
    let goal = tasks::goal_suite(&env).tasks[20].clone();
    let ff = ff::Ff::new(profile.section::<urlab::infer::ff::FfParams>("ff").unwrap()).unwrap();
    let mock = Scaled {
        m: exact::successor_measure(&env, &policy::uniform(&env), 0.99).unwrap(),
        n: env.n_states(),
    };
    let start = mock.predicted_return(&[0.0, 1.0], &goal, free);
    let inf = ff.prepare(&mock, &c).unwrap().infer(&goal, &c).unwrap();
    let got = inferred_return(&inf, &goal, free);
    assert!(got > start * 1.2, "mock: ff {got} vs start {start}");

    let rep = fit_psm(&c, quick_codes());
    let prepared = ff.prepare(rep, &c).unwrap();
    let rni = tasks::rni_suite(&env, tasks::RNI_TASKS, tasks::RNI_SEED);
    let suite = tasks::goal_suite(&env);
    for t in suite
        .tasks
        .iter()
        .step_by(70)
        .chain(rni.tasks.iter().step_by(50))
    {
        let z0 = rep.infer_z(t, &c).unwrap();
        let start = rep.predicted_return(&z0, t, free);
        let inf = prepared.infer(t, &c).unwrap();
        policy::validate(&env, &inf.policy, "psm+ff").unwrap();
        let got = inferred_return(&inf, t, free);
        assert!(
            got >= start - 1e-9 * (1.0 + start.abs()),
            "{}: ff {got} < start {start}",
            t.name
        );
    }
}

/// FB's predicted return (free rows only, the reward contracted with `B` first) equals the
/// value formed from its whole predicted measure, `mean_free sum_a pi (M_hat r)`, on goal and
/// RNI tasks and prior latents.
#[test]
fn fb_predicted_return_equals_the_one_from_its_whole_measure() {
    use urlab::contract::Learner;
    use urlab::learn::fb;
    let (env, data) = setup();
    let c = ctx(&env, &data);
    let free = env.free_states();
    let rep = fb::FbLearner::new(fb::FbParams {
        hidden: 32,
        steps: 40,
        ..fb::FbParams::default()
    })
    .unwrap()
    .train(&c)
    .unwrap();
    let rep = rep.require_latent().unwrap();
    let rni = tasks::rni_suite(&env, tasks::RNI_TASKS, tasks::RNI_SEED);
    let goals = tasks::goal_suite(&env);
    let mut r = urlab::rng::rng(3, "test/fb_predicted_return");
    for t in goals
        .tasks
        .iter()
        .step_by(17)
        .chain(rni.tasks.iter().step_by(13))
    {
        for z in [rep.infer_z(t, &c).unwrap(), rep.sample_latent(&mut r)] {
            let (pi, m) = rep.policy_and_measure(&z, t);
            let q = exact::q_from_measure(&m, &t.reward);
            let want = free
                .iter()
                .map(|&s| (0..N_ACTIONS).map(|a| pi[(s, a)] * q[(s, a)]).sum::<f64>())
                .sum::<f64>()
                / free.len() as f64;
            let got = rep.predicted_return(&z, t, free);
            assert!(
                (got - want).abs() <= 1e-9 * (1.0 + want.abs()),
                "{}: {got} vs {want}",
                t.name
            );
        }
    }
}

/// Guards PSM's LP and read-out: the same state-only LP over the affine span of the 68 exact
/// optimal goal measures (affine PCA centred at their mean, d = 50) scores 1.0 on the goal
/// tasks (every 23rd of the 68, to keep the suite fast: the optimal measures are dense, so
/// this program has every entry as a row and takes seconds per task; all 68 measured 1.0), so a low learned score comes from the basis, not
/// from the program.
#[test]
fn psm_lp_over_the_optimal_goal_span_solves_every_goal_task() {
    use urlab::learn::psm;
    let (env, data) = setup();
    let gamma = 0.99;
    let table = urlab::data::StateTable::new(&data).unwrap();
    let (free, nf) = (table.free.clone(), table.len());
    let goals = tasks::goal_suite(&env);
    let tables: Vec<Vec<f64>> = goals
        .tasks
        .iter()
        .map(|t| {
            let q = exact::optimal_q(&env, &t.reward, gamma).unwrap();
            let m = exact::successor_measure(&env, &policy::greedy(&q), gamma).unwrap();
            let mut y = vec![0.0; nf * N_ACTIONS * nf];
            for (i, &s) in free.iter().enumerate() {
                for a in 0..N_ACTIONS {
                    for (j, &t) in free.iter().enumerate() {
                        y[(i * N_ACTIONS + a) * nf + j] =
                            (1.0 - gamma) * m[(s * N_ACTIONS + a, t)] / table.rho[j];
                    }
                }
            }
            y
        })
        .collect();
    let (phi, b, w) = psm::affine_pca(&tables, &table.rho, 50, None).unwrap();
    let rep = psm::PsmRep::assemble(
        free,
        env.n_states(),
        phi,
        b,
        w,
        table.rho.clone(),
        gamma,
        Vec::new(),
        0.0,
    )
    .unwrap();
    for t in goals.tasks.iter().step_by(23) {
        let t0 = std::time::Instant::now();
        let sol = rep.solve(&t.reward, true).unwrap();
        println!(
            "{}: LP {:.2} s, {} rounds",
            t.name,
            t0.elapsed().as_secs_f64(),
            sol.rounds
        );
        let m = urlab::contract::LatentPolicies::predicted_measure(&rep, &sol.w);
        let pi = policy::greedy(&exact::q_from_measure(&m, &t.reward));
        let truth = urlab::score::TaskTruth::new(&env, t, gamma).unwrap();
        let acc = urlab::score::accuracy(&env, &pi, &truth);
        assert!(acc > 1.0 - 1e-12, "{}: accuracy {acc}", t.name);
    }
}

/// PSM's learning curve is over the codebook size: each checkpoint is the fit a smaller
/// codebook gives (the first `k` codes are the codes of a `k`-code run on the same seed), up to
/// rounding and the signs of the singular vectors (it comes from the whole codebook's SVD), and
/// the last point is the full fit itself.
#[test]
fn psm_curve_checkpoints_are_the_fits_of_smaller_codebooks() {
    let env = GridWorld::four_room();
    let data = Dataset::full_coverage(&env);
    let c = ctx(&env, &data);
    let quick = quick_codes();
    let full = fit_psm(&c, quick);
    let sizes = psm::curve_codebook_sizes(quick, full.d);
    assert!(!sizes.is_empty() && sizes.iter().all(|&k| k >= full.d && k < quick));
    let points = urlab::contract::Prepared::checkpoints(full);
    let steps: Vec<usize> = points.iter().map(|p| p.0).collect();
    let mut expected = sizes.clone();
    expected.push(quick);
    assert_eq!(steps, expected);
    let k = sizes[0];
    let small = psm::PsmLearner::new(psm::PsmParams {
        codes: k,
        ..psm::PsmParams::default()
    })
    .unwrap()
    .fit(&c)
    .unwrap();
    let (_, snap) = full.checkpoints.iter().find(|p| p.0 == k).unwrap();
    assert_eq!(snap.codes, small.codes);
    assert_eq!(snap.b, small.b);
    let (rows, scale) = (small.phi.nrows(), small.phi.norm_max());
    let mut diff = 0.0f64;
    for c in 0..small.d {
        let dot: f64 = (0..rows)
            .map(|r| snap.phi[(r, c)] * small.phi[(r, c)])
            .sum();
        let sign = if dot < 0.0 { -1.0 } else { 1.0 };
        for r in 0..rows {
            diff = diff.max((snap.phi[(r, c)] - sign * small.phi[(r, c)]).abs());
        }
    }
    assert!(
        diff <= 1e-9 * scale,
        "checkpoint phi differs from the {k}-code fit by {diff} (largest entry {scale})"
    );
}

// --- PSM on partial, counted, stochastic datasets (module doc, "Unseen pairs") ---

use urlab::data::{DataKind, DataParams};
use urlab::env::Slip;

/// The quick profile's PSM parameters with `codes` codes.
fn psm_params(codes: usize) -> psm::PsmParams {
    psm::PsmParams {
        codes,
        ..Profile::quick().section::<psm::PsmParams>("psm").unwrap()
    }
}

fn random_walk(env: &GridWorld, size: usize, seed: u64) -> Dataset {
    DataParams {
        kind: DataKind::RandomWalk,
        size,
        episode_len: 20,
        ..DataParams::default()
    }
    .collect(env, seed, common::GAMMA, None)
    .unwrap()
}

/// On a state-complete dataset the counted model's fit is the state-major fit: the same
/// centre and the same code reconstructions `phi w(z) + b` (up to rounding; the fits differ
/// only in floating-point order), so the generalisation reduces to the published path.
#[test]
fn psm_counted_fit_equals_the_state_major_fit_on_full_data() {
    let env = GridWorld::four_room();
    let data = Dataset::full_coverage(&env);
    let c = ctx(&env, &data);
    let learner = psm::PsmLearner::new(psm_params(64)).unwrap();
    let a = learner.fit(&c).unwrap();
    let b = learner.fit_counted(&c).unwrap();
    assert_eq!(a.free, b.free);
    assert!(b.unseen.is_empty());
    let db =
        a.b.iter()
            .zip(&b.b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
    assert!(db < 1e-9, "centre differs by {db}");
    for k in [0, 17, 63] {
        let ma = LatentPolicies::predicted_measure(&a, &a.code_weights(k));
        let mb = LatentPolicies::predicted_measure(&b, &b.code_weights(k));
        let e = exact::measure_error(&env, &mb, &ma);
        assert!(e < 1e-8, "code {k}: relative difference {e}");
    }
    assert!((a.final_loss - b.final_loss).abs() < 1e-9 * a.final_loss.abs().max(1.0));
}

/// PSM trains on a 100-transition random walk and on the full dataset without the left
/// action: its policies are distributions that never take an unseen action where a seen one
/// exists, and unseen pairs are never rows of the inference program.
#[test]
fn psm_trains_on_a_short_random_walk_and_without_the_left_action() {
    let env = GridWorld::four_room();
    let walk = random_walk(&env, 100, 3);
    let no_left = Dataset::full_coverage(&env).without_action(3);
    let goals = tasks::goal_suite(&env).subset(3);
    for data in [&walk, &no_left] {
        assert!(!data.is_state_complete());
        let c = ctx(&env, data);
        let rep = psm::PsmLearner::new(psm_params(64))
            .unwrap()
            .fit(&c)
            .unwrap();
        assert!(rep.final_loss.is_finite());
        assert!(!rep.unseen.is_empty());
        let nf = rep.free.len();
        for &r in &rep.lp_rows {
            let (s, a) = (rep.free[r / nf / N_ACTIONS], (r / nf) % N_ACTIONS);
            assert!(data.seen(s, a), "unseen pair ({s}, {a}) is a program row");
        }
        for t in &goals.tasks {
            let inferred = urlab::contract::Prepared::infer(&rep, t, &c).unwrap();
            policy::validate(&env, &inferred.policy, "psm").unwrap();
            for &(s, a) in &rep.unseen {
                assert_eq!(inferred.policy[(s, a)], 0.0, "takes unseen ({s}, {a})");
            }
        }
    }
}

/// Under sps1999 slip with a large random walk (20,000 transitions, stochastic rows), PSM's
/// predicted measure has a finite error against the exact measure of its policy and its goal
/// accuracy is far above the uniform policy's.
#[test]
fn psm_on_a_stochastic_random_walk_beats_the_uniform_policy() {
    let env = GridWorld::four_room().with_slip(Slip::Sps1999).unwrap();
    let data = random_walk(&env, 20_000, 1);
    assert!(!data.is_state_complete());
    let c = ctx(&env, &data);
    let rep = psm::PsmLearner::new(psm_params(64))
        .unwrap()
        .fit(&c)
        .unwrap();
    let goals = tasks::goal_suite(&env).subset(4);
    let uniform = policy::uniform(&env);
    let (mut acc, mut acc_u) = (0.0, 0.0);
    for t in &goals.tasks {
        let inferred = urlab::contract::Prepared::infer(&rep, t, &c).unwrap();
        let truth = urlab::score::TaskTruth::new(&env, t, common::GAMMA).unwrap();
        let m = exact::successor_measure(&env, &inferred.policy, common::GAMMA).unwrap();
        let e = exact::measure_error(&env, inferred.predicted_measure.as_ref().unwrap(), &m);
        assert!(e.is_finite(), "{}: measure error {e}", t.name);
        acc += urlab::score::accuracy(&env, &inferred.policy, &truth);
        acc_u += urlab::score::accuracy(&env, &uniform, &truth);
    }
    let n = goals.tasks.len() as f64;
    println!(
        "sps1999 walk 20000: psm accuracy {:.3}, uniform {:.3}",
        acc / n,
        acc_u / n
    );
    assert!(
        acc / n > acc_u / n + 0.3,
        "psm {} vs uniform {}",
        acc / n,
        acc_u / n
    );
}

/// PSM's per-task scorer (`LatentPolicies::return_scorer`, the reward contracted with `phi`
/// and `b` once) gives `predicted_return` (from the whole measure) for the LP's latent and
/// for codebook codes, on goal and RNI tasks; it depends on the task.
#[test]
fn psm_return_scorer_equals_the_predicted_return() {
    use urlab::contract::LatentPolicies;
    let (env, data) = setup();
    let c = ctx(&env, &data);
    let rep = fit_psm(&c, 32);
    let free = env.free_states();
    let rni = tasks::rni_suite(&env, tasks::RNI_TASKS, tasks::RNI_SEED);
    let goals = tasks::goal_suite(&env);
    let mut seen = Vec::new();
    for t in goals
        .tasks
        .iter()
        .step_by(17)
        .chain(rni.tasks.iter().step_by(13))
    {
        let score = rep.return_scorer(t, free);
        for z in [rep.infer_z(t, &c).unwrap(), rep.code_weights(3)] {
            let want = rep.predicted_return(&z, t, free);
            let got = score(&z);
            assert!(
                (got - want).abs() <= 1e-9 * (1.0 + want.abs()),
                "{}: {got} vs {want}",
                t.name
            );
            seen.push(got);
        }
    }
    assert!(seen.windows(2).any(|w| (w[0] - w[1]).abs() > 1e-6));
}
