//! Run profiles: every size, step count and learning rate of every family, in one place.
//! `quick` runs in seconds (CI and tests), `default` is the committed table run, `paper` uses
//! the paper's network sizes. `urlab reproduce --profile P --dry-run` prints one.

use crate::error::{Error, Result};
use crate::infer::rl::RlParams;
use crate::learn::acro::AcroParams;
use crate::learn::csf::CsfParams;
use crate::learn::diayn::DiaynParams;
use crate::learn::dqn::DqnParams;
use crate::learn::gcrl::GcrlParams;
use crate::learn::hilp::HilpParams;
use crate::learn::wm::WmParams;
use crate::numerics::dqn_core::DdqnParams;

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
    /// RL (`dqn`): the per-task double DQN.
    pub dqn: DqnParams,
    /// DIAYN (`diayn`).
    pub diayn: DiaynParams,
    /// HILP (`hilp`).
    pub hilp: HilpParams,
    /// ACRO (`acro`).
    pub acro: AcroParams,
    /// CSF (`csf`).
    pub csf: CsfParams,
    /// FB (`learn::fb`).
    pub fb: crate::learn::fb::FbParams,
    /// Successor features over frozen features (`infer::sf`).
    pub sf: crate::infer::sf::SfParams,
    /// Learned PSM (`learn::psm`).
    pub psm: crate::learn::psm::PsmParams,
    /// Fast finetuning of latents (`infer::ff`).
    pub ff: crate::infer::ff::FfParams,
    /// Generalised policy improvement over policy sets (`infer::gpi`).
    pub gpi: crate::infer::gpi::GpiParams,
    /// Multi-objective learners of `urlab morl` (`morl::gpi_ls`).
    pub morl: crate::morl::gpi_ls::MorlParams,
    /// WM (`wm`): the world model and the double DQN run inside it.
    pub wm: WmParams,
    /// GCRL (`gcrl`): the goal-conditioned double DQN.
    pub gcrl: GcrlParams,
    /// X+RL (`rl` inference): the double-DQN head on frozen features.
    pub rl: RlParams,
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
            dqn: DqnParams {
                q: DdqnParams {
                    hidden: vec![64, 64],
                    steps: 800,
                    ..DdqnParams::default()
                },
            },
            diayn: DiaynParams {
                rounds: 15,
                sweeps: 100,
                disc_steps: 30,
                ..DiaynParams::default()
            },
            hilp: HilpParams {
                hidden: vec![128, 128],
                steps: 1500,
                batch: 512,
                ..HilpParams::default()
            },
            acro: AcroParams {
                hidden: vec![128, 128],
                head_hidden: 128,
                walks: 100,
                steps: 800,
                batch: 256,
                ..AcroParams::default()
            },
            csf: CsfParams {
                hidden: vec![128, 128],
                walks: 100,
                steps: 800,
                batch: 256,
                ..CsfParams::default()
            },
            // Full batch (batch >= the 340 transitions), a few hundred steps.
            fb: crate::learn::fb::FbParams {
                hidden: 128,
                steps: 300,
                ..Default::default()
            },
            sf: crate::infer::sf::SfParams {
                hidden: 128,
                steps: 250,
                ..Default::default()
            },
            psm: crate::learn::psm::PsmParams {
                codes: 128,
                ..Default::default()
            },
            ff: crate::infer::ff::FfParams::default(),
            gpi: crate::infer::gpi::GpiParams::default(),
            morl: crate::morl::gpi_ls::MorlParams {
                seeds: 2,
                steps: 4_000,
                ..Default::default()
            },
            wm: WmParams {
                hidden: vec![64, 32],
                steps: 500,
                lr: 3e-3,
                samples_per_pair: 1,
                q: DdqnParams {
                    hidden: vec![64, 64],
                    steps: 800,
                    ..DdqnParams::default()
                },
            },
            gcrl: GcrlParams {
                q: DdqnParams {
                    hidden: vec![64, 64],
                    steps: 3000,
                    lr: 2e-3,
                    tau: 0.1,
                    reward_scale: 0.1,
                    ..DdqnParams::default()
                },
                goals_per_block: 8,
                gamma: Some(0.9),
            },
            rl: RlParams {
                q: DdqnParams {
                    hidden: vec![64],
                    steps: 800,
                    ..DdqnParams::default()
                },
            },
        }
    }
    pub fn default_profile() -> Self {
        Profile {
            name: "default",
            goal_tasks: 0,
            rni_tasks: 0,
            seeds: 4,
            pvf: crate::learn::pvf::PvfParams::default(),
            dqn: DqnParams {
                q: DdqnParams {
                    hidden: vec![64, 64],
                    steps: 1000,
                    ..DdqnParams::default()
                },
            },
            diayn: DiaynParams::default(),
            hilp: HilpParams::default(),
            acro: AcroParams::default(),
            csf: CsfParams::default(),
            fb: crate::learn::fb::FbParams::default(),
            sf: crate::infer::sf::SfParams::default(),
            psm: crate::learn::psm::PsmParams::default(),
            ff: crate::infer::ff::FfParams::default(),
            gpi: crate::infer::gpi::GpiParams::default(),
            morl: crate::morl::gpi_ls::MorlParams::default(),
            wm: WmParams {
                hidden: vec![128, 64],
                steps: 500,
                lr: 3e-3,
                samples_per_pair: 1,
                q: DdqnParams {
                    hidden: vec![64, 64],
                    steps: 1000,
                    ..DdqnParams::default()
                },
            },
            gcrl: GcrlParams {
                q: DdqnParams {
                    hidden: vec![128, 128],
                    steps: 4000,
                    reward_scale: 0.1,
                    ..DdqnParams::default()
                },
                goals_per_block: 8,
                gamma: Some(0.9),
            },
            rl: RlParams {
                q: DdqnParams {
                    hidden: vec![128],
                    steps: 1000,
                    ..DdqnParams::default()
                },
            },
        }
    }
    pub fn paper() -> Self {
        Profile {
            name: "paper",
            // The paper's 121-512-512-512-5 network (588,800 weights).
            dqn: DqnParams { q: paper_q() },
            // HILP's own value network width (the paper fixes no size for it).
            hilp: HilpParams {
                hidden: vec![512, 512, 512],
                ..HilpParams::default()
            },
            wm: WmParams {
                hidden: vec![512, 512],
                steps: 1000,
                lr: 1e-3,
                samples_per_pair: 1,
                q: paper_q(),
            },
            gcrl: GcrlParams {
                q: DdqnParams {
                    hidden: vec![512, 512, 512],
                    steps: 8000,
                    lr: 5e-4,
                    reward_scale: 0.1,
                    ..DdqnParams::default()
                },
                goals_per_block: 8,
                gamma: Some(0.9),
            },
            // A small head on the frozen features (the paper's CR head has 26,112 weights).
            rl: RlParams {
                q: DdqnParams {
                    hidden: vec![256],
                    steps: 2000,
                    ..DdqnParams::default()
                },
            },
            ..Self::default_profile()
        }
    }
    /// Checks every family's params.
    pub fn validate(&self) -> Result<()> {
        self.dqn.validate()?;
        self.wm.validate()?;
        self.gcrl.validate()?;
        self.rl.validate()?;
        Ok(())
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

/// The paper's double-DQN network, 121-512-512-512-5, with more steps for the wider net.
fn paper_q() -> DdqnParams {
    DdqnParams {
        hidden: vec![512, 512, 512],
        steps: 3000,
        lr: 5e-4,
        ..DdqnParams::default()
    }
}
