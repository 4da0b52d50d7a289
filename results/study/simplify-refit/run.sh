#!/bin/bash
# The refit screen (see README.md): 30 screening programs simplified at each setting, measured.
#   bash results/study/simplify-refit/run.sh [metaprl binary]   (default: target/release/metaprl)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../../.." && pwd)
bin=${1:-$root/target/release/metaprl}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
# The 25 programs of results/study/simplify-margin/ (results/study/clip/'s checkpoints) ...
bash "$here/../simplify-margin/screening-runs.sh" "$tmp/runs"
# ... and ReptilePRL on Stacking, seeds 100-104, at its preset (which the refit does not change).
"$bin" reproduce --profile paper --envs stacking --methods reptile-prl --first-seed 100 --seeds 5 --out "$tmp/prl" --jobs 2
mv "$tmp"/prl/runs/* "$tmp/runs/"
python3 "$here/screen.py" "$bin" "$tmp/runs" "$here/screen.csv" 0.5:0 0.5:0.01 0.5:0.03 0.5:0.1 0.5:0.3 0.25:0.1 0:0.03 0.5:0.03:crisp
# More screening seeds for Hiking, where the crisp reading is tried most: 105-109, at the presets.
"$bin" reproduce --profile paper --envs hiking --methods reptile-prl,reptile-prl-gru --first-seed 105 --seeds 5 --out "$tmp/hiking" --jobs 2
python3 "$here/screen.py" "$bin" "$tmp/hiking/runs" "$here/screen-hiking-105.csv" 0.5:0 0.5:0.03 0.5:0.03:crisp
# The README's tables, after its marker line.
{ sed '/^<!-- tables:/q' "$here/README.md"; python3 "$here/summary.py" "$here/screen.csv" "$here/screen-hiking-105.csv"; } > "$tmp/README.md"
mv "$tmp/README.md" "$here/README.md"
