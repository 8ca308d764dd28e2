//! Criterion benches of the exact core, per call: the dense successor measure, value iteration
//! and the occupancy LP (fixed seeds, setup outside the timed closure, parameters in the id).

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use urlab::env::GridWorld;
use urlab::{exact, policy, tasks};

fn bench_exact(c: &mut Criterion) {
    faer::set_global_parallelism(faer::Par::Seq);
    let env = GridWorld::four_room();
    let pi = policy::uniform(&env);
    let rni = tasks::rni_suite(&env, 1, tasks::RNI_SEED);
    let r = &rni.tasks[0].reward;
    for gamma in [0.9, 0.99] {
        c.bench_function(
            &format!("successor_measure/four_room/uniform/gamma={gamma}"),
            |b| {
                b.iter(|| exact::successor_measure(black_box(&env), black_box(&pi), gamma).unwrap())
            },
        );
        c.bench_function(
            &format!("value_iteration/four_room/rni0/gamma={gamma}"),
            |b| b.iter(|| exact::value_iteration(black_box(&env), black_box(r), gamma).unwrap()),
        );
        c.bench_function(&format!("occupancy_lp/four_room/rni0/gamma={gamma}"), |b| {
            b.iter(|| exact::occupancy_lp(black_box(&env), black_box(r), gamma).unwrap())
        });
    }
}

criterion_group!(benches, bench_exact);
criterion_main!(benches);
