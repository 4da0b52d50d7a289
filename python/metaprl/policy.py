"""Trained policies from run directories: act, read the program, evaluate as ``metaprl eval``."""

from __future__ import annotations

import json
import operator
import os
from typing import Any

import numpy as np

from metaprl import _native
from metaprl.seeding import check_seed


class Policy:
    """A policy loaded from a run directory (``policy.json`` + ``policy.safetensors``).

    The recurrent state of a GRU program is explicit: ``act`` takes it and returns the next one
    (``state=None`` starts from the initial state), so the object itself holds no episode state.
    :meth:`agent` wraps it with the state carried as ``metaprl eval`` carries it. A policy
    pickles and deep-copies as its checkpoint (the run directory is not needed to load it back).
    """

    def __init__(self, native: _native.Policy):
        self._native = native
        #: The checkpoint's sidecar: method, env, obs_dim, n_actions, steps, seed, policy, ….
        self.meta: dict[str, Any] = json.loads(native.meta_json)

    @property
    def env(self) -> str:
        """The variant(s) the policy was trained on, as a spec string."""
        return str(self.meta["env"])

    @property
    def method(self) -> str:
        return str(self.meta["method"])

    @property
    def recurrent(self) -> bool:
        """Whether the policy has a recurrent state (a GRU program with conditions)."""
        return self.initial_state().size > 0

    def initial_state(self) -> np.ndarray:
        """The state an evaluation starts from (empty for a feed-forward policy)."""
        return self._native.initial_state()

    def agent(self, *, greedy: bool = True, rng: np.random.Generator | None = None) -> Agent:
        """This policy with its recurrent state carried for you, as ``metaprl eval`` plays it:
        use one agent per variant (or call its ``reset()`` before the next variant)."""
        return Agent(self, greedy=greedy, rng=rng)

    def probs(self, obs: Any, state: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Action probabilities for ``obs`` from ``state``, and the next state."""
        _, probs, next_state = self._act(obs, state)
        return probs, next_state

    def act(
        self,
        obs: Any,
        state: np.ndarray | None = None,
        *,
        greedy: bool = True,
        rng: np.random.Generator | None = None,
    ) -> tuple[int, np.ndarray]:
        """The action for ``obs`` and the next recurrent state.

        Greedy by default (the first most probable action, as ``metaprl eval`` acts); with
        ``greedy=False`` the action is drawn from the probabilities with ``rng``.

        Warning: a GRU program was trained, and is evaluated, with its state carried across the
        episodes of a variant (reset only between variants, SPEC §4). Passing ``state=None`` at
        every ``env.reset()``, as a Gymnasium loop naturally does, plays another policy, on some
        variants far worse. Carry the returned state yourself, or let :meth:`agent` do it.
        """
        action, probs, next_state = self._act(obs, state)
        if not greedy:
            rng = np.random.default_rng() if rng is None else rng
            cdf = np.cumsum(probs, dtype=np.float64)
            action = min(int(np.searchsorted(cdf, rng.random() * cdf[-1], side="right")), len(probs) - 1)
        return action, next_state

    def _act(self, obs: Any, state: np.ndarray | None) -> tuple[int, np.ndarray, np.ndarray]:
        obs = np.ascontiguousarray(obs, dtype=np.float32).reshape(-1)
        if state is not None:
            state = np.ascontiguousarray(state, dtype=np.float32).reshape(-1)
        return self._native.act(obs, state)

    @property
    def program(self) -> str | None:
        """The learned program as ``metaprl program DIR`` prints it; None for an MLP policy."""
        return self._native.program_text()

    def evaluate(
        self, env: str | None = None, episodes: int = 10, seed: int = 0, crisp: bool = False
    ) -> list[dict[str, Any]]:
        """``metaprl eval DIR --env ENV --episodes N --seed S --json``: one dict per variant
        (episode j of variant v is seeded base + v + j). ``crisp=True`` plays a program as it
        prints (``--crisp``: each condition true or false).

        Warning: a GRU state is carried across the episodes of each variant and reset between
        variants; an episode loop of your own matches these numbers only if it does the same
        (:meth:`agent`), not if it restarts the state every episode.
        """
        if isinstance(episodes, bool) or not isinstance(episodes, int | np.integer):
            raise TypeError(f"episodes must be an integer, got {episodes!r}")
        if episodes < 1:
            raise ValueError(f"episodes must be at least 1, got {episodes}")
        results: list[dict[str, Any]] = json.loads(
            self._native.evaluate(env, operator.index(episodes), check_seed(seed), crisp)
        )
        return results


class Agent:
    """A policy and its recurrent state, carried as ``metaprl eval`` carries it: from the initial
    state, through every step and across the episodes of one variant; :meth:`reset` starts
    again (call it before playing another variant, or make a new agent). For a feed-forward
    policy the state is empty and this is just ``policy.act``.

    >>> agent = policy.agent()                                  # doctest: +SKIP
    >>> for seed in range(10):                                  # doctest: +SKIP
    ...     obs, info = env.reset(seed=seed)
    ...     done = False
    ...     while not done:
    ...         obs, reward, terminated, truncated, info = env.step(agent.act(obs))
    ...         done = terminated or truncated
    """

    def __init__(self, policy: Policy, *, greedy: bool = True, rng: np.random.Generator | None = None):
        self.policy = policy
        self.greedy = greedy
        self.rng = rng
        self._state = policy.initial_state()

    @property
    def state(self) -> np.ndarray:
        """The recurrent state the next ``act`` starts from (a copy)."""
        return np.array(self._state, copy=True)

    def act(self, obs: Any) -> int:
        """The action for ``obs``; the state moves on."""
        action, self._state = self.policy.act(obs, self._state, greedy=self.greedy, rng=self.rng)
        return action

    def reset(self) -> None:
        """Back to the initial state: before another variant (not between its episodes)."""
        self._state = self.policy.initial_state()


def load_policy(run_dir: str | os.PathLike[str]) -> Policy:
    """Load the checkpoint in ``run_dir`` (a ``ValueError`` saying what is wrong if it can't)."""
    return Policy(_native.load_policy(os.fspath(run_dir)))
