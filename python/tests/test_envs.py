"""The single Gymnasium environments: Gymnasium's own checker, spaces, info, errors, copies."""

from __future__ import annotations

import copy
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from conftest import family_options, gym_kwargs, spec_or_skip
from gymnasium.utils.env_checker import check_env

import metaprl


@pytest.mark.parametrize("size", [1, 3, 8])
@pytest.mark.parametrize(("family", "option"), family_options())
def test_check_env_passes_without_warnings(family, option, size):
    spec_or_skip(family, size, option)
    env_id, kwargs = gym_kwargs(family, size, option)
    env = gym.make(env_id, render_mode="ansi", **kwargs)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    env.close()


@pytest.mark.parametrize(("family", "option"), family_options())
def test_spaces_are_the_declared_bounds_and_observations_stay_inside(family, option):
    spec = spec_or_skip(family, 4, option)
    env_id, kwargs = gym_kwargs(family, 4, option)
    env = gym.make(env_id, **kwargs)
    low, high = metaprl._native.Env(spec).obs_bounds()
    space = env.observation_space
    assert space.dtype == np.float32 and space.shape == low.shape
    np.testing.assert_array_equal(space.low, low)
    np.testing.assert_array_equal(space.high, high)
    assert env.action_space == gym.spaces.Discrete(len(env.unwrapped.action_names))
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=3)
    for _ in range(1500):
        assert obs.dtype == np.float32 and space.contains(obs)
        obs, _, terminated, truncated, _ = env.step(int(rng.integers(env.action_space.n)))
        if terminated or truncated:
            obs, _ = env.reset()


def test_hanoi_info_reports_optimum_and_invalid_actions():
    env = gym.make("metaprl/Hanoi-v0", discs=3)
    obs, info = env.reset(seed=0)
    assert info == {"optimal_steps": 7, "invalid_action": False}
    # Peg B is empty at the start: B→A (action 2) is invalid, −2 and the state unchanged.
    obs2, reward, terminated, truncated, info = env.step(2)
    assert (reward, terminated, truncated) == (-2.0, False, False)
    assert info == {"optimal_steps": 7, "invalid_action": True}
    np.testing.assert_array_equal(obs2, obs)
    # A→B moves disc 1: −1, valid; A now holds 2 of 3 discs with disc 2 on top.
    obs3, reward, *_, info = env.step(0)
    assert reward == -1.0 and info["invalid_action"] is False
    np.testing.assert_allclose(obs3[:3], [2 / 3, 2 / 3, 1.0])


def test_episodes_truncate_at_the_step_limit_and_terminate_on_completion():
    env = gym.make("metaprl/Hanoi-v0", discs=2)
    env.reset(seed=0)
    limit = env.unwrapped.max_episode_steps
    assert limit == 500
    for t in range(1, limit + 1):
        _, _, terminated, truncated, _ = env.step(2)  # B→A: always invalid here
        assert not terminated and truncated == (t == limit)
    env.reset(seed=0)
    *_, terminated, truncated, _ = [env.step(a) for a in env.unwrapped.optimal_plan()][-1]
    assert terminated and not truncated


def test_seeded_resets_repeat_and_unseeded_ones_follow_np_random():
    env = gym.make("metaprl/Stacking-v0", plates=4, layout="random")
    first = [env.reset(seed=5)[0]] + [env.reset()[0] for _ in range(3)]
    again = [env.reset(seed=5)[0]] + [env.reset()[0] for _ in range(3)]
    for a, b in zip(first, again):
        np.testing.assert_array_equal(a, b)
    # Different draws give different layouts (4 plates on 24 cells: a repeat would be a bug).
    assert len({a.tobytes() for a in first}) == 4


def test_render_ansi_is_the_cli_picture_and_none_without_a_mode():
    env = gym.make("metaprl/Hanoi-v0", discs=2, render_mode="ansi")
    env.reset(seed=0)
    text = env.render()
    assert isinstance(text, str) and text == metaprl._native.Env("hanoi:2").render()
    quiet = gym.make("metaprl/Hanoi-v0", discs=2).unwrapped
    quiet.reset(seed=0)
    assert quiet.render() is None


@pytest.mark.parametrize(
    ("env_id", "kwargs", "message"),
    [
        ("metaprl/Hanoi-v0", {"discs": 0}, "hanoi has 1 to 12 discs (got 0)"),
        ("metaprl/Stacking-v0", {"plates": 9}, "stacking has 1 to 8 plates (got 9)"),
        ("metaprl/Hiking-v0", {"stars": 3, "layout": "spiral"}, "unknown layout 'spiral' for hiking"),
        ("metaprl/Stacking-v0", {"plates": 3, "layout": "a:b"}, "is not a layout or goal name"),
    ],
)
def test_bad_arguments_raise_the_parsers_value_error(env_id, kwargs, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        gym.make(env_id, **kwargs)


def test_bad_actions_and_calls_raise_clear_errors():
    env = metaprl.HanoiEnv(discs=3)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action 6 is out of range: actions are 0 to 5"):
        env.step(6)
    with pytest.raises(ValueError, match="action -1 is out of range"):
        env.step(-1)
    with pytest.raises(TypeError):
        env.step(1.5)
    with pytest.raises(ValueError, match="no reset options"):
        env.reset(options={"discs": 4})
    with pytest.raises(TypeError, match="must be an integer"):
        metaprl.HanoiEnv(discs="3")
    # Other render modes are accepted (gymnasium.make warns) but cannot render.
    env = metaprl.HanoiEnv(render_mode="human")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="render_mode 'human' is not supported"):
        env.render()


