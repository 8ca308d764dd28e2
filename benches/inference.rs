//! Every inference phase, per task, for every valid (learner, inference) pair of the registry:
//! the learner trains once on the quick profile (seed 0) and the phase is prepared once, both
//! outside the timed closure; the timed call is `Prepared::infer` on one goal and one RNI task.
//! Ids carry the pair, the task and the profile. New families and phases are benched
//! automatically. `cargo bench --bench inference -- fb+ff` picks one pair.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::time::Duration;
use urlab::contract::Context;
use urlab::data::Dataset;
use urlab::env::GridWorld;
use urlab::profile::Profile;
use urlab::{registry, tasks};

fn bench_inference(c: &mut Criterion) {
    faer::set_global_parallelism(faer::Par::Seq);
    let env = GridWorld::four_room();
    let data = Dataset::full_coverage(&env);
    let profile = Profile::quick();
    let ctx = Context {
        env: &env,
        data: &data,
        gamma: 0.99,
        seed: 0,
    };
    let goal = tasks::goal_suite(&env).tasks[20].clone();
    let rni = tasks::rni_suite(&env, 1, tasks::RNI_SEED).tasks[0].clone();
    let mut group = c.benchmark_group("infer");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3));
    for learner in registry::LEARNERS {
        let Ok(rep) = learner.build(&profile).and_then(|l| l.train(&ctx)) else {
            continue;
        };
        for (l, phase) in registry::valid_pairs()
            .into_iter()
            .filter(|(l, _)| l.name == learner.name)
        {
            let Ok(prepared) = phase
                .build(&profile)
                .and_then(|p| p.prepare(rep.as_ref(), &ctx))
            else {
                continue;
            };
            for task in [&goal, &rni] {
                if prepared.infer(task, &ctx).is_err() {
                    continue; // outside the family's task class
                }
                let id = format!("{}+{}/{}/{}", l.name, phase.name, task.name, profile.name);
                // PVF keeps each task's result for the run's other seeds: forgotten before
                // every timed call, so the call computes (the clear is a lock and an empty map).
                group.bench_function(&id, |b| {
                    b.iter(|| {
                        urlab::learn::pvf::forget_shared_results();
                        prepared.infer(black_box(task), &ctx).unwrap()
                    })
                });
            }
        }
    }
    group.finish();
}

criterion_group!(benches, bench_inference);
criterion_main!(benches);
