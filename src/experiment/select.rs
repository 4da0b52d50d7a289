//! Model selection on the training variants for Reptile runs ([`ReptileConfig::select_every`],
//! not in the paper): the meta-learned θ moves with every inner run, and a θ that plays one
//! training variant can lose another to the next inner run, so the run may end on the θ that
//! scored best on the training variants instead of the last one. Only training variants and
//! training layouts are played: what the evaluation variants make of θ is never looked at, so
//! the evaluation stays zero-shot.

use std::path::Path;

use anyhow::Result;
use serde::{Deserialize, Serialize};

use super::eval::{Episode, VariantResult, evaluate_seeds};
use crate::algo::{Arrays, ReptileConfig, SelectScore, set_theta, theta};
use crate::env::{EnvSpec, episode_seed};
use crate::policy::Critic;
use crate::policy::spec::AnyActor;

/// Keeps the best-scoring θ seen so far.
pub struct Selection {
    every: usize,
    episodes: usize,
    score: SelectScore,
    /// The first meta-iteration scored (the second half's first).
    from: usize,
    last: usize,
    /// The layouts' seeds: training seeds (top bit set) from a stream of their own.
    seed: u64,
    /// (meta-iteration, score) of every θ scored.
    history: Vec<(usize, f64)>,
    best: Option<Vec<f32>>,
}

/// The JSON part of a [`Selection`]'s resumable state (the best θ is an array).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SelectionState {
    pub history: Vec<(usize, f64)>,
}

/// A training variant's score ([`SelectScore::Steps`]): success × optimum / mean steps, 1 when
/// every episode was optimal.
pub fn score(r: &VariantResult) -> f64 {
    let ratio = r.optimal_steps.map_or(1.0, |o| (o / r.mean_steps.max(1e-9)).min(1.0));
    r.success_rate * ratio
}

/// One episode's share of [`SelectScore::Episodes`]: optimum / steps if it succeeded, else 0.
pub fn episode_score(e: &Episode) -> f64 {
    match (e.success, e.optimum) {
        (false, _) => 0.0,
        (true, None) => 1.0,
        (true, Some(o)) => (o / (e.steps.max(1) as f64)).min(1.0),
    }
}

impl Selection {
    /// None when selection is off; else it scores θ from meta-iteration `from` on (the first
    /// after the search).
    pub fn new(rcfg: &ReptileConfig, seed: u64, from: usize) -> Option<Self> {
        (rcfg.select_every > 0).then(|| Self {
            every: rcfg.select_every,
            episodes: rcfg.select_episodes,
            score: rcfg.select_score,
            from,
            last: rcfg.meta_iterations - 1,
            seed: seed ^ 0x5E1E_C7ED,
            history: Vec::new(),
            best: None,
        })
    }

    /// Score θ after meta-iteration `it` if it is one to score; returns the score.
    pub fn consider(&mut self, it: usize, (actor, critic): (&AnyActor, &Critic), variants: &[EnvSpec]) -> Option<f64> {
        let due = it >= self.from && ((it - self.from + 1).is_multiple_of(self.every) || it == self.last);
        if !due {
            return None;
        }
        let mut played = actor.clone();
        let total: f64 = variants
            .iter()
            .enumerate()
            .map(|(v, spec)| {
                let seeds = (0..self.episodes as u64).map(|j| episode_seed(self.seed, v, j));
                let mut per_episode = 0.0;
                let r = evaluate_seeds(&mut played, spec, seeds, |e| per_episode += episode_score(&e));
                match self.score {
                    SelectScore::Steps => score(&r),
                    SelectScore::Episodes => per_episode / self.episodes as f64,
                }
            })
            .sum();
        let s = total / variants.len() as f64;
        // The latest among equals: later θ trained longer.
        if self.best_score().is_none_or(|b| s >= b) {
            self.best = Some(theta(actor, critic));
        }
        self.history.push((it, s));
        Some(s)
    }

    /// The kept θ's score: the highest so far.
    fn best_score(&self) -> Option<f64> {
        self.history.iter().map(|&(_, s)| s).reduce(f64::max)
    }

    /// The meta-iteration whose θ is kept (the latest of the highest score).
    pub fn best_index(&self) -> Option<usize> {
        self.history
            .iter()
            .fold(None, |b: Option<(usize, f64)>, &(i, s)| match b {
                Some((_, bs)) if bs > s => b,
                _ => Some((i, s)),
            })
            .map(|(i, _)| i)
    }

