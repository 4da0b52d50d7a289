#!/usr/bin/env python3
"""Stable-Baselines3 PPO throughput at the paper's settings (SPEC §3.1), one env, one thread.

    python bench/sb3_ppo.py --env cartpole --steps 50000
    python bench/sb3_ppo.py --env hanoi4   --steps 50000

Times `model.learn(total_timesteps=N)` only (model construction is excluded). Lines printed:

    sb3 <env> timesteps: T  grad steps: G  episodes: E  mean return (last 100): R
    sb3 <env> rollout s: X  update s: Y
    sb3 <env> steps/s: <float>            <- always the last line

steps/s is T / learn-seconds, where T = model.num_timesteps (SB3 rounds N up to a whole number of
2048-step rollouts, e.g. 20000 -> 20480). "grad steps" counts Adam steps actually taken: SB3's
target_kl early stop changes it, so compare update times per grad step when the two sides differ.
"""

import argparse
import os
import sys
import time

# One thread, set before torch/numpy load their thread pools.
for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import gymnasium as gym
import metaprl  # noqa: F401  (registers metaprl/Hanoi-v0)
import numpy as np
import torch
from stable_baselines3 import PPO


def make_env(name):
    if name == "cartpole":
        return gym.make("CartPole-v1")
    if name.startswith("hanoi"):
        # metaprl's own Hanoi (the Rust environment the metaprl side trains on), via Gymnasium.
        return gym.make("metaprl/Hanoi-v0", discs=int(name[len("hanoi"):] or 4))
    sys.exit(f"unknown --env {name!r}: use cartpole or hanoi4 (hanoiN, 1 <= N <= 12)")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", default="cartpole", help="cartpole | hanoi4 (or hanoiN)")
    ap.add_argument("--steps", type=int, default=50_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--target-kl", type=float, default=0.03,
                    help="SB3 stops the epoch loop when approx_kl > 1.5 * target_kl")
    ap.add_argument("--constant-lr", action="store_true",
                    help="constant 3e-4 instead of SPEC's linear decay to 0")
    args = ap.parse_args()

    torch.set_num_threads(1)
    try:
        torch.set_num_interop_threads(1)
    except RuntimeError:
        pass

    lr = 3e-4 if args.constant_lr else (lambda progress_remaining: 3e-4 * progress_remaining)
    env = make_env(args.env)
    model = PPO(
        "MlpPolicy",
        env,
        n_steps=2048,
        batch_size=64,
        n_epochs=5,
        gamma=0.99,
        gae_lambda=0.95,
        clip_range=0.2,
        ent_coef=0.01,
        vf_coef=0.5,
        max_grad_norm=0.5,
        learning_rate=lr,
        target_kl=args.target_kl,
        normalize_advantage=True,  # per minibatch, as SPEC §3.1
        policy_kwargs=dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=torch.nn.Tanh),
        device="cpu",
        seed=args.seed,
        verbose=0,
    )  # SB3's default Adam eps is 1e-5 and its init is orthogonal (sqrt 2 / 0.01 / 1), as SPEC.

    timers = {"collect_rollouts": 0.0, "train": 0.0}

    def timed(name, fn):
        def wrapper(*a, **kw):
            t0 = time.perf_counter()
            try:
                return fn(*a, **kw)
            finally:
                timers[name] += time.perf_counter() - t0
        return wrapper

    for name in timers:
        setattr(model, name, timed(name, getattr(model, name)))

    grad_steps = [0]
    opt_step = model.policy.optimizer.step

    def counted_step(*a, **kw):
        grad_steps[0] += 1
        return opt_step(*a, **kw)

    model.policy.optimizer.step = counted_step

    t0 = time.perf_counter()
    model.learn(total_timesteps=args.steps)
    elapsed = time.perf_counter() - t0

    steps = model.num_timesteps
    returns = [e["r"] for e in model.ep_info_buffer]
    episodes = len(model.get_env().env_method("get_episode_rewards")[0])  # from SB3's Monitor
    mean_ret = float(np.mean(returns)) if returns else float("nan")
    print(f"sb3 {args.env} timesteps: {steps}  grad steps: {grad_steps[0]}  "
          f"episodes: {episodes}  mean return (last 100): {mean_ret:.1f}")
    print(f"sb3 {args.env} rollout s: {timers['collect_rollouts']:.3f}  update s: {timers['train']:.3f}")
    print(f"sb3 {args.env} steps/s: {steps / elapsed:.1f}")


if __name__ == "__main__":
    main()
