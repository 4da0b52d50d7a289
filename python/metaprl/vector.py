"""The native vector env: N Rust environments stepped in one call into shared numpy arrays.

A drop-in for ``SyncVectorEnv`` over the single environments, and far faster (no Python per
sub-environment step): same spaces, same ``NEXT_STEP`` autoreset (the step after an episode
ends resets that slot, ignoring its action, with reward 0), same seeding (``reset(seed=s)``
seeds slot i with ``s + i``; later episodes draw their seeds from each slot's generator, as a
single environment does), same ``reset_mask`` option and the same batched ``info`` (each key
with its ``_key`` mask). ``gymnasium.make_vec("metaprl/Hanoi-v0", num_envs=64)`` builds one.
It pickles and deep-copies with every slot's state, as the single environments do.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from metaprl import _native, spec
from metaprl.envs import RENDER_MODES, frame_array, render_text, spaces_of
from metaprl.seeding import check_seed, draw_episode_seed


class MetaprlVectorEnv(VectorEnv):
    """``num_envs`` copies of the variant ``spec``, e.g. ``MetaprlVectorEnv("hanoi:7", 64)``.

    With ``copy=False`` the returned observations are the env's own buffer, overwritten by the
    next call (as ``SyncVectorEnv(copy=False)``).
    """

    metadata = {"render_modes": RENDER_MODES, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, spec: str, num_envs: int = 1, *, render_mode: str | None = None, copy: bool = True):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer):
            raise TypeError(f"num_envs must be an integer, got {num_envs!r}")
        if num_envs < 1:
            raise ValueError(f"a vector env needs at least one environment, got num_envs={num_envs}")
        self._native = _native.VecEnv(spec, int(num_envs))
        probe = _native.Env(spec)
        self.spec_string: str = probe.spec
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.copy = copy
        self.single_observation_space, self.single_action_space = spaces_of(probe)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._has_optimum = probe.optimal_steps() is not None
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._seeds = np.zeros(self.num_envs, dtype=np.uint64)
        self._pending = 0  # slots awaiting their autoreset
        self._all = np.ones(self.num_envs, dtype=np.bool_)

    def _slot_rng(self, i: int) -> np.random.Generator:
        rng = self._rngs[i]
        if rng is None:
            rng = self._rngs[i] = seeding.np_random()[0]
        return rng

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if options:
            raise ValueError(f"metaprl environments take no reset options, got {sorted(options)}")
        if seed is None or isinstance(seed, int):
            seeds = [None if seed is None else seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"{len(seeds)} seeds for {self.num_envs} environments")
        seeds = [None if s is None else check_seed(s, f"the seed of environment {i}") for i, s in enumerate(seeds)]
        super().reset(seed=seed if isinstance(seed, int) else None)
        if mask is not None:
            mask = _check_mask(mask, self.num_envs)
        for i, s in enumerate(seeds):
            if mask is None or mask[i]:
                if s is not None:
                    self._rngs[i] = seeding.np_random(s)[0]
                self._seeds[i] = s if s is not None else draw_episode_seed(self._slot_rng(i))
        *_, optimal, invalid = self._native.reset(self._seeds, mask)
        self._pending = len(self._native.autoreset_slots())
        if mask is None:
            return self._observations(), self._info(optimal, invalid, self._all.copy())
        return self._observations(), self._info(np.where(mask, optimal, 0), invalid & mask, mask.copy())

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        actions = np.asarray(actions)
        if actions.dtype != np.int64:  # the Rust side takes int64 (what action_space.sample() gives)
            if actions.dtype.kind not in "iu":
                raise TypeError(f"actions must be integers, got dtype {actions.dtype}")
            actions = actions.astype(np.int64)
        if self._pending:
            for i in self._native.autoreset_slots():
                self._seeds[i] = draw_episode_seed(self._slot_rng(i))
        (rewards, terminated, truncated, optimal, invalid), self._pending = self._native.step(actions, self._seeds)
        return self._observations(), rewards, terminated, truncated, self._info(optimal, invalid, self._all.copy())

    def _observations(self) -> np.ndarray:
        return self._native.obs.copy() if self.copy else self._native.obs

    def _info(self, optimal: np.ndarray, invalid: np.ndarray, mask: np.ndarray) -> dict[str, Any]:
        """Batched as ``SyncVectorEnv`` batches the single envs' info (each key with its mask)."""
        if not self._has_optimum:
            return {"invalid_action": invalid, "_invalid_action": mask}
        return {"optimal_steps": optimal, "_optimal_steps": mask, "invalid_action": invalid, "_invalid_action": mask.copy()}

    def render(self) -> Any:
        n = range(self.num_envs)
        return render_text(
            self.render_mode,
            lambda: tuple(self._native.render(i) for i in n),
            lambda: tuple(frame_array(self._native.frame(i)) for i in n),
        )


def _check_mask(mask: Any, n: int) -> np.ndarray:
    """``options["reset_mask"]`` as ``SyncVectorEnv`` accepts it: a bool array, one per slot, any set."""
    if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (n,):
        raise ValueError(f"options['reset_mask'] must be a numpy bool array of shape ({n},)")
    if not mask.any():
        raise ValueError("options['reset_mask'] must select at least one environment")
    return mask


class HanoiVectorEnv(MetaprlVectorEnv):
    """``gymnasium.make_vec("metaprl/Hanoi-v0", num_envs=N, discs=…)``."""

    def __init__(self, num_envs: int = 1, discs: int = 3, goal: str | None = None, **kwargs: Any):
        super().__init__(spec.hanoi(discs, goal), num_envs, **kwargs)


class StackingVectorEnv(MetaprlVectorEnv):
    """``gymnasium.make_vec("metaprl/Stacking-v0", num_envs=N, plates=…, layout=…)``."""

    def __init__(self, num_envs: int = 1, plates: int = 3, layout: str | None = None, **kwargs: Any):
        super().__init__(spec.stacking(plates, layout), num_envs, **kwargs)


class HikingVectorEnv(MetaprlVectorEnv):
    """``gymnasium.make_vec("metaprl/Hiking-v0", num_envs=N, stars=…, layout=…)``."""

    def __init__(self, num_envs: int = 1, stars: int = 3, layout: str | None = None, **kwargs: Any):
        super().__init__(spec.hiking(stars, layout), num_envs, **kwargs)
