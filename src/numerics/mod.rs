//! Shared numerics below the families (`learn`) and the inference phases (`infer`), one
//! implementation each: the double-DQN core shared by every value-based learner and head, the
//! linear/second-order-cone program helpers behind PSM's inference, and the minimum-norm
//! least-squares solve. Nothing here imports a family or a phase.

pub mod dqn_core;
pub mod linalg;
pub mod lp;
