"""Usage: python3 summary.py DIR/eval.csv [zero-shot|few-shot] [--full]

Per setting x method x seed: the nested variants played optimally, and the random-subset success of
5-8 with mean steps over the optimum (a failure counted at the step limit; Hanoi has none)."""
import csv, sys, collections
def ranges(vs):
    vs = sorted(vs); out = []; i = 0
    while i < len(vs):
        j = i
        while j + 1 < len(vs) and vs[j + 1] == vs[j] + 1: j += 1
        out.append(str(vs[i]) if i == j else (f"{vs[i]},{vs[j]}" if j == i + 1 else f"{vs[i]}-{vs[j]}")); i = j + 1
    return ",".join(out) or "none"
full = "--full" in sys.argv  # print every setting whole (default: cut at 40 characters)
args = [a for a in sys.argv[1:] if a != "--full"]
mode = args[1] if len(args) > 1 else "zero-shot"
rows = list(csv.DictReader(open(args[0])))
g = collections.defaultdict(list)
for r in rows:
    if r["mode"] == mode: g[(r["setting"], r["method"], r["env"], r["seed"])].append(r)
# An init checkpoint's path is shortened to its directory name and such settings print whole;
# others are cut at 40 characters.
def short(setting):
    return " ".join("init=" + w.rsplit("/", 1)[-1] if w.startswith("init=") else w for w in setting.split())
width = max([len(short(k[0])) for k in g if full or "init=" in k[0]], default=40)
for k in sorted(g):
    rs = g[k]
    opt = [int(r["variant"]) for r in rs if r["layout"] == "nested" and float(r["success"]) == 1 and float(r["mean_steps"]) <= float(r["optimal"]) + 1e-9]
    rnd = [r for r in rs if r["layout"] == "random" and int(r["variant"]) >= 5]
    succ = sum(float(r["success"]) for r in rnd) / max(len(rnd), 1)
    ratio = sum(float(r["mean_steps"]) / float(r["optimal"]) for r in rnd) / max(len(rnd), 1)
    # A family without random layouts (Hanoi) prints the nested variants alone.
    line = f"{short(k[0])[:width]:{width}s} {k[1][:22]:22s} {k[2]:9s} s{k[3]:>3s}  nested {ranges(opt):14s}"
    print(line + (f" random5-8 {succ:.2f} ({ratio:.2f}x)" if rnd else ""))
