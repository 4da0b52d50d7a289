#!/usr/bin/env python3
"""After a reproduction re-evaluated runs it did not train again (their checkpoints reused,
`train_seconds` 0 in the new eval.json), put back the training time each run's previous
evaluation recorded, from git (`REV:DIR/runs/ID/eval.json`), so report.md's timing table keeps
what the training took. Then `metaprl reproduce ... --collect` rebuilds report.md.

    python3 scripts/keep_train_seconds.py REV DIR     # e.g. HEAD results/paper
"""

import json
import subprocess
import sys
from pathlib import Path


def main() -> None:
    rev, out = sys.argv[1], Path(sys.argv[2])
    kept = 0
    for path in sorted(out.glob("runs/*/eval.json")):
        new = json.loads(path.read_text())
        if new["train_seconds"] != 0.0 or new["method"] == "ppo-scratch":
            continue
        old = subprocess.run(["git", "show", f"{rev}:{path}"], capture_output=True, text=True)
        if old.returncode != 0:
            continue
        prev = json.loads(old.stdout)
        if prev["train_steps"] == new["train_steps"]:
            new["train_seconds"] = prev["train_seconds"]
            path.write_text(json.dumps(new, indent=2, ensure_ascii=False))
            kept += 1
    print(f"{kept} runs keep their training time from {rev}")


main()
