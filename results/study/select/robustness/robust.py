"""Training-only robustness scores per checkpoint: success on Stacking 1-4 (random route subsets,
seeds 900000+j) with the observation perturbed, the input clamped to the range seen in training."""
import sys, json, numpy as np, metaprl
from metaprl.envs import MetaprlEnv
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
LO, HI = seen_range([f'stacking:{k}' for k in range(1, 5)])
def play(pol, spec, seed, pert, rng):
    env = MetaprlEnv(spec); obs, info = env.reset(seed=seed); opt = info['optimal_steps']; state = None
    for t in range(env.max_episode_steps):
        x = pert(np.asarray(obs, dtype=np.float64), rng)
        x = np.clip(x, LO, HI)
        a, state = pol.act(x.astype(np.float32), state)
        obs, r, term, trunc, _ = env.step(a)
        if term: return 1.0, opt / (t + 1)
        if trunc: break
    return 0.0, 0.0
def mult(d):
    return lambda x, rng: x * rng.uniform(1 - d, 1 + d, size=x.shape)
def halve(x, rng):
    y = x.copy(); y[:33] = y[:33] * 0.5; return y
PERTS = {'none': lambda x, rng: x, 'mult0.2': mult(0.2), 'mult0.4': mult(0.4), 'halve': halve}
EPS = 15
for d in sys.argv[1:]:
    pol = metaprl.load_policy(d)
    out = {'dir': d}
    for name, p in PERTS.items():
        rng = np.random.default_rng(12345)
        rs = [play(pol, f'stacking:{k}', 900000 + j, p, rng) for k in range(1, 5) for j in range(EPS)]
        out[name] = float(np.mean([r[0] for r in rs])); out[name + '_score'] = float(np.mean([r[1] for r in rs]))
    print(json.dumps(out), flush=True)
