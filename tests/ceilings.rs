//! Ceilings are computed by their own procedure (`src/ceiling.rs`), never from the row's output:
//! each family's ceiling with the row's inferred policy replaced by the uniform one is the same
//! policy; PVF's differs from its row and, claimed a bound, is at least the row's accuracy on
//! every sampled task; PSM's limit (not in the tables) is a valid member of its span; the
//! span-occupancy program reproduces known optima.

mod common;

use common::Fixture;
use faer::Mat;
use urlab::ceiling::{self, MeasureSpan};
use urlab::contract::{Context, Inferred, Learner, Prepared};
use urlab::env::{GridWorld, N_ACTIONS};
use urlab::exact;
use urlab::infer::Inference;
use urlab::infer::sf;
use urlab::learn::{fb, one_step_fb, psm, pvf};
use urlab::policy::{self, Policy};
use urlab::profile::{FromParams, Profile};
use urlab::score::{self, TaskTruth};
use urlab::tasks::{self, Task};

/// A sample of tasks: every 9th goal task and 8 RNI tasks of the committed generator.
fn sample(env: &GridWorld) -> (Vec<Task>, Vec<Task>) {
    let goal = tasks::goal_suite(env)
        .tasks
        .into_iter()
        .step_by(9)
        .collect();
    let rni = tasks::rni_suite(env, 8, tasks::RNI_SEED).tasks;
    (goal, rni)
}

fn max_diff(a: &Policy, b: &Policy) -> f64 {
    let mut m: f64 = 0.0;
    for s in 0..a.nrows() {
        for k in 0..N_ACTIONS {
            m = m.max((a[(s, k)] - b[(s, k)]).abs());
        }
    }
    m
}

/// The ceiling of a native row for `task`, once with the row's own inferred policy and once
/// with it replaced by the uniform policy: both must be the same policy.
fn native_ceiling(n: &dyn Prepared, task: &Task, c: &Context) -> (Inferred, Policy) {
    let inferred = n.infer(task, c).unwrap();
    let own = n.ceiling(task, c, &inferred).expect("a ceiling").unwrap();
    let uniform = Inferred::new(policy::uniform(c.env), 0);
    let blind = n.ceiling(task, c, &uniform).expect("a ceiling").unwrap();
    assert!(
        max_diff(&own, &blind) < 1e-12,
        "{}: the ceiling depends on the row's inferred policy",
        task.name
    );
    (inferred, own)
}

fn acc(env: &GridWorld, pi: &Policy, task: &Task) -> f64 {
    score::accuracy(env, pi, &TaskTruth::new(env, task, common::GAMMA).unwrap())
}

/// The N(s0, s+) state measure of `pi` (free indices), read from its exact measure's stay rows.
fn state_measure(env: &GridWorld, pi: &Policy, gamma: f64) -> Mat<f64> {
    let m = exact::successor_measure(env, pi, gamma).unwrap();
    let free = env.free_states();
    Mat::from_fn(free.len(), free.len(), |i, j| {
        m[(free[i] * N_ACTIONS, free[j])]
    })
}

/// With an empty span the only member is the centre: the program returns it, and for the
/// uniform policy's measure the ceiling is the one-step (exact) policy.
#[test]
fn span_occupancy_of_a_single_valid_measure_is_that_measure() {
    let env = GridWorld::four_room();
    let gamma = 0.99;
    let centre = state_measure(&env, &policy::uniform(&env), gamma);
    let nf = centre.nrows();
    let span = MeasureSpan {
        centre: centre.clone(),
        dirs: Mat::zeros(nf * nf, 0),
    };
    let m = exact::successor_measure(&env, &policy::uniform(&env), gamma).unwrap();
    for task in tasks::goal_suite(&env).tasks.iter().step_by(17) {
        let sol = ceiling::span_occupancy_policy(&env, &span, &task.reward, gamma).unwrap();
        let err = (0..nf)
            .flat_map(|i| (0..nf).map(move |j| (i, j)))
            .map(|(i, j)| (sol.measure[(i, j)] - centre[(i, j)]).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-5, "{}: measure moved by {err}", task.name);
        let one_step = ceiling::q_set_policy(&exact::q_from_measure(&m, &task.reward));
        assert!(max_diff(&sol.policy, &one_step) < 1e-9, "{}", task.name);
    }
}

