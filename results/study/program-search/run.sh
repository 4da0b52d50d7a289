#!/bin/bash
# The program search's Hanoi presets, one at a time against the preset (seeds 100–104, training
# variants 1–4, evaluated zero-shot on 1–12): writes results.csv and README.md beside this script.
#   bash results/study/program-search/run.sh [metaprl binary]   (default: target/release/metaprl)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
bin=${1:-$here/../../../target/release/metaprl}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
declare -A settings=(
  [preset]=""
  [linear-cells]="--cells linear"
  [standard-leaves]="--leaf standard"
  [every-feature]="--cond-features count_A,top_A,bottom_A,count_B,top_B,bottom_B,count_C,top_C,bottom_C"
)
echo "setting,seed,terms,optimal_variants,seconds" > "$here/results.csv"
for name in preset linear-cells standard-leaves every-feature; do
  for seed in 100 101 102 103 104; do
    out="$tmp/$name-$seed"
    start=$(date +%s.%N)
    # shellcheck disable=SC2086
    "$bin" synthesize --env hanoi:1-4 --seed "$seed" ${settings[$name]} --out "$out" > "$out.log" 2>&1 || true
    secs=$(echo "$(date +%s.%N) - $start" | bc)
    if [ -f "$out/policy.json" ]; then
      terms=$("$bin" program "$out" | sed -n 's/.*, \([0-9]*\) terms$/\1/p' | head -1)
      solved=$("$bin" eval "$out" --env hanoi:1-12 --json | python3 -c '
import json, sys
v = json.load(sys.stdin)
print(" ".join(str(x["variant"].split(":")[1]) for x in v if x["success_rate"] == 1 and x["mean_steps"] <= x["optimal_steps"]))')
    else
      terms=""; solved="(no program: $(tail -1 "$out.log"))"
    fi
    printf '%s,%s,%s,"%s",%.1f\n' "$name" "$seed" "$terms" "$solved" "$secs" >> "$here/results.csv"
  done
done
python3 - "$here" <<'PY'
import csv, sys
from pathlib import Path
here = Path(sys.argv[1])
rows = list(csv.DictReader(open(here / "results.csv")))
lines = ["# results/study/program-search: the search's Hanoi presets", "",
         "Made by `bash results/study/program-search/run.sh` (results.csv). `metaprl synthesize --env hanoi:1-4`",
         "with its presets (GRU cells, move-shared leaves, conditions on top_A, top_B, top_C) and with each",
         "preset undone, seeds 100–104; evaluated zero-shot on Hanoi 1–12 (goal `any`, 10 episodes each).", "",
         "| setting | seed | terms | variants played optimally | seconds |", "|---|---|---|---|---|"]
for r in rows:
    lines.append(f"| {r['setting']} | {r['seed']} | {r['terms']} | {r['optimal_variants']} | {r['seconds']} |")
(here / "README.md").write_text("\n".join(lines) + "\n")
PY
echo "$here/README.md"
