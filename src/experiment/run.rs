//! The one run loop. It drives any [`Learner`] (single-task PPO or PRL, Reptile, imitation) a
//! unit at a time and owns everything around the procedure: the progress bar, one
//! `metrics.csv` row per unit (flushed as written; bit-identical for the same seed), wall-clock
//! figures in `timing.csv`, a resumable state (`resume.safetensors`) every `checkpoint_every`
//! units and on SIGINT, SIGTERM or SIGHUP, continuing from one so that the finished run is
//! byte-identical to an uninterrupted one, model selection (a callback on each unit, like
//! Stable-Baselines3's `EvalCallback`), and the final checkpoint.

use std::fs::{File, OpenOptions};
use std::io::{Seek, SeekFrom, Write};
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};

use super::checkpoint::{self, CheckpointMeta};
use super::config::TrainConfig;
use super::interrupt::{Interrupted, interrupted};
use super::resume::{self, RunState};
use super::select::{Selection, SelectionState};
use super::user_error;
use crate::algo::{Arrays, Learner, ObsNormalizer, SeenFeatures};
use crate::env::EnvSpec;
use crate::policy::Actor;
use crate::policy::Critic;
use crate::policy::spec::AnyActor;

/// What a finished run reports.
#[derive(Clone, Debug)]
pub struct TrainSummary {
    pub steps: u64,
    pub seconds: f64,
    pub last_mean_return: f64,
}

/// A progress bar over environment steps (hidden when stderr is not a terminal).
pub fn progress_bar(total: u64, label: &str) -> ProgressBar {
    let bar = ProgressBar::new(total);
    let style =
        ProgressStyle::with_template("{prefix} [{bar:30}] {human_pos}/{human_len} steps {per_sec} ETA {eta} {msg}")
            .expect("valid template")
            .progress_chars("=> ");
    bar.set_style(style);
    bar.set_prefix(label.to_string());
    bar
}

/// Say something above the progress bar (on stderr when the bar is hidden: no terminal).
pub fn say(bar: &ProgressBar, msg: String) {
    if bar.is_hidden() {
        eprintln!("{msg}")
    } else {
        bar.println(msg)
    }
}

/// A resumable state, its arrays and its environment steps.
type Snapshot = (RunState, Arrays, u64);

/// A learner driven in a run directory.
pub struct Run<'a> {
    pub cfg: &'a TrainConfig,
    /// The first training variant (the checkpoint's observation and actions).
    pub spec: EnvSpec,
    pub out: &'a Path,
    pub bar: &'a ProgressBar,
    pub learner: Box<dyn Learner + 'a>,
    pub selection: Option<Selection>,
    /// Every training variant (what model selection plays).
    pub variants: Vec<EnvSpec>,
}

