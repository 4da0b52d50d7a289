#!/bin/bash
# RecurrentPPO on Stacking, one seed (100), short runs: which change makes it learn its training
# variants at all? Each probe trains `--steps` steps and reports the success rate over its last 20
# updates (metrics.csv). Writes probes.csv beside this script.
#   bash results/study/neural-baselines/probes.sh [metaprl binary]
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
bin=${1:-$here/../../../target/release/metaprl}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
probe() {
  local name=$1 env=$2 steps=$3; shift 3
  "$bin" train --method "$1" --env "$env" --seed 100 --steps "$steps" "${@:2}" --out "$tmp/$name" > "$tmp/$name.log" 2>&1
  python3 - "$name" "$1" "$env" "$steps" "${*:2}" "$tmp/$name/metrics.csv" >> "$here/probes.csv" <<'PY'
import csv, sys
name, method, env, steps, sets, path = sys.argv[1:]
rows = list(csv.DictReader(open(path)))
tail = rows[-20:]
print(f'{name},{method},{env},{steps},"{sets}",{sum(float(r["success_rate"]) for r in tail) / len(tail):.2f},{float(rows[-1]["entropy"]):.2f}')
PY
}
echo "probe,method,env,steps,settings,success_last_20_updates,entropy_last" > "$here/probes.csv"
probe mlp-mix stacking:1 500000 ppo-mix
probe default stacking:1 500000 recurrent-ppo
probe one-step stacking:1 500000 recurrent-ppo --set ppo.chunks=2048 --set ppo.chunks_per_minibatch=64
probe gru64 stacking:1 500000 recurrent-ppo --set ppo.gru_hidden=64
probe default-1to4 stacking:1-4 1000000 recurrent-ppo
probe lr1e-4-1to4 stacking:1-4 1000000 recurrent-ppo --set ppo.actor_lr=1e-4 --set ppo.critic_lr=1e-4
probe lr1e-3-1to4 stacking:1-4 1000000 recurrent-ppo --set ppo.actor_lr=1e-3 --set ppo.critic_lr=1e-3
probe ent0.05-1to4 stacking:1-4 1000000 recurrent-ppo --set ppo.ent_coef=0.05
probe scale-rewards-1to4 stacking:1-4 1000000 recurrent-ppo --set ppo.scale_rewards=true
probe one-step-1to4 stacking:1-4 1000000 recurrent-ppo --set ppo.chunks=2048 --set ppo.chunks_per_minibatch=64
cat "$here/probes.csv"
