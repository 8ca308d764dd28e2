//! VC-FB (`learn::cfb`): gradcheck of the value-conservative penalty, training on a
//! 100-transition random walk, and its predicted measure against the exact `M^pi` of its own
//! policy on the full dataset of a small map (at `gamma = 0.5`, as FB's test in `tests/fb_sf.rs`).

mod common;

use faer::Mat;
use urlab::contract::Learner;
use urlab::data::{DataKind, DataParams};
use urlab::env::N_ACTIONS;
use urlab::learn::cfb::{Cfb, CfbParams};
use urlab::learn::fb::FbParams;
use urlab::nn::gradcheck::check_gradient;
use urlab::numerics::measure_loss::value_conservative_penalty;
use urlab::profile::FromParams;
use urlab::tasks;

#[test]
fn the_penalty_gradient_matches_finite_differences() {
    let (n, na) = (6, N_ACTIONS);
    let q1 = Mat::from_fn(n, na, |i, a| ((i * 7 + a * 3) as f64 * 0.37).sin() * 2.0);
    let q2 = Mat::from_fn(n, na, |i, a| ((i * 5 + a * 11) as f64 * 0.21).cos());
    let acts: Vec<usize> = (0..n).map(|i| (i * 3) % na).collect();
    let (p, g) = value_conservative_penalty(&[q1.clone(), q2.clone()], &acts);
    assert!(p > 0.0, "log-sum-exp exceeds every entry");
    let mut x = common::flat(&q1);
    x.extend(common::flat(&q2));
    let mut gr = common::flat(&g[0]);
    gr.extend(common::flat(&g[1]));
    let k = n * na;
    let check = check_gradient(
        |v| {
            value_conservative_penalty(
                &[
                    common::unflat(&v[..k], n, na),
                    common::unflat(&v[k..], n, na),
                ],
                &acts,
            )
            .0
        },
        &x,
        &gr,
        1e-5,
        1e-6,
    );
    assert!(check.passed(), "{check:?}");
}

#[test]
fn cfb_trains_on_a_100_transition_random_walk() {
    let env = urlab::env::GridWorld::four_room();
    let p = DataParams {
        kind: DataKind::RandomWalk,
        size: 100,
        episode_len: 25,
        ..DataParams::default()
    };
    let data = p.collect(&env, 2, 0.99, None).unwrap();
    let c = common::context(&env, &data, common::GAMMA, 1);
    let fb = FbParams {
        steps: 60,
        hidden: 64,
        ..FbParams::default()
    };
    let rep = Cfb::with_fb(CfbParams::default(), fb)
        .unwrap()
        .train(&c)
        .unwrap();
    let l = rep.latent().unwrap();
    let t = &tasks::goal_suite(&env).tasks[3];
    let z = l.infer_z(t, &c).unwrap();
    let pi = l.policy(&z, t);
    assert!(pi.col_iter().all(|c| c.iter().all(|x| x.is_finite())));
    assert!(Cfb::new(CfbParams { alpha: 0.0 }).is_err());
}

/// VC-FB with `d` = the number of free cells on the small two-room map ([`common::two_room`],
/// as FB's test in `tests/fb_sf.rs`) predicts the exact measure of its own policy at
/// `gamma = 0.5`: relative error measured 0.36-0.40 (bound 0.5, against 1.0 for `M_hat = 0`).
#[test]
fn cfb_predicts_the_exact_measure_of_its_own_policy_on_full_data() {
    let fx = common::Fixture::on(common::two_room());
    let (env, gamma) = (&fx.env, 0.5);
    let c = fx.ctx_at(gamma, 5);
    let nf = env.free_states().len();
    let fb = FbParams {
        d: nf,
        hidden: 128,
        batch: 512,
        steps: 600,
        tau: 0.2,
        mix_ratio: 0.5,
        train_gamma: None,
        ..FbParams::default()
    };
    let rep = Cfb::with_fb(CfbParams { alpha: 0.01 }, fb)
        .unwrap()
        .train(&c)
        .unwrap();
    for (k, err, _) in common::own_policy_measure_errors(rep.latent().unwrap(), &c, gamma) {
        println!("task {k}: measure error {err:.3}");
        assert!(err <= 0.5, "task {k}: relative error {err}");
    }
}
