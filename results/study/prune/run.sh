#!/bin/bash
# The pruning study (see README.md): ReptilePRL and the GRU method with the extracted program
# pruned during training (reptile.prune_terms, gradual magnitude pruning), against the presets,
# on screening seeds (Stacking 100-109, Hiking 105-114).
#   bash results/study/prune/run.sh [metaprl binary]   (default: target/release/metaprl)
# About 2 h on 2 cores; at the presets of the commit that added it. Hiking's runs at the presets
# are those of ../simplify-refit/ (screen-hiking-1{05,10}-margin.csv, margin 0.25), not rerun.
. "$(dirname "$0")/../../../scripts/study_prelude.sh"
common=(--profile paper --jobs 2)
st=("${common[@]}" --envs stacking --seeds 10 --first-seed 100)
"$bin" reproduce "${st[@]}" --methods reptile-prl,reptile-prl-gru --out "$tmp/stacking-presets"
"$bin" reproduce "${st[@]}" --methods reptile-prl,reptile-prl-gru --set reptile.prune_terms=40 --out "$tmp/stacking-40"
"$bin" reproduce "${st[@]}" --methods reptile-prl --set reptile-prl.reptile.prune_terms=60,80 --out "$tmp/stacking-prl"
"$bin" reproduce "${st[@]}" --methods reptile-prl-gru --set reptile-prl-gru.reptile.prune_terms=50 --out "$tmp/stacking-gru"
# The pruning later (from half to three quarters of the meta-iterations after the search), seeds 100-104.
"$bin" reproduce "${common[@]}" --envs stacking --seeds 5 --first-seed 100 --methods reptile-prl,reptile-prl-gru \
    --set reptile-prl.reptile.prune_terms=80 --set reptile-prl-gru.reptile.prune_terms=40 \
    --set reptile.prune_from=0.5 --set reptile.prune_until=0.75 --out "$tmp/stacking-late"
"$bin" reproduce "${common[@]}" --envs hiking --seeds 10 --first-seed 105 --methods reptile-prl,reptile-prl-gru \
    --set reptile.prune_terms=30 --out "$tmp/hiking-30"
python3 "$here/summary.py" collect \
    "presets=$tmp/stacking-presets/eval.csv" \
    "prune_terms 40=$tmp/stacking-40/eval.csv" \
    "prune_terms {}=$tmp/stacking-prl/eval.csv" \
    "prune_terms {}=$tmp/stacking-gru/eval.csv" \
    "prune_terms 80 (ReptilePRL) or 40 (GRU), from 0.5 to 0.75=$tmp/stacking-late/eval.csv" \
    "prune_terms 30=$tmp/hiking-30/eval.csv" > "$here/runs.csv"
# The README's table, after its marker line.
{
    sed '/^<!-- table:/q' "$here/README.md"
    python3 "$here/summary.py" table "$here/runs.csv" "$here"/../simplify-refit/screen-hiking-1{05,10}-margin.csv
} > "$tmp/README.md"
mv "$tmp/README.md" "$here/README.md"
