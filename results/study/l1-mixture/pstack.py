"""p(stack) of a Stacking program on the empty first route cell, right after its first stack, with
2-8 plates (route-nested): how the leaves' `stack` logit grows with the plates left.
Usage (needs the Python package: pip install ./python): python pstack.py RUN_DIR"""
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
