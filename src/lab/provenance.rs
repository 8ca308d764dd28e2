//! What produced a result: the discount, fingerprints of the map, of each task suite and of the
//! resolved profile, the seed count and the crate version. Every raw record carries these
//! fields; resume and merge refuse a record whose provenance differs from the run's, naming the
//! field, and the Markdown header reports what the records say.
//!
//! A fingerprint is FNV-1a (64 bit) over a canonical text, written as 16 hex digits: the map as
//! its rows of `#` and `.`, a suite as its CSV text (names and rewards), the profile as its
//! resolved TOML (every key of every section, so any changed knob changes it, and a key
//! spelled out at its default does not).

use crate::env::GridWorld;
use crate::error::{Error, Result};
use crate::profile::Profile;
use crate::tasks::{self, Suite};

/// FNV-1a, 64 bit, as 16 lowercase hex digits.
pub fn fingerprint(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// Fingerprint of a map: its dimensions and its free cells, and its slip preset unless the
/// dynamics are the default deterministic ones.
pub fn map_fingerprint(env: &GridWorld) -> String {
    let mut text = format!("{}x{}\n", env.rows(), env.cols());
    for s in 0..env.n_states() {
        text.push(if env.is_free(s) { '.' } else { '#' });
        if (s + 1) % env.cols() == 0 {
            text.push('\n');
        }
    }
    // The dynamics, when not the default (so deterministic runs keep their fingerprint).
    if env.slip() != crate::env::Slip::None {
        text.push_str(&format!("slip {}\n", env.slip()));
    }
    fingerprint(text.as_bytes())
}

/// Fingerprint of a suite as used (after the profile's subset): its CSV text.
pub fn suite_fingerprint(suite: &Suite, n_states: usize) -> String {
    fingerprint(tasks::to_csv(suite, n_states).as_bytes())
}

/// Fingerprint of a resolved profile: its resolved TOML (every key, defaults filled in).
pub fn profile_fingerprint(profile: &Profile) -> Result<String> {
    Ok(fingerprint(
        crate::registry::profile_toml(profile)?.as_bytes(),
    ))
}

/// The provenance of one run (and of each of its records).
#[derive(Clone, Debug, PartialEq)]
pub struct Provenance {
    pub profile: String,
    pub gamma: f64,
    pub map: String,
    pub goal_tasks: String,
    pub rni_tasks: String,
    pub profile_hash: String,
    pub seeds: usize,
    pub version: String,
}

impl Provenance {
    /// The crate version that writes records.
    pub const VERSION: &'static str = env!("CARGO_PKG_VERSION");

    /// `(field, this value, other value)` for every field that differs, in field order.
    pub fn differences(&self, other: &Provenance) -> Vec<(&'static str, String, String)> {
        let pairs = [
            ("profile", self.profile.clone(), other.profile.clone()),
            ("gamma", self.gamma.to_string(), other.gamma.to_string()),
            ("map_fingerprint", self.map.clone(), other.map.clone()),
            (
                "goal_fingerprint",
                self.goal_tasks.clone(),
                other.goal_tasks.clone(),
            ),
            (
                "rni_fingerprint",
                self.rni_tasks.clone(),
                other.rni_tasks.clone(),
            ),
            (
                "profile_fingerprint",
                self.profile_hash.clone(),
                other.profile_hash.clone(),
            ),
            ("n_seeds", self.seeds.to_string(), other.seeds.to_string()),
            ("urlab_version", self.version.clone(), other.version.clone()),
        ];
        pairs.into_iter().filter(|(_, a, b)| a != b).collect()
    }

    /// Ok when `found` (read from `origin`) equals this run's provenance; otherwise an error
    /// naming the first field that differs and both values.
    pub fn check(&self, found: &Provenance, origin: &str, hint: &str) -> Result<()> {
        if found.version.is_empty() {
            return Err(Error::Input(format!(
                "{origin}: field urlab_version is empty: the records were written before records \
                 carried their provenance (gamma, map, suites, profile, seeds); {hint}"
            )));
        }
        match self.differences(found).first() {
            None => Ok(()),
            Some((field, ours, theirs)) => Err(Error::Input(format!(
                "{origin}: field {field} is {theirs:?} in the records but {ours:?} in this run; {hint}"
            ))),
        }
    }
}
