//! Skill, goal-conditioned and controllability families (DIAYN, CSF, HILP, ACRO) on the quick
//! profile with fixed seeds. Nothing is timed.

use urlab::data::Dataset;
use urlab::env::GridWorld;
use urlab::learn::{Caps, Context, Learner};
use urlab::profile::Profile;
use urlab::registry;
use urlab::score::{TaskTruth, accuracy};
use urlab::tasks;

fn setup() -> (GridWorld, Dataset, Profile) {
    let env = GridWorld::four_room();
    let data = Dataset::full_coverage(&env);
    (env, data, Profile::quick())
}

#[test]
fn diayn_discriminates_its_skills_and_search_beats_uniform() {
    let (env, data, profile) = setup();
    let ctx = Context {
        env: &env,
        data: &data,
        gamma: 0.99,
        profile: &profile,
        seed: 7,
    };
    let learner = urlab::learn::diayn::Diayn::new(profile.diayn.clone()).unwrap();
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
    assert_eq!(profile.hilp.expectile, 0.95);
    let ctx = Context {
        env: &env,
        data: &data,
        gamma: 0.99,
        profile: &profile,
        seed: 11,
    };
    let rep = urlab::learn::hilp::Hilp::new(profile.hilp.clone())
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
}

#[test]
fn acro_inverse_model_beats_chance_at_k1() {
    let (env, data, profile) = setup();
    let ctx = Context {
        env: &env,
        data: &data,
        gamma: 0.99,
        profile: &profile,
        seed: 5,
    };
    let rep = urlab::learn::acro::Acro::new(profile.acro.clone())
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
    let ctx = Context {
        env: &env,
        data: &data,
        gamma: 0.99,
        profile: &profile,
        seed: 3,
    };
    let rep = urlab::learn::csf::Csf::new(profile.csf.clone())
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
