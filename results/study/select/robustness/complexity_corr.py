"""Spearman correlation, per method, between each Stacking checkpoint's generalisation and its complexity
measures (complexity.jsonl, from complexity.py). Usage: python3 complexity_corr.py complexity.jsonl"""
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
import os; sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from spearman import spearman
for method in ['gru', 'prl-s']:
    rs = [r for r in rows if ('reptile-prl-gru' in r['dir']) == (method == 'gru') and 'l1-search' not in r['dir']]
    print(method, len(rs))
    # only runs that play the training variants: what a selection would choose among
    good = [r for r in rs if r['train_succ'] >= 0.99]
    print('  train-perfect', len(good), 'mean gen', sum(r['gen_succ'] for r in good)/max(len(good),1), 'others', sum(r['gen_succ'] for r in rs if r not in good)/max(len(rs)-len(good),1))
    for sub, name in [(rs, 'all'), (good, 'train-perfect')]:
        for f in ['cond_l1', 'leaf_l1', 'cond_nnz', 'leaf_nnz', 'train_succ', 'train_score']:
            print(f'  {name:14s} {f:12s} spearman with gen_succ {spearman([r[f] for r in sub], [r["gen_succ"] for r in sub]):+.2f}')
