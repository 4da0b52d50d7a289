#!/usr/bin/env bash
# Single-task PRL on stacking:2 (the `train --method prl` defaults, README): settings x seeds 100-104.
B=/work/runs/metaprl-bin; O=/work/runs/prl-st2
for steps in 200000 500000; do for lr in 2e-3; do for up in false; do for li in normal; do for s in 100 101 102 103 104; do
  d=$O/st$steps-lr$lr-up$up-li$li-s$s
  [ -f $d/policy.json ] || $B train --method prl --env stacking:2 --steps $steps --actor-lr $lr --uniform-depth-prior $up --leaf-init $li --seed $s --out $d > $d.log 2>&1
  r=$($B eval $d --json --episodes 50 | python3 -c "import json,sys; v=json.load(sys.stdin)[0]; print(v['mean_steps'], v['optimal_steps'], v['success_rate'])")
  depth=$(grep -o "program of depth [0-9]*" <($B program $d) | head -1)
  echo "st$steps lr$lr up$up li$li s$s $r $depth" >> $O/results.txt
done; done; done; done; done
