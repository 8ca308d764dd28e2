//! Tests of FB (`learn::fb`) and the generic `sf` phase (`infer::sf`) against `exact`:
//! gradchecks of the hand-written losses, FB's predicted measure against the exact `M^pi` of
//! its own policy, `sf` over one-hot features (where successor features are exact FB:
//! `psi = M phi`), and the least-squares `z` of both cumulants. Release, small budgets.
//! Tuning probes live in `examples/tune_sm.rs`.

mod common;
use common::{flat, identity, pseudo, setup, unflat};
use urlab::profile::FromParams;

use faer::Mat;
use urlab::contract::{Cumulant, Learner};
use urlab::env::N_ACTIONS;
use urlab::exact;
use urlab::infer::sf;
use urlab::learn::fb;
use urlab::nn::gradcheck::check_gradient;
use urlab::profile::Profile;
use urlab::score;
use urlab::tasks;

/// Gradcheck of an FB-style loss of two `n x d` head matrices and the `m x d` pre-normalisation
/// `B` outputs `y`, through the `sqrt(d)` normalisation (`loss_of` returns the loss and its
/// gradients w.r.t. both heads and the normalised `B` rows).
fn fb_gradcheck(
    f1: &Mat<f64>,
    f2: &Mat<f64>,
    y: &Mat<f64>,
    loss_of: impl Fn(&Mat<f64>, &Mat<f64>, &Mat<f64>) -> (f64, Vec<Mat<f64>>, Mat<f64>),
) -> urlab::nn::gradcheck::GradCheck {
    let (n, m, d) = (f1.nrows(), y.nrows(), f1.ncols());
    let (_, dfs, db) = loss_of(f1, f2, y);
    let dy = urlab::numerics::measure_loss::normalise_rows_backward(y, &db);
    let mut x = flat(f1);
    x.extend(flat(f2));
    x.extend(flat(y));
    let mut g = flat(&dfs[0]);
    g.extend(flat(&dfs[1]));
    g.extend(flat(&dy));
    let k = n * d;
    check_gradient(
        |v| {
            loss_of(
                &unflat(&v[..k], n, d),
                &unflat(&v[k..2 * k], n, d),
                &unflat(&v[2 * k..], m, d),
            )
            .0
        },
        &x,
        &g,
        1e-5,
        1e-6,
    )
}

/// Gradcheck of the training loss `fb_loss_weighted` (both pair estimators, a diagonal weight
/// other than 1) through the `sqrt(d)` normalisation of `B`.
#[test]
fn fb_weighted_loss_gradients_pass_gradcheck() {
    let (n, d) = (6, 4);
    for all_pairs in [false, true] {
        let f1 = pseudo(n, d, 1);
        let f2 = pseudo(n, d, 2);
        let y = pseudo(n, d, 3);
        let t = pseudo(n, n, 4);
        let loss_of = |f1: &Mat<f64>, f2: &Mat<f64>, y: &Mat<f64>| {
            let (l, dfs, db) = fb::fb_loss_weighted(
                [f1, f2],
                &urlab::numerics::measure_loss::normalise_rows(y),
                &t,
                0.9,
                0.1,
                0.7,
                all_pairs,
            );
            (l, dfs.to_vec(), db)
        };
        let rep = fb_gradcheck(&f1, &f2, &y, loss_of);
        assert!(rep.passed(), "all_pairs {all_pairs}: {rep}");
    }
}

/// Gradcheck of the state-major sweep loss `numerics::measure_loss::sweep_loss` (two heads) (cell weights `rho`, a diagonal
/// weight other than 1) plus the `rho`-weighted `ortho_loss`, through the `sqrt(d)`
/// normalisation of `B`.
#[test]
fn fb_sweep_and_ortho_losses_pass_gradcheck() {
    let (n, m, d) = (7, 4, 3);
    let f1 = pseudo(n, d, 1);
    let f2 = pseudo(n, d, 2);
    let y = pseudo(m, d, 3);
    let t = pseudo(n, m, 4);
    let rho = [0.1, 0.2, 0.3, 0.4];
    let next = [0, 1, 2, 3, 0, 2, 1];
    let loss_of = |f1: &Mat<f64>, f2: &Mat<f64>, y: &Mat<f64>| {
        let b = urlab::numerics::measure_loss::normalise_rows(y);
        let (l, dfs, db) =
            urlab::numerics::measure_loss::sweep_loss(&[f1, f2], &b, &t, &rho, &next, 0.9, 0.1);
        let (lo, dbo) = urlab::numerics::measure_loss::ortho_loss(&b, &rho, 0.3);
        (l + lo, dfs, db + dbo)
    };
    let rep = fb_gradcheck(&f1, &f2, &y, loss_of);
    assert!(rep.passed(), "{rep}");
}

