import sys, numpy as np, metaprl
d = sys.argv[1]
p = metaprl.load_policy(d)
out = []
for k in range(2, 9):
    env = metaprl.StackingEnv(plates=k, layout='route-nested')
    obs, _ = env.reset(seed=0)
    probs, st = p.probs(obs, None); obs, *_ = env.step(3)   # right, onto P1
    probs, st = p.probs(obs, st); obs, *_ = env.step(4)     # stack plate k
    probs, st = p.probs(obs, st)                           # on the empty P1: should go down
    out.append(f"{k}:{probs[4]:.2f}")
print(" ".join(out))
