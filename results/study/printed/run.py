#!/usr/bin/env python3
"""Measurements of the meta-learned programs of a reproduction: for every
ReptilePRL and GRU-method run, the program as trained (`eval --trained`), as simplified (what
the checkpoint plays), as printed (`eval --as-printed`, the text read back) and in the crisp
reading (`eval --crisp`), on the nested variants (10 episodes, Hanoi 1–10, else 1–8) and on 100
held-out layouts per unseen variant (the seeds `reproduce` holds out, bit 62). Writes
printed.csv and README.md beside this script.

    python3 results/study/printed/run.py [metaprl binary] [reproduction dir]
    # defaults: target/release/metaprl results/paper
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent.parent
MODES = {"trained": ["--trained"], "simplified": [], "as-printed": ["--as-printed"], "crisp": ["--crisp"]}
REFERENCE_TERMS = {"hanoi": 37, "stacking": 24, "hiking": 18}  # the references' weighted terms, counted as `·` in their text


def held_out_base(seed: int) -> int:
    return (1 << 62) | (seed * 1_000_000) & ((1 << 62) - 1)


def evaluate(binary: str, run: Path, env: str, episodes: int, seed: int, mode: str) -> list[dict]:
    args = [binary, "eval", str(run), "--env", env, "--episodes", str(episodes), "--seed", str(seed), "--json"]
    out = subprocess.run(args + MODES[mode], check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def optimal(v: dict) -> bool:
    return v["success_rate"] >= 1.0 and v["optimal_steps"] is not None and v["mean_steps"] <= v["optimal_steps"] + 1e-9


def ranges(sizes: list[int]) -> str:
    parts, i = [], 0
    while i < len(sizes):
        j = i
        while j + 1 < len(sizes) and sizes[j + 1] == sizes[j] + 1:
            j += 1
        parts.append(str(sizes[i]) if i == j else f"{sizes[i]}–{sizes[j]}")
        i = j + 1
    return ", ".join(parts) or "none"


def main() -> None:
    binary = sys.argv[1] if len(sys.argv) > 1 else str(ROOT / "target/release/metaprl")
    repro = Path(sys.argv[2]) if len(sys.argv) > 2 else ROOT / "results/paper"
    rows, runs = [], []
    for run in sorted((repro / "runs").glob("*reptile-prl*")):
        meta = json.loads((run / "policy.json").read_text())
        family = meta["env"].split(":")[0]
        seed = meta["seed"]
        nested = "hanoi:1-10" if family == "hanoi" else f"{family}:1-8:{'route' if family == 'stacking' else 'trail'}-nested"
        held = f"{family}:5-8"
        rec = meta.get("simplification") or {}
        info = {
            "run": run.name,
            "family": family,
            "method": meta["method"],
            "seed": seed,
            "reading": meta.get("reading", "soft"),
            "size_before": rec.get("size_before"),
            "size_after": rec.get("size_after"),
            "crisp_disagreement": rec.get("crisp_disagreement"),
            "results": {},
        }
        for mode in MODES:
            got = evaluate(binary, run, nested, 10, 0, mode)
            if family != "hanoi":
                got += evaluate(binary, run, held, 100, held_out_base(seed), mode)
            info["results"][mode] = got
            for v in got:
                # The run's name holds its family, method and seed.
                rows.append(
                    {
                        "run": run.name,
                        "mode": mode,
                        "variant": v["variant"],
                        "episodes": v["episodes"],
                        "mean_steps": v["mean_steps"],
                        "success": v["success_rate"],
                        "optimal": v["optimal_steps"],
                    }
                )
        runs.append(info)
        print(run.name, file=sys.stderr)
    with open(HERE / "printed.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)
    write_readme(runs, repro)


def summary(results: list[dict]) -> tuple[str, str]:
    nested = [int(v["variant"].split(":")[1]) for v in results if v["episodes"] == 10 and optimal(v)]
    held = [v for v in results if v["episodes"] == 100]
    worst = min((v["success_rate"] for v in held), default=None)
    return ranges(sorted(nested)), "–" if worst is None else f"{worst:.2f}"


def write_readme(runs: list[dict], repro: Path) -> None:
    lines = [
        "# results/study/printed: the programs as printed",
        "",
        f"Made by `python3 results/study/printed/run.py target/release/metaprl {repro.relative_to(ROOT) if repro.is_relative_to(ROOT) else repro}`",
        "(`printed.csv`: every run, reading and variant). For each meta-learned program: its size",
        "before and after the simplification that ends training (weighted terms), the reading it",
        "plays, whether the printed text read back plays the same episodes (as-printed = eval, on",
        "every variant below), whether the crisp reading does, and its generalisation as trained",
        "and as simplified: the nested variants played optimally (10 episodes each) and the worst",
        "unseen variant's success on 100 held-out layouts (5–8; Hanoi has none).",
        f"Terms of the hand-built references: {REFERENCE_TERMS} (twice that is the size asked for).",
        "",
        "| run | terms before → after | reading | as-printed = eval | crisp = eval | nested, trained → simplified | held-out worst, trained → simplified |",
        "|---|---|---|---|---|---|---|",
    ]
    same = lambda a, b: all(x == y for x, y in zip(a, b)) and len(a) == len(b)  # noqa: E731
    for r in runs:
        res = r["results"]
        nt, ht = summary(res["trained"])
        ns, hs = summary(res["simplified"])
        lines.append(
            f"| {r['run']} | {r['size_before']} → {r['size_after']} | {r['reading']} | "
            f"{'yes' if same(res['as-printed'], res['simplified']) else '**no**'} | "
            f"{'yes' if same(res['crisp'], res['simplified']) else 'no'} | {nt} → {ns} | {ht} → {hs} |"
        )
    lines += ["", "Per family and method:", "", "| family | method | within 2× the reference | crisp = eval | as-printed = eval |", "|---|---|---|---|---|"]
    for family in ["hanoi", "stacking", "hiking"]:
        for method in ["reptile-prl", "reptile-prl-gru"]:
            rs = [r for r in runs if r["family"] == family and r["method"] == method]
            if not rs:
                continue
            small = sum(1 for r in rs if r["size_after"] is not None and r["size_after"] <= 2 * REFERENCE_TERMS[family])
            crisp = sum(1 for r in rs if same(r["results"]["crisp"], r["results"]["simplified"]))
            printed = sum(1 for r in rs if same(r["results"]["as-printed"], r["results"]["simplified"]))
            lines.append(f"| {family} | {method} | {small} of {len(rs)} | {crisp} of {len(rs)} | {printed} of {len(rs)} |")
    (HERE / "README.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