/// Over the span of the uniform measure and the optimal measures of three goals, each of those
/// goals' ceilings is optimal (accuracy 1): the program finds the valid optimum in the span.
#[test]
fn span_occupancy_finds_the_optimum_inside_its_span() {
    let env = GridWorld::four_room();
    let gamma = 0.99;
    let centre = state_measure(&env, &policy::uniform(&env), gamma);
    let nf = centre.nrows();
    let suite = tasks::goal_suite(&env);
    let picked = [3usize, 30, 60];
    let optimal: Vec<Mat<f64>> = picked
        .iter()
        .map(|&k| {
            let q = exact::optimal_q(&env, &suite.tasks[k].reward, gamma).unwrap();
            state_measure(&env, &policy::greedy(&q), gamma)
        })
        .collect();
    let dirs = Mat::from_fn(nf * nf, picked.len(), |rw, c| {
        optimal[c][(rw / nf, rw % nf)] - centre[(rw / nf, rw % nf)]
    });
    let span = MeasureSpan { centre, dirs };
    for &k in &picked {
        let t = &suite.tasks[k];
        let sol = ceiling::span_occupancy_policy(&env, &span, &t.reward, gamma).unwrap();
        let a = acc(&env, &sol.policy, t);
        assert!((a - 1.0).abs() < 1e-9, "{}: {a}", t.name);
    }
}

/// PSM (quick codebook): the tables carry no ceiling (not the row's own policy); its
/// exact-learning limit, the span-occupancy program, returns a member of the span that the true
/// dynamics realise (rows summing to `1 / (1 - gamma)`) and is at least as good for PSM's
/// objective as the centre (`w = 0`, feasible).
#[test]
fn psm_limit_is_a_valid_member_of_its_span() {
    let fx = Fixture::four_room();
    let c = fx.ctx(5);
    let params = Profile::quick().section::<psm::PsmParams>("psm").unwrap();
    let rep = psm::PsmLearner::new(params).unwrap().fit(&c).unwrap();
    let span = rep.ceiling_span();
    let nf = span.centre.nrows();
    let (goal, rni) = sample(&fx.env);
    let uniform = Inferred::new(policy::uniform(&fx.env), 0);
    for t in [&goal[2], &rni[0]] {
        let inferred = rep.infer(t, &c).unwrap();
        assert!(rep.ceiling(t, &c, &inferred).is_none());
        assert!(rep.ceiling(t, &c, &uniform).is_none());
        let sol = ceiling::span_occupancy_policy(&fx.env, &span, &t.reward, common::GAMMA).unwrap();
        let free = fx.env.free_states();
        let mut centre_value = 0.0;
        for &s in free {
            for a in 0..N_ACTIONS {
                let j = free
                    .iter()
                    .position(|&x| x == fx.env.next_state(s, a))
                    .unwrap();
                centre_value += (0..nf)
                    .map(|k| span.centre[(j, k)] * t.reward[free[k]])
                    .sum::<f64>();
            }
        }
        centre_value /= (nf * N_ACTIONS) as f64;
        assert!(
            sol.value >= centre_value - 1e-6,
            "{}: {} < centre {centre_value}",
            t.name,
            sol.value
        );
        let mut err: f64 = 0.0;
        for i in 0..nf {
            let row: f64 = (0..nf).map(|k| sol.measure[(i, k)]).sum();
            assert!(
                (row - 1.0 / (1.0 - common::GAMMA)).abs() < 1e-4,
                "row sum {row}"
            );
            for k in 0..nf {
                let member = span.centre[(i, k)]
                    + (0..sol.w.len())
                        .map(|q| span.dirs[(i * nf + k, q)] * sol.w[q])
                        .sum::<f64>();
                err = err.max((member - sol.measure[(i, k)]).abs());
            }
        }
        assert!(
            err < 1e-4,
            "{}: the measure leaves the span by {err}",
            t.name
        );
        println!(
            "{}: row {:.3}, limit {:.3}",
            t.name,
            acc(&fx.env, &inferred.policy, t),
            acc(&fx.env, &sol.policy, t)
        );
    }
}

