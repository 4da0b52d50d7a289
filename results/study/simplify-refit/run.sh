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
git -C "$root" archive a7bd3d7^ results/study/clip/hanoi-hiking/runs results/study/clip/gru-stacking-110-114/runs | tar -x -C "$tmp"
mkdir -p "$tmp/runs"
mv "$tmp"/results/study/clip/*/runs/* "$tmp/runs/"
# ... and ReptilePRL on Stacking, seeds 100-104, at its preset (which the refit does not change).
"$bin" reproduce --profile paper --envs stacking --methods reptile-prl --first-seed 100 --seeds 5 --out "$tmp/prl" --jobs 2
mv "$tmp"/prl/runs/* "$tmp/runs/"
python3 "$here/screen.py" "$bin" "$tmp/runs" "$here/screen.csv" 0.5:0 0.5:0.01 0.5:0.03 0.5:0.1 0.5:0.3 0.25:0.1 0:0.03 0.5:0.03:crisp
python3 "$here/summary.py" "$here/screen.csv" > "$here/summary.md"
