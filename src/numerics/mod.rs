//! Shared numerics below the families (`learn`) and the inference phases (`infer`), one
//! implementation each: the TD trainer of the measure and successor-feature families
//! ([`td`]: loop, target copies, Adam, Polyak averaging, learning-rate schedule, checkpoints,
//! batch sources), FB's targets and losses on it ([`fb_core`]), the double-DQN core shared by
//! every value-based learner and head ([`dqn_core`]), the latent-conditioned forward network
//! and TD helpers shared by FB and the `sf` phase ([`forward`]), the measure TD losses of the
//! forward-backward families ([`measure_loss`]), one-hot inputs and output conversions of the
//! neural families ([`cells`]), the linear/second-order-cone program helpers behind PSM's
//! inference ([`lp`]), and the minimum-norm least-squares solve ([`linalg`]). Nothing here
//! imports a family or a phase; families never import each other for a shared helper, they
//! find it here.

pub mod cells;
pub mod dqn_core;
pub mod fb_core;
pub mod forward;
pub mod linalg;
pub mod lp;
pub mod measure_loss;
pub mod td;
