"""Policies trained by the CLI, loaded from Python: acting, programs and evaluation agree with
`metaprl eval` and `metaprl program`."""

from __future__ import annotations

import copy
import pickle
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import metaprl

ROOT = Path(__file__).resolve().parents[2]

# Tiny runs: seconds each. The GRU run searches depths 1-2 from a uniform prior and extracts a
# depth-2 program (v = 0.49, 0.51 with this seed): one GRU condition, so a recurrent state to carry.
RUNS = {
    "ppo": ["--env", "hanoi:2"],
    "prl-gru": ["--method", "prl", "--cells", "gru", "--graph-depth", "3", "--uniform-depth-prior", "true", "--env", "hanoi:2"],
    # The program search's Hanoi presets: a GRU toggle and move-shared leaves.
    "search-shared": ["--method", "program-search", "--env", "hanoi:1-3"],
}


@pytest.fixture(scope="module", params=sorted(RUNS))
def run_dir(request, cli, tmp_path_factory):
    out = tmp_path_factory.mktemp(request.param) / "run"
    cli("train", *RUNS[request.param], "--steps", "4096", "--seed", "3", "--out", str(out))
    return out


def python_evaluate(policy, spec, episodes, seed, *, fresh_state_each_episode=False):
    """`metaprl eval` written against the Gymnasium env with an `Agent`: greedy, seeds base +
    size + j, the GRU state carried across the variant's episodes (or, to show the difference,
    restarted at every episode as a plain Gymnasium loop would)."""
    env = metaprl.MetaprlEnv(spec)
    size = int(env.spec_string.split(":")[1])
    agent = policy.agent()
    steps, total, successes, optimum = 0, 0.0, 0, 0.0
    for j in range(episodes):
        if fresh_state_each_episode:
            agent.reset()
        obs, info = env.reset(seed=seed + size + j)
        optimum += info["optimal_steps"]
        while True:
            obs, reward, terminated, truncated, _ = env.step(agent.act(obs))
            steps += 1
            total += reward
            if terminated or truncated:
                successes += terminated
                break
    return {
        "env": spec.split(":")[0],
        "variant": env.spec_string,
        "episodes": episodes,
        "mean_steps": steps / episodes,
        "success_rate": successes / episodes,
        "mean_return": total / episodes,
        "optimal_steps": optimum / episodes,
    }


def test_evaluation_equals_metaprl_eval(cli, run_dir):
    policy = metaprl.load_policy(run_dir)
    expected = cli.json("eval", str(run_dir), "--env", "hanoi:1-3", "--episodes", "3", "--seed", "5")
    assert policy.evaluate("hanoi:1-3", episodes=3, seed=5) == expected
    assert [python_evaluate(policy, f"hanoi:{d}", 3, 5) for d in (1, 2, 3)] == expected
    assert policy.evaluate() == cli.json("eval", str(run_dir))
    if policy.method == "ppo":
        with pytest.raises(ValueError, match="not a program"):
            policy.evaluate(crisp=True)
    else:
        crisp = cli.json("eval", str(run_dir), "--env", "hanoi:1-3", "--episodes", "3", "--seed", "5", "--crisp")
        assert policy.evaluate("hanoi:1-3", episodes=3, seed=5, crisp=True) == crisp
        # Crisp evaluation leaves the policy playing its trained soft chain.
        assert [python_evaluate(policy, f"hanoi:{d}", 3, 5) for d in (1, 2, 3)] == expected


def test_program_text_equals_metaprl_program(cli, run_dir):
    policy = metaprl.load_policy(run_dir)
    if policy.method == "ppo":
        assert policy.program is None
    else:
        assert policy.program == cli("program", str(run_dir))
        assert "program of depth" in policy.program


def test_recurrent_state_is_explicit(run_dir):
    policy = metaprl.load_policy(run_dir)
    env = gym.make("metaprl/Hanoi-v0", discs=2)
    obs, _ = env.reset(seed=0)
    h0 = policy.initial_state()
    a1, h1 = policy.act(obs, None)
    assert policy.act(obs, h0)[0] == a1
    # The same inputs give the same outputs: the object keeps no hidden episode state.
    a2, h2 = policy.act(obs, h1)
    assert policy.act(obs, h1)[0] == a2
    np.testing.assert_array_equal(policy.act(obs, h1)[1], h2)
    if policy.method == "ppo":
        assert h0.shape == h1.shape == (0,)
    else:
        assert h0.size > 0, "the GRU run extracted a program without conditions: change its RUNS settings"
        assert h0.shape == h1.shape and not np.array_equal(h0, h1)
        with pytest.raises(ValueError, match="recurrent state has"):
            policy.act(obs, np.zeros(h0.size + 1, dtype=np.float32))


