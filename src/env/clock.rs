//! The reward scheme and step limit shared by the grid worlds (SPEC §1, common rules).

use super::Step;

/// Reward constants *(paper; bonuses from SPEC §1)*.
pub struct Reward;

impl Reward {
    /// Every valid step costs this.
    pub const STEP: f32 = -1.0;
    /// An invalid action costs this (and leaves the state unchanged).
    pub const INVALID: f32 = -2.0;
    /// Bonus for reaching a sub-goal for the first time in the episode.
    pub const SUBGOAL: f32 = 10.0;
    /// Bonus for completing the task; the episode terminates.
    pub const COMPLETION: f32 = 100.0;
}

/// Counts the steps of an episode and turns what a step did into a [`Step`].
#[derive(Clone, Copy, Debug)]
pub struct EpisodeClock {
    elapsed: u32,
    max_steps: u32,
}

impl EpisodeClock {
    pub fn new(max_steps: u32) -> Self {
        Self { elapsed: 0, max_steps }
    }
    pub fn restart(&mut self) {
        self.elapsed = 0;
    }
    pub fn elapsed(&self) -> u32 {
        self.elapsed
    }
    pub fn max_steps(&self) -> u32 {
        self.max_steps
    }
    /// An invalid action: −2, never terminal, truncated at the limit.
    #[inline]
    pub fn invalid(&mut self) -> Step {
        self.finish(Reward::INVALID, false)
    }
    /// A valid move earning `bonus` (0, a sub-goal or the completion bonus).
    #[inline]
    pub fn moved(&mut self, bonus: f32, terminated: bool) -> Step {
        self.finish(Reward::STEP + bonus, terminated)
    }
    #[inline]
    fn finish(&mut self, reward: f32, terminated: bool) -> Step {
        self.elapsed += 1;
        // Termination takes precedence: a task completed on the last allowed step is a success.
        let truncated = !terminated && self.elapsed >= self.max_steps;
        Step {
            reward,
            terminated,
            truncated,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_invalid_actions_are_flagged_invalid() {
        let mut clock = EpisodeClock::new(10);
        assert!(clock.invalid().invalid());
        for bonus in [0.0, Reward::SUBGOAL, Reward::COMPLETION] {
            assert!(
                !clock.moved(bonus, bonus == Reward::COMPLETION).invalid(),
                "bonus {bonus}"
            );
        }
    }
}