impl Run<'_> {
    /// Train to the end, from the start or from `saved`, and save the final checkpoint.
    pub fn run(mut self, saved: Option<(RunState, Arrays)>) -> Result<TrainSummary> {
        let headers = (self.learner.metrics_header(), self.learner.timing_header());
        if let Some((state, _)) = &saved {
            self.check_saved(state)?;
        }
        let mut logs = Logs::open(self.out, headers, saved.as_ref().map(|(s, _)| s))?;
        let (mut last_return, mut before) = (None, 0.0);
        if let Some((state, arrays)) = &saved {
            self.restore(state, arrays)?;
            (last_return, before) = (state.last_return, state.seconds);
        }
        let clock = Clock {
            start: Instant::now(),
            before,
        };
        if saved.is_none()
            && let Some(note) = self.learner.budget_note()
        {
            say(self.bar, note);
        }
        while !self.learner.finished() {
            let bar = self.bar;
            // The state before the unit: what a signal in the middle of it saves (the unit is
            // abandoned, and done again on resuming).
            let before = self.state(&logs, clock.seconds(), last_return);
            let step = match self.learner.step(&mut |s| bar.inc(s)) {
                Ok(step) => step,
                Err(_) if interrupted() => return self.stop(before),
                Err(e) => return Err(e),
            };
            if let Some(notice) = step.notice {
                say(self.bar, notice);
            }
            last_return = step.mean_return.or(last_return);
            logs.metrics(&step.metrics)?;
            let (steps, elapsed) = (self.learner.steps_done(), clock.seconds());
            let unit = step.metrics.split(',').next().unwrap_or_default();
            logs.timing(&format!(
                "{unit},{steps},{elapsed:.3},{:.1}{}",
                steps as f64 / elapsed.max(1e-9),
                step.timing
            ))?;
            let scored = self.consider_selection();
            if interrupted() {
                // A score cut short by the signal is no score: then the unit is done again.
                let after = self.state(&logs, clock.seconds(), last_return);
                return self.stop(if scored.is_empty() { after } else { before });
            }
            self.bar.set_message(step.message + &scored);
            let due = (self.learner.units_done() as u64).is_multiple_of(self.cfg.checkpoint_every as u64);
            if due && !self.learner.finished() {
                let (state, arrays, _) = self.state(&logs, clock.seconds(), last_return);
                resume::save(self.out, &state, &arrays, self.cfg)?;
            }
        }
        self.finish()?;
        Ok(TrainSummary {
            steps: self.learner.steps_done(),
            seconds: clock.seconds(),
            last_mean_return: last_return.unwrap_or(f64::NAN),
        })
    }

    fn restore(&mut self, state: &RunState, arrays: &Arrays) -> Result<()> {
        self.learner
            .restore(&state.learner, arrays)
            .map_err(|e| user_error(format!("{}: {e:#}", self.out.join(resume::FILE).display())))?;
        if let Some(sel) = &mut self.selection {
            let (actor, critic) = self.learner.policy();
            sel.restore(
                state.selection.as_ref().unwrap_or(&SelectionState::default()),
                arrays,
                crate::algo::theta(actor, critic).len(),
            )
            .map_err(|e| user_error(format!("{}: {e}", self.out.join(resume::FILE).display())))?;
        }
        self.bar.set_position(self.learner.steps_done());
        Ok(())
    }

    /// A saved state's own figures must agree with the learner's configuration before anything
    /// is rebuilt from it.
    fn check_saved(&self, state: &RunState) -> Result<()> {
        let bad = |why: String| user_error(format!("{}: {why}", self.out.join(resume::FILE).display()));
        if !(state.seconds.is_finite() && state.seconds >= 0.0) {
            return Err(bad(format!("{} seconds trained is no duration", state.seconds)));
        }
        if state.last_return.is_some_and(|r| !r.is_finite()) {
            return Err(bad("the last return is not a number".into()));
        }
        Ok(())
    }

    /// Score θ for model selection after the unit just done; the progress message's suffix.
    fn consider_selection(&mut self) -> String {
        let Some(sel) = &mut self.selection else {
            return String::new();
        };
        let it = self.learner.units_done() - 1;
        sel.consider(it, self.learner.policy(), &self.variants)
            .map_or(String::new(), |s| {
                format!(", θ's score on the training variants {s:.3}")
            })
    }

    /// The resumable state as it stands.
    fn state(&self, logs: &Logs, seconds: f64, last_return: Option<f64>) -> Snapshot {
        let (learner, mut arrays) = self.learner.snapshot();
        let state = RunState {
            metrics_bytes: logs.metrics_bytes,
            timing_bytes: logs.timing_bytes,
            seconds,
            last_return,
            learner,
            selection: self.selection.as_ref().map(|s| s.snapshot(&mut arrays)),
        };
        (state, arrays, self.learner.steps_done())
    }

    /// Save `saved` on a signal and stop.
    fn stop(&self, (state, arrays, steps): Snapshot) -> Result<TrainSummary> {
        resume::save(self.out, &state, &arrays, self.cfg)?;
        Err(Interrupted {
            dir: self.out.display().to_string(),
            steps,
        }
        .into())
    }

    /// Model selection's choice, then the final checkpoint; the resumable state goes.
    fn finish(&mut self) -> Result<()> {
        if let Some(sel) = &self.selection {
            sel.apply(self.learner.policy_mut());
            sel.write_csv(self.out)?;
            if let Some(i) = sel.best_index() {
                say(
                    self.bar,
                    format!("kept θ of meta-iteration {i}, the best on the training variants (selection.csv)"),
                );
            }
        }
        let trained = self.learner.trained();
        let (actor, critic) = self.learner.policy();
        let finite = |p: &crate::nn::ParamSet| p.values().iter().all(|x| x.is_finite());
        if !(finite(actor.params()) && finite(critic.params())) {
            anyhow::bail!("training diverged (non-finite parameters): lower the learning rates");
        }
        let cfg = self.cfg;
        let mut meta = CheckpointMeta::new(
            cfg.method.name(),
            &cfg.env,
            &self.spec,
            trained.steps,
            cfg.seed,
            actor.spec(),
            &cfg.ppo.hidden,
        );
        meta.search_distribution = trained.search_distribution;
        let (mut actor, critic) = raw_policy(actor, critic, trained.obs_norm.as_ref());
        if let Some(program) = actor.program_mut() {
            record_seen(&mut meta, &trained.seen, cfg.program.clip_to_seen);
            // A program trained crisp (`program.conditions = crisp`) plays crisp.
            if program.is_crisp() {
                meta.reading = checkpoint::Reading::Crisp;
            }
            // The simplification checks the program as the checkpoint plays it: clipped.
            program.set_input_clip(meta.input_clip.clone());
            let (out, variants) = (self.out, &self.variants);
            super::simplify::after_training(out, &cfg.program, variants, cfg.seed, &mut meta, &mut actor, self.bar)?;
        }
        checkpoint::save(self.out, &meta, &actor, &critic)?;
        resume::remove(self.out)?;
        if let Some(summary) = trained.summary {
            say(self.bar, summary);
        }
        Ok(())
    }
}

