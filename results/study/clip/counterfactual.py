"""Counterfactual: play with each feature clamped to the range seen on the training variants 1-4
(over the solver's plans from 200 layouts each). Prints per run: nested variants optimal, random
5-8 success, random 5-8 mean steps / optimum (failures at the step limit), without | with.
Usage: python counterfactual.py FAMILY RUN_DIR... (with the metaprl Python package installed).
The range from the solver's plans is training's on Stacking only (see ../README.md)."""
import sys, numpy as np, metaprl
from metaprl.envs import MetaprlEnv
FAM = sys.argv[1]
NESTED = {'hanoi': (':any', 10), 'stacking': (':route-nested', 8), 'hiking': (':trail-nested', 8)}[FAM]
def seen_range(specs, episodes=200):
    lo = hi = None
    for spec in specs:
        for s in range(episodes):
            env = MetaprlEnv(spec); obs, _ = env.reset(seed=s)
            if lo is None: lo = np.full(len(obs), np.inf); hi = np.full(len(obs), -np.inf)
            for a in env.optimal_plan():
                lo = np.minimum(lo, obs); hi = np.maximum(hi, obs)
                obs, r, term, trunc, _ = env.step(a)
                if term: break
    return lo, hi
LO, HI = seen_range([f'{FAM}:{k}' for k in range(1, 5)])
def play(pol, spec, seed, clamp):
    env = MetaprlEnv(spec); obs, info = env.reset(seed=seed); opt = info['optimal_steps']; state = None
    limit = env.max_episode_steps
    for t in range(limit):
        x = np.clip(obs, LO, HI) if clamp else obs
        a, state = pol.act(x.astype(np.float32), state)
        obs, r, term, trunc, _ = env.step(a)
        if term: return t + 1 <= opt, True, (t + 1) / opt
        if trunc: break
    return False, False, limit / opt
for d in sys.argv[2:]:
    pol = metaprl.load_policy(d)
    out = []
    for clamp in [False, True]:
        nested = ''.join('1' if play(pol, f'{FAM}:{k}{NESTED[0]}', 0, clamp)[0] else '0' for k in range(1, NESTED[1] + 1))
        if FAM == 'hanoi':
            out.append(f'{nested} - -'); continue
        rs = [play(pol, f'{FAM}:{k}', 5000 + j, clamp) for k in range(5, 9) for j in range(25)]
        succ = np.mean([r[1] for r in rs])
        ratio = np.mean([np.mean([r[2] for r in rs[i*25:(i+1)*25]]) for i in range(4)])
        out.append(f'{nested} {succ:.2f} {ratio:.2f}')
    print(d, ' | '.join(out), flush=True)
