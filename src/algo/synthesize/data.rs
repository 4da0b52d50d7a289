//! What the search sees: the exact solver's plans on training episodes (variants the run trains
//! on, seeds from [`episode_seed`], so never an evaluation seed), and the score of a program:
//! those same episodes played greedily, its recurrent state carried across the episodes of a
//! variant as evaluation carries it (SPEC §4).

use std::collections::HashMap;

use anyhow::{Result, ensure};

use crate::algo::Demonstrations;
use crate::env::{Env, EnvSpec, TRAINING_SEED_BIT};
use crate::policy::{Actor, argmax};

/// The training data of a search: the plans, their distinct states, and the episodes a score
/// plays. Built only by [`TrainingSet::collect`], from training variants and episode seeds.
#[derive(Clone, Debug)]
pub struct TrainingSet {
    variants: Vec<EnvSpec>,
    /// Every episode, in play order: (variant index, seed); each seed has the training bit.
    episodes: Vec<(usize, u64)>,
    /// Distinct (state, plan action) rows: observations `[U, D]` and actions.
    pub obs: Vec<f32>,
    pub actions: Vec<usize>,
    pub obs_dim: usize,
    pub n_actions: usize,
    /// The distinct chunks of consecutive episodes of one variant (a recurrent condition's
    /// state runs through a chunk from zero), as rows.
    pub sequences: Vec<Vec<u32>>,
    /// Plan steps in all.
    pub steps: usize,
}

impl TrainingSet {
    /// The solver's plans on `variants` (about `steps` plan steps in all, episodes from `seed`;
    /// the same episodes imitation fits), and the episodes a score plays.
    pub fn collect(variants: &[EnvSpec], steps: u64, seed: u64) -> Result<TrainingSet> {
        let demos = Demonstrations::collect(variants, steps, seed)?;
        let first = variants[0].make();
        let (d, n_actions) = (demos.obs_dim, first.n_actions());
        let mut index: HashMap<(Vec<u32>, usize), u32> = HashMap::new();
        let (mut obs, mut actions, mut rows) = (Vec::new(), Vec::new(), Vec::with_capacity(demos.len()));
        for (t, &a) in demos.actions.iter().enumerate() {
            let o = &demos.obs[t * d..(t + 1) * d];
            let key = (o.iter().map(|x| x.to_bits()).collect(), a as usize);
            let next = actions.len() as u32;
            let row = *index.entry(key).or_insert_with(|| {
                obs.extend_from_slice(o);
                actions.push(a as usize);
                next
            });
            rows.push(row);
        }
        let mut sequences: Vec<Vec<u32>> = Vec::new();
        let mut at = 0;
        for &len in &demos.chunks {
            let chunk = rows[at..at + len].to_vec();
            at += len;
            if !sequences.contains(&chunk) {
                sequences.push(chunk);
            }
        }
        Ok(TrainingSet {
            variants: variants.to_vec(),
            episodes: demos.seeds.clone(),
            obs,
            actions,
            obs_dim: d,
            n_actions,
            sequences,
            steps: demos.len(),
        })
    }

    /// Distinct rows.
    pub fn len(&self) -> usize {
        self.actions.len()
    }
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }
    pub fn row(&self, r: usize) -> &[f32] {
        &self.obs[r * self.obs_dim..(r + 1) * self.obs_dim]
    }
    /// The episodes a score plays: (variant, seed).
    pub fn episodes(&self) -> impl Iterator<Item = (&EnvSpec, u64)> + '_ {
        self.episodes.iter().map(|&(v, s)| (&self.variants[v], s))
    }
}

/// A program's score on the training episodes: first how many it plays optimally, then its
/// return.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Score {
    pub optimal: usize,
    pub episodes: usize,
    pub total_return: f64,
}

impl Score {
    pub fn all_optimal(&self) -> bool {
        self.optimal == self.episodes
    }
    /// Better on the training episodes: more optimal, then a higher return.
    pub fn beats(&self, other: &Score) -> bool {
        (self.optimal, self.total_return) > (other.optimal, other.total_return)
    }
}

/// Play every training episode greedily with `actor`, its state reset at each variant and
/// carried across that variant's episodes. Only training seeds can be played: a seed without
/// the training bit is an error, whatever built the set.
pub fn score(set: &TrainingSet, actor: &mut impl Actor) -> Result<Score> {
    let mut s = Score::default();
    let mut probs = vec![0.0f32; set.n_actions];
    let mut obs = vec![0.0f32; set.obs_dim];
    let mut current: Option<(EnvSpec, crate::env::AnyEnv)> = None;
    for (spec, seed) in set.episodes() {
        ensure!(seed & TRAINING_SEED_BIT != 0, "the search plays training episodes only");
        if current.as_ref().is_none_or(|(c, _)| c != spec) {
            current = Some((*spec, spec.make()));
            actor.reset_state();
        }
        let env = &mut current.as_mut().expect("an environment").1;
        env.reset(seed, &mut obs);
        let optimum = env.optimal_steps();
        let mut steps = 0u32;
        loop {
            actor.probs(&obs, &mut probs);
            let step = env.step(argmax(&probs), &mut obs);
            steps += 1;
            s.total_return += f64::from(step.reward);
            if step.done() {
                s.optimal += usize::from(step.terminated && Some(steps) == optimum);
                break;
            }
        }
        s.episodes += 1;
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::parse_variants;
    use crate::policy::program::reference;

    /// Every episode the score plays is a training episode of a training variant: its seed has
    /// the training bit (which no evaluation seed has), its variant is one the set was given.
    #[test]
    fn the_score_plays_training_episodes_of_training_variants_only() {
        let variants = parse_variants("hanoi:1-4").unwrap();
        let set = TrainingSet::collect(&variants, 240, 7).unwrap();
        let episodes: Vec<(EnvSpec, u64)> = set.episodes().map(|(v, s)| (*v, s)).collect();
        assert!(episodes.len() >= 4 * 4, "{} episodes", episodes.len());
        for (v, seed) in &episodes {
            assert!(seed & TRAINING_SEED_BIT != 0, "seed {seed:#x} is not a training seed");
            assert!(variants.contains(v), "{v} is not a training variant");
        }
        for v in &variants {
            assert!(episodes.iter().any(|(e, _)| e == v), "{v} never played");
        }
        // The plans cover the states of variants 1–4 and nothing else: 1 + 3 + 7 + 15.
        assert_eq!(set.len(), 26);
    }

    /// A set holding an evaluation seed (which `collect` cannot make) is refused by the score.
    #[test]
    fn the_score_refuses_an_evaluation_seed() {
        let variants = parse_variants("hanoi:1-2").unwrap();
        let mut set = TrainingSet::collect(&variants, 16, 0).unwrap();
        let mut actor = reference::hanoi().unwrap();
        let s = score(&set, &mut actor).unwrap();
        assert!(s.all_optimal() && s.episodes > 0, "{s:?}");
        set.episodes[0].1 &= !TRAINING_SEED_BIT;
        let err = score(&set, &mut actor).unwrap_err();
        assert!(err.to_string().contains("training episodes only"), "{err}");
    }
}
