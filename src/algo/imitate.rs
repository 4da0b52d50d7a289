//! Imitation: a policy fitted by supervised learning to the exact solver's actions on the
//! training variants (cross-entropy, Adam), with the same program graph, bilevel search and
//! extraction as PPO's. It tells "the task can be learned from variants 1–4 by this policy
//! class" apart from "PPO / Reptile finds it", and distils a planner into a readable program.
//!
//! Demonstrations are the solver's optimal episodes, with layouts drawn from training episode
//! seeds (top bit set, see [`episode_seed`]: disjoint from evaluation seeds). A recurrent policy
//! learns from chunks of [`CHUNK_EPISODES`] consecutive episodes of one variant, its state
//! carried across their boundaries from zero, as evaluation carries it (SPEC §4).

use anyhow::Result;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::learner::{Learner, LearnerState, Step, Trained, format_distribution};
use super::prl::EXTRACT_SALT;
use super::{Arrays, SeenFeatures, extract, searching};
use crate::env::{Env, EnvSpec, episode_seed};
use crate::nn::{Adam, AdamConfig, clip_grad_norm};
use crate::policy::program::ProgramConfig;
use crate::policy::spec::{AnyActor, PolicySpec, rebuild_extracted};
use crate::policy::{Actor, Critic, Sequences, argmax};

/// How a policy is fitted to the solver (the `[imitate]` section).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, clap::Args)]
#[serde(deny_unknown_fields, default)]
pub struct ImitateConfig {
    /// The policy fitted: mlp (the paper's actor), program-linear or program-gru (the search
    /// graph of [program], then the extracted program).
    #[arg(long = "policy", value_enum, default_value = "program-linear")]
    pub policy: ImitatePolicy,
    /// Full-batch Adam steps: programs search for this many (a cells step and an architecture
    /// step each) and then fine-tune the extracted program for as many; the MLP, and a program
    /// `--init` gives already extracted, train for twice as many.
    #[arg(long = "imitate-iterations", default_value_t = 1500, value_parser = crate::experiment::bounds::bounded(1, MAX_ITERATIONS))]
    pub iterations: usize,
    /// Adam learning rate (constant).
    #[arg(long = "imitate-lr", default_value_t = 1e-2)]
    pub lr: f64,
    /// Sparsity penalty l1·Σ|w| on an extracted program's leaf and condition weights (not
    /// during the search, where it collapses v to depth 1), added to the mean
    /// cross-entropy (0: off). Not in the paper: a prior toward programs of few terms, like the
    /// reference programs (`metaprl reference`).
    #[arg(id = "imitate_l1", long = "imitate-l1", default_value_t = 0.0)]
    pub l1: f64,
}

crate::clap_defaults!(ImitateConfig);

impl ImitateConfig {
    pub fn validate(&self) -> std::result::Result<(), String> {
        if !(1..=MAX_ITERATIONS).contains(&self.iterations) {
            return Err(format!(
                "imitate.iterations must be between 1 and {MAX_ITERATIONS} (got {})",
                self.iterations
            ));
        }
        if !(self.lr.is_finite() && self.lr > 0.0 && self.lr <= 1.0) {
            return Err(format!(
                "imitate.lr (imitation's learning rate) must be in (0, 1] (got {:?})",
                self.lr
            ));
        }
        if !(self.l1.is_finite() && (0.0..=1.0).contains(&self.l1)) {
            return Err(format!("imitate.l1 must be in [0, 1] (got {:?})", self.l1));
        }
        Ok(())
    }
}

/// An upper bound on imitation's Adam steps per phase.
pub const MAX_ITERATIONS: usize = 1_000_000;

/// The policies imitation fits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ImitatePolicy {
    Mlp,
    ProgramLinear,
    ProgramGru,
}

/// Consecutive episodes per chunk of a recurrent policy's data.
pub const CHUNK_EPISODES: usize = 4;
/// Global gradient-norm clip of every step (recurrent chunks can give large gradients).
const MAX_GRAD_NORM: f64 = 1.0;

/// The solver's optimal episodes: observations `[N, D]`, actions, and the chunks (lengths) of
/// consecutive episodes of one variant.
#[derive(Clone, Debug, Default)]
pub struct Demonstrations {
    pub obs_dim: usize,
    pub obs: Vec<f32>,
    pub actions: Vec<u32>,
    pub chunks: Vec<usize>,
    pub episodes: usize,
    /// Each episode's variant (an index into the variants collected) and seed, in order.
    pub seeds: Vec<(usize, u64)>,
}

