"""A pure-Python Tower of Hanoi Gymnasium env (the baseline of bench/env_throughput.py).

It follows SPEC §1.1 with the goal peg B. metaprl's own environment is `metaprl/Hanoi-v0`
(`pip install ./python`); this file only measures what it replaces.
"""

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class Hanoi(gym.Env):
    """Towers of Hanoi, SPEC §1.1 with goal B, in pure Python: what an SB3 user would write
    without metaprl's environments, kept as the baseline of bench/env_throughput.py.

    Pegs A, B, C (0, 1, 2); discs 1 (smallest) .. n start on A; goal: all on B.
    Actions: 0 A->B, 1 A->C, 2 B->A, 3 B->C, 4 C->A, 5 C->B.
    Observation, per peg A, B, C: count/n, top/n, bottom/n; an empty peg reads (0, 2.0, 0).
    Reward: -1 per step, -2 for an invalid move (state unchanged); +10 the first time each sub-goal
    is reached; +100 on completion (terminated). Truncated at max(500, 2 (2^n - 1)) steps.
    Info: optimal_steps (2^n - 1) and invalid_action, as metaprl/Hanoi-v0.
    """

    metadata = {"render_modes": []}
    MOVES = ((0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1))

    def __init__(self, n=4):
        super().__init__()
        assert 1 <= n <= 12
        self.n = n
        self.max_steps = max(500, 2 * (2**n - 1))
        self.observation_space = spaces.Box(0.0, 2.0, shape=(9,), dtype=np.float32)
        self.action_space = spaces.Discrete(6)
        self.pegs = [[], [], []]  # each peg bottom first
        self.t = 0
        self.sub1 = self.sub2 = False

    def _obs(self):
        n = float(self.n)
        o = []
        for p in self.pegs:
            if p:
                o += (len(p) / n, p[-1] / n, p[0] / n)
            else:
                o += (0.0, 2.0, 0.0)
        return np.array(o, dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.pegs = [list(range(self.n, 0, -1)), [], []]
        self.t = 0
        self.sub1 = self.sub2 = False
        return self._obs(), self._info(False)

    def step(self, action):
        self.t += 1
        src, dst = self.MOVES[int(action)]
        ps, pd = self.pegs[src], self.pegs[dst]
        terminated = False
        if not ps or (pd and pd[-1] < ps[-1]):
            reward = -2.0
        else:
            pd.append(ps.pop())
            reward = -1.0
            a, b, c = self.pegs
            n = self.n
            if len(b) == n:
                reward += 100.0
                terminated = True
            elif n >= 2 and len(c) == n - 1:
                # discs 1..n-1 are on C exactly when C holds n-1 discs and disc n is elsewhere.
                if not self.sub1 and a == [n]:
                    self.sub1 = True
                    reward += 10.0
                elif not self.sub2 and b == [n]:
                    self.sub2 = True
                    reward += 10.0
        truncated = not terminated and self.t >= self.max_steps
        return self._obs(), reward, terminated, truncated, self._info(reward == -2.0)

    def _info(self, invalid):
        """The info metaprl's environments give, so both cost SyncVectorEnv the same to batch."""
        return {"optimal_steps": 2**self.n - 1, "invalid_action": invalid}
