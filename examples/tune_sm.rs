//! Hyper-parameter probe for the successor-measure families on a held-out seed (never one of
//! the table seeds 0..4): trains one (learner, inference) pair of the default profile with
//! overrides and prints goal / RNI accuracy on every committed task, and the training time.
//!
//! `cargo run --release --example tune_sm -- ROW SEED [key=value ...]`, ROW one of `fb`
//! (FB native), `pvf+sf`, `acro+sf`, `psm+sf`, `fb+ff`, `psm`, keys `fb.<field>` or
//! `sf.<field>` for `steps`, `lr`, `lr_final`, `tau`, `ortho_coef`, `mix_ratio`,
//! `train_gamma`, `sweep_latents`, `hidden`; `ff.sigma`, `ff.rounds`.
use std::time::Instant;
use urlab::contract::Context;
use urlab::data::Dataset;
use urlab::env::GridWorld;
use urlab::profile::Profile;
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
    for kv in &args[2..] {
        let (k, v) = kv.split_once('=').expect("key=value");
        let f = |v: &str| v.parse::<f64>().expect("number");
        let o = |v: &str| if v == "none" { None } else { Some(f(v)) };
        match k {
            "fb.steps" => p.fb.steps = f(v) as usize,
            "fb.lr" => p.fb.lr = f(v),
            "fb.lr_final" => p.fb.lr_final = o(v),
            "fb.tau" => p.fb.tau = f(v),
            "fb.ortho_coef" => p.fb.ortho_coef = f(v),
            "fb.mix_ratio" => p.fb.mix_ratio = f(v),
            "fb.train_gamma" => p.fb.train_gamma = o(v),
            "fb.sweep_latents" => p.fb.sweep_latents = f(v) as usize,
            "fb.hidden" => p.fb.hidden = f(v) as usize,
            "sf.steps" => p.sf.steps = f(v) as usize,
            "sf.lr" => p.sf.lr = f(v),
            "sf.lr_final" => p.sf.lr_final = o(v),
            "sf.tau" => p.sf.tau = f(v),
            "sf.mix_ratio" => p.sf.mix_ratio = f(v),
            "sf.train_gamma" => p.sf.train_gamma = o(v),
            "sf.sweep_latents" => p.sf.sweep_latents = f(v) as usize,
            "sf.hidden" => p.sf.hidden = f(v) as usize,
            "ff.sigma" => p.ff.sigma = f(v),
            "ff.rounds" => p.ff.rounds = f(v) as usize,
            _ => panic!("unknown key {k}"),
        }
    }
    let (learner, inference) = row.split_once('+').unwrap_or((row.as_str(), "native"));
    let env = GridWorld::four_room();
    let data = Dataset::full_coverage(&env);
    let gamma = 0.99;
    let ctx = Context {
        env: &env,
        data: &data,
        gamma,
        seed,
    };
    let t0 = Instant::now();
    let l = (registry::learner(learner).expect("learner").build)(&p).unwrap();
    let rep = l.train(&ctx).unwrap();
    let i = (registry::inference(inference).expect("inference").build)(&p).unwrap();
    let prep = i.prepare(rep.as_ref(), &ctx).unwrap();
    let train_s = t0.elapsed().as_secs_f64();
    let mut out = Vec::new();
    for suite in [
        tasks::goal_suite(&env),
        tasks::rni_suite(&env, tasks::RNI_TASKS, tasks::RNI_SEED),
    ] {
        let mut acc = 0.0;
        let t1 = Instant::now();
        for t in &suite.tasks {
            let truth = TaskTruth::new(&env, t, gamma).unwrap();
            let inf = prep.infer(t, &ctx).unwrap();
            acc += score::score(&env, &inf.policy, t, &truth, gamma)
                .unwrap()
                .accuracy;
        }
        out.push(acc / suite.tasks.len() as f64);
        eprintln!(
            "{}: inference {:.3} s/task",
            suite.name,
            t1.elapsed().as_secs_f64() / suite.tasks.len() as f64
        );
    }
    println!(
        "{row} seed {seed} {}: goal {:.3} rni {:.3} (train+prepare {train_s:.1} s)",
        args[2..].join(" "),
        out[0],
        out[1]
    );
}