impl Demonstrations {
    pub fn len(&self) -> usize {
        self.actions.len()
    }
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// Whole episodes of every variant in turn until each holds about `steps / variants` steps.
    pub fn collect(variants: &[EnvSpec], steps: u64, seed: u64) -> Result<Demonstrations> {
        let obs_dim = variants[0].make_obs_dim();
        let mut d = Demonstrations {
            obs_dim,
            ..Default::default()
        };
        let per_variant = (steps / variants.len() as u64).max(1);
        for (v, spec) in variants.iter().enumerate() {
            let mut env = spec.make();
            let mut obs = vec![0.0; obs_dim];
            let (mut taken, mut episode, mut chunk) = (0u64, 0u64, 0usize);
            while taken < per_variant {
                let s = episode_seed(seed, v, episode);
                env.reset(s, &mut obs);
                d.seeds.push((v, s));
                let plan = env
                    .solve()
                    .ok_or_else(|| anyhow::anyhow!("{spec} has no exact solver to imitate"))?;
                for &a in &plan {
                    d.obs.extend_from_slice(&obs);
                    d.actions.push(a as u32);
                    env.step(a, &mut obs);
                }
                taken += plan.len() as u64;
                chunk += plan.len();
                episode += 1;
                d.episodes += 1;
                if (episode as usize).is_multiple_of(CHUNK_EPISODES) {
                    d.chunks.push(std::mem::take(&mut chunk));
                }
            }
            if chunk > 0 {
                d.chunks.push(chunk);
            }
        }
        Ok(d)
    }
}

/// One fitting step's figures.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FitStats {
    /// Mean cross-entropy −log π(a* | s).
    pub loss: f64,
    /// Fraction of states where the greedy action is the solver's.
    pub accuracy: f64,
}

/// Full-batch cross-entropy fitting of `actor`'s active group (or, for a search graph, one
/// step of each group in turn), with one Adam per group.
pub struct Fitter {
    adams: Vec<Adam>,
    grad: Vec<f32>,
    d_log_probs: Vec<f32>,
    seq: Option<Sequences>,
}

impl Fitter {
    pub fn new(actor: &impl Actor, data: &Demonstrations) -> Fitter {
        let adams = actor
            .groups()
            .iter()
            .map(|g| Adam::new(g.len(), AdamConfig::default()))
            .collect();
        let state = actor.state().len();
        let seq = (state > 0).then(|| Sequences {
            lengths: data.chunks.clone(),
            h0: vec![0.0; data.chunks.len() * state],
        });
        Fitter {
            adams,
            grad: vec![0.0; actor.params().len()],
            d_log_probs: Vec::new(),
            seq,
        }
    }

    /// One Adam step of each group in `groups` (in order), at learning rate `lr` with the
    /// sparsity penalty `l1` ([`ImitateConfig::l1`]); reports the first step's loss (without
    /// the penalty) and accuracy.
    pub fn step(
        &mut self,
        actor: &mut impl Actor,
        data: &Demonstrations,
        groups: &[usize],
        lr: f64,
        l1: f64,
    ) -> FitStats {
        let mut first = None;
        for &g in groups {
            actor.set_active_group(g);
            let lp = actor.forward(&data.obs, self.seq.as_ref());
            let n = data.len();
            let a = lp.len() / n;
            let (mut loss, mut right) = (0.0f64, 0usize);
            self.d_log_probs.clear();
            self.d_log_probs.resize(lp.len(), 0.0);
            for (i, &target) in data.actions.iter().enumerate() {
                let row = &lp[i * a..(i + 1) * a];
                loss -= f64::from(row[target as usize]);
                right += usize::from(argmax(row) == target as usize);
                self.d_log_probs[i * a + target as usize] = -1.0 / n as f32;
            }
            first.get_or_insert(FitStats {
                loss: loss / n as f64,
                accuracy: right as f64 / n as f64,
            });
            actor.backward(&self.d_log_probs, &mut self.grad);
            // Never on a search graph: there it moved v to depth 1 (`results/study/l1/`).
            if !actor.is_search() {
                actor.add_l1_grad(l1 as f32, l1 as f32, &mut self.grad);
            }
            actor.restrict_grad(&mut self.grad);
            let range = actor.groups()[g].clone();
            let grad = &mut self.grad[range.clone()];
            clip_grad_norm(grad, MAX_GRAD_NORM);
            self.adams[g].step(&mut actor.params_mut().values_mut()[range], grad, lr);
        }
        actor.set_active_group(0);
        first.unwrap_or_default()
    }
}

