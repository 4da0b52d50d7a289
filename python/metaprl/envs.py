"""The Gymnasium environments: one class over any spec string, and one per family.

The Rust environment does all the work (rules, rewards, truncation at its step limit, the text
rendering); this class adds Gymnasium's conventions: spaces, seeding, ``(obs, info)`` and the
five-tuple, ``render_mode="ansi"`` (the text picture) and ``"rgb_array"`` (the drawn one, as
Gymnasium's ``RecordVideo`` wants it). ``info`` carries ``optimal_steps`` (the exact solver's
optimum for the current episode) and ``invalid_action`` (the last action was invalid: −2 and the
state unchanged). Environments pickle and deep-copy with their state (the episode's seed and
actions, replayed on loading): a copy steps exactly as the original.
"""

from __future__ import annotations

import operator
from collections.abc import Callable
from typing import Any, TypeVar

T = TypeVar("T")

import gymnasium as gym
import numpy as np
from gymnasium import logger, spaces

from metaprl import _native, spec
from metaprl.seeding import check_seed, draw_episode_seed

RENDER_MODES = ["ansi", "rgb_array"]


def spaces_of(native: _native.Env) -> tuple[spaces.Box, spaces.Discrete]:
    """Observation space (the declared bounds, float32) and action space of a native env."""
    low, high = native.obs_bounds()
    return spaces.Box(low, high, dtype=np.float32), spaces.Discrete(native.n_actions)


def render_text(render_mode: str | None, picture: Callable[[], T], frame: Callable[[], Any]) -> Any:
    """What ``render()`` returns: the text picture for "ansi", an ``(H, W, 3)`` uint8 array for
    "rgb_array", None without a render mode.

    Other modes are accepted at construction (``gymnasium.make`` warns about them) but cannot
    render.
    """
    if render_mode is None:
        return None
    if render_mode == "rgb_array":
        return frame()
    if render_mode != "ansi":
        raise ValueError(
            f"render_mode {render_mode!r} is not supported: metaprl environments render 'ansi' and 'rgb_array'"
        )
    return picture()


def frame_array(native_frame: tuple[bytes, tuple[int, int]]) -> np.ndarray:
    """A native frame (RGB bytes, (height, width)) as Gymnasium's ``(H, W, 3)`` uint8 array."""
    data, (h, w) = native_frame
    pixels: np.ndarray = np.frombuffer(bytes(data), dtype=np.uint8).reshape(h, w, 3).copy()
    return pixels


class MetaprlEnv(gym.Env[np.ndarray, np.int64]):
    """A metaprl variant named by its spec string, e.g. ``MetaprlEnv("stacking:5:random")``."""

    metadata = {"render_modes": RENDER_MODES, "render_fps": 4}

    def __init__(self, spec: str, render_mode: str | None = None):
        self._env = _native.Env(spec)
        self.render_mode = render_mode
        self.observation_space, self.action_space = spaces_of(self._env)
        self._optimal: int | None = None
        # The episode has ended (terminated or truncated) with no reset() since; and a step
        # after the end has been warned about (once per episode).
        self._ended = self._warned = False

    @property
    def spec_string(self) -> str:
        """The canonical spec string, as the CLI names the variant."""
        return self._env.spec

    @property
    def max_episode_steps(self) -> int:
        """Episodes are truncated after this many steps (by the environment itself)."""
        return self._env.max_episode_steps

    @property
    def action_names(self) -> list[str]:
        return self._env.action_names

    @property
    def feature_names(self) -> list[str]:
        return self._env.feature_names

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None:
            seed = check_seed(seed)
        super().reset(seed=seed)
        if options:
            raise ValueError(f"metaprl environments take no reset options, got {sorted(options)}")
        obs = self._env.reset(draw_episode_seed(self.np_random) if seed is None else seed)
        self._optimal = self._env.optimal_steps()
        self._ended = self._warned = False
        return obs, self._info(False)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One step. After the episode ended, a step before ``reset()`` warns once (as
        Gymnasium's CartPole does) and goes on from the final state: its outcome is undefined."""
        if self._ended and not self._warned:
            self._warned = True
            logger.warn(
                "You are calling 'step()' even though this environment has already returned terminated = True "
                "or truncated = True. You should always call 'reset()' once you receive either -- any further "
                "steps are undefined behavior."
            )
        obs, reward, terminated, truncated, invalid = self._env.step(operator.index(action))
        self._ended = self._ended or terminated or truncated
        return obs, reward, terminated, truncated, self._info(invalid)

    def _info(self, invalid: bool) -> dict[str, Any]:
        if self._optimal is None:
            return {"invalid_action": invalid}
        return {"optimal_steps": self._optimal, "invalid_action": invalid}

    def render(self) -> Any:
        return render_text(self.render_mode, self._env.render, lambda: frame_array(self._env.frame()))

    def optimal_plan(self) -> list[int]:
        """An optimal action sequence from the current episode's start (the exact solver's)."""
        plan = self._env.solve()
        if plan is None:
            raise ValueError(f"{self.spec_string} has no exact solver")
        return plan


class HanoiEnv(MetaprlEnv):
    """``metaprl/Hanoi-v0``: Tower of Hanoi with ``discs`` discs (SPEC §1.1)."""

    def __init__(self, discs: int = 3, goal: str | None = None, render_mode: str | None = None):
        super().__init__(spec.hanoi(discs, goal), render_mode=render_mode)


class StackingEnv(MetaprlEnv):
    """``metaprl/Stacking-v0``: stack ``plates`` plates in descending size (SPEC §1.2)."""

    def __init__(self, plates: int = 3, layout: str | None = None, render_mode: str | None = None):
        super().__init__(spec.stacking(plates, layout), render_mode=render_mode)


class HikingEnv(MetaprlEnv):
    """``metaprl/Hiking-v0``: collect ``stars`` stars on the map (SPEC §1.3)."""

    def __init__(self, stars: int = 3, layout: str | None = None, render_mode: str | None = None):
        super().__init__(spec.hiking(stars, layout), render_mode=render_mode)
