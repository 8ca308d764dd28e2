//! Run profiles: every size, step count and learning rate of every family, in one place.
//! `quick` runs in seconds (CI and tests), `default` is the committed table run, `paper` uses
//! the paper's network sizes. `urlab reproduce --profile P --dry-run` prints one.

use crate::error::{Error, Result};

/// All knobs of one profile.
#[derive(Clone, Debug)]
pub struct Profile {
    pub name: &'static str,
    /// Goal tasks per seed (0 = the whole suite, one per free cell).
    pub goal_tasks: usize,
    /// RNI tasks per seed (0 = the whole committed suite).
    pub rni_tasks: usize,
    /// Seeds per row.
    pub seeds: usize,
    /// PVF (`learn::pvf`).
    pub pvf: crate::learn::pvf::PvfParams,
    /// FB (`learn::fb`).
    pub fb: crate::learn::fb::FbParams,
    /// Successor features over frozen features (`infer::sf`).
    pub sf: crate::infer::sf::SfParams,
    /// Learned PSM (`learn::psm`).
    pub psm: crate::learn::psm::PsmParams,
    /// Fast finetuning of latents (`infer::ff`).
    pub ff: crate::infer::ff::FfParams,
}

impl Profile {
    pub const NAMES: [&'static str; 3] = ["quick", "default", "paper"];

    pub fn quick() -> Self {
        Profile {
            name: "quick",
            goal_tasks: 8,
            rni_tasks: 8,
            seeds: 2,
            pvf: crate::learn::pvf::PvfParams::default(),
            fb: crate::learn::fb::FbParams {
                hidden: 128,
                batch: 128,
                steps: 300,
                lr: 5e-4,
                ..Default::default()
            },
            sf: crate::infer::sf::SfParams {
                hidden: 128,
                batch: 128,
                steps: 300,
                lr: 5e-4,
                ..Default::default()
            },
            psm: crate::learn::psm::PsmParams {
                codes: 16,
                steps: 200,
                lr: 1e-2,
                ..Default::default()
            },
            ff: crate::infer::ff::FfParams::default(),
        }
    }
    pub fn default_profile() -> Self {
        Profile {
            name: "default",
            goal_tasks: 0,
            rni_tasks: 0,
            seeds: 4,
            pvf: crate::learn::pvf::PvfParams::default(),
            fb: crate::learn::fb::FbParams::default(),
            sf: crate::infer::sf::SfParams::default(),
            psm: crate::learn::psm::PsmParams::default(),
            ff: crate::infer::ff::FfParams::default(),
        }
    }
    pub fn paper() -> Self {
        Profile {
            name: "paper",
            ..Self::default_profile()
        }
    }
    pub fn by_name(name: &str) -> Result<Self> {
        match name {
            "quick" => Ok(Self::quick()),
            "default" => Ok(Self::default_profile()),
            "paper" => Ok(Self::paper()),
            other => Err(Error::param(
                "profile",
                "name",
                format!(
                    "unknown profile {other:?}; expected one of {:?}",
                    Self::NAMES
                ),
            )),
        }
    }
}