/// On a full-coverage table with uniform `rho` and every cell reached equally often, the sweep
/// loss of one latent equals the all-pairs full-batch loss over the same transitions.
#[test]
fn fb_sweep_loss_is_the_full_batch_loss_over_the_table() {
    let (_, data) = setup();
    let table = urlab::data::StateTable::new(&data).unwrap();
    let (nf, d) = (table.len(), 3);
    let rows = nf * N_ACTIONS;
    let f1 = pseudo(rows, d, 5);
    let f2 = pseudo(rows, d, 6);
    let bcells = urlab::numerics::measure_loss::normalise_rows(&pseudo(nf, d, 7));
    let t = pseudo(rows, nf, 8);
    let (sweep, ..) = urlab::numerics::measure_loss::sweep_loss(
        &[&f1, &f2],
        &bcells,
        &t,
        &table.rho,
        &table.next,
        0.95,
        0.05,
    );
    // Full batch: row r = (free i, action a) is the transition to next[r]; B rows at s'_j.
    let bt = Mat::from_fn(rows, d, |j, c| bcells[(table.next[j], c)]);
    let tt = Mat::from_fn(rows, rows, |i, j| t[(i, table.next[j])]);
    let (full, ..) = fb::fb_loss_weighted([&f1, &f2], &bt, &tt, 0.95, 0.05, 0.0, true);
    assert!(
        (sweep - full).abs() < 1e-10 * (1.0 + full.abs()),
        "{sweep} vs {full}"
    );
}

/// The documented training discount, checked on the tuning suites (`tasks/tuning/`, which
/// share no task with the tables): the policies optimal at `train_gamma = 0.95` (uniform over
/// their optimal actions) are optimal at the scoring discount 0.99 on at least 99.9% of
/// (task, state) pairs, on each suite's own map.
#[test]
fn train_gamma_optimal_policies_are_optimal_at_the_scoring_gamma() {
    let tg = fb::FbParams::default().train_gamma.unwrap();
    assert_eq!(Some(tg), sf::SfParams::default().train_gamma);
    for (env, suite) in
        urlab::lab::tuning::tuning_suites(std::path::Path::new("tasks/tuning")).unwrap()
    {
        let mut acc = 0.0;
        for t in &suite.tasks {
            let pi = urlab::ceiling::optimal_policy(&env, &t.reward, tg).unwrap();
            let truth = score::TaskTruth::new(&env, t, 0.99).unwrap();
            acc += score::accuracy(&env, &pi, &truth);
        }
        let acc = acc / suite.tasks.len() as f64;
        println!(
            "{}: optimal at {tg}, accuracy at 0.99 = {acc:.5}",
            suite.name
        );
        assert!(acc >= 0.999, "{}: {acc}", suite.name);
    }
}

/// A test representation exposing fixed features (e.g. the 121x121 identity).
struct Fixed(Mat<f64>, Cumulant);
impl urlab::contract::Representation for Fixed {
    fn features(&self) -> Option<&dyn urlab::contract::StateFeatures> {
        Some(self)
    }
}
impl urlab::contract::StateFeatures for Fixed {
    fn phi(&self) -> &Mat<f64> {
        &self.0
    }
    fn cumulant(&self) -> Cumulant {
        self.1
    }
}

