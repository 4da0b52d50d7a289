#!/bin/bash
# The margin-cap study (see README.md): the simplification with the margin each checked state
# keeps capped (program.simplify_margin_cap), on the Stacking screening programs of ReptilePRL
# and the GRU method (seeds 100-109, trained at the presets), simplified again from their
# weights as trained.
#   bash results/study/margin-cap/run.sh [metaprl binary]   (default: target/release/metaprl)
# About 25 min on 2 cores (the training 15, the screen 8).
. "$(dirname "$0")/../../../scripts/study_prelude.sh"
"$bin" reproduce --profile paper --envs stacking --methods reptile-prl,reptile-prl-gru --seeds 10 --first-seed 100 \
    --jobs 2 --out "$tmp/presets"
python3 "$root/results/study/simplify-refit/screen.py" "$bin" "$tmp/presets/runs" "$here/screen-stacking.csv" \
    0.5:0.1 0.5:0.1:c1 0.5:0.1:c2 0.5:0.1:c4
# The README's tables, after its marker line.
{
    sed '/^<!-- tables:/q' "$here/README.md"
    python3 "$root/results/study/simplify-refit/summary.py" "$here/screen-stacking.csv"
} > "$tmp/README.md"
mv "$tmp/README.md" "$here/README.md"
