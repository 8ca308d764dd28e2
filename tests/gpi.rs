//! The `gpi` phase: the GPI theorem with exact measures (`V^GPI >= max_i V^{pi_i}` at every
//! state, on random tasks), through the registry phase, and its fixed seeded latent sample.

mod common;
use common::random_policy;

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use urlab::contract::{Context, PolicySet, Representation, SetMember};
use urlab::data::Dataset;
use urlab::env::GridWorld;
use urlab::exact;
use urlab::policy::Policy;
use urlab::profile::Profile;
use urlab::registry;
use urlab::tasks::Task;

fn random_task(env: &GridWorld, rng: &mut StdRng, k: usize) -> Task {
    Task {
        name: format!("random_{k}"),
        reward: (0..env.n_states())
            .map(|s| {
                if env.is_free(s) {
                    rng.random_range(-1.0..1.0)
                } else {
                    0.0
                }
            })
            .collect(),
        goal: None,
    }
}

/// A representation whose policy set carries exact measures.
struct ExactSet(Vec<SetMember>);
impl Representation for ExactSet {
    fn policy_set(&self) -> Option<&dyn PolicySet> {
        Some(self)
    }
}
impl PolicySet for ExactSet {
    fn members(
        &self,
        _task: &Task,
        _ctx: &Context,
        _sampled_latents: usize,
    ) -> urlab::Result<Vec<SetMember>> {
        Ok(self
            .0
            .iter()
            .map(|m| SetMember {
                policy: m.policy.clone(),
                measure: m.measure.clone(),
            })
            .collect())
    }
}

fn assert_gpi_theorem(env: &GridWorld, gpi: &Policy, set: &[Policy], task: &Task, gamma: f64) {
    let v_gpi = exact::v_pi(env, gpi, gamma, &task.reward).unwrap();
    let vs: Vec<Vec<f64>> = set
        .iter()
        .map(|pi| exact::v_pi(env, pi, gamma, &task.reward).unwrap())
        .collect();
    let mut strict = 0;
    for &s in env.free_states() {
        let best = vs.iter().map(|v| v[s]).fold(f64::NEG_INFINITY, f64::max);
        assert!(
            v_gpi[s] >= best - 1e-9 * (1.0 + best.abs()),
            "{}: state {s}: V^GPI {} < max_i V^pi_i {best}",
            task.name,
            v_gpi[s]
        );
        strict += (v_gpi[s] > best + 1e-6) as usize;
    }
    // Random policies are far from optimal: GPI must improve strictly somewhere.
    assert!(strict > 0, "{}: GPI never improved on the set", task.name);
}

#[test]
fn gpi_theorem_holds_with_exact_measures_on_random_tasks() {
    let env = GridWorld::four_room();
    let data = Dataset::full_coverage(&env);
    let profile = Profile::quick();
    let gpi = registry::inference("gpi").unwrap().build(&profile).unwrap();
    let mut rng = StdRng::seed_from_u64(12);
    for (k, gamma) in [0.9, 0.99, 0.5].into_iter().enumerate() {
        let set: Vec<Policy> = (0..4)
            .map(|i| random_policy(&env, &mut rng, i % 2 == 0))
            .collect();
        let rep = ExactSet(
            set.iter()
                .map(|pi| SetMember {
                    policy: pi.clone(),
                    measure: exact::successor_measure(&env, pi, gamma).unwrap(),
                })
                .collect(),
        );
        let ctx = common::context(&env, &data, gamma, k as u64);
        let prepared = gpi.prepare(&rep, &ctx).unwrap();
        for t in 0..3 {
            let task = random_task(&env, &mut rng, 10 * k + t);
            let out = prepared.infer(&task, &ctx).unwrap();
            assert_eq!(out.trainable_params, 0);
            assert_gpi_theorem(&env, &out.policy, &set, &task, gamma);
        }
    }
}

#[test]
fn gpi_over_diayn_skills_is_at_least_every_skill() {
    // DIAYN's set carries empirical measures, equal to the exact ones on full coverage: the
    // theorem applies to the trained family itself.
    let fx = common::Fixture::four_room();
    let (env, profile, ctx) = (&fx.env, &fx.profile, fx.ctx(3));
    let rep = registry::learner("diayn")
        .unwrap()
        .build(&profile)
        .unwrap()
        .train(&ctx)
        .unwrap();
    let set = rep.policy_set().expect("diayn declares a policy set");
    let gpi = registry::inference("gpi").unwrap().build(&profile).unwrap();
    let prepared = gpi.prepare(rep.as_ref(), &ctx).unwrap();
    let mut rng = StdRng::seed_from_u64(5);
    for t in 0..3 {
        let task = random_task(&env, &mut rng, t);
        let members = set
            .members(
                &task,
                &ctx,
                profile
                    .section::<urlab::infer::gpi::GpiParams>("gpi")
                    .unwrap()
                    .sampled_latents,
            )
            .unwrap();
        assert_eq!(
            members.len(),
            profile
                .section::<urlab::learn::diayn::DiaynParams>("diayn")
                .unwrap()
                .n_skills
        );
        let policies: Vec<Policy> = members.iter().map(|m| m.policy.clone()).collect();
        for m in &members {
            let exact_m = exact::successor_measure(&env, &m.policy, 0.99).unwrap();
            assert!(exact::measure_error(&env, &m.measure, &exact_m) < 1e-9);
        }
        let out = prepared.infer(&task, &ctx).unwrap();
        assert_gpi_theorem(&env, &out.policy, &policies, &task, 0.99);
    }
}

