//! Skill, goal-conditioned and controllability families (DIAYN, CSF, HILP, ACRO) on the quick
//! profile with fixed seeds. Nothing is timed.

mod common;

use urlab::contract::Learner;
use urlab::data::Dataset;
use urlab::env::GridWorld;
use urlab::nn::gradcheck;
use urlab::params::ParamGuard;
use urlab::profile::FromParams;
use urlab::profile::Profile;
use urlab::score::{TaskTruth, accuracy};
use urlab::tasks;

fn setup() -> (GridWorld, Dataset, Profile) {
    let (env, data) = common::setup();
    (env, data, Profile::quick())
}

#[test]
fn diayn_discriminates_its_skills_and_search_beats_uniform() {
    let (env, data, profile) = setup();
    let ctx = common::context(&env, &data, common::GAMMA, 7);
    let learner = urlab::learn::diayn::Diayn::new(
        profile
            .section::<urlab::learn::diayn::DiaynParams>("diayn")
            .unwrap(),
    )
    .unwrap();
    let rep = learner.train(&ctx).unwrap();
    let diag = rep.diagnostics();
    eprintln!("diayn diagnostics: {diag:?}");
    let acc = diag.iter().find(|(n, _)| n == "disc_accuracy").unwrap().1;
    assert!(
        acc > 0.5,
        "discriminator accuracy {acc} not well above chance 0.1"
    );
    let native = rep.native().unwrap();
    let suite = tasks::goal_suite(&env).subset(12);
    let (mut a_skill, mut a_unif) = (0.0, 0.0);
    for task in &suite.tasks {
        let inf = native.infer(task, &ctx).unwrap();
        urlab::policy::validate(&env, &inf.policy, "diayn").unwrap();
        assert_eq!(inf.trainable_params, 0);
        let truth = TaskTruth::new(&env, task, 0.99).unwrap();
        a_skill += accuracy(&env, &inf.policy, &truth);
        a_unif += accuracy(&env, &urlab::policy::uniform(&env), &truth);
    }
    let n = suite.tasks.len() as f64;
    eprintln!(
        "diayn goal accuracy {} vs uniform {}",
        a_skill / n,
        a_unif / n
    );
    assert!(
        a_skill > a_unif,
        "skill search {a_skill} <= uniform {a_unif}"
    );
}

/// Spearman rank correlation with average ranks for ties.
fn spearman(x: &[f64], y: &[f64]) -> f64 {
    fn ranks(v: &[f64]) -> Vec<f64> {
        let mut idx: Vec<usize> = (0..v.len()).collect();
        idx.sort_by(|&a, &b| v[a].partial_cmp(&v[b]).unwrap());
        let mut r = vec![0.0; v.len()];
        let mut i = 0;
        while i < idx.len() {
            let mut j = i;
            while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
                j += 1;
            }
            for k in i..=j {
                r[idx[k]] = (i + j) as f64 / 2.0;
            }
            i = j + 1;
        }
        r
    }
    let (rx, ry) = (ranks(x), ranks(y));
    let n = x.len() as f64;
    let (mx, my) = (rx.iter().sum::<f64>() / n, ry.iter().sum::<f64>() / n);
    let cov: f64 = rx.iter().zip(&ry).map(|(a, b)| (a - mx) * (b - my)).sum();
    let vx: f64 = rx.iter().map(|a| (a - mx).powi(2)).sum();
    let vy: f64 = ry.iter().map(|b| (b - my).powi(2)).sum();
    cov / (vx * vy).sqrt()
}

