//! Program search (`metaprl synthesize`, the `program-search` method): the smallest program of
//! the class (SPEC §2.2: an if / else-if chain of depth ≤ 5, linear or GRU conditions, standard
//! or move-shared leaves) that plays the training variants optimally, found by enumeration and
//! exact fits instead of gradient descent. Its data are the exact solver's plans on training
//! episodes only ([`data`]); its score plays those episodes (every one optimal first, then the
//! return, then the fewest terms). Deterministic per seed (the seed draws the training
//! layouts), one thread, and a [`Learner`] like the others: progress, checkpoints and resuming
//! come from the run loop.

mod candidate;
mod data;
mod fit;
mod search;

use std::collections::BTreeSet;

use anyhow::Result;
use serde::{Deserialize, Serialize};

pub use candidate::{Candidate, Condition, Leaf, Ltf, Memory, terms};
pub use data::{Score, TrainingSet, score};
pub use fit::Bits;
pub use search::{Found, Greedy, Searcher, Space};

use super::learner::{Learner, LearnerState, Step, Trained};
use super::{Arrays, SeenFeatures};
use crate::env::EnvSpec;
use crate::policy::Critic;
use crate::policy::program::ProgramConfig;
use crate::policy::spec::{AnyActor, PolicySpec, build, feature_mask};

/// How the program search searches (the `[search]` section).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, clap::Args)]
#[serde(deny_unknown_fields, default)]
pub struct SearchConfig {
    /// Deepest program searched (chain depth: 1 is a single leaf; SPEC's graph holds up to 5).
    #[arg(long = "search-depth", default_value_t = 5)]
    pub max_depth: usize,
    /// Most features one condition's expression reads (1 to 3).
    #[arg(long = "cond-support", default_value_t = 2)]
    pub cond_support: usize,
    /// Most terms of a move-shared leaf (1 to 3).
    #[arg(long = "leaf-support", default_value_t = 3)]
    pub leaf_support: usize,
    /// Most conditions the exhaustive depth-2 stage tries, smallest first.
    #[arg(long = "max-conditions", default_value_t = 300_000)]
    pub max_conditions: usize,
    /// Most linear programmes (standard-leaf fits) per stage: the depth-2 stage's, and each
    /// position of a greedy decision list.
    #[arg(long = "max-fits", default_value_t = 300)]
    pub max_fits: usize,
}

crate::clap_defaults!(SearchConfig);

impl SearchConfig {
    pub fn is_default(&self) -> bool {
        *self == SearchConfig::default()
    }
    pub fn validate(&self) -> std::result::Result<(), String> {
        if !(1..=5).contains(&self.max_depth) {
            return Err("search depth must be between 1 and 5".into());
        }
        if !(1..=3).contains(&self.cond_support) || !(1..=3).contains(&self.leaf_support) {
            return Err("search cond_support and leaf_support must be between 1 and 3".into());
        }
        if !(1..=10_000_000).contains(&self.max_conditions) || !(1..=100_000).contains(&self.max_fits) {
            return Err("search max_conditions must be in 1…1e7 and max_fits in 1…1e5".into());
        }
        Ok(())
    }
}

/// Conditions per unit of the depth-2 stage (a unit is what a checkpoint or a signal waits for).
const BATCH: usize = 2000;

/// The resumable state between two units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SearchState {
    pub done: usize,
    /// Every program found so far, the best first.
    pub found: Vec<Found>,
    pub greedy: Greedy,
    /// Linear programmes the depth-2 stage has solved.
    pub fits: usize,
    /// The depth-2 splits already tried, by hash ([`Bits::split_hash`]).
    pub seen: BTreeSet<u64>,
}

/// The search as a [`Learner`]: unit 0 is depth 1, then the depth-2 batches, then the greedy
/// positions; the policy is the best program so far.
pub struct Synthesis {
    searcher: Searcher,
    state: SearchState,
    actor: AnyActor,
    critic: Critic,
    spec: EnvSpec,
    units: usize,
    batches: usize,
}

impl Synthesis {
    /// A search over `variants`' plans (about `steps` plan steps, training episodes of `seed`).
    pub fn new(
        variants: &[EnvSpec],
        (steps, seed): (u64, u64),
        cfg: &SearchConfig,
        program: &ProgramConfig,
        critic_hidden: &[usize],
    ) -> Result<Self> {
        let set = TrainingSet::collect(variants, steps, seed)?;
        let env = variants[0].make();
        let cond_features: Vec<usize> = match feature_mask("program.cond_features", &program.cond_features, &env)? {
            Some(mask) => (0..mask.len()).filter(|&i| mask[i]).collect(),
            None => (0..set.obs_dim).collect(),
        };
        let space = Space {
            cells: program.cells,
            leaf: program.leaf,
            cond_features,
            cond_support: cfg.cond_support,
            leaf_support: cfg.leaf_support,
            max_depth: cfg.max_depth,
            max_conditions: cfg.max_conditions,
            max_fits: cfg.max_fits,
        };
        let searcher = Searcher::new(set, space);
        let n_conditions = searcher.conditions.len();
        let batches = if cfg.max_depth >= 2 {
            n_conditions.div_ceil(BATCH)
        } else {
            0
        };
        let greedy = cfg.max_depth.saturating_sub(2);
        let shape = crate::policy::program::ProgramShape {
            cells: program.cells,
            depths: vec![1],
            leaf: program.leaf,
        };
        let (actor, critic) = build(&PolicySpec::Program(shape), &env, critic_hidden, seed)?;
        Ok(Synthesis {
            searcher,
            state: SearchState {
                done: 0,
                found: Vec::new(),
                greedy: Greedy::default(),
                fits: 0,
                seen: BTreeSet::new(),
            },
            actor,
            critic,
            spec: variants[0],
            units: 1 + batches + greedy,
            batches,
        })
    }

