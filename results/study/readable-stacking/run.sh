#!/bin/bash
# The readable-Stacking study (see README.md): ReptilePRL and the GRU method on Stacking with
# conditions on the gripper's position, screening seeds 100-109: the sparsity penalty during
# training (ppo.l1) and the refit during the simplification after it (simplify_refit_l1).
#   bash results/study/readable-stacking/run.sh [metaprl binary]   (default: target/release/metaprl)
# About 1.5 h on 2 cores. At the presets of the commit that added it; the rows before it pin
# the settings they ran at.
. "$(dirname "$0")/../../../scripts/study_prelude.sh"
common=(--profile paper --envs stacking --jobs 2)
# 1. The gripper conditions at the penalties preset before (ReptilePRL 1e-4, the GRU method 3e-4),
#    simplified without the refit (the simplification before this study).
"$bin" reproduce "${common[@]}" --methods reptile-prl,reptile-prl-gru --seeds 10 --first-seed 100 \
    --set program.simplify_refit_l1=0 --set reptile-prl-gru.ppo.l1=3e-4 --out "$tmp/gripper"
# 2. Heavier penalties, seeds 100-104.
"$bin" reproduce "${common[@]}" --methods reptile-prl --seeds 5 --first-seed 100 \
    --set program.simplify_refit_l1=0 --set reptile-prl.ppo.l1=3e-4,1e-3 --out "$tmp/l1-prl"
"$bin" reproduce "${common[@]}" --methods reptile-prl-gru --seeds 5 --first-seed 100 \
    --set program.simplify_refit_l1=0 --set reptile-prl-gru.ppo.l1=1e-3,3e-3,1e-2 --out "$tmp/l1-gru"
# 3. The GRU method at 1e-3 with the refit at 0.1 (the preset this study chose), seeds 105-109.
"$bin" reproduce "${common[@]}" --methods reptile-prl-gru --seeds 5 --first-seed 105 \
    --set reptile-prl-gru.ppo.l1=1e-3 --out "$tmp/gru-105"
# 4. The refit tried on the checkpoints of 1 and of the GRU method at 1e-3 of 2 (no retraining).
mkdir -p "$tmp/prl" "$tmp/gru3e4" "$tmp/gru1e3"
ln -s "$tmp"/gripper/runs/stacking1to4-reptile-prl-s* "$tmp/prl/"
ln -s "$tmp"/gripper/runs/stacking1to4-reptile-prl-gru-s* "$tmp/gru3e4/"
for run in "$tmp"/l1-gru/runs/*; do
    grep -q '^l1 = 0.001$' "$run/config.toml" && ln -s "$run" "$tmp/gru1e3/"
done
screen=$root/results/study/simplify-refit/screen.py
python3 "$screen" "$bin" "$tmp/prl" "$here/refit-prl.csv" 0.5:0 0.5:0.03 0.5:0.1 0.5:0.3
python3 "$screen" "$bin" "$tmp/gru3e4" "$here/refit-gru-l1-3e-4.csv" 0.5:0 0.5:0.03 0.5:0.1
python3 "$screen" "$bin" "$tmp/gru1e3" "$here/refit-gru-l1-1e-3.csv" 0.5:0.03 0.5:0.1
# 5. Less of the margin kept, at the refit's preset, on the checkpoints of 1 (added after).
mkdir -p "$tmp/both"
ln -s "$tmp"/gripper/runs/stacking1to4-reptile-prl* "$tmp/both/"
python3 "$screen" "$bin" "$tmp/both" "$here/refit-margin.csv" 0.25:0.1 0.4:0.1
python3 "$here/summary.py" collect \
    "gripper conditions, ppo.l1 preset before, refit 0=$tmp/gripper/eval.csv" \
    "gripper conditions, ppo.l1={}, refit 0=$tmp/l1-prl/eval.csv" \
    "gripper conditions, ppo.l1={}, refit 0=$tmp/l1-gru/eval.csv" \
    "gripper conditions, ppo.l1=1e-3, refit 0.1=$tmp/gru-105/eval.csv" > "$here/runs.csv"
# The README's tables, after its marker line.
{
    sed '/^<!-- tables:/q' "$here/README.md"
    python3 "$here/summary.py" table "$here/runs.csv" "$here"/refit-*.csv
} > "$tmp/README.md"
mv "$tmp/README.md" "$here/README.md"
