//! Several variants of one family played as one environment: each episode plays the variant its
//! seed draws, uniformly. `train --method ppo|prl --env stacking:1-4` trains one policy on all of
//! them at once (multi-task training): the joint counterpart of Reptile, whose inner runs each
//! see one variant, and the reinforcement-learning counterpart of imitation, which fits the
//! solver on the same variants at once. It tells "learning from 1–4 by PPO" apart from "Reptile's
//! meta-objective" when a meta-learned policy does not generalise.

use super::{AnyEnv, Env, Step, vec_env::mix64};

/// The variants of one family (same observation, actions and feature names), one active per
/// episode.
#[derive(Clone, Debug)]
pub struct Mixture {
    envs: Vec<AnyEnv>,
    active: usize,
}

/// Mixed into an episode seed before it picks the variant, so the pick does not correlate with
/// what the variant itself draws from the same seed (its layout).
const PICK: u64 = 0x6D69_7874_7572_6521;

impl Mixture {
    /// The mixture of `envs`; an error unless they are at least two environments with the same
    /// observation length, actions and feature names (variants of one family).
    pub fn new(envs: Vec<AnyEnv>) -> Result<Self, String> {
        let Some(first) = envs.first() else {
            return Err("a mixture needs at least one environment".into());
        };
        if envs.iter().any(|e| matches!(e, AnyEnv::Mixture(_))) {
            return Err("a mixture cannot hold a mixture".into());
        }
        let same = |e: &AnyEnv| {
            e.obs_dim() == first.obs_dim()
                && e.action_names() == first.action_names()
                && e.feature_names() == first.feature_names()
        };
        if !envs.iter().all(same) {
            return Err("a mixture's environments must be variants of one family".into());
        }
        Ok(Mixture { envs, active: 0 })
    }

    /// The variant that `seed`'s episode plays (an index into the environments given).
    pub fn pick(&self, seed: u64) -> usize {
        (mix64(seed ^ PICK) % self.envs.len() as u64) as usize
    }

    /// The index of the variant the current episode plays.
    pub fn active(&self) -> usize {
        self.active
    }

    fn env(&self) -> &AnyEnv {
        &self.envs[self.active]
    }
}

impl Env for Mixture {
    fn obs_dim(&self) -> usize {
        self.env().obs_dim()
    }
    fn n_actions(&self) -> usize {
        self.env().n_actions()
    }
    fn action_names(&self) -> &'static [&'static str] {
        self.env().action_names()
    }
    fn feature_names(&self) -> Vec<String> {
        self.env().feature_names()
    }
    fn obs_bounds(&self) -> Vec<(f32, f32)> {
        self.env().obs_bounds()
    }
    /// The longest step limit of the variants: what a buffer of one episode's actions must hold.
    fn max_episode_steps(&self) -> u32 {
        self.envs.iter().map(|e| e.max_episode_steps()).max().unwrap_or(0)
    }
    fn elapsed_steps(&self) -> u32 {
        self.env().elapsed_steps()
    }
    // Never inlined: the mixture's environments are `AnyEnv`s, so inlining this into
    // `AnyEnv`'s dispatch makes that dispatch recursive. Measured (`bench envs`, Stacking-8 and
    // Hiking-8, one pinned core, against the build without `Mixture`): inlined, one environment
    // steps at 0.73–0.77× the speed; like this at 0.87–0.91×, and the vectorised stepper that
    // training uses at 0.95–1.00× (an environment step is about 2 % of a training step).
    #[inline(never)]
    fn reset(&mut self, seed: u64, obs: &mut [f32]) {
        self.active = self.pick(seed);
        self.envs[self.active].reset(seed, obs)
    }
    #[inline(never)]
    fn step(&mut self, action: usize, obs: &mut [f32]) -> Step {
        self.envs[self.active].step(action, obs)
    }
    fn write_obs(&self, obs: &mut [f32]) {
        self.env().write_obs(obs)
    }
    fn optimal_steps(&self) -> Option<u32> {
        self.env().optimal_steps()
    }
    fn solve(&self) -> Option<Vec<usize>> {
        self.env().solve()
    }
    fn render(&self) -> String {
        self.env().render()
    }
    fn scene(&self) -> super::Scene {
        self.env().scene()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{EnvSpec, parse_variants};

    fn stacking_1_to_4() -> Mixture {
        let envs = parse_variants("stacking:1-4")
            .unwrap()
            .iter()
            .map(EnvSpec::make)
            .collect();
        Mixture::new(envs).unwrap()
    }

    #[test]
    fn each_episode_plays_the_variant_its_seed_picks_exactly() {
        let mut mix = stacking_1_to_4();
        let mut counts = [0usize; 4];
        let mut obs = vec![0.0; 35];
        let mut alone = vec![0.0; 35];
        for seed in 0..400u64 {
            mix.reset(seed, &mut obs);
            let k = mix.active();
            counts[k] += 1;
            // The same observation, optimum and transitions as that variant on its own.
            let mut env = EnvSpec::parse(&format!("stacking:{}", k + 1)).unwrap().make();
            env.reset(seed, &mut alone);
            assert_eq!(obs, alone, "seed {seed}");
            assert_eq!(mix.optimal_steps(), env.optimal_steps());
            let plan = env.solve().unwrap();
            let mut last = None;
            for &a in &plan {
                let (s, t) = (mix.step(a, &mut obs), env.step(a, &mut alone));
                assert_eq!((s, &obs), (t, &alone));
                last = Some(s);
            }
            assert!(
                last.unwrap().terminated,
                "the solver's plan completes variant {}",
                k + 1
            );
            // Variant k + 1 stacks k + 1 plates (SPEC §1.2).
            assert_eq!(plan.iter().filter(|&&a| a == 4).count(), k + 1);
        }
        // Uniform: 100 expected per variant out of 400 (binomial sd ≈ 8.7).
        assert!(counts.iter().all(|&c| (65..=135).contains(&c)), "{counts:?}");
        assert_eq!(mix.max_episode_steps(), 500);
    }

    #[test]
    fn only_variants_of_one_family_mix() {
        let hanoi = EnvSpec::parse("hanoi:2").unwrap().make();
        let stacking = EnvSpec::parse("stacking:2").unwrap().make();
        assert!(Mixture::new(vec![hanoi, stacking]).is_err());
        assert!(Mixture::new(vec![]).is_err());
        let inner = AnyEnv::Mixture(stacking_1_to_4());
        assert!(Mixture::new(vec![inner]).is_err());
    }
}
