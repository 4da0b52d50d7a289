"""Episode seeds under Gymnasium's seeding convention.

``reset(seed=s)`` starts the episode the CLI starts with ``--seed s`` (and seeds ``np_random``
from ``s``, as ``gymnasium.Env.reset`` does); ``reset(seed=None)`` draws the episode seed from
``np_random``. The native vector env draws with the same function from a generator per slot,
so it reproduces ``SyncVectorEnv`` over single environments exactly.
"""

from __future__ import annotations

import numpy as np

# Episode seeds are u64 in Rust; drawing below 2**63 keeps them plain non-negative int64s.
_SEED_BOUND = 2**63


def draw_episode_seed(rng: np.random.Generator) -> int:
    """The seed of the next unseeded episode, drawn from ``rng``."""
    return int(rng.integers(_SEED_BOUND))
