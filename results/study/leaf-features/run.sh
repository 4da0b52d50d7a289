#!/bin/bash
# The leaf-features study (see README.md): ReptilePRL and the GRU method on Stacking with their
# leaves restricted to the table's cells and the gripper (program.leaf_features, not in the
# paper), against the presets, screening seeds 100-109.
#   bash results/study/leaf-features/run.sh [metaprl binary]   (default: target/release/metaprl)
# About 45 min on 2 cores.
. "$(dirname "$0")/../../../scripts/study_prelude.sh"
common=(--profile paper --envs stacking --methods reptile-prl,reptile-prl-gru --seeds 10 --first-seed 100 --jobs 2)
"$bin" reproduce "${common[@]}" --out "$tmp/presets"
"$bin" reproduce "${common[@]}" \
    --set 'program.leaf_features=["cell_*","gripper_row","gripper_col"],["cell_*","gripper_row"]' --out "$tmp/leaf"
python3 "$root/results/study/prune/summary.py" collect "presets=$tmp/presets/eval.csv" \
    "leaf_features {}=$tmp/leaf/eval.csv" > "$here/runs.csv"
# The README's table, after its marker line.
{
    sed '/^<!-- table:/q' "$here/README.md"
    python3 "$root/results/study/prune/summary.py" table "$here/runs.csv"
} > "$tmp/README.md"
mv "$tmp/README.md" "$here/README.md"