/// `sf`'s least squares over dataset transitions: with cumulant `phi(s')` it recovers `z`
/// exactly when `r = phi z`; with `phi(s') - phi(s)` the design rows are the differences and
/// `z` satisfies the normal equations `D^T (D z - r) = 0`.
#[test]
fn sf_regression_is_exact_least_squares_for_both_cumulants() {
    let (env, data) = setup();
    let profile = Profile::quick();
    let c = common::context(&env, &data, common::GAMMA, 1);
    let p = sf::SfParams {
        steps: 1,
        hidden: 8,
        batch: 8,
        ..profile.section::<urlab::infer::sf::SfParams>("sf").unwrap()
    };
    let (phi, _) = urlab::learn::pvf::laplacian_features(&data, 10).unwrap();
    let zt: Vec<f64> = (0..10).map(|k| (k as f64 - 4.5) / 3.0).collect();
    let prep = sf::train_sf(&phi, Cumulant::Next, &c, &p).unwrap();
    // `train_sf` rescales phi by one constant; r = phi_scaled z.
    let r: Vec<f64> = (0..env.n_states())
        .map(|s| (0..10).map(|k| prep.phi[(s, k)] * zt[k]).sum())
        .collect();
    let z = prep.z_of(&r).unwrap();
    for k in 0..10 {
        assert!((z[k] - zt[k]).abs() < 1e-8, "z[{k}] {} vs {}", z[k], zt[k]);
    }
    let prep = sf::train_sf(&phi, Cumulant::Difference, &c, &p).unwrap();
    for (i, t) in data.transitions.iter().enumerate() {
        for k in 0..10 {
            let want = prep.phi[(t.next, k)] - prep.phi[(t.s, k)];
            assert!((prep.design[(i, k)] - want).abs() < 1e-12);
        }
    }
    let goal = tasks::goal_suite(&env).tasks[30].clone();
    let z = prep.z_of(&goal.reward).unwrap();
    let resid: Vec<f64> = data
        .transitions
        .iter()
        .enumerate()
        .map(|(i, t)| {
            (0..10).map(|k| prep.design[(i, k)] * z[k]).sum::<f64>() - goal.reward[t.next]
        })
        .collect();
    let mut worst: f64 = 0.0;
    for k in 0..10 {
        let g: f64 = (0..resid.len())
            .map(|i| prep.design[(i, k)] * resid[i])
            .sum();
        worst = worst.max(g.abs());
    }
    assert!(worst < 1e-8, "normal equations violated by {worst}");
    // The fitted reward is not trivially zero.
    assert!(z.iter().any(|x| x.abs() > 1e-6));
}

/// FB with `d` = the number of free cells (enough to represent any measure over them exactly)
/// predicts the exact `M^pi` of its own policy `pi_z` for goal latents `z = E[r B]`, within a
/// relative error measured at 0.25-0.37 on this budget (bound 0.45, against 1.0 for
/// `M_hat = 0`), and its rows sum to `1/(1-gamma)`. On the small two-room map
/// ([`common::two_room`], 16 free cells) so that the exact-capacity fit is cheap; the horizon
/// is short (`gamma = 0.5`) so that the budget reaches the fixed point (at `gamma = 0.99` the
/// one-step TD needs far more target iterations). This pins the measure conversion
/// (`rho / (1-gamma)`), the row index `s*5+a` and the counting of `s_{t+1}`: a wrong factor
/// fails the row sum, a permuted action row or an off-by-one in `t` (counting `s_t`, which
/// keeps the row sum) fails the error bound.
// Both batch layouts, one test each (they run in parallel): state-major sweeps (the default)
// and transition batches; trained at the context's discount (train_gamma unset) so that the
// measure is checked at gamma 0.5.
#[test]
fn fb_predicts_exact_measure_of_its_own_policy_with_sweeps() {
    fb_predicts_exact_measure_of_its_own_policy(5);
}

#[test]
fn fb_predicts_exact_measure_of_its_own_policy_with_transition_batches() {
    fb_predicts_exact_measure_of_its_own_policy(0);
}

