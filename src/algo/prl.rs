//! PPO on one task — a variant, or the mixture of several (each episode one drawn from its
//! seed) — one update per step. A programmatic policy starts as the search graph and follows
//! the paper's schedule (SPEC §2.2): bilevel updates of the cells φ and the architecture W for
//! the first `search_fraction` of the steps, then the most likely program d* is extracted and
//! only its parameters train. An MLP has nothing to search: this is then plain PPO (the `ppo`
//! method).

use std::time::Instant;

use anyhow::Result;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::learner::{Learner, LearnerState, Step, Trained, format_distribution, rounding_note};
use super::{Arrays, ObsNormalizer, Ppo, PpoConfig, RolloutStats, UpdateStats, bilevel_update, extract, searching};
use crate::env::{EnvSpec, make_training_env};
use crate::policy::Critic;
use crate::policy::program::ProgramConfig;
use crate::policy::spec::{AnyActor, rebuild_extracted};

pub const METRICS_HEADER: &str = "update,steps,episodes,mean_return,mean_length,success_rate,policy_loss,value_loss,entropy,\
approx_kl,clip_fraction,actor_lr,depth_distribution";
const TIMING_HEADER: &str = "update,steps,seconds,steps_per_s,rollout_s,update_s";

/// The seed salt of the random stream extraction draws the program's fresh leaves from, in
/// single-task runs and imitation (Reptile draws them from its own stream).
pub const EXTRACT_SALT: u64 = 0x00E7_7AC7;

/// Single-task training of an MLP or a program.
pub struct Prl {
    ppo: Ppo<AnyActor>,
    /// The first training variant: the observation and actions a rebuilt program reads.
    spec: EnvSpec,
    hidden: Vec<usize>,
    total: u64,
    /// Extract once this many steps are done (programs only).
    search_until: u64,
    extract_rng: ChaCha8Rng,
    search_v: Option<Vec<f32>>,
    /// How the program's conditions harden after the search (`conditions`, `crisp_ramp`).
    program: ProgramConfig,
}

impl Prl {
    /// Train (actor, critic) on the mixture of `variants` (one variant: that one) for `steps`
    /// environment steps, from `seed`; a search graph searches for the first
    /// `program.search_fraction` of them, and the program it gives trains with
    /// `program.conditions`, hardening over `program.crisp_ramp` of the rest.
    pub fn new(
        actor: AnyActor,
        critic: Critic,
        variants: &[EnvSpec],
        steps: u64,
        seed: u64,
        ppo: &PpoConfig,
        program: &ProgramConfig,
    ) -> Result<Self> {
        let spec = variants[0];
        let env = make_training_env(variants).map_err(anyhow::Error::msg)?;
        let search_until = if searching(&actor) {
            (steps as f64 * program.search_fraction) as u64
        } else {
            0
        };
        let mut learner = Ppo::new(actor, critic, env, ppo.clone(), seed, steps)?;
        if ppo.normalize_obs {
            learner.set_obs_normalizer(Some(ObsNormalizer::new(spec.make_obs_dim())));
        }
        Ok(Self {
            ppo: learner,
            spec,
            hidden: ppo.hidden.clone(),
            total: steps,
            search_until,
            extract_rng: ChaCha8Rng::seed_from_u64(seed ^ EXTRACT_SALT),
            search_v: None,
            program: program.clone(),
        })
    }
}

/// One `metrics.csv` row's statistics, before the depth distribution.
pub fn metrics_row(update: usize, steps: u64, r: &RolloutStats, u: &UpdateStats) -> String {
    format!(
        "{update},{steps},{},{},{},{},{},{},{},{},{},{}",
        r.episodes,
        r.mean_return,
        r.mean_length,
        r.success_rate(),
        u.policy_loss,
        u.value_loss,
        u.entropy,
        u.approx_kl,
        u.clip_fraction,
        u.actor_lr
    )
}

