#!/bin/bash
# The pruning study (see README.md): ReptilePRL and the GRU method with the extracted program
# pruned during training (reptile.prune_terms, gradual magnitude pruning), against the presets,
# on screening seeds (Stacking 100-109, Hiking 105-114).
#   bash results/study/prune/run.sh [metaprl binary]   (default: target/release/metaprl)
# About 1.5 h on 2 cores; at the presets of the commit that added it.
. "$(dirname "$0")/../../../scripts/study_prelude.sh"
both=(--methods reptile-prl,reptile-prl-gru --jobs 2 --profile paper)
st=("${both[@]}" --envs stacking --seeds 10 --first-seed 100)
hk=("${both[@]}" --envs hiking --seeds 10 --first-seed 105)
"$bin" reproduce "${st[@]}" --out "$tmp/stacking-presets"
"$bin" reproduce "${st[@]}" --set reptile.prune_terms=40 --out "$tmp/stacking-40"
"$bin" reproduce "${st[@]/reptile-prl,reptile-prl-gru/reptile-prl}" --set reptile-prl.reptile.prune_terms=60,80 \
    --out "$tmp/stacking-prl-60-80"
"$bin" reproduce "${st[@]/reptile-prl,reptile-prl-gru/reptile-prl-gru}" --set reptile-prl-gru.reptile.prune_terms=50 \
    --out "$tmp/stacking-gru-50"
"$bin" reproduce "${st[@]}" --set reptile-prl.reptile.prune_terms=120 --set reptile-prl-gru.reptile.prune_terms=70 \
    --out "$tmp/stacking-120-70"
"$bin" reproduce "${hk[@]}" --out "$tmp/hiking-presets"
"$bin" reproduce "${hk[@]}" --set reptile.prune_terms=30 --out "$tmp/hiking-30"
python3 "$here/summary.py" collect \
    "presets=$tmp/stacking-presets/eval.csv" \
    "prune_terms 40=$tmp/stacking-40/eval.csv" \
    "prune_terms {}=$tmp/stacking-prl-60-80/eval.csv" \
    "prune_terms 50=$tmp/stacking-gru-50/eval.csv" \
    "prune_terms 120 / 70=$tmp/stacking-120-70/eval.csv" \
    "presets=$tmp/hiking-presets/eval.csv" \
    "prune_terms 30=$tmp/hiking-30/eval.csv" > "$here/runs.csv"
# The README's table, after its marker line.
{
    sed '/^<!-- table:/q' "$here/README.md"
    python3 "$here/summary.py" table "$here/runs.csv"
} > "$tmp/README.md"
mv "$tmp/README.md" "$here/README.md"
