#!/usr/bin/env python3
"""The study's README from its margin-*/printed.csv (run.sh makes them)."""
import csv
import statistics
from collections import defaultdict
from pathlib import Path

HERE = Path(__file__).resolve().parent


def optimal(r):
    return float(r["success"]) >= 1.0 and r["optimal"] not in ("", "None") and float(r["mean_steps"]) <= float(r["optimal"]) + 1e-9


def main():
    lines = [
        "# results/study/simplify-margin: how much of its margin a simplified program keeps",
        "",
        "Made by `bash results/study/simplify-margin/run.sh` (then `python3 results/study/simplify-margin/summary.py`).",
        "The 25 screening programs of `results/study/clip/` (ReptilePRL and the GRU method on Hanoi and",
        "Hiking, seeds 100–104; the GRU method on Stacking, seeds 110–114; checkpoints from the commit",
        "before the lean results/, a7bd3d7^), simplified with `metaprl simplify --margin M` and played as",
        "trained and as simplified: the nested variants (10 episodes) and 100 held-out layouts per unseen",
        "variant 5–8. A program *loses* when, simplified, it plays fewer nested variants optimally or",
        "succeeds less on the held-out layouts of its worst unseen variant than as trained.",
        "",
        "| margin kept | programs that lose | of them Stacking | median terms after (before: 400–2512 Hiking, 54–394 Hanoi, 1311 Stacking) |",
        "|---|---|---|---|",
    ]
    for d in sorted(HERE.glob("margin-*"), key=lambda p: float(p.name.split("-", 1)[1])):
        rows = list(csv.DictReader(open(d / "printed.csv")))
        by = defaultdict(lambda: defaultdict(list))
        for r in rows:
            by[r["run"]][r["mode"]].append(r)
        lose, lose_stacking = 0, 0
        for run, modes in by.items():
            def score(rs):
                nested = sum(1 for r in rs if r["episodes"] == "10" and optimal(r))
                held = [float(r["success"]) for r in rs if r["episodes"] == "100"]
                return nested, min(held) if held else 1.0
            t, s = score(modes["trained"]), score(modes["simplified"])
            if s[0] < t[0] or s[1] < t[1] - 1e-9:
                lose += 1
                lose_stacking += run.startswith("stacking")
        readme = (d / "README.md").read_text()
        sizes = [int(line.split("|")[2].split("→")[1]) for line in readme.splitlines() if line.startswith("| ") and "→" in line.split("|")[2] and "terms" not in line]
        lines.append(f"| {d.name.split('-', 1)[1]} | {lose} of {len(by)} | {lose_stacking} | {statistics.median(sizes):.0f} |")
    lines += ["", "Each margin's per-program table: `margin-M/README.md`; per run, reading and variant: `margin-M/printed.csv`.", ""]
    (HERE / "README.md").write_text("\n".join(lines))


main()