impl Learner for Prl {
    fn metrics_header(&self) -> &'static str {
        METRICS_HEADER
    }
    fn timing_header(&self) -> &'static str {
        TIMING_HEADER
    }

    fn step(&mut self, progress: &mut dyn FnMut(u64)) -> Result<Step> {
        // The share of the training after the search that this update completes.
        let after = self.search_until as f64;
        let done = (self.ppo.steps_done() + self.ppo.cfg.buffer_size as u64) as f64;
        let share = (done - after) / (self.total as f64 - after).max(1.0);
        self.ppo.actor.set_hardness(self.program.hardness(share));
        let t0 = Instant::now();
        let r = self.ppo.collect();
        let t1 = Instant::now();
        let u = bilevel_update(&mut self.ppo)?;
        let t2 = Instant::now();
        if !(u.policy_loss.is_finite() && u.value_loss.is_finite()) {
            anyhow::bail!(
                "training diverged at update {} (non-finite loss): lower the learning rates",
                self.ppo.updates_done()
            );
        }
        let mut notice = None;
        if searching(&self.ppo.actor) && self.ppo.steps_done() >= self.search_until {
            let e = extract(&self.ppo.actor, &mut self.extract_rng)?;
            notice = Some(e.describe(&format!("{} steps", self.ppo.steps_done())));
            self.search_v = Some(e.v);
            self.ppo.replace_actor(e.program)?;
        }
        progress(self.ppo.cfg.buffer_size as u64);
        let metrics = format!(
            "{},{}",
            metrics_row(self.ppo.updates_done(), self.ppo.steps_done(), &r, &u),
            format_distribution(&self.ppo.actor)
        );
        Ok(Step {
            metrics,
            timing: format!(",{:.4},{:.4}", (t1 - t0).as_secs_f64(), (t2 - t1).as_secs_f64()),
            message: format!("return {:.1} length {:.1}", r.mean_return, r.mean_length),
            notice,
            mean_return: (r.episodes > 0).then_some(r.mean_return),
        })
    }

    fn finished(&self) -> bool {
        self.ppo.steps_done() >= self.total
    }
    fn units_done(&self) -> usize {
        self.ppo.updates_done()
    }
    fn steps_done(&self) -> u64 {
        self.ppo.steps_done()
    }

    fn snapshot(&self) -> (LearnerState, Arrays) {
        let (ppo, mut arrays) = self.ppo.snapshot();
        if let Some(v) = &self.search_v {
            arrays.insert("search_v".into(), v.clone());
        }
        let state = LearnerState::Single {
            ppo,
            policy: self.ppo.actor.spec(),
            extract_rng: self.extract_rng.clone(),
        };
        (state, arrays)
    }

    fn restore(&mut self, state: &LearnerState, arrays: &Arrays) -> Result<()> {
        let LearnerState::Single {
            ppo,
            policy,
            extract_rng,
        } = state
        else {
            anyhow::bail!("the saved state is not a single-task run's");
        };
        if *policy != self.ppo.actor.spec() {
            // Saved after the extraction: continue with a program of the extracted shape.
            let (program, _) = rebuild_extracted(policy, &self.spec.make(), &self.hidden, &self.ppo.actor)?;
            self.ppo.replace_actor(program)?;
        }
        self.ppo.restore(ppo, arrays)?;
        self.extract_rng = extract_rng.clone();
        self.search_v = arrays.get("search_v").cloned();
        Ok(())
    }

    fn policy(&self) -> (&AnyActor, &Critic) {
        (&self.ppo.actor, &self.ppo.critic)
    }
    fn policy_mut(&mut self) -> (&mut AnyActor, &mut Critic) {
        (&mut self.ppo.actor, &mut self.ppo.critic)
    }

    fn budget_note(&self) -> Option<String> {
        let buffer = self.ppo.cfg.buffer_size as u64;
        let updates = self.total.div_ceil(buffer);
        rounding_note(
            self.total,
            updates * buffer,
            &format!("PPO collects whole buffers of {buffer} steps ({updates} updates)"),
        )
    }

    fn trained(&self) -> Trained {
        Trained {
            steps: self.ppo.steps_done(),
            search_distribution: self.search_v.clone(),
            seen: self.ppo.seen().clone(),
            obs_norm: self.ppo.obs_normalizer().cloned(),
            summary: None,
        }
    }
}
