//! The single source of truth for learners and inference phases (ripgrep `flags/defs.rs`
//! style). Names are stable: they appear in results, the CLI and the table definitions.
//! Valid (learner, inference) pairs follow from declared capabilities alone.

use crate::contract::{Caps, Learner};
use crate::error::Result;
use crate::infer::{self, Inference};
use crate::learn;
use crate::profile::Profile;

/// A reward-free learner.
pub struct LearnerEntry {
    /// Stable registry name.
    pub name: &'static str,
    /// The paper's family (Table 3 row name).
    pub family: &'static str,
    /// One line for the CLI help and the README.
    pub summary: &'static str,
    /// Capabilities its representation exposes (checked by the contract tests).
    pub caps: Caps,
    /// Builds the learner with validated parameters from a profile.
    pub build: fn(&Profile) -> Result<Box<dyn Learner>>,
}

/// A reward-based phase.
pub struct InferenceEntry {
    pub name: &'static str,
    pub summary: &'static str,
    /// Capabilities a representation must expose.
    pub requires: Caps,
    pub build: fn(&Profile) -> Result<Box<dyn Inference>>,
}

const fn l(
    name: &'static str,
    family: &'static str,
    caps: Caps,
    summary: &'static str,
    build: fn(&Profile) -> Result<Box<dyn Learner>>,
) -> LearnerEntry {
    LearnerEntry {
        name,
        family,
        summary,
        caps,
        build,
    }
}

const fn i(
    name: &'static str,
    requires: Caps,
    summary: &'static str,
    build: fn(&Profile) -> Result<Box<dyn Inference>>,
) -> InferenceEntry {
    InferenceEntry {
        name,
        summary,
        requires,
        build,
    }
}

/// Every learner: one line each (name, paper family, capabilities, summary, builder).
#[rustfmt::skip]
pub static LEARNERS: &[LearnerEntry] = &[
    l("oracle", "Oracle", learn::oracle::ExactModel::CAPS, "value iteration on the true MDP (exact optimum)", |_| Ok(Box::new(learn::oracle::OracleLearner))),
    l("one-step-exact", "1-step (exact)", learn::one_step_exact::UniformMeasure::CAPS, "greedy on the exact Q of the uniform behaviour policy (one policy-improvement step)", |_| Ok(Box::new(learn::one_step_exact::OneStepExactLearner))),
    l("fb", "SF", learn::fb::FbRep::CAPS, "discrete forward-backward representation (two F heads, normalised B), z = E[r B]", |p| Ok(Box::new(learn::fb::FbLearner::new(p.fb.clone())?))),
    l("psm", "PSM", learn::psm::PsmRep::CAPS, "proto successor measures over a codebook of random policies, LP (row generation) inference", |p| Ok(Box::new(learn::psm::PsmLearner::new(p.psm.clone())?))),
    l("psm-exact", "PSM (exact)", learn::psm_exact::ExactPsm::CAPS, "exact proto successor measures (null space of the true Bellman flow), LP inference", |_| Ok(Box::new(learn::psm_exact::PsmExactLearner { row_generation: false }))),
    l("pvf", "PVF", learn::pvf::PvfRep::CAPS, "proto-value functions: normalised-Laplacian eigenvectors, LSPI inference", |p| Ok(Box::new(learn::pvf::PvfLearner::new(p.pvf.clone())?))),
    l("dqn", "RL", learn::dqn::DqnRecipe::CAPS, "offline double DQN on one-hot states, one network per task", |p| Ok(Box::new(learn::dqn::DqnLearner::new(p.dqn.clone())?))),
    l("wm", "WM", learn::wm::WorldModel::CAPS, "single-step world model p(s'|s,a), then double DQN on model transitions", |p| Ok(Box::new(learn::wm::WmLearner::new(p.wm.clone())?))),
    l("gcrl", "GCRL", learn::gcrl::GoalQ::CAPS, "goal-conditioned double DQN Q(s,a,g), goals relabelled over dataset states", |p| Ok(Box::new(learn::gcrl::GcrlLearner::new(p.gcrl.clone())?))),
    l("diayn", "MISL", learn::diayn::DiaynModel::CAPS, "DIAYN: 10 skills, discriminator on skill occupancies, soft-Q skills, skill search", |p| Ok(Box::new(learn::diayn::Diayn::new(p.diayn.clone())?))),
    l("hilp", "GCRL+SF", learn::hilp::HilpModel::CAPS, "HILP: temporal-distance phi, -||phi(s)-phi(g)|| fit by expectile value learning", |p| Ok(Box::new(learn::hilp::Hilp::new(p.hilp.clone())?))),
    l("acro", "CR", learn::acro::AcroModel::CAPS, "ACRO: multi-step inverse-dynamics encoder (k = 1..14), LayerNorm + tanh output", |p| Ok(Box::new(learn::acro::Acro::new(p.acro.clone())?))),
    l("csf", "MISL+SF", learn::csf::CsfModel::CAPS, "CSF: contrastive phi, (phi(s')-phi(s))^T z - 5 lse_z' with hindsight skills", |p| Ok(Box::new(learn::csf::Csf::new(p.csf.clone())?))),
];

/// Every inference phase: one line each (name, required capabilities, summary, builder).
#[rustfmt::skip]
pub static INFERENCES: &[InferenceEntry] = &[
    i("native", Caps::NATIVE, "the family's own reward-based phase", |_| Ok(Box::new(infer::native::Native))),
    i("sf", Caps::FEATURES, "successor features over the representation's state features, z = least squares of r on phi", |p| Ok(Box::new(infer::sf::Sf::new(p.sf.clone())?))),
    i("rl", Caps::FEATURES, "offline double DQN with a small MLP head on frozen state features", |p| Ok(Box::new(infer::rl::RlHead::new(p.rl.clone())?))),
    i("ff", Caps::LATENT, "fast finetuning: cross-entropy search of the latent, scored by the predicted measure", |p| Ok(Box::new(infer::ff::Ff::new(p.ff.clone())?))),
    i("gpi", Caps::POLICY_SET, "generalised policy improvement: greedy in max_i M_hat_i r over the representation's policy set", |p| Ok(Box::new(infer::gpi::Gpi::new(&p.gpi)?))),
];

pub fn learner(name: &str) -> Option<&'static LearnerEntry> {
    LEARNERS.iter().find(|e| e.name == name)
}

pub fn inference(name: &str) -> Option<&'static InferenceEntry> {
    INFERENCES.iter().find(|e| e.name == name)
}

/// Every (learner, inference) pair whose capabilities match.
pub fn valid_pairs() -> Vec<(&'static LearnerEntry, &'static InferenceEntry)> {
    LEARNERS
        .iter()
        .flat_map(|l| {
            INFERENCES
                .iter()
                .filter(move |i| l.caps.covers(i.requires))
                .map(move |i| (l, i))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_stable_shaped() {
        let mut names: Vec<&str> = LEARNERS.iter().map(|e| e.name).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), LEARNERS.len(), "duplicate learner name");
        let mut names: Vec<&str> = INFERENCES.iter().map(|e| e.name).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), INFERENCES.len(), "duplicate inference name");
        for n in LEARNERS
            .iter()
            .map(|e| e.name)
            .chain(INFERENCES.iter().map(|e| e.name))
        {
            assert!(
                n.chars()
                    .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-'),
                "{n}"
            );
        }
        for e in INFERENCES {
            assert_ne!(
                e.requires,
                Caps::NONE,
                "{} must require a capability",
                e.name
            );
        }
    }
}
