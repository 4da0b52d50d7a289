#!/usr/bin/env python3
"""Stable-Baselines3 PPO on metaprl's Tower of Hanoi (3 discs), judged against the optimum.

    pip install ./python stable-baselines3      # torch comes with SB3 (CPU is enough)
    python python/examples/sb3_hanoi.py         # --discs 3 --steps 100000 --seed 0

Trains SB3's PPO (its default hyperparameters, 8 environments) on ``metaprl/Hanoi-v0`` and then
plays a greedy episode (Hanoi always starts from the same state), printing its steps next to
``info["optimal_steps"]`` (2^n - 1).
"""

import argparse
from typing import Any

import gymnasium as gym
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

import metaprl  # noqa: F401  (registers the metaprl/... ids)


def greedy_episode(model: PPO, env: gym.Env[Any, Any], seed: int) -> tuple[int, float, bool, int]:
    """Steps, return and whether the tower was moved, acting greedily from the episode `seed`."""
    obs, info = env.reset(seed=seed)
    steps, total = 0, 0.0
    while True:
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(int(action))
        steps, total = steps + 1, total + float(reward)
        if terminated or truncated:
            return steps, total, terminated, info["optimal_steps"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--discs", type=int, default=3)
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    # render_mode=None: make_vec_env would ask for "rgb_array", which a text environment lacks.
    env_kwargs = {"discs": args.discs, "render_mode": None}
    train_env = make_vec_env("metaprl/Hanoi-v0", n_envs=8, seed=args.seed, env_kwargs=env_kwargs)
    model = PPO("MlpPolicy", train_env, seed=args.seed, device="cpu", verbose=0)
    model.learn(total_timesteps=args.steps)

    env = gym.make("metaprl/Hanoi-v0", discs=args.discs)
    steps, total, solved, optimal = greedy_episode(model, env, args.seed)
    print(f"SB3 PPO, {args.steps} steps on Hanoi-{args.discs}: greedy episode {steps} steps "
          f"(optimal {optimal}), return {total:.0f}, {'solved' if solved else 'not solved'}")


if __name__ == "__main__":
    main()
