#!/usr/bin/env python3
"""Tables of the refit screen from screen.csv (screen.py makes it), printed as Markdown.

    python3 results/study/simplify-refit/summary.py screen.csv [more.csv ...]

A program *loses* at a setting when, simplified, it plays fewer nested variants optimally than as
trained, or succeeds less on the held-out layouts of its worst unseen variant (Hanoi: nested only).
"crisp": programs that print (and play) as a decision list. "Within 2×" counts the programs of at most twice their family's reference terms
(`metaprl reference FAMILY`: Hanoi 37, Stacking 24, Hiking 18).
"""
import csv
import statistics
import sys
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "scripts"))
from study_seeds import ranges  # noqa: E402

LIMIT = {"hanoi": 74, "stacking": 48, "hiking": 36}


def main():
    rows = [r for path in sys.argv[1:] for r in csv.DictReader(open(path))]
    trained = {r["run"]: r for r in rows if r["mode"] == "trained"}
    by = defaultdict(list)
    for r in rows:
        if r["mode"] == "simplified":
            by[(r["margin"], r["refit_l1"])].append(r)

    def worst(r):
        return float(r["held_out_worst"]) if r["held_out_worst"] else 1.0

    print("| margin kept | refit L1 | programs that lose | within 2× the reference (Hanoi / Stacking / Hiking) | median terms (Hanoi / Stacking / Hiking) | crisp (Hanoi / Stacking / Hiking) |")
    print("|---|---|---|---|---|---|")
    for (m, l1), rs in sorted(by.items(), key=lambda kv: (float(kv[0][0]), float(kv[0][1].split()[0]), kv[0][1])):
        lose = [r for r in rs if int(r["n_optimal"]) < int(trained[r["run"]]["n_optimal"]) or worst(r) < worst(trained[r["run"]]) - 1e-9]
        fams = ["hanoi", "stacking", "hiking"]
        within = " / ".join(f"{sum(int(r['terms']) <= LIMIT[f] for r in rs if r['family'] == f)} of {sum(r['family'] == f for r in rs)}" for f in fams)
        med = " / ".join(
            f"{statistics.median(ts):.0f}" if (ts := [int(r["terms"]) for r in rs if r["family"] == f]) else "–" for f in fams
        )
        crisp = " / ".join(str(sum(r["reading"] == "crisp" for r in rs if r["family"] == f)) for f in fams)
        names = ", ".join(r["run"].replace("1to4-reptile-prl", "").replace("-gru", " GRU") for r in lose)
        print(f"| {m} | {l1} | {len(lose)} of {len(rs)}{' (' + names + ')' if names else ''} | {within} | {med} | {crisp} |")
    # Per program: nested variants optimal, the worst held-out success, terms.
    settings = sorted(by, key=lambda k: (-float(k[0]), float(k[1].split()[0]), k[1]))
    print()
    print("Per program (nested variants played optimally; Stacking and Hiking: the worst unseen variant's held-out success; terms):")
    print()
    print("| run | trained | " + " | ".join(f"{m} : {l1}" for m, l1 in settings) + " |")
    print("|---|---|" + "---|" * len(settings))
    cell = {(r["run"], r["margin"], r["refit_l1"]): r for r in rows if r["mode"] == "simplified"}

    def show(r):
        opt = [int(x) for x in r["nested_optimal"].split()]
        nested = ranges(opt)
        held = f" {float(r['held_out_worst']):.2f}" if r["held_out_worst"] else ""
        return f"{nested}{held} ({r['terms']}{', crisp' if r['reading'] == 'crisp' and r['mode'] == 'simplified' else ''})"

    for run in sorted(trained):
        print(f"| {run} | {show(trained[run])} | " + " | ".join(show(cell[(run, m, l1)]) if (run, m, l1) in cell else "–" for m, l1 in settings) + " |")


if __name__ == "__main__":
    main()