/// PVF: the ceiling does not read the row's policy; it is at least the row on every sampled
/// task (a bound on the LSPI iterates), and above it on average (the projection of `Q*`).
#[test]
fn pvf_ceiling_bounds_the_row_and_is_not_it() {
    let fx = Fixture::four_room();
    let c = fx.ctx(5);
    let rep = pvf::PvfLearner::new(pvf::PvfParams::default())
        .unwrap()
        .train(&c)
        .unwrap();
    let n = rep.native().unwrap();
    let (goal, rni) = sample(&fx.env);
    let (mut row, mut ceil, mut k) = (0.0, 0.0, 0.0);
    for t in goal.iter().chain(&rni) {
        let (inf, pi) = native_ceiling(n, t, &c);
        let (a, b) = (acc(&fx.env, &inf.policy, t), acc(&fx.env, &pi, t));
        assert!(b >= a - 1e-12, "{}: ceiling {b} below the row {a}", t.name);
        row += a;
        ceil += b;
        k += 1.0;
    }
    println!("pvf: row {:.3}, ceiling {:.3}", row / k, ceil / k);
    assert!(ceil / k > row / k + 0.02, "row {row}, ceiling {ceil}");
}

/// PVF's per-task results are shared by every seed's representation (its features draw
/// nothing): two seeds give the same policy and measure, and a shared result is used only under
/// equal inputs. At another discount, on another dataset (native phase) and on another map
/// (ceiling) each answer equals the direct computation, which differs from the first answer.
#[test]
fn pvf_shares_a_task_result_across_seeds_only_under_equal_inputs() {
    let fx = Fixture::four_room();
    let params = pvf::PvfParams::default();
    let (phi, vals) = pvf::laplacian_features(&fx.data, params.k).unwrap();
    let rep = |_seed: u64| pvf::PvfRep::new(phi.clone(), vals.clone(), params.clone());
    let (a, b) = (rep(1), rep(2));
    let task = &sample(&fx.env).0[3];
    let (ia, ib) = (
        a.infer(task, &fx.ctx(1)).unwrap(),
        b.infer(task, &fx.ctx(2)).unwrap(),
    );
    assert!(max_diff(&ia.policy, &ib.policy) == 0.0);
    let (ma, mb) = (ia.predicted_measure.clone(), ib.predicted_measure.clone());
    let (ma, mb) = (ma.unwrap(), mb.unwrap());
    assert!((&ma - &mb).norm_max() == 0.0);
    // Another discount and another dataset: the direct LSPI answer, not the shared one.
    let other = fx.data.without_action(2);
    for c in [fx.ctx_at(0.9, 1), common::context(&fx.env, &other, 0.99, 1)] {
        let got = a.infer(task, &c).unwrap();
        let (pi, ev, _) = pvf::lspi(c.data, &phi, &task.reward, c.gamma, &params).unwrap();
        let m = ev.measure.unwrap();
        assert!(max_diff(&got.policy, &pi) == 0.0);
        assert!((got.predicted_measure.as_ref().unwrap() - &m).norm_max() == 0.0);
        let d = (&m - &ma).norm_max();
        assert!(
            d > 1e-3,
            "gamma {}: the check cannot tell the inputs apart ({d})",
            c.gamma
        );
    }
    // The ceiling: shared across seeds, recomputed on another map (one wall cell opened).
    let ca = a.ceiling(task, &fx.ctx(1), &ia).unwrap().unwrap();
    let cb = b.ceiling(task, &fx.ctx(2), &ib).unwrap().unwrap();
    assert!(max_diff(&ca, &cb) == 0.0);
    let mut rows: Vec<String> = fx.env.to_map_string().lines().map(String::from).collect();
    rows[1].replace_range(5..6, " ");
    let opened = GridWorld::from_map_str(&rows.join("\n")).unwrap();
    assert_eq!(opened.free_states().len(), fx.env.free_states().len() + 1);
    let c = common::context(&opened, &fx.data, 0.99, 1);
    let got = a.ceiling(task, &c, &ia).unwrap().unwrap();
    let want = a.ceiling_candidates(task, &c).unwrap().best().1;
    assert!(max_diff(&got, &want) == 0.0);
    assert!(
        max_diff(&want, &ca) > 0.0,
        "the check cannot tell the maps apart"
    );
}

