#!/bin/bash
# Simplify the 25 screening programs at each margin and measure them (see README.md).
#   bash results/study/simplify-margin/run.sh [metaprl binary]   (default: target/release/metaprl)
. "$(dirname "$0")/../../../scripts/study_prelude.sh"
bash "$here/screening-runs.sh" "$tmp/repro/runs"
cp "$root/results/study/printed/run.py" "$tmp/run.py"
for m in 0 0.1 0.25 0.4 0.5; do
  for d in "$tmp"/repro/runs/*; do "$bin" simplify "$d" --margin "$m" > /dev/null; done
  python3 "$tmp/run.py" "$bin" "$tmp/repro" 2> /dev/null
  mkdir -p "$here/margin-$m"
  mv "$tmp/printed.csv" "$tmp/README.md" "$here/margin-$m/"
done
python3 "$here/summary.py"
