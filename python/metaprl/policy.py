"""Trained policies from run directories: act, read the program, evaluate as ``metaprl eval``."""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

from metaprl import _native


class Policy:
    """A policy loaded from a run directory (``policy.json`` + ``policy.safetensors``).

    The recurrent state of a GRU program is explicit: ``act`` takes it and returns the next one
    (``state=None`` starts from the initial state), so the object itself holds no episode state.
    """

    def __init__(self, native: _native.Policy):
        self._native = native
        #: The checkpoint's sidecar: method, env, obs_dim, n_actions, steps, seed, policy, ….
        self.meta: dict[str, Any] = json.loads(native.meta_json)

    @property
    def env(self) -> str:
        """The variant(s) the policy was trained on, as a spec string."""
        return self.meta["env"]

    @property
    def method(self) -> str:
        return self.meta["method"]

    def initial_state(self) -> np.ndarray:
        """The state an evaluation starts from (empty for a feed-forward policy)."""
        return self._native.initial_state()

    def probs(self, obs, state: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Action probabilities for ``obs`` from ``state``, and the next state."""
        _, probs, next_state = self._act(obs, state)
        return probs, next_state

    def act(
        self,
        obs,
        state: np.ndarray | None = None,
        *,
        greedy: bool = True,
        rng: np.random.Generator | None = None,
    ) -> tuple[int, np.ndarray]:
        """The action for ``obs`` and the next recurrent state.

        Greedy by default (the first most probable action, as ``metaprl eval`` acts); with
        ``greedy=False`` the action is drawn from the probabilities with ``rng``.
        """
        action, probs, next_state = self._act(obs, state)
        if not greedy:
            rng = np.random.default_rng() if rng is None else rng
            cdf = np.cumsum(probs, dtype=np.float64)
            action = min(int(np.searchsorted(cdf, rng.random() * cdf[-1], side="right")), len(probs) - 1)
        return action, next_state

    def _act(self, obs, state):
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
        (episode j of variant v is seeded base + v + j; a GRU state carries across episodes).
        ``crisp=True`` plays a program as it prints (``--crisp``: each condition true or false)."""
        return json.loads(self._native.evaluate(env, episodes, seed, crisp))


def load_policy(run_dir: str | os.PathLike) -> Policy:
    """Load the checkpoint in ``run_dir`` (a ``ValueError`` saying what is wrong if it can't)."""
    return Policy(_native.load_policy(os.fspath(run_dir)))
