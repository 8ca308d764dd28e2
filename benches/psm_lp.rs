//! Criterion bench of learned PSM's inference program per task: the full program (every
//! reachable row) against row generation (`psm::PSM_ROWGEN`), on the quick and default
//! codebooks (fixed seed 1; training outside the timed closure; parameters in the id).
//!
//! Issue 10, item 3 (`urlab bench --rows PSM,PSM+FF,PSM+SF`, default profile, seed 0, 118
//! tasks, both binaries in the same session at load average ~8-10 on 2 cores): median seconds
//! per task before/after the dense round solver and duplicate grouping: PSM 0.366 / 0.0505,
//! PSM+FF 0.405 / 0.116, PSM+SF 0.0014 / 0.0014 (unchanged; no LP). The committed
//! `results/inference_cost.csv` (quiet machine, before) has PSM 0.160, PSM+FF 0.185.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use urlab::contract::Context;
use urlab::data::Dataset;
use urlab::env::GridWorld;
use urlab::learn::psm;
use urlab::profile::FromParams;
use urlab::profile::Profile;
use urlab::tasks;

fn bench_psm_lp(c: &mut Criterion) {
    faer::set_global_parallelism(faer::Par::Seq);
    let env = GridWorld::four_room();
    let data = Dataset::full_coverage(&env);
    let goal = tasks::goal_suite(&env).tasks[20].clone();
    let rni = tasks::rni_suite(&env, 1, tasks::RNI_SEED).tasks[0].clone();
    let mut group = c.benchmark_group("psm_lp");
    group.sample_size(10);
    for profile in [Profile::quick(), Profile::default_profile()] {
        let ctx = Context {
            env: &env,
            data: &data,
            gamma: 0.99,
            seed: 1,
        };
        let rep = psm::PsmLearner::new(
            profile
                .section::<urlab::learn::psm::PsmParams>("psm")
                .unwrap(),
        )
        .unwrap()
        .fit(&ctx)
        .unwrap();
        for t in [&goal, &rni] {
            for (name, rg) in [("full", false), ("rowgen", true)] {
                let id = format!(
                    "{name}/codes={}/d={}/rows={}/{}",
                    profile
                        .section::<urlab::learn::psm::PsmParams>("psm")
                        .unwrap()
                        .codes,
                    profile
                        .section::<urlab::learn::psm::PsmParams>("psm")
                        .unwrap()
                        .d,
                    rep.lp_rows.len(),
                    t.name
                );
                group.bench_function(&id, |b| {
                    b.iter(|| rep.solve(black_box(&t.reward), rg).unwrap())
                });
            }
        }
    }
    group.finish();
}

criterion_group!(benches, bench_psm_lp);
criterion_main!(benches);
