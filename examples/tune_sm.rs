//! Hyper-parameter probe for the successor-measure families on a held-out seed (never one of
//! the table seeds 0..4) and on the tuning suites, which share no task with the tables
//! (`tasks/tuning/`, written by `urlab tasks --tuning`: goal tasks on the three-rooms map, RNI
//! tasks from a disjoint seed range): trains one (learner, inference) pair of the default
//! profile with overrides on each suite's map and prints goal / RNI accuracy (beside the
//! uniform policy's), and the training time. `suites=DIR` reads other suites (`DIR/goal.csv`,
//! `DIR/rni.csv`, optional `DIR/three_rooms.txt`); a table suite is refused by its fingerprint.
//! `log=FILE` appends the run (with its command) as a line of `results/tuning.md`'s table.
//!
//! `cargo run --release --example tune_sm -- ROW SEED [section.key=value ...]`, ROW one of `fb`
//! (FB native), `pvf+sf`, `acro+sf`, `psm+sf`, `fb+ff`, `psm`, `hilp+sf` (any registered
//! `learner+inference`); every other argument is a `--set` override of `urlab reproduce`
//! (`section.key=value`, e.g. `fb.train_gamma=none`, `sf.cumulant=difference`);
//! `profile=quick` (start from the quick profile instead of the default one); `gamma=<g>`
//! (the lab's discount, 0.99 by default).
//!
//! Two diagnostic ROWs print per-task measure errors instead of the tables' accuracy:
//! * `fb-measure`: FB's predicted measure of its own policy against the exact `M^pi` on every
//!   ninth goal task (relative error, norms, cosine, mean row sum), and the mean |cosine|
//!   between the `B` rows and the squared norm of their mean.
//! * `sf-onehot`: the `sf` phase over one-hot features (where `psi = M`): `psi` against the
//!   exact `M^pi` on every twentieth goal task, with sample rows `psi/M/Q*` at the goal.
use faer::Mat;
use std::time::Instant;
use urlab::contract::{Context, Cumulant, Learner, Representation, StateFeatures};
use urlab::data::Dataset;
use urlab::env::{GridWorld, N_ACTIONS};
use urlab::exact;
use urlab::infer::Inference;
use urlab::lab::tuning;
use urlab::learn::fb;
use urlab::profile::{FromParams, Profile};
use urlab::registry;
use urlab::score::{self, TaskTruth};
use urlab::tasks;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (row, seed) = (args[0].clone(), args[1].parse::<u64>().expect("seed"));
    assert!(
        seed >= 4,
        "tune on a held-out seed (>= 4), never a table seed"
    );
    let mut p = Profile::default_profile();
    let mut gamma = 0.99;
    if args[2..].iter().any(|kv| kv == "profile=quick") {
        p = Profile::quick();
    }
    for kv in &args[2..] {
        match kv.split_once('=') {
            Some(("profile", v)) => assert_eq!(v, "quick", "profile=quick is the only alternative"),
            Some(("gamma", v)) => gamma = v.parse().expect("gamma"),
            Some(("suites" | "log", _)) => {}
            _ => p.set(kv).unwrap_or_else(|e| panic!("{e}")),
        }
    }
    let (learner, inference) = row.split_once('+').unwrap_or((row.as_str(), "native"));
    let env = GridWorld::four_room();
    let data = Dataset::full_coverage(&env);
    let ctx = Context {
        env: &env,
        data: &data,
        gamma,
        seed,
    };
    match row.as_str() {
        "fb-measure" => return fb_measure(&ctx, &p),
        "sf-onehot" => return sf_onehot(&ctx, &p),
        _ => {}
    }
    let dir = args[2..]
        .iter()
        .find_map(|kv| kv.strip_prefix("suites="))
        .unwrap_or("tasks/tuning");
    let suites = tuning::tuning_suites(std::path::Path::new(dir)).unwrap_or_else(|e| {
        eprintln!("tune_sm: {e}");
        std::process::exit(2)
    });
    let t0 = Instant::now();
    let mut out = Vec::new();
    let mut train_s = 0.0;
    for (map, suite) in &suites {
        // Each suite is scored on its own map, with the pair trained there.
        let env = map.clone();
        let data = Dataset::full_coverage(&env);
        let ctx = Context {
            env: &env,
            data: &data,
            gamma,
            seed,
        };
        let t_train = Instant::now();
        let l = registry::learner(learner)
            .expect("learner")
            .build(&p)
            .unwrap();
        let rep = l.train(&ctx).unwrap();
        let i = registry::inference(inference)
            .expect("inference")
            .build(&p)
            .unwrap();
        let prep = i.prepare(rep.as_ref(), &ctx).unwrap();
        train_s += t_train.elapsed().as_secs_f64();
        let (mut acc, mut acc_u) = (0.0, 0.0);
        let t1 = Instant::now();
        for t in &suite.tasks {
            let truth = TaskTruth::new(&env, t, gamma).unwrap();
            let inf = match prep.infer(t, &ctx) {
                Ok(inf) => inf,
                // A suite the phase declines (GCRL on RNI tasks) scores NaN, shown as "—".
                Err(urlab::error::Error::OutsideTaskClass(_)) => {
                    acc = f64::NAN;
                    break;
                }
                Err(e) => panic!("{e}"),
            };
            acc += score::score(&env, &inf.policy, t, &truth, gamma)
                .unwrap()
                .accuracy;
            acc_u += score::accuracy(&env, &urlab::policy::uniform(&env), &truth);
        }
        let n = suite.tasks.len() as f64;
        out.push(acc / n);
        eprintln!(
            "{}: inference {:.3} s/task, uniform policy accuracy {:.3}",
            suite.name,
            t1.elapsed().as_secs_f64() / n,
            acc_u / n
        );
    }
    let overrides: Vec<&str> = args[2..]
        .iter()
        .map(String::as_str)
        .filter(|kv| !kv.starts_with("suites=") && !kv.starts_with("log="))
        .collect();
    println!(
        "{row} seed {seed} {}: goal {} rni {} (train+prepare {train_s:.1} s, total {:.1} s)",
        overrides.join(" "),
        shown(out[0]),
        shown(out[1]),
        t0.elapsed().as_secs_f64()
    );
    // `log=FILE`: append the run as a table line (results/tuning.md is built from these).
    if let Some(log) = args[2..].iter().find_map(|kv| kv.strip_prefix("log=")) {
        use std::io::Write;
        let cmd = std::iter::once("cargo run --release --example tune_sm --".to_string())
            .chain(std::env::args().skip(1).filter(|a| !a.starts_with("log=")))
            .collect::<Vec<_>>()
            .join(" ");
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(log)
            .unwrap_or_else(|e| panic!("{log}: {e}"));
        writeln!(
            f,
            "| `{row}` | {seed} | {} | {} | {} | `{cmd}` |",
            if overrides.is_empty() {
                "(defaults)".to_string()
            } else {
                overrides.join(" ")
            },
            shown(out[0]),
            shown(out[1])
        )
        .unwrap();
    }
}

