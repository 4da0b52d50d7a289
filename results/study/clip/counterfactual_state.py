"""Counterfactual: the input clip, then also the GRU state clipped to the range it took in greedy
play on the training variants (100 random layouts of each of 1-4). Stacking only.
Usage: python counterfactual_state.py RUN_DIR... (with the metaprl Python package installed)."""
import sys
import numpy as np
import metaprl
from metaprl.envs import MetaprlEnv


def seen_range(specs, episodes=200):
    """The range of every feature over the solver's plans (on Stacking: the range training sees)."""
    lo = hi = None
    for spec in specs:
        for s in range(episodes):
            env = MetaprlEnv(spec)
            obs, _ = env.reset(seed=s)
            if lo is None:
                lo, hi = np.full(len(obs), np.inf), np.full(len(obs), -np.inf)
            for a in env.optimal_plan():
                lo, hi = np.minimum(lo, obs), np.maximum(hi, obs)
                obs, _, term, _, _ = env.step(a)
                if term:
                    break
    return lo, hi


LO, HI = seen_range([f"stacking:{k}" for k in range(1, 5)])


def run(pol, spec, seed, h_range=None, record=None):
    env = MetaprlEnv(spec)
    obs, info = env.reset(seed=seed)
    opt, state = info["optimal_steps"], None
    for t in range(env.max_episode_steps):
        a, state = pol.act(np.clip(obs, LO, HI).astype(np.float32), state)
        if record is not None:
            record.append(state.copy())
        if h_range is not None:
            state = np.clip(state, h_range[0], h_range[1]).astype(np.float32)
        obs, _, term, trunc, _ = env.step(a)
        if term:
            return t + 1 <= opt, True, (t + 1) / opt
        if trunc:
            break
    return False, False, env.max_episode_steps / opt


for d in sys.argv[1:]:
    pol, rec = metaprl.load_policy(d), []
    for k in range(1, 5):
        for j in range(100):
            run(pol, f"stacking:{k}", 777000 + j, record=rec)
    states = np.array(rec)
    out = []
    for h in [None, (states.min(0), states.max(0))]:
        nested = "".join("1" if run(pol, f"stacking:{k}:route-nested", 0, h)[0] else "0" for k in range(1, 9))
        rs = [run(pol, f"stacking:{k}", 5000 + j, h) for k in range(5, 9) for j in range(25)]
        out.append(f"{nested} {np.mean([r[1] for r in rs]):.2f} {np.mean([r[2] for r in rs]):.2f}")
    print(d, " | ".join(out), flush=True)
