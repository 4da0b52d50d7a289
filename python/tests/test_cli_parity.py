"""Episodes from Python are the CLI's episodes: same start state, same steps, same rewards, same
final picture, for every family and layout and several seeds."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest
from conftest import family_options, gym_kwargs, spec_or_skip

import metaprl

SEEDS = [0, 7, 123456789]
STEP_LINE = re.compile(r"^ *(\d+)  (\S+) +reward ([+-][\d.]+)$")


def cli_solve_steps(out: str) -> tuple[list[tuple[str, float]], str]:
    """`metaprl solve` text: the (action name, reward) of each step, and the final picture."""
    lines = out.split("\n")
    steps = []
    while (m := STEP_LINE.match(lines[len(steps)])) is not None:
        assert int(m[1]) == len(steps) + 1
        steps.append((m[2], float(m[3])))
    rest = lines[len(steps) :]
    assert rest[0] == "" and rest[-2].startswith("optimal steps:") and rest[-1] == ""
    return steps, "\n".join(rest[1:-2])


def cli_show(out: str) -> tuple[str, dict[str, float]]:
    """`metaprl show` text: the start picture, and the observation by feature name."""
    head, obs_part = out.split("\nobservation:\n")
    picture = head.split("\n", 2)[2]  # after the summary line and the blank line
    features = obs_part.split("\nactions:")[0]
    tokens = features.split()
    return picture, {name: float(value) for name, value in zip(tokens[::2], tokens[1::2])}


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize(("family", "option"), family_options())
def test_start_state_and_optimal_episode_match_the_cli(cli, family, option, seed):
    spec = spec_or_skip(family, 3, option)
    env_id, kwargs = gym_kwargs(family, 3, option)
    env = gym.make(env_id, render_mode="ansi", **kwargs)
    obs, info = env.reset(seed=seed)

    picture, features = cli_show(cli("show", spec, "--seed", str(seed)))
    assert env.render() == picture
    assert list(features) == env.unwrapped.feature_names
    np.testing.assert_allclose(obs, list(features.values()), atol=5e-5)

    steps, final = cli_solve_steps(cli("solve", spec, "--seed", str(seed)))
    names = env.unwrapped.action_names
    ours = []
    for action in env.unwrapped.optimal_plan():
        _, reward, terminated, truncated, step_info = env.step(action)
        assert step_info["invalid_action"] is False
        ours.append((names[action], reward))
    assert ours == steps
    assert terminated and not truncated
    assert env.render() == final
    assert info["optimal_steps"] == len(steps)

    summary = cli.json("solve", spec, "--seed", str(seed))
    plan = metaprl.solve(spec, seed=seed)
    assert (plan.env, plan.seed, plan.steps, plan.return_, plan.optimal_steps, plan.terminated) == (
        summary["env"],
        summary["seed"],
        summary["steps"],
        summary["return"],
        summary["optimal_steps"],
        summary["terminated"],
    )
    assert [(n, r) for n, r in zip(plan.action_names, plan.rewards)] == steps


def test_solve_reports_bad_specs_as_value_errors():
    with pytest.raises(ValueError, match="unknown environment 'maze'"):
        metaprl.solve("maze:2")
    with pytest.raises(ValueError, match="names 3 variants"):
        metaprl.solve("hanoi:1-3")
    with pytest.raises(ValueError, match="no exact solver"):
        metaprl.solve("cartpole")
