#!/usr/bin/env python3
"""Simplify every screening program at each (margin, refit L1) setting and measure it.

    python3 results/study/simplify-refit/screen.py BINARY RUNS_DIR OUT_CSV SETTING...
    # SETTING: MARGIN:REFIT_L1[:crisp][:first][:eEXPLORE][:mCRISP_MARGIN][:cCAP][:elim][:nEPISODES], e.g. 0.5:0 (the default before the refit)
    # 0.5:0.03 (a part `crisp` adds --crisp true: try the crisp reading by refit; a part eE,
    # e.g. e0.2, adds --explore E: check perturbed episodes too; a part mC, e.g. m1, adds
    # --crisp-margin C: the crisp try's conditions keep |logit| >= C; a part cC, e.g. c2, adds
    # --margin-cap C: no state keeps more than C nats of its margin; `first` adds --crisp-first
    # true: the crisp try first, from the weights as trained; `elim` adds --eliminate true: backward
    # elimination after the refit's rounds; a part nN, e.g. n300, adds --episodes N: N greedy
    # episodes per training variant checked instead of the run's)

Each run directory under RUNS_DIR is copied, simplified with `metaprl simplify --margin M
--refit-l1 L --crisp true|false --explore E`, and played as trained (`eval --trained`, once per run) and as simplified: the
nested variants (10 episodes; Hanoi 1–10, else 1–8) and 100 held-out layouts per unseen variant
5–8 (the seeds `reproduce` holds out for the run's seed, bit 62). One CSV row per run, setting
and mode. Two jobs at a time.
"""
import csv
import json
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path


def held_out_base(seed: int) -> int:
    return (1 << 62) | (seed * 1_000_000) & ((1 << 62) - 1)


def evaluate(binary, run, env, episodes, seed, extra):
    args = [binary, "eval", str(run), "--env", env, "--episodes", str(episodes), "--seed", str(seed), "--json", *extra]
    return json.loads(subprocess.run(args, check=True, capture_output=True, text=True).stdout)


def optimal(v):
    return v["success_rate"] >= 1.0 and v["optimal_steps"] is not None and v["mean_steps"] <= v["optimal_steps"] + 1e-9


def measure(binary, run, extra):
    meta = json.loads((run / "policy.json").read_text())
    family, seed = meta["env"].split(":")[0], meta["seed"]
    nested = "hanoi:1-10" if family == "hanoi" else f"{family}:1-8:{'route' if family == 'stacking' else 'trail'}-nested"
    got = evaluate(binary, run, nested, 10, 0, extra)
    opt = [int(v["variant"].split(":")[1]) for v in got if optimal(v)]
    held = [] if family == "hanoi" else evaluate(binary, run, f"{family}:5-8", 100, held_out_base(seed), extra)
    worst = min((v["success_rate"] for v in held), default=None)
    rec = meta.get("simplification") or {}
    return {
        "family": family,
        "method": meta["method"],
        "seed": seed,
        "reading": meta.get("reading", "soft"),
        "terms": rec.get("size_after"),
        "terms_trained": rec.get("size_before"),
        "nested_optimal": " ".join(map(str, opt)),
        "n_optimal": len(opt),
        "held_out_worst": "" if worst is None else worst,
    }


def one(binary, src, setting, tmp):
    margin, l1, *flags = setting.split(":")
    crisp = "crisp" in flags
    first = "first" in flags
    elim = "elim" in flags
    episodes = next((f[1:] for f in flags if f.startswith("n") and f[1:].isdigit()), None)
    explore = next((f[1:] for f in flags if f.startswith("e") and f != "elim"), "0")
    cmargin = next((f[1:] for f in flags if f.startswith("m")), "0")
    cap = next((f[1:] for f in flags if f.startswith("c") and f != "crisp"), "0")
    dst = Path(tmp) / setting / src.name
    shutil.copytree(src, dst)
    extra = ["--crisp", "true" if crisp else "false", "--crisp-first", "true" if first else "false", "--explore", explore, "--crisp-margin", cmargin, "--margin-cap", cap, "--eliminate", "true" if elim else "false"]
    extra += ["--episodes", episodes] if episodes else []
    subprocess.run([binary, "simplify", str(dst), "--margin", margin, "--refit-l1", l1, *extra], check=True, capture_output=True)
    row = measure(binary, dst, [])
    label = l1 + (" crisp" if crisp else "") + (" first" if first else "") + (f" margin {cmargin}" if cmargin != "0" else "")
    label += f" explore {explore}" if explore != "0" else ""
    label += f" cap {cap}" if cap != "0" else ""
    label += " elim" if elim else ""
    label += f" {episodes} episodes" if episodes else ""
    return {"run": src.name.split("-x")[0], "margin": margin, "refit_l1": label, "mode": "simplified", **row}


def main():
    binary, runs, out, settings = sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3]), sys.argv[4:]
    dirs = sorted(d for d in runs.iterdir() if (d / "policy.json").exists() and "reptile-prl" in d.name)
    with tempfile.TemporaryDirectory() as tmp, ThreadPoolExecutor(2) as pool:
        trained = [pool.submit(lambda d=d: {"run": d.name.split("-x")[0], "margin": "", "refit_l1": "", "mode": "trained", **measure(binary, d, ["--trained"])}) for d in dirs]
        simplified = [pool.submit(one, binary, d, s, tmp) for s in settings for d in dirs]
        rows = [f.result() for f in trained + simplified]
    for r in rows:
        if r["mode"] == "trained":
            r["terms"] = r["terms_trained"]
    with open(out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    main()
