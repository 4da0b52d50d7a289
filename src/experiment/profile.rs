//! Budget profiles: how long each method trains in a reproduction (and in `train --profile`),
//! from seconds (smoke) to the paper's budgets (SPEC §3.3).

use serde::{Deserialize, Serialize};

use super::config::Method;

/// Budgets of a reproduction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Profile {
    /// Budgets scaled down so all three environments finish in minutes on two cores.
    Quick,
    /// The paper's budgets (SPEC §3.3): PPO 2e6 steps per variant, Reptile 5e6 in 250
    /// meta-iterations, few-shot adaptation 40k steps.
    Paper,
    /// Tiny budgets that only exercise the machinery (tests); the numbers mean nothing.
    Smoke,
}

/// Step budgets of one profile.
#[derive(Clone, Copy, Debug)]
pub struct Budgets {
    pub ppo: u64,
    pub reptile: u64,
    pub reptile_gru: u64,
    pub meta_iterations: usize,
    pub few_shot: u64,
    /// Demonstration steps of imitation.
    pub imitate: u64,
    /// Plan steps of the program search.
    pub search: u64,
}

impl Budgets {
    /// The training steps of `method` under these budgets.
    pub fn steps(&self, method: Method) -> u64 {
        match method {
            Method::Ppo | Method::Prl => self.ppo,
            Method::ReptilePrlGru => self.reptile_gru,
            Method::Imitate => self.imitate,
            Method::ProgramSearch => self.search,
            // The neural baselines on the mixture get Reptile's whole budget.
            Method::ReptilePpo | Method::ReptilePrl | Method::PpoMix | Method::RecurrentPpo => self.reptile,
            // Trained for the few-shot budget on each evaluated variant.
            Method::PpoScratch => self.few_shot,
        }
    }
}

impl Profile {
    /// Seeds per method when `--seeds` is not given: the paper profile reports over 5, the
    /// others are for trying things out.
    pub fn default_seeds(self) -> u64 {
        match self {
            Profile::Paper => 5,
            Profile::Quick | Profile::Smoke => 1,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Profile::Quick => "quick",
            Profile::Paper => "paper",
            Profile::Smoke => "smoke",
        }
    }

    pub fn budgets(self) -> Budgets {
        match self {
            Profile::Paper => Budgets {
                ppo: 2_000_000,
                reptile: 5_000_000,
                reptile_gru: 5_000_000,
                meta_iterations: 250,
                few_shot: 40_000,
                imitate: 8192,
                search: 2048,
            },
            Profile::Smoke => Budgets {
                ppo: 2048,
                reptile: 4096,
                reptile_gru: 1000,
                meta_iterations: 2,
                few_shot: 1000,
                imitate: 512,
                search: 256,
            },
            Profile::Quick => Budgets {
                ppo: 100_000,
                reptile: 200_000,
                reptile_gru: 100_000,
                meta_iterations: 40,
                few_shot: 8_192,
                imitate: 8192,
                search: 2048,
            },
        }
    }
}
