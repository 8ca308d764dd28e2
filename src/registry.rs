//! The single source of truth for learners and inference phases (ripgrep `flags/defs.rs`
//! style). Names are stable: they appear in results, the CLI and the table definitions.
//! Valid (learner, inference) pairs follow from declared capabilities alone. The registry
//! supplies each params type its section: a [`crate::params::ParamError`] of a family is placed
//! at the family's section and key here (file and line, or the `--set`), never by the family.

use crate::contract::{Caps, Learner};
use crate::error::Result;
use crate::infer::{self, Inference};
use crate::learn;
use crate::profile::{FromParams, Profile};

/// A reward-free learner.
pub struct LearnerEntry {
    /// Stable registry name; also the name of its profile section.
    pub name: &'static str,
    /// The paper's family (Table 3 row name).
    pub family: &'static str,
    /// One line for the CLI help and the README.
    pub summary: &'static str,
    /// Capabilities its representation exposes (checked by the contract tests).
    pub caps: Caps,
    make: fn(&Profile, &str) -> Result<Box<dyn Learner>>,
    resolve: fn(&Profile, &str) -> Result<toml::Table>,
}

/// A reward-based phase.
pub struct InferenceEntry {
    /// Stable registry name; also the name of its profile section.
    pub name: &'static str,
    pub summary: &'static str,
    /// Capabilities a representation must expose.
    pub requires: Caps,
    make: fn(&Profile, &str) -> Result<Box<dyn Inference>>,
    resolve: fn(&Profile, &str) -> Result<toml::Table>,
}

impl LearnerEntry {
    /// The learner, built by its validating constructor from its profile section.
    pub fn build(&self, profile: &Profile) -> Result<Box<dyn Learner>> {
        (self.make)(profile, self.name)
    }
}

impl InferenceEntry {
    /// The phase, built by its validating constructor from its profile section.
    pub fn build(&self, profile: &Profile) -> Result<Box<dyn Inference>> {
        (self.make)(profile, self.name)
    }
}

fn make_learner<T: FromParams + Learner + 'static>(
    p: &Profile,
    section: &str,
) -> Result<Box<dyn Learner>> {
    Ok(Box::new(Placed {
        section: section.to_string(),
        inner: built::<T>(p, section)?,
    }))
}

/// A learner whose parameter faults found only while training (they depend on the data: more
/// features than dataset states, a table too large for the map) are placed in its section.
struct Placed<T> {
    section: String,
    inner: T,
}

impl<T: Learner> Learner for Placed<T> {
    fn train(
        &self,
        ctx: &crate::contract::Context,
    ) -> Result<Box<dyn crate::contract::Representation>> {
        self.inner.train(ctx).map_err(|e| e.placed(&self.section))
    }
}

/// `T` from section `section`: resolved, checked (faults placed at their key), built.
fn built<T: FromParams>(p: &Profile, section: &str) -> Result<T> {
    T::new(p.section(section)?).map_err(|e| p.param_error(section, e))
}

fn make_inference<T: FromParams + Inference + 'static>(
    p: &Profile,
    section: &str,
) -> Result<Box<dyn Inference>> {
    Ok(Box::new(built::<T>(p, section)?))
}

fn resolve<T: FromParams>(p: &Profile, section: &str) -> Result<toml::Table> {
    p.resolved_table::<T::Params>(section)
}

fn resolve_params<T: serde::Serialize + serde::de::DeserializeOwned + Default>(
    p: &Profile,
    section: &str,
) -> Result<toml::Table> {
    p.resolved_table::<T>(section)
}

/// VC-FB from its `[cfb]` section and FB's `[fb]` (a fault of FB's params is placed in `[fb]`).
fn make_cfb(p: &Profile, section: &str) -> Result<Box<dyn Learner>> {
    let fb: learn::fb::FbParams = p.checked("fb")?;
    let c =
        learn::cfb::Cfb::with_fb(p.section(section)?, fb).map_err(|e| p.param_error(section, e))?;
    Ok(Box::new(c))
}

/// A learner whose params are `T::Params`, section `name`.
const fn l<T: FromParams + Learner + 'static>(
    name: &'static str,
    family: &'static str,
    caps: Caps,
    summary: &'static str,
) -> LearnerEntry {
    LearnerEntry {
        name,
        family,
        summary,
        caps,
        make: make_learner::<T>,
        resolve: resolve::<T>,
    }
}

/// An inference phase whose params are `T::Params`, section `name`.
const fn i<T: FromParams + Inference + 'static>(
    name: &'static str,
    requires: Caps,
    summary: &'static str,
) -> InferenceEntry {
    InferenceEntry {
        name,
        summary,
        requires,
        make: make_inference::<T>,
        resolve: resolve::<T>,
    }
}

