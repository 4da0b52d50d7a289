#!/bin/bash
# The crisp-first study (see README.md): the simplification's crisp try from the weights as
# trained (program.simplify_crisp_first), on the Stacking screening programs of ReptilePRL and
# the GRU method (seeds 100-109, trained at the presets of the commit before it), simplified
# again from their weights as trained.
#   bash results/study/crisp-first/run.sh [metaprl binary]   (default: target/release/metaprl)
# About 35 min on 2 cores (the training 15, the screen 20).
. "$(dirname "$0")/../../../scripts/study_prelude.sh"
# The presets before this study (the GRU method's Stacking simplification then had no crisp try).
"$bin" reproduce --profile paper --envs stacking --methods reptile-prl,reptile-prl-gru --seeds 10 --first-seed 100 \
    --jobs 2 --set program.simplify_crisp=false --set program.simplify_crisp_first=false \
    --set program.simplify_crisp_margin=0 --out "$tmp/presets"
python3 "$root/results/study/simplify-refit/screen.py" "$bin" "$tmp/presets/runs" "$here/screen-stacking.csv" \
    0.5:0.1 0.5:0.1:crisp 0.5:0.1:crisp:first:m0.01 0.5:0.1:crisp:first:m1
# The README's tables, after its marker line.
{
    sed '/^<!-- tables:/q' "$here/README.md"
    python3 "$root/results/study/simplify-refit/summary.py" "$here/screen-stacking.csv"
} > "$tmp/README.md"
mv "$tmp/README.md" "$here/README.md"
