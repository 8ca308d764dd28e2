//! The ceilings that need no training, on every task of the committed suites at gamma 0.99:
//! One-step FB's exact-learning limit at rank `d` (greedy on the best rank-`d` approximation of
//! the uniform behaviour's measure, `ceiling::rank_limited_measure`) and PVF's ceiling
//! candidates (`PvfRep::ceiling_candidates`: which of the projected `Q*` and the best LSPI
//! iterate wins, and how often).
//!
//! `cargo run --release --example ceiling_probe -- [d...]` (default `50 68`).
use urlab::contract::Context;
use urlab::data::Dataset;
use urlab::env::GridWorld;
use urlab::exact;
use urlab::policy;
use urlab::score::{TaskTruth, accuracy};
use urlab::{ceiling, tasks};
fn main() {
    let ds: Vec<usize> = std::env::args()
        .skip(1)
        .map(|s| s.parse().expect("d"))
        .collect();
    let ds = if ds.is_empty() { vec![50, 68] } else { ds };
    let env = GridWorld::four_room();
    let data = Dataset::full_coverage(&env);
    let ctx = Context {
        env: &env,
        data: &data,
        gamma: 0.99,
        seed: 0,
    };
    let mut rho = vec![0.0; env.n_states()];
    for t in &data.transitions {
        rho[t.next] += 1.0 / data.len() as f64;
    }
    let suites = [
        tasks::goal_suite(&env),
        tasks::rni_suite(&env, tasks::RNI_TASKS, tasks::RNI_SEED),
    ];
    let m = exact::successor_measure(&env, &policy::uniform(&env), 0.99).unwrap();
    for &d in &ds {
        let md = ceiling::rank_limited_measure(&env, &m, &rho, d).unwrap();
        let mut line = format!("one-step-fb rank {d}:");
        for s in &suites {
            let a: f64 = s
                .tasks
                .iter()
                .map(|t| {
                    let truth = TaskTruth::new(&env, t, 0.99).unwrap();
                    accuracy(
                        &env,
                        &ceiling::q_set_policy(&exact::q_from_measure(&md, &t.reward)),
                        &truth,
                    )
                })
                .sum::<f64>()
                / s.tasks.len() as f64;
            line.push_str(&format!(" {} {a:.3}", s.name));
        }
        println!("{line}");
    }
    let params = urlab::learn::pvf::PvfParams::default();
    let (phi, eigenvalues) = urlab::learn::pvf::laplacian_features(&data, params.k).unwrap();
    let rep = urlab::learn::pvf::PvfRep::new(phi, eigenvalues, params);
    for s in &suites {
        let (mut row, mut proj, mut lspi, mut best, mut proj_wins) = (0.0, 0.0, 0.0, 0.0, 0);
        for t in &s.tasks {
            let truth = TaskTruth::new(&env, t, 0.99).unwrap();
            let inf = urlab::contract::Prepared::infer(&rep, t, &ctx).unwrap();
            row += accuracy(&env, &inf.policy, &truth);
            let c = rep.ceiling_candidates(t, &ctx).unwrap();
            proj += c.projected.0;
            lspi += c.lspi.1;
            best += c.projected.0.max(c.lspi.1);
            if c.best().0 == "projected-q*" {
                proj_wins += 1;
            }
        }
        let n = s.tasks.len() as f64;
        println!(
            "pvf {}: row {:.3}, projected Q* {:.3}, best LSPI iterate {:.3}, ceiling {:.3}; projected wins {proj_wins}/{}",
            s.name,
            row / n,
            proj / n,
            lspi / n,
            best / n,
            s.tasks.len()
        );
    }
}