#[test]
fn hilp_distances_rank_like_shortest_paths() {
    let (env, data, profile) = setup();
    assert_eq!(
        profile
            .section::<urlab::learn::hilp::HilpParams>("hilp")
            .unwrap()
            .expectile,
        0.95
    );
    let ctx = common::context(&env, &data, common::GAMMA, 11);
    let rep = urlab::learn::hilp::Hilp::new(
        profile
            .section::<urlab::learn::hilp::HilpParams>("hilp")
            .unwrap(),
    )
    .unwrap()
    .train(&ctx)
    .unwrap();
    let phi = rep.features().unwrap().phi();
    let free = env.free_states();
    let (mut learned, mut truth) = (Vec::new(), Vec::new());
    for (i, &s) in free.iter().enumerate() {
        let bfs = env.bfs_distances(s);
        for &g in &free[i + 1..] {
            let d: f64 = (0..phi.ncols())
                .map(|j| (phi[(s, j)] - phi[(g, j)]).powi(2))
                .sum();
            learned.push(d.sqrt());
            truth.push(bfs[g] as f64);
        }
    }
    let rho = spearman(&learned, &truth);
    eprintln!("hilp spearman {rho}");
    assert!(rho >= 0.8, "spearman {rho} < 0.8");

    // The upper expectile approaches the optimal (shortest-path) value; 0.5 estimates the
    // random walk's, whose distances are much longer. Compare with the discounted distance
    // (1 - gamma^d) / (1 - gamma) that -V* equals for reward -1 per step.
    let rel_err = |phi: &faer::Mat<f64>| {
        let (mut e, mut n) = (0.0, 0.0);
        for &s in free {
            let bfs = env.bfs_distances(s);
            for &g in free.iter().filter(|&&g| g != s) {
                let d: f64 = (0..phi.ncols())
                    .map(|j| (phi[(s, j)] - phi[(g, j)]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                let t = (1.0 - 0.99f64.powi(bfs[g] as i32)) / 0.01;
                e += (d - t).abs() / t;
                n += 1.0;
            }
        }
        e / n
    };
    let mut p05 = profile
        .section::<urlab::learn::hilp::HilpParams>("hilp")
        .unwrap();
    p05.expectile = 0.5;
    let rep05 = urlab::learn::hilp::Hilp::new(p05)
        .unwrap()
        .train(&ctx)
        .unwrap();
    let (e95, e05) = (rel_err(phi), rel_err(rep05.features().unwrap().phi()));
    eprintln!("hilp relative error vs shortest path: expectile 0.95 {e95}, 0.5 {e05}");
    assert!(e95 < 0.3 && e95 < e05, "0.95: {e95}, 0.5: {e05}");
}

#[test]
fn acro_inverse_model_beats_chance_at_k1() {
    let (env, data, profile) = setup();
    let ctx = common::context(&env, &data, common::GAMMA, 5);
    let rep = urlab::learn::acro::Acro::new(
        profile
            .section::<urlab::learn::acro::AcroParams>("acro")
            .unwrap(),
    )
    .unwrap()
    .train(&ctx)
    .unwrap();
    let diag = rep.diagnostics();
    eprintln!("acro diagnostics: {diag:?}");
    let acc = diag[0].1;
    let ceiling = diag[1].1;
    assert!(
        acc > 0.2 + 0.25,
        "k=1 inverse accuracy {acc} not well above chance 0.2"
    );
    assert!(acc <= ceiling + 1e-12);
    let phi = rep.features().unwrap().phi();
    assert_eq!(phi.nrows(), env.n_states());
    assert!((0..phi.nrows()).all(|i| (0..phi.ncols()).all(|j| phi[(i, j)].abs() < 1.0)));
}

/// Singular values of `phi` over free states, centred.
fn centred_singular_values(env: &GridWorld, phi: &faer::Mat<f64>) -> Vec<f64> {
    let free = env.free_states();
    let d = phi.ncols();
    let mean: Vec<f64> = (0..d)
        .map(|j| free.iter().map(|&s| phi[(s, j)]).sum::<f64>() / free.len() as f64)
        .collect();
    let c = faer::Mat::from_fn(free.len(), d, |i, j| phi[(free[i], j)] - mean[j]);
    let svd = c.thin_svd().unwrap();
    let sv = svd.S().column_vector();
    (0..sv.nrows()).map(|i| sv[i]).collect()
}

#[test]
fn csf_features_are_not_collapsed() {
    let (env, data, profile) = setup();
    let ctx = common::context(&env, &data, common::GAMMA, 3);
    let rep = urlab::learn::csf::Csf::new(
        profile
            .section::<urlab::learn::csf::CsfParams>("csf")
            .unwrap(),
    )
    .unwrap()
    .train(&ctx)
    .unwrap();
    let phi = rep.features().unwrap().phi();
    let sv = centred_singular_values(&env, phi);
    eprintln!("csf singular values {:?}", &sv[..sv.len().min(6)]);
    assert!(sv[0] > 1e-3, "phi is constant over free states");
    assert!(
        sv[1] >= 0.2 * sv[0],
        "phi nearly one-dimensional: {:?}",
        &sv[..2]
    );
    // Neighbouring cells should be closer in phi than far-apart ones (a spread, not a hash).
    let free = env.free_states();
    let (mut near, mut far, mut nn, mut nf) = (0.0, 0.0, 0, 0);
    for &s in free {
        let bfs = env.bfs_distances(s);
        for &g in free {
            let dist: f64 = (0..phi.ncols())
                .map(|j| (phi[(s, j)] - phi[(g, j)]).powi(2))
                .sum::<f64>()
                .sqrt();
            if bfs[g] == 1 {
                near += dist;
                nn += 1;
            } else if bfs[g] >= 8 {
                far += dist;
                nf += 1;
            }
        }
    }
    let (near, far) = (near / nn as f64, far / nf as f64);
    eprintln!("csf mean phi distance: neighbours {near}, >= 8 steps {far}");
    assert!(far > 1.5 * near, "far {far} vs near {near}");
}

/// A small random `phi` (f64) for gradient checks.
fn random_phi(rows: usize, d: usize, seed: u64) -> faer::Mat<f64> {
    use rand::{RngExt, SeedableRng};
    let mut r = rand::rngs::StdRng::seed_from_u64(seed);
    faer::Mat::from_fn(rows, d, |_, _| r.random_range(-1.0..1.0))
}

#[test]
fn hand_written_loss_gradients_pass_gradcheck() {
    let (eps, tol) = (gradcheck::EPS, gradcheck::TOL);
    // HILP weighted value regression (including a pair with s = g).
    let phi = random_phi(6, 3, 1);
    let (s, g) = (vec![0, 1, 2, 3, 4], vec![5, 1, 0, 2, 2]);
    let q = vec![-1.0, 0.0, -2.5, -0.3, -4.0];
    let w = vec![0.95, 0.05, 0.95, 0.05, 0.95];
    let rep = gradcheck::check_loss(
        |p| urlab::learn::hilp::value_loss(p, &s, &g, &q, &w),
        phi.as_ref(),
        eps,
        tol,
    );
    eprintln!("hilp value_loss {rep}");
    assert!(rep.passed(), "hilp {rep}");

    // CSF contrastive loss (a stay transition included).
    let phi = random_phi(6, 4, 2);
    let (s, t) = (vec![0, 1, 2, 3], vec![1, 1, 5, 4]);
    let z = random_phi(4, 4, 3);
    let zneg = random_phi(7, 4, 4);
    let rep = gradcheck::check_loss(
        |p| urlab::learn::csf::contrastive_loss(p, &s, &t, z.as_ref(), zneg.as_ref(), 5.0),
        phi.as_ref(),
        eps,
        tol,
    );
    eprintln!("csf contrastive_loss {rep}");
    assert!(rep.passed(), "csf {rep}");

    // ACRO inverse loss as a function of the encoder output (gather/scatter through the head).
    let head: urlab::nn::Mlp<f64> = urlab::nn::MlpBuilder::new(&[6, 8, 5]).build(9);
    let phi = random_phi(5, 3, 5);
    let (s, t, a) = (
        vec![0, 1, 2, 3, 0],
        vec![1, 1, 4, 2, 0],
        vec![4, 0, 2, 1, 0],
    );
    let rep = gradcheck::check_loss(
        |p| {
            let mut h = head.clone();
            urlab::learn::acro::inverse_loss(&mut h, p, &s, &t, &a)
        },
        phi.as_ref(),
        eps,
        tol,
    );
    eprintln!("acro inverse_loss {rep}");
    assert!(rep.passed(), "acro {rep}");

    // DIAYN occupancy-weighted discriminator cross-entropy.
    let logits = random_phi(6, 4, 6);
    let wts = faer::Mat::from_fn(6, 4, |i, j| ((i * 4 + j) % 5) as f64 / 60.0);
    let rep = gradcheck::check_loss(
        |l| urlab::learn::diayn::disc_loss(l, wts.as_ref()),
        logits.as_ref(),
        eps,
        tol,
    );
    eprintln!("diayn disc_loss {rep}");
    assert!(rep.passed(), "diayn {rep}");
}

#[test]
fn params_are_validated() {
    let p = Profile::quick();
    let mut d = p
        .section::<urlab::learn::diayn::DiaynParams>("diayn")
        .unwrap();
    d.alpha = 0.0;
    assert!(urlab::learn::diayn::Diayn::new(d).is_err());
    let mut h = p.section::<urlab::learn::hilp::HilpParams>("hilp").unwrap();
    h.expectile = 1.0;
    assert!(urlab::learn::hilp::Hilp::new(h).is_err());
    let mut a = p.section::<urlab::learn::acro::AcroParams>("acro").unwrap();
    a.walk_len = a.k_max - 1;
    assert!(urlab::learn::acro::Acro::new(a).is_err());
    let mut c = p.section::<urlab::learn::csf::CsfParams>("csf").unwrap();
    c.lambda = -1.0;
    assert!(urlab::learn::csf::Csf::new(c).is_err());
    for prof in [
        Profile::quick(),
        Profile::default_profile(),
        Profile::paper(),
    ] {
        prof.section::<urlab::learn::diayn::DiaynParams>("diayn")
            .unwrap()
            .validate()
            .unwrap();
        prof.section::<urlab::learn::hilp::HilpParams>("hilp")
            .unwrap()
            .validate()
            .unwrap();
        prof.section::<urlab::learn::acro::AcroParams>("acro")
            .unwrap()
            .validate()
            .unwrap();
        prof.section::<urlab::learn::csf::CsfParams>("csf")
            .unwrap()
            .validate()
            .unwrap();
    }
}
