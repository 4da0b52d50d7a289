#!/usr/bin/env python3
"""The readable-Stacking study's CSV and tables (see README.md).

    python3 results/study/readable-stacking/summary.py collect LABEL=EVAL.CSV... > runs.csv
    python3 results/study/readable-stacking/summary.py table runs.csv SIMPLIFY.CSV...

`collect` keeps one row per run of each reproduction's eval.csv (the nested variants played
optimally zero-shot, the least held-out success over 5–8, whether every goal is met, the
printed terms, the share of evaluation states where the crisp reading acts as the program
plays), so the study keeps kilobytes, not the reproductions' full CSVs. `table` prints the
README's tables: the training settings (runs.csv), then the simplification settings tried on
the same checkpoints (the CSVs of `../simplify-refit/screen.py`, whose goal omits the steps
check: 1–8 nested and held-out success ≥ 0.9).
"""

from __future__ import annotations

import csv
import sys
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "scripts"))
from study_seeds import summary_rows  # noqa: E402

# Twice the Stacking reference program's 24 terms: the size issue 34 asks for.
WITHIN = 48
FIELDS = ["label", "method", "seed", "nested", "held_out_least", "goal", "terms", "crisp_agreement"]


def collect(args: list[str]) -> None:
    w = csv.DictWriter(sys.stdout, fieldnames=FIELDS, lineterminator="\n", extrasaction="ignore")
    w.writeheader()
    w.writerows(summary_rows(args))


def table(runs_csv: str, simplified: list[str]) -> None:
    by = defaultdict(list)
    with open(runs_csv) as f:
        for r in csv.DictReader(f):
            by[(r["method"], r["label"])].append(r)
    print("| method | setting | seeds | nested 1–8, per seed | held-out success, least of 5–8 | terms | "
          f"within {WITHIN} | every goal |")
    print("|---|---|---|---|---|---|---|---|")
    for (method, label), rs in sorted(by.items()):
        seeds = [int(r["seed"]) for r in rs]
        print(f"| {method} | {label} | {min(seeds)}–{max(seeds)} | " + " | ".join([
            " / ".join(r["nested"] for r in rs),
            " / ".join(r["held_out_least"] for r in rs),
            " / ".join(r["terms"] for r in rs),
            f"{sum(int(r['terms']) <= WITHIN for r in rs)} of {len(rs)}",
            f"**{sum(int(r['goal']) for r in rs)} of {len(rs)}**",
        ]) + " |")
    print()
    print(f"| method | checkpoints | simplification | seeds | terms, per seed | within {WITHIN} | 1–8 and ≥ 0.9 held out |")
    print("|---|---|---|---|---|---|---|")
    for path in simplified:
        groups = defaultdict(list)
        with open(path) as f:
            for r in csv.DictReader(f):
                if r["mode"] == "simplified":
                    groups[(r["method"], r["refit_l1"], r["margin"])].append(r)
        for (method, refit, margin), rs in sorted(groups.items()):
            rs.sort(key=lambda r: int(r["seed"]))
            seeds = [int(r["seed"]) for r in rs]
            ok = sum(int(r["n_optimal"]) == 8 and float(r["held_out_worst"]) >= 0.9 for r in rs)
            print(f"| {method} | {Path(path).stem} | refit L1 {refit}, margin {margin} | {min(seeds)}–{max(seeds)} | "
                  + " / ".join(r["terms"] for r in rs)
                  + f" | {sum(int(r['terms']) <= WITHIN for r in rs)} of {len(rs)} | {ok} of {len(rs)} |")


if __name__ == "__main__":
    if len(sys.argv) < 3 or sys.argv[1] not in ("collect", "table"):
        raise SystemExit(__doc__)
    if sys.argv[1] == "collect":
        collect(sys.argv[2:])
    else:
        table(sys.argv[2], sys.argv[3:])
