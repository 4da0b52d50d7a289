#!/bin/bash
# Zero-shot on the nested layouts (Hanoi: goal any, 1-7), as trained (soft chain) and as printed
# (`eval --crisp`): the variants each program checkpoint plays optimally.
# Usage: scripts/crisp_table.sh RUN_DIR...   (METAPRL: the binary, default target/release/metaprl)
set -euo pipefail
B=${METAPRL:-target/release/metaprl}
for R in "$@"; do
  name=$(basename "$R")
  case $name in
    hanoi*) V=hanoi:1-7:any ;;
    stacking*) V=stacking:1-8:route-nested ;;
    hiking*) V=hiking:1-8:trail-nested ;;
    *) echo "$name: not a hanoi / stacking / hiking run" >&2; exit 2 ;;
  esac
  for mode in soft crisp; do
    flag=(); [ $mode = crisp ] && flag=(--crisp)
    json=$("$B" eval "$R" --env "$V" --json "${flag[@]}")
    echo "$json" | python3 -c "
import json, sys
d = json.load(sys.stdin)
opt = [r['variant'].split(':')[1] for r in d if r['success_rate'] == 1 and r['mean_steps'] <= r['optimal_steps'] + 1e-9]
print('$name', '$mode', ','.join(opt) or 'none')"
  done
done
