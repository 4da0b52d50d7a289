"""Counterfactual (run from /work/runs/s20 with counterfactual.py beside it as clamp2.py): the input clip, then also the GRU state clipped to the range it took in greedy
play on the training variants (random layouts of 1-4)."""
import sys, numpy as np, metaprl
from metaprl.envs import MetaprlEnv
sys.argv.insert(1, 'stacking')
exec(open('/work/runs/s20/clamp2.py').read().split('def play(')[0].split("FAM = sys.argv[1]")[1].replace('NESTED = ', 'FAM="stacking"\nNESTED = ', 1))
def run(pol, spec, seed, hr=None, rec=None):
    env = MetaprlEnv(spec); obs, info = env.reset(seed=seed); opt = info['optimal_steps']; state = None
    for t in range(env.max_episode_steps):
        a, state = pol.act(np.clip(obs, LO, HI).astype(np.float32), state)
        if rec is not None: rec.append(state.copy())
        if hr is not None: state = np.clip(state, hr[0], hr[1]).astype(np.float32)
        obs, r, term, trunc, _ = env.step(a)
        if term: return t + 1 <= opt, True, (t + 1) / opt
        if trunc: break
    return False, False, env.max_episode_steps / opt
for d in sys.argv[2:]:
    pol = metaprl.load_policy(d); rec = []
    for k in range(1, 5):
        for j in range(100): run(pol, f'stacking:{k}', 777000 + j, rec=rec)
    H = np.array(rec); hr = (H.min(0), H.max(0))
    out = []
    for h in [None, hr]:
        nested = ''.join('1' if run(pol, f'stacking:{k}:route-nested', 0, h)[0] else '0' for k in range(1, 9))
        rs = [run(pol, f'stacking:{k}', 5000 + j, h) for k in range(5, 9) for j in range(25)]
        out.append(f'{nested} {np.mean([r[1] for r in rs]):.2f} {np.mean([r[2] for r in rs]):.2f}')
    print(d.split('/')[-1][:34], ' | '.join(out), flush=True)
