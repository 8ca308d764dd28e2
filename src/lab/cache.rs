//! Representations trained in this process, keyed by what identifies a training: a learner
//! trains once for every table, figure and bench that uses it.

use super::plan::Plan;
use super::record::Diagnostic;
use crate::contract::{Caps, Representation};
use crate::error::{Error, Result};
use crate::registry::LearnerEntry;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// What identifies a trained representation: the learner, a fingerprint of its parameters,
/// the derived training seed, the discount and a fingerprint of the map and dataset.
///
/// Deviation: the parameter fingerprint covers the whole resolved profile (a superset of the
/// learner's own section), since a learner's parameters are not yet addressable by name; two
/// keys can only differ when they should, never collide when they should not.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct CacheKey {
    pub learner: &'static str,
    pub params: String,
    pub seed: u64,
    pub gamma_bits: u64,
    pub world: String,
}

/// A trained representation with its training time and reward-free diagnostics.
pub struct Trained {
    pub rep: Box<dyn Representation>,
    pub train_s: f64,
    /// The representation's [`Representation::diagnostics`], as the records carry them.
    pub diagnostics: Vec<Diagnostic>,
}

/// Representations trained in this process, keyed by [`CacheKey`].
#[derive(Default)]
pub struct RepCache {
    entries: Mutex<HashMap<CacheKey, Arc<Trained>>>,
    trainings: Mutex<Vec<CacheKey>>,
}

impl RepCache {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn key(plan: &Plan, learner: &'static LearnerEntry, seed: usize) -> CacheKey {
        CacheKey {
            learner: learner.name,
            params: plan.provenance.profile_hash.clone(),
            seed: plan.train_context(learner.name, seed).seed,
            gamma_bits: plan.spec.gamma.to_bits(),
            world: plan.worlds[seed].clone(),
        }
    }

    /// The cached representation, or a new training (checked against the learner's declared
    /// capabilities). Failures are not cached.
    pub fn get_or_train(
        &self,
        plan: &Plan,
        learner: &'static LearnerEntry,
        seed: usize,
    ) -> Result<Arc<Trained>> {
        let key = Self::key(plan, learner, seed);
        if let Some(t) = self.entries.lock().expect("cache lock").get(&key) {
            return Ok(t.clone());
        }
        let ctx = plan.train_context(learner.name, seed);
        let t0 = Instant::now();
        let rep = learner
            .build(&plan.spec.profile)
            .and_then(|l| l.train(&ctx))?;
        let train_s = t0.elapsed().as_secs_f64();
        let actual = Caps::of(rep.as_ref());
        if learner.caps != actual {
            return Err(Error::Failed(format!(
                "learner {} declares capabilities {:?} but its representation exposes {:?}",
                learner.name,
                learner.caps.names(),
                actual.names()
            )));
        }
        let diagnostics = rep
            .diagnostics()
            .into_iter()
            .map(|(k, v)| Diagnostic::new(k, v))
            .collect();
        let trained = Arc::new(Trained {
            rep,
            train_s,
            diagnostics,
        });
        self.trainings.lock().expect("cache lock").push(key.clone());
        self.entries
            .lock()
            .expect("cache lock")
            .insert(key, trained.clone());
        Ok(trained)
    }

    /// The representation of (learner, seed) if this cache holds it (no training).
    pub fn cached(
        &self,
        plan: &Plan,
        learner: &'static LearnerEntry,
        seed: usize,
    ) -> Option<Arc<Trained>> {
        let key = Self::key(plan, learner, seed);
        self.entries.lock().expect("cache lock").get(&key).cloned()
    }

    /// Every training this cache ran, in order.
    pub fn trainings(&self) -> Vec<CacheKey> {
        self.trainings.lock().expect("cache lock").clone()
    }
}
