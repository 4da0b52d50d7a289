#!/bin/bash
# The refit screen (see README.md): 30 screening programs simplified at each setting, measured.
#   bash results/study/simplify-refit/run.sh [metaprl binary]   (default: target/release/metaprl)
. "$(dirname "$0")/../../../scripts/study_prelude.sh"
# The 25 programs of results/study/simplify-margin/ (results/study/clip/'s checkpoints) ...
bash "$here/../simplify-margin/screening-runs.sh" "$tmp/runs"
# ... and ReptilePRL on Stacking, seeds 100-104, at its preset (which the refit does not change).
"$bin" reproduce --profile paper --envs stacking --methods reptile-prl --first-seed 100 --seeds 5 --out "$tmp/prl" --jobs 2
mv "$tmp"/prl/runs/* "$tmp/runs/"
python3 "$here/screen.py" "$bin" "$tmp/runs" "$here/screen.csv" 0.5:0 0.5:0.01 0.5:0.03 0.5:0.1 0.5:0.3 0.25:0.1 0:0.03 0.5:0.03:crisp
# More screening seeds for Hiking, where the crisp reading is tried most: 105-109, at the presets.
"$bin" reproduce --profile paper --envs hiking --methods reptile-prl,reptile-prl-gru --first-seed 105 --seeds 5 --out "$tmp/hiking" --jobs 2
python3 "$here/screen.py" "$bin" "$tmp/hiking/runs" "$here/screen-hiking-105.csv" 0.5:0 0.5:0.03 0.5:0.03:crisp
# Checking perturbed episodes too (--explore), on the 10 Stacking programs, where the refit loses.
mkdir -p "$tmp/stacking" "$tmp/hanoi-hiking"
ln -s "$tmp"/runs/stacking* "$tmp/stacking/"
python3 "$here/screen.py" "$bin" "$tmp/stacking" "$here/screen-explore-stacking.csv" 0.5:0.03:e0.1 0.5:0.03:e0.3 0.25:0.1:e0.2 0:0.03:e0.2 0.5:0.3:e0.2
# The crisp try's condition margin (--crisp-margin), on the 30 Hanoi and Hiking programs ...
ln -s "$tmp"/runs/hanoi* "$tmp"/runs/hiking* "$tmp"/hiking/runs/* "$tmp/hanoi-hiking/"
python3 "$here/screen.py" "$bin" "$tmp/hanoi-hiking" "$here/screen-crisp-margin.csv" 0.5:0.03:crisp:m1 0.5:0.03:crisp:m2
# ... and on 20 more Hiking programs, seeds 110-119, trained at the presets.
"$bin" reproduce --profile paper --envs hiking --methods reptile-prl,reptile-prl-gru --first-seed 110 --seeds 10 --out "$tmp/hiking110" --jobs 2
python3 "$here/screen.py" "$bin" "$tmp/hiking110/runs" "$here/screen-hiking-110.csv" 0.5:0 0.5:0.03 0.5:0.03:crisp 0.5:0.03:crisp:m1
# Keeping three quarters of the margin, on all 60 programs.
mkdir -p "$tmp/all"
ln -s "$tmp"/runs/* "$tmp"/hiking/runs/* "$tmp"/hiking110/runs/*reptile-prl* "$tmp/all/"
python3 "$here/screen.py" "$bin" "$tmp/all" "$here/screen-keep-0.75.csv" 0.75:0.03:crisp
# Keeping a quarter of the margin on Hiking (added after the readable-Stacking study), on the 30
# Hiking programs of seeds 105-119.
python3 "$here/screen.py" "$bin" "$tmp/hiking/runs" "$here/screen-hiking-105-margin.csv" 0.25:0.03:crisp
python3 "$here/screen.py" "$bin" "$tmp/hiking110/runs" "$here/screen-hiking-110-margin.csv" 0.25:0.03:crisp 0.4:0.03:crisp
# The README's tables, after its marker line.
csvs=("$here/screen.csv" "$here/screen-hiking-105.csv" "$here/screen-explore-stacking.csv" "$here/screen-crisp-margin.csv" "$here/screen-hiking-110.csv" "$here/screen-keep-0.75.csv" "$here/screen-hiking-105-margin.csv" "$here/screen-hiking-110-margin.csv")
{ sed '/^<!-- tables:/q' "$here/README.md"; python3 "$here/summary.py" "${csvs[@]}"; } > "$tmp/README.md"
mv "$tmp/README.md" "$here/README.md"
