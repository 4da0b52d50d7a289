#!/usr/bin/env python3
"""Write a study directory's README.md: the command that reproduces it (from its plan.json)
and its result tables (from the report.md `metaprl reproduce` wrote there), so a study keeps
what a claim needs (README, CSVs, scripts) without its run directories, programs and figures.

    python3 scripts/study_readme.py results/study/l1/stacking-prl [more dirs...]

The narrative of every study (what was asked, what it showed) is in results/study/README.md.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

DEFAULT_METHODS = ["ppo", "reptile-ppo", "reptile-prl", "reptile-prl-gru"]


def command(plan: dict) -> str:
    """The `metaprl reproduce` invocation that makes this plan."""
    args = ["metaprl reproduce", f"--profile {plan['profile']}"]
    if plan["families"] != ["hanoi", "stacking", "hiking"]:
        args.append("--envs " + ",".join(plan["families"]))
    if plan["methods"] != DEFAULT_METHODS:
        args.append("--methods " + ",".join(plan["methods"]))
    seeds = plan["seeds"]
    consecutive = seeds == list(range(seeds[0], seeds[0] + len(seeds)))
    if not consecutive:
        raise SystemExit(f"seeds {seeds} are not consecutive: write this README by hand")
    args.append(f"--seeds {len(seeds)}")
    if seeds[0] != 0:
        args.append(f"--first-seed {seeds[0]}")
    if plan.get("option"):
        args.append(f"--layout {plan['option']}")
    # The grid: one --set per key, its values in the order the settings list them.
    keys: dict[str, list[str]] = {}
    for setting in plan["settings"]:
        for override in setting:
            key, value = override.split("=", 1)
            values = keys.setdefault(key, [])
            if value not in values:
                values.append(value)
    grid: list[list[str]] = [[]]
    for key, values in keys.items():
        grid = [g + [f"{key}={v}"] for g in grid for v in values]
    if grid != plan["settings"] and plan["settings"] != [[]]:
        raise SystemExit(f"the settings are not the grid of their values: write this README by hand")
    for key, values in keys.items():
        args.append(f"--set '{key}={','.join(values)}'")
    return " \\\n    ".join(args)


def tables(report: str) -> str:
    """The result sections of a report (up to its programs, runs and configurations), without
    figure links."""
    keep = []
    for line in report.splitlines():
        if line.startswith("## ") and line[3:].strip() in ("Programs", "Runs", "Configurations"):
            break
        if line.startswith("!["):
            continue
        keep.append(line)
    # Drop the report's own title and plan line: the README says them.
    while keep and not keep[0].startswith("## ") and not keep[0].startswith("Cells give"):
        keep.pop(0)
    text = "\n".join(keep).strip() + "\n"
    while "\n\n\n" in text:
        text = text.replace("\n\n\n", "\n\n")
    return text


def main(dirs: list[str]) -> int:
    for d in map(Path, dirs):
        plan = json.loads((d / "plan.json").read_text())
        report = d / "report.md"
        body = tables(report.read_text()) if report.exists() else ""
        text = (
            f"# {d.as_posix()}\n\n"
            "Made by this command at the commit that added this directory (the presets may have\n"
            "changed since; `git log -- DIR` finds it). Its run directories, programs and figures\n"
            "are not kept: the command trains them again, byte-identically at that commit.\n\n"
            f"```sh\n{command(plan)}\n```\n\n"
            "What the study asked and showed: `results/study/README.md`. Per run and variant:\n"
            "`eval.csv`.\n\n"
            + body
        )
        (d / "README.md").write_text(text)
        print(d / "README.md")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
