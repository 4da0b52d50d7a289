//! Budget profiles: how long each method trains in a reproduction (and in `train --profile`),
//! from seconds (smoke) to the paper's budgets (SPEC §3.3).

use serde::{Deserialize, Serialize};

use super::config::Method;

/// Budgets of a reproduction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Profile {
    /// The main job: the paper's budgets on one seed, by default on Hiking alone with the
    /// paper's four methods (`reproduce` picks those defaults), about 4 minutes on two cores:
    /// the family where the programs' generalisation holds in 5 of 5 screening seeds
    /// (`results/study/clip/hanoi-hiking`, seeds 100–104).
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
    /// Families when `--envs` is not given: the quick profile trains Hiking alone.
    pub fn default_families(self) -> &'static [&'static str] {
        match self {
            Profile::Quick => &["hiking"],
            Profile::Paper | Profile::Smoke => &["hanoi", "stacking", "hiking"],
        }
    }

    /// Seeds per method when `--seeds` is not given: the paper profile reports over 5, the
    /// others are for trying things out.
    pub fn default_seeds(self) -> u64 {
        // (The quick profile's one seed at the paper's budgets is the paper profile's seed 0.)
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
            // The paper's budgets: what makes the quick profile quick is one family and one seed.
            Profile::Quick => Profile::Paper.budgets(),
        }
    }
}