/// What a program's sidecar keeps of the states it was trained on: the features that never
/// varied (`eval --fold-unseen`), and with `clip` their whole range (its
/// `input_clip`, `program.clip_to_seen`).
fn record_seen(meta: &mut CheckpointMeta, seen: &SeenFeatures, clip: bool) {
    meta.constant_features = seen.constant();
    meta.input_clip = if clip { seen.range() } else { None };
}

/// A finished run's policy as its checkpoint reads raw features: a policy trained on
/// normalised observations (`ppo.normalize_obs`) with the statistics folded in.
fn raw_policy(actor: &AnyActor, critic: &Critic, norm: Option<&ObsNormalizer>) -> (AnyActor, Critic) {
    let (mut actor, mut critic) = (actor.clone(), critic.clone());
    if let Some(norm) = norm {
        norm.fold_into(&mut actor, &mut critic);
    }
    (actor, critic)
}

/// `metrics.csv` and `timing.csv`, each row flushed as it is written, their lengths known.
struct Logs {
    metrics: File,
    timing: File,
    metrics_bytes: u64,
    timing_bytes: u64,
}

impl Logs {
    /// New files with their headers, or the saved files cut back to the state's rows.
    fn open(out: &Path, headers: (&str, &str), saved: Option<&RunState>) -> Result<Logs> {
        let (metrics, metrics_bytes) =
            Self::open_one(&out.join("metrics.csv"), headers.0, saved.map(|s| s.metrics_bytes))?;
        let (timing, timing_bytes) = Self::open_one(&out.join("timing.csv"), headers.1, saved.map(|s| s.timing_bytes))?;
        Ok(Logs {
            metrics,
            timing,
            metrics_bytes,
            timing_bytes,
        })
    }

    fn open_one(path: &Path, header: &str, keep: Option<u64>) -> Result<(File, u64)> {
        let mut f = OpenOptions::new()
            .create(true)
            .write(true)
            .truncate(keep.is_none())
            .open(path)
            .with_context(|| format!("opening {}", path.display()))?;
        let len = match keep {
            Some(len) => {
                let have = f.metadata()?.len();
                anyhow::ensure!(
                    have >= len,
                    "{}: {have} bytes, the saved state needs {len} (edited since?)",
                    path.display()
                );
                f.set_len(len)?;
                f.seek(SeekFrom::End(0))?;
                len
            }
            None => {
                writeln!(f, "{header}")?;
                header.len() as u64 + 1
            }
        };
        Ok((f, len))
    }

    fn row(file: &mut File, bytes: &mut u64, line: &str) -> Result<()> {
        writeln!(file, "{line}")?;
        file.flush()?;
        *bytes += line.len() as u64 + 1;
        Ok(())
    }
    fn metrics(&mut self, line: &str) -> Result<()> {
        Self::row(&mut self.metrics, &mut self.metrics_bytes, line)
    }
    fn timing(&mut self, line: &str) -> Result<()> {
        Self::row(&mut self.timing, &mut self.timing_bytes, line)
    }
}

/// The run's clock, continued across a resume.
struct Clock {
    start: Instant,
    before: f64,
}

impl Clock {
    fn seconds(&self) -> f64 {
        self.before + self.start.elapsed().as_secs_f64()
    }
}
