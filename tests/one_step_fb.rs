//! One-step FB (`learn::one_step_fb`) against the truth: its one-head sweep loss passes the
//! finite-difference check, its learned behaviour measure matches the exact `M^unif`, and its
//! native policy is the exact one-step policy on most (task, state) pairs.

mod common;

use faer::Mat;
use urlab::exact;
use urlab::learn::one_step_fb::{OneStepFbLearner, OneStepFbParams, OneStepFbRep};
use urlab::nn::gradcheck::check_gradient;
use urlab::numerics::measure_loss::{
    normalise_rows, normalise_rows_backward, ortho_loss, sweep_loss,
};
use urlab::policy;
use urlab::profile::FromParams;
use urlab::score::{self, TaskTruth};
use urlab::tasks;

/// The one-head sweep loss (one-step FB's) plus the orthonormality loss, through the
/// normalisation of `B`: hand-written gradients against finite differences.
#[test]
fn one_head_sweep_loss_passes_gradcheck() {
    let (n, m, d) = (6, 4, 3);
    let f = common::pseudo(n, d, 11);
    let y = common::pseudo(m, d, 12);
    let t = common::pseudo(n, m, 13);
    let rho = [0.4, 0.3, 0.2, 0.1];
    let next = [0, 1, 2, 3, 1, 0];
    let loss = |f: &Mat<f64>, y: &Mat<f64>| {
        let b = normalise_rows(y);
        let (l, dfs, db) = sweep_loss(&[f], &b, &t, &rho, &next, 0.8, 0.2);
        let (lo, dbo) = ortho_loss(&b, &rho, 0.05);
        (l + lo, dfs.into_iter().next().unwrap(), db + dbo)
    };
    let (_, df, db) = loss(&f, &y);
    let mut x = common::flat(&f);
    x.extend(common::flat(&y));
    let mut g = common::flat(&df);
    g.extend(common::flat(&normalise_rows_backward(&y, &db)));
    let k = n * d;
    let rep = check_gradient(
        |v| {
            loss(
                &common::unflat(&v[..k], n, d),
                &common::unflat(&v[k..], m, d),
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

/// `d` = the number of free cells (the rank of `M^unif`: one column per free cell).
fn fit(fx: &common::Fixture, gamma: f64, steps: usize) -> OneStepFbRep {
    let params = OneStepFbParams {
        d: fx.env.free_states().len(),
        steps,
        ..fx.profile.section("one-step-fb").unwrap()
    };
    let ctx = fx.ctx_at(gamma, 3);
    OneStepFbLearner::new(params).unwrap().fit(&ctx).unwrap()
}

/// At `gamma = 0.5` (a short horizon a small budget reaches) and `d = 68` (the rank of
/// `M^unif`: one column per free cell), the learned `rho F^T B / (1 - gamma)` is the exact
/// measure of the uniform behaviour. At the default `d = 50` the error is the rank limit
/// (0.37 here; the module doc).
#[test]
fn learned_behaviour_measure_is_the_exact_one() {
    let fx = common::Fixture::four_room();
    let gamma = 0.5;
    let rep = fit(&fx, gamma, 600);
    let exact_m = exact::successor_measure(&fx.env, &policy::uniform(&fx.env), gamma).unwrap();
    let err = exact::measure_error(&fx.env, &rep.behaviour_measure(), &exact_m);
    assert!(err < 0.01, "relative error of the behaviour measure {err}");
    // The learning curve's snapshots: ten evenly spaced steps, the last one the returned
    // representation itself, and the measure error falls along them.
    let steps: Vec<usize> = rep.checkpoints.iter().map(|c| c.0).collect();
    assert_eq!(steps, (1..=10).map(|k| k * 60).collect::<Vec<_>>());
    let (_, last) = rep.checkpoints.last().unwrap();
    assert_eq!(last.f, rep.f);
    assert_eq!(last.b, rep.b);
    let (_, first) = &rep.checkpoints[0];
    let first_err = exact::measure_error(&fx.env, &first.behaviour_measure(), &exact_m);
    assert!(
        first_err > 10.0 * err,
        "the first snapshot (step 60) is already as good as the end: {first_err} vs {err}"
    );
}

/// At the lab's discount, `d` = the free cells, the default 3000 steps, on the small two-room
/// map ([`common::two_room`]): the greedy policy on `F^T z` scores what the exact one-step
/// policy (greedy on `M^unif r`) scores (measured: equal sums, 15.75 of 16, against 5.05 for
/// the uniform policy).
#[test]
fn one_step_policy_matches_the_exact_one_step_policy() {
    let fx = common::Fixture::on(common::two_room());
    let gamma = common::GAMMA;
    let rep = fit(&fx, gamma, 3000);
    let exact_m = exact::successor_measure(&fx.env, &policy::uniform(&fx.env), gamma).unwrap();
    let goal = tasks::goal_suite(&fx.env).subset(8);
    let rni = tasks::rni_suite(&fx.env, 8, tasks::RNI_SEED);
    let (mut learned, mut one_step) = (0.0, 0.0);
    for t in goal.tasks.iter().chain(&rni.tasks) {
        let truth = TaskTruth::new(&fx.env, t, gamma).unwrap();
        let pi = policy::greedy(&rep.q(&rep.z_of(&t.reward)));
        let pi1 = policy::greedy(&exact::q_from_measure(&exact_m, &t.reward));
        learned += score::score(&fx.env, &pi, t, &truth, gamma)
            .unwrap()
            .accuracy;
        one_step += score::score(&fx.env, &pi1, t, &truth, gamma)
            .unwrap()
            .accuracy;
    }
    assert!(
        learned >= 0.98 * one_step,
        "learned {learned} vs exact one-step {one_step} (sum of accuracies over 16 tasks)"
    );
}

/// The registry builds it from its profile section, and a bad key names the section.
#[test]
fn its_profile_section_is_validated() {
    let mut p = urlab::profile::Profile::quick();
    p.set("one-step-fb.tau=2").unwrap();
    let e = urlab::registry::check_profile(&p).unwrap_err().to_string();
    assert!(e.contains("[one-step-fb] tau"), "{e}");
    assert!(urlab::registry::learner("one-step-fb").is_some());
}
