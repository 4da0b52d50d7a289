"""Write README.md beside this script from results.csv (run.sh) and probes.csv (probes.sh)."""
import csv
import sys
from collections import defaultdict
from pathlib import Path

here = Path(__file__).resolve().parent
sys.path.insert(0, str(here.parents[2] / "scripts"))
from study_seeds import ranges  # noqa: E402
rows = list(csv.DictReader(open(here / "results.csv")))
probes = list(csv.DictReader(open(here / "probes.csv"))) if (here / "probes.csv").exists() else []
unseen = {"hanoi": set(range(5, 11)), "stacking": set(range(5, 9)), "hiking": set(range(5, 9))}


def goal(r):
    """Every nested variant optimal and, where there are random layouts, the worst unseen variant's
    success ≥ 0.9 at ≤ 1.05 × the optimum (the goals table's criterion, on screening seeds)."""
    nested = {int(x) for x in r["nested_optimal"].split()}
    top = 10 if r["family"] == "hanoi" else 8
    ok = nested >= set(range(1, top + 1))
    if r["random_worst_success"] != "":
        ok = ok and float(r["random_worst_success"]) >= 0.9 and r["random_mean_ratio"] != "" \
            and float(r["random_mean_ratio"]) <= 1.05
    return ok


def span(r):
    return ranges(int(x) for x in r["nested_optimal"].split())


groups = defaultdict(list)
for r in rows:
    groups[(r["method"], r["family"], r["setting"])].append(r)
lines = [
    "# results/study/neural-baselines: screening PPO-Mix1to4 and RecurrentPPO",
    "",
    "Made by `run.sh` (results.csv: one row per run) and `probes.sh` (probes.csv), both beside",
    "this file, with the binary of the commit that added them; this README by `python3",
    "make_readme.py`. Seeds 100–104, the paper's budget (5e6 steps on the mixture of 1–4),",
    "evaluated zero-shot: the nested variants 1–8 (Hanoi 1–10; 10 episodes each) and 100 random",
    "layouts of each unseen variant 5–8 from screening evaluation seeds. Goal: every nested variant",
    "optimal and every unseen variant's random layouts at success ≥ 0.9 and ≤ 1.05 × the optimum.",
    "",
    "The rows, each `bash results/study/neural-baselines/run.sh METHOD FAMILY SETTING [--set …]`:",
    "`default` (no --set); `lr1e-3`: `--set ppo.actor_lr=1e-3 --set ppo.critic_lr=1e-3`; `ent0`:",
    "`--set ppo.ent_coef=0`; `one-step` (RecurrentPPO): `--set ppo.chunks=2048 --set",
    "ppo.chunks_per_minibatch=64`, one-step pieces each replayed from its stored state; `chunks32`",
    "(RecurrentPPO's setting before this study): `--set ppo.chunks=64 --set ppo.chunks_per_minibatch=2`,",
    "32-step pieces with backpropagation through time over each.",
    "",
    "| method | family | setting | seeds solving 1–4 (≥ 0.9) | seeds meeting the goal | nested variants optimal, per seed | worst unseen success, per seed | train s (median) |",
    "|---|---|---|---|---|---|---|---|",
]
for (method, family, setting), rs in sorted(groups.items()):
    rs.sort(key=lambda r: int(r["seed"]))
    secs = sorted(float(r["train_seconds"]) for r in rs if r["train_seconds"])
    med = f"{secs[len(secs) // 2]:.0f}" if secs else ""
    lines.append(
        f"| {method} | {family} | {setting} | {sum(r['trained_1to4'] == 'True' for r in rs)} of {len(rs)} "
        f"| {sum(goal(r) for r in rs)} of {len(rs)} | {' · '.join(span(r) for r in rs)} "
        f"| {' · '.join(r['random_worst_success'] or '–' for r in rs)} | {med} |")
if probes:
    lines += [
        "",
        "Probes (`probes.sh`): RecurrentPPO on Stacking, seed 100, short runs — which change lets it",
        "learn its training variants at all? Success over the last 20 updates of training:",
        "",
        "| probe | method | env | steps | settings | success, last 20 updates | entropy, last |",
        "|---|---|---|---|---|---|---|",
    ]
    for p in probes:
        lines.append(f"| {p['probe']} | {p['method']} | {p['env']} | {p['steps']} | {p['settings'] or '–'} "
                     f"| {p['success_last_20_updates']} | {p['entropy_last']} |")
lines += [
    "",
    "Chosen (`metaprl presets`, docs/defaults.md): RecurrentPPO replays one-step pieces on Stacking",
    "and Hiking — with 32-step chunks it learns no Stacking training variant in any run, and no",
    "probe of its rate, entropy, reward scaling or GRU width changes that; Hanoi keeps the 32-step",
    "chunks (not screened: its training variants were learned in 4 of 5 reported seeds). PPO-Mix1to4",
    "trains at rate 1e-3 on Stacking and Hiking (no goal lost, more variants); on Hanoi at PPO's 3e-4,",
    "where no setting plays past 4 discs. The reported seeds 0–4 with these presets: `results/paper/`.",
]
(here / "README.md").write_text("\n".join(lines) + "\n")
print(here / "README.md")
