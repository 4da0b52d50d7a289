"""Episode seeds under Gymnasium's seeding convention.

``reset(seed=s)`` starts the episode the CLI starts with ``--seed s`` (and seeds ``np_random``
from ``s``, as ``gymnasium.Env.reset`` does); ``reset(seed=None)`` draws the episode seed from
``np_random``. The native vector env draws with the same function from a generator per slot,
so it reproduces ``SyncVectorEnv`` over single environments exactly.
"""

from __future__ import annotations

import operator
from typing import Any

import numpy as np

# The CLI's seeds are 0 to 2**63 - 1 (`--seed`); unseeded episodes draw below the same bound.
_SEED_BOUND = 2**63


def draw_episode_seed(rng: np.random.Generator) -> int:
    """The seed of the next unseeded episode, drawn from ``rng``."""
    return int(rng.integers(_SEED_BOUND))


def check_seed(seed: Any, what: str = "seed") -> int:
    """``seed`` as an episode seed, or a ``TypeError``/``ValueError`` naming the valid range
    (the CLI's ``--seed``: 0 to 2**63 - 1)."""
    if isinstance(seed, bool):
        raise TypeError(f"{what} must be an integer, got {seed!r}")
    try:
        value = operator.index(seed)
    except TypeError:
        raise TypeError(f"{what} must be an integer, got {seed!r}") from None
    if not 0 <= value < _SEED_BOUND:
        raise ValueError(f"{what} must be between 0 and 2**63 - 1 (as the CLI's --seed), got {value}")
    return value
