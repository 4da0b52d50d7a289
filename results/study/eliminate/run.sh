#!/bin/bash
# The backward-elimination study (see README.md): after the refit's rounds, each term left held
# at 0 and the others refitted (program.simplify_eliminate), with 100 or 300 checked episodes
# per training variant (program.simplify_episodes), on the Stacking screening programs of
# ReptilePRL and the GRU method (seeds 100-109), simplified again from their weights as
# trained, each method at its Stacking preset.
#   bash results/study/eliminate/run.sh [metaprl binary]   (default: target/release/metaprl)
# About 90 min on 2 cores (the training 15 min, the screens 75).
. "$(dirname "$0")/../../../scripts/study_prelude.sh"
screen="$root/results/study/simplify-refit/screen.py"
"$bin" reproduce --profile paper --envs stacking --methods reptile-prl,reptile-prl-gru --seeds 10 --first-seed 100 \
    --jobs 2 --out "$tmp/stacking"
# One folder per method, so that each is screened at its own preset.
mkdir "$tmp/gru" "$tmp/prl"
for d in "$tmp"/stacking/runs/*reptile-prl*; do
    case "$d" in *gru*) ln -s "$d" "$tmp/gru/";; *) ln -s "$d" "$tmp/prl/";; esac
done
python3 "$screen" "$bin" "$tmp/gru" "$here/screen-stacking-gru.csv" \
    0.5:0.1:crisp:first:m1 0.5:0.1:crisp:first:m1:elim 0.5:0.1:crisp:first:m1:elim:n300
python3 "$screen" "$bin" "$tmp/prl" "$here/screen-stacking-prl.csv" 0.5:0.1 0.5:0.1:elim 0.5:0.1:elim:n300
# The README's tables, after its marker line.
{
    sed '/^<!-- tables:/q' "$here/README.md"
    python3 "$root/results/study/simplify-refit/summary.py" "$here"/screen-*.csv
} > "$tmp/README.md"
mv "$tmp/README.md" "$here/README.md"
