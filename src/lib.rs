//! urlab: a lab for comparing unsupervised RL algorithms through the one object they all
//! approximate, the successor measure (see README.md and the paper it follows, "A Unifying
//! Perspective on Unsupervised RL Algorithms", Appendix G).
//!
//! The modules mirror the paper's two phases:
//! `env -> exact -> data, tasks -> contract -> learn (reward-free), infer (reward-based) -> score
//! -> lab`, with the shared numerics (`numerics`, `nn`, `rng`) below the families and phases.

pub mod ceiling;
pub mod contract;
pub mod coverage;
pub mod data;
pub mod env;
pub mod error;
pub mod exact;
pub mod infer;
pub mod io;
pub mod lab;
pub mod learn;
pub mod morl;
pub mod nn;
pub mod npy;
pub mod numerics;
pub mod params;
pub mod policy;
pub mod profile;
pub mod registry;
pub mod rng;
pub mod score;
pub mod tasks;

pub use error::{Error, Result};
