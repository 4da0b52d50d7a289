"""Policies trained by the CLI, loaded from Python: acting, programs and evaluation agree with
`metaprl eval` and `metaprl program`."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import metaprl

# Tiny runs: seconds each. The GRU run searches depths 1-2 from a uniform prior and extracts a
# depth-2 program (v = 0.49, 0.51 with this seed): one GRU condition, so a recurrent state to carry.
RUNS = {
    "ppo": ["--env", "hanoi:2"],
    "prl-gru": ["--method", "prl", "--cells", "gru", "--graph-depth", "3", "--uniform-depth-prior", "true", "--env", "hanoi:2"],
}


@pytest.fixture(scope="module", params=sorted(RUNS))
def run_dir(request, cli, tmp_path_factory):
    out = tmp_path_factory.mktemp(request.param) / "run"
    cli("train", *RUNS[request.param], "--steps", "4096", "--seed", "3", "--out", str(out))
    return out


def python_evaluate(policy, discs, episodes, seed):
    """`metaprl eval` written against the Gymnasium env: greedy, state carried across episodes."""
    env = gym.make("metaprl/Hanoi-v0", discs=discs)
    state = None
    steps, total, successes, optimum = 0, 0.0, 0, 0.0
    for j in range(episodes):
        obs, info = env.reset(seed=seed + discs + j)
        optimum += info["optimal_steps"]
        while True:
            action, state = policy.act(obs, state)
            obs, reward, terminated, truncated, _ = env.step(action)
            steps += 1
            total += reward
            if terminated or truncated:
                successes += terminated
                break
    return {
        "env": "hanoi",
        "variant": f"hanoi:{discs}",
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
    assert [python_evaluate(policy, d, 3, 5) for d in (1, 2, 3)] == expected
    assert policy.evaluate() == cli.json("eval", str(run_dir))
    if policy.method == "ppo":
        with pytest.raises(ValueError, match="not a program"):
            policy.evaluate(crisp=True)
    else:
        crisp = cli.json("eval", str(run_dir), "--env", "hanoi:1-3", "--episodes", "3", "--seed", "5", "--crisp")
        assert policy.evaluate("hanoi:1-3", episodes=3, seed=5, crisp=True) == crisp
        # Crisp evaluation leaves the policy playing its trained soft chain.
        assert [python_evaluate(policy, d, 3, 5) for d in (1, 2, 3)] == expected


def test_program_text_equals_metaprl_program(cli, run_dir):
    policy = metaprl.load_policy(run_dir)
    if policy.method == "ppo":
        assert policy.program is None
    else:
        assert policy.program == cli("program", str(run_dir))
        assert "if " in policy.program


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
    with pytest.raises(ValueError, match="episodes must be at least 1"):
        policy.evaluate(episodes=0)
    with pytest.raises(ValueError, match="cannot read the checkpoint sidecar"):
        metaprl.load_policy(tmp_path / "missing")
