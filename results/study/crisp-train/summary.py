#!/usr/bin/env python3
"""The crisp-training study's tables (see README.md), from the eval.csv files `run.sh` keeps.

    python3 results/study/crisp-train/summary.py FAMILY:EVAL.CSV...

One row per family, method and setting: per seed (s100 / … / s104) the nested variants played
optimally zero-shot, the least held-out success over the unseen variants 5–8 (100 fresh
layouts each), the printed program's terms and reading; then how many seeds meet the goals
(optimal on 1–8 nested, held-out success ≥ 0.9 at mean steps ≤ 1.05 × optimal on each of 5–8).
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "scripts"))
from study_seeds import ranges, runs  # noqa: E402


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
