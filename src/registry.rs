//! The single source of truth for learners and inference phases (ripgrep `flags/defs.rs`
//! style). Names are stable: they appear in results, the CLI and the table definitions.
//! Valid (learner, inference) pairs follow from declared capabilities alone.

use crate::error::Result;
use crate::infer::{self, Inference};
use crate::learn::{self, Caps, Learner};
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

pub static LEARNERS: &[LearnerEntry] = &[
    LearnerEntry {
        name: "oracle",
        family: "Oracle",
        summary: "value iteration on the true MDP (exact optimum)",
        caps: Caps::NATIVE,
        build: |_| Ok(Box::new(learn::oracle::OracleLearner)),
    },
    LearnerEntry {
        name: "fb",
        family: "SF",
        summary: "discrete forward-backward representation (two F heads, normalised B), z = E[r B]",
        caps: Caps::NATIVE.with(Caps::FEATURES).with(Caps::LATENT),
        build: |p| Ok(Box::new(learn::fb::FbLearner::new(p.fb.clone())?)),
    },
    LearnerEntry {
        name: "psm",
        family: "PSM",
        summary: "proto successor measures over a codebook of random policies, LP (row generation) inference",
        caps: Caps::NATIVE.with(Caps::FEATURES).with(Caps::LATENT),
        build: |p| Ok(Box::new(learn::psm::PsmLearner::new(p.psm.clone())?)),
    },
    LearnerEntry {
        name: "psm-exact",
        family: "PSM (exact)",
        summary: "exact proto successor measures (null space of the true Bellman flow), LP inference",
        caps: Caps::NATIVE,
        build: |_| {
            Ok(Box::new(learn::psm_exact::PsmExactLearner {
                row_generation: false,
            }))
        },
    },
    LearnerEntry {
        name: "pvf",
        family: "PVF",
        summary: "proto-value functions: normalised-Laplacian eigenvectors, LSPI inference",
        caps: Caps::NATIVE.with(Caps::FEATURES),
        build: |p| Ok(Box::new(learn::pvf::PvfLearner::new(p.pvf.clone())?)),
    },
];

pub static INFERENCES: &[InferenceEntry] = &[
    InferenceEntry {
        name: "native",
        summary: "the family's own reward-based phase",
        requires: Caps::NATIVE,
        build: |_| Ok(Box::new(infer::native::Native)),
    },
    InferenceEntry {
        name: "sf",
        summary: "successor features over the representation's state features, z = least squares of r on phi",
        requires: Caps::FEATURES,
        build: |p| Ok(Box::new(infer::sf::Sf::new(p.sf.clone())?)),
    },
    InferenceEntry {
        name: "ff",
        summary: "fast finetuning: cross-entropy search of the latent, scored by the predicted measure",
        requires: Caps::LATENT,
        build: |p| Ok(Box::new(infer::ff::Ff::new(p.ff.clone())?)),
    },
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
