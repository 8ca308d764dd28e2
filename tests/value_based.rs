//! Value-based rows: RL (`dqn`), WM (`wm`), GCRL (`gcrl`) and X+RL (`rl`), checked against the
//! exact optimum. Budgets are fixed by the quick profile and seeds; nothing is timed.

mod common;
use common::{Fixture, rand_mat};

use faer::{Mat, MatRef};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use urlab::contract::{Context, Representation};
use urlab::env::N_ACTIONS;
use urlab::nn::TdLoss;
use urlab::nn::gradcheck::{EPS, TOL, check_loss, check_mlp};
use urlab::numerics::dqn_core::{self, Tr};
use urlab::profile::Profile;
use urlab::registry;
use urlab::score::{self, TaskTruth};
use urlab::tasks::{self, Suite, Task};

fn fixture() -> Fixture {
    Fixture::four_room()
}

impl Fixture {
    /// A fixed, evenly spaced sample of goal tasks.
    fn goals(&self, n: usize) -> Suite {
        tasks::goal_suite(&self.env).subset(n)
    }
    fn train(&self, learner: &str, seed: u64) -> Box<dyn Representation> {
        common::train(learner, &self.profile, &self.ctx(seed))
    }
    /// Mean accuracy of `infer` over `tasks`, checked against the exact optimum.
    fn mean_accuracy(
        &self,
        suite: &Suite,
        mut infer: impl FnMut(&Task, &Context) -> urlab::contract::Inferred,
    ) -> f64 {
        let mut acc = 0.0;
        for (k, t) in suite.tasks.iter().enumerate() {
            let truth = TaskTruth::new(&self.env, t, 0.99).unwrap();
            let inf = infer(t, &self.ctx(1000 + k as u64));
            urlab::policy::validate(&self.env, &inf.policy, "test").unwrap();
            assert!(inf.trainable_params > 0 || t.goal.is_some());
            acc += score::score(&self.env, &inf.policy, t, &truth, 0.99)
                .unwrap()
                .accuracy;
        }
        acc / suite.tasks.len() as f64
    }
}

// ---------------------------------------------------------------- gradient checks

#[test]
fn td_loss_gradient_passes_finite_differences() {
    let mut rng = StdRng::seed_from_u64(7);
    let (n, m) = (6, N_ACTIONS);
    let qt = rand_mat(&mut rng, n, m);
    let trs: Vec<Tr> = (0..15)
        .map(|_| Tr {
            i: rng.random_range(0..n as u32),
            a: rng.random_range(0..m as u8),
            r: rng.random_range(-1.0..1.0),
            j: rng.random_range(0..n as u32),
            done: rng.random_range(0..4) == 0,
        })
        .collect();
    for kind in [TdLoss::Mse, TdLoss::Huber { delta: 0.3 }] {
        let q = rand_mat(&mut rng, n, m);
        let f = |x: MatRef<'_, f64>| {
            dqn_core::td_loss(x, qt.as_ref(), &trs, 0.9, 0.5, kind, Some((-3.0, 3.0)))
        };
        let rep = check_loss(f, q.as_ref(), EPS, TOL);
        assert!(rep.passed(), "{kind:?}: {rep}");
        // Through a Q-network too (parameters and inputs).
        let net = dqn_core::DdqnParams {
            hidden: vec![7],
            loss: kind,
            ..Default::default()
        }
        .network(4, 3)
        .cast::<f64>();
        let x = rand_mat(&mut rng, n, 4);
        let (gp, gx) = check_mlp(&net, x.as_ref(), f, EPS, TOL);
        assert!(gp.passed() && gx.passed(), "{gp} / {gx}");
    }
}

#[test]
fn world_model_loss_gradient_passes_finite_differences() {
    let mut rng = StdRng::seed_from_u64(8);
    let s = 4;
    let logits = rand_mat(&mut rng, 3, N_ACTIONS * s);
    let trs: Vec<(usize, usize, usize)> = (0..10)
        .map(|_| {
            (
                rng.random_range(0..3),
                rng.random_range(0..N_ACTIONS),
                rng.random_range(0..s),
            )
        })
        .collect();
    let rep = check_loss(
        |x| urlab::learn::wm::model_loss(x, &trs, s),
        logits.as_ref(),
        EPS,
        TOL,
    );
    assert!(rep.passed(), "{rep}");
}

// ---------------------------------------------------------------- RL (dqn)

#[test]
fn double_dqn_solves_goal_tasks() {
    let fx = fixture();
    let rep = fx.train("dqn", 0);
    let native = rep.native().unwrap();
    let acc = fx.mean_accuracy(&fx.goals(6), |t, c| native.infer(t, c).unwrap());
    eprintln!("dqn goal accuracy {acc:.3}");
    assert!(acc >= 0.95, "dqn goal accuracy {acc}");
}

// ---------------------------------------------------------------- WM

