//! Criterion benches of the multi-objective core: the exact CCS by OLS per problem, and one
//! short learning run per method on DST (fixed seeds, setup outside the timed closure,
//! parameters in the id).

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use urlab::morl::ccs::exact_ccs;
use urlab::morl::gpi_ls::{self, Method, MorlParams, Scoring};
use urlab::morl::{MoProblem, metrics};

fn bench_morl(c: &mut Criterion) {
    faer::set_global_parallelism(faer::Par::Seq);
    let gamma = 0.99;
    for name in ["dst", "dst-concave", "four-room"] {
        let p = MoProblem::builtin(name).unwrap();
        c.bench_function(&format!("exact_ccs/{name}/gamma={gamma}"), |b| {
            b.iter(|| exact_ccs(black_box(&p), gamma).unwrap())
        });
    }
    let p = MoProblem::builtin("dst").unwrap();
    let ccs: Vec<Vec<f64>> = exact_ccs(&p, gamma)
        .unwrap()
        .into_iter()
        .map(|c| c.value)
        .collect();
    let scoring = Scoring {
        weights: metrics::eu_weights(2),
        reference: metrics::reference_point(&p, &ccs),
        ccs,
    };
    let params = MorlParams {
        steps: 5_000,
        eval_every: 1_000,
        ..MorlParams::default()
    };
    for method in Method::ALL {
        c.bench_function(
            &format!("learn/dst/{}/steps={}", method.name(), params.steps),
            |b| b.iter(|| gpi_ls::run(black_box(&p), method, &params, gamma, 0, &scoring).unwrap()),
        );
    }
}

criterion_group!(benches, bench_morl);
criterion_main!(benches);
