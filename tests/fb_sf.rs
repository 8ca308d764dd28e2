//! Tests of FB (`learn::fb`) and the generic `sf` phase (`infer::sf`) against `exact`.

use faer::Mat;
use urlab::data::Dataset;
use urlab::env::{GridWorld, N_ACTIONS};
use urlab::exact;
use urlab::learn::{Context, Learner, fb};
use urlab::profile::Profile;
use urlab::score;
use urlab::tasks;

fn setup() -> (GridWorld, Dataset) {
    let env = GridWorld::four_room();
    let data = Dataset::full_coverage(&env);
    (env, data)
}

#[test]
#[ignore]
fn diag_fb() {
    let (env, data) = setup();
    let profile = Profile::quick();
    let gamma: f64 = std::env::var("FB_GAMMA")
        .ok()
        .map(|v| v.parse().unwrap())
        .unwrap_or(0.99);
    let c = Context {
        env: &env,
        data: &data,
        gamma,
        profile: &profile,
        seed: 5,
    };
    let t0 = std::time::Instant::now();
    let mut p = profile.fb.clone();
    let ev = |k: &str| std::env::var(k).ok();
    if let Some(v) = ev("FB_STEPS") {
        p.steps = v.parse().unwrap();
    }
    if let Some(v) = ev("FB_BATCH") {
        p.batch = v.parse().unwrap();
    }
    if let Some(v) = ev("FB_HIDDEN") {
        p.hidden = v.parse().unwrap();
    }
    if let Some(v) = ev("FB_D") {
        p.d = v.parse().unwrap();
    }
    if let Some(v) = ev("FB_LR") {
        p.lr = v.parse().unwrap();
    }
    if let Some(v) = ev("FB_TAU") {
        p.tau = v.parse().unwrap();
    }
    if let Some(v) = ev("FB_MIX") {
        p.mix_ratio = v.parse().unwrap();
    }
    if let Some(v) = ev("FB_LAYERS") {
        p.layers = v.parse().unwrap();
    }
    if let Some(v) = ev("FB_ORTHO") {
        p.ortho_coef = v.parse().unwrap();
    }
    println!("{p:?}");
    let rep = fb::FbLearner::new(p).unwrap().train(&c).unwrap();
    println!("train {:?} diag {:?}", t0.elapsed(), rep.diagnostics());
    let l = rep.latent().unwrap();
    {
        let b = rep.features().unwrap().phi();
        let fr = env.free_states();
        let mut mc = 0.0;
        let mut cnt = 0.0;
        for &i in fr {
            for &j in fr {
                if i < j {
                    let dot: f64 = (0..b.ncols()).map(|t| b[(i, t)] * b[(j, t)]).sum();
                    mc += (dot / b.ncols() as f64).abs();
                    cnt += 1.0;
                }
            }
        }
        let mean: Vec<f64> = (0..b.ncols())
            .map(|t| fr.iter().map(|&s| b[(s, t)]).sum::<f64>() / 68.0)
            .collect();
        println!(
            "B mean |cos| {:.3}  |mean B|^2/d {:.3}",
            mc / cnt,
            mean.iter().map(|x| x * x).sum::<f64>() / b.ncols() as f64
        );
    }
    let suite = tasks::goal_suite(&env);
    let mut acc = 0.0;
    for (k, t) in suite.tasks.iter().enumerate().step_by(9) {
        let z = l.infer_z(t, &c).unwrap();
        let pi = l.policy(&z, t);
        let m = l.predicted_measure(&z);
        let me = exact::successor_measure(&env, &pi, gamma).unwrap();
        let err = exact::measure_error(&env, &m, &me);
        let truth = score::TaskTruth::new(&env, t, gamma).unwrap();
        let a = score::accuracy(&env, &pi, &truth);
        acc += a;
        let (mut pn, mut en, mut dot) = (0.0, 0.0, 0.0);
        let mut rs = 0.0;
        for &s in env.free_states() {
            for a in 0..N_ACTIONS {
                let r = s * N_ACTIONS + a;
                for &u in env.free_states() {
                    pn += m[(r, u)] * m[(r, u)];
                    en += me[(r, u)] * me[(r, u)];
                    dot += m[(r, u)] * me[(r, u)];
                    rs += m[(r, u)];
                }
            }
        }
        println!(
            "task {k} acc {a:.3} err {err:.3} |pred| {:.3} |exact| {:.3} cos {:.3} mean rowsum {:.2}",
            pn.sqrt(),
            en.sqrt(),
            dot / (pn.sqrt() * en.sqrt()),
            rs / (68.0 * 5.0)
        );
    }
    let _ = Mat::<f64>::zeros(1, 1);
    println!("acc mean {}", acc / 8.0);
}