    /// Score `c` and keep it (the list stays best first).
    fn keep(found: &mut Vec<Found>, f: Found) {
        let at = found.iter().position(|g| f.beats(g)).unwrap_or(found.len());
        found.insert(at, f);
        found.truncate(16);
    }

    /// The best program so far as the policy.
    fn refresh_actor(&mut self) {
        if let Some(best) = self.state.found.first() {
            let program = self.searcher.build(&best.candidate);
            self.actor = AnyActor::Program(program);
        }
    }

    /// Whether the best program so far plays every training episode optimally.
    fn solved(&self) -> bool {
        self.state.found.first().is_some_and(|f| f.score.all_optimal())
    }

    fn unit(&mut self, i: usize) -> Result<String> {
        let searcher = &self.searcher;
        let mut found = Vec::new();
        let what = if i == 0 {
            if let Some(c) = searcher.depth_one() {
                found.push(searcher.judge(c, "depth 1")?);
            }
            "depth 1".to_string()
        } else if i <= self.batches {
            let b = i - 1;
            let range = b * BATCH..((b + 1) * BATCH).min(searcher.conditions.len());
            for c in searcher.depth_two(range, &mut self.state.seen, &mut self.state.fits) {
                found.push(searcher.judge(c, "depth 2")?);
            }
            format!(
                "depth 2, conditions {} of {}",
                (b + 1) * BATCH,
                searcher.conditions.len()
            )
        } else {
            // Greedy lists only while nothing plays every training episode optimally.
            if !self.solved() && !self.state.greedy.done {
                let depth = self.state.greedy.conditions.len() + 1;
                if let Some(c) = searcher.greedy_step(&mut self.state.greedy) {
                    found.push(searcher.judge(c, "greedy")?);
                }
                format!("greedy list, position {depth}")
            } else {
                "greedy list not needed".to_string()
            }
        };
        for f in found {
            Self::keep(&mut self.state.found, f);
        }
        Ok(what)
    }

    fn steps_at(&self, done: usize) -> u64 {
        (self.searcher.set.steps as u64 * done as u64) / self.units as u64
    }

    /// The best program's one-line description.
    fn describe(&self) -> String {
        match self.state.found.first() {
            Some(f) => {
                let [depth, terms, optimal, episodes, _] = f.columns();
                format!(
                    "best: depth {depth}, {terms} terms, {optimal} of {episodes} training episodes optimal ({})",
                    f.stage
                )
            }
            None => "no program yet".into(),
        }
    }
}

pub const SEARCH_HEADER: &str = "unit,stage,depth,terms,optimal,episodes,return";

impl Learner for Synthesis {
    fn metrics_header(&self) -> &'static str {
        SEARCH_HEADER
    }
    fn timing_header(&self) -> &'static str {
        "unit,steps,seconds,steps_per_s"
    }

    fn step(&mut self, progress: &mut dyn FnMut(u64)) -> Result<Step> {
        let i = self.state.done;
        let what = self.unit(i)?;
        self.state.done += 1;
        progress(self.steps_at(i + 1) - self.steps_at(i));
        self.refresh_actor();
        let metrics = match self.state.found.first() {
            Some(f) => format!("{i},{what},{}", f.columns().join(",")),
            None => format!("{i},{what},,,,,"),
        };
        let notice = self.finished().then(|| self.describe());
        Ok(Step {
            metrics,
            timing: String::new(),
            message: format!("{what}: {}", self.describe()),
            notice,
            mean_return: self
                .state
                .found
                .first()
                .map(|f| f.score.total_return / f.score.episodes.max(1) as f64),
        })
    }

    fn finished(&self) -> bool {
        self.state.done >= self.units
    }
    fn units_done(&self) -> usize {
        self.state.done
    }
    fn steps_done(&self) -> u64 {
        self.steps_at(self.state.done)
    }

    fn snapshot(&self) -> (LearnerState, Arrays) {
        (LearnerState::Search(self.state.clone()), Arrays::new())
    }

    fn restore(&mut self, state: &LearnerState, _arrays: &Arrays) -> Result<()> {
        let LearnerState::Search(state) = state else {
            anyhow::bail!("the saved state is not a program search's");
        };
        anyhow::ensure!(state.done <= self.units, "the saved state is past the search's end");
        self.state = state.clone();
        self.refresh_actor();
        Ok(())
    }

    fn policy(&self) -> (&AnyActor, &Critic) {
        (&self.actor, &self.critic)
    }
    fn policy_mut(&mut self) -> (&mut AnyActor, &mut Critic) {
        (&mut self.actor, &mut self.critic)
    }

    fn trained(&self) -> Trained {
        let set = &self.searcher.set;
        let mut seen = SeenFeatures::new(set.obs_dim);
        (0..set.len()).for_each(|r| seen.observe(set.row(r)));
        let _ = &self.spec;
        Trained {
            steps: set.steps as u64,
            search_distribution: None,
            seen,
            obs_norm: None,
            summary: Some(format!(
                "searched programs on {} plan steps ({} distinct states): {}",
                set.steps,
                set.len(),
                self.describe()
            )),
        }
    }
}
