//! What a training procedure shows the run loop that drives it (`experiment::run`): one unit
//! of work at a time (a PPO update, a Reptile meta-iteration, an imitation step), a resumable
//! state between units, and what the final checkpoint records. In the spirit of
//! Stable-Baselines3's `learn()`: the procedure owns its schedule, the loop owns logging,
//! progress, checkpoints, signals and resuming.

use anyhow::Result;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::{Arrays, ImitateState, ObsNormalizer, PpoState, ReptileState, SeenFeatures};
use crate::policy::Critic;
use crate::policy::spec::{AnyActor, PolicySpec};

/// A training procedure, one unit of work per [`step`](Learner::step).
pub trait Learner {
    /// The header of `metrics.csv` (one row per unit).
    fn metrics_header(&self) -> &'static str;
    /// The header of `timing.csv`: the unit's name, `steps,seconds,steps_per_s`, then the
    /// columns of [`Step::timing`].
    fn timing_header(&self) -> &'static str;
    /// One unit of work; `progress` is told of environment steps as they are done.
    fn step(&mut self, progress: &mut dyn FnMut(u64)) -> Result<Step>;
    fn finished(&self) -> bool;
    /// Units done (the checkpoint cadence counts them).
    fn units_done(&self) -> usize;
    /// Environment steps done (or, for imitation, demonstration steps fitted).
    fn steps_done(&self) -> u64;
    /// The state between two units, to resume from exactly.
    fn snapshot(&self) -> (LearnerState, Arrays);
    /// Continue from a [`snapshot`](Learner::snapshot) of a learner of the same configuration.
    fn restore(&mut self, state: &LearnerState, arrays: &Arrays) -> Result<()>;
    /// The policy as it stands.
    fn policy(&self) -> (&AnyActor, &Critic);
    fn policy_mut(&mut self) -> (&mut AnyActor, &mut Critic);
    /// What the final checkpoint records besides the policy.
    fn trained(&self) -> Trained;
    /// How the budget was rounded, when the learner trains other than the steps it was given
    /// (whole rollout buffers): said once, at the start of the run.
    fn budget_note(&self) -> Option<String> {
        None
    }
}

/// The note of [`Learner::budget_note`] when `given` steps round up to `trained`, `why`.
pub fn rounding_note(given: u64, trained: u64, why: &str) -> Option<String> {
    (trained != given).then(|| format!("steps {given}: {why}, so the run trains {trained} steps"))
}

/// What one unit of work reports.
#[derive(Clone, Debug, Default)]
pub struct Step {
    /// Its `metrics.csv` row.
    pub metrics: String,
    /// The learner's own `timing.csv` columns, each with its leading comma.
    pub timing: String,
    /// The progress bar's message.
    pub message: String,
    /// A line worth printing once (the extraction of the program).
    pub notice: Option<String>,
    /// The mean return of the episodes that ended in this unit, if any did.
    pub mean_return: Option<f64>,
}

/// What a finished run's checkpoint records besides the policy.
#[derive(Clone, Debug)]
pub struct Trained {
    pub steps: u64,
    /// v when the program was extracted.
    pub search_distribution: Option<Vec<f32>>,
    /// Every feature's range over the training states.
    pub seen: SeenFeatures,
    /// The observation statistics to fold into the policy (`ppo.normalize_obs`).
    pub obs_norm: Option<ObsNormalizer>,
    /// A closing line for the user.
    pub summary: Option<String>,
}

/// The JSON part of a learner's resumable state.
#[derive(Clone, Debug, Serialize, Deserialize)]
// One per saved state: the size difference between the variants costs nothing.
#[allow(clippy::large_enum_variant)]
pub enum LearnerState {
    /// PPO on one task ([`super::Prl`]).
    Single {
        ppo: PpoState,
        policy: PolicySpec,
        extract_rng: ChaCha8Rng,
    },
    Reptile(ReptileState),
    Imitate(ImitateState),
    /// Program search ([`super::Synthesis`]).
    Search(super::SearchState),
}

/// The architecture distribution v of a program policy, space-separated (empty otherwise).
pub fn format_distribution(actor: &AnyActor) -> String {
    actor.program().map_or(String::new(), |p| {
        p.depth_distribution()
            .iter()
            .map(|v| format!("{v:.4}"))
            .collect::<Vec<_>>()
            .join(" ")
    })
}
