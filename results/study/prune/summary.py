#!/usr/bin/env python3
"""The pruning study's CSV and table (see README.md).

    python3 results/study/prune/summary.py collect LABEL=EVAL.CSV... > runs.csv
    python3 results/study/prune/summary.py table runs.csv [SCREEN.CSV...]

`collect` keeps one row per run of each reproduction's eval.csv: the family, the nested
variants played optimally zero-shot, the least held-out success over 5–8, whether every goal
is met (`metaprl goals`), the printed terms and the share of evaluation states where the crisp
reading acts as the program plays. `table` prints the README's table, one row per family,
method and setting, with the counts within twice the family's reference terms, meeting every
goal, and both; then, from `../simplify-refit/screen.py`'s CSVs, the Hiking programs at the
presets (margin 0.25) on the same seeds, whose goal omits the steps check (1–8 nested and
held-out success ≥ 0.9).
"""

from __future__ import annotations

import csv
import sys
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "scripts"))
from study_seeds import summary_rows  # noqa: E402

# Twice the reference programs' terms (`metaprl reference FAMILY`): the size issue 34 asks for.
WITHIN = {"hanoi": 74, "stacking": 48, "hiking": 36}
FIELDS = ["label", "family", "method", "seed", "nested", "held_out_least", "goal", "terms", "crisp_agreement"]


def collect(args: list[str]) -> None:
    w = csv.DictWriter(sys.stdout, fieldnames=FIELDS, lineterminator="\n")
    w.writeheader()
    w.writerows(summary_rows(args))


def table(runs_csv: str, screens: list[str]) -> None:
    by = defaultdict(list)
    with open(runs_csv) as f:
        for r in csv.DictReader(f):
            by[(r["family"], r["method"], r["label"])].append(r)
    print("| family | method | setting | seeds | nested 1–8, per seed | held-out success, least of 5–8 | "
          "terms | within 2× reference | every goal | both |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for (family, method, label), rs in sorted(by.items()):
        rs.sort(key=lambda r: int(r["seed"]))
        seeds = [int(r["seed"]) for r in rs]
        within = WITHIN[family]
        print(f"| {family} | {method} | {label} | {min(seeds)}–{max(seeds)} | " + " | ".join([
            " / ".join(r["nested"] for r in rs),
            " / ".join(r["held_out_least"] for r in rs),
            " / ".join(r["terms"] for r in rs),
            f"{sum(int(r['terms']) <= within for r in rs)} of {len(rs)} (≤ {within})",
            f"**{sum(int(r['goal']) for r in rs)} of {len(rs)}**",
            f"{sum(int(r['goal']) and int(r['terms']) <= within for r in rs)} of {len(rs)}",
        ]) + " |")
    seeds = {int(r["seed"]) for rs in by.values() for r in rs if r["family"] == "hiking"}
    screened = defaultdict(list)
    for path in screens:
        with open(path) as f:
            for r in csv.DictReader(f):
                if r["mode"] == "simplified" and r["margin"] == "0.25" and int(r["seed"]) in seeds:
                    screened[r["method"]].append(r)
    if screened:
        print()
        print("| family | method | setting | seeds | terms | within 2× reference | 1–8 and ≥ 0.9 held out | both |")
        print("|---|---|---|---|---|---|---|---|")
    for method, rs in sorted(screened.items()):
        rs.sort(key=lambda r: int(r["seed"]))
        ok = [int(r["n_optimal"]) == 8 and float(r["held_out_worst"]) >= 0.9 for r in rs]
        small = [int(r["terms"]) <= WITHIN[r["family"]] for r in rs]
        print(f"| {rs[0]['family']} | {method} | presets (`../simplify-refit/`) | {rs[0]['seed']}–{rs[-1]['seed']} | "
              + " / ".join(r["terms"] for r in rs)
              + f" | {sum(small)} of {len(rs)} | {sum(ok)} of {len(rs)} | "
              + f"{sum(o and w for o, w in zip(ok, small))} of {len(rs)} |")


if __name__ == "__main__":
    if len(sys.argv) < 3 or sys.argv[1] not in ("collect", "table"):
        raise SystemExit(__doc__)
    if sys.argv[1] == "collect":
        collect(sys.argv[2:])
    else:
        table(sys.argv[2], sys.argv[3:])
