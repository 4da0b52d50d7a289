#!/usr/bin/env bash
# Single PRL runs with GRU conditions on Stacking-2 (route layout), the GRU method's inner PPO
# settings, SPEC's 16 chunks of 31-32 steps against one-step chunks; then the windows of
# single-runs.txt (success rate and mean length of the rollouts' finished episodes, entropy, per 40k steps).
# Usage: bash single-runs.sh OUTDIR   (20 runs of 200k steps; 5-10 s each on an idle core)
set -euo pipefail
OUT=${1:?output directory}; mkdir -p "$OUT"
M=${METAPRL:-metaprl}
G="--method prl --steps 200000 --lr-decay false --uniform-depth-prior true --actor-lr 2e-3 --critic-lr 4e-4 --scale-rewards true --cells gru --buffer-size 500 --env stacking:2"
for s in 100 101 102 103 104; do
  $M train $G --seed $s --chunks 16 --chunks-per-minibatch 2 --out "$OUT/L31-s$s" > /dev/null
  $M train $G --seed $s --chunks 500 --chunks-per-minibatch 63 --out "$OUT/L1-s$s" > /dev/null
done
# The second failure mode (single-runs.txt, last block): the mixture stacking:1-4 under the
# preset's one-step chunks, condition initialisation normal (the default) against zero.
for s in 100 101 102 103 104; do
  $M train ${G/stacking:2/stacking:1-4} --seed $s --out "$OUT/mix-normal-s$s" > /dev/null
  $M train ${G/stacking:2/stacking:1-4} --seed $s --cond-init zero --out "$OUT/mix-zero-s$s" > /dev/null
done
for r in "$OUT"/L* "$OUT"/mix-*; do
  echo -n "$(basename "$r") "
  awk -F, 'NR>1 {n++; s+=$6; l+=$5; e+=$9} NR>1 && n==80 {printf "%dk: %.2f %.0f %.2f | ", $2/1000, s/n, l/n, e/n; n=0;s=0;l=0;e=0} END{print ""}' "$r/metrics.csv"
done
