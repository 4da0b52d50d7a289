"""Per checkpoint: generalisation on Stacking 5-8 (random route subsets, nested 1-8), the training
score on random subsets of 1-4, and complexity measures of the program, to see which training-only
measure ranks generalisation."""
import json, subprocess, sys, os
sys.path.insert(0, os.path.dirname(__file__))
from st import load
BIN = sys.argv[1]
def ev(d, env, eps, seed):
    out = subprocess.run([BIN, 'eval', d, '--env', env, '--episodes', str(eps), '--seed', str(seed), '--json'], capture_output=True, text=True, check=True).stdout
    return json.loads(out)
for d in sys.argv[2:]:
    meta = json.load(open(f'{d}/policy.json'))
    const = {i for i, _ in meta['constant_features']}
    t = load(f'{d}/policy.safetensors')
    seen = [c for c in range(35) if c not in const]
    def l1(name):
        (shape, a) = t[name]; dd = shape[1]
        return sum(abs(a[r*dd+c]) for r in range(shape[0]) for c in seen)
    def nnz(name, th=0.1):
        (shape, a) = t[name]; dd = shape[1]
        return sum(abs(a[r*dd+c]) > th for r in range(shape[0]) for c in seen)
    cond = 'actor.cond.gru.w_ih' if 'actor.cond.gru.w_ih' in t else 'actor.cond.theta'
    k = t[cond][0][0] // (3 if 'gru' in cond else 1)
    leaves = ['actor.then.weight', 'actor.else.weight']
    gen = ev(d, 'stacking:5-8', 25, 7)
    nest = ev(d, 'stacking:1-8:route-nested', 1, 0)
    tr = ev(d, 'stacking:1-4', 25, 900001)
    def score(rs):  # mean over variants of success x optimum / steps (failures at the limit)
        return sum(r['success_rate'] * r['optimal_steps'] / r['mean_steps'] if r['mean_steps'] > 0 else 0 for r in rs) / len(rs)
    nested_ok = ''.join('1' if r['success_rate'] == 1 and r['mean_steps'] <= r['optimal_steps'] + 1e-9 else '0' for r in nest)
    print(json.dumps(dict(dir=d, k=k, cond_l1=l1(cond), leaf_l1=sum(l1(n) for n in leaves), cond_nnz=nnz(cond), leaf_nnz=sum(nnz(n) for n in leaves),
        gen_succ=sum(r['success_rate'] for r in gen) / 4, gen_score=score(gen), train_succ=sum(r['success_rate'] for r in tr) / 4, train_score=score(tr), nested=nested_ok)), flush=True)