    /// Put the kept θ into the run's actor and critic (at the end of the run).
    pub fn apply(&self, (actor, critic): (&mut AnyActor, &mut Critic)) {
        if let Some(best) = &self.best {
            set_theta(actor, critic, best);
        }
    }

    pub fn snapshot(&self, arrays: &mut Arrays) -> SelectionState {
        if let Some(best) = &self.best {
            arrays.insert("select.theta".into(), best.clone());
        }
        SelectionState {
            history: self.history.clone(),
        }
    }

    /// Continue from a [`snapshot`](Self::snapshot) of a run whose θ has `theta_len` values.
    pub fn restore(
        &mut self,
        state: &SelectionState,
        arrays: &Arrays,
        theta_len: usize,
    ) -> std::result::Result<(), String> {
        let best = arrays.get("select.theta");
        if best.is_some_and(|b| b.len() != theta_len) || best.is_some() == state.history.is_empty() {
            return Err("the model selection's kept θ does not fit its scores or the policy".into());
        }
        if state.history.iter().any(|&(i, s)| i > self.last || !s.is_finite()) {
            return Err("the model selection's scores are not those of this run".into());
        }
        self.history = state.history.clone();
        self.best = best.cloned();
        Ok(())
    }

    /// `selection.csv`: every θ scored, and which one the run kept.
    pub fn write_csv(&self, out: &Path) -> Result<()> {
        let best = self.best_index();
        let mut text = String::from("meta_iteration,score,kept\n");
        for &(i, s) in &self.history {
            text += &format!("{i},{s},{}\n", u8::from(Some(i) == best));
        }
        super::checkpoint::write_atomically(&out.join("selection.csv"), |p| Ok(std::fs::write(p, &text)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::{PpoConfig, Reptile};
    use crate::env::Family;
    use crate::policy::Actor;
    use crate::policy::program::reference;
    use crate::policy::spec::AnyActor;
    use rand::SeedableRng;

    fn result(success: f64, steps: f64, optimum: Option<f64>) -> VariantResult {
        VariantResult {
            env: "stacking".into(),
            variant: "stacking:2".into(),
            episodes: 10,
            mean_steps: steps,
            success_rate: success,
            mean_return: 0.0,
            optimal_steps: optimum,
        }
    }

    #[test]
    fn an_episode_scores_its_optimum_over_its_steps_if_it_succeeded() {
        let e = |steps, success, optimum| {
            episode_score(&Episode {
                steps,
                success,
                optimum,
            })
        };
        assert_eq!(e(7, true, Some(7.0)), 1.0);
        assert_eq!(e(14, true, Some(7.0)), 0.5);
        assert_eq!(e(500, false, Some(7.0)), 0.0);
        assert_eq!(e(7, false, Some(7.0)), 0.0, "a failure scores 0 however short");
        assert_eq!(e(500, true, None), 1.0);
    }

    #[test]
    fn a_score_is_success_times_optimum_over_steps() {
        assert_eq!(score(&result(1.0, 7.0, Some(7.0))), 1.0);
        assert_eq!(score(&result(0.5, 14.0, Some(7.0))), 0.25);
        assert_eq!(score(&result(0.0, 500.0, Some(7.0))), 0.0);
        // No optimum (CartPole): the success alone.
        assert_eq!(score(&result(0.8, 400.0, None)), 0.8);
    }

    /// A Reptile run on Stacking 1–2 whose actor is the reference program, 8 meta-iterations,
    /// selection every 2 from the second half (iterations 4..8).
    fn setup() -> (Reptile, Vec<EnvSpec>, Selection) {
        setup_scored(SelectScore::Steps)
    }

    fn setup_scored(score: SelectScore) -> (Reptile, Vec<EnvSpec>, Selection) {
        let variants = vec![
            EnvSpec::parse("stacking:1").unwrap(),
            EnvSpec::parse("stacking:2").unwrap(),
        ];
        let rcfg = ReptileConfig {
            meta_iterations: 8,
            select_every: 2,
            select_episodes: 4,
            select_score: score,
            ..ReptileConfig::default()
        };
        let ppo = PpoConfig::default();
        let actor = AnyActor::Program(reference::for_family(Family::Stacking).unwrap());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let critic = crate::policy::critic(variants[0].make_obs_dim(), &ppo.hidden, &mut rng).into();
        let reptile = Reptile::new(
            actor,
            critic,
            &variants,
            8 * 2048,
            7,
            &ppo,
            &rcfg,
            &crate::policy::program::ProgramConfig::default(),
        )
        .unwrap();
        (reptile, variants, Selection::new(&rcfg, 7, 4).unwrap())
    }

    #[test]
    fn selection_scores_the_second_half_and_keeps_the_best_theta() {
        for score in [SelectScore::Steps, SelectScore::Episodes] {
            keeps_the_best_theta(score);
        }
    }

    fn keeps_the_best_theta(score: SelectScore) {
        let (mut reptile, variants, mut sel) = setup_scored(score);
        let good = reptile.actor.params().to_flat();
        // A broken program: every leaf weight and bias negated.
        let bad: Vec<f32> = good.iter().map(|w| -w).collect();
        let mut scored = Vec::new();
        for it in 0..8 {
            let params = if it == 5 { &good } else { &bad };
            reptile.actor.params_mut().set_flat(params);
            scored.push(sel.consider(it, (&reptile.actor, &reptile.critic), &variants));
        }
        // Due: 5 and 7 (every 2 from 4), and 7 as the last.
        assert!(scored[..5].iter().all(Option::is_none), "{scored:?}");
        assert_eq!(
            scored[5],
            Some(1.0),
            "the reference is optimal on every training layout"
        );
        assert!(scored[6].is_none());
        assert!(scored[7].unwrap() < 0.5, "{scored:?}");
        assert_eq!(sel.best_index(), Some(5));
        sel.apply((&mut reptile.actor, &mut reptile.critic));
        assert_eq!(reptile.actor.params().to_flat(), good);
    }

    #[test]
    fn a_worse_theta_after_the_best_does_not_replace_it() {
        // Scored at every iteration from 4: broken, reference, broken, broken. The third and
        // fourth tie the first and score below the kept one, so the kept θ stays the reference.
        let (mut reptile, variants, _) = setup();
        let rcfg = ReptileConfig {
            meta_iterations: 8,
            select_every: 1,
            select_episodes: 4,
            ..ReptileConfig::default()
        };
        let mut sel = Selection::new(&rcfg, 7, 4).unwrap();
        let good = reptile.actor.params().to_flat();
        let bad: Vec<f32> = good.iter().map(|w| -w).collect();
        for it in 0..8 {
            reptile.actor.params_mut().set_flat(if it == 5 { &good } else { &bad });
            sel.consider(it, (&reptile.actor, &reptile.critic), &variants);
        }
        let scores: Vec<f64> = sel.history.iter().map(|&(_, s)| s).collect();
        assert_eq!(scores.len(), 4, "{:?}", sel.history);
        assert!(
            scores[1] == 1.0 && scores[0] < 0.5 && scores[2] == scores[0],
            "{scores:?}"
        );
        assert_eq!(sel.best_index(), Some(5));
        sel.apply((&mut reptile.actor, &mut reptile.critic));
        assert_eq!(reptile.actor.params().to_flat(), good);
    }

    #[test]
    fn the_latest_of_equal_scores_is_kept_and_the_state_round_trips() {
        let (mut reptile, variants, mut sel) = setup();
        let good = reptile.actor.params().to_flat();
        // Equally optimal, different parameters: the reference's weights doubled.
        let doubled: Vec<f32> = good.iter().map(|w| 2.0 * w).collect();
        for it in 0..8 {
            reptile
                .actor
                .params_mut()
                .set_flat(if it == 7 { &doubled } else { &good });
            sel.consider(it, (&reptile.actor, &reptile.critic), &variants);
        }
        assert_eq!(sel.history, vec![(5, 1.0), (7, 1.0)]);
        assert_eq!(sel.best_index(), Some(7));
        let mut arrays = Arrays::new();
        let state = sel.snapshot(&mut arrays);
        let (mut fresh, _, mut restored) = setup();
        let len = theta(&fresh.actor, &fresh.critic).len();
        assert!(
            restored.restore(&state, &arrays, len + 1).is_err(),
            "a θ of another length"
        );
        restored.restore(&state, &arrays, len).unwrap();
        assert_eq!(restored.history, sel.history);
        restored.apply((&mut fresh.actor, &mut fresh.critic));
        assert_eq!(fresh.actor.params().to_flat(), doubled);
    }
}
