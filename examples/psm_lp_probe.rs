//! Row-generation settings of PSM's LP on a held-out seed: seconds, rounds, rows and the
//! optimum's agreement with the committed settings, over every 6th goal and RNI task.
//! `cargo run --release --example psm_lp_probe -- SEED INITIAL BATCH DROP_ROUNDS`
use std::time::Instant;
use urlab::contract::Context;
use urlab::data::Dataset;
use urlab::env::GridWorld;
use urlab::learn::psm::{PSM_ROWGEN, PsmLearner};
use urlab::numerics::lp::RowGen;
use urlab::profile::FromParams;
use urlab::profile::Profile;
use urlab::tasks;

fn main() {
    let a: Vec<usize> = std::env::args()
        .skip(1)
        .map(|x| x.parse().expect("number"))
        .collect();
    let p = Profile::default_profile();
    let env = GridWorld::four_room();
    let data = Dataset::full_coverage(&env);
    let ctx = Context {
        env: &env,
        data: &data,
        gamma: 0.99,
        seed: a[0] as u64,
    };
    let rep = PsmLearner::new(p.section::<urlab::learn::psm::PsmParams>("psm").unwrap())
        .unwrap()
        .fit(&ctx)
        .unwrap();
    let rg = RowGen {
        initial: a[1],
        batch: a[2],
        drop_rounds: a[3],
        ..PSM_ROWGEN
    };
    let (mut t_new, mut t_old, mut dv, mut rounds, mut n) = (0.0, 0.0, 0.0f64, 0, 0);
    println!("lp rows {}", rep.lp_rows.len());
    let suites = [
        tasks::goal_suite(&env),
        tasks::rni_suite(&env, tasks::RNI_TASKS, tasks::RNI_SEED),
    ];
    for t in suites.iter().flat_map(|s| s.tasks.iter().step_by(6)) {
        let t0 = Instant::now();
        let old = rep.solve_with(&t.reward, Some(&PSM_ROWGEN)).unwrap();
        t_old += t0.elapsed().as_secs_f64();
        let t0 = Instant::now();
        let new = rep.solve_with(&t.reward, Some(&rg)).unwrap();
        t_new += t0.elapsed().as_secs_f64();
        dv = dv.max((new.value - old.value).abs() / (1.0 + old.value.abs()));
        rounds += new.rounds;
        n += 1;
    }
    println!(
        "{n} tasks: committed {:.3} s/task, probe {:.3} s/task, {:.1} rounds, max rel. value diff {dv:.2e}",
        t_old / n as f64,
        t_new / n as f64,
        rounds as f64 / n as f64
    );
}
