"""Per setting, method and seed: the nested variants played optimally (zero-shot and few-shot),
the training variants 1–4 solved, and the program's printed size, from a reproduction's eval.csv.
    python3 scripts/study_seeds.py EVAL.CSV [EVAL.CSV ...] [--env hanoi] [--methods A,B] [--label TEXT]
(--label replaces the setting column, e.g. to name results/paper's runs in a study's table)."""
import argparse
import csv
from collections import defaultdict


def ranges(xs):
    """Sorted integers as "1–3, 5" ("none" for none)."""
    xs, out = sorted(xs), []
    for x in xs:
        if out and x == out[-1][1] + 1:
            out[-1][1] = x
        else:
            out.append([x, x])
    return ", ".join(f"{a}" if a == b else f"{a}–{b}" for a, b in out) or "none"


def runs(path):
    """(setting, method) → seed → the run's summary, from a reproduction's eval.csv: the nested
    variants played optimally zero-shot, the least held-out success over 5–8 and whether the
    goals are met (1–8 nested, held-out success ≥ 0.9 at mean steps ≤ 1.05 × optimal), the
    printed size, whether the crisp reading acts as the program plays."""
    by_run = defaultdict(list)
    with open(path) as f:
        for row in csv.DictReader(f):
            by_run[(row["setting"], row["method"], int(row["seed"]))].append(row)
    out = defaultdict(dict)
    for (setting, method, seed), rows in by_run.items():
        nested = [
            int(r["variant"])
            for r in rows
            if r["mode"] == "zero-shot"
            and r["layout"] == "nested"
            and float(r["success"]) == 1
            and float(r["mean_steps"]) <= float(r["optimal"])
        ]
        held = [r for r in rows if r["mode"] == "held-out"]
        success = min(float(r["success"]) for r in held)
        ratio = max(float(r["mean_steps"]) / float(r["optimal"]) for r in held)
        out[(setting, method)][seed] = {
            "nested": nested,
            "success": success,
            "goal": set(range(1, 9)) <= set(nested) and success >= 0.9 and ratio <= 1.05,
            "size": int(rows[0]["program_size"]),
            # The share of evaluation states on which the crisp reading acts as the program plays.
            "agreement": float(rows[0]["crisp_agreement"]),
            "crisp": float(rows[0]["crisp_agreement"]) == 1.0,
        }
    return out


def summary_rows(args):
    """One row per run of each LABEL=EVAL.CSV in `args` (a study's CSV): the label ("{}" in it
    replaced by the setting's last value, to name a sweep's), the family, method and seed, the
    nested variants played optimally, the least held-out success over 5–8, whether every goal
    is met, the printed terms and the share of evaluation states where the crisp reading acts
    as the program plays."""
    for arg in args:
        label, path = arg.rsplit("=", 1)
        with open(path) as f:
            family = next(csv.DictReader(f))["env"]
        for (setting, method), seeds in sorted(runs(path).items()):
            name = label.replace("{}", setting.split("=")[-1]) if "{}" in label else label
            for seed, s in sorted(seeds.items()):
                yield {
                    "label": name,
                    "family": family,
                    "method": method,
                    "seed": seed,
                    "nested": ranges(s["nested"]),
                    "held_out_least": f"{s['success']:.2f}",
                    "goal": int(s["goal"]),
                    "terms": s["size"],
                    "crisp_agreement": f"{s['agreement']:.3f}",
                }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("csvs", nargs="+")
    ap.add_argument("--env")
    ap.add_argument("--methods")
    ap.add_argument("--label")
    args = ap.parse_args()
    methods = args.methods.split(",") if args.methods else None
    rows = [r for f in args.csvs for r in csv.DictReader(open(f))
            if (args.env is None or r["env"] == args.env) and (methods is None or r["method"] in methods)]
    if args.label:
        rows = [{**r, "setting": args.label} for r in rows]
    runs = defaultdict(dict)
    for r in rows:
        if r["layout"] != "nested":
            continue
        key = (r["setting"], r["method"], int(r["seed"]))
        runs[key].setdefault(r["mode"], []).append(r)
    print("| setting | method | seed | zero-shot optimal | few-shot optimal | 1–4 solved zero-shot / few-shot | terms |")
    print("|---|---|---|---|---|---|---|")
    for (setting, method, seed), modes in sorted(runs.items()):
        opt = {m: [int(r["variant"]) for r in rs if r["success"] == "1" and float(r["mean_steps"]) <= float(r["optimal"])]
               for m, rs in modes.items()}
        solved = {m: all(float(r["success"]) >= 0.9 for r in rs if int(r["variant"]) <= 4) for m, rs in modes.items()}
        size = next((r["program_size"] for rs in modes.values() for r in rs if r["program_size"]), "–")
        yn = lambda m: "yes" if solved.get(m) else "no"
        print(f"| {setting} | {method} | {seed} | {ranges(opt.get('zero-shot', []))} | {ranges(opt.get('few-shot', []))} "
              f"| {yn('zero-shot')} / {yn('few-shot')} | {size} |")


if __name__ == "__main__":
    main()
