"""Per counterfactual output file: each run without | with the clip, and whether it meets every
Stacking goal (README: 1-8 nested, random-subset success >= .9, mean steps <= 1.05 x optimum)."""
import sys
for f in sys.argv[1:]:
    print(f)
    G=[0,0]; N=[0,0]; S=[0,0]
    for l in open(f):
        d, rest = l.split(' ', 1); a, b = rest.strip().split(' | ')
        cols = []
        for i, x in enumerate((a, b)):
            n, s, r = x.split(); s = float(s); r = float(r)
            goal = n == '11111111' and s >= .9 and r <= 1.05
            G[i] += goal; N[i] += n == '11111111'; S[i] += s
            cols.append(f'{n} {s:.2f} {r:5.2f} {"GOAL" if goal else "    "}')
        print('  ', d.split('-s')[-1][:4], ' | '.join(cols))
    n = sum(1 for _ in open(f))
    print(f'  goals {G[0]} -> {G[1]}, 1-8 nested {N[0]} -> {N[1]}, random {S[0]/n:.2f} -> {S[1]/n:.2f} (n={n})')