/// A test representation exposing fixed features (e.g. the 121x121 identity).
struct Fixed(Mat<f64>, urlab::learn::Cumulant);
impl urlab::learn::Representation for Fixed {
    fn features(&self) -> Option<&dyn urlab::learn::StateFeatures> {
        Some(self)
    }
}
impl urlab::learn::StateFeatures for Fixed {
    fn phi(&self) -> &Mat<f64> {
        &self.0
    }
    fn cumulant(&self) -> urlab::learn::Cumulant {
        self.1
    }
}

#[test]
#[ignore]
fn diag_sf() {
    use urlab::infer::Inference;
    let (env, data) = setup();
    let profile = Profile::quick();
    let gamma: f64 = std::env::var("FB_GAMMA")
        .ok()
        .map(|v| v.parse().unwrap())
        .unwrap_or(0.99);
    let c = Context {
        env: &env,
        data: &data,
        gamma,
        profile: &profile,
        seed: 5,
    };
    let mut p = profile.sf.clone();
    let ev = |k: &str| std::env::var(k).ok();
    if let Some(v) = ev("FB_STEPS") {
        p.steps = v.parse().unwrap();
    }
    if let Some(v) = ev("FB_BATCH") {
        p.batch = v.parse().unwrap();
    }
    if let Some(v) = ev("FB_HIDDEN") {
        p.hidden = v.parse().unwrap();
    }
    if let Some(v) = ev("FB_LR") {
        p.lr = v.parse().unwrap();
    }
    if let Some(v) = ev("FB_TAU") {
        p.tau = v.parse().unwrap();
    }
    if let Some(v) = ev("FB_MIX") {
        p.mix_ratio = v.parse().unwrap();
    }
    println!("{p:?}");
    let n = env.n_states();
    let rep = Fixed(
        Mat::from_fn(n, n, |i, j| if i == j { 1.0 } else { 0.0 }),
        urlab::learn::Cumulant::Next,
    );
    let t0 = std::time::Instant::now();
    let sf = urlab::infer::sf::Sf::new(p).unwrap();
    let prep = sf.prepare(&rep, &c).unwrap();
    println!("prepare {:?}", t0.elapsed());
    let suite = tasks::goal_suite(&env);
    {
        let raw = urlab::infer::sf::train_sf(&rep.0, rep.1, &c, &sf.params).unwrap();
        for t in suite.tasks.iter().step_by(20) {
            let z = fb::to_sphere(&raw.z_of(&t.reward).unwrap());
            let pi = raw.psi.policy(&z);
            let psi = raw.successor_features(&z, gamma);
            let m = exact::successor_measure(&env, &pi, gamma).unwrap();
            // one-hot phi: psi == M (columns = states)
            let err = exact::measure_error(&env, &psi, &m);
            let g = t.goal.unwrap();
            let truth = score::TaskTruth::new(&env, t, gamma).unwrap();
            println!(
                "goal {g} psi-vs-M err {err:.3} acc {:.3}",
                score::accuracy(&env, &pi, &truth)
            );
            for &s in env.free_states().iter().step_by(17) {
                let row: Vec<String> = (0..N_ACTIONS)
                    .map(|a| {
                        format!(
                            "{:.2}/{:.2}/{:.2}",
                            psi[(s * N_ACTIONS + a, g)],
                            m[(s * N_ACTIONS + a, g)],
                            truth.q_star[(s, a)]
                        )
                    })
                    .collect();
                println!("  s {s}: {}", row.join(" "));
            }
        }
    }
    let mut acc = 0.0;
    for (k, t) in suite.tasks.iter().enumerate().step_by(9) {
        let inf = prep.infer(t, &c).unwrap();
        let truth = score::TaskTruth::new(&env, t, gamma).unwrap();
        let a = score::accuracy(&env, &inf.policy, &truth);
        acc += a;
        println!("task {k} acc {a:.3}");
    }
    println!("acc mean {}", acc / 8.0);
}
