"""The exact solver's plan for an episode, played out in the Rust environment."""

from __future__ import annotations

from dataclasses import dataclass

from metaprl import _native


@dataclass(frozen=True)
class Plan:
    """What ``metaprl solve SPEC --seed SEED --json`` reports, with the actions themselves."""

    env: str
    seed: int
    actions: list[int]
    action_names: list[str]
    rewards: list[float]
    steps: int
    #: The sum of the rewards (the CLI's ``return``).
    return_: float
    optimal_steps: int
    terminated: bool


def solve(spec: str, seed: int = 0) -> Plan:
    """An optimal plan for the episode of ``spec`` started from ``seed`` (as the CLI's ``--seed``).

    >>> solve("hanoi:3").steps
    7
    """
    env = _native.Env(spec)
    env.reset(seed)
    actions = env.solve()
    if actions is None:
        raise ValueError(f"{env.spec} has no exact solver (its best return is the step limit)")
    optimal = env.optimal_steps()
    rewards: list[float] = []
    terminated = False
    for a in actions:
        _, reward, terminated, truncated, _ = env.step(a)
        rewards.append(reward)
        if terminated or truncated:
            break
    if not terminated:
        raise RuntimeError(f"the solver's plan for {env.spec} did not complete the task (a bug: please report it)")
    names = env.action_names
    return Plan(
        env=env.spec,
        seed=seed,
        actions=actions[: len(rewards)],
        action_names=[names[a] for a in actions[: len(rewards)]],
        rewards=rewards,
        steps=len(rewards),
        return_=sum(rewards),
        optimal_steps=len(rewards) if optimal is None else optimal,
        terminated=terminated,
    )
