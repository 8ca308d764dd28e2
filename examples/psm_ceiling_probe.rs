//! PSM's exact-learning limit ([`urlab::ceiling::span_occupancy_policy`], the best valid
//! occupancy inside the learned span) against the row and greedy on the centre, on a sample of
//! tasks; the program's time per task. Not run by the lab (seconds a task).
//!
//! `cargo run --release --example psm_ceiling_probe -- [seed] [every] [profile]`: the
//! profile's PSM (`quick`, the default, or `default`) fitted at `seed` (default 5), every
//! `every`-th goal task (default 9) and the first `68 / every` RNI tasks of the committed
//! generator. Prints one line per suite and, at the end, the CSV of `results/psm_span_limit.csv`
//! (`seed,profile,suite,tasks,row,span_limit,centre,seconds_per_task`).
use std::time::Instant;
use urlab::contract::{LatentPolicies, Prepared};
use urlab::data::Dataset;
use urlab::env::GridWorld;
use urlab::profile::{FromParams, Profile};
use urlab::score::{TaskTruth, accuracy};
use urlab::tasks;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seed: u64 = args.get(1).map(|s| s.parse().expect("seed")).unwrap_or(5);
    let every: usize = args.get(2).map(|s| s.parse().expect("every")).unwrap_or(9);
    let env = GridWorld::four_room();
    let data = Dataset::full_coverage(&env);
    let ctx = urlab::contract::Context {
        env: &env,
        data: &data,
        gamma: 0.99,
        seed,
    };
    let profile = args.get(3).map(String::as_str).unwrap_or("quick");
    let p = match profile {
        "quick" => Profile::quick(),
        "default" => Profile::default_profile(),
        other => panic!("profile {other}: quick or default"),
    }
    .section::<urlab::learn::psm::PsmParams>("psm")
    .unwrap();
    let rep = urlab::learn::psm::PsmLearner::new(p)
        .unwrap()
        .fit(&ctx)
        .unwrap();
    let span = rep.ceiling_span();
    let goal: Vec<_> = tasks::goal_suite(&env)
        .tasks
        .into_iter()
        .step_by(every)
        .collect();
    let rni = tasks::rni_suite(&env, goal.len(), tasks::RNI_SEED).tasks;
    let mut csv =
        vec!["seed,profile,suite,tasks,row,span_limit,centre,seconds_per_task".to_string()];
    for (name, suite) in [("goal", goal), ("rni", rni)] {
        let (mut row, mut lim, mut centre, mut secs) = (0.0, 0.0, 0.0, 0.0);
        for t in &suite {
            let truth = TaskTruth::new(&env, t, 0.99).unwrap();
            let inf = rep.infer(t, &ctx).unwrap();
            row += accuracy(&env, &inf.policy, &truth);
            let c = rep.policy(&vec![0.0; rep.d], t);
            centre += accuracy(&env, &c, &truth);
            let t0 = Instant::now();
            let sol = urlab::ceiling::span_occupancy_policy(&env, &span, &t.reward, 0.99).unwrap();
            secs += t0.elapsed().as_secs_f64();
            lim += accuracy(&env, &sol.policy, &truth);
        }
        let n = suite.len() as f64;
        println!(
            "seed {seed}, {name} ({} tasks): row {:.3}, span limit {:.3}, centre {:.3}; {:.1} s a task",
            suite.len(),
            row / n,
            lim / n,
            centre / n,
            secs / n
        );
        csv.push(format!(
            "{seed},{profile},{name},{},{:.4},{:.4},{:.4},{:.2}",
            suite.len(),
            row / n,
            lim / n,
            centre / n,
            secs / n
        ));
    }
    println!("{}", csv.join("\n"));
}
