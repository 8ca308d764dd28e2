//! Value-based rows: one training step of each network, and each inference phase per task.
//! Fixed seeds; setup outside the timed closures; profile and sizes in the benchmark ids.
//!
//! `cargo bench --bench value_based` (add `-- <filter>` to pick one group).

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use faer::Mat;
use std::hint::black_box;
use std::time::Duration;
use urlab::contract::{Context, Representation, StateFeatures};
use urlab::data::Dataset;
use urlab::env::GridWorld;
use urlab::learn::gcrl::goal_block;
use urlab::learn::wm::ModelTrainer;
use urlab::numerics::dqn_core::{Block, Trainer, return_bounds};
use urlab::profile::Profile;
use urlab::registry;
use urlab::tasks;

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
}

fn profiles() -> Vec<Profile> {
    vec![Profile::quick(), Profile::default_profile()]
}

fn hid(h: &[usize]) -> String {
    h.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join("-")
}

fn training_steps(c: &mut Criterion) {
    let env = GridWorld::four_room();
    let data = Dataset::full_coverage(&env);
    let n = env.n_states();
    let goal = &tasks::goal_suite(&env).tasks[20];
    let triples: Vec<(usize, usize, usize)> = data
        .transitions
        .iter()
        .map(|t| (t.s, t.a, t.next))
        .collect();
    let eye = Mat::<f64>::identity(n, n);
    let mut g = c.benchmark_group("train_step");
    g.sample_size(20).measurement_time(Duration::from_secs(3));
    let mut all = profiles();
    all.push(Profile::paper());
    for p in &all {
        let ctx = Context {
            env: &env,
            data: &data,
            gamma: 0.99,
            seed: 0,
        };
        // RL: one full-batch step over the 340 dataset transitions.
        let block = Block::over_states(eye.as_ref(), &triples, &goal.reward);
        let b = return_bounds(&block.transitions, 0.99);
        let mut t = Trainer::new(
            &p.section::<urlab::learn::dqn::DqnParams>("dqn").unwrap().q,
            0.99,
            n,
            1,
            b,
        );
        g.bench_function(
            BenchmarkId::new(
                "dqn_full_batch",
                format!(
                    "{}/{}",
                    p.name,
                    hid(&p
                        .section::<urlab::learn::dqn::DqnParams>("dqn")
                        .unwrap()
                        .q
                        .hidden)
                ),
            ),
            |bch| bch.iter(|| black_box(t.step(&block).unwrap())),
        );
        // WM: one full-batch step of the model.
        let mut m = ModelTrainer::new(
            &p.section::<urlab::learn::wm::WmParams>("wm").unwrap(),
            &ctx,
        );
        g.bench_function(
            BenchmarkId::new(
                "wm_model_full_batch",
                format!(
                    "{}/{}",
                    p.name,
                    hid(&p
                        .section::<urlab::learn::wm::WmParams>("wm")
                        .unwrap()
                        .hidden)
                ),
            ),
            |bch| bch.iter(|| black_box(m.step().unwrap())),
        );
        // GCRL: one step on one block of goals.
        let goals: Vec<usize> = data
            .states
            .iter()
            .copied()
            .take(
                p.section::<urlab::learn::gcrl::GcrlParams>("gcrl")
                    .unwrap()
                    .goals_per_block,
            )
            .collect();
        let gamma = p
            .section::<urlab::learn::gcrl::GcrlParams>("gcrl")
            .unwrap()
            .gamma
            .unwrap_or(0.99);
        let gb = goal_block(&ctx, &goals, gamma);
        let mut t = Trainer::new(
            &p.section::<urlab::learn::gcrl::GcrlParams>("gcrl")
                .unwrap()
                .q,
            gamma,
            2 * n,
            1,
            return_bounds(&gb.transitions, gamma),
        );
        g.bench_function(
            BenchmarkId::new(
                "gcrl_goal_block",
                format!(
                    "{}/{}/goals{}",
                    p.name,
                    hid(&p
                        .section::<urlab::learn::gcrl::GcrlParams>("gcrl")
                        .unwrap()
                        .q
                        .hidden),
                    goals.len()
                ),
            ),
            |bch| bch.iter(|| black_box(t.step(&gb).unwrap())),
        );
        // X+RL: one full-batch step of the head on 121-dim one-hot features.
        let mut t = Trainer::new(
            &p.section::<urlab::infer::rl::RlParams>("rl").unwrap().q,
            0.99,
            n,
            1,
            b,
        );
        g.bench_function(
            BenchmarkId::new(
                "rl_head_full_batch",
                format!(
                    "{}/{}",
                    p.name,
                    hid(&p
                        .section::<urlab::infer::rl::RlParams>("rl")
                        .unwrap()
                        .q
                        .hidden)
                ),
            ),
            |bch| bch.iter(|| black_box(t.step(&block).unwrap())),
        );
    }
    g.finish();
}

fn inference_per_task(c: &mut Criterion) {
    let env = GridWorld::four_room();
    let data = Dataset::full_coverage(&env);
    let n = env.n_states();
    let goal = tasks::goal_suite(&env).tasks[20].clone();
    let rni = tasks::rni_suite(&env, 2, tasks::RNI_SEED).tasks[0].clone();
    let mut g = c.benchmark_group("infer_task");
    g.sample_size(10).measurement_time(Duration::from_secs(5));
    for p in &profiles() {
        let ctx = Context {
            env: &env,
            data: &data,
            gamma: 0.99,
            seed: 0,
        };
        let native = registry::inference("native").unwrap().build(p).unwrap();
        for name in ["dqn", "wm", "gcrl"] {
            let rep = registry::learner(name)
                .unwrap()
                .build(p)
                .unwrap()
                .train(&ctx)
                .unwrap();
            let prep = native.prepare(rep.as_ref(), &ctx).unwrap();
            for task in [&goal, &rni] {
                if name == "gcrl" && task.goal.is_none() {
                    continue;
                }
                let suite = if task.goal.is_some() { "goal" } else { "rni" };
                g.bench_function(
                    BenchmarkId::new(format!("{name}+native"), format!("{}/{suite}", p.name)),
                    |b| b.iter(|| black_box(prep.infer(task, &ctx).unwrap())),
                );
            }
        }
        let rep = OneHot(Mat::identity(n, n));
        let rl = registry::inference("rl").unwrap().build(p).unwrap();
        let prep = rl.prepare(&rep, &ctx).unwrap();
        g.bench_function(
            BenchmarkId::new("onehot+rl", format!("{}/goal", p.name)),
            |b| b.iter(|| black_box(prep.infer(&goal, &ctx).unwrap())),
        );
    }
    g.finish();
}

criterion_group!(benches, training_steps, inference_per_task);
criterion_main!(benches);