/// An accuracy with three decimals, or "—" for a suite outside the row's task class.
fn shown(acc: f64) -> String {
    if acc.is_nan() {
        "—".to_string()
    } else {
        format!("{acc:.3}")
    }
}

/// FB's predicted measure of its own policy against the exact one (module doc).
fn fb_measure(c: &Context, profile: &Profile) {
    let (env, gamma) = (c.env, c.gamma);
    let t0 = Instant::now();
    println!("{:?}", profile.section::<fb::FbParams>("fb").unwrap());
    let rep = fb::FbLearner::new(profile.section::<fb::FbParams>("fb").unwrap())
        .unwrap()
        .train(c)
        .unwrap();
    println!("train {:?} diag {:?}", t0.elapsed(), rep.diagnostics());
    let l = rep.latent().unwrap();
    let b = rep.features().unwrap().phi();
    let fr = env.free_states();
    let (mut mc, mut cnt) = (0.0, 0.0);
    for &i in fr {
        for &j in fr {
            if i < j {
                let dot: f64 = (0..b.ncols()).map(|t| b[(i, t)] * b[(j, t)]).sum();
                mc += (dot / b.ncols() as f64).abs();
                cnt += 1.0;
            }
        }
    }
    let nf = fr.len() as f64;
    let mean: Vec<f64> = (0..b.ncols())
        .map(|t| fr.iter().map(|&s| b[(s, t)]).sum::<f64>() / nf)
        .collect();
    println!(
        "B mean |cos| {:.3}  |mean B|^2/d {:.3}",
        mc / cnt,
        mean.iter().map(|x| x * x).sum::<f64>() / b.ncols() as f64
    );
    let suite = tasks::goal_suite(env);
    let (mut acc, mut n) = (0.0, 0.0);
    for (k, t) in suite.tasks.iter().enumerate().step_by(9) {
        let z = l.infer_z(t, c).unwrap();
        let pi = l.policy(&z, t);
        let m = l.predicted_measure(&z);
        let me = exact::successor_measure(env, &pi, gamma).unwrap();
        let err = exact::measure_error(env, &m, &me);
        let truth = TaskTruth::new(env, t, gamma).unwrap();
        let a = score::accuracy(env, &pi, &truth);
        acc += a;
        n += 1.0;
        let (mut pn, mut en, mut dot, mut rs) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for &s in fr {
            for a in 0..N_ACTIONS {
                let r = s * N_ACTIONS + a;
                for &u in fr {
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
            rs / (nf * N_ACTIONS as f64)
        );
    }
    println!("acc mean {:.3}", acc / n);
}

/// Fixed one-hot state features (`psi = M` for the `sf` phase).
struct OneHot(Mat<f64>);
impl Representation for OneHot {
    fn features(&self) -> Option<&dyn StateFeatures> {
        Some(self)
    }
}
impl StateFeatures for OneHot {
    fn phi(&self) -> &Mat<f64> {
        &self.0
    }
    fn cumulant(&self) -> Cumulant {
        Cumulant::Next
    }
}

/// The `sf` phase over one-hot features against the exact measure (module doc).
fn sf_onehot(c: &Context, profile: &Profile) {
    let (env, gamma) = (c.env, c.gamma);
    let sfp = urlab::infer::sf::SfParams {
        whiten: false, // psi = M phi needs the one-hot features themselves
        ..profile.section("sf").unwrap()
    };
    println!("{sfp:?}");
    let n = env.n_states();
    let rep = OneHot(Mat::from_fn(n, n, |i, j| if i == j { 1.0 } else { 0.0 }));
    let t0 = Instant::now();
    let sf = urlab::infer::sf::Sf::new(sfp.clone()).unwrap();
    let prep = sf.prepare(&rep, c).unwrap();
    println!("prepare {:?}", t0.elapsed());
    let suite = tasks::goal_suite(env);
    let raw = urlab::infer::sf::train_sf(&rep.0, Cumulant::Next, c, &sfp).unwrap();
    for t in suite.tasks.iter().step_by(20) {
        let z = urlab::numerics::forward::to_sphere(&raw.z_of(&t.reward).unwrap());
        let pi = raw.psi.policy(&z);
        let psi = raw.successor_features(&z);
        let m = exact::successor_measure(env, &pi, gamma).unwrap();
        let err = exact::measure_error(env, &psi, &m);
        let g = t.goal.unwrap();
        let truth = TaskTruth::new(env, t, gamma).unwrap();
        println!(
            "goal {g} psi-vs-M err {err:.3} acc {:.3}",
            score::accuracy(env, &pi, &truth)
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
    let (mut acc, mut k) = (0.0, 0.0);
    for (i, t) in suite.tasks.iter().enumerate().step_by(9) {
        let inf = prep.infer(t, c).unwrap();
        let truth = TaskTruth::new(env, t, gamma).unwrap();
        let a = score::accuracy(env, &inf.policy, &truth);
        acc += a;
        k += 1.0;
        println!("task {i} acc {a:.3}");
    }
    println!("acc mean {:.3}", acc / k);
}
