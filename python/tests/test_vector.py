"""The native vector env against Gymnasium's SyncVectorEnv over the single environments."""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import metaprl

# Variants whose random-action episodes end often (completion or the 500-step limit), so the
# comparison crosses many autoresets, with layouts drawn from the episode seeds where possible.
CASES = [
    ("metaprl/Hanoi-v0", {"discs": 1}),
    ("metaprl/Hanoi-v0", {"discs": 3}),
    ("metaprl/Stacking-v0", {"plates": 1, "layout": "random"}),
    ("metaprl/Hiking-v0", {"stars": 1, "layout": "random"}),
    ("metaprl/Stacking-v0", {"plates": 2}),
]


def make_pair(env_id, kwargs, n):
    native = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", **kwargs)
    return native, sync


def assert_same(a, b):
    """Equal observations, rewards, flags and infos (same keys, dtypes and values)."""
    assert len(a) == len(b)
    for x, y in zip(a, b):
        if isinstance(x, dict):
            assert sorted(x) == sorted(y)
            for k in x:
                assert x[k].dtype == y[k].dtype, k
                np.testing.assert_array_equal(x[k], y[k], err_msg=k)
        else:
            assert x.dtype == y.dtype and x.shape == y.shape
            np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize(("env_id", "kwargs"), CASES)
def test_native_vector_env_agrees_with_sync_vector_env_step_for_step(env_id, kwargs):
    n = 4
    native, sync = make_pair(env_id, kwargs, n)
    assert isinstance(native, metaprl.MetaprlVectorEnv)
    assert native.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert native.observation_space == sync.observation_space
    assert native.single_observation_space == sync.single_observation_space
    assert native.action_space == sync.action_space
    assert_same(native.reset(seed=11), sync.reset(seed=11))
    rng = np.random.default_rng(1)
    ends = 0
    for _ in range(1200):
        actions = rng.integers(native.single_action_space.n, size=n)
        a, b = native.step(actions), sync.step(actions)
        assert_same(a, b)
        ends += int(np.count_nonzero(a[2] | a[3]))
    assert ends >= 2 * n, "the comparison should cross several autoresets in every slot"
    # A reset of some slots only, and seeds given per slot.
    mask = np.array([True, False, True, False])
    assert_same(native.reset(seed=[3, None, 4, None], options={"reset_mask": mask}),
                sync.reset(seed=[3, None, 4, None], options={"reset_mask": mask.copy()}))
    for _ in range(50):
        actions = rng.integers(native.single_action_space.n, size=n)
        assert_same(native.step(actions), sync.step(actions))


def test_next_step_autoreset_returns_the_final_observation_then_resets():
    env = metaprl.HanoiVectorEnv(num_envs=2, discs=1)
    env.reset(seed=0)
    obs, rew, term, trunc, info = env.step(np.array([0, 2]))  # slot 0 completes (A→B), slot 1 B→A
    np.testing.assert_array_equal(term, [True, False])
    np.testing.assert_array_equal(rew, [99.0, -2.0])
    np.testing.assert_array_equal(info["invalid_action"], [False, True])
    np.testing.assert_array_equal(obs[0], [0, 2, 0, 1, 1, 1, 0, 2, 0])  # the final state: disc on B
    obs, rew, term, trunc, info = env.step(np.array([5, 0]))  # slot 0 resets (its action ignored)
    start = [1, 1, 1, 0, 2, 0, 0, 2, 0]
    np.testing.assert_array_equal(obs[0], start)
    assert rew[0] == 0.0 and not term[0] and not trunc[0] and not info["invalid_action"][0]
    np.testing.assert_array_equal(rew, [0.0, 99.0])  # slot 1 completes now
    obs, rew, *_ = env.step(np.array([0, 0]))
    np.testing.assert_array_equal(obs[1], start)
    np.testing.assert_array_equal(rew, [99.0, 0.0])


def test_observations_are_copies_unless_copy_is_false():
    env = metaprl.HanoiVectorEnv(num_envs=3, discs=2)
    first, _ = env.reset(seed=0)
    second, *_ = env.step(np.zeros(3, dtype=np.int64))
    assert not np.shares_memory(first, second)
    shared = metaprl.HanoiVectorEnv(num_envs=3, discs=2, copy=False)
    a, _ = shared.reset(seed=0)
    b, *_ = shared.step(np.zeros(3, dtype=np.int64))
    assert a is b and np.shares_memory(a, b)


def test_vector_env_rejects_bad_input_without_stepping():
    env = metaprl.StackingVectorEnv(num_envs=2, plates=2)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.array([0, 0]))
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match="action 5 is out of range"):
        env.step(np.array([0, 5]))
    with pytest.raises(ValueError, match="expected 2 values, got 3"):
        env.step(np.array([0, 1, 2]))
    with pytest.raises(TypeError, match="integers"):
        env.step(np.array([0.0, 1.0]))
    after, *_ = env.step(np.array([3, 3]))
    np.testing.assert_array_equal(after[:, :-2], obs[:, :-2])  # only the gripper moved
    with pytest.raises(ValueError, match="at least one environment"):
        metaprl.MetaprlVectorEnv("hanoi:3", 0)
    with pytest.raises(ValueError, match="at least one environment"):
        metaprl.MetaprlVectorEnv("hanoi:3", -1)
    with pytest.raises(ValueError, match="stacking has 1 to 8 plates"):
        metaprl.MetaprlVectorEnv("stacking:0", 2)


def test_render_gives_every_slots_picture():
    env = metaprl.HikingVectorEnv(num_envs=2, stars=2, layout="random", render_mode="ansi")
    env.reset(seed=0)
    pictures = []
    for i in range(2):
        single = metaprl.HikingEnv(stars=2, layout="random", render_mode="ansi")
        single.reset(seed=i)
        pictures.append(single.render())
    assert env.render() == tuple(pictures)
    assert pictures[0] != pictures[1]


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_copied_vector_env_steps_identically(how):
    env = metaprl.StackingVectorEnv(num_envs=4, plates=1, layout="random")
    env.reset(seed=5)
    rng = np.random.default_rng(2)
    # Copy while a slot awaits its autoreset, the case with the most state.
    for _ in range(1000):
        _, _, terminated, truncated, _ = env.step(rng.integers(env.single_action_space.n, size=4))
        if (terminated | truncated).any():
            break
    assert (terminated | truncated).any()
    clone = pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)
    ends = 0
    for _ in range(2000):
        actions = rng.integers(env.single_action_space.n, size=4)
        a, b = env.step(actions), clone.step(actions)
        assert_same(a, b)
        ends += int(np.count_nonzero(a[2] | a[3]))
    assert ends >= 8
    assert_same(env.reset(), clone.reset())
    unstarted = pickle.loads(pickle.dumps(metaprl.HanoiVectorEnv(num_envs=2)))
    with pytest.raises(RuntimeError, match="reset"):
        unstarted.step(np.array([0, 0]))
