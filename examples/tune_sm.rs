//! Hyper-parameter probe for the successor-measure families on a held-out seed (never one of
//! the table seeds 0..4): trains one (learner, inference) pair of the default profile with
//! overrides and prints goal / RNI accuracy on every committed task, and the training time.
//!
//! `cargo run --release --example tune_sm -- ROW SEED [section.key=value ...]`, ROW one of
//! `fb` (FB native), `pvf+sf`, `acro+sf`, `psm+sf`, `fb+ff`, `psm`; each override is a
//! `--set` of `urlab reproduce` (e.g. `fb.train_gamma=none`, `sf.steps=3000`).
use std::time::Instant;
use urlab::data::Dataset;
use urlab::env::GridWorld;
use urlab::learn::Context;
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
        p.set(kv).unwrap_or_else(|e| panic!("{e}"));
    }
    let (learner, inference) = row.split_once('+').unwrap_or((row.as_str(), "native"));
    let env = GridWorld::four_room();
    let data = Dataset::full_coverage(&env);
    let gamma = 0.99;
    let ctx = Context {
        env: &env,
        data: &data,
        gamma,
        profile: &p,
        seed,
    };
    let t0 = Instant::now();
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