/// Every learner: one line each (type, name = profile section, paper family, capabilities, summary).
#[rustfmt::skip]
pub static LEARNERS: &[LearnerEntry] = &[
    l::<learn::oracle::OracleLearner>("oracle", "Oracle", learn::oracle::ExactModel::CAPS, "value iteration on the true MDP (exact optimum)"),
    l::<learn::one_step_exact::OneStepExactLearner>("one-step-exact", "1-step (exact)", learn::one_step_exact::UniformMeasure::CAPS, "greedy on the exact Q of the uniform behaviour policy (one policy-improvement step)"),
    l::<learn::fb::FbLearner>("fb", "SF", learn::fb::FbRep::CAPS, "discrete forward-backward representation (two F heads, normalised B), z = E[r B]"),
    l::<learn::one_step_fb::OneStepFbLearner>("one-step-fb", "One-step FB", learn::one_step_fb::OneStepFbRep::CAPS, "forward-backward measure of the behaviour policy (z-free F, normalised B), then one greedy step on F^T z"),
    l::<learn::psm::PsmLearner>("psm", "PSM", learn::psm::PsmRep::CAPS, "proto successor measures over a codebook of random policies, LP (row generation) inference"),
    l::<learn::psm_exact::PsmExactLearner>("psm-exact", "PSM (exact)", learn::psm_exact::ExactPsm::CAPS, "exact proto successor measures (null space of the true Bellman flow), LP inference"),
    l::<learn::pvf::PvfLearner>("pvf", "PVF", learn::pvf::PvfRep::CAPS, "proto-value functions: normalised-Laplacian eigenvectors, LSPI inference"),
    l::<learn::dqn::DqnLearner>("dqn", "RL", learn::dqn::DqnRecipe::CAPS, "offline double DQN on one-hot states, one network per task"),
    l::<learn::wm::WmLearner>("wm", "WM", learn::wm::WorldModel::CAPS, "single-step world model p(s'|s,a), then double DQN on model transitions"),
    l::<learn::gcrl::GcrlLearner>("gcrl", "GCRL", learn::gcrl::GoalQ::CAPS, "goal-conditioned double DQN Q(s,a,g), goals relabelled over dataset states"),
    l::<learn::diayn::Diayn>("diayn", "MISL", learn::diayn::DiaynModel::CAPS, "DIAYN: 10 skills, discriminator on skill occupancies, soft-Q skills, skill search"),
    l::<learn::hilp::Hilp>("hilp", "GCRL+SF", learn::hilp::HilpModel::CAPS, "HILP: temporal-distance phi, -||phi(s)-phi(g)|| fit by expectile value learning"),
    l::<learn::acro::Acro>("acro", "CR", learn::acro::AcroModel::CAPS, "ACRO: multi-step inverse-dynamics encoder (k = 1..14), LayerNorm + tanh output"),
    LearnerEntry { name: "cfb", family: "VC-FB", caps: crate::numerics::fb_core::FbRep::CAPS, summary: "value-conservative FB: FB ([fb]'s params) plus a log-sum-exp penalty on F^T z over actions against the dataset's action", make: make_cfb, resolve: resolve::<learn::cfb::Cfb> },
    l::<learn::csf::Csf>("csf", "MISL+SF", learn::csf::CsfModel::CAPS, "CSF: contrastive phi, (phi(s')-phi(s))^T z - 5 lse_z' with hindsight skills"),
];

/// Every inference phase: one line each (type, name = profile section, required capabilities, summary).
#[rustfmt::skip]
pub static INFERENCES: &[InferenceEntry] = &[
    i::<infer::native::Native>("native", Caps::NATIVE, "the family's own reward-based phase"),
    i::<infer::sf::Sf>("sf", Caps::FEATURES, "successor features over the representation's state features, z = least squares of r on phi"),
    i::<infer::rl::RlHead>("rl", Caps::FEATURES, "offline double DQN with a small MLP head on frozen state features"),
    i::<infer::ff::Ff>("ff", Caps::LATENT, "fast finetuning: cross-entropy search of the latent, scored by the predicted measure"),
    i::<infer::gpi::Gpi>("gpi", Caps::POLICY_SET, "generalised policy improvement: greedy in max_i M_hat_i r over the representation's policy set"),
];

/// Profile sections outside the registry: (name, resolver).
#[allow(clippy::type_complexity)]
pub static OTHER_SECTIONS: &[(&str, fn(&Profile, &str) -> Result<toml::Table>)] = &[
    ("morl", resolve_params::<crate::morl::gpi_ls::MorlParams>),
    ("env", resolve_params::<crate::env::EnvParams>),
    ("data", resolve_data),
];

/// The `[data]` section, validated (left out of the resolved profile at its defaults:
/// [`OMITTED_AT_DEFAULT`]).
fn resolve_data(p: &Profile, section: &str) -> Result<toml::Table> {
    p.checked::<crate::data::DataParams>(section)?;
    p.resolved_table::<crate::data::DataParams>(section)
}

