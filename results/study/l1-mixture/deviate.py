"""First deviation from the solver's plan on the nested Stacking variants: step, gripper cell,
action taken / planned, plates left on the table. A GRU state carries across episodes as in
`metaprl eval`; one episode per variant from the initial state here.
Usage (needs the Python package: pip install ./python): python deviate.py RUN_DIR..."""
import sys, numpy as np, metaprl
names = ['up', 'down', 'left', 'right', 'stack']
for d in sys.argv[1:]:
    p = metaprl.load_policy(d)
    out = []
    for k in range(1, 9):
        env = metaprl.StackingEnv(plates=k, layout='route-nested')
        obs, _ = env.reset(seed=0)
        plan = env.optimal_plan(); st = None; dev = None
        for t, want in enumerate(plan):
            probs, st = p.probs(obs, st); a = int(np.argmax(probs))
            if a != want:
                left = int((obs[:25] > 0).sum())
                dev = f"{k}:t{t}({round(obs[33]*4)},{round(obs[34]*4)}) {names[a]}/{names[want]} left{left}"
                break
            obs, *_ = env.step(a)
        if dev: out.append(dev)
    print(d.split('/')[-1][:40], '|', '; '.join(out) or 'optimal on 1-8')
