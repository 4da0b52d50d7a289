#!/usr/bin/env python3
"""Random-action environment steps per second from Python, side by side in one run:

  native      metaprl's vector env (gymnasium.make_vec, vector_entry_point): one Rust call a step
  sync        Gymnasium's SyncVectorEnv over metaprl's single env (gymnasium.make_vec, sync)
  sync-python SyncVectorEnv over a pure-Python Hanoi (bench/py_hanoi.py), what it replaces, made
              the same way (gymnasium.make_vec, sync) and giving the same info

    python bench/env_throughput.py                         # hanoi:7, 64 envs, 5 repeats
    python bench/env_throughput.py --discs 4 --envs 1 8 64 --repeats 3

Needs `pip install ./python` (gymnasium, numpy). Actions are drawn before timing, identical for
every implementation; each measurement runs for --seconds and the table shows the median over
--repeats rounds (each round measures every implementation once, in turn), with the min and max;
"vs sync" is the median over the rounds of each round's ratio to SyncVectorEnv over metaprl's env.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import gymnasium as gym
import numpy as np

import metaprl  # noqa: F401  (registers metaprl/Hanoi-v0)

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from py_hanoi import Hanoi  # noqa: E402


# The pure-Python baseline goes through the same gym.make path (and wrappers) as metaprl's env.
PY_HANOI = "bench/PyHanoi-v0"
gym.register(id=PY_HANOI, entry_point=Hanoi)


def implementations(discs: int, n: int):
    """name -> a constructor of a reset vector env over Hanoi with `discs` discs."""
    return {
        "native": lambda: gym.make_vec("metaprl/Hanoi-v0", num_envs=n, vectorization_mode="vector_entry_point", discs=discs),
        "sync": lambda: gym.make_vec("metaprl/Hanoi-v0", num_envs=n, vectorization_mode="sync", discs=discs),
        "sync-python": lambda: gym.make_vec(PY_HANOI, num_envs=n, vectorization_mode="sync", n=discs),
    }


def steps_per_second(env, actions: np.ndarray, seconds: float) -> float:
    """Step `env` through `actions` (cycled) for at least `seconds`; env steps per second."""
    env.reset(seed=0)
    for a in actions[:10]:  # warm-up
        env.step(a)
    steps, t0 = 0, time.perf_counter()
    while True:
        for a in actions:
            env.step(a)
        steps += actions.size
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds:
            return steps / elapsed


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--discs", type=int, default=7)
    ap.add_argument("--envs", type=int, nargs="+", default=[64])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=1.0)
    args = ap.parse_args()

    print(f"Hanoi-{args.discs}, random actions, steps/s (median of {args.repeats} x {args.seconds:g} s, "
          f"min, max); Python {sys.version.split()[0]}, gymnasium {gym.__version__}, numpy {np.__version__}")
    print(f"{'envs':>5} {'implementation':<12} {'steps/s':>12} {'min':>12} {'max':>12} {'vs sync':>9}")
    for n in args.envs:
        rng = np.random.default_rng(0)
        actions = rng.integers(6, size=(200, n))
        envs = {name: make() for name, make in implementations(args.discs, n).items()}
        rates = {name: [] for name in envs}
        for _ in range(args.repeats):
            for name, env in envs.items():
                rates[name].append(steps_per_second(env, actions, args.seconds))
        for name, r in rates.items():
            # Each round's ratio to that round's sync figure: the machine's load drifts less
            # within a round than across rounds.
            ratio = statistics.median(x / y for x, y in zip(r, rates["sync"]))
            print(f"{n:>5} {name:<12} {statistics.median(r):>12,.0f} {min(r):>12,.0f} {max(r):>12,.0f} {ratio:>8.1f}x")

if __name__ == "__main__":
    main()
