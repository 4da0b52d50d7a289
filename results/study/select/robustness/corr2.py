"""Spearman correlation, per method, between each Stacking checkpoint's generalisation (clamp_all.txt: the
random-subset success on 5-8 with the clip, from ../../clip/counterfactual.py) and its training-only
robustness scores (robust.jsonl, from robust.py). Usage: python3 corr2.py clamp_all.txt robust.jsonl"""
import json, sys
gen = {}
for l in open(sys.argv[1]):
    d, a, b = l.split(' | ')[0].split()[0], l.split(' | ')[0], l.split(' | ')[1]
    nb, sb = b.split()[:2]; gen[d] = (float(sb), nb)
rows = [json.loads(l) for l in open(sys.argv[2])]
import os; sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from spearman import spearman as sp
for m in ['gru', 'prl']:
    rs = [r for r in rows if ('reptile-prl-gru' in r['dir']) == (m == 'gru') and 'l1-search' not in r['dir']]
    good = [r for r in rs if r['none'] >= 0.99]
    for sub, nm in [(rs, 'all'), (good, 'train-perfect')]:
        g = [gen[r['dir']][0] for r in sub]
        print(m, nm, len(sub), 'mean gen %.2f' % (sum(g)/len(g)))
        for k in ['none', 'none_score', 'mult0.2', 'mult0.2_score', 'mult0.4', 'mult0.4_score', 'halve']:
            print('   %-14s spearman %+.2f' % (k, sp([r[k] for r in sub], g)))
        # top quartile by halve: mean gen
        for k in ['halve', 'mult0.4_score']:
            s = sorted(sub, key=lambda r: -r[k]); q = s[:len(s)//4]
            print('   top quarter by %s: mean gen %.2f, 1-8 nested %d/%d (all: %d/%d)' % (k, sum(gen[r['dir']][0] for r in q)/len(q), sum(gen[r['dir']][1]=='11111111' for r in q), len(q), sum(gen[r['dir']][1]=='11111111' for r in sub), len(sub)))
