//! Skill, goal-conditioned and controllability families (DIAYN, CSF, HILP, ACRO) on the quick
//! profile with fixed seeds. Nothing is timed.

use urlab::data::Dataset;
use urlab::env::GridWorld;
use urlab::learn::{Caps, Context, Learner};
use urlab::profile::Profile;
use urlab::registry;
use urlab::score::{TaskTruth, accuracy};
use urlab::tasks;

fn setup() -> (GridWorld, Dataset, Profile) {
    let env = GridWorld::four_room();
    let data = Dataset::full_coverage(&env);
    (env, data, Profile::quick())
}

#[test]
fn diayn_discriminates_its_skills_and_search_beats_uniform() {
    let (env, data, profile) = setup();
    let ctx = Context {
        env: &env,
        data: &data,
        gamma: 0.99,
        profile: &profile,
        seed: 7,
    };
    let learner = urlab::learn::diayn::Diayn::new(profile.diayn.clone()).unwrap();
    let rep = learner.train(&ctx).unwrap();
    let diag = rep.diagnostics();
    eprintln!("diayn diagnostics: {diag:?}");
    let acc = diag.iter().find(|(n, _)| n == "disc_accuracy").unwrap().1;
    assert!(
        acc > 0.5,
        "discriminator accuracy {acc} not well above chance 0.1"
    );
    let native = rep.native().unwrap();
    let suite = tasks::goal_suite(&env).subset(12);
    let (mut a_skill, mut a_unif) = (0.0, 0.0);
    for task in &suite.tasks {
        let inf = native.infer(task, &ctx).unwrap();
        urlab::policy::validate(&env, &inf.policy, "diayn").unwrap();
        assert_eq!(inf.trainable_params, 0);
        let truth = TaskTruth::new(&env, task, 0.99).unwrap();
        a_skill += accuracy(&env, &inf.policy, &truth);
        a_unif += accuracy(&env, &urlab::policy::uniform(&env), &truth);
    }
    let n = suite.tasks.len() as f64;
    eprintln!(
        "diayn goal accuracy {} vs uniform {}",
        a_skill / n,
        a_unif / n
    );
    assert!(
        a_skill > a_unif,
        "skill search {a_skill} <= uniform {a_unif}"
    );
}
