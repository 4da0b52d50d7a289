#!/usr/bin/env python3
"""Fill the README's generated blocks from the commands that make them, so no number in it is
typed by hand (tests/readme.rs checks the blocks against the same commands):

    python3 scripts/update_readme.py [path/to/metaprl]   # default: target/release/metaprl

- `<!-- goals: ... -->`: `metaprl goals results/paper`;
- `<!-- program: RUN -->`: `metaprl program results/paper/runs/RUN` (in README.md and
  docs/programs.md);
- `<!-- program: reference FAMILY -->`: the printed `metaprl reference FAMILY`;
- `<!-- readable -->`: how many meta-learned programs of results/paper/programs/ print within
  twice their family's reference terms and how many read crisp (their `metaprl program` headers);
- `<!-- main-job-time -->`: the wall time results/quick/report.md records;
- `<!-- paper-time -->`: the training and evaluation seconds results/paper's runs record, over
  2 jobs (what the profile takes from scratch on 2 cores).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def run(binary: str, *args: str) -> str:
    return subprocess.run([binary, *args], check=True, capture_output=True, text=True, cwd=ROOT).stdout


def program(binary: str, what: str) -> str:
    if what.startswith("reference "):
        family = what.split()[1]
        with tempfile.TemporaryDirectory() as tmp:
            out = str(Path(tmp) / "ref")
            run(binary, "reference", family, "--out", out)
            return run(binary, "program", out)
    return run(binary, "program", f"results/paper/runs/{what}")


def programs(binary: str, text: str) -> str:
    """Every `<!-- program: … -->` block of `text` filled."""
    return re.sub(
        r"(<!-- program: (.*?) -->\n).*?(<!-- end of program -->)",
        lambda m: m.group(1) + "```text\n" + program(binary, m.group(2)) + "```\n" + m.group(3),
        text,
        flags=re.S,
    )


def header(text: str) -> tuple[int, bool]:
    """A printed program's size and whether it reads crisp, from its header line."""
    m = re.search(r"^program of depth \d+: .*, (crisp|soft) reading, (\d+) terms$", text, re.M)
    if not m:
        raise SystemExit(f"no program header in: {text[:200]}")
    return int(m.group(2)), m.group(1) == "crisp"


def readable(binary: str) -> str:
    """The meta-learned programs' sizes against twice the references', per family."""
    families = ["hanoi", "hiking", "stacking"]
    within, others, crisp = [], [], []
    for family in families:
        limit = 2 * header(program(binary, f"reference {family}"))[0]
        progs = [header(p.read_text()) for p in sorted((ROOT / "results/paper/programs").glob(f"{family}*-reptile-prl*.txt"))]
        big = sorted(size for size, _ in progs if size > limit)
        name = family.capitalize()
        within.append(f"every {name}" if not big else f"{len(progs) - len(big)} of {len(progs)} {name}")
        if big:
            others.append(f"{name} {big[0]}–{big[-1]}" if len(big) > 1 else f"{name} {big[0]}")
        if n := sum(c for _, c in progs):
            crisp.append(f"{n} {name}")
    join = lambda xs: ", ".join(xs[:-1]) + " and " + xs[-1] if len(xs) > 1 else "".join(xs)
    text = f"{join(within)} programs within twice the reference's terms"
    text += f" (the others: {', '.join(others)})" if others else ""
    return text + (f", {join(crisp)} programs crisp decision lists" if crisp else ", none a crisp decision list")


def wall(report: Path) -> float:
    m = re.search(r"wall time (\d+) s", report.read_text())
    if not m:
        raise SystemExit(f"{report}: no wall time")
    return float(m.group(1))


def main() -> None:
    binary = sys.argv[1] if len(sys.argv) > 1 else str(ROOT / "target/release/metaprl")
    readme = ROOT / "README.md"
    text = readme.read_text()
    goals = run(binary, "goals", "results/paper")
    text = re.sub(
        r"(<!-- goals: the output of `metaprl goals results/paper` -->\n).*?(<!-- end of goals -->)",
        lambda m: m.group(1) + goals + m.group(2),
        text,
        flags=re.S,
    )
    text = programs(binary, text)
    docs = ROOT / "docs/programs.md"
    docs.write_text(programs(binary, docs.read_text()))
    quick = wall(ROOT / "results/quick/report.md")
    paper = sum(
        d["train_seconds"] + d["adapt_seconds"]
        for d in (json.loads(p.read_text()) for p in (ROOT / "results/paper/runs").glob("*/eval.json"))
    ) / 2
    text = re.sub(r"(<!-- readable -->).*?(<!-- end -->)", lambda m: m.group(1) + readable(binary) + m.group(2), text, flags=re.S)
    text = re.sub(r"(<!-- main-job-time -->).*?(<!-- end -->)", rf"\g<1>{quick:.0f} s\g<2>", text)
    text = re.sub(r"(<!-- paper-time -->).*?(<!-- end -->)", rf"\g<1>{paper / 60:.0f} min\g<2>", text)
    readme.write_text(text)
    print(f"{readme}: goals, programs, sizes and times filled")


if __name__ == "__main__":
    main()