pub const IMITATE_HEADER: &str = "iteration,phase,loss,accuracy,depth_distribution";

/// Imitation as a [`Learner`], one full-batch Adam step per unit: a search graph searches for
/// `iterations` steps (a cells step and an architecture step each), then the extracted program
/// fine-tunes for as many; a policy without a search (the MLP, an extracted program) fits for
/// twice as many.
pub struct Imitation {
    actor: AnyActor,
    critic: Critic,
    data: Demonstrations,
    fitter: Fitter,
    cfg: ImitateConfig,
    /// The first training variant: the observation and actions a rebuilt program reads.
    spec: EnvSpec,
    /// Steps done, over both phases.
    done: usize,
    /// Where the program phase starts (None: a single fitting phase).
    search_until: Option<usize>,
    seed: u64,
    search_v: Option<Vec<f32>>,
    last: FitStats,
    /// How the extracted program's conditions harden (`conditions`, `crisp_ramp`).
    program: ProgramConfig,
}

/// The JSON part of an imitation run's state (the parameters and Adam moments are arrays).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImitateState {
    pub done: usize,
    pub policy: PolicySpec,
    pub adam_steps: Vec<i32>,
}

impl Imitation {
    /// Fit `actor` to the solver's demonstrations on `variants` (`steps` of them, episodes from
    /// `seed`).
    pub fn new(
        actor: AnyActor,
        critic: Critic,
        variants: &[EnvSpec],
        (steps, seed): (u64, u64),
        cfg: &ImitateConfig,
        program: &ProgramConfig,
    ) -> Result<Self> {
        let data = Demonstrations::collect(variants, steps, seed)?;
        let fitter = Fitter::new(&actor, &data);
        let search_until = searching(&actor).then_some(cfg.iterations);
        Ok(Self {
            actor,
            critic,
            fitter,
            data,
            cfg: cfg.clone(),
            spec: variants[0],
            done: 0,
            search_until,
            seed,
            search_v: None,
            last: FitStats::default(),
            program: program.clone(),
        })
    }

    fn total(&self) -> usize {
        2 * self.cfg.iterations
    }

    /// The demonstration steps fitted after `done` Adam steps (the run's progress).
    fn fitted(&self, done: usize) -> u64 {
        (self.data.len() as u64 * done as u64) / self.total() as u64
    }

    /// The phase's name and the step's index within it.
    fn phase(&self, step: usize) -> (&'static str, usize) {
        match self.search_until {
            Some(n) if step < n => ("search", step),
            Some(n) => ("program", step - n),
            None => ("fit", step),
        }
    }
}