def test_sampled_actions_follow_the_probabilities(run_dir):
    policy = metaprl.load_policy(run_dir)
    obs, _ = gym.make("metaprl/Hanoi-v0", discs=2).reset(seed=0)
    probs, _ = policy.probs(obs)
    assert probs.shape == (6,) and abs(probs.sum() - 1) < 1e-5
    rng = np.random.default_rng(0)
    draws = [policy.act(obs, greedy=False, rng=rng)[0] for _ in range(4000)]
    freq = np.bincount(draws, minlength=6) / len(draws)
    np.testing.assert_allclose(freq, probs, atol=0.03)
    rng2 = np.random.default_rng(0)
    assert [policy.act(obs, greedy=False, rng=rng2)[0] for _ in range(4000)] == draws


def test_bad_input_raises_value_errors(run_dir, tmp_path):
    policy = metaprl.load_policy(run_dir)
    with pytest.raises(ValueError, match="observations of 9 values, got 4"):
        policy.act(np.zeros(4))
    with pytest.raises(ValueError, match="cannot act in stacking:2"):
        policy.evaluate("stacking:2")
    with pytest.raises(ValueError, match="episodes must be at least 1, got 0"):
        policy.evaluate(episodes=0)
    with pytest.raises(ValueError, match="episodes must be at least 1, got -2"):
        policy.evaluate(episodes=-2)
    with pytest.raises(TypeError, match="episodes must be an integer, got True"):
        policy.evaluate(episodes=True)
    with pytest.raises(ValueError, match=r"seed must be between 0 and 2\*\*63 - 1"):
        policy.evaluate(seed=2**64)
    with pytest.raises(ValueError, match="cannot read the checkpoint sidecar"):
        metaprl.load_policy(tmp_path / "missing")


def test_a_pickled_policy_is_its_checkpoint_without_the_run_directory(run_dir, tmp_path):
    copied = tmp_path / "copy"
    shutil.copytree(run_dir, copied)
    policy = metaprl.load_policy(copied)
    data = pickle.dumps(policy)
    shutil.rmtree(copied)
    for clone in (pickle.loads(data), copy.deepcopy(policy)):
        assert clone.meta == policy.meta and clone.program == policy.program
        assert clone.evaluate("hanoi:1-3", episodes=3, seed=5) == policy.evaluate("hanoi:1-3", episodes=3, seed=5)
        obs, _ = gym.make("metaprl/Hanoi-v0", discs=2).reset(seed=0)
        state = policy.initial_state()
        for _ in range(5):
            (a, state), (b, clone_state) = policy.act(obs, state), clone.act(obs, state)
            assert a == b
            np.testing.assert_array_equal(state, clone_state)
        with pytest.raises(ValueError, match=f"{copied}"):  # messages still name where it came from
            clone.evaluate("stacking:2")


def test_an_agent_carries_the_state_and_restarts_it_on_reset(run_dir):
    policy = metaprl.load_policy(run_dir)
    agent = policy.agent()
    obs, _ = gym.make("metaprl/Hanoi-v0", discs=2).reset(seed=0)
    state = policy.initial_state()
    for _ in range(4):
        action, state = policy.act(obs, state)
        assert agent.act(obs) == action
        np.testing.assert_array_equal(agent.state, state)
    agent.reset()
    np.testing.assert_array_equal(agent.state, policy.initial_state())
    assert policy.recurrent == (policy.method != "ppo")
    clone = pickle.loads(pickle.dumps(agent))
    assert clone.act(obs) == agent.act(obs)
    np.testing.assert_array_equal(clone.state, agent.state)


# A GRU program of the paper profile (committed in results/): `metaprl eval` carries its state
# across the episodes of a variant, and so must an Agent.
GRU_RUN = ROOT / "results" / "paper" / "runs" / "hiking1to4-reptile-prl-gru-s3"


@pytest.mark.skipif(not GRU_RUN.exists(), reason="the committed paper-profile runs are not here")
def test_an_agent_plays_a_gru_program_as_metaprl_eval_carrying_its_state(cli):
    policy = metaprl.load_policy(GRU_RUN)
    assert policy.recurrent
    for n in range(1, 9):
        nested = f"hiking:{n}:trail-nested"
        expected = cli.json("eval", str(GRU_RUN), "--env", nested)
        assert policy.evaluate(nested) == expected, nested
        assert [python_evaluate(policy, nested, 10, 0)] == expected, nested
    # After an episode the state is not the start state: the next episode starts from it.
    agent = policy.agent()
    env = metaprl.MetaprlEnv("hiking:5:trail-nested")
    obs, _ = env.reset(seed=5)
    start = np.array(agent.state, copy=True)
    done = False
    while not done:
        obs, _, terminated, truncated, _ = env.step(agent.act(obs))
        done = terminated or truncated
    assert not np.array_equal(np.asarray(agent.state), start)