def test_rgb_array_draws_the_state_and_records_a_video(tmp_path):
    env = gym.make("metaprl/Hiking-v0", stars=3, layout="trail-nested", render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    assert first.dtype == np.uint8 and first.ndim == 3 and first.shape[2] == 3
    env.step(3)  # right: the character moves, so the picture changes
    assert (env.render() != first).any()
    # The vector env draws each slot.
    vec = gym.make_vec("metaprl/Stacking-v0", num_envs=2, plates=2, render_mode="rgb_array")
    vec.reset(seed=1)
    frames = vec.render()
    assert len(frames) == 2 and frames[0].shape == first.shape
    # Gymnasium's RecordVideo takes it (it needs moviepy to write the file: only when installed).
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    recorded = RecordVideo(env, str(tmp_path), episode_trigger=lambda _: True)
    recorded.reset(seed=0)
    for a in recorded.unwrapped.optimal_plan():
        recorded.step(a)
    recorded.close()
    assert list(tmp_path.glob("*.mp4"))


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        ("metaprl/Hanoi-v0", {"discs": 4}),
        ("metaprl/Stacking-v0", {"plates": 4, "layout": "random"}),
        ("metaprl/Hiking-v0", {"stars": 3, "layout": "random"}),
    ],
)
@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_copied_env_steps_identically(env_id, kwargs, how):
    env = gym.make(env_id, render_mode="ansi", **kwargs)
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(25):
        *_, terminated, truncated, _ = env.step(int(rng.integers(env.action_space.n)))
        if terminated or truncated:
            env.reset()
    clone = pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)
    assert clone.render() == env.render()
    assert clone.unwrapped._env is not env.unwrapped._env
    resets = 0
    for _ in range(2000):  # across episode ends: unseeded resets draw from the copied np_random
        action = int(rng.integers(env.action_space.n))
        ours, theirs = env.step(action), clone.step(action)
        np.testing.assert_array_equal(ours[0], theirs[0])
        assert ours[1:] == theirs[1:]
        if ours[2] or ours[3]:
            (a, info_a), (b, info_b) = env.reset(), clone.reset()
            np.testing.assert_array_equal(a, b)
            assert info_a == info_b
            resets += 1
    assert resets >= 3, "the comparison should cross several episodes"
    assert clone.render() == env.render()


def test_pickling_keeps_an_unstarted_env_unstarted():
    env = metaprl.StackingEnv(plates=2)
    clone = pickle.loads(pickle.dumps(env))
    with pytest.raises(RuntimeError, match="reset"):
        clone.step(0)
    native = metaprl._native.Env("hanoi:3")
    native.reset(0)
    native.step(0)
    twin = pickle.loads(pickle.dumps(native))
    assert (twin.spec, twin.elapsed_steps, twin.render()) == ("hanoi:3", 1, native.render())


def test_a_step_after_the_end_warns_once_as_gymnasiums_cartpole_does():
    def warnings_of(env, first_action):
        env.reset(seed=0)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            *_, terminated, truncated, _ = env.step(first_action)
            while not (terminated or truncated):
                *_, terminated, truncated, _ = env.step(first_action)
            env.step(first_action)
            env.step(first_action)
            env.reset(seed=0)
            env.step(first_action)
        return [str(w.message) for w in caught]

    cartpole = warnings_of(gym.make("CartPole-v1").unwrapped, 0)
    ours = warnings_of(metaprl.HanoiEnv(discs=1), 0)  # A→B completes Hanoi-1
    assert len(cartpole) == len(ours) == 1
    assert "already returned terminated = True" in ours[0] and "call 'reset()'" in ours[0]


def test_small_input_mistakes_are_clear_errors():
    with pytest.raises(TypeError, match="hanoi: discs must be an integer, got True"):
        gym.make("metaprl/Hanoi-v0", discs=True)
    with pytest.raises(ValueError, match="hanoi: discs must be at least 1, got -1"):
        gym.make("metaprl/Hanoi-v0", discs=-1)
    with pytest.raises(ValueError, match="stacking: plates must be at least 1, got -3"):
        metaprl.StackingVectorEnv(num_envs=2, plates=-3)
    env = metaprl.HanoiEnv(discs=2)
    with pytest.raises(ValueError, match=r"seed must be between 0 and 2\*\*63 - 1 \(as the CLI's --seed\), got 18446744073709551616"):
        env.reset(seed=2**64)
    with pytest.raises(ValueError, match="got -1"):
        env.reset(seed=-1)
    with pytest.raises(TypeError, match="seed must be an integer, got 1.5"):
        env.reset(seed=1.5)
    assert env.reset(seed=2**63 - 1)[1]["optimal_steps"] == 3
    vec = metaprl.HanoiVectorEnv(num_envs=2, discs=2)
    with pytest.raises(ValueError, match="the seed of environment 1 must be between 0 and 2"):
        vec.reset(seed=2**63 - 1)
    with pytest.raises(ValueError, match="the seed of environment 0 must be"):
        vec.reset(seed=[-5, 0])