/// Every section of `profile` resolved (defaults filled in), in registry order: learners,
/// inference phases, then [`OTHER_SECTIONS`]. Fails on the first bad key or value, and on a
/// section no entry owns.
pub fn resolve_profile(profile: &Profile) -> Result<Vec<(&'static str, toml::Table)>> {
    let known: Vec<&str> = LEARNERS
        .iter()
        .map(|e| e.name)
        .chain(INFERENCES.iter().map(|e| e.name))
        .chain(OTHER_SECTIONS.iter().map(|(n, _)| *n))
        .collect();
    if let Some(bad) = profile.section_names().find(|s| !known.contains(s)) {
        return Err(profile.unknown_section(bad, &known));
    }
    let mut out = Vec::new();
    for e in LEARNERS {
        e.build(profile)?;
        out.push((e.name, omit_default(profile, e.name, e.resolve)?));
    }
    for e in INFERENCES {
        e.build(profile)?;
        out.push((e.name, (e.resolve)(profile, e.name)?));
    }
    for (name, resolve) in OTHER_SECTIONS {
        out.push((*name, omit_default(profile, name, *resolve)?));
    }
    Ok(out)
}

/// Sections added after results were committed: left out of the resolved profile (an empty
/// table, which [`Profile::to_toml`] skips) while they equal their defaults, so the default
/// profiles' fingerprints, and every committed record, do not change; any non-default key
/// puts the whole section in.
pub const OMITTED_AT_DEFAULT: [&str; 2] = ["data", "cfb"];

fn omit_default(
    profile: &Profile,
    name: &str,
    resolve: fn(&Profile, &str) -> Result<toml::Table>,
) -> Result<toml::Table> {
    let table = resolve(profile, name)?;
    if OMITTED_AT_DEFAULT.contains(&name) {
        let empty = Profile::parse("", "defaults", "defaults", 0)?;
        if table == resolve(&empty, name)? {
            return Ok(toml::Table::new());
        }
    }
    Ok(table)
}

/// Validates every section of `profile` through its owner's constructor (before anything
/// trains).
pub fn check_profile(profile: &Profile) -> Result<()> {
    resolve_profile(profile).map(|_| ())
}

/// The resolved profile as TOML (what `reproduce --dry-run` prints and the fingerprint hashes).
pub fn profile_toml(profile: &Profile) -> Result<String> {
    Ok(profile.to_toml(&resolve_profile(profile)?))
}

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

/// A Markdown table cell: `|` escaped, so a summary such as `||phi(s) - phi(g)||` stays in
/// its column.
fn md_cell(text: &str) -> String {
    text.replace('|', "\\|")
}

/// `a`, `b` as Markdown code spans, comma separated.
fn md_codes<'a>(names: impl IntoIterator<Item = &'a str>) -> String {
    names
        .into_iter()
        .map(|n| format!("`{n}`"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The README's family table, generated from [`LEARNERS`] and [`INFERENCES`] (`urlab list
/// --markdown`; a test fails when the README's copy between the `registry-table` markers
/// drifts): one row per learner (registry name, paper family, capabilities, the inference
/// phases its capabilities allow, module, summary), then one row per inference phase (name,
/// required capabilities, the learners it runs with, module, summary). Modules follow the
/// naming convention `src/learn/<name>.rs` and `src/infer/<name>.rs` with `-` as `_`.
pub fn markdown_table() -> String {
    let mut out = String::new();
    out.push_str("| registry | paper row | capabilities | inference phases (valid pairs) | module | summary |\n");
    out.push_str("|---|---|---|---|---|---|\n");
    for l in LEARNERS {
        let phases = INFERENCES
            .iter()
            .filter(|i| l.caps.covers(i.requires))
            .map(|i| i.name);
        out.push_str(&format!(
            "| `{}` | {} | {} | {} | `src/learn/{}.rs` | {} |\n",
            l.name,
            md_cell(l.family),
            l.caps.names().join(", "),
            md_codes(phases),
            l.name.replace('-', "_"),
            md_cell(l.summary)
        ));
    }
    out.push('\n');
    out.push_str("| inference phase | requires | learners (valid pairs) | module | summary |\n");
    out.push_str("|---|---|---|---|---|\n");
    for i in INFERENCES {
        let learners = LEARNERS
            .iter()
            .filter(|l| l.caps.covers(i.requires))
            .map(|l| l.name);
        out.push_str(&format!(
            "| `{}` | {} | {} | `src/infer/{}.rs` | {} |\n",
            i.name,
            i.requires.names().join(", "),
            md_codes(learners),
            i.name.replace('-', "_"),
            md_cell(i.summary)
        ));
    }
    out
}
