#!/bin/bash
# Screening the neural baselines' settings (PPO-Mix1to4, RecurrentPPO) on seeds 100–104, at the
# paper's budget (`train --profile paper`): each trains on variants 1–4 and is evaluated zero-shot
# on the nested variants 1–8 (Hanoi 1–10; 10 episodes) and on 100 random layouts of each unseen
# variant 5–8 (screening evaluation seeds, base 900000). Appends to results.csv beside this script.
#   bash results/study/neural-baselines/run.sh METHOD FAMILY SETTING [--set k=v ...]
#   (SETTING names the row; the --set arguments are passed to `metaprl train`)
# METAPRL (default target/release/metaprl) and JOBS (default 2) from the environment.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
bin=${METAPRL:-$here/../../../target/release/metaprl}
jobs=${JOBS:-2}
method=$1 family=$2 setting=$3
shift 3
runs=${RUNS:-$(mktemp -d)}
csv="$here/results.csv"
[ -f "$csv" ] || echo "method,family,setting,seed,trained_1to4,nested_optimal,random_worst_success,random_mean_ratio,train_seconds" > "$csv"
case $family in
  hanoi) nested=hanoi:1-10; random="";;
  stacking) nested=stacking:1-8:route-nested; random=stacking:5-8;;
  hiking) nested=hiking:1-8:trail-nested; random=hiking:5-8;;
esac
one() {
  local seed=$1; shift
  local out="$runs/$method-$family-$setting-s$seed"
  local start secs
  start=$(date +%s.%N)
  "$bin" train --method "$method" --env "$family:1-4" --seed "$seed" --profile paper "$@" --out "$out" > "$out.log" 2>&1
  secs=$(printf '%.0f' "$(echo "$(date +%s.%N) - $start" | bc)")
  local n r="[]"
  n=$("$bin" eval "$out" --env "$nested" --json)
  [ -z "$random" ] || r=$("$bin" eval "$out" --env "$random" --episodes 100 --seed 900000 --json)
  python3 - "$method" "$family" "$setting" "$seed" "$secs" "$n" "$r" >> "$csv" <<'PY'
import json, sys
method, family, setting, seed, secs, nested, rnd = sys.argv[1:]
nested, rnd = json.loads(nested), json.loads(rnd)
size = lambda v: int(v["variant"].split(":")[1])
trained = all(v["success_rate"] >= 0.9 for v in nested if size(v) <= 4)
optimal = [size(v) for v in nested if v["success_rate"] == 1 and v["mean_steps"] <= v["optimal_steps"]]
worst = min((v["success_rate"] for v in rnd), default="")
ratio = max((v["mean_steps"] / v["optimal_steps"] for v in rnd if v["success_rate"] == 1), default="")
ratio = f"{ratio:.3f}" if ratio != "" else ""
print(f'{method},{family},{setting},{seed},{trained},"{" ".join(map(str, optimal))}",{worst},{ratio},{secs}')
PY
}
export -f one
pids=()
for seed in 100 101 102 103 104; do
  one "$seed" "$@" &
  pids+=($!)
  while [ "$(jobs -rp | wc -l)" -ge "$jobs" ]; do wait -n; done
done
wait