fn fb_predicts_exact_measure_of_its_own_policy(sweep_latents: usize) {
    let fx = common::Fixture::on(common::two_room());
    let (env, gamma) = (&fx.env, 0.5);
    let c = fx.ctx_at(gamma, 5);
    let nf = env.free_states().len();
    let p = fb::FbParams {
        d: nf,
        hidden: 128,
        batch: 512,
        steps: 600,
        lr: 1e-3,
        tau: 0.2,
        mix_ratio: 0.5,
        train_gamma: None,
        sweep_latents,
        ..fb::FbParams::default()
    };
    let rep = fb::FbLearner::new(p).unwrap().train(&c).unwrap();
    for (k, err, m) in common::own_policy_measure_errors(rep.latent().unwrap(), &c, gamma) {
        let mut rows = 0.0;
        for &s in env.free_states() {
            for a in 0..N_ACTIONS {
                rows += (0..env.n_states())
                    .map(|j| m[(s * N_ACTIONS + a, j)])
                    .sum::<f64>();
            }
        }
        let mean_row = rows / (nf * N_ACTIONS) as f64;
        println!(
            "sweeps {sweep_latents}, task {k}: measure error {err:.3}, mean row sum {mean_row:.3}"
        );
        assert!(
            err <= 0.45,
            "sweeps {sweep_latents}, task {k}: relative error {err}"
        );
        assert!(
            (mean_row - 1.0 / (1.0 - gamma)).abs() < 0.2,
            "row sum {mean_row}"
        );
    }
}

/// `sf` over one-hot features (the identity over the cells): successor features are then
/// exact FB, `psi = M^{pi_z} phi = M^{pi_z}`, so the learned `psi` is compared with the exact
/// measure of its own greedy policy (measured 0.24-0.39 at this budget, bound 0.5), and on
/// every other goal task the inferred policies beat the uniform policy's accuracy by a wide
/// margin (measured 0.77-0.79 against 0.29). On the small two-room map, one training per test.
#[test]
fn sf_one_hot_is_exact_fb_with_sweeps() {
    sf_one_hot_is_exact_fb(5);
}

#[test]
fn sf_one_hot_is_exact_fb_with_transition_batches() {
    sf_one_hot_is_exact_fb(0);
}

fn sf_one_hot_is_exact_fb(sweep_latents: usize) {
    let fx = common::Fixture::on(common::two_room());
    let (env, gamma) = (&fx.env, 0.5);
    let c = fx.ctx_at(gamma, 5);
    let p = sf::SfParams {
        hidden: 128,
        batch: 512,
        steps: 600,
        lr: 1e-3,
        tau: 0.2,
        mix_ratio: 0.5,
        train_gamma: None,
        sweep_latents,
        // The features themselves (whitening would rotate them, and `psi` with them).
        whiten: false,
        ..sf::SfParams::default()
    };
    let rep = Fixed(identity(env.n_states()), Cumulant::Next);
    // `Sf::prepare` is `train_sf` of the representation's features and its policy for a task
    // is the greedy `pi_z` below: one training serves both checks.
    sf::Sf::new(p.clone()).unwrap();
    let raw = sf::train_sf(&rep.0, rep.1, &c, &p).unwrap();
    let suite = tasks::goal_suite(env);
    let (mut acc, mut acc_u, mut n) = (0.0, 0.0, 0.0);
    for t in suite.tasks.iter().step_by(2) {
        let z = urlab::numerics::forward::to_sphere(&raw.z_of(&t.reward).unwrap());
        let pi = raw.psi.policy(&z);
        let psi = raw.successor_features(&z);
        let m = exact::successor_measure(env, &pi, gamma).unwrap();
        let err = exact::measure_error(env, &psi, &m);
        assert!(err <= 0.5, "goal {:?}: psi vs M error {err}", t.goal);
        let truth = score::TaskTruth::new(env, t, gamma).unwrap();
        acc += score::accuracy(env, &pi, &truth);
        acc_u += score::accuracy(env, &urlab::policy::uniform(env), &truth);
        n += 1.0;
    }
    let (acc, acc_u) = (acc / n, acc_u / n);
    println!("sf one-hot, sweeps {sweep_latents}: accuracy {acc:.3} vs uniform {acc_u:.3}");
    assert!(
        acc >= acc_u + 0.3,
        "sweeps {sweep_latents}: accuracy {acc} vs uniform {acc_u}"
    );
}
