#!/bin/bash
# The 25 screening programs of results/study/clip/ (checkpoints from the commit before the lean
# results/, a7bd3d7^), recovered from git into DEST/ (one run directory each).
#   bash results/study/simplify-margin/screening-runs.sh DEST
set -euo pipefail
root=$(cd "$(dirname "$0")/../../.." && pwd)
dest=$1
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
git -C "$root" archive a7bd3d7^ results/study/clip/hanoi-hiking/runs results/study/clip/gru-stacking-110-114/runs | tar -x -C "$tmp"
mkdir -p "$dest"
mv "$tmp"/results/study/clip/*/runs/* "$dest/"
