#!/usr/bin/env python3
"""Record CartPole-v1 reference trajectories from the real PyPI `gymnasium`.

Output: tests/fixtures/cartpole_gymnasium.json (committed). The Rust test that
consumes it only reads the JSON file; it needs no Python at all. This script
is only needed to *regenerate* the fixture, e.g. after a gymnasium upgrade:

    python3 -m venv /tmp/gymvenv && /tmp/gymvenv/bin/pip install gymnasium
    /tmp/gymvenv/bin/python scripts/record_cartpole_fixture.py

(run from the repository root; an explicit output path may be given as the
first argument instead).

What is recorded
----------------
The env is built with ``gymnasium.make("CartPole-v1")``, so the standard
TimeLimit(500) wrapper applies and ``truncated`` becomes true at step 500.
Six episodes, reset with seeds 0..5:

* episodes 0-2: uniformly random actions from ``numpy.random.default_rng(i)``
  (these terminate quickly, by the pole angle limit);
* episodes 3-5: a deterministic linear bang-bang controller on the exact
  internal state,
      action = 1 if theta + k_td*theta_dot + k_x*x + k_xd*x_dot > 0 else 0,
  with per-episode gains (see CONTROLLERS below):
    - episode 3 uses stabilising gains and survives to the 500-step
      truncation;
    - episode 4 uses *inverted* position feedback, so the cart drifts away
      and the episode terminates by the cart position limit (|x| > 2.4)
      after a long run;
    - episode 5 uses strongly inverted position feedback and terminates by
      the pole angle limit after a medium-length run.
  Only one 500-step episode is recorded so the fixture stays small
  (~170 KB; roughly 190 bytes per step).

No step is taken after an episode ends (terminated or truncated).

For every episode the JSON holds:
  seed, initial_state (env.unwrapped.state after reset, float64),
  actions[T], states[T] (env.unwrapped.state after each step, float64),
  observations[T] (float32 observation returned by step, converted exactly
  to Python floats), rewards[T], terminated[T], truncated[T].
Floats are written with Python's float repr, which round-trips float64
exactly.
"""

import json
import os
import sys

import gymnasium
import numpy as np

ENV_ID = "CartPole-v1"
SEEDS = list(range(6))
RANDOM_EPISODES = {0, 1, 2}
# episode index -> (k_theta_dot, k_x, k_x_dot)
CONTROLLERS = {
    3: (0.5, 0.01, 0.1),   # stabilising -> truncated at 500 (TimeLimit)
    4: (0.3, -0.1, 0.0),   # inverted position feedback -> cart leaves track (T=235)
    5: (0.5, -1.0, 0.0),   # strongly inverted -> pole falls (T=99)
}


def state_list(env):
    s = env.unwrapped.state
    assert isinstance(s, np.ndarray) and s.dtype == np.float64, (type(s), getattr(s, "dtype", None))
    return [float(v) for v in s]


def record_episode(env, idx, seed):
    obs0, _ = env.reset(seed=seed)
    initial_state = state_list(env)
    rng = np.random.default_rng(idx) if idx in RANDOM_EPISODES else None

    actions, states, observations = [], [], []
    rewards, terminated, truncated = [], [], []
    while True:
        if rng is not None:
            action = int(rng.integers(0, 2))
        else:
            k_td, k_x, k_xd = CONTROLLERS[idx]
            x, x_dot, theta, theta_dot = env.unwrapped.state
            u = theta + k_td * theta_dot + k_x * x + k_xd * x_dot
            action = 1 if u > 0 else 0
        obs, reward, term, trunc, _ = env.step(action)
        assert obs.dtype == np.float32
        actions.append(action)
        states.append(state_list(env))
        observations.append([float(v) for v in obs])
        rewards.append(float(reward))
        terminated.append(bool(term))
        truncated.append(bool(trunc))
        if term or trunc:
            break

    return {
        "seed": seed,
        "initial_state": initial_state,
        "actions": actions,
        "states": states,
        "observations": observations,
        "rewards": rewards,
        "terminated": terminated,
        "truncated": truncated,
    }


def main():
    repo_root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    out_path = (
        sys.argv[1]
        if len(sys.argv) > 1
        else os.path.join(repo_root, "tests", "fixtures", "cartpole_gymnasium.json")
    )
    env = gymnasium.make(ENV_ID)
    episodes = [record_episode(env, i, seed) for i, seed in enumerate(SEEDS)]
    env.close()

    data = {
        "gymnasium_version": gymnasium.__version__,
        "env_id": ENV_ID,
        "episodes": episodes,
    }
    os.makedirs(os.path.dirname(out_path), exist_ok=True)
    with open(out_path, "w") as f:
        json.dump(data, f, separators=(",", ":"))
        f.write("\n")

    for i, ep in enumerate(episodes):
        outcome = "truncated" if ep["truncated"][-1] else ("terminated" if ep["terminated"][-1] else "?")
        print(f"episode {i} seed {ep['seed']}: T={len(ep['actions'])} {outcome}")
    print(f"wrote {out_path} ({os.path.getsize(out_path)} bytes)")


if __name__ == "__main__":
    main()
