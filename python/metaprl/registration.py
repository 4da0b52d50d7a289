"""Gymnasium ids, registered when ``metaprl`` is imported."""

from __future__ import annotations

import gymnasium as gym

# id -> (single env class, vector env class), as "module:attribute" entry points.
ENV_IDS = {
    "metaprl/Hanoi-v0": ("metaprl.envs:HanoiEnv", "metaprl.vector:HanoiVectorEnv"),
    "metaprl/Stacking-v0": ("metaprl.envs:StackingEnv", "metaprl.vector:StackingVectorEnv"),
    "metaprl/Hiking-v0": ("metaprl.envs:HikingEnv", "metaprl.vector:HikingVectorEnv"),
}


def register_envs() -> None:
    """Register every id once. No ``max_episode_steps``: the environments truncate themselves
    (Hanoi's limit grows with the discs), so no ``TimeLimit`` wrapper is needed."""
    for env_id, (entry_point, vector_entry_point) in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, vector_entry_point=vector_entry_point)
