//! An environment whose observation also says which action was taken last: the inner
//! observation followed by the one-hot of the previous action (all zeros at an episode's first
//! step). The policy of `ppo-mix` reads it, as the neural baselines of the programmatic-RL
//! critiques do (a PPO policy with the previous action generalises on Karel, arXiv 2506.14162):
//! an invalid action leaves the state as it was, and only the previous action tells the policy
//! that it just tried it.

use super::{AnyEnv, Env, Step};

/// [`Env`] `inner` with the previous action's one-hot appended to its observation.
#[derive(Clone, Debug)]
pub struct PreviousAction {
    inner: Box<AnyEnv>,
    /// The action taken last in this episode, if any.
    last: Option<usize>,
}

impl PreviousAction {
    pub fn new(inner: AnyEnv) -> Self {
        Self {
            inner: Box::new(inner),
            last: None,
        }
    }
    pub fn inner(&self) -> &AnyEnv {
        &self.inner
    }
    fn write_one_hot(&self, tail: &mut [f32]) {
        tail.fill(0.0);
        if let Some(a) = self.last.filter(|&a| a < tail.len()) {
            tail[a] = 1.0;
        }
    }
}

impl Env for PreviousAction {
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim() + self.inner.n_actions()
    }
    fn n_actions(&self) -> usize {
        self.inner.n_actions()
    }
    fn action_names(&self) -> &'static [&'static str] {
        self.inner.action_names()
    }
    fn feature_names(&self) -> Vec<String> {
        let mut names = self.inner.feature_names();
        names.extend(self.action_names().iter().map(|a| format!("previous_{a}")));
        names
    }
    fn obs_bounds(&self) -> Vec<(f32, f32)> {
        let mut bounds = self.inner.obs_bounds();
        bounds.extend(std::iter::repeat_n((0.0, 1.0), self.n_actions()));
        bounds
    }
    fn max_episode_steps(&self) -> u32 {
        self.inner.max_episode_steps()
    }
    fn elapsed_steps(&self) -> u32 {
        self.inner.elapsed_steps()
    }
    fn scene(&self) -> super::Scene {
        self.inner.scene()
    }
    // Never inlined, as `Mixture`'s: the inner environment is an `AnyEnv`, whose dispatch
    // would otherwise become recursive.
    #[inline(never)]
    fn reset(&mut self, seed: u64, obs: &mut [f32]) {
        let d = self.inner.obs_dim();
        self.inner.reset(seed, &mut obs[..d]);
        self.last = None;
        self.write_one_hot(&mut obs[d..]);
    }
    #[inline(never)]
    fn step(&mut self, action: usize, obs: &mut [f32]) -> Step {
        let d = self.inner.obs_dim();
        let step = self.inner.step(action, &mut obs[..d]);
        self.last = Some(action);
        self.write_one_hot(&mut obs[d..]);
        step
    }
    fn write_obs(&self, obs: &mut [f32]) {
        let d = self.inner.obs_dim();
        self.inner.write_obs(&mut obs[..d]);
        self.write_one_hot(&mut obs[d..]);
    }
    fn optimal_steps(&self) -> Option<u32> {
        self.inner.optimal_steps()
    }
    fn solve(&self) -> Option<Vec<usize>> {
        self.inner.solve()
    }
    fn render(&self) -> String {
        let last = self
            .last
            .and_then(|a| self.action_names().get(a))
            .map_or("none".to_string(), |a| a.to_string());
        format!("{}previous action: {last}\n", self.inner.render())
    }
}

/// `env` as a policy that reads the previous action plays it (`reads` false: as it is).
pub fn for_policy(env: AnyEnv, reads_previous_action: bool) -> AnyEnv {
    if reads_previous_action {
        AnyEnv::PreviousAction(PreviousAction::new(env))
    } else {
        env
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{EnvSpec, parse_variants};

    #[test]
    fn the_observation_ends_in_the_previous_actions_one_hot() {
        let inner = EnvSpec::parse("hanoi:3").unwrap().make();
        let mut env = PreviousAction::new(inner.clone());
        let (d, a) = (inner.obs_dim(), inner.n_actions());
        assert_eq!(env.obs_dim(), d + a);
        assert_eq!(env.feature_names()[d], format!("previous_{}", env.action_names()[0]));
        assert_eq!(env.feature_names().len(), d + a);
        let (mut obs, mut alone) = (vec![9.0; d + a], vec![0.0; d]);
        env.reset(3, &mut obs);
        let mut plain = inner;
        plain.reset(3, &mut alone);
        assert_eq!(&obs[..d], alone.as_slice());
        assert!(obs[d..].iter().all(|&x| x == 0.0), "no previous action at the start");
        // B→A is invalid at the start (B is empty): the state stays, the one-hot says it was tried.
        let s = env.step(2, &mut obs);
        let t = plain.step(2, &mut alone);
        assert_eq!(s, t);
        assert!(s.invalid());
        assert_eq!(&obs[..d], alone.as_slice());
        assert_eq!(&obs[d..], &[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
        let mut full = vec![0.0; d + a];
        env.write_obs(&mut full);
        assert_eq!(full, obs);
        // The solver's plan still completes the wrapped episode.
        env.reset(3, &mut obs);
        let plan = env.solve().unwrap();
        let last = plan.iter().map(|&x| env.step(x, &mut obs)).last().unwrap();
        assert!(last.terminated && plan.len() == 7);
        assert_eq!(obs[d + plan[6]], 1.0);
    }

    #[test]
    fn a_mixture_can_be_wrapped_and_keeps_its_variants() {
        let specs = parse_variants("stacking:1-4").unwrap();
        let mix = crate::env::make_training_env(&specs).unwrap();
        let mut env = for_policy(mix, true);
        assert_eq!(env.obs_dim(), 35 + 5);
        let mut obs = vec![0.0; 40];
        env.reset(11, &mut obs);
        assert_eq!(obs[35..].iter().sum::<f32>(), 0.0);
        env.step(3, &mut obs);
        assert_eq!(obs[35..], [0.0, 0.0, 0.0, 1.0, 0.0]);
        assert!(matches!(
            for_policy(EnvSpec::parse("hiking:2").unwrap().make(), false),
            AnyEnv::Hiking(_)
        ));
    }
}
