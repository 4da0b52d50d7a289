#!/usr/bin/env python3
"""The crisp-training study's tables (see README.md), from the eval.csv files `run.sh` keeps.

    python3 results/study/crisp-train/summary.py FAMILY:EVAL.CSV...

One row per family, method and setting: per seed (s100 / … / s104) the nested variants played
optimally zero-shot, the least held-out success over the unseen variants 5–8 (100 fresh
layouts each), the printed program's terms and reading; then how many seeds meet the goals
(optimal on 1–8 nested, held-out success ≥ 0.9 at mean steps ≤ 1.05 × optimal on each of 5–8).
"""

from __future__ import annotations

import csv
import sys
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "scripts"))
from study_seeds import ranges  # noqa: E402


def runs(path: str) -> dict[tuple[str, str], dict[int, dict]]:
    """(setting, method) → seed → the run's summary."""
    by_run: dict[tuple[str, str, int], list[dict]] = defaultdict(list)
    with open(path) as f:
        for row in csv.DictReader(f):
            by_run[(row["setting"], row["method"], int(row["seed"]))].append(row)
    out: dict[tuple[str, str], dict[int, dict]] = defaultdict(dict)
    for (setting, method, seed), rows in by_run.items():
        nested = [
            int(r["variant"])
            for r in rows
            if r["mode"] == "zero-shot"
            and r["layout"] == "nested"
            and float(r["success"]) == 1
            and float(r["mean_steps"]) <= float(r["optimal"])
        ]
        held = [r for r in rows if r["mode"] == "held-out"]
        success = min(float(r["success"]) for r in held)
        ratio = max(float(r["mean_steps"]) / float(r["optimal"]) for r in held)
        out[(setting, method)][seed] = {
            "nested": nested,
            "success": success,
            "goal": set(range(1, 9)) <= set(nested) and success >= 0.9 and ratio <= 1.05,
            "size": int(rows[0]["program_size"]),
            # The share of evaluation states on which the crisp reading acts as the program plays.
            "crisp": float(rows[0]["crisp_agreement"]) == 1.0,
        }
    return out


def main(args: list[str]) -> None:
    print("| family | method | setting | nested 1–8, per seed | held-out success, least of 5–8 | terms | crisp | goals |")
    print("|---|---|---|---|---|---|---|---|")
    for arg in args:
        family, path = arg.split(":", 1)
        for (setting, method), seeds in sorted(runs(path).items(), key=lambda kv: (kv[0][1], kv[0][0])):
            order = sorted(seeds)
            cells = [
                " / ".join(ranges(seeds[s]["nested"]) for s in order),
                " / ".join(f"{seeds[s]['success']:.2f}" for s in order),
                " / ".join(str(seeds[s]["size"]) for s in order),
                f"{sum(seeds[s]['crisp'] for s in order)} of {len(order)}",
                f"{sum(seeds[s]['goal'] for s in order)} of {len(order)}",
            ]
            setting = setting.replace("program.", "").replace("defaults", "preset (soft)")
            print(f"| {family} | {method} | {setting} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        raise SystemExit(__doc__)
    main(sys.argv[1:])