/// One-step FB (a short fit): the ceiling does not read the row's policy; at full rank (d = 68)
/// it is the one-step (exact) policy.
#[test]
fn one_step_fb_ceiling_is_the_rank_limited_step() {
    let fx = Fixture::four_room();
    let c = fx.ctx(5);
    for d in [50, 68] {
        let p = one_step_fb::OneStepFbParams {
            d,
            hidden: 32,
            steps: 5,
            ..one_step_fb::OneStepFbParams::default()
        };
        let rep = one_step_fb::OneStepFbLearner::new(p)
            .unwrap()
            .train(&c)
            .unwrap();
        let n = rep.native().unwrap();
        let m = exact::successor_measure(&fx.env, &policy::uniform(&fx.env), 0.99).unwrap();
        for t in tasks::goal_suite(&fx.env).tasks.iter().step_by(23) {
            let (_, pi) = native_ceiling(n, t, &c);
            if d == 68 {
                let exact_step = ceiling::q_set_policy(&exact::q_from_measure(&m, &t.reward));
                assert!(max_diff(&pi, &exact_step) < 1e-9, "{}", t.name);
            }
        }
    }
}

/// FB and X+SF: the ceiling does not read the row's policy and is solved at the training
/// discount (`train_gamma` 0.95), scored at the lab's.
#[test]
fn fb_and_sf_ceilings_are_at_the_training_discount() {
    let fx = Fixture::four_room();
    let c = fx.ctx(5);
    let p = fb::FbParams {
        hidden: 32,
        steps: 5,
        ..fb::FbParams::default()
    };
    assert_eq!(p.train_gamma, Some(0.95));
    let rep = fb::FbLearner::new(p).unwrap().train(&c).unwrap();
    let n = rep.native().unwrap();
    let phi = rep.features().unwrap().phi().clone();
    let arrivals: Vec<usize> = fx.data.transitions.iter().map(|t| t.next).collect();
    let design = Mat::from_fn(arrivals.len(), phi.ncols(), |i, k| phi[(arrivals[i], k)]);
    let prep = sf::Sf::new(sf::SfParams {
        hidden: 32,
        steps: 5,
        ..sf::SfParams::default()
    })
    .unwrap()
    .prepare(rep.as_ref(), &c)
    .unwrap();
    let uniform = Inferred::new(policy::uniform(&fx.env), 0);
    for t in tasks::goal_suite(&fx.env).tasks.iter().step_by(11) {
        let (_, pi) = native_ceiling(n, t, &c);
        let at = |g| {
            ceiling::projected_reward_policy(&fx.env, &phi, &design, &arrivals, &t.reward, g)
                .unwrap()
        };
        assert!(
            max_diff(&pi, &at(0.95)) < 1e-12,
            "{}: fb not at 0.95",
            t.name
        );
        let inf = prep.infer(t, &c).unwrap();
        let own = prep.ceiling(t, &c, &inf).unwrap().unwrap();
        let blind = prep.ceiling(t, &c, &uniform).unwrap().unwrap();
        assert!(
            max_diff(&own, &blind) < 1e-12,
            "{}: sf reads the row",
            t.name
        );
    }
}
