#!/bin/bash
# Writes README.md beside this script from screening/eval.csv, reported/eval.csv (each made by the
# command in its own README) and results/paper/eval.csv (the standard leaves, the same seeds 0–4).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$here/../../..
seeds="python3 $root/scripts/study_seeds.py"
progs="ReptilePRL,ReptilePRL-GRU (ours)"
{
cat <<'MD'
# results/study/move-shared-reptile: the paper's methods with move-shared leaves on Hanoi

Does Reptile + PPO find Hanoi's general rule once the leaves have the move-shared structure
(`program.leaf=shared`, docs/program-search.md), with or without a sparsity pressure
(`ppo.l1`, the penalty l1·Σ|w| of `results/study/l1/`)? ReptilePRL and the GRU method at their
presets otherwise, the paper's budget, trained on Hanoi 1–4, evaluated zero-shot and few-shot on
1–10 (10 episodes each). Screening seeds 100–104 (`screening/`, both penalties), then the
reported seeds 0–4 with the penalty (`reported/`); the commands are in each directory's
README. Optimal: success 1 in at most the optimum's steps; solved: success ≥ 0.9; terms: the
printed (simplified) program's weighted terms (the Hanoi reference: 37).

No. With move-shared leaves no run plays a variant past 3 discs optimally (with standard
leaves, `defaults` below, 3 of 10 runs reach 4 discs; none any further); the program search
finds the rule from the same data (`results/study/program-search/`). With the penalty the
printed programs are smaller (46–77 terms on seeds 0–4, against 77–132 with standard leaves
and no penalty) but are not the 2-term rule. What the gradient fits is one of the many leaves
that separate the moves of n ≤ 4 (before the program search was built, 40 runs of dense
gradient descent on move-shared leaves alone, the phase given by an oracle, all stopped at
n = 4–5; those runs are not kept here), and Reptile + PPO, which must learn the phase too,
does no better.

## Screening seeds 100–104

MD
$seeds "$here/screening/eval.csv"
cat <<'MD'

## Reported seeds 0–4, with the penalty, against results/paper (`defaults`: standard leaves, no penalty)

MD
$seeds "$here/reported/eval.csv" "$root/results/paper/eval.csv" --env hanoi --methods "$progs"
} > "$here/README.md"
echo "$here/README.md"