#[test]
fn latent_sets_are_the_inferred_latent_plus_one_fixed_sample() {
    let fx = common::Fixture::four_room();
    let (env, profile, ctx) = (&fx.env, &fx.profile, fx.ctx(1));
    let rep = registry::learner("psm")
        .unwrap()
        .build(&profile)
        .unwrap()
        .train(&ctx)
        .unwrap();
    let set = rep.policy_set().expect("psm declares a policy set");
    let mut rng = StdRng::seed_from_u64(9);
    let (t1, t2) = (
        random_task(&env, &mut rng, 1),
        random_task(&env, &mut rng, 2),
    );
    let n = profile
        .section::<urlab::infer::gpi::GpiParams>("gpi")
        .unwrap()
        .sampled_latents;
    let a = set.members(&t1, &ctx, n).unwrap();
    let b = set.members(&t2, &ctx, n).unwrap();
    assert_eq!(a.len(), 1 + n);
    // Same seed: the sampled latents (members 1..) predict the same measures on every task.
    for (x, y) in a.iter().zip(&b).skip(1) {
        assert_eq!(x.measure, y.measure);
    }
    // The inferred latent depends on the task; the sample depends on the seed.
    assert_ne!(a[0].measure, b[0].measure);
    let c = set.members(&t1, &ctx.with_seed(2), n).unwrap();
    assert_ne!(a[1].measure, c[1].measure);
}

#[test]
fn beyond_the_paper_gpi_rows_name_compatible_registered_entries() {
    let rows = urlab::lab::tables::BEYOND;
    for label in ["FB+GPI", "PSM+GPI", "MISL+GPI"] {
        let row = rows.iter().find(|r| r.label == label).expect(label);
        let l = registry::learner(row.learner).unwrap();
        let i = registry::inference(row.inference).unwrap();
        assert!(l.caps.covers(i.requires), "{label}");
    }
}

/// PSM's policy set beside its inferred latent is drawn from its codebook: each member is a
/// code's own deterministic policy with that code's fitted measure (not a prior-sphere latent
/// far outside the feasible set, whose greedy policy is not the policy its measure predicts).
#[test]
fn psm_members_are_codebook_policies_with_their_fitted_measures() {
    use urlab::contract::LatentPolicies;
    use urlab::learn::psm;
    use urlab::profile::FromParams;
    let fx = common::Fixture::four_room();
    let ctx = fx.ctx(1);
    let rep = psm::PsmLearner::new(psm::PsmParams {
        codes: 32,
        d: 32,
        ..psm::PsmParams::default()
    })
    .unwrap()
    .fit(&ctx)
    .unwrap();
    let mut rng = StdRng::seed_from_u64(3);
    let task = random_task(&fx.env, &mut rng, 1);
    let members = PolicySet::members(&rep, &task, &ctx, 8).unwrap();
    assert_eq!(members.len(), 9);
    let mut used = Vec::new();
    for m in &members[1..] {
        let k = (0..rep.codes.len())
            .find(|&k| psm::code_policy(rep.codes[k], fx.env.n_states(), &rep.free) == m.policy)
            .expect("a member that is no codebook policy");
        assert!(!used.contains(&k), "code {k} drawn twice");
        used.push(k);
        assert_eq!(m.measure, rep.predicted_measure(&rep.code_weights(k)));
    }
}

/// `other_member_wins`: the share of states where the first member loses the envelope.
#[test]
fn other_member_wins_counts_states_won_by_later_members() {
    use faer::Mat;
    use urlab::env::N_ACTIONS;
    use urlab::infer::gpi::{gpi_policy, other_member_wins};
    let q0 = Mat::from_fn(
        4,
        N_ACTIONS,
        |s, a| if a == 0 { 1.0 + s as f64 } else { 0.0 },
    );
    // The second member is better at states 2 and 3 only.
    let q1 = Mat::from_fn(
        4,
        N_ACTIONS,
        |s, a| if a == 1 && s >= 2 { 10.0 } else { 0.0 },
    );
    let qs = [q0.clone(), q1];
    let pi = gpi_policy(&qs).unwrap();
    assert_eq!(other_member_wins(&qs, &pi, &[0, 1, 2, 3]), 0.5);
    assert_eq!(
        other_member_wins(&qs[..1], &gpi_policy(&[q0]).unwrap(), &[0, 1]),
        0.0
    );
}
