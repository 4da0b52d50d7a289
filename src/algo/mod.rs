//! Learning algorithms: PPO-Clip (SPEC §3.1), the program search around it (bilevel updates
//! and extraction, SPEC §2.2), and the procedures a run drives step by step through
//! [`Learner`]: single-task training ([`Prl`]), Reptile (SPEC §3.2) and imitation of the solver.

mod bilevel;
mod buffer;
mod imitate;
mod learner;
mod loss;
mod obs_norm;
mod ppo;
mod prl;
mod reptile;
mod reward_scale;
mod seen;
pub mod synthesize;

pub use bilevel::{Extracted, bilevel_update, extract, searching};
pub use buffer::RolloutBuffer;
pub use imitate::{
    CHUNK_EPISODES, Demonstrations, FitStats, Fitter, IMITATE_HEADER, ImitateConfig, ImitatePolicy, ImitateState,
    Imitation,
};
pub use learner::{Learner, LearnerState, Step, Trained, format_distribution};
pub use loss::{LossInputs, Losses, ppo_loss};
pub use obs_norm::ObsNormalizer;
pub use ppo::{
    Arrays, Group, MAX_BUFFER, MAX_EPOCHS, MAX_LAYERS, MAX_WIDTH, Ppo, PpoConfig, PpoState, RolloutStats, UpdateStats,
    chunk_bounds, sample,
};
pub use prl::{EXTRACT_SALT, METRICS_HEADER, Prl, metrics_row};
pub use reptile::{
    Adapted, InnerTask, Iteration, META_HEADER, MetaOptimizer, Outer, Reptile, ReptileConfig, ReptileState,
    SelectScore, adapt, set_theta, theta, variant_for,
};
pub use reward_scale::RewardScaler;
pub use seen::SeenFeatures;
pub use synthesize::{SearchConfig, SearchState, Synthesis};

/// A configuration struct's defaults are its clap defaults: one source of truth for the
/// `--help` text, the TOML documentation and `Default`.
#[macro_export]
macro_rules! clap_defaults {
    ($ty:ty) => {
        impl Default for $ty {
            fn default() -> Self {
                use clap::{Args, FromArgMatches};
                let cmd = <$ty>::augment_args(clap::Command::new("defaults").no_binary_name(true));
                let matches = cmd
                    .try_get_matches_from(Vec::<String>::new())
                    .expect("defaults parse");
                <$ty>::from_arg_matches(&matches).expect("defaults are valid")
            }
        }
    };
}
