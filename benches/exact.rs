//! Criterion benches of the exact core, per call, each new path beside the dense reference it
//! replaced (`benches/reference/dense.rs`): the successor measure (banded GTH inverse of the
//! free block vs a pivoted dense LU of `I - gamma P_pi`), `Q*` (policy iteration with `O(S)`
//! evaluations vs value iteration to 1e-12 plus a dense polish), `V^pi` (banded vs dense) and
//! the occupancy LP (clarabel). Four-room map, uniform policy, RNI task 0, fixed inputs, setup
//! outside the timed closure, parameters in the id. `large_map/`: the successor measure on
//! `four-room:39`, deterministic and under the sps1999 slip.
//!
//! The numpy/scipy side, on the same machine, one thread each (numpy's dense
//! `P @ inv(I - gamma P_pi)`, vectorised value iteration to 1e-12, scipy's HiGHS):
//!
//! ```sh
//! pip install numpy scipy
//! OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 python3 benches/numpy_exact.py
//! nice -n 10 cargo bench --bench exact
//! ```

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use urlab::env::{GridWorld, Slip};
use urlab::{exact, policy, tasks};

#[path = "reference/dense.rs"]
mod dense;

fn bench_exact(c: &mut Criterion) {
    faer::set_global_parallelism(faer::Par::Seq);
    let env = GridWorld::four_room();
    let pi = policy::uniform(&env);
    let rni = tasks::rni_suite(&env, 1, tasks::RNI_SEED);
    let r = &rni.tasks[0].reward;
    for gamma in [0.9, 0.99] {
        let id = |what: &str, path: &str, input: &str| {
            format!("{what}/{path}/four_room/{input}/gamma={gamma}")
        };
        c.bench_function(&id("successor_measure", "banded_gth", "uniform"), |b| {
            b.iter(|| exact::successor_measure(black_box(&env), black_box(&pi), gamma).unwrap())
        });
        c.bench_function(&id("successor_measure", "dense_lu", "uniform"), |b| {
            b.iter(|| dense::successor_measure(black_box(&env), black_box(&pi), gamma))
        });
        c.bench_function(&id("optimal_q", "policy_iteration", "rni0"), |b| {
            b.iter(|| exact::optimal_q(black_box(&env), black_box(r), gamma).unwrap())
        });
        c.bench_function(&id("optimal_q", "value_iteration_dense", "rni0"), |b| {
            b.iter(|| dense::value_iteration(black_box(&env), black_box(r), gamma))
        });
        c.bench_function(&id("v_pi", "banded_gth", "uniform_rni0"), |b| {
            b.iter(|| exact::v_pi(black_box(&env), black_box(&pi), gamma, black_box(r)).unwrap())
        });
        c.bench_function(&id("v_pi", "dense_lu", "uniform_rni0"), |b| {
            b.iter(|| dense::v_pi(black_box(&env), black_box(&pi), gamma, black_box(r)))
        });
        c.bench_function(&id("occupancy_lp", "clarabel", "rni0"), |b| {
            b.iter(|| exact::occupancy_lp(black_box(&env), black_box(r), gamma).unwrap())
        });
    }
    // The largest scaled map (four-room:39, 1300 free cells, band 37), deterministic and under
    // the sps1999 slip.
    let mut group = c.benchmark_group("large_map");
    group.sample_size(10);
    let big = GridWorld::from_spec("four-room:39").unwrap();
    let slip = big.clone().with_slip(Slip::Sps1999).unwrap();
    for (name, env) in [("deterministic", &big), ("sps1999", &slip)] {
        let pi = policy::uniform(env);
        group.bench_function(
            format!("successor_measure/banded_gth/four_room_39/{name}/uniform/gamma=0.99"),
            |b| b.iter(|| exact::successor_measure(black_box(env), black_box(&pi), 0.99).unwrap()),
        );
    }
    group.finish();
}

criterion_group!(benches, bench_exact);
criterion_main!(benches);