#[test]
fn world_model_fits_every_dataset_transition() {
    let fx = fixture();
    let rep = fx.train("wm", 0);
    let params: urlab::learn::wm::WmParams = fx.profile.section("wm").unwrap();
    let model = <urlab::learn::wm::WmLearner as urlab::profile::FromParams>::new(params)
        .unwrap()
        .fit(&fx.ctx(0))
        .unwrap();
    let mut worst = 1.0f64;
    for t in &fx.data.transitions {
        let p = model.next_distribution(t.s, t.a);
        assert_eq!(p.len(), fx.env.n_states());
        assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-4);
        worst = worst.min(p[t.next]);
    }
    eprintln!("world model: min p(true next) = {worst:.5}");
    assert!(worst >= 0.99, "min p(true next) {worst}");
    let phi = rep.features().unwrap().phi();
    assert_eq!(phi.nrows(), fx.env.n_states());
    assert_eq!(
        phi.ncols(),
        fx.profile
            .section::<urlab::learn::wm::WmParams>("wm")
            .unwrap()
            .hidden
            .last()
            .copied()
            .unwrap()
    );
    // WM's native inference plans inside the model and solves goal tasks.
    let native = rep.native().unwrap();
    let acc = fx.mean_accuracy(&fx.goals(4), |t, c| native.infer(t, c).unwrap());
    eprintln!("wm goal accuracy {acc:.3}");
    assert!(acc >= 0.95, "wm goal accuracy {acc}");
}

// ---------------------------------------------------------------- GCRL

#[test]
fn gcrl_solves_goal_tasks_and_refuses_rni() {
    let fx = fixture();
    let rep = fx.train("gcrl", 0);
    let native = rep.native().unwrap();
    // Every goal task: one network, 0 trainable parameters at inference.
    let goals = tasks::goal_suite(&fx.env);
    let acc = fx.mean_accuracy(&goals, |t, c| {
        let inf = native.infer(t, c).unwrap();
        assert_eq!(inf.trainable_params, 0);
        inf
    });
    eprintln!(
        "gcrl goal accuracy (all {} goals) {acc:.3}",
        goals.tasks.len()
    );
    assert!(acc >= 0.95, "gcrl goal accuracy {acc}");
    let rni = tasks::rni_suite(&fx.env, 2, tasks::RNI_SEED);
    match native.infer(&rni.tasks[0], &fx.ctx(0)) {
        Err(urlab::Error::OutsideTaskClass(m)) => assert!(m.contains("RNI")),
        other => panic!("expected OutsideTaskClass, got ok={}", other.is_ok()),
    }
    let phi = rep.features().unwrap().phi();
    assert_eq!(phi.nrows(), fx.env.n_states());
    assert!((0..phi.nrows()).all(|i| (0..phi.ncols()).all(|j| phi[(i, j)].is_finite())));
}

// ---------------------------------------------------------------- X+RL

/// A representation whose features are the identity (one-hot states).
struct OneHot(Mat<f64>);
impl Representation for OneHot {
    fn features(&self) -> Option<&dyn urlab::contract::StateFeatures> {
        Some(self)
    }
}
impl urlab::contract::StateFeatures for OneHot {
    fn phi(&self) -> &Mat<f64> {
        &self.0
    }
}

#[test]
fn rl_head_on_one_hot_features_learns_goal_tasks() {
    let fx = fixture();
    let n = fx.env.n_states();
    let rep = OneHot(Mat::identity(n, n));
    let entry = registry::inference("rl").unwrap();
    assert!(entry.requires.features);
    let phase = entry.build(&fx.profile).unwrap();
    let prepared = phase.prepare(&rep, &fx.ctx(0)).unwrap();
    let acc = fx.mean_accuracy(&fx.goals(6), |t, c| {
        let inf = prepared.infer(t, c).unwrap();
        let h = fx
            .profile
            .section::<urlab::infer::rl::RlParams>("rl")
            .unwrap()
            .q
            .hidden[0];
        assert_eq!(inf.trainable_params, n * h + h + h * N_ACTIONS + N_ACTIONS);
        inf
    });
    eprintln!("one-hot + rl goal accuracy {acc:.3}");
    assert!(acc >= 0.95, "one-hot + rl goal accuracy {acc}");
    // A representation without features is refused at preparation.
    let none = fx.train("dqn", 0);
    assert!(matches!(
        phase.prepare(none.as_ref(), &fx.ctx(0)),
        Err(urlab::Error::Unsupported(_))
    ));
}

#[test]
fn value_based_rows_are_deterministic_for_a_seed() {
    let fx = fixture();
    let task = &fx.goals(3).tasks[1];
    let run = |seed| {
        let rep = fx.train("dqn", 0);
        rep.native()
            .unwrap()
            .infer(task, &fx.ctx(seed))
            .unwrap()
            .policy
    };
    assert_eq!(run(5), run(5));
}

#[test]
fn params_are_validated() {
    use urlab::registry::check_profile;
    check_profile(&Profile::quick()).unwrap();
    for (set, key) in [
        ("dqn.q.tau=0.0", "[dqn] q.tau"),
        ("gcrl.gamma=1.0", "[gcrl] gamma"),
        ("wm.hidden=[]", "[wm] hidden"),
    ] {
        let mut p = Profile::quick();
        p.set(set).unwrap();
        let e = check_profile(&p).unwrap_err();
        assert!(matches!(e, urlab::Error::Param { .. }), "{set}: {e}");
        assert!(e.to_string().contains(key), "{set}: {e}");
    }
    for prof in [Profile::default_profile(), Profile::paper()] {
        check_profile(&prof).unwrap();
    }
    // The paper's Q-network: 121-512-512-512-5 has 588,800 weights.
    let q = &Profile::paper()
        .section::<urlab::learn::dqn::DqnParams>("dqn")
        .unwrap()
        .q;
    let net = q.network(121, 0);
    assert_eq!(net.num_weights(), 588_800);
    assert_eq!(q.num_params(121), net.num_params());
}
