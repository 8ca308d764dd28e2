//! PSM's inference program before and after issue 10 (item 3), per task on one seed:
//! the previous settings (clarabel every round, 2048 initial rows, no duplicate grouping)
//! against `PSM_ROWGEN` (dense interior point, 512 initial rows, one row per duplicate class),
//! with the optimum's agreement. `cargo run --release --example psm_lp_profile -- SEED STEP`
use std::time::Instant;
use urlab::contract::Context;
use urlab::data::Dataset;
use urlab::env::GridWorld;
use urlab::learn::psm::{PSM_ROWGEN, PsmLearner};
use urlab::numerics::lp::{self, Program, RowGen, SubSolver, WBound};
use urlab::profile::FromParams;
use urlab::profile::Profile;
use urlab::tasks;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    faer::set_global_parallelism(faer::Par::Seq);
    let a: Vec<usize> = std::env::args()
        .skip(1)
        .map(|x| x.parse().unwrap())
        .collect();
    let (seed, step) = (*a.first().unwrap_or(&7) as u64, *a.get(1).unwrap_or(&6));
    let p = Profile::default_profile();
    let env = GridWorld::four_room();
    let data = Dataset::full_coverage(&env);
    let ctx = Context {
        env: &env,
        data: &data,
        gamma: 0.99,
        seed,
    };
    let rep = PsmLearner::new(p.section("psm").unwrap())
        .unwrap()
        .fit(&ctx)
        .unwrap();
    let old = RowGen {
        initial: 2048,
        solver: SubSolver::Clarabel,
        ..PSM_ROWGEN
    };
    let classes = rep.lp_class.iter().max().map_or(0, |m| m + 1);
    println!("rows {}, duplicate classes {classes}", rep.lp_rows.len());
    let suites = [
        tasks::goal_suite(&env),
        tasks::rni_suite(&env, tasks::RNI_TASKS, tasks::RNI_SEED),
    ];
    let (mut t_old, mut t_new, mut dv) = (Vec::new(), Vec::new(), 0.0f64);
    let (mut r_old, mut r_new, mut rows_new, mut n) = (0, 0, 0, 0);
    for t in suites.iter().flat_map(|s| s.tasks.iter().step_by(step)) {
        let (c, h) = rep.program_parts(&t.reward);
        let prog = Program {
            c: &c,
            g: &rep.lp_g,
            h: &h,
            bound: WBound::Ball { radius: rep.radius },
        };
        let t0 = Instant::now();
        let so = lp::solve_rowgen(&prog, &old).unwrap();
        t_old.push(t0.elapsed().as_secs_f64());
        let t0 = Instant::now();
        let sn = rep.solve(&t.reward, true).unwrap();
        t_new.push(t0.elapsed().as_secs_f64());
        dv = dv.max((sn.value - so.value).abs() / (1.0 + so.value.abs()));
        r_old += so.rounds;
        r_new += sn.rounds;
        rows_new += sn.rows_used;
        n += 1;
    }
    println!(
        "{n} tasks: previous median {:.1} ms ({:.1} rounds), now median {:.1} ms ({:.1} rounds, {:.0} rows), max rel. value diff {dv:.1e}",
        median(t_old) * 1e3,
        r_old as f64 / n as f64,
        median(t_new) * 1e3,
        r_new as f64 / n as f64,
        rows_new as f64 / n as f64
    );
}
