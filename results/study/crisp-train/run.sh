#!/bin/bash
# The crisp-training study (see README.md): ReptilePRL and the GRU method on Stacking and Hiking,
# screening seeds 100-104, at the presets and trained crisp (straight-through conditions,
# hardening over half or all of the meta-iterations after the search).
#   bash results/study/crisp-train/run.sh [metaprl binary]   (default: target/release/metaprl)
. "$(dirname "$0")/../../../scripts/study_prelude.sh"
common=(--profile paper --methods reptile-prl,reptile-prl-gru --seeds 5 --first-seed 100 --jobs 2)
for family in stacking hiking; do
    "$bin" reproduce "${common[@]}" --envs "$family" --out "$tmp/$family-preset"
    "$bin" reproduce "${common[@]}" --envs "$family" --out "$tmp/$family-crisp" \
        --set program.conditions=crisp --set program.crisp_ramp=0.5,1
    for run in preset crisp; do
        mkdir -p "$here/$family-$run"
        # Without the few-shot rows, which the study does not read.
        awk -F, '$7 != "few-shot"' "$tmp/$family-$run/eval.csv" > "$here/$family-$run/eval.csv"
        cp "$tmp/$family-$run/plan.json" "$here/$family-$run/"
    done
done
python3 "$here/inner.py" "$tmp"/*/runs > "$here/inner.txt"
# The README's table, after its marker line.
{
    sed '/^<!-- table:/q' "$here/README.md"
    python3 "$here/summary.py" stacking:"$here/stacking-preset/eval.csv" stacking:"$here/stacking-crisp/eval.csv" \
        hiking:"$here/hiking-preset/eval.csv" hiking:"$here/hiking-crisp/eval.csv"
} > "$tmp/README.md"
mv "$tmp/README.md" "$here/README.md"
