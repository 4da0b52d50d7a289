"""Per finished run of a reproduce dir: zero-shot with the run's input clip (eval.json) against
the same checkpoint without it (metaprl eval on a copy with input_clip removed, same seeds).
Usage: python paired.py METAPRL_BINARY REPRODUCE_DIR, on a reproduce directory that still has its
runs' eval.json (the committed study directories do not: their paired.txt is the output)."""
import json, subprocess, sys, os, shutil, tempfile
BIN, OUT = sys.argv[1], sys.argv[2]
def summary(rs, fam):
    nested = [r for r in rs if 'nested' in r['variant'] or (fam == 'hanoi')]
    opt = [int(r['variant'].split(':')[1]) for r in nested if r['success_rate'] == 1 and r['mean_steps'] <= r['optimal_steps'] + 1e-9]
    rnd = [r for r in rs if fam != 'hanoi' and 'nested' not in r['variant'] and int(r['variant'].split(':')[1]) >= 5]
    s = sum(r['success_rate'] for r in rnd) / max(len(rnd), 1)
    return ','.join(map(str, opt)), s
for run in sorted(os.listdir(f'{OUT}/runs')):
    d = f'{OUT}/runs/{run}'
    if not os.path.exists(f'{d}/eval.json'): continue
    ev = json.load(open(f'{d}/eval.json'))
    fam = ev['family']; seed = ev['seed']
    specs = sorted({r['variant'] for r in ev['zero_shot']}, key=lambda v: (('nested' in v), int(v.split(':')[1])))
    tmp = tempfile.mkdtemp()
    for f in ['policy.json', 'policy.safetensors']: shutil.copy(f'{d}/{f}', tmp)
    m = json.load(open(f'{tmp}/policy.json')); had = m.pop('input_clip', None) is not None
    json.dump(m, open(f'{tmp}/policy.json', 'w'))
    plain = []
    for v in specs:
        out = subprocess.run([BIN, 'eval', tmp, '--env', v, '--episodes', '10', '--seed', str(seed * 1000), '--json'], capture_output=True, text=True, check=True).stdout
        plain += json.loads(out)
    shutil.rmtree(tmp)
    a, b = summary(plain, fam), summary(ev['zero_shot'], fam)
    print(f'{run[:40]:40s} clip-in-checkpoint={had}  unclipped: {a[0]:18s} {a[1]:.2f}   clipped: {b[0]:18s} {b[1]:.2f}')
