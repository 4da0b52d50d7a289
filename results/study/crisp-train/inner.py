#!/usr/bin/env python3
"""The inner runs' success in the crisp-training study (see README.md), from run directories.

    python3 results/study/crisp-train/inner.py RUNS_DIR...

Per run: its setting (conditions, crisp_ramp), seed, the extracted program's depth (depth 1
has no condition, so crispness changes nothing) and the mean success rate of the inner runs'
rollouts over the search (meta-iterations 1–125), the first 50 after it (126–175) and the last 75
(176–250), from metrics.csv: whether the program still learns its training variants as its
conditions harden.
"""

from __future__ import annotations

import csv
import sys
import tomllib
from pathlib import Path


def mean(rows: list[dict], a: int, b: int) -> float:
    values = [float(r["success_rate"]) for r in rows[a:b] if r["success_rate"] != ""]
    return sum(values) / max(1, len(values))


def main(dirs: list[str]) -> None:
    print("run\tconditions\tcrisp_ramp\tdepth\t1-125\t126-175\t176-250")
    for top in dirs:
        for run in sorted(Path(top).iterdir()):
            if not (run / "metrics.csv").exists():
                continue
            program = tomllib.loads((run / "config.toml").read_text()).get("program", {})
            with open(run / "metrics.csv") as f:
                rows = list(csv.DictReader(f))
            name = run.name.split("-x")[0]
            depth = next(r["extracted_depth"] for r in rows if r["extracted_depth"] != "")
            conditions, ramp = program.get("conditions", "soft"), program.get("crisp_ramp", "-")
            print(f"{name}\t{conditions}\t{ramp}\t{depth}\t{mean(rows, 0, 125):.2f}\t{mean(rows, 125, 175):.2f}\t{mean(rows, 175, 250):.2f}")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        raise SystemExit(__doc__)
    main(sys.argv[1:])
