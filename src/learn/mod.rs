//! The reward-free phase (paper, Box 3.1): one module per family, and nothing else. Each
//! learner trains on the offline dataset and returns a [`crate::contract::Representation`] that
//! declares what it can do through small capability traits, never through its name. The contract
//! itself (context, traits, capability flags) lives in [`crate::contract`]; helpers shared by
//! several families live in the layers below (`data`, `numerics`, `nn`, `rng`): families never
//! import each other.
//!
//! To add a family: write one module here with a params type (validated by a `validate`
//! method, defaults in its doc), a [`crate::contract::Learner`] impl and a representation
//! implementing the capability traits it has, declared once with
//! [`crate::contract::capabilities!`]; then add one line to [`crate::registry::LEARNERS`] whose
//! caps are that representation's `CAPS`. The contract tests and every inference phase whose
//! required capability the learner declares pick it up.

pub mod acro;
pub mod cfb;
pub mod csf;
pub mod diayn;
pub mod dqn;
pub mod fb;
pub mod gcrl;
pub mod hilp;
pub mod one_step_exact;
pub mod one_step_fb;
pub mod oracle;
pub mod psm;
pub mod psm_exact;
pub mod pvf;
pub mod wm;