impl Learner for Imitation {
    fn metrics_header(&self) -> &'static str {
        IMITATE_HEADER
    }
    fn timing_header(&self) -> &'static str {
        "iteration,steps,seconds,steps_per_s"
    }

    fn step(&mut self, progress: &mut dyn FnMut(u64)) -> Result<Step> {
        // The program's conditions harden over the phase after the search.
        let after = self.search_until.unwrap_or(0);
        let share = (self.done + 1).saturating_sub(after) as f64 / (self.total() - after).max(1) as f64;
        self.actor.set_hardness(self.program.hardness(share));
        let groups: &[usize] = if searching(&self.actor) { &[0, 1] } else { &[0] };
        self.last = self
            .fitter
            .step(&mut self.actor, &self.data, groups, self.cfg.lr, self.cfg.l1);
        let (phase, i) = self.phase(self.done);
        let metrics = format!(
            "{i},{phase},{},{},{}",
            self.last.loss,
            self.last.accuracy,
            format_distribution(&self.actor)
        );
        progress(self.fitted(self.done + 1) - self.fitted(self.done));
        self.done += 1;
        let mut notice = None;
        if self.search_until == Some(self.done) {
            let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ EXTRACT_SALT);
            let e = extract(&self.actor, &mut rng)?;
            notice = Some(e.describe(&format!("{} iterations", self.done)));
            self.search_v = Some(e.v);
            self.actor = e.program;
            self.fitter = Fitter::new(&self.actor, &self.data);
        }
        Ok(Step {
            metrics,
            timing: String::new(),
            message: format!("{phase}: loss {:.4} accuracy {:.3}", self.last.loss, self.last.accuracy),
            notice,
            mean_return: None,
        })
    }

    fn finished(&self) -> bool {
        self.done >= self.total()
    }
    fn units_done(&self) -> usize {
        self.done
    }
    fn steps_done(&self) -> u64 {
        self.fitted(self.done)
    }

    fn snapshot(&self) -> (LearnerState, Arrays) {
        let mut arrays = Arrays::new();
        arrays.insert("actor".into(), self.actor.params().to_flat());
        arrays.insert("critic".into(), self.critic.params().to_flat());
        for (i, adam) in self.fitter.adams.iter().enumerate() {
            arrays.insert(format!("adam.{i}.m"), adam.m().to_vec());
            arrays.insert(format!("adam.{i}.v"), adam.v().to_vec());
        }
        if let Some(v) = &self.search_v {
            arrays.insert("search_v".into(), v.clone());
        }
        let state = ImitateState {
            done: self.done,
            policy: self.actor.spec(),
            adam_steps: self.fitter.adams.iter().map(Adam::t).collect(),
        };
        (LearnerState::Imitate(state), arrays)
    }

    fn restore(&mut self, state: &LearnerState, arrays: &Arrays) -> Result<()> {
        let LearnerState::Imitate(state) = state else {
            anyhow::bail!("the saved state is not an imitation run's");
        };
        anyhow::ensure!(state.done <= self.total(), "the saved state is past the run's end");
        anyhow::ensure!(
            state
                .adam_steps
                .iter()
                .all(|&t| (0..=state.done as i64).contains(&i64::from(t))),
            "the saved state's optimiser step counts {:?} do not fit its {} steps",
            state.adam_steps,
            state.done
        );
        if state.policy != self.actor.spec() {
            // Saved after the extraction: continue with a program of the extracted shape.
            let (program, _) = rebuild_extracted(&state.policy, &self.spec.make(), &self.critic.hidden(), &self.actor)?;
            self.actor = program;
            self.fitter = Fitter::new(&self.actor, &self.data);
        }
        let get = |name: &str, len: usize| -> Result<&[f32]> {
            match arrays.get(name) {
                Some(v) if v.len() == len => Ok(v),
                _ => anyhow::bail!("saved imitation state '{name}' is missing or of the wrong length"),
            }
        };
        let actor = get("actor", self.actor.params().len())?.to_vec();
        self.actor.params_mut().set_flat(&actor);
        let critic = get("critic", self.critic.params().len())?.to_vec();
        self.critic.params_mut().set_flat(&critic);
        anyhow::ensure!(
            state.adam_steps.len() == self.fitter.adams.len(),
            "the saved state has {} optimiser groups, the policy {}",
            state.adam_steps.len(),
            self.fitter.adams.len()
        );
        for (i, adam) in self.fitter.adams.iter_mut().enumerate() {
            let len = adam.m().len();
            adam.set_state(
                get(&format!("adam.{i}.m"), len)?,
                get(&format!("adam.{i}.v"), len)?,
                state.adam_steps[i],
            );
        }
        self.done = state.done;
        self.search_v = arrays.get("search_v").cloned();
        Ok(())
    }

    fn policy(&self) -> (&AnyActor, &Critic) {
        (&self.actor, &self.critic)
    }
    fn policy_mut(&mut self) -> (&mut AnyActor, &mut Critic) {
        (&mut self.actor, &mut self.critic)
    }

    fn trained(&self) -> Trained {
        let mut seen = SeenFeatures::new(self.data.obs_dim);
        self.data.obs.chunks(self.data.obs_dim).for_each(|o| seen.observe(o));
        Trained {
            steps: self.data.len() as u64,
            search_distribution: self.search_v.clone(),
            seen,
            obs_norm: None,
            summary: Some(format!(
                "imitated {} solver steps ({} episodes): loss {:.4}, accuracy {:.4} on the demonstrations",
                self.data.len(),
                self.data.episodes,
                self.last.loss,
                self.last.accuracy
            )),
        }
    }
}
