"""Per run: the last θ against its tail averages (avg-0.1/0.2/0.5), zero-shot on Stacking:
nested 1-8 (optimal per variant), random subsets of 5-8 (25 episodes each, eval --seed 7)."""
import json, subprocess, sys, os, collections
BIN = sys.argv[1]; OUT = sys.argv[2]
def ev(d, env, eps, seed):
    return json.loads(subprocess.run([BIN, 'eval', d, '--env', env, '--episodes', str(eps), '--seed', str(seed), '--json'], capture_output=True, text=True, check=True).stdout)
agg = collections.defaultdict(list)
for run in sorted(os.listdir(f'{OUT}/runs')):
    d = f'{OUT}/runs/{run}'
    if not os.path.exists(f'{d}/avg-0.5/policy.json'): continue
    line = [run[-32:]]
    for name, p in [('last', d), ('avg-0.1', f'{d}/avg-0.1'), ('avg-0.2', f'{d}/avg-0.2'), ('avg-0.5', f'{d}/avg-0.5')]:
        nest = ev(p, 'stacking:1-8:route-nested', 1, 0)
        bits = ''.join('1' if r['success_rate'] == 1 and r['mean_steps'] <= r['optimal_steps'] + 1e-9 else '0' for r in nest)
        rnd = ev(p, 'stacking:5-8', 25, 7)
        succ = sum(r['success_rate'] for r in rnd) / 4
        ratio = sum(r['mean_steps'] / r['optimal_steps'] for r in rnd) / 4
        goal = bits == '11111111' and succ >= 0.9 and ratio <= 1.05
        import re
        cfg = open(f'{d}/config.toml').read()
        m = ('gru' if 'gru' in run else 'prl') + ' ent=' + re.search(r'ent_coef = (\S+)', cfg).group(1)
        agg[(m, name)].append((bits == '11111111', succ, goal))
        line.append(f'{name} {bits} {succ:.2f} {ratio:5.2f}{"*" if goal else " "}')
    print(' | '.join(line), flush=True)
for k, v in sorted(agg.items()):
    print(k, 'runs', len(v), '1-8 nested', sum(a for a, _, _ in v), 'random %.3f' % (sum(b for _, b, _ in v) / len(v)), 'goals', sum(c for _, _, c in v))
